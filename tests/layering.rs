//! The workspace's layering, checked against `cargo metadata`.
//!
//! Every crate's root doc says what it may and must not depend on; this test
//! holds the manifests to it, so that a dependency added in the wrong place
//! (serde in the embeddable runtime, the data crate in the trainer, a test
//! helper in a library's normal build) fails CI instead of slipping in:
//!
//! - each crate's normal (and build) dependencies are within the set its
//!   root doc allows, and an optional one is optional;
//! - a dram crate depends only on crates of lower layers (so the layers form
//!   no cycle), and `dram-testing` is never a normal dependency;
//! - every crate's root doc (library or binary) states its dependencies (a
//!   line that mentions what it depends on).

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

/// A package's normal and build dependencies: name and whether optional.
type Deps = Vec<(String, bool)>;

/// What one crate may depend on: its layer, the crates it may use and
/// those it may use only behind a feature.
struct Rule {
    layer: u32,
    allowed: &'static [&'static str],
    optional_only: &'static [&'static str],
}

/// The layering as the root docs state it.
fn rules() -> BTreeMap<&'static str, Rule> {
    let r = |layer, allowed, optional_only| Rule { layer, allowed, optional_only };
    BTreeMap::from([
        // The kernels: the design card's small crates only.
        ("dram-kernels", r(0, &["wide", "bytemuck", "matrixmultiply"][..], &[][..])),
        // Audio features and the WAV parser.
        ("dram-audio", r(0, &["realfft"], &[])),
        // Importers and the generator: no kernels, no model; the WAV parser
        // of dram-audio.
        ("dram-data", r(1, &["dram-audio", "hound", "serde", "serde_json"], &[])),
        // The layer crates: the kernels only.
        ("dram-conv", r(1, &["dram-kernels"], &[])),
        ("dram-lstm", r(1, &["dram-kernels"], &[])),
        ("dram-attention", r(1, &["dram-kernels"], &[])),
        ("dram-loss", r(1, &["dram-kernels"], &[])),
        // Rendering reads sessions, never the model.
        ("dram-render", r(2, &["dram-data", "serde", "serde_json"], &[])),
        // The embeddable runtime: the layer crates, rayon only behind `parallel`.
        (
            "dram-model",
            r(2, &["dram-kernels", "dram-conv", "dram-lstm", "dram-attention", "dram-loss", "rayon"], &["rayon"]),
        ),
        // The C ABI: the runtime and std.
        ("dram-capi", r(3, &["dram-model"], &[])),
        // Training takes sessions as plain buffers: not the data, audio or CLI crates.
        ("dram-train", r(3, &["dram-kernels", "dram-loss", "dram-model", "rayon"], &[])),
        // Evaluation: the model and the sessions, not training, audio, rendering or the CLI.
        ("dram-eval", r(3, &["dram-data", "dram-model", "rayon", "serde", "serde_json"], &[])),
        // The CLI assembles everything.
        (
            "dram-cli",
            r(
                4,
                &[
                    "dram-kernels",
                    "dram-model",
                    "dram-data",
                    "dram-audio",
                    "dram-train",
                    "dram-eval",
                    "dram-render",
                    "clap",
                    "indicatif",
                    "serde_json",
                    "ctrlc",
                ],
                &[],
            ),
        ),
        ("dram-testing", r(0, &[], &[])),
    ])
}

/// Every way `deps` of the packages breaks `rules`, as messages.
fn violations(rules: &BTreeMap<&str, Rule>, packages: &BTreeMap<String, Deps>) -> Vec<String> {
    let mut bad = Vec::new();
    for name in rules.keys() {
        if !packages.contains_key(*name) {
            bad.push(format!("{name}: in the rules but not a workspace member"));
        }
    }
    for (name, deps) in packages {
        if !name.starts_with("dram-") || name == "dram-workspace" {
            continue;
        }
        let Some(rule) = rules.get(name.as_str()) else {
            bad.push(format!("{name}: a workspace crate with no layering rule (add one to tests/layering.rs)"));
            continue;
        };
        for (dep, optional) in deps {
            if dep == "dram-testing" {
                bad.push(format!("{name}: depends on dram-testing outside [dev-dependencies]"));
                continue;
            }
            if !rule.allowed.contains(&dep.as_str()) {
                bad.push(format!("{name}: depends on {dep}, which its root doc does not allow"));
                continue;
            }
            if rule.optional_only.contains(&dep.as_str()) && !optional {
                bad.push(format!("{name}: depends on {dep} unconditionally; it must be optional (behind a feature)"));
            }
            if let Some(lower) = rules.get(dep.as_str())
                && lower.layer >= rule.layer
            {
                bad.push(format!(
                    "{name} (layer {}): depends on {dep} (layer {}), not a lower layer",
                    rule.layer, lower.layer
                ));
            }
        }
    }
    bad
}

