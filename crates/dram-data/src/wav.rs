//! WAV files: the header read by dram-audio's one RIFF/WAVE parser
//! ([`dram_audio::read_wav_info`], so that duration checks need not decode,
//! and a file import accepts is a file the feature extractor accepts, with
//! the same frames), a decoder to mono f32, and a 16-bit PCM writer
//! (through `hound`).
//!
//! Accepted: format tag 1 (PCM, 8/16/24/32 bits), 3 (IEEE float, 32/64 bits)
//! and 0xFFFE (extensible, with a PCM or float sub-format); any number of
//! channels, which [`decode_mono`] averages, for the energy features and
//! playback, and of which [`decode_channel`] picks one (as dram-audio's
//! reader does, or averages them as `dram import` does for the eGeMAPS
//! features). A NaN or infinite float sample in any channel is
//! refused, naming its sample frame and channel as dram-audio does. The
//! samples are dram-audio's, decoded by its one decoder (integer PCM in
//! `[-1, 1)`, 32-bit floats as stored, 64-bit floats clipped to +-1000), so
//! the energy features and the player hear what the eGeMAPS features are
//! computed from. The chunks may come in any order; a
//! `data` chunk that claims more bytes than the file holds is read to the
//! end of the file, a partial last frame is dropped, and a `data` chunk
//! without one whole frame is an error. The RIFF size field is not checked
//! (streaming writers often leave it wrong).

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use crate::error::{DataError, FileKind};

/// Integer PCM or IEEE float samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SampleFormat {
    /// Integer PCM.
    Int,
    /// IEEE float.
    Float,
}

/// What a WAV header says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WavInfo {
    /// Samples per second per channel.
    pub sample_rate: u32,
    /// Number of channels.
    pub channels: u16,
    /// Bits per sample.
    pub bits_per_sample: u16,
    /// Sample encoding.
    pub format: SampleFormat,
    /// Number of whole frames (samples per channel) present.
    pub frames: u64,
    /// Byte offset of the sample data.
    pub data_offset: u64,
    /// The `data` chunk claimed more bytes than the file holds (the frames
    /// present are read).
    pub data_truncated: bool,
}

impl WavInfo {
    /// Duration in seconds.
    pub fn duration(&self) -> f64 {
        self.frames as f64 / self.sample_rate as f64
    }

    fn from_audio(i: dram_audio::WavInfo) -> WavInfo {
        use dram_audio::SampleFormat as S;
        let format = match i.format {
            S::F32 | S::F64 => SampleFormat::Float,
            _ => SampleFormat::Int,
        };
        WavInfo {
            sample_rate: i.sample_rate,
            channels: i.channels,
            bits_per_sample: 8 * i.format.bytes() as u16,
            format,
            frames: i.frames,
            data_offset: i.data_offset,
            data_truncated: i.data_truncated,
        }
    }
}

/// A decoded WAV file: one channel, or all of them mixed down to one.
#[derive(Debug, Clone, PartialEq)]
pub struct Wav {
    /// Samples per second.
    pub sample_rate: u32,
    /// Channels in the file (averaged into `samples` unless one was picked).
    pub channels: u16,
    /// Mono samples in `[-1, 1]` (for integer formats).
    pub samples: Vec<f32>,
}

fn bad(msg: impl Into<String>) -> DataError {
    DataError::format(FileKind::Wav, None, msg)
}

/// Parses the header of WAV bytes.
pub fn parse_header_bytes(bytes: &[u8]) -> Result<WavInfo, DataError> {
    dram_audio::parse_wav_info(bytes).map(WavInfo::from_audio).map_err(|e| bad(e.to_string()))
}

/// Reads only the header of a WAV file.
pub fn read_info(path: &Path) -> Result<WavInfo, DataError> {
    match dram_audio::read_wav_info(path) {
        Ok(i) => Ok(WavInfo::from_audio(i)),
        Err(dram_audio::AudioError::Io { source, .. }) => Err(DataError::io(path, source)),
        // The file is named once, by `at`.
        Err(dram_audio::AudioError::File { source, .. }) => Err(bad(source.to_string()).at(path)),
        Err(e) => Err(bad(e.to_string()).at(path)),
    }
}

