//! The non-Markovian FurnitureSimOneLeg expert: the Markovian state machine made sequential,
//! plus injected hidden state, after FurnitureBench's `--non-markovian` expert (paper
//! Appendix; research notes §1.6). Each injection is on its own switch in
//! [`NonMarkovianOneLegConfig`] (all on by default):
//!
//! 0. **Sequential stored FSM** (always on). The expert stores its phase and only moves it to
//!    one of that phase's successors in FurnitureBench's order (pre-assembly pushes, then
//!    `ReachLegXy` → `ReachLegZ` → `PickLeg` → `LiftLeg` → `CarryLeg` → `InsertLeg` →
//!    `InsertRelease` → `BackOff` → `PreScrew` → `ScrewDescend` → `ScrewGrasp` → `Screw` →
//!    `ScrewRelease` → `LiftOff` → `PreScrew` …), when the Markovian FSM's phase for the
//!    observation is that successor (or, for a phase with a latent waypoint, when the tool has
//!    reached the offset waypoint). An insertion or grasp whose alignment is lost (the
//!    Markovian phase back at the approach before it) returns to that approach at once; when
//!    the Markovian
//!    phase disagrees otherwise for
//!    [`NonMarkovianOneLegConfig::recovery_steps`] steps in a row, the stored phase jumps to it
//!    (a dropped leg, a missed grasp). *Why non-Markovian:* the stored phase is not observed.
//! 1. **Latent plan** ([`OneLegLatentPlanConfig`]): per-episode offsets of the waypoint phases,
//!    drawn at [`Expert::reset`]: position N(0, σ) per axis and rotation N(0, σ_r) per axis
//!    (world rotation vector), clipped to ±2σ: coarse (7 mm, 3°) for the approaches
//!    (`TopApproach`, `ReachLegXy`), fine (5 mm, 2°) for `LiftLeg` and `PreScrew`; none for the
//!    precision phases (descents, grasps, the push, the carry over the hole, the insertion and
//!    the screw), as FurnitureBench zeroes them. A waypoint phase completes on reaching its
//!    offset waypoint (FurnitureBench's `_lo()` gating), or drops the offset after
//!    [`NonMarkovianOneLegConfig::waypoint_timeout`] steps.
//! 2. **Sticky transitions** ([`OneLegStickyConfig`]): when a transition's condition first
//!    holds the expert draws `k ~ U{min..=max}` (FurnitureBench's per-transition ranges) and
//!    stays `k` more steps in the old phase (holding its pose for `Screw`).
//! 3. **Latent-count alignment maneuvers** ([`OneLegAlignmentConfig`]): before the pick,
//!    `N ~ U{2..=3}` staged hovers (N + 1 cycles of `U{8..=10}` steps; offset
//!    `x = 0.02·frac + N(0, 15 mm)`, `z = 0.02·frac + N(0, 10 mm)`, `y = N(0, 10 mm)`, clipped,
//!    `frac` shrinking to 0); before the insertion, `U{1..=3}` cycles of `U{6..=8}` steps with
//!    the tip held above the hole at an xy offset N(0, 6 mm) (clipped ±9 mm); before the screw
//!    grasp, `U{1..=2}` cycles of `U{3..=8}` steps at an xy offset N(0, 8 mm) around the leg
//!    top, then one of 12 steps at a small offset N(0, (4, 2, 1) mm). *Why:* the counts, steps
//!    left and offsets are hidden.
//!
//! Each injection draws from its own ChaCha stream of the episode seed
//! ([`crate::expert::latent_rng`]): the expert is deterministic given (seed, observations),
//! and switching one injection off does not change the others' draws. Actions are the clean
//! actions toward the (offset, maneuvered) targets. Call [`Expert::act`] exactly once per
//! control step. Run it with the env's 900-step cap (FurnitureBench's non-Markovian timeout).
//!
//! Over seeds 0–199 it screws the leg home in 194 episodes (97.0%, Wilson 93.6–98.6%), in 815
//! steps on average against the Markovian 575; the six failures all ran out of the 900 steps
//! (`examples/furniture_expert.rs --non-markovian`).
//!
//! ```
//! use olx_core::env::Env;
//! use olx_experts::furniture::{NonMarkovianOneLegConfig, NonMarkovianOneLegExpert};
//! use olx_experts::Expert;
//! use olx_tasks::furniture::FurnitureOneLeg;
//!
//! let mut env = FurnitureOneLeg::new()?;
//! let mut expert = NonMarkovianOneLegExpert::new(NonMarkovianOneLegConfig::default())?;
//! expert.reset(7); // draws this episode's latent plan and streams
//! let obs = vec![env.reset(7)?];
//! let action = expert.act(&obs);
//! assert!(env.spec().action.contains(&action));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use super::{MarkovianOneLegExpert, OneLegPhase, OneLegTarget, OneLegView};
use crate::expert::{latent_rng, Expert};
use crate::noise::standard_normal;
use crate::pusht::non_markovian::NonMarkovianConfigError;
use olx_core::control::nalgebra::{UnitQuaternion, Vector3};
use olx_core::env::Observation;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

