//! Whole-model benchmarks at the paper preset (MODEL.md: a 25, p 48; TCN C 64,
//! K 3, L 6; LSTM H 128, 2 layers), DRAM kind:
//!
//! - `stream_step`: one streaming step of one avatar (1 thread), both
//!   variants, with f32, f16 and int8 weights.
//! - `batch_step`: 256 avatars one frame, 1 and 2 threads, f32 and int8 weights;
//!   and 32 avatars with int8 weights on 1 thread (a small crowd, whose
//!   streaming state stays in cache: the per-avatar cost against 256 shows
//!   how much of the large batch is memory traffic).
//! - `int8_tier`: the int8 streaming step (1 avatar) and the 256-avatar
//!   batched step (2 threads) on every SIMD tier from AVX2 up that this CPU
//!   has, in one run, so that the tiers compare as ratios (AVX-512 VNNI's
//!   `vpdpbusd` against AVX2's three-instruction integer step).
//! - `draw`: a host drawing a 30 fps model at 90 Hz: the model step alone
//!   against the step plus its three `PoseClock` draws (the ratio is what
//!   drawing between model frames costs), and one draw alone (throughput in
//!   joints slerped).
//! - `train_step`: one training step (forward + backward + Adam) on a batch of
//!   32 windows of 256 frames, both variants, 1 and 2 threads; throughput in
//!   frames (8192 per step).

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use dram_kernels::{Kernels, Tier};
use dram_model::{
    BatchInputs, BatchStepper, Kind, Model, ModelConfig, Preset, SessionStreams, Variant, WeightPrecision, kernels,
};
use dram_train::{TrainConfig, TrainSession, train};
use std::hint::black_box;
use std::time::Duration;

fn paper(kind: Kind, variant: Variant) -> Model {
    let joints: Vec<String> = (0..12).map(|i| format!("j{i}")).collect();
    Model::init(ModelConfig::new(kind, variant, Preset::Paper, 25, joints, 90.0).unwrap(), 1).unwrap()
}

type Group<'a> = criterion::BenchmarkGroup<'a, criterion::measurement::WallTime>;

/// One streaming step of one avatar of `m` on `k`, as benchmark `id`.
fn bench_step(g: &mut Group<'_>, k: &Kernels, m: &Model, id: BenchmarkId) {
    let mut st = m.new_state();
    let (x, xh, yh) = (vec![0.1f32; 25], vec![0.2f32; 25], vec![0.3f32; 48]);
    g.throughput(Throughput::Elements(m.flops_per_frame() as u64));
    g.bench_function(id, |b| {
        b.iter(|| {
            let out = m.step(k, &mut st, black_box(&x), black_box(&xh), black_box(&yh)).unwrap();
            black_box(out.pose[0]);
        })
    });
}

/// One frame of `n` avatars of `m` on `k` and `threads` threads, as benchmark `id`.
fn bench_batch(g: &mut Group<'_>, k: &Kernels, m: &Model, n: usize, threads: usize, id: BenchmarkId) {
    let (xa, xh, yh) = (vec![0.1f32; n * 25], vec![0.2f32; n * 25], vec![0.3f32; n * 48]);
    let inputs =
        BatchInputs { avatar_audio: &xa, human_audio: &xh, human_pose: &yh, avatar_pose: None, observed: None };
    let mut out = vec![0.0f32; n * 48];
    let mut states: Vec<_> = (0..n).map(|_| m.new_state()).collect();
    let mut refs: Vec<&mut dram_model::ForecastState> = states.iter_mut().collect();
    let mut stepper = BatchStepper::with_threads(threads);
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function(id, |b| b.iter(|| m.step_batch(k, &mut stepper, &mut refs, &inputs, &mut out, None).unwrap()));
}

fn stream_step(c: &mut Criterion) {
    let mut g = c.benchmark_group("stream_step");
    for variant in [Variant::Tcn, Variant::Lstm] {
        for precision in WeightPrecision::ALL {
            let mut m = paper(Kind::Dram, variant);
            m.set_weight_precision(precision);
            let name = match precision {
                WeightPrecision::F32 => format!("dram_{}", variant.name()),
                p => format!("dram_{}_{p}", variant.name()),
            };
            bench_step(&mut g, kernels(), &m, BenchmarkId::new(name, "1avatar"));
        }
    }
    g.finish();
}

fn draw(c: &mut Criterion) {
    let mut g = c.benchmark_group("draw");
    let k = kernels();
    let m = paper(Kind::Dram, Variant::Tcn);
    let (x, xh, yh) = (vec![0.1f32; 25], vec![0.2f32; 25], vec![0.3f32; 48]);
    let mut st = m.new_state();
    let mut clock = dram_model::PoseClock::new(48, 30.0).unwrap();
    let mut drawn = vec![0.0f32; 48];
    g.throughput(Throughput::Elements(1));
    g.bench_function(BenchmarkId::new("dram_tcn", "step"), |b| {
        b.iter(|| black_box(m.step(k, &mut st, black_box(&x), &xh, &yh).unwrap().pose[0]))
    });
    g.bench_function(BenchmarkId::new("dram_tcn", "step_and_3_draws"), |b| {
        b.iter(|| {
            let out = m.step(k, &mut st, black_box(&x), &xh, &yh).unwrap();
            clock.push(out.pose).unwrap();
            for d in 0..3 {
                clock.pose_at(d as f32 / 3.0, &mut drawn).unwrap();
                black_box(drawn[0]);
            }
        })
    });
    g.throughput(Throughput::Elements(12));
    g.bench_function(BenchmarkId::new("pose_at", "12joints"), |b| {
        b.iter(|| {
            clock.pose_at(black_box(0.37), &mut drawn).unwrap();
            black_box(drawn[0]);
        })
    });
    g.finish();
}

