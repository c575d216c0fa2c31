//! One analysis frame: from 60 ms of 16 kHz audio to the 25 raw
//! (unsmoothed) LLDs.
//!
//! The long window (60 ms, 960 samples, Gaussian with sigma 0.4) and the
//! short window (20 ms, 320 samples, Hamming) share their centre: the short
//! one is samples `320..640` of the long one. Each frame has its mean
//! subtracted first, so a DC offset has no effect: the short frame its plain
//! mean (which disturbs the bins near 0 Hz least), the long frame its
//! window-weighted mean (which leaves a tone of only a few periods, a low
//! voice, undistorted).

use std::sync::Arc;

use realfft::num_complex::Complex32;
use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};

use crate::formants::FormantAnalyzer;
use crate::harmonics::harmonic_llds;
use crate::loudness::Loudness;
use crate::mfcc::{Mfcc, NUM_CEPS};
use crate::perturbation::perturbation;
use crate::pitch::{PitchTracker, SILENCE_RMS};
use crate::spectral::{Spectral, spectral_flux};
use crate::{Config, NUM_LLD};

/// Analysis sample rate (Hz).
pub(crate) const FS: u32 = 16_000;
/// Hop between frames (10 ms).
pub(crate) const HOP: usize = 160;
/// Short (spectral) window length (20 ms).
pub(crate) const SHORT_LEN: usize = 320;
/// Long (pitch) window length (60 ms).
pub(crate) const LONG_LEN: usize = 960;
/// Where the short window starts inside the long one.
pub(crate) const SHORT_IN_LONG: usize = (LONG_LEN - SHORT_LEN) / 2;
/// Standard deviation of the long Gaussian window, relative to half its length.
pub(crate) const GAUSS_SIGMA: f64 = 0.4;
const NFFT_S: usize = 512;
const NFFT_L: usize = 2048;

/// Index of each LLD in a frame.
pub(crate) mod idx {
    /// First of the voicing-gated LLDs (F0).
    pub(crate) const FIRST_VOICED: usize = 10;
}

/// Per-frame analysis state: FFT plans, windows, tables and scratch, all
/// allocated once.
pub(crate) struct FrameAnalyzer {
    fft_s: Arc<dyn RealToComplex<f32>>,
    fft_l: Arc<dyn RealToComplex<f32>>,
    ifft_l: Arc<dyn ComplexToReal<f32>>,
    win_s: Vec<f32>,
    win_l: Vec<f32>,
    win_l_sum: f32,
    /// Reciprocal of the long window's normalised autocorrelation,
    /// `rw[0] / rw[t]`.
    win_acf_inv: Vec<f32>,
    buf_s: Vec<f32>,
    spec_s: Vec<Complex32>,
    buf_l: Vec<f32>,
    spec_l: Vec<Complex32>,
    scratch: Vec<Complex32>,
    pow_s: Vec<f32>,
    mag_s: Vec<f32>,
    prev_mag_s: Vec<f32>,
    have_prev: bool,
    mag_l: Vec<f32>,
    acf: Vec<f32>,
    raw_l: Vec<f32>,
    /// Squares of `raw_l` (scratch).
    pow_tmp: Vec<f32>,
    raw_s: Vec<f32>,
    loudness: Loudness,
    spectral: Spectral,
    mfcc: Mfcc,
    pitch: PitchTracker,
    formants: FormantAnalyzer,
}

impl std::fmt::Debug for FrameAnalyzer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FrameAnalyzer").finish_non_exhaustive()
    }
}

