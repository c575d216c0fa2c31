//! Batched int8 products: `y[n, m] = relu?(x[n, k] . Bt + bias + beta y)`
//! for `n` input rows (the avatars of a batched step), each row computed
//! exactly as [`Kernels::gemv_t_i8`] / [`Kernels::gemv_t_i8_fused`] compute
//! it alone (its own input quantisation, the same integers and f32
//! operations), so a batched int8 step equals the single int8 steps bit for
//! bit. On AVX2 the rows run in blocks of 4: each weight vector is
//! loaded once per block and feeds `ROWS` rows, so the integer multiply
//! ports, not the loads, bound the product (32 multiply-adds per cycle at
//! best, twice an f32 FMA GEMM's 16).

use super::{Epilogue, I8Matrix, XQuant};
use crate::error::ShapeError;
use crate::{Kernels, Tier};

/// Rows per block of the AVX2 kernel (4 rows x 16 outputs: 8 accumulators).
pub(super) const ROWS: usize = 4;

/// What follows a batched product: `y += bias` (`[m]`), then the ReLU if
/// asked (NaN stays NaN, as `relu_ref`).
#[derive(Debug, Clone, Copy, Default)]
pub struct I8Epilogue<'a> {
    /// Added to every row, `[m]`.
    pub bias: Option<&'a [f32]>,
    /// `max(0, y)` after the bias.
    pub relu: bool,
}

/// Scratch of [`Kernels::gemm_t_i8`]: the quantised rows and their
/// quantisation. It grows to the largest batch and is then reused, so
/// steady-state calls allocate nothing.
#[derive(Debug, Default, Clone)]
pub struct I8RowScratch {
    u: Vec<u8>,
    rows: Vec<usize>,
    xq: Vec<XQuant>,
}

