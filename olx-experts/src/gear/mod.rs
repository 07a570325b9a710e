//! The Markovian scripted expert of GearInsertion: IsaacLab's `collect_demos_scripted.py` state
//! machine, recomputed from the current observation at every step.
//!
//! **State** ([`GearPhase`]), from the newest observation alone (finger width `w` = sum of the
//! two finger joints; bore and shaft points as in [`olx_tasks::gear::task`]):
//! - *holding* = `w < 0.052` (IsaacLab's `grasped`) and `w > 0.03` (added: the primitive hub is
//!   0.044–0.046 wide, so a narrower gap means the fingers closed on nothing);
//! - *gear loose* = the gear's root is less than 2 cm above its resting height (IsaacLab's
//!   `gear_on_table`, root z < 0.04 there, re-expressed for this model's frames) and its bore is
//!   more than 1 cm from the shaft in xy (added: a gear lying on the base plate at its shaft is
//!   not "on the table").
//!
//! | phase | while | target (tool `tcp`, world) | gripper |
//! |---|---|---|---|
//! | `MoveToGearXy` | not holding, gear loose, ‖tcp_xy − bore_xy‖ > 8 mm (12 mm once below the approach height) | bore xy, z 0.12, top-down | open |
//! | `MoveToGearZ` | …, \|tcp_z − grasp_z\| > 6 mm | bore xy, grasp_z | open |
//! | `GraspGear` | otherwise | bore xy, grasp_z | close |
//! | `RaiseGear` | holding, tcp_z < 0.15 − 6 mm, not aligned | tcp xy, z 0.15 | close |
//! | `MoveToPegXy` | holding, not aligned | tcp + (shaft − bore) in xy, z 0.15, tooth yaw | close |
//! | `Insert` | holding, aligned, tcp_z > insert_z + 6 mm | tcp + (shaft − bore) in xy, insert_z, tooth yaw | close |
//! | `Release` | holding, aligned, tcp_z ≤ insert_z + 6 mm | hold | open |
//! | `RetreatUp` | not holding, gear not loose | tcp xy, z 0.15 | open |
//!
//! *Aligned* is the hysteresis band of the insertion: ‖bore − shaft‖_xy ≤ 2 mm (IsaacLab's
//! threshold) to start descending at the travel height, ≤ 4 mm to keep descending once below
//! it (a function of the observed height, not a memory). `grasp_z` = gear root z + 0.0335
//! (pads centred 2.6 cm above a resting gear's bottom, on the hub and 6 mm clear of its disc;
//! IsaacLab's absolute 0.023 belongs to its meshes). `insert_z` = 0.0405: 7 mm above the
//! height of the tool when the grasped gear is seated, as IsaacLab's 0.06 is above its 0.053.
//! The *tooth yaw* turns the gear (rigid in the hand) by the least rotation that makes its
//! yaw ≡ medium-gear yaw + 0.7° modulo 6° (60 teeth); the modelled gears have no teeth, so
//! this only reproduces the motion.
//!
//! **Action** (the env's 7-D action): position part `clamp_norm(target − tcp, 0.02, 0.18)`
//! (direction kept, a zero error stays zero), rotation part the world-frame rotation vector
//! from the tool's orientation to the target's with its norm clamped to [0.02, 0.10] rad, both
//! before the env's ×0.5 scaling (IsaacLab's numbers), except in the vertical moves
//! (`MoveToGearZ`, `GraspGear`, `Insert`; added): there the xy error gets its own gain of 3
//! (no minimum) and the z error its own clamp (0.18, and 0.06 in `Insert`), because with one
//! norm clamp over both the tool's lag while descending carried it 3–12 mm sideways, out of
//! the hysteresis bands; gripper +1 open, −1 close.
//!
//! **Noise** ([`GearExpertConfig::noise`], off by default): IsaacLab's per-step target noise
//! (N(0, 6 mm) xy, N(0, 5 mm) z, N(0, 0.025 rad) per rotation axis) and action noise
//! (N(0, 2.5 mm), N(0, 0.02 rad)), drawn from the expert's own stream of the episode seed, and
//! by default scaled by 0.25 while carrying the gear over the shaft and inserting it
//! ([`GearNoise::precision_scale`]; at full scale the 2 mm alignment is rarely held). Off,
//! the expert is a deterministic function of the newest observation (Markovian, tested by
//! re-creating it mid-episode); on, its demos are still reproducible per seed and the noise is
//! part of the recorded action, as in IsaacLab's data. Off by default because the clean expert
//! is the one whose Markovianity the tests can check bit for bit; switch it on for IsaacLab-
//! like demo diversity.

