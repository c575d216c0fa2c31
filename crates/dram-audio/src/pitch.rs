//! Fundamental frequency, voicing and HNR of the long (60 ms) frame.
//!
//! 1. **Sub-harmonic summation** (Hermes 1988) on the magnitude spectrum:
//!    peaks are kept (bins within 2 of a local maximum, the rest set to 0),
//!    the spectrum is resampled to a logarithmic frequency axis of 48 points
//!    per octave up to [`SHS_MAX_HZ`], weighted by an arc-tangent auditory
//!    sensitivity curve, and summed over 15 harmonics with compression
//!    0.84: `H(s) = sum_{n=1}^{15} 0.84^(n-1) P(s + log2 n)`. The maximum of
//!    `H` within `[f0_min, f0_max]` is the pitch candidate.
//! 2. **Autocorrelation refinement and voicing** (Boersma 1993): the
//!    normalised autocorrelation of the signal, estimated as the windowed
//!    signal's autocorrelation divided by the window's, is searched within
//!    ±7% of the candidate's period (climbing on to the nearest local
//!    maximum, at most 20% away, if the best lag is on the range's
//!    boundary); its parabolically interpolated peak
//!    gives the period `T0 = fs / F0` and the periodicity `r` in `[0, 1]`.
//! 3. The frame is **voiced** when `r >= voicing_threshold` and its RMS is
//!    above [`SILENCE_RMS`]. Then `HNRdBACF = 10 log10(r / (1 - r))`, with
//!    `r` clamped to `[1e-4, 1 - 1e-6]` (so within -40..60 dB).

/// Harmonics summed by SHS.
pub(crate) const SHS_HARMONICS: usize = 15;
/// Weight ratio between successive harmonics.
pub(crate) const SHS_COMPRESSION: f32 = 0.84;
/// Points per octave of the logarithmic axis.
const PTS_PER_OCTAVE: f64 = 48.0;
/// Top of the spectrum used by SHS (Hz).
pub(crate) const SHS_MAX_HZ: f64 = 4000.0;
/// Frames with RMS below this (about -80 dBFS) are unvoiced.
pub(crate) const SILENCE_RMS: f32 = 1e-4;
/// Half-width of the autocorrelation search around the SHS period.
const ACF_SEARCH: f64 = 1.07;
/// How far a search that ends on its boundary may climb on.
const ACF_CLIMB: f64 = 1.2;

/// How one point of the log-frequency axis reads the linear spectrum.
#[derive(Debug, Clone, Copy)]
enum GridSource {
    /// Linear interpolation between bins `k` and `k + 1`.
    Interp(usize, f32),
    /// Maximum over bins `lo..=hi`.
    Max(usize, usize),
}

/// The result for one frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct PitchEstimate {
    /// F0 in Hz, 0 when unvoiced.
    pub(crate) f0: f32,
    /// Period in samples (0 when unvoiced).
    pub(crate) period: f32,
    /// Normalised autocorrelation at the period.
    pub(crate) r: f32,
}

impl PitchEstimate {
    /// `10 log10(r / (1 - r))` with `r` clamped to `[1e-4, 1 - 1e-6]`.
    pub(crate) fn hnr_db(&self) -> f32 {
        let r = (self.r as f64).clamp(1e-4, 1.0 - 1e-6);
        (10.0 * (r / (1.0 - r)).log10()) as f32
    }
}

/// The pitch tracker for one spectrum size.
#[derive(Debug, Clone)]
pub(crate) struct PitchTracker {
    fs: f64,
    threshold: f32,
    f0_lo: f64,
    grid: Vec<GridSource>,
    grid_w: Vec<f32>,
    offsets: [usize; SHS_HARMONICS],
    weights: [f32; SHS_HARMONICS],
    n_cand: usize,
    /// Bins read by the log-frequency axis (plus the peak neighbourhood).
    used_bins: usize,
    tau_min: usize,
    tau_max: usize,
    enh: Vec<f32>,
    s: Vec<f32>,
    h: Vec<f32>,
}

