//! The Kitchen expert's controllers: end-effector targets and the joint-space return to home,
//! turned into the env's normalized joint-velocity action (the authors' `experts/controller.py`).
//!
//! Cartesian: `v = clip(8·Δp, ±speed)` (0.4 m/s at the handles, 0.8 in free space),
//! `ω = clip(3·e_R, ±2 rad/s)` with `e_R` the world-frame rotation vector of `R_des·R_curᵀ`;
//! joint velocities by differential IK ([`DiffIk`]: the damped least squares
//! `Jᵀ(JJᵀ + 0.1²I)⁻¹[v; ω]` when it respects the joint limits over one 0.08 s step, the
//! Clarabel QP otherwise). Gravity feed-forward: `q̇ += qfrc_bias/(kp·0.08)`, so
//! the env's position target `q + 0.08·q̇` leads the joint by the servo's sag. Fingers:
//! `q̇ = 25·(target − q)` (target 0.04 open, 0 closed: the servo saturates and squeezes).
//! Home: `q̇ = clip(6·(q_home − q), ±1.5) + feed-forward`, fingers open. The arm's velocities
//! (not the feed-forward) are doubled ([`SERVO_LAG_GAIN`], added: the servos follow a target
//! step only halfway within a control step) and then scaled down together until no joint's
//! action saturates (added: a clip per joint bends the path). Action = `clip(q̇/2, ±1)`.

use super::scene::Scene;
use olx_core::control::nalgebra::{Rotation3, SMatrix, Vector3};
use olx_core::control::{ArmLimits, DiffIk, IkConfig};
use olx_tasks::kitchen::RESET_ARM_QPOS;

/// Position gains of the kitchen Panda's servos (N·m/rad, joints 1–7).
pub const SERVO_KP: [f64; 7] = [870.0, 870.0, 870.0, 870.0, 120.0, 120.0, 120.0];
/// Control period (s).
pub const DT: f64 = 0.08;
/// Factor on the arm's joint velocities (not the feed-forward): the servos (time constant
/// damping/kp = 0.115 s) cover about half of a step's target in 0.08 s, so the expert asks for
/// twice the velocity it wants.
pub const SERVO_LAG_GAIN: f64 = 2.0;
/// Gain (1/s) of the joint-space return home (the original's 4: faster, the arm settles
/// within the env's home tolerance sooner).
pub const HOME_GAIN: f64 = 6.0;
/// Largest joint speed (rad/s) of the return home, before [`SERVO_LAG_GAIN`].
pub const HOME_SPEED: f64 = 1.5;
/// Velocity per unit action (rad/s), the env's default `velocity_scale`.
pub const ACTION_SCALE: f64 = 2.0;
/// The arm's top joint speeds (rad/s, joints 1–7): the travel per control step of a joint
/// driven alone at full action, over [`DT`] (measured from home; tested). A full action puts
/// the position target 0.16 rad ahead of the observed joint. On joints 1–4 that asks more
/// torque than the actuator's force range, so the speed is the force range over the joint's
/// damping (87/100 in `models/kitchen.xml`, as the original). On joints 5–7 the lead shrinks
/// to about 0.09 rad within the step and the torque drops below the force range, so they
/// average about 1.12 rad/s rather than 12/10. These speeds bound every free-space move of
/// the expert (gravity adds or takes a little).
pub const ARM_TOP_SPEED: [f64; 7] = [0.86, 0.86, 0.86, 0.86, 1.12, 1.12, 1.12];

/// Finger command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fingers {
    /// Target 0.04 m per finger.
    Open,
    /// Target 0.
    Closed,
}

/// The controllers (the differential IK with the arm's joint limits).
#[derive(Debug, Clone)]
pub struct Controller {
    ik: DiffIk<7>,
}

/// The kitchen Panda's arm joint ranges (rad), as in `models/kitchen.xml`.
const Q_MIN: [f64; 7] = [
    -2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -1.6573, -2.8973,
];
const Q_MAX: [f64; 7] = [2.8973, 1.7628, 2.8973, -0.4, 2.8973, 2.1127, 2.8973];

impl Default for Controller {
    fn default() -> Self {
        let limits = ArmLimits {
            q_min: Q_MIN,
            q_max: Q_MAX,
            tau_min: [-87.0, -87.0, -87.0, -87.0, -12.0, -12.0, -12.0],
            tau_max: [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0],
            // The action saturates at 2 rad/s; leave room for the feed-forward.
            qd_max: [1.8; 7],
        };
        let config = IkConfig {
            dt: DT,
            damping: 0.1,
            ..IkConfig::default()
        };
        let ik = DiffIk::new(config, limits).expect("the kitchen arm's limits are valid");
        Self { ik }
    }
}

fn clamp_norm(v: Vector3<f64>, max: f64) -> Vector3<f64> {
    let n = v.norm();
    if n > max {
        v * (max / n)
    } else {
        v
    }
}

fn finger_velocity(scene: &Scene, fingers: Fingers) -> [f64; 2] {
    let target = match fingers {
        Fingers::Open => 0.04,
        Fingers::Closed => 0.0,
    };
    [25.0 * (target - scene.q[7]), 25.0 * (target - scene.q[8])]
}

/// The gravity feed-forward velocity of arm joint `i` (rad/s): `qfrc_bias/(kp·dt)`.
fn feed_forward(scene: &Scene, i: usize) -> f64 {
    scene.bias[i] / (SERVO_KP[i] * DT)
}

