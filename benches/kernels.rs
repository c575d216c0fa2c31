//! Kernel benchmarks at the shapes the paper preset runs, on every tier the
//! host supports (the scalar tier is the naive reference, for the ratio).
//!
//! - gemv 512x73, 512x121 and 512x128: the LSTM gate products of a
//!   `dram_lstm::step` (4H = 512 rows; `W_ih` of the first layer of the
//!   monadic network, input `a + p = 73`, and of the dyadic network,
//!   `a + p + p = 121`; `W_hh` and the second layer's `W_ih`, H = 128).
//! - gemv 64x192: one TCN conv tap set per frame (64 channels, K 3).
//! - gemv_t 192x64, 73x512, 121x512, 128x512 in f32, f16 and int8: the
//!   products the model's per-frame path runs (transposed weights), and at
//!   int8 the LSTM layers' one product over `[input; h]` (73+128, 121+128,
//!   128+128 inputs).
//! - batch_product 128x192x64: one TCN conv of a batched step (f32 GEMM, int8 rows).
//! - sgemm 8192x192x64: one TCN conv over a batch of 32 x 256 frames.
//! - tanh / sigmoid / lstm cell over 512 elements.
//! - quantize_frame 64: one TCN frame entering an int8 history (its range,
//!   scale and bytes), 24 of them per DRAM-TCN frame.
//! - ceiling: the int8 bodies' integer step on registers only (the compute
//!   ceiling of the int8 products on this host, in multiply-adds per
//!   second), and an f32 dot over 256 KiB that lives in L2 (its read rate,
//!   in bytes per second): what a product's rate is a fraction of.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use dram_kernels::{GemvDims, Kernels, MatMut, MatRef, Tier};
use std::hint::black_box;
use std::time::Duration;

fn data(n: usize, seed: u32) -> Vec<f32> {
    (0..n).map(|i| (((i as u32).wrapping_mul(2654435761).wrapping_add(seed) >> 8) as f32 / 16777216.0) - 0.5).collect()
}

fn gemv(c: &mut Criterion) {
    let mut g = c.benchmark_group("gemv");
    for (rows, cols) in [(512usize, 73usize), (512, 121), (512, 128), (64, 192)] {
        let a = data(rows * cols, 1);
        let a16 = dram_kernels::half::to_f16(&a);
        let x = data(cols, 2);
        let mut y = vec![0.0f32; rows];
        g.throughput(Throughput::Elements((2 * rows * cols) as u64));
        for k in Kernels::all_supported() {
            g.bench_with_input(BenchmarkId::new(format!("{rows}x{cols}"), k.tier()), &k, |b, k| {
                b.iter(|| {
                    k.gemv(0.0, black_box(&mut y), black_box(&a), black_box(&x), GemvDims::new(rows, cols)).unwrap()
                })
            });
            if k.tier() != Tier::Scalar {
                g.bench_with_input(BenchmarkId::new(format!("{rows}x{cols}_f16"), k.tier()), &k, |b, k| {
                    b.iter(|| {
                        k.gemv_f16(0.0, black_box(&mut y), black_box(&a16), black_box(&x), GemvDims::new(rows, cols))
                            .unwrap()
                    })
                });
            }
        }
    }
    g.finish();
}

