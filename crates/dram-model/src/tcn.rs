//! The TCN temporal network of MODEL.md: `L` residual blocks (block `b` has
//! dilation `2^b`), then a per-frame linear head `C -> p`.
//!
//! ```text
//! h1  = relu(conv1(x))    h2 = relu(conv2(h1))
//! res = x if d_in == C else downsample(x)       (1x1 conv)
//! out = relu(h2 + res)
//! ```
//!
//! Parameters of one network are a contiguous slice of the model's flat
//! buffer: per block `conv1.weight [C, d_in, K]`, `conv1.bias`, `conv2.weight
//! [C, C, K]`, `conv2.bias`, then `downsample.weight [C, d_in, 1]` and
//! `.bias` where `d_in != C`; then `head.weight [p, C]`, `head.bias [p]`.
//!
//! The forward pass keeps, per block, `h1`, `h2` and the block output (all
//! after their relu; the relu masks are read from them in backward). The
//! block input is the previous block's output, or the caller's `x`.

use crate::config::TcnSize;
use crate::dropout::{self, Dropout};
use crate::layout::ParamLayout;
use crate::packed::{PLinear, int8_frames_fit};
use dram_conv::{
    ConvDims, ConvGrads, ConvParams, ConvStream, ConvWorkspace, I8ConvStream, SeqDims, conv1d_backward, conv1d_forward,
};
use dram_kernels::int8::I8Epilogue;
#[cfg(test)]
use dram_kernels::int8::I8Frame;
use dram_kernels::{Kernels, ShapeError};

#[derive(Debug, Clone)]
struct Block {
    conv1: ConvDims,
    conv2: ConvDims,
    down: Option<ConvDims>,
    /// Offsets (within the network's slice) of `[weight; bias]` of each conv.
    off1: usize,
    off2: usize,
    off_down: usize,
}

/// A TCN network's shape and where its tensors lie.
#[derive(Debug, Clone)]
pub(crate) struct TcnNet {
    d_in: usize,
    channels: usize,
    p: usize,
    blocks: Vec<Block>,
    head: ConvDims,
    off_head: usize,
    len: usize,
}

fn params<'a>(flat: &'a [f32], off: usize, d: &ConvDims) -> ConvParams<'a> {
    let (w, rest) = flat[off..].split_at(d.weight_len());
    ConvParams { weight: w, bias: &rest[..d.out_ch()] }
}

fn grads<'a>(flat: &'a mut [f32], off: usize, d: &ConvDims) -> ConvGrads<'a> {
    let (w, rest) = flat[off..].split_at_mut(d.weight_len());
    ConvGrads { dweight: w, dbias: &mut rest[..d.out_ch()] }
}

impl TcnNet {
    /// Builds the network `d_in -> p` and appends its tensors, named
    /// `{prefix}.blocks.{i}...` and `{prefix}.head...`, to `layout`.
    pub(crate) fn new(
        prefix: &str,
        d_in: usize,
        p: usize,
        size: TcnSize,
        layout: &mut ParamLayout,
    ) -> Result<TcnNet, ShapeError> {
        let base = layout.len();
        let c = size.channels;
        let mut blocks = Vec::with_capacity(size.levels);
        let mut din = d_in;
        for b in 0..size.levels {
            let dil = 1usize << b;
            let conv1 = ConvDims::new(din, c, size.kernel, dil)?;
            let conv2 = ConvDims::new(c, c, size.kernel, dil)?;
            let pre = format!("{prefix}.blocks.{b}");
            let off1 = layout.push(format!("{pre}.conv1.weight"), vec![c, din, size.kernel]) - base;
            layout.push(format!("{pre}.conv1.bias"), vec![c]);
            let off2 = layout.push(format!("{pre}.conv2.weight"), vec![c, c, size.kernel]) - base;
            layout.push(format!("{pre}.conv2.bias"), vec![c]);
            let (down, off_down) = if din != c {
                let off = layout.push(format!("{pre}.downsample.weight"), vec![c, din, 1]) - base;
                layout.push(format!("{pre}.downsample.bias"), vec![c]);
                (Some(ConvDims::pointwise(din, c)?), off)
            } else {
                (None, 0)
            };
            blocks.push(Block { conv1, conv2, down, off1, off2, off_down });
            din = c;
        }
        let head = ConvDims::pointwise(c, p)?;
        let off_head = layout.push(format!("{prefix}.head.weight"), vec![p, c]) - base;
        layout.push(format!("{prefix}.head.bias"), vec![p]);
        Ok(TcnNet { d_in, channels: c, p, blocks, head, off_head, len: layout.len() - base })
    }

