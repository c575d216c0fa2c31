//! The naive reference LSTM, generic over [`Real`] (`f32`/`f64`): forward
//! and hand-written BPTT of one layer ([`forward`], [`backward`]) and of a
//! stack ([`stack_forward`], [`stack_backward`]), in straightforward loops
//! over sequences, frames, gate rows and columns, summing in index order.
//!
//! This is the ground truth of the crate: its `f64` instance is checked
//! against central finite differences, and the optimised `f32` path is
//! checked against it. Same layouts, shapes and `+=` conventions as the
//! optimised functions; it allocates freely.

use crate::cache::{LstmCache, check_backward, check_forward};
use crate::dims::{SeqDims, Sizes, StackDims};
use crate::mutation::{Mutation, on};
use crate::stack::{check_stack_backward, check_stack_forward, sub, sub_mut};
use crate::views::{InitState, InputGrads, LstmGrads, LstmParams, OutputGrads};
use dram_kernels::{Real, ShapeError};

/// Reference of [`crate::forward`]: writes `h_out [B, T, H]` from
/// `x [B, T, d_in]` and fills `cache`.
pub fn forward<T: Real>(
    h_out: &mut [T],
    cache: &mut LstmCache<T>,
    x: &[T],
    init: InitState<'_, T>,
    params: LstmParams<'_, T>,
    seq: SeqDims,
) -> Result<(), ShapeError> {
    let s = check_forward("lstm_forward_ref", h_out.len(), x.len(), &init, &params, seq)?;
    cache.prepare(params.dims, seq, &s, init);
    let (hs, din, tt) = (s.h, s.din, s.t);
    let mut pre = vec![T::ZERO; s.g];
    for b in 0..s.b {
        for t in 0..tt {
            let f = b * tt + t;
            let xt = &x[f * din..(f + 1) * din];
            {
                let hp: &[T] = if t == 0 { &cache.h0[b * hs..(b + 1) * hs] } else { &h_out[(f - 1) * hs..f * hs] };
                for (r, p) in pre.iter_mut().enumerate() {
                    let mut a = params.b_ih[r] + params.b_hh[r];
                    for j in 0..din {
                        a += params.w_ih[r * din + j] * xt[j];
                    }
                    for j in 0..hs {
                        a += params.w_hh[r * hs + j] * hp[j];
                    }
                    *p = a;
                }
            }
            for j in 0..hs {
                let i = pre[j].sigmoid();
                let fg = pre[hs + j].sigmoid();
                let g = pre[2 * hs + j].tanh();
                let o = pre[3 * hs + j].sigmoid();
                let cp = if t == 0 { cache.c0[b * hs + j] } else { cache.c[(f - 1) * hs + j] };
                let c = fg * cp + i * g;
                cache.c[f * hs + j] = c;
                h_out[f * hs + j] = o * c.tanh();
                let gates = &mut cache.gates[f * s.g..(f + 1) * s.g];
                gates[j] = i;
                gates[hs + j] = fg;
                gates[2 * hs + j] = g;
                gates[3 * hs + j] = o;
            }
        }
    }
    Ok(())
}

