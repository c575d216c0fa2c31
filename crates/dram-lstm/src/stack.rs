//! A stack of LSTM layers over a batch of sequences ([`LstmStack`]): forward
//! and BPTT through every layer, with every buffer owned and reused.
//!
//! Layer 0 reads `x [B, T, d_in]`, layer `l > 0` reads layer `l-1`'s output
//! `[B, T, H]`; the stack's output is the top layer's. Parameters and
//! gradients are one flat buffer each ([`StackDims::param_len`], layer 0
//! first, see [`crate::dims`]); initial and final states are `[layers, B, H]`
//! (PyTorch's `(h_n, c_n)` layout).
//!
//! Training dropout between layers (PyTorch's `nn.LSTM(dropout=p)`: on the
//! output of every layer but the top one, as the next layer reads it) is the
//! caller's [`Between`] map, applied to a copy of the layer's output (its
//! own BPTT reads the undropped one) and, in backward, to the gradient at
//! that copy: a dropout mask scaled by `1 / (1 - p)` is a diagonal linear
//! map, its own transpose.

use crate::backward::{LstmWorkspace, backward};
use crate::cache::{LstmCache, resize};
use crate::dims::{SeqDims, Sizes, StackDims};
use crate::forward::forward;
use crate::views::{InitState, InputGrads, LstmGrads, LstmParams, OutputGrads};
use core::ops::Range;
use dram_kernels::{Kernels, Real, ShapeError};

/// Element range `l*n .. (l+1)*n` of an optional `[layers, ...]` buffer
/// (its length was validated).
pub(crate) fn sub<T>(v: Option<&[T]>, l: usize, n: usize) -> Option<&[T]> {
    v.map(|v| &v[l * n..(l + 1) * n])
}

/// Mutable [`sub`].
pub(crate) fn sub_mut<T>(v: Option<&mut [T]>, l: usize, n: usize) -> Option<&mut [T]> {
    v.map(|v| &mut v[l * n..(l + 1) * n])
}

/// Layer `l`'s parameter view of the flat `params`, and its range.
pub(crate) fn layer_params<T>(
    dims: StackDims,
    params: &[T],
    l: usize,
) -> Result<(LstmParams<'_, T>, Range<usize>), ShapeError> {
    let (Some(d), Some(at)) = (dims.layer(l), dims.layer_offset(l)) else {
        return Err(ShapeError::Dim { op: "lstm_stack", arg: "layer", value: l, requirement: "< layers" });
    };
    let range = at..at + d.param_len();
    let flat = params.get(range.clone()).ok_or(ShapeError::Len {
        op: "lstm_stack",
        arg: "params",
        expected: dims.param_len(),
        got: params.len(),
    })?;
    Ok((LstmParams::from_flat(d, flat)?, range))
}

/// Layer 0's sizes, and the `[layers, B, H]` state length.
#[derive(Debug, Clone, Copy)]
pub(crate) struct StackSizes {
    /// `B T d_in`.
    pub(crate) x: usize,
    /// `B T H`.
    pub(crate) out: usize,
    /// `B H`: one layer's share of a `[layers, B, H]` state.
    pub(crate) state: usize,
    /// `layers B H`.
    pub(crate) states: usize,
}

fn stack_sizes(op: &'static str, dims: StackDims, seq: SeqDims) -> Result<StackSizes, ShapeError> {
    let d0 = dims.layer(0).ok_or(ShapeError::Dim { op, arg: "layers", value: 0, requirement: ">= 1" })?;
    let s: Sizes = Sizes::new(op, d0, seq)?;
    let states = ShapeError::product(op, "h0", &[dims.layers(), s.state])?;
    Ok(StackSizes { x: s.x, out: s.out, state: s.state, states })
}

