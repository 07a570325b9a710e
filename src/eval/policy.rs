//! What the evaluation loop drives ([`ChunkPolicy`]) and its adapters: the diffusion policy
//! ([`DiffusionAdapter`]), any closure acting on an observation history ([`HistoryPolicy`]) and
//! scripted experts ([`ExpertPolicy`]).

use super::EvalError;
use olx_core::env::Observation;
use olx_experts::Expert;
use olx_policy::config::ModelConfig;
use olx_policy::policy::{EnvObs, ImageObs, Policy};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// A chunk of actions for one environment: `chunk[j]` is the action for `j` steps after the
/// observation it was computed from (each in the env's action units and length).
pub type Chunk = Vec<Vec<f64>>;

/// A policy that predicts chunks of actions for a batch of environments and keeps each
/// environment's observation history itself (see the [module doc](super) for the contract).
///
/// The loop calls, for environment slots `0..n_envs`: [`ChunkPolicy::reset`] once, then per
/// episode [`ChunkPolicy::reset_env`], and hands each observation of an episode exactly once, in
/// time order, to either [`ChunkPolicy::act_subset`] (when the env needs a chunk) or
/// [`ChunkPolicy::observe`]. The first observation after `reset_env` starts (pads) the history.
pub trait ChunkPolicy {
    /// Observation context length `T_o` (frames the policy conditions on).
    fn n_obs_steps(&self) -> usize;

    /// Length of the chunks [`ChunkPolicy::act_subset`] returns, if fixed; the loop checks it
    /// against `T_exec` before the first step. `None`: checked on each chunk only.
    fn chunk_len(&self) -> Option<usize> {
        None
    }

    /// Forgets everything and sets up `n_envs` environment slots.
    fn reset(&mut self, n_envs: usize) -> Result<(), EvalError>;

    /// Forgets the history of slot `env` (a new episode starts there). Errors with
    /// [`EvalError::EnvIndex`] when `env ≥ n_envs`.
    fn reset_env(&mut self, env: usize) -> Result<(), EvalError>;

    /// Reseeds the policy's own randomness (sampling noise), if it has any. Default: nothing.
    fn set_seed(&mut self, _seed: u64) {}

    /// Appends `obs[j]`, the newest observation of slot `envs[j]`, to that slot's history
    /// without acting.
    fn observe(&mut self, envs: &[usize], obs: &[&Observation]) -> Result<(), EvalError>;

    /// Appends `obs[j]` to the history of slot `envs[j]` and returns one chunk per queried slot
    /// (same order), aligned with that newest observation. `envs` are distinct.
    fn act_subset(&mut self, envs: &[usize], obs: &[&Observation])
        -> Result<Vec<Chunk>, EvalError>;
}

impl<P: ChunkPolicy + ?Sized> ChunkPolicy for Box<P> {
    fn n_obs_steps(&self) -> usize {
        (**self).n_obs_steps()
    }
    fn chunk_len(&self) -> Option<usize> {
        (**self).chunk_len()
    }
    fn reset(&mut self, n_envs: usize) -> Result<(), EvalError> {
        (**self).reset(n_envs)
    }
    fn reset_env(&mut self, env: usize) -> Result<(), EvalError> {
        (**self).reset_env(env)
    }
    fn set_seed(&mut self, seed: u64) {
        (**self).set_seed(seed)
    }
    fn observe(&mut self, envs: &[usize], obs: &[&Observation]) -> Result<(), EvalError> {
        (**self).observe(envs, obs)
    }
    fn act_subset(
        &mut self,
        envs: &[usize],
        obs: &[&Observation],
    ) -> Result<Vec<Chunk>, EvalError> {
        (**self).act_subset(envs, obs)
    }
}

/// Per-slot observation histories of at most `t_o` frames, padded with the first frame.
#[derive(Debug, Clone)]
struct Histories {
    t_o: usize,
    slots: Vec<VecDeque<Observation>>,
}

