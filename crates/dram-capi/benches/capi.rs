//! The cost of the C ABI over the Rust API, at the paper preset (MODEL.md:
//! DRAM, `a = 25`, `p = 48`; TCN `C = 64, K = 3, L = 6`; LSTM `H = 128`, 2 layers).
//!
//! - `capi_step/{rust,capi}/{tcn,lstm}`: one free-running frame of one
//!   avatar, through `Model::step` and through `dram_session_step` (handle
//!   and tag checks, length and overlap checks, the panic guard, the
//!   last-error reset, the output copy). The ratio is the ABI's overhead.
//! - `capi_step/{rust,capi}/tiny_tcn`: the same at the tiny preset (`C = 8,
//!   K = 2, L = 2`), where a step is short enough that the difference shows
//!   the ABI's absolute cost per call, free of the paper step's noise.
//! - `capi_step_batch/{rust,capi}/{tcn,lstm}`: 16 avatars, 16 `Model::step`
//!   calls against one `dram_session_step_batch` call (one batched
//!   matrix-matrix step, `Model::step_batch`; see `batch.rs`), so the ratio
//!   is what batching gains a C caller; `rust_batch` is the same batched
//!   step called from Rust (`capi / rust_batch`: the ABI's overhead there).
//!
//! Throughput is in avatar-frames (`Throughput::Elements`).
//!
//! Medians of benchmarks run one after the other are only comparable on a
//! quiet machine. So after the criterion groups, a paired measurement
//! alternates blocks of 32 Rust steps and 32 C-ABI steps of twin sessions
//! (ABBA order) and prints the median of the per-pair time ratios
//! `capi / rust`, which load drift affects on both sides alike; and the same
//! for blocks of 4 batched steps of 16 avatars (`dram_session_step_batch`
//! against `Model::step_batch`). A filter selects them as it does criterion's
//! benchmarks (`capi_overhead/paired/tcn`, `capi_overhead/paired_batch16/lstm`,
//! ...): `cargo bench --bench capi -- capi_step/` runs no paired one.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group};
use dram_capi::{
    DramModel, DramSession, DramStatus, dram_model_free, dram_model_load_from_memory, dram_session_free,
    dram_session_new, dram_session_step, dram_session_step_batch,
};
use dram_model::{BatchInputs, BatchStepper, ForecastState, Kind, Model, ModelConfig, Preset, Variant, kernels};
use std::hint::black_box;
use std::ptr::{null, null_mut};
use std::time::Duration;

const A: usize = 25;
const P: usize = 48;
const BATCH: usize = 16;

/// SplitMix64 values uniform in `[-1, 1)`.
fn values(n: usize, seed: u64) -> Vec<f32> {
    let mut s = seed;
    (0..n)
        .map(|_| {
            s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            (z >> 40) as f32 / (1u64 << 23) as f32 - 1.0
        })
        .collect()
}

fn model(variant: Variant, preset: Preset) -> Model {
    let joints = (0..P / 4).map(|j| format!("joint_{j}")).collect();
    let cfg = ModelConfig::new(Kind::Dram, variant, preset, A, joints, 90.0).expect("config");
    Model::init(cfg, 7).expect("model")
}

/// The same model behind a C handle (the benchmarks' Rust side then uses
/// the handle's own copy, so both sides read the same weights).
fn handle(m: &Model) -> *mut DramModel {
    let bytes = m.to_safetensors(&[]).expect("serialise");
    let mut h = null_mut();
    // Safety: `bytes` is valid for its length, `h` for one write.
    let st = unsafe { dram_model_load_from_memory(bytes.as_ptr(), bytes.len(), &mut h) };
    assert_eq!(st, DramStatus::Ok);
    h
}

fn session(h: *const DramModel) -> *mut DramSession {
    let mut s = null_mut();
    // Safety: a live model handle; `s` valid for one write.
    assert_eq!(unsafe { dram_session_new(h, &mut s) }, DramStatus::Ok);
    s
}

fn bench_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("capi_step");
    group.warm_up_time(Duration::from_secs(1));
    group.measurement_time(Duration::from_secs(3));
    group.throughput(Throughput::Elements(1));
    let k = kernels();
    let (aa, ha, hp) = (values(A, 1), values(A, 2), values(P, 3));
    for (name, variant, preset) in [
        ("tcn", Variant::Tcn, Preset::Paper),
        ("lstm", Variant::Lstm, Preset::Paper),
        ("tiny_tcn", Variant::Tcn, Preset::Tiny),
    ] {
        let h = handle(&model(variant, preset));
        // Safety: a live handle until it is freed at the end of this iteration.
        let m = unsafe { &*h }.model();
        let mut state = m.new_state();
        group.bench_function(BenchmarkId::new("rust", name), |b| {
            b.iter(|| {
                let out = m.step(k, &mut state, black_box(&aa), black_box(&ha), black_box(&hp)).expect("step");
                black_box(out.pose[0])
            })
        });
        let s = session(h);
        let mut out = vec![0.0f32; P];
        group.bench_function(BenchmarkId::new("capi", name), |b| {
            b.iter(|| {
                // Safety: live handles; every buffer valid for its length.
                let st = unsafe {
                    dram_session_step(
                        black_box(h),
                        s,
                        aa.as_ptr(),
                        A,
                        ha.as_ptr(),
                        A,
                        hp.as_ptr(),
                        P,
                        out.as_mut_ptr(),
                        P,
                    )
                };
                assert_eq!(st, DramStatus::Ok);
                black_box(out[0])
            })
        });
        // Safety: live handles, freed once.
        unsafe {
            assert_eq!(dram_session_free(s), DramStatus::Ok);
            assert_eq!(dram_model_free(h), DramStatus::Ok);
        }
    }
    group.finish();
}

