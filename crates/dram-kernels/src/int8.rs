//! Int8 weights for the per-frame path: [`I8Matrix`], a transposed weight
//! `Bt = W^T [k, m]` quantised per output, and [`Kernels::gemv_t_i8`],
//! `y[m] = x[k] . Bt + beta y` computed with integer dot products.
//!
//! A quarter of the bytes of f32 weights: a paper-preset DRAM-TCN's 1.3 MB
//! become 0.33 MB and fit a 512 KiB L2, and the products run on integer
//! multiply-adds (`vpmaddubsw` + `vpmaddwd`, 32 multiply-adds in three
//! instructions on AVX2) instead of converting every weight to f32.
//!
//! # Arithmetic
//!
//! - **Weights**, per output `j`: `s_j = max_p |Bt[p, j]| / 127`,
//!   `q[p, j] = round(Bt[p, j] / s_j)` in `[-127, 127]` (error at most
//!   `s_j / 2` per weight).
//! - **Inputs**, per call and per chunk of [`CHUNK`] inputs (one chunk for
//!   every model here): the range `[lo, hi]` of the chunk, widened to hold 0,
//!   maps to `0..=127`: `sx = (hi - lo) / 127`, zero point
//!   `z = round(-lo / sx)`, `u_p = clamp(round(x_p / sx) + z, 0, 127)`
//!   (error at most `sx` per input, `sx / 2` unless clamped; 0 is exact).
//!   Seven bits keep each pair of `u8 x i8` products inside `vpmaddubsw`'s
//!   saturating 16-bit sums (`2 * 127 * 127 < 32767`), so nothing saturates.
//! - **Sums** in exact i32: `acc_j = sum_p u_p q[p, j]`, and
//!   `y_j = f32(acc_j - z * colsum_j) * (sx * s_j) + beta * y_j`.
//!
//! So `|y_j - y_exact_j| <= sx * sum_p |Bt[p, j]| + (s_j / 2) * sum_p |x_p| +
//! k * sx * s_j` (plus f32 rounding), which the tests check. Every tier
//! computes the same integers and the same f32 operations in the same
//! order, so all tiers give bit-identical results (tested against
//! [`gemv_t_i8_ref`] in f32). A non-finite input gives NaN outputs; a
//! non-finite weight gives NaN in its output.
//!
//! Tiers: AVX2 (and the AVX-512 tier, on the same AVX2 instructions) run the
//! integer body above; the AVX-512 VNNI tier runs the same body with each
//! `vpmaddubsw` + `vpmaddwd` + `vpaddd` replaced by one `vpdpbusd` (the
//! same exact sums: with 7-bit inputs the 16-bit pair sums never
//! saturate); the scalar and portable tiers run the same arithmetic in
//! plain integer code.

mod ceiling;
mod frames;
mod rows;

pub use ceiling::{CEILING_MACS_PER_STEP, i8_dot_ceiling_ref};
pub use frames::{FrameQuant, I8Frame, frame_bytes};
pub use rows::{I8Epilogue, I8RowScratch};

use crate::error::ShapeError;
use crate::gemv_t::GemvTDims;
use crate::real::Real;
use crate::{Kernels, Tier};

/// Inputs quantised with one scale and zero point (a multiple of 4). Models
/// have at most a few hundred inputs per product, so one chunk.
pub const CHUNK: usize = 4096;

/// A transposed weight `Bt [k, m]` quantised to int8 per output (see the
/// module doc), packed for [`Kernels::gemv_t_i8`]: groups of 4 consecutive
/// inputs, within a group output-major, `q[(p/4) * mp * 4 + j * 4 + p % 4]`,
/// with `k` padded to a multiple of 4 and `m` to a multiple of 8 (padding 0).
#[derive(Debug, Clone, PartialEq)]
pub struct I8Matrix {
    k: usize,
    m: usize,
    kp: usize,
    mp: usize,
    chunk: usize,
    /// The byte offsets of the frames of a frames matrix
    /// ([`I8Matrix::quantize_frames`], [`I8Matrix::quantize_parts`]): frame
    /// `t` is inputs `frame_at[t]..frame_at[t + 1]` (each a multiple of 4);
    /// empty for others.
    frame_at: Vec<usize>,
    /// The bytes of every frame where all frames are alike (one length, one
    /// row of scales: [`I8Matrix::quantize_frames`]), else 0.
    frame_alike: usize,
    /// The inputs of each frame before padding (empty for others).
    frame_inputs: Vec<usize>,
    /// 64-byte aligned: with `mp` a multiple of 16, every 64-byte load of
    /// a group's outputs is one cache line.
    q: crate::AVec<i8>,
    /// `s_j`, `[mp]` (0 past `m`); a matrix of [`I8Matrix::quantize_parts`]
    /// has one row per frame, `[frames, mp]` (see [`I8Matrix::scale_row`]).
    scale: Vec<f32>,
    /// `sum_p q[p, j]` over each chunk's inputs, `[chunks, mp]`.
    colsum: Vec<i32>,
}

impl I8Matrix {
    /// Quantises `bt = W^T [k, m]` (row-major) per output.
    pub fn quantize(bt: &[f32], dims: GemvTDims) -> Result<I8Matrix, ShapeError> {
        Self::quantize_chunked(bt, dims, CHUNK)
    }

    /// [`I8Matrix::quantize`] with a chunk of `chunk` inputs (a multiple of 4;
    /// tests use small ones to cover several chunks).
    pub(crate) fn quantize_chunked(bt: &[f32], dims: GemvTDims, chunk: usize) -> Result<I8Matrix, ShapeError> {
        let GemvTDims { k, m } = dims;
        ShapeError::check_len("i8_quantize", "bt", ShapeError::product("i8_quantize", "bt", &[k, m])?, bt.len())?;
        debug_assert!(chunk > 0 && chunk.is_multiple_of(4));
        let (kp, mp) = (k.div_ceil(4) * 4, m.div_ceil(8) * 8);
        ShapeError::product("i8_quantize", "packed bt", &[kp, mp])?;
        let mut scale = vec![0.0f32; mp];
        for (j, s) in scale.iter_mut().enumerate().take(m) {
            let mut max = 0.0f32;
            let mut finite = true;
            for p in 0..k {
                let v = bt[p * m + j];
                finite &= v.is_finite();
                max = max.max(v.abs());
            }
            *s = if finite { max / 127.0 } else { f32::NAN };
        }
        let chunks = kp.div_ceil(chunk).max(1);
        let mut q = crate::AVec::<i8>::zeroed(kp * mp);
        let mut colsum = vec![0i32; chunks * mp];
        for p in 0..k {
            for j in 0..m {
                let s = scale[j];
                let v = if s > 0.0 { (bt[p * m + j] / s).round_ties_even().clamp(-127.0, 127.0) as i8 } else { 0 };
                q[(p / 4) * mp * 4 + j * 4 + p % 4] = v;
                colsum[(p / chunk) * mp + j] += v as i32;
            }
        }
        Ok(I8Matrix {
            k,
            m,
            kp,
            mp,
            chunk,
            frame_at: Vec::new(),
            frame_alike: 0,
            frame_inputs: Vec::new(),
            q,
            scale,
            colsum,
        })
    }

    /// The shape `k x m` of `Bt`.
    pub fn dims(&self) -> GemvTDims {
        GemvTDims { k: self.k, m: self.m }
    }

    /// The quantised weight of input `p`, output `j`.
    pub fn weight(&self, p: usize, j: usize) -> i8 {
        self.q[(p / 4) * self.mp * 4 + j * 4 + p % 4]
    }

