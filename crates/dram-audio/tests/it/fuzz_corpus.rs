//! Replays the `fuzz_wav` seed corpus (`fuzz/corpus/fuzz_wav/`) through the
//! same checks as the fuzz target, so CI covers it without a fuzzer.

use dram_audio::{NUM_LLD, extract, parse_wav};

/// The body of `fuzz/fuzz_targets/fuzz_wav.rs`; returns whether the bytes
/// parsed.
fn check(data: &[u8]) -> bool {
    let (channel, bytes) = match data.split_first() {
        Some((c, rest)) => ((*c % 4) as u16, rest),
        None => (0, data),
    };
    let Ok(wav) = parse_wav(bytes, channel) else {
        return false;
    };
    assert!(wav.frames() * wav.channels() as usize * wav.format().bytes() <= bytes.len());
    if wav.frames() <= 48_000
        && let Ok(f) = extract(&wav, 90.0)
    {
        assert!(f.data.iter().all(|v| v.is_finite()));
        assert_eq!(f.data.len(), f.frames * NUM_LLD);
    }
    true
}

#[test]
fn fuzz_wav_corpus_replays_cleanly() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fuzz/corpus/fuzz_wav");
    let mut entries: Vec<_> =
        std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{dir}: {e}")).map(|e| e.unwrap().path()).collect();
    entries.sort();
    assert!(entries.len() >= 10, "{} corpus files", entries.len());
    let mut parsed = 0;
    for p in &entries {
        let bytes = std::fs::read(p).unwrap();
        if check(&bytes) {
            parsed += 1;
        }
    }
    // The valid seeds (every supported encoding) parse; the broken ones
    // (A-law, truncated) do not.
    assert!(parsed >= 8, "{parsed} of {} parsed", entries.len());
    assert!(parsed < entries.len());
}
