//! Batched int8 products: `y[n, m] = relu?(x[n, k] . Bt + bias + beta y)`
//! for `n` input rows (the avatars of a batched step), each row computed
//! exactly as [`Kernels::gemv_t_i8`] / [`Kernels::gemv_t_i8_fused`] compute
//! it alone (its own input quantisation, the same integers and f32
//! operations), so a batched int8 step equals the single int8 steps bit for
//! bit. On AVX2 the rows run in blocks of 4: each weight vector is
//! loaded once per block and feeds `ROWS` rows (at most 32 multiply-adds
//! per cycle on the two integer multiply ports, twice an f32 FMA GEMM's 16;
//! about 22 measured on Zen 3).
//!
//! The rows come either as one matrix ([`Kernels::gemm_t_i8`]) or one at a
//! time, each the concatenation of parts ([`Kernels::gemm_t_i8_stage`], then
//! [`Kernels::gemm_t_i8_staged`]): a batched convolution stages each
//! stream's taps straight from its ring buffer, as the single step's fused
//! product reads them, instead of gathering them into a matrix first.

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

/// How a staged row waits for its product.
#[derive(Debug, Clone, Copy, Default)]
enum Staged {
    /// Not staged since the last product.
    #[default]
    No,
    /// A non-finite input: the row's outputs are NaN.
    Nan,
    /// All inputs 0: the row's outputs are `epilogue(beta y)`.
    Zero,
    /// Quantised (AVX2) into its `u` row.
    Quant(XQuant),
    /// Copied (other tiers, or more than one chunk) into its `f` row.
    F32,
}

/// Scratch of the batched int8 products ([`Kernels::gemm_t_i8`],
/// [`Kernels::gemm_t_i8_stage`]): the staged rows, quantised or copied. It
/// grows to the largest batch and is then reused, so steady-state calls
/// allocate nothing.
#[derive(Debug, Default, Clone)]
pub struct I8RowScratch {
    u: Vec<u8>,
    f: Vec<f32>,
    staged: Vec<Staged>,
    /// Inputs per staged row, and whether the rows were staged for AVX2.
    k: usize,
    avx2: bool,
    pending: usize,
    rows: Vec<usize>,
    xq: Vec<XQuant>,
}

impl I8RowScratch {
    /// Drops every staged row.
    fn clear_staged(&mut self) {
        if self.pending > 0 {
            self.staged.iter_mut().for_each(|s| *s = Staged::No);
            self.pending = 0;
        }
    }
}

