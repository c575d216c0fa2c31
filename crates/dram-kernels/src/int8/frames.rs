//! Int8 products over frames quantised once each: `y[m] = relu?(bias +
//! sum_t x_t . Bt_t)` where the input is `F` frames `x_t` (a dilated
//! convolution's taps), each quantised by itself ([`Kernels::quantize_frame`],
//! its own range and zero point) when it is produced, and kept quantised.
//!
//! A streaming convolution then stores its history as `u8` frames (a
//! quarter of the bytes of f32 ones) and quantises each frame once, when it
//! enters the history, instead of finding the range of all `K` taps and
//! quantising them again on every step. The arithmetic is the chunked
//! product of the module doc with one chunk per frame: the weight
//! [`I8Matrix::quantize_frames`] pads each frame's inputs to a multiple of 4
//! ([`frame_bytes`]) and keeps column sums per frame, and
//! [`Kernels::gemv_t_i8_frames`] is bit for bit
//! [`Kernels::gemv_t_i8_fused`] on the concatenation of the frames (each
//! padded with zeros) with that weight, on every tier (tested). Batched
//! ([`Kernels::gemm_t_i8_frames`]): each row equals its single product bit for
//! bit; on AVX2 the rows run in blocks of 4 that share each weight load.

use super::rows::ROWS;
use super::{CHUNK, Chunk, Epilogue, I8Epilogue, I8Matrix, XQuant, range_scalar, scalar_chunk};
use crate::error::ShapeError;
use crate::gemv_t::GemvTDims;
use crate::{Kernels, Tier};

/// The most frames a batched AVX2 block takes: [`Kernels::gemm_t_i8_frames`]
/// refuses more; [`Kernels::gemv_t_i8_frames`] runs wider products frame by
/// frame.
const MAX_FRAMES: usize = 8;

/// The bytes a quantised frame of `inputs` values occupies: `inputs`
/// rounded up to a multiple of 4 (the padding meets zero weights).
pub fn frame_bytes(inputs: usize) -> usize {
    inputs.div_ceil(4) * 4
}

/// How one frame was quantised: its range widened to hold 0 mapped to
/// `0..=127` (see the module doc of `int8`), all zero, or non-finite.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FrameQuant(Kind);

#[derive(Debug, Clone, Copy, PartialEq, Default)]
enum Kind {
    /// Every input 0: the frame adds nothing.
    #[default]
    Zero,
    /// A non-finite input: the products it enters are NaN.
    Nan,
    Quant(XQuant),
}

impl FrameQuant {
    /// An all-zero frame (a history at the start of a sequence).
    pub const ZERO: FrameQuant = FrameQuant(Kind::Zero);

    /// Whether the frame held a non-finite value.
    pub fn is_nan(&self) -> bool {
        self.0 == Kind::Nan
    }

    /// The value a quantised input `u` stands for, `(u - z) * sx` (within
    /// half a step of the input, unless clamped); 0 in an all-zero frame,
    /// NaN in a non-finite one.
    pub fn value(&self, u: u8) -> f32 {
        match self.0 {
            Kind::Zero => 0.0,
            Kind::Nan => f32::NAN,
            Kind::Quant(q) => (u as i32 - q.zero) as f32 * q.step,
        }
    }
}

/// One quantised frame: `u` its [`frame_bytes`] bytes, `quant` how they
/// were made.
#[derive(Debug, Clone, Copy)]
pub struct I8Frame<'a> {
    /// The quantised inputs, then the padding (any values).
    pub u: &'a [u8],
    /// Their quantisation.
    pub quant: FrameQuant,
}

impl I8Frame<'_> {
    /// No frame (zero bytes): a product given it reports a length error.
    pub const EMPTY: I8Frame<'static> = I8Frame { u: &[], quant: FrameQuant::ZERO };
}

impl I8Matrix {
    /// Quantises `bt [frames * frame, m]` (frame-major: the rows of frame
    /// `t` are `t * frame..(t + 1) * frame`) for products over quantised
    /// frames: each frame's rows padded with zero rows to
    /// [`frame_bytes`]`(frame)`, one chunk (scale and column sums) per frame.
    pub fn quantize_frames(bt: &[f32], frame: usize, frames: usize, m: usize) -> Result<I8Matrix, ShapeError> {
        let op = "i8_quantize_frames";
        for (arg, v) in [("frame", frame), ("frames", frames)] {
            if v == 0 {
                return Err(ShapeError::Dim { op, arg, value: 0, requirement: ">= 1" });
            }
        }
        ShapeError::product(op, "bt", &[frames, frame, m])?;
        Self::parts_matrix(op, bt, &vec![frame; frames], m, false)
    }

    /// [`I8Matrix::quantize_frames`] with frames of their own lengths and
    /// weight scales: `bt [sum(lens), m]`, the rows of frame `t` after those
    /// of frames `0..t`, each frame padded to [`frame_bytes`]`(lens[t])` and
    /// quantised per output with scales of its own, so frame `t` gives the
    /// integers and f32 operations of [`I8Matrix::quantize`] of its rows
    /// alone (e.g. an LSTM layer's `[W_ih^T; W_hh^T]`: frame 0 its input,
    /// frame 1 its hidden state, weights and inputs quantised as two
    /// products would quantise them, summed in one).
    pub fn quantize_parts(bt: &[f32], lens: &[usize], m: usize) -> Result<I8Matrix, ShapeError> {
        Self::parts_matrix("i8_quantize_parts", bt, lens, m, true)
    }

    /// The scales of frame `t`'s outputs, `[m]` (`None` past the frames;
    /// every frame of [`I8Matrix::quantize_frames`] shares one row).
    pub fn frame_scales(&self, t: usize) -> Option<&[f32]> {
        (t < self.frames()).then(|| &self.scale[self.scale_row(t)..self.scale_row(t) + self.m])
    }

    fn parts_matrix(
        op: &'static str,
        bt: &[f32],
        lens: &[usize],
        m: usize,
        per_frame_scales: bool,
    ) -> Result<I8Matrix, ShapeError> {
        if lens.is_empty() {
            return Err(ShapeError::Dim { op, arg: "frames", value: 0, requirement: ">= 1" });
        }
        if m == 0 {
            return Err(ShapeError::Dim { op, arg: "m", value: 0, requirement: ">= 1" });
        }
        if let Some(&z) = lens.iter().find(|&&l| l == 0) {
            return Err(ShapeError::Dim { op, arg: "frame", value: z, requirement: ">= 1" });
        }
        // A frame is one chunk: the products quantise it on the stack and
        // sum it in i32, which holds CHUNK inputs of 127 * 127 at most.
        if let Some(&big) = lens.iter().find(|&&l| frame_bytes(l) > CHUNK) {
            return Err(ShapeError::Dim { op, arg: "frame", value: big, requirement: "<= 4096 (int8::CHUNK)" });
        }
        let total =
            lens.iter().try_fold(0usize, |a, &l| a.checked_add(l)).ok_or(ShapeError::Overflow { op, arg: "bt" })?;
        ShapeError::check_len(op, "bt", ShapeError::product(op, "bt", &[total, m])?, bt.len())?;
        let mut frame_at = vec![0usize; lens.len() + 1];
        for (t, &l) in lens.iter().enumerate() {
            frame_at[t + 1] = frame_at[t].checked_add(frame_bytes(l)).ok_or(ShapeError::Overflow { op, arg: "bt" })?;
        }
        let k = frame_at[lens.len()];
        let mut padded = vec![0.0f32; ShapeError::product(op, "padded bt", &[k, m])?];
        let mut src = 0;
        for (t, &l) in lens.iter().enumerate() {
            padded[frame_at[t] * m..(frame_at[t] + l) * m].copy_from_slice(&bt[src * m..(src + l) * m]);
            src += l;
        }
        let mut w = I8Matrix::quantize_chunked(&padded, GemvTDims { k, m }, k.max(4))?;
        let mp = w.mp;
        if per_frame_scales {
            // Each frame's weights quantised with scales of their own, as if
            // it were a matrix by itself.
            let mut scale = vec![0.0f32; lens.len() * mp];
            for t in 0..lens.len() {
                let rows = frame_at[t]..frame_at[t + 1];
                let part = &padded[rows.start * m..rows.end * m];
                let wt = I8Matrix::quantize_chunked(part, GemvTDims { k: rows.len(), m }, rows.len())?;
                scale[t * mp..(t + 1) * mp].copy_from_slice(&wt.scale);
                w.q[rows.start * mp..rows.end * mp].copy_from_slice(&wt.q);
            }
            w.scale = scale;
        }
        // One chunk per frame: the column sums of each frame's rows.
        let mut colsum = vec![0i32; lens.len() * mp];
        for t in 0..lens.len() {
            for p in frame_at[t]..frame_at[t + 1] {
                for j in 0..m {
                    colsum[t * mp + j] += w.weight(p, j) as i32;
                }
            }
        }
        w.chunk = frame_at.windows(2).map(|a| a[1] - a[0]).max().unwrap_or(4);
        w.colsum = colsum;
        let alike = frame_at.windows(2).all(|a| a[1] - a[0] == frame_at[1]);
        w.frame_alike = if alike && !per_frame_scales { frame_at[1] } else { 0 };
        w.frame_at = frame_at;
        w.frame_inputs = lens.to_vec();
        Ok(w)
    }

