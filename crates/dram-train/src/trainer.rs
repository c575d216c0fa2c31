//! The training loop.
//!
//! Each epoch draws `steps_per_epoch` minibatches of `batch` random windows
//! (from the epoch's own random stream, `seed` forked by the epoch number),
//! computes the teacher-forced MSE gradient data-parallel over a fixed
//! number of shards (each shard on its own worker, the shard gradients summed
//! in shard order), clips the global norm, and takes an Adam step at the
//! epoch's learning rate `lr * decay^epoch`. After each epoch the
//! teacher-forced validation loss is computed over whole validation
//! sessions (or, with [`TrainConfig::val_free_run`], the loss of free runs
//! through them); the best parameters are kept; training stops after `patience`
//! epochs without improvement (with the curriculum: moves to the next window
//! length instead, and stops at the last) and ends with the best parameters.
//!
//! Determinism: the shards are fixed (they do not depend on the thread
//! count) and reduced in a fixed order, and every random draw comes from the
//! seed and the epoch number, so the same seed, data and settings give
//! bit-identical weights with any thread count, on the same SIMD tier
//! (`DRAM_SIMD`; tiers differ in the last bits of their sums).

use crate::adam::{Adam, AdamConfig, clip_global_norm};
use crate::checkpoint::{self, RunState};
use crate::data::{BatchBuf, Src, Stream, TrainSession, Window, compute_normalization, sample_windows, validate};
use crate::error::TrainError;
use crate::objective::{LossOpts, ObjBuf, Objective, Stage, loss_and_grad};
use dram_kernels::Kernels;
use dram_loss::{Loss, Penalty};
use dram_model::json::Json;
use dram_model::rng::Rng;
use dram_model::{ForecastMode, Model, Normalization, SeqDims, SessionStreams, Workspace};
use rayon::prelude::*;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Training settings. [`TrainConfig::default`] gives MODEL.md's recipe:
/// Adam lr 1e-3, decay 0.99 per epoch, early stop after 3 epochs without
/// improvement.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainConfig {
    /// Maximum epochs.
    pub epochs: usize,
    /// Windows per minibatch.
    pub batch: usize,
    /// Steps per window (the full window length).
    pub window: usize,
    /// Minibatches per epoch; 0 = enough to visit the training frames about once
    /// (at most 200).
    pub steps_per_epoch: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// Learning-rate decay per epoch.
    pub lr_decay: f64,
    /// Global gradient-norm clip (0 = off).
    pub clip: f64,
    /// Epochs without validation improvement before stopping.
    pub patience: usize,
    /// The length curriculum: windows of 2, 4, 8, ... steps up to `window`,
    /// moving on each time validation stops improving.
    pub curriculum: bool,
    /// The seed of initialisation-independent randomness (window sampling).
    pub seed: u64,
    /// Worker threads (0 = all cores). Does not change the result.
    pub threads: usize,
    /// Data-parallel shards per minibatch (fixed, so the result does not
    /// depend on the thread count), 1 to 4096.
    pub shards: usize,
    /// Where to write checkpoints (atomically), if anywhere.
    pub checkpoint: Option<PathBuf>,
    /// Write a checkpoint every this many epochs (and, whatever this is,
    /// after the last epoch, the early stop, and the epoch after which the
    /// run is interrupted or reaches its time limit).
    pub checkpoint_every: usize,
    /// Stop after this much wall time (makes the run depend on the machine).
    pub time_limit: Option<Duration>,
    /// The training objective (teacher forcing by default).
    pub objective: Objective,
    /// Standard deviation (normalised units) of Gaussian noise added to the
    /// recorded previous poses the model reads in training (0 = none).
    pub input_noise: f64,
    /// Standard deviation (normalised units) of a Gaussian offset, one per
    /// training window and pose dimension, constant over the window, added
    /// to the recorded previous poses the model reads in training (after
    /// `input_noise`; 0 = none): the slow drift of a free run's posture,
    /// which a history cannot average away, so the model learns to take the
    /// absolute pose from its other inputs.
    pub input_offset: f64,
    /// Standard deviation (normalised units) of a Gaussian shift, one per
    /// training window and pose dimension, constant over the window, added
    /// to the monadic forecast `zm` as the dyadic network reads it (DRAM and
    /// DRAM w/o attention; ignored for other kinds; 0 = none). The mixture
    /// keeps `zm` itself, so `f_d` learns to take the absolute pose from the
    /// interlocutor rather than from `zm`, and can correct a free run whose
    /// posture has wandered.
    pub zm_offset: f64,
    /// Weight of an extra loss on the monadic forecast `zm` of the kinds
    /// whose monadic network feeds a dyadic one (DRAM, DRAM w/o attention):
    /// `monadic_weight * mse(zm, y)`, so that `f_m` stays a monadic
    /// forecaster and DRAM's residual `delta = tanh|zd - zm|` grows where
    /// the interlocutor changes the forecast (0 = MODEL.md's loss only).
    pub monadic_weight: f64,
    /// Weight of a sparsity penalty on DRAM's residual:
    /// `delta_weight * mean(delta)` over the counted frames and pose
    /// dimensions, so that `f_d` departs from `f_m` (and `delta` rises) only
    /// where that lowers the forecast's error (0 = none; DRAM only).
    pub delta_weight: f64,
    /// The sparsity penalty leaves out the frames of the training sessions'
    /// emphasis ranges (the annotated reactions of `--reaction-weight`), with
    /// the same denominator: `delta` is pushed towards 0 everywhere but
    /// where the avatar reacts. Needs emphasis ranges.
    pub delta_outside_reactions: bool,
    /// Joints, by name, whose `delta` the sparsity penalty leaves free
    /// everywhere (their four quaternion dimensions; the denominator stays
    /// the same): those joints may follow `f_d` at every frame, as a
    /// posture held from the interlocutor's needs, while `delta` of the
    /// others stays near 0 outside where it pays. `NAME=SHARE` keeps that
    /// share (in `[0, 1]`) of the joint's penalty instead of none. Empty:
    /// the penalty covers every joint. Needs `delta_weight > 0` (DRAM).
    pub delta_free_joints: Vec<String>,
    /// Weight of an extra loss on the dyadic forecast `zd` of the kinds
    /// whose monadic network feeds a dyadic one: `dyadic_weight * mse(zd, y)`,
    /// so that `f_d` is a forecaster of its own (one that reads the
    /// interlocutor) and DRAM's `delta = tanh|zd - zm|` is large where the
    /// two forecasters disagree, not only where the mixed output needs it
    /// (0 = none).
    pub dyadic_weight: f64,
    /// The per-element penalty of the forecast losses: MODEL.md's L2
    /// (default) or a pseudo-Huber penalty, whose minimiser for a small
    /// scale is the conditional median rather than the mean (a response
    /// that follows its cause most of the time is then forecast at full
    /// amplitude). Validation and early stopping use the same penalty.
    pub penalty: Penalty,
    /// Per-joint weights of the forecast losses, by joint name (joints not
    /// named weigh 1): each weight multiplies the penalty on that joint's
    /// four quaternion components, and the weights are then scaled so that
    /// their mean over the pose dimensions is 1 (the loss keeps its scale).
    /// Empty: every joint weighs the same (MODEL.md). Validation uses the
    /// same weights.
    pub joint_weights: Vec<(String, f64)>,
    /// Seconds of free running that validation scores (0 = MODEL.md's
    /// teacher-forced one-step loss). With `s > 0`, each validation session
    /// is cut into clips of the model's history (TCN; 1025 frames for an
    /// LSTM) plus `round(s * fps)` frames; each clip is seeded with the
    /// recorded pose over the history and then runs on its own output
    /// (renormalised quaternions, as `dram eval` runs), and the loss of the
    /// free-running frames (normalised units, the same penalty and weights)
    /// picks the kept epoch and drives early stopping. The teacher-forced
    /// loss rewards following the recorded previous pose; this criterion
    /// rewards what a deployed avatar does: run freely and react.
    pub val_free_run: f64,
    /// Leading frames of every training window that are run but not
    /// counted in the loss (0 = every frame counts, MODEL.md). A causal
    /// network reads zeros before a window's start, so a window's first
    /// frames see less history than any frame does at inference; with the
    /// model's history here (e.g. `--window 512 --warmup 256` for a history
    /// of 249 frames) every counted frame sees its whole receptive field.
    /// Must be below the window length (windows of the curriculum's shorter
    /// stages count at least their last frame).
    pub warmup: usize,
    /// Keep the model's normalisation statistics instead of computing them
    /// from the training sessions (when starting from a trained model's
    /// weights, which were learnt on its statistics).
    pub keep_normalization: bool,
    /// Exponential moving average of the weights (Polyak averaging): with
    /// `beta > 0`, after every optimiser step `ema = beta * ema + (1 - beta)
    /// * params` (starting from the initial weights), and validation,
    /// early stopping and the kept weights use `ema` instead of the
    /// optimiser's current weights, which keep training. Averages over
    /// about `1 / (1 - beta)` steps; 0 (the default, MODEL.md) turns it off.
    pub ema: f64,
    /// Decoupled weight decay (AdamW): every step first shrinks each
    /// parameter by `lr * weight_decay` of itself, `lr` the epoch's decayed
    /// learning rate. 0 (the default, MODEL.md's Adam) turns it off.
    pub weight_decay: f64,
    /// Dropout in training steps only: of the TCN blocks' activations after
    /// each relu (Bai, Kolter, Koltun 2018), or between LSTM layers (on every
    /// layer's output but the top one's, PyTorch's `nn.LSTM(dropout=p)`);
    /// each kept with probability `1 - dropout` and scaled by its inverse
    /// (validation and inference do not drop). 0 (the default, MODEL.md)
    /// turns it off; an LSTM of one layer refuses any other value.
    pub dropout: f64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            epochs: 100,
            batch: 32,
            window: 256,
            steps_per_epoch: 0,
            lr: 1e-3,
            lr_decay: 0.99,
            clip: 1.0,
            patience: 3,
            curriculum: false,
            seed: 0,
            threads: 0,
            shards: 8,
            checkpoint: None,
            checkpoint_every: 1,
            time_limit: None,
            objective: Objective::TeacherForced,
            input_noise: 0.0,
            input_offset: 0.0,
            zm_offset: 0.0,
            monadic_weight: 0.0,
            delta_weight: 0.0,
            delta_outside_reactions: false,
            delta_free_joints: Vec::new(),
            dyadic_weight: 0.0,
            penalty: Penalty::L2,
            joint_weights: Vec::new(),
            val_free_run: 0.0,
            warmup: 0,
            keep_normalization: false,
            ema: 0.0,
            weight_decay: 0.0,
            dropout: 0.0,
        }
    }
}

impl TrainConfig {
    fn validate(&self) -> Result<(), TrainError> {
        let bad = |m: &str| Err(TrainError::Config(m.to_string()));
        // A weight or scale where 0 turns the term off: finite and >= 0.
        let non_negative = |v: f64, what: &str, zero: &str| match v.is_finite() && v >= 0.0 {
            true => Ok(()),
            false => Err(TrainError::Config(format!("{what} must be a finite number >= 0 (0: {zero})"))),
        };
        if self.batch == 0 {
            return bad("batch must be >= 1");
        }
        if self.window < 1 {
            return bad("window must be >= 1 step");
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return bad("lr must be a positive number");
        }
        if !(self.lr_decay.is_finite() && self.lr_decay > 0.0 && self.lr_decay <= 1.0) {
            return bad("lr decay must be in (0, 1]");
        }
        non_negative(self.clip, "clip", "off")?;
        if self.shards == 0 {
            return bad("shards must be >= 1");
        }
        if self.shards > MAX_SHARDS {
            return bad("shards must be <= 4096 (a step has 4096 streams of random draws, one per shard)");
        }
        if self.checkpoint_every == 0 {
            return bad("checkpoint_every must be >= 1");
        }
        self.objective.validate()?;
        non_negative(self.input_noise, "input noise", "none")?;
        non_negative(self.input_offset, "input offset", "none")?;
        non_negative(self.zm_offset, "zm offset", "none")?;
        non_negative(self.monadic_weight, "monadic weight", "none")?;
        non_negative(self.delta_weight, "delta weight", "none")?;
        non_negative(self.dyadic_weight, "dyadic weight", "none")?;
        if let Err(e) = self.penalty.check() {
            return bad(&e);
        }
        if !(self.val_free_run.is_finite() && (0.0..=3600.0).contains(&self.val_free_run)) {
            return bad("free-running validation seconds must be in [0, 3600] (0 = teacher-forced)");
        }
        if !(self.ema.is_finite() && (0.0..1.0).contains(&self.ema)) {
            return bad("the weight average's beta must be in [0, 1) (0 = no averaging)");
        }
        if !(self.weight_decay.is_finite() && self.weight_decay >= 0.0 && self.lr * self.weight_decay < 1.0) {
            return bad("weight decay must be a finite number >= 0 with lr * weight decay below 1 (0: none)");
        }
        if !(self.dropout.is_finite() && (0.0..1.0).contains(&self.dropout)) {
            return bad("dropout must be in [0, 1) (0: none)");
        }
        if self.warmup >= self.window {
            return Err(TrainError::Config(format!(
                "warm-up frames ({}) must be fewer than the window's {} frames (at least one frame must count)",
                self.warmup, self.window
            )));
        }
        Ok(())
    }

