//! Weights packed for the per-frame path, built once from the flat
//! parameters (and rebuilt when they change):
//!
//! - TCN convolutions as `[out, K*in]` tap-major (`W[o, i, j]` at
//!   `o*K*in + j*in + i`), so a step gathers each tap with one contiguous copy
//!   from the ring buffer and runs one matrix-vector product;
//! - LSTM layers with `b_ih + b_hh` folded into one bias;
//! - optionally in IEEE half precision ([`Model::set_half_precision_weights`]):
//!   half the bytes per frame, so a paper-preset model's weights stay in L2.
//!   Sums, activations and states stay f32.

use crate::model::Model;
use dram_kernels::half::to_f16;
use dram_kernels::{GemvTDims, Kernels, ShapeError};

/// `y = bias + W x` with `W [rows, cols]`, stored transposed (input-major):
/// `wt = W^T [cols, rows]` in f32 (batched steps, and single steps by
/// default) and, with half precision on, `wt16` in f16 (single steps).
/// The transposed layout lets a step keep its outputs in registers and
/// read each weight once (`Kernels::gemv_t`).
#[derive(Debug, Clone)]
pub(crate) struct PLinear {
    pub(crate) wt: Vec<f32>,
    pub(crate) wt16: Option<Vec<u16>>,
    pub(crate) bias: Vec<f32>,
    pub(crate) cols: usize,
}

impl PLinear {
    /// From `W [rows, cols]` (f32, row-major) and the bias `[rows]`.
    pub(crate) fn new(w: Vec<f32>, bias: Vec<f32>, cols: usize, half: bool) -> PLinear {
        let rows = bias.len();
        let mut wt = vec![0.0f32; w.len()];
        for r in 0..rows {
            for c in 0..cols {
                wt[c * rows + r] = w[r * cols + c];
            }
        }
        let wt16 = half.then(|| to_f16(&wt));
        PLinear { wt, wt16, bias, cols }
    }

    /// `y = W x + beta y` (the bias not included).
    pub(crate) fn mul(&self, k: &Kernels, beta: f32, x: &[f32], y: &mut [f32]) -> Result<(), ShapeError> {
        let d = GemvTDims { k: self.cols, m: self.bias.len() };
        match &self.wt16 {
            Some(w) => k.gemv_t_f16(beta, y, w, x, d),
            None => k.gemv_t(beta, y, &self.wt, x, d),
        }
    }

    /// `y = bias + W x`.
    pub(crate) fn apply(&self, k: &Kernels, x: &[f32], y: &mut [f32]) -> Result<(), ShapeError> {
        ShapeError::check_len("packed_linear", "y", self.bias.len(), y.len())?;
        y.copy_from_slice(&self.bias);
        self.mul(k, 1.0, x, y)
    }

    /// `y[n, rows] = bias + x[n, cols] W^T` for `n` stacked inputs; allocation-free.
    pub(crate) fn apply_batch(&self, k: &Kernels, x: &[f32], n: usize, y: &mut [f32]) -> Result<(), ShapeError> {
        let rows = self.bias.len();
        let y = y.get_mut(..n * rows).ok_or(ShapeError::Len {
            op: "packed_linear_batch",
            arg: "y",
            expected: n * rows,
            got: 0,
        })?;
        for r in y.chunks_exact_mut(rows.max(1)) {
            r.copy_from_slice(&self.bias);
        }
        k.gemm_packed(1.0, y, x, &self.wt, dram_kernels::PackedDims { n, k: self.cols, m: rows })
    }

    /// A linear layer from a PyTorch-layout conv weight `[out, in, K]`
    /// (tap-major repack) or a `[out, in]` matrix (`kernel = 1`).
    pub(crate) fn from_conv(weight: &[f32], bias: &[f32], in_ch: usize, kernel: usize, half: bool) -> PLinear {
        let out = bias.len();
        let mut w = vec![0.0f32; out * in_ch * kernel];
        for o in 0..out {
            for i in 0..in_ch {
                for j in 0..kernel {
                    w[o * kernel * in_ch + j * in_ch + i] = weight[(o * in_ch + i) * kernel + j];
                }
            }
        }
        PLinear::new(w, bias.to_vec(), in_ch * kernel, half)
    }

    /// Bytes a single-stream step reads.
    pub(crate) fn bytes(&self) -> usize {
        self.wt16.as_ref().map_or(4 * self.wt.len(), |w| 2 * w.len()) + 4 * self.bias.len()
    }
}

/// The packed weights of every network of a model.
#[derive(Debug, Clone)]
pub(crate) struct Packed {
    pub(crate) nets: Vec<NetPacked>,
}

#[derive(Debug, Clone)]
pub(crate) enum NetPacked {
    Tcn(crate::tcn::TcnPacked),
    Lstm(crate::lstm_net::LstmPacked),
}

impl Packed {
    pub(crate) fn build(model: &Model, half: bool) -> Packed {
        let nets = model
            .nets()
            .iter()
            .enumerate()
            .map(|(slot, n)| match n {
                crate::model::Net::Tcn(t) => NetPacked::Tcn(t.pack(model.net_params(slot), half)),
                crate::model::Net::Lstm(l) => NetPacked::Lstm(l.pack(model.net_params(slot), half)),
            })
            .collect();
        Packed { nets }
    }

    /// Bytes of weights a step reads.
    pub(crate) fn bytes(&self) -> usize {
        self.nets
            .iter()
            .map(|n| match n {
                NetPacked::Tcn(t) => t.bytes(),
                NetPacked::Lstm(l) => l.bytes(),
            })
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use crate::config::{Kind, Variant};
    use crate::model::testutil::scaled_model;
    use dram_testing::Rng;

    /// Half-precision weights change a teacher-forced forecast by at most
    /// 0.5% of the output range (f16 rounds each weight to 2^-11 relative).
    #[test]
    fn half_precision_weights_stay_close_to_f32() {
        let k = dram_kernels::kernels();
        for variant in [Variant::Tcn, Variant::Lstm] {
            for kind in Kind::ALL {
                let full = scaled_model(kind, variant, 31, 0.25);
                let mut half = full.clone();
                half.set_half_precision_weights(true);
                assert!(half.half_precision_weights());
                assert!(
                    2 * half.stream_weight_bytes() < full.stream_weight_bytes() + 4096,
                    "f16 halves the weight bytes"
                );
                let (mut a, mut b) = (full.new_state(), half.new_state());
                let mut rng = Rng::new(3);
                let (mut worst, mut range) = (0.0f32, 0.0f32);
                for _ in 0..200 {
                    let (x, y, xh, yh) = (
                        rng.vec_f32(3, -1.0, 1.0),
                        rng.vec_f32(8, -1.0, 1.0),
                        rng.vec_f32(3, -1.0, 1.0),
                        rng.vec_f32(8, -1.0, 1.0),
                    );
                    let pa = full.step_observed(k, &mut a, &x, &y, &xh, &yh).unwrap().pose.to_vec();
                    let pb = half.step_observed(k, &mut b, &x, &y, &xh, &yh).unwrap().pose.to_vec();
                    for (u, v) in pa.iter().zip(&pb) {
                        worst = worst.max((u - v).abs());
                        range = range.max(u.abs());
                    }
                }
                assert!(worst > 0.0, "{kind} {variant}: half precision must actually be used");
                assert!(worst <= 5e-3 * range, "{kind} {variant}: f16 deviation {worst} over output range {range}");
            }
        }
    }
}
