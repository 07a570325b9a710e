//! GearInsertion: a Franka Panda picks up the large gear of a three-gear set and slides it onto
//! its shaft (IsaacLab's gear-assembly task, `models/gear_insertion.xml`).
//!
//! Timing: the policy runs at 30 Hz; each control step runs [`GearConfig::substeps`] = 16
//! physics steps of 1/480 s. (IsaacLab steps PhysX at 1/120 s with decimation 4. Here the OSC
//! of `olx_core` was tuned at 2 ms, the finger equality's time constant (5 ms) is under
//! 2·(1/120) s, and the explicit viscous term of the gripper drive is stable only for steps
//! under about 3 ms; MuJoCo's soft contacts also hold the 1 mm bore clearance better with fine
//! steps. 1/480 s keeps an integer decimation to exactly 30 Hz.)
//!
//! Action (7-D, each component clipped to [−1, 1]): `[dx, dy, dz, rx, ry, rz, g]`. The first
//! six, times [`GearConfig::action_scale`] (IsaacLab's `scale = 0.5`), displace the end
//! effector's target from its *measured* pose at the start of the step: position by
//! `0.5·(dx, dy, dz)` m, orientation by the world-frame rotation vector `0.5·(rx, ry, rz)` rad
//! (`R_target = exp(0.5 r) R_ee`). The target position is clamped to
//! [`GearConfig::workspace`]. An operational-space controller ([`Osc`], closed form with the
//! Clarabel QP as fallback when a torque or joint limit binds) tracks that target at every
//! physics step. `g > 0` opens the gripper, `g ≤ 0` closes it (binary, as IsaacLab's binary
//! gripper action): each finger is pushed with [`GearConfig::grip_force`] minus a viscous term
//! [`GearConfig::grip_damping`] times the width rate, so the fingers close at about 0.25 m/s
//! and squeeze a grasped hub with the full force. (A bare binary force lets the light fingers
//! reach metres per second and tunnel through the hub within one physics step.) The drive is
//! a function of the current state, so the env keeps no controller state between steps.
//!
//! Observation: `proprio` (9) = end-effector (site `tcp`) position (m, world), its orientation
//! quaternion w-x-y-z in the hemisphere of the top-down grasp `(0, 1, 0, 0)` (so it does not
//! flip sign around the poses the task uses), and the two finger joint positions (m, each
//! 0–0.04; their sum is the gap between the pads). `privileged` (11, for experts) = the large
//! gear's root position (m) and quaternion (w ≥ 0), the large shaft's foot (m), and the medium
//! gear's yaw (rad). Frames and the root convention: [`task`].
//!
//! Success: [`task::gear_on_shaft`], checked after every step, ends the episode. Time limit
//! 400 steps.
//!
//! ```
//! use olx_core::env::Env;
//! use olx_tasks::gear::GearInsertion;
//!
//! let mut env = GearInsertion::new()?;
//! let obs = env.reset(7)?;
//! assert_eq!((obs.proprio.len(), obs.privileged.len()), (9, 11));
//! let step = env.step(&[0.0, 0.0, -0.02, 0.0, 0.0, 0.0, 1.0])?; // 1 cm down, gripper open
//! assert!(!step.done);
//! # Ok::<(), olx_core::env::EnvError>(())
//! ```

pub mod task;

pub use task::{GearStart, GearTask, ResetRanges};

use crate::camera::CameraRig;
pub use crate::camera::ImageObsConfig;

use olx_core::control::{Arm, ControlError, ControlLog, Osc, OscConfig, OscTarget, Pose};
use olx_core::env::{ArraySpec, Env, EnvError, EnvSpec, EnvState, Observation, Step};
use olx_core::mj::{self, BodyId, Data, JointId, Model};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use std::sync::Arc;

/// The scene's MJCF (`models/gear_insertion.xml`), embedded at build time. It includes
/// [`ROBOT_XML`]; [`scene_xml`] splices the two into one document.
pub const MODEL_XML: &str = include_str!("../../../models/gear_insertion.xml");

pub use crate::panda::ROBOT_XML;

