//! A small seeded random source shared by the stochastic layers (random crops, dropout).
//!
//! Training randomness must be reproducible to the bit for a given seed, so the network owns
//! its generator (SplitMix64) instead of using candle's unseeded device RNG.

use std::sync::Mutex;

/// SplitMix64's state increment.
const GOLDEN_GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

/// SplitMix64's output function of a state.
#[inline(always)]
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The top 53 bits of `z` as a uniform in `[0, 1)`.
#[inline(always)]
fn to_unit(z: u64) -> f64 {
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// A seeded SplitMix64 generator behind a mutex (so the networks stay `Sync`).
#[derive(Debug)]
pub struct SharedRng {
    state: Mutex<u64>,
}

impl SharedRng {
    /// A generator with the given seed.
    pub fn new(seed: u64) -> Self {
        Self {
            state: Mutex::new(seed),
        }
    }

    /// Restarts the sequence from `seed`.
    pub fn reseed(&self, seed: u64) {
        *self.lock() = seed;
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, u64> {
        // A poisoned lock only means another thread panicked mid-draw; the state is still a u64.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Next 64 random bits.
    pub fn next_u64(&self) -> u64 {
        let mut s = self.lock();
        *s = s.wrapping_add(GOLDEN_GAMMA);
        mix(*s)
    }

    /// Uniform in `[0, 1)`.
    pub fn uniform(&self) -> f64 {
        to_unit(self.next_u64())
    }

    /// `n` uniforms in `[0, 1)`: the next `n` values of [`SharedRng::uniform`] (as `f32`),
    /// drawn under one lock. SplitMix64's `i`-th output depends only on the state plus `i`
    /// steps, so the loop has no carried dependency.
    pub fn uniforms(&self, n: usize) -> Vec<f32> {
        let start = {
            let mut s = self.lock();
            let start = *s;
            *s = start.wrapping_add(GOLDEN_GAMMA.wrapping_mul(n as u64));
            start
        };
        (1..=n as u64)
            .map(|i| to_unit(mix(start.wrapping_add(GOLDEN_GAMMA.wrapping_mul(i)))) as f32)
            .collect()
    }

    /// Uniform integer in `0..=max`.
    pub fn below_or_equal(&self, max: usize) -> usize {
        ((self.uniform() * (max as f64 + 1.0)) as usize).min(max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_batch_of_uniforms_is_the_next_single_draws() {
        let (a, b) = (SharedRng::new(11), SharedRng::new(11));
        let batch = a.uniforms(1000);
        let single: Vec<f32> = (0..1000).map(|_| b.uniform() as f32).collect();
        assert_eq!(batch, single);
        assert_eq!(
            a.next_u64(),
            b.next_u64(),
            "both continue from the same state"
        );
        assert!(a.uniforms(0).is_empty());
    }

    #[test]
    fn same_seed_same_sequence_and_uniform_range() {
        let a = SharedRng::new(7);
        let b = SharedRng::new(7);
        let xa: Vec<u64> = (0..5).map(|_| a.next_u64()).collect();
        let xb: Vec<u64> = (0..5).map(|_| b.next_u64()).collect();
        assert_eq!(xa, xb);
        a.reseed(7);
        assert_eq!(a.next_u64(), xa[0]);
        let u = a.uniforms(1000);
        assert!(u.iter().all(|v| (0.0..1.0).contains(v)));
        let mean = u.iter().sum::<f32>() / 1000.0;
        assert!((mean - 0.5).abs() < 0.05, "mean {mean}");
        assert!((0..100).all(|_| a.below_or_equal(3) <= 3));
    }
}
