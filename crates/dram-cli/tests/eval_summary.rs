//! `dram eval`'s printed summary gives the reaction scores of each response
//! type, the APE inside the reaction windows (all and per type), the
//! head's error along each axis and less its constant offsets, and they are
//! the report's own numbers.

mod common;

use common::{dram, ok};

fn f3(v: &serde_json::Value) -> String {
    v.as_f64().map_or("-".into(), |x| format!("{x:.3}"))
}

#[test]
fn the_summary_prints_each_response_types_scores_from_the_report() {
    let dir = tempfile::tempdir().unwrap();
    let synth = dir.path().join("synth");
    ok(dram().args(["synth", "--out"]).arg(&synth).args(["--sessions", "3", "--minutes", "1", "--seed", "8"]));
    let data = dir.path().join("data");
    ok(dram().arg("import").arg(&synth).arg("--out").arg(&data).args(["--features", "log-energy", "--fps", "30"]));
    let model = dir.path().join("m.st");
    // Long enough for the scores to differ from each other (a model of one
    // tiny epoch forecasts a still pose: every score 0).
    let steps = ["--preset", "tiny", "--epochs", "3", "--steps-per-epoch", "20", "--window", "64", "--batch", "8"];
    ok(dram()
        .args(["train", "--sessions"])
        .arg(&data)
        .args(["--kind", "dram", "--lr", "3e-3", "--quiet"])
        .args(steps)
        .arg("--out")
        .arg(&model));
    let report = dir.path().join("ev.json");
    let mut eval = dram();
    eval.args(["eval", "--model"])
        .arg(&model)
        .arg("--sessions")
        .arg(&data)
        .args(["--all", "--no-drift", "--out"])
        .arg(&report);
    let out = eval.output().unwrap();
    assert!(out.status.success(), "{eval:?}: {}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let j: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let types = j["reaction"]["by_response"].as_array().unwrap();
    assert!(types.iter().any(|t| t["response_type"] == "nod"), "the synthetic avatar nods: {types:?}");
    let distinct = |t: &serde_json::Value| {
        let s = &t["scores"];
        let v: Vec<String> = ["react", "swap", "swap_lost", "swap_gained"].iter().map(|k| f3(&s[k])).collect();
        (1..v.len()).all(|i| !v[..i].contains(&v[i]))
    };
    assert!(types.iter().any(distinct), "the scores cannot tell a column from another: {types:?}");
    for t in types {
        let s = &t["scores"];
        let line = format!(
            "  {:<13} REACT {}, swap difference {} (lost {}, gained {}), AUC of mean(delta) {} ({} probes)",
            t["response_type"].as_str().unwrap(),
            f3(&s["react"]),
            f3(&s["swap"]),
            f3(&s["swap_lost"]),
            f3(&s["swap_gained"]),
            f3(&s["auc"]["auc"]),
            s["probes"]
        );
        assert!(text.lines().any(|l| l == line), "no line\n{line}\nin\n{text}");
    }
    // The APE inside the reaction windows, all together and per type, of each mode.
    let head = |a: &serde_json::Value| {
        let g = a["groups"].as_array().unwrap().iter().find(|g| g["group"] == "Head").unwrap();
        format!("{:.2}", g["value"].as_f64().unwrap())
    };
    for m in j["eval"]["modes"].as_array().unwrap() {
        let w = &m["reaction_windows"];
        let by: Vec<String> = m["reaction_windows_by_type"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| format!("{} {}", t["event_type"].as_str().unwrap(), head(&t["ape"])))
            .collect();
        assert!(!by.is_empty(), "{m}");
        let line = format!(
            "                inside the reaction windows APE {:.2} cm, Head {} ({}), {} frames",
            w["avg_cm"].as_f64().unwrap(),
            head(w),
            by.join(", "),
            w["frames"]
        );
        assert!(text.lines().any(|l| l == line), "no line\n{line}\nin\n{text}");
        // The head's error along each axis, all frames and inside the windows.
        let axes = |a: &serde_json::Value| {
            let g = a["groups_rms"].as_array().unwrap().iter().find(|g| g["group"] == "Head").unwrap();
            let r: Vec<String> =
                g["rms_cm"].as_array().unwrap().iter().map(|v| format!("{:.2}", v.as_f64().unwrap())).collect();
            assert!(r.iter().collect::<std::collections::BTreeSet<_>>().len() == 3, "{r:?}");
            r.join(" / ")
        };
        let line = format!(
            "                Head error sideways / up / forward (root mean square): {} cm, inside the reaction windows {}",
            axes(&m["pooled"]["ape"]),
            axes(w)
        );
        assert!(text.lines().any(|l| l == line), "no line\n{line}\nin\n{text}");
        // The head less each session's constant offset, and the offset's length.
        let offsets = |a: &serde_json::Value| {
            let of = |key: &str| {
                let g = a[key].as_array().unwrap().iter().find(|g| g["group"] == "Head").unwrap();
                g["value"].as_f64().unwrap()
            };
            let (free, off) = (of("groups_offset_free"), of("groups_offset"));
            let ape = a["groups"].as_array().unwrap().iter().find(|g| g["group"] == "Head").unwrap()["value"]
                .as_f64()
                .unwrap();
            assert!(free > 0.0 && free <= ape && off > 0.0, "{free} {off} {ape}");
            format!("{free:.2} cm (offset {off:.2} cm)")
        };
        let line = format!(
            "                Head less each session's constant offset: {}, inside the reaction windows {}",
            offsets(&m["pooled"]["ape"]),
            offsets(w)
        );
        assert!(text.lines().any(|l| l == line), "no line\n{line}\nin\n{text}");
        // The event-locked responses: the avatar's nods and both kinds of
        // posture shift, at 0.5 / 1 / 3 / 8 s after the onset.
        let curves = m["event_locked"].as_array().unwrap();
        let keys: Vec<(&str, &str)> =
            curves.iter().map(|c| (c["event_type"].as_str().unwrap(), c["cause"].as_str().unwrap())).collect();
        assert_eq!(keys, [("nod", "interlocutor"), ("posture_shift", "own"), ("posture_shift", "interlocutor")]);
        for c in curves {
            let lags: Vec<f64> = c["lags_s"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
            let pick = |key: &str| -> String {
                [0.5, 1.0, 3.0, 8.0]
                    .iter()
                    .map(|&l| lags.iter().position(|&x| x == l).unwrap())
                    .map(|i| format!("{:.1}", c[key][i].as_f64().unwrap()))
                    .collect::<Vec<_>>()
                    .join(" / ")
            };
            let n = c["events"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).max().unwrap();
            let cause = if c["cause"] == "own" { "own" } else { "caused by the interlocutor" };
            let line = format!(
                "                after the avatar's {n} {} ({cause}): {} moved 0.5 / 1 / 3 / 8 s after the onset: recording {} cm, forecast {}",
                c["event_type"].as_str().unwrap(),
                c["point"].as_str().unwrap(),
                pick("recording_cm"),
                pick("forecast_cm")
            );
            assert!(text.lines().any(|l| l == line), "no line\n{line}\nin\n{text}");
        }
    }
}
