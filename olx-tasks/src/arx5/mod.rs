//! The two ARX-5 arms of the paper's hardware tasks (`models/arx5_bimanual.xml`) and their
//! control stack, as on the robot:
//!
//! 1. **10 Hz actions**: per arm a delta end-effector pose (position m and rotation vector rad,
//!    world frame, relative to the arm's previous target) and a gripper opening (m, the gap
//!    between the finger pads); 14 values, left arm first ([`BimanualStack::command`]).
//! 2. **125 Hz linear interpolator** between consecutive targets ([`PoseInterpolator`]).
//! 3. **Inverse kinematics** at 125 Hz: differential IK as a QP with joint position and speed
//!    limits ([`DiffIk`]), iterated on the arm's *commanded* configuration (the kinematics of
//!    the model at the IK solution, not of the measured joints), so that it converges to the
//!    joint positions of the target pose whatever the tracking error of the joints.
//! 4. **Joint-position PD** at the physics rate (500 Hz): the model's position servos with the
//!    Menagerie's gains, their targets the IK solution, with the IK's joint velocities as the
//!    PD's target velocity (`kv · q̇_ik` added to `qfrc_applied`, so the damping term acts on
//!    the velocity error and a moving hand does not lag by `kv / kp`), and gravity
//!    compensation (the bias forces of the arm and finger dofs added to `qfrc_applied` every
//!    step; the ARX SDK also compensates gravity).
//!
//! The scenes on the stack: [`pill`] (SinglePillDispense, scene [`pill_scene`]) and [`baggie`]
//! (SlipIntoBaggie, scene [`baggie_scene`]). Both hold their objects rigidly in the hands and
//! observe [`PROPRIO_LEN`] robot values (per arm the tool pose and the gripper gap).
//!
//! ```
//! use olx_tasks::arx5::{load_model, BimanualStack, Side, StackConfig};
//! use olx_core::mj::Data;
//!
//! let model = load_model()?;
//! let mut data = Data::new(&model)?;
//! data.reset_keyframe("home")?;
//! data.forward()?;
//! let mut stack = BimanualStack::new(&model, StackConfig::default())?;
//! stack.reset(&data)?;
//! let start = stack.tcp_pose(&data, Side::Left)?;
//! // Left hand 3 cm up over one policy period, right hand still; both grippers open.
//! let mut action = [0.0; 14];
//! action[2] = 0.03;
//! (action[6], action[13]) = (0.08, 0.08);
//! stack.command(&data, &action)?;
//! for _ in 0..5 {
//!     stack.run_period(&mut data)?;
//!     stack.command(&data, &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.08, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.08])?;
//! }
//! let end = stack.tcp_pose(&data, Side::Left)?;
//! assert!((end.pos[2] - start.pos[2] - 0.03).abs() < 0.005);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod baggie;
pub mod baggie_scene;
mod hands;
pub mod pill;
pub mod pill_scene;

pub use hands::{DEFAULT_CAMERAS, PROPRIO_LEN};

use std::sync::Arc;

use olx_core::control::nalgebra::SVector;
use olx_core::control::{
    pose_error, Arm, ControlError, DiffIk, IkConfig, Pose, PoseInterpolator, Result,
};
use olx_core::mj::{self, ActuatorId, Data, JointId, Model};
use serde::{Deserialize, Serialize};

/// The MJCF of the two arms (see the file's header for its sources and conventions).
pub const MODEL_XML: &str = include_str!("../../../models/arx5_bimanual.xml");

/// Loads [`MODEL_XML`]. Errors with [`mj::Error::Load`] if MuJoCo rejects it.
pub fn load_model() -> std::result::Result<Arc<Model>, mj::Error> {
    Ok(Arc::new(Model::from_xml_str(MODEL_XML, None)?))
}

