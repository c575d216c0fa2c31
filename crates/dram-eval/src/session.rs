//! Sessions as the evaluation sees them: a name and a borrowed
//! [`FeatureSession`], row ranges of its streams as model inputs, its
//! skeleton for forward kinematics and its reaction windows.

use dram_data::events::{Cause, EventType, Role};
use dram_data::session::FeatureSession;
use dram_data::skeleton::Skeleton;
use dram_model::SessionStreams;

use crate::error::EvalError;

/// A named session, or rows of one (the name labels reports and errors).
///
/// `data` holds rows `offset..offset + data.frames()` of a session of
/// [`frames`](Self::frames) frames: all of them for [`SessionRef::new`],
/// some (or none: a header) for what a [`SessionSource`] reads. Frame
/// indices are always those of the whole session; `data.events` and
/// `data.meta` are the whole session's.
#[derive(Debug, Clone, Copy)]
pub struct SessionRef<'a> {
    /// The session's name, e.g. its directory name.
    pub name: &'a str,
    /// The session, or the rows of it that were read.
    pub data: &'a FeatureSession,
    offset: usize,
    frames: usize,
}

impl<'a> SessionRef<'a> {
    /// A named session held whole.
    pub fn new(name: &'a str, data: &'a FeatureSession) -> SessionRef<'a> {
        SessionRef { name, data, offset: 0, frames: data.frames() }
    }

    /// Rows `offset..offset + data.frames()` of the session `name` of
    /// `frames` frames (`data` with no rows is the session's header).
    pub fn part(
        name: &'a str,
        data: &'a FeatureSession,
        offset: usize,
        frames: usize,
    ) -> Result<SessionRef<'a>, EvalError> {
        if offset.checked_add(data.frames()).is_none_or(|e| e > frames) {
            return Err(EvalError::session(
                name,
                "rows",
                format!("rows {offset}..{} read of a session of {frames} frames", offset.saturating_add(data.frames())),
            ));
        }
        Ok(SessionRef { name, data, offset, frames })
    }

    /// The header of the session `name` of `frames` frames: its metadata and
    /// events, arrays with its columns and (usually) no rows; reading any
    /// rows `data` does not hold is an error.
    pub fn header(name: &'a str, data: &'a FeatureSession, frames: usize) -> SessionRef<'a> {
        SessionRef { name, data, offset: 0, frames: frames.max(data.frames()) }
    }

    /// Frames `T` of the whole session.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// The rows `[start, end)` (clamped to `0..=T`) as indices into `data`,
    /// or an error if they were not read.
    fn local(&self, start: usize, end: usize) -> Result<(usize, usize), EvalError> {
        let end = end.min(self.frames);
        let start = start.min(end);
        let (lo, hi) = (self.offset, self.offset + self.data.frames());
        if start < lo || end > hi {
            return Err(EvalError::session(
                self.name,
                "rows",
                format!("internal: rows {start}..{end} asked of the rows {lo}..{hi} that were read"),
            ));
        }
        Ok((start - lo, end - lo))
    }

    /// Frames per second.
    pub fn fps(&self) -> f64 {
        self.data.meta.fps
    }

    /// Pose width `p`.
    pub fn p(&self) -> usize {
        self.data.avatar_pose.cols
    }

    /// Checks the array shapes agree (the reader validates sessions; this
    /// guards sessions built in memory).
    pub(crate) fn check_shapes(&self) -> Result<(), EvalError> {
        let s = self.data;
        let t = s.avatar_pose.rows;
        let p = 4 * s.meta.joints.len();
        let a = s.avatar_audio.cols;
        for (name, arr, cols) in [
            ("avatar_audio", &s.avatar_audio, a),
            ("avatar_pose", &s.avatar_pose, p),
            ("human_audio", &s.human_audio, a),
            ("human_pose", &s.human_pose, p),
        ] {
            if arr.rows != t || arr.cols != cols || arr.data.len() != arr.rows * arr.cols {
                return Err(EvalError::session(
                    self.name,
                    name,
                    format!(
                        "shape [{}, {}] with {} values; expected [{t}, {cols}] ({} joints, {a} audio features)",
                        arr.rows,
                        arr.cols,
                        arr.data.len(),
                        s.meta.joints.len()
                    ),
                ));
            }
        }
        if !(s.meta.fps.is_finite() && s.meta.fps > 0.0) {
            return Err(EvalError::session(self.name, "meta.json: fps", format!("{} is not a frame rate", s.meta.fps)));
        }
        Ok(())
    }

    /// Rows `start..end` (clamped to `0..=T`) of the four streams as model
    /// inputs; an error if they were not read.
    pub(crate) fn streams(&self, start: usize, end: usize) -> Result<SessionStreams<'a>, EvalError> {
        let s = self.data;
        let (a, p) = (s.avatar_audio.cols, s.avatar_pose.cols);
        let (start, end) = self.local(start, end)?;
        Ok(SessionStreams {
            frames: end - start,
            avatar_audio: &s.avatar_audio.data[start * a..end * a],
            avatar_pose: &s.avatar_pose.data[start * p..end * p],
            human_audio: &s.human_audio.data[start * a..end * a],
            human_pose: &s.human_pose.data[start * p..end * p],
        })
    }

    /// The recorded avatar pose rows `start..end` (clamped to `0..=T`); an
    /// error if they were not read.
    pub(crate) fn pose_rows(&self, start: usize, end: usize) -> Result<&'a [f32], EvalError> {
        let p = self.p();
        let (start, end) = self.local(start, end)?;
        Ok(&self.data.avatar_pose.data[start * p..end * p])
    }

    /// The skeleton for FK: `override_skel` if given, else the session's.
    pub(crate) fn skeleton<'s>(&'s self, override_skel: Option<&'s Skeleton>) -> Result<&'s Skeleton, EvalError> {
        let sk = match override_skel {
            Some(s) => s,
            None => self.data.meta.skeleton.as_ref().ok_or_else(|| {
                EvalError::session(
                    self.name,
                    "meta.json: skeleton",
                    "missing; forward kinematics needs the avatar's skeleton (import the session with `dram import`, or pass a skeleton)",
                )
            })?,
        };
        if sk.joints != self.data.meta.joints {
            return Err(EvalError::session(
                self.name,
                "meta.json: joints",
                format!("{:?} differ from the skeleton's joints {:?}", self.data.meta.joints, sk.joints),
            ));
        }
        Ok(sk)
    }

    /// Seconds to a frame index: `round(seconds * fps)`, clamped to `0..=T`.
    pub(crate) fn frame_of(&self, seconds: f64) -> usize {
        let f = (seconds * self.fps()).round();
        if f <= 0.0 { 0 } else { (f as usize).min(self.frames()) }
    }

    /// The reaction windows of the avatar (see [`ReactionWindow`]) of the
    /// given types, sorted by start; empty without events.
    pub fn reaction_windows(&self, types: &[EventType]) -> Vec<ReactionWindow> {
        let Some(ev) = &self.data.events else { return Vec::new() };
        let fps = self.fps();
        let t = self.frames();
        let mut out: Vec<ReactionWindow> = ev
            .events
            .iter()
            .filter(|e| e.person == Role::MainAgent && e.cause == Cause::Interlocutor && types.contains(&e.kind))
            .filter_map(|e| {
                let end_s = e.end.unwrap_or(e.time);
                let (start, end) = event_frames(e.time, end_s, fps, t);
                (start < end).then(|| ReactionWindow {
                    kind: e.kind,
                    start,
                    end,
                    cause_time: e.cause_time,
                    time: e.time,
                    end_time: end_s,
                    joints: e.joints.clone(),
                })
            })
            .collect();
        out.sort_by(|a, b| a.start.cmp(&b.start).then(a.kind.cmp(&b.kind)));
        out
    }
}

