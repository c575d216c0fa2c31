//! Sparse filterbanks over a one-sided spectrum: the Bark bands of the
//! loudness model and the mel bands of the MFCCs.

/// One band: weights for bins `start..start + weights.len()`.
#[derive(Debug, Clone)]
struct Band {
    start: usize,
    weights: Vec<f32>,
}

/// A bank of bands applied by `out[b] = sum_k w_b[k] x[k]`.
#[derive(Debug, Clone)]
pub(crate) struct Filterbank {
    bands: Vec<Band>,
}

impl Filterbank {
    /// Builds the bank from a dense weight function `w(band, bin)`; zero
    /// weights at the ends of each band are trimmed.
    pub(crate) fn from_fn(n_bands: usize, n_bins: usize, w: impl Fn(usize, usize) -> f64) -> Filterbank {
        let mut bands = Vec::with_capacity(n_bands);
        for b in 0..n_bands {
            let dense: Vec<f32> = (0..n_bins).map(|k| w(b, k) as f32).collect();
            let first = dense.iter().position(|&v| v != 0.0).unwrap_or(0);
            let last = dense.iter().rposition(|&v| v != 0.0).map_or(0, |i| i + 1);
            let weights = if last > first { dense[first..last].to_vec() } else { Vec::new() };
            bands.push(Band { start: first, weights });
        }
        Filterbank { bands }
    }

    /// `out[b] = sum_k w_b[k] x[k]` (`out.len() == self.len()`).
    pub(crate) fn apply(&self, x: &[f32], out: &mut [f32]) {
        for (band, o) in self.bands.iter().zip(out.iter_mut()) {
            let xs = &x[band.start..band.start + band.weights.len()];
            *o = xs.iter().zip(&band.weights).map(|(a, b)| a * b).sum();
        }
    }
}

/// Bark (critical-band rate) of a frequency in Hz: `6 asinh(f / 600)`
/// (Schroeder's approximation, as used by Hermansky's PLP).
pub(crate) fn hz_to_bark(f: f64) -> f64 {
    6.0 * (f / 600.0).asinh()
}

/// Mel of a frequency in Hz: `1127 ln(1 + f / 700)`.
pub(crate) fn hz_to_mel(f: f64) -> f64 {
    1127.0 * (1.0 + f / 700.0).ln()
}

/// Hz of a mel value (inverse of [`hz_to_mel`]).
pub(crate) fn mel_to_hz(m: f64) -> f64 {
    700.0 * ((m / 1127.0).exp() - 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sparse_apply_equals_dense_sum() {
        let w = |b: usize, k: usize| {
            if k >= 2 * b && k < 2 * b + 3 { (k + b) as f64 * 0.5 } else { 0.0 }
        };
        let fb = Filterbank::from_fn(4, 12, w);
        let x: Vec<f32> = (0..12).map(|k| (k * k) as f32 * 0.1).collect();
        let mut out = vec![0.0; 4];
        fb.apply(&x, &mut out);
        for b in 0..4 {
            let dense: f64 = (0..12).map(|k| w(b, k) * x[k] as f64).sum();
            assert!((out[b] as f64 - dense).abs() < 1e-5);
        }
    }

    #[test]
    fn scales_round_trip_and_known_values() {
        assert!((mel_to_hz(hz_to_mel(1234.5)) - 1234.5).abs() < 1e-9);
        assert!((hz_to_mel(1000.0) - 1000.0).abs() < 0.1);
        assert!((hz_to_bark(1000.0) - 7.70).abs() < 0.01);
    }
}