/// Joint speed limits assumed for the ARX-5 arm joints (rad/s), used by the IK's speed bounds.
/// ARX publishes none: π rad/s for the shoulder and elbow (joints 1–3), 2π for the wrist
/// (joints 4–6), which turns a held bottle upright in about 0.3 s.
pub const ARX5_QD_MAX: [f64; 6] = {
    use std::f64::consts::PI;
    [PI, PI, PI, 2.0 * PI, 2.0 * PI, 2.0 * PI]
};

/// The ARX-5 home joint positions of each arm (joints 1–6, fingers 7–8; the Menagerie's).
pub const HOME: [f64; 8] = [0.0, 0.251, 0.314, 0.0, 0.0, 0.0, 0.044, -0.044];

/// Largest finger-pad gap (m): each finger slides 0–0.044 m.
pub const MAX_GRIPPER_GAP: f64 = 0.088;

/// Values per arm in an action: delta position (3), delta rotation vector (3), gripper gap (1).
pub const ARM_ACTION_DIM: usize = 7;

/// One of the two arms.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    /// The arm at y = +0.3 m (the first 7 action values).
    Left,
    /// The arm at y = −0.3 m (the last 7).
    Right,
}

impl Side {
    /// Both arms, in action order.
    pub const BOTH: [Side; 2] = [Side::Left, Side::Right];

    /// The name prefix of the arm's joints, actuators, site and camera (`left_`, `right_`).
    pub fn prefix(self) -> &'static str {
        match self {
            Side::Left => "left_",
            Side::Right => "right_",
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// The arm on `side` of `model` (joints `joint1..6`, servos `act1..6`, site `tcp`, speed limits
/// [`ARX5_QD_MAX`]). Errors as [`Arm::new`] (e.g. a model without these names).
pub fn arm(model: &Arc<Model>, side: Side) -> Result<Arm<6>> {
    let p = side.prefix();
    let joints: [String; 6] = std::array::from_fn(|i| format!("{p}joint{}", i + 1));
    let acts: [String; 6] = std::array::from_fn(|i| format!("{p}act{}", i + 1));
    Arm::new(
        model,
        std::array::from_fn(|i| joints[i].as_str()),
        std::array::from_fn(|i| acts[i].as_str()),
        &format!("{p}tcp"),
        ARX5_QD_MAX,
    )
}

/// Settings of the [`BimanualStack`] (TOML table; every field has a default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StackConfig {
    /// Policy action rate (Hz; default 10).
    pub policy_hz: f64,
    /// Interpolator and IK rate (Hz; default 125). Its period replaces `ik.dt`.
    pub ik_hz: f64,
    /// The differential IK (damping, limit margin, QP settings).
    pub ik: IkConfig,
    /// Add the bias forces of the arm and finger dofs to `qfrc_applied` every physics step
    /// (default `true`).
    pub gravity_compensation: bool,
    /// Give the joint PD the IK's joint velocities as its target velocity (default `true`).
    pub velocity_feedforward: bool,
}

impl Default for StackConfig {
    fn default() -> Self {
        Self {
            policy_hz: 10.0,
            ik_hz: 125.0,
            ik: IkConfig::default(),
            gravity_compensation: true,
            velocity_feedforward: true,
        }
    }
}

struct ArmStack {
    arm: Arm<6>,
    /// The same arm in the robot-only model of the IK.
    ik_arm: Arm<6>,
    ik_qpos_adr: [usize; 6],
    ik: DiffIk<6>,
    interp: PoseInterpolator,
    /// The IK solution: the servos' joint targets, and the joint velocities toward it.
    q_ik: [f64; 6],
    qd_ik: [f64; 6],
    /// The servos' velocity gains (`-biasprm[2]`).
    kv: [f64; 6],
    gripper: ActuatorId,
    fingers: [JointId; 2],
    /// The fingers' dof (qvel) indices.
    finger_dofs: [usize; 2],
}

/// The 10 Hz → 125 Hz → IK → joint PD stack of both arms (see the module doc).
pub struct BimanualStack {
    cfg: StackConfig,
    arms: [ArmStack; 2],
    /// Kinematics of the commanded configuration: the robot alone ([`MODEL_XML`]), so the IK
    /// never pays for a scene's contacts.
    scratch: Data,
    next_ik: f64,
    physics_per_action: usize,
}

impl std::fmt::Debug for BimanualStack {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BimanualStack")
            .field("cfg", &self.cfg)
            .field("physics_per_action", &self.physics_per_action)
            .finish_non_exhaustive()
    }
}

