//! Matrix-vector product `y = A x + beta y`: the per-frame path.

use crate::error::ShapeError;
use crate::isa::{Isa, SimdOp};
use crate::real::Real;
use crate::{Kernels, Tier};

/// The shape of a row-major matrix `A[rows, cols]` (row stride `cols`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GemvDims {
    /// Rows of `A` and length of `y`.
    pub rows: usize,
    /// Columns of `A` and length of `x`.
    pub cols: usize,
}

impl GemvDims {
    /// `A[rows, cols]`.
    pub fn new(rows: usize, cols: usize) -> GemvDims {
        GemvDims { rows, cols }
    }

    /// Validates `y[rows]`, `a[rows * cols]`, `x[cols]` for `op`.
    pub fn check(&self, op: &'static str, y: usize, a: usize, x: usize) -> Result<(), ShapeError> {
        let na = ShapeError::product(op, "a", &[self.rows, self.cols])?;
        ShapeError::check_len(op, "a", na, a)?;
        ShapeError::check_len(op, "x", self.cols, x)?;
        ShapeError::check_len(op, "y", self.rows, y)
    }
}

/// Reference: `y[i] = sum_j a[i*cols + j] x[j] + beta y[i]`; `beta == 0`
/// overwrites `y` without reading it.
pub fn gemv_ref<T: Real>(beta: T, y: &mut [T], a: &[T], x: &[T], dims: GemvDims) {
    for i in 0..dims.rows {
        let row = &a[i * dims.cols..(i + 1) * dims.cols];
        let mut s = T::ZERO;
        for (&w, &v) in row.iter().zip(x) {
            s += w * v;
        }
        y[i] = if beta == T::ZERO { s } else { s + beta * y[i] };
    }
}

struct GemvOp<'a> {
    beta: f32,
    y: &'a mut [f32],
    a: &'a [f32],
    x: &'a [f32],
    dims: GemvDims,
}

impl SimdOp for GemvOp<'_> {
    type Output = ();
    #[inline(always)]
    fn run<I: Isa>(self, isa: I) {
        let GemvDims { rows, cols } = self.dims;
        let l = I::LANES;
        let body = cols - cols % l;
        let pa = self.a.as_ptr();
        let px = self.x.as_ptr();
        let mut sums = [0.0f32; 4];
        let mut i = 0;
        // Four rows at a time, two vectors per row per step: 8 independent
        // FMA chains hide the FMA latency and reuse each load of x 4 times.
        while i + 4 <= rows {
            let mut acc0 = [isa.zero(); 4];
            let mut acc1 = [isa.zero(); 4];
            let mut j = 0;
            while j + 2 * l <= body {
                // Safety: j + 2l <= body <= cols; rows i..i+4 < rows, so every
                // read lies inside a[rows*cols] and x[cols] (checked by the caller).
                unsafe {
                    let x0 = isa.load(px.add(j));
                    let x1 = isa.load(px.add(j + l));
                    for r in 0..4 {
                        let row = pa.add((i + r) * cols + j);
                        acc0[r] = isa.fma(isa.load(row), x0, acc0[r]);
                        acc1[r] = isa.fma(isa.load(row.add(l)), x1, acc1[r]);
                    }
                }
                j += 2 * l;
            }
            if j < body {
                // Safety: j + l <= body <= cols, rows in range as above.
                unsafe {
                    let x0 = isa.load(px.add(j));
                    for r in 0..4 {
                        acc0[r] = isa.fma(isa.load(pa.add((i + r) * cols + j)), x0, acc0[r]);
                    }
                }
            }
            if body < cols {
                // Safety: the last cols - body < l values of x and of each row
                // are in bounds; load_partial reads nothing past them.
                unsafe {
                    let rest = cols - body;
                    let xt = isa.load_partial(px.add(body), rest);
                    for r in 0..4 {
                        acc1[r] = isa.fma(isa.load_partial(pa.add((i + r) * cols + body), rest), xt, acc1[r]);
                    }
                }
            }
            for r in 0..4 {
                sums[r] = isa.hsum(isa.add(acc0[r], acc1[r]));
            }
            for r in 0..4 {
                let y = &mut self.y[i + r];
                *y = if self.beta == 0.0 { sums[r] } else { self.beta.mul_add(*y, sums[r]) };
            }
            i += 4;
        }
        while i < rows {
            let row = &self.a[i * cols..(i + 1) * cols];
            let s = crate::dot::dot_body(isa, row, self.x);
            let y = &mut self.y[i];
            *y = if self.beta == 0.0 { s } else { self.beta.mul_add(*y, s) };
            i += 1;
        }
    }
}

