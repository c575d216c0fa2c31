//! The LSTM temporal network of MODEL.md: a `dram-lstm` stack of `layers`
//! layers of hidden size `H` (PyTorch `nn.LSTM`, zero initial state), then a
//! per-frame linear head `H -> p` (a 1x1 convolution of `dram-conv`).
//!
//! Tensors: `{net}.lstm.weight_ih_l{k} [4H, d_in]`, `.weight_hh_l{k} [4H, H]`,
//! `.bias_ih_l{k} [4H]`, `.bias_hh_l{k} [4H]` per layer, then
//! `{net}.head.weight [p, H]`, `{net}.head.bias [p]`.

use crate::config::LstmSize;
use crate::dropout::{self, Dropout};
use crate::layout::ParamLayout;
use crate::packed::PLinear;
use dram_conv::{ConvDims, ConvGrads, ConvParams, ConvWorkspace, SeqDims, conv1d_backward, conv1d_forward};
use dram_kernels::int8::{FrameQuant, I8Epilogue, I8Frame, I8Matrix, frame_bytes};
use dram_kernels::{Kernels, ShapeError};
use dram_lstm::{InitState, InputGrads, LstmStack, OutputGrads, StackDims};

/// An LSTM network's shape and where its tensors lie.
#[derive(Debug, Clone)]
pub(crate) struct LstmNet {
    d_in: usize,
    p: usize,
    stack: StackDims,
    head: ConvDims,
    off_head: usize,
    len: usize,
}

