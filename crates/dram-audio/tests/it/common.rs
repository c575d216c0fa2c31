//! Signals with known answers, shared by the integration tests.

use std::f64::consts::PI;

/// SplitMix64: a small seeded generator, so test signals never depend on
/// another crate's version.
pub(crate) struct SplitMix64(pub(crate) u64);

impl SplitMix64 {
    pub(crate) fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub(crate) fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Standard normal (Box-Muller).
    pub(crate) fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
    }
}

pub(crate) fn sine(rate: u32, f: f64, amp: f64, seconds: f64) -> Vec<f32> {
    let n = (seconds * rate as f64) as usize;
    (0..n).map(|i| (amp * (2.0 * PI * f * i as f64 / rate as f64).sin()) as f32).collect()
}

/// `sum_h amps[h-1] sin(2 pi h f0 t)`.
pub(crate) fn harmonics(rate: u32, f0: f64, amps: &[f64], seconds: f64) -> Vec<f32> {
    let n = (seconds * rate as f64) as usize;
    (0..n)
        .map(|i| {
            let t = i as f64 / rate as f64;
            amps.iter().enumerate().map(|(h, a)| a * (2.0 * PI * (h + 1) as f64 * f0 * t).sin()).sum::<f64>() as f32
        })
        .collect()
}

pub(crate) fn white_noise(seed: u64, amp: f64, n: usize) -> Vec<f32> {
    let mut g = SplitMix64(seed);
    (0..n).map(|_| (amp * g.normal()) as f32).collect()
}

/// Noise with power spectral density proportional to 1/f above 20 Hz (made
/// by shaping white noise in the frequency domain with a naive DFT over
/// blocks; slow but exact and dependency-free, so keep `n` small).
pub(crate) fn pink_noise(seed: u64, n: usize, rate: u32) -> Vec<f32> {
    // Sum of sines with random phases and amplitudes 1/sqrt(f) on a 2 Hz
    // grid: the expected PSD is exactly proportional to 1/f.
    let mut g = SplitMix64(seed);
    let mut x = vec![0.0f64; n];
    let mut f = 20.0;
    while f < rate as f64 / 2.0 - 10.0 {
        let a = 1.0 / f.sqrt();
        let ph = 2.0 * PI * g.uniform();
        let w = 2.0 * PI * f / rate as f64;
        // Recurrence for sin(w i + ph).
        let (mut s0, mut s1) = ((ph - w).sin(), ph.sin());
        let c = 2.0 * w.cos();
        for v in x.iter_mut() {
            *v += a * s1;
            let s2 = c * s1 - s0;
            s0 = s1;
            s1 = s2;
        }
        f += 2.0;
    }
    let peak = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    x.iter().map(|v| (0.5 * v / peak) as f32).collect()
}

/// Impulses (amplitudes `amps`, cycling) at `marks`, each ringing with a
/// damped 900 Hz oscillation (a crude glottal pulse through one resonance).
pub(crate) fn pulse_train(rate: u32, n: usize, marks: &[usize], amps: &[f64]) -> Vec<f32> {
    let mut x = vec![0.0f64; n];
    for (i, &p) in marks.iter().enumerate() {
        let a = amps[i % amps.len()];
        for k in 0..((rate / 100) as usize) {
            if p + k < n {
                let t = k as f64 / rate as f64;
                x[p + k] += a * (-t * 900.0).exp() * (2.0 * PI * 900.0 * t).cos();
            }
        }
    }
    x.iter().map(|&v| (0.4 * v) as f32).collect()
}

