//! Parallel, seeded demonstration generation: run an expert on many seeds across threads and
//! keep the successful episodes.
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
    /// Successful episodes, in seed order.
    pub episodes: Vec<Episode>,
    /// The outcome of every attempted seed (successful or not), in seed order.
    pub attempts: Vec<EpisodeOutcome>,
}

/// Runs one episode per seed in `seeds` on the current rayon pool; each worker builds its own
/// env with `make_env` and expert with `make_expert`. Keeps successful episodes only.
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
    let results: Vec<Result<Episode, EnvError>> = seeds
        .par_iter()
        .map_init(
            || (make_env(), make_expert()),
            |(env, expert), &seed| match env {
                Ok(env) => run_episode_with(env, expert, seed, noise),
                Err(e) => Err(e.clone()),
            },
        )
        .collect();
    let mut episodes = Vec::new();
    let mut attempts = Vec::with_capacity(results.len());
    for r in results {
        let ep = r?;
        attempts.push(ep.outcome.clone());
        if ep.outcome.success {
            episodes.push(ep);
        }
    }
    Ok(DemoBatch { episodes, attempts })
}
