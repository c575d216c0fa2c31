//! The one error type of the crate.

use std::fmt;
use std::path::PathBuf;

/// Everything that can go wrong reading audio or extracting features.
///
/// Errors that come from a file name it (variant [`AudioError::File`] wraps
/// the error found in its bytes); each variant says what was found and what
/// was expected.
#[derive(Debug)]
#[non_exhaustive]
pub enum AudioError {
    /// An operating-system error while reading or writing `path`.
    Io {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// An error inside the file `path`.
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong with its contents.
        source: Box<AudioError>,
    },
    /// The bytes do not start with a `RIFF` ... `WAVE` header (RF64 is not read).
    NotWav {
        /// What the first bytes were instead.
        found: String,
    },
    /// The data ended inside a structure that must be complete.
    Truncated {
        /// The structure (e.g. `"fmt chunk"`).
        what: &'static str,
        /// Byte offset at which it starts.
        offset: usize,
        /// Bytes it needs.
        needed: usize,
        /// Bytes that are there.
        available: usize,
    },
    /// A chunk the file must have is missing.
    MissingChunk {
        /// `"fmt "` or `"data"`.
        chunk: &'static str,
    },
    /// The `data` chunk holds no whole sample frame (an empty recording).
    EmptyData {
        /// Bytes of the chunk present in the file.
        bytes: usize,
        /// Bytes of one sample frame (all channels).
        block_align: usize,
    },
    /// A header field holds a value outside what it may hold.
    BadField {
        /// The field (e.g. `"fmt.block_align"`).
        field: &'static str,
        /// The value found.
        value: u64,
        /// What it should be.
        expected: String,
    },
    /// A sample encoding this reader does not decode (e.g. A-law, ADPCM,
    /// 12-bit PCM).
    UnsupportedEncoding {
        /// `wFormatTag` (or the sub-format's first two bytes for
        /// `WAVE_FORMAT_EXTENSIBLE`).
        format_tag: u16,
        /// Bits per sample of the container.
        bits_per_sample: u16,
    },
    /// A float sample that is NaN or infinite (in any channel): the
    /// recording is corrupt.
    NonFiniteSample {
        /// The sample frame (0-based).
        frame: usize,
        /// The channel (0-based).
        channel: u16,
        /// The value (NaN, `inf` or `-inf`).
        value: f64,
    },
    /// The chosen channel does not exist.
    ChannelOutOfRange {
        /// The channel asked for (0-based).
        channel: u16,
        /// The channels the file has.
        channels: u16,
    },
    /// A sample rate the extractor does not accept.
    SampleRateOutOfRange {
        /// The rate found, in Hz.
        rate: u32,
        /// Lowest accepted rate.
        min: u32,
        /// Highest accepted rate.
        max: u32,
    },
    /// A configuration value out of range.
    InvalidConfig {
        /// The [`Config`](crate::Config) field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        expected: &'static str,
    },
    /// A frame rate that is not a finite number in `(0, 1000]`.
    InvalidFps {
        /// The rate given.
        fps: f64,
    },
    /// A feature matrix whose length is not `frames * 25`.
    BadShape {
        /// What was passed.
        what: &'static str,
        /// Its length.
        len: usize,
        /// The length expected.
        expected: usize,
    },
    /// Resampling a feature matrix from `src_fps` to `dst_fps` would give
    /// more frames than memory can hold.
    OutputTooLarge {
        /// Frames it would give (saturated at `usize::MAX`).
        frames: usize,
        /// The source frame rate.
        src_fps: f64,
        /// The frame rate asked for.
        dst_fps: f64,
    },
    /// A push to a [`StreamingExtractor`](crate::StreamingExtractor) would
    /// produce more frames than its queue holds; pop frames first (or push
    /// smaller chunks). Nothing of the chunk was consumed.
    StreamOverflow {
        /// Frames waiting in the queue.
        pending: usize,
        /// Frames the push could add, at most.
        incoming: usize,
        /// Queue capacity.
        capacity: usize,
    },
    /// A push after [`StreamingExtractor::finish`](crate::StreamingExtractor::finish).
    StreamFinished,
}