pub mod non_markovian;

pub use non_markovian::{NonMarkovianGearConfig, NonMarkovianGearExpert};

use crate::expert::{latent_rng, Expert};
use olx_core::control::nalgebra::Vector3;
use olx_core::control::{pose_error, Pose};
use olx_core::env::Observation;
use olx_tasks::gear::task::{bore_position, GEAR_REST_Z, LARGE_GEAR_TEETH};
use olx_tasks::gear::yaw_of;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Stream tag of the expert's noise (distinct from the env's stream 0).
const NOISE_TAG: u64 = 0x6765_6172; // "gear"

/// The phases of the state machine (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum GearPhase {
    /// Fly above the gear's bore at the approach height, gripper open.
    MoveToGearXy,
    /// Descend to the grasp height over the bore.
    MoveToGearZ,
    /// Close the gripper on the hub.
    GraspGear,
    /// Lift the gear straight up to the travel height.
    RaiseGear,
    /// Carry the gear over its shaft at the travel height, turning it to the tooth phase.
    MoveToPegXy,
    /// Lower the gear onto the shaft.
    Insert,
    /// Open the gripper and let the gear drop onto the plate.
    Release,
    /// Nothing to pick: rise to the travel height with the gripper open.
    RetreatUp,
}

/// IsaacLab's per-step noise of the scripted expert (std devs; m, rad).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct GearNoise {
    /// Target position noise in x and y (m).
    pub target_xy: f64,
    /// Target position noise in z (m).
    pub target_z: f64,
    /// Target rotation noise per axis (rad, world-frame rotation vector).
    pub target_rot: f64,
    /// Noise added to the position part of the action (action units, before ×0.5).
    pub action_pos: f64,
    /// Noise added to the rotation part of the action (action units).
    pub action_rot: f64,
    /// Factor on all of the above while carrying the gear over its shaft and lowering it
    /// (`MoveToPegXy`, `Insert`); default 0.25. IsaacLab's expert uses 1 (the same noise
    /// everywhere); here that keeps the bore from ever holding the 2 mm alignment (24.5% success
    /// over 200 seeds, against 99% at 0.25), so the default spares the alignment, as
    /// FurnitureBench's expert spares its insertion states.
    pub precision_scale: f64,
}

impl Default for GearNoise {
    fn default() -> Self {
        Self {
            target_xy: 0.006,
            target_z: 0.005,
            target_rot: 0.025,
            action_pos: 0.0025,
            action_rot: 0.02,
            precision_scale: 0.25,
        }
    }
}

/// Thresholds, heights and action clamps of the expert (m, rad). `Default` = the module docs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct GearExpertConfig {
    /// Holding: finger width below this (IsaacLab 0.052).
    pub grasp_width: f64,
    /// …and above this (fingers not closed on nothing).
    pub empty_width: f64,
    /// Gear loose: root less than this above its resting height.
    pub loose_height: f64,
    /// Gear loose: bore farther than this from the shaft (xy).
    pub near_shaft: f64,
    /// `MoveToGearXy` while the tool is farther than this from the bore (xy; IsaacLab 0.008).
    pub gear_xy_tol: f64,
    /// …or, once below the approach height, farther than this.
    pub gear_xy_keep: f64,
    /// Approach height of the tool (IsaacLab 0.12).
    pub approach_z: f64,
    /// Grasp height of the tool above the gear's root.
    pub grasp_above_root: f64,
    /// Height tolerance of the state tests (IsaacLab 0.006).
    pub z_tol: f64,
    /// Travel height of the tool while carrying (IsaacLab 0.15).
    pub travel_z: f64,
    /// Aligned to start the descent: bore within this of the shaft (xy; IsaacLab 0.002).
    pub align_tol: f64,
    /// Aligned to continue it below the travel height.
    pub align_keep: f64,
    /// Target tool height of `Insert`; `Release` within `z_tol` of it.
    pub insert_z: f64,
    /// Tooth phase (rad) of the large gear against the medium one (IsaacLab 0.7°).
    pub tooth_phase: f64,
    /// Norm range of the position part of the action (IsaacLab [0.02, 0.18]).
    pub pos_clamp: [f64; 2],
    /// Largest descent component during `Insert` (slower than the travel moves, so the bore
    /// stays over the shaft while descending).
    pub insert_pos_max: f64,
    /// Gain on the xy error during the vertical moves (`MoveToGearZ`, `GraspGear`, `Insert`),
    /// applied apart from the z error (so the small xy correction is not scaled away by the
    /// norm clamp of the larger z error).
    pub descent_xy_gain: f64,
    /// Norm range of the rotation part of the action (IsaacLab [0.02, 0.10]).
    pub rot_clamp: [f64; 2],
    /// Per-step target and action noise; `None` (default) for the clean expert.
    pub noise: Option<GearNoise>,
}

