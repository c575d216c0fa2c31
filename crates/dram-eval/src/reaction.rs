//! The reaction score (issue 9, item 3): probes through planted
//! interlocutor-caused reactions and through quiet control times, REACT, the
//! swap test, and the ROC AUC of `mean(delta)` on probes.
//!
//! Everything is computed from a session's events file (the synthetic
//! generator's ground truth, or any annotation in that schema). Times are
//! turned into frames by `round(seconds * fps)`. See the crate documentation
//! for the formulas; in short:
//!
//! **Responses.** Every avatar event of a type in `response_types` (default
//! `nod`, `posture_shift`) whose `cause` is the interlocutor is a response
//! `e`, with its cause frame `c` (of `cause_time`; the onset when it has
//! none), its joints `J_e` (the event's `joints`), and its template window
//! `W_e = [c, w)`, `w = floor(end fps) + 1 + round(tail_s fps)` (clamped to
//! the session). Its cause type is the type of the interlocutor's event at
//! `cause_time` (within half a frame).
//!
//! **Probes.** A probe of `e` is a clip of the session from
//! `c - L_lead - L_seed` to the end of its last window (`L_lead =
//! round(lead_s fps)`, default 0.5 s; `L_seed = round(seed_s fps)`, default
//! 3 s), forecast autoregressively with the recorded pose up to `c - L_lead`
//! and free running after, so the model forecasts through the cause on its
//! own. Responses too close to the session's start or end are skipped (and
//! listed).
//!
//! **Motion and match.** The motion of a pose sequence in `W_e` is, per frame
//! `t` in `W_e` and joint `j` in `J_e`, the rotation vector of
//! `q_j(c)^-1 q_j(t)` (radians; relative to the sequence's own pose at `c`,
//! so an offset of a drifting forecast does not count). `T_e` is the
//! recording's motion (the planted response), `F_e` the forecast's. The
//! match of a forecast with the response is the projection
//! `<F_e, T_e> / <T_e, T_e>`: 1 for the recording, 0 for a still pose, the
//! amplitude fraction for a correctly timed response at reduced amplitude,
//! less for a mistimed one.
//!
//! **Controls.** Each probe gets a control time `c'` (same session if
//! possible, else the next sessions in order), chosen uniformly with our
//! seeded PRNG among the frames on a 0.1 s grid (from the first frame a
//! control clip can start free running at, `seed + L_lead`; not from frame
//! 0) where nothing happens: no
//! avatar event moving a joint of `J_e` overlaps `[c' - L_lead, c' + |W_e|)`
//! and no causing event of the interlocutor (an event of a type found as a
//! cause anywhere in the data, or a known `cause_time`) lies in
//! `[c' - |W_e|, c' + |W_e|)`. The control clip is run like a probe clip,
//! and `G_e` is its forecast's motion over `[c', c' + |W_e|)` relative to
//! `c'`, projected on the same template.
//!
//! **REACT** over a set of probes with controls:
//! `REACT = sum_e (<F_e, T_e> - <G_e, T_e>) / sum_e <T_e, T_e>`
//! (energy-weighted: probes with larger planted responses weigh more).
//! `react_cause` is the first term alone over all probes.
//!
//! **Swap test.** A probe of `e` in session A gets a donor response `d` of
//! the same type in another session B (the next sessions in order, the
//! first fitting one): B's interlocutor streams replace A's in the clip,
//! shifted so that `d`'s cause falls at `c2` after `e`'s window, with the
//! new window `W2 = [c2, c2 + |W_d|)`. Two things must hold for the
//! planted response to follow the new cause, as the swap test assumes:
//!
//! - the donor is quiet (no causing event) over the part of B that lands on
//!   `[c - |W_e|, c2)`, so that the swapped clip calls for no other
//!   response;
//! - A's avatar speaks at `c2` exactly if B's avatar spoke at `d`'s cause
//!   (inside one of its `phrase` events): the synthetic avatar nods only
//!   while silent, so a nod swapped in where A's avatar talks would ask the
//!   forecast for a response the recording would not have made. Data without
//!   `phrase` events has no speaking avatar, and this always holds.
//!
//! `c2` is the first frame on a 0.1 s grid from `w + round(gap_s fps)`
//! (default gap 0.25 s) up to `round(swap_wait_s fps)` later (default 2 s)
//! at which some donor fits; a probe without one has no swap. The avatar's
//! own streams and seed stay A's. With `O` the original clip's forecast
//! and `S` the swapped one, `T_d` B's recorded response to `d` and motions
//! taken as above:
//! `SWAP = 1/2 [ sum (<O_e - S_e, T_e>) / sum <T_e, T_e>
//!             + sum (<S_d - O_d, T_d>) / sum <T_d, T_d> ]`:
//! the response the forecast loses where the cause was taken away plus the
//! one it gains where the new cause was put. A forecaster that ignores the
//! interlocutor gives `S = O` bit for bit, so `SWAP = 0` exactly; one that
//! reproduces the planted responses scores about 1.
//!
//! **The lag-averaged response.** A response's lag (onset minus cause) may be
//! random and independent of everything a forecaster sees: the synthetic nods
//! start 0.27-0.33 s after their cause, uniformly (0.2-0.6 s with `dram synth
//! --nod-lag 0.2,0.6`). A forecaster trained with an
//! L2 loss then forecasts at best the response averaged over the lags it
//! could have, and that scores below 1. For each probe `e` with lag `l_e`,
//! `M_e(k)` is the mean over the lags `l` of the other probes of its type of
//! `T_e` moved by `l - l_e` frames (zero before the window, its last frame
//! after it); `lag_averaged` is REACT of a forecaster that forecasts `M_e`
//! after every cause and nothing at control times, `sum_e <M_e, T_e> / sum_e
//! <T_e, T_e>`, and `lag_averaged_swap` its swap difference (the same over
//! the probes and over their donors' responses, where the donor is a probe).
//! Since the conditional mean that knows the response's shape and not its lag
//! matches `T` at least as well, on average, as one that knows less, this is
//! what an L2 forecaster can reach at most when the lag is unpredictable (a
//! forecaster that overshoots the mean can score more; and REACT's first term
//! can also gain from the avatar's own motion inside the window, which the
//! swap difference cancels). It depends only on the data and says how much of
//! REACT and of the swap difference is reachable at most.
//!
//! **The mean response.** The lag is not the only random part of a response:
//! the synthetic nods also draw one or two cycles, their period and their
//! amplitude, none of which a forecaster can see coming. For each probe `e`,
//! `A_e(k)` is the mean over the other probes of its type (and joints) of
//! their recorded motions `k` frames after their own causes, each held at
//! its last frame after its window; `mean_response` is REACT of a forecaster
//! that forecasts `A_e` after every cause and nothing at control times,
//! `sum_e <A_e, T_e> / sum_e <T_e, T_e>`, and `mean_response_swap` its swap
//! difference. This is the L2-optimal forecast of one that knows that a
//! response of that type comes (and when its cause was) but nothing else
//! about it: a forecaster that cannot know either whether the avatar
//! responds at all (the synthetic avatar nods after 85% of the accents it
//! hears when it is silent, and mirrors 75% of the posture shifts) should
//! forecast that fraction of it, and scores that fraction of this. A
//! forecaster that reads more from its inputs (an exclamation's larger nod)
//! can score more, and where a response's direction follows the cause (a
//! mirrored posture shift leans the way the interlocutor leaned) the mean
//! over both directions is near 0 and says nothing. It depends only on the
//! data.
//!
//! **Timing.** The swap's lost half is also scored with the forecast moved
//! against the recording by `-m..=m` frames (`m = round(0.2 s fps)`):
//! `<O_e(k + s) - S_e(k + s), T_e(k)>` over `k` in `W_e`, energy-weighted
//! over the probes. The shift of its peak says how late the forecast's
//! response to the interlocutor comes (0 for one on time), and the peak its
//! amplitude with the timing error taken out.
//!
//! **AUC on probes.** For forecasters with `delta` (DRAM): every free-running
//! frame of every probe and control clip is scored by its `mean(delta)` and
//! labelled by the session's reaction windows (see
//! [`crate::session::ReactionWindow`]); per type, positives are the frames
//! in windows of that type and negatives those in no window; overall,
//! positives are frames in any window.

use std::collections::BTreeMap;

use dram_data::events::{EventType, Role};
use dram_model::{ForecastMode, SessionStreams};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::auc::Auc;
use crate::error::EvalError;
use crate::eval::{EventAuc, delta_aucs};
use crate::forecaster::{Forecaster, ForecasterInfo};
use crate::pose::{dot, joint_motion};
use crate::rng::SplitMix64;
use crate::session::{SessionRef, SessionSource, TypeSet, event_frames, window_labels};

/// Options of the probes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReactionOptions {
    /// Avatar event types that are responses. Default `nod`, `posture_shift`.
    pub response_types: Vec<EventType>,
    /// Seconds of recorded pose that seed each clip. Default 3.
    pub seed_s: f64,
    /// Seconds of free running before the cause. Default 0.5.
    pub lead_s: f64,
    /// Seconds of the template window after the response's end. Default 0.3.
    pub tail_s: f64,
    /// Seconds between a probe's window and the swapped-in cause. Default 0.25.
    pub gap_s: f64,
    /// Seed of the control-time choice. Default 0.
    pub control_seed: u64,
    /// Plan the swap test. Default true.
    pub swap: bool,
    /// Seconds the swapped-in cause may be moved past `gap_s` to find a
    /// donor that fits (0.1 s steps). Default 2.
    #[serde(default = "default_swap_wait_s")]
    pub swap_wait_s: f64,
}

fn default_swap_wait_s() -> f64 {
    2.0
}

impl Default for ReactionOptions {
    fn default() -> Self {
        ReactionOptions {
            response_types: vec![EventType::Nod, EventType::PostureShift],
            seed_s: 3.0,
            lead_s: 0.5,
            tail_s: 0.3,
            gap_s: 0.25,
            control_seed: 0,
            swap: true,
            swap_wait_s: default_swap_wait_s(),
        }
    }
}

impl ReactionOptions {
    fn check(&self) -> Result<(), EvalError> {
        for (name, v, min) in [
            ("seed_s", self.seed_s, 0.0),
            ("lead_s", self.lead_s, 0.0),
            ("tail_s", self.tail_s, 0.0),
            ("gap_s", self.gap_s, 0.0),
            ("swap_wait_s", self.swap_wait_s, 0.0),
        ] {
            if !(v.is_finite() && v >= min) {
                return Err(EvalError::options(name, format!("{v} is not a non-negative number of seconds")));
            }
        }
        if self.response_types.is_empty() {
            return Err(EvalError::options("response_types", "is empty; name at least one avatar event type"));
        }
        Ok(())
    }
}

