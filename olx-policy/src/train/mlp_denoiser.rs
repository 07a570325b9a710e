//! A small MLP denoiser implementing [`NoiseModel`]: a fast model for tests and toy tasks.
//!
//! - `encode_frames`: `Linear(D_o → F)` + SiLU on each low-dim frame, `(N, D_o) → (N, F)`.
//! - `condition`: flattens the history `(B, T_o, F) → (B, T_o·F)` and appends `extra` `(B, D_c)`,
//!   giving [`Conditioning::Global`].
//! - `predict_noise`: MLP on `[flatten(x_t) (B, T·D_a) | sinusoidal step embedding (B, E) |
//!   cond]` → `(B, T, D_a)`; SiLU between layers.

use candle_core::{DType, Tensor};
use candle_nn::{linear, Linear, Module, VarBuilder};
use serde::{Deserialize, Serialize};

use crate::config::ModelConfig;
use crate::noise_model::{Conditioning, FrameFeatures, Frames, NoiseModel};

/// Shape and width of an [`MlpDenoiser`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MlpDenoiserConfig {
    /// `T_o`.
    pub n_obs_steps: usize,
    /// `T` (length of the denoised sequence).
    pub horizon: usize,
    /// `D_a`.
    pub action_dim: usize,
    /// `D_o` (low-dim observation size).
    pub obs_dim: usize,
    /// `D_c` of the optional per-sample conditioning (0: none).
    pub extra_dim: usize,
    /// Per-frame feature size `F`.
    pub feature_dim: usize,
    /// Hidden width of the denoiser MLP.
    pub hidden: usize,
    /// Number of hidden layers (≥ 1).
    pub depth: usize,
    /// Size of the diffusion-step embedding `E` (even, ≥ 4).
    pub step_embed_dim: usize,
}

impl MlpDenoiserConfig {
    /// A config with `F = 16`, hidden 128, depth 2, `E = 32`.
    pub fn small(n_obs_steps: usize, horizon: usize, action_dim: usize, obs_dim: usize) -> Self {
        Self {
            n_obs_steps,
            horizon,
            action_dim,
            obs_dim,
            extra_dim: 0,
            feature_dim: 16,
            hidden: 128,
            depth: 2,
            step_embed_dim: 32,
        }
    }
}

/// The MLP denoiser (see the module doc for shapes).
pub struct MlpDenoiser {
    cfg: MlpDenoiserConfig,
    encoder: Linear,
    layers: Vec<Linear>,
    out: Linear,
}

impl ModelConfig for MlpDenoiserConfig {
    type Model = MlpDenoiser;

    fn build(&self, vb: VarBuilder) -> candle_core::Result<MlpDenoiser> {
        let c = self;
        if c.n_obs_steps == 0 || c.horizon == 0 || c.action_dim == 0 || c.obs_dim == 0 {
            candle_core::bail!(
                "MlpDenoiserConfig: n_obs_steps, horizon, action_dim, obs_dim must be > 0: {c:?}"
            );
        }
        if c.depth == 0 || c.step_embed_dim < 4 || c.step_embed_dim % 2 != 0 {
            candle_core::bail!(
                "MlpDenoiserConfig: depth ≥ 1 and an even step_embed_dim ≥ 4 needed: {c:?}"
            );
        }
        let encoder = linear(c.obs_dim, c.feature_dim, vb.pp("encoder"))?;
        let d_in = c.horizon * c.action_dim
            + c.step_embed_dim
            + c.n_obs_steps * c.feature_dim
            + c.extra_dim;
        let mut layers = Vec::with_capacity(c.depth);
        let mut d = d_in;
        for i in 0..c.depth {
            layers.push(linear(d, c.hidden, vb.pp(format!("layers.{i}")))?);
            d = c.hidden;
        }
        let out = linear(d, c.horizon * c.action_dim, vb.pp("out"))?;
        Ok(MlpDenoiser {
            cfg: c.clone(),
            encoder,
            layers,
            out,
        })
    }
}

/// Diffusion-step sinusoidal embedding of diffusion_policy: `half = E/2`,
/// `f_i = exp(−ln(10000)·i/(half − 1))`, `[sin(t f) | cos(t f)]`; `(B,)` u32 → `(B, E)` f32.
pub fn step_embedding(timesteps: &Tensor, dim: usize) -> candle_core::Result<Tensor> {
    let half = dim / 2;
    let dev = timesteps.device();
    let scale = (10000f64).ln() / (half as f64 - 1.0).max(1.0);
    let freqs: Vec<f32> = (0..half)
        .map(|i| (-(i as f64) * scale).exp() as f32)
        .collect();
    let freqs = Tensor::from_vec(freqs, (1, half), dev)?;
    let t = timesteps.to_dtype(DType::F32)?.unsqueeze(1)?;
    let arg = t.broadcast_mul(&freqs)?;
    Tensor::cat(&[arg.sin()?, arg.cos()?], 1)
}

impl NoiseModel for MlpDenoiser {
    fn n_obs_steps(&self) -> usize {
        self.cfg.n_obs_steps
    }
    fn horizon(&self) -> usize {
        self.cfg.horizon
    }
    fn action_dim(&self) -> usize {
        self.cfg.action_dim
    }
    fn n_short_steps(&self) -> usize {
        0
    }

    fn encode_frames(&self, frames: &Frames, _train: bool) -> candle_core::Result<FrameFeatures> {
        let Some(x) = &frames.low_dim else {
            candle_core::bail!("MlpDenoiser needs low-dim observations");
        };
        Ok(FrameFeatures {
            long: self.encoder.forward(x)?.silu()?,
            short: None,
        })
    }

    fn condition(
        &self,
        history: &FrameFeatures,
        extra: Option<&Tensor>,
        _train: bool,
    ) -> candle_core::Result<Conditioning> {
        let h = history.long.flatten_from(1)?;
        let c = match (extra, self.cfg.extra_dim) {
            (Some(e), d) if d > 0 => Tensor::cat(&[&h, e], 1)?,
            (None, 0) => h,
            (e, d) => candle_core::bail!(
                "MlpDenoiser: extra conditioning of size {d} expected, got {:?}",
                e.map(|e| e.dims().to_vec())
            ),
        };
        Ok(Conditioning::Global(c))
    }

    fn predict_noise(
        &self,
        noisy: &Tensor,
        timesteps: &Tensor,
        cond: &Conditioning,
        _train: bool,
    ) -> candle_core::Result<Tensor> {
        let Conditioning::Global(c) = cond else {
            candle_core::bail!("MlpDenoiser takes global conditioning");
        };
        let (b, t, d) = noisy.dims3()?;
        let emb = step_embedding(timesteps, self.cfg.step_embed_dim)?;
        let mut x = Tensor::cat(&[&noisy.flatten_from(1)?, &emb, c], 1)?;
        for l in &self.layers {
            x = l.forward(&x)?.silu()?;
        }
        self.out.forward(&x)?.reshape((b, t, d))
    }
}
