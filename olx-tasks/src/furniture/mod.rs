//! FurnitureSimOneLeg: a Franka Panda pushes the square table's top into a U-shaped fixture,
//! picks up one leg, inserts its stud into the top's corner hole and screws it home with
//! regrasped half-turns (FurnitureBench's `one_leg`, `models/furniture_one_leg.xml`).
//!
//! Timing: one control step is 0.05 s of simulated time, 50 physics steps of 1 ms.
//! FurnitureBench configures 10 Hz but advances its simulation by 3 × 1/60 s per env step
//! (research notes §1.2), and its expert's speeds, episode caps (700 steps, 900 for
//! non-Markovian data) and thresholds are tuned to that, so this env keeps the 0.05 s step; its
//! spec reports the resulting `control_hz` = 20. (1 ms physics steps keep the thread coupling's
//! penalty spring, which acts on a 23 g leg, stable.)
//!
//! Action (10-D, FurnitureBench's `delta` action with `rot_6d`): `[dx, dy, dz, r6 (6), g]`.
//! The position part displaces the end effector's target from its *measured* position (m,
//! world), scaled down so that its largest component is at most
//! [`OneLegConfig::max_delta_pos`] (2.5 cm; direction kept). `r6` is the 6-D representation
//! ([`rot6d`]) of a rotation applied in the end effector's frame (`R_target = R_ee · R(r6)`),
//! its angle clipped to [`OneLegConfig::max_delta_rot`] (20°). The target position is clamped
//! to [`OneLegConfig::workspace`] (FurnitureBench's OSC box). An operational-space controller
//! ([`Osc`]) tracks the target at every physics step. The gripper is binary as in
//! FurnitureBench: `g > 0.019` closes it, `g < −0.019` opens it, anything in between keeps the
//! last command (episode state, kept in snapshots); each finger is pushed with
//! [`OneLegConfig::grip_force`] (13 N) minus a viscous term on the width rate. Zero motion is
//! `[0, 0, 0, 1, 0, 0, 0, 1, 0, g]` ([`still`]).
//!
//! Observation: `proprio` (16) = end-effector (site `tcp`) position (m, world), the first two
//! rows of its rotation matrix (rot6d), its linear and angular velocity (m/s, rad/s, world),
//! and the gripper width (m, gap between the pads; the finger joints' soft limits let the open
//! gap reach about 8.4 cm). `privileged` (14, for experts) =
//! the leg's pose then the plate's, each position (m) and quaternion w-x-y-z (w ≥ 0). Frames
//! and geometry: [`task`].
//!
//! The screw: MuJoCo cannot screw by thread contact, so the stud and the holes are primitives
//! and [`screw`] applies a helical penalty coupling (9.4 mm pitch) once the stud is inside a
//! hole; about two clockwise half-turns take an inserted leg home.
//!
//! Success: [`task::leg_assembled`] (≤ 5 mm per axis, rotation column cosines ≥ 0.94, any of
//! the four holes), checked after every step, ends the episode. Time limit 700 steps.
//!
//! ```
//! use olx_core::env::Env;
//! use olx_tasks::furniture::{still, FurnitureOneLeg};
//!
//! let mut env = FurnitureOneLeg::new()?;
//! let obs = env.reset(7)?;
//! assert_eq!((obs.proprio.len(), obs.privileged.len()), (16, 14));
//! let mut a = still(-1.0); // gripper open
//! a[2] = -0.01; // 1 cm down
//! let step = env.step(&a)?;
//! assert!(!step.done);
//! # Ok::<(), olx_core::env::EnvError>(())
//! ```

pub mod rot6d;
pub mod screw;
pub mod task;

pub use screw::{ScrewConfig, ThreadState};
pub use task::{OneLegStart, OneLegTask, PartPose, ResetRanges};

use crate::camera::CameraRig;
pub use crate::camera::ImageObsConfig;

