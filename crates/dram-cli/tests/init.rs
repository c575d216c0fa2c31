//! `dram train --init`: DRAM started from a trained DRAM w/o attention keeps
//! its weights' normalisation statistics and trains on.

mod common;

use common::{TINY_TRAINING, dram, ok};
use std::path::Path;

fn train(data: &Path, kind: &str, out: &Path, init: Option<&Path>) {
    let mut c = dram();
    c.args(["train", "--sessions"]).arg(data).args(["--kind", kind]).args(TINY_TRAINING).arg("--out").arg(out);
    if let Some(i) = init {
        c.arg("--init").arg(i);
    }
    ok(&mut c);
}

#[test]
fn dram_starts_from_a_dram_without_attention_and_keeps_its_statistics() {
    let dir = tempfile::tempdir().unwrap();
    for (name, seed) in [("a", "3"), ("b", "4")] {
        ok(dram().args(["synth", "--out"]).arg(dir.path().join(format!("synth_{name}"))).args([
            "--sessions",
            "3",
            "--minutes",
            "0.2",
            "--seed",
            seed,
        ]));
        ok(dram()
            .arg("import")
            .arg(dir.path().join(format!("synth_{name}")))
            .arg("--out")
            .arg(dir.path().join(name))
            .args(["--features", "log-energy"]));
    }
    let (na, dr) = (dir.path().join("na.safetensors"), dir.path().join("dram.safetensors"));
    train(&dir.path().join("a"), "dram_no_attention", &na, None);
    // Fine-tuned on other conversations: the statistics stay the initial model's.
    train(&dir.path().join("b"), "dram", &dr, Some(&na));
    let (src, got) = (dram_model::Model::load(&na).unwrap().model, dram_model::Model::load(&dr).unwrap().model);
    assert_eq!(got.config().kind, dram_model::Kind::Dram);
    assert_eq!(got.norm(), src.norm());
    assert_ne!(got.params(), src.params(), "it trained on");
    // Without --init the statistics are those of the training sessions.
    let fresh = dir.path().join("fresh.safetensors");
    train(&dir.path().join("b"), "dram", &fresh, None);
    assert_ne!(dram_model::Model::load(&fresh).unwrap().model.norm(), src.norm());
}