impl Default for GearExpertConfig {
    fn default() -> Self {
        Self {
            grasp_width: 0.052,
            empty_width: 0.03,
            loose_height: 0.02,
            near_shaft: 0.01,
            gear_xy_tol: 0.008,
            gear_xy_keep: 0.012,
            approach_z: 0.12,
            grasp_above_root: 0.0335,
            z_tol: 0.006,
            travel_z: 0.15,
            align_tol: 0.002,
            align_keep: 0.004,
            insert_z: 0.0405,
            tooth_phase: 0.7_f64.to_radians(),
            pos_clamp: [0.02, 0.18],
            insert_pos_max: 0.06,
            descent_xy_gain: 3.0,
            rot_clamp: [0.02, 0.10],
            noise: None,
        }
    }
}

/// What the expert reads from one GearInsertion observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GearView {
    /// Tool pose (world).
    pub tool: Pose,
    /// Finger width (m).
    pub width: f64,
    /// Large gear root position (m, world) and orientation (w-x-y-z).
    pub gear: ([f64; 3], [f64; 4]),
    /// Bore point (m, world).
    pub bore: [f64; 3],
    /// Shaft foot (m, world).
    pub shaft: [f64; 3],
    /// Medium gear yaw (rad).
    pub medium_yaw: f64,
}

impl GearView {
    /// Reads a GearInsertion observation (`proprio` 9, `privileged` 11; see
    /// [`olx_tasks::gear`]); `None` if either is shorter or holds a NaN.
    pub fn of(obs: &Observation) -> Option<GearView> {
        let (p, s) = (&obs.proprio, &obs.privileged);
        if p.len() < 9 || s.len() < 11 || p.iter().chain(s).any(|v| !v.is_finite()) {
            return None;
        }
        let gear = ([s[0], s[1], s[2]], [s[3], s[4], s[5], s[6]]);
        Some(GearView {
            tool: Pose::new([p[0], p[1], p[2]], [p[3], p[4], p[5], p[6]]),
            width: p[7] + p[8],
            bore: bore_position(gear.0, gear.1),
            gear,
            shaft: [s[7], s[8], s[9]],
            medium_yaw: s[10],
        })
    }

    /// Bore–shaft distance in xy (m).
    pub fn misalignment(&self) -> f64 {
        (self.bore[0] - self.shaft[0]).hypot(self.bore[1] - self.shaft[1])
    }
}

/// A target of the state machine: tool pose and gripper (+1 open, −1 close).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GearTarget {
    /// The phase that chose it.
    pub phase: GearPhase,
    /// Target tool pose (world).
    pub pose: Pose,
    /// Gripper command: +1 open, −1 close.
    pub gripper: f64,
}

/// The top-down tool orientation with its x axis at `yaw` (rad): `Rz(yaw)·Rx(π)`.
pub(crate) fn top_down(yaw: f64) -> [f64; 4] {
    let (s, c) = (yaw / 2.0).sin_cos();
    [0.0, c, s, 0.0]
}

fn wrap(a: f64, period: f64) -> f64 {
    (a + period / 2.0).rem_euclid(period) - period / 2.0
}

fn clamp_norm(v: Vector3<f64>, [lo, hi]: [f64; 2]) -> Vector3<f64> {
    let n = v.norm();
    if n == 0.0 {
        v
    } else {
        v * (n.clamp(lo, hi) / n)
    }
}

/// The Markovian GearInsertion expert (see the module docs).
#[derive(Debug, Clone)]
pub struct MarkovianGearExpert {
    cfg: GearExpertConfig,
    rng: Option<ChaCha8Rng>,
}

impl MarkovianGearExpert {
    /// The clean expert with the default thresholds.
    pub fn new() -> Self {
        Self::with_config(GearExpertConfig::default())
    }

    /// An expert with explicit thresholds and noise; with noise, its stream is that of seed 0
    /// until [`Expert::reset`].
    pub fn with_config(cfg: GearExpertConfig) -> Self {
        let rng = cfg.noise.as_ref().map(|_| latent_rng(0, NOISE_TAG));
        Self { cfg, rng }
    }

    /// The config.
    pub fn config(&self) -> &GearExpertConfig {
        &self.cfg
    }

