//! The success-horizon sweep: policies × checkpoints × `T_exec` × episodes, every episode
//! recorded, results written atomically into one folder.

use super::rollout::{rollout_with, EpisodeOutcome};
use super::{ChunkPolicy, EvalError, RolloutConfig};
use crate::report::{
    format_subtask_table, format_table, subtask_table, success_horizon, write_atomic,
    write_episodes_csv, write_subtasks_csv, write_success_horizon_csv, EpisodeRecord, HorizonPoint,
    SubtaskPoint,
};
use olx_core::env::Env;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

/// One policy of a sweep and the checkpoints to evaluate (names the loader understands, e.g.
/// checkpoint directories).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PolicyEntry {
    /// Name in the tables and plots (e.g. `markovian`).
    pub name: String,
    /// Checkpoints, each evaluated at every `T_exec`.
    pub checkpoints: Vec<String>,
}

/// Settings of a sweep (TOML-friendly; every field has a default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SweepConfig {
    /// Execution horizons; default the paper's `[1, 2, 3, 4, 5, 6, 8, 10, 12, 15]`.
    pub t_exec: Vec<usize>,
    /// Episodes per (policy, checkpoint, `T_exec`); default 50 (the paper uses 500).
    pub episodes: usize,
    /// Environments stepped in parallel and batched per policy call; default 8.
    pub n_envs: usize,
    /// Episode `i` of every sweep point resets with seed `seed_base + i` (see [`sweep_seeds`]),
    /// so every policy, checkpoint and `T_exec` sees the same initial states. Default 100000.
    pub seed_base: u64,
    /// Seed of the policies' sampling noise, set at the start of every sweep point. Default 0.
    pub policy_seed: u64,
    /// Time limit in steps; `None` (default) uses the env's.
    pub max_steps: Option<usize>,
    /// One batched policy call per refill (default `true`) or one call per environment.
    pub batched: bool,
    /// Latency emulation in steps (default 0 = off); see [`RolloutConfig::latency_steps`].
    pub latency_steps: usize,
    /// Chunk-transition interpolation in ms (default off); see [`RolloutConfig::transition_ms`].
    pub transition_ms: Option<f64>,
    /// Cache each frame's encoder features for the later predictions of its history (default
    /// `true`, as on the robot); `false` re-encodes the whole `T_o`-frame history at every
    /// prediction (`olx_policy::policy::Policy::set_feature_cache`). The actions agree up to
    /// float rounding; only the encoder work differs.
    pub feature_cache: bool,
    /// Rayon threads for stepping; `None` (default) uses the global pool, or with
    /// `workers > 1` a share of the cores per worker. Results do not depend on it.
    pub threads: Option<usize>,
    /// Sweep points (policy, checkpoint, `T_exec`) evaluated at once, each worker on its own
    /// thread with its own `n_envs` environments and its own thread pool, so that the policy
    /// calls of one worker overlap the stepping of another. Small networks on few cores run
    /// faster this way than with every call split over all cores. `None` (default): one per
    /// core. Results do not depend on it: every point resets its environments from the
    /// same seeds and its policy from `policy_seed`. (A program running several workers should
    /// call [`crate::cli::init_threads`] first.)
    pub workers: Option<usize>,
    /// Where the policies run: `"cpu"` (default) or `"cuda:<N>"` (the `cuda` feature;
    /// `olx_policy::device::parse_device`).
    pub device: String,
    /// Title of the plot; default `"success horizon"`.
    pub title: String,
    /// Print the table to stdout at the end; default `true`.
    pub print_table: bool,
    /// The policies and checkpoints; default none.
    pub policies: Vec<PolicyEntry>,
}

impl Default for SweepConfig {
    fn default() -> Self {
        Self {
            t_exec: vec![1, 2, 3, 4, 5, 6, 8, 10, 12, 15],
            episodes: 50,
            n_envs: 8,
            seed_base: 100_000,
            policy_seed: 0,
            max_steps: None,
            batched: true,
            latency_steps: 0,
            transition_ms: None,
            feature_cache: true,
            threads: None,
            workers: None,
            device: "cpu".to_string(),
            title: "success horizon".to_string(),
            print_table: true,
            policies: Vec::new(),
        }
    }
}

/// The seed list of every sweep point: `seed_base, seed_base + 1, …` (`episodes` seeds).
pub fn sweep_seeds(seed_base: u64, episodes: usize) -> Vec<u64> {
    (0..episodes as u64)
        .map(|i| seed_base.wrapping_add(i))
        .collect()
}

