//! The per-frame path allocates nothing: a counting global allocator watches
//! `Model::step` and `Model::step_observed` for every kind, both variants and
//! every weight precision, at the paper preset's sizes, and `PoseClock`
//! drawing between model frames.

use dram_model::{Kind, Model, ModelConfig, Preset, Variant, WeightPrecision, kernels};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

// Only the measuring thread counts: the test harness's own threads (which
// print results) allocate whenever they like.
thread_local! {
    static COUNTING: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

fn counting(on: bool) {
    COUNTING.with(|c| c.set(on));
}

fn is_counting() -> bool {
    COUNTING.try_with(|c| c.get()).unwrap_or(false)
}

// Safety: delegates to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if is_counting() {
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
        if is_counting() {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        // Safety: forwarded unchanged to the system allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// The counter is global: the tests of this file take turns.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[test]
fn steps_allocate_nothing() {
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let joints: Vec<String> = (0..12).map(|i| format!("j{i}")).collect();
    let k = kernels();
    for variant in [Variant::Tcn, Variant::Lstm] {
        for kind in Kind::ALL {
            let cfg = ModelConfig::new(kind, variant, Preset::Paper, 25, joints.clone(), 90.0).unwrap();
            let mut m = Model::init(cfg, 1).unwrap();
            for precision in WeightPrecision::ALL {
                m.set_weight_precision(precision);
                let mut st = m.new_state();
                let (x, y, xh, yh) = (vec![0.1f32; 25], vec![0.2f32; 48], vec![0.3f32; 25], vec![0.4f32; 48]);
                // Warm up: the kernel tier is chosen, and the weights packed, at the first call.
                m.step(k, &mut st, &x, &xh, &yh).unwrap();
                ALLOCS.store(0, Ordering::SeqCst);
                counting(true);
                for _ in 0..300 {
                    m.step_observed(k, &mut st, &x, &y, &xh, &yh).unwrap();
                    let out = m.step(k, &mut st, &x, &xh, &yh).unwrap();
                    std::hint::black_box(out.pose[0]);
                }
                counting(false);
                let n = ALLOCS.load(Ordering::SeqCst);
                assert_eq!(n, 0, "{kind} {variant} {precision}: the per-frame path allocated");
            }
        }
    }
}

#[test]
fn batched_steps_allocate_nothing_after_warm_up() {
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    use dram_model::{BatchInputs, BatchStepper};
    let joints: Vec<String> = (0..12).map(|i| format!("j{i}")).collect();
    let k = kernels();
    for variant in [Variant::Tcn, Variant::Lstm] {
        for (kind, precision) in [
            (Kind::Dram, WeightPrecision::F32),
            (Kind::EarlyFusion, WeightPrecision::F32),
            (Kind::Dram, WeightPrecision::Int8),
        ] {
            let cfg = ModelConfig::new(kind, variant, Preset::Paper, 25, joints.clone(), 90.0).unwrap();
            let mut m = Model::init(cfg, 2).unwrap();
            m.set_weight_precision(precision);
            let n = 16;
            let mut states: Vec<_> = (0..n).map(|_| m.new_state()).collect();
            let mut stepper = BatchStepper::new();
            // The opt-in parallel stepper hands chunks to rayon's pool (whose
            // bookkeeping may allocate, and the caller waits for it); only the
            // single-threaded path is held to "allocates nothing".
            let mut parallel = BatchStepper::with_threads(2);
            let (xa, xh, yh) = (vec![0.1f32; n * 25], vec![0.2f32; n * 25], vec![0.3f32; n * 48]);
            let inputs =
                BatchInputs { avatar_audio: &xa, human_audio: &xh, human_pose: &yh, avatar_pose: None, observed: None };
            let mut out = vec![0.0f32; n * 48];
            let mut delta = vec![0.0f32; n * 48];
            let mut refs: Vec<&mut dram_model::ForecastState> = states.iter_mut().collect();
            for _ in 0..3 {
                m.step_batch(k, &mut stepper, &mut refs, &inputs, &mut out, Some(&mut delta)).unwrap();
                m.step_batch(k, &mut parallel, &mut refs, &inputs, &mut out, Some(&mut delta)).unwrap();
            }
            ALLOCS.store(0, Ordering::SeqCst);
            counting(true);
            for _ in 0..50 {
                m.step_batch(k, &mut stepper, &mut refs, &inputs, &mut out, Some(&mut delta)).unwrap();
            }
            counting(false);
            assert_eq!(
                ALLOCS.load(Ordering::SeqCst),
                0,
                "{kind} {variant} {precision}: the batched per-frame path allocated"
            );
        }
    }
}

#[test]
fn drawing_between_model_frames_allocates_nothing() {
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let joints: Vec<String> = (0..12).map(|i| format!("j{i}")).collect();
    let k = kernels();
    let cfg = ModelConfig::new(Kind::Dram, Variant::Tcn, Preset::Paper, 25, joints, 30.0).unwrap();
    let m = Model::init(cfg, 1).unwrap();
    let mut st = m.new_state();
    let mut clock = dram_model::PoseClock::new(48, 30.0).unwrap();
    let (x, xh, yh) = (vec![0.1f32; 25], vec![0.3f32; 25], vec![0.4f32; 48]);
    let mut drawn = vec![0.0f32; 48];
    m.step(k, &mut st, &x, &xh, &yh).unwrap();
    ALLOCS.store(0, Ordering::SeqCst);
    counting(true);
    for t in 0..300u64 {
        let out = m.step(k, &mut st, &x, &xh, &yh).unwrap();
        clock.push(out.pose).unwrap();
        // Three draws per model frame, as a 90 Hz host of a 30 fps model.
        for d in 0..3 {
            clock.pose_at(d as f32 / 3.0, &mut drawn).unwrap();
            clock.pose_at_time((t as f64 + d as f64 / 3.0) / 30.0, t + 1, &mut drawn).unwrap();
            std::hint::black_box(drawn[0]);
        }
    }
    counting(false);
    assert_eq!(ALLOCS.load(Ordering::SeqCst), 0, "the pose clock allocated");
}
