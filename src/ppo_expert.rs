//! `olx ppo`: the paper's reinforcement-learning Markovian expert for Push-T, a PPO agent
//! trained on state from parallel environments ([`olx_policy::ppo`]: 3 × 256 tanh actor and
//! critic) with the dense reward of ManiSkill's PushT task, then used like any scripted
//! expert: `olx demos --set expert=ppo --set ppo_agent=<out>/agent` records its
//! deterministic actions.
//!
//! A run writes into `out`: the agent (`agent/agent.safetensors`, `agent/agent.json`), the
//! learning curve (`curve.csv`, `curve.png`, `curve.svg`: success of the episodes that ended
//! in each iteration) and `report.json` with the deterministic success on held-out seeds.
//!
//! ```no_run
//! use olx::ppo_expert::{train_ppo_expert, PpoJobConfig};
//!
//! let cfg = PpoJobConfig { minutes: Some(5.0), out: "results/ppo".into(), ..PpoJobConfig::default() };
//! let r = train_ppo_expert(&cfg)?;
//! println!("{} steps; deterministic success {}", r.steps, r.success);
//! # Ok::<(), olx::ppo_expert::PpoJobError>(())
//! ```

use crate::catalog::TaskName;
use olx_core::env::{Observation, Step};
use olx_core::stats::SuccessRate;
use olx_experts::expert::Expert;
use olx_policy::error::PolicyError;
use olx_policy::ppo::{evaluate_ppo, train_ppo, ActorCritic, PpoConfig, PpoIteration};
use olx_tasks::pusht::PushT;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// The goal pose of a Push-T task: `(x, y, yaw)`.
type Goal = (f64, f64, f64);

fn goal_of(task: TaskName) -> Result<Goal, PpoJobError> {
    let cfg = task.pusht_config().ok_or(PpoJobError::Task(task))?;
    Ok((cfg.goal.x, cfg.goal.y, cfg.goal.yaw))
}

/// The agent's observation features for a Push-T goal, all relative to it: the pusher
/// position, the T position, the cosine and sine of the T's yaw error, and the pusher
/// relative to the T (8 values, from the proprioception and the privileged T pose).
pub fn pusht_features(goal: Goal) -> impl Fn(&Observation) -> Vec<f32> + Copy + Sync {
    move |o: &Observation| {
        let (px, py) = (o.proprio[0], o.proprio[1]);
        let (tx, ty, tyaw) = (o.privileged[0], o.privileged[1], o.privileged[2]);
        let d = tyaw - goal.2;
        [
            px - goal.0,
            py - goal.1,
            tx - goal.0,
            ty - goal.1,
            d.cos(),
            d.sin(),
            px - tx,
            py - ty,
        ]
        .iter()
        .map(|&v| v as f32)
        .collect()
    }
}

/// ManiSkill PushT's dense reward, normalized by its maximum 3: the rotation term
/// `((cos Δyaw + 1) / 2)² / 2`, the translation term `(1 − tanh 5 d_T)² / 2` and the reach
/// term `√(1 − tanh 5 d_reach) / 40`; a success gives the maximum, 1.
pub fn pusht_reward(goal: Goal) -> impl Fn(&Observation, &Step) -> f64 + Copy + Sync {
    move |o: &Observation, step: &Step| {
        if step.success {
            return 1.0;
        }
        let (px, py) = (o.proprio[0], o.proprio[1]);
        let (tx, ty, tyaw) = (o.privileged[0], o.privileged[1], o.privileged[2]);
        let rot = ((tyaw - goal.2).cos() + 1.0) / 2.0;
        let d_t = (tx - goal.0).hypot(ty - goal.1);
        let d_reach = (px - tx).hypot(py - ty);
        let r = rot * rot / 2.0
            + (1.0 - (5.0 * d_t).tanh()).powi(2) / 2.0
            + (1.0 - (5.0 * d_reach).tanh()).sqrt() / 40.0;
        r / 3.0
    }
}

