//! Paired comparison of two models' evaluations on the same sessions.
//!
//! **Pairing unit (our choice): blocks of 5 s of forecast frames.** The
//! paper pairs "per test sample". A per-frame pairing treats the ~90
//! strongly autocorrelated frames of every second as independent and makes
//! every difference "significant"; a per-session pairing leaves a handful of
//! pairs (one or two test sessions in the default data). We cut each
//! session's forecast frames `first_forecast..T` into consecutive blocks of
//! `round(5 s * fps)` frames (a last, shorter block counts when it holds at
//! least half a block), take each model's mean APE (over joints and the
//! block's frames, cm) per block, and pair the blocks; both models must have
//! been evaluated on the same sessions with the same seed. [`PairingUnit`]
//! selects the other units.

use serde::{Deserialize, Serialize};

use crate::error::EvalError;
use crate::eval::{ModeReport, SessionEval};
use crate::ttest::{TTest, paired_t_test};
use dram_data::events::EventType;
use dram_data::skeleton::Group;

/// The block length of the default pairing, seconds.
pub const DEFAULT_BLOCK_S: f64 = 5.0;

/// Frames per block of `seconds` at `fps`: `max(1, round(seconds fps))`.
pub(crate) fn block_frames(seconds: f64, fps: f64) -> usize {
    ((seconds * fps).round() as usize).max(1)
}

/// The means of consecutive blocks of `block` values (summed in f64); a
/// last, shorter block counts when it holds at least half a block.
pub(crate) fn block_means(v: &[f32], block: usize) -> Vec<f64> {
    let (n, block) = (v.len(), block.max(1));
    let mut out = Vec::with_capacity(n / block + 1);
    let mut k = 0;
    while k < n {
        let end = (k + block).min(n);
        if 2 * (end - k) >= block {
            out.push(v[k..end].iter().map(|&x| x as f64).sum::<f64>() / (end - k) as f64);
        }
        k = end;
    }
    out
}

/// What one pair of the paired t-test is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PairingUnit {
    /// Every forecast frame (autocorrelated: p-values far too small).
    Frame,
    /// Consecutive blocks of this many seconds (the default, 5 s).
    Block {
        /// Block length, seconds.
        seconds: f64,
    },
    /// One pair per session (its mean APE).
    Session,
}

impl Default for PairingUnit {
    fn default() -> Self {
        PairingUnit::Block { seconds: DEFAULT_BLOCK_S }
    }
}

impl PairingUnit {
    /// A short label, e.g. `5 s blocks`.
    pub fn label(&self) -> String {
        match self {
            PairingUnit::Frame => "frames".into(),
            PairingUnit::Block { seconds } => format!("{seconds} s blocks"),
            PairingUnit::Session => "sessions".into(),
        }
    }
}

