//! `dram train`: trains one model on feature sessions.

use crate::progress::TrainBar;
use crate::sessions::{Opened, Session, check_consistent, open_all};
use dram_data::events::EventType;
use dram_model::{Kind, Model, ModelConfig, Preset, Variant};
use dram_train::{Emphasis, SessionData, TrainConfig, TrainSession, TrainSummary, train};
use std::path::{Path, PathBuf};

/// Settings of one training run (shared by `train`, `table` and `demo`).
#[derive(Debug, Clone)]
pub(crate) struct RunSpec {
    pub(crate) kind: Kind,
    pub(crate) variant: Variant,
    pub(crate) preset: Preset,
    pub(crate) cfg: TrainConfig,
    pub(crate) model_seed: u64,
    pub(crate) residual: bool,
    /// Start from this model's weights and normalisation statistics.
    pub(crate) init: Option<PathBuf>,
    /// `--reaction-weight`: the loss weight of the avatar's annotated reactions.
    pub(crate) reaction: ReactionWeights,
    /// `--recipe`, if one was named.
    pub(crate) recipe: Option<String>,
    /// The `dram table` settings (with a fingerprint of its data) the model
    /// is trained for, saved as `dram.table`: a table reuses only a model
    /// that carries its own.
    pub(crate) table: Option<String>,
    /// Where `cfg.checkpoint` came from, to name it in errors.
    pub(crate) checkpoint_from: CheckpointFrom,
}

/// Where a run's checkpoint path came from: errors about the checkpoint
/// name it as the user gave it (or did not).
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum CheckpointFrom {
    /// `--resume FILE`.
    Resume,
    /// `--checkpoint FILE`.
    Checkpoint,
    /// The default: this `--out` with extension `.ckpt` ([`checkpoint_path`]).
    Out(PathBuf),
    /// Chosen by the command (`dram table`'s models directory, which it
    /// resumes from).
    Command,
}

impl CheckpointFrom {
    /// The checkpoint `path` as errors name it: `--resume FILE`,
    /// `--checkpoint FILE`, or the file and the `--out` it is the default of.
    pub(crate) fn name(&self, path: &Path) -> String {
        match self {
            CheckpointFrom::Resume => format!("--resume {}", path.display()),
            CheckpointFrom::Checkpoint => format!("--checkpoint {}", path.display()),
            CheckpointFrom::Out(out) => {
                format!("checkpoint {} (the default for --out {})", path.display(), out.display())
            }
            CheckpointFrom::Command => format!("checkpoint {}", path.display()),
        }
    }

    /// A training error as the user meets it: a checkpoint named by where
    /// its path came from, a trained model given to `--resume` told from a
    /// checkpoint with what to give instead, and a checkpoint `dram table`
    /// cannot resume from with how to train its model again.
    pub(crate) fn describe(&self, e: dram_train::TrainError) -> String {
        use dram_train::TrainError;
        match e {
            TrainError::Checkpoint { .. } | TrainError::ModelNotCheckpoint { .. }
                if *self == CheckpointFrom::Command =>
            {
                format!(
                    "{e} (dram table resumes the model's training from it: delete it to train the model from the start, or use another --out)"
                )
            }
            TrainError::Checkpoint { path, message } => format!("{}: {message}", self.name(Path::new(&path))),
            TrainError::ModelNotCheckpoint { path } if *self == CheckpointFrom::Resume => format!(
                "--resume {path}: is a trained model, not a training checkpoint; to continue the run that trained it, resume from that run's checkpoint ({}, unless the run named one with --checkpoint); to start a new run from the model's weights, give it as --init {path} (without --resume)",
                checkpoint_path(Path::new(&path)).display()
            ),
            e => e.to_string(),
        }
    }
}