const STREAM_PLAN: u64 = 0x6f6c_0001;
const STREAM_STICKY: u64 = 0x6f6c_0002;
const STREAM_ALIGN: u64 = 0x6f6c_0003;

/// Offsets are clipped to this many standard deviations.
const CLIP_SIGMAS: f64 = 2.0;

/// The latent plan: per-episode waypoint offsets (m, rad).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OneLegLatentPlanConfig {
    /// Whether the injection is on.
    pub enabled: bool,
    /// Position σ per axis of the coarse waypoints (FurnitureBench 7 mm).
    pub coarse_pos: f64,
    /// Position σ per axis of the fine waypoints (5 mm).
    pub fine_pos: f64,
    /// Rotation σ per axis of the coarse waypoints (3°).
    pub coarse_rot: f64,
    /// Rotation σ per axis of the fine waypoints (2°).
    pub fine_rot: f64,
}

impl Default for OneLegLatentPlanConfig {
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

/// Sticky transitions: extra steps `U{min..=max}` in the old phase (FurnitureBench's ranges).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OneLegStickyConfig {
    /// Whether the injection is on.
    pub enabled: bool,
    /// `TopDescend` → `TopPush` (reach_body_grasp_z → pick_body: 7–12).
    pub descend_to_push: [u32; 2],
    /// `TopPush` → `TopLift` (push → release: 9–16, the paper's "up to 16").
    pub push_to_lift: [u32; 2],
    /// `ReachLegZ` → `PickLeg` (reach_leg_floor_z → pick_leg: 6–12).
    pub floor_to_pick: [u32; 2],
    /// `PickLeg` → `LiftLeg` (5–8).
    pub pick_to_lift: [u32; 2],
    /// `CarryLeg` → `InsertLeg` (reach_table_top_z → insert: 5–7).
    pub hover_to_insert: [u32; 2],
    /// `ScrewDescend` → `ScrewGrasp` (pre_screw → screw_grasp: 5–8).
    pub descend_to_screw_grasp: [u32; 2],
    /// `Screw` → `ScrewRelease` (4–7).
    pub screw_to_release: [u32; 2],
}

impl Default for OneLegStickyConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            descend_to_push: [7, 12],
            push_to_lift: [9, 16],
            floor_to_pick: [6, 12],
            pick_to_lift: [5, 8],
            hover_to_insert: [5, 7],
            descend_to_screw_grasp: [5, 8],
            screw_to_release: [4, 7],
        }
    }
}

/// Latent-count alignment maneuvers (counts in control steps, lengths in m).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OneLegAlignmentConfig {
    /// Whether the injection is on.
    pub enabled: bool,
    /// Before the pick: `N` drawn from this range; `N + 1` cycles run.
    pub pick_cycles: [u32; 2],
    /// Steps per pick cycle.
    pub pick_steps: [u32; 2],
    /// Staged approach distance along +x and +z, shrinking to 0 (m).
    pub pick_stage: f64,
    /// σ of the pick offsets (x, y, z).
    pub pick_sigma: [f64; 3],
    /// Clip of the pick offsets (x, y, z).
    pub pick_clip: [f64; 3],
    /// Before the insertion: cycles.
    pub insert_cycles: [u32; 2],
    /// Steps per insertion cycle.
    pub insert_steps: [u32; 2],
    /// σ of the insertion xy offset.
    pub insert_sigma: f64,
    /// Clip of the insertion xy offset.
    pub insert_clip: f64,
    /// Before the screw grasp: cycles (then one final cycle).
    pub screw_cycles: [u32; 2],
    /// Steps per screw-grasp cycle.
    pub screw_steps: [u32; 2],
    /// σ of the screw-grasp xy offset.
    pub screw_sigma: f64,
    /// Steps of the final screw-grasp cycle.
    pub screw_final_steps: u32,
    /// σ of the final cycle's offset (x, y, z).
    pub screw_final_sigma: [f64; 3],
}