/// Validates the arguments of a stack forward pass.
pub(crate) fn check_stack_forward<T>(
    op: &'static str,
    dims: StackDims,
    params: usize,
    x: usize,
    init: &InitState<'_, T>,
    seq: SeqDims,
) -> Result<StackSizes, ShapeError> {
    let n = stack_sizes(op, dims, seq)?;
    ShapeError::check_len(op, "params", dims.param_len(), params)?;
    ShapeError::check_len(op, "x", n.x, x)?;
    if let Some(v) = init.h0 {
        ShapeError::check_len(op, "h0", n.states, v.len())?;
    }
    if let Some(v) = init.c0 {
        ShapeError::check_len(op, "c0", n.states, v.len())?;
    }
    Ok(n)
}

/// Validates the arguments of a stack backward pass.
pub(crate) fn check_stack_backward<T>(
    op: &'static str,
    dims: StackDims,
    seq: SeqDims,
    grads: usize,
    dinput: &InputGrads<'_, T>,
    dout: &OutputGrads<'_, T>,
    x: usize,
    params: usize,
) -> Result<StackSizes, ShapeError> {
    let n = stack_sizes(op, dims, seq)?;
    ShapeError::check_len(op, "params", dims.param_len(), params)?;
    ShapeError::check_len(op, "grads", dims.param_len(), grads)?;
    ShapeError::check_len(op, "x", n.x, x)?;
    ShapeError::check_len(op, "dh_out", n.out, dout.dh_out.len())?;
    for (arg, v) in [("dh_last", dout.dh_last), ("dc_last", dout.dc_last)] {
        if let Some(v) = v {
            ShapeError::check_len(op, arg, n.states, v.len())?;
        }
    }
    if let Some(v) = dinput.dx.as_deref() {
        ShapeError::check_len(op, "dx", n.x, v.len())?;
    }
    for (arg, v) in [("dh0", dinput.dh0.as_deref()), ("dc0", dinput.dc0.as_deref())] {
        if let Some(v) = v {
            ShapeError::check_len(op, arg, n.states, v.len())?;
        }
    }
    Ok(n)
}

/// Copies every layer's final state into `h_n`, `c_n` `[layers, B, H]`.
pub(crate) fn final_state<T: Real>(
    dims: StackDims,
    seq: SeqDims,
    caches: &[LstmCache<T>],
    outputs: &[Vec<T>],
    h_n: &mut [T],
    c_n: &mut [T],
) -> Result<(), ShapeError> {
    let op = "lstm_stack_final_state";
    let n = stack_sizes(op, dims, seq)?;
    ShapeError::check_len(op, "h_n", n.states, h_n.len())?;
    ShapeError::check_len(op, "c_n", n.states, c_n.len())?;
    for (l, (cache, out)) in caches.iter().zip(outputs).enumerate() {
        let r = l * n.state..(l + 1) * n.state;
        cache.final_state(out, &mut h_n[r.clone()], &mut c_n[r])?;
    }
    Ok(())
}

/// A linear, diagonal map of layer `l`'s output `[B, T, H]` in place, as
/// layer `l + 1` reads it (training dropout between layers); the same map,
/// applied in backward to the gradient at layer `l + 1`'s input, is its
/// transpose. Called for `l` in `0..layers - 1`.
pub type Between<'a> = &'a dyn Fn(usize, &mut [f32]);

/// A stack of LSTM layers with its caches, layer outputs and backward
/// scratch. Reuse one stack across calls: after the first pass at the
/// largest batch shape, forward and backward allocate nothing.
#[derive(Debug, Clone)]
pub struct LstmStack {
    dims: StackDims,
    seq: SeqDims,
    filled: bool,
    outputs: Vec<Vec<f32>>,
    caches: Vec<LstmCache>,
    ws: LstmWorkspace,
    dcur: Vec<f32>,
    dnext: Vec<f32>,
    /// Layer `l`'s output after the [`Between`] map, layer `l + 1`'s input
    /// (`l < layers - 1`; used when `mapped`).
    between: Vec<Vec<f32>>,
    mapped: bool,
}

