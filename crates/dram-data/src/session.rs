//! Feature sessions on disk (MODEL.md): a directory holding
//! `avatar_audio.npy [T, a]`, `avatar_pose.npy [T, p]`, `human_audio.npy
//! [T, a]`, `human_pose.npy [T, p]` (all `<f4`, C order, raw values) and
//! `meta.json`, plus `events.json` when ground-truth events are known.
//!
//! `meta.json` holds `fps` and `joints` (MODEL.md) and, written by our
//! import: `take`, `skeleton` (the avatar's, for FK: see
//! [`crate::skeleton::Skeleton`]), `human_skeleton`, `audio_features`
//! (`{"name", "dim", "names"}`), `groups` (Table-1 group of each joint) and
//! `source` (the files and joint maps it came from). Readers ignore keys they
//! do not know, and [`SessionMeta::extra`] keeps them for rewriting.
//!
//! Sessions are validated on read and before write: the four arrays have the
//! same `T >= 2`, the audio widths agree, the pose width is `4 * joints`,
//! every value is finite and every pose quaternion has unit norm within
//! `1e-3`. Writing builds the directory under a temporary name and renames it.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use crate::atomic::{StagingDir, write_bytes};
use crate::error::{DataError, FileKind};
use crate::events::{self, EventsFile};
use crate::npy::{self, Array2};
use crate::skeleton::{Group, Skeleton};

/// The four array files in MODEL.md order.
pub const ARRAY_FILES: [&str; 4] = ["avatar_audio.npy", "avatar_pose.npy", "human_audio.npy", "human_pose.npy"];

/// Describes the audio features of a session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AudioFeatureInfo {
    /// The featurizer's name.
    pub name: String,
    /// Feature dimension `a`.
    pub dim: usize,
    /// Per-dimension names, when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub names: Option<Vec<String>>,
}

/// `meta.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionMeta {
    /// Frames per second.
    pub fps: f64,
    /// Joint names in pose order.
    pub joints: Vec<String>,
    /// The take's name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub take: Option<String>,
    /// The avatar's skeleton (for FK and metrics).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub skeleton: Option<Skeleton>,
    /// The interlocutor's skeleton.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub human_skeleton: Option<Skeleton>,
    /// The audio features.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub audio_features: Option<AudioFeatureInfo>,
    /// Keys this version does not know, kept as they were.
    #[serde(flatten)]
    pub extra: Map<String, Value>,
}

impl SessionMeta {
    /// Metadata with only the required keys.
    pub fn new(fps: f64, joints: Vec<String>) -> Self {
        SessionMeta {
            fps,
            joints,
            take: None,
            skeleton: None,
            human_skeleton: None,
            audio_features: None,
            extra: Map::new(),
        }
    }
}

/// One feature session in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureSession {
    /// `x`: the avatar's audio features `[T, a]`.
    pub avatar_audio: Array2,
    /// `y`: the avatar's pose `[T, p]`.
    pub avatar_pose: Array2,
    /// `xh`: the interlocutor's audio features `[T, a]`.
    pub human_audio: Array2,
    /// `yh`: the interlocutor's pose `[T, p]`.
    pub human_pose: Array2,
    /// `meta.json`.
    pub meta: SessionMeta,
    /// `events.json`, when present.
    pub events: Option<EventsFile>,
}

impl FeatureSession {
    /// Number of frames `T`.
    pub fn frames(&self) -> usize {
        self.avatar_pose.rows
    }