impl Kernels {
    /// `y[n, m] = x[n, k] . Bt[k, m] + beta y`, then the epilogue, row by
    /// row exactly as [`Kernels::gemv_t_i8`] (no epilogue) or
    /// [`Kernels::gemv_t_i8_fused`] (`beta = 0`) on that row; `beta = 0`
    /// overwrites `y`. Bit-identical on every tier and to the single-row
    /// products. `scratch` holds the quantised rows between calls (any rows
    /// staged before are dropped).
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
        scratch.clear_staged();
        for r in 0..n {
            self.gemm_t_i8_stage(w, r, &[&x[r * k..(r + 1) * k]], scratch)?;
        }
        self.gemm_t_i8_staged(beta, y, w, n, ep, scratch)
    }

    /// Stages row `r` of a batched int8 product: its input `x_r[k]`, the
    /// concatenation of `parts` (e.g. a convolution's taps, read in place
    /// from a ring buffer instead of gathered), quantised exactly as the
    /// single-row product quantises it. [`Kernels::gemm_t_i8_staged`] then
    /// multiplies every staged row. Staging a row again replaces it; rows
    /// staged for another `k` must be consumed first.
    pub fn gemm_t_i8_stage(
        &self,
        w: &I8Matrix,
        r: usize,
        parts: &[&[f32]],
        sc: &mut I8RowScratch,
    ) -> Result<(), ShapeError> {
        let op = "gemm_t_i8_stage";
        w.check_chunked(op)?;
        let k = w.k;
        let total = parts.iter().try_fold(0usize, |a, p| a.checked_add(p.len()));
        ShapeError::check_len(op, "parts", k, total.unwrap_or(usize::MAX))?;
        let avx2 = cfg!(target_arch = "x86_64")
            && matches!(self.tier(), Tier::Avx2 | Tier::Avx512 | Tier::Avx512Vnni)
            && k <= w.chunk;
        if sc.pending > 0 && (sc.k != k || sc.avx2 != avx2) {
            return Err(ShapeError::Mismatch {
                op,
                what: "rows are staged for another input count or tier",
                left: sc.k,
                right: k,
            });
        }
        (sc.k, sc.avx2) = (k, avx2);
        let rows = r.checked_add(1).ok_or(ShapeError::Overflow { op, arg: "r" })?;
        if sc.staged.len() < rows {
            sc.staged.resize(rows, Staged::No);
        }
        let st = if avx2 {
            let kp = w.kp;
            let need = ShapeError::product(op, "staged rows", &[rows, kp])?;
            if sc.u.len() < need {
                sc.u.resize(need, 0);
            }
            // Safety: AVX2 is present (the tier); the parts hold `k <= kp`
            // values and the row `kp` bytes.
            unsafe { stage_avx2(parts, &mut sc.u[r * kp..rows * kp]) }
        } else {
            let need = ShapeError::product(op, "staged rows", &[rows, k])?;
            if sc.f.len() < need {
                sc.f.resize(need, 0.0);
            }
            let mut o = r * k;
            for p in parts {
                sc.f[o..o + p.len()].copy_from_slice(p);
                o += p.len();
            }
            Staged::F32
        };
        if matches!(sc.staged[r], Staged::No) {
            sc.pending += 1;
        }
        sc.staged[r] = st;
        Ok(())
    }

    /// `y[n, m] = x[n, k] . Bt[k, m] + beta y`, then the epilogue, for the
    /// rows `0..n` staged by [`Kernels::gemm_t_i8_stage`] (all of them must
    /// be; with the same `Kernels`): the same values as
    /// [`Kernels::gemm_t_i8`] on the staged inputs. Consumes every staged row.
    pub fn gemm_t_i8_staged(
        &self,
        beta: f32,
        y: &mut [f32],
        w: &I8Matrix,
        n: usize,
        ep: I8Epilogue<'_>,
        sc: &mut I8RowScratch,
    ) -> Result<(), ShapeError> {
        let op = "gemm_t_i8_staged";
        let (k, m) = (w.k, w.m);
        ShapeError::check_len(op, "y", ShapeError::product(op, "y", &[n, m])?, y.len())?;
        if let Some(b) = ep.bias {
            ShapeError::check_len(op, "bias", m, b.len())?;
        }
        if n > 0 && sc.k != k {
            return Err(ShapeError::Mismatch { op, what: "rows staged for another input count", left: sc.k, right: k });
        }
        if let Some(r) = (0..n).find(|&r| sc.staged.get(r).is_none_or(|s| matches!(s, Staged::No))) {
            return Err(ShapeError::Mismatch { op, what: "row not staged", left: r, right: n });
        }
        let e = Epilogue { bias: ep.bias, relu: ep.relu };
        if sc.avx2 && n > 0 {
            #[cfg(target_arch = "x86_64")]
            {
                match self.tier() {
                    // Safety: the tier has AVX2; `y [n, m]` and the bias are
                    // checked above; the rows 0..n are staged for `k <= chunk`.
                    Tier::Avx2 | Tier::Avx512 => unsafe { avx2::run_staged(beta, y, w, n, e, sc) },
                    // Safety: as above, and the tier has AVX-512F, VL and VNNI.
                    Tier::Avx512Vnni => unsafe { avx2::run_staged_vnni(beta, y, w, n, e, sc) },
                    _ => {
                        return Err(ShapeError::Mismatch {
                            op,
                            what: "rows staged by another tier",
                            left: 0,
                            right: 0,
                        });
                    }
                }
            }
        } else {
            for r in 0..n {
                self.gemv_t_i8_checked(beta, &mut y[r * m..(r + 1) * m], w, &[&sc.f[r * k..(r + 1) * k]], e);
            }
        }
        sc.clear_staged();
        Ok(())
    }
}

/// [`avx2::stage`] where it exists.
///
/// # Safety
///
/// As [`avx2::stage`]; never called without AVX2.
#[cfg(target_arch = "x86_64")]
unsafe fn stage_avx2(parts: &[&[f32]], u: &mut [u8]) -> Staged {
    // Safety: guaranteed by the caller.
    unsafe { avx2::stage(parts, u) }
}