    /// The window lengths of the curriculum (just `[window]` without it).
    pub fn stages(&self) -> Vec<usize> {
        if !self.curriculum {
            return vec![self.window];
        }
        let mut v = Vec::new();
        let mut w = 2usize.min(self.window);
        while w < self.window {
            v.push(w);
            w *= 2;
        }
        v.push(self.window);
        v
    }
}

/// One epoch's figures.
#[derive(Debug, Clone, PartialEq)]
pub struct EpochReport {
    /// Epoch number (0-based).
    pub epoch: usize,
    /// Mean training loss over the epoch's minibatches.
    pub train_loss: f64,
    /// Validation loss (normalised; the mean of the training penalty, the
    /// MSE for L2): teacher-forced, or of free runs with
    /// [`TrainConfig::val_free_run`].
    pub val_loss: f64,
    /// Best validation loss so far.
    pub best_val: f64,
    /// Learning rate of the epoch.
    pub lr: f64,
    /// Window length of the epoch.
    pub window: usize,
    /// Training frames per second of the epoch.
    pub frames_per_sec: f64,
}

/// Why training ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// `epochs` reached.
    MaxEpochs,
    /// `patience` epochs without improvement (at the last curriculum stage).
    EarlyStop,
    /// The time limit.
    TimeLimit,
    /// [`Progress::should_stop`] asked to stop.
    Interrupted,
}

/// The result of a run.
#[derive(Debug, Clone)]
pub struct TrainSummary {
    /// Epochs completed (including any before a resume).
    pub epochs: usize,
    /// The epoch of the best validation loss (its weights are the result).
    pub best_epoch: usize,
    /// The best validation loss.
    pub best_val_loss: f64,
    /// The validation loss of "repeat the last pose" (normalised, the
    /// same penalty; with free-running validation, the last seed pose held
    /// over each clip).
    pub hold_pose_val_loss: f64,
    /// Why it stopped.
    pub stop: StopReason,
    /// Training frames processed in this process.
    pub frames: u64,
    /// Wall time of this process's training.
    pub elapsed: Duration,
    /// `frames / elapsed`.
    pub frames_per_sec: f64,
    /// Train and validation loss per epoch (including any before a resume).
    pub history: Vec<(f64, f64)>,
    /// The run's settings as one line of JSON: everything a resume must
    /// match (the model configuration, every training option, the training
    /// and validation sessions with their frame counts and, last, a hash of
    /// each one's recordings).
    pub settings: String,
}

/// Receives progress; the CLI draws bars from it.
pub trait Progress {
    /// After each minibatch.
    fn step(&mut self, _epoch: usize, _step: usize, _steps: usize, _loss: f64) {}
    /// After each epoch.
    fn epoch(&mut self, _report: &EpochReport) {}
    /// Asked after each epoch (and its checkpoint): `true` interrupts the run,
    /// which can be resumed from the checkpoint later.
    fn should_stop(&mut self) -> bool {
        false
    }
}

/// The most shards a minibatch is cut into: each shard of each step draws
/// from its own stream, `step * MAX_SHARDS + shard`, and more would share
/// the next step's.
const MAX_SHARDS: usize = 4096;

/// A [`Progress`] that ignores everything.
#[derive(Debug, Default)]
pub struct Quiet;
impl Progress for Quiet {}

struct Worker {
    ob: ObjBuf,
    buf: BatchBuf,
    grads: Vec<f32>,
    loss: f64,
    count: f64,
}

impl Worker {
    /// A shard's worker for a model of `n_params` parameters.
    fn new(n_params: usize) -> Worker {
        Worker { ob: ObjBuf::default(), buf: BatchBuf::default(), grads: vec![0.0; n_params], loss: 0.0, count: 0.0 }
    }
}

/// The windows of one step and where they come from.
#[derive(Clone, Copy)]
struct Batch<'a, 'b> {
    tr: &'a [Src<'b>],
    emphasized: bool,
    windows: &'a [Window],
    w: usize,
}

/// One step's gradient into `grad`: the windows cut into `workers.len()`
/// shards of `ceil(batch / shards)` windows, each shard's loss and the
/// gradient of its own mean on its worker, summed in shard order weighted
/// by the shards' counted frames (so that the sum is the gradient of the
/// whole batch's mean, whatever the shards), then clipped to `cfg.clip`.
/// Returns the batch's loss and the gradient's norm before clipping.
#[allow(clippy::too_many_arguments)]
fn step_gradient(
    k: &Kernels,
    params: &Model,
    cfg: &TrainConfig,
    stage: Stage,
    opts: LossOpts<'_>,
    batch: Batch<'_, '_>,
    (epoch, step): (usize, usize),
    pool: &rayon::ThreadPool,
    workers: &mut [Worker],
    grad: &mut [f32],
) -> Result<(f64, f64), TrainError> {
    let Batch { tr, emphasized, windows, w } = batch;
    let per = windows.len().div_ceil(workers.len());
    let result: Result<(), TrainError> = pool.install(|| {
        workers.par_iter_mut().enumerate().try_for_each(|(i, wk)| {
            let mine = &windows[(i * per).min(windows.len())..((i + 1) * per).min(windows.len())];
            wk.grads.fill(0.0);
            wk.loss = 0.0;
            wk.count = 0.0;
            if mine.is_empty() {
                return Ok(());
            }
            wk.buf.fill(tr, mine, w, params.norm())?;
            if emphasized {
                wk.buf.emphasize(tr, mine, w);
            }
            // Sampling draws depend on the seed, epoch, step and shard only.
            let mut srng = Rng::new(cfg.seed).fork(epoch as u64).fork((step * MAX_SHARDS + i) as u64 + 1);
            let (l, c) = loss_and_grad(k, params, stage, opts, &wk.buf, mine, w, &mut srng, &mut wk.ob, &mut wk.grads)?;
            wk.loss = l;
            wk.count = c;
            Ok(())
        })
    });
    result?;
    // Each shard's gradient is that of its own mean; weight them by
    // their element counts, summed in shard order.
    let total: f64 = workers.iter().map(|wk| wk.count).sum();
    grad.fill(0.0);
    let mut loss = 0.0;
    for wk in workers.iter() {
        if wk.count == 0.0 {
            continue;
        }
        let share = (wk.count / total) as f32;
        for (g, v) in grad.iter_mut().zip(&wk.grads) {
            *g += share * v;
        }
        loss += wk.loss * wk.count / total;
    }
    let norm = if cfg.clip > 0.0 { clip_global_norm(grad, cfg.clip) } else { crate::adam::global_norm(grad) };
    Ok((loss, norm))
}

/// The fingerprint's last field: a hash of each training and validation
/// session's recordings ([`crate::data::content_hash`]). Checkpoints written
/// before it was added have none, and resume as before (see
/// [`crate::checkpoint`]).
pub(crate) const RECORDINGS: &str = "recordings";

