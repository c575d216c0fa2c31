//! What is evaluated: anything that forecasts the avatar's pose over a clip
//! of a session. A [`ModelForecaster`] runs a `dram_model::Model` through its
//! streaming API; [`Recording`] (the recorded pose itself) and
//! [`HoldLastPose`] (the last observed pose, held) are the references the
//! scores are normalised against.
//!
//! Every forecaster follows `dram_model::Model::forecast`'s convention: rows
//! `0..first_forecast` of the result are the recorded pose, row `t >=
//! first_forecast` the forecast of frame `t` made from frames `< t`
//! (autoregressive with `seed_frames = S`: `first_forecast = S`, the avatar's
//! own pose recorded below `S` and fed back from `S` on; teacher-forced:
//! `first_forecast = 1`, always the recorded previous pose).

use dram_model::{Forecast, ForecastMode, Kernels, Model, ModelError, NetworkForecasts, SessionStreams};
use serde::{Deserialize, Serialize};

use crate::error::EvalError;
use crate::session::SessionRef;

/// What a report says about the forecaster it evaluated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ForecasterInfo {
    /// A label, e.g. `dram tcn` or `hold_last_pose`.
    pub name: String,
    /// The model kind (MODEL.md name), for models.
    pub kind: Option<String>,
    /// The variant (`tcn` / `lstm`), for models.
    pub variant: Option<String>,
    /// The model's frame rate, for models.
    pub fps: Option<f64>,
    /// Whether fed-back quaternions are renormalised (models only).
    pub renormalize_feedback: Option<bool>,
    /// The rate the forecast was drawn at, where it is above the model's
    /// ([`ClockedForecaster`]); absent otherwise and in older reports.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output_fps: Option<f64>,
}

/// A pose forecaster over clips of sessions.
pub trait Forecaster: Sync {
    /// What the reports record about it.
    fn info(&self) -> ForecasterInfo;

    /// Checks that the forecaster can run on `session` (frame rate, joints,
    /// audio width); the error names the session and field.
    fn check(&self, session: &SessionRef<'_>) -> Result<(), EvalError> {
        session.check_shapes()
    }

    /// Forecasts a clip (see the module documentation for the row convention).
    fn forecast(&self, clip: &SessionStreams<'_>, mode: ForecastMode) -> Result<Forecast, ModelError>;
}

fn first_row(mode: ForecastMode, frames: usize) -> Result<usize, ModelError> {
    match mode {
        ForecastMode::TeacherForced => Ok(1.min(frames)),
        ForecastMode::Autoregressive { seed_frames: 0 } => {
            Err(ModelError::Incompatible("an autoregressive forecast needs at least 1 seed frame".into()))
        }
        ForecastMode::Autoregressive { seed_frames } => Ok(seed_frames.min(frames)),
    }
}

/// A model, run frame by frame through `new_state` / `step_observed` /
/// `step` (so exactly what an embedded avatar computes).
#[derive(Debug, Clone, Copy)]
pub struct ModelForecaster<'m> {
    /// The model.
    pub model: &'m Model,
    /// The kernels to run it with (`dram_model::kernels()`).
    pub kernels: &'static Kernels,
    /// Whether fed-back quaternions are renormalised to unit length before
    /// they re-enter the model (`ForecastState::set_renormalize_feedback`).
    pub renormalize_feedback: bool,
}

impl<'m> ModelForecaster<'m> {
    /// The model with the host's kernels and the given feedback setting.
    pub fn new(model: &'m Model, renormalize_feedback: bool) -> ModelForecaster<'m> {
        ModelForecaster { model, kernels: dram_model::kernels(), renormalize_feedback }
    }
}

impl Forecaster for ModelForecaster<'_> {
    fn info(&self) -> ForecasterInfo {
        let c = self.model.config();
        ForecasterInfo {
            name: format!("{} {}", c.kind.name(), c.variant().name()),
            kind: Some(c.kind.name().to_string()),
            variant: Some(c.variant().name().to_string()),
            fps: Some(c.fps),
            renormalize_feedback: Some(self.renormalize_feedback),
            output_fps: None,
        }
    }

    fn check(&self, s: &SessionRef<'_>) -> Result<(), EvalError> {
        check_model_session(self.model, s, 1)
    }

    fn forecast(&self, s: &SessionStreams<'_>, mode: ForecastMode) -> Result<Forecast, ModelError> {
        self.model.forecast_with(self.kernels, s, mode, self.renormalize_feedback)
    }
}