impl Kernels {
    /// `y = A x + beta y` with `A[rows, cols]` row-major, `x[cols]`, `y[rows]`.
    /// `beta == 0` overwrites `y` without reading it (NaN in `y` is harmless).
    pub fn gemv(&self, beta: f32, y: &mut [f32], a: &[f32], x: &[f32], dims: GemvDims) -> Result<(), ShapeError> {
        dims.check("gemv", y.len(), a.len(), x.len())?;
        if self.tier() == Tier::Scalar {
            gemv_ref(beta, y, a, x, dims)
        } else {
            self.simd(GemvOp { beta, y, a, x, dims })
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tier::supported_tiers;
    use dram_testing::{Rng, check_close};
    use proptest::prelude::*;

    #[test]
    fn gemv_hand_case() {
        // [[1 2 3] [4 5 6]] . [1 0 -1] = [-2 -2]; with beta = 1 on y = [10 20].
        let a = [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0];
        for tier in supported_tiers() {
            let k = Kernels::for_tier(tier).unwrap();
            let mut y = [f32::NAN, f32::NAN];
            k.gemv(0.0, &mut y, &a, &[1.0, 0.0, -1.0], GemvDims::new(2, 3)).unwrap();
            assert_eq!(y, [-2.0, -2.0], "{tier}");
            let mut y = [10.0f32, 20.0];
            k.gemv(1.0, &mut y, &a, &[1.0, 0.0, -1.0], GemvDims::new(2, 3)).unwrap();
            assert_eq!(y, [8.0, 18.0], "{tier}");
        }
    }

    #[test]
    fn gemv_integer_identity_all_small_shapes() {
        // Integer matrices give exact results for every blocking path.
        let mut rng = Rng::new(9);
        for tier in supported_tiers() {
            let k = Kernels::for_tier(tier).unwrap();
            for rows in 0..11 {
                for cols in [0usize, 1, 3, 7, 8, 9, 15, 16, 17, 31, 32, 33, 40] {
                    let a: Vec<f32> = rng.ints(rows * cols, -3, 3).iter().map(|&v| v as f32).collect();
                    let x: Vec<f32> = rng.ints(cols, -3, 3).iter().map(|&v| v as f32).collect();
                    let mut want = vec![0.0f32; rows];
                    gemv_ref(0.0, &mut want, &a, &x, GemvDims::new(rows, cols));
                    let mut y = vec![f32::NAN; rows];
                    k.gemv(0.0, &mut y, &a, &x, GemvDims::new(rows, cols)).unwrap();
                    assert_eq!(y, want, "{tier} {rows}x{cols}");
                }
            }
        }
    }

    #[test]
    fn gemv_names_the_wrong_argument() {
        let k = crate::kernels();
        let mut y = vec![0.0; 2];
        let d = GemvDims::new(2, 3);
        assert_eq!(
            k.gemv(0.0, &mut y, &[0.0; 5], &[0.0; 3], d).unwrap_err(),
            ShapeError::Len { op: "gemv", arg: "a", expected: 6, got: 5 }
        );
        assert_eq!(
            k.gemv(0.0, &mut y, &[0.0; 6], &[0.0; 2], d).unwrap_err(),
            ShapeError::Len { op: "gemv", arg: "x", expected: 3, got: 2 }
        );
        let mut y3 = vec![0.0; 3];
        assert!(k.gemv(0.0, &mut y3, &[0.0; 6], &[0.0; 3], d).is_err());
        assert!(k.gemv(0.0, &mut y, &[], &[], GemvDims::new(usize::MAX, 2)).is_err());
    }

    proptest! {
        #[test]
        fn gemv_matches_f64_reference_on_every_tier(
            rows in 0usize..40, cols in 0usize..80, beta in prop_oneof![Just(0.0f32), Just(1.0f32), -2.0f32..2.0],
            seed in any::<u64>(),
        ) {
            let mut rng = Rng::new(seed);
            let a = rng.vec_f32(rows * cols, -1.0, 1.0);
            let x = rng.vec_f32(cols, -1.0, 1.0);
            let y0 = rng.vec_f32(rows, -1.0, 1.0);
            let (a64, x64): (Vec<f64>, Vec<f64>) = (a.iter().map(|&v| v as f64).collect(), x.iter().map(|&v| v as f64).collect());
            let mut want: Vec<f64> = y0.iter().map(|&v| v as f64).collect();
            gemv_ref(beta as f64, &mut want, &a64, &x64, GemvDims::new(rows, cols));
            for tier in supported_tiers() {
                let mut y = y0.clone();
                Kernels::for_tier(tier).unwrap().gemv(beta, &mut y, &a, &x, GemvDims::new(rows, cols)).unwrap();
                check_close(&format!("{tier}"), &y, &want, 2e-7 * (cols as f64 + 2.0), 1e-6).map_err(TestCaseError::fail)?;
            }
        }
    }
}
