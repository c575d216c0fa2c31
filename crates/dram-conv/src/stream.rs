//! Streaming: one frame in, one frame out, with the causal history in a ring
//! buffer of `(K-1)*d` frames (zero-filled at start: it *is* the left padding).
//!
//! The state lives apart from the parameters: many streams share one weight.
//! A step gathers the `K` taps into a column ordered like a row of the
//! PyTorch weight (`col[i*K + j]`), so the product is one `gemv` with
//! `W[out, in*K]` as stored. Nothing is allocated after [`ConvStream::new`].

use crate::dims::{ConvDims, ConvParams};
use dram_kernels::{GemvDims, Kernels, ShapeError};

/// The per-stream state of one convolution.
#[derive(Debug, Clone)]
pub struct ConvStream {
    dims: ConvDims,
    /// `history` frames of `in_ch`; slot `pos` is the oldest (next to be overwritten).
    ring: Vec<f32>,
    pos: usize,
    col: Vec<f32>,
}

impl ConvStream {
    /// A stream at the start of a sequence (all history zero).
    pub fn new(dims: ConvDims) -> ConvStream {
        ConvStream {
            dims,
            ring: vec![0.0; dims.history() * dims.in_ch],
            pos: 0,
            col: vec![0.0; dims.kernel * dims.in_ch],
        }
    }

    /// The dims this stream was made for.
    pub fn dims(&self) -> ConvDims {
        self.dims
    }

    /// Back to the start of a sequence.
    pub fn reset(&mut self) {
        self.ring.fill(0.0);
        self.pos = 0;
    }

    /// Consumes frame `x_t[in]` and writes `y_t[out]`; equal to frame `t` of
    /// the batch forward over the frames pushed since the last reset.
    /// On error nothing changes.
    pub fn step(
        &mut self,
        k: &Kernels,
        params: ConvParams<'_>,
        x_t: &[f32],
        y_t: &mut [f32],
    ) -> Result<(), ShapeError> {
        let op = "ConvStream::step";
        let ConvDims { in_ch, out_ch, kernel, .. } = self.dims;
        self.dims.check_params(op, params.weight.len(), params.bias.len())?;
        ShapeError::check_len(op, "x_t", in_ch, x_t.len())?;
        ShapeError::check_len(op, "y_t", out_ch, y_t.len())?;
        let mut col = std::mem::take(&mut self.col);
        let gathered = self.gather(x_t, &mut col);
        self.col = col;
        gathered?;
        y_t.copy_from_slice(params.bias);
        k.gemv(1.0, y_t, params.weight, &self.col, GemvDims::new(out_ch, in_ch * kernel))?;
        self.push(x_t)
    }

    /// Writes the `K` taps of the current frame `x_t[in]` into `col[in*K]`
    /// in the weight's row order (`col[i*K + j]`), for batched steps: a
    /// caller stacks the columns of many streams into a matrix, multiplies it
    /// with `W[out, in*K]^T` once, then calls [`ConvStream::push`] on each.
    /// A wrong length (`x_t` not `in`, `col` not `in*K`) is an error and
    /// writes nothing (it wrote a truncated column, leaving stale values).
    pub fn gather(&self, x_t: &[f32], col: &mut [f32]) -> Result<(), ShapeError> {
        let ConvDims { in_ch, kernel, dilation, .. } = self.dims;
        self.check_frame("ConvStream::gather", x_t, col)?;
        let hist = self.dims.history();
        for j in 0..kernel {
            let shift = (kernel - 1 - j) * dilation;
            let frame = if shift == 0 {
                x_t
            } else {
                let slot = (self.pos + hist - shift) % hist;
                &self.ring[slot * in_ch..(slot + 1) * in_ch]
            };
            for (i, &v) in frame.iter().enumerate().take(in_ch) {
                if let Some(c) = col.get_mut(i * kernel + j) {
                    *c = v;
                }
            }
        }
        Ok(())
    }

