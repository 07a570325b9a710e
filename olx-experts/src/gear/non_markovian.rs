//! The non-Markovian GearInsertion expert: the Markovian state machine made sequential, plus
//! injected hidden state.
//!
//! [`NonMarkovianGearExpert`] drives the targets and action clamps of [`MarkovianGearExpert`]
//! from a **stored phase** instead of one recomputed from the newest observation, and adds
//! four injections, each on its own switch in [`NonMarkovianGearConfig`] (all on by default),
//! parameterized after FurnitureSim's `--non-markovian` expert (the paper's Appendix; see
//! `shared/research/experts_tasks.md` §1.6):
//!
//! 0. **Sequential FSM** (always on; it is what the other injections hang on). The stored
//!    phase only advances along the pick-and-insert order, each phase testing only its own
//!    completion condition: `MoveToGearXy` → `MoveToGearZ` when the tool is within
//!    `gear_xy_tol` (xy) of its (possibly offset) approach waypoint; → `GraspGear` when the
//!    Markovian FSM would grasp; → `RaiseGear` once holding; → `MoveToPegXy` when the tool is
//!    within `z_tol` of its (possibly offset) travel height; → `Insert` when the bore is within
//!    `align_tol` of the shaft (after the hover waypoint, below); → `Release` within `z_tol`
//!    of `insert_z`; → `RetreatUp` once the fingers are open. The only backward moves are
//!    recoveries: the gear lost from the hand (or the fingers closed on nothing) restarts at
//!    `MoveToGearXy`, and an insertion whose bore drifts more than `align_keep` + 2 mm from the
//!    shaft goes back to `RaiseGear`. *Why non-Markovian:* the Markovian FSM's hysteresis is a function of
//!    the observation; here e.g. a tool at the grasp height with the fingers closing is in
//!    `GraspGear` only if it got there through `MoveToGearZ`.
//! 1. **Latent plan** ([`GearLatentPlanConfig`]). At [`Expert::reset`] the expert draws, once
//!    per episode, a position offset (N(0, σ) per axis) and a rotation offset (world rotation
//!    vector, N(0, σ_r) per axis), clipped to ±2σ, for each *waypoint* phase: the approach
//!    above the gear (`MoveToGearXy`, coarse: 7 mm, 3°), the lift (`RaiseGear`, fine: 5 mm,
//!    2°), a hover waypoint over the shaft (`MoveToPegXy`, fine) and the retreat (`RetreatUp`,
//!    coarse). The lift and the retreat aim at the tool's own xy and yaw, so they keep only
//!    the height and the tilt (x, y rotation) of their offsets. The precision phases — the descent to the grasp, the grasp, the final
//!    alignment over the shaft, the insertion and the release — get no offset (as FurnitureSim
//!    zeroes `reach_leg_floor_z`, `pick_leg` and `insert`), so insertion still succeeds: in
//!    `MoveToPegXy` the expert first flies the bore to the offset hover point (within
//!    `align_keep` of it, and `z_tol` of its height) and only then to the exact alignment.
//!    Completion tests use the offset waypoints (FurnitureSim's `_lo()`). A waypoint phase
//!    that has not reached its offset waypoint within 150 steps drops the offset (near the edge
//!    of the arm's reach an offset waypoint can be unreachable; FurnitureSim likewise skips
//!    its offsets after a stuck event). *Why:* the offsets
//!    are drawn from the seed, not observed.
//! 2. **Sticky transitions** ([`GearStickyConfig`]). When a forward transition's condition
//!    first holds, a latent coin (probability [`StickyConfig::probability`](crate::pusht::non_markovian::StickyConfig::probability)) decides
//!    whether it is sticky; if so the expert draws `k ~ U{k_min..=k_max}` (2..16, the paper's
//!    "up to 16") and keeps acting in the old phase for `k` more steps, then advances. If the
//!    condition lapses during the wait, the wait is dropped and a new coin and `k` are drawn
//!    when it next holds. Recoveries are never sticky. *Why:* the
//!    steps waited are hidden.
//! 3. **Latent-count alignment maneuvers** ([`GearAlignmentConfig`]). *Before the pick* (on
//!    `MoveToGearXy` → `MoveToGearZ`) and *before the insertion* (on `MoveToPegXy` →
//!    `Insert`), a latent coin (default probability 1, as FurnitureSim runs them in every
//!    non-Markovian episode) starts `n ~ U{1..=3}` iterations of `U{min_steps..=10}` noised
//!    steps. Pick: the tool hovers over the hub, at `U(pick_height)` above the grasp height
//!    and an xy offset N(0, 6 mm) (clipped ±2σ) from the bore, redrawn per iteration, with
//!    per-step jitter N(0, 1.5 mm); then the clean descent. Insert: the carried gear is held
//!    at the travel height with the bore at an xy offset N(0, 6 mm) (clipped ±2σ) from the
//!    shaft, redrawn per iteration, with per-step jitter; then the clean alignment (the stored
//!    phase stays `MoveToPegXy`) and the insertion. One maneuver per approach (a recovery
//!    re-arms both). Maneuver steps use the vertical moves' clamps (xy gain, no minimum
//!    step). *Why:* the coin, the iteration count and the steps left are hidden.
//! 4. **Idle pauses** ([`GearPauseConfig`]), as the Push-T expert's: after
//!    `U{gap_min..=gap_max}` acting steps the expert holds (zero pose delta, the stored phase's
//!    gripper command) for `U{len_min..=len_max}` steps. FurnitureSim's final design switched
//!    its pauses off; they are here for symmetry with the Push-T expert and can be switched
//!    off on their own. The schedule stands still during `Insert` (a hold lets the carried
//!    gear's bore drift off the shaft).
//!
//! Each injection draws from its own ChaCha stream of the episode seed
//! ([`crate::expert::latent_rng`]), so the expert is deterministic given (seed, observation
//! sequence) and switching one injection off does not change the others' draws. The base's
//! per-step noise ([`GearExpertConfig::noise`](super::GearExpertConfig::noise)) is not used:
//! the actions are the clean actions toward the (offset, maneuvered) targets. Call
//! [`Expert::act`] exactly once per control step.
//!
//! The defaults keep it a good demonstrator: over seeds 0–199 it solves 198 (as the Markovian
//! expert, which fails the same two seeds, out of the arm's reach), in 303.5 steps on average
//! against the Markovian 229.1 (time limit 400; `examples/gear_expert.rs --non-markovian`).
//!
//! ```
//! use olx_core::env::Env;
//! use olx_experts::gear::{NonMarkovianGearConfig, NonMarkovianGearExpert};
//! use olx_experts::Expert;
//! use olx_tasks::gear::GearInsertion;
//!
//! let mut env = GearInsertion::new()?;
//! let mut expert = NonMarkovianGearExpert::new(NonMarkovianGearConfig::default())?;
//! expert.reset(7); // draws this episode's latent plan, delays and schedules
//! let obs = vec![env.reset(7)?];
//! let action = expert.act(&obs);
//! assert!(env.spec().action.contains(&action));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use super::{standard_normal, GearPhase, GearTarget, GearView, MarkovianGearExpert};
use crate::expert::{latent_rng, Expert};
use crate::pusht::non_markovian::NonMarkovianConfigError;
use olx_core::env::Observation;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Stream tags of the four injections (distinct from the env's stream 0, the Markovian
/// expert's noise stream and the Push-T expert's streams).
const STREAM_PLAN: u64 = 0x676e_0001;
const STREAM_STICKY: u64 = 0x676e_0002;
const STREAM_ALIGN: u64 = 0x676e_0003;
const STREAM_PAUSE: u64 = 0x676e_0004;

/// How much farther than the Markovian `align_keep` band the bore may drift from the shaft
/// during the sequential `Insert` before it goes back to `RaiseGear` (m). The Markovian
/// expert's bore already drifts up to ~4 mm while descending; the xy correction of the
/// descent brings it back, so the sequential FSM gives it 2 mm more.
const INSERT_SLACK: f64 = 0.002;

/// Steps after which a waypoint phase that has not reached its offset waypoint drops the
/// offset and aims at the clean waypoint (as FurnitureSim's expert skips its offsets after a
/// stuck event): near the edge of the arm's reach an offset waypoint may be unreachable.
const WAYPOINT_TIMEOUT: u32 = 150;

/// Offsets and maneuver draws are clipped to this many standard deviations.
const CLIP_SIGMAS: f64 = 2.0;

/// The latent plan: per-episode waypoint offsets (m, rad).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GearLatentPlanConfig {
    /// Whether the injection is on.
    pub enabled: bool,
    /// Position σ per axis of the coarse waypoints (approach, retreat; FurnitureSim 7 mm).
    pub coarse_pos: f64,
    /// Position σ per axis of the fine waypoints (lift, hover over the shaft; 5 mm).
    pub fine_pos: f64,
    /// Rotation σ per axis of the coarse waypoints (rad; 3°).
    pub coarse_rot: f64,
    /// Rotation σ per axis of the fine waypoints (rad; 2°).
    pub fine_rot: f64,
}

