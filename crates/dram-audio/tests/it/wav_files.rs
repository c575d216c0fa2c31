//! WAV files on disk: formats, channels, and every kind of bad file.

use std::path::PathBuf;

use dram_audio::{AudioError, SampleFormat, extract, parse_wav, read_wav};
use proptest::prelude::*;

struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> TempDir {
        let d = std::env::temp_dir().join(format!("dram-audio-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        TempDir(d)
    }
    fn file(&self, name: &str, bytes: &[u8]) -> PathBuf {
        let p = self.0.join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A WAVE file: `tag`, `channels`, `rate`, `bits`, optional extensible
/// sub-format, interleaved sample bytes, and an optional lie in the data
/// chunk's size.
fn wav(
    tag: u16,
    channels: u16,
    rate: u32,
    bits: u16,
    ext: Option<(u16, u16)>,
    data: &[u8],
    declared: Option<u32>,
) -> Vec<u8> {
    let align = channels * bits / 8;
    let mut fmt = Vec::new();
    fmt.extend_from_slice(&(if ext.is_some() { 0xFFFEu16 } else { tag }).to_le_bytes());
    fmt.extend_from_slice(&channels.to_le_bytes());
    fmt.extend_from_slice(&rate.to_le_bytes());
    fmt.extend_from_slice(&(rate * align as u32).to_le_bytes());
    fmt.extend_from_slice(&align.to_le_bytes());
    fmt.extend_from_slice(&bits.to_le_bytes());
    if let Some((sub, valid)) = ext {
        fmt.extend_from_slice(&22u16.to_le_bytes());
        fmt.extend_from_slice(&valid.to_le_bytes());
        fmt.extend_from_slice(&0u32.to_le_bytes());
        fmt.extend_from_slice(&sub.to_le_bytes());
        fmt.extend_from_slice(&[0, 0, 0, 0, 0x10, 0, 0x80, 0, 0, 0xAA, 0, 0x38, 0x9B, 0x71]);
    }
    let mut v = Vec::new();
    v.extend_from_slice(b"RIFF");
    v.extend_from_slice(&(4 + 8 + fmt.len() as u32 + 8 + data.len() as u32).to_le_bytes());
    v.extend_from_slice(b"WAVEfmt ");
    v.extend_from_slice(&(fmt.len() as u32).to_le_bytes());
    v.extend_from_slice(&fmt);
    v.extend_from_slice(b"data");
    v.extend_from_slice(&declared.unwrap_or(data.len() as u32).to_le_bytes());
    v.extend_from_slice(data);
    v
}

fn pcm16(x: &[f32]) -> Vec<u8> {
    x.iter().flat_map(|v| ((v.clamp(-1.0, 1.0) * 32767.0).round() as i16).to_le_bytes()).collect()
}

#[test]
fn every_encoding_gives_the_same_features() {
    let x = crate::common::vowel(16000, 130.0, &[(650.0, 80.0), (1100.0, 90.0), (2500.0, 120.0)], 0.4);
    let d = TempDir::new("enc");
    // Reference: the 16-bit file.
    let want =
        extract(&read_wav(d.file("ref.wav", &wav(1, 1, 16000, 16, None, &pcm16(&x), None)), 0).unwrap(), 90.0).unwrap();
    let q16: Vec<f32> = x.iter().map(|v| (v.clamp(-1.0, 1.0) * 32767.0).round() / 32768.0).collect();
    let cases: Vec<(&str, Vec<u8>, SampleFormat)> = vec![
        (
            "f32.wav",
            wav(3, 1, 16000, 32, None, &q16.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>(), None),
            SampleFormat::F32,
        ),
        (
            "f64x.wav",
            wav(
                0,
                1,
                16000,
                64,
                Some((3, 64)),
                &q16.iter().flat_map(|v| (*v as f64).to_le_bytes()).collect::<Vec<u8>>(),
                None,
            ),
            SampleFormat::F64,
        ),
        (
            "i24.wav",
            wav(
                1,
                1,
                16000,
                24,
                None,
                &q16.iter()
                    .flat_map(|v| ((*v as f64 * 8388608.0) as i32).to_le_bytes()[..3].to_vec())
                    .collect::<Vec<u8>>(),
                None,
            ),
            SampleFormat::I24,
        ),
        (
            "i32x.wav",
            wav(
                0,
                1,
                16000,
                32,
                Some((1, 24)),
                &q16.iter().flat_map(|v| ((*v as f64 * 2147483648.0) as i32).to_le_bytes()).collect::<Vec<u8>>(),
                None,
            ),
            SampleFormat::I32,
        ),
    ];
    for (name, bytes, fmt) in cases {
        let w = read_wav(d.file(name, &bytes), 0).unwrap();
        assert_eq!(w.format(), fmt, "{name}");
        let got = extract(&w, 90.0).unwrap();
        assert_eq!(got.frames, want.frames, "{name}");
        for (a, b) in got.data.iter().zip(&want.data) {
            assert!((a - b).abs() <= 1e-3 * (1.0 + b.abs()), "{name}: {a} vs {b}");
        }
    }
    // 8-bit: coarse, but the same voice.
    let u8data: Vec<u8> = x.iter().map(|v| ((v * 127.0).round() + 128.0) as u8).collect();
    let w = read_wav(d.file("u8.wav", &wav(1, 1, 16000, 8, None, &u8data, None)), 0).unwrap();
    let f = extract(&w, 100.0).unwrap();
    let st = crate::common::median(&crate::common::voiced(&f, 10));
    assert!((st - 12.0 * (130.0f32 / 27.5).log2()).abs() < 0.1, "{st}");
}

#[test]
fn the_chosen_channel_is_read() {
    let x = crate::common::sine(16000, 220.0, 0.5, 0.3);
    let noise = crate::common::white_noise(1, 0.3, x.len());
    let inter: Vec<f32> = noise.iter().zip(&x).flat_map(|(a, b)| [*a, *b, 0.0]).collect();
    let d = TempDir::new("chan");
    let p = d.file("three.wav", &wav(1, 3, 16000, 16, None, &pcm16(&inter), None));
    let w = read_wav(&p, 1).unwrap();
    assert_eq!((w.channels(), w.channel(), w.frames()), (3, 1, x.len()));
    let st = crate::common::median(&crate::common::voiced(&extract(&w, 100.0).unwrap(), 10));
    assert!((st - 36.0).abs() < 0.05);
    let silent = extract(&read_wav(&p, 2).unwrap(), 100.0).unwrap();
    assert!(silent.data.iter().all(|v| v.abs() < 1e-4));
    match read_wav(&p, 3) {
        Err(AudioError::File { path, source }) => {
            assert_eq!(path, p);
            assert!(matches!(*source, AudioError::ChannelOutOfRange { channel: 3, channels: 3 }));
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn bad_files_get_named_errors() {
    let d = TempDir::new("bad");
    let missing = d.0.join("nope.wav");
    match read_wav(&missing, 0) {
        Err(e @ AudioError::Io { .. }) => assert!(e.to_string().contains("nope.wav")),
        other => panic!("{other:?}"),
    }
    let empty = d.file("empty.wav", &[]);
    match read_wav(&empty, 0) {
        Err(e @ AudioError::File { .. }) => {
            let s = e.to_string();
            assert!(s.contains("empty.wav") && s.contains("empty file"), "{s}");
        }
        other => panic!("{other:?}"),
    }
    let text = d.file("text.wav", b"this is not audio at all, just text");
    assert!(matches!(read_wav(&text, 0), Err(AudioError::File { .. })));
    for (tag, bits) in [(6u16, 8u16), (7, 8), (2, 4), (0x55, 16), (1, 12), (3, 16)] {
        let b = wav(tag, 1, 8000, bits, None, &[0; 64], None);
        let e = parse_wav(&b, 0).unwrap_err();
        assert!(matches!(e, AudioError::UnsupportedEncoding { .. }), "tag {tag} bits {bits}: {e}");
    }
    // A header claiming far more data than the file has: read what is there.
    let x = crate::common::sine(16000, 220.0, 0.5, 0.2);
    let p = d.file("lies.wav", &wav(1, 1, 16000, 16, None, &pcm16(&x), Some(50_000_000)));
    let w = read_wav(&p, 0).unwrap();
    assert!(w.data_truncated());
    assert_eq!(w.frames(), x.len());
    assert_eq!(w.declared_data_bytes(), 50_000_000);
    assert!(extract(&w, 90.0).unwrap().frames > 0);
    // No samples: an error naming the file (no caller has use for an
    // empty recording; samples made in memory may still be empty).
    let e = read_wav(d.file("nodata.wav", &wav(1, 1, 16000, 16, None, &[], None)), 0).unwrap_err();
    assert!(
        matches!(&e, AudioError::File { source, .. } if matches!(**source, AudioError::EmptyData { bytes: 0, block_align: 2 })),
        "{e:?}"
    );
    assert!(e.to_string().contains("nodata.wav: \"data\" chunk is empty"), "{e}");
    let f = extract(&dram_audio::Wav::from_samples(16000, &[]), 90.0).unwrap();
    assert_eq!((f.frames, f.data.len()), (0, 0));
    // A rate the extractor does not take.
    let w = parse_wav(&wav(1, 1, 4000, 16, None, &[0; 8], None), 0).unwrap();
    assert!(matches!(extract(&w, 90.0), Err(AudioError::SampleRateOutOfRange { rate: 4000, .. })));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// Arbitrary bytes: an error or a Wav, never a panic; a Wav always
    /// extracts (or reports its rate) without panicking either.
    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        if let Ok(w) = parse_wav(&bytes, 0) {
            let _ = extract(&w, 90.0);
        }
    }

    /// A valid file with some bytes overwritten: the same.
    #[test]
    fn mutated_files_never_panic(edits in proptest::collection::vec((0usize..200, any::<u8>()), 1..6), cut in 0usize..200) {
        let x = crate::common::sine(8000, 300.0, 0.5, 0.02);
        let mut b = wav(1, 1, 8000, 16, None, &pcm16(&x), None);
        for (at, v) in edits {
            let n = b.len();
            b[at % n] = v;
        }
        b.truncate(b.len().saturating_sub(cut));
        for ch in 0..3 {
            if let Ok(w) = parse_wav(&b, ch) {
                prop_assert!(w.frames() * w.channels() as usize * w.format().bytes() <= b.len());
                if w.frames() < 20_000 {
                    let _ = extract(&w, 100.0);
                }
            }
        }
    }

    /// Any samples (extremes, NaN, infinities) at any accepted rate: finite
    /// features.
    #[test]
    fn any_samples_give_finite_features(
        raw in proptest::collection::vec(prop_oneof![
            4 => -1.0f32..1.0,
            1 => Just(f32::NAN),
            1 => Just(f32::INFINITY),
            1 => Just(-1.0e30f32),
            1 => Just(1.0f32),
        ], 0..3000),
        rate_i in 0usize..3,
    ) {
        let rate = [8000u32, 16000, 44100][rate_i];
        let f = dram_audio::Extractor::new(rate, &dram_audio::Config::default()).unwrap().extract_samples(&raw, 90.0).unwrap();
        prop_assert!(f.data.iter().all(|v| v.is_finite()));
    }
}
