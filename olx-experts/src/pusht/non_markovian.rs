//! The non-Markovian Push-T expert: the Markovian pushing planner plus injected hidden state.
//!
//! [`NonMarkovianPushExpert`] wraps [`MarkovianPushExpert`] and adds four injections, each on
//! its own switch in [`NonMarkovianConfig`] (all on by default). Each makes the action depend
//! on something the policy's last two observations do not show, so a fresh expert given
//! those two frames acts differently from the running one (a property test finds such a
//! step):
//!
//! 1. **Latent plan** ([`LatentPlanConfig`]). At [`Expert::reset`] the expert draws, once per
//!    episode, an offset for every candidate contact along its edge (σ 6 mm: contact and
//!    pre-contact points slide together), an outward offset for every approach waypoint
//!    around the T (σ 7 mm) and, for variant D, an offset of the point the pusher returns to
//!    (σ 5 mm per axis); offsets are clipped to ±2σ. The planner then scores and targets
//!    the offset contacts. *Why non-Markovian:* the offsets are drawn from the seed, not
//!    observed, so the same pusher/T configuration gets different contacts and paths in
//!    different episodes.
//! 2. **Sticky transitions** ([`StickyConfig`]). The expert keeps a *committed* decision
//!    (approach candidate `i`, push on edge `e`, return). When the planner's fresh decision is
//!    of another phase ([`Decision::same_phase`]), a latent coin (probability
//!    [`StickyConfig::probability`]) decides whether the change is sticky; if so it draws
//!    `k ~ U{k_min..=k_max}` and keeps executing the committed decision for `k` more steps
//!    (pushes may then shrink to zero rather than keep a minimum push) before adopting the
//!    planner's latest decision. *Why:* how long it has been waiting, and what it committed
//!    to, are hidden.
//! 3. **Latent-count alignment maneuvers** ([`AlignmentConfig`]). When the committed decision
//!    goes from approaching candidate `i` to pushing on `i`'s edge with the pusher near `i`'s
//!    pre-contact point, a latent coin (probability [`AlignmentConfig::probability`])
//!    decides whether the expert first runs `n ~ U{1..=max_iterations}` iterations of
//!    `U{min_steps..=max_steps}` noised steps each: it backs off along the edge's outward
//!    normal and sideways by a random offset (redrawn per iteration) with per-step jitter,
//!    and re-approaches (once per approached candidate). *Why:* the coin, the iteration count
//!    and the steps left are hidden; a frame in the middle of a maneuver looks like one
//!    before a push.
//! 4. **Idle pauses** ([`PauseConfig`]). A hidden schedule: after `U{gap_min..=gap_max}`
//!    acting steps the expert holds still (M: zero delta; D: the measured pusher position)
//!    for `U{len_min..=len_max}` steps, then draws the next gap. Nothing else advances during
//!    a pause. *Why:* the time since the last pause and the pause's remaining length are
//!    hidden; a frame during a pause looks like one right before moving on.
//!
//! Each injection draws from its own ChaCha stream of the episode seed
//! ([`crate::expert::latent_rng`]), so the expert is deterministic given (seed, observation
//! sequence), its draws are independent of the env's, and switching one injection off does
//! not change the others' draws. With every switch off the expert acts exactly like the
//! Markovian one. Call [`Expert::act`] exactly once per control step.
//!
//! The defaults keep the expert a good demonstrator: on 200 seeded resets the Markovian
//! expert solves PushT-M in ~36 steps on average, this one in ~109 (≥ 85% success within
//! the 200-step limit); PushT-D has ample time (750 steps).
//!
//! ```
//! use olx_core::env::Env;
//! use olx_experts::pusht::{NonMarkovianConfig, NonMarkovianPushExpert};
//! use olx_experts::Expert;
//! use olx_tasks::pusht::{PushT, PushTConfig, Variant};
//!
//! let mut env = PushT::new(Variant::M)?;
//! let mut expert = NonMarkovianPushExpert::new(PushTConfig::m(), NonMarkovianConfig::default())?;
//! expert.reset(7); // draws this episode's latent plan, delays and schedules
//! let obs = vec![env.reset(7)?];
//! let action = expert.act(&obs);
//! assert!(env.spec().action.contains(&action));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use super::{Decision, MarkovianPushExpert, PushPlannerConfig};
use crate::expert::{latent_rng, Expert};
use olx_core::env::Observation;
use olx_tasks::pusht::geometry::{tee_distance_local, Pose2, PUSHER_RADIUS};
use olx_tasks::pusht::{PushTConfig, Variant};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Stream tags of the four injections (see [`latent_rng`]); non-zero, so independent of the
/// env's stream 0.
const STREAM_PLAN: u64 = 0x6e6d_0001;
const STREAM_STICKY: u64 = 0x6e6d_0002;
const STREAM_ALIGN: u64 = 0x6e6d_0003;
const STREAM_PAUSE: u64 = 0x6e6d_0004;

