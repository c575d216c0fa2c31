//! The crate's one error type: every failure names the file and, where there is
//! one, the line, field, frame or joint, and says what was expected.

use std::fmt;
use std::path::{Path, PathBuf};

/// The kind of file a format error was found in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileKind {
    /// A BVH motion file.
    Bvh,
    /// A numpy `.npy` array.
    Npy,
    /// A RIFF/WAVE audio file.
    Wav,
    /// An openSMILE low-level-descriptor CSV file.
    Csv,
    /// A JSON file (meta, events, manifest, joint map, split).
    Json,
}

impl FileKind {
    fn label(self) -> &'static str {
        match self {
            FileKind::Bvh => "BVH",
            FileKind::Npy => "npy",
            FileKind::Wav => "WAV",
            FileKind::Csv => "CSV",
            FileKind::Json => "JSON",
        }
    }
}

/// Everything that can go wrong reading, checking, generating or writing data.
#[derive(Debug)]
#[non_exhaustive]
pub enum DataError {
    /// An operating-system error on a file or directory.
    Io {
        /// The file or directory.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// A file whose bytes do not follow its format.
    Format {
        /// The format.
        kind: FileKind,
        /// The file, when the bytes came from one.
        path: Option<PathBuf>,
        /// The 1-based line, for text formats.
        line: Option<usize>,
        /// What was found and what was expected.
        message: String,
    },
    /// Well-formed data that breaks a rule: shapes, lengths, NaN, missing joints.
    Invalid {
        /// The file or directory concerned, when there is one.
        path: Option<PathBuf>,
        /// What is wrong and what was expected.
        message: String,
    },
    /// An output directory that already holds something, replaced only
    /// when asked to (`overwrite`); its message names that option, which
    /// a command-line tool names by its own flag instead.
    Exists {
        /// The output path.
        path: PathBuf,
    },
    /// The caller asked the work to stop (a featurizer, say, at Ctrl-C):
    /// never a bad take, so never skipped, and the import stops there.
    Cancelled {
        /// Why, as the caller put it.
        message: String,
    },
    /// A bad argument or configuration value.
    Config {
        /// What is wrong and what was expected.
        message: String,
    },
}

impl DataError {
    /// A format error without a path yet (parsers of bytes use this; the file
    /// readers attach the path with [`DataError::at`]).
    pub(crate) fn format(kind: FileKind, line: Option<usize>, message: impl Into<String>) -> Self {
        DataError::Format { kind, path: None, line, message: message.into() }
    }

    /// An invalid-data error without a path.
    pub(crate) fn invalid(message: impl Into<String>) -> Self {
        DataError::Invalid { path: None, message: message.into() }
    }

    /// An invalid-data error about `path`.
    pub(crate) fn invalid_at(path: &Path, message: impl Into<String>) -> Self {
        DataError::Invalid { path: Some(path.to_path_buf()), message: message.into() }
    }

    /// A configuration error.
    pub(crate) fn config(message: impl Into<String>) -> Self {
        DataError::Config { message: message.into() }
    }

    /// An output `path` that already holds something.
    pub(crate) fn exists(path: &Path) -> Self {
        DataError::Exists { path: path.to_path_buf() }
    }

    /// An I/O error on `path`.
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        DataError::Io { path: path.to_path_buf(), source }
    }

    /// Attaches `path` to a format or invalid-data error that has none yet.
    pub fn at(mut self, file: &Path) -> Self {
        match &mut self {
            DataError::Format { path, .. } | DataError::Invalid { path, .. } => {
                if path.is_none() {
                    *path = Some(file.to_path_buf());
                }
            }
            DataError::Io { .. }
            | DataError::Exists { .. }
            | DataError::Cancelled { .. }
            | DataError::Config { .. } => {}
        }
        self
    }

    /// The file this error is about, if any.
    pub fn path(&self) -> Option<&Path> {
        match self {
            DataError::Io { path, .. } | DataError::Exists { path } => Some(path),
            DataError::Format { path, .. } | DataError::Invalid { path, .. } => path.as_deref(),
            DataError::Cancelled { .. } | DataError::Config { .. } => None,
        }
    }

    /// The 1-based line this error is about, if any.
    pub fn line(&self) -> Option<usize> {
        match self {
            DataError::Format { line, .. } => *line,
            _ => None,
        }
    }
}

impl fmt::Display for DataError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DataError::Io { path, source } => write!(f, "{}: {}", path.display(), source),
            DataError::Format { kind, path, line, message } => {
                match path {
                    Some(p) => write!(f, "{} file {}", kind.label(), p.display())?,
                    None => write!(f, "{} data", kind.label())?,
                }
                if let Some(l) = line {
                    write!(f, ", line {l}")?;
                }
                write!(f, ": {message}")
            }
            DataError::Invalid { path, message } => match path {
                Some(p) => write!(f, "{}: {}", p.display(), message),
                None => write!(f, "{message}"),
            },
            DataError::Exists { path } => {
                write!(f, "{}: already exists and is not empty (pass overwrite to replace it)", path.display())
            }
            DataError::Cancelled { message } => write!(f, "{message}"),
            DataError::Config { message } => write!(f, "invalid configuration: {message}"),
        }
    }
}

impl std::error::Error for DataError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            DataError::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn display_names_file_and_line() {
        let e = DataError::format(FileKind::Bvh, Some(12), "expected OFFSET").at(Path::new("a/take.bvh"));
        assert_eq!(e.to_string(), "BVH file a/take.bvh, line 12: expected OFFSET");
        assert_eq!(e.line(), Some(12));
        assert_eq!(e.path(), Some(Path::new("a/take.bvh")));
    }

    #[test]
    fn at_keeps_the_first_path() {
        let e = DataError::invalid("NaN").at(Path::new("first")).at(Path::new("second"));
        assert_eq!(e.to_string(), "first: NaN");
    }

    #[test]
    fn config_and_io_display() {
        assert_eq!(DataError::config("fps must be > 0").to_string(), "invalid configuration: fps must be > 0");
        let e = DataError::io(Path::new("x.npy"), std::io::Error::new(std::io::ErrorKind::NotFound, "gone"));
        assert_eq!(e.to_string(), "x.npy: gone");
        assert!(std::error::Error::source(&e).is_some());
    }
}
