//! Franka Kitchen: a Franka Panda on a pedestal in a kitchen (relay-policy-learning's
//! `kitchen_relax-v1`, `models/kitchen.xml`) completes a plan of four of seven subtasks —
//! open the microwave, move the kettle, slide the cabinet door, flip the light switch, turn
//! the top or the bottom knob, open the hinge cabinet ([`Subtask`]).
//!
//! Timing: 12.5 Hz; each control step runs [`KitchenConfig::substeps`] = 40 physics steps of
//! 2 ms (the original's `frame_skip`).
//!
//! Action (9-D, each component clipped to [−1, 1]): normalized joint velocities of the seven
//! arm joints and the two fingers (the original's `Robot_VelAct`). The env turns `a` into a
//! velocity `v = 2a` (rad/s or m/s; [`KitchenConfig::velocity_scale`], clipped to ±10), and
//! that into position targets integrated from the **observed** (noisy) joint positions the
//! policy saw at the start of the step, `target = proprio + 0.08·v`, clipped to the position
//! servos' bounds. The MJCF's position actuators (kp 870 on joints 1–4, 120 on 5–7, 500 per
//! finger, with the original's force limits and joint damping) then track the targets for the
//! 40 physics steps. These are the original's actuators, not a PD computed here (see the
//! MJCF's header): the env keeps no controller state, the physics state is the whole state.
//! With joint damping 100 and kp 870 (time constant 0.115 s) a joint covers about half of its
//! target step within the 0.08 s, as in the original; and since every step integrates from the
//! observed position, a zero action lets the arm sag under gravity (the expert adds a gravity
//! feed-forward).
//!
//! Observation: `proprio` (9) = the robot's joint positions plus uniform noise
//! (±[`KitchenNoise::robot`] = ±0.01 by default, the original's `robot_noise_ratio` 0.1 ×
//! `pos_noise_amp` 0.1); `privileged` (122) = noisy object positions (±[`KitchenNoise::objects`]),
//! the true `qpos` and `qvel`, the plan's 28-D one-hot, the current subtask and the achieved
//! subtasks ([`layout`] has the slices). The noise of the observation after step `t` is drawn
//! from stream `1 + t` of the episode seed, so an observation is a function of the physics
//! state, the seed and the step (and `observation()` repeats it exactly).
//!
//! Plan and stages: [`Plan::sample`] draws four distinct subtasks from the reset seed. The
//! *stage* (the authors' oracle label) starts at the plan's first subtask and advances after a
//! step in which the current subtask is done and the arm is home (‖q_arm − [`RESET_ARM_QPOS`]‖
//! < [`KitchenConfig::home_tolerance`], true state).
//!
//! Success: at least 4 distinct subtasks within 0.3 of their goals at some step of the episode
//! (any order, plan or not), checked after every step; by default it ends the episode. Time
//! limit 280 steps (D4RL's horizon).
//!
//! ```
//! use olx_core::env::Env;
//! use olx_tasks::kitchen::{layout, Kitchen};
//!
//! let mut env = Kitchen::new()?;
//! let obs = env.reset(7)?;
//! assert_eq!((obs.proprio.len(), obs.privileged.len()), (9, layout::PRIVILEGED_LEN));
//! assert_eq!(obs.privileged[layout::PLAN].iter().sum::<f64>(), 4.0);
//! let step = env.step(&[0.0; 9])?; // hold (up to the observation noise)
//! assert!(!step.done);
//! # Ok::<(), olx_core::env::EnvError>(())
//! ```

pub mod layout;
pub mod subtask;

pub use subtask::{is_success, Plan, Subtask, SubtaskSet};

use crate::camera::CameraRig;
pub use crate::camera::ImageObsConfig;
use olx_core::env::{ArraySpec, Env, EnvError, EnvSpec, EnvState, Observation, Step};
use olx_core::mj::{self, Data, Model, SiteId};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use std::sync::Arc;

/// The scene's MJCF (`models/kitchen.xml`, self-contained), embedded at build time.
pub const MODEL_XML: &str = include_str!("../../../models/kitchen.xml");

/// The original's reset arm configuration (rad, joints 1–7), also the chaining's home.
pub const RESET_ARM_QPOS: [f64; 7] = [0.1484, -1.7685, 1.8439, -2.4769, 0.2603, 0.7125, 1.5952];