fn batch_step(c: &mut Criterion) {
    let mut g = c.benchmark_group("batch_step");
    for variant in [Variant::Tcn, Variant::Lstm] {
        for precision in [WeightPrecision::F32, WeightPrecision::Int8] {
            let mut m = paper(Kind::Dram, variant);
            m.set_weight_precision(precision);
            let name = match precision {
                WeightPrecision::F32 => format!("dram_{}_256avatars", variant.name()),
                p => format!("dram_{}_{p}_256avatars", variant.name()),
            };
            for threads in [1usize, 2] {
                bench_batch(&mut g, kernels(), &m, 256, threads, BenchmarkId::new(&name, format!("{threads}threads")));
            }
        }
    }
    // A small crowd at int8: 32 avatars' rings (4 MB for the TCN) stay in cache.
    for variant in [Variant::Tcn, Variant::Lstm] {
        let mut m = paper(Kind::Dram, variant);
        m.set_weight_precision(WeightPrecision::Int8);
        let id = BenchmarkId::new(format!("dram_{}_int8_32avatars", variant.name()), "1threads");
        bench_batch(&mut g, kernels(), &m, 32, 1, id);
    }
    g.finish();
}

fn int8_tier(c: &mut Criterion) {
    let mut g = c.benchmark_group("int8_tier");
    for k in Kernels::all_supported().into_iter().filter(|k| k.tier() >= Tier::Avx2) {
        for variant in [Variant::Tcn, Variant::Lstm] {
            let mut m = paper(Kind::Dram, variant);
            m.set_weight_precision(WeightPrecision::Int8);
            let id = BenchmarkId::new(format!("dram_{}_int8_1avatar", variant.name()), k.tier());
            bench_step(&mut g, &k, &m, id);
            let id = BenchmarkId::new(format!("dram_{}_int8_256avatars_2threads", variant.name()), k.tier());
            bench_batch(&mut g, &k, &m, 256, 2, id);
        }
    }
    g.finish();
}

/// A synthetic session of `frames` frames (smooth signals; content is irrelevant to speed).
fn session(frames: usize) -> (Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>) {
    let f = |d: usize, s: f32| (0..frames * d).map(|i| ((i as f32) * 0.001 * s).sin()).collect::<Vec<f32>>();
    (f(25, 1.0), f(48, 1.3), f(25, 0.7), f(48, 0.9))
}

fn train_step(c: &mut Criterion) {
    let mut g = c.benchmark_group("train_step");
    g.sample_size(10).measurement_time(Duration::from_secs(20)).warm_up_time(Duration::from_secs(2));
    let (x, y, xh, yh) = session(4000);
    let streams = SessionStreams { frames: 4000, avatar_audio: &x, avatar_pose: &y, human_audio: &xh, human_pose: &yh };
    let tr = [TrainSession { name: "t", fps: 90.0, streams: streams.into(), emphasis: &[] }];
    let (vx, vy, vxh, vyh) = session(300);
    let vs = SessionStreams { frames: 300, avatar_audio: &vx, avatar_pose: &vy, human_audio: &vxh, human_pose: &vyh };
    let va = [TrainSession { name: "v", fps: 90.0, streams: vs.into(), emphasis: &[] }];
    for variant in [Variant::Tcn, Variant::Lstm] {
        for threads in [1usize, 2] {
            let mut m = paper(Kind::Dram, variant);
            // One epoch of 4 steps per iteration; the validation pass over 300
            // frames adds < 1% of the work.
            let cfg = TrainConfig { epochs: 1, steps_per_epoch: 4, threads, ..TrainConfig::default() };
            g.throughput(Throughput::Elements(4 * 32 * 256));
            g.bench_function(
                BenchmarkId::new(format!("dram_{}_b32_t256", variant.name()), format!("{threads}threads")),
                |b| b.iter(|| train(&mut m, &tr, &va, &cfg, false, &mut dram_train::Quiet).unwrap()),
            );
        }
    }
    // What dropout of the blocks' activations costs a TCN step (the ratio to
    // the 2-thread TCN step above).
    let mut m = paper(Kind::Dram, Variant::Tcn);
    let cfg = TrainConfig { epochs: 1, steps_per_epoch: 4, threads: 2, dropout: 0.1, ..TrainConfig::default() };
    g.throughput(Throughput::Elements(4 * 32 * 256));
    g.bench_function(BenchmarkId::new("dram_tcn_b32_t256_dropout0.1", "2threads"), |b| {
        b.iter(|| train(&mut m, &tr, &va, &cfg, false, &mut dram_train::Quiet).unwrap())
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(3));
    targets = stream_step, batch_step, int8_tier, draw, train_step
}
criterion_main!(benches);
