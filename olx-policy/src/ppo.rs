//! Proximal Policy Optimization on olx environments, for Markovian RL experts (the paper's
//! Push-T expert is a PPO policy on state, after ManiSkill's `ppo_fast.py`).
//!
//! The policy is a Gaussian with a state-independent log standard deviation over actions
//! scaled to `[-1, 1]`; actor and critic are separate tanh MLPs (the paper's 3 × 256).
//! Observations are normalized by running statistics gathered from the rollouts. Each
//! iteration collects `n_steps` steps from each of the environments, computes GAE(λ)
//! advantages (a truncated episode is bootstrapped from the critic), and runs `epochs`
//! passes of clipped-surrogate minibatch updates, stopping early past `target_kl`. The
//! environments step in parallel (rayon, on the current pool); the weights are seeded, and
//! every random draw and reset seed is made in environment order on one thread, so a run
//! repeats exactly whatever the thread count (tested). The
//! caller supplies the observation features and the reward, so the same trainer serves any
//! task. A trained agent is saved to and loaded from a folder ([`ActorCritic::save`],
//! [`ActorCritic::load`]: `agent.safetensors` and `agent.json`).
//!
//! ```no_run
//! use olx_core::env::Env;
//! use olx_policy::ppo::{train_ppo, PpoConfig};
//!
//! /// Trains on any olx environments, with their proprioception as features and a sparse
//! /// success reward.
//! fn train<E: Env>(envs: &mut [E]) -> olx_policy::error::Result<()> {
//!     let (agent, report) = train_ppo(
//!         envs,
//!         |obs| obs.proprio.iter().map(|&v| v as f32).collect(),
//!         |_obs, step| if step.success { 1.0 } else { 0.0 },
//!         &PpoConfig::default(),
//!         |it| eprintln!("{} steps: success {:.2}", it.steps, it.success_rate),
//!     )?;
//!     println!("{} iterations, {} parameters", report.iterations.len(), agent.n_params());
//!     Ok(())
//! }
//! ```

use crate::checkpoint::{load_into_varmap, read_tensors, write_dir_atomic};
use crate::error::{PolicyError, Result};
use crate::train::init::SeededVarMap;
use crate::train::optim::{clip_grad_norm, AdamW, AdamWConfig};
use crate::train::rng::SeededRng;
use candle_core::{Device, Module, Tensor, Var};
use candle_nn::{Linear, VarBuilder, VarMap};
use olx_core::env::{Env, Observation, Step};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::Path;
use std::time::Instant;

/// The weights file of a saved agent (actor, critic and `log_std` by name).
pub const AGENT_WEIGHTS: &str = "agent.safetensors";
/// The settings file of a saved agent ([`AgentConfig`] as JSON).
pub const AGENT_CONFIG: &str = "agent.json";

/// Settings of [`train_ppo`] (every field has a default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PpoConfig {
    /// Environment steps in all (default 200 000).
    pub total_steps: usize,
    /// Steps collected from each environment per iteration (default 64).
    pub n_steps: usize,
    /// Passes over each iteration's data (default 8).
    pub epochs: usize,
    /// Minibatches per pass (default 8).
    pub minibatches: usize,
    /// Discount (default 0.99).
    pub gamma: f64,
    /// GAE λ (default 0.9).
    pub gae_lambda: f64,
    /// Clip range of the probability ratio (default 0.2).
    pub clip: f64,
    /// Learning rate of AdamW (default 3e-4).
    pub lr: f64,
    /// Entropy bonus (default 0.005).
    pub ent_coef: f64,
    /// Weight of the value loss (default 0.5).
    pub vf_coef: f64,
    /// Gradient clipping by global norm (default 0.5).
    pub max_grad_norm: f64,
    /// Stop an iteration's passes once the approximate KL exceeds this (default 0.1).
    pub target_kl: Option<f64>,
    /// Hidden widths of the actor and of the critic (default `[256, 256, 256]`).
    pub hidden: Vec<usize>,
    /// Initial log standard deviation of the actions in `[-1, 1]` units (default −0.5).
    pub init_log_std: f64,
    /// Seed of the weights, the action noise and the minibatch order (default 0).
    pub seed: u64,
    /// Episode `i` (over all environments) resets with seed `seed_base + i` (default 0).
    pub seed_base: u64,
    /// Stop after the iteration that passes this many seconds (default `None`: run to
    /// `total_steps`).
    pub time_limit_s: Option<f64>,
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            total_steps: 200_000,
            n_steps: 64,
            epochs: 8,
            minibatches: 8,
            gamma: 0.99,
            gae_lambda: 0.9,
            clip: 0.2,
            lr: 3e-4,
            ent_coef: 0.005,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            target_kl: Some(0.1),
            hidden: vec![256, 256, 256],
            init_log_std: -0.5,
            seed: 0,
            seed_base: 0,
            time_limit_s: None,
        }
    }
}

