//! `x = a x + c`, elementwise and fused (one rounding), for the per-frame
//! epilogues of the model (DRAM's mix `zm + delta (zd - zm)`, the
//! denormalisation `v std + mean`). A scalar `f32::mul_add` in code built
//! for the baseline x86-64 target is a call into the math library per
//! value; this runs it in vectors on the tiers that have FMA.

use crate::error::ShapeError;
use crate::isa::{Isa, SimdOp, lanes_of};
use crate::real::Real;
use crate::{Kernels, Tier};

/// Reference: `x[i] = a[i] * x[i] + c[i]` (two roundings in `T`; the
/// kernel's single rounding differs from it by at most one unit in the last
/// place of `f32`). `a`, `x`, `c` have the same length.
pub fn mul_add_ref<T: Real>(x: &mut [T], a: &[T], c: &[T]) {
    for ((x, &a), &c) in x.iter_mut().zip(a).zip(c) {
        *x = a * *x + c;
    }
}

struct MulAddOp<'a> {
    x: &'a mut [f32],
    a: &'a [f32],
    c: &'a [f32],
}

impl SimdOp for MulAddOp<'_> {
    type Output = ();
    #[inline(always)]
    fn run<I: Isa>(self, isa: I) {
        zip3_inplace!(isa, self.x, self.a, self.c, |vx, va, vc| isa.fma(va, vx, vc));
    }
}

impl Kernels {
    /// `x[i] = a[i] * x[i] + c[i]` with one rounding (`f32::mul_add`), in
    /// place; `a`, `x`, `c` have the same length. Bit for bit the same on
    /// the scalar, AVX2 and AVX-512 tiers; the portable tier fuses only when
    /// built with FMA.
    pub fn mul_add(&self, x: &mut [f32], a: &[f32], c: &[f32]) -> Result<(), ShapeError> {
        ShapeError::check_len("mul_add", "a", x.len(), a.len())?;
        ShapeError::check_len("mul_add", "c", x.len(), c.len())?;
        if self.tier() == Tier::Scalar {
            for ((x, &a), &c) in x.iter_mut().zip(a).zip(c) {
                *x = a.mul_add(*x, c);
            }
        } else {
            self.simd(MulAddOp { x, a, c });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tier::supported_tiers;
    use dram_testing::{Rng, check_close};

    #[test]
    fn mul_add_hand_case_is_exact() {
        for tier in supported_tiers() {
            let k = Kernels::for_tier(tier).unwrap();
            for n in 0..40usize {
                let a: Vec<f32> = (0..n).map(|i| i as f32).collect();
                let c: Vec<f32> = (0..n).map(|i| 0.5 - i as f32).collect();
                let mut x = vec![3.0f32; n];
                k.mul_add(&mut x, &a, &c).unwrap();
                let want: Vec<f32> = (0..n).map(|i| 0.5 + 2.0 * i as f32).collect();
                assert_eq!(x, want, "{tier} n={n}");
            }
        }
    }

    /// Every tier is within an f32 rounding of the f64 reference; the FMA
    /// tiers equal the scalar tier's `f32::mul_add` bit for bit (one
    /// rounding: `a = 1 + 2^-12`, `x = 1 - 2^-12` gives `1 - 2^-24` fused
    /// and 1 unfused, then `- 1`).
    #[test]
    fn mul_add_matches_reference_rounds_once_and_checks_lengths() {
        let mut rng = Rng::new(5);
        for n in [1usize, 7, 8, 16, 31, 48, 203] {
            let (a, x0, c) = (rng.vec_f32(n, -2.0, 2.0), rng.vec_f32(n, -2.0, 2.0), rng.vec_f32(n, -1.0, 1.0));
            let f = |v: &[f32]| v.iter().map(|&v| v as f64).collect::<Vec<f64>>();
            let mut want = f(&x0);
            mul_add_ref(&mut want, &f(&a), &f(&c));
            let want: Vec<f32> = want.iter().map(|&v| v as f32).collect();
            let mut scalar = x0.clone();
            Kernels::for_tier(Tier::Scalar).unwrap().mul_add(&mut scalar, &a, &c).unwrap();
            for tier in supported_tiers() {
                let mut x = x0.clone();
                Kernels::for_tier(tier).unwrap().mul_add(&mut x, &a, &c).unwrap();
                check_close(&format!("{tier}"), &x, &want, 1e-6, 1e-6).unwrap();
                if tier >= Tier::Avx2 {
                    assert_eq!(x, scalar, "{tier} n={n}");
                }
            }
        }
        let e = 2.0f32.powi(-12);
        for tier in supported_tiers().into_iter().filter(|&t| t == Tier::Scalar || t >= Tier::Avx2) {
            let mut x = vec![1.0 - e; 9];
            Kernels::for_tier(tier).unwrap().mul_add(&mut x, &[1.0 + e; 9], &[-1.0; 9]).unwrap();
            assert!(x.iter().all(|&v| v == -(e * e)), "{tier}: {x:?} (fused)");
        }
        let mut x = vec![0.0; 2];
        assert!(crate::kernels().mul_add(&mut x, &[0.0; 3], &[0.0; 2]).is_err());
        assert!(crate::kernels().mul_add(&mut x, &[0.0; 2], &[0.0; 1]).is_err());
    }
}