/// The dropout between the layers of the network in `slot`: layer `l`'s
/// output masked with the key of "block" `l`, activation 2 (the TCN's blocks
/// use 0 and 1).
fn between<'a>(k: &'a Kernels, (d, slot): (&'a Dropout, usize)) -> impl Fn(usize, &mut [f32]) + 'a {
    move |l, v| dropout::apply(k, d, dropout::layer_key(slot, l, 2), v)
}

fn lseq(seq: SeqDims) -> dram_lstm::SeqDims {
    dram_lstm::SeqDims::new(seq.batch, seq.time)
}

impl LstmNet {
    /// Builds the network `d_in -> p` and appends its tensors to `layout`.
    pub(crate) fn new(
        prefix: &str,
        d_in: usize,
        p: usize,
        size: LstmSize,
        layout: &mut ParamLayout,
    ) -> Result<LstmNet, ShapeError> {
        let base = layout.len();
        let stack = StackDims::new(d_in, size.hidden, size.layers)?;
        for t in stack.tensors() {
            let off = layout.push(format!("{prefix}.lstm.{}", t.name), t.shape.clone()) - base;
            if off != t.offset {
                return Err(ShapeError::Mismatch {
                    op: "LstmNet::new",
                    what: "stack tensor offsets are not contiguous",
                    left: off,
                    right: t.offset,
                });
            }
        }
        if layout.len() - base != stack.param_len() {
            return Err(ShapeError::Mismatch {
                op: "LstmNet::new",
                what: "stack parameter count",
                left: layout.len() - base,
                right: stack.param_len(),
            });
        }
        let head = ConvDims::pointwise(size.hidden, p)?;
        let off_head = layout.push(format!("{prefix}.head.weight"), vec![p, size.hidden]) - base;
        layout.push(format!("{prefix}.head.bias"), vec![p]);
        Ok(LstmNet { d_in, p, stack, head, off_head, len: layout.len() - base })
    }

    pub(crate) fn param_len(&self) -> usize {
        self.len
    }

    pub(crate) fn flops_per_frame(&self) -> usize {
        self.stack.flops_per_frame() as usize + 2 * self.head.weight_len()
    }

    fn head_params<'a>(&self, flat: &'a [f32]) -> ConvParams<'a> {
        let (w, rest) = flat[self.off_head..].split_at(self.head.weight_len());
        ConvParams { weight: w, bias: &rest[..self.p] }
    }

    /// `drop`: training dropout between the layers (PyTorch's
    /// `nn.LSTM(dropout=p)`: on every layer's output but the top one's, as
    /// the next layer reads it), with the network's slot, which keys the
    /// masks; `None` is MODEL.md's forward.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn forward(
        &self,
        k: &Kernels,
        flat: &[f32],
        seq: SeqDims,
        x: &[f32],
        out: &mut [f32],
        cache: &mut Option<LstmStack>,
        ws: &mut ConvWorkspace,
        drop: Option<(&Dropout, usize)>,
    ) -> Result<(), ShapeError> {
        ShapeError::check_len("lstm_net_forward", "params", self.len, flat.len())?;
        let stack = cache.get_or_insert_with(|| LstmStack::new(self.stack));
        if stack.dims() != self.stack {
            *stack = LstmStack::new(self.stack);
        }
        let sl = self.stack.param_len();
        let map = drop.map(|d| between(k, d));
        let h = stack.forward_with(k, x, InitState::default(), &flat[..sl], lseq(seq), map.as_ref().map(|m| m as _))?;
        conv1d_forward(k, self.head, seq, self.head_params(flat), h, out, ws)
    }

    pub(crate) fn backward(
        &self,
        k: &Kernels,
        flat: &[f32],
        seq: SeqDims,
        x: &[f32],
        cache: &mut Option<LstmStack>,
        dout: &[f32],
        dflat: &mut [f32],
        dx: Option<&mut [f32]>,
        ws: &mut ConvWorkspace,
        dh: &mut Vec<f32>,
        drop: Option<(&Dropout, usize)>,
    ) -> Result<(), ShapeError> {
        let op = "lstm_net_backward";
        ShapeError::check_len(op, "params", self.len, flat.len())?;
        ShapeError::check_len(op, "dparams", self.len, dflat.len())?;
        let stack = cache.as_mut().ok_or(ShapeError::Mismatch {
            op,
            what: "no forward pass to differentiate",
            left: 0,
            right: 1,
        })?;
        let n = seq.len(op, "h", self.stack.hidden())?;
        dh.clear();
        dh.resize(n, 0.0);
        let sl = self.stack.param_len();
        let (dstack, dhead) = dflat.split_at_mut(self.off_head);
        let (dw, rest) = dhead.split_at_mut(self.head.weight_len());
        conv1d_backward(
            k,
            self.head,
            seq,
            self.head_params(flat),
            stack.output(),
            dout,
            ConvGrads { dweight: dw, dbias: &mut rest[..self.p] },
            Some(dh),
            ws,
        )?;
        let map = drop.map(|d| between(k, d));
        stack.backward_with(
            k,
            &mut dstack[..sl],
            InputGrads { dx, dh0: None, dc0: None },
            OutputGrads { dh_out: dh, dh_last: None, dc_last: None },
            x,
            &flat[..sl],
            map.as_ref().map(|m| m as _),
        )
    }

    /// One frame of `n` streams at once: `x[n, d_in]` in, `out[n, p]` out.
    /// Each layer multiplies the stacked inputs and hidden states by `W_ih`
    /// and `W_hh` once for all streams (at int8 by `[W_ih; W_hh]` in one
    /// frames product, [`LstmNet::step_batch_int8`]), then runs the fused
    /// cell per stream.
    pub(crate) fn step_batch(
        &self,
        k: &Kernels,
        w: &LstmPacked,
        x: &[f32],
        states: &mut [&mut crate::stream::ForecastState],
        slot: usize,
        out: &mut [f32],
        sc: &mut LstmBatchScratch,
    ) -> Result<(), ShapeError> {
        let op = "lstm_step_batch";
        let n = states.len();
        ShapeError::check_len(op, "x", n * self.d_in, x.len())?;
        ShapeError::check_len(op, "out", n * self.p, out.len())?;
        if n == 0 {
            return Ok(());
        }
        let hs = self.stack.hidden();
        let g = 4 * hs;
        for (v, len) in
            [(&mut sc.hprev, n * hs), (&mut sc.gates, n * g), (&mut sc.c_new, n * hs), (&mut sc.h_new, n * hs)]
        {
            v.resize(len, 0.0);
        }
        // Every state must be an LSTM's before any changes.
        for i in 0..n {
            lstm_of(states, i, slot)?;
        }
        if let Some(q) = &w.int8 {
            return self.step_batch_int8(k, w, q, x, states, slot, out, sc);
        }
        // Layer by layer, reading and writing each state's (h, c) in place:
        // only the recurrent input is gathered into a matrix.
        for (l, (w_ih, w_hh)) in w.layers.iter().enumerate() {
            let layer = l * hs..(l + 1) * hs;
            for i in 0..n {
                let st = lstm_of(states, i, slot)?;
                sc.hprev[i * hs..(i + 1) * hs].copy_from_slice(&st.h[layer.clone()]);
            }
            let xin: &[f32] = if l == 0 { x } else { &sc.h_new };
            w_ih.apply_batch_act(k, xin, n, &mut sc.gates, false, &mut sc.i8)?;
            w_hh.mul_add_batch(k, &sc.hprev, n, &mut sc.gates)?;
            for i in 0..n {
                let st = lstm_of(states, i, slot)?;
                let (c_new, h_new) = (&mut sc.c_new[i * hs..(i + 1) * hs], &mut sc.h_new[i * hs..(i + 1) * hs]);
                k.lstm_cell_forward(&mut sc.gates[i * g..(i + 1) * g], &st.c[layer.clone()], c_new, h_new)?;
                st.c[layer.clone()].copy_from_slice(c_new);
                st.h[layer.clone()].copy_from_slice(h_new);
                st.hq_fresh = false;
            }
        }
        w.head.apply_batch_act(k, &sc.h_new, n, out, false, &mut sc.i8)
    }

    /// [`LstmNet::step_batch`] with int8 weights: per layer one batched
    /// frames product (`Kernels::gemm_t_i8_frames`: frame 0 the layer's
    /// input, frame 1 each stream's quantised hidden state, read in place),
    /// then the cell per stream, whose new `h` is quantised once into the
    /// stream (it feeds the layer above now, this layer next frame and, on
    /// top, the head). Each row bit for bit as [`LstmNet::step`].
    #[allow(clippy::too_many_arguments)]
    fn step_batch_int8(
        &self,
        k: &Kernels,
        w: &LstmPacked,
        q: &LstmInt8,
        x: &[f32],
        states: &mut [&mut crate::stream::ForecastState],
        slot: usize,
        out: &mut [f32],
        sc: &mut LstmBatchScratch,
    ) -> Result<(), ShapeError> {
        let n = states.len();
        for i in 0..n {
            lstm_of(states, i, slot)?.sync_hq(k)?;
        }
        let (hs, d_in) = (self.stack.hidden(), self.d_in);
        let (g, fb, fbx) = (4 * hs, frame_bytes(hs), frame_bytes(d_in));
        sc.xq.resize(n * fbx, 0);
        sc.xquant.resize(n, FrameQuant::ZERO);
        for r in 0..n {
            sc.xquant[r] = k.quantize_frame(&x[r * d_in..(r + 1) * d_in], &mut sc.xq[r * fbx..(r + 1) * fbx])?;
        }
        for (l, (wl, (w_ih, _))) in q.layers.iter().zip(&w.layers).enumerate() {
            let layer = l * hs..(l + 1) * hs;
            {
                let ro: &[&mut crate::stream::ForecastState] = states;
                let (xq, xquant) = (&sc.xq, &sc.xquant);
                let ep = I8Epilogue { bias: Some(&w_ih.bias), relu: false };
                k.gemm_t_i8_frames(
                    &mut sc.gates[..n * g],
                    wl,
                    n,
                    |r, fr| {
                        let st = lstm_ref(ro, r, slot)?;
                        fr[0] = match l {
                            0 => I8Frame { u: &xq[r * fbx..(r + 1) * fbx], quant: xquant[r] },
                            _ => st.h_frame(l - 1, fb),
                        };
                        fr[1] = st.h_frame(l, fb);
                        Ok(())
                    },
                    ep,
                )?;
            }
            for i in 0..n {
                let st = lstm_of(states, i, slot)?;
                let gates = &mut sc.gates[i * g..(i + 1) * g];
                k.lstm_cell_forward(gates, &st.c[layer.clone()], &mut sc.c_new[..hs], &mut st.h[layer.clone()])?;
                st.c[layer.clone()].copy_from_slice(&sc.c_new[..hs]);
                st.quantize_h(k, l, fb)?;
            }
        }
        let top = self.stack.layers() - 1;
        let ro: &[&mut crate::stream::ForecastState] = states;
        let ep = I8Epilogue { bias: Some(&w.head.bias), relu: false };
        k.gemm_t_i8_frames(
            out,
            &q.head,
            n,
            |r, fr| {
                fr[0] = lstm_ref(ro, r, slot)?.h_frame(top, fb);
                Ok(())
            },
            ep,
        )
    }

    /// The weights of the per-frame path: `W_ih`, `W_hh` and `b_ih + b_hh`
    /// per layer, and the head.
    pub(crate) fn pack(&self, flat: &[f32], precision: crate::model::WeightPrecision) -> LstmPacked {
        // At int8 the steps read the frames matrices of `LstmInt8`, built
        // from the f32 copies below (which batched f32 steps would read). A
        // frame is at most `int8::CHUNK` inputs: a network with a wider
        // input or hidden state takes the chunked int8 products of its
        // `PLinear`s instead (building its frames panicked).
        let fits = |n: usize| frame_bytes(n) <= dram_kernels::int8::CHUNK;
        let widths_fit = fits(self.stack.hidden())
            && (0..self.stack.layers()).all(|l| self.stack.layer(l).is_some_and(|d| fits(d.input())));
        let int8 = precision == crate::model::WeightPrecision::Int8 && widths_fit;
        let precision = if int8 { crate::model::WeightPrecision::F32 } else { precision };
        let layers: Vec<(PLinear, PLinear)> = (0..self.stack.layers())
            .filter_map(|l| Some((self.stack.layer(l)?, self.stack.layer_offset(l)?)))
            .map(|(ld, off)| {
                let lp = &flat[off..off + ld.param_len()];
                let (b_ih, b_hh) = (&lp[ld.b_ih_offset()..ld.b_hh_offset()], &lp[ld.b_hh_offset()..ld.param_len()]);
                let bias: Vec<f32> = b_ih.iter().zip(b_hh).map(|(a, b)| a + b).collect();
                let w_ih = PLinear::new(lp[ld.w_ih_offset()..ld.w_hh_offset()].to_vec(), bias, ld.input(), precision);
                let w_hh = PLinear::new(
                    lp[ld.w_hh_offset()..ld.b_ih_offset()].to_vec(),
                    vec![0.0; 4 * ld.hidden()],
                    ld.hidden(),
                    precision,
                );
                (w_ih, w_hh)
            })
            .collect();
        let hp = self.head_params(flat);
        let hs = self.stack.hidden();
        let head = PLinear::from_conv(hp.weight, hp.bias, hs, 1, precision, false);
        // Every width fits a frame (checked above), and the f32 copies hold
        // `[in + H, 4H]` and `[H, p]` values: the quantisation cannot fail.
        let int8 = int8
            .then(|| {
                let layers = layers
                    .iter()
                    .map(|(w_ih, w_hh)| {
                        let bt: Vec<f32> = w_ih.wt.iter().chain(w_hh.wt.iter()).copied().collect();
                        I8Matrix::quantize_parts(&bt, &[w_ih.cols, w_hh.cols], 4 * hs).ok()
                    })
                    .collect::<Option<Vec<_>>>()?;
                let head = I8Matrix::quantize_parts(&head.wt, &[hs], self.p).ok()?;
                Some(LstmInt8 { layers, head })
            })
            .flatten();
        LstmPacked { layers, head, int8 }
    }

    pub(crate) fn stream(&self) -> LstmNetStream {
        let (hs, n, layers) = (self.stack.hidden(), self.stack.state_len(), self.stack.layers());
        LstmNetStream {
            h: vec![0.0; n],
            c: vec![0.0; n],
            gates: vec![0.0; 4 * hs],
            c_new: vec![0.0; hs],
            hq: vec![0; layers * frame_bytes(hs)],
            hquant: vec![FrameQuant::ZERO; layers],
            hq_fresh: true,
            xq: vec![0; frame_bytes(self.d_in)],
        }
    }

    /// One frame with the packed weights; allocation-free.
    pub(crate) fn step(
        &self,
        k: &Kernels,
        w: &LstmPacked,
        x_t: &[f32],
        s: &mut LstmNetStream,
        out_t: &mut [f32],
    ) -> Result<(), ShapeError> {
        ShapeError::check_len("lstm_net_step", "x_t", self.d_in, x_t.len())?;
        let hs = self.stack.hidden();
        if let Some(q) = &w.int8 {
            return self.step_int8(k, w, q, x_t, s, out_t);
        }
        s.hq_fresh = false;
        for (l, (w_ih, w_hh)) in w.layers.iter().enumerate() {
            let (below, rest) = s.h.split_at_mut(l * hs);
            let h_l = &mut rest[..hs];
            let input: &[f32] = if l == 0 { x_t } else { &below[(l - 1) * hs..] };
            w_ih.apply(k, input, &mut s.gates)?;
            w_hh.mul(k, 1.0, h_l, &mut s.gates)?;
            let c_l = &mut s.c[l * hs..(l + 1) * hs];
            k.lstm_cell_forward(&mut s.gates, c_l, &mut s.c_new, h_l)?;
            c_l.copy_from_slice(&s.c_new);
        }
        let top = &s.h[(self.stack.layers() - 1) * hs..];
        w.head.apply(k, top, out_t)
    }

    /// [`LstmNet::step`] with int8 weights: per layer one frames product
    /// over the quantised input and hidden state (see
    /// [`LstmNet::step_batch_int8`]), the cell, and the new `h` quantised
    /// once into the stream.
    fn step_int8(
        &self,
        k: &Kernels,
        w: &LstmPacked,
        q: &LstmInt8,
        x_t: &[f32],
        s: &mut LstmNetStream,
        out_t: &mut [f32],
    ) -> Result<(), ShapeError> {
        let hs = self.stack.hidden();
        let fb = frame_bytes(hs);
        s.sync_hq(k)?;
        let xquant = k.quantize_frame(x_t, &mut s.xq)?;
        for (l, (wl, (w_ih, _))) in q.layers.iter().zip(&w.layers).enumerate() {
            let input = match l {
                0 => I8Frame { u: &s.xq, quant: xquant },
                _ => h_frame(&s.hq, &s.hquant, l - 1, fb),
            };
            let ep = I8Epilogue { bias: Some(&w_ih.bias), relu: false };
            k.gemv_t_i8_frames(&mut s.gates, wl, &[input, h_frame(&s.hq, &s.hquant, l, fb)], ep)?;
            let c_l = &mut s.c[l * hs..(l + 1) * hs];
            k.lstm_cell_forward(&mut s.gates, c_l, &mut s.c_new, &mut s.h[l * hs..(l + 1) * hs])?;
            c_l.copy_from_slice(&s.c_new);
            s.quantize_h(k, l, fb)?;
        }
        let top = s.h_frame(self.stack.layers() - 1, fb);
        k.gemv_t_i8_frames(out_t, &q.head, &[top], I8Epilogue { bias: Some(&w.head.bias), relu: false })
    }
}

