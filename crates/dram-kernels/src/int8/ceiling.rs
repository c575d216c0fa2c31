//! The compute ceiling of the int8 products on this CPU: the integer step
//! of the tier's bodies (`vpmaddubsw` + `vpmaddwd` + `vpaddd` per 32
//! multiply-adds on AVX2 and the AVX-512 tier, one `vpdpbusd` per 32 on the
//! VNNI tier's 256-bit body) on operands held in registers, eight
//! independent accumulators deep so that no latency shows. No loads, no
//! stores, no epilogue: the fastest the bodies' inner loop can go on this
//! host, so that a benchmark of a real product can say which fraction of
//! it it reaches (`benches/kernels.rs`, group `ceiling`), measured rather
//! than taken from a datasheet.

use crate::{Kernels, Tier};

/// Multiply-adds per step of [`Kernels::i8_dot_ceiling`]: 8 accumulators of
/// 8 lanes, 4 `u8 x i8` products each.
pub const CEILING_MACS_PER_STEP: usize = 8 * 32;

/// The checksum [`Kernels::i8_dot_ceiling`] returns for `steps`, computed
/// in plain integers: per step `s` and accumulator `a = 2 i + j`, the
/// inputs `x_i(s)` (bytes `(3 + i + s) mod 128`, the same in every lane)
/// times the weights `w_j` (bytes `WEIGHTS[j]`), summed over every lane,
/// wrapping.
pub fn i8_dot_ceiling_ref(steps: usize) -> i32 {
    let mut sum = 0i32;
    for s in 0..steps {
        for i in 0..2 {
            let x = ((3 + i + s) % 128) as i32;
            for j in 0..4 {
                // 32 products per accumulator and step.
                sum = sum.wrapping_add(32 * x * weight(j) as i32);
            }
        }
    }
    sum
}

/// The weight bytes of the four weight vectors: none 0 or 1, which a
/// compiler could fold out of the products.
const WEIGHTS: [i8; 4] = [-7, 3, 5, 11];

fn weight(j: usize) -> i8 {
    WEIGHTS[j]
}

impl Kernels {
    /// Runs `steps` steps of the tier's int8 integer step on 8 independent
    /// accumulators ([`CEILING_MACS_PER_STEP`] multiply-adds each) and
    /// returns their sum over every lane (wrapping), which equals
    /// [`i8_dot_ceiling_ref`]. `None` on tiers whose int8 products have no
    /// vector integer step (scalar, portable): their ceiling is not this.
    pub fn i8_dot_ceiling(&self, steps: usize) -> Option<i32> {
        match self.tier() {
            #[cfg(target_arch = "x86_64")]
            // Safety: a `Kernels` of these tiers exists only if AVX2 was detected.
            Tier::Avx2 | Tier::Avx512 => Some(unsafe { x86::madd(steps) }),
            #[cfg(target_arch = "x86_64")]
            // Safety: a `Kernels` of this tier exists only if AVX-512 VNNI
            // (with VL) was detected.
            Tier::Avx512Vnni => Some(unsafe { x86::vnni(steps) }),
            _ => None,
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::weight;
    use crate::int8::avx2::{Dot, Madd, Vnni};
    use core::arch::x86_64::*;

    /// # Safety
    /// The CPU must support AVX2.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn madd(steps: usize) -> i32 {
        // Safety: forwarded.
        unsafe { run(Madd, steps) }
    }

    /// # Safety
    /// The CPU must support AVX2, AVX-512F, VL and VNNI.
    #[target_feature(enable = "avx2,avx512f,avx512vl,avx512vnni")]
    pub(super) unsafe fn vnni(steps: usize) -> i32 {
        // Safety: forwarded.
        unsafe { run(Vnni, steps) }
    }

    /// The loop: two input vectors that change every step (so nothing can
    /// be hoisted out of it), four weight vectors, eight accumulators.
    ///
    /// # Safety
    /// The CPU must support AVX2 and what `d` needs; always inlined into
    /// the target-feature entry points.
    #[inline(always)]
    unsafe fn run<D: Dot>(d: D, steps: usize) -> i32 {
        // Safety: register-only intrinsics of AVX2 and `d`, both present
        // (the caller's contract).
        unsafe {
            let w: [__m256i; 4] = core::array::from_fn(|j| _mm256_set1_epi8(weight(j)));
            let (one, low7) = (_mm256_set1_epi8(1), _mm256_set1_epi8(0x7f));
            let mut x = [_mm256_set1_epi8(3), _mm256_set1_epi8(4)];
            let mut acc = [_mm256_setzero_si256(); 8];
            for _ in 0..steps {
                for i in 0..2 {
                    for j in 0..4 {
                        acc[2 * j + i] = d.dot(acc[2 * j + i], x[i], w[j]);
                    }
                }
                // Next step's inputs, kept in 0..=127 (`(3 + i + s) mod 128`).
                x = x.map(|v| _mm256_and_si256(_mm256_add_epi8(v, one), low7));
            }
            let mut s = _mm256_setzero_si256();
            for a in acc {
                s = _mm256_add_epi32(s, a);
            }
            let mut lanes = [0i32; 8];
            _mm256_storeu_si256(lanes.as_mut_ptr() as *mut __m256i, s);
            lanes.iter().fold(0i32, |t, &v| t.wrapping_add(v))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Hand case: one step is `32 (3 + 4) (-7 + 3 + 5 + 11) = 2688`.
    #[test]
    fn reference_by_hand() {
        assert_eq!(i8_dot_ceiling_ref(0), 0);
        assert_eq!(i8_dot_ceiling_ref(1), 2688);
        // Step 124 wraps the second input to 0: 32 (127 + 0) 12.
        assert_eq!(i8_dot_ceiling_ref(125) - i8_dot_ceiling_ref(124), 32 * 127 * 12);
    }

    /// Every tier the host supports computes the reference's checksum (the
    /// loop really runs its products), or says it has no vector step.
    #[test]
    fn every_tier_matches_the_reference() {
        for k in Kernels::all_supported() {
            match k.i8_dot_ceiling(1000) {
                Some(v) => assert_eq!(v, i8_dot_ceiling_ref(1000), "{:?}", k.tier()),
                None => assert!(matches!(k.tier(), Tier::Scalar | Tier::Portable), "{:?}", k.tier()),
            }
            if let Some(v) = k.i8_dot_ceiling(0) {
                assert_eq!(v, 0);
            }
        }
    }
}
