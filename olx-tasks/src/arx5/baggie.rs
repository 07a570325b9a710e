//! SlipIntoBaggie: the right ARX-5 hand holds a paper slip by its top edge, the left a baggie
//! by its bottom, mouth up; the robot must slide the slip fully into the baggie, which is
//! barely wider than the slip, without creasing it, within 2 min (the paper's real-robot
//! task, simulated; scene in [`super::baggie_scene`]).
//!
//! **Episode.** A reset puts the arms home and drives both hands through the control stack to
//! their start poses: the baggie upright with its bottom at about [`BAG_START`], the slip
//! hanging beside and above its mouth from about [`SLIP_START`], each hand jittered by up to
//! [`BaggieConfig::start_jitter`] per axis. Then `max_steps` = 1200 steps of 0.1 s (120 s).
//!
//! **Action** (14, [`super::BimanualStack::command`]): per arm a delta tool pose (m, rad, world
//! frame) and a gripper gap (m); each delta is clipped to [`BaggieConfig::max_delta`].
//!
//! **Observation.** `proprio` (16) = per arm (left first) the tool-centre-point position (m),
//! orientation (quaternion w-x-y-z, w ≥ 0) and gripper gap (m). `privileged` (2 + 3·R·C for
//! an R × C slip grid) = the slip's largest bend (rad, see [`SlipIntoBaggie::max_bend`]), the
//! fraction of its grid points inside the baggie, then each grid point's position in the
//! baggie frame (m; row by row from the grasped edge; origin the middle of the baggie's
//! bottom, axes the left tool's: x across the baggie, y between its faces, z up to the mouth).
//!
//! **Success**: every grid point of the slip inside the baggie (within its faces and seams and
//! below its mouth) and the slip not creased. **Crease**: a bend sharper than
//! [`BaggieConfig::crease_angle`] anywhere on the slip ends the episode as a failure
//! (`creased`), as the paper ends an episode whose slip is creased or being creased.

use std::sync::Arc;

use olx_core::control::nalgebra::{UnitQuaternion, Vector3};
use olx_core::env::{ArraySpec, Env, EnvError, EnvSpec, EnvState, Observation, Step};
use olx_core::mj::{self, BodyId, Model, SiteId};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::baggie_scene::{scene_xml, BaggieSceneConfig};
use super::hands::Hands;
use super::{BimanualStack, Side, StackConfig};
pub use crate::camera::ImageObsConfig;

/// Start of the left tool centre point (the baggie's bottom; m, world), before jitter.
pub const BAG_START: [f64; 3] = [0.30, 0.0, 0.10];

/// Start of the right tool centre point (the slip's top edge; m, world), before jitter: 6 cm
/// aside and the slip's bottom edge about 5 cm above the baggie's mouth.
pub const SLIP_START: [f64; 3] = [0.30, -0.06, 0.37];

/// Gripper gaps holding the baggie and the slip (m).
pub const GRIP_GAPS: [f64; 2] = [0.016, 0.002];

/// Settings of the task (TOML table; every field has a default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BaggieConfig {
    /// The slip and the baggie.
    pub scene: BaggieSceneConfig,
    /// Time limit in steps (default 1200: the paper's 2 min at 10 Hz).
    pub max_steps: usize,
    /// Largest start offset of each hand per axis (m; default 0.015).
    pub start_jitter: f64,
    /// A bend sharper than this (rad, between the two grid segments meeting at a grid point;
    /// default 1.0, about 57°) is a crease.
    pub crease_angle: f64,
    /// Largest delta per action: position (m) and rotation (rad) (default 0.03, 0.3).
    pub max_delta: [f64; 2],
    /// The control stack.
    pub stack: StackConfig,
    /// Camera images in every observation (needs the `render` feature); default `None`.
    pub images: Option<ImageObsConfig>,
}

impl Default for BaggieConfig {
    fn default() -> Self {
        Self {
            scene: BaggieSceneConfig::default(),
            max_steps: 1200,
            start_jitter: 0.015,
            crease_angle: 1.0,
            max_delta: [0.03, 0.3],
            stack: StackConfig::default(),
            images: None,
        }
    }
}

/// The SlipIntoBaggie environment (see the module docs).
pub struct SlipIntoBaggie {
    config: BaggieConfig,
    spec: EnvSpec,
    hands: Hands,
    /// The slip's grid points, row by row from the grasped edge.
    grid: Vec<BodyId>,
    bag: SiteId,
    step: usize,
    done: bool,
    started: bool,
}

impl std::fmt::Debug for SlipIntoBaggie {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SlipIntoBaggie")
            .field("config", &self.config)
            .field("step", &self.step)
            .finish_non_exhaustive()
    }
}

