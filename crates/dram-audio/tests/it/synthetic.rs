//! Each LLD against a signal whose answer is known, through the public API.

use crate::common::*;
use dram_audio::{Config, Extractor, NUM_LLD, resample_frames};

const ST_220: f32 = 36.0; // 12 log2(220 / 27.5)

fn semitones(f: f64) -> f32 {
    (12.0 * (f / 27.5).log2()) as f32
}

#[test]
fn sine_pitch_at_every_input_rate() {
    for &rate in &[8000u32, 16000, 22050, 44100, 48000] {
        let f = native(rate, &sine(rate, 220.0, 0.5, 1.0));
        let f0 = column(&f, 10, 10, f.frames - 10);
        assert!(f0.iter().all(|&v| v > 0.0), "{rate} Hz: unvoiced frames in a sine");
        let st = median(&f0);
        assert!((st - ST_220).abs() < 0.05, "{rate} Hz: {st} semitones, want {ST_220}");
        // HNR of a pure tone is at the top of the scale.
        assert!(median(&column(&f, 13, 10, f.frames - 10)) > 40.0);
    }
    for &hz in &[70.0, 110.0, 440.0, 880.0] {
        let f = native(16000, &sine(16000, hz, 0.3, 0.8));
        let st = median(&voiced(&f, 10));
        assert!((st - semitones(hz)).abs() < 0.05, "{hz} Hz: {st}");
    }
}

#[test]
fn h1_h2_of_harmonic_series() {
    for (amps, want) in
        [(vec![1.0, 0.5, 0.3, 0.2, 0.1], 6.02f32), (vec![0.5, 1.0, 0.3, 0.2], -6.02), (vec![1.0, 0.1, 0.3], 20.0)]
    {
        let f = native(16000, &harmonics(16000, 200.0, &amps, 1.0));
        let h = median(&voiced(&f, 14));
        assert!((h - want).abs() < 0.3, "amps {amps:?}: H1-H2 {h}, want {want}");
    }
}

#[test]
fn white_noise_balance_and_flat_slopes() {
    let x = white_noise(7, 0.1, 32000);
    let f = native(16000, &x);
    let inner = |d| column(&f, d, 2, f.frames - 2);
    // Flat power: the ratio of the bins' counts, 129 (1-5 kHz) over 30
    // (50-1000 Hz) at 31.25 Hz spacing, i.e. about 4000 / 950 Hz.
    let alpha = mean(&inner(1));
    let want = 10.0 * (129.0f64 / 30.0).log10();
    assert!((alpha - want).abs() < 0.5, "alpha {alpha}, want {want}");
    for d in [3, 4] {
        let s = mean(&inner(d));
        assert!(s.abs() < 0.004, "slope {d}: {s} dB/Hz on white noise");
    }
    let unvoiced = inner(10).iter().filter(|&&v| v == 0.0).count();
    assert!(unvoiced as f64 >= 0.95 * (f.frames - 4) as f64, "{unvoiced} of {} unvoiced", f.frames - 4);
}

/// `10 log10(1/f)` regressed on `f` over bins `lo..=hi` of 31.25 Hz.
fn pink_slope(lo: usize, hi: usize) -> f64 {
    let fs: Vec<f64> = (lo..=hi).map(|k| k as f64 * 31.25).collect();
    let ys: Vec<f64> = fs.iter().map(|f| -10.0 * f.log10()).collect();
    let (mf, my) = (fs.iter().sum::<f64>() / fs.len() as f64, ys.iter().sum::<f64>() / ys.len() as f64);
    let sxy: f64 = fs.iter().zip(&ys).map(|(f, y)| (f - mf) * (y - my)).sum();
    let sxx: f64 = fs.iter().map(|f| (f - mf).powi(2)).sum();
    sxy / sxx
}

