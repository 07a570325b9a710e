//! The environment API every olx scene implements (dm_control style): specs, observations,
//! steps, snapshots and errors.
//!
//! An [`Env`] publishes an [`EnvSpec`] (bounded action and observation [`ArraySpec`]s, control
//! rate, time limit), is reset from a seed to a reproducible initial state, and is stepped one
//! control period at a time. A bad action (wrong length, NaN) is rejected with an [`EnvError`]
//! **before** anything changes, so the episode stays usable. Physics warnings during a step do
//! not abort the call: the [`Step`] comes back flagged with `failure` and `done`.
//!
//! ```
//! use olx_core::env::{ArraySpec, EnvError};
//!
//! let spec = ArraySpec::new("action", vec![-0.05, -0.05], vec![0.05, 0.05]).unwrap();
//! assert_eq!(spec.len(), 2);
//! assert!(matches!(spec.check(&[0.0]), Err(EnvError::ActionLength { expected: 2, got: 1 })));
//! assert!(matches!(spec.check(&[0.0, f64::NAN]), Err(EnvError::NonFiniteAction { index: 1, .. })));
//! assert_eq!(spec.clip(&[1.0, -0.01]), vec![0.05, -0.01]);
//! ```

use crate::mj;
use serde::{Deserialize, Serialize};

