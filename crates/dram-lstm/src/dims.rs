//! Dimensions: one layer ([`LstmDims`]), a stack of layers ([`StackDims`]), a
//! batch of sequences ([`SeqDims`]), and the overflow-checked buffer sizes
//! derived from them.
//!
//! The flat parameter layout of one layer is PyTorch's `state_dict` order,
//! every tensor row-major:
//!
//! | tensor | shape | offset |
//! |---|---|---|
//! | `weight_ih` | `[4H, d_in]` | `0` |
//! | `weight_hh` | `[4H, H]` | `4H d_in` |
//! | `bias_ih` | `[4H]` | `4H (d_in + H)` |
//! | `bias_hh` | `[4H]` | `4H (d_in + H + 1)` |
//!
//! A stack stores its layers one after the other, layer 0 first.

use dram_kernels::ShapeError;

/// The sizes of one LSTM layer: input width `d_in` and hidden size `H`.
///
/// Built by [`LstmDims::new`], which guarantees that every length below fits
/// in `isize`, so the accessors cannot overflow.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct LstmDims {
    input: usize,
    hidden: usize,
}

impl LstmDims {
    /// A layer reading `input` features and carrying `hidden` units. Zero is
    /// valid for both (the layer is then empty or reads nothing).
    pub fn new(input: usize, hidden: usize) -> Result<LstmDims, ShapeError> {
        let op = "LstmDims::new";
        let cols = input
            .checked_add(hidden)
            .and_then(|v| v.checked_add(2))
            .ok_or(ShapeError::Overflow { op, arg: "params" })?;
        let total = ShapeError::product(op, "params", &[4, hidden, cols])?;
        if total > isize::MAX as usize {
            return Err(ShapeError::Overflow { op, arg: "params" });
        }
        Ok(LstmDims { input, hidden })
    }

    /// Input width `d_in`.
    pub fn input(&self) -> usize {
        self.input
    }

    /// Hidden size `H`.
    pub fn hidden(&self) -> usize {
        self.hidden
    }

    /// `4H`: the gate rows `i | f | g | o`.
    pub fn gates(&self) -> usize {
        4 * self.hidden
    }

    /// Length of `weight_ih` `[4H, d_in]`.
    pub fn w_ih_len(&self) -> usize {
        self.gates() * self.input
    }

    /// Length of `weight_hh` `[4H, H]`.
    pub fn w_hh_len(&self) -> usize {
        self.gates() * self.hidden
    }

    /// Length of each bias `[4H]`.
    pub fn b_len(&self) -> usize {
        self.gates()
    }

    /// Length of the layer's flat parameter buffer.
    pub fn param_len(&self) -> usize {
        self.w_ih_len() + self.w_hh_len() + 2 * self.b_len()
    }

    /// Offset of `weight_ih` in the flat buffer (always 0).
    pub fn w_ih_offset(&self) -> usize {
        0
    }

    /// Offset of `weight_hh` in the flat buffer.
    pub fn w_hh_offset(&self) -> usize {
        self.w_ih_len()
    }

    /// Offset of `bias_ih` in the flat buffer.
    pub fn b_ih_offset(&self) -> usize {
        self.w_ih_len() + self.w_hh_len()
    }

    /// Offset of `bias_hh` in the flat buffer.
    pub fn b_hh_offset(&self) -> usize {
        self.b_ih_offset() + self.b_len()
    }

    /// Multiply-adds times two of the two matrix products of one frame,
    /// `2 * 4H * (d_in + H)`: the FLOP count used by the benchmarks.
    pub fn flops_per_frame(&self) -> u64 {
        2 * self.gates() as u64 * (self.input as u64 + self.hidden as u64)
    }
}

/// A stack of `layers` LSTM layers of hidden size `H`; layer 0 reads `d_in`
/// features, every other layer the `H` outputs of the layer below.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct StackDims {
    input: usize,
    hidden: usize,
    layers: usize,
}

/// One named tensor of a stack's flat parameter buffer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ParamTensor {
    /// PyTorch's name without the module prefix, e.g. `"weight_ih_l0"`
    /// (MODEL.md: `{net}.lstm.weight_ih_l0`).
    pub name: String,
    /// Offset in the stack's flat buffer.
    pub offset: usize,
    /// Row-major shape, e.g. `[4H, d_in]` or `[4H]`.
    pub shape: Vec<usize>,
}

