//! The first step of a process allocates nothing and waits for nothing: the
//! process-wide choice of SIMD kernels (which reads `DRAM_SIMD` and, when it
//! is set, keeps a copy of it; a second thread stepping meanwhile would wait
//! for it) is made when a model is loaded, not in a per-frame call. One test
//! in its own binary, so that nothing has chosen the kernels before it.

use dram_capi::{
    DramStatus, dram_model_free, dram_model_load_from_memory, dram_session_free, dram_session_new, dram_session_step,
};
use dram_model::{Kind, Model, ModelConfig, Preset, Variant};
use dram_testing::alloc::{Counting, allocations_in};
use std::ptr::null_mut;

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn the_first_step_of_the_process_allocates_nothing() {
    // A host forcing a tier (a supported one: this test is about when the
    // choice is made, not which). The only test of this binary: no other
    // thread reads the environment.
    // Safety: no other thread runs yet.
    unsafe { std::env::set_var("DRAM_SIMD", "portable") };
    let joints = (0..12).map(|j| format!("j{j}")).collect();
    let cfg = ModelConfig::new(Kind::Dram, Variant::Tcn, Preset::Paper, 25, joints, 90.0).unwrap();
    let bytes = Model::init(cfg, 5).unwrap().to_safetensors(&[]).unwrap();
    let (mut h, mut s) = (null_mut(), null_mut());
    let (aa, ha, hp, mut out) = ([0.1f32; 25], [0.2f32; 25], [0.3f32; 48], [0.0f32; 48]);
    // Safety: `bytes` is valid for its length; live handles; every buffer
    // is valid for the length passed.
    unsafe {
        assert_eq!(dram_model_load_from_memory(bytes.as_ptr(), bytes.len(), &mut h), DramStatus::Ok);
        assert_eq!(dram_session_new(h, &mut s), DramStatus::Ok);
        let mut st = DramStatus::Ok;
        let n = allocations_in(|| {
            st = dram_session_step(h, s, aa.as_ptr(), 25, ha.as_ptr(), 25, hp.as_ptr(), 48, out.as_mut_ptr(), 48);
        });
        assert_eq!(st, DramStatus::Ok);
        assert_eq!(n, 0, "the first step of the process allocated");
        assert_eq!(dram_model::kernels().tier().name(), "portable");
        assert_eq!(dram_session_free(s), DramStatus::Ok);
        assert_eq!(dram_model_free(h), DramStatus::Ok);
    }
}