impl PitchTracker {
    /// For magnitude spectra of `n_bins` bins spaced `df` Hz, autocorrelations
    /// at `fs` Hz, pitch range `f0_min..=f0_max` Hz.
    pub(crate) fn new(fs: f64, df: f64, n_bins: usize, f0_min: f64, f0_max: f64, threshold: f32) -> PitchTracker {
        let top = SHS_MAX_HZ.min(df * (n_bins - 2) as f64);
        let n_grid = (PTS_PER_OCTAVE * (top / f0_min).log2()).floor() as usize + 1;
        let mut grid = Vec::with_capacity(n_grid);
        let mut grid_w = Vec::with_capacity(n_grid);
        let half = 2f64.powf(0.5 / PTS_PER_OCTAVE);
        for i in 0..n_grid {
            let f = f0_min * 2f64.powf(i as f64 / PTS_PER_OCTAVE);
            let lo = (f / half / df).ceil() as usize;
            let hi = ((f * half / df).floor() as usize).min(n_bins - 1);
            if lo <= hi {
                grid.push(GridSource::Max(lo, hi));
            } else {
                let pos = f / df;
                let k = (pos.floor() as usize).min(n_bins - 2);
                grid.push(GridSource::Interp(k, (pos - k as f64) as f32));
            }
            // Hermes' auditory sensitivity: an arc tangent on a log axis.
            grid_w.push((0.5 + (3.0 * (f / 65.0).log2()).atan() / std::f64::consts::PI) as f32);
        }
        let mut offsets = [0; SHS_HARMONICS];
        let mut weights = [0.0; SHS_HARMONICS];
        for n in 0..SHS_HARMONICS {
            offsets[n] = (PTS_PER_OCTAVE * ((n + 1) as f64).log2()).round() as usize;
            weights[n] = SHS_COMPRESSION.powi(n as i32);
        }
        let n_cand = ((PTS_PER_OCTAVE * (f0_max / f0_min).log2()).floor() as usize + 1).min(n_grid);
        let top_bin = grid
            .iter()
            .map(|g| match *g {
                GridSource::Interp(k, _) => k + 1,
                GridSource::Max(_, hi) => hi,
            })
            .max()
            .unwrap_or(0);
        let used_bins = (top_bin + 4).min(n_bins);
        PitchTracker {
            fs,
            threshold,
            f0_lo: f0_min,
            grid,
            grid_w,
            offsets,
            weights,
            n_cand,
            used_bins,
            tau_min: (fs / f0_max).floor().max(2.0) as usize,
            tau_max: (fs / f0_min).ceil() as usize,
            enh: vec![0.0; n_bins],
            s: vec![0.0; n_grid],
            h: vec![0.0; n_cand],
        }
    }

    /// Largest lag (samples) the autocorrelation passed to
    /// [`PitchTracker::estimate`] must cover.
    pub(crate) fn max_lag(&self) -> usize {
        self.tau_max + 1
    }