impl ParamTensor {
    /// Number of elements.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    /// `true` if the tensor has no element.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

impl StackDims {
    /// A stack of `layers >= 1` layers; every size must fit in `isize`.
    pub fn new(input: usize, hidden: usize, layers: usize) -> Result<StackDims, ShapeError> {
        let op = "StackDims::new";
        if layers == 0 {
            return Err(ShapeError::Dim { op, arg: "layers", value: 0, requirement: ">= 1" });
        }
        let first = LstmDims::new(input, hidden)?.param_len();
        let other = LstmDims::new(hidden, hidden)?.param_len();
        let rest = other.checked_mul(layers - 1).ok_or(ShapeError::Overflow { op, arg: "params" })?;
        let total = first.checked_add(rest).ok_or(ShapeError::Overflow { op, arg: "params" })?;
        if total > isize::MAX as usize {
            return Err(ShapeError::Overflow { op, arg: "params" });
        }
        ShapeError::product(op, "state", &[layers, hidden])?;
        Ok(StackDims { input, hidden, layers })
    }

    /// Input width `d_in` of layer 0.
    pub fn input(&self) -> usize {
        self.input
    }

    /// Hidden size `H` of every layer.
    pub fn hidden(&self) -> usize {
        self.hidden
    }

    /// Number of layers.
    pub fn layers(&self) -> usize {
        self.layers
    }

    /// The dims of layer `l`, or `None` if `l >= layers`.
    pub fn layer(&self, l: usize) -> Option<LstmDims> {
        (l < self.layers)
            .then_some(LstmDims { input: if l == 0 { self.input } else { self.hidden }, hidden: self.hidden })
    }

    /// The offset of layer `l`'s parameters in the flat buffer, or `None`
    /// if `l >= layers`.
    pub fn layer_offset(&self, l: usize) -> Option<usize> {
        let first = self.layer(0)?.param_len();
        let other = self.layer(l)?.param_len();
        Some(if l == 0 { 0 } else { first + (l - 1) * other })
    }

    /// Length of the whole stack's flat parameter buffer.
    pub fn param_len(&self) -> usize {
        let first = LstmDims { input: self.input, hidden: self.hidden }.param_len();
        let other = LstmDims { input: self.hidden, hidden: self.hidden }.param_len();
        first + (self.layers - 1) * other
    }

    /// `layers * H`: the length of one sequence's `(h, c)` halves in
    /// streaming, and of `h0`/`c0` per batch element.
    pub fn state_len(&self) -> usize {
        self.layers * self.hidden
    }

    /// FLOPs of one frame through every layer (see [`LstmDims::flops_per_frame`]).
    pub fn flops_per_frame(&self) -> u64 {
        (0..self.layers).filter_map(|l| self.layer(l)).map(|d| d.flops_per_frame()).sum()
    }

    /// The named tensors of the flat buffer in order, with PyTorch's names
    /// (`weight_ih_l{k}`, `weight_hh_l{k}`, `bias_ih_l{k}`, `bias_hh_l{k}`).
    pub fn tensors(&self) -> Vec<ParamTensor> {
        let mut out = Vec::with_capacity(4 * self.layers);
        for l in 0..self.layers {
            let (Some(d), Some(base)) = (self.layer(l), self.layer_offset(l)) else {
                continue;
            };
            let g = d.gates();
            out.push(ParamTensor {
                name: format!("weight_ih_l{l}"),
                offset: base + d.w_ih_offset(),
                shape: vec![g, d.input()],
            });
            out.push(ParamTensor {
                name: format!("weight_hh_l{l}"),
                offset: base + d.w_hh_offset(),
                shape: vec![g, d.hidden()],
            });
            out.push(ParamTensor { name: format!("bias_ih_l{l}"), offset: base + d.b_ih_offset(), shape: vec![g] });
            out.push(ParamTensor { name: format!("bias_hh_l{l}"), offset: base + d.b_hh_offset(), shape: vec![g] });
        }
        out
    }
}

/// A batch of `batch` sequences of `time` frames each. Zero is valid for
/// both: the pass then does nothing (see the crate doc for `T = 0`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct SeqDims {
    /// Number of sequences `B`.
    pub batch: usize,
    /// Frames per sequence `T`.
    pub time: usize,
}

