//! Model files: one safetensors file per MODEL.md (names, shapes and the
//! `dram.config` metadata key), loaded with every tensor checked, saved
//! atomically (temp file in the same directory, fsync, rename).

use crate::config::ModelConfig;
use crate::error::ModelError;
use crate::json::Json;
use crate::model::Model;
use crate::norm::{Normalization, Stats};
use crate::safetensors::{self, TensorRef};
use std::path::Path;

/// The metadata key of the config (MODEL.md).
pub const CONFIG_KEY: &str = "dram.config";

/// A loaded model and the file's other metadata.
#[derive(Debug, Clone)]
pub struct LoadedModel {
    /// The model.
    pub model: Model,
    /// Every `__metadata__` entry except `dram.config`.
    pub metadata: Vec<(String, String)>,
}

fn file_err(path: &str, message: impl Into<String>) -> ModelError {
    ModelError::File { path: path.to_string(), message: message.into() }
}

impl Model {
    /// Serialises the model (parameters in layout order, then the eight
    /// normalisation tensors) with `dram.config` and `extra` metadata.
    pub fn to_safetensors(&self, extra: &[(String, String)]) -> Result<Vec<u8>, ModelError> {
        let mut tensors: Vec<TensorRef<'_>> = self
            .layout()
            .tensors()
            .iter()
            .map(|t| TensorRef { name: &t.name, shape: &t.shape, data: &self.params()[t.range()] })
            .collect();
        let names: Vec<(String, String, &Stats)> = self
            .norm()
            .streams()
            .iter()
            .map(|(n, s)| (format!("norm.{n}.mean"), format!("norm.{n}.std"), *s))
            .collect();
        let dims: Vec<[usize; 1]> = self.norm().streams().iter().map(|(_, s)| [s.dim()]).collect();
        for ((mean, std, s), d) in names.iter().zip(&dims) {
            tensors.push(TensorRef { name: mean, shape: d, data: s.mean() });
            tensors.push(TensorRef { name: std, shape: d, data: s.std() });
        }
        let mut meta = vec![
            (CONFIG_KEY.to_string(), self.config().to_json().to_string_compact()),
            ("format".to_string(), "pt".to_string()),
        ];
        for (k, v) in extra {
            if k != CONFIG_KEY && k != "format" {
                meta.push((k.clone(), v.clone()));
            }
        }
        safetensors::serialize(&tensors, &meta).map_err(ModelError::Incompatible)
    }

    /// Saves atomically to `path`.
    pub fn save(&self, path: &Path, extra: &[(String, String)]) -> Result<(), ModelError> {
        let bytes = self.to_safetensors(extra)?;
        atomic_write(path, &bytes)
    }

    /// Loads a model file; `origin` names it in errors.
    pub fn from_safetensors(bytes: &[u8], origin: &str) -> Result<LoadedModel, ModelError> {
        let parsed = safetensors::parse(bytes).map_err(|m| file_err(origin, m))?;
        let model = Model::for_header(&parsed, origin)?;
        Model::fill_from(model, parsed, bytes, origin)
    }