/// The int8 copy of an LSTM network's per-frame weights: per layer one
/// frames matrix of `[W_ih^T; W_hh^T]` (`I8Matrix::quantize_parts`: frame 0
/// the layer's input, frame 1 its hidden state, each quantised by its own
/// range, as the two products quantised them before), and the head over the
/// top layer's quantised hidden state. One product per layer, not two, and
/// each `h` quantised once, not three times.
#[derive(Debug, Clone)]
pub(crate) struct LstmInt8 {
    layers: Vec<I8Matrix>,
    head: I8Matrix,
}

/// The packed per-frame weights of an LSTM network.
#[derive(Debug, Clone)]
pub(crate) struct LstmPacked {
    layers: Vec<(PLinear, PLinear)>,
    head: PLinear,
    /// At int8, what the steps read instead of `layers` and `head`'s weights.
    int8: Option<LstmInt8>,
}

impl LstmPacked {
    pub(crate) fn bytes(&self) -> usize {
        match &self.int8 {
            Some(q) => {
                let biases =
                    self.layers.iter().map(|(a, _)| 4 * a.bias.len()).sum::<usize>() + 4 * self.head.bias.len();
                q.layers.iter().map(I8Matrix::bytes).sum::<usize>() + q.head.bytes() + biases
            }
            None => {
                self.layers.iter().map(|(a, b)| a.bytes() + b.bytes() - 4 * b.bias.len()).sum::<usize>()
                    + self.head.bytes()
            }
        }
    }
}