impl Default for GearLatentPlanConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            coarse_pos: 0.007,
            fine_pos: 0.005,
            coarse_rot: 3f64.to_radians(),
            fine_rot: 2f64.to_radians(),
        }
    }
}

/// Sticky transitions: a forward phase change waits `U{k_min..=k_max}` steps; the same
/// switch, range and coin as the Push-T expert's (defaults: on, 2–16 steps, probability 0.5).
pub type GearStickyConfig = crate::pusht::non_markovian::StickyConfig;

/// Latent-count alignment maneuvers before the pick and before the insertion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GearAlignmentConfig {
    /// Whether the injection is on.
    pub enabled: bool,
    /// Most iterations per maneuver (drawn from `1..=max_iterations`; the paper: 3).
    pub max_iterations: u32,
    /// Fewest steps per iteration.
    pub min_steps: u32,
    /// Most steps per iteration (the paper: 10).
    pub max_steps: u32,
    /// σ of the per-iteration xy offset from the bore while hovering before the pick (m).
    pub pick_sigma: f64,
    /// Range of the hover height above the grasp height before the pick (m; uniform).
    pub pick_height: [f64; 2],
    /// σ of the per-iteration xy offset of the bore from the shaft before the insertion (m).
    pub insert_sigma: f64,
    /// σ per axis of the per-step jitter of the maneuver's target (m).
    pub jitter_sigma: f64,
    /// Probability that a given pick or insertion gets a maneuver.
    pub probability: f64,
}

