//! Event-locked responses: how far the forecast moves the point an avatar's
//! event moves, at fixed times after the event's onset, next to how far the
//! recording moves it. It shows whether a model carries a reaction out and
//! whether it keeps it: a posture shift the forecast makes in its window and
//! gives back two seconds later scores close inside the window and not
//! after it.
//!
//! For each event of the avatar (`main-agent`) whose type is one of the
//! evaluation's reaction types, of either cause:
//! - its **point** is the reported point (see [`dram_data::fk`]) of the
//!   deepest of the event's joints in the skeleton (the head's tip, for the
//!   synthetic posture shifts and nods);
//! - its **direction** `u` is the unit vector of the recording's
//!   displacement of the point from `BASE_S` seconds before the onset to
//!   the frame of the event (`onset..=end`) where that displacement is
//!   largest;
//! - at each lag `l` of [`LOCKED_LAGS_S`], the recording's and the
//!   forecast's displacement from the base frame, projected on `u`:
//!   `u . (p(onset + l) - p(onset - BASE_S))`, in cm.
//!
//! Events whose base frame comes before the first forecast frame, whose
//! joints the skeleton lacks, or whose recording does not move the point
//! are left out; a lag past the session's end leaves the event out of that
//! lag only. The curves are means over the events of one type and cause,
//! pooled over sessions (each lag counts its own events).
//!
//! Uses the data crate's skeleton, FK and events; nothing of the model.

use serde::{Deserialize, Serialize};

use dram_data::events::{Cause, Event, EventType, Role};
use dram_data::fk::positions;
use dram_data::skeleton::Skeleton;

use crate::error::EvalError;

/// The times after an event's onset at which the displacement is read,
/// seconds.
pub const LOCKED_LAGS_S: [f64; 11] = [-0.5, 0.0, 0.25, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0];
/// The base frame's time before the onset, seconds.
pub const BASE_S: f64 = 0.5;

/// The mean event-locked displacement of one event type and cause.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LockedCurve {
    /// The avatar's event type.
    pub event_type: EventType,
    /// Its cause (own, or the interlocutor).
    pub cause: Cause,
    /// The joint whose reported point is measured (the first event's).
    pub point: String,
    /// The lags with at least one event, seconds after the onset.
    pub lags_s: Vec<f64>,
    /// The recording's mean displacement along `u` at each lag, cm.
    pub recording_cm: Vec<f64>,
    /// The forecast's mean displacement along `u` at each lag, cm.
    pub forecast_cm: Vec<f64>,
    /// Events counted at each lag.
    pub events: Vec<usize>,
}

impl LockedCurve {
    /// The recording's and the forecast's displacement at lag `l` seconds
    /// (one of [`LOCKED_LAGS_S`] with events), if present.
    pub fn at(&self, l: f64) -> Option<(f64, f64)> {
        let i = self.lags_s.iter().position(|&x| (x - l).abs() < 1e-9)?;
        Some((self.recording_cm[i], self.forecast_cm[i]))
    }
}

/// Sums of one type and cause, per lag of [`LOCKED_LAGS_S`].
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct LockedSums {
    event_type: EventType,
    cause: Cause,
    point: String,
    recording: [f64; LOCKED_LAGS_S.len()],
    forecast: [f64; LOCKED_LAGS_S.len()],
    events: [usize; LOCKED_LAGS_S.len()],
}

