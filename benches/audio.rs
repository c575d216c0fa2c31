//! Audio front-end benchmarks (dram-audio): the 25 eGeMAPS LLDs.
//!
//! Workloads, on the committed espeak-ng speech fixture (16 kHz mono,
//! 7.9 s, tiled to the length named):
//!
//! - `audio/offline/16k_60s_to_90fps`: one minute of 16 kHz speech to the
//!   `[T, 25]` matrix at 90 fps. Throughput in input samples: divide by
//!   16 000 for seconds of audio per second (the real-time factor).
//! - `audio/offline/44k1_10s_to_90fps`: the same through the resampler.
//! - `audio/stream/hop_16k`: one 10 ms push (160 samples) into a warmed-up
//!   [`StreamingExtractor`] and the pops it allows, averaged over a speech
//!   stream (voiced and unvoiced hops alike).
//! - `audio/wav/parse_decode_60s`: parsing a one-minute 16-bit WAV held in
//!   memory and decoding it to `f32`; `parse_decode_60s_f32`: the same for
//!   a 32-bit float WAV, whose samples the parser also checks for NaN and
//!   infinities.
//!
//! Run with `cargo bench -p dram-workspace --bench audio`.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use dram_audio::{Config, Extractor, NUM_LLD, StreamingExtractor, Wav, parse_wav};

fn fixture() -> Vec<f32> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/crates/dram-audio/tests/fixtures/speech16k.wav");
    match dram_audio::read_wav(path, 0) {
        Ok(w) => w.to_f32(),
        Err(e) => panic!("benchmark fixture {path}: {e}"),
    }
}

/// `seconds` of the fixture at 16 kHz, repeated.
fn speech(seconds: f64) -> Vec<f32> {
    let base = fixture();
    let n = (seconds * 16000.0) as usize;
    base.iter().cycle().take(n).copied().collect()
}

/// Linear interpolation to another rate (only to make benchmark input).
fn to_rate(x: &[f32], rate: u32) -> Vec<f32> {
    let n = (x.len() as f64 * rate as f64 / 16000.0) as usize;
    (0..n)
        .map(|i| {
            let p = i as f64 * 16000.0 / rate as f64;
            let k = p.floor() as usize;
            let w = (p - k as f64) as f32;
            let a = x[k.min(x.len() - 1)];
            let b = x[(k + 1).min(x.len() - 1)];
            a + w * (b - a)
        })
        .collect()
}

/// A 16 kHz mono WAV header for `data_len` bytes of `bits`-bit samples of
/// format `tag` (1 PCM, 3 IEEE float).
fn wav_header(tag: u16, bits: u16, data_len: u32) -> Vec<u8> {
    let align = bits / 8;
    let mut v = Vec::with_capacity(44 + data_len as usize);
    v.extend_from_slice(b"RIFF");
    v.extend_from_slice(&(36 + data_len).to_le_bytes());
    v.extend_from_slice(b"WAVEfmt ");
    v.extend_from_slice(&16u32.to_le_bytes());
    v.extend_from_slice(&tag.to_le_bytes());
    v.extend_from_slice(&1u16.to_le_bytes());
    v.extend_from_slice(&16000u32.to_le_bytes());
    v.extend_from_slice(&(16000 * align as u32).to_le_bytes());
    v.extend_from_slice(&align.to_le_bytes());
    v.extend_from_slice(&bits.to_le_bytes());
    v.extend_from_slice(b"data");
    v.extend_from_slice(&data_len.to_le_bytes());
    v
}

fn pcm16_wav(x: &[f32]) -> Vec<u8> {
    let mut v = wav_header(1, 16, 2 * x.len() as u32);
    for s in x {
        v.extend_from_slice(&((s.clamp(-1.0, 1.0) * 32767.0) as i16).to_le_bytes());
    }
    v
}

fn float32_wav(x: &[f32]) -> Vec<u8> {
    let mut v = wav_header(3, 32, 4 * x.len() as u32);
    for s in x {
        v.extend_from_slice(&s.to_le_bytes());
    }
    v
}

fn offline(c: &mut Criterion) {
    let cfg = Config::default();
    let mut g = c.benchmark_group("audio/offline");
    g.sample_size(10);
    let x = speech(60.0);
    let e = Extractor::new(16000, &cfg).unwrap();
    g.throughput(Throughput::Elements(x.len() as u64));
    g.bench_function("16k_60s_to_90fps", |b| b.iter(|| black_box(e.extract_samples(black_box(&x), 90.0).unwrap())));
    let y = to_rate(&speech(10.0), 44100);
    let e44 = Extractor::new(44100, &cfg).unwrap();
    g.throughput(Throughput::Elements(y.len() as u64));
    g.bench_function("44k1_10s_to_90fps", |b| b.iter(|| black_box(e44.extract_samples(black_box(&y), 90.0).unwrap())));
    g.finish();
}

fn streaming(c: &mut Criterion) {
    let x = speech(30.0);
    let mut s = StreamingExtractor::new(16000, &Config::default(), 90.0).unwrap();
    let mut out = [0.0f32; NUM_LLD];
    // Warm up past the first frames.
    for hop in x[..16000].chunks(160) {
        s.push(hop).unwrap();
        while s.pop_frame(&mut out) {}
    }
    let mut at = 16000;
    let mut g = c.benchmark_group("audio/stream");
    g.throughput(Throughput::Elements(160));
    g.bench_function("hop_16k", |b| {
        b.iter(|| {
            if at + 160 > x.len() {
                at = 0;
            }
            s.push(black_box(&x[at..at + 160])).unwrap();
            at += 160;
            while s.pop_frame(&mut out) {}
            black_box(&out);
        })
    });
    g.finish();
}

fn wav(c: &mut Criterion) {
    let x = speech(60.0);
    let mut g = c.benchmark_group("audio/wav");
    for (name, bytes) in [("parse_decode_60s", pcm16_wav(&x)), ("parse_decode_60s_f32", float32_wav(&x))] {
        g.throughput(Throughput::Bytes(bytes.len() as u64));
        g.bench_function(name, |b| {
            b.iter(|| {
                let w: Wav = parse_wav(black_box(&bytes), 0).unwrap();
                black_box(w.to_f32())
            })
        });
    }
    g.finish();
}

criterion_group!(benches, offline, streaming, wav);
criterion_main!(benches);
