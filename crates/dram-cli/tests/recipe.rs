//! `dram train --recipe`: a recipe is its options, those given on the
//! command line win, and sessions at another frame rate are refused.

mod common;

use common::{dram, ok, small_dataset};
use std::path::Path;

/// A tiny run whose windows (1024 frames) hold the whole 18 s session at
/// 30 fps, so that every reaction is trained on.
const TRAINING: [&str; 11] =
    ["--preset", "tiny", "--epochs", "1", "--steps-per-epoch", "2", "--window", "1024", "--batch", "2", "--quiet"];

/// The react recipe, spelt out.
const REACT: [&str; 15] = [
    "--input-noise",
    "10",
    "--input-offset",
    "3",
    "--monadic-weight",
    "1",
    "--delta-weight",
    "1.2",
    "--delta-outside-reactions",
    "--reaction-weight",
    "nod=40,posture_shift=70",
    "--ema",
    "0.995",
    "--patience",
    "1000",
];

fn train(data: &Path, out: &Path, extra: &[&str]) -> Vec<f32> {
    train_kind("dram", data, out, extra)
}

fn train_kind(kind: &str, data: &Path, out: &Path, extra: &[&str]) -> Vec<f32> {
    let mut c = dram();
    c.args(["train", "--sessions"]).arg(data).args(["--kind", kind]).args(TRAINING).arg("--out").arg(out);
    ok(c.args(extra));
    dram_model::Model::load(out).unwrap().model.params().to_vec()
}

/// The training summary a model file carries (`dram.train`).
fn summary(model: &Path) -> serde_json::Value {
    let l = dram_model::Model::load(model).unwrap();
    let (_, v) = l.metadata.iter().find(|(k, _)| k == "dram.train").expect("dram.train");
    serde_json::from_str(v).unwrap()
}

#[test]
fn a_recipe_is_its_options_the_command_line_wins_and_the_frame_rate_is_checked() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let data = small_dataset(d, 9, "data30", 30.0);

    let spelt = train(&data, &d.join("spelt.st"), &REACT);
    assert_eq!(train(&data, &d.join("recipe.st"), &["--recipe", "react"]), spelt);
    // The model file records the recipe and the settings it stood for.
    let (typed, named) = (summary(&d.join("spelt.st")), summary(&d.join("recipe.st")));
    assert_eq!((typed["recipe"].as_str(), named["recipe"].as_str()), (None, Some("react")));
    assert_eq!(typed["settings"], named["settings"]);
    let set = &named["settings"];
    assert_eq!(
        (set["input_offset"].as_str(), set["ema"].as_str(), set["delta_weight"].as_str()),
        (Some("3.0"), Some("0.995"), Some("1.2"))
    );
    assert_eq!(set["delta_outside_reactions"], true);
    assert_ne!(train(&data, &d.join("plain.st"), &[]), spelt, "the recipe's options change training");

    // An option given on the command line replaces the recipe's, before or after --recipe.
    let mut no_offset = REACT.to_vec();
    no_offset[3] = "0";
    let spelt0 = train(&data, &d.join("spelt0.st"), &no_offset);
    assert_ne!(spelt0, spelt, "the offset changes training");
    assert_eq!(train(&data, &d.join("r0.st"), &["--recipe", "react", "--input-offset", "0"]), spelt0);
    assert_eq!(train(&data, &d.join("r0b.st"), &["--input-offset=0", "--recipe=react"]), spelt0);
    // react-one-step is react without the offset.
    assert_eq!(train(&data, &d.join("one.st"), &["--recipe", "react-one-step"]), spelt0);
    assert_eq!(summary(&d.join("one.st"))["recipe"].as_str(), Some("react-one-step"));

    // A model that reads neither its own pose nor a residual gets from the
    // recipe only what acts on it: the weight average and the reaction weights.
    let hm = train_kind("human_monadic", &data, &d.join("hm.st"), &["--recipe", "react"]);
    let hm_two = ["--ema", "0.995", "--reaction-weight", "nod=40,posture_shift=70"];
    assert_eq!(hm, train_kind("human_monadic", &data, &d.join("hm2.st"), &hm_two));
    assert_ne!(hm, train_kind("human_monadic", &data, &d.join("hm0.st"), &[]));

    // The same synthetic set at 90 fps is refused, by session and frame rate.
    let data90 = small_dataset(d, 9, "data90", 90.0);
    let out = dram()
        .args(["train", "--sessions"])
        .arg(&data90)
        .args(["--kind", "dram", "--recipe", "react"])
        .args(TRAINING)
        .arg("--out")
        .arg(d.join("m90.st"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("measured on sessions at 30 fps, but") && err.contains("is at 90 fps"), "{err}");
    assert!(!d.join("m90.st").exists());
}
