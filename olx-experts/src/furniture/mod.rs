//! The Markovian scripted expert of FurnitureSimOneLeg: FurnitureBench's table-top
//! pre-assembly and leg state machines (`table_top.py`, `leg.py`), re-derived for this model's
//! frames and primitives, with the state recomputed at every step from the newest observation
//! through hysteresis bands (FurnitureBench's "2-Markovian" expert also reads the previous
//! frame, for a leg-velocity "stuck" test; this one needs no previous frame and keeps no other
//! memory, so re-creating it from the last two frames of any history gives the same action).
//!
//! **Reading** ([`OneLegView`], from `proprio` and `privileged`): tool (`tcp`) pose, finger
//! width `w`, leg and plate poses; from them the leg's axis, stud tip and top, the target hole
//! (`hole_pp`, the one the fixture's corner holds) and the stud's [`ThreadState`] in it.
//! - *grasped* = 0.020 < w < 0.0355 (FurnitureBench's 2·half_width − 0.010 … + 0.0055) and the
//!   leg's body between the pads (the band alone is crossed by fingers closing on nothing);
//! - *in hole* = stud tip more than 2 mm below the plate surface within 4 mm of the hole axis;
//! - *plate seated* = plate centre within 4 mm of its corner pose along x and y (1.5 mm while
//!   a push is under way: hysteresis on the tool's position).
//!
//! **Pre-assembly** (the plate not seated, the leg on the table; gripper closed: the closed
//! fingers are the pusher). FurnitureBench closes the gripper at the plate's near side and
//! pushes it into the fixture's corner in one move; here two pushes: along +x into the front
//! wall, then along +y into the side wall, each at a point off the edge's middle by
//! 0.15 m/rad × the plate's yaw (at most 2.5 cm), so the push also squares the plate to the
//! wall. Per push: `TopApproach` (above a point 2.5 cm behind the edge, 5.5 cm high),
//! `TopDescend` (to 1.2 cm), `TopPush` (drive the edge to its seat plus 1 cm), `TopLift`.
//!
//! **Leg**:
//! | phase | when | target | gripper |
//! |---|---|---|---|
//! | `ReachLegXy` | on the table, not grasped | 8 cm above the leg centre; tool x along the leg, pitched back 45° | open |
//! | `ReachLegZ` | over the leg (4 mm; 8 mm once below 6 cm) | 2 mm above the leg's axis | open |
//! | `PickLeg` | tool within 4 mm of the grasp height | hold | close |
//! | `Retreat` | low with the fingers closed on nothing, or low and off the leg | straight up | open |
//! | `LiftLeg` | grasped, leg lying, near the table | straight up to 15 cm | close |
//! | `CarryLeg` | grasped, not aligned over the hole | turn the leg frame onto the plate's (upright, yaw-aligned; in place while low), then the tip 8 cm, then 1.5 cm above the hole | close |
//! | `InsertLeg` | grasped, aligned (3°), tip within 1.5 mm of the hole axis (3 mm once low) | tip 17 mm below the surface | close |
//! | `InsertRelease` | grasped in the hole, stud more than 9 mm in | hold | open |
//! | `BackOff` | in the hole, not grasped, tool still pitched, near the leg | 6 cm back along the tool axis | open |
//! | `PreScrew` | in the hole, not grasped | 1.5 cm above the leg top (5 cm while pitched), top-down, turning counter-clockwise to the face-aligned yaw in (10°, 100°] | open |
//! | `ScrewDescend` | over the leg at the grasp yaw | 1.5 cm below the leg top | open |
//! | `ScrewGrasp` | at the grasp height | hold | close |
//! | `Screw` | grasped in the hole, top-down, tool yaw above −86° | turn clockwise (−20° per step), press 3 mm | close |
//! | `ScrewRelease` | grasped, tool yaw at most −86° | hold | open |
//! | `LiftOff` | not grasped, fingers around the leg top at another yaw | 1.5 cm above the leg top | open |
//!
//! The grasp pitch makes the leg hang 45° off the tool's axis, so turning it upright pitches
//! the tool forward 45° (FurnitureBench grasps pitched by 25.7° and inserts with the tool
//! pitched too). The screw's yaw window (−86° … 100°) keeps joint 7 inside its range; each
//! cycle turns the leg by about half a turn, as FurnitureBench's `screw` state does (π → −0.1).
//! An inserted leg lands one pitch above flush (it is inserted yaw-aligned), so two cycles
//! seat it.
//!
//! Deviations from FurnitureBench, each for this model: absolute targets instead of the
//! april-frame height quirks; no "stuck" test on the leg velocity (the insertion is aligned
//! within 1.5 mm before descending, and a stud that misses stays out of the hole, where
//! `CarryLeg` re-aligns it); the two-push pre-assembly; grasp and insertion pitches.
//!
//! **Action** (the env's 10-D action): position part `2·(target − tcp)` scaled so its largest
//! component is at most 2.5 cm (FurnitureBench's `scale_scripted_action`); rotation the rot6d
//! of `R_tcpᵀ·R_target` with the angle clipped to 20°; gripper +1 close, −1 open. Clean (no
//! noise): a deterministic function of the newest observation.
//!
//! Over seeds 0–199 it screws the leg home in all 200 episodes, in 575 steps on average (time
//! limit 700; `examples/furniture_expert.rs`). The clipped actions and FurnitureBench's OSC
//! gains bound the tool to about 6 mm and 3–4° per 0.05 s step, so most of an episode is
//! travel and turning.

