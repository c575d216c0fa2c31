//! Training dropout's mask, applied in place: element `e` of `x` is kept
//! (times `scale`) when a 32-bit hash of `e` and the layer's 64 bits `base`
//! is at least `threshold`, else set to 0. Exact on every tier: the hash is
//! integer arithmetic and a kept element is one f32 product.
//!
//! The hash of element `e` is two rounds of Wellons' `lowbias32`:
//! `lowbias32(lowbias32(e ^ lo) ^ hi)`, `lo` and `hi` the halves of `base`
//! (`e` taken modulo 2^32). The element loop has no dependence between
//! elements, so each SIMD tier's trampoline vectorises the same integer code
//! (AVX2 and AVX-512 multiply 8 and 16 lanes of u32 at once; the portable
//! tier's SSE2 emulates the 32-bit products); the decisions are the same
//! bits whatever the tier.

use crate::isa::{Isa, SimdOp};
use crate::real::Real;
use crate::{Kernels, Tier};

/// Wellons' `lowbias32` finaliser.
#[inline(always)]
fn lowbias32(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^ (x >> 16)
}

/// The hash of element `e` under the layer bits `base`.
#[inline(always)]
pub fn dropout_hash(base: u64, e: u32) -> u32 {
    lowbias32(lowbias32(e ^ base as u32) ^ (base >> 32) as u32)
}

/// Reference: `x[e] = hash(base, e) >= threshold ? x[e] * scale : 0`.
pub fn dropout_ref<T: Real>(x: &mut [T], threshold: u32, scale: T, base: u64) {
    for (e, v) in x.iter_mut().enumerate() {
        *v = if dropout_hash(base, e as u32) >= threshold { *v * scale } else { T::ZERO };
    }
}

struct DropoutOp<'a> {
    x: &'a mut [f32],
    threshold: u32,
    scale: f32,
    base: u64,
}

impl SimdOp for DropoutOp<'_> {
    type Output = ();
    /// The scalar loop, compiled inside each tier's trampoline (with its
    /// target features), where the compiler vectorises it.
    #[inline(always)]
    fn run<I: Isa>(self, _isa: I) {
        let (thr, s, base) = (self.threshold, self.scale, self.base);
        for (e, v) in self.x.iter_mut().enumerate() {
            let keep = dropout_hash(base, e as u32) >= thr;
            *v = if keep { *v * s } else { 0.0 };
        }
    }
}

impl Kernels {
    /// Dropout's mask in place: `x[e] = hash(base, e) >= threshold ? x[e] *
    /// scale : 0` (see the module doc for the hash). `threshold` is the drop
    /// rate times 2^32; `scale` is `1 / (1 - rate)`.
    pub fn dropout(&self, x: &mut [f32], threshold: u32, scale: f32, base: u64) {
        if self.tier() == Tier::Scalar {
            dropout_ref(x, threshold, scale, base)
        } else {
            self.simd(DropoutOp { x, threshold, scale, base })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tier::supported_tiers;

    #[test]
    fn every_tier_is_the_reference_bit_for_bit() {
        for tier in supported_tiers() {
            let k = Kernels::for_tier(tier).unwrap();
            for (n, thr, base) in
                [(0usize, 7u32, 1u64), (1, 1 << 31, 2), (37, 429_496_730, 3), (1031, 0, 4), (4099, u32::MAX, 5)]
            {
                let x: Vec<f32> = (0..n).map(|i| ((i as f32) * 0.37).sin() * 3.0).collect();
                let (mut got, mut want) = (x.clone(), x.clone());
                k.dropout(&mut got, thr, 1.25, base);
                dropout_ref(&mut want, thr, 1.25f32, base);
                assert_eq!(
                    got.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    want.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    "{tier:?} n {n}"
                );
            }
        }
    }

    #[test]
    fn hand_cases() {
        // Threshold 0 keeps everything (scaled); the largest drops all but
        // the hashes equal to it.
        let mut x = [1.0f64, -2.0, 0.5];
        dropout_ref(&mut x, 0, 2.0, 9);
        assert_eq!(x, [2.0, -4.0, 1.0]);
        let mut y = vec![1.0f32; 1000];
        dropout_ref(&mut y, u32::MAX, 2.0, 9);
        assert!(y.iter().all(|&v| v == 0.0));
        // One element by hand: kept iff its hash reaches the threshold.
        let h = dropout_hash(9, 2);
        let mut z = [0.0f32, 0.0, 3.0];
        dropout_ref(&mut z, h, 2.0, 9);
        assert_eq!(z[2], 6.0);
        let mut z = [0.0f32, 0.0, 3.0];
        dropout_ref(&mut z, h + 1, 2.0, 9);
        assert_eq!(z[2], 0.0);
        // lowbias32 of 0 is 0; of 1, a spread value.
        assert_eq!(lowbias32(0), 0);
        assert_ne!(lowbias32(1), 1);
    }
}
