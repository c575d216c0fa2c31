//! Forecast evaluation of one forecaster on a set of sessions (`dram eval`):
//! autoregressive (the paper's setting, seeded with `seed_s` seconds of
//! recorded pose) and teacher-forced; per session and pooled: APE per joint,
//! per Table-1 group and overall (cm), the PCK curve, the mean joint-angle
//! error; statistics of `mean(delta)` for DRAM; the ROC AUC of `mean(delta)`
//! for the planted reaction windows; APE inside those windows; and the
//! per-frame errors that paired tests across models need.
//!
//! APE and PCK per session come from `dram_data::metrics::MetricAccumulator`
//! over the forecast frames `first_forecast..T`; pooled values are the
//! frame-weighted means of the sessions' values (which is what one
//! accumulator over all sessions' frames gives: sums of distances and hits
//! over total frames).

use dram_data::events::{Event, EventType};
use dram_data::metrics::{ApeReport, DEFAULT_SIGMAS, MetricAccumulator, PckReport};
use dram_data::skeleton::{Group, Skeleton};
use dram_model::ForecastMode;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::auc::{Auc, roc_auc};
use crate::error::EvalError;
use crate::forecaster::{Forecaster, ForecasterInfo};
use crate::pose::frame_errors;
use crate::session::{ReactionWindow, SessionRef, SessionSource, TypeSet, window_labels};
use crate::stats::{Summary, mean};

/// How the avatar's previous pose reaches the model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EvalMode {
    /// Free running after a seed of recorded frames (the paper's setting).
    Autoregressive,
    /// The recorded previous pose at every step (one-step forecasts).
    TeacherForced,
}

impl EvalMode {
    /// `autoregressive` / `teacher_forced`.
    pub fn name(self) -> &'static str {
        match self {
            EvalMode::Autoregressive => "autoregressive",
            EvalMode::TeacherForced => "teacher_forced",
        }
    }
}

/// Options of [`evaluate`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalOptions {
    /// Seconds of recorded pose before free running (autoregressive);
    /// `max(1, round(seed_s fps))` frames. Default 1.
    pub seed_s: f64,
    /// The modes to evaluate, in report order. Default both, autoregressive first.
    pub modes: Vec<EvalMode>,
    /// PCK thresholds sigma. Default `dram_data::metrics::DEFAULT_SIGMAS`.
    pub sigmas: Vec<f64>,
    /// Avatar event types whose interlocutor-caused instances are the
    /// reaction windows (AUC of `mean(delta)`, APE inside windows). Default
    /// `nod`, `posture_shift`.
    pub reaction_types: Vec<EventType>,
    /// A skeleton for FK instead of each session's `meta.json` skeleton.
    pub skeleton: Option<Skeleton>,
    /// Keep the per-frame errors (needed for paired tests per frame or per
    /// block of another length than `block_s`). Default true.
    pub keep_frames: bool,
    /// Block length of the per-block APE every session keeps, seconds.
    /// Default 5 (the default pairing of [`compare`](mod@crate::compare)).
    pub block_s: f64,
}

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions {
            seed_s: 1.0,
            modes: vec![EvalMode::Autoregressive, EvalMode::TeacherForced],
            sigmas: DEFAULT_SIGMAS.to_vec(),
            reaction_types: vec![EventType::Nod, EventType::PostureShift],
            skeleton: None,
            keep_frames: true,
            block_s: crate::compare::DEFAULT_BLOCK_S,
        }
    }
}

impl EvalOptions {
    fn check(&self) -> Result<(), EvalError> {
        if !(self.seed_s.is_finite() && self.seed_s >= 0.0) {
            return Err(EvalError::options(
                "seed_s",
                format!("{} is not a non-negative number of seconds", self.seed_s),
            ));
        }
        if self.modes.is_empty() {
            return Err(EvalError::options("modes", "is empty; name autoregressive, teacher_forced or both"));
        }
        if !(self.block_s.is_finite() && self.block_s > 0.0) {
            return Err(EvalError::options("block_s", format!("{} is not a positive duration", self.block_s)));
        }
        if let Some(s) = self.sigmas.iter().find(|s| !(s.is_finite() && **s >= 0.0)) {
            return Err(EvalError::options("sigmas", format!("{s} is not a non-negative PCK threshold")));
        }
        Ok(())
    }
}

/// Seed frames for `seed_s` at `fps`: `max(1, round(seed_s fps))`.
pub(crate) fn seed_frames(seed_s: f64, fps: f64) -> usize {
    ((seed_s * fps).round() as usize).max(1)
}

/// A value of one Table-1 group.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupValue {
    /// The group.
    pub group: Group,
    /// The value.
    pub value: f64,
}

/// A value of one joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointValue {
    /// The joint's name.
    pub joint: String,
    /// The value.
    pub value: f64,
}

/// APE (cm) overall, per group and per joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ApeSummary {
    /// Frames compared.
    pub frames: usize,
    /// Mean over all joints (the table's `Avg`).
    pub avg_cm: f64,
    /// Per Table-1 group (mean over the group's joints), in column order.
    pub groups: Vec<GroupValue>,
    /// Per joint, in pose order.
    pub joints: Vec<JointValue>,
    /// Per Table-1 group, the root-mean-square error along each axis of the
    /// skeleton's frame (absent in older reports).
    #[serde(default)]
    pub groups_rms: Vec<GroupAxes>,
    /// Per Table-1 group, the length of each joint's constant offset over
    /// the session (the vector that, taken out of every frame, leaves the
    /// smallest APE; see `dram_data::offset`), averaged over the group's
    /// joints, cm. Pooled over sessions, each session has its own offsets.
    /// Empty in older reports.
    #[serde(default)]
    pub groups_offset: Vec<GroupValue>,
    /// Per Table-1 group, the APE left once each joint's constant offset is
    /// taken out of every frame, cm: the error that moves. Empty in older
    /// reports.
    #[serde(default)]
    pub groups_offset_free: Vec<GroupValue>,
    /// The same over every joint (`None` in older reports).
    #[serde(default)]
    pub avg_offset_free_cm: Option<f64>,
}

/// A group's root-mean-square error along x (sideways, the person's left),
/// y (up) and z (forward), in cm: the root of the mean over the group's
/// joints and the frames of the squared error along that axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GroupAxes {
    /// The group.
    pub group: Group,
    /// `[x, y, z]` in cm.
    pub rms_cm: [f64; 3],
}

impl ApeSummary {
    /// The APE of `group`, if the skeleton has it.
    pub fn group(&self, group: Group) -> Option<f64> {
        self.groups.iter().find(|g| g.group == group).map(|g| g.value)
    }

    /// The per-axis RMS error of `group`, if the report has it.
    pub fn group_rms(&self, group: Group) -> Option<[f64; 3]> {
        self.groups_rms.iter().find(|g| g.group == group).map(|g| g.rms_cm)
    }

    /// The length of `group`'s constant offset, if the report has it.
    pub fn group_offset(&self, group: Group) -> Option<f64> {
        self.groups_offset.iter().find(|g| g.group == group).map(|g| g.value)
    }

    /// The APE of `group` less its constant offset, if the report has it.
    pub fn group_offset_free(&self, group: Group) -> Option<f64> {
        self.groups_offset_free.iter().find(|g| g.group == group).map(|g| g.value)
    }