use olx_core::control::nalgebra::{UnitQuaternion, Vector3};
use olx_core::control::{Arm, ControlError, ControlLog, Osc, OscConfig, OscTarget, Pose};
use olx_core::env::{ArraySpec, Env, EnvError, EnvSpec, EnvState, Observation, Step};
use olx_core::mj::{self, BodyId, Data, JointId, Model};
use screw::PartState;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// The scene's MJCF (`models/furniture_one_leg.xml`), embedded at build time. It includes
/// [`ROBOT_XML`]; [`scene_xml`] splices the two into one document.
pub const MODEL_XML: &str = include_str!("../../../models/furniture_one_leg.xml");

pub use crate::panda::ROBOT_XML;

/// FurnitureBench's reset joints (rad, joints 1–7), also the OSC's nullspace posture.
pub const RESET_JOINTS: [f64; 7] = [
    -0.02630888,
    0.3758795,
    0.12485036,
    -2.1383357,
    -0.09431414,
    2.49649072,
    0.01921718,
];

/// The scene as one self-contained MJCF document: [`MODEL_XML`] with its robot `<include>`
/// replaced by the children of [`ROBOT_XML`]'s `<mujocoinclude>`. Errors with
/// [`mj::Error::InvalidArgument`] if either document lacks the expected element.
pub fn scene_xml() -> Result<String, mj::Error> {
    crate::panda::splice_robot(MODEL_XML, "furniture_one_leg.xml")
}

/// Loads the one-leg model from the embedded MJCF (share it between envs with
/// [`FurnitureOneLeg::with_model`]). Errors with [`mj::Error::Load`] if MuJoCo rejects it.
pub fn load_model() -> Result<Arc<Model>, mj::Error> {
    Ok(Arc::new(Model::from_xml_str(&scene_xml()?, None)?))
}

/// The zero-motion action with gripper command `g` (+1 close, −1 open, 0 keep).
pub fn still(g: f64) -> [f64; 10] {
    [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, g]
}

/// The cameras of [`ImageObsConfig::default`]'s laptop preset, in observation order: the
/// MJCF's `wrist` (on the hand) then `front` (FurnitureBench's color_image1, 2).
pub const DEFAULT_CAMERAS: [&str; 2] = ["wrist", "front"];

/// Timing, action limits, controllers, the thread coupling and reset ranges. Lengths in m.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct OneLegConfig {
    /// Time limit in control steps (FurnitureBench's 700; 900 for non-Markovian data).
    pub max_steps: usize,
    /// Physics steps per control step (50 × 1 ms = 0.05 s).
    pub substeps: usize,
    /// Largest component of the position part of an action (m): 0.025.
    pub max_delta_pos: f64,
    /// Largest rotation of an action (rad): 20°.
    pub max_delta_rot: f64,
    /// Box `[[x, y, z]_min, [x, y, z]_max]` (m, world) the target position is clamped to.
    pub workspace: [[f64; 3]; 2],
    /// Reset distribution of the parts.
    pub reset: ResetRanges,
    /// Operational-space controller (FurnitureBench's gains by default).
    pub osc: OscConfig,
    /// Force of the binary gripper on each finger (N; FurnitureBench's 13).
    pub grip_force: f64,
    /// Viscous term of the gripper drive (N per m/s of width rate).
    pub grip_damping: f64,
    /// Gripper commands with |g| at most this keep the last command (FurnitureBench's 0.019).
    pub grip_deadband: f64,
    /// The screw thread between stud and holes.
    pub screw: ScrewConfig,
    /// Camera images in every observation (needs the `render` feature); `None` (the default)
    /// for state-only observations.
    pub images: Option<ImageObsConfig>,
}

impl Default for OneLegConfig {
    fn default() -> Self {
        Self {
            max_steps: 700,
            substeps: 50,
            max_delta_pos: 0.025,
            max_delta_rot: 20f64.to_radians(),
            // FurnitureBench's OSC box in its robot frame (z from 5 mm above the table here).
            workspace: [[0.3, -0.55, 0.005], [0.8, 0.55, 0.4]],
            reset: ResetRanges::default(),
            osc: OscConfig::default(),
            grip_force: 13.0,
            grip_damping: 40.0,
            grip_deadband: 0.019,
            screw: ScrewConfig::default(),
            images: None,
        }
    }
}