    /// The phase the state machine is in for this observation.
    pub fn phase(&self, v: &GearView) -> GearPhase {
        let c = &self.cfg;
        let z = v.tool.pos[2];
        let holding = v.width < c.grasp_width && v.width > c.empty_width;
        let off = v.misalignment();
        if holding {
            let below_travel = z < c.travel_z - c.z_tol;
            let aligned = off <= c.align_tol || (below_travel && off <= c.align_keep);
            return match (aligned, below_travel) {
                (false, true) => GearPhase::RaiseGear,
                (false, false) => GearPhase::MoveToPegXy,
                (true, _) if z > c.insert_z + c.z_tol => GearPhase::Insert,
                (true, _) => GearPhase::Release,
            };
        }
        let loose = v.gear.0[2] < GEAR_REST_Z + c.loose_height && off > c.near_shaft;
        if !loose {
            return GearPhase::RetreatUp;
        }
        let to_bore = (v.tool.pos[0] - v.bore[0]).hypot(v.tool.pos[1] - v.bore[1]);
        let xy_tol = if z < c.approach_z - c.z_tol {
            c.gear_xy_keep
        } else {
            c.gear_xy_tol
        };
        let grasp_z = v.gear.0[2] + c.grasp_above_root;
        if to_bore > xy_tol {
            GearPhase::MoveToGearXy
        } else if (z - grasp_z).abs() > c.z_tol {
            GearPhase::MoveToGearZ
        } else {
            GearPhase::GraspGear
        }
    }

    /// The clean target of the state machine for this observation.
    pub fn target(&self, v: &GearView) -> GearTarget {
        self.target_for(self.phase(v), v)
    }

    /// The clean target of `phase` for this observation (whatever phase the observation
    /// itself would select; used by the sequential FSM of [`non_markovian`]).
    pub fn target_for(&self, phase: GearPhase, v: &GearView) -> GearTarget {
        let c = &self.cfg;
        let t = v.tool.pos;
        let tool_yaw = yaw_of(v.tool.quat);
        let grasp_z = v.gear.0[2] + c.grasp_above_root;
        // Gear rigid in the hand: shift the tool by the bore's error, turn it by the tooth
        // phase error.
        let carry = |z: f64| {
            let turn = wrap(
                v.medium_yaw + c.tooth_phase - yaw_of(v.gear.1),
                2.0 * PI / LARGE_GEAR_TEETH as f64,
            );
            let pos = [
                t[0] + v.shaft[0] - v.bore[0],
                t[1] + v.shaft[1] - v.bore[1],
                z,
            ];
            Pose::new(pos, top_down(tool_yaw + turn))
        };
        let (pose, gripper) = match phase {
            GearPhase::MoveToGearXy => (
                Pose::new([v.bore[0], v.bore[1], c.approach_z], top_down(0.0)),
                1.0,
            ),
            GearPhase::MoveToGearZ => (
                Pose::new([v.bore[0], v.bore[1], grasp_z], top_down(0.0)),
                1.0,
            ),
            GearPhase::GraspGear => (
                Pose::new([v.bore[0], v.bore[1], grasp_z], top_down(0.0)),
                -1.0,
            ),
            GearPhase::RaiseGear => (
                Pose::new([t[0], t[1], c.travel_z], top_down(tool_yaw)),
                -1.0,
            ),
            GearPhase::MoveToPegXy => (carry(c.travel_z), -1.0),
            GearPhase::Insert => (carry(c.insert_z), -1.0),
            GearPhase::Release => (v.tool, 1.0),
            GearPhase::RetreatUp => (Pose::new([t[0], t[1], c.travel_z], top_down(tool_yaw)), 1.0),
        };
        GearTarget {
            phase,
            pose,
            gripper,
        }
    }

    /// The action toward `target` from the tool pose `tool` (module docs), without noise.
    pub fn action_toward(&self, tool: &Pose, target: &GearTarget) -> Vec<f64> {
        let (dp, dr) = match pose_error(tool, &target.pose) {
            Ok(e) => (
                Vector3::new(e[0], e[1], e[2]),
                Vector3::new(e[3], e[4], e[5]),
            ),
            Err(_) => (Vector3::zeros(), Vector3::zeros()),
        };
        let c = &self.cfg;
        let z_max = match target.phase {
            GearPhase::Insert => Some(c.insert_pos_max),
            GearPhase::MoveToGearZ | GearPhase::GraspGear => Some(c.pos_clamp[1]),
            _ => None,
        };
        let p = match z_max {
            Some(z_max) => {
                let xy = clamp_norm(
                    Vector3::new(dp.x, dp.y, 0.0) * c.descent_xy_gain,
                    [0.0, c.pos_clamp[1]],
                );
                Vector3::new(xy.x, xy.y, dp.z.clamp(-z_max, z_max))
            }
            None => clamp_norm(dp, c.pos_clamp),
        };
        let r = clamp_norm(dr, self.cfg.rot_clamp);
        vec![p.x, p.y, p.z, r.x, r.y, r.z, target.gripper]
    }