    fn from_report(r: &ApeReport, joints: &[String]) -> ApeSummary {
        ApeSummary {
            frames: r.frames,
            avg_cm: r.mean,
            groups: r.per_group.iter().map(|&(group, value)| GroupValue { group, value }).collect(),
            joints: joints.iter().zip(&r.per_joint).map(|(j, &v)| JointValue { joint: j.clone(), value: v }).collect(),
            groups_rms: r.per_group_rms.iter().map(|&(group, rms_cm)| GroupAxes { group, rms_cm }).collect(),
            groups_offset: r.per_group_offset.iter().map(|&(group, value)| GroupValue { group, value }).collect(),
            groups_offset_free: r
                .per_group_offset_free
                .iter()
                .map(|&(group, value)| GroupValue { group, value })
                .collect(),
            avg_offset_free_cm: (!r.per_joint_offset.is_empty()).then(|| {
                r.per_joint_offset.iter().map(|o| o.mean_distance).sum::<f64>() / r.per_joint_offset.len() as f64
            }),
        }
    }

    /// The frame-weighted mean of several summaries (groups and joints
    /// matched by name; those missing from some are averaged over the rest).
    pub fn pool(items: &[&ApeSummary]) -> ApeSummary {
        let frames: usize = items.iter().map(|s| s.frames).sum();
        let w = |s: &ApeSummary| s.frames as f64 / frames.max(1) as f64;
        let avg_cm = items.iter().map(|s| w(s) * s.avg_cm).sum();
        // Frame-weighted over the summaries that have the group.
        let pool_groups = |of: fn(&ApeSummary, Group) -> Option<f64>| -> Vec<GroupValue> {
            let mut out = Vec::new();
            for g in Group::ALL {
                let have: Vec<(f64, f64)> =
                    items.iter().filter_map(|s| of(s, g).map(|v| (s.frames as f64, v))).collect();
                let tw: f64 = have.iter().map(|x| x.0).sum();
                if !have.is_empty() && tw > 0.0 {
                    out.push(GroupValue { group: g, value: have.iter().map(|(f, v)| f * v).sum::<f64>() / tw });
                }
            }
            out
        };
        let groups = pool_groups(ApeSummary::group);
        let groups_offset = pool_groups(ApeSummary::group_offset);
        let groups_offset_free = pool_groups(ApeSummary::group_offset_free);
        // Only when every summary has it: a pool of some would not be the
        // same frames as the APE's.
        let avg_offset_free_cm = items
            .iter()
            .map(|s| s.avg_offset_free_cm.map(|v| w(s) * v))
            .sum::<Option<f64>>()
            .filter(|_| !items.is_empty());
        let mut joints: Vec<JointValue> = Vec::new();
        for s in items {
            for j in &s.joints {
                if !joints.iter().any(|x| x.joint == j.joint) {
                    let have: Vec<(f64, f64)> = items
                        .iter()
                        .filter_map(|t| {
                            t.joints.iter().find(|x| x.joint == j.joint).map(|x| (t.frames as f64, x.value))
                        })
                        .collect();
                    let tw: f64 = have.iter().map(|x| x.0).sum();
                    let v = if tw > 0.0 { have.iter().map(|(f, v)| f * v).sum::<f64>() / tw } else { 0.0 };
                    joints.push(JointValue { joint: j.joint.clone(), value: v });
                }
            }
        }
        let mut groups_rms: Vec<GroupAxes> = Vec::new();
        for g in Group::ALL {
            let have: Vec<(f64, [f64; 3])> =
                items.iter().filter_map(|s| s.group_rms(g).map(|v| (s.frames as f64, v))).collect();
            let tw: f64 = have.iter().map(|x| x.0).sum();
            if !have.is_empty() && tw > 0.0 {
                let rms_cm = [0, 1, 2].map(|a| (have.iter().map(|(f, v)| f * v[a] * v[a]).sum::<f64>() / tw).sqrt());
                groups_rms.push(GroupAxes { group: g, rms_cm });
            }
        }
        ApeSummary { frames, avg_cm, groups, joints, groups_rms, groups_offset, groups_offset_free, avg_offset_free_cm }
    }
}

/// A PCK curve of one group.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupCurve {
    /// The group.
    pub group: Group,
    /// PCK per sigma.
    pub values: Vec<f64>,
}

/// The PCK curve (fractions in `[0, 1]`) over the thresholds sigma.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PckCurve {
    /// Frames compared.
    pub frames: usize,
    /// The thresholds.
    pub sigmas: Vec<f64>,
    /// Over all joints ("average PCK", the paper's Figure 6).
    pub overall: Vec<f64>,
    /// Per group.
    pub groups: Vec<GroupCurve>,
}

impl PckCurve {
    fn from_report(r: &PckReport) -> PckCurve {
        PckCurve {
            frames: r.frames,
            sigmas: r.sigmas.clone(),
            overall: r.overall.clone(),
            groups: r.per_group.iter().map(|(g, v)| GroupCurve { group: *g, values: v.clone() }).collect(),
        }
    }

    /// The frame-weighted mean of curves over the same sigmas; curves over
    /// other sigmas (or whose values are not one per sigma) are an error
    /// naming the curve.
    pub fn pool(items: &[&PckCurve]) -> Result<PckCurve, EvalError> {
        let frames: usize = items.iter().map(|c| c.frames).sum();
        let sigmas = items.first().map(|c| c.sigmas.clone()).unwrap_or_default();
        for (i, c) in items.iter().enumerate() {
            if c.sigmas != sigmas {
                return Err(EvalError::Mismatch(format!(
                    "PCK curve {i} is over the sigmas {:?}, curve 0 over {sigmas:?}: only curves over the same sigmas pool",
                    c.sigmas
                )));
            }
            let short = std::iter::once(("overall", &c.overall))
                .chain(c.groups.iter().map(|g| (g.group.name(), &g.values)))
                .find(|(_, v)| v.len() != sigmas.len());
            if let Some((what, v)) = short {
                return Err(EvalError::Mismatch(format!(
                    "PCK curve {i} has {} {what} values for {} sigmas",
                    v.len(),
                    sigmas.len()
                )));
            }
        }
        let wmean = |vals: &[(f64, &Vec<f64>)]| -> Vec<f64> {
            let tw: f64 = vals.iter().map(|v| v.0).sum();
            (0..sigmas.len())
                .map(|k| {
                    if tw > 0.0 {
                        vals.iter().map(|(w, v)| w * v.get(k).copied().unwrap_or(0.0)).sum::<f64>() / tw
                    } else {
                        0.0
                    }
                })
                .collect()
        };
        let overall = wmean(&items.iter().map(|c| (c.frames as f64, &c.overall)).collect::<Vec<_>>());
        let mut groups = Vec::new();
        for g in Group::ALL {
            let have: Vec<(f64, &Vec<f64>)> = items
                .iter()
                .filter_map(|c| c.groups.iter().find(|x| x.group == g).map(|x| (c.frames as f64, &x.values)))
                .collect();
            if !have.is_empty() {
                groups.push(GroupCurve { group: g, values: wmean(&have) });
            }
        }
        Ok(PckCurve { frames, sigmas, overall, groups })
    }
}

/// The pose errors of a set of frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Frames compared.
    pub frames: usize,
    /// APE, cm.
    pub ape: ApeSummary,
    /// PCK curve.
    pub pck: PckCurve,
    /// Mean joint-angle error, degrees (see [`crate::pose`]).
    pub angle_deg: f64,
}

