//! Weights packed for the per-frame path, built once from the flat
//! parameters (and rebuilt when they change):
//!
//! - TCN convolutions as `[out, K*in]` tap-major (`W[o, i, j]` at
//!   `o*K*in + j*in + i`), so a step gathers each tap with one contiguous copy
//!   from the ring buffer and runs one matrix-vector product;
//! - LSTM layers with `b_ih + b_hh` folded into one bias;
//! - optionally in IEEE half precision or int8 ([`Model::set_weight_precision`]):
//!   half or a quarter of the bytes per frame, so a paper-preset model's
//!   weights stay in L2. Activations stay f32: int8 products quantise their
//!   inputs per call (see `dram_kernels::int8`), except a TCN's dilated
//!   convolutions, whose streams keep their histories quantised frame by
//!   frame (`I8ConvStream`, the frames matrix of
//!   [`PLinear::from_conv`] with `frames`), and an LSTM's layers, which run
//!   one frames product per layer over the quantised input and the hidden
//!   state each stream keeps quantised (`lstm_net::LstmInt8`). Batched steps
//!   read the int8 copy too (`Kernels::gemm_t_i8`,
//!   `Kernels::gemm_t_i8_frames`), the f16 one not.

use crate::model::{Model, WeightPrecision};
use dram_kernels::AVec;
use dram_kernels::half::to_f16;
use dram_kernels::int8::{I8Epilogue, I8Matrix, I8RowScratch};
use dram_kernels::{GemvTDims, Kernels, ShapeError};

/// The most taps of a convolution whose int8 streams keep quantised
/// histories (wider ones gather f32 taps).
pub(crate) const MAX_FRAMES: usize = 8;

/// Whether a convolution of `in_ch` inputs and `kernel` taps steps on a
/// frames matrix at int8: at most [`MAX_FRAMES`] taps, each a frame of at
/// most `int8::CHUNK` inputs (wider ones take the chunked products).
pub(crate) fn int8_frames_fit(in_ch: usize, kernel: usize) -> bool {
    kernel <= MAX_FRAMES && dram_kernels::int8::frame_bytes(in_ch) <= dram_kernels::int8::CHUNK
}

/// What the f32 products report for a frames-only weight (a convolution's
/// int8 copy, which multiplies quantised frames, not f32 inputs).
const FRAMES_ONLY: ShapeError = ShapeError::Mismatch {
    op: "packed_linear",
    what: "int8 frames weights take quantised frames (I8ConvStream), not f32 inputs; inputs",
    left: 0,
    right: 0,
};

/// The copy of a weight single-stream steps read.
#[derive(Debug, Clone)]
pub(crate) enum StreamWeights {
    /// `wt` itself.
    F32,
    /// `wt` in f16 bits.
    F16(AVec<u16>),
    /// `wt` quantised to int8 per output.
    I8(I8Matrix),
    /// A convolution's `wt` quantised to int8 per output for products over
    /// quantised frames (`I8Matrix::quantize_frames`, one frame per tap).
    I8Frames(I8Matrix),
}

/// `y = bias + W x` with `W [rows, cols]`, stored transposed (input-major):
/// `wt = W^T [cols, rows]` in f32 (batched steps, and single steps by
/// default) and, at a lower [`WeightPrecision`], a copy for single steps.
/// The transposed layout lets a step keep its outputs in registers and
/// read each weight once (`Kernels::gemv_t`).
#[derive(Debug, Clone)]
pub(crate) struct PLinear {
    /// 64-byte aligned, as the lower-precision copies: a step's vector
    /// loads of a weight row then split no cache lines.
    pub(crate) wt: AVec<f32>,
    pub(crate) stream: StreamWeights,
    pub(crate) bias: Vec<f32>,
    pub(crate) cols: usize,
}

impl PLinear {
    /// From `W [rows, cols]` (f32, row-major) and the bias `[rows]`.
    pub(crate) fn new(w: Vec<f32>, bias: Vec<f32>, cols: usize, precision: WeightPrecision) -> PLinear {
        let rows = bias.len();
        let mut wt = AVec::<f32>::zeroed(w.len());
        for r in 0..rows {
            for c in 0..cols {
                wt[c * rows + r] = w[r * cols + c];
            }
        }
        let stream = match precision {
            WeightPrecision::F32 => StreamWeights::F32,
            WeightPrecision::F16 => StreamWeights::F16(AVec::from_slice(&to_f16(&wt))),
            WeightPrecision::Int8 => StreamWeights::I8(
                I8Matrix::quantize(&wt, GemvTDims { k: cols, m: rows }).expect("wt holds cols x rows values"),
            ),
        };
        PLinear { wt, stream, bias, cols }
    }