/// The sessions an evaluation reads: held in memory (a slice or `Vec` of
/// [`SessionRef`]), or read from files a range of rows at a time, so that
/// memory is bounded by what one evaluation step needs (a session for
/// [`evaluate`](crate::evaluate), a drift window for [`drift`](crate::drift()),
/// a probe clip for [`reaction_score`](crate::reaction_score)) times the
/// threads, not by the number of sessions.
pub trait SessionSource: Sync {
    /// Number of sessions.
    fn count(&self) -> usize;
    /// Session `i < count()` with its metadata and events; its arrays may
    /// hold no rows but must have the session's columns.
    fn header(&self, i: usize) -> SessionRef<'_>;
    /// Rows `start..end` of session `i`, clamped to its frames, with its
    /// metadata; their events are not used (the header's are).
    fn rows(&self, i: usize, start: usize, end: usize) -> Result<Rows<'_>, EvalError>;
}

/// Rows read from a [`SessionSource`].
#[derive(Debug)]
pub enum Rows<'a> {
    /// Rows of a session held in memory.
    Borrowed(SessionRef<'a>),
    /// Rows `offset..offset + data.frames()` read from a session of `frames` frames.
    Owned {
        /// The session's name.
        name: &'a str,
        /// The rows (with the session's metadata; events not needed).
        data: Box<FeatureSession>,
        /// The session row of `data`'s first row.
        offset: usize,
        /// Frames of the whole session.
        frames: usize,
    },
}

