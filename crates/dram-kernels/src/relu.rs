//! `relu(x) = max(x, 0)` and its backward pass. Exact on every tier.
//!
//! NaN stays NaN (so a diverging network is seen, not masked); `relu(-0) = -0`.

use crate::error::ShapeError;
use crate::isa::{Isa, SimdOp, lanes_of};
use crate::real::Real;
use crate::{Kernels, Tier};

/// Reference: `x[i] = x[i] < 0 ? 0 : x[i]`.
pub fn relu_ref<T: Real>(x: &mut [T]) {
    for v in x {
        if *v < T::ZERO {
            *v = T::ZERO;
        }
    }
}

/// Reference backward: `dx[i] += y[i] > 0 ? dy[i] : 0`, `y` the forward output.
pub fn relu_backward_ref<T: Real>(dx: &mut [T], y: &[T], dy: &[T]) {
    for ((d, &y), &g) in dx.iter_mut().zip(y).zip(dy) {
        if y > T::ZERO {
            *d += g;
        }
    }
}

struct ReluOp<'a> {
    x: &'a mut [f32],
}

impl SimdOp for ReluOp<'_> {
    type Output = ();
    #[inline(always)]
    fn run<I: Isa>(self, isa: I) {
        let z = isa.zero();
        map_inplace!(isa, self.x, |v| isa.select_lt(v, z, z, v));
    }
}

struct ReluBackwardOp<'a> {
    dx: &'a mut [f32],
    y: &'a [f32],
    dy: &'a [f32],
}

impl SimdOp for ReluBackwardOp<'_> {
    type Output = ();
    #[inline(always)]
    fn run<I: Isa>(self, isa: I) {
        let z = isa.zero();
        zip3_inplace!(isa, self.dx, self.y, self.dy, |d, y, g| isa.add(d, isa.select_gt(y, z, g, z)));
    }
}

impl Kernels {
    /// `x[i] = max(x[i], 0)` in place.
    pub fn relu(&self, x: &mut [f32]) {
        if self.tier() == Tier::Scalar { relu_ref(x) } else { self.simd(ReluOp { x }) }
    }

    /// Backward of [`Kernels::relu`] given its output `y`:
    /// `dx[i] += y[i] > 0 ? dy[i] : 0`. All three have the same length.
    pub fn relu_backward(&self, dx: &mut [f32], y: &[f32], dy: &[f32]) -> Result<(), ShapeError> {
        ShapeError::check_len("relu_backward", "y", dx.len(), y.len())?;
        ShapeError::check_len("relu_backward", "dy", dx.len(), dy.len())?;
        if self.tier() == Tier::Scalar {
            relu_backward_ref(dx, y, dy)
        } else {
            self.simd(ReluBackwardOp { dx, y, dy })
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tier::supported_tiers;

    #[test]
    fn relu_is_exact_on_every_tier() {
        let xs: Vec<f32> = (0..53).map(|i| i as f32 - 26.0).chain([f32::NAN, -0.0, 0.0]).collect();
        for tier in supported_tiers() {
            let k = Kernels::for_tier(tier).unwrap();
            let mut y = xs.clone();
            k.relu(&mut y);
            for (x, y) in xs.iter().zip(&y) {
                if x.is_nan() {
                    assert!(y.is_nan(), "{tier}");
                } else {
                    assert_eq!(*y, x.max(0.0), "{tier}: relu({x})");
                }
            }
        }
    }

    #[test]
    fn relu_backward_passes_gradient_only_where_output_is_positive() {
        let y: Vec<f32> = (0..37).map(|i| (i % 3) as f32 - 1.0).collect(); // -1, 0, 1, ...
        let dy: Vec<f32> = (0..37).map(|i| i as f32).collect();
        let mut want = vec![10.0f32; 37];
        relu_backward_ref(&mut want, &y, &dy);
        for (i, w) in want.iter().enumerate() {
            assert_eq!(*w, if i % 3 == 2 { 10.0 + i as f32 } else { 10.0 });
        }
        for tier in supported_tiers() {
            let k = Kernels::for_tier(tier).unwrap();
            let mut dx = vec![10.0f32; 37];
            k.relu_backward(&mut dx, &y, &dy).unwrap();
            assert_eq!(dx, want, "{tier}");
        }
        let mut short = vec![0.0; 2];
        assert!(crate::kernels().relu_backward(&mut short, &[0.0; 3], &[0.0; 2]).is_err());
    }
}
