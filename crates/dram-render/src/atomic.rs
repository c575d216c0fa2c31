//! Atomic writes: the bytes go to a temporary file in the target's directory,
//! are flushed to disk, and the file is renamed over the target, so a reader
//! never sees a half-written player, GIF or SVG.

use std::fs::{self, File};
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::RenderError;

/// The temporary sibling of `path` (same directory, hidden, with the process id).
fn temp_path(path: &Path) -> Result<PathBuf, RenderError> {
    let name = path
        .file_name()
        .ok_or_else(|| RenderError::io(path, std::io::Error::other("the output path names no file")))?;
    let mut tmp = std::ffi::OsString::from(".");
    tmp.push(name);
    tmp.push(format!(".tmp{}", std::process::id()));
    Ok(path.with_file_name(tmp))
}

/// Writes `bytes` to `path` atomically; returns the number of bytes written.
pub(crate) fn write_bytes(path: &Path, bytes: &[u8]) -> Result<u64, RenderError> {
    let tmp = temp_path(path)?;
    let result = (|| {
        let mut f = File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        // Best effort: the temporary file may not exist (create failed).
        let _ = fs::remove_file(&tmp);
        return Err(RenderError::io(path, e));
    }
    Ok(bytes.len() as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_replaces_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.html");
        assert_eq!(write_bytes(&p, b"first").unwrap(), 5);
        write_bytes(&p, b"second").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"second");
        let names: Vec<_> = fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names.len(), 1, "{names:?}");
    }

    #[test]
    fn missing_directory_is_an_error_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("no/such/dir/out.gif");
        let e = write_bytes(&p, b"x").unwrap_err().to_string();
        assert!(e.contains("out.gif"), "{e}");
        assert!(write_bytes(Path::new("/"), b"x").is_err());
    }
}
