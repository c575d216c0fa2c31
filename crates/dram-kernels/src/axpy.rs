//! `y += alpha x`.

use crate::error::ShapeError;
use crate::isa::{Isa, SimdOp};
use crate::real::Real;
use crate::{Kernels, Tier};

/// Reference: `y[i] += alpha * x[i]`.
pub fn axpy_ref<T: Real>(alpha: T, x: &[T], y: &mut [T]) {
    for (y, &x) in y.iter_mut().zip(x) {
        *y += alpha * x;
    }
}

struct AxpyOp<'a> {
    alpha: f32,
    x: &'a [f32],
    y: &'a mut [f32],
}

impl SimdOp for AxpyOp<'_> {
    type Output = ();
    #[inline(always)]
    fn run<I: Isa>(self, isa: I) {
        let n = self.x.len().min(self.y.len());
        let l = I::LANES;
        let av = isa.splat(self.alpha);
        let (px, py) = (self.x.as_ptr(), self.y.as_mut_ptr());
        let mut i = 0;
        while i + l <= n {
            // Safety: i + l <= n <= both lengths.
            unsafe {
                let r = isa.fma(av, isa.load(px.add(i)), isa.load(py.add(i)));
                isa.store(py.add(i), r);
            }
            i += l;
        }
        while i < n {
            self.y[i] = self.alpha.mul_add(self.x[i], self.y[i]);
            i += 1;
        }
    }
}

impl Kernels {
    /// `y[i] += alpha * x[i]`; `x` and `y` have the same length.
    pub fn axpy(&self, alpha: f32, x: &[f32], y: &mut [f32]) -> Result<(), ShapeError> {
        ShapeError::check_len("axpy", "y", x.len(), y.len())?;
        if self.tier() == Tier::Scalar {
            axpy_ref(alpha, x, y)
        } else {
            self.simd(AxpyOp { alpha, x, y })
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
    fn axpy_hand_case_is_exact() {
        for tier in supported_tiers() {
            let k = Kernels::for_tier(tier).unwrap();
            for n in 0..50usize {
                let x: Vec<f32> = (0..n).map(|i| i as f32).collect();
                let mut y = vec![1.0f32; n];
                k.axpy(3.0, &x, &mut y).unwrap();
                let want: Vec<f32> = (0..n).map(|i| 1.0 + 3.0 * i as f32).collect();
                assert_eq!(y, want, "{tier} n={n}");
            }
        }
    }

    #[test]
    fn axpy_matches_reference_and_checks_lengths() {
        let mut rng = Rng::new(3);
        for n in [1usize, 15, 16, 31, 64, 203] {
            let x = rng.vec_f32(n, -1.0, 1.0);
            let y0 = rng.vec_f32(n, -1.0, 1.0);
            let mut want = y0.clone();
            axpy_ref(0.7, &x, &mut want);
            for tier in supported_tiers() {
                let mut y = y0.clone();
                Kernels::for_tier(tier).unwrap().axpy(0.7, &x, &mut y).unwrap();
                check_close(&format!("{tier}"), &y, &want, 1e-7, 1e-6).unwrap();
            }
        }
        let mut y = vec![0.0; 2];
        assert!(crate::kernels().axpy(1.0, &[0.0; 3], &mut y).is_err());
    }
}