    /// The SHS pitch candidate of magnitude spectrum `mag` (Hz; 0 if the
    /// spectrum is empty).
    pub(crate) fn shs(&mut self, mag: &[f32]) -> f32 {
        let nb = self.used_bins.min(mag.len());
        self.enh[..nb].fill(0.0);
        let m = &mag[..nb];
        for (i, t) in m.windows(3).enumerate() {
            if t[1] > t[0] && t[1] >= t[2] {
                let k = i + 1;
                let lo = k.saturating_sub(2);
                let hi = (k + 2).min(nb - 1);
                self.enh[lo..=hi].copy_from_slice(&m[lo..=hi]);
            }
        }
        for (i, src) in self.grid.iter().enumerate() {
            let v = match *src {
                GridSource::Interp(k, w) => self.enh[k] + w * (self.enh[k + 1] - self.enh[k]),
                GridSource::Max(lo, hi) => self.enh[lo..=hi].iter().fold(0.0f32, |a, &b| a.max(b)),
            };
            self.s[i] = v * self.grid_w[i];
        }
        let ng = self.s.len();
        self.h.fill(0.0);
        for n in 0..SHS_HARMONICS {
            let off = self.offsets[n];
            if off >= ng {
                break;
            }
            let len = self.n_cand.min(ng - off);
            let w = self.weights[n];
            for (h, &s) in self.h[..len].iter_mut().zip(&self.s[off..off + len]) {
                *h += w * s;
            }
        }
        let mut best = 0;
        for i in 1..self.n_cand {
            if self.h[i] > self.h[best] {
                best = i;
            }
        }
        if self.h.get(best).is_none_or(|&v| v <= 0.0) {
            return 0.0;
        }
        let mut pos = best as f64;
        if best > 0 && best + 1 < self.n_cand {
            let (a, b, c) = (self.h[best - 1] as f64, self.h[best] as f64, self.h[best + 1] as f64);
            let den = a - 2.0 * b + c;
            if den < 0.0 {
                pos += (0.5 * (a - c) / den).clamp(-0.5, 0.5);
            }
        }
        (self.f0_lo * 2f64.powf(pos / PTS_PER_OCTAVE)) as f32
    }

