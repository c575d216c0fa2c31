//! Dot product `sum_i a[i] b[i]`.

use crate::error::ShapeError;
use crate::isa::{Isa, SimdOp};
use crate::real::Real;
use crate::{Kernels, Tier};

/// Reference: the sum in index order.
pub fn dot_ref<T: Real>(a: &[T], b: &[T]) -> T {
    let mut s = T::ZERO;
    for (&x, &y) in a.iter().zip(b) {
        s += x * y;
    }
    s
}

/// The SIMD body over equal-length slices: four accumulators, then the tail.
#[inline(always)]
pub(crate) fn dot_body<I: Isa>(isa: I, a: &[f32], b: &[f32]) -> f32 {
    let n = a.len().min(b.len());
    let l = I::LANES;
    let (pa, pb) = (a.as_ptr(), b.as_ptr());
    let mut acc = [isa.zero(); 4];
    let mut i = 0;
    while i + 4 * l <= n {
        for (k, acc) in acc.iter_mut().enumerate() {
            // Safety: i + (k+1) l <= i + 4 l <= n.
            unsafe {
                *acc = isa.fma(isa.load(pa.add(i + k * l)), isa.load(pb.add(i + k * l)), *acc);
            }
        }
        i += 4 * l;
    }
    while i + l <= n {
        // Safety: i + l <= n.
        unsafe {
            acc[0] = isa.fma(isa.load(pa.add(i)), isa.load(pb.add(i)), acc[0]);
        }
        i += l;
    }
    let v = isa.add(isa.add(acc[0], acc[1]), isa.add(acc[2], acc[3]));
    let mut s = isa.hsum(v);
    while i < n {
        s += a[i] * b[i];
        i += 1;
    }
    s
}

struct DotOp<'a> {
    a: &'a [f32],
    b: &'a [f32],
}

impl SimdOp for DotOp<'_> {
    type Output = f32;
    #[inline(always)]
    fn run<I: Isa>(self, isa: I) -> f32 {
        dot_body(isa, self.a, self.b)
    }
}

impl Kernels {
    /// `sum_i a[i] b[i]`; `a` and `b` have the same length (`0` gives `0`).
    pub fn dot(&self, a: &[f32], b: &[f32]) -> Result<f32, ShapeError> {
        ShapeError::check_len("dot", "b", a.len(), b.len())?;
        Ok(if self.tier() == Tier::Scalar { dot_ref(a, b) } else { self.simd(DotOp { a, b }) })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tier::supported_tiers;
    use dram_testing::{Rng, check_close};
    use proptest::prelude::*;

    #[test]
    fn dot_hand_case_is_exact_on_every_tier() {
        // sum_{i<n} i * 2 = n(n-1), exact in f32 for these sizes.
        for tier in supported_tiers() {
            let k = Kernels::for_tier(tier).unwrap();
            for n in 0..100usize {
                let a: Vec<f32> = (0..n).map(|i| i as f32).collect();
                let b = vec![2.0f32; n];
                assert_eq!(k.dot(&a, &b).unwrap(), (n * n.saturating_sub(1)) as f32, "{tier} n={n}");
            }
        }
    }

    #[test]
    fn dot_rejects_mismatched_lengths() {
        let e = crate::kernels().dot(&[1.0; 3], &[1.0; 4]).unwrap_err();
        assert_eq!(e, ShapeError::Len { op: "dot", arg: "b", expected: 3, got: 4 });
    }

    proptest! {
        #[test]
        fn dot_matches_f64_reference_on_every_tier(n in 0usize..300, seed in any::<u64>()) {
            let mut rng = Rng::new(seed);
            let a = rng.vec_f32(n, -1.0, 1.0);
            let b = rng.vec_f32(n, -1.0, 1.0);
            let a64: Vec<f64> = a.iter().map(|&v| v as f64).collect();
            let b64: Vec<f64> = b.iter().map(|&v| v as f64).collect();
            let want = dot_ref(&a64, &b64);
            let scale: f64 = a64.iter().zip(&b64).map(|(x, y)| (x * y).abs()).sum();
            for tier in supported_tiers() {
                let got = Kernels::for_tier(tier).unwrap().dot(&a, &b).unwrap();
                // Summation error of f32 is bounded by ~n eps sum|a b|.
                let atol = 1e-7 * (n as f64 + 1.0) * scale + 1e-30;
                check_close(&format!("{tier}"), &[got], &[want], atol, 0.0).map_err(TestCaseError::fail)?;
            }
        }
    }
}