/// The samples of the two reports, paired by `unit` (see the module documentation).
pub fn paired_samples(a: &ModeReport, b: &ModeReport, unit: PairingUnit) -> Result<(Vec<f64>, Vec<f64>), EvalError> {
    if a.mode != b.mode {
        return Err(EvalError::Mismatch(format!(
            "cannot pair a {} evaluation with a {} one",
            a.mode.name(),
            b.mode.name()
        )));
    }
    if a.sessions.len() != b.sessions.len() {
        return Err(EvalError::Mismatch(format!(
            "the evaluations cover {} and {} sessions; pair evaluations of the same sessions",
            a.sessions.len(),
            b.sessions.len()
        )));
    }
    if let PairingUnit::Block { seconds } = unit
        && !(seconds.is_finite() && seconds > 0.0)
    {
        return Err(EvalError::options("pairing.block.seconds", format!("{seconds} is not a positive duration")));
    }
    let (mut xa, mut xb) = (Vec::new(), Vec::new());
    for (sa, sb) in a.sessions.iter().zip(&b.sessions) {
        if sa.session != sb.session || sa.frames != sb.frames || sa.first_forecast != sb.first_forecast {
            return Err(EvalError::Mismatch(format!(
                "session `{}` ({} frames from {}) does not match session `{}` ({} frames from {}); evaluate both models on the same sessions with the same seed",
                sa.session, sa.frames, sa.first_forecast, sb.session, sb.frames, sb.first_forecast
            )));
        }
        if unit == PairingUnit::Session {
            xa.push(sa.metrics.ape.avg_cm);
            xb.push(sb.metrics.ape.avg_cm);
            continue;
        }
        let Some(n) = sa.frames.checked_sub(sa.first_forecast) else {
            return Err(EvalError::Mismatch(format!(
                "session `{}`: first forecast frame {} is past its {} frames",
                sa.session, sa.first_forecast, sa.frames
            )));
        };
        if sa.frame_ape_cm.len() == n && sb.frame_ape_cm.len() == n {
            let block = match unit {
                PairingUnit::Block { seconds } => block_frames(seconds, sa.fps),
                _ => 1,
            };
            xa.extend(block_means(&sa.frame_ape_cm, block));
            xb.extend(block_means(&sb.frame_ape_cm, block));
            continue;
        }
        // Without the frames: the per-block means of the evaluation, if they
        // are of this block length (none for a session of under half a
        // block of forecast frames, as the frames would give).
        let kept = |s: &crate::eval::SessionEval| match unit {
            PairingUnit::Block { seconds } => {
                let short = 2 * s.frames.saturating_sub(s.first_forecast) < block_frames(seconds, s.fps);
                s.block_s == seconds && (!s.block_ape_cm.is_empty() || short)
            }
            _ => false,
        };
        if !(kept(sa) && kept(sb) && sa.block_ape_cm.len() == sb.block_ape_cm.len()) {
            return Err(EvalError::Mismatch(format!(
                "session `{}`: the per-frame errors were not kept (evaluate with keep_frames, or pair per session or per block of the evaluation's block_s)",
                sa.session
            )));
        }
        xa.extend_from_slice(&sa.block_ape_cm);
        xb.extend_from_slice(&sb.block_ape_cm);
    }
    Ok((xa, xb))
}

/// The paired two-tailed t-test of `a`'s APE against `b`'s, paired by `unit`.
pub fn compare(a: &ModeReport, b: &ModeReport, unit: PairingUnit) -> Result<TTest, EvalError> {
    let (xa, xb) = paired_samples(a, b, unit)?;
    paired_t_test(&xa, &xb)
}

/// Which forecast frames a [`SessionMeasure`] averages over.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Frames {
    /// Every forecast frame.
    #[default]
    All,
    /// Only the frames inside the reaction windows (sessions without any,
    /// in either evaluation, are left out).
    Windows,
    /// Only the frames inside the windows of one reaction type
    /// ([`SessionEval::reaction_windows_by_type`]; sessions without any, in
    /// either evaluation, are left out).
    WindowsOf(EventType),
}

/// Which per-session error [`paired_sessions`] pairs: over all forecast
/// frames or only the frames inside the reaction windows (of every type or
/// of one), averaged over every joint or one joint group's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SessionMeasure {
    /// The frames averaged over.
    pub frames: Frames,
    /// One group's APE instead of the average over every joint.
    pub group: Option<Group>,
    /// The APE left once each session's constant offset of each joint is
    /// taken out ([`crate::ApeSummary::groups_offset_free`]) instead of the
    /// APE.
    pub offset_free: bool,
}

impl SessionMeasure {
    /// A short label, e.g. `Head APE inside the reaction windows`.
    pub fn label(&self) -> String {
        let mut what = self.group.map_or("average APE".to_string(), |g| format!("{} APE", g.name()));
        if self.offset_free {
            what += " less each session's constant offset";
        }
        match self.frames {
            Frames::All => format!("{what} over all frames"),
            Frames::Windows => format!("{what} inside the reaction windows"),
            Frames::WindowsOf(t) => format!("{what} inside the {} windows", t.name()),
        }
    }

