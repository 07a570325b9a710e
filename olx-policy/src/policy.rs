//! Batched inference from a checkpoint: observation histories, per-frame feature caching,
//! DDIM sampling and the past-token slice.
//!
//! For each environment the policy keeps the per-frame encoder features of its last `T_o`
//! observations (at reset the history is padded with the first frame, whose features are simply
//! repeated). Each call encodes only the newest frame of each queried environment, normalizes
//! inputs, samples all queried environments in one DDIM pass, unnormalizes, and returns the
//! executable actions `pred[T_o−1 .. T_o−1+T_exec]`: index `T_o − 1` is the action aligned with
//! the newest observation, indices below it are re-predicted past actions.
//!
//! Frames between two refills of an action queue go through [`Policy::observe_subset`]: one
//! batched encoder call appends them to the histories without running the denoiser, so a
//! rollout costs one DDIM pass per chunk, not per step.
//!
//! The feature cache (the robot's "cache observation embeddings for future inference calls")
//! can be switched off with [`Policy::set_feature_cache`]: the policy then keeps the raw frames
//! and encodes all `T_o` of them at every prediction, as an uncached implementation would.
//! Both give the same actions; the cache only saves encoder work.
//!
//! ```no_run
//! use olx_policy::policy::{EnvObs, Policy};
//! use olx_policy::train::mlp_denoiser::MlpDenoiserConfig;
//!
//! # fn main() -> olx_policy::error::Result<()> {
//! let mut policy = Policy::<MlpDenoiserConfig>::load("runs/toy/checkpoints/latest")?;
//! policy.set_exec_horizon(8)?;
//! policy.reset(2);
//! let obs = vec![EnvObs::low_dim(vec![0.0; 4]), EnvObs::low_dim(vec![0.5; 4])];
//! let chunk = policy.act(&obs)?; // (2 envs, 8 steps, D_a)
//! println!("first action of env 1: {:?}", chunk.action(1, 0));
//! # Ok(()) }
//! ```

use std::collections::VecDeque;
use std::path::Path;

use candle_core::{Device, Tensor};

use crate::checkpoint::{self, CheckpointMeta, WeightSet};
use crate::config::ModelConfig;
use crate::error::{PolicyError, Result};
use crate::noise_model::{Conditioning, FrameFeatures, Frames, NoiseModel};
use crate::scheduler::{Ddim, NoiseSchedule};
use crate::train::data::{MinMax, Normalization};
use crate::train::rng::SeededRng;

/// Runs DDIM from `noise` `(B, T, D_a)` with `model` under conditioning `cond` (eval mode),
/// returning normalized actions `(B, T, D_a)`.
pub fn sample_ddim<M: NoiseModel>(
    model: &M,
    ddim: &Ddim,
    cond: &Conditioning,
    noise: &Tensor,
) -> Result<Tensor> {
    ddim.sample(noise, |x, ts| Ok(model.predict_noise(x, ts, cond, false)?))
}

/// One camera image, channels first, values in `[0, 1]`.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageObs {
    /// Height in pixels.
    pub height: usize,
    /// Width in pixels.
    pub width: usize,
    /// `3·H·W` values, CHW order.
    pub data: Vec<f32>,
}

/// One environment's newest observation frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct EnvObs {
    /// Low-dim observation `D_o` in raw units (normalized by the policy).
    pub low_dim: Option<Vec<f32>>,
    /// One image per camera.
    pub images: Vec<ImageObs>,
    /// Per-episode conditioning `D_c` (e.g. Kitchen's subtask one-hot), passed through.
    pub extra: Option<Vec<f32>>,
}

impl EnvObs {
    /// A frame with only a low-dim observation.
    pub fn low_dim(x: Vec<f32>) -> Self {
        Self {
            low_dim: Some(x),
            ..Self::default()
        }
    }
}

