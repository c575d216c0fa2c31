//! The `dram` command-line tool: synthetic data, import, audio features,
//! training, forecasting, evaluation, the paper's table, and a player.
//!
//! Each sub-command is a thin layer over the library crates; see
//! `dram <command> --help` for an example of each. The top of the layering:
//! it depends on every library crate but the C ABI, and nothing depends on it.
//! Outside the workspace: clap (arguments), indicatif (progress), serde_json
//! (reports) and ctrlc (Ctrl-C and SIGTERM, see `interrupt`), none of which
//! reaches the library crates.

mod cmd_compare;
mod cmd_data;
mod cmd_demo;
mod cmd_eval;
mod cmd_forecast;
mod cmd_render;
mod cmd_table;
mod cmd_train;
mod interrupt;
mod outputs;
mod progress;
mod recipe;
mod sessions;

use clap::{Args, CommandFactory, FromArgMatches, Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "dram", version, about = "Dyadic Residual-Attention Model: train and run avatar pose forecasting on a CPU", long_about = None)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// The whole pipeline on synthetic conversations: generate, import, train DRAM and baselines, evaluate, render.
    #[command(
        after_help = "Example:\n  dram demo --out dram-demo          # about half a minute on 2 cores\n  dram demo --out dram-demo --quick  # a few seconds"
    )]
    Demo(DemoArgs),
    /// Train one model on feature sessions.
    #[command(
        after_help = "Example:\n  dram train --sessions data/imported --kind dram --variant tcn --out dram-tcn.safetensors --epochs 30"
    )]
    Train(TrainArgs),
    /// Forecast a session with a model (autoregressive or teacher-forced).
    #[command(
        after_help = "Example:\n  dram forecast --model dram-tcn.safetensors --session data/imported/sessions/take03 --out forecast/ --seed-frames 90 --bvh forecast.bvh"
    )]
    Forecast(ForecastArgs),
    /// Generate synthetic dyadic conversations (BVH + WAV per person, ground-truth events).
    #[command(after_help = "Example:\n  dram synth --out data/synth --sessions 8 --minutes 2 --seed 1")]
    Synth(SynthArgs),
    /// Import a dataset (BVH + WAV per person per take) into feature sessions.
    #[command(after_help = "Example:\n  dram import data/synth --out data/imported --fps 90")]
    Import(ImportArgs),
    /// The 25 eGeMAPS low-level descriptors of a WAV file at the pose frame rate.
    #[command(after_help = "Example:\n  dram features --wav talk.wav --out talk.npy --fps 90 --csv talk.csv")]
    Features(FeaturesArgs),
    /// Evaluate a model on held-out sessions: APE per joint group, PCK, mean(delta), drift, reaction score, event-locked responses.
    #[command(
        after_help = "Example:\n  dram eval --model dram-tcn.safetensors --sessions data/imported --out dram-tcn.eval.json"
    )]
    Eval(EvalArgs),
    /// Compare two evaluations of the same sessions: per-session errors and their paired t-test.
    #[command(
        after_help = "Example:\n  dram compare dram-tcn.eval.json human-monadic.eval.json --group head --windows"
    )]
    Compare(CompareArgs),
    /// The paper's experiment: train the 14 models, write Table 1, Figure 6 and the reaction table.
    #[command(
        after_help = "Example:\n  dram synth --out data/synth && dram import data/synth --out data/imported\n  dram table --data data/imported --out table/"
    )]
    Table(TableArgs),
    /// A self-contained HTML player of a forecast (and optionally a GIF and an SVG strip).
    #[command(
        after_help = "Example:\n  dram render --model dram-tcn.safetensors --session data/imported/sessions/synth_007 --out player.html --gif clip.gif --svg strip.svg"
    )]
    Render(RenderArgs),
    /// The teacher-forced loss of a session and the gradient of every parameter.
    #[command(
        after_help = "Example:\n  dram grad --model dram-tcn.safetensors --session data/imported/sessions/take03 --out grads.safetensors"
    )]
    Grad(GradArgs),
}

/// A model kind (MODEL.md name).
#[derive(Clone, Copy, Debug)]
struct KindArg(dram_model::Kind);