    /// Parameters of this network.
    pub(crate) fn param_len(&self) -> usize {
        self.len
    }

    /// Multiply-adds x2 per frame (forward).
    pub(crate) fn flops_per_frame(&self) -> usize {
        let mut f = 2 * self.head.weight_len();
        for b in &self.blocks {
            f += 2 * (b.conv1.weight_len() + b.conv2.weight_len() + b.down.map_or(0, |d| d.weight_len()));
        }
        f
    }

    /// Forward over `x[B,T,d_in]`, writing `out[B,T,p]`, keeping what backward needs in `cache`.
    /// `drop`: training dropout after each block's two relus (and the
    /// network's slot, which keys its masks); `None` is MODEL.md's forward.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn forward(
        &self,
        k: &Kernels,
        flat: &[f32],
        seq: SeqDims,
        x: &[f32],
        out: &mut [f32],
        cache: &mut TcnCache,
        ws: &mut ConvWorkspace,
        drop: Option<(&Dropout, usize)>,
    ) -> Result<(), ShapeError> {
        let op = "tcn_forward";
        ShapeError::check_len(op, "params", self.len, flat.len())?;
        ShapeError::check_len(op, "x", seq.len(op, "x", self.d_in)?, x.len())?;
        ShapeError::check_len(op, "out", seq.len(op, "out", self.p)?, out.len())?;
        let n = seq.len(op, "activations", self.channels)?;
        cache.prepare(self.blocks.len(), n);
        cache.drop_scale = drop.map(|(d, _)| d.scale());
        for (bi, b) in self.blocks.iter().enumerate() {
            let (done, rest) = cache.blocks.split_at_mut(bi);
            let input: &[f32] = if bi == 0 { x } else { &done[bi - 1].out };
            let cb = &mut rest[0];
            conv1d_forward(k, b.conv1, seq, params(flat, b.off1, &b.conv1), input, &mut cb.h1, ws)?;
            k.relu(&mut cb.h1);
            if let Some((d, slot)) = drop {
                dropout::apply(k, d, dropout::layer_key(slot, bi, 0), &mut cb.h1);
            }
            conv1d_forward(k, b.conv2, seq, params(flat, b.off2, &b.conv2), &cb.h1, &mut cb.h2, ws)?;
            k.relu(&mut cb.h2);
            if let Some((d, slot)) = drop {
                dropout::apply(k, d, dropout::layer_key(slot, bi, 1), &mut cb.h2);
            }
            match &b.down {
                Some(d) => conv1d_forward(k, *d, seq, params(flat, b.off_down, d), input, &mut cb.out, ws)?,
                None => cb.out.copy_from_slice(input),
            }
            for (o, h) in cb.out.iter_mut().zip(&cb.h2) {
                *o += *h;
            }
            k.relu(&mut cb.out);
        }
        let last: &[f32] = match cache.blocks.last() {
            Some(cb) => &cb.out,
            None => x,
        };
        conv1d_forward(k, self.head, seq, params(flat, self.off_head, &self.head), last, out, ws)
    }

    /// Backward from `dout[B,T,p]`: accumulates `dflat` (this network's
    /// gradient slice) and, if given, `dx[B,T,d_in]`. `x` and `cache` are the
    /// forward's.
    pub(crate) fn backward(
        &self,
        k: &Kernels,
        flat: &[f32],
        seq: SeqDims,
        x: &[f32],
        cache: &TcnCache,
        dout: &[f32],
        dflat: &mut [f32],
        dx: Option<&mut [f32]>,
        ws: &mut TcnBackWorkspace,
    ) -> Result<(), ShapeError> {
        let op = "tcn_backward";
        ShapeError::check_len(op, "params", self.len, flat.len())?;
        ShapeError::check_len(op, "dparams", self.len, dflat.len())?;
        ShapeError::check_len(op, "dout", seq.len(op, "dout", self.p)?, dout.len())?;
        ShapeError::check_len(op, "x", seq.len(op, "x", self.d_in)?, x.len())?;
        if let Some(dx) = &dx {
            ShapeError::check_len(op, "dx", x.len(), dx.len())?;
        }
        let n = seq.len(op, "activations", self.channels)?;
        if cache.blocks.len() != self.blocks.len() || cache.blocks.first().is_some_and(|b| b.h1.len() != n) {
            return Err(ShapeError::Mismatch {
                op,
                what: "cache does not hold this network's forward",
                left: cache.blocks.len(),
                right: self.blocks.len(),
            });
        }
        let nx = x.len();
        let TcnBackWorkspace { conv, d_cur, d_prev, d_a, d_b } = ws;
        let last: &[f32] = cache.blocks.last().map_or(x, |cb| &cb.out);
        let top = if self.blocks.is_empty() { nx } else { n };
        zeroed(d_cur, top);
        conv1d_backward(
            k,
            self.head,
            seq,
            params(flat, self.off_head, &self.head),
            last,
            dout,
            grads(dflat, self.off_head, &self.head),
            Some(&mut d_cur[..top]),
            conv,
        )?;
        for (bi, b) in self.blocks.iter().enumerate().rev() {
            let cb = &cache.blocks[bi];
            let input: &[f32] = if bi == 0 { x } else { &cache.blocks[bi - 1].out };
            let nin = input.len();
            // dpre = d_cur * (out > 0): the gradient at h2 + res.
            let dpre = zeroed(d_a, n);
            k.relu_backward(dpre, &cb.out, &d_cur[..n])?;
            // Through relu(h2) (and its dropout: `h2` is kept after the mask,
            // so `h2 > 0` is "kept and active", and kept values were scaled).
            let dh2 = zeroed(d_b, n);
            k.relu_backward(dh2, &cb.h2, dpre)?;
            if let Some(s) = cache.drop_scale {
                dh2.iter_mut().for_each(|v| *v *= s);
            }
            let dprev = zeroed(d_prev, nin);
            // Residual path.
            match &b.down {
                Some(d) => conv1d_backward(
                    k,
                    *d,
                    seq,
                    params(flat, b.off_down, d),
                    input,
                    dpre,
                    grads(dflat, b.off_down, d),
                    Some(dprev),
                    conv,
                )?,
                None => dprev.copy_from_slice(dpre),
            }
            // conv2: gradient into h1, reusing d_a (dpre is no longer needed).
            let dh1 = zeroed(d_a, n);
            conv1d_backward(
                k,
                b.conv2,
                seq,
                params(flat, b.off2, &b.conv2),
                &cb.h1,
                &d_b[..n],
                grads(dflat, b.off2, &b.conv2),
                Some(dh1),
                conv,
            )?;
            let dh1pre = zeroed(d_b, n);
            k.relu_backward(dh1pre, &cb.h1, &d_a[..n])?;
            if let Some(s) = cache.drop_scale {
                dh1pre.iter_mut().for_each(|v| *v *= s);
            }
            conv1d_backward(
                k,
                b.conv1,
                seq,
                params(flat, b.off1, &b.conv1),
                input,
                &d_b[..n],
                grads(dflat, b.off1, &b.conv1),
                Some(&mut d_prev[..nin]),
                conv,
            )?;
            std::mem::swap(d_cur, d_prev);
        }
        if let Some(dx) = dx {
            k.axpy(1.0, &d_cur[..nx], dx)?;
        }
        Ok(())
    }

    /// The weights of the per-frame path (see [`crate::packed`]).
    pub(crate) fn pack(&self, flat: &[f32], precision: crate::model::WeightPrecision) -> TcnPacked {
        let lin = |off: usize, d: &ConvDims| {
            let p = params(flat, off, d);
            PLinear::from_conv(p.weight, p.bias, d.in_ch(), d.kernel(), precision, false)
        };
        // The dilated convolutions multiply their streams' quantised frames at int8.
        let conv = |off: usize, d: &ConvDims| {
            let p = params(flat, off, d);
            PLinear::from_conv(p.weight, p.bias, d.in_ch(), d.kernel(), precision, true)
        };
        TcnPacked {
            blocks: self
                .blocks
                .iter()
                .map(|b| (conv(b.off1, &b.conv1), conv(b.off2, &b.conv2), b.down.map(|d| lin(b.off_down, &d))))
                .collect(),
            head: lin(self.off_head, &self.head),
        }
    }

    /// A fresh streaming state for this network; `int8`: its convolutions
    /// keep quantised histories (for int8 weights; a state made for the
    /// other precision converts on its first step).
    pub(crate) fn stream(&self, int8: bool) -> TcnStream {
        let c = self.channels;
        let conv = |d: ConvDims| {
            if int8 && int8_frames_fit(d.in_ch(), d.kernel()) {
                ConvState::I8(I8ConvStream::new(d))
            } else {
                ConvState::F32(ConvStream::new(d))
            }
        };
        TcnStream {
            blocks: self.blocks.iter().map(|b| (conv(b.conv1), conv(b.conv2))).collect(),
            h1: vec![0.0; c],
            h2: vec![0.0; c],
            cur: vec![0.0; c.max(self.d_in)],
            next: vec![0.0; c.max(self.d_in)],
            col: vec![0.0; c.max(self.d_in) * self.blocks.first().map_or(1, |b| b.conv1.kernel())],
        }
    }

    /// One frame of `n` streams at once: `x[n, d_in]` in, `out[n, p]` out.
    /// Each convolution multiplies all streams' taps by the weight at once
    /// (matrix-matrix instead of `n` matrix-vector products; see
    /// `conv_relu_batch`). `states[i]` holds stream `i`'s state, its network
    /// `slot`.
    pub(crate) fn step_batch(
        &self,
        k: &Kernels,
        w: &TcnPacked,
        x: &[f32],
        states: &mut [&mut crate::stream::ForecastState],
        slot: usize,
        out: &mut [f32],
        sc: &mut TcnBatchScratch,
    ) -> Result<(), ShapeError> {
        let op = "tcn_step_batch";
        let n = states.len();
        ShapeError::check_len(op, "x", n * self.d_in, x.len())?;
        ShapeError::check_len(op, "out", n * self.p, out.len())?;
        if n == 0 {
            return Ok(());
        }
        let c = self.channels;
        let wmax = c.max(self.d_in);
        for v in [&mut sc.cur, &mut sc.next] {
            v.resize(n * wmax, 0.0);
        }
        sc.h1.resize(n * c, 0.0);
        sc.h2.resize(n * c, 0.0);
        sc.cur[..n * self.d_in].copy_from_slice(x);
        let mut width = self.d_in;
        let kmax = self.blocks.first().map_or(1, |b| b.conv1.kernel());
        sc.col.resize(n * wmax * kmax, 0.0);
        for (bi, (b, (w1, w2, wd))) in self.blocks.iter().zip(&w.blocks).enumerate() {
            let (cur, h1) = (&sc.cur[..n * width], &mut sc.h1[..n * c]);
            conv_relu_batch(k, w1, states, slot, (bi, 0), cur, b.conv1.kernel(), &mut sc.col, h1, &mut sc.i8)?;
            let (h1, h2) = (&sc.h1[..n * c], &mut sc.h2[..n * c]);
            conv_relu_batch(k, w2, states, slot, (bi, 1), h1, b.conv2.kernel(), &mut sc.col, h2, &mut sc.i8)?;
            let next = &mut sc.next[..n * c];
            let res = match wd {
                Some(d) => {
                    d.apply_batch_act(k, &sc.cur[..n * width], n, next, false, &mut sc.i8)?;
                    None
                }
                None => Some(&sc.cur[..n * c]),
            };
            residual_relu(next, res, &sc.h2);
            std::mem::swap(&mut sc.cur, &mut sc.next);
            width = c;
        }
        w.head.apply_batch_act(k, &sc.cur[..n * width], n, out, false, &mut sc.i8)
    }

    /// One frame: `x_t[d_in]` in, `out_t[p]` out, with the packed weights;
    /// allocation-free.
    pub(crate) fn step(
        &self,
        k: &Kernels,
        w: &TcnPacked,
        x_t: &[f32],
        s: &mut TcnStream,
        out_t: &mut [f32],
    ) -> Result<(), ShapeError> {
        let op = "tcn_step";
        ShapeError::check_len(op, "x_t", self.d_in, x_t.len())?;
        ShapeError::check_len(op, "out_t", self.p, out_t.len())?;
        let c = self.channels;
        s.cur[..self.d_in].copy_from_slice(x_t);
        let mut width = self.d_in;
        for ((s1, s2), (w1, w2, wd)) in s.blocks.iter_mut().zip(&w.blocks) {
            let input = &s.cur[..width];
            conv_relu_step(k, w1, s1, input, &mut s.col, &mut s.h1)?;
            conv_relu_step(k, w2, s2, &s.h1, &mut s.col, &mut s.h2)?;
            let next = &mut s.next[..c];
            let res = match wd {
                Some(d) => {
                    d.apply(k, input, next)?;
                    None
                }
                None => Some(input),
            };
            residual_relu(next, res, &s.h2);
            std::mem::swap(&mut s.cur, &mut s.next);
            width = c;
        }
        w.head.apply(k, &s.cur[..width], out_t)
    }
}

