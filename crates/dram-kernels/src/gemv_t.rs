//! The per-frame product with a transposed (input-major) weight:
//! `y[m] = x[k] . Bt[k, m] + beta y`, `Bt = W^T` stored row-major.
//!
//! Each output vector stays in a register across the whole `k` loop (four
//! vectors of `y` at a time, two interleaved sets of accumulators for 8
//! independent FMA chains), and each weight is read once, contiguously: no
//! horizontal sums, which dominate a row-major `gemv` when rows are short
//! (a 64 x 192 TCN tap set). The f16 variant reads `Bt` in half precision.

use crate::error::ShapeError;
use crate::half::f16_to_f32;
use crate::isa::{Isa, SimdOp};
use crate::real::Real;
use crate::{Kernels, Tier};

/// The shape of [`Kernels::gemv_t`]: `x[k]`, `Bt[k, m]`, `y[m]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GemvTDims {
    /// Inputs (rows of `Bt`).
    pub k: usize,
    /// Outputs (columns of `Bt`).
    pub m: usize,
}

impl GemvTDims {
    fn check(&self, op: &'static str, y: usize, bt: usize, x: usize) -> Result<(), ShapeError> {
        ShapeError::check_len(op, "bt", ShapeError::product(op, "bt", &[self.k, self.m])?, bt)?;
        ShapeError::check_len(op, "x", self.k, x)?;
        ShapeError::check_len(op, "y", self.m, y)
    }
}

/// Reference: `y[j] = sum_p x[p] bt[p*m + j] + beta y[j]` (`beta == 0` overwrites).
pub fn gemv_t_ref<T: Real>(beta: T, y: &mut [T], bt: &[T], x: &[T], d: GemvTDims) {
    for j in 0..d.m {
        let mut s = T::ZERO;
        for p in 0..d.k {
            s += x[p] * bt[p * d.m + j];
        }
        y[j] = if beta == T::ZERO { s } else { s + beta * y[j] };
    }
}

/// Reference of the f16 variant.
pub fn gemv_t_f16_ref<T: Real>(beta: T, y: &mut [T], bt: &[u16], x: &[T], d: GemvTDims) {
    for j in 0..d.m {
        let mut s = T::ZERO;
        for p in 0..d.k {
            s += x[p] * T::from_f32(f16_to_f32(bt[p * d.m + j]));
        }
        y[j] = if beta == T::ZERO { s } else { s + beta * y[j] };
    }
}

/// Weights the kernel can stream: f32 or f16 bits.
trait Weight: Copy {
    /// # Safety
    ///
    /// `LANES` values must be readable at `p`.
    unsafe fn load<I: Isa>(isa: I, p: *const Self) -> I::V;
    /// # Safety
    ///
    /// `n` values must be readable at `p`.
    unsafe fn load_partial<I: Isa>(isa: I, p: *const Self, n: usize) -> I::V;
}

impl Weight for f32 {
    #[inline(always)]
    unsafe fn load<I: Isa>(isa: I, p: *const f32) -> I::V {
        // Safety: forwarded contract.
        unsafe { isa.load(p) }
    }
    #[inline(always)]
    unsafe fn load_partial<I: Isa>(isa: I, p: *const f32, n: usize) -> I::V {
        // Safety: forwarded contract.
        unsafe { isa.load_partial(p, n) }
    }
}

impl Weight for u16 {
    #[inline(always)]
    unsafe fn load<I: Isa>(isa: I, p: *const u16) -> I::V {
        // Safety: forwarded contract.
        unsafe { isa.load_f16(p) }
    }
    #[inline(always)]
    unsafe fn load_partial<I: Isa>(isa: I, p: *const u16, n: usize) -> I::V {
        // Safety: forwarded contract.
        unsafe { isa.load_f16_partial(p, n) }
    }
}

struct GemvTOp<'a, W> {
    beta: f32,
    y: &'a mut [f32],
    bt: &'a [W],
    x: &'a [f32],
    d: GemvTDims,
}

