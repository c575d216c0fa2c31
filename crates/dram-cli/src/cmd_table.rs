//! `dram table`: the paper's experiment. Trains the 14 models (7 kinds x
//! TCN/LSTM) with the same budget and seed, evaluates them autoregressively
//! on the held-out (test) sessions, and writes Table 1 (`table.md`,
//! `table.json`, with paired t-tests against DRAM-TCN), Figure 6 (`pck.svg`)
//! and the reaction table (REACT, swap difference, AUC of `mean(delta)`).
//! Models and evaluations already in the output directory are reused, so an
//! interrupted run resumes where it stopped (an evaluation written by an
//! older dram, without the newest figures, is done again).

use crate::cmd_eval::{FullEval, run as eval_run, write_json};
use crate::cmd_train::{CheckpointFrom, RunSpec, run as train_run, split};
use crate::sessions::{EvalSessions, Opened, Session, check_consistent, open_all};
use dram_eval::{
    DriftReport, EvalMode, EvalReport, ReactionReport, TableEntry, TableOptions, figure6, reaction_table, table1,
};
use dram_model::{Kind, Model, Preset, Variant};
use dram_train::TrainConfig;
use std::path::{Path, PathBuf};

/// The settings every model of a table shares.
#[derive(Debug, Clone)]
pub(crate) struct TableSpec {
    pub(crate) preset: Preset,
    pub(crate) steps: usize,
    pub(crate) steps_per_epoch: usize,
    /// Epochs without validation improvement before a model stops.
    pub(crate) patience: usize,
    pub(crate) seed: u64,
    pub(crate) residual: bool,
    pub(crate) objective: dram_train::Objective,
    pub(crate) input_noise: f64,
    /// `--input-offset` (0: none).
    pub(crate) input_offset: f64,
    /// `--zm-offset` (0: none).
    pub(crate) zm_offset: f64,
    pub(crate) monadic_weight: f64,
    pub(crate) delta_weight: f64,
    /// `--delta-outside-reactions`.
    pub(crate) delta_outside_reactions: bool,
    /// `--delta-free-joints` (empty: none).
    pub(crate) delta_free_joints: Vec<String>,
    pub(crate) dyadic_weight: f64,
    /// `--reaction-weight` (1: none).
    pub(crate) reaction_weight: crate::cmd_train::ReactionWeights,
    pub(crate) penalty: dram_train::Penalty,
    pub(crate) joint_weights: Vec<(String, f64)>,
    pub(crate) val_free_run: f64,
    pub(crate) warmup: usize,
    /// `--ema` (0: none).
    pub(crate) ema: f64,
    /// `--weight-decay` (0: none).
    pub(crate) weight_decay: f64,
    /// `--dropout` (0: none).
    pub(crate) dropout: f64,
    pub(crate) threads: usize,
    pub(crate) kinds: Vec<Kind>,
    pub(crate) variants: Vec<Variant>,
    pub(crate) window: usize,
    pub(crate) batch: usize,
    /// `--recipe`, recorded in each model's training summary (its options
    /// are in the fields above; the table's settings do not name it).
    pub(crate) recipe: Option<String>,
}

impl TableSpec {
    fn json(&self) -> serde_json::Value {
        let mut v = serde_json::json!({
            "preset": format!("{:?}", self.preset), "steps": self.steps, "steps_per_epoch": self.steps_per_epoch, "seed": self.seed,
            "residual": self.residual, "objective": self.objective.describe(), "input_noise": self.input_noise, "monadic_weight": self.monadic_weight, "delta_weight": self.delta_weight, "window": self.window, "batch": self.batch,
        });
        // Only when set, so tables made before the option resume.
        if self.delta_outside_reactions {
            v["delta_outside_reactions"] = serde_json::json!(true);
        }
        if !self.delta_free_joints.is_empty() {
            v["delta_free_joints"] = serde_json::json!(self.delta_free_joints);
        }
        if self.input_offset > 0.0 {
            v["input_offset"] = serde_json::json!(self.input_offset);
        }
        if self.zm_offset > 0.0 {
            v["zm_offset"] = serde_json::json!(self.zm_offset);
        }
        if self.dyadic_weight > 0.0 {
            v["dyadic_weight"] = serde_json::json!(self.dyadic_weight);
        }
        if self.penalty != dram_train::Penalty::L2 {
            v["penalty"] = serde_json::json!(self.penalty.describe());
        }
        if !self.joint_weights.is_empty() {
            v["joint_weights"] = serde_json::json!(self.joint_weights);
        }
        if self.val_free_run > 0.0 {
            v["val_free_run"] = serde_json::json!(self.val_free_run);
        }
        if self.warmup > 0 {
            v["warmup"] = serde_json::json!(self.warmup);
        }
        if self.ema > 0.0 {
            v["ema"] = serde_json::json!(self.ema);
        }
        if self.weight_decay > 0.0 {
            v["weight_decay"] = serde_json::json!(self.weight_decay);
        }
        if self.dropout > 0.0 {
            v["dropout"] = serde_json::json!(self.dropout);
        }
        if self.patience != TrainConfig::default().patience {
            v["patience"] = serde_json::json!(self.patience);
        }
        if !self.reaction_weight.is_plain() {
            v["reaction_weight"] = self.reaction_weight.to_json();
        }
        v
    }

