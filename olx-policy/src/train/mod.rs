//! Training of diffusion policies: data contract, seeded RNG and init, AdamW + EMA, the
//! training loop with validation, top-k checkpoints and exact resume, and a small MLP denoiser.
//!
//! - [`data`]: [`data::BatchSource`] (what the trainer consumes), [`data::Normalization`].
//! - [`rng`], [`init`]: seeded randomness (candle's CPU RNG cannot be seeded).
//! - [`optim`]: AdamW, gradient clipping, cosine-with-warmup LR, EMA.
//! - [`trainer`]: the loop itself, [`trainer::Trainer`].
//! - [`toy`]: toy datasets that prove a policy learns.
//! - [`mlp_denoiser`]: a fast [`crate::noise_model::NoiseModel`] for tests and toys.
//! - [`zarr_source`]: [`zarr_source::SequenceSource`], the Zarr datasets as a [`data::BatchSource`].

pub mod data;
pub mod init;
pub mod mlp_denoiser;
pub mod optim;
pub mod rng;
pub mod toy;
pub mod trainer;
pub mod zarr_source;

pub use data::{Batch, BatchSource, Episode, InMemoryEpisodes, MinMax, Normalization};
pub use trainer::{TrainReport, Trainer};
pub use zarr_source::{SequenceSource, SourceError, SourceKeys};
