//! Fuzz target: model files (safetensors + dram.config), see `dram_model::fuzzing::model_file`.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Err(e) = dram_model::fuzzing::model_file(data) {
        panic!("invariant broken: {e}");
    }
});