    fn of(&self, s: &SessionEval) -> Option<f64> {
        let ape = match self.frames {
            Frames::All => &s.metrics.ape,
            Frames::Windows => s.reaction_windows.as_ref().filter(|w| w.frames > 0)?,
            Frames::WindowsOf(t) => {
                &s.reaction_windows_by_type.iter().find(|w| w.event_type == t && w.ape.frames > 0)?.ape
            }
        };
        match (self.group, self.offset_free) {
            (None, false) => Some(ape.avg_cm),
            (Some(g), false) => ape.group(g),
            (None, true) => ape.avg_offset_free_cm,
            (Some(g), true) => ape.group_offset_free(g),
        }
    }
}

/// One session's error under both evaluations, cm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionPair {
    /// The session.
    pub session: String,
    /// Its error in the first evaluation.
    pub a: f64,
    /// Its error in the second.
    pub b: f64,
}

/// The sessions' errors `measure` under `a` and under `b`, paired by
/// session (the same sessions, frames and seed in both, else an error);
/// when `measure` counts only window frames, the sessions without such
/// windows are left out. An error names the session whose group is missing.
pub fn paired_sessions(a: &ModeReport, b: &ModeReport, measure: SessionMeasure) -> Result<Vec<SessionPair>, EvalError> {
    // The same checks as the other pairings: modes, session count, and every session's frames.
    paired_samples(a, b, PairingUnit::Session)?;
    if let Frames::WindowsOf(t) = measure.frames {
        // A report written before the windows were split by type has windows but no split.
        for (which, r) in [("first", a), ("second", b)] {
            let split = r.sessions.iter().any(|s| !s.reaction_windows_by_type.is_empty());
            if !split && r.sessions.iter().any(|s| s.reaction_windows.is_some()) {
                return Err(EvalError::Mismatch(format!(
                    "the {which} evaluation does not split its reaction windows by type (it was written by an older `dram eval`; run it again) for the {} windows",
                    t.name()
                )));
            }
        }
    }
    if measure.offset_free {
        // A report written before the offsets lacks them in every session;
        // left unchecked, the window pairings would leave every session out
        // and report too few sessions instead of saying why.
        for (which, r) in [("first", a), ("second", b)] {
            if let Some(s) =
                r.sessions.iter().find(|s| s.metrics.ape.frames > 0 && s.metrics.ape.avg_offset_free_cm.is_none())
            {
                return Err(EvalError::Mismatch(format!(
                    "the {which} evaluation has no constant offsets (session `{}`; it was written before `dram eval` took them out; run it again) for the {}",
                    s.session,
                    measure.label()
                )));
            }
        }
    }
    let mut out = Vec::with_capacity(a.sessions.len());
    for (sa, sb) in a.sessions.iter().zip(&b.sessions) {
        match (measure.of(sa), measure.of(sb)) {
            (Some(x), Some(y)) => out.push(SessionPair { session: sa.session.clone(), a: x, b: y }),
            (None, None) if measure.frames != Frames::All => {}
            (xa, _) => {
                let which = if xa.is_none() { "first" } else { "second" };
                let hint = if measure.offset_free {
                    " (a report written before `dram eval` took out the constant offsets; run it again)"
                } else {
                    ""
                };
                return Err(EvalError::Mismatch(format!(
                    "session `{}`: the {which} evaluation has no {}{hint}",
                    sa.session,
                    measure.label()
                )));
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::{EvalMode, EvalOptions, evaluate};
    use crate::forecaster::{HoldLastPose, Recording};
    use crate::session::SessionRef;
    use crate::session::testutil::nod_session;

    #[test]
    fn blocks_pair_and_the_test_sees_the_difference() {
        let a = nod_session(20.0, 10.0, &[2.0, 5.0, 9.0, 13.0, 17.0], 0.3, 0.8, 0.4, "a");
        let ss = [SessionRef::new("a", &a)];
        let opts = EvalOptions { modes: vec![EvalMode::Autoregressive], ..EvalOptions::default() };
        let hold = evaluate(&HoldLastPose, &ss, &opts).unwrap();
        let rec = evaluate(&Recording, &ss, &opts).unwrap();
        let (h, r) = (&hold.modes[0], &rec.modes[0]);
        // 190 forecast frames at 10 fps: blocks of 50 -> 50, 50, 50, 40 (>= 25 kept).
        let (xa, xb) = paired_samples(h, r, PairingUnit::default()).unwrap();
        assert_eq!(xa.len(), 4);
        assert!(xb.iter().all(|&v| v == 0.0));
        let fr = &h.sessions[0].frame_ape_cm;
        let first: f64 = fr[..50].iter().map(|&v| v as f64).sum::<f64>() / 50.0;
        assert!((xa[0] - first).abs() < 1e-12);
        let t = compare(h, r, PairingUnit::default()).unwrap();
        assert!(t.mean_diff > 0.0 && t.p_value < 0.05, "{t:?}");
        assert_eq!(paired_samples(h, r, PairingUnit::Frame).unwrap().0.len(), 190);
        assert_eq!(paired_samples(h, r, PairingUnit::Session).unwrap().0.len(), 1);
        assert!(compare(h, r, PairingUnit::Session).unwrap_err().to_string().contains("at least 2"));
        assert!(paired_samples(h, r, PairingUnit::Block { seconds: 0.0 }).is_err());
        let mut stripped = hold.clone();
        stripped.strip_frames();
        let e = paired_samples(&stripped.modes[0], r, PairingUnit::Frame).unwrap_err().to_string();
        assert!(e.contains("keep_frames"), "{e}");
        // Without the frames the evaluation's 5 s blocks pair exactly as the frames do.
        let mut rs = rec.clone();
        rs.strip_frames();
        assert_eq!(stripped.modes[0].sessions[0].block_ape_cm.len(), 4);
        assert_eq!(paired_samples(&stripped.modes[0], &rs.modes[0], PairingUnit::default()).unwrap(), (xa, xb));
        let e = paired_samples(&stripped.modes[0], &rs.modes[0], PairingUnit::Block { seconds: 2.0 }).unwrap_err();
        assert!(e.to_string().contains("block_s"), "{e}");
        // An evaluation without frames from the start keeps the same blocks.
        let lean = evaluate(&HoldLastPose, &ss, &EvalOptions { keep_frames: false, ..opts.clone() }).unwrap();
        assert!(lean.modes[0].sessions[0].frame_ape_cm.is_empty());
        assert_eq!(lean.modes[0].sessions[0].block_ape_cm, stripped.modes[0].sessions[0].block_ape_cm);
        // A session of under half a block of forecast (3 s, 2 s of it
        // forecast, against 2.5 s) gives no block, with or without frames.
        let b = nod_session(3.0, 10.0, &[], 0.3, 0.8, 0.4, "b");
        let ss = [SessionRef::new("a", &a), SessionRef::new("b", &b)];
        let (mut hold, mut rec) =
            (evaluate(&HoldLastPose, &ss, &opts).unwrap(), evaluate(&Recording, &ss, &opts).unwrap());
        let with_frames = paired_samples(&hold.modes[0], &rec.modes[0], PairingUnit::default()).unwrap();
        assert_eq!(with_frames.0.len(), 4);
        hold.strip_frames();
        rec.strip_frames();
        assert!(hold.modes[0].sessions[1].block_ape_cm.is_empty());
        assert_eq!(paired_samples(&hold.modes[0], &rec.modes[0], PairingUnit::default()).unwrap(), with_frames);
    }

    /// Free-running evaluations of holding the last pose and of the
    /// recording, on two sessions with nods.
    fn hold_and_recording_of_two_nodding_sessions() -> (crate::EvalReport, crate::EvalReport) {
        let a = nod_session(20.0, 10.0, &[3.0, 9.0, 15.0], 0.3, 0.8, 0.4, "a");
        let b = nod_session(20.0, 10.0, &[5.0, 12.0], 0.3, 0.8, 0.4, "b");
        let ss = [SessionRef::new("a", &a), SessionRef::new("b", &b)];
        let opts = EvalOptions { modes: vec![EvalMode::Autoregressive], ..EvalOptions::default() };
        (evaluate(&HoldLastPose, &ss, &opts).unwrap(), evaluate(&Recording, &ss, &opts).unwrap())
    }

    #[test]
    fn sessions_pair_by_group_inside_or_outside_the_windows() {
        use dram_data::skeleton::Group;
        // Two sessions with nods: holding the last pose misses every nod
        // (head error inside the windows), the recording none.
        let (hold, rec) = hold_and_recording_of_two_nodding_sessions();
        let (h, r) = (&hold.modes[0], &rec.modes[0]);
        let head_in = SessionMeasure { frames: Frames::Windows, group: Some(Group::Head), offset_free: false };
        let pairs = paired_sessions(h, r, head_in).unwrap();
        assert_eq!(pairs.iter().map(|p| p.session.as_str()).collect::<Vec<_>>(), ["a", "b"]);
        for (p, s) in pairs.iter().zip(&h.sessions) {
            let want = s.reaction_windows.as_ref().unwrap().groups.iter().find(|g| g.group == Group::Head).unwrap();
            assert_eq!((p.a, p.b), (want.value, 0.0));
            assert!(p.a > 0.0);
        }
        // Inside the windows the head is off by more than over all frames.
        let head_all =
            paired_sessions(h, r, SessionMeasure { frames: Frames::All, group: Some(Group::Head), offset_free: false })
                .unwrap();
        assert!(pairs.iter().zip(&head_all).all(|(w, all)| w.a > all.a), "{pairs:?} {head_all:?}");
        let avg = paired_sessions(h, r, SessionMeasure::default()).unwrap();
        assert_eq!(
            avg.iter().map(|p| p.a).collect::<Vec<_>>(),
            h.sessions.iter().map(|s| s.metrics.ape.avg_cm).collect::<Vec<_>>()
        );
        assert_eq!(head_in.label(), "Head APE inside the reaction windows");
        // A session without windows in one evaluation only is an error naming it.
        let mut lost = hold.clone();
        lost.modes[0].sessions[1].reaction_windows = None;
        let e = paired_sessions(&lost.modes[0], r, head_in).unwrap_err().to_string();
        assert!(e.contains("`b`") && e.contains("first evaluation has no Head APE inside"), "{e}");
        // ... and without windows in both it is left out.
        let mut lost_r = rec.clone();
        lost_r.modes[0].sessions[1].reaction_windows = None;
        assert_eq!(paired_sessions(&lost.modes[0], &lost_r.modes[0], head_in).unwrap().len(), 1);
        // One type's windows: the nods are all these sessions' windows, so
        // their APE is the windows' own; a type without windows in either
        // evaluation pairs no session.
        use dram_data::events::EventType;
        let nods = SessionMeasure { frames: Frames::WindowsOf(EventType::Nod), ..head_in };
        assert_eq!(nods.label(), "Head APE inside the nod windows");
        assert_eq!(paired_sessions(h, r, nods).unwrap(), pairs);
        let shifts = SessionMeasure { frames: Frames::WindowsOf(EventType::PostureShift), ..head_in };
        assert!(paired_sessions(h, r, shifts).unwrap().is_empty());
        // A report without the split (an older `dram eval`) is refused, not read as no windows.
        let mut old = hold.clone();
        for s in &mut old.modes[0].sessions {
            s.reaction_windows_by_type.clear();
        }
        let e = paired_sessions(&old.modes[0], r, nods).unwrap_err().to_string();
        assert!(e.contains("the first evaluation does not split its reaction windows by type"), "{e}");
    }

    #[test]
    fn sessions_pair_by_the_error_less_the_constant_offsets() {
        use dram_data::skeleton::Group;
        let (hold, rec) = hold_and_recording_of_two_nodding_sessions();
        let (h, r) = (&hold.modes[0], &rec.modes[0]);
        let free = SessionMeasure { frames: Frames::Windows, group: Some(Group::Head), offset_free: true };
        assert_eq!(free.label(), "Head APE less each session's constant offset inside the reaction windows");
        let pairs = paired_sessions(h, r, free).unwrap();
        let plain = paired_sessions(h, r, SessionMeasure { offset_free: false, ..free }).unwrap();
        for ((p, q), s) in pairs.iter().zip(&plain).zip(&h.sessions) {
            let w = s.reaction_windows.as_ref().unwrap();
            assert_eq!((p.a, p.b), (w.group_offset_free(Group::Head).unwrap(), 0.0));
            // Less than the APE: holding the pose is off by the nods' mean
            // displacement all through the windows.
            assert!(p.a < q.a && p.a > 0.0, "{p:?} {q:?}");
        }
        // Over every joint, all frames.
        let avg = paired_sessions(h, r, SessionMeasure { offset_free: true, ..SessionMeasure::default() }).unwrap();
        assert_eq!(
            avg.iter().map(|p| p.a).collect::<Vec<_>>(),
            h.sessions.iter().map(|s| s.metrics.ape.avg_offset_free_cm.unwrap()).collect::<Vec<_>>()
        );
        // A report written before the offsets names the session and says why.
        let mut old = hold.clone();
        old.modes[0].sessions[0].reaction_windows.as_mut().unwrap().groups_offset_free.clear();
        let e = paired_sessions(&old.modes[0], r, free).unwrap_err().to_string();
        assert!(
            e.contains("`a`") && e.contains("first evaluation has no Head APE less") && e.contains("run it again"),
            "{e}"
        );
        // Two reports from before the offsets (none in any session) are
        // refused by name, not paired into too few sessions.
        let strip = |rep: &crate::EvalReport| {
            let mut rep = rep.clone();
            for s in &mut rep.modes[0].sessions {
                for ape in std::iter::once(&mut s.metrics.ape).chain(s.reaction_windows.as_mut()) {
                    ape.groups_offset.clear();
                    ape.groups_offset_free.clear();
                    ape.avg_offset_free_cm = None;
                }
                for w in &mut s.reaction_windows_by_type {
                    w.ape.groups_offset.clear();
                    w.ape.groups_offset_free.clear();
                    w.ape.avg_offset_free_cm = None;
                }
            }
            rep
        };
        let (old_h, old_r) = (strip(&hold), strip(&rec));
        for m in [free, SessionMeasure { frames: Frames::All, ..free }] {
            let e = paired_sessions(&old_h.modes[0], &old_r.modes[0], m).unwrap_err().to_string();
            assert!(e.contains("the first evaluation has no constant offsets") && e.contains("run it again"), "{e}");
            let e = paired_sessions(h, &old_r.modes[0], m).unwrap_err().to_string();
            assert!(e.contains("the second evaluation has no constant offsets") && e.contains("`a`"), "{e}");
        }
        // Without --offset-free the old reports still pair.
        assert_eq!(
            paired_sessions(&old_h.modes[0], &old_r.modes[0], SessionMeasure { offset_free: false, ..free }).unwrap(),
            plain
        );
    }

    #[test]
    fn other_sessions_do_not_pair() {
        let a = nod_session(5.0, 10.0, &[2.0], 0.3, 0.8, 0.4, "a");
        let b = nod_session(6.0, 10.0, &[2.0], 0.3, 0.8, 0.4, "b");
        let opts = EvalOptions { modes: vec![EvalMode::Autoregressive], ..EvalOptions::default() };
        let ra = evaluate(&HoldLastPose, &[SessionRef::new("a", &a)], &opts).unwrap();
        let rb = evaluate(&HoldLastPose, &[SessionRef::new("b", &b)], &opts).unwrap();
        let e = paired_samples(&ra.modes[0], &rb.modes[0], PairingUnit::Frame).unwrap_err().to_string();
        assert!(e.contains("`a`") && e.contains("`b`"), "{e}");
    }
}