    /// `x_t [in]` and a column `[in*K]`.
    fn check_frame(&self, op: &'static str, x_t: &[f32], col: &[f32]) -> Result<(), ShapeError> {
        ShapeError::check_len(op, "x_t", self.dims.in_ch, x_t.len())?;
        ShapeError::check_len(op, "col", self.dims.in_ch * self.dims.kernel, col.len())
    }

    /// Like [`ConvStream::gather`] but tap-major: `col[j*in + i]`, so each tap
    /// is one contiguous copy; for a weight packed as `[out, K, in]`.
    pub fn gather_taps(&self, x_t: &[f32], col: &mut [f32]) -> Result<(), ShapeError> {
        let ConvDims { in_ch, kernel, dilation, .. } = self.dims;
        let hist = self.dims.history();
        self.check_frame("ConvStream::gather_taps", x_t, col)?;
        for (j, dst) in col.chunks_exact_mut(in_ch.max(1)).enumerate().take(kernel) {
            let shift = (kernel - 1 - j) * dilation;
            if shift == 0 {
                dst.copy_from_slice(x_t);
            } else {
                let slot = (self.pos + hist - shift) % hist;
                dst.copy_from_slice(&self.ring[slot * in_ch..(slot + 1) * in_ch]);
            }
        }
        Ok(())
    }

