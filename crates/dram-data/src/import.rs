//! Import: a dataset of takes (BVH + WAV per person) becomes feature sessions.
//!
//! For each take: both BVH files are read and mapped onto the 12 model joints
//! ([`crate::jointmap`]), converted to sign-continuous quaternions and
//! resampled with slerp to the model frame rate; the WAV headers are read;
//! then the strict checks run, each error naming the files:
//!
//! - a person's BVH and WAV must last the same time within
//!   `length_tolerance` seconds;
//! - the two people's BVH files must last the same time within the same
//!   tolerance;
//! - every model joint must be found (missing joints name the candidates
//!   tried), values must be finite (the BVH reader rejects NaN with its line).
//!
//! One check only warns: a BVH whose mapped skeleton, in its first frame,
//! measures from the spine to the top of the head outside [`UPPER_BODY_CM`]
//! (a file in metres or millimetres read at the wrong `cm_per_unit`), or
//! leans more than [`MAX_TILT_DEG`] from +Y (a Z-up file without a root
//! correction), is imported all the same and listed in
//! [`SessionSummary::odd_skeletons`] for the caller to say so.
//!
//! The session length is `T = min` over the two resampled pose sequences and
//! the two WAV durations times `fps` (rounded down), so all four streams
//! cover the same time. The audio features come from the given
//! [`AudioFeaturizer`] with `T` frames.
//!
//! Output (built in a staging directory and renamed into place, so a failed
//! import leaves nothing behind and never half a session):
//! `<out>/sessions/<take>/...` (see [`crate::session`]), `<out>/split.json`,
//! `<out>/skeleton.json` (the first session's avatar skeleton) and
//! `<out>/import.json` (the report). With `skip_bad_takes`, a take that fails
//! is left out and listed in the report instead of failing the import
//! (but a [`DataError::Cancelled`], the caller's stop, stops it all the same).
//!
//! Takes are imported in parallel on `threads` workers (each take on one);
//! the output does not depend on the number of threads.

use std::path::{Path, PathBuf};

use serde_json::{Value, json};

use crate::atomic::StagingDir;
use crate::bvh::{self, Bvh};
use crate::error::DataError;
use crate::events;
use crate::featurize::AudioFeaturizer;
use crate::fk::positions;
use crate::jointmap::{MapChoice, ResolvedMap, resolve};
use crate::manifest::{Take, discover, read_manifest};
use crate::npy::Array2;
use crate::resample::resample_poses;
use crate::session::{AudioFeatureInfo, FeatureSession, SessionMeta, write_files};
use crate::skeleton::MODEL_JOINTS;
use crate::split::{Split, SplitConfig, make_split, write_split};
use crate::wav::read_info;

/// Where the takes are.
#[derive(Debug, Clone, PartialEq)]
pub enum ImportSource {
    /// A directory in the GENEA layout (see [`crate::manifest`]).
    Directory(PathBuf),
    /// A manifest JSON file.
    Manifest(PathBuf),
}

/// Import options.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportOptions {
    /// The dataset.
    pub source: ImportSource,
    /// The output directory (must not exist or be empty, unless `overwrite`).
    pub output: PathBuf,
    /// Model frame rate (90 in the paper).
    pub fps: f64,
    /// Joint map for both people's BVH files.
    pub joint_map: MapChoice,
    /// Centimetres per BVH length unit (1 for cm, 100 for m, 2.54 for inches).
    pub cm_per_unit: f64,
    /// Allowed length difference between streams, seconds.
    pub length_tolerance: f64,
    /// The train / validation / test split.
    pub split: SplitConfig,
    /// Replace an existing output directory.
    pub overwrite: bool,
    /// Leave out takes that fail (listed in the report) instead of failing;
    /// a [`DataError::Cancelled`] (the caller's stop) still fails the import.
    pub skip_bad_takes: bool,
    /// Takes imported at once (0 = one per core). The output is the same
    /// for any number; without `skip_bad_takes` the error reported is the
    /// first failing take's in take order.
    pub threads: usize,
    /// The channel of each avatar WAV that is the avatar's voice (0-based),
    /// for takes whose manifest entry names none ([`Take::avatar_wav_channel`]);
    /// `None`: the mean of all channels.
    pub avatar_channel: Option<u16>,
    /// The same for the interlocutor's WAVs.
    pub human_channel: Option<u16>,
}