impl Default for GearAlignmentConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            max_iterations: 3,
            min_steps: 4,
            max_steps: 10,
            pick_sigma: 0.006,
            pick_height: [0.02, 0.04],
            insert_sigma: 0.006,
            jitter_sigma: 0.0015,
            probability: 1.0,
        }
    }
}

/// Idle pauses on a hidden schedule (counts in control steps).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GearPauseConfig {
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

impl Default for GearPauseConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            gap_min: 30,
            gap_max: 90,
            len_min: 2,
            len_max: 8,
        }
    }
}

/// The non-Markovian injections of the GearInsertion expert (see the module docs).
/// `Default`: all on.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NonMarkovianGearConfig {
    /// Per-episode waypoint offsets.
    pub latent_plan: GearLatentPlanConfig,
    /// Delayed phase changes.
    pub sticky: GearStickyConfig,
    /// Noised hovers before the pick and the insertion.
    pub alignment: GearAlignmentConfig,
    /// Idle pauses.
    pub pauses: GearPauseConfig,
}

impl NonMarkovianGearConfig {
    /// Every injection off: the expert is then only the sequential FSM.
    pub fn none() -> Self {
        let mut c = Self::default();
        c.latent_plan.enabled = false;
        c.sticky.enabled = false;
        c.alignment.enabled = false;
        c.pauses.enabled = false;
        c
    }

    /// Checks the parameters (also of switched-off injections): every σ and length finite
    /// and ≥ 0, probabilities in [0, 1], every count range `min ≤ max`, at least one
    /// alignment iteration and step, pause gaps and lengths at least 1 step, and
    /// `pick_height` ordered. Errors with [`NonMarkovianConfigError`] naming the field.
    pub fn validate(&self) -> Result<(), NonMarkovianConfigError> {
        let (lp, al) = (&self.latent_plan, &self.alignment);
        let lengths = [
            ("latent_plan.coarse_pos", lp.coarse_pos),
            ("latent_plan.fine_pos", lp.fine_pos),
            ("latent_plan.coarse_rot", lp.coarse_rot),
            ("latent_plan.fine_rot", lp.fine_rot),
            ("alignment.pick_sigma", al.pick_sigma),
            ("alignment.pick_height[0]", al.pick_height[0]),
            (
                "alignment.pick_height[1] - pick_height[0]",
                al.pick_height[1] - al.pick_height[0],
            ),
            ("alignment.insert_sigma", al.insert_sigma),
            ("alignment.jitter_sigma", al.jitter_sigma),
        ];
        NonMarkovianConfigError::check_lengths(&lengths)?;
        let probabilities = [
            ("sticky.probability", self.sticky.probability),
            ("alignment.probability", al.probability),
        ];
        NonMarkovianConfigError::check_probabilities(&probabilities)?;
        let p = &self.pauses;
        let ranges = [
            (
                "sticky.k_min..=k_max",
                self.sticky.k_min,
                self.sticky.k_max,
                0,
            ),
            (
                "alignment.min_steps..=max_steps",
                al.min_steps,
                al.max_steps,
                1,
            ),
            ("alignment.1..=max_iterations", 1, al.max_iterations, 1),
            ("pauses.gap_min..=gap_max", p.gap_min, p.gap_max, 1),
            ("pauses.len_min..=len_max", p.len_min, p.len_max, 1),
        ];
        NonMarkovianConfigError::check_ranges(&ranges)
    }
}

