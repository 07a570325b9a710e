//! The `olx` command-line tool: `demos`, `train`, `sweep`, `eval`, `plot`, `quickstart`,
//! `experiment`, `dagger`, `teleop`, `ppo`, `export-dp`, `import-dp`, `export-lerobot`,
//! `import-lerobot`, and `sweep-point`/`sweep-merge` (the steps of a SLURM sweep).
//!
//! Every job command reads a TOML config whose fields all have defaults, in three layers:
//! the built-in defaults, then the file given with `--config`, then each `--set key=value`
//! (dotted keys reach nested tables, e.g. `--set train.batch_size=32`; values are TOML
//! literals, and a bare word is taken as a string). `--print-config` prints the resolved config
//! and exits, so `olx train --print-config` documents every option and its default. Unknown
//! keys are an error that names them.
//!
//! ```text
//! olx demos --set expert=markovian --set episodes=100 --set out=demos/m.zarr
//! olx train --set dataset=demos/m.zarr --set out=runs/m --set steps=3000
//! olx eval  --checkpoint runs/m/checkpoints --t-exec 1,2,4,8 --episodes 20
//! olx sweep --config sweep.toml
//! olx sweep --config sweep.toml --slurm --set slurm.partition=cpu   # a SLURM job array
//! olx plot  results/sweep
//! olx quickstart
//! olx ppo   --set minutes=50 --set out=results/ppo
//! olx demos --set expert=ppo --set ppo_agent=results/ppo/agent --set out=demos/ppo.zarr
//! olx export-dp --checkpoint runs/m/checkpoints --out export/dp
//! olx import-dp --set src=pusht_cchi_v7_replay.zarr --set out=demos/pusht_dp.zarr
//! olx export-lerobot --set src=demos/m.zarr --set out=lerobot/m --set lerobot.task='push the T'
//! olx import-lerobot --set src=lerobot/m --set out=demos/m_back.zarr
//! ```

// The subcommands' doc comments are also their `--help` text, where `[train]` names a TOML
// table and `<N>` a placeholder, not a link or an HTML tag.
#![allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
use crate::dagger::{run_dagger, DaggerConfig};
use crate::demos::{generate_demos, DemosConfig};
use crate::eval::{PolicyEntry, SweepConfig};
use crate::evaluate::{
    expand_checkpoints, record_policy_gifs, run_sweep, SweepJobConfig, VideoSettings,
};
use crate::experiment::{results_markdown, run_experiment, ExperimentConfig};
use crate::quickstart::{run_quickstart, QuickstartConfig};
use crate::report::{format_table, read_episodes_csv, success_horizon};
use crate::rollout_log::{
    log_expert_episodes, log_policy_episodes, write_rrd, LogSettings, RolloutLogError,
    RERUN_ENABLED,
};
use crate::training::{train_policy, TrainJobConfig};
use clap::{Args, Parser, Subcommand};
use olx_tasks::pusht::ImageObsConfig;
use serde::{de::DeserializeOwned, Serialize};
use std::path::{Path, PathBuf};

/// Command-line arguments of `olx`.
#[derive(Debug, Parser)]
#[command(
    name = "olx",
    version,
    about = "Open-loop execution studies: demos, Diffusion Policy training and success-horizon sweeps",
    long_about = "Open-loop execution studies: scripted-expert demos in MuJoCo, Diffusion Policy \
training with a chosen context length T_o, and success-horizon sweeps over the execution horizon \
T_exec.\n\nEvery job reads a TOML config (all fields have defaults): built-in defaults, then \
--config FILE, then each --set KEY=VALUE. Run a command with --print-config to see every option \
with its default."
)]
pub struct Cli {
    /// The command.
    #[command(subcommand)]
    pub command: Command,
}

/// The config layers every job command accepts.
#[derive(Debug, Clone, Default, Args)]
pub struct ConfigArgs {
    /// TOML file with the job's settings (missing fields keep their defaults).
    #[arg(long, short, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Override one setting: a dotted key and a TOML value, e.g. `train.batch_size=32`,
    /// `t_exec=[1,2,4]`, `out=results/x` (repeatable; applied after --config).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Print the resolved config as TOML and exit without running.
    #[arg(long)]
    pub print_config: bool,
}

