//! Push-T: push a T-shaped block to a goal pose with a planar cylindrical pusher.
//!
//! One MuJoCo scene (`models/pusht.xml`), two variants ([`Variant::M`], ManiSkill-like, and
//! [`Variant::D`], Drake-like) that differ in action semantics, layout, success test and time
//! limit ([`PushTConfig`]). The env runs at 10 Hz; each step servos the pusher's two slide
//! joints to a target for 20 physics steps of 5 ms.
//!
//! Observation: `proprio` = pusher (x, y, yaw = 0) in m/rad, world frame; `privileged` = T
//! pose (x, y, yaw) of the T frame (see [`geometry::TEE_RECTS`]). The goal pose is fixed per
//! variant and published by [`PushT::config`].
//!
//! Images (feature `render`): with [`PushTConfig::images`] set, every observation also carries
//! one RGB8 [`CameraFrame`](olx_core::env::CameraFrame) per configured camera, in order, and the
//! spec publishes each as `"<camera>_image"` of shape `[height, width, 3]`. Frames are rendered
//! by a per-thread renderer cache (see [`crate::camera`]), so a `PushT` stays `Send` and
//! parallel envs each render with their own thread's GL context.
//!
//! ```
//! use olx_core::env::Env;
//! use olx_tasks::pusht::{PushT, Variant};
//!
//! let mut env = PushT::new(Variant::M)?;
//! let obs = env.reset(7)?;
//! assert_eq!(obs.proprio.len(), 3);
//! let step = env.step(&[0.01, -0.02])?; // move 1 cm in +x, 2 cm in −y
//! assert!(!step.done);
//! # Ok::<(), olx_core::env::EnvError>(())
//! ```

pub mod geometry;
pub mod overlap;
pub mod task;

pub use geometry::Pose2;
pub use task::{ImageObsConfig, PushTConfig, PushTTask, Variant, DEFAULT_CAMERAS};

use crate::camera::CameraRig;

use olx_core::env::{ArraySpec, Env, EnvError, EnvSpec, EnvState, Observation, Step};
use olx_core::mj::{self, BodyId, Data, JointId, Model};
use std::sync::Arc;

/// The scene's MJCF, embedded at build time.
pub const MODEL_XML: &str = include_str!("../../../models/pusht.xml");

/// Loads the Push-T MuJoCo model (share it between envs with [`PushT::with_model`]).
/// Errors with [`mj::Error::Load`] if MuJoCo rejects the MJCF.
pub fn load_model() -> Result<Arc<Model>, mj::Error> {
    Ok(Arc::new(Model::from_xml_str(MODEL_XML, None)?))
}

/// Cosine of the largest tilt of the T before the episode counts as failed (15°).
const MAX_TILT_COS: f64 = 0.965_925_826_289_068_3;

#[derive(Debug, Clone, Copy)]
struct Ids {
    pusher_x: JointId,
    pusher_y: JointId,
    tee: JointId,
    goal_mocap: usize,
}

/// The Push-T environment (implements [`Env`]).
///
/// Actions (m, world frame): variant M, a displacement `[dx, dy]` of the pusher target from
/// the *measured* pusher position, each clipped to ±`max_delta` (5 cm); variant D, an
/// absolute target `[x, y]` clipped to the pusher's workspace. NaN or wrong-length actions
/// error without changing anything.
#[derive(Debug)]
pub struct PushT {
    task: PushTTask,
    spec: EnvSpec,
    data: Data,
    ids: Ids,
    workspace: [[f64; 2]; 2],
    cameras: Option<CameraRig>,
    step: usize,
    started: bool,
    done: bool,
}

impl PushT {
    /// A Push-T env of `variant` with its default config, loading the model.
    /// Errors with [`EnvError::Physics`] if the model does not load.
    pub fn new(variant: Variant) -> Result<Self, EnvError> {
        Self::with_model(PushTConfig::of(variant), load_model()?)
    }

