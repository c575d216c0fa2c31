//! Atomic writes: a file is written to a temporary file in the same directory,
//! flushed to disk and renamed over its target; a directory is built as a temporary sibling
//! and renamed into place, so readers never see half of either. A staging
//! directory that is dropped without being committed is removed.

use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::DataError;

static COUNTER: AtomicU64 = AtomicU64::new(0);

fn parent_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// A sibling path `.<name>.<tag>-<pid>-<n>` next to `path`.
fn sibling(path: &Path, tag: &str) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    parent_of(path).join(format!(".{name}.{tag}-{}-{n}", std::process::id()))
}

/// Writes `path` through a temporary file in the same directory and a rename.
pub(crate) fn write_file<F>(path: &Path, body: F) -> Result<(), DataError>
where
    F: FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
{
    let tmp = sibling(path, "tmp");
    let result = (|| -> std::io::Result<()> {
        let f = File::create(&tmp)?;
        let mut w = BufWriter::with_capacity(1 << 16, f);
        body(&mut w)?;
        // On disk before the rename, so that a power cut leaves the old
        // file or the new one, not a renamed empty one.
        w.into_inner().map_err(|e| e.into_error())?.sync_all()?;
        fs::rename(&tmp, path)?;
        if let Ok(d) = File::open(parent_of(path)) {
            let _ = d.sync_all();
        }
        Ok(())
    })();
    if let Err(e) = result {
        let _ = fs::remove_file(&tmp);
        return Err(DataError::io(path, e));
    }
    Ok(())
}

/// Writes `bytes` to `path` atomically.
pub(crate) fn write_bytes(path: &Path, bytes: &[u8]) -> Result<(), DataError> {
    write_file(path, |w| w.write_all(bytes))
}

/// Whether `path` is absent or an empty directory.
pub(crate) fn is_free(path: &Path) -> Result<bool, DataError> {
    match fs::symlink_metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(true),
        Err(e) => Err(DataError::io(path, e)),
        Ok(m) if m.is_dir() => {
            let mut it = fs::read_dir(path).map_err(|e| DataError::io(path, e))?;
            Ok(it.next().is_none())
        }
        Ok(_) => Ok(false),
    }
}

/// A directory under construction, renamed onto its target by
/// [`StagingDir::commit`] and removed if dropped first, with the parent
/// directories of the target it created (those that were there stay).
#[derive(Debug)]
pub(crate) struct StagingDir {
    path: PathBuf,
    target: PathBuf,
    /// The target's ancestors [`StagingDir::new`] created, deepest first.
    created: Vec<PathBuf>,
    committed: bool,
}

impl StagingDir {
    /// Creates the staging directory beside `target` (and `target`'s parent
    /// directories if needed). Fails early when `target` is taken and
    /// `overwrite` is false.
    pub(crate) fn new(target: &Path, overwrite: bool) -> Result<Self, DataError> {
        if !overwrite && !is_free(target)? {
            return Err(DataError::exists(target));
        }
        let parent = parent_of(target);
        // The ancestors not there yet, deepest first: removed again if the
        // staging directory is dropped (a failed import into a/b/c left a/
        // and a/b/ behind, empty).
        let created: Vec<PathBuf> = parent
            .ancestors()
            .take_while(|a| !a.as_os_str().is_empty() && !a.exists())
            .map(Path::to_path_buf)
            .collect();
        // No staging directory yet (an empty path): dropped on an error
        // below, it removes only the parents it created.
        let mut s = StagingDir { path: PathBuf::new(), target: target.to_path_buf(), created, committed: false };
        fs::create_dir_all(&parent).map_err(|e| DataError::io(&parent, e))?;
        let path = sibling(target, "staging");
        fs::create_dir(&path).map_err(|e| DataError::io(&path, e))?;
        s.path = path;
        Ok(s)
    }

    /// The staging directory to fill.
    pub(crate) fn path(&self) -> &Path {
        &self.path
    }