/// One iteration of training.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PpoIteration {
    /// Environment steps so far.
    pub steps: usize,
    /// Episodes that ended during this iteration.
    pub episodes: usize,
    /// Their success rate (NaN when none ended).
    pub success_rate: f64,
    /// Their mean return (NaN when none ended).
    pub mean_return: f64,
    /// Approximate KL of the last minibatch update.
    pub approx_kl: f64,
    /// Passes run before the KL stop.
    pub epochs_run: usize,
    /// Seconds since training started.
    pub elapsed_s: f64,
}

/// What [`train_ppo`] did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PpoReport {
    /// Every iteration, in order.
    pub iterations: Vec<PpoIteration>,
}

/// Running mean and variance of the observation features (Welford, merged per batch).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunningNorm {
    /// Mean per feature.
    pub mean: Vec<f64>,
    /// Variance per feature.
    pub var: Vec<f64>,
    /// Samples seen.
    pub count: f64,
}

impl RunningNorm {
    fn new(dim: usize) -> Self {
        Self {
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            count: 1e-4,
        }
    }

    /// Adds the rows of `x` (`dim` values each).
    fn update(&mut self, x: &[f32]) {
        let dim = self.mean.len();
        let n = (x.len() / dim) as f64;
        if n == 0.0 {
            return;
        }
        let mut mean = vec![0.0; dim];
        for row in x.chunks_exact(dim) {
            for (m, &v) in mean.iter_mut().zip(row) {
                *m += v as f64 / n;
            }
        }
        let mut var = vec![0.0; dim];
        for row in x.chunks_exact(dim) {
            for ((s, &v), m) in var.iter_mut().zip(row).zip(&mean) {
                *s += (v as f64 - m).powi(2) / n;
            }
        }
        let total = self.count + n;
        for j in 0..dim {
            let delta = mean[j] - self.mean[j];
            let m2 = self.var[j] * self.count + var[j] * n + delta * delta * self.count * n / total;
            self.mean[j] += delta * n / total;
            self.var[j] = m2 / total;
        }
        self.count = total;
    }

    fn apply(&self, x: &mut [f32]) {
        let dim = self.mean.len();
        for row in x.chunks_exact_mut(dim) {
            for ((v, m), s) in row.iter_mut().zip(&self.mean).zip(&self.var) {
                *v = (((*v as f64 - m) / (s + 1e-8).sqrt()).clamp(-10.0, 10.0)) as f32;
            }
        }
    }
}

/// What a saved agent needs besides its weights: the network's shape, the action bounds and
/// the observation normalizer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentConfig {
    /// Observation features.
    pub obs_dim: usize,
    /// Hidden widths of the actor and of the critic.
    pub hidden: Vec<usize>,
    /// Lower bounds of the env's action.
    pub act_low: Vec<f64>,
    /// Upper bounds of the env's action.
    pub act_high: Vec<f64>,
    /// The observation normalizer.
    pub norm: RunningNorm,
    /// Environment steps the agent was trained for.
    pub trained_steps: usize,
    /// The olx version that wrote it.
    pub olx_version: String,
}

/// The trained actor-critic.
pub struct ActorCritic {
    actor: Vec<Linear>,
    critic: Vec<Linear>,
    log_std: Var,
    varmap: VarMap,
    norm: RunningNorm,
    act_low: Vec<f64>,
    act_high: Vec<f64>,
    hidden: Vec<usize>,
    trained_steps: usize,
    device: Device,
}

impl std::fmt::Debug for ActorCritic {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ActorCritic")
            .field("obs_dim", &self.norm.mean.len())
            .field("hidden", &self.hidden)
            .field("act_dim", &self.act_low.len())
            .field("trained_steps", &self.trained_steps)
            .finish_non_exhaustive()
    }
}