/// What the expert did at its last step (for inspection and tests).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum GearMode {
    /// Acted in the stored phase.
    Fsm,
    /// Stayed in the stored phase although its transition condition held (sticky).
    Sticky,
    /// Ran an alignment-maneuver step.
    Align,
    /// Held still (idle pause).
    Pause,
    /// Could not read the observation: the fallback action.
    Fallback,
}

/// Which maneuver is running.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ManeuverKind {
    Pick,
    Insert,
}

/// A running alignment maneuver.
#[derive(Debug, Clone)]
struct Maneuver {
    kind: ManeuverKind,
    iterations_left: u32,
    steps_left: u32,
    /// This iteration's offset (m, world): xy from the bore (pick) or of the bore from the
    /// shaft (insert); z the hover height above the grasp height (pick only).
    offset: [f64; 3],
}

/// One waypoint's latent offset.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Offset {
    pos: [f64; 3],
    rot: [f64; 3],
}

/// Position in the pick-and-insert order.
fn rank(p: GearPhase) -> u8 {
    match p {
        GearPhase::MoveToGearXy => 0,
        GearPhase::MoveToGearZ => 1,
        GearPhase::GraspGear => 2,
        GearPhase::RaiseGear => 3,
        GearPhase::MoveToPegXy => 4,
        GearPhase::Insert => 5,
        GearPhase::Release => 6,
        GearPhase::RetreatUp => 7,
    }
}

/// What the stored phase's tests say this step.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Next {
    Stay,
    /// Hover waypoint over the shaft reached (within `MoveToPegXy`).
    Hovered,
    Advance(GearPhase),
    Recover(GearPhase),
}

/// A N(0, σ) draw clipped to ±[`CLIP_SIGMAS`]σ.
fn clipped_normal(rng: &mut ChaCha8Rng, sigma: f64) -> f64 {
    sigma * standard_normal(rng).clamp(-CLIP_SIGMAS, CLIP_SIGMAS)
}

/// The non-Markovian GearInsertion expert (see the module docs). Actions are the env's 7-D
/// actions, computed as [`MarkovianGearExpert::action_toward`] does (so within `[-1, 1]^7`).
#[derive(Debug, Clone)]
pub struct NonMarkovianGearExpert {
    base: MarkovianGearExpert,
    cfg: NonMarkovianGearConfig,
    /// Latent offsets of `MoveToGearXy`, `RaiseGear`, `MoveToPegXy` (hover) and `RetreatUp`.
    offsets: [Offset; 4],
    rng_sticky: ChaCha8Rng,
    rng_align: ChaCha8Rng,
    rng_pause: ChaCha8Rng,
    phase: GearPhase,
    /// `MoveToPegXy`: the hover waypoint has been reached (or skipped).
    hovered: bool,
    /// Steps since the stored phase was entered (or the hover waypoint reached).
    phase_steps: u32,
    /// Steps left of a sticky wait (drawn when a transition's condition first held).
    sticky_left: Option<u32>,
    maneuver: Option<Maneuver>,
    picked_aligned: bool,
    insert_aligned: bool,
    until_pause: u32,
    pause_left: u32,
    mode: GearMode,
}

impl NonMarkovianGearExpert {
    /// The non-Markovian expert around the default Markovian expert, with the injections
    /// `cfg`, reset with seed 0. Errors when `cfg` is invalid
    /// ([`NonMarkovianGearConfig::validate`]).
    pub fn new(cfg: NonMarkovianGearConfig) -> Result<Self, NonMarkovianConfigError> {
        Self::wrap(MarkovianGearExpert::new(), cfg)
    }

