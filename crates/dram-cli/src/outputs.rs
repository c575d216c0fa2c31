//! The files one command writes: their paths are checked before anything
//! runs, and those written are removed again if the command fails midway,
//! so that a failed command leaves no set of outputs that looks complete
//! (each file is itself written atomically).

use std::path::{Path, PathBuf};

/// Checks that `path` (given as `flag`) can be written as a file: it is not
/// a directory, and the directory it goes in exists.
pub(crate) fn check_file(flag: &str, path: &Path) -> Result<(), String> {
    if path.is_dir() {
        return Err(format!("{flag} {}: is a directory; give a file path", path.display()));
    }
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if !parent.is_dir() {
        return Err(format!(
            "{flag} {}: the directory {} does not exist; create it or give another path",
            path.display(),
            parent.display()
        ));
    }
    Ok(())
}

/// Checks that `dir` (given as `flag`) can be an output directory: it is
/// one or does not exist yet.
pub(crate) fn check_dir(flag: &str, dir: &Path) -> Result<(), String> {
    if dir.exists() && !dir.is_dir() {
        return Err(format!("{flag} {}: is a file; give a directory", dir.display()));
    }
    Ok(())
}

/// Whether `a` and `b` name the same file, whether or not it exists yet
/// (their directories are compared as resolved, with the file names).
pub(crate) fn same_file(a: &Path, b: &Path) -> bool {
    let full = |p: &Path| -> Option<PathBuf> {
        if let Ok(c) = p.canonicalize() {
            return Some(c);
        }
        let parent = match p.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        Some(parent.canonicalize().ok()?.join(p.file_name()?))
    };
    matches!((full(a), full(b)), (Some(x), Some(y)) if x == y)
}

/// The outputs written so far. Dropped before [`Outputs::keep`] (the command
/// failed), it removes them, and the output directory if it created it and
/// it is empty.
#[derive(Debug, Default)]
pub(crate) struct Outputs {
    files: Vec<PathBuf>,
    dir: Option<PathBuf>,
    kept: bool,
}

impl Outputs {
    /// Creates the output directory `dir` (given as `flag`) if it does not exist.
    pub(crate) fn create_dir(&mut self, flag: &str, dir: &Path) -> Result<(), String> {
        check_dir(flag, dir)?;
        if !dir.exists() {
            std::fs::create_dir_all(dir).map_err(|e| format!("{flag} {}: {e}", dir.display()))?;
            self.dir = Some(dir.to_path_buf());
        }
        Ok(())
    }

    /// Runs `write` (which writes `path` atomically) and records `path`.
    pub(crate) fn write(&mut self, path: &Path, write: impl FnOnce(&Path) -> Result<(), String>) -> Result<(), String> {
        write(path)?;
        self.files.push(path.to_path_buf());
        Ok(())
    }

    /// The command succeeded: its outputs stay.
    pub(crate) fn keep(mut self) {
        self.kept = true;
    }
}

impl Drop for Outputs {
    fn drop(&mut self) {
        if self.kept {
            return;
        }
        for f in &self.files {
            let _ = std::fs::remove_file(f);
        }
        if let Some(d) = &self.dir {
            // Only if empty: anything else in it is not ours.
            let _ = std::fs::remove_dir(d);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_command_leaves_none_of_its_outputs() {
        let d = tempfile::tempdir().unwrap();
        let out = d.path().join("new/out");
        let mut o = Outputs::default();
        o.create_dir("--out", &out).unwrap();
        o.write(&out.join("a.npy"), |p| std::fs::write(p, b"a").map_err(|e| e.to_string())).unwrap();
        let e = o.write(&d.path().join("missing/b.bvh"), |p| std::fs::write(p, b"b").map_err(|e| e.to_string()));
        assert!(e.is_err());
        drop(o);
        assert!(!out.exists(), "the file and the directory it created are removed");

        let mut o = Outputs::default();
        o.create_dir("--out", &out).unwrap();
        o.write(&out.join("a.npy"), |p| std::fs::write(p, b"a").map_err(|e| e.to_string())).unwrap();
        o.keep();
        assert!(out.join("a.npy").is_file());
    }

    #[test]
    fn output_paths_are_checked_before_anything_runs() {
        let d = tempfile::tempdir().unwrap();
        let e = check_file("--bvh", d.path()).unwrap_err();
        assert!(e.contains("--bvh") && e.contains("is a directory"), "{e}");
        let e = check_file("--gif", &d.path().join("no/clip.gif")).unwrap_err();
        assert!(e.contains("--gif") && e.contains("does not exist"), "{e}");
        check_file("--svg", &d.path().join("strip.svg")).unwrap();
        check_file("--out", Path::new("relative.npy")).unwrap();
        let f = d.path().join("file");
        std::fs::write(&f, b"x").unwrap();
        let e = check_dir("--out", &f).unwrap_err();
        assert!(e.contains("--out") && e.contains("is a file"), "{e}");
        check_dir("--out", &d.path().join("new")).unwrap();
    }

    #[test]
    fn the_same_file_is_found_before_it_exists() {
        let d = tempfile::tempdir().unwrap();
        let a = d.path().join("m.ckpt");
        std::fs::create_dir(d.path().join("sub")).unwrap();
        assert!(same_file(&a, &d.path().join("sub/../m.ckpt")), "not there yet");
        assert!(!same_file(&a, &d.path().join("m.safetensors")));
        assert!(!same_file(&a, &d.path().join("no/m.ckpt")), "a directory that does not exist");
        std::fs::write(&a, b"x").unwrap();
        assert!(same_file(&a, &d.path().join("./m.ckpt")), "there");
    }
}
