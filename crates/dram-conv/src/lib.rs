//! Dilated causal 1-D convolution on plain f32 buffers: batch forward and
//! backward (training), and an allocation-free streaming step (inference).
//!
//! MODEL.md's convolution: weight `W[out, in, K]` (PyTorch `Conv1d`), bias
//! `[out]`, dilation `d`,
//!
//! ```text
//! y[t] = bias + sum_{j=0}^{K-1} W[:, :, j] . x[t - (K-1-j) d]      x[s] = 0 for s < 0
//! ```
//!
//! so `W[:, :, K-1]` multiplies the current frame; this is PyTorch `Conv1d` on
//! the input left-padded with `(K-1) d` zeros. Activations are `[batch, time,
//! channels]` row-major. The 1x1 downsample of a TCN block and a per-frame
//! linear head (`[out, in]` = `[out, in, 1]`) are the `K = 1` case.
//!
//! - [`conv1d_forward`] / [`conv1d_backward`]: the optimised path (each
//!   tap a shifted product of the sequence's rows by the dispatched GEMMs,
//!   no im2col, see [`fast`]); gradients are accumulated with `+=` into
//!   `dweight`, `dbias`, `dx`.
//! - [`ConvStream`]: per-stream ring buffer of `(K-1) d` frames and a `step`;
//!   [`I8ConvStream`]: the same with each frame quantised to int8 once, when
//!   it enters the history, for int8 weights.
//! - [`reference`](mod@reference): the naive loops, generic over f32/f64.
//!
//! Zero batch or length, `K = 1` and a dilation longer than the sequence are
//! valid. Shapes are checked once per call; errors are [`ShapeError`]s naming
//! the argument.
//!
//! Gradient checks (tests at the end of each file): hand cases with exact
//! values; central finite differences in f64 on the reference over random
//! shapes (channels 1..9, K 1..4, dilation 1..8, T 1..40, batch 1..3); the
//! fast f32 path against the reference on every dispatch tier; streaming
//! against batch with a NaN-poisoned tail. Deliberate bugs behind a test-only
//! switch (`mutation`) show each check rejects a wrong backward.
//!
//! Depends only on `dram-kernels`; must not depend on any other dram crate.

mod dims;
pub mod fast;
#[cfg(test)]
mod mutation;
pub mod reference;
mod stream;
mod stream_i8;

pub use dims::{ConvDims, ConvGrads, ConvParams, SeqDims};
pub use dram_kernels::ShapeError;
pub use fast::{ConvWorkspace, conv1d_backward, conv1d_forward};
pub use stream::ConvStream;
pub use stream_i8::I8ConvStream;
