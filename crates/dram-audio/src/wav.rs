//! A strict RIFF/WAVE reader.
//!
//! Reads PCM (8-bit unsigned, 16/24/32-bit signed), IEEE float (32/64 bit),
//! both also wrapped as `WAVE_FORMAT_EXTENSIBLE`, with any number of
//! channels, of which one is chosen (in a recording of two people each may be
//! on their own channel), or all averaged with [`Wav::mix_to_mono`], as
//! `dram import` reads a person's voice and as dram-data's decoder reads it
//! for energy and playback. Samples
//! are kept in their encoded form
//! (the file's `data` bytes, nothing more) and decoded to `f32` in
//! `[-1, 1)` on demand, so reading never allocates more than the file's size
//! and never sizes anything from a header field.
//!
//! # How a header that lies is read
//!
//! - The RIFF size field is not trusted: chunks are scanned up to the real
//!   end of the bytes, and scanning stops once both `fmt ` and `data` are
//!   found, or when a chunk header does not fit.
//! - A `data` chunk that claims more bytes than the file holds (including the
//!   `0xFFFFFFFF` "unknown length" of streaming writers) is read up to the end
//!   of the file; [`Wav::data_truncated`] then says so and
//!   [`Wav::declared_data_bytes`] keeps the claim.
//! - A trailing partial sample frame (fewer bytes than `block_align`) is
//!   dropped; a `data` chunk without one whole frame is
//!   [`AudioError::EmptyData`] (no caller has use for an empty recording).
//! - [`read_wav_info`] reads a file's header alone by the same parser, so
//!   it accepts exactly the files [`read_wav`] accepts, with their frames.
//! - A `fmt ` chunk that does not fit is [`AudioError::Truncated`]; fields
//!   that contradict each other are [`AudioError::BadField`]; encodings
//!   outside the list above are [`AudioError::UnsupportedEncoding`].
//! - A float sample that is NaN or infinite, in any channel, is
//!   [`AudioError::NonFiniteSample`] naming its frame and channel (and the
//!   file, from [`read_wav`]): a recording holding one is corrupt, and
//!   dram-data's decoder refuses it too. Finite samples are read however
//!   large (64-bit ones past `f32`'s range clipped as the pipeline clips).

use std::path::Path;

use crate::error::AudioError;

/// The encoding of one sample in the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SampleFormat {
    /// 8-bit unsigned PCM (128 is zero).
    U8,
    /// 16-bit signed little-endian PCM.
    I16,
    /// 24-bit signed little-endian PCM (3-byte container).
    I24,
    /// 32-bit signed little-endian PCM.
    I32,
    /// 32-bit IEEE float.
    F32,
    /// 64-bit IEEE float.
    F64,
}

impl SampleFormat {
    /// Bytes per sample in the container.
    pub fn bytes(self) -> usize {
        match self {
            SampleFormat::U8 => 1,
            SampleFormat::I16 => 2,
            SampleFormat::I24 => 3,
            SampleFormat::I32 | SampleFormat::F32 => 4,
            SampleFormat::F64 => 8,
        }
    }
}

/// One channel of a WAVE file (or of samples made in memory).
#[derive(Debug, Clone)]
pub struct Wav {
    sample_rate: u32,
    channels: u16,
    channel: u16,
    format: SampleFormat,
    valid_bits: u16,
    /// The data chunk's whole sample frames, interleaved, as in the file.
    data: Vec<u8>,
    declared_data_bytes: u64,
    data_truncated: bool,
}

const PCM: u16 = 0x0001;
const IEEE_FLOAT: u16 = 0x0003;
const EXTENSIBLE: u16 = 0xFFFE;
/// Bytes 2..16 of the KSDATAFORMAT_SUBTYPE_* GUIDs for PCM and IEEE float.
const GUID_TAIL: [u8; 14] = [0x00, 0x00, 0x00, 0x00, 0x10, 0x00, 0x80, 0x00, 0x00, 0xAA, 0x00, 0x38, 0x9B, 0x71];

/// The largest f32 below 1 (1 - 2^-24): where 32-bit integer samples near
/// full scale end.
const BELOW_ONE: f32 = 1.0 - 1.0 / 16_777_216.0;

/// Where the samples are in a WAVE byte buffer, and how they are encoded.
#[derive(Debug, Clone)]
struct Header {
    sample_rate: u32,
    channels: u16,
    format: SampleFormat,
    valid_bits: u16,
    data_offset: usize,
    data_len: usize,
    declared_data_bytes: u64,
    data_truncated: bool,
}

fn u16_at(b: &[u8], at: usize) -> u16 {
    match b.get(at..at + 2) {
        Some(s) => u16::from_le_bytes([s[0], s[1]]),
        None => 0,
    }
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    match b.get(at..at + 4) {
        Some(s) => u32::from_le_bytes([s[0], s[1], s[2], s[3]]),
        None => 0,
    }
}

fn describe_start(bytes: &[u8]) -> String {
    if bytes.is_empty() {
        return "an empty file".to_string();
    }
    if bytes.len() < 12 {
        return format!("only {} bytes", bytes.len());
    }
    let show = |s: &[u8]| -> String {
        s.iter().map(|&c| if c.is_ascii_graphic() || c == b' ' { c as char } else { '.' }).collect()
    };
    format!("\"{}....{}\"", show(&bytes[0..4]), show(&bytes[8..12]))
}

/// Parses the `fmt ` chunk body.
fn parse_fmt(body: &[u8], offset: usize) -> Result<(u16, u32, SampleFormat, u16), AudioError> {
    if body.len() < 16 {
        return Err(AudioError::BadField {
            field: "fmt chunk size",
            value: body.len() as u64,
            expected: "at least 16".to_string(),
        });
    }
    let mut tag = u16_at(body, 0);
    let channels = u16_at(body, 2);
    let sample_rate = u32_at(body, 4);
    let block_align = u16_at(body, 12);
    let bits = u16_at(body, 14);
    let mut valid_bits = bits;
    if tag == EXTENSIBLE {
        if body.len() < 40 {
            return Err(AudioError::Truncated {
                what: "WAVE_FORMAT_EXTENSIBLE fmt chunk",
                offset,
                needed: 40,
                available: body.len(),
            });
        }
        let cb_size = u16_at(body, 16);
        if cb_size < 22 {
            return Err(AudioError::BadField {
                field: "fmt.cbSize",
                value: cb_size as u64,
                expected: "at least 22 for WAVE_FORMAT_EXTENSIBLE".to_string(),
            });
        }
        valid_bits = u16_at(body, 18);
        let sub = u16_at(body, 24);
        if body[26..40] != GUID_TAIL {
            return Err(AudioError::UnsupportedEncoding { format_tag: sub, bits_per_sample: bits });
        }
        tag = sub;
        if valid_bits == 0 || valid_bits > bits {
            return Err(AudioError::BadField {
                field: "fmt.wValidBitsPerSample",
                value: valid_bits as u64,
                expected: format!("1..={bits}"),
            });
        }
    }
    let format = match (tag, bits) {
        (PCM, 8) => SampleFormat::U8,
        (PCM, 16) => SampleFormat::I16,
        (PCM, 24) => SampleFormat::I24,
        (PCM, 32) => SampleFormat::I32,
        (IEEE_FLOAT, 32) => SampleFormat::F32,
        (IEEE_FLOAT, 64) => SampleFormat::F64,
        _ => {
            return Err(AudioError::UnsupportedEncoding { format_tag: tag, bits_per_sample: bits });
        }
    };
    if channels == 0 {
        return Err(AudioError::BadField { field: "fmt.channels", value: 0, expected: "at least 1".to_string() });
    }
    if sample_rate == 0 {
        return Err(AudioError::BadField {
            field: "fmt.sample_rate",
            value: 0,
            expected: "a positive rate in Hz".to_string(),
        });
    }
    let want_align = channels as u64 * format.bytes() as u64;
    if block_align as u64 != want_align {
        return Err(AudioError::BadField {
            field: "fmt.block_align",
            value: block_align as u64,
            expected: format!("{want_align} ({channels} channels x {} bytes)", format.bytes()),
        });
    }
    Ok((channels, sample_rate, format, valid_bits))
}

