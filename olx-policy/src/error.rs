//! Typed errors of olx-policy's diffusion machinery (scheduler, training, checkpoints, inference).
//!
//! Every variant carries the offending values so a message says what was wrong without a
//! debugger. Network-internal tensor errors arrive as [`PolicyError::Candle`].

use std::path::PathBuf;

/// Errors of the scheduler, trainer, checkpoints and inference API.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// A tensor operation inside candle failed (shape or dtype error, backend failure).
    #[error("tensor error: {0}")]
    Candle(#[from] candle_core::Error),
    /// A configuration value is invalid.
    #[error("invalid config: {field} = {value}: {reason}")]
    InvalidConfig {
        /// The config field, e.g. `"batch_size"`.
        field: &'static str,
        /// The offending value, formatted.
        value: String,
        /// Why it is invalid.
        reason: String,
    },
    /// A diffusion timestep outside `0..num_train_timesteps`.
    #[error("diffusion timestep {timestep} out of range 0..{num_train_timesteps}")]
    TimestepOutOfRange {
        /// The offending timestep.
        timestep: usize,
        /// The scheduler's number of training timesteps.
        num_train_timesteps: usize,
    },
    /// A reading or writing a file failed.
    #[error("I/O error on {path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A file that must exist in a checkpoint directory is missing.
    #[error("checkpoint {dir}: missing file {file}")]
    MissingFile {
        /// The checkpoint directory.
        dir: PathBuf,
        /// The missing file name.
        file: String,
    },
    /// A file could not be parsed (bad JSON, truncated safetensors, ...).
    #[error("corrupt file {path}: {message}")]
    CorruptFile {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        message: String,
    },
    /// A tensor the model needs is not in the weights file.
    #[error("{path}: missing tensor `{name}`")]
    MissingTensor {
        /// The weights file.
        path: PathBuf,
        /// The tensor name.
        name: String,
    },
    /// A tensor in a weights file has a different shape than the model expects.
    #[error("{path}: tensor `{name}` has shape {found:?}, the model expects {expected:?}")]
    TensorShapeMismatch {
        /// The weights file.
        path: PathBuf,
        /// The tensor name.
        name: String,
        /// The shape the model was built with.
        expected: Vec<usize>,
        /// The shape in the file.
        found: Vec<usize>,
    },
    /// A checkpoint was trained on another dataset than the one given for resuming.
    #[error(
        "dataset hash mismatch: checkpoint was trained on {checkpoint:?}, dataset is {dataset:?}"
    )]
    DatasetHashMismatch {
        /// Hash stored in the checkpoint.
        checkpoint: Option<String>,
        /// Hash of the dataset offered now.
        dataset: Option<String>,
    },
    /// The checkpoint's training configuration or model differs from what resuming expects.
    #[error("checkpoint mismatch in {what}: checkpoint has {checkpoint}, now {now}")]
    CheckpointMismatch {
        /// What differs, e.g. `"model config"`.
        what: &'static str,
        /// The checkpoint's value, formatted.
        checkpoint: String,
        /// The current value, formatted.
        now: String,
    },
    /// A batch or observation has the wrong size.
    #[error("{what}: expected {expected}, got {found}")]
    ShapeMismatch {
        /// What was checked, e.g. `"low_dim observation of env 3"`.
        what: String,
        /// Expected size or shape, formatted.
        expected: String,
        /// Found size or shape, formatted.
        found: String,
    },
    /// An environment index is not below the number of environments set by `reset`.
    #[error("environment index {index} out of range (policy was reset for {n_envs} environments)")]
    EnvIndex {
        /// The offending index.
        index: usize,
        /// Number of environments.
        n_envs: usize,
    },
    /// A non-finite value (NaN or infinity) appeared where it must not.
    #[error("non-finite value in {what}")]
    NonFinite {
        /// Where, e.g. `"training loss at step 17"`.
        what: String,
    },
    /// The episode store, sampler or normalizer of `olx_core::dataset` failed (reading a
    /// batch, an out-of-range window, a malformed store); the dataset error is the source.
    #[error("dataset error: {0}")]
    Dataset(#[from] olx_core::dataset::DatasetError),
    /// An environment failed (PPO rollouts).
    #[error("environment: {0}")]
    Env(#[from] olx_core::env::EnvError),
    /// A training source could not be built from a dataset (missing key, wrong kind, ...);
    /// the source error is chained.
    #[error("training source: {0}")]
    Source(#[from] crate::train::SourceError),
    /// The dataset has too few samples for the requested batches.
    #[error("dataset too small: {what}")]
    DatasetTooSmall {
        /// What was needed, e.g. `"4 samples for one training batch of 64"`.
        what: String,
    },
}

/// Result alias of olx-policy's diffusion machinery.
pub type Result<T> = std::result::Result<T, PolicyError>;

impl PolicyError {
    /// Wraps an I/O error with the path it happened on.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }

    /// Builds an [`PolicyError::InvalidConfig`].
    pub fn config(
        field: &'static str,
        value: impl std::fmt::Display,
        reason: impl Into<String>,
    ) -> Self {
        Self::InvalidConfig {
            field,
            value: value.to_string(),
            reason: reason.into(),
        }
    }
}