pub mod non_markovian;

pub use non_markovian::{NonMarkovianOneLegConfig, NonMarkovianOneLegExpert};

use crate::expert::Expert;
use olx_core::control::nalgebra::{Quaternion, UnitQuaternion, Vector3};
use olx_core::env::Observation;
use olx_tasks::furniture::rot6d;
use olx_tasks::furniture::screw::{thread_state, PartState, ThreadState};
use olx_tasks::furniture::task::{
    hole_position, LEG_HALF_LENGTH, LEG_HALF_WIDTH, LEG_TIP, PLATE_HALF, PLATE_SEATED, TARGET_HOLE,
};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// The phases of the two state machines (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum OneLegPhase {
    /// Fly above the approach point behind the plate edge to push.
    TopApproach,
    /// Lower the closed fingers behind the edge.
    TopDescend,
    /// Push the plate toward its seat.
    TopPush,
    /// Lift off (the tool is low but not behind the edge to push).
    TopLift,
    /// Fly above the lying leg.
    ReachLegXy,
    /// Descend to the leg.
    ReachLegZ,
    /// Close on the leg.
    PickLeg,
    /// Fingers closed on nothing: rise with the gripper open.
    Retreat,
    /// Lift the grasped leg.
    LiftLeg,
    /// Turn the leg upright and carry its tip above the hole.
    CarryLeg,
    /// Lower the stud into the hole.
    InsertLeg,
    /// Let go of the inserted leg.
    InsertRelease,
    /// Pull the open gripper back off the inserted leg.
    BackOff,
    /// Move above the leg top, top-down at the grasp yaw.
    PreScrew,
    /// Lower the open fingers around the leg top.
    ScrewDescend,
    /// Close on the leg top.
    ScrewGrasp,
    /// Turn the leg clockwise.
    Screw,
    /// Open after a turn.
    ScrewRelease,
    /// Rise off the leg top after a turn.
    LiftOff,
}

