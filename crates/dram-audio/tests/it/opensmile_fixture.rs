//! The cross-check with openSMILE, without openSMILE: the committed fixture
//! `tests/fixtures/speech16k.wav` (two espeak-ng voices, 7.9 s, 16 kHz) and
//! openSMILE's eGeMAPSv02 LLDs of it (`speech16k_opensmile.csv`), both made
//! by `scripts/compare_opensmile.py --write-fixture`. The correlations are
//! computed exactly as that script does (same pairing, same frame
//! selection) and must stay at or above the floors below: the figures
//! reached when the fixture was made, less a margin.

use dram_audio::{NUM_LLD, extract_native, read_wav};

const FIXTURES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures");

/// openSMILE's 60 ms pitch window starts at the frame start, ours is
/// centred with the 20 ms window: its row j describes our row j + 2.
const PITCH_LAG: i64 = 2;
const PITCH_WINDOW_LLDS: [usize; 4] = [10, 13, 14, 15];

/// (LLD name, floor). The figures reached when the fixture was made are in
/// the crate documentation's table; the margin is about 0.02 on figures
/// above 0.9 and 0.05 below. F1-F3 frequency only have to stay
/// non-negative: openSMILE's formants are far from the true ones of
/// synthetic vowels (see the crate documentation), so a low correlation
/// with them is expected, not a defect.
const FLOORS: [(&str, f64); 26] = [
    ("Loudness", 0.98),
    ("alphaRatio", 0.96),
    ("hammarbergIndex", 0.94),
    ("slope0-500", 0.75),
    ("slope500-1500", 0.91),
    ("spectralFlux", 0.98),
    ("mfcc1", 0.98),
    ("mfcc2", 0.98),
    ("mfcc3", 0.98),
    ("mfcc4", 0.98),
    ("F0semitoneFrom27.5Hz", 0.98),
    ("jitterLocal", 0.45),
    ("shimmerLocaldB", 0.50),
    ("HNRdBACF", 0.75),
    ("logRelF0-H1-H2", 0.45),
    ("logRelF0-H1-A3", 0.65),
    ("F1frequency", 0.05),
    ("F1bandwidth", 0.05),
    ("F1amplitudeLogRelF0", 0.30),
    ("F2frequency", 0.0),
    ("F2bandwidth", 0.20),
    ("F2amplitudeLogRelF0", 0.40),
    ("F3frequency", 0.0),
    ("F3bandwidth", 0.15),
    ("F3amplitudeLogRelF0", 0.40),
    ("voicing agreement", 0.92),
];

fn pearson(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    sxy / (sxx * syy).sqrt()
}

/// openSMILE's rows: (10 ms index, 25 values).
fn reference() -> Vec<(i64, Vec<f64>)> {
    let text = std::fs::read_to_string(format!("{FIXTURES}/speech16k_opensmile.csv")).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    assert_eq!(header.split(',').count(), 1 + NUM_LLD, "{header}");
    lines
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|s| s.parse().unwrap()).collect();
            ((v[0] * 100.0).round() as i64, v[1..].to_vec())
        })
        .collect()
}

/// Per-LLD correlations and the voicing agreement, in `FLOORS` order.
fn figures() -> Vec<(String, f64, usize)> {
    let wav = read_wav(format!("{FIXTURES}/speech16k.wav"), 0).unwrap();
    let ours = extract_native(&wav).unwrap();
    let reference = reference();
    let row = |k: i64| -> Option<&[f32]> { if k < 0 { None } else { ours.row(k as usize) } };
    let mut out = Vec::new();
    for (d, &(name, _)) in FLOORS.iter().enumerate().take(NUM_LLD) {
        let lag = if PITCH_WINDOW_LLDS.contains(&d) { PITCH_LAG } else { 0 };
        let (mut x, mut y) = (Vec::new(), Vec::new());
        for (k, r) in &reference {
            let Some(o) = row(k + lag) else { continue };
            let o: Vec<f64> = o.iter().map(|&v| v as f64).collect();
            let both_voiced = r[10] > 0.0 && o[10] > 0.0;
            let keep = match d {
                0..=9 => true,
                10 => both_voiced,
                11..=15 => r[d] != 0.0 && o[d] != 0.0,
                _ => both_voiced && r[d] != 0.0 && o[d] != 0.0 && r[d] > -200.0,
            };
            if keep {
                x.push(r[d]);
                y.push(o[d]);
            }
        }
        out.push((name.to_string(), pearson(&x, &y), x.len()));
    }
    let (mut agree, mut n) = (0usize, 0usize);
    for (k, r) in &reference {
        if let Some(o) = row(k + PITCH_LAG) {
            n += 1;
            agree += usize::from((r[10] > 0.0) == (o[10] > 0.0));
        }
    }
    out.push(("voicing agreement".to_string(), agree as f64 / n as f64, n));
    out
}

#[test]
fn correlations_with_opensmile_stay_at_their_floors() {
    let figs = figures();
    let mut failed = Vec::new();
    for ((name, r, n), &(fname, floor)) in figs.iter().zip(FLOORS.iter()) {
        assert_eq!(name, fname);
        eprintln!("{name:24} {r:7.3} ({n} frames, floor {floor})");
        if r.is_nan() || *r < floor {
            failed.push(format!("{name}: {r:.3} < {floor}"));
        }
    }
    assert!(failed.is_empty(), "below floor: {failed:?}");
    // The fixture is what the script made: 7.9 s, ~790 frames.
    assert!(figs[0].2 > 700, "{} frames paired", figs[0].2);
}
