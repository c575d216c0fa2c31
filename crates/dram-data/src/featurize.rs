//! Pluggable audio features for import.
//!
//! [`AudioFeaturizer`] turns one person's WAV file into `[frames, dim]`
//! features on the pose clock (frame `t` covers `[t / fps, (t + 1) / fps)`).
//! Built in: [`OpenSmileCsv`], which reads openSMILE LLD CSV files (or those
//! of `dram features --csv`) kept beside the WAVs, and [`LogEnergy`], a
//! two-feature baseline computed from the samples (for demos and tests when
//! no eGeMAPS extractor is plugged in).

use std::path::{Path, PathBuf};

use crate::error::DataError;
use crate::opensmile::read_csv;
use crate::wav::read_channel;

/// The 25 eGeMAPS v02 low-level descriptors, in openSMILE's column order.
pub const EGEMAPS_LLD_COLUMNS: [&str; 25] = [
    "Loudness_sma3",
    "alphaRatio_sma3",
    "hammarbergIndex_sma3",
    "slope0-500_sma3",
    "slope500-1500_sma3",
    "spectralFlux_sma3",
    "mfcc1_sma3",
    "mfcc2_sma3",
    "mfcc3_sma3",
    "mfcc4_sma3",
    "F0semitoneFrom27.5Hz_sma3nz",
    "jitterLocal_sma3nz",
    "shimmerLocaldB_sma3nz",
    "HNRdBACF_sma3nz",
    "logRelF0-H1-H2_sma3nz",
    "logRelF0-H1-A3_sma3nz",
    "F1frequency_sma3nz",
    "F1bandwidth_sma3nz",
    "F1amplitudeLogRelF0_sma3nz",
    "F2frequency_sma3nz",
    "F2bandwidth_sma3nz",
    "F2amplitudeLogRelF0_sma3nz",
    "F3frequency_sma3nz",
    "F3bandwidth_sma3nz",
    "F3amplitudeLogRelF0_sma3nz",
];

/// Audio features of one person's recording on the pose clock. `Sync`, so
/// that an import can featurize several takes at once.
pub trait AudioFeaturizer: Sync {
    /// A short name recorded in `meta.json` (`audio_features.name`).
    fn name(&self) -> &str;
    /// The feature dimension `a`.
    fn dim(&self) -> usize;
    /// Per-dimension names, when known.
    fn feature_names(&self) -> Option<Vec<String>> {
        None
    }
    /// `[frames, dim]` features of `wav` for pose frames at `fps`: of its
    /// channel `channel` (0-based), or with `None` of the mean of all its
    /// channels. A channel the file does not have is an error.
    fn features(&self, wav: &Path, channel: Option<u16>, fps: f64, frames: usize) -> Result<Vec<f32>, DataError>;
}

/// Reads openSMILE LLD CSV files beside the WAVs: for `x/take_main-agent.wav`
/// the file `x/take_main-agent.csv` (or the same name in [`OpenSmileCsv::dir`]);
/// for channel `c` of a WAV that holds both people, `x/take.ch<c>.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct OpenSmileCsv {
    columns: Vec<String>,
    /// Where the CSV files are, when not beside the WAVs.
    pub dir: Option<PathBuf>,
    /// How much shorter than the session (seconds) a table may be.
    pub tolerance: f64,
}

impl OpenSmileCsv {
    /// The 25 eGeMAPS LLD columns (the paper's `a = 25`).
    pub fn egemaps_lld() -> Self {
        OpenSmileCsv {
            columns: EGEMAPS_LLD_COLUMNS.iter().map(|s| s.to_string()).collect(),
            dir: None,
            tolerance: 0.25,
        }
    }

    /// Any non-empty list of distinct column names.
    pub fn with_columns(columns: Vec<String>) -> Result<Self, DataError> {
        if columns.is_empty() {
            return Err(DataError::config("no CSV columns selected"));
        }
        for (i, c) in columns.iter().enumerate() {
            if columns[..i].contains(c) {
                return Err(DataError::config(format!("CSV column '{c}' selected twice")));
            }
        }
        Ok(OpenSmileCsv { columns, dir: None, tolerance: 0.25 })
    }

