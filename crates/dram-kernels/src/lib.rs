//! SIMD f32 kernels with run-time dispatch, and their naive scalar references.
//!
//! This is the bottom layer of dram: the numeric primitives the layer crates
//! (`dram-conv`, `dram-lstm`, `dram-attention`, `dram-loss`) are built from,
//! on plain `f32` slices:
//!
//! | kernel | what |
//! |---|---|
//! | [`Kernels::dot`] | `sum a b` |
//! | [`Kernels::axpy`] | `y += alpha x` |
//! | [`Kernels::gemv`] | `y = A x + beta y` (the per-frame path) |
//! | [`Kernels::gemv_f16`] | the same with half-precision weights ([`half`]) |
//! | [`Kernels::gemv_t`], [`Kernels::gemv_t_f16`] | `y = x Bt + beta y` with a transposed weight, no horizontal sums |
//! | [`Kernels::gemv_t_i8`] | the same with int8 weights and integer dot products ([`int8`]) |
//! | [`Kernels::gemv_t_i8_fused`] | `y = relu?(x Bt + bias)` in int8, `x` read in parts (a convolution's taps in place) |
//! | [`Kernels::gemm_t_i8`] | the same for `n` rows at once (batched steps), each row as its single product |
//! | [`Kernels::gemm_t_i8_stage`], [`Kernels::gemm_t_i8_staged`] | the same with each row staged from parts (a batched convolution's taps, read in place) |
//! | [`Kernels::quantize_frame`] | one frame of inputs quantised to int8 with its own range (a convolution history's frame) |
//! | [`Kernels::gemv_t_i8_frames`], [`Kernels::gemm_t_i8_frames`] | `y = relu?(sum_t x_t Bt_t + bias)` over quantised frames (int8 convolution taps in place), one row or `n` |
//! | [`Kernels::gemm`] | `C = alpha A B + beta C` on strided views (`matrixmultiply`) |
//! | [`Kernels::gemm_packed`] | `C = A B + beta C`, contiguous, allocation-free (batched per-frame path) |
//! | [`Kernels::mul_add`] | `x = a x + c` fused, in place (the model's per-frame epilogues) |
//! | [`Kernels::exp`], [`Kernels::sigmoid`], [`Kernels::tanh`], [`Kernels::relu`] | in place, with stated error bounds |
//! | [`Kernels::dropout`] | training dropout's mask in place, a hash of each element's index ([`dropout_hash`]), the same bits on every tier |
//! | `*_backward` | `dx += dy * f'(x)` from the forward output |
//! | [`Kernels::lstm_cell_forward`] | the fused pointwise LSTM cell |
//! | [`prefetch`] | a cache hint (the batched step fetches the next stream's history) |
//! | [`AVec`] | a buffer whose first element starts a cache line (the packed weights and int8 histories, so row loads do not split lines) |
//!
//! Every kernel has a naive reference generic over [`Real`] (`f32`/`f64`) in
//! [`reference`](mod@reference); tests compare every tier with it.
//!
//! # Dispatch
//!
//! [`kernels()`] returns the process-wide [`Kernels`], whose tier is chosen
//! once from the CPU (AVX-512 VNNI > AVX-512 > AVX2+FMA > portable `wide`) or
//! forced with `DRAM_SIMD=scalar|portable|avx2|avx512|avx512vnni` (see
//! [`tier`]); the VNNI tier differs from AVX-512 in the int8 products only. A plain
//! `cargo build --release` runs the AVX2/AVX-512 bodies on a CPU that has
//! them: the bodies are written once over an internal `Isa` trait and entered
//! through `#[target_feature]` trampolines. [`Kernels::for_tier`] builds a
//! `Kernels` for any tier the CPU supports, so tests cover every tier in one
//! process.
//!
//! Results differ between tiers in the last bits (summation order, FMA,
//! approximations); within one tier they are deterministic.
//!
//! # Errors
//!
//! Kernels validate slice lengths against their dims and return a
//! [`ShapeError`] naming the operation and argument; they never panic on bad
//! sizes.
//!
//! This crate must not depend on any other dram crate, and on nothing beyond
//! `wide`, `matrixmultiply` and `bytemuck` (the embeddable runtime is built on it).

#[macro_use]
mod isa;
mod aligned;
mod axpy;
mod dot;
mod dropout;
mod error;
pub mod exp;
mod gemm;
mod gemm_packed;
mod gemv;
mod gemv_t;
pub mod half;
pub mod int8;
mod lstm_cell;
mod mul_add;
mod prefetch;
mod real;
mod relu;
pub mod sigmoid;
pub mod tanh;
pub mod tier;