/// A control time of a probe.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControlPlan {
    /// Index of the session in the input list.
    pub session: usize,
    /// Its name.
    pub session_name: String,
    /// The control time `c'` as a frame.
    pub frame: usize,
}

/// The swap of a probe.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SwapPlan {
    /// Index of the donor session B.
    pub donor_session: usize,
    /// Its name.
    pub donor_name: String,
    /// The donor response's cause frame in B.
    pub donor_cause_frame: usize,
    /// The donor's template window end in B (exclusive).
    pub donor_window_end: usize,
    /// The donor response's joints (pose indices).
    pub donor_joints: Vec<usize>,
    /// B's frame = A's frame + `offset`.
    pub offset: i64,
    /// The new cause frame `c2` in A's frames.
    pub new_cause_frame: usize,
}

/// One probe.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Probe {
    /// Index of the session in the input list.
    pub session: usize,
    /// Its name.
    pub session_name: String,
    /// The response's type.
    pub response_type: EventType,
    /// The type of the interlocutor's causing event, when found.
    pub cause_type: Option<EventType>,
    /// The cause time, seconds.
    pub cause_time: f64,
    /// The cause frame `c`.
    pub cause_frame: usize,
    /// End of the template window `w` (exclusive).
    pub window_end: usize,
    /// The response's onset frame (`None` in plans written before it was
    /// recorded).
    #[serde(default)]
    pub onset_frame: Option<usize>,
    /// The response's joints (pose indices).
    pub joints: Vec<usize>,
    /// First frame of the clip.
    pub clip_start: usize,
    /// First free-running frame of the clip, `c - L_lead`.
    pub free_start: usize,
    /// End of the clip (exclusive).
    pub clip_end: usize,
    /// The control time, if one was found.
    pub control: Option<ControlPlan>,
    /// The swap, if a donor was found.
    pub swap: Option<SwapPlan>,
}

/// A response without a probe, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkippedResponse {
    /// The session.
    pub session: String,
    /// The response's onset, seconds.
    pub time: f64,
    /// Its type.
    pub response_type: EventType,
    /// Why it has no probe.
    pub reason: String,
}

/// The probes of a set of sessions: computed once, applied to every model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProbePlan {
    /// The options.
    pub options: ReactionOptions,
    /// The sessions' names and frame counts (checked when scoring).
    pub sessions: Vec<(String, usize)>,
    /// The probes.
    pub probes: Vec<Probe>,
    /// Responses left out.
    pub skipped: Vec<SkippedResponse>,
}

/// Per-session lookups for choosing quiet times.
struct Busy {
    /// Per joint, prefix counts of frames covered by avatar events moving it.
    joint: Vec<Vec<u32>>,
    /// Prefix counts of frames holding a causing event of the interlocutor.
    cause: Vec<u32>,
    /// Per frame, whether the avatar speaks (inside one of its `phrase`
    /// events; backchannels are events of their own and do not count).
    speaking: Vec<bool>,
}

impl Busy {
    fn joints_free(&self, joints: &[usize], a: usize, b: usize) -> bool {
        joints.iter().all(|&j| self.joint.get(j).is_some_and(|v| v[b.min(v.len() - 1)] == v[a.min(v.len() - 1)]))
    }

    fn causes_free(&self, a: usize, b: usize) -> bool {
        let n = self.cause.len() - 1;
        self.cause[b.min(n)] == self.cause[a.min(n)]
    }

    /// Whether the avatar speaks at frame `f` (false past the end).
    fn speaks(&self, f: usize) -> bool {
        self.speaking.get(f).copied().unwrap_or(false)
    }
}

fn prefix(marks: &[u32]) -> Vec<u32> {
    let mut out = Vec::with_capacity(marks.len() + 1);
    out.push(0);
    let mut s = 0;
    for &m in marks {
        s += m;
        out.push(s);
    }
    out
}

/// The preference among interlocutor events at a cause time.
const CAUSE_PREFERENCE: [EventType; 5] = [
    EventType::Exclamation,
    EventType::PhraseFinalAccent,
    EventType::PostureShift,
    EventType::Nod,
    EventType::Backchannel,
];

fn cause_type_of(s: &SessionRef<'_>, cause_time: f64) -> Option<EventType> {
    let ev = s.data.events.as_ref()?;
    let tol = 0.5 / s.fps();
    let at: Vec<EventType> = ev
        .events
        .iter()
        .filter(|e| e.person == Role::Interlocutor && (e.time - cause_time).abs() <= tol)
        .map(|e| e.kind)
        .collect();
    CAUSE_PREFERENCE.iter().find(|t| at.contains(t)).copied().or_else(|| at.first().copied())
}

/// A response before its probe is placed.
struct Base {
    session: usize,
    kind: EventType,
    cause_type: Option<EventType>,
    cause_time: f64,
    c: usize,
    w: usize,
    onset: usize,
    joints: Vec<usize>,
}