impl<W: Weight> SimdOp for GemvTOp<'_, W> {
    type Output = ();
    #[inline(always)]
    fn run<I: Isa>(self, isa: I) {
        let GemvTDims { k, m } = self.d;
        let l = I::LANES;
        let (pb, px, py) = (self.bt.as_ptr(), self.x.as_ptr(), self.y.as_mut_ptr());
        let beta = self.beta;
        let mut j = 0;
        // Blocks of four whole vectors: fixed-size loops, so the 8
        // accumulators live in registers.
        while j + 4 * l <= m {
            let mut a = [isa.zero(); 4];
            let mut b = [isa.zero(); 4];
            let mut p = 0;
            while p + 2 <= k {
                // Safety: p + 1 < k; rows p and p + 1 of Bt hold m values,
                // of which j .. j + 4l are read.
                unsafe {
                    let (x0, x1) = (isa.splat(*px.add(p)), isa.splat(*px.add(p + 1)));
                    let (r0, r1) = (pb.add(p * m + j), pb.add((p + 1) * m + j));
                    for v in 0..4 {
                        a[v] = isa.fma(x0, W::load(isa, r0.add(v * l)), a[v]);
                        b[v] = isa.fma(x1, W::load(isa, r1.add(v * l)), b[v]);
                    }
                }
                p += 2;
            }
            if p < k {
                // Safety: as above for the last row.
                unsafe {
                    let x0 = isa.splat(*px.add(p));
                    let r0 = pb.add(p * m + j);
                    for v in 0..4 {
                        a[v] = isa.fma(x0, W::load(isa, r0.add(v * l)), a[v]);
                    }
                }
            }
            for v in 0..4 {
                // Safety: lanes j + v l .. j + (v+1) l of y are in bounds.
                unsafe { finish(isa, py.add(j + v * l), isa.add(a[v], b[v]), beta, l, l) };
            }
            j += 4 * l;
        }
        // The rest one vector at a time, the last possibly partial.
        while j < m {
            let w = (m - j).min(l);
            let (mut a, mut b) = (isa.zero(), isa.zero());
            let mut p = 0;
            while p + 2 <= k {
                // Safety: p + 1 < k; lanes j .. j + w of rows p, p + 1 are in bounds.
                unsafe {
                    let (r0, r1) = (pb.add(p * m + j), pb.add((p + 1) * m + j));
                    let (w0, w1) = if w == l {
                        (W::load(isa, r0), W::load(isa, r1))
                    } else {
                        (W::load_partial(isa, r0, w), W::load_partial(isa, r1, w))
                    };
                    a = isa.fma(isa.splat(*px.add(p)), w0, a);
                    b = isa.fma(isa.splat(*px.add(p + 1)), w1, b);
                }
                p += 2;
            }
            if p < k {
                // Safety: as above for the last row.
                unsafe {
                    let r0 = pb.add(p * m + j);
                    let w0 = if w == l { W::load(isa, r0) } else { W::load_partial(isa, r0, w) };
                    a = isa.fma(isa.splat(*px.add(p)), w0, a);
                }
            }
            // Safety: lanes j .. j + w of y are in bounds.
            unsafe { finish(isa, py.add(j), isa.add(a, b), beta, w, l) };
            j += w;
        }
    }
}

/// Stores `s (+ beta * old)` into the `w` lanes at `dst`.
///
/// # Safety
///
/// `w` values must be readable and writable at `dst`.
#[inline(always)]
unsafe fn finish<I: Isa>(isa: I, dst: *mut f32, s: I::V, beta: f32, w: usize, l: usize) {
    // Safety: guaranteed by the caller.
    unsafe {
        let mut s = s;
        if beta != 0.0 {
            let old = if w == l { isa.load(dst) } else { isa.load_partial(dst, w) };
            s = isa.fma(isa.splat(beta), old, s);
        }
        if w == l { isa.store(dst, s) } else { isa.store_partial(dst, s, w) }
    }
}

