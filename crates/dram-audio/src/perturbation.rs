//! Jitter (local) and shimmer (local, dB) of the long (60 ms) frame by
//! waveform matching.
//!
//! Starting at the largest peak in the first period (polarity chosen by the
//! larger of the positive and negative extremes), each next period length
//! `L` is the lag in `[0.88, 1.12] T0` (jitter beyond 12% is not voice) that maximises the normalised
//! cross-correlation of the one-period segment centred on the current mark
//! with the segment `L` later, refined to a fraction of a sample by a
//! parabola; the chain stops at the frame end or when that correlation falls
//! below [`MIN_MATCH`]. The amplitude of a period is the largest
//! polarity-corrected sample of the one-period segment around its mark.
//!
//! - jitterLocal = mean `|L_i - L_{i-1}|` / mean `L_i` (a fraction), from at
//!   least 2 periods;
//! - shimmerLocaldB = mean `|20 log10(A_i / A_{i-1})|`, from at least 2
//!   amplitudes.
//!
//! Both are 0 (undefined) when there are too few periods.

/// Lowest cross-correlation accepted between consecutive periods.
pub(crate) const MIN_MATCH: f32 = 0.5;
/// Most periods measured in one frame.
const MAX_PERIODS: usize = 128;
/// Most lags searched per period (`0.24 T0 + 3` for `T0` up to 520 samples:
/// 31 Hz at 16 kHz, below the lowest `f0_min_hz` accepted).
const MAX_LAGS: usize = 128;

/// Jitter and shimmer of one frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct Perturbation {
    pub(crate) jitter: f32,
    pub(crate) shimmer_db: f32,
}

fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut s = [0.0f32; 8];
    let n = a.len().min(b.len());
    let (ca, cb) = (&a[..n], &b[..n]);
    let mut ia = ca.chunks_exact(8);
    let mut ib = cb.chunks_exact(8);
    for (x, y) in (&mut ia).zip(&mut ib) {
        for l in 0..8 {
            s[l] += x[l] * y[l];
        }
    }
    let mut t = ((s[0] + s[1]) + (s[2] + s[3])) + ((s[4] + s[5]) + (s[6] + s[7]));
    for (x, y) in ia.remainder().iter().zip(ib.remainder()) {
        t += x * y;
    }
    t
}

