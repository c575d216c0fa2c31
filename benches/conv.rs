//! Dilated causal convolution benchmarks at the paper preset's shapes:
//! 64 channels, K 3, every dilation 1..32; per streaming frame (dispatched and
//! the scalar reference tier, for the ratio) and over 256-frame sequences of
//! batch 32 (forward, backward).
//!
//! The first block of each network reads the network's input, not 64
//! channels (MODEL.md): 73 for `f_m` (avatar audio 25 + pose 48) and 121 for
//! `f_d` (human audio 25 + human pose 48 + `zm` 48). Its `conv1` (`in -> 64`,
//! K 3, dilation 1) is `first_in73` / `first_in121`, and its 1x1 downsample
//! of the residual (`in -> 64`) `downsample_in73` / `downsample_in121`, in
//! both groups. Throughput is in flops (2 per weight per frame; twice that
//! for backward).

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use dram_conv::{ConvDims, ConvGrads, ConvParams, ConvStream, ConvWorkspace, SeqDims, conv1d_backward, conv1d_forward};
use dram_kernels::{Kernels, Tier, kernels};
use std::hint::black_box;
use std::time::Duration;

fn data(n: usize, seed: u32) -> Vec<f32> {
    (0..n).map(|i| (((i as u32).wrapping_mul(2654435761).wrapping_add(seed) >> 8) as f32 / 16777216.0) - 0.5).collect()
}

const DILATIONS: [usize; 6] = [1, 2, 4, 8, 16, 32];

/// Input widths of the first block: `f_m` (a 25 + p 48) and `f_d` (a 25 +
/// p 48 + zm 48).
const FIRST_INPUTS: [usize; 2] = [73, 121];

/// The first block's convolutions that read the network's input of `din`
/// channels: its conv1 (K 3, dilation 1) and its 1x1 downsample, with their
/// benchmark names.
fn first_block(din: usize) -> [(String, ConvDims); 2] {
    [
        (format!("first_in{din}"), ConvDims::new(din, 64, 3, 1).unwrap()),
        (format!("downsample_in{din}"), ConvDims::pointwise(din, 64).unwrap()),
    ]
}

type Group<'a> = criterion::BenchmarkGroup<'a, criterion::measurement::WallTime>;

/// One streaming frame of `dims`, dispatched and on the scalar tier, as
/// benchmarks `name/<tier>`.
fn bench_step(g: &mut Group<'_>, name: &str, dims: ConvDims) {
    let scalar = Kernels::for_tier(Tier::Scalar).unwrap();
    let (w, b) = (data(dims.weight_len(), 1), data(dims.out_ch(), 2));
    let x = data(dims.in_ch(), 3);
    let mut y = vec![0.0f32; dims.out_ch()];
    g.throughput(Throughput::Elements((2 * dims.weight_len()) as u64));
    for k in [*kernels(), scalar] {
        let mut s = ConvStream::new(dims);
        g.bench_with_input(BenchmarkId::new(name, k.tier()), &k, |bch, k| {
            bch.iter(|| s.step(k, ConvParams { weight: &w, bias: &b }, black_box(&x), black_box(&mut y)).unwrap())
        });
    }
}

fn per_frame(c: &mut Criterion) {
    let mut g = c.benchmark_group("conv_step");
    for d in DILATIONS {
        bench_step(&mut g, &format!("c64_k3_d{d}"), ConvDims::new(64, 64, 3, d).unwrap());
    }
    for din in FIRST_INPUTS {
        for (name, dims) in first_block(din) {
            bench_step(&mut g, &format!("{name}_c64_k{}_d1", dims.kernel()), dims);
        }
    }
    g.finish();
}

/// Forward and backward of `dims` over 32 sequences of 256 frames, as
/// benchmarks `forward_b32_t256/<param>` and `backward_b32_t256/<param>`.
fn bench_seq(g: &mut Group<'_>, param: &str, dims: ConvDims) {
    let seq = SeqDims::new(32, 256);
    let k = kernels();
    let (din, dout) = (dims.in_ch(), dims.out_ch());
    let (w, b) = (data(dims.weight_len(), 1), data(dout, 2));
    let x = data(32 * 256 * din, 3);
    let dy = data(32 * 256 * dout, 4);
    let mut y = vec![0.0f32; 32 * 256 * dout];
    let mut ws = ConvWorkspace::new();
    let flops = 2 * 32 * 256 * dims.weight_len();
    g.throughput(Throughput::Elements(flops as u64));
    g.bench_function(BenchmarkId::new("forward_b32_t256", param), |bch| {
        bch.iter(|| {
            conv1d_forward(k, dims, seq, ConvParams { weight: &w, bias: &b }, black_box(&x), &mut y, &mut ws).unwrap()
        })
    });
    let (mut dw, mut db, mut dx) = (vec![0.0f32; w.len()], vec![0.0f32; dout], vec![0.0f32; x.len()]);
    g.throughput(Throughput::Elements((2 * flops) as u64));
    g.bench_function(BenchmarkId::new("backward_b32_t256", param), |bch| {
        bch.iter(|| {
            conv1d_backward(
                k,
                dims,
                seq,
                ConvParams { weight: &w, bias: &b },
                &x,
                black_box(&dy),
                ConvGrads { dweight: &mut dw, dbias: &mut db },
                Some(&mut dx),
                &mut ws,
            )
            .unwrap()
        })
    });
}

fn sequences(c: &mut Criterion) {
    let mut g = c.benchmark_group("conv_seq");
    g.sample_size(15).measurement_time(Duration::from_secs(3));
    for d in DILATIONS {
        bench_seq(&mut g, &format!("d{d}"), ConvDims::new(64, 64, 3, d).unwrap());
    }
    for din in FIRST_INPUTS {
        for (name, dims) in first_block(din) {
            bench_seq(&mut g, &name, dims);
        }
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(2));
    targets = per_frame, sequences
}
criterion_main!(benches);
