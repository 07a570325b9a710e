//! Recording the camera frames of episodes as they run in the evaluation loop.

use olx_core::env::{CameraFrame, Env, EnvError, EnvSpec, EnvState, Observation, Step};

/// An [`Env`] wrapper that keeps the first camera image of every observation it returns
/// (reset, step, restore), so an episode run by [`super::rollout`] can be written as a video.
/// The wrapped env must produce images (e.g. Push-T with `PushTConfig::images` set); frames of
/// observations without images are skipped.
#[derive(Debug)]
pub struct RecordingEnv<E> {
    inner: E,
    frames: Vec<CameraFrame>,
}

impl<E: Env> RecordingEnv<E> {
    /// Wraps `inner`.
    pub fn new(inner: E) -> Self {
        Self {
            inner,
            frames: Vec::new(),
        }
    }

    /// The frames recorded since the last [`RecordingEnv::take_frames`] (a reset starts a new
    /// episode's list).
    pub fn frames(&self) -> &[CameraFrame] {
        &self.frames
    }

    /// Takes the recorded frames.
    pub fn take_frames(&mut self) -> Vec<CameraFrame> {
        std::mem::take(&mut self.frames)
    }

    /// The wrapped env.
    pub fn inner(&self) -> &E {
        &self.inner
    }

    fn keep(&mut self, obs: &Observation) {
        if let Some(f) = obs.images.first() {
            self.frames.push(f.clone());
        }
    }
}

impl<E: Env> Env for RecordingEnv<E> {
    fn spec(&self) -> &EnvSpec {
        self.inner.spec()
    }

    fn reset(&mut self, seed: u64) -> Result<Observation, EnvError> {
        let obs = self.inner.reset(seed)?;
        self.frames.clear();
        self.keep(&obs);
        Ok(obs)
    }

    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError> {
        let step = self.inner.step(action)?;
        self.keep(&step.obs);
        Ok(step)
    }

    fn observation(&self) -> Result<Observation, EnvError> {
        self.inner.observation()
    }

    fn snapshot(&self) -> Result<EnvState, EnvError> {
        self.inner.snapshot()
    }

    fn restore(&mut self, state: &EnvState) -> Result<Observation, EnvError> {
        let obs = self.inner.restore(state)?;
        self.keep(&obs);
        Ok(obs)
    }

    fn subtasks_done(&self) -> Option<usize> {
        self.inner.subtasks_done()
    }
}

/// An [`Env`] wrapper that keeps the actions of every episode it runs, by reset seed, so an
/// episode run by [`super::rollout`] can be replayed step for step from `reset(seed)` (the
/// simulation is deterministic) — e.g. to find where a failed rollout went wrong (DAgger).
/// A restore ends the current episode's log.
#[derive(Debug)]
pub struct ActionLogEnv<E> {
    inner: E,
    episodes: Vec<(u64, Vec<Vec<f64>>)>,
    logging: bool,
}

impl<E: Env> ActionLogEnv<E> {
    /// Wraps `inner`.
    pub fn new(inner: E) -> Self {
        Self {
            inner,
            episodes: Vec::new(),
            logging: false,
        }
    }

    /// Takes the logs of the episodes begun since the last call: `(reset seed, actions
    /// stepped)`, in the order they began.
    pub fn take_episodes(&mut self) -> Vec<(u64, Vec<Vec<f64>>)> {
        self.logging = false;
        std::mem::take(&mut self.episodes)
    }

    /// The wrapped env.
    pub fn inner(&self) -> &E {
        &self.inner
    }
}

impl<E: Env> Env for ActionLogEnv<E> {
    fn spec(&self) -> &EnvSpec {
        self.inner.spec()
    }

    fn reset(&mut self, seed: u64) -> Result<Observation, EnvError> {
        let obs = self.inner.reset(seed)?;
        self.episodes.push((seed, Vec::new()));
        self.logging = true;
        Ok(obs)
    }

    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError> {
        let step = self.inner.step(action)?;
        if self.logging {
            if let Some((_, actions)) = self.episodes.last_mut() {
                actions.push(action.to_vec());
            }
        }
        Ok(step)
    }

    fn observation(&self) -> Result<Observation, EnvError> {
        self.inner.observation()
    }

    fn snapshot(&self) -> Result<EnvState, EnvError> {
        self.inner.snapshot()
    }

    fn restore(&mut self, state: &EnvState) -> Result<Observation, EnvError> {
        self.logging = false;
        self.inner.restore(state)
    }

    fn subtasks_done(&self) -> Option<usize> {
        self.inner.subtasks_done()
    }
}

/// An [`Env`] wrapper that keeps every observation and action of the episode it runs (the
/// reset observation first, then one observation per step), so an episode run by
/// [`super::rollout`] can be logged whole (e.g. to rerun, [`crate::rollout_log`]). A reset
/// starts a new episode; a restore starts a new one from the restored observation.
#[derive(Debug)]
pub struct TraceEnv<E> {
    inner: E,
    observations: Vec<Observation>,
    actions: Vec<Vec<f64>>,
}

impl<E: Env> TraceEnv<E> {
    /// Wraps `inner`.
    pub fn new(inner: E) -> Self {
        Self {
            inner,
            observations: Vec::new(),
            actions: Vec::new(),
        }
    }

    /// Takes the current episode's observations (`actions + 1` of them after a reset) and
    /// actions, leaving both empty.
    pub fn take_trace(&mut self) -> (Vec<Observation>, Vec<Vec<f64>>) {
        (
            std::mem::take(&mut self.observations),
            std::mem::take(&mut self.actions),
        )
    }

    /// The wrapped env.
    pub fn inner(&self) -> &E {
        &self.inner
    }
}

impl<E: Env> Env for TraceEnv<E> {
    fn spec(&self) -> &EnvSpec {
        self.inner.spec()
    }

    fn reset(&mut self, seed: u64) -> Result<Observation, EnvError> {
        let obs = self.inner.reset(seed)?;
        self.observations = vec![obs.clone()];
        self.actions.clear();
        Ok(obs)
    }

    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError> {
        let step = self.inner.step(action)?;
        self.actions.push(action.to_vec());
        self.observations.push(step.obs.clone());
        Ok(step)
    }

    fn observation(&self) -> Result<Observation, EnvError> {
        self.inner.observation()
    }

    fn snapshot(&self) -> Result<EnvState, EnvError> {
        self.inner.snapshot()
    }

    fn restore(&mut self, state: &EnvState) -> Result<Observation, EnvError> {
        let obs = self.inner.restore(state)?;
        self.observations = vec![obs.clone()];
        self.actions.clear();
        Ok(obs)
    }

    fn subtasks_done(&self) -> Option<usize> {
        self.inner.subtasks_done()
    }
}
