//! Streaming extraction: push audio as it arrives, pop LLD frames at the
//! pose rate.
//!
//! The streaming extractor runs the very pipeline of the offline one, so its
//! frames are bit-identical to [`Extractor::extract_samples`] on the
//! concatenated input, whatever the chunking (tolerance: 0).
//!
//! # Latency
//!
//! Pose frame `t` (timestamp `t / fps`) is available after the push that
//! delivers the input sample at time `t / fps + L` at the latest, with
//! `L = 60 ms + h / sample_rate` ([`StreamingExtractor::latency_seconds`]):
//! 40 ms from the start of the analysis window to the end of the 60 ms
//! pitch window centred on the 20 ms spectral window, 10 ms for the
//! smoothing's next frame, 10 ms for the next frame the interpolation onto
//! the pose clock needs, and the resampler's look-ahead of `h` input samples
//! (24 periods of the lower of the input rate and 16 kHz: 1.5 ms at 44.1 or
//! 48 kHz, 3 ms at 8 kHz, none at 16 kHz).
//!
//! # Allocation
//!
//! Everything is allocated by the constructor. [`StreamingExtractor::push`]
//! queues frames in a fixed ring sized for pushes of up to
//! [`StreamingExtractor::max_push_samples`] samples between pops; a push
//! that could overflow it is refused with [`AudioError::StreamOverflow`]
//! before anything is consumed. [`StreamingExtractor::process`] hands frames
//! to a callback instead and takes chunks of any size.

use crate::NUM_LLD;
use crate::clock::check_fps;
use crate::error::AudioError;
use crate::extract::{Config, check_rate};
use crate::frame::{FS, HOP};
use crate::pipeline::Pipeline;

/// Default largest push: one second of input.
const DEFAULT_PUSH_SECONDS: f64 = 1.0;
/// Largest push a queue is sized for: ten minutes of input.
const MAX_PUSH_SECONDS: f64 = 600.0;

/// A streaming LLD extractor (see the module doc).
#[derive(Debug)]
pub struct StreamingExtractor {
    pipeline: Pipeline,
    fps: f64,
    queue: Vec<[f32; NUM_LLD]>,
    head: usize,
    len: usize,
    max_push: usize,
    finished: bool,
}

impl StreamingExtractor {
    /// A streaming extractor for input at `sample_rate` Hz, producing frames
    /// at `fps`, taking pushes of up to one second of audio between pops.
    pub fn new(sample_rate: u32, config: &Config, fps: f64) -> Result<StreamingExtractor, AudioError> {
        let max_push = (sample_rate as f64 * DEFAULT_PUSH_SECONDS) as usize;
        StreamingExtractor::with_max_push(sample_rate, config, fps, max_push)
    }

    /// As [`StreamingExtractor::new`], with the largest push given in input
    /// samples (at least 1, at most ten minutes of input: the queue is sized
    /// for it; [`StreamingExtractor::process`] takes chunks of any size).
    pub fn with_max_push(
        sample_rate: u32,
        config: &Config,
        fps: f64,
        max_push_samples: usize,
    ) -> Result<StreamingExtractor, AudioError> {
        check_rate(sample_rate)?;
        config.validate()?;
        check_fps(fps)?;
        // The queue is sized from it: a huge one ("unbounded") asked for
        // more memory than exists.
        let most = (sample_rate as f64 * MAX_PUSH_SECONDS) as usize;
        if max_push_samples > most {
            return Err(AudioError::BadField {
                field: "max_push_samples",
                value: max_push_samples as u64,
                expected: format!(
                    "at most {most} ({MAX_PUSH_SECONDS} s at {sample_rate} Hz; use process() for larger chunks)"
                ),
            });
        }
        let max_push = max_push_samples.max(1);
        let cap = incoming_bound(max_push, sample_rate, fps) + finish_bound(fps);
        Ok(StreamingExtractor {
            pipeline: Pipeline::new(sample_rate, config, fps),
            fps,
            queue: vec![[0.0; NUM_LLD]; cap],
            head: 0,
            len: 0,
            max_push,
            finished: false,
        })
    }

    /// Output frame rate.
    pub fn fps(&self) -> f64 {
        self.fps
    }

    /// Largest push guaranteed to fit when the queue is empty.
    pub fn max_push_samples(&self) -> usize {
        self.max_push
    }

    /// Frames the queue holds at most.
    pub fn capacity(&self) -> usize {
        self.queue.len()
    }

    /// Upper bound of the delay between a pose frame's timestamp and the
    /// input sample whose arrival makes it available (see the module doc).
    pub fn latency_seconds(&self) -> f64 {
        (2 * HOP + crate::frame::LONG_LEN - crate::frame::SHORT_IN_LONG) as f64 / FS as f64
            + self.pipeline.resampler_lookahead() as f64 / self.pipeline.in_rate() as f64
    }

    /// Frames produced so far (popped or not).
    pub fn frames_emitted(&self) -> u64 {
        self.pipeline.emitted()
    }

    /// Frames waiting to be popped.
    pub fn available(&self) -> usize {
        self.len
    }

