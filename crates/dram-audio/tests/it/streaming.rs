//! The streaming extractor against the offline one, and its latency bound.

use crate::common::*;
use dram_audio::{Config, Extractor, NUM_LLD, StreamingExtractor};
use proptest::prelude::*;

/// A speech-like test signal: a vowel with a gliding pitch, a noise burst,
/// a pause and a second vowel.
fn speechlike(rate: u32, seed: u64) -> Vec<f32> {
    let mut x = vowel(rate, 110.0 + (seed % 50) as f64, &[(650.0, 80.0), (1100.0, 90.0), (2500.0, 120.0)], 0.25);
    x.extend(white_noise(seed, 0.05, (rate as f64 * 0.08) as usize));
    x.extend(vec![0.0; (rate as f64 * 0.05) as usize]);
    x.extend(vowel(rate, 190.0, &[(400.0, 60.0), (2000.0, 100.0), (2800.0, 150.0)], 0.2));
    x
}

fn offline(rate: u32, x: &[f32], fps: f64) -> Vec<f32> {
    Extractor::new(rate, &Config::default()).unwrap().extract_samples(x, fps).unwrap().data
}

fn streamed(rate: u32, x: &[f32], fps: f64, chunks: &[usize]) -> Vec<f32> {
    let max = chunks.iter().copied().max().unwrap_or(1).max(1);
    let mut s = StreamingExtractor::with_max_push(rate, &Config::default(), fps, max).unwrap();
    let mut out = Vec::new();
    let mut frame = [0.0f32; NUM_LLD];
    let mut at = 0;
    let mut i = 0;
    while at < x.len() {
        let n = chunks[i % chunks.len()].min(x.len() - at);
        i += 1;
        s.push(&x[at..at + n]).unwrap();
        at += n;
        while s.pop_frame(&mut frame) {
            out.extend_from_slice(&frame);
        }
    }
    s.finish();
    while s.pop_frame(&mut frame) {
        out.extend_from_slice(&frame);
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// Bit-identical to the offline extractor for any chunking (including
    /// empty chunks), input rate and output rate.
    #[test]
    fn streaming_equals_offline(
        seed in 0u64..1000,
        rate_i in 0usize..4,
        fps_i in 0usize..4,
        chunks in proptest::collection::vec(0usize..3000, 1..8),
    ) {
        let rate = [16000u32, 44100, 8000, 48000][rate_i];
        let fps = [90.0, 100.0, 30.0, 144.0][fps_i];
        let x = speechlike(rate, seed);
        let want = offline(rate, &x, fps);
        prop_assume!(chunks.iter().any(|&c| c > 0));
        let got = streamed(rate, &x, fps, &chunks);
        prop_assert_eq!(got.len(), want.len());
        prop_assert!(got == want, "streamed frames differ from offline ones");
    }
}

#[test]
fn process_callback_equals_push_and_pop() {
    let x = speechlike(22050, 5);
    let want = offline(22050, &x, 90.0);
    let mut s = StreamingExtractor::new(22050, &Config::default(), 90.0).unwrap();
    let mut got = Vec::new();
    for c in x.chunks(777) {
        s.process(c, |f| got.extend_from_slice(f)).unwrap();
    }
    s.finish_with(|f| got.extend_from_slice(f));
    assert_eq!(got, want);
    // After reset the same stream gives the same frames.
    s.reset();
    let mut again = Vec::new();
    s.process(&x, |f| again.extend_from_slice(f)).unwrap();
    s.finish_with(|f| again.extend_from_slice(f));
    assert_eq!(again, want);
}

/// Pushes one sample at a time and records, for every pose frame, the
/// number of samples pushed when it became available.
fn arrival(rate: u32, fps: f64, x: &[f32]) -> (Vec<usize>, f64) {
    let mut s = StreamingExtractor::with_max_push(rate, &Config::default(), fps, 1).unwrap();
    let mut when = Vec::new();
    let mut frame = [0.0f32; NUM_LLD];
    for i in 0..x.len() {
        s.push(&x[i..i + 1]).unwrap();
        while s.pop_frame(&mut frame) {
            when.push(i + 1);
        }
    }
    (when, s.latency_seconds())
}

#[test]
fn latency_is_bounded_as_documented_and_the_bound_is_tight() {
    for (rate, fps) in [(16000u32, 90.0), (44100, 90.0), (8000, 30.0), (16000, 100.0)] {
        let x = speechlike(rate, 1);
        let (when, lat) = arrival(rate, fps, &x);
        assert!(when.len() > 10, "{} frames", when.len());
        let mut worst = 0.0f64;
        for (t, &n) in when.iter().enumerate() {
            // Time of the last sample pushed when frame t appeared.
            let arrived = (n - 1) as f64 / rate as f64;
            let delay = arrived - t as f64 / fps;
            assert!(delay <= lat + 1e-9, "rate {rate} fps {fps}: frame {t} after {delay} s > {lat} s");
            worst = worst.max(delay);
        }
        // The bound is reached within one analysis hop.
        assert!(worst > lat - 0.0105, "rate {rate} fps {fps}: worst {worst} s, bound {lat} s");
    }
}

#[test]
fn frames_emitted_counts_and_finish_is_idempotent() {
    let x = speechlike(16000, 2);
    let mut s = StreamingExtractor::new(16000, &Config::default(), 90.0).unwrap();
    s.push(&x[..8000]).unwrap();
    let early = s.frames_emitted();
    assert_eq!(early as usize, s.available());
    s.push(&x[8000..]).unwrap();
    let n = s.finish();
    assert_eq!(n, s.finish());
    assert_eq!(n, offline(16000, &x, 90.0).len() / NUM_LLD);
}
