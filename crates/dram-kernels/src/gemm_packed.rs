//! A small allocation-free matrix product for the per-frame batched path:
//! `C[n, m] = A[n, k] B[k, m] + beta C`, all row-major and contiguous, `B`
//! typically a weight packed once as `W^T`.
//!
//! `matrixmultiply` allocates its packing buffers in every call, which the
//! per-frame path must not do; here `B` is already in the layout the
//! microkernel streams (rows of `B` are contiguous), so no packing is needed.
//! Microkernel: 6 rows of `A` x 2 vectors of `B` columns, 12 accumulators;
//! each `B` vector is loaded once per 6 rows. Tails use partial loads and
//! stores, so nothing outside the slices is touched.

use crate::error::ShapeError;
use crate::isa::{Isa, SimdOp};
use crate::real::Real;
use crate::{Kernels, Tier};

/// The shape of [`Kernels::gemm_packed`]: `A[n, k]`, `B[k, m]`, `C[n, m]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PackedDims {
    /// Rows of `A` and `C`.
    pub n: usize,
    /// Columns of `A`, rows of `B`.
    pub k: usize,
    /// Columns of `B` and `C`.
    pub m: usize,
}

impl PackedDims {
    fn check(&self, c: usize, a: usize, b: usize) -> Result<(), ShapeError> {
        let op = "gemm_packed";
        ShapeError::check_len(op, "a", ShapeError::product(op, "a", &[self.n, self.k])?, a)?;
        ShapeError::check_len(op, "b", ShapeError::product(op, "b", &[self.k, self.m])?, b)?;
        ShapeError::check_len(op, "c", ShapeError::product(op, "c", &[self.n, self.m])?, c)
    }
}

/// Reference: `C = A B + beta C` (`beta == 0` overwrites `C`).
pub fn gemm_packed_ref<T: Real>(beta: T, c: &mut [T], a: &[T], b: &[T], d: PackedDims) {
    for i in 0..d.n {
        for j in 0..d.m {
            let mut s = T::ZERO;
            for p in 0..d.k {
                s += a[i * d.k + p] * b[p * d.m + j];
            }
            let dst = &mut c[i * d.m + j];
            *dst = if beta == T::ZERO { s } else { s + beta * *dst };
        }
    }
}

/// Rows of `A` per microkernel block: 6 rows x 2 vectors = 12 accumulators
/// (fits AVX2's 16 registers with the two `B` vectors and a broadcast), each
/// `B` vector reused by 6 rows.
const MR: usize = 6;

struct GemmPackedOp<'a> {
    beta: f32,
    c: &'a mut [f32],
    ldc: usize,
    a: &'a [f32],
    lda: usize,
    b: &'a [f32],
    d: PackedDims,
}

/// One microkernel block: `R` rows of `A` from `pa` (stride `lda`) times the
/// `2 LANES` columns of `B` from `pb` (row stride `m`; `w0`, `w1` valid lanes
/// in the two vectors, both `LANES` when `FULL`), over `k`. `R` and `FULL`
/// are constants so that the accumulators stay in registers (a run-time row
/// count made the compiler spill them to the stack on AVX2).
///
/// # Safety
///
/// Rows `0..R` of `A` have `k` readable values at stride `lda`; rows `0..k`
/// of `B` have `w0` (then `w1` from `LANES`) readable values at stride `m`.
#[inline(always)]
unsafe fn block<I: Isa, const R: usize, const FULL: bool>(
    isa: I,
    pa: *const f32,
    lda: usize,
    pb: *const f32,
    m: usize,
    k: usize,
    (w0, w1): (usize, usize),
) -> [[I::V; 2]; R] {
    let l = I::LANES;
    let mut acc = [[isa.zero(); 2]; R];
    for p in 0..k {
        // Safety: row p of B has w0 + w1 valid values from pb + p m (the
        // caller's guarantee); FULL means both counts are LANES.
        let (b0, b1) = unsafe {
            let row = pb.add(p * m);
            if FULL {
                (isa.load(row), isa.load(row.add(l)))
            } else {
                let b0 = if w0 == l { isa.load(row) } else { isa.load_partial(row, w0) };
                let b1 = if w1 == l {
                    isa.load(row.add(l))
                } else if w1 > 0 {
                    isa.load_partial(row.add(l), w1)
                } else {
                    isa.zero()
                };
                (b0, b1)
            }
        };
        for (r, acc) in acc.iter_mut().enumerate() {
            // Safety: r < R and p < k: inside A (the caller's guarantee).
            let av = isa.splat(unsafe { *pa.add(r * lda + p) });
            acc[0] = isa.fma(av, b0, acc[0]);
            acc[1] = isa.fma(av, b1, acc[1]);
        }
    }
    acc
}

