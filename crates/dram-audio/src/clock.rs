//! From the 100 Hz analysis clock onto the pose clock.
//!
//! Frame `k` of a feature sequence at `src_fps` has the timestamp
//! `k / src_fps` (for the native 100 Hz LLDs: the start of the analysis
//! window, its centre being 10 ms later). Pose frame `t` of a sequence at
//! `dst_fps` has timestamp `t / dst_fps`; its features are those of the
//! position `p = t * src_fps / dst_fps` on the source clock: with
//! `k = floor(p)`, `w = p - k`,
//!
//! - LLDs 0..10 (loudness to mfcc4): `x[k] + w (x[k+1] - x[k])`;
//! - LLDs 10..25 (voicing-gated): the same where both `x[k]` and `x[k+1]`
//!   are non-zero, otherwise the nearer frame (`w <= 0.5`: `x[k]`), so an
//!   unvoiced 0 is never blended into a voiced value;
//! - past the last source frame (`k >= K - 1`): frame `K - 1`.
//!
//! The output has every pose frame whose timestamp is at most the last
//! source frame's: `T = #{t >= 0 : t * src_fps / dst_fps <= K - 1}`.

use crate::NUM_LLD;
use crate::error::AudioError;
use crate::frame::idx;

/// The rate of the analysis frames (10 ms hop).
pub const NATIVE_FPS: f64 = 100.0;

/// Checks a frame rate.
pub(crate) fn check_fps(fps: f64) -> Result<(), AudioError> {
    if fps.is_finite() && fps > 0.0 && fps <= 1000.0 { Ok(()) } else { Err(AudioError::InvalidFps { fps }) }
}

/// Position of pose frame `t` on the source clock.
#[inline]
pub(crate) fn position(t: u64, src_fps: f64, dst_fps: f64) -> f64 {
    t as f64 * src_fps / dst_fps
}

/// Interpolates between source frames `a` (at `k`) and `b` (at `k + 1`)
/// with weight `w` in `[0, 1)` (see the module doc).
pub(crate) fn interp(a: &[f32], b: &[f32], w: f64, out: &mut [f32]) {
    let wf = w as f32;
    for d in 0..NUM_LLD.min(a.len()).min(b.len()).min(out.len()) {
        let (x, y) = (a[d], b[d]);
        out[d] = if d < idx::FIRST_VOICED || (x != 0.0 && y != 0.0) {
            x + wf * (y - x)
        } else if w <= 0.5 {
            x
        } else {
            y
        };
    }
}

/// Number of frames at `dst_fps` that `src_frames` frames at `src_fps` give
/// (0 for no frames or a rate that is not a finite positive number; a count
/// past 2^53 saturates at `usize::MAX`).
pub fn frame_count(src_frames: usize, src_fps: f64, dst_fps: f64) -> usize {
    let rate = |f: f64| f.is_finite() && f > 0.0;
    if src_frames == 0 || !rate(src_fps) || !rate(dst_fps) {
        return 0;
    }
    let last = (src_frames - 1) as f64;
    let estimate = (last * dst_fps / src_fps).floor().max(0.0);
    // Past 2^53 frames the positions no longer tell neighbouring frames
    // apart (and the stepping below would not end): no such count fits in
    // memory anyway, so it saturates.
    if estimate >= 9_007_199_254_740_992.0 {
        return usize::MAX;
    }
    let mut t = estimate as u64;
    while position(t + 1, src_fps, dst_fps) <= last {
        t += 1;
    }
    while t > 0 && position(t, src_fps, dst_fps) > last {
        t -= 1;
    }
    t as usize + 1
}

