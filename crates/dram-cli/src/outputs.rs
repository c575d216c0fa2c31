//! The files one command writes: their paths are checked before anything
//! runs, and those written are removed again if the command fails midway,
//! so that a failed command leaves no set of outputs that looks complete
//! (each file is itself written atomically).

use std::path::{Path, PathBuf};

/// The directory `path` goes in (`.` for a bare file name).
fn dir_of(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// Checks that `path` (given as `flag`) can be written as a file: it is not
/// a directory, and the directory it goes in exists.
pub(crate) fn check_file(flag: &str, path: &Path) -> Result<(), String> {
    if path.is_dir() {
        return Err(format!("{flag} {}: is a directory; give a file path", path.display()));
    }
    let parent = dir_of(path);
    if !parent.is_dir() {
        return Err(format!(
            "{flag} {}: the directory {} does not exist; create it or give another path",
            path.display(),
            parent.display()
        ));
    }
    Ok(())
}

/// [`check_file`] for a file the command writes in its output directory
/// `dir` or beside it: a `dir` that does not exist yet is no error when it
/// is the file's directory (the command creates it first).
pub(crate) fn check_file_in(flag: &str, path: &Path, dir: &Path) -> Result<(), String> {
    let parent = dir_of(path);
    if !parent.exists() && !path.is_dir() && resolved(parent).is_some_and(|p| resolved(dir) == Some(p)) {
        return Ok(());
    }
    check_file(flag, path)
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
/// (both compared as [`resolved`]).
pub(crate) fn same_file(a: &Path, b: &Path) -> bool {
    matches!((resolved(a), resolved(b)), (Some(x), Some(y)) if x == y)
}

/// One of a command's inputs, which none of its outputs may be: a file it
/// reads, or a directory (a dataset, a session, a forecast) whose files it
/// reads.
#[derive(Debug)]
pub(crate) struct Input {
    /// What it is and the flag that gave it: "model --init".
    name: String,
    path: PathBuf,
    dir: bool,
}

impl Input {
    /// The file `path`, named `name` ("model --init").
    pub(crate) fn file(name: impl Into<String>, path: &Path) -> Input {
        Input { name: name.into(), path: path.to_path_buf(), dir: false }
    }

    /// The directory `path`, named `name` ("forecast --forecast").
    pub(crate) fn dir(name: impl Into<String>, path: &Path) -> Input {
        Input { name: name.into(), path: path.to_path_buf(), dir: true }
    }

    /// A session or dataset directory given as `flag`, named by what it
    /// holds (a session has a meta.json, a dataset a sessions/ directory).
    pub(crate) fn sessions(flag: &str, path: &Path) -> Input {
        let what = if path.join("meta.json").is_file() {
            "session"
        } else if path.join("sessions").is_dir() {
            "dataset"
        } else {
            "directory"
        };
        Input::dir(format!("{what} {flag}"), path)
    }
}

/// `p` made absolute with its symbolic links resolved, whether or not it
/// exists: its nearest existing ancestor resolved, then the rest of it.
fn resolved(p: &Path) -> Option<PathBuf> {
    for a in p.ancestors() {
        let base = if a.as_os_str().is_empty() { Path::new(".") } else { a };
        let Ok(mut full) = base.canonicalize() else { continue };
        for c in p.strip_prefix(a).ok()?.components() {
            match c {
                std::path::Component::ParentDir => {
                    full.pop();
                }
                std::path::Component::Normal(n) => full.push(n),
                _ => {}
            }
        }
        return Some(full);
    }
    None
}

/// Refuses the output file `out` (given as `flag`) if it is one of the
/// command's `inputs`, or inside one of their directories: its atomic
/// write replaced the model a run started from (`dram train --init M --out
/// M`), a dataset's split.json, the WAV its features came from.
pub(crate) fn not_an_input(flag: &str, out: &Path, inputs: &[Input]) -> Result<(), String> {
    refuse_inputs(flag, out, inputs, false)
}

/// Refuses the output directory `out` (given as `flag`) if it is one of the
/// directories in `inputs` or inside one; with `holding` (the command
/// replaces the directory whole), also if it holds one of `inputs`.
pub(crate) fn dir_not_an_input(flag: &str, out: &Path, inputs: &[Input], holding: bool) -> Result<(), String> {
    refuse_inputs(flag, out, inputs, holding)
}

fn refuse_inputs(flag: &str, out: &Path, inputs: &[Input], holding: bool) -> Result<(), String> {
    let Some(o) = resolved(out) else { return Ok(()) };
    let full: Vec<(&Input, PathBuf)> = inputs.iter().filter_map(|i| Some((i, resolved(&i.path)?))).collect();
    let refuse = |what: String| {
        Err(format!("{flag} {}: {what}, an input of this command; give the output another path", out.display()))
    };
    // The input itself first: a file of a dataset may also be given alone.
    if let Some((i, _)) = full.iter().find(|(_, r)| *r == o) {
        return refuse(format!("is the {}", i.name));
    }
    if let Some((i, _)) = full.iter().find(|(i, r)| i.dir && o.starts_with(r)) {
        let how = if out.is_file() { "is a file of" } else { "is inside" };
        return refuse(format!("{how} the {} {}", i.name, i.path.display()));
    }
    if holding && let Some((i, _)) = full.iter().find(|(_, r)| r.starts_with(&o)) {
        return refuse(format!("holds the {} {}", i.name, i.path.display()));
    }
    Ok(())
}

/// Refuses two of a command's outputs that name one file, however spelt
/// (`./x` and `x`, a symbolic link to its directory; one not there yet by
/// its nearest existing ancestor): the second write replaced the first
/// (`dram render --out x --gif x` left a GIF named x and no player).
/// `outputs` are in the order they are written, each named by its flag
/// ("--gif") or what it is ("avatar_pose.npy of the --out"); the later of
/// two is the one refused.
pub(crate) fn distinct(outputs: &[(&str, &Path)]) -> Result<(), String> {
    let full: Vec<Option<PathBuf>> = outputs.iter().map(|(_, p)| resolved(p)).collect();
    for (j, (flag, path)) in outputs.iter().enumerate() {
        let Some(r) = &full[j] else { continue };
        if let Some(i) = (0..j).find(|&i| full[i].as_ref() == Some(r)) {
            let (name, other) = outputs[i];
            let spelt =
                if other.as_os_str() == path.as_os_str() { String::new() } else { format!(" {}", other.display()) };
            return Err(format!(
                "{flag} {}: is also the {name}{spelt} (one write would replace the other); give each output its own path",
                path.display()
            ));
        }
    }
    Ok(())
}

/// Refuses the output file `file` (given as `flag`) if it is the output
/// directory `dir` (given as `dir_flag`) or holds it: written last, the
/// file could not replace the directory the command had just filled, and
/// the command failed after all its work.
pub(crate) fn not_the_dir(flag: &str, file: &Path, dir_flag: &str, dir: &Path) -> Result<(), String> {
    let (Some(f), Some(d)) = (resolved(file), resolved(dir)) else { return Ok(()) };
    if !d.starts_with(&f) {
        return Ok(());
    }
    let what = if d == f { "is also" } else { "holds" };
    Err(format!(
        "{flag} {}: {what} the {dir_flag} directory {} (no file can be written there); give each output its own path",
        file.display(),
        dir.display()
    ))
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
    fn no_output_is_an_input() {
        let d = tempfile::tempdir().unwrap();
        let data = d.path().join("data");
        std::fs::create_dir_all(data.join("sessions/s0")).unwrap();
        std::fs::write(data.join("split.json"), b"{}").unwrap();
        let model = d.path().join("m.safetensors");
        std::fs::write(&model, b"m").unwrap();
        let inputs = [Input::file("model --init", &model), Input::sessions("--sessions", &data)];
        let e = not_an_input("--out", &d.path().join("sub/../m.safetensors"), &inputs).unwrap_err();
        assert!(e.contains("m.safetensors: is the model --init"), "{e}");
        let e = not_an_input("--out", &data.join("split.json"), &inputs).unwrap_err();
        assert!(e.contains("split.json: is a file of the dataset --sessions"), "{e}");
        let e = not_an_input("--out", &data.join("sessions/new/x.npy"), &inputs).unwrap_err();
        assert!(e.contains("x.npy: is inside the dataset --sessions"), "{e}");
        not_an_input("--out", &d.path().join("m.ckpt"), &inputs).unwrap();
        not_an_input("--out", &d.path().join("no/such/dir/data"), &inputs).unwrap();
        // Directories: the input itself or inside one; holding one only when asked.
        let e = dir_not_an_input("--out", &data, &inputs, false).unwrap_err();
        assert!(e.contains("data: is the dataset --sessions"), "{e}");
        dir_not_an_input("--out", d.path(), &inputs, false).unwrap();
        let e = dir_not_an_input("--out", d.path(), &inputs, true).unwrap_err();
        assert!(e.contains("holds the model --init"), "{e}");
        dir_not_an_input("--out", &d.path().join("table"), &inputs, true).unwrap();
    }

    #[test]
    fn a_file_may_go_in_the_output_directory_the_command_creates() {
        let d = tempfile::tempdir().unwrap();
        let out = d.path().join("fc");
        check_file_in("--bvh", &out.join("a.bvh"), &out).unwrap();
        // Anywhere else, the directory must be there.
        let e = check_file_in("--bvh", &out.join("sub/a.bvh"), &out).unwrap_err();
        assert!(e.contains("does not exist"), "{e}");
        let e = check_file_in("--bvh", &d.path().join("other/a.bvh"), &out).unwrap_err();
        assert!(e.contains("does not exist"), "{e}");
        check_file_in("--bvh", &d.path().join("a.bvh"), &out).unwrap();
    }

    #[test]
    fn no_two_outputs_are_one_file() {
        let d = tempfile::tempdir().unwrap();
        std::fs::create_dir(d.path().join("sub")).unwrap();
        let (out, gif) = (d.path().join("x.html"), d.path().join("sub/../x.html"));
        let e = distinct(&[("--out", &out), ("--gif", &gif), ("--svg", &d.path().join("s.svg"))]).unwrap_err();
        assert!(e.starts_with(&format!("--gif {}: is also the --out {}", gif.display(), out.display())), "{e}");
        let e = distinct(&[("--out", &out), ("--gif", &d.path().join("g.gif")), ("--svg", &out)]).unwrap_err();
        assert!(e.contains("--svg") && e.contains("is also the --out ("), "the same spelling is not repeated: {e}");
        distinct(&[("--out", &out), ("--gif", &d.path().join("g.gif")), ("--svg", &d.path().join("sub/x.html"))])
            .unwrap();
        #[cfg(unix)]
        {
            std::os::unix::fs::symlink(d.path().join("sub"), d.path().join("link")).unwrap();
            let e = distinct(&[("--out", &d.path().join("sub/a.npy")), ("--csv", &d.path().join("link/a.npy"))])
                .unwrap_err();
            assert!(e.contains("is also the --out"), "through a link: {e}");
        }
        let fc = d.path().join("fc");
        let e = not_the_dir("--bvh", &fc, "--out", &fc).unwrap_err();
        assert!(e.contains("is also the --out directory"), "{e}");
        let e = not_the_dir("--bvh", &fc, "--out", &fc.join("deeper")).unwrap_err();
        assert!(e.contains("holds the --out directory"), "{e}");
        not_the_dir("--bvh", &fc.join("a.bvh"), "--out", &fc).unwrap();
        not_the_dir("--bvh", &d.path().join("fc.bvh"), "--out", &fc).unwrap();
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