    /// The scale `s_j` of each output, `[m]` (of frame 0, for a matrix of
    /// [`I8Matrix::quantize_parts`]; see [`I8Matrix::frame_scales`]).
    pub fn scales(&self) -> &[f32] {
        &self.scale[..self.m]
    }

    /// The offset into `scale` of chunk or frame `t`'s scales: `t * mp` where
    /// each frame has scales of its own, 0 where all share one row.
    #[inline(always)]
    pub(crate) fn scale_row(&self, t: usize) -> usize {
        if self.scale.len() > self.mp { t * self.mp } else { 0 }
    }

    /// Bytes a product reads (weights, scales and column sums).
    pub fn bytes(&self) -> usize {
        self.q.len() + 4 * (self.scale.len() + self.colsum.len())
    }
}

/// The quantisation of one chunk of inputs.
#[derive(Debug, Clone, Copy, PartialEq)]
struct XQuant {
    /// `sx`.
    step: f32,
    /// `1 / sx`.
    inv: f32,
    /// The zero point.
    zero: i32,
}

/// `v.round_ties_even()` for `0 <= v < 2^22` (a zero point, at most 127):
/// adding and taking away 2^23 rounds to the nearest integer, ties to
/// even, without the math-library call the baseline x86-64 target makes
/// for `round_ties_even`.
#[inline(always)]
fn round_small(v: f32) -> f32 {
    const SHIFT: f32 = 8_388_608.0;
    (v + SHIFT) - SHIFT
}

impl XQuant {
    /// From the chunk's range (the caller widened it to hold 0). `None`:
    /// every input is 0, or so close to it (the step under f32's smallest
    /// normal, a range under ~1.5e-36) that it is taken as 0 (its `1/step`
    /// would overflow). `Err(())`: a non-finite input.
    fn from_range(lo: f32, hi: f32) -> Result<Option<XQuant>, ()> {
        if !(lo.is_finite() && hi.is_finite()) {
            return Err(());
        }
        let width = hi - lo;
        // Finite inputs whose range passes f32's largest value: the step
        // from each end (one rounding more; every other range as before).
        let step = if width.is_finite() { width / 127.0 } else { hi / 127.0 - lo / 127.0 };
        if step < f32::MIN_POSITIVE {
            return Ok(None);
        }
        let inv = 1.0 / step;
        let zero = (round_small(-lo * inv) as i32).clamp(0, 127);
        Ok(Some(XQuant { step, inv, zero }))
    }

    #[inline(always)]
    fn quantize(&self, x: f32) -> u8 {
        ((x * self.inv).round_ties_even() as i32 + self.zero).clamp(0, 127) as u8
    }
}

/// The range of `x` widened to hold 0; NaN makes it non-finite.
fn range_scalar(x: &[f32]) -> (f32, f32) {
    let (mut lo, mut hi) = (0.0f32, 0.0f32);
    let mut nan = false;
    for &v in x {
        nan |= v.is_nan();
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if nan { (f32::NAN, f32::NAN) } else { (lo, hi) }
}

/// Reference: the arithmetic of the module doc in plain code, the final
/// scaling in `T` (`T = f32` is bit-identical to every tier). `y[m]`, `x[k]`.
pub fn gemv_t_i8_ref<T: Real>(beta: T, y: &mut [T], w: &I8Matrix, x: &[f32]) {
    let (k, m) = (w.k, w.m);
    let mut c0 = 0;
    for c in 0.. {
        let c1 = (c0 + w.chunk).min(k);
        let b = if c == 0 { beta } else { T::ONE };
        let xs = &x[c0..c1];
        let (lo, hi) = range_scalar(xs);
        match XQuant::from_range(lo, hi) {
            Err(()) => {
                y[..m].fill(T::from_f32(f32::NAN));
                return;
            }
            Ok(None) => {
                for v in &mut y[..m] {
                    *v = if b == T::ZERO { T::ZERO } else { b * *v };
                }
            }
            Ok(Some(xq)) => {
                for j in 0..m {
                    let mut acc = 0i32;
                    for (i, &v) in xs.iter().enumerate() {
                        acc += xq.quantize(v) as i32 * w.weight(c0 + i, j) as i32;
                    }
                    let t = acc - xq.zero * w.colsum[c * w.mp + j];
                    let s = T::from_f32(t as f32) * (T::from_f32(xq.step) * T::from_f32(w.scale[w.scale_row(c) + j]));
                    y[j] = if b == T::ZERO { s } else { s + b * y[j] };
                }
            }
        }
        if c1 >= k {
            return;
        }
        c0 = c1;
    }
}

/// What follows the product, after the last chunk: `y = y + bias`, then
/// `y = relu(y)` (as `relu_ref`: NaN and -0 stay).
#[derive(Debug, Clone, Copy, Default)]
struct Epilogue<'a> {
    /// `[m]`.
    bias: Option<&'a [f32]>,
    relu: bool,
}

impl Epilogue<'_> {
    /// The epilogue of output `j` on its value `v`, the f32 operations every tier does.
    #[inline(always)]
    fn apply(&self, j: usize, mut v: f32) -> f32 {
        if let Some(b) = self.bias {
            v += b[j];
        }
        if self.relu && v < 0.0 { 0.0 } else { v }
    }
}

/// What a kernel body gets for one chunk of inputs.
struct Chunk<'a> {
    /// The chunk's index (its column sums are `colsum[index * mp..]`).
    index: usize,
    /// Its first input (a multiple of the chunk size, so of 4).
    start: usize,
    /// Its number of inputs.
    len: usize,
    /// The inputs, as parts whose concatenation is `x`.
    parts: &'a [&'a [f32]],
    /// Their quantisation.
    xq: XQuant,
    /// `beta` for this chunk (1 after the first).
    beta: f32,
    /// The epilogue, `Some` on the last chunk only.
    ep: Option<Epilogue<'a>>,
}

impl<'a> Chunk<'a> {
    /// The pieces of the chunk's inputs, in order: `(offset from the
    /// chunk's first input, piece)`.
    #[inline(always)]
    fn pieces(&self) -> Pieces<'a> {
        Pieces::new(self.parts, self.start, self.start + self.len)
    }
}

/// The non-empty pieces of the concatenation of `parts` that lie in
/// `[c0, c1)`, in order, as `(offset from c0, piece)`. An iterator rather
/// than a callback, so that the loop bodies stay in the kernels' own
/// (target-feature) functions.
struct Pieces<'a> {
    parts: core::slice::Iter<'a, &'a [f32]>,
    base: usize,
    c0: usize,
    c1: usize,
}

impl<'a> Pieces<'a> {
    #[inline(always)]
    fn new(parts: &'a [&'a [f32]], c0: usize, c1: usize) -> Pieces<'a> {
        Pieces { parts: parts.iter(), base: 0, c0, c1 }
    }
}