/// What a sweep produced (also written as `summary.json`, without the records).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepSummary {
    /// The configuration run.
    pub config: SweepConfig,
    /// The success-horizon table (best checkpoint per policy and `T_exec`).
    pub points: Vec<HorizonPoint>,
    /// For tasks made of subtasks (Kitchen), the subtasks done per policy, `T_exec` and
    /// checkpoint (also `subtasks.csv`); empty for other tasks.
    #[serde(default)]
    pub subtasks: Vec<SubtaskPoint>,
    /// Episodes run.
    pub n_episodes: usize,
    /// Wall-clock time of the rollouts, seconds.
    pub elapsed_s: f64,
    /// Episodes per second.
    pub episodes_per_s: f64,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// Why `success_horizon.png/.svg` could not be drawn, if they could not (the tables and
    /// the summary are written regardless).
    pub plot_error: Option<String>,
    /// Every episode (not in `summary.json`; see `episodes.csv`).
    #[serde(skip)]
    pub records: Vec<EpisodeRecord>,
}

/// Runs the sweep of `config` and writes into `out_dir`: `episodes.csv`, `success_horizon.csv`,
/// `summary.json`, `success_horizon.png` and `success_horizon.svg` (each atomically, after all
/// episodes ran: an existing folder's files are replaced only by complete ones).
///
/// `make_env(i)` creates environment slot `i` (`config.n_envs` of them per worker, reused for
/// all of that worker's points); `load(policy, checkpoint)` loads one checkpoint of a policy
/// as a [`ChunkPolicy`] (e.g. a [`super::DiffusionAdapter`], or a `Box<dyn ChunkPolicy>`), on
/// the worker thread that evaluates it. The records come in the order policy, checkpoint,
/// `T_exec`, seed, whatever `config.workers` is. A progress bar with episodes/s is drawn on
/// stderr when it is a terminal.
///
/// Errors: [`EvalError::InvalidConfig`] (no policies or checkpoints, no horizons, zero episodes,
/// environments, workers or threads), [`EvalError::Setup`] when an env or policy cannot be made,
/// the rollout errors (e.g. [`EvalError::ChunkTooShort`] when a `T_exec` exceeds a policy's
/// chunk), and [`EvalError::Io`] when writing a table fails. A plot that cannot be drawn is
/// reported in [`SweepSummary::plot_error`] (and on stderr), not as an error.
pub fn sweep<E, EE, P, PE>(
    config: &SweepConfig,
    out_dir: &Path,
    make_env: impl Fn(usize) -> Result<E, EE> + Sync,
    load: impl Fn(&str, &str) -> Result<P, PE> + Sync,
) -> Result<SweepSummary, EvalError>
where
    E: Env,
    EE: std::error::Error + Send + Sync + 'static,
    P: ChunkPolicy,
    PE: std::error::Error + Send + Sync + 'static,
{
    validate(config)?;
    let seeds = sweep_seeds(config.seed_base, config.episodes);
    let points = sweep_points(config);
    let bar = crate::progress::bar(
        (points.len() * config.episodes) as u64,
        "{elapsed_precise} [{bar:30}] {pos}/{len} episodes ({per_sec}, eta {eta}) {msg}",
    );
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let workers = config.workers.unwrap_or(cores).min(points.len());
    let mut order: Vec<usize> = (0..points.len()).collect();
    if workers > 1 {
        // Short horizons call the policy most often: hand them out first so that the workers
        // finish together. (One worker keeps the record order: one load per checkpoint.)
        order.sort_by_key(|&i| points[i].t_exec);
    }
    let job = SweepJob {
        config,
        seeds: &seeds,
        points: &points,
        order,
        next: AtomicUsize::new(0),
        failed: AtomicBool::new(false),
        bar: &bar,
    };

    let started = Instant::now();
    let mut per_point: Vec<PointRecords> = if workers <= 1 {
        let pool = thread_pool(config.threads)?;
        job.work(&make_env, &load, pool.as_ref())?
    } else {
        let threads = config.threads.unwrap_or((cores / workers).max(1));
        let results: Vec<Result<Vec<PointRecords>, EvalError>> = std::thread::scope(|scope| {
            let handles: Vec<_> = (0..workers)
                .map(|_| {
                    let (job, make_env, load) = (&job, &make_env, &load);
                    scope.spawn(move || {
                        // The worker's policy calls run inside its own pool too, so their
                        // matrix products do not spread over the other workers' cores.
                        let pool = thread_pool(Some(threads))?.expect("threads is set");
                        pool.install(|| job.work(make_env, load, None))
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
                .collect()
        });
        let mut all = Vec::new();
        for r in results {
            all.extend(r?);
        }
        all
    };
    per_point.sort_by_key(|(i, _)| *i);
    let records: Vec<EpisodeRecord> = per_point.into_iter().flat_map(|(_, r)| r).collect();
    bar.finish_and_clear();
    let elapsed_s = started.elapsed().as_secs_f64();

    write_sweep_outputs(config, out_dir, records, elapsed_s)
}

/// Writes a sweep's files into `out_dir` from its episodes (in record order): `episodes.csv`,
/// `success_horizon.csv`, `summary.json` and, when they can be drawn, `success_horizon.png` and
/// `.svg`, each atomically; prints the table when `config.print_table`. [`sweep`] calls it after
/// its rollouts; a sweep run as separate pieces (e.g. a SLURM job array, [`crate::slurm`])
/// calls it on the pieces' records put together, and gets the same files.
///
/// Errors: [`EvalError::Io`] naming the file that could not be written. A plot that cannot be
/// drawn is reported in [`SweepSummary::plot_error`] (and on stderr), not as an error.
pub fn write_sweep_outputs(
    config: &SweepConfig,
    out_dir: &Path,
    records: Vec<EpisodeRecord>,
    elapsed_s: f64,
) -> Result<SweepSummary, EvalError> {
    let points = success_horizon(&records);
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| EvalError::Io { path, source }
    };
    std::fs::create_dir_all(out_dir).map_err(io(out_dir))?;
    let episodes_csv = out_dir.join("episodes.csv");
    write_episodes_csv(&episodes_csv, &records).map_err(io(&episodes_csv))?;
    let horizon_csv = out_dir.join("success_horizon.csv");
    write_success_horizon_csv(&horizon_csv, &points).map_err(io(&horizon_csv))?;
    let summary_json = out_dir.join("summary.json");
    let mut files = vec![episodes_csv, horizon_csv, summary_json.clone()];
    let subtasks = subtask_table(&records);
    if !subtasks.is_empty() {
        let subtasks_csv = out_dir.join("subtasks.csv");
        write_subtasks_csv(&subtasks_csv, &subtasks).map_err(io(&subtasks_csv))?;
        files.push(subtasks_csv);
    }
    // The plot is derived from the tables: a drawing failure is reported, not fatal.
    let stem = out_dir.join("success_horizon");
    let plot_error = match crate::plot::plot_success_horizon(&points, &config.title, &stem) {
        Ok((png, svg)) => {
            files.extend([png, svg]);
            None
        }
        Err(e) => {
            eprintln!("warning: success-horizon plot not written: {e}");
            Some(e.to_string())
        }
    };
    let mut summary = SweepSummary {
        config: config.clone(),
        points,
        subtasks,
        n_episodes: records.len(),
        elapsed_s,
        episodes_per_s: records.len() as f64 / elapsed_s.max(1e-9),
        files,
        plot_error,
        records: Vec::new(),
    };
    let json = serde_json::to_vec_pretty(&summary).map_err(|e| EvalError::Io {
        path: summary_json.clone(),
        source: e.into(),
    })?;
    write_atomic(&summary_json, &json).map_err(io(&summary_json))?;
    if config.print_table {
        println!("{}", format_table(&summary.points));
        if !summary.subtasks.is_empty() {
            println!("{}", format_subtask_table(&summary.subtasks));
        }
    }
    summary.records = records;
    Ok(summary)
}

/// One sweep point: a policy's checkpoint at one execution horizon.
#[derive(Debug, Clone, Copy)]
struct Point {
    policy: usize,
    checkpoint: usize,
    t_exec: usize,
}

/// The sweep's points in record order (policy, checkpoint, `T_exec`).
fn sweep_points(config: &SweepConfig) -> Vec<Point> {
    let mut points = Vec::new();
    for (policy, entry) in config.policies.iter().enumerate() {
        for checkpoint in 0..entry.checkpoints.len() {
            for &t_exec in &config.t_exec {
                points.push(Point {
                    policy,
                    checkpoint,
                    t_exec,
                });
            }
        }
    }
    points
}

fn thread_pool(threads: Option<usize>) -> Result<Option<rayon::ThreadPool>, EvalError> {
    threads
        .map(|n| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .map_err(|e| EvalError::ThreadPool(e.to_string()))
        })
        .transpose()
}

/// One sweep point's index (into the point list) and its episodes' records.
type PointRecords = (usize, Vec<EpisodeRecord>);

/// What the workers of a sweep share: the points, a cursor into them and the progress bar.
struct SweepJob<'a> {
    config: &'a SweepConfig,
    seeds: &'a [u64],
    points: &'a [Point],
    /// The order in which points are handed out.
    order: Vec<usize>,
    /// The next entry of `order` to take.
    next: AtomicUsize,
    /// Set by the first worker that fails, so that the others stop.
    failed: AtomicBool,
    bar: &'a indicatif::ProgressBar,
}

impl SweepJob<'_> {
    /// Takes points until none is left, returning each point's index and records. The
    /// environments are made on the first point; a checkpoint is loaded when it changes.
    fn work<E, EE, P, PE>(
        &self,
        make_env: &(impl Fn(usize) -> Result<E, EE> + Sync),
        load: &(impl Fn(&str, &str) -> Result<P, PE> + Sync),
        pool: Option<&rayon::ThreadPool>,
    ) -> Result<Vec<PointRecords>, EvalError>
    where
        E: Env,
        EE: std::error::Error + Send + Sync + 'static,
        P: ChunkPolicy,
        PE: std::error::Error + Send + Sync + 'static,
    {
        let r = self.work_inner(make_env, load, pool);
        if r.is_err() {
            self.failed.store(true, Ordering::Relaxed);
        }
        r
    }

    fn work_inner<E, EE, P, PE>(
        &self,
        make_env: &(impl Fn(usize) -> Result<E, EE> + Sync),
        load: &(impl Fn(&str, &str) -> Result<P, PE> + Sync),
        pool: Option<&rayon::ThreadPool>,
    ) -> Result<Vec<PointRecords>, EvalError>
    where
        E: Env,
        EE: std::error::Error + Send + Sync + 'static,
        P: ChunkPolicy,
        PE: std::error::Error + Send + Sync + 'static,
    {
        let config = self.config;
        let mut envs: Vec<E> = Vec::new();
        let mut loaded: Option<((usize, usize), P)> = None;
        let mut out = Vec::new();
        loop {
            if self.failed.load(Ordering::Relaxed) {
                return Ok(out);
            }
            let k = self.next.fetch_add(1, Ordering::Relaxed);
            let Some(&index) = self.order.get(k) else {
                return Ok(out);
            };
            let point = self.points[index];
            if envs.is_empty() {
                for i in 0..config.n_envs {
                    envs.push(make_env(i).map_err(|e| EvalError::Setup {
                        what: format!("environment {i}"),
                        source: Box::new(e),
                    })?);
                }
            }
            let entry = &config.policies[point.policy];
            let ckpt = &entry.checkpoints[point.checkpoint];
            let key = (point.policy, point.checkpoint);
            if loaded.as_ref().map(|(k, _)| *k) != Some(key) {
                drop(loaded.take()); // free the previous checkpoint before loading the next
                let policy = load(&entry.name, ckpt).map_err(|e| EvalError::Setup {
                    what: format!("policy {}, checkpoint {ckpt}", entry.name),
                    source: Box::new(e),
                })?;
                loaded = Some((key, policy));
            }
            let policy = &mut loaded.as_mut().expect("loaded above").1;
            let t_o = policy.n_obs_steps();
            let t_exec = point.t_exec;
            self.bar
                .set_message(format!("{} {ckpt} T_exec={t_exec}", entry.name));
            let rc = RolloutConfig {
                t_exec,
                max_steps: config.max_steps,
                batched: config.batched,
                latency_steps: config.latency_steps,
                transition_ms: config.transition_ms,
                policy_seed: config.policy_seed,
            };
            let mut tick = |_: &EpisodeOutcome| self.bar.inc(1);
            let rollout = rollout_with(&mut envs, policy, self.seeds, &rc, pool, &mut tick)?;
            let records = rollout
                .episodes
                .iter()
                .map(|o| o.record(&entry.name, t_o, t_exec, ckpt))
                .collect();
            out.push((index, records));
        }
    }
}

pub(crate) fn validate(config: &SweepConfig) -> Result<(), EvalError> {
    if config.policies.is_empty() {
        return Err(EvalError::config(
            "policies",
            "[]",
            "list at least one policy",
        ));
    }
    if let Some(p) = config.policies.iter().find(|p| p.checkpoints.is_empty()) {
        return Err(EvalError::config(
            "checkpoints",
            &p.name,
            "policy has no checkpoints",
        ));
    }
    if config.t_exec.is_empty() {
        return Err(EvalError::config(
            "t_exec",
            "[]",
            "list at least one execution horizon",
        ));
    }
    if config.episodes == 0 {
        return Err(EvalError::config("episodes", 0, "must be at least 1"));
    }
    if config.n_envs == 0 {
        return Err(EvalError::config("n_envs", 0, "must be at least 1"));
    }
    if config.workers == Some(0) {
        return Err(EvalError::config(
            "workers",
            0,
            "must be at least 1 (or unset)",
        ));
    }
    if config.threads == Some(0) {
        return Err(EvalError::config(
            "threads",
            0,
            "must be at least 1 (or unset)",
        ));
    }
    Ok(())
}
