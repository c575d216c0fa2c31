//! Fuzz target: the csv reader (see `dram_data::fuzzing::csv`).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Err(e) = dram_data::fuzzing::csv(data) {
        panic!("invariant broken: {e}");
    }
});