impl LstmStack {
    /// An empty stack of `dims` (parameters are the caller's).
    pub fn new(dims: StackDims) -> LstmStack {
        LstmStack {
            dims,
            seq: SeqDims::default(),
            filled: false,
            outputs: vec![Vec::new(); dims.layers()],
            caches: vec![LstmCache::new(); dims.layers()],
            ws: LstmWorkspace::new(),
            dcur: Vec::new(),
            dnext: Vec::new(),
            between: vec![Vec::new(); dims.layers().saturating_sub(1)],
            mapped: false,
        }
    }

    /// The stack's dims.
    pub fn dims(&self) -> StackDims {
        self.dims
    }

    /// The batch shape of the last forward pass.
    pub fn seq(&self) -> SeqDims {
        self.seq
    }

    /// Runs `x [B, T, d_in]` through every layer with the flat `params`
    /// (`dims.param_len()`) and the optional initial state (`h0`, `c0`
    /// `[layers, B, H]`); returns the top layer's output `[B, T, H]`.
    pub fn forward(
        &mut self,
        k: &Kernels,
        x: &[f32],
        init: InitState<'_>,
        params: &[f32],
        seq: SeqDims,
    ) -> Result<&[f32], ShapeError> {
        self.forward_with(k, x, init, params, seq, None)
    }

    /// [`LstmStack::forward`] with a map between layers (training dropout,
    /// see [`Between`]); `None` is [`LstmStack::forward`]. The backward of
    /// this pass must be given the same map.
    pub fn forward_with(
        &mut self,
        k: &Kernels,
        x: &[f32],
        init: InitState<'_>,
        params: &[f32],
        seq: SeqDims,
        between: Option<Between<'_>>,
    ) -> Result<&[f32], ShapeError> {
        let n = check_stack_forward("lstm_stack_forward", self.dims, params.len(), x.len(), &init, seq)?;
        self.filled = false;
        self.seq = seq;
        self.mapped = between.is_some();
        let top = self.dims.layers() - 1;
        for l in 0..self.dims.layers() {
            let (p, _) = layer_params(self.dims, params, l)?;
            let (below, rest) = self.outputs.split_at_mut(l);
            let out = &mut rest[0];
            resize(out, n.out);
            let input: &[f32] = match (l, between.is_some()) {
                (0, _) => x,
                (_, true) => &self.between[l - 1],
                (_, false) => &below[l - 1],
            };
            let li = InitState { h0: sub(init.h0, l, n.state), c0: sub(init.c0, l, n.state) };
            forward(k, out, &mut self.caches[l], input, li, p, seq)?;
            if let Some(map) = between
                && l < top
            {
                let m = &mut self.between[l];
                m.clear();
                m.extend_from_slice(out);
                map(l, m);
            }
        }
        self.filled = true;
        Ok(self.output())
    }

    /// The top layer's output `[B, T, H]` of the last forward pass.
    pub fn output(&self) -> &[f32] {
        self.outputs.last().map(Vec::as_slice).unwrap_or(&[])
    }

    /// Layer `l`'s output `[B, T, H]` of the last forward pass.
    pub fn layer_output(&self, l: usize) -> Option<&[f32]> {
        self.outputs.get(l).map(Vec::as_slice)
    }

    /// Layer `l`'s cache of the last forward pass.
    pub fn cache(&self, l: usize) -> Option<&LstmCache> {
        self.caches.get(l)
    }

    /// Copies the final state `(h_n, c_n)` `[layers, B, H]` of the last
    /// forward pass.
    pub fn final_state(&self, h_n: &mut [f32], c_n: &mut [f32]) -> Result<(), ShapeError> {
        final_state(self.dims, self.seq, &self.caches, &self.outputs, h_n, c_n)
    }

    /// BPTT through every layer of the last forward pass, whose input was
    /// `x` (pass it back) and parameters `params`. Accumulates (`+=`) into the
    /// flat `grads` (`dims.param_len()`) and the requested input gradients:
    /// `dx [B, T, d_in]`, `dh0`/`dc0` `[layers, B, H]`. `dout.dh_out` is the
    /// gradient of the output `[B, T, H]`; `dh_last`/`dc_last` `[layers, B, H]`
    /// those of the final state.
    pub fn backward(
        &mut self,
        k: &Kernels,
        grads: &mut [f32],
        dinput: InputGrads<'_>,
        dout: OutputGrads<'_>,
        x: &[f32],
        params: &[f32],
    ) -> Result<(), ShapeError> {
        self.backward_with(k, grads, dinput, dout, x, params, None)
    }

