//! The streaming forecaster: per-avatar state apart from the shared,
//! immutable [`Model`]. One call advances one frame and allocates nothing.
//!
//! Step `t` takes the avatar's audio, the interlocutor's audio and pose of
//! frame `t-1` (the latest ones available) and returns the forecast of the
//! avatar's pose at frame `t`. The avatar's own pose at `t-1` is the state's
//! previous output ([`Model::step`], free running) or a recorded pose
//! ([`Model::step_observed`], for seeding). Values in and out are raw
//! (not normalised); the model's statistics are applied inside.
//!
//! The state holds, per network, a ring buffer of `(K-1) d` frames per
//! dilated convolution (TCN) or `(h, c)` per layer (LSTM), and the previous
//! output. Before the first output it holds the mean avatar pose of the
//! training data (normalised zero), or the pose given to
//! [`ForecastState::reset_with_pose`].

use crate::config::{Kind, ModelConfig};
use crate::error::{ModelError, check_finite};
use crate::model::{Model, NetStream, Part, parts};
use crate::norm::Normalization;
use dram_kernels::{Kernels, ShapeError};

/// The streaming state of one avatar. `Clone` is a cheap snapshot.
#[derive(Debug, Clone)]
pub struct ForecastState {
    shape: (Kind, crate::config::NetSize, usize, usize),
    nets: Vec<NetStream>,
    net_in: [Vec<f32>; 2],
    outs: [Vec<f32>; 2],
    /// Normalised inputs of the current step.
    x: Vec<f32>,
    xh: Vec<f32>,
    yh: Vec<f32>,
    /// Normalised `y_{t-1}`.
    y_prev: Vec<f32>,
    /// Normalised prediction, raw prediction, and delta of the last step.
    y_norm: Vec<f32>,
    pose: Vec<f32>,
    delta: Vec<f32>,
    frames: u64,
    renormalize: bool,
}

/// What one step returns (borrowed from the state until the next call).
#[derive(Debug, Clone, Copy)]
pub struct StepOutput<'a> {
    /// The forecast avatar pose `[p]`, raw (quaternions as the model outputs
    /// them; normalise before forward kinematics).
    pub pose: &'a [f32],
    /// DRAM's dyadic residual vector `[p]` of this step; `None` for other kinds.
    pub delta: Option<&'a [f32]>,
}

fn shape_of(c: &ModelConfig) -> (Kind, crate::config::NetSize, usize, usize) {
    (c.kind, c.size, c.a, c.p)
}

impl ForecastState {
    /// Frames consumed since the last reset.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Back to the start of a sequence, the previous pose set to the mean
    /// avatar pose of the training data.
    pub fn reset(&mut self) {
        for n in &mut self.nets {
            n.reset();
        }
        self.y_prev.fill(0.0);
        self.delta.fill(0.0);
        self.pose.fill(0.0);
        self.frames = 0;
    }

    /// [`ForecastState::reset`], then the previous pose set to `pose` (raw `[p]`).
    pub fn reset_with_pose(&mut self, model: &Model, pose: &[f32]) -> Result<(), ModelError> {
        self.check_model(model)?;
        ShapeError::check_len("reset_with_pose", "pose", model.config().p, pose.len())?;
        check_finite("pose", pose)?;
        self.reset();
        model.norm().avatar_pose.normalize(pose, &mut self.y_prev);
        Ok(())
    }

    /// Whether fed-back poses are renormalised to unit quaternions (raw
    /// space) before they re-enter the model; off by default (MODEL.md).
    pub fn set_renormalize_feedback(&mut self, on: bool) {
        self.renormalize = on;
    }

    /// The last forecast (raw `[p]`), or zeros before the first step.
    pub fn last_pose(&self) -> &[f32] {
        &self.pose
    }

    /// The DRAM residual vector of the last step (zeros for other kinds).
    pub fn last_delta(&self) -> &[f32] {
        &self.delta
    }

    /// Normalises one frame of inputs into the state's buffers; an observed
    /// pose replaces the fed-back one. Inputs are checked by the caller.
    pub(crate) fn load_inputs(
        &mut self,
        norm: &Normalization,
        avatar_audio: &[f32],
        human_audio: &[f32],
        human_pose: &[f32],
        avatar_pose: Option<&[f32]>,
    ) {
        norm.avatar_audio.normalize(avatar_audio, &mut self.x);
        norm.human_audio.normalize(human_audio, &mut self.xh);
        norm.human_pose.normalize(human_pose, &mut self.yh);
        if let Some(y) = avatar_pose {
            norm.avatar_pose.normalize(y, &mut self.y_prev);
        }
    }