    /// The arrays with their file names, in MODEL.md order.
    pub fn arrays(&self) -> [(&'static str, &Array2); 4] {
        [
            (ARRAY_FILES[0], &self.avatar_audio),
            (ARRAY_FILES[1], &self.avatar_pose),
            (ARRAY_FILES[2], &self.human_audio),
            (ARRAY_FILES[3], &self.human_pose),
        ]
    }

    /// Checks the rules of the module documentation; errors name the file
    /// inside `dir` (when given), and the frame and joint or dimension.
    pub fn validate(&self, dir: Option<&Path>) -> Result<(), DataError> {
        let dims = self.arrays().map(|(name, arr)| (name, arr.rows, arr.cols));
        check_layout(&self.meta, dims, dir)?;
        for (name, arr) in self.arrays() {
            if arr.data.len() != arr.rows * arr.cols {
                return Err(DataError::Invalid {
                    path: dir.map(|d| d.join(name)),
                    message: "data does not match the shape".into(),
                });
            }
            check_values(&self.meta, name, 0, arr.cols, &arr.data, dir)?;
        }
        if let Some(ev) = &self.events {
            let file = dir.map(|d| d.join("events.json")).unwrap_or_else(|| "events.json".into());
            ev.validate().map_err(|e| e.at(&file))?;
        }
        Ok(())
    }
}

/// The metadata rules and the arrays' shapes (`dims`: file name, rows,
/// columns, in MODEL.md order).
fn check_layout(
    meta: &SessionMeta,
    dims: [(&'static str, usize, usize); 4],
    dir: Option<&Path>,
) -> Result<(), DataError> {
    let fail = |name: &str, m: String| DataError::Invalid { path: dir.map(|d| d.join(name)), message: m };
    if !(meta.fps.is_finite() && meta.fps > 0.0) {
        return Err(fail("meta.json", format!("fps {} must be a positive number", meta.fps)));
    }
    if meta.joints.is_empty() {
        return Err(fail("meta.json", "joints is empty".into()));
    }
    for (i, j) in meta.joints.iter().enumerate() {
        if meta.joints[..i].contains(j) {
            return Err(fail("meta.json", format!("joint '{j}' is listed twice")));
        }
    }
    for (key, sk) in [("skeleton", &meta.skeleton), ("human_skeleton", &meta.human_skeleton)] {
        if let Some(s) = sk {
            s.validate().map_err(|e| fail("meta.json", format!("{key}: {e}")))?;
            if s.joints != meta.joints {
                return Err(fail("meta.json", format!("{key} joints differ from joints")));
            }
        }
    }
    let t = dims[1].1;
    if t < 2 {
        return Err(fail(ARRAY_FILES[1], format!("{t} frames; a session needs at least 2")));
    }
    let p = 4 * meta.joints.len();
    let a = dims[0].2;
    if let Some(info) = &meta.audio_features
        && info.dim != a
    {
        return Err(fail("meta.json", format!("audio_features.dim {} but avatar_audio has {a} columns", info.dim)));
    }
    for (name, rows, cols) in dims {
        let want_cols = if name.contains("pose") { p } else { a };
        if rows != t {
            return Err(fail(name, format!("{rows} frames, avatar_pose.npy has {t}")));
        }
        if cols != want_cols {
            let why = if name.contains("pose") {
                format!("4 x {} joints", meta.joints.len())
            } else {
                "the width of avatar_audio.npy".to_string()
            };
            return Err(fail(name, format!("{cols} columns, expected {want_cols} ({why})")));
        }
    }
    Ok(())
}

/// The value rules (finite; unit quaternions in the pose files) on the rows
/// `data [n, cols]` of the file `name`, the first of which is frame `first`.
fn check_values(
    meta: &SessionMeta,
    name: &str,
    first: usize,
    cols: usize,
    data: &[f32],
    dir: Option<&Path>,
) -> Result<(), DataError> {
    let fail = |m: String| DataError::Invalid { path: dir.map(|d| d.join(name)), message: m };
    if let Some(k) = data.iter().position(|v| !v.is_finite()) {
        return Err(fail(format!(
            "frame {}, column {}: value {} is not finite",
            first + k / cols.max(1),
            k % cols.max(1),
            data[k]
        )));
    }
    if name.contains("pose") {
        for (k, q) in data.chunks_exact(4).enumerate() {
            let n = q.iter().map(|v| (*v as f64) * (*v as f64)).sum::<f64>().sqrt();
            if (n - 1.0).abs() > 1e-3 {
                let (frame, joint) = (first + k / meta.joints.len(), k % meta.joints.len());
                return Err(fail(format!(
                    "frame {frame}, joint '{}': quaternion norm {n:.6}, expected 1",
                    meta.joints[joint]
                )));
            }
        }
    }
    Ok(())
}

fn read_meta(dir: &Path) -> Result<SessionMeta, DataError> {
    let meta_path = dir.join("meta.json");
    let bytes = std::fs::read(&meta_path).map_err(|e| DataError::io(&meta_path, e))?;
    serde_json::from_slice(&bytes).map_err(|e| DataError::Format {
        kind: FileKind::Json,
        path: Some(meta_path.clone()),
        line: Some(e.line()),
        message: e.to_string(),
    })
}

/// A session directory opened for reading frames on demand: `meta.json` is
/// read and the four arrays' headers are checked at open, the frames are read
/// by [`SessionFiles::read_rows`], so memory does not grow with the session
/// (training streams its windows this way). [`SessionFiles::validate_values`]
/// checks every value in one bounded pass, with the same messages as
/// [`read_session`].
#[derive(Debug)]
pub struct SessionFiles {
    /// `meta.json`.
    pub meta: SessionMeta,
    dir: PathBuf,
    arrays: [crate::npy::NpyFile; 4],
}

/// Rows read at a time by [`SessionFiles::validate_values`].
const CHECK_ROWS: usize = 8192;

impl SessionFiles {
    /// Opens `dir`: reads `meta.json` and the arrays' headers, checks the
    /// metadata rules and the shapes (and `events.json`, when present).
    pub fn open(dir: &Path) -> Result<SessionFiles, DataError> {
        let meta = read_meta(dir)?;
        let open = |i: usize| crate::npy::NpyFile::open(&dir.join(ARRAY_FILES[i]));
        let arrays = [open(0)?, open(1)?, open(2)?, open(3)?];
        let dims: [(&'static str, usize, usize); 4] =
            std::array::from_fn(|i| (ARRAY_FILES[i], arrays[i].rows(), arrays[i].cols()));
        check_layout(&meta, dims, Some(dir))?;
        // Checked here, read again on demand (`read_events`): training never
        // needs them, so they are not kept.
        Self::events_of(dir)?;
        Ok(SessionFiles { meta, dir: dir.to_path_buf(), arrays })
    }

    fn events_of(dir: &Path) -> Result<Option<EventsFile>, DataError> {
        let ev_path = dir.join("events.json");
        if !ev_path.exists() {
            return Ok(None);
        }
        let ev = events::read(&ev_path)?;
        ev.validate().map_err(|e| e.at(&ev_path))?;
        Ok(Some(ev))
    }

    /// `events.json`, when present (read and validated again).
    pub fn read_events(&self) -> Result<Option<EventsFile>, DataError> {
        Self::events_of(&self.dir)
    }

    /// The directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Frames `T`.
    pub fn frames(&self) -> usize {
        self.arrays[1].rows()
    }

    /// Columns of array `i` (MODEL.md order: avatar audio, avatar pose, human
    /// audio, human pose).
    pub fn cols(&self, i: usize) -> usize {
        self.arrays.get(i).map_or(0, |a| a.cols())
    }

    /// Reads rows `start..start + n` of array `i` into `out [n, cols(i)]`.
    pub fn read_rows(&self, i: usize, start: usize, n: usize, out: &mut [f32]) -> Result<(), DataError> {
        let a = self.arrays.get(i).ok_or_else(|| DataError::invalid(format!("array {i} of 4 asked for")))?;
        a.read_rows(start, n, out)
    }

    /// Rows `start..end` (clamped to `0..=T`) of the four arrays as a
    /// session with this one's metadata and no events ([`Self::read_events`]
    /// reads them); the values are checked as [`read_session`] checks them.
    /// `read_range(0, 0)` is the session's header: every array's columns,
    /// no rows.
    pub fn read_range(&self, start: usize, end: usize) -> Result<FeatureSession, DataError> {
        let end = end.min(self.frames());
        let start = start.min(end);
        let n = end - start;
        let read = |i: usize| -> Result<Array2, DataError> {
            let cols = self.cols(i);
            let mut data = vec![0.0f32; n * cols];
            self.read_rows(i, start, n, &mut data)?;
            check_values(&self.meta, ARRAY_FILES[i], start, cols, &data, Some(&self.dir))?;
            Ok(Array2 { rows: n, cols, data })
        };
        Ok(FeatureSession {
            avatar_audio: read(0)?,
            avatar_pose: read(1)?,
            human_audio: read(2)?,
            human_pose: read(3)?,
            meta: self.meta.clone(),
            events: None,
        })
    }

    /// Checks every value as [`read_session`] does, reading a bounded number
    /// of rows at a time.
    pub fn validate_values(&self) -> Result<(), DataError> {
        let mut buf = Vec::new();
        for (i, a) in self.arrays.iter().enumerate() {
            let mut r = 0;
            while r < a.rows() {
                let n = CHECK_ROWS.min(a.rows() - r);
                buf.resize(n * a.cols(), 0.0);
                a.read_rows(r, n, &mut buf)?;
                check_values(&self.meta, ARRAY_FILES[i], r, a.cols(), &buf, Some(&self.dir))?;
                r += n;
            }
        }
        Ok(())
    }
}

/// Reads and validates a session directory.
pub fn read_session(dir: &Path) -> Result<FeatureSession, DataError> {
    let meta = read_meta(dir)?;
    let arr = |i: usize| npy::read(&dir.join(ARRAY_FILES[i]));
    let ev_path = dir.join("events.json");
    let events = if ev_path.exists() { Some(events::read(&ev_path)?) } else { None };
    let s = FeatureSession {
        avatar_audio: arr(0)?,
        avatar_pose: arr(1)?,
        human_audio: arr(2)?,
        human_pose: arr(3)?,
        meta,
        events,
    };
    s.validate(Some(dir))?;
    Ok(s)
}

/// Writes the session's files into an existing, empty directory (no
/// validation; used while staging).
pub(crate) fn write_files(dir: &Path, s: &FeatureSession) -> Result<(), DataError> {
    for (name, a) in s.arrays() {
        npy::write(&dir.join(name), a)?;
    }
    let mut meta = serde_json::to_value(&s.meta).map_err(|e| DataError::invalid(e.to_string()))?;
    if let Some(obj) = meta.as_object_mut()
        && !obj.contains_key("groups")
    {
        let groups: Vec<Value> = s
            .meta
            .joints
            .iter()
            .map(|j| Group::of_joint(j).map(|g| Value::from(g.name())).unwrap_or(Value::Null))
            .collect();
        obj.insert("groups".into(), Value::Array(groups));
    }
    let text = serde_json::to_vec_pretty(&meta).map_err(|e| DataError::invalid(e.to_string()))?;
    write_bytes(&dir.join("meta.json"), &text)?;
    if let Some(ev) = &s.events {
        events::write(&dir.join("events.json"), ev)?;
    }
    Ok(())
}

/// Validates `s` and writes it as the directory `dir`, atomically. An
/// existing non-empty `dir` is an error unless `overwrite` is set.
pub fn write_session(dir: &Path, s: &FeatureSession, overwrite: bool) -> Result<(), DataError> {
    s.validate(Some(dir))?;
    let staging = StagingDir::new(dir, overwrite)?;
    write_files(staging.path(), s)?;
    staging.commit(overwrite)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::MODEL_JOINTS;

    pub(crate) fn sample(t: usize, a: usize) -> FeatureSession {
        let joints: Vec<String> = MODEL_JOINTS.iter().map(|s| s.to_string()).collect();
        let pose: Vec<f32> = (0..t * 12).flat_map(|_| [1.0f32, 0.0, 0.0, 0.0]).collect();
        let audio: Vec<f32> = (0..t * a).map(|i| i as f32 * 0.5).collect();
        let mut meta = SessionMeta::new(90.0, joints);
        meta.skeleton = Some(Skeleton::reference());
        meta.take = Some("take1".into());
        FeatureSession {
            avatar_audio: Array2::new(t, a, audio.clone()).unwrap(),
            avatar_pose: Array2::new(t, 48, pose.clone()).unwrap(),
            human_audio: Array2::new(t, a, audio).unwrap(),
            human_pose: Array2::new(t, 48, pose).unwrap(),
            meta,
            events: None,
        }
    }

    #[test]
    fn write_read_round_trip_keeps_unknown_keys() {
        let d = tempfile::tempdir().unwrap();
        let dir = d.path().join("s1");
        let mut s = sample(5, 3);
        s.meta.extra.insert("custom".into(), Value::from(7));
        write_session(&dir, &s, false).unwrap();
        let meta: Value = serde_json::from_slice(&std::fs::read(dir.join("meta.json")).unwrap()).unwrap();
        assert_eq!(meta["groups"][0], "Torso");
        assert_eq!(meta["fps"], 90.0);
        let back = read_session(&dir).unwrap();
        assert_eq!(back.avatar_audio, s.avatar_audio);
        assert_eq!(back.meta.extra["custom"], 7);
        assert_eq!(back.meta.skeleton, s.meta.skeleton);
        assert!(write_session(&dir, &s, false).is_err());
        write_session(&dir, &s, true).unwrap();
    }

    #[test]
    fn validation_errors_name_file_frame_and_joint() {
        let dir = Path::new("sess");
        let mut s = sample(4, 2);
        s.human_pose.data[4 * 12 * 2 + 4 * 3] = 0.5;
        let e = s.validate(Some(dir)).unwrap_err().to_string();
        assert!(e.contains("human_pose.npy") && e.contains("frame 2") && e.contains("'head'"), "{e}");
        let mut s = sample(4, 2);
        s.avatar_audio.data[3] = f32::NAN;
        let e = s.validate(Some(dir)).unwrap_err().to_string();
        assert!(e.contains("avatar_audio.npy") && e.contains("frame 1, column 1"), "{e}");
        let mut s = sample(4, 2);
        s.human_audio = Array2::zeros(3, 2);
        assert!(s.validate(Some(dir)).unwrap_err().to_string().contains("human_audio.npy"));
        let mut s = sample(4, 2);
        s.human_audio = Array2::zeros(4, 3);
        assert!(s.validate(Some(dir)).unwrap_err().to_string().contains("3 columns"));
        let mut s = sample(1, 2);
        assert!(s.validate(None).is_err());
        s = sample(4, 2);
        s.meta.fps = 0.0;
        assert!(s.validate(Some(dir)).unwrap_err().to_string().contains("meta.json"));
    }

    #[test]
    fn read_errors_name_the_file_and_leave_no_partial_dir() {
        let d = tempfile::tempdir().unwrap();
        let dir = d.path().join("s");
        write_session(&dir, &sample(3, 2), false).unwrap();
        std::fs::write(dir.join("human_pose.npy"), b"\x93NUMPY junk").unwrap();
        let e = read_session(&dir).unwrap_err().to_string();
        assert!(e.contains("human_pose.npy"), "{e}");
        std::fs::write(dir.join("meta.json"), b"{\"fps\": 90}").unwrap();
        let e = read_session(&dir).unwrap_err().to_string();
        assert!(e.contains("meta.json") && e.contains("joints"), "{e}");
        // A session that fails validation is never written.
        let mut bad = sample(3, 2);
        bad.avatar_pose.data[0] = f32::NAN;
        let target = d.path().join("never");
        assert!(write_session(&target, &bad, false).is_err());
        assert!(!target.exists());
        let left: Vec<_> = std::fs::read_dir(d.path()).unwrap().collect();
        assert_eq!(left.len(), 1);
    }

    #[test]
    fn opened_files_read_the_same_frames_and_find_the_same_faults() {
        let d = tempfile::tempdir().unwrap();
        let dir = d.path().join("s");
        let mut s = sample(CHECK_ROWS + 10, 3);
        s.events = Some(
            serde_json::from_str(
                r#"{"version": 1, "take": "take1", "duration": 100.0,
                    "persons": {"main-agent": "a", "interloctr": "b"},
                    "events": [{"time": 1.5, "end": 2.0, "person": "main-agent", "type": "nod",
                                "cause": "interlocutor", "cause_time": 1.2, "joints": ["head"]}]}"#,
            )
            .unwrap(),
        );
        write_session(&dir, &s, false).unwrap();
        let f = SessionFiles::open(&dir).unwrap();
        assert_eq!((f.frames(), f.cols(0), f.cols(1)), (CHECK_ROWS + 10, 3, 48));
        assert_eq!(f.read_events().unwrap(), s.events);
        f.validate_values().unwrap();
        let mut out = vec![0.0f32; 5 * 3];
        f.read_rows(2, CHECK_ROWS + 2, 5, &mut out).unwrap();
        assert_eq!(out, s.human_audio.data[(CHECK_ROWS + 2) * 3..(CHECK_ROWS + 7) * 3]);
        // Ranges of rows: the same values, the same metadata and events; the header has no rows.
        let r = f.read_range(CHECK_ROWS - 1, CHECK_ROWS + 4).unwrap();
        for ((name, got), (_, all)) in r.arrays().into_iter().zip(s.arrays()) {
            assert_eq!((got.rows, got.cols), (5, all.cols), "{name}");
            assert_eq!(got.data, all.data[(CHECK_ROWS - 1) * all.cols..(CHECK_ROWS + 4) * all.cols], "{name}");
        }
        let whole = read_session(&dir).unwrap();
        assert_eq!((&r.meta, &r.events, f.read_events().unwrap()), (&whole.meta, &None, whole.events));
        let h = f.read_range(0, 0).unwrap();
        assert_eq!((h.frames(), h.avatar_audio.cols, h.human_pose.cols), (0, 3, 48));
        assert_eq!(f.read_range(CHECK_ROWS + 8, usize::MAX).unwrap().frames(), 2);
        // A fault in the second chunk: the same message as reading it whole.
        for (file, patch) in [("avatar_audio.npy", 0usize), ("human_pose.npy", 3)] {
            let mut bad = s.clone();
            let arr = if patch == 0 { &mut bad.avatar_audio } else { &mut bad.human_pose };
            let k = (CHECK_ROWS + 4) * arr.cols + 1 + patch;
            arr.data[k] = if patch == 0 { f32::INFINITY } else { 0.5 };
            crate::npy::write(&dir.join(file), arr).unwrap();
            let want = read_session(&dir).unwrap_err().to_string();
            let got = SessionFiles::open(&dir).unwrap().validate_values().unwrap_err().to_string();
            assert_eq!(got, want);
            assert!(got.contains(file) && got.contains(&format!("frame {}", CHECK_ROWS + 4)), "{got}");
            crate::npy::write(&dir.join(file), if patch == 0 { &s.avatar_audio } else { &s.human_pose }).unwrap();
        }
        // Shape faults are found at open.
        crate::npy::write(&dir.join("human_audio.npy"), &Array2::zeros(4, 3)).unwrap();
        let e = SessionFiles::open(&dir).unwrap_err().to_string();
        assert!(e.contains("human_audio.npy") && e.contains("4 frames"), "{e}");
    }
}
