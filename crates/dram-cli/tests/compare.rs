//! `dram compare`: two `dram eval` reports, session by session, with the
//! paired t-test; the figures are the reports' own.

mod common;

use common::{TINY_TRAINING, dram, ok, small_dataset};
use serde_json::Value;
use std::path::Path;

fn eval(data: &Path, kind: &str, dir: &Path, extra: &[&str]) -> std::path::PathBuf {
    let model = dir.join(format!("{kind}.st"));
    ok(dram()
        .args(["train", "--sessions"])
        .arg(data)
        .args(["--kind", kind])
        .args(TINY_TRAINING)
        .arg("--out")
        .arg(&model));
    let out = dir.join(format!("{kind}{}.eval.json", extra.len()));
    ok(dram()
        .args(["eval", "--model"])
        .arg(&model)
        .arg("--sessions")
        .arg(data)
        .args(["--no-drift", "--no-reaction"])
        .args(extra)
        .arg("--out")
        .arg(&out));
    out
}

fn compare(a: &Path, b: &Path, extra: &[&str]) -> Value {
    let out = dram().arg("compare").arg(a).arg(b).args(extra).arg("--json").output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The per-session values of `measure` in a `dram eval` report.
fn per_session(report: &Path, windows: bool, group: &str) -> Vec<(String, f64)> {
    let v: Value = serde_json::from_slice(&std::fs::read(report).unwrap()).unwrap();
    let m = &v["eval"]["modes"][0];
    assert_eq!(m["mode"], "autoregressive");
    m["sessions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            let ape = if windows { &s["reaction_windows"] } else { &s["metrics"]["ape"] };
            let g = ape["groups"].as_array().unwrap().iter().find(|g| g["group"] == group).unwrap();
            (s["session"].as_str().unwrap().to_string(), g["value"].as_f64().unwrap())
        })
        .collect()
}

/// The `(a, b)` of each session of a `dram compare --json` answer.
fn pairs_of(c: &Value) -> Vec<(f64, f64)> {
    c["sessions"].as_array().unwrap().iter().map(|s| (s["a"].as_f64().unwrap(), s["b"].as_f64().unwrap())).collect()
}