/// A block's output `out = relu(res + h2)` in one pass, `res` the identity
/// input or (`None`) the downsampled one already in `out` (the same
/// additions as `out = res; out += h2; relu`; NaN stays, as `relu_ref`).
fn residual_relu(out: &mut [f32], res: Option<&[f32]>, h2: &[f32]) {
    let relu1 = |v: f32| if v < 0.0 { 0.0 } else { v };
    match res {
        Some(r) => out.iter_mut().zip(r).zip(h2).for_each(|((o, &r), &h)| *o = relu1(r + h)),
        None => out.iter_mut().zip(h2).for_each(|(o, &h)| *o = relu1(*o + h)),
    }
}

/// One causal convolution and its ReLU for one frame: `out = relu(bias + W
/// taps)`, with `input` entering the history. With int8 frames weights the
/// stream quantises `input` into its history and the product reads the
/// quantised taps in place, with the bias and the ReLU in one pass;
/// otherwise the f32 taps are gathered into `col` first.
fn conv_relu_step(
    k: &Kernels,
    w: &PLinear,
    st: &mut ConvState,
    input: &[f32],
    col: &mut [f32],
    out: &mut [f32],
) -> Result<(), ShapeError> {
    if let Some(q) = w.int8_frames() {
        return st.int8(k).step(k, q, &w.bias, true, input, out);
    }
    let st = st.f32();
    let kernel = st.dims().kernel();
    let n = input.len() * kernel;
    let got = col.len();
    let col = col.get_mut(..n).ok_or(ShapeError::Len { op: "tcn_step", arg: "column", expected: n, got })?;
    st.gather_taps(input, col)?;
    st.push(input)?;
    w.apply(k, col, out)?;
    k.relu(out);
    Ok(())
}