/// The per-frame products with a transposed weight (`gemv_t`), in f32, f16
/// and int8: one TCN tap set (192 inputs, 64 outputs) and the LSTM gate
/// products (73, 121 and 128 inputs, 512 outputs); the TCN's fused and
/// frames forms of its 3 taps; the LSTM's int8 product over `[input; h]`.
fn gemv_t(c: &mut Criterion) {
    let mut g = c.benchmark_group("gemv_t");
    for (k, m) in [(192usize, 64usize), (73, 512), (121, 512), (128, 512)] {
        let d = dram_kernels::GemvTDims { k, m };
        let bt = data(k * m, 6);
        let bt16 = dram_kernels::half::to_f16(&bt);
        let bt8 = dram_kernels::int8::I8Matrix::quantize(&bt, d).unwrap();
        let x = data(k, 7);
        let mut y = vec![0.0f32; m];
        g.throughput(Throughput::Elements((2 * k * m) as u64));
        for kern in Kernels::all_supported() {
            let t = kern.tier();
            g.bench_with_input(BenchmarkId::new(format!("{k}x{m}_f32"), t), &kern, |b, kern| {
                b.iter(|| kern.gemv_t(0.0, black_box(&mut y), black_box(&bt), black_box(&x), d).unwrap())
            });
            g.bench_with_input(BenchmarkId::new(format!("{k}x{m}_f16"), t), &kern, |b, kern| {
                b.iter(|| kern.gemv_t_f16(0.0, black_box(&mut y), black_box(&bt16), black_box(&x), d).unwrap())
            });
            g.bench_with_input(BenchmarkId::new(format!("{k}x{m}_i8"), t), &kern, |b, kern| {
                b.iter(|| kern.gemv_t_i8(0.0, black_box(&mut y), black_box(&bt8), black_box(&x)).unwrap())
            });
            if k != 192 {
                continue; // the 3-tap forms are the TCN's
            }
            // The fused convolution step: the input in 3 taps, bias and ReLU in the product.
            let parts = [&x[..k / 3], &x[k / 3..2 * k / 3], &x[2 * k / 3..]];
            let bias = data(m, 8);
            g.bench_with_input(BenchmarkId::new(format!("{k}x{m}_i8_fused_3taps"), t), &kern, |b, kern| {
                b.iter(|| {
                    kern.gemv_t_i8_fused(black_box(&mut y), black_box(&bt8), black_box(&parts), &bias, true).unwrap()
                })
            });
            // The same with the taps quantised once each, as an int8 history keeps them.
            let f = k / 3;
            let bt8f = dram_kernels::int8::I8Matrix::quantize_frames(&bt[..3 * f * m], f, 3, m).unwrap();
            let fb = dram_kernels::int8::frame_bytes(f);
            let mut u = vec![0u8; 3 * fb];
            let q: Vec<_> =
                (0..3).map(|t| kern.quantize_frame(parts[t], &mut u[t * fb..(t + 1) * fb]).unwrap()).collect();
            let frames: Vec<_> =
                (0..3).map(|t| dram_kernels::int8::I8Frame { u: &u[t * fb..(t + 1) * fb], quant: q[t] }).collect();
            let ep = dram_kernels::int8::I8Epilogue { bias: Some(&bias), relu: true };
            g.bench_with_input(BenchmarkId::new(format!("{k}x{m}_i8_frames_3taps"), t), &kern, |b, kern| {
                b.iter(|| kern.gemv_t_i8_frames(black_box(&mut y), &bt8f, black_box(&frames), ep).unwrap())
            });
        }
    }
    // An LSTM layer's int8 step: one product over its input and its `h`,
    // each quantised once (the first layers of the monadic and dyadic
    // networks, and the second layer).
    let (h, m) = (128usize, 512usize);
    for din in [73usize, 121, 128] {
        let bt = data((din + h) * m, 13);
        let w8 = dram_kernels::int8::I8Matrix::quantize_parts(&bt, &[din, h], m).unwrap();
        let (x, hx, bias) = (data(din, 14), data(h, 15), data(m, 16));
        let mut y = vec![0.0f32; m];
        g.throughput(Throughput::Elements((2 * (din + h) * m) as u64));
        for kern in Kernels::all_supported() {
            let (mut ux, mut uh) =
                (vec![0u8; dram_kernels::int8::frame_bytes(din)], vec![0u8; dram_kernels::int8::frame_bytes(h)]);
            let (qx, qh) = (kern.quantize_frame(&x, &mut ux).unwrap(), kern.quantize_frame(&hx, &mut uh).unwrap());
            let frames =
                [dram_kernels::int8::I8Frame { u: &ux, quant: qx }, dram_kernels::int8::I8Frame { u: &uh, quant: qh }];
            let ep = dram_kernels::int8::I8Epilogue { bias: Some(&bias), relu: false };
            g.bench_with_input(BenchmarkId::new(format!("{din}+{h}x{m}_i8_frames"), kern.tier()), &kern, |b, kern| {
                b.iter(|| kern.gemv_t_i8_frames(black_box(&mut y), &w8, black_box(&frames), ep).unwrap())
            });
        }
    }
    g.finish();
}