/// Prepares the process's thread pools for olx's parallel jobs; call it first thing in
/// `main`, before any other thread starts.
///
/// olx runs independent jobs side by side (policies trained at once, sweep workers), each on
/// its own cores. candle's element-wise worker pool (one thread per core, spinning between
/// calls) would compete with them for those cores, slowing two concurrent training runs by
/// about 40%, so unless `CANDLE_NUM_THREADS` is set this sets it to 1: large element-wise
/// operations then run on the calling thread. Matrix products still use `RAYON_NUM_THREADS`,
/// which this fixes at candle's own default when it is unset, so that candle stops re-reading
/// `/proc/cpuinfo` at every product ([`olx_policy::device::pin_cpu_matmul_threads`]).
pub fn init_threads() {
    olx_policy::device::pin_cpu_matmul_threads();
    if std::env::var_os("CANDLE_NUM_THREADS").is_none() {
        // Safe here: no other thread exists yet to read the environment concurrently.
        std::env::set_var("CANDLE_NUM_THREADS", "1");
    }
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Generate expert demos of a task into a Zarr store.
    ///
    /// Keys: task ("pusht-m" | "pusht-d" | "gear-insertion" | "furniture-one-leg" | "kitchen"
    /// | "single-pill-dispense" | "slip-into-baggie"), expert ("markovian" | "non_markovian" |
    /// "ppo"), ppo_agent (the `agent` folder of `olx ppo`, for expert "ppo"), episodes
    /// (successful episodes kept), keep_failures, seed_base, max_attempts, threads, out,
    /// if_exists ("error" | "reuse" | "overwrite"), [non_markovian] (the injections), [noise]
    /// (std, clean_fraction: executed-action noise, clean actions recorded).
    Demos(ConfigArgs),
    /// Train a Diffusion Policy on a demo store.
    ///
    /// Keys: task, dataset, out, t_o, t_p, steps, max_train_episodes, val_ratio, split_seed,
    /// obs_keys, init_from, resume (continue an interrupted run of the same config), [net] (unet, down_dims, diffusion_step_embed_dim, double_encoder), [train] (seed,
    /// num_epochs, batch_size, optimizer, warmup_steps, grad_clip, ema, scheduler,
    /// num_inference_steps, val_every, checkpoint_every, top_k, ...).
    Train(ConfigArgs),
    /// Sweep policies × checkpoints × T_exec × episodes; write tables and plots.
    ///
    /// Keys: task, out, max_checkpoints, [sweep] (t_exec, episodes, n_envs, seed_base,
    /// policy_seed, max_steps, batched, latency_steps, transition_ms, feature_cache, workers,
    /// threads, title, [[sweep.policies]] name + checkpoints), [slurm] (job_name, partition,
    /// time, cpus_per_task, mem, max_parallel, sbatch_options, olx). A checkpoint may be a
    /// run's checkpoint directory: its best kept checkpoints are evaluated. With --slurm, the
    /// sweep is submitted as a SLURM job array, one task per (policy, checkpoint, T_exec),
    /// and a merge job writes `out` as a local sweep would; submitting again runs only the
    /// points without records.
    Sweep(SweepArgs),
    /// Evaluate one point of a SLURM sweep plan (what the array tasks of `olx sweep --slurm`
    /// run; the index defaults to SLURM_ARRAY_TASK_ID).
    SweepPoint(SweepPointArgs),
    /// Put the points of a SLURM sweep plan together into the sweep's tables and plots (what
    /// the merge job of `olx sweep --slurm` runs).
    SweepMerge(SweepMergeArgs),
    /// Evaluate one policy at a few execution horizons (a one-policy sweep).
    Eval(EvalArgs),
    /// Run a task's scripted expert on a few seeds and print how each episode ended and the
    /// states its state machine went through; --rerun logs the episodes (camera images,
    /// end-effector traces, actions, the state) to a rerun recording.
    Expert(ExpertArgs),
    /// Redraw the success-horizon table and plot from a sweep's episodes.csv (and print the
    /// subtasks done, for tasks made of subtasks).
    Plot(PlotArgs),
    /// Run the quick-start experiment: demos → training → sweep for each expert.
    ///
    /// Keys: out, task, experts, demos, demo_seed_base, [noise], [non_markovian], train_jobs,
    /// max_checkpoints, [train]
    /// (as `olx train`), [sweep] (as `olx sweep`'s [sweep]), [videos] (seeds, t_exec, camera, size).
    Quickstart(ConfigArgs),
    /// Run an experiment grid: demos, one policy per arm, a sweep per arm and T_exec, the
    /// tables, plots and RESULTS.md; a rerun reuses every finished stage.
    ///
    /// Keys: name, out, [grid] (tasks, experts, demos, t_o, double_encoder, seeds, noise =
    /// [{scale, clean_fraction}, ...]), demo_seed_base, [noise], [non_markovian.<task>],
    /// [train] (as `olx train`), train_jobs, max_checkpoints, [sweep] (as `olx sweep`'s),
    /// [[expect]] (task, expert, demos, t_o, double_encoder, shape = "decreasing" |
    /// "inverted_u" | "increasing" | "flat"). --size counts what it would run (demos,
    /// training steps, sweep episodes, what the output folder already holds) and runs nothing.
    Experiment(ExperimentArgs),
    /// Run HG-DAgger by rule on the arms of a base experiment: per arm and T_exec, rounds of
    /// failures, gating steps, expert corrections and fine-tuning; a rerun skips finished
    /// rounds.
    ///
    /// Keys: name, out, base (an experiment config file), t_exec, rounds, failures,
    /// max_rollouts, corrections, tries, [gate] (threshold, persist, back_off),
    /// finetune_steps, rollout_seed_base.
    Dagger(ConfigArgs),
    /// Train Push-T's PPO expert on state from parallel environments (ManiSkill's dense
    /// reward), save the agent, write the learning curve and evaluate it deterministically.
    ///
    /// Keys: task ("pusht-m" | "pusht-d"), out, n_envs, minutes, eval_episodes,
    /// eval_seed_base, threads, [ppo] (total_steps, n_steps, epochs, minibatches, gamma,
    /// gae_lambda, clip, lr, ent_coef, vf_coef, max_grad_norm, target_kl, hidden,
    /// init_log_std, seed, seed_base).
    Ppo(ConfigArgs),
    /// Export a checkpoint's FiLM U-Net under diffusion_policy's `ConditionalUnet1D` parameter
    /// names (`unet.safetensors`, `unet.json` with its constructor arguments, the normalizer
    /// and scheduler, and `unet_reference.safetensors`); check it with
    /// `scripts/check_dp_export.py`.
    ExportDp(ExportDpArgs),
    /// Import a diffusion_policy replay buffer (`data/<key>`, `meta/episode_ends`) into a new
    /// olx store. Keys: src, out, action (default "action"), low_dim (default: every float
    /// array), images (default: every (H, W, 3) byte array), conditions, expert.
    ImportDp(ConfigArgs),
    /// Drive the Push-T pusher by hand in a window (arrow keys/WASD, or the mouse) at 10 Hz and
    /// save the episodes as demos (`expert = "<task>/human"`). Keys: task, episodes, out,
    /// seed_base, input ("keys" | "mouse" | "gamepad"), speed, view, fps, max_steps,
    /// keep_failures.
    /// Backspace discards an episode, Escape stops.
    Teleop(ConfigArgs),
    /// Export a demo store as a LeRobotDataset v3.0 folder (Parquet data and episode files,
    /// `meta/info.json`, stats and tasks; images embedded as PNG). Keys: src, out, [lerobot]
    /// (task, fps, robot_type, data_file_size_mb).
    ExportLerobot(ConfigArgs),
    /// Import a LeRobotDataset v3.0 folder into a new olx store. Keys: src, out, [lerobot]
    /// (action, features, split_state, expert).
    ImportLerobot(ConfigArgs),
}

