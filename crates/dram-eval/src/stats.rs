//! Descriptive statistics of a sample: mean, population standard deviation,
//! extremes and quantiles.
//!
//! Quantiles use linear interpolation between order statistics (Hyndman and
//! Fan's type 7, numpy's default): for sorted `x_0 <= .. <= x_{n-1}` and
//! level `q`, `h = (n - 1) q`, `Q(q) = x_floor(h) + (h - floor(h)) (x_ceil(h) - x_floor(h))`.

use serde::{Deserialize, Serialize};

use crate::error::EvalError;

/// The quantile levels every [`Summary`] reports.
pub const SUMMARY_QUANTILES: [f64; 7] = [0.05, 0.1, 0.25, 0.5, 0.75, 0.9, 0.95];

/// One quantile of a sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quantile {
    /// The level in `[0, 1]`.
    pub q: f64,
    /// The value.
    pub value: f64,
}

/// Statistics of a sample (all zeros for an empty one, with `n = 0`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Sample size.
    pub n: usize,
    /// Mean.
    pub mean: f64,
    /// Population standard deviation `sqrt(mean((x - mean)^2))`.
    pub std: f64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
    /// The quantiles at [`SUMMARY_QUANTILES`].
    pub quantiles: Vec<Quantile>,
}

impl Summary {
    /// Statistics of `values` (non-finite values are the caller's error;
    /// they sort last and propagate into the mean).
    pub fn of(values: &[f64]) -> Summary {
        let n = values.len();
        if n == 0 {
            return Summary {
                n: 0,
                mean: 0.0,
                std: 0.0,
                min: 0.0,
                max: 0.0,
                quantiles: SUMMARY_QUANTILES.iter().map(|&q| Quantile { q, value: 0.0 }).collect(),
            };
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n as f64;
        let mut sorted = values.to_vec();
        sorted.sort_by(f64::total_cmp);
        let quantiles = SUMMARY_QUANTILES.iter().map(|&q| Quantile { q, value: type7(&sorted, q) }).collect();
        Summary { n, mean, std: var.sqrt(), min: sorted[0], max: sorted[n - 1], quantiles }
    }

    /// The quantile at level `q` if it is one of [`SUMMARY_QUANTILES`].
    pub fn quantile(&self, q: f64) -> Option<f64> {
        self.quantiles.iter().find(|x| (x.q - q).abs() < 1e-12).map(|x| x.value)
    }
}

/// The type-7 quantile at level `q` of an ascending sample (the caller
/// sorts it, e.g. with `f64::total_cmp`). An error for an empty sample (it
/// has no quantiles) and for a level that is not a number in `[0, 1]`
/// (NaN included), rather than a clamped or NaN value.
pub fn quantile_sorted(sorted: &[f64], q: f64) -> Result<f64, EvalError> {
    if sorted.is_empty() {
        return Err(EvalError::Mismatch(format!("the quantile at level {q} of an empty sample is undefined")));
    }
    if !(0.0..=1.0).contains(&q) {
        return Err(EvalError::options("q", format!("{q} is not a quantile level; expected a number in [0, 1]")));
    }
    Ok(type7(sorted, q))
}

/// [`quantile_sorted`] for a non-empty `sorted` and `q` in `[0, 1]`. At an
/// order statistic (`h` whole) it is that value, also when infinite; between
/// two it interpolates without overflowing their difference.
fn type7(sorted: &[f64], q: f64) -> f64 {
    let n = sorted.len();
    let h = (n - 1) as f64 * q;
    let lo = (h.floor() as usize).min(n - 1);
    let hi = (lo + 1).min(n - 1);
    let frac = h - lo as f64;
    let (a, b) = (sorted[lo], sorted[hi]);
    if frac == 0.0 {
        return a;
    }
    let d = b - a;
    if d.is_finite() { a + frac * d } else { (1.0 - frac) * a + frac * b }
}

/// The mean of a slice (0 for an empty one).
pub(crate) fn mean(v: &[f64]) -> f64 {
    if v.is_empty() { 0.0 } else { v.iter().sum::<f64>() / v.len() as f64 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_of_a_hand_sample() {
        // 1..=10: mean 5.5, population variance (n^2 - 1) / 12 = 8.25.
        let v: Vec<f64> = (1..=10).rev().map(f64::from).collect();
        let s = Summary::of(&v);
        assert_eq!(s.n, 10);
        assert_eq!(s.mean, 5.5);
        assert!((s.std - 8.25f64.sqrt()).abs() < 1e-12);
        assert_eq!((s.min, s.max), (1.0, 10.0));
        // numpy.quantile(range(1, 11), [0.05, 0.25, 0.5, 0.95]) = 1.45, 3.25, 5.5, 9.55.
        assert!((s.quantile(0.05).unwrap() - 1.45).abs() < 1e-12);
        assert!((s.quantile(0.25).unwrap() - 3.25).abs() < 1e-12);
        assert!((s.quantile(0.5).unwrap() - 5.5).abs() < 1e-12);
        assert!((s.quantile(0.95).unwrap() - 9.55).abs() < 1e-12);
        assert_eq!(s.quantile(0.3), None);
    }

    #[test]
    fn empty_and_single_samples() {
        let e = Summary::of(&[]);
        assert_eq!((e.n, e.mean, e.std), (0, 0.0, 0.0));
        let one = Summary::of(&[2.5]);
        assert_eq!((one.mean, one.std, one.min, one.max), (2.5, 0.0, 2.5, 2.5));
        assert!(one.quantiles.iter().all(|q| q.value == 2.5));
        assert_eq!(quantile_sorted(&[1.0, 3.0], 0.5).unwrap(), 2.0);
        assert_eq!(mean(&[]), 0.0);
    }

    #[test]
    fn quantile_levels_outside_0_1_and_empty_samples_are_errors() {
        // NaN gave NaN and 1.5 or -0.2 were clamped silently; an empty
        // sample gave 0, a value it does not have.
        let v = [1.0, 2.0, 4.0, 8.0];
        for q in [f64::NAN, -0.2, 1.5, f64::INFINITY, -1e-300] {
            let e = quantile_sorted(&v, q).unwrap_err().to_string();
            assert!(e.starts_with("option `q`:") && e.contains("expected a number in [0, 1]"), "q {q}: {e}");
        }
        let e = quantile_sorted(&[], 0.5).unwrap_err().to_string();
        assert!(e.contains("empty sample"), "{e}");
        // The ends and the order statistics are exact; numpy.quantile([1, 2, 4, 8], [0, 0.5, 0.9, 1]).
        for (q, want) in [(0.0, 1.0), (1.0 / 3.0, 2.0), (0.5, 3.0), (0.9, 6.8), (1.0, 8.0)] {
            assert!((quantile_sorted(&v, q).unwrap() - want).abs() < 1e-12, "q {q}");
        }
        assert_eq!(quantile_sorted(&[7.0], 0.3).unwrap(), 7.0);
        // An infinite order statistic is the quantile there (inf + 0 * (inf - inf) was NaN),
        // and values whose difference overflows still interpolate.
        assert_eq!(quantile_sorted(&[1.0, f64::INFINITY, f64::INFINITY], 1.0).unwrap(), f64::INFINITY);
        assert_eq!(quantile_sorted(&[-f64::MAX, f64::MAX], 0.5).unwrap(), 0.0);
    }
}