/// Thresholds, heights and gains of the expert (m, rad). `Default` = the module docs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct OneLegExpertConfig {
    /// Pitch of the tool when grasping the lying leg (rad).
    pub grasp_tilt: f64,
    /// Height of the grasp above the lying leg's axis (m).
    pub grasp_above_axis: f64,
    /// Grasped: width in this open interval (FurnitureBench's 0.020–0.0355).
    pub grasp_width: [f64; 2],
    /// Gain on the position error before the 2.5 cm scaling.
    pub pos_gain: f64,
    /// Largest position component of an action (m).
    pub max_pos: f64,
    /// Largest rotation of an action (rad).
    pub max_rot: f64,
    /// Seated plate tolerance per axis (m), and the tighter one while pushing.
    pub seat_tol: [f64; 2],
    /// Travel height of the tool over the parts (m).
    pub hover_z: f64,
    /// Travel height of the closed fingers between the pushes (m).
    pub push_hover_z: f64,
    /// Height of the tool while pushing (m).
    pub push_z: f64,
    /// Carry height after the lift (m).
    pub carry_z: f64,
    /// Height of the stud tip above the hole while carrying the leg over (m).
    pub carry_clearance: f64,
    /// Alignment of the stud tip over the hole to start and to keep inserting (m).
    pub insert_tol: [f64; 2],
    /// Target depth of the stud tip below the surface while inserting (m).
    pub insert_depth: f64,
    /// Depth at which the leg is released (m).
    pub release_depth: f64,
    /// Grasp height below the leg top for screwing (m).
    pub screw_grasp_below_top: f64,
    /// Upper end of the tool-yaw window of the screw grasp (rad): grasps at yaws in
    /// `(hi − π/2, hi]`, turns down to `hi − π − margin`.
    pub screw_yaw_hi: f64,
    /// Margin below `hi − π` where a turn stops (rad).
    pub screw_yaw_margin: f64,
    /// Rotation commanded per screw step (rad).
    pub screw_step: f64,
}

impl Default for OneLegExpertConfig {
    fn default() -> Self {
        Self {
            grasp_tilt: PI / 4.0,
            grasp_above_axis: 0.002,
            grasp_width: [0.020, 0.0355],
            pos_gain: 2.0,
            max_pos: 0.025,
            max_rot: 20f64.to_radians(),
            seat_tol: [0.004, 0.0015],
            hover_z: 0.08,
            push_hover_z: 0.055,
            push_z: 0.012,
            carry_z: 0.15,
            carry_clearance: 0.08,
            insert_tol: [0.0015, 0.003],
            insert_depth: 0.017,
            release_depth: 0.009,
            screw_grasp_below_top: 0.015,
            screw_yaw_hi: 100f64.to_radians(),
            screw_yaw_margin: 0.1,
            screw_step: 20f64.to_radians(),
        }
    }
}

/// What the expert reads from one FurnitureSimOneLeg observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OneLegView {
    /// Tool position (m, world).
    pub tcp: Vector3<f64>,
    /// Tool orientation.
    pub rot: UnitQuaternion<f64>,
    /// Finger width (m).
    pub width: f64,
    /// Leg frame position (m) and orientation.
    pub leg: (Vector3<f64>, UnitQuaternion<f64>),
    /// Plate frame position (m) and orientation.
    pub plate: (Vector3<f64>, UnitQuaternion<f64>),
    /// Target hole on the plate surface (m, world).
    pub hole: Vector3<f64>,
    /// The stud in the target hole (velocities zero: not observed).
    pub thread: ThreadState,
}

