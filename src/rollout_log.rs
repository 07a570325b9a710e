//! Rollout logs for visualization: every observation, action and state-machine state of a few
//! episodes, from a scripted expert ([`log_expert_episodes`]) or a trained policy
//! ([`log_policy_episodes`]), written as a rerun recording ([`write_rrd`], with the `rerun`
//! feature) that the rerun viewer opens (`rerun rollouts.rrd`).
//!
//! In the recording each episode is a subtree named by [`EpisodeLog::name`] (e.g.
//! `markovian/seed_0`, `policy/texec_8/seed_100000`), on a `step` timeline and a `time`
//! timeline (seconds of simulated time):
//!
//! | entity | what |
//! |---|---|
//! | `<name>/camera/<camera>` | each camera image |
//! | `<name>/ee/<tool>` | each end effector's position ([`EndEffectorReader`]) |
//! | `<name>/ee_trace/<tool>` | its whole path, as one line (static) |
//! | `<name>/action` | the action, one series per dimension |
//! | `<name>/proprio` | the proprioception, one series per value |
//! | `<name>/state` | the state machine's state, logged when it changes |
//! | `<name>/outcome` | how the episode ended, at its last step |
//!
//! For an expert the state is its own ([`Expert::state_label`]). For a policy, which has none,
//! it is the state the task's Markovian expert would be in at each observation: where a
//! policy switches between an expert's motions, the log shows it.
//!
//! ```no_run
//! use olx::catalog::{ExpertName, TaskName};
//! use olx::rollout_log::{log_expert_episodes, write_rrd, LogSettings};
//!
//! let task = TaskName::PushTM;
//! let mut expert = ExpertName::Markovian.make(task);
//! let settings = LogSettings { seeds: vec![0, 1], ..LogSettings::default() };
//! let logs = log_expert_episodes(task, &mut expert, "markovian", &settings)?;
//! write_rrd("logs/pusht.rrd".as_ref(), &logs)?; // needs the `rerun` feature
//! # Ok::<(), olx::rollout_log::RolloutLogError>(())
//! ```

use crate::catalog::{ExpertName, TaskName};
use crate::eval::{rollout, EpisodeOutcome, EvalError, RolloutConfig, TraceEnv};
use crate::evaluate::load_policy;
use olx_core::env::{Env, EnvError, Observation};
use olx_experts::rollout::run_episode;
use olx_experts::Expert;
use olx_tasks::pusht::ImageObsConfig;
use std::path::{Path, PathBuf};

/// Which episodes to log, and how.
#[derive(Debug, Clone, PartialEq)]
pub struct LogSettings {
    /// Reset seeds, one episode each (default `[0]`).
    pub seeds: Vec<u64>,
    /// Camera images (default: 96 × 96 from the scene's default cameras); `None` logs state
    /// only.
    pub images: Option<ImageObsConfig>,
    /// Time limit in control steps; `None` (default): the task's, for an expert the
    /// Markovian demos' where it differs ([`TaskName::demo_max_steps`]: Kitchen's 800).
    pub max_steps: Option<usize>,
}

impl Default for LogSettings {
    fn default() -> Self {
        Self {
            seeds: vec![0],
            images: Some(ImageObsConfig::default()),
            max_steps: None,
        }
    }
}

/// One logged episode.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeLog {
    /// Its path in the recording, e.g. `"markovian/seed_0"` (`/`-separated).
    pub name: String,
    /// The task (for its end effectors).
    pub task: TaskName,
    /// Control period (s).
    pub dt: f64,
    /// How it ended.
    pub outcome: EpisodeOutcome,
    /// Observations, the reset observation first (`actions.len() + 1` of them).
    pub observations: Vec<Observation>,
    /// The actions stepped.
    pub actions: Vec<Vec<f64>>,
    /// The state-machine state at each step (one per action; `None` where there is none):
    /// the expert's own, or for a policy the task's Markovian expert's (see the module docs).
    pub states: Vec<Option<String>>,
}

impl EpisodeLog {
    /// Each end effector's positions over the episode, one list per
    /// [`TaskName::end_effector_names`] entry, one point per observation that has it (see
    /// [`EndEffectorReader`]).
    pub fn end_effector_paths(&self) -> Vec<Vec<[f64; 3]>> {
        let mut reader = EndEffectorReader::new(self.task);
        let mut paths = vec![Vec::new(); self.task.end_effector_names().len()];
        for obs in &self.observations {
            for (path, p) in paths.iter_mut().zip(reader.read(obs)) {
                path.push(p);
            }
        }
        paths
    }
}