/// Settings of `olx export-lerobot`.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExportLeRobotConfig {
    /// The olx store to read (default `"demos/demos.zarr"`).
    pub src: PathBuf,
    /// The dataset folder to create (default `"lerobot/demos"`).
    pub out: PathBuf,
    /// How to write it.
    pub lerobot: olx_core::dataset::LeRobotExport,
}

impl Default for ExportLeRobotConfig {
    fn default() -> Self {
        Self {
            src: PathBuf::from("demos/demos.zarr"),
            out: PathBuf::from("lerobot/demos"),
            lerobot: Default::default(),
        }
    }
}

/// Settings of `olx import-lerobot`.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImportLeRobotConfig {
    /// The dataset folder to read (default `"lerobot/demos"`).
    pub src: PathBuf,
    /// The olx store to create (default `"demos/lerobot.zarr"`).
    pub out: PathBuf,
    /// Which features become which keys.
    pub lerobot: olx_core::dataset::LeRobotImport,
}

impl Default for ImportLeRobotConfig {
    fn default() -> Self {
        Self {
            src: PathBuf::from("lerobot/demos"),
            out: PathBuf::from("demos/lerobot.zarr"),
            lerobot: Default::default(),
        }
    }
}

/// Settings of `olx import-dp` (the fields of [`olx_core::dataset::ReplayImport`] beside
/// `src` and `out`).
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImportDpConfig {
    /// The replay buffer to read (default `"replay.zarr"`).
    pub src: PathBuf,
    /// The olx store to create (default `"demos/imported.zarr"`).
    pub out: PathBuf,
    /// The action array (default `"action"`).
    pub action: String,
    /// Low-dim observation arrays (default: every float array).
    pub low_dim: Option<Vec<String>>,
    /// Image arrays (default: every `(H, W, 3)` byte array).
    pub images: Option<Vec<String>>,
    /// Conditioning-label arrays (default none).
    pub conditions: Vec<String>,
    /// Expert name recorded per episode (default `"diffusion_policy_replay"`).
    pub expert: String,
}

impl Default for ImportDpConfig {
    fn default() -> Self {
        let k = olx_core::dataset::ReplayImport::default();
        Self {
            src: PathBuf::from("replay.zarr"),
            out: PathBuf::from("demos/imported.zarr"),
            action: k.action,
            low_dim: k.low_dim,
            images: k.images,
            conditions: k.conditions,
            expert: k.expert,
        }
    }
}

impl ImportDpConfig {
    /// The key roles to import with.
    pub fn keys(&self) -> olx_core::dataset::ReplayImport {
        olx_core::dataset::ReplayImport {
            action: self.action.clone(),
            low_dim: self.low_dim.clone(),
            images: self.images.clone(),
            conditions: self.conditions.clone(),
            expert: self.expert.clone(),
        }
    }
}