    /// `y = W x + beta y` (the bias not included).
    pub(crate) fn mul(&self, k: &Kernels, beta: f32, x: &[f32], y: &mut [f32]) -> Result<(), ShapeError> {
        let d = GemvTDims { k: self.cols, m: self.bias.len() };
        match &self.stream {
            StreamWeights::F32 => k.gemv_t(beta, y, &self.wt, x, d),
            StreamWeights::F16(w) => k.gemv_t_f16(beta, y, w, x, d),
            StreamWeights::I8(w) => k.gemv_t_i8(beta, y, w, x),
            StreamWeights::I8Frames(_) => Err(FRAMES_ONLY),
        }
    }

    /// `y = bias + W x`.
    pub(crate) fn apply(&self, k: &Kernels, x: &[f32], y: &mut [f32]) -> Result<(), ShapeError> {
        match &self.stream {
            // The same f32 operations as the bias copy and `beta = 1` below.
            StreamWeights::I8(w) => return k.gemv_t_i8_fused(y, w, &[x], &self.bias, false),
            StreamWeights::I8Frames(_) => return Err(FRAMES_ONLY),
            _ => {}
        }
        ShapeError::check_len("packed_linear", "y", self.bias.len(), y.len())?;
        y.copy_from_slice(&self.bias);
        self.mul(k, 1.0, x, y)
    }

    /// The int8 frames copy a convolution's steps read, if it has one.
    pub(crate) fn int8_frames(&self) -> Option<&I8Matrix> {
        match &self.stream {
            StreamWeights::I8Frames(w) => Some(w),
            _ => None,
        }
    }

    /// `y[n, rows] = relu?(bias + x[n, cols] W^T)` for `n` stacked inputs:
    /// with int8 weights the batched int8 product (each row as its single
    /// step computes it, [`Kernels::gemm_t_i8`]), otherwise the f32 GEMM.
    /// Allocation-free once `sc` has seen the largest `n`.
    pub(crate) fn apply_batch_act(
        &self,
        k: &Kernels,
        x: &[f32],
        n: usize,
        y: &mut [f32],
        relu: bool,
        sc: &mut I8RowScratch,
    ) -> Result<(), ShapeError> {
        let y = self.batch_out(y, n)?;
        match &self.stream {
            StreamWeights::I8(w) => {
                return k.gemm_t_i8(0.0, y, w, x, n, I8Epilogue { bias: Some(&self.bias), relu }, sc);
            }
            StreamWeights::I8Frames(_) => return Err(FRAMES_ONLY),
            _ => {}
        }
        self.apply_batch(k, x, n, y)?;
        if relu {
            k.relu(y);
        }
        Ok(())
    }

