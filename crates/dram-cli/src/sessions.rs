//! Finding and loading feature sessions named on the command line.
//!
//! A path may be a session directory (it holds `meta.json` and the four
//! `.npy` arrays), or a dataset directory: the output of `dram import` (its
//! `sessions/` sub-directory and `split.json`) or any directory whose
//! sub-directories are sessions.

use dram_data::session::{FeatureSession, SessionFiles, read_session};
use dram_data::split::{Split, read_split};
use dram_model::SessionStreams;
use std::path::{Path, PathBuf};

/// A session loaded from disk.
pub(crate) struct Loaded {
    pub(crate) name: String,
    pub(crate) dir: PathBuf,
    pub(crate) s: FeatureSession,
}

impl Loaded {
    pub(crate) fn streams(&self) -> SessionStreams<'_> {
        SessionStreams {
            frames: self.s.frames(),
            avatar_audio: &self.s.avatar_audio.data,
            avatar_pose: &self.s.avatar_pose.data,
            human_audio: &self.s.human_audio.data,
            human_pose: &self.s.human_pose.data,
        }
    }
}

/// A session opened for streaming: its metadata and array headers are read,
/// its frames are read on demand (training reads its windows this way, so
/// memory does not grow with the corpus).
pub(crate) struct Opened {
    pub(crate) name: String,
    pub(crate) dir: PathBuf,
    pub(crate) f: SessionFiles,
}

/// Opened sessions as the evaluation reads them: a session, a drift window
/// or a probe clip at a time (see [`dram_eval::SessionSource`]). Holds each
/// session's header: metadata, events, the arrays' columns, no rows.
pub(crate) struct EvalSessions<'a> {
    sessions: Vec<&'a Opened>,
    headers: Vec<FeatureSession>,
}

impl<'a> EvalSessions<'a> {
    pub(crate) fn new(sessions: &[&'a Opened]) -> Result<EvalSessions<'a>, String> {
        let headers = sessions
            .iter()
            .map(|o| {
                let mut h = o.f.read_range(0, 0).map_err(|e| e.to_string())?;
                h.events = o.f.read_events().map_err(|e| e.to_string())?;
                Ok(h)
            })
            .collect::<Result<_, String>>()?;
        Ok(EvalSessions { sessions: sessions.to_vec(), headers })
    }

    /// Each session's name and frame count, in order.
    pub(crate) fn names_and_frames(&self) -> Vec<(&str, usize)> {
        self.sessions.iter().map(|o| (o.name.as_str(), o.f.frames())).collect()
    }

    /// Whether any session has events (ground truth for the reaction score).
    pub(crate) fn has_events(&self) -> bool {
        self.headers.iter().any(|h| h.events.is_some())
    }
}

impl dram_eval::SessionSource for EvalSessions<'_> {
    fn count(&self) -> usize {
        self.sessions.len()
    }

    fn header(&self, i: usize) -> dram_eval::SessionRef<'_> {
        let o = self.sessions[i];
        dram_eval::SessionRef::header(&o.name, &self.headers[i], o.f.frames())
    }

    fn rows(&self, i: usize, start: usize, end: usize) -> Result<dram_eval::Rows<'_>, dram_eval::EvalError> {
        let o = self.sessions.get(i).ok_or_else(|| dram_eval::EvalError::Mismatch(format!("session {i} asked for")))?;
        let end = end.min(o.f.frames());
        let start = start.min(end);
        let data = o.f.read_range(start, end).map_err(|source| dram_eval::EvalError::Data {
            session: o.name.clone(),
            what: format!("frames {start}..{end}"),
            source,
        })?;
        Ok(dram_eval::Rows::Owned { name: &o.name, data: Box::new(data), offset: start, frames: o.f.frames() })
    }
}

impl dram_train::FrameSource for Opened {
    fn frames(&self) -> usize {
        self.f.frames()
    }

    fn dim(&self, stream: dram_train::Stream) -> usize {
        self.f.cols(stream_index(stream))
    }

    fn read(&self, stream: dram_train::Stream, start: usize, n: usize, out: &mut [f32]) -> Result<(), String> {
        self.f.read_rows(stream_index(stream), start, n, out).map_err(|e| e.to_string())
    }
}

fn stream_index(s: dram_train::Stream) -> usize {
    match s {
        dram_train::Stream::AvatarAudio => 0,
        dram_train::Stream::AvatarPose => 1,
        dram_train::Stream::HumanAudio => 2,
        dram_train::Stream::HumanPose => 3,
    }
}

/// What `split` and `check_consistent` need of a session.
pub(crate) trait Session {
    fn name(&self) -> &str;
    fn dir(&self) -> &Path;
    fn fps(&self) -> f64;
    fn audio_dim(&self) -> usize;
    fn joints(&self) -> &[String];
}

impl Session for Loaded {
    fn name(&self) -> &str {
        &self.name
    }
    fn dir(&self) -> &Path {
        &self.dir
    }
    fn fps(&self) -> f64 {
        self.s.meta.fps
    }
    fn audio_dim(&self) -> usize {
        self.s.avatar_audio.cols
    }
    fn joints(&self) -> &[String] {
        &self.s.meta.joints
    }
}

impl Session for Opened {
    fn name(&self) -> &str {
        &self.name
    }
    fn dir(&self) -> &Path {
        &self.dir
    }
    fn fps(&self) -> f64 {
        self.f.meta.fps
    }
    fn audio_dim(&self) -> usize {
        self.f.cols(0)
    }
    fn joints(&self) -> &[String] {
        &self.f.meta.joints
    }
}

fn session_name(dir: &Path) -> String {
    dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| dir.display().to_string())
}