impl std::str::FromStr for KindArg {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        dram_model::Kind::from_name(s).map(KindArg).ok_or_else(|| {
            format!("unknown kind {s:?}; expected one of {}", dram_model::Kind::ALL.map(|k| k.name()).join(", "))
        })
    }
}

#[derive(Clone, Copy, Debug)]
struct VariantArg(dram_model::Variant);

impl std::str::FromStr for VariantArg {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        dram_model::Variant::from_name(s)
            .map(VariantArg)
            .ok_or_else(|| format!("unknown variant {s:?}; expected tcn or lstm"))
    }
}

#[derive(Clone, Copy, Debug)]
struct PresetArg(dram_model::Preset);

impl std::str::FromStr for PresetArg {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        dram_model::Preset::from_name(s)
            .map(PresetArg)
            .ok_or_else(|| format!("unknown preset {s:?}; expected paper, small or tiny"))
    }
}

#[derive(Args, Debug)]
struct TrainArgs {
    /// Session directories or dataset directories (the output of `dram import`).
    #[arg(long, num_args = 1.., required = true)]
    sessions: Vec<PathBuf>,
    /// Validation sessions (default: the dataset's split.json, else ~15% of the sessions).
    #[arg(long, num_args = 1..)]
    val: Option<Vec<PathBuf>>,
    /// Model kind: avatar_audio, avatar_monadic, human_audio, human_monadic, early_fusion, dram_no_attention, dram.
    #[arg(long)]
    kind: KindArg,
    /// Temporal network: tcn or lstm.
    #[arg(long, default_value = "tcn")]
    variant: VariantArg,
    /// Network sizes: paper (MODEL.md's), small or tiny.
    #[arg(long, default_value = "paper")]
    preset: PresetArg,
    /// Where to write the model (safetensors, written atomically).
    #[arg(long)]
    out: PathBuf,
    #[arg(long, help = recipe::HELP, value_parser = clap::builder::PossibleValuesParser::new(recipe::RECIPES.iter().map(|r| r.name)))]
    recipe: Option<String>,
    /// Maximum epochs (training stops earlier when validation stops improving).
    #[arg(long, default_value_t = 100)]
    epochs: usize,
    /// Seed of initialisation and window sampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads (0 = all cores); the result does not depend on it.
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Resume from this checkpoint (written during a run with the same settings); the run goes on
    /// checkpointing to it. No file there yet: the run starts afresh (and says so).
    #[arg(long)]
    resume: Option<PathBuf>,
    /// Where to write checkpoints (default: OUT with extension .ckpt).
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    /// Windows per minibatch.
    #[arg(long, default_value_t = 32)]
    batch: usize,
    /// Frames per training window.
    #[arg(long, default_value_t = 256)]
    window: usize,
    /// Minibatches per epoch (0 = about one pass over the training frames, at most 200).
    #[arg(long, default_value_t = 0)]
    steps_per_epoch: usize,
    /// Adam learning rate.
    #[arg(long, default_value_t = 1e-3)]
    lr: f64,
    /// Learning-rate decay per epoch.
    #[arg(long, default_value_t = 0.99)]
    lr_decay: f64,
    /// Global gradient-norm clip (0 = off).
    #[arg(long, default_value_t = 1.0)]
    clip: f64,
    /// Epochs without validation improvement before stopping.
    #[arg(long, default_value_t = 3)]
    patience: usize,
    /// Length curriculum: windows of 2, 4, 8, ... frames, moving on when validation stops improving.
    #[arg(long)]
    curriculum: bool,
    /// Stop after this many seconds (the result then depends on the machine's speed).
    #[arg(long)]
    time_limit: Option<f64>,
    /// Residual output: predict the change from the previous pose (kinds that read the avatar's pose).
    #[arg(long)]
    residual: bool,
    /// Training objective: teacher (MODEL.md's one-step loss), scheduled (scheduled sampling) or rollout (free-running steps).
    #[arg(long, default_value = "teacher")]
    objective: String,
    /// Scheduled sampling: final probability of feeding back the model's own prediction.
    #[arg(long, default_value_t = 0.5)]
    sampling_prob: f64,
    /// Rollout: final number of free-running steps at the end of each window.
    #[arg(long, default_value_t = 16)]
    rollout_steps: usize,
    /// Epochs over which the sampling probability or rollout length grows.
    #[arg(long, default_value_t = 5)]
    ramp_epochs: usize,
    /// Gaussian noise (normalised units) on the recorded previous poses in training.
    #[arg(long, default_value_t = 0.0)]
    input_noise: f64,
    /// A Gaussian offset (normalised units), one per training window and pose dimension and constant over the window, on the recorded previous poses in training (after --input-noise): a free run's slowly drifting posture, which the history cannot average away, so the model learns to take the absolute pose from its other inputs (0: none).
    #[arg(long, default_value_t = 0.0)]
    input_offset: f64,
    /// DRAM and DRAM w/o attention: a Gaussian shift (normalised units), one per training window and pose dimension and constant over the window, on the monadic forecast zm as the dyadic network reads it (the mixture keeps zm itself), so f_d learns to take the absolute pose from the interlocutor and can correct a free run whose posture has wandered (0: none).
    #[arg(long, default_value_t = 0.0)]
    zm_offset: f64,
    /// DRAM and DRAM w/o attention: weight of an extra loss on the monadic forecast zm, so f_m stays a monadic forecaster and delta marks where the interlocutor changes the forecast (0: MODEL.md's loss only).
    #[arg(long, default_value_t = 0.0)]
    monadic_weight: f64,
    /// DRAM: weight of a sparsity penalty W * mean(delta), so the dyadic network departs from the monadic one (and delta rises) only where that lowers the error (0: none).
    #[arg(long, default_value_t = 0.0)]
    delta_weight: f64,
    /// DRAM: the delta penalty leaves out the frames of the avatar's annotated reactions (those --reaction-weight weighs), so delta is pushed towards 0 everywhere but where the avatar reacts (needs --reaction-weight and the sessions' events.json).
    #[arg(long)]
    delta_outside_reactions: bool,
    /// DRAM: joints, NAME,NAME,... by the model's joint names (e.g. spine,chest), whose delta the penalty leaves free at every frame, so they may follow f_d everywhere (a posture held from the interlocutor's) while delta of the others stays near 0; NAME=SHARE keeps that share, in [0, 1], of the joint's penalty instead of none (e.g. spine=0.1) (needs --delta-weight).
    #[arg(long, default_value = "")]
    delta_free_joints: String,
    /// DRAM and DRAM w/o attention: weight of an extra loss on the dyadic forecast zd, so f_d is a forecaster of its own that reads the interlocutor and delta = tanh|zd - zm| is large where the two forecasters disagree (0: none).
    #[arg(long, default_value_t = 0.0)]
    dyadic_weight: f64,
    /// Weight in the training loss of the frames of the avatar's annotated reactions to its interlocutor (its nods and posture shifts caused by the interlocutor, from the sessions' events.json: the windows `dram eval` scores): one number for both, or per type as nod=W,posture_shift=W (a type not named weighs 1; where windows overlap the larger weight counts); every other frame weighs 1, DRAM's delta penalty stays a plain mean, and validation is unweighted (1: MODEL.md's loss).
    #[arg(long, default_value = "1")]
    reaction_weight: String,
    /// Loss penalty: l2 (MODEL.md's squared error) or pseudo-huber (squared below --loss-scale, absolute above: for a small scale the model forecasts the conditional median, so a response that follows its cause most of the time comes at full amplitude rather than averaged with its absence). Validation and early stopping use the same penalty.
    #[arg(long, default_value = "l2")]
    loss: String,
    /// Scale (normalised units) of the pseudo-Huber penalty.
    #[arg(long, default_value_t = 0.1)]
    loss_scale: f64,
    /// Per-joint loss weights, NAME=W,... by the model's joint names (e.g. head=4,neck=4; joints not named weigh 1; the weights are scaled to mean 1). Validation uses the same weights.
    #[arg(long, default_value = "")]
    joint_weights: String,
    /// Validate by free running: the loss of SECONDS of free running after a seed of the model's history, on clips tiling the validation sessions, picks the kept epoch and drives early stopping (0: MODEL.md's teacher-forced validation loss).
    #[arg(long, default_value_t = 0.0, value_name = "SECONDS")]
    val_free_run: f64,
    /// Leading frames of each training window that are run but not counted in the loss, so every counted frame sees at least this much real history (the model's history, e.g. --window 512 --warmup 256, gives every counted frame its whole receptive field; 0: every frame counts).
    #[arg(long, default_value_t = 0)]
    warmup: usize,
    /// Keep an exponential moving average of the weights (after every step: avg = BETA * avg + (1 - BETA) * weights) and validate, early-stop and keep the average instead of the optimiser's weights; it averages over about 1 / (1 - BETA) steps (e.g. 0.99; 0: off, MODEL.md).
    #[arg(long, default_value_t = 0.0, value_name = "BETA")]
    ema: f64,
    /// Decoupled weight decay (AdamW): every step first shrinks each weight by lr * WD of itself (e.g. 0.01; 0: off, MODEL.md's Adam).
    #[arg(long, default_value_t = 0.0, value_name = "WD")]
    weight_decay: f64,
    /// Dropout in training only (e.g. 0.1): of the TCN blocks' activations after each relu (Bai, Kolter, Koltun 2018), or between LSTM layers (every layer's output but the top one's, as PyTorch's nn.LSTM(dropout=P)); each is kept with probability 1 - P and scaled by 1 / (1 - P); validation, evaluation and forecasts do not drop (0: off, MODEL.md).
    #[arg(long, default_value_t = 0.0, value_name = "P")]
    dropout: f64,
    /// Start from this trained model's weights and normalisation statistics: fine-tune it on these sessions, or start DRAM from a DRAM w/o attention (same tensors). The sizes must match (--preset, --variant, --residual).
    #[arg(long)]
    init: Option<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
    /// No progress bars.
    #[arg(long, short)]
    quiet: bool,
}