    /// The model a parsed header describes, zeroed, once its config is
    /// valid and the file's tensors are exactly the model's (names, and
    /// shapes). Past this the file's size is that of the model's tensors.
    fn for_header(parsed: &safetensors::Parsed, origin: &str) -> Result<Model, ModelError> {
        let cfg_text = parsed
            .meta(CONFIG_KEY)
            .ok_or_else(|| file_err(origin, format!("no `{CONFIG_KEY}` in __metadata__: not a dram model file")))?;
        let cfg_json =
            Json::parse(cfg_text).map_err(|e| file_err(origin, format!("`{CONFIG_KEY}` is not valid JSON: {e}")))?;
        let config = ModelConfig::from_json(&cfg_json).map_err(|e| file_err(origin, e.to_string()))?;
        // Check the size the config implies before allocating anything for it.
        let layout = Model::layout_of(&config)?;
        let need = layout.len().saturating_mul(4);
        let have: usize = parsed.entries.iter().map(|e| e.bytes.len()).sum();
        if need > have {
            return Err(file_err(
                origin,
                format!(
                    "its dram.config describes {} parameters ({need} bytes), but the file holds only {have} bytes of tensors",
                    need / 4
                ),
            ));
        }
        let mut expected: Vec<(String, Vec<usize>)> =
            layout.tensors().iter().map(|t| (t.name.clone(), t.shape.clone())).collect();
        let (a, p) = (config.a, config.p);
        for (name, d) in [("avatar_audio", a), ("avatar_pose", p), ("human_audio", a), ("human_pose", p)] {
            expected.push((format!("norm.{name}.mean"), vec![d]));
            expected.push((format!("norm.{name}.std"), vec![d]));
        }
        for e in &parsed.entries {
            match expected.iter().find(|(n, _)| *n == e.name) {
                None => {
                    return Err(file_err(
                        origin,
                        format!(
                            "unexpected tensor {:?} (not part of a {} {} model)",
                            e.name,
                            config.variant(),
                            config.kind
                        ),
                    ));
                }
                Some((name, shape)) if e.shape != *shape => {
                    return Err(file_err(
                        origin,
                        format!("tensor {name:?} has shape {:?}, expected {shape:?}", e.shape),
                    ));
                }
                Some(_) => {}
            }
        }
        Model::zeros(config)
    }

    /// Fills `model` (from [`Model::for_header`] of `parsed`) with the
    /// tensors of `bytes`, the whole file.
    fn fill_from(
        mut model: Model,
        parsed: safetensors::Parsed,
        bytes: &[u8],
        origin: &str,
    ) -> Result<LoadedModel, ModelError> {
        let (a, p) = (model.config().a, model.config().p);
        let get = |name: &str, shape: &[usize]| -> Result<Vec<f32>, ModelError> {
            let e = parsed.entry(name).ok_or_else(|| file_err(origin, format!("missing tensor {name:?}")))?;
            if e.shape != shape {
                return Err(file_err(origin, format!("tensor {name:?} has shape {:?}, expected {shape:?}", e.shape)));
            }
            let v = safetensors::f32_values(bytes, e).map_err(|m| file_err(origin, m))?;
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(file_err(origin, format!("tensor {name:?} has a non-finite value at index {i}")));
            }
            Ok(v)
        };
        let mut params = vec![0.0f32; model.params().len()];
        for t in model.layout().tensors() {
            params[t.range()].copy_from_slice(&get(&t.name, &t.shape)?);
        }
        let stats = |name: &str, d: usize| -> Result<Stats, ModelError> {
            Stats::new(get(&format!("norm.{name}.mean"), &[d])?, get(&format!("norm.{name}.std"), &[d])?)
        };
        let norm = Normalization {
            avatar_audio: stats("avatar_audio", a)?,
            avatar_pose: stats("avatar_pose", p)?,
            human_audio: stats("human_audio", a)?,
            human_pose: stats("human_pose", p)?,
        };
        norm.validate(a, p).map_err(|e| file_err(origin, e.to_string()))?;
        model.params_mut().copy_from_slice(&params);
        model.set_norm(norm)?;
        let metadata = parsed.metadata.into_iter().filter(|(k, _)| k != CONFIG_KEY).collect();
        Ok(LoadedModel { model, metadata })
    }

    /// Loads a model file from disk. The header is read and checked first
    /// and the data only once it describes a dram model: a wrong file (a
    /// video, another safetensors model, a device) is refused after reading
    /// at most its header, never read into memory whole.
    pub fn load(path: &Path) -> Result<LoadedModel, ModelError> {
        let origin = path.display().to_string();
        let mut model = None;
        let (bytes, parsed) = safetensors::read_checked(path, |p| {
            model = Some(Model::for_header(p, &origin)?);
            Ok(())
        })
        .map_err(|e| match e {
            safetensors::ReadError::Io(source) => ModelError::Io { path: origin.clone(), source },
            safetensors::ReadError::Format(m) => file_err(&origin, m),
            safetensors::ReadError::Check(e) => e,
        })?;
        let model = model.ok_or_else(|| file_err(&origin, "the header was not checked"))?;
        Model::fill_from(model, parsed, &bytes, &origin)
    }
}