    /// All feature columns of an existing CSV file, in its order.
    pub fn from_csv_header(path: &Path) -> Result<Self, DataError> {
        let t = read_csv(path)?;
        OpenSmileCsv::with_columns(t.columns)
    }

    /// The CSV file that goes with `wav`.
    pub fn csv_path(&self, wav: &Path) -> PathBuf {
        self.channel_csv_path(wav, None)
    }

    /// The CSV file of channel `channel` of `wav` (`x/take.ch1.csv` for
    /// channel 1 of `x/take.wav`), or of the whole file with `None`.
    pub fn channel_csv_path(&self, wav: &Path, channel: Option<u16>) -> PathBuf {
        let p = match channel {
            None => wav.with_extension("csv"),
            Some(c) => wav.with_extension(format!("ch{c}.csv")),
        };
        match (&self.dir, p.file_name()) {
            (Some(d), Some(n)) => d.join(n),
            _ => p,
        }
    }
}

impl AudioFeaturizer for OpenSmileCsv {
    fn name(&self) -> &str {
        "opensmile_csv"
    }

    fn dim(&self) -> usize {
        self.columns.len()
    }

    fn feature_names(&self) -> Option<Vec<String>> {
        Some(self.columns.clone())
    }

    fn features(&self, wav: &Path, channel: Option<u16>, fps: f64, frames: usize) -> Result<Vec<f32>, DataError> {
        let path = self.channel_csv_path(wav, channel);
        let table = read_csv(&path)?;
        let mut idx = Vec::with_capacity(self.columns.len());
        for c in &self.columns {
            idx.push(table.require_column(c).map_err(|e| e.at(&path))?);
        }
        table.align(&idx, fps, frames, self.tolerance).map_err(|e| e.at(&path))
    }
}

/// A two-feature baseline per pose frame: log energy in dB (floored at
/// -100) and zero-crossing rate, over the samples of the frame's interval.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LogEnergy;

impl AudioFeaturizer for LogEnergy {
    fn name(&self) -> &str {
        "log_energy_zcr"
    }

    fn dim(&self) -> usize {
        2
    }

    fn feature_names(&self) -> Option<Vec<String>> {
        Some(vec!["log_energy_db".into(), "zero_crossing_rate".into()])
    }

