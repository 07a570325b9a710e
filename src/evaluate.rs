//! `olx sweep` and `olx eval`: success-horizon sweeps of trained policies on a task.
//!
//! A policy's checkpoints may be listed one by one (checkpoint directories, those holding a
//! `config.json`) or as a run's checkpoint directory (the one holding `latest/`): that expands
//! to its kept top-k checkpoints, best validation first ([`expand_checkpoints`]). The sweep
//! itself is [`crate::eval::sweep`]; it writes `episodes.csv`, `success_horizon.csv`,
//! `summary.json` and the plots into `out`.
//!
//! ```no_run
//! use olx::eval::{PolicyEntry, SweepConfig};
//! use olx::evaluate::{run_sweep, SweepJobConfig};
//!
//! let cfg = SweepJobConfig {
//!     out: "results/sweep".into(),
//!     sweep: SweepConfig {
//!         policies: vec![PolicyEntry {
//!             name: "markovian".into(),
//!             checkpoints: vec!["runs/markovian/checkpoints".into()],
//!         }],
//!         ..SweepConfig::default()
//!     },
//!     ..SweepJobConfig::default()
//! };
//! let summary = run_sweep(&cfg)?;
//! println!("{} episodes", summary.n_episodes);
//! # Ok::<(), olx::evaluate::SweepJobError>(())
//! ```

use crate::catalog::TaskName;
use crate::eval::{
    rollout, sweep, DiffusionAdapter, EpisodeOutcome, EvalError, RecordingEnv, RolloutConfig,
    SweepConfig, SweepSummary,
};
use crate::slurm::SlurmSettings;
use olx_policy::checkpoint::LATEST;
use olx_policy::net::NetConfig;
use olx_policy::policy::Policy;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Settings of a sweep job (TOML; every field has a default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SweepJobConfig {
    /// The task (default `"pusht-m"`).
    pub task: TaskName,
    /// Output folder (default `"results/sweep"`).
    pub out: PathBuf,
    /// Evaluate at most this many checkpoints of a run directory (default 3; `0` = all kept).
    pub max_checkpoints: usize,
    /// The sweep: horizons, episodes, environments, policies.
    pub sweep: SweepConfig,
    /// How `olx sweep --slurm` submits it ([`crate::slurm`]); unused by a local sweep.
    pub slurm: SlurmSettings,
}

impl Default for SweepJobConfig {
    fn default() -> Self {
        Self {
            task: TaskName::PushTM,
            out: PathBuf::from("results/sweep"),
            max_checkpoints: 3,
            sweep: SweepConfig::default(),
            slurm: SlurmSettings::default(),
        }
    }
}

/// Why a sweep job failed.
#[derive(Debug, thiserror::Error)]
pub enum SweepJobError {
    /// A checkpoint path is neither a checkpoint nor a run's checkpoint directory.
    #[error("{path} is neither a checkpoint (no config.json) nor a run's checkpoint directory (no {LATEST}/)")]
    NotACheckpoint {
        /// The path.
        path: PathBuf,
    },
    /// A checkpoint's metadata could not be read.
    #[error("checkpoint {path}: {source}")]
    Checkpoint {
        /// The checkpoint.
        path: PathBuf,
        /// The error.
        source: olx_policy::error::PolicyError,
    },
    /// The sweep failed.
    #[error(transparent)]
    Eval(#[from] EvalError),
}

/// The checkpoints `path` stands for: itself if it holds a `config.json`; for a run's
/// checkpoint directory (holding `latest/`), its top-k checkpoints best first, at most `max`
/// (`0` = all), or `latest` when none was ranked. Errors with
/// [`SweepJobError::NotACheckpoint`] or [`SweepJobError::Checkpoint`].
pub fn expand_checkpoints(path: &Path, max: usize) -> Result<Vec<PathBuf>, SweepJobError> {
    if path.join("config.json").is_file() {
        return Ok(vec![path.to_path_buf()]);
    }
    let latest = path.join(LATEST);
    if !latest.join("config.json").is_file() {
        return Err(SweepJobError::NotACheckpoint {
            path: path.to_path_buf(),
        });
    }
    let mut out: Vec<PathBuf> = crate::training::ranked_checkpoints(path)
        .map_err(|source| SweepJobError::Checkpoint {
            path: latest.clone(),
            source,
        })?
        .into_iter()
        .filter(|p| p.join("config.json").is_file())
        .collect();
    if max > 0 {
        out.truncate(max);
    }
    if out.is_empty() {
        out.push(latest);
    }
    Ok(out)
}

/// Loads one checkpoint as the sweep's chunk policy. It reads the observation fields of the
/// low-dim keys the checkpoint was trained on (its `inputs`), or, in a checkpoint without
/// them, all of `task`'s ([`TaskName::policy_inputs`]). Errors with [`EvalError::Policy`]
/// when the checkpoint does not load or names a key `task` does not have.
pub fn load_policy(
    task: TaskName,
    checkpoint: &Path,
) -> Result<DiffusionAdapter<NetConfig>, EvalError> {
    load_policy_on(task, checkpoint, "cpu")
}

/// [`load_policy`] on `device` (`"cpu"` or `"cuda:<N>"`,
/// [`olx_policy::device::parse_device`]). Errors also with [`EvalError::Setup`] for a device
/// this build cannot open (a CUDA device without the `cuda` feature).
pub fn load_policy_on(
    task: TaskName,
    checkpoint: &Path,
    device: &str,
) -> Result<DiffusionAdapter<NetConfig>, EvalError> {
    let device = olx_policy::device::parse_device(device).map_err(|e| EvalError::Setup {
        what: "the policy's device".to_string(),
        source: Box::new(e),
    })?;
    let policy = Policy::<NetConfig>::load_on(checkpoint, &device).map_err(EvalError::policy)?;
    let inputs = match &policy.meta().inputs {
        Some(keys) => task
            .policy_inputs_of(&keys.low_dim)
            .map_err(EvalError::policy)?,
        None => task.policy_inputs(),
    };
    DiffusionAdapter::new(policy, inputs)
}

/// Runs the sweep of `cfg` (see the module docs). Errors: [`SweepJobError`] for checkpoint
/// paths, and every [`EvalError`] of [`crate::eval::sweep`].
pub fn run_sweep(cfg: &SweepJobConfig) -> Result<SweepSummary, SweepJobError> {
    let mut sc = cfg.sweep.clone();
    for entry in &mut sc.policies {
        let mut expanded = Vec::new();
        for c in &entry.checkpoints {
            for p in expand_checkpoints(Path::new(c), cfg.max_checkpoints)? {
                expanded.push(p.to_string_lossy().into_owned());
            }
        }
        entry.checkpoints = expanded;
    }
    let task = cfg.task;
    let cache = sc.feature_cache;
    let device = sc.device.clone();
    // The env's own time limit is the sweep's, so that a longer one than the task's is not
    // cut at the task's.
    let max_steps = sc.max_steps;
    Ok(sweep(
        &sc,
        &cfg.out,
        |_| task.make_env_with(None, max_steps),
        |_, ckpt| load_policy_on(task, Path::new(ckpt), &device).map(|p| p.feature_cache(cache)),
    )?)
}

/// Which episodes to record as GIFs, and how.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VideoSettings {
    /// Reset seeds of the recorded episodes (default the sweep's first two, 100000 and 100001).
    pub seeds: Vec<u64>,
    /// Execution horizons to record at (default `[1, 8]`).
    pub t_exec: Vec<usize>,
    /// Camera; default `None`: the task's ([`TaskName::video_camera`]: `overhead` for
    /// Push-T, `front` for GearInsertion).
    pub camera: Option<String>,
    /// Square image side in pixels (default 128).
    pub size: u32,
    /// Time limit in steps; `None` (default) uses the task's.
    pub max_steps: Option<usize>,
}

impl Default for VideoSettings {
    fn default() -> Self {
        Self {
            seeds: vec![100_000, 100_001],
            t_exec: vec![1, 8],
            camera: None,
            size: 128,
            max_steps: None,
        }
    }
}

/// A recorded episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordedEpisode {
    /// The GIF.
    pub path: PathBuf,
    /// Execution horizon.
    pub t_exec: usize,
    /// How the episode ended.
    pub outcome: EpisodeOutcome,
}

