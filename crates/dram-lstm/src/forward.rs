//! The optimised sequence forward of one layer over a batch ([`forward`]).
//!
//! ```text
//! gates[B*T, 4H] = x[B*T, d_in] . W_ih^T + (b_ih + b_hh)      one gemm, all frames
//! for t in 0..T:
//!     gates[:, t, :] += h[:, t-1, :] . W_hh^T                 one gemm per step (h_{-1} = h0)
//!     for b: lstm_cell_forward(gates[b, t], c[b, t-1], c[b, t], h[b, t])
//! ```
//!
//! The per-step gemm reads `h[:, t-1, :]` and writes `gates[:, t, :]` as
//! batch-strided views (row stride `T*H` and `T*4H`), so no activation is
//! copied. `W_hh` is transposed once per call into the cache's scratch, so
//! that the gemm's packing of its large operand is a row copy (with the
//! transposed view it is an element-wise gather, a large share of each small
//! step). With a zero initial state the step-0 gemm is skipped.

use crate::cache::{LstmCache, check_forward};
use crate::dims::SeqDims;
use crate::views::{InitState, LstmParams};
use dram_kernels::{Kernels, MatMut, MatRef, PackedDims, ShapeError};

/// Runs one layer over `B` sequences: reads `x [B, T, d_in]` and the
/// optional initial state (`h0`, `c0` `[B, H]`, zeros if `None`), writes
/// `h_out [B, T, H]` (not read: its old contents are irrelevant) and fills
/// `cache` for [`crate::backward`]. `T = 0` or `B = 0` is valid and writes
/// nothing; the cache then records the empty pass.
pub fn forward(
    k: &Kernels,
    h_out: &mut [f32],
    cache: &mut LstmCache,
    x: &[f32],
    init: InitState<'_>,
    params: LstmParams<'_>,
    seq: SeqDims,
) -> Result<(), ShapeError> {
    let s = check_forward("lstm_forward", h_out.len(), x.len(), &init, &params, seq)?;
    cache.prepare(params.dims, seq, &s, init);
    if s.bt == 0 || s.h == 0 {
        return Ok(());
    }
    let (hs, g4, din, tt) = (s.h, s.g, s.din, s.t);
    let LstmCache { gates, c, h0, c0, h0_given, w_hh_t, .. } = cache;
    // Input projections of every frame, biases folded in.
    for row in gates.chunks_exact_mut(g4) {
        for ((v, &bi), &bh) in row.iter_mut().zip(params.b_ih).zip(params.b_hh) {
            *v = bi + bh;
        }
    }
    k.gemm(
        1.0,
        MatRef::new(x, s.bt, din)?,
        MatRef::new(params.w_ih, g4, din)?.t(),
        1.0,
        MatMut::new(gates, s.bt, g4)?,
    )?;
    // W_hh^T [H, 4H] row-major, the layout the packed kernel streams.
    for (r, row) in params.w_hh.chunks_exact(hs).enumerate() {
        for (j, &w) in row.iter().enumerate() {
            w_hh_t[j * g4 + r] = w;
        }
    }
    // The recurrent product of each step reads the previous step's rows in
    // place (row stride T*H) and adds into this step's gate rows (stride
    // T*4H) with the packed, allocation-free kernel: no per-step packing.
    let dims = PackedDims { n: s.b, k: hs, m: g4 };
    for t in 0..tt {
        if t > 0 {
            k.gemm_packed_strided(1.0, &mut gates[t * g4..], tt * g4, &h_out[(t - 1) * hs..], tt * hs, w_hh_t, dims)?;
        } else if *h0_given {
            k.gemm_packed_strided(1.0, &mut gates[..], tt * g4, h0, hs, w_hh_t, dims)?;
        }
        for b in 0..s.b {
            let f = b * tt + t;
            let g = &mut gates[f * g4..(f + 1) * g4];
            let h = &mut h_out[f * hs..(f + 1) * hs];
            if t == 0 {
                k.lstm_cell_forward(g, &c0[b * hs..(b + 1) * hs], &mut c[f * hs..(f + 1) * hs], h)?;
            } else {
                let (done, cur) = c.split_at_mut(f * hs);
                k.lstm_cell_forward(g, &done[(f - 1) * hs..], &mut cur[..hs], h)?;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dims::LstmDims;
    use crate::reference;
    use dram_testing::{Rng, check_close};
    use proptest::prelude::*;

    fn to64(v: &[f32]) -> Vec<f64> {
        v.iter().map(|&x| x as f64).collect()
    }

    /// Zero weights and biases: every pre-activation is 0, so i = f = o =
    /// 1/2 and g = 0; c_t = c_{t-1} / 2 and h_t = tanh(c_t) / 2, exactly.
    #[test]
    fn zero_weights_halve_the_cell_state() {
        let d = LstmDims::new(2, 3).unwrap();
        let p = vec![0.0f32; d.param_len()];
        let x: Vec<f32> = (0..2 * 2 * 2).map(|v| v as f32).collect();
        let c0 = [4.0f32, -8.0, 2.0, 1.0, 0.0, -2.0];
        let h0 = [9.0f32; 6];
        for k in Kernels::all_supported() {
            let mut h = vec![f32::NAN; 2 * 2 * 3];
            let mut cache = LstmCache::new();
            let params = LstmParams::from_flat(d, &p).unwrap();
            forward(&k, &mut h, &mut cache, &x, InitState::new(&h0, &c0), params, SeqDims::new(2, 2)).unwrap();
            let want_c = [2.0f32, -4.0, 1.0, 1.0, -2.0, 0.5, 0.5, 0.0, -1.0, 0.25, 0.0, -0.5];
            assert_eq!(cache.c(), &want_c, "{}", k.tier());
            let want_h: Vec<f64> = want_c.iter().map(|&c| 0.5 * (c as f64).tanh()).collect();
            check_close(&format!("{} h", k.tier()), &h, &want_h, 2e-7, 1e-6).unwrap();
            for frame in cache.gates().chunks(12) {
                assert_eq!(frame, &[0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.0, 0.0, 0.0, 0.5, 0.5, 0.5]);
            }
        }
    }

    /// H = 1, d_in = 1, one frame with integer weights: the pre-activations
    /// are small integers and the output follows from the formulas by hand.
    #[test]
    fn one_unit_one_frame_by_hand() {
        let d = LstmDims::new(1, 1).unwrap();
        // w_ih = [1, -1, 2, 0], w_hh = [0, 1, 1, -1], b_ih = [0, 0, 0, 1], b_hh = [1, 0, -1, 0]
        let p = [1.0f32, -1.0, 2.0, 0.0, 0.0, 1.0, 1.0, -1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, -1.0, 0.0];
        let (x, h0, c0) = ([2.0f32], [3.0f32], [-1.0f32]);
        // a_i = 2 + 1 = 3, a_f = -2 + 3 = 1, a_g = 4 + 3 - 1 = 6, a_o = -3 + 1 = -2.
        let sig = |v: f64| 1.0 / (1.0 + (-v).exp());
        let c = -sig(1.0) + sig(3.0) * 6f64.tanh(); // f c0 + i g with c0 = -1
        let h = sig(-2.0) * c.tanh();
        for k in Kernels::all_supported() {
            let mut out = [f32::NAN];
            let mut cache = LstmCache::new();
            let params = LstmParams::from_flat(d, &p).unwrap();
            forward(&k, &mut out, &mut cache, &x, InitState::new(&h0, &c0), params, SeqDims::new(1, 1)).unwrap();
            check_close(&format!("{} h", k.tier()), &out, &[h], 1e-7, 1e-6).unwrap();
            check_close(&format!("{} c", k.tier()), cache.c(), &[c], 1e-7, 1e-6).unwrap();
        }
    }

    #[test]
    fn zero_sizes_are_valid_and_record_the_pass() {
        let k = dram_kernels::kernels();
        for (din, hs, b, t) in [(3, 4, 0, 5), (3, 4, 2, 0), (0, 4, 2, 3), (3, 0, 2, 3)] {
            let d = LstmDims::new(din, hs).unwrap();
            let p = vec![0.5f32; d.param_len()];
            let x = vec![1.0f32; b * t * din];
            let mut h = vec![f32::NAN; b * t * hs];
            let mut cache = LstmCache::new();
            let params = LstmParams::from_flat(d, &p).unwrap();
            forward(k, &mut h, &mut cache, &x, InitState::zero(), params, SeqDims::new(b, t)).unwrap();
            assert!(cache.is_filled());
            assert_eq!(cache.seq(), SeqDims::new(b, t));
            if din == 0 && hs > 0 {
                // No input: only the biases and the recurrence drive the cell.
                assert!(h.iter().all(|v| v.is_finite()));
            }
        }
    }

    #[test]
    fn errors_name_the_argument() {
        let k = dram_kernels::kernels();
        let d = LstmDims::new(3, 2).unwrap();
        let p = vec![0.0f32; d.param_len()];
        let params = LstmParams::from_flat(d, &p).unwrap();
        let mut cache = LstmCache::new();
        let seq = SeqDims::new(2, 4);
        let mut h = vec![0.0f32; 16];
        let e = forward(k, &mut h, &mut cache, &[0.0; 23], InitState::zero(), params, seq).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "lstm_forward", arg: "x", expected: 24, got: 23 });
        let e = forward(k, &mut h[..15], &mut cache, &[0.0; 24], InitState::zero(), params, seq).unwrap_err();
        assert!(e.to_string().contains("`h_out`"), "{e}");
        let init = InitState { h0: None, c0: Some(&[0.0f32; 3][..]) };
        let e = forward(k, &mut h, &mut cache, &[0.0; 24], init, params, seq).unwrap_err();
        assert!(e.to_string().contains("`c0` has 3 elements, expected 4"), "{e}");
        let bad = LstmParams { b_hh: &p[..7], ..params };
        let e = forward(k, &mut h, &mut cache, &[0.0; 24], InitState::zero(), bad, seq).unwrap_err();
        assert!(e.to_string().contains("`b_hh`"), "{e}");
        let e =
            forward(k, &mut h, &mut cache, &[], InitState::zero(), params, SeqDims::new(usize::MAX, 3)).unwrap_err();
        assert!(matches!(e, ShapeError::Overflow { .. }), "{e}");
    }

    #[test]
    fn paper_sized_layer_matches_the_reference_on_every_tier() {
        // H = 128, d_in = 73 (the monadic network): the gemm blocking paths
        // of the real shape, a few frames.
        let d = LstmDims::new(73, 128).unwrap();
        let mut rng = Rng::new(77);
        let bound = 1.0 / (128f32).sqrt();
        let p = rng.vec_f32(d.param_len(), -bound, bound);
        let seq = SeqDims::new(3, 5);
        let x = rng.vec_f32(3 * 5 * 73, -1.0, 1.0);
        let (p64, x64) = (to64(&p), to64(&x));
        let mut want = vec![0.0f64; 3 * 5 * 128];
        let mut c64 = LstmCache::new();
        reference::forward(&mut want, &mut c64, &x64, InitState::zero(), LstmParams::from_flat(d, &p64).unwrap(), seq)
            .unwrap();
        for k in Kernels::all_supported() {
            let mut h = vec![f32::NAN; want.len()];
            let mut cache = LstmCache::new();
            forward(&k, &mut h, &mut cache, &x, InitState::zero(), LstmParams::from_flat(d, &p).unwrap(), seq).unwrap();
            check_close(&format!("{} h", k.tier()), &h, &want, 1e-5, 1e-4).unwrap();
            check_close(&format!("{} c", k.tier()), cache.c(), c64.c(), 1e-5, 1e-4).unwrap();
            check_close(&format!("{} gates", k.tier()), cache.gates(), c64.gates(), 1e-5, 1e-4).unwrap();
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(512))]
        /// The optimised layer forward against the f64 reference on every
        /// tier, at shapes that cover every SIMD tail (H up to 20 -> 4H up
        /// to 80), with and without initial state.
        #[test]
        fn forward_matches_f64_reference_on_every_tier(
            din in 0usize..12, hs in 1usize..21, b in 0usize..4, t in 0usize..9,
            given in any::<bool>(), seed in any::<u64>(),
        ) {
            let d = LstmDims::new(din, hs).unwrap();
            let mut rng = Rng::new(seed);
            let p = rng.vec_f32(d.param_len(), -0.6, 0.6);
            let x = rng.vec_f32(b * t * din, -1.5, 1.5);
            let h0 = rng.vec_f32(b * hs, -1.0, 1.0);
            let c0 = rng.vec_f32(b * hs, -2.0, 2.0);
            let seq = SeqDims::new(b, t);
            let (p64, x64, h064, c064) = (to64(&p), to64(&x), to64(&h0), to64(&c0));
            let init64 = if given { InitState::new(&h064[..], &c064[..]) } else { InitState::zero() };
            let init = if given { InitState::new(&h0[..], &c0[..]) } else { InitState::zero() };
            let mut want = vec![0.0f64; b * t * hs];
            let mut c64 = LstmCache::new();
            reference::forward(&mut want, &mut c64, &x64, init64, LstmParams::from_flat(d, &p64).unwrap(), seq).unwrap();
            for k in Kernels::all_supported() {
                let mut h = vec![f32::NAN; want.len()];
                let mut cache = LstmCache::new();
                forward(&k, &mut h, &mut cache, &x, init, LstmParams::from_flat(d, &p).unwrap(), seq).unwrap();
                check_close(&format!("{} h", k.tier()), &h, &want, 1e-5, 1e-4).map_err(TestCaseError::fail)?;
                check_close(&format!("{} c", k.tier()), cache.c(), c64.c(), 1e-5, 1e-4).map_err(TestCaseError::fail)?;
            }
        }
    }
}
