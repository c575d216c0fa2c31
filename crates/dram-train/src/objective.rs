//! Training objectives: teacher forcing (MODEL.md), scheduled sampling and a
//! multi-step rollout loss (issue 9: a model trained only with the recorded
//! previous pose learns that a motion that has started continues, and barely
//! learns to react or to stay stable when it runs on its own outputs).
//!
//! - **Teacher forcing**: every step reads the recorded `y_{t-1}`.
//! - **Scheduled sampling** with probability `e`: a first, teacher-forced
//!   pass predicts every frame; the second pass reads, at each step
//!   independently with probability `e`, the first pass's prediction of
//!   `y_{t-1}` instead of the recording, and is the one trained (no gradient
//!   through the first pass). Both passes are parallel over time.
//! - **Rollout** of `k` steps: the last `k` steps of each window run freely
//!   (each reads the model's own previous output), after the recorded
//!   context; the loss is the MSE of those `k` steps, and the gradient flows
//!   back through every fed-back output. Computed with `k` parallel passes:
//!   pass `i` reads pass `i-1`'s outputs, so after pass `i` the first `i+1`
//!   free steps are exact free-running values; backward runs through the
//!   passes in reverse, passing each pass's pose-input gradient to the
//!   previous pass's outputs. Cost: `k` forward and backward passes.
//!
//! `e` and `k` grow linearly over `ramp_epochs` epochs.

use crate::data::{BatchBuf, Window};
use crate::error::TrainError;
use dram_kernels::Kernels;
use dram_loss::{Loss, LossDims, loss_backward, loss_forward};
use dram_model::rng::Rng;
use dram_model::{Dropout, ExtraGrads, Inputs, Kind, Model, SeqDims, Workspace};

/// A training objective (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Objective {
    /// MODEL.md's one-step loss on recorded inputs.
    TeacherForced,
    /// Scheduled sampling up to probability `max_prob`.
    ScheduledSampling {
        /// The final probability of reading the model's own prediction.
        max_prob: f64,
        /// Epochs over which the probability grows from 0.
        ramp_epochs: usize,
    },
    /// Free-running rollout of up to `max_steps` steps at the end of each window.
    Rollout {
        /// The final rollout length.
        max_steps: usize,
        /// Epochs over which the length grows from 1.
        ramp_epochs: usize,
    },
}

/// What an objective does in one epoch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Stage {
    Teacher,
    Sampled(f64),
    Rollout(usize),
}

impl Objective {
    pub(crate) fn stage(&self, epoch: usize) -> Stage {
        let ramp = |r: usize| if r == 0 { 1.0 } else { ((epoch + 1) as f64 / r as f64).min(1.0) };
        match *self {
            Objective::TeacherForced => Stage::Teacher,
            Objective::ScheduledSampling { max_prob, ramp_epochs } => Stage::Sampled(max_prob * ramp(ramp_epochs)),
            Objective::Rollout { max_steps, ramp_epochs } => {
                Stage::Rollout(((max_steps as f64 * ramp(ramp_epochs)).round() as usize).max(1))
            }
        }
    }

    /// A short name (for reports and the checkpoint fingerprint).
    pub fn describe(&self) -> String {
        match self {
            Objective::TeacherForced => "teacher_forced".into(),
            Objective::ScheduledSampling { max_prob, ramp_epochs } => {
                format!("scheduled_sampling(p={max_prob},ramp={ramp_epochs})")
            }
            Objective::Rollout { max_steps, ramp_epochs } => format!("rollout(k={max_steps},ramp={ramp_epochs})"),
        }
    }

    pub(crate) fn validate(&self) -> Result<(), TrainError> {
        match *self {
            Objective::ScheduledSampling { max_prob, .. } if !(0.0..=1.0).contains(&max_prob) => {
                Err(TrainError::Config(format!("scheduled sampling probability {max_prob} must be in [0, 1]")))
            }
            Objective::Rollout { max_steps: 0, .. } => Err(TrainError::Config("rollout steps must be >= 1".into())),
            _ => Ok(()),
        }
    }
}

/// The per-worker buffers of the objectives (reused across steps).
#[derive(Debug, Default)]
pub(crate) struct ObjBuf {
    wss: Vec<Workspace>,
    pose: Vec<Vec<f32>>,
    outs: Vec<Vec<f32>>,
    dout: Vec<f32>,
    dzm: Vec<f32>,
    dzd: Vec<f32>,
    ddelta: Vec<f32>,
    dpose: Vec<f32>,
    mask: Vec<f32>,
    zm_shift: Vec<f32>,
}

/// The loss terms beside the forecast's MSE.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct LossOpts<'a> {
    /// Standard deviation of the noise on the recorded previous poses.
    pub(crate) input_noise: f64,
    /// Standard deviation of a constant offset per window and pose
    /// dimension on the recorded previous poses (see [`perturb_recorded`]).
    pub(crate) input_offset: f64,
    /// Standard deviation of a constant shift per window and pose dimension
    /// on `zm` as the dyadic network reads it (kinds with a monadic network
    /// feeding a dyadic one; ignored for others; [`Model::forward_shifted`]).
    pub(crate) zm_offset: f64,
    /// Weight of the monadic forecast's own MSE, `w * mse(zm, y)` (kinds
    /// with a monadic network feeding a dyadic one; ignored for others).
    pub(crate) monadic_weight: f64,
    /// Weight of DRAM's residual penalty, `w * mean(delta)` over the counted
    /// frames and pose dimensions (DRAM only; ignored for other kinds).
    pub(crate) delta_weight: f64,
    /// The residual penalty leaves out the steps inside an emphasis range
    /// (the annotated reactions): `w * sum(delta over the counted steps
    /// outside) / (p * counted)`, so `delta` is free where the avatar
    /// reacts and pushed towards 0 everywhere else.
    pub(crate) delta_outside: bool,
    /// The share of the residual penalty each pose dimension keeps, `p`
    /// values in `[0, 1]` (0: that dimension's `delta` is free everywhere);
    /// empty: 1 for all. The denominator stays `p * counted`, so the penalty
    /// of every dimension at share 1 costs what it did.
    pub(crate) delta_share: &'a [f32],
    /// Weight of the dyadic forecast's own MSE, `w * mse(zd, y)` (kinds
    /// with a monadic network feeding a dyadic one; ignored for others).
    pub(crate) dyadic_weight: f64,
    /// The penalty and per-dimension weights of the forecast terms (the main
    /// forecast's and the monadic and dyadic ones): MODEL.md's plain L2 by
    /// default.
    pub(crate) loss: Loss<'a>,
    /// Leading frames of each window that are run but not counted in any
    /// loss term (at most all but the window's last frame): the counted
    /// frames then see at least this much real history, as every frame does
    /// at inference, instead of the zeros before the window's start.
    pub(crate) warmup: usize,
    /// Dropout rate of the TCN blocks' activations (0: none; see
    /// [`dram_model::Dropout`]). Each pass of a step draws its own masks.
    pub(crate) dropout: f32,
}