/// Actions for several environments: `n_envs × steps × action_dim`, raw units, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct ActionChunk {
    /// Number of environments (in the order queried).
    pub n_envs: usize,
    /// Actions per environment.
    pub steps: usize,
    /// `D_a`.
    pub action_dim: usize,
    /// The values.
    pub data: Vec<f32>,
}

impl ActionChunk {
    /// All actions of the `i`-th queried environment, `steps·D_a` values (empty if out of range).
    pub fn env(&self, i: usize) -> &[f32] {
        let n = self.steps * self.action_dim;
        self.data.get(i * n..(i + 1) * n).unwrap_or(&[])
    }
    /// Action `k` of the `i`-th queried environment, `D_a` values (empty if out of range).
    pub fn action(&self, i: usize, k: usize) -> &[f32] {
        if k >= self.steps {
            return &[];
        }
        let e = self.env(i);
        e.get(k * self.action_dim..(k + 1) * self.action_dim)
            .unwrap_or(&[])
    }
}

/// A full prediction: all `T` actions and where the executable part starts.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// All `T` predicted actions per environment (past tokens first).
    pub full: ActionChunk,
    /// Index of the action aligned with the newest observation, `T_o − 1`.
    pub exec_start: usize,
    /// The executed actions `full[exec_start .. exec_start + T_exec]`.
    pub exec: ActionChunk,
}

#[derive(Debug, Clone, Default)]
struct EnvHistory {
    long: VecDeque<Tensor>,
    short: VecDeque<Tensor>,
    /// The raw frames, kept instead of features while the feature cache is off.
    raw: VecDeque<EnvObs>,
}

/// A trained diffusion policy ready for batched rollouts (see the module doc).
pub struct Policy<C: ModelConfig> {
    model: C::Model,
    meta: CheckpointMeta<C>,
    ddim: Ddim,
    device: Device,
    n_exec: usize,
    rng: SeededRng,
    envs: Vec<EnvHistory>,
    /// Whether per-frame features are cached (default) or every prediction re-encodes the
    /// whole history.
    feature_cache: bool,
    /// `(scale, offset)` of the low-dim normalizer, `(D_o,)` each, uploaded once at load.
    low_dim_norm: Option<(Tensor, Tensor)>,
    /// `(scale, offset)` of the action normalizer, `(D_a,)` each, uploaded once at load.
    action_norm: (Tensor, Tensor),
}

/// Uploads a min–max normalizer's `(scale, offset)` vectors (`normalized = x·scale + offset`).
fn norm_tensors(n: &MinMax, device: &Device) -> Result<(Tensor, Tensor)> {
    let d = n.dim();
    Ok((
        Tensor::from_slice(n.scale(), d, device)?,
        Tensor::from_slice(n.offset(), d, device)?,
    ))
}

impl<C: ModelConfig> Policy<C> {
    /// Loads the EMA weights of checkpoint directory `dir` on the CPU (see [`Policy::load_on`]).
    pub fn load(dir: impl AsRef<Path>) -> Result<Self> {
        Self::load_on(dir, &Device::Cpu)
    }

    /// Loads the EMA weights of checkpoint directory `dir` on `device`. The executable horizon
    /// starts at `min(8, T_p)`, the noise seed at 0, with one environment. Errors: missing or
    /// corrupt files, missing tensors, shape mismatches (typed, naming file and tensor).
    pub fn load_on(dir: impl AsRef<Path>, device: &Device) -> Result<Self> {
        let loaded = checkpoint::load_frozen_model::<C>(dir.as_ref(), WeightSet::Ema, device)?;
        let meta = loaded.meta;
        let schedule = NoiseSchedule::new(meta.train.scheduler.clone())?;
        let ddim = Ddim::new(schedule, meta.train.num_inference_steps)?;
        let t_p = meta.n_pred_steps;
        let low_dim_norm = match &meta.normalization.low_dim {
            Some(n) => Some(norm_tensors(n, device)?),
            None => None,
        };
        // Actions the demos never varied come out as their constant (`unnormalize_actions`).
        let (scale, offset) = meta.normalization.action.unnormalize_actions();
        let d = scale.len();
        let action_norm = (
            Tensor::from_slice(&scale, d, device)?,
            Tensor::from_slice(&offset, d, device)?,
        );
        Ok(Self {
            low_dim_norm,
            action_norm,
            model: loaded.model,
            n_exec: t_p.min(8),
            meta,
            ddim,
            device: device.clone(),
            rng: SeededRng::derived(0, "policy-noise"),
            envs: vec![EnvHistory::default()],
            feature_cache: true,
        })
    }

