//! Whole-session forecasts (teacher-forced or autoregressive from seed
//! frames) through the streaming forecaster, and the teacher-forced loss and
//! gradient of a session (`dram grad`).

use crate::error::ModelError;
use crate::model::{Inputs, Model, Workspace};
use dram_conv::SeqDims;
use dram_kernels::{Kernels, ShapeError};
use dram_loss::{LossDims, mse_backward, mse_forward};

/// A session's four streams, raw, `[T, dim]` row-major (MODEL.md's feature session).
#[derive(Debug, Clone, Copy)]
pub struct SessionStreams<'a> {
    /// Frames `T`.
    pub frames: usize,
    /// `[T, a]`.
    pub avatar_audio: &'a [f32],
    /// `[T, p]`.
    pub avatar_pose: &'a [f32],
    /// `[T, a]`.
    pub human_audio: &'a [f32],
    /// `[T, p]`.
    pub human_pose: &'a [f32],
}

impl SessionStreams<'_> {
    /// Checks the lengths against `a`, `p` and finiteness.
    pub fn validate(&self, a: usize, p: usize) -> Result<(), ModelError> {
        let op = "session";
        let t = self.frames;
        let chk = |arg: &'static str, v: &[f32], d: usize| -> Result<(), ModelError> {
            ShapeError::check_len(op, arg, ShapeError::product(op, arg, &[t, d])?, v.len())?;
            crate::error::check_finite(arg, v)
        };
        chk("avatar_audio", self.avatar_audio, a)?;
        chk("avatar_pose", self.avatar_pose, p)?;
        chk("human_audio", self.human_audio, a)?;
        chk("human_pose", self.human_pose, p)
    }
}

/// How the avatar's previous pose is obtained at each step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ForecastMode {
    /// Always the recorded pose (one-step predictions).
    TeacherForced,
    /// The recorded pose for frames `0..seed_frames`, the model's own output after.
    Autoregressive {
        /// Recorded frames before the first free-running step (at least 1).
        seed_frames: usize,
    },
}

/// A forecast of a whole session.
#[derive(Debug, Clone, PartialEq)]
pub struct Forecast {
    /// `[T, p]` raw: recorded rows before the first forecast, forecasts after.
    pub pose: Vec<f32>,
    /// `[T, p]` for DRAM (zeros where no forecast was made), else `None`.
    pub delta: Option<Vec<f32>>,
    /// The first row that is a forecast.
    pub first_forecast: usize,
    /// The two networks' own forecasts, for kinds whose monadic network's
    /// output `zm` feeds a dyadic network ([`Model::has_monadic_forecast`]:
    /// DRAM, DRAM w/o attention); `None` for the others.
    pub networks: Option<NetworkForecasts>,
}

/// What each network of DRAM (or DRAM w/o attention) forecast on its own,
/// raw like [`Forecast::pose`] (de-normalised; the recorded rows before the
/// first forecast). DRAM's pose is `zm + delta (zd - zm)` of these, in
/// normalised units; DRAM w/o attention's is `zd`.
#[derive(Debug, Clone, PartialEq)]
pub struct NetworkForecasts {
    /// `zm [T, p]`: the monadic network `f_m` (the avatar's audio and pose).
    pub monadic: Vec<f32>,
    /// `zd [T, p]`: the dyadic network `f_d` (the interlocutor and `zm`).
    pub dyadic: Vec<f32>,
}

impl Model {
    /// Forecasts a whole session frame by frame (see [`ForecastMode`]).
    ///
    /// Teacher-forced: row 0 is the recorded frame 0, row `t >= 1` the
    /// prediction from recorded frames `< t`. Autoregressive with `seed_frames
    /// = S`: rows `0..S` are recorded; row `t >= S` is predicted from the
    /// model's own rows `S..t` and the recorded rows `< S`.
    pub fn forecast(&self, k: &Kernels, s: &SessionStreams<'_>, mode: ForecastMode) -> Result<Forecast, ModelError> {
        self.forecast_with(k, s, mode, false)
    }

