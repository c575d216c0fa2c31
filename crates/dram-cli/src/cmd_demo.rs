//! `dram demo`: the whole pipeline on synthetic conversations, in minutes.
//!
//! Generates conversations (BVH + WAV per person, ground-truth events),
//! imports them (WAV -> eGeMAPS features, BVH -> quaternions), trains
//! DRAM-TCN and the key baselines, evaluates them autoregressively on the
//! held-out sessions, renders a player, and prints a short table and the
//! paths of what it wrote.

use crate::cmd_table::{TableSpec, run_all, write_tables};
use crate::sessions::{Opened, load, open_all};
use dram_data::import::{ImportOptions, ImportSource, import_dataset};
use dram_data::synth::{SynthConfig, generate};
use dram_eval::EvalMode;
use dram_model::{Kind, Preset, Variant};
use std::path::{Path, PathBuf};

pub(crate) fn main(a: &crate::DemoArgs) -> Result<(), String> {
    let out = &a.out;
    // 30 fps by default: there the models that read their own pose stay
    // stable when they run freely at this budget (at 90 fps, with the paper's
    // recipe, two of its five drift away within a minute).
    let fps = a.fps.unwrap_or(if a.paper_recipe { 90.0 } else { 30.0 });
    if !(fps.is_finite() && fps > 0.0) {
        return Err(format!("--fps {fps}: expected a positive frame rate"));
    }
    crate::outputs::check_dir("--out", out)?;
    let made = DemoDir::new(out, a.force)?;
    run(a, fps).map_err(|e| {
        if crate::interrupt::interrupted() {
            let back = if made.old.is_some() { ", and the earlier demo put back" } else { "" };
            format!("{}; the demo's partial output removed{back}", crate::interrupt::describe(e))
        } else {
            e
        }
    })?;
    made.keep();
    Ok(())
}