fn mlp(x: &Tensor, layers: &[Linear]) -> candle_core::Result<Tensor> {
    let mut h = x.clone();
    for (i, l) in layers.iter().enumerate() {
        h = l.forward(&h)?;
        if i + 1 < layers.len() {
            h = h.tanh()?;
        }
    }
    Ok(h)
}

fn build_mlp(
    dims: &[usize],
    vb: &VarBuilder,
    name: &str,
    last_scale: f64,
) -> candle_core::Result<Vec<Linear>> {
    let mut out = Vec::new();
    for i in 0..dims.len() - 1 {
        let (fan_in, fan_out) = (dims[i], dims[i + 1]);
        // Uniform ±1/√fan_in (PyTorch's default), the output layer scaled down as the
        // ManiSkill baseline's orthogonal init with a small gain does.
        let bound =
            (1.0 / fan_in as f64).sqrt() * if i + 2 == dims.len() { last_scale } else { 1.0 };
        let init = candle_nn::Init::Uniform {
            lo: -bound,
            up: bound,
        };
        let w = vb.get_with_hints((fan_out, fan_in), &format!("{name}.{i}.weight"), init)?;
        let b = vb.get_with_hints(
            fan_out,
            &format!("{name}.{i}.bias"),
            candle_nn::Init::Const(0.0),
        )?;
        out.push(Linear::new(w, Some(b)));
    }
    Ok(out)
}

impl ActorCritic {
    fn new(
        obs_dim: usize,
        low: &[f64],
        high: &[f64],
        hidden: &[usize],
        init_log_std: f64,
        seed: u64,
    ) -> Result<Self> {
        let device = Device::Cpu;
        let varmap = VarMap::new();
        // Seeded per variable name (candle's own initializer cannot be seeded).
        let vb = SeededVarMap::var_builder(&varmap, seed, &device);
        let mut dims = vec![obs_dim];
        dims.extend(hidden);
        let mut actor_dims = dims.clone();
        actor_dims.push(low.len());
        let mut critic_dims = dims;
        critic_dims.push(1);
        let actor = build_mlp(&actor_dims, &vb, "actor", 0.01)?;
        let critic = build_mlp(&critic_dims, &vb, "critic", 1.0)?;
        vb.get_with_hints(low.len(), "log_std", candle_nn::Init::Const(init_log_std))?;
        let log_std = varmap
            .data()
            .lock()
            .expect("varmap lock")
            .get("log_std")
            .cloned()
            .expect("log_std was registered just above");
        Ok(Self {
            actor,
            critic,
            log_std,
            varmap,
            norm: RunningNorm::new(obs_dim),
            act_low: low.to_vec(),
            act_high: high.to_vec(),
            hidden: hidden.to_vec(),
            trained_steps: 0,
            device,
        })
    }

    /// The agent's settings, as [`ActorCritic::save`] writes them.
    pub fn config(&self) -> AgentConfig {
        AgentConfig {
            obs_dim: self.norm.mean.len(),
            hidden: self.hidden.clone(),
            act_low: self.act_low.clone(),
            act_high: self.act_high.clone(),
            norm: self.norm.clone(),
            trained_steps: self.trained_steps,
            olx_version: crate::checkpoint::olx_version(),
        }
    }

    /// Observation features the agent takes.
    pub fn obs_dim(&self) -> usize {
        self.norm.mean.len()
    }

    /// Environment steps it was trained for.
    pub fn trained_steps(&self) -> usize {
        self.trained_steps
    }

    /// Writes the agent into folder `dir` ([`AGENT_WEIGHTS`] and [`AGENT_CONFIG`]), replacing
    /// it atomically: a crash leaves the old folder or the new one. Errors with
    /// [`PolicyError::Io`] or [`PolicyError::CorruptFile`] naming the file that failed.
    pub fn save(&self, dir: &Path) -> Result<()> {
        let weights: HashMap<String, Tensor> = self
            .varmap
            .data()
            .lock()
            .expect("varmap lock")
            .iter()
            .map(|(k, v)| (k.clone(), v.as_tensor().clone()))
            .collect();
        let json = serde_json::to_string_pretty(&self.config()).expect("a config serializes");
        write_dir_atomic(dir, |tmp| {
            let p = tmp.join(AGENT_WEIGHTS);
            candle_core::safetensors::save(&weights, &p).map_err(|e| PolicyError::CorruptFile {
                path: p.clone(),
                message: format!("writing failed: {e}"),
            })?;
            let p = tmp.join(AGENT_CONFIG);
            std::fs::write(&p, &json).map_err(|e| PolicyError::io(&p, e))
        })
    }