impl ImportOptions {
    /// Defaults: 90 fps, automatic joint map, centimetres, 0.25 s tolerance,
    /// split 80/10/10 with seed 0, strict.
    pub fn new(source: ImportSource, output: impl Into<PathBuf>) -> Self {
        ImportOptions {
            source,
            output: output.into(),
            fps: 90.0,
            joint_map: MapChoice::Auto,
            cm_per_unit: 1.0,
            length_tolerance: 0.25,
            split: SplitConfig::default(),
            overwrite: false,
            skip_bad_takes: false,
            threads: 0,
            avatar_channel: None,
            human_channel: None,
        }
    }

    fn check(&self) -> Result<(), DataError> {
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(DataError::config(format!("fps {} must be a positive number", self.fps)));
        }
        if !(self.length_tolerance.is_finite() && self.length_tolerance >= 0.0) {
            return Err(DataError::config(format!(
                "length tolerance {} must be a non-negative number",
                self.length_tolerance
            )));
        }
        if !(self.cm_per_unit.is_finite() && self.cm_per_unit > 0.0) {
            return Err(DataError::config(format!("cm_per_unit {} must be a positive number", self.cm_per_unit)));
        }
        Ok(())
    }
}

/// What was imported for one take.
#[derive(Debug, Clone, PartialEq)]
pub struct SessionSummary {
    /// The take's name.
    pub name: String,
    /// Frames `T`.
    pub frames: usize,
    /// `T / fps` seconds.
    pub seconds: f64,
    /// Joint map used for the avatar's BVH.
    pub avatar_map: String,
    /// Joint map used for the interlocutor's BVH.
    pub human_map: String,
    /// Number of ground-truth events (0 without an events file).
    pub events: usize,
    /// The take's WAVs whose data chunk claims more bytes than the file
    /// holds (a recording cut off, say): each is read to the end of the file
    /// and the take imported, and the caller should say so.
    pub truncated_wavs: Vec<PathBuf>,
    /// The take's BVH files whose skeleton is not the size of a person or
    /// not +Y up (see [`OddSkeleton`]): each is imported as it is, and the
    /// caller should say so.
    pub odd_skeletons: Vec<OddSkeleton>,
    /// The take's WAVs of more than one channel that were read whole (no
    /// channel named for them), with their channel count, for the caller's
    /// information: the features are those of the mean of the channels
    /// ([`crate::wav::decode_mono`], used by the log-energy features and
    /// the player, averages them as dram-audio's
    /// [`dram_audio::Wav::mix_to_mono`] does, and a featurizer should too,
    /// as the CLI's eGeMAPS features do).
    pub multichannel_wavs: Vec<(PathBuf, u16)>,
}

/// Spine-to-head-top distances (cm) of a human upper body, generously (an
/// adult's is about 70, a small child's over 40): a mapped skeleton outside
/// them was read at the wrong `cm_per_unit` (0.7 cm for a file in metres,
/// 28 for one in inches, 700 for one in millimetres).
pub const UPPER_BODY_CM: std::ops::RangeInclusive<f64> = 35.0..=300.0;

/// The largest angle (degrees) between +Y and the line from the spine to the
/// top of the head of a person sitting or standing; past it the file is
/// likely Z-up without a root correction (90 degrees).
pub const MAX_TILT_DEG: f64 = 60.0;

/// A BVH whose mapped skeleton, in its first frame, is not the size of a
/// human upper body ([`UPPER_BODY_CM`]) or leans more than [`MAX_TILT_DEG`]
/// from +Y.
#[derive(Debug, Clone, PartialEq)]
pub struct OddSkeleton {
    /// The BVH file.
    pub bvh: PathBuf,
    /// The distance from the spine to the top of the head in the first
    /// frame, cm (file units times `cm_per_unit`).
    pub upper_body_cm: f64,
    /// The angle between +Y and that line, degrees.
    pub tilt_deg: f64,
    /// The `cm_per_unit` the file was read with.
    pub cm_per_unit: f64,
}

