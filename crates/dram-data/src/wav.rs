//! WAV files: a strict RIFF/WAVE header reader of our own (so that duration
//! checks need not decode, and hostile sizes are caught before allocation),
//! a decoder to mono f32, and a 16-bit PCM writer (through `hound`).
//!
//! Accepted: format tag 1 (PCM, 8/16/24/32 bits), 3 (IEEE float, 32/64 bits)
//! and 0xFFFE (extensible, with a PCM or float sub-format); any number of
//! channels (decoding averages them). The `fmt ` chunk must come before
//! `data`; `data` must fit in the file and hold whole frames. The RIFF size
//! field is not checked (streaming writers often leave it wrong).

use std::fs::File;
use std::io::{BufWriter, Read, Seek, SeekFrom};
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
    /// Number of frames (samples per channel).
    pub frames: u64,
    /// Byte offset of the sample data.
    pub data_offset: u64,
}

impl WavInfo {
    /// Duration in seconds.
    pub fn duration(&self) -> f64 {
        self.frames as f64 / self.sample_rate as f64
    }

    fn block_align(&self) -> u64 {
        self.channels as u64 * (self.bits_per_sample as u64 / 8)
    }
}

/// A decoded WAV file, mixed down to one channel.
#[derive(Debug, Clone, PartialEq)]
pub struct Wav {
    /// Samples per second.
    pub sample_rate: u32,
    /// Channels in the file (averaged into `samples`).
    pub channels: u16,
    /// Mono samples in `[-1, 1]` (for integer formats).
    pub samples: Vec<f32>,
}

fn bad(msg: impl Into<String>) -> DataError {
    DataError::format(FileKind::Wav, None, msg)
}

fn read_exact_or<R: Read>(r: &mut R, buf: &mut [u8], what: &str) -> Result<(), DataError> {
    r.read_exact(buf).map_err(|_| bad(format!("truncated: {what}")))
}

/// Parses the header of a WAV stream of `len` bytes.
pub fn parse_header<R: Read + Seek>(r: &mut R, len: u64) -> Result<WavInfo, DataError> {
    let mut riff = [0u8; 12];
    read_exact_or(r, &mut riff, "RIFF header")?;
    if &riff[0..4] != b"RIFF" || &riff[8..12] != b"WAVE" {
        if &riff[0..4] == b"RF64" {
            return Err(bad("RF64 files are not supported"));
        }
        return Err(bad("not a RIFF/WAVE file"));
    }
    let mut pos: u64 = 12;
    let mut fmt: Option<(SampleFormat, u16, u32, u16, u16)> = None;
    loop {
        if pos + 8 > len {
            return Err(bad(if fmt.is_none() { "no 'fmt ' chunk".to_string() } else { "no 'data' chunk".to_string() }));
        }
        let mut h = [0u8; 8];
        read_exact_or(r, &mut h, "chunk header")?;
        pos += 8;
        let id = [h[0], h[1], h[2], h[3]];
        let size = u32::from_le_bytes([h[4], h[5], h[6], h[7]]) as u64;
        match &id {
            b"fmt " => {
                if fmt.is_some() {
                    return Err(bad("a second 'fmt ' chunk"));
                }
                if size < 16 || pos + size > len {
                    return Err(bad(format!("'fmt ' chunk of {size} bytes (needs 16 or more, inside the file)")));
                }
                let mut b = vec![0u8; size.min(40) as usize];
                read_exact_or(r, &mut b, "'fmt ' chunk")?;
                let tag = u16::from_le_bytes([b[0], b[1]]);
                let channels = u16::from_le_bytes([b[2], b[3]]);
                let rate = u32::from_le_bytes([b[4], b[5], b[6], b[7]]);
                let block_align = u16::from_le_bytes([b[12], b[13]]);
                let bits = u16::from_le_bytes([b[14], b[15]]);
                let tag = if tag == 0xFFFE {
                    if b.len() < 26 {
                        return Err(bad("extensible 'fmt ' chunk too short for its sub-format"));
                    }
                    u16::from_le_bytes([b[24], b[25]])
                } else {
                    tag
                };
                let format = match (tag, bits) {
                    (1, 8 | 16 | 24 | 32) => SampleFormat::Int,
                    (3, 32 | 64) => SampleFormat::Float,
                    _ => {
                        return Err(bad(format!(
                            "unsupported encoding: format tag {tag} with {bits} bits (expected PCM 8/16/24/32 or float 32/64)"
                        )));
                    }
                };
                if channels == 0 || rate == 0 {
                    return Err(bad(format!("{channels} channels at {rate} Hz")));
                }
                if block_align as u64 != channels as u64 * (bits as u64 / 8) {
                    return Err(bad(format!(
                        "block align {block_align} does not match {channels} channels of {bits} bits"
                    )));
                }
                fmt = Some((format, channels, rate, bits, block_align));
                let rest = size + (size & 1) - b.len() as u64;
                r.seek(SeekFrom::Current(rest as i64)).map_err(|_| bad("truncated 'fmt ' chunk"))?;
                pos += size + (size & 1);
            }
            b"data" => {
                let Some((format, channels, sample_rate, bits_per_sample, block_align)) = fmt else {
                    return Err(bad("'data' chunk before the 'fmt ' chunk"));
                };
                if pos + size > len {
                    return Err(bad(format!(
                        "'data' chunk declares {size} bytes but the file has {} after it (truncated?)",
                        len - pos
                    )));
                }
                if !size.is_multiple_of(block_align as u64) {
                    return Err(bad(format!(
                        "'data' chunk of {size} bytes is not a whole number of {block_align}-byte frames"
                    )));
                }
                return Ok(WavInfo {
                    sample_rate,
                    channels,
                    bits_per_sample,
                    format,
                    frames: size / block_align as u64,
                    data_offset: pos,
                });
            }
            _ => {
                let skip = size + (size & 1);
                if pos + skip > len {
                    return Err(bad(format!(
                        "chunk '{}' of {size} bytes runs past the end of the file",
                        String::from_utf8_lossy(&id)
                    )));
                }
                r.seek(SeekFrom::Current(skip as i64)).map_err(|_| bad("truncated chunk"))?;
                pos += skip;
            }
        }
    }
}

