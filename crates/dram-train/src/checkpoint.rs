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
use dram_model::{Model, Normalization, Stats, atomic_write};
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
    atomic_write(path, &bytes)?;
    Ok(())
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

/// The checks of a checkpoint's header: a dram checkpoint of this model's
/// config, of a run with this fingerprint.
fn check_header(parsed: &safetensors::Parsed, model: &Model, fingerprint: &str) -> Result<(), String> {
    let cfg = parsed.meta("dram.config").ok_or("not a dram checkpoint (no dram.config)")?;
    if Json::parse(cfg).ok() != Some(model.config().to_json()) {
        return Err("it was written for a model of another kind or size".into());
    }
    let fp = parsed.meta("dram.fingerprint").ok_or("no fingerprint")?;
    if fp != fingerprint && !matches_without_recordings(fp, fingerprint) {
        let (a, b) = (Json::parse(fp).ok(), Json::parse(fingerprint).ok());
        let diff = match (a, b) {
            // A setting that differs or that only the checkpoint has, else
            // one that only this run has.
            (Some(Json::Obj(x)), Some(Json::Obj(y))) => x
                .iter()
                .find(|(k, v)| y.iter().find(|(k2, _)| k2 == k).map(|(_, v2)| v2) != Some(v))
                .or_else(|| y.iter().find(|(k, _)| !x.iter().any(|(k2, _)| k2 == k)))
                .map(|(k, _)| k.clone()),
            _ => None,
        };
        if diff.as_deref() == Some(RECORDINGS) {
            return Err("it belongs to a run on other recordings (the sessions have the same names and lengths, but their data differ); resume on the run's own sessions, or start a new run".into());
        }
        return Err(format!(
            "it belongs to a run with other settings or data (first difference: {}); resume with the same settings and sessions, or start a new run",
            diff.unwrap_or_else(|| "?".into())
        ));
    }
    Ok(())
}

pub(crate) fn load(
    path: &Path,
    model: &mut Model,
    fingerprint: &str,
    adam_cfg: crate::adam::AdamConfig,
    with_ema: bool,
) -> Result<RunState, TrainError> {
    let p = path.display().to_string();
    let bad = |m: String| TrainError::Checkpoint { path: p.clone(), message: m };
    // The header first: a wrong file (the model instead of its checkpoint,
    // or anything large) is refused before its data is read.
    let (bytes, parsed) =
        safetensors::read_checked(path, |parsed| check_header(parsed, model, fingerprint)).map_err(|e| match e {
            safetensors::ReadError::Io(e) => bad(e.to_string()),
            safetensors::ReadError::Format(m) | safetensors::ReadError::Check(m) => bad(m),
        })?;
    let n = model.params().len();
    let get = |name: &str, len: usize| -> Result<Vec<f32>, TrainError> {
        let e = parsed.entry(name).ok_or_else(|| bad(format!("missing tensor {name:?}")))?;
        let v = safetensors::f32_values(&bytes, e).map_err(bad)?;
        if v.len() != len {
            return Err(bad(format!("tensor {name:?} has {} values, expected {len}", v.len())));
        }
        Ok(v)
    };
    let state = parsed.meta("dram.checkpoint").ok_or_else(|| bad("no run state".into()))?;
    let s = Json::parse(state).map_err(|e| bad(format!("run state: {e}")))?;
    let u = |k: &str| s.get(k).and_then(Json::as_usize).ok_or_else(|| bad(format!("run state field {k:?}")));
    let f = |k: &str| read_num(&s, k).ok_or_else(|| bad(format!("run state field {k:?}")));
    let big = |k: &str| {
        s.get(k)
            .and_then(Json::as_str)
            .and_then(|v| v.parse::<u64>().ok())
            .ok_or_else(|| bad(format!("run state field {k:?}")))
    };
    let history = match s.get("history") {
        Some(Json::Arr(h)) => h
            .iter()
            .map(|e| match e {
                Json::Arr(pair) if pair.len() == 2 => {
                    let w = Json::Obj(vec![("a".into(), pair[0].clone()), ("b".into(), pair[1].clone())]);
                    match (read_num(&w, "a"), read_num(&w, "b")) {
                        (Some(a), Some(b)) => Ok((a, b)),
                        _ => Err(bad("run state field \"history\"".into())),
                    }
                }
                _ => Err(bad("run state field \"history\"".into())),
            })
            .collect::<Result<Vec<_>, _>>()?,
        _ => return Err(bad("run state field \"history\"".into())),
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
        let tensors: Vec<(String, Vec<usize>, Vec<f32>)> = parsed
            .entries
            .iter()
            .map(|e| (e.name.clone(), e.shape.clone(), safetensors::f32_values(&bytes, e).unwrap()))
            .collect();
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