    /// [`Model::forecast`], optionally renormalising every fed-back pose to
    /// unit quaternions before it re-enters the model (MODEL.md feeds the raw
    /// output back; renormalising keeps long free runs on the unit sphere).
    pub fn forecast_with(
        &self,
        k: &Kernels,
        s: &SessionStreams<'_>,
        mode: ForecastMode,
        renormalize_feedback: bool,
    ) -> Result<Forecast, ModelError> {
        let (a, p) = (self.config().a, self.config().p);
        s.validate(a, p)?;
        let t_all = s.frames;
        let first = match mode {
            ForecastMode::TeacherForced => 1,
            ForecastMode::Autoregressive { seed_frames } => {
                if seed_frames == 0 {
                    return Err(ModelError::Incompatible(
                        "an autoregressive forecast needs at least 1 seed frame".into(),
                    ));
                }
                seed_frames
            }
        };
        let dram = self.config().kind == crate::Kind::Dram;
        let mut pose = s.avatar_pose.to_vec();
        let mut delta = dram.then(|| vec![0.0f32; t_all * p]);
        let mut networks = self
            .has_monadic_forecast()
            .then(|| NetworkForecasts { monadic: s.avatar_pose.to_vec(), dyadic: s.avatar_pose.to_vec() });
        let mut st = self.new_state();
        st.set_renormalize_feedback(renormalize_feedback);
        let row = |v: &[f32], t: usize, d: usize| v[t * d..(t + 1) * d].to_vec();
        for t in 1..t_all {
            let (xa, xh, yh) =
                (row(s.avatar_audio, t - 1, a), row(s.human_audio, t - 1, a), row(s.human_pose, t - 1, p));
            let observed = t - 1 < first || mode == ForecastMode::TeacherForced;
            let out = if observed {
                self.step_observed(k, &mut st, &xa, &s.avatar_pose[(t - 1) * p..t * p], &xh, &yh)?
            } else {
                self.step(k, &mut st, &xa, &xh, &yh)?
            };
            if t >= first {
                pose[t * p..(t + 1) * p].copy_from_slice(out.pose);
                if let (Some(d), Some(od)) = (delta.as_mut(), out.delta) {
                    d[t * p..(t + 1) * p].copy_from_slice(od);
                }
                if let Some(n) = networks.as_mut() {
                    let (zm, zd) = st.network_outputs();
                    let pa = &self.norm().avatar_pose;
                    pa.denormalize_frame(k, zm, &mut n.monadic[t * p..(t + 1) * p]);
                    pa.denormalize_frame(k, zd, &mut n.dyadic[t * p..(t + 1) * p]);
                }
            }
        }
        Ok(Forecast { pose, delta, first_forecast: first.min(t_all), networks })
    }

    /// Normalises a session into the shifted model inputs (frames `0..T-1`)
    /// and targets (frames `1..T`), `[1, T-1, dim]`.
    pub fn session_batch(&self, s: &SessionStreams<'_>) -> Result<SessionBatch, ModelError> {
        let (a, p) = (self.config().a, self.config().p);
        s.validate(a, p)?;
        let n = s.frames.saturating_sub(1);
        let norm = self.norm();
        let mut b = SessionBatch {
            frames: n,
            avatar_audio: vec![0.0; n * a],
            avatar_pose: vec![0.0; n * p],
            human_audio: vec![0.0; n * a],
            human_pose: vec![0.0; n * p],
            target: vec![0.0; n * p],
        };
        norm.avatar_audio.normalize(&s.avatar_audio[..n * a], &mut b.avatar_audio);
        norm.avatar_pose.normalize(&s.avatar_pose[..n * p], &mut b.avatar_pose);
        norm.human_audio.normalize(&s.human_audio[..n * a], &mut b.human_audio);
        norm.human_pose.normalize(&s.human_pose[..n * p], &mut b.human_pose);
        if n > 0 {
            norm.avatar_pose.normalize(&s.avatar_pose[p..(n + 1) * p], &mut b.target);
        }
        Ok(b)
    }

    /// The teacher-forced loss of MODEL.md over a whole session as one
    /// sequence (batch 1, normalised space, frames `1..T-1`) and its gradient
    /// for every parameter (the layout of [`Model::params`]).
    pub fn session_loss_and_grad(&self, k: &Kernels, s: &SessionStreams<'_>) -> Result<(f64, Vec<f32>), ModelError> {
        let b = self.session_batch(s)?;
        let seq = SeqDims::new(1, b.frames);
        let p = self.config().p;
        let mut ws = Workspace::new();
        let mut out = vec![0.0f32; b.frames * p];
        self.forward(k, seq, &b.inputs(), &mut ws, &mut out)?;
        let dims = LossDims::new(1, b.frames, p);
        let loss = mse_forward(dims, &out, &b.target, None)?;
        let mut dout = vec![0.0f32; out.len()];
        mse_backward(dims, &out, &b.target, None, 1.0, &mut dout, None)?;
        let mut grads = vec![0.0f32; self.params().len()];
        self.backward(k, seq, &mut ws, &dout, &mut grads, None)?;
        Ok((loss, grads))
    }
}

