//! SinglePillDispense: the two ARX-5 arms hold a pill bottle (right) and its cap (left, as a
//! cup); the robot must tip exactly one pill into the cap and right the bottle within 30 s
//! (the paper's real-robot task, simulated; scene in [`super::pill_scene`]).
//!
//! **Episode.** A reset puts the arms home, drives both hands to their start poses (the bottle
//! upright at about (0.30, −0.08, 0.25) m, the cap below and beside it, each jittered by up to
//! [`PillDispenseConfig::start_jitter`] per axis) through the control stack, fills the bottle
//! with a random number of pills (`min_pills..=scene.pills`; the others rest on the floor
//! away from the table) and lets them settle. Then `max_steps` = 300 steps of 0.1 s (30 s).
//!
//! **Action** (14, [`super::BimanualStack::command`]): per arm a delta tool pose (m, rad, world
//! frame) and a gripper gap (m); each delta is clipped to [`PillDispenseConfig::max_delta`].
//!
//! **Observation.** `proprio` (16) = per arm (left first) the tool-centre-point position (m),
//! orientation (quaternion w-x-y-z, w ≥ 0) and gripper gap (m). `privileged` (4 + 3·N for
//! N = `scene.pills`) = the bottle's tilt from upright (rad), the number of pills dispensed
//! (out of the bottle by more than 1 cm), the number in the cap, the number of pills in play,
//! then each pill's position in the bottle frame (m; zeros for the pills not in play).
//!
//! **Success**: exactly one pill dispensed, that pill in the cap, no other pill outside the
//! bottle, and the bottle within [`PillDispenseConfig::righted_tilt`] of upright. Two pills
//! dispensed end the episode as a failure (`dispensed_too_many`), and so does a pill that fell
//! past the cap to within 5 cm of the table (`pill_dropped`).

use std::sync::Arc;

use olx_core::control::nalgebra::Vector3;
use olx_core::env::{ArraySpec, Env, EnvError, EnvSpec, EnvState, Observation, Step};
use olx_core::mj::{self, JointId, Model};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::hands::Hands;
pub use super::hands::DEFAULT_CAMERAS;
use super::pill_scene::{scene_xml, PillSceneConfig};
pub use super::HOME;
use super::{BimanualStack, Side, StackConfig};
pub use crate::camera::ImageObsConfig;

/// Start of the bottle's tool centre point (m, world), before jitter.
pub const BOTTLE_START: [f64; 3] = [0.30, -0.08, 0.25];

/// Start of the cap's tool centre point (m, world), before jitter: 4.5 cm toward the left arm
/// and 6 cm below the bottle, where a pill tipped toward +y falls.
pub const CAP_START: [f64; 3] = [0.30, -0.035, 0.19];

/// Gripper gaps holding the bottle and the cap (their diameters, m).
pub const GRIP_GAPS: [f64; 2] = [0.048, 0.0432];

/// Settings of the task (TOML table; every field has a default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PillDispenseConfig {
    /// Bottle, cap and pills.
    pub scene: PillSceneConfig,
    /// Fewest pills in the bottle (default 12; at most `scene.pills`).
    pub min_pills: usize,
    /// Time limit in steps (default 300: the paper's 30 s at 10 Hz).
    pub max_steps: usize,
    /// Largest start offset of each hand per axis (m; default 0.015).
    pub start_jitter: f64,
    /// Largest tilt (rad) that counts as righted (default 0.35, 20°).
    pub righted_tilt: f64,
    /// Largest delta per action: position (m) and rotation (rad) (default 0.03, 0.7; the
    /// wrist turns at most 0.63 rad per step).
    pub max_delta: [f64; 2],
    /// The control stack.
    pub stack: StackConfig,
    /// Camera images in every observation (needs the `render` feature); default `None`.
    pub images: Option<ImageObsConfig>,
}

impl Default for PillDispenseConfig {
    fn default() -> Self {
        Self {
            scene: PillSceneConfig::default(),
            min_pills: 12,
            max_steps: 300,
            start_jitter: 0.015,
            righted_tilt: 0.35,
            max_delta: [0.03, 0.7],
            stack: StackConfig::default(),
            images: None,
        }
    }
}

/// The pill counts of a state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Counts {
    dispensed: usize,
    in_cap: usize,
    outside: usize,
    /// Pills within 5 cm of the table top: fallen past the cap.
    dropped: usize,
}

/// The SinglePillDispense environment (see the module docs).
pub struct SinglePillDispense {
    config: PillDispenseConfig,
    spec: EnvSpec,
    hands: Hands,
    pills: Vec<JointId>,
    n_pills: usize,
    step: usize,
    done: bool,
    started: bool,
}

impl std::fmt::Debug for SinglePillDispense {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SinglePillDispense")
            .field("config", &self.config)
            .field("step", &self.step)
            .finish_non_exhaustive()
    }
}