/// Checks `s` against `model`: joints, audio width, and a frame rate of
/// `ratio` times the model's.
fn check_model_session(model: &Model, s: &SessionRef<'_>, ratio: usize) -> Result<(), EvalError> {
    s.check_shapes()?;
    let c = model.config();
    let fps = s.fps();
    let want = c.fps * ratio as f64;
    if (fps - want).abs() > 1e-9 * want.max(1.0) {
        let hint = if ratio == 1 {
            "re-import the data at the model's rate, or at a whole multiple of it to draw the forecast at that rate"
                .to_string()
        } else {
            format!("drawn at {ratio} times the model's rate")
        };
        return Err(EvalError::session(
            s.name,
            "meta.json: fps",
            format!("{fps} fps, but the model was trained at {} fps ({hint})", c.fps),
        ));
    }
    if s.data.meta.joints != c.joints {
        return Err(EvalError::session(
            s.name,
            "meta.json: joints",
            format!("{:?} differ from the model's joints {:?}", s.data.meta.joints, c.joints),
        ));
    }
    if s.data.avatar_audio.cols != c.a {
        return Err(EvalError::session(
            s.name,
            "avatar_audio",
            format!(
                "{} audio features per frame, but the model reads {} (use the featurizer it was trained with)",
                s.data.avatar_audio.cols, c.a
            ),
        ));
    }
    Ok(())
}

/// How many times `model_fps` the rate `session_fps` is, if a whole number
/// of at least 2 (to one part in a million); `None` otherwise.
pub fn clock_ratio(model_fps: f64, session_fps: f64) -> Option<usize> {
    if !(model_fps.is_finite() && model_fps > 0.0 && session_fps.is_finite()) {
        return None;
    }
    let r = (session_fps / model_fps).round();
    ((2.0..=1000.0).contains(&r) && (session_fps - r * model_fps).abs() <= 1e-6 * session_fps).then_some(r as usize)
}

/// A model run at its own rate on sessions at `ratio` times that rate, its
/// forecast drawn at the sessions' rate by [`dram_model::upsample_poses`]
/// (what a host drawing between model frames shows, see
/// `dram_model::clock`): the model reads every `ratio`-th frame of the
/// clip, from its first; row `u` of the result is the slerp of model rows
/// `u / ratio` and `u / ratio + 1` at `(u % ratio) / ratio`, so it reads
/// only the clip's inputs before `u`. Free running from `S` seed frames
/// the model is seeded with its rows `j < ceil(S / ratio)` (recorded frames
/// `j ratio < S`); teacher-forced, each model row reads the recorded pose
/// one model frame (`ratio` frames) before it. `delta` is interpolated
/// linearly (from the first forecast's where the earlier model row is a
/// recorded one), the networks' own forecasts like the pose; rows before
/// the first forecast are the recording.
#[derive(Debug, Clone, Copy)]
pub struct ClockedForecaster<'m> {
    /// The model and how it is run.
    pub inner: ModelForecaster<'m>,
    /// Session frames per model frame (at least 2).
    pub ratio: usize,
}

/// Rows `0, r, 2r, ...` of `[T, d]` and, where `T - 1` is not a multiple of
/// `r`, the last of them again (its forecast then exists for the rows after
/// it: row `j` of a forecast reads only inputs of rows before `j`).
fn decimate(v: &[f32], frames: usize, d: usize, r: usize, pad: bool) -> Vec<f32> {
    let mut out: Vec<f32> = (0..frames).step_by(r).flat_map(|t| v[t * d..(t + 1) * d].iter().copied()).collect();
    if pad {
        let last = out[out.len() - d..].to_vec();
        out.extend_from_slice(&last);
    }
    out
}