/// Splits sessions into training and validation: explicit `--val` sessions,
/// else the datasets' `split.json`, else the last ~15% of the sessions (by a
/// seeded shuffle), at least one each.
pub(crate) fn split<'a, T: Session>(
    all: &'a [T],
    val_names: Option<&[String]>,
    seed: u64,
) -> Result<(Vec<&'a T>, Vec<&'a T>), String> {
    let (mut tr, mut va) = (Vec::new(), Vec::new());
    match val_names {
        Some(v) => {
            for s in all {
                if v.iter().any(|n| n == s.name()) { va.push(s) } else { tr.push(s) }
            }
        }
        None => {
            if all.len() < 2 {
                return Err(format!(
                    "only {} session; training needs at least one more for validation (pass --val DIR, or import more takes)",
                    all.len()
                ));
            }
            let mut idx: Vec<usize> = (0..all.len()).collect();
            let mut rng = dram_model::rng::Rng::new(seed ^ 0x5EED);
            for i in (1..idx.len()).rev() {
                idx.swap(i, rng.below(i as u64 + 1) as usize);
            }
            let n_val = ((all.len() as f64 * 0.15).round() as usize).clamp(1, all.len() - 1);
            for (r, &i) in idx.iter().enumerate() {
                if r < n_val { va.push(&all[i]) } else { tr.push(&all[i]) }
            }
            tr.sort_by(|a, b| a.name().cmp(b.name()));
            va.sort_by(|a, b| a.name().cmp(b.name()));
        }
    }
    if tr.is_empty() {
        return Err("no training sessions left after the validation split".into());
    }
    if va.is_empty() {
        return Err("no validation sessions".into());
    }
    Ok((tr, va))
}

/// Trains a model of `spec` and saves it atomically at `out`.
pub(crate) fn run(
    spec: &RunSpec,
    tr: &[&Opened],
    va: &[&Opened],
    out: &Path,
    resume: bool,
    quiet: bool,
    label: &str,
) -> Result<(Model, TrainSummary), String> {
    let first = tr.first().ok_or("no training sessions")?;
    let joints = first.joints().to_vec();
    let mut cfg = ModelConfig::new(spec.kind, spec.variant, spec.preset, first.audio_dim(), joints, first.fps())
        .map_err(|e| e.to_string())?;
    cfg.residual = spec.residual;
    cfg.validate().map_err(|e| e.to_string())?;
    let mut model = Model::init(cfg, spec.model_seed).map_err(|e| e.to_string())?;
    if let Some(path) = &spec.init {
        let src = crate::cmd_forecast::load_model(path).map_err(|e| init_error(path, e))?;
        let unused = model.init_from(&src).map_err(|e| format!("--init {}: {e}", path.display()))?;
        if !quiet && !unused.is_empty() {
            eprintln!("--init {}: {} tensors not used ({})", path.display(), unused.len(), unused.join(", "));
        }
    }
    let emphasis =
        if spec.reaction.is_plain() { vec![Vec::new(); tr.len()] } else { reaction_ranges(tr, &spec.reaction)? };
    let ts: Vec<TrainSession<'_>> = tr
        .iter()
        .zip(&emphasis)
        .map(|(s, e)| TrainSession { name: &s.name, fps: s.fps(), streams: SessionData::Source(*s), emphasis: e })
        .collect();
    let vs: Vec<TrainSession<'_>> = va
        .iter()
        .map(|s| TrainSession { name: &s.name, fps: s.fps(), streams: SessionData::Source(*s), emphasis: &[] })
        .collect();
    // A model started from another keeps the statistics its weights were learnt on.
    let cfg = TrainConfig { keep_normalization: spec.init.is_some(), ..spec.cfg.clone() };
    let mut bar = TrainBar::new(label, quiet);
    let summary = train(&mut model, &ts, &vs, &cfg, resume, &mut bar).map_err(|e| spec.checkpoint_from.describe(e))?;
    bar.finish();
    if summary.stop == dram_train::StopReason::Interrupted {
        return Err(interrupted(spec, summary.epochs, label));
    }
    let mut meta = vec![
        ("dram.train".to_string(), summary_json(&summary, spec).to_string()),
        ("dram.sessions".to_string(), serde_json::json!({"train": tr.iter().map(|s| &s.name).collect::<Vec<_>>(), "validation": va.iter().map(|s| &s.name).collect::<Vec<_>>()}).to_string()),
    ];
    if let Some(t) = &spec.table {
        meta.push(("dram.table".to_string(), t.clone()));
    }
    model.save(out, &meta).map_err(|e| e.to_string())?;
    Ok((model, summary))
}

