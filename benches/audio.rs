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
//!   infinities; `parse_decode_60s_f64`: the same as 64-bit floats;
//!   `parse_decode_60s_48k_stereo` (16-bit) and `..._f32`: one minute of
//!   48 kHz stereo, its second channel decoded; `parse_mix_60s_48k_stereo`:
//!   the 16-bit one mixed to mono (as dram-data reads a voice) and decoded.
//!   Throughput in bytes of WAV file.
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

/// A WAV at `rate` Hz of `channels` channels of `bits`-bit samples of
/// format `tag` (1 PCM, 3 IEEE float), encoded by `put`: channel 0 is `x`,
/// the others `x` scaled by -0.5 (so that each channel differs).
fn wav_bytes(x: &[f32], rate: u32, channels: u16, tag: u16, bits: u16, put: impl Fn(f32, &mut Vec<u8>)) -> Vec<u8> {
    let align = channels * bits / 8;
    let data_len = (x.len() * align as usize) as u32;
    let mut v = Vec::with_capacity(44 + data_len as usize);
    v.extend_from_slice(b"RIFF");
    v.extend_from_slice(&(36 + data_len).to_le_bytes());
    v.extend_from_slice(b"WAVEfmt ");
    v.extend_from_slice(&16u32.to_le_bytes());
    v.extend_from_slice(&tag.to_le_bytes());
    v.extend_from_slice(&channels.to_le_bytes());
    v.extend_from_slice(&rate.to_le_bytes());
    v.extend_from_slice(&(rate * align as u32).to_le_bytes());
    v.extend_from_slice(&align.to_le_bytes());
    v.extend_from_slice(&bits.to_le_bytes());
    v.extend_from_slice(b"data");
    v.extend_from_slice(&data_len.to_le_bytes());
    for &s in x {
        put(s, &mut v);
        for _ in 1..channels {
            put(-0.5 * s, &mut v);
        }
    }
    v
}

fn pcm16_wav(x: &[f32], rate: u32, channels: u16) -> Vec<u8> {
    wav_bytes(x, rate, channels, 1, 16, |s, v| {
        v.extend_from_slice(&((s.clamp(-1.0, 1.0) * 32767.0) as i16).to_le_bytes())
    })
}

fn float32_wav(x: &[f32], rate: u32, channels: u16) -> Vec<u8> {
    wav_bytes(x, rate, channels, 3, 32, |s, v| v.extend_from_slice(&s.to_le_bytes()))
}

fn float64_wav(x: &[f32], rate: u32, channels: u16) -> Vec<u8> {
    wav_bytes(x, rate, channels, 3, 64, |s, v| v.extend_from_slice(&f64::from(s).to_le_bytes()))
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
    let x48 = to_rate(&x, 48000);
    let mut g = c.benchmark_group("audio/wav");
    for (name, bytes, channel) in [
        ("parse_decode_60s", pcm16_wav(&x, 16000, 1), 0),
        ("parse_decode_60s_f32", float32_wav(&x, 16000, 1), 0),
        ("parse_decode_60s_f64", float64_wav(&x, 16000, 1), 0),
        ("parse_decode_60s_48k_stereo", pcm16_wav(&x48, 48000, 2), 1),
        ("parse_decode_60s_48k_stereo_f32", float32_wav(&x48, 48000, 2), 1),
    ] {
        g.throughput(Throughput::Bytes(bytes.len() as u64));
        g.bench_function(name, |b| {
            b.iter(|| {
                let w: Wav = parse_wav(black_box(&bytes), channel).unwrap();
                black_box(w.to_f32())
            })
        });
    }
    let bytes = pcm16_wav(&x48, 48000, 2);
    g.throughput(Throughput::Bytes(bytes.len() as u64));
    g.bench_function("parse_mix_60s_48k_stereo", |b| {
        b.iter(|| black_box(parse_wav(black_box(&bytes), 0).unwrap().mix_to_mono().to_f32()))
    });
    g.finish();
}

criterion_group!(benches, offline, streaming, wav);
criterion_main!(benches);