impl OneLegConfig {
    /// The same config with image observations `images` (builder style).
    pub fn with_images(mut self, images: ImageObsConfig) -> Self {
        self.images = Some(images);
        self
    }

    fn validate(&self) -> Result<(), EnvError> {
        let bad = |reason: String| {
            Err(EnvError::InvalidSpec {
                name: "OneLegConfig".into(),
                reason,
            })
        };
        if self.substeps == 0 || self.max_steps == 0 {
            return bad(format!(
                "substeps {} and max_steps {} must be positive",
                self.substeps, self.max_steps
            ));
        }
        let positive = |v: f64| v > 0.0 && v.is_finite();
        if !positive(self.max_delta_pos) || !positive(self.max_delta_rot) {
            return bad(format!(
                "max_delta_pos {} and max_delta_rot {} must be positive",
                self.max_delta_pos, self.max_delta_rot
            ));
        }
        let [lo, hi] = self.workspace;
        if (0..3).any(|k| lo[k] > hi[k] || !lo[k].is_finite() || !hi[k].is_finite()) {
            return bad(format!("workspace {lo:?}..{hi:?} is not a box"));
        }
        let grip_ok = positive(self.grip_force)
            && self.grip_damping >= 0.0
            && self.grip_damping.is_finite()
            && (0.0..1.0).contains(&self.grip_deadband);
        if !grip_ok {
            return bad(format!(
                "grip_force {} must be positive, grip_damping {} >= 0, grip_deadband {} in [0, 1)",
                self.grip_force, self.grip_damping, self.grip_deadband
            ));
        }
        if let Err(reason) = self.screw.validate() {
            return bad(reason);
        }
        self.reset.validate()
    }
}

#[derive(Debug, Clone, Copy)]
struct Ids {
    plate: JointId,
    leg: JointId,
    plate_body: BodyId,
    leg_body: BodyId,
    fingers: [JointId; 2],
    gripper: usize,
}

/// The FurnitureSimOneLeg environment (implements [`Env`]; see the module docs for the action,
/// observation and timing). Wrong-length, NaN or degenerate-rotation actions error without
/// changing anything.
#[derive(Debug)]
pub struct FurnitureOneLeg {
    config: OneLegConfig,
    task: OneLegTask,
    spec: EnvSpec,
    data: Data,
    arm: Arm<7>,
    osc: Osc<7>,
    ids: Ids,
    cameras: Option<CameraRig>,
    log: ControlLog,
    grip_closed: bool,
    step: usize,
    started: bool,
    done: bool,
}

fn w_positive(q: UnitQuaternion<f64>) -> [f64; 4] {
    let v = [q.w, q.i, q.j, q.k];
    if q.w < 0.0 {
        v.map(|x| -x)
    } else {
        v
    }
}

impl FurnitureOneLeg {
    /// An env with the default config, loading the model. Errors with [`EnvError::Physics`] if
    /// the model does not load.
    pub fn new() -> Result<Self, EnvError> {
        Self::with_model(OneLegConfig::default(), load_model()?)
    }