/// Offsets are clipped to this many standard deviations.
const CLIP_SIGMAS: f64 = 2.0;

/// The latent plan: per-episode offsets of the planner's targets (m).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LatentPlanConfig {
    /// Whether the injection is on.
    pub enabled: bool,
    /// σ of each candidate contact's offset along its edge.
    pub contact_sigma: f64,
    /// σ of each approach waypoint's outward offset.
    pub waypoint_sigma: f64,
    /// σ per axis of variant D's return-point offset.
    pub return_sigma: f64,
}

impl Default for LatentPlanConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            contact_sigma: 0.006,
            waypoint_sigma: 0.007,
            return_sigma: 0.005,
        }
    }
}

/// Sticky transitions: a change of phase waits `U{k_min..=k_max}` steps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StickyConfig {
    /// Whether the injection is on.
    pub enabled: bool,
    /// Fewest extra steps in the old phase.
    pub k_min: u32,
    /// Most extra steps in the old phase (the paper: up to 16).
    pub k_max: u32,
    /// Probability that a given phase change is sticky (a latent coin per change).
    pub probability: f64,
}

impl Default for StickyConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            k_min: 2,
            k_max: 16,
            probability: 0.5,
        }
    }
}

/// Latent-count alignment maneuvers before a push.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AlignmentConfig {
    /// Whether the injection is on.
    pub enabled: bool,
    /// Most iterations per maneuver (drawn from `1..=max_iterations`; the paper: 3).
    pub max_iterations: u32,
    /// Fewest steps per iteration.
    pub min_steps: u32,
    /// Most steps per iteration (the paper: 10).
    pub max_steps: u32,
    /// Largest back-off from the pre-contact point along the outward normal (m; drawn
    /// uniformly from `[0.3, 1] ×` this).
    pub back_off: f64,
    /// σ of the sideways offset along the edge (m).
    pub lateral_sigma: f64,
    /// σ per axis of the per-step jitter of the target (m).
    pub jitter_sigma: f64,
    /// Probability that a given push start gets a maneuver (a latent coin per push start).
    pub probability: f64,
}

impl Default for AlignmentConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            max_iterations: 3,
            min_steps: 4,
            max_steps: 10,
            back_off: 0.015,
            lateral_sigma: 0.004,
            jitter_sigma: 0.0015,
            probability: 0.5,
        }
    }
}

/// Idle pauses on a hidden schedule (counts in control steps).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PauseConfig {
    /// Whether the injection is on.
    pub enabled: bool,
    /// Fewest acting steps between pauses (at least 1).
    pub gap_min: u32,
    /// Most acting steps between pauses.
    pub gap_max: u32,
    /// Shortest pause (at least 1).
    pub len_min: u32,
    /// Longest pause.
    pub len_max: u32,
}

impl Default for PauseConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            gap_min: 20,
            gap_max: 60,
            len_min: 2,
            len_max: 8,
        }
    }
}

/// The non-Markovian injections (see the module docs). `Default`: all on.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NonMarkovianConfig {
    /// Per-episode target offsets.
    pub latent_plan: LatentPlanConfig,
    /// Delayed phase changes.
    pub sticky: StickyConfig,
    /// Noised re-approaches before a push.
    pub alignment: AlignmentConfig,
    /// Idle pauses.
    pub pauses: PauseConfig,
}

