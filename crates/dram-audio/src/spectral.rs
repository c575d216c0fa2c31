//! Spectral-balance descriptors of the short (20 ms) frame: alpha ratio,
//! Hammarberg index, the two spectral slopes and spectral flux.
//!
//! All take the one-sided power spectrum `p[k] = |X[k]|^2`, `k = 0..=n/2`,
//! with bin spacing `df` Hz.

/// Smallest power considered (keeps logarithms of silence finite):
/// 1e-12 is about -120 dB relative to a full-scale sine's bin power.
pub(crate) const POWER_FLOOR: f32 = 1e-12;

/// Bins whose centre lies in `[lo, hi]` Hz (inclusive), never bin 0.
fn bins(lo: f32, hi: f32, df: f32, n_bins: usize) -> std::ops::Range<usize> {
    let a = ((lo / df).ceil() as usize).max(1);
    let b = ((hi / df).floor() as usize + 1).min(n_bins);
    a.min(b)..b
}

/// Precomputed bin ranges and regression constants.
#[derive(Debug, Clone)]
pub(crate) struct Spectral {
    alpha_lo: std::ops::Range<usize>,
    alpha_hi: std::ops::Range<usize>,
    hb_lo: std::ops::Range<usize>,
    hb_hi: std::ops::Range<usize>,
    slope_a: Slope,
    slope_b: Slope,
}

/// A least-squares line fit of `10 log10 p[k]` against `f_k` (Hz) over a
/// fixed range of bins.
#[derive(Debug, Clone)]
struct Slope {
    range: std::ops::Range<usize>,
    df: f32,
    mean_f: f64,
    sxx: f64,
}

impl Slope {
    fn new(range: std::ops::Range<usize>, df: f32) -> Slope {
        let n = range.len().max(1) as f64;
        let mean_f = range.clone().map(|k| k as f64 * df as f64).sum::<f64>() / n;
        let sxx = range.clone().map(|k| (k as f64 * df as f64 - mean_f).powi(2)).sum::<f64>();
        Slope { range, df, mean_f, sxx }
    }

    /// Slope in dB per Hz.
    fn eval(&self, p: &[f32]) -> f32 {
        if self.sxx <= 0.0 {
            return 0.0;
        }
        let mut sxy = 0.0f64;
        for k in self.range.clone() {
            let y = 10.0 * (p[k].max(POWER_FLOOR) as f64).log10();
            sxy += (k as f64 * self.df as f64 - self.mean_f) * y;
        }
        (sxy / self.sxx) as f32
    }
}

impl Spectral {
    /// For a spectrum of `n_bins` bins spaced `df` Hz.
    pub(crate) fn new(df: f32, n_bins: usize) -> Spectral {
        Spectral {
            alpha_lo: bins(50.0, 1000.0 - 1e-3, df, n_bins),
            alpha_hi: bins(1000.0, 5000.0, df, n_bins),
            hb_lo: bins(0.0, 2000.0, df, n_bins),
            hb_hi: bins(2000.0 + 1e-3, 5000.0, df, n_bins),
            slope_a: Slope::new(bins(0.0, 500.0, df, n_bins), df),
            slope_b: Slope::new(bins(500.0, 1500.0, df, n_bins), df),
        }
    }

    /// Alpha ratio (dB): energy in 1-5 kHz over energy in 50-1000 Hz (the
    /// sign convention of Frokjaer-Jensen & Prytz, negative for most voiced
    /// speech).
    pub(crate) fn alpha_ratio(&self, p: &[f32]) -> f32 {
        let lo: f64 = p[self.alpha_lo.clone()].iter().map(|&v| v as f64).sum();
        let hi: f64 = p[self.alpha_hi.clone()].iter().map(|&v| v as f64).sum();
        let floor = POWER_FLOOR as f64;
        (10.0 * ((hi + floor) / (lo + floor)).log10()) as f32
    }

    /// Hammarberg index (dB): strongest bin in 0-2 kHz over strongest in
    /// 2-5 kHz.
    pub(crate) fn hammarberg(&self, p: &[f32]) -> f32 {
        let lo = p[self.hb_lo.clone()].iter().fold(0.0f32, |a, &b| a.max(b));
        let hi = p[self.hb_hi.clone()].iter().fold(0.0f32, |a, &b| a.max(b));
        10.0 * ((lo + POWER_FLOOR) / (hi + POWER_FLOOR)).log10()
    }

    /// Spectral slope over 0-500 Hz (dB/Hz).
    pub(crate) fn slope_0_500(&self, p: &[f32]) -> f32 {
        self.slope_a.eval(p)
    }

    /// Spectral slope over 500-1500 Hz (dB/Hz).
    pub(crate) fn slope_500_1500(&self, p: &[f32]) -> f32 {
        self.slope_b.eval(p)
    }
}

/// Spectral flux: the Euclidean distance between the current and the
/// previous frame's magnitude spectra, `sqrt(sum_k (|X_t[k]| - |X_{t-1}[k]|)^2)`.
pub(crate) fn spectral_flux(cur: &[f32], prev: &[f32]) -> f32 {
    let mut s = 0.0f64;
    for (&c, &p) in cur.iter().zip(prev) {
        let d = c as f64 - p as f64;
        s += d * d;
    }
    s.sqrt() as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    const DF: f32 = 31.25;
    const NB: usize = 257;

    #[test]
    fn flat_power_spectrum_gives_bandwidth_ratios_and_zero_slopes() {
        let s = Spectral::new(DF, NB);
        let p = vec![1e-3f32; NB];
        let want = 10.0 * (s.alpha_hi.len() as f32 / s.alpha_lo.len() as f32).log10();
        assert!((s.alpha_ratio(&p) - want).abs() < 1e-4);
        // About 4000 Hz over 950 Hz of bandwidth.
        assert!((want - 10.0 * (4000.0f32 / 950.0).log10()).abs() < 0.3, "{want}");
        assert!(s.hammarberg(&p).abs() < 1e-5);
        assert!(s.slope_0_500(&p).abs() < 1e-7 && s.slope_500_1500(&p).abs() < 1e-7);
    }

    #[test]
    fn slope_of_an_exact_exponential_spectrum() {
        // 10 log10 p = -0.02 f  (dB/Hz)
        let s = Spectral::new(DF, NB);
        let p: Vec<f32> = (0..NB).map(|k| 10f32.powf(-0.002 * k as f32 * DF)).collect();
        assert!((s.slope_0_500(&p) + 0.02).abs() < 1e-5, "{}", s.slope_0_500(&p));
        assert!((s.slope_500_1500(&p) + 0.02).abs() < 1e-5);
    }

    #[test]
    fn hammarberg_peaks() {
        let s = Spectral::new(DF, NB);
        let mut p = vec![0.0f32; NB];
        p[20] = 1.0; // 625 Hz
        p[100] = 0.01; // 3125 Hz
        assert!((s.hammarberg(&p) - 20.0).abs() < 1e-3);
    }

    #[test]
    fn flux_is_the_distance_of_magnitude_spectra() {
        let a: Vec<f32> = (0..NB).map(|k| 1.0 / (1.0 + k as f32)).collect();
        assert_eq!(spectral_flux(&a, &a), 0.0);
        let mut c = vec![0.0f32; NB];
        c[3] = 3.0;
        let mut d = vec![0.0f32; NB];
        d[9] = 4.0;
        assert!((spectral_flux(&c, &d) - 5.0).abs() < 1e-6);
        assert_eq!(spectral_flux(&vec![0.0; NB], &vec![0.0; NB]), 0.0);
    }
}