/// A session as one normalised, shifted sequence: inputs (frames `0..T-1`)
/// and targets (frames `1..T`).
#[derive(Debug, Clone, PartialEq)]
pub struct SessionBatch {
    /// `T - 1`.
    pub frames: usize,
    /// `[T-1, a]`.
    pub avatar_audio: Vec<f32>,
    /// `[T-1, p]`.
    pub avatar_pose: Vec<f32>,
    /// `[T-1, a]`.
    pub human_audio: Vec<f32>,
    /// `[T-1, p]`.
    pub human_pose: Vec<f32>,
    /// `[T-1, p]`: the avatar's pose at frames `1..T`.
    pub target: Vec<f32>,
}

impl SessionBatch {
    /// The inputs as borrowed [`Inputs`].
    pub fn inputs(&self) -> Inputs<'_> {
        Inputs {
            avatar_audio: &self.avatar_audio,
            avatar_pose: &self.avatar_pose,
            human_audio: &self.human_audio,
            human_pose: &self.human_pose,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Kind;
    use crate::model::testutil::all_models;
    use dram_testing::{Rng, check_close};

    /// The networks' own forecasts: present exactly for the kinds with a
    /// monadic network feeding a dyadic one; teacher-forced they are the
    /// batch forward's `zm` and `zd`, and DRAM's pose and `delta` are their
    /// mixture (DRAM w/o attention's pose is `zd`), free running too.
    #[test]
    fn network_forecasts_are_zm_and_zd() {
        let (t, a, p) = (23usize, 3usize, 8usize);
        let mut rng = Rng::new(7);
        let (x, y, xh, yh) = (
            rng.vec_f32(t * a, -1.0, 1.0),
            rng.vec_f32(t * p, -1.0, 1.0),
            rng.vec_f32(t * a, -1.0, 1.0),
            rng.vec_f32(t * p, -1.0, 1.0),
        );
        let s = SessionStreams { frames: t, avatar_audio: &x, avatar_pose: &y, human_audio: &xh, human_pose: &yh };
        let k = crate::kernels();
        let mut seen = [0usize; 2];
        for m in all_models(5, 0.2) {
            let kind = m.config().kind;
            let name = format!("{kind} {}", m.config().variant());
            let b = m.session_batch(&s).unwrap();
            let mut ws = Workspace::new();
            let mut out = vec![0.0f32; (t - 1) * p];
            m.forward(k, SeqDims::new(1, t - 1), &b.inputs(), &mut ws, &mut out).unwrap();
            let norm = &m.norm().avatar_pose;
            for mode in [ForecastMode::TeacherForced, ForecastMode::Autoregressive { seed_frames: 4 }] {
                let f = m.forecast(k, &s, mode).unwrap();
                assert_eq!(f.networks.is_some(), m.has_monadic_forecast(), "{name}");
                let Some(n) = &f.networks else { continue };
                let first = f.first_forecast;
                assert_eq!(&n.monadic[..first * p], &y[..first * p], "{name}: recorded rows");
                assert_eq!(&n.dyadic[..first * p], &y[..first * p], "{name}: recorded rows");
                if mode == ForecastMode::TeacherForced {
                    let (mut zm, mut zd) = (vec![0.0f32; (t - 1) * p], vec![0.0f32; (t - 1) * p]);
                    norm.denormalize(ws.zm(), &mut zm);
                    norm.denormalize(ws.zd(), &mut zd);
                    check_close(&format!("{name} zm"), &n.monadic[p..], &zm, 1e-5, 1e-5).unwrap();
                    check_close(&format!("{name} zd"), &n.dyadic[p..], &zd, 1e-5, 1e-5).unwrap();
                }
                let rows = |v: &[f32]| {
                    let mut o = vec![0.0f32; v.len() - first * p];
                    norm.normalize(&v[first * p..], &mut o);
                    o
                };
                let (zm, zd, pose) = (rows(&n.monadic), rows(&n.dyadic), rows(&f.pose));
                if kind == Kind::Dram {
                    seen[0] += 1;
                    let d = f.delta.as_ref().unwrap();
                    let want_d: Vec<f32> = zm.iter().zip(&zd).map(|(m, d)| (d - m).abs().tanh()).collect();
                    let want_y: Vec<f32> = zm.iter().zip(&zd).zip(&want_d).map(|((m, z), w)| m + w * (z - m)).collect();
                    check_close(&format!("{name} delta"), &d[first * p..], &want_d, 1e-5, 1e-5).unwrap();
                    check_close(&format!("{name} pose"), &pose, &want_y, 1e-5, 1e-5).unwrap();
                } else {
                    seen[1] += 1;
                    check_close(&format!("{name} pose"), &pose, &zd, 1e-5, 1e-5).unwrap();
                }
            }
        }
        assert!(seen[0] >= 4 && seen[1] >= 4, "{seen:?}");
    }
}