impl Histories {
    fn new(t_o: usize) -> Self {
        Self {
            t_o,
            slots: Vec::new(),
        }
    }

    fn slot(&mut self, env: usize) -> Result<&mut VecDeque<Observation>, EvalError> {
        let n_envs = self.slots.len();
        self.slots
            .get_mut(env)
            .ok_or(EvalError::EnvIndex { index: env, n_envs })
    }

    /// Appends `obs` to slot `env` (a fresh history is filled with `t_o` copies) and returns
    /// the history, oldest first.
    fn push(&mut self, env: usize, obs: &Observation) -> Result<&[Observation], EvalError> {
        let t_o = self.t_o;
        let h = self.slot(env)?;
        if h.is_empty() {
            h.extend(std::iter::repeat_n(obs.clone(), t_o));
        } else {
            h.push_back(obs.clone());
            while h.len() > t_o {
                h.pop_front();
            }
        }
        Ok(h.make_contiguous())
    }
}

fn check_lengths(envs: &[usize], obs: &[&Observation]) -> Result<(), EvalError> {
    if envs.len() != obs.len() {
        return Err(EvalError::config(
            "obs",
            obs.len(),
            format!(
                "one observation per queried environment ({} indices)",
                envs.len()
            ),
        ));
    }
    Ok(())
}

/// Adapts a closure `f(env, history) -> chunk` acting on an observation history (oldest first,
/// exactly `T_o` frames, padded with the episode's first frame) to a [`ChunkPolicy`]. The
/// history lives here.
///
/// ```
/// use olx::eval::{ChunkPolicy, HistoryPolicy};
/// use olx_core::env::Observation;
///
/// // Closed loop: one action, the negated newest position.
/// let mut p = HistoryPolicy::new(2, |_env, h: &[Observation]| Ok(vec![vec![-h[1].proprio[0]]]));
/// p.reset(1).unwrap();
/// let o = Observation { proprio: vec![0.5], ..Default::default() };
/// assert_eq!(p.act_subset(&[0], &[&o]).unwrap(), vec![vec![vec![-0.5]]]);
/// ```
pub struct HistoryPolicy<F> {
    histories: Histories,
    chunk_len: Option<usize>,
    f: F,
}

impl<F> HistoryPolicy<F>
where
    F: FnMut(usize, &[Observation]) -> Result<Chunk, EvalError>,
{
    /// A policy with context `t_o` frames (at least 1; 0 is treated as 1) acting through `f`.
    pub fn new(t_o: usize, f: F) -> Self {
        Self {
            histories: Histories::new(t_o.max(1)),
            chunk_len: None,
            f,
        }
    }

    /// Declares the length of the chunks `f` returns (checked against `T_exec` up front).
    pub fn with_chunk_len(mut self, len: usize) -> Self {
        self.chunk_len = Some(len);
        self
    }
}

impl<F> ChunkPolicy for HistoryPolicy<F>
where
    F: FnMut(usize, &[Observation]) -> Result<Chunk, EvalError>,
{
    fn n_obs_steps(&self) -> usize {
        self.histories.t_o
    }
    fn chunk_len(&self) -> Option<usize> {
        self.chunk_len
    }
    fn reset(&mut self, n_envs: usize) -> Result<(), EvalError> {
        self.histories.slots = vec![VecDeque::new(); n_envs];
        Ok(())
    }
    fn reset_env(&mut self, env: usize) -> Result<(), EvalError> {
        self.histories.slot(env)?.clear();
        Ok(())
    }
    fn observe(&mut self, envs: &[usize], obs: &[&Observation]) -> Result<(), EvalError> {
        check_lengths(envs, obs)?;
        for (&e, o) in envs.iter().zip(obs) {
            self.histories.push(e, o)?;
        }
        Ok(())
    }
    fn act_subset(
        &mut self,
        envs: &[usize],
        obs: &[&Observation],
    ) -> Result<Vec<Chunk>, EvalError> {
        check_lengths(envs, obs)?;
        let mut out = Vec::with_capacity(envs.len());
        for (&e, o) in envs.iter().zip(obs) {
            let h = self.histories.push(e, o)?;
            out.push((self.f)(e, h)?);
        }
        Ok(out)
    }
}