/// Scratch of batched steps, reused across frames.
#[derive(Debug, Default, Clone)]
pub(crate) struct LstmBatchScratch {
    i8: dram_kernels::int8::I8RowScratch,
    hprev: Vec<f32>,
    gates: Vec<f32>,
    c_new: Vec<f32>,
    h_new: Vec<f32>,
    /// Int8: each stream's input quantised, `[n * frame_bytes(d_in)]`, and how.
    xq: Vec<u8>,
    xquant: Vec<FrameQuant>,
}

/// Streaming state of one LSTM network: `(h, c)` per layer, `[layers * H]`.
#[derive(Debug, Clone)]
pub(crate) struct LstmNetStream {
    h: Vec<f32>,
    c: Vec<f32>,
    gates: Vec<f32>,
    c_new: Vec<f32>,
    /// Int8 steps: each layer's `h` quantised (`[layers * frame_bytes(H)]`)
    /// and how, and whether they hold the current `h` (a step at another
    /// precision leaves them stale; the next int8 step quantises `h` again,
    /// the same bytes as if they had been kept).
    hq: Vec<u8>,
    hquant: Vec<FrameQuant>,
    hq_fresh: bool,
    /// A single int8 step's quantised input, `[frame_bytes(d_in)]`.
    xq: Vec<u8>,
}