/// Convolution `(block, 0 or 1)` of network `slot` of a state.
fn conv_ref(
    st: &crate::stream::ForecastState,
    slot: usize,
    (block, which): (usize, usize),
) -> Result<&ConvState, ShapeError> {
    match st.net_stream_ref(slot) {
        crate::model::NetStream::Tcn(t) => Ok(if which == 0 { &t.blocks[block].0 } else { &t.blocks[block].1 }),
        _ => Err(ShapeError::Mismatch {
            op: "step_batch",
            what: "streaming state of another variant",
            left: 0,
            right: slot,
        }),
    }
}

/// [`conv_ref`], mutable.
fn conv_mut(
    st: &mut crate::stream::ForecastState,
    slot: usize,
    (block, which): (usize, usize),
) -> Result<&mut ConvState, ShapeError> {
    match st.net_stream(slot) {
        crate::model::NetStream::Tcn(t) => {
            let b = &mut t.blocks[block];
            Ok(if which == 0 { &mut b.0 } else { &mut b.1 })
        }
        _ => Err(ShapeError::Mismatch {
            op: "step_batch",
            what: "streaming state of another variant",
            left: 0,
            right: slot,
        }),
    }
}

/// One causal convolution and its ReLU for one frame of `n` streams:
/// `out[i] = relu(bias + W taps_i)` with stream `i`'s taps of `input[i]`
/// (`input [n, in]`, `out [n, C]`), each `input[i]` entering stream `i`'s
/// history; `conv` = (block, 0 or 1) picks the convolution. With int8 frames
/// weights each stream quantises its input into its history, then one
/// batched product reads every stream's quantised taps in place
/// (`Kernels::gemm_t_i8_frames`); otherwise the f32 taps are gathered into
/// `col` for one GEMM. Two prefetches run ahead: the fields of the stream 8
/// ahead (so that its ring's address is at hand), then the history rows of
/// the stream 4 ahead.
#[allow(clippy::too_many_arguments)]
fn conv_relu_batch(
    k: &Kernels,
    w: &PLinear,
    states: &mut [&mut crate::stream::ForecastState],
    slot: usize,
    conv: (usize, usize),
    input: &[f32],
    kernel: usize,
    col: &mut [f32],
    out: &mut [f32],
    i8: &mut dram_kernels::int8::I8RowScratch,
) -> Result<(), ShapeError> {
    let n = states.len();
    let width = input.len().checked_div(n).unwrap_or(0);
    /// Stream `i`'s convolution, after the prefetches ahead of it.
    fn prefetched<'a>(
        states: &'a mut [&mut crate::stream::ForecastState],
        i: usize,
        slot: usize,
        conv: (usize, usize),
    ) -> Result<&'a mut ConvState, ShapeError> {
        prefetch_ahead(&states[i..], slot, conv)?;
        conv_mut(states[i], slot, conv)
    }
    /// The prefetches for the streams after `rest[0]`, the one stepped now:
    /// the fields of the stream 8 ahead, the history rows of the one 4 ahead.
    fn prefetch_ahead(
        rest: &[&mut crate::stream::ForecastState],
        slot: usize,
        conv: (usize, usize),
    ) -> Result<(), ShapeError> {
        if let Some(s) = rest.get(8) {
            conv_ref(s, slot, conv)?.prefetch_state();
        }
        if let Some(s) = rest.get(4) {
            conv_ref(s, slot, conv)?.prefetch_history();
        }
        Ok(())
    }
    if let Some(q) = w.int8_frames() {
        // One pass: row `r`'s newest frame is quantised into its history
        // when the product asks for row r's frames (while the frame and the
        // stream are in cache), with prefetches for the rows ahead.
        let mut rows = states.iter_mut();
        let ep = I8Epilogue { bias: Some(&w.bias), relu: true };
        return k.gemm_t_i8_frames(
            out,
            q,
            n,
            |r, fr| {
                prefetch_ahead(rows.as_slice(), slot, conv)?;
                let st = rows.next().ok_or(ShapeError::Len {
                    op: "tcn_step_batch",
                    arg: "states",
                    expected: r + 1,
                    got: r,
                })?;
                let s8 = conv_mut(st, slot, conv)?.int8(k);
                s8.load(k, &input[r * width..(r + 1) * width])?;
                let s8: &I8ConvStream = s8;
                match s8.frames(fr) {
                    true => Ok(()),
                    false => {
                        Err(ShapeError::Len { op: "tcn_step_batch", arg: "taps", expected: kernel, got: fr.len() })
                    }
                }
            },
            ep,
        );
    }
    let row = width * kernel;
    let got = col.len();
    let col = col.get_mut(..n * row).ok_or(ShapeError::Len {
        op: "tcn_step_batch",
        arg: "column",
        expected: n * row,
        got,
    })?;
    for i in 0..n {
        let st = prefetched(states, i, slot, conv)?.f32();
        let x = &input[i * width..(i + 1) * width];
        st.gather_taps(x, &mut col[i * row..(i + 1) * row])?;
        st.push(x)?;
    }
    w.apply_batch_act(k, col, n, out, true, i8)
}