/// The error of a run stopped by Ctrl-C or SIGTERM after `epochs` epochs
/// (its checkpoint written, its model not): where the checkpoint is and how
/// to go on from it.
fn interrupted(spec: &RunSpec, epochs: usize, label: &str) -> String {
    let err = crate::interrupt::ERROR;
    let Some(path) = &spec.cfg.checkpoint else {
        return format!("{err} after epoch {epochs} ({label}; no checkpoint written)");
    };
    let p = path.display();
    match spec.checkpoint_from {
        CheckpointFrom::Resume => format!(
            "{err} after epoch {epochs}; the checkpoint {p} holds the run: run the same command again (with --resume {p}) to continue it"
        ),
        CheckpointFrom::Checkpoint | CheckpointFrom::Out(_) => format!(
            "{err} after epoch {epochs}; the checkpoint {p} holds the run: continue it with the same command and --resume {p}"
        ),
        CheckpointFrom::Command => format!("{err} after epoch {epochs} of {label}; its checkpoint is {p}"),
    }
}

/// Why `--init`'s file could not be loaded as a model (`e`, which may name
/// the file): a training checkpoint is told from a model, with what to
/// give instead.
fn init_error(path: &Path, e: String) -> String {
    let p = path.display();
    if dram_train::is_checkpoint(path) {
        return format!(
            "--init {p}: is a training checkpoint, not a trained model; to continue the run that wrote it, give it as --resume {p} (with that run's settings, without --init); to start a new run from its weights, give --init the model that run wrote (its --out)"
        );
    }
    match e.strip_prefix(&format!("{p}: ")) {
        Some(rest) => format!("--init {p}: {rest}"),
        None => format!("--init {p}: {e}"),
    }
}

/// `--reaction-weight`: the training loss's weight of the frames of the
/// avatar's annotated reactions, per reaction type (the types `dram eval`
/// scores, in its order); 1 leaves a type unweighted.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ReactionWeights(Vec<(EventType, f64)>);

impl Default for ReactionWeights {
    fn default() -> Self {
        ReactionWeights::uniform(1.0)
    }
}

impl ReactionWeights {
    /// Every reaction type at `w`.
    pub(crate) fn uniform(w: f64) -> ReactionWeights {
        ReactionWeights(dram_eval::EvalOptions::default().reaction_types.into_iter().map(|t| (t, w)).collect())
    }

    /// `W` (every type) or `type=W,...` (the types named; the others 1),
    /// each `W` a positive number.
    pub(crate) fn parse(s: &str) -> Result<ReactionWeights, String> {
        let names = |w: &ReactionWeights| w.0.iter().map(|(t, _)| t.name()).collect::<Vec<_>>().join(", ");
        let number = |v: &str, what: &str| match v.trim().parse::<f64>() {
            Ok(w) if w.is_finite() && w > 0.0 => Ok(w),
            _ => Err(format!("--reaction-weight: {what} must be a positive number (1: no weighting), not {v:?}")),
        };
        if !s.contains('=') {
            return Ok(ReactionWeights::uniform(number(s, "the weight")?));
        }
        let mut out = ReactionWeights::default();
        let mut seen = Vec::new();
        for part in s.split(',') {
            let Some((name, v)) = part.split_once('=') else {
                return Err(format!("--reaction-weight: {part:?} is not type=weight (types: {})", names(&out)));
            };
            let name = name.trim();
            let Some(i) = out.0.iter().position(|(t, _)| t.name() == name) else {
                return Err(format!("--reaction-weight: unknown reaction type {name:?} (types: {})", names(&out)));
            };
            if seen.contains(&i) {
                return Err(format!("--reaction-weight: {name} is given twice"));
            }
            seen.push(i);
            out.0[i].1 = number(v, &format!("the weight of {name}"))?;
        }
        Ok(out)
    }

    /// Whether every type weighs 1 (MODEL.md's loss).
    pub(crate) fn is_plain(&self) -> bool {
        self.0.iter().all(|&(_, w)| w == 1.0)
    }

