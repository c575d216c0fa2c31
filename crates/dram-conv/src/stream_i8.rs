//! Streaming with an int8 history: the same causal convolution as
//! [`ConvStream`], for int8 weights ([`I8Matrix::quantize_frames`]), with
//! each frame quantised once, when it enters the history
//! ([`Kernels::quantize_frame`]: its own range), and kept as `u8`.
//!
//! Against an f32 ring whose `K` taps an int8 product quantises again on
//! every step, this stores a quarter of the bytes (a batch of avatars keeps
//! its histories in cache) and finds one frame's range per step instead of
//! `K` frames'. The ring holds `(K-1) d + 1` frames: the current frame is
//! quantised straight into the slot it will occupy, and the oldest tap is
//! the slot the next frame overwrites. Nothing is allocated after
//! [`I8ConvStream::new`].

use crate::dims::ConvDims;
use crate::stream::ConvStream;
use dram_kernels::int8::{FrameQuant, I8Epilogue, I8Frame, I8Matrix, frame_bytes};
use dram_kernels::{AVec, Kernels, LINE, ShapeError};

/// The most taps a step takes (the largest kernel a model config allows).
const MAX_TAPS: usize = 64;

/// The per-stream state of one convolution with an int8 history.
#[derive(Debug, Clone)]
pub struct I8ConvStream {
    dims: ConvDims,
    /// Bytes per frame, `frame_bytes(in_ch)`.
    fb: usize,
    /// Bytes per slot: `fb` rounded up to whole cache lines, so that every
    /// frame starts a line (a 64-channel frame is one line, not two).
    stride: usize,
    /// `(K-1) d + 1` slots of `stride` bytes, a frame in the first `fb` of
    /// each; 64-byte aligned.
    u: AVec<u8>,
    /// How each slot's frame was quantised.
    quant: Vec<FrameQuant>,
    /// The slot of the newest frame.
    newest: usize,
}

impl I8ConvStream {
    /// A stream at the start of a sequence (all history zero).
    pub fn new(dims: ConvDims) -> I8ConvStream {
        let (fb, slots) = (frame_bytes(dims.in_ch), dims.history() + 1);
        let stride = fb.div_ceil(LINE) * LINE;
        I8ConvStream {
            dims,
            fb,
            stride,
            u: AVec::zeroed(slots * stride),
            quant: vec![FrameQuant::ZERO; slots],
            newest: 0,
        }
    }

    /// The dims this stream was made for.
    pub fn dims(&self) -> ConvDims {
        self.dims
    }

    /// Back to the start of a sequence.
    pub fn reset(&mut self) {
        self.u.fill(0);
        self.quant.fill(FrameQuant::ZERO);
        self.newest = 0;
    }

    fn slots(&self) -> usize {
        self.quant.len()
    }

    /// The slot of tap `j` (frame `t - (K-1-j) d`) once the newest frame is
    /// in `newest` (`< slots`; the shift `(K-1-j) d <= (K-1) d < slots`, so
    /// one conditional subtraction instead of a division).
    #[inline]
    fn tap_slot(&self, newest: usize, j: usize) -> usize {
        let ConvDims { kernel, dilation, .. } = self.dims;
        let s = self.slots();
        let back = (kernel - 1 - j) * dilation;
        if newest >= back { newest - back } else { newest + s - back }
    }

    /// Quantises the current frame `x_t[in]` into the history (it becomes
    /// the last tap; the oldest frame leaves at the next load). On error
    /// nothing changes.
    pub fn load(&mut self, k: &Kernels, x_t: &[f32]) -> Result<(), ShapeError> {
        ShapeError::check_len("I8ConvStream::load", "x_t", self.dims.in_ch, x_t.len())?;
        let slot = if self.newest + 1 == self.slots() { 0 } else { self.newest + 1 };
        let q = k.quantize_frame(x_t, &mut self.u[slot * self.stride..slot * self.stride + self.fb])?;
        self.quant[slot] = q;
        self.newest = slot;
        Ok(())
    }