/// Reads a task's end-effector positions from its observations: from `proprio`
/// ([`TaskName::end_effectors`]), and for Kitchen, whose observations hold joint angles, by
/// the model's forward kinematics of the true joint positions in `privileged` (the Kitchen
/// expert's [`olx_experts::kitchen::SceneReader`]).
pub struct EndEffectorReader {
    task: TaskName,
    kitchen: Option<olx_experts::kitchen::SceneReader>,
}

impl EndEffectorReader {
    /// A reader for `task`. Should the Kitchen model not load, Kitchen observations read as
    /// having no end effector.
    pub fn new(task: TaskName) -> Self {
        let kitchen = (task == TaskName::Kitchen)
            .then(|| {
                olx_tasks::kitchen::load_model()
                    .and_then(|m| olx_experts::kitchen::SceneReader::new(&m))
                    .ok()
            })
            .flatten();
        Self { task, kitchen }
    }

    /// The positions (m, world) of [`TaskName::end_effector_names`] in `obs`, in that order;
    /// empty for an observation it cannot read.
    pub fn read(&mut self, obs: &Observation) -> Vec<[f64; 3]> {
        match &mut self.kitchen {
            Some(reader) => reader.read(obs).map_or_else(
                |_| Vec::new(),
                |scene| vec![[scene.ee_pos.x, scene.ee_pos.y, scene.ee_pos.z]],
            ),
            None => self.task.end_effectors(obs),
        }
    }
}

/// Why episodes could not be logged or written.
#[derive(Debug, thiserror::Error)]
pub enum RolloutLogError {
    /// No seeds were given.
    #[error("no episodes to log: the seed list is empty")]
    NoSeeds,
    /// The environment could not be made or stepped.
    #[error("{what}: {source}")]
    Env {
        /// What was being done.
        what: String,
        /// The env's error.
        source: EnvError,
    },
    /// The policy rollout failed.
    #[error(transparent)]
    Eval(#[from] EvalError),
    /// The reference expert could not be built.
    #[error("the {task} Markovian expert: {reason}")]
    Expert {
        /// The task.
        task: TaskName,
        /// Why.
        reason: String,
    },
    /// olx was built without the `rerun` feature.
    #[error(
        "cannot write {path}: olx was built without the `rerun` feature \
         (build it with `cargo build --release --features rerun`)"
    )]
    NoRerun {
        /// The recording that was asked for.
        path: PathBuf,
    },
    /// The rerun SDK failed.
    #[error("rerun recording {path}: {reason}")]
    Rerun {
        /// The recording.
        path: PathBuf,
        /// The SDK's message.
        reason: String,
    },
    /// The recording could not be written or moved into place.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// An expert wrapper that keeps the state label after each action.
struct Labelling<'a> {
    inner: &'a mut dyn Expert,
    states: Vec<Option<String>>,
}

impl Expert for Labelling<'_> {
    fn act(&mut self, obs_history: &[Observation]) -> Vec<f64> {
        let action = self.inner.act(obs_history);
        self.states.push(self.inner.state_label(obs_history));
        action
    }

    fn reset(&mut self, seed: u64) {
        self.inner.reset(seed);
        self.states.clear();
    }

    fn keep_episode(&self) -> bool {
        self.inner.keep_episode()
    }

    fn state_label(&self, obs_history: &[Observation]) -> Option<String> {
        self.inner.state_label(obs_history)
    }
}

fn episode_env(
    task: TaskName,
    settings: &LogSettings,
    max_steps: Option<usize>,
) -> Result<crate::catalog::TaskEnv, RolloutLogError> {
    task.make_env_with(settings.images.clone(), max_steps)
        .map_err(|source| RolloutLogError::Env {
            what: format!("making the {task} environment"),
            source,
        })
}

