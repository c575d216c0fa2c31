//! Offline extraction: a whole signal to a `[T, 25]` LLD matrix.

use std::path::Path;

use crate::clock::{NATIVE_FPS, check_fps, resample_frames};
use crate::error::AudioError;
use crate::pipeline::Pipeline;
use crate::stream::StreamingExtractor;
use crate::wav::Wav;
use crate::{LLD_NAMES, NUM_LLD};

/// Lowest accepted input sample rate (Hz).
pub const MIN_SAMPLE_RATE: u32 = 8_000;
/// Highest accepted input sample rate (Hz).
pub const MAX_SAMPLE_RATE: u32 = 192_000;

/// Analysis settings. [`Config::default`] is the setting every figure in the
/// crate documentation was measured with.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// Lowest F0 searched (Hz); `35..=500`. Default 55 (semitone 12 on the
    /// 27.5 Hz scale).
    pub f0_min_hz: f64,
    /// Highest F0 searched (Hz); above `f0_min_hz`, at most 2000. Default 1000.
    pub f0_max_hz: f64,
    /// Normalised autocorrelation at the period needed to call a frame
    /// voiced; `0..=1`. Default 0.5.
    pub voicing_threshold: f64,
    /// Order of the linear predictor for formants (at 16 kHz); `4..=30`.
    /// Default 16.
    pub lpc_order: usize,
}

impl Default for Config {
    fn default() -> Config {
        Config { f0_min_hz: 55.0, f0_max_hz: 1000.0, voicing_threshold: 0.5, lpc_order: 16 }
    }
}

impl Config {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), AudioError> {
        let bad = |field, value: f64, expected| Err(AudioError::InvalidConfig { field, value, expected });
        if !(self.f0_min_hz >= 35.0 && self.f0_min_hz <= 500.0) {
            return bad("f0_min_hz", self.f0_min_hz, "35..=500 Hz");
        }
        if !(self.f0_max_hz > self.f0_min_hz && self.f0_max_hz <= 2000.0) {
            return bad("f0_max_hz", self.f0_max_hz, "above f0_min_hz, at most 2000 Hz");
        }
        if !(self.voicing_threshold >= 0.0 && self.voicing_threshold <= 1.0) {
            return bad("voicing_threshold", self.voicing_threshold, "0..=1");
        }
        if !(4..=30).contains(&self.lpc_order) {
            return bad("lpc_order", self.lpc_order as f64, "4..=30");
        }
        Ok(())
    }
}

/// Checks an input sample rate.
pub(crate) fn check_rate(rate: u32) -> Result<(), AudioError> {
    if (MIN_SAMPLE_RATE..=MAX_SAMPLE_RATE).contains(&rate) {
        Ok(())
    } else {
        Err(AudioError::SampleRateOutOfRange { rate, min: MIN_SAMPLE_RATE, max: MAX_SAMPLE_RATE })
    }
}

/// An LLD matrix on some frame clock.
#[derive(Debug, Clone, PartialEq)]
pub struct Features {
    /// Row-major `[frames, 25]`, columns in [`LLD_NAMES`] order.
    pub data: Vec<f32>,
    /// Number of rows `T`.
    pub frames: usize,
    /// Rows per second; row `t` has the timestamp `t / fps` seconds.
    pub fps: f64,
    /// Column names (always [`LLD_NAMES`]).
    pub names: [&'static str; NUM_LLD],
}

impl Features {
    /// Row `t`, if it exists.
    pub fn row(&self, t: usize) -> Option<&[f32]> {
        let at = t.checked_mul(NUM_LLD)?;
        self.data.get(at..at.checked_add(NUM_LLD)?)
    }

    /// Column `d` (an index into [`LLD_NAMES`]), if it exists.
    pub fn column(&self, d: usize) -> Option<Vec<f32>> {
        (d < NUM_LLD).then(|| self.data.chunks_exact(NUM_LLD).map(|r| r[d]).collect())
    }

    /// Timestamp of row `t` in seconds.
    pub fn time(&self, t: usize) -> f64 {
        t as f64 / self.fps
    }

    /// The same features on another frame clock (rule in [`resample_frames`](crate::resample_frames)).
    pub fn resample(&self, fps: f64) -> Result<Features, AudioError> {
        let data = resample_frames(&self.data, self.frames, self.fps, fps)?;
        Ok(Features { frames: data.len() / NUM_LLD, data, fps, names: LLD_NAMES })
    }

    /// Writes the matrix as CSV (header `time,` + the LLD names); see
    /// [`crate::csv::write_csv`].
    pub fn write_csv(&self, path: impl AsRef<Path>) -> Result<(), AudioError> {
        crate::csv::write_csv(path.as_ref(), self)
    }
}

/// An extractor for one input sample rate and [`Config`].
#[derive(Debug, Clone)]
pub struct Extractor {
    sample_rate: u32,
    config: Config,
}

/// Samples decoded from a [`Wav`] at a time.
const DECODE_BLOCK: usize = 16_384;

impl Extractor {
    /// Validates the rate (`8000..=192000` Hz) and the configuration.
    pub fn new(sample_rate: u32, config: &Config) -> Result<Extractor, AudioError> {
        check_rate(sample_rate)?;
        config.validate()?;
        Ok(Extractor { sample_rate, config: config.clone() })
    }