    /// The weight of reactions of type `t` (1 for a type not listed).
    pub(crate) fn weight(&self, t: EventType) -> f64 {
        self.0.iter().find(|(u, _)| *u == t).map_or(1.0, |&(_, w)| w)
    }

    /// As in settings: the number when every type weighs the same, else
    /// `type=W,...` over all types.
    pub(crate) fn to_json(&self) -> serde_json::Value {
        match self.0.split_first() {
            Some(((_, w), rest)) if rest.iter().all(|(_, v)| v == w) => serde_json::json!(w),
            _ => {
                serde_json::json!(self.0.iter().map(|(t, w)| format!("{}={w}", t.name())).collect::<Vec<_>>().join(","))
            }
        }
    }
}

/// The frames of the avatar's annotated reactions to its interlocutor in
/// each of `tr` (the reaction windows that `dram eval` scores: nods and
/// posture shifts of the main agent caused by the interlocutor), each at
/// its type's weight in `weights` (types at 1 left out), for
/// `--reaction-weight`; an error when no session has any.
fn reaction_ranges(tr: &[&Opened], weights: &ReactionWeights) -> Result<Vec<Vec<Emphasis>>, String> {
    let ev = crate::sessions::EvalSessions::new(tr)?;
    let types: Vec<EventType> = weights.0.iter().filter(|(_, w)| *w != 1.0).map(|(t, _)| *t).collect();
    let ranges: Vec<Vec<Emphasis>> = (0..tr.len())
        .map(|i| {
            dram_eval::SessionSource::header(&ev, i)
                .reaction_windows(&types)
                .iter()
                .map(|w| Emphasis::new(w.start..w.end, weights.weight(w.kind)))
                .collect()
        })
        .collect();
    if ranges.iter().all(Vec::is_empty) {
        return Err(format!(
            "--reaction-weight needs annotated reactions (events.json with {} of the main agent caused by the interlocutor), but none of the {} training sessions has any",
            types.iter().map(|t| t.name()).collect::<Vec<_>>().join(" or "),
            tr.len()
        ));
    }
    Ok(ranges)
}

pub(crate) fn summary_json(s: &TrainSummary, spec: &RunSpec) -> serde_json::Value {
    serde_json::json!({
        "kind": spec.kind.name(),
        "variant": spec.variant.name(),
        "epochs": s.epochs,
        "best_epoch": s.best_epoch,
        "best_val_loss": s.best_val_loss,
        "hold_pose_val_loss": s.hold_pose_val_loss,
        "stop": format!("{:?}", s.stop),
        "frames": s.frames,
        "seconds": s.elapsed.as_secs_f64(),
        "frames_per_sec": s.frames_per_sec,
        "seed": spec.cfg.seed,
        "history": s.history,
        "recipe": spec.recipe,
        "settings": serde_json::from_str::<serde_json::Value>(&s.settings).unwrap_or(serde_json::Value::Null),
    })
}

/// `dram train`.
pub(crate) fn main(a: &crate::TrainArgs) -> Result<(), String> {
    let (mut all, split_file) = open_all(&a.sessions)?;
    // A dataset's test sessions never train, whatever validates (with
    // `--val` they trained, and `dram eval` then scored seen data).
    if let Some(sp) = &split_file {
        all.retain(|s| !sp.test.contains(&s.name));
    }
    if let Some(v) = &a.val {
        let (extra, _) = open_all(v)?;
        let names: Vec<String> = extra.iter().map(|s| s.name.clone()).collect();
        all.retain(|s| !names.contains(&s.name));
        all.extend(extra);
        check_consistent(&all)?;
        return finish(a, &all, Some(&names));
    }
    check_consistent(&all)?;
    match split_file {
        Some(sp) if !sp.validation.is_empty() => finish(a, &all, Some(&sp.validation)),
        _ => finish(a, &all, None),
    }
}

/// `--time-limit`: a finite number of seconds >= 0.
fn time_limit(secs: Option<f64>) -> Result<Option<std::time::Duration>, String> {
    secs.map(|t| {
        std::time::Duration::try_from_secs_f64(t)
            .map_err(|_| format!("--time-limit {t}: expected a finite number of seconds >= 0"))
    })
    .transpose()
}

