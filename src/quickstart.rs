//! The quick-start experiment: the paper's first result on Push-T in minutes.
//!
//! For each expert (default: `markovian` and `non_markovian`): generate demos, train one
//! low-dim Diffusion Policy with `T_o = 2`, then sweep `T_exec` over the trained checkpoints
//! and write the table and the success-horizon plot. The paper's claim to look for: the policy
//! trained on Markovian demos does best at `T_exec` = 1–2 and falls off, the one trained on
//! non-Markovian demos peaks at a larger `T_exec`.
//!
//! Output folder (default `results/quickstart/`):
//! - `demos/<expert>.zarr` — the demo stores (reused by a later run with the same settings);
//! - `runs/<expert>/checkpoints/` — the training runs (a previous run moves to
//!   `runs/<expert>.previous/`);
//! - `episodes.csv`, `success_horizon.csv`, `summary.json`, `success_horizon.png/.svg` — the
//!   sweep, policies named after their experts;
//! - `videos/<expert>_texec<T>_seed<S>.gif` — rollouts of each policy's best checkpoint;
//! - `quickstart.json` — the config and the time each stage took.

use crate::catalog::{ExpertName, Injections, TaskName};
use crate::demos::{generate_or_reuse_demos, DemosConfig, DemosError, DemosReport};
use crate::eval::{PolicyEntry, SweepConfig, SweepSummary};
use crate::evaluate::{
    expand_checkpoints, record_policy_gifs, run_sweep, RecordError, RecordedEpisode,
    SweepJobConfig, SweepJobError, VideoSettings,
};
use crate::training::{train_policies, TrainJobConfig, TrainJobError, TrainJobReport};
use olx_experts::noise::ExecutionNoise;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Settings of the quick start (TOML; every field has a default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QuickstartConfig {
    /// Output folder (default `"results/quickstart"`).
    pub out: PathBuf,
    /// The task (default `"pusht-m"`).
    pub task: TaskName,
    /// One policy per expert, named after it (default `["markovian", "non_markovian"]`).
    pub experts: Vec<ExpertName>,
    /// Demos per expert (default 300, as the paper's Push-T expert comparison).
    pub demos: usize,
    /// First demo seed (default 0; the sweep's seeds start at `sweep.seed_base`).
    pub demo_seed_base: u64,
    /// Executed-action noise of the demos, the clean expert actions recorded (see
    /// `olx_experts::noise`); default `None`, noise-free demos as in the paper's first
    /// experiment (1 cm of noise was measured not to help here, see the README).
    pub noise: Option<ExecutionNoise>,
    /// The injections of the `non_markovian` expert, read as the task's own config (see
    /// [`Injections`]; default: that expert's defaults).
    pub non_markovian: Injections,
    /// Training of every policy (`task`, `dataset` and `out` are set per expert; an unset
    /// `obs_keys` becomes the expert's [`TaskName::policy_keys`]).
    pub train: TrainJobConfig,
    /// Policies trained at once, each on its own thread with an equal share of the cores
    /// (default `None`: one per core, at most one per expert). Small networks train about
    /// twice as fast per core this way as one run spread over all cores (see BENCHMARKS.md).
    /// A program that calls [`run_quickstart`] should call [`crate::cli::init_threads`] first.
    pub train_jobs: Option<usize>,
    /// Checkpoints evaluated per policy, best validation first (default 1).
    pub max_checkpoints: usize,
    /// The sweep (`policies` is filled in; an empty `title` becomes `"<task title>, T_o = <t_o>"`,
    /// e.g. `"Push-T (M), T_o = 2"`).
    pub sweep: SweepConfig,
    /// Rollout GIFs of each policy's best checkpoint into `<out>/videos/` (default: seeds
    /// 100000 and 100001 at `T_exec` 1 and 8, overhead camera, 128²); `None` or
    /// `videos.seeds = []` for none. Needs the `render` feature.
    pub videos: Option<VideoSettings>,
}

impl Default for QuickstartConfig {
    /// Sized for a 2-core laptop: 300 noise-free demos per expert, a FiLM U-Net `[32, 64, 128]` trained 20 000 steps of batch 32 at lr
    /// 1e-3 (both policies at once), checkpoints every 2 epochs, the best one swept over all
    /// ten `T_exec` × 50 episodes on 50 parallel environments.
    fn default() -> Self {
        let mut train = TrainJobConfig {
            steps: Some(20_000),
            ..TrainJobConfig::default()
        };
        train.net.down_dims = vec![32, 64, 128];
        train.net.diffusion_step_embed_dim = 32;
        train.train.optimizer.lr = 1e-3;
        train.train.top_k = 2;
        train.train.val_every = 2;
        train.train.checkpoint_every = 2;
        Self {
            out: PathBuf::from("results/quickstart"),
            task: TaskName::PushTM,
            experts: crate::catalog::EXPERTS.to_vec(),
            demos: 300,
            demo_seed_base: 0,
            noise: None,
            non_markovian: Injections::default(),
            train,
            train_jobs: None,
            max_checkpoints: 1,
            sweep: SweepConfig {
                episodes: 50,
                n_envs: 50,
                title: String::new(),
                ..SweepConfig::default()
            },
            videos: Some(VideoSettings::default()),
        }
    }
}

/// What one stage took.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageTime {
    /// `"demos <expert>"`, `"train"` (all policies; each run's own time is in its report), `"sweep"`
    /// or `"videos"`.
    pub stage: String,
    /// Wall-clock seconds.
    pub seconds: f64,
}

