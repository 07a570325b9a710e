//! The screw thread between the leg's stud and a plate hole, as a penalty coupling: MuJoCo cannot
//! screw by thread contact (FurnitureBench's parts screw through SDF contact of threaded meshes),
//! so the stud and the hole are plain primitives and this module supplies the thread's forces.
//!
//! Coordinates of one stud–hole pair, in the plate's frame at the hole: `h` = height of the leg
//! frame above its flush (assembled) height along the hole axis (m), `θ` = twist of the leg
//! about that axis relative to the plate (rad, wrapped to (−π, π], 0 = yaw-aligned with the
//! plate, positive counter-clockwise seen from above).
//!
//! **Thread.** A single-start right-hand thread of pitch `p` runs from the flush point
//! (`ψ = 0`) up to `ψ_top = 2π · turns` (ψ = thread angle); its flank under the stud is the
//! helix `s(ψ) = p·ψ/2π`. For a stud at twist θ the candidate flank heights are
//! `s(θ + 2πn)` (n integer) inside `[0, s(ψ_top)]`; the stud rests on the highest one within
//! `p/2` above it (deeper than that it is the next turn down). When the stud is inside the hole
//! (tip below the surface, within [`ScrewConfig::engage_radius`] of the hole's axis, tilt under
//! [`ScrewConfig::engage_tilt`]) and below that flank by `δ = s − h > 0`, the thread pushes with
//! the penalty potential `U = ½·k·δ²`, virtual-work consistent:
//!
//! - axial force on the leg `F = k·δ + c·δ̇` (clamped at ≥ 0: a flank only pushes);
//! - torque on the leg about the axis `τ = −F·p/2π` (clockwise, down the thread);
//! - the opposite wrench on the plate.
//!
//! Once the stud is a turn or more below the thread's start a ridge lies above it too: lifting
//! it more than [`ScrewConfig::play`] off its flank meets the same penalty downward (with the
//! matching counter-clockwise torque), so a screwed-in leg cannot be pulled out, only
//! unscrewed. A dropped stud therefore lands on the thread at a height set by its twist
//! (0.5–1.5 pitches above flush), pushing down without turning does not lower it (≈ F/k),
//! turning it clockwise (θ decreasing) lowers it by `p` per turn, and counter-clockwise raises
//! it.
//!
//! **Thread end.** Below `p/4` with θ < 0 (turned past the flush point) a stiff torsion spring
//! `−k_s·θ − c_s·θ̇` stops the rotation: the screwed-home leg jams, yaw-aligned.
//!
//! **Centring.** The crests hold an engaged stud on the hole's axis: lateral springs and
//! dampers at the stud tip and where the leg axis crosses the plate's surface
//! ([`centring_wrench`]).
//!
//! **Friction** is the leg's free-joint damping in the MJCF (integrated implicitly), which keeps
//! gravity from screwing a released leg down: its weight drives the thread at about
//! `m·g·(p/2π)/b` ≈ 0.02 rad/s, 0.03 mm/s.
//!
//! All forces are explicit (`xfrc_applied`), so the 1 ms physics step of the scene keeps them
//! stable: the stiffest mode, the flank spring on the 23 g leg, has `ω·dt` ≈ 0.9.

use olx_core::control::nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

use super::task::{HOLES, LEG_HALF_LENGTH, LEG_TIP, PLATE_HALF_THICKNESS};

/// Parameters of the thread coupling (SI units).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ScrewConfig {
    /// Apply the coupling at all (off: the stud just sits in the hole).
    pub enabled: bool,
    /// Thread pitch (m): FurnitureBench's ≈ 9.4 mm.
    pub pitch: f64,
    /// Thread length in turns above the flush point (1.5: a stud lands 0.5–1.5 pitches above
    /// flush, 1–3 half-turns from home).
    pub turns: f64,
    /// Axial play of the stud between the flank under it and the ridge above (m): lifting it
    /// further is resisted once a ridge of the thread lies above it.
    pub play: f64,
    /// Flank stiffness `k` (N/m).
    pub stiffness: f64,
    /// Flank damping `c` (N·s/m).
    pub damping: f64,
    /// Thread-end torsion stiffness `k_s` (N·m/rad).
    pub stop_stiffness: f64,
    /// Thread-end torsion damping `c_s` (N·m·s/rad).
    pub stop_damping: f64,
    /// Lateral stiffness of the thread crests centring the stud (N/m, at its tip and where its
    /// axis crosses the plate's surface).
    pub centring: f64,
    /// Lateral damping of the centring (N·s/m).
    pub centring_damping: f64,
    /// Largest distance of the stud tip from the hole axis for the thread to engage (m).
    pub engage_radius: f64,
    /// Largest tilt of the leg axis from the hole axis for the thread to engage (rad).
    pub engage_tilt: f64,
}

impl Default for ScrewConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            pitch: 0.0094,
            turns: 1.5,
            play: 0.001,
            stiffness: 2.0e4,
            damping: 10.0,
            stop_stiffness: 2.0,
            stop_damping: 0.002,
            centring: 5000.0,
            centring_damping: 2.0,
            engage_radius: 0.006,
            engage_tilt: 0.4,
        }
    }
}

