//! Audio tracks for the player: a WAV file (any format `dram_data::wav`
//! reads, mixed to mono), resampled down to at most `max_rate` with a
//! windowed-sinc low-pass, and encoded compactly for embedding: 8-bit
//! G.711 mu-law (half the size of 16-bit PCM, ample for speech) or 16-bit
//! PCM. The player decodes the samples back into a 16-bit WAV blob for an
//! `<audio>` element (so speed changes keep the pitch).

use std::path::Path;

use crate::error::RenderError;

/// How audio is stored in the player.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AudioEncoding {
    /// 8-bit G.711 mu-law.
    MuLaw,
    /// 16-bit little-endian PCM.
    Pcm16,
}

impl AudioEncoding {
    pub(crate) fn name(self) -> &'static str {
        match self {
            AudioEncoding::MuLaw => "mulaw",
            AudioEncoding::Pcm16 => "pcm16",
        }
    }
}

/// One encoded track.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct EncodedAudio {
    pub(crate) rate: u32,
    pub(crate) samples: usize,
    pub(crate) encoding: AudioEncoding,
    pub(crate) bytes: Vec<u8>,
    /// RMS of the samples as the player decodes them, in `[-1, 1]` units.
    pub(crate) rms: f64,
}

const BIAS: i32 = 0x84;
const CLIP: i32 = 32635;

/// G.711 mu-law encoding of a 16-bit sample.
pub(crate) fn mulaw_encode(sample: i16) -> u8 {
    let mut v = i32::from(sample);
    let sign = if v < 0 {
        v = -v;
        0x80
    } else {
        0
    };
    v = v.min(CLIP) + BIAS;
    // Exponent: position of the highest set bit among bits 7..=14.
    let mut exponent = 7;
    while exponent > 0 && v & (0x4000 >> (7 - exponent)) == 0 {
        exponent -= 1;
    }
    let mantissa = (v >> (exponent + 3)) & 0x0F;
    !((sign | (exponent << 4) | mantissa) as u8)
}

/// G.711 mu-law decoding (the player's JavaScript does the same).
pub(crate) fn mulaw_decode(code: u8) -> i16 {
    let u = !code;
    let exponent = i32::from((u >> 4) & 7);
    let mantissa = i32::from(u & 0x0F);
    let magnitude = (((mantissa << 3) + BIAS) << exponent) - BIAS;
    (if u & 0x80 != 0 { -magnitude } else { magnitude }) as i16
}

fn to_i16(v: f64) -> i16 {
    (v.clamp(-1.0, 1.0) * 32767.0).round() as i16
}

/// Resamples `x` from `from` Hz to `to` Hz (`to < from`) with a
/// Blackman-windowed sinc low-pass at 0.46 of the output rate.
pub(crate) fn downsample(x: &[f32], from: u32, to: u32) -> Vec<f32> {
    if to >= from || x.is_empty() {
        return x.to_vec();
    }
    let r = f64::from(to) / f64::from(from);
    let cutoff = 0.46 * r; // cycles per input sample
    let half = (6.0 / r).ceil() as i64; // taps either side, in input samples
    let n_out = ((x.len() as f64) * r).floor() as usize;
    let mut out = Vec::with_capacity(n_out);
    let pi = std::f64::consts::PI;
    for i in 0..n_out {
        let centre = i as f64 / r;
        let k0 = (centre.floor() as i64 - half).max(0);
        let k1 = (centre.floor() as i64 + half).min(x.len() as i64 - 1);
        let (mut acc, mut wsum) = (0.0, 0.0);
        for k in k0..=k1 {
            let d = centre - k as f64;
            let u = d / (half as f64 + 1.0); // in (-1, 1)
            let window = 0.42 + 0.5 * (pi * u).cos() + 0.08 * (2.0 * pi * u).cos();
            let arg = 2.0 * cutoff * d;
            let sinc = if arg.abs() < 1e-12 { 1.0 } else { (pi * arg).sin() / (pi * arg) };
            let h = window * sinc;
            acc += h * f64::from(x[k as usize]);
            wsum += h;
        }
        out.push(if wsum.abs() > 1e-12 { (acc / wsum) as f32 } else { 0.0 });
    }
    out
}