impl FrameAnalyzer {
    /// Builds every table for `config` (already validated).
    pub(crate) fn new(config: &Config) -> FrameAnalyzer {
        let mut planner = RealFftPlanner::<f32>::new();
        let fft_s = planner.plan_fft_forward(NFFT_S);
        let fft_l = planner.plan_fft_forward(NFFT_L);
        let ifft_l = planner.plan_fft_inverse(NFFT_L);
        let scratch_len = fft_s.get_scratch_len().max(fft_l.get_scratch_len()).max(ifft_l.get_scratch_len());
        let win_s = crate::window::hamming(SHORT_LEN);
        let win_l = crate::window::gaussian(LONG_LEN, GAUSS_SIGMA);
        let fs = FS as f64;
        let df_s = fs / NFFT_S as f64;
        let df_l = fs / NFFT_L as f64;
        let nb_s = NFFT_S / 2 + 1;
        let nb_l = NFFT_L / 2 + 1;
        let pitch =
            PitchTracker::new(fs, df_l, nb_l, config.f0_min_hz, config.f0_max_hz, config.voicing_threshold as f32);
        // Window autocorrelation (direct; once).
        let max_lag = pitch.max_lag() + 2;
        let w0: f64 = win_l.iter().map(|&w| (w as f64) * (w as f64)).sum();
        let win_acf_inv = (0..max_lag)
            .map(|t| {
                let s: f64 = win_l[..LONG_LEN - t].iter().zip(&win_l[t..]).map(|(&a, &b)| a as f64 * b as f64).sum();
                (w0 / s) as f32
            })
            .collect();
        FrameAnalyzer {
            buf_s: vec![0.0; NFFT_S],
            spec_s: vec![Complex32::new(0.0, 0.0); nb_s],
            buf_l: vec![0.0; NFFT_L],
            spec_l: vec![Complex32::new(0.0, 0.0); nb_l],
            scratch: vec![Complex32::new(0.0, 0.0); scratch_len],
            pow_s: vec![0.0; nb_s],
            mag_s: vec![0.0; nb_s],
            prev_mag_s: vec![0.0; nb_s],
            have_prev: false,
            mag_l: vec![0.0; nb_l],
            acf: vec![0.0; max_lag],
            raw_l: vec![0.0; LONG_LEN],
            pow_tmp: vec![0.0; LONG_LEN],
            raw_s: vec![0.0; SHORT_LEN],
            loudness: Loudness::new(df_s, nb_s),
            spectral: Spectral::new(df_s as f32, nb_s),
            mfcc: Mfcc::new(df_s, nb_s),
            pitch,
            formants: FormantAnalyzer::new(fs, SHORT_LEN, config.lpc_order),
            fft_s,
            fft_l,
            ifft_l,
            win_l_sum: sum8(&win_l),
            win_s,
            win_l,
            win_acf_inv,
        }
    }

    /// Forgets the previous frame (for spectral flux).
    pub(crate) fn reset(&mut self) {
        self.have_prev = false;
        self.formants.reset();
    }

