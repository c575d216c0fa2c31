//! Training data: sessions in memory or behind a [`FrameSource`] (e.g. npy
//! files read window by window, so memory does not grow with the corpus),
//! the normalisation statistics, and windows cut into normalised batches.

use crate::error::TrainError;
use dram_model::{Model, Normalization, SessionStreams, StatsAccumulator};

/// One of the four streams of a session.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// `avatar_audio [T, a]`.
    AvatarAudio,
    /// `avatar_pose [T, p]`.
    AvatarPose,
    /// `human_audio [T, a]`.
    HumanAudio,
    /// `human_pose [T, p]`.
    HumanPose,
}

impl Stream {
    /// All four, in MODEL.md's order.
    pub const ALL: [Stream; 4] = [Stream::AvatarAudio, Stream::AvatarPose, Stream::HumanAudio, Stream::HumanPose];

    /// The MODEL.md name.
    pub fn name(self) -> &'static str {
        match self {
            Stream::AvatarAudio => "avatar_audio",
            Stream::AvatarPose => "avatar_pose",
            Stream::HumanAudio => "human_audio",
            Stream::HumanPose => "human_pose",
        }
    }

    fn is_pose(self) -> bool {
        matches!(self, Stream::AvatarPose | Stream::HumanPose)
    }
}

/// A session's raw frames, read on demand (e.g. from its npy files).
pub trait FrameSource: Sync {
    /// Frames `T`.
    fn frames(&self) -> usize;
    /// The dimension of `stream` (`a` or `p`).
    fn dim(&self, stream: Stream) -> usize;
    /// Copies the raw rows `start..start + n` of `stream` into `out [n, dim]`.
    /// The error says what went wrong (it is reported with the session's name).
    fn read(&self, stream: Stream, start: usize, n: usize, out: &mut [f32]) -> Result<(), String>;
}

/// A session's data: arrays in memory, or a [`FrameSource`].
#[derive(Clone, Copy)]
pub enum SessionData<'a> {
    /// The four arrays.
    Memory(SessionStreams<'a>),
    /// Read on demand.
    Source(&'a dyn FrameSource),
}

impl std::fmt::Debug for SessionData<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SessionData::Memory(s) => write!(f, "Memory({} frames)", s.frames),
            SessionData::Source(s) => write!(f, "Source({} frames)", s.frames()),
        }
    }
}

impl<'a> From<SessionStreams<'a>> for SessionData<'a> {
    fn from(s: SessionStreams<'a>) -> Self {
        SessionData::Memory(s)
    }
}

impl SessionData<'_> {
    pub(crate) fn frames(&self) -> usize {
        match self {
            SessionData::Memory(s) => s.frames,
            SessionData::Source(s) => s.frames(),
        }
    }

    pub(crate) fn read(&self, stream: Stream, start: usize, n: usize, out: &mut [f32]) -> Result<(), String> {
        match self {
            SessionData::Memory(s) => {
                let v = match stream {
                    Stream::AvatarAudio => s.avatar_audio,
                    Stream::AvatarPose => s.avatar_pose,
                    Stream::HumanAudio => s.human_audio,
                    Stream::HumanPose => s.human_pose,
                };
                let d = v.len().checked_div(s.frames).unwrap_or(0);
                let src = v
                    .get(start * d..(start + n) * d)
                    .ok_or_else(|| format!("{}: rows {start}..{} out of range", stream.name(), start + n))?;
                out.get_mut(..n * d).ok_or("output buffer too short")?.copy_from_slice(src);
                Ok(())
            }
            SessionData::Source(s) => s.read(stream, start, n, out),
        }
    }
}