/// A vowel: impulse train at `f0` through a glottal low-pass (two poles at
/// 0.98), cascaded two-pole resonators `(frequency, bandwidth)` and a lip
/// radiation differentiator; peak-normalised to 0.5.
pub(crate) fn vowel(rate: u32, f0: f64, formants: &[(f64, f64)], seconds: f64) -> Vec<f32> {
    let fs = rate as f64;
    let n = (seconds * fs) as usize;
    let mut x = vec![0.0f64; n];
    let mut t = 0.0;
    while (t as usize) < n {
        x[t as usize] = 1.0;
        t += fs / f0;
    }
    for _ in 0..2 {
        let mut y1 = 0.0;
        for v in x.iter_mut() {
            y1 = *v + 0.98 * y1;
            *v = y1;
        }
    }
    for &(f, bw) in formants {
        let r = (-PI * bw / fs).exp();
        let c = 2.0 * r * (2.0 * PI * f / fs).cos();
        let g = 1.0 - c + r * r;
        let (mut y1, mut y2) = (0.0, 0.0);
        for v in x.iter_mut() {
            let y = g * *v + c * y1 - r * r * y2;
            y2 = y1;
            y1 = y;
            *v = y;
        }
    }
    let mut prev = 0.0;
    for v in x.iter_mut() {
        let d = *v - prev;
        prev = *v;
        *v = d;
    }
    let peak = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    x.iter().map(|v| (0.5 * v / peak) as f32).collect()
}

/// |H(f)| of the vowel synthesiser above (without the normalisation).
pub(crate) fn vowel_response(rate: u32, formants: &[(f64, f64)], f: f64) -> f64 {
    use std::ops::{Add, Div, Mul, Sub};
    #[derive(Clone, Copy)]
    struct C(f64, f64);
    impl Mul for C {
        type Output = C;
        fn mul(self, o: C) -> C {
            C(self.0 * o.0 - self.1 * o.1, self.0 * o.1 + self.1 * o.0)
        }
    }
    impl Div for C {
        type Output = C;
        fn div(self, o: C) -> C {
            let d = o.0 * o.0 + o.1 * o.1;
            C((self.0 * o.0 + self.1 * o.1) / d, (self.1 * o.0 - self.0 * o.1) / d)
        }
    }
    impl Add for C {
        type Output = C;
        fn add(self, o: C) -> C {
            C(self.0 + o.0, self.1 + o.1)
        }
    }
    impl Sub for C {
        type Output = C;
        fn sub(self, o: C) -> C {
            C(self.0 - o.0, self.1 - o.1)
        }
    }
    let fs = rate as f64;
    let w = 2.0 * PI * f / fs;
    let zi = C(w.cos(), -w.sin()); // z^-1
    let one = C(1.0, 0.0);
    let glot = one / (one - C(0.98, 0.0) * zi);
    let mut h = glot * glot * (one - zi);
    for &(ff, bw) in formants {
        let r = (-PI * bw / fs).exp();
        let c = 2.0 * r * (2.0 * PI * ff / fs).cos();
        let den = one - C(c, 0.0) * zi + C(r * r, 0.0) * zi * zi;
        h = h * (C(1.0 - c + r * r, 0.0) / den);
    }
    (h.0 * h.0 + h.1 * h.1).sqrt()
}

/// Median of a slice (NaN-free).
pub(crate) fn median(v: &[f32]) -> f32 {
    let mut s: Vec<f32> = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    if s.is_empty() { f32::NAN } else { s[s.len() / 2] }
}

/// Mean of a slice.
pub(crate) fn mean(v: &[f32]) -> f64 {
    v.iter().map(|&x| x as f64).sum::<f64>() / v.len().max(1) as f64
}

/// Values of LLD `d` over the frames where LLD 10 (F0) is non-zero.
pub(crate) fn voiced(f: &dram_audio::Features, d: usize) -> Vec<f32> {
    f.data.chunks_exact(dram_audio::NUM_LLD).filter(|r| r[10] > 0.0).map(|r| r[d]).collect()
}

/// Values of LLD `d` over frames `from..to`.
pub(crate) fn column(f: &dram_audio::Features, d: usize, from: usize, to: usize) -> Vec<f32> {
    f.data.chunks_exact(dram_audio::NUM_LLD).skip(from).take(to.saturating_sub(from)).map(|r| r[d]).collect()
}

/// Native (100 Hz) features of mono samples at `rate`.
pub(crate) fn native(rate: u32, x: &[f32]) -> dram_audio::Features {
    dram_audio::Extractor::new(rate, &dram_audio::Config::default()).unwrap().extract_samples(x, 100.0).unwrap()
}
