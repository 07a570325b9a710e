//! Errors of the evaluation loop and the sweep.

use olx_core::env::EnvError;
use std::path::PathBuf;

/// Errors of rollouts and sweeps. Each variant carries the offending values.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A configuration value out of its range.
    #[error("invalid evaluation setting {field} = {value}: {reason}")]
    InvalidConfig {
        /// Name of the setting (e.g. `t_exec`).
        field: &'static str,
        /// Its value, formatted.
        value: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A policy returned a chunk shorter than the loop needs (`T_exec`, plus the latency steps).
    #[error(
        "policy returned a chunk of {len} actions for env {env}, but T_exec = {t_exec} \
         (+ {latency} latency steps) needs {needed}"
    )]
    ChunkTooShort {
        /// Environment slot.
        env: usize,
        /// Length of the chunk.
        len: usize,
        /// Execution horizon asked for.
        t_exec: usize,
        /// Latency steps emulated.
        latency: usize,
        /// Actions needed.
        needed: usize,
    },
    /// A policy returned a different number of chunks than environments asked.
    #[error("policy returned {got} chunks for a query of {expected} environments")]
    ChunkCount {
        /// Environments queried.
        expected: usize,
        /// Chunks returned.
        got: usize,
    },
    /// An environment slot index outside `0..n_envs`.
    #[error("environment index {index} out of range (n_envs = {n_envs})")]
    EnvIndex {
        /// The index.
        index: usize,
        /// Number of environments.
        n_envs: usize,
    },
    /// An environment error that is not an episode outcome (e.g. an action of the wrong length).
    #[error("env {env} (seed {seed}): {source}")]
    Env {
        /// Environment slot.
        env: usize,
        /// Seed of the episode.
        seed: u64,
        /// The environment's error.
        source: EnvError,
    },
    /// The policy failed.
    #[error("policy failed: {0}")]
    Policy(#[source] Box<dyn std::error::Error + Send + Sync>),
    /// Creating an environment or loading a policy for a sweep failed.
    #[error("setting up {what}: {source}")]
    Setup {
        /// What was being set up (e.g. `policy markovian, checkpoint epoch5`).
        what: String,
        /// The cause.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// Writing a result file failed.
    #[error("writing {path}: {source}")]
    Io {
        /// File or folder.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Drawing the plot failed.
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
    /// Building the rayon thread pool failed.
    #[error("thread pool: {0}")]
    ThreadPool(String),
}

impl EvalError {
    /// Builds an [`EvalError::InvalidConfig`].
    pub(crate) fn config(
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

    /// Wraps any policy error.
    pub fn policy(e: impl std::error::Error + Send + Sync + 'static) -> Self {
        Self::Policy(Box::new(e))
    }
}