/// Decodes WAV bytes to mono f32: the mean of all channels.
pub fn decode_mono(bytes: &[u8]) -> Result<Wav, DataError> {
    decode_channel(bytes, None)
}

/// Decodes one channel of WAV bytes (0-based), or with `None` the mean of
/// all of them, to f32, by dram-audio's decoder ([`dram_audio::parse_wav`],
/// [`dram_audio::Wav::mix_to_mono`]): the samples are those the eGeMAPS
/// features are computed from. A channel the file does not have is an error.
pub fn decode_channel(bytes: &[u8], channel: Option<u16>) -> Result<Wav, DataError> {
    let w = dram_audio::parse_wav(bytes, channel.unwrap_or(0)).map_err(|e| bad(e.to_string()))?;
    Ok(samples_of(w, channel))
}

/// The samples of `w`'s channel `channel`, or with `None` the mean of its
/// channels.
fn samples_of(w: dram_audio::Wav, channel: Option<u16>) -> Wav {
    let (sample_rate, channels) = (w.sample_rate(), w.channels());
    let w = if channel.is_none() { w.mix_to_mono() } else { w };
    Wav { sample_rate, channels, samples: w.to_f32() }
}

/// Reads and decodes a WAV file to mono f32: the mean of all channels.
pub fn read_mono(path: &Path) -> Result<Wav, DataError> {
    read_channel(path, None)
}

/// Reads and decodes one channel of a WAV file (0-based), or with `None`
/// the mean of all of them ([`decode_channel`]).
pub fn read_channel(path: &Path, channel: Option<u16>) -> Result<Wav, DataError> {
    match dram_audio::read_wav(path, channel.unwrap_or(0)) {
        Ok(w) => Ok(samples_of(w, channel)),
        Err(dram_audio::AudioError::Io { source, .. }) => Err(DataError::io(path, source)),
        // The file is named once, by `at`.
        Err(dram_audio::AudioError::File { source, .. }) => Err(bad(source.to_string()).at(path)),
        Err(e) => Err(bad(e.to_string()).at(path)),
    }
}

fn to_i16(v: f32) -> i16 {
    (v.clamp(-1.0, 1.0) * 32767.0).round() as i16
}

/// A streaming 16-bit mono PCM writer (inside a staging directory: not
/// atomic by itself).
pub(crate) struct MonoWriter {
    inner: hound::WavWriter<BufWriter<File>>,
    path: std::path::PathBuf,
}

impl MonoWriter {
    pub(crate) fn create(path: &Path, sample_rate: u32) -> Result<Self, DataError> {
        let spec =
            hound::WavSpec { channels: 1, sample_rate, bits_per_sample: 16, sample_format: hound::SampleFormat::Int };
        let inner = hound::WavWriter::create(path, spec)
            .map_err(|e| DataError::io(path, std::io::Error::other(e.to_string())))?;
        Ok(MonoWriter { inner, path: path.to_path_buf() })
    }

    pub(crate) fn write(&mut self, samples: &[f32]) -> Result<(), DataError> {
        let mut w = self.inner.get_i16_writer(samples.len() as u32);
        for &s in samples {
            w.write_sample(to_i16(s));
        }
        w.flush().map_err(|e| DataError::io(&self.path, std::io::Error::other(e.to_string())))
    }

    pub(crate) fn finish(self) -> Result<(), DataError> {
        let path = self.path;
        self.inner.finalize().map_err(|e| DataError::io(&path, std::io::Error::other(e.to_string())))
    }
}