impl OneLegView {
    /// Reads an observation (`proprio` 16, `privileged` 14; see [`olx_tasks::furniture`]);
    /// `None` if either is shorter, holds a NaN or a degenerate rotation.
    pub fn of(obs: &Observation) -> Option<OneLegView> {
        let (p, s) = (&obs.proprio, &obs.privileged);
        if p.len() < 16 || s.len() < 14 || p.iter().chain(s).any(|v| !v.is_finite()) {
            return None;
        }
        let rot = rot6d::from_rot6d(&p[3..9]).ok()?;
        let q = |i: usize| {
            let q = Quaternion::new(s[i], s[i + 1], s[i + 2], s[i + 3]);
            (q.norm() > 0.0).then(|| UnitQuaternion::from_quaternion(q))
        };
        let leg = (Vector3::new(s[0], s[1], s[2]), q(3)?);
        let plate = (Vector3::new(s[7], s[8], s[9]), q(10)?);
        let part = |(pos, rot): (Vector3<f64>, UnitQuaternion<f64>)| PartState {
            pos,
            rot,
            vel: Vector3::zeros(),
            omega: Vector3::zeros(),
        };
        let pp = (plate.0.into(), [plate.1.w, plate.1.i, plate.1.j, plate.1.k]);
        Some(OneLegView {
            tcp: Vector3::new(p[0], p[1], p[2]),
            rot,
            width: p[15],
            leg,
            plate,
            hole: Vector3::from(hole_position(&pp, TARGET_HOLE)),
            thread: thread_state(&part(plate), &part(leg), TARGET_HOLE),
        })
    }

    /// The leg's axis (toward its top, world).
    pub fn leg_axis(&self) -> Vector3<f64> {
        self.leg.1 * Vector3::z()
    }

    /// The stud tip (m, world).
    pub fn tip(&self) -> Vector3<f64> {
        self.leg.0 - self.leg_axis() * LEG_TIP
    }

    /// The top of the leg (m, world).
    pub fn top(&self) -> Vector3<f64> {
        self.leg.0 + self.leg_axis() * LEG_HALF_LENGTH
    }

    /// The tool's yaw (rad) of its x axis.
    pub fn tool_yaw(&self) -> f64 {
        let x = self.rot * Vector3::x();
        x.y.atan2(x.x)
    }

    /// The angle between the tool's z axis and world −z (rad).
    pub fn tool_tilt(&self) -> f64 {
        (-(self.rot * Vector3::z()).z).clamp(-1.0, 1.0).acos()
    }
}

/// A target of the state machines: tool pose and gripper (+1 close, −1 open).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OneLegTarget {
    /// The phase that chose it.
    pub phase: OneLegPhase,
    /// Target tool position (m, world).
    pub pos: Vector3<f64>,
    /// Target tool orientation.
    pub rot: UnitQuaternion<f64>,
    /// Gripper: +1 close, −1 open.
    pub gripper: f64,
}

/// The top-down tool orientation with its x axis at `yaw` (rad): `Rz(yaw)·Rx(π)`.
pub fn top_down(yaw: f64) -> UnitQuaternion<f64> {
    let (s, c) = (yaw / 2.0).sin_cos();
    UnitQuaternion::from_quaternion(Quaternion::new(0.0, c, s, 0.0))
}

/// `a` shifted by whole periods into `(hi − period, hi]`.
fn wrap_below(a: f64, hi: f64, period: f64) -> f64 {
    hi - (hi - a).rem_euclid(period)
}

/// The Markovian FurnitureSimOneLeg expert (see the module docs).
#[derive(Debug, Clone, Default)]
pub struct MarkovianOneLegExpert {
    cfg: OneLegExpertConfig,
}

impl MarkovianOneLegExpert {
    /// The expert with the default thresholds.
    pub fn new() -> Self {
        Self::with_config(OneLegExpertConfig::default())
    }

    /// An expert with explicit thresholds.
    pub fn with_config(cfg: OneLegExpertConfig) -> Self {
        Self { cfg }
    }

    /// The config.
    pub fn config(&self) -> &OneLegExpertConfig {
        &self.cfg
    }

    fn grasped(&self, v: &OneLegView) -> bool {
        // The width band alone is also crossed by fingers opening or closing on nothing: the
        // leg's body must be between the pads too.
        let d = v.tcp - v.leg.0;
        let along = d.dot(&v.leg_axis());
        let across = (d - v.leg_axis() * along).norm();
        v.width > self.cfg.grasp_width[0]
            && v.width < self.cfg.grasp_width[1]
            && across < LEG_HALF_WIDTH + 0.003
            && along.abs() < LEG_HALF_LENGTH + 0.005
    }