    /// The normalised input part of the current step.
    pub(crate) fn input_part(&self, part: Part) -> &[f32] {
        match part {
            Part::X => &self.x,
            Part::Y => &self.y_prev,
            Part::Xh => &self.xh,
            Part::Yh => &self.yh,
            Part::Zm => &self.outs[0],
        }
    }

    /// The streaming state of network `slot`.
    pub(crate) fn net_stream(&mut self, slot: usize) -> &mut NetStream {
        &mut self.nets[slot]
    }

    /// The normalised outputs of the first and the second network at the
    /// last step (`zm` and `zd` for DRAM; the second is empty for one-network
    /// kinds).
    pub(crate) fn network_outputs(&self) -> (&[f32], &[f32]) {
        (&self.outs[0], &self.outs[1])
    }

    pub(crate) fn net_stream_ref(&self, slot: usize) -> &NetStream {
        &self.nets[slot]
    }

    /// Records the step's normalised prediction (and delta): de-normalises
    /// it into the output and feeds it back as the next step's pose.
    pub(crate) fn finish_step(&mut self, k: &Kernels, norm: &Normalization, y_norm: &[f32], delta: Option<&[f32]>) {
        self.y_norm.copy_from_slice(y_norm);
        if let Some(d) = delta {
            self.delta.copy_from_slice(d);
        }
        self.finish_step_in_place(k, norm);
    }

    /// [`ForecastState::finish_step`] with the prediction already in `y_norm`.
    fn finish_step_in_place(&mut self, k: &Kernels, norm: &Normalization) {
        norm.avatar_pose.denormalize_frame(k, &self.y_norm, &mut self.pose);
        if self.renormalize {
            let mut q = [0.0f32; 4];
            for j in 0..self.pose.len() / 4 {
                q.copy_from_slice(&self.pose[4 * j..4 * j + 4]);
                let n = (q.iter().map(|v| v * v).sum::<f32>()).sqrt();
                if n > 1e-12 && n.is_finite() {
                    q.iter_mut().for_each(|v| *v /= n);
                } else {
                    q = unit_or_identity(q);
                }
                norm.avatar_pose.normalize_dims(&q, 4 * j, &mut self.y_prev[4 * j..4 * j + 4]);
            }
        } else {
            self.y_prev.copy_from_slice(&self.y_norm);
        }
        self.frames += 1;
    }

    pub(crate) fn check_model(&self, model: &Model) -> Result<(), ModelError> {
        let want = shape_of(model.config());
        if self.shape != want {
            let (kind, size, a, p) = self.shape;
            return Err(ModelError::Incompatible(format!(
                "this forecast state belongs to a {kind} model of {size:?} (a = {a}, p = {p}), not to this {} {} model of {:?} (a = {}, p = {})",
                model.config().variant(),
                model.config().kind,
                want.1,
                want.2,
                want.3
            )));
        }
        Ok(())
    }
}

impl Model {
    /// A fresh streaming state for this model (and, on first use, the
    /// model's packed per-frame weights, so that steps allocate nothing).
    pub fn new_state(&self) -> ForecastState {
        self.packed();
        let c = self.config();
        let (a, p) = (c.a, c.p);
        ForecastState {
            shape: shape_of(c),
            nets: self
                .nets()
                .iter()
                .map(|n| n.stream(self.weight_precision() == crate::model::WeightPrecision::Int8))
                .collect(),
            net_in: [
                vec![0.0; self.net_input_dim(0)],
                vec![0.0; if self.nets().len() > 1 { self.net_input_dim(1) } else { 0 }],
            ],
            outs: [vec![0.0; p], vec![0.0; p]],
            x: vec![0.0; a],
            xh: vec![0.0; a],
            yh: vec![0.0; p],
            y_prev: vec![0.0; p],
            y_norm: vec![0.0; p],
            pose: vec![0.0; p],
            delta: vec![0.0; p],
            frames: 0,
            renormalize: false,
        }
    }