    /// Loads an agent saved by [`ActorCritic::save`]. Errors: [`PolicyError::MissingFile`]
    /// for a folder without its files, [`PolicyError::CorruptFile`] for unreadable JSON or
    /// weights or settings that do not fit together, [`PolicyError::MissingTensor`] and
    /// [`PolicyError::TensorShapeMismatch`] for weights of another network.
    pub fn load(dir: &Path) -> Result<Self> {
        let p = dir.join(AGENT_CONFIG);
        if !p.is_file() {
            return Err(PolicyError::MissingFile {
                dir: dir.to_path_buf(),
                file: AGENT_CONFIG.into(),
            });
        }
        let text = std::fs::read_to_string(&p).map_err(|e| PolicyError::io(&p, e))?;
        let cfg: AgentConfig =
            serde_json::from_str(&text).map_err(|e| PolicyError::CorruptFile {
                path: p.clone(),
                message: e.to_string(),
            })?;
        let bad = |message: String| PolicyError::CorruptFile {
            path: p.clone(),
            message,
        };
        if cfg.act_low.is_empty() || cfg.act_low.len() != cfg.act_high.len() {
            return Err(bad(format!(
                "action bounds of lengths {} and {}",
                cfg.act_low.len(),
                cfg.act_high.len()
            )));
        }
        if cfg.obs_dim == 0
            || cfg.norm.mean.len() != cfg.obs_dim
            || cfg.norm.var.len() != cfg.obs_dim
        {
            return Err(bad(format!(
                "a normalizer of {} means and {} variances for {} features",
                cfg.norm.mean.len(),
                cfg.norm.var.len(),
                cfg.obs_dim
            )));
        }
        let mut agent = Self::new(
            cfg.obs_dim,
            &cfg.act_low,
            &cfg.act_high,
            &cfg.hidden,
            0.0,
            0,
        )?;
        let tensors = read_tensors(dir, AGENT_WEIGHTS, &agent.device)?;
        load_into_varmap(&agent.varmap, &tensors, &dir.join(AGENT_WEIGHTS), "")?;
        agent.norm = cfg.norm;
        agent.trained_steps = cfg.trained_steps;
        Ok(agent)
    }

    /// Parameters of the actor, the critic and the log standard deviation.
    pub fn n_params(&self) -> usize {
        self.varmap.all_vars().iter().map(|v| v.elem_count()).sum()
    }

    /// The observation normalizer learned from the rollouts.
    pub fn normalizer(&self) -> &RunningNorm {
        &self.norm
    }

    fn obs_tensor(&self, mut feats: Vec<f32>, n: usize) -> candle_core::Result<Tensor> {
        self.norm.apply(&mut feats);
        Tensor::from_vec(feats, (n, self.norm.mean.len()), &self.device)
    }

    /// Maps a `[-1, 1]` action to the env's bounds.
    fn to_env(&self, u: &[f32]) -> Vec<f64> {
        u.iter()
            .zip(self.act_low.iter().zip(&self.act_high))
            .map(|(&u, (lo, hi))| lo + (u.clamp(-1.0, 1.0) as f64 + 1.0) / 2.0 * (hi - lo))
            .collect()
    }

    /// The deterministic action (the Gaussian's mean) for observation features `feats`, in
    /// the env's units. Errors on a feature vector of the wrong length.
    pub fn act(&self, feats: &[f32]) -> Result<Vec<f64>> {
        if feats.len() != self.norm.mean.len() {
            return Err(PolicyError::config(
                "features",
                feats.len(),
                format!(
                    "the agent takes {} observation features",
                    self.norm.mean.len()
                ),
            ));
        }
        let x = self.obs_tensor(feats.to_vec(), 1)?;
        let mean: Vec<f32> = mlp(&x, &self.actor)?.flatten_all()?.to_vec1()?;
        Ok(self.to_env(&mean))
    }