impl<'a> Iterator for Pieces<'a> {
    type Item = (usize, &'a [f32]);

    #[inline(always)]
    fn next(&mut self) -> Option<(usize, &'a [f32])> {
        for p in self.parts.by_ref() {
            let (s, e) = (self.base, self.base + p.len());
            self.base = e;
            if e <= self.c0 || s == e {
                continue;
            }
            if s >= self.c1 {
                return None;
            }
            let (a, b) = (self.c0.max(s), self.c1.min(e));
            return Some((a - self.c0, &p[a - s..b - s]));
        }
        None
    }
}

/// What differs between the scalar and the AVX2 body of a product. The
/// methods are `inline(always)` so that they land in the tier's
/// target-feature function (`for_each_chunk` is inlined there too).
trait ChunkBody {
    /// The range of the pieces' inputs widened to hold 0, NaN if any input is NaN.
    fn range(&self, pieces: Pieces<'_>) -> (f32, f32);
    /// `y = x_chunk . Bt[chunk rows, :] (+ beta y)`, then the chunk's epilogue.
    fn run(&mut self, w: &I8Matrix, ch: &Chunk<'_>, y: &mut [f32]);
}

/// Runs `body` on every chunk of `x` (the concatenation of `parts`, `k`
/// inputs) with a non-zero range, the range from `body.range` on each
/// piece; handles the all-zero chunks (`y = beta y`) and non-finite inputs
/// (`y = NaN`) itself. Shared by the scalar and the AVX2 body.
#[inline(always)]
fn for_each_chunk(
    beta: f32,
    y: &mut [f32],
    w: &I8Matrix,
    parts: &[&[f32]],
    ep: Epilogue<'_>,
    body: &mut impl ChunkBody,
) {
    let mut c0 = 0;
    for index in 0.. {
        let c1 = (c0 + w.chunk).min(w.k);
        let b = if index == 0 { beta } else { 1.0 };
        let last = c1 >= w.k;
        let (lo, hi) = body.range(Pieces::new(parts, c0, c1));
        match XQuant::from_range(lo, hi) {
            Err(()) => {
                y[..w.m].fill(f32::NAN);
                return;
            }
            Ok(None) => {
                for (j, v) in y[..w.m].iter_mut().enumerate() {
                    let s = if b == 0.0 { 0.0 } else { b * *v };
                    *v = if last { ep.apply(j, s) } else { s };
                }
            }
            Ok(Some(xq)) => {
                let ch = Chunk { index, start: c0, len: c1 - c0, parts, xq, beta: b, ep: last.then_some(ep) };
                body.run(w, &ch, y)
            }
        }
        if last {
            return;
        }
        c0 = c1;
    }
}

/// The scalar body of every tier without AVX2: the same integers and f32
/// operations as the reference, in the packed layout.
fn gemv_t_i8_scalar(beta: f32, y: &mut [f32], w: &I8Matrix, parts: &[&[f32]], ep: Epilogue<'_>) {
    for_each_chunk(beta, y, w, parts, ep, &mut ScalarBody { u: [0u8; CHUNK] });
}

/// The scalar body: the quantised inputs of a chunk.
struct ScalarBody {
    u: [u8; CHUNK],
}

impl ChunkBody for ScalarBody {
    #[inline(always)]
    fn range(&self, pieces: Pieces<'_>) -> (f32, f32) {
        let (mut lo, mut hi) = (0.0f32, 0.0f32);
        for (_, xs) in pieces {
            let (l, h) = range_scalar(xs);
            if l.is_nan() {
                return (f32::NAN, f32::NAN);
            }
            (lo, hi) = (lo.min(l), hi.max(h));
        }
        (lo, hi)
    }

    #[inline(always)]
    fn run(&mut self, w: &I8Matrix, ch: &Chunk<'_>, y: &mut [f32]) {
        let u = &mut self.u;
        let n = ch.len;
        let np = n.div_ceil(4) * 4;
        for (off, xs) in ch.pieces() {
            for (d, &v) in u[off..].iter_mut().zip(xs) {
                *d = ch.xq.quantize(v);
            }
        }
        u[n..np].fill(0);
        scalar_chunk(w, ch, &u[..np], y);
    }
}

/// One chunk in plain integer code: `y = u . Bt[chunk rows, :] (+ beta y)`,
/// then the chunk's epilogue; `u` the chunk's quantised inputs padded to a
/// multiple of 4 (`ceil(ch.len / 4) * 4` bytes), `y [w.m]`.
#[inline(always)]
fn scalar_chunk(w: &I8Matrix, ch: &Chunk<'_>, u: &[u8], y: &mut [f32]) {
    let np = u.len();
    let mut j = 0;
    while j < w.m {
        let mut acc = [0i32; 8];
        for g in 0..np / 4 {
            let row = &w.q[((ch.start / 4 + g) * w.mp + j) * 4..][..32];
            let xg = &u[4 * g..4 * g + 4];
            for (a, wq) in acc.iter_mut().zip(row.chunks_exact(4)) {
                *a += xg.iter().zip(wq).map(|(&xu, &wv)| xu as i32 * wv as i32).sum::<i32>();
            }
        }
        for (l, &a) in acc.iter().enumerate().take(w.m - j) {
            let t = a - ch.xq.zero * w.colsum[ch.index * w.mp + j + l];
            let s = t as f32 * (ch.xq.step * w.scale[w.scale_row(ch.index) + j + l]);
            let v = if ch.beta == 0.0 { s } else { s + ch.beta * y[j + l] };
            y[j + l] = match &ch.ep {
                Some(ep) => ep.apply(j + l, v),
                None => v,
            };
        }
        j += 8;
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{CHUNK, Chunk, ChunkBody, Epilogue, I8Matrix, Pieces, XQuant};
    use core::arch::x86_64::*;

    /// The integer step of every int8 body: `acc + sum over the 4 bytes of
    /// each i32 lane of x (u8) times w (i8)`. [`Madd`] on AVX2, [`Vnni`] on
    /// AVX-512 VNNI: the same exact sums (the inputs are at most 127, so
    /// `vpmaddubsw`'s 16-bit pair sums, at most `2 * 127 * 127`, never
    /// saturate).
    ///
    /// A body generic over `Dot` is `inline(always)` and entered through
    /// one `#[target_feature]` function per implementation, which enables
    /// the instructions its `dot` uses.
    pub(in crate::int8) trait Dot: Copy {
        /// Whether `dot` is one instruction whose latency chains every
        /// step on its accumulator (bodies then keep more accumulators).
        const FUSED: bool;
        /// Whether the bodies run 512-bit vectors (`vpdpbusd` on `zmm`)
        /// before the 256-bit ones: only the VNNI entry points, which
        /// enable AVX-512F, instantiate a `Dot` that says so.
        const WIDE: bool;
        /// # Safety
        ///
        /// The CPU must support the implementation's instructions (and the
        /// caller be compiled with them, to inline it).
        unsafe fn dot(self, acc: __m256i, x: __m256i, w: __m256i) -> __m256i;
    }

    /// AVX2: `vpmaddubsw` (pairs to i16), `vpmaddwd` by ones (to i32), `vpaddd`.
    #[derive(Clone, Copy)]
    pub(in crate::int8) struct Madd;

    impl Dot for Madd {
        const FUSED: bool = false;
        const WIDE: bool = false;
        #[inline(always)]
        unsafe fn dot(self, acc: __m256i, x: __m256i, w: __m256i) -> __m256i {
            // Safety: the caller guarantees AVX2.
            unsafe { _mm256_add_epi32(acc, _mm256_madd_epi16(_mm256_maddubs_epi16(x, w), _mm256_set1_epi16(1))) }
        }
    }

    /// AVX-512 VNNI (+ VL): one `vpdpbusd`.
    #[derive(Clone, Copy)]
    pub(in crate::int8) struct Vnni;

    impl Dot for Vnni {
        const FUSED: bool = true;
        const WIDE: bool = true;
        #[inline(always)]
        unsafe fn dot(self, acc: __m256i, x: __m256i, w: __m256i) -> __m256i {
            // Safety: the caller guarantees AVX-512 VNNI and VL.
            unsafe { _mm256_dpbusd_epi32(acc, x, w) }
        }
    }

    /// The range of the pieces' inputs widened to hold 0, NaN if any input
    /// is NaN: vectors across all pieces, one horizontal reduction.
    ///
    /// # Safety
    ///
    /// The CPU must support AVX2.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn range(pieces: Pieces<'_>) -> (f32, f32) {
        // Safety: AVX is present; every load below reads 8 values at
        // i + 8 <= n, inside the piece.
        unsafe {
            let (mut lo, mut hi) = (_mm256_setzero_ps(), _mm256_setzero_ps());
            let mut nan = _mm256_setzero_ps();
            let (mut tl, mut th) = (0.0f32, 0.0f32);
            for (_, x) in pieces {
                let (n, p) = (x.len(), x.as_ptr());
                let mut i = 0;
                while i + 8 <= n {
                    let v = _mm256_loadu_ps(p.add(i));
                    nan = _mm256_or_ps(nan, _mm256_cmp_ps::<_CMP_UNORD_Q>(v, v));
                    lo = _mm256_min_ps(lo, v);
                    hi = _mm256_max_ps(hi, v);
                    i += 8;
                }
                let (l, h) = super::range_scalar(&x[i..]);
                if l.is_nan() {
                    return (f32::NAN, f32::NAN);
                }
                (tl, th) = (tl.min(l), th.max(h));
            }
            if _mm256_movemask_ps(nan) != 0 {
                return (f32::NAN, f32::NAN);
            }
            // No lane is NaN now, so `minps`/`maxps` are the plain minimum
            // and maximum: a shuffle tree (halves, then pairs, then lanes)
            // instead of a fold over the stored lanes (a chain of 16 scalar
            // NaN-aware min/max). Which zero a tie of 0.0 and -0.0 keeps
            // does not matter: the range's uses (`hi - lo`, `-lo * inv`)
            // give the same bits for either.
            let (l, h) = (
                _mm_min_ps(_mm256_castps256_ps128(lo), _mm256_extractf128_ps::<1>(lo)),
                _mm_max_ps(_mm256_castps256_ps128(hi), _mm256_extractf128_ps::<1>(hi)),
            );
            let (l, h) = (_mm_min_ps(l, _mm_movehl_ps(l, l)), _mm_max_ps(h, _mm_movehl_ps(h, h)));
            let (l, h) = (_mm_min_ss(l, _mm_shuffle_ps::<0b01>(l, l)), _mm_max_ss(h, _mm_shuffle_ps::<0b01>(h, h)));
            (tl.min(_mm_cvtss_f32(l)), th.max(_mm_cvtss_f32(h)))
        }
    }

    /// Quantises `x` into `pu[..x.len()]`, as `XQuant::quantize`.
    ///
    /// # Safety
    ///
    /// The CPU must support AVX2; `pu` is valid for writing `x.len()` bytes
    /// (they need not be initialised).
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn quantize(xq: &XQuant, x: &[f32], pu: *mut u8) {
        let n = x.len();
        let px = x.as_ptr();
        let mut i = 0;
        // Safety: AVX2 is present; loads read x[i..i + 8] with i + 8 <= n;
        // stores write pu[i..i + 8], then pu[i..n].
        unsafe {
            let inv = _mm256_set1_ps(xq.inv);
            let zero = _mm256_set1_epi32(xq.zero);
            let (min, max) = (_mm256_setzero_si256(), _mm256_set1_epi32(127));
            // 32 at a time: |x / sx| <= 127 inside the range, so `r + z`
            // lies in [-127, 254]; the saturating packs keep it (i16) and
            // clamp below at 0 (u8), `min_epu8` clamps above at 127: the
            // same bytes as the clamp in i32 below. The packs interleave
            // 128-bit lanes; `permutevar8x32` restores the order.
            let (max8, order) = (_mm256_set1_epi8(127), _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7));
            while i + 32 <= n {
                // A macro, not a closure (see `chunk`).
                macro_rules! q {
                    ($o:expr) => {
                        _mm256_add_epi32(_mm256_cvtps_epi32(_mm256_mul_ps(_mm256_loadu_ps(px.add(i + $o)), inv)), zero)
                    };
                }
                let (a, b, c, d) = (q!(0), q!(8), q!(16), q!(24));
                let b8 = _mm256_packus_epi16(_mm256_packs_epi32(a, b), _mm256_packs_epi32(c, d));
                let b8 = _mm256_permutevar8x32_epi32(_mm256_min_epu8(b8, max8), order);
                _mm256_storeu_si256(pu.add(i) as *mut __m256i, b8);
                i += 32;
            }
            while i + 8 <= n {
                // cvtps rounds to nearest, ties to even (the default MXCSR),
                // as `round_ties_even` in the scalar code.
                let r = _mm256_cvtps_epi32(_mm256_mul_ps(_mm256_loadu_ps(px.add(i)), inv));
                let v = _mm256_min_epi32(_mm256_max_epi32(_mm256_add_epi32(r, zero), min), max);
                let b16 = _mm256_packs_epi32(v, v);
                let b8 = _mm256_packus_epi16(b16, b16);
                let lo = _mm_cvtsi128_si32(_mm256_castsi256_si128(b8));
                let hi = _mm_cvtsi128_si32(_mm256_extracti128_si256::<1>(b8));
                core::ptr::write_unaligned(pu.add(i) as *mut i32, lo);
                core::ptr::write_unaligned(pu.add(i + 4) as *mut i32, hi);
                i += 8;
            }
            for (o, &v) in x[i..].iter().enumerate() {
                pu.add(i + o).write(xq.quantize(v));
            }
        }
    }

    /// Stores `f32(acc - z colsum) * (sx * s) (+ beta y)` into the `w <= 8`
    /// outputs `j..j + w` at `y`, then the epilogue: the same f32 operations
    /// as the scalar code.
    ///
    /// Not a target-feature function but always inlined into `chunk`, which
    /// is one (a call per 8 outputs cost 4% of a TCN step).
    ///
    /// # Safety
    ///
    /// The CPU must support AVX2; `y`, `cs`, `sc` readable (`y` writable) for
    /// `w`, 8 and 8 values; an epilogue bias holds at least `j + w` values.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn finish(
        acc: __m256i,
        xq: &XQuant,
        cs: *const i32,
        sc: *const f32,
        y: *mut f32,
        beta: f32,
        w: usize,
        j: usize,
        ep: Option<&Epilogue<'_>>,
    ) {
        // Safety: forwarded contract.
        unsafe {
            let t = _mm256_sub_epi32(
                acc,
                _mm256_mullo_epi32(_mm256_set1_epi32(xq.zero), _mm256_loadu_si256(cs as *const __m256i)),
            );
            let c = _mm256_mul_ps(_mm256_set1_ps(xq.step), _mm256_loadu_ps(sc));
            let s = _mm256_mul_ps(_mm256_cvtepi32_ps(t), c);
            store(s, y, beta, w, j, ep);
        }
    }