    /// One free-running step: frame `t-1`'s avatar audio `[a]`, human audio
    /// `[a]` and human pose `[p]` (raw) in, the forecast of frame `t` out;
    /// the avatar's pose at `t-1` is the previous output. On error (wrong
    /// length, non-finite value, another model's state) the state is unchanged.
    pub fn step<'s>(
        &self,
        k: &Kernels,
        state: &'s mut ForecastState,
        avatar_audio: &[f32],
        human_audio: &[f32],
        human_pose: &[f32],
    ) -> Result<StepOutput<'s>, ModelError> {
        self.step_inner(k, state, avatar_audio, None, human_audio, human_pose)
    }

    /// One step with the avatar's recorded pose of frame `t-1` (`[p]`, raw)
    /// instead of the previous output: how a forecast is seeded.
    pub fn step_observed<'s>(
        &self,
        k: &Kernels,
        state: &'s mut ForecastState,
        avatar_audio: &[f32],
        avatar_pose: &[f32],
        human_audio: &[f32],
        human_pose: &[f32],
    ) -> Result<StepOutput<'s>, ModelError> {
        self.step_inner(k, state, avatar_audio, Some(avatar_pose), human_audio, human_pose)
    }

    fn step_inner<'s>(
        &self,
        k: &Kernels,
        s: &'s mut ForecastState,
        avatar_audio: &[f32],
        avatar_pose: Option<&[f32]>,
        human_audio: &[f32],
        human_pose: &[f32],
    ) -> Result<StepOutput<'s>, ModelError> {
        let op = "Model::step";
        s.check_model(self)?;
        let (a, p) = (self.config().a, self.config().p);
        ShapeError::check_len(op, "avatar_audio", a, avatar_audio.len())?;
        ShapeError::check_len(op, "human_audio", a, human_audio.len())?;
        ShapeError::check_len(op, "human_pose", p, human_pose.len())?;
        check_finite("avatar_audio", avatar_audio)?;
        check_finite("human_audio", human_audio)?;
        check_finite("human_pose", human_pose)?;
        if let Some(y) = avatar_pose {
            ShapeError::check_len(op, "avatar_pose", p, y.len())?;
            check_finite("avatar_pose", y)?;
        }
        let norm = self.norm();
        s.load_inputs(norm, avatar_audio, human_audio, human_pose, avatar_pose);
        let kind = self.config().kind;
        for slot in 0..self.nets().len() {
            let mut col = 0;
            for &part in parts(kind, slot) {
                let w = if part == Part::Zm { s.outs[0].len() } else { s.input_part(part).len() };
                let (net_in, src) = (
                    &mut s.net_in[slot],
                    match part {
                        Part::X => &s.x,
                        Part::Y => &s.y_prev,
                        Part::Xh => &s.xh,
                        Part::Yh => &s.yh,
                        Part::Zm => &s.outs[0],
                    },
                );
                net_in[col..col + w].copy_from_slice(src);
                col += w;
            }
            let (o0, o1) = s.outs.split_at_mut(1);
            let out = if slot == 0 { &mut o0[0] } else { &mut o1[0] };
            self.nets()[slot].step(k, &self.packed().nets[slot], &s.net_in[slot], &mut s.nets[slot], out)?;
            if self.config().residual {
                crate::model::add_into(out, &s.y_prev);
            }
        }
        let mut y = std::mem::take(&mut s.y_norm);
        let mut delta = std::mem::take(&mut s.delta);
        match kind {
            Kind::Dram => dram_attention::attention_forward(k, &s.outs[0], &s.outs[1], &mut delta, &mut y)?,
            Kind::DramNoAttention => y.copy_from_slice(&s.outs[1]),
            _ => y.copy_from_slice(&s.outs[0]),
        }
        s.delta = delta;
        s.y_norm = y;
        s.finish_step_in_place(k, norm);
        Ok(StepOutput { pose: &s.pose, delta: (kind == Kind::Dram).then_some(&s.delta[..]) })
    }
}

/// The unit quaternion of `q` where its f32 norm cannot give it: past
/// ~1.8e19 the f32 sum of squares overflows (q / inf fed back a zero
/// quaternion), so the norm is taken in f64; a zero, tiny or non-finite `q`
/// is the identity (as `clock::unit` reads it).
fn unit_or_identity(q: [f32; 4]) -> [f32; 4] {
    let n = q.iter().map(|&v| v as f64 * v as f64).sum::<f64>().sqrt();
    if n > 1e-12 && n.is_finite() { q.map(|v| (v as f64 / n) as f32) } else { [1.0, 0.0, 0.0, 0.0] }
}

#[cfg(test)]
mod tests {
    use crate::config::{Kind, Variant};
    use crate::forecast::{ForecastMode, SessionStreams};
    use crate::model::testutil::{all_models, random_model};
    use crate::model::{Inputs, Workspace};
    use dram_conv::SeqDims;
    use dram_testing::{Rng, check_close};
    use proptest::prelude::*;