    /// [`LstmStack::backward`] of a [`LstmStack::forward_with`] pass, given
    /// the same map between layers (`None` for a pass without one).
    #[allow(clippy::too_many_arguments)]
    pub fn backward_with(
        &mut self,
        k: &Kernels,
        grads: &mut [f32],
        mut dinput: InputGrads<'_>,
        dout: OutputGrads<'_>,
        x: &[f32],
        params: &[f32],
        between: Option<Between<'_>>,
    ) -> Result<(), ShapeError> {
        let op = "lstm_stack_backward";
        if self.filled && between.is_some() != self.mapped {
            return Err(ShapeError::Mismatch {
                op,
                what: "the map between layers must be given to backward exactly when forward had one (forward's, backward's)",
                left: self.mapped as usize,
                right: between.is_some() as usize,
            });
        }
        if !self.filled {
            return Err(ShapeError::Mismatch {
                op,
                what: "the stack holds no forward pass (run forward first); layers vs filled layers",
                left: self.dims.layers(),
                right: 0,
            });
        }
        let n = check_stack_backward(op, self.dims, self.seq, grads.len(), &dinput, &dout, x.len(), params.len())?;
        let LstmStack { dims, outputs, caches, ws, dcur, dnext, between: mapped_out, .. } = self;
        let top = dims.layers() - 1;
        for l in (0..dims.layers()).rev() {
            let (p, range) = layer_params(*dims, params, l)?;
            let mut g = LstmGrads::from_flat(p.dims, &mut grads[range])?;
            let input: &[f32] = match (l, between.is_some()) {
                (0, _) => x,
                (_, true) => &mapped_out[l - 1],
                (_, false) => &outputs[l - 1],
            };
            if l > 0 {
                resize(dnext, n.out);
                dnext.fill(0.0);
            }
            let dh_out: &[f32] = if l == top { dout.dh_out } else { dcur };
            let dx = if l == 0 { dinput.dx.as_deref_mut() } else { Some(dnext.as_mut_slice()) };
            let di = InputGrads {
                dx,
                dh0: sub_mut(dinput.dh0.as_deref_mut(), l, n.state),
                dc0: sub_mut(dinput.dc0.as_deref_mut(), l, n.state),
            };
            let dl =
                OutputGrads { dh_out, dh_last: sub(dout.dh_last, l, n.state), dc_last: sub(dout.dc_last, l, n.state) };
            backward(k, &mut g, di, ws, dl, input, &outputs[l], &caches[l], p)?;
            if let Some(map) = between
                && l > 0
            {
                // From the gradient at the mapped copy to layer l - 1's output.
                map(l - 1, dnext);
            }
            core::mem::swap(dcur, dnext);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testcase::{Case, opt_vs_ref};
    use proptest::prelude::*;

    #[test]
    fn stack_errors_name_the_argument() {
        let k = dram_kernels::kernels();
        let dims = StackDims::new(3, 4, 2).unwrap();
        let mut st = LstmStack::new(dims);
        let p = vec![0.1f32; dims.param_len()];
        let seq = SeqDims::new(2, 3);
        let x = vec![0.0f32; 18];
        let e = st.forward(k, &x, InitState::zero(), &p[1..], seq).unwrap_err();
        assert!(e.to_string().contains("`params`"), "{e}");
        let h0 = vec![0.0f32; 8];
        let e = st.forward(k, &x, InitState::new(&h0, &h0), &p, seq).unwrap_err();
        assert!(e.to_string().contains("`h0` has 8 elements, expected 16"), "{e}");
        let mut g = vec![0.0f32; dims.param_len()];
        let dh = vec![0.0f32; 24];
        let e = st.backward(k, &mut g, InputGrads::none(), OutputGrads::new(&dh), &x, &p).unwrap_err();
        assert!(e.to_string().contains("run forward first"), "{e}");
        st.forward(k, &x, InitState::zero(), &p, seq).unwrap();
        let e = st.backward(k, &mut g, InputGrads::none(), OutputGrads::new(&dh[1..]), &x, &p).unwrap_err();
        assert!(e.to_string().contains("`dh_out`"), "{e}");
        let mut hn = vec![0.0f32; 16];
        let mut cn = vec![0.0f32; 15];
        assert!(st.final_state(&mut hn, &mut cn).unwrap_err().to_string().contains("`c_n`"));
    }

    /// The map between layers: the identity gives the plain pass's bits
    /// (forward and backward); a map that zeroes layer 0's output leaves
    /// layer 1 reading zeros, so the gradient reaches neither layer 0's
    /// weights nor `x`, while layer 0's own output is kept unmapped; a
    /// backward must be given a map exactly when its forward had one.
    #[test]
    fn the_map_between_layers_is_applied_and_transposed() {
        let k = dram_kernels::kernels();
        let dims = StackDims::new(2, 3, 2).unwrap();
        let c = Case::random(7, 2, 3, 2, 2, 5, false);
        let p: Vec<f32> = c.params.iter().map(|&v| v as f32).collect();
        let x: Vec<f32> = c.x.iter().map(|&v| v as f32).collect();
        let seq = SeqDims::new(2, 5);
        let dh: Vec<f32> = (0..30).map(|i| (i as f32 * 0.37).sin()).collect();
        let run = |map: Option<Between<'_>>| {
            let mut st = LstmStack::new(dims);
            let out = st.forward_with(k, &x, InitState::zero(), &p, seq, map).unwrap().to_vec();
            let below = st.layer_output(0).unwrap().to_vec();
            let (mut g, mut dx) = (vec![0.0f32; dims.param_len()], vec![0.0f32; x.len()]);
            let di = InputGrads { dx: Some(&mut dx), dh0: None, dc0: None };
            st.backward_with(k, &mut g, di, OutputGrads::new(&dh), &x, &p, map).unwrap();
            (out, below, g, dx)
        };
        let plain = run(None);
        let id: Between<'_> = &|_, _| {};
        assert_eq!(run(Some(id)), plain);
        let zero: Between<'_> = &|l, v| {
            assert_eq!(l, 0);
            v.fill(0.0)
        };
        let (out, below, g, dx) = run(Some(zero));
        assert_ne!(out, plain.0);
        assert_eq!(below, plain.1, "layer 0's own output is not mapped");
        let l0 = dims.layer_offset(1).unwrap();
        assert!(g[..l0].iter().chain(&dx).all(|&v| v == 0.0), "the gradient crossed a zero map");
        assert!(g[l0..].iter().any(|&v| v != 0.0));
        let mut st = LstmStack::new(dims);
        st.forward_with(k, &x, InitState::zero(), &p, seq, Some(id)).unwrap();
        let mut g = vec![0.0f32; dims.param_len()];
        let e = st.backward(k, &mut g, InputGrads::none(), OutputGrads::new(&dh), &x, &p).unwrap_err();
        assert!(e.to_string().contains("the map between layers"), "{e}");
        st.forward(k, &x, InitState::zero(), &p, seq).unwrap();
        let e = st.backward_with(k, &mut g, InputGrads::none(), OutputGrads::new(&dh), &x, &p, Some(id)).unwrap_err();
        assert!(e.to_string().contains("the map between layers"), "{e}");
    }