/// Finds the `fmt ` and `data` chunks of a WAVE byte buffer.
fn parse_header(bytes: &[u8]) -> Result<Header, AudioError> {
    scan(bytes.len(), &mut |at, buf| {
        buf.copy_from_slice(&bytes[at..at + buf.len()]);
        Ok(())
    })
}

/// Fills a buffer from a byte offset of a WAVE file.
type ReadAt<'a> = dyn FnMut(usize, &mut [u8]) -> Result<(), AudioError> + 'a;

/// Finds the `fmt ` and `data` chunks of WAVE bytes `0..len`, reading them
/// through `read_at(offset, buf)` (which fills `buf` from inside `0..len`),
/// so that a file's header can be read without its samples. The one parser
/// of every WAVE reader, in memory or on disk.
fn scan(len: usize, read_at: &mut ReadAt<'_>) -> Result<Header, AudioError> {
    let mut start = [0u8; 12];
    let head = &mut start[..len.min(12)];
    read_at(0, head)?;
    if head.len() < 12 || &head[0..4] != b"RIFF" || &head[8..12] != b"WAVE" {
        return Err(AudioError::NotWav { found: describe_start(head) });
    }
    let mut fmt: Option<(u16, u32, SampleFormat, u16)> = None;
    let mut data: Option<(usize, usize, u64, bool)> = None;
    let mut pos = 12usize;
    while pos.saturating_add(8) <= len && (fmt.is_none() || data.is_none()) {
        let mut chunk = [0u8; 8];
        read_at(pos, &mut chunk)?;
        let id = &chunk[0..4];
        let size = u32_at(&chunk, 4) as usize;
        let body = pos + 8;
        let available = len - body;
        if id == b"fmt " {
            if size > available {
                return Err(AudioError::Truncated { what: "fmt chunk", offset: pos, needed: size, available });
            }
            if fmt.is_none() {
                // parse_fmt reads at most the first 40 bytes.
                let mut buf = [0u8; 40];
                let buf = &mut buf[..size.min(40)];
                read_at(body, buf)?;
                fmt = Some(parse_fmt(buf, pos)?);
            }
        } else if id == b"data" && data.is_none() {
            if size > available {
                data = Some((body, available, size as u64, true));
            } else {
                data = Some((body, size, size as u64, false));
            }
        }
        if size > available {
            // A chunk that runs past the end hides everything after it: if
            // the format is not known yet, that chunk is the fault.
            if fmt.is_none() {
                return Err(AudioError::Truncated {
                    what: "chunk before any \"fmt \" chunk",
                    offset: pos,
                    needed: size,
                    available,
                });
            }
            break;
        }
        pos = body + size + (size & 1);
    }
    let (channels, sample_rate, format, valid_bits) = fmt.ok_or(AudioError::MissingChunk { chunk: "fmt " })?;
    let (data_offset, len, declared, truncated) = data.ok_or(AudioError::MissingChunk { chunk: "data" })?;
    let align = channels as usize * format.bytes();
    let data_len = len - len % align;
    if data_len == 0 {
        return Err(AudioError::EmptyData { bytes: len, block_align: align });
    }
    Ok(Header {
        sample_rate,
        channels,
        format,
        valid_bits,
        data_offset,
        data_len,
        declared_data_bytes: declared,
        data_truncated: truncated,
    })
}

/// Bytes of float samples tested at a time by [`check_finite`] (a multiple
/// of 8, so a block holds whole samples of either width): a block's test is
/// folded without a branch (so it vectorises), only a block that holds a
/// non-finite sample is searched, and [`parse_wav`] copies each block once
/// tested, while it is in cache.
const CHECK_BLOCK: usize = 16 * 1024;

/// All exponent bits of a 32-bit float set: an infinity or a NaN.
fn f32_nonfinite(b: [u8; 4]) -> bool {
    const EXP: u32 = 0x7F80_0000;
    u32::from_le_bytes(b) & EXP == EXP
}

/// All exponent bits of a 64-bit float set: an infinity or a NaN. The
/// exponent lies in the high 32 bits, which are tested alone (32-bit lanes
/// vectorise on every x86-64, 64-bit compares need SSE4.1).
fn f64_nonfinite(b: [u8; 8]) -> bool {
    const EXP: u32 = 0x7FF0_0000;
    u32::from_le_bytes([b[4], b[5], b[6], b[7]]) & EXP == EXP
}

/// The index of the first `N`-byte sample of `block` for which `hit` holds.
fn first_sample_where<const N: usize>(block: &[u8], hit: impl Fn([u8; N]) -> bool) -> Option<usize> {
    let (samples, _) = block.as_chunks::<N>();
    if samples.iter().fold(false, |any, &s| any | hit(s)) { samples.iter().position(|&s| hit(s)) } else { None }
}

/// Refuses float `data` (whole frames, interleaved) holding a NaN or an
/// infinity in any channel, naming the first one in file order (its frame
/// and channel); `keep` is given the data, in order and in blocks, up to the
/// error or the end. PCM cannot hold a non-finite sample and is given whole.
fn check_finite(h: &Header, data: &[u8], mut keep: impl FnMut(&[u8])) -> Result<(), AudioError> {
    let bytes = h.format.bytes();
    if !matches!(h.format, SampleFormat::F32 | SampleFormat::F64) {
        keep(data);
        return Ok(());
    }
    for (b, block) in data.chunks(CHECK_BLOCK).enumerate() {
        let found = match h.format {
            SampleFormat::F64 => first_sample_where::<8>(block, f64_nonfinite),
            _ => first_sample_where::<4>(block, f32_nonfinite),
        };
        let Some(k) = found else {
            keep(block);
            continue;
        };
        let s = &block[k * bytes..(k + 1) * bytes];
        let value = match h.format {
            SampleFormat::F64 => f64::from_le_bytes([s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7]]),
            _ => f64::from(f32::from_le_bytes([s[0], s[1], s[2], s[3]])),
        };
        let at = b * (CHECK_BLOCK / bytes) + k;
        let channels = h.channels as usize;
        return Err(AudioError::NonFiniteSample { frame: at / channels, channel: (at % channels) as u16, value });
    }
    Ok(())
}

fn check_channel(h: &Header, channel: u16) -> Result<(), AudioError> {
    if channel >= h.channels {
        return Err(AudioError::ChannelOutOfRange { channel, channels: h.channels });
    }
    Ok(())
}

/// Parses a WAVE file held in memory and selects `channel` (0-based).
///
/// Copies only the `data` chunk's whole frames (at most `bytes.len()`).
/// A NaN or infinite float sample in any channel is
/// [`AudioError::NonFiniteSample`].
pub fn parse_wav(bytes: &[u8], channel: u16) -> Result<Wav, AudioError> {
    let h = parse_header(bytes)?;
    check_channel(&h, channel)?;
    let mut data = Vec::with_capacity(h.data_len);
    check_finite(&h, &bytes[h.data_offset..h.data_offset + h.data_len], |block| data.extend_from_slice(block))?;
    Ok(Wav::from_header(&h, channel, data))
}