/// Writes `bytes` to `path` atomically: a temp file in the same directory,
/// flushed to disk, then renamed over `path`. A crash leaves either the old
/// file or the new one, never half of one; of two writers saving to the same
/// path at once, one file or the other wins whole.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), ModelError> {
    use std::io::Write;
    use std::sync::atomic::{AtomicU64, Ordering};
    static WRITES: AtomicU64 = AtomicU64::new(0);
    let io = |source| ModelError::Io { path: path.display().to_string(), source };
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name =
        path.file_name().ok_or_else(|| io(std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a file path")))?;
    // A temp name of this process and write: two writers (threads or
    // processes) never share one, so neither truncates or renames the
    // other's. A writer killed mid-write leaves its temp file behind.
    let n = WRITES.fetch_add(1, Ordering::Relaxed);
    let tmp = dir.join(format!(".{}.tmp-{}-{n}", name.to_string_lossy(), std::process::id()));
    let r = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)?;
        if let Ok(d) = std::fs::File::open(dir) {
            let _ = d.sync_all();
        }
        Ok(())
    })();
    if r.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    r.map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Kind, Variant};
    use crate::model::testutil::random_model;

    #[test]
    fn save_load_round_trip_every_kind_and_variant() {
        let dir = std::env::temp_dir().join(format!("dram-model-file-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for variant in [Variant::Tcn, Variant::Lstm] {
            for kind in Kind::ALL {
                let m = random_model(kind, variant, 11);
                let path = dir.join(format!("{kind}-{variant}.safetensors"));
                m.save(&path, &[("note".into(), "hello".into())]).unwrap();
                let l = Model::load(&path).unwrap();
                assert_eq!(l.model.params(), m.params());
                assert_eq!(l.model.norm(), m.norm());
                assert_eq!(l.model.config(), m.config());
                assert!(l.metadata.contains(&("note".to_string(), "hello".to_string())));
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    fn rewrite(
        bytes: &[u8],
        f: impl Fn(&mut Vec<(String, Vec<usize>, Vec<f32>)>, &mut Vec<(String, String)>),
    ) -> Vec<u8> {
        let p = safetensors::parse(bytes).unwrap();
        let mut ts: Vec<(String, Vec<usize>, Vec<f32>)> = p
            .entries
            .iter()
            .map(|e| (e.name.clone(), e.shape.clone(), safetensors::f32_values(bytes, e).unwrap()))
            .collect();
        let mut meta = p.metadata.clone();
        f(&mut ts, &mut meta);
        let refs: Vec<TensorRef<'_>> = ts.iter().map(|(n, s, d)| TensorRef { name: n, shape: s, data: d }).collect();
        safetensors::serialize(&refs, &meta).unwrap()
    }

    #[test]
    fn bad_model_files_name_the_culprit() {
        let m = random_model(Kind::Dram, Variant::Tcn, 1);
        let good = m.to_safetensors(&[]).unwrap();
        let err = |b: &[u8]| Model::from_safetensors(b, "m.safetensors").unwrap_err().to_string();
        let e = err(&rewrite(&good, |ts, _| ts.retain(|t| t.0 != "dyadic.head.bias")));
        assert!(e.contains("missing tensor \"dyadic.head.bias\""), "{e}");
        let e = err(&rewrite(&good, |ts, _| {
            let t = ts.iter_mut().find(|t| t.0 == "monadic.head.weight").unwrap();
            t.1 = vec![t.1[1], t.1[0]];
        }));
        assert!(e.contains("\"monadic.head.weight\" has shape [4, 8], expected [8, 4]"), "{e}");
        let e = err(&rewrite(&good, |ts, _| ts[3].2[0] = f32::NAN));
        assert!(e.contains("non-finite"), "{e}");
        let e = err(&rewrite(&good, |ts, _| ts.push(("extra".into(), vec![1], vec![0.0]))));
        assert!(e.contains("unexpected tensor \"extra\""), "{e}");
        let e = err(&rewrite(&good, |_, meta| meta.retain(|(k, _)| k != CONFIG_KEY)));
        assert!(e.contains("not a dram model file"), "{e}");
        let e = err(&rewrite(&good, |_, meta| meta[0].1 = meta[0].1.replace("\"dram\"", "\"drum\"")));
        assert!(e.contains("kind") && e.contains("drum"), "{e}");
        let e = err(&rewrite(&good, |ts, _| ts.iter_mut().find(|t| t.0 == "norm.avatar_pose.std").unwrap().2[1] = 0.0));
        assert!(e.contains("norm.avatar_pose.std[1]"), "{e}");
        assert!(err(&good[..good.len() - 3]).starts_with("m.safetensors: "));
        assert!(err(b"hello world").contains("m.safetensors"));
        let e = Model::load(Path::new("/nonexistent/model.safetensors")).unwrap_err().to_string();
        assert!(e.contains("/nonexistent/model.safetensors"), "{e}");
    }

    #[test]
    fn a_hostile_config_cannot_make_the_loader_allocate() {
        let m = random_model(Kind::Dram, Variant::Tcn, 3);
        // Claim enormous sizes in the config of a small file.
        let bytes = rewrite(&m.to_safetensors(&[]).unwrap(), |_, meta| {
            meta[0].1 = meta[0].1.replace("\"C\":4", "\"C\":65536");
        });
        let e = Model::from_safetensors(&bytes, "big").unwrap_err().to_string();
        assert!(e.contains("parameters") && e.contains("holds only"), "{e}");
        // Few weights but an enormous streaming history: refused by the
        // config before any session could allocate it.
        let bytes = rewrite(&m.to_safetensors(&[]).unwrap(), |_, meta| {
            meta[0].1 =
                meta[0].1.replace("\"C\":4", "\"C\":1").replace("\"K\":2", "\"K\":64").replace("\"L\":2", "\"L\":24");
        });
        let e = Model::from_safetensors(&bytes, "big").unwrap_err().to_string();
        assert!(e.starts_with("big: ") && e.contains("convolution history"), "{e}");
    }

    #[test]
    fn every_truncation_is_an_error_not_a_panic() {
        let good = random_model(Kind::AvatarMonadic, Variant::Lstm, 2).to_safetensors(&[]).unwrap();
        for cut in (0..good.len()).step_by(7) {
            assert!(Model::from_safetensors(&good[..cut], "x").is_err());
        }
    }

    #[test]
    fn atomic_write_replaces_and_leaves_no_temp_files() {
        let dir = std::env::temp_dir().join(format!("dram-atomic-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("f.bin");
        atomic_write(&p, b"one").unwrap();
        atomic_write(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
        assert!(atomic_write(&dir.join("missing-dir/x"), b"z").is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn concurrent_writers_to_one_path_never_show_a_torn_file() {
        // Two writers save 64 KB files of their own byte to one path while a
        // reader reads it: every write succeeds and every read is one whole
        // file (with a shared temp name, writes failed and reads saw
        // truncated files).
        let dir = std::env::temp_dir().join(format!("dram-atomic-race-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("m.safetensors");
        atomic_write(&p, &[1u8; 65536]).unwrap();
        let done = std::sync::atomic::AtomicBool::new(false);
        std::thread::scope(|s| {
            let writers: Vec<_> = [1u8, 2]
                .into_iter()
                .map(|b| {
                    let p = &p;
                    s.spawn(move || (0..100).all(|_| atomic_write(p, &[b; 65536]).is_ok()))
                })
                .collect();
            let reader = s.spawn(|| {
                let mut torn = 0;
                while !done.load(std::sync::atomic::Ordering::Relaxed) {
                    let Ok(b) = std::fs::read(&p) else {
                        torn += 1;
                        continue;
                    };
                    if b.len() != 65536 || b.iter().any(|&x| x != b[0]) {
                        torn += 1;
                    }
                }
                torn
            });
            let written: Vec<bool> = writers.into_iter().map(|w| w.join().unwrap()).collect();
            done.store(true, std::sync::atomic::Ordering::Relaxed);
            let torn = reader.join().unwrap();
            assert_eq!(written, [true, true], "a write failed");
            assert_eq!(torn, 0, "torn reads");
        });
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1, "temp files left");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// `Model::load` reads the header first and the data only for a dram
    /// model: a file far larger than its tensors (sparse, 64 GiB here) is
    /// refused after the header, where reading it whole asked for 64 GiB.
    #[test]
    fn load_refuses_a_wrong_file_before_reading_its_data() {
        let dir = std::env::temp_dir().join(format!("dram-model-bounded-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let m = random_model(Kind::Dram, Variant::Tcn, 3);
        let bytes = m.to_safetensors(&[]).unwrap();
        let path = dir.join("huge.safetensors");
        std::fs::write(&path, &bytes).unwrap();
        std::fs::OpenOptions::new().write(true).open(&path).unwrap().set_len(64 << 30).unwrap();
        let e = Model::load(&path).unwrap_err().to_string();
        assert!(e.contains("bytes after the last tensor are not covered"), "{e}");
        assert!(e.contains("huge.safetensors"), "{e}");
        // Another model's tensors: refused by name from the header alone.
        let other = rewrite(&bytes, |ts, _| ts[0].0 = "model.embed_tokens.weight".into());
        std::fs::write(&path, &other).unwrap();
        let e = Model::load(&path).unwrap_err().to_string();
        assert!(e.contains("unexpected tensor \"model.embed_tokens.weight\""), "{e}");
        // A shape that differs is refused before the data, with the same
        // message as from memory.
        let wrong = rewrite(&bytes, |ts, _| {
            let t = ts.iter_mut().find(|t| t.1.len() == 3).unwrap();
            t.1[0] += 1;
            let n: usize = t.1.iter().product();
            t.2.resize(n, 0.0);
        });
        std::fs::write(&path, &wrong).unwrap();
        let e = Model::load(&path).unwrap_err().to_string();
        assert_eq!(e, Model::from_safetensors(&wrong, &path.display().to_string()).unwrap_err().to_string());
        assert!(e.contains("has shape"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A pipe has no length: its header says where the data ends, and a
    /// pipe that ends early or runs on is refused.
    #[cfg(unix)]
    #[test]
    fn load_reads_a_pipe_by_its_header() {
        let dir = std::env::temp_dir().join(format!("dram-model-pipe-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let m = random_model(Kind::Dram, Variant::Lstm, 4);
        let bytes = m.to_safetensors(&[]).unwrap();
        let fifo = dir.join("model.fifo");
        let ok = std::process::Command::new("mkfifo").arg(&fifo).status().map(|s| s.success()).unwrap_or(false);
        if !ok {
            eprintln!("mkfifo unavailable; skipped");
            return;
        }
        let feed = |data: Vec<u8>| {
            let fifo = fifo.clone();
            std::thread::spawn(move || {
                use std::io::Write;
                let mut w = std::fs::OpenOptions::new().write(true).open(&fifo).unwrap();
                let _ = w.write_all(&data);
            })
        };
        let t = feed(bytes.clone());
        let l = Model::load(&fifo).unwrap();
        t.join().unwrap();
        assert_eq!(l.model.params(), m.params());
        assert_eq!(l.model.norm(), m.norm());
        let t = feed(bytes[..bytes.len() - 5].to_vec());
        let e = Model::load(&fifo).unwrap_err().to_string();
        t.join().unwrap();
        assert!(
            e.contains(&format!("ends at byte {}, but its tensors run to byte {}", bytes.len() - 5, bytes.len())),
            "{e}"
        );
        let mut longer = bytes.clone();
        longer.extend_from_slice(b"tail");
        let t = feed(longer);
        let e = Model::load(&fifo).unwrap_err().to_string();
        t.join().unwrap();
        assert!(e.contains(&format!("runs on past byte {}", bytes.len())), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