impl BimanualStack {
    /// The stack for `model` (the two arms of [`MODEL_XML`], or a scene that includes them;
    /// the IK runs on [`MODEL_XML`] itself).
    /// Errors with [`ControlError::InvalidConfig`] for rates that are not positive or whose
    /// periods are not whole numbers of physics steps (the IK period must be one, the policy
    /// period a whole number of them up to rounding, e.g. 0.1 s = 50 steps of 2 ms), and as
    /// [`arm`] and [`DiffIk::new`].
    pub fn new(model: &Arc<Model>, cfg: StackConfig) -> Result<BimanualStack> {
        let dt = model.timestep();
        for (what, hz) in [("policy_hz", cfg.policy_hz), ("ik_hz", cfg.ik_hz)] {
            if !(hz > 0.0 && hz.is_finite()) || 1.0 / hz < dt - 1e-12 {
                return Err(ControlError::InvalidConfig {
                    what: what.into(),
                    value: hz,
                    why: format!("must be positive and at most the physics rate {}", 1.0 / dt),
                });
            }
        }
        let per_action = 1.0 / (cfg.policy_hz * dt);
        if (per_action - per_action.round()).abs() > 1e-6 {
            return Err(ControlError::InvalidConfig {
                what: "policy_hz".into(),
                value: cfg.policy_hz,
                why: format!("its period must be a whole number of {dt} s physics steps"),
            });
        }
        let ik_cfg = IkConfig {
            dt: 1.0 / cfg.ik_hz,
            ..cfg.ik.clone()
        };
        let robot = load_model()?;
        let make = |side: Side| -> Result<ArmStack> {
            let arm = arm(model, side)?;
            let ik_arm = self::arm(&robot, side)?;
            let mut ik_qpos_adr = [0; 6];
            for (a, j) in ik_qpos_adr.iter_mut().zip(ik_arm.joints()) {
                *a = robot.joint_qposadr(*j)?;
            }
            let ik = DiffIk::new(ik_cfg.clone(), *arm.limits())?;
            let p = side.prefix();
            let mut kv = [0.0; 6];
            for (i, k) in kv.iter_mut().enumerate() {
                let act = model.actuator(&format!("{p}act{}", i + 1))?;
                *k = -model.actuator_biasprm(act)?[2];
            }
            let fingers = [
                model.joint(&format!("{p}joint7"))?,
                model.joint(&format!("{p}joint8"))?,
            ];
            Ok(ArmStack {
                ik,
                interp: PoseInterpolator::new(
                    Pose::new([0.0; 3], [1.0, 0.0, 0.0, 0.0]),
                    0.0,
                    1.0 / cfg.policy_hz,
                )?,
                q_ik: [0.0; 6],
                qd_ik: [0.0; 6],
                kv,
                gripper: model.actuator(&format!("{p}gripper"))?,
                finger_dofs: [
                    model.joint_dofadr(fingers[0])?,
                    model.joint_dofadr(fingers[1])?,
                ],
                fingers,
                arm,
                ik_arm,
                ik_qpos_adr,
            })
        };
        Ok(BimanualStack {
            arms: [make(Side::Left)?, make(Side::Right)?],
            scratch: Data::new(&robot)?,
            next_ik: f64::NEG_INFINITY,
            physics_per_action: per_action.round() as usize,
            cfg,
        })
    }

    /// The settings.
    pub fn config(&self) -> &StackConfig {
        &self.cfg
    }