/// Runs `expert` on `task` once per seed of `settings` (clean actions, no execution noise)
/// and logs each episode as `<label>/seed_<seed>`, with the expert's state at every step.
/// Errors with [`RolloutLogError::NoSeeds`], and [`RolloutLogError::Env`] when the env
/// cannot be made (an unknown camera, no `render` feature for images) or fails.
pub fn log_expert_episodes(
    task: TaskName,
    expert: &mut dyn Expert,
    label: &str,
    settings: &LogSettings,
) -> Result<Vec<EpisodeLog>, RolloutLogError> {
    if settings.seeds.is_empty() {
        return Err(RolloutLogError::NoSeeds);
    }
    let max_steps = settings
        .max_steps
        .or_else(|| task.demo_max_steps(ExpertName::Markovian));
    let mut env = episode_env(task, settings, max_steps)?;
    let dt = 1.0 / env.spec().control_hz;
    let mut wrapped = Labelling {
        inner: expert,
        states: Vec::new(),
    };
    let mut logs = Vec::with_capacity(settings.seeds.len());
    for &seed in &settings.seeds {
        let ep =
            run_episode(&mut env, &mut wrapped, seed).map_err(|source| RolloutLogError::Env {
                what: format!("the {label} expert's episode of seed {seed}"),
                source,
            })?;
        let o = ep.outcome;
        logs.push(EpisodeLog {
            name: format!("{label}/seed_{seed}"),
            task,
            dt,
            outcome: EpisodeOutcome {
                seed: o.seed,
                success: o.success,
                steps: o.steps,
                failure: o.failure.or_else(|| (!o.success).then(|| "timeout".into())),
                subtasks_done: env.subtasks_done(),
            },
            observations: ep.observations,
            actions: ep.actions,
            states: std::mem::take(&mut wrapped.states),
        });
    }
    Ok(logs)
}

/// Rolls out `checkpoint` on `task` once per seed of `settings` at each execution horizon of
/// `t_exec` (through the sweep's loop, one environment per seed) and logs each episode as
/// `<name>/texec_<T>/seed_<seed>`, with the state the task's Markovian expert would be in at
/// every step (see the module docs). Errors with [`RolloutLogError::NoSeeds`], `Env` for an
/// env that cannot be made, `Eval` for a checkpoint that does not load or a rollout that
/// fails, `Expert` when the reference expert cannot be built.
pub fn log_policy_episodes(
    task: TaskName,
    checkpoint: &Path,
    name: &str,
    t_exec: &[usize],
    settings: &LogSettings,
) -> Result<Vec<EpisodeLog>, RolloutLogError> {
    if settings.seeds.is_empty() {
        return Err(RolloutLogError::NoSeeds);
    }
    let mut envs = settings
        .seeds
        .iter()
        .map(|_| episode_env(task, settings, settings.max_steps).map(TraceEnv::new))
        .collect::<Result<Vec<_>, _>>()?;
    let dt = 1.0 / envs[0].spec().control_hz;
    let mut reference = ExpertName::Markovian
        .make_with(task, &Default::default())
        .map_err(|e| RolloutLogError::Expert {
            task,
            reason: e.to_string(),
        })?;
    let mut logs = Vec::new();
    for &t in t_exec {
        let mut policy = load_policy(task, checkpoint)?;
        let cfg = RolloutConfig {
            t_exec: t,
            max_steps: settings.max_steps,
            ..RolloutConfig::default()
        };
        let result = rollout(&mut envs, &mut policy, &settings.seeds, &cfg)?;
        for (env, outcome) in envs.iter_mut().zip(result.episodes) {
            let (observations, actions) = env.take_trace();
            reference.reset(outcome.seed);
            let states = (1..=actions.len())
                .map(|i| {
                    reference.act(&observations[..i]);
                    reference.state_label(&observations[..i])
                })
                .collect();
            logs.push(EpisodeLog {
                name: format!("{name}/texec_{t}/seed_{}", outcome.seed),
                task,
                dt,
                outcome,
                observations,
                actions,
                states,
            });
        }
    }
    Ok(logs)
}

/// Writes `logs` as one rerun recording at `path` (see the module docs for its entities),
/// atomically: into a temporary file beside it, moved into place when complete, so an
/// interrupted write leaves no partial recording. Creates the parent folder. Errors with
/// [`RolloutLogError::NoRerun`] without the `rerun` feature, `Rerun` when the SDK fails,
/// `Write` for I/O.
pub fn write_rrd(path: &Path, logs: &[EpisodeLog]) -> Result<(), RolloutLogError> {
    #[cfg(feature = "rerun")]
    {
        rrd::write(path, logs)
    }
    #[cfg(not(feature = "rerun"))]
    {
        let _ = logs;
        Err(RolloutLogError::NoRerun {
            path: path.to_path_buf(),
        })
    }
}

/// Whether this build can write rerun recordings (the `rerun` feature).
pub const RERUN_ENABLED: bool = cfg!(feature = "rerun");

#[cfg(feature = "rerun")]
mod rrd {
    use super::{EpisodeLog, RolloutLogError};
    use std::path::Path;

