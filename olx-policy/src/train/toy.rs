//! Toy low-dim datasets that check a policy learns what it should (tests and `train_toy`).
//!
//! - [`history_task`]: the action needs a value that is only shown every few frames, so a policy
//!   with a long context (`T_o ≥ period`) can act perfectly while `T_o = 2` often cannot.
//! - [`clock_task`]: observation and action are the episode clock, so the alignment of the
//!   predicted sequence (past tokens, then future actions) can be read off the prediction.
//! - [`reach_task`]: a few smooth distinct trajectories to memorize.

use super::data::Episode;
use super::rng::SeededRng;

/// The hidden-value ("latent count") task.
///
/// Each episode has two latents `u ~ U(−2, 2)` and `w ~ U(−1, 1)`; the action is `u + w` at
/// every step (1-D). The observation (3-D) is `[u, flash·w, flash]` with `flash = 1` on frames
/// `t ≡ 0 (mod period)` and 0 otherwise: `u` is always visible, `w` only on flash frames. A
/// `T_o ≥ period` window always contains a flash (padding repeats frame 0, itself a flash);
/// a `T_o = 2` window contains one only on 2 of `period` frames.
pub fn history_task(n_episodes: usize, len: usize, period: usize, seed: u64) -> Vec<Episode> {
    let mut rng = SeededRng::derived(seed, "history-task");
    let period = period.max(1);
    (0..n_episodes)
        .map(|_| {
            let u = (rng.uniform() * 4.0 - 2.0) as f32;
            let w = (rng.uniform() * 2.0 - 1.0) as f32;
            let mut obs = Vec::with_capacity(3 * len);
            for t in 0..len {
                let flash = if t % period == 0 { 1.0 } else { 0.0 };
                obs.extend_from_slice(&[u, flash * w, flash]);
            }
            Episode {
                obs,
                action: vec![u + w; len],
                extra: None,
            }
        })
        .collect()
}

/// The clock task: `obs_t = action_t = [t / len, offset]` (2-D), with a per-episode offset in
/// `[−0.5, 0.5]` so episodes differ. The action at step `t` is exactly the observation at `t`.
pub fn clock_task(n_episodes: usize, len: usize, seed: u64) -> Vec<Episode> {
    let mut rng = SeededRng::derived(seed, "clock-task");
    (0..n_episodes)
        .map(|_| {
            let off = (rng.uniform() - 0.5) as f32;
            let v: Vec<f32> = (0..len)
                .flat_map(|t| [t as f32 / len as f32, off])
                .collect();
            Episode {
                obs: v.clone(),
                action: v,
                extra: None,
            }
        })
        .collect()
}

/// A few distinct smooth 2-D trajectories to memorize: episode `k` observes `[k/n, t/len]` and
/// acts `[cos(φ_k + 2πt/len), sin(2φ_k + 2πt/len)]` with a random phase `φ_k`.
pub fn reach_task(n_episodes: usize, len: usize, seed: u64) -> Vec<Episode> {
    let mut rng = SeededRng::derived(seed, "reach-task");
    (0..n_episodes)
        .map(|k| {
            let phi = rng.uniform() * std::f64::consts::TAU;
            let mut obs = Vec::with_capacity(2 * len);
            let mut action = Vec::with_capacity(2 * len);
            for t in 0..len {
                let s = std::f64::consts::TAU * t as f64 / len as f64;
                obs.extend_from_slice(&[k as f32 / n_episodes as f32, t as f32 / len as f32]);
                action.extend_from_slice(&[(phi + s).cos() as f32, (2.0 * phi + s).sin() as f32]);
            }
            Episode {
                obs,
                action,
                extra: None,
            }
        })
        .collect()
}
