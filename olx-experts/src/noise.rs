//! "Record clean, execute noisy": Gaussian noise on the actions an expert's episode executes,
//! while the clean expert action is what the demo records (DART, Laskey et al. 2017; the
//! exploratory noise injection of Zhang et al. 2025, with a fraction of clean episodes).
//!
//! The executed noise pushes the episode into states the clean expert never visits, and the
//! recorded labels there are the expert's corrections: a policy trained on them learns to
//! recover instead of compounding its errors. Each episode's noise comes from its own stream of
//! the episode seed ([`crate::latent_rng`]), so demos stay reproducible at any thread count.
//!
//! ```
//! use olx_experts::noise::ExecutionNoise;
//! let noise = ExecutionNoise { std: vec![0.01], clean_fraction: 0.2 };
//! noise.validate(2)?;
//! let mut episode = noise.episode(7);
//! let executed = episode.perturb(&[0.02, -0.01], &[-0.05, -0.05], &[0.05, 0.05]);
//! assert!(executed.iter().all(|v| v.abs() <= 0.05));
//! # Ok::<(), olx_experts::noise::NoiseConfigError>(())
//! ```

use crate::expert::latent_rng;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Stream tag of the execution noise (see [`latent_rng`]); distinct from the experts' tags.
const NOISE_STREAM: u64 = 0x006e_6f69_7365; // "noise"

/// Settings of the executed noise (TOML table; every field has a default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExecutionNoise {
    /// Standard deviation of the zero-mean Gaussian added to each executed action dimension, in
    /// the action's units: one value for every dimension, or one per dimension. Default
    /// `[0.01]` (1 cm on Push-T's xy actions). The noisy action is clipped to the action spec.
    pub std: Vec<f64>,
    /// Fraction of episodes executed without noise, drawn per episode seed. Default 0.
    pub clean_fraction: f64,
}

impl Default for ExecutionNoise {
    fn default() -> Self {
        Self {
            std: vec![0.01],
            clean_fraction: 0.0,
        }
    }
}

/// A noise setting that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NoiseConfigError {
    /// `std` has neither one value nor one per action dimension.
    #[error("execution noise: `std` has {len} values; give 1 or one per action dimension ({action_dim})")]
    StdLength {
        /// Values given.
        len: usize,
        /// The action's dimensions.
        action_dim: usize,
    },
    /// A standard deviation is negative or not finite.
    #[error("execution noise: `std[{index}]` = {value} must be finite and ≥ 0")]
    BadStd {
        /// Its index.
        index: usize,
        /// The value.
        value: f64,
    },
    /// `clean_fraction` is outside [0, 1].
    #[error("execution noise: `clean_fraction` = {0} must be in [0, 1]")]
    BadCleanFraction(f64),
}

impl ExecutionNoise {
    /// Checks the setting against an action of `action_dim` values. Errors with
    /// [`NoiseConfigError`] naming the bad field.
    pub fn validate(&self, action_dim: usize) -> Result<(), NoiseConfigError> {
        if self.std.len() != 1 && self.std.len() != action_dim {
            return Err(NoiseConfigError::StdLength {
                len: self.std.len(),
                action_dim,
            });
        }
        if let Some((index, &value)) = self
            .std
            .iter()
            .enumerate()
            .find(|(_, s)| !(s.is_finite() && **s >= 0.0))
        {
            return Err(NoiseConfigError::BadStd { index, value });
        }
        if !(0.0..=1.0).contains(&self.clean_fraction) {
            return Err(NoiseConfigError::BadCleanFraction(self.clean_fraction));
        }
        Ok(())
    }

    /// The noise of the episode with reset seed `seed`: clean with probability
    /// `clean_fraction`, otherwise Gaussian. The same seed always gives the same draws.
    pub fn episode(&self, seed: u64) -> EpisodeNoise {
        let mut rng = latent_rng(seed, NOISE_STREAM);
        let clean = rng.random::<f64>() < self.clean_fraction;
        EpisodeNoise {
            std: self.std.clone(),
            clean,
            rng,
        }
    }
}