impl Forecaster for ClockedForecaster<'_> {
    fn info(&self) -> ForecasterInfo {
        let mut i = self.inner.info();
        i.output_fps = Some(self.inner.model.config().fps * self.ratio as f64);
        i
    }

    fn check(&self, s: &SessionRef<'_>) -> Result<(), EvalError> {
        check_model_session(self.inner.model, s, self.ratio)
    }

    fn forecast(&self, s: &SessionStreams<'_>, mode: ForecastMode) -> Result<Forecast, ModelError> {
        let r = self.ratio;
        if r < 2 {
            return Err(ModelError::Config { field: "ratio".into(), message: format!("= {r} must be at least 2") });
        }
        let c = self.inner.model.config();
        s.validate(c.a, c.p)?;
        let n = s.frames;
        if n == 0 {
            return self.inner.forecast(s, mode);
        }
        let first = first_row(mode, n)?;
        let pad = !(n - 1).is_multiple_of(r);
        let m = n.div_ceil(r) + usize::from(pad);
        let (avatar_audio, avatar_pose, human_audio, human_pose) = (
            decimate(s.avatar_audio, n, c.a, r, pad),
            decimate(s.avatar_pose, n, c.p, r, pad),
            decimate(s.human_audio, n, c.a, r, pad),
            decimate(s.human_pose, n, c.p, r, pad),
        );
        let clip = SessionStreams {
            frames: m,
            avatar_audio: &avatar_audio,
            avatar_pose: &avatar_pose,
            human_audio: &human_audio,
            human_pose: &human_pose,
        };
        let model_mode = match mode {
            ForecastMode::TeacherForced => ForecastMode::TeacherForced,
            ForecastMode::Autoregressive { seed_frames } => {
                ForecastMode::Autoregressive { seed_frames: seed_frames.div_ceil(r) }
            }
        };
        let f = self.inner.forecast(&clip, model_mode)?;
        let p = c.p;
        let draw = |rows: &[f32]| -> Result<Vec<f32>, ModelError> {
            let mut out = dram_model::upsample_poses(rows, p, r, n)?;
            out[..first * p].copy_from_slice(&s.avatar_pose[..first * p]);
            Ok(out)
        };
        let pose = draw(&f.pose)?;
        let networks = match &f.networks {
            Some(nw) => Some(NetworkForecasts { monadic: draw(&nw.monadic)?, dyadic: draw(&nw.dyadic)? }),
            None => None,
        };
        let model_first = f.first_forecast;
        let delta = f.delta.as_ref().map(|d| {
            let mut out = vec![0.0f32; n * p];
            for u in first..n {
                let (k, k1, w) = dram_model::draw_position(u, r, m);
                // A recorded model row has no residual (zeros): the rows
                // drawn after it take the first forecast's.
                let w = if k1 != k && k < model_first { 1.0 } else { w };
                for i in 0..p {
                    out[u * p + i] = d[k * p + i] + w * (d[k1 * p + i] - d[k * p + i]);
                }
            }
            out
        });
        Ok(Forecast { pose, delta, first_forecast: first, networks })
    }
}

/// The recorded pose itself: zero error, the reference that scores 1.
#[derive(Debug, Clone, Copy, Default)]
pub struct Recording;

impl Forecaster for Recording {
    fn info(&self) -> ForecasterInfo {
        ForecasterInfo {
            name: "recording".into(),
            kind: None,
            variant: None,
            fps: None,
            renormalize_feedback: None,
            output_fps: None,
        }
    }

    fn forecast(&self, s: &SessionStreams<'_>, mode: ForecastMode) -> Result<Forecast, ModelError> {
        let first = first_row(mode, s.frames)?;
        Ok(Forecast { pose: s.avatar_pose.to_vec(), delta: None, first_forecast: first, networks: None })
    }
}

/// "Hold the last pose": every forecast row is the last recorded row before
/// it (autoregressive: row `S - 1` held from `S` on; teacher-forced: row
/// `t - 1`, a zero-velocity one-step forecast). A still pose: REACT 0.
#[derive(Debug, Clone, Copy, Default)]
pub struct HoldLastPose;

impl Forecaster for HoldLastPose {
    fn info(&self) -> ForecasterInfo {
        ForecasterInfo {
            name: "hold_last_pose".into(),
            kind: None,
            variant: None,
            fps: None,
            renormalize_feedback: None,
            output_fps: None,
        }
    }