/// Settings of `olx ppo` (TOML; every field has a default: the laptop preset, 50 minutes on
/// 32 environments). The preset spends less compute on updates per sample than
/// [`PpoConfig`]'s defaults (4 epochs of 4 minibatches over 32 steps of 32 environments):
/// on 2 cores the network updates, not the physics, bound the step rate (1 280 steps/s
/// against 770 with 16 environments, 64 steps, 8 epochs of 8 minibatches).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PpoJobConfig {
    /// Task: `"pusht-m"` (default) or `"pusht-d"`.
    pub task: TaskName,
    /// Output folder (default `"results/ppo"`).
    pub out: PathBuf,
    /// Environments stepped in parallel (default 32).
    pub n_envs: usize,
    /// Stop after the iteration that passes this many minutes (default 50; unset: run to
    /// `ppo.total_steps`).
    pub minutes: Option<f64>,
    /// Held-out seeds of the deterministic evaluation (default 50).
    pub eval_episodes: usize,
    /// First held-out seed (default 100 000; training episodes use seeds from
    /// `ppo.seed_base`).
    pub eval_seed_base: u64,
    /// Rayon threads for the environments (default: all cores).
    pub threads: Option<usize>,
    /// The PPO settings (default [`PpoConfig`]'s with 5 000 000 steps, `n_steps` 32,
    /// `epochs` 4 and `minibatches` 4).
    pub ppo: PpoConfig,
}

impl Default for PpoJobConfig {
    fn default() -> Self {
        Self {
            task: TaskName::PushTM,
            out: PathBuf::from("results/ppo"),
            n_envs: 32,
            minutes: Some(50.0),
            eval_episodes: 50,
            eval_seed_base: 100_000,
            threads: None,
            ppo: PpoConfig {
                total_steps: 5_000_000,
                n_steps: 32,
                epochs: 4,
                minibatches: 4,
                ..PpoConfig::default()
            },
        }
    }
}

/// What a PPO run did (also `report.json` in its folder).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PpoJobReport {
    /// The task.
    pub task: TaskName,
    /// The saved agent's folder.
    pub agent: PathBuf,
    /// Environment steps trained.
    pub steps: usize,
    /// Training iterations.
    pub iterations: usize,
    /// Seconds of training.
    pub train_s: f64,
    /// Deterministic success on the held-out seeds.
    pub success: SuccessRate,
    /// The learning curve's CSV.
    pub curve: PathBuf,
    /// Why the curve could not be drawn, if it could not (e.g. no episode ended).
    pub plot_error: Option<String>,
}

