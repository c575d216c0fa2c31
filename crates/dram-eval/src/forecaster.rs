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

use dram_model::{Forecast, ForecastMode, Kernels, Model, ModelError, SessionStreams};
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
        }
    }

    fn check(&self, s: &SessionRef<'_>) -> Result<(), EvalError> {
        s.check_shapes()?;
        let c = self.model.config();
        let fps = s.fps();
        if (fps - c.fps).abs() > 1e-9 * c.fps.max(1.0) {
            return Err(EvalError::session(
                s.name,
                "meta.json: fps",
                format!(
                    "{fps} fps, but the model was trained at {} fps (re-import the data at the model's rate)",
                    c.fps
                ),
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

    fn forecast(&self, s: &SessionStreams<'_>, mode: ForecastMode) -> Result<Forecast, ModelError> {
        self.model.forecast_with(self.kernels, s, mode, self.renormalize_feedback)
    }
}

/// The recorded pose itself: zero error, the reference that scores 1.
#[derive(Debug, Clone, Copy, Default)]
pub struct Recording;

impl Forecaster for Recording {
    fn info(&self) -> ForecasterInfo {
        ForecasterInfo { name: "recording".into(), kind: None, variant: None, fps: None, renormalize_feedback: None }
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
}