    fn forecast(&self, s: &SessionStreams<'_>, mode: ForecastMode) -> Result<Forecast, ModelError> {
        let n = s.frames;
        let p = s.avatar_pose.len().checked_div(n).unwrap_or(0);
        let first = first_row(mode, n)?;
        let mut pose = s.avatar_pose.to_vec();
        for t in first.max(1)..n {
            let src = if mode == ForecastMode::TeacherForced { t - 1 } else { first - 1 };
            pose[t * p..(t + 1) * p].copy_from_slice(&s.avatar_pose[src * p..(src + 1) * p]);
        }
        Ok(Forecast { pose, delta: None, first_forecast: first, networks: None })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::testutil::nod_session;
    use dram_model::{Kind, ModelConfig, Preset, Variant};

    fn joints() -> Vec<String> {
        dram_data::skeleton::MODEL_JOINTS.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn model_forecaster_equals_model_forecast_without_renormalisation() {
        let s = nod_session(3.0, 30.0, &[1.0], 0.3, 0.5, 0.3, "t");
        let r = SessionRef::new("t", &s);
        let st = r.streams(0, r.frames()).unwrap();
        for variant in [Variant::Tcn, Variant::Lstm] {
            for kind in [Kind::Dram, Kind::AvatarMonadic] {
                let m =
                    Model::init(ModelConfig::new(kind, variant, Preset::Tiny, 2, joints(), 30.0).unwrap(), 3).unwrap();
                let f = ModelForecaster::new(&m, false);
                for mode in [ForecastMode::TeacherForced, ForecastMode::Autoregressive { seed_frames: 20 }] {
                    let want = m.forecast(dram_model::kernels(), &st, mode).unwrap();
                    assert_eq!(f.forecast(&st, mode).unwrap(), want, "{kind} {variant} {mode:?}");
                }
                let ren =
                    ModelForecaster::new(&m, true).forecast(&st, ForecastMode::Autoregressive { seed_frames: 20 });
                let plain = f.forecast(&st, ForecastMode::Autoregressive { seed_frames: 20 }).unwrap();
                // Renormalised feedback changes the free-running rows only.
                let ren = ren.unwrap();
                assert_eq!(ren.pose[..21 * 48], plain.pose[..21 * 48]);
                assert_ne!(ren.pose, plain.pose);
                assert!(f.forecast(&st, ForecastMode::Autoregressive { seed_frames: 0 }).is_err());
            }
        }
    }

    #[test]
    fn model_checks_name_the_field() {
        let s = nod_session(1.0, 30.0, &[], 0.3, 0.5, 0.3, "t");
        let m = Model::init(ModelConfig::new(Kind::Dram, Variant::Tcn, Preset::Tiny, 2, joints(), 90.0).unwrap(), 1)
            .unwrap();
        let e = ModelForecaster::new(&m, true).check(&SessionRef::new("s9", &s)).unwrap_err().to_string();
        assert!(e.contains("s9") && e.contains("meta.json: fps") && e.contains("90"), "{e}");
        let m = Model::init(ModelConfig::new(Kind::Dram, Variant::Tcn, Preset::Tiny, 3, joints(), 30.0).unwrap(), 1)
            .unwrap();
        let e = ModelForecaster::new(&m, true).check(&SessionRef::new("s9", &s)).unwrap_err().to_string();
        assert!(e.contains("avatar_audio") && e.contains("reads 3"), "{e}");
    }

    #[test]
    fn references() {
        let s = nod_session(2.0, 10.0, &[0.5], 0.3, 0.5, 0.3, "t");
        let r = SessionRef::new("t", &s);
        let st = r.streams(0, r.frames()).unwrap();
        let rec = Recording.forecast(&st, ForecastMode::Autoregressive { seed_frames: 3 }).unwrap();
        assert_eq!(rec.pose, s.avatar_pose.data);
        assert_eq!(rec.first_forecast, 3);
        let hold = HoldLastPose.forecast(&st, ForecastMode::Autoregressive { seed_frames: 3 }).unwrap();
        for t in 3..20 {
            assert_eq!(hold.pose[t * 48..(t + 1) * 48], s.avatar_pose.data[2 * 48..3 * 48]);
        }
        assert_eq!(hold.pose[..3 * 48], s.avatar_pose.data[..3 * 48]);
        let tf = HoldLastPose.forecast(&st, ForecastMode::TeacherForced).unwrap();
        assert_eq!(tf.pose[9 * 48..10 * 48], s.avatar_pose.data[8 * 48..9 * 48]);
        assert_eq!(tf.first_forecast, 1);
    }

    fn streams_of(s: &dram_data::session::FeatureSession) -> (Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>) {
        (s.avatar_audio.data.clone(), s.avatar_pose.data.clone(), s.human_audio.data.clone(), s.human_pose.data.clone())
    }

    fn unit_rows(v: &[f32]) -> Vec<f32> {
        dram_model::upsample_poses(v, 48, 1, v.len() / 48).unwrap()
    }

    #[test]
    fn a_clocked_model_is_the_model_at_its_rate_slerped_between_frames() {
        // 90 fps session, model at 30: rows 3j of the drawn forecast are the
        // model's rows j on every third frame; rows between are slerps.
        let s = nod_session(2.0, 90.0, &[0.8], 0.3, 0.5, 0.3, "t");
        let n = s.avatar_pose.rows;
        let r = SessionRef::new("t", &s);
        let st = r.streams(0, n).unwrap();
        for (kind, variant) in
            [(Kind::Dram, Variant::Tcn), (Kind::Dram, Variant::Lstm), (Kind::HumanMonadic, Variant::Tcn)]
        {
            let m = Model::init(ModelConfig::new(kind, variant, Preset::Tiny, 2, joints(), 30.0).unwrap(), 5).unwrap();
            let inner = ModelForecaster::new(&m, true);
            let cf = ClockedForecaster { inner, ratio: 3 };
            cf.check(&r).unwrap();
            assert_eq!(cf.info().output_fps, Some(90.0));
            for (mode, model_mode) in [
                (ForecastMode::TeacherForced, ForecastMode::TeacherForced),
                (ForecastMode::Autoregressive { seed_frames: 31 }, ForecastMode::Autoregressive { seed_frames: 11 }),
            ] {
                let got = cf.forecast(&st, mode).unwrap();
                let (aa, ap, ha, hp) = streams_of(&s);
                let pick = |v: &[f32], d: usize| -> Vec<f32> {
                    (0..n).step_by(3).flat_map(|t| v[t * d..(t + 1) * d].to_vec()).collect()
                };
                let mm = n.div_ceil(3);
                let (da, dp, dh, dhp) = (pick(&aa, 2), pick(&ap, 48), pick(&ha, 2), pick(&hp, 48));
                let clip = SessionStreams {
                    frames: mm,
                    avatar_audio: &da,
                    avatar_pose: &dp,
                    human_audio: &dh,
                    human_pose: &dhp,
                };
                let want = inner.forecast(&clip, model_mode).unwrap();
                let want_unit = unit_rows(&want.pose);
                let first = got.first_forecast;
                assert_eq!(first, if mode == ForecastMode::TeacherForced { 1 } else { 31 });
                assert_eq!(got.pose[..first * 48], s.avatar_pose.data[..first * 48], "recorded rows");
                for u in first..n {
                    let (k, w) = (u / 3, (u % 3) as f32 / 3.0);
                    let mut e = [0.0f32; 48];
                    let k1 = (k + 1).min(mm - 1);
                    dram_model::slerp_pose(
                        &want.pose[k * 48..(k + 1) * 48],
                        &want.pose[k1 * 48..(k1 + 1) * 48],
                        w,
                        &mut e,
                    )
                    .unwrap();
                    if k + 1 < mm || u % 3 == 0 {
                        for (g, x) in got.pose[u * 48..(u + 1) * 48].iter().zip(&e) {
                            assert!((g - x).abs() < 1e-6, "{kind} {mode:?} row {u}");
                        }
                    }
                    if u % 3 == 0 {
                        assert_eq!(got.pose[u * 48..(u + 1) * 48], want_unit[k * 48..(k + 1) * 48]);
                    }
                }
                if let (Some(gd), Some(wd)) = (&got.delta, &want.delta)
                    && first % 3 != 0
                    && first > 1
                {
                    // Rows drawn after the last recorded model row take the
                    // first forecast's residual, not a blend with its zeros.
                    let k1 = first.div_ceil(3);
                    for u in first..3 * k1 {
                        assert_eq!(gd[u * 48..(u + 1) * 48], wd[k1 * 48..(k1 + 1) * 48], "row {u}");
                    }
                }
                if let (Some(gd), Some(wd)) = (&got.delta, &want.delta) {
                    let u = first + 4 - first % 3; // a row 1/3 past a model frame
                    let k = u / 3;
                    let e = wd[k * 48] + (wd[(k + 1) * 48] - wd[k * 48]) / 3.0;
                    assert!((gd[u * 48] - e).abs() < 1e-6);
                    assert_eq!(gd[..first * 48].iter().filter(|v| **v != 0.0).count(), 0);
                }
                assert_eq!(got.networks.is_some(), kind == Kind::Dram);
            }
        }
    }

    #[test]
    fn a_clocked_forecast_reads_only_earlier_inputs() {
        // Changing every input from row c on leaves rows 0..=c unchanged, at
        // every phase of c against the model clock, and so does cutting the
        // clip after row c (the last rows then come from the padded frame).
        let s = nod_session(1.5, 90.0, &[0.5], 0.3, 0.5, 0.3, "t");
        let n = s.avatar_pose.rows;
        let m = Model::init(ModelConfig::new(Kind::Dram, Variant::Tcn, Preset::Tiny, 2, joints(), 30.0).unwrap(), 2)
            .unwrap();
        let cf = ClockedForecaster { inner: ModelForecaster::new(&m, true), ratio: 3 };
        let (aa, ap, ha, hp) = streams_of(&s);
        let full = SessionStreams { frames: n, avatar_audio: &aa, avatar_pose: &ap, human_audio: &ha, human_pose: &hp };
        for seed in [30usize, 31, 32] {
            // Free running, the recorded pose from the seed on is never read.
            let mode = ForecastMode::Autoregressive { seed_frames: seed };
            let p2: Vec<f32> = ap.iter().enumerate().map(|(i, &x)| if i / 48 >= seed { x + 0.7 } else { x }).collect();
            let cut = SessionStreams { avatar_pose: &p2, ..full };
            assert_eq!(cf.forecast(&cut, mode).unwrap(), cf.forecast(&full, mode).unwrap(), "seed {seed}");
        }
        for mode in [ForecastMode::TeacherForced, ForecastMode::Autoregressive { seed_frames: 30 }] {
            let base = cf.forecast(&full, mode).unwrap();
            for c in [40usize, 41, 42, 69, 70, n - 2, n - 1] {
                let bump = |v: &[f32], d: usize| -> Vec<f32> {
                    v.iter().enumerate().map(|(i, &x)| if i / d >= c { x + 0.7 } else { x }).collect()
                };
                let (a2, p2, h2, hp2) = (bump(&aa, 2), bump(&ap, 48), bump(&ha, 2), bump(&hp, 48));
                let cut = SessionStreams {
                    frames: n,
                    avatar_audio: &a2,
                    avatar_pose: &p2,
                    human_audio: &h2,
                    human_pose: &hp2,
                };
                let got = cf.forecast(&cut, mode).unwrap();
                assert_eq!(got.pose[..(c + 1) * 48], base.pose[..(c + 1) * 48], "{mode:?} cut at {c}");
                // The model reads every third row, so only those reach later rows.
                if c % 3 == 0 && c + 1 < n {
                    assert_ne!(got.pose[(c + 1) * 48..], base.pose[(c + 1) * 48..], "{mode:?} {c}");
                }
                // Truncated to c + 1 rows, the forecast is the same too.
                let short = SessionStreams {
                    frames: c + 1,
                    avatar_audio: &aa[..(c + 1) * 2],
                    avatar_pose: &ap[..(c + 1) * 48],
                    human_audio: &ha[..(c + 1) * 2],
                    human_pose: &hp[..(c + 1) * 48],
                };
                assert_eq!(
                    cf.forecast(&short, mode).unwrap().pose[..],
                    base.pose[..(c + 1) * 48],
                    "{mode:?} {c} short"
                );
            }
        }
    }

    #[test]
    fn clock_ratios_and_their_errors() {
        assert_eq!(clock_ratio(30.0, 90.0), Some(3));
        assert_eq!(clock_ratio(30.0, 60.00001), Some(2));
        assert_eq!(clock_ratio(30.0, 30.0), None);
        assert_eq!(clock_ratio(30.0, 75.0), None);
        assert_eq!(clock_ratio(30.0, 15.0), None);
        assert_eq!(clock_ratio(0.0, 90.0), None);
        let s = nod_session(1.0, 75.0, &[], 0.3, 0.5, 0.3, "t");
        let m = Model::init(ModelConfig::new(Kind::Dram, Variant::Tcn, Preset::Tiny, 2, joints(), 30.0).unwrap(), 1)
            .unwrap();
        let e = ModelForecaster::new(&m, true).check(&SessionRef::new("s4", &s)).unwrap_err().to_string();
        assert!(e.contains("s4") && e.contains("75 fps") && e.contains("whole multiple"), "{e}");
        let cf = ClockedForecaster { inner: ModelForecaster::new(&m, true), ratio: 3 };
        let e = cf.check(&SessionRef::new("s4", &s)).unwrap_err().to_string();
        assert!(e.contains("s4") && e.contains("3 times"), "{e}");
        let s90 = nod_session(1.0, 90.0, &[], 0.3, 0.5, 0.3, "t");
        let r = SessionRef::new("t", &s90);
        let st = r.streams(0, r.frames()).unwrap();
        let bad = ClockedForecaster { inner: ModelForecaster::new(&m, true), ratio: 1 };
        assert!(bad.forecast(&st, ForecastMode::TeacherForced).unwrap_err().to_string().contains("ratio"));
    }
}