/// Evaluates scripted experts with the same loop: one expert per environment slot (made by a
/// factory), acting on the last `t_o` observations (padded at reset). Each call returns a chunk
/// of one action, so experts run closed loop (`T_exec = 1`; a longer `T_exec` is a
/// [`EvalError::ChunkTooShort`] error).
///
/// Expert seeds: the `n`-th [`ChunkPolicy::reset_env`] of slot `env` resets that slot's expert
/// with [`olx_experts::derive_seed`]`(seed, &[env, n])`, `seed` being the last
/// [`ChunkPolicy::set_seed`] (0 before any), so experts with latent variables draw fresh ones
/// every episode, reproducibly for a given loop.
pub struct ExpertPolicy<X, M> {
    histories: Histories,
    experts: Vec<X>,
    make: M,
    seed: u64,
    episodes: Vec<u64>,
}

impl<X: Expert, M: FnMut() -> X> ExpertPolicy<X, M> {
    /// Experts made by `make`, seeing the last `t_o` observations (at least 1).
    pub fn new(t_o: usize, make: M) -> Self {
        Self {
            histories: Histories::new(t_o.max(1)),
            experts: Vec::new(),
            make,
            seed: 0,
            episodes: Vec::new(),
        }
    }
}

impl<X: Expert, M: FnMut() -> X> ChunkPolicy for ExpertPolicy<X, M> {
    fn n_obs_steps(&self) -> usize {
        self.histories.t_o
    }
    fn chunk_len(&self) -> Option<usize> {
        Some(1)
    }
    fn reset(&mut self, n_envs: usize) -> Result<(), EvalError> {
        self.histories.slots = vec![VecDeque::new(); n_envs];
        self.experts = (0..n_envs).map(|_| (self.make)()).collect();
        self.episodes = vec![0; n_envs];
        Ok(())
    }
    fn reset_env(&mut self, env: usize) -> Result<(), EvalError> {
        self.histories.slot(env)?.clear();
        let n = self.episodes[env];
        self.episodes[env] += 1;
        let seed = olx_experts::derive_seed(self.seed, &[env as u64, n]);
        self.experts[env].reset(seed);
        Ok(())
    }
    fn set_seed(&mut self, seed: u64) {
        self.seed = seed;
    }
    fn observe(&mut self, envs: &[usize], obs: &[&Observation]) -> Result<(), EvalError> {
        check_lengths(envs, obs)?;
        for (&e, o) in envs.iter().zip(obs) {
            self.histories.push(e, o)?;
        }
        Ok(())
    }
    fn act_subset(
        &mut self,
        envs: &[usize],
        obs: &[&Observation],
    ) -> Result<Vec<Chunk>, EvalError> {
        check_lengths(envs, obs)?;
        let mut out = Vec::with_capacity(envs.len());
        for (&e, o) in envs.iter().zip(obs) {
            let h = self.histories.push(e, o)?;
            out.push(vec![self.experts[e].act(h)]);
        }
        Ok(out)
    }
}

/// A field of an [`Observation`] that can feed the diffusion policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObsField {
    /// [`Observation::proprio`], as is.
    Proprio,
    /// [`Observation::privileged`], as is.
    Privileged,
    /// [`Observation::privileged`] read as planar poses `(x, y, yaw)`, each written as
    /// `(x, y, cos yaw, sin yaw)`: a network input without the ±π wrap of the raw angle (e.g.
    /// the Push-T block). A trailing partial triple is dropped.
    PrivilegedPlanar,
    /// [`Observation::proprio`] without its `len` values from `start` (e.g. FurnitureSimOneLeg's
    /// robot state without the velocities); a range past the vector's end removes less.
    ProprioWithout {
        /// First index removed.
        start: usize,
        /// Number of values removed.
        len: usize,
    },
    /// `len` values of [`Observation::privileged`] from `start` (e.g. Kitchen's noisy object
    /// state or its plan one-hot); the part of the range past the vector's end is dropped.
    PrivilegedSlice {
        /// First index.
        start: usize,
        /// Number of values.
        len: usize,
    },
}