/// The demo itself, into `a.out` (made by [`DemoDir::new`]).
fn run(a: &crate::DemoArgs, fps: f64) -> Result<(), String> {
    let out = &a.out;
    let t0 = std::time::Instant::now();
    let say = |m: &str| {
        if !a.quiet {
            eprintln!("[{:>5.1} s] {m}", t0.elapsed().as_secs_f64());
        }
    };
    // 1. Conversations.
    let (sessions, minutes) = if a.quick { (4, 1.0) } else { (8, 2.0) };
    let synth_dir = out.join("synth");
    let cfg = SynthConfig { seed: a.seed, sessions, minutes, ..SynthConfig::default() };
    say(&format!(
        "generating {sessions} conversations of {minutes} min (one avatar, {} interlocutors)",
        cfg.interlocutors
    ));
    let sr = generate(&cfg, &synth_dir).map_err(|e| e.to_string())?;
    crate::interrupt::check()?;
    // 2. Import.
    let data = out.join("data");
    say(&format!("importing: WAV -> 25 eGeMAPS descriptors, BVH -> 12 joint quaternions at {fps} fps"));
    let mut io = ImportOptions::new(ImportSource::Directory(synth_dir.clone()), &data);
    io.fps = fps;
    io.split.seed = a.seed;
    // Two held-out sessions, so the swap test has another take's interlocutor.
    io.split.test_fraction = 0.25;
    let ir =
        import_dataset(&io, &crate::cmd_data::Interruptible(&crate::cmd_data::Egemaps)).map_err(|e| e.to_string())?;
    crate::interrupt::check()?;
    let (all, split) = open_all(std::slice::from_ref(&data))?;
    let split = split.ok_or("import wrote no split")?;
    let (test, rest): (Vec<_>, Vec<_>) = all.into_iter().partition(|s| split.test.contains(&s.name));
    say(&format!(
        "{} sessions: {} train, {} validation, {} test",
        ir.sessions.len(),
        split.train.len(),
        split.validation.len(),
        split.test.len()
    ));
    // 3-4. Train and evaluate DRAM-TCN and the key baselines.
    let kinds = vec![Kind::HumanMonadic, Kind::AvatarMonadic, Kind::EarlyFusion, Kind::DramNoAttention, Kind::Dram];
    let spec = TableSpec {
        preset: if a.quick { Preset::Tiny } else { Preset::Small },
        steps: if a.quick { 40 } else { 240 },
        steps_per_epoch: if a.quick { 10 } else { 30 },
        patience: dram_train::TrainConfig::default().patience,
        seed: a.seed,
        residual: false,
        objective: dram_train::Objective::TeacherForced,
        // The perturbations of `--recipe react` (noise and a constant offset
        // on the recorded previous pose), which keep the free runs stable.
        input_noise: if a.paper_recipe { 0.0 } else { 10.0 },
        input_offset: if a.paper_recipe { 0.0 } else { 3.0 },
        zm_offset: 0.0,
        // And its weights: f_m's own loss, the delta penalty outside the
        // reactions and the emphasis of the reaction windows (measured on
        // seeds 0-7: DRAM's AUC of mean(delta) 0.59-0.72 where without them
        // it was 0.27-0.62, at or below chance; every model still below
        // holding the last pose at 60 s, the closest 4.1 against 4.7 deg).
        monadic_weight: if a.paper_recipe { 0.0 } else { 1.0 },
        delta_weight: if a.paper_recipe { 0.0 } else { 1.2 },
        delta_outside_reactions: !a.paper_recipe,
        delta_free_joints: Vec::new(),
        penalty: dram_train::Penalty::L2,
        joint_weights: Vec::new(),
        val_free_run: 0.0,
        warmup: 0,
        // An average of the weights over the last ~20 of the 240 steps
        // (measured on seeds 0-7: every model below holding the last pose
        // at 60 s in all eight, where without it early fusion drifted past
        // it at seed 2, 6.2 against 4.7 deg).
        ema: if a.paper_recipe { 0.0 } else { 0.95 },
        weight_decay: 0.0,
        dropout: 0.0,
        dyadic_weight: 0.0,
        reaction_weight: if a.paper_recipe {
            Default::default()
        } else {
            crate::cmd_train::ReactionWeights::parse("nod=40,posture_shift=70")?
        },
        threads: 0,
        kinds,
        variants: vec![Variant::Tcn],
        window: if a.quick { 96 } else { 192 },
        batch: if a.quick { 16 } else { 32 },
        recipe: None,
    };
    say(&format!(
        "training {} TCN models ({:?} sizes, {} steps each{}), then evaluating them on the test sessions",
        spec.kinds.len(),
        spec.preset,
        spec.steps,
        if spec.input_noise > 0.0 {
            ", noise and an offset on the recorded previous pose, the weights of --recipe react"
        } else {
            ", MODEL.md's recipe"
        }
    ));
    let tref: Vec<&Opened> = test.iter().collect();
    let done = run_all(&spec, &rest, Some(&split.validation), &tref, None, out, a.quiet)?;
    write_tables(&done, out, None)?;
    // 5. The player of the first test session, forecast by DRAM.
    let dram = done.iter().find(|d| d.kind == Kind::Dram).ok_or("DRAM was not trained")?;
    crate::interrupt::check()?;
    let model = dram_model::Model::load(&dram.path).map_err(|e| e.to_string())?.model;
    let player = out.join("player.html");
    let seed = model.config().fps.round() as usize;
    crate::cmd_render::render(
        &model,
        1,
        &load(&test[0].dir)?,
        seed,
        &player,
        None,
        Some(&out.join("strip.svg")),
        true,
    )?;
    say("done");
    // 6. The short table.
    println!(
        "\nAutoregressive forecasts of {} held-out session(s), {} min in all (the paper's setting):\n",
        test.len(),
        test.iter().map(|s| s.f.frames()).sum::<usize>() as f64 / fps / 60.0
    );
    println!("| model | APE avg (cm) | head APE (cm) | REACT swap | AUC mean(delta) | drift 60 s (deg) |");
    println!("|---|---|---|---|---|---|");
    // The mean joint angle error over the first 60 s of the free runs, and
    // holding the last pose's over the same frames (the same for every
    // model: the seeds and sessions are the same).
    let at_60 = |d: &crate::cmd_table::Done| {
        d.eval.drift.as_ref().and_then(|r| r.horizon(60.0)).map(|h| (h.model.mean_angle_deg, h.hold.mean_angle_deg))
    };
    let deg = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.2}"));
    for d in &done {
        let m = d.eval.eval.mode(EvalMode::Autoregressive);
        let ape = m.map_or(f64::NAN, |m| m.pooled.ape.avg_cm);
        let head = m.and_then(|m| m.pooled.ape.group(dram_data::skeleton::Group::Head)).unwrap_or(f64::NAN);
        let r = d.eval.reaction.as_ref();
        let swap = r.and_then(|r| r.overall.swap).map_or("-".into(), |v| format!("{v:.2}"));
        let auc = r.and_then(|r| r.overall.auc.as_ref()).and_then(|a| a.auc).map_or("-".into(), |v| format!("{v:.2}"));
        let drift = deg(at_60(d).map(|h| h.0));
        println!("| {} | {ape:.2} | {head:.2} | {swap} | {auc} | {drift} |", d.kind.label());
    }
    println!("| Hold the last pose | - | - | - | - | {} |", deg(done.first().and_then(at_60).map(|h| h.1)));
    println!("\nwrote:");
    for (what, p) in [
        ("synthetic conversations", synth_dir.as_path()),
        ("feature sessions", data.as_path()),
        ("trained models", &out.join("models")),
        ("Table 1 (Markdown, JSON)", &out.join("table.md")),
        ("Figure 6", &out.join("pck.svg")),
        ("player (open in a browser)", player.as_path()),
        ("key frames", &out.join("strip.svg")),
    ] {
        println!("  {:<28} {}", what, p.display());
    }
    println!(
        "({:.0} s in all; {} takes, {:.0} min of conversation)",
        t0.elapsed().as_secs_f64(),
        sr.takes.len(),
        sr.seconds / 60.0
    );
    Ok(())
}