    /// Stores `s (+ beta y)` into the `w <= 8` outputs `j..j + w` at `y`,
    /// then the epilogue: the f32 operations of the scalar code.
    ///
    /// # Safety
    ///
    /// The CPU must support AVX2; `y` readable and writable for `w` values;
    /// an epilogue bias holds at least `j + w` values.
    #[inline(always)]
    pub(super) unsafe fn store(mut s: __m256, y: *mut f32, beta: f32, w: usize, j: usize, ep: Option<&Epilogue<'_>>) {
        // Safety: forwarded contract.
        unsafe {
            if w == 8 {
                if beta != 0.0 {
                    s = _mm256_add_ps(s, _mm256_mul_ps(_mm256_set1_ps(beta), _mm256_loadu_ps(y)));
                }
                if let Some(ep) = ep {
                    if let Some(b) = ep.bias {
                        s = _mm256_add_ps(s, _mm256_loadu_ps(b.as_ptr().add(j)));
                    }
                    if ep.relu {
                        // max(0, s) returns its second operand for NaN and
                        // for -0 (equal to 0), as `relu_ref` keeps them.
                        s = _mm256_max_ps(_mm256_setzero_ps(), s);
                    }
                }
                _mm256_storeu_ps(y, s);
            } else {
                let mut buf = [0.0f32; 8];
                _mm256_storeu_ps(buf.as_mut_ptr(), s);
                for (l, &v) in buf.iter().enumerate().take(w) {
                    let o = y.add(l);
                    let v = if beta != 0.0 { v + beta * *o } else { v };
                    *o = match ep {
                        Some(ep) => ep.apply(j + l, v),
                        None => v,
                    };
                }
            }
        }
    }

