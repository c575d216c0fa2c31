//! The status codes every call returns, and the crate's error type (a status
//! and the message that becomes the thread's last error).

use dram_model::ModelError;
use std::fmt;

/// What a call did. `DRAM_STATUS_OK` is 0; every failure has its own value,
/// and its message is the calling thread's last error (`dram_last_error`).
///
/// The C names are `DRAM_STATUS_` followed by the variant in upper snake
/// case (`NullPointer` is `DRAM_STATUS_NULL_POINTER`). Values are part of
/// the ABI: they are never renumbered, new ones are appended.
#[repr(C)]
#[must_use]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DramStatus {
    /// Success.
    Ok = 0,
    /// A required pointer was NULL.
    NullPointer = 1,
    /// A buffer length does not match the model's dimensions (or a count overflows).
    BadLength = 2,
    /// An input value is NaN or infinite.
    NonFinite = 3,
    /// The session was created from another model handle (or its model was freed).
    WrongModel = 4,
    /// The bytes are not a valid dram model file (not safetensors, no
    /// `dram.config`, a missing or misshapen tensor, bad statistics).
    BadModelFile = 5,
    /// The model file could not be read.
    Io = 6,
    /// A panic inside dram was caught (a bug: please report the message).
    Panic = 7,
    /// A string did not fit the caller's buffer; a truncated, NUL-terminated
    /// prefix was written and the full length reported.
    BufferTooSmall = 8,
    /// A handle is not a live handle of the expected type (best-effort check).
    InvalidHandle = 9,
    /// Any other invalid argument (index out of range, misaligned or
    /// overlapping buffers, a session twice in one batch, ...).
    InvalidArgument = 10,
    /// A panic interrupted a step of this session; reset it before stepping again.
    Poisoned = 11,
}

impl DramStatus {
    /// Every status, in value order.
    pub const ALL: [DramStatus; 12] = [
        DramStatus::Ok,
        DramStatus::NullPointer,
        DramStatus::BadLength,
        DramStatus::NonFinite,
        DramStatus::WrongModel,
        DramStatus::BadModelFile,
        DramStatus::Io,
        DramStatus::Panic,
        DramStatus::BufferTooSmall,
        DramStatus::InvalidHandle,
        DramStatus::InvalidArgument,
        DramStatus::Poisoned,
    ];

    /// The C enumerator name, e.g. `"DRAM_STATUS_NULL_POINTER"`.
    pub fn c_name(self) -> &'static str {
        match self {
            DramStatus::Ok => "DRAM_STATUS_OK",
            DramStatus::NullPointer => "DRAM_STATUS_NULL_POINTER",
            DramStatus::BadLength => "DRAM_STATUS_BAD_LENGTH",
            DramStatus::NonFinite => "DRAM_STATUS_NON_FINITE",
            DramStatus::WrongModel => "DRAM_STATUS_WRONG_MODEL",
            DramStatus::BadModelFile => "DRAM_STATUS_BAD_MODEL_FILE",
            DramStatus::Io => "DRAM_STATUS_IO",
            DramStatus::Panic => "DRAM_STATUS_PANIC",
            DramStatus::BufferTooSmall => "DRAM_STATUS_BUFFER_TOO_SMALL",
            DramStatus::InvalidHandle => "DRAM_STATUS_INVALID_HANDLE",
            DramStatus::InvalidArgument => "DRAM_STATUS_INVALID_ARGUMENT",
            DramStatus::Poisoned => "DRAM_STATUS_POISONED",
        }
    }

    /// The status of a C value, `None` if there is no such status.
    pub fn from_value(v: i32) -> Option<DramStatus> {
        DramStatus::ALL.into_iter().find(|s| *s as i32 == v)
    }
}

impl fmt::Display for DramStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.c_name())
    }
}

/// A failed call: its status and the message for the last error.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct CapiError {
    pub(crate) status: DramStatus,
    pub(crate) message: String,
}

impl CapiError {
    pub(crate) fn new(status: DramStatus, message: impl Into<String>) -> CapiError {
        debug_assert_ne!(status, DramStatus::Ok);
        CapiError { status, message: message.into() }
    }

    pub(crate) fn invalid(message: impl Into<String>) -> CapiError {
        CapiError::new(DramStatus::InvalidArgument, message)
    }

    /// The status of a model error: a length, a non-finite value, a model
    /// file (its content, or reading it), or a state of another model.
    pub(crate) fn from_model(e: ModelError) -> CapiError {
        let status = match &e {
            ModelError::Shape(_) => DramStatus::BadLength,
            ModelError::NonFinite { .. } => DramStatus::NonFinite,
            ModelError::Config { .. } | ModelError::File { .. } => DramStatus::BadModelFile,
            ModelError::Io { .. } => DramStatus::Io,
            ModelError::Incompatible(_) => DramStatus::WrongModel,
        };
        CapiError::new(status, e.to_string())
    }
}

impl fmt::Display for CapiError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.status, self.message)
    }
}

impl std::error::Error for CapiError {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_are_dense_distinct_and_named_after_the_variant() {
        for (i, s) in DramStatus::ALL.iter().enumerate() {
            assert_eq!(*s as i32, i as i32);
            assert_eq!(DramStatus::from_value(i as i32), Some(*s));
            // The C name is the variant's name in upper snake case.
            let snake: String = format!("{s:?}")
                .chars()
                .enumerate()
                .flat_map(|(j, c)| {
                    let sep = (j > 0 && c.is_ascii_uppercase()).then_some('_');
                    sep.into_iter().chain(std::iter::once(c.to_ascii_uppercase()))
                })
                .collect();
            assert_eq!(s.c_name(), format!("DRAM_STATUS_{snake}"));
        }
        assert_eq!(DramStatus::from_value(-1), None);
        assert_eq!(DramStatus::from_value(DramStatus::ALL.len() as i32), None);
    }

    #[test]
    fn model_errors_map_to_their_own_status() {
        let shape = CapiError::from_model(model_shape_error());
        assert_eq!(shape.status, DramStatus::BadLength);
        assert!(shape.message.contains("avatar_audio"), "{shape}");
        let nf = ModelError::NonFinite { arg: "human_pose", index: 3 };
        let e = CapiError::from_model(nf);
        assert_eq!(e.status, DramStatus::NonFinite);
        assert!(e.message.contains("human_pose") && e.message.contains('3'), "{e}");
        let file = ModelError::File { path: "m.st".into(), message: "bad".into() };
        assert_eq!(CapiError::from_model(file).status, DramStatus::BadModelFile);
        let cfg = ModelError::Config { field: "kind".into(), message: "bad".into() };
        assert_eq!(CapiError::from_model(cfg).status, DramStatus::BadModelFile);
        let io = ModelError::Io { path: "m.st".into(), source: std::io::Error::other("gone") };
        assert_eq!(CapiError::from_model(io).status, DramStatus::Io);
        let inc = ModelError::Incompatible("other".into());
        assert_eq!(CapiError::from_model(inc).status, DramStatus::WrongModel);
    }

    /// A shape error as the model crate produces it (through its public API).
    fn model_shape_error() -> dram_model::ModelError {
        let m = crate::testing::tiny_model(dram_model::Kind::AvatarAudio, dram_model::Variant::Tcn, 1);
        let mut s = m.new_state();
        match m.step(dram_model::kernels(), &mut s, &[0.0; 1], &[0.0; 3], &[0.0; 8]) {
            Err(e) => e,
            Ok(_) => panic!("a 1-element avatar_audio was accepted"),
        }
    }
}
