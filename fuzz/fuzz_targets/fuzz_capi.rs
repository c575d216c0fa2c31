//! Fuzz target: the C ABI's load-from-memory and steps with arbitrary
//! lengths and values, see `dram_capi::fuzzing::load_and_step`.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Err(e) = dram_capi::fuzzing::load_and_step(data) {
        panic!("invariant broken: {e}");
    }
});