/// One free-running `dram_session_step_batch` of `sessions` (live sessions
/// of the live handle `h`), the inputs `[n, a]`, `[n, a]`, `[n, p]`.
fn capi_batch(h: *mut DramModel, sessions: &[*mut DramSession], aa: &[f32], ha: &[f32], hp: &[f32], out: &mut [f32]) {
    // Safety: live handles (caller); every buffer valid for its length.
    let st = unsafe {
        dram_session_step_batch(
            black_box(h),
            sessions.as_ptr(),
            sessions.len(),
            aa.as_ptr(),
            aa.len(),
            null(),
            0,
            null(),
            0,
            ha.as_ptr(),
            ha.len(),
            hp.as_ptr(),
            hp.len(),
            out.as_mut_ptr(),
            out.len(),
        )
    };
    assert_eq!(st, DramStatus::Ok);
}

fn bench_batch(c: &mut Criterion) {
    let mut group = c.benchmark_group("capi_step_batch");
    group.warm_up_time(Duration::from_secs(1));
    group.measurement_time(Duration::from_secs(3));
    group.throughput(Throughput::Elements(BATCH as u64));
    let k = kernels();
    let (aa, ha, hp) = (values(BATCH * A, 4), values(BATCH * A, 5), values(BATCH * P, 6));
    for variant in [Variant::Tcn, Variant::Lstm] {
        let h = handle(&model(variant, Preset::Paper));
        // Safety: a live handle until it is freed at the end of this iteration.
        let m = unsafe { &*h }.model();
        let mut states: Vec<_> = (0..BATCH).map(|_| m.new_state()).collect();
        group.bench_function(BenchmarkId::new("rust", variant.name()), |b| {
            b.iter(|| {
                for (i, st) in states.iter_mut().enumerate() {
                    let (xa, xh, yh) = (&aa[i * A..(i + 1) * A], &ha[i * A..(i + 1) * A], &hp[i * P..(i + 1) * P]);
                    black_box(m.step(k, st, xa, xh, yh).expect("step").pose[0]);
                }
            })
        });
        let mut batch_states: Vec<_> = (0..BATCH).map(|_| m.new_state()).collect();
        let mut refs: Vec<&mut ForecastState> = batch_states.iter_mut().collect();
        let mut stepper = BatchStepper::new();
        let mut out = vec![0.0f32; BATCH * P];
        let inputs =
            BatchInputs { avatar_audio: &aa, human_audio: &ha, human_pose: &hp, avatar_pose: None, observed: None };
        group.bench_function(BenchmarkId::new("rust_batch", variant.name()), |b| {
            b.iter(|| {
                m.step_batch(k, &mut stepper, &mut refs, black_box(&inputs), &mut out, None).expect("batch");
                black_box(out[0])
            })
        });
        let sessions: Vec<*mut DramSession> = (0..BATCH).map(|_| session(h)).collect();
        group.bench_function(BenchmarkId::new("capi", variant.name()), |b| {
            b.iter(|| {
                capi_batch(h, &sessions, &aa, &ha, &hp, &mut out);
                black_box(out[0])
            })
        });
        // Safety: live handles, each freed once.
        unsafe {
            for s in sessions {
                assert_eq!(dram_session_free(s), DramStatus::Ok);
            }
            assert_eq!(dram_model_free(h), DramStatus::Ok);
        }
    }
    group.finish();
}

/// The median over `pairs` of `t(capi block) / t(rust block)`, the two run
/// in ABBA order.
fn median_ratio(pairs: usize, mut rust: impl FnMut(), mut capi: impl FnMut()) -> f64 {
    let time = |f: &mut dyn FnMut()| {
        let t = std::time::Instant::now();
        f();
        t.elapsed().as_secs_f64()
    };
    let mut ratios: Vec<f64> = (0..pairs)
        .map(|i| {
            if i % 2 == 0 {
                let r = time(&mut rust);
                time(&mut capi) / r
            } else {
                let c = time(&mut capi);
                c / time(&mut rust)
            }
        })
        .collect();
    ratios.sort_by(f64::total_cmp);
    ratios[pairs / 2]
}

