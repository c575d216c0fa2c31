//! A model trained at 30 fps, run on sessions imported at 90: `dram
//! forecast`, `dram eval` and `dram render` draw its forecast at the sessions' rate
//! (`dram_eval::ClockedForecaster`), and at every third frame that is the
//! forecast of the same sessions imported at the model's rate; a rate that
//! is not a whole multiple is refused, naming the session.

mod common;

use common::{TINY_TRAINING, dram, forecast, ok};
use dram_data::npy;
use std::path::Path;

/// Three 18 s conversations imported at `fps` with the eGeMAPS features,
/// whose 100 Hz analysis clock is read at each frame's time (so the 30 and
/// 90 fps imports agree at every third frame; `log-energy` frames the audio
/// at the pose rate instead).
fn dataset(d: &Path, name: &str, fps: f64) -> std::path::PathBuf {
    let synth = d.join("synth");
    if !synth.exists() {
        ok(dram().args(["synth", "--out"]).arg(&synth).args(["--sessions", "3", "--minutes", "0.3", "--seed", "6"]));
    }
    let data = d.join(name);
    ok(dram().arg("import").arg(&synth).arg("--out").arg(&data).arg("--fps").arg(fps.to_string()));
    data
}

fn unit(q: &[f32]) -> Vec<f64> {
    let n = q.iter().map(|v| f64::from(*v).powi(2)).sum::<f64>().sqrt();
    let s = if q[0] < 0.0 { -1.0 } else { 1.0 };
    q.iter().map(|v| s * f64::from(*v) / n).collect()
}