    /// Physics steps per policy action (50 at 10 Hz and 2 ms).
    pub fn physics_per_action(&self) -> usize {
        self.physics_per_action
    }

    /// Starts from the state of `data` (current kinematics): each arm's target is its current
    /// tool pose and finger gap, its IK solution its current joints. Errors with
    /// [`ControlError::Mujoco`] for data of another model.
    pub fn reset(&mut self, data: &Data) -> Result<()> {
        for s in &mut self.arms {
            let st = s.arm.state(data)?;
            s.q_ik = st.q.into();
            s.qd_ik = [0.0; 6];
            let gap = 2.0 * data.joint_qpos(s.fingers[0])?[0];
            s.interp = PoseInterpolator::new(st.pose, gap, 1.0 / self.cfg.policy_hz)?;
        }
        self.next_ik = data.time();
        Ok(())
    }

    /// The target pose and gripper gap of `side` (the end of its current segment).
    pub fn target(&self, side: Side) -> (Pose, f64) {
        self.arms[side.index()].interp.target()
    }

    /// The tool-centre-point pose of `side` in `data` (current kinematics). Errors with
    /// [`ControlError::Mujoco`] for data of another model.
    pub fn tcp_pose(&self, data: &Data, side: Side) -> Result<Pose> {
        let site = self.arms[side.index()].arm.site();
        Ok(Pose::from_pos_mat(
            data.site_xpos(site)?,
            &data.site_xmat(site)?,
        ))
    }

    /// The IK solution of `side`: the joint targets of its servos (rad).
    pub fn joint_targets(&self, side: Side) -> [f64; 6] {
        self.arms[side.index()].q_ik
    }

    /// Numbers in [`BimanualStack::state`].
    pub const STATE_LEN: usize = 2 * (6 + 6 + 17) + 1;

    /// The stack's own state (IK solutions and velocities, interpolator segments, the next IK
    /// tick), for env snapshots; [`BimanualStack::set_state`] puts it back.
    pub fn state(&self) -> Vec<f64> {
        let mut out = Vec::with_capacity(Self::STATE_LEN);
        for s in &self.arms {
            out.extend_from_slice(&s.q_ik);
            out.extend_from_slice(&s.qd_ik);
            out.extend_from_slice(&s.interp.state());
        }
        out.push(self.next_ik);
        out
    }

    /// Restores a [`BimanualStack::state`]. Errors with [`ControlError::LengthMismatch`] for
    /// a vector of another length, and as [`PoseInterpolator::from_state`].
    pub fn set_state(&mut self, state: &[f64]) -> Result<()> {
        if state.len() != Self::STATE_LEN {
            return Err(ControlError::LengthMismatch {
                what: "bimanual stack state".into(),
                expected: Self::STATE_LEN,
                got: state.len(),
            });
        }
        let period = 1.0 / self.cfg.policy_hz;
        for (s, chunk) in self.arms.iter_mut().zip(state.chunks_exact(29)) {
            s.q_ik.copy_from_slice(&chunk[..6]);
            s.qd_ik.copy_from_slice(&chunk[6..12]);
            let interp: [f64; 17] = chunk[12..29].try_into().expect("17 values");
            s.interp = PoseInterpolator::from_state(&interp, period)?;
        }
        self.next_ik = state[Self::STATE_LEN - 1];
        Ok(())
    }

