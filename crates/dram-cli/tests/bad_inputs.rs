//! The catalogue of bad inputs a user can meet: one row per case, across the
//! `dram` tool, the libraries and the C ABI. Each row asserts the exact kind
//! of error (exit code and message for the tool, error variant for the
//! libraries, status for the C ABI) and that the message names the culprit
//! (the file, tensor, field, stream or argument).
//!
//! `DRAM_PRINT_CATALOGUE=1 cargo test -p dram-cli --release --test bad_inputs -- --nocapture`
//! prints the catalogue as a Markdown table (the README's troubleshooting
//! section lists it).

mod common;

use common::{TINY_TRAINING, dram, ok};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// What a row observed: a kind and a message.
struct Seen {
    kind: String,
    message: String,
}

struct Row {
    area: &'static str,
    input: &'static str,
    kind: &'static str,
    culprit: String,
    run: Box<dyn Fn(&Fixture) -> Seen>,
}

/// A small dataset and models built once for all rows.
struct Fixture {
    dir: PathBuf,
    data: PathBuf,
    data30: PathBuf,
    model: PathBuf,
    model_bytes: Vec<u8>,
    session: PathBuf,
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap().keep();
        ok(dram().args(["synth", "--out"]).arg(dir.join("synth")).args([
            "--sessions",
            "3",
            "--minutes",
            "0.2",
            "--seed",
            "5",
        ]));
        ok(dram()
            .arg("import")
            .arg(dir.join("synth"))
            .arg("--out")
            .arg(dir.join("data"))
            .args(["--features", "log-energy"]));
        ok(dram().arg("import").arg(dir.join("synth")).arg("--out").arg(dir.join("data30")).args([
            "--features",
            "log-energy",
            "--fps",
            "30",
        ]));
        let model = dir.join("m.safetensors");
        ok(dram()
            .args(["train", "--sessions"])
            .arg(dir.join("data"))
            .args(["--kind", "dram"])
            .args(TINY_TRAINING)
            .arg("--out")
            .arg(&model));
        let session = std::fs::read_dir(dir.join("data/sessions")).unwrap().map(|e| e.unwrap().path()).min().unwrap();
        Fixture {
            model_bytes: std::fs::read(&model).unwrap(),
            data: dir.join("data"),
            data30: dir.join("data30"),
            model,
            session,
            dir,
        }
    })
}

/// A table of the seven TCN models of the tiny preset, trained one step each
/// on the fixture's data (built once); its directory and the arguments that
/// made it, the budget last.
fn small_table(f: &Fixture) -> &'static (PathBuf, Vec<String>) {
    static T: OnceLock<(PathBuf, Vec<String>)> = OnceLock::new();
    T.get_or_init(|| {
        let dir = f.dir.join("small_table");
        let mut args = s(&["table", "--data"]);
        args.extend([p(&f.data), "--out".into(), p(&dir)]);
        args.extend(s(&["--variants", "tcn", "--preset", "tiny", "-q", "--budget", "1"]));
        ok(dram().args(&args));
        (dir, args)
    })
}

/// `dram render` of the fixture's model and session into `bad/<out>` with
/// `--seed-seconds <seconds>`.
fn render_seed(f: &Fixture, out: &str, seconds: &str) -> Seen {
    let mut a = vec!["render".into(), "--model".into(), p(&f.model), "--session".into(), p(&f.session)];
    a.extend(["--out".into(), p(&f.dir.join("bad").join(out)), "--seed-seconds".into(), seconds.into()]);
    cli(a)
}

/// Copies the directory `from` to `to` (files and subdirectories).
fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).unwrap();
        }
    }
}

/// Takes the constant offsets out of an evaluation report, as `dram eval`
/// wrote it before it computed them.
fn strip_offsets(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(m) => {
            for k in ["groups_offset", "groups_offset_free", "avg_offset_free_cm"] {
                m.remove(k);
            }
            m.values_mut().for_each(strip_offsets);
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(strip_offsets),
        _ => {}
    }
}

/// Runs `dram` with `args`; the kind is `exit N`.
fn cli(args: Vec<String>) -> Seen {
    let out = dram().args(&args).output().unwrap();
    Seen {
        kind: format!("exit {}", out.status.code().unwrap_or(-1)),
        message: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

fn s(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

fn p(path: &Path) -> String {
    path.display().to_string()
}

/// A directory `bad/<name>` holding the fixture's first take (`synth_000`:
/// two BVH and two WAV files), those of its files `keep` accepts.
fn take_copy(f: &Fixture, name: &str, keep: impl Fn(&str) -> bool) -> PathBuf {
    let d = f.dir.join("bad").join(name);
    std::fs::create_dir_all(&d).unwrap();
    for e in std::fs::read_dir(f.dir.join("synth")).unwrap() {
        let e = e.unwrap();
        let n = e.file_name().to_string_lossy().into_owned();
        if n.starts_with("synth_000") && keep(&n) {
            std::fs::copy(e.path(), d.join(&n)).unwrap();
        }
    }
    d
}

/// The arguments of `dram import <dir> --out bad/<out> --features log-energy`.
fn import_args(f: &Fixture, dir: &Path, out: &str) -> Vec<String> {
    vec![
        "import".into(),
        p(dir),
        "--out".into(),
        p(&f.dir.join("bad").join(out)),
        "--features".into(),
        "log-energy".into(),
    ]
}

/// `dram import <dir> --out bad/<out> --features log-energy`.
fn import_cli(f: &Fixture, dir: &Path, out: &str) -> Seen {
    cli(import_args(f, dir, out))
}

/// A copy of the fixture's first session with one file replaced.
fn session_with(f: &Fixture, name: &str, file: &str, bytes: &[u8]) -> PathBuf {
    let d = f.dir.join("bad").join(name);
    std::fs::create_dir_all(&d).unwrap();
    for e in std::fs::read_dir(&f.session).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), d.join(e.file_name())).unwrap();
    }
    std::fs::write(d.join(file), bytes).unwrap();
    d
}

/// Runs `dram args`; unless each of `files` keeps its bytes (one that was
/// not there stays away), the kind names the first one the command replaced.
fn refused_keeping(args: Vec<String>, files: &[&Path]) -> Seen {
    let before: Vec<Option<Vec<u8>>> = files.iter().map(|f| std::fs::read(f).ok()).collect();
    let seen = cli(args);
    for (f, b) in files.iter().zip(before) {
        if std::fs::read(f).ok() != b {
            return Seen { kind: format!("{} was replaced", f.display()), message: seen.message };
        }
    }
    seen
}

/// A copy of the fixture's 90 fps dataset at `bad/<name>`.
fn data_copy(f: &Fixture, name: &str) -> PathBuf {
    let d = f.dir.join("bad").join(name);
    copy_dir(&f.data, &d);
    d
}

/// A copy of the fixture's model at `bad/<name>`.
fn model_copy(f: &Fixture, name: &str) -> PathBuf {
    let m = f.dir.join("bad").join(name);
    std::fs::create_dir_all(m.parent().unwrap()).unwrap();
    std::fs::write(&m, &f.model_bytes).unwrap();
    m
}

/// The names in `dir`, sorted.
fn listing(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> =
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

/// A JSON joint map at `path` that maps each model joint to the joint of
/// that name (what the built-in map `dram` does for the synthetic rig).
fn joint_map_file(path: &Path) {
    let joints: serde_json::Map<String, serde_json::Value> =
        dram_data::MODEL_JOINTS.iter().map(|j| (j.to_string(), serde_json::json!(j))).collect();
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, serde_json::json!({"name": "mine", "joints": joints}).to_string()).unwrap();
}

fn npy_f32(rows: usize, cols: usize, data: &[f32]) -> Vec<u8> {
    dram_data::npy::to_bytes(&dram_data::npy::Array2::new(rows, cols, data.to_vec()).unwrap())
}

fn model_err(r: Result<dram_model::LoadedModel, dram_model::ModelError>) -> Seen {
    match r {
        Ok(_) => Seen { kind: "ok".into(), message: String::new() },
        Err(e) => Seen { kind: model_kind(&e).into(), message: e.to_string() },
    }
}

fn model_kind(e: &dram_model::ModelError) -> &'static str {
    use dram_model::ModelError::*;
    match e {
        Shape(_) => "ModelError::Shape",
        Config { .. } => "ModelError::Config",
        File { .. } => "ModelError::File",
        NonFinite { .. } => "ModelError::NonFinite",
        Io { .. } => "ModelError::Io",
        Incompatible(_) => "ModelError::Incompatible",
    }
}

/// The fixture's model file rewritten by `f` (tensors and metadata).
fn rewritten(
    bytes: &[u8],
    f: impl Fn(&mut Vec<(String, Vec<usize>, Vec<f32>, String)>, &mut Vec<(String, String)>),
) -> Vec<u8> {
    use dram_model::safetensors::{TensorRef, f32_values, parse, serialize};
    let parsed = parse(bytes).unwrap();
    let mut ts: Vec<(String, Vec<usize>, Vec<f32>, String)> = parsed
        .entries
        .iter()
        .map(|e| (e.name.clone(), e.shape.clone(), f32_values(bytes, e).unwrap(), "F32".to_string()))
        .collect();
    let mut meta = parsed.metadata.clone();
    f(&mut ts, &mut meta);
    let refs: Vec<TensorRef<'_>> = ts.iter().map(|(n, sh, d, _)| TensorRef { name: n, shape: sh, data: d }).collect();
    let mut out = serialize(&refs, &meta).unwrap();
    // A dtype change is patched into the header text, keeping its length:
    // the tensor was written as F32 [n/2], it becomes F16 [n] (same bytes).
    let hlen = u64::from_le_bytes(out[..8].try_into().unwrap()) as usize;
    for (n, sh, _, dt) in &ts {
        if dt != "F32" {
            let needle = format!("\"{n}\":{{\"dtype\":\"F32\",\"shape\":[{}]", sh[0]);
            let with = format!("\"{n}\":{{\"dtype\":\"{dt}\",\"shape\":[{}]", sh[0] * 2);
            assert_eq!(needle.len(), with.len(), "the patch must keep the header length");
            let header = String::from_utf8(out[8..8 + hlen].to_vec()).unwrap().replacen(&needle, &with, 1);
            out[8..8 + hlen].copy_from_slice(header.as_bytes());
        }
    }
    out
}

fn capi(f: &Fixture, case: &str) -> Seen {
    use dram_capi::*;
    use std::ptr::{null, null_mut};
    let mut model: *mut DramModel = null_mut();
    let mut other: *mut DramModel = null_mut();
    let mut sess: *mut DramSession = null_mut();
    let (a, pdim) = (2usize, 48usize);
    let (x, yh, mut out) = (vec![0.1f32; a], vec![0.2f32; pdim], vec![0.0f32; pdim]);
    // Safety: every pointer passed below is either valid for its length or
    // deliberately NULL (the case under test); the handles come from the
    // library and are freed at the end.
    let st = unsafe {
        match case {
            "load-junk" => dram_model_load_from_memory(b"not a model".as_ptr(), 11, &mut model),
            "load-missing" => {
                let path = std::ffi::CString::new("/nonexistent/dram/model.safetensors").unwrap();
                dram_model_load(path.as_ptr(), &mut model)
            }
            _ => {
                assert_eq!(
                    dram_model_load_from_memory(f.model_bytes.as_ptr(), f.model_bytes.len(), &mut model),
                    DramStatus::Ok
                );
                assert_eq!(dram_session_new(model, &mut sess), DramStatus::Ok);
                match case {
                    "null-model" => dram_session_step(
                        null(),
                        sess,
                        x.as_ptr(),
                        a,
                        x.as_ptr(),
                        a,
                        yh.as_ptr(),
                        pdim,
                        out.as_mut_ptr(),
                        pdim,
                    ),
                    "short-pose" => dram_session_step(
                        model,
                        sess,
                        x.as_ptr(),
                        a,
                        x.as_ptr(),
                        a,
                        yh.as_ptr(),
                        pdim - 1,
                        out.as_mut_ptr(),
                        pdim,
                    ),
                    "nan" => {
                        let bad = vec![f32::NAN; a];
                        dram_session_step(
                            model,
                            sess,
                            bad.as_ptr(),
                            a,
                            x.as_ptr(),
                            a,
                            yh.as_ptr(),
                            pdim,
                            out.as_mut_ptr(),
                            pdim,
                        )
                    }
                    "other-model" => {
                        assert_eq!(
                            dram_model_load_from_memory(f.model_bytes.as_ptr(), f.model_bytes.len(), &mut other),
                            DramStatus::Ok
                        );
                        dram_session_step(
                            other,
                            sess,
                            x.as_ptr(),
                            a,
                            x.as_ptr(),
                            a,
                            yh.as_ptr(),
                            pdim,
                            out.as_mut_ptr(),
                            pdim,
                        )
                    }
                    "null-out" => dram_session_step(
                        model,
                        sess,
                        x.as_ptr(),
                        a,
                        x.as_ptr(),
                        a,
                        yh.as_ptr(),
                        pdim,
                        null_mut(),
                        pdim,
                    ),
                    other => panic!("unknown C case {other}"),
                }
            }
        }
    };
    let mut buf = vec![0u8; 1024];
    let mut len = 0usize;
    // Safety: buf is writable for its length; len is a valid out-pointer.
    unsafe {
        let _ = dram_last_error(buf.as_mut_ptr() as *mut std::os::raw::c_char, buf.len(), &mut len);
        let _ = dram_session_free(sess);
        let _ = dram_model_free(model);
        let _ = dram_model_free(other);
    }
    let message = String::from_utf8_lossy(&buf[..len.min(buf.len())]).trim_end_matches('\0').to_string();
    Seen { kind: format!("{st:?}"), message }
}

