//! The rollout loop: seeded episodes on `N` environments stepped in parallel, each with its own
//! action queue, and one batched policy call for exactly the environments whose queue ran out.

use super::{Chunk, ChunkPolicy, EvalError};
use crate::report::EpisodeRecord;
use olx_core::env::{Env, EnvError, Observation, Step};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Settings of one rollout (one sweep point).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RolloutConfig {
    /// Execution horizon `T_exec ≥ 1`: actions of each chunk executed open loop. Default 8.
    pub t_exec: usize,
    /// Time limit in steps; `None` (default) uses the env's `spec().max_steps`.
    pub max_steps: Option<usize>,
    /// `true` (default): one `act_subset` call for all environments that need a chunk at a
    /// step. `false`: one call per environment (the baseline of the batching benchmark).
    pub batched: bool,
    /// Latency emulation, `0 ≤ k < T_exec` steps (default 0 = off): the policy is asked `k` steps
    /// before the queue runs out, and its chunk is applied `k` steps late, i.e. from its action
    /// `k` on (the first chunk of an episode is computed before the clock starts).
    pub latency_steps: usize,
    /// Chunk-transition interpolation (default `None` = off): at each chunk switch, the first
    /// `m = round(ms · control_hz / 1000)` actions of the new chunk are replaced by a linear ramp
    /// from the last executed action to the new chunk's action `m` (the paper uses 180 ms).
    pub transition_ms: Option<f64>,
    /// Seed of the policy's own noise, set once at the start of the rollout. Default 0.
    pub policy_seed: u64,
}

impl Default for RolloutConfig {
    fn default() -> Self {
        Self {
            t_exec: 8,
            max_steps: None,
            batched: true,
            latency_steps: 0,
            transition_ms: None,
            policy_seed: 0,
        }
    }
}

/// How one episode ended.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct EpisodeOutcome {
    /// Seed of the reset.
    pub seed: u64,
    /// Whether the task's success test held (the first success ends the episode).
    pub success: bool,
    /// Environment steps taken.
    pub steps: usize,
    /// `None` on success; else `timeout` (time limit), `unstable` (MuJoCo error during a step),
    /// `nonfinite_action` (the policy produced NaN/inf), or the env's own failure string.
    pub failure: Option<String>,
    /// Subtasks achieved by the episode's end, for tasks made of subtasks
    /// ([`olx_core::env::Env::subtasks_done`]; e.g. Kitchen's 0–7), else `None`.
    #[serde(default)]
    pub subtasks_done: Option<usize>,
}

impl EpisodeOutcome {
    /// The record of this episode for `policy` (`T_o` = `t_o`) at `T_exec` = `t_exec`.
    pub fn record(
        &self,
        policy: &str,
        t_o: usize,
        t_exec: usize,
        checkpoint: &str,
    ) -> EpisodeRecord {
        EpisodeRecord {
            policy: policy.to_string(),
            t_o,
            t_exec,
            checkpoint: checkpoint.to_string(),
            seed: self.seed,
            success: self.success,
            steps: self.steps,
            failure: self.failure.clone(),
            subtasks_done: self.subtasks_done,
        }
    }
}

/// Counters of one rollout.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RolloutStats {
    /// Number of `act_subset` calls.
    pub policy_calls: usize,
    /// Environments served by them in total (sum of batch sizes).
    pub queried_envs: usize,
    /// Number of `observe` calls.
    pub observe_calls: usize,
    /// Environment steps in total.
    pub env_steps: usize,
}

/// The result of [`rollout`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RolloutOutput {
    /// One outcome per seed, in the order of the seed list.
    pub episodes: Vec<EpisodeOutcome>,
    /// Call and step counters.
    pub stats: RolloutStats,
}

struct Slot {
    /// Index into the seed list of the running episode, `None` when idle.
    episode: Option<usize>,
    seed: u64,
    steps: usize,
    max_steps: usize,
    fresh: bool,
    obs: Observation,
    queue: VecDeque<Vec<f64>>,
    pending: Option<Chunk>,
    last_action: Option<Vec<f64>>,
}

impl Slot {
    fn idle() -> Self {
        Self {
            episode: None,
            seed: 0,
            steps: 0,
            max_steps: 0,
            fresh: false,
            obs: Observation::default(),
            queue: VecDeque::new(),
            pending: None,
            last_action: None,
        }
    }
}

/// Runs one episode per seed of `seeds` on the environments `envs` (slot `i` is `envs[i]`) with
/// `policy` under `config`, and returns the outcomes in seed order.
///
/// Slots take the next seed as soon as their episode ends, so the outcomes depend on the seeds,
/// the number of environments and the policy — never on the number of rayon threads (stepping
/// and resets run in parallel, everything else in slot order). An episode ends at its first
/// success, when the env reports `done`, or at the time limit.
///
/// Errors: [`EvalError::InvalidConfig`] (`T_exec = 0`, latency ≥ `T_exec`, no environments, a
/// zero time limit), [`EvalError::ChunkTooShort`] (up front when the policy's
/// [`ChunkPolicy::chunk_len`] is too short, else at the first short chunk),
/// [`EvalError::ChunkCount`], [`EvalError::Env`] for env errors that are not an episode outcome
/// (a reset failure, an action of the wrong length), and the policy's errors.
pub fn rollout<E: Env, P: ChunkPolicy + ?Sized>(
    envs: &mut [E],
    policy: &mut P,
    seeds: &[u64],
    config: &RolloutConfig,
) -> Result<RolloutOutput, EvalError> {
    rollout_with(envs, policy, seeds, config, None, &mut |_| {})
}

