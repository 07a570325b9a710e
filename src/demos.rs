//! `olx demos`: scripted-expert demonstrations of a task, written to a Zarr episode store.
//!
//! Seeds `seed_base, seed_base + 1, …` are attempted in parallel (rayon) in seed order; the
//! first `episodes` successful ones are kept, so the store depends only on the config, never on
//! the thread count. Each episode is committed atomically (a crash leaves every earlier episode
//! readable), and a store that already exists is never touched unless the config says so:
//! `if_exists = "overwrite"` builds the new store beside it and swaps it in only when complete.
//!
//! ```no_run
//! use olx::demos::{generate_demos, DemosConfig};
//!
//! let cfg = DemosConfig { episodes: 10, out: "demos.zarr".into(), ..DemosConfig::default() };
//! let report = generate_demos(&cfg)?;
//! println!("{} episodes from {} attempts", report.episodes, report.attempts);
//! # Ok::<(), olx::demos::DemosError>(())
//! ```

use crate::catalog::{ExpertConfigError, ExpertName, Injections, TaskExpert, TaskName};
use crate::ppo_expert::PpoJobError;
use olx_core::dataset::{DatasetError, Episode, EpisodeMeta, EpisodeStore, Schema};
use olx_core::env::EnvError;
use olx_experts::noise::{ExecutionNoise, NoiseConfigError};
use olx_experts::rollout::Episode as ExpertEpisode;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What to do when the output store already exists.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IfExists {
    /// Stop with [`DemosError::Exists`] (default).
    #[default]
    Error,
    /// Keep it if it was made by the same task and expert and holds at least `episodes`
    /// episodes; otherwise stop with [`DemosError::Mismatch`].
    Reuse,
    /// Replace it, once the new store is complete.
    Overwrite,
}

/// Settings of a demo-generation run (TOML table; every field has a default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DemosConfig {
    /// Task (default `"pusht-m"`).
    pub task: TaskName,
    /// Expert (default `"markovian"`).
    pub expert: ExpertName,
    /// Successful episodes to keep (default 100).
    pub episodes: usize,
    /// First reset seed (default 0).
    pub seed_base: u64,
    /// Give up after this many attempted seeds; default `2·episodes + 20`.
    pub max_attempts: Option<usize>,
    /// Rayon threads; default: all cores. The output does not depend on it.
    pub threads: Option<usize>,
    /// The Zarr store to write (default `"demos.zarr"`).
    pub out: PathBuf,
    /// What to do when `out` exists (default `"error"`).
    pub if_exists: IfExists,
    /// The injections of the `non_markovian` expert, read as the task's own injection config
    /// (see [`Injections`]; default: that expert's defaults, all on; ignored by `markovian`).
    pub non_markovian: Injections,
    /// "Record clean, execute noisy": Gaussian noise on the executed actions, the expert's
    /// clean action recorded (default `None`: no noise). See `olx_experts::noise`.
    pub noise: Option<ExecutionNoise>,
    /// The agent folder of the `ppo` expert (`<out>/agent` of `olx ppo`; required by that
    /// expert, ignored by the others).
    pub ppo_agent: Option<PathBuf>,
    /// Keep every attempted episode, failed ones too, each with its success in the metadata
    /// (default false: the first `episodes` successes only). `episodes` then counts every
    /// episode kept.
    pub keep_failures: bool,
}

impl Default for DemosConfig {
    fn default() -> Self {
        Self {
            task: TaskName::PushTM,
            expert: ExpertName::Markovian,
            episodes: 100,
            seed_base: 0,
            max_attempts: None,
            threads: None,
            out: PathBuf::from("demos.zarr"),
            if_exists: IfExists::Error,
            non_markovian: Injections::default(),
            noise: None,
            ppo_agent: None,
            keep_failures: false,
        }
    }
}

impl DemosConfig {
    /// The configured expert: the scripted one with its injections, or the PPO agent loaded
    /// from `ppo_agent`. Errors with [`DemosError::Expert`] for bad injections or a `ppo`
    /// expert without `ppo_agent`, and [`DemosError::Ppo`] for an agent that does not load.
    pub fn make_expert(&self) -> Result<TaskExpert, DemosError> {
        match (self.expert, &self.ppo_agent) {
            (ExpertName::Ppo, Some(dir)) => Ok(TaskExpert::ppo(self.task, dir)?),
            (e, _) => Ok(e.make_with(self.task, &self.non_markovian)?),
        }
    }
}