impl LstmNetStream {
    pub(crate) fn reset(&mut self) {
        self.h.fill(0.0);
        self.c.fill(0.0);
        self.hq_fresh = false;
    }

    /// Layer `l`'s quantised `h` as a frame of `fb` bytes.
    fn h_frame(&self, l: usize, fb: usize) -> I8Frame<'_> {
        h_frame(&self.hq, &self.hquant, l, fb)
    }

    /// Quantises layer `l`'s `h` into its frame of `fb` bytes.
    fn quantize_h(&mut self, k: &Kernels, l: usize, fb: usize) -> Result<(), ShapeError> {
        let hs = self.c_new.len();
        self.hquant[l] = k.quantize_frame(&self.h[l * hs..(l + 1) * hs], &mut self.hq[l * fb..(l + 1) * fb])?;
        Ok(())
    }

    /// Makes the quantised `h` of every layer current.
    fn sync_hq(&mut self, k: &Kernels) -> Result<(), ShapeError> {
        if !self.hq_fresh {
            let fb = frame_bytes(self.c_new.len());
            for l in 0..self.hquant.len() {
                self.quantize_h(k, l, fb)?;
            }
            self.hq_fresh = true;
        }
        Ok(())
    }
}

/// Layer `l`'s frame of a stream's quantised hidden states `hq` (`fb` bytes
/// per layer) and their quantisations (the fields, so that a step can
/// borrow them next to its other scratch).
fn h_frame<'a>(hq: &'a [u8], hquant: &[FrameQuant], l: usize, fb: usize) -> I8Frame<'a> {
    I8Frame { u: &hq[l * fb..(l + 1) * fb], quant: hquant[l] }
}