pub use aligned::{AVec, LINE};
pub use dropout::dropout_hash;
pub use error::ShapeError;
pub use gemm::{MatMut, MatRef};
pub use gemm_packed::PackedDims;
pub use gemv::GemvDims;
pub use gemv_t::GemvTDims;
pub use prefetch::prefetch;
pub use real::Real;
pub use tier::{Selection, TIER_ENV, Tier, supported_tiers};

/// The naive scalar references of every kernel, generic over [`Real`].
pub mod reference {
    pub use crate::axpy::axpy_ref as axpy;
    pub use crate::dot::dot_ref as dot;
    pub use crate::dropout::dropout_ref as dropout;
    pub use crate::exp::exp_ref as exp;
    pub use crate::gemm::gemm_ref as gemm;
    pub use crate::gemm_packed::gemm_packed_ref as gemm_packed;
    pub use crate::gemv::gemv_ref as gemv;
    pub use crate::gemv_t::{gemv_t_f16_ref as gemv_t_f16, gemv_t_ref as gemv_t};
    pub use crate::half::gemv_f16_ref as gemv_f16;
    pub use crate::int8::gemv_t_i8_ref as gemv_t_i8;
    pub use crate::lstm_cell::lstm_cell_forward_ref as lstm_cell_forward;
    pub use crate::mul_add::mul_add_ref as mul_add;
    pub use crate::relu::{relu_backward_ref as relu_backward, relu_ref as relu};
    pub use crate::sigmoid::{sigmoid_backward_ref as sigmoid_backward, sigmoid_ref as sigmoid};
    pub use crate::tanh::{tanh_backward_ref as tanh_backward, tanh_ref as tanh};
}

use isa::SimdOp;

/// The kernels of one instruction-set tier. Holding a `Kernels` proves the CPU
/// supports its tier; it is `Copy` and free to pass around.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Kernels {
    tier: Tier,
}

impl Kernels {
    /// The kernels of `tier`, or `None` if this CPU does not support it.
    pub fn for_tier(tier: Tier) -> Option<Kernels> {
        tier.is_supported().then_some(Kernels { tier })
    }

    /// The kernels of every tier this CPU supports, slowest first.
    pub fn all_supported() -> Vec<Kernels> {
        supported_tiers().into_iter().map(|tier| Kernels { tier }).collect()
    }

    /// The tier these kernels run.
    pub fn tier(&self) -> Tier {
        self.tier
    }

    /// Runs a SIMD body on this tier (the scalar tier is handled by callers,
    /// which run the reference; here it falls back to the portable body).
    #[inline]
    fn simd<Op: SimdOp>(&self, op: Op) -> Op::Output {
        match self.tier {
            Tier::Scalar | Tier::Portable => isa::run_portable(op),
            #[cfg(target_arch = "x86_64")]
            // Safety: a `Kernels` of this tier exists only if `is_supported`
            // detected AVX2 and FMA on this CPU.
            Tier::Avx2 => unsafe { isa::run_avx2(op) },
            #[cfg(target_arch = "x86_64")]
            // Safety: as above, with AVX-512F detected as well (the VNNI
            // tier's f32 kernels are AVX-512's).
            Tier::Avx512 | Tier::Avx512Vnni => unsafe { isa::run_avx512(op) },
            #[cfg(not(target_arch = "x86_64"))]
            Tier::Avx2 | Tier::Avx512 | Tier::Avx512Vnni => isa::run_portable(op),
        }
    }
}

/// The process-wide kernels: the tier of [`tier::selection`], chosen once.
pub fn kernels() -> &'static Kernels {
    static K: std::sync::OnceLock<Kernels> = std::sync::OnceLock::new();
    K.get_or_init(|| Kernels { tier: tier::selection().tier })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn for_tier_refuses_unsupported_tiers() {
        for t in Tier::ALL {
            assert_eq!(Kernels::for_tier(t).is_some(), t.is_supported());
        }
        let all = Kernels::all_supported();
        assert_eq!(all.len(), supported_tiers().len());
        assert!(all.contains(kernels()));
    }

    /// On a CPU with AVX2 and FMA, a default build must select at least AVX2
    /// unless a tier was forced.
    #[test]
    fn default_selection_uses_the_best_tier() {
        if std::env::var(TIER_ENV).is_err() {
            assert_eq!(kernels().tier(), tier::best_tier());
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                assert!(kernels().tier() >= Tier::Avx2);
            }
        }
    }
}