impl SeqDims {
    /// `B` sequences of `T` frames.
    pub fn new(batch: usize, time: usize) -> SeqDims {
        SeqDims { batch, time }
    }
}

/// The overflow-checked buffer sizes of one layer over one batch.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Sizes {
    /// `B`.
    pub(crate) b: usize,
    /// `T`.
    pub(crate) t: usize,
    /// `H`.
    pub(crate) h: usize,
    /// `4H`.
    pub(crate) g: usize,
    /// `d_in`.
    pub(crate) din: usize,
    /// `B T`.
    pub(crate) bt: usize,
    /// `B T d_in`.
    pub(crate) x: usize,
    /// `B T H`.
    pub(crate) out: usize,
    /// `B T 4H`.
    pub(crate) gates: usize,
    /// `B H`.
    pub(crate) state: usize,
}

impl Sizes {
    pub(crate) fn new(op: &'static str, dims: LstmDims, seq: SeqDims) -> Result<Sizes, ShapeError> {
        let (b, t, h, din) = (seq.batch, seq.time, dims.hidden(), dims.input());
        let bt = ShapeError::product(op, "x", &[b, t])?;
        let x = ShapeError::product(op, "x", &[bt, din])?;
        let gates = ShapeError::product(op, "gates", &[bt, 4, h])?;
        let state = ShapeError::product(op, "h0", &[b, h])?;
        if x > isize::MAX as usize || gates > isize::MAX as usize || state > isize::MAX as usize {
            return Err(ShapeError::Overflow { op, arg: "gates" });
        }
        Ok(Sizes { b, t, h, g: 4 * h, din, bt, x, out: bt * h, gates, state })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layer_offsets_follow_pytorch_order() {
        let d = LstmDims::new(3, 5).unwrap();
        assert_eq!((d.w_ih_len(), d.w_hh_len(), d.b_len()), (60, 100, 20));
        assert_eq!((d.w_ih_offset(), d.w_hh_offset(), d.b_ih_offset(), d.b_hh_offset()), (0, 60, 160, 180));
        assert_eq!(d.param_len(), 200);
        assert_eq!(d.flops_per_frame(), 2 * 20 * 8);
    }

    #[test]
    fn stack_layout_and_names() {
        let s = StackDims::new(3, 5, 2).unwrap();
        assert_eq!(s.layer(0), Some(LstmDims::new(3, 5).unwrap()));
        assert_eq!(s.layer(1), Some(LstmDims::new(5, 5).unwrap()));
        assert_eq!(s.layer(2), None);
        assert_eq!(s.layer_offset(1), Some(200));
        assert_eq!(s.layer_offset(2), None);
        assert_eq!(s.param_len(), 200 + 240);
        let t = s.tensors();
        let names: Vec<&str> = t.iter().map(|t| t.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "weight_ih_l0",
                "weight_hh_l0",
                "bias_ih_l0",
                "bias_hh_l0",
                "weight_ih_l1",
                "weight_hh_l1",
                "bias_ih_l1",
                "bias_hh_l1"
            ]
        );
        // Tensors tile the buffer without gaps.
        let mut at = 0;
        for x in &t {
            assert_eq!(x.offset, at, "{}", x.name);
            at += x.len();
        }
        assert_eq!(at, s.param_len());
        assert_eq!(t[4].shape, vec![20, 5]);
    }

    #[test]
    fn bad_dims_are_errors() {
        assert_eq!(
            StackDims::new(3, 5, 0).unwrap_err(),
            ShapeError::Dim { op: "StackDims::new", arg: "layers", value: 0, requirement: ">= 1" }
        );
        assert!(LstmDims::new(usize::MAX, 1).is_err());
        assert!(LstmDims::new(1, usize::MAX / 4).is_err());
        assert!(StackDims::new(1, 1 << 20, 1 << 30).is_err());
        assert!(LstmDims::new(0, 0).is_ok());
        let big = LstmDims::new(1000, 1000).unwrap();
        assert!(Sizes::new("op", big, SeqDims::new(usize::MAX, 2)).is_err());
        assert!(Sizes::new("op", big, SeqDims::new(1 << 40, 1 << 20)).is_err());
    }
}