    /// A batch of 8 sequences, more than one 6-row microkernel block of the
    /// per-step products (`gemm_packed_strided` over the batch's rows at
    /// stride `T*4H`), matches the reference on every tier: the property's
    /// batches (at most 3) fit in one block, and a kernel whose later
    /// blocks read the wrong rows passed every test of this crate.
    #[test]
    fn batch_beyond_one_microkernel_block_matches_the_reference() {
        let c = Case::random(12, 5, 7, 2, 8, 4, true);
        for k in Kernels::all_supported() {
            opt_vs_ref(&c, &k).unwrap();
        }
    }

    /// A stack reused for a second step (forward and backward again, as a
    /// trainer does every batch) gives the same gradients as the first step,
    /// bit for bit, on every tier: the gradient handed down between layers
    /// starts from zero each time (every other check ran one backward per
    /// stack, where that buffer starts empty).
    #[test]
    fn a_reused_stack_gives_the_same_gradients() {
        let c = Case::random(8, 3, 5, 3, 2, 4, true);
        let f = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
        let (p, x, h0, c0, dh) = (f(&c.params), f(&c.x), f(&c.h0), f(&c.c0), f(&c.w_out));
        for k in Kernels::all_supported() {
            let mut st = LstmStack::new(c.dims);
            let mut step = || {
                st.forward(&k, &x, InitState::new(&h0, &c0), &p, c.seq).unwrap();
                let (mut g, mut dx) = (vec![0.0f32; p.len()], vec![0.0f32; x.len()]);
                let (mut dh0, mut dc0) = (vec![0.0f32; h0.len()], vec![0.0f32; c0.len()]);
                let di = InputGrads { dx: Some(&mut dx), dh0: Some(&mut dh0), dc0: Some(&mut dc0) };
                st.backward(&k, &mut g, di, OutputGrads::new(&dh), &x, &p).unwrap();
                (g, dx, dh0, dc0)
            };
            let first = step();
            assert!(first.0.iter().any(|&v| v != 0.0));
            assert_eq!(step(), first, "{}", k.tier());
        }
    }