#[test]
fn pink_noise_balance_and_slopes() {
    let x = pink_noise(3, 24000, 16000);
    let f = native(16000, &x);
    let inner = |d| column(&f, d, 2, f.frames - 2);
    // Power per bin proportional to 1/f.
    let lo: f64 = (2..=31).map(|k| 1.0 / k as f64).sum();
    let hi: f64 = (32..=160).map(|k| 1.0 / k as f64).sum();
    let want = 10.0 * (hi / lo).log10();
    let alpha = mean(&inner(1));
    assert!((alpha - want).abs() < 1.0, "alpha {alpha}, want {want}");
    // The 20 ms Hamming window's leakage flattens the steep low end a
    // little, hence 25%.
    for (d, lo, hi) in [(3usize, 1usize, 16usize), (4, 16, 48)] {
        let want = pink_slope(lo, hi);
        let got = mean(&inner(d));
        assert!(((got - want) / want).abs() < 0.25, "slope {d}: {got}, want {want}");
    }
}

#[test]
fn alternating_periods_and_amplitudes_give_known_jitter_and_shimmer() {
    let rate = 16000;
    let n = 16000;
    let mut marks = vec![40usize];
    while *marks.last().unwrap() < n {
        let p = if marks.len() % 2 == 1 { 101 } else { 103 };
        marks.push(marks.last().unwrap() + p);
    }
    let x = pulse_train(rate, n, &marks, &[1.0, 0.85]);
    let f = native(rate, &x);
    let jit = median(&voiced(&f, 11));
    let shim = median(&voiced(&f, 12));
    let want_j = 2.0 / 102.0;
    let want_s = (20.0 * (1.0f64 / 0.85).log10()) as f32;
    assert!((jit - want_j).abs() < 0.002, "jitter {jit}, want {want_j}");
    assert!((shim - want_s).abs() < 0.15, "shimmer {shim} dB, want {want_s}");
    let st = median(&voiced(&f, 10));
    assert!((st - semitones(16000.0 / 102.0)).abs() < 0.2, "F0 {st}");
}

#[test]
fn perfectly_periodic_pulses_have_no_jitter_or_shimmer() {
    let marks: Vec<usize> = (0..200).map(|i| 10 + 80 * i).collect();
    let f = native(16000, &pulse_train(16000, 16000, &marks, &[1.0]));
    assert!(median(&voiced(&f, 11)) < 1e-3);
    assert!(median(&voiced(&f, 12)) < 0.01);
}

#[test]
fn vowel_formants_bandwidths_and_harmonic_levels() {
    let rate = 16000;
    // (F0, formants, relative tolerance of F1-F3): LPC is biased towards the
    // nearest harmonic when harmonics are sparse, so a 200 Hz voice gets more.
    type Formants = [(f64, f64); 4];
    let cases: [(f64, Formants, f64); 3] = [
        (120.0, [(700.0, 80.0), (1220.0, 90.0), (2600.0, 120.0), (3500.0, 200.0)], 0.03),
        (110.0, [(350.0, 70.0), (800.0, 80.0), (2300.0, 120.0), (3300.0, 200.0)], 0.03),
        (200.0, [(300.0, 60.0), (2300.0, 100.0), (3000.0, 150.0), (3700.0, 200.0)], 0.10),
    ];
    for (f0, forms, tol) in cases {
        let x = vowel(rate, f0, &forms, 1.0);
        let f = native(rate, &x);
        for i in 0..3 {
            let got = median(&voiced(&f, 16 + 3 * i)) as f64;
            let want = forms[i].0;
            assert!(((got - want) / want).abs() < tol, "F0 {f0}: F{} {got}, want {want}", i + 1);
            if f0 < 150.0 {
                let bw = median(&voiced(&f, 17 + 3 * i)) as f64;
                assert!((bw - forms[i].1).abs() < 35.0, "F0 {f0}: B{} {bw}, want {}", i + 1, forms[i].1);
            }
        }
        let db = |fr: f64| 20.0 * vowel_response(rate, &forms, fr).log10();
        let h1h2 = db(f0) - db(2.0 * f0);
        let got = median(&voiced(&f, 14)) as f64;
        assert!((got - h1h2).abs() < 0.5, "F0 {f0}: H1-H2 {got}, want {h1h2}");
        let h3 = (forms[2].0 / f0).round();
        let a3 = [h3 - 1.0, h3, h3 + 1.0].iter().map(|&h| db(h * f0)).fold(f64::MIN, f64::max);
        let got = median(&voiced(&f, 15)) as f64;
        assert!((got - (db(f0) - a3)).abs() < 1.5, "F0 {f0}: H1-A3 {got}, want {}", db(f0) - a3);
        for i in 0..3 {
            let h = (forms[i].0 / f0).round().max(1.0);
            let want = db(h * f0) - db(f0);
            let got = median(&voiced(&f, 18 + 3 * i)) as f64;
            assert!((got - want).abs() < 1.5, "F0 {f0}: F{} level {got}, want {want}", i + 1);
        }
    }
}

