//! `dram train`: trains one model on feature sessions.

use crate::progress::TrainBar;
use crate::sessions::{Opened, Session, check_consistent, open_all};
use dram_model::{Kind, Model, ModelConfig, Preset, Variant};
use dram_train::{SessionData, TrainConfig, TrainSession, TrainSummary, train};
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
        let src = crate::cmd_forecast::load_model(path)?;
        let unused = model.init_from(&src).map_err(|e| format!("--init {}: {e}", path.display()))?;
        if !quiet && !unused.is_empty() {
            eprintln!("--init {}: {} tensors not used ({})", path.display(), unused.len(), unused.join(", "));
        }
    }
    let emphasis = if spec.cfg.emphasis_weight != 1.0 { reaction_ranges(tr)? } else { vec![Vec::new(); tr.len()] };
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
    let summary = train(&mut model, &ts, &vs, &cfg, resume, &mut bar).map_err(|e| e.to_string())?;
    bar.finish();
    let meta = vec![
        ("dram.train".to_string(), summary_json(&summary, spec).to_string()),
        ("dram.sessions".to_string(), serde_json::json!({"train": tr.iter().map(|s| &s.name).collect::<Vec<_>>(), "validation": va.iter().map(|s| &s.name).collect::<Vec<_>>()}).to_string()),
    ];
    model.save(out, &meta).map_err(|e| e.to_string())?;
    Ok((model, summary))
}

/// `--reaction-weight`, checked.
pub(crate) fn reaction_weight(w: f64) -> Result<f64, String> {
    if w.is_finite() && w > 0.0 {
        Ok(w)
    } else {
        Err(format!("--reaction-weight must be a positive number (1: no weighting), not {w}"))
    }
}

/// The frames of the avatar's annotated reactions to its interlocutor in
/// each of `tr` (the reaction windows that `dram eval` scores: nods and
/// posture shifts of the main agent caused by the interlocutor), for
/// `--reaction-weight`; an error when no session has any.
fn reaction_ranges(tr: &[&Opened]) -> Result<Vec<Vec<std::ops::Range<usize>>>, String> {
    let ev = crate::sessions::EvalSessions::new(tr)?;
    let types = dram_eval::EvalOptions::default().reaction_types;
    let ranges: Vec<Vec<std::ops::Range<usize>>> = (0..tr.len())
        .map(|i| {
            dram_eval::SessionSource::header(&ev, i).reaction_windows(&types).iter().map(|w| w.start..w.end).collect()
        })
        .collect();
    if ranges.iter().all(Vec::is_empty) {
        return Err(format!(
            "--reaction-weight needs annotated reactions (events.json with {} of the main agent caused by the interlocutor), but none of the {} training sessions has any",
            types.iter().map(|t| format!("{t:?}")).collect::<Vec<_>>().join(" or "),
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
    })
}

/// `dram train`.
pub(crate) fn main(a: &crate::TrainArgs) -> Result<(), String> {
    let (all, split_file) = open_all(&a.sessions)?;
    let mut all = all;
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
        Some(sp) if !sp.validation.is_empty() => {
            // Use the dataset's split; its test sessions are left out of training.
            all.retain(|s| !sp.test.contains(&s.name));
            finish(a, &all, Some(&sp.validation))
        }
        _ => finish(a, &all, None),
    }
}

fn finish(a: &crate::TrainArgs, all: &[Opened], val: Option<&[String]>) -> Result<(), String> {
    let (tr, va) = split(all, val, a.seed)?;
    let checkpoint = a.resume.clone().or_else(|| a.checkpoint.clone()).unwrap_or_else(|| checkpoint_path(&a.out));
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
            time_limit: a.time_limit.map(std::time::Duration::from_secs_f64),
            objective: objective(&a.objective, a.sampling_prob, a.rollout_steps, a.ramp_epochs)?,
            input_noise: a.input_noise,
            monadic_weight: a.monadic_weight,
            delta_weight: a.delta_weight,
            dyadic_weight: a.dyadic_weight,
            emphasis_weight: reaction_weight(a.reaction_weight)?,
            penalty: penalty(&a.loss, a.loss_scale)?,
            joint_weights: joint_weights(&a.joint_weights)?,
            val_free_run: a.val_free_run,
            warmup: a.warmup,
            ..TrainConfig::default()
        },
        model_seed: a.seed,
        residual: a.residual,
        init: a.init.clone(),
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
            "trained {} {}: {} epochs (best {} ), best validation loss {:.5} (holding the last pose: {:.5}), {:.1} s, {:.0} frames/s, stopped: {:?}\nmodel: {}",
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