    /// A non-Markovian expert around an explicit Markovian one (its thresholds, heights and
    /// clamps; its per-step noise is not used), reset with seed 0. Errors when `cfg` is
    /// invalid ([`NonMarkovianGearConfig::validate`]).
    pub fn wrap(
        base: MarkovianGearExpert,
        cfg: NonMarkovianGearConfig,
    ) -> Result<Self, NonMarkovianConfigError> {
        cfg.validate()?;
        let mut out = Self {
            base,
            cfg,
            offsets: [Offset::default(); 4],
            rng_sticky: latent_rng(0, STREAM_STICKY),
            rng_align: latent_rng(0, STREAM_ALIGN),
            rng_pause: latent_rng(0, STREAM_PAUSE),
            phase: GearPhase::MoveToGearXy,
            hovered: false,
            phase_steps: 0,
            sticky_left: None,
            maneuver: None,
            picked_aligned: false,
            insert_aligned: false,
            until_pause: 0,
            pause_left: 0,
            mode: GearMode::Fsm,
        };
        out.reset(0);
        Ok(out)
    }

    /// The injections.
    pub fn config(&self) -> &NonMarkovianGearConfig {
        &self.cfg
    }

    /// The Markovian expert whose targets and clamps it uses.
    pub fn base(&self) -> &MarkovianGearExpert {
        &self.base
    }

    /// The stored phase (after the last [`Expert::act`]).
    pub fn phase(&self) -> GearPhase {
        self.phase
    }

    /// What the last [`Expert::act`] did.
    pub fn last_mode(&self) -> GearMode {
        self.mode
    }

    /// The latent offset of `phase`'s waypoint (zero for the precision phases, for
    /// `MoveToPegXy` once its hover waypoint is reached, and with the latent plan off).
    fn offset(&self, phase: GearPhase) -> Offset {
        if self.phase_steps > WAYPOINT_TIMEOUT {
            return Offset::default();
        }
        match phase {
            GearPhase::MoveToGearXy => self.offsets[0],
            GearPhase::RaiseGear => self.offsets[1],
            GearPhase::MoveToPegXy if !self.hovered => self.offsets[2],
            GearPhase::RetreatUp => self.offsets[3],
            _ => Offset::default(),
        }
    }

    /// The stored phase's target with its latent offset.
    fn target(&self, v: &GearView) -> GearTarget {
        let mut t = self.base.target_for(self.phase, v);
        let o = self.offset(self.phase);
        if o != Offset::default() {
            if let Ok(p) = t.pose.offset(o.pos, o.rot) {
                t.pose = p;
            }
        }
        t
    }

    /// The stored phase's completion and recovery tests.
    fn next(&self, v: &GearView) -> Next {
        let c = self.base.config();
        let markov = self.base.phase(v);
        let holding = v.width < c.grasp_width && v.width > c.empty_width;
        let z = v.tool.pos[2];
        let pick = rank(markov) <= rank(GearPhase::GraspGear);
        use GearPhase::*;
        match self.phase {
            RaiseGear | MoveToPegXy | Insert if !holding => {
                return Next::Recover(if pick { MoveToGearXy } else { markov })
            }
            GraspGear if v.width <= c.empty_width => return Next::Recover(MoveToGearXy),
            Insert if v.misalignment() > c.align_keep + INSERT_SLACK => {
                return Next::Recover(RaiseGear)
            }
            Release | RetreatUp if pick && !holding => return Next::Recover(MoveToGearXy),
            _ => {}
        }
        let target = self.target(v).pose.pos;
        let xy_to = |p: [f64; 3], q: [f64; 3]| (p[0] - q[0]).hypot(p[1] - q[1]);
        let done = match self.phase {
            MoveToGearXy => xy_to(v.tool.pos, target) <= c.gear_xy_tol,
            MoveToGearZ => markov == GraspGear,
            GraspGear => holding,
            RaiseGear => z >= target[2] - c.z_tol,
            MoveToPegXy if !self.hovered => {
                let o = self.offsets[2].pos;
                let aim = [v.shaft[0] + o[0], v.shaft[1] + o[1], 0.0];
                if xy_to(v.bore, aim) <= c.align_keep && (z - target[2]).abs() <= c.z_tol {
                    return Next::Hovered;
                }
                false
            }
            MoveToPegXy => v.misalignment() <= c.align_tol,
            Insert => z <= c.insert_z + c.z_tol,
            Release => !holding,
            RetreatUp => false,
        };
        if !done {
            return Next::Stay;
        }
        let to = match self.phase {
            MoveToGearXy => MoveToGearZ,
            MoveToGearZ => GraspGear,
            GraspGear => RaiseGear,
            RaiseGear => MoveToPegXy,
            MoveToPegXy => Insert,
            Insert => Release,
            _ => RetreatUp,
        };
        Next::Advance(to)
    }

