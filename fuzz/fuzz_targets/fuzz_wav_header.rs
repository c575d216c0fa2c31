//! Fuzz target: the wav_header reader (see `dram_data::fuzzing::wav_header`).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Err(e) = dram_data::fuzzing::wav_header(data) {
        panic!("invariant broken: {e}");
    }
});
