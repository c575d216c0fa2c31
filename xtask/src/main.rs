//! Developer tasks of the dram workspace, in plain std Rust.
//!
//! - `cargo xtask ci`: everything CI runs, in order: formatting, clippy with
//!   `-D warnings` on all targets, the whole test suite in release mode, the
//!   kernel and layer tests again under every SIMD tier this CPU supports
//!   (`DRAM_SIMD=<tier>`, failing if the forced tier was not the one used),
//!   and the benchmarks, built and each run once (`cargo bench -- --test`).
//!   The cargo-fuzz targets (`fuzz/`, a workspace of its own that neither
//!   `--workspace` nor `fmt --all` reaches) are format-checked and built with
//!   clippy `-D warnings` on the stable toolchain, without cargo-fuzz; the
//!   crates' tests replay their corpora.
//!   Then the lean-runtime check (`dram-model` and `dram-capi` build, and
//!   pass clippy `-D warnings`, with `--no-default-features` and depend on
//!   no third-party crate beyond `wide`, `bytemuck`, `matrixmultiply` and
//!   theirs), and the C ABI example
//!   built with the system C compiler, and the library documentation with
//!   `RUSTDOCFLAGS=-D warnings`.
//!   The property tests run from a fixed seed ([`PROPTEST_SEED`]) so that a
//!   CI run is reproducible; export `PROPTEST_RNG_SEED` to explore others.
//! - `cargo xtask test`: the test suite and the forced-tier runs only.
//! - `cargo xtask fuzz`: the fuzz targets' formatting and build only.
//! - `cargo xtask lean`: the lean-runtime check only.
//! - `cargo xtask tiers`: the tiers this CPU supports.
//!
//! Must not depend on any crate (it runs before anything else is built).

use std::process::{Command, ExitCode};
use std::time::Instant;

/// The crates whose tests are repeated under every forced tier.
const TIER_CRATES: &[&str] = &["dram-kernels", "dram-conv", "dram-lstm", "dram-attention", "dram-loss", "dram-model"];

/// The third-party crates the embeddable runtime may depend on: the design
/// card's small crates and what they need.
const LEAN_ALLOWED: &[&str] = &["wide", "bytemuck", "matrixmultiply", "rawpointer", "safe_arch"];

/// The crates that make up the embeddable runtime (checked with `--no-default-features`).
const LEAN_CRATES: &[&str] = &["dram-model", "dram-capi"];

/// The proptest seed of CI runs unless `PROPTEST_RNG_SEED` is set.
const PROPTEST_SEED: &str = "20191014";

/// `cargo test` with the proptest seed of this run.
fn cargo_test() -> Command {
    let mut c = cargo();
    c.arg("test");
    if std::env::var_os("PROPTEST_RNG_SEED").is_none() {
        c.env("PROPTEST_RNG_SEED", PROPTEST_SEED);
    }
    c
}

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
                if std::arch::is_x86_feature_detected!("avx512vl") && std::arch::is_x86_feature_detected!("avx512vnni")
                {
                    t.push("avx512vnni");
                }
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

/// The fuzz targets compile against the current APIs (no nightly, no
/// cargo-fuzz: `cargo clippy` of the bins) and are formatted.
fn fuzz_build() -> Result<(), String> {
    let manifest = "fuzz/Cargo.toml";
    let mut c = cargo();
    c.args(["fmt", "--manifest-path", manifest, "--", "--check"]);
    run("fuzz targets formatting", c)?;
    let mut c = cargo();
    c.args(["clippy", "--locked", "--manifest-path", manifest, "--bins", "--", "-D", "warnings"]);
    // `--locked`: fuzz/Cargo.lock must be committed up to date (a dependency
    // added to a dram crate changes it too).
    run("fuzz targets build (clippy)", c).map_err(|e| {
        format!("{e} (if fuzz/Cargo.lock is out of date: `cargo tree --manifest-path fuzz/Cargo.toml > /dev/null` updates it; commit it)")
    })
}

fn tests() -> Result<(), String> {
    let mut c = cargo_test();
    c.args(["--workspace", "--release"]);
    run("tests (release)", c)?;
    for tier in supported_tiers() {
        let mut c = cargo_test();
        c.args(["--release", "--quiet"]);
        for p in TIER_CRATES {
            c.args(["-p", p]);
        }
        c.env("DRAM_SIMD", tier);
        run(&format!("kernel and layer tests with DRAM_SIMD={tier}"), c)?;
    }
    Ok(())
}

