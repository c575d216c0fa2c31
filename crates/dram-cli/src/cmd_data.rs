//! `dram synth`, `dram import` and `dram features`.

use dram_data::featurize::{AudioFeaturizer, LogEnergy, OpenSmileCsv};
use dram_data::import::{ImportOptions, ImportSource, import_dataset};
use dram_data::jointmap::{JointMap, MapChoice};
use dram_data::synth::{SynthConfig, generate};
use dram_data::{DataError, npy};
use std::path::Path;

/// The eGeMAPS LLDs of `dram-audio`, as an import featurizer: the 25
/// descriptors resampled onto the pose clock, padded (last row repeated) or
/// cut to the session's frame count.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Egemaps;

impl AudioFeaturizer for Egemaps {
    fn name(&self) -> &str {
        "egemaps_lld_v02"
    }

    fn dim(&self) -> usize {
        dram_audio::NUM_LLD
    }

    fn feature_names(&self) -> Option<Vec<String>> {
        Some(dram_audio::LLD_NAMES.iter().map(|s| s.to_string()).collect())
    }

    fn features(&self, wav: &Path, channel: Option<u16>, fps: f64, frames: usize) -> Result<Vec<f32>, DataError> {
        // The error names the file once: dram-audio's own file errors are
        // unwrapped to what went wrong inside it.
        let bad = |e: dram_audio::AudioError| match e {
            dram_audio::AudioError::Io { source, .. } => DataError::Io { path: wav.to_path_buf(), source },
            dram_audio::AudioError::File { source, .. } => {
                DataError::Invalid { path: Some(wav.to_path_buf()), message: source.to_string() }
            }
            e => DataError::Invalid { path: Some(wav.to_path_buf()), message: e.to_string() },
        };
        // The channel asked for, else all channels averaged: a person's
        // voice recorded on several channels is read whole, as the
        // log-energy features and the player read it.
        let w = match channel {
            Some(c) => dram_audio::read_wav(wav, c).map_err(bad)?,
            None => dram_audio::read_wav(wav, 0).map_err(bad)?.mix_to_mono(),
        };
        let f = dram_audio::extract(&w, fps).map_err(bad)?;
        let d = dram_audio::NUM_LLD;
        if f.frames == 0 {
            return Err(DataError::Invalid {
                path: Some(wav.to_path_buf()),
                message: "the audio is too short for one feature frame".into(),
            });
        }
        // A shortfall beyond 0.25 s means the WAV does not cover the motion.
        let short = frames.saturating_sub(f.frames);
        if short as f64 / fps > 0.25 {
            return Err(DataError::Invalid {
                path: Some(wav.to_path_buf()),
                message: format!(
                    "the audio gives {} feature frames at {fps} fps, but the motion has {frames}",
                    f.frames
                ),
            });
        }
        let mut out = Vec::with_capacity(frames * d);
        for t in 0..frames {
            let r = t.min(f.frames - 1);
            out.extend_from_slice(&f.data[r * d..(r + 1) * d]);
        }
        Ok(out)
    }
}

/// A featurizer that stops an import at Ctrl-C or SIGTERM: each take's
/// features are its check point, so the takes not yet read fail
/// ("interrupted") and the import's staging directory is dropped.
pub(crate) struct Interruptible<'a>(pub(crate) &'a dyn AudioFeaturizer);

impl AudioFeaturizer for Interruptible<'_> {
    fn name(&self) -> &str {
        self.0.name()
    }

    fn dim(&self) -> usize {
        self.0.dim()
    }

    fn feature_names(&self) -> Option<Vec<String>> {
        self.0.feature_names()
    }

    fn features(&self, wav: &Path, channel: Option<u16>, fps: f64, frames: usize) -> Result<Vec<f32>, DataError> {
        if crate::interrupt::interrupted() {
            return Err(DataError::Cancelled { message: crate::interrupt::ERROR.into() });
        }
        self.0.features(wav, channel, fps, frames)
    }
}

/// The featurizer named on the command line.
pub(crate) fn featurizer(name: &str) -> Result<Box<dyn AudioFeaturizer>, String> {
    match name {
        "egemaps" => Ok(Box::new(Egemaps)),
        "opensmile-csv" => Ok(Box::new(OpenSmileCsv::egemaps_lld())),
        "log-energy" => Ok(Box::new(LogEnergy)),
        other => Err(format!(
            "unknown audio features {other:?}; expected egemaps (our own eGeMAPS LLDs), opensmile-csv (CSV files beside the WAVs) or log-energy"
        )),
    }
}