/// The batched per-frame product of one TCN convolution (128 avatars, one
/// worker's half of 256; 192 inputs, 64 outputs): the f32 packed GEMM
/// against the int8 rows (`gemm_t_i8`, bias and ReLU included).
fn batch_product(c: &mut Criterion) {
    let mut g = c.benchmark_group("batch_product");
    let (n, k, m) = (128usize, 192usize, 64usize);
    let d = dram_kernels::GemvTDims { k, m };
    let bt = data(k * m, 9);
    let bt8 = dram_kernels::int8::I8Matrix::quantize(&bt, d).unwrap();
    let x = data(n * k, 10);
    let bias = data(m, 11);
    let mut y = vec![0.0f32; n * m];
    let mut sc = dram_kernels::int8::I8RowScratch::default();
    g.throughput(Throughput::Elements((2 * n * k * m) as u64));
    let kern = dram_kernels::kernels();
    g.bench_function(BenchmarkId::new("f32_gemm_packed", format!("{n}x{k}x{m}")), |b| {
        b.iter(|| {
            kern.gemm_packed(0.0, black_box(&mut y), black_box(&x), &bt, dram_kernels::PackedDims { n, k, m }).unwrap()
        })
    });
    g.bench_function(BenchmarkId::new("i8_rows_bias_relu", format!("{n}x{k}x{m}")), |b| {
        let ep = dram_kernels::int8::I8Epilogue { bias: Some(&bias), relu: true };
        b.iter(|| kern.gemm_t_i8(0.0, black_box(&mut y), &bt8, black_box(&x), n, ep, &mut sc).unwrap())
    });
    // The same with each row's 3 taps quantised once each (an int8 history):
    // the product alone, each row's frames handed out as a batched
    // convolution hands them out.
    let f = k / 3;
    let bt8f = dram_kernels::int8::I8Matrix::quantize_frames(&bt, f, 3, m).unwrap();
    let fb = dram_kernels::int8::frame_bytes(f);
    let mut u = vec![0u8; n * 3 * fb];
    let q: Vec<_> = (0..3 * n)
        .map(|i| kern.quantize_frame(&x[i * f..(i + 1) * f], &mut u[i * fb..(i + 1) * fb]).unwrap())
        .collect();
    g.bench_function(BenchmarkId::new("i8_frames_bias_relu", format!("{n}x3x{}x{m}", k / 3)), |b| {
        let ep = dram_kernels::int8::I8Epilogue { bias: Some(&bias), relu: true };
        b.iter(|| {
            kern.gemm_t_i8_frames(
                black_box(&mut y),
                &bt8f,
                n,
                |r, fr| {
                    for (t, o) in fr.iter_mut().enumerate() {
                        let i = 3 * r + t;
                        *o = dram_kernels::int8::I8Frame { u: &u[i * fb..(i + 1) * fb], quant: q[i] };
                    }
                    Ok(())
                },
                ep,
            )
            .unwrap()
        })
    });
    g.finish();
}

fn sgemm(c: &mut Criterion) {
    let mut g = c.benchmark_group("sgemm");
    g.sample_size(20).measurement_time(Duration::from_secs(3));
    let (m, k, n) = (8192usize, 192usize, 64usize);
    let a = data(m * k, 3);
    let b = data(k * n, 4);
    let mut cbuf = vec![0.0f32; m * n];
    g.throughput(Throughput::Elements((2 * m * k * n) as u64));
    for kern in Kernels::all_supported() {
        if kern.tier() == Tier::Scalar {
            continue; // the naive triple loop takes seconds here; its ratio is measured on gemv
        }
        g.bench_with_input(BenchmarkId::new("8192x192x64", kern.tier()), &kern, |bch, kern| {
            bch.iter(|| {
                kern.gemm(
                    1.0,
                    MatRef::new(&a, m, k).unwrap(),
                    MatRef::new(&b, k, n).unwrap(),
                    0.0,
                    MatMut::new(&mut cbuf, m, n).unwrap(),
                )
                .unwrap()
            })
        });
    }
    g.finish();
}

