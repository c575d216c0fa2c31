//! The LSTM temporal network of MODEL.md: a `dram-lstm` stack of `layers`
//! layers of hidden size `H` (PyTorch `nn.LSTM`, zero initial state), then a
//! per-frame linear head `H -> p` (a 1x1 convolution of `dram-conv`).
//!
//! Tensors: `{net}.lstm.weight_ih_l{k} [4H, d_in]`, `.weight_hh_l{k} [4H, H]`,
//! `.bias_ih_l{k} [4H]`, `.bias_hh_l{k} [4H]` per layer, then
//! `{net}.head.weight [p, H]`, `{net}.head.bias [p]`.

use crate::config::LstmSize;
use crate::layout::ParamLayout;
use crate::packed::PLinear;
use dram_conv::{ConvDims, ConvGrads, ConvParams, ConvWorkspace, SeqDims, conv1d_backward, conv1d_forward};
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

    pub(crate) fn forward(
        &self,
        k: &Kernels,
        flat: &[f32],
        seq: SeqDims,
        x: &[f32],
        out: &mut [f32],
        cache: &mut Option<LstmStack>,
        ws: &mut ConvWorkspace,
    ) -> Result<(), ShapeError> {
        ShapeError::check_len("lstm_net_forward", "params", self.len, flat.len())?;
        let stack = cache.get_or_insert_with(|| LstmStack::new(self.stack));
        if stack.dims() != self.stack {
            *stack = LstmStack::new(self.stack);
        }
        let sl = self.stack.param_len();
        let h = stack.forward(k, x, InitState::default(), &flat[..sl], lseq(seq))?;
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
        stack.backward(
            k,
            &mut dstack[..sl],
            InputGrads { dx, dh0: None, dc0: None },
            OutputGrads { dh_out: dh, dh_last: None, dc_last: None },
            x,
            &flat[..sl],
        )
    }

    /// One frame of `n` streams at once: `x[n, d_in]` in, `out[n, p]` out.
    /// Each layer multiplies the stacked inputs and hidden states by `W_ih`
    /// and `W_hh` once for all streams, then runs the fused cell per stream.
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
            w_hh.mul_add_batch(k, &sc.hprev, n, &mut sc.gates, &mut sc.i8)?;
            for i in 0..n {
                let st = lstm_of(states, i, slot)?;
                let (c_new, h_new) = (&mut sc.c_new[i * hs..(i + 1) * hs], &mut sc.h_new[i * hs..(i + 1) * hs]);
                k.lstm_cell_forward(&mut sc.gates[i * g..(i + 1) * g], &st.c[layer.clone()], c_new, h_new)?;
                st.c[layer.clone()].copy_from_slice(c_new);
                st.h[layer.clone()].copy_from_slice(h_new);
            }
        }
        w.head.apply_batch_act(k, &sc.h_new, n, out, false, &mut sc.i8)
    }

    /// The weights of the per-frame path: `W_ih`, `W_hh` and `b_ih + b_hh`
    /// per layer, and the head.
    pub(crate) fn pack(&self, flat: &[f32], precision: crate::model::WeightPrecision) -> LstmPacked {
        let layers = (0..self.stack.layers())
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
        LstmPacked { layers, head: PLinear::from_conv(hp.weight, hp.bias, self.stack.hidden(), 1, precision, false) }
    }

    pub(crate) fn stream(&self) -> LstmNetStream {
        let (hs, n) = (self.stack.hidden(), self.stack.state_len());
        LstmNetStream { h: vec![0.0; n], c: vec![0.0; n], gates: vec![0.0; 4 * hs], c_new: vec![0.0; hs] }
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
}

/// The packed per-frame weights of an LSTM network.
#[derive(Debug, Clone)]
pub(crate) struct LstmPacked {
    layers: Vec<(PLinear, PLinear)>,
    head: PLinear,
}

impl LstmPacked {
    pub(crate) fn bytes(&self) -> usize {
        self.layers.iter().map(|(a, b)| a.bytes() + b.bytes() - 4 * b.bias.len()).sum::<usize>() + self.head.bytes()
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
}

/// Streaming state of one LSTM network: `(h, c)` per layer, `[layers * H]`.
#[derive(Debug, Clone)]
pub(crate) struct LstmNetStream {
    h: Vec<f32>,
    c: Vec<f32>,
    gates: Vec<f32>,
    c_new: Vec<f32>,
}

impl LstmNetStream {
    pub(crate) fn reset(&mut self) {
        self.h.fill(0.0);
        self.c.fill(0.0);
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