#[test]
fn hnr_of_harmonics_plus_white_noise() {
    let amps: Vec<f64> = (1..=10).map(|h| 1.0 / h as f64).collect();
    let power: f64 = amps.iter().map(|a| a * a / 2.0).sum();
    let clean = harmonics(16000, 150.0, &amps, 1.5);
    for snr in [0.0f64, 10.0, 20.0] {
        let sigma = (power / 10f64.powf(snr / 10.0)).sqrt();
        let noise = white_noise(11, sigma, clean.len());
        let x: Vec<f32> = clean.iter().zip(&noise).map(|(a, b)| 0.2 * (a + b)).collect();
        let f = native(16000, &x);
        let hnr = median(&voiced(&f, 13)) as f64;
        assert!((hnr - snr).abs() < 1.5, "SNR {snr} dB: HNR {hnr}");
    }
}

#[test]
fn loudness_follows_the_power_law_and_silence_is_zero() {
    let a = native(16000, &sine(16000, 1000.0, 0.1, 0.5));
    let b = native(16000, &sine(16000, 1000.0, 0.2, 0.5));
    let ratio = median(&column(&b, 0, 5, 40)) / median(&column(&a, 0, 5, 40));
    assert!((ratio - 4f32.powf(0.33)).abs() < 1e-3, "{ratio}");
    let s = native(16000, &vec![0.0; 8000]);
    assert!(s.data.iter().all(|&v| v.abs() < 1e-4), "silence must give zeros");
    assert!(s.frames > 0);
}

#[test]
fn spectral_flux_marks_a_change_and_is_zero_when_steady() {
    let mut x = sine(16000, 500.0, 0.3, 0.5);
    x.extend(sine(16000, 2000.0, 0.3, 0.5));
    let f = native(16000, &x);
    let flux = column(&f, 5, 0, f.frames);
    let (kmax, vmax) = flux.iter().enumerate().fold((0, 0.0f32), |m, (k, &v)| if v > m.1 { (k, v) } else { m });
    // The window of frame k spans k*10 ms .. k*10 ms + 20 ms: frames 49 and
    // 50 are the first to see the 2 kHz tone.
    assert!((48..=50).contains(&kmax), "flux peaks at frame {kmax}");
    let steady = column(&f, 5, 10, 40);
    assert!(steady.iter().all(|&v| v < 1e-3 * vmax), "{steady:?}");
}

#[test]
fn a_burst_starts_in_the_frame_whose_window_reaches_it() {
    let mut x = vec![0.0f32; 8000];
    x.extend(sine(16000, 1000.0, 0.3, 0.5));
    let f = native(16000, &x);
    // Raw frame 48 ends at 0.50 s (silent), raw 49 reaches the tone; the
    // 3-frame average makes smoothed frame 48 the first non-zero one.
    let loud = column(&f, 0, 0, f.frames);
    assert_eq!(loud[47], 0.0);
    assert!(loud[48] > 0.0);
    // On the pose clock at 90 fps, pose frame t reads position t * 100 / 90:
    // t = 42 is at 46.67 (between two zero frames), t = 43 at 47.78 (0.78 of
    // the way to frame 48).
    let e = Extractor::new(16000, &Config::default()).unwrap();
    let p = e.extract_samples(&x, 90.0).unwrap();
    assert_eq!(p.row(42).unwrap()[0], 0.0);
    let want = 0.0 + (100.0f64 * 43.0 / 90.0 - 47.0) as f32 * (loud[48] - 0.0);
    assert!((p.row(43).unwrap()[0] - want).abs() < 1e-6 * loud[48]);
    // And the pose-clock matrix is exactly the resampled native one.
    assert_eq!(p.data, resample_frames(&f.data, f.frames, 100.0, 90.0).unwrap());
    assert_eq!(p.frames, dram_audio::frame_count(f.frames, 100.0, 90.0));
}