/// A dram-data error of `dram synth` or `dram import` as the tool says it:
/// `out` already holding something names the flags that settle it
/// (`--overwrite`, `--out`), where the library names its `overwrite` option.
fn output_error(e: DataError, out: &Path) -> String {
    match e {
        DataError::Exists { path } if path == out => format!(
            "--out {}: already exists and is not empty; pass --overwrite to replace it, or choose another --out",
            path.display()
        ),
        e => e.to_string(),
    }
}

pub(crate) fn synth(a: &crate::SynthArgs) -> Result<(), String> {
    let mut cfg = SynthConfig {
        seed: a.seed,
        interlocutor_seed: a.interlocutor_seed,
        sessions: a.sessions,
        minutes: a.minutes,
        interlocutors: a.interlocutors,
        fps: a.fps,
        overwrite: a.overwrite,
        ..SynthConfig::default()
    };
    if let Some(r) = a.nod_lag {
        cfg.conversation.nod_lag_s = r;
    }
    if let Some(r) = a.mirror_lag {
        cfg.conversation.mirror_lag_s = r;
    }
    if let Some(f) = a.turn_shifts {
        cfg.conversation.turn_shift_fraction = f;
    }
    let t = std::time::Instant::now();
    let r = generate(&cfg, &a.out).map_err(|e| output_error(e, &a.out))?;
    if a.json {
        println!(
            "{}",
            serde_json::json!({"output": r.output, "takes": r.takes, "seconds": r.seconds, "events": r.events, "elapsed": t.elapsed().as_secs_f64()})
        );
    } else {
        println!(
            "generated {} conversations ({:.1} min in all) in {:.1} s: {}\nevents: {}",
            r.takes.len(),
            r.seconds / 60.0,
            t.elapsed().as_secs_f64(),
            r.output.display(),
            r.events.iter().map(|(k, v)| format!("{k} {v}")).collect::<Vec<_>>().join(", ")
        );
    }
    Ok(())
}

/// A `--joint-map` argument: a JSON map file if one exists at that path,
/// else the name of a built-in map.
pub(crate) fn map_choice(m: &str) -> Result<MapChoice, String> {
    if Path::new(m).is_file() {
        Ok(MapChoice::Custom(JointMap::read(Path::new(m)).map_err(|e| e.to_string())?))
    } else if JointMap::builtin(m).is_some() {
        Ok(MapChoice::Named(m.to_string()))
    } else {
        Err(format!(
            "--joint-map {m}: no such file, and not a built-in map ({}); give a JSON map file or one of those names",
            JointMap::BUILTIN.join(", ")
        ))
    }
}

pub(crate) fn import(a: &crate::ImportArgs) -> Result<(), String> {
    // A file at --out is no dataset: it was "not empty (pass overwrite to
    // replace it)", and --overwrite deleted it for the dataset.
    crate::outputs::check_dir("--out", &a.out)?;
    // Nor one that holds the joint map file, which --overwrite deleted
    // (the takes and the manifest are checked by the import).
    if let Some(m) = a.joint_map.as_deref().map(Path::new).filter(|m| m.is_file()) {
        let map = [crate::outputs::Input::file("joint map --joint-map", m)];
        crate::outputs::dir_not_an_input("--out", &a.out, &map, true)?;
    }
    let source = if a.input.is_file() {
        ImportSource::Manifest(a.input.clone())
    } else {
        ImportSource::Directory(a.input.clone())
    };
    let mut opts = ImportOptions::new(source, &a.out);
    opts.fps = a.fps;
    opts.overwrite = a.overwrite;
    opts.skip_bad_takes = a.skip_bad_takes;
    opts.threads = a.threads;
    opts.avatar_channel = a.avatar_channel;
    opts.human_channel = a.human_channel;
    opts.cm_per_unit = a.cm_per_unit;
    opts.split.seed = a.seed;
    opts.split.test_fraction = a.test_fraction;
    opts.split.validation_fraction = a.val_fraction;
    if let Some(m) = &a.joint_map {
        opts.joint_map = map_choice(m)?;
    }
    let f = featurizer(&a.features)?;
    let t = std::time::Instant::now();
    let r = import_dataset(&opts, &Interruptible(f.as_ref())).map_err(|e| output_error(e, &a.out))?;
    for w in r.sessions.iter().flat_map(|s| &s.truncated_wavs) {
        eprintln!(
            "dram: warning: {}: its data chunk claims more bytes than the file holds (cut off?); read to the end of the file",
            w.display()
        );
    }
    for o in r.sessions.iter().flat_map(|s| &s.odd_skeletons) {
        eprintln!("dram: warning: {}", o.describe("--cm-per-unit"));
    }
    if a.json {
        println!(
            "{}",
            serde_json::json!({
                "output": r.output, "features": r.audio_features.name, "a": r.audio_features.dim,
                "sessions": r.sessions.iter().map(|s| serde_json::json!({"name": s.name, "frames": s.frames, "seconds": s.seconds, "events": s.events})).collect::<Vec<_>>(),
                "skipped": r.skipped, "train": r.split.train, "validation": r.split.validation, "test": r.split.test,
            })
        );
    } else {
        println!(
            "imported {} sessions ({} features, a = {}) in {:.1} s into {}; split {} train / {} validation / {} test{}",
            r.sessions.len(),
            r.audio_features.name,
            r.audio_features.dim,
            t.elapsed().as_secs_f64(),
            r.output.display(),
            r.split.train.len(),
            r.split.validation.len(),
            r.split.test.len(),
            if r.skipped.is_empty() {
                String::new()
            } else {
                format!("; skipped {}: {:?}", r.skipped.len(), r.skipped)
            }
        );
    }
    Ok(())
}

