//! `olx train`: a Diffusion Policy trained on a demo store of a task.
//!
//! The store's low-dim keys (the default ones of [`TaskName::obs_keys`], or `obs_keys`) feed the policy; the network's
//! input and output widths come from the store, everything else from [`TrainJobConfig`]
//! (defaults: the laptop FiLM U-Net `[64, 128, 256]`, `T_o = 2`, `T_p = 15`, the laptop
//! training preset). Checkpoints go to `<out>/checkpoints/` (`latest` and the top k by
//! validation DDIM MSE), each loadable with `olx_policy::policy::Policy::load`.
//!
//! ```no_run
//! use olx::training::{train_policy, TrainJobConfig};
//!
//! let cfg = TrainJobConfig {
//!     dataset: "demos.zarr".into(),
//!     out: "runs/markovian".into(),
//!     ..TrainJobConfig::default()
//! };
//! let report = train_policy(&cfg)?;
//! println!("best checkpoints: {:?}", report.checkpoints);
//! # Ok::<(), olx::training::TrainJobError>(())
//! ```

use crate::catalog::{TaskName, UnknownKey};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use olx_core::dataset::{EpisodeStore, SamplerConfig, SplitConfig};
use olx_policy::checkpoint::LATEST;
use olx_policy::config::TrainConfig;
use olx_policy::net::{NetConfig, ShortRange, UnetType};
use olx_policy::train::{BatchSource, SequenceSource, SourceError, SourceKeys, Trainer};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// The tunable part of the network (widths of inputs and outputs come from the data).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NetSettings {
    /// U-Net variant (default `"film"`).
    pub unet: UnetType,
    /// U-Net stage widths (default `[64, 128, 256]`; the paper's `[256, 512, 1024]`).
    pub down_dims: Vec<usize>,
    /// Diffusion-step embedding width (default 64).
    pub diffusion_step_embed_dim: usize,
    /// Double encoder (default none).
    pub double_encoder: Option<ShortRange>,
}

impl Default for NetSettings {
    fn default() -> Self {
        let n = NetConfig::laptop_lowdim(2, 1, 2);
        Self {
            unet: n.unet,
            down_dims: n.down_dims,
            diffusion_step_embed_dim: n.diffusion_step_embed_dim,
            double_encoder: n.double_encoder,
        }
    }
}

/// Settings of a training run (TOML table; every field has a default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainJobConfig {
    /// The task whose demos `dataset` holds (default `"pusht-m"`).
    pub task: TaskName,
    /// The demo store (default `"demos.zarr"`).
    pub dataset: PathBuf,
    /// Run directory; checkpoints go to `<out>/checkpoints` (default `"runs/policy"`).
    pub out: PathBuf,
    /// Context length `T_o` (default 2).
    pub t_o: usize,
    /// Predicted future actions `T_p`, the newest included (default 15); the network denoises
    /// `T = T_o + T_p − 1` actions (past-token prediction).
    pub t_p: usize,
    /// Optimizer steps; when set it overrides `train.num_epochs` with
    /// `ceil(steps / batches_per_epoch)`. Default `None`.
    pub steps: Option<u64>,
    /// Use only the first this many training episodes (default all).
    pub max_train_episodes: Option<usize>,
    /// Fraction of episodes held out for validation (default 0.05).
    pub val_ratio: f64,
    /// Seed of the train/validation split (default 42).
    pub split_seed: u64,
    /// The low-dim keys the policy reads, in order, each one of the task's
    /// ([`TaskName::obs_keys`]); default `None`: the default ones. The checkpoints record the keys,
    /// so evaluation feeds the policy the same ones. E.g. `["agent_pos", "object_state"]` for
    /// a Kitchen policy that does not see the plan ([`TaskName::policy_keys`]).
    pub obs_keys: Option<Vec<String>>,
    /// Fine-tune from this checkpoint (default `None`: fresh weights): the run starts from its
    /// raw and EMA weights, network and normalizer (`net` is then unused) with a fresh
    /// optimizer and schedule (`olx_policy::train::Trainer::warm_start`); the store must hold
    /// the checkpoint's keys.
    pub init_from: Option<PathBuf>,
    /// Continue an interrupted run (default `false`): when `<out>/checkpoints/latest` was
    /// written by a run of this same config (network, training settings, dataset hash and keys),
    /// training resumes from it and ends exactly as the uninterrupted run would have
    /// (`olx_policy::train::Trainer::resume`); otherwise it starts afresh. A finished run is
    /// then not redone. See [`resumable_run`].
    pub resume: bool,
    /// The network.
    pub net: NetSettings,
    /// The training loop (default the laptop preset, [`TrainConfig::laptop`]).
    pub train: TrainConfig,
    /// Where to train: `"cpu"` (default) or `"cuda:<N>"`, which needs olx built with the
    /// `cuda` feature ([`olx_policy::device::parse_device`]). Checkpoints load on any device.
    pub device: String,
}

