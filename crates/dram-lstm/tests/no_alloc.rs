//! Allocation counts, by a counting global allocator (this test binary
//! only; counts are per thread, so parallel tests do not disturb them).
//!
//! - The streaming step allocates nothing, on every tier.
//! - After a warm-up pass at the largest shape, the stack's forward and
//!   backward allocate nothing themselves: shown on the scalar tier, whose
//!   gemm is the naive reference. (The SIMD tiers' gemm is
//!   `matrixmultiply::sgemm`, which allocates its packing buffer inside
//!   every call; that is `dram-kernels`' business, not this crate's.)

use dram_kernels::{Kernels, Tier};
use dram_lstm::{InitState, InputGrads, LstmStack, LstmState, OutputGrads, SeqDims, StackDims, step};
use dram_testing::alloc::{Counting, allocations_in};

#[global_allocator]
static GLOBAL: Counting = Counting;

fn params(n: usize) -> Vec<f32> {
    (0..n).map(|i| ((i * 7919 % 1000) as f32 / 1000.0 - 0.5) * 0.3).collect()
}

#[test]
fn streaming_step_allocates_nothing() {
    let dims = StackDims::new(73, 32, 2).unwrap();
    let p = params(dims.param_len());
    let x = vec![0.25f32; 73];
    for k in Kernels::all_supported() {
        let mut state = LstmState::new(dims);
        let mut out = vec![0.0f32; 32];
        let n = allocations_in(|| {
            for _ in 0..50 {
                step(&k, &mut out, &x, &mut state, &p).unwrap();
            }
            state.reset();
            step(&k, &mut out, &x, &mut state, &p).unwrap();
        });
        assert_eq!(n, 0, "{}: the streaming step allocated", k.tier());
        assert!(out.iter().all(|v| v.is_finite()));
    }
}

#[test]
fn stack_passes_allocate_nothing_after_warm_up() {
    let k = Kernels::for_tier(Tier::Scalar).expect("the scalar tier is always supported");
    let dims = StackDims::new(6, 8, 3).unwrap();
    let p = params(dims.param_len());
    let mut g = vec![0.0f32; dims.param_len()];
    let mut stack = LstmStack::new(dims);
    let big = SeqDims::new(3, 10);
    let small = SeqDims::new(2, 4);
    let x = vec![0.5f32; 3 * 10 * 6];
    let dout = vec![0.1f32; 3 * 10 * 8];
    let mut dx = vec![0.0f32; x.len()];
    let h0 = vec![0.2f32; 3 * 3 * 8];
    let mut dh0 = vec![0.0f32; h0.len()];
    let mut run = |seq: SeqDims, g: &mut [f32]| {
        let nx = seq.batch * seq.time * 6;
        let ns = 3 * seq.batch * 8;
        stack.forward(&k, &x[..nx], InitState::new(&h0[..ns], &h0[..ns]), &p, seq).unwrap();
        let di = InputGrads { dx: Some(&mut dx[..nx]), dh0: Some(&mut dh0[..ns]), dc0: None };
        let dh = &dout[..seq.batch * seq.time * 8];
        stack.backward(&k, g, di, OutputGrads::new(dh), &x[..nx], &p).unwrap();
    };
    run(big, &mut g);
    let n = allocations_in(|| {
        run(big, &mut g);
        run(small, &mut g);
        run(big, &mut g);
    });
    assert_eq!(n, 0, "forward/backward allocated after warm-up");
    assert!(g.iter().any(|&v| v != 0.0));
}

#[test]
fn the_counter_sees_allocations() {
    let n = allocations_in(|| {
        let v = std::hint::black_box(vec![1u8; 64]);
        assert_eq!(v.len(), 64);
    });
    assert_eq!(n, 1);
    // And the SIMD tiers' gemm does allocate (matrixmultiply's packing
    // buffer), which is why the stack test above runs on the scalar tier.
    if let Some(k) = Kernels::for_tier(Tier::Portable) {
        let dims = StackDims::new(2, 2, 1).unwrap();
        let p = params(dims.param_len());
        let mut stack = LstmStack::new(dims);
        let x = [0.5f32; 4];
        stack.forward(&k, &x, InitState::zero(), &p, SeqDims::new(1, 2)).unwrap();
        let n = allocations_in(|| {
            stack.forward(&k, &x, InitState::zero(), &p, SeqDims::new(1, 2)).unwrap();
        });
        assert!(n >= 1, "matrixmultiply stopped allocating: tighten the stack test to every tier");
    }
}
