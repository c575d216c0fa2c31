//! Views into caller-owned buffers: a layer's parameters ([`LstmParams`]) and
//! gradients ([`LstmGrads`]), the optional initial state of a pass
//! ([`InitState`]), the gradients arriving at its outputs ([`OutputGrads`])
//! and the input gradients it accumulates ([`InputGrads`]).
//!
//! Every view is generic over the scalar (`f32` by default; the reference
//! also runs on `f64`). Lengths are validated by every function that takes a
//! view, and once more by the constructors.

use crate::dims::LstmDims;
use dram_kernels::ShapeError;

/// The parameters of one layer (PyTorch names and row-major shapes):
/// `w_ih` = `weight_ih_l{k}` `[4H, d_in]`, `w_hh` = `weight_hh_l{k}` `[4H, H]`,
/// `b_ih` = `bias_ih_l{k}` `[4H]`, `b_hh` = `bias_hh_l{k}` `[4H]`, with gate
/// blocks `i | f | g | o` along the `4H` rows.
#[derive(Debug, Clone, Copy)]
pub struct LstmParams<'a, T = f32> {
    /// The layer's sizes.
    pub dims: LstmDims,
    /// `[4H, d_in]`.
    pub w_ih: &'a [T],
    /// `[4H, H]`.
    pub w_hh: &'a [T],
    /// `[4H]`.
    pub b_ih: &'a [T],
    /// `[4H]`.
    pub b_hh: &'a [T],
}

impl<'a, T> LstmParams<'a, T> {
    /// The four tensors, checked against `dims`.
    pub fn new(dims: LstmDims, w_ih: &'a [T], w_hh: &'a [T], b_ih: &'a [T], b_hh: &'a [T]) -> Result<Self, ShapeError> {
        let p = LstmParams { dims, w_ih, w_hh, b_ih, b_hh };
        p.check("LstmParams::new")?;
        Ok(p)
    }

    /// Splits a flat buffer of exactly `dims.param_len()` elements in the
    /// order `w_ih, w_hh, b_ih, b_hh`.
    pub fn from_flat(dims: LstmDims, flat: &'a [T]) -> Result<Self, ShapeError> {
        ShapeError::check_len("LstmParams::from_flat", "params", dims.param_len(), flat.len())?;
        let (w_ih, rest) = flat.split_at(dims.w_ih_len());
        let (w_hh, rest) = rest.split_at(dims.w_hh_len());
        let (b_ih, b_hh) = rest.split_at(dims.b_len());
        Ok(LstmParams { dims, w_ih, w_hh, b_ih, b_hh })
    }

    /// Checks every length against `dims`, naming the tensor for `op`.
    pub fn check(&self, op: &'static str) -> Result<(), ShapeError> {
        let d = self.dims;
        ShapeError::check_len(op, "w_ih", d.w_ih_len(), self.w_ih.len())?;
        ShapeError::check_len(op, "w_hh", d.w_hh_len(), self.w_hh.len())?;
        ShapeError::check_len(op, "b_ih", d.b_len(), self.b_ih.len())?;
        ShapeError::check_len(op, "b_hh", d.b_len(), self.b_hh.len())
    }
}

/// The gradients of one layer's parameters, laid out as [`LstmParams`].
/// Backward passes always accumulate into them (`+=`); zero them yourself
/// between steps.
#[derive(Debug)]
pub struct LstmGrads<'a, T = f32> {
    /// The layer's sizes.
    pub dims: LstmDims,
    /// `[4H, d_in]`.
    pub dw_ih: &'a mut [T],
    /// `[4H, H]`.
    pub dw_hh: &'a mut [T],
    /// `[4H]`.
    pub db_ih: &'a mut [T],
    /// `[4H]`.
    pub db_hh: &'a mut [T],
}

impl<'a, T> LstmGrads<'a, T> {
    /// The four tensors, checked against `dims`.
    pub fn new(
        dims: LstmDims,
        dw_ih: &'a mut [T],
        dw_hh: &'a mut [T],
        db_ih: &'a mut [T],
        db_hh: &'a mut [T],
    ) -> Result<Self, ShapeError> {
        let g = LstmGrads { dims, dw_ih, dw_hh, db_ih, db_hh };
        g.check("LstmGrads::new")?;
        Ok(g)
    }

    /// Splits a flat buffer of exactly `dims.param_len()` elements in the
    /// order `dw_ih, dw_hh, db_ih, db_hh`.
    pub fn from_flat(dims: LstmDims, flat: &'a mut [T]) -> Result<Self, ShapeError> {
        ShapeError::check_len("LstmGrads::from_flat", "grads", dims.param_len(), flat.len())?;
        let (dw_ih, rest) = flat.split_at_mut(dims.w_ih_len());
        let (dw_hh, rest) = rest.split_at_mut(dims.w_hh_len());
        let (db_ih, db_hh) = rest.split_at_mut(dims.b_len());
        Ok(LstmGrads { dims, dw_ih, dw_hh, db_ih, db_hh })
    }

