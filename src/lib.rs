//! olx: open-loop execution studies.
//!
//! The root crate ties the workspace together: evaluation (rollouts with a context of `T_o`
//! observation frames and an execution horizon `T_exec`), success-horizon sweeps, statistics
//! tables and plots, and the `olx` command-line tool. The pieces it builds on are re-exported:
//!
//! - [`core`] (`olx-core`): the safe MuJoCo wrapper, rendering, datasets, statistics.
//! - [`tasks`] (`olx-tasks`): the benchmark scenes.
//! - [`experts`] (`olx-experts`): scripted experts and demonstration generation.
//! - [`policy`] (`olx-policy`): the candle Diffusion Policy.

pub use olx_core as core;
pub use olx_experts as experts;
pub use olx_policy as policy;
pub use olx_tasks as tasks;

pub mod catalog;
pub mod cli;
pub mod dagger;
pub mod demos;
pub mod eval;
pub mod evaluate;
pub mod experiment;
pub mod plot;
pub mod ppo_expert;
mod progress;
pub mod quickstart;
pub mod report;
pub mod rollout_log;
pub mod slurm;
pub mod teleop;
pub mod training;
pub mod video;
