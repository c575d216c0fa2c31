//! The crate's error type: every failure names the session and field, the
//! option, or the reports that do not fit, and says what was expected.

use std::fmt;

/// What can go wrong evaluating models or assembling tables.
#[derive(Debug)]
#[non_exhaustive]
pub enum EvalError {
    /// A session does not fit the evaluation (missing skeleton or events,
    /// another frame rate or joint set than the model, too short, ...).
    Session {
        /// The session's name.
        session: String,
        /// The field or stream, e.g. `meta.json: skeleton` or `avatar_pose`.
        field: String,
        /// What is wrong and what was expected.
        message: String,
    },
    /// The model failed on a session's streams.
    Model {
        /// The session's name.
        session: String,
        /// The model's error.
        source: dram_model::ModelError,
    },
    /// Forward kinematics or a metric of `dram-data` failed on a session.
    Data {
        /// The session's name.
        session: String,
        /// What was computed (e.g. `forecast positions`).
        what: String,
        /// The data layer's error.
        source: dram_data::DataError,
    },
    /// A bad option value.
    Options {
        /// The option, e.g. `seed_s`.
        field: String,
        /// What is wrong and what was expected.
        message: String,
    },
    /// Reports or inputs that cannot be combined (other sessions, missing
    /// modes, a duplicated model in a table, too few pairs for a test).
    Mismatch(String),
}

impl EvalError {
    pub(crate) fn session(session: &str, field: &str, message: impl Into<String>) -> EvalError {
        EvalError::Session { session: session.to_string(), field: field.to_string(), message: message.into() }
    }

    pub(crate) fn options(field: &str, message: impl Into<String>) -> EvalError {
        EvalError::Options { field: field.to_string(), message: message.into() }
    }

    pub(crate) fn model(session: &str, source: dram_model::ModelError) -> EvalError {
        EvalError::Model { session: session.to_string(), source }
    }

    pub(crate) fn data(session: &str, what: &str, source: dram_data::DataError) -> EvalError {
        EvalError::Data { session: session.to_string(), what: what.to_string(), source }
    }
}

impl fmt::Display for EvalError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EvalError::Session { session, field, message } => write!(f, "session `{session}`: {field}: {message}"),
            EvalError::Model { session, source } => write!(f, "session `{session}`: model: {source}"),
            EvalError::Data { session, what, source } => write!(f, "session `{session}`: {what}: {source}"),
            EvalError::Options { field, message } => write!(f, "option `{field}`: {message}"),
            EvalError::Mismatch(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for EvalError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            EvalError::Model { source, .. } => Some(source),
            EvalError::Data { source, .. } => Some(source),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_the_session_field_and_option() {
        let e = EvalError::session("synth_003", "meta.json: skeleton", "missing; pass a skeleton");
        assert_eq!(e.to_string(), "session `synth_003`: meta.json: skeleton: missing; pass a skeleton");
        let e = EvalError::options("seed_s", "-1 is not a positive number of seconds");
        assert!(e.to_string().starts_with("option `seed_s`"));
        let m = EvalError::model("s1", dram_model::ModelError::Incompatible("bad".into()));
        assert!(m.to_string().contains("s1") && std::error::Error::source(&m).is_some());
    }
}
