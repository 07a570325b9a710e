//! A tiny deterministic 1-D environment and helpers for the evaluation tests (no MuJoCo).
//!
//! The point starts at `x0(seed)` and must come within `TOL` of the goal. The goal starts at
//! `GOAL_FAR` and jumps back to `GOAL_NEAR` the first time the point passes `TRIGGER`; passing
//! `CLIFF` ends the episode with the failure `fell_off`. Observation `proprio = [x, goal, t]`.
//! An action is a displacement, clipped to `±SPEED`.

#![allow(dead_code)]

use olx::eval::{Chunk, EvalError};
use olx_core::env::{ArraySpec, Env, EnvError, EnvSpec, EnvState, Observation, Step};

pub const SPEED: f64 = 0.1;
pub const GOAL_FAR: f64 = 1.0;
pub const GOAL_NEAR: f64 = 0.2;
pub const TRIGGER: f64 = 0.45;
pub const CLIFF: f64 = 0.8;
pub const TOL: f64 = 0.03;

pub struct PointEnv {
    spec: EnvSpec,
    x: f64,
    goal: f64,
    t: usize,
    started: bool,
    done: bool,
    /// Goal moves at the trigger and the cliff ends episodes (off: a free line, goal out of
    /// reach, episodes end at the time limit).
    pub moving_goal: bool,
    /// Actions applied in the current episode (unclipped).
    pub log: Vec<Vec<f64>>,
    /// Report two subtasks (off by default): passing the trigger and reaching the goal.
    pub staged: bool,
    triggered: bool,
    reached: bool,
}

impl PointEnv {
    pub fn new(max_steps: usize, moving_goal: bool) -> Self {
        let spec = EnvSpec {
            name: "Point1D".into(),
            action: ArraySpec::unbounded("action", 1),
            observation: vec![ArraySpec::unbounded("proprio", 3)],
            control_hz: 10.0,
            max_steps,
        };
        Self {
            spec,
            x: 0.0,
            goal: GOAL_FAR,
            t: 0,
            started: false,
            done: false,
            moving_goal,
            log: Vec::new(),
            staged: false,
            triggered: false,
            reached: false,
        }
    }

    fn obs(&self) -> Observation {
        Observation {
            proprio: vec![self.x, self.goal, self.t as f64],
            ..Default::default()
        }
    }
}

/// Start position of a seed: 0, −0.05, −0.1 or −0.15.
pub fn x0(seed: u64) -> f64 {
    -0.05 * (seed % 4) as f64
}

impl Env for PointEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset(&mut self, seed: u64) -> Result<Observation, EnvError> {
        self.x = x0(seed);
        // Without the moving goal the point walks a free line: the goal is out of reach.
        self.goal = if self.moving_goal { GOAL_FAR } else { 1e3 };
        self.t = 0;
        self.started = true;
        self.done = false;
        self.triggered = false;
        self.reached = false;
        self.log.clear();
        Ok(self.obs())
    }
    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError> {
        if !self.started {
            return Err(EnvError::NotReset);
        }
        if self.done {
            return Err(EnvError::EpisodeOver { step: self.t });
        }
        self.spec.action.check(action)?;
        self.log.push(action.to_vec());
        self.x += action[0].clamp(-SPEED, SPEED);
        self.t += 1;
        let mut failure = None;
        if self.moving_goal {
            if self.x >= TRIGGER {
                self.goal = GOAL_NEAR;
            }
            if self.x > CLIFF {
                failure = Some("fell_off".to_string());
            }
        }
        let success = failure.is_none() && (self.x - self.goal).abs() < TOL;
        self.triggered |= self.x >= TRIGGER;
        self.reached |= success;
        let truncated = !success && failure.is_none() && self.t >= self.spec.max_steps;
        self.done = success || truncated || failure.is_some();
        Ok(Step {
            obs: self.obs(),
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
        Ok(self.obs())
    }
    fn snapshot(&self) -> Result<EnvState, EnvError> {
        Err(EnvError::ForeignState(
            "the test env has no snapshots".into(),
        ))
    }
    fn restore(&mut self, _state: &EnvState) -> Result<Observation, EnvError> {
        Err(EnvError::ForeignState(
            "the test env has no snapshots".into(),
        ))
    }
    fn subtasks_done(&self) -> Option<usize> {
        self.staged
            .then(|| usize::from(self.triggered) + usize::from(self.reached))
    }
}

/// A planner that sees the newest frame and plans a straight line at full speed to the goal it
/// sees, `len` steps long (it does not know the goal will move).
pub fn plan(obs: &Observation, len: usize) -> Chunk {
    let (mut x, goal) = (obs.proprio[0], obs.proprio[1]);
    (0..len)
        .map(|_| {
            let a = (goal - x).clamp(-SPEED, SPEED);
            x += a;
            vec![a]
        })
        .collect()
}

/// The step counter `t` of an observation.
pub fn t_of(obs: &Observation) -> usize {
    obs.proprio[2] as usize
}

/// Boxes a string as a policy error (for closures).
pub fn policy_err(msg: &str) -> EvalError {
    EvalError::policy(std::io::Error::other(msg.to_string()))
}