    /// The `K` taps of the current frame `x_t[in]` as slices, in the order of
    /// [`ConvStream::gather_taps`] (tap `j` is frame `t - (K-1-j) d`; the last
    /// is `x_t` itself), written into `taps[..K]`: what a product that reads
    /// its input in parts takes instead of a gathered copy. Returns `false`
    /// (and writes nothing) if `x_t` is not `in` long or `taps` not `K`.
    pub fn taps<'a>(&'a self, x_t: &'a [f32], taps: &mut [&'a [f32]]) -> bool {
        let ConvDims { in_ch, kernel, dilation, .. } = self.dims;
        let hist = self.dims.history();
        if x_t.len() != in_ch || taps.len() != kernel {
            return false;
        }
        for (j, t) in taps.iter_mut().enumerate() {
            let shift = (kernel - 1 - j) * dilation;
            *t = if shift == 0 {
                x_t
            } else {
                let slot = (self.pos + hist - shift) % hist;
                &self.ring[slot * in_ch..(slot + 1) * in_ch]
            };
        }
        true
    }

    /// Hints the CPU to fetch the history rows the next [`ConvStream::gather_taps`]
    /// reads (a batch calls it for the next stream while it gathers this one).
    pub fn prefetch_taps(&self) {
        let ConvDims { in_ch, kernel, dilation, .. } = self.dims;
        let hist = self.dims.history();
        if hist == 0 {
            return;
        }
        // The rows the taps read, and the row `push` writes.
        for j in 0..kernel {
            let shift = (kernel - 1 - j) * dilation;
            let slot = (self.pos + hist - shift) % hist;
            if let Some(row) = self.ring.get(slot * in_ch..(slot + 1) * in_ch) {
                dram_kernels::prefetch(row);
            }
        }
    }

    /// Hints the CPU to fetch this stream's own fields (its dimensions, ring
    /// and position), so that a later [`ConvStream::prefetch_taps`] finds
    /// the addresses of the rows without waiting for them.
    pub fn prefetch_state(&self) {
        dram_kernels::prefetch(core::slice::from_ref(self));
    }

    /// The `(K-1) d` history frames, oldest first.
    pub fn history_frames(&self) -> impl Iterator<Item = &[f32]> + '_ {
        let (in_ch, hist) = (self.dims.in_ch, self.dims.history());
        (0..hist).map(move |a| {
            let s = (self.pos + a) % hist;
            &self.ring[s * in_ch..(s + 1) * in_ch]
        })
    }

    /// Appends the current frame `x_t[in]` to the history (after
    /// [`ConvStream::gather`]). A frame not `in` long is an error and
    /// changes nothing (it was ignored in silence, the history not moving).
    pub fn push(&mut self, x_t: &[f32]) -> Result<(), ShapeError> {
        let in_ch = self.dims.in_ch;
        let hist = self.dims.history();
        ShapeError::check_len("ConvStream::push", "x_t", in_ch, x_t.len())?;
        if hist > 0 {
            self.ring[self.pos * in_ch..(self.pos + 1) * in_ch].copy_from_slice(x_t);
            self.pos = (self.pos + 1) % hist;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dims::SeqDims;
    use crate::fast::{ConvWorkspace, conv1d_forward};
    use dram_testing::{Rng, check_close};
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        /// Streaming equals batch. The batch runs on the sequence followed by
        /// NaN frames: causal outputs before them must stay finite and equal.
        #[test]
        fn streaming_equals_batch_with_nan_poisoned_tail(
            in_ch in 1usize..=9, out_ch in 1usize..=9, kernel in 1usize..=4, dilation in 1usize..=8,
            time in 0usize..=40, pad in 1usize..=5, seed in any::<u64>(),
        ) {
            let mut rng = Rng::new(seed);
            let dims = ConvDims::new(in_ch, out_ch, kernel, dilation).unwrap();
            let w = rng.vec_f32(dims.weight_len(), -1.0, 1.0);
            let b = rng.vec_f32(out_ch, -1.0, 1.0);
            let p = ConvParams { weight: &w, bias: &b };
            let mut x = rng.vec_f32(time * in_ch, -1.0, 1.0);
            x.extend(std::iter::repeat_n(f32::NAN, pad * in_ch));
            for k in Kernels::all_supported() {
                let mut y = vec![0.0f32; (time + pad) * out_ch];
                conv1d_forward(&k, dims, SeqDims::new(1, time + pad), p, &x, &mut y, &mut ConvWorkspace::new()).unwrap();
                prop_assert!(y[..time * out_ch].iter().all(|v| v.is_finite()), "{}: NaN leaked backwards in time", k.tier());
                let mut s = ConvStream::new(dims);
                let mut ys = vec![f32::NAN; time * out_ch];
                for t in 0..time {
                    s.step(&k, p, &x[t * in_ch..(t + 1) * in_ch], &mut ys[t * out_ch..(t + 1) * out_ch]).unwrap();
                }
                check_close(&format!("{}", k.tier()), &ys, &y[..time * out_ch], 1e-5, 1e-5).map_err(TestCaseError::fail)?;
            }
        }
    }

    /// Frames and columns of the wrong length are errors that change
    /// nothing: `push` ignored a short frame (the history did not move) and
    /// `gather` wrote a truncated column over stale values.
    #[test]
    fn wrong_lengths_are_errors_that_change_nothing() {
        let dims = ConvDims::new(2, 1, 2, 1).unwrap();
        let mut s = ConvStream::new(dims);
        s.push(&[1.0, 2.0]).unwrap();
        let before: Vec<Vec<f32>> = s.history_frames().map(<[f32]>::to_vec).collect();
        assert!(s.push(&[5.0]).unwrap_err().to_string().contains("x_t"));
        assert_eq!(s.history_frames().map(<[f32]>::to_vec).collect::<Vec<_>>(), before);
        let mut col = [9.0f32; 4];
        assert!(s.gather(&[1.0], &mut col).is_err());
        assert!(s.gather(&[1.0, 2.0], &mut col[..3]).is_err());
        assert!(s.gather_taps(&[1.0], &mut col).is_err());
        assert_eq!(col, [9.0; 4], "nothing written");
        s.gather(&[3.0, 4.0], &mut col).unwrap();
        assert_eq!(col, [1.0, 3.0, 2.0, 4.0]);
    }

    #[test]
    fn tap_major_gather_is_a_permutation_of_the_weight_order_gather() {
        let dims = ConvDims::new(3, 2, 3, 2).unwrap();
        let mut s = ConvStream::new(dims);
        let mut rng = Rng::new(4);
        for _ in 0..5 {
            let x = rng.vec_f32(3, -1.0, 1.0);
            let (mut a, mut b) = (vec![0.0; 9], vec![0.0; 9]);
            s.gather(&x, &mut a).unwrap();
            s.gather_taps(&x, &mut b).unwrap();
            for i in 0..3 {
                for j in 0..3 {
                    assert_eq!(a[i * 3 + j], b[j * 3 + i]);
                }
            }
            s.push(&x).unwrap();
        }
    }

    #[test]
    fn taps_are_the_gathered_column_in_place() {
        let mut rng = Rng::new(8);
        for (in_ch, kernel, dilation) in [(3usize, 3usize, 2usize), (5, 1, 1), (2, 4, 3)] {
            let mut s = ConvStream::new(ConvDims::new(in_ch, 1, kernel, dilation).unwrap());
            for _ in 0..11 {
                let x = rng.vec_f32(in_ch, -1.0, 1.0);
                let mut col = vec![0.0f32; in_ch * kernel];
                s.gather_taps(&x, &mut col).unwrap();
                let mut taps = vec![&[][..]; kernel];
                assert!(s.taps(&x, &mut taps));
                assert_eq!(taps.concat(), col);
                assert!(std::ptr::eq(taps[kernel - 1], &x[..]));
                assert!(!s.taps(&x[1..], &mut taps) && !s.taps(&x, &mut taps[1..]));
                s.push(&x).unwrap();
            }
        }
    }

    #[test]
    fn reset_and_clone_snapshot_the_history() {
        let k = dram_kernels::kernels();
        let dims = ConvDims::new(2, 3, 3, 2).unwrap();
        let mut rng = Rng::new(8);
        let w = rng.vec_f32(dims.weight_len(), -1.0, 1.0);
        let b = rng.vec_f32(3, -1.0, 1.0);
        let p = ConvParams { weight: &w, bias: &b };
        let frames: Vec<Vec<f32>> = (0..10).map(|_| rng.vec_f32(2, -1.0, 1.0)).collect();
        let run = |s: &mut ConvStream, fs: &[Vec<f32>]| -> Vec<f32> {
            let mut out = vec![0.0; 3];
            for f in fs {
                s.step(k, p, f, &mut out).unwrap();
            }
            out
        };
        let mut s = ConvStream::new(dims);
        run(&mut s, &frames[..4]);
        let mut snap = s.clone();
        let a = run(&mut s, &frames[4..]);
        let b2 = run(&mut snap, &frames[4..]);
        assert_eq!(a, b2, "a clone continues exactly like the original");
        s.reset();
        let mut fresh = ConvStream::new(dims);
        assert_eq!(run(&mut s, &frames), run(&mut fresh, &frames));
    }

    #[test]
    fn wrong_lengths_are_errors_and_leave_the_state_unchanged() {
        let k = dram_kernels::kernels();
        let dims = ConvDims::new(2, 1, 2, 1).unwrap();
        let w = [1.0f32, 0.0, 1.0, 0.0]; // y = x[t-1][0] + x[t-1][1]... taps: W[0,i,0] old, W[0,i,1] current
        let b = [0.0f32];
        let p = ConvParams { weight: &w, bias: &b };
        let mut s = ConvStream::new(dims);
        let mut y = [0.0f32];
        s.step(k, p, &[1.0, 2.0], &mut y).unwrap();
        assert_eq!(y, [0.0]);
        let e = s.step(k, p, &[1.0], &mut y).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "ConvStream::step", arg: "x_t", expected: 2, got: 1 });
        assert!(s.step(k, ConvParams { weight: &w[..3], bias: &b }, &[1.0, 2.0], &mut y).is_err());
        s.step(k, p, &[5.0, 6.0], &mut y).unwrap();
        assert_eq!(y, [3.0], "history still holds the first frame");
    }
}