impl Kernels {
    /// `y[n, m] = x[n, k] . Bt[k, m] + beta y`, then the epilogue, row by
    /// row exactly as [`Kernels::gemv_t_i8`] (no epilogue) or
    /// [`Kernels::gemv_t_i8_fused`] (`beta = 0`) on that row; `beta = 0`
    /// overwrites `y`. Bit-identical on every tier and to the single-row
    /// products. `scratch` holds the quantised rows between calls.
    #[allow(clippy::too_many_arguments)]
    pub fn gemm_t_i8(
        &self,
        beta: f32,
        y: &mut [f32],
        w: &I8Matrix,
        x: &[f32],
        n: usize,
        ep: I8Epilogue<'_>,
        scratch: &mut I8RowScratch,
    ) -> Result<(), ShapeError> {
        let op = "gemm_t_i8";
        let (k, m) = (w.k, w.m);
        ShapeError::check_len(op, "x", ShapeError::product(op, "x", &[n, k])?, x.len())?;
        ShapeError::check_len(op, "y", ShapeError::product(op, "y", &[n, m])?, y.len())?;
        if let Some(b) = ep.bias {
            ShapeError::check_len(op, "bias", m, b.len())?;
        }
        let e = Epilogue { bias: ep.bias, relu: ep.relu };
        #[cfg(target_arch = "x86_64")]
        if matches!(self.tier(), Tier::Avx2 | Tier::Avx512) && k <= w.chunk && m > 0 {
            // Safety: a `Kernels` of these tiers exists only if AVX2 was
            // detected; the lengths are checked above; one chunk holds `k`.
            unsafe { avx2::gemm_rows(beta, y, w, x, n, e, scratch) };
            return Ok(());
        }
        let _ = scratch;
        for r in 0..n {
            self.gemv_t_i8_checked(beta, &mut y[r * m..(r + 1) * m], w, &[&x[r * k..(r + 1) * k]], e);
        }
        Ok(())
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::super::avx2::{finish, quantize, range};
    use super::super::{Epilogue, I8Matrix, Pieces, XQuant};
    use super::{I8RowScratch, ROWS};
    use core::arch::x86_64::*;

    /// The whole batched product on AVX2: quantise every row (as the
    /// single-row product does), settle the rows that are all zero or hold
    /// a non-finite value as it does, then run the others in blocks.
    ///
    /// # Safety
    ///
    /// The CPU must support AVX2; `x [n, w.k]`, `y [n, w.m]`, an epilogue's
    /// bias `[w.m]` (checked by the caller); `w.k <= w.chunk` (one chunk).
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn gemm_rows(
        beta: f32,
        y: &mut [f32],
        w: &I8Matrix,
        x: &[f32],
        n: usize,
        ep: Epilogue<'_>,
        sc: &mut I8RowScratch,
    ) {
        let (k, m, kp) = (w.k, w.m, w.kp);
        if sc.u.len() < n * kp {
            sc.u.resize(n * kp, 0);
        }
        sc.rows.clear();
        sc.xq.clear();
        for r in 0..n {
            let xr = &x[r * k..(r + 1) * k];
            let yr = &mut y[r * m..(r + 1) * m];
            // Safety: AVX2 is present.
            let (lo, hi) = unsafe { range(Pieces::new(&[xr], 0, k)) };
            match XQuant::from_range(lo, hi) {
                Err(()) => yr.fill(f32::NAN),
                Ok(None) => {
                    for (j, v) in yr.iter_mut().enumerate() {
                        let s = if beta == 0.0 { 0.0 } else { beta * *v };
                        *v = ep.apply(j, s);
                    }
                }
                Ok(Some(xq)) => {
                    let u = &mut sc.u[r * kp..(r + 1) * kp];
                    // Safety: AVX2 is present; `u` holds `kp >= k` bytes.
                    // Its padding `k..kp` meets zero weights (and no
                    // column sum), so whatever it holds adds 0.
                    unsafe { quantize(&xq, xr, u.as_mut_ptr()) };
                    sc.rows.push(r);
                    sc.xq.push(xq);
                }
            }
        }
        let (pu, py) = (sc.u.as_ptr(), y.as_mut_ptr());
        let mut i = 0;
        // The rows listed are < n, so their `u` rows (kp initialised bytes
        // of the Vec) and `y` rows (m values) lie inside the buffers, and
        // the rows of one block are distinct.
        while i + ROWS <= sc.rows.len() {
            let rows: [usize; ROWS] = core::array::from_fn(|b| sc.rows[i + b]);
            let xq: [XQuant; ROWS] = core::array::from_fn(|b| sc.xq[i + b]);
            // Safety: AVX2 is present; the rows as above.
            unsafe { block::<ROWS>(w, rows.map(|r| pu.add(r * kp)), &xq, rows.map(|r| py.add(r * m)), beta, &ep) };
            i += ROWS;
        }
        while i < sc.rows.len() {
            let r = sc.rows[i];
            // Safety: AVX2 is present; the row as above.
            unsafe { block::<1>(w, [pu.add(r * kp)], &[sc.xq[i]], [py.add(r * m)], beta, &ep) };
            i += 1;
        }
    }

    /// `R` rows against all of `w`: for each 16 (then 8) outputs, `2 R`
    /// (`R`) accumulators over all input groups, then `finish` per row and
    /// vector, as the single-row kernel does.
    ///
    /// # Safety
    ///
    /// The CPU must support AVX2; `u[b]` holds `w.kp` initialised bytes (the
    /// quantised row, then any padding) and
    /// `y[b]` `w.m` writable values, distinct rows; an epilogue's bias holds
    /// `w.m` values.
    #[target_feature(enable = "avx2")]
    unsafe fn block<const R: usize>(
        w: &I8Matrix,
        u: [*const u8; R],
        xq: &[XQuant; R],
        y: [*mut f32; R],
        beta: f32,
        ep: &Epilogue<'_>,
    ) {
        let (mp, m, groups) = (w.mp, w.m, w.kp / 4);
        let (pq, cs, sc) = (w.q.as_ptr(), w.colsum.as_ptr(), w.scale.as_ptr());
        // Safety: AVX2 is present. Weight loads read 32 bytes at
        // (g * mp + j) * 4 with g < kp / 4 and j + 8 <= mp: inside q [kp *
        // mp]. Input loads read u[b][4g..4g + 4] < kp. Column sums (chunk 0)
        // and scales are read at j..j + 8 <= mp; `finish` writes
        // y[b][j..j + min(8, m - j)].
        unsafe {
            let ones = _mm256_set1_epi16(1);
            macro_rules! xg {
                ($b:expr, $g:expr) => {
                    _mm256_set1_epi32(core::ptr::read_unaligned(u[$b].add(4 * $g) as *const i32))
                };
            }
            macro_rules! wg {
                ($g:expr, $j:expr) => {
                    _mm256_loadu_si256(pq.add((($g) * mp + $j) * 4) as *const __m256i)
                };
            }
            macro_rules! mac {
                ($acc:expr, $xb:expr, $wv:expr) => {
                    $acc = _mm256_add_epi32($acc, _mm256_madd_epi16(_mm256_maddubs_epi16($xb, $wv), ones))
                };
            }
            let mut j = 0;
            while j + 16 <= mp {
                let mut acc = [[_mm256_setzero_si256(); 2]; R];
                for g in 0..groups {
                    let (w0, w1) = (wg!(g, j), wg!(g, j + 8));
                    for (b, a) in acc.iter_mut().enumerate() {
                        let xb = xg!(b, g);
                        mac!(a[0], xb, w0);
                        mac!(a[1], xb, w1);
                    }
                }
                for (b, a) in acc.iter().enumerate() {
                    for (v, av) in a.iter().enumerate() {
                        let jv = j + 8 * v;
                        if jv < m {
                            finish(
                                *av,
                                &xq[b],
                                cs.add(jv),
                                sc.add(jv),
                                y[b].add(jv),
                                beta,
                                (m - jv).min(8),
                                jv,
                                Some(ep),
                            );
                        }
                    }
                }
                j += 16;
            }
            if j < mp {
                let mut acc = [_mm256_setzero_si256(); R];
                for g in 0..groups {
                    let w0 = wg!(g, j);
                    for (b, a) in acc.iter_mut().enumerate() {
                        mac!(*a, xg!(b, g), w0);
                    }
                }
                for (b, a) in acc.iter().enumerate() {
                    if j < m {
                        finish(*a, &xq[b], cs.add(j), sc.add(j), y[b].add(j), beta, (m - j).min(8), j, Some(ep));
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gemv_t::GemvTDims;
    use dram_testing::Rng;

    /// Every tier, every row equal to the single-row product bit for bit:
    /// shapes around the block sizes (rows 1..9 past multiples of ROWS,
    /// outputs past 8 and 16, inputs not a multiple of 4), with rows that
    /// are all zero or hold a NaN among the others, `beta` 0 and not, with
    /// and without the bias and ReLU.
    #[test]
    fn every_row_equals_the_single_row_product_bit_for_bit() {
        let mut rng = Rng::new(31);
        let mut scratch = I8RowScratch::default();
        for (n, k, m) in [(1usize, 5usize, 3usize), (4, 17, 8), (5, 64, 16), (7, 192, 64), (9, 201, 40), (3, 0, 9)] {
            let bt = rng.vec_f32(k * m, -0.7, 0.7);
            let w = I8Matrix::quantize(&bt, GemvTDims { k, m }).unwrap();
            let mut x = rng.vec_f32(n * k, -2.0, 3.0);
            if n >= 5 && k > 0 {
                x[k..2 * k].fill(0.0); // row 1 all zero
                x[3 * k + k / 2] = f32::NAN; // row 3 NaN
            }
            let bias = rng.vec_f32(m, -1.0, 1.0);
            let y0 = rng.vec_f32(n * m, -1.0, 1.0);
            for (beta, with_bias, relu) in
                [(0.0f32, true, true), (1.0, false, false), (0.5, true, false), (0.0, false, true)]
            {
                let ep = I8Epilogue { bias: with_bias.then_some(&bias[..]), relu };
                for kern in Kernels::all_supported() {
                    let mut want = y0.clone();
                    for r in 0..n {
                        let e = Epilogue { bias: ep.bias, relu };
                        kern.gemv_t_i8_checked(beta, &mut want[r * m..(r + 1) * m], &w, &[&x[r * k..(r + 1) * k]], e);
                    }
                    let mut got = if beta == 0.0 { vec![7.0f32; n * m] } else { y0.clone() };
                    // Garbage in the scratch: the padding must be written, not inherited.
                    scratch.u.clear();
                    scratch.u.resize(n * k.div_ceil(4) * 4 + 64, 0x7f);
                    kern.gemm_t_i8(beta, &mut got, &w, &x, n, ep, &mut scratch).unwrap();
                    for (i, (g, v)) in got.iter().zip(&want).enumerate() {
                        assert!(
                            g == v || (g.is_nan() && v.is_nan()),
                            "{} n{n} k{k} m{m} beta {beta} at {i}: {g} vs {v}",
                            kern.tier()
                        );
                    }
                }
            }
            // The single-row products themselves against the reference (no epilogue).
            let mut want = vec![0.0f32; m];
            crate::int8::gemv_t_i8_ref(0.0, &mut want, &w, &x[..k]);
            let mut got = vec![0.0f32; n * m];
            crate::kernels().gemm_t_i8(0.0, &mut got, &w, &x, n, I8Epilogue::default(), &mut scratch).unwrap();
            assert_eq!(&got[..m], &want[..]);
        }
    }

    #[test]
    fn lengths_are_checked() {
        let w = I8Matrix::quantize(&[0.5f32; 12], GemvTDims { k: 3, m: 4 }).unwrap();
        let k = crate::kernels();
        let mut sc = I8RowScratch::default();
        let e = k.gemm_t_i8(0.0, &mut [0.0; 8], &w, &[1.0; 5], 2, I8Epilogue::default(), &mut sc).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "gemm_t_i8", arg: "x", expected: 6, got: 5 });
        let e = k.gemm_t_i8(0.0, &mut [0.0; 7], &w, &[1.0; 6], 2, I8Epilogue::default(), &mut sc).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "gemm_t_i8", arg: "y", expected: 8, got: 7 });
        let bad = I8Epilogue { bias: Some(&[0.0; 3]), relu: false };
        let e = k.gemm_t_i8(0.0, &mut [0.0; 8], &w, &[1.0; 6], 2, bad, &mut sc).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "gemm_t_i8", arg: "bias", expected: 4, got: 3 });
    }
}