/// Loads the scene of `scene`. Errors with [`mj::Error`] when MuJoCo rejects it.
pub fn load_model(scene: &PillSceneConfig) -> Result<Arc<Model>, mj::Error> {
    let xml = scene_xml(scene).map_err(mj::Error::InvalidArgument)?;
    Ok(Arc::new(Model::from_xml_str(&xml, None)?))
}

impl SinglePillDispense {
    /// A fresh environment with its own model. Errors as [`SinglePillDispense::with_model`].
    pub fn new(config: PillDispenseConfig) -> Result<Self, EnvError> {
        let model = load_model(&config.scene)?;
        Self::with_model(config, model)
    }

    /// An environment on `model` (from [`load_model`] with `config.scene`). Errors with
    /// [`EnvError::InvalidSpec`] for bad settings (e.g. `min_pills` above `scene.pills`, a
    /// bad stack rate, an unknown camera) and [`EnvError::Physics`] for a model without the
    /// scene's names.
    pub fn with_model(config: PillDispenseConfig, model: Arc<Model>) -> Result<Self, EnvError> {
        let bad = |name: &str, reason: String| EnvError::InvalidSpec {
            name: name.into(),
            reason,
        };
        let n = config.scene.pills;
        if n == 0 || config.min_pills == 0 || config.min_pills > n {
            return Err(bad(
                "PillDispenseConfig.min_pills",
                format!("{} must be in 1..={n} (scene.pills)", config.min_pills),
            ));
        }
        if !(config.righted_tilt > 0.0 && config.start_jitter >= 0.0) {
            return Err(bad(
                "PillDispenseConfig",
                "righted_tilt must be > 0 and start_jitter ≥ 0".into(),
            ));
        }
        let hands = Hands::new(
            &model,
            config.stack.clone(),
            config.images.as_ref(),
            "PillDispenseConfig",
        )?;
        let pills = (0..n)
            .map(|i| model.joint(&format!("pill{i}")))
            .collect::<Result<Vec<_>, _>>()?;
        let inf = f64::INFINITY;
        let mut spec = EnvSpec {
            name: "SinglePillDispense".into(),
            action: Hands::action_spec(config.max_delta)?,
            observation: vec![
                ArraySpec::unbounded("proprio", super::PROPRIO_LEN),
                ArraySpec::new("privileged", vec![-inf; 4 + 3 * n], vec![inf; 4 + 3 * n])?,
            ],
            control_hz: config.stack.policy_hz,
            max_steps: config.max_steps,
        };
        spec.observation.extend(hands.image_specs());
        Ok(Self {
            hands,
            pills,
            n_pills: n,
            config,
            spec,
            step: 0,
            done: false,
            started: false,
        })
    }

    /// The settings.
    pub fn config(&self) -> &PillDispenseConfig {
        &self.config
    }

    /// The simulation (read-only).
    pub fn data(&self) -> &mj::Data {
        &self.hands.data
    }

    /// Pills in play this episode.
    pub fn pills_in_play(&self) -> usize {
        self.n_pills
    }

    fn pill_positions(&self) -> Result<Vec<Vector3<f64>>, EnvError> {
        self.pills[..self.n_pills]
            .iter()
            .map(|j| {
                let q = self.hands.data.joint_qpos(*j)?;
                Ok(Vector3::new(q[0], q[1], q[2]))
            })
            .collect()
    }

    fn counts(&self) -> Result<Counts, EnvError> {
        let s = &self.config.scene;
        let (bp, br) = self.hands.tool(Side::Right)?;
        let (cp, cr) = self.hands.tool(Side::Left)?;
        let mut c = Counts {
            dispensed: 0,
            in_cap: 0,
            outside: 0,
            dropped: 0,
        };
        for p in self.pill_positions()? {
            if p.z < 0.05 {
                c.dropped += 1;
            }
            let local = br.inverse() * (p - bp);
            let radial = local.x.hypot(local.y);
            let half = s.bottle_length / 2.0;
            let inside = radial < s.bottle_radius && local.z.abs() < half;
            if !inside {
                c.outside += 1;
                // Out by more than 1 cm from the bottle's volume.
                let dr = (radial - s.bottle_radius).max(0.0);
                let dz = (local.z.abs() - half).max(0.0);
                if dr.hypot(dz) > 0.01 {
                    c.dispensed += 1;
                }
            }
            let in_cap = cr.inverse() * (p - cp);
            if in_cap.x.hypot(in_cap.y) < s.cap_radius
                && in_cap.z > -s.cap_depth / 2.0 - 0.002
                && in_cap.z < s.cap_depth / 2.0 + 0.01
            {
                c.in_cap += 1;
            }
        }
        Ok(c)
    }