    /// Input sample rate.
    pub fn sample_rate(&self) -> u32 {
        self.sample_rate
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// A streaming extractor with this rate and configuration, producing
    /// frames at `fps` (see [`StreamingExtractor`]).
    pub fn streaming(&self, fps: f64) -> Result<StreamingExtractor, AudioError> {
        StreamingExtractor::new(self.sample_rate, &self.config, fps)
    }

    /// The LLDs of `samples` (at this extractor's rate, in `[-1, 1]`;
    /// non-finite samples count as 0) on a clock of `fps` frames per second
    /// (100 = the native analysis frames).
    pub fn extract_samples(&self, samples: &[f32], fps: f64) -> Result<Features, AudioError> {
        self.run(fps, |p, sink| {
            p.push(samples, sink);
        })
    }

    /// The LLDs of the chosen channel of `wav`, whose rate must be this
    /// extractor's; decoded block by block, so memory is the file's plus the
    /// output's.
    pub fn extract_wav(&self, wav: &Wav, fps: f64) -> Result<Features, AudioError> {
        if wav.sample_rate() != self.sample_rate {
            return Err(AudioError::BadField {
                field: "wav.sample_rate",
                value: wav.sample_rate() as u64,
                expected: format!("{} Hz (the extractor's rate)", self.sample_rate),
            });
        }
        let mut block = vec![0.0f32; DECODE_BLOCK.min(wav.frames().max(1))];
        self.run(fps, |p, sink| {
            let mut at = 0;
            loop {
                let n = wav.decode_into(at, &mut block);
                if n == 0 {
                    break;
                }
                p.push(&block[..n], sink);
                at += n;
            }
        })
    }

    fn run(
        &self,
        fps: f64,
        feed: impl FnOnce(&mut Pipeline, &mut dyn FnMut(&[f32; NUM_LLD])),
    ) -> Result<Features, AudioError> {
        check_fps(fps)?;
        let mut p = Pipeline::new(self.sample_rate, &self.config, fps);
        let mut data = Vec::new();
        {
            let mut sink = |f: &[f32; NUM_LLD]| data.extend_from_slice(f);
            feed(&mut p, &mut sink);
            p.finish(&mut sink);
        }
        Ok(Features { frames: data.len() / NUM_LLD, data, fps, names: LLD_NAMES })
    }
}

/// The LLDs of `wav` at `fps` with [`Config::default`].
pub fn extract(wav: &Wav, fps: f64) -> Result<Features, AudioError> {
    Extractor::new(wav.sample_rate(), &Config::default())?.extract_wav(wav, fps)
}

/// The native 100 Hz LLDs of `wav` with [`Config::default`].
pub fn extract_native(wav: &Wav) -> Result<Features, AudioError> {
    extract(wav, NATIVE_FPS)
}

/// `features` (usually the native 100 Hz ones) on the pose clock of `fps`
/// frames per second; the same as [`Features::resample`].
pub fn resample_to_fps(features: &Features, fps: f64) -> Result<Features, AudioError> {
    features.resample(fps)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_is_validated() {
        assert!(Config::default().validate().is_ok());
        for c in [
            Config { f0_min_hz: 10.0, ..Config::default() },
            Config { f0_max_hz: 50.0, ..Config::default() },
            Config { voicing_threshold: f64::NAN, ..Config::default() },
            Config { lpc_order: 2, ..Config::default() },
        ] {
            assert!(matches!(c.validate(), Err(AudioError::InvalidConfig { .. })), "{c:?}");
        }
        assert!(matches!(Extractor::new(4000, &Config::default()), Err(AudioError::SampleRateOutOfRange { .. })));
    }

    #[test]
    fn frame_counts_follow_the_documented_rule() {
        let e = Extractor::new(16000, &Config::default()).unwrap();
        for (n, k) in [(0usize, 0usize), (319, 0), (320, 1), (479, 1), (480, 2), (16000, 99)] {
            let f = e.extract_samples(&vec![0.0; n], 100.0).unwrap();
            assert_eq!(f.frames, k, "{n} samples");
        }
        // Rows past the end, however far, are None (no wrapped index).
        let f = e.extract_samples(&vec![0.0; 480], 100.0).unwrap();
        assert_eq!(f.row(1).map(<[f32]>::len), Some(NUM_LLD));
        assert!(f.row(2).is_none() && f.row(usize::MAX / NUM_LLD + 1).is_none() && f.row(usize::MAX).is_none());
    }

    #[test]
    fn wav_rate_must_match_the_extractor() {
        let e = Extractor::new(16000, &Config::default()).unwrap();
        let w = Wav::from_samples(22050, &[0.0; 10]);
        assert!(e.extract_wav(&w, 100.0).is_err());
        assert!(matches!(e.extract_samples(&[], -1.0), Err(AudioError::InvalidFps { .. })));
    }
}