/// Errors of an environment. Every variant carries the offending values.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EnvError {
    /// An action of the wrong length.
    #[error("action has {got} values, the action spec wants {expected}")]
    ActionLength {
        /// Length of the action spec.
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// A NaN or infinite action component.
    #[error("action[{index}] = {value} is not a finite number")]
    NonFiniteAction {
        /// Position of the first bad value.
        index: usize,
        /// The bad value.
        value: f64,
    },
    /// `step` before the first `reset`.
    #[error("step() called before reset()")]
    NotReset,
    /// `step` after the episode ended (success, time limit or failure); call `reset`.
    #[error("the episode ended at step {step}; call reset() before stepping again")]
    EpisodeOver {
        /// Number of steps the episode ran.
        step: usize,
    },
    /// A malformed spec (bounds of different lengths, `low > high`, NaN bounds).
    #[error("invalid spec {name:?}: {reason}")]
    InvalidSpec {
        /// Name of the spec.
        name: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A snapshot that does not belong to this environment.
    #[error("snapshot does not fit this environment: {0}")]
    ForeignState(String),
    /// An error of the MuJoCo layer (load, MuJoCo error, poisoned data).
    #[error(transparent)]
    Physics(#[from] mj::Error),
}

/// A bounded, named array: `shape` (row-major) with per-element bounds `low ≤ x ≤ high`
/// (flattened, `low.len() == high.len() == shape.iter().product()`). Infinite bounds mean
/// unbounded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArraySpec {
    /// Name (e.g. `"action"`, `"proprio"`, `"privileged"`).
    pub name: String,
    /// Shape of the array.
    pub shape: Vec<usize>,
    /// Lower bounds, one per element.
    pub low: Vec<f64>,
    /// Upper bounds, one per element.
    pub high: Vec<f64>,
}

impl ArraySpec {
    /// A 1-D spec of `low.len()` elements. Errors with [`EnvError::InvalidSpec`] when the bounds
    /// differ in length, are NaN, or `low[i] > high[i]`.
    pub fn new(name: impl Into<String>, low: Vec<f64>, high: Vec<f64>) -> Result<Self, EnvError> {
        let shape = vec![low.len()];
        Self::with_shape(name, shape, low, high)
    }

    /// A spec of any shape; `low`/`high` are flattened row-major. Errors as [`ArraySpec::new`],
    /// and when the bound lengths do not match the shape.
    pub fn with_shape(
        name: impl Into<String>,
        shape: Vec<usize>,
        low: Vec<f64>,
        high: Vec<f64>,
    ) -> Result<Self, EnvError> {
        let name = name.into();
        let bad = |reason: String| EnvError::InvalidSpec {
            name: name.clone(),
            reason,
        };
        let n: usize = shape.iter().product();
        if low.len() != n || high.len() != n {
            return Err(bad(format!(
                "shape {shape:?} has {n} elements but low has {} and high {}",
                low.len(),
                high.len()
            )));
        }
        for (i, (l, h)) in low.iter().zip(&high).enumerate() {
            if l.is_nan() || h.is_nan() || l > h {
                return Err(bad(format!(
                    "element {i}: low {l} and high {h} do not form a range"
                )));
            }
        }
        Ok(Self {
            name,
            shape,
            low,
            high,
        })
    }

    /// A 1-D spec of `n` unbounded elements.
    pub fn unbounded(name: impl Into<String>, n: usize) -> Self {
        Self {
            name: name.into(),
            shape: vec![n],
            low: vec![f64::NEG_INFINITY; n],
            high: vec![f64::INFINITY; n],
        }
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.low.len()
    }

    /// Whether the spec has no elements.
    pub fn is_empty(&self) -> bool {
        self.low.is_empty()
    }

    /// Checks an action against the spec's length and finiteness (not its bounds: out-of-range
    /// values are clipped by [`ArraySpec::clip`]). Errors with [`EnvError::ActionLength`] or
    /// [`EnvError::NonFiniteAction`].
    pub fn check(&self, values: &[f64]) -> Result<(), EnvError> {
        if values.len() != self.len() {
            return Err(EnvError::ActionLength {
                expected: self.len(),
                got: values.len(),
            });
        }
        match values.iter().position(|v| !v.is_finite()) {
            Some(index) => Err(EnvError::NonFiniteAction {
                index,
                value: values[index],
            }),
            None => Ok(()),
        }
    }

    /// Whether every value lies within its bounds (and the length matches).
    pub fn contains(&self, values: &[f64]) -> bool {
        values.len() == self.len()
            && values
                .iter()
                .zip(self.low.iter().zip(&self.high))
                .all(|(v, (l, h))| *l <= *v && *v <= *h)
    }

    /// Clamps each value into its bounds (extra values beyond the spec's length are dropped).
    pub fn clip(&self, values: &[f64]) -> Vec<f64> {
        values
            .iter()
            .zip(self.low.iter().zip(&self.high))
            .map(|(v, (l, h))| v.clamp(*l, *h))
            .collect()
    }
}

/// What an environment publishes about itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnvSpec {
    /// Name of the scene and variant (e.g. `"PushT-M"`).
    pub name: String,
    /// The action (units are the env's; see its docs).
    pub action: ArraySpec,
    /// Named observation arrays: `"proprio"` (what the robot senses of itself), `"privileged"`
    /// (simulator state for experts), later one per camera.
    pub observation: Vec<ArraySpec>,
    /// Policy (control) rate in Hz: one `step` lasts `1 / control_hz` seconds.
    pub control_hz: f64,
    /// Time limit in steps: the step that reaches it is `truncated`.
    pub max_steps: usize,
}

impl EnvSpec {
    /// The observation spec with this name, if any.
    pub fn observation(&self, name: &str) -> Option<&ArraySpec> {
        self.observation.iter().find(|s| s.name == name)
    }
}

/// One camera image, RGB8 row-major with the top row first.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct CameraFrame {
    /// Camera name in the MJCF.
    pub camera: String,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `height × width × 3` bytes.
    pub rgb: Vec<u8>,
}

/// One observation.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Observation {
    /// Proprioception (the `"proprio"` spec), e.g. the pusher's (x, y, yaw).
    pub proprio: Vec<f64>,
    /// Privileged simulator state for experts (the `"privileged"` spec), e.g. object poses.
    pub privileged: Vec<f64>,
    /// Camera images, in the order of the env's camera list (empty when images are off).
    pub images: Vec<CameraFrame>,
}

/// The result of one [`Env::step`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Step {
    /// Observation after the step.
    pub obs: Observation,
    /// The task's success test holds after this step.
    pub success: bool,
    /// The episode is over (success, time limit, or failure); `step` errors until `reset`.
    pub done: bool,
    /// The time limit was reached on this step without success.
    pub truncated: bool,
    /// Why the episode failed, if it did (a physics warning, an object off the table, ...).
    pub failure: Option<String>,
}