impl GemmPackedOp<'_> {
    /// Computes and stores the block of `R` rows from row `i`, columns `j..`.
    #[inline(always)]
    fn rows<I: Isa, const R: usize>(&mut self, isa: I, i: usize, j: usize, w: (usize, usize)) {
        let PackedDims { k, m, .. } = self.d;
        let l = I::LANES;
        let full = w.0 == l && w.1 == l;
        // Safety: i + R <= n rows of A at stride lda >= k are inside `a`
        // (checked by the caller of the op); row p of B has m values from
        // p m and columns j..j + w0 + w1 are inside it.
        let acc = unsafe {
            let (pa, pb) = (self.a.as_ptr().add(i * self.lda), self.b.as_ptr().add(j));
            if full {
                block::<I, R, true>(isa, pa, self.lda, pb, m, k, w)
            } else {
                block::<I, R, false>(isa, pa, self.lda, pb, m, k, w)
            }
        };
        let beta = isa.splat(self.beta);
        let pc = self.c.as_mut_ptr();
        for (r, acc) in acc.iter().enumerate() {
            // Safety: row i + r of C (stride ldc >= m) has m values; the same
            // lane counts as the loads of B bound the stores.
            unsafe {
                let row = pc.add((i + r) * self.ldc + j);
                for (h, w) in [(0usize, w.0), (1, w.1)] {
                    if w == 0 {
                        continue;
                    }
                    let dst = row.add(h * l);
                    let mut v = acc[h];
                    if self.beta != 0.0 {
                        let old = if w == l { isa.load(dst) } else { isa.load_partial(dst, w) };
                        v = isa.fma(beta, old, v);
                    }
                    if w == l { isa.store(dst, v) } else { isa.store_partial(dst, v, w) }
                }
            }
        }
    }
}

impl SimdOp for GemmPackedOp<'_> {
    type Output = ();
    #[inline(always)]
    fn run<I: Isa>(mut self, isa: I) {
        let PackedDims { n, m, .. } = self.d;
        let l = I::LANES;
        let mut i = 0;
        while i < n {
            let nr = (n - i).min(MR);
            let mut j = 0;
            while j < m {
                let w = ((m - j).min(l), (m - j).saturating_sub(l).min(l));
                match nr {
                    6 => self.rows::<I, 6>(isa, i, j, w),
                    5 => self.rows::<I, 5>(isa, i, j, w),
                    4 => self.rows::<I, 4>(isa, i, j, w),
                    3 => self.rows::<I, 3>(isa, i, j, w),
                    2 => self.rows::<I, 2>(isa, i, j, w),
                    _ => self.rows::<I, 1>(isa, i, j, w),
                }
                j += 2 * l;
            }
            i += nr;
        }
    }
}

impl Kernels {
    /// `C[n, m] = A[n, k] B[k, m] + beta C`, row-major contiguous, no
    /// allocation (see the module doc); `beta == 0` overwrites `C`.
    pub fn gemm_packed(
        &self,
        beta: f32,
        c: &mut [f32],
        a: &[f32],
        b: &[f32],
        dims: PackedDims,
    ) -> Result<(), ShapeError> {
        dims.check(c.len(), a.len(), b.len())?;
        self.gemm_packed_strided(beta, c, dims.m, a, dims.k, b, dims)
    }

