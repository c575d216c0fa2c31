//! Developer tasks of the dram workspace, in plain std Rust.
//!
//! - `cargo xtask ci`: everything CI runs, in order: formatting, clippy with
//!   `-D warnings` on all targets, the whole test suite in release mode, the
//!   kernel and layer tests again under every SIMD tier this CPU supports
//!   (`DRAM_SIMD=<tier>`, failing if the forced tier was not the one used),
//!   and `cargo bench --no-run`.
//! - `cargo xtask test`: the test suite and the forced-tier runs only.
//! - `cargo xtask tiers`: the tiers this CPU supports.
//!
//! Must not depend on any crate (it runs before anything else is built).

use std::process::{Command, ExitCode};
use std::time::Instant;

/// The crates whose tests are repeated under every forced tier.
const TIER_CRATES: &[&str] = &["dram-kernels", "dram-conv", "dram-lstm", "dram-attention", "dram-loss"];

fn cargo() -> Command {
    Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_string()))
}

fn run(title: &str, mut cmd: Command) -> Result<(), String> {
    eprintln!("\n==> {title}\n    {cmd:?}");
    let t = Instant::now();
    let status = cmd.status().map_err(|e| format!("{title}: could not start: {e}"))?;
    eprintln!("    ({:.1} s)", t.elapsed().as_secs_f64());
    if status.success() { Ok(()) } else { Err(format!("{title}: failed ({status})")) }
}

/// The tiers this CPU supports, as `DRAM_SIMD` names, slowest first.
fn supported_tiers() -> Vec<&'static str> {
    let mut t = vec!["scalar", "portable"];
    #[cfg(target_arch = "x86_64")]
    {
        let avx2 = std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma");
        if avx2 {
            t.push("avx2");
            if std::arch::is_x86_feature_detected!("avx512f") {
                t.push("avx512");
            }
        }
    }
    t
}

fn fmt_check() -> Result<(), String> {
    let mut c = cargo();
    c.args(["fmt", "--all", "--", "--check"]);
    run("formatting", c)
}

fn clippy() -> Result<(), String> {
    let mut c = cargo();
    c.args(["clippy", "--workspace", "--all-targets", "--", "-D", "warnings"]);
    run("clippy", c)
}

fn tests() -> Result<(), String> {
    let mut c = cargo();
    c.args(["test", "--workspace", "--release"]);
    run("tests (release)", c)?;
    for tier in supported_tiers() {
        let mut c = cargo();
        c.args(["test", "--release", "--quiet"]);
        for p in TIER_CRATES {
            c.args(["-p", p]);
        }
        c.env("DRAM_SIMD", tier);
        run(&format!("kernel and layer tests with DRAM_SIMD={tier}"), c)?;
    }
    Ok(())
}

fn bench_build() -> Result<(), String> {
    let mut c = cargo();
    c.args(["bench", "--workspace", "--no-run"]);
    run("benchmarks build", c)
}

fn main() -> ExitCode {
    let task = std::env::args().nth(1).unwrap_or_default();
    let t = Instant::now();
    let r = match task.as_str() {
        "ci" => fmt_check().and_then(|_| clippy()).and_then(|_| tests()).and_then(|_| bench_build()),
        "test" => tests(),
        "tiers" => {
            println!("{}", supported_tiers().join(" "));
            Ok(())
        }
        _ => {
            eprintln!(
                "usage: cargo xtask <ci|test|tiers>\n  ci     everything CI runs\n  test   tests, and the kernel tests under every SIMD tier\n  tiers  the SIMD tiers this CPU supports"
            );
            return ExitCode::from(2);
        }
    };
    match r {
        Ok(()) => {
            eprintln!("\nxtask {task}: all passed in {:.0} s", t.elapsed().as_secs_f64());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("\nxtask {task}: {e}");
            ExitCode::FAILURE
        }
    }
}
