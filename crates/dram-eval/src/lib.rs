//! # dram-eval: how well an avatar forecast matches, reacts and stays stable
//!
//! The evaluation library behind `dram eval` and `dram table`: forecast
//! errors in the paper's layout (APE per Table-1 group, PCK curves), paired
//! t-tests between models, drift of free-running forecasts, the ROC AUC of
//! DRAM's `mean(delta)` for planted reactions, the reaction score with
//! probes and the swap test (issue 9), and event-locked responses (how far
//! a forecast carries out and keeps each of the avatar's reactions, in
//! [`locked`]); plus the assembly of Table 1, a
//! reaction table, Figure 6 and a small SVG line-plot writer. Everything is
//! pure library code: deterministic (rayon runs sessions and probes in
//! parallel, results keep a fixed order, sums are taken in that order; the
//! control times come from our own SplitMix64), errors name the session and
//! field, and every report is serde-serialisable.
//!
//! **Layering.** Depends on `dram-model` (the forecaster, its streaming API)
//! and `dram-data` (sessions, events, FK and the APE/PCK metrics, which are
//! reused, not re-implemented), `serde`, `serde_json` and `rayon`. It must not
//! depend on the training, audio, rendering or CLI crates, and it writes no
//! files: the CLI writes the strings and JSON values it returns.
//!
//! ## Entry points
//!
//! Sessions come from a [`session::SessionSource`]: a slice or `Vec` of
//! [`SessionRef`]s held in memory, or anything that reads a range of rows on
//! demand (the CLI reads them from the npy files), so that memory is bounded
//! by one session (evaluation), one drift window or one probe clip per
//! thread, not by the number of sessions.
//!
//! - [`eval::evaluate`]`(&dyn Forecaster, &impl SessionSource, &EvalOptions) -> EvalReport`
//! - [`compare::compare`]`(&ModeReport, &ModeReport, PairingUnit) -> TTest`
//! - [`compare::paired_sessions`]`(&ModeReport, &ModeReport, SessionMeasure) -> Vec<SessionPair>`
//! - [`drift::drift`]`(&dyn Forecaster, &impl SessionSource, &DriftOptions) -> DriftReport`
//! - [`reaction::plan_probes`]`(&impl SessionSource, &ReactionOptions) -> ProbePlan` (headers
//!   only), then [`reaction::reaction_score`]`(&dyn Forecaster, &impl SessionSource, &ProbePlan) -> ReactionReport`
//! - [`table::table1`], [`table::reaction_table`], [`table::figure6`] over
//!   [`table::TableEntry`]s; `to_markdown()`, `to_json()`, `to_svg()`.
//! - Forecasters: [`forecaster::ModelForecaster`] (a `dram_model::Model`,
//!   optionally renormalising fed-back quaternions; [`forecaster::ClockedForecaster`]
//!   runs it on sessions at a whole multiple of its rate and draws its
//!   forecast at theirs), [`forecaster::Recording`]
//!   and [`forecaster::HoldLastPose`] (the references).
//!
//! ## Definitions
//!
//! Frames are `0..T` at `fps`; `S = max(1, round(seed_s fps))` seed frames.
//! An autoregressive forecast has recorded rows `0..S` and forecasts from
//! `S` on, each made from the model's own previous output; teacher-forced
//! forecasts start at row 1 and always see the recorded previous pose.
//!
//! **APE** (paper eq. 10, `dram_data::metrics`): the mean Euclidean distance
//! in cm between forecast and recorded reported points (FK on the session's
//! skeleton, quaternions normalised) over the forecast frames; per joint, per
//! Table-1 group (the mean over its joints: Torso = spine, chest; Head; Neck;
//! RArm, LArm = collar, shoulder, elbow; RWrist; LWrist), and `Avg` over all
//! joints. **Per-axis error** (`groups_rms`): per group, the root of the
//! mean over its joints and the frames of the squared error along x
//! (sideways), y (up) and z (forward) of the skeleton's frame, in cm; pooled
//! as the root of the frame-weighted mean square. **Constant offsets**
//! (`groups_offset`, `groups_offset_free`, `avg_offset_free_cm`): per
//! session and joint, the vector that, taken out of every frame's error,
//! leaves the smallest APE (the geometric median, `dram_data::offset`); a
//! group's offset is the mean length of its joints', and the APE left is
//! what moves; pooled over sessions as frame-weighted means of the
//! sessions' own values. **PCK(sigma)** (eq. 11): the fraction of (frame, joint) pairs
//! within `sigma * max(h, w)` of the truth, `h, w` from the true pose's
//! bounding box; "average PCK" is over all joints. Pooled values over
//! sessions are frame-weighted means. **Angle error**: per joint the angle
//! `2 atan2(|v|, |w|)` of `q^-1 q^` between unit recorded and forecast local
//! quaternions, in degrees, averaged over joints and frames.
//!
//! **`mean(delta)`** (DRAM only): per frame the mean of `delta_t` over its
//! `p` dimensions; reported as mean, population std, min, max and the
//! 5/10/25/50/75/90/95 % quantiles (type 7) per session and pooled, and per
//! joint the mean over frames and its 4 dimensions.
//!
//! **Reaction windows**: the avatar's events of the chosen types (default
//! `nod`, `posture_shift`) whose cause is the interlocutor, frames with
//! `time <= t / fps <= end`. The APE inside them is reported for all types
//! together (a frame in several windows once) and for each type on its own
//! (a frame in windows of two types in both). **ROC AUC** of `mean(delta)` per type: frames in
//! that type's windows are positives, frames in no window negatives (frames
//! of other types' windows are left out); for all types together every
//! window frame is a positive. The AUC is exact: `(R+ - n+(n+ + 1)/2) /
//! (n+ n-)` with mid-ranks for ties (Mann-Whitney). In [`eval`] it is taken
//! over the forecast frames of whole sessions; in [`reaction`] over the
//! free-running frames of probe and control clips.
//!
//! **Paired t-test**: `d_i = a_i - b_i`, `t = mean(d) / (sd(d) / sqrt(n))`,
//! `df = n - 1`, two-tailed `p = I_{df/(df+t^2)}(df/2, 1/2)` with our own
//! regularised incomplete beta. **Pairing unit**: consecutive 5 s blocks of
//! forecast frames of each session, the block's mean APE per model (a last
//! block counts if it holds at least half a block); per frame and per
//! session are available ([`compare::PairingUnit`]); see [`compare`](mod@compare) for why.
//! Table 1 tests each TCN model against DRAM (TCN): `*` for `p < 0.05`,
//! `**` for `p < 0.01`.
//!
//! **Drift**: free-running windows of `S + N` frames, `N = round(H fps)`,
//! `H` = 60 s and 600 s, at `k (S + N)`; a session shorter than one window
//! gives one window of what is there. Per second since the seed (bins of
//! `bin_s`), the mean angle error (degrees) and APE (cm) over all windows'
//! frames, and the means over all free-running frames; the same for holding
//! row `S - 1`.
//!
//! **Probes, REACT and the swap test** ([`reaction`]): each reaction `e`
//! (cause frame `c`, joints `J_e`, template window `W_e = [c, w)`, `w` = one
//! past the response's last frame plus `tail_s` = 0.3 s) is probed by a clip
//! seeded with `seed_s` = 3 s of recorded pose up to `c - lead_s` (0.5 s)
//! and free running after. The *motion* of a pose sequence in `W_e` is the
//! rotation vector of `q_j(c)^-1 q_j(t)` for `t` in `W_e`, `j` in `J_e`
//! (relative to the sequence's own pose at `c`). With `T_e` the recording's
//! motion, `F_e` the forecast's, and `G_e` the forecast's motion at the
//! probe's control time `c'` (a 0.1 s grid point chosen by our seeded PRNG
//! where no avatar event moves a joint of `J_e` in `[c' - lead, c' + |W_e|)`
//! and no causing event of the interlocutor lies in `[c' - |W_e|, c' +
//! |W_e|)`):
//!
//! ```text
//! REACT = sum_e (<F_e, T_e> - <G_e, T_e>) / sum_e <T_e, T_e>
//! ```
//!
//! The recording gives `<F, T> = <T, T>` (first term exactly 1) and little
//! motion along `T` at quiet times (about 1 overall); a still pose gives 0
//! exactly; a correctly timed response of half the amplitude gives 0.5.
//! For the swap test, the interlocutor streams of another take B replace
//! A's, shifted so that the cause of a donor reaction `d` of B (same type)
//! falls at `c2`, the first 0.1 s step from `w + gap_s` (0.25 s) at which
//! B is quiet from A's window to `c2` and A's avatar speaks exactly if B's
//! did at `d`'s cause (the synthetic avatar nods only while silent); with
//! `O` the original and `S` the swapped forecast and `T_d` B's recorded
//! response, motions taken relative to `c` in `W_e` and to `c2` in `W_d`:
//!
//! ```text
//! SWAP = 1/2 [ sum_e <O_e - S_e, T_e> / sum_e <T_e, T_e>
//!            + sum_e <S_d - O_d, T_d> / sum_e <T_d, T_d> ]
//! ```
//!
//! the response lost where the cause was removed plus the one gained where
//! the new cause was put: exactly 0 for a model that does not read the
//! interlocutor (its two forecasts are bit-identical), about 1 for one that
//! reproduces the planted responses. The swap difference is the measure of
//! reacting to the interlocutor: REACT also credits a model that moves
//! where responses tend to happen for other reasons (an avatar-audio model
//! nods while the avatar is silent, and listening is when nods come).
//! Its two halves are reported apart (`swap_lost`, `swap_gained`), and the
//! lost half also with the forecast moved by up to 0.2 s against the
//! recording (`timing`): where it peaks says how late the response comes.
//!
//! **The lag-averaged response.** Where a response's lag is random and
//! cannot be told from the inputs (the synthetic nods start 0.27-0.33 s after
//! their cause by default, 0.2-0.6 s with `dram synth --nod-lag 0.2,0.6`),
//! an L2-trained forecaster at best forecasts the response
//! averaged over its possible lags, and that does not score 1. Every
//! reaction report therefore also gives `lag_averaged` and
//! `lag_averaged_swap`: REACT and SWAP of a forecaster that forecasts, after
//! each cause, the recorded response averaged over the lags of the other
//! responses of its type, and nothing at control times. They depend only on
//! the data and bound what an L2 forecaster can reach. `mean_response` and
//! `mean_response_swap` are the same for the mean of the other responses of
//! its type (their lags, shapes and amplitudes all averaged): what an L2
//! forecaster reaches that knows a response comes but nothing else about
//! it (see [`reaction`]).

pub mod auc;
pub mod compare;
pub mod drift;
mod error;
pub mod eval;
pub mod forecaster;
pub mod locked;
pub mod pose;
pub mod reaction;
mod rng;
pub mod session;
pub mod stats;
pub mod svg;
pub mod table;
pub mod ttest;

pub use compare::{Frames, PairingUnit, SessionMeasure, SessionPair, compare, paired_samples, paired_sessions};
pub use drift::{DriftOptions, DriftReport, drift};
pub use error::EvalError;
pub use eval::{ApeSummary, EvalMode, EvalOptions, EvalReport, GroupAxes, ModeReport, NetworkApe, TypedApe, evaluate};
pub use forecaster::{ClockedForecaster, Forecaster, HoldLastPose, ModelForecaster, Recording, clock_ratio};
pub use locked::{LOCKED_LAGS_S, LockedCurve};
pub use reaction::{ProbePlan, ReactionOptions, ReactionReport, plan_probes, reaction_score};
pub use session::{Rows, SessionRef, SessionSource};
pub use table::{Figure6, ReactionTable, Table1, TableEntry, TableOptions, figure6, reaction_table, table1};
pub use ttest::{TTest, paired_t_test};