    /// The 25 raw LLDs of the frame whose long window is `long` (960
    /// samples at 16 kHz; the short window is its middle 320).
    pub(crate) fn analyze(&mut self, long: &[f32], out: &mut [f32; NUM_LLD]) {
        out.fill(0.0);
        if long.len() != LONG_LEN {
            return;
        }
        let short = &long[SHORT_IN_LONG..SHORT_IN_LONG + SHORT_LEN];

        // ---- short window: spectral LLDs ----
        let mean_s = sum8(short) / SHORT_LEN as f32;
        for (d, &s) in self.raw_s.iter_mut().zip(short) {
            *d = s - mean_s;
        }
        for ((b, &r), &w) in self.buf_s.iter_mut().zip(&self.raw_s).zip(&self.win_s) {
            *b = r * w;
        }
        self.buf_s[SHORT_LEN..].fill(0.0);
        let _ = self.fft_s.process_with_scratch(&mut self.buf_s, &mut self.spec_s, &mut self.scratch);
        for ((p, m), c) in self.pow_s.iter_mut().zip(self.mag_s.iter_mut()).zip(&self.spec_s) {
            *p = c.norm_sqr();
            *m = p.sqrt();
        }
        out[0] = self.loudness.eval(&self.pow_s);
        out[1] = self.spectral.alpha_ratio(&self.pow_s);
        out[2] = self.spectral.hammarberg(&self.pow_s);
        out[3] = self.spectral.slope_0_500(&self.pow_s);
        out[4] = self.spectral.slope_500_1500(&self.pow_s);
        out[5] = if self.have_prev { spectral_flux(&self.mag_s, &self.prev_mag_s) } else { 0.0 };
        self.prev_mag_s.copy_from_slice(&self.mag_s);
        self.have_prev = true;
        let mut c = [0.0f32; NUM_CEPS];
        self.mfcc.eval(&self.mag_s, &mut c);
        out[6..10].copy_from_slice(&c);

        // ---- long window: pitch and voice quality ----
        let mean_l = weighted_mean(long, &self.win_l, self.win_l_sum);
        for (d, &s) in self.raw_l.iter_mut().zip(long) {
            *d = s - mean_l;
        }
        for ((b, &r), &w) in self.buf_l.iter_mut().zip(&self.raw_l).zip(&self.win_l) {
            *b = r * w;
        }
        for (s, &r) in self.pow_tmp.iter_mut().zip(&self.raw_l) {
            *s = r * r;
        }
        let rms = (sum8(&self.pow_tmp) / LONG_LEN as f32).sqrt();
        // Near-silence is unvoiced (LLDs 11-25 stay 0): skip the pitch analysis.
        if rms.is_nan() || rms < SILENCE_RMS {
            return;
        }
        self.buf_l[LONG_LEN..].fill(0.0);
        let _ = self.fft_l.process_with_scratch(&mut self.buf_l, &mut self.spec_l, &mut self.scratch);
        for (m, c) in self.mag_l.iter_mut().zip(self.spec_l.iter_mut()) {
            let p = c.norm_sqr();
            *m = p.sqrt();
            *c = Complex32::new(p, 0.0);
        }
        let _ = self.ifft_l.process_with_scratch(&mut self.spec_l, &mut self.buf_l, &mut self.scratch);
        let a0 = self.buf_l[0];
        if a0 > 0.0 {
            let inv = 1.0 / a0;
            for ((a, &b), &w) in self.acf.iter_mut().zip(&self.buf_l).zip(&self.win_acf_inv) {
                *a = b * inv * w;
            }
        } else {
            self.acf.fill(0.0);
        }
        let p = self.pitch.estimate(&self.mag_l, &self.acf, rms);
        if p.f0 <= 0.0 {
            return;
        }
        out[10] = 12.0 * (p.f0 / 27.5).log2();
        let pert = perturbation(&self.raw_l, p.period);
        out[11] = pert.jitter;
        out[12] = pert.shimmer_db;
        out[13] = p.hnr_db();
        let fm = self.formants.analyze(&self.raw_s);
        let df_l = FS as f32 / NFFT_L as f32;
        let h = harmonic_llds(&self.mag_l, df_l, p.f0, &fm.freq);
        out[14] = h.h1_h2;
        out[15] = h.h1_a3;
        for i in 0..3 {
            out[16 + 3 * i] = fm.freq[i];
            out[17 + 3 * i] = fm.bw[i];
            out[18 + 3 * i] = if fm.freq[i] > 0.0 { h.formant_amp[i] } else { 0.0 };
        }
    }
}

/// Sum in eight lanes (vectorises; fixed order, so deterministic).
fn sum8(x: &[f32]) -> f32 {
    let mut s = [0.0f32; 8];
    let mut it = x.chunks_exact(8);
    for c in &mut it {
        for l in 0..8 {
            s[l] += c[l];
        }
    }
    let mut t = ((s[0] + s[1]) + (s[2] + s[3])) + ((s[4] + s[5]) + (s[6] + s[7]));
    for &v in it.remainder() {
        t += v;
    }
    t
}

/// `sum w x / sum w`: the mean as the window sees it. Subtracting it makes
/// the windowed frame's DC bin exactly zero while leaving a tone of a few
/// periods undistorted (a plain mean would not).
fn weighted_mean(x: &[f32], w: &[f32], w_sum: f32) -> f32 {
    let mut s = [0.0f32; 8];
    let n = x.len().min(w.len());
    let mut ix = x[..n].chunks_exact(8);
    let mut iw = w[..n].chunks_exact(8);
    for (a, b) in (&mut ix).zip(&mut iw) {
        for l in 0..8 {
            s[l] += a[l] * b[l];
        }
    }
    let mut t = ((s[0] + s[1]) + (s[2] + s[3])) + ((s[4] + s[5]) + (s[6] + s[7]));
    for (a, b) in ix.remainder().iter().zip(iw.remainder()) {
        t += a * b;
    }
    if w_sum > 0.0 { t / w_sum } else { 0.0 }
}