impl Default for OneLegAlignmentConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            pick_cycles: [2, 3],
            pick_steps: [8, 10],
            pick_stage: 0.02,
            pick_sigma: [0.015, 0.01, 0.01],
            pick_clip: [0.015, 0.009, 0.01],
            insert_cycles: [1, 3],
            insert_steps: [6, 8],
            insert_sigma: 0.006,
            insert_clip: 0.009,
            screw_cycles: [1, 2],
            screw_steps: [3, 8],
            screw_sigma: 0.008,
            screw_final_steps: 12,
            screw_final_sigma: [0.004, 0.002, 0.001],
        }
    }
}

/// The non-Markovian injections (see the module docs). `Default`: all on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NonMarkovianOneLegConfig {
    /// Per-episode waypoint offsets.
    pub latent_plan: OneLegLatentPlanConfig,
    /// Delayed phase changes.
    pub sticky: OneLegStickyConfig,
    /// Noised hovers before the pick, the insertion and the screw grasp.
    pub alignment: OneLegAlignmentConfig,
    /// Steps of disagreement with the Markovian phase after which the stored phase recovers.
    pub recovery_steps: u32,
    /// Steps after which a waypoint phase drops its latent offset.
    pub waypoint_timeout: u32,
}

impl Default for NonMarkovianOneLegConfig {
    fn default() -> Self {
        Self {
            latent_plan: OneLegLatentPlanConfig::default(),
            sticky: OneLegStickyConfig::default(),
            alignment: OneLegAlignmentConfig::default(),
            recovery_steps: 25,
            waypoint_timeout: 60,
        }
    }
}

impl NonMarkovianOneLegConfig {
    /// Every injection off: only the sequential stored FSM remains.
    pub fn none() -> Self {
        let mut c = Self::default();
        c.latent_plan.enabled = false;
        c.sticky.enabled = false;
        c.alignment.enabled = false;
        c
    }

    /// Checks the parameters (also of switched-off injections): every σ, clip and distance
    /// finite and ≥ 0; every count range `min ≤ max`, cycles and steps at least 1 (sticky
    /// delays at least 0); `recovery_steps` and `waypoint_timeout` at least 1. Errors with
    /// [`NonMarkovianConfigError`] naming the field.
    pub fn validate(&self) -> Result<(), NonMarkovianConfigError> {
        let (lp, al) = (&self.latent_plan, &self.alignment);
        let lengths = [
            ("latent_plan.coarse_pos", lp.coarse_pos),
            ("latent_plan.fine_pos", lp.fine_pos),
            ("latent_plan.coarse_rot", lp.coarse_rot),
            ("latent_plan.fine_rot", lp.fine_rot),
            ("alignment.pick_stage", al.pick_stage),
            ("alignment.pick_sigma[0]", al.pick_sigma[0]),
            ("alignment.pick_sigma[1]", al.pick_sigma[1]),
            ("alignment.pick_sigma[2]", al.pick_sigma[2]),
            ("alignment.pick_clip[0]", al.pick_clip[0]),
            ("alignment.pick_clip[1]", al.pick_clip[1]),
            ("alignment.pick_clip[2]", al.pick_clip[2]),
            ("alignment.insert_sigma", al.insert_sigma),
            ("alignment.insert_clip", al.insert_clip),
            ("alignment.screw_sigma", al.screw_sigma),
            ("alignment.screw_final_sigma[0]", al.screw_final_sigma[0]),
            ("alignment.screw_final_sigma[1]", al.screw_final_sigma[1]),
            ("alignment.screw_final_sigma[2]", al.screw_final_sigma[2]),
        ];
        NonMarkovianConfigError::check_lengths(&lengths)?;
        let s = &self.sticky;
        let ranges = [
            ("sticky.descend_to_push", s.descend_to_push, 0),
            ("sticky.push_to_lift", s.push_to_lift, 0),
            ("sticky.floor_to_pick", s.floor_to_pick, 0),
            ("sticky.pick_to_lift", s.pick_to_lift, 0),
            ("sticky.hover_to_insert", s.hover_to_insert, 0),
            ("sticky.descend_to_screw_grasp", s.descend_to_screw_grasp, 0),
            ("sticky.screw_to_release", s.screw_to_release, 0),
            ("alignment.pick_cycles", al.pick_cycles, 1),
            ("alignment.pick_steps", al.pick_steps, 1),
            ("alignment.insert_cycles", al.insert_cycles, 1),
            ("alignment.insert_steps", al.insert_steps, 1),
            ("alignment.screw_cycles", al.screw_cycles, 1),
            ("alignment.screw_steps", al.screw_steps, 1),
            ("alignment.screw_final_steps", [al.screw_final_steps; 2], 1),
            ("recovery_steps", [self.recovery_steps; 2], 1),
            ("waypoint_timeout", [self.waypoint_timeout; 2], 1),
        ];
        let ranges = ranges.map(|(field, [min, max], least)| (field, min, max, least));
        NonMarkovianConfigError::check_ranges(&ranges)
    }
}