    fn features(&self, wav: &Path, channel: Option<u16>, fps: f64, frames: usize) -> Result<Vec<f32>, DataError> {
        if !(fps.is_finite() && fps > 0.0) {
            return Err(DataError::config(format!("fps {fps} must be a positive number")));
        }
        let w = read_channel(wav, channel)?;
        let sr = w.sample_rate as f64;
        let n = w.samples.len();
        let mut out = Vec::with_capacity(frames * 2);
        for t in 0..frames {
            let a = ((t as f64 / fps) * sr).floor() as usize;
            let b = (((t + 1) as f64 / fps) * sr).floor() as usize;
            let (a, b) = (a.min(n), b.min(n));
            if b <= a {
                out.extend([-100.0f32, 0.0]);
                continue;
            }
            let s = &w.samples[a..b];
            let e: f64 = s.iter().map(|v| (*v as f64) * (*v as f64)).sum::<f64>() / s.len() as f64;
            let db = (10.0 * (e + 1e-10).log10()).max(-100.0);
            let zc = s.windows(2).filter(|p| (p[0] >= 0.0) != (p[1] >= 0.0)).count() as f64;
            out.push(db as f32);
            out.push((zc / s.len() as f64) as f32);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wav::write_mono_i16;

    #[test]
    fn csv_beside_the_wav() {
        let d = tempfile::tempdir().unwrap();
        let wav = d.path().join("t_main-agent.wav");
        let mut text = String::from("name;frameTime;Loudness_sma3;other\n");
        for i in 0..20 {
            text.push_str(&format!("'unknown';{:.6};{};{}\n", i as f64 * 0.01, i, 100 - i));
        }
        std::fs::write(d.path().join("t_main-agent.csv"), text).unwrap();
        let f = OpenSmileCsv::with_columns(vec!["other".into(), "Loudness_sma3".into()]).unwrap();
        assert_eq!(f.dim(), 2);
        let v = f.features(&wav, None, 50.0, 10).unwrap();
        assert_eq!(v.len(), 20);
        assert_eq!(&v[..4], &[99.5, 0.5, 97.5, 2.5]);
        let all = OpenSmileCsv::from_csv_header(&d.path().join("t_main-agent.csv")).unwrap();
        assert_eq!(all.feature_names().unwrap(), vec!["Loudness_sma3", "other"]);
        let e = OpenSmileCsv::egemaps_lld().features(&wav, None, 50.0, 10).unwrap_err().to_string();
        assert!(e.contains("t_main-agent.csv") && e.contains("alphaRatio_sma3"), "{e}");
        let e = f.features(&d.path().join("missing.wav"), None, 50.0, 10).unwrap_err().to_string();
        assert!(e.contains("missing.csv"), "{e}");
        // A channel of a WAV shared by both people has its own CSV.
        let e = f.features(&wav, Some(1), 50.0, 10).unwrap_err().to_string();
        assert!(e.contains("t_main-agent.ch1.csv"), "{e}");
        std::fs::copy(d.path().join("t_main-agent.csv"), d.path().join("t_main-agent.ch1.csv")).unwrap();
        assert_eq!(f.features(&wav, Some(1), 50.0, 10).unwrap(), v);
        let in_dir = OpenSmileCsv { dir: Some("/csv".into()), ..OpenSmileCsv::egemaps_lld() };
        assert_eq!(in_dir.channel_csv_path(&wav, Some(0)), Path::new("/csv/t_main-agent.ch0.csv"));
        assert!(OpenSmileCsv::with_columns(vec![]).is_err());
        assert_eq!(EGEMAPS_LLD_COLUMNS.len(), 25);
    }

    #[test]
    fn log_energy_tracks_loudness() {
        let d = tempfile::tempdir().unwrap();
        let wav = d.path().join("a.wav");
        let mut s = vec![0.0f32; 1600];
        for (i, v) in s.iter_mut().enumerate().skip(800) {
            *v = 0.5 * (i as f32 * 0.3).sin();
        }
        write_mono_i16(&wav, 16000, &s).unwrap();
        let f = LogEnergy.features(&wav, None, 100.0, 12).unwrap();
        assert_eq!(f.len(), 24);
        assert!(f[0] < -90.0, "{}", f[0]);
        assert!((f[2 * 9] - (10.0 * (0.125f32).log10())).abs() < 0.5, "{}", f[18]);
        assert!(f[2 * 9 + 1] > 0.05);
        // Frames past the end of the audio are silent.
        assert_eq!(&f[20..], &[-100.0, 0.0, -100.0, 0.0]);
        assert_eq!(LogEnergy.features(&wav, Some(0), 100.0, 12).unwrap(), f);
    }

    #[test]
    fn log_energy_of_one_channel() {
        // The voice on channel 1 only: channel 0 is silent, the mix is the
        // voice at half its amplitude (6 dB down).
        let d = tempfile::tempdir().unwrap();
        let wav = d.path().join("both.wav");
        let spec = hound::WavSpec {
            channels: 2,
            sample_rate: 16000,
            bits_per_sample: 16,
            sample_format: hound::SampleFormat::Int,
        };
        let mut w = hound::WavWriter::create(&wav, spec).unwrap();
        for i in 0..1600 {
            w.write_sample(0i16).unwrap();
            w.write_sample((16000.0 * (i as f64 * 0.3).sin()) as i16).unwrap();
        }
        w.finalize().unwrap();
        let silent = LogEnergy.features(&wav, Some(0), 100.0, 10).unwrap();
        let voice = LogEnergy.features(&wav, Some(1), 100.0, 10).unwrap();
        let mix = LogEnergy.features(&wav, None, 100.0, 10).unwrap();
        for t in 0..10 {
            assert_eq!(silent[2 * t], -100.0);
            assert!((voice[2 * t] - mix[2 * t] - 6.02).abs() < 0.01, "{} {}", voice[2 * t], mix[2 * t]);
        }
        let e = LogEnergy.features(&wav, Some(2), 100.0, 10).unwrap_err().to_string();
        assert!(e.contains("both.wav") && e.contains("channel 2 asked for, the file has 2"), "{e}");
    }
}