    /// One chunk: `y = x_chunk . Bt[chunk rows, :] (+ beta y)`, `pu` holding
    /// the chunk's quantised inputs (padded with zeros to a multiple of 4).
    ///
    /// # Safety
    ///
    /// The CPU must support AVX2; `y.len() >= w.m`; `ch` is a chunk of `w`
    /// (an epilogue's bias holds `w.m` values); `pu` holds
    /// `ceil(ch.len / 4) * 4` initialised bytes.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn chunk(w: &I8Matrix, ch: &Chunk<'_>, pu: *const u8, y: &mut [f32]) {
        // Safety: forwarded contract; AVX2 is what `Madd` needs.
        unsafe { chunk_with(Madd, w, ch, pu, y) }
    }

    /// [`chunk`] on `vpdpbusd`.
    ///
    /// # Safety
    ///
    /// As [`chunk`], and the CPU must support AVX-512F, VL and VNNI.
    #[target_feature(enable = "avx2,avx512f,avx512vl,avx512vnni")]
    pub(super) unsafe fn chunk_vnni(w: &I8Matrix, ch: &Chunk<'_>, pu: *const u8, y: &mut [f32]) {
        // Safety: forwarded contract; the features `Vnni` needs are present.
        unsafe { chunk_with(Vnni, w, ch, pu, y) }
    }

    /// The body of [`chunk`] and [`chunk_vnni`], inlined into each.
    ///
    /// # Safety
    ///
    /// As [`chunk`], and the CPU must support what `d` needs.
    #[inline(always)]
    unsafe fn chunk_with<D: Dot>(d: D, w: &I8Matrix, ch: &Chunk<'_>, pu: *const u8, y: &mut [f32]) {
        let (mp, m) = (w.mp, w.m);
        let groups = ch.len.div_ceil(4);
        let g0 = ch.start / 4;
        let (xq, beta, ep) = (&ch.xq, ch.beta, ch.ep.as_ref());
        let (pq, py) = (w.q.as_ptr(), y.as_mut_ptr());
        let (cs, sc) = (w.colsum[ch.index * mp..].as_ptr(), w.scale[w.scale_row(ch.index)..].as_ptr());
        // Safety: AVX2 is present. Weight loads read 32 bytes at
        // ((g0 + g) * mp + j) * 4 with g0 + g < kp / 4 and j + 8 <= mp:
        // inside q [kp * mp]. Input loads read u[4g..4g + 4], initialised
        // as 4g + 4 <= ceil(len / 4) * 4. Column sums and scales are read at j..j + 8 <= mp
        // (arrays of mp per chunk); `finish` writes y[j..j + min(8, m - j)].
        unsafe {
            // Macros, not closures: a closure would be compiled without
            // this function's target features (see `isa::map_inplace!`).
            macro_rules! xg {
                ($g:expr) => {
                    _mm256_set1_epi32(core::ptr::read_unaligned(pu.add(4 * $g) as *const i32))
                };
            }
            macro_rules! wg {
                ($g:expr, $j:expr) => {
                    _mm256_loadu_si256(pq.add(((g0 + $g) * mp + $j) * 4) as *const __m256i)
                };
            }
            let mut j = 0;
            // Four vectors (32 outputs) at a time, then one.
            while j + 32 <= mp {
                let mut acc = [_mm256_setzero_si256(); 4];
                let mut g = 0;
                if D::FUSED {
                    // Odd groups on a second set of accumulators (see
                    // `Dot::FUSED`; exact integers, so the same sums).
                    let mut odd = [_mm256_setzero_si256(); 4];
                    while g + 2 <= groups {
                        let (xb, xo) = (xg!(g), xg!(g + 1));
                        for v in 0..4 {
                            acc[v] = d.dot(acc[v], xb, wg!(g, j + 8 * v));
                            odd[v] = d.dot(odd[v], xo, wg!(g + 1, j + 8 * v));
                        }
                        g += 2;
                    }
                    for (a, o) in acc.iter_mut().zip(odd) {
                        *a = _mm256_add_epi32(*a, o);
                    }
                }
                while g < groups {
                    let xb = xg!(g);
                    for (v, a) in acc.iter_mut().enumerate() {
                        *a = d.dot(*a, xb, wg!(g, j + 8 * v));
                    }
                    g += 1;
                }
                for (v, a) in acc.iter().enumerate() {
                    let jv = j + 8 * v;
                    if jv < m {
                        finish(*a, xq, cs.add(jv), sc.add(jv), py.add(jv), beta, (m - jv).min(8), jv, ep);
                    }
                }
                j += 32;
            }
            while j < mp {
                // Two accumulators: two independent chains.
                let (mut a0, mut a1) = (_mm256_setzero_si256(), _mm256_setzero_si256());
                let mut g = 0;
                while g + 2 <= groups {
                    a0 = d.dot(a0, xg!(g), wg!(g, j));
                    a1 = d.dot(a1, xg!(g + 1), wg!(g + 1, j));
                    g += 2;
                }
                if g < groups {
                    a0 = d.dot(a0, xg!(g), wg!(g, j));
                }
                if j < m {
                    finish(_mm256_add_epi32(a0, a1), xq, cs.add(j), sc.add(j), py.add(j), beta, (m - j).min(8), j, ep);
                }
                j += 8;
            }
        }
    }

    /// The whole product on AVX2.
    ///
    /// # Safety
    ///
    /// The CPU must support AVX2; lengths checked by the caller
    /// (`y.len() == w.m`, the parts hold `w.k` inputs, a bias `w.m`).
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn gemv_t_i8(beta: f32, y: &mut [f32], w: &I8Matrix, parts: &[&[f32]], ep: Epilogue<'_>) {
        // Not zeroed: `quantize` writes what `chunk` reads (zeroing 4 KiB
        // per product cost 14% of a TCN step).
        let mut body = Avx2Body { d: Madd, u: core::mem::MaybeUninit::uninit() };
        super::for_each_chunk(beta, y, w, parts, ep, &mut body);
    }

    /// [`gemv_t_i8`] on `vpdpbusd`.
    ///
    /// # Safety
    ///
    /// As [`gemv_t_i8`], and the CPU must support AVX-512F, VL and VNNI.
    #[target_feature(enable = "avx2,avx512f,avx512vl,avx512vnni")]
    pub(super) unsafe fn gemv_t_i8_vnni(beta: f32, y: &mut [f32], w: &I8Matrix, parts: &[&[f32]], ep: Epilogue<'_>) {
        let mut body = Avx2Body { d: Vnni, u: core::mem::MaybeUninit::uninit() };
        super::for_each_chunk(beta, y, w, parts, ep, &mut body);
    }

    /// The AVX2 body: the quantised inputs of a chunk, and the integer step.
    /// Exists only inside [`gemv_t_i8`] and [`gemv_t_i8_vnni`], so the
    /// instructions of `d` (and AVX2) are present whenever its methods run.
    struct Avx2Body<D: Dot> {
        d: D,
        u: core::mem::MaybeUninit<[u8; CHUNK]>,
    }