/// Reads, resamples and encodes one WAV file: its channel `channel`
/// (0-based), or with `None` the mean of its channels.
pub(crate) fn encode_file(
    path: &Path,
    channel: Option<u16>,
    max_rate: u32,
    encoding: AudioEncoding,
) -> Result<EncodedAudio, RenderError> {
    let wav = dram_data::wav::read_channel(path, channel).map_err(|e| RenderError::audio(path, e.to_string()))?;
    if wav.samples.is_empty() {
        return Err(RenderError::audio(path, "holds no samples"));
    }
    let rate = wav.sample_rate.min(max_rate);
    let samples = downsample(&wav.samples, wav.sample_rate, rate);
    let mut bytes = Vec::with_capacity(samples.len() * 2);
    let mut energy = 0.0;
    for &s in &samples {
        let v = to_i16(f64::from(s));
        let decoded = match encoding {
            AudioEncoding::MuLaw => {
                let c = mulaw_encode(v);
                bytes.push(c);
                mulaw_decode(c)
            }
            AudioEncoding::Pcm16 => {
                bytes.extend_from_slice(&v.to_le_bytes());
                v
            }
        };
        let d = f64::from(decoded) / 32768.0;
        energy += d * d;
    }
    let rms = (energy / samples.len() as f64).sqrt();
    Ok(EncodedAudio { rate, samples: samples.len(), encoding, bytes, rms })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mulaw_known_codes() {
        // G.711: silence is 0xFF, the extremes decode to +-32124.
        assert_eq!(mulaw_encode(0), 0xFF);
        assert_eq!(mulaw_decode(0xFF), 0);
        assert_eq!(mulaw_decode(0x80), 32124);
        assert_eq!(mulaw_decode(0x00), -32124);
        assert_eq!(mulaw_encode(i16::MAX), 0x80);
        assert_eq!(mulaw_encode(i16::MIN), 0x00);
    }

    #[test]
    fn mulaw_round_trip_is_close_and_monotonic() {
        let mut prev = i16::MIN;
        for v in (i16::MIN..=i16::MAX).step_by(7) {
            let d = mulaw_decode(mulaw_encode(v));
            let err = (i32::from(d) - i32::from(v.clamp(-32635, 32635))).abs();
            // The quantisation step is at most 1/16 of the magnitude (plus the smallest step).
            assert!(err as f64 <= 0.035 * f64::from(v).abs() + 8.0, "{v} -> {d}");
            assert!(d >= prev, "monotonic at {v}");
            prev = d;
        }
        // Every code decodes and re-encodes to itself (except the duplicate zero 0x7F).
        for c in 0..=255u8 {
            if c != 0x7F {
                assert_eq!(mulaw_encode(mulaw_decode(c)), c, "code {c:#x}");
            }
        }
    }

    #[test]
    fn downsampling_keeps_speech_band_and_removes_aliases() {
        let from = 48_000;
        let tone = |f: f64| -> Vec<f32> {
            (0..48_000).map(|i| (2.0 * std::f64::consts::PI * f * i as f64 / from as f64).sin() as f32 * 0.5).collect()
        };
        let rms = |x: &[f32]| (x.iter().map(|v| f64::from(*v).powi(2)).sum::<f64>() / x.len() as f64).sqrt();
        let low = downsample(&tone(1000.0), from, 16_000);
        assert_eq!(low.len(), 16_000);
        let r = rms(&low[1000..15_000]);
        assert!((r - 0.5 / 2f64.sqrt()).abs() < 0.01, "1 kHz passes: {r}");
        let high = downsample(&tone(11_000.0), from, 16_000);
        assert!(rms(&high[1000..15_000]) < 0.02, "11 kHz (above the new Nyquist) is removed");
        assert_eq!(downsample(&[0.25, 0.5], 8000, 16_000), vec![0.25, 0.5]);
    }

    #[test]
    fn encode_file_and_errors_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("voice.wav");
        let x: Vec<f32> = (0..44_100).map(|i| ((i as f32) * 0.05).sin() * 0.3).collect();
        dram_data::wav::write_mono_i16(&p, 44_100, &x).unwrap();
        let a = encode_file(&p, None, 16_000, AudioEncoding::MuLaw).unwrap();
        assert_eq!((a.rate, a.samples, a.bytes.len()), (16_000, 16_000, 16_000));
        assert!((a.rms - 0.3 / 2f64.sqrt()).abs() < 0.01, "{}", a.rms);
        let b = encode_file(&p, None, 48_000, AudioEncoding::Pcm16).unwrap();
        assert_eq!((b.rate, b.samples, b.bytes.len()), (44_100, 44_100, 88_200));
        let bad = dir.path().join("bad.wav");
        std::fs::write(&bad, b"RIFF....WAVEjunk").unwrap();
        let e = encode_file(&bad, None, 16_000, AudioEncoding::MuLaw).unwrap_err().to_string();
        assert!(e.starts_with("audio file '") && e.contains("bad.wav"), "{e}");
        let e = encode_file(&dir.path().join("none.wav"), None, 16_000, AudioEncoding::MuLaw).unwrap_err();
        assert!(e.to_string().contains("none.wav"));
    }

    #[test]
    fn one_channel_of_a_stereo_file() {
        // A voice on the right channel only: the left is silent, the mix is
        // at half the voice's level.
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("both.wav");
        let spec = hound::WavSpec {
            channels: 2,
            sample_rate: 16_000,
            bits_per_sample: 16,
            sample_format: hound::SampleFormat::Int,
        };
        let mut w = hound::WavWriter::create(&p, spec).unwrap();
        for i in 0..16_000 {
            w.write_sample(0i16).unwrap();
            w.write_sample((9830.0 * (i as f64 * 0.05).sin()) as i16).unwrap();
        }
        w.finalize().unwrap();
        let rms = |c| encode_file(&p, c, 16_000, AudioEncoding::Pcm16).unwrap().rms;
        assert_eq!(rms(Some(0)), 0.0);
        let (right, mix) = (rms(Some(1)), rms(None));
        assert!((right - 0.3 / 2f64.sqrt()).abs() < 0.01, "{right}");
        assert!((mix - right / 2.0).abs() < 0.01, "{mix} {right}");
        let e = encode_file(&p, Some(2), 16_000, AudioEncoding::Pcm16).unwrap_err().to_string();
        assert!(e.contains("both.wav") && e.contains("channel 2 asked for"), "{e}");
    }
}