/// Runs `f` in `pool` when given, else on the current (global) rayon pool.
fn par<R: Send>(pool: Option<&rayon::ThreadPool>, f: impl FnOnce() -> R + Send) -> R {
    match pool {
        Some(pool) => pool.install(f),
        None => f(),
    }
}

/// [`rollout`] with the parallel parts (steps, resets) in `pool` when given, and a callback after
/// each finished episode (for progress bars). The policy is only called from this thread.
pub(crate) fn rollout_with<E: Env, P: ChunkPolicy + ?Sized>(
    envs: &mut [E],
    policy: &mut P,
    seeds: &[u64],
    config: &RolloutConfig,
    pool: Option<&rayon::ThreadPool>,
    on_episode: &mut dyn FnMut(&EpisodeOutcome),
) -> Result<RolloutOutput, EvalError> {
    let t_exec = config.t_exec;
    let latency = config.latency_steps;
    if t_exec == 0 {
        return Err(EvalError::config("t_exec", 0, "must be at least 1"));
    }
    if latency >= t_exec {
        return Err(EvalError::config(
            "latency_steps",
            latency,
            format!("must be smaller than T_exec = {t_exec}"),
        ));
    }
    if envs.is_empty() {
        return Err(EvalError::config(
            "n_envs",
            0,
            "need at least one environment",
        ));
    }
    let ramp = match config.transition_ms {
        None => 0,
        Some(ms) if ms.is_finite() && ms >= 0.0 => {
            let hz = envs[0].spec().control_hz;
            (ms * hz / 1000.0).round() as usize
        }
        Some(ms) => {
            return Err(EvalError::config(
                "transition_ms",
                ms,
                "must be a finite value ≥ 0",
            ))
        }
    };
    // Actions a chunk must hold: the executed part after the latency offset, and the ramp target.
    let needed = latency + t_exec.max(if ramp > 0 { ramp + 1 } else { 0 });
    if let Some(len) = policy.chunk_len() {
        if len < needed {
            return Err(EvalError::ChunkTooShort {
                env: 0,
                len,
                t_exec,
                latency,
                needed,
            });
        }
    }
    let n_envs = envs.len();
    policy.reset(n_envs)?;
    policy.set_seed(config.policy_seed);

    let mut slots: Vec<Slot> = (0..n_envs).map(|_| Slot::idle()).collect();
    let mut results: Vec<Option<EpisodeOutcome>> = vec![None; seeds.len()];
    let mut next = 0usize;
    let mut stats = RolloutStats::default();

    let to_start: Vec<usize> = (0..n_envs).collect();
    start_episodes(
        envs, &mut slots, &to_start, seeds, &mut next, config, policy, pool,
    )?;

    while slots.iter().any(|s| s.episode.is_some()) {
        // Decide who asks the policy at this step; everybody else just observes.
        let mut query = Vec::new();
        let mut watch = Vec::new();
        for (i, s) in slots.iter_mut().enumerate() {
            if s.episode.is_none() {
                continue;
            }
            if s.queue.is_empty() {
                if let Some(chunk) = s.pending.take() {
                    activate(s, chunk, latency, t_exec, ramp);
                }
            }
            let asks = s.fresh || (s.queue.len() == latency && s.pending.is_none());
            if asks {
                query.push(i);
            } else {
                watch.push(i);
            }
        }
        if !query.is_empty() {
            let groups: Vec<Vec<usize>> = if config.batched {
                vec![query.clone()]
            } else {
                query.iter().map(|&i| vec![i]).collect()
            };
            for group in groups {
                let obs: Vec<&Observation> = group.iter().map(|&i| &slots[i].obs).collect();
                let chunks = policy.act_subset(&group, &obs)?;
                stats.policy_calls += 1;
                stats.queried_envs += group.len();
                if chunks.len() != group.len() {
                    return Err(EvalError::ChunkCount {
                        expected: group.len(),
                        got: chunks.len(),
                    });
                }
                for (&i, chunk) in group.iter().zip(chunks) {
                    if chunk.len() < needed {
                        return Err(EvalError::ChunkTooShort {
                            env: i,
                            len: chunk.len(),
                            t_exec,
                            latency,
                            needed,
                        });
                    }
                    let s = &mut slots[i];
                    if s.fresh {
                        s.fresh = false;
                        s.queue = chunk.into_iter().take(t_exec).collect();
                    } else if latency == 0 {
                        activate(s, chunk, 0, t_exec, ramp);
                    } else {
                        s.pending = Some(chunk);
                    }
                }
            }
        }
        if !watch.is_empty() {
            let groups: Vec<Vec<usize>> = if config.batched {
                vec![watch]
            } else {
                watch.into_iter().map(|i| vec![i]).collect()
            };
            for group in groups {
                let obs: Vec<&Observation> = group.iter().map(|&i| &slots[i].obs).collect();
                policy.observe(&group, &obs)?;
                stats.observe_calls += 1;
            }
        }

        // Step every running environment by one action, in parallel.
        let outcomes: Vec<Option<Result<Step, EnvError>>> = par(pool, || {
            envs.par_iter_mut()
                .zip(slots.par_iter_mut())
                .map(|(env, s)| {
                    s.episode?;
                    let action = s.queue.pop_front()?;
                    let r = env.step(&action);
                    s.last_action = Some(action);
                    Some(r)
                })
                .collect()
        });

        let mut ended = Vec::new();
        for (i, out) in outcomes.into_iter().enumerate() {
            let Some(out) = out else { continue };
            let s = &mut slots[i];
            s.steps += 1;
            stats.env_steps += 1;
            let end = match out {
                Ok(step) => {
                    s.obs = step.obs;
                    if step.success {
                        Some(None)
                    } else if step.done {
                        Some(Some(step.failure.unwrap_or_else(|| {
                            if step.truncated { "timeout" } else { "done" }.to_string()
                        })))
                    } else if s.steps >= s.max_steps {
                        Some(Some("timeout".to_string()))
                    } else {
                        None
                    }
                }
                Err(EnvError::Physics(_)) => Some(Some("unstable".to_string())),
                Err(EnvError::NonFiniteAction { .. }) => Some(Some("nonfinite_action".to_string())),
                Err(source) => {
                    return Err(EvalError::Env {
                        env: i,
                        seed: s.seed,
                        source,
                    })
                }
            };
            if let Some(failure) = end {
                let ep = s.episode.take().unwrap_or_default();
                let outcome = EpisodeOutcome {
                    seed: s.seed,
                    success: failure.is_none(),
                    steps: s.steps,
                    failure,
                    subtasks_done: envs[i].subtasks_done(),
                };
                on_episode(&outcome);
                results[ep] = Some(outcome);
                ended.push(i);
            }
        }
        if !ended.is_empty() {
            start_episodes(
                envs, &mut slots, &ended, seeds, &mut next, config, policy, pool,
            )?;
        }
    }
    let episodes = results.into_iter().flatten().collect::<Vec<_>>();
    debug_assert_eq!(episodes.len(), seeds.len());
    Ok(RolloutOutput { episodes, stats })
}