fn finish(a: &crate::TrainArgs, all: &[Opened], val: Option<&[String]>) -> Result<(), String> {
    check_recipe_fps(a.recipe.as_deref(), all)?;
    let (tr, va) = split(all, val, a.seed)?;
    let (checkpoint, checkpoint_from) = match (&a.resume, &a.checkpoint) {
        (Some(r), Some(c)) if r != c => {
            return Err(format!(
                "--resume {} and --checkpoint {} name different files: a resumed run checkpoints to the file it resumes from",
                r.display(),
                c.display()
            ));
        }
        (Some(r), _) => {
            // A script that restarts one command after a crash passes
            // `--resume` from the start, before any checkpoint exists; say
            // so instead of starting afresh in silence.
            if !r.exists() && !a.quiet {
                eprintln!("dram: --resume {}: no checkpoint there yet; starting afresh", r.display());
            }
            (r.clone(), CheckpointFrom::Resume)
        }
        (None, Some(c)) => (c.clone(), CheckpointFrom::Checkpoint),
        (None, None) => (checkpoint_path(&a.out), CheckpointFrom::Out(a.out.clone())),
    };
    check_outputs(a, &checkpoint, &checkpoint_from)?;
    let spec = RunSpec {
        kind: a.kind.0,
        variant: a.variant.0,
        preset: a.preset.0,
        cfg: TrainConfig {
            epochs: a.epochs,
            batch: a.batch,
            window: a.window,
            steps_per_epoch: a.steps_per_epoch,
            lr: a.lr,
            lr_decay: a.lr_decay,
            clip: a.clip,
            patience: a.patience,
            curriculum: a.curriculum,
            seed: a.seed,
            threads: a.threads,
            checkpoint: Some(checkpoint.clone()),
            time_limit: time_limit(a.time_limit)?,
            objective: objective(&a.objective, a.sampling_prob, a.rollout_steps, a.ramp_epochs)?,
            input_noise: a.input_noise,
            input_offset: a.input_offset,
            zm_offset: a.zm_offset,
            monadic_weight: a.monadic_weight,
            delta_weight: a.delta_weight,
            delta_outside_reactions: a.delta_outside_reactions,
            delta_free_joints: joint_names(&a.delta_free_joints),
            dyadic_weight: a.dyadic_weight,
            penalty: penalty(&a.loss, a.loss_scale)?,
            joint_weights: joint_weights(&a.joint_weights)?,
            val_free_run: a.val_free_run,
            warmup: a.warmup,
            ema: a.ema,
            weight_decay: a.weight_decay,
            dropout: a.dropout,
            ..TrainConfig::default()
        },
        model_seed: a.seed,
        residual: a.residual,
        init: a.init.clone(),
        table: None,
        reaction: ReactionWeights::parse(&a.reaction_weight)?,
        recipe: a.recipe.clone(),
        checkpoint_from,
    };
    if !a.quiet {
        eprintln!(
            "training {} {} on {} sessions ({} frames), validating on {}; checkpoints at {}",
            spec.variant,
            spec.kind,
            tr.len(),
            tr.iter().map(|s| s.f.frames()).sum::<usize>(),
            va.len(),
            checkpoint.display()
        );
    }
    let (_, s) = run(&spec, &tr, &va, &a.out, a.resume.is_some(), a.quiet, "train")?;
    if a.json {
        println!("{}", summary_json(&s, &spec));
    } else {
        println!(
            "trained {} {}: {} epochs (best: epoch {}), best validation loss {:.5} (holding the last pose: {:.5}), {:.1} s, {:.0} frames/s, stopped: {:?}\nmodel: {}",
            spec.variant,
            spec.kind,
            s.epochs,
            s.best_epoch,
            s.best_val_loss,
            s.hold_pose_val_loss,
            s.elapsed.as_secs_f64(),
            s.frames_per_sec,
            s.stop,
            a.out.display()
        );
    }
    Ok(())
}

