//! Checkpoints: everything a run needs to continue exactly where it stopped
//! (parameters, Adam moments and step, the best parameters, the weight
//! average if there is one, the early-stopping
//! and curriculum state, the history), one safetensors file written
//! atomically. A fingerprint of the settings and data refuses a resume under
//! other settings.

use crate::adam::Adam;
use crate::error::TrainError;
use crate::trainer::RECORDINGS;
use dram_model::json::Json;
use dram_model::safetensors::{self, TensorRef};
use dram_model::{CONFIG_KEY, Model, ModelError, Normalization, Stats, atomic_write};
use std::path::Path;

/// The resumable state of a run after a completed epoch.
#[derive(Debug, Clone)]
pub(crate) struct RunState {
    pub(crate) next_epoch: usize,
    pub(crate) adam: Adam,
    pub(crate) best_params: Vec<f32>,
    /// The weight average (`TrainConfig::ema`); empty without one.
    pub(crate) ema: Vec<f32>,
    pub(crate) best_val: f64,
    pub(crate) best_epoch: usize,
    pub(crate) bad_epochs: usize,
    pub(crate) stage: usize,
    pub(crate) history: Vec<(f64, f64)>,
    pub(crate) frames_seen: u64,
    pub(crate) done: bool,
}

fn num(v: f64) -> Json {
    Json::Str(format!("{:016x}", v.to_bits()))
}

fn read_num(j: &Json, key: &str) -> Option<f64> {
    j.get(key).and_then(Json::as_str).and_then(|s| u64::from_str_radix(s, 16).ok()).map(f64::from_bits)
}

pub(crate) fn save(path: &Path, model: &Model, st: &RunState, fingerprint: &str) -> Result<(), TrainError> {
    let n = model.params().len();
    let shape = [n];
    let norm = model.norm();
    let mut tensors = vec![
        TensorRef { name: "params", shape: &shape, data: model.params() },
        TensorRef { name: "adam.m", shape: &shape, data: &st.adam.m },
        TensorRef { name: "adam.v", shape: &shape, data: &st.adam.v },
        TensorRef { name: "best_params", shape: &shape, data: &st.best_params },
    ];
    if !st.ema.is_empty() {
        tensors.push(TensorRef { name: "ema", shape: &shape, data: &st.ema });
    }
    let names: Vec<(String, String, &Stats)> =
        norm.streams().iter().map(|(k, s)| (format!("norm.{k}.mean"), format!("norm.{k}.std"), *s)).collect();
    let dims: Vec<[usize; 1]> = names.iter().map(|(_, _, s)| [s.dim()]).collect();
    for ((m, s, st), d) in names.iter().zip(&dims) {
        tensors.push(TensorRef { name: m, shape: d, data: st.mean() });
        tensors.push(TensorRef { name: s, shape: d, data: st.std() });
    }
    let hist = Json::Arr(st.history.iter().map(|(a, b)| Json::Arr(vec![num(*a), num(*b)])).collect());
    let state = Json::Obj(vec![
        ("next_epoch".into(), Json::Num(st.next_epoch as f64)),
        ("adam_t".into(), Json::Str(st.adam.t.to_string())),
        ("best_val".into(), num(st.best_val)),
        ("best_epoch".into(), Json::Num(st.best_epoch as f64)),
        ("bad_epochs".into(), Json::Num(st.bad_epochs as f64)),
        ("stage".into(), Json::Num(st.stage as f64)),
        ("frames_seen".into(), Json::Str(st.frames_seen.to_string())),
        ("done".into(), Json::Bool(st.done)),
        ("history".into(), hist),
    ]);
    let meta = vec![
        ("dram.config".to_string(), model.config().to_json().to_string_compact()),
        ("dram.checkpoint".to_string(), state.to_string_compact()),
        ("dram.fingerprint".to_string(), fingerprint.to_string()),
    ];
    let bytes = safetensors::serialize(&tensors, &meta).map_err(TrainError::Config)?;
    atomic_write(path, &bytes).map_err(|e| match e {
        ModelError::Io { source, .. } => TrainError::Checkpoint {
            path: path.display().to_string(),
            message: format!("could not be written: {source}"),
        },
        e => TrainError::Model(e),
    })
}