    /// Enters `phase`, resetting the per-phase memory it implies.
    fn enter(&mut self, phase: GearPhase) {
        match phase {
            GearPhase::MoveToGearXy => {
                self.picked_aligned = false;
                self.insert_aligned = false;
                self.hovered = false;
            }
            GearPhase::RaiseGear => self.hovered = false,
            _ => {}
        }
        self.phase = phase;
        self.phase_steps = 0;
        self.sticky_left = None;
    }

    /// Draws one maneuver iteration's offset.
    fn draw_maneuver_offset(&mut self, kind: ManeuverKind) -> [f64; 3] {
        let a = &self.cfg.alignment;
        let sigma = match kind {
            ManeuverKind::Pick => a.pick_sigma,
            ManeuverKind::Insert => a.insert_sigma,
        };
        let (lo, hi) = (a.pick_height[0], a.pick_height[1]);
        let x = clipped_normal(&mut self.rng_align, sigma);
        let y = clipped_normal(&mut self.rng_align, sigma);
        let h = lo + (hi - lo) * self.rng_align.random::<f64>();
        match kind {
            ManeuverKind::Pick => [x, y, h],
            ManeuverKind::Insert => [x, y, 0.0],
        }
    }

    /// Starts a maneuver of `kind` if the latent coin says so.
    fn maybe_start_maneuver(&mut self, kind: ManeuverKind) {
        let a = self.cfg.alignment.clone();
        if !a.enabled || !self.rng_align.random_bool(a.probability) {
            return;
        }
        let iterations = self.rng_align.random_range(1..=a.max_iterations);
        let steps = self.rng_align.random_range(a.min_steps..=a.max_steps);
        let offset = self.draw_maneuver_offset(kind);
        self.maneuver = Some(Maneuver {
            kind,
            iterations_left: iterations,
            steps_left: steps,
            offset,
        });
    }

    /// One maneuver step's target, or `None` when the maneuver is over.
    fn maneuver_target(&mut self, v: &GearView) -> Option<GearTarget> {
        let (min_steps, max_steps) = (self.cfg.alignment.min_steps, self.cfg.alignment.max_steps);
        loop {
            let m = self.maneuver.as_mut()?;
            if m.steps_left > 0 {
                break;
            }
            m.iterations_left = m.iterations_left.saturating_sub(1);
            if m.iterations_left == 0 {
                self.maneuver = None;
                return None;
            }
            let kind = m.kind;
            let steps = self.rng_align.random_range(min_steps..=max_steps);
            let offset = self.draw_maneuver_offset(kind);
            if let Some(m) = self.maneuver.as_mut() {
                m.steps_left = steps;
                m.offset = offset;
            }
        }
        let (kind, o) = {
            let m = self.maneuver.as_mut()?;
            m.steps_left -= 1;
            (m.kind, m.offset)
        };
        let s = self.cfg.alignment.jitter_sigma;
        let j = [
            clipped_normal(&mut self.rng_align, s),
            clipped_normal(&mut self.rng_align, s),
            clipped_normal(&mut self.rng_align, s),
        ];
        let c = self.base.config();
        Some(match kind {
            ManeuverKind::Pick => {
                let mut t = self.base.target_for(GearPhase::MoveToGearZ, v);
                let grasp_z = v.gear.0[2] + c.grasp_above_root;
                t.pose.pos = [
                    v.bore[0] + o[0] + j[0],
                    v.bore[1] + o[1] + j[1],
                    grasp_z + o[2] + j[2],
                ];
                t
            }
            ManeuverKind::Insert => {
                let mut t = self.base.target_for(GearPhase::MoveToPegXy, v);
                t.pose.pos[0] += o[0] + j[0];
                t.pose.pos[1] += o[1] + j[1];
                t.pose.pos[2] += j[2];
                // The vertical moves' clamps (xy gain, no minimum step).
                t.phase = GearPhase::Insert;
                t
            }
        })
    }