/// One episode's executed noise (see [`ExecutionNoise::episode`]).
#[derive(Debug, Clone)]
pub struct EpisodeNoise {
    std: Vec<f64>,
    clean: bool,
    rng: ChaCha8Rng,
}

impl EpisodeNoise {
    /// Whether this episode runs without noise.
    pub fn is_clean(&self) -> bool {
        self.clean
    }

    /// The action to execute for the expert's `action`: `action + std ⊙ z`, `z` standard
    /// normal, clipped to `[low, high]` per dimension (the clean action itself, unclipped, in a
    /// clean episode).
    pub fn perturb(&mut self, action: &[f64], low: &[f64], high: &[f64]) -> Vec<f64> {
        if self.clean {
            return action.to_vec();
        }
        action
            .iter()
            .enumerate()
            .map(|(i, &a)| {
                let s = if self.std.len() == 1 {
                    self.std[0]
                } else {
                    self.std[i]
                };
                let v = a + s * standard_normal(&mut self.rng);
                match (low.get(i), high.get(i)) {
                    (Some(&lo), Some(&hi)) => v.clamp(lo, hi),
                    _ => v,
                }
            })
            .collect()
    }
}

/// A standard normal draw (Box–Muller).
pub fn standard_normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_have_the_configured_spread_and_respect_bounds() {
        let noise = ExecutionNoise {
            std: vec![0.01, 0.03],
            clean_fraction: 0.0,
        };
        let mut ep = noise.episode(3);
        let n = 20_000;
        let (mut s0, mut s1) = (0.0, 0.0);
        for _ in 0..n {
            let a = ep.perturb(&[0.0, 0.0], &[-1.0, -1.0], &[1.0, 1.0]);
            s0 += a[0] * a[0];
            s1 += a[1] * a[1];
        }
        let (sd0, sd1) = ((s0 / n as f64).sqrt(), (s1 / n as f64).sqrt());
        assert!(
            (sd0 - 0.01).abs() < 5e-4 && (sd1 - 0.03).abs() < 1.5e-3,
            "{sd0} {sd1}"
        );
        let clipped = ep.perturb(&[0.05], &[-0.05], &[0.05]);
        assert!(clipped[0] <= 0.05);
    }

    #[test]
    fn same_seed_same_noise_and_clean_fraction_holds() {
        let noise = ExecutionNoise {
            std: vec![0.02],
            clean_fraction: 0.3,
        };
        let draw = |seed| {
            let mut ep = noise.episode(seed);
            (ep.is_clean(), ep.perturb(&[0.0; 3], &[-1.0; 3], &[1.0; 3]))
        };
        assert_eq!(draw(11), draw(11));
        let clean = (0..2000u64)
            .filter(|&s| noise.episode(s).is_clean())
            .count();
        assert!((500..700).contains(&clean), "{clean} clean of 2000");
        let mut ep = (0..100u64)
            .map(|s| noise.episode(s))
            .find(|e| e.is_clean())
            .unwrap();
        assert_eq!(
            ep.perturb(&[0.5, 2.0], &[0.0; 2], &[1.0; 2]),
            vec![0.5, 2.0]
        );
    }

    #[test]
    fn bad_settings_are_named() {
        let bad = |std: Vec<f64>, clean_fraction| {
            ExecutionNoise {
                std,
                clean_fraction,
            }
            .validate(2)
            .unwrap_err()
            .to_string()
        };
        assert!(bad(vec![0.1; 3], 0.0).contains("3 values"));
        assert!(bad(vec![-0.1], 0.0).contains("std[0]"));
        assert!(bad(vec![0.1, f64::NAN], 0.0).contains("std[1]"));
        assert!(bad(vec![0.1], 1.5).contains("clean_fraction"));
        assert!(ExecutionNoise::default().validate(2).is_ok());
    }
}
