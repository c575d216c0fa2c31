//! The error type of training.

use dram_model::ModelError;
use std::fmt;

/// What can stop a training run.
#[derive(Debug)]
pub enum TrainError {
    /// A model operation failed.
    Model(ModelError),
    /// The data do not fit the model or each other (names the session and stream).
    Data(String),
    /// A bad setting (names it).
    Config(String),
    /// A checkpoint could not be read, or belongs to another run.
    Checkpoint {
        /// The checkpoint file.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// The file to resume from is a trained model (a model file, as
    /// `Model::save` writes it), not a training checkpoint.
    ModelNotCheckpoint {
        /// The file.
        path: String,
    },
    /// The loss or the gradient became NaN or infinite; the last good
    /// checkpoint (if any) is kept.
    NonFinite {
        /// The epoch.
        epoch: usize,
        /// The step within the epoch.
        step: usize,
        /// `"loss"` or `"gradient"`.
        what: &'static str,
    },
}

impl fmt::Display for TrainError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TrainError::Model(e) => write!(f, "{e}"),
            TrainError::Data(m) => write!(f, "training data: {m}"),
            TrainError::Config(m) => write!(f, "training settings: {m}"),
            TrainError::Checkpoint { path, message } => write!(f, "checkpoint {path}: {message}"),
            TrainError::ModelNotCheckpoint { path } => write!(
                f,
                "checkpoint {path}: is a trained model, not a training checkpoint: a run resumes from the checkpoint it wrote; to start from a model's weights, initialise the model from it and train without resuming"
            ),
            TrainError::NonFinite { epoch, step, what } => write!(
                f,
                "the {what} became non-finite at epoch {epoch}, step {step}; training stopped (the last checkpoint is intact). Try a lower --lr or a smaller --clip."
            ),
        }
    }
}

impl std::error::Error for TrainError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            TrainError::Model(e) => Some(e),
            _ => None,
        }
    }
}

impl From<ModelError> for TrainError {
    fn from(e: ModelError) -> Self {
        TrainError::Model(e)
    }
}

impl From<dram_kernels::ShapeError> for TrainError {
    fn from(e: dram_kernels::ShapeError) -> Self {
        TrainError::Model(ModelError::Shape(e))
    }
}