/// Whether a checkpoint's fingerprint `fp` that has no recordings hash
/// (written before there was one) equals this run's `fingerprint` with its
/// hash left out: such checkpoints resume as they did.
fn matches_without_recordings(fp: &str, fingerprint: &str) -> bool {
    let (Ok(Json::Obj(theirs)), Ok(Json::Obj(mut ours))) = (Json::parse(fp), Json::parse(fingerprint)) else {
        return false;
    };
    if theirs.iter().any(|(k, _)| k == RECORDINGS) {
        return false;
    }
    ours.retain(|(k, _)| k != RECORDINGS);
    Json::Obj(theirs) == Json::Obj(ours)
}

/// What to do about a checkpoint that is damaged or not one.
const START_AGAIN: &str = "resume from an intact copy of the run's checkpoint, or start a new run";

/// The metadata keys and tensors that only a checkpoint has: a file with any
/// of them is a checkpoint (a damaged one, if the others are missing), never
/// taken for a model file.
const CHECKPOINT_META: [&str; 2] = ["dram.checkpoint", "dram.fingerprint"];
const CHECKPOINT_TENSORS: [&str; 4] = ["params", "adam.m", "adam.v", "best_params"];

/// Whether the file whose header is `parsed` is a training checkpoint: one
/// with a `dram.config` and none of a checkpoint's keys and tensors is a
/// model file ([`TrainError::ModelNotCheckpoint`]), any other without them
/// not a checkpoint.
fn check_is_checkpoint(parsed: &safetensors::Parsed, path: &str) -> Result<(), TrainError> {
    if has_checkpoint_keys(parsed) {
        return Ok(());
    }
    if parsed.meta(CONFIG_KEY).is_some() {
        return Err(TrainError::ModelNotCheckpoint { path: path.to_string() });
    }
    Err(TrainError::Checkpoint {
        path: path.to_string(),
        message:
            "is not a training checkpoint (a safetensors file without dram.config); give the checkpoint a run wrote"
                .into(),
    })
}

/// Whether a header has any of a checkpoint's own keys or tensors.
fn has_checkpoint_keys(parsed: &safetensors::Parsed) -> bool {
    CHECKPOINT_META.iter().any(|k| parsed.meta(k).is_some())
        || CHECKPOINT_TENSORS.iter().any(|t| parsed.entry(t).is_some())
}

/// Whether the regular file at `path` is a training checkpoint, by its
/// header alone (its data is not read): for telling a checkpoint given
/// where a trained model was expected (`dram train --init`) from another
/// file that is not a model. False for a file that cannot be read or
/// parsed, and for a pipe (it was read once already).
pub fn is_checkpoint(path: &Path) -> bool {
    std::fs::metadata(path).is_ok_and(|m| m.is_file())
        && matches!(
            safetensors::read_checked(path, |parsed| Err::<(), bool>(has_checkpoint_keys(parsed))),
            Err(safetensors::ReadError::Check(true))
        )
}

/// A JSON value as a message shows it: a string without its quotes.
fn shown(v: Option<&Json>) -> String {
    match v {
        None => "unset".into(),
        Some(Json::Str(s)) => s.clone(),
        Some(v) => v.to_string_compact(),
    }
}

/// The first key of `theirs` whose value differs in (or is missing from)
/// `ours`, else the first key only `ours` has, with its value there and
/// here when both are short.
fn first_difference(theirs: &[(String, Json)], ours: &[(String, Json)]) -> Option<(String, Option<(String, String)>)> {
    let get = |o: &[(String, Json)], k: &str| o.iter().find(|(k2, _)| k2 == k).map(|(_, v)| v.clone());
    let key = theirs
        .iter()
        .find(|(k, v)| get(ours, k).as_ref() != Some(v))
        .or_else(|| ours.iter().find(|(k, _)| get(theirs, k).is_none()))
        .map(|(k, _)| k.clone())?;
    let (a, b) = (shown(get(theirs, &key).as_ref()), shown(get(ours, &key).as_ref()));
    let values = (a.len() <= 40 && b.len() <= 40).then_some((a, b));
    Some((key, values))
}

/// The names of `dram.config`'s keys in messages.
fn config_key_name(key: &str) -> &str {
    match key {
        "a" => "audio features per frame",
        "p" => "pose values per frame",
        "C" => "channels (C)",
        "K" => "kernel size (K)",
        "L" => "levels (L)",
        "H" => "hidden units (H)",
        "fps" => "frame rate",
        "residual" => "residual output",
        k => k,
    }
}