/// What a demo-generation run did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DemosReport {
    /// The store.
    pub path: PathBuf,
    /// Episodes in the store.
    pub episodes: usize,
    /// Seeds attempted (0 when an existing store was reused).
    pub attempts: usize,
    /// Control steps in the store.
    pub steps: usize,
    /// Whether an existing store was reused.
    pub reused: bool,
    /// Wall-clock seconds.
    pub elapsed_s: f64,
}

/// Why demos could not be generated.
#[derive(Debug, thiserror::Error)]
pub enum DemosError {
    /// A config field is out of range.
    #[error("demos config: `{field}` = {value}: {reason}")]
    InvalidConfig {
        /// The field.
        field: &'static str,
        /// Its value.
        value: String,
        /// What is wrong.
        reason: &'static str,
    },
    /// The output exists and `if_exists` is `"error"`.
    #[error("{path} already exists; set `if_exists = \"reuse\"` or `\"overwrite\"`, or choose another `out`")]
    Exists {
        /// The store.
        path: PathBuf,
    },
    /// `if_exists = "reuse"` found a store that does not fit the config.
    #[error("cannot reuse {path}: {reason}")]
    Mismatch {
        /// The store.
        path: PathBuf,
        /// What differs.
        reason: String,
    },
    /// Too few successes within `max_attempts` seeds.
    #[error("only {successes} of {wanted} successful episodes after {attempts} attempts; raise `max_attempts`")]
    TooFewSuccesses {
        /// Successes found.
        successes: usize,
        /// Episodes asked for.
        wanted: usize,
        /// Seeds tried.
        attempts: usize,
    },
    /// The environment failed.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// The non-Markovian expert's config is invalid.
    #[error("demos config: non_markovian: {0}")]
    Expert(#[from] ExpertConfigError),
    /// The PPO expert's agent does not load or does not fit the task.
    #[error("demos config: ppo_agent: {0}")]
    Ppo(#[from] PpoJobError),
    /// The execution noise does not fit the task's action.
    #[error("demos config: noise: {0}")]
    Noise(#[from] NoiseConfigError),
    /// The store could not be written or read.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// The thread pool could not be built.
    #[error("thread pool: {0}")]
    ThreadPool(String),
    /// A filesystem operation failed.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
}

/// The dataset schema of `task`'s demos: its low-dim keys and the action key.
pub fn demo_schema(task: TaskName) -> Result<Schema, DatasetError> {
    let mut b = Schema::builder();
    for k in task.obs_keys() {
        b = b.low_dim(k.name, k.dim);
    }
    b.action(task.action_key(), task.action_dim()).build()
}

/// The expert's name in the per-episode metadata: `"<task>/<expert>"`.
pub fn expert_label(task: TaskName, expert: ExpertName) -> String {
    format!("{task}/{expert}")
}

/// Converts a recorded expert episode into a dataset episode of [`demo_schema`]: step `t`
/// holds observation `t` and the action taken after it (the final observation is dropped).
pub fn to_dataset_episode(
    task: TaskName,
    schema: &Schema,
    episode: &ExpertEpisode,
    meta: EpisodeMeta,
) -> Result<Episode, DatasetError> {
    let keys = task.obs_keys();
    let mut b = Episode::builder(schema);
    let mut buf = Vec::new();
    let mut f32s = Vec::new();
    for (obs, action) in episode.observations.iter().zip(&episode.actions) {
        for k in &keys {
            buf.clear();
            k.field.write(obs, &mut buf);
            f32s.clear();
            f32s.extend(buf.iter().map(|&v| v as f32));
            b.push_f32(k.name, &f32s)?;
        }
        f32s.clear();
        f32s.extend(action.iter().map(|&v| v as f32));
        b.push_f32(task.action_key(), &f32s)?;
    }
    b.meta(meta).build()
}

/// [`generate_demos`] with `cfg.if_exists` set to reuse a matching store and to replace one
/// made with other settings (demo stores are derived data), as the quick start and the
/// experiments keep theirs. Same errors, except the existing-store ones.
pub fn generate_or_reuse_demos(cfg: &DemosConfig) -> Result<DemosReport, DemosError> {
    let reuse = DemosConfig {
        if_exists: IfExists::Reuse,
        ..cfg.clone()
    };
    match generate_demos(&reuse) {
        Err(DemosError::Mismatch { .. }) => generate_demos(&DemosConfig {
            if_exists: IfExists::Overwrite,
            ..reuse
        }),
        r => r,
    }
}

/// Runs the config: see the module docs. Errors: [`DemosError::InvalidConfig`],
/// [`DemosError::Exists`] / [`DemosError::Mismatch`] for an existing store,
/// [`DemosError::TooFewSuccesses`], and the env, dataset and I/O errors.
pub fn generate_demos(cfg: &DemosConfig) -> Result<DemosReport, DemosError> {
    if cfg.episodes == 0 {
        return Err(DemosError::InvalidConfig {
            field: "episodes",
            value: "0".into(),
            reason: "must be at least 1",
        });
    }
    if cfg.threads == Some(0) {
        return Err(DemosError::InvalidConfig {
            field: "threads",
            value: "0".into(),
            reason: "must be at least 1 (or unset)",
        });
    }
    if let Some(noise) = &cfg.noise {
        noise.validate(cfg.task.action_dim())?;
    }
    // Bad injections or a missing agent fail before anything is touched; the expert built
    // here is the one the run uses (a PPO agent is loaded once).
    let proto = cfg.make_expert()?;
    let started = Instant::now();
    let out = &cfg.out;
    let target = if out.exists() {
        match cfg.if_exists {
            IfExists::Error => return Err(DemosError::Exists { path: out.clone() }),
            IfExists::Reuse => return reuse(cfg, &proto, started),
            IfExists::Overwrite => partial_path(out),
        }
    } else {
        out.clone()
    };
    if target.exists() {
        remove_dir(&target)?;
    }
    if let Some(parent) = target.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|source| DemosError::Io {
            path: parent.to_path_buf(),
            source,
        })?;
    }
    let pool = crate::progress::thread_pool(cfg.threads).map_err(DemosError::ThreadPool)?;
    let (attempts, steps) = {
        let target = &target;
        pool.install(move || write_store(cfg, proto, target))?
    };
    if target != *out {
        // The new store is complete: swap it in.
        remove_dir(out)?;
        std::fs::rename(&target, out).map_err(|source| DemosError::Io {
            path: out.clone(),
            source,
        })?;
    }
    Ok(DemosReport {
        path: out.clone(),
        episodes: cfg.episodes,
        attempts,
        steps,
        reused: false,
        elapsed_s: started.elapsed().as_secs_f64(),
    })
}

fn partial_path(out: &Path) -> PathBuf {
    let mut name = out.file_name().unwrap_or_default().to_os_string();
    name.push(".partial");
    out.with_file_name(name)
}

fn remove_dir(path: &Path) -> Result<(), DemosError> {
    std::fs::remove_dir_all(path).map_err(|source| DemosError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn reuse(
    cfg: &DemosConfig,
    proto: &TaskExpert,
    started: Instant,
) -> Result<DemosReport, DemosError> {
    let store = EpisodeStore::open(&cfg.out)?;
    let mismatch = |reason: String| DemosError::Mismatch {
        path: cfg.out.clone(),
        reason,
    };
    let want = expert_label(cfg.task, cfg.expert);
    if let Some(m) = store.metas().iter().find(|m| m.expert != want) {
        return Err(mismatch(format!(
            "it holds episodes of `{}`, the config asks for `{want}`",
            m.expert
        )));
    }
    let want_cfg = proto.config_json();
    if store.metas().iter().any(|m| m.expert_config != want_cfg) {
        return Err(mismatch(
            "its expert settings differ from the config's `non_markovian` table".into(),
        ));
    }
    let kept_failures = |m: &EpisodeMeta| {
        m.extra
            .get("keep_failures")
            .and_then(|v| v.as_bool())
            .unwrap_or(false)
    };
    if store
        .metas()
        .iter()
        .any(|m| kept_failures(m) != cfg.keep_failures)
    {
        return Err(mismatch(
            "its episodes were kept with another `keep_failures` setting".into(),
        ));
    }
    let want_noise = noise_json(cfg);
    if store.metas().iter().any(|m| {
        m.extra
            .get("execution_noise")
            .unwrap_or(&serde_json::Value::Null)
            != &want_noise
    }) {
        return Err(mismatch(
            "its episodes were executed with other `noise` settings".into(),
        ));
    }
    // Episodes are the first successes from `seed_base` on: another base is other data.
    if let Some(m) = store
        .metas()
        .iter()
        .find(|m| m.extra.get("seed_base") != Some(&serde_json::json!(cfg.seed_base)))
    {
        return Err(mismatch(match m.extra.get("seed_base") {
            Some(b) => format!(
                "its episodes were drawn from seeds starting at {b}, the config's `seed_base` \
                 is {}",
                cfg.seed_base
            ),
            None => "its episodes record no `seed_base` (an older store)".into(),
        }));
    }
    if store.n_episodes() < cfg.episodes {
        return Err(mismatch(format!(
            "it holds {} episodes, the config asks for {}",
            store.n_episodes(),
            cfg.episodes
        )));
    }
    if store.schema() != &demo_schema(cfg.task)? {
        return Err(mismatch("its schema is not this task's".into()));
    }
    Ok(DemosReport {
        path: cfg.out.clone(),
        episodes: store.n_episodes(),
        attempts: 0,
        steps: store.n_steps(),
        reused: true,
        elapsed_s: started.elapsed().as_secs_f64(),
    })
}

/// The `noise` settings as recorded in each episode's metadata (`null` for none).
fn noise_json(cfg: &DemosConfig) -> serde_json::Value {
    serde_json::to_value(&cfg.noise).unwrap_or(serde_json::Value::Null)
}

/// Generates into a fresh store at `path`; returns (attempts, steps).
fn write_store(
    cfg: &DemosConfig,
    proto: TaskExpert,
    path: &Path,
) -> Result<(usize, usize), DemosError> {
    let schema = demo_schema(cfg.task)?;
    let mut store = EpisodeStore::create(path, schema.clone())?;
    let max_attempts = cfg.max_attempts.unwrap_or(2 * cfg.episodes + 20);
    let chunk = (rayon::current_num_threads() * 4).max(8);
    let bar = crate::progress::bar(
        cfg.episodes as u64,
        "{prefix} {elapsed_precise} [{bar:30}] {pos}/{len} ({per_sec}, eta {eta}) {msg}",
    );
    bar.set_prefix(format!("{} {}", cfg.task, cfg.expert));
    let label = expert_label(cfg.task, cfg.expert);
    // Validated once; every worker builds its own from the same settings (each is reset per
    // episode), so the build cannot fail there. The PPO agent is loaded once and shared.
    let config_json = proto.config_json();
    let ppo = match &proto {
        TaskExpert::Ppo(e) => Some(e.clone()),
        _ => None,
    };
    let make_expert = || match &ppo {
        Some(e) => TaskExpert::Ppo(e.clone()),
        None => cfg
            .expert
            .make_with(cfg.task, &cfg.non_markovian)
            .expect("built above from the same settings"),
    };
    let (mut attempts, mut kept, mut steps) = (0usize, 0usize, 0usize);
    while kept < cfg.episodes && attempts < max_attempts {
        let mut n = chunk.min(max_attempts - attempts);
        if cfg.keep_failures {
            // Every episode is kept: attempt no more than are still wanted.
            n = n.min(cfg.episodes - kept);
        }
        let seeds: Vec<u64> = (attempts..attempts + n)
            .map(|i| cfg.seed_base.wrapping_add(i as u64))
            .collect();
        let make_env = || {
            cfg.task
                .make_env_with(None, cfg.task.demo_max_steps(cfg.expert))
        };
        let episodes = if cfg.keep_failures {
            olx_experts::demos::run_all(&seeds, make_env, make_expert, cfg.noise.as_ref())?
                .into_iter()
                .map(|(ep, _)| ep)
                .collect()
        } else {
            olx_experts::demos::generate_with(&seeds, make_env, make_expert, cfg.noise.as_ref())?
                .episodes
        };
        attempts += n;
        for ep in &episodes {
            if kept == cfg.episodes {
                break;
            }
            let mut extra = serde_json::json!({
                "task": cfg.task,
                "steps": ep.outcome.steps,
                "execution_noise": noise_json(cfg),
                "seed_base": cfg.seed_base,
            });
            if cfg.keep_failures {
                extra["keep_failures"] = true.into();
            }
            let meta = EpisodeMeta {
                seed: ep.outcome.seed,
                expert: label.clone(),
                expert_config: config_json.clone(),
                success: ep.outcome.success,
                extra,
            };
            store.append_episode(&to_dataset_episode(cfg.task, &schema, ep, meta)?)?;
            kept += 1;
            steps += ep.actions.len();
            bar.inc(1);
        }
        bar.set_message(if cfg.keep_failures {
            format!("{kept}/{attempts} kept")
        } else {
            format!("{kept}/{attempts} successful")
        });
    }
    bar.finish_and_clear();
    if kept < cfg.episodes {
        return Err(DemosError::TooFewSuccesses {
            successes: kept,
            wanted: cfg.episodes,
            attempts,
        });
    }
    Ok((attempts, steps))
}