impl OddSkeleton {
    /// Measures the first frame of `poses` (`[T, 48]`) on `map`'s skeleton;
    /// `None` if it looks like a person (or there is no frame).
    fn check(bvh: &Path, map: &ResolvedMap, poses: &[f32], cm_per_unit: f64) -> Option<OddSkeleton> {
        let pts = positions(&map.skeleton, poses.get(..48)?).ok()?;
        // Joint 3 is the head, its point the top of the head; the spine's
        // origin is the model origin.
        let head = pts[3];
        let upper_body_cm = crate::quat::norm3(head);
        let tilt_deg =
            if upper_body_cm > 0.0 { (head[1] / upper_body_cm).clamp(-1.0, 1.0).acos().to_degrees() } else { 0.0 };
        let odd = OddSkeleton { bvh: bvh.to_path_buf(), upper_body_cm, tilt_deg, cm_per_unit };
        (odd.wrong_size() || odd.not_y_up()).then_some(odd)
    }

    /// The size is outside [`UPPER_BODY_CM`].
    pub fn wrong_size(&self) -> bool {
        !UPPER_BODY_CM.contains(&self.upper_body_cm)
    }

    /// The tilt is over [`MAX_TILT_DEG`].
    pub fn not_y_up(&self) -> bool {
        self.tilt_deg > MAX_TILT_DEG
    }

    /// What is odd and what to do, naming the file; `option` is how the
    /// caller spells the `cm_per_unit` setting (`--cm-per-unit` for `dram
    /// import`).
    pub fn describe(&self, option: &str) -> String {
        let mut parts = Vec::new();
        if self.wrong_size() {
            parts.push(format!(
                "its skeleton measures {:.3} cm from the spine to the top of the head at {option} {} (a person's is {} to {} cm); set {option} (100 for a file in metres, 0.1 for millimetres, 2.54 for inches)",
                self.upper_body_cm,
                self.cm_per_unit,
                UPPER_BODY_CM.start(),
                UPPER_BODY_CM.end()
            ));
        }
        if self.not_y_up() {
            parts.push(format!(
                "the line from its spine to the top of its head is {:.0} degrees from +Y in the first frame (more than {MAX_TILT_DEG}): likely a Z-up file without a root correction; the model takes +Y as up: export it Y-up, or with the root rotated by -90 degrees about X",
                self.tilt_deg
            ));
        }
        format!("{}: {}; imported as it is", self.bvh.display(), parts.join("; "))
    }
}

/// The result of an import.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportReport {
    /// The output directory.
    pub output: PathBuf,
    /// Imported sessions, in name order.
    pub sessions: Vec<SessionSummary>,
    /// Takes left out with `skip_bad_takes`, with their errors.
    pub skipped: Vec<(String, String)>,
    /// The split written to `split.json`.
    pub split: Split,
    /// The audio features of every session.
    pub audio_features: AudioFeatureInfo,
}

/// One person's motion on the model clock.
struct Person {
    bvh_path: PathBuf,
    wav_path: PathBuf,
    map: ResolvedMap,
    poses: Vec<f32>,
    bvh_fps: f64,
    bvh_seconds: f64,
    wav_seconds: f64,
    /// The WAV's data chunk claims more bytes than the file holds (it is
    /// read to the end of the file).
    wav_truncated: bool,
    /// The skeleton is not the size of a person or not +Y up.
    odd: Option<OddSkeleton>,
    /// Channels in the WAV.
    wav_channels: u16,
    /// The channel that is this person's voice (`None`: all, averaged).
    wav_channel: Option<u16>,
}

