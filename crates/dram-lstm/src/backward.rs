//! The optimised BPTT backward of one layer ([`backward`]) and its reusable
//! scratch ([`LstmWorkspace`]).
//!
//! With `a` the activated gates and `d*` gradients of the loss, per frame
//! from `t = T-1` down to `0` (`dh` carries `dW_hh`-products from `t+1`,
//! `dc` the cell gradient; both start at `dh_last`, `dc_last` or zero):
//!
//! ```text
//! dh_t  = dh_out[t] + dh                       tc = tanh(c_t)
//! dc_t  = dc + dh_t * o * (1 - tc^2)
//! dA_i  = dc_t * g * i (1 - i)                 dA_f = dc_t * c_{t-1} * f (1 - f)
//! dA_g  = dc_t * i * (1 - g^2)                 dA_o = dh_t * tc * o (1 - o)
//! dc    = dc_t * f                             dh   = dA_t . W_hh      (one gemm per step)
//! ```
//!
//! The gate gradients `dA` of all frames are kept in the workspace, so the
//! parameter and input gradients are a few large gemms at the end:
//! `dW_ih += dA^T x` and `dx += dA W_ih` over all `B*T` frames, `dW_hh +=
//! dA[b, 1..T]^T h[b, 0..T-1]` per sequence (plus `dA[:, 0]^T h0` when an
//! initial state was given), `db_ih += sum dA`, `db_hh += sum dA`.
//! Finally `dh0 += dh` and `dc0 += dc`.

use crate::cache::{LstmCache, check_backward, resize};
use crate::mutation::{Mutation, on};
use crate::views::{InputGrads, LstmGrads, LstmParams, OutputGrads};
use dram_kernels::{Kernels, MatMut, MatRef, PackedDims, ShapeError};

/// Scratch of [`backward`], reused across calls: after the first call at
/// the largest shape, backward passes allocate nothing.
#[derive(Debug, Clone, Default)]
pub struct LstmWorkspace {
    /// Gate pre-activation gradients `[B, T, 4H]`.
    dgates: Vec<f32>,
    /// The recurrent `dh` carried from `t+1` `[B, H]`.
    dh: Vec<f32>,
    /// The cell gradient carried from `t+1` `[B, H]`.
    dc: Vec<f32>,
    /// `tanh(c_t)` of every frame `[B, T, H]`.
    tc: Vec<f32>,
    /// The bias gradient of this pass `[4H]`.
    db: Vec<f32>,
}

impl LstmWorkspace {
    /// An empty workspace.
    pub fn new() -> Self {
        Self::default()
    }

    /// The gate pre-activation gradients `dA [B, T, 4H]` of the last pass.
    pub fn dgates(&self) -> &[f32] {
        &self.dgates
    }
}