impl AudioError {
    /// Wraps `self` as an error of the file `path`.
    pub(crate) fn in_file(self, path: impl Into<PathBuf>) -> AudioError {
        AudioError::File { path: path.into(), source: Box::new(self) }
    }
}

impl fmt::Display for AudioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AudioError::Io { path, source } => write!(f, "{}: {source}", path.display()),
            AudioError::File { path, source } => write!(f, "{}: {source}", path.display()),
            AudioError::NotWav { found } => {
                write!(f, "not a RIFF/WAVE file: expected \"RIFF....WAVE\", found {found}")
            }
            AudioError::Truncated { what, offset, needed, available } => {
                write!(f, "truncated {what} at byte {offset}: needs {needed} bytes, only {available} present")
            }
            AudioError::MissingChunk { chunk } => write!(f, "no \"{chunk}\" chunk"),
            AudioError::EmptyData { bytes: 0, block_align } => {
                write!(f, "\"data\" chunk is empty: expected at least one {block_align}-byte sample frame")
            }
            AudioError::EmptyData { bytes, block_align } => write!(
                f,
                "\"data\" chunk holds no whole sample frame: {bytes} bytes, expected at least one \
                 {block_align}-byte sample frame"
            ),
            AudioError::BadField { field, value, expected } => write!(f, "{field} is {value}, expected {expected}"),
            AudioError::UnsupportedEncoding { format_tag, bits_per_sample } => write!(
                f,
                "unsupported encoding: format tag 0x{format_tag:04x} with {bits_per_sample} bits \
                 per sample (supported: PCM 8/16/24/32 bit, IEEE float 32/64 bit, also as \
                 WAVE_FORMAT_EXTENSIBLE)"
            ),
            AudioError::NonFiniteSample { frame, channel, value } => {
                write!(f, "sample frame {frame}, channel {channel}: value {value} is not finite")
            }
            AudioError::ChannelOutOfRange { channel, channels } => {
                write!(f, "channel {channel} asked for, the file has {channels} (channels count from 0)")
            }
            AudioError::SampleRateOutOfRange { rate, min, max } => {
                write!(f, "sample rate {rate} Hz, expected {min}..={max} Hz")
            }
            AudioError::InvalidConfig { field, value, expected } => {
                write!(f, "config.{field} is {value}, expected {expected}")
            }
            AudioError::InvalidFps { fps } => {
                write!(f, "frame rate {fps}, expected a finite number in (0, 1000]")
            }
            AudioError::BadShape { what, len, expected } => write!(f, "{what} has {len} values, expected {expected}"),
            AudioError::OutputTooLarge { frames, src_fps, dst_fps } => write!(
                f,
                "resampling features from {src_fps} fps to {dst_fps} fps gives {frames} frames, more than \
                 memory holds; expected rates whose ratio the input can fill"
            ),
            AudioError::StreamOverflow { pending, incoming, capacity } => write!(
                f,
                "streaming queue overflow: {pending} frames pending + up to {incoming} from this \
                 push exceed the capacity of {capacity}; pop frames or push smaller chunks"
            ),
            AudioError::StreamFinished => write!(f, "push after finish(); call reset() first"),
        }
    }
}

impl std::error::Error for AudioError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            AudioError::Io { source, .. } => Some(source),
            AudioError::File { source, .. } => Some(source.as_ref()),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_errors_name_the_file_and_the_problem() {
        let e = AudioError::MissingChunk { chunk: "fmt " }.in_file("/x/a.wav");
        let s = e.to_string();
        assert!(s.contains("/x/a.wav") && s.contains("fmt "), "{s}");
        assert!(std::error::Error::source(&e).is_some());
    }

    #[test]
    fn unsupported_encoding_lists_what_is_supported() {
        let s = AudioError::UnsupportedEncoding { format_tag: 6, bits_per_sample: 8 }.to_string();
        assert!(s.contains("0x0006") && s.contains("PCM 8/16/24/32"), "{s}");
    }
}