/// Checks that every session lists the joints of the first, in its order: a
/// plan names joints by their position in the pose (a probe's, its control's
/// in another session and its swap donor's), so the positions must mean the
/// same joints in every session. The error names the session and the joints
/// that differ.
fn check_same_joints(sessions: &[SessionRef<'_>]) -> Result<(), EvalError> {
    let Some(first) = sessions.first() else { return Ok(()) };
    let want = &first.data.meta.joints;
    for s in &sessions[1..] {
        let got = &s.data.meta.joints;
        if got == want {
            continue;
        }
        let quoted = |v: Vec<&String>| v.iter().map(|j| format!("`{j}`")).collect::<Vec<_>>().join(", ");
        let extra: Vec<&String> = got.iter().filter(|j| !want.contains(j)).collect();
        let missing: Vec<&String> = want.iter().filter(|j| !got.contains(j)).collect();
        let what = if extra.is_empty() && missing.is_empty() && got.len() == want.len() {
            let i = got.iter().zip(want).position(|(g, w)| g != w).unwrap_or(0);
            format!("the same joints in another order (joint {i} is `{}`, in `{}` `{}`)", got[i], first.name, want[i])
        } else {
            let mut parts = Vec::new();
            if !extra.is_empty() {
                parts.push(format!("{} not in `{}`", quoted(extra), first.name));
            }
            if !missing.is_empty() {
                parts.push(format!("{} of `{}` missing", quoted(missing), first.name));
            }
            if parts.is_empty() {
                parts.push(format!("{} joints with repeats, `{}` has {}", got.len(), first.name, want.len()));
            }
            parts.join("; ")
        };
        return Err(EvalError::session(
            s.name,
            "meta.json: joints",
            format!(
                "{what}; every session of a reaction plan must list the joints of `{}` in its order (probes, controls and swaps name joints by position)",
                first.name
            ),
        ));
    }
    Ok(())
}

/// Plans the probes, controls and swaps of `sessions` (see the module
/// documentation). Deterministic in the sessions and `opts`. Reads only the
/// sessions' headers (metadata and events). An error if the sessions do not
/// all list the same joints in the same order.
pub fn plan_probes<S: SessionSource + ?Sized>(sessions: &S, opts: &ReactionOptions) -> Result<ProbePlan, EvalError> {
    let headers: Vec<SessionRef<'_>> = (0..sessions.count()).map(|i| sessions.header(i)).collect();
    plan(&headers, opts)
}

fn plan(sessions: &[SessionRef<'_>], opts: &ReactionOptions) -> Result<ProbePlan, EvalError> {
    opts.check()?;
    for s in sessions {
        s.check_shapes()?;
    }
    check_same_joints(sessions)?;
    let mut skipped = Vec::new();
    let mut bases: Vec<Base> = Vec::new();
    for (si, s) in sessions.iter().enumerate() {
        let fps = s.fps();
        let t = s.frames();
        let (seed, lead, tail) = (
            ((opts.seed_s * fps).round() as usize).max(1),
            (opts.lead_s * fps).round() as usize,
            (opts.tail_s * fps).round() as usize,
        );
        for w in s.reaction_windows(&opts.response_types) {
            let skip = |reason: String| SkippedResponse {
                session: s.name.to_string(),
                time: w.time,
                response_type: w.kind,
                reason,
            };
            let joints: Vec<usize> =
                w.joints.iter().filter_map(|j| s.data.meta.joints.iter().position(|x| x == j)).collect();
            if joints.is_empty() {
                skipped.push(skip(format!("moves none of the session's joints ({:?})", w.joints)));
                continue;
            }
            let cause_time = w.cause_time.unwrap_or(w.time);
            let c = s.frame_of(cause_time);
            let w_end = w.end.saturating_add(tail).min(t);
            if w.end_time * fps >= t as f64 || w_end <= c + 1 {
                skipped.push(skip(format!(
                    "its response (cause frame {c}, end {:.3} s) does not end inside the session's {t} frames",
                    w.end_time
                )));
                continue;
            }
            if c < seed.saturating_add(lead) {
                skipped.push(skip(format!(
                    "its cause at frame {c} leaves no room for {} seed and lead frames",
                    seed.saturating_add(lead)
                )));
                continue;
            }
            bases.push(Base {
                session: si,
                kind: w.kind,
                cause_type: w.cause_time.and_then(|ct| cause_type_of(s, ct)),
                cause_time,
                c,
                w: w_end,
                onset: w.start,
                joints,
            });
        }
    }
    // Causing event types of the interlocutor found anywhere.
    let mut cause_types: Vec<EventType> = bases.iter().filter_map(|b| b.cause_type).collect();
    cause_types.sort();
    cause_types.dedup();
    let busy: Vec<Busy> = sessions
        .iter()
        .map(|s| {
            let t = s.frames();
            let fps = s.fps();
            let jn = s.data.meta.joints.len();
            let mut joint = vec![vec![0u32; t]; jn];
            let mut cause = vec![0u32; t];
            let mut speaking = vec![false; t];
            if let Some(ev) = &s.data.events {
                for e in &ev.events {
                    match e.person {
                        Role::MainAgent => {
                            let (a, b) = event_frames(e.time, e.end.unwrap_or(e.time), fps, t);
                            if e.kind == EventType::Phrase {
                                speaking[a..b].iter_mut().for_each(|v| *v = true);
                            }
                            for name in &e.joints {
                                if let Some(j) = s.data.meta.joints.iter().position(|x| x == name) {
                                    joint[j][a..b].iter_mut().for_each(|v| *v = 1);
                                }
                            }
                            if let Some(ct) = e.cause_time
                                && e.cause == dram_data::events::Cause::Interlocutor
                            {
                                let f = s.frame_of(ct);
                                if f < t {
                                    cause[f] = 1;
                                }
                            }
                        }
                        Role::Interlocutor => {
                            if cause_types.contains(&e.kind) {
                                let f = s.frame_of(e.time);
                                if f < t {
                                    cause[f] = 1;
                                }
                            }
                        }
                    }
                }
            }
            Busy { joint: joint.iter().map(|v| prefix(v)).collect(), cause: prefix(&cause), speaking }
        })
        .collect();
    // Swap donors by session and response type, in plan order.
    let mut donors: BTreeMap<(usize, EventType), Vec<&Base>> = BTreeMap::new();
    for d in &bases {
        donors.entry((d.session, d.kind)).or_default().push(d);
    }
    let mut probes = Vec::new();
    for (i, b) in bases.iter().enumerate() {
        let s = &sessions[b.session];
        let fps = s.fps();
        let (seed, lead, gap) = (
            ((opts.seed_s * fps).round() as usize).max(1),
            (opts.lead_s * fps).round() as usize,
            (opts.gap_s * fps).round() as usize,
        );
        let len = b.w - b.c;
        let free_start = b.c - lead;
        let clip_start = free_start - seed;
        // Control: same session first, then the others in order.
        let mut control = None;
        for k in 0..sessions.len() {
            let ci = (b.session + k) % sessions.len();
            let cs = &sessions[ci];
            if cs.data.events.is_none() || (cs.fps() - fps).abs() > 1e-9 * fps {
                continue;
            }
            let step = ((0.1 * fps).round() as usize).max(1);
            let lo = seed + lead;
            let hi = cs.frames().saturating_sub(len);
            let cands: Vec<usize> = (lo..=hi)
                .step_by(step)
                .filter(|&c| {
                    busy[ci].joints_free(&b.joints, c - lead, c + len)
                        && busy[ci].causes_free(c.saturating_sub(len), c + len)
                })
                .collect();
            if !cands.is_empty() {
                let mut g = SplitMix64::stream(opts.control_seed, i as u64);
                control = Some(ControlPlan {
                    session: ci,
                    session_name: cs.name.to_string(),
                    frame: cands[g.below(cands.len())],
                });
                break;
            }
        }
        // Swap: a donor response of the same type in another session.
        let mut swap = None;
        if opts.swap {
            let wait = (opts.swap_wait_s * fps).round() as usize;
            let step = ((0.1 * fps).round() as usize).max(1);
            // No later than the session's end (saturating: huge gaps and waits).
            let c2_lo = b.w.saturating_add(gap);
            let c2_hi = c2_lo.saturating_add(wait).min(s.frames());
            'outer: for c2 in (c2_lo..=c2_hi).step_by(step) {
                for k in 1..sessions.len() {
                    let di = (b.session + k) % sessions.len();
                    let ds = &sessions[di];
                    if (ds.fps() - fps).abs() > 1e-9 * fps {
                        continue;
                    }
                    let cands = donors.get(&(di, b.kind)).map_or(&[][..], |v| &v[..]);
                    for r in 0..cands.len() {
                        let d = cands[(i + r) % cands.len()];
                        let new_end = c2 + (d.w - d.c);
                        if new_end > s.frames() {
                            continue;
                        }
                        let off = d.c as i64 - c2 as i64;
                        let (lo, hi) = (clip_start as i64 + off, new_end as i64 + off);
                        if lo < 0 || hi > ds.frames() as i64 {
                            continue;
                        }
                        // The donor's response followed its cause with its
                        // avatar speaking or silent; this clip's avatar must
                        // be in the same state at the new cause, or nothing
                        // recorded says the response would follow there
                        // (the synthetic avatar nods only while silent).
                        if busy[b.session].speaks(c2) != busy[di].speaks(d.c) {
                            continue;
                        }
                        // The donor's interlocutor is quiet from a window
                        // before the probe's cause up to the new cause, so
                        // that the swapped clip calls for no response but
                        // the donor's after the probe's cause.
                        let quiet_a = (b.c as i64 - len as i64 + off).max(0) as usize;
                        if !busy[di].causes_free(quiet_a, d.c) {
                            continue;
                        }
                        swap = Some(SwapPlan {
                            donor_session: di,
                            donor_name: ds.name.to_string(),
                            donor_cause_frame: d.c,
                            donor_window_end: d.w,
                            donor_joints: d.joints.clone(),
                            offset: off,
                            new_cause_frame: c2,
                        });
                        break 'outer;
                    }
                }
            }
        }
        let clip_end = match &swap {
            Some(sw) => sw.new_cause_frame + (sw.donor_window_end - sw.donor_cause_frame),
            None => b.w,
        };
        probes.push(Probe {
            session: b.session,
            session_name: s.name.to_string(),
            response_type: b.kind,
            cause_type: b.cause_type,
            cause_time: b.cause_time,
            cause_frame: b.c,
            window_end: b.w,
            onset_frame: Some(b.onset),
            joints: b.joints.clone(),
            clip_start,
            free_start,
            clip_end,
            control,
            swap,
        });
    }
    Ok(ProbePlan {
        options: opts.clone(),
        sessions: sessions.iter().map(|s| (s.name.to_string(), s.frames())).collect(),
        probes,
        skipped,
    })
}

/// One probe's scores.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProbeResult {
    /// The session.
    pub session: String,
    /// The response type.
    pub response_type: EventType,
    /// The cause type, when known.
    pub cause_type: Option<EventType>,
    /// The cause time, seconds.
    pub cause_time: f64,
    /// `<T_e, T_e>`, rad^2.
    pub energy: f64,
    /// `<F_e, T_e> / <T_e, T_e>`.
    pub cause: f64,
    /// `<G_e, T_e> / <T_e, T_e>` (with a control).
    pub control: Option<f64>,
    /// `<O_e - S_e, T_e> / <T_e, T_e>` (with a swap).
    pub swap_lost: Option<f64>,
    /// `<S_d - O_d, T_d> / <T_d, T_d>` (with a swap).
    pub swap_gained: Option<f64>,
    /// `<T_d, T_d>` (with a swap).
    pub swap_energy: Option<f64>,
    /// The lost response with the forecast moved against the recording:
    /// entry `i` is `<O_e - S_e, T_e> / <T_e, T_e>` with `O` and `S` read
    /// `i - m` frames later than `T` (`m = round(0.2 s fps)`; empty without
    /// a swap). It peaks at `i = m` for a response on time.
    #[serde(default)]
    pub swap_lost_by_shift: Vec<f64>,
    /// `<M_e, T_e> / <T_e, T_e>`, `M_e` the recorded response averaged over
    /// the lags of the other probes of its type (see the module
    /// documentation; `None` without the response's onset).
    #[serde(default)]
    pub lag_averaged: Option<f64>,
    /// The same of the donor's response (with a swap whose donor is a probe).
    #[serde(default)]
    pub lag_averaged_gained: Option<f64>,
    /// `<A_e, T_e> / <T_e, T_e>`, `A_e` the mean recorded response of the
    /// other probes of its type (see the module documentation).
    #[serde(default)]
    pub mean_response: Option<f64>,
    /// The same of the donor's response (with a swap whose donor is a probe).
    #[serde(default)]
    pub mean_response_gained: Option<f64>,
}

/// Scores over a set of probes (see the module documentation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReactScores {
    /// Probes in the set.
    pub probes: usize,
    /// Probes with a control.
    pub with_control: usize,
    /// Probes with a swap.
    pub with_swap: usize,
    /// `sum <F, T> / sum <T, T>` over all probes.
    pub react_cause: Option<f64>,
    /// `sum <G, T> / sum <T, T>` over probes with a control.
    pub react_control: Option<f64>,
    /// REACT over probes with a control.
    pub react: Option<f64>,
    /// The swap difference over probes with a swap.
    pub swap: Option<f64>,
    /// Its first half: the response lost where the cause was taken away,
    /// `sum <O_e - S_e, T_e> / sum <T_e, T_e>`.
    #[serde(default)]
    pub swap_lost: Option<f64>,
    /// Its second half: the response gained where the new cause was put,
    /// `sum <S_d - O_d, T_d> / sum <T_d, T_d>` (after a longer free run).
    #[serde(default)]
    pub swap_gained: Option<f64>,
    /// REACT of the lag-averaged responses (over probes with a control):
    /// what a forecaster trained with an L2 loss can reach at most when the
    /// responses' lags cannot be told from its inputs. Depends only on the
    /// data.
    #[serde(default)]
    pub lag_averaged: Option<f64>,
    /// The swap difference of the lag-averaged responses.
    #[serde(default)]
    pub lag_averaged_swap: Option<f64>,
    /// REACT of the mean response (over probes with a control): a
    /// forecaster that knows when a response comes but none of its random
    /// parameters (lag, shape, amplitude). Depends only on the data.
    #[serde(default)]
    pub mean_response: Option<f64>,
    /// The swap difference of the mean response.
    #[serde(default)]
    pub mean_response_swap: Option<f64>,
    /// ROC AUC of `mean(delta)` on probes (per response type and overall).
    pub auc: Option<Auc>,
    /// When the forecast's response to the interlocutor comes, against the
    /// recording's (over probes with a swap).
    #[serde(default)]
    pub timing: Option<Timing>,
}

/// The timing of the forecast's response: the swap's lost half with the
/// forecast moved against the recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// The shifts, seconds (positive: the forecast read later than the
    /// recording).
    pub shifts_s: Vec<f64>,
    /// The lost half at each shift, energy-weighted over the probes.
    pub swap_lost: Vec<f64>,
    /// The shift of the largest value: how late the forecast's response
    /// comes (negative: early).
    pub best_shift_s: f64,
    /// The largest value: the response's amplitude with its timing error
    /// taken out.
    pub best: f64,
}

/// The [`Timing`] of a set of probes (`None` without probes with a swap,
/// or with scans of different lengths, as from sessions of other rates).
fn timing(results: &[&ProbeResult], fps: Option<f64>) -> Option<Timing> {
    let with: Vec<&&ProbeResult> = results.iter().filter(|r| !r.swap_lost_by_shift.is_empty()).collect();
    let len = with.first()?.swap_lost_by_shift.len();
    if with.iter().any(|r| r.swap_lost_by_shift.len() != len) {
        return None;
    }
    let fps = fps?;
    let den: f64 = with.iter().map(|r| r.energy).sum();
    if den <= 0.0 {
        return None;
    }
    let lost: Vec<f64> =
        (0..len).map(|i| with.iter().map(|r| r.swap_lost_by_shift[i] * r.energy).sum::<f64>() / den).collect();
    let m = (len / 2) as i64;
    let shifts_s: Vec<f64> = (0..len as i64).map(|i| (i - m) as f64 / fps).collect();
    let (bi, best) = lost.iter().copied().enumerate().fold((m as usize, f64::NEG_INFINITY), |acc, (i, v)| {
        // Ties go to the smaller shift.
        if v > acc.1 || (v == acc.1 && (i as i64 - m).abs() < (acc.0 as i64 - m).abs()) { (i, v) } else { acc }
    });
    Some(Timing { best_shift_s: shifts_s[bi], best, shifts_s, swap_lost: lost })
}