    /// The checkpoint metadata (configs, normalizers, training log).
    pub fn meta(&self) -> &CheckpointMeta<C> {
        &self.meta
    }
    /// The network.
    pub fn model(&self) -> &C::Model {
        &self.model
    }
    /// The normalizers.
    pub fn normalization(&self) -> &Normalization {
        &self.meta.normalization
    }
    /// `T_o`.
    pub fn n_obs_steps(&self) -> usize {
        self.model.n_obs_steps()
    }
    /// `T`.
    pub fn horizon(&self) -> usize {
        self.model.horizon()
    }
    /// `T_p = T − T_o + 1`, the largest legal `T_exec`.
    pub fn max_exec_horizon(&self) -> usize {
        self.horizon() + 1 - self.n_obs_steps()
    }
    /// The executed horizon `T_exec`.
    pub fn exec_horizon(&self) -> usize {
        self.n_exec
    }
    /// Sets `T_exec`; errors unless `1 ≤ t ≤ T − T_o + 1`.
    pub fn set_exec_horizon(&mut self, t: usize) -> Result<()> {
        let max = self.max_exec_horizon();
        if t == 0 || t > max {
            return Err(PolicyError::config(
                "exec_horizon",
                t,
                format!("must be in 1..={max} (T − T_o + 1)"),
            ));
        }
        self.n_exec = t;
        Ok(())
    }
    /// Reseeds the sampling noise (same seed + same calls ⇒ same actions).
    pub fn set_seed(&mut self, seed: u64) {
        self.rng = SeededRng::derived(seed, "policy-noise");
    }
    /// Switches the per-frame feature cache on (the default) or off. Off, the policy keeps the
    /// raw frames and encodes the whole `T_o`-frame history at every prediction (`T_o` times
    /// the encoder work of a cached call); the actions are the same up to float rounding.
    /// Forgets all histories, as [`Policy::reset`] does, keeping the number of environments.
    pub fn set_feature_cache(&mut self, on: bool) {
        self.feature_cache = on;
        self.reset(self.envs.len());
    }

    /// Whether the per-frame feature cache is on.
    pub fn feature_cache(&self) -> bool {
        self.feature_cache
    }

    /// Number of environments set by the last [`Policy::reset`].
    pub fn n_envs(&self) -> usize {
        self.envs.len()
    }

    /// Forgets all histories and sets up `n_envs` environments.
    pub fn reset(&mut self, n_envs: usize) {
        self.envs = vec![EnvHistory::default(); n_envs];
    }

    /// Forgets environment `i`'s history (its next frame pads the new history).
    pub fn reset_env(&mut self, i: usize) -> Result<()> {
        let n_envs = self.envs.len();
        let e = self
            .envs
            .get_mut(i)
            .ok_or(PolicyError::EnvIndex { index: i, n_envs })?;
        *e = EnvHistory::default();
        Ok(())
    }

    /// Actions for every environment: `obs[i]` is environment `i`'s newest frame
    /// (`obs.len() == n_envs`). Returns `T_exec` actions per environment.
    pub fn act(&mut self, obs: &[EnvObs]) -> Result<ActionChunk> {
        let idx: Vec<usize> = (0..obs.len()).collect();
        if obs.len() != self.envs.len() {
            return Err(PolicyError::ShapeMismatch {
                what: "observations for act".into(),
                expected: format!("{} (one per environment)", self.envs.len()),
                found: obs.len().to_string(),
            });
        }
        Ok(self.predict_subset(&idx, obs)?.exec)
    }

