//! Fuzzes the WAV reader and, for what it accepts, the feature extractor:
//! any bytes must give a `Wav` or a named error, never a panic, and a `Wav`
//! must extract (or report a rate outside 8-192 kHz) without panicking,
//! with finite features.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // The first byte picks the channel, so channel selection is fuzzed too.
    let (channel, bytes) = match data.split_first() {
        Some((c, rest)) => ((*c % 4) as u16, rest),
        None => (0, data),
    };
    let Ok(wav) = dram_audio::parse_wav(bytes, channel) else {
        return;
    };
    assert!(wav.frames() * wav.channels() as usize * wav.format().bytes() <= bytes.len());
    // Keep each run short: extraction is linear in length.
    if wav.frames() > 48_000 {
        return;
    }
    if let Ok(f) = dram_audio::extract(&wav, 90.0) {
        assert!(f.data.iter().all(|v| v.is_finite()));
        assert_eq!(f.data.len(), f.frames * dram_audio::NUM_LLD);
    }
});