/// Why episodes could not be recorded.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The rollout failed (includes env construction: unknown camera, no `render` feature).
    #[error(transparent)]
    Eval(#[from] EvalError),
    /// A GIF could not be encoded or written.
    #[error(transparent)]
    Video(#[from] crate::video::VideoError),
}

/// Rolls out `checkpoint` on `task` for each seed and `T_exec` of `video` (through the same
/// loop as the sweep, one environment per seed) and writes
/// `<out_dir>/<name>_texec<T>_seed<S>.gif` at the control rate. The episodes use the given
/// seeds, but a sweep point with more environments batches its policy calls differently, so
/// a recorded episode shows the policy on that initial state, not necessarily the sweep's
/// exact trajectory. Errors: [`RecordError`].
pub fn record_policy_gifs(
    task: TaskName,
    checkpoint: &Path,
    name: &str,
    video: &VideoSettings,
    out_dir: &Path,
) -> Result<Vec<RecordedEpisode>, RecordError> {
    if video.seeds.is_empty() || video.t_exec.is_empty() {
        return Ok(Vec::new());
    }
    let camera = video
        .camera
        .clone()
        .unwrap_or_else(|| task.video_camera().to_string());
    let images = olx_tasks::pusht::ImageObsConfig {
        width: video.size,
        height: video.size,
        cameras: vec![camera.clone()],
    };
    let mut envs = video
        .seeds
        .iter()
        .map(|_| {
            task.make_env_with(Some(images.clone()), video.max_steps)
                .map(RecordingEnv::new)
        })
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| EvalError::Setup {
            what: format!("{task} environment with camera {camera:?}"),
            source: Box::new(e),
        })?;
    let mut out = Vec::new();
    for &t_exec in &video.t_exec {
        let mut policy = load_policy(task, checkpoint)?;
        let cfg = RolloutConfig {
            t_exec,
            max_steps: video.max_steps,
            ..RolloutConfig::default()
        };
        let result = rollout(&mut envs, &mut policy, &video.seeds, &cfg)?;
        let fps = envs
            .first()
            .map_or(10.0, |e| olx_core::env::Env::spec(e).control_hz);
        for (env, outcome) in envs.iter_mut().zip(result.episodes) {
            let path = out_dir.join(format!("{name}_texec{t_exec}_seed{}.gif", outcome.seed));
            if let Some(dir) = path.parent() {
                std::fs::create_dir_all(dir).map_err(|source| crate::video::VideoError::Write {
                    path: dir.to_path_buf(),
                    source,
                })?;
            }
            crate::video::write_gif(&path, &env.take_frames(), fps)?;
            out.push(RecordedEpisode {
                path,
                t_exec,
                outcome,
            });
        }
    }
    Ok(out)
}
