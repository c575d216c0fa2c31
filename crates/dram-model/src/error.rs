//! The error type of the model crate.

use dram_kernels::ShapeError;
use std::fmt;

/// What can go wrong building, loading, running or saving a model.
#[derive(Debug)]
pub enum ModelError {
    /// A shape or length does not fit (names the operation and argument).
    Shape(ShapeError),
    /// A config field is missing or out of range.
    Config {
        /// The field, e.g. `"kind"` or `"C"`.
        field: String,
        /// What is wrong with it.
        message: String,
    },
    /// A model file is malformed.
    File {
        /// The file (or `"<memory>"`).
        path: String,
        /// What is wrong, naming the tensor or header field.
        message: String,
    },
    /// An input value is not finite.
    NonFinite {
        /// The argument, e.g. `"human_pose"`.
        arg: &'static str,
        /// The first offending index.
        index: usize,
    },
    /// An I/O error on a file.
    Io {
        /// The file.
        path: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A model or state of another shape or kind was given.
    Incompatible(String),
}

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ModelError::Shape(e) => write!(f, "{e}"),
            ModelError::Config { field, message } => write!(f, "model config: field `{field}` {message}"),
            ModelError::File { path, message } => write!(f, "{path}: {message}"),
            ModelError::NonFinite { arg, index } => {
                write!(f, "`{arg}` has a non-finite value (NaN or infinity) at index {index}")
            }
            ModelError::Io { path, source } => write!(f, "{path}: {source}"),
            ModelError::Incompatible(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for ModelError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ModelError::Shape(e) => Some(e),
            ModelError::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

impl From<ShapeError> for ModelError {
    fn from(e: ShapeError) -> Self {
        ModelError::Shape(e)
    }
}

/// Checks that every value of `v` is finite.
pub(crate) fn check_finite(arg: &'static str, v: &[f32]) -> Result<(), ModelError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(ModelError::NonFinite { arg, index }),
        None => Ok(()),
    }
}