    fn tilt(&self) -> Result<f64, EnvError> {
        let (_, r) = self.hands.tool(Side::Right)?;
        Ok((r * Vector3::z()).z.clamp(-1.0, 1.0).acos())
    }

    fn observe(&self) -> Result<Observation, EnvError> {
        self.observe_with(self.counts()?, self.tilt()?)
    }

    /// The observation, given this state's pill counts and bottle tilt.
    fn observe_with(&self, c: Counts, tilt: f64) -> Result<Observation, EnvError> {
        let proprio = self.hands.proprio()?;
        let mut privileged = vec![
            tilt,
            c.dispensed as f64,
            c.in_cap as f64,
            self.n_pills as f64,
        ];
        let (bp, br) = self.hands.tool(Side::Right)?;
        for p in self.pill_positions()? {
            let local = br.inverse() * (p - bp);
            privileged.extend_from_slice(&[local.x, local.y, local.z]);
        }
        privileged.resize(4 + 3 * self.config.scene.pills, 0.0);
        Ok(Observation {
            proprio,
            privileged,
            images: self.hands.images()?,
        })
    }
}

impl Env for SinglePillDispense {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64) -> Result<Observation, EnvError> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        self.hands.home()?;
        // Pills wait on the floor, away from the table, until placed.
        for (i, j) in self.pills.iter().enumerate() {
            let x = -0.8 - 0.02 * (i % 10) as f64;
            let y = 0.02 * (i / 10) as f64;
            self.hands
                .data
                .set_joint_qpos(*j, &[x, y, -0.745, 1.0, 0.0, 0.0, 0.0])?;
        }
        self.hands.start()?;
        let jitter = self.config.start_jitter;
        let mut jit = |p: [f64; 3]| p.map(|v| v + rng.random_range(-jitter..=jitter));
        let targets = [jit(CAP_START), jit(BOTTLE_START)];
        self.hands.drive_to(targets, GRIP_GAPS, 14)?;
        // Fill the bottle: rings of six around its axis, from the bottom up.
        let s = self.config.scene.clone();
        self.n_pills = rng.random_range(self.config.min_pills..=s.pills);
        let (bp, br) = self.hands.tool(Side::Right)?;
        let ring = s.bottle_radius - s.wall - s.pill_radius - 0.0015;
        let spin: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        for i in 0..self.n_pills {
            let layer = (i / 6) as f64;
            let th = spin + (i % 6) as f64 * std::f64::consts::FRAC_PI_3 + 0.5 * layer;
            let local = Vector3::new(
                ring * th.cos(),
                ring * th.sin(),
                -s.bottle_length / 2.0 + s.wall + s.pill_radius + 0.002 + 0.0095 * layer,
            );
            let p = bp + br * local;
            self.hands
                .data
                .set_joint_qpos(self.pills[i], &[p.x, p.y, p.z, 1.0, 0.0, 0.0, 0.0])?;
        }
        self.hands.data.forward()?;
        // Let them settle (the hands hold still).
        self.hands.drive_to(targets, GRIP_GAPS, 5)?;
        self.step = 0;
        self.done = false;
        self.started = true;
        self.observe()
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
        self.hands.control(&a)?;
        self.step += 1;
        let c = self.counts()?;
        let tilt = self.tilt()?;
        let failure = if c.dispensed >= 2 {
            Some("dispensed_too_many".to_string())
        } else if c.dropped > 0 {
            Some("pill_dropped".to_string())
        } else {
            None
        };
        let success = failure.is_none()
            && c.dispensed == 1
            && c.in_cap == 1
            && c.outside == 1
            && tilt < self.config.righted_tilt;
        let truncated = !success && failure.is_none() && self.step >= self.spec.max_steps;
        self.done = success || truncated || failure.is_some();
        Ok(Step {
            obs: self.observe_with(c, tilt)?,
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
        let mut task = vec![self.n_pills as f64];
        task.extend(self.hands.stack.state());
        Ok(EnvState {
            physics: self.hands.data.snapshot()?,
            step: self.step,
            done: self.done,
            task,
        })
    }

    fn restore(&mut self, state: &EnvState) -> Result<Observation, EnvError> {
        let n = state.task.first().copied().unwrap_or(-1.0);
        if state.task.len() != 1 + BimanualStack::STATE_LEN
            || !(n >= 1.0 && n <= self.config.scene.pills as f64)
            || state.step > self.spec.max_steps
        {
            return Err(EnvError::ForeignState(format!(
                "{} task variables at step {} do not belong to {} (max {} steps)",
                state.task.len(),
                state.step,
                self.spec.name,
                self.spec.max_steps
            )));
        }
        self.hands.restore(&state.physics, &state.task[1..])?;
        self.n_pills = n as usize;
        self.step = state.step;
        self.done = state.done;
        self.started = true;
        self.observe()
    }
}
