//! Helpers shared by the `dram` tool's integration tests.

use std::process::Command;

/// The `dram` binary of this build.
pub(crate) fn dram() -> Command {
    Command::new(env!("CARGO_BIN_EXE_dram"))
}

/// `dram table` of the `variants` on `data` into `out`: the tiny preset, a
/// one-second budget a model, quiet (add arguments to it).
#[allow(dead_code)] // not every test crate makes a table
pub(crate) fn tiny_table(data: &std::path::Path, out: &std::path::Path, variants: &[&str]) -> Command {
    let mut cmd = dram();
    cmd.args(["table", "--data"]).arg(data).arg("--out").arg(out).arg("--variants").args(variants);
    cmd.args(["--preset", "tiny", "-q", "--budget", "1"]);
    cmd
}

/// Runs `cmd` and fails the test, with its stderr, unless it succeeds.
pub(crate) fn ok(cmd: &mut Command) {
    let out = cmd.output().unwrap();
    assert!(out.status.success(), "{cmd:?}: {}", String::from_utf8_lossy(&out.stderr));
}

/// The arguments after `--kind K` of a seconds-long `dram train` run of a
/// tiny model (one epoch of two minibatches of four 32-frame windows), up to
/// `--out`.
#[allow(dead_code)] // not every test crate trains with it
pub(crate) const TINY_TRAINING: [&str; 11] =
    ["--preset", "tiny", "--epochs", "1", "--steps-per-epoch", "2", "--window", "32", "--batch", "4", "--quiet"];

/// Synthesises three 18 s conversations of `seed` into `dir/synth` and
/// imports them (log-energy features, `fps` frames per second) into
/// `dir/NAME`, which it returns.
#[allow(dead_code)] // not every test crate needs a dataset
pub(crate) fn small_dataset(dir: &std::path::Path, seed: u64, name: &str, fps: f64) -> std::path::PathBuf {
    let synth = dir.join("synth");
    if !synth.exists() {
        ok(dram()
            .args(["synth", "--out"])
            .arg(&synth)
            .args(["--sessions", "3", "--minutes", "0.3", "--seed"])
            .arg(seed.to_string()));
    }
    let data = dir.join(name);
    ok(dram()
        .arg("import")
        .arg(&synth)
        .arg("--out")
        .arg(&data)
        .args(["--features", "log-energy", "--fps"])
        .arg(fps.to_string()));
    data
}

/// Runs `dram forecast --json` of `model` on `session` into `out` (with
/// `extra` arguments) and returns its summary; fails the test on an error.
#[allow(dead_code)] // not every test crate forecasts
pub(crate) fn forecast(
    model: &std::path::Path,
    session: &std::path::Path,
    out: &std::path::Path,
    extra: &[&str],
) -> serde_json::Value {
    let mut cmd = dram();
    cmd.args(["forecast", "--model"]).arg(model).arg("--session").arg(session).arg("--out").arg(out).args(extra);
    let o = cmd.arg("--json").output().unwrap();
    assert!(o.status.success(), "{cmd:?}: {}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}