/// Why a PPO run failed.
#[derive(Debug, thiserror::Error)]
pub enum PpoJobError {
    /// The PPO expert is defined for Push-T only.
    #[error("the PPO expert is for pusht-m and pusht-d, not {0}")]
    Task(TaskName),
    /// A setting is out of range.
    #[error("ppo config: `{field}` = {value}: {reason}")]
    InvalidConfig {
        /// The field.
        field: &'static str,
        /// Its value.
        value: String,
        /// What is wrong.
        reason: &'static str,
    },
    /// An environment could not be built.
    #[error(transparent)]
    Env(#[from] olx_core::env::EnvError),
    /// Training, saving or evaluating failed.
    #[error(transparent)]
    Policy(#[from] PolicyError),
    /// The thread pool could not be built.
    #[error("thread pool: {0}")]
    ThreadPool(String),
    /// A file could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
}

fn pusht_env(task: TaskName) -> Result<PushT, PpoJobError> {
    let variant = task.variant().ok_or(PpoJobError::Task(task))?;
    Ok(PushT::new(variant)?)
}

/// Trains, saves and evaluates a PPO agent (see the module docs), with a progress bar on a
/// terminal. Errors: [`PpoJobError::Task`] for a task other than Push-T,
/// [`PpoJobError::InvalidConfig`] for no environments or a non-positive `minutes`, and the
/// training, environment and I/O errors.
pub fn train_ppo_expert(cfg: &PpoJobConfig) -> Result<PpoJobReport, PpoJobError> {
    let goal = goal_of(cfg.task)?;
    let invalid = |field, value: String, reason| PpoJobError::InvalidConfig {
        field,
        value,
        reason,
    };
    if cfg.n_envs == 0 {
        return Err(invalid("n_envs", "0".into(), "must be at least 1"));
    }
    if let Some(m) = cfg.minutes.filter(|m| m.is_nan() || *m <= 0.0) {
        return Err(invalid(
            "minutes",
            m.to_string(),
            "must be positive (or unset)",
        ));
    }
    if cfg.threads == Some(0) {
        return Err(invalid(
            "threads",
            "0".into(),
            "must be at least 1 (or unset)",
        ));
    }
    let pool = crate::progress::thread_pool(cfg.threads).map_err(PpoJobError::ThreadPool)?;
    let mut envs = (0..cfg.n_envs)
        .map(|_| pusht_env(cfg.task))
        .collect::<Result<Vec<_>, _>>()?;
    let ppo = PpoConfig {
        time_limit_s: cfg.minutes.map(|m| m * 60.0),
        ..cfg.ppo.clone()
    };
    let bar = match ppo.time_limit_s {
        Some(s) => crate::progress::bar(s.ceil() as u64, "ppo {elapsed_precise} [{bar:30}] {msg}"),
        None => crate::progress::bar(
            ppo.total_steps as u64,
            "ppo {elapsed_precise} [{bar:30}] {pos}/{len} steps ({per_sec}) {msg}",
        ),
    };
    let started = Instant::now();
    let on_iteration = |it: &PpoIteration| {
        if ppo.time_limit_s.is_some() {
            bar.set_position(it.elapsed_s as u64);
        } else {
            bar.set_position(it.steps as u64);
        }
        let msg = format!(
            "{} steps, success {:.2}, return {:.2}",
            it.steps, it.success_rate, it.mean_return
        );
        bar.set_message(msg);
    };
    let (agent, report) = pool.install(|| {
        train_ppo(
            &mut envs,
            pusht_features(goal),
            pusht_reward(goal),
            &ppo,
            on_iteration,
        )
    })?;
    bar.finish_and_clear();
    let train_s = started.elapsed().as_secs_f64();
    let agent_dir = cfg.out.join("agent");
    agent.save(&agent_dir)?;

    let mut csv = String::from("steps,episodes,success_rate,mean_return,approx_kl,elapsed_s\n");
    for it in &report.iterations {
        csv.push_str(&format!(
            "{},{},{},{},{},{}\n",
            it.steps, it.episodes, it.success_rate, it.mean_return, it.approx_kl, it.elapsed_s
        ));
    }
    let write = |path: PathBuf, bytes: &[u8]| {
        crate::report::write_atomic(&path, bytes).map_err(|source| PpoJobError::Io {
            path: path.clone(),
            source,
        })
    };
    let curve = cfg.out.join("curve.csv");
    write(curve.clone(), csv.as_bytes())?;
    let points: Vec<(f64, f64)> = report
        .iterations
        .iter()
        .map(|it| (it.steps as f64, it.success_rate))
        .collect();
    let plot_error = crate::plot::plot_learning_curve(
        &points,
        &format!("PPO on {}", cfg.task),
        &cfg.out.join("curve"),
    )
    .err()
    .map(|e| e.to_string());

    let seeds: Vec<u64> = (0..cfg.eval_episodes as u64)
        .map(|i| cfg.eval_seed_base + i)
        .collect();
    let mut env = pusht_env(cfg.task)?;
    let rate = evaluate_ppo(&agent, &mut env, pusht_features(goal), &seeds)?;
    let wins = (rate * seeds.len() as f64).round() as u64;
    let success = SuccessRate::new(wins, seeds.len() as u64).map_err(|_| {
        invalid(
            "eval_episodes",
            "0".into(),
            "must be at least 1 to evaluate the agent",
        )
    })?;
    let r = PpoJobReport {
        task: cfg.task,
        agent: agent_dir,
        steps: agent.trained_steps(),
        iterations: report.iterations.len(),
        train_s,
        success,
        curve,
        plot_error,
    };
    let json = serde_json::to_vec_pretty(&r).expect("a report serializes");
    write(cfg.out.join("report.json"), &json)?;
    Ok(r)
}

/// A saved PPO agent acting as a Push-T expert: the deterministic action (the policy's mean)
/// for the newest observation, so it is Markovian by construction. Clones share the weights.
#[derive(Debug, Clone)]
pub struct PpoExpert {
    agent: Arc<ActorCritic>,
    goal: Goal,
    dir: PathBuf,
    act_dim: usize,
}

impl PpoExpert {
    /// Loads the agent in `dir` (written by `olx ppo`) for `task`. Errors:
    /// [`PpoJobError::Task`] for a task other than Push-T, the loading errors of
    /// [`ActorCritic::load`], and [`PpoJobError::InvalidConfig`] when the agent was trained
    /// on other features or actions than the task's.
    pub fn load(task: TaskName, dir: &Path) -> Result<Self, PpoJobError> {
        let goal = goal_of(task)?;
        let agent = ActorCritic::load(dir)?;
        let cfg = agent.config();
        if cfg.obs_dim != 8 || cfg.act_low.len() != task.action_dim() {
            return Err(PpoJobError::InvalidConfig {
                field: "ppo_agent",
                value: dir.display().to_string(),
                reason: "the agent was not trained on this task's features and actions",
            });
        }
        Ok(Self {
            act_dim: cfg.act_low.len(),
            agent: Arc::new(agent),
            goal,
            dir: dir.to_path_buf(),
        })
    }

    /// The folder the agent was loaded from.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The agent.
    pub fn agent(&self) -> &ActorCritic {
        &self.agent
    }

    /// The expert's settings for the per-episode metadata: the agent's folder and the steps
    /// it was trained for.
    pub fn config_json(&self) -> serde_json::Value {
        serde_json::json!({
            "agent": self.dir,
            "trained_steps": self.agent.trained_steps(),
        })
    }
}

impl Expert for PpoExpert {
    fn act(&mut self, obs_history: &[Observation]) -> Vec<f64> {
        match obs_history.last() {
            // The features have the agent's length (checked at load), so `act` cannot fail.
            Some(o) => self
                .agent
                .act(&pusht_features(self.goal)(o))
                .unwrap_or_else(|_| vec![0.0; self.act_dim]),
            None => vec![0.0; self.act_dim],
        }
    }

    fn reset(&mut self, _seed: u64) {}
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reward_peaks_at_the_goal_and_success_gives_the_maximum() {
        let goal = (0.1, -0.05, 0.3);
        let r = pusht_reward(goal);
        let obs = |p: [f64; 2], t: [f64; 3]| Observation {
            proprio: vec![p[0], p[1], 0.0],
            privileged: t.to_vec(),
            ..Default::default()
        };
        let step = |o: &Observation, success| Step {
            obs: o.clone(),
            success,
            done: success,
            truncated: false,
            failure: None,
        };
        let at = obs([0.1, -0.05], [0.1, -0.05, 0.3]);
        let far = obs([0.3, 0.2], [0.0, 0.2, 0.3 + 3.0]);
        // Rotation 1/2 + translation 1/2 + reach 1/40, over 3.
        assert!((r(&at, &step(&at, false)) - 1.025 / 3.0).abs() < 1e-9);
        assert!(r(&far, &step(&far, false)) < 0.2);
        assert_eq!(r(&far, &step(&far, true)), 1.0);
        let f = pusht_features(goal)(&at);
        assert_eq!(f.len(), 8);
        assert_eq!(&f[..4], &[0.0; 4]);
        assert_eq!(f[4], 1.0);
    }

    #[test]
    fn only_push_t_has_a_ppo_expert() {
        let e = train_ppo_expert(&PpoJobConfig {
            task: TaskName::GearInsertion,
            ..PpoJobConfig::default()
        })
        .unwrap_err();
        assert!(e.to_string().contains("gear-insertion"), "{e}");
        let e = train_ppo_expert(&PpoJobConfig {
            n_envs: 0,
            ..PpoJobConfig::default()
        })
        .unwrap_err();
        assert!(e.to_string().contains("n_envs"), "{e}");
    }
}