/// Resamples a row-major `[frames, 25]` LLD matrix from `src_fps` to
/// `dst_fps`.
///
/// Row `k` of the input has the timestamp `k / src_fps`, row `t` of the
/// output `t / dst_fps`, which reads the input at `p = t * src_fps /
/// dst_fps`: with `k = floor(p)`, `w = p - k`, LLDs `0..10` are
/// `x[k] + w (x[k+1] - x[k])`; LLDs `10..25` the same where both `x[k]` and
/// `x[k+1]` are non-zero, else the nearer row (`w <= 0.5`: `x[k]`); past
/// the last row, the last row. The output has [`frame_count`] rows: every
/// timestamp up to the last input row's.
pub fn resample_frames(data: &[f32], frames: usize, src_fps: f64, dst_fps: f64) -> Result<Vec<f32>, AudioError> {
    check_fps(src_fps)?;
    check_fps(dst_fps)?;
    // Checked: `frames * 25` wrapping onto `data.len()` passed the check.
    let expected = frames.checked_mul(NUM_LLD);
    if expected != Some(data.len()) {
        let expected = expected.unwrap_or(usize::MAX);
        return Err(AudioError::BadShape { what: "feature matrix", len: data.len(), expected });
    }
    let n = frame_count(frames, src_fps, dst_fps);
    // A rate ratio of up to 1000 / f64::MIN_POSITIVE can ask for more
    // frames than any memory holds: an error, not an allocation failure.
    let mut out = Vec::new();
    match n.checked_mul(NUM_LLD) {
        Some(len) if out.try_reserve_exact(len).is_ok() => out.resize(len, 0.0f32),
        _ => return Err(AudioError::OutputTooLarge { frames: n, src_fps, dst_fps }),
    }
    for t in 0..n {
        let p = position(t as u64, src_fps, dst_fps);
        let k = p.floor() as usize;
        let row = &mut out[t * NUM_LLD..(t + 1) * NUM_LLD];
        if k + 1 < frames {
            interp(
                &data[k * NUM_LLD..(k + 1) * NUM_LLD],
                &data[(k + 1) * NUM_LLD..(k + 2) * NUM_LLD],
                p - k as f64,
                row,
            );
        } else {
            row.copy_from_slice(&data[(frames - 1) * NUM_LLD..frames * NUM_LLD]);
        }
    }
    Ok(out)
}

/// The same rule on a stream of source frames.
#[derive(Debug, Clone)]
pub(crate) struct Clock {
    src_fps: f64,
    dst_fps: f64,
    /// Next pose frame.
    t: u64,
    /// Source frames received.
    n: u64,
    prev: [f32; NUM_LLD],
    last: [f32; NUM_LLD],
    out: [f32; NUM_LLD],
}

impl Clock {
    pub(crate) fn new(src_fps: f64, dst_fps: f64) -> Clock {
        Clock { src_fps, dst_fps, t: 0, n: 0, prev: [0.0; NUM_LLD], last: [0.0; NUM_LLD], out: [0.0; NUM_LLD] }
    }

    pub(crate) fn reset(&mut self) {
        *self = Clock::new(self.src_fps, self.dst_fps);
    }

    /// Pose frames emitted so far.
    pub(crate) fn emitted(&self) -> u64 {
        self.t
    }

    /// Takes source frame `n`; emits every pose frame whose two neighbours
    /// are now known.
    pub(crate) fn push(&mut self, frame: &[f32; NUM_LLD], sink: &mut dyn FnMut(&[f32; NUM_LLD])) {
        self.prev = self.last;
        self.last = *frame;
        self.n += 1;
        if self.n < 2 {
            return;
        }
        let k_last = self.n - 1;
        loop {
            let p = position(self.t, self.src_fps, self.dst_fps);
            let k = p.floor() as u64;
            if k + 1 > k_last {
                break;
            }
            // Frames older than k_last - 1 were consumed by earlier pushes.
            debug_assert_eq!(k + 1, k_last);
            interp(&self.prev, &self.last, p - k as f64, &mut self.out);
            sink(&self.out);
            self.t += 1;
        }
    }