/// Jitter and shimmer of frame `x` (mean removed) whose period is `t0`
/// samples.
pub(crate) fn perturbation(x: &[f32], t0: f32) -> Perturbation {
    let out = Perturbation::default();
    let n = x.len();
    if t0.is_nan() || t0 < 4.0 {
        return out;
    }
    let w = t0.round() as usize;
    let half = w / 2;
    let lo = (0.88 * t0).floor() as usize;
    let hi = (1.12 * t0).ceil() as usize;
    // The least signal one period needs (the chain's own bound below, at
    // the earliest mark): a frame of a low voice may hold one period and two
    // amplitudes, which is a shimmer, if not a jitter.
    if hi + 2 + w > n || hi + 3 - lo > MAX_LAGS {
        return out;
    }
    let (mx, mn) = x.iter().fold((f32::MIN, f32::MAX), |(a, b), &v| (a.max(v), b.min(v)));
    let sign = if mx >= -mn { 1.0f32 } else { -1.0 };
    let peak_in = |from: usize| -> (usize, f32) {
        let mut best = from;
        for i in from..(from + w).min(n) {
            if sign * x[i] > sign * x[best] {
                best = i;
            }
        }
        (best, sign * x[best])
    };
    let (mut m, a0) = peak_in(half);
    let mut periods = [0.0f32; MAX_PERIODS];
    let mut amps = [0.0f32; MAX_PERIODS + 1];
    amps[0] = a0;
    let mut np = 0;
    // Lags lo-2 ..= hi+2 may be evaluated (for the refinement and the
    // parabola), so the chain needs that much signal after the mark.
    while np < MAX_PERIODS && m + hi + 2 + w - half <= n && m >= half && lo >= 3 {
        let seg = &x[m - half..m - half + w];
        let e0 = dot(seg, seg);
        if e0.is_nan() || e0 <= 0.0 {
            break;
        }
        // Energies of the segments at lags lo-1 ..= hi+1, sliding.
        let first = m + lo - 1 - half;
        let mut energies = [0.0f32; MAX_LAGS];
        let mut e = dot(&x[first..first + w], &x[first..first + w]);
        energies[0] = e;
        for i in 1..hi + 3 - lo {
            let s = first + i;
            e += x[s + w - 1] * x[s + w - 1] - x[s - 1] * x[s - 1];
            energies[i] = e;
        }
        let corr = |l: usize| -> f32 {
            let s = m + l - half;
            let e = energies[l + 1 - lo].max(0.0);
            if e > 0.0 { dot(seg, &x[s..s + w]) / (e0 * e).sqrt() } else { 0.0 }
        };
        // Coarse search on every other lag, then the neighbours.
        let mut best_l = lo;
        let mut best_c = f32::MIN;
        let mut l = lo;
        while l <= hi {
            let c = corr(l);
            if c > best_c {
                best_c = c;
                best_l = l;
            }
            l += 2;
        }
        for l in [best_l.saturating_sub(1), best_l + 1] {
            if (lo..=hi).contains(&l) {
                let c = corr(l);
                if c > best_c {
                    best_c = c;
                    best_l = l;
                }
            }
        }
        if best_c.is_nan() || best_c < MIN_MATCH {
            break;
        }
        let (ca, cb) = (corr(best_l - 1), corr(best_l + 1));
        let mut lf = best_l as f32;
        let den = ca - 2.0 * best_c + cb;
        if den < 0.0 {
            lf += (0.5 * (ca - cb) / den).clamp(-0.5, 0.5);
        }
        periods[np] = lf;
        m += best_l;
        let (_, a) = peak_in(m - half);
        amps[np + 1] = a;
        np += 1;
    }
    let mut res = out;
    if np >= 2 {
        let mean: f32 = periods[..np].iter().sum::<f32>() / np as f32;
        let d: f32 = periods[..np].windows(2).map(|p| (p[1] - p[0]).abs()).sum::<f32>() / (np - 1) as f32;
        if mean > 0.0 {
            res.jitter = d / mean;
        }
    }
    let na = np + 1;
    if na >= 2 && amps[..na].iter().all(|&a| a > 0.0) {
        res.shimmer_db =
            amps[..na].windows(2).map(|a| (20.0 * (a[1] / a[0]).log10()).abs()).sum::<f32>() / (na - 1) as f32;
    }
    res
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pulses at the given positions with the given amplitudes, each
    /// followed by a damped 900 Hz ring (fs 16 kHz).
    pub(crate) fn pulses(n: usize, marks: &[usize], amps: &[f32]) -> Vec<f32> {
        let mut x = vec![0.0f32; n];
        for (&p, &a) in marks.iter().zip(amps) {
            for k in 0..60 {
                if p + k < n {
                    let t = k as f32 / 16000.0;
                    x[p + k] += a * (-t * 900.0).exp() * (2.0 * std::f32::consts::PI * 900.0 * t).cos();
                }
            }
        }
        x
    }

    #[test]
    fn alternating_periods_and_amplitudes() {
        let mut marks = vec![10usize];
        let mut amps = vec![1.0f32];
        let mut i = 0;
        while *marks.last().unwrap() < 960 {
            let p = if i % 2 == 0 { 100 } else { 104 };
            marks.push(marks.last().unwrap() + p);
            amps.push(if i % 2 == 0 { 0.8 } else { 1.0 });
            i += 1;
        }
        let x = pulses(960, &marks, &amps);
        let p = perturbation(&x, 102.0);
        assert!((p.jitter - 4.0 / 102.0).abs() < 0.003, "{p:?}");
        assert!((p.shimmer_db - 1.938).abs() < 0.05, "{p:?}");
    }

    #[test]
    fn a_low_voice_with_one_period_in_the_frame_has_a_shimmer() {
        // 50 Hz at 16 kHz: 320-sample periods, of which the 960-sample frame
        // holds one whole one after the first mark. Two amplitudes 1.0 and
        // 0.8 give |20 log10 0.8| = 1.938 dB; one period, no jitter.
        let x = pulses(960, &[170, 490, 810], &[1.0, 0.8, 1.0]);
        let p = perturbation(&x, 320.0);
        assert!((p.shimmer_db - 1.938).abs() < 0.05, "{p:?}");
        assert_eq!(p.jitter, 0.0, "{p:?}");
    }

    #[test]
    fn perfectly_periodic_has_no_perturbation() {
        let marks: Vec<usize> = (0..10).map(|i| 5 + i * 120).collect();
        let x = pulses(960, &marks, &[0.5; 10]);
        let p = perturbation(&x, 120.0);
        assert!(p.jitter < 1e-3 && p.shimmer_db < 1e-3, "{p:?}");
    }

    #[test]
    fn too_long_a_period_or_silence_gives_zero() {
        assert_eq!(perturbation(&[0.0; 960], 100.0), Perturbation::default());
        assert_eq!(perturbation(&[0.1; 960], 500.0), Perturbation::default());
        assert_eq!(perturbation(&[0.1; 960], f32::NAN), Perturbation::default());
    }
}