/// Loads the scene of `scene`. Errors with [`mj::Error::InvalidArgument`] for a bad scene
/// config and [`mj::Error`] when MuJoCo rejects it.
pub fn load_model(scene: &BaggieSceneConfig) -> Result<Arc<Model>, mj::Error> {
    let xml = scene_xml(scene).map_err(mj::Error::InvalidArgument)?;
    Ok(Arc::new(Model::from_xml_str(&xml, None)?))
}

/// The slip's state of one instant: the grid in the baggie frame, its largest bend, the
/// fraction inside.
#[derive(Debug, Clone, PartialEq)]
struct SlipState {
    points: Vec<Vector3<f64>>,
    max_bend: f64,
    inside: f64,
}

impl SlipIntoBaggie {
    /// A fresh environment with its own model. Errors as [`SlipIntoBaggie::with_model`] and
    /// [`load_model`].
    pub fn new(config: BaggieConfig) -> Result<Self, EnvError> {
        let model = load_model(&config.scene)?;
        Self::with_model(config, model)
    }

    /// An environment on `model` (from [`load_model`] with `config.scene`). Errors with
    /// [`EnvError::InvalidSpec`] for bad settings (a crease angle outside (0, π), a negative
    /// jitter, a bad stack rate, an unknown camera) and [`EnvError::Physics`] for a model
    /// without the scene's names.
    pub fn with_model(config: BaggieConfig, model: Arc<Model>) -> Result<Self, EnvError> {
        let bad = |reason: String| EnvError::InvalidSpec {
            name: "BaggieConfig".into(),
            reason,
        };
        config.scene.validate().map_err(bad)?;
        if !(config.crease_angle > 0.0 && config.crease_angle < std::f64::consts::PI) {
            return Err(bad(format!(
                "crease_angle {} must be in (0, π)",
                config.crease_angle
            )));
        }
        if config.start_jitter.is_nan() || config.start_jitter < 0.0 {
            return Err(bad(format!(
                "start_jitter {} must be ≥ 0",
                config.start_jitter
            )));
        }
        let hands = Hands::new(
            &model,
            config.stack.clone(),
            config.images.as_ref(),
            "BaggieConfig",
        )?;
        let s = &config.scene;
        let mut grid = Vec::with_capacity(s.rows * s.cols);
        for i in 0..s.rows {
            for j in 0..s.cols {
                grid.push(model.body(&format!("slipB{i}_{j}"))?);
            }
        }
        let n = 2 + 3 * grid.len();
        let inf = f64::INFINITY;
        let mut spec = EnvSpec {
            name: "SlipIntoBaggie".into(),
            action: Hands::action_spec(config.max_delta)?,
            observation: vec![
                ArraySpec::unbounded("proprio", super::PROPRIO_LEN),
                ArraySpec::new("privileged", vec![-inf; n], vec![inf; n])?,
            ],
            control_hz: config.stack.policy_hz,
            max_steps: config.max_steps,
        };
        spec.observation.extend(hands.image_specs());
        Ok(Self {
            bag: model.site("bag")?,
            hands,
            grid,
            config,
            spec,
            step: 0,
            done: false,
            started: false,
        })
    }

    /// The settings.
    pub fn config(&self) -> &BaggieConfig {
        &self.config
    }

    /// The simulation (read-only).
    pub fn data(&self) -> &mj::Data {
        &self.hands.data
    }

    /// The baggie frame: the middle of its bottom, axes the left tool's.
    fn bag_frame(&self) -> Result<(Vector3<f64>, UnitQuaternion<f64>), EnvError> {
        let p = self.hands.data.site_xpos(self.bag)?;
        let (_, r) = self.hands.tool(Side::Left)?;
        Ok((Vector3::from(p), r))
    }

    fn slip_state(&self) -> Result<SlipState, EnvError> {
        let (bp, br) = self.bag_frame()?;
        let inv = br.inverse();
        let points = self
            .grid
            .iter()
            .map(|b| Ok(inv * (Vector3::from(self.hands.data.body_xpos(*b)?) - bp)))
            .collect::<Result<Vec<_>, EnvError>>()?;
        let s = &self.config.scene;
        let max_bend = max_bend(&points, s.rows, s.cols);
        let inside = points
            .iter()
            .filter(|p| {
                p.x.abs() < s.bag_width / 2.0
                    && p.y.abs() < s.bag_gap / 2.0
                    && p.z > 0.0
                    && p.z < s.bag_depth - s.sphere_radius
            })
            .count() as f64
            / points.len() as f64;
        Ok(SlipState {
            points,
            max_bend,
            inside,
        })
    }