    /// After the last source frame: the pose frames that fall on it.
    pub(crate) fn finish(&mut self, sink: &mut dyn FnMut(&[f32; NUM_LLD])) {
        if self.n == 0 {
            return;
        }
        let last = (self.n - 1) as f64;
        while position(self.t, self.src_fps, self.dst_fps) <= last {
            sink(&self.last);
            self.t += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(frames: usize) -> Vec<f32> {
        (0..frames)
            .flat_map(|k| {
                let mut row = [k as f32; NUM_LLD];
                // A voiced stretch for frames 3..=6 only.
                for v in row[10..].iter_mut() {
                    *v = if (3..=6).contains(&k) { 100.0 + k as f32 } else { 0.0 };
                }
                row
            })
            .collect()
    }

    #[test]
    fn pose_frame_t_reads_time_t_over_fps() {
        let src = ramp(11);
        let out = resample_frames(&src, 11, 100.0, 90.0).unwrap();
        assert_eq!(out.len() / NUM_LLD, frame_count(11, 100.0, 90.0));
        assert_eq!(out.len() / NUM_LLD, 10); // t/90 <= 0.10 s for t = 0..=9
        for t in 0..10 {
            let want = t as f32 * 100.0 / 90.0;
            assert!((out[t * NUM_LLD] - want).abs() < 1e-5, "t {t}");
        }
        // Frame 1 of the pose clock is at p = 1.111: frames 1 (unvoiced) and 2
        // (unvoiced) -> 0; t = 3: p = 3.333 within voicing: interpolated.
        assert_eq!(out[NUM_LLD + 10], 0.0);
        assert!((out[3 * NUM_LLD + 10] - (103.0 + 1.0 / 3.0)).abs() < 1e-4);
        // t = 7: p = 7.78, frames 7 and 8 unvoiced: 0; t = 6: p = 6.67 between
        // 6 (voiced) and 7 (unvoiced): nearer is 7 -> 0.
        assert_eq!(out[6 * NUM_LLD + 10], 0.0);
        // t = 2: p = 2.22 between 2 (unvoiced) and 3 (voiced): nearer is 2 -> 0.
        assert_eq!(out[2 * NUM_LLD + 10], 0.0);
        // Upsampling: t = 5 at 200 fps is p = 2.5 -> tie goes to the earlier.
        let up = resample_frames(&src, 11, 100.0, 200.0).unwrap();
        assert_eq!(up[5 * NUM_LLD + 10], 0.0);
        assert_eq!(up[7 * NUM_LLD + 10], 103.0 + 0.5);
        assert_eq!(up.len() / NUM_LLD, 21);
    }

    #[test]
    fn native_rate_is_the_identity() {
        let src = ramp(7);
        assert_eq!(resample_frames(&src, 7, 100.0, 100.0).unwrap(), src);
    }

    #[test]
    fn streaming_clock_equals_offline() {
        let src = ramp(23);
        for fps in [90.0, 30.0, 100.0, 144.0, 7.5] {
            let want = resample_frames(&src, 23, 100.0, fps).unwrap();
            let mut c = Clock::new(100.0, fps);
            let mut got = Vec::new();
            for k in 0..23 {
                let mut row = [0.0; NUM_LLD];
                row.copy_from_slice(&src[k * NUM_LLD..(k + 1) * NUM_LLD]);
                c.push(&row, &mut |f| got.extend_from_slice(f));
            }
            c.finish(&mut |f| got.extend_from_slice(f));
            assert_eq!(got, want, "fps {fps}");
        }
    }

    #[test]
    fn bad_rates_and_shapes_are_errors() {
        assert!(matches!(resample_frames(&[], 0, 100.0, 0.0), Err(AudioError::InvalidFps { .. })));
        assert!(matches!(resample_frames(&[], 0, 100.0, f64::NAN), Err(AudioError::InvalidFps { .. })));
        assert!(matches!(resample_frames(&[0.0; 3], 1, 100.0, 90.0), Err(AudioError::BadShape { .. })));
        assert!(resample_frames(&[], 0, 100.0, 90.0).unwrap().is_empty());
        assert_eq!(frame_count(1, 100.0, 90.0), 1);
        // Rates that are not finite positive numbers count nothing; counts
        // too large to step through saturate instead of spinning.
        assert_eq!(frame_count(2, 100.0, f64::INFINITY), 0);
        assert_eq!(frame_count(2, f64::INFINITY, 90.0), 0);
        assert_eq!(frame_count(3, 1e-10, 1e12), usize::MAX);
        assert_eq!(frame_count(3, 1e-3, 1e3), 2_000_001);
    }

    /// A frame count whose `* 25` wraps onto the data's length, and rates
    /// whose ratio asks for more frames than memory holds, are errors (both
    /// panicked with "capacity overflow"; 1e-9 to 1000 fps aborted).
    #[test]
    fn huge_shapes_and_ratios_are_errors_not_panics() {
        // 25 * inv25 = 1 (mod 2^64).
        let inv25 = (0..25u128).map(|k| (k << 64) + 1).find(|v| v % 25 == 0).unwrap() / 25;
        assert_eq!((inv25 as usize).wrapping_mul(NUM_LLD), 1);
        let e = resample_frames(&[0.0], inv25 as usize, 100.0, 90.0).unwrap_err();
        assert!(matches!(e, AudioError::BadShape { len: 1, expected: usize::MAX, .. }), "{e:?}");
        for src in [1e-300, 1e-9] {
            let e = resample_frames(&[0.0; 2 * NUM_LLD], 2, src, 1000.0).unwrap_err();
            assert!(matches!(e, AudioError::OutputTooLarge { .. }), "{e:?}");
            assert!(e.to_string().contains("1000 fps") && e.to_string().contains("memory"), "{e}");
        }
        let f = crate::Features { data: vec![0.0; 2 * NUM_LLD], frames: 2, fps: 1e-300, names: crate::LLD_NAMES };
        assert!(matches!(f.resample(1000.0), Err(AudioError::OutputTooLarge { .. })));
        // A large but possible ratio still works.
        assert_eq!(resample_frames(&[0.0; 2 * NUM_LLD], 2, 1.0, 1000.0).unwrap().len(), 1001 * NUM_LLD);
    }
}
