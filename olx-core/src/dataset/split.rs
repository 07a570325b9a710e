//! Seeded train/validation split by episode, following diffusion_policy's `get_val_mask` and
//! `downsample_mask`.
//!
//! `n_val = min(max(1, round(n · val_ratio)), n − 1)` (round half to even, as Python) episodes go to validation when
//! `val_ratio > 0` (so at least one when `n > 1`, none when `n ≤ 1`), drawn without replacement;
//! at most `max_train_episodes` of the rest are kept for training. The draw uses ChaCha8 seeded
//! with `seed` and a partial Fisher–Yates shuffle written here, so a split is stable across
//! platforms and `rand` versions (it does not reproduce numpy's draw).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::error::{DatasetError, Result};

/// How to split episodes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SplitConfig {
    /// Fraction of episodes for validation, in `[0, 1)`.
    pub val_ratio: f64,
    /// Seed of the draw.
    pub seed: u64,
    /// Keep at most this many training episodes (drawn with the same seed), if set.
    pub max_train_episodes: Option<usize>,
}

impl Default for SplitConfig {
    /// The authors' defaults: `val_ratio` 0.05, seed 42, all training episodes.
    fn default() -> Self {
        Self {
            val_ratio: 0.05,
            seed: 42,
            max_train_episodes: None,
        }
    }
}

/// Per-episode masks; no episode is in both.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Split {
    /// `train[i]`: episode `i` is used for training.
    pub train: Vec<bool>,
    /// `val[i]`: episode `i` is used for validation.
    pub val: Vec<bool>,
}

impl Split {
    /// Indices of the training episodes, ascending.
    pub fn train_indices(&self) -> Vec<usize> {
        indices(&self.train)
    }

    /// Indices of the validation episodes, ascending.
    pub fn val_indices(&self) -> Vec<usize> {
        indices(&self.val)
    }
}

fn indices(mask: &[bool]) -> Vec<usize> {
    mask.iter()
        .enumerate()
        .filter_map(|(i, &m)| m.then_some(i))
        .collect()
}

/// Uniform integer in `0..n` (`n > 0`) by rejection, free of modulo bias.
fn below(rng: &mut ChaCha8Rng, n: u64) -> u64 {
    let zone = u64::MAX - (u64::MAX % n);
    loop {
        let x = rng.next_u64();
        if x < zone {
            return x % n;
        }
    }
}

/// `k` distinct items of `pool`, drawn without replacement (partial Fisher–Yates).
fn choose(rng: &mut ChaCha8Rng, mut pool: Vec<usize>, k: usize) -> Vec<usize> {
    let k = k.min(pool.len());
    for i in 0..k {
        let j = i + below(rng, (pool.len() - i) as u64) as usize;
        pool.swap(i, j);
    }
    pool.truncate(k);
    pool
}

/// Splits `n_episodes` episodes into train and validation sets (module docs for the rule).
///
/// # Errors
/// [`DatasetError::Config`] if `val_ratio` is not in `[0, 1)` (or NaN).
pub fn split_episodes(n_episodes: usize, config: &SplitConfig) -> Result<Split> {
    let r = config.val_ratio;
    if !(0.0..1.0).contains(&r) {
        return Err(DatasetError::Config(format!(
            "val_ratio must be in [0, 1), got {r}"
        )));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let mut val = vec![false; n_episodes];
    if r > 0.0 && n_episodes > 1 {
        // Python's `round` rounds half to even.
        let n_val = ((n_episodes as f64 * r).round_ties_even() as usize)
            .max(1)
            .min(n_episodes - 1);
        for i in choose(&mut rng, (0..n_episodes).collect(), n_val) {
            val[i] = true;
        }
    }
    let mut train: Vec<bool> = val.iter().map(|v| !v).collect();
    if let Some(max) = config.max_train_episodes {
        let pool = indices(&train);
        if pool.len() > max {
            train = vec![false; n_episodes];
            for i in choose(&mut rng, pool, max) {
                train[i] = true;
            }
        }
    }
    Ok(Split { train, val })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn choose_is_uniform_enough() {
        // Each of 5 items should be drawn about 2/5 of the time when choosing 2.
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut counts = [0usize; 5];
        for _ in 0..5000 {
            for i in choose(&mut rng, (0..5).collect(), 2) {
                counts[i] += 1;
            }
        }
        for c in counts {
            assert!((1800..2200).contains(&c), "counts {counts:?}");
        }
    }
}