/// A one-line JSON description of everything that must match for a resume.
fn fingerprint(
    model: &Model,
    cfg: &TrainConfig,
    train: &[TrainSession<'_>],
    val: &[TrainSession<'_>],
) -> Result<String, TrainError> {
    let list = |s: &[TrainSession<'_>]| {
        Json::Arr(
            s.iter().map(|x| Json::Arr(vec![Json::Str(x.name.into()), Json::Num(x.streams.frames() as f64)])).collect(),
        )
    };
    let mut fields = vec![
        ("config".into(), model.config().to_json()),
        ("epochs".into(), Json::Num(cfg.epochs as f64)),
        ("batch".into(), Json::Num(cfg.batch as f64)),
        ("window".into(), Json::Num(cfg.window as f64)),
        ("steps_per_epoch".into(), Json::Num(cfg.steps_per_epoch as f64)),
        ("lr".into(), Json::Str(format!("{:?}", cfg.lr))),
        ("lr_decay".into(), Json::Str(format!("{:?}", cfg.lr_decay))),
        ("clip".into(), Json::Str(format!("{:?}", cfg.clip))),
        ("patience".into(), Json::Num(cfg.patience as f64)),
        ("curriculum".into(), Json::Bool(cfg.curriculum)),
        ("seed".into(), Json::Str(cfg.seed.to_string())),
        ("shards".into(), Json::Num(cfg.shards as f64)),
        ("objective".into(), Json::Str(cfg.objective.describe())),
        ("input_noise".into(), Json::Str(format!("{:?}", cfg.input_noise))),
        ("train".into(), list(train)),
        ("val".into(), list(val)),
    ];
    if cfg.keep_normalization {
        fields.push(("keep_normalization".into(), Json::Bool(true)));
    }
    if cfg.input_offset > 0.0 {
        fields.push(("input_offset".into(), Json::Str(format!("{:?}", cfg.input_offset))));
    }
    if cfg.zm_offset > 0.0 {
        fields.push(("zm_offset".into(), Json::Str(format!("{:?}", cfg.zm_offset))));
    }
    if cfg.ema > 0.0 {
        fields.push(("ema".into(), Json::Str(format!("{:?}", cfg.ema))));
    }
    if cfg.weight_decay > 0.0 {
        fields.push(("weight_decay".into(), Json::Str(format!("{:?}", cfg.weight_decay))));
    }
    if cfg.dropout > 0.0 {
        fields.push(("dropout".into(), Json::Str(format!("{:?}", cfg.dropout))));
    }
    if cfg.monadic_weight > 0.0 {
        fields.push(("monadic_weight".into(), Json::Str(format!("{:?}", cfg.monadic_weight))));
    }
    if cfg.delta_weight > 0.0 {
        fields.push(("delta_weight".into(), Json::Str(format!("{:?}", cfg.delta_weight))));
    }
    if cfg.delta_outside_reactions {
        fields.push(("delta_outside_reactions".into(), Json::Bool(true)));
    }
    if !cfg.delta_free_joints.is_empty() {
        // Canonical entries (`spine`, `spine=0.1`), so that `spine=0.10` resumes `spine=0.1`.
        let canon = |e: &String| match delta_free_entry(e) {
            Ok((name, 0.0)) => name.to_string(),
            Ok((name, sh)) => format!("{name}={sh:?}"),
            Err(_) => e.clone(),
        };
        let v: Vec<String> = cfg.delta_free_joints.iter().map(canon).collect();
        fields.push(("delta_free_joints".into(), Json::Str(v.join(","))));
    }
    if cfg.dyadic_weight > 0.0 {
        fields.push(("dyadic_weight".into(), Json::Str(format!("{:?}", cfg.dyadic_weight))));
    }
    if train.iter().any(|x| !x.emphasis.is_empty()) {
        // One weight: its value and the number of ranges per session (as
        // before ranges had weights of their own, so such checkpoints
        // resume); several: each range's weight, per session.
        let mut weights: Vec<f64> = train.iter().flat_map(|x| x.emphasis.iter().map(|e| e.weight)).collect();
        weights.sort_by(f64::total_cmp);
        weights.dedup();
        if let [w] = weights[..] {
            let ranges: Vec<Json> = train.iter().map(|x| Json::Num(x.emphasis.len() as f64)).collect();
            fields.push(("emphasis_weight".into(), Json::Str(format!("{w:?}"))));
            fields.push(("emphasis_ranges".into(), Json::Arr(ranges)));
        } else {
            let per: Vec<Json> = train
                .iter()
                .map(|x| Json::Arr(x.emphasis.iter().map(|e| Json::Str(format!("{:?}", e.weight))).collect()))
                .collect();
            fields.push(("emphasis_weights".into(), Json::Arr(per)));
        }
        // Where the ranges are (a resume with moved ranges would continue
        // a run under other weights): per session, an FNV-1a hash of its
        // ranges' frames.
        let at: Vec<Json> = train
            .iter()
            .map(|x| {
                let mut h: u64 = 0xcbf2_9ce4_8422_2325;
                for e in x.emphasis {
                    for v in [e.frames.start as u64, e.frames.end as u64] {
                        for b in v.to_le_bytes() {
                            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
                        }
                    }
                }
                Json::Str(format!("{h:016x}"))
            })
            .collect();
        fields.push(("emphasis_frames".into(), Json::Arr(at)));
    }
    if cfg.penalty != Penalty::L2 {
        fields.push(("penalty".into(), Json::Str(cfg.penalty.describe())));
    }
    if !cfg.joint_weights.is_empty() {
        let w = cfg.joint_weights.iter().map(|(j, w)| format!("{j}={w:?}")).collect::<Vec<_>>().join(",");
        fields.push(("joint_weights".into(), Json::Str(w)));
    }
    if cfg.val_free_run > 0.0 {
        fields.push(("val_free_run".into(), Json::Str(format!("{:?}", cfg.val_free_run))));
    }
    if cfg.warmup > 0 {
        fields.push(("warmup".into(), Json::Num(cfg.warmup as f64)));
    }
    // Last, so that a checkpoint without it compares with the rest.
    let (a, p) = (model.config().a, model.config().p);
    let mut hashes = Vec::with_capacity(train.len() + val.len());
    for s in train.iter().chain(val) {
        hashes.push(Json::Str(format!("{:016x}", crate::data::content_hash(s, a, p)?)));
    }
    fields.push((RECORDINGS.into(), Json::Arr(hashes)));
    Ok(Json::Obj(fields).to_string_compact())
}

/// Steps per validation chunk: whole sessions are never held in memory.
const VAL_CHUNK: usize = 4096;
/// Warm-up frames before an LSTM validation chunk (the state is rebuilt from
/// zero on these frames, which are not scored; see [`val_warmup`]).
const LSTM_WARMUP: usize = 1024;

/// Frames run before each validation chunk and not scored. For a TCN this is
/// the model's history ([`dram_model::ModelConfig::history`]) minus one, so
/// chunked validation equals running the whole session at once. An LSTM's state
/// depends on the whole past; after [`LSTM_WARMUP`] frames (about 11 s at
/// 90 fps, 4x the training window) the chunk boundaries change the loss
/// only in the far decimals.
fn val_warmup(model: &Model) -> usize {
    model.config().history().map_or(LSTM_WARMUP, |h| h - 1)
}

/// The index of joint `name` among `joints`, marked in `seen`; an unknown
/// or already seen name is refused, the message starting with `what`.
fn joint_slot(joints: &[String], seen: &mut [bool], name: &str, what: &str) -> Result<usize, TrainError> {
    let Some(j) = joints.iter().position(|n| n == name) else {
        return Err(TrainError::Config(format!(
            "{what} {name:?}: the model has no such joint; its joints: {}",
            joints.join(", ")
        )));
    };
    if std::mem::replace(&mut seen[j], true) {
        return Err(TrainError::Config(format!("{what} {name:?} given twice")));
    }
    Ok(j)
}

/// The per-dimension weights of `cfg.joint_weights` for `model`'s joints
/// (`None` without any, or when all are equal), scaled to mean 1. Errors name an unknown joint, a
/// joint named twice, a weight that is negative or not finite, or weights
/// that are all 0.
pub(crate) fn dim_weights(model: &Model, cfg: &TrainConfig) -> Result<Option<Vec<f64>>, TrainError> {
    if cfg.joint_weights.is_empty() {
        return Ok(None);
    }
    let joints = &model.config().joints;
    let mut per_joint = vec![1.0f64; joints.len()];
    let mut seen = vec![false; joints.len()];
    for (name, w) in &cfg.joint_weights {
        let j = joint_slot(joints, &mut seen, name, "joint weight for")?;
        if !(w.is_finite() && *w >= 0.0) {
            return Err(TrainError::Config(format!("joint weight {w} for {name:?} must be a finite number >= 0")));
        }
        per_joint[j] = *w;
    }
    let mean = per_joint.iter().sum::<f64>() / per_joint.len() as f64;
    if mean <= 0.0 {
        return Err(TrainError::Config("joint weights are all 0: nothing would be trained".into()));
    }
    if per_joint.iter().all(|w| *w == per_joint[0]) {
        return Ok(None); // equal weights scale to 1: MODEL.md's loss
    }
    Ok(Some(per_joint.iter().flat_map(|w| [w / mean; 4]).collect()))
}

/// The share of DRAM's `delta` penalty each pose dimension keeps, from
/// [`TrainConfig::delta_free_joints`]: `p` values (a named joint's four
/// dimensions get its share, every other dimension 1), or empty when no
/// joint is named. An entry is `NAME` (share 0: free) or `NAME=SHARE` with
/// `SHARE` in `[0, 1]`. Refuses unknown and repeated names, shares that are
/// not numbers in `[0, 1]`, every joint free (the penalty would be off:
/// that is `delta_weight 0`), and names without a penalty to free them from.
pub(crate) fn delta_shares(model: &Model, cfg: &TrainConfig) -> Result<Vec<f32>, TrainError> {
    if cfg.delta_free_joints.is_empty() {
        return Ok(Vec::new());
    }
    let joints = &model.config().joints;
    if model.config().kind == dram_model::Kind::Dram && cfg.delta_weight == 0.0 {
        return Err(TrainError::Config(format!(
            "delta-free joints ({}) need a delta penalty to be free of (delta weight > 0)",
            cfg.delta_free_joints.join(", ")
        )));
    }
    let mut share = vec![1.0f32; joints.len()];
    let mut seen = vec![false; joints.len()];
    for entry in &cfg.delta_free_joints {
        let (name, sh) = delta_free_entry(entry)?;
        let j = joint_slot(joints, &mut seen, name, "delta-free joint")?;
        share[j] = sh;
    }
    if share.iter().all(|&s| s == 0.0) {
        return Err(TrainError::Config(
            "every joint is delta-free: the delta penalty would be off (set the delta weight to 0 instead)".into(),
        ));
    }
    Ok(share.iter().flat_map(|&s| [s; 4]).collect())
}

/// One entry of [`TrainConfig::delta_free_joints`]: `NAME` (share 0) or
/// `NAME=SHARE`, `SHARE` a number in `[0, 1]`.
fn delta_free_entry(entry: &str) -> Result<(&str, f32), TrainError> {
    let Some((name, sh)) = entry.split_once('=') else { return Ok((entry.trim(), 0.0)) };
    let bad = || {
        TrainError::Config(format!(
            "delta-free joint {entry:?}: the share of the penalty {:?} is not a number in [0, 1] (NAME frees the joint, NAME=SHARE keeps that share, e.g. spine=0.1)",
            sh.trim()
        ))
    };
    let v: f32 = sh.trim().parse().map_err(|_| bad())?;
    if !(0.0..=1.0).contains(&v) {
        return Err(bad());
    }
    Ok((name.trim(), v))
}

/// Sum of the loss (squared errors for plain L2) and element count of the
/// teacher-forced prediction of a whole session (normalised), computed chunk
/// by chunk so memory does not grow with the session's length.
fn session_sse(k: &Kernels, model: &Model, s: &Src<'_>, pen: Loss<'_>) -> Result<(f64, f64), TrainError> {
    let p = model.config().p;
    let warm = val_warmup(model);
    let (mut buf, mut ws, mut out) = (BatchBuf::default(), Workspace::new(), Vec::new());
    let (mut sse, mut count) = (0.0f64, 0.0f64);
    let mut pos = 0;
    while pos < s.steps() {
        let n = VAL_CHUNK.min(s.steps() - pos);
        let w0 = pos.saturating_sub(warm);
        let len = pos + n - w0;
        buf.fill(std::slice::from_ref(s), &[Window { session: 0, start: w0, len }], len, model.norm())?;
        out.clear();
        out.resize(len * p, 0.0);
        model.forward(k, SeqDims::new(1, len), &buf.inputs(), &mut ws, &mut out)?;
        let skip = (pos - w0) * p;
        sse += pen.sum(p, &out[skip..], &buf.target[skip..])?;
        count += (n * p) as f64;
        pos += n;
    }
    Ok((sse, count))
}

/// The same for holding the last pose (`o_t = y_t`).
fn hold_pose_sse(s: &Src<'_>, norm: &Normalization, pen: Loss<'_>) -> Result<(f64, f64), TrainError> {
    let p = norm.avatar_pose.dim();
    let mut buf = BatchBuf::default();
    let (mut sse, mut pos) = (0.0f64, 0);
    while pos < s.steps() {
        let n = VAL_CHUNK.min(s.steps() - pos);
        buf.fill(std::slice::from_ref(s), &[Window { session: 0, start: pos, len: n }], n, norm)?;
        sse += pen.sum(p, &buf.y, &buf.target)?;
        pos += n;
    }
    Ok((sse, (s.steps() * p) as f64))
}

/// Seed and free-running frames of one free-running validation clip.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct FreeRun {
    seed: usize,
    free: usize,
}

impl FreeRun {
    /// `None` for teacher-forced validation.
    fn of(model: &Model, cfg: &TrainConfig) -> Option<FreeRun> {
        (cfg.val_free_run > 0.0).then(|| FreeRun {
            seed: val_warmup(model) + 1,
            free: ((cfg.val_free_run * model.config().fps).round() as usize).max(1),
        })
    }

    /// The clips `(start, frames)` tiling a session of `t` frames; a last
    /// clip shorter than the others is kept if it has a free-running frame.
    fn clips(self, t: usize) -> impl Iterator<Item = (usize, usize)> {
        let len = self.seed + self.free;
        (0..t).step_by(len).map(move |c| (c, len.min(t - c))).filter(move |(_, n)| *n > self.seed)
    }
}

/// Loss sum and element count of free runs through `s` (see
/// [`TrainConfig::val_free_run`]): every clip of [`FreeRun::clips`] is read
/// raw, seeded with its first `seed` recorded frames and run freely; the
/// free frames' forecasts and recordings are normalised by the model's pose
/// statistics and scored by `pen`. With `model = None`, the forecast holds
/// the clip's last seed frame (the reference criterion).
fn session_free_run(
    k: &Kernels,
    model: Option<&Model>,
    norm: &Normalization,
    s: &Src<'_>,
    pen: Loss<'_>,
    run: FreeRun,
) -> Result<(f64, f64), TrainError> {
    let p = norm.avatar_pose.dim();
    let a = norm.avatar_audio.dim();
    let (mut x, mut y, mut xh, mut yh) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut fc, mut rec) = (Vec::new(), Vec::new());
    let (mut sum, mut count) = (0.0f64, 0.0f64);
    for (c0, n) in run.clips(s.frames) {
        for (st, v, d) in [
            (Stream::AvatarAudio, &mut x, a),
            (Stream::AvatarPose, &mut y, p),
            (Stream::HumanAudio, &mut xh, a),
            (Stream::HumanPose, &mut yh, p),
        ] {
            v.resize(n * d, 0.0);
            s.data.read(st, c0, n, v).map_err(|e| TrainError::Data(format!("session {}: {e}", s.name)))?;
        }
        let free = (n - run.seed) * p;
        let recorded = &y[run.seed * p..];
        rec.resize(free, 0.0);
        fc.resize(free, 0.0);
        norm.avatar_pose.normalize(recorded, &mut rec);
        match model {
            Some(m) => {
                let clip =
                    SessionStreams { frames: n, avatar_audio: &x, avatar_pose: &y, human_audio: &xh, human_pose: &yh };
                let f = m.forecast_with(k, &clip, ForecastMode::Autoregressive { seed_frames: run.seed }, true)?;
                norm.avatar_pose.normalize(&f.pose[run.seed * p..], &mut fc);
            }
            None => {
                let last = &y[(run.seed - 1) * p..run.seed * p];
                for row in fc.chunks_exact_mut(p) {
                    norm.avatar_pose.normalize(last, row);
                }
            }
        }
        sum += pen.sum(p, &fc, &rec)?;
        count += free as f64;
    }
    Ok((sum, count))
}

fn mean_loss(parts: &[(f64, f64)]) -> f64 {
    let (s, c) = parts.iter().fold((0.0, 0.0), |(s, c), (a, b)| (s + a, c + b));
    if c > 0.0 { s / c } else { 0.0 }
}

/// `ema[i] = beta * ema[i] + (1 - beta) * params[i]`, in f32, element by
/// element (deterministic whatever the thread count). `ema` and `params`
/// have the model's parameter count.
fn ema_update(ema: &mut [f32], params: &[f32], beta: f32) {
    let keep = 1.0 - beta;
    for (e, &p) in ema.iter_mut().zip(params) {
        *e = beta * *e + keep * p;
    }
}