    /// An env for `config` on a shared model (from [`load_model`]). Errors with
    /// [`EnvError::Physics`] when the model lacks the scene's joints, bodies or actuators, and
    /// [`EnvError::InvalidSpec`] for an invalid config (zero steps, non-positive limits, a
    /// workspace with `low > high`, bad gripper, thread or reset parameters, an invalid OSC
    /// config, image observations that cannot be served, or reset ranges that admit no start).
    pub fn with_model(config: OneLegConfig, model: Arc<Model>) -> Result<Self, EnvError> {
        config.validate()?;
        let control = crate::panda::control_error("OneLegConfig controllers");
        let arm = Arm::panda(&model).map_err(control)?;
        let osc = Osc::new(config.osc.clone(), *arm.limits(), RESET_JOINTS).map_err(control)?;
        let ids = Ids {
            plate: model.joint("plate")?,
            leg: model.joint("leg")?,
            plate_body: model.body("plate")?,
            leg_body: model.body("leg")?,
            fingers: [model.joint("finger_joint1")?, model.joint("finger_joint2")?],
            gripper: model.check(model.actuator("gripper")?)?,
        };
        model.key("reset")?;
        let cameras = match &config.images {
            Some(im) => Some(CameraRig::from_config(
                "OneLegConfig.images",
                &model,
                im,
                &DEFAULT_CAMERAS,
            )?),
            None => None,
        };
        let inf = f64::INFINITY;
        let dp = config.max_delta_pos;
        let mut spec = EnvSpec {
            name: "FurnitureOneLeg".into(),
            action: ArraySpec::new(
                "action",
                [[-dp; 3].as_slice(), &[-1.0; 6], &[-1.0]].concat(),
                [[dp; 3].as_slice(), &[1.0; 6], &[1.0]].concat(),
            )?,
            observation: vec![
                ArraySpec::new(
                    "proprio",
                    [[-inf; 3].as_slice(), &[-1.0; 6], &[-inf; 6], &[0.0]].concat(),
                    [[inf; 3].as_slice(), &[1.0; 6], &[inf; 6], &[0.09]].concat(),
                )?,
                ArraySpec::new(
                    "privileged",
                    [[-inf; 3].as_slice(), &[-1.0; 4], &[-inf; 3], &[-1.0; 4]].concat(),
                    [[inf; 3].as_slice(), &[1.0; 4], &[inf; 3], &[1.0; 4]].concat(),
                )?,
            ],
            control_hz: 1.0 / (model.timestep() * config.substeps as f64),
            max_steps: config.max_steps,
        };
        if let Some(rig) = &cameras {
            spec.observation.extend(rig.specs());
        }
        let data = Data::new(&model)?;
        let task = OneLegTask::new(config.reset.clone());
        task.sample_start(0)?;
        Ok(Self {
            task,
            config,
            spec,
            data,
            arm,
            osc,
            ids,
            cameras,
            log: ControlLog::default(),
            grip_closed: false,
            step: 0,
            started: false,
            done: false,
        })
    }

    /// What the controller did since construction or the last
    /// [`FurnitureOneLeg::take_control_log`]: physics steps, QP fallbacks, and every physics
    /// step's controls and thread wrenches if recording.
    pub fn control_log(&self) -> &ControlLog {
        &self.log
    }

    /// Returns the control log and starts a new one, which records every physics step's
    /// controls and thread wrenches if `record` (a replay baseline for benchmarks).
    pub fn take_control_log(&mut self, record: bool) -> ControlLog {
        self.log.take(record)
    }

    /// The config.
    pub fn config(&self) -> &OneLegConfig {
        &self.config
    }

    /// The reset distribution and success test.
    pub fn task(&self) -> &OneLegTask {
        &self.task
    }

    /// The simulation (read-only: for rendering and inspection).
    pub fn data(&self) -> &Data {
        &self.data
    }

    /// The cameras of the image observations (`None` when images are off).
    pub fn cameras(&self) -> Option<&CameraRig> {
        self.cameras.as_ref()
    }

    /// Steps taken in the current episode.
    pub fn steps(&self) -> usize {
        self.step
    }

    /// Whether the gripper's last accepted command was "close".
    pub fn gripper_closed(&self) -> bool {
        self.grip_closed
    }

    /// The end-effector (site `tcp`) pose (world). Errors with [`EnvError::Physics`].
    pub fn ee_pose(&self) -> Result<Pose, EnvError> {
        let site = self.arm.site();
        Ok(Pose::from_pos_mat(
            self.data.site_xpos(site)?,
            &self.data.site_xmat(site)?,
        ))
    }

    fn part_pose(&self, joint: JointId) -> Result<PartPose, EnvError> {
        let q = self.data.joint_qpos(joint)?;
        let quat = w_positive(task::unit([q[3], q[4], q[5], q[6]]));
        Ok(([q[0], q[1], q[2]], quat))
    }

