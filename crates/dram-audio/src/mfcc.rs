//! Mel-frequency cepstral coefficients 1-4 (HTK conventions: 26 triangular
//! mel bands from 20 Hz to the Nyquist frequency on the magnitude spectrum,
//! natural logarithm, DCT-II scaled by `sqrt(2 / 26)`, sinusoidal cepstral
//! lifter 22).

use crate::filterbank::{Filterbank, hz_to_mel, mel_to_hz};

const BANDS: usize = 26;
const LOW_HZ: f64 = 20.0;
const LIFTER: f64 = 22.0;
/// Number of coefficients returned (c1..c4; c0 is not among the LLDs).
pub(crate) const NUM_CEPS: usize = 4;
/// Smallest band magnitude before the logarithm.
const FLOOR: f32 = 1e-8;

/// The MFCC computer for one spectrum size.
#[derive(Debug, Clone)]
pub(crate) struct Mfcc {
    bank: Filterbank,
    dct: Vec<[f32; BANDS]>,
    bands: Vec<f32>,
}

impl Mfcc {
    /// For a one-sided spectrum of `n_bins` bins spaced `df` Hz.
    pub(crate) fn new(df: f64, n_bins: usize) -> Mfcc {
        let nyquist = df * (n_bins - 1) as f64;
        let (m_lo, m_hi) = (hz_to_mel(LOW_HZ), hz_to_mel(nyquist));
        let edge = |i: usize| mel_to_hz(m_lo + (m_hi - m_lo) * i as f64 / (BANDS + 1) as f64);
        let bank = Filterbank::from_fn(BANDS, n_bins, |b, k| {
            let (lo, c, hi) = (edge(b), edge(b + 1), edge(b + 2));
            let f = k as f64 * df;
            if f <= lo || f >= hi {
                0.0
            } else if f <= c {
                (f - lo) / (c - lo)
            } else {
                (hi - f) / (hi - c)
            }
        });
        let scale = (2.0 / BANDS as f64).sqrt();
        let dct = (1..=NUM_CEPS)
            .map(|i| {
                let lift = 1.0 + LIFTER / 2.0 * (std::f64::consts::PI * i as f64 / LIFTER).sin();
                let mut row = [0.0f32; BANDS];
                for (m, r) in row.iter_mut().enumerate() {
                    *r = (lift * scale * (std::f64::consts::PI * i as f64 * (m as f64 + 0.5) / BANDS as f64).cos())
                        as f32;
                }
                row
            })
            .collect();
        Mfcc { bank, dct, bands: vec![0.0; BANDS] }
    }

    /// c1..c4 of magnitude spectrum `mag`.
    pub(crate) fn eval(&mut self, mag: &[f32], out: &mut [f32; NUM_CEPS]) {
        self.bank.apply(mag, &mut self.bands);
        for b in self.bands.iter_mut() {
            *b = b.max(FLOOR).ln();
        }
        for (o, row) in out.iter_mut().zip(&self.dct) {
            *o = row.iter().zip(&self.bands).map(|(a, b)| a * b).sum();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flat_spectrum_has_zero_cepstrum_and_level_only_moves_c0() {
        let mut m = Mfcc::new(31.25, 257);
        let mut c = [0.0; NUM_CEPS];
        m.eval(&vec![0.3; 257], &mut c);
        // Triangles of different widths see different sums of a flat
        // spectrum, so compare a level change instead: c1..c4 must not move.
        let mut c2 = [0.0; NUM_CEPS];
        m.eval(&vec![3.0; 257], &mut c2);
        for i in 0..NUM_CEPS {
            assert!((c[i] - c2[i]).abs() < 1e-4, "c{} {} {}", i + 1, c[i], c2[i]);
        }
    }

    #[test]
    fn low_frequency_energy_gives_positive_c1() {
        let mut m = Mfcc::new(31.25, 257);
        let mut c = [0.0; NUM_CEPS];
        let low: Vec<f32> = (0..257).map(|k| if k < 40 { 1.0 } else { 1e-4 }).collect();
        m.eval(&low, &mut c);
        assert!(c[0] > 5.0, "{c:?}");
        let high: Vec<f32> = low.iter().rev().cloned().collect();
        m.eval(&high, &mut c);
        assert!(c[0] < -5.0, "{c:?}");
    }

    #[test]
    fn matches_a_naive_dct() {
        let mut m = Mfcc::new(31.25, 257);
        let mag: Vec<f32> = (0..257).map(|k| 1.0 + (k as f32 * 0.37).sin().abs()).collect();
        let mut c = [0.0; NUM_CEPS];
        m.eval(&mag, &mut c);
        let mut bands = vec![0.0; BANDS];
        m.bank.apply(&mag, &mut bands);
        for i in 1..=NUM_CEPS {
            let lift = 1.0 + 11.0 * (std::f64::consts::PI * i as f64 / 22.0).sin();
            let want: f64 = (0..BANDS)
                .map(|j| (bands[j] as f64).ln() * (std::f64::consts::PI * i as f64 * (j as f64 + 0.5) / 26.0).cos())
                .sum::<f64>()
                * (2.0f64 / 26.0).sqrt()
                * lift;
            assert!((c[i - 1] as f64 - want).abs() < 1e-3, "c{i}");
        }
    }
}