#[test]
fn a_30_fps_model_is_drawn_at_90_fps() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let d30 = dataset(d, "d30", 30.0);
    let d90 = dataset(d, "d90", 90.0);
    let model = d.join("dram.st");
    ok(dram()
        .args(["train", "--sessions"])
        .arg(&d30)
        .args(["--kind", "dram"])
        .args(TINY_TRAINING)
        .arg("--out")
        .arg(&model));
    let take = std::fs::read_dir(d30.join("sessions")).unwrap().next().unwrap().unwrap().file_name();
    let (s30, s90) = (d30.join("sessions").join(&take), d90.join("sessions").join(&take));
    for (extra30, extra90, first) in [
        (&["--seed-frames", "30"][..], &["--seed-frames", "90"][..], 90usize),
        (&["--teacher-forced"][..], &["--teacher-forced"][..], 1),
    ] {
        let (o30, o90) = (d.join(format!("f30_{first}")), d.join(format!("f90_{first}")));
        forecast(&model, &s30, &o30, extra30);
        let j = forecast(&model, &s90, &o90, extra90);
        assert_eq!((j["fps"].as_f64(), j["model_fps"].as_f64()), (Some(90.0), Some(30.0)), "{j}");
        let (p30, p90) =
            (npy::read(&o30.join("avatar_pose.npy")).unwrap(), npy::read(&o90.join("avatar_pose.npy")).unwrap());
        let rec90 = npy::read(&s90.join("avatar_pose.npy")).unwrap();
        assert_eq!(p90.rows, rec90.rows, "one row per session frame");
        assert_eq!(j["first_forecast"], first);
        assert_eq!(&p90.data[..first * 48], &rec90.data[..first * 48], "the recorded rows");
        let mut worst = 0.0f64;
        for u in (first.next_multiple_of(3)..p90.rows).step_by(3) {
            for jn in 0..12 {
                let (a, b) = (&p90.data[u * 48 + 4 * jn..][..4], &p30.data[(u / 3) * 48 + 4 * jn..][..4]);
                for (x, y) in unit(a).iter().zip(unit(b)) {
                    worst = worst.max((x - y).abs());
                }
            }
        }
        // The two imports agree to float rounding (the 100 Hz audio clock
        // read at the same times, the poses at the same frames).
        assert!(worst < 1e-4, "first {first}: rows 3j differ from the 30 fps forecast by {worst}");
        // Between them, the slerp: row 3j + 1 lies between rows 3j and 3j + 3.
        let u = first + 31 - (first + 31) % 3;
        let dot = |a: &[f32], b: &[f32]| unit(a).iter().zip(unit(b)).map(|(x, y)| x * y).sum::<f64>().abs();
        let (a, m, b) =
            (&p90.data[u * 48 + 12..][..4], &p90.data[(u + 1) * 48 + 12..][..4], &p90.data[(u + 3) * 48 + 12..][..4]);
        assert!(dot(a, m) >= dot(a, b) - 1e-9 && dot(m, b) >= dot(a, b) - 1e-9, "row {u} + 1 is not between");
    }

    // dram eval on the 90 fps sessions: the clock is named and recorded.
    let report = d.join("ev90.json");
    let mut cmd = dram();
    cmd.args(["eval", "--model"]).arg(&model).arg("--sessions").arg(&d90).args([
        "--all",
        "--no-drift",
        "--no-reaction",
    ]);
    let o = cmd.arg("--out").arg(&report).output().unwrap();
    assert!(o.status.success(), "{cmd:?}: {}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(text.contains("runs at 30 fps on one frame in 3") && text.contains("drawn at their 90 fps"), "{text}");
    let j: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(j["eval"]["forecaster"]["output_fps"], 90.0);
    assert_eq!(j["eval"]["forecaster"]["fps"], 30.0);
    let frames = j["eval"]["modes"][0]["pooled"]["ape"]["frames"].as_u64().unwrap();
    let rows: u64 = std::fs::read_dir(d90.join("sessions"))
        .unwrap()
        .map(|e| npy::read(&e.unwrap().path().join("avatar_pose.npy")).unwrap().rows as u64 - 90)
        .sum();
    assert_eq!(frames, rows, "scored at 90 fps, after a 1 s seed");

    // dram render draws it too: the player's frames are the session's.
    let html = d.join("player.html");
    let mut cmd = dram();
    cmd.args(["render", "--model"]).arg(&model).arg("--session").arg(&s90).args(["--no-audio", "--out"]).arg(&html);
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "{cmd:?}: {}", String::from_utf8_lossy(&o.stderr));
    let page = std::fs::read_to_string(&html).unwrap();
    assert!(page.contains("drawn at 90 fps from the model's 30"), "the subtitle names the clock");

    // 45 fps is 1.5 times the model's rate: refused, naming the session.
    let d45 = dataset(d, "d45", 45.0);
    let s45 = d45.join("sessions").join(&take);
    let mut cmd = dram();
    cmd.args(["forecast", "--model"]).arg(&model).arg("--session").arg(&s45).arg("--out").arg(d.join("f45"));
    let o = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains(take.to_str().unwrap()) && err.contains("45 fps"), "{err}");
    assert!(err.contains("whole multiple of 30 fps"), "{err}");
}