    fn part_state(&self, joint: JointId) -> Result<PartState, EnvError> {
        let (pos, quat) = self.part_pose(joint)?;
        let v = self.data.joint_qvel(joint)?;
        let rot = task::unit(quat);
        Ok(PartState {
            pos: Vector3::from(pos),
            rot,
            vel: Vector3::new(v[0], v[1], v[2]),
            // A free joint's angular velocity is in the body frame.
            omega: rot * Vector3::new(v[3], v[4], v[5]),
        })
    }

    /// The leg's pose (m, w-x-y-z with w ≥ 0, world). Errors with [`EnvError::Physics`].
    pub fn leg_pose(&self) -> Result<PartPose, EnvError> {
        self.part_pose(self.ids.leg)
    }

    /// The plate's pose (m, w-x-y-z with w ≥ 0, world). Errors with [`EnvError::Physics`].
    pub fn plate_pose(&self) -> Result<PartPose, EnvError> {
        self.part_pose(self.ids.plate)
    }

    /// The gripper width (m, sum of the finger joints). Errors with [`EnvError::Physics`].
    pub fn gripper_width(&self) -> Result<f64, EnvError> {
        Ok(self.data.joint_qpos(self.ids.fingers[0])?[0]
            + self.data.joint_qpos(self.ids.fingers[1])?[0])
    }

    /// Where the stud stands in hole `hole` (0–3, see [`task::HOLES`]). Errors with
    /// [`EnvError::Physics`].
    pub fn thread_state(&self, hole: usize) -> Result<ThreadState, EnvError> {
        Ok(screw::thread_state(
            &self.part_state(self.ids.plate)?,
            &self.part_state(self.ids.leg)?,
            hole % 4,
        ))
    }

    /// Whether the success test holds in the current state. Errors with [`EnvError::Physics`].
    pub fn is_success(&self) -> Result<bool, EnvError> {
        Ok(task::leg_assembled(&self.plate_pose()?, &self.leg_pose()?))
    }

    fn observe(&self) -> Result<Observation, EnvError> {
        let state = self
            .arm
            .state(&self.data)
            .map_err(|e| EnvError::Physics(mj::Error::InvalidArgument(e.to_string())))?;
        let ee = state.pose;
        let r6 = rot6d::to_rot6d(&task::unit(ee.quat));
        let tw = state.twist();
        let (lp, lq) = self.leg_pose()?;
        let (pp, pq) = self.plate_pose()?;
        let images = match &self.cameras {
            Some(rig) => rig.render(&self.data)?,
            None => Vec::new(),
        };
        let mut proprio = Vec::with_capacity(16);
        proprio.extend_from_slice(&ee.pos);
        proprio.extend_from_slice(&r6);
        proprio.extend(tw.iter());
        proprio.push(self.gripper_width()?);
        Ok(Observation {
            proprio,
            privileged: [lp.as_slice(), &lq, &pp, &pq].concat(),
            images,
        })
    }

    /// Places the episode at `start` (arm at [`RESET_JOINTS`], fingers open, at rest; the parts
    /// lying at `start`) without sampling. Errors with [`EnvError::Physics`].
    pub fn reset_to(&mut self, start: OneLegStart) -> Result<Observation, EnvError> {
        self.reset_with_parts(start.plate_pose(), start.leg_pose())
    }

    /// Places the arm at [`RESET_JOINTS`] (fingers open, at rest) and the parts at the given
    /// poses (m, w-x-y-z, world; quaternions normalized), at rest — e.g. the leg standing in a
    /// hole. Errors with [`EnvError::Physics`] (also for a NaN or zero pose, as
    /// [`mj::Error::InvalidArgument`]).
    pub fn reset_with_parts(
        &mut self,
        plate: PartPose,
        leg: PartPose,
    ) -> Result<Observation, EnvError> {
        let qpos = |(p, q): PartPose| -> Result<[f64; 7], EnvError> {
            let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            if !(norm > 0.0 && norm.is_finite()) || p.iter().any(|v| !v.is_finite()) {
                return Err(EnvError::Physics(mj::Error::InvalidArgument(format!(
                    "part pose {p:?}, {q:?} is not a finite pose"
                ))));
            }
            Ok([
                p[0],
                p[1],
                p[2],
                q[0] / norm,
                q[1] / norm,
                q[2] / norm,
                q[3] / norm,
            ])
        };
        let (plate, leg) = (qpos(plate)?, qpos(leg)?);
        self.data.reset_keyframe("reset")?;
        self.data.set_joint_qpos(self.ids.plate, &plate)?;
        self.data.set_joint_qpos(self.ids.leg, &leg)?;
        self.data.forward()?;
        self.grip_closed = false;
        self.step = 0;
        self.started = true;
        self.done = false;
        self.observe()
    }

