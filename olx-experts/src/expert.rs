//! The interface of every scripted expert, and how experts derive their per-episode
//! randomness from a seed.

use olx_core::env::Observation;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A scripted expert: maps the observation history of an episode to the next action.
///
/// A *Markovian* expert's action depends only on the last two observations of the history
/// (current and previous), so a fresh expert given those two frames acts exactly as one that
/// saw the whole episode (tested by property tests). A *non-Markovian* expert also carries
/// hidden state (latent variables drawn at [`Expert::reset`], counters and a committed
/// decision updated by each [`Expert::act`]): call `act` exactly once per control step.
pub trait Expert: Send {
    /// The action for the newest observation `obs_history.last()` (oldest first). An empty
    /// history yields the expert's documented fallback action (of the env's action length).
    /// A stateful expert advances its hidden state by one control step per call.
    fn act(&mut self, obs_history: &[Observation]) -> Vec<f64>;

    /// Forgets everything about the current episode and starts a new one: an expert with
    /// latent variables draws them from `seed` (see [`latent_rng`]); a deterministic Markovian
    /// expert ignores it.
    fn reset(&mut self, seed: u64);

    /// Whether the episode run since the last [`Expert::reset`] is fit to be a demo (default:
    /// always). Demo generation drops successful episodes for which this is false: the
    /// Kitchen expert flags episodes whose state machine re-entered a phase it had left, as
    /// the originals discard them.
    fn keep_episode(&self) -> bool {
        true
    }

    /// The name of the state machine's state for the newest observation of `obs_history`,
    /// as of the last [`Expert::act`] on that history (e.g. `"Kettle/Grasp"`, `"Insert
    /// (pause)"`), for rollout logs and visualization. A Markovian expert recomputes it from
    /// the observation; a non-Markovian one reports its stored state and what its last step
    /// did. `None` (the default) for experts without a state machine (a learned agent) and
    /// for an empty history or an observation the expert cannot read.
    fn state_label(&self, obs_history: &[Observation]) -> Option<String> {
        let _ = obs_history;
        None
    }
}

/// `state`, followed by what the last step did when it was not the state machine's own
/// action (`plain` false): `"Grasp (sticky)"`. For [`Expert::state_label`].
pub(crate) fn with_mode(state: String, mode: &impl std::fmt::Debug, plain: bool) -> String {
    if plain {
        state
    } else {
        format!("{state} ({})", format!("{mode:?}").to_lowercase())
    }
}

/// An expert's random stream for the episode seeded by `seed`: ChaCha8 keyed by `seed` on
/// stream `tag`. The envs draw their resets from stream 0 of the same seed, so an expert
/// using a non-zero `tag` is independent of the env's randomness; distinct tags give
/// independent streams (one per injection keeps ablations from shifting each other's draws).
pub fn latent_rng(seed: u64, tag: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(tag);
    rng
}

