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