    /// The action for one observation: the clean action, plus the configured noise (which
    /// advances the noise stream). An observation that is not GearInsertion's (too short, or
    /// with a NaN) yields [`Self::fallback_action`].
    pub fn action(&mut self, obs: &Observation) -> Vec<f64> {
        let Some(v) = GearView::of(obs) else {
            return Self::fallback_action();
        };
        let mut target = self.target(&v);
        let (Some(noise), Some(rng)) = (self.cfg.noise.clone(), self.rng.as_mut()) else {
            return self.action_toward(&v.tool, &target);
        };
        let scale = match target.phase {
            GearPhase::MoveToPegXy | GearPhase::Insert => noise.precision_scale,
            _ => 1.0,
        };
        // Every draw is made in every phase, so the stream stays aligned across phases.
        let mut gauss = |sd: f64| scale * sd * standard_normal(rng);
        let dp = [
            gauss(noise.target_xy),
            gauss(noise.target_xy),
            gauss(noise.target_z),
        ];
        let dr = [
            gauss(noise.target_rot),
            gauss(noise.target_rot),
            gauss(noise.target_rot),
        ];
        let act_noise: Vec<f64> = (0..6)
            .map(|k| {
                gauss(if k < 3 {
                    noise.action_pos
                } else {
                    noise.action_rot
                })
            })
            .collect();
        if let Ok(p) = target.pose.offset(dp, dr) {
            target.pose = p;
        }
        let mut a = self.action_toward(&v.tool, &target);
        for (x, n) in a.iter_mut().zip(act_noise) {
            *x += n;
        }
        a
    }

    /// The action for an empty history or an unreadable observation: stand still with the
    /// gripper open.
    pub fn fallback_action() -> Vec<f64> {
        vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
    }
}

impl Default for MarkovianGearExpert {
    fn default() -> Self {
        Self::new()
    }
}

/// One N(0, 1) draw (Box–Muller on two uniforms).
pub(crate) fn standard_normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
}

impl Expert for MarkovianGearExpert {
    /// The action for the newest observation (the history's last frame; see
    /// [`MarkovianGearExpert::action`]); the fallback for an empty history.
    fn act(&mut self, obs_history: &[Observation]) -> Vec<f64> {
        match obs_history.last() {
            Some(obs) => self.action(obs),
            None => Self::fallback_action(),
        }
    }

    /// The phase of the newest observation ([`MarkovianGearExpert::phase`]).
    fn state_label(&self, obs_history: &[Observation]) -> Option<String> {
        let v = GearView::of(obs_history.last()?)?;
        Some(format!("{:?}", self.phase(&v)))
    }

    /// Restarts the noise stream from `seed` (a no-op for the clean expert).
    fn reset(&mut self, seed: u64) {
        if self.rng.is_some() {
            self.rng = Some(latent_rng(seed, NOISE_TAG));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use olx_core::control::nalgebra::UnitQuaternion;

    #[test]
    fn clamp_norm_keeps_direction_and_zero() {
        let v = clamp_norm(Vector3::new(0.003, 0.004, 0.0), [0.02, 0.18]);
        assert!((v.norm() - 0.02).abs() < 1e-12 && (v.x / v.y - 0.75).abs() < 1e-12);
        assert_eq!(clamp_norm(Vector3::zeros(), [0.02, 0.18]), Vector3::zeros());
        assert!((clamp_norm(Vector3::new(1.0, 0.0, 0.0), [0.02, 0.18]).x - 0.18).abs() < 1e-12);
    }

    #[test]
    fn tooth_wrap_takes_the_least_turn() {
        let tooth = 2.0 * PI / 60.0;
        assert!((wrap(0.01, tooth) - 0.01).abs() < 1e-12);
        assert!((wrap(tooth + 0.01, tooth) - 0.01).abs() < 1e-12);
        assert!((wrap(-0.6 * tooth, tooth) - 0.4 * tooth).abs() < 1e-12);
    }

    #[test]
    fn top_down_points_the_tool_down() {
        let [w, x, y, z] = top_down(0.3);
        let q = UnitQuaternion::from_quaternion(olx_core::control::nalgebra::Quaternion::new(
            w, x, y, z,
        ));
        let tool_z = q * Vector3::z();
        assert!((tool_z.z + 1.0).abs() < 1e-12);
        assert!((yaw_of([w, x, y, z]) - 0.3).abs() < 1e-12);
    }
}
