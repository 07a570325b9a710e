//! Episode datasets: recording, storing, splitting, sampling and normalizing demonstrations.
//!
//! The path data takes:
//! [`Episode`] (built step by step with [`EpisodeBuilder`]) → [`EpisodeStore`] on disk (Zarr v2,
//! diffusion_policy's `ReplayBuffer` layout, readable from Python `zarr` 2.x) → [`ReplayBuffer`]
//! in memory → [`split_episodes`] by episode → [`SequenceSampler`] windows with the authors'
//! padding → [`Normalizer`] (min–max to [−1, 1]) inside the policy.
//! [`DatasetHash`] identifies the data a checkpoint was trained on.
//!
//! Keys have a [`KeyKind`]: low-dim observations, RGB images (`u8`, `(H, W, 3)`), per-step
//! conditioning labels, and exactly one action key; see [`Schema`].
//!
//! ```
//! use olx_core::dataset::{Episode, EpisodeMeta, ReplayBuffer, SamplerConfig, Schema,
//!     SequenceSampler};
//! use std::sync::Arc;
//!
//! let schema = Schema::builder().low_dim("agent_pos", 2).action("action", 2).build()?;
//! let mut b = Episode::builder(&schema);
//! for t in 0..5 {
//!     b.push_f32("agent_pos", &[t as f32, 0.0])?;
//!     b.push_f32("action", &[t as f32 + 1.0, 0.0])?;
//! }
//! let episode = b.meta(EpisodeMeta { seed: 7, ..Default::default() }).build()?;
//! let buffer = Arc::new(ReplayBuffer::from_episodes(schema, [&episode])?);
//! // Horizon 4, T_o = 2, T_a = 2 with diffusion_policy's padding.
//! let sampler = SequenceSampler::new(buffer, SamplerConfig::diffusion_policy(4, 2, 2), None)?;
//! let sample = sampler.get(0)?;
//! assert_eq!(sample.obs["agent_pos"].shape(), &[2, 2]);
//! assert_eq!(sample.action.shape(), &[4, 2]);
//! # Ok::<(), olx_core::dataset::DatasetError>(())
//! ```

mod atomic_fs;
mod dp_import;
mod episode;
mod error;
pub mod hash;
mod lerobot;
mod normalizer;
mod replay;
mod sampler;
mod schema;
mod split;
pub mod store;

pub use dp_import::{import_replay_buffer, ImportReport, ReplayImport};
pub use episode::{ArrayData, Episode, EpisodeBuilder, EpisodeMeta, StepValue};
pub use error::{DatasetError, Result};
pub use hash::DatasetHash;
pub use lerobot::{
    export_lerobot, import_lerobot, LeRobotExport, LeRobotImport, LeRobotReport, LEROBOT_VERSION,
};
pub use normalizer::{FieldNormalizer, Normalizer, RANGE_EPS};
pub use replay::{Column, ReplayBuffer};
pub use sampler::{ActionPrePad, Batch, Sample, SamplerConfig, SequenceSampler, Window};
pub use schema::{DType, KeyKind, KeySpec, Schema, SchemaBuilder};
pub use split::{split_episodes, Split, SplitConfig};
pub use store::{Compression, EpisodeStore, StoreOptions};
