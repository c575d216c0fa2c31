//! Matrix-matrix product `C = alpha A B + beta C` over strided views: a checked,
//! safe wrapper over `matrixmultiply::sgemm` (sequences and batches), and the
//! naive reference.
//!
//! Views carry a row stride and a column stride, so a transpose is a view
//! ([`MatRef::t`]) and a PyTorch weight `W[out, in, K]` tap `j` is the view
//! `strided(w, out, in, in*K, K)` at offset `j`: no repacking. The GEMM of the
//! non-scalar tiers is `matrixmultiply`'s, which picks its own kernel at run
//! time (AVX-512, FMA, AVX, SSE2); the scalar tier runs [`gemm_ref`].

use crate::error::ShapeError;
use crate::real::Real;
use crate::{Kernels, Tier};

/// The largest index a `rows x cols` view with strides `rs, cs` touches, plus one.
fn extent(
    op: &'static str,
    arg: &'static str,
    rows: usize,
    cols: usize,
    rs: usize,
    cs: usize,
) -> Result<usize, ShapeError> {
    if rows == 0 || cols == 0 {
        return Ok(0);
    }
    let over = ShapeError::Overflow { op, arg };
    let r = (rows - 1).checked_mul(rs).ok_or(over.clone())?;
    let c = (cols - 1).checked_mul(cs).ok_or(over.clone())?;
    let last = r.checked_add(c).and_then(|v| v.checked_add(1)).ok_or(over.clone())?;
    if rs > isize::MAX as usize || cs > isize::MAX as usize || last > isize::MAX as usize {
        return Err(over);
    }
    Ok(last)
}

/// A read-only strided matrix view: element `(i, j)` is `data[i*rs + j*cs]`.
#[derive(Debug, Clone, Copy)]
pub struct MatRef<'a, T = f32> {
    data: &'a [T],
    rows: usize,
    cols: usize,
    rs: usize,
    cs: usize,
}

impl<'a, T: Copy> MatRef<'a, T> {
    /// A row-major `rows x cols` view of exactly `rows * cols` elements.
    pub fn new(data: &'a [T], rows: usize, cols: usize) -> Result<Self, ShapeError> {
        let n = ShapeError::product("MatRef::new", "data", &[rows, cols])?;
        ShapeError::check_len("MatRef::new", "data", n, data.len())?;
        MatRef::strided(data, rows, cols, cols, 1)
    }

    /// A strided view; every element it names must lie inside `data`.
    pub fn strided(data: &'a [T], rows: usize, cols: usize, rs: usize, cs: usize) -> Result<Self, ShapeError> {
        let need = extent("MatRef::strided", "data", rows, cols, rs, cs)?;
        if need > data.len() {
            return Err(ShapeError::Len { op: "MatRef::strided", arg: "data", expected: need, got: data.len() });
        }
        Ok(MatRef { data, rows, cols, rs, cs })
    }

    /// The transpose, as a view of the same data.
    pub fn t(self) -> Self {
        MatRef { data: self.data, rows: self.cols, cols: self.rows, rs: self.cs, cs: self.rs }
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Element `(i, j)`, or `None` outside the view.
    pub fn get(&self, i: usize, j: usize) -> Option<T> {
        (i < self.rows && j < self.cols).then(|| self.data[i * self.rs + j * self.cs])
    }
}

/// A mutable strided matrix view whose elements are distinct memory locations.
#[derive(Debug)]
pub struct MatMut<'a, T = f32> {
    data: &'a mut [T],
    rows: usize,
    cols: usize,
    rs: usize,
    cs: usize,
}

impl<'a, T: Copy> MatMut<'a, T> {
    /// A row-major `rows x cols` view of exactly `rows * cols` elements.
    pub fn new(data: &'a mut [T], rows: usize, cols: usize) -> Result<Self, ShapeError> {
        let n = ShapeError::product("MatMut::new", "data", &[rows, cols])?;
        ShapeError::check_len("MatMut::new", "data", n, data.len())?;
        MatMut::strided(data, rows, cols, cols, 1)
    }

