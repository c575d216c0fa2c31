//! The optimised f32 convolution over a batch of sequences (training and
//! whole-sequence inference), built on the dispatched GEMMs.
//!
//! A causal dilated convolution is a sum over its `K` taps of shifted
//! matrix products: tap `j` (shift `s_j = (K-1-j) d`) adds `x[b, t - s_j] W_j`
//! to `y[b, t]`, and for each sequence the rows `t >= s_j` of `y` and the
//! rows `t < T - s_j` of `x` are contiguous. So nothing is gathered (no
//! im2col):
//!
//! - forward: the weight is packed once per call into `wp[K*in, out]`
//!   (tap-major, `wp[j*in + i, o] = W[o, i, j]`), `y` starts as the bias and
//!   each tap adds `x_rows W_j` per sequence with [`Kernels::gemm_packed`],
//!   which streams rows of `x` and of the packed tap without copying them;
//! - backward: `dW_j = sum over sequences of dy_rows^T x_rows` per tap,
//!   summed in a scratch `[out, in]` and then added to the PyTorch-layout
//!   gradient once (so a gradient accumulated twice is exactly twice one;
//!   `dbias` likewise), and
//!   `dx_rows += dy_rows Wt_j` with the weight packed as `wt[K*out, in]`
//!   (`wt[j*out + o, i] = W[o, i, j]`), again by [`Kernels::gemm_packed`].
//!
//! A 1x1 convolution (`K = 1`) is the same with one tap of shift 0 (one
//! product over all frames).

use crate::dims::{ConvDims, ConvGrads, ConvParams, SeqDims};
use crate::reference::check_io;
use dram_kernels::{Kernels, MatMut, MatRef, PackedDims, ShapeError};

/// Scratch buffers reused across calls (they grow to the largest shape seen).
#[derive(Debug, Default, Clone)]
pub struct ConvWorkspace {
    wp: Vec<f32>,
    wt: Vec<f32>,
    dw: Vec<f32>,
}

impl ConvWorkspace {
    /// An empty workspace.
    pub fn new() -> ConvWorkspace {
        ConvWorkspace::default()
    }
}

fn resize(buf: &mut Vec<f32>, n: usize) -> &mut [f32] {
    if buf.len() < n {
        buf.resize(n, 0.0);
    }
    &mut buf[..n]
}

/// `wp[(j*in + i), o] = W[o, i, j]`.
fn pack_weight(dims: &ConvDims, w: &[f32], wp: &mut [f32]) {
    let ConvDims { in_ch, out_ch, kernel, .. } = *dims;
    for o in 0..out_ch {
        for i in 0..in_ch {
            for j in 0..kernel {
                wp[(j * in_ch + i) * out_ch + o] = w[(o * in_ch + i) * kernel + j];
            }
        }
    }
}

/// `wt[(j*out + o), i] = W[o, i, j]`.
fn pack_weight_t(dims: &ConvDims, w: &[f32], wt: &mut [f32]) {
    let ConvDims { in_ch, out_ch, kernel, .. } = *dims;
    for o in 0..out_ch {
        for i in 0..in_ch {
            for j in 0..kernel {
                wt[(j * out_ch + o) * in_ch + i] = w[(o * in_ch + i) * kernel + j];
            }
        }
    }
}

/// Every row of `y` set to `bias`, or to zeros without a bias.
fn fill_bias(y: &mut [f32], bias: &[f32]) {
    if bias.is_empty() {
        y.fill(0.0);
        return;
    }
    for row in y.chunks_exact_mut(bias.len()) {
        row.copy_from_slice(bias);
    }
}

/// The row ranges tap `j` connects, as `(first input row, first output row,
/// rows)` in frames of `[B*T]`: one range over all frames for shift 0,
/// else one per sequence longer than the shift.
fn tap_ranges(dims: &ConvDims, seq: &SeqDims, j: usize) -> impl Iterator<Item = (usize, usize, usize)> {
    let shift = (dims.kernel - 1 - j) * dims.dilation;
    let (batch, time) = (seq.batch, seq.time);
    let whole = (shift == 0).then_some((0, 0, batch * time));
    let per_seq =
        (0..batch).filter(move |_| shift > 0 && time > shift).map(move |b| (b * time, b * time + shift, time - shift));
    whole.into_iter().chain(per_seq)
}