/// What the expert did at its last step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum OneLegMode {
    /// Acted in the stored phase.
    Fsm,
    /// Stayed in the stored phase although its transition held (sticky).
    Sticky,
    /// Ran an alignment-maneuver step.
    Align,
    /// Could not read the observation: the fallback action.
    Fallback,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ManeuverKind {
    Pick,
    Insert,
    ScrewGrasp,
}

#[derive(Debug, Clone)]
struct Maneuver {
    kind: ManeuverKind,
    /// Cycles left after the current one.
    cycles_left: u32,
    /// Total staged cycles (pick: N).
    total: u32,
    steps_left: u32,
    offset: Vector3<f64>,
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Offset {
    pos: Vector3<f64>,
    rot: Vector3<f64>,
}

/// The waypoint phases with a latent offset, in the order of the offset table.
const WAYPOINTS: [OneLegPhase; 4] = [
    OneLegPhase::TopApproach,
    OneLegPhase::ReachLegXy,
    OneLegPhase::LiftLeg,
    OneLegPhase::PreScrew,
];

/// The phases that may follow `p` in FurnitureBench's order (the first is the default).
fn successors(p: OneLegPhase) -> &'static [OneLegPhase] {
    use OneLegPhase::*;
    match p {
        TopApproach => &[TopDescend],
        TopDescend => &[TopPush],
        TopPush => &[TopLift, Retreat, ReachLegXy],
        TopLift => &[TopApproach, Retreat, ReachLegXy],
        Retreat => &[ReachLegXy, TopApproach],
        ReachLegXy => &[ReachLegZ],
        ReachLegZ => &[PickLeg],
        PickLeg => &[LiftLeg, CarryLeg, Retreat],
        LiftLeg => &[CarryLeg],
        CarryLeg => &[InsertLeg],
        InsertLeg => &[InsertRelease],
        InsertRelease => &[BackOff, PreScrew],
        BackOff => &[PreScrew],
        PreScrew => &[ScrewDescend],
        ScrewDescend => &[ScrewGrasp],
        ScrewGrasp => &[Screw],
        Screw => &[ScrewRelease],
        ScrewRelease => &[LiftOff, PreScrew],
        LiftOff => &[PreScrew],
    }
}

/// Whether the Markovian phase `m` undoes the stored phase `p`'s approach: an alignment lost
/// while inserting or grasping. (The descents after a latent waypoint start off the clean
/// axis by design and re-centre on the way down, so they are not tested.)
fn regression(p: OneLegPhase, m: OneLegPhase) -> bool {
    use OneLegPhase::*;
    matches!(
        (p, m),
        (InsertLeg, CarryLeg) | (PickLeg, ReachLegXy) | (ScrewGrasp, PreScrew)
    )
}

fn clipped_normal(rng: &mut ChaCha8Rng, sigma: f64, clip: f64) -> f64 {
    (sigma * standard_normal(rng)).clamp(-clip, clip)
}

/// The non-Markovian FurnitureSimOneLeg expert (see the module docs). Its actions are
/// [`MarkovianOneLegExpert::action_toward`]'s (inside the env's action spec).
#[derive(Debug, Clone)]
pub struct NonMarkovianOneLegExpert {
    base: MarkovianOneLegExpert,
    cfg: NonMarkovianOneLegConfig,
    offsets: [Offset; 4],
    rng_sticky: ChaCha8Rng,
    rng_align: ChaCha8Rng,
    phase: Option<OneLegPhase>,
    phase_steps: u32,
    disagree: u32,
    sticky_left: Option<u32>,
    maneuver: Option<Maneuver>,
    /// One maneuver per approach: pick, insert, screw grasp.
    maneuvered: [bool; 3],
    mode: OneLegMode,
}

