//! Training configuration with presets, and the [`ModelConfig`] trait that ties a serde network
//! config to the network it builds (so checkpoints can rebuild the model they were trained with).

use candle_nn::VarBuilder;
use serde::{de::DeserializeOwned, Deserialize, Serialize};

use crate::error::{PolicyError, Result};
use crate::noise_model::NoiseModel;
use crate::scheduler::SchedulerConfig;
use crate::train::optim::{AdamWConfig, EmaConfig};

/// A serializable network configuration that builds a [`NoiseModel`] from a `VarBuilder`.
///
/// Implemented by the MLP test denoiser ([`crate::train::mlp_denoiser::MlpDenoiserConfig`]) and
/// meant for the U-Net `NetConfig`; training, checkpoints and [`crate::policy::Policy`] are
/// generic over it.
pub trait ModelConfig: Serialize + DeserializeOwned + Clone + std::fmt::Debug + PartialEq {
    /// The network type.
    type Model: NoiseModel;
    /// Builds the network with parameters under `vb` (names must be stable across versions).
    fn build(&self, vb: VarBuilder) -> candle_core::Result<Self::Model>;
}

/// How the diffusion policy is trained (defaults = the paper's settings, see [`TrainConfig::paper`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TrainConfig {
    /// Seed of weight init, shuffling, timesteps and noise.
    pub seed: u64,
    /// Number of passes over the training windows.
    pub num_epochs: usize,
    /// Training batch size.
    pub batch_size: usize,
    /// Drop the last incomplete batch of each epoch.
    pub drop_last: bool,
    /// AdamW settings.
    pub optimizer: AdamWConfig,
    /// Linear warmup steps of the cosine LR schedule.
    pub warmup_steps: u64,
    /// Global gradient-norm clip (`None`: no clipping).
    pub grad_clip: Option<f64>,
    /// EMA of the weights (used for validation, checkpoint selection and inference).
    pub ema: EmaConfig,
    /// Noise scheduler (DDPM for training, DDIM for sampling share it).
    pub scheduler: SchedulerConfig,
    /// DDIM steps for validation and inference.
    pub num_inference_steps: usize,
    /// Validation DDIM MSE every this many epochs (epoch 0 included, and the last epoch).
    pub val_every: usize,
    /// Checkpoint every this many epochs (epoch 0 included, and the last epoch).
    pub checkpoint_every: usize,
    /// Keep the best `top_k` checkpoints by validation DDIM MSE (plus `latest`).
    pub top_k: usize,
    /// Size of the fixed validation batch.
    pub val_batch_size: usize,
    /// Show a progress bar (only drawn when stderr is a terminal).
    pub progress: bool,
    /// Precision of the training forward pass (default `f32`; `bf16` is the paper's autocast,
    /// see [`crate::autocast`]). Weights, optimizer state, validation and inference stay `f32`.
    pub precision: Precision,
}

/// Numeric precision of a network's matrix products (serialized as `"f32"` / `"bf16"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// Everything in `f32` (the default; the fastest on a CPU).
    #[default]
    F32,
    /// bf16 autocast: matmuls and 2-D convolutions in bf16 with `f32` weights and gradients,
    /// as PyTorch's `torch.autocast(dtype=torch.bfloat16)`. Worth it on a GPU with bf16 tensor
    /// cores; slower on a CPU.
    Bf16,
}

impl Precision {
    /// The autocast dtype (`None` for full precision), for [`crate::autocast::with_autocast`].
    pub fn autocast(self) -> Option<candle_core::DType> {
        match self {
            Precision::F32 => None,
            Precision::Bf16 => Some(candle_core::DType::BF16),
        }
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self::paper()
    }
}

impl TrainConfig {
    /// The paper's settings: batch 64, AdamW 1e-4 (β 0.95, 0.999, wd 1e-6), cosine with 500
    /// warmup steps, grad clip 1.0, EMA (power 0.75, max 0.9999), DDPM-100 / DDIM-10,
    /// validation and checkpoints every 5 epochs, top 5. `num_epochs` is 3000 (set it from the
    /// step budget: `ceil(total_steps / batches_per_epoch)`).
    pub fn paper() -> Self {
        Self {
            seed: 42,
            num_epochs: 3000,
            batch_size: 64,
            drop_last: true,
            optimizer: AdamWConfig::default(),
            warmup_steps: 500,
            grad_clip: Some(1.0),
            ema: EmaConfig::default(),
            scheduler: SchedulerConfig::default(),
            num_inference_steps: 10,
            val_every: 5,
            checkpoint_every: 5,
            top_k: 5,
            val_batch_size: 64,
            progress: true,
            precision: Precision::F32,
        }
    }