    /// The OSC target of an action (already checked): position and rotation limits, workspace.
    fn target_of(&self, a: &[f64]) -> Result<Pose, EnvError> {
        let bad = |reason: String| EnvError::InvalidSpec {
            name: "FurnitureOneLeg action".into(),
            reason,
        };
        let delta = rot6d::from_rot6d(&a[3..9]).map_err(bad)?;
        let ee = self.ee_pose()?;
        let mut dp = Vector3::new(a[0], a[1], a[2]);
        let largest = dp.amax();
        if largest > self.config.max_delta_pos {
            dp *= self.config.max_delta_pos / largest;
        }
        let mut rv = delta.scaled_axis();
        let angle = rv.norm();
        if angle > self.config.max_delta_rot {
            rv *= self.config.max_delta_rot / angle;
        }
        let rot = task::unit(ee.quat) * UnitQuaternion::from_scaled_axis(rv);
        let [lo, hi] = self.config.workspace;
        let mut pos = [ee.pos[0] + dp.x, ee.pos[1] + dp.y, ee.pos[2] + dp.z];
        for k in 0..3 {
            pos[k] = pos[k].clamp(lo[k], hi[k]);
        }
        Ok(Pose::new(pos, [rot.w, rot.i, rot.j, rot.k]))
    }

    /// Applies the thread coupling's wrench for the current state to `xfrc_applied` (leg and
    /// plate), for the hole the stud is engaged in, if any.
    fn apply_screw(&mut self) -> Result<(), EnvError> {
        let (lb, pb) = (self.ids.leg_body.index(), self.ids.plate_body.index());
        let mut wrench = screw::ThreadWrench::default();
        let mut at = Vector3::zeros();
        let mut plate_com = Vector3::zeros();
        if self.config.screw.enabled {
            let plate = self.part_state(self.ids.plate)?;
            let leg = self.part_state(self.ids.leg)?;
            for hole in 0..4 {
                let s = screw::thread_state(&plate, &leg, hole);
                if screw::engaged(&self.config.screw, &s) {
                    let w = screw::thread_wrench(&self.config.screw, &s, &plate.rot);
                    let c = screw::centring_wrench(&self.config.screw, &s, &plate, &leg);
                    wrench = screw::ThreadWrench {
                        force: w.force + c.force,
                        torque: w.torque + c.torque,
                    };
                    break;
                }
            }
            // The wrenches are about the leg frame origin; move them to its centre of mass.
            let com = Vector3::from(self.data.body_xipos(self.ids.leg_body)?);
            wrench.torque += (leg.pos - com).cross(&wrench.force);
            at = com;
            plate_com = Vector3::from(self.data.body_xipos(self.ids.plate_body)?);
        }
        // The plate takes the opposite wrench.
        let plate_torque = -wrench.torque + (at - plate_com).cross(&(-wrench.force));
        let x = self.data.xfrc_applied_mut();
        x[lb * 6..lb * 6 + 3].copy_from_slice(wrench.force.as_slice());
        x[lb * 6 + 3..lb * 6 + 6].copy_from_slice(wrench.torque.as_slice());
        x[pb * 6..pb * 6 + 3].copy_from_slice((-wrench.force).as_slice());
        x[pb * 6 + 3..pb * 6 + 6].copy_from_slice(plate_torque.as_slice());
        Ok(())
    }

