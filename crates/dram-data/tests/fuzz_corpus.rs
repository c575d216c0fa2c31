//! Replays the committed fuzz corpora (`fuzz/corpus/<target>/`) through the
//! same harness functions the cargo-fuzz targets call, so CI checks every
//! seed and every past crash without a fuzzer. Also checks the numpy-written
//! fixtures read to the values numpy wrote.

use std::path::{Path, PathBuf};

use dram_data::fuzzing;

fn corpus(target: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/corpus").join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    assert!(!files.is_empty(), "empty corpus {}", dir.display());
    files
}

/// The hand-made seeds (not the `crash-*` regressions found by fuzzing).
fn seeds(target: &str) -> Vec<PathBuf> {
    corpus(target).into_iter().filter(|p| !p.file_name().unwrap().to_string_lossy().starts_with("crash-")).collect()
}

fn replay(target: &str, f: fn(&[u8]) -> Result<(), String>) {
    for p in corpus(target) {
        let bytes = std::fs::read(&p).unwrap();
        if let Err(e) = f(&bytes) {
            panic!("{}: {e}", p.display());
        }
        // Every prefix of a seed is a truncated file: the readers must stay calm.
        for cut in [0, 1, 7, bytes.len() / 3, bytes.len() / 2, bytes.len().saturating_sub(1)] {
            if let Err(e) = f(&bytes[..cut.min(bytes.len())]) {
                panic!("{} cut at {cut}: {e}", p.display());
            }
        }
    }
}

#[test]
fn replay_bvh() {
    replay("fuzz_bvh", fuzzing::bvh);
    for p in seeds("fuzz_bvh") {
        dram_data::bvh::read(&p).unwrap_or_else(|e| panic!("seed does not parse: {e}"));
    }
}

#[test]
fn replay_npy() {
    replay("fuzz_npy", fuzzing::npy);
}

#[test]
fn replay_csv() {
    replay("fuzz_csv", fuzzing::csv);
    for p in seeds("fuzz_csv") {
        dram_data::opensmile::read_csv(&p).unwrap();
    }
}

#[test]
fn replay_manifest() {
    replay("fuzz_manifest", fuzzing::manifest);
}

#[test]
fn replay_wav_header() {
    replay("fuzz_wav_header", fuzzing::wav_header);
    for p in seeds("fuzz_wav_header") {
        let w = dram_data::wav::read_mono(&p).unwrap_or_else(|e| panic!("seed does not decode: {e}"));
        assert!(!w.samples.is_empty());
    }
}

#[test]
fn numpy_written_fixtures() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/npy");
    let want: Vec<f32> = (0..6).map(|v| v as f32 * 0.5).collect();
    for f in ["f4_v1.npy", "f4_v2.npy", "f4_v3.npy", "f8_v1.npy"] {
        let a = dram_data::npy::read(&dir.join(f)).unwrap();
        assert_eq!((a.rows, a.cols), (2, 3), "{f}");
        assert_eq!(a.data, want, "{f}");
    }
    let e = dram_data::npy::read(&dir.join("empty.npy")).unwrap();
    assert_eq!((e.rows, e.cols), (0, 25));
    for (f, why) in
        [("fortran.npy", "Fortran"), ("one_d.npy", "2-D"), ("big_endian.npy", "'>f4'"), ("int.npy", "'<i4'")]
    {
        let msg = dram_data::npy::read(&dir.join(f)).unwrap_err().to_string();
        assert!(msg.contains(why) && msg.contains(f), "{msg}");
    }
}