    fn run_spec(&self, kind: Kind, variant: Variant, checkpoint: PathBuf) -> RunSpec {
        let per = self.steps_per_epoch.max(1);
        RunSpec {
            kind,
            variant,
            preset: self.preset,
            cfg: TrainConfig {
                epochs: self.steps.div_ceil(per).max(1),
                steps_per_epoch: per,
                patience: self.patience,
                batch: self.batch,
                window: self.window,
                seed: self.seed,
                threads: self.threads,
                checkpoint: Some(checkpoint),
                objective: self.objective,
                input_noise: self.input_noise,
                input_offset: self.input_offset,
                zm_offset: self.zm_offset,
                monadic_weight: self.monadic_weight,
                delta_weight: self.delta_weight,
                delta_outside_reactions: self.delta_outside_reactions,
                delta_free_joints: self.delta_free_joints.clone(),
                dyadic_weight: self.dyadic_weight,
                penalty: self.penalty,
                joint_weights: self.joint_weights.clone(),
                val_free_run: self.val_free_run,
                warmup: self.warmup,
                ema: self.ema,
                weight_decay: self.weight_decay,
                dropout: self.dropout,
                ..TrainConfig::default()
            },
            model_seed: self.seed,
            residual: self.residual && kind.reads_avatar_pose(),
            init: None,
            reaction: self.reaction_weight.clone(),
            recipe: self.recipe.clone(),
            table: None,
            checkpoint_from: CheckpointFrom::Command,
        }
    }
}

/// A fingerprint of the sessions a table trains on: per session (by name)
/// its name, and of each of its files the length and an FNV-1a hash of the
/// first 64 KiB (of `meta.json` less its `source` paths, so that a dataset
/// moved elsewhere keeps it). Two datasets of the same shape (names, frame
/// counts) from other recordings differ in it.
fn data_fingerprint(sessions: &[Opened]) -> Result<serde_json::Value, String> {
    use std::io::Read;
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h = (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3);
        }
    };
    let mut sorted: Vec<&Opened> = sessions.iter().collect();
    sorted.sort_by(|a, b| a.name.cmp(&b.name));
    for s in &sorted {
        eat(s.name.as_bytes());
        let mut files: Vec<std::path::PathBuf> = std::fs::read_dir(s.dir())
            .map_err(|e| format!("{}: {e}", s.dir().display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_file() && !p.file_name().is_some_and(|n| n.to_string_lossy().starts_with('.')))
            .collect();
        files.sort();
        for f in files {
            let mut file = std::fs::File::open(&f).map_err(|e| format!("{}: {e}", f.display()))?;
            let len = file.metadata().map_err(|e| format!("{}: {e}", f.display()))?.len();
            eat(f.file_name().map(|n| n.as_encoded_bytes()).unwrap_or_default());
            let meta = f.file_name().is_some_and(|n| n == "meta.json");
            if !meta {
                eat(&len.to_le_bytes());
            }
            let mut head = Vec::new();
            file.by_ref().take(1 << 16).read_to_end(&mut head).map_err(|e| format!("{}: {e}", f.display()))?;
            if meta {
                // Without `source`: the paths of the recordings it was
                // imported from (a dataset moved elsewhere is the same data).
                if let Ok(mut v) = serde_json::from_slice::<serde_json::Value>(&head) {
                    if let Some(o) = v.as_object_mut() {
                        o.remove("source");
                    }
                    head = v.to_string().into_bytes();
                }
            }
            eat(&head);
        }
    }
    Ok(serde_json::json!({ "sessions": sessions.len(), "hash": format!("{h:016x}") }))
}

/// Whether a saved evaluation scored exactly the sessions of `test` (names
/// and frame counts) in each of its modes.
fn scored_sessions_are(e: &FullEval, test: &EvalSessions<'_>) -> bool {
    let mut want = test.names_and_frames();
    want.sort();
    e.eval.modes.iter().all(|m| {
        let mut have: Vec<(&str, usize)> = m.sessions.iter().map(|s| (s.session.as_str(), s.frames)).collect();
        have.sort();
        have == want
    })
}

/// One trained and evaluated model of the table.
pub(crate) struct Done {
    pub(crate) kind: Kind,
    pub(crate) variant: Variant,
    pub(crate) path: PathBuf,
    pub(crate) eval: FullEval,
    pub(crate) train: serde_json::Value,
}

fn name(kind: Kind, variant: Variant) -> String {
    format!("{}_{}", kind.name(), variant.name())
}

