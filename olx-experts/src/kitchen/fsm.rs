//! The subtask state machines: each phase and its end-effector command as a function of one
//! [`Scene`] (no memory; hysteresis comes from the state's own bands).
//!
//! Frames: every subtask is approached along world +y (the robot faces +y), in the approach
//! orientation [`approach_rotation`] (tool z along world +y, fingers opening along world x, as
//! the original's home orientation; for the kettle yawed by −0.4 rad). `depth` =
//! (ee − handle)·ŷ, `lateral` = the distance in the xz plane. The phases, by the subtask's
//! *progress* `p` ([`progress`]: its joint, signed so that doing the task increases it), the
//! finger gap `w` and the end effector's offset from the handle:
//!
//! | phase | when | target | fingers |
//! |---|---|---|---|
//! | `PrePreGrasp` | slide only: more than 5 cm (xy) from the pre-grasp point | under it at z 2.325 | open |
//! | `PreGrasp` | not lined up | handle + pre-grasp depth·ŷ | open |
//! | `Grasp` | lined up (lateral < 2 cm, or < 3.5 cm within 5 mm of the pre-grasp depth or past it; depth ≥ pre-grasp − 1.5 cm) | the handle (door and kettle handles 5 mm deeper) | open |
//! | `Close` | at the handle (lateral < 2 cm, depth −0.8 to +2.5 cm), `w` above the grip band | the handle | closed |
//! | `Manipulate` | gripping (`w` in the band, within 5 cm of the handle in xy, 8 cm along it); for the light, around its tip (depth > −1 cm, or > −3.5 cm once it turns or the push has begun, the tool 1.2 cm toward −x) | the subtask's motion (below) | closed (light: open) |
//! | `Lift`, `Carry`, `Lower` | kettle gripped (see [`KitchenPhase::Lift`]) | kettle to 1.72 m, over its goal, down | closed |
//! | `Release` | finished (`p` ≥ finish, or ≥ finish − 0.1 with `w` outside the band or `p` falling), `w` < 0.06, within 6 cm of the handle | hold | open |
//! | `Retreat` | finished, within the retreat radius of the approach axis, not yet back to the retreat depth (−9 cm; kettle −14 cm); not the microwave and the slide, which go home from the release | 9 cm past that depth, straight back | open |
//! | `Home` | finished, clear of the handle | joint-space home | open |
//!
//! Finish (progress): light 0.52 rad, slide 0.20 m, hinge 1.25 rad, microwave 0.58 rad, knobs
//! 0.72 rad, kettle resting within 8 cm (xy) of its goal — each at least 0.1 inside the
//! subtask's 0.3 goal ball (the env's done test: light 0.39, slide 0.07, hinge 1.15, microwave
//! 0.45, knobs 0.58), so that finish − 0.1 is still done. Grip bands: knobs 0.008–0.06 m,
//! handles 0.02–0.055 m.
//!
//! Motions: light — push the lever tip 10 cm along its arc toward −x with the open fingers;
//! slide — the handle + 7 cm along +x, the tool yawing to −45° over the first 25 cm; hinge —
//! the handle's point on its arc 0.2 rad further open about the door's hinge (the target at
//! most 6 cm from the tool), the tool's yaw target the door's angle less 1.1 rad (so the pull
//! presses the handle into a pad; the orientation target at most 0.15 rad from the tool's);
//! microwave — the handle's point 0.25 rad further along its arc (at most 4 cm from the
//! tool), the tool yawed with the door and 0.15 rad further in its opening sense; knobs — hold the knob's point and roll the tool about
//! world +y, 40° ahead of its current orientation; kettle — lift, carry, lower
//! ([`KitchenPhase::Lift`], [`KitchenPhase::Carry`], [`KitchenPhase::Lower`]).
//!
//! Speeds: the end effector moves at most at [`FREE_SPEED`] toward the pre-grasp point and
//! back off, and at [`CONTACT_SPEED`] onto and with the handles.

use super::control::Fingers;
use super::scene::Scene;
use olx_core::control::nalgebra::{Matrix3, Rotation3, Vector3};
use olx_tasks::kitchen::Subtask;
use serde::{Deserialize, Serialize};