    /// Pitch of one frame from its magnitude spectrum `mag`, its normalised
    /// autocorrelation `acf` (`acf[0] = 1`, lags up to [`Self::max_lag`]) and
    /// the RMS of the frame.
    pub(crate) fn estimate(&mut self, mag: &[f32], acf: &[f32], rms: f32) -> PitchEstimate {
        if rms.is_nan() || rms < SILENCE_RMS {
            return PitchEstimate::default();
        }
        let cand = self.shs(mag) as f64;
        if cand <= 0.0 {
            return PitchEstimate::default();
        }
        let tc = self.fs / cand;
        let last = self.tau_max.min(acf.len().saturating_sub(2));
        let lo = ((tc / ACF_SEARCH).floor() as usize).max(self.tau_min).max(1);
        let hi = ((tc * ACF_SEARCH).ceil() as usize).min(last);
        if lo > hi {
            return PitchEstimate::default();
        }
        let mut best = lo;
        for t in lo..=hi {
            if acf[t] > acf[best] {
                best = t;
            }
        }
        // The SHS peak can sit a little off (the auditory weighting tilts a
        // low tone's broad spectral peak upwards): from a range boundary,
        // climb to the nearest local maximum, up to 20% away.
        let (far_lo, far_hi) = (
            ((tc / ACF_CLIMB).floor() as usize).max(self.tau_min).max(1),
            ((tc * ACF_CLIMB).ceil() as usize).min(last),
        );
        while best == lo && best > far_lo && acf[best - 1] > acf[best] {
            best -= 1;
        }
        while best >= hi && best < far_hi && acf[best + 1] > acf[best] {
            best += 1;
        }
        let (a, b, c) = (acf[best - 1] as f64, acf[best] as f64, acf[best + 1] as f64);
        let den = a - 2.0 * b + c;
        let (mut tau, mut r) = (best as f64, b);
        if den < 0.0 {
            let d = (0.5 * (a - c) / den).clamp(-0.5, 0.5);
            tau += d;
            r = b - 0.25 * (a - c) * d;
        }
        let r = r.min(1.0) as f32;
        if r.is_nan() || r < self.threshold {
            return PitchEstimate { f0: 0.0, period: 0.0, r };
        }
        PitchEstimate { f0: (self.fs / tau) as f32, period: tau as f32, r }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use realfft::RealFftPlanner;

    /// Magnitude spectrum and normalised autocorrelation of a 60 ms frame.
    fn analyse(x: &[f32]) -> (Vec<f32>, Vec<f32>, f32) {
        let n = 2048;
        let w = crate::window::gaussian(x.len(), 0.4);
        let mut planner = RealFftPlanner::<f32>::new();
        let fwd = planner.plan_fft_forward(n);
        let inv = planner.plan_fft_inverse(n);
        let mean = x.iter().sum::<f32>() / x.len() as f32;
        let mut buf = vec![0.0f32; n];
        for i in 0..x.len() {
            buf[i] = (x[i] - mean) * w[i];
        }
        let mut spec = fwd.make_output_vec();
        fwd.process(&mut buf, &mut spec).unwrap();
        let mag: Vec<f32> = spec.iter().map(|c| c.norm()).collect();
        let mut pw: Vec<_> = spec.iter().map(|c| realfft::num_complex::Complex32::new(c.norm_sqr(), 0.0)).collect();
        let mut acf = vec![0.0f32; n];
        inv.process(&mut pw, &mut acf).unwrap();
        // Window autocorrelation.
        let mut wb = vec![0.0f32; n];
        wb[..x.len()].copy_from_slice(&w);
        let mut ws = fwd.make_output_vec();
        fwd.process(&mut wb, &mut ws).unwrap();
        let mut wp: Vec<_> = ws.iter().map(|c| realfft::num_complex::Complex32::new(c.norm_sqr(), 0.0)).collect();
        let mut wa = vec![0.0f32; n];
        inv.process(&mut wp, &mut wa).unwrap();
        let a0 = acf[0];
        let norm: Vec<f32> = (0..400).map(|t| (acf[t] / a0) / (wa[t] / wa[0])).collect();
        let rms = (x.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / x.len() as f32).sqrt();
        (mag, norm, rms)
    }

    fn tracker() -> PitchTracker {
        PitchTracker::new(16000.0, 16000.0 / 2048.0, 1025, 55.0, 1000.0, 0.5)
    }

    #[test]
    fn sine_and_harmonic_complex_pitch() {
        let mut t = tracker();
        for &f0 in &[80.0f64, 123.4, 220.0, 440.0, 700.0] {
            for n_harm in [1usize, 8] {
                let x: Vec<f32> = (0..960)
                    .map(|i| {
                        (1..=n_harm)
                            .map(|h| (2.0 * std::f64::consts::PI * f0 * h as f64 * i as f64 / 16000.0).sin() / h as f64)
                            .sum::<f64>() as f32
                            * 0.3
                    })
                    .collect();
                let (mag, acf, rms) = analyse(&x);
                let p = t.estimate(&mag, &acf, rms);
                let st = 12.0 * (p.f0 as f64 / f0).log2();
                assert!(st.abs() < 0.1, "f0 {f0} harmonics {n_harm}: got {}", p.f0);
                assert!(p.r > 0.9, "r {}", p.r);
            }
        }
    }

    #[test]
    fn missing_fundamental_is_found() {
        let mut t = tracker();
        let f0 = 150.0f64;
        let x: Vec<f32> = (0..960)
            .map(|i| {
                (2..=10).map(|h| (2.0 * std::f64::consts::PI * f0 * h as f64 * i as f64 / 16000.0).sin()).sum::<f64>()
                    as f32
                    * 0.05
            })
            .collect();
        let (mag, acf, rms) = analyse(&x);
        let p = t.estimate(&mag, &acf, rms);
        assert!((p.f0 as f64 - f0).abs() < 1.5, "{}", p.f0);
    }

    #[test]
    fn noise_and_silence_are_unvoiced() {
        let mut t = tracker();
        let mut s: u64 = 99;
        let x: Vec<f32> = (0..960)
            .map(|_| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                ((s >> 40) as f32 / (1u64 << 24) as f32) - 0.5
            })
            .collect();
        let (mag, acf, rms) = analyse(&x);
        assert_eq!(t.estimate(&mag, &acf, rms).f0, 0.0);
        let (mag, acf, rms) = analyse(&[0.0; 960]);
        assert_eq!(t.estimate(&mag, &acf, rms), PitchEstimate::default());
    }

    #[test]
    fn hnr_of_known_periodicity() {
        let p = PitchEstimate { f0: 100.0, period: 160.0, r: 10.0 / 11.0 };
        assert!((p.hnr_db() - 10.0).abs() < 1e-4);
        let p = PitchEstimate { r: 1.0, ..p };
        assert!((p.hnr_db() - 60.0).abs() < 0.01);
    }
}