    /// The inputs of frame `t` of a frames matrix before padding to
    /// [`frame_bytes`] (`None` past its frames): a frame of 3 inputs and one
    /// of 4 take the same bytes, and only this tells them apart.
    pub fn frame_inputs(&self, t: usize) -> Option<usize> {
        self.frame_inputs.get(t).copied()
    }

    /// The bytes of each frame a frames matrix takes ([`frame_bytes`] of
    /// its inputs per frame) if all its frames are alike, `None` for frames
    /// of different lengths and for a matrix of [`I8Matrix::quantize`].
    pub fn frame_len(&self) -> Option<usize> {
        let mut lens = self.frame_at.windows(2).map(|a| a[1] - a[0]);
        let first = lens.next()?;
        lens.all(|l| l == first).then_some(first)
    }

    /// The bytes frame `t` of a frames matrix takes (`None` past its frames).
    pub fn frame_bytes_of(&self, t: usize) -> Option<usize> {
        Some(self.frame_at.get(t + 1)? - self.frame_at.get(t)?)
    }

    /// Checks that the chunked products (`gemv_t_i8`, `gemv_t_i8_fused`,
    /// `gemm_t_i8`) can take `self`: they cut the inputs into chunks of one
    /// length with one scale row, which a frames matrix of frames of
    /// different lengths or scales of their own does not have (its frames
    /// go through the frames products).
    pub(crate) fn check_chunked(&self, op: &'static str) -> Result<(), ShapeError> {
        if self.frames() > 0 && self.frame_alike == 0 {
            return Err(ShapeError::Dim {
                op,
                arg: "w (frames)",
                value: self.frames(),
                requirement: "0, or frames alike: a quantize_parts matrix goes through the frames products (gemv_t_i8_frames)",
            });
        }
        Ok(())
    }

    /// The number of frames of a frames matrix (0 for others).
    pub fn frames(&self) -> usize {
        self.frame_at.len().saturating_sub(1)
    }

    /// Checks that `self` is a frames matrix.
    fn check_frames_matrix(&self, op: &'static str) -> Result<(), ShapeError> {
        if self.frame_at.is_empty() {
            return Err(ShapeError::Mismatch {
                op,
                what: "the weight is not a frames matrix (I8Matrix::quantize_frames); frame length vs inputs",
                left: 0,
                right: self.k,
            });
        }
        Ok(())
    }

    /// Checks that `self` is a frames matrix and `frames` fit it.
    fn check_frames(&self, op: &'static str, frames: &[I8Frame<'_>]) -> Result<(), ShapeError> {
        self.check_frames_matrix(op)?;
        ShapeError::check_len(op, "frames", self.frames(), frames.len())?;
        for (t, f) in frames.iter().enumerate() {
            let want = if self.frame_alike > 0 { self.frame_alike } else { self.frame_at[t + 1] - self.frame_at[t] };
            ShapeError::check_len(op, "frame (bytes)", want, f.u.len())?;
        }
        Ok(())
    }
}

impl Kernels {
    /// Quantises the frame `x[n]` into `u[..n]` with its own range (as the
    /// products of this module quantise a chunk) and returns how; `u` is
    /// [`frame_bytes`]`(n)` or longer and its bytes past `n` are left as
    /// they are. An all-zero or non-finite frame writes zeros.
    pub fn quantize_frame(&self, x: &[f32], u: &mut [u8]) -> Result<FrameQuant, ShapeError> {
        let n = x.len();
        if u.len() < n {
            return Err(ShapeError::Len { op: "quantize_frame", arg: "u", expected: frame_bytes(n), got: u.len() });
        }
        #[cfg(target_arch = "x86_64")]
        if matches!(self.tier(), Tier::Avx512 | Tier::Avx512Vnni) {
            // Safety: a `Kernels` of these tiers exists only if AVX-512F
            // was detected; `u` holds at least `n` bytes.
            return Ok(FrameQuant(unsafe { avx512q::quantize_frame(x, u) }));
        }
        // The AVX-512 tiers returned above.
        let avx2 = self.tier() == Tier::Avx2;
        let (lo, hi) = match avx2 {
            #[cfg(target_arch = "x86_64")]
            // Safety: a `Kernels` of this tier exists only if AVX2 was detected.
            true => unsafe { super::avx2::range(super::Pieces::new(&[x], 0, n)) },
            _ => range_scalar(x),
        };
        let kind = match XQuant::from_range(lo, hi) {
            Err(()) => Kind::Nan,
            Ok(None) => Kind::Zero,
            Ok(Some(xq)) => Kind::Quant(xq),
        };
        match kind {
            Kind::Quant(xq) => match avx2 {
                #[cfg(target_arch = "x86_64")]
                // Safety: AVX2 is present (as above); `u` holds at least `n` bytes.
                true => unsafe { super::avx2::quantize(&xq, x, u.as_mut_ptr()) },
                _ => u.iter_mut().zip(x).for_each(|(d, &v)| *d = xq.quantize(v)),
            },
            _ => u[..n].fill(0),
        }
        Ok(FrameQuant(kind))
    }