fn sized(v: &mut Vec<f32>, n: usize) -> &mut Vec<f32> {
    v.clear();
    v.resize(n, 0.0);
    v
}

fn inputs<'a>(b: &'a BatchBuf, pose: &'a [f32]) -> Inputs<'a> {
    Inputs { avatar_audio: &b.x, avatar_pose: pose, human_audio: &b.xh, human_pose: &b.yh }
}

/// Scheduled sampling's pose input: the recording, with each step's `y_{t-1}`
/// replaced by the first pass's prediction of it with probability `prob`.
pub(crate) fn mix_poses(
    pose: &mut Vec<f32>,
    recorded: &[f32],
    first: &[f32],
    windows: &[Window],
    w: usize,
    p: usize,
    prob: f64,
    rng: &mut Rng,
) {
    pose.clear();
    pose.extend_from_slice(recorded);
    for (bi, win) in windows.iter().enumerate() {
        for j in 1..win.len.min(w) {
            if rng.unit() < prob {
                let (dst, src) = ((bi * w + j) * p, (bi * w + j - 1) * p);
                pose[dst..dst + p].copy_from_slice(&first[src..src + p]);
            }
        }
    }
}

/// The recorded previous poses as the model reads them in training,
/// `pose [b, w, p]` in place: first Gaussian noise of std `noise` on every
/// value (denoising: the model learns to pull a slightly wrong history back
/// rather than extrapolate it, as a free run feeds it its own, never exact,
/// output), then, with `offset > 0`, one Gaussian offset of std `offset`
/// per window and pose dimension, the same for all `w` steps of the window
/// (a free run's posture drifts slowly; an offset the history cannot average
/// away leaves the absolute pose to the other inputs, so the model learns to
/// take it from them). The noise is drawn first, value by value, so that
/// `offset = 0` draws exactly the noise-only sequence.
pub(crate) fn perturb_recorded(pose: &mut [f32], b: usize, w: usize, p: usize, noise: f64, offset: f64, rng: &mut Rng) {
    if noise > 0.0 {
        for v in pose.iter_mut() {
            *v += (noise * rng.normal()) as f32;
        }
    }
    if offset > 0.0 {
        for win in pose.chunks_exact_mut(w * p).take(b) {
            for j in 0..p {
                let o = (offset * rng.normal()) as f32;
                for row in win.chunks_exact_mut(p) {
                    row[j] += o;
                }
            }
        }
    }
}