    /// Runs the stored FSM one step (transitions, sticky waits, maneuver starts) and returns
    /// this step's target.
    fn decide(&mut self, v: &GearView) -> GearTarget {
        if self.maneuver.is_some() {
            if let Some(t) = self.maneuver_target(v) {
                self.mode = GearMode::Align;
                return t;
            }
        }
        self.mode = GearMode::Fsm;
        self.phase_steps = self.phase_steps.saturating_add(1);
        match self.next(v) {
            Next::Stay => self.sticky_left = None,
            Next::Hovered => {
                self.hovered = true;
                self.phase_steps = 0;
            }
            Next::Recover(p) => {
                self.maneuver = None;
                self.enter(p);
            }
            Next::Advance(to) => {
                if self.cfg.sticky.enabled {
                    let (lo, hi, p) = (
                        self.cfg.sticky.k_min,
                        self.cfg.sticky.k_max,
                        self.cfg.sticky.probability,
                    );
                    let rng = &mut self.rng_sticky;
                    let left = self.sticky_left.get_or_insert_with(|| {
                        // Both draws always happen, so the stream does not depend on the coin.
                        let k = rng.random_range(lo..=hi);
                        if rng.random_bool(p) {
                            k
                        } else {
                            0
                        }
                    });
                    if *left > 0 {
                        *left -= 1;
                        self.mode = GearMode::Sticky;
                        return self.target(v);
                    }
                }
                let from = self.phase;
                self.enter(to);
                match (from, to) {
                    (GearPhase::MoveToGearXy, GearPhase::MoveToGearZ) if !self.picked_aligned => {
                        self.picked_aligned = true;
                        self.maybe_start_maneuver(ManeuverKind::Pick);
                    }
                    (GearPhase::MoveToPegXy, GearPhase::Insert) if !self.insert_aligned => {
                        self.insert_aligned = true;
                        self.maybe_start_maneuver(ManeuverKind::Insert);
                        if self.maneuver.is_some() {
                            // Re-align (exactly: the hover is done) after the maneuver.
                            self.phase = GearPhase::MoveToPegXy;
                            self.hovered = true;
                        }
                    }
                    _ => {}
                }
                if self.maneuver.is_some() {
                    if let Some(t) = self.maneuver_target(v) {
                        self.mode = GearMode::Align;
                        return t;
                    }
                }
            }
        }
        self.target(v)
    }
}