/// The packed per-frame weights of a TCN network.
#[derive(Debug, Clone)]
pub(crate) struct TcnPacked {
    blocks: Vec<(PLinear, PLinear, Option<PLinear>)>,
    head: PLinear,
}

impl TcnPacked {
    pub(crate) fn bytes(&self) -> usize {
        self.blocks.iter().map(|(a, b, d)| a.bytes() + b.bytes() + d.as_ref().map_or(0, PLinear::bytes)).sum::<usize>()
            + self.head.bytes()
    }
}

/// Scratch of batched steps, reused across frames.
#[derive(Debug, Default, Clone)]
pub(crate) struct TcnBatchScratch {
    i8: dram_kernels::int8::I8RowScratch,
    cur: Vec<f32>,
    next: Vec<f32>,
    h1: Vec<f32>,
    h2: Vec<f32>,
    col: Vec<f32>,
}

fn zeroed(buf: &mut Vec<f32>, n: usize) -> &mut [f32] {
    if buf.len() < n {
        buf.resize(n, 0.0);
    }
    let s = &mut buf[..n];
    s.fill(0.0);
    s
}

/// What the forward pass keeps for backward, per block.
#[derive(Debug, Default, Clone)]
pub(crate) struct TcnCache {
    blocks: Vec<BlockCache>,
    /// The forward's dropout scale `1 / (1 - rate)`, if it dropped.
    drop_scale: Option<f32>,
}

