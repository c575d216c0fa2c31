//! Finding the takes of a dataset: the GENEA 2023 layout, or a manifest file.
//!
//! **Directory layout.** A take `<take>` is the four files
//! `<take>_main-agent.bvh`, `<take>_main-agent.wav`, `<take>_interloctr.bvh`,
//! `<take>_interloctr.wav`, and optionally `<take>_events.json`, anywhere
//! under the dataset directory (so both a flat directory and GENEA's
//! `main-agent/bvh/`, `main-agent/wav/`, `interloctr/...` sub-folders work);
//! files are matched by name. Symbolic links to directories are not followed.
//!
//! **Manifest.** A JSON file naming the files of each take, relative to the
//! manifest's directory:
//! `{"takes": [{"name": "t1", "avatar_bvh": "a/t1.bvh", "avatar_wav": "a/t1.wav", "human_bvh": "h/t1.bvh", "human_wav": "h/t1.wav", "events": "t1_events.json"}]}`
//! (`events` optional). Unknown fields are errors, to catch typos.
//! Two people recorded on the channels of one WAV (a lapel microphone each,
//! on the left and right channel) are one file named twice, with
//! `"avatar_wav_channel": 0, "human_wav_channel": 1` (0-based); without a
//! channel a person's WAV is read as the mean of its channels.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{DataError, FileKind};

/// The files of one take.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Take {
    /// The take's name (also the session directory's name).
    pub name: String,
    /// The avatar's (main agent's) motion.
    pub avatar_bvh: PathBuf,
    /// The avatar's audio.
    pub avatar_wav: PathBuf,
    /// The channel of `avatar_wav` that is the avatar's voice (0-based);
    /// `None`: the mean of all its channels.
    pub avatar_wav_channel: Option<u16>,
    /// The interlocutor's motion.
    pub human_bvh: PathBuf,
    /// The interlocutor's audio.
    pub human_wav: PathBuf,
    /// The channel of `human_wav` that is the interlocutor's voice
    /// (0-based); `None`: the mean of all its channels.
    pub human_wav_channel: Option<u16>,
    /// Ground-truth events, when present.
    pub events: Option<PathBuf>,
}

/// Whether a take name is safe as a directory name.
pub fn valid_take_name(name: &str) -> bool {
    !name.is_empty()
        && name != "."
        && name != ".."
        && !name.starts_with('.')
        && name.chars().all(|c| c.is_ascii_alphanumeric() || "_-.+".contains(c))
}

const SUFFIXES: [&str; 5] =
    ["_main-agent.bvh", "_main-agent.wav", "_interloctr.bvh", "_interloctr.wav", "_events.json"];