/// A phase of a subtask's state machine (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum KitchenPhase {
    /// Slide cabinet: move under the pre-grasp point at a safe height (below the wall
    /// cabinets' doors) before rising to it.
    PrePreGrasp,
    /// Move in front of the handle.
    PreGrasp,
    /// Move onto the handle along +y.
    Grasp,
    /// Close the fingers on the handle.
    Close,
    /// Open, turn, slide or push.
    Manipulate,
    /// Kettle: lift it (while its origin is more than 5 cm below the carry height 1.72 m).
    Lift,
    /// Kettle: carry it over its goal at the carry height.
    Carry,
    /// Kettle: set it down (within 4 cm of the goal in xy, or 8 cm once 3 cm below the carry
    /// height).
    Lower,
    /// Open the fingers.
    Release,
    /// Back away from the handle.
    Retreat,
    /// Return to the reset configuration in joint space.
    Home,
}

/// What the controllers should do.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// End-effector target.
    Pose {
        /// Position (m, world).
        pos: Vector3<f64>,
        /// Orientation (world).
        rot: Rotation3<f64>,
        /// Finger command.
        fingers: Fingers,
        /// Largest end-effector speed (m/s).
        speed: f64,
    },
    /// Joint-space return to home.
    Home,
}

/// The approach orientation: tool z along world +y, tool y (the fingers' opening) along world
/// +x, tool x along world +z.
pub fn approach_rotation() -> Rotation3<f64> {
    Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, 1.0, 0.0, //
        0.0, 0.0, 1.0, //
        1.0, 0.0, 0.0,
    ))
}

/// The kettle's grasp orientation: the approach orientation yawed by −0.4 rad (the tool
/// points to +x+y). Straight along +y the wrist (joint 7) reaches its limit near the kettle and
/// cannot hold the orientation while carrying it.
fn kettle_rotation() -> Rotation3<f64> {
    yaw(-0.4) * approach_rotation()
}

/// Grip band of the finger gap (m) while holding a handle, per subtask.
fn grip_band(task: Subtask) -> (f64, f64) {
    match task {
        Subtask::TopKnob | Subtask::BottomKnob => (0.008, 0.06),
        _ => (0.02, 0.055),
    }
}

/// Fingers count as open above this gap (m).
const OPEN_WIDTH: f64 = 0.07;

struct Params {
    /// Depth of the pre-grasp point (m, < 0).
    pre_depth: f64,
    /// Manipulation done at this progress.
    finish: f64,
    /// Retreat: the depth (m, < 0) the expert backs off to, and the radius of the cylinder
    /// about the approach axis within which it backs off before it returns home. It aims
    /// [`RETREAT_OVERSHOOT`] past that depth, so it crosses it moving. `None`: home straight
    /// from the release (the microwave, whose retreat along the tool dragged the door open
    /// for about 6 steps, and the slide; the joint-space path home clears both handles).
    retreat: Option<(f64, f64)>,
}

fn params(task: Subtask) -> Params {
    match task {
        Subtask::Light => Params {
            pre_depth: -0.12,
            finish: 0.52,
            retreat: Some((-0.09, 0.12)),
        },
        Subtask::Slide => Params {
            pre_depth: -0.10,
            finish: 0.20,
            retreat: None,
        },
        Subtask::Hinge => Params {
            pre_depth: -0.14,
            finish: 1.25,
            retreat: Some((-0.09, 0.2)),
        },
        Subtask::Microwave => Params {
            pre_depth: -0.14,
            finish: 0.58,
            retreat: None,
        },
        Subtask::TopKnob | Subtask::BottomKnob => Params {
            pre_depth: -0.12,
            finish: 0.72,
            retreat: Some((-0.09, 0.12)),
        },
        Subtask::Kettle => Params {
            pre_depth: -0.14,
            finish: 1.0,
            retreat: Some((-0.14, 0.14)),
        },
    }
}

/// The subtask's progress: its joint, signed so that doing the task increases it (for the
/// kettle: 1 when it rests within 6 cm of its goal, else 0).
pub fn progress(task: Subtask, q: &[f64]) -> f64 {
    match task {
        Subtask::Microwave => -q[22],
        Subtask::Slide => q[19],
        Subtask::Light => -q[17],
        Subtask::TopKnob => -q[15],
        Subtask::BottomKnob => -q[11],
        Subtask::Hinge => q[21],
        Subtask::Kettle => {
            let xy = (q[23] - KETTLE_GOAL[0]).hypot(q[24] - KETTLE_GOAL[1]);
            if xy < 0.08 && q[25] < 1.64 {
                1.0
            } else {
                0.0
            }
        }
    }
}