    /// Minutes on a 2-core laptop: same math, 50 epochs of batch 32, 100 warmup steps,
    /// a faster EMA (max decay 0.999) so short runs are not dominated by the initial weights,
    /// validation and checkpoints every 10 epochs, top 3.
    pub fn laptop() -> Self {
        Self {
            num_epochs: 50,
            batch_size: 32,
            warmup_steps: 100,
            ema: EmaConfig {
                max_value: 0.999,
                ..EmaConfig::default()
            },
            val_every: 10,
            checkpoint_every: 10,
            top_k: 3,
            val_batch_size: 32,
            ..Self::paper()
        }
    }

    /// Checks every field; errors name the first bad one.
    pub fn validate(&self) -> Result<()> {
        let pos = |field: &'static str, v: usize| {
            if v == 0 {
                Err(PolicyError::config(field, v, "must be at least 1"))
            } else {
                Ok(())
            }
        };
        pos("num_epochs", self.num_epochs)?;
        pos("batch_size", self.batch_size)?;
        pos("val_every", self.val_every)?;
        pos("checkpoint_every", self.checkpoint_every)?;
        pos("top_k", self.top_k)?;
        pos("val_batch_size", self.val_batch_size)?;
        pos("num_inference_steps", self.num_inference_steps)?;
        let o = &self.optimizer;
        if !(o.lr.is_finite() && o.lr > 0.0) {
            return Err(PolicyError::config(
                "optimizer.lr",
                o.lr,
                "must be finite and > 0",
            ));
        }
        for (f, b) in [("optimizer.beta1", o.beta1), ("optimizer.beta2", o.beta2)] {
            if !(0.0..1.0).contains(&b) {
                return Err(PolicyError::config(f, b, "must be in [0, 1)"));
            }
        }
        if o.eps.is_nan() || o.eps <= 0.0 {
            return Err(PolicyError::config("optimizer.eps", o.eps, "must be > 0"));
        }
        if o.weight_decay.is_nan() || o.weight_decay < 0.0 {
            return Err(PolicyError::config(
                "optimizer.weight_decay",
                o.weight_decay,
                "must be >= 0",
            ));
        }
        if let Some(c) = self.grad_clip {
            if c.is_nan() || c <= 0.0 {
                return Err(PolicyError::config("grad_clip", c, "must be > 0"));
            }
        }
        let e = &self.ema;
        if !(e.inv_gamma > 0.0 && e.power > 0.0 && e.min_value <= e.max_value && e.max_value < 1.0)
        {
            return Err(PolicyError::config(
                "ema",
                format!("{e:?}"),
                "needs inv_gamma > 0, power > 0, min <= max < 1",
            ));
        }
        let n = self.scheduler.num_train_timesteps;
        if self.num_inference_steps > n {
            return Err(PolicyError::config(
                "num_inference_steps",
                self.num_inference_steps,
                format!("must not exceed scheduler.num_train_timesteps = {n}"),
            ));
        }
        Ok(())
    }
}

impl ModelConfig for crate::net::NetConfig {
    type Model = crate::net::DiffusionNet;

    fn build(&self, vb: VarBuilder) -> candle_core::Result<crate::net::DiffusionNet> {
        crate::net::DiffusionNet::new(self, vb)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn precision_reads_lowercase_and_defaults_to_f32_for_older_configs() {
        let mut json = serde_json::to_value(TrainConfig::laptop()).unwrap();
        assert_eq!(json["precision"], "f32");
        json.as_object_mut().unwrap().remove("precision");
        let old: TrainConfig = serde_json::from_value(json.clone()).unwrap();
        assert_eq!(old.precision, Precision::F32);
        json["precision"] = "bf16".into();
        let bf: TrainConfig = serde_json::from_value(json.clone()).unwrap();
        assert_eq!(bf.precision, Precision::Bf16);
        assert_eq!(bf.precision.autocast(), Some(candle_core::DType::BF16));
        json["precision"] = "fp8".into();
        let err = serde_json::from_value::<TrainConfig>(json).unwrap_err();
        assert!(err.to_string().contains("fp8"), "{err}");
    }
}