impl Default for TrainJobConfig {
    fn default() -> Self {
        Self {
            task: TaskName::PushTM,
            dataset: PathBuf::from("demos.zarr"),
            out: PathBuf::from("runs/policy"),
            t_o: 2,
            t_p: 15,
            steps: None,
            max_train_episodes: None,
            val_ratio: 0.05,
            split_seed: 42,
            obs_keys: None,
            init_from: None,
            resume: false,
            net: NetSettings::default(),
            train: TrainConfig::laptop(),
            device: "cpu".to_string(),
        }
    }
}

/// What a training run produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainJobReport {
    /// The run's checkpoint directory.
    pub checkpoint_dir: PathBuf,
    /// Kept checkpoints, best validation DDIM MSE first, then `latest`.
    pub checkpoints: Vec<PathBuf>,
    /// Optimizer steps done.
    pub steps: u64,
    /// Epochs done.
    pub epochs: usize,
    /// Training windows per epoch.
    pub windows: usize,
    /// Mean training loss of the last epoch.
    pub final_loss: f64,
    /// Best validation DDIM MSE.
    pub best_val_mse: Option<f64>,
    /// Wall-clock seconds of this call (a resumed run counts only the training after it resumed).
    pub elapsed_s: f64,
    /// Content hash of the demo store trained on (`EpisodeStore::content_hash`), so that a
    /// store made again with the same content is known to be the same data; `None` in
    /// reports written before it was recorded.
    #[serde(default)]
    pub store_hash: Option<String>,
}

