//! Formant centre frequencies and bandwidths from the roots of the linear
//! predictor (LPC by the autocorrelation method of a pre-emphasised,
//! Hamming-windowed frame; Markel & Gray 1976, Snell & Milinazzo 1993).
//!
//! A root `z = r e^{i theta}` with `theta > 0` is a resonance at
//! `f = theta fs / (2 pi)` with 3-dB bandwidth `B = -ln(r) fs / pi`. The
//! candidates are the roots with `f` between [`MIN_HZ`] and `fs/2 - MIN_HZ`
//! and `B` below [`MAX_BANDWIDTH_HZ`]; F1, F2, F3 are the three lowest.

use realfft::num_complex::Complex64;

use crate::lpc::{autocorrelation, levinson};
use crate::roots::poly_roots;

/// Lowest formant frequency accepted (Hz).
pub(crate) const MIN_HZ: f64 = 90.0;
/// Widest bandwidth accepted (Hz); broader roots model spectral tilt, not
/// resonances.
pub(crate) const MAX_BANDWIDTH_HZ: f64 = 700.0;
/// Pre-emphasis turn-over frequency (Hz): `x[n] - exp(-2 pi 50 / fs) x[n-1]`.
const PREEMPH_HZ: f64 = 50.0;

/// F1..F3 of one frame; 0 where fewer were found.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct Formants {
    pub(crate) freq: [f32; 3],
    pub(crate) bw: [f32; 3],
}

/// Formant analysis with its scratch buffers.
#[derive(Debug, Clone)]
pub(crate) struct FormantAnalyzer {
    fs: f64,
    alpha: f64,
    window: Vec<f64>,
    x: Vec<f64>,
    r: Vec<f64>,
    a: Vec<f64>,
    tmp: Vec<f64>,
    roots: Vec<Complex64>,
    /// The last frame's roots, starting points for this frame's search.
    hints: Vec<Complex64>,
    have_hints: bool,
    work: Vec<f64>,
}

impl FormantAnalyzer {
    /// For frames of `len` samples at `fs` Hz with predictor order `order`.
    pub(crate) fn new(fs: f64, len: usize, order: usize) -> FormantAnalyzer {
        let window = crate::window::hamming(len).iter().map(|&w| w as f64).collect();
        FormantAnalyzer {
            fs,
            alpha: (-2.0 * std::f64::consts::PI * PREEMPH_HZ / fs).exp(),
            window,
            x: vec![0.0; len],
            r: vec![0.0; order + 1],
            a: vec![0.0; order + 1],
            tmp: vec![0.0; order + 1],
            roots: vec![Complex64::new(0.0, 0.0); order],
            hints: vec![Complex64::new(0.0, 0.0); order],
            have_hints: false,
            work: vec![0.0; order + 1],
        }
    }

    /// Forgets the previous frame's roots.
    pub(crate) fn reset(&mut self) {
        self.have_hints = false;
    }

    /// Formants of `frame` (mean already removed or not: a pre-emphasis
    /// removes DC anyway). The root search starts from the previous
    /// frame's roots, which changes the result only by rounding.
    pub(crate) fn analyze(&mut self, frame: &[f32]) -> Formants {
        let mut out = Formants::default();
        let n = self.x.len().min(frame.len());
        if n < 2 {
            return out;
        }
        let mut prev = frame[0] as f64;
        self.x[0] = prev * (1.0 - self.alpha) * self.window[0];
        for i in 1..n {
            let s = frame[i] as f64;
            self.x[i] = (s - self.alpha * prev) * self.window[i];
            prev = s;
        }
        autocorrelation(&self.x[..n], &mut self.r);
        // A -80 dB white-noise floor keeps the recursion well conditioned.
        self.r[0] *= 1.0 + 1e-8;
        if levinson(&self.r, &mut self.a, &mut self.tmp).is_none() {
            return out;
        }
        let hints: &[Complex64] = if self.have_hints { &self.hints } else { &[] };
        let m = poly_roots(&self.a, &mut self.roots, &mut self.work, hints);
        self.hints[..m].copy_from_slice(&self.roots[..m]);
        self.have_hints = m == self.hints.len();
        let mut cands = [(0.0f64, 0.0f64); 32];
        let mut nc = 0;
        let nyq = self.fs / 2.0;
        for z in &self.roots[..m] {
            if z.im <= 0.0 {
                continue;
            }
            let f = z.im.atan2(z.re) * self.fs / (2.0 * std::f64::consts::PI);
            let bw = -z.norm().ln() * self.fs / std::f64::consts::PI;
            if f > MIN_HZ && f < nyq - MIN_HZ && bw > 0.0 && bw < MAX_BANDWIDTH_HZ && nc < cands.len() {
                cands[nc] = (f, bw);
                nc += 1;
            }
        }
        let c = &mut cands[..nc];
        c.sort_by(|p, q| p.0.total_cmp(&q.0));
        for (i, &(f, bw)) in c.iter().take(3).enumerate() {
            out.freq[i] = f as f32;
            out.bw[i] = bw as f32;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Impulse train through a cascade of two-pole resonators.
    fn vowel(fs: f64, f0: f64, formants: &[(f64, f64)], n: usize) -> Vec<f32> {
        let period = (fs / f0).round() as usize;
        let mut x: Vec<f64> = (0..n).map(|i| if i % period == 0 { 1.0 } else { 0.0 }).collect();
        for &(f, bw) in formants {
            let r = (-std::f64::consts::PI * bw / fs).exp();
            let (a1, a2) = (2.0 * r * (2.0 * std::f64::consts::PI * f / fs).cos(), -r * r);
            let (mut y1, mut y2) = (0.0, 0.0);
            for v in x.iter_mut() {
                let y = *v + a1 * y1 + a2 * y2;
                y2 = y1;
                y1 = y;
                *v = y;
            }
        }
        x.iter().map(|&v| v as f32).collect()
    }

    #[test]
    fn finds_the_formants_of_a_synthetic_vowel() {
        let fs = 16000.0;
        let want = [(700.0, 80.0), (1220.0, 90.0), (2600.0, 120.0)];
        let x = vowel(fs, 100.0, &want, 4000);
        let mut fa = FormantAnalyzer::new(fs, 320, 16);
        let f = fa.analyze(&x[2000..2320]);
        for i in 0..3 {
            let rel = (f.freq[i] as f64 - want[i].0).abs() / want[i].0;
            assert!(rel < 0.06, "F{}: {} vs {}", i + 1, f.freq[i], want[i].0);
        }
    }

    #[test]
    fn silence_has_no_formants() {
        let mut fa = FormantAnalyzer::new(16000.0, 320, 16);
        assert_eq!(fa.analyze(&[0.0; 320]), Formants::default());
    }
}