    /// A Push-T env for `config` on a shared model (from [`load_model`]; envs on the same model
    /// can exchange snapshots). Errors with [`EnvError::Physics`] when the model lacks the
    /// scene's joints or bodies, and [`EnvError::InvalidSpec`] for a config with zero
    /// `substeps`, zero `max_steps` or a non-positive `max_delta`, and for image observations
    /// that cannot be served (built without the `render` feature, an unknown or repeated
    /// camera — the message lists the model's cameras —, an empty camera list, or a size
    /// outside the model's offscreen buffer; see [`CameraRig::new`]). No GL context is made
    /// here: the renderer is created on the first observation.
    pub fn with_model(config: PushTConfig, model: Arc<Model>) -> Result<Self, EnvError> {
        if config.substeps == 0
            || config.max_steps == 0
            || config.max_delta.is_nan()
            || config.max_delta <= 0.0
        {
            return Err(EnvError::InvalidSpec {
                name: "PushTConfig".into(),
                reason: format!(
                    "substeps {}, max_steps {} and max_delta {} must be positive",
                    config.substeps, config.max_steps, config.max_delta
                ),
            });
        }
        let goal_body: BodyId = model.body("goal")?;
        let ids = Ids {
            pusher_x: model.joint("pusher_x")?,
            pusher_y: model.joint("pusher_y")?,
            tee: model.joint("tee")?,
            goal_mocap: model.body_mocap_index(goal_body)?.ok_or_else(|| {
                mj::Error::InvalidArgument(
                    "body \"goal\" of the Push-T model is not a mocap body".into(),
                )
            })?,
        };
        let range = |name: &str| -> Result<[f64; 2], EnvError> {
            let id = model.actuator(name)?;
            model
                .actuator_ctrlrange(id)?
                .ok_or_else(|| EnvError::InvalidSpec {
                    name: name.into(),
                    reason: "the pusher actuator needs a ctrlrange (its workspace)".into(),
                })
        };
        let (rx, ry) = (range("pusher_x")?, range("pusher_y")?);
        let workspace = [[rx[0], ry[0]], [rx[1], ry[1]]];
        let action = match config.variant {
            Variant::M => ArraySpec::new(
                "action",
                vec![-config.max_delta; 2],
                vec![config.max_delta; 2],
            )?,
            Variant::D => ArraySpec::new("action", workspace[0].to_vec(), workspace[1].to_vec())?,
        };
        let cameras = match &config.images {
            Some(im) => Some(CameraRig::from_config(
                "PushTConfig.images",
                &model,
                im,
                &DEFAULT_CAMERAS,
            )?),
            None => None,
        };
        let pi = std::f64::consts::PI;
        let mut spec = EnvSpec {
            name: match config.variant {
                Variant::M => "PushT-M".into(),
                Variant::D => "PushT-D".into(),
            },
            action,
            observation: vec![
                ArraySpec::new(
                    "proprio",
                    vec![workspace[0][0], workspace[0][1], -pi],
                    vec![workspace[1][0], workspace[1][1], pi],
                )?,
                ArraySpec::new(
                    "privileged",
                    vec![f64::NEG_INFINITY, f64::NEG_INFINITY, -pi],
                    vec![f64::INFINITY, f64::INFINITY, pi],
                )?,
            ],
            control_hz: 1.0 / (model.timestep() * config.substeps as f64),
            max_steps: config.max_steps,
        };
        if let Some(rig) = &cameras {
            spec.observation.extend(rig.specs());
        }
        let data = Data::new(&model)?;
        Ok(Self {
            task: PushTTask::new(config),
            spec,
            data,
            ids,
            workspace,
            cameras,
            step: 0,
            started: false,
            done: false,
        })
    }

    /// The variant's config (goal pose, pusher start, thresholds).
    pub fn config(&self) -> &PushTConfig {
        self.task.config()
    }

