//! `dram train --reaction-weight`: the frames of the avatar's annotated
//! reactions weigh more in training, all at one weight or per reaction
//! type; a weight of 1 is the plain run.

mod common;

use common::{dram, ok, small_dataset};
use std::path::Path;

/// A tiny run whose windows (2048 frames) hold the whole 18 s session at
/// 90 fps, so that every reaction is trained on.
const TRAINING: [&str; 11] =
    ["--preset", "tiny", "--epochs", "1", "--steps-per-epoch", "2", "--window", "2048", "--batch", "2", "--quiet"];

fn train(data: &Path, out: &Path, weight: Option<&str>) -> Vec<f32> {
    let mut c = dram();
    c.args(["train", "--sessions"]).arg(data).args(["--kind", "dram"]).args(TRAINING).arg("--out").arg(out);
    if let Some(w) = weight {
        c.args(["--reaction-weight", w]);
    }
    ok(&mut c);
    dram_model::Model::load(out).unwrap().model.params().to_vec()
}

#[test]
fn reaction_weight_changes_training_and_one_is_the_plain_run() {
    let dir = tempfile::tempdir().unwrap();
    let data = small_dataset(dir.path(), 9, "data", 90.0);
    let plain = train(&data, &dir.path().join("plain.st"), None);
    assert_eq!(train(&data, &dir.path().join("one.st"), Some("1")), plain);
    let heavy = train(&data, &dir.path().join("heavy.st"), Some("5"));
    assert_ne!(heavy, plain, "the synthetic sessions' reactions weigh 5");
    // Per type: both at 5 is the single weight, both at 1 the plain run;
    // nods alone differ from both (seed 9's training session has a nod and
    // a posture shift caused by the interlocutor).
    assert_eq!(train(&data, &dir.path().join("both.st"), Some("posture_shift=5,nod=5")), heavy);
    assert_eq!(train(&data, &dir.path().join("ones.st"), Some("nod=1, posture_shift=1")), plain);
    let nods = train(&data, &dir.path().join("nods.st"), Some("nod=5"));
    assert_ne!(nods, heavy, "the posture shift weighs 1, not 5");
    assert_ne!(nods, plain);
}