    /// `y[m] = relu?(bias + sum_t x_t . Bt_t)` over the quantised frames
    /// `frames[F]` of the frames matrix `w` (`F = w.frames()`, each frame
    /// `w.frame_len()` bytes), `y [m]`, a bias `[m]`: bit for bit
    /// [`Kernels::gemv_t_i8_fused`] on the frames' values (each padded with
    /// zeros) with the same weight, on every tier. A non-finite frame makes
    /// every output NaN.
    pub fn gemv_t_i8_frames(
        &self,
        y: &mut [f32],
        w: &I8Matrix,
        frames: &[I8Frame<'_>],
        ep: I8Epilogue<'_>,
    ) -> Result<(), ShapeError> {
        let op = "gemv_t_i8_frames";
        w.check_frames(op, frames)?;
        ShapeError::check_len(op, "y", w.m, y.len())?;
        if let Some(b) = ep.bias {
            ShapeError::check_len(op, "bias", w.m, b.len())?;
        }
        self.frames_row(y, w, frames, Epilogue { bias: ep.bias, relu: ep.relu });
        Ok(())
    }

    /// `y[n, m]`: row `r` is [`Kernels::gemv_t_i8_frames`] on the frames
    /// `frames_of(r, out)` writes into `out[F]`, bit for bit. `frames_of` is
    /// called exactly once per row, in order `0..n`, so a caller can hand
    /// out each row's frames from an iterator (quantising the row's newest
    /// frame just then, while it is in cache) and prefetch the rows ahead.
    /// An error of `frames_of` stops the product and is returned; rows
    /// before it may already be written.
    pub fn gemm_t_i8_frames<'a, F>(
        &self,
        y: &mut [f32],
        w: &I8Matrix,
        n: usize,
        mut frames_of: F,
        ep: I8Epilogue<'_>,
    ) -> Result<(), ShapeError>
    where
        F: FnMut(usize, &mut [I8Frame<'a>]) -> Result<(), ShapeError>,
    {
        let op = "gemm_t_i8_frames";
        let (m, nf) = (w.m, w.frames());
        w.check_frames_matrix(op)?;
        if nf > MAX_FRAMES {
            return Err(ShapeError::Dim { op, arg: "frames", value: nf, requirement: "<= 8 in a batched product" });
        }
        ShapeError::check_len(op, "y", ShapeError::product(op, "y", &[n, m])?, y.len())?;
        if let Some(b) = ep.bias {
            ShapeError::check_len(op, "bias", m, b.len())?;
        }
        let ep = Epilogue { bias: ep.bias, relu: ep.relu };
        let blocks = matches!(self.tier(), Tier::Avx2 | Tier::Avx512 | Tier::Avx512Vnni);
        let mut buf = [[I8Frame::EMPTY; MAX_FRAMES]; ROWS];
        let mut rows = [0usize; ROWS];
        let mut nb = 0;
        for r in 0..n {
            let fr: &mut [I8Frame<'a>] = &mut buf[nb][..nf];
            frames_of(r, fr)?;
            w.check_frames(op, fr)?;
            if !blocks || fr.iter().any(|f| f.quant.is_nan()) {
                self.frames_row(&mut y[r * m..(r + 1) * m], w, fr, ep);
                continue;
            }
            rows[nb] = r;
            nb += 1;
            if nb == ROWS {
                #[cfg(target_arch = "x86_64")]
                {
                    let py = y.as_mut_ptr();
                    // Safety: AVX2 is present (`blocks`), and VNNI on its
                    // tier; the rows are distinct and < n, so `y` holds
                    // their m outputs; each frame holds its `w.frame_at` bytes
                    // (checked) and none is NaN; a bias holds m values
                    // (checked).
                    unsafe { avx2::block::<ROWS>(self.tier(), w, &buf, nf, rows.map(|r| py.add(r * m)), &ep) };
                }
                nb = 0;
            }
        }
        for (b, &r) in rows.iter().enumerate().take(nb) {
            self.frames_row(&mut y[r * m..(r + 1) * m], w, &buf[b][..nf], ep);
        }
        Ok(())
    }

    /// One row; lengths checked by the caller. The chunk loop of the
    /// module's products, with each chunk's quantised inputs given.
    fn frames_row(&self, y: &mut [f32], w: &I8Matrix, frames: &[I8Frame<'_>], ep: Epilogue<'_>) {
        let m = w.m;
        if frames.iter().any(|f| f.quant.is_nan()) {
            y[..m].fill(f32::NAN);
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if frames.len() <= MAX_FRAMES && matches!(self.tier(), Tier::Avx2 | Tier::Avx512 | Tier::Avx512Vnni) {
            let mut one = [I8Frame::EMPTY; MAX_FRAMES];
            one[..frames.len()].copy_from_slice(frames);
            // Safety: AVX2 is present for these tiers (and VNNI on its
            // own); the frames hold their `w.frame_at` bytes (checked by the
            // callers) and none is NaN (above); `y [m]` and a bias `[m]`
            // (checked by the callers).
            unsafe { avx2::block::<1>(self.tier(), w, &[one], frames.len(), [y.as_mut_ptr()], &ep) };
            return;
        }
        let last = frames.len().saturating_sub(1);
        for (t, f) in frames.iter().enumerate() {
            let beta = if t == 0 { 0.0 } else { 1.0 };
            let ep_t = (t == last).then_some(ep);
            match f.quant.0 {
                Kind::Quant(xq) => {
                    let (start, len) = (w.frame_at[t], w.frame_at[t + 1] - w.frame_at[t]);
                    let ch = Chunk { index: t, start, len, parts: &[], xq, beta, ep: ep_t };
                    match self.tier() {
                        #[cfg(target_arch = "x86_64")]
                        // Safety: AVX2 is present for these tiers; `y [m]`,
                        // a bias `[m]` and the frame's bytes (`w.frame_at`)
                        // (checked by the callers); `ch` is chunk `t` of `w`.
                        Tier::Avx2 | Tier::Avx512 => unsafe { super::avx2::chunk(w, &ch, f.u.as_ptr(), y) },
                        #[cfg(target_arch = "x86_64")]
                        // Safety: as above, with VNNI present for this tier.
                        Tier::Avx512Vnni => unsafe { super::avx2::chunk_vnni(w, &ch, f.u.as_ptr(), y) },
                        _ => scalar_chunk(w, &ch, &f.u[..len], y),
                    }
                }
                // As the chunk loop settles an all-zero chunk: `beta y`, then the epilogue.
                _ => {
                    for (j, v) in y[..m].iter_mut().enumerate() {
                        let s = if beta == 0.0 { 0.0 } else { beta * *v };
                        *v = match &ep_t {
                            Some(e) => e.apply(j, s),
                            None => s,
                        };
                    }
                }
            }
        }
    }
}

/// [`Kernels::quantize_frame`] in 512-bit vectors, the frame's tail under a
/// mask: one function for the range and the bytes, the same values as the
/// scalar code (min, max, the scale and the rounding are exact or the same
/// f32 operations).
#[cfg(target_arch = "x86_64")]
mod avx512q {
    use super::{Kind, XQuant};
    use core::arch::x86_64::*;

    /// The lanes `i..min(i + 16, n)` of a 16-lane vector.
    #[inline(always)]
    fn mask(i: usize, n: usize) -> __mmask16 {
        if n - i >= 16 { 0xffff } else { ((1u32 << (n - i)) - 1) as __mmask16 }
    }

    /// Quantises `x` into `u[..x.len()]` (zeros for an all-zero or a
    /// non-finite frame) and returns how.
    ///
    /// # Safety
    /// The CPU must support AVX-512F; `u.len() >= x.len()`.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn quantize_frame(x: &[f32], u: &mut [u8]) -> Kind {
        let (n, px, pu) = (x.len(), x.as_ptr(), u.as_mut_ptr());
        // Safety: every masked load reads lanes `i..min(i + 16, n)` of `x`,
        // every masked store writes bytes `i..min(i + 16, n)` of `u`
        // (`u.len() >= n`, the caller's contract).
        unsafe {
            let (mut lo, mut hi) = (_mm512_setzero_ps(), _mm512_setzero_ps());
            let mut nan: __mmask16 = 0;
            let mut i = 0;
            while i < n {
                let v = _mm512_maskz_loadu_ps(mask(i, n), px.add(i));
                nan |= _mm512_cmp_ps_mask::<_CMP_UNORD_Q>(v, v);
                lo = _mm512_min_ps(lo, v);
                hi = _mm512_max_ps(hi, v);
                i += 16;
            }
            let q =
                if nan != 0 { Err(()) } else { XQuant::from_range(_mm512_reduce_min_ps(lo), _mm512_reduce_max_ps(hi)) };
            let xq = match q {
                Ok(Some(xq)) => xq,
                other => {
                    u[..n].fill(0);
                    return if other.is_err() { Kind::Nan } else { Kind::Zero };
                }
            };
            let (inv, zero) = (_mm512_set1_ps(xq.inv), _mm512_set1_epi32(xq.zero));
            let (min, max) = (_mm512_setzero_si512(), _mm512_set1_epi32(127));
            let mut i = 0;
            while i < n {
                let m = mask(i, n);
                // cvtps rounds to nearest, ties to even (the default MXCSR),
                // as `round_ties_even` in the scalar code; then + zero, clamp.
                let r = _mm512_cvtps_epi32(_mm512_mul_ps(_mm512_maskz_loadu_ps(m, px.add(i)), inv));
                let v = _mm512_min_epi32(_mm512_max_epi32(_mm512_add_epi32(r, zero), min), max);
                _mm512_mask_cvtepi32_storeu_epi8(pu.add(i) as *mut _, m, v);
                i += 16;
            }
            Kind::Quant(xq)
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::super::Epilogue;
    use super::super::avx2::{Dot, Madd, Vnni};
    use super::{I8Frame, I8Matrix, Kind, MAX_FRAMES};

    /// Where frame `t` of a frames matrix lies: its groups of 4 inputs
    /// `g0..g0 + gpf`, its column sums and its scales (`[mp]` each).
    /// Computed once per block of rows (frames of their own lengths) or per
    /// frame (frames alike, [`Uniform`]), so the kernels' frame loop reads
    /// locals, not the matrix's vectors.
    #[derive(Clone, Copy)]
    pub(super) struct FrameAt {
        g0: usize,
        gpf: usize,
        cs: *const i32,
        sc: *const f32,
    }

    /// The first `nf` frames of `w` (`nf <= w.frames()`, checked by the
    /// callers); once per block of rows.
    fn layout(w: &I8Matrix, nf: usize) -> [FrameAt; MAX_FRAMES] {
        let mut fa = [FrameAt { g0: 0, gpf: 0, cs: core::ptr::null(), sc: core::ptr::null() }; MAX_FRAMES];
        for (t, f) in fa.iter_mut().enumerate().take(nf.min(w.frames())) {
            let (at, mp) = (&w.frame_at, w.mp);
            *f = FrameAt {
                g0: at[t] / 4,
                gpf: (at[t + 1] - at[t]) / 4,
                cs: w.colsum[t * mp..(t + 1) * mp].as_ptr(),
                sc: w.scale[w.scale_row(t)..w.scale_row(t) + mp].as_ptr(),
            };
        }
        fa
    }

    /// Where each frame lies, for the kernels: every frame alike (one
    /// length, shared scales: a convolution's taps, computed per frame as
    /// `t * gpf`), or the frames of [`layout`].
    pub(super) trait FrameMap: Copy {
        /// Frame `t` (`t < nf`).
        fn at(self, t: usize) -> FrameAt;
    }

    /// Frames alike: `gpf` groups each, column sums `cs + t mp`, scales `sc`.
    #[derive(Clone, Copy)]
    pub(super) struct Uniform {
        gpf: usize,
        mp: usize,
        cs: *const i32,
        sc: *const f32,
    }

    impl Uniform {
        /// `w`'s frames if they are alike (same length, one row of scales).
        pub(super) fn of(w: &I8Matrix) -> Option<Uniform> {
            let len = w.frame_alike;
            (len > 0).then_some(Uniform { gpf: len / 4, mp: w.mp, cs: w.colsum.as_ptr(), sc: w.scale.as_ptr() })
        }
    }

    impl FrameMap for Uniform {
        #[inline(always)]
        fn at(self, t: usize) -> FrameAt {
            FrameAt { g0: t * self.gpf, gpf: self.gpf, cs: self.cs.wrapping_add(t * self.mp), sc: self.sc }
        }
    }

    impl FrameMap for &[FrameAt; MAX_FRAMES] {
        #[inline(always)]
        fn at(self, t: usize) -> FrameAt {
            self[t]
        }
    }
    use crate::Tier;
    use core::arch::x86_64::*;

    /// [`block_madd`] or, on the VNNI tier, [`block_vnni`].
    ///
    /// # Safety
    ///
    /// As [`block_madd`]; `tier` is the tier of a `Kernels` (so its
    /// features were detected) and at least AVX2.
    #[inline(always)]
    pub(super) unsafe fn block<const R: usize>(
        tier: Tier,
        w: &I8Matrix,
        frames: &[[I8Frame<'_>; MAX_FRAMES]; R],
        nf: usize,
        y: [*mut f32; R],
        ep: &Epilogue<'_>,
    ) {
        let vnni = tier == Tier::Avx512Vnni;
        // Safety: forwarded; the VNNI tier exists only where VNNI was detected.
        unsafe {
            match Uniform::of(w) {
                Some(u) if vnni => block_vnni::<R, Uniform>(w, u, frames, nf, y, ep),
                Some(u) => block_madd::<R, Uniform>(w, u, frames, nf, y, ep),
                None => {
                    let fa = layout(w, nf);
                    match vnni {
                        true => block_vnni::<R, &[FrameAt; MAX_FRAMES]>(w, &fa, frames, nf, y, ep),
                        false => block_madd::<R, &[FrameAt; MAX_FRAMES]>(w, &fa, frames, nf, y, ep),
                    }
                }
            }
        }
    }

    /// [`block_with`] on AVX2.
    ///
    /// # Safety
    ///
    /// As [`block_with`], with AVX2.
    #[target_feature(enable = "avx2")]
    unsafe fn block_madd<const R: usize, F: FrameMap>(
        w: &I8Matrix,
        fa: F,
        frames: &[[I8Frame<'_>; MAX_FRAMES]; R],
        nf: usize,
        y: [*mut f32; R],
        ep: &Epilogue<'_>,
    ) {
        // Safety: forwarded; AVX2 is what `Madd` needs.
        unsafe { block_with::<R, Madd, F>(Madd, w, fa, frames, nf, y, ep, 0) }
    }

    /// [`block_with`] on `vpdpbusd`: 512-bit vectors (16 outputs each) as
    /// far as they fill, then [`block_with`]'s 256-bit ones.
    ///
    /// # Safety
    ///
    /// As [`block_with`], with AVX2, AVX-512F, VL and VNNI.
    #[target_feature(enable = "avx2,avx512f,avx512vl,avx512vnni")]
    unsafe fn block_vnni<const R: usize, F: FrameMap>(
        w: &I8Matrix,
        fa: F,
        frames: &[[I8Frame<'_>; MAX_FRAMES]; R],
        nf: usize,
        y: [*mut f32; R],
        ep: &Epilogue<'_>,
    ) {
        let mp = w.mp;
        let mut j = 0;
        // Safety: forwarded; the features `Vnni` and `outputs_512` need are
        // present; `j + 16 V <= mp` for each call.
        unsafe {
            if R == 1 {
                while j + 64 <= mp {
                    outputs_512::<R, 4, F>(w, fa, frames, nf, &y, ep, j);
                    j += 64;
                }
            }
            while j + 32 <= mp {
                outputs_512::<R, 2, F>(w, fa, frames, nf, &y, ep, j);
                j += 32;
            }
            block_with::<R, Vnni, F>(Vnni, w, fa, frames, nf, y, ep, j)
        }
    }

    /// The outputs `j..j + 16 V` of [`block_vnni`]'s rows in 512-bit
    /// vectors: the integer sums of [`outputs`], and per 8 outputs the same
    /// f32 operations (lane by lane, so the same bits).
    ///
    /// # Safety
    ///
    /// As [`block_with`] with AVX-512F and VNNI, and `j + 16 V <= w.mp`.
    /// Always inlined into [`block_vnni`].
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    unsafe fn outputs_512<const R: usize, const V: usize, F: FrameMap>(
        w: &I8Matrix,
        fa: F,
        frames: &[[I8Frame<'_>; MAX_FRAMES]; R],
        nf: usize,
        y: &[*mut f32; R],
        ep: &Epilogue<'_>,
        j: usize,
    ) {
        let (mp, m, pq) = (w.mp, w.m, w.q.as_ptr());
        // Safety: AVX-512F and VNNI are present. Weight loads read 64 bytes
        // at (g * mp + j + 16 c) * 4 with g < frame_at[nf] / 4 <= kp / 4 and
        // j + 16 c + 16 <= mp: inside q [kp * mp]. Input loads read
        // u[4g'..4g' + 4] with g' < gpf, inside the frame's bytes.
        // Column sums of frame t are read at t * mp + j + 16 c..+16 <=
        // chunks * mp, scales at j + 16 c..+16 of frame t's row (`layout`); stores write
        // y[b][jv..jv + min(8, m - jv)].
        unsafe {
            let mut v = [[_mm512_setzero_ps(); V]; R];
            for t in 0..nf {
                let FrameAt { g0, gpf, cs, sc } = fa.at(t);
                let pu: [*const u8; R] = core::array::from_fn(|b| frames[b][t].u.as_ptr());
                macro_rules! wl {
                    ($g:expr, $c:expr) => {
                        _mm512_loadu_si512(pq.add(((g0 + $g) * mp + j + 16 * $c) * 4) as *const __m512i)
                    };
                }
                macro_rules! xl {
                    ($b:expr, $g:expr) => {
                        _mm512_set1_epi32(core::ptr::read_unaligned(pu[$b].add(4 * $g) as *const i32))
                    };
                }
                let mut acc = [[_mm512_setzero_si512(); V]; R];
                let mut g = 0;
                if R * V <= 4 {
                    // Odd groups on a second set of accumulators (see `Dot::FUSED`).
                    let mut odd = [[_mm512_setzero_si512(); V]; R];
                    while g + 2 <= gpf {
                        for c in 0..V {
                            let (w0, w1) = (wl!(g, c), wl!(g + 1, c));
                            for b in 0..R {
                                acc[b][c] = _mm512_dpbusd_epi32(acc[b][c], xl!(b, g), w0);
                                odd[b][c] = _mm512_dpbusd_epi32(odd[b][c], xl!(b, g + 1), w1);
                            }
                        }
                        g += 2;
                    }
                    for b in 0..R {
                        for c in 0..V {
                            acc[b][c] = _mm512_add_epi32(acc[b][c], odd[b][c]);
                        }
                    }
                }
                while g < gpf {
                    for c in 0..V {
                        let w0 = wl!(g, c);
                        for b in 0..R {
                            acc[b][c] = _mm512_dpbusd_epi32(acc[b][c], xl!(b, g), w0);
                        }
                    }
                    g += 1;
                }
                for b in 0..R {
                    // As in `outputs`: an all-zero frame leaves the row.
                    if let Kind::Quant(xq) = frames[b][t].quant.0 {
                        let (z, step) = (_mm512_set1_epi32(xq.zero), _mm512_set1_ps(xq.step));
                        for c in 0..V {
                            let jv = j + 16 * c;
                            let ti = if xq.zero == 0 {
                                acc[b][c]
                            } else {
                                let zc = _mm512_mullo_epi32(z, _mm512_loadu_si512(cs.add(jv) as *const __m512i));
                                _mm512_sub_epi32(acc[b][c], zc)
                            };
                            let s =
                                _mm512_mul_ps(_mm512_cvtepi32_ps(ti), _mm512_mul_ps(step, _mm512_loadu_ps(sc.add(jv))));
                            v[b][c] = if t == 0 { s } else { _mm512_add_ps(s, v[b][c]) };
                        }
                    }
                }
            }
            for (b, vb) in v.iter().enumerate() {
                for (c, &s) in vb.iter().enumerate() {
                    let hi = _mm256_castpd_ps(_mm512_extractf64x4_pd::<1>(_mm512_castps_pd(s)));
                    let halves = [_mm512_castps512_ps256(s), hi];
                    for (h, &sh) in halves.iter().enumerate() {
                        let jv = j + 16 * c + 8 * h;
                        if jv < m {
                            super::super::avx2::store(sh, y[b].add(jv), 0.0, (m - jv).min(8), jv, Some(ep));
                        }
                    }
                }
            }
        }
    }

    /// `R` rows against all of `w`, the frames of row `b` in `frames[b][..nf]`,
    /// the integer steps by `d`:
    /// for each 16 outputs (32 for one row, then 8 at a time) and each frame,
    /// integer accumulators, folded into f32 per row with the operations of
    /// the single row's chunk loop (`s = f32(acc - z colsum) * (sx s_j)`;
    /// the first frame's `s`, then `s + y`), then the epilogue.
    ///
    /// # Safety
    ///
    /// The CPU must support AVX2 and what `d` needs; `frames[b][..nf]`
    /// hold their `w.frame_at` bytes and none is NaN, `nf <= w.frames()`;
    /// `y[b]` is writable for `w.m` values, distinct rows; an epilogue's
    /// bias holds `w.m` values; `j0` a multiple of 8 (the outputs from it
    /// on are computed). Always inlined into its target-feature entry
    /// points.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    unsafe fn block_with<const R: usize, D: Dot, F: FrameMap>(
        d: D,
        w: &I8Matrix,
        fa: F,
        frames: &[[I8Frame<'_>; MAX_FRAMES]; R],
        nf: usize,
        y: [*mut f32; R],
        ep: &Epilogue<'_>,
        j0: usize,
    ) {
        let mp = w.mp;
        let mut j = j0;
        // Safety: forwarded; `j + 8 V <= mp` for each call.
        unsafe {
            if R == 1 {
                while j + 32 <= mp {
                    outputs::<R, 4, D, F>(d, w, fa, frames, nf, &y, ep, j);
                    j += 32;
                }
            }
            while j + 16 <= mp {
                outputs::<R, 2, D, F>(d, w, fa, frames, nf, &y, ep, j);
                j += 16;
            }
            while j < mp {
                outputs::<R, 1, D, F>(d, w, fa, frames, nf, &y, ep, j);
                j += 8;
            }
        }
    }

    /// The outputs `j..j + 8 V` of [`block`]'s rows.
    ///
    /// # Safety
    ///
    /// As [`block_with`], and `j + 8 V <= w.mp`. Always inlined into the
    /// target-feature entry points, so the intrinsics compile for them.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    unsafe fn outputs<const R: usize, const V: usize, D: Dot, F: FrameMap>(
        d: D,
        w: &I8Matrix,
        fa: F,
        frames: &[[I8Frame<'_>; MAX_FRAMES]; R],
        nf: usize,
        y: &[*mut f32; R],
        ep: &Epilogue<'_>,
        j: usize,
    ) {
        let (mp, m, pq) = (w.mp, w.m, w.q.as_ptr());
        // Safety: AVX2 is present. Weight loads read 32 bytes at (g * mp +
        // j + 8 v) * 4 with g < frame_at[nf] / 4 <= kp / 4 and j + 8 v + 8 <= mp:
        // inside q [kp * mp]. Input loads read u[4g'..4g' + 4] with g' <
        // gpf, inside the frame's bytes. Column sums of frame t are
        // read at t * mp + j + 8 v..+8 <= chunks * mp, scales at
        // j + 8 v..+8 of frame t's row (`layout`); stores write y[b][jv..jv + min(8, m - jv)].
        unsafe {
            let mut v = [[_mm256_setzero_ps(); V]; R];
            for t in 0..nf {
                let FrameAt { g0, gpf, cs, sc } = fa.at(t);
                let pu: [*const u8; R] = core::array::from_fn(|b| frames[b][t].u.as_ptr());
                let mut acc = [[_mm256_setzero_si256(); V]; R];
                // Macros, not closures (see `chunk`): weights and inputs of group `g`.
                macro_rules! wl {
                    ($g:expr, $c:expr) => {
                        _mm256_loadu_si256(pq.add(((g0 + $g) * mp + j + 8 * $c) * 4) as *const __m256i)
                    };
                }
                macro_rules! xl {
                    ($b:expr, $g:expr) => {
                        _mm256_set1_epi32(core::ptr::read_unaligned(pu[$b].add(4 * $g) as *const i32))
                    };
                }
                let mut g = 0;
                if D::FUSED && R * V <= 4 {
                    // A fused multiply-accumulate chains every group on
                    // its accumulator: with few accumulators, odd groups
                    // go to a second set (exact integers, so the same sums).
                    let mut odd = [[_mm256_setzero_si256(); V]; R];
                    while g + 2 <= gpf {
                        for c in 0..V {
                            let (w0, w1) = (wl!(g, c), wl!(g + 1, c));
                            for b in 0..R {
                                acc[b][c] = d.dot(acc[b][c], xl!(b, g), w0);
                                odd[b][c] = d.dot(odd[b][c], xl!(b, g + 1), w1);
                            }
                        }
                        g += 2;
                    }
                    for b in 0..R {
                        for c in 0..V {
                            acc[b][c] = _mm256_add_epi32(acc[b][c], odd[b][c]);
                        }
                    }
                }
                while g < gpf {
                    for c in 0..V {
                        let w0 = wl!(g, c);
                        for b in 0..R {
                            acc[b][c] = d.dot(acc[b][c], xl!(b, g), w0);
                        }
                    }
                    g += 1;
                }
                for b in 0..R {
                    // An all-zero frame leaves the row as it is (`1 * y`;
                    // for the first frame the zeros `v` starts with).
                    if let Kind::Quant(xq) = frames[b][t].quant.0 {
                        let (z, step) = (_mm256_set1_epi32(xq.zero), _mm256_set1_ps(xq.step));
                        for c in 0..V {
                            let jv = j + 8 * c;
                            // `f32(acc - z colsum) * (sx s)`, as `finish`; a
                            // zero point of 0 (a ReLU's output) subtracts 0.
                            let ti = if xq.zero == 0 {
                                acc[b][c]
                            } else {
                                let zc = _mm256_mullo_epi32(z, _mm256_loadu_si256(cs.add(jv) as *const __m256i));
                                _mm256_sub_epi32(acc[b][c], zc)
                            };
                            let s =
                                _mm256_mul_ps(_mm256_cvtepi32_ps(ti), _mm256_mul_ps(step, _mm256_loadu_ps(sc.add(jv))));
                            v[b][c] = if t == 0 { s } else { _mm256_add_ps(s, v[b][c]) };
                        }
                    }
                }
            }
            for (b, vb) in v.iter().enumerate() {
                for (c, &s) in vb.iter().enumerate() {
                    let jv = j + 8 * c;
                    if jv < m {
                        super::super::avx2::store(s, y[b].add(jv), 0.0, (m - jv).min(8), jv, Some(ep));
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gemv_t::gemv_t_ref;
    use dram_testing::Rng;
    use proptest::prelude::*;

    /// A frame is one chunk of at most CHUNK inputs: more overran the
    /// chunked products' stack buffer (8192: 4096 bytes past it, silently;
    /// 2^20: a segfault) and wrapped the i32 sums (140,000 ones gave
    /// -126288.5), so the constructors refuse it by name.
    #[test]
    fn frames_past_a_chunk_are_refused() {
        for f in [4097usize, 8192, 140_000] {
            let Err(e) = I8Matrix::quantize_frames(&vec![0.5; f], f, 1, 1) else { panic!("frame {f} accepted") };
            let e = e.to_string();
            assert!(e.contains(&format!("`frame` = {f}")) && e.contains("<= 4096"), "{e}");
            let Err(e) = I8Matrix::quantize_parts(&vec![0.5; f + 1], &[1, f], 1) else { panic!("part {f} accepted") };
            assert!(e.to_string().contains(&format!("`frame` = {f}")), "{e}");
        }
        assert!(I8Matrix::quantize_frames(&vec![0.5; 4093], 4093, 1, 1).is_ok(), "4093 pads to 4096");
        // The largest frame there is: exact on every tier, chunked or framed.
        let f = CHUNK;
        let w = I8Matrix::quantize_frames(&vec![1.0; 2 * f], f, 2, 1).unwrap();
        let x = vec![1.0f32; 2 * f];
        for k in Kernels::all_supported() {
            let mut y = [f32::NAN];
            k.gemv_t_i8(0.0, &mut y, &w, &x).unwrap();
            assert_eq!(y[0], (2 * f) as f32, "{}", k.tier());
            let mut store = Vec::new();
            let q = quantised(&k, &x, f, &mut store);
            let frames: Vec<I8Frame<'_>> = store.iter().zip(&q).map(|(u, &quant)| I8Frame { u, quant }).collect();
            let mut y = [f32::NAN];
            k.gemv_t_i8_frames(&mut y, &w, &frames, I8Epilogue::default()).unwrap();
            assert_eq!(y[0], (2 * f) as f32, "{}", k.tier());
        }
    }

    /// Frames of their own lengths or scales (`quantize_parts`) go through
    /// the frames products; the chunked ones cut them wrongly (frame 1's
    /// first inputs scaled as frame 0's: 105 where the product is 501) and
    /// now refuse them.
    #[test]
    fn chunked_products_refuse_frames_of_their_own() {
        let w = I8Matrix::quantize_parts(&[1.0, 100.0, 100.0, 100.0, 100.0, 100.0], &[1, 5], 1).unwrap();
        let mut x = vec![0.0f32; 12];
        x[0] = 1.0;
        x[4..9].fill(1.0);
        for k in Kernels::all_supported() {
            let mut y = [f32::NAN];
            let e = k.gemv_t_i8(0.0, &mut y, &w, &x).unwrap_err().to_string();
            assert!(e.contains("gemv_t_i8:") && e.contains("frames products"), "{e}");
            assert!(k.gemv_t_i8_fused(&mut y, &w, &[&x], &[0.0], false).is_err());
            let mut sc = crate::int8::I8RowScratch::default();
            let e = k.gemm_t_i8(0.0, &mut y, &w, &x, 1, I8Epilogue::default(), &mut sc).unwrap_err().to_string();
            assert!(e.contains("gemm_t_i8_stage:"), "{e}");
            assert!(y[0].is_nan(), "nothing written");
            let (mut u0, mut u1) = ([0u8; 4], [0u8; 8]);
            let q0 = k.quantize_frame(&x[..1], &mut u0).unwrap();
            let q1 = k.quantize_frame(&x[4..9], &mut u1).unwrap();
            let frames = [I8Frame { u: &u0, quant: q0 }, I8Frame { u: &u1, quant: q1 }];
            k.gemv_t_i8_frames(&mut y, &w, &frames, I8Epilogue::default()).unwrap();
            assert_eq!(y[0], 501.0, "{}", k.tier());
        }
        // Frames alike with one scale row (quantize_frames) are chunks.
        let w = I8Matrix::quantize_frames(&[1.0; 8], 4, 2, 1).unwrap();
        for k in Kernels::all_supported() {
            let mut y = [0.0f32];
            k.gemv_t_i8(0.0, &mut y, &w, &[1.0; 8]).unwrap();
            assert_eq!(y[0], 8.0);
        }
    }

    /// `x [frames * frame]` with each frame padded with zeros to `frame_bytes(frame)`.
    fn padded(x: &[f32], frame: usize) -> Vec<f32> {
        let fp = frame_bytes(frame);
        x.chunks(frame).flat_map(|f| f.iter().copied().chain(std::iter::repeat_n(0.0, fp - frame))).collect()
    }

    /// The frames of `x` quantised by `k` into `store`.
    fn quantised(k: &Kernels, x: &[f32], frame: usize, store: &mut Vec<Vec<u8>>) -> Vec<FrameQuant> {
        store.clear();
        x.chunks(frame)
            .map(|f| {
                let mut u = vec![0xA5u8; frame_bytes(frame)];
                let q = k.quantize_frame(f, &mut u).unwrap();
                store.push(u);
                q
            })
            .collect()
    }

    fn frames_of_parts(st: &[(Vec<u8>, FrameQuant)]) -> Vec<I8Frame<'_>> {
        st.iter().map(|(u, q)| I8Frame { u, quant: *q }).collect()
    }

    fn frames_of<'a>(store: &'a [Vec<u8>], q: &[FrameQuant]) -> Vec<I8Frame<'a>> {
        store.iter().zip(q).map(|(u, &quant)| I8Frame { u, quant }).collect()
    }

    #[test]
    fn hand_case_is_exact() {
        // Two frames of 2 inputs, one output: Bt = [127, -127 | 127, 127]^T,
        // s = 1. Frame 0 x = [1, -1]: sx = 2/127, z = 64, u = [127, 0] (see
        // the module's hand case): acc = 16129, colsum 0, 16129 * 2/127.
        // Frame 1 x = [0, 127]: sx = 1, z = 0, u = [0, 127]: 16129 * 1.
        // y = 16129 + 16129 * 2/127 (+ bias 1).
        let w = I8Matrix::quantize_frames(&[127.0, -127.0, 127.0, 127.0], 2, 2, 1).unwrap();
        assert_eq!((w.frame_len(), w.frames(), w.scales()), (Some(4), 2, &[1.0f32][..]));
        for k in Kernels::all_supported() {
            let (mut u0, mut u1) = ([9u8; 4], [9u8; 4]);
            let q0 = k.quantize_frame(&[1.0, -1.0], &mut u0).unwrap();
            let q1 = k.quantize_frame(&[0.0, 127.0], &mut u1).unwrap();
            assert_eq!((u0, u1), ([127, 0, 9, 9], [0, 127, 9, 9]), "{}", k.tier());
            assert_eq!(
                (q0.value(127), q0.value(0), q1.value(127)),
                (63.0 * (2.0 / 127.0), -64.0 * (2.0 / 127.0), 127.0)
            );
            let frames = [I8Frame { u: &u0, quant: q0 }, I8Frame { u: &u1, quant: q1 }];
            let mut y = [f32::NAN];
            k.gemv_t_i8_frames(&mut y, &w, &frames, I8Epilogue { bias: Some(&[1.0]), relu: true }).unwrap();
            assert_eq!(y[0], 16129.0 * 1.0f32 + 16129.0 * (2.0f32 / 127.0) + 1.0, "{}", k.tier());
        }
    }

    #[test]
    fn frames_equal_the_chunked_fused_product_bit_for_bit_on_every_tier() {
        let mut rng = Rng::new(21);
        let mut store = Vec::new();
        for frame in [1usize, 3, 4, 5, 17, 64, 73] {
            for nf in [1usize, 2, 3, 5, 9] {
                for m in [1usize, 5, 8, 17, 33, 64] {
                    let bt = rng.vec_f32(nf * frame * m, -0.7, 0.7);
                    let w = I8Matrix::quantize_frames(&bt, frame, nf, m).unwrap();
                    let mut x = rng.vec_f32(nf * frame, -2.0, 3.0);
                    if nf > 1 && m > 10 {
                        // An all-zero frame, first or later.
                        let t = m % nf;
                        x[t * frame..(t + 1) * frame].fill(0.0);
                    }
                    if m == 33 {
                        x.iter_mut().for_each(|v| *v = v.abs()); // ReLU outputs: z = 0
                    }
                    let bias = rng.vec_f32(m, -1.5, 1.5);
                    let xp = padded(&x, frame);
                    for relu in [false, true] {
                        // The reference: the chunked product in plain code, + bias, relu_ref.
                        let mut want = vec![0.0f32; m];
                        crate::int8::gemv_t_i8_ref(0.0, &mut want, &w, &xp);
                        for (v, b) in want.iter_mut().zip(&bias) {
                            *v += b;
                        }
                        if relu {
                            crate::reference::relu(&mut want);
                        }
                        for k in Kernels::all_supported() {
                            let q = quantised(&k, &x, frame, &mut store);
                            let mut got = vec![f32::NAN; m];
                            let ep = I8Epilogue { bias: Some(&bias), relu };
                            k.gemv_t_i8_frames(&mut got, &w, &frames_of(&store, &q), ep).unwrap();
                            assert_eq!(got, want, "{} frame={frame} nf={nf} m={m} relu={relu}", k.tier());
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn batched_rows_equal_single_rows_bit_for_bit() {
        let mut rng = Rng::new(22);
        for (frame, nf, m) in [(64usize, 3usize, 64usize), (73, 3, 64), (5, 2, 17), (16, 8, 8), (8, 1, 40)] {
            let bt = rng.vec_f32(nf * frame * m, -0.5, 0.5);
            let w = I8Matrix::quantize_frames(&bt, frame, nf, m).unwrap();
            let bias = rng.vec_f32(m, -1.0, 1.0);
            for n in [0usize, 1, 3, 4, 5, 9, 13] {
                let mut xs: Vec<Vec<f32>> = (0..n).map(|_| rng.vec_f32(nf * frame, -1.0, 2.0)).collect();
                if n > 5 {
                    xs[2][nf * frame - 1] = f32::NAN; // a NaN row among blocked ones
                    xs[4].fill(0.0); // an all-zero row
                    xs[5][..frame].fill(0.0); // a zero first frame
                }
                for k in Kernels::all_supported() {
                    let stores: Vec<(Vec<Vec<u8>>, Vec<FrameQuant>)> = xs
                        .iter()
                        .map(|x| {
                            let mut s = Vec::new();
                            let q = quantised(&k, x, frame, &mut s);
                            (s, q)
                        })
                        .collect();
                    for relu in [false, true] {
                        let ep = I8Epilogue { bias: Some(&bias), relu };
                        let mut want = vec![0.0f32; n * m];
                        for (r, (s, q)) in stores.iter().enumerate() {
                            k.gemv_t_i8_frames(&mut want[r * m..(r + 1) * m], &w, &frames_of(s, q), ep).unwrap();
                        }
                        let mut got = vec![f32::NAN; n * m];
                        let mut asked = Vec::new();
                        k.gemm_t_i8_frames(
                            &mut got,
                            &w,
                            n,
                            |r, out| {
                                asked.push(r);
                                let (s, q) = &stores[r];
                                for (o, f) in out.iter_mut().zip(frames_of(s, q)) {
                                    *o = f;
                                }
                                Ok(())
                            },
                            ep,
                        )
                        .unwrap();
                        assert_eq!(asked, (0..n).collect::<Vec<_>>(), "rows asked once each, in order");
                        let same = got.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits());
                        assert!(same, "{} frame={frame} nf={nf} m={m} n={n} relu={relu}", k.tier());
                        if n > 5 {
                            assert!(got[2 * m..3 * m].iter().all(|v| v.is_nan()));
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn hand_case_with_frames_of_their_own_lengths() {
        // Frames of 1 and 3 inputs, one output: Bt = [127 | 127, -127, 127]^T,
        // s = 1; frame 0 takes 4 bytes (1 padded), frame 1 4 (3 padded).
        // Frame 0 x = [2]: sx = 2/127, z = 0, u = [127]: 16129 * 2/127.
        // Frame 1 x = [0, 127, 0]: sx = 1, z = 0, u = [0, 127, 0]: -16129.
        let w = I8Matrix::quantize_parts(&[127.0, 127.0, -127.0, 127.0], &[1, 3], 1).unwrap();
        assert_eq!(
            (w.frame_len(), w.frames(), w.frame_bytes_of(0), w.frame_bytes_of(1)),
            (Some(4), 2, Some(4), Some(4))
        );
        // Each frame has scales of its own: 2 / 127 for frame 0's weight 2,
        // 1 / 127 for frame 1's; quantize_frames shares one row (2 / 127).
        let wp = I8Matrix::quantize_parts(&[2.0, 1.0], &[1, 1], 1).unwrap();
        assert_eq!(
            (wp.frame_scales(0), wp.frame_scales(1)),
            (Some(&[2.0f32 / 127.0][..]), Some(&[1.0f32 / 127.0][..]))
        );
        assert_eq!((wp.weight(0, 0), wp.weight(4, 0)), (127, 127));
        let wf = I8Matrix::quantize_frames(&[2.0, 1.0], 1, 2, 1).unwrap();
        assert_eq!((wf.frame_scales(1), wf.weight(4, 0)), (Some(&[2.0f32 / 127.0][..]), 64));
        let w5 = I8Matrix::quantize_parts(&[1.0; 6], &[1, 5], 1).unwrap();
        assert_eq!((w5.frame_len(), w5.frame_bytes_of(1), w5.frame_bytes_of(2)), (None, Some(8), None));
        for k in Kernels::all_supported() {
            let (mut u0, mut u1) = ([9u8; 4], [9u8; 4]);
            let q0 = k.quantize_frame(&[2.0], &mut u0).unwrap();
            let q1 = k.quantize_frame(&[0.0, 127.0, 0.0], &mut u1).unwrap();
            assert_eq!((u0, u1), ([127, 9, 9, 9], [0, 127, 0, 9]), "{}", k.tier());
            let frames = [I8Frame { u: &u0, quant: q0 }, I8Frame { u: &u1, quant: q1 }];
            let mut y = [f32::NAN];
            k.gemv_t_i8_frames(&mut y, &w, &frames, I8Epilogue { bias: Some(&[0.5]), relu: false }).unwrap();
            assert_eq!(y[0], (-16129.0f32 + 16129.0 * (2.0f32 / 127.0)) + 0.5, "{}", k.tier());
            // A frame of another length than the weight's is named.
            let e = k.gemv_t_i8_frames(&mut y, &w5, &frames, I8Epilogue::default()).unwrap_err();
            assert_eq!(e, ShapeError::Len { op: "gemv_t_i8_frames", arg: "frame (bytes)", expected: 8, got: 4 });
        }
        let e = I8Matrix::quantize_parts(&[1.0; 4], &[1, 0, 3], 1).unwrap_err();
        assert!(matches!(e, ShapeError::Dim { arg: "frame", .. }), "{e:?}");
        let e = I8Matrix::quantize_parts(&[1.0; 4], &[2, 3], 1).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "i8_quantize_parts", arg: "bt", expected: 5, got: 4 });
    }

    /// Frames of their own lengths (an LSTM layer's input and hidden
    /// state): every tier and the batched product give the scalar tier's
    /// bits, which stay within the per-frame error bound of the exact
    /// product; frames all alike give the matrix of `quantize_frames`.
    #[test]
    fn frames_of_their_own_lengths_agree_on_every_tier_and_batched() {
        let mut rng = Rng::new(24);
        let scalar = Kernels::for_tier(Tier::Scalar).unwrap();
        for lens in [vec![73usize, 128], vec![194, 128], vec![128, 128], vec![5, 1, 9], vec![3], vec![2, 40, 7, 16]] {
            let total: usize = lens.iter().sum();
            let starts: Vec<usize> = lens
                .iter()
                .scan(0, |a, &l| {
                    let s = *a;
                    *a += l;
                    Some(s)
                })
                .collect();
            for m in [8usize, 17, 48, 512] {
                // Frames of weights of different magnitudes (a scale mixed
                // up between frames is then far outside the bound).
                let bt: Vec<f32> = lens
                    .iter()
                    .enumerate()
                    .flat_map(|(t, &l)| {
                        let r = 0.6 * [1.0f32, 0.05, 2.0, 0.3][t % 4];
                        rng.vec_f32(l * m, -r, r)
                    })
                    .collect();
                let w = I8Matrix::quantize_parts(&bt, &lens, m).unwrap();
                // Frame t's weights and scales: those of its rows alone.
                for (t, (&l, &s0)) in lens.iter().zip(&starts).enumerate() {
                    let alone = I8Matrix::quantize(&bt[s0 * m..(s0 + l) * m], GemvTDims { k: l, m }).unwrap();
                    assert_eq!(w.frame_scales(t), Some(alone.scales()), "{lens:?} m={m} frame {t}");
                    let at: usize = lens[..t].iter().map(|&l| frame_bytes(l)).sum();
                    for p in 0..l {
                        for j in 0..m {
                            assert_eq!(w.weight(at + p, j), alone.weight(p, j), "{lens:?} m={m} frame {t} ({p}, {j})");
                        }
                    }
                }
                assert_eq!(w.frame_scales(lens.len()), None);
                let bias = rng.vec_f32(m, -1.0, 1.0);
                let n = 9;
                let mut xs: Vec<Vec<f32>> = (0..n).map(|_| rng.vec_f32(total, -1.5, 2.5)).collect();
                xs[3][..lens[0]].fill(0.0); // a zero first frame
                xs[6].iter_mut().for_each(|v| *v = v.abs()); // z = 0
                // Each row's frames quantised by `k` into its own buffers.
                let quant = |k: &Kernels, x: &[f32]| -> Vec<(Vec<u8>, FrameQuant)> {
                    lens.iter()
                        .zip(&starts)
                        .map(|(&l, &s)| {
                            let mut u = vec![0x5Au8; frame_bytes(l)];
                            let q = k.quantize_frame(&x[s..s + l], &mut u).unwrap();
                            (u, q)
                        })
                        .collect()
                };
                let ep = I8Epilogue { bias: Some(&bias), relu: false };
                let mut want = vec![0.0f32; n * m];
                for (r, x) in xs.iter().enumerate() {
                    let st = quant(&scalar, x);
                    scalar.gemv_t_i8_frames(&mut want[r * m..(r + 1) * m], &w, &frames_of_parts(&st), ep).unwrap();
                    // Within the bound of the exact product.
                    for j in 0..m {
                        let (mut exact, mut b) = (bias[j] as f64, 0.0f64);
                        for (t, (&l, &st0)) in lens.iter().zip(&starts).enumerate() {
                            let s = w.frame_scales(t).unwrap()[j] as f64;
                            let xs = &x[st0..st0 + l];
                            let (lo, hi) = range_scalar(xs);
                            let sx = ((hi - lo) / 127.0) as f64;
                            for (p, &v) in xs.iter().enumerate() {
                                let bw = bt[(st0 + p) * m + j] as f64;
                                exact += bw * v as f64;
                                b += sx * bw.abs() + 0.5 * s * (v as f64).abs() + sx * s;
                            }
                        }
                        let got = want[r * m + j] as f64;
                        let b = b * (1.0 + 1e-5) + 1e-5 * exact.abs() + 1e-6;
                        assert!((got - exact).abs() <= b, "{lens:?} m={m} r={r} j={j}: {got} vs {exact} (bound {b})");
                    }
                }
                for k in Kernels::all_supported() {
                    let stores: Vec<_> = xs.iter().map(|x| quant(&k, x)).collect();
                    let mut single = vec![f32::NAN; n * m];
                    for (r, st) in stores.iter().enumerate() {
                        k.gemv_t_i8_frames(&mut single[r * m..(r + 1) * m], &w, &frames_of_parts(st), ep).unwrap();
                    }
                    let mut batched = vec![f32::NAN; n * m];
                    k.gemm_t_i8_frames(
                        &mut batched,
                        &w,
                        n,
                        |r, out| {
                            for (o, f) in out.iter_mut().zip(frames_of_parts(&stores[r])) {
                                *o = f;
                            }
                            Ok(())
                        },
                        ep,
                    )
                    .unwrap();
                    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(&single), bits(&want), "{} {lens:?} m={m}: single", k.tier());
                    assert_eq!(bits(&batched), bits(&want), "{} {lens:?} m={m}: batched", k.tier());
                }
            }
        }
    }

    #[test]
    fn quantize_frame_matches_the_chunk_quantisation() {
        let mut rng = Rng::new(23);
        for n in [0usize, 1, 7, 8, 31, 32, 33, 64, 73] {
            let x = rng.vec_f32(n, -1.5, 4.0);
            let (lo, hi) = range_scalar(&x);
            let xq = XQuant::from_range(lo, hi).unwrap();
            for k in Kernels::all_supported() {
                let mut u = vec![200u8; frame_bytes(n)];
                let q = k.quantize_frame(&x, &mut u).unwrap();
                match xq {
                    None => assert_eq!(q, FrameQuant::ZERO),
                    Some(xq) => {
                        assert_eq!(q, FrameQuant(Kind::Quant(xq)), "{}", k.tier());
                        for (i, (&b, &v)) in u.iter().zip(&x).enumerate() {
                            assert_eq!(b, xq.quantize(v), "{} n={n} i={i}", k.tier());
                            assert!((q.value(b) - v).abs() <= 0.5 * xq.step * (1.0 + 1e-5), "{} {v}", k.tier());
                        }
                    }
                }
                assert!(u[n..].iter().all(|&b| b == 200), "the padding is left as it is");
            }
        }
        for k in Kernels::all_supported() {
            let mut u = [7u8; 12];
            assert_eq!(k.quantize_frame(&[0.0; 9], &mut u).unwrap(), FrameQuant::ZERO);
            assert_eq!(u, [0, 0, 0, 0, 0, 0, 0, 0, 0, 7, 7, 7]);
            for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
                let mut x = [1.0f32; 9];
                x[8] = bad;
                let q = k.quantize_frame(&x, &mut u).unwrap();
                assert!(q.is_nan() && q.value(3).is_nan() && u[..9].iter().all(|&b| b == 0), "{} {bad}", k.tier());
            }
        }
    }

    /// The range reduction finds an extreme in whichever lane it lies (the
    /// SIMD tiers reduce lanes by a shuffle tree), on every tier.
    #[test]
    fn the_frame_range_finds_an_extreme_in_every_lane() {
        let mut rng = Rng::new(31);
        for n in [8usize, 16, 24, 64, 67] {
            let base = rng.vec_f32(n, -0.5, 0.5);
            for p in 0..n {
                for extreme in [-3.0f32, 3.0] {
                    let mut x = base.clone();
                    x[p] = extreme;
                    let (lo, hi) = range_scalar(&x);
                    let want = FrameQuant(Kind::Quant(XQuant::from_range(lo, hi).unwrap().unwrap()));
                    for k in Kernels::all_supported() {
                        let mut u = vec![0u8; frame_bytes(n)];
                        assert_eq!(k.quantize_frame(&x, &mut u).unwrap(), want, "{} n={n} p={p} {extreme}", k.tier());
                    }
                }
            }
        }
    }

    #[test]
    fn a_nan_frame_gives_nan_and_lengths_are_named() {
        let k = crate::kernels();
        let w = I8Matrix::quantize_frames(&[0.5f32; 2 * 3 * 4], 3, 2, 4).unwrap();
        let (u, mut un) = ([1u8; 4], [0u8; 4]);
        let qn = k.quantize_frame(&[1.0, f32::NAN, 0.0], &mut un).unwrap();
        let good = I8Frame { u: &u, quant: k.quantize_frame(&[1.0, 2.0, 3.0], &mut [0u8; 4]).unwrap() };
        for kern in Kernels::all_supported() {
            let mut y = [0.0f32; 4];
            let frames = [good, I8Frame { u: &un, quant: qn }];
            kern.gemv_t_i8_frames(&mut y, &w, &frames, I8Epilogue { bias: Some(&[0.0; 4]), relu: true }).unwrap();
            assert!(y.iter().all(|v| v.is_nan()), "{} {y:?}", kern.tier());
        }
        let ep = I8Epilogue::default();
        let e = k.gemv_t_i8_frames(&mut [0.0; 4], &w, &[good], ep).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "gemv_t_i8_frames", arg: "frames", expected: 2, got: 1 });
        let short = I8Frame { u: &u[..3], quant: good.quant };
        let e = k.gemv_t_i8_frames(&mut [0.0; 4], &w, &[good, short], ep).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "gemv_t_i8_frames", arg: "frame (bytes)", expected: 4, got: 3 });
        let e = k.gemv_t_i8_frames(&mut [0.0; 3], &w, &[good, good], ep).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "gemv_t_i8_frames", arg: "y", expected: 4, got: 3 });
        let e = k.gemv_t_i8_frames(&mut [0.0; 4], &w, &[good, good], I8Epilogue { bias: Some(&[0.0]), relu: false });
        assert_eq!(e.unwrap_err(), ShapeError::Len { op: "gemv_t_i8_frames", arg: "bias", expected: 4, got: 1 });
        let plain = I8Matrix::quantize(&[0.5f32; 6 * 4], GemvTDims { k: 6, m: 4 }).unwrap();
        let e = k.gemv_t_i8_frames(&mut [0.0; 4], &plain, &[good, good], ep).unwrap_err();
        assert!(matches!(e, ShapeError::Mismatch { op: "gemv_t_i8_frames", .. }), "{e}");
        let e = k
            .gemm_t_i8_frames(
                &mut [0.0; 8],
                &w,
                2,
                |r, out| {
                    out.fill(good);
                    if r == 0 { Ok(()) } else { Err(ShapeError::Overflow { op: "caller", arg: "row 1" }) }
                },
                ep,
            )
            .unwrap_err();
        assert_eq!(e, ShapeError::Overflow { op: "caller", arg: "row 1" }, "the caller's error comes back");
        let e = k.gemm_t_i8_frames(&mut [0.0; 7], &w, 2, |_, _| Ok(()), ep).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "gemm_t_i8_frames", arg: "y", expected: 8, got: 7 });
        let e = k.gemm_t_i8_frames(&mut [0.0; 8], &w, 2, |_, _| Ok(()), ep).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "gemm_t_i8_frames", arg: "frame (bytes)", expected: 4, got: 0 });
        let e = I8Matrix::quantize_frames(&[0.0; 5], 3, 2, 1).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "i8_quantize_frames", arg: "bt", expected: 6, got: 5 });
        let e = I8Matrix::quantize_frames(&[], 0, 2, 1).unwrap_err();
        assert_eq!(e, ShapeError::Dim { op: "i8_quantize_frames", arg: "frame", value: 0, requirement: ">= 1" });
        let e = k.quantize_frame(&[1.0; 5], &mut [0u8; 4]).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "quantize_frame", arg: "u", expected: 8, got: 4 });
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]
        /// Against the exact f64 product: within the module doc's bound,
        /// summed over the frames (each quantised by its own range).
        #[test]
        fn the_error_stays_within_the_per_frame_bound(
            frame in 1usize..80, nf in 1usize..5, m in 1usize..40, seed in 0u64..1000,
            wr in 0.01f32..4.0, xlo in -3.0f32..0.5, xw in 0.01f32..5.0,
        ) {
            let mut rng = Rng::new(seed);
            let bt = rng.vec_f32(nf * frame * m, -wr, wr);
            let x = rng.vec_f32(nf * frame, xlo, xlo + xw);
            let w = I8Matrix::quantize_frames(&bt, frame, nf, m).unwrap();
            let k = crate::kernels();
            let mut store = Vec::new();
            let q = quantised(k, &x, frame, &mut store);
            let mut got = vec![0.0f32; m];
            k.gemv_t_i8_frames(&mut got, &w, &frames_of(&store, &q), I8Epilogue::default()).unwrap();
            let (b64, x64): (Vec<f64>, Vec<f64>) =
                (bt.iter().map(|&v| v as f64).collect(), x.iter().map(|&v| v as f64).collect());
            let mut exact = vec![0.0f64; m];
            gemv_t_ref(0.0, &mut exact, &b64, &x64, GemvTDims { k: nf * frame, m });
            for j in 0..m {
                let s = w.scales()[j] as f64;
                let mut b = 0.0f64;
                for (t, xs) in x.chunks(frame).enumerate() {
                    let (lo, hi) = range_scalar(xs);
                    let sx = ((hi - lo) / 127.0) as f64;
                    let sw: f64 = (0..frame).map(|p| (bt[(t * frame + p) * m + j] as f64).abs()).sum();
                    let sxa: f64 = xs.iter().map(|&v| (v as f64).abs()).sum();
                    b += sx * sw + 0.5 * s * sxa + frame as f64 * sx * s;
                }
                let b = b * (1.0 + 1e-5) + 1e-6;
                prop_assert!((got[j] as f64 - exact[j]).abs() <= b, "j={} got {} exact {} bound {}", j, got[j], exact[j], b);
            }
        }
    }
}
