//! DDPM and DDIM noise schedulers with the numbers of diffusers v0.11.1.
//!
//! Diffusion Policy trains with DDPM (100 steps, `squaredcos_cap_v2` betas, ε-prediction) and
//! samples with DDIM (10 steps, η = 0). Both share one [`NoiseSchedule`] (betas, alphas and their
//! cumulative product, float32 like diffusers). Tensors are `(B, T, D_a)` action sequences;
//! timesteps are integer indices into the schedule.
//!
//! Exactness notes (research/policy.md §3): betas are computed in f64 and stored as f32;
//! `ᾱ = cumprod(1 − β)` is accumulated in f64 and rounded to f32 per element (PyTorch's CPU
//! cumprod accumulates float32 in double); every per-step coefficient is a float32 scalar, as in
//! diffusers where they are 0-d float32 tensors.

use candle_core::{DType, Device, Tensor};
use serde::{Deserialize, Serialize};

use crate::error::{PolicyError, Result};

/// How betas are laid out over the training timesteps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BetaSchedule {
    /// Cosine schedule of Nichol & Dhariwal, `β_i = min(1 − ᾱ((i+1)/N)/ᾱ(i/N), 0.999)` with
    /// `ᾱ(s) = cos²((s + 0.008)/1.008 · π/2)`. `beta_start`/`beta_end` are ignored.
    #[default]
    SquaredcosCapV2,
    /// Linear from `beta_start` to `beta_end`.
    Linear,
}

/// Scheduler configuration (the subset of diffusers' config that Diffusion Policy uses).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SchedulerConfig {
    /// Number of diffusion steps used in training `N` (100).
    pub num_train_timesteps: usize,
    /// Beta layout.
    pub beta_schedule: BetaSchedule,
    /// First beta of the linear schedule (ignored by the cosine one).
    pub beta_start: f64,
    /// Last beta of the linear schedule (ignored by the cosine one).
    pub beta_end: f64,
    /// Clip the predicted clean sample `x̂_0` to `[−1, 1]` at every reverse step.
    pub clip_sample: bool,
    /// DDIM: use `ᾱ_prev = 1` on the last step (otherwise `ᾱ_0`).
    pub set_alpha_to_one: bool,
    /// DDIM: offset added to every inference timestep.
    pub steps_offset: usize,
}

impl Default for SchedulerConfig {
    fn default() -> Self {
        Self {
            num_train_timesteps: 100,
            beta_schedule: BetaSchedule::SquaredcosCapV2,
            beta_start: 1e-4,
            beta_end: 0.02,
            clip_sample: true,
            set_alpha_to_one: true,
            steps_offset: 0,
        }
    }
}

/// The tabulated schedule: `β_t`, `α_t = 1 − β_t`, `ᾱ_t = Π_{s≤t} α_s`, all f32, `t = 0..N`.
#[derive(Debug, Clone)]
pub struct NoiseSchedule {
    config: SchedulerConfig,
    betas: Vec<f32>,
    alphas: Vec<f32>,
    alphas_cumprod: Vec<f32>,
}

fn cos_alpha_bar(s: f64) -> f64 {
    let c = ((s + 0.008) / 1.008 * std::f64::consts::FRAC_PI_2).cos();
    c * c
}