/// Moves a newly arrived chunk into the slot's queue: drops its first `skip` actions (latency),
/// ramps from the last executed action (interpolation) and keeps `t_exec` actions.
fn activate(s: &mut Slot, chunk: Chunk, skip: usize, t_exec: usize, ramp: usize) {
    let mut part: Vec<Vec<f64>> = chunk.into_iter().skip(skip).collect();
    if let (Some(last), true) = (&s.last_action, ramp > 0 && part.len() > ramp) {
        let target = part[ramp].clone();
        for (j, a) in part.iter_mut().take(ramp).enumerate() {
            let w = (j + 1) as f64 / (ramp + 1) as f64;
            *a = last
                .iter()
                .zip(&target)
                .map(|(l, t)| l + (t - l) * w)
                .collect();
        }
    }
    part.truncate(t_exec);
    s.queue = part.into();
}

/// Resets the slots `which` to the next seeds (in parallel), or leaves them idle when the seed
/// list is used up, and tells the policy.
#[allow(clippy::too_many_arguments)]
fn start_episodes<E: Env, P: ChunkPolicy + ?Sized>(
    envs: &mut [E],
    slots: &mut [Slot],
    which: &[usize],
    seeds: &[u64],
    next: &mut usize,
    config: &RolloutConfig,
    policy: &mut P,
    pool: Option<&rayon::ThreadPool>,
) -> Result<(), EvalError> {
    let mut assign = vec![None; slots.len()];
    for &i in which {
        if *next < seeds.len() {
            assign[i] = Some(*next);
            *next += 1;
        }
    }
    let resets: Vec<Option<Result<Observation, EnvError>>> = par(pool, || {
        envs.par_iter_mut()
            .zip(assign.par_iter())
            .map(|(env, a)| a.map(|ep| env.reset(seeds[ep])))
            .collect()
    });
    for (i, r) in resets.into_iter().enumerate() {
        let Some(r) = r else { continue };
        let ep = assign[i].unwrap_or_default();
        let seed = seeds[ep];
        let obs = r.map_err(|source| EvalError::Env {
            env: i,
            seed,
            source,
        })?;
        let max_steps = config.max_steps.unwrap_or(envs[i].spec().max_steps);
        if max_steps == 0 {
            return Err(EvalError::config(
                "max_steps",
                0,
                "the time limit must be at least 1 step",
            ));
        }
        policy.reset_env(i)?;
        slots[i] = Slot {
            episode: Some(ep),
            seed,
            steps: 0,
            max_steps,
            fresh: true,
            obs,
            queue: VecDeque::new(),
            pending: None,
            last_action: None,
        };
    }
    Ok(())
}