    /// The recording's application id.
    const APP_ID: &str = "olx";

    pub(super) fn write(path: &Path, logs: &[EpisodeLog]) -> Result<(), RolloutLogError> {
        let write_err = |p: &Path| {
            let p = p.to_path_buf();
            move |source| RolloutLogError::Write { path: p, source }
        };
        let sdk_err = |reason: String| RolloutLogError::Rerun {
            path: path.to_path_buf(),
            reason,
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(write_err(dir))?;
        }
        let tmp = path.with_extension(format!("rrd.tmp{}", std::process::id()));
        {
            let rec = rerun::RecordingStreamBuilder::new(APP_ID)
                .save(&tmp)
                .map_err(|e| sdk_err(e.to_string()))?;
            for log in logs {
                log_episode(&rec, log).map_err(|e| sdk_err(e.to_string()))?;
            }
            rec.flush_blocking().map_err(|e| sdk_err(e.to_string()))?;
        }
        std::fs::rename(&tmp, path).map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            write_err(path)(e)
        })
    }

    /// Logs one episode into `rec`.
    pub(super) fn log_episode(
        rec: &rerun::RecordingStream,
        log: &EpisodeLog,
    ) -> Result<(), rerun::RecordingStreamError> {
        let root = &log.name;
        let tools = log.task.end_effector_names();
        let paths = log.end_effector_paths();
        for (tool, path) in tools.iter().zip(&paths) {
            let strip: Vec<[f32; 3]> = path.iter().map(|p| p.map(|v| v as f32)).collect();
            rec.log_static(
                format!("{root}/ee_trace/{tool}"),
                &rerun::LineStrips3D::new([strip]),
            )?;
        }
        let mut last_state: Option<&str> = None;
        for (t, obs) in log.observations.iter().enumerate() {
            rec.set_time_sequence("step", t as i64);
            rec.set_duration_secs("time", t as f64 * log.dt);
            for img in &obs.images {
                rec.log(
                    format!("{root}/camera/{}", img.camera),
                    &rerun::Image::from_rgb24(img.rgb.clone(), [img.width, img.height]),
                )?;
            }
            for (tool, path) in tools.iter().zip(&paths) {
                let Some(p) = path.get(t) else { continue };
                rec.log(
                    format!("{root}/ee/{tool}"),
                    &rerun::Points3D::new([p.map(|v| v as f32)]),
                )?;
            }
            if !obs.proprio.is_empty() {
                rec.log(
                    format!("{root}/proprio"),
                    &rerun::Scalars::new(obs.proprio.iter().copied()),
                )?;
            }
            if let Some(action) = log.actions.get(t) {
                rec.log(
                    format!("{root}/action"),
                    &rerun::Scalars::new(action.iter().copied()),
                )?;
            }
            if let Some(Some(state)) = log.states.get(t) {
                if last_state != Some(state.as_str()) {
                    rec.log(
                        format!("{root}/state"),
                        &rerun::TextLog::new(state.as_str()),
                    )?;
                    last_state = Some(state.as_str());
                }
            }
        }
        let o = &log.outcome;
        let text = match (&o.failure, o.success) {
            (_, true) => format!("success after {} steps", o.steps),
            (Some(f), false) => format!("failure after {} steps: {f}", o.steps),
            (None, false) => format!("failure after {} steps", o.steps),
        };
        let level = if o.success {
            rerun::TextLogLevel::INFO
        } else {
            rerun::TextLogLevel::WARN
        };
        rec.log(
            format!("{root}/outcome"),
            &rerun::TextLog::new(text).with_level(level),
        )?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_expert_log_has_one_state_per_action_and_an_end_effector_path() {
        let task = TaskName::PushTM;
        let mut expert = ExpertName::Markovian.make(task);
        let settings = LogSettings {
            seeds: vec![3],
            images: None,
            max_steps: Some(25),
        };
        let logs = log_expert_episodes(task, &mut expert, "m", &settings).unwrap();
        assert_eq!(logs.len(), 1);
        let log = &logs[0];
        assert_eq!(log.name, "m/seed_3");
        assert_eq!(log.outcome.seed, 3);
        assert_eq!(log.actions.len(), log.outcome.steps);
        assert_eq!(log.observations.len(), log.actions.len() + 1);
        assert_eq!(log.states.len(), log.actions.len());
        // The planner starts by approaching a contact: every step has a state.
        assert!(log.states.iter().all(|s| s.is_some()), "{:?}", log.states);
        assert!(log.states[0].as_deref().unwrap().starts_with("approach"));
        let paths = log.end_effector_paths();
        assert_eq!(paths.len(), 1);
        assert_eq!(paths[0].len(), log.observations.len());
        // The pusher moves, in the table plane.
        let (a, b) = (paths[0][0], *paths[0].last().unwrap());
        assert!(a[2] == 0.0 && b[2] == 0.0);
        assert!((a[0] - b[0]).hypot(a[1] - b[1]) > 0.01, "{a:?} -> {b:?}");
    }

    #[test]
    fn kitchen_end_effector_comes_from_the_joints_and_moves_with_the_arm() {
        let task = TaskName::Kitchen;
        let mut expert = ExpertName::Markovian.make(task);
        let settings = LogSettings {
            seeds: vec![0],
            images: None,
            max_steps: Some(15),
        };
        let log = &log_expert_episodes(task, &mut expert, "m", &settings).unwrap()[0];
        let paths = log.end_effector_paths();
        assert_eq!(paths.len(), 1);
        assert_eq!(paths[0].len(), log.observations.len());
        let (a, b) = (paths[0][0], *paths[0].last().unwrap());
        // The tool starts above the counter, in front of the robot's base.
        assert!(a[2] > 1.6 && a[2] < 2.6, "{a:?}");
        let moved = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
        assert!(moved > 0.05, "{a:?} -> {b:?}");
    }

    #[test]
    fn no_seeds_is_an_error() {
        let mut expert = ExpertName::Markovian.make(TaskName::PushTM);
        let settings = LogSettings {
            seeds: vec![],
            ..LogSettings::default()
        };
        let e = log_expert_episodes(TaskName::PushTM, &mut expert, "m", &settings).unwrap_err();
        assert!(matches!(e, RolloutLogError::NoSeeds), "{e}");
    }

    #[cfg(feature = "rerun")]
    #[test]
    fn a_recording_holds_every_entity_and_the_file_is_written_whole() {
        use rerun::log::{Chunk, LogMsg};
        use std::collections::BTreeMap;
        let task = TaskName::PushTM;
        let mut expert = ExpertName::Markovian.make(task);
        let settings = LogSettings {
            seeds: vec![1],
            images: Some(ImageObsConfig::new(32, 32, &[])),
            max_steps: Some(12),
        };
        let logs = log_expert_episodes(task, &mut expert, "m", &settings).unwrap();
        let steps = logs[0].outcome.steps;
        assert_eq!(steps, 12);

        let (rec, storage) = rerun::RecordingStreamBuilder::new("olx-test")
            .memory()
            .unwrap();
        rrd::log_episode(&rec, &logs[0]).unwrap();
        rec.flush_blocking().unwrap();
        let mut rows: BTreeMap<String, usize> = BTreeMap::new();
        for msg in storage.take() {
            if let LogMsg::ArrowMsg(_, arrow) = msg {
                let chunk = Chunk::from_arrow_msg(&arrow).unwrap();
                *rows.entry(chunk.entity_path().to_string()).or_default() += chunk.num_rows();
            }
        }
        let n_obs = steps + 1;
        let want = [
            ("/m/seed_1/camera/overhead", n_obs),
            ("/m/seed_1/camera/wrist", n_obs),
            ("/m/seed_1/ee/pusher", n_obs),
            ("/m/seed_1/ee_trace/pusher", 1),
            ("/m/seed_1/proprio", n_obs),
            ("/m/seed_1/action", steps),
            ("/m/seed_1/outcome", 1),
        ];
        for (entity, n) in want {
            assert_eq!(rows.get(entity), Some(&n), "{entity} in {rows:?}");
        }
        let changes = logs[0].states.windows(2).filter(|w| w[0] != w[1]).count() + 1;
        assert_eq!(rows.get("/m/seed_1/state"), Some(&changes), "{rows:?}");

        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub/r.rrd");
        write_rrd(&path, &logs).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..4], b"RRF2");
        let left: Vec<_> = std::fs::read_dir(path.parent().unwrap()).unwrap().collect();
        assert_eq!(left.len(), 1, "no temporary file is left: {left:?}");
    }

    #[cfg(not(feature = "rerun"))]
    #[test]
    fn without_the_feature_writing_names_the_feature_and_writes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.rrd");
        let e = write_rrd(&path, &[]).unwrap_err();
        assert!(e.to_string().contains("--features rerun"), "{e}");
        assert!(!path.exists());
    }
}