    /// Actions for the environments `env_indices` only (e.g. those whose action queue ran out);
    /// `obs[j]` is the newest frame of environment `env_indices[j]`. Other environments'
    /// histories are untouched. Errors as [`Policy::observe_subset`].
    pub fn act_subset(&mut self, env_indices: &[usize], obs: &[EnvObs]) -> Result<ActionChunk> {
        Ok(self.predict_subset(env_indices, obs)?.exec)
    }

    /// Appends `obs[j]`, the newest frame of environment `env_indices[j]`, to that
    /// environment's feature history without sampling actions: the new frames are encoded in
    /// one batched encoder call, the denoiser does not run and no sampling noise is drawn. The
    /// first frame after [`Policy::reset`] / [`Policy::reset_env`] pads the history with `T_o`
    /// copies, exactly as in [`Policy::act_subset`], so a history built here equals one built by
    /// predictions on the same frames. Errors: [`PolicyError::ShapeMismatch`] when
    /// `obs.len() != env_indices.len()`, an index repeats, or a frame has the wrong low-dim
    /// length or image count/shape; [`PolicyError::EnvIndex`] for an index `≥ n_envs`.
    pub fn observe_subset(&mut self, env_indices: &[usize], obs: &[EnvObs]) -> Result<()> {
        self.check_query(env_indices, obs)?;
        if obs.is_empty() {
            return Ok(());
        }
        if !self.feature_cache {
            self.append_raw(env_indices, obs);
            return Ok(());
        }
        let frames = self.frames(obs)?;
        let feats = self.model.encode_frames(&frames, false)?;
        self.append_history(env_indices, &feats)
    }

    /// Like [`Policy::act_subset`], also returning the whole `T`-step prediction.
    pub fn predict_subset(&mut self, env_indices: &[usize], obs: &[EnvObs]) -> Result<Prediction> {
        self.check_query(env_indices, obs)?;
        let b = obs.len();
        if b == 0 {
            let empty = ActionChunk {
                n_envs: 0,
                steps: 0,
                action_dim: self.model.action_dim(),
                data: vec![],
            };
            return Ok(Prediction {
                full: empty.clone(),
                exec_start: self.n_obs_steps() - 1,
                exec: empty,
            });
        }
        let extra = self.extra(obs)?;
        let history = if self.feature_cache {
            let frames = self.frames(obs)?;
            let feats = self.model.encode_frames(&frames, false)?;
            self.append_history(env_indices, &feats)?;
            self.stack_history(env_indices)?
        } else {
            // Check the new frames before they join the histories.
            self.frames(obs)?;
            self.append_raw(env_indices, obs);
            self.encode_raw_history(env_indices)?
        };
        let cond = self.model.condition(&history, extra.as_ref(), false)?;
        let (t, da) = (self.horizon(), self.model.action_dim());
        let noise = self.rng.randn(&[b, t, da], &self.device)?;
        let x = sample_ddim(&self.model, &self.ddim, &cond, &noise)?;
        let (scale, offset) = &self.action_norm;
        let pred = x.broadcast_sub(offset)?.broadcast_div(scale)?;
        let data: Vec<f32> = pred.flatten_all()?.to_vec1()?;
        let start = self.n_obs_steps() - 1;
        let mut exec = Vec::with_capacity(b * self.n_exec * da);
        for e in 0..b {
            let base = e * t * da;
            exec.extend_from_slice(&data[base + start * da..base + (start + self.n_exec) * da]);
        }
        Ok(Prediction {
            full: ActionChunk {
                n_envs: b,
                steps: t,
                action_dim: da,
                data,
            },
            exec_start: start,
            exec: ActionChunk {
                n_envs: b,
                steps: self.n_exec,
                action_dim: da,
                data: exec,
            },
        })
    }