/// Bounds of the position targets (rad, joints 1–7; m, fingers): the original actuators'
/// `ctrlrange` (joint 4 down to −π, its ctrlrange −3.1416).
pub const TARGET_LOW: [f64; 9] = [
    -2.9671, -1.8326, -2.9671, -PI, -2.9671, -3.7525, -2.9671, 0.0, 0.0,
];
/// Upper bounds of the position targets (see [`TARGET_LOW`]).
pub const TARGET_HIGH: [f64; 9] = [
    2.9671, 1.8326, 2.9671, 0.0, 2.9671, 2.1817, 2.9671, 0.04, 0.04,
];

/// The end-effector site (on link7, 0.21 m along its z: between the finger pads).
pub const EE_SITE: &str = "end_effector";

/// Loads the Kitchen model from the embedded MJCF (share it between envs with
/// [`Kitchen::with_model`]). Errors with [`mj::Error::Load`] if MuJoCo rejects it.
pub fn load_model() -> Result<Arc<Model>, mj::Error> {
    Ok(Arc::new(Model::from_xml_str(MODEL_XML, None)?))
}

/// The cameras of [`ImageObsConfig::default`]'s laptop preset, in observation order: the
/// MJCF's `scene_cam` (the original's camera 2) and `wrist` (on the hand), the authors' two
/// views. The model also has `left_cap`.
pub const DEFAULT_CAMERAS: [&str; 2] = ["scene_cam", "wrist"];

/// Amplitudes of the uniform observation noise (rad or m, per entry).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct KitchenNoise {
    /// Robot joints: ±0.01 (`robot_noise_ratio` 0.1 × `pos_noise_amp` 0.1).
    pub robot: f64,
    /// Object joints (one amplitude for all 21 entries): ±0.0005 (0.1 × the original config's
    /// 0.005; its entries vary per object, this uses the common one).
    pub objects: f64,
}

impl Default for KitchenNoise {
    fn default() -> Self {
        Self {
            robot: 0.01,
            objects: 0.0005,
        }
    }
}

impl KitchenNoise {
    /// No noise (observations are the true state).
    pub fn none() -> Self {
        Self {
            robot: 0.0,
            objects: 0.0,
        }
    }
}

/// Timing, action scaling, noise and episode rules of the env.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct KitchenConfig {
    /// Time limit in control steps (280, D4RL's horizon; raise it to record chains).
    pub max_steps: usize,
    /// Physics steps per control step (40 × 2 ms = 0.08 s).
    pub substeps: usize,
    /// Velocity per unit action (the original's `act_amp` 2; rad/s or m/s).
    pub velocity_scale: f64,
    /// Velocity clip (rad/s or m/s; the original's 10).
    pub max_velocity: f64,
    /// Observation noise.
    pub noise: KitchenNoise,
    /// Arm-at-home radius (rad, Euclidean over the 7 arm joints) of the stage rule (0.06).
    pub home_tolerance: f64,
    /// End the episode at success (default); off, it runs to the time limit.
    pub end_on_success: bool,
    /// Camera images in every observation (needs olx-tasks' `render` feature); `None` (the
    /// default) for state-only observations.
    pub images: Option<ImageObsConfig>,
}

impl Default for KitchenConfig {
    fn default() -> Self {
        Self {
            max_steps: 280,
            substeps: 40,
            velocity_scale: 2.0,
            max_velocity: 10.0,
            noise: KitchenNoise::default(),
            home_tolerance: 0.06,
            end_on_success: true,
            images: None,
        }
    }
}

impl KitchenConfig {
    /// The same config with image observations `images` (builder style).
    pub fn with_images(mut self, images: ImageObsConfig) -> Self {
        self.images = Some(images);
        self
    }

    /// The same config with observation noise `noise` (builder style).
    pub fn with_noise(mut self, noise: KitchenNoise) -> Self {
        self.noise = noise;
        self
    }

