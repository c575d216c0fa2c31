//! Hyperbolic tangent and its backward pass.
//!
//! Method: for `|x| < 0.625`, `x + x^3 P(x^2)` with a degree-4 polynomial `P`
//! fitted for this crate (near-minimax in relative error, `1.2e-8` before
//! rounding); otherwise `sign(x) (1 - 2 / (e^{2|x|} + 1))` with the vector
//! `exp` of this crate.
//!
//! Error bound (tested against `f64` on every tier): absolute error at most
//! [`TANH_MAX_ABS_ERR`] everywhere and relative error at most
//! [`TANH_MAX_REL_ERR`] for `x != 0`. `tanh(+-0) = +-0`, large `|x|` gives
//! exactly `+-1`, NaN gives NaN.

use crate::error::ShapeError;
use crate::exp::exp_n;
use crate::isa::{Isa, SimdOp, lanes_of};
use crate::real::Real;
use crate::sigmoid::recip_one_plus;
use crate::{Kernels, Tier};

/// The stated maximum absolute error of the SIMD tanh.
pub const TANH_MAX_ABS_ERR: f64 = 1.5e-7;
/// The stated maximum relative error of the SIMD tanh (`x != 0`).
pub const TANH_MAX_REL_ERR: f64 = 3.0e-7;

const SMALL: f32 = 0.625;
const P0: f32 = -0.333_332_8;
const P1: f32 = 0.133_313_82;
const P2: f32 = -0.053_735_4;
const P3: f32 = 0.020_626_517;
const P4: f32 = -0.005_692_214;

/// `tanh(x)` lane-wise; see the module doc.
#[inline(always)]
pub(crate) fn tanh_v<I: Isa>(isa: I, x: I::V) -> I::V {
    let [y] = tanh_n(isa, [x]);
    y
}

/// `tanh(x)` on `N` vectors in lockstep (see [`exp_n`]); every lane
/// computes the same operations whatever `N`.
#[inline(always)]
pub(crate) fn tanh_n<I: Isa, const N: usize>(isa: I, x: [I::V; N]) -> [I::V; N] {
    let e: [I::V; N] = exp_n(isa, lockstep!(isa, N, |k| tanh_exp_arg(isa, x[k])));
    lockstep!(isa, N, |k| tanh_finish(isa, x[k], recip_one_plus(isa, e[k])))
}

/// The argument `2|x|` of the exponential that `tanh(x)` needs.
#[inline(always)]
pub(crate) fn tanh_exp_arg<I: Isa>(isa: I, x: I::V) -> I::V {
    let a = isa.abs(x);
    isa.add(a, a)
}

/// `tanh(x)` from `x` and `r = 1 / (1 + e^{2|x|})`: the polynomial for
/// `|x| < 0.625`, otherwise `1 - 2r`, with the sign of `x`. (`2r` is exactly
/// `2 / (1 + e^{2|x|})` wherever `r` is a normal number, and where it is not
/// both round `1 - 2r` to 1.)
#[inline(always)]
pub(crate) fn tanh_finish<I: Isa>(isa: I, x: I::V, r: I::V) -> I::V {
    let a = isa.abs(x);
    let s = isa.mul(x, x);
    let mut p = isa.splat(P4);
    p = isa.fma(p, s, isa.splat(P3));
    p = isa.fma(p, s, isa.splat(P2));
    p = isa.fma(p, s, isa.splat(P1));
    p = isa.fma(p, s, isa.splat(P0));
    let small = isa.fma(isa.mul(x, s), p, x);
    let large = isa.sub(isa.splat(1.0), isa.add(r, r));
    // Both branches have the sign of x; copysign also keeps tanh(-0) = -0.
    isa.copysign(isa.select_lt(a, isa.splat(SMALL), small, large), x)
}

/// Reference: `x[i] = tanh(x[i])` with the scalar type's own `tanh`.
pub fn tanh_ref<T: Real>(x: &mut [T]) {
    for v in x {
        *v = v.tanh();
    }
}

/// Reference backward: `dx[i] += dy[i] * (1 - y[i]^2)`, `y` the forward output.
pub fn tanh_backward_ref<T: Real>(dx: &mut [T], y: &[T], dy: &[T]) {
    for ((d, &y), &g) in dx.iter_mut().zip(y).zip(dy) {
        *d += g * (T::ONE - y * y);
    }
}

struct TanhOp<'a> {
    x: &'a mut [f32],
}

impl SimdOp for TanhOp<'_> {
    type Output = ();
    #[inline(always)]
    fn run<I: Isa>(self, isa: I) {
        map_inplace_lockstep!(isa, self.x, 4, |vs| tanh_n(isa, vs), |v| tanh_v(isa, v));
    }
}

struct TanhBackwardOp<'a> {
    dx: &'a mut [f32],
    y: &'a [f32],
    dy: &'a [f32],
}