    impl<D: Dot> ChunkBody for Avx2Body<D> {
        #[inline(always)]
        fn range(&self, pieces: Pieces<'_>) -> (f32, f32) {
            // Safety: AVX2 is present (an `Avx2Body` exists only in
            // `gemv_t_i8` and `gemv_t_i8_vnni`).
            unsafe { range(pieces) }
        }

        #[inline(always)]
        fn run(&mut self, w: &I8Matrix, ch: &Chunk<'_>, y: &mut [f32]) {
            // `w.chunk <= CHUNK` for every matrix the constructors make
            // (frames of more are refused); checked here as well, since the
            // writes below rely on it.
            assert!(ch.len <= CHUNK, "int8 chunk of {} inputs past CHUNK", ch.len);
            let pu = self.u.as_mut_ptr() as *mut u8;
            // Safety: AVX2 is present (as above); a chunk holds `ch.len <=
            // w.chunk <= CHUNK` inputs (asserted above) (pieces at offsets `off`, `off +
            // piece.len() <= ch.len`) and is one of `w`'s; the pieces and the
            // zeros up to a multiple of 4 (`<= CHUNK`, a multiple of 4)
            // initialise the bytes `chunk` reads; `y.len() == w.m` and an
            // epilogue's bias holds `w.m` values (checked by the caller).
            unsafe {
                for (off, xs) in ch.pieces() {
                    quantize(&ch.xq, xs, pu.add(off));
                }
                for o in ch.len..ch.len.div_ceil(4) * 4 {
                    pu.add(o).write(0);
                }
                chunk_with(self.d, w, ch, pu, y);
            }
        }
    }
}

impl Kernels {
    /// `y[m] = x[k] . Bt[k, m] + beta y` with `Bt` quantised to int8 (see the
    /// module doc); `beta == 0` overwrites `y`. Bit-identical on every tier.
    pub fn gemv_t_i8(&self, beta: f32, y: &mut [f32], w: &I8Matrix, x: &[f32]) -> Result<(), ShapeError> {
        w.check_chunked("gemv_t_i8")?;
        ShapeError::check_len("gemv_t_i8", "x", w.k, x.len())?;
        ShapeError::check_len("gemv_t_i8", "y", w.m, y.len())?;
        self.gemv_t_i8_checked(beta, y, w, &[x], Epilogue::default());
        Ok(())
    }

    /// `y[m] = relu?(x . Bt[k, m] + bias[m])`, `x[k]` the concatenation of
    /// `parts`: the product, the bias and the ReLU in one pass, reading the
    /// inputs where they are (a dilated convolution's taps straight from its
    /// ring buffer, with no gathering copy). Bit-identical to
    /// [`Kernels::gemv_t_i8`] with `beta = 0`, then `y += bias`, then
    /// `relu_ref` if `relu` (NaN stays NaN), on every tier.
    pub fn gemv_t_i8_fused(
        &self,
        y: &mut [f32],
        w: &I8Matrix,
        parts: &[&[f32]],
        bias: &[f32],
        relu: bool,
    ) -> Result<(), ShapeError> {
        w.check_chunked("gemv_t_i8_fused")?;
        let k: usize = parts.iter().map(|p| p.len()).sum();
        ShapeError::check_len("gemv_t_i8_fused", "parts (inputs in all)", w.k, k)?;
        ShapeError::check_len("gemv_t_i8_fused", "y", w.m, y.len())?;
        ShapeError::check_len("gemv_t_i8_fused", "bias", w.m, bias.len())?;
        self.gemv_t_i8_checked(0.0, y, w, parts, Epilogue { bias: Some(bias), relu });
        Ok(())
    }