    /// The `K` taps of the frame loaded last, oldest first (tap `j` is frame
    /// `t - (K-1-j) d`), written into `out[..K]`: what
    /// [`Kernels::gemv_t_i8_frames`] takes. Returns `false` (and writes
    /// nothing) unless `out` is `K` long.
    pub fn frames<'a>(&'a self, out: &mut [I8Frame<'a>]) -> bool {
        if out.len() != self.dims.kernel {
            return false;
        }
        for (j, o) in out.iter_mut().enumerate() {
            let s = self.tap_slot(self.newest, j);
            *o = I8Frame { u: &self.u[s * self.stride..s * self.stride + self.fb], quant: self.quant[s] };
        }
        true
    }

    /// Consumes frame `x_t[in]` and writes `y_t[out] = relu?(bias + W taps)`
    /// with `w` the weight as [`I8Matrix::quantize_frames`] of the tap-major
    /// `W^T [K * in, out]` (frame = `in`, frames = `K`). On error nothing
    /// changes.
    pub fn step(
        &mut self,
        k: &Kernels,
        w: &I8Matrix,
        bias: &[f32],
        relu: bool,
        x_t: &[f32],
        y_t: &mut [f32],
    ) -> Result<(), ShapeError> {
        let op = "I8ConvStream::step";
        let ConvDims { in_ch, out_ch, kernel, .. } = self.dims;
        ShapeError::check_len(op, "weight frames", kernel, w.frames())?;
        ShapeError::check_len(op, "weight frame bytes", self.fb, w.frame_len().unwrap_or(0))?;
        // Frames of 1-3 inputs pad to the bytes of 4: a weight of fewer
        // input channels passed the byte check and ignored the rest.
        ShapeError::check_len(op, "weight frame inputs", in_ch, w.frame_inputs(0).unwrap_or(0))?;
        ShapeError::check_len(op, "weight outputs", out_ch, w.dims().m)?;
        ShapeError::check_len(op, "bias", out_ch, bias.len())?;
        ShapeError::check_len(op, "x_t", in_ch, x_t.len())?;
        ShapeError::check_len(op, "y_t", out_ch, y_t.len())?;
        if kernel > MAX_TAPS {
            return Err(ShapeError::Dim { op, arg: "kernel", value: kernel, requirement: "<= 64" });
        }
        self.load(k, x_t)?;
        // On the stack for every kernel a model has (K <= 64): nothing is
        // allocated per step (a vector was, past K = 8). The common kernels
        // take a small array: one of 64 taps costs its initialisation.
        let ep = I8Epilogue { bias: Some(bias), relu };
        if kernel <= 8 {
            let mut taps = [I8Frame::EMPTY; 8];
            let t = &mut taps[..kernel];
            self.frames(t);
            return k.gemv_t_i8_frames(y_t, w, t, ep);
        }
        let mut taps = [I8Frame::EMPTY; MAX_TAPS];
        let t = &mut taps[..kernel];
        self.frames(t);
        k.gemv_t_i8_frames(y_t, w, t, ep)
    }

    /// Hints the CPU to fetch what the next [`I8ConvStream::load`] and
    /// [`I8ConvStream::frames`] touch (a batch calls it for a stream ahead
    /// of the one it steps).
    pub fn prefetch(&self) {
        let next = if self.newest + 1 == self.slots() { 0 } else { self.newest + 1 };
        for j in 0..self.dims.kernel {
            let s = self.tap_slot(next, j);
            if let (Some(row), Some(q)) =
                (self.u.get(s * self.stride..s * self.stride + self.fb), self.quant.get(s..s + 1))
            {
                dram_kernels::prefetch(row);
                dram_kernels::prefetch(q);
            }
        }
    }

    /// Hints the CPU to fetch this stream's own fields, so that a later
    /// [`I8ConvStream::prefetch`] finds the addresses without waiting.
    pub fn prefetch_state(&self) {
        dram_kernels::prefetch(core::slice::from_ref(self));
    }