impl ObsField {
    /// Appends this field of `obs` to `out` (see the variants for the encoding).
    pub fn write(self, obs: &Observation, out: &mut Vec<f64>) {
        match self {
            Self::Proprio => out.extend_from_slice(&obs.proprio),
            Self::Privileged => out.extend_from_slice(&obs.privileged),
            Self::PrivilegedPlanar => {
                for p in obs.privileged.chunks_exact(3) {
                    out.extend_from_slice(&[p[0], p[1], p[2].cos(), p[2].sin()]);
                }
            }
            Self::ProprioWithout { start, len } => {
                let n = obs.proprio.len();
                out.extend_from_slice(&obs.proprio[..start.min(n)]);
                out.extend_from_slice(&obs.proprio[(start + len).min(n)..]);
            }
            Self::PrivilegedSlice { start, len } => {
                let n = obs.privileged.len();
                out.extend_from_slice(&obs.privileged[start.min(n)..(start + len).min(n)]);
            }
        }
    }

    /// This field of `obs` as a new vector.
    pub fn values(self, obs: &Observation) -> Vec<f64> {
        let mut out = Vec::new();
        self.write(obs, &mut out);
        out
    }
}

/// Which observation fields feed the diffusion policy. Default: the `proprio` vector as the
/// low-dim input, no images, no extra conditioning.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct PolicyInputs {
    /// Concatenated (in this order) into `EnvObs::low_dim`; empty means no low-dim input.
    pub low_dim: Vec<ObsField>,
    /// Concatenated into `EnvObs::extra` (per-episode conditioning); empty means none.
    pub extra: Vec<ObsField>,
    /// Pass the camera images (RGB8 HWC → CHW floats in `[0, 1]`).
    pub images: bool,
}

impl Default for PolicyInputs {
    fn default() -> Self {
        Self {
            low_dim: vec![ObsField::Proprio],
            extra: Vec::new(),
            images: false,
        }
    }
}

impl PolicyInputs {
    /// Converts one observation into the policy's input frame.
    pub fn env_obs(&self, obs: &Observation) -> EnvObs {
        let concat = |fields: &[ObsField]| -> Option<Vec<f32>> {
            (!fields.is_empty()).then(|| {
                fields
                    .iter()
                    .flat_map(|f| f.values(obs))
                    .map(|v| v as f32)
                    .collect()
            })
        };
        let images = if self.images {
            obs.images
                .iter()
                .map(|im| {
                    let (h, w) = (im.height as usize, im.width as usize);
                    let mut data = vec![0.0f32; 3 * h * w];
                    for (p, px) in im.rgb.chunks_exact(3).enumerate().take(h * w) {
                        for (c, &v) in px.iter().enumerate() {
                            data[c * h * w + p] = f32::from(v) / 255.0;
                        }
                    }
                    ImageObs {
                        height: h,
                        width: w,
                        data,
                    }
                })
                .collect()
        } else {
            Vec::new()
        };
        EnvObs {
            low_dim: concat(&self.low_dim),
            images,
            extra: concat(&self.extra),
        }
    }
}