impl Rows<'_> {
    /// The rows as a session view (frame indices of the whole session).
    pub fn session(&self) -> Result<SessionRef<'_>, EvalError> {
        match self {
            Rows::Borrowed(s) => Ok(*s),
            Rows::Owned { name, data, offset, frames } => SessionRef::part(name, data, *offset, *frames),
        }
    }
}

impl<'a> SessionSource for [SessionRef<'a>] {
    fn count(&self) -> usize {
        self.len()
    }

    fn header(&self, i: usize) -> SessionRef<'_> {
        self[i]
    }

    fn rows(&self, i: usize, _start: usize, _end: usize) -> Result<Rows<'_>, EvalError> {
        self.get(i)
            .map(|s| Rows::Borrowed(*s))
            .ok_or_else(|| EvalError::Mismatch(format!("session {i} asked for, of {}", self.len())))
    }
}

impl<'a, const N: usize> SessionSource for [SessionRef<'a>; N] {
    fn count(&self) -> usize {
        N
    }

    fn header(&self, i: usize) -> SessionRef<'_> {
        self[i]
    }

    fn rows(&self, i: usize, start: usize, end: usize) -> Result<Rows<'_>, EvalError> {
        self.as_slice().rows(i, start, end)
    }
}

impl<'a> SessionSource for Vec<SessionRef<'a>> {
    fn count(&self) -> usize {
        self.len()
    }

    fn header(&self, i: usize) -> SessionRef<'_> {
        self[i]
    }

    fn rows(&self, i: usize, start: usize, end: usize) -> Result<Rows<'_>, EvalError> {
        self.as_slice().rows(i, start, end)
    }
}

/// The frames `[start, end)` of an event from `time` to `end_s` seconds:
/// those whose time `t / fps` lies in `[time, end_s]`, allowing `1e-6` of a
/// frame for times written in decimal seconds; clamped to `0..=frames`. An
/// event that holds no frame time (a point event, or one shorter than a
/// frame, between two frames) covers the frame nearest its middle, so it is
/// not lost.
pub(crate) fn event_frames(time: f64, end_s: f64, fps: f64, frames: usize) -> (usize, usize) {
    const EPS: f64 = 1e-6;
    let start = (time * fps - EPS).ceil().max(0.0);
    let last = (end_s * fps + EPS).floor();
    let start = if start.is_finite() { (start as usize).min(frames) } else { frames };
    let end = if last.is_finite() && last >= 0.0 { ((last as usize).saturating_add(1)).min(frames) } else { 0 };
    if end <= start && end_s >= time {
        let mid = (0.5 * (time + end_s) * fps).round();
        if mid.is_finite() && mid >= 0.0 && mid < frames as f64 {
            return (mid as usize, mid as usize + 1);
        }
    }
    (start, end.max(start))
}

/// One planted reaction of the avatar: an event of the avatar
/// (`main-agent`) whose cause is the interlocutor. Its frames are those whose
/// time `t / fps` lies in `[time, end]` (`end = time` for an event without
/// one): `start = ceil(time fps)`, `end = floor(end fps) + 1` (exclusive),
/// with `1e-6` of a frame of slack for decimal times; one that holds no
/// frame time has the frame nearest its middle.
#[derive(Debug, Clone, PartialEq)]
pub struct ReactionWindow {
    /// The event type.
    pub kind: EventType,
    /// First frame.
    pub start: usize,
    /// One past the last frame.
    pub end: usize,
    /// The time of the interlocutor's causing event, when known.
    pub cause_time: Option<f64>,
    /// The event's onset, seconds.
    pub time: f64,
    /// The event's end, seconds.
    pub end_time: f64,
    /// The joints the event moves.
    pub joints: Vec<String>,
}

/// The reaction types whose windows hold a frame: a set, as windows of two
/// types may overlap (a nod inside a posture shift counts for both).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct TypeSet(u32);