    /// Checks every length against `dims`, naming the tensor for `op`.
    pub fn check(&self, op: &'static str) -> Result<(), ShapeError> {
        let d = self.dims;
        ShapeError::check_len(op, "dw_ih", d.w_ih_len(), self.dw_ih.len())?;
        ShapeError::check_len(op, "dw_hh", d.w_hh_len(), self.dw_hh.len())?;
        ShapeError::check_len(op, "db_ih", d.b_len(), self.db_ih.len())?;
        ShapeError::check_len(op, "db_hh", d.b_len(), self.db_hh.len())
    }
}

/// The initial state of a forward pass. `None` means zeros (PyTorch's
/// default). Shapes: `[B, H]` for one layer, `[layers, B, H]` for a stack
/// (PyTorch's `(h_0, c_0)` layout).
#[derive(Debug, Clone, Copy)]
pub struct InitState<'a, T = f32> {
    /// Initial hidden state.
    pub h0: Option<&'a [T]>,
    /// Initial cell state.
    pub c0: Option<&'a [T]>,
}

impl<T> Default for InitState<'_, T> {
    fn default() -> Self {
        InitState { h0: None, c0: None }
    }
}

impl<'a, T> InitState<'a, T> {
    /// Zero initial state.
    pub fn zero() -> Self {
        InitState { h0: None, c0: None }
    }

    /// The given `(h0, c0)`.
    pub fn new(h0: &'a [T], c0: &'a [T]) -> Self {
        InitState { h0: Some(h0), c0: Some(c0) }
    }
}

/// The gradients of a loss with respect to the outputs of a forward pass.
#[derive(Debug, Clone, Copy)]
pub struct OutputGrads<'a, T = f32> {
    /// Gradient of the output sequence `[B, T, H]`.
    pub dh_out: &'a [T],
    /// Gradient of the final hidden state `h_T` (`[B, H]`, or
    /// `[layers, B, H]` for a stack), if the loss reads it directly. For
    /// the top layer this adds to `dh_out` at `T-1`.
    pub dh_last: Option<&'a [T]>,
    /// Gradient of the final cell state `c_T`, same shape as `dh_last`.
    pub dc_last: Option<&'a [T]>,
}

impl<'a, T> OutputGrads<'a, T> {
    /// Only the output sequence receives a gradient.
    pub fn new(dh_out: &'a [T]) -> Self {
        OutputGrads { dh_out, dh_last: None, dc_last: None }
    }
}

/// Where a backward pass accumulates (`+=`) the gradients of its inputs;
/// `None` skips that gradient (and its work).
#[derive(Debug)]
pub struct InputGrads<'a, T = f32> {
    /// Gradient of the input sequence `[B, T, d_in]`.
    pub dx: Option<&'a mut [T]>,
    /// Gradient of the initial hidden state (`[B, H]`, or `[layers, B, H]`).
    pub dh0: Option<&'a mut [T]>,
    /// Gradient of the initial cell state, same shape as `dh0`.
    pub dc0: Option<&'a mut [T]>,
}

impl<T> Default for InputGrads<'_, T> {
    fn default() -> Self {
        InputGrads { dx: None, dh0: None, dc0: None }
    }
}

impl<T> InputGrads<'_, T> {
    /// No input gradient is wanted (parameter gradients only).
    pub fn none() -> Self {
        Self::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn from_flat_splits_in_pytorch_order() {
        let d = LstmDims::new(2, 1).unwrap();
        let flat: Vec<f32> = (0..d.param_len()).map(|v| v as f32).collect();
        let p = LstmParams::from_flat(d, &flat).unwrap();
        assert_eq!(p.w_ih, &[0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]);
        assert_eq!(p.w_hh, &[8.0, 9.0, 10.0, 11.0]);
        assert_eq!(p.b_ih, &[12.0, 13.0, 14.0, 15.0]);
        assert_eq!(p.b_hh, &[16.0, 17.0, 18.0, 19.0]);
        let mut g = vec![0.0f64; d.param_len()];
        let gr = LstmGrads::from_flat(d, &mut g).unwrap();
        gr.db_hh[3] = 1.0;
        gr.dw_ih[0] = 2.0;
        assert_eq!(g[19], 1.0);
        assert_eq!(g[0], 2.0);
    }

    #[test]
    fn wrong_lengths_name_the_tensor() {
        let d = LstmDims::new(2, 1).unwrap();
        let flat = vec![0.0f32; 19];
        assert_eq!(
            LstmParams::from_flat(d, &flat).unwrap_err(),
            ShapeError::Len { op: "LstmParams::from_flat", arg: "params", expected: 20, got: 19 }
        );
        let e = LstmParams::new(d, &flat[..8], &flat[..4], &flat[..3], &flat[..4]).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "LstmParams::new", arg: "b_ih", expected: 4, got: 3 });
        let mut a = vec![0.0f32; 8];
        let mut b = vec![0.0f32; 5];
        let mut c = vec![0.0f32; 4];
        let mut e = vec![0.0f32; 4];
        let err = LstmGrads::new(d, &mut a, &mut b, &mut c, &mut e).unwrap_err();
        assert_eq!(err.to_string(), "LstmGrads::new: argument `dw_hh` has 5 elements, expected 4");
    }
}
