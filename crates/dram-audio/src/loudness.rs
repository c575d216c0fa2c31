//! Loudness from an auditory spectrum (Hermansky's perceptual model, PLP
//! 1990): critical-band integration on the Bark scale, equal-loudness
//! weighting, intensity-to-loudness compression by the power 0.33, summed
//! over the bands.

use crate::filterbank::{Filterbank, hz_to_bark};

/// Number of critical bands, evenly spaced on the Bark scale from 0 to the
/// Nyquist frequency.
const BANDS: usize = 26;
/// Intensity-to-loudness exponent (Stevens' power law, as in PLP).
const POWER: f32 = 0.33;

/// Hermansky's critical-band masking curve, `z` in Bark relative to the
/// band centre.
fn critical_band(z: f64) -> f64 {
    if z < -1.3 {
        0.0
    } else if z < -0.5 {
        10f64.powf(2.5 * (z + 0.5))
    } else if z <= 0.5 {
        1.0
    } else if z <= 2.5 {
        10f64.powf(-(z - 0.5))
    } else {
        0.0
    }
}

/// Hermansky's equal-loudness pre-emphasis at frequency `f` Hz (the ear's
/// sensitivity at about 40 dB, tending to 1 at high frequencies).
pub(crate) fn equal_loudness(f: f64) -> f64 {
    let w2 = (2.0 * std::f64::consts::PI * f).powi(2);
    (w2 + 56.8e6) * w2 * w2 / ((w2 + 6.3e6).powi(2) * (w2 + 0.38e9))
}

/// The loudness model for one spectrum size.
#[derive(Debug, Clone)]
pub(crate) struct Loudness {
    bank: Filterbank,
    bands: Vec<f32>,
}

impl Loudness {
    /// For a one-sided power spectrum of `n_bins` bins spaced `df` Hz.
    pub(crate) fn new(df: f64, n_bins: usize) -> Loudness {
        let nyquist = df * (n_bins - 1) as f64;
        let zmax = hz_to_bark(nyquist);
        let step = zmax / (BANDS + 1) as f64;
        let bank = Filterbank::from_fn(BANDS, n_bins, |b, k| {
            if k == 0 {
                return 0.0;
            }
            let zc = step * (b + 1) as f64;
            let fc = 600.0 * (zc / 6.0).sinh();
            critical_band(hz_to_bark(k as f64 * df) - zc) * equal_loudness(fc)
        });
        Loudness { bank, bands: vec![0.0; BANDS] }
    }

    /// Loudness of power spectrum `p`: `sum_b (E(f_b) sum_k psi_b(k) p[k])^0.33`.
    pub(crate) fn eval(&mut self, p: &[f32]) -> f32 {
        self.bank.apply(p, &mut self.bands);
        self.bands.iter().map(|&e| e.max(0.0).powf(POWER)).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn power_law_in_level() {
        let mut l = Loudness::new(31.25, 257);
        let p: Vec<f32> = (0..257).map(|k| 1e-4 / (1.0 + k as f32 * 0.1)).collect();
        let p4: Vec<f32> = p.iter().map(|v| v * 4.0).collect();
        // Doubling the amplitude multiplies power by 4 and loudness by 4^0.33.
        let r = l.eval(&p4) / l.eval(&p);
        assert!((r - 4f32.powf(0.33)).abs() < 1e-4, "{r}");
        assert_eq!(l.eval(&vec![0.0; 257]), 0.0);
    }

    #[test]
    fn ear_is_less_sensitive_at_100_hz_than_at_3_khz() {
        assert!(equal_loudness(100.0) < 0.01 && equal_loudness(3000.0) > 0.5);
        assert!(critical_band(0.0) == 1.0 && critical_band(3.0) == 0.0 && critical_band(-2.0) == 0.0);
    }
}