/// Arguments of `olx export-dp`.
#[derive(Debug, Clone, Args)]
pub struct ExportDpArgs {
    /// A checkpoint directory (e.g. `runs/policy/checkpoints/latest`), or a run's checkpoint
    /// directory (its best kept checkpoint).
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// Output folder.
    #[arg(long, default_value = "export/dp")]
    pub out: PathBuf,
    /// Export the raw training weights instead of the EMA (inference) weights.
    #[arg(long)]
    pub raw: bool,
}

/// Arguments of `olx experiment`.
#[derive(Debug, Clone, Args)]
pub struct ExperimentArgs {
    /// The config layers.
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Print how much the experiment runs (arms, demos, training steps, sweep points and
    /// episodes, upper bounds on environment steps and denoiser passes) and how much of it the
    /// output folder holds, and exit without running anything.
    #[arg(long, conflicts_with = "print_config")]
    pub size: bool,
}

/// Arguments of `olx sweep`.
#[derive(Debug, Clone, Args)]
pub struct SweepArgs {
    /// The config layers.
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Submit to SLURM as a job array (one task per grid point) and a merge job, instead of
    /// sweeping here.
    #[arg(long)]
    pub slurm: bool,
    /// With --slurm: print the scripts that would be submitted; write and submit nothing.
    #[arg(long, requires = "slurm")]
    pub dry_run: bool,
    /// With --slurm: wait for the merge job to end and print the table.
    #[arg(long, requires = "slurm", conflicts_with = "dry_run")]
    pub wait: bool,
}

/// Arguments of `olx sweep-point`.
#[derive(Debug, Clone, Args)]
pub struct SweepPointArgs {
    /// The plan (`<out>/slurm/plan.json`).
    #[arg(long)]
    pub plan: PathBuf,
    /// The point (default: `SLURM_ARRAY_TASK_ID`).
    #[arg(long)]
    pub index: Option<usize>,
}

/// Arguments of `olx sweep-merge`.
#[derive(Debug, Clone, Args)]
pub struct SweepMergeArgs {
    /// The plan (`<out>/slurm/plan.json`).
    #[arg(long)]
    pub plan: PathBuf,
}

/// Arguments of `olx eval`.
#[derive(Debug, Clone, Args)]
pub struct EvalArgs {
    /// A checkpoint directory, or a run's checkpoint directory (its best checkpoints).
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// The task.
    #[arg(long, default_value = "pusht-m")]
    pub task: crate::catalog::TaskName,
    /// Execution horizons, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1,2,4,8")]
    pub t_exec: Vec<usize>,
    /// Episodes per horizon.
    #[arg(long, default_value_t = 20)]
    pub episodes: usize,
    /// Environments stepped in parallel.
    #[arg(long, default_value_t = 10)]
    pub n_envs: usize,
    /// Checkpoints of a run directory to evaluate (0 = all kept).
    #[arg(long, default_value_t = 1)]
    pub max_checkpoints: usize,
    /// Name of the policy in the tables.
    #[arg(long, default_value = "policy")]
    pub name: String,
    /// Output folder.
    #[arg(long, default_value = "results/eval")]
    pub out: PathBuf,
    /// Also record GIFs of the best checkpoint for these seeds (comma-separated), at every
    /// --t-exec, into `<out>/videos/`.
    #[arg(long, value_delimiter = ',')]
    pub gif_seeds: Vec<u64>,
    /// Where the policy runs: "cpu" or "cuda:<N>" (needs olx built with `--features cuda`).
    #[arg(long, default_value = "cpu")]
    pub device: String,
    /// Also log the best checkpoint's episodes of the --gif-seeds (100000 if none) at every
    /// --t-exec to rerun, as `<out>/rollouts.rrd`: camera images, end-effector traces,
    /// actions and the Markovian expert's state (needs the `rerun` feature).
    #[arg(long)]
    pub rerun: bool,
}

/// Arguments of `olx expert`.
#[derive(Debug, Clone, Args)]
pub struct ExpertArgs {
    /// The task.
    #[arg(long, default_value = "pusht-m")]
    pub task: crate::catalog::TaskName,
    /// The expert: "markovian" or "non_markovian" (the paper's injections).
    #[arg(long, default_value = "markovian")]
    pub expert: crate::catalog::ExpertName,
    /// Reset seeds, comma-separated: one episode each.
    #[arg(long, value_delimiter = ',', default_value = "0")]
    pub seeds: Vec<u64>,
    /// Time limit in control steps (default: the task's; Kitchen's demos' 800).
    #[arg(long)]
    pub max_steps: Option<usize>,
    /// Log the episodes to rerun at this path (`.rrd`; needs the `rerun` feature).
    #[arg(long)]
    pub rerun: Option<PathBuf>,
    /// Side of the logged camera images in pixels (0: no images).
    #[arg(long, default_value_t = 96)]
    pub image_size: u32,
}

/// Arguments of `olx plot`.
#[derive(Debug, Clone, Args)]
pub struct PlotArgs {
    /// A sweep's output folder or its episodes.csv.
    pub input: PathBuf,
    /// Output path without extension (default: `<folder>/success_horizon`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Plot title.
    #[arg(long, default_value = "success horizon")]
    pub title: String,
}

/// A config that could not be built.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The config file could not be read.
    #[error("cannot read config {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The config file is not valid TOML.
    #[error("config {path} is not valid TOML: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's message.
        message: String,
    },
    /// A `--set` argument is malformed.
    #[error("--set `{arg}`: {reason}")]
    BadSet {
        /// The argument.
        arg: String,
        /// What is wrong.
        reason: String,
    },
    /// The merged settings do not fit the config (unknown key, wrong type, bad value).
    #[error("invalid config: {message}")]
    Invalid {
        /// The deserializer's message (names the key).
        message: String,
    },
}

