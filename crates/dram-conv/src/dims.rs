//! Shapes and parameter views of a dilated causal convolution.

use dram_kernels::ShapeError;

/// The shape of one causal dilated convolution `in_ch -> out_ch`, kernel `kernel`, dilation `dilation`.
///
/// The weight is PyTorch's `Conv1d.weight`: `[out_ch, in_ch, kernel]`, row-major;
/// tap `j` multiplies the frame `(kernel-1-j)*dilation` steps in the past, so
/// `W[:, :, kernel-1]` multiplies the current frame.
///
/// The fields are private, so every `ConvDims` passed [`ConvDims::new`]'s
/// checks (a literal with `kernel: 0` made the streaming constructors panic):
///
/// ```compile_fail
/// let d = dram_conv::ConvDims { in_ch: 2, out_ch: 1, kernel: 0, dilation: 1 };
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConvDims {
    pub(crate) in_ch: usize,
    pub(crate) out_ch: usize,
    pub(crate) kernel: usize,
    pub(crate) dilation: usize,
}

impl ConvDims {
    /// Input channels.
    pub fn in_ch(&self) -> usize {
        self.in_ch
    }

    /// Output channels.
    pub fn out_ch(&self) -> usize {
        self.out_ch
    }

    /// Kernel size `K >= 1`.
    pub fn kernel(&self) -> usize {
        self.kernel
    }

    /// Dilation `d >= 1`.
    pub fn dilation(&self) -> usize {
        self.dilation
    }

    /// Validated dims: `kernel >= 1`, `dilation >= 1`, and every derived size fits `usize`.
    pub fn new(in_ch: usize, out_ch: usize, kernel: usize, dilation: usize) -> Result<ConvDims, ShapeError> {
        let op = "ConvDims::new";
        if kernel == 0 {
            return Err(ShapeError::Dim { op, arg: "kernel", value: 0, requirement: ">= 1" });
        }
        if dilation == 0 {
            return Err(ShapeError::Dim { op, arg: "dilation", value: 0, requirement: ">= 1" });
        }
        let d = ConvDims { in_ch, out_ch, kernel, dilation };
        ShapeError::product(op, "weight", &[out_ch, in_ch, kernel])?;
        ShapeError::product(op, "history", &[kernel - 1, dilation, in_ch.max(1)])?;
        Ok(d)
    }

    /// A 1x1 convolution (the TCN downsample, or a per-frame linear layer
    /// whose `[out, in]` weight is the `[out, in, 1]` conv weight).
    pub fn pointwise(in_ch: usize, out_ch: usize) -> Result<ConvDims, ShapeError> {
        ConvDims::new(in_ch, out_ch, 1, 1)
    }

    /// Elements of the weight `[out_ch, in_ch, kernel]`.
    pub fn weight_len(&self) -> usize {
        self.out_ch * self.in_ch * self.kernel
    }

    /// Frames of history a streaming step keeps: `(kernel - 1) * dilation`.
    pub fn history(&self) -> usize {
        (self.kernel - 1) * self.dilation
    }

    /// Validates the parameter views.
    pub(crate) fn check_params(&self, op: &'static str, weight: usize, bias: usize) -> Result<(), ShapeError> {
        ShapeError::check_len(op, "weight", self.weight_len(), weight)?;
        ShapeError::check_len(op, "bias", self.out_ch, bias)
    }
}

/// The shape of a batch of equal-length sequences, laid out `[batch, time, channels]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SeqDims {
    /// Number of sequences.
    pub batch: usize,
    /// Frames per sequence.
    pub time: usize,
}

impl SeqDims {
    /// `batch` sequences of `time` frames.
    pub fn new(batch: usize, time: usize) -> SeqDims {
        SeqDims { batch, time }
    }

    /// Frames in the batch, `batch * time`, checked.
    pub fn frames(&self, op: &'static str) -> Result<usize, ShapeError> {
        ShapeError::product(op, "batch*time", &[self.batch, self.time])
    }

    /// Elements of a `[batch, time, ch]` buffer, checked.
    pub fn len(&self, op: &'static str, arg: &'static str, ch: usize) -> Result<usize, ShapeError> {
        ShapeError::product(op, arg, &[self.batch, self.time, ch])
    }
}

/// The parameters of one convolution: views into a caller-owned flat buffer.
#[derive(Debug, Clone, Copy)]
pub struct ConvParams<'a, T = f32> {
    /// `[out_ch, in_ch, kernel]`.
    pub weight: &'a [T],
    /// `[out_ch]`.
    pub bias: &'a [T],
}

impl<'a, T> ConvParams<'a, T> {
    /// Splits a flat `[weight; bias]` buffer of `weight_len() + out_ch` elements.
    pub fn from_flat(dims: &ConvDims, flat: &'a [T]) -> Result<Self, ShapeError> {
        ShapeError::check_len("ConvParams::from_flat", "flat", dims.weight_len() + dims.out_ch, flat.len())?;
        let (weight, bias) = flat.split_at(dims.weight_len());
        Ok(ConvParams { weight, bias })
    }
}

/// The gradients of one convolution's parameters, accumulated with `+=`.
#[derive(Debug)]
pub struct ConvGrads<'a, T = f32> {
    /// `[out_ch, in_ch, kernel]`.
    pub dweight: &'a mut [T],
    /// `[out_ch]`.
    pub dbias: &'a mut [T],
}

impl<'a, T> ConvGrads<'a, T> {
    /// Splits a flat `[dweight; dbias]` buffer of `weight_len() + out_ch` elements.
    pub fn from_flat(dims: &ConvDims, flat: &'a mut [T]) -> Result<Self, ShapeError> {
        ShapeError::check_len("ConvGrads::from_flat", "flat", dims.weight_len() + dims.out_ch, flat.len())?;
        let (dweight, dbias) = flat.split_at_mut(dims.weight_len());
        Ok(ConvGrads { dweight, dbias })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dims_validate_kernel_and_dilation() {
        assert_eq!(
            ConvDims::new(2, 3, 0, 1).unwrap_err(),
            ShapeError::Dim { op: "ConvDims::new", arg: "kernel", value: 0, requirement: ">= 1" }
        );
        assert!(ConvDims::new(2, 3, 2, 0).is_err());
        assert!(ConvDims::new(usize::MAX, 2, 2, 1).is_err());
        let d = ConvDims::new(2, 3, 3, 4).unwrap();
        assert_eq!((d.weight_len(), d.history()), (18, 8));
        assert_eq!(ConvDims::pointwise(5, 7).unwrap().history(), 0);
    }

    #[test]
    fn flat_views_split_weight_then_bias() {
        let d = ConvDims::new(1, 2, 2, 1).unwrap();
        let flat = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let p = ConvParams::from_flat(&d, &flat).unwrap();
        assert_eq!((p.weight, p.bias), (&flat[..4], &flat[4..]));
        assert!(ConvParams::from_flat(&d, &flat[..5]).is_err());
        let mut g = [0.0; 6];
        let gr = ConvGrads::from_flat(&d, &mut g).unwrap();
        assert_eq!((gr.dweight.len(), gr.dbias.len()), (4, 2));
    }
}