    /// Runs the controllers for one control step toward `target`; returns the failure reason if
    /// the step was cut short.
    fn run_substeps(&mut self, target: &OscTarget) -> Result<Option<String>, EnvError> {
        let sign = if self.grip_closed { -1.0 } else { 1.0 };
        let (force, damping) = (self.config.grip_force, self.config.grip_damping);
        let [f1, f2] = self.ids.fingers;
        for _ in 0..self.config.substeps {
            let result = (|| -> Result<(), ControlError> {
                self.data.step1()?;
                let state = self.arm.state(&self.data)?;
                let cmd = self.osc.compute(&state, target)?;
                self.arm.apply(&mut self.data, &cmd.tau)?;
                let rate = self.data.joint_qvel(f1)?[0] + self.data.joint_qvel(f2)?[0];
                self.data.ctrl_mut()[self.ids.gripper] = sign * force - damping * rate;
                self.log.record(&cmd.path, self.data.ctrl());
                Ok(())
            })();
            let result = result.and_then(|()| {
                self.apply_screw().map_err(|e| match e {
                    EnvError::Physics(e) => ControlError::Mujoco(e),
                    other => ControlError::Mujoco(mj::Error::InvalidArgument(other.to_string())),
                })?;
                self.log.record_wrenches(self.data.xfrc_applied());
                self.data.step2().map_err(ControlError::Mujoco)
            });
            match result {
                Ok(()) => {}
                Err(ControlError::Mujoco(mj::Error::Step(e))) => return Ok(Some(e.to_string())),
                Err(ControlError::Mujoco(e)) => {
                    self.done = true;
                    return Err(e.into());
                }
                Err(other) => return Ok(Some(format!("controller failed: {other}"))),
            }
        }
        Ok(None)
    }
}

impl Env for FurnitureOneLeg {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64) -> Result<Observation, EnvError> {
        let start = self.task.sample_start(seed)?;
        self.reset_to(start)
    }

    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError> {
        if !self.started {
            return Err(EnvError::NotReset);
        }
        if self.done {
            return Err(EnvError::EpisodeOver { step: self.step });
        }
        self.spec.action.check(action)?;
        let pose = self.target_of(action)?;
        let g = action[9];
        if g > self.config.grip_deadband {
            self.grip_closed = true;
        } else if g < -self.config.grip_deadband {
            self.grip_closed = false;
        }
        let failure = self.run_substeps(&OscTarget::hold(pose))?;
        self.data.forward()?;
        self.step += 1;
        let success = failure.is_none() && self.is_success()?;
        let truncated = !success && self.step >= self.spec.max_steps;
        self.done = success || truncated || failure.is_some();
        Ok(Step {
            obs: self.observe()?,
            success,
            done: self.done,
            truncated,
            failure,
        })
    }

    fn observation(&self) -> Result<Observation, EnvError> {
        if !self.started {
            return Err(EnvError::NotReset);
        }
        self.observe()
    }

    fn snapshot(&self) -> Result<EnvState, EnvError> {
        if !self.started {
            return Err(EnvError::NotReset);
        }
        // The OSC target is recomputed from each action and the thread coupling from the
        // current state; the gripper's last accepted command is the only controller state.
        Ok(EnvState {
            physics: self.data.snapshot()?,
            step: self.step,
            done: self.done,
            task: vec![if self.grip_closed { 1.0 } else { 0.0 }],
        })
    }

    fn restore(&mut self, state: &EnvState) -> Result<Observation, EnvError> {
        let grip_ok = state.task.len() == 1 && (state.task[0] == 0.0 || state.task[0] == 1.0);
        if !grip_ok || state.step > self.spec.max_steps {
            return Err(EnvError::ForeignState(format!(
                "task variables {:?} at step {} do not belong to {} (one gripper flag 0 or 1, \
                 max {} steps)",
                state.task, state.step, self.spec.name, self.spec.max_steps
            )));
        }
        self.data.restore(&state.physics)?;
        self.data.forward()?;
        self.data.restore(&state.physics)?;
        self.grip_closed = state.task[0] == 1.0;
        self.step = state.step;
        self.done = state.done;
        self.started = true;
        self.observe()
    }
}