/// The checks of a checkpoint's header: a dram checkpoint (not a model
/// file, nor another file) of this model's config, of a run with this
/// fingerprint.
fn check_header(parsed: &safetensors::Parsed, model: &Model, fingerprint: &str, path: &str) -> Result<(), TrainError> {
    check_is_checkpoint(parsed, path)?;
    let bad = |m: String| TrainError::Checkpoint { path: path.to_string(), message: m };
    let cfg = parsed
        .meta(CONFIG_KEY)
        .ok_or_else(|| bad(format!("it has no dram.config: the checkpoint is damaged; {START_AGAIN}")))?;
    let ours = model.config().to_json();
    match Json::parse(cfg) {
        Ok(theirs) if theirs == ours => {}
        Ok(Json::Obj(mut theirs)) => {
            let Json::Obj(mut ours) = ours else { return Err(bad("this model's config is not an object".into())) };
            // A config without `residual` is of a model without it.
            for c in [&mut theirs, &mut ours] {
                if !c.iter().any(|(k, _)| k == "residual") {
                    c.push(("residual".into(), Json::Bool(false)));
                }
            }
            let diff = match first_difference(&theirs, &ours) {
                Some((k, Some((a, b)))) => format!(" ({}: {a} there, {b} here)", config_key_name(&k)),
                Some((k, None)) => format!(" (its {} differ)", config_key_name(&k)),
                None => String::new(),
            };
            return Err(bad(format!(
                "it is the checkpoint of a run that trains another model{diff}; resume with the model settings (kind, variant, preset, residual) and sessions of the run that wrote it, or start a new run"
            )));
        }
        _ => {
            return Err(bad(format!("its dram.config is not a JSON object: the checkpoint is damaged; {START_AGAIN}")));
        }
    }
    let fp = parsed.meta("dram.fingerprint").ok_or_else(|| {
        bad(format!("it has no fingerprint (dram.fingerprint) of the run that wrote it: the checkpoint is damaged; {START_AGAIN}"))
    })?;
    if fp != fingerprint && !matches_without_recordings(fp, fingerprint) {
        let diff = match (Json::parse(fp), Json::parse(fingerprint)) {
            (Ok(Json::Obj(x)), Ok(Json::Obj(y))) => first_difference(&x, &y),
            _ => None,
        };
        if diff.as_ref().map(|(k, _)| k.as_str()) == Some(RECORDINGS) {
            return Err(bad("it belongs to a run on other recordings (the sessions have the same names and lengths, but their data differ); resume on the run's own sessions, or start a new run".into()));
        }
        let diff = match diff {
            Some((k, Some((a, b)))) => format!("{k}: {a} there, {b} here"),
            Some((k, None)) => k,
            None => "?".into(),
        };
        return Err(bad(format!(
            "it belongs to a run with other settings or data (first difference: {diff}); resume with the same settings and sessions, or start a new run"
        )));
    }
    Ok(())
}

/// Why a file that is not a whole safetensors file (`m` says how) cannot
/// be resumed from: it is cut short (its header, read on its own,
/// describes more data than the file holds), or it is damaged or not a
/// checkpoint at all.
fn unreadable(path: &Path, m: String) -> String {
    match cut_short(path) {
        Some((have, need, whole)) => format!(
            "the file is cut short: it holds {have} bytes, but its header says it has {}{need} bytes (a copy that did not finish?); {START_AGAIN}",
            if whole { "" } else { "at least " }
        ),
        None => format!("cannot be read as a checkpoint ({m}): it is damaged, or not a checkpoint; {START_AGAIN}"),
    }
}

/// The length of the regular file at `path` and the length its header
/// describes, when that is more: a whole header whose tensors run past the
/// end (the length, and `true`), or a header (a JSON object, of a length
/// within the limit) that does (the length of the header, and `false`).
fn cut_short(path: &Path) -> Option<(u64, u64, bool)> {
    use std::io::Read;
    // Not a pipe: it was read once, and opening it again could block.
    let len = std::fs::metadata(path).ok().filter(|m| m.is_file())?.len();
    let mut f = std::fs::File::open(path).ok()?;
    let mut head = vec![0u8; 8];
    f.read_exact(&mut head).ok()?;
    let n = safetensors::header_len(&head, u64::MAX).ok()?;
    if 8 + n as u64 > len {
        let mut first = [0u8; 1];
        return (f.read_exact(&mut first).is_ok() && first[0] == b'{').then_some((len, 8 + n as u64, false));
    }
    head.resize(8 + n, 0);
    f.read_exact(&mut head[8..]).ok()?;
    let parsed = safetensors::parse_header(&head, None).ok()?;
    (parsed.file_len as u64 > len).then_some((len, parsed.file_len as u64, true))
}

