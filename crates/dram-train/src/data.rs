//! Training data in memory: sessions normalised once with the model's
//! statistics, the statistics themselves, and windows cut into batches.

use crate::error::TrainError;
use dram_model::{Model, Normalization, SessionStreams, StatsAccumulator};

/// One session for training or validation: a name (for errors and the
/// checkpoint fingerprint), its frame rate and its raw streams.
#[derive(Debug, Clone, Copy)]
pub struct TrainSession<'a> {
    /// A name, e.g. the session directory.
    pub name: &'a str,
    /// Frames per second.
    pub fps: f64,
    /// The raw streams.
    pub streams: SessionStreams<'a>,
}

/// Checks every session against the model's `a`, `p` and `fps`.
pub(crate) fn validate(model: &Model, sessions: &[TrainSession<'_>], role: &str) -> Result<(), TrainError> {
    let c = model.config();
    for s in sessions {
        s.streams.validate(c.a, c.p).map_err(|e| TrainError::Data(format!("{role} session {}: {e}", s.name)))?;
        if (s.fps - c.fps).abs() > 1e-6 * c.fps {
            return Err(TrainError::Data(format!(
                "{role} session {} is at {} fps, but the model is configured for {} fps",
                s.name, s.fps, c.fps
            )));
        }
        if s.streams.frames < 2 {
            return Err(TrainError::Data(format!(
                "{role} session {} has {} frame(s); at least 2 are needed",
                s.name, s.streams.frames
            )));
        }
    }
    Ok(())
}

/// Per-dimension statistics of the four streams over all frames of `sessions`
/// (merged in session order, so the result is deterministic). MODEL.md's rule
/// (a std below 1e-6 is stored as 1) holds; in addition the pose streams'
/// stds are floored at [`dram_model::POSE_STD_FLOOR`] (see there why).
pub fn compute_normalization(sessions: &[TrainSession<'_>], a: usize, p: usize) -> Normalization {
    let mut acc =
        [StatsAccumulator::new(a), StatsAccumulator::new(p), StatsAccumulator::new(a), StatsAccumulator::new(p)];
    for s in sessions {
        let st = &s.streams;
        let mut one =
            [StatsAccumulator::new(a), StatsAccumulator::new(p), StatsAccumulator::new(a), StatsAccumulator::new(p)];
        one[0].add(st.avatar_audio);
        one[1].add(st.avatar_pose);
        one[2].add(st.human_audio);
        one[3].add(st.human_pose);
        for (t, o) in acc.iter_mut().zip(&one) {
            t.merge(o);
        }
    }
    Normalization {
        avatar_audio: acc[0].finish(),
        avatar_pose: acc[1].finish_with_floor(dram_model::POSE_STD_FLOOR),
        human_audio: acc[2].finish(),
        human_pose: acc[3].finish_with_floor(dram_model::POSE_STD_FLOOR),
    }
}

/// A session normalised with the model's statistics, `[T, dim]`.
#[derive(Debug, Clone)]
pub(crate) struct NormSession {
    pub(crate) frames: usize,
    pub(crate) x: Vec<f32>,
    pub(crate) y: Vec<f32>,
    pub(crate) xh: Vec<f32>,
    pub(crate) yh: Vec<f32>,
}

impl NormSession {
    pub(crate) fn new(model: &Model, s: &SessionStreams<'_>) -> NormSession {
        let n = model.norm();
        let norm = |st: &dram_model::Stats, raw: &[f32]| {
            let mut v = vec![0.0f32; raw.len()];
            st.normalize(raw, &mut v);
            v
        };
        NormSession {
            frames: s.frames,
            x: norm(&n.avatar_audio, s.avatar_audio),
            y: norm(&n.avatar_pose, s.avatar_pose),
            xh: norm(&n.human_audio, s.human_audio),
            yh: norm(&n.human_pose, s.human_pose),
        }
    }

    /// Prediction steps in the session (`T - 1`).
    pub(crate) fn steps(&self) -> usize {
        self.frames - 1
    }
}

/// A training window: `len` steps of session `session` from frame `start`
/// (inputs frames `start..start+len`, targets `start+1..=start+len`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Window {
    pub(crate) session: usize,
    pub(crate) start: usize,
    pub(crate) len: usize,
}

/// Batch buffers of one worker: `[B, W, dim]` inputs, targets and a frame mask.
#[derive(Debug, Default)]
pub(crate) struct BatchBuf {
    pub(crate) x: Vec<f32>,
    pub(crate) y: Vec<f32>,
    pub(crate) xh: Vec<f32>,
    pub(crate) yh: Vec<f32>,
    pub(crate) target: Vec<f32>,
    pub(crate) mask: Vec<f32>,
}

impl BatchBuf {
    /// Fills the buffers with `windows`, each padded to `w` steps (mask 0 on padding).
    pub(crate) fn fill(&mut self, sessions: &[NormSession], windows: &[Window], w: usize, a: usize, p: usize) {
        let b = windows.len();
        for (v, d) in [(&mut self.x, a), (&mut self.y, p), (&mut self.xh, a), (&mut self.yh, p), (&mut self.target, p)]
        {
            v.clear();
            v.resize(b * w * d, 0.0);
        }
        self.mask.clear();
        self.mask.resize(b * w, 0.0);
        for (i, win) in windows.iter().enumerate() {
            let s = &sessions[win.session];
            let n = win.len.min(w);
            let (r0, r1) = (win.start, win.start + n);
            let dst = i * w;
            self.x[dst * a..(dst + n) * a].copy_from_slice(&s.x[r0 * a..r1 * a]);
            self.y[dst * p..(dst + n) * p].copy_from_slice(&s.y[r0 * p..r1 * p]);
            self.xh[dst * a..(dst + n) * a].copy_from_slice(&s.xh[r0 * a..r1 * a]);
            self.yh[dst * p..(dst + n) * p].copy_from_slice(&s.yh[r0 * p..r1 * p]);
            self.target[dst * p..(dst + n) * p].copy_from_slice(&s.y[(r0 + 1) * p..(r1 + 1) * p]);
            self.mask[dst..dst + n].fill(1.0);
        }
    }

    pub(crate) fn inputs(&self) -> dram_model::Inputs<'_> {
        dram_model::Inputs { avatar_audio: &self.x, avatar_pose: &self.y, human_audio: &self.xh, human_pose: &self.yh }
    }
}