/// The displacement curves of one event on one point's track: `rec` and
/// `fc` are the recording's and the forecast's points of session frames
/// `first..first + rec.len()`; `onset` and `end` are frames. Returns, per
/// lag of [`LOCKED_LAGS_S`], `(recording, forecast)` along `u`, or `None`
/// for a lag outside the track; `None` as a whole when the base frame is
/// outside the track or the recording does not move the point.
pub(crate) fn event_curve(
    rec: &[[f64; 3]],
    fc: &[[f64; 3]],
    first: usize,
    fps: f64,
    onset: usize,
    end: usize,
) -> Option<Vec<Option<(f64, f64)>>> {
    let n = rec.len().min(fc.len());
    let base = onset.checked_sub((BASE_S * fps).round() as usize)?;
    let local = |f: usize| f.checked_sub(first).filter(|&k| k < n);
    let b = local(base)?;
    let disp = |track: &[[f64; 3]], k: usize| -> [f64; 3] {
        [track[k][0] - track[b][0], track[k][1] - track[b][1], track[k][2] - track[b][2]]
    };
    let norm = |v: [f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    let mut best = [0.0; 3];
    for f in onset..=end.max(onset) {
        let Some(k) = local(f) else { break };
        let d = disp(rec, k);
        if norm(d) > norm(best) {
            best = d;
        }
    }
    let len = norm(best);
    if len < 1e-9 {
        return None;
    }
    let u = [best[0] / len, best[1] / len, best[2] / len];
    let along = |v: [f64; 3]| u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
    Some(
        LOCKED_LAGS_S
            .iter()
            .map(|&l| {
                let f = onset as f64 + (l * fps).round();
                if f < 0.0 {
                    return None;
                }
                local(f as usize).map(|k| (along(disp(rec, k)), along(disp(fc, k))))
            })
            .collect(),
    )
}

/// One joint's reported points, one per frame.
type Track = Vec<[f64; 3]>;

/// Joint `j`'s track out of `[frames, J]` points.
fn joint_track(points: &[[f64; 3]], joints: usize, j: usize) -> Track {
    points.iter().skip(j).step_by(joints).copied().collect()
}

/// The deepest of `joints` in `skel` (most ancestors), if any is in it.
fn deepest(skel: &Skeleton, joints: &[String]) -> Option<usize> {
    let depth = |mut j: usize| {
        let mut d = 0;
        while let Some(Some(p)) = skel.parents.get(j) {
            if *p >= j {
                break;
            }
            j = *p;
            d += 1;
        }
        d
    };
    joints.iter().filter_map(|n| skel.index_of(n)).max_by_key(|&j| (depth(j), j))
}

/// The sums of one session: `pred` and `truth` are its forecast and recorded
/// frames `first..` (`[n, 4J]`), `events` its events (all persons; the
/// avatar's of `types` are used). `session` names errors.
#[allow(clippy::too_many_arguments)]
pub(crate) fn session_sums(
    session: &str,
    skel: &Skeleton,
    pred: &[f32],
    truth: &[f32],
    first: usize,
    fps: f64,
    events: &[Event],
    types: &[EventType],
) -> Result<Vec<LockedSums>, EvalError> {
    let mut out: Vec<LockedSums> = Vec::new();
    // Every joint's recorded and forecast points, computed at the first
    // event that needs them; then (joint, recorded, forecast) tracks.
    let mut points: Option<(Track, Track)> = None;
    let mut tracks: Vec<(usize, Track, Track)> = Vec::new();
    let nj = skel.num_joints();
    let frame = |t: f64| (t * fps).round().max(0.0) as usize;
    for e in events.iter().filter(|e| e.person == Role::MainAgent && types.contains(&e.kind)) {
        let Some(j) = deepest(skel, &e.joints) else { continue };
        let t = match tracks.iter().position(|t| t.0 == j) {
            Some(t) => t,
            None => {
                let (rec, fc) = match &points {
                    Some(p) => p,
                    None => {
                        let err = |e| EvalError::data(session, "event-locked responses", e);
                        points.insert((positions(skel, truth).map_err(err)?, positions(skel, pred).map_err(err)?))
                    }
                };
                tracks.push((j, joint_track(rec, nj, j), joint_track(fc, nj, j)));
                tracks.len() - 1
            }
        };
        let (_, rec, fc) = &tracks[t];
        let Some(curve) = event_curve(rec, fc, first, fps, frame(e.time), frame(e.end.unwrap_or(e.time))) else {
            continue;
        };
        let i = match out.iter().position(|s| s.event_type == e.kind && s.cause == e.cause) {
            Some(i) => i,
            None => {
                out.push(LockedSums {
                    event_type: e.kind,
                    cause: e.cause,
                    point: skel.joints[j].clone(),
                    recording: [0.0; LOCKED_LAGS_S.len()],
                    forecast: [0.0; LOCKED_LAGS_S.len()],
                    events: [0; LOCKED_LAGS_S.len()],
                });
                out.len() - 1
            }
        };
        for (k, v) in curve.iter().enumerate() {
            if let Some((r, f)) = v {
                out[i].recording[k] += r;
                out[i].forecast[k] += f;
                out[i].events[k] += 1;
            }
        }
    }
    Ok(out)
}

/// Pools sessions' sums into curves, ordered by `types` and then own
/// before interlocutor-caused.
pub(crate) fn pool(sessions: &[Vec<LockedSums>], types: &[EventType]) -> Vec<LockedCurve> {
    let mut out = Vec::new();
    for &ty in types {
        for cause in [Cause::Own, Cause::Interlocutor] {
            let of: Vec<&LockedSums> =
                sessions.iter().flatten().filter(|s| s.event_type == ty && s.cause == cause).collect();
            let Some(head) = of.first() else { continue };
            let mut c = LockedCurve {
                event_type: ty,
                cause,
                point: head.point.clone(),
                lags_s: Vec::new(),
                recording_cm: Vec::new(),
                forecast_cm: Vec::new(),
                events: Vec::new(),
            };
            for (k, &l) in LOCKED_LAGS_S.iter().enumerate() {
                let n: usize = of.iter().map(|s| s.events[k]).sum();
                if n == 0 {
                    continue;
                }
                c.lags_s.push(l);
                c.recording_cm.push(of.iter().map(|s| s.recording[k]).sum::<f64>() / n as f64);
                c.forecast_cm.push(of.iter().map(|s| s.forecast[k]).sum::<f64>() / n as f64);
                c.events.push(n);
            }
            if !c.lags_s.is_empty() {
                out.push(c);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A track along x: 0 before frame `at`, then `step` cm.
    fn step_track(n: usize, at: usize, step: f64) -> Vec<[f64; 3]> {
        (0..n).map(|t| [if t >= at { step } else { 0.0 }, 0.0, 0.0]).collect()
    }

    #[test]
    fn a_step_by_hand() {
        // 10 fps, onset at frame 40, the recording steps 4 cm at 42 and
        // holds; one forecast steps 2 cm and gives it back at 50, one moves
        // the other way, one is still.
        let fps = 10.0;
        let rec = step_track(200, 42, 4.0);
        let half: Vec<[f64; 3]> = (0..200).map(|t| [if (42..50).contains(&t) { 2.0 } else { 0.0 }, 0.0, 0.0]).collect();
        let c = event_curve(&rec, &half, 0, fps, 40, 45).unwrap();
        let want_rec = [0.0, 0.0, 4.0, 4.0, 4.0, 4.0, 4.0, 4.0, 4.0, 4.0, 4.0];
        let want_fc = [0.0, 0.0, 2.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        for (k, v) in c.iter().enumerate() {
            assert_eq!(*v, Some((want_rec[k], want_fc[k])), "lag {}", LOCKED_LAGS_S[k]);
        }
        let away: Vec<[f64; 3]> = rec.iter().map(|p| [-p[0], 3.0 * p[0], 0.0]).collect();
        let c = event_curve(&rec, &away, 0, fps, 40, 45).unwrap();
        assert_eq!(c[4], Some((4.0, -4.0)), "only the part along the recording's direction counts");
        // The direction is the recording's, whatever its sign and axis.
        let down: Vec<[f64; 3]> = rec.iter().map(|p| [0.0, 0.0, -p[0]]).collect();
        let c = event_curve(&down, &down, 0, fps, 40, 45).unwrap();
        assert_eq!(c[10], Some((4.0, 4.0)));
        let still = vec![[1.0, 2.0, 3.0]; 200];
        let c = event_curve(&rec, &still, 0, fps, 40, 45).unwrap();
        assert!(c.iter().all(|v| v.unwrap().1 == 0.0));
        // A recording that does not move the point leaves the event out.
        assert_eq!(event_curve(&still, &rec, 0, fps, 40, 45), None);
    }

    #[test]
    fn tracks_that_start_late_or_end_early() {
        let fps = 10.0;
        let rec = step_track(100, 42, 4.0);
        // Track from frame 30: the base (frame 35) is inside, from frame 36 it is not.
        let c = event_curve(&rec[30..], &rec[30..], 30, fps, 40, 45).unwrap();
        assert_eq!(c[4], Some((4.0, 4.0)));
        assert_eq!(event_curve(&rec[36..], &rec[36..], 36, fps, 40, 45), None);
        assert!(event_curve(&rec[33..], &rec[33..], 33, fps, 40, 45).is_some(), "the base is 0.5 s before");
        // The session ends at frame 100: lags 6 s and 8 s (frames 100, 120) are outside.
        let c = event_curve(&rec, &rec, 0, fps, 40, 45).unwrap();
        assert_eq!(c.iter().filter(|v| v.is_none()).count(), 2);
        assert!(c[8].is_some() && c[9].is_none() && c[10].is_none());
        // An onset before the base time.
        assert_eq!(event_curve(&rec, &rec, 0, fps, 3, 5), None);
    }

    #[test]
    fn pooling_counts_each_lag_and_orders_by_type_and_cause() {
        let s = |ty, cause, r: f64, f: f64, n: usize| LockedSums {
            event_type: ty,
            cause,
            point: "head".into(),
            recording: [r * n as f64; LOCKED_LAGS_S.len()],
            forecast: [f * n as f64; LOCKED_LAGS_S.len()],
            events: [n; LOCKED_LAGS_S.len()],
        };
        let mut late = s(EventType::PostureShift, Cause::Own, 2.0, 1.0, 1);
        late.events[10] = 0;
        late.recording[10] = 0.0;
        late.forecast[10] = 0.0;
        let a = vec![s(EventType::PostureShift, Cause::Interlocutor, 8.0, 4.0, 3), late];
        let b = vec![
            s(EventType::PostureShift, Cause::Own, 4.0, 0.0, 3),
            s(EventType::Nod, Cause::Interlocutor, 1.0, 1.0, 2),
        ];
        let c = pool(&[a, b], &[EventType::Nod, EventType::PostureShift]);
        let keys: Vec<(EventType, Cause)> = c.iter().map(|c| (c.event_type, c.cause)).collect();
        assert_eq!(
            keys,
            [
                (EventType::Nod, Cause::Interlocutor),
                (EventType::PostureShift, Cause::Own),
                (EventType::PostureShift, Cause::Interlocutor)
            ]
        );
        let own = &c[1];
        assert_eq!(own.at(1.0), Some(((2.0 + 12.0) / 4.0, 1.0 / 4.0)));
        assert_eq!(own.events[0], 4);
        assert_eq!(own.at(8.0), Some((4.0, 0.0)), "the last lag has only the second session's 3");
        assert_eq!(*own.events.last().unwrap(), 3);
        assert_eq!(c[2].at(3.0), Some((8.0, 4.0)));
        assert_eq!(c[2].at(0.3), None);
    }
}