impl NonMarkovianConfig {
    /// Every injection off: the expert is then the Markovian one.
    pub fn none() -> Self {
        let mut c = Self::default();
        c.latent_plan.enabled = false;
        c.sticky.enabled = false;
        c.alignment.enabled = false;
        c.pauses.enabled = false;
        c
    }

    /// Checks the parameters (also of switched-off injections): every σ and length finite
    /// and ≥ 0, every range `min ≤ max`, at least one alignment iteration, pause gaps and
    /// lengths at least 1 step. Errors with [`NonMarkovianConfigError`] naming the field.
    pub fn validate(&self) -> Result<(), NonMarkovianConfigError> {
        let lengths = [
            ("latent_plan.contact_sigma", self.latent_plan.contact_sigma),
            (
                "latent_plan.waypoint_sigma",
                self.latent_plan.waypoint_sigma,
            ),
            ("latent_plan.return_sigma", self.latent_plan.return_sigma),
            ("alignment.back_off", self.alignment.back_off),
            ("alignment.lateral_sigma", self.alignment.lateral_sigma),
            ("alignment.jitter_sigma", self.alignment.jitter_sigma),
        ];
        NonMarkovianConfigError::check_lengths(&lengths)?;
        let probabilities = [
            ("sticky.probability", self.sticky.probability),
            ("alignment.probability", self.alignment.probability),
        ];
        NonMarkovianConfigError::check_probabilities(&probabilities)?;
        let ranges = [
            (
                "sticky.k_min..=k_max",
                self.sticky.k_min,
                self.sticky.k_max,
                0,
            ),
            (
                "alignment.min_steps..=max_steps",
                self.alignment.min_steps,
                self.alignment.max_steps,
                0,
            ),
            (
                "alignment.1..=max_iterations",
                1,
                self.alignment.max_iterations,
                1,
            ),
            (
                "pauses.gap_min..=gap_max",
                self.pauses.gap_min,
                self.pauses.gap_max,
                1,
            ),
            (
                "pauses.len_min..=len_max",
                self.pauses.len_min,
                self.pauses.len_max,
                1,
            ),
        ];
        NonMarkovianConfigError::check_ranges(&ranges)
    }
}