/// Samples `n` windows of up to `w` steps: a session with probability
/// proportional to its steps, a start uniform over the positions where a full
/// window fits (a session shorter than `w` gives one padded window from 0).
pub(crate) fn sample_windows(
    rng: &mut dram_model::rng::Rng,
    sessions: &[NormSession],
    n: usize,
    w: usize,
) -> Vec<Window> {
    let total: u64 = sessions.iter().map(|s| s.steps() as u64).sum();
    (0..n)
        .map(|_| {
            let mut r = rng.below(total.max(1));
            let mut si = 0;
            for (i, s) in sessions.iter().enumerate() {
                if r < s.steps() as u64 {
                    si = i;
                    break;
                }
                r -= s.steps() as u64;
            }
            let steps = sessions[si].steps();
            if steps <= w {
                Window { session: si, start: 0, len: steps }
            } else {
                let start = rng.below((steps - w + 1) as u64) as usize;
                Window { session: si, start, len: w }
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use dram_model::rng::Rng;

    fn sess(frames: usize, base: f32) -> NormSession {
        NormSession {
            frames,
            x: (0..frames).map(|i| base + i as f32).collect(),
            y: (0..frames * 2).map(|i| base + (i / 2) as f32).collect(),
            xh: vec![0.0; frames],
            yh: vec![0.0; frames * 2],
        }
    }

    #[test]
    fn windows_stay_inside_their_session_and_follow_lengths() {
        let s = vec![sess(10, 0.0), sess(300, 100.0)];
        let mut rng = Rng::new(3);
        let ws = sample_windows(&mut rng, &s, 2000, 8);
        let mut counts = [0usize; 2];
        for w in &ws {
            counts[w.session] += 1;
            assert!(w.start + w.len < s[w.session].frames, "{w:?}");
            assert_eq!(w.len, 8);
        }
        // Proportional to steps: 9 vs 299.
        assert!(counts[0] > 20 && counts[0] < 110, "{counts:?}");
        let short = sample_windows(&mut rng, &s[..1], 5, 50);
        assert!(short.iter().all(|w| w.start == 0 && w.len == 9));
    }

    #[test]
    fn batches_shift_targets_by_one_frame_and_mask_padding() {
        let s = vec![sess(6, 0.0)];
        let mut b = BatchBuf::default();
        b.fill(&s, &[Window { session: 0, start: 1, len: 3 }], 5, 1, 2);
        assert_eq!(b.x, vec![1.0, 2.0, 3.0, 0.0, 0.0]);
        assert_eq!(&b.target[..6], &[2.0, 2.0, 3.0, 3.0, 4.0, 4.0]);
        assert_eq!(b.mask, vec![1.0, 1.0, 1.0, 0.0, 0.0]);
    }
}