impl TypeSet {
    fn bit(t: EventType) -> u32 {
        // Fieldless, with fewer than 32 variants (`EventType::ALL`; every
        // one's bit is checked by a test in eval.rs).
        1 << (t as u32)
    }

    /// Adds `t`.
    pub(crate) fn insert(&mut self, t: EventType) {
        self.0 |= Self::bit(t);
    }

    /// Whether `t` is in the set.
    pub(crate) fn contains(self, t: EventType) -> bool {
        self.0 & Self::bit(t) != 0
    }

    /// Whether the frame lies in no window.
    pub(crate) fn is_empty(self) -> bool {
        self.0 == 0
    }
}

/// Frame labels of `frames` frames from `windows`: the types of the windows
/// each frame lies in (empty outside every window).
pub(crate) fn window_labels(windows: &[ReactionWindow], frames: usize) -> Vec<TypeSet> {
    let mut lab = vec![TypeSet::default(); frames];
    for w in windows {
        for l in lab.iter_mut().take(w.end.min(frames)).skip(w.start) {
            l.insert(w.kind);
        }
    }
    lab
}

#[cfg(test)]
pub(crate) mod testutil {
    //! Hand-made sessions for the unit tests.
    use dram_data::events::{Cause, Event, EventType, EventsFile, Persons, Role};
    use dram_data::npy::Array2;
    use dram_data::quat::{Axis, Quat};
    use dram_data::session::{FeatureSession, SessionMeta};
    use dram_data::skeleton::{MODEL_JOINTS, Skeleton};

    /// An event of `person`.
    pub(crate) fn event(
        person: Role,
        kind: EventType,
        cause: Cause,
        time: f64,
        end: Option<f64>,
        cause_time: Option<f64>,
        joints: &[&str],
    ) -> Event {
        Event {
            time,
            end,
            person,
            kind,
            cause,
            cause_time,
            joints: joints.iter().map(|s| s.to_string()).collect(),
            magnitude: None,
        }
    }

    /// The head-pitch profile of a hand nod of `dur` seconds and `amp` radians at `s` seconds after onset.
    pub(crate) fn nod_profile(s: f64, dur: f64, amp: f64) -> f64 {
        if !(0.0..dur).contains(&s) { 0.0 } else { amp * (std::f64::consts::PI * s / dur).sin().powi(2) }
    }

