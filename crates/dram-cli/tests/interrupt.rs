//! Ctrl-C and SIGTERM: the first signal stops the command at its next check
//! point, its guards clean up, it exits with 130; `dram train` stops after
//! the epoch in progress with its checkpoint written, and `--resume`
//! continues from it.
#![cfg(unix)]

mod common;

use common::{dram, small_dataset, tiny_table};
use std::io::BufRead;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{Receiver, channel};
use std::time::{Duration, Instant};

const STOPPING: &str = "dram: interrupted; stopping (press Ctrl-C again to quit at once)";

/// Starts `cmd` with its stderr read line by line into the receiver.
fn spawn(cmd: &mut Command) -> (Child, Receiver<String>) {
    let mut child = cmd.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
    let err = child.stderr.take().unwrap();
    let (tx, rx) = channel();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(err).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    (child, rx)
}

/// Sends `signal` (INT or TERM) to the child.
fn signal(child: &Child, signal: &str) {
    let s = Command::new("kill").arg(format!("-{signal}")).arg(child.id().to_string()).status().unwrap();
    assert!(s.success(), "kill -{signal} {} failed", child.id());
}

/// Waits at most `secs` for the child to exit; returns its exit code (None:
/// killed by a signal) and everything it wrote to stderr.
fn finish(mut child: Child, rx: &Receiver<String>, secs: u64) -> (Option<i32>, String) {
    let t = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t.elapsed() > Duration::from_secs(secs) {
            let _ = child.kill();
            panic!("the command did not stop within {secs} s of the signal");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    std::thread::sleep(Duration::from_millis(50));
    (status.code(), rx.try_iter().collect::<Vec<_>>().join("\n"))
}

/// Polls `f` every 10 ms until it gives a value; fails the test, naming
/// `what`, after `secs`.
fn wait_for<T>(what: &str, secs: u64, mut f: impl FnMut() -> Option<T>) -> T {
    let t = Instant::now();
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(t.elapsed() < Duration::from_secs(secs), "no {what} within {secs} s");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Reads the child's stderr lines until one is `wanted`; fails the test,
/// naming `what` and with the lines read, if none comes within 120 s.
fn wait_for_line(rx: &Receiver<String>, what: &str, wanted: impl Fn(&str) -> bool) {
    let t = Instant::now();
    let mut seen = Vec::new();
    loop {
        match rx.recv_timeout(Duration::from_secs(120)) {
            Ok(l) if wanted(&l) => return,
            Ok(l) => seen.push(l),
            Err(e) => panic!("no {what} within {:?} ({e}); stderr:\n{}", t.elapsed(), seen.join("\n")),
        }
    }
}

fn train_args(cmd: &mut Command, data: &Path, out: &Path, steps: &str) {
    cmd.args(["train", "--sessions"]).arg(data).args([
        "--kind",
        "dram",
        "--variant",
        "tcn",
        "--preset",
        "tiny",
        "--epochs",
        "400",
        "--patience",
        "1000",
        "--steps-per-epoch",
        steps,
        "--window",
        "48",
        "--batch",
        "8",
        "--threads",
        "1",
    ]);
    cmd.arg("--out").arg(out);
}

/// `next_epoch` of a checkpoint.
fn checkpoint_epoch(path: &Path) -> usize {
    let bytes = std::fs::read(path).unwrap();
    let parsed = dram_model::safetensors::parse(&bytes).unwrap();
    let j = dram_model::json::Json::parse(parsed.meta("dram.checkpoint").unwrap()).unwrap();
    j.get("next_epoch").and_then(|v| v.as_usize()).unwrap()
}

#[test]
fn an_interrupted_training_run_stops_with_its_checkpoint_and_resumes_from_it() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let data = small_dataset(d, 5, "data", 30.0);
    let out = d.join("m.safetensors");
    let ckpt = out.with_extension("ckpt");
    let mut cmd = dram();
    train_args(&mut cmd, &data, &out, "8");
    let (child, rx) = spawn(&mut cmd);
    // After the first epoch's checkpoint.
    wait_for("checkpoint", 120, || ckpt.exists().then_some(()));
    signal(&child, "INT");
    let (code, err) = finish(child, &rx, 60);
    assert_eq!(code, Some(130), "exit code; stderr:\n{err}");
    assert_eq!(err.matches(STOPPING).count(), 1, "{err}");
    let epoch = checkpoint_epoch(&ckpt);
    assert!((1..400).contains(&epoch), "checkpoint at epoch {epoch}");
    let want = format!(
        "dram: error: interrupted after epoch {epoch}; the checkpoint {c} holds the run: continue it with the same command and --resume {c}",
        c = ckpt.display()
    );
    assert!(err.contains(&want), "expected {want:?} in:\n{err}");
    assert!(!out.exists(), "an interrupted run wrote its model");
    // The resumed run (a shorter budget: the time limit is no setting a
    // resume must match) goes on from the checkpoint and writes the model.
    let mut cmd = dram();
    train_args(&mut cmd, &data, &out, "8");
    cmd.arg("--resume").arg(&ckpt).args(["--time-limit", "0.5", "--json"]);
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "resume: {}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let epochs = s["epochs"].as_u64().unwrap() as usize;
    assert!(epochs > epoch, "resumed at {epochs} epochs, the checkpoint had {epoch}");
    assert_eq!(s["history"].as_array().unwrap().len(), epochs);
    dram_model::Model::load(&out).unwrap();
}

/// The files under `dir` (relative paths) with their contents.
fn tree(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(p) = stack.pop() {
        for e in std::fs::read_dir(&p).unwrap().flatten() {
            let q = e.path();
            if q.is_dir() {
                stack.push(q);
            } else {
                v.push((q.strip_prefix(dir).unwrap().display().to_string(), std::fs::read(&q).unwrap()));
            }
        }
    }
    v.sort();
    v
}

#[test]
fn an_interrupted_demo_force_puts_the_earlier_demo_back() {
    for sig in ["INT", "TERM"] {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("demo");
        // An earlier demo's output (synth/ and data/ are what --force looks for).
        for sub in ["synth", "data"] {
            std::fs::create_dir_all(out.join(sub)).unwrap();
        }
        std::fs::write(out.join("data/earlier.txt"), "the earlier demo").unwrap();
        std::fs::write(out.join("table.md"), "| earlier |").unwrap();
        let before = tree(&out);
        let mut cmd = dram();
        cmd.args(["demo", "--quick", "--force", "--seed", "3", "--out"]).arg(&out);
        let (child, rx) = spawn(&mut cmd);
        // Once it trains: the conversations and the import are written.
        wait_for_line(&rx, "training", |l| l.contains("training"));
        signal(&child, sig);
        let (code, err) = finish(child, &rx, 60);
        assert_eq!(code, Some(130), "SIG{sig}: exit code; stderr:\n{err}");
        assert_eq!(err.matches(STOPPING).count(), 1, "{err}");
        assert!(
            err.contains("dram: error: interrupted") && err.contains("the earlier demo put back"),
            "SIG{sig}: {err}"
        );
        assert_eq!(tree(&out), before, "SIG{sig}: the earlier demo is not back as it was");
        let left: Vec<String> =
            std::fs::read_dir(tmp.path()).unwrap().flatten().map(|e| e.file_name().to_string_lossy().into()).collect();
        assert_eq!(left, ["demo"], "SIG{sig}: left beside the demo");
    }
}

#[test]
fn a_second_interrupt_quits_at_once() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let data = small_dataset(d, 6, "data", 30.0);
    let out = d.join("m.safetensors");
    let mut cmd = dram();
    // Epochs of many steps: the first signal's stop waits for the epoch's end.
    train_args(&mut cmd, &data, &out, "100000");
    let (child, rx) = spawn(&mut cmd);
    wait_for_line(&rx, "training", |l| l.starts_with("training"));
    std::thread::sleep(Duration::from_millis(300));
    signal(&child, "INT");
    wait_for("stopping message", 10, || rx.try_iter().any(|l| l == STOPPING).then_some(()));
    signal(&child, "INT");
    let (code, _) = finish(child, &rx, 5);
    assert_eq!(code, Some(130));
    assert!(!out.exists());
}