impl Kernels {
    /// `y[m] = x[k] . Bt[k, m] + beta y` with `Bt = W^T` row-major (see the
    /// module doc); `beta == 0` overwrites `y`.
    pub fn gemv_t(&self, beta: f32, y: &mut [f32], bt: &[f32], x: &[f32], dims: GemvTDims) -> Result<(), ShapeError> {
        dims.check("gemv_t", y.len(), bt.len(), x.len())?;
        if self.tier() == Tier::Scalar {
            gemv_t_ref(beta, y, bt, x, dims)
        } else {
            self.simd(GemvTOp { beta, y, bt, x, d: dims })
        }
        Ok(())
    }

    /// [`Kernels::gemv_t`] with `Bt` in half precision (f16 bits).
    pub fn gemv_t_f16(
        &self,
        beta: f32,
        y: &mut [f32],
        bt: &[u16],
        x: &[f32],
        dims: GemvTDims,
    ) -> Result<(), ShapeError> {
        dims.check("gemv_t_f16", y.len(), bt.len(), x.len())?;
        if self.tier() == Tier::Scalar {
            gemv_t_f16_ref(beta, y, bt, x, dims)
        } else {
            self.simd(GemvTOp { beta, y, bt, x, d: dims })
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::half::to_f16;
    use crate::tier::supported_tiers;
    use dram_testing::{Rng, check_close};

    #[test]
    fn integer_cases_are_exact_for_all_shapes() {
        let mut rng = Rng::new(3);
        for tier in supported_tiers() {
            let kern = Kernels::for_tier(tier).unwrap();
            for k in [0usize, 1, 2, 3, 8, 17] {
                for m in [0usize, 1, 5, 8, 15, 16, 17, 31, 33, 48, 64, 65, 100] {
                    let d = GemvTDims { k, m };
                    let bt: Vec<f32> = rng.ints(k * m, -3, 3).iter().map(|&v| v as f32).collect();
                    let x: Vec<f32> = rng.ints(k, -3, 3).iter().map(|&v| v as f32).collect();
                    let y0: Vec<f32> = rng.ints(m, -3, 3).iter().map(|&v| v as f32).collect();
                    for beta in [0.0f32, 1.0, 2.0] {
                        let mut want = y0.clone();
                        gemv_t_ref(beta, &mut want, &bt, &x, d);
                        let mut got = if beta == 0.0 { vec![f32::NAN; m] } else { y0.clone() };
                        kern.gemv_t(beta, &mut got, &bt, &x, d).unwrap();
                        assert_eq!(got, want, "{tier} k={k} m={m} beta={beta}");
                        let mut got16 = if beta == 0.0 { vec![f32::NAN; m] } else { y0.clone() };
                        kern.gemv_t_f16(beta, &mut got16, &to_f16(&bt), &x, d).unwrap();
                        assert_eq!(got16, want, "{tier} f16 k={k} m={m}");
                    }
                }
            }
        }
    }

    #[test]
    fn random_values_match_the_f64_reference() {
        let mut rng = Rng::new(4);
        for (k, m) in [(192usize, 64usize), (201, 512), (64, 48), (219, 64)] {
            let bt = rng.vec_f32(k * m, -1.0, 1.0);
            let x = rng.vec_f32(k, -1.0, 1.0);
            let (b64, x64): (Vec<f64>, Vec<f64>) =
                (bt.iter().map(|&v| v as f64).collect(), x.iter().map(|&v| v as f64).collect());
            let mut want = vec![0.0f64; m];
            gemv_t_ref(0.0, &mut want, &b64, &x64, GemvTDims { k, m });
            for tier in supported_tiers() {
                let mut y = vec![0.0f32; m];
                Kernels::for_tier(tier).unwrap().gemv_t(0.0, &mut y, &bt, &x, GemvTDims { k, m }).unwrap();
                check_close(&format!("{tier} {k}x{m}"), &y, &want, 2e-7 * k as f64, 1e-6).unwrap();
            }
        }
        let e =
            crate::kernels().gemv_t(0.0, &mut [0.0; 3], &[0.0; 5], &[0.0; 2], GemvTDims { k: 2, m: 3 }).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "gemv_t", arg: "bt", expected: 6, got: 5 });
    }
}