fn rows() -> Vec<Row> {
    let mut v: Vec<Row> = Vec::new();
    let mut add = |area: &'static str,
                   input: &'static str,
                   kind: &'static str,
                   culprit: &str,
                   run: Box<dyn Fn(&Fixture) -> Seen>| {
        v.push(Row { area, input, kind, culprit: culprit.to_string(), run })
    };
    // ---- the dram tool ----
    add(
        "cli train",
        "sessions directory missing",
        "exit 1",
        "/nonexistent/sessions",
        Box::new(|_| {
            cli(s(&["train", "--sessions", "/nonexistent/sessions", "--kind", "dram", "--out", "/tmp/x.safetensors"]))
        }),
    );
    add(
        "cli train",
        "directory without sessions",
        "exit 1",
        "no feature sessions",
        Box::new(|f| {
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&f.dir.join("synth")),
                "--kind".into(),
                "dram".into(),
                "--out".into(),
                p(&f.dir.join("x.st")),
            ])
        }),
    );
    add(
        "cli train",
        "unknown kind",
        "exit 2",
        "unknown kind \"dramm\"",
        Box::new(|f| {
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&f.data),
                "--kind".into(),
                "dramm".into(),
                "--out".into(),
                "x".into(),
            ])
        }),
    );
    add(
        "cli train",
        "unknown variant",
        "exit 2",
        "unknown variant \"gru\"",
        Box::new(|f| {
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&f.data),
                "--kind".into(),
                "dram".into(),
                "--variant".into(),
                "gru".into(),
                "--out".into(),
                "x".into(),
            ])
        }),
    );
    add(
        "cli train",
        "a single session, no validation",
        "exit 1",
        "at least one more for validation",
        Box::new(|f| {
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&f.session),
                "--kind".into(),
                "dram".into(),
                "--preset".into(),
                "tiny".into(),
                "--out".into(),
                p(&f.dir.join("y.st")),
            ])
        }),
    );
    add(
        "cli train",
        "NaN in a stream",
        "exit 1",
        "human_audio",
        Box::new(|f| {
            let a = dram_data::npy::read(&f.session.join("human_audio.npy")).unwrap();
            let mut d = a.data.clone();
            d[7] = f32::NAN;
            let bad = session_with(f, "nan", "human_audio.npy", &npy_f32(a.rows, a.cols, &d));
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&bad),
                "--val".into(),
                p(&f.session),
                "--kind".into(),
                "dram".into(),
                "--preset".into(),
                "tiny".into(),
                "--out".into(),
                p(&f.dir.join("z.st")),
            ])
        }),
    );
    add(
        "cli train",
        "truncated npy",
        "exit 1",
        "avatar_pose.npy",
        Box::new(|f| {
            let bytes = std::fs::read(f.session.join("avatar_pose.npy")).unwrap();
            let bad = session_with(f, "trunc", "avatar_pose.npy", &bytes[..bytes.len() / 2]);
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&bad),
                "--kind".into(),
                "dram".into(),
                "--out".into(),
                "x".into(),
            ])
        }),
    );
    add(
        "cli train",
        "streams of different lengths",
        "exit 1",
        "avatar_audio.npy",
        Box::new(|f| {
            let a = dram_data::npy::read(&f.session.join("avatar_audio.npy")).unwrap();
            let bad = session_with(
                f,
                "short",
                "avatar_audio.npy",
                &npy_f32(a.rows - 5, a.cols, &a.data[..(a.rows - 5) * a.cols]),
            );
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&bad),
                "--kind".into(),
                "dram".into(),
                "--out".into(),
                "x".into(),
            ])
        }),
    );
    add(
        "cli train",
        "wrong dtype in npy (int32)",
        "exit 1",
        "human_pose.npy",
        Box::new(|f| {
            let mut bytes = std::fs::read(f.session.join("human_pose.npy")).unwrap();
            let at = bytes.windows(3).position(|w| w == b"<f4").unwrap();
            bytes[at + 1] = b'i';
            let bad = session_with(f, "dtype", "human_pose.npy", &bytes);
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&bad),
                "--kind".into(),
                "dram".into(),
                "--out".into(),
                "x".into(),
            ])
        }),
    );
    add(
        "cli train",
        "sessions at different frame rates",
        "exit 1",
        "fps",
        Box::new(|f| {
            let s30 = std::fs::read_dir(f.data30.join("sessions")).unwrap().map(|e| e.unwrap().path()).max().unwrap();
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&f.session),
                p(&s30),
                "--kind".into(),
                "dram".into(),
                "--out".into(),
                "x".into(),
            ])
        }),
    );
    add(
        "cli train",
        "negative learning rate",
        "exit 1",
        "lr",
        Box::new(|f| {
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&f.data),
                "--kind".into(),
                "dram".into(),
                "--preset".into(),
                "tiny".into(),
                "--lr=-1".into(),
                "--out".into(),
                p(&f.dir.join("q.st")),
            ])
        }),
    );
    add(
        "cli train",
        "pseudo-Huber scale of 0",
        "exit 1",
        "--loss-scale",
        Box::new(|f| {
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&f.data),
                "--kind".into(),
                "dram".into(),
                "--loss".into(),
                "pseudo-huber".into(),
                "--loss-scale".into(),
                "0".into(),
                "--out".into(),
                p(&f.dir.join("q.st")),
            ])
        }),
    );
    add(
        "cli train",
        "loss weight for a joint the model does not have",
        "exit 1",
        "\"hed\": the model has no such joint",
        Box::new(|f| {
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&f.data),
                "--kind".into(),
                "dram".into(),
                "--preset".into(),
                "tiny".into(),
                "--joint-weights".into(),
                "head=4,hed=4".into(),
                "--out".into(),
                p(&f.dir.join("q.st")),
            ])
        }),
    );
    add(
        "cli train",
        "negative seconds of free-running validation",
        "exit 1",
        "free-running validation seconds must be in [0, 3600]",
        Box::new(|f| {
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&f.data),
                "--kind".into(),
                "dram".into(),
                "--preset".into(),
                "tiny".into(),
                "--val-free-run=-5".into(),
                "--out".into(),
                p(&f.dir.join("q.st")),
            ])
        }),
    );
    add(
        "cli train",
        "warm-up as long as the window",
        "exit 1",
        "warm-up frames (64) must be fewer than the window's 64 frames",
        Box::new(|f| {
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&f.data),
                "--kind".into(),
                "dram".into(),
                "--preset".into(),
                "tiny".into(),
                "--window".into(),
                "64".into(),
                "--warmup".into(),
                "64".into(),
                "--out".into(),
                p(&f.dir.join("q.st")),
            ])
        }),
    );
    add(
        "cli train",
        "residual for a kind without the avatar's pose",
        "exit 1",
        "residual",
        Box::new(|f| {
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&f.data),
                "--kind".into(),
                "human_audio".into(),
                "--preset".into(),
                "tiny".into(),
                "--residual".into(),
                "--out".into(),
                p(&f.dir.join("r.st")),
            ])
        }),
    );
    add(
        "cli train",
        "--reaction-weight on sessions without events",
        "exit 1",
        "needs annotated reactions",
        Box::new(|f| {
            // A copy of the dataset's sessions without their events.json.
            let d = f.dir.join("no_events");
            for e in std::fs::read_dir(f.data.join("sessions")).unwrap() {
                let src = e.unwrap().path();
                let dst = d.join(src.file_name().unwrap());
                std::fs::create_dir_all(&dst).unwrap();
                for g in std::fs::read_dir(&src).unwrap() {
                    let g = g.unwrap();
                    if g.file_name() != "events.json" {
                        std::fs::copy(g.path(), dst.join(g.file_name())).unwrap();
                    }
                }
            }
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&d),
                "--kind".into(),
                "dram".into(),
                "--preset".into(),
                "tiny".into(),
                "--reaction-weight".into(),
                "5".into(),
                "--out".into(),
                p(&f.dir.join("rw.st")),
            ])
        }),
    );
    add(
        "cli train",
        "--reaction-weight of 0",
        "exit 1",
        "--reaction-weight: the weight must be a positive number",
        Box::new(|f| {
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&f.data),
                "--kind".into(),
                "dram".into(),
                "--reaction-weight".into(),
                "0".into(),
                "--out".into(),
                p(&f.dir.join("rw0.st")),
            ])
        }),
    );
    add(
        "cli train",
        "--reaction-weight of an unknown reaction type",
        "exit 1",
        "unknown reaction type \"nods\" (types: nod, posture_shift)",
        Box::new(|f| {
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&f.data),
                "--kind".into(),
                "dram".into(),
                "--reaction-weight".into(),
                "nods=20,posture_shift=40".into(),
                "--out".into(),
                p(&f.dir.join("rw1.st")),
            ])
        }),
    );
    add(
        "cli train",
        "--ema of 1",
        "exit 1",
        "the weight average's beta must be in [0, 1)",
        Box::new(|f| {
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&f.data),
                "--kind".into(),
                "dram".into(),
                "--ema".into(),
                "1".into(),
                "--out".into(),
                p(&f.dir.join("ema1.st")),
            ])
        }),
    );
    add(
        "cli train",
        "--weight-decay of lr or more",
        "exit 1",
        "weight decay must be a finite number >= 0 with lr * weight decay below 1",
        Box::new(|f| {
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&f.data),
                "--kind".into(),
                "dram".into(),
                "--weight-decay".into(),
                "1000".into(),
                "--out".into(),
                p(&f.dir.join("wd.st")),
            ])
        }),
    );
    add(
        "cli train",
        "--dropout of 1",
        "exit 1",
        "dropout must be in [0, 1)",
        Box::new(|f| {
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&f.data),
                "--kind".into(),
                "dram".into(),
                "--dropout".into(),
                "1".into(),
                "--out".into(),
                p(&f.dir.join("do1.st")),
            ])
        }),
    );
    add(
        "cli train",
        "--dropout for an LSTM of one layer",
        "exit 1",
        "dropout acts between LSTM layers (as PyTorch's nn.LSTM), and this model has 1",
        Box::new(|f| {
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&f.data),
                "--kind".into(),
                "dram".into(),
                "--variant".into(),
                "lstm".into(),
                "--preset".into(),
                "tiny".into(),
                "--dropout".into(),
                "0.1".into(),
                "--out".into(),
                p(&f.dir.join("dol.st")),
            ])
        }),
    );
    add(
        "cli train",
        "--delta-outside-reactions without reaction weights",
        "exit 1",
        "the delta penalty outside the reactions needs annotated reactions",
        Box::new(|f| {
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&f.data),
                "--kind".into(),
                "dram".into(),
                "--preset".into(),
                "tiny".into(),
                "--delta-weight".into(),
                "1".into(),
                "--delta-outside-reactions".into(),
                "--out".into(),
                p(&f.dir.join("dor.st")),
            ])
        }),
    );
    add(
        "cli train",
        "--delta-free-joints naming a joint the model lacks",
        "exit 1",
        "delta-free joint \"hips\": the model has no such joint; its joints: spine, chest",
        Box::new(|f| {
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&f.data),
                "--kind".into(),
                "dram".into(),
                "--preset".into(),
                "tiny".into(),
                "--delta-weight".into(),
                "1".into(),
                "--delta-free-joints".into(),
                "spine,hips".into(),
                "--out".into(),
                p(&f.dir.join("dfj.st")),
            ])
        }),
    );
    add(
        "cli train",
        "--delta-free-joints with a share of the penalty outside [0, 1]",
        "exit 1",
        "delta-free joint \"spine=2\": the share of the penalty \"2\" is not a number in [0, 1]",
        Box::new(|f| {
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&f.data),
                "--kind".into(),
                "dram".into(),
                "--preset".into(),
                "tiny".into(),
                "--delta-weight".into(),
                "1".into(),
                "--delta-free-joints".into(),
                "spine=2".into(),
                "--out".into(),
                p(&f.dir.join("dfs.st")),
            ])
        }),
    );
    add(
        "cli train",
        "--recipe react on sessions at 90 fps",
        "exit 1",
        "--recipe react: its figures were measured on sessions at 30 fps, but",
        Box::new(|f| {
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&f.data),
                "--kind".into(),
                "dram".into(),
                "--preset".into(),
                "tiny".into(),
                "--recipe".into(),
                "react".into(),
                "--out".into(),
                p(&f.dir.join("recipe90.st")),
            ])
        }),
    );
    add(
        "cli compare",
        "a model file instead of an evaluation report",
        "exit 1",
        "m.safetensors: not JSON",
        Box::new(|f| cli(vec!["compare".into(), p(&f.model), p(&f.model)])),
    );
    add(
        "cli compare",
        "--group naming no joint group",
        "exit 1",
        "--group \"hed\": expected one of Torso, Head, Neck, RArm, LArm, RWrist, LWrist",
        Box::new(|f| cli(vec!["compare".into(), p(&f.model), p(&f.model), "--group".into(), "hed".into()])),
    );
    add(
        "cli train",
        "negative --input-noise",
        "exit 1",
        "training settings: input noise must be a finite number >= 0",
        Box::new(|f| {
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&f.data),
                "--kind".into(),
                "dram".into(),
                "--preset".into(),
                "tiny".into(),
                "--input-noise=-1".into(),
                "--out".into(),
                p(&f.dir.join("noise.st")),
            ])
        }),
    );
    add(
        "cli train",
        "--input-offset that is not a number (NaN)",
        "exit 1",
        "training settings: input offset must be a finite number >= 0",
        Box::new(|f| {
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&f.data),
                "--kind".into(),
                "dram".into(),
                "--preset".into(),
                "tiny".into(),
                "--input-offset".into(),
                "nan".into(),
                "--out".into(),
                p(&f.dir.join("offset.st")),
            ])
        }),
    );
    add(
        "cli train",
        "negative --zm-offset",
        "exit 1",
        "training settings: zm offset must be a finite number >= 0",
        Box::new(|f| {
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&f.data),
                "--kind".into(),
                "dram".into(),
                "--preset".into(),
                "tiny".into(),
                "--zm-offset=-0.5".into(),
                "--out".into(),
                p(&f.dir.join("zm.st")),
            ])
        }),
    );
    add(
        "cli train",
        "--init from a model of another kind",
        "exit 1",
        "not in the initial model",
        Box::new(|f| {
            cli(vec![
                "train".into(),
                "--sessions".into(),
                p(&f.data),
                "--kind".into(),
                "avatar_monadic".into(),
                "--preset".into(),
                "tiny".into(),
                "--init".into(),
                p(&f.model),
                "--out".into(),
                p(&f.dir.join("i.st")),
            ])
        }),
    );
    add(
        "cli train",
        "resume with other settings",
        "exit 1",
        "(first difference: seed: 1 there, 2 here)",
        Box::new(|f| {
            let out = f.dir.join("res.safetensors");
            let base = |seed: &str| {
                vec![
                    "train".into(),
                    "--sessions".into(),
                    p(&f.data),
                    "--kind".into(),
                    "dram".into(),
                    "--preset".into(),
                    "tiny".into(),
                    "--epochs".into(),
                    "1".into(),
                    "--steps-per-epoch".into(),
                    "1".into(),
                    "--window".into(),
                    "16".into(),
                    "--batch".into(),
                    "2".into(),
                    "--seed".into(),
                    seed.to_string(),
                    "--quiet".into(),
                    "--out".into(),
                    p(&out),
                ]
            };
            let first = cli(base("1"));
            assert_eq!(first.kind, "exit 0", "{}", first.message);
            let mut second = base("2");
            second.extend(["--resume".to_string(), p(&out.with_extension("ckpt"))]);
            cli(second)
        }),
    );
    add(
        "cli train",
        "resume onto other recordings of the same names and lengths",
        "exit 1",
        "other recordings",
        Box::new(|f| {
            let data = f.dir.join("bad").join("resume_other_data");
            copy_dir(&f.data, &data);
            let out = f.dir.join("bad").join("other_data.safetensors");
            let mut args = s(&["train", "--sessions"]);
            args.extend([p(&data), "--out".into(), p(&out)]);
            args.extend(s(&["--kind", "dram", "--preset", "tiny", "--epochs", "1", "--steps-per-epoch", "1"]));
            args.extend(s(&["--window", "16", "--batch", "2", "--quiet"]));
            let first = cli(args.clone());
            assert_eq!(first.kind, "exit 0", "{}", first.message);
            // Every session's interlocutor pose negated (the same rotations,
            // other numbers): same names, same lengths, other recordings.
            for e in std::fs::read_dir(data.join("sessions")).unwrap() {
                let file = e.unwrap().path().join("human_pose.npy");
                let mut a = dram_data::npy::read(&file).unwrap();
                a.data.iter_mut().for_each(|v| *v = -*v);
                dram_data::npy::write(&file, &a).unwrap();
            }
            args.extend(["--resume".to_string(), p(&out.with_extension("ckpt"))]);
            cli(args)
        }),
    );
    add(
        "cli train",
        "--resume a trained model (`--resume m.safetensors`)",
        "exit 1",
        "m.safetensors: is a trained model, not a training checkpoint; to continue the run that trained it, resume from that run's checkpoint",
        Box::new(|f| {
            let mut a = vec!["train".into(), "--sessions".into(), p(&f.data), "--kind".into(), "dram".into()];
            a.extend(s(&TINY_TRAINING));
            a.extend(["--resume".into(), p(&f.model), "--out".into(), p(&f.dir.join("bad/rm.safetensors"))]);
            let seen = cli(a);
            let (ckpt, init) =
                (p(&f.model.with_extension("ckpt")), format!("--init {} (without --resume)", p(&f.model)));
            assert!(seen.message.contains(&ckpt) && seen.message.contains(&init), "{}", seen.message);
            seen
        }),
    );
    add(
        "cli train",
        "--init a training checkpoint (`--init m.ckpt`)",
        "exit 1",
        "m.ckpt: is a training checkpoint, not a trained model; to continue the run that wrote it, give it as --resume",
        Box::new(|f| {
            let ckpt = f.model.with_extension("ckpt");
            let mut a = vec!["train".into(), "--sessions".into(), p(&f.data), "--kind".into(), "dram".into()];
            a.extend(s(&TINY_TRAINING));
            a.extend(["--init".into(), p(&ckpt), "--out".into(), p(&f.dir.join("bad/ic.safetensors"))]);
            let seen = cli(a);
            assert!(seen.message.contains(&format!("--init {}:", p(&ckpt))), "{}", seen.message);
            seen
        }),
    );
    add(
        "cli train",
        "--resume a checkpoint of another model kind",
        "exit 1",
        "kind.ckpt: it is the checkpoint of a run that trains another model (kind: dram there, avatar_monadic here)",
        Box::new(|f| {
            let ckpt = f.dir.join("bad/kind.ckpt");
            std::fs::create_dir_all(ckpt.parent().unwrap()).unwrap();
            std::fs::copy(f.model.with_extension("ckpt"), &ckpt).unwrap();
            let mut a = vec!["train".into(), "--sessions".into(), p(&f.data), "--kind".into(), "avatar_monadic".into()];
            a.extend(s(&TINY_TRAINING));
            a.extend(["--resume".into(), p(&ckpt), "--out".into(), p(&f.dir.join("bad/kind.safetensors"))]);
            cli(a)
        }),
    );
    add(
        "cli train",
        "--resume a checkpoint of another model size (`--preset small`)",
        "exit 1",
        "size.ckpt: it is the checkpoint of a run that trains another model (channels (C): 8 there, 32 here)",
        Box::new(|f| {
            let ckpt = f.dir.join("bad/size.ckpt");
            std::fs::create_dir_all(ckpt.parent().unwrap()).unwrap();
            std::fs::copy(f.model.with_extension("ckpt"), &ckpt).unwrap();
            let mut a = vec!["train".into(), "--sessions".into(), p(&f.data), "--kind".into(), "dram".into()];
            // The tiny training flags, at the small preset.
            a.extend(TINY_TRAINING.iter().map(|x| if *x == "tiny" { "small".to_string() } else { x.to_string() }));
            a.extend(["--resume".into(), p(&ckpt), "--out".into(), p(&f.dir.join("bad/size.safetensors"))]);
            cli(a)
        }),
    );
    add(
        "cli train",
        "--resume a checkpoint cut short (an unfinished copy)",
        "exit 1",
        "cut.ckpt: the file is cut short",
        Box::new(|f| {
            let ckpt = f.dir.join("bad/cut.ckpt");
            std::fs::create_dir_all(ckpt.parent().unwrap()).unwrap();
            let bytes = std::fs::read(f.model.with_extension("ckpt")).unwrap();
            std::fs::write(&ckpt, &bytes[..bytes.len() / 2]).unwrap();
            let mut a = vec!["train".into(), "--sessions".into(), p(&f.data), "--kind".into(), "dram".into()];
            a.extend(s(&TINY_TRAINING));
            a.extend(["--resume".into(), p(&ckpt), "--out".into(), p(&f.dir.join("bad/cut.safetensors"))]);
            cli(a)
        }),
    );
    add(
        "cli train",
        "--resume a file that is not a checkpoint (a text file)",
        "exit 1",
        "notes.txt: cannot be read as a checkpoint",
        Box::new(|f| {
            let notes = f.dir.join("bad/notes.txt");
            std::fs::create_dir_all(notes.parent().unwrap()).unwrap();
            std::fs::write(&notes, "epoch 3 looked best\n").unwrap();
            let mut a = vec!["train".into(), "--sessions".into(), p(&f.data), "--kind".into(), "dram".into()];
            a.extend(s(&TINY_TRAINING));
            a.extend(["--resume".into(), p(&notes), "--out".into(), p(&f.dir.join("bad/notes.safetensors"))]);
            cli(a)
        }),
    );
    add(
        "cli forecast",
        "model file missing",
        "exit 1",
        "/nonexistent/model.safetensors",
        Box::new(|f| {
            cli(vec![
                "forecast".into(),
                "--model".into(),
                "/nonexistent/model.safetensors".into(),
                "--session".into(),
                p(&f.session),
                "--out".into(),
                p(&f.dir.join("fc")),
            ])
        }),
    );
    add(
        "cli forecast",
        "model file is not a model",
        "exit 1",
        "junk.safetensors",
        Box::new(|f| {
            let j = f.dir.join("junk.safetensors");
            std::fs::write(&j, b"hello, I am not a safetensors file").unwrap();
            cli(vec![
                "forecast".into(),
                "--model".into(),
                p(&j),
                "--session".into(),
                p(&f.session),
                "--out".into(),
                p(&f.dir.join("fc")),
            ])
        }),
    );
    add(
        "cli forecast",
        "session at another frame rate",
        "exit 1",
        "--fps 90",
        Box::new(|f| {
            let s30 = std::fs::read_dir(f.data30.join("sessions")).unwrap().map(|e| e.unwrap().path()).min().unwrap();
            cli(vec![
                "forecast".into(),
                "--model".into(),
                p(&f.model),
                "--session".into(),
                p(&s30),
                "--out".into(),
                p(&f.dir.join("fc")),
            ])
        }),
    );
    add(
        "cli forecast",
        "model of other audio features",
        "exit 1",
        "audio features have 2 dimensions",
        Box::new(|f| {
            let joints: Vec<String> = dram_data::skeleton::MODEL_JOINTS.iter().map(|s| s.to_string()).collect();
            let m = dram_model::Model::init(
                dram_model::ModelConfig::new(
                    dram_model::Kind::Dram,
                    dram_model::Variant::Tcn,
                    dram_model::Preset::Tiny,
                    25,
                    joints,
                    90.0,
                )
                .unwrap(),
                1,
            )
            .unwrap();
            let path = f.dir.join("a25.safetensors");
            m.save(&path, &[]).unwrap();
            cli(vec![
                "forecast".into(),
                "--model".into(),
                p(&path),
                "--session".into(),
                p(&f.session),
                "--out".into(),
                p(&f.dir.join("fc")),
            ])
        }),
    );
    add(
        "cli forecast",
        "session shorter than the seed",
        "exit 1",
        "--seed-frames 100000",
        Box::new(|f| {
            cli(vec![
                "forecast".into(),
                "--model".into(),
                p(&f.model),
                "--session".into(),
                p(&f.session),
                "--out".into(),
                p(&f.dir.join("fc")),
                "--seed-frames".into(),
                "100000".into(),
            ])
        }),
    );
    add(
        "cli forecast",
        "`--bvh-onto` a rig without the model's joints",
        "exit 1",
        "rig.bvh: joint map",
        Box::new(|f| {
            let take = std::fs::read_dir(f.dir.join("synth"))
                .unwrap()
                .map(|e| e.unwrap().path())
                .find(|p| p.to_string_lossy().ends_with("_main-agent.bvh"))
                .unwrap();
            let text =
                std::fs::read_to_string(take).unwrap().replace("l_wrist", "l_hand_x").replace("l_elbow", "l_forearm_x");
            let rig = f.dir.join("rig.bvh");
            std::fs::write(&rig, text).unwrap();
            cli(vec![
                "forecast".into(),
                "--model".into(),
                p(&f.model),
                "--session".into(),
                p(&f.session),
                "--out".into(),
                p(&f.dir.join("fc_rig")),
                "--bvh".into(),
                p(&f.dir.join("x.bvh")),
                "--bvh-onto".into(),
                p(&rig),
            ])
        }),
    );
    add(
        "cli forecast",
        "`--joint-map` neither a file nor a built-in map",
        "exit 1",
        "--joint-map nope: no such file, and not a built-in map",
        Box::new(|f| {
            let take = f.dir.join("synth").join("synth_000_main-agent.bvh");
            cli(vec![
                "forecast".into(),
                "--model".into(),
                p(&f.model),
                "--session".into(),
                p(&f.session),
                "--out".into(),
                p(&f.dir.join("fc_map")),
                "--bvh".into(),
                p(&f.dir.join("x.bvh")),
                "--bvh-onto".into(),
                p(&take),
                "--joint-map".into(),
                "nope".into(),
            ])
        }),
    );
    add(
        "cli forecast",
        "`--joint-map` a built-in map that does not fit the rig",
        "exit 1",
        "--joint-map genea does not fit this rig",
        Box::new(|f| {
            let take = f.dir.join("synth").join("synth_000_main-agent.bvh");
            cli(vec![
                "forecast".into(),
                "--model".into(),
                p(&f.model),
                "--session".into(),
                p(&f.session),
                "--out".into(),
                p(&f.dir.join("fc_map")),
                "--bvh".into(),
                p(&f.dir.join("x.bvh")),
                "--bvh-onto".into(),
                p(&take),
                "--joint-map".into(),
                "genea".into(),
            ])
        }),
    );
    add(
        "cli forecast",
        "`--bvh` in a directory that does not exist",
        "exit 1",
        "x.bvh: the directory",
        Box::new(|f| {
            cli(vec![
                "forecast".into(),
                "--model".into(),
                p(&f.model),
                "--session".into(),
                p(&f.session),
                "--out".into(),
                p(&f.dir.join("fc_nodir")),
                "--bvh".into(),
                p(&f.dir.join("no").join("x.bvh")),
            ])
        }),
    );
    add(
        "cli forecast",
        "`--bvh` the `--bvh-onto` rig itself",
        "exit 1",
        "rig_itself.bvh: is the rig --bvh-onto",
        Box::new(|f| {
            let rig = f.dir.join("rig_itself.bvh");
            std::fs::copy(f.dir.join("synth").join("synth_000_main-agent.bvh"), &rig).unwrap();
            let seen = cli(vec![
                "forecast".into(),
                "--model".into(),
                p(&f.model),
                "--session".into(),
                p(&f.session),
                "--out".into(),
                p(&f.dir.join("fc_itself")),
                "--bvh".into(),
                p(&rig),
                "--bvh-onto".into(),
                p(&rig),
            ]);
            let before = std::fs::read(f.dir.join("synth").join("synth_000_main-agent.bvh")).unwrap();
            if std::fs::read(&rig).unwrap() != before {
                return Seen { kind: "the rig was replaced".into(), message: seen.message };
            }
            seen
        }),
    );
    add(
        "cli forecast",
        "`--bvh` the session's recorded BVH",
        "exit 1",
        "is the session's recorded avatar BVH",
        Box::new(|f| {
            let meta: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(f.session.join("meta.json")).unwrap()).unwrap();
            let recorded = PathBuf::from(meta["source"]["avatar"]["bvh"].as_str().unwrap());
            let before = std::fs::read(&recorded).unwrap();
            let seen = cli(vec![
                "forecast".into(),
                "--model".into(),
                p(&f.model),
                "--session".into(),
                p(&f.session),
                "--out".into(),
                p(&f.dir.join("fc_recorded")),
                "--bvh".into(),
                p(&recorded),
            ]);
            if std::fs::read(&recorded).unwrap() != before {
                // Put the recording back for the other rows.
                std::fs::write(&recorded, &before).unwrap();
                return Seen { kind: "the recording was replaced".into(), message: seen.message };
            }
            seen
        }),
    );
    add(
        "cli forecast",
        "BVH for a session without a skeleton",
        "exit 1",
        "no skeleton",
        Box::new(|f| {
            let meta = std::fs::read_to_string(f.session.join("meta.json")).unwrap();
            let mut j: serde_json::Value = serde_json::from_str(&meta).unwrap();
            j.as_object_mut().unwrap().remove("skeleton");
            let bad = session_with(f, "noskel", "meta.json", j.to_string().as_bytes());
            cli(vec![
                "forecast".into(),
                "--model".into(),
                p(&f.model),
                "--session".into(),
                p(&bad),
                "--out".into(),
                p(&f.dir.join("fc")),
                "--bvh".into(),
                p(&f.dir.join("x.bvh")),
            ])
        }),
    );
    add(
        "cli import",
        "output directory exists",
        "exit 1",
        "pass --overwrite to replace it",
        Box::new(|f| {
            cli(vec![
                "import".into(),
                p(&f.dir.join("synth")),
                "--out".into(),
                p(&f.data),
                "--features".into(),
                "log-energy".into(),
            ])
        }),
    );
    add(
        "cli import",
        "a take's WAV missing",
        "exit 1",
        "_interloctr.wav",
        Box::new(|f| {
            let d = take_copy(f, "nowav", |n| !n.ends_with("_interloctr.wav"));
            import_cli(f, &d, "nowav-out")
        }),
    );
    add(
        "cli import",
        "a manifest naming one WAV for both people, without channels",
        "exit 1",
        "name each person's channel",
        Box::new(|f| {
            let d = take_copy(f, "onewav", |_| true);
            let take = serde_json::json!({"name": "synth_000",
                "avatar_bvh": "synth_000_main-agent.bvh", "avatar_wav": "synth_000_main-agent.wav",
                "human_bvh": "synth_000_interloctr.bvh", "human_wav": "synth_000_main-agent.wav"});
            std::fs::write(d.join("manifest.json"), serde_json::json!({"takes": [take]}).to_string()).unwrap();
            import_cli(f, &d.join("manifest.json"), "onewav-out")
        }),
    );
    add(
        "cli import",
        "--human-channel 2 for mono WAVs",
        "exit 1",
        "channel 2 asked for, the file has 1",
        Box::new(|f| {
            let d = take_copy(f, "channel2", |_| true);
            let mut a = import_args(f, &d, "channel2-out");
            a.extend(["--human-channel".into(), "2".into()]);
            cli(a)
        }),
    );
    add(
        "cli import",
        "truncated BVH",
        "exit 1",
        "line",
        Box::new(|f| {
            let d = take_copy(f, "trunc-bvh", |_| true);
            let b = d.join("synth_000_main-agent.bvh");
            let text = std::fs::read_to_string(&b).unwrap();
            std::fs::write(&b, &text[..text.find("MOTION").unwrap() - 10]).unwrap();
            import_cli(f, &d, "trunc-out")
        }),
    );
    add(
        "cli import",
        "a BVH whose frame time no recording has (1e9 s)",
        "exit 1",
        "frame time 1e9 s is outside 0.00001 to 10 s",
        Box::new(|f| {
            let d = take_copy(f, "frametime-bvh", |_| true);
            let b = d.join("synth_000_main-agent.bvh");
            let text = std::fs::read_to_string(&b).unwrap();
            let i = text.find("Frame Time:").unwrap();
            let j = i + text[i..].find('\n').unwrap();
            std::fs::write(&b, format!("{}Frame Time: 1e9{}", &text[..i], &text[j..])).unwrap();
            import_cli(f, &d, "frametime-out")
        }),
    );
    add(
        "cli import",
        "unknown audio features",
        "exit 1",
        "unknown audio features \"mfcc\"",
        Box::new(|f| {
            cli(vec![
                "import".into(),
                p(&f.dir.join("synth")),
                "--out".into(),
                p(&f.dir.join("nf")),
                "--features".into(),
                "mfcc".into(),
            ])
        }),
    );
    add(
        "cli features",
        "empty WAV file",
        "exit 1",
        "empty.wav",
        Box::new(|f| {
            let w = f.dir.join("empty.wav");
            std::fs::write(&w, b"").unwrap();
            cli(vec!["features".into(), "--wav".into(), p(&w), "--out".into(), p(&f.dir.join("e.npy"))])
        }),
    );
    add(
        "cli features",
        "not a WAV",
        "exit 1",
        "text.wav",
        Box::new(|f| {
            let w = f.dir.join("text.wav");
            std::fs::write(&w, b"RIFX this is not audio at all, just text pretending").unwrap();
            cli(vec!["features".into(), "--wav".into(), p(&w), "--out".into(), p(&f.dir.join("t.npy"))])
        }),
    );
    add(
        "cli features",
        "NaN sample in a float WAV",
        "exit 1",
        "nan.wav: sample frame 800, channel 0",
        Box::new(|f| {
            // 0.1 s of 32-bit float mono at 16 kHz, a NaN at frame 800.
            let samples: Vec<f32> = (0..1600).map(|i| if i == 800 { f32::NAN } else { 0.01 }).collect();
            let mut w = b"RIFF".to_vec();
            w.extend_from_slice(&(36 + 4 * samples.len() as u32).to_le_bytes());
            w.extend_from_slice(
                b"WAVEfmt \x10\x00\x00\x00\x03\x00\x01\x00\x80\x3e\x00\x00\x00\xfa\x00\x00\x04\x00\x20\x00data",
            );
            w.extend_from_slice(&(4 * samples.len() as u32).to_le_bytes());
            w.extend(samples.iter().flat_map(|v| v.to_le_bytes()));
            let path = f.dir.join("nan.wav");
            std::fs::write(&path, w).unwrap();
            cli(vec!["features".into(), "--wav".into(), p(&path), "--out".into(), p(&f.dir.join("n.npy"))])
        }),
    );
    add(
        "cli features",
        "channel out of range",
        "exit 1",
        "channel",
        Box::new(|f| {
            let w = std::fs::read_dir(f.dir.join("synth"))
                .unwrap()
                .map(|e| e.unwrap().path())
                .find(|p| p.extension().is_some_and(|e| e == "wav"))
                .unwrap();
            cli(vec![
                "features".into(),
                "--wav".into(),
                p(&w),
                "--out".into(),
                p(&f.dir.join("c.npy")),
                "--channel".into(),
                "3".into(),
            ])
        }),
    );
    add(
        "cli synth",
        "negative minutes",
        "exit 1",
        "minutes",
        Box::new(|f| cli(vec!["synth".into(), "--out".into(), p(&f.dir.join("s2")), "--minutes=-1".into()])),
    );
    add(
        "cli synth",
        "turn-locked shift fraction above 1",
        "exit 1",
        "turn_shift_fraction = 1.5 must be a probability",
        Box::new(|f| {
            cli(vec!["synth".into(), "--out".into(), p(&f.dir.join("s3")), "--turn-shifts".into(), "1.5".into()])
        }),
    );
    add(
        "cli synth",
        "output directory exists",
        "exit 1",
        "pass --overwrite to replace it",
        Box::new(|f| cli(vec!["synth".into(), "--out".into(), p(&f.dir.join("synth"))])),
    );
    add(
        "cli demo",
        "output directory exists",
        "exit 1",
        "--force",
        Box::new(|f| cli(vec!["demo".into(), "--out".into(), p(&f.data), "--quick".into()])),
    );
    add(
        "cli demo",
        "a frame rate of 0",
        "exit 1",
        "--fps 0: expected a positive frame rate",
        Box::new(|f| cli(vec!["demo".into(), "--out".into(), p(&f.dir.join("demo0")), "--fps".into(), "0".into()])),
    );
    add(
        "cli demo",
        "--force onto a directory that is no demo's output",
        "exit 1",
        "not the output of an earlier `dram demo`",
        Box::new(|f| {
            let d = f.dir.join("bad/precious");
            std::fs::create_dir_all(d.join("sub")).unwrap();
            std::fs::write(d.join("notes.txt"), b"keep me").unwrap();
            let seen = cli(vec!["demo".into(), "--out".into(), p(&d), "--quick".into(), "--force".into()]);
            assert_eq!(std::fs::read(d.join("notes.txt")).unwrap(), b"keep me", "the directory was emptied");
            seen
        }),
    );
    add(
        "cli demo",
        "--force onto the working directory",
        "exit 1",
        "will not replace the working directory",
        Box::new(|f| {
            let d = f.dir.join("bad/cwd_demo");
            std::fs::create_dir_all(d.join("synth")).unwrap();
            std::fs::create_dir_all(d.join("data")).unwrap();
            let out = dram().current_dir(&d).args(["demo", "--out", ".", "--quick", "--force"]).output().unwrap();
            assert!(d.join("synth").is_dir(), "the working directory was emptied");
            Seen {
                kind: format!("exit {}", out.status.code().unwrap_or(-1)),
                message: String::from_utf8_lossy(&out.stderr).into_owned(),
            }
        }),
    );
    add(
        "cli demo",
        "--out is a file",
        "exit 1",
        "demo_file: is a file; give a directory",
        Box::new(|f| {
            let out = f.dir.join("bad/demo_file");
            std::fs::create_dir_all(out.parent().unwrap()).unwrap();
            std::fs::write(&out, b"notes").unwrap();
            cli(vec!["demo".into(), "--out".into(), p(&out), "--quick".into(), "--force".into()])
        }),
    );
    add(
        "cli import",
        "--overwrite onto the directory of the takes",
        "exit 1",
        "holds the input",
        Box::new(|f| {
            let d = take_copy(f, "import_onto_itself", |_| true);
            let seen = cli(vec![
                "import".into(),
                p(&d),
                "--out".into(),
                p(&d),
                "--features".into(),
                "log-energy".into(),
                "--overwrite".into(),
            ]);
            assert!(d.join("synth_000_main-agent.bvh").is_file(), "the takes were deleted");
            seen
        }),
    );
    add(
        "cli import",
        "--out is a file, with --overwrite",
        "exit 1",
        "notes.txt: is a file; give a directory",
        Box::new(|f| {
            let out = f.dir.join("bad/notes.txt");
            std::fs::create_dir_all(out.parent().unwrap()).unwrap();
            std::fs::write(&out, b"keep me").unwrap();
            let seen = cli(vec![
                "import".into(),
                p(&f.dir.join("synth")),
                "--out".into(),
                p(&out),
                "--features".into(),
                "log-energy".into(),
                "--overwrite".into(),
            ]);
            assert!(out.is_file(), "the file was replaced by the dataset");
            assert_eq!(std::fs::read(&out).unwrap(), b"keep me");
            seen
        }),
    );
    add(
        "cli forecast",
        "--out is a session directory",
        "exit 1",
        "is a session directory (it holds meta.json)",
        Box::new(|f| {
            let d = session_with(f, "forecast_onto_session", "note.txt", b"");
            let before = std::fs::read(d.join("avatar_pose.npy")).unwrap();
            let seen = cli(vec![
                "forecast".into(),
                "--model".into(),
                p(&f.model),
                "--session".into(),
                p(&d),
                "--out".into(),
                p(&d),
            ]);
            assert_eq!(std::fs::read(d.join("avatar_pose.npy")).unwrap(), before, "the recording was replaced");
            seen
        }),
    );
    add(
        "cli eval",
        "--out is the model",
        "exit 1",
        "eval_onto_model.safetensors: is the model --model",
        Box::new(|f| {
            let m = f.dir.join("bad/eval_onto_model.safetensors");
            std::fs::create_dir_all(m.parent().unwrap()).unwrap();
            std::fs::write(&m, &f.model_bytes).unwrap();
            let seen = cli(vec![
                "eval".into(),
                "--model".into(),
                p(&m),
                "--sessions".into(),
                p(&f.session),
                "--out".into(),
                p(&m),
                "--no-drift".into(),
                "--no-reaction".into(),
            ]);
            assert_eq!(std::fs::read(&m).unwrap(), f.model_bytes, "the model was replaced");
            seen
        }),
    );
    // ---- no output over one of the command's own inputs ----
    add(
        "cli eval",
        "--out a file of the dataset it reads (`split.json`)",
        "exit 1",
        "split.json: is a file of the dataset --sessions",
        Box::new(|f| {
            let d = data_copy(f, "eval_onto_split");
            let out = d.join("split.json");
            let mut a = vec!["eval".into(), "--model".into(), p(&f.model), "--sessions".into(), p(&d)];
            a.extend(["--out".into(), p(&out), "--no-drift".into(), "--no-reaction".into()]);
            refused_keeping(a, &[&out])
        }),
    );
    add(
        "cli eval",
        "--out an array of the session it reads",
        "exit 1",
        "avatar_pose.npy: is a file of the session --sessions",
        Box::new(|f| {
            let d = session_with(f, "eval_onto_session", "note.txt", b"");
            let out = d.join("avatar_pose.npy");
            let mut a = vec!["eval".into(), "--model".into(), p(&f.model), "--sessions".into(), p(&d)];
            a.extend(["--out".into(), p(&out), "--no-drift".into(), "--no-reaction".into()]);
            refused_keeping(a, &[&out])
        }),
    );
    add(
        "cli train",
        "--out the --init model it starts from",
        "exit 1",
        "init_self.safetensors: is the model --init",
        Box::new(|f| {
            let m = model_copy(f, "init_self.safetensors");
            let mut a = vec!["train".into(), "--sessions".into(), p(&f.data), "--kind".into(), "dram".into()];
            a.extend(s(&TINY_TRAINING));
            a.extend(["--init".into(), p(&m), "--out".into(), p(&m)]);
            refused_keeping(a, &[&m])
        }),
    );
    add(
        "cli train",
        "--checkpoint the --init model it starts from",
        "exit 1",
        "--checkpoint",
        Box::new(|f| {
            let m = model_copy(f, "init_ckpt.safetensors");
            let mut a = vec!["train".into(), "--sessions".into(), p(&f.data), "--kind".into(), "dram".into()];
            a.extend(s(&TINY_TRAINING));
            a.extend(["--init".into(), p(&m), "--checkpoint".into(), p(&m)]);
            a.extend(["--out".into(), p(&f.dir.join("bad/init_ckpt_out.safetensors"))]);
            let seen = refused_keeping(a, &[&m]);
            if !seen.message.contains("init_ckpt.safetensors: is the model --init") {
                return Seen { kind: "not refused as the --init model".into(), message: seen.message };
            }
            seen
        }),
    );
    add(
        "cli train",
        "--checkpoint an existing trained model (not an input)",
        "exit 1",
        "ckpt_model.safetensors: exists and is not a training checkpoint",
        Box::new(|f| {
            let m = model_copy(f, "ckpt_model.safetensors");
            let mut a = vec!["train".into(), "--sessions".into(), p(&f.data), "--kind".into(), "dram".into()];
            a.extend(s(&TINY_TRAINING));
            a.extend(["--checkpoint".into(), p(&m), "--out".into(), p(&f.dir.join("bad/ckpt_model_out.safetensors"))]);
            refused_keeping(a, &[&m])
        }),
    );
    add(
        "cli train",
        "the default checkpoint of --out (OUT.ckpt) a file that is not a checkpoint",
        "exit 1",
        "notes.ckpt (the default for --out",
        Box::new(|f| {
            let c = f.dir.join("bad/ckpt_default/notes.ckpt");
            std::fs::create_dir_all(c.parent().unwrap()).unwrap();
            std::fs::write(&c, b"my notes").unwrap();
            let mut a = vec!["train".into(), "--sessions".into(), p(&f.data), "--kind".into(), "dram".into()];
            a.extend(s(&TINY_TRAINING));
            a.extend(["--out".into(), p(&c.with_extension("safetensors"))]);
            let seen = refused_keeping(a, &[&c]);
            if !seen.message.contains("exists and is not a training checkpoint") {
                return Seen { kind: "not refused as a file that is not a checkpoint".into(), message: seen.message };
            }
            seen
        }),
    );
    add(
        "cli train",
        "--out a session's meta.json in the dataset it trains on",
        "exit 1",
        "meta.json: is a file of the dataset --sessions",
        Box::new(|f| {
            let d = data_copy(f, "train_onto_data");
            let first = listing(&d.join("sessions")).remove(0);
            let out = d.join("sessions").join(first).join("meta.json");
            let mut a = vec!["train".into(), "--sessions".into(), p(&d), "--kind".into(), "dram".into()];
            a.extend(s(&TINY_TRAINING));
            a.extend(["--out".into(), p(&out)]);
            refused_keeping(a, &[&out])
        }),
    );
    add(
        "cli train",
        "--out an array of a --val session",
        "exit 1",
        "human_pose.npy: is a file of the session --val",
        Box::new(|f| {
            let v = session_with(f, "train_onto_val", "note.txt", b"");
            let out = v.join("human_pose.npy");
            let mut a = vec!["train".into(), "--sessions".into(), p(&f.data), "--kind".into(), "dram".into()];
            a.extend(s(&TINY_TRAINING));
            a.extend(["--val".into(), p(&v), "--out".into(), p(&out)]);
            refused_keeping(a, &[&out])
        }),
    );
    add(
        "cli grad",
        "--out the --model",
        "exit 1",
        "grad_self.safetensors: is the model --model",
        Box::new(|f| {
            let m = model_copy(f, "grad_self.safetensors");
            refused_keeping(
                vec!["grad".into(), "--model".into(), p(&m), "--session".into(), p(&f.session), "--out".into(), p(&m)],
                &[&m],
            )
        }),
    );
    add(
        "cli grad",
        "--out an array of the --session",
        "exit 1",
        "avatar_audio.npy: is a file of the session --session",
        Box::new(|f| {
            let d = session_with(f, "grad_onto_session", "note.txt", b"");
            let out = d.join("avatar_audio.npy");
            refused_keeping(
                vec!["grad".into(), "--model".into(), p(&f.model), "--session".into(), p(&d), "--out".into(), p(&out)],
                &[&out],
            )
        }),
    );
    add(
        "cli forecast",
        "`--bvh` the meta.json of the --session",
        "exit 1",
        "meta.json: is a file of the session --session",
        Box::new(|f| {
            let d = session_with(f, "forecast_bvh_session", "note.txt", b"");
            let out = d.join("meta.json");
            let mut a = vec!["forecast".into(), "--model".into(), p(&f.model), "--session".into(), p(&d)];
            a.extend(["--out".into(), p(&f.dir.join("bad/fc_bvh_session")), "--bvh".into(), p(&out)]);
            refused_keeping(a, &[&out])
        }),
    );
    add(
        "cli forecast",
        "`--bvh` the --model",
        "exit 1",
        "fc_bvh_model.safetensors: is the model --model",
        Box::new(|f| {
            let m = model_copy(f, "fc_bvh_model.safetensors");
            let mut a = vec!["forecast".into(), "--model".into(), p(&m), "--session".into(), p(&f.session)];
            a.extend(["--out".into(), p(&f.dir.join("bad/fc_bvh_model")), "--bvh".into(), p(&m)]);
            refused_keeping(a, &[&m])
        }),
    );
    add(
        "cli forecast",
        "`--bvh` the --joint-map file",
        "exit 1",
        "mine.json: is the joint map --joint-map",
        Box::new(|f| {
            let map = f.dir.join("bad/fc_map_file/mine.json");
            joint_map_file(&map);
            let mut a = vec!["forecast".into(), "--model".into(), p(&f.model), "--session".into(), p(&f.session)];
            a.extend(["--out".into(), p(&f.dir.join("bad/fc_bvh_map")), "--bvh".into(), p(&map)]);
            a.extend(["--bvh-onto".into(), p(&f.dir.join("synth/synth_000_main-agent.bvh"))]);
            a.extend(["--joint-map".into(), p(&map)]);
            refused_keeping(a, &[&map])
        }),
    );
    add(
        "cli render",
        "--out the --model",
        "exit 1",
        "render_self.safetensors: is the model --model",
        Box::new(|f| {
            let m = model_copy(f, "render_self.safetensors");
            refused_keeping(
                vec![
                    "render".into(),
                    "--model".into(),
                    p(&m),
                    "--session".into(),
                    p(&f.session),
                    "--out".into(),
                    p(&m),
                ],
                &[&m],
            )
        }),
    );
    add(
        "cli render",
        "--svg the meta.json of the --session",
        "exit 1",
        "meta.json: is a file of the session --session",
        Box::new(|f| {
            let d = session_with(f, "render_onto_session", "note.txt", b"");
            let svg = d.join("meta.json");
            let mut a = vec!["render".into(), "--model".into(), p(&f.model), "--session".into(), p(&d)];
            a.extend(["--out".into(), p(&f.dir.join("bad/render_session.html")), "--svg".into(), p(&svg)]);
            refused_keeping(a, &[&svg])
        }),
    );
    add(
        "cli render",
        "--gif a file of the --forecast directory",
        "exit 1",
        "avatar_pose.npy: is a file of the forecast --forecast",
        Box::new(|f| {
            let fc = f.dir.join("bad/render_fc");
            ok(dram()
                .args(["forecast", "--model"])
                .arg(&f.model)
                .arg("--session")
                .arg(&f.session)
                .arg("--out")
                .arg(&fc));
            let gif = fc.join("avatar_pose.npy");
            let mut a = vec!["render".into(), "--forecast".into(), p(&fc), "--session".into(), p(&f.session)];
            a.extend(["--out".into(), p(&f.dir.join("bad/render_fc.html")), "--gif".into(), p(&gif)]);
            refused_keeping(a, &[&gif])
        }),
    );
    add(
        "cli render",
        "--out the session's recorded WAV, which the player embeds",
        "exit 1",
        "synth_000_main-agent.wav: is the session's recorded avatar WAV",
        Box::new(|f| {
            let takes = take_copy(f, "render_wav_takes", |_| true);
            ok(dram().args(import_args(f, &takes, "render_wav_data")));
            let wav = takes.join("synth_000_main-agent.wav");
            let session = f.dir.join("bad/render_wav_data/sessions/synth_000");
            refused_keeping(
                vec![
                    "render".into(),
                    "--model".into(),
                    p(&f.model),
                    "--session".into(),
                    p(&session),
                    "--out".into(),
                    p(&wav),
                ],
                &[&wav],
            )
        }),
    );
    add(
        "cli features",
        "--out the --wav",
        "exit 1",
        "feat_self.wav: is the WAV --wav",
        Box::new(|f| {
            let w = f.dir.join("bad/feat_self.wav");
            std::fs::create_dir_all(w.parent().unwrap()).unwrap();
            std::fs::copy(f.dir.join("synth/synth_000_main-agent.wav"), &w).unwrap();
            refused_keeping(vec!["features".into(), "--wav".into(), p(&w), "--out".into(), p(&w)], &[&w])
        }),
    );
    add(
        "cli features",
        "--csv the --wav",
        "exit 1",
        "--csv",
        Box::new(|f| {
            let w = f.dir.join("bad/feat_csv.wav");
            std::fs::create_dir_all(w.parent().unwrap()).unwrap();
            std::fs::copy(f.dir.join("synth/synth_000_main-agent.wav"), &w).unwrap();
            let mut a = vec!["features".into(), "--wav".into(), p(&w)];
            a.extend(["--out".into(), p(&f.dir.join("bad/feat_csv.npy")), "--csv".into(), p(&w)]);
            let seen = refused_keeping(a, &[&w]);
            if !seen.message.contains("feat_csv.wav: is the WAV --wav") {
                return Seen { kind: "not refused as the --wav".into(), message: seen.message };
            }
            seen
        }),
    );
    add(
        "cli table",
        "--out the --data directory",
        "exit 1",
        "table_onto_data: is the dataset --data",
        Box::new(|f| {
            let d = data_copy(f, "table_onto_data");
            let before = listing(&d);
            let mut a = vec!["table".into(), "--data".into(), p(&d), "--out".into(), p(&d)];
            a.extend(s(&["--variants", "tcn", "--preset", "tiny", "-q", "--budget", "1"]));
            let seen = cli(a);
            if listing(&d) != before {
                return Seen { kind: "the table was written into the dataset".into(), message: seen.message };
            }
            seen
        }),
    );
    add(
        "cli table",
        "--out the --eval-data directory",
        "exit 1",
        "table_onto_eval: is the dataset --eval-data",
        Box::new(|f| {
            let d = data_copy(f, "table_onto_eval");
            let before = listing(&d);
            let mut a = vec!["table".into(), "--data".into(), p(&f.data30), "--eval-data".into(), p(&d)];
            a.extend(["--out".into(), p(&d)]);
            a.extend(s(&["--variants", "tcn", "--preset", "tiny", "-q", "--budget", "1"]));
            let seen = cli(a);
            if listing(&d) != before {
                return Seen { kind: "the table was written into the dataset".into(), message: seen.message };
            }
            seen
        }),
    );
    add(
        "cli import",
        "--overwrite onto the directory of the --joint-map file",
        "exit 1",
        "holds the joint map --joint-map",
        Box::new(|f| {
            let dir = f.dir.join("bad/import_maps");
            let map = dir.join("mine.json");
            joint_map_file(&map);
            let mut a = import_args(f, &f.dir.join("synth"), "import_maps");
            a.extend(["--joint-map".into(), p(&map), "--overwrite".into()]);
            refused_keeping(a, &[&map])
        }),
    );
    add(
        "cli train",
        "--init `m.ckpt` with `--out m.safetensors`: the default checkpoint is the --init",
        "exit 1",
        "ft.ckpt: is the model --init",
        Box::new(|f| {
            let m = model_copy(f, "ft.ckpt");
            let mut a = vec!["train".into(), "--sessions".into(), p(&f.data), "--kind".into(), "dram".into()];
            a.extend(s(&TINY_TRAINING));
            a.extend(["--init".into(), p(&m), "--out".into(), p(&f.dir.join("bad/ft.safetensors"))]);
            refused_keeping(a, &[&m])
        }),
    );
    add(
        "cli forecast",
        "--out a directory inside the --session",
        "exit 1",
        "fc: is inside the session --session",
        Box::new(|f| {
            let d = session_with(f, "forecast_inside_session", "note.txt", b"");
            let out = d.join("fc");
            let mut a = vec!["forecast".into(), "--model".into(), p(&f.model), "--session".into(), p(&d)];
            a.extend(["--out".into(), p(&out)]);
            let seen = cli(a);
            if out.exists() {
                return Seen { kind: "the forecast was written into the session".into(), message: seen.message };
            }
            seen
        }),
    );
    // ---- nor two outputs of one command on one path ----
    add(
        "cli render",
        "--gif the --out",
        "exit 1",
        "render_gif_out.html: is also the --out (one write would replace the other)",
        Box::new(|f| {
            let out = f.dir.join("bad/render_gif_out.html");
            std::fs::create_dir_all(out.parent().unwrap()).unwrap();
            let mut a = vec!["render".into(), "--model".into(), p(&f.model), "--session".into(), p(&f.session)];
            a.extend(["--out".into(), p(&out), "--gif".into(), p(&out)]);
            refused_keeping(a, &[&out])
        }),
    );
    add(
        "cli render",
        "--svg the --out, through a symbolic link to its directory",
        "exit 1",
        "is also the --out",
        Box::new(|f| {
            let dir = f.dir.join("bad/render_svg_dir");
            std::fs::create_dir_all(&dir).unwrap();
            let link = f.dir.join("bad/render_svg_link");
            #[cfg(unix)]
            if !link.exists() {
                std::os::unix::fs::symlink(&dir, &link).unwrap();
            }
            // Elsewhere the same directory by another spelling.
            #[cfg(not(unix))]
            let link = link.join("..").join("render_svg_dir");
            let (out, svg) = (dir.join("player.html"), link.join("player.html"));
            let mut a = vec!["render".into(), "--model".into(), p(&f.model), "--session".into(), p(&f.session)];
            a.extend(["--out".into(), p(&out), "--svg".into(), p(&svg)]);
            let seen = refused_keeping(a, &[&out]);
            if !seen.message.contains(&format!("--svg {}: is also the --out {}", svg.display(), out.display())) {
                return Seen { kind: "not refused as the --out".into(), message: seen.message };
            }
            seen
        }),
    );
    add(
        "cli render",
        "--svg the --gif (`dir/./clip` and `dir/clip`)",
        "exit 1",
        "is also the --gif",
        Box::new(|f| {
            let dir = f.dir.join("bad/render_svg_gif");
            std::fs::create_dir_all(&dir).unwrap();
            let (out, gif, svg) = (dir.join("player.html"), dir.join("clip"), dir.join(".").join("clip"));
            let mut a = vec!["render".into(), "--model".into(), p(&f.model), "--session".into(), p(&f.session)];
            a.extend(["--out".into(), p(&out), "--gif".into(), p(&gif), "--svg".into(), p(&svg)]);
            let seen = refused_keeping(a, &[&out, &gif]);
            if !seen.message.contains(&format!("--svg {}: is also the --gif {}", svg.display(), gif.display())) {
                return Seen { kind: "not refused as the --gif".into(), message: seen.message };
            }
            seen
        }),
    );
    add(
        "cli features",
        "--csv the --out",
        "exit 1",
        "feat_twice.npy: is also the --out (one write would replace the other)",
        Box::new(|f| {
            let out = f.dir.join("bad/feat_twice.npy");
            std::fs::create_dir_all(out.parent().unwrap()).unwrap();
            let mut a = vec!["features".into(), "--wav".into(), p(&f.dir.join("synth/synth_000_main-agent.wav"))];
            a.extend(["--out".into(), p(&out), "--csv".into(), p(&out)]);
            refused_keeping(a, &[&out])
        }),
    );
    add(
        "cli forecast",
        "`--bvh` one of the arrays it writes in --out (`avatar_pose.npy`)",
        "exit 1",
        "avatar_pose.npy: is also the avatar_pose.npy of the --out",
        Box::new(|f| {
            // The --out of an earlier forecast (the BVH's directory must exist).
            let out = f.dir.join("bad/fc_bvh_array");
            std::fs::create_dir_all(&out).unwrap();
            let bvh = out.join("avatar_pose.npy");
            std::fs::write(&bvh, b"an earlier forecast").unwrap();
            let mut a = vec!["forecast".into(), "--model".into(), p(&f.model), "--session".into(), p(&f.session)];
            a.extend(["--out".into(), p(&out), "--bvh".into(), p(&bvh)]);
            let seen = refused_keeping(a, &[&bvh]);
            if listing(&out) != ["avatar_pose.npy"] {
                return Seen { kind: "the forecast was written".into(), message: seen.message };
            }
            seen
        }),
    );
    add(
        "cli forecast",
        "`--bvh` the --out directory",
        "exit 1",
        "fc_bvh_dir: is also the --out directory",
        Box::new(|f| {
            let out = f.dir.join("bad/fc_bvh_dir");
            let mut a = vec!["forecast".into(), "--model".into(), p(&f.model), "--session".into(), p(&f.session)];
            a.extend(["--out".into(), p(&out), "--bvh".into(), p(&out)]);
            let seen = cli(a);
            if out.exists() {
                return Seen { kind: "the forecast was written".into(), message: seen.message };
            }
            seen
        }),
    );
    add(
        "cli eval",
        "--out in a directory that does not exist",
        "exit 1",
        "ev.json: the directory",
        Box::new(|f| {
            cli(vec![
                "eval".into(),
                "--model".into(),
                p(&f.model),
                "--sessions".into(),
                p(&f.session),
                "--out".into(),
                p(&f.dir.join("no").join("ev.json")),
            ])
        }),
    );
    add(
        "cli render",
        "--seed-seconds as long as the session",
        "exit 1",
        "--seed-seconds 1000 (90000 frames) leaves none to forecast",
        Box::new(|f| render_seed(f, "long_seed.html", "1000")),
    );
    add(
        "cli render",
        "--seed-seconds not a finite time",
        "exit 1",
        "--seed-seconds inf: expected a finite number of seconds >= 0",
        Box::new(|f| render_seed(f, "inf_seed.html", "inf")),
    );
    add(
        "cli train",
        "a negative --time-limit",
        "exit 1",
        "--time-limit -1: expected a finite number of seconds >= 0",
        Box::new(|f| {
            let mut a = vec!["train".into(), "--sessions".into(), p(&f.data), "--kind".into(), "dram".into()];
            a.extend(s(&TINY_TRAINING));
            a.extend(["--time-limit=-1".into(), "--out".into(), p(&f.dir.join("bad/tl.safetensors"))]);
            cli(a)
        }),
    );
    add(
        "cli train",
        "--resume and --checkpoint name different files",
        "exit 1",
        "--checkpoint",
        Box::new(|f| {
            let mut a = vec!["train".into(), "--sessions".into(), p(&f.data), "--kind".into(), "dram".into()];
            a.extend(s(&TINY_TRAINING));
            a.extend([
                "--resume".into(),
                p(&f.dir.join("bad/a.ckpt")),
                "--checkpoint".into(),
                p(&f.dir.join("bad/b.ckpt")),
                "--out".into(),
                p(&f.dir.join("bad/rc.safetensors")),
            ]);
            cli(a)
        }),
    );
    add(
        "cli train",
        "--out in a directory that does not exist",
        "exit 1",
        "m.safetensors: the directory",
        Box::new(|f| {
            let mut a = vec!["train".into(), "--sessions".into(), p(&f.data), "--kind".into(), "dram".into()];
            a.extend(s(&TINY_TRAINING));
            a.extend(["--out".into(), p(&f.dir.join("no").join("m.safetensors"))]);
            cli(a)
        }),
    );
    add(
        "cli train",
        "--out the run's own checkpoint (`--out m.ckpt`)",
        "exit 1",
        "m.ckpt: is also the run's checkpoint (by default --out with extension .ckpt, here --out itself)",
        Box::new(|f| {
            let out = f.dir.join("bad/m.ckpt");
            std::fs::create_dir_all(out.parent().unwrap()).unwrap();
            let mut a = vec!["train".into(), "--sessions".into(), p(&f.data), "--kind".into(), "dram".into()];
            a.extend(s(&TINY_TRAINING));
            a.extend(["--out".into(), p(&out)]);
            let seen = cli(a);
            assert!(!out.exists(), "the model was saved over its checkpoint");
            seen
        }),
    );
    add(
        "cli train",
        "the default checkpoint (`--out` with extension .ckpt) is a directory",
        "exit 1",
        "dir.ckpt (the default for --out",
        Box::new(|f| {
            let (ckpt, out) = (f.dir.join("bad/dir.ckpt"), f.dir.join("bad/dir.safetensors"));
            std::fs::create_dir_all(&ckpt).unwrap();
            let mut a = vec!["train".into(), "--sessions".into(), p(&f.data), "--kind".into(), "dram".into()];
            a.extend(s(&TINY_TRAINING));
            a.extend(["--out".into(), p(&out)]);
            let seen = cli(a);
            let says = format!("checkpoint {} (the default for --out {}): is a directory", p(&ckpt), p(&out));
            assert!(seen.message.contains(&says), "{}", seen.message);
            seen
        }),
    );
    add(
        "cli table",
        "dataset without a split",
        "exit 1",
        "split.json",
        Box::new(|f| cli(vec!["table".into(), "--data".into(), p(&f.session), "--out".into(), p(&f.dir.join("tab"))])),
    );
    add(
        "cli table",
        "--out is a file",
        "exit 1",
        "tab_file: is a file; give a directory",
        Box::new(|f| {
            let out = f.dir.join("bad/tab_file");
            std::fs::create_dir_all(out.parent().unwrap()).unwrap();
            std::fs::write(&out, b"notes").unwrap();
            cli(vec!["table".into(), "--data".into(), p(&f.data), "--out".into(), p(&out)])
        }),
    );
    add(
        "cli table",
        "--dropout with the small preset's one-layer LSTMs",
        "exit 1",
        "--dropout acts between LSTM layers, and the Small preset's LSTM has 1",
        Box::new(|f| {
            cli(vec![
                "table".into(),
                "--data".into(),
                p(&f.data),
                "--preset".into(),
                "small".into(),
                "--dropout".into(),
                "0.1".into(),
                "--out".into(),
                p(&f.dir.join("tabdo")),
            ])
        }),
    );
    add(
        "cli table",
        "--eval-data at a rate that is not a whole multiple of the training data's",
        "exit 1",
        "30 fps is not a whole multiple of the training sessions' 90 fps",
        Box::new(|f| {
            cli(vec![
                "table".into(),
                "--data".into(),
                p(&f.data),
                "--eval-data".into(),
                p(&f.data30),
                "--out".into(),
                p(&f.dir.join("tab30")),
            ])
        }),
    );
    add(
        "cli table",
        "an --out directory holding a table made with other settings",
        "exit 1",
        "holds a table made with other settings (--budget (steps): 1 there, 2 here)",
        Box::new(|f| {
            let (dir, args) = small_table(f);
            let mut again = args.clone();
            *again.last_mut().unwrap() = "2".into();
            assert!(dir.join("settings.json").exists());
            cli(again)
        }),
    );
    add(
        "cli table",
        "an --out directory holding a table made from other recordings of the same shape",
        "exit 1",
        "holds a table made with other settings (--data: {",
        Box::new(|f| {
            let (dir, args) = small_table(f);
            let copy = f.dir.join("bad/table_other_data");
            copy_dir(dir, &copy);
            // The fixture's recipe with another seed: the same names, splits
            // and frame counts, other recordings.
            let synth = f.dir.join("bad/synth_seed6");
            ok(dram().args(["synth", "--out"]).arg(&synth).args([
                "--sessions",
                "3",
                "--minutes",
                "0.2",
                "--seed",
                "6",
            ]));
            let data = f.dir.join("bad/data_seed6");
            ok(dram().arg("import").arg(&synth).arg("--out").arg(&data).args(["--features", "log-energy"]));
            let mut again = args.clone();
            let at = |flag: &str| again.iter().position(|a| a == flag).unwrap() + 1;
            let (d, o) = (at("--data"), at("--out"));
            again[d] = p(&data);
            again[o] = p(&copy);
            cli(again)
        }),
    );
    add(
        "cli table",
        "a damaged checkpoint of a model it has yet to train (`models/NAME.ckpt`)",
        "exit 1",
        "(dram table resumes the model's training from",
        Box::new(|f| {
            let (dir, args) = small_table(f);
            let copy = f.dir.join("bad/table_bad_ckpt");
            copy_dir(dir, &copy);
            // The first model not trained yet, and a checkpoint of it that is not one.
            let model = std::fs::read_dir(copy.join("models"))
                .unwrap()
                .map(|e| e.unwrap().path())
                .filter(|m| m.extension().is_some_and(|x| x == "safetensors"))
                .min()
                .unwrap();
            std::fs::remove_file(&model).unwrap();
            let ckpt = model.with_extension("ckpt");
            std::fs::write(&ckpt, "not a checkpoint\n").unwrap();
            let mut again = args.clone();
            let o = again.iter().position(|a| a == "--out").unwrap() + 1;
            again[o] = p(&copy);
            let seen = cli(again);
            let says = format!("checkpoint {}: cannot be read as a checkpoint", p(&ckpt));
            assert!(seen.message.contains(&says) && seen.message.contains("delete it"), "{}", seen.message);
            seen
        }),
    );
    add(
        "cli table",
        "a table directory without its settings.json, run with other settings",
        "exit 1",
        "was not trained by this table's settings and data (--budget (steps): 1 there, 2 here)",
        Box::new(|f| {
            let (dir, args) = small_table(f);
            let copy = f.dir.join("bad/table_no_settings");
            copy_dir(dir, &copy);
            std::fs::remove_file(copy.join("settings.json")).unwrap();
            let mut again = args.clone();
            let o = again.iter().position(|a| a == "--out").unwrap() + 1;
            again[o] = p(&copy);
            *again.last_mut().unwrap() = "2".into();
            cli(again)
        }),
    );
    add(
        "cli compare",
        "--offset-free with two evaluations written before the constant offsets",
        "exit 1",
        "the first evaluation has no constant offsets (session",
        Box::new(|f| {
            let (dir, _) = small_table(f);
            let old = |name: &str| {
                let mut v: serde_json::Value =
                    serde_json::from_slice(&std::fs::read(dir.join("evals").join(name)).unwrap()).unwrap();
                strip_offsets(&mut v);
                let path = f.dir.join(format!("old_{name}"));
                std::fs::write(&path, serde_json::to_vec(&v).unwrap()).unwrap();
                p(&path)
            };
            cli(vec![
                "compare".into(),
                old("dram_tcn.json"),
                old("human_monadic_tcn.json"),
                "--windows".into(),
                "--offset-free".into(),
            ])
        }),
    );
    // ---- the libraries ----
    add(
        "model file",
        "truncated",
        "ModelError::File",
        "m.st",
        Box::new(|f| model_err(dram_model::Model::from_safetensors(&f.model_bytes[..f.model_bytes.len() - 9], "m.st"))),
    );
    add(
        "model file",
        "hostile header length",
        "ModelError::File",
        "header length",
        Box::new(|f| {
            let mut b = f.model_bytes.clone();
            b[..8].copy_from_slice(&u64::MAX.to_le_bytes());
            model_err(dram_model::Model::from_safetensors(&b, "m.st"))
        }),
    );
    add(
        "model file",
        "tensor of another dtype (F16)",
        "ModelError::File",
        "expected F32",
        Box::new(|f| {
            let b = rewritten(&f.model_bytes, |ts, _| {
                let t = ts.iter_mut().find(|t| t.0 == "dyadic.head.bias").unwrap();
                t.3 = "F16".into();
                let n = t.2.len();
                t.2.truncate(n / 2);
                t.1 = vec![n / 2];
            });
            model_err(dram_model::Model::from_safetensors(&b, "m.st"))
        }),
    );
    add(
        "model file",
        "tensor of the wrong shape",
        "ModelError::File",
        "monadic.head.weight",
        Box::new(|f| {
            let b = rewritten(&f.model_bytes, |ts, _| {
                let t = ts.iter_mut().find(|t| t.0 == "monadic.head.weight").unwrap();
                t.1 = vec![t.1[1], t.1[0]];
            });
            model_err(dram_model::Model::from_safetensors(&b, "m.st"))
        }),
    );
    add(
        "model file",
        "missing tensor",
        "ModelError::File",
        "dyadic.head.bias",
        Box::new(|f| {
            model_err(dram_model::Model::from_safetensors(
                &rewritten(&f.model_bytes, |ts, _| ts.retain(|t| t.0 != "dyadic.head.bias")),
                "m.st",
            ))
        }),
    );
    add(
        "model file",
        "NaN in a weight",
        "ModelError::File",
        "non-finite",
        Box::new(|f| {
            model_err(dram_model::Model::from_safetensors(
                &rewritten(&f.model_bytes, |ts, _| ts[2].2[0] = f32::NAN),
                "m.st",
            ))
        }),
    );
    add(
        "model file",
        "infinite std in the normalisation",
        "ModelError::File",
        "norm.human_pose.std",
        Box::new(|f| {
            model_err(dram_model::Model::from_safetensors(
                &rewritten(&f.model_bytes, |ts, _| {
                    ts.iter_mut().find(|t| t.0 == "norm.human_pose.std").unwrap().2[0] = f32::INFINITY
                }),
                "m.st",
            ))
        }),
    );
    add(
        "model file",
        "unknown kind in dram.config",
        "ModelError::File",
        "kind",
        Box::new(|f| {
            model_err(dram_model::Model::from_safetensors(
                &rewritten(&f.model_bytes, |_, m| m[0].1 = m[0].1.replace("\"dram\"", "\"drum\"")),
                "m.st",
            ))
        }),
    );
    add(
        "model file",
        "hostile sizes in dram.config",
        "ModelError::File",
        "holds only",
        Box::new(|f| {
            model_err(dram_model::Model::from_safetensors(
                &rewritten(&f.model_bytes, |_, m| m[0].1 = m[0].1.replace("\"C\":8", "\"C\":65536")),
                "m.st",
            ))
        }),
    );
    add(
        "model file",
        "a small file whose dram.config asks for gigabytes of streaming history",
        "ModelError::File",
        "convolution history",
        Box::new(|f| {
            model_err(dram_model::Model::from_safetensors(
                &rewritten(&f.model_bytes, |_, m| {
                    m[0].1 = m[0]
                        .1
                        .replace("\"C\":8", "\"C\":1")
                        .replace("\"K\":2", "\"K\":64")
                        .replace("\"L\":2", "\"L\":24")
                }),
                "m.st",
            ))
        }),
    );
    add(
        "model file",
        "no dram.config",
        "ModelError::File",
        "dram.config",
        Box::new(|f| {
            model_err(dram_model::Model::from_safetensors(
                &rewritten(&f.model_bytes, |_, m| m.retain(|(k, _)| k != "dram.config")),
                "m.st",
            ))
        }),
    );
    add(
        "model step",
        "NaN input",
        "ModelError::NonFinite",
        "human_pose",
        Box::new(|f| {
            let m = dram_model::Model::load(&f.model).unwrap().model;
            let mut st = m.new_state();
            let mut yh = vec![0.0f32; 48];
            yh[3] = f32::NAN;
            match m.step(dram_model::kernels(), &mut st, &[0.0; 2], &[0.0; 2], &yh) {
                Err(e) => Seen { kind: model_kind(&e).into(), message: e.to_string() },
                Ok(_) => Seen { kind: "ok".into(), message: String::new() },
            }
        }),
    );
    add(
        "model step",
        "wrong length",
        "ModelError::Shape",
        "avatar_audio",
        Box::new(|f| {
            let m = dram_model::Model::load(&f.model).unwrap().model;
            let mut st = m.new_state();
            match m.step(dram_model::kernels(), &mut st, &[0.0; 3], &[0.0; 2], &[0.0; 48]) {
                Err(e) => Seen { kind: model_kind(&e).into(), message: e.to_string() },
                Ok(_) => Seen { kind: "ok".into(), message: String::new() },
            }
        }),
    );
    add(
        "model step",
        "state of another model",
        "ModelError::Incompatible",
        "forecast state",
        Box::new(|f| {
            let m = dram_model::Model::load(&f.model).unwrap().model;
            let joints: Vec<String> = dram_data::skeleton::MODEL_JOINTS.iter().map(|s| s.to_string()).collect();
            let other = dram_model::Model::init(
                dram_model::ModelConfig::new(
                    dram_model::Kind::AvatarAudio,
                    dram_model::Variant::Lstm,
                    dram_model::Preset::Tiny,
                    2,
                    joints,
                    90.0,
                )
                .unwrap(),
                1,
            )
            .unwrap();
            let mut st = other.new_state();
            match m.step(dram_model::kernels(), &mut st, &[0.0; 2], &[0.0; 2], &[0.0; 48]) {
                Err(e) => Seen { kind: model_kind(&e).into(), message: e.to_string() },
                Ok(_) => Seen { kind: "ok".into(), message: String::new() },
            }
        }),
    );
    add(
        "data npy",
        "hostile shape header",
        "DataError::Format",
        "shape",
        Box::new(|_| {
            let mut h = b"\x93NUMPY\x01\x00".to_vec();
            let dict = "{'descr': '<f4', 'fortran_order': False, 'shape': (4294967296, 4294967296), }";
            let mut dict = dict.to_string();
            while !(10 + dict.len() + 1).is_multiple_of(64) {
                dict.push(' ');
            }
            dict.push('\n');
            h.extend_from_slice(&(dict.len() as u16).to_le_bytes());
            h.extend_from_slice(dict.as_bytes());
            match dram_data::npy::parse(&h) {
                Err(e) => Seen { kind: data_kind(&e).into(), message: e.to_string() },
                Ok(_) => Seen { kind: "ok".into(), message: String::new() },
            }
        }),
    );
    add(
        "data BVH",
        "NaN in the motion",
        "DataError::Format",
        "line",
        Box::new(|f| {
            let b = std::fs::read_dir(f.dir.join("synth"))
                .unwrap()
                .map(|e| e.unwrap().path())
                .find(|p| p.extension().is_some_and(|e| e == "bvh"))
                .unwrap();
            let text = std::fs::read_to_string(b).unwrap();
            let i = text.find("Frame Time").unwrap();
            let j = i + text[i..].find('\n').unwrap() + 1;
            let bad = format!("{}nan{}", &text[..j], &text[j + text[j..].find(' ').unwrap()..]);
            match dram_data::bvh::parse(bad.as_bytes()) {
                Err(e) => Seen { kind: data_kind(&e).into(), message: e.to_string() },
                Ok(_) => Seen { kind: "ok".into(), message: String::new() },
            }
        }),
    );
    add(
        "data synth",
        "output directory exists (the library names its `overwrite` option)",
        "DataError::Exists",
        "(pass overwrite to replace it)",
        Box::new(|f| {
            match dram_data::synth::generate(&dram_data::synth::SynthConfig::default(), &f.dir.join("synth")) {
                Err(e) => Seen { kind: data_kind(&e).into(), message: e.to_string() },
                Ok(_) => Seen { kind: "ok".into(), message: String::new() },
            }
        }),
    );
    add(
        "data events",
        "malformed events file",
        "DataError::Format",
        "line",
        Box::new(|_| match dram_data::events::parse(b"{\"version\": 1,\n \"events\": [}") {
            Err(e) => Seen { kind: data_kind(&e).into(), message: e.to_string() },
            Ok(_) => Seen { kind: "ok".into(), message: String::new() },
        }),
    );
    add(
        "audio WAV",
        "unsupported encoding (format 0x55)",
        "AudioError::UnsupportedEncoding",
        "format",
        Box::new(|_| {
            let mut w = b"RIFF\x24\x00\x00\x00WAVEfmt \x10\x00\x00\x00\x55\x00\x01\x00\x80\x3e\x00\x00\x00\x7d\x00\x00\x02\x00\x10\x00data\x00\x00\x00\x00".to_vec();
            w.truncate(44);
            match dram_audio::parse_wav(&w, 0) {
                Err(e) => Seen {
                    kind: format!("AudioError::{}", format!("{e:?}").split([' ', '{', '(']).next().unwrap_or("")),
                    message: e.to_string(),
                },
                Ok(_) => Seen { kind: "ok".into(), message: String::new() },
            }
        }),
    );
    add(
        "train",
        "no validation sessions",
        "TrainError::Data",
        "validation",
        Box::new(|f| {
            let l = dram_data::session::read_session(&f.session).unwrap();
            let s = [dram_train::TrainSession {
                name: "s",
                fps: 90.0,
                streams: dram_model::SessionStreams {
                    frames: l.frames(),
                    avatar_audio: &l.avatar_audio.data,
                    avatar_pose: &l.avatar_pose.data,
                    human_audio: &l.human_audio.data,
                    human_pose: &l.human_pose.data,
                }
                .into(),
                emphasis: &[],
            }];
            let mut m = dram_model::Model::load(&f.model).unwrap().model;
            match dram_train::train(&mut m, &s, &[], &dram_train::TrainConfig::default(), false, &mut dram_train::Quiet)
            {
                Err(e @ dram_train::TrainError::Data(_)) => {
                    Seen { kind: "TrainError::Data".into(), message: e.to_string() }
                }
                Err(e) => Seen { kind: "other".into(), message: e.to_string() },
                Ok(_) => Seen { kind: "ok".into(), message: String::new() },
            }
        }),
    );
    // ---- the C ABI ----
    add("C ABI", "NULL model handle", "NullPointer", "model", Box::new(|f| capi(f, "null-model")));
    add("C ABI", "pose buffer one value short", "BadLength", "human_pose", Box::new(|f| capi(f, "short-pose")));
    add("C ABI", "NaN audio", "NonFinite", "avatar_audio", Box::new(|f| capi(f, "nan")));
    add("C ABI", "session of another model", "WrongModel", "session", Box::new(|f| capi(f, "other-model")));
    add("C ABI", "NULL output buffer", "NullPointer", "pose_out", Box::new(|f| capi(f, "null-out")));
    add("C ABI", "model bytes that are not a model", "BadModelFile", "memory", Box::new(|f| capi(f, "load-junk")));
    add(
        "C ABI",
        "model path missing",
        "Io",
        "/nonexistent/dram/model.safetensors",
        Box::new(|f| capi(f, "load-missing")),
    );
    v
}