#[test]
fn compare_pairs_the_reports_sessions_and_tests_the_difference() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let data = small_dataset(d, 5, "data", 30.0);
    // Every session (the split leaves one test session; the t-test needs two).
    let a = eval(&data, "dram", d, &["--all"]);
    let b = eval(&data, "human_monadic", d, &["--all"]);
    for (windows, group) in [(true, "Head"), (false, "Torso")] {
        let flags: Vec<&str> = if windows { vec!["--group", "head", "--windows"] } else { vec!["--group", "torso"] };
        let c = compare(&a, &b, &flags);
        let (wa, wb) = (per_session(&a, windows, group), per_session(&b, windows, group));
        let sessions = c["sessions"].as_array().unwrap();
        assert_eq!(sessions.len(), 3);
        let mut diffs = Vec::new();
        for ((s, (na, va)), (nb, vb)) in sessions.iter().zip(&wa).zip(&wb) {
            assert_eq!((s["session"].as_str().unwrap(), s["session"].as_str().unwrap()), (na.as_str(), nb.as_str()));
            assert_eq!((s["a"].as_f64().unwrap(), s["b"].as_f64().unwrap()), (*va, *vb));
            diffs.push(va - vb);
        }
        let mean = diffs.iter().sum::<f64>() / 3.0;
        let t = &c["t_test"];
        assert!((t["mean_diff"].as_f64().unwrap() - mean).abs() < 1e-12, "{t}");
        assert_eq!(t["n"], 3);
        assert_eq!(c["a_lower_in"].as_u64().unwrap() as usize, diffs.iter().filter(|x| **x < 0.0).count());
    }
    // One type's windows: the reports' own per-type values (the synthetic
    // avatar nods in every session).
    let nods = |r: &Path| -> Vec<f64> {
        let v: Value = serde_json::from_slice(&std::fs::read(r).unwrap()).unwrap();
        let ss = v["eval"]["modes"][0]["sessions"].as_array().unwrap().clone();
        ss.iter()
            .map(|s| {
                let t = s["reaction_windows_by_type"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .find(|t| t["event_type"] == "nod")
                    .unwrap();
                let g = t["ape"]["groups"].as_array().unwrap().iter().find(|g| g["group"] == "Head").unwrap();
                g["value"].as_f64().unwrap()
            })
            .collect()
    };
    let c = compare(&a, &b, &["--group", "head", "--windows", "--window-type", "nod"]);
    assert_eq!(
        (c["measure"].as_str(), c["window_type"].as_str()),
        (Some("Head APE inside the nod windows"), Some("nod"))
    );
    let got = pairs_of(&c);
    assert_eq!(got, nods(&a).into_iter().zip(nods(&b)).collect::<Vec<_>>());
    // Less each session's constant offset: the reports' own values, and
    // never above the APE.
    let c = compare(&a, &b, &["--group", "head", "--windows", "--offset-free"]);
    assert_eq!(
        (c["measure"].as_str(), c["offset_free"].as_bool()),
        (Some("Head APE less each session's constant offset inside the reaction windows"), Some(true))
    );
    let free = |r: &Path| -> Vec<f64> {
        let v: Value = serde_json::from_slice(&std::fs::read(r).unwrap()).unwrap();
        let ss = v["eval"]["modes"][0]["sessions"].as_array().unwrap().clone();
        ss.iter()
            .map(|s| {
                let w = &s["reaction_windows"];
                let g = w["groups_offset_free"].as_array().unwrap().iter().find(|g| g["group"] == "Head").unwrap();
                g["value"].as_f64().unwrap()
            })
            .collect()
    };
    let got = pairs_of(&c);
    assert_eq!(got, free(&a).into_iter().zip(free(&b)).collect::<Vec<_>>());
    for ((fa, fb), ((_, va), (_, vb))) in
        got.iter().zip(per_session(&a, true, "Head").iter().zip(&per_session(&b, true, "Head")))
    {
        assert!(fa <= va && fb <= vb && *fa > 0.0, "{fa} {va} {fb} {vb}");
    }
    for (flags, msg) in [
        (&["--window-type", "nod"][..], "--window-type picks among the reaction windows: add --windows"),
        (&["--windows", "--window-type", "beat"][..], "--window-type \"beat\": expected nod or posture_shift"),
    ] {
        let out = dram().arg("compare").arg(&a).arg(&b).args(flags).output().unwrap();
        assert_eq!(out.status.code(), Some(1));
        assert!(String::from_utf8_lossy(&out.stderr).contains(msg), "{}", String::from_utf8_lossy(&out.stderr));
    }
    // Per 5 s block (Table 1's pairing): the reports' blocks, every session's.
    let blocks = |r: &Path| -> Vec<f64> {
        let v: Value = serde_json::from_slice(&std::fs::read(r).unwrap()).unwrap();
        let ss = v["eval"]["modes"][0]["sessions"].as_array().unwrap().clone();
        ss.iter()
            .flat_map(|s| s["block_ape_cm"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect::<Vec<_>>())
            .collect()
    };
    let (ba, bb) = (blocks(&a), blocks(&b));
    assert!(ba.len() > 3, "{} blocks", ba.len());
    let c = compare(&a, &b, &["--pairing", "blocks"]);
    assert_eq!((c["pairing"].as_str(), c["t_test"]["n"].as_u64()), (Some("5 s blocks"), Some(ba.len() as u64)));
    let mean = ba.iter().zip(&bb).map(|(x, y)| x - y).sum::<f64>() / ba.len() as f64;
    assert!((c["t_test"]["mean_diff"].as_f64().unwrap() - mean).abs() < 1e-12);
    assert!(c["sessions"].as_array().unwrap().is_empty());
    let out = dram().arg("compare").arg(&a).arg(&b).args(["--pairing", "blocks", "--windows"]).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--pairing blocks pairs the average APE over all frames"));
    // A report against itself: no difference at all.
    let same = compare(&a, &a, &[]);
    assert_eq!((same["t_test"]["mean_diff"].as_f64(), same["t_test"]["p_value"].as_f64()), (Some(0.0), Some(1.0)));
    // Reports of other sessions do not pair.
    let one = eval(&data, "avatar_audio", d, &[]);
    let out = dram().arg("compare").arg(&a).arg(&one).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("cover 3 and 1 sessions"), "{err}");
}
