//! The one pipeline behind both the offline and the streaming extractor:
//! resample to 16 kHz, frame, analyse, smooth, move onto the pose clock.
//!
//! Frame `k` is analysed once the 16 kHz sample `k * 160 + 639` (the last of
//! its long window) has arrived; at [`Pipeline::finish`] the remaining
//! frames whose short window fits in the signal are analysed with zeros
//! after the end. There are `K = floor((N - 320) / 160) + 1` frames for
//! `N >= 320` samples at 16 kHz (none for shorter signals).

use crate::clock::{Clock, NATIVE_FPS};
use crate::frame::{FS, FrameAnalyzer, HOP, LONG_LEN, SHORT_IN_LONG, SHORT_LEN};
use crate::resample::Resampler;
use crate::smooth::Smoother;
use crate::{Config, NUM_LLD};

/// 16 kHz samples appended to the frame buffer at a time.
const BLOCK: usize = 4096;

/// Largest sample magnitude analysed: 60 dB above full scale. Larger ones
/// (a float file gone wrong) are clipped to it, so no power can overflow.
pub(crate) const MAX_SAMPLE: f32 = 1000.0;

/// The input rule: non-finite samples are silence, huge ones are clipped to
/// `±MAX_SAMPLE`.
#[inline]
pub(crate) fn sanitize(v: f32) -> f32 {
    if v.is_finite() { v.clamp(-MAX_SAMPLE, MAX_SAMPLE) } else { 0.0 }
}

/// Everything after the resampler.
#[derive(Debug)]
struct Framer {
    /// 16 kHz samples from absolute index `start` on.
    buf: Vec<f32>,
    start: u64,
    /// 16 kHz samples received.
    n: u64,
    /// Next frame to analyse.
    next: u64,
    long: Vec<f32>,
    raw: [f32; NUM_LLD],
    smoothed: [f32; NUM_LLD],
    analyzer: FrameAnalyzer,
    smoother: Smoother,
    clock: Clock,
}

impl Framer {
    /// Absolute index of the first sample of frame `k`'s long window.
    fn long_start(k: u64) -> i64 {
        (k * HOP as u64) as i64 - SHORT_IN_LONG as i64
    }

    fn ingest(&mut self, x: &[f32], sink: &mut dyn FnMut(&[f32; NUM_LLD])) {
        for piece in x.chunks(BLOCK) {
            self.compact();
            self.buf.extend(piece.iter().map(|&v| sanitize(v)));
            self.n += piece.len() as u64;
            while Self::long_start(self.next) + LONG_LEN as i64 <= self.n as i64 {
                self.analyze_next(sink);
            }
        }
    }

    /// Drops samples no pending frame needs.
    fn compact(&mut self) {
        let need = Self::long_start(self.next).max(0) as u64;
        let drop = need.saturating_sub(self.start).min(self.buf.len() as u64) as usize;
        if drop > 0 {
            self.buf.copy_within(drop.., 0);
            self.buf.truncate(self.buf.len() - drop);
            self.start += drop as u64;
        }
    }

    fn analyze_next(&mut self, sink: &mut dyn FnMut(&[f32; NUM_LLD])) {
        // Copy the window's samples that exist; zeros before the first and
        // after the last sample received.
        let s = Self::long_start(self.next);
        let (lo, hi) = (self.start as i64, self.n as i64);
        let a = s.clamp(lo, hi);
        let b = (s + LONG_LEN as i64).clamp(lo, hi);
        let (da, db) = ((a - s) as usize, (b - s) as usize);
        self.long[..da].fill(0.0);
        self.long[db..].fill(0.0);
        if db > da {
            let (ba, bb) = ((a - lo) as usize, (b - lo) as usize);
            self.long[da..db].copy_from_slice(&self.buf[ba..bb]);
        }
        self.analyzer.analyze(&self.long, &mut self.raw);
        self.next += 1;
        if self.smoother.push(&self.raw, &mut self.smoothed) {
            self.clock.push(&self.smoothed, sink);
        }
    }

    fn finish(&mut self, sink: &mut dyn FnMut(&[f32; NUM_LLD])) {
        let total = if self.n >= SHORT_LEN as u64 { (self.n - SHORT_LEN as u64) / HOP as u64 + 1 } else { 0 };
        while self.next < total {
            self.analyze_next(sink);
        }
        if self.smoother.finish(&mut self.smoothed) {
            self.clock.push(&self.smoothed, sink);
        }
        self.clock.finish(sink);
    }

    fn reset(&mut self) {
        self.buf.clear();
        self.start = 0;
        self.n = 0;
        self.next = 0;
        self.analyzer.reset();
        self.smoother.reset();
        self.clock.reset();
    }
}

/// Audio at any accepted rate in, LLD frames at `fps` out.
#[derive(Debug)]
pub(crate) struct Pipeline {
    resampler: Option<Resampler>,
    framer: Framer,
    in_rate: u32,
}

impl Pipeline {
    /// `sample_rate`, `config` and `fps` must be validated already.
    pub(crate) fn new(sample_rate: u32, config: &Config, fps: f64) -> Pipeline {
        let resampler = (sample_rate != FS).then(|| Resampler::new(sample_rate, FS));
        Pipeline {
            resampler,
            in_rate: sample_rate,
            framer: Framer {
                buf: Vec::with_capacity(BLOCK + LONG_LEN + HOP),
                start: 0,
                n: 0,
                next: 0,
                long: vec![0.0; LONG_LEN],
                raw: [0.0; NUM_LLD],
                smoothed: [0.0; NUM_LLD],
                analyzer: FrameAnalyzer::new(config),
                smoother: Smoother::new(),
                clock: Clock::new(NATIVE_FPS, fps),
            },
        }
    }

    /// Feeds samples; `sink` receives each new output frame.
    pub(crate) fn push(&mut self, x: &[f32], sink: &mut dyn FnMut(&[f32; NUM_LLD])) {
        let framer = &mut self.framer;
        match &mut self.resampler {
            Some(r) => r.push(x, &mut |b| framer.ingest(b, sink)),
            None => framer.ingest(x, sink),
        }
    }

    /// Ends the signal; `sink` receives the remaining frames.
    pub(crate) fn finish(&mut self, sink: &mut dyn FnMut(&[f32; NUM_LLD])) {
        let framer = &mut self.framer;
        if let Some(r) = &mut self.resampler {
            r.finish(&mut |b| framer.ingest(b, sink));
        }
        framer.finish(sink);
    }

    /// Back to the state after construction.
    pub(crate) fn reset(&mut self) {
        if let Some(r) = &mut self.resampler {
            r.reset();
        }
        self.framer.reset();
    }

    /// Output frames emitted so far.
    pub(crate) fn emitted(&self) -> u64 {
        self.framer.clock.emitted()
    }

    /// Input samples of look-ahead in the resampler.
    pub(crate) fn resampler_lookahead(&self) -> usize {
        self.resampler.as_ref().map_or(0, |r| r.lookahead())
    }

    /// Input sample rate.
    pub(crate) fn in_rate(&self) -> u32 {
        self.in_rate
    }
}