impl NonMarkovianOneLegExpert {
    /// The expert around the default Markovian one, reset with seed 0. Errors when `cfg` is
    /// invalid ([`NonMarkovianOneLegConfig::validate`]).
    pub fn new(cfg: NonMarkovianOneLegConfig) -> Result<Self, NonMarkovianConfigError> {
        cfg.validate()?;
        let mut out = Self {
            base: MarkovianOneLegExpert::new(),
            cfg,
            offsets: [Offset::default(); 4],
            rng_sticky: latent_rng(0, STREAM_STICKY),
            rng_align: latent_rng(0, STREAM_ALIGN),
            phase: None,
            phase_steps: 0,
            disagree: 0,
            sticky_left: None,
            maneuver: None,
            maneuvered: [false; 3],
            mode: OneLegMode::Fsm,
        };
        out.reset(0);
        Ok(out)
    }

    /// The injections.
    pub fn config(&self) -> &NonMarkovianOneLegConfig {
        &self.cfg
    }

    /// The stored phase (`None` before the first [`Expert::act`] of an episode).
    pub fn phase(&self) -> Option<OneLegPhase> {
        self.phase
    }

    /// What the last [`Expert::act`] did.
    pub fn last_mode(&self) -> OneLegMode {
        self.mode
    }

    fn offset(&self, p: OneLegPhase) -> Offset {
        if self.phase_steps > self.cfg.waypoint_timeout {
            return Offset::default();
        }
        WAYPOINTS
            .iter()
            .position(|&w| w == p)
            .map_or(Offset::default(), |i| self.offsets[i])
    }

    fn target(&self, p: OneLegPhase, v: &OneLegView) -> OneLegTarget {
        let mut t = self.base.target_for(p, v);
        let o = self.offset(p);
        t.pos += o.pos;
        t.rot = UnitQuaternion::from_scaled_axis(o.rot) * t.rot;
        t
    }

    fn sticky_range(&self, from: OneLegPhase, to: OneLegPhase) -> Option<[u32; 2]> {
        use OneLegPhase::*;
        let s = &self.cfg.sticky;
        Some(match (from, to) {
            (TopDescend, TopPush) => s.descend_to_push,
            (TopPush, TopLift) => s.push_to_lift,
            (ReachLegZ, PickLeg) => s.floor_to_pick,
            (PickLeg, LiftLeg) => s.pick_to_lift,
            (CarryLeg, InsertLeg) => s.hover_to_insert,
            (ScrewDescend, ScrewGrasp) => s.descend_to_screw_grasp,
            (Screw, ScrewRelease) => s.screw_to_release,
            _ => return None,
        })
    }

    fn enter(&mut self, p: OneLegPhase) {
        match p {
            OneLegPhase::ReachLegXy => self.maneuvered = [false; 3],
            OneLegPhase::PreScrew => self.maneuvered[2] = false,
            _ => {}
        }
        self.phase = Some(p);
        self.phase_steps = 0;
        self.disagree = 0;
        self.sticky_left = None;
    }

    fn start_maneuver(&mut self, kind: ManeuverKind) {
        let a = self.cfg.alignment.clone();
        let idx = match kind {
            ManeuverKind::Pick => 0,
            ManeuverKind::Insert => 1,
            ManeuverKind::ScrewGrasp => 2,
        };
        if !a.enabled || self.maneuvered[idx] {
            return;
        }
        self.maneuvered[idx] = true;
        let rng = &mut self.rng_align;
        let (cycles, total) = match kind {
            ManeuverKind::Pick => {
                let n = rng.random_range(a.pick_cycles[0]..=a.pick_cycles[1]);
                (n, n)
            }
            ManeuverKind::Insert => {
                let n = rng.random_range(a.insert_cycles[0]..=a.insert_cycles[1]);
                (n - 1, n)
            }
            ManeuverKind::ScrewGrasp => {
                let n = rng.random_range(a.screw_cycles[0]..=a.screw_cycles[1]);
                (n, n)
            }
        };
        let mut m = Maneuver {
            kind,
            cycles_left: cycles,
            total,
            steps_left: 0,
            offset: Vector3::zeros(),
        };
        self.draw_cycle(&mut m);
        self.maneuver = Some(m);
    }