    /// Feeds samples (`[-1, 1]`, non-finite ones count as 0); returns the
    /// number of frames now waiting. Refuses, consuming nothing, a chunk
    /// that could overflow the queue.
    pub fn push(&mut self, samples: &[f32]) -> Result<usize, AudioError> {
        if self.finished {
            return Err(AudioError::StreamFinished);
        }
        let incoming = incoming_bound(samples.len(), self.pipeline.in_rate(), self.fps);
        let free = self.queue.len() - self.len;
        if incoming + finish_bound(self.fps) > free {
            return Err(AudioError::StreamOverflow { pending: self.len, incoming, capacity: self.queue.len() });
        }
        let (queue, head, len) = (&mut self.queue, &mut self.head, &mut self.len);
        self.pipeline.push(samples, &mut |f| enqueue(queue, *head, len, f));
        Ok(self.len)
    }

    /// Feeds samples of any count and hands every new frame to `sink` (the
    /// queue is left alone).
    pub fn process(&mut self, samples: &[f32], mut sink: impl FnMut(&[f32; NUM_LLD])) -> Result<(), AudioError> {
        if self.finished {
            return Err(AudioError::StreamFinished);
        }
        self.pipeline.push(samples, &mut sink);
        Ok(())
    }

    /// Pops the oldest waiting frame into `out`; false when none waits.
    pub fn pop_frame(&mut self, out: &mut [f32; NUM_LLD]) -> bool {
        if self.len == 0 {
            return false;
        }
        *out = self.queue[self.head];
        self.head = (self.head + 1) % self.queue.len();
        self.len -= 1;
        true
    }

    /// Ends the stream: the last frames (computed with silence after the
    /// end) join the queue. Returns the frames waiting. Further pushes are
    /// refused until [`StreamingExtractor::reset`].
    pub fn finish(&mut self) -> usize {
        if !self.finished {
            self.finished = true;
            let (queue, head, len) = (&mut self.queue, &mut self.head, &mut self.len);
            self.pipeline.finish(&mut |f| enqueue(queue, *head, len, f));
        }
        self.len
    }

    /// As [`StreamingExtractor::finish`], handing the last frames to `sink`.
    pub fn finish_with(&mut self, mut sink: impl FnMut(&[f32; NUM_LLD])) {
        if !self.finished {
            self.finished = true;
            self.pipeline.finish(&mut sink);
        }
    }

    /// Back to the state after construction (queue emptied).
    pub fn reset(&mut self) {
        self.pipeline.reset();
        self.head = 0;
        self.len = 0;
        self.finished = false;
    }
}

fn enqueue(queue: &mut [[f32; NUM_LLD]], head: usize, len: &mut usize, f: &[f32; NUM_LLD]) {
    // The capacity check in `push` / the finish margin make this always fit;
    // if it ever did not, the newest frame would be dropped, never a panic.
    if *len < queue.len() {
        let at = (head + *len) % queue.len();
        queue[at] = *f;
        *len += 1;
    }
}

/// Upper bound of the frames a push of `n` samples can emit.
fn incoming_bound(n: usize, rate: u32, fps: f64) -> usize {
    let n16 = (n as f64 * FS as f64 / rate as f64).ceil() + 2.0;
    let raw = n16 / HOP as f64 + 2.0;
    (raw * fps / 100.0).ceil() as usize + 2
}

/// Upper bound of the frames `finish` can emit.
fn finish_bound(fps: f64) -> usize {
    (8.0 * fps / 100.0).ceil() as usize + 4
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_a_push_that_could_overflow_and_keeps_working() {
        let mut s = StreamingExtractor::with_max_push(16000, &Config::default(), 90.0, 1600).unwrap();
        assert!(matches!(s.push(&vec![0.0; 160_000]), Err(AudioError::StreamOverflow { .. })));
        assert_eq!(s.frames_emitted(), 0);
        let mut out = [0.0; NUM_LLD];
        let mut total = 0;
        for _ in 0..20 {
            s.push(&vec![0.0; 1600]).unwrap();
            while s.pop_frame(&mut out) {
                total += 1;
            }
        }
        s.finish();
        while s.pop_frame(&mut out) {
            total += 1;
        }
        // 32000 samples: K = 199 native frames -> every t with t/90 <= 1.98 s.
        assert_eq!(total, crate::clock::frame_count(199, 100.0, 90.0));
        assert_eq!(total, 179);
        assert!(matches!(s.push(&[0.0]), Err(AudioError::StreamFinished)));
        s.reset();
        assert!(s.push(&[0.0]).is_ok());
    }

    #[test]
    fn latency_bound_values() {
        let c = Config::default();
        let s = StreamingExtractor::new(16000, &c, 90.0).unwrap();
        assert!((s.latency_seconds() - 0.060).abs() < 1e-12);
        let s = StreamingExtractor::new(48000, &c, 90.0).unwrap();
        assert!((s.latency_seconds() - 0.0615).abs() < 1e-12);
    }

    /// The queue is sized from `max_push_samples`: usize::MAX panicked with
    /// "capacity overflow" (1e12 aborted on allocation); now a named error.
    #[test]
    fn a_max_push_too_large_for_a_queue_is_an_error() {
        let c = Config::default();
        for n in [usize::MAX, 1_000_000_000_000, 16000 * 600 + 1] {
            let e = StreamingExtractor::with_max_push(16000, &c, 1000.0, n).unwrap_err();
            assert!(matches!(e, AudioError::BadField { field: "max_push_samples", .. }), "{e:?}");
            assert!(e.to_string().contains("at most 9600000"), "{e}");
        }
        let s = StreamingExtractor::with_max_push(16000, &c, 90.0, 16000 * 600).unwrap();
        assert_eq!(s.max_push_samples(), 9_600_000);
    }
}