fn load_person(
    bvh_path: &Path,
    wav_path: &Path,
    wav_channel: Option<u16>,
    opts: &ImportOptions,
) -> Result<Person, DataError> {
    let b: Bvh = bvh::read(bvh_path)?;
    let map = resolve(&b, &opts.joint_map, opts.cm_per_unit).map_err(|e| e.at(bvh_path))?;
    let raw = map.model_poses(&b).map_err(|e| e.at(bvh_path))?;
    let odd = OddSkeleton::check(bvh_path, &map, &raw, opts.cm_per_unit);
    // The lengths are compared before resampling, which sizes its output
    // from the BVH's frame time.
    let info = read_info(wav_path)?;
    if let Some(c) = wav_channel
        && c >= info.channels
    {
        // dram-audio's error, word for word.
        let e = dram_audio::AudioError::ChannelOutOfRange { channel: c, channels: info.channels };
        return Err(DataError::invalid_at(wav_path, e.to_string()));
    }
    let (bvh_seconds, wav_seconds) = (b.duration(), info.duration());
    if (bvh_seconds - wav_seconds).abs() > opts.length_tolerance {
        return Err(DataError::invalid_at(
            bvh_path,
            format!(
                "lasts {bvh_seconds:.3} s but its WAV {} lasts {wav_seconds:.3} s (tolerance {} s)",
                wav_path.display(),
                opts.length_tolerance
            ),
        ));
    }
    let poses = resample_poses(&raw, 12, b.fps(), opts.fps).map_err(|e| e.at(bvh_path))?;
    Ok(Person {
        bvh_path: bvh_path.to_path_buf(),
        wav_path: wav_path.to_path_buf(),
        map,
        poses,
        bvh_fps: b.fps(),
        bvh_seconds,
        wav_seconds,
        wav_truncated: info.data_truncated,
        odd,
        wav_channels: info.channels,
        wav_channel,
    })
}

fn features(p: &Person, f: &dyn AudioFeaturizer, fps: f64, frames: usize) -> Result<Array2, DataError> {
    let (wav, dim) = (p.wav_path.as_path(), f.dim());
    let v = f.features(wav, p.wav_channel, fps, frames)?;
    if v.len() != frames * dim {
        return Err(DataError::invalid_at(
            wav,
            format!("featurizer '{}' returned {} values, expected {frames} frames x {dim}", f.name(), v.len()),
        ));
    }
    if let Some(k) = v.iter().position(|x| !x.is_finite()) {
        return Err(DataError::invalid_at(
            wav,
            format!("featurizer '{}': frame {}, feature {} is not finite", f.name(), k / dim, k % dim),
        ));
    }
    Array2::new(frames, dim, v)
}

fn path_str(p: &Path) -> String {
    p.display().to_string()
}

/// Refuses a take whose two people would hear the same audio: one WAV named
/// for both with the same channel, or with none (the mean of its channels is
/// then both people's voice, and the model could not tell who speaks).
fn refuse_one_voice_for_both(take: &Take, avatar: Option<u16>, human: Option<u16>) -> Result<(), DataError> {
    let same_file = take.avatar_wav == take.human_wav
        || matches!(
            (std::fs::canonicalize(&take.avatar_wav), std::fs::canonicalize(&take.human_wav)),
            (Ok(a), Ok(h)) if a == h
        );
    if !same_file || avatar != human {
        return Ok(());
    }
    let which = match avatar {
        Some(c) => format!("channel {c} of this one WAV"),
        None => "the mean of all channels of this one WAV".into(),
    };
    Err(DataError::invalid_at(
        &take.avatar_wav,
        format!(
            "take '{}': the avatar's and the interlocutor's voice would both be {which}, so both people would get the same audio features; \
             name each person's channel (avatar_wav_channel and human_wav_channel in a manifest, or --avatar-channel and --human-channel)",
            take.name
        ),
    ))
}