    /// The same history from an f32 stream (each frame quantised as
    /// [`I8ConvStream::load`] would have).
    pub fn from_f32(k: &Kernels, s: &ConvStream) -> I8ConvStream {
        let mut q = I8ConvStream::new(s.dims());
        for f in s.history_frames() {
            // Every history frame holds `in_ch` values.
            let _ = q.load(k, f);
        }
        q
    }

    /// The history as an f32 stream, each value dequantised (within half a
    /// quantisation step; a non-finite frame becomes NaN).
    pub fn to_f32(&self) -> ConvStream {
        let mut s = ConvStream::new(self.dims);
        let hist = self.dims.history();
        let mut frame = vec![0.0f32; self.dims.in_ch];
        // Oldest first: the slots after `newest`, up to and including it.
        for age in (0..hist).rev() {
            let slot = (self.newest + self.slots() - age) % self.slots();
            let (u, q) = (&self.u[slot * self.stride..], self.quant[slot]);
            for (v, &b) in frame.iter_mut().zip(u) {
                *v = q.value(b);
            }
            // `frame` holds `in` values: the push cannot fail.
            let _ = s.push(&frame);
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dims::{ConvParams, SeqDims};
    use crate::fast::{ConvWorkspace, conv1d_forward};
    use dram_testing::Rng;
    use proptest::prelude::*;

    /// `W [out, in, K]` as the frames matrix: tap-major `W^T [K * in, out]`.
    fn frames_weight(dims: ConvDims, w: &[f32]) -> I8Matrix {
        let ConvDims { in_ch, out_ch, kernel, .. } = dims;
        let mut bt = vec![0.0f32; kernel * in_ch * out_ch];
        for o in 0..out_ch {
            for i in 0..in_ch {
                for j in 0..kernel {
                    bt[(j * in_ch + i) * out_ch + o] = w[(o * in_ch + i) * kernel + j];
                }
            }
        }
        I8Matrix::quantize_frames(&bt, in_ch, kernel, out_ch).unwrap()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        /// Streaming equals the definition: each step is the frames product
        /// over the f32 stream's taps quantised frame by frame (bit for bit,
        /// every tier), and close to the f32 batch convolution, which runs on
        /// the sequence followed by NaN frames (causal outputs before them
        /// stay finite). After the NaN frames enter, the outputs are NaN.
        #[test]
        fn streaming_equals_the_quantised_taps_with_nan_poisoned_tail(
            in_ch in 1usize..=9, out_ch in 1usize..=9, kernel in 1usize..=4, dilation in 1usize..=8,
            time in 1usize..=40, pad in 1usize..=3, relu in any::<bool>(), seed in any::<u64>(),
        ) {
            let mut rng = Rng::new(seed);
            let dims = ConvDims::new(in_ch, out_ch, kernel, dilation).unwrap();
            let w = rng.vec_f32(dims.weight_len(), -1.0, 1.0);
            let b = rng.vec_f32(out_ch, -1.0, 1.0);
            let wq = frames_weight(dims, &w);
            let mut x = rng.vec_f32(time * in_ch, -1.0, 1.0);
            x.extend(std::iter::repeat_n(f32::NAN, pad * in_ch));
            let fb = frame_bytes(in_ch);
            for k in Kernels::all_supported() {
                let mut yb = vec![0.0f32; (time + pad) * out_ch];
                let p = ConvParams { weight: &w, bias: &b };
                conv1d_forward(&k, dims, SeqDims::new(1, time + pad), p, &x, &mut yb, &mut ConvWorkspace::new()).unwrap();
                let (mut s, mut f) = (I8ConvStream::new(dims), ConvStream::new(dims));
                let mut taps = vec![0.0f32; kernel * in_ch];
                for t in 0..time + pad {
                    let xt = &x[t * in_ch..(t + 1) * in_ch];
                    let mut y = vec![f32::NAN; out_ch];
                    s.step(&k, &wq, &b, relu, xt, &mut y).unwrap();
                    // The definition: the f32 taps, each padded to fb, fused product.
                    f.gather_taps(xt, &mut taps).unwrap();
                    f.push(xt).unwrap();
                    let padded: Vec<f32> = taps
                        .chunks(in_ch)
                        .flat_map(|c| c.iter().copied().chain(std::iter::repeat_n(0.0, fb - in_ch)))
                        .collect();
                    let mut want = vec![0.0f32; out_ch];
                    k.gemv_t_i8_fused(&mut want, &wq, &[&padded], &b, relu).unwrap();
                    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    prop_assert_eq!(bits(&y), bits(&want), "{} t={}: {:?} vs {:?}", k.tier(), t, y, want);
                    if t >= time {
                        prop_assert!(y.iter().all(|v| v.is_nan()), "{} t={}: a NaN tap gives NaN", k.tier(), t);
                        continue;
                    }
                    for o in 0..out_ch {
                        let exact = if relu { yb[t * out_ch + o].max(0.0) } else { yb[t * out_ch + o] };
                        // Each of the K*in products is off by at most ~1.5% of
                        // a weight (|w| <= 1) times |x| <= 1, plus rounding.
                        let tol = 0.02 * (kernel * in_ch) as f32 + 1e-5;
                        prop_assert!((y[o] - exact).abs() <= tol, "{} t={} o={}: {} vs {}", k.tier(), t, o, y[o], exact);
                    }
                }
            }
        }
    }

    /// A weight of 1-3 input channels pads to the bytes of 4: on a stream
    /// of 4 inputs it passed the byte check and gave 3 where 4 was due.
    #[test]
    fn step_refuses_a_weight_of_fewer_inputs() {
        let k = dram_kernels::kernels();
        let d4 = ConvDims::new(4, 1, 1, 1).unwrap();
        let w3 = I8Matrix::quantize_frames(&[1.0f32; 3], 3, 1, 1).unwrap();
        let mut s = I8ConvStream::new(d4);
        let mut y = [f32::NAN];
        let e = s.step(k, &w3, &[0.0], false, &[1.0; 4], &mut y).unwrap_err().to_string();
        assert!(e.contains("weight frame inputs"), "{e}");
        assert!(y[0].is_nan(), "nothing written");
        let w4 = I8Matrix::quantize_frames(&[1.0f32; 4], 4, 1, 1).unwrap();
        s.step(k, &w4, &[0.0], false, &[1.0; 4], &mut y).unwrap();
        assert_eq!(y[0], 4.0);
    }

    #[test]
    fn hand_case_two_taps_dilation_two() {
        // in = out = 1, K = 2, d = 2: y[t] = W0 x[t-2] + W1 x[t] + b, with
        // W = [1, 1] (s = 1/127, q = 127) and x = 1, 2, 3, ... Each frame of
        // one value v > 0 quantises exactly: sx = v/127, u = 127, so
        // acc = 127 * 127 and each tap gives 16129 * (v/127 * 1/127).
        let dims = ConvDims::new(1, 1, 2, 2).unwrap();
        let wq = frames_weight(dims, &[1.0, 1.0]);
        let k = dram_kernels::kernels();
        let mut s = I8ConvStream::new(dims);
        let tap = |v: f32| 16129.0 * ((v / 127.0) * (1.0f32 / 127.0));
        let mut y = [0.0f32];
        // The zero history adds nothing; the newer tap's term is added to the older's (`s + y`).
        for (x, want, exact) in
            [(1.0f32, tap(1.0) + 0.5, 1.5f32), (2.0, tap(2.0) + 0.5, 2.5), (3.0, (tap(3.0) + tap(1.0)) + 0.5, 4.5)]
        {
            s.step(k, &wq, &[0.5], false, &[x], &mut y).unwrap();
            assert_eq!(y[0], want, "x = {x}");
            assert!((y[0] - exact).abs() < 1e-5, "x = {x}");
        }
        s.reset();
        s.step(k, &wq, &[0.5], false, &[3.0], &mut y).unwrap();
        assert_eq!(y[0], tap(3.0) + 0.5, "reset clears the history");
    }

    /// Every frame of the history starts a cache line, whatever the
    /// channel count (a 64-channel frame is then one line).
    #[test]
    fn every_frame_starts_a_cache_line() {
        let k = dram_kernels::kernels();
        for in_ch in [1usize, 5, 64, 73, 146] {
            let dims = ConvDims::new(in_ch, 4, 3, 4).unwrap();
            let mut s = I8ConvStream::new(dims);
            for t in 0..20 {
                s.load(k, &vec![t as f32; in_ch]).unwrap();
                let mut taps = [I8Frame::EMPTY; 3];
                assert!(s.frames(&mut taps));
                for f in &taps {
                    assert_eq!(f.u.as_ptr() as usize % LINE, 0, "in {in_ch} frame {t}");
                    assert_eq!(f.u.len(), frame_bytes(in_ch));
                }
            }
        }
    }

    #[test]
    fn conversion_keeps_the_history() {
        let mut rng = Rng::new(3);
        let dims = ConvDims::new(5, 4, 3, 3).unwrap();
        let wq = frames_weight(dims, &rng.vec_f32(dims.weight_len(), -1.0, 1.0));
        let b = rng.vec_f32(4, -1.0, 1.0);
        let k = dram_kernels::kernels();
        let xs: Vec<Vec<f32>> = (0..11).map(|_| rng.vec_f32(5, -2.0, 2.0)).collect();
        let (mut q, mut f) = (I8ConvStream::new(dims), ConvStream::new(dims));
        for x in &xs[..8] {
            q.load(k, x).unwrap();
            f.push(x).unwrap();
        }
        // An int8 stream made from the f32 history steps as the one that saw the frames.
        let mut c = I8ConvStream::from_f32(k, &f);
        for x in &xs[8..] {
            let (mut y1, mut y2) = ([0.0f32; 4], [0.0f32; 4]);
            q.step(k, &wq, &b, true, x, &mut y1).unwrap();
            c.step(k, &wq, &b, true, x, &mut y2).unwrap();
            assert_eq!(y1, y2);
        }
        // And back: the f32 history within half a step of the frames.
        let back = q.to_f32();
        let got: Vec<&[f32]> = back.history_frames().collect();
        assert_eq!(got.len(), 6);
        for (g, x) in got.iter().zip(&xs[5..]) {
            let step = x.iter().fold(0.0f32, |a, &v| a.max(v)) - x.iter().fold(0.0f32, |a, &v| a.min(v));
            for (a, b) in g.iter().zip(x) {
                assert!((a - b).abs() <= 0.5 * step / 127.0 * 1.0001, "{a} vs {b}");
            }
        }
    }

    #[test]
    fn errors_are_named_and_change_nothing() {
        let dims = ConvDims::new(3, 2, 2, 1).unwrap();
        let k = dram_kernels::kernels();
        let wq = frames_weight(dims, &[0.5; 12]);
        let mut s = I8ConvStream::new(dims);
        s.load(k, &[1.0, 2.0, 3.0]).unwrap();
        let before = s.clone();
        let mut y = [0.0f32; 2];
        let e = s.step(k, &wq, &[0.0; 2], false, &[1.0; 2], &mut y).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "I8ConvStream::step", arg: "x_t", expected: 3, got: 2 });
        let e = s.step(k, &wq, &[0.0; 2], false, &[1.0; 3], &mut [0.0; 3]).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "I8ConvStream::step", arg: "y_t", expected: 2, got: 3 });
        let other = frames_weight(ConvDims::new(3, 2, 3, 1).unwrap(), &[0.5; 18]);
        let e = s.step(k, &other, &[0.0; 2], false, &[1.0; 3], &mut y).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "I8ConvStream::step", arg: "weight frames", expected: 2, got: 3 });
        let e = s.load(k, &[1.0]).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "I8ConvStream::load", arg: "x_t", expected: 3, got: 1 });
        assert_eq!((s.u.clone(), s.quant.clone(), s.newest), (before.u, before.quant, before.newest));
        assert!(!s.frames(&mut [I8Frame::EMPTY; 3]));
    }
}
