//! Fuzz target: the manifest reader (see `dram_data::fuzzing::manifest`).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Err(e) = dram_data::fuzzing::manifest(data) {
        panic!("invariant broken: {e}");
    }
});