/// One session's evaluation in one mode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionEval {
    /// The session's name.
    pub session: String,
    /// Frames `T` of the session.
    pub frames: usize,
    /// The session's frame rate.
    pub fps: f64,
    /// The first forecast frame (errors cover `first_forecast..T`).
    pub first_forecast: usize,
    /// The errors of the forecast frames.
    pub metrics: Metrics,
    /// APE inside the session's reaction windows (when it has events and
    /// forecast frames fall inside windows).
    pub reaction_windows: Option<ApeSummary>,
    /// APE inside the windows of each reaction type on its own (a frame in
    /// windows of two types counts in both), for the types with forecast
    /// frames inside their windows, in the order of the reaction types.
    #[serde(default)]
    pub reaction_windows_by_type: Vec<TypedApe>,
    /// Statistics of the per-frame `mean(delta)` (DRAM only).
    pub delta: Option<Summary>,
    /// The APE of each network's own forecast (DRAM, DRAM w/o attention).
    #[serde(default)]
    pub networks: Option<NetworkApe>,
    /// Per forecast frame: APE over all joints, cm (empty without `keep_frames`).
    pub frame_ape_cm: Vec<f32>,
    /// Per forecast frame: mean joint-angle error, degrees (empty without `keep_frames`).
    pub frame_angle_deg: Vec<f32>,
    /// The mean APE (cm) of consecutive blocks of `block_s` seconds of
    /// forecast frames (see [`compare`](mod@crate::compare)): what the default paired
    /// test needs, kept even without `keep_frames`.
    #[serde(default)]
    pub block_ape_cm: Vec<f64>,
    /// The block length of `block_ape_cm`, seconds (0 when absent).
    #[serde(default)]
    pub block_s: f64,
}

/// The APE of what each network of DRAM (or DRAM w/o attention) forecast
/// on its own at every frame (`zm` of `f_m`, `zd` of `f_d`; in a free run,
/// from the model's own fed-back pose), against the recording: whose side
/// the model's error is on. DRAM's forecast mixes the two per dimension by
/// `delta`; DRAM w/o attention's is `zd`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NetworkApe {
    /// `zm` over the forecast frames.
    pub monadic: ApeSummary,
    /// `zd` over the forecast frames.
    pub dyadic: ApeSummary,
    /// `zm` inside the reaction windows (when forecast frames fall inside).
    pub monadic_windows: Option<ApeSummary>,
    /// `zd` inside the reaction windows.
    pub dyadic_windows: Option<ApeSummary>,
}

impl NetworkApe {
    /// Pooled over sessions (frame-weighted, as [`ApeSummary::pool`]).
    fn pool(items: &[&NetworkApe]) -> NetworkApe {
        let windows = |f: fn(&NetworkApe) -> Option<&ApeSummary>| {
            let w: Vec<&ApeSummary> = items.iter().filter_map(|n| f(n)).collect();
            (!w.is_empty()).then(|| ApeSummary::pool(&w))
        };
        NetworkApe {
            monadic: ApeSummary::pool(&items.iter().map(|n| &n.monadic).collect::<Vec<_>>()),
            dyadic: ApeSummary::pool(&items.iter().map(|n| &n.dyadic).collect::<Vec<_>>()),
            monadic_windows: windows(|n| n.monadic_windows.as_ref()),
            dyadic_windows: windows(|n| n.dyadic_windows.as_ref()),
        }
    }
}

/// APE inside the reaction windows of one type.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TypedApe {
    /// The reaction type.
    pub event_type: EventType,
    /// The APE inside its windows.
    pub ape: ApeSummary,
}

/// Statistics of `mean(delta)` over all forecast frames of all sessions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DeltaReport {
    /// Of the per-frame mean over the `p` dimensions.
    pub pooled: Summary,
    /// Mean of `delta` over frames and the joint's 4 dimensions, per joint.
    pub per_joint: Vec<JointValue>,
}

/// The ROC AUC of per-frame `mean(delta)` for one kind of reaction window.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EventAuc {
    /// The event type; `None` for all reaction types together.
    pub event_type: Option<EventType>,
    /// The AUC with its class sizes.
    pub auc: Auc,
}

/// All sessions in one mode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModeReport {
    /// The mode.
    pub mode: EvalMode,
    /// Seed seconds (autoregressive).
    pub seed_s: Option<f64>,
    /// Pooled over all sessions' forecast frames.
    pub pooled: Metrics,
    /// APE inside reaction windows, pooled (when any session has them).
    pub reaction_windows: Option<ApeSummary>,
    /// APE inside the windows of each reaction type, pooled over the
    /// sessions (see [`SessionEval::reaction_windows_by_type`]).
    #[serde(default)]
    pub reaction_windows_by_type: Vec<TypedApe>,
    /// `mean(delta)` statistics (DRAM only).
    pub delta: Option<DeltaReport>,
    /// The networks' own forecasts' APE, pooled (DRAM, DRAM w/o attention).
    #[serde(default)]
    pub networks: Option<NetworkApe>,
    /// AUC of `mean(delta)` per reaction type and for all (DRAM on sessions with events).
    pub event_auc: Vec<EventAuc>,
    /// The forecast's and the recording's displacement of the point each of
    /// the avatar's reactions moves, at fixed times after its onset, per
    /// type and cause (see [`crate::locked`]; sessions with events).
    #[serde(default)]
    pub event_locked: Vec<crate::locked::LockedCurve>,
    /// Per session, in input order.
    pub sessions: Vec<SessionEval>,
}

impl ModeReport {
    /// The AUC entry of `event_type` (`None`: all types).
    pub fn auc(&self, event_type: Option<EventType>) -> Option<&EventAuc> {
        self.event_auc.iter().find(|a| a.event_type == event_type)
    }
}

/// The evaluation of one forecaster.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    /// What was evaluated.
    pub forecaster: ForecasterInfo,
    /// The options used.
    pub options: EvalOptions,
    /// One report per mode, in the order of `options.modes`.
    pub modes: Vec<ModeReport>,
}

impl EvalReport {
    /// The report of `mode`, if evaluated.
    pub fn mode(&self, mode: EvalMode) -> Option<&ModeReport> {
        self.modes.iter().find(|m| m.mode == mode)
    }

    /// Drops the per-frame series (for a compact JSON file; paired tests
    /// then pair per session or per block of the evaluation's `block_s`).
    pub fn strip_frames(&mut self) {
        for m in &mut self.modes {
            for s in &mut m.sessions {
                s.frame_ape_cm = Vec::new();
                s.frame_angle_deg = Vec::new();
            }
        }
    }
}

/// What one session contributes besides its [`SessionEval`].
struct SessionExtra {
    /// Per forecast frame `mean(delta)`.
    delta_frames: Vec<f64>,
    /// Sum of delta per joint over forecast frames.
    delta_joint_sums: Vec<f64>,
    /// Reaction-window label per forecast frame (when the session has events).
    labels: Option<Vec<TypeSet>>,
    /// Sums of the event-locked responses (when the session has events).
    locked: Vec<crate::locked::LockedSums>,
}