/// The settings that differ between a table's `settings.json` (`have`) and
/// this run's (`want`), key by key, each named by its `dram table` option:
/// `--budget (steps): 2000 there, 1200 here`.
fn settings_differences(have: &serde_json::Value, want: &serde_json::Value) -> String {
    let (Some(h), Some(w)) = (have.as_object(), want.as_object()) else {
        return format!("there {have}, here {want}");
    };
    let mut keys: Vec<&String> = h.keys().chain(w.keys()).collect();
    keys.sort();
    keys.dedup();
    let show = |v: Option<&serde_json::Value>| v.map_or("unset".to_string(), |v| v.to_string());
    keys.into_iter()
        .filter(|k| h.get(*k) != w.get(*k))
        .map(|k| {
            let flag = match k.as_str() {
                "steps" => "--budget (steps)".to_string(),
                "penalty" => "--loss / --loss-scale (penalty)".to_string(),
                "objective" => {
                    "--objective / --sampling-prob / --rollout-steps / --ramp-epochs (objective)".to_string()
                }
                k => format!("--{}", k.replace('_', "-")),
            };
            format!("{flag}: {} there, {} here", show(h.get(k)), show(w.get(k)))
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// Trains (or reuses) and evaluates every model of `spec`; `test` at the
/// training sessions' rate (`drawn` `None`, evaluations in `evals/`) or at
/// `drawn.ratio` times it (in `evals_at{fps}fps/`).
pub(crate) fn run_all(
    spec: &TableSpec,
    all: &[Opened],
    val: Option<&[String]>,
    test: &[&Opened],
    drawn: Option<Drawn>,
    out: &Path,
    quiet: bool,
) -> Result<Vec<Done>, String> {
    let (tr, va) = split(all, val, spec.seed)?;
    // The test sessions' headers and events, read once for every model.
    let test = EvalSessions::new(test)?;
    let models = out.join("models");
    let evals = out.join(format!("evals{}", Drawn::suffix_of(drawn)));
    for d in [&models, &evals] {
        std::fs::create_dir_all(d).map_err(|e| format!("{}: {e}", d.display()))?;
    }
    let settings = out.join("settings.json");
    let mut want = spec.json();
    // The data as well: a table directory made from other recordings of
    // the same shape reused all 14 models in silence.
    if let Some(o) = want.as_object_mut() {
        o.insert("data".into(), data_fingerprint(all)?);
    }
    // Recorded once the first model is trained or reused: recorded before,
    // a run that failed first (on a setting training refuses, say) left its
    // settings, and the run with the setting mended was refused as a table
    // "made with other settings".
    let mut record_settings = !settings.exists();
    if !record_settings {
        let text = std::fs::read(&settings).map_err(|e| format!("{}: {e}", settings.display()))?;
        let have: serde_json::Value =
            serde_json::from_slice(&text).map_err(|e| format!("{}: {e}", settings.display()))?;
        if have != want {
            return Err(format!(
                "{} holds a table made with other settings ({}); use the same settings, another --out, or delete it to start over",
                out.display(),
                settings_differences(&have, &want)
            ));
        }
    }
    let jobs: Vec<(Kind, Variant)> =
        spec.variants.iter().flat_map(|&v| spec.kinds.iter().map(move |&k| (k, v))).collect();
    let t0 = std::time::Instant::now();
    let mut done = Vec::new();
    for (i, &(kind, variant)) in jobs.iter().enumerate() {
        // Ctrl-C: the models trained so far (and a checkpoint of the one
        // cut short) stay, for a run again to resume from.
        crate::interrupt::check().map_err(|e| table_interrupted(e, i, jobs.len()))?;
        let stem = name(kind, variant);
        let path = models.join(format!("{stem}.safetensors"));
        let eval_path = evals.join(format!("{stem}.json"));
        let label = format!("[{}/{}] {variant} {kind}", i + 1, jobs.len());
        let reused = path.exists();
        let (model, train_info) = if reused {
            let l = Model::load(&path).map_err(|e| e.to_string())?;
            // Only a model this table's settings and data trained (one
            // left by a table whose settings.json was deleted, or by
            // `dram train`, was reused as if it were).
            let record = l.metadata.iter().find(|(k, _)| k == "dram.table").map(|(_, v)| v.as_str());
            let record: Option<serde_json::Value> = record.and_then(|v| serde_json::from_str(v).ok());
            if record.as_ref() != Some(&want) {
                let why = match &record {
                    None => "it records no table settings (trained by `dram train`, or by a dram before 2026-12-25)"
                        .to_string(),
                    Some(r) => settings_differences(r, &want),
                };
                return Err(format!(
                    "{} was not trained by this table's settings and data ({why}); delete it to train it again, or use another --out",
                    path.display()
                ));
            }
            let info = l
                .metadata
                .iter()
                .find(|(k, _)| k == "dram.train")
                .and_then(|(_, v)| serde_json::from_str(v).ok())
                .unwrap_or(serde_json::Value::Null);
            if !quiet {
                eprintln!("{label}: reusing {}", path.display());
            }
            (l.model, info)
        } else {
            let rs = RunSpec {
                table: Some(want.to_string()),
                ..spec.run_spec(kind, variant, models.join(format!("{stem}.ckpt")))
            };
            let (m, s) = train_run(&rs, &tr, &va, &path, true, quiet, &label)?;
            let _ = std::fs::remove_file(models.join(format!("{stem}.ckpt")));
            (m, crate::cmd_train::summary_json(&s, &rs))
        };
        if record_settings {
            write_json(&settings, &want)?;
            record_settings = false;
        }
        // An evaluation is kept only for a model kept (a model trained
        // again gets one of its own) and of exactly these test sessions.
        let kept = if reused && eval_path.exists() {
            let text = std::fs::read(&eval_path).map_err(|e| format!("{}: {e}", eval_path.display()))?;
            let v: serde_json::Value =
                serde_json::from_slice(&text).map_err(|e| format!("{}: {e}", eval_path.display()))?;
            let parse = |key: &str| v.get(key).cloned().unwrap_or(serde_json::Value::Null);
            let e = FullEval {
                eval: serde_json::from_value::<EvalReport>(parse("eval"))
                    .map_err(|e| format!("{}: {e}", eval_path.display()))?,
                drift: serde_json::from_value::<Option<DriftReport>>(parse("drift"))
                    .map_err(|e| format!("{}: {e}", eval_path.display()))?,
                reaction: serde_json::from_value::<Option<ReactionReport>>(parse("reaction"))
                    .map_err(|e| format!("{}: {e}", eval_path.display()))?,
            };
            // An evaluation by an older `dram eval` lacks the newest figures
            // (the constant offsets, whose absence marks it): the table's
            // columns would be empty, so it is done again.
            let current = e.eval.modes.iter().all(|m| m.pooled.ape.avg_offset_free_cm.is_some());
            if !current && !quiet {
                eprintln!(
                    "{label}: {} was written by an older dram (no constant offsets); evaluating again",
                    eval_path.display()
                );
            }
            let same = scored_sessions_are(&e, &test);
            if current && !same && !quiet {
                eprintln!("{label}: {} scored other test sessions; evaluating again", eval_path.display());
            }
            (current && same).then_some(e)
        } else {
            None
        };
        let eval = if let Some(e) = kept {
            e
        } else {
            crate::interrupt::check().map_err(|e| table_interrupted(e, i + 1, jobs.len()))?;
            // Per-block errors (what the paired tests need), not per-frame:
            // memory and the evaluation files do not grow with the test split.
            let e = eval_run(&model, &test, drawn.map_or(1, |d| d.ratio), 1.0, true, true, true, false)?;
            write_json(&eval_path, &crate::cmd_eval::to_json(&e, false))?;
            e
        };
        if !quiet {
            let ar = eval.eval.mode(EvalMode::Autoregressive).map(|m| m.pooled.ape.avg_cm).unwrap_or(f64::NAN);
            eprintln!("{label}: autoregressive APE {ar:.2} cm ({:.0} s so far)", t0.elapsed().as_secs_f64());
        }
        done.push(Done { kind, variant, path, eval, train: train_info });
    }
    Ok(done)
}

/// The error of a table run stopped by Ctrl-C or SIGTERM with `trained`
/// of its `all` models trained.
fn table_interrupted(e: String, trained: usize, all: usize) -> String {
    format!(
        "{e} after {trained} of {all} models; they stay in models/ (as does the checkpoint of one cut short): the same command again resumes"
    )
}

/// A table scored on sessions at `fps`, `ratio` times its models'
/// `model_fps`, each forecast drawn between the model's frames
/// (`dram_eval::ClockedForecaster`). `None` where one is expected: scored
/// at the training rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Drawn {
    pub(crate) model_fps: f64,
    pub(crate) fps: f64,
    pub(crate) ratio: usize,
}

impl Drawn {
    /// The file-name suffix of the tables and evaluations: `_at90fps`, or
    /// none at the training rate.
    fn suffix_of(drawn: Option<Drawn>) -> String {
        drawn.map_or(String::new(), |d| format!("_at{}fps", d.fps))
    }
}

/// The kinds whose curves Figure 6 draws: a table with one of them of a
/// variant draws that variant's figure.
fn in_figure(kind: Kind) -> bool {
    matches!(kind, Kind::EarlyFusion | Kind::DramNoAttention | Kind::Dram)
}

/// The file of Figure 6 for `v`'s models: `pck{suffix}.svg` for the TCNs,
/// `pck_lstm{suffix}.svg` for the LSTMs.
fn figure_file(v: Variant, suffix: &str) -> String {
    if v == Variant::Tcn { format!("pck{suffix}.svg") } else { format!("pck_{}{suffix}.svg", v.name()) }
}

/// The files of the table already in `out` (with `suffix`), by name, as its
/// `table{suffix}.json` names them: its `files`, or, a table written by a
/// dram before it listed them, the figures of the variants of its `models`.
/// Only names a table writes count (no other file of the directory is
/// ever one of them); none if there is no table there or its JSON cannot
/// be read.
fn earlier_outputs(out: &Path, suffix: &str) -> Vec<String> {
    let Ok(text) = std::fs::read(out.join(format!("table{suffix}.json"))) else { return Vec::new() };
    let Ok(v) = serde_json::from_slice::<serde_json::Value>(&text) else { return Vec::new() };
    let mut ours = vec![format!("table{suffix}.md"), format!("table{suffix}.json")];
    ours.extend([Variant::Tcn, Variant::Lstm].map(|v| figure_file(v, suffix)));
    let named: Vec<String> = match v.get("files").and_then(|f| f.as_array()) {
        Some(files) => files.iter().filter_map(|f| f.as_str().map(String::from)).collect(),
        None => {
            let models = v.get("models").and_then(|m| m.as_array()).map(Vec::as_slice).unwrap_or_default();
            [Variant::Tcn, Variant::Lstm]
                .into_iter()
                .filter(|&var| {
                    models.iter().any(|m| {
                        m.get("variant").and_then(|x| x.as_str()) == Some(var.name())
                            && m.get("kind").and_then(|x| x.as_str()).and_then(Kind::from_name).is_some_and(in_figure)
                    })
                })
                .map(|var| figure_file(var, suffix))
                .collect()
        }
    };
    named.into_iter().filter(|n| ours.contains(n)).collect()
}

/// What [`write_tables`] did: the Markdown, the files written, and the
/// files of the table it replaced that it does not write (removed).
pub(crate) struct Written {
    pub(crate) md: String,
    pub(crate) files: Vec<PathBuf>,
    pub(crate) removed: Vec<PathBuf>,
}

/// Writes `table.md`, `table.json` and `pck.svg` (`pck_lstm.svg` for the
/// LSTMs alone) from `done`, or with `drawn`, `table_at{fps}fps.md` and so
/// on; `table.json` names them (`files`). Everything is computed before the
/// first file is written, and if a write fails, the files written are
/// removed again (a figure that failed after `table.md` was written left it
/// beside an earlier run's `table.json` and `pck.svg`). Once all are
/// written, the files the table it replaces named that this one does not
/// write are removed (a table of the TCNs alone, after one of both
/// variants, left `pck_lstm.svg` beside it); the models and evaluations
/// stay, for a later run to resume from.
pub(crate) fn write_tables(done: &[Done], out: &Path, drawn: Option<Drawn>) -> Result<Written, String> {
    let suffix = Drawn::suffix_of(drawn);
    let earlier = earlier_outputs(out, &suffix);
    let entries: Vec<TableEntry<'_>> = done
        .iter()
        .map(|d| TableEntry {
            kind: d.kind,
            variant: d.variant,
            eval: &d.eval.eval,
            reaction: d.eval.reaction.as_ref(),
            drift: d.eval.drift.as_ref(),
        })
        .collect();
    let opts = TableOptions::default();
    let t1 = table1(&entries, &opts).map_err(|e| e.to_string())?;
    let rt = reaction_table(&entries, &opts).map_err(|e| e.to_string())?;
    let mut md = String::from("# Table 1: average position error (cm), autoregressive, held-out sessions");
    if let Some(d) = drawn {
        md += &format!(
            ", at {} fps: the models at {} fps, drawn between their frames (one in {})",
            d.fps, d.model_fps, d.ratio
        );
    }
    md += "\n\n";
    md += &t1.to_markdown();
    md += "\n\n# Reactions, drift and the dyadic attention\n\n";
    md += &rt.to_markdown();
    md += "\n";
    // The files and their contents, in the order they are written.
    let mut files = vec![(out.join(format!("table{suffix}.md")), md.clone())];
    let mut fig = None;
    for v in [Variant::Tcn, Variant::Lstm] {
        if done.iter().any(|d| d.variant == v && in_figure(d.kind)) {
            let f = figure6(&entries, v, EvalMode::Autoregressive).map_err(|e| e.to_string())?;
            files.push((out.join(figure_file(v, &suffix)), f.to_svg()));
            if v == Variant::Tcn || fig.is_none() {
                fig = Some(f.to_json());
            }
        }
    }
    // The files by name, table.json among them (inserted below).
    let json_name = format!("table{suffix}.json");
    let mut names: Vec<String> =
        files.iter().filter_map(|(p, _)| p.file_name().map(|n| n.to_string_lossy().into_owned())).collect();
    names.insert(1, json_name.clone());
    let mut json = serde_json::json!({
        "files": names,
        "table1": t1.to_json(),
        "reactions": rt.to_json(),
        "figure6": fig,
        "models": done.iter().map(|d| serde_json::json!({"kind": d.kind.name(), "variant": d.variant.name(), "model": d.path, "train": d.train})).collect::<Vec<_>>(),
    });
    if let Some(d) = drawn {
        json["fps"] = serde_json::json!(d.fps);
        json["model_fps"] = serde_json::json!(d.model_fps);
    }
    let json = serde_json::to_string_pretty(&json).map_err(|e| e.to_string())?;
    // table.json second: the files written are listed as before (the
    // Markdown, the JSON, then the figures).
    files.insert(1, (out.join(json_name), json));
    let mut o = crate::outputs::Outputs::default();
    for (path, text) in &files {
        o.write(path, |p| dram_model::atomic_write(p, text.as_bytes()).map_err(|e| e.to_string()))?;
    }
    o.keep();
    let mut removed = Vec::new();
    for n in earlier.iter().filter(|n| !names.contains(n)) {
        let p = out.join(n);
        match std::fs::remove_file(&p) {
            Ok(()) => removed.push(p),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => {
                return Err(format!(
                    "{}: a file of the table this run replaced, which the new table does not have, could not be removed ({e}); the new table is written, delete it by hand",
                    p.display()
                ));
            }
        }
    }
    Ok(Written { md, files: files.into_iter().map(|(p, _)| p).collect(), removed })
}

pub(crate) fn main(a: &crate::TableArgs) -> Result<(), String> {
    // Every session is streamed from its files: training reads windows, the
    // evaluation a test session, drift window or probe clip at a time.
    let (mut all, split_file) = open_all(std::slice::from_ref(&a.data))?;
    check_consistent(&all)?;
    crate::cmd_train::check_recipe_fps(a.recipe.as_deref(), &all)?;
    let (val, test_names) = match &split_file {
        Some(sp) if !sp.validation.is_empty() && !sp.test.is_empty() => (Some(sp.validation.clone()), sp.test.clone()),
        _ => {
            return Err(format!(
                "{}: `dram table` needs a dataset with a train/validation/test split (split.json, written by `dram import`)",
                a.data.display()
            ));
        }
    };
    let (test, rest): (Vec<Opened>, Vec<Opened>) = all.drain(..).partition(|s| test_names.contains(&s.name));
    all = rest;
    let drawn = match &a.eval_data {
        None => None,
        Some(dir) => Some(open_eval_data(dir, &a.data, &test)?),
    };
    let spec = TableSpec {
        preset: a.preset.0,
        steps: a.budget,
        steps_per_epoch: a.steps_per_epoch,
        patience: a.patience,
        seed: a.seed,
        residual: a.residual,
        objective: crate::cmd_train::objective(&a.objective, a.sampling_prob, a.rollout_steps, a.ramp_epochs)?,
        input_noise: a.input_noise,
        input_offset: a.input_offset,
        zm_offset: a.zm_offset,
        monadic_weight: a.monadic_weight,
        delta_weight: a.delta_weight,
        delta_outside_reactions: a.delta_outside_reactions,
        delta_free_joints: crate::cmd_train::joint_names(&a.delta_free_joints),
        dyadic_weight: a.dyadic_weight,
        reaction_weight: crate::cmd_train::ReactionWeights::parse(&a.reaction_weight)?,
        penalty: crate::cmd_train::penalty(&a.loss, a.loss_scale)?,
        joint_weights: crate::cmd_train::joint_weights(&a.joint_weights)?,
        val_free_run: a.val_free_run,
        warmup: a.warmup,
        ema: a.ema,
        weight_decay: a.weight_decay,
        dropout: a.dropout,
        threads: a.threads,
        kinds: Kind::ALL.to_vec(),
        variants: a.variants.iter().map(|v| v.0).collect(),
        window: a.window,
        batch: a.batch,
        recipe: a.recipe.clone(),
    };
    let layers = spec.preset.lstm().layers;
    if spec.dropout > 0.0 && spec.variants.contains(&Variant::Lstm) && layers < 2 {
        return Err(format!(
            "--dropout acts between LSTM layers, and the {:?} preset's LSTM has {layers}: use --preset paper, or --variants tcn",
            spec.preset
        ));
    }
    crate::outputs::check_dir("--out", &a.out)?;
    let mut inputs = vec![crate::outputs::Input::sessions("--data", &a.data)];
    inputs.extend(a.eval_data.as_deref().map(|d| crate::outputs::Input::sessions("--eval-data", d)));
    crate::outputs::dir_not_an_input("--out", &a.out, &inputs, false)?;
    std::fs::create_dir_all(&a.out).map_err(|e| format!("--out {}: {e}", a.out.display()))?;
    let t = std::time::Instant::now();
    let (tref, names): (Vec<&Opened>, Option<Drawn>) = match &drawn {
        None => (test.iter().collect(), None),
        Some((sessions, d)) => (sessions.iter().collect(), Some(*d)),
    };
    let done = run_all(&spec, &all, val.as_deref(), &tref, names, &a.out, a.quiet)?;
    let written = write_tables(&done, &a.out, names)?;
    let suffix = Drawn::suffix_of(names);
    if a.json {
        println!("{}", std::fs::read_to_string(a.out.join(format!("table{suffix}.json"))).map_err(|e| e.to_string())?);
    } else {
        println!("{}", written.md);
        let show = |v: &[PathBuf]| v.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ");
        let removed = if written.removed.is_empty() {
            String::new()
        } else {
            format!("; removed {} (the earlier table's, not this one's)", show(&written.removed))
        };
        println!(
            "{} models in {:.0} s; wrote {}{removed}",
            done.len(),
            t.elapsed().as_secs_f64(),
            show(&written.files)
        );
    }
    Ok(())
}

/// `--eval-data DIR`: DIR's copies of the test sessions `test` of `data`
/// (the same names), at a whole multiple of their rate, with their audio
/// dimension and joints; with the rates and their ratio.
fn open_eval_data(dir: &Path, data: &Path, test: &[Opened]) -> Result<(Vec<Opened>, Drawn), String> {
    let (mut all, _) = open_all(&[dir.to_path_buf()])?;
    check_consistent(&all)?;
    let first = test.first().ok_or_else(|| format!("{}: its split has no test sessions", data.display()))?;
    let mut out = Vec::with_capacity(test.len());
    for t in test {
        let i = all.iter().position(|s| s.name == t.name).ok_or_else(|| {
            format!(
                "--eval-data {}: has no session {:?}, one of the test sessions of {}; it must hold the same takes, imported again (e.g. at another --fps)",
                dir.display(),
                t.name,
                data.display()
            )
        })?;
        out.push(all.swap_remove(i));
    }
    let s = &out[0];
    if s.audio_dim() != first.audio_dim() || s.joints() != first.joints() {
        return Err(format!(
            "--eval-data {}: its audio features ({} dimensions) or joints differ from {}'s ({} dimensions); import it with the same --features and joint map",
            s.dir().display(),
            s.audio_dim(),
            first.dir().display(),
            first.audio_dim()
        ));
    }
    let (model_fps, fps) = (first.fps(), s.fps());
    let ratio = crate::cmd_forecast::rate_ratio(model_fps, fps).ok_or_else(|| {
        format!(
            "--eval-data {}: {fps} fps is not a whole multiple of the training sessions' {model_fps} fps (the models' rate); import it at {}, {} or {} fps",
            s.dir().display(),
            2.0 * model_fps,
            3.0 * model_fps,
            4.0 * model_fps
        )
    })?;
    Ok((out, Drawn { model_fps, fps, ratio }))
}

#[cfg(test)]
mod tests {
    /// The data fingerprint: the same for a dataset moved elsewhere or
    /// imported again from recordings elsewhere (its sessions' `source`
    /// paths differ), another for other recordings of the same shape and
    /// for one changed byte of a pose file.
    #[test]
    fn data_fingerprint_follows_the_recordings_not_their_paths() {
        use dram_data::import::{ImportOptions, ImportSource, import_dataset};
        use dram_data::synth::{SynthConfig, generate};
        let dir = tempfile::tempdir().unwrap();
        let make = |seed: u64, name: &str| {
            let synth = dir.path().join(format!("synth_{name}"));
            generate(&SynthConfig { seed, sessions: 2, minutes: 0.05, ..SynthConfig::default() }, &synth).unwrap();
            let data = dir.path().join(name);
            let opts = ImportOptions::new(ImportSource::Directory(synth), &data);
            import_dataset(&opts, crate::cmd_data::featurizer("log-energy").unwrap().as_ref()).unwrap();
            data
        };
        let fp =
            |d: &std::path::Path| super::data_fingerprint(&crate::sessions::open_all(&[d.to_path_buf()]).unwrap().0);
        let a = make(1, "a");
        let b = make(2, "b");
        let (fa, fb) = (fp(&a).unwrap(), fp(&b).unwrap());
        assert_ne!(fa, fb, "other recordings of the same shape");
        // The same recordings imported from another place: only the
        // sessions' `source` paths differ.
        let again = make(1, "a_again");
        assert_eq!(fp(&again).unwrap(), fa, "the same recordings from elsewhere");
        let moved = dir.path().join("elsewhere/a");
        std::fs::create_dir_all(moved.parent().unwrap()).unwrap();
        std::fs::rename(&a, &moved).unwrap();
        assert_eq!(fp(&moved).unwrap(), fa, "the same data moved");
        let pose = moved.join("sessions/synth_001/avatar_pose.npy");
        let mut bytes = std::fs::read(&pose).unwrap();
        let last = bytes.len() - 1;
        bytes[200.min(last)] ^= 1;
        std::fs::write(&pose, bytes).unwrap();
        assert_ne!(fp(&moved).unwrap(), fa, "one byte of a pose file changed");
    }

    #[test]
    fn settings_differences_name_each_key_that_differs() {
        use serde_json::json;
        let have = json!({"steps": 2000, "window": 256, "seed": 0, "dropout": 0.1, "steps_per_epoch": 50});
        let want = json!({"steps": 1200, "window": 256, "seed": 0, "ema": 0.995, "steps_per_epoch": 20});
        assert_eq!(
            super::settings_differences(&have, &want),
            "--dropout: 0.1 there, unset here; --ema: unset there, 0.995 here; --budget (steps): 2000 there, 1200 here; --steps-per-epoch: 50 there, 20 here"
        );
        assert_eq!(super::settings_differences(&json!(1), &json!(2)), "there 1, here 2");
    }

    use super::*;

    fn spec(patience: usize) -> TableSpec {
        TableSpec {
            preset: Preset::Tiny,
            steps: 100,
            steps_per_epoch: 50,
            patience,
            seed: 0,
            residual: false,
            objective: dram_train::Objective::TeacherForced,
            input_noise: 0.0,
            input_offset: 0.0,
            zm_offset: 0.0,
            monadic_weight: 0.0,
            delta_weight: 0.0,
            delta_outside_reactions: false,
            delta_free_joints: Vec::new(),
            dyadic_weight: 0.0,
            reaction_weight: Default::default(),
            penalty: dram_train::Penalty::L2,
            joint_weights: Vec::new(),
            val_free_run: 0.0,
            warmup: 0,
            ema: 0.0,
            weight_decay: 0.0,
            dropout: 0.0,
            threads: 1,
            kinds: Kind::ALL.to_vec(),
            variants: vec![Variant::Tcn],
            window: 64,
            batch: 4,
            recipe: None,
        }
    }

    #[test]
    fn patience_reaches_training_and_the_settings_only_when_set() {
        // MODEL.md's 3 leaves the settings as tables made before the option wrote them.
        let default = spec(TrainConfig::default().patience);
        assert!(default.json().get("patience").is_none());
        assert_eq!(default.run_spec(Kind::Dram, Variant::Tcn, PathBuf::from("c")).cfg.patience, 3);
        let ten = spec(10);
        assert_eq!(ten.json()["patience"], serde_json::json!(10));
        assert_eq!(ten.run_spec(Kind::Dram, Variant::Lstm, PathBuf::from("c")).cfg.patience, 10);
        assert_eq!(ten.run_spec(Kind::Dram, Variant::Lstm, PathBuf::from("c")).cfg.epochs, 2);
    }

    #[test]
    fn dropout_reaches_training_and_the_settings_only_when_set() {
        let plain = spec(3);
        assert!(plain.json().get("dropout").is_none());
        assert_eq!(plain.run_spec(Kind::Dram, Variant::Tcn, PathBuf::from("c")).cfg.dropout, 0.0);
        let dropped = TableSpec { dropout: 0.1, ..spec(3) };
        assert_eq!(dropped.json()["dropout"], serde_json::json!(0.1));
        assert_eq!(dropped.run_spec(Kind::HumanMonadic, Variant::Lstm, PathBuf::from("c")).cfg.dropout, 0.1);
    }

    #[test]
    fn weight_decay_reaches_training_and_the_settings_only_when_set() {
        let plain = spec(3);
        assert!(plain.json().get("weight_decay").is_none());
        assert_eq!(plain.run_spec(Kind::Dram, Variant::Tcn, PathBuf::from("c")).cfg.weight_decay, 0.0);
        let decayed = TableSpec { weight_decay: 0.1, ..spec(3) };
        assert_eq!(decayed.json()["weight_decay"], serde_json::json!(0.1));
        assert_eq!(decayed.run_spec(Kind::HumanMonadic, Variant::Lstm, PathBuf::from("c")).cfg.weight_decay, 0.1);
    }

    #[test]
    fn reaction_weight_reaches_training_and_the_settings_only_when_set() {
        use crate::cmd_train::ReactionWeights;
        use dram_data::events::EventType::{Nod, PostureShift};
        let plain = spec(3);
        assert!(plain.json().get("reaction_weight").is_none());
        assert!(plain.run_spec(Kind::Dram, Variant::Tcn, PathBuf::from("c")).reaction.is_plain());
        // One weight for every type is recorded as a number (as tables made before per-type weights).
        let heavy = TableSpec { reaction_weight: ReactionWeights::parse("5").unwrap(), ..spec(3) };
        assert_eq!(heavy.json()["reaction_weight"], serde_json::json!(5.0));
        for kind in [Kind::Dram, Kind::HumanAudio] {
            let r = heavy.run_spec(kind, Variant::Lstm, PathBuf::from("c")).reaction;
            assert_eq!((r.weight(Nod), r.weight(PostureShift)), (5.0, 5.0));
        }
        let per = TableSpec { reaction_weight: ReactionWeights::parse("posture_shift=40").unwrap(), ..spec(3) };
        assert_eq!(per.json()["reaction_weight"], serde_json::json!("nod=1,posture_shift=40"));
        let r = per.run_spec(Kind::Dram, Variant::Tcn, PathBuf::from("c")).reaction;
        assert_eq!((r.weight(Nod), r.weight(PostureShift)), (1.0, 40.0));
    }
}