/// The rate of [`progress`] (per s) from the joint velocities `qd` (0 for the kettle).
pub fn progress_rate(task: Subtask, qd: &[f64]) -> f64 {
    match task {
        Subtask::Microwave => -qd[22],
        Subtask::Slide => qd[19],
        Subtask::Light => -qd[17],
        Subtask::TopKnob => -qd[15],
        Subtask::BottomKnob => -qd[11],
        Subtask::Hinge => qd[21],
        Subtask::Kettle => 0.0,
    }
}

/// Largest end-effector speed (m/s) near and at the handles (the original's clip).
pub const CONTACT_SPEED: f64 = 0.4;
/// Largest end-effector speed (m/s) in free space: toward the pre-grasp point and back off.
/// Twice the original's clip: the arm's joint speed, not this, bounds most free-space moves.
pub const FREE_SPEED: f64 = 0.8;

/// How far past the retreat depth (m) the retreat aims: the arm crosses that depth at speed,
/// so the first step home (which in joint space may bring the tool forward a few millimetres)
/// does not call the retreat back.
const RETREAT_OVERSHOOT: f64 = 0.09;

/// The finger gap (m) above which a release is done and the retreat starts.
const RELEASED_WIDTH: f64 = 0.06;

/// Kettle goal (m, world; the subtask's goal position).
const KETTLE_GOAL: [f64; 3] = [-0.23, 0.75, 1.62];
/// Kettle carry height (m, kettle frame origin).
const KETTLE_CARRY_Z: f64 = 1.72;

/// The light's push depth (m): the pads straddle the lever 2 cm behind its tip.
const LIGHT_DEPTH: f64 = 0.02;

/// Height (m) at which the slide expert moves under its pre-grasp point: the original's home
/// height + 0.3, below the hinge cabinet's doors (an open right door would block a straight
/// path).
const SLIDE_TRANSIT_Z: f64 = 2.325;

/// Grasp depth (m) on the door and kettle handles: the handle's axis 5 mm palm-side of the
/// pads' centre, so a pull keeps it between the pads.
const HANDLE_DEPTH: f64 = 0.005;

/// Rotation about world z by `angle` (rad).
fn yaw(angle: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vector3::z_axis(), angle)
}

/// Hinge anchors (m, world) of the right cabinet door and the microwave door.
const HINGE_ANCHOR: [f64; 2] = [-0.224, 0.71];

fn microwave_anchor() -> Vector3<f64> {
    // Microwave body at (−0.85, 0.725) yawed 0.3; its door hinge at local (−0.347, −0.175).
    let r = yaw(0.3);
    Vector3::new(-0.85, 0.725, 0.0) + r * Vector3::new(-0.347, -0.175, 0.0)
}

/// Largest distance (m) of the microwave pull's target from the tool: the pull runs at up to
/// the contact speed (8·0.04 = 0.32 m/s). Faster than 0.2 m/s the handle slipped out of a
/// grip yawed with the door; yawed [`MICROWAVE_YAW_AHEAD`] further, the trailing pad holds it.
const DOOR_STEP: f64 = 0.04;

/// How much further (rad) than the microwave door, in its opening sense, the pull yaws the
/// tool: the handle presses into the trailing pad (0.1–0.2 worked; 0.3 and more twisted it
/// out of the grip).
const MICROWAVE_YAW_AHEAD: f64 = 0.15;

/// The hinge pull's target: the handle's point 0.2 rad further along its arc (nearly along
/// the tangent; 0.35 rad pulled the door toward its hinge and slowed it), at most 6 cm from
/// the tool (the pull runs at the contact speed).
const HINGE_LEAD: f64 = 0.2;
/// See [`HINGE_LEAD`].
const HINGE_STEP: f64 = 0.06;

/// Largest rotation (rad) of the hinge pull's orientation target from the tool's: the yaw
/// past the door is taken on gradually (at once, it twists the handle out of the grip).
const DOOR_TURN: f64 = 0.15;

/// The hinge pull's yaw target (rad) behind the door's angle: so far (with the target at
/// most [`DOOR_TURN`] from the tool) that the tool keeps turning at 3·0.15 = 0.45 rad/s and
/// the handle stays pressed into a pad. 0.7 pulled the door open in 101 steps alone, 1.1 in
/// 92; at 0.5 and less the handle slipped.
const HINGE_YAW_BEHIND: f64 = 1.1;

/// The knobs' roll target (rad) ahead of the tool's orientation: ω = 3·0.7 = 2.1 rad/s,
/// clipped to 2 (the wrist's speed bounds the turn).
const KNOB_ROLL_LEAD: f64 = 0.7;

