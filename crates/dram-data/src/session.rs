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
        let file = |name: &str| -> Option<PathBuf> { dir.map(|d| d.join(name)) };
        let fail = |name: &str, m: String| DataError::Invalid { path: file(name), message: m };
        let meta = &self.meta;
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
        let t = self.avatar_pose.rows;
        if t < 2 {
            return Err(fail(ARRAY_FILES[1], format!("{t} frames; a session needs at least 2")));
        }
        let p = 4 * meta.joints.len();
        let a = self.avatar_audio.cols;
        if let Some(info) = &meta.audio_features
            && info.dim != a
        {
            return Err(fail("meta.json", format!("audio_features.dim {} but avatar_audio has {a} columns", info.dim)));
        }
        for (name, arr) in self.arrays() {
            let want_cols = if name.contains("pose") { p } else { a };
            if arr.rows != t {
                return Err(fail(name, format!("{} frames, avatar_pose.npy has {t}", arr.rows)));
            }
            if arr.cols != want_cols {
                let why = if name.contains("pose") {
                    format!("4 x {} joints", meta.joints.len())
                } else {
                    "the width of avatar_audio.npy".to_string()
                };
                return Err(fail(name, format!("{} columns, expected {want_cols} ({why})", arr.cols)));
            }
            if arr.data.len() != arr.rows * arr.cols {
                return Err(fail(name, "data does not match the shape".into()));
            }
            if let Some(k) = arr.data.iter().position(|v| !v.is_finite()) {
                return Err(fail(
                    name,
                    format!("frame {}, column {}: value {} is not finite", k / arr.cols, k % arr.cols, arr.data[k]),
                ));
            }
            if name.contains("pose") {
                for (k, q) in arr.data.chunks_exact(4).enumerate() {
                    let n = q.iter().map(|v| (*v as f64) * (*v as f64)).sum::<f64>().sqrt();
                    if (n - 1.0).abs() > 1e-3 {
                        let (frame, joint) = (k / meta.joints.len(), k % meta.joints.len());
                        return Err(fail(
                            name,
                            format!(
                                "frame {frame}, joint '{}': quaternion norm {n:.6}, expected 1",
                                meta.joints[joint]
                            ),
                        ));
                    }
                }
            }
        }
        if let Some(ev) = &self.events {
            ev.validate().map_err(|e| e.at(&file("events.json").unwrap_or_else(|| "events.json".into())))?;
        }
        Ok(())
    }
}

/// Reads and validates a session directory.
pub fn read_session(dir: &Path) -> Result<FeatureSession, DataError> {
    let meta_path = dir.join("meta.json");
    let bytes = std::fs::read(&meta_path).map_err(|e| DataError::io(&meta_path, e))?;
    let meta: SessionMeta = serde_json::from_slice(&bytes).map_err(|e| DataError::Format {
        kind: FileKind::Json,
        path: Some(meta_path.clone()),
        line: Some(e.line()),
        message: e.to_string(),
    })?;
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
}