/// Reference of [`crate::backward`]: BPTT through the pass held in `cache`
/// (whose input was `x` and output `h_out`), accumulating (`+=`) into
/// `grads` and the requested input gradients.
pub fn backward<T: Real>(
    grads: &mut LstmGrads<'_, T>,
    mut dinput: InputGrads<'_, T>,
    dout: OutputGrads<'_, T>,
    x: &[T],
    h_out: &[T],
    cache: &LstmCache<T>,
    params: LstmParams<'_, T>,
) -> Result<(), ShapeError> {
    let s: Sizes = check_backward("lstm_backward_ref", grads, &dinput, &dout, x, h_out, cache, &params)?;
    let (hs, din, tt, g4) = (s.h, s.din, s.t, s.g);
    let one = T::ONE;
    let mut dpre = vec![T::ZERO; g4];
    let mut dh_next = vec![T::ZERO; hs];
    let mut dc_next = vec![T::ZERO; hs];
    // This pass's `db_hh` (added at the end).
    let mut db_pass = vec![T::ZERO; g4];
    for b in 0..s.b {
        let st = b * hs..(b + 1) * hs;
        match dout.dh_last {
            Some(v) => dh_next.copy_from_slice(&v[st.clone()]),
            None => dh_next.fill(T::ZERO),
        }
        match dout.dc_last {
            Some(v) => dc_next.copy_from_slice(&v[st.clone()]),
            None => dc_next.fill(T::ZERO),
        }
        for t in (0..tt).rev() {
            let f = b * tt + t;
            let gates = &cache.gates[f * g4..(f + 1) * g4];
            let c_t = &cache.c[f * hs..(f + 1) * hs];
            let c_prev: &[T] = if t == 0 { &cache.c0[st.clone()] } else { &cache.c[(f - 1) * hs..f * hs] };
            let h_prev: &[T] = if t == 0 { &cache.h0[st.clone()] } else { &h_out[(f - 1) * hs..f * hs] };
            let xt = &x[f * din..(f + 1) * din];
            for j in 0..hs {
                let (i, fg, g, o) = (gates[j], gates[hs + j], gates[2 * hs + j], gates[3 * hs + j]);
                let dh = dout.dh_out[f * hs + j] + dh_next[j];
                let tc = c_t[j].tanh();
                let dtanh = if on(Mutation::CellTanhDerivative) { one - c_t[j] * c_t[j] } else { one - tc * tc };
                let dc = dc_next[j] + dh * o * dtanh;
                let cf = if on(Mutation::ForgetUsesCurrentCell) { c_t[j] } else { c_prev[j] };
                dpre[j] = dc * g * i * (one - i);
                dpre[hs + j] = dc * cf * fg * (one - fg);
                dpre[2 * hs + j] = dc * i * (one - g * g);
                dpre[3 * hs + j] = dh * tc * o * (one - o);
                dc_next[j] = if t == 0 && on(Mutation::Dc0MissesForgetGate) { dc } else { dc * fg };
            }
            for r in 0..g4 {
                let d = dpre[r];
                if !(t == tt - 1 && on(Mutation::DbIhSkipsLastFrame)) {
                    grads.db_ih[r] += d;
                }
                db_pass[r] += d;
                if !(t == 0 && on(Mutation::DwIhSkipsFirstFrame)) {
                    for j in 0..din {
                        grads.dw_ih[r * din + j] += d * xt[j];
                    }
                }
                let hw: &[T] = if on(Mutation::DwHhUsesCurrentH) { &h_out[f * hs..(f + 1) * hs] } else { h_prev };
                for j in 0..hs {
                    grads.dw_hh[r * hs + j] += d * hw[j];
                }
            }
            if let Some(dx) = dinput.dx.as_deref_mut() {
                for j in 0..din {
                    let mut a = T::ZERO;
                    for r in 0..g4 {
                        if on(Mutation::DxIgnoresGGate) && (2 * hs..3 * hs).contains(&r) {
                            continue;
                        }
                        a += dpre[r] * params.w_ih[r * din + j];
                    }
                    dx[f * din + j] += a;
                }
            }
            for j in 0..hs {
                let mut a = T::ZERO;
                for r in 0..g4 {
                    if t == 0 && on(Mutation::Dh0IgnoresOGate) && r >= 3 * hs {
                        continue;
                    }
                    a += dpre[r] * params.w_hh[r * hs + j];
                }
                dh_next[j] = if t > 0 && on(Mutation::NoRecurrentDh) { T::ZERO } else { a };
            }
        }
        if let Some(dh0) = dinput.dh0.as_deref_mut() {
            for j in 0..hs {
                dh0[b * hs + j] += dh_next[j];
            }
        }
        if let Some(dc0) = dinput.dc0.as_deref_mut() {
            for j in 0..hs {
                dc0[b * hs + j] += dc_next[j];
            }
        }
    }
    for (d, &p) in grads.db_hh.iter_mut().zip(&db_pass) {
        if on(Mutation::DbHhOverwrites) {
            *d = p;
        } else {
            *d += p;
        }
    }
    Ok(())
}