    /// A still 12-joint session of `seconds` at `fps`: identity pose except a
    /// small constant arm posture; the interlocutor's audio dimension 0 is 1
    /// at each cause frame (else 0); the avatar nods `lag` seconds after each
    /// cause for `dur` seconds (head pitch up to `amp` rad), and the events
    /// file lists the causes (`phrase_final_accent`) and nods.
    pub(crate) fn nod_session(
        seconds: f64,
        fps: f64,
        causes: &[f64],
        lag: f64,
        dur: f64,
        amp: f64,
        take: &str,
    ) -> FeatureSession {
        let t = (seconds * fps).round() as usize;
        let joints: Vec<String> = MODEL_JOINTS.iter().map(|s| s.to_string()).collect();
        let mut pose = vec![0.0f32; t * 48];
        let arm = Quat::about(Axis::Z, 1.2).to_f32();
        for f in 0..t {
            for j in 0..12 {
                let q = if j == 5 { arm } else { [1.0, 0.0, 0.0, 0.0] };
                pose[f * 48 + 4 * j..f * 48 + 4 * j + 4].copy_from_slice(&q);
            }
            let time = f as f64 / fps;
            let pitch: f64 = causes.iter().map(|c| nod_profile(time - c - lag, dur, amp)).sum();
            pose[f * 48 + 12..f * 48 + 16].copy_from_slice(&Quat::about(Axis::X, pitch).to_f32());
        }
        let mut human_audio = vec![0.0f32; t * 2];
        for c in causes {
            let f = (c * fps).round() as usize;
            if f < t {
                human_audio[2 * f] = 1.0;
            }
        }
        let mut events = Vec::new();
        for &c in causes {
            events.push(event(Role::Interlocutor, EventType::PhraseFinalAccent, Cause::Own, c, None, None, &[]));
            events.push(event(
                Role::MainAgent,
                EventType::Nod,
                Cause::Interlocutor,
                c + lag,
                Some(c + lag + dur),
                Some(c),
                &["neck", "head"],
            ));
        }
        events.sort_by(|a, b| a.time.total_cmp(&b.time));
        let mut meta = SessionMeta::new(fps, joints);
        meta.skeleton = Some(Skeleton::reference());
        meta.take = Some(take.to_string());
        let identity: Vec<f32> = (0..t * 12).flat_map(|_| [1.0f32, 0.0, 0.0, 0.0]).collect();
        FeatureSession {
            avatar_audio: Array2::new(t, 2, vec![0.0; t * 2]).unwrap(),
            avatar_pose: Array2::new(t, 48, pose).unwrap(),
            human_audio: Array2::new(t, 2, human_audio).unwrap(),
            human_pose: Array2::new(t, 48, identity).unwrap(),
            meta,
            events: Some(EventsFile {
                version: 1,
                take: take.into(),
                duration: seconds,
                persons: Persons { main_agent: "a".into(), interlocutor: "b".into() },
                events,
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::testutil::nod_session;
    use super::*;

    #[test]
    fn windows_frames_and_labels() {
        let s = nod_session(10.0, 10.0, &[2.0, 5.0], 0.3, 0.5, 0.2, "t");
        let r = SessionRef::new("t", &s);
        let w = r.reaction_windows(&[EventType::Nod]);
        assert_eq!(w.len(), 2);
        // [2.3, 2.8] s at 10 fps: frames 23..=28.
        assert_eq!((w[0].start, w[0].end), (23, 29));
        assert_eq!(w[0].cause_time, Some(2.0));
        assert!(r.reaction_windows(&[EventType::PostureShift]).is_empty());
        let lab = window_labels(&w, 100);
        assert_eq!(lab.iter().filter(|l| !l.is_empty()).count(), 12);
        assert!(lab[23].contains(EventType::Nod) && !lab[23].contains(EventType::PostureShift));
        assert!(lab[29].is_empty());
        // Overlapping windows of two types: the shared frames hold both.
        let shift = ReactionWindow { kind: EventType::PostureShift, start: 26, end: 40, ..w[0].clone() };
        let lab = window_labels(&[w[0].clone(), shift], 100);
        assert!((26..29).all(|t| lab[t].contains(EventType::Nod) && lab[t].contains(EventType::PostureShift)));
        assert_eq!(lab.iter().filter(|l| l.contains(EventType::PostureShift)).count(), 14);
        assert_eq!(lab.iter().filter(|l| l.contains(EventType::Nod)).count(), 6);
        let st = r.streams(10, 20).unwrap();
        assert_eq!((st.frames, st.avatar_pose.len(), st.human_audio.len()), (10, 480, 20));
        assert_eq!(r.frame_of(2.04), 20);
        assert_eq!(r.frame_of(-1.0), 0);
    }

    #[test]
    fn event_frames_keep_events_between_frames() {
        // At 30 fps: [1.0, 1.1] s holds frames 30..=33.
        assert_eq!(event_frames(1.0, 1.1, 30.0, 100), (30, 34));
        // A point event on a frame time, and between two (12.31 s is frame
        // 369.3: the nearest is 369), and a short event between two frames.
        assert_eq!(event_frames(1.0, 1.0, 30.0, 100), (30, 31));
        assert_eq!(event_frames(12.31, 12.31, 30.0, 1000), (369, 370));
        assert_eq!(event_frames(1.01, 1.02, 30.0, 100), (30, 31));
        // Past the end, or reversed, still nothing.
        assert_eq!(event_frames(5.0, 5.0, 30.0, 100), (100, 100));
        assert_eq!(event_frames(1.02, 1.01, 30.0, 100), (31, 31));
    }

    #[test]
    fn missing_skeleton_and_bad_shapes_name_the_field() {
        let mut s = nod_session(2.0, 10.0, &[], 0.3, 0.5, 0.2, "t");
        s.meta.skeleton = None;
        let r = SessionRef::new("sess7", &s);
        let e = r.skeleton(None).unwrap_err().to_string();
        assert!(e.contains("sess7") && e.contains("meta.json: skeleton"), "{e}");
        let sk = Skeleton::reference();
        assert!(r.skeleton(Some(&sk)).is_ok());
        s.human_pose.cols = 44;
        let e = SessionRef::new("sess7", &s).check_shapes().unwrap_err().to_string();
        assert!(e.contains("human_pose") && e.contains("expected [20, 48]"), "{e}");
    }
}