/// Reads the WAVE file at `path` and selects `channel` (0-based).
///
/// The file is read once into a buffer of its size, which is then cut down
/// in place to the samples; errors name the file. A NaN or infinite float
/// sample in any channel is [`AudioError::NonFiniteSample`].
pub fn read_wav(path: impl AsRef<Path>, channel: u16) -> Result<Wav, AudioError> {
    let path = path.as_ref();
    let mut bytes = std::fs::read(path).map_err(|source| AudioError::Io { path: path.to_path_buf(), source })?;
    let h = parse_header(&bytes).map_err(|e| e.in_file(path))?;
    check_channel(&h, channel).map_err(|e| e.in_file(path))?;
    check_finite(&h, &bytes[h.data_offset..h.data_offset + h.data_len], |_| ()).map_err(|e| e.in_file(path))?;
    bytes.truncate(h.data_offset + h.data_len);
    bytes.drain(..h.data_offset);
    Ok(Wav::from_header(&h, channel, bytes))
}

/// What a WAVE file's header says: [`read_wav_info`] reads it without the
/// samples, by the very rules of [`read_wav`] (a file one accepts the other
/// accepts, with the same frames).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WavInfo {
    /// Sample rate in Hz.
    pub sample_rate: u32,
    /// Channels in the file.
    pub channels: u16,
    /// Sample encoding.
    pub format: SampleFormat,
    /// Valid bits per sample (see [`Wav::valid_bits`]).
    pub valid_bits: u16,
    /// Whole sample frames present (what [`Wav::frames`] gives; at least 1).
    pub frames: u64,
    /// Byte offset of the first sample.
    pub data_offset: u64,
    /// Byte count the `data` chunk header declared.
    pub declared_data_bytes: u64,
    /// True when the `data` chunk claimed more bytes than the file holds.
    pub data_truncated: bool,
}

impl WavInfo {
    fn from_header(h: &Header) -> WavInfo {
        WavInfo {
            sample_rate: h.sample_rate,
            channels: h.channels,
            format: h.format,
            valid_bits: h.valid_bits,
            frames: (h.data_len / (h.channels as usize * h.format.bytes())) as u64,
            data_offset: h.data_offset as u64,
            declared_data_bytes: h.declared_data_bytes,
            data_truncated: h.data_truncated,
        }
    }

    /// Bytes per sample frame (all channels).
    pub fn block_align(&self) -> usize {
        self.channels as usize * self.format.bytes()
    }

    /// Duration in seconds.
    pub fn duration_seconds(&self) -> f64 {
        self.frames as f64 / self.sample_rate as f64
    }
}

/// The header of a WAVE file held in memory (the checks of [`parse_wav`]).
pub fn parse_wav_info(bytes: &[u8]) -> Result<WavInfo, AudioError> {
    Ok(WavInfo::from_header(&parse_header(bytes)?))
}

/// Reads only the header of the WAVE file at `path` (its chunk headers and
/// `fmt ` chunk, never the samples), with the checks of [`read_wav`];
/// errors name the file.
pub fn read_wav_info(path: impl AsRef<Path>) -> Result<WavInfo, AudioError> {
    use std::io::{Read, Seek, SeekFrom};
    let path = path.as_ref();
    let io = |source| AudioError::Io { path: path.to_path_buf(), source };
    let mut f = std::fs::File::open(path).map_err(io)?;
    let len = f.metadata().map_err(io)?.len();
    // Offsets past usize (a 32-bit target) are clipped to what it can address.
    let len = usize::try_from(len).unwrap_or(usize::MAX);
    let h = scan(len, &mut |at, buf| f.seek(SeekFrom::Start(at as u64)).and_then(|_| f.read_exact(buf)).map_err(io));
    match h {
        Ok(h) => Ok(WavInfo::from_header(&h)),
        Err(e @ AudioError::Io { .. }) => Err(e),
        Err(e) => Err(e.in_file(path)),
    }
}

impl Wav {
    fn from_header(h: &Header, channel: u16, data: Vec<u8>) -> Wav {
        Wav {
            sample_rate: h.sample_rate,
            channels: h.channels,
            channel,
            format: h.format,
            valid_bits: h.valid_bits,
            data,
            declared_data_bytes: h.declared_data_bytes,
            data_truncated: h.data_truncated,
        }
    }

    /// Mono 32-bit float samples made in memory (for synthetic signals and
    /// for audio that did not come from a file).
    pub fn from_samples(sample_rate: u32, samples: &[f32]) -> Wav {
        let mut data = Vec::with_capacity(samples.len() * 4);
        for s in samples {
            data.extend_from_slice(&s.to_le_bytes());
        }
        Wav {
            sample_rate,
            channels: 1,
            channel: 0,
            format: SampleFormat::F32,
            valid_bits: 32,
            declared_data_bytes: data.len() as u64,
            data,
            data_truncated: false,
        }
    }

    /// The mean of all channels, as mono 32-bit float samples (the selected
    /// channel no longer matters): a person's voice recorded on several
    /// channels is read whole, as dram-data's decoder and the player read it.
    /// A mono file is returned as it is (its samples decode bit for bit as
    /// before); otherwise the mix takes 4 bytes per sample frame.
    pub fn mix_to_mono(self) -> Wav {
        if self.channels == 1 {
            return self;
        }
        const BLOCK: usize = 4096;
        let frames = self.frames();
        let scale = 1.0 / f64::from(self.channels);
        let mut data = Vec::with_capacity(frames * 4);
        let (mut sum, mut one) = (vec![0.0f64; BLOCK], vec![0.0f32; BLOCK]);
        for start in (0..frames).step_by(BLOCK) {
            let n = BLOCK.min(frames - start);
            sum[..n].fill(0.0);
            for c in 0..self.channels {
                self.decode_channel_into(c, start, &mut one[..n]);
                for (s, &v) in sum[..n].iter_mut().zip(&one[..n]) {
                    *s += f64::from(v);
                }
            }
            for &s in &sum[..n] {
                data.extend_from_slice(&((s * scale) as f32).to_le_bytes());
            }
        }
        Wav {
            sample_rate: self.sample_rate,
            channels: 1,
            channel: 0,
            format: SampleFormat::F32,
            valid_bits: 32,
            data,
            declared_data_bytes: self.declared_data_bytes,
            data_truncated: self.data_truncated,
        }
    }

    /// Sample rate in Hz.
    pub fn sample_rate(&self) -> u32 {
        self.sample_rate
    }

    /// Channels in the file.
    pub fn channels(&self) -> u16 {
        self.channels
    }

    /// The selected channel (0-based).
    pub fn channel(&self) -> u16 {
        self.channel
    }

    /// Sample encoding.
    pub fn format(&self) -> SampleFormat {
        self.format
    }

    /// Valid bits per sample (less than the container for some
    /// `WAVE_FORMAT_EXTENSIBLE` files; informative only, since samples are
    /// left-justified and decode the same).
    pub fn valid_bits(&self) -> u16 {
        self.valid_bits
    }

    /// Number of sample frames (samples of the selected channel).
    pub fn frames(&self) -> usize {
        self.data.len() / (self.channels as usize * self.format.bytes())
    }

    /// Duration in seconds.
    pub fn duration_seconds(&self) -> f64 {
        self.frames() as f64 / self.sample_rate as f64
    }

    /// Byte count the `data` chunk header declared.
    pub fn declared_data_bytes(&self) -> u64 {
        self.declared_data_bytes
    }

    /// True when the `data` chunk claimed more bytes than the file holds (the
    /// samples present were read).
    pub fn data_truncated(&self) -> bool {
        self.data_truncated
    }

    /// Decodes samples `start..` of the selected channel into `out`, as `f32`
    /// in `[-1, 1)` for PCM (floats as stored; a non-finite one, which only
    /// [`Wav::from_samples`] can hold, as `0.0`).
    /// Returns how many were written (`min(out.len(), frames - start)`).
    pub fn decode_into(&self, start: usize, out: &mut [f32]) -> usize {
        self.decode_channel_into(self.channel, start, out)
    }