/// The result of [`stack_forward`]: every layer's output and cache.
#[derive(Debug, Clone)]
pub struct StackRun<T> {
    dims: StackDims,
    seq: SeqDims,
    outputs: Vec<Vec<T>>,
    caches: Vec<LstmCache<T>>,
}

impl<T: Real> StackRun<T> {
    /// The top layer's output `[B, T, H]`.
    pub fn output(&self) -> &[T] {
        self.outputs.last().map(Vec::as_slice).unwrap_or(&[])
    }

    /// The stack's dims.
    pub fn dims(&self) -> StackDims {
        self.dims
    }

    /// The batch shape of the pass.
    pub fn seq(&self) -> SeqDims {
        self.seq
    }

    /// Copies the final state `(h_n, c_n)`, each `[layers, B, H]`.
    pub fn final_state(&self, h_n: &mut [T], c_n: &mut [T]) -> Result<(), ShapeError> {
        crate::stack::final_state(self.dims, self.seq, &self.caches, &self.outputs, h_n, c_n)
    }
}

/// Reference of [`crate::LstmStack::forward`]: `x [B, T, d_in]` through
/// every layer of `params` (flat, `dims.param_len()`), initial state
/// `[layers, B, H]` each.
pub fn stack_forward<T: Real>(
    dims: StackDims,
    params: &[T],
    x: &[T],
    init: InitState<'_, T>,
    seq: SeqDims,
) -> Result<StackRun<T>, ShapeError> {
    let n = check_stack_forward("lstm_stack_forward_ref", dims, params.len(), x.len(), &init, seq)?;
    let mut outputs: Vec<Vec<T>> = Vec::with_capacity(dims.layers());
    let mut caches = Vec::with_capacity(dims.layers());
    for l in 0..dims.layers() {
        let (p, _) = crate::stack::layer_params(dims, params, l)?;
        let mut out = vec![T::ZERO; n.out];
        let mut cache = LstmCache::new();
        let input: &[T] = if l == 0 { x } else { &outputs[l - 1] };
        let li = InitState { h0: sub(init.h0, l, n.state), c0: sub(init.c0, l, n.state) };
        forward(&mut out, &mut cache, input, li, p, seq)?;
        outputs.push(out);
        caches.push(cache);
    }
    Ok(StackRun { dims, seq, outputs, caches })
}