#[test]
fn dc_offset_changes_nothing_that_matters() {
    let x = vowel(16000, 120.0, &[(700.0, 80.0), (1220.0, 90.0), (2600.0, 120.0), (3500.0, 200.0)], 0.8);
    let y: Vec<f32> = x.iter().map(|v| v + 0.3).collect();
    let (a, b) = (native(16000, &x), native(16000, &y));
    assert_eq!(a.frames, b.frames);
    // Frames whose 60 ms window (or a smoothing neighbour's) reaches past
    // either end of the signal see the offset as a step from the silence
    // outside: only the frames inside are offset-free.
    let inner = a.data.chunks_exact(NUM_LLD).zip(b.data.chunks_exact(NUM_LLD)).enumerate();
    for (t, (ra, rb)) in inner.skip(3).take(a.frames - 7) {
        assert_eq!(ra[10] > 0.0, rb[10] > 0.0, "voicing differs at frame {t}");
        for d in 0..NUM_LLD {
            let tol = 1e-2 * (1.0 + ra[d].abs());
            assert!((ra[d] - rb[d]).abs() <= tol, "frame {t} LLD {d}: {} vs {}", ra[d], rb[d]);
        }
    }
}

#[test]
fn clipping_keeps_pitch_and_stays_finite() {
    let x: Vec<f32> = sine(16000, 200.0, 3.0, 0.8).iter().map(|v| v.clamp(-1.0, 1.0)).collect();
    let f = native(16000, &x);
    assert!(f.data.iter().all(|v| v.is_finite()));
    let st = median(&voiced(&f, 10));
    assert!((st - semitones(200.0)).abs() < 0.05, "{st}");
}

#[test]
fn nan_and_infinite_samples_are_silence() {
    let x = vowel(16000, 120.0, &[(700.0, 80.0), (1220.0, 90.0), (2600.0, 120.0)], 0.5);
    let mut bad = x.clone();
    let mut zeroed = x.clone();
    for i in (100..bad.len()).step_by(997) {
        bad[i] = if i % 2 == 0 { f32::NAN } else { f32::INFINITY };
        zeroed[i] = 0.0;
    }
    for rate in [16000u32, 44100] {
        let (a, b) = (native(rate, &bad), native(rate, &zeroed));
        assert!(a.data.iter().all(|v| v.is_finite()));
        assert_eq!(a.data, b.data, "rate {rate}");
    }
}

#[test]
fn short_and_empty_inputs_give_no_frames() {
    for n in [0usize, 1, 100, 319] {
        let f = native(16000, &vec![0.1; n]);
        assert_eq!(f.frames, 0, "{n} samples");
        assert!(f.data.is_empty());
    }
    let f = native(16000, &vec![0.1; 320]);
    assert_eq!(f.frames, 1);
}

#[test]
fn config_changes_what_it_says() {
    // A 60 Hz tone is below a raised f0 floor: unvoiced.
    let x = sine(16000, 60.0, 0.5, 0.5);
    let cfg = Config { f0_min_hz: 80.0, ..Config::default() };
    let f = Extractor::new(16000, &cfg).unwrap().extract_samples(&x, 100.0).unwrap();
    let v = column(&f, 10, 10, f.frames - 10);
    assert!(v.iter().all(|&s| s == 0.0), "{v:?}");
    let g = native(16000, &x);
    assert!((median(&voiced(&g, 10)) - semitones(60.0)).abs() < 0.05);
}
