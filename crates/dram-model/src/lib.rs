//! DRAM-TCN and DRAM-LSTM: the seven model kinds of MODEL.md in both
//! variants, assembled from the layer crates; one flat parameter buffer with
//! named (PyTorch `state_dict`) views; teacher-forced forward and backward
//! over batches; safetensors model files; the streaming forecaster; and
//! drawing between model frames for a host that draws faster than the model
//! steps ([`clock`]: a 30 fps model at 90 Hz).
//!
//! This crate is the embeddable runtime: it depends only on the dram kernel
//! and layer crates (and through them on `wide`, `matrixmultiply`,
//! `bytemuck`); no serde, no rayon, no C library. It must not depend on the
//! data, audio, training or CLI crates.

pub mod clock;
pub mod config;
mod dropout;
mod error;
mod file;
mod forecast;
#[doc(hidden)]
pub mod fuzzing;
pub mod json;
pub mod layout;
mod lstm_net;
mod model;
pub mod norm;
mod packed;
pub mod rng;
pub mod safetensors;
mod stream;
mod stream_batch;
mod tcn;

pub use clock::{PoseClock, draw_position, slerp_pose, upsample_poses};
pub use config::{Kind, LstmSize, ModelConfig, NetSize, Preset, TcnSize, Variant};
pub use dram_conv::SeqDims;
pub use dram_kernels::{Kernels, kernels};
pub use dropout::Dropout;
pub use error::ModelError;
pub use file::{CONFIG_KEY, LoadedModel, atomic_write};
pub use forecast::{Forecast, ForecastMode, NetworkForecasts, SessionBatch, SessionStreams};
pub use layout::{ParamLayout, TensorSpec};
pub use model::{ExtraGrads, Inputs, Model, WeightPrecision, Workspace};
pub use norm::{Normalization, POSE_STD_FLOOR, Stats, StatsAccumulator};
pub use stream::{ForecastState, StepOutput};
pub use stream_batch::{BatchInputs, BatchStepper};