    fn in_hole(v: &OneLegView) -> bool {
        v.thread.depth > 0.002 && v.thread.radial < 0.004
    }

    /// The tool yaw of the screw grasp: the leg's face-aligned yaw in `(hi − π/2, hi]`.
    pub fn screw_grasp_yaw(&self, v: &OneLegView) -> f64 {
        let x = v.leg.1 * Vector3::x();
        wrap_below(x.y.atan2(x.x), self.cfg.screw_yaw_hi, PI / 2.0)
    }

    /// The tool yaw in the screw window `(hi − 2π, hi]`.
    fn window_yaw(&self, v: &OneLegView) -> f64 {
        wrap_below(v.tool_yaw(), self.cfg.screw_yaw_hi, 2.0 * PI)
    }

    /// The plate's push still needed, as `(direction, pushing)`: `Some(0)` along +x, `Some(1)`
    /// along +y, `None` when seated.
    fn push_axis(&self, v: &OneLegView) -> Option<usize> {
        let c = &self.cfg;
        let e = [PLATE_SEATED[0] - v.plate.0.x, PLATE_SEATED[1] - v.plate.0.y];
        let low = v.tcp.z < c.push_z + 0.01;
        // Hysteresis: while the tool is low behind an edge, finish that push to the tight band.
        let pushing = |k: usize| {
            let edge = v.plate.0[k] - PLATE_HALF;
            low && v.tcp[k] < edge && v.tcp[k] > edge - 0.03
        };
        (0..2).find(|&k| {
            e[k] > if pushing(k) {
                c.seat_tol[1]
            } else {
                c.seat_tol[0]
            }
        })
    }

    /// The phase for the observation `v` (see the module docs).
    pub fn phase(&self, v: &OneLegView) -> OneLegPhase {
        use OneLegPhase::*;
        let c = &self.cfg;
        let grasped = self.grasped(v);
        let in_hole = Self::in_hole(v);
        if in_hole {
            let top_down_tool = v.tool_tilt() < 0.4;
            if grasped {
                if !top_down_tool {
                    return if v.thread.depth > c.release_depth {
                        InsertRelease
                    } else {
                        InsertLeg
                    };
                }
                let stop = c.screw_yaw_hi - PI - c.screw_yaw_margin;
                return if self.window_yaw(v) > stop {
                    Screw
                } else {
                    ScrewRelease
                };
            }
            let top = v.top();
            let d_axis = (v.tcp.xy() - top.xy()).norm();
            if !top_down_tool {
                let clear = d_axis > 0.045 || v.tcp.z > top.z + 0.04;
                return if clear { PreScrew } else { BackOff };
            }
            let yaw_err = (self.window_yaw(v) - self.screw_grasp_yaw(v)).abs();
            let yaw_ok = !(0.08..=2.0 * PI - 0.08).contains(&yaw_err);
            let grasp_z = top.z - c.screw_grasp_below_top;
            if !yaw_ok {
                return if v.tcp.z < top.z + 0.01 && d_axis < 0.03 {
                    LiftOff
                } else {
                    PreScrew
                };
            }
            if d_axis < 0.003 || (v.tcp.z < top.z && d_axis < 0.006) {
                return if (v.tcp.z - grasp_z).abs() < 0.004 {
                    ScrewGrasp
                } else {
                    ScrewDescend
                };
            }
            return PreScrew;
        }
        if grasped {
            let upright = v.leg_axis().z > 0.7;
            if !upright && v.leg.0.z < 0.05 && v.tcp.z < c.carry_z - 0.01 {
                return LiftLeg;
            }
            let off = (v.tip().xy() - v.hole.xy()).norm();
            let aligned = self.leg_alignment(v).angle() < 0.05;
            let near = v.tip().z < v.hole.z + 0.02;
            let tol = if near {
                c.insert_tol[1]
            } else {
                c.insert_tol[0]
            };
            return if aligned && off < tol {
                InsertLeg
            } else {
                CarryLeg
            };
        }
        if self.push_axis(v).is_some() {
            return self.push_phase(v);
        }
        let leg = v.leg.0;
        let z_grasp = leg.z + c.grasp_above_axis;
        if v.tcp.z < z_grasp + 0.004 && v.width < 0.015 {
            return Retreat;
        }
        let d = (v.tcp.xy() - leg.xy()).norm();
        let xy_tol = if v.tcp.z < 0.06 { 0.008 } else { 0.004 };
        let ori_ok = v.rot.angle_to(&self.leg_grasp_rot(v)) < 0.15;
        if d > xy_tol || !ori_ok {
            return if v.tcp.z < 0.05 && d > xy_tol {
                Retreat
            } else {
                ReachLegXy
            };
        }
        if (v.tcp.z - z_grasp).abs() < 0.004 {
            PickLeg
        } else {
            ReachLegZ
        }
    }