/// BPTT through the pass held in `cache`, whose input was `x [B, T, d_in]`
/// and output `h_out [B, T, H]` (pass the same buffers back; only their
/// lengths can be checked). Accumulates (`+=`) into `grads` and into each
/// requested input gradient (`dx [B, T, d_in]`, `dh0`, `dc0` `[B, H]`; also
/// meaningful for a zero initial state). `dout.dh_out` is `[B, T, H]`;
/// `dh_last`/`dc_last` `[B, H]` are gradients of the final state. For
/// `T = 0`: `dh0 += dh_last`, `dc0 += dc_last`, nothing else.
pub fn backward(
    k: &Kernels,
    grads: &mut LstmGrads<'_>,
    mut dinput: InputGrads<'_>,
    ws: &mut LstmWorkspace,
    dout: OutputGrads<'_>,
    x: &[f32],
    h_out: &[f32],
    cache: &LstmCache,
    params: LstmParams<'_>,
) -> Result<(), ShapeError> {
    let s = check_backward("lstm_backward", grads, &dinput, &dout, x, h_out, cache, &params)?;
    let (hs, g4, din, tt, nb) = (s.h, s.g, s.din, s.t, s.b);
    resize(&mut ws.dgates, s.gates);
    resize(&mut ws.dh, s.state);
    resize(&mut ws.dc, s.state);
    resize(&mut ws.tc, s.out);
    resize(&mut ws.db, g4);
    let LstmWorkspace { dgates, dh, dc, tc, db } = ws;
    match dout.dh_last {
        Some(v) => dh.copy_from_slice(v),
        None => dh.fill(0.0),
    }
    match dout.dc_last {
        Some(v) => dc.copy_from_slice(v),
        None => dc.fill(0.0),
    }
    if s.state == 0 {
        return Ok(());
    }
    // tanh(c_t) of every frame, in one vector call.
    tc.copy_from_slice(&cache.c);
    if !on(Mutation::CellTanhDerivative) {
        k.tanh(tc);
    }
    MatRef::new(params.w_hh, g4, hs)?; // shape check of W_hh
    for t in (0..tt).rev() {
        for b in 0..nb {
            let f = b * tt + t;
            let fr = f * hs..(f + 1) * hs;
            let c_prev = if t == 0 { &cache.c0[b * hs..(b + 1) * hs] } else { &cache.c[(f - 1) * hs..f * hs] };
            let c_f = if on(Mutation::ForgetUsesCurrentCell) { &cache.c[fr.clone()] } else { c_prev };
            let keep_f = !(t == 0 && on(Mutation::Dc0MissesForgetGate));
            pointwise(
                &mut dgates[f * g4..(f + 1) * g4],
                &mut dc[b * hs..(b + 1) * hs],
                &dout.dh_out[fr.clone()],
                &dh[b * hs..(b + 1) * hs],
                &cache.gates[f * g4..(f + 1) * g4],
                &tc[fr.clone()],
                &cache.c[fr],
                c_f,
                keep_f,
            );
        }
        // dh = da_t . W_hh, reading this step's gate-gradient rows in place.
        let dims = PackedDims { n: nb, k: g4, m: hs };
        if t > 0 {
            if on(Mutation::NoRecurrentDh) {
                dh.fill(0.0);
            } else {
                k.gemm_packed_strided(0.0, dh, hs, &dgates[t * g4..], tt * g4, params.w_hh, dims)?;
            }
        } else if let Some(dh0) = dinput.dh0.as_deref_mut() {
            k.gemm_packed_strided(1.0, dh0, hs, &dgates[t * g4..], tt * g4, params.w_hh, dims)?;
            if on(Mutation::Dh0IgnoresOGate) {
                let da_o = MatRef::strided(&dgates[3 * hs..], nb, hs, tt * g4, 1)?;
                let w_o = MatRef::new(&params.w_hh[3 * hs * hs..], hs, hs)?;
                k.gemm(-1.0, da_o, w_o, 1.0, MatMut::new(dh0, nb, hs)?)?;
            }
        }
    }
    if tt == 0 {
        // The final state is the initial state: pass its gradient through.
        if let Some(dh0) = dinput.dh0.as_deref_mut() {
            k.axpy(1.0, dh, dh0)?;
        }
    }
    if let Some(dc0) = dinput.dc0.as_deref_mut() {
        k.axpy(1.0, dc, dc0)?;
    }
    if tt == 0 {
        return Ok(());
    }
    // Biases: the same sum for both.
    db.fill(0.0);
    for row in dgates.chunks_exact(g4) {
        k.axpy(1.0, row, db)?;
    }
    k.axpy(1.0, db, grads.db_ih)?;
    if on(Mutation::DbIhSkipsLastFrame) {
        for b in 0..nb {
            let f = b * tt + tt - 1;
            k.axpy(-1.0, &dgates[f * g4..(f + 1) * g4], grads.db_ih)?;
        }
    }
    if on(Mutation::DbHhOverwrites) {
        grads.db_hh.copy_from_slice(db);
    } else {
        k.axpy(1.0, db, grads.db_hh)?;
    }
    // dW_ih += dA^T x over all frames.
    let da_all = MatRef::new(dgates, s.bt, g4)?;
    let x_all = MatRef::new(x, s.bt, din)?;
    k.gemm(1.0, da_all.t(), x_all, 1.0, MatMut::new(grads.dw_ih, g4, din)?)?;
    if on(Mutation::DwIhSkipsFirstFrame) {
        let da0 = MatRef::strided(dgates, nb, g4, tt * g4, 1)?;
        let x0 = MatRef::strided(x, nb, din, tt * din, 1)?;
        k.gemm(-1.0, da0.t(), x0, 1.0, MatMut::new(grads.dw_ih, g4, din)?)?;
    }
    // dW_hh += dA[b, t]^T h[b, t-1], with h[b, -1] = h0.
    let shift = usize::from(!on(Mutation::DwHhUsesCurrentH));
    for b in 0..nb {
        let n = tt - shift;
        if n == 0 {
            continue;
        }
        let da_b = MatRef::new(&dgates[(b * tt + shift) * g4..(b * tt + tt) * g4], n, g4)?;
        let h_b = MatRef::new(&h_out[b * tt * hs..(b * tt + n) * hs], n, hs)?;
        k.gemm(1.0, da_b.t(), h_b, 1.0, MatMut::new(grads.dw_hh, g4, hs)?)?;
    }
    if cache.h0_given && shift == 1 {
        let da0 = MatRef::strided(dgates, nb, g4, tt * g4, 1)?;
        let h0 = MatRef::new(&cache.h0, nb, hs)?;
        k.gemm(1.0, da0.t(), h0, 1.0, MatMut::new(grads.dw_hh, g4, hs)?)?;
    }
    // dx += dA W_ih over all frames.
    if let Some(dx) = dinput.dx.as_deref_mut() {
        let w_ih = MatRef::new(params.w_ih, g4, din)?;
        k.gemm(1.0, da_all, w_ih, 1.0, MatMut::new(dx, s.bt, din)?)?;
        if on(Mutation::DxIgnoresGGate) {
            let da_g = MatRef::strided(&dgates[2 * hs..], s.bt, hs, g4, 1)?;
            let w_g = MatRef::new(&params.w_ih[2 * hs * din..3 * hs * din], hs, din)?;
            k.gemm(-1.0, da_g, w_g, 1.0, MatMut::new(dx, s.bt, din)?)?;
        }
    }
    Ok(())
}