/// What the quick start produced (also written as `quickstart.json`, without the sweep's
/// records).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct QuickstartReport {
    /// The config run.
    pub config: QuickstartConfig,
    /// Demo generation per expert.
    pub demos: Vec<DemosReport>,
    /// Training per expert.
    pub training: Vec<TrainJobReport>,
    /// The sweep.
    pub sweep: SweepSummary,
    /// Recorded rollout videos.
    pub videos: Vec<RecordedEpisode>,
    /// Time per stage.
    pub stages: Vec<StageTime>,
    /// Total wall-clock seconds.
    pub total_s: f64,
}

/// Why the quick start stopped.
#[derive(Debug, thiserror::Error)]
pub enum QuickstartError {
    /// A config field is out of range.
    #[error("quickstart config: `{field}`: {reason}")]
    InvalidConfig {
        /// The field.
        field: &'static str,
        /// What is wrong.
        reason: &'static str,
    },
    /// Demo generation failed.
    #[error("demos of `{expert}`: {source}")]
    Demos {
        /// The expert.
        expert: ExpertName,
        /// The error.
        source: DemosError,
    },
    /// Training failed.
    #[error("training on `{expert}` demos: {source}")]
    Train {
        /// The expert.
        expert: ExpertName,
        /// The error.
        source: TrainJobError,
    },
    /// The sweep failed.
    #[error(transparent)]
    Sweep(Box<SweepJobError>),
    /// Recording the rollout videos failed.
    #[error("rollout videos: {0}")]
    Videos(Box<RecordError>),
    /// A file operation failed.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
}

impl From<SweepJobError> for QuickstartError {
    fn from(e: SweepJobError) -> Self {
        Self::Sweep(Box::new(e))
    }
}