/// No AVX2 on this architecture: staging copies (never called).
///
/// # Safety
///
/// None needed.
#[cfg(not(target_arch = "x86_64"))]
unsafe fn stage_avx2(_: &[&[f32]], _: &mut [u8]) -> Staged {
    Staged::No
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::super::avx2::{Dot, Madd, Vnni, finish, quantize, range};
    use super::super::{Epilogue, I8Matrix, Pieces, XQuant};
    use super::{I8RowScratch, ROWS, Staged};
    use core::arch::x86_64::*;

    /// Quantises one row (the concatenation of `parts`) into `u`, as the
    /// single-row product does: its range, then every piece at its offset.
    ///
    /// # Safety
    ///
    /// The CPU must support AVX2; the parts hold at most `u.len()` values.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn stage(parts: &[&[f32]], u: &mut [u8]) -> Staged {
        let k: usize = parts.iter().map(|p| p.len()).sum();
        // Safety: AVX2 is present.
        let (lo, hi) = unsafe { range(Pieces::new(parts, 0, k)) };
        match XQuant::from_range(lo, hi) {
            Err(()) => Staged::Nan,
            Ok(None) => Staged::Zero,
            Ok(Some(xq)) => {
                let pu = u.as_mut_ptr();
                for (off, xs) in Pieces::new(parts, 0, k) {
                    // Safety: AVX2 is present; `off + xs.len() <= k <=
                    // u.len()`. The padding `k..kp` meets zero weights (and
                    // no column sum), so whatever it holds adds 0.
                    unsafe { quantize(&xq, xs, pu.add(off)) };
                }
                Staged::Quant(xq)
            }
        }
    }

    /// The product of the staged rows `0..n` on AVX2: the rows that are all
    /// zero or hold a non-finite value settled as the single-row product
    /// settles them, the others in blocks.
    ///
    /// # Safety
    ///
    /// The CPU must support AVX2; `y [n, w.m]`, an epilogue's bias `[w.m]`
    /// (checked by the caller); rows `0..n` staged for `w.k <= w.chunk`
    /// (their `u` rows hold `w.kp` initialised bytes).
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn run_staged(
        beta: f32,
        y: &mut [f32],
        w: &I8Matrix,
        n: usize,
        ep: Epilogue<'_>,
        sc: &mut I8RowScratch,
    ) {
        // Safety: forwarded; AVX2 is what `Madd` needs.
        unsafe { run_staged_with(Madd, beta, y, w, n, ep, sc) }
    }

    /// [`run_staged`] on `vpdpbusd`.
    ///
    /// # Safety
    ///
    /// As [`run_staged`], and the CPU must support AVX-512F, VL and VNNI.
    #[target_feature(enable = "avx2,avx512f,avx512vl,avx512vnni")]
    pub(super) unsafe fn run_staged_vnni(
        beta: f32,
        y: &mut [f32],
        w: &I8Matrix,
        n: usize,
        ep: Epilogue<'_>,
        sc: &mut I8RowScratch,
    ) {
        // Safety: forwarded; the features `Vnni` needs are present.
        unsafe { run_staged_with(Vnni, beta, y, w, n, ep, sc) }
    }

    /// The body of [`run_staged`] and [`run_staged_vnni`], inlined into each.
    ///
    /// # Safety
    ///
    /// As [`run_staged`], and the CPU must support what `d` needs.
    #[inline(always)]
    unsafe fn run_staged_with<D: Dot>(
        d: D,
        beta: f32,
        y: &mut [f32],
        w: &I8Matrix,
        n: usize,
        ep: Epilogue<'_>,
        sc: &mut I8RowScratch,
    ) {
        let (m, kp) = (w.m, w.kp);
        sc.rows.clear();
        sc.xq.clear();
        for r in 0..n {
            let yr = &mut y[r * m..(r + 1) * m];
            match sc.staged[r] {
                Staged::Nan => yr.fill(f32::NAN),
                Staged::Zero => {
                    for (j, v) in yr.iter_mut().enumerate() {
                        let s = if beta == 0.0 { 0.0 } else { beta * *v };
                        *v = ep.apply(j, s);
                    }
                }
                Staged::Quant(xq) => {
                    sc.rows.push(r);
                    sc.xq.push(xq);
                }
                Staged::No | Staged::F32 => unreachable!("checked by the caller"),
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
            unsafe {
                block::<ROWS, D>(d, w, rows.map(|r| pu.add(r * kp)), &xq, rows.map(|r| py.add(r * m)), beta, &ep)
            };
            i += ROWS;
        }
        while i < sc.rows.len() {
            let r = sc.rows[i];
            // Safety: AVX2 is present; the row as above.
            unsafe { block::<1, D>(d, w, [pu.add(r * kp)], &[sc.xq[i]], [py.add(r * m)], beta, &ep) };
            i += 1;
        }
    }

    /// The outputs `0..32 n` of [`block`]'s rows (`n` as many as fit in
    /// `w.mp`) in 512-bit vectors: the same integer sums, and `finish` on
    /// each 8 of them as [`block`] does. Returns `32 n`.
    ///
    /// # Safety
    ///
    /// As [`block`], and the CPU must support AVX-512F and VNNI. Always
    /// inlined into the VNNI entry point.
    #[inline(always)]
    unsafe fn block_512<const R: usize>(
        w: &I8Matrix,
        u: [*const u8; R],
        xq: &[XQuant; R],
        y: [*mut f32; R],
        beta: f32,
        ep: &Epilogue<'_>,
    ) -> usize {
        let (mp, m, groups) = (w.mp, w.m, w.kp / 4);
        let (pq, cs, sc) = (w.q.as_ptr(), w.colsum.as_ptr(), w.scale.as_ptr());
        let mut j = 0;
        // Safety: AVX-512F and VNNI are present. Weight loads read 64 bytes
        // at (g * mp + j + 16 c) * 4 with g < kp / 4 and j + 32 <= mp:
        // inside q [kp * mp]. Input loads read u[b][4g..4g + 4] < kp.
        // Column sums (chunk 0) and scales are read at jv..jv + 8 <= mp;
        // `finish` writes y[b][jv..jv + min(8, m - jv)].
        unsafe {
            while j + 32 <= mp {
                let mut acc = [[_mm512_setzero_si512(); 2]; R];
                for g in 0..groups {
                    let w0 = _mm512_loadu_si512(pq.add((g * mp + j) * 4) as *const __m512i);
                    let w1 = _mm512_loadu_si512(pq.add((g * mp + j + 16) * 4) as *const __m512i);
                    for (b, a) in acc.iter_mut().enumerate() {
                        let xb = _mm512_set1_epi32(core::ptr::read_unaligned(u[b].add(4 * g) as *const i32));
                        a[0] = _mm512_dpbusd_epi32(a[0], xb, w0);
                        a[1] = _mm512_dpbusd_epi32(a[1], xb, w1);
                    }
                }
                for (b, a) in acc.iter().enumerate() {
                    for (c, &av) in a.iter().enumerate() {
                        let halves = [_mm512_castsi512_si256(av), _mm512_extracti64x4_epi64::<1>(av)];
                        for (h, &ah) in halves.iter().enumerate() {
                            let jv = j + 16 * c + 8 * h;
                            if jv < m {
                                finish(
                                    ah,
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
                }
                j += 32;
            }
        }
        j
    }

    /// `R` rows against all of `w`: for each 16 (then 8) outputs, `2 R`
    /// (`R`) accumulators over all input groups, then `finish` per row and
    /// vector, as the single-row kernel does.
    ///
    /// # Safety
    ///
    /// The CPU must support AVX2 and what `d` needs; `u[b]` holds `w.kp`
    /// initialised bytes (the quantised row, then any padding) and `y[b]`
    /// `w.m` writable values, distinct rows; an epilogue's bias holds `w.m`
    /// values. Always inlined into the target-feature entry points.
    #[inline(always)]
    unsafe fn block<const R: usize, D: Dot>(
        d: D,
        w: &I8Matrix,
        u: [*const u8; R],
        xq: &[XQuant; R],
        y: [*mut f32; R],
        beta: f32,
        ep: &Epilogue<'_>,
    ) {
        let (mp, m, groups) = (w.mp, w.m, w.kp / 4);
        let (pq, cs, sc) = (w.q.as_ptr(), w.colsum.as_ptr(), w.scale.as_ptr());
        // Safety: as the function's contract; 512-bit vectors first where
        // `d`'s entry point enables them.
        let mut j = if D::WIDE { unsafe { block_512::<R>(w, u, xq, y, beta, ep) } } else { 0 };
        // Safety: AVX2 is present. Weight loads read 32 bytes at
        // (g * mp + j) * 4 with g < kp / 4 and j + 8 <= mp: inside q [kp *
        // mp]. Input loads read u[b][4g..4g + 4] < kp. Column sums (chunk 0)
        // and scales are read at j..j + 8 <= mp; `finish` writes
        // y[b][j..j + min(8, m - j)].
        unsafe {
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
                    $acc = d.dot($acc, $xb, $wv)
                };
            }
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

    /// Rows staged from parts (in any order, one staged twice) give exactly
    /// the product of the gathered rows, on every tier; a product consumes
    /// them.
    #[test]
    fn staged_parts_equal_the_gathered_rows_bit_for_bit() {
        let mut rng = Rng::new(47);
        for (n, k, m) in [(1usize, 5usize, 3usize), (6, 17, 8), (9, 192, 64), (5, 201, 40)] {
            let w = I8Matrix::quantize(&rng.vec_f32(k * m, -0.7, 0.7), GemvTDims { k, m }).unwrap();
            let mut x = rng.vec_f32(n * k, -2.0, 3.0);
            if n >= 5 {
                x[k..2 * k].fill(0.0);
                x[3 * k + k / 2] = f32::NAN;
            }
            let bias = rng.vec_f32(m, -1.0, 1.0);
            let ep = I8Epilogue { bias: Some(&bias), relu: true };
            for kern in Kernels::all_supported() {
                let mut sc = I8RowScratch::default();
                let mut want = vec![0.0f32; n * m];
                kern.gemm_t_i8(0.0, &mut want, &w, &x, n, ep, &mut sc).unwrap();
                // A wrong row first, replaced below.
                kern.gemm_t_i8_stage(&w, n - 1, &[&vec![9.0; k]], &mut sc).unwrap();
                for r in (0..n).rev() {
                    let row = &x[r * k..(r + 1) * k];
                    let (a, b) = (rng.int(0, k), rng.int(0, k));
                    let (a, b) = (a.min(b), a.max(b));
                    kern.gemm_t_i8_stage(&w, r, &[&row[..a], &[], &row[a..b], &row[b..]], &mut sc).unwrap();
                }
                let mut got = vec![7.0f32; n * m];
                kern.gemm_t_i8_staged(0.0, &mut got, &w, n, ep, &mut sc).unwrap();
                for (i, (g, v)) in got.iter().zip(&want).enumerate() {
                    assert!(g == v || (g.is_nan() && v.is_nan()), "{} n{n} k{k} m{m} at {i}: {g} vs {v}", kern.tier());
                }
                let e = kern.gemm_t_i8_staged(0.0, &mut got, &w, n, ep, &mut sc).unwrap_err();
                assert!(e.to_string().contains("row not staged"), "consumed: {e}");
            }
        }
    }

    #[test]
    fn staging_errors_are_named() {
        let k = crate::kernels();
        let w = I8Matrix::quantize(&[0.5f32; 12], GemvTDims { k: 3, m: 4 }).unwrap();
        let w5 = I8Matrix::quantize(&[0.5f32; 20], GemvTDims { k: 5, m: 4 }).unwrap();
        let mut sc = I8RowScratch::default();
        let e = k.gemm_t_i8_stage(&w, 0, &[&[1.0; 2]], &mut sc).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "gemm_t_i8_stage", arg: "parts", expected: 3, got: 2 });
        k.gemm_t_i8_stage(&w, 1, &[&[1.0], &[2.0, 3.0]], &mut sc).unwrap();
        let e = k.gemm_t_i8_staged(0.0, &mut [0.0; 8], &w, 2, I8Epilogue::default(), &mut sc).unwrap_err();
        assert!(e.to_string().contains("row not staged (0 vs 2)"), "{e}");
        let e = k.gemm_t_i8_stage(&w5, 0, &[&[1.0; 5]], &mut sc).unwrap_err();
        assert!(e.to_string().contains("another input count"), "{e}");
        let e = k.gemm_t_i8_staged(0.0, &mut [0.0; 8], &w5, 2, I8Epilogue::default(), &mut sc).unwrap_err();
        assert!(e.to_string().contains("another input count"), "{e}");
        k.gemm_t_i8_stage(&w, 0, &[&[1.0; 3]], &mut sc).unwrap();
        let e = k.gemm_t_i8_staged(0.0, &mut [0.0; 7], &w, 2, I8Epilogue::default(), &mut sc).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "gemm_t_i8_staged", arg: "y", expected: 8, got: 7 });
        let mut y = [0.0f32; 8];
        k.gemm_t_i8_staged(0.0, &mut y, &w, 2, I8Epilogue::default(), &mut sc).unwrap();
        assert!(y.iter().all(|v| *v > 0.0), "{y:?}");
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