/// Stream `slot` of state `i` as an LSTM network's stream, shared.
fn lstm_ref<'a>(
    states: &'a [&mut crate::stream::ForecastState],
    i: usize,
    slot: usize,
) -> Result<&'a LstmNetStream, ShapeError> {
    match states.get(i).map(|s| s.net_stream_ref(slot)) {
        Some(crate::model::NetStream::Lstm(s)) => Ok(s),
        _ => Err(ShapeError::Mismatch {
            op: "step_batch",
            what: "streaming state of another variant",
            left: i,
            right: slot,
        }),
    }
}

/// Stream `slot` of state `i` as a Lstm network's stream.
fn lstm_of<'a>(
    states: &'a mut [&mut crate::stream::ForecastState],
    i: usize,
    slot: usize,
) -> Result<&'a mut LstmNetStream, ShapeError> {
    match states[i].net_stream(slot) {
        crate::model::NetStream::Lstm(s) => Ok(s),
        _ => Err(ShapeError::Mismatch {
            op: "step_batch",
            what: "streaming state of another variant",
            left: i,
            right: slot,
        }),
    }
}

#[cfg(test)]
mod tests {
    use crate::config::{Kind, Variant};
    use crate::model::WeightPrecision;
    use crate::model::testutil::scaled_model;
    use dram_testing::Rng;