/// The slide's pre-pre-grasp ends within this distance (m, xy) of the column under its
/// pre-grasp point (farther, the rise to it meets an open hinge door).
const SLIDE_COLUMN_TOLERANCE: f64 = 0.05;

/// `target`, turned back toward `from` to within `max` (rad) of it (about the same axis).
fn turn_toward(from: &Rotation3<f64>, target: &Rotation3<f64>, max: f64) -> Rotation3<f64> {
    let delta = target * from.transpose();
    let angle = delta.angle();
    if angle > max {
        Rotation3::from_scaled_axis(delta.scaled_axis() * (max / angle)) * from
    } else {
        *target
    }
}

/// `target`, moved to within `max` (m) of `from` along the line between them.
fn toward(from: Vector3<f64>, target: Vector3<f64>, max: f64) -> Vector3<f64> {
    let d = target - from;
    let n = d.norm();
    if n > max {
        from + d * (max / n)
    } else {
        target
    }
}

/// The point `p` turned by `angle` about the vertical axis through `anchor` (xy).
fn about(anchor: Vector3<f64>, p: Vector3<f64>, angle: f64) -> Vector3<f64> {
    let a = Vector3::new(anchor.x, anchor.y, p.z);
    a + yaw(angle) * (p - a)
}

/// The phase of `task` and its command in `scene`.
pub fn command(task: Subtask, scene: &Scene) -> (KitchenPhase, Command) {
    let par = params(task);
    let h = scene.handle(task);
    let ee = scene.ee_pos;
    let d = ee - h;
    let depth = d.y;
    let lateral = d.x.hypot(d.z);
    let w = scene.width();
    let p = progress(task, &scene.q);
    let pose = |pos: Vector3<f64>, rot: Rotation3<f64>, fingers| Command::Pose {
        pos,
        rot,
        fingers,
        speed: CONTACT_SPEED,
    };
    let free_pose = |pos: Vector3<f64>, rot: Rotation3<f64>, fingers| Command::Pose {
        pos,
        rot,
        fingers,
        speed: FREE_SPEED,
    };
    let approach = if task == Subtask::Kettle {
        kettle_rotation()
    } else {
        approach_rotation()
    };

    // Finished: at the finish, or near it with the fingers already opened past the grip band,
    // closed below it (the grip slipped off a knob near the end of its turn) or the joint
    // springing back (a door that rebounds a little at the release does not call the grip
    // back).
    let (band_lo, band_hi) = grip_band(task);
    let receding = progress_rate(task, &scene.qd) < 0.0;
    let off_band = w > band_hi || w < band_lo;
    if p >= par.finish || (p >= par.finish - 0.1 && (off_band || receding)) {
        let dist = d.norm();
        if task != Subtask::Light && w < RELEASED_WIDTH && dist < 0.06 {
            return (KitchenPhase::Release, pose(ee, scene.ee_rot, Fingers::Open));
        }
        // Back off along the approach axis, within the cylinder about it.
        if let Some((retreat_depth, radius)) = par.retreat {
            let off_axis = d.x.hypot(d.z);
            if off_axis < radius && depth > retreat_depth {
                let target = ee + Vector3::y() * (retreat_depth - RETREAT_OVERSHOOT - depth);
                return (
                    KitchenPhase::Retreat,
                    free_pose(target, scene.ee_rot, Fingers::Open),
                );
            }
        }
        return (KitchenPhase::Home, Command::Home);
    }

    // The handles are vertical: a grip may slide along them.
    let gripping = w >= band_lo && w <= band_hi && d.x.hypot(d.y) < 0.05 && d.z.abs() < 0.08;
    let at_handle = lateral < 0.02 && depth > -0.008 && depth < 0.025;
    if task == Subtask::Light {
        // At the tip (or, once the lever has started to turn, still around it).
        let engaged = depth > -0.01 || (depth > -0.035 && (p > 0.02 || ee.x < h.x - 0.012));
        if lateral < 0.045 && engaged && depth < 0.05 {
            // Push the tip along its arc (radius 0.0813 about the root, toward −x).
            let angle = scene.q[17];
            let tangent = yaw(angle) * Vector3::new(-0.075, -0.0315, 0.0).normalize();
            return (
                KitchenPhase::Manipulate,
                pose(
                    h + tangent * 0.1 + Vector3::new(0.0, LIGHT_DEPTH, 0.0),
                    approach,
                    Fingers::Open,
                ),
            );
        }
    } else if gripping && task != Subtask::Kettle {
        let target = match task {
            Subtask::Slide => pose(
                h + Vector3::new(0.07, 0.0, 0.0),
                yaw(-0.785 * (p / 0.25).clamp(0.0, 1.0)) * approach,
                Fingers::Closed,
            ),
            Subtask::Hinge => {
                let anchor = Vector3::new(HINGE_ANCHOR[0], HINGE_ANCHOR[1], 0.0);
                let q = scene.q[21];
                // Yawed behind the door, so the pull along the arc presses the handle into
                // the trailing pad rather than out between the fingertips.
                let rot = yaw(q - HINGE_YAW_BEHIND) * approach;
                pose(
                    toward(ee, about(anchor, h, HINGE_LEAD), HINGE_STEP),
                    turn_toward(&scene.ee_rot, &rot, DOOR_TURN),
                    Fingers::Closed,
                )
            }
            Subtask::Microwave => {
                let q = scene.q[22];
                pose(
                    toward(ee, about(microwave_anchor(), h, -0.25), DOOR_STEP),
                    yaw(q - MICROWAVE_YAW_AHEAD) * approach,
                    Fingers::Closed,
                )
            }
            _ => {
                // Knobs: roll about world +y, 40° ahead of the tool's current orientation.
                let roll = Rotation3::from_axis_angle(&Vector3::y_axis(), KNOB_ROLL_LEAD);
                pose(h, roll * scene.ee_rot, Fingers::Closed)
            }
        };
        return (KitchenPhase::Manipulate, target);
    } else if gripping {
        return kettle_carry(scene);
    } else if at_handle && w > band_hi {
        return (KitchenPhase::Close, pose(h, approach, Fingers::Closed));
    }
    let grasp_depth = match task {
        Subtask::Light => LIGHT_DEPTH,
        Subtask::TopKnob | Subtask::BottomKnob => 0.0,
        _ => HANDLE_DEPTH,
    };
    // Lined up: within 2 cm of the approach line, 3.5 cm once (nearly) at the pre-grasp depth.
    let lined_up = lateral < 0.02 || (lateral < 0.035 && depth > par.pre_depth - 0.005);
    if lined_up && depth >= par.pre_depth - 0.015 && w > OPEN_WIDTH - 0.01 {
        return (
            KitchenPhase::Grasp,
            pose(
                h + Vector3::new(0.0, grasp_depth, 0.0),
                approach,
                Fingers::Open,
            ),
        );
    }
    // Not lined up (or the fingers closed on nothing): back to the pre-grasp point, open.
    let pre = h + Vector3::new(0.0, par.pre_depth, 0.0);
    if task == Subtask::Slide && (ee.x - pre.x).hypot(ee.y - pre.y) > SLIDE_COLUMN_TOLERANCE {
        let under = Vector3::new(pre.x, pre.y, SLIDE_TRANSIT_Z.min(pre.z));
        return (
            KitchenPhase::PrePreGrasp,
            free_pose(under, approach, Fingers::Open),
        );
    }
    (
        KitchenPhase::PreGrasp,
        free_pose(pre, approach, Fingers::Open),
    )
}