/// The demo's output directory while the demo runs. Dropped before
/// [`DemoDir::keep`] (the demo failed), it removes what the demo wrote and
/// puts back the earlier demo that `--force` replaces, which is only moved
/// aside (to `<out>.replaced-<pid>`) until the new one is complete: a demo
/// that failed midway lost the earlier one and left half of its own, which
/// a second `--force` refused to replace when `data/` was not written yet.
#[derive(Debug)]
struct DemoDir {
    out: PathBuf,
    /// The earlier demo, moved aside.
    old: Option<PathBuf>,
    /// `out` was an empty directory before.
    was_empty: bool,
    kept: bool,
}

impl DemoDir {
    /// Makes `out` an empty directory: creates it, or with `force` moves an
    /// earlier demo's output aside (a directory holding anything else is
    /// refused).
    fn new(out: &Path, force: bool) -> Result<DemoDir, String> {
        // The guard is made only once the directory is the demo's: one
        // dropped on an error here would remove what it refused to touch.
        let made =
            |old: Option<PathBuf>, was_empty: bool| DemoDir { out: out.to_path_buf(), old, was_empty, kept: false };
        if !out.exists() {
            std::fs::create_dir_all(out).map_err(|e| format!("--out {}: {e}", out.display()))?;
            return Ok(made(None, false));
        }
        if std::fs::read_dir(out).map_err(|e| format!("{}: {e}", out.display()))?.next().is_none() {
            return Ok(made(None, true));
        }
        if !force {
            return Err(format!(
                "{} exists and is not empty; choose another directory with --out, or pass --force to replace it",
                out.display()
            ));
        }
        refuse_to_replace(out)?;
        let full = out.canonicalize().map_err(|e| format!("{}: {e}", out.display()))?;
        let name = full.file_name().map_or_else(|| "dram-demo".into(), |n| n.to_string_lossy().into_owned());
        let aside = full.with_file_name(format!("{name}.replaced-{}", std::process::id()));
        std::fs::rename(&full, &aside).map_err(|e| format!("{}: not moved aside to replace it: {e}", out.display()))?;
        if let Err(e) = std::fs::create_dir(out) {
            let _ = std::fs::rename(&aside, &full);
            return Err(format!("--out {}: {e}", out.display()));
        }
        Ok(made(Some(aside), false))
    }

    /// The demo succeeded: its outputs stay and the earlier demo goes.
    fn keep(mut self) {
        self.kept = true;
        if let Some(old) = &self.old
            && let Err(e) = std::fs::remove_dir_all(old)
        {
            eprintln!("dram: warning: {}: the earlier demo, moved aside, not removed: {e}", old.display());
        }
    }
}

impl Drop for DemoDir {
    fn drop(&mut self) {
        if self.kept {
            return;
        }
        // Everything in it is the demo's: it was empty, or made here.
        if self.was_empty {
            if let Ok(entries) = std::fs::read_dir(&self.out) {
                for e in entries.flatten() {
                    let p = e.path();
                    let dir = e.file_type().is_ok_and(|t| t.is_dir());
                    let _ = if dir { std::fs::remove_dir_all(&p) } else { std::fs::remove_file(&p) };
                }
            }
            return;
        }
        let _ = std::fs::remove_dir_all(&self.out);
        if let Some(old) = &self.old
            && let Err(e) = std::fs::rename(old, &self.out)
        {
            eprintln!("dram: warning: the earlier demo is at {}, not put back: {e}", old.display());
        }
    }
}

/// `--force` replaces a directory only if it is an earlier demo's (it
/// holds `synth/` and `data/`) and not the working directory or one of its
/// ancestors: `--out . --force` emptied the directory it was run in.
fn refuse_to_replace(out: &Path) -> Result<(), String> {
    let full = out.canonicalize().map_err(|e| format!("{}: {e}", out.display()))?;
    if let Ok(cwd) = std::env::current_dir().and_then(|c| c.canonicalize())
        && cwd.starts_with(&full)
    {
        return Err(format!(
            "{}: --force will not replace the working directory or one that holds it; choose another --out",
            out.display()
        ));
    }
    if !(full.join("synth").is_dir() && full.join("data").is_dir()) {
        return Err(format!(
            "{}: not the output of an earlier `dram demo` (no synth/ and data/ in it); --force replaces only such a directory",
            out.display()
        ));
    }
    Ok(())
}