/// One session for training or validation: a name (for errors and the
/// checkpoint fingerprint), its frame rate and its raw streams.
#[derive(Debug, Clone, Copy)]
pub struct TrainSession<'a> {
    /// A name, e.g. the session directory.
    pub name: &'a str,
    /// Frames per second.
    pub fps: f64,
    /// The raw streams.
    pub streams: SessionData<'a>,
    /// Frames `t` whose pose, as a training target, weighs more (or less)
    /// than 1 in the loss (see [`Emphasis`]): the avatar's annotated
    /// reactions to its interlocutor, for instance, which are a small
    /// fraction of the frames. Empty: every frame weighs 1. Validation
    /// ignores it.
    pub emphasis: &'a [Emphasis],
}

/// A range of a training session's frames whose pose, as a training
/// target, weighs `weight` in the loss instead of 1. Such a frame counts
/// `weight` times in the forecast terms, every other frame once, and the
/// sum is divided by the number of frames; DRAM's `delta` penalty stays a
/// plain mean over the frames, so inside the range the error that
/// departing from `f_m` removes weighs `weight` times more against the
/// penalty than elsewhere. A frame in several ranges takes the largest of
/// their weights.
#[derive(Debug, Clone, PartialEq)]
pub struct Emphasis {
    /// Session frames `t` (targets), a non-empty range inside the session.
    pub frames: std::ops::Range<usize>,
    /// The weight of each of those frames: finite and > 0.
    pub weight: f64,
}

impl Emphasis {
    /// `frames` weighing `weight`.
    pub fn new(frames: std::ops::Range<usize>, weight: f64) -> Emphasis {
        Emphasis { frames, weight }
    }
}

/// Rows of each stream that [`content_hash`] reads.
const HASH_ROWS: usize = 64;

/// An FNV-1a hash of a session's recordings, for the resume fingerprint:
/// its frame count, and of each stream (`a` audio, `p` pose columns) its
/// width and [`HASH_ROWS`] rows spread evenly from the first to the last
/// (all rows of a shorter session), bit for bit. Other recordings of the
/// same shape differ in these rows; a change confined to rows not sampled
/// is not seen (this is a guard against resuming on the wrong data, not a
/// checksum). Reads a few hundred rows, whatever the session's length.
pub(crate) fn content_hash(s: &TrainSession<'_>, a: usize, p: usize) -> Result<u64, TrainError> {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    };
    let t = s.streams.frames();
    eat(&(t as u64).to_le_bytes());
    let n = HASH_ROWS.min(t);
    let mut row = Vec::new();
    for st in Stream::ALL {
        let d = if st.is_pose() { p } else { a };
        eat(&(d as u64).to_le_bytes());
        row.resize(d, 0.0);
        for i in 0..n {
            // Evenly spread, first and last included.
            let r = if n < 2 { 0 } else { i * (t - 1) / (n - 1) };
            s.streams.read(st, r, 1, &mut row).map_err(|e| TrainError::Data(format!("session {}: {e}", s.name)))?;
            for v in &row {
                eat(&v.to_bits().to_le_bytes());
            }
        }
    }
    Ok(h)
}

/// Rows read at a time when scanning a session.
const SCAN_ROWS: usize = 4096;

/// Calls `f(stream, first_row, rows [n, dim])` over every stream in chunks.
fn scan(
    s: &TrainSession<'_>,
    a: usize,
    p: usize,
    mut f: impl FnMut(Stream, usize, &[f32]) -> Result<(), TrainError>,
) -> Result<(), TrainError> {
    let t = s.streams.frames();
    let mut buf = Vec::new();
    for st in Stream::ALL {
        let d = if st.is_pose() { p } else { a };
        let mut r = 0;
        while r < t {
            let n = SCAN_ROWS.min(t - r);
            buf.resize(n * d, 0.0);
            s.streams.read(st, r, n, &mut buf).map_err(|e| TrainError::Data(format!("session {}: {e}", s.name)))?;
            f(st, r, &buf)?;
            r += n;
        }
    }
    Ok(())
}