/// IsaacLab's ready pose of the arm (rad, joints 1–7), also the OSC's nullspace posture.
pub const READY_POSE: [f64; 7] = [0.0, -0.4, 0.0, -1.8, 0.0, 1.8, 0.785];

/// The scene as one self-contained MJCF document: [`MODEL_XML`] with its robot `<include>`
/// replaced by the children of [`ROBOT_XML`]'s `<mujocoinclude>` (what MuJoCo's include does),
/// so the model loads from memory without the `models/` directory. Errors with
/// [`mj::Error::InvalidArgument`] if either document lacks the expected element.
pub fn scene_xml() -> Result<String, mj::Error> {
    crate::panda::splice_robot(MODEL_XML, "gear_insertion.xml")
}

/// Loads the GearInsertion model from the embedded MJCF (share it between envs with
/// [`GearInsertion::with_model`]). Errors with [`mj::Error::Load`] if MuJoCo rejects it.
pub fn load_model() -> Result<Arc<Model>, mj::Error> {
    Ok(Arc::new(Model::from_xml_str(&scene_xml()?, None)?))
}

/// The cameras of [`ImageObsConfig::default`]'s laptop preset, in observation order: the
/// MJCF's `front`, `wrist` (on the hand) and `rear_left` (IsaacLab's two scene cameras and
/// the wrist).
pub const DEFAULT_CAMERAS: [&str; 3] = ["front", "wrist", "rear_left"];

/// Timing, action scaling, controllers and reset ranges of the env. Lengths in m.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct GearConfig {
    /// Time limit in control steps (IsaacLab's evaluation cap for Markovian-expert data: 400).
    pub max_steps: usize,
    /// Physics steps per control step (16 × 1/480 s = 1/30 s).
    pub substeps: usize,
    /// Scale of the six pose components of the action (IsaacLab's 0.5).
    pub action_scale: f64,
    /// Box `[[x, y, z]_min, [x, y, z]_max]` (m, world) the target position is clamped to.
    pub workspace: [[f64; 3]; 2],
    /// Reset distribution of the large gear.
    pub reset: ResetRanges,
    /// Operational-space controller (FurnitureBench's gains by default).
    pub osc: OscConfig,
    /// Force of the binary gripper on each finger (N; + opens, − closes).
    pub grip_force: f64,
    /// Viscous term of the gripper drive (N per m/s of width rate).
    pub grip_damping: f64,
    /// Camera images in every observation (needs olx-tasks' `render` feature); `None` (the
    /// default) for state-only observations.
    pub images: Option<ImageObsConfig>,
}

impl Default for GearConfig {
    fn default() -> Self {
        Self {
            max_steps: 400,
            substeps: 16,
            action_scale: 0.5,
            workspace: [[0.15, -0.6, 0.01], [0.8, 0.6, 0.8]],
            reset: ResetRanges::default(),
            osc: OscConfig::default(),
            grip_force: 10.0,
            grip_damping: 40.0,
            images: None,
        }
    }
}

impl GearConfig {
    /// The same config with image observations `images` (builder style).
    pub fn with_images(mut self, images: ImageObsConfig) -> Self {
        self.images = Some(images);
        self
    }