    /// The first `n` rows of a batched output.
    fn batch_out<'a>(&self, y: &'a mut [f32], n: usize) -> Result<&'a mut [f32], ShapeError> {
        let want = n * self.bias.len();
        let got = y.len();
        y.get_mut(..want).ok_or(ShapeError::Len { op: "packed_linear_batch", arg: "y", expected: want, got })
    }

    /// `y[n, rows] += x[n, cols] W^T` (the bias not included) in f32 (an
    /// LSTM's `W_hh` at f32 and f16; at int8 its layers are one frames
    /// product, `lstm_net::LstmInt8`); allocation-free.
    pub(crate) fn mul_add_batch(&self, k: &Kernels, x: &[f32], n: usize, y: &mut [f32]) -> Result<(), ShapeError> {
        let rows = self.bias.len();
        k.gemm_packed(1.0, y, x, &self.wt, dram_kernels::PackedDims { n, k: self.cols, m: rows })
    }

    /// `y[n, rows] = bias + x[n, cols] W^T` for `n` stacked inputs in f32; allocation-free.
    pub(crate) fn apply_batch(&self, k: &Kernels, x: &[f32], n: usize, y: &mut [f32]) -> Result<(), ShapeError> {
        let rows = self.bias.len();
        let y = self.batch_out(y, n)?;
        for r in y.chunks_exact_mut(rows.max(1)) {
            r.copy_from_slice(&self.bias);
        }
        k.gemm_packed(1.0, y, x, &self.wt, dram_kernels::PackedDims { n, k: self.cols, m: rows })
    }

    /// A linear layer from a PyTorch-layout conv weight `[out, in, K]`
    /// (tap-major repack) or a `[out, in]` matrix (`kernel = 1`). `frames`:
    /// a convolution whose streams keep int8 histories; at int8 and `kernel
    /// <= MAX_FRAMES` its steps' copy is then the frames matrix (one frame of
    /// `in_ch` per tap).
    pub(crate) fn from_conv(
        weight: &[f32],
        bias: &[f32],
        in_ch: usize,
        kernel: usize,
        precision: WeightPrecision,
        frames: bool,
    ) -> PLinear {
        let out = bias.len();
        let mut w = vec![0.0f32; out * in_ch * kernel];
        for o in 0..out {
            for i in 0..in_ch {
                for j in 0..kernel {
                    w[o * kernel * in_ch + j * in_ch + i] = weight[(o * in_ch + i) * kernel + j];
                }
            }
        }
        if frames && precision == WeightPrecision::Int8 && int8_frames_fit(in_ch, kernel) {
            let mut p = PLinear::new(w.clone(), bias.to_vec(), in_ch * kernel, WeightPrecision::F32);
            // `wt` holds K x in x out values and a frame of `in_ch` fits:
            // the quantisation succeeds (else the chunked products below).
            if let Ok(q) = I8Matrix::quantize_frames(&p.wt, in_ch, kernel, out) {
                p.stream = StreamWeights::I8Frames(q);
                return p;
            }
        }
        PLinear::new(w, bias.to_vec(), in_ch * kernel, precision)
    }

    /// Bytes a single-stream step reads.
    pub(crate) fn bytes(&self) -> usize {
        let w = match &self.stream {
            StreamWeights::F32 => 4 * self.wt.len(),
            StreamWeights::F16(w) => 2 * w.len(),
            StreamWeights::I8(w) | StreamWeights::I8Frames(w) => w.bytes(),
        };
        w + 4 * self.bias.len()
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
    pub(crate) fn build(model: &Model, precision: WeightPrecision) -> Packed {
        let nets = model
            .nets()
            .iter()
            .enumerate()
            .map(|(slot, n)| match n {
                crate::model::Net::Tcn(t) => NetPacked::Tcn(t.pack(model.net_params(slot), precision)),
                crate::model::Net::Lstm(l) => NetPacked::Lstm(l.pack(model.net_params(slot), precision)),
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
    use crate::model::WeightPrecision;
    use crate::model::testutil::scaled_model;
    use dram_testing::Rng;

    /// Every copy of a weight starts a cache line.
    #[test]
    fn weights_start_a_cache_line() {
        let mut rng = Rng::new(4);
        for precision in WeightPrecision::ALL {
            let p = super::PLinear::new(rng.vec_f32(7 * 13, -1.0, 1.0), rng.vec_f32(7, -1.0, 1.0), 13, precision);
            assert_eq!(p.wt.as_ptr() as usize % dram_kernels::LINE, 0, "{precision}");
            if let super::StreamWeights::F16(h) = &p.stream {
                assert_eq!(h.as_ptr() as usize % dram_kernels::LINE, 0);
            }
        }
    }

    /// Lower-precision weights change a teacher-forced forecast by at most
    /// a bound of the output range: 0.5% for f16 (each weight rounded to
    /// 2^-11 relative), 3% for int8 (weights and inputs rounded to 1/254 of
    /// their range), and cut the bytes a step reads to a half or a quarter.
    #[test]
    fn lower_precision_weights_stay_close_to_f32() {
        let k = dram_kernels::kernels();
        for (precision, bound, bytes) in [(WeightPrecision::F16, 5e-3, 0.5), (WeightPrecision::Int8, 3e-2, 0.3)] {
            let mut worst_all = 0.0f32;
            for variant in [Variant::Tcn, Variant::Lstm] {
                for kind in Kind::ALL {
                    let full = scaled_model(kind, variant, 31, 0.25);
                    let mut low = full.clone();
                    low.set_weight_precision(precision);
                    assert_eq!(low.weight_precision(), precision);
                    assert_eq!(low.half_precision_weights(), precision == WeightPrecision::F16);
                    let (fb, lb) = (full.stream_weight_bytes() as f64, low.stream_weight_bytes() as f64);
                    assert!(lb < bytes * fb + 4096.0, "{precision}: {lb} bytes of {fb}");
                    let (mut a, mut b) = (full.new_state(), low.new_state());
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
                        let pb = low.step_observed(k, &mut b, &x, &y, &xh, &yh).unwrap().pose.to_vec();
                        for (u, v) in pa.iter().zip(&pb) {
                            worst = worst.max((u - v).abs());
                            range = range.max(u.abs());
                        }
                    }
                    assert!(worst > 0.0, "{kind} {variant}: {precision} must actually be used");
                    assert!(
                        worst <= bound * range,
                        "{kind} {variant}: {precision} deviation {worst} over output range {range}"
                    );
                    worst_all = worst_all.max(worst / range);
                }
            }
            eprintln!("{precision}: worst deviation {worst_all:.2e} of the output range");
        }
    }
}