impl SimdOp for TanhBackwardOp<'_> {
    type Output = ();
    #[inline(always)]
    fn run<I: Isa>(self, isa: I) {
        let one = isa.splat(1.0);
        // d + g * (1 - y*y)
        zip3_inplace!(isa, self.dx, self.y, self.dy, |d, y, g| isa.fma(g, isa.sub(one, isa.mul(y, y)), d));
    }
}

impl Kernels {
    /// `x[i] = tanh(x[i])` in place (bounds: [`TANH_MAX_ABS_ERR`], [`TANH_MAX_REL_ERR`]).
    pub fn tanh(&self, x: &mut [f32]) {
        if self.tier() == Tier::Scalar { tanh_ref(x) } else { self.simd(TanhOp { x }) }
    }

    /// Backward of [`Kernels::tanh`] given its output `y`:
    /// `dx[i] += dy[i] * (1 - y[i]^2)`. All three have the same length.
    pub fn tanh_backward(&self, dx: &mut [f32], y: &[f32], dy: &[f32]) -> Result<(), ShapeError> {
        ShapeError::check_len("tanh_backward", "y", dx.len(), y.len())?;
        ShapeError::check_len("tanh_backward", "dy", dx.len(), dy.len())?;
        if self.tier() == Tier::Scalar {
            tanh_backward_ref(dx, y, dy)
        } else {
            self.simd(TanhBackwardOp { dx, y, dy })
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
    fn tanh_error_bounds_hold_on_every_tier() {
        let mut xs: Vec<f32> = (0..400_001).map(|i| -12.0 + 24.0 * i as f32 / 400_000.0).collect();
        // Densely around the branch point and near zero.
        xs.extend((0..20_001).map(|i| 0.6 + 0.05 * i as f32 / 20_000.0));
        xs.extend((0..20_001).map(|i| -0.6 - 0.05 * i as f32 / 20_000.0));
        xs.extend([1e-30, -1e-30, 1e-7, -1e-7, 1e-3, f32::MIN_POSITIVE]);
        for tier in supported_tiers() {
            let k = Kernels::for_tier(tier).unwrap();
            let mut y = xs.clone();
            k.tanh(&mut y);
            let (mut worst_abs, mut worst_rel) = (0.0f64, 0.0f64);
            for (&x, &y) in xs.iter().zip(&y) {
                let want = (x as f64).tanh();
                let err = ((y as f64) - want).abs();
                worst_abs = worst_abs.max(err);
                if x != 0.0 {
                    worst_rel = worst_rel.max(err / want.abs());
                }
            }
            assert!(worst_abs <= TANH_MAX_ABS_ERR, "{tier}: abs {worst_abs:e}");
            assert!(worst_rel <= TANH_MAX_REL_ERR, "{tier}: rel {worst_rel:e}");
        }
    }

    #[test]
    fn tanh_special_values() {
        for tier in supported_tiers() {
            let k = Kernels::for_tier(tier).unwrap();
            let mut y = vec![0.0, -0.0, 20.0, -20.0, 1e6, f32::INFINITY, f32::NEG_INFINITY, f32::NAN];
            k.tanh(&mut y);
            assert_eq!(y[0].to_bits(), 0.0f32.to_bits(), "{tier}");
            assert_eq!(y[1].to_bits(), (-0.0f32).to_bits(), "{tier}");
            assert_eq!(&y[2..7], &[1.0, -1.0, 1.0, 1.0, -1.0], "{tier}");
            assert!(y[7].is_nan(), "{tier}");
        }
    }

    #[test]
    fn tanh_backward_hand_case_and_tiers() {
        // y = 0.5: 1 - y^2 = 0.75; dy = 4 -> +3.
        let mut dx = vec![1.0f64];
        tanh_backward_ref(&mut dx, &[0.5], &[4.0]);
        assert_eq!(dx, vec![4.0]);
        let mut rng = Rng::new(5);
        for n in [0usize, 1, 9, 16, 17, 100] {
            let y = rng.vec_f32(n, -1.0, 1.0);
            let dy = rng.vec_f32(n, -2.0, 2.0);
            let dx0 = rng.vec_f32(n, -1.0, 1.0);
            let mut want = dx0.clone();
            tanh_backward_ref(&mut want, &y, &dy);
            for tier in supported_tiers() {
                let k = Kernels::for_tier(tier).unwrap();
                let mut got = dx0.clone();
                k.tanh_backward(&mut got, &y, &dy).unwrap();
                check_close(&format!("{tier} n={n}"), &got, &want, 1e-6, 1e-6).unwrap();
            }
        }
        let mut short = vec![0.0; 2];
        assert!(crate::kernels().tanh_backward(&mut short, &[0.0; 2], &[0.0; 1]).is_err());
    }
}