    fn validate(&self) -> Result<(), EnvError> {
        let bad = |reason: String| {
            Err(EnvError::InvalidSpec {
                name: "GearConfig".into(),
                reason,
            })
        };
        if self.substeps == 0 || self.max_steps == 0 {
            return bad(format!(
                "substeps {} and max_steps {} must be positive",
                self.substeps, self.max_steps
            ));
        }
        if !(self.action_scale > 0.0 && self.action_scale.is_finite()) {
            return bad(format!(
                "action_scale {} must be positive",
                self.action_scale
            ));
        }
        let [lo, hi] = self.workspace;
        if (0..3).any(|k| lo[k] > hi[k] || !lo[k].is_finite() || !hi[k].is_finite()) {
            return bad(format!("workspace {lo:?}..{hi:?} is not a box"));
        }
        let grip_ok = self.grip_force > 0.0
            && self.grip_force.is_finite()
            && self.grip_damping >= 0.0
            && self.grip_damping.is_finite();
        if !grip_ok {
            return bad(format!(
                "grip_force {} must be positive and grip_damping {} >= 0",
                self.grip_force, self.grip_damping
            ));
        }
        let r = &self.reset;
        for (name, [a, b]) in [("x", r.x), ("y", r.y), ("yaw", r.yaw)] {
            // Finite bounds first, so the order test sees no NaN.
            if !a.is_finite() || !b.is_finite() || a > b {
                return bad(format!("reset range {name} = [{a}, {b}] is not a range"));
            }
        }
        if !(r.clearance >= 0.0 && r.clearance.is_finite()) {
            return bad(format!("reset clearance {} must be >= 0", r.clearance));
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy)]
struct Ids {
    gear: JointId,
    base: BodyId,
    medium: BodyId,
    fingers: [JointId; 2],
    gripper: usize,
}

/// The GearInsertion environment (implements [`Env`]; see the module docs for the action,
/// observation and timing). Wrong-length or NaN actions error without changing anything.
#[derive(Debug)]
pub struct GearInsertion {
    config: GearConfig,
    task: GearTask,
    spec: EnvSpec,
    data: Data,
    arm: Arm<7>,
    osc: Osc<7>,
    ids: Ids,
    cameras: Option<CameraRig>,
    log: ControlLog,
    step: usize,
    started: bool,
    done: bool,
}

/// The top-down grasp orientation (w-x-y-z): the tool's z axis along world −z, its x along
/// world +x. The proprio quaternion is reported in this quaternion's hemisphere.
pub const TOP_DOWN: [f64; 4] = [0.0, 1.0, 0.0, 0.0];

fn hemisphere(q: [f64; 4], reference: [f64; 4]) -> [f64; 4] {
    let dot: f64 = q.iter().zip(reference).map(|(a, b)| a * b).sum();
    if dot < 0.0 {
        q.map(|v| -v)
    } else {
        q
    }
}

/// Yaw (rad) of a quaternion w-x-y-z about world z (of its x axis projected on the table).
pub fn yaw_of(q: [f64; 4]) -> f64 {
    let [w, x, y, z] = q;
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

impl GearInsertion {
    /// A GearInsertion env with the default config, loading the model. Errors with
    /// [`EnvError::Physics`] if the model does not load.
    pub fn new() -> Result<Self, EnvError> {
        Self::with_model(GearConfig::default(), load_model()?)
    }

    /// An env for `config` on a shared model (from [`load_model`]; envs on the same model can
    /// exchange snapshots). Errors with [`EnvError::Physics`] when the model lacks the scene's
    /// joints, bodies, sites or actuators; [`EnvError::InvalidSpec`] for zero `substeps` or
    /// `max_steps`, a non-positive `action_scale`, a workspace or reset range with
    /// `low > high`, an invalid OSC or gripper config (the controller's message), and image
    /// observations that cannot be served (see [`CameraRig::new`]), a non-positive grip force
    /// or a negative grip damping, and reset ranges whose draws all put the gear on the base
    /// plate (see [`GearTask::sample_start`]).
    pub fn with_model(config: GearConfig, model: Arc<Model>) -> Result<Self, EnvError> {
        config.validate()?;
        let control = crate::panda::control_error("GearConfig controllers");
        let arm = Arm::panda(&model).map_err(control)?;
        let osc = Osc::new(config.osc.clone(), *arm.limits(), READY_POSE).map_err(control)?;
        let ids = Ids {
            gear: model.joint("large_gear")?,
            base: model.body("gear_base")?,
            medium: model.body("medium_gear")?,
            fingers: [model.joint("finger_joint1")?, model.joint("finger_joint2")?],
            gripper: model.check(model.actuator("gripper")?)?,
        };
        model.key("ready")?;
        let cameras = match &config.images {
            Some(im) => Some(CameraRig::from_config(
                "GearConfig.images",
                &model,
                im,
                &DEFAULT_CAMERAS,
            )?),
            None => None,
        };
        let inf = f64::INFINITY;
        let mut spec = EnvSpec {
            name: "GearInsertion".into(),
            action: ArraySpec::new("action", vec![-1.0; 7], vec![1.0; 7])?,
            observation: vec![
                ArraySpec::new(
                    "proprio",
                    [[-inf; 3].as_slice(), &[-1.0; 4], &[0.0; 2]].concat(),
                    [[inf; 3].as_slice(), &[1.0; 4], &[0.04; 2]].concat(),
                )?,
                ArraySpec::new(
                    "privileged",
                    [[-inf; 3].as_slice(), &[-1.0; 4], &[-inf; 3], &[-PI]].concat(),
                    [[inf; 3].as_slice(), &[1.0; 4], &[inf; 3], &[PI]].concat(),
                )?,
            ],
            control_hz: 1.0 / (model.timestep() * config.substeps as f64),
            max_steps: config.max_steps,
        };
        if let Some(rig) = &cameras {
            spec.observation.extend(rig.specs());
        }
        let data = Data::new(&model)?;
        let task = GearTask::new(config.reset.clone());
        // Reset ranges that (almost) never admit a start fail here, not at the first reset.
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
            step: 0,
            started: false,
            done: false,
        })
    }

