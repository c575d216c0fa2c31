//! `dram demo`, the README's first command: it runs on the embedded
//! synthetic conversations, writes what it says it writes, imports at its
//! default 30 fps, and at its default settings none of its five models runs
//! away when it forecasts freely (each drifts less than holding the last
//! pose after 60 s; at 90 fps with a little noise on the previous pose,
//! the demo's earlier default, two of the five drifted to 19 and 49
//! degrees at this seed). At seed 2 the weight average keeps early fusion
//! below holding (without it, 6.2 against 4.7 degrees). At both seeds
//! DRAM's `mean(delta)` tells the reaction windows from the rest better than
//! chance (AUC 0.67 and 0.59; without the weights of `--recipe react` it
//! was 0.45 and 0.43).

mod common;

use common::dram;

#[test]
fn the_demo_writes_its_outputs_and_no_model_drifts_past_holding_the_last_pose() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let run = dram().args(["demo", "--quiet", "--out"]).arg(&out).output().unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let stdout = String::from_utf8_lossy(&run.stdout);
    for what in ["table.md", "pck.svg", "player.html", "strip.svg"] {
        assert!(out.join(what).is_file(), "{what} missing");
        assert!(stdout.contains(&out.join(what).display().to_string()), "{what} not named in:\n{stdout}");
    }
    assert!(out.join("table.json").is_file());
    for label in ["| Human monadic |", "| Avatar monadic |", "| Early fusion |", "| DRAM w/o attention |", "| DRAM |"] {
        assert!(stdout.contains(label), "{label} not in the short table:\n{stdout}");
    }
    // The short table's drift column is table.json's, and its last row is
    // holding the last pose.
    let table: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("table.json")).unwrap()).unwrap();
    let rows = table["reactions"]["rows"].as_array().unwrap();
    let printed: Vec<Vec<&str>> = stdout
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| model"))
        .map(|l| l.trim_matches('|').split('|').map(str::trim).collect())
        .collect();
    assert_eq!(printed.len(), 6, "{stdout}");
    for (p, r) in printed.iter().zip(rows.iter().filter(|r| r["kind"].is_string())) {
        assert_eq!(p[5], format!("{:.2}", r["drift_deg"].as_f64().unwrap()), "{p:?} against {r}");
    }
    let hold = rows.iter().find(|r| r["kind"].is_null() && r["drift_deg"].is_number()).unwrap();
    assert_eq!(printed[5][0], "Hold the last pose");
    assert_eq!(printed[5][5], format!("{:.2}", hold["drift_deg"].as_f64().unwrap()));
    let meta: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(
            out.join("data/sessions").read_dir().unwrap().next().unwrap().unwrap().path().join("meta.json"),
        )
        .unwrap(),
    )
    .unwrap();
    assert_eq!(meta["fps"].as_f64(), Some(30.0), "{meta}");
    no_model_drifts_past_holding(&out);
    dram_attends_to_the_reactions(&out);
}

#[test]
fn at_another_seed_no_model_drifts_past_holding_the_last_pose() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let run = dram().args(["demo", "--quiet", "--seed", "2", "--out"]).arg(&out).output().unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    no_model_drifts_past_holding(&out);
    dram_attends_to_the_reactions(&out);
}

/// DRAM's `mean(delta)` on the probes of the demo in `out` separates the
/// reaction windows from the rest: ROC AUC above 0.55.
fn dram_attends_to_the_reactions(out: &std::path::Path) {
    let table: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("table.json")).unwrap()).unwrap();
    let rows = table["reactions"]["rows"].as_array().unwrap();
    let dram = rows.iter().find(|r| r["kind"] == "dram").expect("the DRAM row");
    let auc = dram["auc_probes"].as_f64().expect("DRAM's AUC of mean(delta) on the probes");
    assert!(auc > 0.55, "DRAM's AUC of mean(delta) {auc:.3}: no better than chance at telling the reactions");
}

/// Every model of the demo in `out` drifts less after 60 s than holding the
/// last pose.
fn no_model_drifts_past_holding(out: &std::path::Path) {
    let table: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("table.json")).unwrap()).unwrap();
    let rows = table["reactions"]["rows"].as_array().unwrap();
    let hold = rows
        .iter()
        .find(|r| r["kind"].is_null() && r["drift_deg"].is_number())
        .and_then(|r| r["drift_deg"].as_f64())
        .expect("the hold-the-last-pose row");
    let models: Vec<_> = rows.iter().filter(|r| r["kind"].is_string()).collect();
    assert_eq!(models.len(), 5);
    for r in models {
        let drift = r["drift_deg"].as_f64().unwrap();
        assert!(drift < hold, "{} drifts {drift:.2} deg after 60 s, holding the last pose {hold:.2}", r["kind"]);
    }
}