/// `dram table --eval-data`: the table's models, trained at 30 fps, scored
/// on the 90 fps import of the same test takes (and first: an evaluation
/// by an older dram is done again when the table is run again). The models are reused, the
/// tables at 90 fps sit beside those at 30, and each model's evaluation is
/// `dram eval`'s on the 90 fps sessions, to the bit; a dataset without the
/// test takes, or at a rate that is not a whole multiple, is refused.
#[test]
fn a_table_is_drawn_at_90_fps() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let d30 = dataset(d, "d30", 30.0);
    let d90 = dataset(d, "d90", 90.0);
    let out = d.join("table");
    let table = |extra: &[&std::ffi::OsStr]| {
        let mut cmd = dram();
        cmd.arg("table").arg("--data").arg(&d30).arg("--out").arg(&out).args(extra).args([
            "--variants",
            "tcn",
            "--preset",
            "tiny",
            "--budget",
            "2",
            "--steps-per-epoch",
            "2",
            "--window",
            "32",
            "--batch",
            "4",
            "--threads",
            "1",
        ]);
        cmd.output().unwrap()
    };
    let o = table(&[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // An evaluation written by an older dram (without the constant
    // offsets) is done again, to the same file; the others are kept.
    let ev = |stem: &str| out.join(format!("evals/{stem}.json"));
    let fresh = std::fs::read(ev("dram_tcn")).unwrap();
    let kept = std::fs::read(ev("human_monadic_tcn")).unwrap();
    let mut old: serde_json::Value = serde_json::from_slice(&fresh).unwrap();
    for m in old["eval"]["modes"].as_array_mut().unwrap() {
        m["pooled"]["ape"].as_object_mut().unwrap().remove("avg_offset_free_cm");
    }
    std::fs::write(ev("dram_tcn"), serde_json::to_vec(&old).unwrap()).unwrap();
    let o = table(&[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert_eq!(err.matches("was written by an older dram (no constant offsets); evaluating again").count(), 1, "{err}");
    assert_eq!(std::fs::read(ev("dram_tcn")).unwrap(), fresh);
    assert_eq!(std::fs::read(ev("human_monadic_tcn")).unwrap(), kept);
    let o = table(&["--eval-data".as_ref(), d90.as_os_str()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert_eq!(err.matches(": reusing ").count(), 7, "the 30 fps models are reused: {err}");
    let md = std::fs::read_to_string(out.join("table_at90fps.md")).unwrap();
    assert!(md.contains("at 90 fps: the models at 30 fps, drawn between their frames (one in 3)"), "{md}");
    assert!(out.join("table.md").exists() && out.join("pck_at90fps.svg").exists() && out.join("pck.svg").exists());
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("table_at90fps.json")).unwrap()).unwrap();
    assert_eq!((j["fps"].as_f64(), j["model_fps"].as_f64()), (Some(90.0), Some(30.0)));
    // The DRAM-TCN row is `dram eval`'s on the 90 fps test sessions.
    let report = d.join("ev.json");
    let mut cmd = dram();
    cmd.args(["eval", "--model"]).arg(out.join("models/dram_tcn.safetensors")).arg("--sessions").arg(&d90);
    ok(cmd.arg("--out").arg(&report));
    let read = |p: &Path| serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(p).unwrap()).unwrap();
    let (ours, theirs) = (read(&out.join("evals_at90fps/dram_tcn.json")), read(&report));
    let pooled = |v: &serde_json::Value| v["eval"]["modes"][0]["pooled"]["ape"].clone();
    assert_eq!(pooled(&ours), pooled(&theirs));
    assert_eq!(ours["eval"]["forecaster"]["output_fps"], 90.0);
    let at30 = read(&out.join("evals/dram_tcn.json"));
    let frames = |v: &serde_json::Value| pooled(v)["frames"].as_u64().unwrap();
    assert!(frames(&ours) > 2 * frames(&at30), "scored at 90 fps: {} against {}", frames(&ours), frames(&at30));

    // Refused: the 45 fps import (not a whole multiple), and a dataset
    // without the test takes.
    let d45 = dataset(d, "d45", 45.0);
    let o = table(&["--eval-data".as_ref(), d45.as_os_str()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("45 fps is not a whole multiple of the training sessions' 30 fps"),
        "{err}"
    );
    let split = read(&d30.join("split.json"));
    let test_take = split["test"][0].as_str().unwrap();
    let other = d.join("other");
    std::fs::create_dir_all(other.join("sessions")).unwrap();
    for e in std::fs::read_dir(d90.join("sessions")).unwrap() {
        let e = e.unwrap();
        if e.file_name() != test_take {
            let to = other.join("sessions").join(e.file_name());
            std::fs::create_dir(&to).unwrap();
            for f in std::fs::read_dir(e.path()).unwrap() {
                let f = f.unwrap();
                std::fs::copy(f.path(), to.join(f.file_name())).unwrap();
            }
        }
    }
    let o = table(&["--eval-data".as_ref(), other.as_os_str()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("has no session") && err.contains("one of the test sessions"), "{err}");
}
