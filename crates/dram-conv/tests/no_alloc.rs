//! The streaming steps allocate nothing, by a counting global allocator
//! (this test binary only; counts are per thread), for every kernel size a
//! model config allows (the int8 step allocated its taps past K = 8).

use dram_conv::{ConvDims, ConvParams, ConvStream, I8ConvStream};
use dram_kernels::Kernels;
use dram_kernels::int8::I8Matrix;
use dram_testing::alloc::{Counting, allocations_in};

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn streaming_steps_allocate_nothing() {
    for k in Kernels::all_supported() {
        for kernel in [1usize, 3, 8, 9, 64] {
            let (in_ch, out_ch) = (5, 3);
            let dims = ConvDims::new(in_ch, out_ch, kernel, 2).unwrap();
            let w: Vec<f32> = (0..dims.weight_len()).map(|i| (i % 7) as f32 * 0.1 - 0.3).collect();
            let b = vec![0.1f32; out_ch];
            let x = vec![0.5f32; in_ch];
            let mut y = vec![0.0f32; out_ch];
            let mut f = ConvStream::new(dims);
            f.step(&k, ConvParams { weight: &w, bias: &b }, &x, &mut y).unwrap();
            let n = allocations_in(|| {
                for _ in 0..10 {
                    f.step(&k, ConvParams { weight: &w, bias: &b }, &x, &mut y).unwrap();
                }
            });
            assert_eq!(n, 0, "{}: f32 step, K = {kernel}", k.tier());
            // The int8 weight: tap-major W^T [K * in, out].
            let mut bt = vec![0.0f32; kernel * in_ch * out_ch];
            for o in 0..out_ch {
                for i in 0..in_ch {
                    for j in 0..kernel {
                        bt[(j * in_ch + i) * out_ch + o] = w[(o * in_ch + i) * kernel + j];
                    }
                }
            }
            let wq = I8Matrix::quantize_frames(&bt, in_ch, kernel, out_ch).unwrap();
            let mut q = I8ConvStream::new(dims);
            q.step(&k, &wq, &b, true, &x, &mut y).unwrap();
            let n = allocations_in(|| {
                for _ in 0..10 {
                    q.step(&k, &wq, &b, true, &x, &mut y).unwrap();
                }
            });
            assert_eq!(n, 0, "{}: int8 step, K = {kernel}", k.tier());
        }
    }
}