impl ScrewConfig {
    /// Errors with a message naming the field for non-finite or non-positive values (negative
    /// for the dampings).
    pub fn validate(&self) -> Result<(), String> {
        let pos = [
            ("pitch", self.pitch),
            ("turns", self.turns),
            ("play", self.play),
            ("stiffness", self.stiffness),
            ("stop_stiffness", self.stop_stiffness),
            ("engage_radius", self.engage_radius),
            ("engage_tilt", self.engage_tilt),
        ];
        for (name, v) in pos {
            if !(v > 0.0 && v.is_finite()) {
                return Err(format!("screw {name} = {v} must be positive"));
            }
        }
        let nonneg = [
            ("damping", self.damping),
            ("stop_damping", self.stop_damping),
            ("centring", self.centring),
            ("centring_damping", self.centring_damping),
        ];
        for (name, v) in nonneg {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(format!("screw {name} = {v} must be >= 0"));
            }
        }
        Ok(())
    }

    /// Axial travel per radian of twist (m/rad).
    pub fn lead(&self) -> f64 {
        self.pitch / (2.0 * PI)
    }

    /// The flank height under a stud at twist `theta` and height `h` (m above flush), if a
    /// flank is within `p/2` above it or anywhere below it (the highest such).
    pub fn flank(&self, h: f64, theta: f64) -> Option<f64> {
        let top = 2.0 * PI * self.turns;
        let mut best: Option<f64> = None;
        for n in -1..=(self.turns.ceil() as i64 + 1) {
            let psi = theta + 2.0 * PI * n as f64;
            if !(0.0..=top).contains(&psi) {
                continue;
            }
            let s = self.lead() * psi;
            if s <= h + self.pitch / 2.0 && best.is_none_or(|b| s > b) {
                best = Some(s);
            }
        }
        best
    }
}

/// Kinematics of a rigid part for the coupling: pose and velocity (world frame; `vel` of the
/// frame origin, `omega` the angular velocity).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PartState {
    /// Frame origin (m).
    pub pos: Vector3<f64>,
    /// Orientation.
    pub rot: UnitQuaternion<f64>,
    /// Velocity of the frame origin (m/s).
    pub vel: Vector3<f64>,
    /// Angular velocity (rad/s).
    pub omega: Vector3<f64>,
}

/// Where a stud stands in one hole (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThreadState {
    /// Which hole (index into [`HOLES`]).
    pub hole: usize,
    /// Height of the leg frame above flush along the hole axis (m).
    pub h: f64,
    /// Twist about the hole axis (rad, (−π, π]).
    pub theta: f64,
    /// Rates of `h` and `theta` relative to the plate (m/s, rad/s).
    pub h_dot: f64,
    /// Twist rate (rad/s).
    pub theta_dot: f64,
    /// Distance of the stud tip from the hole axis (m).
    pub radial: f64,
    /// Tilt of the leg axis from the hole axis (rad).
    pub tilt: f64,
    /// Depth of the stud tip below the plate's top surface (m; negative above it).
    pub depth: f64,
}

/// The stud's coordinates in hole `hole` of the plate.
pub fn thread_state(plate: &PartState, leg: &PartState, hole: usize) -> ThreadState {
    let [hx, hy] = HOLES[hole];
    let rp = plate.rot;
    let axis = rp * Vector3::z();
    let origin = plate.pos + rp * Vector3::new(hx, hy, PLATE_HALF_THICKNESS);
    let rel = rp.inverse() * (leg.pos - origin);
    let rel_rot = rp.inverse() * leg.rot;
    let m = rel_rot.to_rotation_matrix();
    let m = m.matrix();
    let leg_axis = Vector3::new(m[(0, 2)], m[(1, 2)], m[(2, 2)]);
    let tip = rel - leg_axis * LEG_TIP;
    let theta = (m[(1, 0)] - m[(0, 1)]).atan2(m[(0, 0)] + m[(1, 1)]);
    // Velocity of the leg origin relative to the plate's material point there.
    let v_rel = leg.vel - (plate.vel + plate.omega.cross(&(leg.pos - plate.pos)));
    let w_rel = leg.omega - plate.omega;
    ThreadState {
        hole,
        h: rel.z - LEG_HALF_LENGTH,
        theta,
        h_dot: v_rel.dot(&axis),
        theta_dot: w_rel.dot(&axis),
        radial: tip.x.hypot(tip.y),
        tilt: leg_axis.z.clamp(-1.0, 1.0).acos(),
        depth: -tip.z,
    }
}

/// The thread's wrench: force and torque (world frame, N and N·m) on the leg about its frame
/// origin; the plate takes the opposite force at the same point.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ThreadWrench {
    /// Force on the leg (N).
    pub force: Vector3<f64>,
    /// Torque on the leg (N·m).
    pub torque: Vector3<f64>,
}

/// Whether the thread acts on a stud at `s`.
pub fn engaged(cfg: &ScrewConfig, s: &ThreadState) -> bool {
    cfg.enabled && s.depth > 0.0 && s.radial < cfg.engage_radius && s.tilt < cfg.engage_tilt
}