/// The APE of the forecast frames `k` with `inside[k]` (`pred` and `truth`
/// hold those frames, `inside.len()` rows of `p`), accumulated over runs
/// of consecutive frames; `None` when no frame is inside.
fn window_ape(
    s: &SessionRef<'_>,
    skel: &Skeleton,
    pred: &[f32],
    truth: &[f32],
    inside: &[bool],
) -> Result<Option<ApeSummary>, EvalError> {
    let (n, p) = (inside.len(), s.p());
    let mut wacc = MetricAccumulator::new(skel, &[]).map_err(|e| EvalError::data(s.name, "metrics", e))?.with_offsets();
    let mut k = 0;
    while k < n {
        if !inside[k] {
            k += 1;
            continue;
        }
        let start = k;
        while k < n && inside[k] {
            k += 1;
        }
        wacc.add(&pred[start * p..k * p], &truth[start * p..k * p])
            .map_err(|e| EvalError::data(s.name, "APE in reaction windows", e))?;
    }
    Ok((wacc.frames() > 0).then(|| ApeSummary::from_report(&wacc.ape(), &s.data.meta.joints)))
}

/// `windows`: the session's reaction windows, `None` without events, and
/// `events` its events (both taken from its header: the rows need not carry
/// the events).
fn eval_session(
    f: &dyn Forecaster,
    s: &SessionRef<'_>,
    windows: Option<&[ReactionWindow]>,
    events: &[Event],
    mode: EvalMode,
    opts: &EvalOptions,
) -> Result<(SessionEval, SessionExtra), EvalError> {
    let skel = s.skeleton(opts.skeleton.as_ref())?;
    let t_all = s.frames();
    let p = s.p();
    let fm = match mode {
        EvalMode::TeacherForced => ForecastMode::TeacherForced,
        EvalMode::Autoregressive => {
            let seed = seed_frames(opts.seed_s, s.fps());
            if t_all <= seed {
                return Err(EvalError::session(
                    s.name,
                    "avatar_pose",
                    format!("{t_all} frames; an autoregressive evaluation seeded with {seed} frames needs more"),
                ));
            }
            ForecastMode::Autoregressive { seed_frames: seed }
        }
    };
    let fc = f.forecast(&s.streams(0, t_all)?, fm).map_err(|e| EvalError::model(s.name, e))?;
    if fc.pose.len() != t_all * p || fc.first_forecast >= t_all {
        return Err(EvalError::session(
            s.name,
            "forecast",
            format!(
                "{} values from row {}; expected {t_all} x {p} values with forecasts before row {t_all}",
                fc.pose.len(),
                fc.first_forecast
            ),
        ));
    }
    let first = fc.first_forecast;
    let pred = &fc.pose[first * p..];
    let truth = s.pose_rows(first, t_all)?;
    let mut acc =
        MetricAccumulator::new(skel, &opts.sigmas).map_err(|e| EvalError::data(s.name, "metrics", e))?.with_offsets();
    acc.add_at(pred, truth, first).map_err(|e| EvalError::data(s.name, "APE and PCK", e))?;
    let fe = frame_errors(s.name, skel, pred, truth)?;
    let n = t_all - first;
    let metrics = Metrics {
        frames: n,
        ape: ApeSummary::from_report(&acc.ape(), &s.data.meta.joints),
        pck: PckCurve::from_report(&acc.pck()),
        angle_deg: mean(&fe.angle_deg),
    };
    // Reaction windows: labels per forecast frame, APE inside windows.
    let labels = windows.map(|w| window_labels(w, t_all)[first..].to_vec());
    let mut reaction_windows = None;
    let mut reaction_windows_by_type = Vec::new();
    if let Some(lab) = &labels {
        let inside: Vec<bool> = lab.iter().map(|l| !l.is_empty()).collect();
        reaction_windows = window_ape(s, skel, pred, truth, &inside)?;
        for &ty in &opts.reaction_types {
            let inside: Vec<bool> = lab.iter().map(|l| l.contains(ty)).collect();
            if let Some(ape) = window_ape(s, skel, pred, truth, &inside)? {
                reaction_windows_by_type.push(TypedApe { event_type: ty, ape });
            }
        }
    }
    let networks = match &fc.networks {
        Some(nf) => {
            let inside: Option<Vec<bool>> = labels.as_ref().map(|l| l.iter().map(|l| !l.is_empty()).collect());
            let one = |zs: &[f32], what: &str| -> Result<(ApeSummary, Option<ApeSummary>), EvalError> {
                if zs.len() != t_all * p {
                    return Err(EvalError::session(
                        s.name,
                        "forecast networks",
                        format!("{what}: {} values, expected {}", zs.len(), t_all * p),
                    ));
                }
                let z = &zs[first * p..];
                let mut a = MetricAccumulator::new(skel, &[])
                    .map_err(|e| EvalError::data(s.name, "metrics", e))?
                    .with_offsets();
                a.add_at(z, truth, first).map_err(|e| EvalError::data(s.name, what, e))?;
                let w = match &inside {
                    Some(inside) => window_ape(s, skel, z, truth, inside)?,
                    None => None,
                };
                Ok((ApeSummary::from_report(&a.ape(), &s.data.meta.joints), w))
            };
            let (monadic, monadic_windows) = one(&nf.monadic, "zm")?;
            let (dyadic, dyadic_windows) = one(&nf.dyadic, "zd")?;
            Some(NetworkApe { monadic, dyadic, monadic_windows, dyadic_windows })
        }
        None => None,
    };
    // mean(delta).
    let j = p / 4;
    let (delta_frames, delta_joint_sums) = match &fc.delta {
        Some(d) if d.len() == t_all * p => {
            let rows = &d[first * p..];
            if let Some(k) = rows.iter().position(|v| !v.is_finite()) {
                return Err(EvalError::session(
                    s.name,
                    "forecast delta",
                    format!("frame {} holds a non-finite value (the forecast diverged)", first + k / p),
                ));
            }
            let frames: Vec<f64> =
                rows.chunks_exact(p).map(|r| r.iter().map(|&v| v as f64).sum::<f64>() / p as f64).collect();
            let mut sums = vec![0.0; j];
            for r in rows.chunks_exact(p) {
                for (jj, q) in r.chunks_exact(4).enumerate() {
                    sums[jj] += q.iter().map(|&v| v as f64).sum::<f64>();
                }
            }
            (frames, sums)
        }
        Some(d) => {
            return Err(EvalError::session(
                s.name,
                "forecast delta",
                format!("{} values, expected {}", d.len(), t_all * p),
            ));
        }
        None => (Vec::new(), Vec::new()),
    };
    let delta = fc.delta.is_some().then(|| Summary::of(&delta_frames));
    let frame_ape_cm: Vec<f32> = fe.ape_cm.iter().map(|&v| v as f32).collect();
    let block_ape_cm = crate::compare::block_means(&frame_ape_cm, crate::compare::block_frames(opts.block_s, s.fps()));
    let (frame_ape_cm, frame_angle_deg) = if opts.keep_frames {
        (frame_ape_cm, fe.angle_deg.iter().map(|&v| v as f32).collect())
    } else {
        (Vec::new(), Vec::new())
    };
    let ev = SessionEval {
        session: s.name.to_string(),
        frames: t_all,
        fps: s.fps(),
        first_forecast: first,
        metrics,
        reaction_windows,
        reaction_windows_by_type,
        delta,
        networks,
        frame_ape_cm,
        frame_angle_deg,
        block_ape_cm,
        block_s: opts.block_s,
    };
    let locked = crate::locked::session_sums(s.name, skel, pred, truth, first, s.fps(), events, &opts.reaction_types)?;
    Ok((ev, SessionExtra { delta_frames, delta_joint_sums, labels, locked }))
}