    /// Takes a policy action (14 values; see the module doc): each arm's new target is its
    /// previous target moved by the delta, and the gripper gap (clipped to
    /// `[0, MAX_GRIPPER_GAP]`) its new gripper target, reached linearly over one policy period
    /// from where the interpolated stream is at `data`'s time. Errors with
    /// [`ControlError::LengthMismatch`] and [`ControlError::NonFinite`].
    pub fn command(&mut self, data: &Data, action: &[f64]) -> Result<()> {
        if action.len() != 2 * ARM_ACTION_DIM {
            return Err(ControlError::LengthMismatch {
                what: "bimanual action".into(),
                expected: 2 * ARM_ACTION_DIM,
                got: action.len(),
            });
        }
        olx_core::control::error::check_finite("bimanual action", action)?;
        let now = data.time();
        for (s, a) in self
            .arms
            .iter_mut()
            .zip(action.chunks_exact(ARM_ACTION_DIM))
        {
            let (pose, _) = s.interp.target();
            let next = pose.offset([a[0], a[1], a[2]], [a[3], a[4], a[5]])?;
            s.interp
                .retarget(now, next, a[6].clamp(0.0, MAX_GRIPPER_GAP))?;
        }
        Ok(())
    }

    /// One physics step: the IK (when its 125 Hz tick is due) sets the servo targets from the
    /// interpolated stream, gravity compensation sets `qfrc_applied`, MuJoCo steps (its servos
    /// are the joint PD). Errors with the IK's [`ControlError`]s and [`ControlError::Mujoco`]
    /// when the simulation fails.
    pub fn step(&mut self, data: &mut Data) -> Result<()> {
        data.step1()?;
        let t = data.time();
        if t + 1e-9 >= self.next_ik {
            self.ik_tick(data, t)?;
            self.next_ik = t + 1.0 / self.cfg.ik_hz;
        }
        if self.cfg.gravity_compensation || self.cfg.velocity_feedforward {
            // The forces of each arm's 6 joints and 2 fingers, from this step's bias forces.
            let mut forces = [[(0usize, 0.0f64); 8]; 2];
            let bias = data.qfrc_bias();
            for (f, s) in forces.iter_mut().zip(&self.arms) {
                for (i, &d) in s.arm.dofs().iter().enumerate() {
                    let gravity = if self.cfg.gravity_compensation {
                        bias[d]
                    } else {
                        0.0
                    };
                    let feedforward = if self.cfg.velocity_feedforward {
                        s.kv[i] * s.qd_ik[i]
                    } else {
                        0.0
                    };
                    f[i] = (d, gravity + feedforward);
                }
                for (k, &d) in s.finger_dofs.iter().enumerate() {
                    let gravity = if self.cfg.gravity_compensation {
                        bias[d]
                    } else {
                        0.0
                    };
                    f[6 + k] = (d, gravity);
                }
            }
            let applied = data.qfrc_applied_mut();
            for (d, v) in forces.iter().flatten() {
                applied[*d] = *v;
            }
        }
        data.step2()?;
        Ok(())
    }

    /// One policy period of physics steps ([`BimanualStack::physics_per_action`]). Errors as
    /// [`BimanualStack::step`].
    pub fn run_period(&mut self, data: &mut Data) -> Result<()> {
        for _ in 0..self.physics_per_action {
            self.step(data)?;
        }
        Ok(())
    }

    fn ik_tick(&mut self, data: &mut Data, t: f64) -> Result<()> {
        let dt = 1.0 / self.cfg.ik_hz;
        // The commanded configuration's kinematics: each arm's joints at their IK solution.
        for s in &self.arms {
            let qpos = self.scratch.qpos_mut();
            for (a, q) in s.ik_qpos_adr.iter().zip(s.q_ik) {
                qpos[*a] = q;
            }
        }
        self.scratch.forward()?;
        for s in &mut self.arms {
            let (target, gap) = s.interp.sample(t)?;
            let st = s.ik_arm.state(&self.scratch)?;
            let err = pose_error(&st.pose, &target)?;
            let twist: [f64; 6] = (err / dt).into();
            let q: [f64; 6] = SVector::from(s.q_ik).into();
            let cmd = s.ik.solve(&q, &st.jac, &twist)?;
            s.q_ik = cmd.q_next;
            s.qd_ik = cmd.qd;
            s.arm.apply(data, &s.q_ik)?;
            let g = data.model().check(s.gripper)?;
            data.ctrl_mut()[g] = 0.5 * gap;
        }
        Ok(())
    }
}