pub(crate) fn features(a: &crate::FeaturesArgs) -> Result<(), String> {
    crate::outputs::check_file("--out", &a.out)?;
    a.csv.as_deref().map(|c| crate::outputs::check_file("--csv", c)).transpose()?;
    let wav = [crate::outputs::Input::file("WAV --wav", &a.wav)];
    crate::outputs::not_an_input("--out", &a.out, &wav)?;
    a.csv.as_deref().map(|c| crate::outputs::not_an_input("--csv", c, &wav)).transpose()?;
    // Nor the CSV written over the .npy.
    a.csv.as_deref().map(|c| crate::outputs::distinct(&[("--out", &a.out), ("--csv", c)])).transpose()?;
    // One channel if asked for, else all of them averaged (as `dram import` reads them).
    let w = match a.channel {
        Some(c) => dram_audio::read_wav(&a.wav, c).map_err(|e| e.to_string())?,
        None => dram_audio::read_wav(&a.wav, 0).map_err(|e| e.to_string())?.mix_to_mono(),
    };
    let f = dram_audio::extract(&w, a.fps).map_err(|e| e.to_string())?;
    let arr = npy::Array2::new(f.frames, dram_audio::NUM_LLD, f.data.clone()).map_err(|e| e.to_string())?;
    // If the CSV cannot be written, the .npy does not stay either.
    let mut out = crate::outputs::Outputs::default();
    out.write(&a.out, |p| npy::write(p, &arr).map_err(|e| e.to_string()))?;
    if let Some(csv) = &a.csv {
        out.write(csv, |p| f.write_csv(p).map_err(|e| e.to_string()))?;
    }
    out.keep();
    let json = serde_json::json!({"wav": a.wav, "out": a.out, "csv": a.csv, "frames": f.frames, "fps": f.fps, "dims": dram_audio::NUM_LLD, "seconds": w.duration_seconds()});
    if a.json {
        println!("{json}");
    } else {
        println!(
            "{} frames x {} LLDs at {} fps ({:.1} s of audio) -> {}",
            f.frames,
            dram_audio::NUM_LLD,
            f.fps,
            w.duration_seconds(),
            a.out.display()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn egemaps_errors_name_the_wav_once() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("voice.wav");
        let name = p.display().to_string();
        // Missing, then not a WAV at all.
        let e = Egemaps.features(&p, None, 30.0, 10).unwrap_err().to_string();
        assert_eq!(e.matches(&name).count(), 1, "{e}");
        assert!(matches!(Egemaps.features(&p, None, 30.0, 10), Err(DataError::Io { .. })));
        std::fs::write(&p, b"not audio").unwrap();
        let e = Egemaps.features(&p, None, 30.0, 10).unwrap_err().to_string();
        assert_eq!(e.matches(&name).count(), 1, "{e}");
        assert!(e.contains("not a RIFF/WAVE file"), "{e}");
        // A channel the file does not have.
        let x: Vec<f32> = (0..16_000).map(|i| (i as f32 * 0.05).sin() * 0.3).collect();
        dram_data::wav::write_mono_i16(&p, 16_000, &x).unwrap();
        let e = Egemaps.features(&p, Some(1), 30.0, 10).unwrap_err().to_string();
        assert_eq!(e.matches(&name).count(), 1, "{e}");
        assert!(e.contains("channel 1 asked for, the file has 1"), "{e}");
        assert_eq!(Egemaps.features(&p, Some(0), 30.0, 10).unwrap(), Egemaps.features(&p, None, 30.0, 10).unwrap());
    }
}