    /// Log-probabilities of the `[-1, 1]` actions `u` (n × act) under the Gaussian at `x`.
    fn log_prob(&self, x: &Tensor, u: &Tensor) -> candle_core::Result<Tensor> {
        let mean = mlp(x, &self.actor)?;
        let log_std = self.log_std.as_tensor().unsqueeze(0)?;
        let z = u.sub(&mean)?.broadcast_div(&log_std.exp()?)?;
        let d = self.act_low.len() as f64;
        z.sqr()?
            .affine(-0.5, 0.0)?
            .broadcast_sub(&log_std)?
            .sum(1)?
            .affine(1.0, -0.5 * d * (2.0 * std::f64::consts::PI).ln())
    }
}

/// Trains a PPO agent on `envs` (all the same task; stepped in parallel each control step) with
/// the observation features `features(obs)` and the reward `reward(obs_after, step)` (see the
/// module docs). `on_iteration` sees each iteration's record as it ends (for a progress line
/// or a curve).
///
/// Errors: [`PolicyError::InvalidConfig`] for no environments, a zero `n_steps`, `epochs`,
/// `minibatches` or `total_steps`, an empty feature vector, or features whose length
/// changes; [`PolicyError::NonFinite`] when a loss diverges; [`PolicyError::Env`] when an
/// environment fails.
pub fn train_ppo<E, F, R>(
    envs: &mut [E],
    features: F,
    reward: R,
    cfg: &PpoConfig,
    mut on_iteration: impl FnMut(&PpoIteration),
) -> Result<(ActorCritic, PpoReport)>
where
    E: Env + Send,
    F: Fn(&Observation) -> Vec<f32> + Sync,
    R: Fn(&Observation, &Step) -> f64 + Sync,
{
    let n_envs = envs.len();
    if n_envs == 0 || cfg.n_steps == 0 || cfg.epochs == 0 || cfg.minibatches == 0 {
        return Err(PolicyError::config(
            "ppo",
            format!(
                "{n_envs} envs, n_steps {}, epochs {}, minibatches {}",
                cfg.n_steps, cfg.epochs, cfg.minibatches
            ),
            "PPO needs environments and non-zero n_steps, epochs and minibatches",
        ));
    }
    if cfg.total_steps == 0 {
        return Err(PolicyError::config("total_steps", 0, "must be positive"));
    }
    let (low, high) = {
        let a = &envs[0].spec().action;
        (a.low.clone(), a.high.clone())
    };
    let act_dim = low.len();
    let mut next_seed = cfg.seed_base;
    let mut obs: Vec<Observation> = Vec::with_capacity(n_envs);
    for env in envs.iter_mut() {
        obs.push(env.reset(next_seed)?);
        next_seed += 1;
    }
    let obs_dim = features(&obs[0]).len();
    if obs_dim == 0 {
        return Err(PolicyError::config(
            "features",
            0,
            "no observation features",
        ));
    }
    let mut agent = ActorCritic::new(
        obs_dim,
        &low,
        &high,
        &cfg.hidden,
        cfg.init_log_std,
        cfg.seed,
    )?;
    let params: std::collections::BTreeMap<String, Var> = agent
        .varmap
        .data()
        .lock()
        .expect("varmap lock")
        .iter()
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    let mut opt = AdamW::new(
        params,
        AdamWConfig {
            lr: cfg.lr,
            weight_decay: 0.0,
            eps: 1e-5,
            ..AdamWConfig::default()
        },
    )?;
    let mut rng = SeededRng::derived(cfg.seed, "ppo");
    let mut ep_return = vec![0.0f64; n_envs];
    let mut report = PpoReport {
        iterations: Vec::new(),
    };
    let started = Instant::now();
    let mut steps = 0usize;
    let feats_of = |obs: &[Observation]| -> Result<Vec<f32>> {
        let mut out = Vec::with_capacity(obs.len() * obs_dim);
        for o in obs {
            let f = features(o);
            if f.len() != obs_dim {
                return Err(PolicyError::config(
                    "features",
                    f.len(),
                    format!("observation features changed length (first {obs_dim})"),
                ));
            }
            out.extend(f);
        }
        Ok(out)
    };
    while steps < cfg.total_steps {
        let t_len = cfg.n_steps;
        let mut b_obs: Vec<f32> = Vec::with_capacity(t_len * n_envs * obs_dim);
        let mut b_u: Vec<f32> = Vec::with_capacity(t_len * n_envs * act_dim);
        let mut b_logp: Vec<f32> = Vec::with_capacity(t_len * n_envs);
        let mut b_val: Vec<f32> = Vec::with_capacity(t_len * n_envs);
        let mut b_rew: Vec<f32> = Vec::with_capacity(t_len * n_envs);
        let mut b_done: Vec<f32> = Vec::with_capacity(t_len * n_envs);
        let (mut ended, mut successes, mut returns) = (0usize, 0usize, 0.0f64);
        for _ in 0..t_len {
            let raw = feats_of(&obs)?;
            agent.norm.update(&raw);
            let x = agent.obs_tensor(raw, n_envs)?;
            let mean = mlp(&x, &agent.actor)?;
            let std = agent.log_std.as_tensor().exp()?.unsqueeze(0)?;
            let eps = rng.randn(&[n_envs, act_dim], &agent.device)?;
            let u = mean.add(&eps.broadcast_mul(&std)?)?;
            let logp: Vec<f32> = agent.log_prob(&x, &u)?.to_vec1()?;
            let value: Vec<f32> = mlp(&x, &agent.critic)?.flatten_all()?.to_vec1()?;
            let u_rows: Vec<f32> = u.flatten_all()?.to_vec1()?;
            b_obs.extend(x.flatten_all()?.to_vec1::<f32>()?);
            let actions: Vec<Vec<f64>> = u_rows
                .chunks_exact(act_dim)
                .map(|u| agent.to_env(u))
                .collect();
            let stepped: Vec<Result<(Step, f64)>> = envs
                .par_iter_mut()
                .zip(actions.par_iter())
                .map(|(env, a)| {
                    let step = env.step(a)?;
                    let r = reward(&step.obs, &step);
                    Ok((step, r))
                })
                .collect();
            let mut resets = Vec::new();
            for (i, s) in stepped.into_iter().enumerate() {
                let (step, mut r) = s?;
                ep_return[i] += r;
                if step.truncated && !step.success {
                    // A time limit is not a terminal state: bootstrap from the critic.
                    let mut f = features(&step.obs);
                    agent.norm.apply(&mut f);
                    let xs = Tensor::from_vec(f, (1, obs_dim), &agent.device)?;
                    let v: Vec<f32> = mlp(&xs, &agent.critic)?.flatten_all()?.to_vec1()?;
                    r += cfg.gamma * v[0] as f64;
                }
                b_rew.push(r as f32);
                b_done.push(step.done as u8 as f32);
                if step.done {
                    ended += 1;
                    successes += step.success as usize;
                    returns += ep_return[i];
                    ep_return[i] = 0.0;
                    // Seeds go to the ended episodes in environment order.
                    resets.push((i, next_seed));
                    next_seed += 1;
                }
                obs[i] = step.obs;
            }
            let fresh: Vec<Result<(usize, Observation)>> = envs
                .par_iter_mut()
                .enumerate()
                .filter_map(|(i, env)| {
                    let seed = resets.iter().find(|(j, _)| *j == i)?.1;
                    Some(env.reset(seed).map(|o| (i, o)).map_err(PolicyError::from))
                })
                .collect();
            for f in fresh {
                let (i, o) = f?;
                obs[i] = o;
            }
            b_u.extend(u_rows);
            b_logp.extend(logp);
            b_val.extend(value);
        }
        steps += t_len * n_envs;
        // GAE over each environment's column, bootstrapped from the value of the next
        // observations.
        let last = agent.obs_tensor(feats_of(&obs)?, n_envs)?;
        let last_v: Vec<f32> = mlp(&last, &agent.critic)?.flatten_all()?.to_vec1()?;
        let n = t_len * n_envs;
        let mut adv = vec![0f32; n];
        for (i, &tail_v) in last_v.iter().enumerate() {
            let mut gae = 0f64;
            for t in (0..t_len).rev() {
                let k = t * n_envs + i;
                let next_v = if t + 1 == t_len {
                    tail_v
                } else {
                    b_val[k + n_envs]
                } as f64;
                let nonterminal = 1.0 - b_done[k] as f64;
                let delta = b_rew[k] as f64 + cfg.gamma * next_v * nonterminal - b_val[k] as f64;
                gae = delta + cfg.gamma * cfg.gae_lambda * nonterminal * gae;
                adv[k] = gae as f32;
            }
        }
        let ret: Vec<f32> = adv.iter().zip(&b_val).map(|(a, v)| a + v).collect();

        let mb = (n / cfg.minibatches).max(1);
        let mut order: Vec<usize> = (0..n).collect();
        let (mut approx_kl, mut epochs_run) = (0.0, 0);
        'epochs: for _ in 0..cfg.epochs {
            epochs_run += 1;
            rng.shuffle(&mut order);
            for chunk in order.chunks(mb) {
                let m = chunk.len();
                let pick = |v: &[f32], w: usize| -> Vec<f32> {
                    chunk
                        .iter()
                        .flat_map(|&k| v[k * w..(k + 1) * w].iter().copied())
                        .collect()
                };
                let x = Tensor::from_vec(pick(&b_obs, obs_dim), (m, obs_dim), &agent.device)?;
                let u = Tensor::from_vec(pick(&b_u, act_dim), (m, act_dim), &agent.device)?;
                let old = Tensor::from_vec(pick(&b_logp, 1), m, &agent.device)?;
                let mut a = pick(&adv, 1);
                let mean_a = a.iter().sum::<f32>() / m as f32;
                let std_a =
                    (a.iter().map(|v| (v - mean_a).powi(2)).sum::<f32>() / m as f32).sqrt() + 1e-8;
                a.iter_mut().for_each(|v| *v = (*v - mean_a) / std_a);
                let a = Tensor::from_vec(a, m, &agent.device)?;
                let r = Tensor::from_vec(pick(&ret, 1), m, &agent.device)?;

                let new = agent.log_prob(&x, &u)?;
                let log_ratio = new.sub(&old)?;
                let ratio = log_ratio.exp()?;
                let s1 = ratio.mul(&a)?;
                let s2 = ratio.clamp(1.0 - cfg.clip, 1.0 + cfg.clip)?.mul(&a)?;
                let policy_loss = s1.minimum(&s2)?.mean_all()?.neg()?;
                let v = mlp(&x, &agent.critic)?.flatten_all()?;
                let value_loss = v.sub(&r)?.sqr()?.mean_all()?.affine(0.5, 0.0)?;
                let entropy = agent.log_std.as_tensor().sum_all()?.affine(
                    1.0,
                    0.5 * act_dim as f64 * (1.0 + (2.0 * std::f64::consts::PI).ln()),
                )?;
                let loss = policy_loss
                    .add(&value_loss.affine(cfg.vf_coef, 0.0)?)?
                    .sub(&entropy.affine(cfg.ent_coef, 0.0)?)?;
                let l: f32 = loss.to_scalar()?;
                if !l.is_finite() {
                    return Err(PolicyError::NonFinite {
                        what: format!("PPO loss at {steps} steps"),
                    });
                }
                let mut grads = loss.backward()?;
                clip_grad_norm(&mut grads, opt.params(), cfg.max_grad_norm)?;
                opt.step(&grads, cfg.lr)?;
                approx_kl = ratio
                    .affine(1.0, -1.0)?
                    .sub(&log_ratio)?
                    .mean_all()?
                    .to_scalar::<f32>()? as f64;
                if cfg.target_kl.is_some_and(|t| approx_kl > t) {
                    break 'epochs;
                }
            }
        }
        let it = PpoIteration {
            steps,
            episodes: ended,
            success_rate: if ended > 0 {
                successes as f64 / ended as f64
            } else {
                f64::NAN
            },
            mean_return: if ended > 0 {
                returns / ended as f64
            } else {
                f64::NAN
            },
            approx_kl,
            epochs_run,
            elapsed_s: started.elapsed().as_secs_f64(),
        };
        agent.trained_steps = steps;
        on_iteration(&it);
        let out_of_time = cfg.time_limit_s.is_some_and(|t| it.elapsed_s >= t);
        report.iterations.push(it);
        if out_of_time {
            break;
        }
    }
    Ok((agent, report))
}

/// The success rate of `agent`'s deterministic actions over one episode per seed, on `env`
/// with features `features`. Errors with [`PolicyError::Env`], or as [`ActorCritic::act`].
pub fn evaluate_ppo<E: Env>(
    agent: &ActorCritic,
    env: &mut E,
    features: impl Fn(&Observation) -> Vec<f32>,
    seeds: &[u64],
) -> Result<f64> {
    let mut wins = 0usize;
    for &seed in seeds {
        let mut obs = env.reset(seed)?;
        loop {
            let step = env.step(&agent.act(&features(&obs))?)?;
            if step.done {
                wins += step.success as usize;
                break;
            }
            obs = step.obs;
        }
    }
    Ok(wins as f64 / seeds.len().max(1) as f64)
}