#[derive(Debug, Default, Clone)]
struct BlockCache {
    h1: Vec<f32>,
    h2: Vec<f32>,
    out: Vec<f32>,
}

impl TcnCache {
    #[cfg(test)]
    pub(crate) fn relu_pattern(&self) -> impl Iterator<Item = bool> + '_ {
        self.blocks.iter().flat_map(|b| b.h1.iter().chain(&b.h2).chain(&b.out)).map(|v| *v > 0.0)
    }

    fn prepare(&mut self, blocks: usize, n: usize) {
        self.blocks.resize_with(blocks, BlockCache::default);
        for b in &mut self.blocks {
            for v in [&mut b.h1, &mut b.h2, &mut b.out] {
                v.resize(n, 0.0);
            }
        }
    }
}

/// Scratch of the backward pass, reused across calls.
#[derive(Debug, Default, Clone)]
pub(crate) struct TcnBackWorkspace {
    conv: ConvWorkspace,
    d_cur: Vec<f32>,
    d_prev: Vec<f32>,
    d_a: Vec<f32>,
    d_b: Vec<f32>,
}

/// The streaming state of one dilated convolution: an f32 history, or a
/// quantised one for int8 frames weights. A state stepped with the other
/// kind of weights (its model's precision changed) converts once.
#[derive(Debug, Clone)]
pub(crate) enum ConvState {
    F32(ConvStream),
    I8(I8ConvStream),
}