    struct Session {
        t: usize,
        x: Vec<f32>,
        y: Vec<f32>,
        xh: Vec<f32>,
        yh: Vec<f32>,
    }

    impl Session {
        fn random(t: usize, pad: usize, seed: u64) -> Session {
            let mut rng = Rng::new(seed);
            let mut s = Session {
                t,
                x: rng.vec_f32(t * 3, -1.0, 1.0),
                y: rng.vec_f32(t * 8, -1.0, 1.0),
                xh: rng.vec_f32(t * 3, -1.0, 1.0),
                yh: rng.vec_f32(t * 8, -1.0, 1.0),
            };
            // Frames past the end are NaN: a read beyond the current frame poisons the result.
            for (v, d) in [(&mut s.x, 3), (&mut s.y, 8), (&mut s.xh, 3), (&mut s.yh, 8)] {
                v.extend(std::iter::repeat_n(f32::NAN, pad * d));
            }
            s
        }

        fn streams(&self) -> SessionStreams<'_> {
            SessionStreams {
                frames: self.t,
                avatar_audio: &self.x[..self.t * 3],
                avatar_pose: &self.y[..self.t * 8],
                human_audio: &self.xh[..self.t * 3],
                human_pose: &self.yh[..self.t * 8],
            }
        }
    }

    /// The batch forward over the whole session with the given raw pose
    /// inputs, de-normalised: row t (t >= 1) is the prediction of frame t.
    fn batch_predictions(m: &crate::Model, s: &Session, pose_in: &[f32]) -> Vec<f32> {
        let n = s.t - 1;
        let norm = m.norm();
        let mut x = vec![0.0; n * 3];
        let mut y = vec![0.0; n * 8];
        let mut xh = vec![0.0; n * 3];
        let mut yh = vec![0.0; n * 8];
        norm.avatar_audio.normalize(&s.x[..n * 3], &mut x);
        norm.avatar_pose.normalize(&pose_in[..n * 8], &mut y);
        norm.human_audio.normalize(&s.xh[..n * 3], &mut xh);
        norm.human_pose.normalize(&s.yh[..n * 8], &mut yh);
        let mut out = vec![0.0f32; n * 8];
        let inputs = Inputs { avatar_audio: &x, avatar_pose: &y, human_audio: &xh, human_pose: &yh };
        m.forward(dram_kernels::kernels(), SeqDims::new(1, n), &inputs, &mut Workspace::new(), &mut out).unwrap();
        let mut raw = vec![0.0f32; n * 8];
        norm.avatar_pose.denormalize(&out, &mut raw);
        raw
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(12))]
        /// Streaming equals the full-sequence computation, every kind and
        /// variant: teacher-forced, and autoregressive (the batch forward fed
        /// the streamed forecast must reproduce it: the forecast is its fixed point).
        #[test]
        fn streaming_equals_batch(t in 2usize..40, seed_frames in 1usize..10, seed in any::<u64>()) {
            // Weights small enough that free running of the non-residual
            // models stays bounded (as a trained model's does).
            for m in all_models(seed % 1000, 0.2) {
                let (kind, variant) = (m.config().kind, m.config().variant());
                {
                    let s = Session::random(t, 3, seed);
                    let k = dram_kernels::kernels();
                    let tf = m.forecast(k, &s.streams(), ForecastMode::TeacherForced).unwrap();
                    let want = batch_predictions(&m, &s, &s.y);
                    check_close(&format!("{kind} {variant} teacher-forced"), &tf.pose[8..], &want, 1e-5, 1e-5).map_err(TestCaseError::fail)?;
                    prop_assert_eq!(&tf.pose[..8], &s.y[..8]);
                    let sf = seed_frames.min(t);
                    let ar = m.forecast(k, &s.streams(), ForecastMode::Autoregressive { seed_frames: sf }).unwrap();
                    prop_assert_eq!(&ar.pose[..sf * 8], &s.y[..sf * 8]);
                    let want = batch_predictions(&m, &s, &ar.pose);
                    // Residual models add y_{t-1} to the network output and may
                    // free-run far from the data (here up to ~1e4), so rounding is
                    // judged against the frame's magnitude: the larger of the pose
                    // fed in and the pose predicted.
                    for f in sf..t {
                        let (got, want, fed) = (&ar.pose[f * 8..][..8], &want[(f - 1) * 8..][..8], &ar.pose[(f - 1) * 8..][..8]);
                        let scale = want.iter().chain(fed).fold(1.0f64, |a, &v| a.max(f64::from(v).abs()));
                        check_close(&format!("{kind} {variant} autoregressive frame {f}"), got, want, 1e-5 * scale, 1e-5).map_err(TestCaseError::fail)?;
                    }
                    prop_assert_eq!(ar.delta.is_some(), kind == Kind::Dram);
                }
            }
        }
    }

    #[test]
    fn bad_inputs_leave_the_state_unchanged() {
        for variant in [Variant::Tcn, Variant::Lstm] {
            let m = random_model(Kind::Dram, variant, 3);
            let k = dram_kernels::kernels();
            let mut st = m.new_state();
            let (x, xh, yh) = (vec![0.1f32; 3], vec![0.2f32; 3], vec![0.3f32; 8]);
            m.step(k, &mut st, &x, &xh, &yh).unwrap();
            let snapshot = st.clone();
            let e = m.step(k, &mut st, &x[..2], &xh, &yh).unwrap_err().to_string();
            assert!(e.contains("avatar_audio") && e.contains("expected 3"), "{e}");
            let mut nan = yh.clone();
            nan[5] = f32::INFINITY;
            let e = m.step(k, &mut st, &x, &xh, &nan).unwrap_err().to_string();
            assert!(e.contains("human_pose") && e.contains("index 5"), "{e}");
            // Same continuation as an untouched snapshot.
            let mut snap = snapshot.clone();
            let a = m.step(k, &mut st, &x, &xh, &yh).unwrap().pose.to_vec();
            let b = m.step(k, &mut snap, &x, &xh, &yh).unwrap().pose.to_vec();
            assert_eq!(a, b);
            assert_eq!(st.frames(), 2);
            // A state of another model is refused.
            let other = random_model(Kind::AvatarMonadic, variant, 3);
            assert!(other.step(k, &mut st, &x, &xh, &yh).is_err());
            // reset gives the fresh-state forecast.
            st.reset();
            let mut fresh = m.new_state();
            assert_eq!(
                m.step(k, &mut st, &x, &xh, &yh).unwrap().pose,
                m.step(k, &mut fresh, &x, &xh, &yh).unwrap().pose
            );
        }
    }

    #[test]
    fn feedback_of_huge_zero_or_nan_quaternions_is_a_unit_quaternion() {
        let m = random_model(Kind::AvatarMonadic, Variant::Tcn, 4);
        let k = dram_kernels::kernels();
        let norm = crate::norm::Normalization::identity(3, 8);
        let mut st = m.new_state();
        st.set_renormalize_feedback(true);
        let s = std::f32::consts::FRAC_1_SQRT_2;
        for (joint0, want) in [
            ([2e19f32, 0.0, 0.0, 0.0], [1.0f32, 0.0, 0.0, 0.0]),
            ([1e30, 1e30, 0.0, 0.0], [s, s, 0.0, 0.0]),
            ([0.0; 4], [1.0, 0.0, 0.0, 0.0]),
            ([f32::NAN, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]),
            ([0.0, 3.0, 0.0, 4.0], [0.0, 0.6, 0.0, 0.8]),
        ] {
            let mut y = [0.0f32; 8];
            y[..4].copy_from_slice(&joint0);
            y[4] = 1.0;
            st.finish_step(k, &norm, &y, None);
            let fed = &st.y_prev[..4];
            for (f, w) in fed.iter().zip(want) {
                assert!((f - w).abs() < 1e-6, "{joint0:?}: fed back {fed:?}, not {want:?}");
            }
        }
    }

    #[test]
    fn renormalised_feedback_feeds_unit_quaternions() {
        let m = random_model(Kind::AvatarMonadic, Variant::Tcn, 4);
        let k = dram_kernels::kernels();
        let mut a = m.new_state();
        let mut b = m.new_state();
        b.set_renormalize_feedback(true);
        let (x, xh, yh) = (vec![0.1f32; 3], vec![0.2f32; 3], vec![0.3f32; 8]);
        let pa = m.step(k, &mut a, &x, &xh, &yh).unwrap().pose.to_vec();
        let pb = m.step(k, &mut b, &x, &xh, &yh).unwrap().pose.to_vec();
        assert_eq!(pa, pb, "the first output does not depend on feedback");
        let qa = m.step(k, &mut a, &x, &xh, &yh).unwrap().pose.to_vec();
        let qb = m.step(k, &mut b, &x, &xh, &yh).unwrap().pose.to_vec();
        assert_ne!(qa, qb, "the second does");
    }
}