pub(crate) fn load(
    path: &Path,
    model: &mut Model,
    fingerprint: &str,
    adam_cfg: crate::adam::AdamConfig,
    with_ema: bool,
) -> Result<RunState, TrainError> {
    let p = path.display().to_string();
    // The header first: a wrong file (the model instead of its checkpoint,
    // or anything large) is refused before its data is read.
    let (bytes, parsed) = safetensors::read_checked(path, |parsed| check_header(parsed, model, fingerprint, &p))
        .map_err(|e| {
            let message = match e {
                safetensors::ReadError::Io(e) => e.to_string(),
                safetensors::ReadError::Format(m) => unreadable(path, m),
                safetensors::ReadError::Check(e) => return e,
            };
            TrainError::Checkpoint { path: p.clone(), message }
        })?;
    // Past the header, what is missing or malformed was damaged.
    let bad = |m: String| TrainError::Checkpoint {
        path: p.clone(),
        message: format!("{m}: the checkpoint is damaged; {START_AGAIN}"),
    };
    let n = model.params().len();
    let get = |name: &str, len: usize| -> Result<Vec<f32>, TrainError> {
        let e = parsed.entry(name).ok_or_else(|| bad(format!("missing tensor {name:?}")))?;
        let v = safetensors::f32_values(&bytes, e).map_err(bad)?;
        if v.len() != len {
            return Err(bad(format!("tensor {name:?} has {} values, expected {len}", v.len())));
        }
        Ok(v)
    };
    let state = parsed.meta("dram.checkpoint").ok_or_else(|| bad("it has no run state (dram.checkpoint)".into()))?;
    let s = Json::parse(state).map_err(|e| bad(format!("run state: {e}")))?;
    let u = |k: &str| {
        s.get(k).and_then(Json::as_usize).ok_or_else(|| bad(format!("run state field {k:?} is missing or malformed")))
    };
    let f = |k: &str| read_num(&s, k).ok_or_else(|| bad(format!("run state field {k:?} is missing or malformed")));
    let big = |k: &str| {
        s.get(k)
            .and_then(Json::as_str)
            .and_then(|v| v.parse::<u64>().ok())
            .ok_or_else(|| bad(format!("run state field {k:?} is missing or malformed")))
    };
    let history = match s.get("history") {
        Some(Json::Arr(h)) => h
            .iter()
            .map(|e| match e {
                Json::Arr(pair) if pair.len() == 2 => {
                    let w = Json::Obj(vec![("a".into(), pair[0].clone()), ("b".into(), pair[1].clone())]);
                    match (read_num(&w, "a"), read_num(&w, "b")) {
                        (Some(a), Some(b)) => Ok((a, b)),
                        _ => Err(bad("run state field \"history\" is malformed".into())),
                    }
                }
                _ => Err(bad("run state field \"history\" is malformed".into())),
            })
            .collect::<Result<Vec<_>, _>>()?,
        _ => return Err(bad("run state field \"history\" is malformed".into())),
    };
    let (a, pd) = (model.config().a, model.config().p);
    let stats = |k: &str, d: usize| -> Result<Stats, TrainError> {
        Stats::new(get(&format!("norm.{k}.mean"), d)?, get(&format!("norm.{k}.std"), d)?).map_err(TrainError::Model)
    };
    let norm = Normalization {
        avatar_audio: stats("avatar_audio", a)?,
        avatar_pose: stats("avatar_pose", pd)?,
        human_audio: stats("human_audio", a)?,
        human_pose: stats("human_pose", pd)?,
    };
    // Everything is read before the model changes: a checkpoint that fails
    // half-way leaves the caller's model as it was.
    let params = get("params", n)?;
    let mut adam = Adam::new(n, adam_cfg);
    adam.m = get("adam.m", n)?;
    adam.v = get("adam.v", n)?;
    adam.t = big("adam_t")?;
    let state = RunState {
        next_epoch: u("next_epoch")?,
        adam,
        best_params: get("best_params", n)?,
        // The fingerprint holds the weight average's beta, so a run with one
        // finds its tensor here (and one without has none).
        ema: if with_ema { get("ema", n)? } else { Vec::new() },
        best_val: f("best_val")?,
        best_epoch: u("best_epoch")?,
        bad_epochs: u("bad_epochs")?,
        stage: u("stage")?,
        history,
        frames_seen: big("frames_seen")?,
        done: matches!(s.get("done"), Some(Json::Bool(true))),
    };
    // `set_norm` checks before it assigns; the copy cannot fail.
    model.set_norm(norm)?;
    model.params_mut().copy_from_slice(&params);
    Ok(state)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::adam::AdamConfig;
    use dram_model::{Kind, ModelConfig, Preset, Variant};

    fn state(n: usize) -> RunState {
        let mut adam = Adam::new(n, AdamConfig::default());
        adam.t = 7;
        RunState {
            next_epoch: 3,
            adam,
            best_params: vec![0.25; n],
            ema: Vec::new(),
            best_val: 0.5,
            best_epoch: 2,
            bad_epochs: 1,
            stage: 0,
            history: vec![(1.0, 0.75), (0.5, 0.5)],
            frames_seen: 1234,
            done: false,
        }
    }

    /// A tiny model's config, the model and the directory and path of its
    /// checkpoint (fingerprint `"fp"`, the run state of [`state`]).
    fn saved_checkpoint(tag: &str) -> (ModelConfig, Model, std::path::PathBuf, std::path::PathBuf) {
        let joints: Vec<String> = (0..2).map(|i| format!("j{i}")).collect();
        let cfg = ModelConfig::new(Kind::AvatarMonadic, Variant::Tcn, Preset::Tiny, 3, joints, 30.0).unwrap();
        let saved = Model::init(cfg.clone(), 1).unwrap();
        let dir = std::env::temp_dir().join(format!("dram-train-ckpt-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("run.ckpt");
        save(&path, &saved, &state(saved.params().len()), "fp").unwrap();
        (cfg, saved, dir, path)
    }

    /// The header is checked before the data is read: a checkpoint of
    /// another run, or one followed by 64 GiB (sparse) that are not its
    /// tensors, is refused after the header (it was read whole first).
    #[test]
    fn a_wrong_checkpoint_is_refused_by_its_header() {
        let (cfg, _, dir, path) = saved_checkpoint("hdr");
        let mut m = Model::init(cfg, 2).unwrap();
        let before = m.params().to_vec();
        let e = load(&path, &mut m, "other", AdamConfig::default(), false).unwrap_err().to_string();
        assert!(e.contains("other settings or data"), "{e}");
        std::fs::OpenOptions::new().write(true).open(&path).unwrap().set_len(64 << 30).unwrap();
        let e = load(&path, &mut m, "fp", AdamConfig::default(), false).unwrap_err().to_string();
        assert!(e.contains("bytes after the last tensor are not covered") && e.contains("run.ckpt"), "{e}");
        assert_eq!(m.params(), &before[..]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A checkpoint written before the fingerprint held the recordings'
    /// hash resumes when everything else matches; one with a hash must
    /// match it.
    #[test]
    fn a_checkpoint_without_the_recordings_hash_resumes_as_before() {
        let ours = r#"{"seed":"1","train":[["a",200]],"recordings":["00000000000000aa"]}"#;
        assert!(matches_without_recordings(r#"{"seed":"1","train":[["a",200]]}"#, ours));
        assert!(!matches_without_recordings(r#"{"seed":"2","train":[["a",200]]}"#, ours));
        assert!(!matches_without_recordings(
            r#"{"seed":"1","train":[["a",200]],"recordings":["00000000000000bb"]}"#,
            ours
        ));
        assert!(!matches_without_recordings("not json", ours));
        let (cfg, saved, dir, path) = saved_checkpoint("legacy");
        let legacy = r#"{"seed":"1","train":[["a",200]]}"#;
        save(&path, &saved, &state(saved.params().len()), legacy).unwrap();
        let mut m = Model::init(cfg.clone(), 2).unwrap();
        load(&path, &mut m, ours, AdamConfig::default(), false).unwrap();
        assert_eq!(m.params(), saved.params());
        save(&path, &saved, &state(saved.params().len()), &ours.replace("aa", "bb")).unwrap();
        let e =
            load(&path, &mut Model::init(cfg, 2).unwrap(), ours, AdamConfig::default(), false).unwrap_err().to_string();
        assert!(e.contains("other recordings"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Every tensor of the safetensors `bytes`: name, shape, values.
    fn tensors_of(bytes: &[u8]) -> Vec<(String, Vec<usize>, Vec<f32>)> {
        let parsed = safetensors::parse(bytes).unwrap();
        parsed
            .entries
            .iter()
            .map(|e| (e.name.clone(), e.shape.clone(), safetensors::f32_values(bytes, e).unwrap()))
            .collect()
    }

    /// Rewrites the safetensors file at `path` with its metadata edited by `f`.
    fn edit_meta(path: &Path, f: impl Fn(&mut Vec<(String, String)>)) {
        let bytes = std::fs::read(path).unwrap();
        let parsed = safetensors::parse(&bytes).unwrap();
        let tensors = tensors_of(&bytes);
        let mut meta = parsed.metadata.clone();
        f(&mut meta);
        let refs: Vec<TensorRef<'_>> =
            tensors.iter().map(|(n, s, v)| TensorRef { name: n, shape: s, data: v }).collect();
        std::fs::write(path, safetensors::serialize(&refs, &meta).unwrap()).unwrap();
    }

    /// A trained model given to resume from is told from a checkpoint by
    /// its header (a `dram.config` and none of a checkpoint's keys and
    /// tensors), whatever its config; a checkpoint that lost some of those
    /// keys is still a checkpoint (a damaged one), one cut short says so,
    /// and another file is not a checkpoint ([`is_checkpoint`] agrees).
    #[test]
    fn a_model_file_is_not_a_checkpoint_and_a_damaged_checkpoint_is_not_a_model() {
        let (cfg, saved, dir, path) = saved_checkpoint("kinds");
        let load_err = |p: &Path| {
            let mut m = Model::init(cfg.clone(), 2).unwrap();
            let e = load(p, &mut m, "fp", AdamConfig::default(), false).unwrap_err();
            assert_eq!(m.params(), Model::init(cfg.clone(), 2).unwrap().params(), "the model changed");
            e
        };
        let message = |e: TrainError| match e {
            TrainError::Checkpoint { path, message } => {
                assert!(path.ends_with(".ckpt") || path.ends_with(".st"), "{path}");
                message
            }
            e => panic!("not a checkpoint error: {e}"),
        };
        // Model files, of this config and of another, with a trained
        // model's metadata.
        let model = dir.join("m.safetensors");
        let other = ModelConfig::new(Kind::Dram, Variant::Lstm, Preset::Tiny, 3, cfg.joints.clone(), 30.0).unwrap();
        for m in [saved.clone(), Model::init(other, 1).unwrap()] {
            m.save(&model, &[("dram.train".into(), "{}".into())]).unwrap();
            let e = load_err(&model);
            assert!(matches!(&e, TrainError::ModelNotCheckpoint { path } if path.ends_with("m.safetensors")), "{e}");
            assert!(e.to_string().contains("is a trained model, not a training checkpoint"), "{e}");
            assert!(!is_checkpoint(&model));
        }
        assert!(is_checkpoint(&path) && !is_checkpoint(&dir.join("none.ckpt")));
        // The checkpoint without its run state and fingerprint: still a
        // checkpoint (its tensors say so), damaged.
        let stripped = dir.join("stripped.ckpt");
        std::fs::copy(&path, &stripped).unwrap();
        edit_meta(&stripped, |m| m.retain(|(k, _)| k == CONFIG_KEY));
        assert!(is_checkpoint(&stripped));
        let e = message(load_err(&stripped));
        assert!(e.contains("no fingerprint") && e.contains("damaged") && e.contains("intact copy"), "{e}");
        // Cut short, in its tensors or in its header.
        let bytes = std::fs::read(&path).unwrap();
        for (cut, says) in [(bytes.len() / 2, format!("says it has {}", bytes.len())), (40, "at least".to_string())] {
            let short = dir.join("short.ckpt");
            std::fs::write(&short, &bytes[..cut]).unwrap();
            let e = message(load_err(&short));
            assert!(e.contains(&format!("cut short: it holds {cut} bytes")) && e.contains(&says), "{e}");
        }
        // Neither a checkpoint nor a model: a safetensors file of another
        // program, and a text file.
        let foreign = dir.join("foreign.st");
        let t = [1.0f32; 4];
        std::fs::write(
            &foreign,
            safetensors::serialize(&[TensorRef { name: "w", shape: &[4], data: &t }], &[]).unwrap(),
        )
        .unwrap();
        let e = message(load_err(&foreign));
        assert!(e.contains("is not a training checkpoint (a safetensors file without dram.config)"), "{e}");
        assert!(!is_checkpoint(&foreign));
        std::fs::write(&foreign, "notes\n").unwrap();
        let e = message(load_err(&foreign));
        assert!(!is_checkpoint(&foreign));
        assert!(e.contains("cannot be read as a checkpoint") && e.contains("not a checkpoint"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A checkpoint of another model names the first setting of the model
    /// that differs; one of a run with other settings, the setting and both
    /// values; one that cannot be written, the file.
    #[test]
    fn a_checkpoint_of_another_run_names_what_differs() {
        let (cfg, saved, dir, path) = saved_checkpoint("differs");
        let other = ModelConfig::new(Kind::AvatarMonadic, Variant::Lstm, Preset::Tiny, 3, cfg.joints.clone(), 30.0);
        let mut m = Model::init(other.unwrap(), 2).unwrap();
        let e = load(&path, &mut m, "fp", AdamConfig::default(), false).unwrap_err().to_string();
        assert!(e.contains("another model (variant: tcn there, lstm here)"), "{e}");
        save(&path, &saved, &state(saved.params().len()), r#"{"seed":"1","lr":"0.001"}"#).unwrap();
        let mut m = Model::init(cfg, 2).unwrap();
        let e = load(&path, &mut m, r#"{"seed":"2","lr":"0.001"}"#, AdamConfig::default(), false).unwrap_err();
        assert!(e.to_string().contains("(first difference: seed: 1 there, 2 here)"), "{e}");
        let missing = dir.join("no/run.ckpt");
        match save(&missing, &saved, &state(saved.params().len()), "fp") {
            Err(TrainError::Checkpoint { path, message }) => {
                assert!(path.ends_with("no/run.ckpt") && message.starts_with("could not be written"), "{message}")
            }
            r => panic!("{r:?}"),
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_checkpoint_that_fails_half_way_leaves_the_model_as_it_was() {
        let (cfg, saved, dir, path) = saved_checkpoint("half");
        // It loads whole into another model of the same config.
        let mut m = Model::init(cfg.clone(), 2).unwrap();
        let back = load(&path, &mut m, "fp", AdamConfig::default(), false).unwrap();
        assert_eq!(m.params(), saved.params());
        assert_eq!((back.next_epoch, back.adam.t, back.frames_seen), (3, 7, 1234));
        assert_eq!(back.history, vec![(1.0, 0.75), (0.5, 0.5)]);
        // The run state without a field, or with a malformed history entry:
        // an error, and the model untouched.
        let bytes = std::fs::read(&path).unwrap();
        let parsed = safetensors::parse(&bytes).unwrap();
        let tensors = tensors_of(&bytes);
        for (what, from, to) in [
            ("frames_seen", ",\"frames_seen\":\"1234\"", ""),
            ("history", "[\"3ff0000000000000\",\"3fe8000000000000\"]", "[\"x\",\"3fe8000000000000\"]"),
        ] {
            let meta: Vec<(String, String)> = parsed
                .metadata
                .iter()
                .map(|(k, v)| (k.clone(), if k == "dram.checkpoint" { v.replace(from, to) } else { v.clone() }))
                .collect();
            assert_ne!(meta, parsed.metadata, "{what}: the edit must apply");
            let refs: Vec<TensorRef<'_>> =
                tensors.iter().map(|(n, s, v)| TensorRef { name: n, shape: s, data: v }).collect();
            std::fs::write(&path, safetensors::serialize(&refs, &meta).unwrap()).unwrap();
            let mut m = Model::init(cfg.clone(), 2).unwrap();
            let before = m.params().to_vec();
            let e = load(&path, &mut m, "fp", AdamConfig::default(), false).unwrap_err().to_string();
            assert!(e.contains(&format!("run state field \"{what}\"")), "{e}");
            assert_eq!(m.params(), &before[..], "{what}: the model changed");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