    /// A strided view; every element must lie inside `data`, and the strides
    /// must map distinct `(i, j)` to distinct elements (one stride at least the
    /// extent of the other dimension).
    pub fn strided(data: &'a mut [T], rows: usize, cols: usize, rs: usize, cs: usize) -> Result<Self, ShapeError> {
        let op = "MatMut::strided";
        let need = extent(op, "data", rows, cols, rs, cs)?;
        if need > data.len() {
            return Err(ShapeError::Len { op, arg: "data", expected: need, got: data.len() });
        }
        if rows == 0 || cols == 0 {
            // An empty view names no element.
        } else if rows > 1 && cols > 1 {
            let row_major = cs >= 1 && rs >= cols.saturating_mul(cs);
            let col_major = rs >= 1 && cs >= rows.saturating_mul(rs);
            if !row_major && !col_major {
                return Err(ShapeError::Dim {
                    op,
                    arg: "rs/cs",
                    value: rs,
                    requirement: "a stride layout in which no two elements overlap",
                });
            }
        } else if rows > 1 && rs == 0 {
            return Err(ShapeError::Dim { op, arg: "rs", value: 0, requirement: ">= 1 when rows > 1" });
        } else if cols > 1 && cs == 0 {
            return Err(ShapeError::Dim { op, arg: "cs", value: 0, requirement: ">= 1 when cols > 1" });
        }
        Ok(MatMut { data, rows, cols, rs, cs })
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }
}

fn check_product<T>(a: &MatRef<'_, T>, b: &MatRef<'_, T>, c: &MatMut<'_, T>) -> Result<(), ShapeError> {
    let op = "gemm";
    if a.cols != b.rows {
        return Err(ShapeError::Mismatch { op, what: "a.cols != b.rows", left: a.cols, right: b.rows });
    }
    if a.rows != c.rows {
        return Err(ShapeError::Mismatch { op, what: "a.rows != c.rows", left: a.rows, right: c.rows });
    }
    if b.cols != c.cols {
        return Err(ShapeError::Mismatch { op, what: "b.cols != c.cols", left: b.cols, right: c.cols });
    }
    Ok(())
}

/// Reference: `C = alpha A B + beta C`, sums in index order; `beta == 0`
/// overwrites `C` without reading it.
pub fn gemm_ref<T: Real>(
    alpha: T,
    a: MatRef<'_, T>,
    b: MatRef<'_, T>,
    beta: T,
    c: MatMut<'_, T>,
) -> Result<(), ShapeError> {
    check_product(&a, &b, &c)?;
    for i in 0..c.rows {
        for j in 0..c.cols {
            let mut s = T::ZERO;
            for p in 0..a.cols {
                s += a.data[i * a.rs + p * a.cs] * b.data[p * b.rs + j * b.cs];
            }
            let dst = &mut c.data[i * c.rs + j * c.cs];
            *dst = if beta == T::ZERO { alpha * s } else { alpha * s + beta * *dst };
        }
    }
    Ok(())
}