/// Writes mono samples (clamped to `[-1, 1]`) as 16-bit PCM, atomically.
pub fn write_mono_i16(path: &Path, sample_rate: u32, samples: &[f32]) -> Result<(), DataError> {
    if sample_rate == 0 {
        return Err(DataError::config("sample rate must be positive"));
    }
    let spec =
        hound::WavSpec { channels: 1, sample_rate, bits_per_sample: 16, sample_format: hound::SampleFormat::Int };
    crate::atomic::write_file(path, |w| {
        let mut ww = hound::WavWriter::new(w, spec).map_err(|e| std::io::Error::other(e.to_string()))?;
        for &s in samples {
            ww.write_sample(to_i16(s)).map_err(|e| std::io::Error::other(e.to_string()))?;
        }
        ww.finalize().map_err(|e| std::io::Error::other(e.to_string()))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pcm16(channels: u16, rate: u32, samples: &[i16]) -> Vec<u8> {
        let data_len = (samples.len() * 2) as u32;
        let mut v = b"RIFF".to_vec();
        v.extend_from_slice(&(36 + data_len).to_le_bytes());
        v.extend_from_slice(b"WAVEfmt ");
        v.extend_from_slice(&16u32.to_le_bytes());
        v.extend_from_slice(&1u16.to_le_bytes());
        v.extend_from_slice(&channels.to_le_bytes());
        v.extend_from_slice(&rate.to_le_bytes());
        v.extend_from_slice(&(rate * 2 * channels as u32).to_le_bytes());
        v.extend_from_slice(&(2 * channels).to_le_bytes());
        v.extend_from_slice(&16u16.to_le_bytes());
        v.extend_from_slice(b"LIST");
        v.extend_from_slice(&3u32.to_le_bytes());
        v.extend_from_slice(b"abc\0");
        v.extend_from_slice(b"data");
        v.extend_from_slice(&data_len.to_le_bytes());
        for s in samples {
            v.extend_from_slice(&s.to_le_bytes());
        }
        v
    }

    #[test]
    fn header_and_decode() {
        let b = pcm16(2, 16000, &[16384, 0, -32768, -32768, 100, 100]);
        let info = parse_header_bytes(&b).unwrap();
        assert_eq!(info.frames, 3);
        assert_eq!(info.channels, 2);
        assert!((info.duration() - 3.0 / 16000.0).abs() < 1e-12);
        let w = decode_mono(&b).unwrap();
        assert_eq!(w.samples, vec![0.25, -1.0, 100.0 / 32768.0]);
        assert_eq!(decode_channel(&b, None).unwrap(), w);
        let left = decode_channel(&b, Some(0)).unwrap();
        assert_eq!(left.samples, vec![0.5, -1.0, 100.0 / 32768.0]);
        assert_eq!(left.channels, 2);
        let right = decode_channel(&b, Some(1)).unwrap();
        assert_eq!(right.samples, vec![0.0, -1.0, 100.0 / 32768.0]);
        let e = decode_channel(&b, Some(2)).unwrap_err().to_string();
        assert!(e.contains("channel 2 asked for, the file has 2"), "{e}");
        let mono = pcm16(1, 16000, &[7, 8]);
        assert_eq!(decode_channel(&mono, Some(0)).unwrap(), decode_mono(&mono).unwrap());
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("stereo.wav");
        std::fs::write(&p, &b).unwrap();
        assert_eq!(read_channel(&p, Some(1)).unwrap(), right);
        let e = read_channel(&p, Some(5)).unwrap_err().to_string();
        assert!(e.contains("stereo.wav") && e.contains("channel 5 asked for"), "{e}");
    }

    #[test]
    fn hound_written_file_reads_back() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.wav");
        let s: Vec<f32> = (0..1000).map(|i| (i as f32 * 0.05).sin() * 0.5).collect();
        write_mono_i16(&p, 16000, &s).unwrap();
        let info = read_info(&p).unwrap();
        assert_eq!((info.sample_rate, info.frames), (16000, 1000));
        let w = read_mono(&p).unwrap();
        for (a, b) in s.iter().zip(&w.samples) {
            assert!((a - b).abs() < 1.0 / 32000.0);
        }
        // hound reads ours too.
        let r = hound::WavReader::open(&p).unwrap();
        assert_eq!(r.len(), 1000);
        let mut mw = MonoWriter::create(&d.path().join("b.wav"), 8000).unwrap();
        mw.write(&s[..10]).unwrap();
        mw.write(&s[10..20]).unwrap();
        mw.finish().unwrap();
        assert_eq!(read_info(&d.path().join("b.wav")).unwrap().frames, 20);
    }

    #[test]
    fn strict_errors() {
        let good = pcm16(1, 16000, &[1, 2, 3, 4]);
        let cut = &good[..good.len() - 3];
        // dram-audio's rules: a cut file or a data chunk claiming more than
        // the file holds is read to the end, a partial last frame dropped.
        let info = parse_header_bytes(cut).unwrap();
        assert!(info.frames == 2 && info.data_truncated, "{info:?}");
        let mut odd = good.clone();
        let n = odd.len();
        odd[n - 12] = 7; // data size 7: 3 whole frames and a byte
        odd.truncate(n - 1);
        assert_eq!(parse_header_bytes(&odd).unwrap().frames, 3);
        assert_eq!(decode_mono(&odd).unwrap().samples.len(), 3);
        assert!(parse_header_bytes(b"RIFX....WAVE").is_err());
        let mut bits = good.clone();
        bits[34] = 12;
        assert!(parse_header_bytes(&bits).unwrap_err().to_string().contains("unsupported"));
        let mut huge = good.clone();
        let data_size_at = huge.len() - 8 - 4;
        huge[data_size_at..data_size_at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        let info = parse_header_bytes(&huge).unwrap();
        assert!(info.frames == 4 && info.data_truncated, "{info:?}");
        assert_eq!(decode_mono(&huge).unwrap().samples.len(), 4);
        // No sample at all is an error, naming the file.
        let d0 = tempfile::tempdir().unwrap();
        let p0 = d0.path().join("silent.wav");
        std::fs::write(&p0, pcm16(1, 16000, &[])).unwrap();
        let e = read_info(&p0).unwrap_err().to_string();
        assert!(e.contains("silent.wav") && e.contains("\"data\" chunk is empty"), "{e}");
        assert_eq!(e.matches("silent.wav").count(), 1, "{e}");
        assert!(read_mono(&p0).unwrap_err().to_string().contains("is empty"));
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("x.wav");
        std::fs::write(&p, b"RIFF").unwrap();
        assert!(read_info(&p).unwrap_err().to_string().contains("x.wav"));
    }

    #[test]
    fn float_and_24_bit() {
        let mut v = pcm16(1, 8000, &[]);
        // Rewrite as float32 with two samples.
        v[20] = 3;
        v[34] = 32;
        v[32] = 4;
        let n = v.len();
        v[n - 4..].copy_from_slice(&8u32.to_le_bytes());
        v.extend_from_slice(&0.5f32.to_le_bytes());
        v.extend_from_slice(&(-0.25f32).to_le_bytes());
        assert_eq!(decode_mono(&v).unwrap().samples, vec![0.5, -0.25]);
        let mut nan = v.clone();
        let m = nan.len();
        nan[m - 4..].copy_from_slice(&f32::NAN.to_le_bytes());
        assert!(decode_mono(&nan).unwrap_err().to_string().contains("sample frame 1, channel 0: value NaN"));
        let mut w24 = pcm16(1, 8000, &[]);
        w24[34] = 24;
        w24[32] = 3;
        let n = w24.len();
        w24[n - 4..].copy_from_slice(&3u32.to_le_bytes());
        w24.extend_from_slice(&[0x00, 0x00, 0xC0]); // -0.5
        w24.push(0); // pad byte
        assert_eq!(decode_mono(&w24).unwrap().samples, vec![-0.5]);
    }
    /// Edge-case files: (name, bytes). A RIFF/WAVE header with the given
    /// chunks (id, declared size, body, pad byte for odd sizes).
    fn riff(chunks: &[(&[u8; 4], u32, Vec<u8>)]) -> Vec<u8> {
        let mut v = b"RIFF\0\0\0\0WAVE".to_vec();
        for (id, size, body) in chunks {
            v.extend_from_slice(&id[..]);
            v.extend_from_slice(&size.to_le_bytes());
            v.extend_from_slice(body);
        }
        v
    }

    fn fmt(tag: u16, channels: u16, rate: u32, bits: u16, align: u16) -> Vec<u8> {
        let mut f = tag.to_le_bytes().to_vec();
        f.extend_from_slice(&channels.to_le_bytes());
        f.extend_from_slice(&rate.to_le_bytes());
        f.extend_from_slice(&(rate * align as u32).to_le_bytes());
        f.extend_from_slice(&align.to_le_bytes());
        f.extend_from_slice(&bits.to_le_bytes());
        f
    }

    fn extensible(sub: u16, bits: u16, valid: u16, cb: u16, guid_ok: bool) -> Vec<u8> {
        let mut f = fmt(0xFFFE, 1, 16000, bits, bits / 8);
        f.extend_from_slice(&cb.to_le_bytes());
        f.extend_from_slice(&valid.to_le_bytes());
        f.extend_from_slice(&4u32.to_le_bytes());
        f.extend_from_slice(&sub.to_le_bytes());
        let mut tail = [0x00, 0x00, 0x00, 0x00, 0x10, 0x00, 0x80, 0x00, 0x00, 0xAA, 0x00, 0x38, 0x9B, 0x71];
        if !guid_ok {
            tail[13] = 0;
        }
        f.extend_from_slice(&tail);
        f
    }

    fn edge_cases() -> Vec<(&'static str, Vec<u8>)> {
        let f16 = || fmt(1, 1, 16000, 16, 2);
        let d = |n: usize| (0..n).map(|i| (i * 37) as u8).collect::<Vec<u8>>();
        let floats = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        let ext_short = extensible(1, 16, 16, 22, true)[..26].to_vec();
        vec![
            ("pcm16", riff(&[(b"fmt ", 16, f16()), (b"data", 8, d(8))])),
            ("u8", riff(&[(b"fmt ", 16, fmt(1, 1, 8000, 8, 1)), (b"data", 3, [d(3), vec![0]].concat())])),
            ("pcm24 stereo", riff(&[(b"fmt ", 16, fmt(1, 2, 44100, 24, 6)), (b"data", 12, d(12))])),
            ("pcm32", riff(&[(b"fmt ", 16, fmt(1, 1, 48000, 32, 4)), (b"data", 8, d(8))])),
            ("float32", riff(&[(b"fmt ", 16, fmt(3, 1, 16000, 32, 4)), (b"data", 8, floats(&[0.5, -0.25]))])),
            ("float64", riff(&[(b"fmt ", 16, fmt(3, 1, 16000, 64, 8)), (b"data", 8, 0.5f64.to_le_bytes().to_vec())])),
            ("odd LIST + pad", riff(&[(b"LIST", 3, vec![1, 2, 3, 0]), (b"fmt ", 16, f16()), (b"data", 4, d(4))])),
            ("fmt of 18 bytes", riff(&[(b"fmt ", 18, [f16(), vec![0, 0]].concat()), (b"data", 4, d(4))])),
            ("data before fmt", riff(&[(b"data", 4, d(4)), (b"fmt ", 16, f16())])),
            ("two fmt", riff(&[(b"fmt ", 16, f16()), (b"fmt ", 16, fmt(1, 2, 8000, 16, 4)), (b"data", 4, d(4))])),
            ("data past the end", riff(&[(b"fmt ", 16, f16()), (b"data", 1000, d(6))])),
            ("data 0xFFFFFFFF", riff(&[(b"fmt ", 16, f16()), (b"data", u32::MAX, d(6))])),
            ("partial last frame", riff(&[(b"fmt ", 16, f16()), (b"data", 5, [d(5), vec![0]].concat())])),
            ("empty data", riff(&[(b"fmt ", 16, f16()), (b"data", 0, vec![])])),
            ("data under one frame", riff(&[(b"fmt ", 16, fmt(1, 2, 16000, 16, 4)), (b"data", 3, d(4))])),
            ("empty data past the end", riff(&[(b"fmt ", 16, f16()), (b"data", u32::MAX, vec![])])),
            ("extensible", riff(&[(b"fmt ", 40, extensible(1, 16, 16, 22, true)), (b"data", 4, d(4))])),
            ("extensible float", riff(&[(b"fmt ", 40, extensible(3, 32, 32, 22, true)), (b"data", 4, d(4))])),
            ("extensible 24 in 32", riff(&[(b"fmt ", 40, extensible(1, 32, 24, 22, true)), (b"data", 4, d(4))])),
            ("extensible foreign GUID", riff(&[(b"fmt ", 40, extensible(1, 16, 16, 22, false)), (b"data", 4, d(4))])),
            ("extensible cbSize 0", riff(&[(b"fmt ", 40, extensible(1, 16, 16, 0, true)), (b"data", 4, d(4))])),
            ("extensible valid bits 0", riff(&[(b"fmt ", 40, extensible(1, 16, 0, 22, true)), (b"data", 4, d(4))])),
            ("extensible valid > bits", riff(&[(b"fmt ", 40, extensible(1, 16, 20, 22, true)), (b"data", 4, d(4))])),
            ("extensible of 26 bytes", riff(&[(b"fmt ", 26, ext_short), (b"data", 4, d(4))])),
            ("0 channels", riff(&[(b"fmt ", 16, fmt(1, 0, 16000, 16, 0)), (b"data", 4, d(4))])),
            ("0 Hz", riff(&[(b"fmt ", 16, fmt(1, 1, 0, 16, 2)), (b"data", 4, d(4))])),
            ("huge rate", riff(&[(b"fmt ", 16, fmt(1, 1, u32::MAX, 16, 2)), (b"data", 4, d(4))])),
            ("block align mismatch", riff(&[(b"fmt ", 16, fmt(1, 2, 16000, 16, 2)), (b"data", 4, d(4))])),
            ("12-bit", riff(&[(b"fmt ", 16, fmt(1, 1, 16000, 12, 2)), (b"data", 4, d(4))])),
            ("A-law", riff(&[(b"fmt ", 16, fmt(6, 1, 8000, 8, 1)), (b"data", 4, d(4))])),
            ("fmt of 14 bytes", riff(&[(b"fmt ", 14, f16()[..14].to_vec()), (b"data", 4, d(4))])),
            ("fmt past the end", riff(&[(b"fmt ", 40, f16())])),
            ("no data", riff(&[(b"fmt ", 16, f16())])),
            ("no fmt", riff(&[(b"data", 4, d(4))])),
            ("chunk past the end before fmt", riff(&[(b"LIST", 1 << 30, d(4)), (b"fmt ", 16, f16())])),
            ("chunk past the end after fmt", riff(&[(b"fmt ", 16, f16()), (b"LIST", 1 << 30, d(4))])),
            ("RF64", [b"RF64".to_vec(), riff(&[(b"fmt ", 16, f16())])[4..].to_vec()].concat()),
            ("not RIFF", b"this is not audio at all".to_vec()),
            ("11 bytes", b"RIFF\0\0\0\0WAV".to_vec()),
            ("empty file", vec![]),
        ]
    }

    /// A float WAV (32 or 64 bit) of `channels` channels and `frames` frames
    /// of small finite values, with `bad` at sample frame `frame` of channel
    /// `channel`.
    fn float_wav_with(bits: u16, channels: u16, frames: usize, frame: usize, channel: u16, bad: f64) -> Vec<u8> {
        let mut data = Vec::new();
        for f in 0..frames {
            for c in 0..channels {
                let v = if (f, c) == (frame, channel) { bad } else { 0.001 * (f as f64 + c as f64) };
                match bits {
                    32 => data.extend_from_slice(&(v as f32).to_le_bytes()),
                    _ => data.extend_from_slice(&v.to_le_bytes()),
                }
            }
        }
        let align = channels * bits / 8;
        riff(&[(b"fmt ", 16, fmt(3, channels, 16000, bits, align)), (b"data", data.len() as u32, data)])
    }

    /// A NaN or an infinity in any channel of a float WAV is refused by the
    /// decoder with dram-audio's message (frame and channel), whichever
    /// channel dram-audio selects, in memory and on disk (naming the file
    /// once); the decoder named a sample index only, not the channel.
    #[test]
    fn nonfinite_samples_are_refused_as_dram_audio_refuses_them() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.wav");
        let frames = 50;
        for bits in [32u16, 64] {
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                for frame in [0, 25, frames - 1] {
                    for (channels, channel) in [(1u16, 0u16), (2, 0), (2, 1)] {
                        let b = float_wav_with(bits, channels, frames, frame, channel, bad);
                        let ours = decode_mono(&b).unwrap_err().to_string();
                        let want = format!("sample frame {frame}, channel {channel}: value ");
                        assert!(ours.contains(&want), "{ours}");
                        let audio = dram_audio::parse_wav(&b, 0).unwrap_err().to_string();
                        assert!(ours.ends_with(&audio), "{ours} / {audio}");
                        for selected in 1..channels {
                            assert_eq!(dram_audio::parse_wav(&b, selected).unwrap_err().to_string(), audio);
                        }
                        std::fs::write(&p, &b).unwrap();
                        let e = read_mono(&p).unwrap_err().to_string();
                        assert!(e.contains("bad.wav") && e.ends_with(&audio), "{e} / {audio}");
                        assert_eq!(e.matches("bad.wav").count(), 1, "{e}");
                    }
                }
            }
        }
    }

    /// Finite doubles past `f32`'s range are read, clipped as dram-audio
    /// clips them (to +-1000); they were refused as out of range.
    #[test]
    fn finite_extreme_samples_read() {
        let b = float_wav_with(64, 2, 3, 1, 1, -1e300);
        let w = decode_mono(&b).unwrap();
        assert_eq!(w.samples.len(), 3);
        assert!(w.samples.iter().all(|v| v.is_finite()), "{:?}", w.samples);
        assert_eq!(w.samples[1], ((f64::from(0.001f32) - 1000.0) * 0.5) as f32);
        assert_eq!(decode_channel(&b, Some(1)).unwrap().samples[1], -1000.0);
        assert!(dram_audio::parse_wav(&b, 1).is_ok());
        let f = float_wav_with(32, 1, 3, 2, 0, f64::from(f32::MAX));
        assert_eq!(decode_mono(&f).unwrap().samples[2], f32::MAX);
    }

    /// dram-audio's reader (which the features come from) and this crate's
    /// header reader and decoder (import's duration check, the energy
    /// featurizer, the renderer) accept the same files, with the same
    /// frames, and refuse the others with the same message, in memory and
    /// on disk.
    #[test]
    fn agrees_with_dram_audio_on_edge_cases() {
        let dir = tempfile::tempdir().unwrap();
        let mut disagree = Vec::new();
        for (name, b) in edge_cases() {
            let audio = dram_audio::parse_wav(&b, 0);
            let ours = parse_header_bytes(&b);
            match (&audio, &ours) {
                (Ok(w), Ok(i)) => {
                    assert_eq!(w.frames() as u64, i.frames, "{name}");
                    assert_eq!((w.sample_rate(), w.channels()), (i.sample_rate, i.channels), "{name}");
                    assert_eq!(decode_mono(&b).unwrap().samples.len(), w.frames(), "{name}");
                }
                (Err(a), Err(o)) if o.to_string().contains(&a.to_string()) => {}
                (a, o) => disagree.push(format!(
                    "{name}: dram-audio {:?}, dram-data {:?}",
                    a.as_ref().err().map(|e| e.to_string()),
                    o.as_ref().err().map(|e| e.to_string())
                )),
            }
            let p = dir.path().join("edge.wav");
            std::fs::write(&p, &b).unwrap();
            let audio = dram_audio::read_wav(&p, 0);
            match (&audio, read_info(&p)) {
                (Ok(w), Ok(i)) => assert_eq!(w.frames() as u64, i.frames, "{name}"),
                (Err(a), Err(o)) => {
                    let (a, o) = (a.to_string(), o.to_string());
                    if !o.ends_with(a.rsplit(": ").next().unwrap()) || o.matches("edge.wav").count() != 1 {
                        disagree.push(format!("{name} on disk: {a} / {o}"));
                    }
                }
                _ => disagree.push(format!("{name} on disk: accepted by one reader only")),
            }
        }
        assert!(disagree.is_empty(), "{}", disagree.join("\n"));
    }
}
