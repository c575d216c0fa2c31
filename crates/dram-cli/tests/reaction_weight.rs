//! `dram train --reaction-weight`: the frames of the avatar's annotated
//! reactions weigh more in training; a weight of 1 is the plain run.

mod common;

use common::{TINY_TRAINING, dram, ok};
use std::path::Path;

fn train(data: &Path, out: &Path, weight: Option<&str>) -> Vec<f32> {
    let mut c = dram();
    c.args(["train", "--sessions"]).arg(data).args(["--kind", "dram"]).args(TINY_TRAINING).arg("--out").arg(out);
    if let Some(w) = weight {
        c.args(["--reaction-weight", w]);
    }
    ok(&mut c);
    dram_model::Model::load(out).unwrap().model.params().to_vec()
}

#[test]
fn reaction_weight_changes_training_and_one_is_the_plain_run() {
    let dir = tempfile::tempdir().unwrap();
    ok(dram().args(["synth", "--out"]).arg(dir.path().join("synth")).args([
        "--sessions",
        "3",
        "--minutes",
        "0.3",
        "--seed",
        "8",
    ]));
    let data = dir.path().join("data");
    ok(dram().arg("import").arg(dir.path().join("synth")).arg("--out").arg(&data).args(["--features", "log-energy"]));
    let plain = train(&data, &dir.path().join("plain.st"), None);
    assert_eq!(train(&data, &dir.path().join("one.st"), Some("1")), plain);
    let heavy = train(&data, &dir.path().join("heavy.st"), Some("5"));
    assert_ne!(heavy, plain, "the synthetic sessions' reactions weigh 5");
}