    /// Int8 steps read each layer's `h` quantised in the stream; after a
    /// reset or steps at another precision they quantise `h` again, so the
    /// forecast depends on the state's `h` and `c` only: two histories that
    /// reach the same `(h, c)` (a reset after int8 steps, a fresh state)
    /// forecast the same bits.
    #[test]
    fn int8_hidden_frames_follow_resets_and_other_precisions() {
        let k = dram_kernels::kernels();
        let f32m = scaled_model(Kind::Dram, Variant::Lstm, 41, 0.5);
        let mut i8m = f32m.clone();
        i8m.set_weight_precision(WeightPrecision::Int8);
        let mut rng = Rng::new(8);
        let frames: Vec<_> = (0..30)
            .map(|_| {
                (
                    rng.vec_f32(3, -1.0, 1.0),
                    rng.vec_f32(8, -1.0, 1.0),
                    rng.vec_f32(3, -1.0, 1.0),
                    rng.vec_f32(8, -1.0, 1.0),
                )
            })
            .collect();
        let run = |m: &crate::Model, s: &mut crate::ForecastState, range: std::ops::Range<usize>| -> Vec<u32> {
            let mut out = Vec::new();
            for (x, y, xh, yh) in &frames[range] {
                let o = m.step_observed(k, s, x, y, xh, yh).unwrap();
                out.extend(o.pose.iter().chain(o.delta.unwrap_or(&[])).map(|v| v.to_bits()));
            }
            out
        };
        // int8, reset, f32, int8 against fresh, f32, int8.
        let mut a = i8m.new_state();
        run(&i8m, &mut a, 0..10);
        a.reset();
        let fa = run(&f32m, &mut a, 10..20);
        let ia = run(&i8m, &mut a, 20..30);
        let mut b = f32m.new_state();
        let fb = run(&f32m, &mut b, 10..20);
        let ib = run(&i8m, &mut b, 20..30);
        assert!(fa == fb, "f32 steps after a reset");
        assert!(ia == ib, "int8 steps after f32 ones");
        // The same with the f32 steps batched.
        let mut g = i8m.new_state();
        run(&i8m, &mut g, 0..10);
        g.reset();
        // (Batched f32 steps sum in another order than single ones, so
        // the reference is a fresh state through the same batched steps.)
        let batched = |s: &mut crate::ForecastState| {
            let mut stepper = crate::BatchStepper::new();
            let (mut pose, mut delta) = (vec![0.0f32; 8], vec![0.0f32; 8]);
            for (x, y, xh, yh) in &frames[10..20] {
                let avatar_pose = Some(&y[..]);
                let inputs = crate::BatchInputs {
                    avatar_audio: x,
                    human_audio: xh,
                    human_pose: yh,
                    avatar_pose,
                    observed: None,
                };
                f32m.step_batch(k, &mut stepper, &mut [s], &inputs, &mut pose, Some(&mut delta)).unwrap();
            }
        };
        batched(&mut g);
        let mut h = i8m.new_state();
        batched(&mut h);
        assert!(run(&i8m, &mut g, 20..30) == run(&i8m, &mut h, 20..30), "int8 steps after batched f32 ones");
        // int8, reset, int8 against fresh int8.
        let mut c = i8m.new_state();
        run(&i8m, &mut c, 0..10);
        c.reset();
        let ic = run(&i8m, &mut c, 20..30);
        let mut d = i8m.new_state();
        assert!(ic == run(&i8m, &mut d, 20..30), "int8 steps after a reset");
        // And int8 is what ran: it differs from f32 on the same history.
        let mut e = f32m.new_state();
        run(&f32m, &mut e, 10..20);
        assert_ne!(ia, run(&f32m, &mut e, 20..30));
    }
}