    fn push_phase(&self, v: &OneLegView) -> OneLegPhase {
        use OneLegPhase::*;
        let c = &self.cfg;
        let Some(k) = self.push_axis(v) else {
            return TopLift;
        };
        let (a, l) = (k, 1 - k);
        let edge = v.plate.0[a] - PLATE_HALF;
        let lateral = self.push_lateral(v, k);
        let low = v.tcp.z < c.push_z + 0.01;
        let behind = v.tcp[a] < edge && v.tcp[a] > edge - 0.035;
        // Wide band once pushing: the push point moves along the edge as the plate squares up.
        let in_line = (v.tcp[l] - lateral).abs() < 0.025;
        let approach = edge - 0.025;
        let at_approach = (v.tcp[a] - approach).abs() < 0.006 && (v.tcp[l] - lateral).abs() < 0.006;
        if low && behind && in_line {
            TopPush
        } else if at_approach {
            TopDescend
        } else if v.tcp.z < c.push_hover_z - 0.01 {
            TopLift
        } else {
            TopApproach
        }
    }

    /// Where along the edge the push of axis `k` acts (world coordinate across the push): off
    /// the edge's middle by an amount that grows with the plate's yaw, on the side whose push
    /// turns the plate square to the wall it is pushed against.
    fn push_lateral(&self, v: &OneLegView, k: usize) -> f64 {
        let x = v.plate.1 * Vector3::x();
        // The plate is square: its yaw modulo a quarter turn.
        let yaw = wrap_below(x.y.atan2(x.x), PI / 4.0, PI / 2.0);
        let offset = (0.15 * yaw).clamp(-0.025, 0.025);
        if k == 0 {
            v.plate.0.y + offset
        } else {
            v.plate.0.x - offset
        }
    }

    /// The rotation that turns the leg frame onto the plate's (upright, yaw-aligned).
    fn leg_alignment(&self, v: &OneLegView) -> UnitQuaternion<f64> {
        v.plate.1 * v.leg.1.inverse()
    }

