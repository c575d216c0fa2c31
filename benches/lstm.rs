//! LSTM benchmarks at the shapes the paper preset runs (MODEL.md: `H = 128`,
//! 2 layers; input 73 = `[x; y]` of the monadic network, `a + p = 25 + 48`,
//! and 121 = `[xh; yh; zm]` of the dyadic network, `25 + 48 + 48`).
//!
//! - `lstm_step/{dispatched,scalar}/in{73,121}`: one streaming frame of one
//!   sequence through both layers, on the dispatched tier and on the scalar
//!   reference tier (their ratio is the SIMD speed-up of the per-frame path).
//! - `lstm_seq/forward/in*` and `lstm_seq/forward_backward/in*`: a batch of
//!   32 sequences of 256 frames (the training shape), forward, and forward
//!   plus BPTT with every parameter gradient and `dx`.
//!
//! Throughput is in FLOPs (`Throughput::Elements`): `2 * 4H * (d_in + H)`
//! per layer and frame for the forward's matrix products, three times that
//! for forward + backward (`dW_ih`, `dW_hh`, `dx` and the recurrent `dh`
//! double it); pointwise work is not counted.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use dram_kernels::{Kernels, Tier, kernels};
use dram_lstm::{InitState, InputGrads, LstmStack, LstmState, OutputGrads, SeqDims, StackDims, step};
use std::hint::black_box;
use std::time::Duration;

const HIDDEN: usize = 128;
const LAYERS: usize = 2;
const INPUTS: [usize; 2] = [73, 121];
const BATCH: usize = 32;
const TIME: usize = 256;

/// SplitMix64 values uniform in `[-scale, scale)`.
fn values(n: usize, seed: u64, scale: f32) -> Vec<f32> {
    let mut s = seed;
    (0..n)
        .map(|_| {
            s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            ((z >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0) * scale
        })
        .collect()
}

fn dims(input: usize) -> StackDims {
    StackDims::new(input, HIDDEN, LAYERS).expect("paper dims")
}

fn bench_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("lstm_step");
    group.warm_up_time(Duration::from_millis(500));
    group.measurement_time(Duration::from_secs(3));
    let scalar = Kernels::for_tier(Tier::Scalar).expect("scalar tier");
    for input in INPUTS {
        let d = dims(input);
        let p = values(d.param_len(), 1, 1.0 / (HIDDEN as f32).sqrt());
        let x = values(input, 2, 1.0);
        group.throughput(Throughput::Elements(d.flops_per_frame()));
        for (name, k) in [("dispatched", *kernels()), ("scalar", scalar)] {
            let mut state = LstmState::new(d);
            let mut out = vec![0.0f32; HIDDEN];
            group.bench_function(BenchmarkId::new(name, format!("in{input}")), |b| {
                b.iter(|| {
                    step(&k, &mut out, black_box(&x), &mut state, &p).expect("step");
                    black_box(&out);
                })
            });
        }
    }
    group.finish();
}

fn bench_sequences(c: &mut Criterion) {
    let mut group = c.benchmark_group("lstm_seq");
    group.sample_size(10);
    group.warm_up_time(Duration::from_secs(1));
    group.measurement_time(Duration::from_secs(6));
    let k = *kernels();
    let seq = SeqDims::new(BATCH, TIME);
    for input in INPUTS {
        let d = dims(input);
        let p = values(d.param_len(), 3, 1.0 / (HIDDEN as f32).sqrt());
        let x = values(BATCH * TIME * input, 4, 1.0);
        let dout = values(BATCH * TIME * HIDDEN, 5, 1.0);
        let frames = (BATCH * TIME) as u64;
        let mut stack = LstmStack::new(d);
        group.throughput(Throughput::Elements(d.flops_per_frame() * frames));
        group.bench_function(BenchmarkId::new("forward", format!("in{input}")), |b| {
            b.iter(|| {
                let out = stack.forward(&k, black_box(&x), InitState::zero(), &p, seq).expect("forward");
                black_box(out.len());
            })
        });
        let mut g = vec![0.0f32; d.param_len()];
        let mut dx = vec![0.0f32; x.len()];
        group.throughput(Throughput::Elements(3 * d.flops_per_frame() * frames));
        group.bench_function(BenchmarkId::new("forward_backward", format!("in{input}")), |b| {
            b.iter(|| {
                stack.forward(&k, black_box(&x), InitState::zero(), &p, seq).expect("forward");
                let di = InputGrads { dx: Some(&mut dx), dh0: None, dc0: None };
                stack.backward(&k, &mut g, di, OutputGrads::new(&dout), &x, &p).expect("backward");
                black_box(&g);
            })
        });
    }
    group.finish();
}

fn tier_note(_c: &mut Criterion) {
    eprintln!("dram-lstm benches: dispatched tier = {}", kernels().tier());
}

criterion_group!(benches, tier_note, bench_step, bench_sequences);
criterion_main!(benches);