    /// Lengths checked by the caller: `y [m]`, the parts `k` in all, a bias `[m]`.
    pub(in crate::int8) fn gemv_t_i8_checked(
        &self,
        beta: f32,
        y: &mut [f32],
        w: &I8Matrix,
        parts: &[&[f32]],
        ep: Epilogue<'_>,
    ) {
        match self.tier() {
            #[cfg(target_arch = "x86_64")]
            // Safety: a `Kernels` of the AVX2 or AVX-512 tier exists only if
            // AVX2 was detected on this CPU; the caller checked the lengths.
            Tier::Avx2 | Tier::Avx512 => unsafe { avx2::gemv_t_i8(beta, y, w, parts, ep) },
            #[cfg(target_arch = "x86_64")]
            // Safety: as above, with AVX-512F, VL and VNNI detected.
            Tier::Avx512Vnni => unsafe { avx2::gemv_t_i8_vnni(beta, y, w, parts, ep) },
            _ => gemv_t_i8_scalar(beta, y, w, parts, ep),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gemv_t::gemv_t_ref;
    use dram_testing::Rng;
    use proptest::prelude::*;

    /// `|y - exact| <= sx sum|W_j| + s_j/2 sum|x| + k sx s_j` plus f32 slack.
    fn bound(bt: &[f32], x: &[f32], w: &I8Matrix, j: usize, chunk: usize) -> f64 {
        let (k, m) = (w.k, w.m);
        let mut b = 0.0f64;
        for c0 in (0..k).step_by(chunk) {
            let xs = &x[c0..(c0 + chunk).min(k)];
            let (lo, hi) = range_scalar(xs);
            let sx = ((hi - lo) / 127.0) as f64;
            let sw: f64 = (c0..c0 + xs.len()).map(|p| (bt[p * m + j] as f64).abs()).sum();
            let sxa: f64 = xs.iter().map(|&v| (v as f64).abs()).sum();
            let s = w.scale[j] as f64;
            b += sx * sw + 0.5 * s * sxa + xs.len() as f64 * sx * s;
        }
        b * (1.0 + 1e-5) + 1e-6
    }

    /// Inputs at f32's extremes: a range under f32's smallest normal (the
    /// step's inverse overflowed: a debug overflow panic, and tiers that
    /// disagreed) is taken as 0 on every tier; finite inputs whose range
    /// passes f32's largest value (the width overflowed: NaN) are
    /// quantised from each end, inside the error bound.
    #[test]
    fn ranges_at_the_extremes_of_f32() {
        let w = I8Matrix::quantize(&[1.0, 1.0], GemvTDims { k: 2, m: 1 }).unwrap();
        for kern in Kernels::all_supported() {
            let mut y = [f32::NAN];
            kern.gemv_t_i8(0.0, &mut y, &w, &[2e-39, -1e-39]).unwrap();
            assert_eq!(y[0], 0.0, "{}", kern.tier());
            let mut y = [3.0];
            kern.gemv_t_i8(1.0, &mut y, &w, &[2e-39, -1e-39]).unwrap();
            assert_eq!(y[0], 3.0, "{}", kern.tier());
            let mut u = [9u8; 4];
            let q = kern.quantize_frame(&[2e-39, -1e-39, 0.0], &mut u).unwrap();
            assert_eq!(q, FrameQuant::default(), "{}: all zero", kern.tier());
            // The bound of `bound`, its step taken in f64 (4e38 / 127).
            let x = [2e38f32, -2e38];
            let (sx, s) = (4e38f64 / 127.0, 1.0f64 / 127.0);
            let b = sx * 2.0 + 0.5 * s * 4e38 + 2.0 * sx * s;
            let mut y = [f32::NAN];
            kern.gemv_t_i8(0.0, &mut y, &w, &x).unwrap();
            assert!(y[0].is_finite() && (y[0] as f64).abs() <= b, "{}: {} (bound {b})", kern.tier(), y[0]);
            let mut y = [f32::NAN];
            gemv_t_i8_ref(0.0f32, &mut y, &w, &x);
            assert!(y[0].is_finite());
        }
    }

    #[test]
    fn hand_case_is_exact() {
        // Bt [2 inputs, 1 output] = [127, -127]^T: s = 1, q = [127, -127].
        // x = [1, -1]: range [-1, 1], sx = 2/127, z = round(63.5) = 64 (ties
        // to even), u = [round(63.5) + 64, round(-63.5) + 64] = [127, 0].
        // acc = 127*127 = 16129; colsum = 0; y = 16129 * 2/127 = 254.
        let w = I8Matrix::quantize(&[127.0, -127.0], GemvTDims { k: 2, m: 1 }).unwrap();
        assert_eq!((w.weight(0, 0), w.weight(1, 0), w.scales()), (127, -127, &[1.0f32][..]));
        for kern in Kernels::all_supported() {
            let mut y = [f32::NAN];
            kern.gemv_t_i8(0.0, &mut y, &w, &[1.0, -1.0]).unwrap();
            assert_eq!(y[0], 16129.0 * (2.0f32 / 127.0), "{}", kern.tier());
            assert!((y[0] - 254.0).abs() < 1e-4);
            // beta = 2 adds 2 * 10.
            let mut y = [10.0];
            kern.gemv_t_i8(2.0, &mut y, &w, &[1.0, -1.0]).unwrap();
            assert!((y[0] - 274.0).abs() < 1e-4, "{}", y[0]);
        }
        // The same 16 times over (the 32-wide quantisation): u = 128 is
        // clamped to 127 there too, acc = 16 * 127 * 127.
        let w = I8Matrix::quantize(&[127.0, -127.0].repeat(16), GemvTDims { k: 32, m: 1 }).unwrap();
        for kern in Kernels::all_supported() {
            let mut y = [f32::NAN];
            kern.gemv_t_i8(0.0, &mut y, &w, &[1.0, -1.0].repeat(16)).unwrap();
            assert_eq!(y[0], (16 * 16129) as f32 * (2.0f32 / 127.0), "{}", kern.tier());
        }
    }

    /// The zero point's rounding is `round_ties_even` on its whole range:
    /// every multiple of 2^-12 in [0, 128), the ties among them included.
    #[test]
    fn zero_point_rounding_is_round_ties_even() {
        for i in 0..(128u32 << 12) {
            let v = i as f32 / 4096.0;
            assert_eq!(round_small(v).to_bits(), v.round_ties_even().to_bits(), "{v}");
        }
        assert_eq!(round_small(-0.0), 0.0);
    }

    /// The packed weights start a cache line (plain and frames matrices).
    #[test]
    fn weights_start_a_cache_line() {
        let mut rng = Rng::new(8);
        for (k, m) in [(1usize, 1usize), (73, 64), (192, 48), (5, 9)] {
            let w = I8Matrix::quantize(&rng.vec_f32(k * m, -1.0, 1.0), GemvTDims { k, m }).unwrap();
            assert_eq!(w.q.as_ptr() as usize % crate::LINE, 0, "{k} x {m}");
        }
        let f = I8Matrix::quantize_frames(&rng.vec_f32(3 * 64 * 64, -1.0, 1.0), 64, 3, 64).unwrap();
        assert_eq!(f.q.as_ptr() as usize % crate::LINE, 0);
    }

    #[test]
    fn every_tier_equals_the_f32_reference_bit_for_bit() {
        let mut rng = Rng::new(11);
        for chunk in [CHUNK, 8, 12] {
            for k in [0usize, 1, 3, 4, 5, 17, 64, 192, 201] {
                for m in [1usize, 5, 8, 17, 32, 33, 64, 100] {
                    let d = GemvTDims { k, m };
                    let bt = rng.vec_f32(k * m, -0.7, 0.7);
                    let x = rng.vec_f32(k, -2.0, 3.0);
                    let y0 = rng.vec_f32(m, -1.0, 1.0);
                    let w = I8Matrix::quantize_chunked(&bt, d, chunk).unwrap();
                    for beta in [0.0f32, 1.0, 0.5] {
                        let mut want = y0.clone();
                        gemv_t_i8_ref(beta, &mut want, &w, &x);
                        for kern in Kernels::all_supported() {
                            let mut got = if beta == 0.0 { vec![f32::NAN; m] } else { y0.clone() };
                            kern.gemv_t_i8(beta, &mut got, &w, &x).unwrap();
                            assert_eq!(got, want, "{} chunk={chunk} k={k} m={m} beta={beta}", kern.tier());
                        }
                    }
                }
            }
        }
    }

    /// `x` cut into parts at random points (empty parts included).
    fn split<'a>(x: &'a [f32], rng: &mut Rng) -> Vec<&'a [f32]> {
        let mut cuts: Vec<usize> = (0..rng.int(0, 4)).map(|_| rng.int(0, x.len())).collect();
        cuts.sort_unstable();
        let mut parts = Vec::new();
        let mut a = 0;
        for c in cuts.into_iter().chain([x.len()]) {
            parts.push(&x[a..c]);
            a = c;
        }
        parts
    }

    /// The fused product's definition: the plain product (`beta = 0`), `+ bias`, `relu_ref`.
    fn fused_want(w: &I8Matrix, x: &[f32], bias: &[f32], relu: bool) -> Vec<f32> {
        let mut want = vec![0.0f32; w.m];
        gemv_t_i8_ref(0.0, &mut want, w, x);
        for (v, b) in want.iter_mut().zip(bias) {
            *v += b;
        }
        if relu {
            crate::reference::relu(&mut want);
        }
        want
    }

    #[test]
    fn fused_bias_relu_hand_case() {
        // The hand case above (x . Bt = 254) plus a bias, then the ReLU.
        let w = I8Matrix::quantize(&[127.0, -127.0], GemvTDims { k: 2, m: 1 }).unwrap();
        let dot = 16129.0 * (2.0f32 / 127.0);
        for kern in Kernels::all_supported() {
            for (parts, bias, relu, want) in [
                (&[&[1.0f32, -1.0][..]][..], -100.0f32, true, dot - 100.0),
                (&[&[1.0f32][..], &[-1.0][..]][..], -300.0, true, 0.0),
                (&[&[][..], &[1.0f32, -1.0][..], &[][..]][..], -300.0, false, dot - 300.0),
            ] {
                let mut y = [f32::NAN];
                kern.gemv_t_i8_fused(&mut y, &w, parts, &[bias], relu).unwrap();
                assert_eq!(y[0], want, "{} {parts:?} {bias} {relu}", kern.tier());
            }
        }
    }

