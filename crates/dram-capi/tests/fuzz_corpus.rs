//! Replays the committed corpus of the C ABI fuzz target
//! (`fuzz/corpus/fuzz_capi/`) through the same harness, so CI checks it
//! without a fuzzer.

#[test]
fn capi_corpus_replays() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/corpus/fuzz_capi");
    let mut files: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    assert!(!files.is_empty());
    let mut loaded = 0;
    for f in &files {
        let bytes = std::fs::read(f).unwrap();
        dram_capi::fuzzing::load_and_step(&bytes).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        loaded += dram_model::Model::from_safetensors(&bytes, "x").is_ok() as usize;
    }
    assert!(loaded >= 2, "the corpus keeps valid model files as seeds");
}
