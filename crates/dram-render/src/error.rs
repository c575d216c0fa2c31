//! The crate's one error type: every failure names the input (the pose array,
//! skeleton, series, audio file or option) or the output file, and says what
//! was expected.

use std::fmt;
use std::path::{Path, PathBuf};

/// Everything that can go wrong building a scene or writing an output.
#[derive(Debug)]
#[non_exhaustive]
pub enum RenderError {
    /// A scene input that breaks a rule: a length that is not `T * p`, a
    /// skeleton whose joints differ from the poses', a non-finite value.
    Input {
        /// The input, e.g. `avatar forecast poses` or `human skeleton`.
        input: String,
        /// What is wrong and what was expected.
        message: String,
    },
    /// An audio file that cannot be read or used.
    Audio {
        /// The WAV file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// An option value out of range.
    Options {
        /// What is wrong and what was expected.
        message: String,
    },
    /// An operating-system error on an output (or input) file.
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
}

impl RenderError {
    pub(crate) fn input(input: impl Into<String>, message: impl Into<String>) -> Self {
        RenderError::Input { input: input.into(), message: message.into() }
    }

    pub(crate) fn options(message: impl Into<String>) -> Self {
        RenderError::Options { message: message.into() }
    }

    pub(crate) fn audio(path: &Path, message: impl Into<String>) -> Self {
        RenderError::Audio { path: path.to_path_buf(), message: message.into() }
    }

    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        RenderError::Io { path: path.to_path_buf(), source }
    }
}

impl fmt::Display for RenderError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RenderError::Input { input, message } => write!(f, "{input}: {message}"),
            RenderError::Audio { path, message } => write!(f, "audio file '{}': {message}", path.display()),
            RenderError::Options { message } => write!(f, "render options: {message}"),
            RenderError::Io { path, source } => write!(f, "'{}': {source}", path.display()),
        }
    }
}

impl std::error::Error for RenderError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            RenderError::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_the_input() {
        let e = RenderError::input("avatar forecast poses", "length 7 is not T * 48");
        assert_eq!(e.to_string(), "avatar forecast poses: length 7 is not T * 48");
        let e = RenderError::audio(Path::new("a/b.wav"), "truncated");
        assert_eq!(e.to_string(), "audio file 'a/b.wav': truncated");
        let e = RenderError::io(Path::new("out.html"), std::io::Error::other("disk full"));
        assert!(e.to_string().contains("out.html") && e.to_string().contains("disk full"));
        assert!(std::error::Error::source(&e).is_some());
        assert!(RenderError::options("width 3").to_string().starts_with("render options:"));
    }
}
