//! Running an expert in an environment for one episode.

use crate::expert::Expert;
use crate::noise::ExecutionNoise;
use olx_core::env::{Env, EnvError, Observation};
use serde::{Deserialize, Serialize};

/// How one expert episode ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeOutcome {
    /// Reset seed.
    pub seed: u64,
    /// Whether the task's success test held.
    pub success: bool,
    /// Control steps taken.
    pub steps: usize,
    /// Failure reason, if the env flagged one.
    pub failure: Option<String>,
}

/// A recorded episode: observations `obs[0..=steps]` and the expert's actions between them (with
/// execution noise, the clean actions the expert chose, not the noisy ones executed).
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    /// The outcome.
    pub outcome: EpisodeOutcome,
    /// Observations, the reset observation first (`actions.len() + 1` of them).
    pub observations: Vec<Observation>,
    /// Actions, one per step.
    pub actions: Vec<Vec<f64>>,
}

/// Resets `env` and `expert` from `seed` (the expert draws its latent variables, if any, from
/// its own stream of the same seed), then steps the expert's actions until the episode ends.
/// The expert sees the whole history of the episode. Errors with the env's
/// [`EnvError`] (e.g. when the expert returns an action of the wrong length).
pub fn run_episode(
    env: &mut dyn Env,
    expert: &mut dyn Expert,
    seed: u64,
) -> Result<Episode, EnvError> {
    run_episode_with(env, expert, seed, None)
}

/// [`run_episode`] that executes each expert action with `noise` added (clipped to the env's
/// action spec) and records the clean one ("record clean, execute noisy"; see
/// [`crate::noise`]). The noise depends only on `seed`. A `noise` that does not fit the env's
/// action ([`ExecutionNoise::validate`]) is an [`EnvError::InvalidSpec`] named
/// `execution_noise`.
pub fn run_episode_with(
    env: &mut dyn Env,
    expert: &mut dyn Expert,
    seed: u64,
    noise: Option<&ExecutionNoise>,
) -> Result<Episode, EnvError> {
    let (low, high) = {
        let a = &env.spec().action;
        (a.low.clone(), a.high.clone())
    };
    if let Some(n) = noise {
        n.validate(low.len()).map_err(|e| EnvError::InvalidSpec {
            name: "execution_noise".into(),
            reason: e.to_string(),
        })?;
    }
    expert.reset(seed);
    let mut observations = vec![env.reset(seed)?];
    let mut actions = Vec::new();
    let mut noise = noise.map(|n| n.episode(seed));
    loop {
        let action = expert.act(&observations);
        let step = match &mut noise {
            Some(n) => env.step(&n.perturb(&action, &low, &high))?,
            None => env.step(&action)?,
        };
        actions.push(action);
        observations.push(step.obs);
        if step.done {
            let outcome = EpisodeOutcome {
                seed,
                success: step.success,
                steps: actions.len(),
                failure: step.failure,
            };
            return Ok(Episode {
                outcome,
                observations,
                actions,
            });
        }
    }
}