/// Builds a config from its defaults, the TOML file `file` and the `key=value` overrides
/// `sets` (see the module docs). Errors name the file, the override or the key at fault.
///
/// ```
/// use olx::cli::resolve_config;
/// use olx::demos::DemosConfig;
///
/// let cfg: DemosConfig = resolve_config(None, &["episodes=5".into(), "expert=markovian".into()])?;
/// assert_eq!(cfg.episodes, 5);
/// assert!(resolve_config::<DemosConfig>(None, &["episode=5".into()]).is_err());
/// # Ok::<(), olx::cli::ConfigError>(())
/// ```
pub fn resolve_config<T: Serialize + DeserializeOwned + Default>(
    file: Option<&Path>,
    sets: &[String],
) -> Result<T, ConfigError> {
    let invalid = |e: &dyn std::fmt::Display| ConfigError::Invalid {
        message: e.to_string(),
    };
    let mut value = toml::Value::try_from(T::default()).map_err(|e| invalid(&e))?;
    if let Some(path) = file {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let user: toml::Table = toml::from_str(&text).map_err(|e| ConfigError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        merge(&mut value, toml::Value::Table(user));
    }
    for arg in sets {
        let (key, raw) = arg.split_once('=').ok_or_else(|| ConfigError::BadSet {
            arg: arg.clone(),
            reason: "expected KEY=VALUE".into(),
        })?;
        let key = key.trim();
        if key.is_empty() || key.split('.').any(str::is_empty) {
            return Err(ConfigError::BadSet {
                arg: arg.clone(),
                reason: "empty key".into(),
            });
        }
        let parsed = parse_value(raw.trim());
        let mut patch = parsed;
        for part in key.rsplit('.') {
            let mut t = toml::Table::new();
            t.insert(part.to_string(), patch);
            patch = toml::Value::Table(t);
        }
        merge(&mut value, patch);
    }
    value.try_into().map_err(|e: toml::de::Error| invalid(&e))
}

/// A `--set` value: a TOML literal, or else the raw text as a string.
fn parse_value(raw: &str) -> toml::Value {
    let doc = format!("v = {raw}");
    match toml::from_str::<toml::Table>(&doc) {
        Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(raw.into())),
        Err(_) => toml::Value::String(raw.to_string()),
    }
}