/// Checks the model's and the checkpoint's paths before anything runs (a bad
/// `--out` was found when the trained model was saved, a bad checkpoint
/// path after the first epoch), and that they are two files: a model saved
/// over the checkpoint of a run stopped by `--time-limit` left nothing to
/// resume from; nor is either one of the run's inputs (`--init M --out M`
/// replaced the model it started from). The checkpoint is named by where
/// its path came from.
fn check_outputs(a: &crate::TrainArgs, checkpoint: &Path, from: &CheckpointFrom) -> Result<(), String> {
    crate::outputs::check_file("--out", &a.out)?;
    match from {
        // Beside `--out`, whose directory is there: a directory in its way
        // is all that can be wrong with it.
        CheckpointFrom::Out(_) if checkpoint.is_dir() => {
            return Err(format!(
                "{}: is a directory; move it away, or name another checkpoint file with --checkpoint FILE",
                from.name(checkpoint)
            ));
        }
        CheckpointFrom::Out(_) => {}
        CheckpointFrom::Resume => crate::outputs::check_file("--resume", checkpoint)?,
        CheckpointFrom::Checkpoint | CheckpointFrom::Command => crate::outputs::check_file("--checkpoint", checkpoint)?,
    }
    if crate::outputs::same_file(&a.out, checkpoint) {
        let (source, fix) = match from {
            CheckpointFrom::Out(_) => (
                "by default --out with extension .ckpt, here --out itself".to_string(),
                "name another checkpoint with --checkpoint FILE",
            ),
            CheckpointFrom::Resume => (from.name(checkpoint), "--resume another file"),
            CheckpointFrom::Checkpoint | CheckpointFrom::Command => {
                (from.name(checkpoint), "--checkpoint another file")
            }
        };
        return Err(format!(
            "--out {}: is also the run's checkpoint ({source}), which the model would replace (a stopped run could not resume); give the model another file name, or {fix}",
            a.out.display(),
        ));
    }
    // Nor one of the run's inputs (the checkpoint it resumes from is its own).
    use crate::outputs::Input;
    let mut inputs: Vec<Input> = a.sessions.iter().map(|d| Input::sessions("--sessions", d)).collect();
    inputs.extend(a.val.iter().flatten().map(|d| Input::sessions("--val", d)));
    inputs.extend(a.init.as_deref().map(|m| Input::file("model --init", m)));
    crate::outputs::not_an_input("--out", &a.out, &inputs)?;
    let given = match from {
        CheckpointFrom::Resume => "--resume",
        CheckpointFrom::Checkpoint | CheckpointFrom::Command => "--checkpoint",
        CheckpointFrom::Out(_) => "--checkpoint (by default OUT.ckpt)",
    };
    crate::outputs::not_an_input(given, checkpoint, &inputs)?;
    // Nor another file (a trained model, notes) that the first checkpoint
    // would replace; a checkpoint of an earlier run is there to be replaced.
    if !matches!(from, CheckpointFrom::Resume) && checkpoint.is_file() && !dram_train::is_checkpoint(checkpoint) {
        return Err(format!(
            "{}: exists and is not a training checkpoint (a trained model?), which the run's first checkpoint would replace; move it away, or name another checkpoint file with --checkpoint FILE",
            from.name(checkpoint)
        ));
    }
    Ok(())
}

/// With `--recipe NAME`, an error unless the sessions (of one frame rate,
/// after `check_consistent`) are at the recipe's frame rate.
pub(crate) fn check_recipe_fps(recipe: Option<&str>, sessions: &[Opened]) -> Result<(), String> {
    let (Some(name), Some(first)) = (recipe, sessions.first()) else { return Ok(()) };
    let r = crate::recipe::find(name).ok_or_else(|| format!("--recipe {name}: no such recipe"))?;
    r.check_fps(first.fps(), &first.dir.display().to_string())
}

/// `MODEL.safetensors` -> `MODEL.ckpt`.
pub(crate) fn checkpoint_path(out: &Path) -> PathBuf {
    out.with_extension("ckpt")
}

/// The loss penalty named on the command line (`--loss`, `--loss-scale`).
pub(crate) fn penalty(name: &str, scale: f64) -> Result<dram_train::Penalty, String> {
    let p = match name {
        "l2" | "mse" => dram_train::Penalty::L2,
        "pseudo-huber" | "huber" => dram_train::Penalty::PseudoHuber { scale },
        other => return Err(format!("unknown --loss {other:?}; expected l2 or pseudo-huber")),
    };
    p.check().map_err(|e| format!("--loss-scale: {e}"))?;
    Ok(p)
}

