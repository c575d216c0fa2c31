//! Which sessions `dram train` trains on and `dram eval` scores: a
//! dataset's test sessions never train, whatever validates; and a directory
//! of sessions without a split, given beside a dataset, is scored whole.

mod common;

use common::{TINY_TRAINING, dram, ok, small_dataset};

fn split_names(data: &std::path::Path, part: &str) -> Vec<String> {
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(data.join("split.json")).unwrap()).unwrap();
    v[part].as_array().unwrap().iter().map(|n| n.as_str().unwrap().to_string()).collect()
}

fn trained_on(model: &std::path::Path) -> Vec<String> {
    let l = dram_model::Model::load(model).unwrap();
    let meta = &l.metadata.iter().find(|(k, _)| k == "dram.sessions").unwrap().1;
    let v: serde_json::Value = serde_json::from_str(meta).unwrap();
    v["train"].as_array().unwrap().iter().map(|n| n.as_str().unwrap().to_string()).collect()
}

#[test]
fn test_sessions_never_train_and_split_less_sessions_are_scored() {
    let dir = tempfile::tempdir().unwrap();
    let data = small_dataset(dir.path(), 4, "data", 90.0);
    let test = split_names(&data, "test");
    assert!(!test.is_empty());
    let others: Vec<String> = ["train", "validation"].iter().flat_map(|p| split_names(&data, p)).collect();
    // Validating on a session named by --val: the test session stayed in
    // training (the split was applied only without --val).
    let model = dir.path().join("m.safetensors");
    ok(dram()
        .args(["train", "--sessions"])
        .arg(&data)
        .arg("--val")
        .arg(data.join("sessions").join(&others[0]))
        .args(["--kind", "dram"])
        .args(TINY_TRAINING)
        .arg("--out")
        .arg(&model));
    let trained = trained_on(&model);
    assert!(!trained.is_empty());
    for t in &test {
        assert!(!trained.contains(t), "test session {t} trained: {trained:?}");
    }

    // A copy of a session in a directory of its own, without a split.
    let extra = dir.path().join("extra");
    let copy = extra.join("extra_000");
    std::fs::create_dir_all(&copy).unwrap();
    for e in std::fs::read_dir(data.join("sessions").join(&test[0])).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), copy.join(e.file_name())).unwrap();
    }
    let report = dir.path().join("eval.json");
    ok(dram()
        .args(["eval", "--model"])
        .arg(&model)
        .arg("--sessions")
        .arg(&data)
        .arg(&extra)
        .args(["--no-drift", "--no-reaction", "--out"])
        .arg(&report));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    let scored: Vec<&str> =
        v["eval"]["modes"][0]["sessions"].as_array().unwrap().iter().map(|s| s["session"].as_str().unwrap()).collect();
    let mut want: Vec<&str> = test.iter().map(String::as_str).collect();
    want.push("extra_000");
    assert_eq!(scored, want, "the split-less directory's sessions are scored beside the test split");
}