/// Scores of one response type (and cause type).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TypedScores {
    /// The response type.
    pub response_type: EventType,
    /// The cause type (`None` in the per-response-type list).
    pub cause_type: Option<EventType>,
    /// The scores.
    pub scores: ReactScores,
}

/// The reaction report of one forecaster.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReactionReport {
    /// What was evaluated.
    pub forecaster: ForecasterInfo,
    /// The options of the plan.
    pub options: ReactionOptions,
    /// Over all probes.
    pub overall: ReactScores,
    /// Per response type.
    pub by_response: Vec<TypedScores>,
    /// Per response type and cause type.
    pub by_cause: Vec<TypedScores>,
    /// Every probe.
    pub probes: Vec<ProbeResult>,
    /// Responses without a probe.
    pub skipped: Vec<SkippedResponse>,
}

impl ReactionReport {
    /// The scores of `response_type`.
    pub fn response(&self, response_type: EventType) -> Option<&ReactScores> {
        self.by_response.iter().find(|t| t.response_type == response_type).map(|t| &t.scores)
    }
}

/// Delta scores and labels of one probe's free-running frames.
type DeltaFrames = (Vec<f64>, Vec<TypeSet>);

fn clip_delta(delta: &Option<Vec<f32>>, p: usize, from: usize, labels: &[TypeSet], out: &mut DeltaFrames) {
    if let Some(d) = delta {
        for (r, row) in d.chunks_exact(p).enumerate().skip(from) {
            out.0.push(row.iter().map(|&v| v as f64).sum::<f64>() / p as f64);
            out.1.push(labels.get(r).copied().unwrap_or_default());
        }
    }
}

/// The scores of one probe and its delta frames. Reads the probe's clip of
/// its session, the control clip and the donor's rows from `sessions`.
fn score_probe<S: SessionSource + ?Sized>(
    f: &dyn Forecaster,
    sessions: &S,
    labels: &[Vec<TypeSet>],
    pr: &Probe,
) -> Result<(ProbeResult, DeltaFrames, Vec<f64>), EvalError> {
    let a_rows = sessions.rows(pr.session, pr.clip_start, pr.clip_end)?;
    let a = a_rows.session()?;
    a.check_shapes()?;
    let p = a.p();
    let seed = pr.free_start - pr.clip_start;
    let mode = ForecastMode::Autoregressive { seed_frames: seed };
    let clip = a.streams(pr.clip_start, pr.clip_end)?;
    let orig = f.forecast(&clip, mode).map_err(|e| EvalError::model(a.name, e))?;
    let n = pr.clip_end - pr.clip_start;
    // A forecast must have its rows and be finite: a diverged forecaster's
    // NaN poses would otherwise score as a still pose (no motion), and its
    // NaN delta would reach the AUC without a session to name.
    let check = |name: &str, v: &[f32], rows: usize| -> Result<(), EvalError> {
        if v.len() != rows * p {
            return Err(EvalError::session(a.name, name, format!("{} values, expected {rows} x {p}", v.len())));
        }
        match v.iter().position(|x| !x.is_finite()) {
            Some(k) => Err(EvalError::session(
                a.name,
                name,
                format!("row {} of the {rows}-row clip holds a non-finite value (the forecast diverged)", k / p),
            )),
            None => Ok(()),
        }
    };
    let check_delta = |name: &str, d: &Option<Vec<f32>>, rows: usize| match d {
        Some(d) => check(name, d, rows),
        None => Ok(()),
    };
    check("probe forecast", &orig.pose, n)?;
    check_delta("probe forecast delta", &orig.delta, n)?;
    let rel = |x: usize| x - pr.clip_start;
    let rec = a.pose_rows(pr.clip_start, pr.clip_end)?;
    let t_old = joint_motion(rec, p, rel(pr.cause_frame), rel(pr.cause_frame), rel(pr.window_end), &pr.joints);
    let o_old = joint_motion(&orig.pose, p, rel(pr.cause_frame), rel(pr.cause_frame), rel(pr.window_end), &pr.joints);
    let energy = dot(&t_old, &t_old);
    let cause = ratio(dot(&o_old, &t_old), energy);
    let mut delta = (Vec::new(), Vec::new());
    clip_delta(&orig.delta, p, seed, &labels[pr.session][pr.clip_start..pr.clip_end], &mut delta);
    // Control.
    let control = match &pr.control {
        Some(cp) => {
            let len = pr.window_end - pr.cause_frame;
            let lead = pr.cause_frame - pr.free_start;
            let start = cp.frame - lead - seed;
            let c_rows = sessions.rows(cp.session, start, cp.frame + len)?;
            let cs = c_rows.session()?;
            cs.check_shapes()?;
            let fc = f.forecast(&cs.streams(start, cp.frame + len)?, mode).map_err(|e| EvalError::model(cs.name, e))?;
            check("control forecast", &fc.pose, cp.frame + len - start)?;
            check_delta("control forecast delta", &fc.delta, cp.frame + len - start)?;
            let g = joint_motion(&fc.pose, p, lead + seed, lead + seed, lead + seed + len, &pr.joints);
            clip_delta(&fc.delta, p, seed, &labels[cp.session][start..cp.frame + len], &mut delta);
            Some(ratio(dot(&g, &t_old), energy))
        }
        None => None,
    };
    // Swap.
    let (mut swap_lost, mut swap_gained, mut swap_energy) = (None, None, None);
    let mut swap_lost_by_shift = Vec::new();
    if let Some(sw) = &pr.swap {
        let bs = (pr.clip_start as i64 + sw.offset) as usize;
        let be = (pr.clip_end as i64 + sw.offset) as usize;
        let (b0, b1) = (bs.min(sw.donor_cause_frame), be.max(sw.donor_window_end));
        let b_rows = sessions.rows(sw.donor_session, b0, b1)?;
        let b = b_rows.session()?;
        b.check_shapes()?;
        let human = b.streams(bs, be)?;
        let swapped = SessionStreams {
            frames: n,
            avatar_audio: clip.avatar_audio,
            avatar_pose: clip.avatar_pose,
            human_audio: human.human_audio,
            human_pose: human.human_pose,
        };
        if human.frames != n {
            return Err(EvalError::session(
                b.name,
                "human streams",
                format!("{} frames for a swap of {n}", human.frames),
            ));
        }
        let sf = f.forecast(&swapped, mode).map_err(|e| EvalError::model(a.name, e))?;
        check("swapped forecast", &sf.pose, n)?;
        let s_old = joint_motion(&sf.pose, p, rel(pr.cause_frame), rel(pr.cause_frame), rel(pr.window_end), &pr.joints);
        let lost: Vec<f64> = o_old.iter().zip(&s_old).map(|(o, s)| o - s).collect();
        // The lost response moved by `sh` frames against the recording's:
        // the motions once over the window widened by the largest shift,
        // then each shift's frames of it.
        let max_shift = (TIMING_S * a.fps()).round() as i64;
        let (c, w) = (rel(pr.cause_frame) as i64, rel(pr.window_end) as i64);
        let o_wide = shifted_motion(&orig.pose, p, c, c - max_shift, w + max_shift, &pr.joints);
        let s_wide = shifted_motion(&sf.pose, p, c, c - max_shift, w + max_shift, &pr.joints);
        let lost_wide: Vec<f64> = o_wide.iter().zip(&s_wide).map(|(o, s)| o - s).collect();
        let width = 3 * pr.joints.len();
        swap_lost_by_shift = (0..=2 * max_shift as usize)
            .map(|i| {
                let from = (i * width).min(lost_wide.len());
                ratio(dot(&lost_wide[from..], &t_old), energy)
            })
            .collect();
        let (dc, dw) = (sw.donor_cause_frame - b0, sw.donor_window_end - b0);
        let t_new = joint_motion(b.pose_rows(b0, b1)?, p, dc, dc, dw, &sw.donor_joints);
        let (c2, e2) = (rel(sw.new_cause_frame), rel(pr.clip_end));
        let o_new = joint_motion(&orig.pose, p, c2, c2, e2, &sw.donor_joints);
        let s_new = joint_motion(&sf.pose, p, c2, c2, e2, &sw.donor_joints);
        let gained: Vec<f64> = s_new.iter().zip(&o_new).map(|(s, o)| s - o).collect();
        let e_new = dot(&t_new, &t_new);
        swap_lost = Some(ratio(dot(&lost, &t_old), energy));
        swap_gained = Some(ratio(dot(&gained, &t_new), e_new));
        swap_energy = Some(e_new);
    }
    Ok((
        ProbeResult {
            session: a.name.to_string(),
            response_type: pr.response_type,
            cause_type: pr.cause_type,
            cause_time: pr.cause_time,
            energy,
            cause,
            control,
            swap_lost,
            swap_gained,
            swap_energy,
            swap_lost_by_shift,
            lag_averaged: None,
            lag_averaged_gained: None,
            mean_response: None,
            mean_response_gained: None,
        },
        delta,
        t_old,
    ))
}

/// Half the span of the reaction-timing scan, seconds.
const TIMING_S: f64 = 0.2;

/// [`joint_motion`] relative to frame `reference`, over frames `start..end`
/// that may begin before the sequence (those frames are no motion, so the
/// result stays aligned with `start`).
fn shifted_motion(poses: &[f32], p: usize, reference: i64, start: i64, end: i64, joints: &[usize]) -> Vec<f64> {
    let pad = (-start).clamp(0, (end - start).max(0)) as usize;
    let mut out = vec![0.0; pad * 3 * joints.len()];
    let (a, b) = (start.max(0) as usize, end.max(0) as usize);
    out.extend(joint_motion(poses, p, reference.max(0) as usize, a, b, joints));
    out
}

/// `num / e`, 0 without energy.
fn ratio(num: f64, e: f64) -> f64 {
    if e > 0.0 { num / e } else { 0.0 }
}

/// `<M, t>` for a motion `t` of `t.len() / width` frames whose response
/// starts `own` frames after the cause: `M(k)` is the mean over the lags `l`
/// of `hist` (onset minus cause, frames; `own` once left out) of `t` moved
/// by `l - own` frames, zero before the window and its last frame after it.
fn lag_averaged_dot(t: &[f64], width: usize, hist: &BTreeMap<i64, u32>, own: i64) -> f64 {
    let frames = t.len().checked_div(width).unwrap_or(0);
    let n = hist.values().sum::<u32>().saturating_sub(1);
    if n == 0 || frames == 0 {
        return 0.0;
    }
    let mut acc = 0.0;
    for (&l, &count) in hist {
        let c = count - u32::from(l == own);
        if c == 0 {
            continue;
        }
        let shift = l - own;
        let mut d = 0.0;
        for k in 0..frames {
            let i = k as i64 - shift;
            if i < 0 {
                continue;
            }
            let i = (i as usize).min(frames - 1);
            d += dot(&t[i * width..(i + 1) * width], &t[k * width..(k + 1) * width]);
        }
        acc += f64::from(c) * d;
    }
    acc / f64::from(n)
}