    #[test]
    fn final_state_is_the_last_frame_of_every_layer() {
        let k = dram_kernels::kernels();
        let dims = StackDims::new(2, 3, 2).unwrap();
        let mut st = LstmStack::new(dims);
        let c = Case::random(5, 2, 3, 2, 2, 4, false);
        let p: Vec<f32> = c.params.iter().map(|&v| v as f32).collect();
        let x: Vec<f32> = c.x.iter().map(|&v| v as f32).collect();
        st.forward(k, &x, InitState::zero(), &p, SeqDims::new(2, 4)).unwrap();
        let (mut hn, mut cn) = (vec![0.0f32; 12], vec![0.0f32; 12]);
        st.final_state(&mut hn, &mut cn).unwrap();
        for l in 0..2 {
            let out = st.layer_output(l).unwrap();
            let cc = st.cache(l).unwrap().c();
            for b in 0..2 {
                let last = (b * 4 + 3) * 3;
                assert_eq!(&hn[(l * 2 + b) * 3..][..3], &out[last..last + 3]);
                assert_eq!(&cn[(l * 2 + b) * 3..][..3], &cc[last..last + 3]);
            }
        }
        assert_eq!(st.output(), st.layer_output(1).unwrap());
    }

    /// The paper's dyadic shape (d_in = 121, H = 128, 2 layers) with
    /// PyTorch's initialisation scale, a few frames: the gemm blocking paths
    /// of the real sizes, forward and backward, on every tier.
    #[test]
    fn paper_sized_stack_matches_the_reference_on_every_tier() {
        let mut c = Case::random(31, 121, 128, 2, 2, 6, true);
        let scale = 1.0 / (128f64.sqrt() * 0.6);
        c.params.iter_mut().for_each(|v| *v *= scale);
        for k in Kernels::all_supported() {
            opt_vs_ref(&c, &k).unwrap();
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(512))]
        /// The optimised f32 stack (forward: output and final state;
        /// backward: every parameter gradient, dx, dh0, dc0) against the f64
        /// reference, on every tier the CPU supports.
        #[test]
        fn stack_matches_f64_reference_on_every_tier(
            din in 1usize..12, hs in 1usize..19, layers in 1usize..4, b in 0usize..4, t in 0usize..10,
            given in any::<bool>(), seed in any::<u64>(),
        ) {
            let c = Case::random(seed, din, hs, layers, b, t, given);
            for k in Kernels::all_supported() {
                opt_vs_ref(&c, &k).map_err(TestCaseError::fail)?;
            }
        }
    }
}