/// The workspace's packages with their normal and build dependencies, and
/// the root source file of each library and binary target, from `cargo metadata`.
fn workspace_packages() -> (BTreeMap<String, Deps>, Vec<(String, String)>) {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = Command::new(cargo)
        .args(["metadata", "--format-version", "1", "--no-deps", "--offline"])
        .current_dir(root)
        .output()
        .expect("cargo metadata runs");
    assert!(out.status.success(), "cargo metadata failed: {}", String::from_utf8_lossy(&out.stderr));
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).expect("cargo metadata prints JSON");
    let mut deps = BTreeMap::new();
    let mut roots = Vec::new();
    for p in meta["packages"].as_array().expect("packages") {
        let name = p["name"].as_str().expect("name").to_string();
        let normal: Deps = p["dependencies"]
            .as_array()
            .expect("dependencies")
            .iter()
            .filter(|d| d["kind"].is_null() || d["kind"] == "build")
            .map(|d| (d["name"].as_str().expect("dep name").to_string(), d["optional"] == true))
            .collect();
        for t in p["targets"].as_array().expect("targets") {
            let kinds = t["kind"].as_array().expect("kind");
            if kinds.iter().any(|k| ["lib", "cdylib", "staticlib", "rlib", "bin"].contains(&k.as_str().unwrap_or(""))) {
                roots.push((name.clone(), t["src_path"].as_str().expect("src_path").to_string()));
            }
        }
        deps.insert(name, normal);
    }
    (deps, roots)
}

#[test]
fn every_crate_depends_only_on_what_its_root_doc_allows() {
    let (packages, _) = workspace_packages();
    let bad = violations(&rules(), &packages);
    assert!(bad.is_empty(), "layering broken:\n  {}", bad.join("\n  "));
}

#[test]
fn every_crate_root_doc_states_its_dependencies() {
    let (_, roots) = workspace_packages();
    let mut missing = Vec::new();
    for (name, path) in &roots {
        if !name.starts_with("dram-") {
            continue;
        }
        let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
        let doc: Vec<&str> = text.lines().take_while(|l| l.starts_with("//!") || l.trim().is_empty()).collect();
        if doc.is_empty() {
            missing.push(format!("{name}: {path} has no root `//!` doc"));
        } else if !doc.iter().any(|l| l.to_lowercase().contains("depend")) {
            missing.push(format!("{name}: {path}'s root doc does not say what the crate depends on"));
        }
    }
    assert!(missing.is_empty(), "{}", missing.join("\n"));
}

/// The checker itself: each kind of break is reported, naming the crate and the dependency.
#[test]
fn the_checker_reports_each_kind_of_break() {
    let rules = rules();
    let ok: BTreeMap<String, Deps> = rules
        .iter()
        .map(|(n, r)| {
            let deps = r.allowed.iter().map(|d| (d.to_string(), r.optional_only.contains(d))).collect();
            (n.to_string(), deps)
        })
        .collect();
    assert_eq!(violations(&rules, &ok), Vec::<String>::new());
    let with = |crate_: &str, dep: &str, optional: bool| {
        let mut p = ok.clone();
        p.get_mut(crate_).unwrap().push((dep.to_string(), optional));
        violations(&rules, &p)
    };
    assert_eq!(with("dram-model", "serde", false), ["dram-model: depends on serde, which its root doc does not allow"]);
    assert_eq!(
        with("dram-lstm", "dram-testing", false),
        ["dram-lstm: depends on dram-testing outside [dev-dependencies]"]
    );
    let mut p = ok.clone();
    p.get_mut("dram-model").unwrap().retain(|(d, _)| d != "rayon");
    p.get_mut("dram-model").unwrap().push(("rayon".into(), false));
    assert_eq!(
        violations(&rules, &p),
        ["dram-model: depends on rayon unconditionally; it must be optional (behind a feature)"]
    );
    let mut p = ok.clone();
    p.insert("dram-new".into(), vec![]);
    assert_eq!(
        violations(&rules, &p),
        ["dram-new: a workspace crate with no layering rule (add one to tests/layering.rs)"]
    );
    // A dependency on the same or a higher layer, were a rule to allow it.
    let mut rules2 = self::rules();
    rules2.get_mut("dram-conv").unwrap().allowed = &["dram-kernels", "dram-lstm"];
    let mut p = ok.clone();
    p.get_mut("dram-conv").unwrap().push(("dram-lstm".into(), false));
    assert_eq!(violations(&rules2, &p), ["dram-conv (layer 1): depends on dram-lstm (layer 1), not a lower layer"]);
}