/// Fills `lag_averaged` and `lag_averaged_gained` of every result (see the
/// module documentation): each probe's recorded motion averaged over the
/// lags of the other probes of its type, matched with the motion itself.
fn score_lag_averaged(plan: &ProbePlan, results: &mut [(ProbeResult, DeltaFrames, Vec<f64>)]) {
    let lag = |p: &Probe| p.onset_frame.map(|o| o as i64 - p.cause_frame as i64);
    let mut lags: BTreeMap<EventType, BTreeMap<i64, u32>> = BTreeMap::new();
    for p in &plan.probes {
        if let Some(l) = lag(p) {
            *lags.entry(p.response_type).or_default().entry(l).or_default() += 1;
        }
    }
    for (p, r) in plan.probes.iter().zip(results.iter_mut()) {
        if let (Some(l), Some(hist)) = (lag(p), lags.get(&p.response_type)) {
            r.0.lag_averaged = Some(ratio(lag_averaged_dot(&r.2, 3 * p.joints.len(), hist, l), r.0.energy));
        }
    }
    // A donor's response is scored like the probe it is.
    donor_scores(plan, results, |r| r.lag_averaged, |r, v| r.lag_averaged_gained = v);
}

/// Sets, with `set`, each probe's score of its swap donor's response: the
/// score `get` of the probe that response is (`None` if it is none).
fn donor_scores(
    plan: &ProbePlan,
    results: &mut [(ProbeResult, DeltaFrames, Vec<f64>)],
    get: fn(&ProbeResult) -> Option<f64>,
    set: fn(&mut ProbeResult, Option<f64>),
) {
    let by_cause: BTreeMap<(usize, usize, EventType), Option<f64>> = plan
        .probes
        .iter()
        .zip(results.iter())
        .map(|(p, r)| ((p.session, p.cause_frame, p.response_type), get(&r.0)))
        .collect();
    for (p, r) in plan.probes.iter().zip(results.iter_mut()) {
        if let Some(sw) = &p.swap {
            set(&mut r.0, by_cause.get(&(sw.donor_session, sw.donor_cause_frame, p.response_type)).copied().flatten());
        }
    }
}

/// Fills `mean_response` and `mean_response_gained` of every result (see the
/// module documentation): each probe's recorded motion matched with the mean
/// of the recorded motions of the other probes of its type and joints, all
/// aligned at their cause frames, each held at its last frame after its
/// window.
fn score_mean_response(plan: &ProbePlan, results: &mut [(ProbeResult, DeltaFrames, Vec<f64>)]) {
    // Per (type, joints): the number of probes, then the sum of their
    // motions over the longest one's frames.
    type Key<'p> = (EventType, &'p [usize]);
    fn key(p: &Probe) -> Key<'_> {
        (p.response_type, &p.joints[..])
    }
    let usable = |p: &Probe, t: &[f64]| !p.joints.is_empty() && t.len() >= 3 * p.joints.len();
    let mut sums: BTreeMap<Key<'_>, (u32, Vec<f64>)> = BTreeMap::new();
    for (p, r) in plan.probes.iter().zip(results.iter()).filter(|(p, r)| usable(p, &r.2)) {
        let (n, sum) = sums.entry(key(p)).or_default();
        *n += 1;
        if sum.len() < r.2.len() {
            sum.resize(r.2.len(), 0.0);
        }
    }
    for (p, r) in plan.probes.iter().zip(results.iter()).filter(|(p, r)| usable(p, &r.2)) {
        let width = 3 * p.joints.len();
        let (t, sum) = (&r.2, &mut sums.get_mut(&key(p)).expect("counted above").1);
        let last = &t[t.len() - width..];
        for (k, s) in sum.chunks_exact_mut(width).enumerate() {
            let v = t.get(k * width..(k + 1) * width).unwrap_or(last);
            s.iter_mut().zip(v).for_each(|(a, &b)| *a += b);
        }
    }
    for (p, r) in plan.probes.iter().zip(results.iter_mut()).filter(|(p, r)| usable(p, &r.2)) {
        let Some((n, sum)) = sums.get(&key(p)) else { continue };
        if *n < 2 {
            continue;
        }
        // <(sum - T_e) / (n - 1), T_e> over T_e's own frames.
        let t = &r.2;
        let d: f64 = t.iter().zip(sum).map(|(&v, &s)| (s - v) * v).sum::<f64>() / f64::from(n - 1);
        r.0.mean_response = Some(ratio(d, r.0.energy));
    }
    donor_scores(plan, results, |r| r.mean_response, |r, v| r.mean_response_gained = v);
}

fn aggregate(results: &[&ProbeResult], auc: Option<Auc>, fps: Option<f64>) -> ReactScores {
    let wsum = |it: &mut dyn Iterator<Item = (f64, f64)>| -> Option<f64> {
        let (mut num, mut den) = (0.0, 0.0);
        for (v, e) in it {
            num += v * e;
            den += e;
        }
        (den > 0.0).then(|| num / den)
    };
    let react_cause = wsum(&mut results.iter().map(|r| (r.cause, r.energy)));
    let with_c: Vec<&&ProbeResult> = results.iter().filter(|r| r.control.is_some()).collect();
    let react_control = wsum(&mut with_c.iter().map(|r| (r.control.unwrap_or(0.0), r.energy)));
    let react = wsum(&mut with_c.iter().map(|r| (r.cause - r.control.unwrap_or(0.0), r.energy)));
    let with_s: Vec<&&ProbeResult> = results.iter().filter(|r| r.swap_lost.is_some()).collect();
    let lost = wsum(&mut with_s.iter().map(|r| (r.swap_lost.unwrap_or(0.0), r.energy)));
    let gained = wsum(&mut with_s.iter().map(|r| (r.swap_gained.unwrap_or(0.0), r.swap_energy.unwrap_or(0.0))));
    let half_sum = |l: Option<f64>, g: Option<f64>| Some(0.5 * (l? + g?));
    let swap = half_sum(lost, gained);
    let lag_averaged = wsum(&mut with_c.iter().filter_map(|r| r.lag_averaged.map(|v| (v, r.energy))));
    let l_lost = wsum(&mut with_s.iter().filter_map(|r| r.lag_averaged.map(|v| (v, r.energy))));
    let l_gained =
        wsum(&mut with_s.iter().filter_map(|r| r.lag_averaged_gained.map(|v| (v, r.swap_energy.unwrap_or(0.0)))));
    let lag_averaged_swap = half_sum(l_lost, l_gained);
    let mean_response = wsum(&mut with_c.iter().filter_map(|r| r.mean_response.map(|v| (v, r.energy))));
    let m_lost = wsum(&mut with_s.iter().filter_map(|r| r.mean_response.map(|v| (v, r.energy))));
    let m_gained =
        wsum(&mut with_s.iter().filter_map(|r| r.mean_response_gained.map(|v| (v, r.swap_energy.unwrap_or(0.0)))));
    let mean_response_swap = half_sum(m_lost, m_gained);
    ReactScores {
        probes: results.len(),
        with_control: with_c.len(),
        with_swap: with_s.len(),
        react_cause,
        react_control,
        react,
        swap,
        swap_lost: lost,
        swap_gained: gained,
        lag_averaged,
        lag_averaged_swap,
        mean_response,
        mean_response_swap,
        auc,
        timing: timing(results, fps),
    }
}

