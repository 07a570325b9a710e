//! Parallel, seeded demonstration generation: run an expert on many seeds across threads and
//! keep the successful episodes the expert accepts ([`Expert::keep_episode`]).
//!
//! Every episode depends only on its seed (the env is fully reset, the expert is reset), and
//! results are collected in seed order, so the output is identical whatever the thread count.

use crate::expert::Expert;
use crate::noise::ExecutionNoise;
use crate::rollout::{run_episode_with, Episode, EpisodeOutcome};
use olx_core::env::{Env, EnvError};
use rayon::prelude::*;

/// The result of a demo-generation run.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoBatch {
    /// Successful episodes the expert kept, in seed order.
    pub episodes: Vec<Episode>,
    /// The outcome of every attempted seed (successful or not), in seed order.
    pub attempts: Vec<EpisodeOutcome>,
    /// Seeds of successful episodes the expert rejected ([`Expert::keep_episode`]).
    pub discarded: Vec<u64>,
}

/// Runs one episode per seed in `seeds` on the current rayon pool; each worker builds its own
/// env with `make_env` and expert with `make_expert`. Keeps the successful episodes the expert
/// accepts.
///
/// Errors with the first [`EnvError`] (in seed order) of env construction or stepping.
pub fn generate<E, X, FE, FX>(
    seeds: &[u64],
    make_env: FE,
    make_expert: FX,
) -> Result<DemoBatch, EnvError>
where
    E: Env,
    X: Expert,
    FE: Fn() -> Result<E, EnvError> + Sync,
    FX: Fn() -> X + Sync,
{
    generate_with(seeds, make_env, make_expert, None)
}

/// [`generate`] with every episode executed under `noise` (the clean expert actions are
/// recorded; see [`crate::noise`]). Same errors.
pub fn generate_with<E, X, FE, FX>(
    seeds: &[u64],
    make_env: FE,
    make_expert: FX,
    noise: Option<&ExecutionNoise>,
) -> Result<DemoBatch, EnvError>
where
    E: Env,
    X: Expert,
    FE: Fn() -> Result<E, EnvError> + Sync,
    FX: Fn() -> X + Sync,
{
    let results = run_all(seeds, make_env, make_expert, noise)?;
    let mut episodes = Vec::new();
    let mut discarded = Vec::new();
    let mut attempts = Vec::with_capacity(results.len());
    for (ep, keep) in results {
        attempts.push(ep.outcome.clone());
        match (ep.outcome.success, keep) {
            (true, true) => episodes.push(ep),
            (true, false) => discarded.push(ep.outcome.seed),
            (false, _) => {}
        }
    }
    Ok(DemoBatch {
        episodes,
        attempts,
        discarded,
    })
}

/// Runs one episode per seed like [`generate_with`] and returns every episode, successful or
/// not, in seed order, each with whether the expert accepts it ([`Expert::keep_episode`]).
/// Same errors.
pub fn run_all<E, X, FE, FX>(
    seeds: &[u64],
    make_env: FE,
    make_expert: FX,
    noise: Option<&ExecutionNoise>,
) -> Result<Vec<(Episode, bool)>, EnvError>
where
    E: Env,
    X: Expert,
    FE: Fn() -> Result<E, EnvError> + Sync,
    FX: Fn() -> X + Sync,
{
    let results: Vec<Result<(Episode, bool), EnvError>> = seeds
        .par_iter()
        .map_init(
            || (make_env(), make_expert()),
            |(env, expert), &seed| match env {
                Ok(env) => {
                    run_episode_with(env, expert, seed, noise).map(|ep| (ep, expert.keep_episode()))
                }
                Err(e) => Err(e.clone()),
            },
        )
        .collect();
    // Sequentially, so the error returned is the first in seed order.
    results.into_iter().collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use olx_core::env::{ArraySpec, EnvSpec, EnvState, Observation, Step};

    /// A one-step env that always succeeds.
    struct Instant(EnvSpec);

    impl Env for Instant {
        fn spec(&self) -> &EnvSpec {
            &self.0
        }
        fn reset(&mut self, _seed: u64) -> Result<Observation, EnvError> {
            Ok(Observation::default())
        }
        fn step(&mut self, _action: &[f64]) -> Result<Step, EnvError> {
            Ok(Step {
                obs: Observation::default(),
                success: true,
                done: true,
                truncated: false,
                failure: None,
            })
        }
        fn observation(&self) -> Result<Observation, EnvError> {
            Ok(Observation::default())
        }
        fn snapshot(&self) -> Result<EnvState, EnvError> {
            Err(EnvError::NotReset)
        }
        fn restore(&mut self, _state: &EnvState) -> Result<Observation, EnvError> {
            Err(EnvError::NotReset)
        }
    }

    /// Rejects the episodes of odd seeds.
    struct Picky(u64);

    impl Expert for Picky {
        fn act(&mut self, _obs_history: &[Observation]) -> Vec<f64> {
            vec![0.0]
        }
        fn reset(&mut self, seed: u64) {
            self.0 = seed;
        }
        fn keep_episode(&self) -> bool {
            self.0 % 2 == 0
        }
    }

    #[test]
    fn successful_episodes_the_expert_rejects_are_discarded() {
        let make_env = || {
            Ok(Instant(EnvSpec {
                name: "instant".into(),
                action: ArraySpec::new("action", vec![-1.0], vec![1.0])?,
                observation: Vec::new(),
                control_hz: 1.0,
                max_steps: 1,
            }))
        };
        let batch = generate(&[0, 1, 2, 3, 4], make_env, || Picky(0)).unwrap();
        let kept: Vec<u64> = batch.episodes.iter().map(|e| e.outcome.seed).collect();
        assert_eq!(kept, [0, 2, 4]);
        assert_eq!(batch.discarded, [1, 3]);
        assert_eq!(batch.attempts.len(), 5);
    }
}