#[test]
fn an_interrupted_table_keeps_its_models_and_the_same_command_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let data = small_dataset(d, 6, "data", 30.0);
    let tab = d.join("tab");
    let table = || tiny_table(&data, &tab, &["tcn"]);
    let (child, rx) = spawn(&mut table());
    // Once its first model is trained.
    let models = tab.join("models");
    let first = |dir: &Path| -> Option<std::path::PathBuf> {
        let mut v: Vec<_> = std::fs::read_dir(dir)
            .ok()?
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "safetensors"))
            .collect();
        v.sort();
        v.into_iter().next()
    };
    let model = wait_for("model", 180, || first(&models));
    signal(&child, "INT");
    let (code, err) = finish(child, &rx, 60);
    assert_eq!(code, Some(130), "exit code; stderr:\n{err}");
    assert_eq!(err.matches(STOPPING).count(), 1, "{err}");
    assert!(err.contains("dram: error: interrupted after"), "{err}");
    assert!(!tab.join("table.md").exists() && !tab.join("table.json").exists(), "an interrupted table wrote its table");
    let bytes = std::fs::read(&model).unwrap();
    // The same command again finishes the table and reuses the model.
    let o = table().output().unwrap();
    assert!(o.status.success(), "the table run again: {}", String::from_utf8_lossy(&o.stderr));
    assert!(tab.join("table.md").is_file());
    assert_eq!(std::fs::read(&model).unwrap(), bytes, "{}: trained again", model.display());
}