/// Checks that a session's streams have `a` (audio) and `p` (pose)
/// columns: an in-memory session's whole buffers (and their values), a
/// source's declared widths.
fn check_shapes(s: &TrainSession<'_>, a: usize, p: usize, role: &str) -> Result<(), TrainError> {
    match s.streams {
        SessionData::Memory(m) => {
            m.validate(a, p).map_err(|e| TrainError::Data(format!("{role} session {}: {e}", s.name)))
        }
        SessionData::Source(src) => {
            for st in Stream::ALL {
                let want = if st.is_pose() { p } else { a };
                if src.dim(st) != want {
                    return Err(TrainError::Data(format!(
                        "{role} session {}: `{}` has {} columns, the model needs {want}",
                        s.name,
                        st.name(),
                        src.dim(st)
                    )));
                }
            }
            Ok(())
        }
    }
}

/// Checks every session against the model's `a`, `p` and `fps`, and every
/// value for finiteness (one pass over a source's rows).
pub(crate) fn validate(model: &Model, sessions: &[TrainSession<'_>], role: &str) -> Result<(), TrainError> {
    let c = model.config();
    for s in sessions {
        if (s.fps - c.fps).abs() > 1e-6 * c.fps {
            return Err(TrainError::Data(format!(
                "{role} session {} is at {} fps, but the model is configured for {} fps",
                s.name, s.fps, c.fps
            )));
        }
        if s.streams.frames() < 2 {
            return Err(TrainError::Data(format!(
                "{role} session {} has {} frame(s); at least 2 are needed",
                s.name,
                s.streams.frames()
            )));
        }
        if let Some(e) = s.emphasis.iter().find(|e| e.frames.start >= e.frames.end || e.frames.end > s.streams.frames())
        {
            return Err(TrainError::Data(format!(
                "{role} session {}: emphasis range {}..{} is not a non-empty range of its {} frames",
                s.name,
                e.frames.start,
                e.frames.end,
                s.streams.frames()
            )));
        }
        if let Some(e) = s.emphasis.iter().find(|e| !(e.weight.is_finite() && e.weight > 0.0)) {
            return Err(TrainError::Data(format!(
                "{role} session {}: emphasis range {}..{} has weight {}; a weight must be a positive number",
                s.name, e.frames.start, e.frames.end, e.weight
            )));
        }
        check_shapes(s, c.a, c.p, role)?;
        // An in-memory session's values were checked with its shapes.
        if let SessionData::Source(_) = s.streams {
            scan(s, c.a, c.p, |st, r0, rows| {
                let d = if st.is_pose() { c.p } else { c.a };
                match rows.iter().position(|v| !v.is_finite()) {
                    Some(i) => Err(TrainError::Data(format!(
                        "{role} session {}: `{}` has a non-finite value at frame {}, column {}",
                        s.name,
                        st.name(),
                        r0 + i / d.max(1),
                        i % d.max(1)
                    ))),
                    None => Ok(()),
                }
            })?;
        }
    }
    Ok(())
}

/// Per-dimension statistics of the four streams over all frames of `sessions`
/// (merged in session order, so the result is deterministic). MODEL.md's rule
/// (a std below 1e-6 is stored as 1) holds; in addition the pose streams'
/// stds are floored at [`dram_model::POSE_STD_FLOOR`] (see there why).
pub fn compute_normalization(sessions: &[TrainSession<'_>], a: usize, p: usize) -> Result<Normalization, TrainError> {
    let new =
        || [StatsAccumulator::new(a), StatsAccumulator::new(p), StatsAccumulator::new(a), StatsAccumulator::new(p)];
    let mut acc = new();
    for s in sessions {
        check_shapes(s, a, p, "training")?;
        let mut one = new();
        scan(s, a, p, |st, _, rows| {
            one[Stream::ALL.iter().position(|x| *x == st).unwrap_or(0)].add(rows);
            Ok(())
        })?;
        for (t, o) in acc.iter_mut().zip(&one) {
            t.merge(o).map_err(TrainError::Model)?;
        }
    }
    Ok(Normalization {
        avatar_audio: acc[0].finish(),
        avatar_pose: acc[1].finish_with_floor(dram_model::POSE_STD_FLOOR),
        human_audio: acc[2].finish(),
        human_pose: acc[3].finish_with_floor(dram_model::POSE_STD_FLOOR),
    })
}

/// A session as the trainer sees it: its data and its step count.
#[derive(Clone, Copy)]
pub(crate) struct Src<'a> {
    pub(crate) name: &'a str,
    pub(crate) data: SessionData<'a>,
    pub(crate) frames: usize,
    pub(crate) emphasis: &'a [Emphasis],
}

impl<'a> Src<'a> {
    pub(crate) fn new(s: &TrainSession<'a>) -> Src<'a> {
        Src { name: s.name, data: s.streams, frames: s.streams.frames(), emphasis: s.emphasis }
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
    /// `[B, W]`: the steps whose target frame lies in an emphasis range (of
    /// any weight; set by [`BatchBuf::emphasize`], false after `fill`).
    pub(crate) inside: Vec<bool>,
}

impl BatchBuf {
    /// Fills the buffers with `windows` of `sessions`, each padded to `w`
    /// steps (mask 0 on padding), normalised with `norm`.
    pub(crate) fn fill(
        &mut self,
        sessions: &[Src<'_>],
        windows: &[Window],
        w: usize,
        norm: &Normalization,
    ) -> Result<(), TrainError> {
        let (a, p) = (norm.avatar_audio.dim(), norm.avatar_pose.dim());
        let b = windows.len();
        for (v, d) in [(&mut self.x, a), (&mut self.y, p), (&mut self.xh, a), (&mut self.yh, p), (&mut self.target, p)]
        {
            v.clear();
            v.resize(b * w * d, 0.0);
        }
        self.mask.clear();
        self.mask.resize(b * w, 0.0);
        self.inside.clear();
        self.inside.resize(b * w, false);
        for (i, win) in windows.iter().enumerate() {
            let s = &sessions[win.session];
            let n = win.len.min(w);
            let dst = i * w;
            let err = |e: String| TrainError::Data(format!("session {}: {e}", s.name));
            s.data.read(Stream::AvatarAudio, win.start, n, &mut self.x[dst * a..(dst + n) * a]).map_err(err)?;
            s.data.read(Stream::AvatarPose, win.start, n, &mut self.y[dst * p..(dst + n) * p]).map_err(err)?;
            s.data.read(Stream::HumanAudio, win.start, n, &mut self.xh[dst * a..(dst + n) * a]).map_err(err)?;
            s.data.read(Stream::HumanPose, win.start, n, &mut self.yh[dst * p..(dst + n) * p]).map_err(err)?;
            s.data.read(Stream::AvatarPose, win.start + 1, n, &mut self.target[dst * p..(dst + n) * p]).map_err(err)?;
            self.mask[dst..dst + n].fill(1.0);
        }
        for (v, st) in [
            (&mut self.x, &norm.avatar_audio),
            (&mut self.y, &norm.avatar_pose),
            (&mut self.xh, &norm.human_audio),
            (&mut self.yh, &norm.human_pose),
            (&mut self.target, &norm.avatar_pose),
        ] {
            st.normalize_in_place(v);
        }
        // Padding stays 0 in normalised space (it is masked out).
        for (i, win) in windows.iter().enumerate() {
            let n = win.len.min(w);
            for (v, d) in
                [(&mut self.x, a), (&mut self.y, p), (&mut self.xh, a), (&mut self.yh, p), (&mut self.target, p)]
            {
                v[(i * w + n) * d..(i + 1) * w * d].fill(0.0);
            }
        }
        Ok(())
    }

    /// Sets the mask of the steps of `windows` whose target frame lies in
    /// a range of their session's `emphasis` to the range's weight (the
    /// largest, where ranges overlap) and marks them `inside`. `windows` were just filled by
    /// [`BatchBuf::fill`] with the same `w`, so each of their steps is 1.
    pub(crate) fn emphasize(&mut self, sessions: &[Src<'_>], windows: &[Window], w: usize) {
        for (i, win) in windows.iter().enumerate() {
            let n = win.len.min(w);
            // Step `j` targets frame `start + 1 + j`.
            let (lo, hi) = (win.start + 1, win.start + 1 + n);
            let ranges = sessions[win.session].emphasis.iter().filter_map(|e| {
                let (a, b) = (e.frames.start.max(lo), e.frames.end.min(hi));
                (a < b).then(|| (i * w + a - lo..i * w + b - lo, e.weight as f32))
            });
            // Every step a range holds is first cleared to -inf, then
            // raised to each holding range's weight: the largest wins.
            for (r, _) in ranges.clone() {
                self.mask[r.clone()].fill(f32::NEG_INFINITY);
                self.inside[r].fill(true);
            }
            for (r, wt) in ranges {
                self.mask[r].iter_mut().for_each(|m| *m = m.max(wt));
            }
        }
    }

    pub(crate) fn inputs(&self) -> dram_model::Inputs<'_> {
        dram_model::Inputs { avatar_audio: &self.x, avatar_pose: &self.y, human_audio: &self.xh, human_pose: &self.yh }
    }
}

/// Samples `n` windows of up to `w` steps: a session with probability
/// proportional to its steps, a start uniform over the positions where a full
/// window fits (a session shorter than `w` gives one padded window from 0).
pub(crate) fn sample_windows(rng: &mut dram_model::rng::Rng, sessions: &[Src<'_>], n: usize, w: usize) -> Vec<Window> {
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

    struct Owned {
        frames: usize,
        x: Vec<f32>,
        y: Vec<f32>,
        xh: Vec<f32>,
        yh: Vec<f32>,
    }

    fn owned(frames: usize, base: f32) -> Owned {
        Owned {
            frames,
            x: (0..frames).map(|i| base + i as f32).collect(),
            y: (0..frames * 2).map(|i| base + (i / 2) as f32).collect(),
            xh: vec![0.0; frames],
            yh: vec![0.0; frames * 2],
        }
    }

    fn src(o: &Owned) -> Src<'_> {
        let s = SessionStreams {
            frames: o.frames,
            avatar_audio: &o.x,
            avatar_pose: &o.y,
            human_audio: &o.xh,
            human_pose: &o.yh,
        };
        Src { name: "s", data: SessionData::Memory(s), frames: o.frames, emphasis: &[] }
    }

    fn identity(a: usize, p: usize) -> Normalization {
        Normalization::identity(a, p)
    }

    #[test]
    fn windows_stay_inside_their_session_and_follow_lengths() {
        let (o1, o2) = (owned(10, 0.0), owned(300, 100.0));
        let s = vec![src(&o1), src(&o2)];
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
        let o = owned(6, 0.0);
        let s = vec![src(&o)];
        let mut b = BatchBuf::default();
        b.fill(&s, &[Window { session: 0, start: 1, len: 3 }], 5, &identity(1, 2)).unwrap();
        assert_eq!(b.x, vec![1.0, 2.0, 3.0, 0.0, 0.0]);
        assert_eq!(&b.target[..6], &[2.0, 2.0, 3.0, 3.0, 4.0, 4.0]);
        assert_eq!(b.mask, vec![1.0, 1.0, 1.0, 0.0, 0.0]);
        // Normalisation applies to the rows read, padding stays 0.
        let mut n = identity(1, 2);
        n.avatar_audio = dram_model::Stats::new(vec![1.0], vec![2.0]).unwrap();
        b.fill(&s, &[Window { session: 0, start: 1, len: 3 }], 5, &n).unwrap();
        assert_eq!(b.x, vec![0.0, 0.5, 1.0, 0.0, 0.0]);
    }
}
