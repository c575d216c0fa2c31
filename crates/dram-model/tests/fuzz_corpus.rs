//! Replays the committed fuzz corpora of the model loaders
//! (`fuzz/corpus/fuzz_model/`, `fuzz/corpus/fuzz_config/`) so CI checks them
//! without a fuzzer, and keeps the seed inputs honest.

use std::path::{Path, PathBuf};

fn corpus(target: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/corpus").join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    assert!(!files.is_empty(), "empty corpus {}", dir.display());
    files
}

#[test]
fn model_file_corpus_replays() {
    let files = corpus("fuzz_model");
    let mut loaded = 0;
    for f in &files {
        let bytes = std::fs::read(f).unwrap();
        dram_model::fuzzing::model_file(&bytes).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        loaded += dram_model::Model::from_safetensors(&bytes, "x").is_ok() as usize;
    }
    assert!(loaded >= 2, "the corpus must keep some valid model files as seeds");
}

#[test]
fn config_corpus_replays() {
    for f in corpus("fuzz_config") {
        dram_model::fuzzing::config_json(&std::fs::read(&f).unwrap())
            .unwrap_or_else(|e| panic!("{}: {e}", f.display()));
    }
}

/// Writes the seed corpus (run by hand: `DRAM_WRITE_SEEDS=1 cargo test -p dram-model --test fuzz_corpus`).
#[test]
fn write_seeds_when_asked() {
    if std::env::var_os("DRAM_WRITE_SEEDS").is_none() {
        return;
    }
    use dram_model::{Kind, Model, ModelConfig, Preset, Variant};
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/corpus");
    for (i, (kind, variant)) in
        [(Kind::Dram, Variant::Tcn), (Kind::AvatarMonadic, Variant::Lstm), (Kind::HumanAudio, Variant::Tcn)]
            .into_iter()
            .enumerate()
    {
        let c = ModelConfig::new(kind, variant, Preset::Tiny, 2, vec!["a".into()], 30.0).unwrap();
        let m = Model::init(c.clone(), 1).unwrap();
        std::fs::write(dir.join(format!("fuzz_model/seed-{i}.safetensors")), m.to_safetensors(&[]).unwrap()).unwrap();
        std::fs::write(dir.join(format!("fuzz_config/seed-{i}.json")), c.to_json().to_string_compact()).unwrap();
    }
}