    /// Renames the staging directory onto the target. An existing target is
    /// replaced when `overwrite` is set (or when it is an empty directory).
    pub(crate) fn commit(mut self, overwrite: bool) -> Result<(), DataError> {
        let target = self.target.clone();
        let mut old = None;
        match fs::symlink_metadata(&target) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(DataError::io(&target, e)),
            Ok(_) => {
                if is_free(&target)? {
                    fs::remove_dir(&target).map_err(|e| DataError::io(&target, e))?;
                } else if overwrite {
                    let o = sibling(&target, "old");
                    fs::rename(&target, &o).map_err(|e| DataError::io(&target, e))?;
                    old = Some(o);
                } else {
                    return Err(DataError::exists(&target));
                }
            }
        }
        if let Err(e) = fs::rename(&self.path, &target) {
            if let Some(o) = &old {
                let _ = fs::rename(o, &target);
            }
            return Err(DataError::io(&target, e));
        }
        self.committed = true;
        if let Some(o) = old {
            let removed = if o.is_dir() { fs::remove_dir_all(&o) } else { fs::remove_file(&o) };
            removed.map_err(|e| DataError::io(&o, e))?;
        }
        Ok(())
    }
}

impl Drop for StagingDir {
    fn drop(&mut self) {
        if !self.committed {
            if !self.path.as_os_str().is_empty() {
                let _ = fs::remove_dir_all(&self.path);
            }
            // Only if empty, deepest first: anything else put there since
            // is not ours.
            for d in &self.created {
                if fs::remove_dir(d).is_err() {
                    break;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> =
            fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        v.sort();
        v
    }

    #[test]
    fn file_write_is_atomic_and_cleans_up() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.txt");
        write_bytes(&p, b"one").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"one");
        let e = write_file(&p, |w| {
            w.write_all(b"half")?;
            Err(std::io::Error::other("boom"))
        });
        assert!(e.is_err());
        assert_eq!(fs::read(&p).unwrap(), b"one");
        assert_eq!(names(d.path()), vec!["a.txt"]);
    }

    #[test]
    fn staging_dir_commit_and_drop() {
        let d = tempfile::tempdir().unwrap();
        let target = d.path().join("out");
        {
            let s = StagingDir::new(&target, false).unwrap();
            fs::write(s.path().join("x"), b"1").unwrap();
            // dropped without commit
        }
        assert!(names(d.path()).is_empty());
        let s = StagingDir::new(&target, false).unwrap();
        fs::write(s.path().join("x"), b"1").unwrap();
        s.commit(false).unwrap();
        assert_eq!(names(&target), vec!["x"]);
        // Named by its own variant, for a tool to name its own flag.
        assert!(matches!(StagingDir::new(&target, false), Err(DataError::Exists { path }) if path == target));
        let s = StagingDir::new(&target, true).unwrap();
        fs::write(s.path().join("y"), b"2").unwrap();
        s.commit(true).unwrap();
        assert_eq!(names(&target), vec!["y"]);
        assert_eq!(names(d.path()), vec!["out"]);
    }

    #[test]
    fn a_dropped_staging_dir_removes_the_parents_it_created_and_only_those() {
        let d = tempfile::tempdir().unwrap();
        let target = d.path().join("a/b/c");
        {
            let s = StagingDir::new(&target, false).unwrap();
            fs::write(s.path().join("x"), b"1").unwrap();
        }
        assert!(names(d.path()).is_empty(), "a/ and a/b/ stayed: {:?}", names(d.path()));
        // a/ there before: it stays (empty), a/b/ goes.
        fs::create_dir(d.path().join("a")).unwrap();
        drop(StagingDir::new(&target, false).unwrap());
        assert_eq!(names(d.path()), vec!["a"]);
        assert!(names(&d.path().join("a")).is_empty());
        // Something else put in a created parent meanwhile: that parent
        // and those above it stay.
        let s = StagingDir::new(&target, false).unwrap();
        fs::write(d.path().join("a/b/other"), b"2").unwrap();
        drop(s);
        assert_eq!(names(&d.path().join("a/b")), vec!["other"]);
        // Committed: the parents stay, holding the target.
        fs::remove_file(d.path().join("a/b/other")).unwrap();
        fs::remove_dir(d.path().join("a/b")).unwrap();
        let s = StagingDir::new(&target, false).unwrap();
        fs::write(s.path().join("y"), b"3").unwrap();
        s.commit(false).unwrap();
        assert_eq!(names(&target), vec!["y"]);
    }

    #[test]
    fn empty_target_directory_is_replaced() {
        let d = tempfile::tempdir().unwrap();
        let target = d.path().join("out");
        fs::create_dir(&target).unwrap();
        let s = StagingDir::new(&target, false).unwrap();
        fs::write(s.path().join("z"), b"3").unwrap();
        s.commit(false).unwrap();
        assert_eq!(names(&target), vec!["z"]);
    }
}