impl Expert for NonMarkovianGearExpert {
    /// The action for the newest observation (the history's last frame), advancing the
    /// expert's hidden state; the Markovian fallback for an empty history or an unreadable
    /// observation (which advances nothing).
    fn act(&mut self, obs_history: &[Observation]) -> Vec<f64> {
        let Some(v) = obs_history.last().and_then(GearView::of) else {
            self.mode = GearMode::Fallback;
            return MarkovianGearExpert::fallback_action();
        };
        // No pauses during the insertion (a hold there lets the bore drift off the shaft).
        if self.cfg.pauses.enabled && self.phase != GearPhase::Insert {
            let p = &self.cfg.pauses;
            if self.pause_left == 0 && self.until_pause == 0 {
                self.pause_left = self.rng_pause.random_range(p.len_min..=p.len_max);
            }
            if self.pause_left > 0 {
                self.pause_left -= 1;
                if self.pause_left == 0 {
                    self.until_pause = self.rng_pause.random_range(p.gap_min..=p.gap_max);
                }
                self.mode = GearMode::Pause;
                let g = self.base.target_for(self.phase, &v).gripper;
                return vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0, g];
            }
            self.until_pause -= 1;
        }
        let target = self.decide(&v);
        self.base.action_toward(&v.tool, &target)
    }

    /// The stored phase, with what the last step did when it was not the state machine's
    /// own action (`"Insert (align)"`).
    fn state_label(&self, obs_history: &[Observation]) -> Option<String> {
        obs_history.last().and_then(GearView::of)?;
        if self.mode == GearMode::Fallback {
            return None;
        }
        let state = format!("{:?}", self.phase);
        Some(crate::expert::with_mode(
            state,
            &self.mode,
            self.mode == GearMode::Fsm,
        ))
    }

    /// Forgets the episode and draws its latent variables from `seed`: the latent-plan
    /// offsets, and fresh streams for the sticky delays, maneuvers and pause schedule.
    fn reset(&mut self, seed: u64) {
        let lp = self.cfg.latent_plan.clone();
        self.offsets = [Offset::default(); 4];
        if lp.enabled {
            let mut rng = latent_rng(seed, STREAM_PLAN);
            let sigmas = [
                (lp.coarse_pos, lp.coarse_rot),
                (lp.fine_pos, lp.fine_rot),
                (lp.fine_pos, lp.fine_rot),
                (lp.coarse_pos, lp.coarse_rot),
            ];
            for (o, (sp, sr)) in self.offsets.iter_mut().zip(sigmas) {
                o.pos = std::array::from_fn(|_| clipped_normal(&mut rng, sp));
                o.rot = std::array::from_fn(|_| clipped_normal(&mut rng, sr));
            }
            // The lift and the retreat aim at the tool's own xy and yaw: an offset there
            // would be chased every step, so they keep only the height and the tilt.
            for k in [1, 3] {
                let o = &mut self.offsets[k];
                (o.pos[0], o.pos[1], o.rot[2]) = (0.0, 0.0, 0.0);
            }
        }
        self.rng_sticky = latent_rng(seed, STREAM_STICKY);
        self.rng_align = latent_rng(seed, STREAM_ALIGN);
        self.rng_pause = latent_rng(seed, STREAM_PAUSE);
        self.phase = GearPhase::MoveToGearXy;
        self.hovered = false;
        self.phase_steps = 0;
        self.sticky_left = None;
        self.maneuver = None;
        self.picked_aligned = false;
        self.insert_aligned = false;
        self.pause_left = 0;
        self.until_pause = if self.cfg.pauses.enabled {
            let p = &self.cfg.pauses;
            self.rng_pause.random_range(p.gap_min..=p.gap_max)
        } else {
            0
        };
        self.mode = GearMode::Fsm;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_config_is_valid_and_all_on() {
        let c = NonMarkovianGearConfig::default();
        c.validate().unwrap();
        assert!(c.latent_plan.enabled && c.sticky.enabled);
        assert!(c.alignment.enabled && c.pauses.enabled);
        let n = NonMarkovianGearConfig::none();
        assert!(!n.latent_plan.enabled && !n.sticky.enabled);
        assert!(!n.alignment.enabled && !n.pauses.enabled);
    }

    #[test]
    fn invalid_configs_are_rejected_with_the_field() {
        let mut c = NonMarkovianGearConfig::default();
        c.sticky.k_min = 17;
        let e = c.validate().unwrap_err();
        assert!(e.to_string().contains("sticky"), "{e}");
        let mut c = NonMarkovianGearConfig::default();
        c.alignment.pick_height = [0.04, 0.02];
        assert!(matches!(
            c.validate(),
            Err(NonMarkovianConfigError::Length { .. })
        ));
        let mut c = NonMarkovianGearConfig::default();
        c.latent_plan.fine_pos = f64::NAN;
        assert!(NonMarkovianGearExpert::new(c).is_err());
        let mut c = NonMarkovianGearConfig::default();
        c.alignment.probability = 1.5;
        assert!(c.validate().is_err());
    }

    #[test]
    fn config_round_trips_through_serde_with_defaults() {
        let c: NonMarkovianGearConfig =
            serde_json::from_str(r#"{"sticky": {"k_max": 9}, "pauses": {"enabled": false}}"#)
                .unwrap();
        assert_eq!(c.sticky.k_max, 9);
        assert_eq!(c.sticky.k_min, GearStickyConfig::default().k_min);
        assert!(!c.pauses.enabled);
        assert_eq!(c.alignment, GearAlignmentConfig::default());
        let back: NonMarkovianGearConfig =
            serde_json::from_str(&serde_json::to_string(&c).unwrap()).unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn latent_offsets_are_per_seed_and_clipped() {
        let mut e = NonMarkovianGearExpert::new(NonMarkovianGearConfig::default()).unwrap();
        e.reset(3);
        let a = e.offsets;
        e.reset(3);
        assert_eq!(a, e.offsets);
        e.reset(4);
        assert_ne!(a, e.offsets);
        let lp = GearLatentPlanConfig::default();
        for o in a {
            assert!(o.pos.iter().all(|x| x.abs() <= 2.0 * lp.coarse_pos + 1e-12));
            assert!(o.rot.iter().all(|x| x.abs() <= 2.0 * lp.coarse_rot + 1e-12));
        }
        let off = NonMarkovianGearExpert::new(NonMarkovianGearConfig::none()).unwrap();
        assert!(off.offsets.iter().all(|o| *o == Offset::default()));
    }
}