/// Imports one take into a feature session in memory.
pub fn import_take(
    take: &Take,
    opts: &ImportOptions,
    featurizer: &dyn AudioFeaturizer,
) -> Result<FeatureSession, DataError> {
    opts.check()?;
    let (ac, hc) = (take.avatar_wav_channel.or(opts.avatar_channel), take.human_wav_channel.or(opts.human_channel));
    refuse_one_voice_for_both(take, ac, hc)?;
    let a = load_person(&take.avatar_bvh, &take.avatar_wav, ac, opts)?;
    let h = load_person(&take.human_bvh, &take.human_wav, hc, opts)?;
    if (a.bvh_seconds - h.bvh_seconds).abs() > opts.length_tolerance {
        return Err(DataError::invalid_at(
            &take.avatar_bvh,
            format!(
                "lasts {:.3} s but the interlocutor's {} lasts {:.3} s: the two people must be recorded together (tolerance {} s)",
                a.bvh_seconds,
                take.human_bvh.display(),
                h.bvh_seconds,
                opts.length_tolerance
            ),
        ));
    }
    let wav_frames = |s: f64| (s * opts.fps + 1e-6).floor() as usize;
    let t = (a.poses.len() / 48).min(h.poses.len() / 48).min(wav_frames(a.wav_seconds)).min(wav_frames(h.wav_seconds));
    if t < 2 {
        return Err(DataError::invalid_at(
            &take.avatar_bvh,
            format!("take '{}' is {t} frames long at {} fps; a session needs at least 2", take.name, opts.fps),
        ));
    }
    let avatar_audio = features(&a, featurizer, opts.fps, t)?;
    let human_audio = features(&h, featurizer, opts.fps, t)?;
    let events = match &take.events {
        Some(p) => Some(events::read(p)?),
        None => None,
    };
    let mut meta = SessionMeta::new(opts.fps, MODEL_JOINTS.iter().map(|s| s.to_string()).collect());
    meta.take = Some(take.name.clone());
    meta.skeleton = Some(a.map.skeleton.clone());
    meta.human_skeleton = Some(h.map.skeleton.clone());
    meta.audio_features = Some(AudioFeatureInfo {
        name: featurizer.name().to_string(),
        dim: featurizer.dim(),
        names: featurizer.feature_names(),
    });
    let person_json = |p: &Person| -> Value {
        let mut v = json!({
            "bvh": path_str(&p.bvh_path),
            "wav": path_str(&p.wav_path),
            "joint_map": p.map.map_name,
            "source_joints": p.map.source_names,
            "bvh_fps": p.bvh_fps,
            "bvh_seconds": p.bvh_seconds,
            "wav_seconds": p.wav_seconds,
        });
        if p.wav_truncated {
            v["wav_truncated"] = Value::Bool(true);
        }
        if let Some(o) = &p.odd {
            v["odd_skeleton"] = json!({"upper_body_cm": o.upper_body_cm, "tilt_deg": o.tilt_deg});
        }
        if p.wav_channels > 1 {
            v["wav_channels"] = p.wav_channels.into();
        }
        if let Some(c) = p.wav_channel {
            v["wav_channel"] = c.into();
        }
        v
    };
    meta.extra.insert(
        "source".into(),
        json!({
            "avatar": person_json(&a),
            "human": person_json(&h),
            "events": take.events.as_deref().map(path_str),
            "cm_per_unit": opts.cm_per_unit,
        }),
    );
    let s = FeatureSession {
        avatar_pose: Array2::new(t, 48, a.poses[..t * 48].to_vec())?,
        human_pose: Array2::new(t, 48, h.poses[..t * 48].to_vec())?,
        avatar_audio,
        human_audio,
        meta,
        events,
    };
    s.validate(None).map_err(|e| e.at(&take.avatar_bvh))?;
    Ok(s)
}

/// One imported take: its summary and its avatar skeleton.
type TakeDone = (SessionSummary, Option<crate::skeleton::Skeleton>);