/// Forward over `x[B,T,in]`, overwriting `y[B,T,out]` (see the module doc).
pub fn conv1d_forward(
    k: &Kernels,
    dims: ConvDims,
    seq: SeqDims,
    params: ConvParams<'_>,
    x: &[f32],
    y: &mut [f32],
    ws: &mut ConvWorkspace,
) -> Result<(), ShapeError> {
    let op = "conv1d_forward";
    check_io(op, &dims, &seq, params.weight.len(), params.bias.len(), x.len(), "y", y.len())?;
    let frames = seq.frames(op)?;
    let ConvDims { in_ch, out_ch, kernel, .. } = dims;
    if frames == 0 || out_ch == 0 {
        return Ok(());
    }
    fill_bias(y, params.bias);
    let tap = in_ch * out_ch;
    let wp = resize(&mut ws.wp, kernel * tap);
    pack_weight(&dims, params.weight, wp);
    for j in 0..kernel {
        let wj = &wp[j * tap..(j + 1) * tap];
        for (xi, yo, n) in tap_ranges(&dims, &seq, j) {
            let (a, c) = (&x[xi * in_ch..(xi + n) * in_ch], &mut y[yo * out_ch..(yo + n) * out_ch]);
            k.gemm_packed(1.0, c, a, wj, PackedDims { n, k: in_ch, m: out_ch })?;
        }
    }
    Ok(())
}

