//! The contract between the networks (encoders + U-Nets) and the diffusion machinery
//! (training, sampling, inference).
//!
//! A Diffusion Policy network does three things, kept apart so that inference can cache
//! per-frame work:
//! 1. [`NoiseModel::encode_frames`] encodes observation frames one by one (the encoder is shared
//!    over time), giving per-frame features. Training folds time into the batch
//!    (`N = batch × T_o`); inference encodes only the newest frame of each environment (`N = batch`).
//! 2. [`NoiseModel::condition`] turns a history of per-frame features (`T_o` frames for the
//!    long-range encoder, the newest `T_s` for the optional short-range encoder) into the U-Net's
//!    conditioning: one global vector (FiLM) or a token sequence (cross-attention).
//! 3. [`NoiseModel::predict_noise`] predicts ε for a noisy action sequence at a diffusion step.

use candle_core::{Result, Tensor};

/// Observations of `N` frames, each tensor with the frame axis first.
#[derive(Debug, Clone)]
pub struct Frames {
    /// Low-dimensional observations, `(N, low_dim)` f32 (already normalized), if the policy uses any.
    pub low_dim: Option<Tensor>,
    /// One image tensor per camera, `(N, 3, H, W)` f32 in `[0, 1]`.
    pub images: Vec<Tensor>,
}

/// Per-frame features.
///
/// From [`NoiseModel::encode_frames`] the tensors are `(N, F)`; as the input of
/// [`NoiseModel::condition`] they are stacked over time: `long` is `(B, T_o, F)` (oldest first)
/// and `short` is `(B, T_s, F_s)` (the newest `T_s` frames, oldest first).
#[derive(Debug, Clone)]
pub struct FrameFeatures {
    /// Features of the long-range encoder (always present).
    pub long: Tensor,
    /// Features of the short-range encoder (double-encoder policies only).
    pub short: Option<Tensor>,
}

/// The U-Net's conditioning input.
#[derive(Debug, Clone)]
pub enum Conditioning {
    /// One vector per sample, `(B, C)`, for the FiLM U-Net.
    Global(Tensor),
    /// A token sequence per sample, `(B, N_tokens, C)`, for the cross-attention U-Net.
    Tokens(Tensor),
}

/// A network that predicts diffusion noise for action sequences, conditioned on observations.
pub trait NoiseModel {
    /// Number of observation frames `T_o` the policy is conditioned on.
    fn n_obs_steps(&self) -> usize;
    /// Length `T` of the denoised action sequence (`T_p + T_o − 1` with past-token prediction).
    fn horizon(&self) -> usize;
    /// Action dimension `D_a`.
    fn action_dim(&self) -> usize;
    /// Number of newest frames the short-range encoder sees (`T_s`), or 0 without one.
    fn n_short_steps(&self) -> usize;

    /// Restarts the network's own training randomness (random crops, dropouts) from `seed`.
    /// The trainer calls it before every optimizer step with a seed derived from
    /// `(train seed, global step)`, so a resumed run draws the same crops and dropout masks as
    /// an uninterrupted one. Default: nothing (a deterministic network).
    fn reseed(&self, _seed: u64) {}

    /// Encodes `N` frames independently. `train` enables random crops (center crops otherwise).
    fn encode_frames(&self, frames: &Frames, train: bool) -> Result<FrameFeatures>;

    /// Builds the conditioning from a feature history (see [`FrameFeatures`] for shapes) and an
    /// optional per-sample conditioning vector `extra` `(B, D_c)` (e.g. Kitchen's subtask one-hot).
    /// `train` enables short-range dropout in double-encoder policies.
    fn condition(
        &self,
        history: &FrameFeatures,
        extra: Option<&Tensor>,
        train: bool,
    ) -> Result<Conditioning>;

    /// Predicts ε for `noisy` `(B, T, D_a)` at integer diffusion steps `timesteps` `(B,)` (u32);
    /// returns `(B, T, D_a)`.
    fn predict_noise(
        &self,
        noisy: &Tensor,
        timesteps: &Tensor,
        cond: &Conditioning,
        train: bool,
    ) -> Result<Tensor>;
}