/// The median over `pairs` of `t(32 C-ABI steps) / t(32 Rust steps)`.
fn paired_ratio(variant: Variant, preset: Preset, pairs: usize) -> f64 {
    const BLOCK: usize = 32;
    let k = kernels();
    let h = handle(&model(variant, preset));
    // Safety: a live handle until it is freed at the end.
    let m = unsafe { &*h }.model();
    let s = session(h);
    let mut state = m.new_state();
    let (aa, ha, hp) = (values(A, 1), values(A, 2), values(P, 3));
    let mut out = vec![0.0f32; P];
    let rust = || {
        for _ in 0..BLOCK {
            black_box(m.step(k, &mut state, &aa, &ha, &hp).expect("step").pose[0]);
        }
    };
    let capi = || {
        for _ in 0..BLOCK {
            // Safety: live handles; every buffer valid for its length.
            let st = unsafe {
                dram_session_step(black_box(h), s, aa.as_ptr(), A, ha.as_ptr(), A, hp.as_ptr(), P, out.as_mut_ptr(), P)
            };
            assert_eq!(st, DramStatus::Ok);
        }
    };
    let r = median_ratio(pairs, rust, capi);
    // Safety: live handles, freed once.
    unsafe {
        assert_eq!(dram_session_free(s), DramStatus::Ok);
        assert_eq!(dram_model_free(h), DramStatus::Ok);
    }
    r
}

/// The median over `pairs` of `t(4 C-ABI batched steps) / t(4 Rust batched
/// steps)` of `BATCH` avatars.
fn paired_batch_ratio(variant: Variant, pairs: usize) -> f64 {
    const BLOCK: usize = 4;
    let k = kernels();
    let h = handle(&model(variant, Preset::Paper));
    // Safety: a live handle until it is freed at the end.
    let m = unsafe { &*h }.model();
    let sessions: Vec<*mut DramSession> = (0..BATCH).map(|_| session(h)).collect();
    let mut states: Vec<_> = (0..BATCH).map(|_| m.new_state()).collect();
    let mut refs: Vec<&mut ForecastState> = states.iter_mut().collect();
    let mut stepper = BatchStepper::new();
    let (aa, ha, hp) = (values(BATCH * A, 4), values(BATCH * A, 5), values(BATCH * P, 6));
    let inputs =
        BatchInputs { avatar_audio: &aa, human_audio: &ha, human_pose: &hp, avatar_pose: None, observed: None };
    let (mut out_r, mut out_c) = (vec![0.0f32; BATCH * P], vec![0.0f32; BATCH * P]);
    let rust = || {
        for _ in 0..BLOCK {
            m.step_batch(k, &mut stepper, &mut refs, black_box(&inputs), &mut out_r, None).expect("batch");
        }
    };
    let capi = || {
        for _ in 0..BLOCK {
            capi_batch(h, &sessions, &aa, &ha, &hp, &mut out_c);
        }
    };
    let r = median_ratio(pairs, rust, capi);
    // Safety: live handles, each freed once.
    unsafe {
        for s in sessions {
            assert_eq!(dram_session_free(s), DramStatus::Ok);
        }
        assert_eq!(dram_model_free(h), DramStatus::Ok);
    }
    r
}

/// The benchmark filters on the command line: criterion's positional
/// arguments (the values of its options that take one are skipped).
fn filters() -> Vec<String> {
    const WITH_VALUE: [&str; 17] = [
        "--warm-up-time",
        "--measurement-time",
        "--sample-size",
        "--save-baseline",
        "--baseline",
        "--baseline-lenient",
        "--load-baseline",
        "--color",
        "--output-format",
        "--noise-threshold",
        "--confidence-level",
        "--significance-level",
        "--nresamples",
        "--plotting-backend",
        "--profile-time",
        "-s",
        "-b",
    ];
    let mut out = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        if WITH_VALUE.contains(&a.as_str()) || a == "-c" {
            args.next();
        } else if !a.starts_with('-') {
            out.push(a);
        }
    }
    out
}

fn paired() {
    let quick = std::env::args().any(|a| a == "--test");
    let pairs = if quick { 3 } else { 401 };
    // Like criterion's own benchmarks, a paired ratio runs only when no
    // filter is given or one is part of its name.
    let filters = filters();
    let wanted = |id: &str| filters.is_empty() || filters.iter().any(|f| id.contains(f.as_str()));
    for (name, variant, preset) in [
        ("tcn", Variant::Tcn, Preset::Paper),
        ("lstm", Variant::Lstm, Preset::Paper),
        ("tiny_tcn", Variant::Tcn, Preset::Tiny),
    ] {
        let id = format!("capi_overhead/paired/{name}");
        if wanted(&id) {
            let r = paired_ratio(variant, preset, pairs);
            println!("{id}: median capi/rust time ratio {r:.4} over {pairs} block pairs");
        }
    }
    for (name, variant) in [("tcn", Variant::Tcn), ("lstm", Variant::Lstm)] {
        let id = format!("capi_overhead/paired_batch{BATCH}/{name}");
        if wanted(&id) {
            let r = paired_batch_ratio(variant, pairs);
            println!("{id}: median capi/rust time ratio {r:.4} over {pairs} block pairs");
        }
    }
}

criterion_group!(benches, bench_step, bench_batch);

fn main() {
    benches();
    paired();
    Criterion::default().configure_from_args().final_summary();
}