/// The kettle's phases while it is held: lift (until 5 cm below the carry height), carry over
/// the goal at the carry height, lower (within 4 cm of the goal in xy, or 8 cm once 3 cm below
/// the carry height).
fn kettle_carry(scene: &Scene) -> (KitchenPhase, Command) {
    let k = scene.kettle();
    let ee = scene.ee_pos;
    let xy = (k.x - KETTLE_GOAL[0]).hypot(k.y - KETTLE_GOAL[1]);
    let lowering = xy < 0.04 || (xy < 0.08 && k.z < KETTLE_CARRY_Z - 0.03);
    let (phase, dz, dxy) = if lowering {
        (
            KitchenPhase::Lower,
            KETTLE_GOAL[2] - 0.01 - k.z,
            [KETTLE_GOAL[0] - k.x, KETTLE_GOAL[1] - k.y],
        )
    } else if k.z < KETTLE_CARRY_Z - 0.05 {
        (KitchenPhase::Lift, KETTLE_CARRY_Z - k.z, [0.0, 0.0])
    } else {
        (
            KitchenPhase::Carry,
            KETTLE_CARRY_Z - k.z,
            [KETTLE_GOAL[0] - k.x, KETTLE_GOAL[1] - k.y],
        )
    };
    let target = ee + Vector3::new(dxy[0], dxy[1], dz);
    (
        phase,
        Command::Pose {
            pos: target,
            rot: kettle_rotation(),
            fingers: Fingers::Closed,
            speed: CONTACT_SPEED,
        },
    )
}