impl Kernels {
    /// `C = alpha A B + beta C` for `A[m, k]`, `B[k, n]`, `C[m, n]` views;
    /// `beta == 0` overwrites `C` without reading it. `k == 0` gives `beta C`.
    pub fn gemm(&self, alpha: f32, a: MatRef<'_>, b: MatRef<'_>, beta: f32, c: MatMut<'_>) -> Result<(), ShapeError> {
        check_product(&a, &b, &c)?;
        if self.tier() == Tier::Scalar {
            return gemm_ref(alpha, a, b, beta, c);
        }
        let (m, k, n) = (a.rows, a.cols, b.cols);
        if m == 0 || n == 0 {
            return Ok(());
        }
        if k == 0 {
            for i in 0..m {
                for j in 0..n {
                    let dst = &mut c.data[i * c.rs + j * c.cs];
                    *dst = if beta == 0.0 { 0.0 } else { beta * *dst };
                }
            }
            return Ok(());
        }
        // Safety: the views were validated at construction: every element
        // (i, j) of A, B and C lies inside its slice and all strides fit isize;
        // C's elements are distinct and C is borrowed mutably, so it aliases
        // neither A nor B (they are shared borrows). m, k, n > 0.
        unsafe {
            matrixmultiply::sgemm(
                m,
                k,
                n,
                alpha,
                a.data.as_ptr(),
                a.rs as isize,
                a.cs as isize,
                b.data.as_ptr(),
                b.rs as isize,
                b.cs as isize,
                beta,
                c.data.as_mut_ptr(),
                c.rs as isize,
                c.cs as isize,
            );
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
    fn gemm_integer_cases_are_exact_for_all_small_shapes() {
        let mut rng = Rng::new(1);
        for tier in supported_tiers() {
            let kern = Kernels::for_tier(tier).unwrap();
            for m in 0..9 {
                for k in [0usize, 1, 2, 5, 8, 13] {
                    for n in [0usize, 1, 3, 8, 17] {
                        let a: Vec<f32> = rng.ints(m * k, -4, 4).iter().map(|&v| v as f32).collect();
                        let b: Vec<f32> = rng.ints(k * n, -4, 4).iter().map(|&v| v as f32).collect();
                        let c0: Vec<f32> = rng.ints(m * n, -4, 4).iter().map(|&v| v as f32).collect();
                        for (alpha, beta) in [(1.0f32, 0.0f32), (2.0, 1.0), (-1.0, 3.0)] {
                            let mut want = c0.clone();
                            gemm_ref(
                                alpha,
                                MatRef::new(&a, m, k).unwrap(),
                                MatRef::new(&b, k, n).unwrap(),
                                beta,
                                MatMut::new(&mut want, m, n).unwrap(),
                            )
                            .unwrap();
                            let mut got = if beta == 0.0 { vec![f32::NAN; m * n] } else { c0.clone() };
                            kern.gemm(
                                alpha,
                                MatRef::new(&a, m, k).unwrap(),
                                MatRef::new(&b, k, n).unwrap(),
                                beta,
                                MatMut::new(&mut got, m, n).unwrap(),
                            )
                            .unwrap();
                            assert_eq!(got, want, "{tier} m={m} k={k} n={n} alpha={alpha} beta={beta}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn transposed_and_strided_views() {
        // A = [[1 2] [3 4]] stored row-major; A^T A = [[10 14] [14 20]].
        let a = [1.0f32, 2.0, 3.0, 4.0];
        for tier in supported_tiers() {
            let k = Kernels::for_tier(tier).unwrap();
            let mut c = [0.0f32; 4];
            let av = MatRef::new(&a, 2, 2).unwrap();
            k.gemm(1.0, av.t(), av, 0.0, MatMut::new(&mut c, 2, 2).unwrap()).unwrap();
            assert_eq!(c, [10.0, 14.0, 14.0, 20.0], "{tier}");
            // Column-major output view.
            let mut c = [0.0f32; 4];
            k.gemm(1.0, av, av, 0.0, MatMut::strided(&mut c, 2, 2, 1, 2).unwrap()).unwrap();
            // A A = [[7 10] [15 22]], stored column-major.
            assert_eq!(c, [7.0, 15.0, 10.0, 22.0], "{tier}");
        }
    }

    #[test]
    fn bad_views_and_products_are_errors() {
        let d = [0.0f32; 6];
        assert!(MatRef::new(&d, 2, 4).is_err());
        assert!(MatRef::strided(&d, 2, 3, 4, 1).is_err()); // needs 4 + 2 + 1 = 7
        assert!(MatRef::strided(&d, 2, 3, 3, 1).is_ok());
        assert!(MatRef::strided(&d, usize::MAX, 2, usize::MAX, 1).is_err());
        let mut m = [0.0f32; 6];
        assert!(MatMut::strided(&mut m, 2, 3, 1, 1).is_err()); // overlapping
        assert!(MatMut::strided(&mut m, 2, 1, 0, 1).is_err());
        let a = MatRef::new(&d, 2, 3).unwrap();
        let e = crate::kernels().gemm(1.0, a, a, 0.0, MatMut::new(&mut m, 2, 3).unwrap()).unwrap_err();
        assert_eq!(e, ShapeError::Mismatch { op: "gemm", what: "a.cols != b.rows", left: 3, right: 2 });
        assert_eq!(a.get(1, 2), Some(0.0));
        assert_eq!(a.get(2, 0), None);
    }

    fn view<T: Copy>(d: &[T], r: usize, c: usize, t: bool) -> MatRef<'_, T> {
        if t { MatRef::new(d, c, r).unwrap().t() } else { MatRef::new(d, r, c).unwrap() }
    }

    proptest! {
        #[test]
        fn gemm_matches_f64_reference_on_every_tier(
            m in 0usize..24, k in 0usize..40, n in 0usize..24, ta in any::<bool>(), tb in any::<bool>(), seed in any::<u64>(),
        ) {
            let mut rng = Rng::new(seed);
            let a = rng.vec_f32(m * k, -1.0, 1.0);
            let b = rng.vec_f32(k * n, -1.0, 1.0);
            let c0 = rng.vec_f32(m * n, -1.0, 1.0);
            let a64: Vec<f64> = a.iter().map(|&v| v as f64).collect();
            let b64: Vec<f64> = b.iter().map(|&v| v as f64).collect();
            let mut want: Vec<f64> = c0.iter().map(|&v| v as f64).collect();
            gemm_ref(0.5, view(&a64, m, k, ta), view(&b64, k, n, tb), 0.25, MatMut::new(&mut want, m, n).unwrap()).unwrap();
            for tier in supported_tiers() {
                let mut got = c0.clone();
                Kernels::for_tier(tier).unwrap().gemm(0.5, view(&a, m, k, ta), view(&b, k, n, tb), 0.25, MatMut::new(&mut got, m, n).unwrap()).unwrap();
                check_close(&format!("{tier}"), &got, &want, 2e-7 * (k as f64 + 2.0), 1e-6).map_err(TestCaseError::fail)?;
            }
        }
    }
}
