//! Dilated causal convolution benchmarks at the paper preset's shapes:
//! 64 channels, K 3, every dilation 1..32; per streaming frame (dispatched and
//! the scalar reference tier, for the ratio) and over 256-frame sequences of
//! batch 32 (forward, backward).

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use dram_conv::{ConvDims, ConvGrads, ConvParams, ConvStream, ConvWorkspace, SeqDims, conv1d_backward, conv1d_forward};
use dram_kernels::{Kernels, Tier, kernels};
use std::hint::black_box;
use std::time::Duration;

fn data(n: usize, seed: u32) -> Vec<f32> {
    (0..n).map(|i| (((i as u32).wrapping_mul(2654435761).wrapping_add(seed) >> 8) as f32 / 16777216.0) - 0.5).collect()
}

const DILATIONS: [usize; 6] = [1, 2, 4, 8, 16, 32];

fn per_frame(c: &mut Criterion) {
    let mut g = c.benchmark_group("conv_step");
    let scalar = Kernels::for_tier(Tier::Scalar).unwrap();
    for d in DILATIONS {
        let dims = ConvDims::new(64, 64, 3, d).unwrap();
        let (w, b) = (data(dims.weight_len(), 1), data(64, 2));
        let x = data(64, 3);
        let mut y = vec![0.0f32; 64];
        g.throughput(Throughput::Elements((2 * dims.weight_len()) as u64));
        for k in [*kernels(), scalar] {
            let mut s = ConvStream::new(dims);
            g.bench_with_input(BenchmarkId::new(format!("c64_k3_d{d}"), k.tier()), &k, |bch, k| {
                bch.iter(|| s.step(k, ConvParams { weight: &w, bias: &b }, black_box(&x), black_box(&mut y)).unwrap())
            });
        }
    }
    g.finish();
}

fn sequences(c: &mut Criterion) {
    let mut g = c.benchmark_group("conv_seq");
    g.sample_size(15).measurement_time(Duration::from_secs(3));
    let seq = SeqDims::new(32, 256);
    let k = kernels();
    for d in DILATIONS {
        let dims = ConvDims::new(64, 64, 3, d).unwrap();
        let (w, b) = (data(dims.weight_len(), 1), data(64, 2));
        let x = data(32 * 256 * 64, 3);
        let dy = data(32 * 256 * 64, 4);
        let mut y = vec![0.0f32; x.len()];
        let mut ws = ConvWorkspace::new();
        let flops = 2 * 32 * 256 * dims.weight_len();
        g.throughput(Throughput::Elements(flops as u64));
        g.bench_function(BenchmarkId::new("forward_b32_t256", format!("d{d}")), |bch| {
            bch.iter(|| {
                conv1d_forward(k, dims, seq, ConvParams { weight: &w, bias: &b }, black_box(&x), &mut y, &mut ws)
                    .unwrap()
            })
        });
        let (mut dw, mut db, mut dx) = (vec![0.0f32; w.len()], vec![0.0f32; 64], vec![0.0f32; x.len()]);
        g.throughput(Throughput::Elements((2 * flops) as u64));
        g.bench_function(BenchmarkId::new("backward_b32_t256", format!("d{d}")), |bch| {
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
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(2));
    targets = per_frame, sequences
}
criterion_main!(benches);