    fn check_query(&self, env_indices: &[usize], obs: &[EnvObs]) -> Result<()> {
        if env_indices.len() != obs.len() {
            return Err(PolicyError::ShapeMismatch {
                what: "observations for the queried environments".into(),
                expected: format!("one observation per index ({} indices)", env_indices.len()),
                found: format!("{} observations", obs.len()),
            });
        }
        let n_envs = self.envs.len();
        let mut seen = vec![false; n_envs];
        for &i in env_indices {
            if i >= n_envs {
                return Err(PolicyError::EnvIndex { index: i, n_envs });
            }
            if seen[i] {
                return Err(PolicyError::ShapeMismatch {
                    what: "queried environment indices".into(),
                    expected: "distinct environment indices".into(),
                    found: format!("{i} repeated"),
                });
            }
            seen[i] = true;
        }
        Ok(())
    }

    /// Packs the frames into batched tensors (low-dim normalized with the cached normalizer).
    fn frames(&self, obs: &[EnvObs]) -> Result<Frames> {
        let b = obs.len();
        let low_dim = match (&self.meta.normalization.low_dim, &self.low_dim_norm) {
            (Some(norm), Some((scale, offset))) => {
                let d = norm.dim();
                let mut v = Vec::with_capacity(b * d);
                for (i, o) in obs.iter().enumerate() {
                    match &o.low_dim {
                        Some(x) if x.len() == d => v.extend_from_slice(x),
                        other => {
                            return Err(PolicyError::ShapeMismatch {
                                what: format!("low-dim observation {i}"),
                                expected: format!("{d} values"),
                                found: format!("{:?}", other.as_ref().map(|x| x.len())),
                            })
                        }
                    }
                }
                let x = Tensor::from_vec(v, (b, d), &self.device)?;
                Some(x.broadcast_mul(scale)?.broadcast_add(offset)?)
            }
            _ => None,
        };
        let n_cam = obs[0].images.len();
        if let Some((i, o)) = obs
            .iter()
            .enumerate()
            .find(|(_, o)| o.images.len() != n_cam)
        {
            return Err(PolicyError::ShapeMismatch {
                what: format!("camera images of observation {i}"),
                expected: format!("{n_cam} images (as observation 0)"),
                found: o.images.len().to_string(),
            });
        }
        let mut images = Vec::with_capacity(n_cam);
        for c in 0..n_cam {
            let (h, w) = (obs[0].images[c].height, obs[0].images[c].width);
            let mut v = Vec::with_capacity(b * 3 * h * w);
            for (i, o) in obs.iter().enumerate() {
                match o.images.get(c) {
                    Some(im) if im.height == h && im.width == w && im.data.len() == 3 * h * w => {
                        v.extend_from_slice(&im.data)
                    }
                    other => {
                        return Err(PolicyError::ShapeMismatch {
                            what: format!("image {c} of observation {i}"),
                            expected: format!("3×{h}×{w}"),
                            found: format!(
                                "{:?}",
                                other.map(|im| (im.height, im.width, im.data.len()))
                            ),
                        })
                    }
                }
            }
            images.push(Tensor::from_vec(v, (b, 3, h, w), &self.device)?);
        }
        Ok(Frames { low_dim, images })
    }

    fn extra(&self, obs: &[EnvObs]) -> Result<Option<Tensor>> {
        let Some(first) = &obs[0].extra else {
            if let Some(i) = obs.iter().position(|o| o.extra.is_some()) {
                return Err(PolicyError::ShapeMismatch {
                    what: format!("extra conditioning of observation {i}"),
                    expected: "none (observation 0 has none)".into(),
                    found: "a vector".into(),
                });
            }
            return Ok(None);
        };
        let d = first.len();
        let mut v = Vec::with_capacity(obs.len() * d);
        for (i, o) in obs.iter().enumerate() {
            match &o.extra {
                Some(x) if x.len() == d => v.extend_from_slice(x),
                other => {
                    return Err(PolicyError::ShapeMismatch {
                        what: format!("extra conditioning of observation {i}"),
                        expected: format!("{d} values"),
                        found: format!("{:?}", other.as_ref().map(|x| x.len())),
                    })
                }
            }
        }
        Ok(Some(Tensor::from_vec(v, (obs.len(), d), &self.device)?))
    }