/// Checks every index of a plan (which may come from a JSON file) against the sessions.
fn validate_plan(plan: &ProbePlan, sessions: &[SessionRef<'_>]) -> Result<(), EvalError> {
    for (i, pr) in plan.probes.iter().enumerate() {
        let bad = |m: &str| Err(EvalError::Mismatch(format!("probe {i} of the plan: {m}")));
        let Some(a) = sessions.get(pr.session) else { return bad("its session index is out of range") };
        let (t, j) = (a.frames(), a.data.meta.joints.len());
        if !(pr.clip_start < pr.free_start
            && pr.free_start <= pr.cause_frame
            && pr.cause_frame < pr.window_end
            && pr.window_end <= pr.clip_end
            && pr.clip_end <= t)
        {
            return bad("its frames are not ordered clip_start < free_start <= cause < window_end <= clip_end <= T");
        }
        if pr.joints.iter().any(|&k| k >= j) {
            return bad("a joint index is out of range");
        }
        let (lead_seed, len) = (pr.cause_frame - pr.clip_start, pr.window_end - pr.cause_frame);
        if let Some(c) = &pr.control {
            let Some(cs) = sessions.get(c.session) else { return bad("its control session is out of range") };
            if c.frame < lead_seed || c.frame + len > cs.frames() || cs.p() != a.p() {
                return bad("its control window does not fit the control session");
            }
        }
        if let Some(sw) = &pr.swap {
            let Some(b) = sessions.get(sw.donor_session) else { return bad("its donor session is out of range") };
            let lo = pr.clip_start as i64 + sw.offset;
            let hi = pr.clip_end as i64 + sw.offset;
            let ok = lo >= 0
                && hi <= b.frames() as i64
                && b.p() == a.p()
                && b.data.avatar_audio.cols == a.data.avatar_audio.cols
                && sw.donor_cause_frame < sw.donor_window_end
                && sw.donor_window_end <= b.frames()
                && sw.new_cause_frame >= pr.window_end
                && sw.new_cause_frame + (sw.donor_window_end - sw.donor_cause_frame) == pr.clip_end
                && sw.donor_joints.iter().all(|&k| k < j);
            if !ok {
                return bad("its swap does not fit the donor session");
            }
        }
    }
    Ok(())
}

/// Scores `forecaster` on the probes of `plan` (made by [`plan_probes`] from
/// the same `sessions`). Probes run in parallel, each reading its clips from
/// `sessions`; results keep the plan's order.
pub fn reaction_score<S: SessionSource + ?Sized>(
    forecaster: &dyn Forecaster,
    sessions: &S,
    plan: &ProbePlan,
) -> Result<ReactionReport, EvalError> {
    let headers: Vec<SessionRef<'_>> = (0..sessions.count()).map(|i| sessions.header(i)).collect();
    let names: Vec<(String, usize)> = headers.iter().map(|s| (s.name.to_string(), s.frames())).collect();
    if names != plan.sessions {
        return Err(EvalError::Mismatch(format!(
            "the probe plan was made for sessions {:?}, not {:?}",
            plan.sessions.iter().map(|s| &s.0).collect::<Vec<_>>(),
            names.iter().map(|s| &s.0).collect::<Vec<_>>()
        )));
    }
    for s in &headers {
        s.check_shapes()?;
        forecaster.check(s)?;
    }
    check_same_joints(&headers)?;
    validate_plan(plan, &headers)?;
    let labels: Vec<Vec<TypeSet>> =
        headers.iter().map(|s| window_labels(&s.reaction_windows(&plan.options.response_types), s.frames())).collect();
    let mut results: Vec<(ProbeResult, DeltaFrames, Vec<f64>)> =
        plan.probes.par_iter().map(|pr| score_probe(forecaster, sessions, &labels, pr)).collect::<Result<_, _>>()?;
    score_lag_averaged(plan, &mut results);
    score_mean_response(plan, &mut results);
    let has_delta = results.iter().any(|r| !r.1.0.is_empty());
    let aucs: Vec<EventAuc> = if has_delta {
        let scores: Vec<f64> = results.iter().flat_map(|r| r.1.0.iter().copied()).collect();
        let lab: Vec<TypeSet> = results.iter().flat_map(|r| r.1.1.iter().copied()).collect();
        delta_aucs(&plan.options.response_types, &scores, &lab)?
    } else {
        Vec::new()
    };
    let auc_of = |t: Option<EventType>| aucs.iter().find(|a| a.event_type == t).map(|a| a.auc.clone());
    // The sessions' common rate (the timing scan's unit).
    let fps = headers.first().map(|h| h.fps()).filter(|&f| headers.iter().all(|h| h.fps() == f));
    let all: Vec<&ProbeResult> = results.iter().map(|r| &r.0).collect();
    let overall = aggregate(&all, auc_of(None), fps);
    let mut by_response = Vec::new();
    let mut by_cause = Vec::new();
    for &ty in &plan.options.response_types {
        let these: Vec<&ProbeResult> = all.iter().copied().filter(|r| r.response_type == ty).collect();
        if these.is_empty() {
            continue;
        }
        by_response.push(TypedScores {
            response_type: ty,
            cause_type: None,
            scores: aggregate(&these, auc_of(Some(ty)), fps),
        });
        let mut causes: Vec<Option<EventType>> = these.iter().map(|r| r.cause_type).collect();
        causes.sort();
        causes.dedup();
        for c in causes {
            let sub: Vec<&ProbeResult> = these.iter().copied().filter(|r| r.cause_type == c).collect();
            by_cause.push(TypedScores { response_type: ty, cause_type: c, scores: aggregate(&sub, None, fps) });
        }
    }
    // Sanity: every delta frame was labelled.
    if results.iter().any(|r| r.1.0.len() != r.1.1.len()) {
        return Err(EvalError::Mismatch("internal: delta frames and labels differ in number".into()));
    }
    Ok(ReactionReport {
        forecaster: forecaster.info(),
        options: plan.options.clone(),
        overall,
        by_response,
        by_cause,
        probes: all.into_iter().cloned().collect(),
        skipped: plan.skipped.clone(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forecaster::{HoldLastPose, ModelForecaster, Recording};
    use crate::session::testutil::{nod_profile, nod_session};
    use dram_data::quat::{Axis, Quat};
    use dram_model::{Forecast, Kind, Model, ModelConfig, ModelError, Preset, Variant};

    const FPS: f64 = 30.0;
    const LAG: f64 = 0.3;
    const DUR: f64 = 0.6;
    const AMP: f64 = 0.3;

    /// Nods `LAG` s after every spike of the interlocutor's audio it has
    /// seen, on top of the last seed pose: the ideal reactive avatar of the
    /// hand sessions.
    struct Reactive;

    impl Forecaster for Reactive {
        fn info(&self) -> ForecasterInfo {
            ForecasterInfo {
                name: "reactive".into(),
                kind: None,
                variant: None,
                fps: None,
                renormalize_feedback: None,
                output_fps: None,
            }
        }

        fn forecast(&self, s: &SessionStreams<'_>, mode: ForecastMode) -> Result<Forecast, ModelError> {
            let ForecastMode::Autoregressive { seed_frames } = mode else {
                return Err(ModelError::Incompatible("autoregressive only".into()));
            };
            let n = s.frames;
            let mut pose = s.avatar_pose.to_vec();
            let held = s.avatar_pose[(seed_frames - 1) * 48..seed_frames * 48].to_vec();
            for t in seed_frames..n {
                // Inputs up to row t - 1 are visible.
                let spikes: Vec<usize> = (0..t).filter(|&r| s.human_audio[2 * r] > 0.5).collect();
                let pitch: f64 = spikes.iter().map(|&r| nod_profile((t - r) as f64 / FPS - LAG, DUR, AMP)).sum::<f64>();
                let row = &mut pose[t * 48..(t + 1) * 48];
                row.copy_from_slice(&held);
                if pitch != 0.0 {
                    row[12..16].copy_from_slice(&Quat::about(Axis::X, pitch).to_f32());
                }
            }
            Ok(Forecast { pose, delta: None, first_forecast: seed_frames, networks: None })
        }
    }

    fn hand_sessions() -> Vec<dram_data::session::FeatureSession> {
        vec![
            nod_session(30.0, FPS, &[5.0, 12.0, 20.0], LAG, DUR, AMP, "a"),
            nod_session(30.0, FPS, &[6.0, 15.0, 24.0], LAG, DUR, AMP, "b"),
        ]
    }

    fn refs(v: &[dram_data::session::FeatureSession]) -> Vec<SessionRef<'_>> {
        v.iter().zip(["a", "b"]).map(|(s, n)| SessionRef::new(n, s)).collect()
    }

    #[test]
    fn plan_places_probes_controls_and_swaps() {
        let data = hand_sessions();
        let ss = refs(&data);
        let plan = plan_probes(&ss, &ReactionOptions::default()).unwrap();
        assert_eq!(plan.probes.len(), 6);
        assert!(plan.skipped.is_empty());
        let p0 = &plan.probes[0];
        // Cause 5 s -> frame 150; nod [5.3, 5.9] s -> frames 159..=177; tail 9 frames.
        assert_eq!((p0.cause_frame, p0.window_end, p0.free_start, p0.clip_start), (150, 187, 135, 45));
        assert_eq!(p0.cause_type, Some(EventType::PhraseFinalAccent));
        assert_eq!(p0.joints, vec![2, 3]);
        for pr in &plan.probes {
            let c = pr.control.as_ref().unwrap();
            let cs = &ss[c.session];
            let len = pr.window_end - pr.cause_frame;
            // No cause within a window length of the control, no nod overlapping it.
            for ev in &cs.data.events.as_ref().unwrap().events {
                let f = (ev.time * FPS).round() as usize;
                if ev.person == Role::Interlocutor {
                    assert!(f + len <= c.frame || f >= c.frame + len, "cause {f} vs control {}", c.frame);
                } else {
                    let e = (ev.end.unwrap() * FPS + 1e-6).floor() as usize + 1;
                    assert!(e <= c.frame - 15 || f >= c.frame + len, "nod {f}..{e} vs control {}", c.frame);
                }
            }
            let sw = pr.swap.as_ref().unwrap();
            assert_ne!(sw.donor_session, pr.session);
            assert_eq!(sw.new_cause_frame, pr.window_end + 8);
            assert_eq!((sw.donor_cause_frame as i64 - sw.offset) as usize, sw.new_cause_frame);
        }
        // Deterministic.
        assert_eq!(plan, plan_probes(&ss, &ReactionOptions::default()).unwrap());
        let other = plan_probes(&ss, &ReactionOptions { control_seed: 9, ..ReactionOptions::default() }).unwrap();
        assert_ne!(
            plan.probes.iter().map(|p| p.control.as_ref().unwrap().frame).collect::<Vec<_>>(),
            other.probes.iter().map(|p| p.control.as_ref().unwrap().frame).collect::<Vec<_>>()
        );
    }

    #[test]
    fn recording_scores_one_and_a_still_pose_zero() {
        let data = hand_sessions();
        let ss = refs(&data);
        let plan = plan_probes(&ss, &ReactionOptions::default()).unwrap();
        let rec = reaction_score(&Recording, &ss, &plan).unwrap();
        assert_eq!(rec.overall.probes, 6);
        assert_eq!(rec.overall.react_cause, Some(1.0));
        assert_eq!(rec.overall.react_control, Some(0.0));
        assert_eq!(rec.overall.react, Some(1.0));
        // The recording does not read the interlocutor: no swap difference.
        assert_eq!(rec.overall.swap, Some(0.0));
        let still = reaction_score(&HoldLastPose, &ss, &plan).unwrap();
        assert_eq!(still.overall.react, Some(0.0));
        assert_eq!(still.overall.react_cause, Some(0.0));
        assert_eq!(still.overall.swap, Some(0.0));
        assert!(still.overall.auc.is_none());
        assert_eq!(rec.by_response.len(), 1);
        assert_eq!(rec.by_cause[0].cause_type, Some(EventType::PhraseFinalAccent));
    }

    #[test]
    fn a_reactive_forecaster_follows_the_swap() {
        let data = hand_sessions();
        let ss = refs(&data);
        let plan = plan_probes(&ss, &ReactionOptions::default()).unwrap();
        let r = reaction_score(&Reactive, &ss, &plan).unwrap();
        let o = &r.overall;
        assert!((o.react_cause.unwrap() - 1.0).abs() < 1e-6, "{o:?}");
        assert!((o.react.unwrap() - 1.0).abs() < 1e-6, "{o:?}");
        assert_eq!(o.with_swap, 6);
        assert!((o.swap.unwrap() - 1.0).abs() < 1e-6, "{o:?}");
        for pr in &r.probes {
            assert!((pr.swap_lost.unwrap() - 1.0).abs() < 1e-6 && (pr.swap_gained.unwrap() - 1.0).abs() < 1e-6);
        }
        // Half the amplitude, right timing: REACT and swap of one half.
        struct Half;
        impl Forecaster for Half {
            fn info(&self) -> ForecasterInfo {
                Reactive.info()
            }
            fn forecast(&self, s: &SessionStreams<'_>, mode: ForecastMode) -> Result<Forecast, ModelError> {
                let mut f = Reactive.forecast(s, mode)?;
                for row in f.pose.chunks_exact_mut(48).skip(f.first_forecast) {
                    let q = Quat::from_f32(&[row[12], row[13], row[14], row[15]]);
                    let v = q.to_rotvec();
                    row[12..16].copy_from_slice(&Quat::from_rotvec([0.5 * v[0], 0.5 * v[1], 0.5 * v[2]]).to_f32());
                }
                Ok(f)
            }
        }
        let h = reaction_score(&Half, &ss, &plan).unwrap();
        assert!((h.overall.react.unwrap() - 0.5).abs() < 1e-3, "{:?}", h.overall);
        assert!((h.overall.swap.unwrap() - 0.5).abs() < 1e-3, "{:?}", h.overall);
    }

    #[test]
    fn a_diverged_forecast_is_an_error_not_a_still_pose() {
        // NaN poses from the free run on (they read as the identity, so as
        // no motion: REACT 0 like a still pose), or a NaN delta.
        struct Diverged(bool);
        impl Forecaster for Diverged {
            fn info(&self) -> ForecasterInfo {
                Reactive.info()
            }
            fn forecast(&self, s: &SessionStreams<'_>, mode: ForecastMode) -> Result<Forecast, ModelError> {
                let mut f = Reactive.forecast(s, mode)?;
                let from = f.first_forecast * 48;
                if self.0 {
                    f.pose[from..].fill(f32::NAN);
                } else {
                    let mut d = vec![0.1f32; f.pose.len()];
                    d[from + 5] = f32::NAN;
                    f.delta = Some(d);
                }
                Ok(f)
            }
        }
        let data = hand_sessions();
        let ss = refs(&data);
        let plan = plan_probes(&ss, &ReactionOptions::default()).unwrap();
        let e = reaction_score(&Diverged(true), &ss, &plan).unwrap_err().to_string();
        assert!(e.contains("probe forecast") && e.contains("non-finite") && e.contains("session"), "{e}");
        let e = reaction_score(&Diverged(false), &ss, &plan).unwrap_err().to_string();
        assert!(e.contains("probe forecast delta") && e.contains("non-finite"), "{e}");
    }

    /// Adds `e` to the events of `s`, in time order.
    fn add_event(s: &mut dram_data::session::FeatureSession, e: dram_data::events::Event) {
        let ev = &mut s.events.as_mut().unwrap().events;
        ev.push(e);
        ev.sort_by(|a, b| a.time.total_cmp(&b.time));
    }

    fn phrase(person: Role, from: f64, to: f64) -> dram_data::events::Event {
        use crate::session::testutil::event;
        event(person, EventType::Phrase, dram_data::events::Cause::Own, from, Some(to), None, &[])
    }

    #[test]
    fn shifted_motion_pads_frames_before_the_sequence() {
        // Head (joint 3) pitch 0, 0.1, 0.2 rad over three frames.
        let mut poses = Vec::new();
        for k in 0..3 {
            let mut row = [0.0f32; 48];
            for j in 0..12 {
                row[4 * j] = 1.0;
            }
            row[12..16].copy_from_slice(&Quat::about(Axis::X, 0.1 * k as f64).to_f32());
            poses.extend_from_slice(&row);
        }
        let m = shifted_motion(&poses, 48, 0, -2, 2, &[3]);
        assert_eq!(m.len(), 4 * 3);
        assert!(m[..6].iter().all(|&v| v == 0.0), "{m:?}");
        assert_eq!(&m[6..], &joint_motion(&poses, 48, 0, 0, 2, &[3])[..]);
        assert!((m[9] - 0.1).abs() < 1e-6, "{m:?}");
        // Wholly before the sequence: all padding.
        assert_eq!(shifted_motion(&poses, 48, 0, -3, -1, &[3]), vec![0.0; 6]);
    }

    #[test]
    fn swapped_in_causes_find_the_avatar_as_the_donor_found_it() {
        // Probe 0: cause frame 150, window end 187, so the swapped-in cause
        // goes to frame 195 unless it must wait; b's nods (causes at frames
        // 180, 450, 720) were all made with b's avatar silent.
        let opts = ReactionOptions::default();
        let swap0 = |data: &[dram_data::session::FeatureSession], opts: &ReactionOptions| {
            let plan = plan_probes(&refs(data), opts).unwrap();
            plan.probes[0].swap.as_ref().map(|sw| (sw.new_cause_frame, sw.donor_cause_frame))
        };
        assert_eq!(swap0(&hand_sessions(), &opts), Some((195, 180)));
        // a's avatar speaks over frames 192..241: the cause waits for the
        // first 0.1 s step where it is silent (243). Donor 180 would then
        // start before its session; the next one is 450.
        let mut data = hand_sessions();
        add_event(&mut data[0], phrase(Role::MainAgent, 6.4, 8.0));
        assert_eq!(swap0(&data, &opts), Some((243, 450)));
        // Without waiting, no donor fits.
        assert_eq!(swap0(&data, &ReactionOptions { swap_wait_s: 0.0, ..opts.clone() }), None);
        // A cause of b's interlocutor between the probe's window and the
        // donor's cause (frame 420, no response) rules donor 450 out.
        let mut quiet = data.clone();
        add_event(
            &mut quiet[1],
            crate::session::testutil::event(
                Role::Interlocutor,
                EventType::PhraseFinalAccent,
                dram_data::events::Cause::Own,
                14.0,
                None,
                None,
                &[],
            ),
        );
        assert_eq!(swap0(&quiet, &opts), Some((243, 720)));
        // A donor made while b's avatar spoke fits where a's avatar speaks.
        add_event(&mut data[1], phrase(Role::MainAgent, 5.9, 6.2));
        assert_eq!(swap0(&data, &opts), Some((195, 180)));
        // Every swap keeps the rules, and the ideal reactive avatar still
        // scores 1 on the moved causes.
        let ss = refs(&quiet);
        let plan = plan_probes(&ss, &opts).unwrap();
        let speaks = |s: &SessionRef<'_>, f: usize| {
            s.data.events.as_ref().unwrap().events.iter().any(|e| {
                e.person == Role::MainAgent
                    && e.kind == EventType::Phrase
                    && (e.time * FPS).ceil() as usize <= f
                    && f <= (e.end.unwrap() * FPS).floor() as usize
            })
        };
        for pr in &plan.probes {
            let sw = pr.swap.as_ref().unwrap();
            assert_eq!(
                speaks(&ss[pr.session], sw.new_cause_frame),
                speaks(&ss[sw.donor_session], sw.donor_cause_frame)
            );
            assert!(sw.new_cause_frame >= pr.window_end + 8 && (sw.new_cause_frame - pr.window_end - 8) % 3 == 0);
            let from = pr.cause_frame as i64 - (pr.window_end - pr.cause_frame) as i64 + sw.offset;
            for e in &ss[sw.donor_session].data.events.as_ref().unwrap().events {
                let f = (e.time * FPS).round() as i64;
                if e.person == Role::Interlocutor {
                    assert!(f < from || f >= sw.donor_cause_frame as i64, "cause {f} in the donor's quiet stretch");
                }
            }
        }
        let r = reaction_score(&Reactive, &ss, &plan).unwrap();
        assert_eq!(r.overall.with_swap, 6);
        assert!((r.overall.swap.unwrap() - 1.0).abs() < 1e-6, "{:?}", r.overall);
        // The two halves: a forecaster deaf to the interlocutor after the
        // first second of free running reacts to the probe's cause (half a
        // second in) and not to the swapped-in one.
        struct Early;
        impl Forecaster for Early {
            fn info(&self) -> ForecasterInfo {
                Reactive.info()
            }
            fn forecast(&self, s: &SessionStreams<'_>, mode: ForecastMode) -> Result<Forecast, ModelError> {
                let ForecastMode::Autoregressive { seed_frames } = mode else {
                    return Err(ModelError::Incompatible("autoregressive only".into()));
                };
                let mut human_audio = s.human_audio.to_vec();
                let cut = ((seed_frames + 30) * 2).min(human_audio.len());
                human_audio[cut..].fill(0.0);
                Reactive.forecast(&SessionStreams { human_audio: &human_audio, ..*s }, mode)
            }
        }
        // On time, the timing scan peaks at 0 with the whole response.
        let t = r.overall.timing.as_ref().unwrap();
        assert_eq!((t.shifts_s.len(), t.best_shift_s), (13, 0.0));
        assert!((t.best - 1.0).abs() < 1e-6 && t.swap_lost[5] < 0.99 && t.swap_lost[7] < 0.99, "{t:?}");
        // Two frames late: it peaks at +2 frames, with the whole response.
        struct Late;
        impl Forecaster for Late {
            fn info(&self) -> ForecasterInfo {
                Reactive.info()
            }
            fn forecast(&self, s: &SessionStreams<'_>, mode: ForecastMode) -> Result<Forecast, ModelError> {
                let mut f = Reactive.forecast(s, mode)?;
                let n = f.pose.len();
                f.pose.copy_within(f.first_forecast * 48..n - 2 * 48, (f.first_forecast + 2) * 48);
                Ok(f)
            }
        }
        let late = reaction_score(&Late, &ss, &plan).unwrap().overall;
        let t = late.timing.as_ref().unwrap();
        assert!((t.best_shift_s - 2.0 / FPS).abs() < 1e-12 && (t.best - 1.0).abs() < 1e-6, "{t:?}");
        assert!(late.swap_lost.unwrap() < 0.99, "{late:?}");
        let e = reaction_score(&Early, &ss, &plan).unwrap().overall;
        assert!((e.swap_lost.unwrap() - 1.0).abs() < 1e-6 && e.swap_gained.unwrap().abs() < 1e-6, "{e:?}");
        assert!((e.swap.unwrap() - 0.5).abs() < 1e-6, "{e:?}");
    }

    #[test]
    fn lag_averaged_responses_match_by_the_spread_of_the_lags() {
        let lag_averaged = |data: &[dram_data::session::FeatureSession]| {
            let ss = refs(data);
            let plan = plan_probes(&ss, &ReactionOptions::default()).unwrap();
            assert!(plan.probes.iter().all(|p| p.swap.is_some() && p.control.is_some() && p.onset_frame.is_some()));
            let r = reaction_score(&Recording, &ss, &plan).unwrap();
            // Data only: a still forecaster gets the same.
            let still = reaction_score(&HoldLastPose, &ss, &plan).unwrap();
            assert_eq!(still.overall.lag_averaged, r.overall.lag_averaged);
            assert_eq!(still.overall.lag_averaged_swap, r.overall.lag_averaged_swap);
            r
        };
        // One lag: the averaged response is the response.
        let o = lag_averaged(&hand_sessions()).overall;
        assert!((o.lag_averaged.unwrap() - 1.0).abs() < 1e-9, "{o:?}");
        assert!((o.lag_averaged_swap.unwrap() - 1.0).abs() < 1e-9, "{o:?}");
        // Nods in opposite directions, one lag: still 1 (the shape is the
        // probe's own; only the lag is averaged).
        let data = vec![
            nod_session(30.0, FPS, &[5.0, 12.0, 20.0], LAG, DUR, AMP, "a"),
            nod_session(30.0, FPS, &[6.0, 15.0, 24.0], LAG, DUR, -AMP, "b"),
        ];
        let o = lag_averaged(&data).overall;
        assert!((o.lag_averaged.unwrap() - 1.0).abs() < 1e-9, "{o:?}");
        // Session a nods 0.3 s after its causes, b 1.3 s after: 30 frames
        // apart, longer than a nod (18 frames). Of the five other lags, two
        // equal a probe's own and three are 30 frames off, where the moved
        // nod misses the nod (and a's 37-frame windows): 2/5 for every probe
        // and every donor.
        let data = vec![
            nod_session(30.0, FPS, &[5.0, 12.0, 20.0], LAG, DUR, AMP, "a"),
            nod_session(30.0, FPS, &[6.0, 15.0, 24.0], LAG + 1.0, DUR, AMP, "b"),
        ];
        let r = lag_averaged(&data);
        for pr in &r.probes {
            assert!((pr.lag_averaged.unwrap() - 0.4).abs() < 1e-9, "{pr:?}");
            assert!((pr.lag_averaged_gained.unwrap() - 0.4).abs() < 1e-9, "{pr:?}");
        }
        let o = &r.overall;
        assert!((o.lag_averaged.unwrap() - 0.4).abs() < 1e-9, "{o:?}");
        assert!((o.lag_averaged_swap.unwrap() - 0.4).abs() < 1e-9, "{o:?}");
        assert_eq!(r.response(EventType::Nod).unwrap().lag_averaged, o.lag_averaged);
        // The recorded motion itself is unchanged by the average.
        assert_eq!(o.react_cause, Some(1.0));
    }

    #[test]
    fn mean_responses_average_the_shapes_and_the_lags() {
        let score = |data: &[dram_data::session::FeatureSession]| {
            let ss = refs(data);
            let plan = plan_probes(&ss, &ReactionOptions::default()).unwrap();
            assert_eq!(plan.probes.len(), 6);
            let r = reaction_score(&Recording, &ss, &plan).unwrap();
            let still = reaction_score(&HoldLastPose, &ss, &plan).unwrap();
            assert_eq!(still.overall.mean_response, r.overall.mean_response);
            assert_eq!(still.overall.mean_response_swap, r.overall.mean_response_swap);
            r
        };
        let close = |v: Option<f64>, want: f64, what: &str| {
            assert!((v.unwrap() - want).abs() < 1e-6, "{what}: {v:?}, expected {want}");
        };
        // Six equal nods: the mean is the nod.
        let o = score(&hand_sessions()).overall;
        close(o.mean_response, 1.0, "equal nods");
        close(o.mean_response_swap, 1.0, "equal nods, swap");
        // Opposite directions (the lag-averaged response scores 1 here): of
        // the five other nods two go the probe's way and three the other,
        // so the mean is -1/5 of the probe's nod.
        let data = vec![
            nod_session(30.0, FPS, &[5.0, 12.0, 20.0], LAG, DUR, AMP, "a"),
            nod_session(30.0, FPS, &[6.0, 15.0, 24.0], LAG, DUR, -AMP, "b"),
        ];
        let r = score(&data);
        for pr in &r.probes {
            close(pr.mean_response, -0.2, "opposite nods");
            close(pr.mean_response_gained, -0.2, "opposite nods, donor");
        }
        close(r.overall.mean_response, -0.2, "opposite nods overall");
        close(r.response(EventType::Nod).unwrap().mean_response, -0.2, "opposite nods, per type");
        // b's nods 1 s later than a's: each probe matches the two other
        // nods of its session and not the three of the other (a's nod is
        // over, back at rest, before b's starts), 2/5.
        let data = vec![
            nod_session(30.0, FPS, &[5.0, 12.0, 20.0], LAG, DUR, AMP, "a"),
            nod_session(30.0, FPS, &[6.0, 15.0, 24.0], LAG + 1.0, DUR, AMP, "b"),
        ];
        let r = score(&data);
        for pr in &r.probes {
            close(pr.mean_response, 0.4, "late nods");
        }
        close(r.overall.mean_response_swap, 0.4, "late nods, swap");
    }

    #[test]
    fn a_model_that_ignores_the_interlocutor_has_swap_zero() {
        let data = hand_sessions();
        let ss = refs(&data);
        let plan = plan_probes(&ss, &ReactionOptions::default()).unwrap();
        let joints: Vec<String> = dram_data::skeleton::MODEL_JOINTS.iter().map(|s| s.to_string()).collect();
        for variant in [Variant::Tcn, Variant::Lstm] {
            let mk =
                |kind| Model::init(ModelConfig::new(kind, variant, Preset::Tiny, 2, joints.clone(), FPS).unwrap(), 5);
            let mono = mk(Kind::AvatarMonadic).unwrap();
            let r = reaction_score(&ModelForecaster::new(&mono, true), &ss, &plan).unwrap();
            assert_eq!(r.overall.swap, Some(0.0), "{variant}");
            assert!(r.probes.iter().all(|p| p.swap_lost == Some(0.0) && p.swap_gained == Some(0.0)));
            let dram = mk(Kind::Dram).unwrap();
            let r = reaction_score(&ModelForecaster::new(&dram, true), &ss, &plan).unwrap();
            // The hand sessions' interlocutor is a one-frame audio spike 9
            // frames before the template starts: beyond the tiny TCN's
            // receptive field (7 frames), so only the LSTM's state carries
            // it into the window (the end-to-end test checks TCNs on
            // continuously varying interlocutors).
            if variant == Variant::Lstm {
                assert!(r.overall.swap.unwrap() != 0.0, "{variant}: DRAM reads the interlocutor");
            }
            let auc = r.overall.auc.clone().unwrap();
            assert!(auc.positives > 0 && auc.negatives > auc.positives);
            assert!(auc.auc.is_some_and(|a| (0.0..=1.0).contains(&a)));
            assert_eq!(r.by_response[0].scores.auc.as_ref().unwrap().positives, auc.positives);
        }
    }

    #[test]
    fn skipped_responses_and_mismatched_plans() {
        // A cause at 1 s leaves no room for the 3.5 s seed and lead.
        let data = [nod_session(12.0, FPS, &[1.0, 6.0], LAG, DUR, AMP, "a")];
        let ss = vec![SessionRef::new("a", &data[0])];
        let plan = plan_probes(&ss, &ReactionOptions::default()).unwrap();
        assert_eq!(plan.probes.len(), 1);
        assert_eq!(plan.skipped.len(), 1);
        assert!(plan.skipped[0].reason.contains("seed"), "{}", plan.skipped[0].reason);
        // One session: no donor for a swap.
        assert!(plan.probes[0].swap.is_none());
        let r = reaction_score(&Recording, &ss, &plan).unwrap();
        assert_eq!((r.overall.with_swap, r.overall.swap), (0, None));
        let other = hand_sessions();
        let e = reaction_score(&Recording, &refs(&other), &plan).unwrap_err().to_string();
        assert!(e.contains("probe plan"), "{e}");
        // A plan edited out of shape is refused, not a panic.
        let mut broken = plan.clone();
        broken.probes[0].clip_end = 10_000;
        let e = reaction_score(&Recording, &ss, &broken).unwrap_err().to_string();
        assert!(e.contains("probe 0"), "{e}");
        let mut broken = plan.clone();
        broken.probes[0].joints.push(40);
        assert!(reaction_score(&Recording, &ss, &broken).is_err());
        assert!(plan_probes(&ss, &ReactionOptions { lead_s: -1.0, ..ReactionOptions::default() }).is_err());
    }

    #[test]
    fn durations_too_long_for_any_session_skip_or_clamp_instead_of_wrapping() {
        // A finite but huge duration saturates to usize::MAX frames; added
        // to another frame count it wrapped (release) or overflowed (debug):
        // seed + lead wrapped to 14, so every probe was kept with a clip
        // starting after its own free run.
        let data = hand_sessions();
        let ss = refs(&data);
        for opts in [
            ReactionOptions { seed_s: 1e300, ..ReactionOptions::default() },
            ReactionOptions { lead_s: 1e300, ..ReactionOptions::default() },
        ] {
            let plan = plan_probes(&ss, &opts).unwrap();
            assert!(plan.probes.is_empty(), "{:?}", plan.probes.first());
            assert_eq!(plan.skipped.len(), 6);
            assert!(plan.skipped.iter().all(|s| s.reason.contains("leaves no room")), "{:?}", plan.skipped);
        }
        // A tail past the session's end clamps the windows to it; a gap or
        // wait past it leaves no room for a swap.
        let plan = plan_probes(&ss, &ReactionOptions { tail_s: 1e300, ..ReactionOptions::default() }).unwrap();
        assert!(!plan.probes.is_empty());
        for pr in &plan.probes {
            assert_eq!(pr.window_end, ss[pr.session].frames());
            assert!(pr.clip_start < pr.free_start && pr.free_start <= pr.cause_frame);
        }
        for opts in [
            ReactionOptions { gap_s: 1e300, ..ReactionOptions::default() },
            ReactionOptions { swap_wait_s: 1e300, gap_s: 1e300, ..ReactionOptions::default() },
        ] {
            let plan = plan_probes(&ss, &opts).unwrap();
            assert_eq!(plan.probes.len(), 6);
            assert!(plan.probes.iter().all(|p| p.swap.is_none()));
            reaction_score(&crate::forecaster::Recording, &ss, &plan).unwrap();
        }
    }

    #[test]
    fn sessions_with_other_joints_are_refused_by_name() {
        // Probes, controls and swap donors name joints by position; a session
        // listing other joints (or the same in another order) was planned
        // and scored silently with its positions meaning other joints.
        let data = hand_sessions();
        let plan = plan_probes(&refs(&data), &ReactionOptions::default()).unwrap();
        let j = data[0].meta.joints.clone();
        let mut reordered = hand_sessions();
        reordered[1].meta.joints.swap(0, 1);
        let e = plan_probes(&refs(&reordered), &ReactionOptions::default()).unwrap_err();
        assert!(
            matches!(&e, EvalError::Session { session, field, .. } if session == "b" && field == "meta.json: joints"),
            "{e:?}"
        );
        let e = e.to_string();
        assert!(e.contains(&format!("another order (joint 0 is `{}`, in `a` `{}`)", j[1], j[0])), "{e}");
        // The same sessions against a plan made for the consistent ones.
        let e = reaction_score(&Recording, &refs(&reordered), &plan).unwrap_err().to_string();
        assert!(e.starts_with("session `b`: meta.json: joints:"), "{e}");
        let mut renamed = hand_sessions();
        renamed[1].meta.joints[11] = "tail".into();
        let e = plan_probes(&refs(&renamed), &ReactionOptions::default()).unwrap_err().to_string();
        assert!(e.starts_with("session `b`: meta.json: joints:"), "{e}");
        assert!(e.contains(&format!("`tail` not in `a`; `{}` of `a` missing", j[11])), "{e}");
    }
}
