//! Training of DRAM models from feature sessions (MODEL.md's recipe):
//! minibatches of random windows, teacher forcing, the L2 loss in normalised
//! space, Adam, global-norm clipping, exponential learning-rate decay,
//! validation by session, early stopping with the best weights restored, an
//! optional length curriculum, data parallelism over cores with fixed-order
//! reductions, and atomic checkpoints that a run resumes from exactly.
//!
//! Depends on `dram-model` (and through it the layer crates) and `rayon`;
//! it must not depend on the data, audio or CLI crates: sessions come in as
//! [`TrainSession`]s, views over the caller's arrays or a [`FrameSource`]
//! that reads rows on demand (the CLI reads `.npy` files this way), so that
//! memory stays bounded by the minibatch and validation chunk, not the corpus.

pub mod adam;
mod checkpoint;
mod data;
mod error;
mod objective;
mod trainer;

pub use checkpoint::is_checkpoint;
pub use data::{Emphasis, FrameSource, SessionData, Stream, TrainSession, compute_normalization};
pub use dram_loss::Penalty;
pub use error::TrainError;
pub use objective::Objective;
pub use trainer::{EpochReport, Progress, Quiet, StopReason, TrainConfig, TrainSummary, train};