/// Opens a session for streaming and checks every value (one bounded pass).
pub(crate) fn open(dir: &Path) -> Result<Opened, String> {
    let f = SessionFiles::open(dir).map_err(|e| e.to_string())?;
    f.validate_values().map_err(|e| e.to_string())?;
    Ok(Opened { name: session_name(dir), dir: dir.to_path_buf(), f })
}

fn is_session(dir: &Path) -> bool {
    dir.join("meta.json").is_file() && dir.join("avatar_pose.npy").is_file()
}

/// The session directories under `path`, sorted by name, and the dataset's
/// split file if it has one.
pub(crate) fn find(path: &Path) -> Result<(Vec<PathBuf>, Option<Split>), String> {
    if !path.exists() {
        return Err(format!("{}: no such file or directory", path.display()));
    }
    if is_session(path) {
        return Ok((vec![path.to_path_buf()], None));
    }
    let split = if path.join("split.json").is_file() {
        Some(read_split(&path.join("split.json")).map_err(|e| e.to_string())?)
    } else {
        None
    };
    let root = if path.join("sessions").is_dir() { path.join("sessions") } else { path.to_path_buf() };
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(&root)
        .map_err(|e| format!("{}: {e}", root.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| is_session(p))
        .collect();
    dirs.sort();
    if dirs.is_empty() {
        return Err(format!(
            "{}: no feature sessions here (a session directory holds meta.json and avatar_pose.npy; run `dram import` to make them)",
            path.display()
        ));
    }
    Ok((dirs, split))
}

pub(crate) fn load(dir: &Path) -> Result<Loaded, String> {
    let s = read_session(dir).map_err(|e| e.to_string())?;
    Ok(Loaded { name: session_name(dir), dir: dir.to_path_buf(), s })
}

/// Opens every session named by `paths` for streaming (see [`Opened`]).
pub(crate) fn open_all(paths: &[PathBuf]) -> Result<(Vec<Opened>, Option<Split>), String> {
    gather(paths, open)
}

fn gather<T: Session>(
    paths: &[PathBuf],
    mut get: impl FnMut(&Path) -> Result<T, String>,
) -> Result<(Vec<T>, Option<Split>), String> {
    let mut out = Vec::new();
    let mut split: Option<Split> = None;
    for p in paths {
        let (dirs, sp) = find(p)?;
        for d in dirs {
            out.push(get(&d)?);
        }
        if let Some(sp) = sp {
            split = Some(match split {
                None => sp,
                Some(mut a) => {
                    a.train.extend(sp.train);
                    a.validation.extend(sp.validation);
                    a.test.extend(sp.test);
                    a
                }
            });
        }
    }
    check_unique(&out)?;
    Ok((out, split))
}

/// Session names must be unique (they name sessions in every report).
pub(crate) fn check_unique<T: Session>(sessions: &[T]) -> Result<(), String> {
    let mut names: Vec<&str> = sessions.iter().map(|l| l.name()).collect();
    names.sort();
    if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
        return Err(format!("two sessions are named {:?}; session names must be unique", w[0]));
    }
    Ok(())
}

/// Checks that every session has the same audio dimension, joints and frame rate.
pub(crate) fn check_consistent<T: Session>(sessions: &[T]) -> Result<(), String> {
    let Some(first) = sessions.first() else { return Err("no sessions".into()) };
    for s in &sessions[1..] {
        if s.audio_dim() != first.audio_dim() {
            return Err(format!(
                "{}: audio features have {} dimensions, but {} has {}",
                s.dir().display(),
                s.audio_dim(),
                first.name(),
                first.audio_dim()
            ));
        }
        if s.joints() != first.joints() {
            return Err(format!("{}: its joints differ from those of {}", s.dir().display(), first.name()));
        }
        if (s.fps() - first.fps()).abs() > 1e-9 {
            return Err(format!(
                "{}: {} fps, but {} is at {} fps",
                s.dir().display(),
                s.fps(),
                first.name(),
                first.fps()
            ));
        }
    }
    Ok(())
}

/// Finds a file named in a session's `meta.json` source: as written, or
/// relative to the session directory and its ancestors (import records
/// paths as given on its command line).
pub(crate) fn resolve(dir: &Path, p: &str) -> Option<PathBuf> {
    let path = Path::new(p);
    if path.is_absolute() || path.exists() {
        return path.exists().then(|| path.to_path_buf());
    }
    dir.ancestors().map(|a| a.join(path)).find(|c| c.exists())
}

/// The inputs a session brings (see [`crate::outputs::not_an_input`]): its
/// directory, given as `flag`, and the recordings its `meta.json` source
/// names (the take itself; the player embeds its WAVs).
pub(crate) fn session_inputs(flag: &str, s: &Loaded) -> Vec<crate::outputs::Input> {
    use crate::outputs::Input;
    let mut v = vec![Input::dir(format!("session {flag}"), &s.dir)];
    let source = s.s.meta.extra.get("source");
    for who in ["avatar", "human"] {
        for (key, what) in [("bvh", "BVH"), ("wav", "WAV")] {
            if let Some(f) = source.and_then(|src| src[who][key].as_str()).and_then(|r| resolve(&s.dir, r)) {
                v.push(Input::file(format!("session's recorded {who} {what} (its meta.json source)"), &f));
            }
        }
    }
    v
}

/// An output directory that is a session (it holds `meta.json`) is
/// refused: `dram forecast --out SESSION` replaced its recorded poses.
pub(crate) fn refuse_session_dir(out: &Path) -> Result<(), String> {
    if out.join("meta.json").is_file() {
        return Err(format!(
            "--out {}: is a session directory (it holds meta.json), whose recorded avatar_pose.npy a forecast would replace; choose another output",
            out.display()
        ));
    }
    Ok(())
}
