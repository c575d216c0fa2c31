//! The logistic function `1 / (1 + e^-x)` and its backward pass.
//!
//! Error bound (tested against `f64` on every tier): relative error at most
//! [`SIGMOID_MAX_REL_ERR`] for `x >= -87`; below that the result is at most
//! `1.7e-38` instead of the (smaller) true value. NaN gives NaN.

use crate::error::ShapeError;
use crate::exp::exp_n;
use crate::isa::{Isa, SimdOp, lanes_of};
use crate::real::Real;
use crate::{Kernels, Tier};

/// The stated maximum relative error of the SIMD sigmoid for `x >= -87`.
pub const SIGMOID_MAX_REL_ERR: f64 = 3.0e-7;

/// `1 / (1 + e^-x)` lane-wise.
#[inline(always)]
pub(crate) fn sigmoid_v<I: Isa>(isa: I, x: I::V) -> I::V {
    let [y] = sigmoid_n(isa, [x]);
    y
}

/// `1 / (1 + e^-x)` on `N` vectors in lockstep (see [`exp_n`]); every lane
/// computes the same operations whatever `N`.
#[inline(always)]
pub(crate) fn sigmoid_n<I: Isa, const N: usize>(isa: I, x: [I::V; N]) -> [I::V; N] {
    let e: [I::V; N] = exp_n(isa, lockstep!(isa, N, |k| isa.sub(isa.zero(), x[k])));
    lockstep!(isa, N, |k| recip_one_plus(isa, e[k]))
}

/// `1 / (1 + e)` lane-wise: the sigmoid of `x` from `e = e^-x`, and the part
/// of `tanh` above its polynomial range.
#[inline(always)]
pub(crate) fn recip_one_plus<I: Isa>(isa: I, e: I::V) -> I::V {
    let one = isa.splat(1.0);
    isa.div(one, isa.add(one, e))
}

/// Reference: `x[i] = 1 / (1 + e^-x[i])`.
pub fn sigmoid_ref<T: Real>(x: &mut [T]) {
    for v in x {
        *v = v.sigmoid();
    }
}

/// Reference backward: `dx[i] += dy[i] * y[i] * (1 - y[i])`, `y` the forward output.
pub fn sigmoid_backward_ref<T: Real>(dx: &mut [T], y: &[T], dy: &[T]) {
    for ((d, &y), &g) in dx.iter_mut().zip(y).zip(dy) {
        *d += g * y * (T::ONE - y);
    }
}

struct SigmoidOp<'a> {
    x: &'a mut [f32],
}

impl SimdOp for SigmoidOp<'_> {
    type Output = ();
    #[inline(always)]
    fn run<I: Isa>(self, isa: I) {
        map_inplace_lockstep!(isa, self.x, 4, |vs| sigmoid_n(isa, vs), |v| sigmoid_v(isa, v));
    }
}

struct SigmoidBackwardOp<'a> {
    dx: &'a mut [f32],
    y: &'a [f32],
    dy: &'a [f32],
}

impl SimdOp for SigmoidBackwardOp<'_> {
    type Output = ();
    #[inline(always)]
    fn run<I: Isa>(self, isa: I) {
        let one = isa.splat(1.0);
        zip3_inplace!(isa, self.dx, self.y, self.dy, |d, y, g| isa.fma(isa.mul(g, y), isa.sub(one, y), d));
    }
}

impl Kernels {
    /// `x[i] = 1 / (1 + e^-x[i])` in place (bound: [`SIGMOID_MAX_REL_ERR`]).
    pub fn sigmoid(&self, x: &mut [f32]) {
        if self.tier() == Tier::Scalar { sigmoid_ref(x) } else { self.simd(SigmoidOp { x }) }
    }

    /// Backward of [`Kernels::sigmoid`] given its output `y`:
    /// `dx[i] += dy[i] * y[i] * (1 - y[i])`. All three have the same length.
    pub fn sigmoid_backward(&self, dx: &mut [f32], y: &[f32], dy: &[f32]) -> Result<(), ShapeError> {
        ShapeError::check_len("sigmoid_backward", "y", dx.len(), y.len())?;
        ShapeError::check_len("sigmoid_backward", "dy", dx.len(), dy.len())?;
        if self.tier() == Tier::Scalar {
            sigmoid_backward_ref(dx, y, dy)
        } else {
            self.simd(SigmoidBackwardOp { dx, y, dy })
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
    fn sigmoid_error_bound_holds_on_every_tier() {
        let xs: Vec<f32> = (0..300_001).map(|i| -87.0 + 107.0 * i as f32 / 300_000.0).collect();
        for tier in supported_tiers() {
            let k = Kernels::for_tier(tier).unwrap();
            let mut y = xs.clone();
            k.sigmoid(&mut y);
            let worst = xs
                .iter()
                .zip(&y)
                .map(|(&x, &y)| {
                    let want = 1.0 / (1.0 + (-(x as f64)).exp());
                    ((y as f64) - want).abs() / want
                })
                .fold(0.0, f64::max);
            assert!(worst <= SIGMOID_MAX_REL_ERR, "{tier}: {worst:e}");
        }
    }

    #[test]
    fn sigmoid_hand_values_and_limits() {
        for tier in supported_tiers() {
            let k = Kernels::for_tier(tier).unwrap();
            let mut y = vec![0.0, 100.0, -200.0, f32::NAN];
            k.sigmoid(&mut y);
            assert_eq!(y[0], 0.5, "{tier}");
            assert_eq!(y[1], 1.0, "{tier}");
            assert!((0.0..=1.7e-38).contains(&y[2]), "{tier}: {}", y[2]);
            assert!(y[3].is_nan(), "{tier}");
        }
    }

    #[test]
    fn sigmoid_backward_hand_case_accumulates() {
        // y = 0.5: y(1-y) = 0.25; dy = 4 -> +1 on top of the existing 2.
        let mut dx = vec![2.0f64];
        sigmoid_backward_ref(&mut dx, &[0.5], &[4.0]);
        assert_eq!(dx, vec![3.0]);
        for tier in supported_tiers() {
            let k = Kernels::for_tier(tier).unwrap();
            let mut dx = vec![2.0f32; 19];
            k.sigmoid_backward(&mut dx, &[0.5; 19], &[4.0; 19]).unwrap();
            assert!(dx.iter().all(|&v| v == 3.0), "{tier}: {dx:?}");
        }
    }

    #[test]
    fn sigmoid_backward_matches_reference_on_every_tier() {
        let mut rng = Rng::new(11);
        for n in [0usize, 1, 7, 8, 15, 16, 17, 33, 128, 131] {
            let y = rng.vec_f32(n, 0.0, 1.0);
            let dy = rng.vec_f32(n, -3.0, 3.0);
            let dx0 = rng.vec_f32(n, -1.0, 1.0);
            let mut want = dx0.clone();
            sigmoid_backward_ref(&mut want, &y, &dy);
            for tier in supported_tiers() {
                let k = Kernels::for_tier(tier).unwrap();
                let mut dx = dx0.clone();
                k.sigmoid_backward(&mut dx, &y, &dy).unwrap();
                check_close(&format!("{tier} n={n}"), &dx, &want, 1e-6, 1e-6).unwrap();
            }
        }
    }

    #[test]
    fn sigmoid_backward_rejects_mismatched_lengths() {
        let k = crate::kernels();
        let mut dx = vec![0.0; 3];
        let e = k.sigmoid_backward(&mut dx, &[0.0; 2], &[0.0; 3]).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "sigmoid_backward", arg: "y", expected: 3, got: 2 });
    }
}