/// Parses the header of WAV bytes.
pub fn parse_header_bytes(bytes: &[u8]) -> Result<WavInfo, DataError> {
    parse_header(&mut std::io::Cursor::new(bytes), bytes.len() as u64)
}

/// Reads only the header of a WAV file.
pub fn read_info(path: &Path) -> Result<WavInfo, DataError> {
    let mut f = File::open(path).map_err(|e| DataError::io(path, e))?;
    let len = f.metadata().map_err(|e| DataError::io(path, e))?.len();
    parse_header(&mut f, len).map_err(|e| e.at(path))
}

/// Decodes WAV bytes to mono f32.
pub fn decode_mono(bytes: &[u8]) -> Result<Wav, DataError> {
    let info = parse_header_bytes(bytes)?;
    let start = info.data_offset as usize;
    let n = (info.frames * info.block_align()) as usize;
    let data = &bytes[start..start + n];
    let ch = info.channels as usize;
    let width = info.bits_per_sample as usize / 8;
    let decode = |s: &[u8]| -> f64 {
        match (info.format, width) {
            (SampleFormat::Int, 1) => (s[0] as f64 - 128.0) / 128.0,
            (SampleFormat::Int, 2) => i16::from_le_bytes([s[0], s[1]]) as f64 / 32768.0,
            (SampleFormat::Int, 3) => {
                let v = i32::from_le_bytes([0, s[0], s[1], s[2]]) >> 8;
                v as f64 / 8_388_608.0
            }
            (SampleFormat::Int, _) => i32::from_le_bytes([s[0], s[1], s[2], s[3]]) as f64 / 2_147_483_648.0,
            (SampleFormat::Float, 4) => f32::from_le_bytes([s[0], s[1], s[2], s[3]]) as f64,
            (SampleFormat::Float, _) => f64::from_le_bytes([s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7]]),
        }
    };
    let mut samples = Vec::with_capacity(info.frames as usize);
    for (i, frame) in data.chunks_exact(ch * width).enumerate() {
        let mut acc = 0.0;
        for c in 0..ch {
            acc += decode(&frame[c * width..(c + 1) * width]);
        }
        let v = (acc / ch as f64) as f32;
        if !v.is_finite() {
            return Err(bad(format!("sample {i} is not finite (or out of range)")));
        }
        samples.push(v);
    }
    Ok(Wav { sample_rate: info.sample_rate, channels: info.channels, samples })
}

/// Reads and decodes a WAV file to mono f32.
pub fn read_mono(path: &Path) -> Result<Wav, DataError> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    decode_mono(&bytes).map_err(|e| e.at(path))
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
        let e = parse_header_bytes(cut).unwrap_err().to_string();
        assert!(e.contains("truncated"), "{e}");
        let mut odd = good.clone();
        let n = odd.len();
        odd[n - 12] = 7; // data size 7: not whole frames
        odd.truncate(n - 1);
        assert!(parse_header_bytes(&odd).unwrap_err().to_string().contains("whole number"));
        assert!(parse_header_bytes(b"RIFX....WAVE").is_err());
        let mut bits = good.clone();
        bits[34] = 12;
        assert!(parse_header_bytes(&bits).unwrap_err().to_string().contains("unsupported"));
        let mut huge = good.clone();
        let data_size_at = huge.len() - 8 - 4;
        huge[data_size_at..data_size_at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(parse_header_bytes(&huge).unwrap_err().to_string().contains("declares"));
        assert!(decode_mono(&huge).is_err());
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
        assert!(decode_mono(&nan).unwrap_err().to_string().contains("sample 1"));
        let mut w24 = pcm16(1, 8000, &[]);
        w24[34] = 24;
        w24[32] = 3;
        let n = w24.len();
        w24[n - 4..].copy_from_slice(&3u32.to_le_bytes());
        w24.extend_from_slice(&[0x00, 0x00, 0xC0]); // -0.5
        w24.push(0); // pad byte
        assert_eq!(decode_mono(&w24).unwrap().samples, vec![-0.5]);
    }
}