/// Mixes `parts` into `base` (SplitMix64 finalizer after each part): a seed for one of many
/// sub-episodes, e.g. `derive_seed(policy_seed, &[env_slot, episode_in_slot])`. Different
/// parts give unrelated seeds; the same parts always the same seed.
pub fn derive_seed(base: u64, parts: &[u64]) -> u64 {
    let mut h = base;
    for &p in parts {
        h ^= p.wrapping_add(0x9e37_79b9_7f4a_7c15).wrapping_add(h << 6);
        h = h.wrapping_add(0x9e37_79b9_7f4a_7c15);
        h = (h ^ (h >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        h = (h ^ (h >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        h ^= h >> 31;
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;

    #[test]
    fn derived_seeds_differ_by_part_and_repeat() {
        let a = derive_seed(7, &[0, 0]);
        assert_eq!(a, derive_seed(7, &[0, 0]));
        assert_ne!(a, derive_seed(7, &[1, 0]));
        assert_ne!(a, derive_seed(7, &[0, 1]));
        assert_ne!(a, derive_seed(8, &[0, 0]));
        assert_ne!(derive_seed(7, &[1, 0]), derive_seed(7, &[0, 1]));
    }

    #[test]
    fn latent_streams_are_independent_of_stream_zero() {
        let mut env_like = ChaCha8Rng::seed_from_u64(3);
        let mut expert = latent_rng(3, 0x6e6d);
        let a: u64 = env_like.random();
        let b: u64 = expert.random();
        assert_ne!(a, b);
        let mut again = latent_rng(3, 0x6e6d);
        assert_eq!(b, again.random::<u64>());
    }
}

/// The latent counts of the ARX-5 experts' injections (the pill and baggie experts): a number
/// of shake steps, and one pause of a number of steps once a progress measure reaches a
/// threshold, all drawn per episode and invisible in the observations.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ShakesAndPause {
    /// Shake steps left, and steps shaken so far.
    shake_left: u32,
    shake_step: u32,
    /// Steps per half-period of the shake.
    shake_steps: u32,
    /// The progress at which to pause, and pause steps left.
    pause_at: f64,
    pause_left: u32,
    /// What the current step did, as far as the injections go (for [`Expert::state_label`]).
    last: LatentStep,
}

/// What an ARX-5 expert's step did, as far as its injections go.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum LatentStep {
    /// The rules' own action.
    Rules,
    /// A pause step (hold).
    Pause,
    /// A shake step.
    Shake,
}

/// How [`ShakesAndPause::draw`] draws the counts.
pub(crate) struct ShakePauseDraw {
    pub shake_probability: f64,
    pub shake_half_periods: [u32; 2],
    pub shake_steps: u32,
    pub pause_probability: f64,
    pub pause_steps: [u32; 2],
    /// Where along the progress measure the pause may start.
    pub pause_at: std::ops::Range<f64>,
}

impl ShakesAndPause {
    /// No shake, no pause.
    pub(crate) fn none() -> Self {
        Self {
            shake_left: 0,
            shake_step: 0,
            shake_steps: 1,
            pause_at: f64::INFINITY,
            pause_left: 0,
            last: LatentStep::Rules,
        }
    }

    /// Starts a control step: until [`Self::pause`] or [`Self::shake`] fires, the step is the
    /// rules' own.
    pub(crate) fn begin_step(&mut self) {
        self.last = LatentStep::Rules;
    }

    /// `phase` with what the current step did when it was an injection: `"Insert (shake)"`.
    pub(crate) fn label(&self, phase: &impl std::fmt::Debug) -> String {
        with_mode(
            format!("{phase:?}"),
            &self.last,
            self.last == LatentStep::Rules,
        )
    }

    /// Draws an episode's counts from `rng`: whether to shake and an even number of
    /// half-periods (so a shake ends where it began), then whether to pause, for how long and
    /// where.
    pub(crate) fn draw(rng: &mut ChaCha8Rng, d: &ShakePauseDraw) -> Self {
        let mut s = Self::none();
        s.shake_steps = d.shake_steps.max(1);
        if rng.random::<f64>() < d.shake_probability {
            let [lo, hi] = d.shake_half_periods;
            s.shake_left =
                2 * rng.random_range(lo.min(hi).div_ceil(2)..=hi.max(lo) / 2) * d.shake_steps;
        }
        if rng.random::<f64>() < d.pause_probability {
            let [lo, hi] = d.pause_steps;
            s.pause_left = rng.random_range(lo.min(hi)..=hi.max(lo));
            s.pause_at = rng.random_range(d.pause_at.clone());
        }
        s
    }

    /// Whether to hold this step, at `progress`: uses one pause step when the pause is due.
    pub(crate) fn pause(&mut self, progress: f64) -> bool {
        if self.pause_left > 0 && progress >= self.pause_at {
            self.pause_left -= 1;
            self.last = LatentStep::Pause;
            true
        } else {
            false
        }
    }

    /// This step's shake offset (`±amplitude`, alternating every half-period), or `None` when
    /// the shake is over; uses one shake step.
    pub(crate) fn shake(&mut self, amplitude: f64) -> Option<f64> {
        if self.shake_left == 0 {
            return None;
        }
        self.shake_left -= 1;
        self.last = LatentStep::Shake;
        let half = (self.shake_step / self.shake_steps) % 2;
        self.shake_step += 1;
        Some(if half == 0 { amplitude } else { -amplitude })
    }
}
