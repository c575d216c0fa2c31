//! `exp` on f32 vectors, and the vector building block the other activations use.
//!
//! Method: `x` is clamped to `[-87, 88]`, split as `x = n ln2 + r` with
//! `n = round(x / ln2)` and a two-part (Cody-Waite) `ln2` so that `r` is exact
//! to a few ulps, `e^r` on `|r| <= ln2/2` by its degree-7 Taylor polynomial
//! (truncation error `< 6e-9` relative) evaluated by Estrin's scheme (pairs
//! of terms, then `r^2`, then `r^4`: a chain of three multiply-adds instead
//! of Horner's seven; measured: the LSTM cell, which this chain bounds, 1.1x
//! faster than with Horner), then scaled by `2^n` built in the exponent bits.
//!
//! Error bound (tested in this file on every tier against `f64::exp`):
//! relative error at most [`EXP_MAX_REL_ERR`] for `x` in `[-87, 88]`. Outside,
//! the result is `e^-87` (about `1.6e-38`) for `x < -87` and `e^88` (about
//! `1.65e38`) for `x > 88`. NaN gives NaN.

use crate::isa::{Isa, SimdOp, lanes_of};
use crate::real::Real;
use crate::{Kernels, Tier};

/// The stated maximum relative error of the SIMD `exp` on `[-87, 88]`.
pub const EXP_MAX_REL_ERR: f64 = 2.0e-7;

const EXP_LO: f32 = -87.0;
const EXP_HI: f32 = 88.0;
const LOG2E: f32 = core::f32::consts::LOG2_E;
/// `ln 2 = LN2_HI + LN2_LO`; `LN2_HI` has 9 significant bits, so `n * LN2_HI`
/// is exact for `|n| <= 2^15`.
const LN2_HI: f32 = 0.693_359_4;
const LN2_LO: f32 = -2.121_944_4e-4;
/// `1.5 * 2^23`: adding and subtracting it rounds to the nearest integer.
const ROUND_MAGIC: f32 = 12_582_912.0;

/// `e^x` lane-wise; see the module doc for the method and the error bound.
#[inline(always)]
pub(crate) fn exp_v<I: Isa>(isa: I, x: I::V) -> I::V {
    let [y] = exp_n(isa, [x]);
    y
}

/// `e^x` on `N` vectors in lockstep: each step of the method runs on all `N`
/// vectors before the next step starts, so that `N` independent chains of
/// dependent operations sit side by side in the instruction stream (one
/// vector's chain is some twenty operations long and alone leaves most of
/// the core's execution ports idle). Every lane computes the same
/// operations whatever `N`, so [`exp_v`] (`N = 1`) gives the same bits.
#[inline(always)]
pub(crate) fn exp_n<I: Isa, const N: usize>(isa: I, x: [I::V; N]) -> [I::V; N] {
    // max/min with the constant first keep NaN (maxps returns its second operand).
    let x: [I::V; N] = lockstep!(isa, N, |k| isa.min(isa.splat(EXP_HI), isa.max(isa.splat(EXP_LO), x[k])));
    let magic = isa.splat(ROUND_MAGIC);
    let n: [I::V; N] = lockstep!(isa, N, |k| isa.sub(isa.fma(x[k], isa.splat(LOG2E), magic), magic));
    let r: [I::V; N] = lockstep!(isa, N, |k| isa.fma(n[k], isa.splat(-LN2_HI), x[k]));
    let r: [I::V; N] = lockstep!(isa, N, |k| isa.fma(n[k], isa.splat(-LN2_LO), r[k]));
    // Estrin's scheme: pairs of coefficients first, then r^2, then r^4.
    let c = |v: f32| isa.splat(v);
    let r2: [I::V; N] = lockstep!(isa, N, |k| isa.mul(r[k], r[k]));
    let q0: [I::V; N] = lockstep!(isa, N, |k| isa.add(c(1.0), r[k]));
    let q1: [I::V; N] = lockstep!(isa, N, |k| isa.fma(c(1.0 / 6.0), r[k], c(0.5)));
    let q2: [I::V; N] = lockstep!(isa, N, |k| isa.fma(c(1.0 / 120.0), r[k], c(1.0 / 24.0)));
    let q3: [I::V; N] = lockstep!(isa, N, |k| isa.fma(c(1.0 / 5040.0), r[k], c(1.0 / 720.0)));
    let r4: [I::V; N] = lockstep!(isa, N, |k| isa.mul(r2[k], r2[k]));
    let s0: [I::V; N] = lockstep!(isa, N, |k| isa.fma(q1[k], r2[k], q0[k]));
    let s1: [I::V; N] = lockstep!(isa, N, |k| isa.fma(q3[k], r2[k], q2[k]));
    let p: [I::V; N] = lockstep!(isa, N, |k| isa.fma(s1[k], r4[k], s0[k]));
    lockstep!(isa, N, |k| isa.mul(p[k], isa.pow2i(n[k])))
}