/// The runtime crates build and pass clippy with `--no-default-features`
/// and depend on no third-party crate beyond [`LEAN_ALLOWED`].
fn lean_runtime() -> Result<(), String> {
    for krate in LEAN_CRATES {
        let mut c = cargo();
        c.args(["build", "--quiet", "--release", "--no-default-features", "-p", krate]);
        run(&format!("lean build of {krate}"), c)?;
        // The workspace's clippy sees these crates with their default
        // features only: the lean build's own code is linted here.
        let mut c = cargo();
        c.args(["clippy", "--quiet", "--no-default-features", "-p", krate, "--", "-D", "warnings"]);
        run(&format!("lean clippy of {krate}"), c)?;
        let out = cargo()
            .args(["tree", "--quiet", "-p", krate, "--no-default-features", "-e", "normal", "--prefix", "none"])
            .output()
            .map_err(|e| format!("cargo tree: {e}"))?;
        if !out.status.success() {
            return Err(format!("cargo tree -p {krate} failed: {}", String::from_utf8_lossy(&out.stderr)));
        }
        let text = String::from_utf8_lossy(&out.stdout);
        let mut bad = Vec::new();
        for line in text.lines() {
            let name = line.split_whitespace().next().unwrap_or("");
            if name.is_empty() || name.starts_with("dram-") || LEAN_ALLOWED.contains(&name) {
                continue;
            }
            bad.push(name.to_string());
        }
        bad.sort();
        bad.dedup();
        if !bad.is_empty() {
            return Err(format!("the lean runtime {krate} depends on {bad:?}; only {LEAN_ALLOWED:?} are allowed"));
        }
        eprintln!("    {krate} --no-default-features: dram crates + {:?} only", LEAN_ALLOWED);
    }
    Ok(())
}

/// The C example of the C ABI, built with the system C compiler and run.
fn c_example() -> Result<(), String> {
    let script = std::path::Path::new("crates/dram-capi/run-c-example.sh");
    if !script.exists() {
        return Err(format!("{} is missing", script.display()));
    }
    let mut c = Command::new("bash");
    c.arg(script);
    run("C ABI example (cc)", c)
}

/// The library crates' documentation builds without a warning (broken or
/// ambiguous intra-doc links). The CLI's doc comments are its `--help` text.
fn docs() -> Result<(), String> {
    let mut c = cargo();
    c.args(["doc", "--quiet", "--workspace", "--exclude", "dram-cli", "--exclude", "xtask", "--no-deps"]);
    c.env("RUSTDOCFLAGS", "-D warnings");
    run("documentation", c)
}

/// The benchmarks build and run once each in criterion's test mode (a
/// bench that panics at run time fails here; nothing is timed). Only the
/// bench targets (`--bench '*'`): `--test` would run the libraries' unit
/// tests a second time, built in the bench profile.
fn bench_build() -> Result<(), String> {
    let mut c = cargo();
    c.args(["bench", "--workspace", "--quiet", "--bench", "*", "--", "--test"]);
    run("benchmarks (built, each run once in test mode)", c)
}

fn main() -> ExitCode {
    let task = std::env::args().nth(1).unwrap_or_default();
    // The steps name paths from the workspace root (`fuzz/Cargo.toml`, the C
    // example's script): run them there from whichever directory cargo was called.
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    if let Err(e) = std::env::set_current_dir(&root) {
        eprintln!("xtask: cannot enter the workspace root {}: {e}", root.display());
        return ExitCode::FAILURE;
    }
    let t = Instant::now();
    let r = match task.as_str() {
        "ci" => fmt_check()
            .and_then(|_| clippy())
            .and_then(|_| fuzz_build())
            .and_then(|_| tests())
            .and_then(|_| lean_runtime())
            .and_then(|_| c_example())
            .and_then(|_| docs())
            .and_then(|_| bench_build()),
        "lean" => lean_runtime(),
        "test" => tests(),
        "fuzz" => fuzz_build(),
        "tiers" => {
            println!("{}", supported_tiers().join(" "));
            Ok(())
        }
        _ => {
            eprintln!(
                "usage: cargo xtask <ci|test|fuzz|lean|tiers>\n  ci     everything CI runs\n  test   tests, and the kernel tests under every SIMD tier\n  fuzz   the fuzz targets' formatting and build\n  lean   the lean runtime's build, clippy and dependencies\n  tiers  the SIMD tiers this CPU supports"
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
