//! Fuzz target: the npy reader (see `dram_data::fuzzing::npy`).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Err(e) = dram_data::fuzzing::npy(data) {
        panic!("invariant broken: {e}");
    }
});
