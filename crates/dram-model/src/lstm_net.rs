//! The LSTM temporal network of MODEL.md: a `dram-lstm` stack of `layers`
//! layers of hidden size `H` (PyTorch `nn.LSTM`, zero initial state), then a
//! per-frame linear head `H -> p` (a 1x1 convolution of `dram-conv`).
//!
//! Tensors: `{net}.lstm.weight_ih_l{k} [4H, d_in]`, `.weight_hh_l{k} [4H, H]`,
//! `.bias_ih_l{k} [4H]`, `.bias_hh_l{k} [4H]` per layer, then
//! `{net}.head.weight [p, H]`, `{net}.head.bias [p]`.

use crate::config::LstmSize;
use crate::layout::ParamLayout;
use dram_conv::{ConvDims, ConvGrads, ConvParams, ConvStream, ConvWorkspace, SeqDims, conv1d_backward, conv1d_forward};
use dram_kernels::{Kernels, ShapeError};
use dram_lstm::{InitState, InputGrads, LstmStack, LstmState, OutputGrads, StackDims};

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

    pub(crate) fn stream(&self) -> LstmNetStream {
        LstmNetStream {
            state: LstmState::new(self.stack),
            h: vec![0.0; self.stack.hidden()],
            head: ConvStream::new(self.head),
        }
    }

    pub(crate) fn step(
        &self,
        k: &Kernels,
        flat: &[f32],
        x_t: &[f32],
        s: &mut LstmNetStream,
        out_t: &mut [f32],
    ) -> Result<(), ShapeError> {
        ShapeError::check_len("lstm_net_step", "x_t", self.d_in, x_t.len())?;
        dram_lstm::step(k, &mut s.h, x_t, &mut s.state, &flat[..self.stack.param_len()])?;
        s.head.step(k, self.head_params(flat), &s.h, out_t)
    }
}

/// Streaming state of one LSTM network: `(h, c)` per layer.
#[derive(Debug, Clone)]
pub(crate) struct LstmNetStream {
    state: LstmState,
    h: Vec<f32>,
    head: ConvStream,
}

impl LstmNetStream {
    pub(crate) fn reset(&mut self) {
        self.state.reset();
    }
}