impl ConvState {
    fn reset(&mut self) {
        match self {
            ConvState::F32(s) => s.reset(),
            ConvState::I8(s) => s.reset(),
        }
    }

    /// The quantised stream, converting an f32 one (its history quantised).
    fn int8(&mut self, k: &Kernels) -> &mut I8ConvStream {
        if let ConvState::F32(s) = self {
            *self = ConvState::I8(I8ConvStream::from_f32(k, s));
        }
        match self {
            ConvState::I8(s) => s,
            ConvState::F32(_) => unreachable!("converted above"),
        }
    }

    /// The f32 stream, converting a quantised one (its history dequantised).
    fn f32(&mut self) -> &mut ConvStream {
        if let ConvState::I8(s) = self {
            *self = ConvState::F32(s.to_f32());
        }
        match self {
            ConvState::F32(s) => s,
            ConvState::I8(_) => unreachable!("converted above"),
        }
    }

    fn prefetch_state(&self) {
        match self {
            ConvState::F32(s) => s.prefetch_state(),
            ConvState::I8(s) => s.prefetch_state(),
        }
    }

    /// The history rows the next step reads.
    fn prefetch_history(&self) {
        match self {
            ConvState::F32(s) => s.prefetch_taps(),
            ConvState::I8(s) => s.prefetch(),
        }
    }
}

/// Streaming state of one TCN network (ring buffers live in the conv streams).
#[derive(Debug, Clone)]
pub(crate) struct TcnStream {
    blocks: Vec<(ConvState, ConvState)>,
    h1: Vec<f32>,
    h2: Vec<f32>,
    cur: Vec<f32>,
    next: Vec<f32>,
    col: Vec<f32>,
}