/// Reference of [`crate::LstmStack::backward`]: BPTT through every layer of
/// `run`, accumulating into the flat `grads` (`dims.param_len()`) and the
/// requested input gradients (`dx [B, T, d_in]`, `dh0`/`dc0`
/// `[layers, B, H]`); `dout.dh_last`/`dc_last` are `[layers, B, H]`.
pub fn stack_backward<T: Real>(
    run: &StackRun<T>,
    grads: &mut [T],
    mut dinput: InputGrads<'_, T>,
    dout: OutputGrads<'_, T>,
    x: &[T],
    params: &[T],
) -> Result<(), ShapeError> {
    let dims = run.dims;
    let n = check_stack_backward(
        "lstm_stack_backward_ref",
        dims,
        run.seq,
        grads.len(),
        &dinput,
        &dout,
        x.len(),
        params.len(),
    )?;
    let mut dh = dout.dh_out.to_vec();
    for l in (0..dims.layers()).rev() {
        let (p, range) = crate::stack::layer_params(dims, params, l)?;
        let mut g = LstmGrads::from_flat(p.dims, &mut grads[range])?;
        let input: &[T] = if l == 0 { x } else { &run.outputs[l - 1] };
        let mut dlow = vec![T::ZERO; if l == 0 { 0 } else { n.out }];
        let dx = if l == 0 { dinput.dx.as_deref_mut() } else { Some(dlow.as_mut_slice()) };
        let di = InputGrads {
            dx,
            dh0: sub_mut(dinput.dh0.as_deref_mut(), l, n.state),
            dc0: sub_mut(dinput.dc0.as_deref_mut(), l, n.state),
        };
        let dl =
            OutputGrads { dh_out: &dh, dh_last: sub(dout.dh_last, l, n.state), dc_last: sub(dout.dc_last, l, n.state) };
        backward(&mut g, di, dl, input, &run.outputs[l], &run.caches[l], p)?;
        dh = dlow;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dims::LstmDims;
    use crate::testcase::{Case, fd_check};
    use dram_kernels::Kernels;
    use dram_testing::check_close;
    use proptest::prelude::*;

    /// H = 1, d_in = 1, T = 2, zero weights, x = [1, -2], h0 = 3, c0 = 4,
    /// loss = h_2. By hand: every gate is 1/2 except g = 0, so c_1 = 2,
    /// c_2 = 1, h_1 = tanh(2)/2, h_2 = tanh(1)/2. With
    /// e = (1 - tanh(1)^2)/2 = dL/dc_2, the pre-activation gradients are
    /// dA_2 = [0, e/2, e/2, tanh(1)/4] and dA_1 = [0, e/2, e/4, 0] (the cell
    /// gradient e/2 flows back through f; no dh flows back, W_hh = 0), and
    /// dc0 = e/4.
    fn two_steps_by_hand() -> (Vec<f64>, f64, f64) {
        let (t1, h1) = (1f64.tanh(), 0.5 * 2f64.tanh());
        let e = 0.5 * (1.0 - t1 * t1);
        let a2 = [0.0, 0.5 * e, 0.5 * e, 0.25 * t1];
        let a1 = [0.0, 0.5 * e, 0.25 * e, 0.0];
        let (x, h0) = ([1.0, -2.0], 3.0);
        let mut want = vec![0.0; 16];
        for r in 0..4 {
            want[r] = a1[r] * x[0] + a2[r] * x[1];
            want[4 + r] = a1[r] * h0 + a2[r] * h1;
            want[8 + r] = a1[r] + a2[r];
            want[12 + r] = a1[r] + a2[r];
        }
        (want, 0.25 * e, 0.5 * t1)
    }

    #[test]
    fn two_steps_by_hand_reference_and_every_tier() {
        let d = LstmDims::new(1, 1).unwrap();
        let (want, want_dc0, want_h2) = two_steps_by_hand();
        let seq = SeqDims::new(1, 2);
        // Reference, f64.
        let p = [0.0f64; 16];
        let params = LstmParams::from_flat(d, &p).unwrap();
        let (mut h, mut cache) = ([0.0f64; 2], LstmCache::new());
        forward(&mut h, &mut cache, &[1.0, -2.0], InitState::new(&[3.0], &[4.0]), params, seq).unwrap();
        assert_eq!(cache.c(), &[2.0, 1.0]);
        assert_eq!(h[1], want_h2);
        let mut g = vec![0.0f64; 16];
        let (mut dx, mut dh0, mut dc0) = ([0.0f64; 2], [0.0f64], [0.0f64]);
        let di = InputGrads { dx: Some(&mut dx), dh0: Some(&mut dh0), dc0: Some(&mut dc0) };
        let mut gr = LstmGrads::from_flat(d, &mut g).unwrap();
        backward(&mut gr, di, OutputGrads::new(&[0.0, 1.0]), &[1.0, -2.0], &h, &cache, params).unwrap();
        check_close("ref grads", &g, &want, 1e-16, 1e-14).unwrap();
        check_close("ref dc0", &dc0, &[want_dc0], 1e-16, 1e-14).unwrap();
        assert_eq!((dx, dh0), ([0.0; 2], [0.0]));
        // Optimised, every tier.
        for k in Kernels::all_supported() {
            let p = [0.0f32; 16];
            let params = LstmParams::from_flat(d, &p).unwrap();
            let (mut h, mut cache) = ([0.0f32; 2], LstmCache::new());
            crate::forward(&k, &mut h, &mut cache, &[1.0, -2.0], InitState::new(&[3.0], &[4.0]), params, seq).unwrap();
            let mut g = vec![0.0f32; 16];
            let (mut dx, mut dh0, mut dc0) = ([0.0f32; 2], [0.0f32], [0.0f32]);
            let di = InputGrads { dx: Some(&mut dx), dh0: Some(&mut dh0), dc0: Some(&mut dc0) };
            let mut gr = LstmGrads::from_flat(d, &mut g).unwrap();
            let mut ws = crate::LstmWorkspace::new();
            crate::backward(&k, &mut gr, di, &mut ws, OutputGrads::new(&[0.0, 1.0]), &[1.0, -2.0], &h, &cache, params)
                .unwrap();
            check_close(&format!("{} grads", k.tier()), &g, &want, 1e-7, 1e-5).unwrap();
            check_close(&format!("{} dc0", k.tier()), &dc0, &[want_dc0], 1e-7, 1e-5).unwrap();
            assert_eq!((dx, dh0), ([0.0; 2], [0.0]), "{}", k.tier());
        }
    }

    /// The f32 instance of the reference agrees with the f64 instance.
    #[test]
    fn f32_reference_matches_f64_reference() {
        for (seed, din, hs, layers, b, t) in [(1, 4, 5, 2, 2, 7), (2, 9, 17, 3, 3, 12), (3, 1, 1, 1, 1, 20)] {
            crate::testcase::ref32_vs_ref64(&Case::random(seed, din, hs, layers, b, t, seed % 2 == 1)).unwrap();
        }
    }

    /// The largest shape of the property, always checked.
    #[test]
    fn finite_differences_at_the_largest_shape() {
        fd_check(&Case::random(99, 9, 8, 3, 3, 20, true)).unwrap();
    }

    /// The batch-of-zero and empty-sequence cases are trivially right and
    /// must not fail (nothing to differentiate except T = 0's pass-through).
    #[test]
    fn finite_differences_at_zero_sizes() {
        for (b, t) in [(0, 3), (2, 0)] {
            fd_check(&Case::random(7, 3, 2, 2, b, t, true)).unwrap();
        }
    }

    /// Without a final-state gradient (`dh_last`, `dc_last` `None`: what
    /// training passes) every sequence's BPTT starts from zero, so every
    /// gradient equals the one with explicit zeros, bit for bit, for every
    /// sequence of a batch of 3. (The property always passes both, and the
    /// hand cases have one sequence: a carry left over from the previous
    /// sequence passed them.)
    #[test]
    fn no_final_state_gradient_is_zero_for_every_sequence() {
        let c = Case::random(5, 3, 4, 2, 3, 5, true);
        let run = stack_forward(c.dims, &c.params, &c.x, InitState::new(&c.h0, &c.c0), c.seq).unwrap();
        let zeros = vec![0.0f64; c.h0.len()];
        let grads = |last: Option<&[f64]>| {
            let mut g = vec![0.0f64; c.params.len()];
            let (mut dx, mut dh0, mut dc0) = (vec![0.0f64; c.x.len()], zeros.clone(), zeros.clone());
            let di = InputGrads { dx: Some(&mut dx), dh0: Some(&mut dh0), dc0: Some(&mut dc0) };
            let dout = OutputGrads { dh_out: &c.w_out, dh_last: last, dc_last: last };
            stack_backward(&run, &mut g, di, dout, &c.x, &c.params).unwrap();
            (g, dx, dh0, dc0)
        };
        let (none, explicit) = (grads(None), grads(Some(&zeros)));
        assert!(explicit.0.iter().any(|&v| v != 0.0));
        assert_eq!(none, explicit);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
        /// Every gradient of the f64 reference backward (W_ih, W_hh, b_ih,
        /// b_hh of every layer, x, h0, c0) against central finite
        /// differences of a random linear functional of the outputs and the
        /// final state.
        #[test]
        fn reference_gradients_match_finite_differences(
            din in 1usize..=9, hs in 1usize..=8, layers in 1usize..=3, b in 1usize..=3, t in 1usize..=20,
            given in any::<bool>(), seed in any::<u64>(),
        ) {
            fd_check(&Case::random(seed, din, hs, layers, b, t, given)).map_err(TestCaseError::fail)?;
        }
    }
}