    /// The grasp of the lying leg: tool x along the leg's axis (toward its top), the tool
    /// pitched back by [`OneLegExpertConfig::grasp_tilt`] about the horizontal normal of the
    /// leg, so that turning the leg upright pitches it forward by `π/2 − tilt` (FurnitureBench
    /// grasps tilted too, by 25.7°).
    fn leg_grasp_rot(&self, v: &OneLegView) -> UnitQuaternion<f64> {
        let u = v.leg_axis();
        let yaw = wrap_below(u.y.atan2(u.x), PI, 2.0 * PI);
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), self.cfg.grasp_tilt)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI)
    }

    /// The clean target of `phase` for the observation `v`.
    pub fn target_for(&self, phase: OneLegPhase, v: &OneLegView) -> OneLegTarget {
        use OneLegPhase::*;
        let c = &self.cfg;
        let t = v.tcp;
        let keep = v.rot;
        let at = |x: f64, y: f64, z: f64| Vector3::new(x, y, z);
        let push_rot = top_down(0.0);
        let (pos, rot, gripper) = match phase {
            TopApproach | TopDescend | TopPush => {
                let k = self.push_axis(v).unwrap_or(0);
                let (a, l) = (k, 1 - k);
                let lateral = self.push_lateral(v, k);
                let edge = v.plate.0[a] - PLATE_HALF;
                let mut p = Vector3::zeros();
                p[l] = lateral;
                match phase {
                    TopApproach => {
                        p[a] = edge - 0.025;
                        p.z = c.push_hover_z;
                    }
                    TopDescend => {
                        p[a] = edge - 0.025;
                        p.z = c.push_z;
                    }
                    _ => {
                        // Drive the edge to its seat plus 1 cm; the +y push also presses +x.
                        p[a] = PLATE_SEATED[a] - PLATE_HALF - 0.01 + 0.01;
                        if k == 1 {
                            p[l] = lateral + 0.005;
                        }
                        p.z = c.push_z;
                    }
                }
                (p, push_rot, 1.0)
            }
            TopLift => (at(t.x, t.y, c.push_hover_z), push_rot, 1.0),
            ReachLegXy => (
                at(v.leg.0.x, v.leg.0.y, c.hover_z),
                self.leg_grasp_rot(v),
                -1.0,
            ),
            ReachLegZ => (
                at(v.leg.0.x, v.leg.0.y, v.leg.0.z + c.grasp_above_axis),
                self.leg_grasp_rot(v),
                -1.0,
            ),
            PickLeg => (
                at(v.leg.0.x, v.leg.0.y, v.leg.0.z + c.grasp_above_axis),
                self.leg_grasp_rot(v),
                1.0,
            ),
            Retreat => (at(t.x, t.y, c.hover_z), keep, -1.0),
            LiftLeg => (at(t.x, t.y, c.carry_z), keep, 1.0),
            CarryLeg | InsertLeg => {
                let align = self.leg_alignment(v);
                let tip_after = t + align * (v.tip() - t);
                let n = v.plate.1 * Vector3::z();
                // High until over the hole and upright, so the hanging leg clears the plate.
                let over = (v.tip().xy() - v.hole.xy()).norm() < 0.02 && align.angle() < 0.2;
                // Turn the leg upright while still low and near where it was lifted, then carry
                // it over (turning and carrying at once from low down swings the leg into the
                // plate).
                if phase == CarryLeg && align.angle() > 0.3 && v.tcp.z < c.carry_z - 0.03 {
                    return OneLegTarget {
                        phase,
                        pos: at(t.x, t.y, c.carry_z),
                        rot: align * v.rot,
                        gripper: 1.0,
                    };
                }
                let goal = match phase {
                    CarryLeg if !over => v.hole + n * c.carry_clearance,
                    CarryLeg => v.hole + n * 0.015,
                    _ => v.hole - n * c.insert_depth,
                };
                (t + (goal - tip_after), align * v.rot, 1.0)
            }
            InsertRelease => (t, keep, -1.0),
            BackOff => (t - (v.rot * Vector3::z()) * 0.06, keep, -1.0),
            PreScrew => {
                let top = v.top();
                let z = if v.tool_tilt() > 0.4 { 0.05 } else { 0.015 };
                // Turn counter-clockwise toward the grasp yaw, at most 1 rad ahead, so the
                // rotation never takes the short way through the far end of the window.
                let yaw = self.window_yaw(v);
                let to = yaw + (self.screw_grasp_yaw(v) - yaw).clamp(-1.0, 1.0);
                (at(top.x, top.y, top.z + z), top_down(to), -1.0)
            }
            ScrewDescend | ScrewGrasp => {
                let top = v.top();
                (
                    at(top.x, top.y, top.z - c.screw_grasp_below_top),
                    top_down(self.screw_grasp_yaw(v)),
                    if phase == ScrewGrasp { 1.0 } else { -1.0 },
                )
            }
            Screw => {
                let top = v.top();
                let yaw = self.window_yaw(v) - c.screw_step;
                // Press a little (FurnitureBench holds a fixed screw height below the grasp).
                (
                    at(top.x, top.y, top.z - c.screw_grasp_below_top - 0.003),
                    top_down(yaw),
                    1.0,
                )
            }
            ScrewRelease => (t, keep, -1.0),
            LiftOff => {
                let top = v.top();
                (at(t.x, t.y, top.z + 0.015), keep, -1.0)
            }
        };
        OneLegTarget {
            phase,
            pos,
            rot,
            gripper,
        }
    }

    /// The clean target for the observation `v`.
    pub fn target(&self, v: &OneLegView) -> OneLegTarget {
        self.target_for(self.phase(v), v)
    }

    /// The action toward `target` from the tool pose in `v` (module docs).
    pub fn action_toward(&self, v: &OneLegView, target: &OneLegTarget) -> Vec<f64> {
        let c = &self.cfg;
        let mut dp = (target.pos - v.tcp) * c.pos_gain;
        let m = dp.amax();
        if m > c.max_pos {
            // Clamped as well as scaled: the scaling can round a hair past the bound.
            dp = (dp * (c.max_pos / m)).map(|x| x.clamp(-c.max_pos, c.max_pos));
        }
        let mut rv = (v.rot.inverse() * target.rot).scaled_axis();
        let angle = rv.norm();
        if angle > c.max_rot {
            rv *= c.max_rot / angle;
        }
        let r6 = rot6d::to_rot6d(&UnitQuaternion::from_scaled_axis(rv));
        let mut a = vec![dp.x, dp.y, dp.z];
        a.extend_from_slice(&r6);
        a.push(target.gripper);
        a
    }

    /// The action for the newest observation; an unreadable one yields
    /// [`Self::fallback_action`].
    pub fn action(&self, obs: &Observation) -> Vec<f64> {
        match OneLegView::of(obs) {
            Some(v) => self.action_toward(&v, &self.target(&v)),
            None => Self::fallback_action(),
        }
    }

    /// Stand still with the gripper open (empty history or unreadable observation).
    pub fn fallback_action() -> Vec<f64> {
        vec![0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0]
    }
}