/// The AUC of `mean(delta)` per reaction type (positives: frames in windows
/// of that type, whatever other windows they are in too; negatives: frames
/// in no reaction window) and for all types (`event_type: None`; positives:
/// frames in any window).
pub(crate) fn delta_aucs(types: &[EventType], scores: &[f64], labels: &[TypeSet]) -> Result<Vec<EventAuc>, EvalError> {
    let mut out = Vec::new();
    for &ty in types {
        let (sc, lab): (Vec<f64>, Vec<bool>) = scores
            .iter()
            .zip(labels)
            .filter(|(_, l)| l.is_empty() || l.contains(ty))
            .map(|(s, l)| (*s, !l.is_empty()))
            .unzip();
        out.push(EventAuc { event_type: Some(ty), auc: roc_auc(&sc, &lab)? });
    }
    let lab: Vec<bool> = labels.iter().map(|l| !l.is_empty()).collect();
    out.push(EventAuc { event_type: None, auc: roc_auc(scores, &lab)? });
    Ok(out)
}

/// Evaluates `forecaster` on `sessions` (see the module documentation).
/// Every (mode, session) pair runs in parallel and reads its session whole
/// from `sessions`, dropping it when done, so a [`SessionSource`] that reads
/// files keeps at most a session per thread in memory. Results keep the
/// input order.
pub fn evaluate<S: SessionSource + ?Sized>(
    forecaster: &dyn Forecaster,
    sessions: &S,
    opts: &EvalOptions,
) -> Result<EvalReport, EvalError> {
    opts.check()?;
    let n = sessions.count();
    if n == 0 {
        return Err(EvalError::Mismatch("no sessions to evaluate".into()));
    }
    let mut windows = Vec::with_capacity(n);
    for i in 0..n {
        let s = sessions.header(i);
        s.check_shapes()?;
        forecaster.check(&s)?;
        s.skeleton(opts.skeleton.as_ref())?;
        windows.push(s.data.events.is_some().then(|| s.reaction_windows(&opts.reaction_types)));
    }
    // Every (mode, session) pair in parallel, collected in that order; each
    // job reads its session (no nested parallelism, so at most one session
    // per thread is in memory).
    let jobs: Vec<(EvalMode, usize)> = opts.modes.iter().flat_map(|&m| (0..n).map(move |i| (m, i))).collect();
    let all: Vec<(SessionEval, SessionExtra)> = jobs
        .par_iter()
        .map(|&(m, i)| {
            let rows = sessions.rows(i, 0, usize::MAX)?;
            let s = rows.session()?;
            s.check_shapes()?;
            let events = sessions.header(i).data.events.as_ref().map_or(&[][..], |e| e.events.as_slice());
            eval_session(forecaster, &s, windows[i].as_deref(), events, m, opts)
        })
        .collect::<Result<_, _>>()?;
    let mut all = all.into_iter();
    let mut modes = Vec::new();
    for &mode in &opts.modes {
        let results: Vec<(SessionEval, SessionExtra)> = all.by_ref().take(n).collect();
        let metrics: Vec<&Metrics> = results.iter().map(|r| &r.0.metrics).collect();
        let frames: usize = metrics.iter().map(|m| m.frames).sum();
        let angle = metrics.iter().map(|m| m.angle_deg * m.frames as f64).sum::<f64>() / frames.max(1) as f64;
        let pooled = Metrics {
            frames,
            ape: ApeSummary::pool(&metrics.iter().map(|m| &m.ape).collect::<Vec<_>>()),
            pck: PckCurve::pool(&metrics.iter().map(|m| &m.pck).collect::<Vec<_>>())?,
            angle_deg: angle,
        };
        let rw: Vec<&ApeSummary> = results.iter().filter_map(|r| r.0.reaction_windows.as_ref()).collect();
        let reaction_windows = (!rw.is_empty()).then(|| ApeSummary::pool(&rw));
        let mut reaction_windows_by_type = Vec::new();
        for &ty in &opts.reaction_types {
            let of: Vec<&ApeSummary> = results
                .iter()
                .flat_map(|r| r.0.reaction_windows_by_type.iter().filter(|t| t.event_type == ty).map(|t| &t.ape))
                .collect();
            if !of.is_empty() {
                reaction_windows_by_type.push(TypedApe { event_type: ty, ape: ApeSummary::pool(&of) });
            }
        }
        let nets: Vec<&NetworkApe> = results.iter().filter_map(|r| r.0.networks.as_ref()).collect();
        let networks = (!nets.is_empty() && nets.len() == results.len()).then(|| NetworkApe::pool(&nets));
        let has_delta = results.iter().all(|r| r.0.delta.is_some());
        let (delta, event_auc) = if has_delta {
            let all: Vec<f64> = results.iter().flat_map(|r| r.1.delta_frames.iter().copied()).collect();
            let joints = &sessions.header(0).data.meta.joints;
            let mut per_joint = Vec::new();
            for (k, name) in joints.iter().enumerate() {
                let s: f64 = results.iter().map(|r| r.1.delta_joint_sums.get(k).copied().unwrap_or(0.0)).sum();
                per_joint.push(JointValue { joint: name.clone(), value: s / (4.0 * all.len().max(1) as f64) });
            }
            let mut scores = Vec::new();
            let mut labels = Vec::new();
            for r in &results {
                if let Some(l) = &r.1.labels {
                    scores.extend_from_slice(&r.1.delta_frames);
                    labels.extend_from_slice(l);
                }
            }
            let aucs = if labels.is_empty() { Vec::new() } else { delta_aucs(&opts.reaction_types, &scores, &labels)? };
            (Some(DeltaReport { pooled: Summary::of(&all), per_joint }), aucs)
        } else {
            (None, Vec::new())
        };
        let locked: Vec<Vec<crate::locked::LockedSums>> = results.iter().map(|r| r.1.locked.clone()).collect();
        modes.push(ModeReport {
            mode,
            seed_s: (mode == EvalMode::Autoregressive).then_some(opts.seed_s),
            pooled,
            reaction_windows,
            reaction_windows_by_type,
            delta,
            networks,
            event_locked: crate::locked::pool(&locked, &opts.reaction_types),
            event_auc,
            sessions: results.into_iter().map(|r| r.0).collect(),
        });
    }
    Ok(EvalReport { forecaster: forecaster.info(), options: opts.clone(), modes })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn per_axis_errors_pool_as_the_root_of_the_frame_weighted_mean_square() {
        let one = |frames, rms_cm| ApeSummary {
            frames,
            avg_cm: 1.0,
            groups: vec![GroupValue { group: Group::Head, value: 1.0 }],
            joints: Vec::new(),
            groups_rms: vec![GroupAxes { group: Group::Head, rms_cm }],
            groups_offset: Vec::new(),
            groups_offset_free: Vec::new(),
            avg_offset_free_cm: None,
        };
        let (a, b) = (one(1, [3.0, 0.0, 1.0]), one(3, [1.0, 2.0, 1.0]));
        let p = ApeSummary::pool(&[&a, &b]);
        let want = [(9.0f64 + 3.0) / 4.0, 12.0 / 4.0, 1.0].map(f64::sqrt);
        let got = p.group_rms(Group::Head).unwrap();
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() < 1e-12, "{got:?} vs {want:?}");
        }
        assert_eq!(p.group_rms(Group::Torso), None);
        // Older reports have no per-axis errors: read as none.
        let mut v = serde_json::to_value(&a).unwrap();
        v.as_object_mut().unwrap().remove("groups_rms");
        let back: ApeSummary = serde_json::from_value(v).unwrap();
        assert!(back.groups_rms.is_empty());
    }
    use crate::forecaster::{HoldLastPose, Recording};
    use crate::session::testutil::nod_session;
    use dram_data::metrics::ape;

    #[test]
    fn recording_is_perfect_and_hold_matches_the_metrics_crate() {
        let a = nod_session(8.0, 30.0, &[2.0, 5.0], 0.3, 0.6, 0.3, "a");
        let b = nod_session(6.0, 30.0, &[1.5], 0.3, 0.6, 0.3, "b");
        let ss = [SessionRef::new("a", &a), SessionRef::new("b", &b)];
        let opts = EvalOptions::default();
        let rec = evaluate(&Recording, &ss, &opts).unwrap();
        let ar = rec.mode(EvalMode::Autoregressive).unwrap();
        assert_eq!(ar.pooled.ape.avg_cm, 0.0);
        assert!(ar.pooled.pck.overall.iter().all(|&v| v == 1.0));
        assert_eq!(ar.sessions[0].first_forecast, 30);
        assert_eq!(ar.pooled.frames, (240 - 30) + (180 - 30));

        let hold = evaluate(&HoldLastPose, &ss, &opts).unwrap();
        let ar = hold.mode(EvalMode::Autoregressive).unwrap();
        // Session a, by hand: frames 30.. against row 29 held.
        let held: Vec<f32> = (30..240).flat_map(|_| a.avatar_pose.data[29 * 48..30 * 48].to_vec()).collect();
        let want = ape(&dram_data::skeleton::Skeleton::reference(), &held, &a.avatar_pose.data[30 * 48..]).unwrap();
        assert!((ar.sessions[0].metrics.ape.avg_cm - want.mean).abs() < 1e-12);
        let head = ar.sessions[0].metrics.ape.group(Group::Head).unwrap();
        assert!((head - want.per_group.iter().find(|g| g.0 == Group::Head).unwrap().1).abs() < 1e-12);
        assert!(head > 0.1, "the nods move the head: {head}");
        assert_eq!(ar.sessions[0].metrics.ape.group(Group::Torso), Some(0.0));
        // Frame series average to the session APE; pooled = frame-weighted mean.
        let s0 = &ar.sessions[0];
        let m: f64 = s0.frame_ape_cm.iter().map(|&v| v as f64).sum::<f64>() / s0.frame_ape_cm.len() as f64;
        assert!((m - s0.metrics.ape.avg_cm).abs() < 1e-5);
        let (f0, f1) = (ar.sessions[0].metrics.frames as f64, ar.sessions[1].metrics.frames as f64);
        let pooled = (f0 * ar.sessions[0].metrics.ape.avg_cm + f1 * ar.sessions[1].metrics.ape.avg_cm) / (f0 + f1);
        assert!((ar.pooled.ape.avg_cm - pooled).abs() < 1e-12);
        // Nod frames only: APE inside the reaction windows is above the overall.
        let rw = ar.reaction_windows.as_ref().unwrap();
        assert!(rw.avg_cm > ar.pooled.ape.avg_cm);
        // Teacher-forced hold (zero velocity) is much better than holding one pose.
        let tf = hold.mode(EvalMode::TeacherForced).unwrap();
        assert!(tf.pooled.ape.avg_cm < ar.pooled.ape.avg_cm);
        assert!(ar.delta.is_none() && ar.event_auc.is_empty());
        // JSON round trip (serde_json's default float parsing may move the last bit).
        let text = serde_json::to_string(&hold).unwrap();
        let back: EvalReport = serde_json::from_str(&text).unwrap();
        assert_eq!(back.modes.len(), 2);
        assert_eq!(back.modes[0].sessions[0].frame_ape_cm, hold.modes[0].sessions[0].frame_ape_cm);
        assert!((back.modes[0].pooled.angle_deg - hold.modes[0].pooled.angle_deg).abs() < 1e-12);
        assert_eq!(back.options, hold.options);
    }

    #[test]
    fn constant_offsets_match_the_metrics_crate_and_pool_by_frames() {
        use dram_data::metrics::MetricAccumulator;
        let a = nod_session(8.0, 30.0, &[2.0, 5.0], 0.3, 0.6, 0.3, "a");
        let b = nod_session(6.0, 30.0, &[1.5], 0.3, 0.6, 0.3, "b");
        let ss = [SessionRef::new("a", &a), SessionRef::new("b", &b)];
        let opts = EvalOptions::default();
        let skel = dram_data::skeleton::Skeleton::reference();
        // The recording has no offset and nothing left.
        let rec = evaluate(&Recording, &ss, &opts).unwrap();
        let ar = rec.mode(EvalMode::Autoregressive).unwrap();
        assert_eq!(ar.pooled.ape.group_offset_free(Group::Head), Some(0.0));
        assert_eq!(ar.pooled.ape.group_offset(Group::Head), Some(0.0));
        assert_eq!(ar.pooled.ape.avg_offset_free_cm, Some(0.0));
        // Holding row 29: session a by hand, all frames and inside the windows.
        let hold = evaluate(&HoldLastPose, &ss, &opts).unwrap();
        let ar = hold.mode(EvalMode::Autoregressive).unwrap();
        let held: Vec<f32> = (30..240).flat_map(|_| a.avatar_pose.data[29 * 48..30 * 48].to_vec()).collect();
        let mut acc = MetricAccumulator::new(&skel, &[]).unwrap().with_offsets();
        acc.add(&held, &a.avatar_pose.data[30 * 48..]).unwrap();
        let want = acc.ape();
        let head = |v: &[(Group, f64)]| v.iter().find(|g| g.0 == Group::Head).unwrap().1;
        let s0 = &ar.sessions[0].metrics.ape;
        assert!((s0.group_offset_free(Group::Head).unwrap() - head(&want.per_group_offset_free)).abs() < 1e-12);
        assert!((s0.group_offset(Group::Head).unwrap() - head(&want.per_group_offset)).abs() < 1e-12);
        let avg = want.per_joint_offset.iter().map(|o| o.mean_distance).sum::<f64>() / 12.0;
        assert!((s0.avg_offset_free_cm.unwrap() - avg).abs() < 1e-12);
        // The held head is off by a nod's tip movement in the nod frames and
        // by nothing else: the offset is nearer the still head than the
        // nods, and what moves is left.
        let (ape, free) = (s0.group(Group::Head).unwrap(), s0.group_offset_free(Group::Head).unwrap());
        assert!(free > 0.1 && free <= ape, "{free} {ape}");
        // Pooled: the frame-weighted mean of the sessions' own values.
        let (f0, f1) = (ar.sessions[0].metrics.frames as f64, ar.sessions[1].metrics.frames as f64);
        let of = |k: usize| ar.sessions[k].metrics.ape.group_offset_free(Group::Head).unwrap();
        let pooled = (f0 * of(0) + f1 * of(1)) / (f0 + f1);
        assert!((ar.pooled.ape.group_offset_free(Group::Head).unwrap() - pooled).abs() < 1e-12);
        // Inside the reaction windows too, and the windows are the nods: the
        // offset there is the nod's own mean displacement, so it is larger
        // than over all frames.
        let w = ar.reaction_windows.as_ref().unwrap();
        assert!(w.group_offset(Group::Head).unwrap() > ar.pooled.ape.group_offset(Group::Head).unwrap());
        assert!(w.group_offset_free(Group::Head).unwrap() <= w.group(Group::Head).unwrap());
        // Older reports have none.
        let mut v = serde_json::to_value(s0).unwrap();
        for k in ["groups_offset", "groups_offset_free", "avg_offset_free_cm"] {
            v.as_object_mut().unwrap().remove(k);
        }
        let back: ApeSummary = serde_json::from_value(v).unwrap();
        assert!(back.groups_offset_free.is_empty() && back.avg_offset_free_cm.is_none());
        assert_eq!(ApeSummary::pool(&[&back, s0]).avg_offset_free_cm, None);
    }

    /// The event-locked response of a nod through the whole evaluation, by
    /// hand: the recording's head tip moves on a circle about X, so its
    /// displacement at pitch `t` along the displacement at the peak pitch
    /// `f` is `r (cos(t - f) - cos t - cos f + 1) / (2 sin(f / 2))`, with
    /// `r` the tip's distance from the axis.
    #[test]
    fn event_locked_nods_by_hand() {
        use crate::locked::LOCKED_LAGS_S;
        use crate::session::testutil::nod_profile;
        use dram_data::events::Cause;
        let a = nod_session(8.0, 30.0, &[2.0, 5.0], 0.3, 0.6, 0.3, "a");
        let ss = [SessionRef::new("a", &a)];
        let opts = EvalOptions::default();
        let rec = evaluate(&Recording, &ss, &opts).unwrap();
        let hold = evaluate(&HoldLastPose, &ss, &opts).unwrap();
        let tip = Skeleton::reference().tips[3];
        let r = (tip[1] * tip[1] + tip[2] * tip[2]).sqrt();
        // The nods start at 2.3 and 5.3 s (frames 69 and 159) and peak at 0.3 s.
        let f = 0.3f64;
        let along = |t: f64| r * ((t - f).cos() - t.cos() - f.cos() + 1.0) / (2.0 * (f / 2.0).sin());
        for mode in [EvalMode::Autoregressive, EvalMode::TeacherForced] {
            let c = &rec.mode(mode).unwrap().event_locked;
            assert_eq!(c.len(), 1, "{c:?}");
            let c = &c[0];
            assert_eq!((c.event_type, c.cause, c.point.as_str()), (EventType::Nod, Cause::Interlocutor, "head"));
            // Lags to 4 s fit after the first nod, to 2 s after the second.
            assert_eq!(c.lags_s, LOCKED_LAGS_S[..9].to_vec());
            assert_eq!(c.events, [2, 2, 2, 2, 2, 2, 2, 1, 1]);
            for (k, &l) in c.lags_s.iter().enumerate() {
                let frame = 69.0 + (l * 30.0_f64).round();
                let want = along(nod_profile(frame / 30.0 - 2.3, 0.6, 0.3));
                assert!((c.recording_cm[k] - want).abs() < 1e-4, "lag {l}: {} against {want}", c.recording_cm[k]);
                assert_eq!(c.forecast_cm[k], c.recording_cm[k], "the recording forecasts itself");
            }
            assert!(c.at(0.25).unwrap().0 > 0.9 * along(f), "near the peak at 0.25 s");
            let h = &hold.mode(mode).unwrap().event_locked[0];
            assert_eq!(h.recording_cm, c.recording_cm);
            if mode == EvalMode::Autoregressive {
                assert!(h.forecast_cm.iter().all(|&v| v == 0.0), "a held pose does not move: {h:?}");
            } else {
                assert!(h.forecast_cm[3] > 0.5 * c.recording_cm[3], "one frame late it follows: {h:?}");
            }
        }
        // A report without the field (written before it) still reads.
        let mut v = serde_json::to_value(&rec).unwrap();
        v["modes"][0].as_object_mut().unwrap().remove("event_locked");
        let back: EvalReport = serde_json::from_value(v).unwrap();
        assert!(back.modes[0].event_locked.is_empty());
    }

    /// The APE inside each type's windows is that of its frames alone (by
    /// hand, with the metrics crate), a frame in windows of both types counts
    /// in both, and the pooled entry is the frame-weighted mean over sessions.
    #[test]
    fn reaction_windows_split_by_type() {
        use crate::session::testutil::event;
        use dram_data::events::{Cause, Role};
        let mut a = nod_session(8.0, 30.0, &[2.0, 5.0], 0.3, 0.6, 0.3, "a");
        // A posture shift over 2.6-3.5 s, overlapping the first nod (2.3-2.9 s).
        let shift =
            event(Role::MainAgent, EventType::PostureShift, Cause::Interlocutor, 2.6, Some(3.5), None, &["spine"]);
        a.events.as_mut().unwrap().events.push(shift);
        let b = nod_session(6.0, 30.0, &[1.5], 0.3, 0.6, 0.3, "b");
        let ss = [SessionRef::new("a", &a), SessionRef::new("b", &b)];
        let hold = evaluate(&HoldLastPose, &ss, &EvalOptions::default()).unwrap();
        let ar = hold.mode(EvalMode::Autoregressive).unwrap();
        let sk = dram_data::skeleton::Skeleton::reference();
        let held = |frames: &[usize]| -> Vec<f32> {
            frames.iter().flat_map(|_| a.avatar_pose.data[29 * 48..30 * 48].to_vec()).collect()
        };
        let rows = |frames: &[usize]| -> Vec<f32> {
            frames.iter().flat_map(|&f| a.avatar_pose.data[f * 48..(f + 1) * 48].to_vec()).collect()
        };
        // Frames with time in [time, end]: nods 69..=87 and 159..=177, the shift 78..=105.
        let nod: Vec<usize> = (69..=87).chain(159..=177).collect();
        let sh: Vec<usize> = (78..=105).collect();
        let by = &ar.sessions[0].reaction_windows_by_type;
        assert_eq!(by.iter().map(|t| t.event_type).collect::<Vec<_>>(), [EventType::Nod, EventType::PostureShift]);
        for (t, frames) in by.iter().zip([&nod, &sh]) {
            let want = ape(&sk, &held(frames), &rows(frames)).unwrap();
            assert_eq!(t.ape.frames, frames.len(), "{:?}", t.event_type);
            assert!((t.ape.avg_cm - want.mean).abs() < 1e-12, "{:?}: {} vs {}", t.event_type, t.ape.avg_cm, want.mean);
        }
        // All windows together count the overlap once.
        let all: Vec<usize> = (69..=105).chain(159..=177).collect();
        let rw = ar.sessions[0].reaction_windows.as_ref().unwrap();
        assert_eq!(rw.frames, all.len());
        assert!((rw.avg_cm - ape(&sk, &held(&all), &rows(&all)).unwrap().mean).abs() < 1e-12);
        // Session b has nods only; pooled nods are the frame-weighted mean.
        let bn = &ar.sessions[1].reaction_windows_by_type;
        assert_eq!(bn.len(), 1);
        let pooled = &ar.reaction_windows_by_type;
        assert_eq!(pooled.len(), 2);
        let (fa, fb) = (by[0].ape.frames as f64, bn[0].ape.frames as f64);
        let want = (fa * by[0].ape.avg_cm + fb * bn[0].ape.avg_cm) / (fa + fb);
        assert!((pooled[0].ape.avg_cm - want).abs() < 1e-12);
        assert_eq!(pooled[1].ape, by[1].ape);
        // Reports written before the split read back with it empty.
        let mut v = serde_json::to_value(&ar.sessions[0]).unwrap();
        v.as_object_mut().unwrap().remove("reaction_windows_by_type");
        let back: SessionEval = serde_json::from_value(v).unwrap();
        assert!(back.reaction_windows_by_type.is_empty());
    }

    #[test]
    fn errors_name_the_session() {
        let a = nod_session(0.5, 30.0, &[], 0.3, 0.6, 0.3, "a");
        let ss = [SessionRef::new("short", &a)];
        let opts = EvalOptions { seed_s: 1.0, ..EvalOptions::default() };
        let e = evaluate(&HoldLastPose, &ss, &opts).unwrap_err().to_string();
        assert!(e.contains("short") && e.contains("15 frames"), "{e}");
        let bad = EvalOptions { sigmas: vec![-1.0], ..EvalOptions::default() };
        assert!(evaluate(&HoldLastPose, &ss, &bad).unwrap_err().to_string().contains("sigmas"));
        assert!(evaluate(&HoldLastPose, &[], &EvalOptions::default()).is_err());
    }

    /// The networks' own forecasts are scored like the pose, over the
    /// forecast frames and inside the windows, per session and pooled:
    /// here `zm` is the recording (APE 0) and `zd` the held last pose (the
    /// APE of holding); a forecaster without them reports none.
    #[test]
    fn the_networks_own_forecasts_are_scored() {
        use crate::forecaster::ForecasterInfo;
        use dram_model::{Forecast, ForecastMode, ModelError, NetworkForecasts, SessionStreams};
        struct TwoNets;
        impl Forecaster for TwoNets {
            fn info(&self) -> ForecasterInfo {
                ForecasterInfo {
                    name: "two".into(),
                    kind: None,
                    variant: None,
                    fps: None,
                    renormalize_feedback: None,
                    output_fps: None,
                }
            }
            fn forecast(&self, s: &SessionStreams<'_>, mode: ForecastMode) -> Result<Forecast, ModelError> {
                let hold = HoldLastPose.forecast(s, mode)?;
                let networks = Some(NetworkForecasts { monadic: s.avatar_pose.to_vec(), dyadic: hold.pose.clone() });
                Ok(Forecast { pose: hold.pose, delta: None, first_forecast: hold.first_forecast, networks })
            }
        }
        let a = nod_session(8.0, 30.0, &[2.0, 5.0], 0.3, 0.6, 0.3, "a");
        let b = nod_session(6.0, 30.0, &[1.5], 0.3, 0.6, 0.3, "b");
        let ss = [SessionRef::new("a", &a), SessionRef::new("b", &b)];
        let opts = EvalOptions::default();
        let two = evaluate(&TwoNets, &ss, &opts).unwrap();
        let hold = evaluate(&HoldLastPose, &ss, &opts).unwrap();
        for (m, h) in two.modes.iter().zip(&hold.modes) {
            assert!(h.networks.is_none() && h.sessions.iter().all(|s| s.networks.is_none()));
            let every = m.sessions.iter().map(|s| s.networks.as_ref().unwrap()).chain(m.networks.as_ref());
            for n in every {
                assert_eq!(n.monadic.avg_cm, 0.0);
                assert_eq!(n.monadic_windows.as_ref().unwrap().avg_cm, 0.0);
                assert!(n.dyadic.avg_cm > 0.0);
            }
            for (s, hs) in m.sessions.iter().zip(&h.sessions) {
                let n = s.networks.as_ref().unwrap();
                assert_eq!(n.dyadic, hs.metrics.ape);
                assert_eq!(n.dyadic_windows.as_ref(), hs.reaction_windows.as_ref());
            }
            let n = m.networks.as_ref().unwrap();
            assert_eq!(n.dyadic, h.pooled.ape);
            assert_eq!(n.dyadic_windows.as_ref(), h.reaction_windows.as_ref());
        }
        // Older reports, without the field, still read.
        let mut v = serde_json::to_value(&two).unwrap();
        v["modes"][0].as_object_mut().unwrap().remove("networks");
        v["modes"][0]["sessions"][0].as_object_mut().unwrap().remove("networks");
        let back: EvalReport = serde_json::from_value(v).unwrap();
        assert!(back.modes[0].networks.is_none() && back.modes[0].sessions[0].networks.is_none());
    }

    #[test]
    fn delta_auc_labels() {
        let scores = [0.9, 0.8, 0.1, 0.2, 0.5, 0.3];
        let of = |types: &[EventType]| {
            let mut s = TypeSet::default();
            types.iter().for_each(|&t| s.insert(t));
            s
        };
        let (n, ps, none) = (of(&[EventType::Nod]), of(&[EventType::PostureShift]), TypeSet::default());
        let labels = [n, n, none, none, ps, none];
        let a = delta_aucs(&[EventType::Nod, EventType::PostureShift], &scores, &labels).unwrap();
        assert_eq!(a[0].auc.auc, Some(1.0));
        assert_eq!((a[0].auc.positives, a[0].auc.negatives), (2, 3));
        assert_eq!(a[1].auc.auc, Some(1.0));
        assert_eq!(a[2].event_type, None);
        assert_eq!(a[2].auc.positives, 3);
        assert_eq!(a[2].auc.auc, Some(1.0));
        // A frame in a nod and a posture shift counts for both types, once
        // for all (it was counted only for the type listed first).
        let scores = [0.9, 0.8, 0.1, 0.2, 0.5, 0.3, 0.7];
        let both = of(&[EventType::Nod, EventType::PostureShift]);
        let labels = [n, n, none, none, ps, none, both];
        let a = delta_aucs(&[EventType::Nod, EventType::PostureShift], &scores, &labels).unwrap();
        assert_eq!((a[0].auc.positives, a[0].auc.negatives), (3, 3));
        assert_eq!((a[1].auc.positives, a[1].auc.negatives), (2, 3));
        assert_eq!(a[2].auc.positives, 4);
        // Every event type has its own bit.
        for t in EventType::ALL {
            let set = of(&[t]);
            assert!(EventType::ALL.iter().all(|&u| set.contains(u) == (u == t)), "{t:?}");
        }
    }

    /// Curves pool frame-weighted; curves over other sigmas, or with values
    /// missing, are refused (they were pooled as if over the first's).
    #[test]
    fn pck_curves_pool_only_over_the_same_sigmas() {
        let curve = |frames: usize, sigmas: &[f64], v: &[f64]| PckCurve {
            frames,
            sigmas: sigmas.to_vec(),
            overall: v.to_vec(),
            groups: vec![GroupCurve { group: Group::Head, values: v.to_vec() }],
        };
        let (a, b) = (curve(1, &[1.0, 2.0], &[0.0, 0.5]), curve(3, &[1.0, 2.0], &[0.4, 0.9]));
        let p = PckCurve::pool(&[&a, &b]).unwrap();
        assert_eq!((p.frames, p.sigmas.clone()), (4, vec![1.0, 2.0]));
        assert!((p.overall[0] - 0.3).abs() < 1e-12 && (p.overall[1] - 0.8).abs() < 1e-12, "{:?}", p.overall);
        assert_eq!(p.groups[0].values, p.overall);
        let e = PckCurve::pool(&[&a, &curve(3, &[1.0, 3.0], &[0.4, 0.9])]).unwrap_err().to_string();
        assert!(e.contains("curve 1") && e.contains("[1.0, 3.0]") && e.contains("[1.0, 2.0]"), "{e}");
        let mut short = b.clone();
        short.groups[0].values.pop();
        let e = PckCurve::pool(&[&a, &short]).unwrap_err().to_string();
        assert!(e.contains("curve 1 has 1 Head values for 2 sigmas"), "{e}");
        assert_eq!(PckCurve::pool(&[]).unwrap().frames, 0);
    }
}