/// [`ChunkPolicy`] for a trained `olx_policy::policy::Policy`: converts observations with
/// [`PolicyInputs`] and returns the whole executable part `pred[T_o−1 ..]` (`T_p` actions) of
/// each prediction; the loop executes its first `T_exec`.
///
/// The history lives in the wrapped `Policy` (it caches encoder features).
/// [`ChunkPolicy::observe`] — a frame between two refills — goes to
/// [`Policy::observe_subset`]: the frame is encoded (one batched encoder call) and appended, no
/// DDIM pass runs, so histories hold exactly the `T_o` frames of consecutive steps at the cost
/// of one encoder call per step. With `T_o = 1` the frame is dropped instead (the history is the
/// newest frame only, which the next refill replaces). [`DiffusionAdapter::query_frames_only`]
/// drops every observed frame: then the history holds the frames of the last `T_o` refills, a
/// different (strided) context that is only the paper's semantics when `T_exec = 1`.
pub struct DiffusionAdapter<C: ModelConfig> {
    policy: Policy<C>,
    inputs: PolicyInputs,
    query_frames_only: bool,
}

impl<C: ModelConfig> DiffusionAdapter<C> {
    /// Wraps `policy`, setting its executed horizon to the longest legal one (`T − T_o + 1`).
    /// Errors with [`EvalError::Policy`] if the policy rejects it.
    pub fn new(mut policy: Policy<C>, inputs: PolicyInputs) -> Result<Self, EvalError> {
        let max = policy.max_exec_horizon();
        policy.set_exec_horizon(max).map_err(EvalError::policy)?;
        Ok(Self {
            policy,
            inputs,
            query_frames_only: false,
        })
    }

    /// Feeds only the frames at which a chunk is predicted, i.e. a strided history (see the
    /// type doc); off by default.
    pub fn query_frames_only(mut self, yes: bool) -> Self {
        self.query_frames_only = yes;
        self
    }

    /// Switches the wrapped policy's feature cache (see
    /// `olx_policy::policy::Policy::set_feature_cache`); on by default.
    pub fn feature_cache(mut self, on: bool) -> Self {
        self.policy.set_feature_cache(on);
        self
    }

    /// The wrapped policy.
    pub fn policy(&self) -> &Policy<C> {
        &self.policy
    }

    fn predict(&mut self, envs: &[usize], obs: &[&Observation]) -> Result<Vec<Chunk>, EvalError> {
        check_lengths(envs, obs)?;
        let frames: Vec<EnvObs> = obs.iter().map(|o| self.inputs.env_obs(o)).collect();
        let chunk = self
            .policy
            .act_subset(envs, &frames)
            .map_err(EvalError::policy)?;
        Ok((0..chunk.n_envs)
            .map(|i| {
                (0..chunk.steps)
                    .map(|k| chunk.action(i, k).iter().map(|&v| f64::from(v)).collect())
                    .collect()
            })
            .collect())
    }
}

impl<C: ModelConfig> ChunkPolicy for DiffusionAdapter<C> {
    fn n_obs_steps(&self) -> usize {
        self.policy.n_obs_steps()
    }
    fn chunk_len(&self) -> Option<usize> {
        Some(self.policy.exec_horizon())
    }
    fn reset(&mut self, n_envs: usize) -> Result<(), EvalError> {
        self.policy.reset(n_envs);
        Ok(())
    }
    fn reset_env(&mut self, env: usize) -> Result<(), EvalError> {
        self.policy.reset_env(env).map_err(EvalError::policy)
    }
    fn set_seed(&mut self, seed: u64) {
        self.policy.set_seed(seed);
    }
    fn observe(&mut self, envs: &[usize], obs: &[&Observation]) -> Result<(), EvalError> {
        check_lengths(envs, obs)?;
        if self.query_frames_only || self.policy.n_obs_steps() <= 1 || envs.is_empty() {
            return Ok(());
        }
        let frames: Vec<EnvObs> = obs.iter().map(|o| self.inputs.env_obs(o)).collect();
        self.policy
            .observe_subset(envs, &frames)
            .map_err(EvalError::policy)
    }
    fn act_subset(
        &mut self,
        envs: &[usize],
        obs: &[&Observation],
    ) -> Result<Vec<Chunk>, EvalError> {
        self.predict(envs, obs)
    }
}