/// Deep-merges `patch` into `base`: tables merge key by key, anything else replaces.
fn merge(base: &mut toml::Value, patch: toml::Value) {
    match (base, patch) {
        (toml::Value::Table(b), toml::Value::Table(p)) => {
            for (k, v) in p {
                match b.get_mut(&k) {
                    Some(slot) => merge(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (slot, v) => *slot = v,
    }
}

/// Resolves a job config, or prints it and returns `None` with `--print-config`.
fn job_config<T: Serialize + DeserializeOwned + Default>(
    args: &ConfigArgs,
) -> Result<Option<T>, Box<dyn std::error::Error>> {
    let cfg: T = resolve_config(args.config.as_deref(), &args.sets)?;
    if args.print_config {
        print!("{}", toml::to_string_pretty(&cfg)?);
        return Ok(None);
    }
    Ok(Some(cfg))
}

/// Runs one parsed command line. Errors carry a message for the user.
pub fn run(cli: Cli) -> Result<(), Box<dyn std::error::Error>> {
    match cli.command {
        Command::Demos(a) => {
            let Some(cfg) = job_config::<DemosConfig>(&a)? else {
                return Ok(());
            };
            let r = generate_demos(&cfg)?;
            println!(
                "{}: {} episodes, {} steps ({} attempts, {:.1} s){}",
                r.path.display(),
                r.episodes,
                r.steps,
                r.attempts,
                r.elapsed_s,
                if r.reused { ", reused" } else { "" }
            );
        }
        Command::Train(a) => {
            let Some(cfg) = job_config::<TrainJobConfig>(&a)? else {
                return Ok(());
            };
            let r = train_policy(&cfg)?;
            println!(
                "trained {} steps ({} epochs over {} windows) in {:.1} s; final loss {:.4}",
                r.steps, r.epochs, r.windows, r.elapsed_s, r.final_loss
            );
            for c in &r.checkpoints {
                println!("  {}", c.display());
            }
        }
        Command::Sweep(a) => {
            let Some(cfg) = job_config::<SweepJobConfig>(&a.config)? else {
                return Ok(());
            };
            if a.slurm {
                return submit_to_slurm(&cfg, a.dry_run, a.wait);
            }
            let s = run_sweep(&cfg)?;
            println!(
                "{} episodes in {:.1} s; wrote {}",
                s.n_episodes,
                s.elapsed_s,
                cfg.out.display()
            );
        }
        Command::SweepPoint(a) => match crate::slurm::run_point(&a.plan, a.index)? {
            crate::slurm::PointRun::Ran(s) => {
                for p in &s.points {
                    println!(
                        "{} {} T_exec={}: {}/{} in {:.1} s",
                        p.policy, p.checkpoint, p.t_exec, p.rate.successes, p.rate.n, s.elapsed_s
                    );
                }
            }
            crate::slurm::PointRun::AlreadyDone => println!("point already has its records"),
        },
        Command::SweepMerge(a) => {
            let s = crate::slurm::merge(&a.plan)?;
            println!("{}", format_table(&s.points));
            println!("merged {} episodes", s.n_episodes);
        }
        Command::Eval(a) => {
            let gif = (!a.gif_seeds.is_empty()).then(|| VideoSettings {
                seeds: a.gif_seeds.clone(),
                t_exec: a.t_exec.clone(),
                ..VideoSettings::default()
            });
            let (name, checkpoint, task) = (a.name.clone(), a.checkpoint.clone(), a.task);
            let t_exec = a.t_exec.clone();
            let cfg = SweepJobConfig {
                task: a.task,
                out: a.out.clone(),
                max_checkpoints: a.max_checkpoints,
                sweep: SweepConfig {
                    t_exec: a.t_exec,
                    episodes: a.episodes,
                    n_envs: a.n_envs,
                    title: a.name.clone(),
                    device: a.device.clone(),
                    policies: vec![PolicyEntry {
                        name: a.name,
                        checkpoints: vec![a.checkpoint.to_string_lossy().into_owned()],
                    }],
                    ..SweepConfig::default()
                },
                slurm: Default::default(),
            };
            let s = run_sweep(&cfg)?;
            println!(
                "{} episodes in {:.1} s; wrote {}",
                s.n_episodes,
                s.elapsed_s,
                a.out.display()
            );
            if let Some(v) = gif {
                let best = expand_checkpoints(&checkpoint, 1)?.remove(0);
                for g in record_policy_gifs(task, &best, &name, &v, &a.out.join("videos"))? {
                    println!("  {} ({:?})", g.path.display(), g.outcome);
                }
            }
            if a.rerun {
                let best = expand_checkpoints(&checkpoint, 1)?.remove(0);
                let seeds = if a.gif_seeds.is_empty() {
                    vec![100_000]
                } else {
                    a.gif_seeds.clone()
                };
                let settings = LogSettings {
                    seeds,
                    ..LogSettings::default()
                };
                let logs = log_policy_episodes(task, &best, &name, &t_exec, &settings)?;
                let path = a.out.join("rollouts.rrd");
                write_rrd(&path, &logs)?;
                println!("logged {} episodes to {}", logs.len(), path.display());
            }
        }
        Command::Expert(a) => {
            if let Some(path) = &a.rerun {
                if !RERUN_ENABLED {
                    return Err(RolloutLogError::NoRerun { path: path.clone() }.into());
                }
            }
            let mut expert = a.expert.make_with(a.task, &Default::default())?;
            let settings = LogSettings {
                seeds: a.seeds.clone(),
                images: (a.image_size > 0)
                    .then(|| ImageObsConfig::new(a.image_size, a.image_size, &[])),
                max_steps: a.max_steps,
            };
            let label = a.expert.to_string();
            let logs = log_expert_episodes(a.task, &mut expert, &label, &settings)?;
            for l in &logs {
                let o = &l.outcome;
                let states = l
                    .states
                    .iter()
                    .flatten()
                    .fold(Vec::<&str>::new(), |mut v, s| {
                        if v.last() != Some(&s.as_str()) {
                            v.push(s);
                        }
                        v
                    });
                println!(
                    "seed {}: {} in {} steps; states: {}",
                    o.seed,
                    if o.success {
                        "success"
                    } else {
                        o.failure.as_deref().unwrap_or("failure")
                    },
                    o.steps,
                    states.join(" → ")
                );
            }
            if let Some(path) = &a.rerun {
                write_rrd(path, &logs)?;
                println!("logged {} episodes to {}", logs.len(), path.display());
            }
        }
        Command::Plot(a) => {
            let (csv, dir) = if a.input.is_dir() {
                (a.input.join("episodes.csv"), a.input.clone())
            } else {
                let dir = a.input.parent().map(PathBuf::from).unwrap_or_default();
                (a.input.clone(), dir)
            };
            let records = read_episodes_csv(&csv)
                .map_err(|e| format!("cannot read {}: {e}", csv.display()))?;
            let points = success_horizon(&records);
            let stem = a.out.unwrap_or_else(|| dir.join("success_horizon"));
            let (png, svg) = crate::plot::plot_success_horizon(&points, &a.title, &stem)?;
            println!("{}", format_table(&points));
            let subtasks = crate::report::subtask_table(&records);
            if !subtasks.is_empty() {
                println!("{}", crate::report::format_subtask_table(&subtasks));
            }
            println!("wrote {} and {}", png.display(), svg.display());
        }
        Command::Quickstart(a) => {
            let Some(cfg) = job_config::<QuickstartConfig>(&a)? else {
                return Ok(());
            };
            let r = run_quickstart(&cfg)?;
            println!(
                "quick start done in {:.1} min; results in {}",
                r.total_s / 60.0,
                cfg.out.display()
            );
        }
        Command::Experiment(a) => {
            let Some(cfg) = job_config::<ExperimentConfig>(&a.config)? else {
                return Ok(());
            };
            if a.size {
                println!("{}", crate::experiment::size::experiment_size(&cfg)?);
                return Ok(());
            }
            let r = run_experiment(&cfg)?;
            print!("{}", results_markdown(&cfg, &r.arms));
            println!(
                "{} done in {:.1} min ({} arms trained, {} points swept now); results in {}",
                cfg.name,
                r.total_s / 60.0,
                r.trained.len(),
                r.swept.len(),
                cfg.out.display()
            );
        }
        Command::ExportDp(a) => {
            let ckpt = expand_checkpoints(&a.checkpoint, 1)?.remove(0);
            let which = if a.raw {
                olx_policy::checkpoint::WeightSet::Raw
            } else {
                olx_policy::checkpoint::WeightSet::Ema
            };
            let r = olx_policy::export::export_diffusion_policy_unet(&ckpt, &a.out, which)?;
            println!(
                "exported {} tensors of {} ({} weights, global_cond_dim {}{}) to {}",
                r.tensors,
                ckpt.display(),
                r.config.weights,
                r.config.kwargs.global_cond_dim,
                if r.config.lowdim_global_cond {
                    ": diffusion_policy's low-dim obs_as_global_cond"
                } else {
                    ": olx encoder features"
                },
                a.out.display()
            );
        }
        Command::ImportDp(a) => {
            let Some(cfg) = job_config::<ImportDpConfig>(&a)? else {
                return Ok(());
            };
            let r = olx_core::dataset::import_replay_buffer(&cfg.src, &cfg.out, &cfg.keys())?;
            println!(
                "imported {} episodes ({} steps) from {} into {}",
                r.episodes,
                r.steps,
                cfg.src.display(),
                cfg.out.display()
            );
            for k in &r.keys {
                println!("  {:<16} {:?} {:?}", k.name, k.kind, k.shape);
            }
            for (name, why) in &r.skipped {
                println!("  skipped {name}: {why}");
            }
        }
        Command::Teleop(a) => {
            let Some(cfg) = job_config::<crate::teleop::TeleopConfig>(&a)? else {
                return Ok(());
            };
            let r = crate::teleop::run_teleop(&cfg)?;
            println!(
                "played {} episodes: kept {}, discarded {}; store {}",
                r.played,
                r.kept,
                r.discarded,
                r.out.display()
            );
        }
        Command::Ppo(a) => {
            let Some(cfg) = job_config::<crate::ppo_expert::PpoJobConfig>(&a)? else {
                return Ok(());
            };
            let r = crate::ppo_expert::train_ppo_expert(&cfg)?;
            println!(
                "PPO on {}: {} steps in {:.1} min ({} envs); deterministic success on {} held-out seeds {}; agent in {}, curve in {}",
                r.task,
                r.steps,
                r.train_s / 60.0,
                cfg.n_envs,
                cfg.eval_episodes,
                r.success,
                r.agent.display(),
                r.curve.display()
            );
            if let Some(e) = &r.plot_error {
                println!("  (no curve plot: {e})");
            }
        }
        Command::ExportLerobot(a) => {
            let Some(cfg) = job_config::<ExportLeRobotConfig>(&a)? else {
                return Ok(());
            };
            let r = olx_core::dataset::export_lerobot(&cfg.src, &cfg.out, &cfg.lerobot)?;
            println!(
                "exported {} episodes ({} frames, {} data files) of {} to {}",
                r.episodes,
                r.frames,
                r.data_files,
                cfg.src.display(),
                cfg.out.display()
            );
            for (name, shape) in &r.features {
                println!("  {name:<28} {shape:?}");
            }
        }
        Command::ImportLerobot(a) => {
            let Some(cfg) = job_config::<ImportLeRobotConfig>(&a)? else {
                return Ok(());
            };
            let r = olx_core::dataset::import_lerobot(&cfg.src, &cfg.out, &cfg.lerobot)?;
            println!(
                "imported {} episodes ({} frames) from {} into {}",
                r.episodes,
                r.frames,
                cfg.src.display(),
                cfg.out.display()
            );
            for (name, shape) in &r.features {
                println!("  {name:<20} {shape:?}");
            }
            for (name, why) in &r.skipped {
                println!("  skipped {name}: {why}");
            }
        }
        Command::Dagger(a) => {
            let Some(cfg) = job_config::<DaggerConfig>(&a)? else {
                return Ok(());
            };
            let r = run_dagger(&cfg)?;
            print!(
                "{}",
                std::fs::read_to_string(cfg.out.join("RESULTS.md")).unwrap_or_default()
            );
            println!(
                "{} done in {:.1} min ({} rounds run now); results in {}",
                cfg.name,
                r.total_s / 60.0,
                r.ran.len(),
                cfg.out.display()
            );
        }
    }
    Ok(())
}

/// `olx sweep --slurm`: submits (or with `dry_run` prints) the sweep's job array and merge job.
fn submit_to_slurm(
    cfg: &SweepJobConfig,
    dry_run: bool,
    wait: bool,
) -> Result<(), Box<dyn std::error::Error>> {
    let opts = crate::slurm::SubmitOptions { dry_run, wait };
    let s = crate::slurm::submit(cfg, &opts)?;
    let todo = format!("{} of {} points", s.pending.len(), s.n_points);
    if dry_run {
        println!(
            "# {todo} to run; the plan would be {}",
            s.plan_path.display()
        );
        println!("# --- points.sbatch ---\n{}", s.points_script);
        println!(
            "# --- merge.sbatch (after the array) ---\n{}",
            s.merge_script
        );
        return Ok(());
    }
    if let (Some(array), Some(merge)) = (&s.array_job, &s.merge_job) {
        println!("submitted {todo} as job array {array}, merge job {merge}");
        println!(
            "plan and logs in {}",
            s.plan_path.parent().unwrap_or(Path::new(".")).display()
        );
    } else {
        println!("all {} points have their records; merged here", s.n_points);
    }
    if let Some(m) = &s.merged {
        println!("{}", format_table(&m.points));
        println!("{} episodes; wrote {}", m.n_episodes, cfg.out.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn clap_definition_is_consistent() {
        Cli::command().debug_assert();
    }

    #[test]
    fn layers_apply_in_order_and_nested_keys_merge() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("t.toml");
        std::fs::write(&file, "t_o = 4\n[train]\nbatch_size = 16\n").unwrap();
        let cfg: TrainJobConfig =
            resolve_config(Some(&file), &["train.seed=7".into(), "t_o=8".into()]).unwrap();
        assert_eq!(cfg.t_o, 8);
        assert_eq!(cfg.train.batch_size, 16);
        assert_eq!(cfg.train.seed, 7);
        // Untouched nested fields keep the job's defaults (the laptop preset), not the
        // nested type's own defaults.
        assert_eq!(
            cfg.train.warmup_steps,
            TrainJobConfig::default().train.warmup_steps
        );
        // The paper's bf16 autocast is one key away (`olx train --set train.precision=bf16`).
        assert_eq!(cfg.train.precision, olx_policy::config::Precision::F32);
        let cfg: TrainJobConfig = resolve_config(None, &["train.precision=bf16".into()]).unwrap();
        assert_eq!(cfg.train.precision, olx_policy::config::Precision::Bf16);
        let e =
            resolve_config::<TrainJobConfig>(None, &["train.precision=fp4".into()]).unwrap_err();
        assert!(e.to_string().contains("fp4"), "{e}");
        let cfg: SweepJobConfig =
            resolve_config(None, &["sweep.t_exec=[1, 3]".into(), "out=res/x".into()]).unwrap();
        assert_eq!(cfg.sweep.t_exec, vec![1, 3]);
        assert_eq!(cfg.out, PathBuf::from("res/x"));
    }

    #[test]
    fn bad_input_is_named() {
        let e = resolve_config::<DemosConfig>(None, &["episodes".into()]).unwrap_err();
        assert!(e.to_string().contains("KEY=VALUE"), "{e}");
        let e = resolve_config::<DemosConfig>(None, &["epsodes=3".into()]).unwrap_err();
        assert!(e.to_string().contains("epsodes"), "{e}");
        let e = resolve_config::<DemosConfig>(None, &["task=pusht-z".into()]).unwrap_err();
        assert!(e.to_string().contains("pusht-z"), "{e}");
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("bad.toml");
        std::fs::write(&file, "episodes = = 3").unwrap();
        let e = resolve_config::<DemosConfig>(Some(&file), &[]).unwrap_err();
        assert!(matches!(e, ConfigError::Parse { .. }), "{e}");
        let e =
            resolve_config::<DemosConfig>(Some(&dir.path().join("none.toml")), &[]).unwrap_err();
        assert!(matches!(e, ConfigError::Read { .. }), "{e}");
    }

    #[test]
    fn every_default_config_round_trips_through_toml() {
        fn check<T: Serialize + DeserializeOwned + Default + PartialEq + std::fmt::Debug>() {
            let text = toml::to_string_pretty(&T::default()).unwrap();
            let back: T = toml::from_str(&text).unwrap();
            assert_eq!(back, T::default(), "{text}");
        }
        check::<DemosConfig>();
        check::<TrainJobConfig>();
        check::<SweepJobConfig>();
        check::<QuickstartConfig>();
        check::<ImportDpConfig>();
        check::<ExportLeRobotConfig>();
        check::<crate::teleop::TeleopConfig>();
        check::<ImportLeRobotConfig>();
        check::<crate::ppo_expert::PpoJobConfig>();
    }
}
