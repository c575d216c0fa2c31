//! Fuzz target: the bvh reader (see `dram_data::fuzzing::bvh`).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Err(e) = dram_data::fuzzing::bvh(data) {
        panic!("invariant broken: {e}");
    }
});
