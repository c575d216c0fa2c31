//! Streaming: one frame of one sequence through a stack, on a carried
//! `(h, c)` per layer ([`LstmState`], [`step`]). This is the per-frame path
//! of a causal avatar: two matrix-vector products and the fused cell per
//! layer, and no allocation (the state owns its scratch).
//!
//! Streaming `T` frames from a fresh state gives the batch forward's outputs
//! (up to summation order: gemv here, gemm there).

use crate::dims::StackDims;
use crate::stack::layer_params;
use dram_kernels::{GemvDims, Kernels, ShapeError};

/// The carried state of one sequence through a stack: `h` and `c` of every
/// layer (`[layers, H]` each, zeros when new), and the scratch of [`step`].
/// Clone it to fork a sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct LstmState {
    dims: StackDims,
    h: Vec<f32>,
    c: Vec<f32>,
    gates: Vec<f32>,
    h_new: Vec<f32>,
    c_new: Vec<f32>,
}

impl LstmState {
    /// A zero state for a stack of `dims`.
    pub fn new(dims: StackDims) -> LstmState {
        let (n, hs) = (dims.state_len(), dims.hidden());
        LstmState {
            dims,
            h: vec![0.0; n],
            c: vec![0.0; n],
            gates: vec![0.0; 4 * hs],
            h_new: vec![0.0; hs],
            c_new: vec![0.0; hs],
        }
    }

    /// Back to the zero state (the start of a new sequence).
    pub fn reset(&mut self) {
        self.h.fill(0.0);
        self.c.fill(0.0);
    }

    /// Sets the state from `h`, `c` `[layers, H]` (one sequence's slice of
    /// PyTorch's `(h_0, c_0)`).
    pub fn set(&mut self, h: &[f32], c: &[f32]) -> Result<(), ShapeError> {
        ShapeError::check_len("LstmState::set", "h", self.h.len(), h.len())?;
        ShapeError::check_len("LstmState::set", "c", self.c.len(), c.len())?;
        self.h.copy_from_slice(h);
        self.c.copy_from_slice(c);
        Ok(())
    }

    /// The stack's dims.
    pub fn dims(&self) -> StackDims {
        self.dims
    }

    /// The hidden states `[layers, H]` after the last step.
    pub fn h(&self) -> &[f32] {
        &self.h
    }

    /// The cell states `[layers, H]` after the last step.
    pub fn c(&self) -> &[f32] {
        &self.c
    }
}