    /// [`Wav::decode_into`] of channel `channel` (below [`Wav::channels`]).
    fn decode_channel_into(&self, channel: u16, start: usize, out: &mut [f32]) -> usize {
        let frames = self.frames();
        if start >= frames {
            return 0;
        }
        let n = out.len().min(frames - start);
        let stride = self.channels as usize * self.format.bytes();
        let d = &self.data[start * stride..(start + n) * stride];
        let (channels, channel) = (self.channels as usize, channel as usize);
        let out = &mut out[..n];
        match self.format {
            SampleFormat::U8 => {
                decode_samples(d, channels, channel, out, |[b]: [u8; 1]| (b as f32 - 128.0) * (1.0 / 128.0))
            }
            SampleFormat::I16 => {
                decode_samples(d, channels, channel, out, |b| i16::from_le_bytes(b) as f32 * (1.0 / 32768.0))
            }
            SampleFormat::I24 => decode_samples(d, channels, channel, out, |[b0, b1, b2]: [u8; 3]| {
                (i32::from_le_bytes([0, b0, b1, b2]) >> 8) as f32 * (1.0 / 8_388_608.0)
            }),
            SampleFormat::I32 => decode_samples(d, channels, channel, out, |b| {
                // Within 64 of full scale the f32 rounds up to 1.0; the
                // samples stay in [-1, 1) as documented.
                ((i32::from_le_bytes(b) as f64 * (1.0 / 2_147_483_648.0)) as f32).min(BELOW_ONE)
            }),
            SampleFormat::F32 => decode_samples(d, channels, channel, out, |b| {
                let v = f32::from_le_bytes(b);
                if v.is_finite() { v } else { 0.0 }
            }),
            SampleFormat::F64 => decode_samples(d, channels, channel, out, |b| {
                // Clipped in f64 (as the pipeline clips every sample), so a
                // finite value past f32's range is not taken for a
                // non-finite one.
                let v = f64::from_le_bytes(b);
                let m = f64::from(crate::pipeline::MAX_SAMPLE);
                let clipped = v.clamp(-m, m) as f32;
                // `v * 0.0` is zero exactly when `v` is finite (an infinity
                // or a NaN gives NaN): `is_finite` compiles to a 64-bit
                // integer compare, which keeps the loop scalar on SSE2; this
                // is a vector multiply and compare of doubles.
                let finite = v * 0.0 == 0.0;
                if finite { clipped } else { 0.0 }
            }),
        }
        n
    }

    /// All samples of the selected channel as `f32` (allocates 4 bytes per
    /// sample).
    pub fn to_f32(&self) -> Vec<f32> {
        let mut v = vec![0.0; self.frames()];
        self.decode_into(0, &mut v);
        v
    }
}

/// Decodes channel `channel` of the interleaved `N`-byte samples `d` (whole
/// frames of `channels` samples) into `out` with `f`, one value a frame, up
/// to the shorter of the two. Mono and stereo data are read as arrays of
/// frames, a loop without bounds checks that vectorises; other data frame by
/// frame.
fn decode_samples<const N: usize>(
    d: &[u8],
    channels: usize,
    channel: usize,
    out: &mut [f32],
    f: impl Fn([u8; N]) -> f32,
) {
    let (samples, _) = d.as_chunks::<N>();
    match channels {
        1 => decode_frames::<N, 1>(samples, channel, out, f),
        2 => decode_frames::<N, 2>(samples, channel, out, f),
        _ => {
            let frames = samples.get(channel..).unwrap_or_default().iter().step_by(channels);
            for (o, &s) in out.iter_mut().zip(frames) {
                *o = f(s);
            }
        }
    }
}