    /// The success test and reset distribution.
    pub fn task(&self) -> &PushTTask {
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

    /// Pusher workspace `[[x_min, y_min], [x_max, y_max]]` (m), from the actuators' ctrlrange.
    pub fn workspace(&self) -> [[f64; 2]; 2] {
        self.workspace
    }

    /// Current pusher position (m, world).
    pub fn pusher_xy(&self) -> Result<[f64; 2], EnvError> {
        let x = self.data.joint_qpos(self.ids.pusher_x)?[0];
        let y = self.data.joint_qpos(self.ids.pusher_y)?[0];
        Ok([x, y])
    }

    /// Current T pose (m, rad, world) and the cosine of its tilt from upright.
    fn tee_state(&self) -> Result<(Pose2, f64), EnvError> {
        let q = self.data.joint_qpos(self.ids.tee)?;
        let (w, x, y, z) = (q[3], q[4], q[5], q[6]);
        let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
        let up = 1.0 - 2.0 * (x * x + y * y);
        Ok((Pose2::new(q[0], q[1], yaw), up))
    }

    /// Current T pose (m, rad, world frame).
    pub fn tee_pose(&self) -> Result<Pose2, EnvError> {
        Ok(self.tee_state()?.0)
    }

    fn observe(&self) -> Result<Observation, EnvError> {
        let p = self.pusher_xy()?;
        let t = self.tee_pose()?;
        let images = match &self.cameras {
            Some(rig) => rig.render(&self.data)?,
            None => Vec::new(),
        };
        Ok(Observation {
            proprio: vec![p[0], p[1], 0.0],
            privileged: vec![t.x, t.y, t.yaw],
            images,
        })
    }

    fn variant_code(&self) -> f64 {
        match self.config().variant {
            Variant::M => 0.0,
            Variant::D => 1.0,
        }
    }

    /// Places the episode at `tee` (pusher at its start, at rest) without sampling: for tests
    /// and for replaying a recorded initial state. Errors with [`EnvError::Physics`].
    pub fn reset_to(&mut self, tee: Pose2) -> Result<Observation, EnvError> {
        let c = self.task.config().clone();
        self.data.reset()?;
        let (s, co) = (tee.yaw / 2.0).sin_cos();
        let tq = [tee.x, tee.y, geometry::TEE_HALF_THICKNESS, co, 0.0, 0.0, s];
        let adr = self.data.model().joint_qposadr(self.ids.tee)?;
        let px = self.data.model().joint_qposadr(self.ids.pusher_x)?;
        let py = self.data.model().joint_qposadr(self.ids.pusher_y)?;
        {
            let qpos = self.data.qpos_mut();
            qpos[adr..adr + 7].copy_from_slice(&tq);
            qpos[px] = c.pusher_start[0];
            qpos[py] = c.pusher_start[1];
        }
        self.data.ctrl_mut().copy_from_slice(&c.pusher_start);
        let (gs, gc) = (c.goal.yaw / 2.0).sin_cos();
        let m = self.ids.goal_mocap;
        self.data.mocap_pos_mut()[3 * m..3 * m + 3].copy_from_slice(&[c.goal.x, c.goal.y, 0.0]);
        self.data.mocap_quat_mut()[4 * m..4 * m + 4].copy_from_slice(&[gc, 0.0, 0.0, gs]);
        self.data.forward()?;
        self.step = 0;
        self.started = true;
        self.done = false;
        self.observe()
    }
}

impl Env for PushT {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64) -> Result<Observation, EnvError> {
        let tee = self.task.sample_tee(seed);
        self.reset_to(tee)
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
        let target = match self.config().variant {
            Variant::M => {
                let p = self.pusher_xy()?;
                [p[0] + a[0], p[1] + a[1]]
            }
            Variant::D => [a[0], a[1]],
        };
        let ws = self.workspace;
        let target = [
            target[0].clamp(ws[0][0], ws[1][0]),
            target[1].clamp(ws[0][1], ws[1][1]),
        ];
        self.data.ctrl_mut().copy_from_slice(&target);
        let mut failure = None;
        for _ in 0..self.config().substeps {
            match self.data.step() {
                Ok(()) => {}
                Err(mj::Error::Step(e)) => {
                    failure = Some(e.to_string());
                    break;
                }
                Err(e) => {
                    self.done = true;
                    return Err(e.into());
                }
            }
        }
        self.step += 1;
        let (tee, up) = self.tee_state()?;
        if failure.is_none() && up < MAX_TILT_COS {
            failure = Some(format!(
                "the T tipped over (tilt {:.1}°)",
                up.clamp(-1.0, 1.0).acos().to_degrees()
            ));
        }
        let success = failure.is_none() && self.task.success(&tee, self.pusher_xy()?);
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
        Ok(EnvState {
            physics: self.data.snapshot()?,
            step: self.step,
            done: self.done,
            task: vec![self.variant_code()],
        })
    }

    fn restore(&mut self, state: &EnvState) -> Result<Observation, EnvError> {
        if state.task != [self.variant_code()] || state.step > self.spec.max_steps {
            return Err(EnvError::ForeignState(format!(
                "task variables {:?} at step {} do not belong to {} (max {} steps)",
                state.task, state.step, self.spec.name, self.spec.max_steps
            )));
        }
        self.data.restore(&state.physics)?;
        self.data.forward()?;
        self.step = state.step;
        self.done = state.done;
        self.started = true;
        self.observe()
    }
}