fn to_action(arm: [f64; 7], scene: &Scene, fingers: Fingers) -> Vec<f64> {
    let f = finger_velocity(scene, fingers);
    // Scale the arm's velocities uniformly so that no joint's action saturates: a clip per
    // joint would bend the end effector's path (and the retreat's, into the handle).
    let mut scale: f64 = 1.0;
    for (i, &qd) in arm.iter().enumerate() {
        let want = SERVO_LAG_GAIN * qd;
        if want.abs() > 1e-9 {
            let room = ACTION_SCALE - feed_forward(scene, i) * want.signum();
            scale = scale.min((room / want.abs()).max(0.0));
        }
    }
    (0..9)
        .map(|i| {
            let qd = if i < 7 {
                SERVO_LAG_GAIN * scale * arm[i] + feed_forward(scene, i)
            } else {
                f[i - 7]
            };
            (qd / ACTION_SCALE).clamp(-1.0, 1.0)
        })
        .collect()
}

impl Controller {
    /// The action that moves the end effector toward `pos` (m, world) and `rot` (world) at
    /// most at `speed` (m/s), with the fingers commanded `fingers`. A failed IK solve (it does
    /// not happen for finite states) holds the arm.
    pub fn cartesian(
        &self,
        scene: &Scene,
        pos: Vector3<f64>,
        rot: &Rotation3<f64>,
        fingers: Fingers,
        speed: f64,
    ) -> Vec<f64> {
        let v = clamp_norm((pos - scene.ee_pos) * 8.0, speed);
        let w = clamp_norm((rot * scene.ee_rot.transpose()).scaled_axis() * 3.0, 2.0);
        let twist = [v.x, v.y, v.z, w.x, w.y, w.z];
        let q: [f64; 7] = std::array::from_fn(|i| scene.q[i]);
        let jac = SMatrix::<f64, 6, 7>::from_fn(|r, c| scene.jac[r][c]);
        let arm = self
            .ik
            .solve(&q, &jac, &twist)
            .map(|c| c.qd)
            .unwrap_or([0.0; 7]);
        to_action(arm, scene, fingers)
    }

    /// The action that holds the arm where it is (zero joint velocity plus the gravity
    /// feed-forward), with the fingers commanded `fingers`.
    pub fn hold(&self, scene: &Scene, fingers: Fingers) -> Vec<f64> {
        to_action([0.0; 7], scene, fingers)
    }

    /// The action that returns the arm to [`RESET_ARM_QPOS`] in joint space, fingers open.
    pub fn home(&self, scene: &Scene) -> Vec<f64> {
        let arm = std::array::from_fn(|i| {
            (HOME_GAIN * (RESET_ARM_QPOS[i] - scene.q[i])).clamp(-HOME_SPEED, HOME_SPEED)
        });
        to_action(arm, scene, Fingers::Open)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use olx_core::control::nalgebra::Matrix3;
    use olx_tasks::kitchen::subtask::NUM_SUBTASKS;

    fn scene_at(arm: [f64; 7]) -> Scene {
        let mut q = vec![0.0; 30];
        q[..7].copy_from_slice(&arm);
        Scene {
            q,
            qd: vec![0.0; 29],
            ee_pos: Vector3::zeros(),
            ee_rot: Rotation3::from_matrix_unchecked(Matrix3::identity()),
            jac: [[0.0; 7]; 6],
            bias: [0.0; 7],
            handles: [Vector3::zeros(); NUM_SUBTASKS],
            stage: None,
        }
    }

    #[test]
    fn a_full_action_settles_at_the_top_speed() {
        use olx_core::env::Env;
        use olx_tasks::kitchen::Kitchen;
        // One joint at a time, driven alone at full action from home; the speed is the
        // joint's travel over the last of six control steps.
        for (joint, sign) in [(0, 1.0), (3, 1.0), (4, 1.0), (5, 1.0), (6, -1.0)] {
            let mut env = Kitchen::new().unwrap();
            env.reset(0).unwrap();
            let mut a = [0.0; 9];
            a[joint] = sign;
            let mut before = 0.0;
            for _ in 0..6 {
                before = env.data().qpos()[joint];
                env.step(&a).unwrap();
            }
            let v = (env.data().qpos()[joint] - before).abs() / DT;
            let top = ARM_TOP_SPEED[joint];
            assert!(
                (v - top).abs() < 0.08 * top,
                "joint {}: {v} rad/s",
                joint + 1
            );
        }
    }

    #[test]
    fn a_saturating_move_is_scaled_as_a_whole() {
        // Far from home: the home law asks for more than the action range on several joints.
        let mut arm = RESET_ARM_QPOS;
        arm[0] += 1.0;
        arm[3] -= 0.1;
        arm[6] -= 0.02;
        let a = Controller::default().home(&scene_at(arm));
        let arm_a = &a[..7];
        assert!(arm_a.iter().all(|v| v.abs() <= 1.0 + 1e-12), "{a:?}");
        // The largest joint uses the whole range; the others keep their ratio to it.
        assert!((arm_a[0] + 1.0).abs() < 1e-12, "{a:?}");
        let want: Vec<f64> = (0..7)
            .map(|i| (HOME_GAIN * (RESET_ARM_QPOS[i] - arm[i])).clamp(-HOME_SPEED, HOME_SPEED))
            .collect();
        for i in [3, 6] {
            let ratio = arm_a[i] / arm_a[0];
            assert!((ratio - want[i] / want[0]).abs() < 1e-9, "joint {i}: {a:?}");
        }
        // Near home nothing saturates and nothing is scaled.
        let mut near = RESET_ARM_QPOS;
        near[0] += 0.01;
        let a = Controller::default().home(&scene_at(near));
        let expect = SERVO_LAG_GAIN * HOME_GAIN * -0.01 / ACTION_SCALE;
        assert!((a[0] - expect).abs() < 1e-12, "{a:?}");
    }
}