/// Imports one take into `sessions_dir/<take>`.
fn import_one(
    take: &Take,
    sessions_dir: &Path,
    opts: &ImportOptions,
    featurizer: &dyn AudioFeaturizer,
) -> Result<TakeDone, DataError> {
    let s = import_take(take, opts, featurizer)?;
    let dir = sessions_dir.join(&take.name);
    std::fs::create_dir(&dir).map_err(|e| DataError::io(&dir, e))?;
    if let Err(e) = write_files(&dir, &s) {
        // Never half a session: with `skip_bad_takes` the staging directory
        // is still committed, so a take whose files could not all be written
        // leaves nothing behind (best effort; the error is the write's).
        let _ = std::fs::remove_dir_all(&dir);
        return Err(e);
    }
    let src = s.meta.extra.get("source");
    let map_of = |who: &str| src.and_then(|v| v[who]["joint_map"].as_str()).unwrap_or("").to_string();
    let summary = SessionSummary {
        name: take.name.clone(),
        frames: s.frames(),
        seconds: s.frames() as f64 / opts.fps,
        avatar_map: map_of("avatar"),
        human_map: map_of("human"),
        events: s.events.as_ref().map(|e| e.events.len()).unwrap_or(0),
        truncated_wavs: [(&take.avatar_wav, "avatar"), (&take.human_wav, "human")]
            .into_iter()
            .filter(|(_, who)| src.and_then(|v| v[*who]["wav_truncated"].as_bool()) == Some(true))
            .map(|(w, _)| w.clone())
            .collect(),
        odd_skeletons: [(&take.avatar_bvh, "avatar"), (&take.human_bvh, "human")]
            .into_iter()
            .filter_map(|(b, who)| {
                let o = src.map(|v| &v[who]["odd_skeleton"])?;
                Some(OddSkeleton {
                    bvh: b.clone(),
                    upper_body_cm: o["upper_body_cm"].as_f64()?,
                    tilt_deg: o["tilt_deg"].as_f64()?,
                    cm_per_unit: opts.cm_per_unit,
                })
            })
            .collect(),
        multichannel_wavs: [(&take.avatar_wav, "avatar"), (&take.human_wav, "human")]
            .into_iter()
            .filter_map(|(w, who)| {
                let n = src.and_then(|v| v[who]["wav_channels"].as_u64())?;
                if src.is_some_and(|v| v[who].get("wav_channel").is_some()) {
                    return None;
                }
                Some((w.clone(), u16::try_from(n).ok()?))
            })
            .collect(),
    };
    Ok((summary, s.meta.skeleton))
}

/// Imports every take on `opts.threads` workers, each claiming the next take
/// in order; the results come back in take order. Without
/// `skip_bad_takes`, a failure stops the workers from claiming more takes
/// (those are `None`; every take before the failing one was claimed before
/// it, so the first error in take order is always there).
fn import_all(
    takes: &[Take],
    sessions_dir: &Path,
    opts: &ImportOptions,
    featurizer: &dyn AudioFeaturizer,
) -> Vec<Option<Result<TakeDone, DataError>>> {
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
    let threads =
        if opts.threads == 0 { std::thread::available_parallelism().map_or(1, |n| n.get()) } else { opts.threads };
    let slots: Vec<Mutex<Option<Result<TakeDone, DataError>>>> = takes.iter().map(|_| Mutex::new(None)).collect();
    let (next, stop) = (AtomicUsize::new(0), AtomicBool::new(false));
    let work = || {
        while !stop.load(Ordering::SeqCst) {
            let i = next.fetch_add(1, Ordering::SeqCst);
            let Some(take) = takes.get(i) else { break };
            let r = import_one(take, sessions_dir, opts, featurizer);
            if matches!(r, Err(DataError::Cancelled { .. })) || (r.is_err() && !opts.skip_bad_takes) {
                stop.store(true, Ordering::SeqCst);
            }
            // A poisoned slot can only come from a panic, which the scope re-raises.
            if let Ok(mut slot) = slots[i].lock() {
                *slot = Some(r);
            }
        }
    };
    std::thread::scope(|sc| {
        for _ in 1..threads.min(takes.len()) {
            sc.spawn(work);
        }
        work();
    });
    slots.into_iter().map(|m| m.into_inner().unwrap_or_else(|e| e.into_inner())).collect()
}