/// Reference: `x[i] = e^x[i]` with the scalar type's own `exp`.
pub fn exp_ref<T: Real>(x: &mut [T]) {
    for v in x {
        *v = v.exp();
    }
}

struct ExpOp<'a> {
    x: &'a mut [f32],
}

impl SimdOp for ExpOp<'_> {
    type Output = ();
    #[inline(always)]
    fn run<I: Isa>(self, isa: I) {
        map_inplace_lockstep!(isa, self.x, 4, |vs| exp_n(isa, vs), |v| exp_v(isa, v));
    }
}

impl Kernels {
    /// `x[i] = e^x[i]` in place. Error bound: see [`EXP_MAX_REL_ERR`] and the
    /// module doc of `exp` (the scalar tier uses `f32::exp`).
    pub fn exp(&self, x: &mut [f32]) {
        if self.tier() == Tier::Scalar { exp_ref(x) } else { self.simd(ExpOp { x }) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tier::supported_tiers;

    fn grid(lo: f32, hi: f32, n: usize) -> Vec<f32> {
        (0..n).map(|i| lo + (hi - lo) * (i as f32) / ((n - 1) as f32)).collect()
    }

    /// The stated bound holds on a dense grid over the whole range, on every tier.
    #[test]
    fn exp_error_bound_holds_on_every_tier() {
        let mut xs = grid(EXP_LO, EXP_HI, 400_001);
        xs.extend([0.0, -0.0, 1e-30, -1e-30, 0.5, -0.5, 0.346_573_6, -0.346_573_6]);
        for tier in supported_tiers() {
            let k = Kernels::for_tier(tier).unwrap();
            let mut y = xs.clone();
            k.exp(&mut y);
            let mut worst = 0.0f64;
            for (&x, &y) in xs.iter().zip(&y) {
                let want = (x as f64).exp();
                worst = worst.max(((y as f64) - want).abs() / want);
            }
            assert!(worst <= EXP_MAX_REL_ERR, "{tier}: max relative error {worst:e} > {EXP_MAX_REL_ERR:e}");
        }
    }

    #[test]
    fn exp_saturates_outside_the_range_and_keeps_nan() {
        for tier in supported_tiers().into_iter().filter(|t| *t != Tier::Scalar) {
            let k = Kernels::for_tier(tier).unwrap();
            let mut y = vec![-1000.0, -88.0, 89.0, 1000.0, f32::NAN, f32::INFINITY, f32::NEG_INFINITY];
            k.exp(&mut y);
            let lo = (EXP_LO as f64).exp();
            let hi = (EXP_HI as f64).exp();
            for (i, want) in [lo, lo, hi, hi].into_iter().enumerate() {
                assert!(((y[i] as f64) - want).abs() <= want * 1e-6, "{tier}: y[{i}] = {}", y[i]);
            }
            assert!(y[4].is_nan(), "{tier}: NaN must stay NaN");
            assert!(((y[5] as f64) - hi).abs() <= hi * 1e-6);
            assert!(((y[6] as f64) - lo).abs() <= lo * 1e-6);
        }
    }

    #[test]
    fn exp_tails_of_every_length_match_the_body() {
        for tier in supported_tiers() {
            let k = Kernels::for_tier(tier).unwrap();
            for n in 0..40 {
                let xs: Vec<f32> = (0..n).map(|i| (i as f32) * 0.37 - 5.0).collect();
                let mut y = xs.clone();
                k.exp(&mut y);
                for (x, y) in xs.iter().zip(&y) {
                    let want = (*x as f64).exp();
                    assert!(((*y as f64) - want).abs() <= want * EXP_MAX_REL_ERR, "{tier} n={n}");
                }
            }
        }
    }
}