impl TcnStream {
    /// Back to the start of a sequence.
    pub(crate) fn reset(&mut self) {
        for (a, b) in &mut self.blocks {
            a.reset();
            b.reset();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::ParamLayout;
    use crate::model::WeightPrecision;
    use dram_testing::Rng;

    /// The per-frame path unfused: the taps gathered (f32) or listed
    /// (int8 frames), the product, then the bias, the ReLU, the residual
    /// copy, the add and the ReLU, each a pass of its own.
    fn step_gathered(net: &TcnNet, k: &Kernels, w: &TcnPacked, x_t: &[f32], s: &mut TcnStream, out: &mut [f32]) {
        let c = net.channels;
        s.cur[..net.d_in].copy_from_slice(x_t);
        let mut width = net.d_in;
        for ((b, (s1, s2)), (w1, w2, wd)) in net.blocks.iter().zip(s.blocks.iter_mut()).zip(&w.blocks) {
            let input = &s.cur[..width];
            let unfused =
                |st: &mut ConvState, wl: &PLinear, d: &ConvDims, x: &[f32], col: &mut [f32], y: &mut [f32]| {
                    match wl.int8_frames() {
                        Some(q) => {
                            let st = st.int8(k);
                            st.load(k, x).unwrap();
                            let mut fr = vec![I8Frame::EMPTY; d.kernel()];
                            assert!(st.frames(&mut fr));
                            k.gemv_t_i8_frames(y, q, &fr, I8Epilogue::default()).unwrap();
                            for (v, b) in y.iter_mut().zip(&wl.bias) {
                                *v += b;
                            }
                        }
                        None => {
                            let st = st.f32();
                            let n1 = d.in_ch() * d.kernel();
                            st.gather_taps(x, &mut col[..n1]).unwrap();
                            st.push(x).unwrap();
                            wl.apply(k, &col[..n1], y).unwrap();
                        }
                    }
                    k.relu(y);
                };
            unfused(s1, w1, &b.conv1, input, &mut s.col, &mut s.h1);
            unfused(s2, w2, &b.conv2, &s.h1, &mut s.col, &mut s.h2);
            let next = &mut s.next[..c];
            match wd {
                Some(d) => d.apply(k, input, next).unwrap(),
                None => next.copy_from_slice(input),
            }
            for (o, h) in next.iter_mut().zip(&s.h2) {
                *o += *h;
            }
            k.relu(next);
            std::mem::swap(&mut s.cur, &mut s.next);
            width = c;
        }
        w.head.apply(k, &s.cur[..width], out).unwrap();
    }

    /// The fused step (quantised taps read in place, bias and ReLU in the
    /// int8 product, one-pass residual) gives the unfused step's values bit
    /// for bit, at every precision and tier, for kernels with int8 frames
    /// and one that gathers (K = 9 > `MAX_FRAMES`).
    #[test]
    fn fused_step_equals_the_gathered_step_bit_for_bit() {
        let mut rng = Rng::new(21);
        for (d_in, size) in [
            (11usize, TcnSize { channels: 16, kernel: 3, levels: 3 }),
            (16, TcnSize { channels: 16, kernel: 2, levels: 2 }),
            (5, TcnSize { channels: 8, kernel: 9, levels: 2 }),
        ] {
            let mut layout = ParamLayout::new();
            let net = TcnNet::new("net", d_in, 6, size, &mut layout).unwrap();
            let flat = rng.vec_f32(net.param_len(), -0.4, 0.4);
            for precision in WeightPrecision::ALL {
                let w = net.pack(&flat, precision);
                for k in &Kernels::all_supported() {
                    let int8 = precision == WeightPrecision::Int8;
                    let (mut a, mut b) = (net.stream(int8), net.stream(int8));
                    let (mut ya, mut yb) = (vec![0.0f32; 6], vec![0.0f32; 6]);
                    let mut nonzero = 0;
                    for _ in 0..40 {
                        let x = rng.vec_f32(d_in, -1.0, 1.0);
                        net.step(k, &w, &x, &mut a, &mut ya).unwrap();
                        step_gathered(&net, k, &w, &x, &mut b, &mut yb);
                        assert_eq!(ya, yb, "{precision} {} {size:?}", k.tier());
                        nonzero += ya.iter().filter(|v| **v != 0.0).count();
                    }
                    assert!(nonzero > 100, "{precision}: the outputs must not be trivially zero");
                }
            }
        }
    }

    /// A state follows its model's precision: made for f32 weights, stepped
    /// with int8 ones (its histories quantised), then with f32 again (they
    /// are dequantised). It stays within int8 rounding of the f32 forecast,
    /// and once a receptive field of f32 steps has passed it is the f32
    /// forecast bit for bit.
    #[test]
    fn a_state_follows_its_model_across_precisions() {
        let mut rng = Rng::new(5);
        let size = TcnSize { channels: 16, kernel: 3, levels: 3 };
        let mut layout = ParamLayout::new();
        let net = TcnNet::new("net", 11, 6, size, &mut layout).unwrap();
        let flat = rng.vec_f32(net.param_len(), -0.4, 0.4);
        let (w32, w8) = (net.pack(&flat, WeightPrecision::F32), net.pack(&flat, WeightPrecision::Int8));
        let receptive = 1 + 2 * (size.kernel - 1) * ((1 << size.levels) - 1);
        for k in &Kernels::all_supported() {
            let (mut s, mut r) = (net.stream(false), net.stream(false));
            let (mut ys, mut yr) = (vec![0.0f32; 6], vec![0.0f32; 6]);
            let mut worst = 0.0f32;
            for t in 0..40 + receptive + 10 {
                let x = rng.vec_f32(11, -1.0, 1.0);
                net.step(k, &w32, &x, &mut r, &mut yr).unwrap();
                let int8 = (20..40).contains(&t);
                net.step(k, if int8 { &w8 } else { &w32 }, &x, &mut s, &mut ys).unwrap();
                assert!(s.blocks.iter().all(|(a, _)| matches!(a, ConvState::I8(_)) == int8), "t = {t}");
                let range = yr.iter().fold(0.0f32, |a, v| a.max(v.abs()));
                let dev = ys.iter().zip(&yr).fold(0.0f32, |a, (u, v)| a.max((u - v).abs()));
                if t < 20 || t >= 40 + receptive {
                    assert_eq!(ys, yr, "{} t = {t}", k.tier());
                } else {
                    assert!(dev <= 0.05 * range.max(1e-3), "{} t = {t}: {dev} of {range}", k.tier());
                    worst = worst.max(dev);
                }
            }
            assert!(worst > 0.0, "the int8 steps must differ from f32 somewhere");
        }
    }
}