/// The pointwise BPTT of one frame: writes the gate gradients `da [4H]`
/// and turns the carried `dc [H]` into `dc_{t-1}`, from the output gradient
/// `dho`, the recurrent `dhr`, the activated gates `a [4H]`, `tc = tanh(c_t)`,
/// `c_t` (for a mutation only) and `c_f = c_{t-1}`. All slices are re-cut
/// to their exact lengths so the loop runs without bounds checks.
#[inline(always)]
fn pointwise(
    da: &mut [f32],
    dc: &mut [f32],
    dho: &[f32],
    dhr: &[f32],
    a: &[f32],
    tc: &[f32],
    c_t: &[f32],
    c_f: &[f32],
    keep_f: bool,
) {
    let hs = dc.len();
    let (di, rest) = da.split_at_mut(hs);
    let (df, rest) = rest.split_at_mut(hs);
    let (dg, dox) = rest.split_at_mut(hs);
    let (di, df, dg, dox) = (&mut di[..hs], &mut df[..hs], &mut dg[..hs], &mut dox[..hs]);
    let (ai, af, ag, ao) = (&a[..hs], &a[hs..2 * hs], &a[2 * hs..3 * hs], &a[3 * hs..4 * hs]);
    let (dho, dhr, tc, c_t, c_f) = (&dho[..hs], &dhr[..hs], &tc[..hs], &c_t[..hs], &c_f[..hs]);
    let mutated = on(Mutation::CellTanhDerivative);
    for j in 0..hs {
        let (i, fg, g, o) = (ai[j], af[j], ag[j], ao[j]);
        // Under the cell-derivative mutation `tc` holds `c`, so `1 - tc^2`
        // is the bug; the output gate keeps the true tanh.
        let tcj = tc[j];
        let tco = if mutated { c_t[j].tanh() } else { tcj };
        let dht = dho[j] + dhr[j];
        let dct = dc[j] + dht * o * (1.0 - tcj * tcj);
        di[j] = dct * g * i * (1.0 - i);
        df[j] = dct * c_f[j] * fg * (1.0 - fg);
        dg[j] = dct * i * (1.0 - g * g);
        dox[j] = dht * tco * o * (1.0 - o);
        dc[j] = if keep_f { dct * fg } else { dct };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dims::{LstmDims, SeqDims};
    use crate::forward::forward;
    use crate::reference;
    use crate::views::InitState;
    use dram_testing::{Rng, check_close};

    struct Run {
        d: LstmDims,
        p: Vec<f32>,
        x: Vec<f32>,
        h: Vec<f32>,
        cache: LstmCache,
        dout: Vec<f32>,
    }

    fn run(k: &Kernels, din: usize, hs: usize, b: usize, t: usize, seed: u64) -> Run {
        let d = LstmDims::new(din, hs).unwrap();
        let mut rng = Rng::new(seed);
        let p = rng.vec_f32(d.param_len(), -0.5, 0.5);
        let x = rng.vec_f32(b * t * din, -1.0, 1.0);
        let dout = rng.vec_f32(b * t * hs, -1.0, 1.0);
        let seq = SeqDims::new(b, t);
        let mut h = vec![0.0; b * t * hs];
        let mut cache = LstmCache::new();
        forward(k, &mut h, &mut cache, &x, InitState::zero(), LstmParams::from_flat(d, &p).unwrap(), seq).unwrap();
        Run { d, p, x, h, cache, dout }
    }

    fn grads_of(k: &Kernels, r: &Run, g: &mut [f32], dx: &mut [f32], ws: &mut LstmWorkspace) {
        let mut gr = LstmGrads::from_flat(r.d, g).unwrap();
        let di = InputGrads { dx: Some(dx), dh0: None, dc0: None };
        let params = LstmParams::from_flat(r.d, &r.p).unwrap();
        backward(k, &mut gr, di, ws, OutputGrads::new(&r.dout), &r.x, &r.h, &r.cache, params).unwrap();
    }

    /// Repeated backward passes from the same start agree bit for bit, and
    /// a second pass adds the same gradient again (`+=`).
    #[test]
    fn backward_is_deterministic_and_accumulates() {
        for k in Kernels::all_supported() {
            let r = run(&k, 5, 7, 3, 6, 3);
            let mut ws = LstmWorkspace::new();
            let n = r.d.param_len();
            let (mut g1, mut dx1) = (vec![0.0f32; n], vec![0.0f32; r.x.len()]);
            let (mut g2, mut dx2) = (vec![0.0f32; n], vec![0.0f32; r.x.len()]);
            grads_of(&k, &r, &mut g1, &mut dx1, &mut ws);
            grads_of(&k, &r, &mut g2, &mut dx2, &mut LstmWorkspace::new());
            assert_eq!(g1, g2, "{}", k.tier());
            assert_eq!(dx1, dx2, "{}", k.tier());
            let twice: Vec<f64> = g1.iter().map(|&v| 2.0 * v as f64).collect();
            grads_of(&k, &r, &mut g1, &mut dx1, &mut ws);
            check_close(&format!("{} 2g", k.tier()), &g1, &twice, 1e-6, 1e-5).unwrap();
            assert!(g1.iter().any(|&v| v != 0.0));
        }
    }

    /// The workspace and cache stop growing after the first pass at the
    /// largest shape (no allocation per call after warm-up).
    #[test]
    fn workspace_is_reused() {
        let k = dram_kernels::kernels();
        let r = run(k, 4, 6, 2, 9, 5);
        let mut ws = LstmWorkspace::new();
        let (mut g, mut dx) = (vec![0.0f32; r.d.param_len()], vec![0.0f32; r.x.len()]);
        grads_of(k, &r, &mut g, &mut dx, &mut ws);
        let cap = ws.dgates.capacity();
        let ptr = ws.dgates.as_ptr();
        let small = run(k, 4, 6, 1, 3, 6);
        let (mut g, mut dx) = (vec![0.0f32; small.d.param_len()], vec![0.0f32; small.x.len()]);
        grads_of(k, &small, &mut g, &mut dx, &mut ws);
        grads_of(k, &r, &mut vec![0.0; r.d.param_len()], &mut vec![0.0; r.x.len()], &mut ws);
        assert_eq!((ws.dgates.capacity(), ws.dgates.as_ptr()), (cap, ptr));
    }

    /// `T = 0`: the final state is the initial state, so its gradient
    /// passes straight through; nothing else changes.
    #[test]
    fn empty_sequences_pass_the_final_state_gradient_through() {
        for k in Kernels::all_supported() {
            let r = run(&k, 3, 2, 2, 0, 1);
            let mut g = vec![0.5f32; r.d.param_len()];
            let (mut dh0, mut dc0) = (vec![1.0f32; 4], vec![-1.0f32; 4]);
            let (dhl, dcl) = ([1.0f32, 2.0, 3.0, 4.0], [5.0f32, 6.0, 7.0, 8.0]);
            let mut gr = LstmGrads::from_flat(r.d, &mut g).unwrap();
            let di = InputGrads { dx: Some(&mut []), dh0: Some(&mut dh0), dc0: Some(&mut dc0) };
            let dout = OutputGrads { dh_out: &[], dh_last: Some(&dhl), dc_last: Some(&dcl) };
            let params = LstmParams::from_flat(r.d, &r.p).unwrap();
            backward(&k, &mut gr, di, &mut LstmWorkspace::new(), dout, &[], &[], &r.cache, params).unwrap();
            assert_eq!(dh0, [2.0, 3.0, 4.0, 5.0]);
            assert_eq!(dc0, [4.0, 5.0, 6.0, 7.0]);
            assert!(g.iter().all(|&v| v == 0.5));
        }
    }

    #[test]
    fn backward_errors_name_the_argument() {
        let k = dram_kernels::kernels();
        let r = run(k, 3, 2, 2, 4, 1);
        let params = LstmParams::from_flat(r.d, &r.p).unwrap();
        let mut ws = LstmWorkspace::new();
        let mut g = vec![0.0f32; r.d.param_len()];
        let mut gr = LstmGrads::from_flat(r.d, &mut g).unwrap();
        let e = backward(
            k,
            &mut gr,
            InputGrads::none(),
            &mut ws,
            OutputGrads::new(&r.dout[1..]),
            &r.x,
            &r.h,
            &r.cache,
            params,
        )
        .unwrap_err();
        assert!(e.to_string().contains("`dh_out`"), "{e}");
        let mut dx = vec![0.0f32; 5];
        let di = InputGrads { dx: Some(&mut dx), dh0: None, dc0: None };
        let e = backward(k, &mut gr, di, &mut ws, OutputGrads::new(&r.dout), &r.x, &r.h, &r.cache, params).unwrap_err();
        assert!(e.to_string().contains("`dx` has 5 elements, expected 24"), "{e}");
        let fresh = LstmCache::new();
        let e =
            backward(k, &mut gr, InputGrads::none(), &mut ws, OutputGrads::new(&r.dout), &r.x, &r.h, &fresh, params)
                .unwrap_err();
        assert!(e.to_string().contains("run forward first"), "{e}");
        let other = LstmDims::new(4, 2).unwrap();
        let p2 = vec![0.0f32; other.param_len()];
        let mut g2 = vec![0.0f32; other.param_len()];
        let mut gr2 = LstmGrads::from_flat(other, &mut g2).unwrap();
        let e = backward(
            k,
            &mut gr2,
            InputGrads::none(),
            &mut ws,
            OutputGrads::new(&r.dout),
            &r.x,
            &r.h,
            &r.cache,
            LstmParams::from_flat(other, &p2).unwrap(),
        )
        .unwrap_err();
        assert!(e.to_string().contains("cache.dims.input"), "{e}");
    }

    /// H = 1, d_in = 1, T = 1, zero weights and biases, x = 3, c0 = 2,
    /// loss = h_1: by hand, i = f = o = 1/2, g = 0, c_1 = 1, h_1 = tanh(1)/2,
    /// dc = (1 - tanh(1)^2)/2 and the pre-activation gradients are
    /// dA = [0, dc/2, dc/2, tanh(1)/4].
    #[test]
    fn one_unit_gradients_by_hand_on_every_tier() {
        let d = LstmDims::new(1, 1).unwrap();
        let p = [0.0f32; 16];
        let (x, h0, c0) = ([3.0f32], [0.0f32], [2.0f32]);
        let t1 = 1f64.tanh();
        let dc = 0.5 * (1.0 - t1 * t1);
        let da = [0.0, 0.5 * dc, 0.5 * dc, 0.25 * t1];
        let mut want = vec![0.0f64; 16];
        for r in 0..4 {
            want[r] = da[r] * 3.0; // dW_ih = dA x
            want[4 + r] = 0.0; // dW_hh = dA h0 = 0
            want[8 + r] = da[r];
            want[12 + r] = da[r];
        }
        let ref_case = |w: &mut [f64], dx: &mut [f64], dh0: &mut [f64], dc0: &mut [f64]| {
            let p64 = [0.0f64; 16];
            let params = LstmParams::from_flat(d, &p64).unwrap();
            let mut cache = LstmCache::new();
            let mut h = [0.0f64];
            let init = InitState::new(&[0.0f64][..], &[2.0f64][..]);
            reference::forward(&mut h, &mut cache, &[3.0], init, params, SeqDims::new(1, 1)).unwrap();
            assert_eq!(h[0], 0.5 * t1);
            let mut g = LstmGrads::from_flat(d, w).unwrap();
            let di = InputGrads { dx: Some(dx), dh0: Some(dh0), dc0: Some(dc0) };
            reference::backward(&mut g, di, OutputGrads::new(&[1.0]), &[3.0], &h, &cache, params).unwrap();
        };
        let (mut w, mut dx, mut dh0, mut dc0) = (vec![0.0f64; 16], [0.0f64], [0.0f64], [0.0f64]);
        ref_case(&mut w, &mut dx, &mut dh0, &mut dc0);
        check_close("ref grads", &w, &want, 1e-15, 1e-14).unwrap();
        assert_eq!((dx[0], dh0[0]), (0.0, 0.0));
        check_close("ref dc0", &dc0, &[0.5 * dc], 1e-16, 1e-14).unwrap();
        for k in Kernels::all_supported() {
            let params = LstmParams::from_flat(d, &p).unwrap();
            let mut cache = LstmCache::new();
            let mut h = [0.0f32];
            forward(&k, &mut h, &mut cache, &x, InitState::new(&h0, &c0), params, SeqDims::new(1, 1)).unwrap();
            let mut g = vec![0.0f32; 16];
            let (mut dx, mut dh0, mut dc0) = ([0.0f32], [0.0f32], [0.0f32]);
            let mut gr = LstmGrads::from_flat(d, &mut g).unwrap();
            let di = InputGrads { dx: Some(&mut dx), dh0: Some(&mut dh0), dc0: Some(&mut dc0) };
            backward(&k, &mut gr, di, &mut LstmWorkspace::new(), OutputGrads::new(&[1.0]), &x, &h, &cache, params)
                .unwrap();
            check_close(&format!("{} grads", k.tier()), &g, &want, 1e-6, 1e-5).unwrap();
            check_close(&format!("{} dc0", k.tier()), &dc0, &[0.5 * dc], 1e-7, 1e-5).unwrap();
            assert_eq!((dx[0], dh0[0]), (0.0, 0.0), "{}", k.tier());
        }
    }
}