    /// Draws the current cycle's length and offset.
    fn draw_cycle(&mut self, m: &mut Maneuver) {
        let a = &self.cfg.alignment;
        let rng = &mut self.rng_align;
        match m.kind {
            ManeuverKind::Pick => {
                m.steps_left = rng.random_range(a.pick_steps[0]..=a.pick_steps[1]);
                let frac = if m.total > 1 {
                    m.cycles_left.saturating_sub(1) as f64 / (m.total - 1) as f64
                } else {
                    0.0
                };
                let n = |rng: &mut ChaCha8Rng, k: usize| {
                    clipped_normal(rng, a.pick_sigma[k], a.pick_clip[k])
                };
                m.offset = Vector3::new(
                    a.pick_stage * frac + n(rng, 0),
                    n(rng, 1),
                    a.pick_stage * frac + n(rng, 2),
                );
            }
            ManeuverKind::Insert => {
                m.steps_left = rng.random_range(a.insert_steps[0]..=a.insert_steps[1]);
                let (s, c) = (a.insert_sigma, a.insert_clip);
                m.offset = Vector3::new(clipped_normal(rng, s, c), clipped_normal(rng, s, c), 0.0);
            }
            ManeuverKind::ScrewGrasp if m.cycles_left > 0 || m.total == 0 => {
                m.steps_left = rng.random_range(a.screw_steps[0]..=a.screw_steps[1]);
                let s = a.screw_sigma;
                let c = CLIP_SIGMAS * s;
                m.offset = Vector3::new(clipped_normal(rng, s, c), clipped_normal(rng, s, c), 0.0);
            }
            ManeuverKind::ScrewGrasp => {
                m.steps_left = a.screw_final_steps;
                let f = a.screw_final_sigma;
                m.offset = Vector3::new(
                    clipped_normal(rng, f[0], CLIP_SIGMAS * f[0]),
                    clipped_normal(rng, f[1], CLIP_SIGMAS * f[1]),
                    clipped_normal(rng, f[2], CLIP_SIGMAS * f[2]),
                );
            }
        }
    }

    /// One maneuver step's target, or `None` when the maneuver is over.
    fn maneuver_target(&mut self, v: &OneLegView) -> Option<OneLegTarget> {
        let mut m = self.maneuver.take()?;
        if m.steps_left == 0 {
            if m.cycles_left == 0 {
                return None;
            }
            m.cycles_left -= 1;
            self.draw_cycle(&mut m);
        }
        m.steps_left -= 1;
        let o = m.offset;
        let t = match m.kind {
            ManeuverKind::Pick => {
                let mut t = self.base.target_for(OneLegPhase::ReachLegZ, v);
                t.pos += o;
                t
            }
            ManeuverKind::Insert => {
                // Hover the tip over the hole at the offset (CarryLeg's "over" waypoint).
                let mut t = self.base.target_for(OneLegPhase::CarryLeg, v);
                t.pos += o;
                t
            }
            ManeuverKind::ScrewGrasp => {
                let mut t = self.base.target_for(OneLegPhase::ScrewDescend, v);
                t.pos += o;
                t
            }
        };
        self.maneuver = Some(m);
        Some(t)
    }