impl Expert for MarkovianOneLegExpert {
    fn act(&mut self, obs_history: &[Observation]) -> Vec<f64> {
        match obs_history.last() {
            Some(obs) => self.action(obs),
            None => Self::fallback_action(),
        }
    }

    fn reset(&mut self, _seed: u64) {}

    /// The phase of the newest observation ([`MarkovianOneLegExpert::phase`]).
    fn state_label(&self, obs_history: &[Observation]) -> Option<String> {
        let v = OneLegView::of(obs_history.last()?)?;
        Some(format!("{:?}", self.phase(&v)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_below_lands_in_the_window() {
        let hi = 100f64.to_radians();
        for a in [-7.0, -1.0, 0.0, 1.7, 2.0, 9.0] {
            let w = wrap_below(a, hi, PI / 2.0);
            assert!(w <= hi + 1e-12 && w > hi - PI / 2.0, "{a} -> {w}");
            let k = (a - w) / (PI / 2.0);
            assert!((k - k.round()).abs() < 1e-9);
        }
    }

    #[test]
    fn top_down_points_the_tool_down_at_its_yaw() {
        for yaw in [-1.5, 0.0, 0.7, 3.0] {
            let r = top_down(yaw);
            assert!(((r * Vector3::z()).z + 1.0).abs() < 1e-12);
            let x = r * Vector3::x();
            assert!((x.y.atan2(x.x) - yaw).abs() < 1e-12);
        }
    }
}