/// Trains `model` on `train`, validating on `val` (which must not be empty).
///
/// Without `resume`, the normalisation statistics are computed on `train`
/// and stored in the model, and the model's current parameters are the
/// starting point. With `resume` (a checkpoint of this same run) the model's
/// parameters, statistics and optimiser state come from the checkpoint and
/// the run continues after its last completed epoch.
pub fn train(
    model: &mut Model,
    train: &[TrainSession<'_>],
    val: &[TrainSession<'_>],
    cfg: &TrainConfig,
    resume: bool,
    progress: &mut dyn Progress,
) -> Result<TrainSummary, TrainError> {
    cfg.validate()?;
    if train.is_empty() {
        return Err(TrainError::Data("no training sessions".into()));
    }
    if val.is_empty() {
        return Err(TrainError::Data("no validation sessions (early stopping needs at least one)".into()));
    }
    validate(model, train, "training")?;
    validate(model, val, "validation")?;
    if let dram_model::NetSize::Lstm(l) = model.config().size
        && cfg.dropout > 0.0
        && l.layers < 2
    {
        return Err(TrainError::Config(format!(
            "dropout acts between LSTM layers (as PyTorch's nn.LSTM), and this model has {} (use dropout 0, or 2 or more layers)",
            l.layers
        )));
    }
    let k = dram_kernels::kernels();
    let (a, p) = (model.config().a, model.config().p);
    let fp = fingerprint(model, cfg, train, val)?;
    let adam_cfg = AdamConfig { weight_decay: cfg.weight_decay, ..AdamConfig::default() };
    let n_params = model.params().len();
    let mut state = match (&cfg.checkpoint, resume) {
        (Some(path), true) if path.exists() => checkpoint::load(path, model, &fp, adam_cfg, cfg.ema > 0.0)?,
        (None, true) => return Err(TrainError::Config("resume needs a checkpoint path".into())),
        _ => {
            if !cfg.keep_normalization {
                model.set_norm(compute_normalization(train, a, p)?)?;
            }
            RunState {
                next_epoch: 0,
                adam: Adam::new(n_params, adam_cfg),
                best_params: model.params().to_vec(),
                ema: if cfg.ema > 0.0 { model.params().to_vec() } else { Vec::new() },
                best_val: f64::INFINITY,
                best_epoch: 0,
                bad_epochs: 0,
                stage: 0,
                history: Vec::new(),
                frames_seen: 0,
                done: false,
            }
        }
    };
    let weights = dim_weights(model, cfg)?;
    let delta_share = delta_shares(model, cfg)?;
    let loss = Loss { penalty: cfg.penalty, dim_weights: weights.as_deref() };
    let tr: Vec<Src<'_>> = train.iter().map(Src::new).collect();
    let emphasized = tr.iter().any(|s| !s.emphasis.is_empty());
    if cfg.delta_outside_reactions && !emphasized && model.config().kind == dram_model::Kind::Dram {
        return Err(TrainError::Config(
            "the delta penalty outside the reactions needs annotated reactions in the training sessions \
             (emphasis ranges: --reaction-weight with an events.json)"
                .into(),
        ));
    }
    let va: Vec<Src<'_>> = val.iter().map(Src::new).collect();
    let free_run = FreeRun::of(model, cfg);
    // Validation by free running scores clips past the seed: without one
    // the loss would be 0 at every epoch and early stopping keep epoch 0.
    if let Some(run) = free_run
        && !va.iter().any(|s| s.frames > run.seed)
    {
        let longest = va
            .iter()
            .max_by_key(|s| s.frames)
            .map_or(String::from("none"), |s| format!("the longest, {}, has {}", s.name, s.frames));
        return Err(TrainError::Config(format!(
            "val_free_run: validating by free running seeds each clip with the model's history of {} frames, \
             so it needs a validation session of at least {} frames ({longest})",
            run.seed,
            run.seed + 1
        )));
    }
    let hold = mean_loss(
        &va.iter()
            .map(|s| match free_run {
                None => hold_pose_sse(s, model.norm(), loss),
                Some(run) => session_free_run(k, None, model.norm(), s, loss, run),
            })
            .collect::<Result<Vec<_>, _>>()?,
    );
    let threads =
        if cfg.threads == 0 { std::thread::available_parallelism().map_or(1, |n| n.get()) } else { cfg.threads };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| TrainError::Config(format!("thread pool: {e}")))?;
    let stages = cfg.stages();
    let train_steps: usize = tr.iter().map(Src::steps).sum();
    let steps = if cfg.steps_per_epoch > 0 {
        cfg.steps_per_epoch
    } else {
        train_steps.div_ceil(cfg.batch * cfg.window).clamp(1, 200)
    };
    let shards = cfg.shards.min(cfg.batch);
    let mut workers: Vec<Worker> = (0..shards).map(|_| Worker::new(n_params)).collect();
    let mut grad = vec![0.0f32; n_params];
    let t0 = Instant::now();
    let mut frames: u64 = 0;
    let mut stop = StopReason::MaxEpochs;
    let mut epoch = state.next_epoch;
    // The epoch the checkpoint file holds (a resumed run's is its start):
    // a run that stops between the every-`checkpoint_every` saves writes
    // the epochs since, so a resume does not train them again.
    let mut saved = state.next_epoch;
    while epoch < cfg.epochs && !state.done {
        if cfg.time_limit.is_some_and(|l| t0.elapsed() >= l) {
            stop = StopReason::TimeLimit;
            if let Some(path) = &cfg.checkpoint
                && saved != epoch
            {
                checkpoint::save(path, model, &state, &fp)?;
            }
            break;
        }
        let te = Instant::now();
        let w = stages[state.stage.min(stages.len() - 1)];
        let lr = cfg.lr * cfg.lr_decay.powi(epoch as i32);
        let mut rng = Rng::new(cfg.seed).fork(epoch as u64);
        let mut train_loss = 0.0;
        let mut epoch_frames = 0u64;
        for step in 0..steps {
            let windows = sample_windows(&mut rng, &tr, cfg.batch, w);
            let stage = cfg.objective.stage(epoch);
            let opts = LossOpts {
                input_noise: cfg.input_noise,
                input_offset: cfg.input_offset,
                zm_offset: cfg.zm_offset,
                monadic_weight: cfg.monadic_weight,
                delta_weight: cfg.delta_weight,
                delta_outside: cfg.delta_outside_reactions,
                delta_share: &delta_share,
                dyadic_weight: cfg.dyadic_weight,
                loss,
                warmup: cfg.warmup,
                dropout: cfg.dropout as f32,
            };
            let batch = Batch { tr: &tr, emphasized, windows: &windows, w };
            let (loss, norm) =
                step_gradient(k, model, cfg, stage, opts, batch, (epoch, step), &pool, &mut workers, &mut grad)?;
            let window_frames: u64 = windows.iter().map(|x| x.len.min(w) as u64).sum();
            if !loss.is_finite() {
                return Err(TrainError::NonFinite { epoch, step, what: "loss" });
            }
            if !norm.is_finite() {
                return Err(TrainError::NonFinite { epoch, step, what: "gradient" });
            }
            state.adam.step(model.params_mut(), &grad, lr);
            if cfg.ema > 0.0 {
                ema_update(&mut state.ema, model.params(), cfg.ema as f32);
            }
            train_loss += loss;
            epoch_frames += window_frames;
            progress.step(epoch, step, steps, loss);
        }
        frames += epoch_frames;
        state.frames_seen += epoch_frames;
        let epoch_secs = te.elapsed().as_secs_f64();
        // With a weight average, validate the average: it trades places
        // with the optimiser's weights until validation is done.
        if cfg.ema > 0.0 {
            model.params_mut().swap_with_slice(&mut state.ema);
        }
        let val_parts: Vec<(f64, f64)> = {
            let m: &Model = model;
            pool.install(|| {
                va.par_iter()
                    .map(|s| match free_run {
                        None => session_sse(k, m, s, loss),
                        Some(run) => session_free_run(k, Some(m), m.norm(), s, loss, run),
                    })
                    .collect::<Result<Vec<_>, _>>()
            })?
        };
        if cfg.ema > 0.0 {
            model.params_mut().swap_with_slice(&mut state.ema);
        }
        let val_loss = mean_loss(&val_parts);
        if !val_loss.is_finite() {
            return Err(TrainError::NonFinite { epoch, step: steps, what: "loss" });
        }
        let train_loss = train_loss / steps as f64;
        state.history.push((train_loss, val_loss));
        if val_loss < state.best_val {
            state.best_val = val_loss;
            state.best_epoch = epoch;
            // The validated weights: the average's, or the optimiser's.
            state.best_params.copy_from_slice(if cfg.ema > 0.0 { &state.ema } else { model.params() });
            state.bad_epochs = 0;
        } else {
            state.bad_epochs += 1;
            if state.bad_epochs >= cfg.patience.max(1) {
                if state.stage + 1 < stages.len() {
                    state.stage += 1;
                    state.bad_epochs = 0;
                } else {
                    state.done = true;
                }
            }
        }
        progress.epoch(&EpochReport {
            epoch,
            train_loss,
            val_loss,
            best_val: state.best_val,
            lr,
            window: w,
            frames_per_sec: epoch_frames as f64 / epoch_secs.max(1e-9),
        });
        epoch += 1;
        state.next_epoch = epoch;
        let stopping = !state.done && progress.should_stop();
        if let Some(path) = &cfg.checkpoint
            && (epoch % cfg.checkpoint_every == 0 || state.done || epoch == cfg.epochs || stopping)
        {
            checkpoint::save(path, model, &state, &fp)?;
            saved = epoch;
        }
        if stopping {
            stop = StopReason::Interrupted;
            break;
        }
    }
    if state.done {
        stop = StopReason::EarlyStop;
    }
    model.params_mut().copy_from_slice(&state.best_params);
    let elapsed = t0.elapsed();
    Ok(TrainSummary {
        epochs: state.next_epoch,
        best_epoch: state.best_epoch,
        best_val_loss: state.best_val,
        hold_pose_val_loss: hold,
        stop,
        frames,
        elapsed,
        frames_per_sec: frames as f64 / elapsed.as_secs_f64().max(1e-9),
        history: state.history,
        settings: fp,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::{Emphasis, FrameSource, SessionData};
    use dram_model::{Kind, LstmSize, ModelConfig, NetSize, Preset, Variant};

    /// A conversation-like toy: the avatar's two joints rotate with smooth
    /// oscillations whose speed follows its audio; the interlocutor's pose
    /// is a delayed copy.
    pub(crate) struct Toy {
        pub(crate) frames: usize,
        pub(crate) x: Vec<f32>,
        pub(crate) y: Vec<f32>,
        pub(crate) xh: Vec<f32>,
        pub(crate) yh: Vec<f32>,
    }

    impl Toy {
        pub(crate) fn new(frames: usize, seed: u64) -> Toy {
            let mut rng = Rng::new(seed);
            let (a, p) = (3, 8);
            let (mut x, mut y, mut xh, mut yh) =
                (vec![0.0; frames * a], vec![0.0; frames * p], vec![0.0; frames * a], vec![0.0; frames * p]);
            let mut phase = rng.uniform(0.0, 6.0);
            for t in 0..frames {
                let loud = 0.5 + 0.5 * ((t as f64) * 0.05 + seed as f64).sin();
                phase += 0.08 + 0.12 * loud;
                x[t * a] = loud as f32;
                x[t * a + 1] = (rng.normal() * 0.1) as f32;
                x[t * a + 2] = (phase.cos() * 0.3) as f32;
                for j in 0..2 {
                    let ang = 0.4 * (phase + j as f64).sin();
                    y[t * p + 4 * j] = (ang / 2.0).cos() as f32;
                    y[t * p + 4 * j + 1] = (ang / 2.0).sin() as f32;
                }
                let d = t.saturating_sub(5);
                for i in 0..p {
                    yh[t * p + i] = y[d * p + i];
                }
                xh[t * a] = (rng.normal() * 0.2) as f32;
            }
            Toy { frames, x, y, xh, yh }
        }

        pub(crate) fn session<'a>(&'a self, name: &'a str) -> TrainSession<'a> {
            TrainSession {
                name,
                fps: 30.0,
                streams: SessionStreams {
                    frames: self.frames,
                    avatar_audio: &self.x,
                    avatar_pose: &self.y,
                    human_audio: &self.xh,
                    human_pose: &self.yh,
                }
                .into(),
                emphasis: &[],
            }
        }
    }

    fn model(kind: Kind, variant: Variant, seed: u64) -> Model {
        let cfg = ModelConfig::new(kind, variant, Preset::Tiny, 3, vec!["a".into(), "b".into()], 30.0).unwrap();
        Model::init(cfg, seed).unwrap()
    }

    fn quick() -> TrainConfig {
        TrainConfig {
            epochs: 4,
            batch: 8,
            window: 32,
            steps_per_epoch: 15,
            lr: 5e-3,
            seed: 7,
            ..TrainConfig::default()
        }
    }

    #[test]
    fn normalization_of_sessions_of_other_widths_is_refused_by_name() {
        // The toy sessions have 3 audio and 8 pose columns.
        let toy = Toy::new(50, 1);
        let s = toy.session("toy");
        compute_normalization(&[s], 3, 8).unwrap();
        for (a, p) in [(4, 8), (2, 8), (3, 12)] {
            let e = compute_normalization(&[s], a, p).unwrap_err().to_string();
            assert!(e.contains("session toy") && e.contains("avatar_"), "a {a}, p {p}: {e}");
        }
    }

    #[test]
    fn validation_loss_falls_well_below_holding_the_last_pose() {
        let data: Vec<Toy> = (0..4).map(|i| Toy::new(600, i)).collect();
        let names = ["s0", "s1", "s2", "s3"];
        let sessions: Vec<TrainSession<'_>> = data.iter().zip(names).map(|(d, n)| d.session(n)).collect();
        for variant in [Variant::Tcn, Variant::Lstm] {
            let mut m = model(Kind::AvatarMonadic, variant, 1);
            let cfg = TrainConfig { epochs: 12, steps_per_epoch: 40, ..quick() };
            let s = train(&mut m, &sessions[..3], &sessions[3..], &cfg, false, &mut Quiet).unwrap();
            assert!(
                s.best_val_loss < 0.5 * s.hold_pose_val_loss,
                "{variant}: best validation loss {} vs hold-the-last-pose {}",
                s.best_val_loss,
                s.hold_pose_val_loss
            );
            assert!(s.frames_per_sec > 0.0 && s.frames > 0);
        }
    }

    #[test]
    fn same_seed_gives_bit_identical_weights_with_any_thread_count() {
        let data: Vec<Toy> = (0..3).map(|i| Toy::new(200, i)).collect();
        let s: Vec<TrainSession<'_>> = data.iter().zip(["a", "b", "c"]).map(|(d, n)| d.session(n)).collect();
        let run = |threads: usize| {
            let mut m = model(Kind::Dram, Variant::Tcn, 3);
            train(&mut m, &s[..2], &s[2..], &TrainConfig { threads, ..quick() }, false, &mut Quiet).unwrap();
            m.params().to_vec()
        };
        let one = run(1);
        assert_eq!(one, run(1), "same seed, same threads");
        assert_eq!(one, run(2), "the shards, not the threads, fix the summation order");
        let mut m = model(Kind::Dram, Variant::Tcn, 3);
        train(&mut m, &s[..2], &s[2..], &TrainConfig { seed: 8, ..quick() }, false, &mut Quiet).unwrap();
        assert_ne!(one, m.params(), "another seed samples other windows");
    }

    /// The toy behind a [`FrameSource`], as a file-backed session would be.
    struct ToySource<'a>(&'a Toy);
    impl FrameSource for ToySource<'_> {
        fn frames(&self) -> usize {
            self.0.frames
        }
        fn dim(&self, stream: Stream) -> usize {
            match stream {
                Stream::AvatarAudio | Stream::HumanAudio => 3,
                Stream::AvatarPose | Stream::HumanPose => 8,
            }
        }
        fn read(&self, stream: Stream, start: usize, n: usize, out: &mut [f32]) -> Result<(), String> {
            let (v, d) = match stream {
                Stream::AvatarAudio => (&self.0.x, 3),
                Stream::AvatarPose => (&self.0.y, 8),
                Stream::HumanAudio => (&self.0.xh, 3),
                Stream::HumanPose => (&self.0.yh, 8),
            };
            let src = v.get(start * d..(start + n) * d).ok_or("rows out of range")?;
            out[..n * d].copy_from_slice(src);
            Ok(())
        }
    }

    #[test]
    fn a_frame_source_trains_exactly_like_arrays_in_memory() {
        let data: Vec<Toy> = (0..3).map(|i| Toy::new(300, i)).collect();
        let mem: Vec<TrainSession<'_>> = data.iter().zip(["a", "b", "c"]).map(|(d, n)| d.session(n)).collect();
        let srcs: Vec<ToySource<'_>> = data.iter().map(ToySource).collect();
        let file: Vec<TrainSession<'_>> = srcs
            .iter()
            .zip(["a", "b", "c"])
            .map(|(s, name)| TrainSession { name, fps: 30.0, streams: SessionData::Source(s), emphasis: &[] })
            .collect();
        for variant in [Variant::Tcn, Variant::Lstm] {
            let run = |s: &[TrainSession<'_>]| {
                let mut m = model(Kind::Dram, variant, 3);
                let sum = train(&mut m, &s[..2], &s[2..], &quick(), false, &mut Quiet).unwrap();
                (m.params().to_vec(), sum.best_val_loss, sum.hold_pose_val_loss)
            };
            assert_eq!(run(&mem), run(&file), "{variant}");
        }
        // A source's non-finite value is found and named.
        let mut bad = Toy::new(300, 9);
        bad.xh[3 * 250 + 1] = f32::NAN;
        let src = ToySource(&bad);
        let s = [mem[0], TrainSession { name: "nan", fps: 30.0, streams: SessionData::Source(&src), emphasis: &[] }];
        let e = train(&mut model(Kind::Dram, Variant::Tcn, 3), &s[..1], &s[1..], &quick(), false, &mut Quiet)
            .unwrap_err()
            .to_string();
        assert!(e.contains("nan") && e.contains("human_audio") && e.contains("frame 250"), "{e}");
    }

    #[test]
    fn chunked_validation_equals_one_pass_over_the_whole_session() {
        let k = dram_kernels::kernels();
        let toy = Toy::new(2 * VAL_CHUNK + 777, 5);
        let s = toy.session("long");
        let src = Src::new(&s);
        for variant in [Variant::Tcn, Variant::Lstm] {
            let mut m = model(Kind::Dram, variant, 4);
            let mut rng = Rng::new(11);
            for v in m.params_mut() {
                *v = (rng.normal() * 0.3) as f32;
            }
            m.set_norm(compute_normalization(&[s], 3, 8).unwrap()).unwrap();
            let (sse, count) = session_sse(k, &m, &src, Loss::default()).unwrap();
            // The whole session in one forward pass.
            let n = src.steps();
            let mut buf = BatchBuf::default();
            buf.fill(std::slice::from_ref(&src), &[Window { session: 0, start: 0, len: n }], n, m.norm()).unwrap();
            let mut out = vec![0.0f32; n * 8];
            m.forward(k, SeqDims::new(1, n), &buf.inputs(), &mut Workspace::new(), &mut out).unwrap();
            let want: f64 = out.iter().zip(&buf.target).map(|(o, t)| (*o as f64 - *t as f64).powi(2)).sum();
            assert_eq!(count, (n * 8) as f64);
            let rel = (sse - want).abs() / want;
            // TCN: exact up to summation order; LSTM: the warm-up rebuilds the state.
            let tol = if variant == Variant::Tcn { 1e-9 } else { 1e-6 };
            assert!(rel <= tol, "{variant}: chunked {sse} vs whole {want} (rel {rel:e})");
            let (hold, hc) = hold_pose_sse(&src, m.norm(), Loss::default()).unwrap();
            let want_hold: f64 = buf.y.iter().zip(&buf.target).map(|(y, t)| (*y as f64 - *t as f64).powi(2)).sum();
            assert_eq!(hc, count);
            assert!((hold - want_hold).abs() <= 1e-9 * want_hold, "hold {hold} vs {want_hold}");
        }
    }

    struct StopAfter(usize, usize);
    impl Progress for StopAfter {
        fn epoch(&mut self, _: &EpochReport) {
            self.1 += 1;
        }
        fn should_stop(&mut self) -> bool {
            self.1 >= self.0
        }
    }

    #[test]
    fn an_interrupted_run_resumes_to_exactly_the_uninterrupted_weights() {
        let data: Vec<Toy> = (0..3).map(|i| Toy::new(200, i + 10)).collect();
        let s: Vec<TrainSession<'_>> = data.iter().zip(["a", "b", "c"]).map(|(d, n)| d.session(n)).collect();
        let dir = std::env::temp_dir().join(format!("dram-train-resume-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for (variant, ema) in [(Variant::Tcn, 0.0), (Variant::Lstm, 0.0), (Variant::Tcn, 0.8)] {
            let ck = dir.join(format!("{variant}-{ema}.ckpt"));
            let cfg = TrainConfig {
                epochs: 5,
                curriculum: true,
                window: 16,
                patience: 1,
                checkpoint: Some(ck.clone()),
                ema,
                ..quick()
            };
            let mut whole = model(Kind::Dram, variant, 5);
            let full = train(
                &mut whole,
                &s[..2],
                &s[2..],
                &TrainConfig { checkpoint: None, ..cfg.clone() },
                false,
                &mut Quiet,
            )
            .unwrap();
            let mut part = model(Kind::Dram, variant, 5);
            let first = train(&mut part, &s[..2], &s[2..], &cfg, false, &mut StopAfter(2, 0)).unwrap();
            assert_eq!(first.stop, StopReason::Interrupted);
            // A fresh process: a new model object, resumed from the file.
            let mut resumed = model(Kind::Dram, variant, 99);
            let rest = train(&mut resumed, &s[..2], &s[2..], &cfg, true, &mut Quiet).unwrap();
            assert_eq!(resumed.params(), whole.params(), "{variant}: resumed weights differ");
            assert_eq!(rest.history, full.history);
            assert_eq!(rest.best_epoch, full.best_epoch);
            // Resuming under other settings is refused, naming the difference.
            let other = TrainConfig { seed: 1, ..cfg.clone() };
            let e = train(&mut model(Kind::Dram, variant, 5), &s[..2], &s[2..], &other, true, &mut Quiet)
                .unwrap_err()
                .to_string();
            assert!(e.contains("seed"), "{e}");
            let other = TrainConfig { ema: if ema > 0.0 { 0.0 } else { 0.5 }, ..cfg.clone() };
            let e = train(&mut model(Kind::Dram, variant, 5), &s[..2], &s[2..], &other, true, &mut Quiet)
                .unwrap_err()
                .to_string();
            assert!(e.contains("ema"), "{e}");
            // Other recordings under the same names and lengths are refused
            // too (the fingerprint held only names and frame counts).
            let others: Vec<Toy> = (0..3).map(|i| Toy::new(200, i + 40)).collect();
            let o: Vec<TrainSession<'_>> = others.iter().zip(["a", "b", "c"]).map(|(d, n)| d.session(n)).collect();
            for (tr, va) in [(&o[..2], &s[2..]), (&s[..2], &o[2..])] {
                let e =
                    train(&mut model(Kind::Dram, variant, 5), tr, va, &cfg, true, &mut Quiet).unwrap_err().to_string();
                assert!(e.contains("other recordings") && e.contains("same names and lengths"), "{e}");
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A run that checkpoints every 3 epochs and is interrupted after 2, or
    /// reaches its time limit after 1, writes those epochs: the resume
    /// trains only the rest (it trained all 5 again) to the weights of the
    /// uninterrupted run.
    #[test]
    fn a_run_stopped_between_checkpoints_saves_the_epochs_since() {
        struct Slow(usize);
        impl Progress for Slow {
            fn epoch(&mut self, _: &EpochReport) {
                self.0 += 1;
                std::thread::sleep(Duration::from_millis(300));
            }
        }
        let data: Vec<Toy> = (0..3).map(|i| Toy::new(200, i + 60)).collect();
        let s: Vec<TrainSession<'_>> = data.iter().zip(["a", "b", "c"]).map(|(d, n)| d.session(n)).collect();
        let dir = std::env::temp_dir().join(format!("dram-train-every-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let ck = dir.join("run.ckpt");
        let cfg = TrainConfig {
            epochs: 5,
            window: 16,
            patience: 10,
            checkpoint: Some(ck.clone()),
            checkpoint_every: 3,
            ..quick()
        };
        let mut whole = model(Kind::Dram, Variant::Tcn, 5);
        train(&mut whole, &s[..2], &s[2..], &TrainConfig { checkpoint: None, ..cfg.clone() }, false, &mut Quiet)
            .unwrap();
        let first = train(&mut model(Kind::Dram, Variant::Tcn, 5), &s[..2], &s[2..], &cfg, false, &mut StopAfter(2, 0))
            .unwrap();
        // A fresh model resumed from the file trains `epochs` epochs to the
        // uninterrupted run's weights.
        let resume = |epochs: usize, what: &str| {
            let mut resumed = model(Kind::Dram, Variant::Tcn, 99);
            let mut count = StopAfter(usize::MAX, 0);
            train(&mut resumed, &s[..2], &s[2..], &cfg, true, &mut count).unwrap();
            assert_eq!(count.1, epochs, "{what}");
            assert_eq!(resumed.params(), whole.params());
        };
        assert_eq!((first.stop, first.epochs), (StopReason::Interrupted, 2));
        resume(3, "the resume trained epochs 2..5");
        // The time limit: reached after the first epoch (its report sleeps).
        std::fs::remove_file(&ck).unwrap();
        let timed = TrainConfig { time_limit: Some(Duration::from_millis(100)), ..cfg.clone() };
        let first =
            train(&mut model(Kind::Dram, Variant::Tcn, 5), &s[..2], &s[2..], &timed, false, &mut Slow(0)).unwrap();
        assert_eq!((first.stop, first.epochs), (StopReason::TimeLimit, 1));
        resume(4, "the resume trained epochs 1..5");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// The weight average by hand: after one step from `p0` to `p1` (the
    /// run without it), the kept weights are `beta p0 + (1 - beta) p1`, and
    /// the run's validation loss is that of the average, not of `p1`.
    #[test]
    fn the_weight_average_is_what_is_validated_and_kept() {
        let data: Vec<Toy> = (0..3).map(|i| Toy::new(200, i + 20)).collect();
        let s: Vec<TrainSession<'_>> = data.iter().zip(["a", "b", "c"]).map(|(d, n)| d.session(n)).collect();
        let one_step = TrainConfig { epochs: 1, steps_per_epoch: 1, ..quick() };
        let p0 = model(Kind::Dram, Variant::Tcn, 4).params().to_vec();
        let mut plain = model(Kind::Dram, Variant::Tcn, 4);
        let sp = train(&mut plain, &s[..2], &s[2..], &one_step, false, &mut Quiet).unwrap();
        let p1 = plain.params().to_vec();
        assert_ne!(p0, p1);
        let beta = 0.75f32;
        let mut avg = model(Kind::Dram, Variant::Tcn, 4);
        let sa =
            train(&mut avg, &s[..2], &s[2..], &TrainConfig { ema: beta as f64, ..one_step.clone() }, false, &mut Quiet)
                .unwrap();
        let want: Vec<f32> = p0.iter().zip(&p1).map(|(&a, &b)| beta * a + (1.0 - beta) * b).collect();
        assert_eq!(avg.params(), &want[..]);
        // Validated: the average's loss, which differs from the last step's.
        let k = dram_kernels::kernels();
        let loss = Loss { penalty: one_step.penalty, dim_weights: None };
        let va: Vec<Src<'_>> = s[2..].iter().map(Src::new).collect();
        let val = |m: &Model| {
            mean_loss(&va.iter().map(|x| session_sse(k, m, x, loss)).collect::<Result<Vec<_>, _>>().unwrap())
        };
        assert_eq!(sa.best_val_loss, val(&avg), "the average's validation loss");
        assert_eq!(sp.best_val_loss, val(&plain));
        assert_ne!(sa.best_val_loss, sp.best_val_loss);
        // Bad betas are refused, naming the setting.
        for bad in [1.0, -0.1, f64::NAN] {
            let e = TrainConfig { ema: bad, ..quick() }.validate().unwrap_err().to_string();
            assert!(e.contains("weight average"), "{e}");
        }
    }

    /// One step of decoupled weight decay is the plain step's update on
    /// weights first shrunk by `lr * wd`; bad decays are refused.
    #[test]
    fn weight_decay_shrinks_the_weights_before_the_adam_update() {
        let data: Vec<Toy> = (0..3).map(|i| Toy::new(200, i + 20)).collect();
        let s: Vec<TrainSession<'_>> = data.iter().zip(["a", "b", "c"]).map(|(d, n)| d.session(n)).collect();
        let one_step = TrainConfig { epochs: 1, steps_per_epoch: 1, ..quick() };
        let after = |cfg: &TrainConfig| {
            let mut m = model(Kind::Dram, Variant::Tcn, 4);
            train(&mut m, &s[..2], &s[2..], cfg, false, &mut Quiet).unwrap();
            m.params().to_vec()
        };
        let wd = 20.0;
        let (plain, decayed) = (after(&one_step), after(&TrainConfig { weight_decay: wd, ..one_step.clone() }));
        let p0 = model(Kind::Dram, Variant::Tcn, 4).params().to_vec();
        let keep = (1.0 - one_step.lr * wd) as f32;
        assert!(keep < 0.95);
        let mut moved = 0;
        for ((&a, &b), &c) in p0.iter().zip(&plain).zip(&decayed) {
            let want = a * keep - (a - b);
            assert!((c - want).abs() <= 1e-6 + 1e-5 * want.abs(), "{c} against {want} (p0 {a}, plain {b})");
            moved += (c != b) as usize;
        }
        assert!(moved > p0.len() / 2, "{moved} of {} weights decayed", p0.len());
        for bad in [-0.1, f64::NAN, f64::INFINITY, 1.0 / one_step.lr] {
            let e = TrainConfig { weight_decay: bad, ..one_step.clone() }.validate().unwrap_err().to_string();
            assert!(e.contains("weight decay"), "{e}");
        }
    }

    /// Dropout: the same bits at any thread count, another run than
    /// without it, validation undropped (the kept epoch's validation loss is
    /// the undropped loss of the kept weights), for both variants; bad
    /// rates, and an LSTM of one layer (nothing between layers to drop), are
    /// refused, naming dropout.
    #[test]
    fn dropout_is_deterministic_changes_the_run_and_leaves_validation_undropped() {
        let data: Vec<Toy> = (0..3).map(|i| Toy::new(150, i + 30)).collect();
        let s: Vec<TrainSession<'_>> = data.iter().zip(["a", "b", "c"]).map(|(d, n)| d.session(n)).collect();
        // The tiny preset's LSTM has one layer: two, to drop between them.
        let lstm_of = |layers: usize| {
            let c = model(Kind::Dram, Variant::Lstm, 3).config().clone();
            Model::init(ModelConfig { size: NetSize::Lstm(LstmSize { hidden: 4, layers }), ..c }, 3).unwrap()
        };
        let run = |variant: Variant, dropout: f64, threads: usize| {
            let mut m = if variant == Variant::Lstm { lstm_of(2) } else { model(Kind::Dram, variant, 3) };
            let sum = train(&mut m, &s[..2], &s[2..], &TrainConfig { dropout, threads, ..quick() }, false, &mut Quiet)
                .unwrap();
            (m, sum)
        };
        let lstm = run(Variant::Lstm, 0.2, 1).0;
        assert_eq!(lstm.params(), run(Variant::Lstm, 0.2, 2).0.params());
        assert_ne!(lstm.params(), run(Variant::Lstm, 0.0, 1).0.params());
        let (a, sum) = run(Variant::Tcn, 0.2, 1);
        assert_eq!(
            a.params(),
            run(Variant::Tcn, 0.2, 2).0.params(),
            "dropout masks depend on the seed, epoch, step and shard only"
        );
        assert_ne!(a.params(), run(Variant::Tcn, 0.0, 1).0.params());
        let loss = Loss { penalty: quick().penalty, dim_weights: None };
        let va: Vec<Src<'_>> = s[2..].iter().map(Src::new).collect();
        let k = dram_kernels::kernels();
        let undropped =
            mean_loss(&va.iter().map(|x| session_sse(k, &a, x, loss)).collect::<Result<Vec<_>, _>>().unwrap());
        assert!(
            (undropped - sum.best_val_loss).abs() <= 1e-9 * undropped.abs(),
            "kept weights validate at {undropped}, the summary says {}",
            sum.best_val_loss
        );
        for bad in [-0.1, 1.0, f64::NAN] {
            let e = TrainConfig { dropout: bad, ..quick() }.validate().unwrap_err().to_string();
            assert!(e.contains("dropout must be in [0, 1)"), "{e}");
        }
        let mut one = lstm_of(1);
        let e = train(&mut one, &s[..2], &s[2..], &TrainConfig { dropout: 0.1, ..quick() }, false, &mut Quiet)
            .unwrap_err()
            .to_string();
        assert!(e.contains("dropout acts between LSTM layers") && e.contains("this model has 1"), "{e}");
    }

    #[test]
    fn input_noise_is_deterministic_and_changes_the_run() {
        let data: Vec<Toy> = (0..3).map(|i| Toy::new(150, i)).collect();
        let s: Vec<TrainSession<'_>> = data.iter().zip(["a", "b", "c"]).map(|(d, n)| d.session(n)).collect();
        let run = |noise: f64, threads: usize| {
            let mut m = model(Kind::Dram, Variant::Tcn, 3);
            train(&mut m, &s[..2], &s[2..], &TrainConfig { input_noise: noise, threads, ..quick() }, false, &mut Quiet)
                .unwrap();
            m.params().to_vec()
        };
        let a = run(0.3, 1);
        assert_eq!(a, run(0.3, 2), "noise draws depend on the seed, epoch, step and shard only");
        assert_ne!(a, run(0.0, 1));
        let mut m = model(Kind::Dram, Variant::Tcn, 3);
        assert!(
            train(&mut m, &s[..2], &s[2..], &TrainConfig { input_noise: -1.0, ..quick() }, false, &mut Quiet).is_err()
        );
    }

    /// The per-window offset on the recorded previous poses is deterministic
    /// for any thread count, changes a run (on top of the noise too), enters
    /// the resume fingerprint only when set, and a bad one is refused.
    #[test]
    fn input_offset_is_deterministic_and_changes_the_run() {
        let data: Vec<Toy> = (0..3).map(|i| Toy::new(150, i)).collect();
        let s: Vec<TrainSession<'_>> = data.iter().zip(["a", "b", "c"]).map(|(d, n)| d.session(n)).collect();
        let cfg = |noise: f64, offset: f64, threads: usize| TrainConfig {
            input_noise: noise,
            input_offset: offset,
            threads,
            ..quick()
        };
        let run = |c: TrainConfig| {
            let mut m = model(Kind::Dram, Variant::Tcn, 3);
            train(&mut m, &s[..2], &s[2..], &c, false, &mut Quiet).unwrap();
            m.params().to_vec()
        };
        let a = run(cfg(0.0, 0.4, 1));
        assert_eq!(a, run(cfg(0.0, 0.4, 2)), "offset draws depend on the seed, epoch, step and shard only");
        assert_ne!(a, run(cfg(0.0, 0.0, 1)));
        assert_ne!(run(cfg(0.3, 0.4, 1)), run(cfg(0.3, 0.0, 1)));
        let m0 = model(Kind::Dram, Variant::Tcn, 3);
        let fp = |c: &TrainConfig| fingerprint(&m0, c, &s[..2], &s[2..]).unwrap();
        assert!(!fp(&cfg(0.0, 0.0, 1)).contains("input_offset"), "no offset: the fingerprint of earlier checkpoints");
        assert_ne!(fp(&cfg(0.0, 0.4, 1)), fp(&cfg(0.0, 0.0, 1)));
        for bad in [-0.1, f64::NAN, f64::INFINITY] {
            let e = cfg(0.0, bad, 1).validate().unwrap_err().to_string();
            assert!(e.contains("input offset"), "{e}");
        }
    }

    /// The shift of `zm` as `f_d` reads it: deterministic over thread counts,
    /// it changes a DRAM run and DRAM w/o attention's, leaves the kinds
    /// without a monadic forecast bit-identical (ignored, as documented), is
    /// in the checkpoint fingerprint only when set, and a bad value is
    /// refused by name.
    #[test]
    fn zm_offset_is_deterministic_and_changes_the_dyadic_kinds_only() {
        let data: Vec<Toy> = (0..3).map(|i| Toy::new(150, i)).collect();
        let s: Vec<TrainSession<'_>> = data.iter().zip(["a", "b", "c"]).map(|(d, n)| d.session(n)).collect();
        let cfg = |zm: f64, threads: usize| TrainConfig { zm_offset: zm, threads, ..quick() };
        let run = |kind: Kind, c: TrainConfig| {
            let mut m = model(kind, Variant::Tcn, 3);
            train(&mut m, &s[..2], &s[2..], &c, false, &mut Quiet).unwrap();
            m.params().to_vec()
        };
        for kind in [Kind::Dram, Kind::DramNoAttention] {
            let a = run(kind, cfg(0.5, 1));
            assert_eq!(a, run(kind, cfg(0.5, 2)), "{kind}: shift draws depend on the seed, epoch, step and shard only");
            assert_ne!(a, run(kind, cfg(0.0, 1)), "{kind}");
        }
        assert_eq!(run(Kind::HumanMonadic, cfg(0.5, 1)), run(Kind::HumanMonadic, cfg(0.0, 1)));
        let m0 = model(Kind::Dram, Variant::Tcn, 3);
        let fp = |c: &TrainConfig| fingerprint(&m0, c, &s[..2], &s[2..]).unwrap();
        assert!(!fp(&cfg(0.0, 1)).contains("zm_offset"), "no shift: the fingerprint of earlier checkpoints");
        assert_ne!(fp(&cfg(0.5, 1)), fp(&cfg(0.0, 1)));
        for bad in [-0.1, f64::NAN, f64::INFINITY] {
            let e = cfg(bad, 1).validate().unwrap_err().to_string();
            assert!(e.contains("zm offset"), "{e}");
        }
    }

    /// The pseudo-Huber penalty changes the run (and its validation loss is
    /// that penalty's: below the MSE of the same forecasts), is deterministic,
    /// refuses a bad scale by name and is part of the checkpoint fingerprint.
    #[test]
    fn penalty_changes_the_run_and_validation() {
        let data: Vec<Toy> = (0..3).map(|i| Toy::new(150, i)).collect();
        let s: Vec<TrainSession<'_>> = data.iter().zip(["a", "b", "c"]).map(|(d, n)| d.session(n)).collect();
        let ph = Penalty::PseudoHuber { scale: 0.1 };
        let run = |penalty: Penalty, threads: usize| {
            let mut m = model(Kind::Dram, Variant::Tcn, 3);
            let sum = train(&mut m, &s[..2], &s[2..], &TrainConfig { penalty, threads, ..quick() }, false, &mut Quiet)
                .unwrap();
            (m, sum)
        };
        let (a, sa) = run(ph, 1);
        let (b, _) = run(ph, 2);
        assert_eq!(a.params(), b.params(), "thread count does not matter");
        let (l2, _) = run(Penalty::L2, 1);
        assert_ne!(a.params(), l2.params());
        // The summary's validation loss is the penalty's mean, which is below
        // the MSE of the same model (rho(r) <= r^2).
        let k = dram_kernels::kernels();
        let val = Src::new(&s[2]);
        let (pen, pc) = session_sse(k, &a, &val, Loss::new(ph)).unwrap();
        let (mse, mc) = session_sse(k, &a, &val, Loss::default()).unwrap();
        assert_eq!(pc, mc);
        assert!((sa.best_val_loss - pen / pc).abs() <= 1e-12 * pen / pc, "{} vs {}", sa.best_val_loss, pen / pc);
        assert!(pen < mse, "{pen} vs {mse}");
        let mut m = model(Kind::Dram, Variant::Tcn, 3);
        let bad = TrainConfig { penalty: Penalty::PseudoHuber { scale: 0.0 }, ..quick() };
        let e = train(&mut m, &s[..2], &s[2..], &bad, false, &mut Quiet).unwrap_err().to_string();
        assert!(e.contains("pseudo-Huber scale"), "{e}");
        let fp = |penalty: Penalty| fingerprint(&m, &TrainConfig { penalty, ..quick() }, &s[..2], &s[2..]).unwrap();
        assert_ne!(fp(ph), fp(Penalty::L2));
        assert!(!fp(Penalty::L2).contains("penalty"), "an L2 run keeps the fingerprint of earlier checkpoints");
    }

    /// Joint weights: resolved by name and scaled to mean 1, change the run,
    /// enter validation and the fingerprint, and bad ones are refused by name.
    #[test]
    fn joint_weights_are_resolved_checked_and_used() {
        let data: Vec<Toy> = (0..3).map(|i| Toy::new(150, i)).collect();
        let s: Vec<TrainSession<'_>> = data.iter().zip(["a", "b", "c"]).map(|(d, n)| d.session(n)).collect();
        let m0 = model(Kind::Dram, Variant::Tcn, 3);
        let jw = |v: &[(&str, f64)]| TrainConfig {
            joint_weights: v.iter().map(|(j, w)| (j.to_string(), *w)).collect(),
            ..quick()
        };
        // Joints "a", "b": a=3 -> per joint (3, 1), mean 2 -> (1.5, 0.5) on each of the 4 components.
        let v = dim_weights(&m0, &jw(&[("a", 3.0)])).unwrap().unwrap();
        assert_eq!(v, [1.5, 1.5, 1.5, 1.5, 0.5, 0.5, 0.5, 0.5]);
        assert_eq!(dim_weights(&m0, &quick()).unwrap(), None);
        for (bad, what) in [
            (jw(&[("head", 2.0)]), "no such joint; its joints: a, b"),
            (jw(&[("a", 2.0), ("a", 1.0)]), "given twice"),
            (jw(&[("b", -1.0)]), "finite number >= 0"),
            (jw(&[("a", 0.0), ("b", 0.0)]), "all 0"),
        ] {
            let mut m = m0.clone();
            let e = train(&mut m, &s[..2], &s[2..], &bad, false, &mut Quiet).unwrap_err().to_string();
            assert!(e.contains(what), "{e}");
        }
        let run = |cfg: &TrainConfig| {
            let mut m = m0.clone();
            let sum = train(&mut m, &s[..2], &s[2..], cfg, false, &mut Quiet).unwrap();
            (m, sum)
        };
        let (plain, _) = run(&quick());
        let (weighted, sw) = run(&jw(&[("a", 3.0)]));
        assert_ne!(plain.params(), weighted.params());
        // Equal weights scale to 1: the run is the unweighted one, bit for bit.
        assert_eq!(run(&jw(&[("a", 2.0), ("b", 2.0)])).0.params(), plain.params());
        let k = dram_kernels::kernels();
        let val = Src::new(&s[2]);
        let (l, c) = session_sse(k, &weighted, &val, Loss { penalty: Penalty::L2, dim_weights: Some(&v) }).unwrap();
        assert!((sw.best_val_loss - l / c).abs() <= 1e-12 * l / c, "{} vs {}", sw.best_val_loss, l / c);
        assert_ne!(
            fingerprint(&m0, &jw(&[("a", 3.0)]), &s[..2], &s[2..]).unwrap(),
            fingerprint(&m0, &quick(), &s[..2], &s[2..]).unwrap()
        );
    }

    /// Delta-free joints: resolved by name to their four dimensions, change
    /// a penalised DRAM run (and not a kind without `delta`), enter the
    /// fingerprint, and bad names or settings are refused by name.
    #[test]
    fn delta_free_joints_are_resolved_checked_and_used() {
        let data: Vec<Toy> = (0..3).map(|i| Toy::new(150, i)).collect();
        let s: Vec<TrainSession<'_>> = data.iter().zip(["a", "b", "c"]).map(|(d, n)| d.session(n)).collect();
        let m0 = model(Kind::Dram, Variant::Tcn, 3);
        let free = |j: &[&str], w: f64| TrainConfig {
            delta_free_joints: j.iter().map(|x| x.to_string()).collect(),
            delta_weight: w,
            ..quick()
        };
        assert_eq!(delta_shares(&m0, &free(&["b"], 0.5)).unwrap(), [1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(
            delta_shares(&m0, &free(&[" a = 0.25", "b"], 0.5)).unwrap(),
            [0.25, 0.25, 0.25, 0.25, 0.0, 0.0, 0.0, 0.0]
        );
        assert_eq!(delta_shares(&m0, &free(&["b=1"], 0.5)).unwrap(), [1.0; 8]);
        assert!(delta_shares(&m0, &free(&[], 0.5)).unwrap().is_empty());
        for (bad, what) in [
            (free(&["head"], 0.5), "delta-free joint \"head\": the model has no such joint; its joints: a, b"),
            (free(&["head=0.5"], 0.5), "delta-free joint \"head\": the model has no such joint"),
            (free(&["a", "a=0.5"], 0.5), "given twice"),
            (free(&["a", "b=0"], 0.5), "every joint is delta-free"),
            (free(&["a"], 0.0), "need a delta penalty to be free of"),
            (
                free(&["a=1.5"], 0.5),
                "delta-free joint \"a=1.5\": the share of the penalty \"1.5\" is not a number in [0, 1]",
            ),
            (free(&["a=-0.2"], 0.5), "the share of the penalty \"-0.2\" is not a number in [0, 1]"),
            (free(&["a=NaN"], 0.5), "\"NaN\" is not a number in [0, 1]"),
            (free(&["a=x"], 0.5), "\"x\" is not a number in [0, 1]"),
        ] {
            let mut m = m0.clone();
            let e = train(&mut m, &s[..2], &s[2..], &bad, false, &mut Quiet).unwrap_err().to_string();
            assert!(e.contains(what), "{e}");
        }
        let run = |kind: Kind, cfg: &TrainConfig| {
            let mut m = model(kind, Variant::Tcn, 3);
            train(&mut m, &s[..2], &s[2..], cfg, false, &mut Quiet).unwrap();
            m.params().to_vec()
        };
        let full = run(Kind::Dram, &free(&[], 0.5));
        assert_ne!(run(Kind::Dram, &free(&["a"], 0.5)), full);
        // A share between 0 and 1 is neither; share 1 is no entry.
        let part = run(Kind::Dram, &free(&["a=0.3"], 0.5));
        assert_ne!(part, full);
        assert_ne!(part, run(Kind::Dram, &free(&["a"], 0.5)));
        assert_eq!(run(Kind::Dram, &free(&["a=1"], 0.5)), full);
        assert_eq!(
            fingerprint(&m0, &free(&["a=0.30"], 0.5), &s[..2], &s[2..]).unwrap(),
            fingerprint(&m0, &free(&["a=0.3"], 0.5), &s[..2], &s[2..]).unwrap()
        );
        assert_eq!(
            fingerprint(&m0, &free(&["a=0"], 0.5), &s[..2], &s[2..]).unwrap(),
            fingerprint(&m0, &free(&["a"], 0.5), &s[..2], &s[2..]).unwrap()
        );
        // A kind without `delta` trains as without the names (and needs no penalty).
        let monadic = run(Kind::AvatarMonadic, &quick());
        assert_eq!(run(Kind::AvatarMonadic, &free(&["a"], 0.0)), monadic);
        assert_ne!(
            fingerprint(&m0, &free(&["a"], 0.5), &s[..2], &s[2..]).unwrap(),
            fingerprint(&m0, &free(&[], 0.5), &s[..2], &s[2..]).unwrap()
        );
    }

    /// The loss terms on DRAM's intermediate outputs change a DRAM run, leave
    /// a kind without them unchanged, and refuse negative weights by name.
    #[test]
    fn extra_loss_terms_change_dram_only() {
        let data: Vec<Toy> = (0..3).map(|i| Toy::new(150, i)).collect();
        let s: Vec<TrainSession<'_>> = data.iter().zip(["a", "b", "c"]).map(|(d, n)| d.session(n)).collect();
        let run = |kind: Kind, cfg: TrainConfig| {
            let mut m = model(kind, Variant::Tcn, 3);
            train(&mut m, &s[..2], &s[2..], &cfg, false, &mut Quiet).unwrap();
            m.params().to_vec()
        };
        let terms = [
            TrainConfig { monadic_weight: 0.5, ..quick() },
            TrainConfig { delta_weight: 0.5, ..quick() },
            TrainConfig { dyadic_weight: 0.5, ..quick() },
        ];
        let (plain, plain_monadic) = (run(Kind::Dram, quick()), run(Kind::AvatarMonadic, quick()));
        for (i, cfg) in terms.iter().enumerate() {
            assert_ne!(run(Kind::Dram, cfg.clone()), plain, "term {i} changes a DRAM run");
            assert_eq!(run(Kind::AvatarMonadic, cfg.clone()), plain_monadic, "term {i} is ignored without f_d");
        }
        for (cfg, name) in [
            (TrainConfig { monadic_weight: -1.0, ..quick() }, "monadic weight"),
            (TrainConfig { delta_weight: f64::NAN, ..quick() }, "delta weight"),
            (TrainConfig { dyadic_weight: -0.5, ..quick() }, "dyadic weight"),
            // Without emphasis ranges there are no reactions to leave out.
            (TrainConfig { delta_weight: 0.5, delta_outside_reactions: true, ..quick() }, "annotated reactions"),
        ] {
            let mut m = model(Kind::Dram, Variant::Tcn, 3);
            let e = train(&mut m, &s[..2], &s[2..], &cfg, false, &mut Quiet).unwrap_err().to_string();
            assert!(e.contains(name), "{e}");
        }
    }

    /// Emphasis ranges weigh in training (weight 1 changes nothing), leave
    /// validation unweighted, enter the resume fingerprint with their
    /// weights, and bad ranges or weights are refused by name.
    #[test]
    fn emphasis_weighs_training_frames_only() {
        let data: Vec<Toy> = (0..3).map(|i| Toy::new(150, i)).collect();
        let ranges = |w: [f64; 2]| [Emphasis::new(10..40, w[0]), Emphasis::new(90..120, w[1])];
        let plain_s: Vec<TrainSession<'_>> = data.iter().zip(["a", "b", "c"]).map(|(d, n)| d.session(n)).collect();
        let (ones, fours, mixed) = (ranges([1.0, 1.0]), ranges([4.0, 4.0]), ranges([4.0, 2.0]));
        let with = |r: &'static [Emphasis]| {
            let mut x = plain_s.clone();
            (x[0].emphasis, x[1].emphasis) = (r, &r[1..]);
            x
        };
        let leak = |r: [Emphasis; 2]| -> &'static [Emphasis] { Vec::leak(r.to_vec()) };
        let (ones, fours, mixed) = (with(leak(ones)), with(leak(fours)), with(leak(mixed)));
        let run = |sess: &[TrainSession<'_>], cfg: TrainConfig| {
            let mut m = model(Kind::Dram, Variant::Tcn, 3);
            let sum = train(&mut m, &sess[..2], &sess[2..], &cfg, false, &mut Quiet).unwrap();
            (m, sum)
        };
        let heavy = TrainConfig { delta_weight: 0.2, ..quick() };
        let plain = run(&plain_s, heavy.clone()).0;
        // Weight 1 is the plain loss, bit for bit.
        assert_eq!(run(&ones, heavy.clone()).0.params(), plain.params());
        let (weighted, sw) = run(&fours, heavy.clone());
        assert_ne!(weighted.params(), plain.params());
        assert_ne!(run(&mixed, heavy.clone()).0.params(), weighted.params());
        // Leaving the ranges out of the delta penalty changes a run, also
        // with ranges of weight 1, and the resume fingerprint.
        let outside = TrainConfig { delta_outside_reactions: true, ..heavy.clone() };
        assert_ne!(run(&ones, outside.clone()).0.params(), plain.params());
        assert_ne!(run(&fours, outside.clone()).0.params(), weighted.params());
        let m0 = model(Kind::Dram, Variant::Tcn, 3);
        assert_ne!(
            fingerprint(&m0, &outside, &fours[..2], &fours[2..]).unwrap(),
            fingerprint(&m0, &heavy, &fours[..2], &fours[2..]).unwrap()
        );
        // Validation is the plain loss of the kept weights (emphasis on
        // the validation session is ignored).
        let val_e = TrainSession { emphasis: fours[0].emphasis, ..plain_s[2] };
        let (weighted_v, sv) = run(&[fours[0], fours[1], val_e], heavy.clone());
        assert_eq!(weighted_v.params(), weighted.params());
        assert_eq!(sv.best_val_loss, sw.best_val_loss);
        let k = dram_kernels::kernels();
        let (l, c) = session_sse(k, &weighted, &Src::new(&plain_s[2]), Loss::new(Penalty::L2)).unwrap();
        assert!((sw.best_val_loss - l / c).abs() <= 1e-12 * l / c, "{} vs {}", sw.best_val_loss, l / c);
        let m0 = model(Kind::Dram, Variant::Tcn, 3);
        let fp = |x: &[TrainSession<'_>]| fingerprint(&m0, &heavy, &x[..2], &x[2..]).unwrap();
        let all = [fp(&plain_s), fp(&ones), fp(&fours), fp(&mixed), fp(&with(leak(ranges([2.0, 4.0]))))];
        for i in 0..all.len() {
            for j in 0..i {
                assert_ne!(all[i], all[j], "fingerprints {i} and {j}");
            }
        }
        // The same weights and counts at other frames: another run.
        let mut moved = fours.clone();
        let shifted: Vec<Emphasis> =
            fours[0].emphasis.iter().map(|e| Emphasis::new(e.frames.start + 1..e.frames.end + 1, e.weight)).collect();
        moved[0].emphasis = Vec::leak(shifted);
        assert_ne!(fp(&moved), all[2]);
        // One weight: its value and the ranges per session, as checkpoints
        // made before ranges had weights (those also need the frames now).
        assert!(
            all[2].contains("\"emphasis_weight\":\"4.0\"") && all[2].contains("\"emphasis_ranges\":[2,1]"),
            "{}",
            all[2]
        );
        for bad in [0.0, -2.0, f64::INFINITY, f64::NAN] {
            let b = with(leak([Emphasis::new(10..40, 3.0), Emphasis::new(90..120, bad)]));
            let mut m = m0.clone();
            let e = train(&mut m, &b[..2], &b[2..], &heavy, false, &mut Quiet).unwrap_err().to_string();
            assert!(e.contains("training session a") && e.contains("90..120") && e.contains("positive"), "{e}");
        }
        // A bad range is found behind a good one.
        let bad_ranges = [[0..5, 140..151], [0..5, 20..20]];
        for r in bad_ranges {
            let mut b = fours.clone();
            b[1].emphasis = leak(r.map(|r| Emphasis::new(r, 4.0)));
            let mut m = m0.clone();
            let e = train(&mut m, &b[..2], &b[2..], &heavy, false, &mut Quiet).unwrap_err().to_string();
            assert!(
                e.contains("training session b") && e.contains("emphasis range") && e.contains("150 frames"),
                "{e}"
            );
        }
    }

    #[test]
    fn curriculum_stages_double_up_to_the_window() {
        let c = TrainConfig { curriculum: true, window: 20, ..TrainConfig::default() };
        assert_eq!(c.stages(), vec![2, 4, 8, 16, 20]);
        assert_eq!(TrainConfig { window: 20, ..TrainConfig::default() }.stages(), vec![20]);
    }

    #[test]
    fn bad_data_and_settings_are_named() {
        let d = Toy::new(50, 1);
        let s = [d.session("only")];
        let mut m = model(Kind::AvatarMonadic, Variant::Tcn, 1);
        let e = train(&mut m, &s, &[], &quick(), false, &mut Quiet).unwrap_err().to_string();
        assert!(e.contains("validation"), "{e}");
        let mut wrong_fps = s[0];
        wrong_fps.fps = 90.0;
        let e = train(&mut m, &s, &[wrong_fps], &quick(), false, &mut Quiet).unwrap_err().to_string();
        assert!(e.contains("90 fps") && e.contains("only"), "{e}");
        let e = train(&mut m, &s, &s, &TrainConfig { lr: -1.0, ..quick() }, false, &mut Quiet).unwrap_err().to_string();
        assert!(e.contains("lr"), "{e}");
        // More shards than a step has streams of draws (shard 4096 of step 0
        // drew shard 0 of step 1's); 4096 itself is fine.
        assert!(TrainConfig { shards: 4096, ..quick() }.validate().is_ok());
        let e = TrainConfig { shards: 4097, ..quick() }.validate().unwrap_err().to_string();
        assert!(e.contains("shards must be <= 4096"), "{e}");
        let mut nan = Toy::new(50, 2);
        nan.xh[17] = f32::NAN;
        let e = train(&mut m, &[nan.session("bad")], &s, &quick(), false, &mut Quiet).unwrap_err().to_string();
        assert!(e.contains("bad") && e.contains("human_audio") && e.contains("17"), "{e}");
    }

    #[test]
    fn a_diverging_run_stops_with_a_clear_message() {
        let data: Vec<Toy> = (0..2).map(|i| Toy::new(100, i)).collect();
        let s: Vec<TrainSession<'_>> = data.iter().zip(["a", "b"]).map(|(d, n)| d.session(n)).collect();
        let mut m = model(Kind::AvatarMonadic, Variant::Lstm, 1);
        let cfg = TrainConfig { lr: 1e30, clip: 0.0, ..quick() };
        match train(&mut m, &s[..1], &s[1..], &cfg, false, &mut Quiet) {
            Err(TrainError::NonFinite { .. }) => {}
            other => panic!("expected a non-finite stop, got {other:?}"),
        }
    }

    /// Free-running validation: every clip is seeded afresh from the
    /// recording and scored on its free frames only; the reference holds the
    /// last seed pose. Checked against forecasting each clip on its own.
    #[test]
    fn free_running_validation_reseeds_every_clip() {
        let k = dram_kernels::kernels();
        for variant in [Variant::Tcn, Variant::Lstm] {
            let mut m = model(Kind::Dram, variant, 4);
            let mut rng = Rng::new(12);
            for v in m.params_mut() {
                *v = (rng.normal() * 0.3) as f32;
            }
            let run = FreeRun::of(&m, &TrainConfig { val_free_run: 2.0, ..quick() }).unwrap();
            assert_eq!(run.free, 60, "2 s at 30 fps");
            assert_eq!(
                run.seed,
                m.config().history().unwrap_or(LSTM_WARMUP) + if variant == Variant::Tcn { 0 } else { 1 }
            );
            let len = run.seed + run.free;
            // Two whole clips, a short third one, and a tail of seed frames only (not scored).
            for tail in [run.seed + 7, run.seed] {
                let toy = Toy::new(2 * len + tail, 6);
                let s = toy.session("clips");
                m.set_norm(compute_normalization(&[s], 3, 8).unwrap()).unwrap();
                let src = Src::new(&s);
                let (sum, count) = session_free_run(k, Some(&m), m.norm(), &src, Loss::default(), run).unwrap();
                let (hold, hc) = session_free_run(k, None, m.norm(), &src, Loss::default(), run).unwrap();
                let (mut want, mut want_hold, mut want_count) = (0.0f64, 0.0f64, 0usize);
                let stats = &m.norm().avatar_pose;
                let z = |v: f32, i: usize| ((v - stats.mean()[i]) / stats.std()[i]) as f64;
                for c0 in [0, len, 2 * len] {
                    let n = len.min(toy.frames - c0);
                    if n <= run.seed {
                        continue;
                    }
                    let cut = |v: &[f32], d: usize| v[c0 * d..(c0 + n) * d].to_vec();
                    let (x, y, xh, yh) = (cut(&toy.x, 3), cut(&toy.y, 8), cut(&toy.xh, 3), cut(&toy.yh, 8));
                    let clip = SessionStreams {
                        frames: n,
                        avatar_audio: &x,
                        avatar_pose: &y,
                        human_audio: &xh,
                        human_pose: &yh,
                    };
                    let f = m
                        .forecast_with(k, &clip, ForecastMode::Autoregressive { seed_frames: run.seed }, true)
                        .unwrap();
                    for t in run.seed..n {
                        for i in 0..8 {
                            let r = z(y[t * 8 + i], i);
                            want += (z(f.pose[t * 8 + i], i) - r).powi(2);
                            want_hold += (z(y[(run.seed - 1) * 8 + i], i) - r).powi(2);
                        }
                    }
                    want_count += (n - run.seed) * 8;
                }
                assert_eq!(count, want_count as f64, "{variant} tail {tail}");
                assert_eq!(hc, count);
                assert!((sum - want).abs() <= 1e-6 * want, "{variant}: free run {sum} vs clip by clip {want}");
                assert!((hold - want_hold).abs() <= 1e-6 * want_hold, "{variant}: hold {hold} vs {want_hold}");
                assert!(sum > 0.0 && hold > 0.0);
            }
        }
    }

    /// A run validated by free running keeps the epoch of the best free-run
    /// loss (its summary's loss is that of the returned parameters), differs
    /// from a teacher-forced run, is deterministic, and marks its
    /// checkpoints; bad settings are refused.
    #[test]
    fn free_running_validation_selects_the_kept_parameters() {
        let k = dram_kernels::kernels();
        let data: Vec<Toy> = (0..3).map(|i| Toy::new(400, i)).collect();
        let s: Vec<TrainSession<'_>> = data.iter().zip(["a", "b", "c"]).map(|(d, n)| d.session(n)).collect();
        let cfg = TrainConfig { val_free_run: 1.0, epochs: 5, ..quick() };
        let run = |cfg: &TrainConfig, threads: usize| {
            let mut m = model(Kind::Dram, Variant::Tcn, 3);
            let sum =
                train(&mut m, &s[..2], &s[2..], &TrainConfig { threads, ..cfg.clone() }, false, &mut Quiet).unwrap();
            (m, sum)
        };
        let (m, sum) = run(&cfg, 1);
        let fr = FreeRun::of(&m, &cfg).unwrap();
        let (l, c) = session_free_run(k, Some(&m), m.norm(), &Src::new(&s[2]), Loss::default(), fr).unwrap();
        assert_eq!(sum.best_val_loss, l / c, "the kept parameters are those of the best free-run loss");
        assert_eq!(sum.history[sum.best_epoch].1, sum.best_val_loss);
        let (h, hc) = session_free_run(k, None, m.norm(), &Src::new(&s[2]), Loss::default(), fr).unwrap();
        assert_eq!(sum.hold_pose_val_loss, h / hc);
        let (m2, sum2) = run(&cfg, 2);
        assert_eq!(m.params(), m2.params(), "deterministic with any thread count");
        assert_eq!(sum.history, sum2.history);
        let (_, teacher) = run(&quick(), 1);
        assert_ne!(
            sum.history.iter().map(|x| x.1).collect::<Vec<_>>(),
            teacher.history.iter().map(|x| x.1).collect::<Vec<_>>()
        );
        assert_ne!(sum.hold_pose_val_loss, teacher.hold_pose_val_loss);
        let fp = |c: &TrainConfig| fingerprint(&m, c, &s[..2], &s[2..]).unwrap();
        assert!(fp(&cfg).contains("val_free_run") && !fp(&quick()).contains("val_free_run"));
        for bad in [-1.0, f64::NAN, 1e9] {
            let mut m = model(Kind::Dram, Variant::Tcn, 3);
            let e = train(&mut m, &s[..2], &s[2..], &TrainConfig { val_free_run: bad, ..quick() }, false, &mut Quiet)
                .unwrap_err()
                .to_string();
            assert!(e.contains("free-running validation"), "{e}");
        }
        // Validation sessions no longer than the seed hold no clip: refused
        // by name instead of a validation loss of 0 at every epoch.
        let short = Toy::new(fr.seed, 7);
        let e = {
            let v = [short.session("short")];
            let mut m = model(Kind::Dram, Variant::Tcn, 3);
            train(&mut m, &s[..2], &v, &cfg, false, &mut Quiet).unwrap_err().to_string()
        };
        assert!(e.contains(&format!("at least {} frames (the longest, short, has {})", fr.seed + 1, fr.seed)), "{e}");
    }

    /// A step's gradient is that of the whole batch's mean, whatever the
    /// shards: 5 windows of 10, 6, 10, 3 and 8 steps in 1, 2 (3 + 2), 3
    /// (2 + 2 + 1) and 4 shards (2 + 2 + 1 + none) give the loss and
    /// gradient of one `loss_and_grad` over all of them (teacher-forced and
    /// in a rollout, with emphasis and the extra terms of DRAM); with a clip
    /// below its norm, that gradient scaled to the clip, the norm by hand.
    #[test]
    fn shards_sum_to_the_whole_batch_gradient_and_clip_its_norm() {
        let k = dram_kernels::kernels();
        let data = Toy::new(60, 5);
        let emph = [Emphasis::new(10..20, 3.0), Emphasis::new(40..45, 2.0)];
        let ts = [TrainSession { emphasis: &emph, ..data.session("a") }];
        let tr: Vec<Src<'_>> = ts.iter().map(Src::new).collect();
        let mut m = model(Kind::Dram, Variant::Tcn, 3);
        m.set_norm(compute_normalization(&ts, 3, 8).unwrap()).unwrap();
        let w = 10;
        let windows: Vec<Window> = [(2, 10), (9, 6), (30, 10), (50, 3), (38, 8)]
            .map(|(start, len)| Window { session: 0, start, len })
            .to_vec();
        let opts = LossOpts { monadic_weight: 0.4, dyadic_weight: 0.3, delta_weight: 0.5, ..LossOpts::default() };
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let n = m.params().len();
        for stage in [Stage::Teacher, Stage::Rollout(3)] {
            let mut buf = BatchBuf::default();
            buf.fill(&tr, &windows, w, m.norm()).unwrap();
            buf.emphasize(&tr, &windows, w);
            let mut want = vec![0.0f32; n];
            let mut ob = ObjBuf::default();
            let (want_loss, _) =
                loss_and_grad(k, &m, stage, opts, &buf, &windows, w, &mut Rng::new(1), &mut ob, &mut want).unwrap();
            let want_norm = want.iter().map(|&v| (v as f64).powi(2)).sum::<f64>().sqrt();
            assert!(want_norm > 0.0);
            for shards in [1usize, 2, 3, 4] {
                for clip in [0.0, 0.25 * want_norm] {
                    let cfg = TrainConfig { clip, ..quick() };
                    let mut workers: Vec<Worker> = (0..shards).map(|_| Worker::new(n)).collect();
                    let mut grad = vec![0.0f32; n];
                    let batch = Batch { tr: &tr, emphasized: true, windows: &windows, w };
                    let (loss, norm) =
                        step_gradient(k, &m, &cfg, stage, opts, batch, (0, 0), &pool, &mut workers, &mut grad).unwrap();
                    let what = format!("{stage:?}, {shards} shards, clip {clip}");
                    assert!((loss - want_loss).abs() <= 1e-6 * want_loss, "{what}: loss {loss} vs {want_loss}");
                    assert!((norm - want_norm).abs() <= 1e-5 * want_norm, "{what}: norm {norm} vs {want_norm}");
                    let s = if clip > 0.0 { clip / want_norm } else { 1.0 };
                    let scaled: Vec<f64> = want.iter().map(|&v| v as f64 * s).collect();
                    dram_testing::check_close(&what, &grad, &scaled, 1e-6 * want_norm, 1e-4).unwrap();
                }
            }
        }
    }
}