    /// The slip's largest bend now (rad): over every grid point with neighbours on both sides
    /// along a row or a column, the angle between the two grid segments that meet there (0 for
    /// a flat slip). Errors with [`EnvError::NotReset`] before the first reset.
    pub fn max_bend(&self) -> Result<f64, EnvError> {
        if !self.started {
            return Err(EnvError::NotReset);
        }
        Ok(self.slip_state()?.max_bend)
    }

    fn observe_with(&self, s: &SlipState) -> Result<Observation, EnvError> {
        let mut privileged = Vec::with_capacity(2 + 3 * s.points.len());
        privileged.push(s.max_bend);
        privileged.push(s.inside);
        for p in &s.points {
            privileged.extend_from_slice(&[p.x, p.y, p.z]);
        }
        Ok(Observation {
            proprio: self.hands.proprio()?,
            privileged,
            images: self.hands.images()?,
        })
    }
}

/// The largest angle between consecutive grid segments along the rows and the columns of a
/// `rows` × `cols` grid stored row by row.
fn max_bend(points: &[Vector3<f64>], rows: usize, cols: usize) -> f64 {
    let at = |i: usize, j: usize| points[i * cols + j];
    let angle = |a: Vector3<f64>, b: Vector3<f64>, c: Vector3<f64>| {
        let (u, v) = (b - a, c - b);
        let (nu, nv) = (u.norm(), v.norm());
        if nu < 1e-9 || nv < 1e-9 {
            return std::f64::consts::PI;
        }
        (u.dot(&v) / (nu * nv)).clamp(-1.0, 1.0).acos()
    };
    let mut worst: f64 = 0.0;
    for i in 0..rows {
        for j in 0..cols {
            if i > 0 && i + 1 < rows {
                worst = worst.max(angle(at(i - 1, j), at(i, j), at(i + 1, j)));
            }
            if j > 0 && j + 1 < cols {
                worst = worst.max(angle(at(i, j - 1), at(i, j), at(i, j + 1)));
            }
        }
    }
    worst
}

impl Env for SlipIntoBaggie {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64) -> Result<Observation, EnvError> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        self.hands.home()?;
        self.hands.start()?;
        let jitter = self.config.start_jitter;
        let mut jit = |p: [f64; 3]| p.map(|v| v + rng.random_range(-jitter..=jitter));
        let targets = [jit(BAG_START), jit(SLIP_START)];
        self.hands.drive_to(targets, GRIP_GAPS, 20)?;
        // Let the slip stop swinging.
        self.hands.drive_to(targets, GRIP_GAPS, 5)?;
        self.step = 0;
        self.done = false;
        self.started = true;
        self.observe_with(&self.slip_state()?)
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
        let s = self.slip_state()?;
        let failure = (s.max_bend > self.config.crease_angle).then(|| "creased".to_string());
        let success = failure.is_none() && s.inside == 1.0;
        let truncated = !success && failure.is_none() && self.step >= self.spec.max_steps;
        self.done = success || truncated || failure.is_some();
        Ok(Step {
            obs: self.observe_with(&s)?,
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
        self.observe_with(&self.slip_state()?)
    }

    fn snapshot(&self) -> Result<EnvState, EnvError> {
        if !self.started {
            return Err(EnvError::NotReset);
        }
        Ok(EnvState {
            physics: self.hands.data.snapshot()?,
            step: self.step,
            done: self.done,
            task: self.hands.stack.state(),
        })
    }

    fn restore(&mut self, state: &EnvState) -> Result<Observation, EnvError> {
        if state.task.len() != BimanualStack::STATE_LEN || state.step > self.spec.max_steps {
            return Err(EnvError::ForeignState(format!(
                "{} task variables at step {} do not belong to {} (max {} steps)",
                state.task.len(),
                state.step,
                self.spec.name,
                self.spec.max_steps
            )));
        }
        self.hands.restore(&state.physics, &state.task)?;
        self.step = state.step;
        self.done = state.done;
        self.started = true;
        self.observe_with(&self.slip_state()?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flat_grid_has_no_bend_and_a_fold_has_its_angle() {
        let flat: Vec<_> = (0..3)
            .flat_map(|i| (0..3).map(move |j| Vector3::new(j as f64, 0.0, -(i as f64))))
            .collect();
        assert!(max_bend(&flat, 3, 3) < 1e-12);
        // Fold the last row by 90° about the middle row.
        let mut folded = flat.clone();
        for j in 0..3 {
            folded[6 + j] = Vector3::new(j as f64, 1.0, -1.0);
        }
        assert!((max_bend(&folded, 3, 3) - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }
}