/// An output directory that holds an input (a take's file or the
/// manifest) is refused: replacing it (`overwrite`) deleted the recordings
/// the import had just read, and the sessions' sources with them.
fn refuse_output_holding_inputs(opts: &ImportOptions, takes: &[Take]) -> Result<(), DataError> {
    let Ok(out) = opts.output.canonicalize() else {
        return Ok(()); // not there yet: it holds nothing
    };
    let manifest = match &opts.source {
        ImportSource::Manifest(m) => Some(m),
        ImportSource::Directory(_) => None,
    };
    let files = takes
        .iter()
        .flat_map(|t| [&t.avatar_bvh, &t.avatar_wav, &t.human_bvh, &t.human_wav].into_iter().chain(t.events.as_ref()))
        .chain(manifest);
    for f in files {
        if f.canonicalize().is_ok_and(|c| c.starts_with(&out)) {
            return Err(DataError::invalid_at(
                &opts.output,
                format!(
                    "holds the input {}: the import would replace the directory it reads from; choose another output",
                    f.display()
                ),
            ));
        }
    }
    Ok(())
}

/// Imports a whole dataset (see the module documentation).
pub fn import_dataset(opts: &ImportOptions, featurizer: &dyn AudioFeaturizer) -> Result<ImportReport, DataError> {
    opts.check()?;
    if featurizer.dim() == 0 {
        return Err(DataError::config(format!("featurizer '{}' has dimension 0", featurizer.name())));
    }
    let takes = match &opts.source {
        ImportSource::Directory(d) => discover(d)?,
        ImportSource::Manifest(m) => read_manifest(m)?,
    };
    refuse_output_holding_inputs(opts, &takes)?;
    let staging = StagingDir::new(&opts.output, opts.overwrite)?;
    let sessions_dir = staging.path().join("sessions");
    std::fs::create_dir(&sessions_dir).map_err(|e| DataError::io(&sessions_dir, e))?;
    let mut summaries = Vec::new();
    let mut skipped = Vec::new();
    let mut first_skeleton = None;
    for (take, done) in takes.iter().zip(import_all(&takes, &sessions_dir, opts, featurizer)) {
        match done {
            Some(Ok((summary, skeleton))) => {
                if first_skeleton.is_none() {
                    first_skeleton = skeleton;
                }
                summaries.push(summary);
            }
            Some(Err(e)) if opts.skip_bad_takes && !matches!(e, DataError::Cancelled { .. }) => {
                skipped.push((take.name.clone(), e.to_string()))
            }
            Some(Err(e)) => return Err(e),
            // Not started because an earlier take failed (whose error came first).
            None => return Err(DataError::invalid(format!("take {}: import stopped by an earlier error", take.name))),
        }
    }
    if summaries.is_empty() {
        return Err(DataError::invalid(format!(
            "no take could be imported ({})",
            skipped.iter().map(|(n, e)| format!("{n}: {e}")).collect::<Vec<_>>().join("; ")
        )));
    }
    let names: Vec<String> = summaries.iter().map(|s| s.name.clone()).collect();
    let split = make_split(&names, &opts.split)?;
    write_split(&staging.path().join("split.json"), &split)?;
    if let Some(sk) = &first_skeleton {
        let text = serde_json::to_vec_pretty(sk).map_err(|e| DataError::invalid(e.to_string()))?;
        std::fs::write(staging.path().join("skeleton.json"), text)
            .map_err(|e| DataError::io(&staging.path().join("skeleton.json"), e))?;
    }
    let audio_features = AudioFeatureInfo {
        name: featurizer.name().to_string(),
        dim: featurizer.dim(),
        names: featurizer.feature_names(),
    };
    let report_json = json!({
        "fps": opts.fps,
        "audio_features": audio_features,
        "sessions": summaries.iter().map(|s| json!({
            "name": s.name, "frames": s.frames, "seconds": s.seconds,
            "avatar_map": s.avatar_map, "human_map": s.human_map, "events": s.events,
        })).collect::<Vec<_>>(),
        "skipped": skipped.iter().map(|(n, e)| json!({"name": n, "error": e})).collect::<Vec<_>>(),
    });
    let text = serde_json::to_vec_pretty(&report_json).map_err(|e| DataError::invalid(e.to_string()))?;
    std::fs::write(staging.path().join("import.json"), text)
        .map_err(|e| DataError::io(&staging.path().join("import.json"), e))?;
    staging.commit(opts.overwrite)?;
    Ok(ImportReport { output: opts.output.clone(), sessions: summaries, skipped, split, audio_features })
}