/// `--delta-free-joints NAME[=SHARE],...` (empty: none); the entries are
/// parsed and checked against the model's joints by the trainer.
pub(crate) fn joint_names(spec: &str) -> Vec<String> {
    spec.split(',').map(str::trim).filter(|s| !s.is_empty()).map(str::to_string).collect()
}

/// `--joint-weights NAME=W,NAME=W,...` (empty: none).
pub(crate) fn joint_weights(spec: &str) -> Result<Vec<(String, f64)>, String> {
    let spec = spec.trim();
    if spec.is_empty() {
        return Ok(Vec::new());
    }
    spec.split(',')
        .map(|item| {
            let (name, w) = item
                .split_once('=')
                .ok_or_else(|| format!("--joint-weights: {item:?} is not NAME=WEIGHT (e.g. head=4,neck=4)"))?;
            let w: f64 =
                w.trim().parse().map_err(|_| format!("--joint-weights: weight {w:?} of {name:?} is not a number"))?;
            Ok((name.trim().to_string(), w))
        })
        .collect()
}

/// The objective named on the command line.
pub(crate) fn objective(name: &str, prob: f64, steps: usize, ramp: usize) -> Result<dram_train::Objective, String> {
    match name {
        "teacher" | "teacher-forced" => Ok(dram_train::Objective::TeacherForced),
        "scheduled" | "scheduled-sampling" => {
            Ok(dram_train::Objective::ScheduledSampling { max_prob: prob, ramp_epochs: ramp })
        }
        "rollout" => Ok(dram_train::Objective::Rollout { max_steps: steps, ramp_epochs: ramp }),
        other => Err(format!("unknown objective {other:?}; expected teacher, scheduled or rollout")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use EventType::{Nod, PostureShift};

    #[test]
    fn reaction_weights_parse_one_number_or_per_type() {
        let w = |s: &str| ReactionWeights::parse(s).map(|r| (r.weight(Nod), r.weight(PostureShift), r.is_plain()));
        assert_eq!(w("1"), Ok((1.0, 1.0, true)));
        assert_eq!(w("20"), Ok((20.0, 20.0, false)));
        assert_eq!(w("0.5"), Ok((0.5, 0.5, false)));
        assert_eq!(w("nod=20,posture_shift=60"), Ok((20.0, 60.0, false)));
        assert_eq!(w(" posture_shift = 60 "), Ok((1.0, 60.0, false)));
        assert_eq!(w("nod=1,posture_shift=1"), Ok((1.0, 1.0, true)));
        for (bad, msg) in [
            ("0", "the weight must be a positive number (1: no weighting), not \"0\""),
            ("-1", "not \"-1\""),
            ("inf", "not \"inf\""),
            ("NaN", "not \"NaN\""),
            ("twenty", "not \"twenty\""),
            ("nod=0", "the weight of nod must be a positive number"),
            ("nod=20,beat=3", "unknown reaction type \"beat\" (types: nod, posture_shift)"),
            ("nod=20,nod=3", "nod is given twice"),
            ("nod=20,posture_shift", "\"posture_shift\" is not type=weight"),
        ] {
            let e = ReactionWeights::parse(bad).unwrap_err();
            assert!(e.starts_with("--reaction-weight: ") && e.contains(msg), "{bad}: {e}");
        }
    }

    #[test]
    fn reaction_weights_json_is_a_number_when_uniform() {
        let j = |s: &str| ReactionWeights::parse(s).unwrap().to_json();
        assert_eq!(j("5"), serde_json::json!(5.0));
        assert_eq!(j("nod=5,posture_shift=5"), serde_json::json!(5.0));
        assert_eq!(j("posture_shift=40"), serde_json::json!("nod=1,posture_shift=40"));
        assert_eq!(j("nod=2.5,posture_shift=40"), serde_json::json!("nod=2.5,posture_shift=40"));
    }
}