/// The crests' centring wrench on an engaged stud (about the leg frame origin, world frame):
/// lateral springs and dampers at the stud tip and where the leg axis crosses the plate's top
/// surface, pulling both onto the hole axis (they also stand the leg up).
pub fn centring_wrench(
    cfg: &ScrewConfig,
    s: &ThreadState,
    plate: &PartState,
    leg: &PartState,
) -> ThreadWrench {
    if !engaged(cfg, s) || cfg.centring == 0.0 {
        return ThreadWrench::default();
    }
    let [hx, hy] = HOLES[s.hole];
    let rp = plate.rot;
    let n = rp * Vector3::z();
    let origin = plate.pos + rp * Vector3::new(hx, hy, PLATE_HALF_THICKNESS);
    let axis = leg.rot * Vector3::z();
    let mut w = ThreadWrench::default();
    // Points on the leg axis: the tip, and the crossing of the surface plane.
    let cross = (origin - leg.pos).dot(&n) / axis.dot(&n).max(0.5);
    for along in [-LEG_TIP, cross] {
        let r = axis * along;
        let p = leg.pos + r;
        let off = p - origin;
        let lateral = off - n * off.dot(&n);
        let v = leg.vel + leg.omega.cross(&r) - (plate.vel + plate.omega.cross(&(p - plate.pos)));
        let v_lat = v - n * v.dot(&n);
        let f = -lateral * cfg.centring - v_lat * cfg.centring_damping;
        w.force += f;
        w.torque += r.cross(&f);
    }
    w
}

/// The coupling's wrench for a stud at `s` in a plate oriented `plate_rot` (zero when the thread
/// is not engaged; see the module docs).
pub fn thread_wrench(
    cfg: &ScrewConfig,
    s: &ThreadState,
    plate_rot: &UnitQuaternion<f64>,
) -> ThreadWrench {
    if !engaged(cfg, s) {
        return ThreadWrench::default();
    }
    let axis = plate_rot * Vector3::z();
    let lead = cfg.lead();
    let mut axial = 0.0;
    let mut twist = 0.0;
    if s.h < cfg.pitch / 4.0 && s.theta < 0.0 {
        // Past the thread's end: jam.
        twist = -cfg.stop_stiffness * s.theta - cfg.stop_damping * s.theta_dot;
    } else if let Some(flank) = cfg.flank(s.h, s.theta) {
        let delta = flank - s.h;
        let delta_dot = lead * s.theta_dot - s.h_dot;
        // The ridge above exists once the stud has been screwed a turn below the thread's start.
        let ridge_above = flank + cfg.pitch <= cfg.lead() * 2.0 * PI * cfg.turns + 1e-12;
        let lift = -delta - cfg.play;
        if delta > 0.0 {
            axial = (cfg.stiffness * delta + cfg.damping * delta_dot).max(0.0);
        } else if ridge_above && lift > 0.0 {
            axial = (-cfg.stiffness * lift + cfg.damping * delta_dot).min(0.0);
        }
        twist = -axial * lead;
    }
    ThreadWrench {
        force: axis * axial,
        torque: axis * twist,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flanks_follow_the_helix_and_end_at_the_thread_top() {
        let c = ScrewConfig::default();
        let p = c.pitch;
        // Twist 0: flush and one pitch up; a stud 1.2 pitches up rests on the one-pitch flank.
        assert!((c.flank(1.2 * p, 0.0).unwrap() - p).abs() < 1e-12);
        // Pushed 0.4 p below it, still the same flank; 0.6 p below, the next one down.
        assert!((c.flank(0.6 * p, 0.0).unwrap() - p).abs() < 1e-12);
        assert!(c.flank(0.4 * p, 0.0).unwrap().abs() < 1e-12);
        // Half a turn counter-clockwise: the flank is half a pitch higher.
        assert!((c.flank(2.0 * p, PI - 1e-9).unwrap() - 1.5 * p).abs() < 1e-6);
        // Above the thread's start at twist −π/2: its top flank is 0.75 p.
        assert!((c.flank(0.1, -PI / 2.0).unwrap() - 0.75 * p).abs() < 1e-12);
    }

    #[test]
    fn the_wrench_pushes_up_and_turns_clockwise_and_the_end_jams() {
        let c = ScrewConfig::default();
        let mut s = ThreadState {
            hole: 0,
            h: c.pitch - 0.0005,
            theta: 0.0,
            h_dot: 0.0,
            theta_dot: 0.0,
            radial: 0.0,
            tilt: 0.0,
            depth: 0.015,
        };
        let q = UnitQuaternion::identity();
        let w = thread_wrench(&c, &s, &q);
        assert!((w.force.z - c.stiffness * 0.0005).abs() < 1e-9);
        assert!((w.torque.z + w.force.z * c.lead()).abs() < 1e-12);
        s.h = 0.0;
        s.theta = -0.1;
        let w = thread_wrench(&c, &s, &q);
        assert!(w.force.z == 0.0 && (w.torque.z - 0.2).abs() < 1e-12);
        s.radial = 0.01;
        assert_eq!(thread_wrench(&c, &s, &q), ThreadWrench::default());
    }
}
