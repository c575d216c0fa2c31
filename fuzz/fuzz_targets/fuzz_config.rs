//! Fuzz target: the `dram.config` JSON object, see `dram_model::fuzzing::config_json`.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Err(e) = dram_model::fuzzing::config_json(data) {
        panic!("invariant broken: {e}");
    }
});