/// Backward: from `dy[B,T,out]` and the forward input `x[B,T,in]`,
/// accumulates `dweight`, `dbias` and (if given) `dx[B,T,in]` with `+=`.
pub fn conv1d_backward(
    k: &Kernels,
    dims: ConvDims,
    seq: SeqDims,
    params: ConvParams<'_>,
    x: &[f32],
    dy: &[f32],
    grads: ConvGrads<'_>,
    dx: Option<&mut [f32]>,
    ws: &mut ConvWorkspace,
) -> Result<(), ShapeError> {
    let op = "conv1d_backward";
    check_io(op, &dims, &seq, params.weight.len(), params.bias.len(), x.len(), "dy", dy.len())?;
    dims.check_params(op, grads.dweight.len(), grads.dbias.len())?;
    if let Some(dx) = &dx {
        ShapeError::check_len(op, "dx", x.len(), dx.len())?;
    }
    let frames = seq.frames(op)?;
    let ConvDims { in_ch, out_ch, kernel, .. } = dims;
    if frames == 0 || out_ch == 0 {
        return Ok(());
    }
    #[cfg(test)]
    if crate::mutation::active(crate::mutation::Mutation::FastBiasOverwrite) {
        grads.dbias.fill(0.0);
    }
    let tap = in_ch * out_ch;
    if !grads.dbias.is_empty() {
        // Summed apart, then added once (as `dW`).
        let db = resize(&mut ws.dw, out_ch);
        db.fill(0.0);
        for row in dy.chunks_exact(out_ch) {
            k.axpy(1.0, row, db)?;
        }
        for (g, &d) in grads.dbias.iter_mut().zip(db.iter()) {
            *g += d;
        }
    }
    if in_ch > 0 {
        let dw = resize(&mut ws.dw, tap);
        for j in 0..kernel {
            #[cfg(test)]
            if j == 0 && crate::mutation::active(crate::mutation::Mutation::FastWeightOldestTap) {
                continue;
            }
            let mut beta = 0.0;
            for (xi, yo, n) in tap_ranges(&dims, &seq, j) {
                let dyv = MatRef::new(&dy[yo * out_ch..(yo + n) * out_ch], n, out_ch)?;
                let xv = MatRef::new(&x[xi * in_ch..(xi + n) * in_ch], n, in_ch)?;
                k.gemm(1.0, dyv.t(), xv, beta, MatMut::new(dw, out_ch, in_ch)?)?;
                beta = 1.0;
            }
            if beta == 0.0 {
                continue; // every sequence shorter than the shift: nothing to add
            }
            for (g, &d) in grads.dweight[j..].iter_mut().step_by(kernel).zip(dw.iter()) {
                *g += d;
            }
        }
    }
    let Some(dx) = dx else { return Ok(()) };
    let wt = resize(&mut ws.wt, kernel * tap);
    pack_weight_t(&dims, params.weight, wt);
    for j in 0..kernel {
        #[cfg(test)]
        if j == kernel - 1 && crate::mutation::active(crate::mutation::Mutation::FastInputCurrentTap) {
            continue;
        }
        let wj = &wt[j * tap..(j + 1) * tap];
        for (xi, yo, n) in tap_ranges(&dims, &seq, j) {
            let (a, c) = (&dy[yo * out_ch..(yo + n) * out_ch], &mut dx[xi * in_ch..(xi + n) * in_ch]);
            k.gemm_packed(1.0, c, a, wj, PackedDims { n, k: out_ch, m: in_ch })?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mutation::{self, Mutation};
    use crate::reference::{conv1d_backward_ref, conv1d_forward_ref};
    use dram_testing::{Rng, check_close};
    use proptest::prelude::*;

    fn to32(v: &[f64]) -> Vec<f32> {
        v.iter().map(|&x| x as f32).collect()
    }

    fn to64(v: &[f32]) -> Vec<f64> {
        v.iter().map(|&x| x as f64).collect()
    }

    /// The fast path on kernels `k` against the f64 reference (inputs rounded to f32 first).
    fn compare(k: &Kernels, dims: ConvDims, seq: SeqDims, rng: &mut Rng) -> Result<(), String> {
        let w = to32(&rng.vec(dims.weight_len(), -1.0, 1.0));
        let bias = to32(&rng.vec(dims.out_ch, -1.0, 1.0));
        let x = to32(&rng.vec(seq.batch * seq.time * dims.in_ch, -1.0, 1.0));
        let dy = to32(&rng.vec(seq.batch * seq.time * dims.out_ch, -1.0, 1.0));
        let (w64, b64, x64, dy64) = (to64(&w), to64(&bias), to64(&x), to64(&dy));
        let ny = dy.len();
        let mut ws = ConvWorkspace::new();
        let mut y = vec![f32::NAN; ny];
        conv1d_forward(k, dims, seq, ConvParams { weight: &w, bias: &bias }, &x, &mut y, &mut ws)
            .map_err(|e| e.to_string())?;
        let mut y64 = vec![0.0; ny];
        conv1d_forward_ref(dims, seq, ConvParams { weight: &w64, bias: &b64 }, &x64, &mut y64).unwrap();
        let scale = (dims.in_ch * dims.kernel) as f64 + 1.0;
        check_close("y", &y, &y64, 1e-6 * scale, 1e-5)?;
        // Gradients accumulate onto non-zero buffers.
        let (dw0, db0, dx0) =
            (rng.vec(w.len(), -1.0, 1.0), rng.vec(bias.len(), -1.0, 1.0), rng.vec(x.len(), -1.0, 1.0));
        // `dw, db, dx` plus one backward, with workspace `ws`.
        let backward = |ws: &mut ConvWorkspace, (mut dw, mut db, mut dx): (Vec<f32>, Vec<f32>, Vec<f32>)| {
            conv1d_backward(
                k,
                dims,
                seq,
                ConvParams { weight: &w, bias: &bias },
                &x,
                &dy,
                ConvGrads { dweight: &mut dw, dbias: &mut db },
                Some(&mut dx),
                ws,
            )
            .map(|()| (dw, db, dx))
            .map_err(|e| e.to_string())
        };
        let (dw, db, dx) = backward(&mut ws, (to32(&dw0), to32(&db0), to32(&dx0)))?;
        let (mut dw64, mut db64, mut dx64) = (to64(&to32(&dw0)), to64(&to32(&db0)), to64(&to32(&dx0)));
        conv1d_backward_ref(
            dims,
            seq,
            ConvParams { weight: &w64, bias: &b64 },
            &x64,
            &dy64,
            ConvGrads { dweight: &mut dw64, dbias: &mut db64 },
            Some(&mut dx64),
        )
        .unwrap();
        let frames = (seq.batch * seq.time) as f64 + 1.0;
        check_close("dweight", &dw, &dw64, 1e-6 * frames, 1e-5)?;
        check_close("dbias", &db, &db64, 1e-6 * frames, 1e-5)?;
        check_close("dx", &dx, &dx64, 1e-6 * (dims.out_ch * dims.kernel) as f64 + 1e-6, 1e-5)?;
        // The workspace keeps nothing between calls: a backward with the one
        // used above and one with a fresh workspace give the same bits (a
        // scratch not cleared before its sum passed every case above, each
        // with a fresh workspace).
        let zeros = || (vec![0.0f32; w.len()], vec![0.0f32; bias.len()], vec![0.0f32; x.len()]);
        let (reused, fresh) = (backward(&mut ws, zeros())?, backward(&mut ConvWorkspace::new(), zeros())?);
        if reused != fresh {
            return Err("a backward with a used workspace differs from one with a fresh workspace".into());
        }
        Ok(())
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        /// The optimised f32 path matches the reference on every tier.
        #[test]
        fn fast_path_matches_reference_on_every_tier(
            in_ch in 0usize..=9, out_ch in 0usize..=9, kernel in 1usize..=4, dilation in 1usize..=8,
            batch in 0usize..=3, time in 0usize..=40, seed in any::<u64>(),
        ) {
            let dims = ConvDims::new(in_ch, out_ch, kernel, dilation).unwrap();
            for k in Kernels::all_supported() {
                compare(&k, dims, SeqDims::new(batch, time), &mut Rng::new(seed))
                    .map_err(|e| TestCaseError::fail(format!("{}: {e}", k.tier())))?;
            }
        }
    }

    #[test]
    fn paper_shapes_match_reference() {
        // The paper preset's blocks: 64 channels, K 3, dilations 1..32; first block 73 -> 64.
        let mut rng = Rng::new(3);
        for (in_ch, d) in [(73usize, 1usize), (64, 4), (64, 32)] {
            let dims = ConvDims::new(in_ch, 64, 3, d).unwrap();
            compare(dram_kernels::kernels(), dims, SeqDims::new(2, 70), &mut rng).unwrap();
        }
    }

    /// Taps whose shift reaches past every sequence add nothing to `dW`
    /// (their scratch still holds the bias sums or another tap's): batches
    /// of sequences of 3, 4 and 1 frames against shifts of 8 and 4. The
    /// random property reached this only by chance (a mutation audit found
    /// the skip's removal caught by no fixed case).
    #[test]
    fn taps_past_every_sequence_add_nothing() {
        let dims = ConvDims::new(3, 2, 3, 4).unwrap();
        for k in Kernels::all_supported() {
            for seq in [SeqDims::new(2, 3), SeqDims::new(1, 4), SeqDims::new(3, 1)] {
                compare(&k, dims, seq, &mut Rng::new(5)).unwrap_or_else(|e| panic!("{} {seq:?}: {e}", k.tier()));
            }
        }
    }

    #[test]
    fn comparison_rejects_each_fast_mutation() {
        let dims = ConvDims::new(3, 2, 3, 2).unwrap();
        let seq = SeqDims::new(2, 9);
        let k = dram_kernels::kernels();
        assert!(compare(k, dims, seq, &mut Rng::new(1)).is_ok());
        for (m, tensor) in [
            (Mutation::FastWeightOldestTap, "dweight"),
            (Mutation::FastInputCurrentTap, "dx"),
            (Mutation::FastBiasOverwrite, "dbias"),
        ] {
            let err =
                mutation::with(m, || compare(k, dims, seq, &mut Rng::new(1))).expect_err(&format!("{m:?} not caught"));
            assert!(err.starts_with(tensor), "{m:?}: {err}");
        }
    }

    #[test]
    fn shape_errors_name_the_argument() {
        let k = dram_kernels::kernels();
        let dims = ConvDims::new(2, 3, 2, 1).unwrap();
        let p = ConvParams { weight: &[0.0; 12], bias: &[0.0; 3] };
        let mut ws = ConvWorkspace::new();
        let e = conv1d_forward(k, dims, SeqDims::new(1, 4), p, &[0.0; 8], &mut [0.0; 11], &mut ws).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "conv1d_forward", arg: "y", expected: 12, got: 11 });
        let bad = ConvParams { weight: &[0.0; 11], bias: &[0.0; 3] };
        let e = conv1d_forward(k, dims, SeqDims::new(1, 4), bad, &[0.0; 8], &mut [0.0; 12], &mut ws).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "conv1d_forward", arg: "weight", expected: 12, got: 11 });
        let (mut dw, mut db) = ([0.0; 12], [0.0; 3]);
        let e = conv1d_backward(
            k,
            dims,
            SeqDims::new(1, 4),
            p,
            &[0.0; 8],
            &[0.0; 12],
            ConvGrads { dweight: &mut dw, dbias: &mut db },
            Some(&mut [0.0; 7]),
            &mut ws,
        )
        .unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "conv1d_backward", arg: "dx", expected: 8, got: 7 });
    }
}