    fn validate(&self) -> Result<(), EnvError> {
        let bad = |reason: String| {
            Err(EnvError::InvalidSpec {
                name: "KitchenConfig".into(),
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
        let non_negative = |v: f64| v >= 0.0 && v.is_finite();
        if !positive(self.velocity_scale) || !positive(self.max_velocity) {
            return bad(format!(
                "velocity_scale {} and max_velocity {} must be positive",
                self.velocity_scale, self.max_velocity
            ));
        }
        if !non_negative(self.noise.robot) || !non_negative(self.noise.objects) {
            return bad(format!(
                "noise amplitudes robot {} and objects {} must be >= 0",
                self.noise.robot, self.noise.objects
            ));
        }
        if !positive(self.home_tolerance) {
            return bad(format!(
                "home_tolerance {} must be positive",
                self.home_tolerance
            ));
        }
        Ok(())
    }
}

/// The noise of the observation after step `step` of the episode seeded by `seed`: 9 robot
/// then 21 object draws, uniform in [−1, 1).
fn noise_draws(seed: u64, step: usize) -> [f64; layout::NQ] {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(1 + step as u64);
    std::array::from_fn(|_| rng.random_range(-1.0..1.0))
}

/// The Franka Kitchen environment (implements [`Env`]; see the module docs for the action,
/// observation, plan and timing). Wrong-length or NaN actions error without changing anything.
#[derive(Debug)]
pub struct Kitchen {
    config: KitchenConfig,
    spec: EnvSpec,
    data: Data,
    ee: SiteId,
    cameras: Option<CameraRig>,
    seed: u64,
    plan: Plan,
    stage: usize,
    achieved: SubtaskSet,
    step: usize,
    started: bool,
    done: bool,
}

impl Kitchen {
    /// A Kitchen env with the default config, loading the model. Errors with
    /// [`EnvError::Physics`] if the model does not load.
    pub fn new() -> Result<Self, EnvError> {
        Self::with_model(KitchenConfig::default(), load_model()?)
    }

    /// An env for `config` on a shared model (from [`load_model`]; envs on the same model can
    /// exchange snapshots). Errors with [`EnvError::Physics`] when the model is not the
    /// Kitchen's (other sizes, missing site or keyframe); [`EnvError::InvalidSpec`] for zero
    /// `substeps` or `max_steps`, non-positive velocity scale, clip or home tolerance,
    /// negative noise, and image observations that cannot be served (see [`CameraRig::new`]).
    pub fn with_model(config: KitchenConfig, model: Arc<Model>) -> Result<Self, EnvError> {
        config.validate()?;
        if (model.nq(), model.nv(), model.nu()) != (layout::NQ, layout::NV, layout::ROBOT_DOF) {
            return Err(EnvError::Physics(mj::Error::InvalidArgument(format!(
                "model has nq {}, nv {}, nu {}; the Kitchen's has {}, {}, {}",
                model.nq(),
                model.nv(),
                model.nu(),
                layout::NQ,
                layout::NV,
                layout::ROBOT_DOF
            ))));
        }
        let ee = model.site(EE_SITE)?;
        model.key("home")?;
        let cameras = match &config.images {
            Some(im) => Some(CameraRig::from_config(
                "KitchenConfig.images",
                &model,
                im,
                &DEFAULT_CAMERAS,
            )?),
            None => None,
        };
        let inf = f64::INFINITY;
        let flags = |n: usize| (vec![0.0; n], vec![1.0; n]);
        let (plan_lo, plan_hi) = flags(subtask::PLAN_ONE_HOT_LEN + 2 * subtask::NUM_SUBTASKS);
        let mut spec = EnvSpec {
            name: "Kitchen".into(),
            action: ArraySpec::new(
                "action",
                vec![-1.0; layout::ROBOT_DOF],
                vec![1.0; layout::ROBOT_DOF],
            )?,
            observation: vec![
                ArraySpec::unbounded("proprio", layout::ROBOT_DOF),
                ArraySpec::new(
                    "privileged",
                    [vec![-inf; layout::PLAN.start], plan_lo].concat(),
                    [vec![inf; layout::PLAN.start], plan_hi].concat(),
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
            config,
            spec,
            data,
            ee,
            cameras,
            seed: 0,
            plan: Plan::sample(0),
            stage: 0,
            achieved: SubtaskSet::default(),
            step: 0,
            started: false,
            done: false,
        })
    }

    /// The config.
    pub fn config(&self) -> &KitchenConfig {
        &self.config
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

    /// The episode's plan.
    pub fn plan(&self) -> Plan {
        self.plan
    }

    /// The plan's current subtask (the stage), `None` once all four are through.
    pub fn current_subtask(&self) -> Option<Subtask> {
        self.plan.tasks().get(self.stage).copied()
    }

    /// The subtasks achieved so far in the episode (at any step).
    pub fn achieved(&self) -> SubtaskSet {
        self.achieved
    }

    /// Whether the success test holds (≥ 4 distinct subtasks achieved so far).
    pub fn is_success(&self) -> bool {
        subtask::is_success(self.achieved)
    }

    /// The end-effector site's position (m, world). Errors with [`EnvError::Physics`] for a
    /// poisoned simulation.
    pub fn ee_position(&self) -> Result<[f64; 3], EnvError> {
        Ok(self.data.site_xpos(self.ee)?)
    }

    /// Whether the arm is home: ‖q_arm − [`RESET_ARM_QPOS`]‖ < `home_tolerance` (true state).
    pub fn arm_at_home(&self) -> bool {
        at_home(
            &self.data.qpos()[..layout::ARM_DOF],
            self.config.home_tolerance,
        )
    }

    /// Starts an episode with seed `seed` (for the observation noise), plan `plan` and the
    /// simulation at `qpos` (30-D; kettle quaternion normalized), at rest, with the position
    /// targets at the robot's joint positions: for tests and for replaying a recorded state.
    /// Subtasks done in `qpos` count as achieved. Errors with [`EnvError::Physics`] for a
    /// `qpos` of the wrong length or with a non-finite value or a zero kettle quaternion (as
    /// [`mj::Error::InvalidArgument`]).
    pub fn reset_with(
        &mut self,
        seed: u64,
        plan: Plan,
        qpos: &[f64],
    ) -> Result<Observation, EnvError> {
        let bad = |why: String| EnvError::Physics(mj::Error::InvalidArgument(why));
        if qpos.len() != layout::NQ || qpos.iter().any(|v| !v.is_finite()) {
            return Err(bad(format!(
                "qpos must be {} finite values, got {qpos:?}",
                layout::NQ
            )));
        }
        let norm = qpos[26..30].iter().map(|v| v * v).sum::<f64>().sqrt();
        if norm <= 0.0 {
            return Err(bad("the kettle quaternion qpos[26..30] is zero".into()));
        }
        self.data.reset_keyframe("home")?;
        let mut q = qpos.to_vec();
        for v in &mut q[26..30] {
            *v /= norm;
        }
        self.data.set_qpos(&q)?;
        let ctrl: Vec<f64> = (0..layout::ROBOT_DOF)
            .map(|i| q[i].clamp(TARGET_LOW[i], TARGET_HIGH[i]))
            .collect();
        self.data.set_ctrl(&ctrl)?;
        self.data.forward()?;
        self.seed = seed;
        self.plan = plan;
        self.stage = 0;
        self.achieved = SubtaskSet::done_in(self.data.qpos());
        self.step = 0;
        self.started = true;
        self.done = false;
        self.advance_stage();
        self.observe()
    }

    fn advance_stage(&mut self) {
        let home = self.arm_at_home();
        while let Some(task) = self.current_subtask() {
            if home && task.is_done(self.data.qpos()) {
                self.stage += 1;
            } else {
                break;
            }
        }
    }

    /// The noisy robot joint positions of the current observation.
    fn noisy_robot(&self) -> [f64; layout::ROBOT_DOF] {
        let draws = noise_draws(self.seed, self.step);
        let q = self.data.qpos();
        std::array::from_fn(|i| q[i] + self.config.noise.robot * draws[i])
    }

    fn observe(&self) -> Result<Observation, EnvError> {
        let draws = noise_draws(self.seed, self.step);
        let q = self.data.qpos();
        let noise = &self.config.noise;
        let proprio: Vec<f64> = (0..layout::ROBOT_DOF)
            .map(|i| q[i] + noise.robot * draws[i])
            .collect();
        let mut privileged = Vec::with_capacity(layout::PRIVILEGED_LEN);
        privileged.extend((layout::ROBOT_DOF..layout::NQ).map(|i| q[i] + noise.objects * draws[i]));
        privileged.extend_from_slice(q);
        privileged.extend_from_slice(self.data.qvel());
        privileged.extend_from_slice(&self.plan.one_hot());
        let mut stage = [0.0; subtask::NUM_SUBTASKS];
        if let Some(task) = self.current_subtask() {
            stage[task.id()] = 1.0;
        }
        privileged.extend_from_slice(&stage);
        privileged.extend_from_slice(&self.achieved.flags());
        debug_assert_eq!(privileged.len(), layout::PRIVILEGED_LEN);
        let images = match &self.cameras {
            Some(rig) => rig.render(&self.data)?,
            None => Vec::new(),
        };
        Ok(Observation {
            proprio,
            privileged,
            images,
        })
    }

    /// The episode variables of a snapshot: seed (two 32-bit halves), plan ids, stage,
    /// achieved bits.
    fn task_vars(&self) -> Vec<f64> {
        let mut v = vec![(self.seed >> 32) as f64, (self.seed & 0xffff_ffff) as f64];
        v.extend(self.plan.tasks().iter().map(|t| t.id() as f64));
        v.push(self.stage as f64);
        v.push(f64::from(self.achieved.0));
        v
    }

    fn parse_task_vars(&self, v: &[f64]) -> Option<(u64, Plan, usize, SubtaskSet)> {
        let int = |x: f64, max: f64| (x.fract() == 0.0 && (0.0..=max).contains(&x)).then_some(x);
        if v.len() != 8 {
            return None;
        }
        let hi = int(v[0], u32::MAX as f64)? as u64;
        let lo = int(v[1], u32::MAX as f64)? as u64;
        let mut tasks = [Subtask::Microwave; subtask::PLAN_LEN];
        for (k, t) in tasks.iter_mut().enumerate() {
            *t = Subtask::from_id(int(v[2 + k], 6.0)? as usize)?;
        }
        let plan = Plan::new(tasks).ok()?;
        let stage = int(v[6], subtask::PLAN_LEN as f64)? as usize;
        let achieved = SubtaskSet(int(v[7], 127.0)? as u8);
        Some(((hi << 32) | lo, plan, stage, achieved))
    }
}

/// Whether arm joints `q` (7) are within `tolerance` (rad, Euclidean) of [`RESET_ARM_QPOS`].
pub fn at_home(q: &[f64], tolerance: f64) -> bool {
    q.iter()
        .zip(RESET_ARM_QPOS)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        .sqrt()
        < tolerance
}

/// The position targets (rad, m) of action `action` (9, already clipped to [−1, 1]) from the
/// observed robot joint positions `observed` (9): `observed + 0.08·clip(scale·a, ±max)`,
/// clipped to [`TARGET_LOW`]..[`TARGET_HIGH`]; `dt` is the control period (s).
pub fn position_targets(
    observed: &[f64; 9],
    action: &[f64],
    scale: f64,
    max_velocity: f64,
    dt: f64,
) -> [f64; 9] {
    std::array::from_fn(|i| {
        let v = (scale * action[i]).clamp(-max_velocity, max_velocity);
        (observed[i] + v * dt).clamp(TARGET_LOW[i], TARGET_HIGH[i])
    })
}

impl Env for Kitchen {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    /// The distinct subtasks achieved so far in the episode ([`Kitchen::achieved`]); success
    /// is 4 of them.
    fn subtasks_done(&self) -> Option<usize> {
        Some(self.achieved.len())
    }

    fn reset(&mut self, seed: u64) -> Result<Observation, EnvError> {
        let mut qpos = [0.0; layout::NQ];
        self.data.reset_keyframe("home")?;
        qpos.copy_from_slice(self.data.qpos());
        self.reset_with(seed, Plan::sample(seed), &qpos)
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
        let dt = 1.0 / self.spec.control_hz;
        let targets = position_targets(
            &self.noisy_robot(),
            &a,
            self.config.velocity_scale,
            self.config.max_velocity,
            dt,
        );
        self.data.set_ctrl(&targets)?;
        let mut failure = None;
        for _ in 0..self.config.substeps {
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
        self.data.forward()?;
        self.step += 1;
        self.achieved = self.achieved.union(SubtaskSet::done_in(self.data.qpos()));
        self.advance_stage();
        let success = failure.is_none() && self.is_success();
        let truncated = !success && self.step >= self.spec.max_steps;
        self.done = (success && self.config.end_on_success) || truncated || failure.is_some();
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
            task: self.task_vars(),
        })
    }

    fn restore(&mut self, state: &EnvState) -> Result<Observation, EnvError> {
        let vars = self.parse_task_vars(&state.task);
        let Some((seed, plan, stage, achieved)) =
            vars.filter(|_| state.step <= self.spec.max_steps)
        else {
            return Err(EnvError::ForeignState(format!(
                "task variables {:?} at step {} do not belong to {} (seed halves, 4 plan ids, \
                 stage, achieved bits; max {} steps)",
                state.task, state.step, self.spec.name, self.spec.max_steps
            )));
        };
        self.data.restore(&state.physics)?;
        self.data.forward()?;
        // `forward` also moves the constraint solver's warm start; put the snapshot's back so
        // the next step starts exactly where the original one did.
        self.data.restore(&state.physics)?;
        self.seed = seed;
        self.plan = plan;
        self.stage = stage;
        self.achieved = achieved;
        self.step = state.step;
        self.done = state.done;
        self.started = true;
        self.observe()
    }
}
