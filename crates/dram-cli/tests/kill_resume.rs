//! Crash-safe training: a `dram train` process is killed (SIGKILL) at random
//! points, many times, and restarted with `--resume` each time. Checked:
//! (a) after every kill the checkpoint (if any) is complete and parses, and
//! no model file is half-written; (b) no completed epoch is lost: the
//! checkpoint never goes back, so at most the epoch in progress (one
//! checkpoint interval) is redone; (c) the final weights are bit-identical to
//! those of an uninterrupted run.

mod common;

use common::{dram, ok, small_dataset};
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;

/// `next_epoch` of a checkpoint, after checking that the file parses.
fn checkpoint_epoch(path: &Path) -> Option<usize> {
    let bytes = std::fs::read(path).ok()?;
    let parsed = dram_model::safetensors::parse(&bytes)
        .unwrap_or_else(|e| panic!("checkpoint {} is corrupt: {e}", path.display()));
    let state = parsed.meta("dram.checkpoint").expect("checkpoint has its run state");
    let j = dram_model::json::Json::parse(state).expect("run state is JSON");
    Some(j.get("next_epoch").and_then(|v| v.as_usize()).expect("next_epoch"))
}

fn params(path: &Path) -> Vec<f32> {
    let l = dram_model::Model::load(path).unwrap_or_else(|e| panic!("model {} does not load: {e}", path.display()));
    l.model.params().to_vec()
}

#[test]
fn killed_and_resumed_training_ends_with_the_uninterrupted_weights() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let data = small_dataset(d, 4, "data", 90.0);
    let train = |out: &PathBuf, resume: bool| {
        let mut c = dram();
        c.args(["train", "--sessions"]).arg(&data).args([
            "--kind",
            "dram",
            "--variant",
            "lstm",
            "--preset",
            "tiny",
            "--epochs",
            "200",
            "--patience",
            "1000",
            "--steps-per-epoch",
            "12",
            "--window",
            "48",
            "--batch",
            "8",
            "--seed",
            "3",
            "--threads",
            "1",
            "--quiet",
        ]);
        c.arg("--out").arg(out);
        if resume {
            c.arg("--resume").arg(out.with_extension("ckpt"));
        }
        c
    };
    let whole = d.join("whole.safetensors");
    let t = std::time::Instant::now();
    ok(&mut train(&whole, false));
    // Kill intervals scale with the uninterrupted run (process start
    // included), so a debug build, many times slower, is killed as often
    // per run as a release one: 1-10% of it, at least 20 ms.
    let whole_ms = t.elapsed().as_millis() as u64;
    let want = params(&whole);

    let out = d.join("killed.safetensors");
    let ckpt = out.with_extension("ckpt");
    let mut rng = 0x9E37_79B9_7F4A_7C15u64;
    // A machine busy with other work while the uninterrupted run was timed
    // makes the intervals too long for ten kills to land; then the whole
    // killed sequence starts again from nothing at half the intervals.
    let mut kills = 0;
    for attempt in 0..6u32 {
        let _ = std::fs::remove_file(&out);
        let _ = std::fs::remove_file(&ckpt);
        let scale = 1u64 << attempt;
        kills = 0;
        let mut last_epoch = 0usize;
        loop {
            let mut child = train(&out, true).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            let wait = Duration::from_millis(((whole_ms / 100 + rng % (whole_ms / 11).max(1)) / scale).max(20));
            std::thread::sleep(wait);
            match child.try_wait().unwrap() {
                Some(status) => {
                    assert!(status.success(), "a resumed run failed");
                    break;
                }
                None => {
                    child.kill().unwrap(); // SIGKILL
                    child.wait().unwrap();
                    kills += 1;
                }
            }
            // (a) whatever the kill interrupted, the files on disk are whole.
            if let Some(e) = checkpoint_epoch(&ckpt) {
                // (b) completed epochs are never lost.
                assert!(e >= last_epoch, "the checkpoint went back from epoch {last_epoch} to {e}");
                last_epoch = e;
            }
            if out.exists() {
                params(&out);
            }
            assert!(kills < 400, "training never finished between kills");
        }
        // (c) bit-identical to the uninterrupted run, however many kills landed.
        assert_eq!(params(&out), want, "after {kills} kills the weights differ from the uninterrupted run");
        if kills >= 10 {
            break;
        }
        eprintln!("attempt {attempt}: only {kills} kills landed; again at shorter intervals");
    }
    assert!(kills >= 10, "only {kills} kills landed; the test did not exercise resuming");
    eprintln!("{kills} kills (the whole run took {whole_ms} ms), resumed each time; final weights identical");
}