/// Why training could not run.
#[derive(Debug, thiserror::Error)]
pub enum TrainJobError {
    /// A config field is out of range.
    #[error("train config: `{field}` = {value}: {reason}")]
    InvalidConfig {
        /// The field.
        field: &'static str,
        /// Its value.
        value: String,
        /// What is wrong.
        reason: &'static str,
    },
    /// The dataset could not be opened or does not fit the task.
    #[error("dataset {path}: {source}")]
    Dataset {
        /// The store.
        path: PathBuf,
        /// The error.
        source: SourceError,
    },
    /// `obs_keys` names a key the task does not have.
    #[error("train config: `obs_keys`: {0}")]
    UnknownKey(#[from] UnknownKey),
    /// The policy could not be built or trained.
    #[error(transparent)]
    Policy(#[from] olx_policy::error::PolicyError),
    /// `device` names no device this build can open.
    #[error("train config: `device`: {0}")]
    Device(#[from] olx_policy::device::DeviceError),
}

impl TrainJobConfig {
    /// The network config for a dataset of `low_dim` observation and `action_dim` action
    /// values per step.
    pub fn net_config(&self, low_dim: usize, action_dim: usize) -> NetConfig {
        NetConfig {
            unet: self.net.unet,
            down_dims: self.net.down_dims.clone(),
            diffusion_step_embed_dim: self.net.diffusion_step_embed_dim,
            double_encoder: self.net.double_encoder,
            horizon: self.t_o + self.t_p - 1,
            seed: self.train.seed,
            ..NetConfig::laptop_lowdim(action_dim, low_dim, self.t_o)
        }
    }

    fn validate(&self) -> Result<(), TrainJobError> {
        let bad = |field, value: String, reason| {
            Err(TrainJobError::InvalidConfig {
                field,
                value,
                reason,
            })
        };
        if self.t_o == 0 {
            return bad("t_o", "0".into(), "must be at least 1");
        }
        if self.t_p == 0 {
            return bad("t_p", "0".into(), "must be at least 1");
        }
        if self.steps == Some(0) {
            return bad("steps", "0".into(), "must be at least 1 (or unset)");
        }
        if !(0.0..1.0).contains(&self.val_ratio) {
            return bad("val_ratio", self.val_ratio.to_string(), "must be in [0, 1)");
        }
        if let Some(keys) = &self.obs_keys {
            if keys.is_empty() {
                return bad(
                    "obs_keys",
                    "[]".into(),
                    "must name at least one key (or be unset)",
                );
            }
            self.task.policy_inputs_of(keys)?;
        }
        Ok(())
    }

    /// `obs_keys` if set, else the default keys of a policy of `expert`'s demos
    /// ([`TaskName::policy_keys`]), as the quick start and the experiments fill them in.
    pub fn obs_keys_for(&self, expert: crate::catalog::ExpertName) -> Vec<String> {
        self.obs_keys.clone().unwrap_or_else(|| {
            let keys = self.task.policy_keys(expert);
            keys.iter().map(|k| k.name.to_string()).collect()
        })
    }

    /// The low-dim keys the policy reads: `obs_keys`, or the task's default keys.
    pub fn input_keys(&self) -> Vec<String> {
        match &self.obs_keys {
            Some(keys) => keys.clone(),
            None => self
                .task
                .obs_keys()
                .iter()
                .filter(|k| k.default)
                .map(|k| k.name.to_string())
                .collect(),
        }
    }
}

/// Trains the policy of `cfg` (see the module docs) and returns its checkpoints.
///
/// Errors: [`TrainJobError::InvalidConfig`]; [`TrainJobError::Dataset`] when the store is
/// missing, unreadable, or lacks the task's keys; [`TrainJobError::Policy`] for a bad network
/// or training config, a dataset too small for one batch, or a non-finite loss.
pub fn train_policy(cfg: &TrainJobConfig) -> Result<TrainJobReport, TrainJobError> {
    train(cfg, None)
}

/// [`train_policy`] drawing its progress on `bar` (e.g. one line of an indicatif
/// `MultiProgress` when several policies train at once; see
/// `olx_policy::train::Trainer::set_progress_bar`). Same errors.
pub fn train_policy_with_progress(
    cfg: &TrainJobConfig,
    bar: indicatif::ProgressBar,
) -> Result<TrainJobReport, TrainJobError> {
    train(cfg, Some(bar))
}

/// The content hash of the demo store at `path` ([`EpisodeStore::content_hash`]). Errors:
/// [`TrainJobError::Dataset`] when the store cannot be opened or read.
pub fn store_hash(path: &Path) -> Result<String, TrainJobError> {
    let dataset = |e: olx_core::dataset::DatasetError| TrainJobError::Dataset {
        path: path.to_path_buf(),
        source: SourceError::from(e),
    };
    let store = EpisodeStore::open(path).map_err(dataset)?;
    Ok(store.content_hash().map_err(dataset)?.0)
}

/// The run `cfg` would continue: `<out>/checkpoints/latest` when it was written by a run of
/// this same config (the same network, training settings, dataset hash and keys), else `None`
/// (no checkpoint, or one of another config). Used by [`train_policy`] when `cfg.resume` is
/// set; ignores `cfg.resume` itself.
///
/// Errors: those of [`train_policy`] before training starts (a bad config, an unreadable
/// store or `init_from` checkpoint).
pub fn resumable_run(cfg: &TrainJobConfig) -> Result<Option<PathBuf>, TrainJobError> {
    let job = Prepared::new(cfg)?;
    job.resumable(cfg)
}

/// Whether the last checkpoint in `cfg.out` was written by a run of this same config (the
/// same network, training settings, dataset hash and keys, as [`resumable_run`] checks):
/// `Some(true)` or `Some(false)`, or `None` when `cfg.out` holds no readable checkpoint (a
/// run whose checkpoints were deleted cannot say what it was trained with).
///
/// Errors: those of [`train_policy`] before training starts.
pub fn checkpoint_matches(cfg: &TrainJobConfig) -> Result<Option<bool>, TrainJobError> {
    Prepared::new(cfg)?.matches(cfg)
}

/// A training job's sources and configs, as [`train_policy`] builds them.
struct Prepared {
    train: SequenceSource,
    val: SequenceSource,
    net: NetConfig,
    tc: TrainConfig,
}

impl Prepared {
    fn new(cfg: &TrainJobConfig) -> Result<Self, TrainJobError> {
        cfg.validate()?;
        let horizon = cfg.t_o + cfg.t_p - 1;
        let keys = SourceKeys {
            low_dim: cfg.input_keys(),
            action: cfg.task.action_key().to_string(),
            ..SourceKeys::default()
        };
        let split = SplitConfig {
            val_ratio: cfg.val_ratio,
            seed: cfg.split_seed,
            max_train_episodes: cfg.max_train_episodes,
        };
        let (train, val) = SequenceSource::open_split(
            &cfg.dataset,
            SamplerConfig::authors(horizon, cfg.t_o),
            keys,
            &split,
        )
        .map_err(|source| TrainJobError::Dataset {
            path: cfg.dataset.clone(),
            source,
        })?;
        let net = cfg.net_config(train.low_dim_dim(), train.action_dim());
        let mut tc = cfg.train.clone();
        if let Some(steps) = cfg.steps {
            let windows = train.len();
            let per_epoch = if tc.drop_last {
                windows / tc.batch_size.max(1)
            } else {
                windows.div_ceil(tc.batch_size.max(1))
            };
            if per_epoch == 0 {
                return Err(TrainJobError::InvalidConfig {
                    field: "train.batch_size",
                    value: tc.batch_size.to_string(),
                    reason: "larger than the number of training windows",
                });
            }
            tc.num_epochs = (steps as usize).div_ceil(per_epoch).max(1);
        }
        Ok(Self {
            train,
            val,
            net,
            tc,
        })
    }

    fn resumable(&self, cfg: &TrainJobConfig) -> Result<Option<PathBuf>, TrainJobError> {
        let latest = cfg.out.join("checkpoints").join(LATEST);
        Ok((self.matches(cfg)? == Some(true)).then_some(latest))
    }

    /// Whether `<out>/checkpoints/latest` was written by a run of this config; `None` when
    /// there is no readable checkpoint there.
    fn matches(&self, cfg: &TrainJobConfig) -> Result<Option<bool>, TrainJobError> {
        let latest = cfg.out.join("checkpoints").join(LATEST);
        let Ok(meta) = olx_policy::checkpoint::read_meta::<NetConfig>(&latest) else {
            return Ok(None);
        };
        // A fine-tune's network is its initial checkpoint's.
        let model = match &cfg.init_from {
            Some(init) => olx_policy::checkpoint::read_meta::<NetConfig>(init)?.model,
            None => self.net.clone(),
        };
        Ok(Some(
            meta.model == model
                && meta.train == self.tc
                && meta.dataset_hash == self.train.dataset_hash()
                && meta.inputs == self.train.source_keys(),
        ))
    }
}

fn train(
    cfg: &TrainJobConfig,
    bar: Option<indicatif::ProgressBar>,
) -> Result<TrainJobReport, TrainJobError> {
    let started = Instant::now();
    // Before anything is read: a device this build cannot open fails at once.
    let device = olx_policy::device::parse_device(&cfg.device)?;
    let job = Prepared::new(cfg)?;
    let resume_from = if cfg.resume {
        job.resumable(cfg)?
    } else {
        None
    };
    let Prepared {
        train,
        val,
        net,
        tc,
    } = job;
    let windows = train.len();
    let mut trainer = match (&resume_from, &cfg.init_from) {
        (Some(latest), _) => Trainer::<NetConfig>::resume(latest, &train, &cfg.out, device)?,
        (None, Some(ckpt)) => Trainer::<NetConfig>::warm_start(ckpt, tc, &train, &cfg.out, device)?,
        (None, None) => Trainer::new(net, tc, &train, &cfg.out, device)?,
    };
    if let Some(bar) = bar {
        trainer.set_progress_bar(bar);
    }
    let val_src: Option<&dyn BatchSource> = if val.is_empty() { None } else { Some(&val) };
    let report = trainer.train(&train, val_src, None)?;
    let root = trainer.checkpoint_root();
    let mut ranked = ranked_checkpoints(&root)?;
    ranked.push(report.latest.clone());
    Ok(TrainJobReport {
        checkpoint_dir: root,
        checkpoints: ranked,
        steps: report.global_step,
        epochs: report.epochs_done,
        windows,
        final_loss: report.history.last().map_or(f64::NAN, |r| r.train_loss),
        best_val_mse: report.best.as_ref().map(|b| b.val_ddim_mse),
        elapsed_s: started.elapsed().as_secs_f64(),
        store_hash: Some(store_hash(&cfg.dataset)?),
    })
}

/// Trains several policies, `at_once` of them at a time (default `None`: one per core, at most
/// one per job), each on its own thread with an equal share of the cores; returns each job's
/// result in order. `jobs` pairs a name (the prefix of its progress line) with its config.
///
/// Small networks on few cores train faster this way than one run after another on all cores
/// (about 2× on 2 cores, see BENCHMARKS.md): the runs' per-operation overheads overlap instead
/// of each matrix product being split. A program that trains several at once should call
/// [`crate::cli::init_threads`] first. Each run's errors are those of [`train_policy`].
pub fn train_policies(
    jobs: &[(String, TrainJobConfig)],
    at_once: Option<usize>,
) -> Vec<Result<TrainJobReport, TrainJobError>> {
    train_policies_each(jobs, at_once, &|_, _| {})
}

/// A run's line in `multi`, styled and named before it joins, so that nothing is drawn for it
/// until its trainer sets the length (no `0/0 steps` line while the run loads its data).
fn run_bar(multi: &MultiProgress, style: Option<&ProgressStyle>, name: &str) -> ProgressBar {
    let b = ProgressBar::with_draw_target(Some(0), indicatif::ProgressDrawTarget::hidden());
    if let Some(style) = style {
        b.set_style(style.clone());
    }
    b.set_prefix(name.to_owned());
    multi.add(b)
}

/// [`train_policies`], calling `on_done(i, &result)` as soon as job `i` ends (on the thread
/// that trained it), so that a caller can record each finished run before the slowest one
/// ends: an interruption then loses only the runs still training.
pub fn train_policies_each(
    jobs: &[(String, TrainJobConfig)],
    at_once: Option<usize>,
    on_done: &(dyn Fn(usize, &Result<TrainJobReport, TrainJobError>) + Sync),
) -> Vec<Result<TrainJobReport, TrainJobError>> {
    if jobs.is_empty() {
        return Vec::new();
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let at_once = at_once.unwrap_or(cores).clamp(1, jobs.len());
    let threads = (cores / at_once).max(1);
    // One line per run, added when the run starts (a log shows only the runs under way).
    let multi = MultiProgress::with_draw_target(olx_core::progress::draw_target());
    let style = ProgressStyle::with_template(
        "{prefix:>14} {bar:30} {pos}/{len} steps {per_sec} | {msg} [{elapsed_precise}<{eta_precise}]",
    )
    .map(|s| s.progress_chars("=> "));
    let new_bar = |name: &str| run_bar(&multi, style.as_ref().ok(), name);
    let next = AtomicUsize::new(0);
    let done: Vec<Vec<(usize, Result<TrainJobReport, TrainJobError>)>> =
        std::thread::scope(|scope| {
            let handles: Vec<_> = (0..at_once)
                .map(|_| {
                    let (new_bar, next) = (&new_bar, &next);
                    scope.spawn(move || {
                        // Each run's matrix products stay on its own share of the cores.
                        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build();
                        let mut out = Vec::new();
                        loop {
                            let i = next.fetch_add(1, Ordering::Relaxed);
                            let Some((name, tc)) = jobs.get(i) else {
                                return out;
                            };
                            let bar = Some(new_bar(name));
                            let r = match &pool {
                                Ok(pool) => pool.install(|| train(tc, bar)),
                                Err(_) => train(tc, bar),
                            };
                            on_done(i, &r);
                            out.push((i, r));
                        }
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
                .collect()
        });
    let mut results: Vec<Option<Result<TrainJobReport, TrainJobError>>> =
        (0..jobs.len()).map(|_| None).collect();
    for (i, r) in done.into_iter().flatten() {
        results[i] = Some(r);
    }
    results
        .into_iter()
        .map(|r| r.expect("every job ran"))
        .collect()
}

/// The top-k checkpoints kept in the run checkpoint directory `root`, best validation DDIM MSE
/// first, as recorded in `root/latest`'s metadata (empty when none was ranked). Errors when
/// `latest`'s metadata cannot be read.
pub fn ranked_checkpoints(root: &Path) -> Result<Vec<PathBuf>, olx_policy::error::PolicyError> {
    let meta = olx_policy::checkpoint::read_meta::<NetConfig>(&root.join(LATEST))?;
    let mut top = meta.top_k;
    top.sort_by(|a, b| a.val_ddim_mse.total_cmp(&b.val_ddim_mse));
    Ok(top.into_iter().map(|e| root.join(e.dir_name)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_line_is_drawn_only_once_its_length_is_set() {
        use std::sync::{Arc, Mutex};
        let lines = Arc::new(Mutex::new(Vec::<String>::new()));
        let sink = lines.clone();
        let log = olx_core::progress::LogLines::new(std::time::Duration::ZERO, move |l| {
            sink.lock().unwrap().push(l.to_owned())
        });
        let multi = MultiProgress::with_draw_target(log.into_target());
        let style = ProgressStyle::with_template("{prefix} {pos}/{len} steps").unwrap();
        let bar = run_bar(&multi, Some(&style), "run-a");
        assert!(
            lines.lock().unwrap().is_empty(),
            "{:?}",
            lines.lock().unwrap()
        );
        bar.set_length(40);
        bar.set_position(12);
        let lines = lines.lock().unwrap();
        assert!(lines.iter().any(|l| l == "run-a 12/40 steps"), "{lines:?}");
        assert!(!lines.iter().any(|l| l.contains("0/0")), "{lines:?}");
    }

    #[test]
    fn a_device_this_build_cannot_open_fails_before_the_dataset_is_read() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = TrainJobConfig {
            dataset: dir.path().join("missing.zarr"),
            out: dir.path().join("run"),
            device: "tpu:0".to_string(),
            ..TrainJobConfig::default()
        };
        let e = train_policy(&cfg).unwrap_err();
        assert!(matches!(e, TrainJobError::Device(_)), "{e}");
        assert!(e.to_string().contains("`device`"), "{e}");
        assert!(!cfg.out.exists());
        #[cfg(not(feature = "cuda"))]
        {
            let cuda = TrainJobConfig {
                device: "cuda:0".to_string(),
                ..cfg
            };
            let e = train_policy(&cuda).unwrap_err();
            assert!(e.to_string().contains("--features cuda"), "{e}");
        }
    }

    #[test]
    fn every_job_is_reported_as_it_ends_one_at_a_time_or_several() {
        let dir = tempfile::tempdir().unwrap();
        // Jobs that fail at once (an unknown device): each still ends, and is reported once.
        let jobs: Vec<(String, TrainJobConfig)> = (0..3)
            .map(|i| {
                let cfg = TrainJobConfig {
                    dataset: dir.path().join("missing.zarr"),
                    out: dir.path().join(format!("run{i}")),
                    device: "tpu:0".to_string(),
                    ..TrainJobConfig::default()
                };
                (format!("job{i}"), cfg)
            })
            .collect();
        for at_once in [1, 2] {
            let seen = std::sync::Mutex::new(Vec::new());
            let results = train_policies_each(&jobs, Some(at_once), &|i, r| {
                assert!(r.is_err());
                seen.lock().unwrap().push(i);
            });
            assert_eq!(results.len(), 3);
            let mut seen = seen.into_inner().unwrap();
            seen.sort_unstable();
            assert_eq!(seen, vec![0, 1, 2], "at_once = {at_once}");
        }
    }
}