/// [`decode_samples`] of `C`-channel frames (`channel` is below `C`).
fn decode_frames<const N: usize, const C: usize>(
    samples: &[[u8; N]],
    channel: usize,
    out: &mut [f32],
    f: impl Fn([u8; N]) -> f32,
) {
    let (frames, _) = samples.as_chunks::<C>();
    let c = channel.min(C - 1);
    for (o, frame) in out.iter_mut().zip(frames) {
        *o = f(frame[c]);
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A WAVE file in memory: `fmt_body` is the whole fmt chunk body.
    pub(crate) fn wav_bytes(fmt_body: &[u8], data: &[u8], declared: Option<u32>) -> Vec<u8> {
        let mut v = Vec::new();
        v.extend_from_slice(b"RIFF");
        v.extend_from_slice(&(4 + 8 + fmt_body.len() as u32 + 8 + data.len() as u32).to_le_bytes());
        v.extend_from_slice(b"WAVE");
        v.extend_from_slice(b"fmt ");
        v.extend_from_slice(&(fmt_body.len() as u32).to_le_bytes());
        v.extend_from_slice(fmt_body);
        v.extend_from_slice(b"data");
        v.extend_from_slice(&declared.unwrap_or(data.len() as u32).to_le_bytes());
        v.extend_from_slice(data);
        v
    }

    pub(crate) fn fmt_body(tag: u16, channels: u16, rate: u32, bits: u16) -> Vec<u8> {
        let align = channels * bits / 8;
        let mut f = Vec::new();
        f.extend_from_slice(&tag.to_le_bytes());
        f.extend_from_slice(&channels.to_le_bytes());
        f.extend_from_slice(&rate.to_le_bytes());
        f.extend_from_slice(&(rate * align as u32).to_le_bytes());
        f.extend_from_slice(&align.to_le_bytes());
        f.extend_from_slice(&bits.to_le_bytes());
        f
    }

    fn extensible_body(sub: u16, channels: u16, rate: u32, bits: u16, valid: u16) -> Vec<u8> {
        let mut f = fmt_body(EXTENSIBLE, channels, rate, bits);
        f.extend_from_slice(&22u16.to_le_bytes());
        f.extend_from_slice(&valid.to_le_bytes());
        f.extend_from_slice(&0u32.to_le_bytes());
        f.extend_from_slice(&sub.to_le_bytes());
        f.extend_from_slice(&GUID_TAIL);
        f
    }

    #[test]
    fn decodes_every_pcm_width_to_the_same_values() {
        let want = [0.0f32, 0.5, -0.5, -1.0];
        let cases: Vec<(u16, u16, Vec<u8>)> = vec![
            (PCM, 8, vec![128, 192, 64, 0]),
            (PCM, 16, [0i16, 16384, -16384, -32768].iter().flat_map(|v| v.to_le_bytes()).collect()),
            (
                PCM,
                24,
                [0i32, 4_194_304, -4_194_304, -8_388_608].iter().flat_map(|v| v.to_le_bytes()[..3].to_vec()).collect(),
            ),
            (PCM, 32, [0i32, 1 << 30, -(1 << 30), i32::MIN].iter().flat_map(|v| v.to_le_bytes()).collect()),
            (IEEE_FLOAT, 32, want.iter().flat_map(|v| v.to_le_bytes()).collect()),
            (IEEE_FLOAT, 64, want.iter().flat_map(|v| (*v as f64).to_le_bytes()).collect()),
        ];
        for (tag, bits, data) in cases {
            let b = wav_bytes(&fmt_body(tag, 1, 16000, bits), &data, None);
            let w = parse_wav(&b, 0).unwrap();
            assert_eq!(w.to_f32(), want, "tag {tag} bits {bits}");
            assert_eq!(w.frames(), 4);
            assert!(!w.data_truncated());
        }
    }

    /// 32-bit samples within 64 of full scale rounded to exactly 1.0 in
    /// f32; they stay below 1, and the largest of each width is below 1.
    #[test]
    fn integer_samples_at_full_scale_stay_below_one() {
        let data: Vec<u8> = [i32::MAX, i32::MAX - 63, i32::MAX - 200].iter().flat_map(|v| v.to_le_bytes()).collect();
        let w = parse_wav(&wav_bytes(&fmt_body(PCM, 1, 16000, 32), &data, None), 0).unwrap();
        let v = w.to_f32();
        assert!(v.iter().all(|&x| x < 1.0), "{v:?}");
        assert_eq!(v[0], BELOW_ONE);
        assert_eq!(v[2], ((i32::MAX - 200) as f64 / 2_147_483_648.0) as f32, "below the clamp, as before");
        let top16 = parse_wav(&wav_bytes(&fmt_body(PCM, 1, 16000, 16), &i16::MAX.to_le_bytes(), None), 0).unwrap();
        assert!(top16.to_f32()[0] < 1.0);
    }

    #[test]
    fn extensible_pcm_and_float_and_channel_selection() {
        // Two channels, 24-bit in a 32-bit container, left-justified.
        let data: Vec<u8> = [1i32 << 30, -(1 << 30), 0, 1 << 29].iter().flat_map(|v| v.to_le_bytes()).collect();
        let b = wav_bytes(&extensible_body(PCM, 2, 48000, 32, 24), &data, None);
        let w = parse_wav(&b, 1).unwrap();
        assert_eq!(w.to_f32(), vec![-0.5, 0.25]);
        assert_eq!(w.valid_bits(), 24);
        assert_eq!(w.sample_rate(), 48000);
        let f: Vec<u8> = [0.25f32, 0.75].iter().flat_map(|v| v.to_le_bytes()).collect();
        let b = wav_bytes(&extensible_body(IEEE_FLOAT, 1, 8000, 32, 32), &f, None);
        assert_eq!(parse_wav(&b, 0).unwrap().to_f32(), vec![0.25, 0.75]);
        assert!(matches!(parse_wav(&b, 1), Err(AudioError::ChannelOutOfRange { channel: 1, channels: 1 })));
    }

    #[test]
    fn lying_data_size_reads_what_is_there() {
        let data: Vec<u8> = [1000i16, 2000, 3000].iter().flat_map(|v| v.to_le_bytes()).collect();
        for declared in [1_000_000u32, u32::MAX] {
            let b = wav_bytes(&fmt_body(PCM, 1, 16000, 16), &data, Some(declared));
            let w = parse_wav(&b, 0).unwrap();
            assert_eq!(w.frames(), 3);
            assert!(w.data_truncated());
            assert_eq!(w.declared_data_bytes(), declared as u64);
        }
        // A partial trailing frame is dropped.
        let mut b = wav_bytes(&fmt_body(PCM, 1, 16000, 16), &data, None);
        b.push(7);
        let n = b.len();
        b[n - 11..n - 7].copy_from_slice(&7u32.to_le_bytes());
        let w = parse_wav(&b, 0).unwrap();
        assert_eq!(w.frames(), 3);
    }

    #[test]
    fn named_errors_for_bad_headers() {
        assert!(matches!(parse_wav(&[], 0), Err(AudioError::NotWav { .. })));
        assert!(matches!(parse_wav(b"RIFX\0\0\0\0WAVE", 0), Err(AudioError::NotWav { .. })));
        let alaw = wav_bytes(&fmt_body(6, 1, 8000, 8), &[1, 2], None);
        assert!(matches!(parse_wav(&alaw, 0), Err(AudioError::UnsupportedEncoding { format_tag: 6, .. })));
        let pcm12 = wav_bytes(&fmt_body(PCM, 1, 8000, 12), &[1, 2], None);
        assert!(matches!(parse_wav(&pcm12, 0), Err(AudioError::UnsupportedEncoding { .. })));
        let mut bad_align = fmt_body(PCM, 2, 8000, 16);
        bad_align[12] = 3;
        let b = wav_bytes(&bad_align, &[0; 12], None);
        assert!(matches!(parse_wav(&b, 0), Err(AudioError::BadField { field: "fmt.block_align", .. })));
        let zero_ch = wav_bytes(&fmt_body(PCM, 0, 8000, 16), &[], None);
        assert!(parse_wav(&zero_ch, 0).is_err());
        // Header only, fmt chunk cut short.
        let b = wav_bytes(&fmt_body(PCM, 1, 8000, 16), &[], None);
        assert!(matches!(parse_wav(&b[..30], 0), Err(AudioError::Truncated { .. })));
        // No data chunk.
        assert!(matches!(parse_wav(&b[..36], 0), Err(AudioError::MissingChunk { chunk: "data" })));
    }

    /// A float WAV (32 or 64 bit) of `channels` channels and `frames`
    /// frames of small finite values, with `bad` at sample frame `frame` of
    /// channel `channel`.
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
        wav_bytes(&fmt_body(IEEE_FLOAT, channels, 16000, bits), &data, None)
    }

    /// A NaN or an infinity in a float WAV is corrupt data: it is refused
    /// (it was read as silence), naming the sample frame and the channel, in
    /// memory and on disk (naming the file too), whichever channel is
    /// selected, at the first, a middle and the last frame (the middle one
    /// in the second check block), for 32- and 64-bit floats.
    #[test]
    fn nonfinite_float_samples_are_refused_naming_frame_and_channel() {
        let dir = std::env::temp_dir().join(format!("dram-audio-nonfinite-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let frames = 700;
        let mut checked = 0;
        for bits in [32u16, 64] {
            for bad in [f64::NAN, -f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                for frame in [0, 300, frames - 1] {
                    for (channels, channel) in [(1u16, 0u16), (2, 0), (2, 1)] {
                        let b = float_wav_with(bits, channels, frames, frame, channel, bad);
                        let shown = if bad.is_nan() { "NaN".to_string() } else { bad.to_string() };
                        let want = format!("sample frame {frame}, channel {channel}: value {shown} is not finite");
                        for selected in 0..channels {
                            let e = parse_wav(&b, selected).unwrap_err();
                            assert!(
                                matches!(e, AudioError::NonFiniteSample { frame: f, channel: c, .. } if f == frame && c == channel),
                                "{bits} bit, {e:?}"
                            );
                            assert_eq!(e.to_string(), want);
                        }
                        let p = dir.join(format!("bad{bits}.wav"));
                        std::fs::write(&p, &b).unwrap();
                        let e = read_wav(&p, 0).unwrap_err().to_string();
                        assert_eq!(e, format!("{}: {want}", p.display()));
                        // The header alone is still read (it has nothing wrong).
                        assert_eq!(read_wav_info(&p).unwrap().frames, frames as u64);
                        checked += 1;
                    }
                }
            }
        }
        assert_eq!(checked, 2 * 4 * 3 * 3);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Finite floats at the extremes still read: the largest and smallest
    /// (subnormal) of each width, negative zero; doubles past `f32`'s range
    /// clipped as the pipeline clips.
    #[test]
    fn finite_extreme_float_samples_still_read() {
        let f = [f32::MAX, f32::MIN, f32::MIN_POSITIVE, -f32::from_bits(1), -0.0, 0.5];
        let data: Vec<u8> = f.iter().flat_map(|v| v.to_le_bytes()).collect();
        let w = parse_wav(&wav_bytes(&fmt_body(IEEE_FLOAT, 1, 16000, 32), &data, None), 0).unwrap();
        assert_eq!(w.to_f32().iter().map(|v| v.to_bits()).collect::<Vec<_>>(), f.map(f32::to_bits));
        let d = [f64::MAX, f64::MIN, 1e300, -5e38, f64::MIN_POSITIVE, -f64::from_bits(1), 0.25];
        let data: Vec<u8> = d.iter().flat_map(|v| v.to_le_bytes()).collect();
        let w = parse_wav(&wav_bytes(&fmt_body(IEEE_FLOAT, 1, 16000, 64), &data, None), 0).unwrap();
        assert_eq!(w.to_f32(), vec![1000.0, -1000.0, 1000.0, -1000.0, 0.0, -0.0, 0.25]);
        // Two channels: the selected one is read.
        let w = parse_wav(&wav_bytes(&fmt_body(IEEE_FLOAT, 2, 16000, 64), &data[..48], None), 1).unwrap();
        assert_eq!(w.to_f32(), vec![-1000.0, -1000.0, -0.0]);
    }

    #[test]
    fn skips_unknown_and_odd_sized_chunks() {
        let mut v = Vec::new();
        v.extend_from_slice(b"RIFF\0\0\0\0WAVE");
        v.extend_from_slice(b"LIST");
        v.extend_from_slice(&3u32.to_le_bytes());
        v.extend_from_slice(&[1, 2, 3, 0]); // odd size + pad byte
        let f = fmt_body(PCM, 1, 22050, 16);
        v.extend_from_slice(b"fmt ");
        v.extend_from_slice(&(f.len() as u32).to_le_bytes());
        v.extend_from_slice(&f);
        v.extend_from_slice(b"data");
        v.extend_from_slice(&2u32.to_le_bytes());
        v.extend_from_slice(&16384i16.to_le_bytes());
        let w = parse_wav(&v, 0).unwrap();
        assert_eq!(w.to_f32(), vec![0.5]);
        assert_eq!(w.sample_rate(), 22050);
        // A chunk before the format that claims more bytes than the file
        // holds is named as truncated, not taken for a missing format.
        v[16..20].copy_from_slice(&0xFFFF_FF00u32.to_le_bytes());
        let e = parse_wav(&v, 0).unwrap_err();
        assert!(matches!(e, AudioError::Truncated { offset: 12, needed: 0xFFFF_FF00, .. }), "{e}");
        assert!(e.to_string().contains("chunk before any \"fmt \" chunk at byte 12"), "{e}");
    }

    #[test]
    fn decode_into_respects_start_and_length() {
        let w = Wav::from_samples(16000, &[0.1, 0.2, 0.3, 0.4]);
        let mut out = [9.0f32; 3];
        assert_eq!(w.decode_into(2, &mut out), 2);
        assert_eq!(&out[..2], &[0.3, 0.4]);
        assert_eq!(w.decode_into(4, &mut out), 0);
        assert_eq!(w.decode_into(100, &mut out), 0);
    }

    /// A data chunk without one whole sample frame is an error (it read as
    /// an empty recording, in silence), whether it declares 0 bytes, fewer
    /// than a frame, or more than the file holds.
    #[test]
    fn a_data_chunk_without_a_sample_frame_is_an_error() {
        let f = fmt_body(PCM, 2, 16000, 16);
        for (data, declared, bytes) in [(vec![], None, 0), (vec![1, 2, 3], None, 3), (vec![], Some(u32::MAX), 0)] {
            let b = wav_bytes(&f, &data, declared);
            let e = parse_wav(&b, 0).unwrap_err();
            assert!(matches!(e, AudioError::EmptyData { bytes: n, block_align: 4 } if n == bytes), "{e:?}");
            assert!(e.to_string().contains("\"data\" chunk"), "{e}");
            assert!(e.to_string().contains("at least one 4-byte sample frame"), "{e}");
            assert!(matches!(parse_wav_info(&b), Err(AudioError::EmptyData { .. })));
        }
        assert_eq!(
            parse_wav(&wav_bytes(&f, &[], None), 0).unwrap_err().to_string(),
            "\"data\" chunk is empty: expected at least one 4-byte sample frame"
        );
        // One frame is enough.
        assert_eq!(parse_wav(&wav_bytes(&f, &[0; 4], None), 1).unwrap().frames(), 1);
    }

    /// The header-only readers and the sample readers are one parser: on
    /// edge-case headers they accept the same files with the same frames,
    /// and refuse the others with the same error, in memory and on disk.
    #[test]
    fn header_readers_agree_with_the_sample_readers() {
        let f16 = fmt_body(PCM, 1, 16000, 16);
        let mut cases: Vec<Vec<u8>> = vec![
            wav_bytes(&f16, &[1, 2, 3, 4], None),
            wav_bytes(&f16, &[1, 2, 3, 4, 5], None),
            wav_bytes(&f16, &[1, 2, 3, 4], Some(1000)),
            wav_bytes(&f16, &[], None),
            wav_bytes(&f16, &[], Some(u32::MAX)),
            wav_bytes(&extensible_body(PCM, 1, 16000, 16, 16), &[1, 2], None),
            wav_bytes(&extensible_body(PCM, 1, 16000, 16, 0), &[1, 2], None),
            wav_bytes(&extensible_body(IEEE_FLOAT, 2, 48000, 64, 64), &[0; 32], None),
            wav_bytes(&fmt_body(PCM, 0, 16000, 16), &[1, 2], None),
            wav_bytes(&fmt_body(PCM, 1, 0, 16), &[1, 2], None),
            wav_bytes(&fmt_body(7, 1, 8000, 8), &[1, 2], None),
            wav_bytes(&f16[..14], &[1, 2], None),
            b"RIFF\0\0\0\0WAVE".to_vec(),
            b"RIFF\0\0\0\0WAV".to_vec(),
            vec![],
        ];
        let whole = wav_bytes(&f16, &[1, 2, 3, 4], None);
        cases.extend((0..whole.len()).map(|n| whole[..n].to_vec()));
        let dir = std::env::temp_dir().join(format!("dram-audio-info-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("case.wav");
        for b in &cases {
            std::fs::write(&p, b).unwrap();
            for (samples, info) in [(parse_wav(b, 0), parse_wav_info(b)), (read_wav(&p, 0), read_wav_info(&p))] {
                match (samples, info) {
                    (Ok(w), Ok(i)) => {
                        assert_eq!(
                            (w.frames() as u64, w.sample_rate(), w.channels()),
                            (i.frames, i.sample_rate, i.channels)
                        );
                        assert_eq!(
                            (w.declared_data_bytes(), w.data_truncated()),
                            (i.declared_data_bytes, i.data_truncated)
                        );
                        assert!(i.data_offset as usize + i.frames as usize * i.block_align() <= b.len());
                    }
                    (Err(a), Err(b)) => assert_eq!(a.to_string(), b.to_string()),
                    (a, i) => panic!("{a:?} / {i:?}"),
                }
            }
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// `mix_to_mono` averages the channels frame by frame, whatever channel
    /// was selected: 16-bit stereo (across a block boundary), 24-bit with
    /// three channels; a mono file comes back as it was.
    #[test]
    fn mix_to_mono_averages_every_channel() {
        let frames = 5000;
        let left: Vec<i16> = (0..frames).map(|i| ((i * 37) % 20000) as i16 - 10000).collect();
        let right: Vec<i16> = (0..frames).map(|i| 3000 - ((i * 11) % 7000) as i16).collect();
        let data: Vec<u8> =
            left.iter().zip(&right).flat_map(|(l, r)| [l.to_le_bytes(), r.to_le_bytes()]).flatten().collect();
        for channel in [0, 1] {
            let w = parse_wav(&wav_bytes(&fmt_body(PCM, 2, 16000, 16), &data, None), channel).unwrap().mix_to_mono();
            assert_eq!((w.channels(), w.channel(), w.frames(), w.sample_rate()), (1, 0, frames, 16000));
            let got = w.to_f32();
            for i in 0..frames {
                let want = ((f64::from(left[i]) + f64::from(right[i])) / 2.0 / 32768.0) as f32;
                assert_eq!(got[i], want, "frame {i}, channel {channel} selected");
            }
        }
        let three: Vec<u8> = (0..10i32)
            .flat_map(|i| [i * 1000, -i * 3000, 4_000_000].into_iter().flat_map(|v| v.to_le_bytes()[..3].to_vec()))
            .collect();
        let w = parse_wav(&wav_bytes(&fmt_body(PCM, 3, 8000, 24), &three, None), 2).unwrap().mix_to_mono();
        for (i, v) in w.to_f32().iter().enumerate() {
            let want = ((i as f64 * 1000.0 - i as f64 * 3000.0 + 4_000_000.0) / 3.0 / 8_388_608.0) as f32;
            assert!((v - want).abs() <= 1e-7, "frame {i}: {v} against {want}");
        }
        let mono: Vec<u8> = left.iter().flat_map(|v| v.to_le_bytes()).collect();
        let w = parse_wav(&wav_bytes(&fmt_body(PCM, 1, 16000, 16), &mono, None), 0).unwrap();
        let before = w.to_f32();
        let m = w.mix_to_mono();
        assert_eq!((m.format(), m.to_f32()), (SampleFormat::I16, before));
    }

    // The block-wise non-finite check and the array-chunk decoder against a
    // scalar reference: sample by sample, in file order, as plainly as the
    // formats are defined.

    /// Every format with its WAVE tag and bits per sample.
    const FORMATS: [(SampleFormat, u16, u16); 6] = [
        (SampleFormat::U8, PCM, 8),
        (SampleFormat::I16, PCM, 16),
        (SampleFormat::I24, PCM, 24),
        (SampleFormat::I32, PCM, 32),
        (SampleFormat::F32, IEEE_FLOAT, 32),
        (SampleFormat::F64, IEEE_FLOAT, 64),
    ];

    /// The reference value of one encoded sample.
    fn ref_sample(format: SampleFormat, b: &[u8]) -> f32 {
        match format {
            SampleFormat::U8 => (f32::from(b[0]) - 128.0) / 128.0,
            SampleFormat::I16 => f32::from(i16::from_le_bytes([b[0], b[1]])) / 32768.0,
            SampleFormat::I24 => {
                let mut v = i32::from(b[0]) | i32::from(b[1]) << 8 | i32::from(b[2]) << 16;
                if v >= 1 << 23 {
                    v -= 1 << 24;
                }
                v as f32 / 8_388_608.0
            }
            SampleFormat::I32 => {
                let v = f64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]])) / 2_147_483_648.0;
                (v as f32).min(BELOW_ONE)
            }
            SampleFormat::F32 => {
                let v = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                if v.is_finite() { v } else { 0.0 }
            }
            SampleFormat::F64 => {
                let v = f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]);
                let m = f64::from(crate::pipeline::MAX_SAMPLE);
                if v.is_finite() { v.clamp(-m, m) as f32 } else { 0.0 }
            }
        }
    }

    /// The reference decode of frames `start..` of `channel` into `out`.
    fn ref_decode(w: &Wav, channel: u16, start: usize, out: &mut [f32]) -> usize {
        let (bytes, channels) = (w.format.bytes(), w.channels as usize);
        let frames = w.data.len() / (bytes * channels);
        let mut n = 0;
        for (o, frame) in out.iter_mut().zip(start..frames) {
            let at = (frame * channels + channel as usize) * bytes;
            *o = ref_sample(w.format, &w.data[at..at + bytes]);
            n += 1;
        }
        n
    }

    /// The reference check: the first non-finite float sample in file order,
    /// as (frame, channel, value bits).
    fn ref_first_nonfinite(format: SampleFormat, channels: u16, data: &[u8]) -> Option<(usize, u16, u64)> {
        let bytes = format.bytes();
        (0..data.len() / bytes).find_map(|i| {
            let b = &data[i * bytes..(i + 1) * bytes];
            let v = match format {
                SampleFormat::F32 => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
                SampleFormat::F64 => f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]),
                _ => return None,
            };
            (!v.is_finite()).then(|| (i / channels as usize, (i % channels as usize) as u16, v.to_bits()))
        })
    }

    /// A `Wav` holding `data` as it is (non-finite floats too, which only
    /// [`Wav::from_samples`] can hold otherwise).
    fn raw_wav(format: SampleFormat, channels: u16, channel: u16, data: Vec<u8>) -> Wav {
        let bits = 8 * format.bytes() as u16;
        Wav {
            sample_rate: 16000,
            channels,
            channel,
            format,
            valid_bits: bits,
            declared_data_bytes: data.len() as u64,
            data,
            data_truncated: false,
        }
    }

    /// splitmix64: random bytes from a seed.
    struct Rng(u64);

    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }
    }

    /// `samples` random samples of `format`: any bytes for PCM, any finite
    /// float (huge, subnormal, negative zero) for floats.
    fn random_data(format: SampleFormat, samples: usize, rng: &mut Rng) -> Vec<u8> {
        let mut d = Vec::with_capacity(samples * format.bytes());
        for _ in 0..samples {
            let r = rng.next();
            match format {
                SampleFormat::F32 => {
                    let mut v = r as u32;
                    if v & 0x7F80_0000 == 0x7F80_0000 {
                        v &= !0x0080_0000;
                    }
                    d.extend_from_slice(&v.to_le_bytes());
                }
                SampleFormat::F64 => {
                    let mut v = r;
                    if v & 0x7FF0_0000_0000_0000 == 0x7FF0_0000_0000_0000 {
                        v &= !0x0010_0000_0000_0000;
                    }
                    d.extend_from_slice(&v.to_le_bytes());
                }
                _ => d.extend_from_slice(&r.to_le_bytes()[..format.bytes()]),
            }
        }
        d
    }

    /// Writes a non-finite value (`kind`: +inf, -inf, a quiet NaN, a
    /// signalling NaN, with a random sign and payload from `r`) over float
    /// sample `i` of `data`.
    fn put_nonfinite(format: SampleFormat, data: &mut [u8], i: usize, kind: u8, r: u64) {
        match format {
            SampleFormat::F32 => {
                let sign = (r as u32) & 0x8000_0000;
                let v = match kind % 4 {
                    0 => 0x7F80_0000,
                    1 => 0xFF80_0000,
                    2 => sign | 0x7FC0_0000 | (r as u32 >> 10),
                    _ => sign | 0x7F80_0000 | ((r as u32 >> 10) & 0x003F_FFFF).max(1),
                };
                data[4 * i..4 * i + 4].copy_from_slice(&v.to_le_bytes());
            }
            _ => {
                let sign = r & (1 << 63);
                let v = match kind % 4 {
                    0 => 0x7FF0_0000_0000_0000,
                    1 => 0xFFF0_0000_0000_0000,
                    2 => sign | 0x7FF8_0000_0000_0000 | (r >> 13),
                    _ => sign | 0x7FF0_0000_0000_0000 | ((r >> 13) & 0x0007_FFFF_FFFF_FFFF).max(1),
                };
                data[8 * i..8 * i + 8].copy_from_slice(&v.to_le_bytes());
            }
        }
    }

    /// `parse_wav` of a file of `data` against the reference: the same
    /// first non-finite sample (frame, channel, value bits), or the data as
    /// it is, decoded bit for bit as the reference decodes it, for every
    /// channel and from `start` into `out_len` values, and mixed to mono as
    /// the reference mixes it; with a plain and a `WAVE_FORMAT_EXTENSIBLE`
    /// header alike.
    fn assert_parses_as_the_reference(
        format: SampleFormat,
        channels: u16,
        channel: u16,
        data: &[u8],
        start: usize,
        out_len: usize,
    ) {
        let (_, tag, bits) = FORMATS.iter().copied().find(|f| f.0 == format).unwrap();
        let plain = wav_bytes(&fmt_body(tag, channels, 16000, bits), data, None);
        let extensible = wav_bytes(&extensible_body(tag, channels, 16000, bits, bits), data, None);
        for (file, how) in [(plain, "plain"), (extensible, "WAVE_FORMAT_EXTENSIBLE")] {
            let what = format!("{format:?} ({how}), {channels} channels, channel {channel}, {} bytes", data.len());
            match (parse_wav(&file, channel), ref_first_nonfinite(format, channels, data)) {
                (Err(AudioError::NonFiniteSample { frame, channel: c, value }), Some(want)) => {
                    assert_eq!((frame, c, value.to_bits()), want, "{what}");
                }
                (Ok(w), None) => {
                    assert_eq!(w.data, data, "{what}: the samples kept");
                    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    let mut want = vec![0.0; w.frames()];
                    ref_decode(&w, channel, 0, &mut want);
                    assert_eq!(bits(&w.to_f32()), bits(&want), "{what}: to_f32");
                    assert_decodes_as_the_reference(&w, start, out_len, &what);
                    assert_eq!(bits(&w.clone().mix_to_mono().to_f32()), bits(&ref_mix(&w)), "{what}: mix_to_mono");
                }
                (got, want) => panic!("{what}: {got:?}, the reference {want:?}"),
            }
        }
    }

    /// The reference mix to mono: each frame's channels summed in `f64`
    /// and divided by their count (a mono file as it decodes).
    fn ref_mix(w: &Wav) -> Vec<f32> {
        let mut sum = vec![0.0f64; w.frames()];
        let mut one = vec![0.0f32; w.frames()];
        for c in 0..w.channels {
            ref_decode(w, c, 0, &mut one);
            for (s, &v) in sum.iter_mut().zip(&one) {
                *s += f64::from(v);
            }
        }
        if w.channels == 1 {
            return one;
        }
        sum.iter().map(|&s| (s * (1.0 / f64::from(w.channels))) as f32).collect()
    }

    /// `decode_into` and the decode of every channel of `w` from `start`
    /// into `out_len` values, bit for bit as the reference (the values past
    /// those written are left as they were).
    fn assert_decodes_as_the_reference(w: &Wav, start: usize, out_len: usize, what: &str) {
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for c in 0..w.channels {
            let (mut got, mut want) = (vec![7.5f32; out_len], vec![7.5f32; out_len]);
            let n = w.decode_channel_into(c, start, &mut got);
            assert_eq!(n, ref_decode(w, c, start, &mut want), "{what}: channel {c} from {start}");
            assert_eq!(bits(&got), bits(&want), "{what}: channel {c} from {start}, {out_len} values");
        }
        let (mut got, mut want) = (vec![7.5f32; out_len], vec![7.5f32; out_len]);
        assert_eq!(w.decode_into(start, &mut got), ref_decode(w, w.channel, start, &mut want));
        assert_eq!(bits(&got), bits(&want), "{what}: decode_into from {start}");
    }

    /// Float samples in one check block.
    fn block_samples(format: SampleFormat) -> usize {
        CHECK_BLOCK / format.bytes()
    }

    /// A non-finite sample at and beside every check-block boundary (and at
    /// the first and last sample) is named by its frame and channel, for
    /// 32- and 64-bit floats and 1, 2, 3 and 5 channels, data that ends on a
    /// boundary and data that does not; of two non-finite samples the first
    /// in the file is named, on either side of a boundary; on disk too.
    #[test]
    fn nonfinite_samples_at_check_block_boundaries_are_named() {
        let dir = std::env::temp_dir().join(format!("dram-audio-blocks-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("b.wav");
        let mut rng = Rng(7);
        let mut checked = 0;
        for format in [SampleFormat::F32, SampleFormat::F64] {
            let b = block_samples(format);
            for channels in [1u16, 2, 3, 5] {
                let ch = channels as usize;
                let file = |data: &[u8]| {
                    wav_bytes(&fmt_body(IEEE_FLOAT, channels, 16000, 8 * format.bytes() as u16), data, None)
                };
                // Three whole blocks (whole frames only for 1 and 2
                // channels), and a little less and more.
                for samples in [3 * b / ch * ch, 3 * b / ch * ch - ch, 3 * b / ch * ch + ch] {
                    let clean = random_data(format, samples, &mut rng);
                    let mut at: Vec<usize> = vec![0, samples - 1];
                    for k in 1..=samples / b {
                        at.extend([k * b - 2, k * b - 1, k * b, k * b + 1].into_iter().filter(|&i| i < samples));
                    }
                    for &i in &at {
                        let mut data = clean.clone();
                        put_nonfinite(format, &mut data, i, (i % 4) as u8, rng.next());
                        let want = (i / ch, (i % ch) as u16);
                        for channel in [0, channels - 1] {
                            assert_parses_as_the_reference(format, channels, channel, &data, 0, 1);
                            let e = parse_wav(&file(&data), channel).unwrap_err();
                            assert!(
                                matches!(e, AudioError::NonFiniteSample { frame, channel: c, .. } if (frame, c) == want),
                                "{format:?} {channels} channels, sample {i}: {e:?}"
                            );
                        }
                        // A second one after it, in the same block or the next.
                        for later in [i + 1, i + b] {
                            if later < samples {
                                let mut two = data.clone();
                                put_nonfinite(format, &mut two, later, 0, 0);
                                assert_parses_as_the_reference(format, channels, 0, &two, 0, 1);
                            }
                        }
                        std::fs::write(&p, file(&data)).unwrap();
                        let e = read_wav(&p, 0).unwrap_err();
                        assert!(
                            matches!(e, AudioError::File { ref source, .. } if matches!(**source, AudioError::NonFiniteSample { frame, channel: c, .. } if (frame, c) == want)),
                            "{format:?} {channels} channels, sample {i}, on disk: {e:?}"
                        );
                        checked += 1;
                    }
                    // Clean, it is kept whole and decodes as the reference.
                    assert_parses_as_the_reference(format, channels, channels - 1, &clean, b / ch - 1, b + 3);
                    std::fs::write(&p, file(&clean)).unwrap();
                    assert_eq!(read_wav(&p, 0).unwrap().data, clean);
                }
            }
        }
        assert!(checked > 200, "{checked}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig { cases: 192, ..Default::default() })]

        /// Random files of every format and 1 to 5 channels, up to about
        /// three check blocks long, with up to three non-finite floats
        /// anywhere or beside a block boundary: `parse_wav` names the first
        /// as the reference does, or keeps the data and decodes it bit for
        /// bit as the reference, for every channel, from any `start`, into
        /// an `out` shorter or longer than what is left, and mixes it to
        /// mono as the reference does (plain and extensible headers alike).
        #[test]
        fn parse_and_decode_match_the_scalar_reference(
            f in 0usize..6,
            channels in 1u16..=5,
            bytes in 1usize..50_000,
            selected in 0u16..5,
            bad in proptest::collection::vec((proptest::prelude::any::<bool>(), 0usize..1 << 20, -2isize..=2, 0u8..4), 0..4),
            start in 0usize..1 << 20,
            out in 0usize..1 << 20,
            seed in proptest::prelude::any::<u64>(),
        ) {
            let format = FORMATS[f].0;
            let ch = channels as usize;
            let frames = (bytes / (format.bytes() * ch)).max(1);
            let samples = frames * ch;
            let mut rng = Rng(seed);
            let mut data = random_data(format, samples, &mut rng);
            if matches!(format, SampleFormat::F32 | SampleFormat::F64) {
                let b = block_samples(format);
                for (near_boundary, pos, d, kind) in bad {
                    let i = if near_boundary {
                        ((pos % (samples / b + 1) + 1) * b).saturating_add_signed(d).min(samples - 1)
                    } else {
                        pos % samples
                    };
                    put_nonfinite(format, &mut data, i, kind, rng.next());
                }
            }
            let start = start % (frames + 2);
            let out = out % (frames + 3);
            assert_parses_as_the_reference(format, channels, selected % channels, &data, start, out);
            // The decoder alone, on data holding non-finite floats too.
            let w = raw_wav(format, channels, selected % channels, data);
            assert_decodes_as_the_reference(&w, start, out, &format!("raw {format:?}, {channels} channels"));
        }
    }
}