    /// What the controller did since construction or the last
    /// [`GearInsertion::take_control_log`]: physics steps, QP fallbacks, and every physics
    /// step's controls if recording.
    pub fn control_log(&self) -> &ControlLog {
        &self.log
    }

    /// Returns the control log and starts a new one, which records every physics step's
    /// controls if `record` (a replay baseline for benchmarks; `nu` floats per physics step).
    pub fn take_control_log(&mut self, record: bool) -> ControlLog {
        self.log.take(record)
    }

    /// The config.
    pub fn config(&self) -> &GearConfig {
        &self.config
    }

    /// The reset distribution and success test.
    pub fn task(&self) -> &GearTask {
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

    /// The end-effector (site `tcp`) pose (world). Errors with [`EnvError::Physics`] for a
    /// poisoned simulation.
    pub fn ee_pose(&self) -> Result<Pose, EnvError> {
        let site = self.arm.site();
        Ok(Pose::from_pos_mat(
            self.data.site_xpos(site)?,
            &self.data.site_xmat(site)?,
        ))
    }

    /// The large gear's root pose (m, w-x-y-z, world; see [`task`] for the root convention).
    /// Errors with [`EnvError::Physics`] for a poisoned simulation.
    pub fn gear_pose(&self) -> Result<([f64; 3], [f64; 4]), EnvError> {
        let q = self.data.joint_qpos(self.ids.gear)?;
        let quat = hemisphere([q[3], q[4], q[5], q[6]], [1.0, 0.0, 0.0, 0.0]);
        Ok(([q[0], q[1], q[2]], quat))
    }

    /// The finger joint positions (m, each 0–0.04). Errors with [`EnvError::Physics`].
    pub fn fingers(&self) -> Result<[f64; 2], EnvError> {
        Ok([
            self.data.joint_qpos(self.ids.fingers[0])?[0],
            self.data.joint_qpos(self.ids.fingers[1])?[0],
        ])
    }

    /// The large shaft's foot (m, world), from the base body's pose in the simulation.
    /// Errors with [`EnvError::Physics`].
    pub fn shaft(&self) -> Result<[f64; 3], EnvError> {
        Ok(task::shaft_position(
            self.data.body_xpos(self.ids.base)?,
            self.data.body_xquat(self.ids.base)?,
        ))
    }

    /// Whether the success test holds in the current state. Errors with [`EnvError::Physics`].
    pub fn is_success(&self) -> Result<bool, EnvError> {
        let (pos, quat) = self.gear_pose()?;
        Ok(task::gear_on_shaft(
            task::bore_position(pos, quat),
            self.shaft()?,
        ))
    }

    fn observe(&self) -> Result<Observation, EnvError> {
        let ee = self.ee_pose()?;
        let q = hemisphere(ee.quat, TOP_DOWN);
        let f = self.fingers()?;
        let (gp, gq) = self.gear_pose()?;
        let shaft = self.shaft()?;
        let medium_yaw = yaw_of(self.data.body_xquat(self.ids.medium)?);
        let images = match &self.cameras {
            Some(rig) => rig.render(&self.data)?,
            None => Vec::new(),
        };
        Ok(Observation {
            proprio: vec![
                ee.pos[0], ee.pos[1], ee.pos[2], q[0], q[1], q[2], q[3], f[0], f[1],
            ],
            privileged: vec![
                gp[0], gp[1], gp[2], gq[0], gq[1], gq[2], gq[3], shaft[0], shaft[1], shaft[2],
                medium_yaw,
            ],
            images,
        })
    }

    /// Places the episode at `start` (arm at [`READY_POSE`] with the fingers open, at rest;
    /// the large gear lying flat at `start`) without sampling: for tests and for replaying a
    /// recorded initial state. Errors with [`EnvError::Physics`].
    pub fn reset_to(&mut self, start: GearStart) -> Result<Observation, EnvError> {
        let p = start.position();
        let q = start.quaternion();
        self.reset_with_gear(p, q)
    }

    /// Places the arm at [`READY_POSE`] (fingers open, at rest) and the large gear's root at
    /// `pos`, `quat` (m, w-x-y-z, world; the quaternion is normalized), at rest — e.g. on its
    /// shaft. Errors with [`EnvError::Physics`] (also for a NaN or zero pose, as
    /// [`mj::Error::InvalidArgument`]).
    pub fn reset_with_gear(
        &mut self,
        pos: [f64; 3],
        quat: [f64; 4],
    ) -> Result<Observation, EnvError> {
        let norm = quat.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(norm > 0.0 && norm.is_finite()) || pos.iter().any(|v| !v.is_finite()) {
            return Err(EnvError::Physics(mj::Error::InvalidArgument(format!(
                "gear pose {pos:?}, {quat:?} is not a finite pose"
            ))));
        }
        self.data.reset_keyframe("ready")?;
        let qpos = [
            pos[0],
            pos[1],
            pos[2],
            quat[0] / norm,
            quat[1] / norm,
            quat[2] / norm,
            quat[3] / norm,
        ];
        self.data.set_joint_qpos(self.ids.gear, &qpos)?;
        self.data.forward()?;
        self.step = 0;
        self.started = true;
        self.done = false;
        self.observe()
    }

    /// Runs the controllers for one control step toward `target` with `grip`; returns the
    /// failure reason if the step was cut short.
    fn run_substeps(&mut self, target: &OscTarget, open: bool) -> Result<Option<String>, EnvError> {
        let sign = if open { 1.0 } else { -1.0 };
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
                self.data.step2()?;
                Ok(())
            })();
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

impl Env for GearInsertion {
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
        let a = self.spec.action.clip(action);
        let s = self.config.action_scale;
        let ee = self.ee_pose()?;
        let [lo, hi] = self.config.workspace;
        let mut pose = ee
            .offset(
                [s * a[0], s * a[1], s * a[2]],
                [s * a[3], s * a[4], s * a[5]],
            )
            .map_err(|e| EnvError::Physics(mj::Error::InvalidArgument(e.to_string())))?;
        for k in 0..3 {
            pose.pos[k] = pose.pos[k].clamp(lo[k], hi[k]);
        }
        let failure = self.run_substeps(&OscTarget::hold(pose), a[6] > 0.0)?;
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
        // The controllers keep no state between steps (the OSC target is recomputed from each
        // action, the gripper drive from the current width rate), so the physics state is the
        // whole episode state.
        Ok(EnvState {
            physics: self.data.snapshot()?,
            step: self.step,
            done: self.done,
            task: Vec::new(),
        })
    }

    fn restore(&mut self, state: &EnvState) -> Result<Observation, EnvError> {
        if !state.task.is_empty() || state.step > self.spec.max_steps {
            return Err(EnvError::ForeignState(format!(
                "task variables {:?} at step {} do not belong to {} (max {} steps)",
                state.task, state.step, self.spec.name, self.spec.max_steps
            )));
        }
        self.data.restore(&state.physics)?;
        self.data.forward()?;
        // `forward` also moves the constraint solver's warm start; put the snapshot's back so
        // the next step starts exactly where the original one did.
        self.data.restore(&state.physics)?;
        self.step = state.step;
        self.done = state.done;
        self.started = true;
        self.observe()
    }
}