    /// Runs the stored FSM one step and returns this step's target.
    fn decide(&mut self, v: &OneLegView) -> OneLegTarget {
        let markov = self.base.phase(v);
        let p = *self.phase.get_or_insert(markov);
        if self.maneuver.is_some() {
            if let Some(t) = self.maneuver_target(v) {
                self.mode = OneLegMode::Align;
                return t;
            }
        }
        self.mode = OneLegMode::Fsm;
        self.phase_steps = self.phase_steps.saturating_add(1);
        let o = self.offset(p);
        let next = if o != Offset::default() {
            // A latent waypoint: done on reaching it.
            let t = self.target(p, v);
            let d = t.pos - v.tcp;
            // The lift's target moves with the tool in xy: only its height is a waypoint.
            let err = if p == OneLegPhase::LiftLeg {
                d.z.abs()
            } else {
                d.norm()
            };
            let reached = err < 0.006 && v.rot.angle_to(&t.rot) < 0.1;
            reached.then(|| successors(p)[0])
        } else {
            successors(p).contains(&markov).then_some(markov)
        };
        let Some(to) = next else {
            self.sticky_left = None;
            if regression(p, markov) {
                // Lost alignment: back to the clean approach at once (FurnitureBench's
                // non-Markovian expert re-enters its reach states the same way).
                self.maneuver = None;
                self.enter(markov);
                return self.target(markov, v);
            }
            if markov != p {
                self.disagree += 1;
                if self.disagree > self.cfg.recovery_steps {
                    self.maneuver = None;
                    self.enter(markov);
                    return self.target(markov, v);
                }
            } else {
                self.disagree = 0;
            }
            return self.target(p, v);
        };
        if self.cfg.sticky.enabled {
            if let Some([lo, hi]) = self.sticky_range(p, to) {
                let rng = &mut self.rng_sticky;
                let left = self
                    .sticky_left
                    .get_or_insert_with(|| rng.random_range(lo..=hi));
                if *left > 0 {
                    *left -= 1;
                    self.mode = OneLegMode::Sticky;
                    if p == OneLegPhase::Screw {
                        // Hold the turned pose (one more turning step would leave joint 7's
                        // range).
                        let mut t = self.base.target_for(OneLegPhase::ScrewRelease, v);
                        t.gripper = 1.0;
                        return t;
                    }
                    return self.target(p, v);
                }
            }
        }
        self.enter(to);
        use OneLegPhase::*;
        let kind = match (p, to) {
            (ReachLegXy, ReachLegZ) => Some(ManeuverKind::Pick),
            (CarryLeg, InsertLeg) => Some(ManeuverKind::Insert),
            (ScrewDescend, ScrewGrasp) => Some(ManeuverKind::ScrewGrasp),
            _ => None,
        };
        if let Some(kind) = kind {
            self.start_maneuver(kind);
            if self.maneuver.is_some() {
                // After the insertion and screw-grasp maneuvers, the clean alignment again
                // (the pick maneuver hands over to the clean descent).
                if kind != ManeuverKind::Pick {
                    self.phase = Some(p);
                }
                if let Some(t) = self.maneuver_target(v) {
                    self.mode = OneLegMode::Align;
                    return t;
                }
            }
        }
        self.target(to, v)
    }
}

impl Expert for NonMarkovianOneLegExpert {
    /// The action for the newest observation, advancing the hidden state; the Markovian
    /// fallback for an empty history or an unreadable observation (which advances nothing).
    fn act(&mut self, obs_history: &[Observation]) -> Vec<f64> {
        let Some(v) = obs_history.last().and_then(OneLegView::of) else {
            self.mode = OneLegMode::Fallback;
            return MarkovianOneLegExpert::fallback_action();
        };
        let target = self.decide(&v);
        self.base.action_toward(&v, &target)
    }

    /// The stored phase, with what the last step did when it was not the state machine's
    /// own action (`"Insert (sticky)"`).
    fn state_label(&self, obs_history: &[Observation]) -> Option<String> {
        obs_history.last().and_then(OneLegView::of)?;
        if self.mode == OneLegMode::Fallback {
            return None;
        }
        let state = format!("{:?}", self.phase?);
        Some(crate::expert::with_mode(
            state,
            &self.mode,
            self.mode == OneLegMode::Fsm,
        ))
    }

    /// Forgets the episode and draws its latent variables from `seed`.
    fn reset(&mut self, seed: u64) {
        let lp = self.cfg.latent_plan.clone();
        let mut rng = latent_rng(seed, STREAM_PLAN);
        for (i, o) in self.offsets.iter_mut().enumerate() {
            let (sp, sr) = if i < 2 {
                (lp.coarse_pos, lp.coarse_rot)
            } else {
                (lp.fine_pos, lp.fine_rot)
            };
            // Every draw is made, so switching the plan off does not shift other streams.
            let mut d = |s: f64| clipped_normal(&mut rng, s, CLIP_SIGMAS * s);
            let pos = Vector3::new(d(sp), d(sp), d(sp));
            let rot = Vector3::new(d(sr), d(sr), d(sr));
            *o = if lp.enabled {
                Offset { pos, rot }
            } else {
                Offset::default()
            };
        }
        self.rng_sticky = latent_rng(seed, STREAM_STICKY);
        self.rng_align = latent_rng(seed, STREAM_ALIGN);
        self.phase = None;
        self.phase_steps = 0;
        self.disagree = 0;
        self.sticky_left = None;
        self.maneuver = None;
        self.maneuvered = [false; 3];
        self.mode = OneLegMode::Fsm;
    }
}