    /// Appends row `j` of the new per-frame features `(B, F)` to environment `env_indices[j]`'s
    /// history, padding a fresh history with `T_o` (long) / `T_s` (short) copies.
    fn append_history(&mut self, env_indices: &[usize], feats: &FrameFeatures) -> Result<()> {
        let t_o = self.n_obs_steps();
        let t_s = self.model.n_short_steps().min(t_o);
        fn push(h: &mut VecDeque<Tensor>, f: Tensor, len: usize) {
            if h.is_empty() {
                h.extend(std::iter::repeat_n(f, len));
            } else {
                h.push_back(f);
                while h.len() > len {
                    h.pop_front();
                }
            }
        }
        for (j, &i) in env_indices.iter().enumerate() {
            let long = feats.long.get(j)?;
            let short = match &feats.short {
                Some(s) => Some(s.get(j)?),
                None => None,
            };
            let h = &mut self.envs[i];
            push(&mut h.long, long, t_o);
            if let Some(f) = short {
                push(&mut h.short, f, t_s);
            }
        }
        Ok(())
    }

    /// Appends `obs[j]` to environment `env_indices[j]`'s raw-frame history (uncached mode),
    /// padding a fresh history with `T_o` copies.
    fn append_raw(&mut self, env_indices: &[usize], obs: &[EnvObs]) {
        let t_o = self.n_obs_steps();
        for (&i, o) in env_indices.iter().zip(obs) {
            let raw = &mut self.envs[i].raw;
            if raw.is_empty() {
                raw.extend(std::iter::repeat_n(o.clone(), t_o));
            } else {
                raw.push_back(o.clone());
                while raw.len() > t_o {
                    raw.pop_front();
                }
            }
        }
    }

    /// Encodes the whole raw history of `env_indices` in one batched encoder call into
    /// `(B, T_o, F)` / `(B, T_s, F_s)` (uncached mode).
    fn encode_raw_history(&self, env_indices: &[usize]) -> Result<FrameFeatures> {
        let b = env_indices.len();
        let t_o = self.n_obs_steps();
        let t_s = self.model.n_short_steps().min(t_o);
        let all: Vec<EnvObs> = env_indices
            .iter()
            .flat_map(|&i| self.envs[i].raw.iter().cloned())
            .collect();
        let feats = self.model.encode_frames(&self.frames(&all)?, false)?;
        let long = feats.long.reshape((b, t_o, ()))?;
        let short = match feats.short {
            Some(s) => Some(s.reshape((b, t_o, ()))?.narrow(1, t_o - t_s, t_s)?),
            None => None,
        };
        Ok(FrameFeatures { long, short })
    }

    /// Stacks the histories of `env_indices` into `(B, T_o, F)` / `(B, T_s, F_s)` with one
    /// stack per encoder (the per-frame tensors are shared, not copied, until then).
    fn stack_history(&self, env_indices: &[usize]) -> Result<FrameFeatures> {
        let b = env_indices.len();
        let long: Vec<&Tensor> = env_indices
            .iter()
            .flat_map(|&i| self.envs[i].long.iter())
            .collect();
        let short: Vec<&Tensor> = env_indices
            .iter()
            .flat_map(|&i| self.envs[i].short.iter())
            .collect();
        let stack = |v: &[&Tensor]| -> Result<Tensor> {
            let n = v.len() / b.max(1);
            Ok(Tensor::stack(v, 0)?.reshape((b, n, ()))?)
        };
        Ok(FrameFeatures {
            long: stack(&long)?,
            short: if short.is_empty() {
                None
            } else {
                Some(stack(&short)?)
            },
        })
    }
}

/// The U-Net diffusion policy (`DiffusionNet` built from a `NetConfig`).
pub type DiffusionPolicy = Policy<crate::net::NetConfig>;