fn activations(c: &mut Criterion) {
    let mut g = c.benchmark_group("activation");
    let n = 512;
    let x = data(n, 5);
    g.throughput(Throughput::Elements(n as u64));
    for k in Kernels::all_supported() {
        let mut y = x.clone();
        g.bench_with_input(BenchmarkId::new("tanh512", k.tier()), &k, |b, k| {
            b.iter(|| {
                y.copy_from_slice(&x);
                k.tanh(black_box(&mut y))
            })
        });
        g.bench_with_input(BenchmarkId::new("sigmoid512", k.tier()), &k, |b, k| {
            b.iter(|| {
                y.copy_from_slice(&x);
                k.sigmoid(black_box(&mut y))
            })
        });
        let gates0 = data(512, 6);
        let cp = data(128, 7);
        let (mut gates, mut cc, mut h) = (gates0.clone(), vec![0.0f32; 128], vec![0.0f32; 128]);
        g.bench_with_input(BenchmarkId::new("lstm_cell_h128", k.tier()), &k, |b, k| {
            b.iter(|| {
                gates.copy_from_slice(&gates0);
                k.lstm_cell_forward(black_box(&mut gates), &cp, &mut cc, &mut h).unwrap()
            })
        });
    }
    g.finish();
}

/// Training dropout's mask on one shard's activations of one TCN layer of
/// the paper preset (4 windows of 256 frames, 64 channels), per tier, next
/// to a relu over the same buffer (the ratio is what dropout adds to it).
fn dropout(c: &mut Criterion) {
    let mut g = c.benchmark_group("dropout");
    let n = 4 * 256 * 64;
    let x = data(n, 8);
    g.throughput(Throughput::Elements(n as u64));
    for k in Kernels::all_supported() {
        let mut y = x.clone();
        g.bench_with_input(BenchmarkId::new("mask_b4_t256_c64", k.tier()), &k, |b, k| {
            b.iter(|| {
                y.copy_from_slice(&x);
                k.dropout(black_box(&mut y), 429_496_730, 1.0 / 0.9, 0x1234_5678_9abc_def0)
            })
        });
        g.bench_with_input(BenchmarkId::new("relu_b4_t256_c64", k.tier()), &k, |b, k| {
            b.iter(|| {
                y.copy_from_slice(&x);
                k.relu(black_box(&mut y))
            })
        });
    }
    g.finish();
}

/// One frame quantised into an int8 history (`Kernels::quantize_frame`):
/// the range, the scale and the bytes of a TCN frame of 64 channels.
fn quantize_frame(c: &mut Criterion) {
    let mut g = c.benchmark_group("quantize_frame");
    let n = 64;
    let x = data(n, 12);
    g.throughput(Throughput::Elements(n as u64));
    for k in Kernels::all_supported() {
        let mut u = vec![0u8; dram_kernels::int8::frame_bytes(n)];
        g.bench_with_input(BenchmarkId::new("64", k.tier()), &k, |b, k| {
            b.iter(|| k.quantize_frame(black_box(&x), &mut u).unwrap())
        });
    }
    g.finish();
}

fn dot(c: &mut Criterion) {
    let mut g = c.benchmark_group("dot");
    let n = 4096;
    let (a, b) = (data(n, 8), data(n, 9));
    g.throughput(Throughput::Elements((2 * n) as u64));
    for k in Kernels::all_supported() {
        g.bench_with_input(BenchmarkId::new("4096", k.tier()), &k, |bch, k| {
            bch.iter(|| k.dot(black_box(&a), black_box(&b)).unwrap())
        });
    }
    g.finish();
}

/// The ceilings a product's rate is a fraction of: the int8 integer step
/// with no memory traffic (multiply-adds per second), and the L2 read rate
/// of a dot product over two 128 KiB vectors (bytes per second).
fn ceiling(c: &mut Criterion) {
    let mut g = c.benchmark_group("ceiling");
    let steps = 4096;
    g.throughput(Throughput::Elements((steps * dram_kernels::int8::CEILING_MACS_PER_STEP) as u64));
    for k in Kernels::all_supported() {
        if k.i8_dot_ceiling(1).is_some() {
            g.bench_with_input(BenchmarkId::new("i8_macs", k.tier()), &k, |b, k| {
                b.iter(|| k.i8_dot_ceiling(black_box(steps)))
            });
        }
    }
    let n = 32768;
    let (a, b) = (data(n, 10), data(n, 11));
    g.throughput(Throughput::Bytes((2 * n * 4) as u64));
    for k in Kernels::all_supported() {
        if k.tier() != Tier::Scalar {
            g.bench_with_input(BenchmarkId::new("l2_read_dot_256KiB", k.tier()), &k, |bch, k| {
                bch.iter(|| k.dot(black_box(&a), black_box(&b)).unwrap())
            });
        }
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(2));
    targets = gemv, gemv_t, batch_product, sgemm, activations, dropout, quantize_frame, dot, ceiling
}
criterion_main!(benches);