/// A snapshot of an environment mid-episode (for DAgger resets): physics state plus the task's
/// own episode variables.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvState {
    /// The simulation state.
    pub physics: mj::State,
    /// Steps taken so far in the episode.
    pub step: usize,
    /// Whether the episode had ended.
    pub done: bool,
    /// Task-specific episode variables (their meaning is the env's; e.g. a start position).
    pub task: Vec<f64>,
}

/// A simulated task with a seeded reset and a fixed control period.
pub trait Env: Send {
    /// The action and observation specs, control rate and time limit.
    fn spec(&self) -> &EnvSpec;

    /// Starts a new episode from `seed` (same seed ⇒ same initial state, bit for bit) and
    /// returns the first observation. Errors with [`EnvError::Physics`].
    fn reset(&mut self, seed: u64) -> Result<Observation, EnvError>;

    /// Applies `action` for one control period. Errors, leaving the episode unchanged, with
    /// [`EnvError::ActionLength`], [`EnvError::NonFiniteAction`], [`EnvError::NotReset`],
    /// [`EnvError::EpisodeOver`]; with [`EnvError::Physics`] when MuJoCo fails.
    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError>;

    /// The current observation (recomputed, no state change). Errors with
    /// [`EnvError::NotReset`] before the first reset.
    fn observation(&self) -> Result<Observation, EnvError>;

    /// Copies the current episode state. Errors with [`EnvError::NotReset`] or
    /// [`EnvError::Physics`] (poisoned simulation).
    fn snapshot(&self) -> Result<EnvState, EnvError>;

    /// Restores a snapshot taken from this environment and returns its observation; stepping
    /// on repeats the original trajectory bit for bit. Errors with [`EnvError::ForeignState`]
    /// or [`EnvError::Physics`].
    fn restore(&mut self, state: &EnvState) -> Result<Observation, EnvError>;

    /// For a task made of subtasks, how many of them the current episode has achieved so far
    /// (e.g. Franka Kitchen's distinct subtasks within their goal thresholds); `None` for a
    /// task without subtasks (the default). Sweeps record it per episode, the partial-success
    /// measure of multi-stage tasks.
    fn subtasks_done(&self) -> Option<usize> {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spec_rejects_bad_bounds() {
        assert!(ArraySpec::new("a", vec![0.0, 1.0], vec![1.0]).is_err());
        assert!(ArraySpec::new("a", vec![2.0], vec![1.0]).is_err());
        assert!(ArraySpec::new("a", vec![f64::NAN], vec![1.0]).is_err());
        assert!(ArraySpec::with_shape("a", vec![2, 2], vec![0.0; 3], vec![1.0; 3]).is_err());
        let s = ArraySpec::with_shape("a", vec![2, 2], vec![0.0; 4], vec![1.0; 4]).unwrap();
        assert_eq!(s.len(), 4);
    }

    #[test]
    fn check_contains_and_clip() {
        let s = ArraySpec::new("action", vec![-1.0, 0.0], vec![1.0, 2.0]).unwrap();
        assert_eq!(
            s.check(&[0.0, 0.0, 0.0]),
            Err(EnvError::ActionLength {
                expected: 2,
                got: 3
            })
        );
        match s.check(&[f64::INFINITY, 0.0]) {
            Err(EnvError::NonFiniteAction { index: 0, value }) => assert!(value.is_infinite()),
            other => panic!("unexpected {other:?}"),
        }
        assert!(s.check(&[5.0, 5.0]).is_ok());
        assert!(s.contains(&[1.0, 2.0]));
        assert!(!s.contains(&[1.0, 2.5]));
        assert_eq!(s.clip(&[5.0, -5.0]), vec![1.0, 0.0]);
        let u = ArraySpec::unbounded("x", 3);
        assert!(u.contains(&[1e300, -1e300, 0.0]));
    }
}