fn data_kind(e: &dram_data::DataError) -> &'static str {
    match e {
        dram_data::DataError::Io { .. } => "DataError::Io",
        dram_data::DataError::Format { .. } => "DataError::Format",
        dram_data::DataError::Invalid { .. } => "DataError::Invalid",
        dram_data::DataError::Exists { .. } => "DataError::Exists",
        dram_data::DataError::Config { .. } => "DataError::Config",
        _ => "DataError::(other)",
    }
}

#[test]
fn every_bad_input_gets_its_own_error_naming_the_culprit() {
    let f = fixture();
    let rows = rows();
    assert!(rows.len() >= 40, "the catalogue has {} rows", rows.len());
    let print = std::env::var_os("DRAM_PRINT_CATALOGUE").is_some();
    if print {
        println!("| # | where | bad input | error | names |\n|---|---|---|---|---|");
    }
    let mut failures = Vec::new();
    for (i, r) in rows.iter().enumerate() {
        let seen = (r.run)(f);
        let first_line = seen
            .message
            .lines()
            .find(|l| l.contains("error"))
            .or_else(|| seen.message.lines().find(|l| !l.trim().is_empty()))
            .unwrap_or("")
            .to_string();
        if print {
            println!("| {} | {} | {} | `{}` | {} |", i + 1, r.area, r.input, r.kind, first_line.replace('|', "\\|"));
        }
        if seen.kind != r.kind {
            failures.push(format!(
                "row {} ({}: {}): kind {} (want {}): {}",
                i + 1,
                r.area,
                r.input,
                seen.kind,
                r.kind,
                seen.message.trim()
            ));
        } else if !seen.message.contains(&r.culprit) {
            failures.push(format!(
                "row {} ({}: {}): message does not name {:?}: {}",
                i + 1,
                r.area,
                r.input,
                r.culprit,
                seen.message.trim()
            ));
        }
    }
    assert!(failures.is_empty(), "{} of {} rows failed:\n{}", failures.len(), rows.len(), failures.join("\n"));
}