    /// [`Kernels::gemm_packed`] with the rows of `A` at stride `lda >= k`
    /// and the rows of `C` at stride `ldc >= m` (e.g. one time step of
    /// `[B, T, F]` sequences); `B` is contiguous `[k, m]`. Elements between
    /// the rows are neither read nor written.
    pub fn gemm_packed_strided(
        &self,
        beta: f32,
        c: &mut [f32],
        ldc: usize,
        a: &[f32],
        lda: usize,
        b: &[f32],
        dims: PackedDims,
    ) -> Result<(), ShapeError> {
        let op = "gemm_packed_strided";
        let PackedDims { n, k, m } = dims;
        if lda < k {
            return Err(ShapeError::Mismatch { op, what: "lda < k", left: lda, right: k });
        }
        if ldc < m {
            return Err(ShapeError::Mismatch { op, what: "ldc < m", left: ldc, right: m });
        }
        ShapeError::check_len(op, "b", ShapeError::product(op, "b", &[k, m])?, b.len())?;
        let extent = |rows: usize, ld: usize, w: usize, arg: &'static str| -> Result<usize, ShapeError> {
            if rows == 0 || w == 0 {
                return Ok(0);
            }
            (rows - 1).checked_mul(ld).and_then(|v| v.checked_add(w)).ok_or(ShapeError::Overflow { op, arg })
        };
        let (na, nc) = (extent(n, lda, k, "a")?, extent(n, ldc, m, "c")?);
        if a.len() < na {
            return Err(ShapeError::Len { op, arg: "a", expected: na, got: a.len() });
        }
        if c.len() < nc {
            return Err(ShapeError::Len { op, arg: "c", expected: nc, got: c.len() });
        }
        if n == 0 || m == 0 {
            return Ok(());
        }
        if self.tier() == Tier::Scalar || k == 0 {
            // With k = 0, A may be empty whatever lda is (its extent is 0):
            // C is only scaled, and no row of A is sliced or pointed at.
            for i in 0..n {
                let ci = &mut c[i * ldc..i * ldc + m];
                let ai = if k == 0 { &[][..] } else { &a[i * lda..i * lda + k] };
                gemm_packed_ref(beta, ci, ai, b, PackedDims { n: 1, k, m });
            }
        } else {
            self.simd(GemmPackedOp { beta, c, ldc, a, lda, b, d: dims })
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

    /// k = 0 with an empty `A` at a stride: only C is scaled, on every tier
    /// (the scalar tier sliced row 1 of the empty A at 5 and panicked; the
    /// others offset a pointer past the empty slice).
    #[test]
    fn strided_with_no_inner_dimension_only_scales_c() {
        for tier in supported_tiers() {
            let kern = Kernels::for_tier(tier).unwrap();
            for (beta, want) in [(0.0f32, [0.0f32, 9.0, 0.0]), (2.0, [14.0, 9.0, 14.0])] {
                let mut c = [7.0f32, 9.0, 7.0];
                kern.gemm_packed_strided(beta, &mut c, 2, &[], 5, &[], PackedDims { n: 2, k: 0, m: 1 }).unwrap();
                assert_eq!(c, want, "{tier} beta {beta}");
            }
        }
    }

    #[test]
    fn integer_cases_are_exact_for_all_small_shapes() {
        let mut rng = Rng::new(6);
        for tier in supported_tiers() {
            let kern = Kernels::for_tier(tier).unwrap();
            for n in 0..7 {
                for k in [0usize, 1, 3, 8] {
                    for m in [0usize, 1, 5, 8, 15, 16, 17, 31, 32, 33, 48, 64, 127, 128, 129, 200, 300] {
                        let d = PackedDims { n, k, m };
                        let a: Vec<f32> = rng.ints(n * k, -3, 3).iter().map(|&v| v as f32).collect();
                        let b: Vec<f32> = rng.ints(k * m, -3, 3).iter().map(|&v| v as f32).collect();
                        let c0: Vec<f32> = rng.ints(n * m, -3, 3).iter().map(|&v| v as f32).collect();
                        for beta in [0.0f32, 1.0, -2.0] {
                            let mut want = c0.clone();
                            gemm_packed_ref(beta, &mut want, &a, &b, d);
                            let mut got = if beta == 0.0 { vec![f32::NAN; n * m] } else { c0.clone() };
                            kern.gemm_packed(beta, &mut got, &a, &b, d).unwrap();
                            assert_eq!(got, want, "{tier} n={n} k={k} m={m} beta={beta}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn strided_rows_match_contiguous_and_leave_gaps_alone() {
        let mut rng = Rng::new(8);
        let (n, k, m, lda, ldc) = (5usize, 19usize, 37usize, 23usize, 41usize);
        let a = rng.vec_f32((n - 1) * lda + k, -1.0, 1.0);
        let b = rng.vec_f32(k * m, -1.0, 1.0);
        let ac: Vec<f32> = (0..n).flat_map(|i| a[i * lda..i * lda + k].to_vec()).collect();
        for tier in supported_tiers() {
            let kern = Kernels::for_tier(tier).unwrap();
            let mut want = vec![0.5f32; n * m];
            kern.gemm_packed(1.0, &mut want, &ac, &b, PackedDims { n, k, m }).unwrap();
            let mut c = vec![0.5f32; (n - 1) * ldc + m];
            kern.gemm_packed_strided(1.0, &mut c, ldc, &a, lda, &b, PackedDims { n, k, m }).unwrap();
            for i in 0..n {
                assert_eq!(&c[i * ldc..i * ldc + m], &want[i * m..(i + 1) * m], "{tier} row {i}");
                if i + 1 < n {
                    assert!(c[i * ldc + m..(i + 1) * ldc].iter().all(|&v| v == 0.5), "{tier}: a gap was written");
                }
            }
        }
        let k0 = crate::kernels();
        assert!(
            k0.gemm_packed_strided(0.0, &mut [0.0; 10], 1, &[0.0; 10], 3, &[0.0; 6], PackedDims { n: 2, k: 3, m: 2 })
                .is_err()
        );
        assert!(
            k0.gemm_packed_strided(0.0, &mut [0.0; 3], 2, &[0.0; 10], 3, &[0.0; 6], PackedDims { n: 2, k: 3, m: 2 })
                .is_err()
        );
    }

    #[test]
    fn lengths_are_checked() {
        let e = crate::kernels()
            .gemm_packed(0.0, &mut [0.0; 6], &[0.0; 6], &[0.0; 5], PackedDims { n: 2, k: 3, m: 2 })
            .unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "gemm_packed", arg: "b", expected: 6, got: 5 });
    }

    proptest! {
        /// The strided product on every tier against the f64 reference of
        /// the same rows, `atol + rtol*|ref|`, over more rows than one
        /// microkernel block (6), so that later blocks must start at row
        /// `i * lda` of `A` (a block starting at `i * k` passed every other
        /// test: they have `lda = k` or at most 6 rows); the gaps between
        /// rows of `C` are left alone.
        #[test]
        fn strided_matches_f64_reference_on_every_tier(
            n in 0usize..20, k in 1usize..40, m in 1usize..70, pad_a in 0usize..5, pad_c in 0usize..5,
            accumulate in any::<bool>(), seed in any::<u64>(),
        ) {
            let mut rng = Rng::new(seed);
            let (lda, ldc) = (k + pad_a, m + pad_c);
            let a = rng.vec_f32(n * lda, -1.0, 1.0);
            let b = rng.vec_f32(k * m, -1.0, 1.0);
            let c0 = rng.vec_f32(n * ldc, -1.0, 1.0);
            let beta = if accumulate { 1.0f32 } else { 0.0 };
            let up = |v: &[f32]| v.iter().map(|&x| x as f64).collect::<Vec<f64>>();
            let b64 = up(&b);
            let mut want = vec![0.0f64; n * m];
            for i in 0..n {
                want[i * m..(i + 1) * m].copy_from_slice(&up(&c0[i * ldc..i * ldc + m]));
                let d = PackedDims { n: 1, k, m };
                gemm_packed_ref(beta as f64, &mut want[i * m..(i + 1) * m], &up(&a[i * lda..i * lda + k]), &b64, d);
            }
            for tier in supported_tiers() {
                let mut c = c0.clone();
                Kernels::for_tier(tier).unwrap().gemm_packed_strided(beta, &mut c, ldc, &a, lda, &b, PackedDims { n, k, m }).unwrap();
                let rows: Vec<f32> = (0..n).flat_map(|i| c[i * ldc..i * ldc + m].to_vec()).collect();
                check_close(&format!("{tier}"), &rows, &want, 2e-7 * (k as f64 + 2.0), 1e-6).map_err(TestCaseError::fail)?;
                for i in 0..n {
                    prop_assert_eq!(&c[i * ldc + m..(i + 1) * ldc], &c0[i * ldc + m..(i + 1) * ldc], "{} gap after row {}", tier, i);
                }
            }
        }

        #[test]
        fn matches_f64_reference_on_every_tier(n in 0usize..12, k in 0usize..80, m in 0usize..300, seed in any::<u64>()) {
            let mut rng = Rng::new(seed);
            let d = PackedDims { n, k, m };
            let (a, b) = (rng.vec_f32(n * k, -1.0, 1.0), rng.vec_f32(k * m, -1.0, 1.0));
            let (a64, b64): (Vec<f64>, Vec<f64>) = (a.iter().map(|&v| v as f64).collect(), b.iter().map(|&v| v as f64).collect());
            let mut want = vec![0.0f64; n * m];
            gemm_packed_ref(0.0, &mut want, &a64, &b64, d);
            for tier in supported_tiers() {
                let mut got = vec![f32::NAN; n * m];
                Kernels::for_tier(tier).unwrap().gemm_packed(0.0, &mut got, &a, &b, d).unwrap();
                check_close(&format!("{tier}"), &got, &want, 2e-7 * (k as f64 + 1.0), 1e-6).map_err(TestCaseError::fail)?;
            }
        }
    }
}