/// An invalid [`NonMarkovianConfig`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NonMarkovianConfigError {
    /// A σ or length that is negative or not finite.
    #[error("non-Markovian config: {field} = {value} must be finite and ≥ 0")]
    Length {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// A probability outside `[0, 1]` (or NaN).
    #[error("non-Markovian config: {field} = {value} must be a probability in [0, 1]")]
    Probability {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// A count range with `min > max` or `min` below the smallest allowed value.
    #[error("non-Markovian config: {field} = {min}..={max} needs {least} ≤ min ≤ max")]
    Range {
        /// The fields.
        field: &'static str,
        /// The lower end.
        min: u32,
        /// The upper end.
        max: u32,
        /// The smallest allowed lower end.
        least: u32,
    },
}

impl NonMarkovianConfigError {
    /// The first `(field, value)` that is negative or not finite, as [`Self::Length`].
    pub(crate) fn check_lengths(lengths: &[(&'static str, f64)]) -> Result<(), Self> {
        match lengths.iter().find(|(_, v)| !(v.is_finite() && *v >= 0.0)) {
            Some(&(field, value)) => Err(Self::Length { field, value }),
            None => Ok(()),
        }
    }

    /// The first `(field, value)` outside `[0, 1]` (or NaN), as [`Self::Probability`].
    pub(crate) fn check_probabilities(probabilities: &[(&'static str, f64)]) -> Result<(), Self> {
        match probabilities.iter().find(|(_, v)| !(0.0..=1.0).contains(v)) {
            Some(&(field, value)) => Err(Self::Probability { field, value }),
            None => Ok(()),
        }
    }

    /// The first `(field, min, max, least)` with `min > max` or `min < least`, as
    /// [`Self::Range`].
    pub(crate) fn check_ranges(ranges: &[(&'static str, u32, u32, u32)]) -> Result<(), Self> {
        match ranges
            .iter()
            .find(|(_, min, max, least)| min > max || min < least)
        {
            Some(&(field, min, max, least)) => Err(Self::Range {
                field,
                min,
                max,
                least,
            }),
            None => Ok(()),
        }
    }
}

/// A standard normal draw (Box–Muller), clipped to ±[`CLIP_SIGMAS`] and scaled by `sigma`.
fn clipped_normal(rng: &mut ChaCha8Rng, sigma: f64) -> f64 {
    sigma * crate::noise::standard_normal(rng).clamp(-CLIP_SIGMAS, CLIP_SIGMAS)
}

/// A uniform draw from `lo..=hi` (`lo ≤ hi`, checked by [`NonMarkovianConfig::validate`]).
fn uniform(rng: &mut ChaCha8Rng, lo: u32, hi: u32) -> u32 {
    rng.random_range(lo..=hi)
}

/// A running alignment maneuver around candidate `candidate`'s pre-contact point.
#[derive(Debug, Clone)]
struct Alignment {
    candidate: usize,
    iterations_left: u32,
    steps_left: u32,
    /// Offset of this iteration's target from the pre-contact point (T frame, m).
    offset: [f64; 2],
}

/// What the expert did at its last step (for inspection and tests).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Mode {
    /// Followed the (possibly offset) planner's fresh decision.
    Plan,
    /// Kept executing the committed decision (sticky transition).
    Sticky,
    /// Ran an alignment-maneuver step.
    Align,
    /// Held still (idle pause).
    Pause,
    /// Could not read the observation: the fallback action.
    Fallback,
}

/// The non-Markovian Push-T expert (see the module docs). Actions as
/// [`MarkovianPushExpert`]'s: variant M, a delta `[dx, dy]` (m, ≤ `min(max_travel,
/// max_delta)` per axis); variant D, an absolute target `[x, y]` (m) at most that far from
/// the measured pusher position.
#[derive(Debug, Clone)]
pub struct NonMarkovianPushExpert {
    base: MarkovianPushExpert,
    cfg: NonMarkovianConfig,
    /// The base planner with this episode's latent offsets.
    planner: MarkovianPushExpert,
    rng_sticky: ChaCha8Rng,
    rng_align: ChaCha8Rng,
    rng_pause: ChaCha8Rng,
    committed: Option<Decision>,
    sticky_left: Option<u32>,
    align: Option<Alignment>,
    /// The candidate last aligned for: not again until another candidate or phase is
    /// approached (so the re-approach after a maneuver does not start a new one).
    aligned_for: Option<usize>,
    until_pause: u32,
    pause_left: u32,
    mode: Mode,
}

impl NonMarkovianPushExpert {
    /// A non-Markovian expert for the Push-T variant `task` with the default planner tuning
    /// and the injections `cfg`, reset with seed 0. Errors when `cfg` is invalid
    /// ([`NonMarkovianConfig::validate`]).
    pub fn new(
        task: PushTConfig,
        cfg: NonMarkovianConfig,
    ) -> Result<Self, NonMarkovianConfigError> {
        Self::wrap(
            MarkovianPushExpert::with_config(task, PushPlannerConfig::default()),
            cfg,
        )
    }

    /// A non-Markovian expert around an explicit Markovian planner, reset with seed 0.
    /// Errors when `cfg` is invalid ([`NonMarkovianConfig::validate`]).
    pub fn wrap(
        base: MarkovianPushExpert,
        cfg: NonMarkovianConfig,
    ) -> Result<Self, NonMarkovianConfigError> {
        cfg.validate()?;
        let mut out = Self {
            planner: base.clone(),
            base,
            cfg,
            rng_sticky: latent_rng(0, STREAM_STICKY),
            rng_align: latent_rng(0, STREAM_ALIGN),
            rng_pause: latent_rng(0, STREAM_PAUSE),
            committed: None,
            sticky_left: None,
            align: None,
            aligned_for: None,
            until_pause: 0,
            pause_left: 0,
            mode: Mode::Plan,
        };
        out.reset(0);
        Ok(out)
    }

    /// The injections.
    pub fn config(&self) -> &NonMarkovianConfig {
        &self.cfg
    }

    /// The Markovian planner without this episode's offsets.
    pub fn base(&self) -> &MarkovianPushExpert {
        &self.base
    }

    /// What the last [`Expert::act`] did.
    pub fn last_mode(&self) -> Mode {
        self.mode
    }

    /// The committed decision (the planner's phase the expert is executing), if any yet.
    pub fn committed(&self) -> Option<Decision> {
        self.committed
    }

    /// The hold action: zero delta (M) or the measured pusher position (D).
    fn hold(&self, pusher: [f64; 2]) -> Vec<f64> {
        match self.base.task().variant {
            Variant::M => vec![0.0, 0.0],
            Variant::D => pusher.to_vec(),
        }
    }

    /// Draws the next alignment iteration's offset (T frame) around the pre-contact point
    /// `pre` with outward normal `out`, dropping the sideways part where it would bring the
    /// target too close to the T.
    fn draw_alignment_offset(&mut self, pre: [f64; 2], out: [f64; 2]) -> [f64; 2] {
        let a = &self.cfg.alignment;
        let back = a.back_off * self.rng_align.random_range(0.3..=1.0);
        let side = clipped_normal(&mut self.rng_align, a.lateral_sigma);
        let tangent = [-out[1], out[0]];
        let full = [
            out[0] * back + tangent[0] * side,
            out[1] * back + tangent[1] * side,
        ];
        let clear = PUSHER_RADIUS + self.base.config().clearance;
        if tee_distance_local([pre[0] + full[0], pre[1] + full[1]]) >= clear {
            full
        } else {
            [out[0] * back, out[1] * back]
        }
    }

    /// Starts a maneuver around candidate `candidate`'s pre-contact point.
    fn start_alignment(&mut self, candidate: usize) {
        let Some((pre, out)) = self.planner.pre_contact(candidate) else {
            return;
        };
        let iterations = uniform(&mut self.rng_align, 1, self.cfg.alignment.max_iterations);
        let steps = uniform(
            &mut self.rng_align,
            self.cfg.alignment.min_steps,
            self.cfg.alignment.max_steps,
        );
        let offset = self.draw_alignment_offset(pre, out);
        self.align = Some(Alignment {
            candidate,
            iterations_left: iterations,
            steps_left: steps,
            offset,
        });
        self.aligned_for = Some(candidate);
    }

    /// One step of the running maneuver: the pusher target (world), or `None` when the
    /// maneuver is over.
    fn alignment_step(&mut self, pusher: [f64; 2], tee: Pose2) -> Option<[f64; 2]> {
        loop {
            let al = self.align.as_mut()?;
            if al.steps_left > 0 {
                break;
            }
            al.iterations_left = al.iterations_left.saturating_sub(1);
            if al.iterations_left == 0 {
                self.align = None;
                return None;
            }
            let candidate = al.candidate;
            let steps = uniform(
                &mut self.rng_align,
                self.cfg.alignment.min_steps,
                self.cfg.alignment.max_steps,
            );
            let (pre, out) = self.planner.pre_contact(candidate)?;
            let offset = self.draw_alignment_offset(pre, out);
            if let Some(al) = self.align.as_mut() {
                al.steps_left = steps;
                al.offset = offset;
            }
        }
        let (candidate, offset) = {
            let al = self.align.as_mut()?;
            al.steps_left -= 1;
            (al.candidate, al.offset)
        };
        let (pre, _) = self.planner.pre_contact(candidate)?;
        let sigma = self.cfg.alignment.jitter_sigma;
        let jitter = [
            clipped_normal(&mut self.rng_align, sigma),
            clipped_normal(&mut self.rng_align, sigma),
        ];
        let aim = [pre[0] + offset[0], pre[1] + offset[1]];
        let jittered = [aim[0] + jitter[0], aim[1] + jitter[1]];
        let clear = PUSHER_RADIUS + self.base.config().clearance;
        let goal = if tee_distance_local(jittered) >= clear {
            jittered
        } else {
            aim
        };
        Some(self.planner.travel(tee.to_local(pusher), goal, tee))
    }

    /// Whether the committed decision `from` → `to` is the start of a push after approaching
    /// `to`'s pre-contact point, and for which candidate.
    fn push_start(
        &self,
        from: &Decision,
        to: &Decision,
        pusher: [f64; 2],
        tee: Pose2,
    ) -> Option<usize> {
        let (Decision::Approach { candidate }, Decision::Push { edge, .. }) = (from, to) else {
            return None;
        };
        if self.planner.candidate_edge(*candidate)? != *edge || self.aligned_for == Some(*candidate)
        {
            return None;
        }
        let (pre, _) = self.planner.pre_contact(*candidate)?;
        let p = tee.to_local(pusher);
        ((p[0] - pre[0]).hypot(p[1] - pre[1]) < 0.02).then_some(*candidate)
    }

    /// The pusher target for this step (world), updating the committed decision, the sticky
    /// counter and the maneuver.
    fn decide(&mut self, pusher: [f64; 2], tee: Pose2) -> [f64; 2] {
        if self.align.is_some() {
            if let Some(target) = self.alignment_step(pusher, tee) {
                self.mode = Mode::Align;
                return target;
            }
        }
        let plan = self.planner.plan(pusher, tee);
        self.mode = Mode::Plan;
        let Some(committed) = self.committed else {
            self.committed = Some(plan.decision);
            return plan.target;
        };
        if committed.same_phase(&plan.decision) {
            self.sticky_left = None;
            self.committed = Some(plan.decision);
            return plan.target;
        }
        if self.cfg.sticky.enabled {
            let (lo, hi) = (self.cfg.sticky.k_min, self.cfg.sticky.k_max);
            let rng = &mut self.rng_sticky;
            let p = self.cfg.sticky.probability;
            let left = self.sticky_left.get_or_insert_with(|| {
                // Both draws always happen, so the stream does not depend on the coin.
                let k = uniform(rng, lo, hi);
                if rng.random_bool(p) {
                    k
                } else {
                    0
                }
            });
            if *left > 0 {
                *left -= 1;
                self.mode = Mode::Sticky;
                return self.planner.target_for(&committed, pusher, tee, 0.0);
            }
            self.sticky_left = None;
        }
        // The phase changes now.
        match plan.decision {
            Decision::Approach { candidate } if self.aligned_for != Some(candidate) => {
                self.aligned_for = None;
            }
            Decision::Return | Decision::Hold => self.aligned_for = None,
            _ => {}
        }
        let start = if self.cfg.alignment.enabled {
            self.push_start(&committed, &plan.decision, pusher, tee)
                .filter(|_| self.rng_align.random_bool(self.cfg.alignment.probability))
        } else {
            None
        };
        self.committed = Some(plan.decision);
        if let Some(candidate) = start {
            self.start_alignment(candidate);
            if let Some(target) = self.alignment_step(pusher, tee) {
                self.mode = Mode::Align;
                return target;
            }
        }
        plan.target
    }
}

impl Expert for NonMarkovianPushExpert {
    fn act(&mut self, obs_history: &[Observation]) -> Vec<f64> {
        let Some((pusher, tee)) = obs_history.last().and_then(MarkovianPushExpert::read) else {
            self.mode = Mode::Fallback;
            return self.base.fallback_action();
        };
        if self.cfg.pauses.enabled {
            let p = &self.cfg.pauses;
            if self.pause_left == 0 && self.until_pause == 0 {
                self.pause_left = uniform(&mut self.rng_pause, p.len_min, p.len_max);
            }
            if self.pause_left > 0 {
                self.pause_left -= 1;
                if self.pause_left == 0 {
                    self.until_pause = uniform(&mut self.rng_pause, p.gap_min, p.gap_max);
                }
                self.mode = Mode::Pause;
                return self.hold(pusher);
            }
            self.until_pause -= 1;
        }
        let target = self.decide(pusher, tee);
        self.planner.action_toward(pusher, target)
    }

    /// The committed decision ([`Decision::label`]; `"start"` before the first), with what
    /// the last step did when it was not the plan's (`"push edge 2 (sticky)"`).
    fn state_label(&self, obs_history: &[Observation]) -> Option<String> {
        obs_history.last().and_then(MarkovianPushExpert::read)?;
        if self.mode == Mode::Fallback {
            return None;
        }
        let state = self
            .committed
            .map_or_else(|| "start".to_string(), |d| d.label());
        Some(crate::expert::with_mode(
            state,
            &self.mode,
            self.mode == Mode::Plan,
        ))
    }

    /// Forgets the episode and draws its latent variables from `seed`: the latent-plan
    /// offsets, and fresh streams for the sticky delays, maneuvers and pause schedule.
    fn reset(&mut self, seed: u64) {
        let lp = &self.cfg.latent_plan;
        self.planner = if lp.enabled {
            let mut rng = latent_rng(seed, STREAM_PLAN);
            let contact: Vec<f64> = (0..self.base.n_candidates())
                .map(|_| clipped_normal(&mut rng, lp.contact_sigma))
                .collect();
            let waypoint: Vec<f64> = (0..self.base.n_waypoints())
                .map(|_| clipped_normal(&mut rng, lp.waypoint_sigma))
                .collect();
            let ret = match self.base.task().variant {
                Variant::D => [
                    clipped_normal(&mut rng, lp.return_sigma),
                    clipped_normal(&mut rng, lp.return_sigma),
                ],
                Variant::M => [0.0, 0.0],
            };
            self.base.with_offsets(&contact, &waypoint, ret)
        } else {
            self.base.clone()
        };
        self.rng_sticky = latent_rng(seed, STREAM_STICKY);
        self.rng_align = latent_rng(seed, STREAM_ALIGN);
        self.rng_pause = latent_rng(seed, STREAM_PAUSE);
        self.committed = None;
        self.sticky_left = None;
        self.align = None;
        self.aligned_for = None;
        self.pause_left = 0;
        self.until_pause = if self.cfg.pauses.enabled {
            uniform(
                &mut self.rng_pause,
                self.cfg.pauses.gap_min,
                self.cfg.pauses.gap_max,
            )
        } else {
            0
        };
        self.mode = Mode::Plan;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_config_is_valid_and_all_on() {
        let c = NonMarkovianConfig::default();
        c.validate().unwrap();
        assert!(c.latent_plan.enabled && c.sticky.enabled);
        assert!(c.alignment.enabled && c.pauses.enabled);
        assert!(!NonMarkovianConfig::none().sticky.enabled);
    }

    #[test]
    fn invalid_configs_are_rejected_with_the_field() {
        let mut c = NonMarkovianConfig::default();
        c.sticky.k_min = 17;
        let e = c.validate().unwrap_err();
        assert!(e.to_string().contains("sticky"), "{e}");
        let mut c = NonMarkovianConfig::default();
        c.latent_plan.contact_sigma = f64::NAN;
        assert!(matches!(
            c.validate(),
            Err(NonMarkovianConfigError::Length {
                field: "latent_plan.contact_sigma",
                ..
            })
        ));
        let mut c = NonMarkovianConfig::default();
        c.pauses.len_min = 0;
        assert!(NonMarkovianPushExpert::new(PushTConfig::m(), c).is_err());
    }

    #[test]
    fn config_round_trips_through_serde_with_defaults() {
        let c: NonMarkovianConfig = serde_json::from_str(r#"{"sticky": {"k_max": 9}}"#).unwrap();
        assert_eq!(c.sticky.k_max, 9);
        assert_eq!(c.sticky.k_min, StickyConfig::default().k_min);
        assert_eq!(c.pauses, PauseConfig::default());
    }

    #[test]
    fn clipped_normal_stays_within_two_sigma() {
        let mut rng = latent_rng(1, 9);
        let xs: Vec<f64> = (0..2000).map(|_| clipped_normal(&mut rng, 0.5)).collect();
        assert!(xs.iter().all(|x| x.abs() <= 1.0));
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| x * x).sum::<f64>() / xs.len() as f64;
        assert!(mean.abs() < 0.05, "mean {mean}");
        assert!((0.18..0.26).contains(&var), "variance {var}");
    }
}