impl NoiseSchedule {
    /// Builds the schedule. Errors if `num_train_timesteps` is 0 or the linear betas are not in
    /// `(0, 1)`.
    pub fn new(config: SchedulerConfig) -> Result<Self> {
        let n = config.num_train_timesteps;
        if n == 0 {
            return Err(PolicyError::config(
                "num_train_timesteps",
                n,
                "must be at least 1",
            ));
        }
        let betas: Vec<f32> = match config.beta_schedule {
            BetaSchedule::SquaredcosCapV2 => (0..n)
                .map(|i| {
                    let t1 = i as f64 / n as f64;
                    let t2 = (i + 1) as f64 / n as f64;
                    (1.0 - cos_alpha_bar(t2) / cos_alpha_bar(t1)).min(0.999) as f32
                })
                .collect(),
            BetaSchedule::Linear => {
                for (field, v) in [
                    ("beta_start", config.beta_start),
                    ("beta_end", config.beta_end),
                ] {
                    if !(v > 0.0 && v < 1.0) {
                        return Err(PolicyError::config(field, v, "must be in (0, 1)"));
                    }
                }
                // torch.linspace in float32: start + i·step, step computed in f32.
                let (a, b) = (config.beta_start as f32, config.beta_end as f32);
                let step = if n > 1 { (b - a) / (n - 1) as f32 } else { 0.0 };
                (0..n).map(|i| a + step * i as f32).collect()
            }
        };
        let alphas: Vec<f32> = betas.iter().map(|b| 1.0 - b).collect();
        let mut acc = 1.0f64;
        let alphas_cumprod = alphas
            .iter()
            .map(|&a| {
                acc *= a as f64;
                acc as f32
            })
            .collect();
        Ok(Self {
            config,
            betas,
            alphas,
            alphas_cumprod,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &SchedulerConfig {
        &self.config
    }
    /// `β_t`, length `N`.
    pub fn betas(&self) -> &[f32] {
        &self.betas
    }
    /// `α_t = 1 − β_t`, length `N`.
    pub fn alphas(&self) -> &[f32] {
        &self.alphas
    }
    /// `ᾱ_t`, length `N`.
    pub fn alphas_cumprod(&self) -> &[f32] {
        &self.alphas_cumprod
    }
    /// Number of training timesteps `N`.
    pub fn num_train_timesteps(&self) -> usize {
        self.config.num_train_timesteps
    }

    fn check_t(&self, t: usize) -> Result<()> {
        if t >= self.num_train_timesteps() {
            return Err(PolicyError::TimestepOutOfRange {
                timestep: t,
                num_train_timesteps: self.num_train_timesteps(),
            });
        }
        Ok(())
    }

    /// Forward process `x_t = sqrt(ᾱ_t)·x_0 + sqrt(1 − ᾱ_t)·ε` per sample.
    ///
    /// `original` and `noise` are `(B, ...)` f32, `timesteps` holds one step per sample (length
    /// `B`). Errors on a timestep out of range or mismatched shapes.
    pub fn add_noise(
        &self,
        original: &Tensor,
        noise: &Tensor,
        timesteps: &[usize],
    ) -> Result<Tensor> {
        let dims = original.dims();
        if dims.first() != Some(&timesteps.len()) || noise.dims() != dims {
            return Err(PolicyError::ShapeMismatch {
                what: "add_noise inputs".into(),
                expected: format!(
                    "original and noise of equal shape with leading dim {}",
                    timesteps.len()
                ),
                found: format!("original {:?}, noise {:?}", dims, noise.dims()),
            });
        }
        let mut a = Vec::with_capacity(timesteps.len());
        let mut b = Vec::with_capacity(timesteps.len());
        for &t in timesteps {
            self.check_t(t)?;
            let ac = self.alphas_cumprod[t];
            a.push(ac.sqrt());
            b.push((1.0 - ac).sqrt());
        }
        let mut bshape = vec![1usize; dims.len()];
        bshape[0] = timesteps.len();
        let dev = original.device();
        let a = Tensor::from_vec(a, bshape.clone(), dev)?;
        let b = Tensor::from_vec(b, bshape, dev)?;
        Ok(original.broadcast_mul(&a)?.add(&noise.broadcast_mul(&b)?)?)
    }

    /// The training timesteps as a `(B,)` u32 tensor for [`crate::noise_model::NoiseModel::predict_noise`].
    pub fn timesteps_tensor(timesteps: &[usize], device: &Device) -> Result<Tensor> {
        let v: Vec<u32> = timesteps.iter().map(|&t| t as u32).collect();
        Ok(Tensor::from_vec(v, timesteps.len(), device)?)
    }

    /// `x̂_0 = (x_t − sqrt(1 − ᾱ_t)·ε̂)/sqrt(ᾱ_t)`, clipped to `[−1, 1]` if `clip_sample`.
    fn pred_original(&self, sample: &Tensor, eps: &Tensor, alpha_prod_t: f32) -> Result<Tensor> {
        let beta_prod_t = 1.0 - alpha_prod_t;
        let x0 = sample
            .sub(&eps.affine(beta_prod_t.sqrt() as f64, 0.0)?)?
            .affine(1.0 / alpha_prod_t.sqrt() as f64, 0.0)?;
        Ok(if self.config.clip_sample {
            x0.clamp(-1f32, 1f32)?
        } else {
            x0
        })
    }
}

/// DDPM ancestral sampler (`variance_type = fixed_small`), diffusers v0.11.1 semantics.
#[derive(Debug, Clone)]
pub struct Ddpm {
    schedule: NoiseSchedule,
}

impl Ddpm {
    /// Wraps a schedule.
    pub fn new(schedule: NoiseSchedule) -> Self {
        Self { schedule }
    }
    /// The schedule.
    pub fn schedule(&self) -> &NoiseSchedule {
        &self.schedule
    }
    /// Inference timesteps for `N` steps: `[N−1, …, 0]`.
    pub fn timesteps(&self) -> Vec<usize> {
        (0..self.schedule.num_train_timesteps()).rev().collect()
    }

    /// The `fixed_small` variance `max((1 − ᾱ_{t−1})/(1 − ᾱ_t)·β_t, 1e-20)` at step `t`.
    pub fn variance(&self, t: usize) -> Result<f32> {
        self.schedule.check_t(t)?;
        let ac = self.schedule.alphas_cumprod[t];
        let ac_prev = if t > 0 {
            self.schedule.alphas_cumprod[t - 1]
        } else {
            1.0
        };
        Ok(((1.0 - ac_prev) / (1.0 - ac) * self.schedule.betas[t]).max(1e-20))
    }

    /// One reverse step from `x_t` to `x_{t−1}` given the predicted noise `eps` (same shape as
    /// `sample`). `noise` (same shape, standard normal) is required for `t > 0` and ignored at
    /// `t = 0`, where the result is the (clipped) `x̂_0`. Errors on a bad `t` or missing noise.
    pub fn step(
        &self,
        eps: &Tensor,
        t: usize,
        sample: &Tensor,
        noise: Option<&Tensor>,
    ) -> Result<Tensor> {
        let s = &self.schedule;
        s.check_t(t)?;
        let ac = s.alphas_cumprod[t];
        let ac_prev = if t > 0 { s.alphas_cumprod[t - 1] } else { 1.0 };
        let beta_prod_t = 1.0 - ac;
        let beta_prod_prev = 1.0 - ac_prev;
        let x0 = s.pred_original(sample, eps, ac)?;
        let c0 = ac_prev.sqrt() * s.betas[t] / beta_prod_t;
        let ct = s.alphas[t].sqrt() * beta_prod_prev / beta_prod_t;
        let mean = x0
            .affine(c0 as f64, 0.0)?
            .add(&sample.affine(ct as f64, 0.0)?)?;
        if t == 0 {
            return Ok(mean);
        }
        let noise = noise.ok_or_else(|| PolicyError::ShapeMismatch {
            what: format!("DDPM step noise at t = {t}"),
            expected: format!("{:?}", sample.dims()),
            found: "none".into(),
        })?;
        let std = self.variance(t)?.sqrt();
        Ok(mean.add(&noise.affine(std as f64, 0.0)?)?)
    }
}

/// DDIM sampler (η = 0, deterministic), diffusers v0.11.1 "leading" timestep spacing.
#[derive(Debug, Clone)]
pub struct Ddim {
    schedule: NoiseSchedule,
    num_inference_steps: usize,
    timesteps: Vec<usize>,
}

impl Ddim {
    /// Sets up `num_inference_steps` steps: `ratio = N / K` (integer division), timesteps
    /// `[(K−1)·ratio, …, ratio, 0] + steps_offset` (for N = 100, K = 10: `[90, 80, …, 0]`).
    /// Errors if `K` is 0 or larger than `N`.
    pub fn new(schedule: NoiseSchedule, num_inference_steps: usize) -> Result<Self> {
        let n = schedule.num_train_timesteps();
        if num_inference_steps == 0 || num_inference_steps > n {
            return Err(PolicyError::config(
                "num_inference_steps",
                num_inference_steps,
                format!("must be in 1..={n}"),
            ));
        }
        let ratio = n / num_inference_steps;
        let offset = schedule.config.steps_offset;
        let timesteps: Vec<usize> = (0..num_inference_steps)
            .rev()
            .map(|i| i * ratio + offset)
            .collect();
        if let Some(&t) = timesteps.first() {
            schedule.check_t(t)?;
        }
        Ok(Self {
            schedule,
            num_inference_steps,
            timesteps,
        })
    }
    /// The schedule.
    pub fn schedule(&self) -> &NoiseSchedule {
        &self.schedule
    }
    /// The inference timesteps, largest first.
    pub fn timesteps(&self) -> &[usize] {
        &self.timesteps
    }
    /// Number of inference steps `K`.
    pub fn num_inference_steps(&self) -> usize {
        self.num_inference_steps
    }

    /// `ᾱ` of the step after `t`: `ᾱ_{t − N/K}`, or the final alpha (1 with `set_alpha_to_one`,
    /// else `ᾱ_0`) when that index is negative.
    pub fn alpha_prod_prev(&self, t: usize) -> f32 {
        let s = &self.schedule;
        let ratio = s.num_train_timesteps() / self.num_inference_steps;
        match t.checked_sub(ratio) {
            Some(p) => s.alphas_cumprod[p],
            None if s.config.set_alpha_to_one => 1.0,
            None => s.alphas_cumprod[0],
        }
    }

    /// One deterministic reverse step at timestep `t` (any value in `0..N`, usually one of
    /// [`Ddim::timesteps`]): `x_prev = sqrt(ᾱ_prev)·x̂_0 + sqrt(1 − ᾱ_prev)·ε̂` with the clipped `x̂_0`
    /// and the unclipped `ε̂`. Errors on a bad `t` or a shape mismatch.
    pub fn step(&self, eps: &Tensor, t: usize, sample: &Tensor) -> Result<Tensor> {
        let s = &self.schedule;
        s.check_t(t)?;
        let ac = s.alphas_cumprod[t];
        let ac_prev = self.alpha_prod_prev(t);
        let x0 = s.pred_original(sample, eps, ac)?;
        let dir = eps.affine((1.0 - ac_prev).sqrt() as f64, 0.0)?;
        Ok(x0.affine(ac_prev.sqrt() as f64, 0.0)?.add(&dir)?)
    }

    /// Runs the whole reverse process from `noise` `(B, T, D_a)` with a denoiser closure
    /// `eps(x_t, timesteps (B,) u32)`, returning the denoised sample (within `[−1, 1]` when
    /// `clip_sample`).
    pub fn sample<F>(&self, noise: &Tensor, mut eps: F) -> Result<Tensor>
    where
        F: FnMut(&Tensor, &Tensor) -> Result<Tensor>,
    {
        let b = noise.dim(0)?;
        let mut x = noise.to_dtype(DType::F32)?;
        for &t in &self.timesteps {
            let ts = Tensor::full(t as u32, b, noise.device())?;
            let e = eps(&x, &ts)?;
            x = self.step(&e, t, &x)?;
        }
        Ok(x)
    }
}