/// Finds the takes under `dir` (sorted by name).
pub fn discover(dir: &Path) -> Result<Vec<Take>, DataError> {
    let mut files: BTreeMap<String, PathBuf> = BTreeMap::new();
    let mut stack = vec![(dir.to_path_buf(), 0usize)];
    while let Some((d, depth)) = stack.pop() {
        if depth > 16 {
            return Err(DataError::invalid_at(&d, "directories nested deeper than 16 levels"));
        }
        let rd = std::fs::read_dir(&d).map_err(|e| DataError::io(&d, e))?;
        for entry in rd {
            let entry = entry.map_err(|e| DataError::io(&d, e))?;
            let path = entry.path();
            let ft = entry.file_type().map_err(|e| DataError::io(&path, e))?;
            let name = entry.file_name().to_string_lossy().into_owned();
            if name.starts_with('.') {
                continue;
            }
            if ft.is_dir() {
                stack.push((path, depth + 1));
            } else if SUFFIXES.iter().any(|s| name.ends_with(s))
                && let Some(prev) = files.insert(name.clone(), path.clone())
            {
                return Err(DataError::invalid_at(
                    dir,
                    format!("'{name}' appears twice: {} and {}", prev.display(), path.display()),
                ));
            }
        }
    }
    let mut takes = Vec::new();
    for name in files.keys() {
        let Some(take) = name.strip_suffix("_main-agent.bvh") else { continue };
        let need = |suffix: &str| -> Result<PathBuf, DataError> {
            let f = format!("{take}{suffix}");
            files.get(&f).cloned().ok_or_else(|| DataError::invalid_at(dir, format!("take '{take}' has no '{f}'")))
        };
        if !valid_take_name(take) {
            return Err(DataError::invalid_at(dir, format!("take name '{take}' is not a safe directory name")));
        }
        takes.push(Take {
            name: take.to_string(),
            avatar_bvh: need("_main-agent.bvh")?,
            avatar_wav: need("_main-agent.wav")?,
            avatar_wav_channel: None,
            human_bvh: need("_interloctr.bvh")?,
            human_wav: need("_interloctr.wav")?,
            human_wav_channel: None,
            events: files.get(&format!("{take}_events.json")).cloned(),
        });
    }
    // Files of a person without a main-agent BVH are a half take.
    for name in files.keys() {
        for s in &SUFFIXES[1..4] {
            if let Some(take) = name.strip_suffix(s)
                && !takes.iter().any(|t| t.name == take)
            {
                return Err(DataError::invalid_at(
                    dir,
                    format!("'{name}' belongs to take '{take}', which has no '{take}_main-agent.bvh'"),
                ));
            }
        }
    }
    if takes.is_empty() {
        return Err(DataError::invalid_at(
            dir,
            "no takes found (expected <take>_main-agent.bvh/.wav and <take>_interloctr.bvh/.wav)",
        ));
    }
    Ok(takes)
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ManifestTake {
    name: String,
    avatar_bvh: PathBuf,
    avatar_wav: PathBuf,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    avatar_wav_channel: Option<u16>,
    human_bvh: PathBuf,
    human_wav: PathBuf,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    human_wav_channel: Option<u16>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    events: Option<PathBuf>,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Manifest {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    version: Option<u32>,
    takes: Vec<ManifestTake>,
}

/// Parses a manifest; relative paths are taken relative to `base`.
pub fn parse_manifest(bytes: &[u8], base: &Path) -> Result<Vec<Take>, DataError> {
    let m: Manifest =
        serde_json::from_slice(bytes).map_err(|e| DataError::format(FileKind::Json, Some(e.line()), e.to_string()))?;
    if let Some(v) = m.version
        && v != 1
    {
        return Err(DataError::format(FileKind::Json, None, format!("manifest version {v} (expected 1)")));
    }
    if m.takes.is_empty() {
        return Err(DataError::format(FileKind::Json, None, "manifest lists no takes"));
    }
    let mut out: Vec<Take> = Vec::with_capacity(m.takes.len());
    for (i, t) in m.takes.into_iter().enumerate() {
        if !valid_take_name(&t.name) {
            return Err(DataError::format(
                FileKind::Json,
                None,
                format!("takes[{i}].name '{}' is not a safe directory name (letters, digits, _ - . +)", t.name),
            ));
        }
        if out.iter().any(|o| o.name == t.name) {
            return Err(DataError::format(FileKind::Json, None, format!("takes[{i}].name '{}' appears twice", t.name)));
        }
        let abs = |p: PathBuf| if p.is_absolute() { p } else { base.join(p) };
        out.push(Take {
            name: t.name,
            avatar_bvh: abs(t.avatar_bvh),
            avatar_wav: abs(t.avatar_wav),
            avatar_wav_channel: t.avatar_wav_channel,
            human_bvh: abs(t.human_bvh),
            human_wav: abs(t.human_wav),
            human_wav_channel: t.human_wav_channel,
            events: t.events.map(abs),
        });
    }
    Ok(out)
}

/// Reads a manifest file.
pub fn read_manifest(path: &Path) -> Result<Vec<Take>, DataError> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    let base = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    parse_manifest(&bytes, &base).map_err(|e| e.at(path))
}

/// The manifest JSON for takes whose files are named relative to `base`.
pub fn manifest_json(takes: &[Take], base: &Path) -> Result<Vec<u8>, DataError> {
    let rel = |p: &Path| p.strip_prefix(base).map(Path::to_path_buf).unwrap_or_else(|_| p.to_path_buf());
    let m = Manifest {
        version: Some(1),
        takes: takes
            .iter()
            .map(|t| ManifestTake {
                name: t.name.clone(),
                avatar_bvh: rel(&t.avatar_bvh),
                avatar_wav: rel(&t.avatar_wav),
                avatar_wav_channel: t.avatar_wav_channel,
                human_bvh: rel(&t.human_bvh),
                human_wav: rel(&t.human_wav),
                human_wav_channel: t.human_wav_channel,
                events: t.events.as_deref().map(rel),
            })
            .collect(),
    };
    serde_json::to_vec_pretty(&m).map_err(|e| DataError::invalid(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn touch(p: &Path) {
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, b"").unwrap();
    }

    #[test]
    fn discovers_flat_and_nested_layouts() {
        let d = tempfile::tempdir().unwrap();
        let r = d.path();
        for f in ["a_main-agent.bvh", "a_main-agent.wav", "a_interloctr.bvh", "a_interloctr.wav", "a_events.json"] {
            touch(&r.join(f));
        }
        touch(&r.join("trn/main-agent/bvh/b_main-agent.bvh"));
        touch(&r.join("trn/main-agent/wav/b_main-agent.wav"));
        touch(&r.join("trn/interloctr/bvh/b_interloctr.bvh"));
        touch(&r.join("trn/interloctr/wav/b_interloctr.wav"));
        touch(&r.join("trn/notes.txt"));
        let takes = discover(r).unwrap();
        assert_eq!(takes.len(), 2);
        assert_eq!(takes[0].name, "a");
        assert!(takes[0].events.is_some());
        assert_eq!(takes[1].human_wav, r.join("trn/interloctr/wav/b_interloctr.wav"));
        assert!(takes[1].events.is_none());
        std::fs::remove_file(r.join("trn/interloctr/wav/b_interloctr.wav")).unwrap();
        let e = discover(r).unwrap_err().to_string();
        assert!(e.contains("b_interloctr.wav"), "{e}");
    }

    #[test]
    fn half_takes_duplicates_and_empty_dirs_are_errors() {
        let d = tempfile::tempdir().unwrap();
        assert!(discover(d.path()).unwrap_err().to_string().contains("no takes"));
        touch(&d.path().join("x_interloctr.wav"));
        assert!(discover(d.path()).unwrap_err().to_string().contains("no 'x_main-agent.bvh'"));
        let d = tempfile::tempdir().unwrap();
        touch(&d.path().join("p/a_main-agent.bvh"));
        touch(&d.path().join("q/a_main-agent.bvh"));
        assert!(discover(d.path()).unwrap_err().to_string().contains("appears twice"));
    }

    #[test]
    fn manifest_round_trip_and_errors() {
        let base = Path::new("/data");
        let text = br#"{"takes": [{"name": "t1", "avatar_bvh": "a/t1.bvh", "avatar_wav": "a/t1.wav",
            "human_bvh": "/abs/h.bvh", "human_wav": "h/t1.wav"}]}"#;
        let takes = parse_manifest(text, base).unwrap();
        assert_eq!(takes[0].avatar_bvh, Path::new("/data/a/t1.bvh"));
        assert_eq!(takes[0].human_bvh, Path::new("/abs/h.bvh"));
        assert_eq!((takes[0].avatar_wav_channel, takes[0].human_wav_channel), (None, None));
        let json = manifest_json(&takes, base).unwrap();
        assert_eq!(parse_manifest(&json, base).unwrap(), takes);
        // One stereo WAV, a voice per channel.
        let shared = br#"{"takes": [{"name": "t1", "avatar_bvh": "a.bvh", "avatar_wav": "both.wav",
            "avatar_wav_channel": 0, "human_bvh": "h.bvh", "human_wav": "both.wav", "human_wav_channel": 1}]}"#;
        let takes = parse_manifest(shared, base).unwrap();
        assert_eq!((takes[0].avatar_wav_channel, takes[0].human_wav_channel), (Some(0), Some(1)));
        let json = manifest_json(&takes, base).unwrap();
        assert_eq!(parse_manifest(&json, base).unwrap(), takes);
        let negative = br#"{"takes": [{"name": "t1", "avatar_bvh": "a", "avatar_wav": "b", "avatar_wav_channel": -1,
            "human_bvh": "c", "human_wav": "d"}]}"#;
        let e = parse_manifest(negative, base).unwrap_err().to_string();
        assert!(e.contains("-1"), "{e}");
        let typo = br#"{"takes": [{"name": "t1", "avatar_bvh": "a", "avatar_wav": "b", "human_bvh": "c", "human_wave": "d"}]}"#;
        let e = parse_manifest(typo, base).unwrap_err().to_string();
        assert!(e.contains("human_wave"), "{e}");
        let bad = br#"{"takes": [{"name": "../x", "avatar_bvh": "a", "avatar_wav": "b", "human_bvh": "c", "human_wav": "d"}]}"#;
        assert!(parse_manifest(bad, base).unwrap_err().to_string().contains("safe directory name"));
        assert!(parse_manifest(br#"{"takes": []}"#, base).is_err());
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("m.json");
        std::fs::write(&p, b"{").unwrap();
        assert!(read_manifest(&p).unwrap_err().to_string().contains("m.json"));
    }
}
