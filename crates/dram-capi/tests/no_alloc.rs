//! The C ABI's per-frame calls allocate nothing: a counting global allocator
//! watches `dram_session_step`, `dram_session_step_observed`,
//! `dram_session_step_batch` (with a mixed observed mask) and
//! `dram_session_delta` (and `dram_pose_interpolate`) at the paper preset, TCN and LSTM. (A failed call
//! may allocate: its message is formatted into the last error.)

use dram_capi::{
    DramModel, DramSession, DramStatus, dram_model_free, dram_model_load_from_memory, dram_pose_interpolate,
    dram_session_delta, dram_session_free, dram_session_new, dram_session_step, dram_session_step_batch,
    dram_session_step_observed,
};
use dram_model::{Kind, Model, ModelConfig, Preset, Variant};
use std::alloc::{GlobalAlloc, Layout, System};
use std::ptr::null_mut;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

struct Counting;

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

// Safety: delegates to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        // Safety: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // Safety: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        // Safety: forwarded unchanged to the system allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

const A: usize = 25;
const P: usize = 48;
const N: usize = 6;

fn handle(variant: Variant) -> *mut DramModel {
    let joints = (0..P / 4).map(|j| format!("j{j}")).collect();
    let cfg = ModelConfig::new(Kind::Dram, variant, Preset::Paper, A, joints, 90.0).unwrap();
    let bytes = Model::init(cfg, 3).unwrap().to_safetensors(&[]).unwrap();
    let mut h = null_mut();
    // Safety: `bytes` is valid for its length; `h` for one write.
    assert_eq!(unsafe { dram_model_load_from_memory(bytes.as_ptr(), bytes.len(), &mut h) }, DramStatus::Ok);
    h
}

/// One frame: a single step, an observed step, a batch with a mixed mask,
/// a residual-vector read and an interpolation. Every call must succeed.
fn frame(h: *const DramModel, one: *mut DramSession, many: &[*mut DramSession], x: &[Vec<f32>; 4], out: &mut [f32]) {
    let [aa, ap, ha, hp] = x;
    let observed: [u8; N] = [1, 0, 0, 1, 0, 1];
    // Safety: live handles (`many` holds distinct sessions of `h`); every
    // buffer is valid for the length passed, and outputs overlap no input.
    unsafe {
        let st = dram_session_step(h, one, aa.as_ptr(), A, ha.as_ptr(), A, hp.as_ptr(), P, out.as_mut_ptr(), P);
        assert_eq!(st, DramStatus::Ok);
        let st = dram_session_step_observed(
            h,
            one,
            aa.as_ptr(),
            A,
            ap.as_ptr(),
            P,
            ha.as_ptr(),
            A,
            hp.as_ptr(),
            P,
            out.as_mut_ptr(),
            P,
        );
        assert_eq!(st, DramStatus::Ok);
        let st = dram_session_step_batch(
            h,
            many.as_ptr(),
            N,
            aa.as_ptr(),
            N * A,
            ap.as_ptr(),
            N * P,
            observed.as_ptr(),
            N,
            ha.as_ptr(),
            N * A,
            hp.as_ptr(),
            N * P,
            out.as_mut_ptr(),
            N * P,
        );
        assert_eq!(st, DramStatus::Ok);
        assert_eq!(dram_session_delta(h, many[2], out.as_mut_ptr(), P), DramStatus::Ok);
        // Drawing between the last two forecasts (rows 0 and 1 of the batch).
        let (rows, rest) = out.split_at_mut(2 * P);
        let st = dram_pose_interpolate(h, rows.as_ptr(), P, rows[P..].as_ptr(), P, 0.4, rest.as_mut_ptr(), P);
        assert_eq!(st, DramStatus::Ok);
    }
}

#[test]
fn per_frame_calls_allocate_nothing() {
    for variant in [Variant::Tcn, Variant::Lstm] {
        let h = handle(variant);
        let mut one = null_mut();
        // Safety: a live model handle; `one` valid for one write.
        assert_eq!(unsafe { dram_session_new(h, &mut one) }, DramStatus::Ok);
        let many: Vec<*mut DramSession> = (0..N)
            .map(|_| {
                let mut s = null_mut();
                // Safety: as above.
                assert_eq!(unsafe { dram_session_new(h, &mut s) }, DramStatus::Ok);
                s
            })
            .collect();
        let x = [vec![0.1f32; N * A], vec![0.2f32; N * P], vec![0.3f32; N * A], vec![0.4f32; N * P]];
        let mut out = vec![0.0f32; N * P];
        // Warm up: the kernel tier is chosen, the thread's last-error storage created.
        frame(h, one, &many, &x, &mut out);
        ALLOCS.store(0, Ordering::SeqCst);
        COUNTING.store(true, Ordering::SeqCst);
        for _ in 0..100 {
            frame(h, one, &many, &x, &mut out);
        }
        COUNTING.store(false, Ordering::SeqCst);
        assert_eq!(ALLOCS.load(Ordering::SeqCst), 0, "{variant}: the per-frame calls allocated");
        assert!(out.iter().all(|v| v.is_finite()));
        // Safety: live handles, each freed once.
        unsafe {
            for s in many.into_iter().chain([one]) {
                assert_eq!(dram_session_free(s), DramStatus::Ok);
            }
            assert_eq!(dram_model_free(h), DramStatus::Ok);
        }
    }
}