impl From<RecordError> for QuickstartError {
    fn from(e: RecordError) -> Self {
        Self::Videos(Box::new(e))
    }
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> QuickstartError + '_ {
    move |source| QuickstartError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Trains one policy per expert on its demos, `cfg.train_jobs` at a time.
fn train_all(
    cfg: &QuickstartConfig,
    demos: &[DemosReport],
) -> Result<Vec<TrainJobReport>, QuickstartError> {
    let mut jobs = Vec::new();
    for (&expert, d) in cfg.experts.iter().zip(demos) {
        let run = cfg.out.join("runs").join(expert.as_str());
        if run.exists() {
            let prev = cfg.out.join("runs").join(format!("{expert}.previous"));
            if prev.exists() {
                std::fs::remove_dir_all(&prev).map_err(io_err(&prev))?;
            }
            std::fs::rename(&run, &prev).map_err(io_err(&run))?;
        }
        let mut tc = TrainJobConfig {
            task: cfg.task,
            dataset: d.path.clone(),
            out: run,
            ..cfg.train.clone()
        };
        // Unless the config names the keys, each policy reads what the catalog gives a
        // policy of that expert's demos (Kitchen's non-Markovian one: no plan).
        tc.obs_keys = Some(tc.obs_keys_for(expert));
        jobs.push((expert.as_str().to_string(), tc));
    }
    train_policies(&jobs, cfg.train_jobs)
        .into_iter()
        .zip(&cfg.experts)
        .map(|(r, &expert)| r.map_err(|source| QuickstartError::Train { expert, source }))
        .collect()
}

/// Runs the quick start (see the module docs), printing one line per stage to stderr.
/// Errors name the stage and expert that failed.
pub fn run_quickstart(cfg: &QuickstartConfig) -> Result<QuickstartReport, QuickstartError> {
    if cfg.experts.is_empty() {
        return Err(QuickstartError::InvalidConfig {
            field: "experts",
            reason: "list at least one expert",
        });
    }
    let started = Instant::now();
    let mut stages = Vec::new();
    let mut timed = |stage: String, t: Instant| {
        let seconds = t.elapsed().as_secs_f64();
        eprintln!("[quickstart] {stage}: {seconds:.1} s");
        stages.push(StageTime { stage, seconds });
    };
    let mut demos = Vec::new();
    for &expert in &cfg.experts {
        let t = Instant::now();
        let dc = DemosConfig {
            task: cfg.task,
            expert,
            episodes: cfg.demos,
            seed_base: cfg.demo_seed_base,
            out: cfg.out.join("demos").join(format!("{expert}.zarr")),
            noise: cfg.noise.clone(),
            non_markovian: cfg.non_markovian.clone(),
            ..DemosConfig::default()
        };
        let r = generate_or_reuse_demos(&dc)
            .map_err(|source| QuickstartError::Demos { expert, source })?;
        eprintln!(
            "[quickstart] {} demos of `{expert}` ({} steps){}",
            r.episodes,
            r.steps,
            if r.reused {
                ", reused".to_string()
            } else {
                format!(", {} attempts", r.attempts)
            }
        );
        timed(format!("demos {expert}"), t);
        demos.push(r);
    }
    let t = Instant::now();
    let training = train_all(cfg, &demos)?;
    for (&expert, r) in cfg.experts.iter().zip(&training) {
        eprintln!(
            "[quickstart] trained on `{expert}`: {} steps in {:.1} s, final loss {:.4}, best val DDIM MSE {}",
            r.steps,
            r.elapsed_s,
            r.final_loss,
            r.best_val_mse
                .map_or_else(|| "n/a".to_string(), |v| format!("{v:.5}"))
        );
    }
    timed("train".into(), t);
    let t = Instant::now();
    let mut sweep = cfg.sweep.clone();
    if sweep.title.is_empty() {
        sweep.title = format!("{}, T_o = {}", cfg.task.title(), cfg.train.t_o);
    }
    sweep.policies = cfg
        .experts
        .iter()
        .zip(&training)
        .map(|(e, r)| PolicyEntry {
            name: e.as_str().to_string(),
            checkpoints: vec![r.checkpoint_dir.to_string_lossy().into_owned()],
        })
        .collect();
    let summary = run_sweep(&SweepJobConfig {
        task: cfg.task,
        out: cfg.out.clone(),
        max_checkpoints: cfg.max_checkpoints,
        sweep,
        ..SweepJobConfig::default()
    })?;
    timed("sweep".into(), t);
    let mut videos = Vec::new();
    if let Some(v) = &cfg.videos {
        let t = Instant::now();
        for (&expert, r) in cfg.experts.iter().zip(&training) {
            let best = expand_checkpoints(&r.checkpoint_dir, 1)?.remove(0);
            videos.extend(record_policy_gifs(
                cfg.task,
                &best,
                expert.as_str(),
                v,
                &cfg.out.join("videos"),
            )?);
        }
        timed("videos".into(), t);
    }
    let report = QuickstartReport {
        config: cfg.clone(),
        demos,
        training,
        sweep: summary,
        videos,
        stages,
        total_s: started.elapsed().as_secs_f64(),
    };
    let path = cfg.out.join("quickstart.json");
    let json = serde_json::to_vec_pretty(&report).map_err(|e| QuickstartError::Io {
        path: path.clone(),
        source: e.into(),
    })?;
    crate::report::write_atomic(&path, &json).map_err(io_err(&path))?;
    Ok(report)
}
