//! Dropout in training: of the TCN blocks' activations (Bai, Kolter, Koltun
//! 2018 put it after each of a block's two relus), and between LSTM layers
//! (PyTorch's `nn.LSTM(dropout=p)`: every layer's output but the top one's,
//! as the next layer reads it). Each activation is kept with probability
//! `1 - rate` and scaled by `1 / (1 - rate)`, or set to 0.
//! Inference never drops (MODEL.md's forward is the expectation), so a model
//! trained with dropout has the same tensors and the same per-frame path.
//!
//! The mask is a pure function of `(seed, layer key, element index)`: the
//! seed and key give the layer 64 bits (SplitMix64), and element `e`'s
//! decision is a 32-bit hash of `e` and those bits
//! ([`dram_kernels::dropout_hash`]), compared with `rate * 2^32`
//! ([`Kernels::dropout`], the same bits on every SIMD tier). So a training
//! step's mask does not depend on the order in which anything runs, and the
//! finite-difference checks replay it exactly.

use crate::rng::mix;
use dram_kernels::Kernels;

/// A training forward's dropout: the rate and the seed of its masks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dropout {
    /// The probability of dropping an activation, in `[0, 1)`.
    pub rate: f32,
    /// The masks' seed; one per training step (and shard) gives each step
    /// its own masks.
    pub seed: u64,
}

impl Dropout {
    /// Checks the rate: finite and in `[0, 1)`.
    pub fn check(&self) -> Result<(), String> {
        if !(self.rate.is_finite() && (0.0..1.0).contains(&self.rate)) {
            return Err(format!("dropout rate must be in [0, 1), got {}", self.rate));
        }
        Ok(())
    }

    /// The factor kept activations are scaled by, `1 / (1 - rate)`.
    pub fn scale(&self) -> f32 {
        1.0 / (1.0 - self.rate)
    }

    /// The 32-bit threshold below which a hash drops.
    fn threshold(&self) -> u32 {
        (f64::from(self.rate) * 4_294_967_296.0).round().min(u32::MAX as f64) as u32
    }
}

/// The 64 bits of layer `key` under `seed`.
fn layer_bits(seed: u64, key: u64) -> u64 {
    mix(seed ^ mix(key))
}

/// The layer key of activation `which` (0: after conv1, 1: after conv2, 2:
/// an LSTM layer's output) of block (or LSTM layer) `block` of network
/// `slot`.
pub(crate) fn layer_key(slot: usize, block: usize, which: usize) -> u64 {
    ((slot as u64) << 40) | ((block as u64) << 8) | which as u64
}

/// Whether element `e` of the layer `key` is kept (the reference of
/// [`apply`], one element at a time).
#[cfg(test)]
fn kept(d: &Dropout, key: u64, e: usize) -> bool {
    dram_kernels::dropout_hash(layer_bits(d.seed, key), e as u32) >= d.threshold()
}

/// Applies the mask of layer `key` to `v` in place: kept elements times
/// [`Dropout::scale`], dropped ones 0. `v`: the layer's activations
/// `[B, T, C]`, element `e` its flat index (taken modulo 2^32).
pub(crate) fn apply(k: &Kernels, d: &Dropout, key: u64, v: &mut [f32]) {
    k.dropout(v, d.threshold(), d.scale(), layer_bits(d.seed, key));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn apply_keeps_what_kept_says_scaled() {
        let d = Dropout { rate: 0.25, seed: 9 };
        let key = layer_key(1, 3, 0);
        let mut v: Vec<f32> = (0..103).map(|i| 1.0 + i as f32).collect();
        apply(dram_kernels::kernels(), &d, key, &mut v);
        for (e, x) in v.iter().enumerate() {
            let want = if kept(&d, key, e) { (1.0 + e as f32) * d.scale() } else { 0.0 };
            assert_eq!(*x, want, "element {e}");
        }
    }

    #[test]
    fn the_kept_share_is_one_minus_the_rate_and_masks_differ_by_seed_and_layer() {
        for rate in [0.0f32, 0.1, 0.5, 0.9] {
            let d = Dropout { rate, seed: 4 };
            let n = 40_000;
            let share = (0..n).filter(|&e| kept(&d, 7, e)).count() as f64 / n as f64;
            assert!((share - (1.0 - rate as f64)).abs() < 0.01, "rate {rate}: kept {share}");
        }
        // Neighbours in time (the next element) and in channel (64 on) drop
        // independently: both dropped about rate^2 of the time.
        let d = Dropout { rate: 0.5, seed: 4 };
        let n = 100_000;
        for stride in [1usize, 64] {
            let both = (0..n).filter(|&e| !kept(&d, 7, e) && !kept(&d, 7, e + stride)).count() as f64 / n as f64;
            assert!((both - 0.25).abs() < 0.01, "stride {stride}: both dropped {both}");
        }
        let mask = |d: &Dropout, key: u64| (0..256).map(|e| kept(d, key, e)).collect::<Vec<_>>();
        assert_ne!(mask(&d, 7), mask(&d, 8));
        assert_ne!(mask(&d, 7), mask(&Dropout { rate: 0.5, seed: 5 }, 7));
        assert_ne!(layer_key(0, 1, 0), layer_key(1, 0, 0));
        assert_ne!(layer_key(0, 0, 1), layer_key(0, 1, 0));
    }

    #[test]
    fn rate_zero_is_the_identity_and_bad_rates_are_refused() {
        let mut v = vec![1.5f32, -2.0, 0.0, 3.0, 7.0];
        apply(dram_kernels::kernels(), &Dropout { rate: 0.0, seed: 1 }, 3, &mut v);
        assert_eq!(v, [1.5, -2.0, 0.0, 3.0, 7.0]);
        for rate in [1.0f32, -0.1, f32::NAN, 2.0] {
            let e = Dropout { rate, seed: 0 }.check().unwrap_err();
            assert!(e.contains("dropout rate"), "{e}");
        }
        assert!(Dropout { rate: 0.3, seed: 0 }.check().is_ok());
    }
}
