//! Harmonic amplitudes of the long (60 ms) frame's magnitude spectrum:
//! H1-H2, H1-A3 and the formant amplitudes relative to H1.
//!
//! The amplitude of the harmonic at `h F0` is the largest spectral magnitude
//! within `h F0 ± F0/4` (at least one bin), refined by a parabola through
//! the dB values of the peak bin and its neighbours.

/// dB floor of a harmonic amplitude (magnitude 1e-10).
const FLOOR_DB: f32 = -200.0;

/// Peak level in dB near frequency `f` (Hz) of magnitude spectrum `mag`
/// with bin spacing `df`; `half` is the search half-width in Hz.
pub(crate) fn peak_db(mag: &[f32], df: f32, f: f32, half: f32) -> f32 {
    let n = mag.len();
    if n < 3 || f.is_nan() || f <= 0.0 {
        return FLOOR_DB;
    }
    let db = |k: usize| 20.0 * mag[k].max(1e-10).log10();
    let lo = (((f - half) / df).ceil().max(1.0) as usize).min(n - 2);
    let hi = (((f + half) / df).floor() as usize).clamp(lo, n - 2);
    let mut best = lo;
    for k in lo..=hi {
        if mag[k] > mag[best] {
            best = k;
        }
    }
    let (a, b, c) = (db(best - 1), db(best), db(best + 1));
    let den = a - 2.0 * b + c;
    if den < 0.0 {
        let d = (0.5 * (a - c) / den).clamp(-0.5, 0.5);
        b - 0.25 * (a - c) * d
    } else {
        b
    }
}

/// The harmonic LLDs of one voiced frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct HarmonicLlds {
    /// H1 - H2 (dB).
    pub(crate) h1_h2: f32,
    /// H1 - A3 (dB): A3 is the strongest of the harmonics nearest F3 and its
    /// two neighbours; 0 when there is no F3.
    pub(crate) h1_a3: f32,
    /// Level of the harmonic nearest each formant minus H1 (dB); 0 where the
    /// formant is missing.
    pub(crate) formant_amp: [f32; 3],
}

/// Computes [`HarmonicLlds`] for pitch `f0` and formant frequencies
/// `formants` (0 = missing) from magnitude spectrum `mag` (bin spacing `df`).
pub(crate) fn harmonic_llds(mag: &[f32], df: f32, f0: f32, formants: &[f32; 3]) -> HarmonicLlds {
    let mut out = HarmonicLlds::default();
    if f0.is_nan() || f0 <= 0.0 {
        return out;
    }
    let half = (0.25 * f0).max(df);
    let nyq = df * (mag.len().saturating_sub(2)) as f32;
    let harm = |h: f32| -> Option<f32> {
        let f = h * f0;
        if h >= 1.0 && f < nyq { Some(peak_db(mag, df, f, half)) } else { None }
    };
    let Some(h1) = harm(1.0) else { return out };
    if let Some(h2) = harm(2.0) {
        out.h1_h2 = h1 - h2;
    }
    let f3 = formants[2];
    if f3 > 0.0 {
        let c = (f3 / f0).round();
        let a3 = [c - 1.0, c, c + 1.0].iter().filter_map(|&h| harm(h)).fold(f32::NEG_INFINITY, f32::max);
        if a3.is_finite() {
            out.h1_a3 = h1 - a3;
        }
    }
    for (i, &fk) in formants.iter().enumerate() {
        if fk > 0.0
            && let Some(a) = harm((fk / f0).round().max(1.0))
        {
            out.formant_amp[i] = a - h1;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A Gaussian-shaped line spectrum with peaks of `amps[h-1]` at `h f0`.
    fn lines(f0: f32, amps: &[f32], df: f32, n: usize) -> Vec<f32> {
        (0..n)
            .map(|k| {
                let f = k as f32 * df;
                amps.iter()
                    .enumerate()
                    .map(|(i, &a)| {
                        let d = (f - (i + 1) as f32 * f0) / 13.0;
                        a * (-0.5 * d * d).exp()
                    })
                    .sum()
            })
            .collect()
    }

    #[test]
    fn h1_h2_of_a_line_spectrum() {
        let df = 16000.0 / 2048.0;
        let mag = lines(200.0, &[1.0, 0.5, 0.25, 0.1], df, 1025);
        let h = harmonic_llds(&mag, df, 200.0, &[0.0; 3]);
        assert!((h.h1_h2 - 6.02).abs() < 0.1, "{}", h.h1_h2);
        assert_eq!(h.h1_a3, 0.0);
    }

    #[test]
    fn formant_amplitudes_pick_the_nearest_harmonic() {
        let df = 16000.0 / 2048.0;
        let amps: Vec<f32> = (1..=20)
            .map(|h| {
                if h == 4 {
                    2.0
                } else if h == 13 {
                    0.1
                } else {
                    0.5
                }
            })
            .collect();
        let mag = lines(100.0, &amps, df, 1025);
        let h = harmonic_llds(&mag, df, 100.0, &[410.0, 1000.0, 1300.0]);
        // Harmonic 4 (2.0) over H1 (0.5): +12.04 dB; harmonic 10: 0 dB;
        // harmonic 13 (0.1): -13.98 dB.
        assert!((h.formant_amp[0] - 12.04).abs() < 0.15, "{h:?}");
        assert!(h.formant_amp[1].abs() < 0.15, "{h:?}");
        assert!((h.formant_amp[2] + 13.98).abs() < 0.15, "{h:?}");
        // A3 = strongest of harmonics 12, 13, 14 = 0.5 = H1.
        assert!(h.h1_a3.abs() < 0.15, "{h:?}");
    }

    #[test]
    fn peak_db_is_robust_at_the_edges() {
        assert_eq!(peak_db(&[1.0, 2.0], 10.0, 5.0, 5.0), FLOOR_DB);
        let v = peak_db(&[0.0, 0.0, 0.0, 0.0], 10.0, 1e9, 5.0);
        assert!(v <= FLOOR_DB + 1e-3);
    }
}