#[derive(Args, Debug)]
struct DemoArgs {
    /// Output directory (must not exist or be empty, unless --force).
    #[arg(long, default_value = "dram-demo")]
    out: PathBuf,
    /// Fewer and shorter conversations and smaller models: a few seconds (a smoke test: too little training to read anything into).
    #[arg(long)]
    quick: bool,
    /// Replace an existing output directory.
    #[arg(long)]
    force: bool,
    /// Seed of the conversations, the split and training.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Train with MODEL.md's recipe exactly (recorded previous poses, at the paper's 90 fps unless --fps); by default the models train with the options of --recipe react (--input-noise 10 --input-offset 3, which keep free-running forecasts stable, and --monadic-weight 1 --delta-weight 1.2 --delta-outside-reactions --reaction-weight nod=40,posture_shift=70, which teach DRAM's attention the reactions) and each keeps an average of its weights over its last steps (--ema 0.95).
    #[arg(long)]
    paper_recipe: bool,
    /// Frame rate of the import and the models (default 30; 90 with --paper-recipe, the paper's rate).
    #[arg(long)]
    fps: Option<f64>,
    /// No progress output.
    #[arg(long, short)]
    quiet: bool,
}

#[derive(Args, Debug)]
struct EvalArgs {
    /// The model file.
    #[arg(long)]
    model: PathBuf,
    /// Sessions or datasets (a dataset's test split is used unless --all), at the model's frame rate or at a
    /// whole multiple of it (a 30 fps model on sessions imported at 90: the model reads one frame in three and its
    /// forecast is drawn at 90 fps by slerp between model frames, as an engine would draw it; every score is
    /// then at 90 fps).
    #[arg(long, num_args = 1.., required = true)]
    sessions: Vec<PathBuf>,
    /// Where to write the report (JSON).
    #[arg(long)]
    out: PathBuf,
    /// Evaluate every session, not only the test split.
    #[arg(long)]
    all: bool,
    /// Seconds of recorded pose before free running.
    #[arg(long, default_value_t = 1.0)]
    seed_seconds: f64,
    /// Feed back the raw outputs (default: renormalised unit quaternions).
    #[arg(long)]
    raw_feedback: bool,
    /// Skip the 60 s / 10 min drift runs.
    #[arg(long)]
    no_drift: bool,
    /// Skip the reaction probes.
    #[arg(long)]
    no_reaction: bool,
    /// Keep the per-frame errors in the report.
    #[arg(long)]
    frames: bool,
    /// The precision the forecasts read the weights at: f32 (as trained),
    /// f16 or int8 (what an engine gets from `dram_model_with_weight_precision`).
    #[arg(long, default_value = "f32", value_parser = parse_precision)]
    weights: dram_model::WeightPrecision,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

fn parse_precision(s: &str) -> Result<dram_model::WeightPrecision, String> {
    dram_model::WeightPrecision::from_name(s).ok_or_else(|| format!("`{s}`: expected f32, f16 or int8"))
}

#[derive(Args, Debug)]
struct TableArgs {
    /// A dataset written by `dram import` (with its split.json).
    #[arg(long)]
    data: PathBuf,
    /// Output directory (reused: models and evaluations already there are kept; an evaluation written by an older dram is done again).
    #[arg(long)]
    out: PathBuf,
    /// Score the models on this dataset's copies of --data's test sessions instead: the same takes imported
    /// at a whole multiple of --data's rate (e.g. `dram import ... --fps 90` beside a 30 fps --data). Each
    /// model reads one frame in that many and its forecast is drawn at this rate by slerp between its frames,
    /// as `dram eval` does; every score is taken at this rate. Writes table_at{FPS}fps.md / .json and
    /// pck_at{FPS}fps.svg beside the tables at the training rate, and reuses the trained models.
    #[arg(long, value_name = "DIR")]
    eval_data: Option<PathBuf>,
    #[arg(long, help = recipe::HELP, value_parser = clap::builder::PossibleValuesParser::new(recipe::RECIPES.iter().map(|r| r.name)))]
    recipe: Option<String>,
    /// Training minibatches per model (the same for all 14).
    #[arg(long, default_value_t = 600)]
    budget: usize,
    /// Minibatches per epoch (early stopping is checked after each epoch).
    #[arg(long, default_value_t = 50)]
    steps_per_epoch: usize,
    /// Epochs without validation improvement before a model stops (MODEL.md: 3). With short epochs and
    /// noise on the previous pose, the LSTMs that read the avatar's pose pass a validation peak over their
    /// first 5 epochs; give them 10.
    #[arg(long, default_value_t = 3)]
    patience: usize,
    /// Network sizes.
    #[arg(long, default_value = "paper")]
    preset: PresetArg,
    /// Variants to train.
    #[arg(long, num_args = 1.., default_values = ["tcn", "lstm"])]
    variants: Vec<VariantArg>,
    /// Seed of every model.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Residual output for the kinds that read the avatar's pose.
    #[arg(long)]
    residual: bool,
    /// Training objective: teacher, scheduled or rollout.
    #[arg(long, default_value = "teacher")]
    objective: String,
    /// Scheduled sampling: final probability.
    #[arg(long, default_value_t = 0.5)]
    sampling_prob: f64,
    /// Rollout: final free-running steps.
    #[arg(long, default_value_t = 16)]
    rollout_steps: usize,
    /// Epochs of the sampling / rollout ramp.
    #[arg(long, default_value_t = 5)]
    ramp_epochs: usize,
    /// Gaussian noise (normalised units) on the recorded previous poses in training.
    #[arg(long, default_value_t = 0.0)]
    input_noise: f64,
    /// Offset per training window on the recorded previous poses (see `dram train --help`; 0: none).
    #[arg(long, default_value_t = 0.0)]
    input_offset: f64,
    /// Shift per training window of zm as DRAM's dyadic network reads it (see `dram train --help`; 0: none).
    #[arg(long, default_value_t = 0.0)]
    zm_offset: f64,
    /// Weight of the extra loss on DRAM's monadic forecast (see `dram train --help`).
    #[arg(long, default_value_t = 0.0)]
    monadic_weight: f64,
    /// Weight of the sparsity penalty on DRAM's delta (see `dram train --help`).
    #[arg(long, default_value_t = 0.0)]
    delta_weight: f64,
    /// Leave the annotated reactions out of DRAM's delta penalty (see `dram train --help`).
    #[arg(long)]
    delta_outside_reactions: bool,
    /// Joints whose delta DRAM's penalty leaves free, NAME or NAME=SHARE, comma-separated (see `dram train --help`).
    #[arg(long, default_value = "")]
    delta_free_joints: String,
    /// Weight of the extra loss on DRAM's dyadic forecast (see `dram train --help`).
    #[arg(long, default_value_t = 0.0)]
    dyadic_weight: f64,
    /// Weight in the training loss of the frames of the avatar's annotated reactions to its interlocutor, one number or nod=W,posture_shift=W (as `dram train --reaction-weight`; 1: none).
    #[arg(long, default_value = "1")]
    reaction_weight: String,
    /// Loss penalty: l2 or pseudo-huber (see `dram train --help`).
    #[arg(long, default_value = "l2")]
    loss: String,
    /// Scale of the pseudo-Huber penalty (see `dram train --help`).
    #[arg(long, default_value_t = 0.1)]
    loss_scale: f64,
    /// Per-joint loss weights, NAME=W,... (see `dram train --help`).
    #[arg(long, default_value = "")]
    joint_weights: String,
    /// Validate by SECONDS of free running (see `dram train --help`; 0: teacher-forced).
    #[arg(long, default_value_t = 0.0, value_name = "SECONDS")]
    val_free_run: f64,
    /// Leading frames of each training window not counted in the loss (see `dram train --help`).
    #[arg(long, default_value_t = 0)]
    warmup: usize,
    /// Validate and keep an exponential moving average of the weights (see `dram train --help`; 0: off).
    #[arg(long, default_value_t = 0.0, value_name = "BETA")]
    ema: f64,
    /// Decoupled weight decay, AdamW (see `dram train --help`; 0: off).
    #[arg(long, default_value_t = 0.0, value_name = "WD")]
    weight_decay: f64,
    /// Dropout in training, of the TCN blocks' activations and between LSTM layers (see `dram train --help`; the LSTM needs 2 or more layers, as in the paper preset; 0: off).
    #[arg(long, default_value_t = 0.0, value_name = "P")]
    dropout: f64,
    /// Frames per training window.
    #[arg(long, default_value_t = 256)]
    window: usize,
    /// Windows per minibatch.
    #[arg(long, default_value_t = 32)]
    batch: usize,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Print table.json instead of the Markdown.
    #[arg(long)]
    json: bool,
    /// No progress output.
    #[arg(long, short)]
    quiet: bool,
}

#[derive(Args, Debug)]
struct RenderArgs {
    /// The session to show.
    #[arg(long)]
    session: PathBuf,
    /// A model to forecast it with (trained at the session's frame rate, or at a whole fraction of it: its
    /// forecast is then drawn at the session's rate)...
    #[arg(long)]
    model: Option<PathBuf>,
    /// ... or the output directory of `dram forecast`.
    #[arg(long, conflicts_with = "model")]
    forecast: Option<PathBuf>,
    /// Where to write the player (HTML).
    #[arg(long)]
    out: PathBuf,
    /// Seconds of recorded pose before free running (with --model).
    #[arg(long, default_value_t = 1.0)]
    seed_seconds: f64,
    /// Also write a 30 fps GIF of the first 20 s.
    #[arg(long)]
    gif: Option<PathBuf>,
    /// Also write an SVG strip of key frames.
    #[arg(long)]
    svg: Option<PathBuf>,
    /// Do not embed the voices.
    #[arg(long)]
    no_audio: bool,
}

#[derive(Args, Debug)]
struct CompareArgs {
    /// The first evaluation (a report written by `dram eval --out`).
    a: PathBuf,
    /// The second, of the same sessions with the same seed.
    b: PathBuf,
    /// The forecasts to compare: autoregressive (free-running, the paper's) or teacher_forced.
    #[arg(long, default_value = "autoregressive")]
    mode: String,
    /// One joint group's APE (Torso, Head, Neck, RArm, LArm, RWrist, LWrist) instead of the average over the joints.
    #[arg(long)]
    group: Option<String>,
    /// Only the frames inside the reaction windows (sessions without any are left out).
    #[arg(long)]
    windows: bool,
    /// With --windows: only the windows of one reaction type, nod or posture_shift (sessions without any are left out).
    #[arg(long)]
    window_type: Option<String>,
    /// The APE left once each session's constant offset of each joint (the vector that, taken out of every frame,
    /// leaves the smallest APE) is taken out: the error that moves, without a posture held off all session.
    #[arg(long)]
    offset_free: bool,
    /// What a pair is: sessions, or the 5 s blocks of forecast frames Table 1 pairs (the average APE over all
    /// frames only; for data with few test sessions).
    #[arg(long, default_value = "sessions")]
    pairing: String,
    /// Print the comparison as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug)]
struct ForecastArgs {
    /// The model file.
    #[arg(long)]
    model: PathBuf,
    /// The feature session to forecast, at the model's frame rate or at a whole multiple of it (the forecast is
    /// then drawn at the session's rate, by slerp between model frames).
    #[arg(long)]
    session: PathBuf,
    /// Output directory: avatar_pose.npy; for DRAM also delta.npy; for DRAM and DRAM w/o attention also
    /// monadic_pose.npy and dyadic_pose.npy, what f_m and f_d forecast on their own (zm, zd).
    #[arg(long)]
    out: PathBuf,
    /// One-step predictions from the recorded poses instead of free running.
    #[arg(long, conflicts_with = "seed_frames")]
    teacher_forced: bool,
    /// Recorded frames before the model runs freely.
    #[arg(long, default_value_t = 90)]
    seed_frames: usize,
    /// Also write the forecast as a BVH on the session's skeleton.
    #[arg(long)]
    bvh: Option<PathBuf>,
    /// With --bvh: write the forecast onto this BVH's skeleton instead (say
    /// the take's own avatar BVH): all its joints, offsets and channel orders;
    /// the joints and root position the model does not forecast keep its
    /// first frame.
    #[arg(long, requires = "bvh")]
    bvh_onto: Option<PathBuf>,
    /// With --bvh-onto: the joint map onto it (a built-in name or a JSON map
    /// file); by default the joints the session was imported from, else the
    /// first built-in map that fits.
    #[arg(long, requires = "bvh_onto")]
    joint_map: Option<String>,
    /// Feed back the raw outputs, as MODEL.md does (default: renormalised unit quaternions).
    #[arg(long)]
    raw_feedback: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug)]
struct GradArgs {
    /// The model file.
    #[arg(long)]
    model: PathBuf,
    /// The feature session.
    #[arg(long)]
    session: PathBuf,
    /// Where to write the gradients (safetensors, one tensor per parameter).
    #[arg(long)]
    out: PathBuf,
}

#[derive(Args, Debug)]
struct SynthArgs {
    /// Output directory (GENEA layout: <take>_main-agent.bvh/.wav, <take>_interloctr.bvh/.wav, <take>_events.json).
    #[arg(long)]
    out: PathBuf,
    /// Conversations.
    #[arg(long, default_value_t = 8)]
    sessions: usize,
    /// Minutes per conversation.
    #[arg(long, default_value_t = 2.0)]
    minutes: f64,
    /// Distinct interlocutors (the avatar is the same person throughout).
    #[arg(long, default_value_t = 4)]
    interlocutors: usize,
    /// Motion frame rate.
    #[arg(long, default_value_t = 90.0)]
    fps: f64,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Seed of the interlocutors' styles (default: --seed). Keep it and change --seed for new conversations with the same people; change it for new people.
    #[arg(long)]
    interlocutor_seed: Option<u64>,
    /// Range of a nod's onset after its cause, seconds, "LO,HI" (default: 0.27,0.33).
    #[arg(long, value_parser = parse_range)]
    nod_lag: Option<[f64; 2]>,
    /// Range of a mirrored posture shift's onset after the other's, seconds, "LO,HI" (default: 0.9,1.1).
    #[arg(long, value_parser = parse_range)]
    mirror_lag: Option<[f64; 2]>,
    /// Fraction of each person's spontaneous posture shifts that start with one of their own turns (0-0.3 s after it begins), in [0, 1] (default: 0, all at random times).
    #[arg(long)]
    turn_shifts: Option<f64>,
    /// Replace an existing output directory.
    #[arg(long)]
    overwrite: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

fn parse_range(s: &str) -> Result<[f64; 2], String> {
    let bad = || format!("`{s}`: expected two numbers of seconds, LO,HI (e.g. 0.2,0.6)");
    let (lo, hi) = s.split_once(',').ok_or_else(bad)?;
    let (lo, hi) = (lo.trim().parse::<f64>().map_err(|_| bad())?, hi.trim().parse::<f64>().map_err(|_| bad())?);
    Ok([lo, hi])
}

#[derive(Args, Debug)]
struct ImportArgs {
    /// The dataset directory, or a manifest JSON naming each take's files.
    input: PathBuf,
    /// Output directory (sessions/<take>/, split.json, skeleton.json).
    #[arg(long)]
    out: PathBuf,
    /// Model frame rate.
    #[arg(long, default_value_t = 90.0)]
    fps: f64,
    /// Audio features: egemaps (ours, from the WAVs), opensmile-csv (CSV files beside the WAVs) or log-energy.
    #[arg(long, default_value = "egemaps")]
    features: String,
    /// Joint map: a built-in name (dram for our synthetic skeleton, genea, cmu, mixamo) or a JSON map file (default: the first that fits).
    #[arg(long)]
    joint_map: Option<String>,
    /// Centimetres per BVH unit (1 for cm, 100 for m, 2.54 for inches).
    #[arg(long, default_value_t = 1.0)]
    cm_per_unit: f64,
    /// Seed of the train/validation/test split.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Fraction of the takes held out for testing.
    #[arg(long, default_value_t = 0.2)]
    test_fraction: f64,
    /// Fraction of the takes used for validation (early stopping).
    #[arg(long, default_value_t = 0.1)]
    val_fraction: f64,
    /// Replace an existing output directory.
    #[arg(long)]
    overwrite: bool,
    /// Leave out takes that fail (they are listed) instead of stopping.
    #[arg(long)]
    skip_bad_takes: bool,
    /// Takes imported at once (0 = one per core); the output does not depend on it.
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// The channel of each avatar WAV that is the avatar's voice (0-based), for takes
    /// whose manifest entry names none (default: all channels averaged).
    #[arg(long, value_name = "N")]
    avatar_channel: Option<u16>,
    /// The channel of each interlocutor WAV that is the interlocutor's voice (0-based);
    /// with --avatar-channel, one stereo WAV can hold both people's voices.
    #[arg(long, value_name = "N")]
    human_channel: Option<u16>,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug)]
struct FeaturesArgs {
    /// The WAV file (8-32-bit PCM or float, 8-48 kHz).
    #[arg(long)]
    wav: PathBuf,
    /// Where to write the [T, 25] matrix (.npy).
    #[arg(long)]
    out: PathBuf,
    /// Frame rate of the output (100 = the native 10 ms hop).
    #[arg(long, default_value_t = 90.0)]
    fps: f64,
    /// Also write a CSV with the LLD names as header.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// One channel of a multi-channel file (0-based; default: all channels
    /// averaged, as `dram import` reads them).
    #[arg(long)]
    channel: Option<u16>,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

fn main() -> ExitCode {
    let mut argv: Vec<std::ffi::OsString> = std::env::args_os().collect();
    let matches = Cli::command().get_matches_from(&argv);
    // `--recipe`: its options join the command line (those given there win),
    // which is then parsed again.
    let cli = match recipe::expand(&mut argv, &matches) {
        None => Cli::from_arg_matches(&matches),
        Some(e) => {
            let quiet = matches.subcommand().is_some_and(|(_, m)| m.get_flag("quiet"));
            if !quiet {
                let kept =
                    if e.kept.is_empty() { String::new() } else { format!("; given here: {}", e.kept.join(" ")) };
                eprintln!("recipe {}: {}{kept}", e.recipe, e.added.join(" "));
            }
            Cli::command().try_get_matches_from(&argv).and_then(|m| Cli::from_arg_matches(&m))
        }
    };
    let cli = cli.unwrap_or_else(|e| e.exit());
    interrupt::install();
    let r = match &cli.cmd {
        Cmd::Demo(a) => cmd_demo::main(a),
        Cmd::Eval(a) => cmd_eval::main(a),
        Cmd::Compare(a) => cmd_compare::main(a),
        Cmd::Table(a) => cmd_table::main(a),
        Cmd::Render(a) => cmd_render::main(a),
        Cmd::Train(a) => cmd_train::main(a),
        Cmd::Forecast(a) => cmd_forecast::main(a),
        Cmd::Grad(a) => cmd_forecast::grad(a),
        Cmd::Synth(a) => cmd_data::synth(a),
        Cmd::Import(a) => cmd_data::import(a),
        Cmd::Features(a) => cmd_data::features(a),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if interrupt::interrupted() => {
            eprintln!("dram: error: {}", interrupt::describe(e));
            ExitCode::from(interrupt::EXIT_CODE)
        }
        Err(e) => {
            eprintln!("dram: error: {e}");
            ExitCode::FAILURE
        }
    }
}
