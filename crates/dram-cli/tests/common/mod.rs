//! Helpers shared by the `dram` tool's integration tests.

use std::process::Command;

/// The `dram` binary of this build.
pub(crate) fn dram() -> Command {
    Command::new(env!("CARGO_BIN_EXE_dram"))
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