/// One frame `x_t [d_in]` through every layer of the stack of `state`, with
/// the flat `params` (`dims.param_len()`); updates `state` and writes the top
/// layer's `h_t` to `out_h [H]`. Allocates nothing.
pub fn step(
    k: &Kernels,
    out_h: &mut [f32],
    x_t: &[f32],
    state: &mut LstmState,
    params: &[f32],
) -> Result<(), ShapeError> {
    let op = "lstm_step";
    let dims = state.dims;
    let hs = dims.hidden();
    ShapeError::check_len(op, "params", dims.param_len(), params.len())?;
    ShapeError::check_len(op, "x_t", dims.input(), x_t.len())?;
    ShapeError::check_len(op, "out_h", hs, out_h.len())?;
    let LstmState { h, c, gates, h_new, c_new, .. } = state;
    for l in 0..dims.layers() {
        let (p, _) = layer_params(dims, params, l)?;
        let (below, rest) = h.split_at_mut(l * hs);
        let h_l = &mut rest[..hs];
        let input: &[f32] = if l == 0 { x_t } else { &below[(l - 1) * hs..] };
        let c_l = &mut c[l * hs..(l + 1) * hs];
        for ((g, &bi), &bh) in gates.iter_mut().zip(p.b_ih).zip(p.b_hh) {
            *g = bi + bh;
        }
        k.gemv(1.0, gates, p.w_ih, input, GemvDims::new(4 * hs, p.dims.input()))?;
        k.gemv(1.0, gates, p.w_hh, h_l, GemvDims::new(4 * hs, hs))?;
        k.lstm_cell_forward(gates, c_l, c_new, h_new)?;
        c_l.copy_from_slice(c_new);
        h_l.copy_from_slice(h_new);
    }
    out_h.copy_from_slice(&h[(dims.layers() - 1) * hs..]);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dims::SeqDims;
    use crate::stack::LstmStack;
    use crate::views::InitState;
    use dram_testing::{Rng, check_close};
    use proptest::prelude::*;

    #[test]
    fn step_errors_name_the_argument() {
        let k = dram_kernels::kernels();
        let dims = StackDims::new(3, 4, 2).unwrap();
        let p = vec![0.0f32; dims.param_len()];
        let mut st = LstmState::new(dims);
        let mut out = [0.0f32; 4];
        let e = step(k, &mut out, &[0.0; 2], &mut st, &p).unwrap_err();
        assert!(e.to_string().contains("`x_t` has 2 elements, expected 3"), "{e}");
        let e = step(k, &mut out[..3], &[0.0; 3], &mut st, &p).unwrap_err();
        assert!(e.to_string().contains("`out_h`"), "{e}");
        let e = step(k, &mut out, &[0.0; 3], &mut st, &p[1..]).unwrap_err();
        assert!(e.to_string().contains("`params`"), "{e}");
        assert!(st.set(&[0.0; 8], &[0.0; 7]).is_err());
    }

    #[test]
    fn reset_and_clone() {
        let k = dram_kernels::kernels();
        let dims = StackDims::new(2, 3, 2).unwrap();
        let mut rng = Rng::new(4);
        let p = rng.vec_f32(dims.param_len(), -0.5, 0.5);
        let mut st = LstmState::new(dims);
        let fresh = st.clone();
        let mut out = [0.0f32; 3];
        step(k, &mut out, &[1.0, -1.0], &mut st, &p).unwrap();
        let fork = st.clone();
        let mut out2 = [0.0f32; 3];
        step(k, &mut out, &[0.5, 0.5], &mut st, &p).unwrap();
        let mut fork2 = fork.clone();
        step(k, &mut out2, &[0.5, 0.5], &mut fork2, &p).unwrap();
        assert_eq!(out, out2, "a clone continues the sequence identically");
        assert_ne!(fork, fork2, "stepping a clone leaves the original alone");
        st.reset();
        assert_eq!(st.h(), fresh.h());
        assert_eq!(st.c(), fresh.c());
        let mut first_again = [0.0f32; 3];
        step(k, &mut first_again, &[1.0, -1.0], &mut st, &p).unwrap();
        assert_eq!(st.h(), fork.h());
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
        /// Streaming every sequence frame by frame equals the batch forward,
        /// on every tier. The batch input carries `extra` trailing frames of
        /// NaN: the first `T` outputs must not see them (causality, no read
        /// past the frame), and the streamed output buffer starts as NaN.
        #[test]
        fn streaming_equals_the_batch_forward(
            din in 1usize..10, hs in 1usize..18, layers in 1usize..4, b in 1usize..4,
            t in 0usize..24, extra in 1usize..5, given in any::<bool>(), seed in any::<u64>(),
        ) {
            let dims = StackDims::new(din, hs, layers).unwrap();
            let mut rng = Rng::new(seed);
            let p = rng.vec_f32(dims.param_len(), -0.5, 0.5);
            let tt = t + extra;
            let mut x = rng.vec_f32(b * tt * din, -1.0, 1.0);
            for bb in 0..b {
                x[(bb * tt + t) * din..(bb + 1) * tt * din].fill(f32::NAN);
            }
            let n0 = layers * b * hs;
            let h0 = rng.vec_f32(n0, -1.0, 1.0);
            let c0 = rng.vec_f32(n0, -1.0, 1.0);
            let init = if given { InitState::new(&h0[..], &c0[..]) } else { InitState::zero() };
            for k in Kernels::all_supported() {
                let mut stack = LstmStack::new(dims);
                let out = stack.forward(&k, &x, init, &p, SeqDims::new(b, tt)).unwrap().to_vec();
                for bb in 0..b {
                    let mut st = LstmState::new(dims);
                    if given {
                        let pick = |v: &[f32]| -> Vec<f32> {
                            (0..layers).flat_map(|l| v[(l * b + bb) * hs..(l * b + bb + 1) * hs].to_vec()).collect()
                        };
                        st.set(&pick(&h0), &pick(&c0)).unwrap();
                    }
                    let mut h = vec![f32::NAN; hs];
                    for f in 0..t {
                        let xt = &x[(bb * tt + f) * din..(bb * tt + f + 1) * din];
                        step(&k, &mut h, xt, &mut st, &p).unwrap();
                        let want = &out[(bb * tt + f) * hs..(bb * tt + f + 1) * hs];
                        let want64: Vec<f64> = want.iter().map(|&v| v as f64).collect();
                        check_close(&format!("{} b={bb} t={f}", k.tier()), &h, &want64, 2e-6, 1e-5)
                            .map_err(TestCaseError::fail)?;
                    }
                    // The frames after T are NaN in the batch input, so the
                    // batch output there is NaN: the stream never read them.
                    let after = &out[(bb * tt + t) * hs..(bb * tt + t + 1) * hs];
                    prop_assert!(after.iter().all(|v| v.is_nan()));
                }
            }
        }
    }
}