/// The loss of one shard (mean over its counted elements, each frame
/// weighted by its mask value, plus `monadic_weight * mse(zm, y)` on the
/// last pass where that applies, and the other [`LossOpts`] terms) and its
/// gradient accumulated into `grads`; returns `(loss, counted frames)`.
pub(crate) fn loss_and_grad(
    k: &Kernels,
    model: &Model,
    stage: Stage,
    opts: LossOpts<'_>,
    buf: &BatchBuf,
    windows: &[Window],
    w: usize,
    rng: &mut Rng,
    ob: &mut ObjBuf,
    grads: &mut [f32],
) -> Result<(f64, f64), TrainError> {
    let p = model.config().p;
    let b = windows.len();
    let seq = SeqDims::new(b, w);
    let n = b * w * p;
    let dims = LossDims::new(b, w, p);
    let passes = match stage {
        Stage::Teacher => 1,
        Stage::Sampled(_) => 2,
        Stage::Rollout(kk) => kk.min(w).max(1),
    };
    while ob.wss.len() < passes {
        ob.wss.push(Workspace::new());
    }
    ob.pose.resize_with(passes, Vec::new);
    ob.outs.resize_with(passes, Vec::new);
    for i in 0..passes {
        sized(&mut ob.outs[i], n);
    }
    ob.pose[0].clear();
    ob.pose[0].extend_from_slice(&buf.y);
    perturb_recorded(&mut ob.pose[0], b, w, p, opts.input_noise, opts.input_offset, rng);
    let recorded = ob.pose[0].clone();
    // One shift of `zm` per window and dimension, the same in every pass.
    ob.zm_shift.clear();
    if opts.zm_offset > 0.0 && model.has_monadic_forecast() {
        ob.zm_shift.extend((0..b * p).map(|_| (opts.zm_offset * rng.normal()) as f32));
    }
    // The masks' seed, drawn only with dropout (runs without it keep their draws).
    let drop_seed = if opts.dropout > 0.0 { rng.next_u64() } else { 0 };
    for (i, ws) in ob.wss.iter_mut().enumerate() {
        ws.set_dropout((opts.dropout > 0.0).then_some(Dropout { rate: opts.dropout, seed: drop_seed ^ (i as u64) }));
    }
    model.forward_shifted(k, seq, &inputs(buf, &ob.pose[0]), &ob.zm_shift, &mut ob.wss[0], &mut ob.outs[0])?;
    // The loss mask: every valid step, or only the free steps of a rollout.
    let mask = sized(&mut ob.mask, b * w);
    mask.copy_from_slice(&buf.mask);
    if opts.warmup > 0 {
        for (bi, win) in windows.iter().enumerate() {
            let len = win.len.min(w);
            mask[bi * w..bi * w + opts.warmup.min(len.saturating_sub(1))].fill(0.0);
        }
    }
    match stage {
        Stage::Teacher => {}
        Stage::Sampled(prob) => {
            // Second pass: each step reads the first pass's prediction with probability `prob`.
            let mut pose = std::mem::take(&mut ob.pose[1]);
            mix_poses(&mut pose, &recorded, &ob.outs[0], windows, w, p, prob, rng);
            ob.pose[1] = pose;
            let (o0, o1) = ob.outs.split_at_mut(1);
            let _ = o0;
            model.forward_shifted(k, seq, &inputs(buf, &ob.pose[1]), &ob.zm_shift, &mut ob.wss[1], &mut o1[0])?;
        }
        Stage::Rollout(kk) => {
            let kk = kk.min(w);
            for (bi, win) in windows.iter().enumerate() {
                let len = win.len.min(w);
                let free = len.saturating_sub(kk);
                for j in 0..free {
                    mask[bi * w + j] = 0.0;
                }
            }
            for i in 1..passes {
                let mut pose = std::mem::take(&mut ob.pose[i]);
                pose.clear();
                pose.extend_from_slice(&recorded);
                for (bi, win) in windows.iter().enumerate() {
                    let len = win.len.min(w);
                    let free = len.saturating_sub(kk);
                    for j in free + 1..len {
                        let (dst, src) = ((bi * w + j) * p, (bi * w + j - 1) * p);
                        pose[dst..dst + p].copy_from_slice(&ob.outs[i - 1][src..src + p]);
                    }
                }
                ob.pose[i] = pose;
                let (before, rest) = ob.outs.split_at_mut(i);
                let _ = before;
                model.forward_shifted(k, seq, &inputs(buf, &ob.pose[i]), &ob.zm_shift, &mut ob.wss[i], &mut rest[0])?;
            }
        }
    }
    let last = passes - 1;
    // `count` sums the frame weights (1, or the emphasis weight, on counted
    // frames; 0 elsewhere), `counted` counts the frames. The forecast terms
    // are weighted sums over the counted frames divided by `counted`, so
    // that a frame of weight `f` counts `f` times and every other frame as
    // it would without weights (`scale = count / counted` turns the loss
    // crate's weighted mean into that; exactly 1 without weights).
    let count: f64 = ob.mask.iter().map(|&v| v as f64).sum();
    let counted = ob.mask.iter().filter(|&&v| v != 0.0).count() as f64;
    if count == 0.0 {
        return Ok((0.0, 0.0));
    }
    let scale = count / counted;
    let pen = opts.loss;
    let mut loss = scale * loss_forward(pen, dims, &ob.outs[last], &buf.target, Some(&ob.mask))?;
    let dout = sized(&mut ob.dout, n);
    loss_backward(pen, dims, &ob.outs[last], &buf.target, Some(&ob.mask), scale, dout, None)?;
    // The monadic forecast's own loss, on the last pass.
    let aux = opts.monadic_weight > 0.0 && model.has_monadic_forecast();
    if aux {
        let zm = ob.wss[last].zm();
        let wm = scale * opts.monadic_weight;
        loss += wm * loss_forward(pen, dims, zm, &buf.target, Some(&ob.mask))?;
        let dzm = sized(&mut ob.dzm, n);
        loss_backward(pen, dims, zm, &buf.target, Some(&ob.mask), wm, dzm, None)?;
    }
    // The dyadic forecast's own loss, on the last pass.
    let aux_d = opts.dyadic_weight > 0.0 && model.has_monadic_forecast();
    if aux_d {
        let zd = ob.wss[last].zd();
        let wd = scale * opts.dyadic_weight;
        loss += wd * loss_forward(pen, dims, zd, &buf.target, Some(&ob.mask))?;
        let dzd = sized(&mut ob.dzd, n);
        loss_backward(pen, dims, zd, &buf.target, Some(&ob.mask), wd, dzd, None)?;
    }
    // The residual's sparsity penalty, on the last pass: a plain mean over
    // the counted frames, whatever their weight in the forecast terms, so
    // d/d delta of `w * sum(delta_fi) / (p counted)` is `w / (p counted)`;
    // with `delta_outside` the steps inside the reactions add nothing, and
    // each dimension its `delta_share` of its `delta` (the same denominator).
    let sparse = opts.delta_weight > 0.0 && model.config().kind == Kind::Dram;
    if sparse {
        let delta = ob.wss[last].delta();
        let denom = counted * p as f64;
        let dd = sized(&mut ob.ddelta, n);
        let mut sum = 0.0f64;
        let g = (opts.delta_weight / denom) as f32;
        let share = opts.delta_share;
        if !share.is_empty() && share.len() != p {
            return Err(TrainError::Config(format!(
                "the delta penalty's shares: {} values, expected p = {p}",
                share.len()
            )));
        }
        for (f, &mk) in ob.mask.iter().enumerate() {
            if mk == 0.0 || (opts.delta_outside && buf.inside[f]) {
                continue;
            }
            for (j, i) in (f * p..(f + 1) * p).enumerate() {
                let sh = share.get(j).copied().unwrap_or(1.0);
                if sh == 0.0 {
                    continue;
                }
                sum += sh as f64 * delta[i] as f64;
                dd[i] = g * sh;
            }
        }
        loss += opts.delta_weight * sum / denom;
    }
    let extra_last = ExtraGrads {
        dzm: if aux { Some(&ob.dzm[..]) } else { None },
        ddelta: if sparse { Some(&ob.ddelta[..]) } else { None },
        dzd: if aux_d { Some(&ob.dzd[..]) } else { None },
    };
    match stage {
        Stage::Teacher | Stage::Sampled(_) => {
            model.backward_with(k, seq, &mut ob.wss[last], &ob.dout, extra_last, grads, None)?;
        }
        Stage::Rollout(kk) => {
            let kk = kk.min(w);
            for i in (0..passes).rev() {
                let need_dpose = i > 0;
                sized(&mut ob.dpose, if need_dpose { n } else { 0 });
                let dp = if need_dpose { Some(&mut ob.dpose[..]) } else { None };
                let extra = if i == last { extra_last } else { ExtraGrads::default() };
                model.backward_with(k, seq, &mut ob.wss[i], &ob.dout, extra, grads, dp)?;
                if i == 0 {
                    break;
                }
                // The gradient of pass i's fed-back poses is that of pass i-1's outputs.
                let dout = sized(&mut ob.dout, n);
                for (bi, win) in windows.iter().enumerate() {
                    let len = win.len.min(w);
                    let free = len.saturating_sub(kk);
                    for j in free + 1..len {
                        let (dst, src) = ((bi * w + j - 1) * p, (bi * w + j) * p);
                        dout[dst..dst + p].copy_from_slice(&ob.dpose[src..src + p]);
                    }
                }
            }
        }
    }
    Ok((loss, counted))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::{Emphasis, SessionData, Src, sample_windows};
    use dram_model::{ModelConfig, Preset, SessionStreams, Variant};

    /// The exact free-running rollout loss, computed frame by frame with the
    /// streaming forecaster (an independent path): the reference for the
    /// parallel-pass rollout and its gradient.
    fn streamed_rollout_loss(model: &Model, buf: &BatchBuf, windows: &[Window], w: usize, kk: usize) -> f64 {
        let k = dram_kernels::kernels();
        let (a, p) = (model.config().a, model.config().p);
        let norm = model.norm();
        let (mut sse, mut count) = (0.0f64, 0.0f64);
        for (bi, win) in windows.iter().enumerate() {
            let len = win.len.min(w);
            let free = len.saturating_sub(kk);
            let mut st = model.new_state();
            let raw = |st: &dram_model::Stats, v: &[f32]| {
                let mut o = vec![0.0f32; v.len()];
                st.denormalize(v, &mut o);
                o
            };
            for j in 0..len {
                let r = bi * w + j;
                let (x, xh, yh) = (
                    raw(&norm.avatar_audio, &buf.x[r * a..(r + 1) * a]),
                    raw(&norm.human_audio, &buf.xh[r * a..(r + 1) * a]),
                    raw(&norm.human_pose, &buf.yh[r * p..(r + 1) * p]),
                );
                let out = if j <= free {
                    let y = raw(&norm.avatar_pose, &buf.y[r * p..(r + 1) * p]);
                    model.step_observed(k, &mut st, &x, &y, &xh, &yh).unwrap().pose.to_vec()
                } else {
                    model.step(k, &mut st, &x, &xh, &yh).unwrap().pose.to_vec()
                };
                if j >= free {
                    let mut z = vec![0.0f32; p];
                    norm.avatar_pose.normalize(&out, &mut z);
                    for i in 0..p {
                        sse += ((z[i] - buf.target[r * p + i]) as f64).powi(2);
                    }
                    count += p as f64;
                }
            }
        }
        sse / count
    }

    fn setup(kind: Kind, variant: Variant) -> (Model, Vec<Src<'static>>) {
        let cfg = ModelConfig::new(kind, variant, Preset::Tiny, 3, vec!["a".into(), "b".into()], 30.0).unwrap();
        let mut m = Model::init(cfg, 4).unwrap();
        let mut rng = Rng::new(9);
        for v in m.params_mut() {
            *v = (rng.normal() * 0.3) as f32;
        }
        let t = 40;
        // Leaked so the session can be 'static (a few hundred floats per test).
        let mk = |rng: &mut Rng, d: usize| -> &'static [f32] {
            Vec::leak((0..t * d).map(|_| rng.uniform(-1.0, 1.0) as f32).collect::<Vec<f32>>())
        };
        let (x, y, xh, yh) = (mk(&mut rng, 3), mk(&mut rng, 8), mk(&mut rng, 3), mk(&mut rng, 8));
        let s = SessionStreams { frames: t, avatar_audio: x, avatar_pose: y, human_audio: xh, human_pose: yh };
        (m, vec![Src { name: "s", data: SessionData::Memory(s), frames: t, emphasis: &[] }])
    }

    fn run(m: &Model, stage: Stage, sess: &[Src<'_>], windows: &[Window], w: usize) -> (f64, Vec<f32>) {
        run_with(m, stage, LossOpts::default(), sess, windows, w)
    }

    fn run_with(
        m: &Model,
        stage: Stage,
        opts: LossOpts<'_>,
        sess: &[Src<'_>],
        windows: &[Window],
        w: usize,
    ) -> (f64, Vec<f32>) {
        let mut buf = BatchBuf::default();
        buf.fill(sess, windows, w, m.norm()).unwrap();
        buf.emphasize(sess, windows, w);
        let mut g = vec![0.0f32; m.params().len()];
        let (loss, _) = loss_and_grad(
            dram_kernels::kernels(),
            m,
            stage,
            opts,
            &buf,
            windows,
            w,
            &mut Rng::new(1),
            &mut ObjBuf::default(),
            &mut g,
        )
        .unwrap();
        (loss, g)
    }

    /// The perturbation of the recorded previous poses: the noise alone draws
    /// what it drew before the offset existed; the offset is one draw per
    /// window and pose dimension, the same at every step of the window, of
    /// the asked-for spread, drawn after the noise.
    #[test]
    fn the_offset_is_one_draw_per_window_and_dimension() {
        let (b, w, p) = (40, 7, 6);
        let base: Vec<f32> = (0..b * w * p).map(|i| (i as f32 * 0.37).sin()).collect();
        let perturbed = |noise: f64, offset: f64, seed: u64| {
            let mut v = base.clone();
            perturb_recorded(&mut v, b, w, p, noise, offset, &mut Rng::new(seed));
            v
        };
        assert_eq!(perturbed(0.0, 0.0, 1), base);
        let mut r = Rng::new(5);
        let noise_only: Vec<f32> = base.iter().map(|&v| v + (0.3 * r.normal()) as f32).collect();
        assert_eq!(perturbed(0.3, 0.0, 5), noise_only);
        let o = perturbed(0.0, 0.5, 6);
        let mut draws = Vec::new();
        for bi in 0..b {
            for j in 0..p {
                let at = |t: usize| (o[(bi * w + t) * p + j] - base[(bi * w + t) * p + j]) as f64;
                for t in 1..w {
                    assert!(
                        (at(t) - at(0)).abs() < 1e-6,
                        "window {bi}, dimension {j}, step {t}: {} against {}",
                        at(t),
                        at(0)
                    );
                }
                draws.push(at(0));
            }
        }
        let mean = draws.iter().sum::<f64>() / draws.len() as f64;
        let sd = (draws.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / (draws.len() - 1) as f64).sqrt();
        assert!(mean.abs() < 0.1 && (sd - 0.5).abs() < 0.08, "240 draws: mean {mean}, sd {sd}");
        let mut two = base.clone();
        let mut r = Rng::new(7);
        perturb_recorded(&mut two, b, w, p, 0.3, 0.0, &mut r);
        perturb_recorded(&mut two, b, w, p, 0.0, 0.5, &mut r);
        assert_eq!(perturbed(0.3, 0.5, 7), two, "the noise first, then the offsets from the same stream");
    }

    /// Warm-up frames are run but counted in no loss term: the loss is the
    /// mean over the later frames only, and the rollout's free steps and
    /// the warm-up combine.
    #[test]
    fn warmup_frames_count_in_no_loss_term() {
        let k = dram_kernels::kernels();
        for variant in [Variant::Tcn, Variant::Lstm] {
            let (m, sess) = setup(Kind::Dram, variant);
            let windows = [Window { session: 0, start: 3, len: 10 }, Window { session: 0, start: 20, len: 6 }];
            let (w, p) = (10, 8);
            let mut buf = BatchBuf::default();
            buf.fill(&sess, &windows, w, m.norm()).unwrap();
            let mut out = vec![0.0f32; 2 * w * p];
            m.forward(k, SeqDims::new(2, w), &buf.inputs(), &mut Workspace::new(), &mut out).unwrap();
            let lg = |stage: Stage, warmup: usize| {
                let mut g = vec![0.0f32; m.params().len()];
                let opts = LossOpts { warmup, ..LossOpts::default() };
                let mut ob = ObjBuf::default();
                loss_and_grad(k, &m, stage, opts, &buf, &windows, w, &mut Rng::new(1), &mut ob, &mut g).unwrap()
            };
            // Window 0 counts frames 4..10, window 1 (6 frames) frames 4..6.
            let counted = |j: usize, len: usize| j >= 4 && j < len;
            let (mut sse, mut n) = (0.0f64, 0usize);
            for (bi, len) in [(0, 10), (1, 6)] {
                for j in (0..w).filter(|&j| counted(j, len)) {
                    for i in 0..p {
                        let r = (bi * w + j) * p + i;
                        sse += ((out[r] - buf.target[r]) as f64).powi(2);
                    }
                    n += 1;
                }
            }
            // The count is of frames; the loss the mean over their elements.
            let want = sse / (n * p) as f64;
            let (loss, count) = lg(Stage::Teacher, 4);
            assert_eq!(count, n as f64, "{variant}");
            assert!((loss - want).abs() <= 1e-6 * loss, "{variant}: {loss} vs {want}");
            assert_ne!(loss, lg(Stage::Teacher, 0).0);
            // A warm-up longer than a window still counts its last frame.
            assert_eq!(lg(Stage::Teacher, 9).1, 2.0);
            // Rollout of 3 free steps: window 0 counts 7..10, window 1 3..6 minus the warm-up (4..6).
            assert_eq!(lg(Stage::Rollout(3), 0).1, 6.0);
            assert_eq!(lg(Stage::Rollout(3), 4).1, 5.0);
        }
    }

    /// With emphasis, a frame of weight `f` counts `f` times in the forecast
    /// terms (divided by the number of frames), and DRAM's `delta` penalty
    /// stays the plain mean over the frames, or with `delta_outside` the sum
    /// over the frames outside the ranges over the same count; exact against
    /// a hand sum.
    #[test]
    fn emphasized_frames_weigh_in_the_forecast_terms_only() {
        let k = dram_kernels::kernels();
        for variant in [Variant::Tcn, Variant::Lstm] {
            let (m, sess) = setup(Kind::Dram, variant);
            let emph: &'static [Emphasis] = Vec::leak(
                [(8..10, 2.0), (6..9, 3.0), (25..40, 4.0), (24..27, 1.0)].map(|(r, w)| Emphasis::new(r, w)).to_vec(),
            );
            let sess = vec![Src { emphasis: emph, ..sess[0] }];
            let windows = [Window { session: 0, start: 3, len: 10 }, Window { session: 0, start: 20, len: 6 }];
            let (w, p) = (10, 8);
            let mut buf = BatchBuf::default();
            buf.fill(&sess, &windows, w, m.norm()).unwrap();
            buf.emphasize(&sess, &windows, w);
            // Step j of window 0 targets frame 4 + j: frames 6..9 (weight 3)
            // are steps 2..5, frame 9 (in 8..10 only, weight 2) step 5; frame
            // 8 is in both and takes the larger weight. Window 1 (targets
            // 21..27) meets 25..40 at steps 4..6 (weight 4, the larger where
            // 24..27 overlaps it, whichever range comes first).
            let mut want_mask = vec![0.0f32; 2 * w];
            want_mask[..10].copy_from_slice(&[1.0, 1.0, 3.0, 3.0, 3.0, 2.0, 1.0, 1.0, 1.0, 1.0]);
            want_mask[10..16].copy_from_slice(&[1.0, 1.0, 1.0, 1.0, 4.0, 4.0]);
            assert_eq!(buf.mask, want_mask, "{variant}");
            // `inside`: every step a range holds, also the weight-1 range's
            // step 3 of window 1 (frame 24).
            let mut want_inside = vec![false; 2 * w];
            want_inside[2..6].fill(true);
            want_inside[13..16].fill(true);
            assert_eq!(buf.inside, want_inside, "{variant}");
            let mut out = vec![0.0f32; 2 * w * p];
            let mut ws = Workspace::new();
            m.forward(k, SeqDims::new(2, w), &buf.inputs(), &mut ws, &mut out).unwrap();
            let (mut fc, mut mo, mut dy, mut pen, mut n) = (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
            let mut pen_out = 0.0f64;
            // The penalty with the first joint's four dimensions free
            // (everywhere, and with `delta_outside` as well).
            let free: Vec<bool> = (0..p).map(|j| j < 4).collect();
            let share0: Vec<f32> = free.iter().map(|&f| if f { 0.0 } else { 1.0 }).collect();
            // And with a quarter of the first joint's penalty kept.
            let share: Vec<f32> = free.iter().map(|&f| if f { 0.25 } else { 1.0 }).collect();
            let (mut pen_free, mut pen_out_free, mut pen_share) = (0.0f64, 0.0f64, 0.0f64);
            for f in 0..2 * w {
                let mk = want_mask[f] as f64;
                if mk == 0.0 {
                    continue;
                }
                n += 1.0;
                for i in f * p..(f + 1) * p {
                    fc += mk * ((out[i] - buf.target[i]) as f64).powi(2);
                    mo += mk * ((ws.zm()[i] - buf.target[i]) as f64).powi(2);
                    dy += mk * ((ws.zd()[i] - buf.target[i]) as f64).powi(2);
                    pen += ws.delta()[i] as f64;
                    if !want_inside[f] {
                        pen_out += ws.delta()[i] as f64;
                    }
                    pen_share += share[i % p] as f64 * ws.delta()[i] as f64;
                    if !free[i % p] {
                        pen_free += ws.delta()[i] as f64;
                        if !want_inside[f] {
                            pen_out_free += ws.delta()[i] as f64;
                        }
                    }
                }
            }
            // The loss of the hand case's buffers under `opts`, and its count.
            let loss_of = |opts: LossOpts<'_>| {
                let (mut g, mut rng, mut ob) = (vec![0.0f32; m.params().len()], Rng::new(1), ObjBuf::default());
                loss_and_grad(k, &m, Stage::Teacher, opts, &buf, &windows, w, &mut rng, &mut ob, &mut g).unwrap()
            };
            let opts = LossOpts { monadic_weight: 0.7, delta_weight: 0.9, dyadic_weight: 0.6, ..LossOpts::default() };
            // With `delta_outside` the penalty sums only the steps outside
            // the ranges, over the same denominator.
            let (loss, _) = loss_of(LossOpts { delta_outside: true, ..opts });
            let want_out = (fc + 0.7 * mo + 0.6 * dy + 0.9 * pen_out) / (n * p as f64);
            assert!((loss - want_out).abs() <= 1e-6 * want_out, "{variant}: outside {loss} vs {want_out}");
            assert!(pen_out < pen, "{variant}: the ranges hold some of the penalty");
            // With free dimensions, only the others' `delta` counts, over the
            // same denominator; with `delta_outside` too, only theirs outside.
            let (loss, _) = loss_of(LossOpts { delta_share: &share0, ..opts });
            let want_free = (fc + 0.7 * mo + 0.6 * dy + 0.9 * pen_free) / (n * p as f64);
            assert!((loss - want_free).abs() <= 1e-6 * want_free, "{variant}: free {loss} vs {want_free}");
            assert!(pen_free < pen && pen_out_free < pen_out && pen_out_free < pen_free, "{variant}");
            let (loss, _) = loss_of(LossOpts { delta_share: &share, ..opts });
            let want_share = (fc + 0.7 * mo + 0.6 * dy + 0.9 * pen_share) / (n * p as f64);
            assert!((loss - want_share).abs() <= 1e-6 * want_share, "{variant}: share {loss} vs {want_share}");
            assert!(pen_free < pen_share && pen_share < pen, "{variant}");
            let (loss, _) = loss_of(LossOpts { delta_share: &share0, delta_outside: true, ..opts });
            let want_both = (fc + 0.7 * mo + 0.6 * dy + 0.9 * pen_out_free) / (n * p as f64);
            assert!((loss - want_both).abs() <= 1e-6 * want_both, "{variant}: free outside {loss} vs {want_both}");
            // Flags of another length are refused, not misread.
            let (mut g, mut rng, mut ob) = (vec![0.0f32; m.params().len()], Rng::new(1), ObjBuf::default());
            let short = LossOpts { delta_share: &share0[1..], ..opts };
            let e = loss_and_grad(k, &m, Stage::Teacher, short, &buf, &windows, w, &mut rng, &mut ob, &mut g);
            assert!(e.unwrap_err().to_string().contains("7 values, expected p = 8"), "{variant}");
            let want = (fc + 0.7 * mo + 0.6 * dy + 0.9 * pen) / (n * p as f64);
            let (loss, count) = loss_of(opts);
            assert_eq!(count, n, "{variant}: the count is of frames");
            assert!((loss - want).abs() <= 1e-6 * want, "{variant}: {loss} vs {want}");
        }
    }

    #[test]
    fn parallel_rollout_equals_streamed_free_running() {
        for variant in [Variant::Tcn, Variant::Lstm] {
            for kind in [Kind::AvatarMonadic, Kind::Dram] {
                let (m, sess) = setup(kind, variant);
                let windows = sample_windows(&mut Rng::new(2), &sess, 3, 12);
                let mut buf = BatchBuf::default();
                buf.fill(&sess, &windows, 12, m.norm()).unwrap();
                for kk in [1usize, 3, 6] {
                    let (loss, _) = run(&m, Stage::Rollout(kk), &sess, &windows, 12);
                    let want = streamed_rollout_loss(&m, &buf, &windows, 12, kk);
                    assert!(
                        (loss - want).abs() <= 1e-5 * want.abs(),
                        "{kind} {variant} k={kk}: {loss} vs streamed {want}"
                    );
                }
            }
        }
    }

    /// Directional finite differences of the teacher-forced and rollout
    /// losses, with and without the monadic term, against the analytic
    /// gradient.
    #[test]
    fn objective_gradients_match_finite_differences() {
        for variant in [Variant::Tcn, Variant::Lstm] {
            for kind in [Kind::AvatarMonadic, Kind::Dram] {
                let (m, sess) = setup(kind, variant);
                let windows = sample_windows(&mut Rng::new(3), &sess, 2, 10);
                let aux = LossOpts { monadic_weight: 0.7, ..LossOpts::default() };
                let sparse = LossOpts { monadic_weight: 0.7, delta_weight: 0.9, ..LossOpts::default() };
                let dyadic = LossOpts { monadic_weight: 0.7, dyadic_weight: 0.6, ..LossOpts::default() };
                let warm = LossOpts { monadic_weight: 0.7, delta_weight: 0.9, warmup: 4, ..LossOpts::default() };
                // `zm` shifted as the dyadic network reads it (ignored by avatar monadic).
                let zm_shifted =
                    LossOpts { monadic_weight: 0.7, delta_weight: 0.9, zm_offset: 0.5, ..LossOpts::default() };
                let v: Vec<f64> = (0..8).map(|i| 0.25 + 0.5 * i as f64).collect();
                let robust = LossOpts {
                    monadic_weight: 0.7,
                    dyadic_weight: 0.6,
                    loss: Loss { penalty: dram_loss::Penalty::PseudoHuber { scale: 0.3 }, dim_weights: Some(&v) },
                    ..LossOpts::default()
                };
                // The same session with emphasis ranges (overlapping, of two
                // weights, and one past the windows' end).
                let emph: &'static [Emphasis] =
                    Vec::leak(vec![Emphasis::new(5..9, 3.0), Emphasis::new(8..12, 2.0), Emphasis::new(30..40, 3.0)]);
                let sess_e = vec![Src { emphasis: emph, ..sess[0] }];
                let plain = [
                    (Stage::Rollout(4), LossOpts::default()),
                    (Stage::Teacher, LossOpts::default()),
                    (Stage::Teacher, aux),
                    (Stage::Rollout(4), aux),
                    (Stage::Teacher, sparse),
                    (Stage::Rollout(4), sparse),
                    (Stage::Teacher, dyadic),
                    (Stage::Rollout(4), dyadic),
                    (Stage::Teacher, robust),
                    (Stage::Rollout(4), robust),
                    (Stage::Teacher, warm),
                    (Stage::Rollout(8), warm),
                    (Stage::Teacher, zm_shifted),
                    (Stage::Rollout(4), zm_shifted),
                ];
                let outside = LossOpts { delta_outside: true, ..sparse };
                // The last joint's dimensions free of the penalty.
                let p = m.config().p;
                let free: Vec<f32> = (0..p).map(|j| if j >= p - 4 { 0.0 } else { 1.0 }).collect();
                let freed = LossOpts { delta_share: &free, ..sparse };
                let freed_outside = LossOpts { delta_share: &free, ..outside };
                // The first joint's dimensions at a third of the penalty.
                let part: Vec<f32> = (0..p).map(|j| if j < 4 { 1.0 / 3.0 } else { 1.0 }).collect();
                let parted = LossOpts { delta_share: &part, ..outside };
                let weighted = [
                    (Stage::Teacher, sparse),
                    (Stage::Rollout(4), sparse),
                    (Stage::Teacher, dyadic),
                    (Stage::Teacher, outside),
                    (Stage::Rollout(4), outside),
                    (Stage::Teacher, freed),
                    (Stage::Rollout(4), freed_outside),
                    (Stage::Teacher, parted),
                ];
                // Dropout: each pass draws its own masks (the TCN here; the
                // tiny LSTM has one layer, nothing between layers to drop, and
                // the model crate checks the LSTM's with two).
                let dropped = LossOpts { dropout: 0.3, ..sparse };
                let dropped_cases: &[(Stage, LossOpts<'_>)] = match variant {
                    Variant::Tcn => &[(Stage::Teacher, dropped), (Stage::Rollout(4), dropped)],
                    Variant::Lstm => &[],
                };
                let cases = plain
                    .iter()
                    .chain(dropped_cases)
                    .map(|&(s, o)| (s, o, false))
                    .chain(weighted.iter().map(|&(s, o)| (s, o, true)));
                for (stage, opts, emphasized) in cases {
                    let s = if emphasized { &sess_e } else { &sess };
                    let (l, g) = run_with(&m, stage, opts, s, &windows, 10);
                    if emphasized {
                        // The ranges meet the windows' counted frames.
                        assert_ne!(l, run_with(&m, stage, opts, &sess, &windows, 10).0);
                    }
                    let sess = s;
                    let mut rng = Rng::new(5);
                    let mut checked = 0;
                    for _ in 0..30 {
                        let v: Vec<f64> = (0..g.len()).map(|_| rng.normal()).collect();
                        let nv = v.iter().map(|x| x * x).sum::<f64>().sqrt();
                        let an: f64 = v.iter().zip(&g).map(|(a, b)| a * *b as f64 / nv).sum();
                        let eps = 1e-3;
                        let shifted = |sign: f64| {
                            let mut mm = m.clone();
                            for (p, d) in mm.params_mut().iter_mut().zip(&v) {
                                *p = (*p as f64 + sign * eps * d / nv) as f32;
                            }
                            run_with(&mm, stage, opts, sess, &windows, 10).0
                        };
                        let fd = (shifted(1.0) - shifted(-1.0)) / (2.0 * eps);
                        // TCN relus may sit on a kink along a random direction; those are skipped
                        // by requiring the two one-sided slopes to agree.
                        let (lp, l0, lm) =
                            (shifted(1.0), run_with(&m, stage, opts, sess, &windows, 10).0, shifted(-1.0));
                        let (s1, s2) = ((lp - l0) / eps, (l0 - lm) / eps);
                        if (s1 - s2).abs() > 0.05 * s1.abs().max(s2.abs()) + 1e-3 {
                            continue;
                        }
                        assert!(
                            (fd - an).abs() <= 2e-2 * fd.abs().max(an.abs()) + 5e-4,
                            "{kind} {variant} {stage:?} {opts:?} emphasized {emphasized}: analytic {an} vs fd {fd}"
                        );
                        checked += 1;
                        if checked == 3 {
                            break;
                        }
                    }
                    assert!(checked > 0, "{kind} {variant} {stage:?} {opts:?}: no smooth direction found");
                }
            }
        }
    }

    /// Scheduled sampling trains the second pass only: its gradient is the
    /// finite-difference gradient of the teacher-forced loss with the sampled
    /// poses held fixed.
    #[test]
    fn scheduled_sampling_gradient_is_the_frozen_sample_gradient() {
        let k = dram_kernels::kernels();
        for variant in [Variant::Tcn, Variant::Lstm] {
            let (m, sess) = setup(Kind::Dram, variant);
            let windows = sample_windows(&mut Rng::new(3), &sess, 2, 10);
            let p = m.config().p;
            let mut buf = BatchBuf::default();
            buf.fill(&sess, &windows, 10, m.norm()).unwrap();
            let (_, g) = run(&m, Stage::Sampled(0.6), &sess, &windows, 10);
            // The same sample as `run` draws (Rng::new(1)).
            let seq = SeqDims::new(2, 10);
            let mut first = vec![0.0f32; 2 * 10 * p];
            m.forward(k, seq, &inputs(&buf, &buf.y), &mut Workspace::new(), &mut first).unwrap();
            let mut mixed = Vec::new();
            mix_poses(&mut mixed, &buf.y, &first, &windows, 10, p, 0.6, &mut Rng::new(1));
            assert_ne!(mixed, buf.y, "some poses must be sampled");
            let frozen = BatchBuf { y: mixed, ..buf_clone(&buf) };
            let (_, gt) = {
                let mut g2 = vec![0.0f32; m.params().len()];
                let r = loss_and_grad(
                    k,
                    &m,
                    Stage::Teacher,
                    LossOpts::default(),
                    &frozen,
                    &windows,
                    10,
                    &mut Rng::new(1),
                    &mut ObjBuf::default(),
                    &mut g2,
                )
                .unwrap();
                (r, g2)
            };
            dram_testing::check_close("scheduled sampling gradient", &g, &gt, 1e-6, 1e-5).unwrap();
        }
    }

    fn buf_clone(b: &BatchBuf) -> BatchBuf {
        BatchBuf {
            x: b.x.clone(),
            y: b.y.clone(),
            xh: b.xh.clone(),
            yh: b.yh.clone(),
            target: b.target.clone(),
            mask: b.mask.clone(),
            inside: b.inside.clone(),
        }
    }

    #[test]
    fn schedules_ramp_up() {
        let o = Objective::Rollout { max_steps: 16, ramp_epochs: 4 };
        assert_eq!(o.stage(0), Stage::Rollout(4));
        assert_eq!(o.stage(3), Stage::Rollout(16));
        assert_eq!(o.stage(10), Stage::Rollout(16));
        let s = Objective::ScheduledSampling { max_prob: 0.5, ramp_epochs: 2 };
        assert_eq!(s.stage(0), Stage::Sampled(0.25));
        assert_eq!(s.stage(5), Stage::Sampled(0.5));
        assert!(Objective::Rollout { max_steps: 0, ramp_epochs: 1 }.validate().is_err());
    }

    /// Scheduled sampling's mix by hand: at probability 1 step `j >= 1` of
    /// each window reads the first pass's output of step `j - 1` (its
    /// prediction of frame `j - 1`, the pose step `j` reads); step 0 and the
    /// padding past a window's end keep the recording; at 0 nothing changes.
    #[test]
    fn sampled_poses_are_the_predictions_of_the_previous_step() {
        let (w, p) = (4, 2);
        let windows = [Window { session: 0, start: 0, len: 4 }, Window { session: 0, start: 5, len: 2 }];
        let recorded: Vec<f32> = (0..2 * w * p).map(|i| i as f32).collect();
        let first: Vec<f32> = (0..2 * w * p).map(|i| 100.0 + i as f32).collect();
        let mut pose = Vec::new();
        mix_poses(&mut pose, &recorded, &first, &windows, w, p, 1.0, &mut Rng::new(1));
        let mut want = recorded.clone();
        for (bi, len) in [(0, 4), (1, 2)] {
            for j in 1..len {
                for i in 0..p {
                    want[(bi * w + j) * p + i] = first[(bi * w + j - 1) * p + i];
                }
            }
        }
        assert_eq!(pose, want);
        mix_poses(&mut pose, &recorded, &first, &windows, w, p, 0.0, &mut Rng::new(1));
        assert_eq!(pose, recorded);
    }

    /// Each pass of a rollout draws its own dropout masks (seed `s ^ i` for
    /// pass `i`, `s` the step's draw): the loss is that of the passes run
    /// by hand with those masks, and not that of one mask for every pass.
    #[test]
    fn each_rollout_pass_draws_its_own_dropout_masks() {
        let k = dram_kernels::kernels();
        let (m, sess) = setup(Kind::Dram, Variant::Tcn);
        let windows = sample_windows(&mut Rng::new(3), &sess, 2, 10);
        let (w, p, kk, rate) = (10, m.config().p, 4, 0.3);
        let mut buf = BatchBuf::default();
        buf.fill(&sess, &windows, w, m.norm()).unwrap();
        let (loss, _) =
            run_with(&m, Stage::Rollout(kk), LossOpts { dropout: rate, ..LossOpts::default() }, &sess, &windows, w);
        // Without noise, offsets or shifts, the masks' seed is the first draw.
        let s = Rng::new(1).next_u64();
        let by_hand = |seed_of: &dyn Fn(usize) -> u64| {
            let mut pose = buf.y.clone();
            let mut out = vec![0.0f32; 2 * w * p];
            for i in 0..kk {
                let mut ws = Workspace::new();
                ws.set_dropout(Some(Dropout { rate, seed: seed_of(i) }));
                m.forward(k, SeqDims::new(2, w), &inputs(&buf, &pose), &mut ws, &mut out).unwrap();
                pose.copy_from_slice(&buf.y);
                for (bi, win) in windows.iter().enumerate() {
                    let len = win.len.min(w);
                    for j in len.saturating_sub(kk) + 1..len {
                        let (dst, src) = ((bi * w + j) * p, (bi * w + j - 1) * p);
                        pose[dst..dst + p].copy_from_slice(&out[src..src + p]);
                    }
                }
            }
            let (mut sse, mut n) = (0.0f64, 0.0f64);
            for (bi, win) in windows.iter().enumerate() {
                let len = win.len.min(w);
                for j in len.saturating_sub(kk)..len {
                    for i in (bi * w + j) * p..(bi * w + j + 1) * p {
                        sse += ((out[i] - buf.target[i]) as f64).powi(2);
                        n += 1.0;
                    }
                }
            }
            sse / n
        };
        let own = by_hand(&|i| s ^ i as u64);
        assert!((loss - own).abs() <= 1e-6 * own, "{loss} vs by hand {own}");
        let same = by_hand(&|_| s);
        assert!((own - same).abs() > 1e-3 * own, "the passes' masks matter: {own} vs {same}");
    }
}
