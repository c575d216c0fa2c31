//! The 3-frame symmetric moving average of the paper, streamed.
//!
//! Frame `k`'s smoothed value is the mean of frames `k-1, k, k+1` (of the
//! two that exist at either end of the signal). For the voicing-gated LLDs
//! (index 10 on: F0 and everything that depends on it) the mean runs only
//! over the non-zero values of the three, and a frame that is 0 (unvoiced,
//! or a value undefined in that frame) stays 0: smoothing never reaches
//! across a voicing boundary.

use crate::NUM_LLD;
use crate::frame::idx;

/// `out = smooth(a, b, c)` for the frame `b` between `a` and `c`.
pub(crate) fn smooth3(
    a: Option<&[f32; NUM_LLD]>,
    b: &[f32; NUM_LLD],
    c: Option<&[f32; NUM_LLD]>,
    out: &mut [f32; NUM_LLD],
) {
    for d in 0..NUM_LLD {
        let gated = d >= idx::FIRST_VOICED;
        let v = b[d];
        if gated && v == 0.0 {
            out[d] = 0.0;
            continue;
        }
        let mut sum = v;
        let mut n = 1.0f32;
        for o in [a, c].into_iter().flatten() {
            let u = o[d];
            if !gated || u != 0.0 {
                sum += u;
                n += 1.0;
            }
        }
        out[d] = sum / n;
    }
}

/// Streaming smoother: one frame of delay.
#[derive(Debug, Clone)]
pub(crate) struct Smoother {
    prev2: [f32; NUM_LLD],
    prev1: [f32; NUM_LLD],
    n: u64,
}

impl Smoother {
    pub(crate) fn new() -> Smoother {
        Smoother { prev2: [0.0; NUM_LLD], prev1: [0.0; NUM_LLD], n: 0 }
    }

    pub(crate) fn reset(&mut self) {
        *self = Smoother::new();
    }

    /// Takes raw frame `k`; writes smoothed frame `k - 1` to `out` and
    /// returns true when there is one.
    pub(crate) fn push(&mut self, raw: &[f32; NUM_LLD], out: &mut [f32; NUM_LLD]) -> bool {
        let emitted = if self.n >= 1 {
            let a = if self.n >= 2 { Some(&self.prev2) } else { None };
            smooth3(a, &self.prev1, Some(raw), out);
            true
        } else {
            false
        };
        self.prev2 = self.prev1;
        self.prev1 = *raw;
        self.n += 1;
        emitted
    }

    /// After the last raw frame: writes the last smoothed frame.
    pub(crate) fn finish(&mut self, out: &mut [f32; NUM_LLD]) -> bool {
        if self.n == 0 {
            return false;
        }
        let a = if self.n >= 2 { Some(&self.prev2) } else { None };
        smooth3(a, &self.prev1, None, out);
        self.n = 0;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(v: f32, f0: f32) -> [f32; NUM_LLD] {
        let mut f = [v; NUM_LLD];
        for x in f[10..].iter_mut() {
            *x = f0;
        }
        f
    }

    #[test]
    fn continuous_lld_are_averaged_and_gated_ones_stay_inside_voicing() {
        let frames = [frame(3.0, 0.0), frame(6.0, 30.0), frame(9.0, 33.0), frame(0.0, 0.0)];
        let mut s = Smoother::new();
        let mut out = [0.0; NUM_LLD];
        let mut got = Vec::new();
        for f in &frames {
            if s.push(f, &mut out) {
                got.push(out);
            }
        }
        assert!(s.finish(&mut out));
        got.push(out);
        assert_eq!(got.len(), 4);
        assert_eq!(got[0][0], 4.5); // (3 + 6) / 2 at the start
        assert_eq!(got[1][0], 6.0);
        assert_eq!(got[3][0], 4.5); // (9 + 0) / 2 at the end
        assert_eq!(got[0][10], 0.0); // unvoiced stays 0
        assert_eq!(got[1][10], 31.5); // mean of 30 and 33, not of 0
        assert_eq!(got[2][10], 31.5);
        assert_eq!(got[3][10], 0.0);
    }

    #[test]
    fn single_frame_passes_through() {
        let mut s = Smoother::new();
        let mut out = [0.0; NUM_LLD];
        assert!(!s.push(&frame(2.0, 40.0), &mut out));
        assert!(s.finish(&mut out));
        assert_eq!(out, frame(2.0, 40.0));
        assert!(!s.finish(&mut out));
    }
}
