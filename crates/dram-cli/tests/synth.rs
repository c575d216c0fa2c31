//! `dram synth --turn-shifts`: the share of posture shifts that start with
//! the person's own turns reaches the plan, the events and `synth.json`.

mod common;

use common::{dram, ok};
use serde_json::Value;
use std::path::Path;

fn synth(out: &Path, extra: &[&str]) -> (Value, Value) {
    ok(dram().args(["synth", "--out"]).arg(out).args(["--sessions", "1", "--minutes", "4", "--seed", "2"]).args(extra));
    let read =
        |name: &str| -> Value { serde_json::from_str(&std::fs::read_to_string(out.join(name)).unwrap()).unwrap() };
    (read("synth.json"), read("synth_000_events.json"))
}

/// The avatar's own (not mirrored) shifts, and how many of them start 0-0.3 s
/// into one of its turns.
fn own_shifts_at_turns(ev: &Value) -> (usize, usize) {
    let of = |ty: &str, cause: &str| -> Vec<f64> {
        ev["events"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|e| e["person"] == "main-agent" && e["type"] == ty && e["cause"] == cause)
            .map(|e| e["time"].as_f64().unwrap())
            .collect()
    };
    let (turns, shifts) = (of("turn", "own"), of("posture_shift", "own"));
    let at = shifts.iter().filter(|&&s| turns.iter().any(|&t| s >= t && s <= t + 0.3 + 1e-9)).count();
    (shifts.len(), at)
}

#[test]
fn turn_shifts_tie_the_avatars_own_shifts_to_its_turns() {
    let dir = tempfile::tempdir().unwrap();
    let (cfg, ev) = synth(&dir.path().join("locked"), &["--turn-shifts", "1"]);
    assert_eq!(cfg["config"]["conversation"]["turn_shift_fraction"], 1.0);
    let (n, at) = own_shifts_at_turns(&ev);
    assert!(n >= 3, "{n} own shifts in 4 minutes");
    assert_eq!(at, n, "every own shift starts with a turn");
    // By default they come at random times, and synth.json is as before.
    let (cfg, ev) = synth(&dir.path().join("free"), &[]);
    assert!(cfg["config"]["conversation"].get("turn_shift_fraction").is_none());
    let (n, at) = own_shifts_at_turns(&ev);
    assert!(n >= 3 && at < n, "{at} of {n} own shifts at turns by default");
}