    #[test]
    fn fused_equals_product_bias_relu_bit_for_bit_on_every_tier() {
        let mut rng = Rng::new(12);
        for chunk in [CHUNK, 8, 12] {
            for k in [0usize, 1, 3, 5, 17, 64, 192, 201] {
                for m in [1usize, 5, 8, 17, 33, 64, 100] {
                    let d = GemvTDims { k, m };
                    let bt = rng.vec_f32(k * m, -0.7, 0.7);
                    let x = rng.vec_f32(k, -2.0, 3.0);
                    let bias = rng.vec_f32(m, -1.5, 1.5);
                    let w = I8Matrix::quantize_chunked(&bt, d, chunk).unwrap();
                    for relu in [false, true] {
                        let want = fused_want(&w, &x, &bias, relu);
                        if relu && k > 0 && m >= 17 {
                            assert!(want.contains(&0.0) && want.iter().any(|&v| v > 0.0), "the ReLU must matter");
                        }
                        for kern in Kernels::all_supported() {
                            let parts = split(&x, &mut rng);
                            let mut got = vec![f32::NAN; m];
                            kern.gemv_t_i8_fused(&mut got, &w, &parts, &bias, relu).unwrap();
                            assert_eq!(
                                got,
                                want,
                                "{} chunk={chunk} k={k} m={m} relu={relu} parts={}",
                                kern.tier(),
                                parts.len()
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn fused_keeps_nan_and_checks_lengths() {
        // 10 outputs: one whole vector and a tail of 2.
        let d = GemvTDims { k: 9, m: 10 };
        let mut bt = vec![0.5f32; 90];
        bt[10 * 2 + 1] = f32::NAN; // input 2, output 1 (in the vector)
        bt[10 * 5 + 9] = f32::NAN; // input 5, output 9 (in the tail)
        let w = I8Matrix::quantize(&bt, d).unwrap();
        let x = [-1.0f32; 9];
        for kern in Kernels::all_supported() {
            // A NaN weight: its output stays NaN through the ReLU, the others are ReLU'd to 0.
            let mut y = [1.0f32; 10];
            kern.gemv_t_i8_fused(&mut y, &w, &[&x[..4], &x[4..]], &[0.0; 10], true).unwrap();
            for (j, v) in y.iter().enumerate() {
                assert!(if j == 1 || j == 9 { v.is_nan() } else { *v == 0.0 }, "{} {y:?}", kern.tier());
            }
            // A NaN input: every output NaN.
            let mut xn = x;
            xn[7] = f32::NAN;
            kern.gemv_t_i8_fused(&mut y, &w, &[&xn[..4], &xn[4..]], &[0.0; 10], true).unwrap();
            assert!(y.iter().all(|v| v.is_nan()), "{} {y:?}", kern.tier());
        }
        let k = crate::kernels();
        let e = k.gemv_t_i8_fused(&mut [0.0; 10], &w, &[&x[..4], &x[5..]], &[0.0; 10], true).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "gemv_t_i8_fused", arg: "parts (inputs in all)", expected: 9, got: 8 });
        let e = k.gemv_t_i8_fused(&mut [0.0; 10], &w, &[&x], &[0.0; 2], true).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "gemv_t_i8_fused", arg: "bias", expected: 10, got: 2 });
        let e = k.gemv_t_i8_fused(&mut [0.0; 4], &w, &[&x], &[0.0; 10], false).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "gemv_t_i8_fused", arg: "y", expected: 10, got: 4 });
    }

    #[test]
    fn non_negative_inputs_use_the_whole_range_and_zero_is_exact() {
        // ReLU outputs: lo = 0, z = 0, 127 levels over [0, hi].
        let d = GemvTDims { k: 4, m: 1 };
        let w = I8Matrix::quantize(&[1.0, 1.0, 1.0, 1.0], d).unwrap();
        // s = 1/127, q = 127; x in [0, 127]: sx = 1, z = 0, u = x exactly;
        // acc = 127 * 127 + 127 * 1 = 16256, y = 16256 * (1/127) = 128.
        for kern in Kernels::all_supported() {
            let mut y = [0.0f32];
            kern.gemv_t_i8(0.0, &mut y, &w, &[0.0, 127.0, 0.0, 1.0]).unwrap();
            assert_eq!(y[0], 16256.0 * (1.0f32 / 127.0), "{}", kern.tier());
            assert!((y[0] - 128.0).abs() < 1e-4);
        }
        let mut y = [5.0f32];
        crate::kernels().gemv_t_i8(0.0, &mut y, &w, &[0.0; 4]).unwrap();
        assert_eq!(y[0], 0.0);
    }

    #[test]
    fn non_finite_values_give_nan_and_lengths_are_checked() {
        let d = GemvTDims { k: 9, m: 3 };
        let mut bt = vec![0.5f32; 27];
        let w = I8Matrix::quantize(&bt, d).unwrap();
        for kern in Kernels::all_supported() {
            for bad in [f32::NAN, f32::INFINITY] {
                let mut x = vec![1.0f32; 9];
                x[8] = bad;
                let mut y = [0.0f32; 3];
                kern.gemv_t_i8(1.0, &mut y, &w, &x).unwrap();
                assert!(y.iter().all(|v| v.is_nan()), "{} {bad}: {y:?}", kern.tier());
            }
        }
        bt[3 * 2 + 1] = f32::NAN; // input 2, output 1
        let w = I8Matrix::quantize(&bt, d).unwrap();
        let mut y = [0.0f32; 3];
        crate::kernels().gemv_t_i8(0.0, &mut y, &w, &[1.0; 9]).unwrap();
        assert!(y[0].is_finite() && y[1].is_nan() && y[2].is_finite(), "{y:?}");
        let e = crate::kernels().gemv_t_i8(0.0, &mut y, &w, &[1.0; 8]).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "gemv_t_i8", arg: "x", expected: 9, got: 8 });
        let e = crate::kernels().gemv_t_i8(0.0, &mut [0.0; 2], &w, &[1.0; 9]).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "gemv_t_i8", arg: "y", expected: 3, got: 2 });
        let e = I8Matrix::quantize(&[0.0; 5], GemvTDims { k: 2, m: 3 }).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "i8_quantize", arg: "bt", expected: 6, got: 5 });
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]
        /// Against the exact f64 product: within the quantisation bound of
        /// the module doc, for random shapes, ranges and chunkings.
        #[test]
        fn the_error_stays_within_the_quantisation_bound(
            k in 1usize..300, m in 1usize..80, seed in 0u64..1000, wr in 0.01f32..4.0,
            xlo in -3.0f32..0.5, xw in 0.01f32..5.0, small_chunk in any::<bool>(),
        ) {
            let mut rng = Rng::new(seed);
            let d = GemvTDims { k, m };
            let bt = rng.vec_f32(k * m, -wr, wr);
            let x = rng.vec_f32(k, xlo, xlo + xw);
            let chunk = if small_chunk { 16 } else { CHUNK };
            let w = I8Matrix::quantize_chunked(&bt, d, chunk).unwrap();
            let (b64, x64): (Vec<f64>, Vec<f64>) =
                (bt.iter().map(|&v| v as f64).collect(), x.iter().map(|&v| v as f64).collect());
            let mut exact = vec![0.0f64; m];
            gemv_t_ref(0.0, &mut exact, &b64, &x64, d);
            let mut got = vec![0.0f32; m];
            crate::kernels().gemv_t_i8(0.0, &mut got, &w, &x).unwrap();
            let mut r64 = vec![0.0f64; m];
            gemv_t_i8_ref(0.0, &mut r64, &w, &x);
            for j in 0..m {
                let b = bound(&bt, &x, &w, j, chunk);
                prop_assert!((got[j] as f64 - exact[j]).abs() <= b, "j={} got {} exact {} bound {}", j, got[j], exact[j], b);
                prop_assert!((got[j] as f64 - r64[j]).abs() <= 1e-5 * (1.0 + r64[j].abs()), "f32 vs f64 reference at {}", j);
            }
        }
    }

    /// The dequantised weights are within half a step of the originals.
    #[test]
    fn dequantized_weights_are_within_half_a_step() {
        let mut rng = Rng::new(5);
        let d = GemvTDims { k: 37, m: 21 };
        let bt = rng.vec_f32(37 * 21, -2.0, 2.0);
        let w = I8Matrix::quantize(&bt, d).unwrap();
        for p in 0..37 {
            for j in 0..21 {
                let s = w.scales()[j];
                let dq = s * w.weight(p, j) as f32;
                assert!((dq - bt[p * 21 + j]).abs() <= 0.5 * s * (1.0 + 1e-6), "{p},{j}");
            }
        }
        assert_eq!(w.bytes(), 40 * 24 + 4 * (24 + 24));
    }
}
