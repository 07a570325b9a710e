//! HG-DAgger by rule: the paper's Intervention 2 without a human annotator.
//!
//! The base policies are the arms of an experiment ([`DaggerConfig::base`], run first or
//! reused). Then, for each arm and each `T_exec` of [`DaggerConfig::t_exec`] independently (a
//! *branch*: its own aggregated data, checkpoints, failures and corrections), every round:
//! 1. **Failures.** The best checkpoint of the preceding round (round 1: the base arm's best at
//!    this `T_exec`) is rolled out at this `T_exec` on fresh seeds until
//!    [`DaggerConfig::failures`] episodes have failed (or [`DaggerConfig::max_rollouts`] ran).
//! 2. **Gating step, by rule** ([`gating_step`]). Each failure is replayed from its seed and
//!    actions; at every step the task's *Markovian* scripted expert (deterministic, a function
//!    of the state) is asked what it would do. The gating step is the first step of the first
//!    run of [`GateRule::persist`] consecutive steps where the executed action differs from the
//!    expert's by more than [`GateRule::threshold`] of the action range (largest
//!    dimension). The paper's annotator marked "the first timestep at which the policy
//!    deviated from a nominal trajectory in a manner that ultimately caused failure"; this is
//!    that judgement with the Markovian expert as the nominal trajectory. A failure without
//!    such a run (the policy did what the expert would, and still failed) is corrected from
//!    its first step.
//! 3. **Corrections** ([`correct`]). The branch's expert (Markovian or non-Markovian) is
//!    restarted from the saved simulator state at the gating step, with a fresh time limit,
//!    and run until the episode ends; try `k` (of [`DaggerConfig::tries`]) starts
//!    `k · back_off` steps earlier and draws the expert's latent variables from its own seed.
//!    A restarted non-Markovian expert starts its state machine afresh: its phase follows from
//!    the state, its latent plan is new (the paper's annotator chose the FSM state by hand).
//!    The first [`DaggerConfig::corrections`] successful corrections (in failure order) are
//!    kept; a failure whose tries all fail is dropped.
//! 4. **Fine-tuning.** The branch's data (the arm's demos plus every correction so far, each
//!    correction an episode from its start step on) trains the rolled-out checkpoint further
//!    for [`DaggerConfig::finetune_steps`] steps ([`TrainJobConfig::init_from`]).
//! 5. **Evaluation.** The new checkpoints are swept at this `T_exec` with the base's sweep
//!    settings; the best becomes the next round's.
//!
//! Output under [`DaggerConfig::out`]: `branches/<arm>/texec<T>/round<r>/` (`data.zarr`,
//! `run/`, `eval/`, and `round.json`, written last: a rerun skips finished rounds and redoes an
//! unfinished one), then `episodes.csv`, `success_horizon.csv` (policies named
//! `<arm>, round <r>`, round 0 the base), `success_horizon[_<task>].png/.svg` and `RESULTS.md`
//! (per arm and round: the curve, its peak and shape, and the correction counts).

use crate::catalog::{ExpertName, TaskName};
use crate::demos::{expert_label, to_dataset_episode};
use crate::eval::{rollout, ActionLogEnv, PolicyEntry, RolloutConfig, SweepConfig};
use crate::evaluate::{load_policy, run_sweep, SweepJobConfig};
use crate::experiment::{
    classify, run_experiment, Arm, ExperimentConfig, ExperimentError, ExperimentReport,
};
use crate::report::{
    read_episodes_csv, success_horizon, write_atomic, write_episodes_csv,
    write_success_horizon_csv, EpisodeRecord, HorizonPoint,
};
use crate::training::{train_policies, TrainJobConfig, TrainJobReport};
use olx_core::dataset::{EpisodeMeta, EpisodeStore};
use olx_core::env::{ArraySpec, Env, EnvError, EnvState, Observation};
use olx_experts::expert::{derive_seed, Expert};
use olx_experts::rollout::{Episode as ExpertEpisode, EpisodeOutcome as ExpertOutcome};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The rule that finds a failure's gating step ([`gating_step`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GateRule {
    /// Deviation that counts, as a fraction of the action range of the dimension that
    /// differs most (default 0.05: 2.5 cm of Push-T's 50 cm workspace).
    pub threshold: f64,
    /// Consecutive deviating steps that make a gate (default 3): one-step disagreements do not.
    pub persist: usize,
    /// Steps each further correction try starts earlier (default 10).
    pub back_off: usize,
}

impl Default for GateRule {
    fn default() -> Self {
        Self {
            threshold: 0.05,
            persist: 3,
            back_off: 10,
        }
    }
}

/// An HG-DAgger experiment (TOML; every field but `base` has a default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DaggerConfig {
    /// Name (the heading of `RESULTS.md`; default `"hg_dagger"`).
    pub name: String,
    /// Output folder (default `"results/hg_dagger"`).
    pub out: PathBuf,
    /// The experiment config file of the base policies (e.g.
    /// `configs/experiments/expert_markovianity/laptop.toml`): it is run, or its finished
    /// stages reused, first. Its sweep must include every `t_exec` here.
    pub base: PathBuf,
    /// Execution horizons, each its own branch (default the paper's `[1, 3, 6, 10, 15]`).
    pub t_exec: Vec<usize>,
    /// Rounds per branch (default 3).
    pub rounds: usize,
    /// Failed rollouts collected per round (default 50).
    pub failures: usize,
    /// Rollouts per round at most, if the policy rarely fails (default 1000).
    pub max_rollouts: usize,
    /// Corrections added per round (default 40).
    pub corrections: usize,
    /// Correction tries per failure (default 10).
    pub tries: usize,
    /// The gating rule.
    pub gate: GateRule,
    /// Fine-tuning steps per round (default 2000; the paper: 50 000).
    pub finetune_steps: u64,
    /// First seed of the rollouts (default 1 000 000; round `r` uses `rollout_seed_base +
    /// r · 10⁷ + i`, apart from the evaluation seeds).
    pub rollout_seed_base: u64,
}

impl Default for DaggerConfig {
    fn default() -> Self {
        Self {
            name: "hg_dagger".into(),
            out: PathBuf::from("results/hg_dagger"),
            base: PathBuf::new(),
            t_exec: vec![1, 3, 6, 10, 15],
            rounds: 3,
            failures: 50,
            max_rollouts: 1000,
            corrections: 40,
            tries: 10,
            gate: GateRule::default(),
            finetune_steps: 2000,
            rollout_seed_base: 1_000_000,
        }
    }
}

/// Why an HG-DAgger run stopped.
#[derive(Debug, thiserror::Error)]
pub enum DaggerError {
    /// A config field is out of range.
    #[error("hg_dagger config: `{field}`: {reason}")]
    InvalidConfig {
        /// The field.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// The base experiment's config could not be read.
    #[error("hg_dagger base config {path}: {message}")]
    Base {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The base experiment failed.
    #[error("hg_dagger base experiment: {0}")]
    Experiment(#[from] ExperimentError),
    /// A stage of a branch failed.
    #[error("hg_dagger branch {branch}, round {round}: {message}")]
    Branch {
        /// `<arm>/texec<T>`.
        branch: String,
        /// The round.
        round: usize,
        /// What went wrong.
        message: String,
    },
    /// A file operation failed.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> DaggerError + '_ {
    move |source| DaggerError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), DaggerError> {
    let json = serde_json::to_vec_pretty(value).map_err(|e| DaggerError::Io {
        path: path.to_path_buf(),
        source: e.into(),
    })?;
    write_atomic(path, &json).map_err(io_err(path))
}

impl DaggerConfig {
    /// Checks the fields (not the base file). Errors with [`DaggerError::InvalidConfig`].
    pub fn validate(&self) -> Result<(), DaggerError> {
        let bad = |field: &'static str, reason: &str| {
            Err(DaggerError::InvalidConfig {
                field,
                reason: reason.into(),
            })
        };
        if self.base.as_os_str().is_empty() {
            return bad("base", "name the experiment config of the base policies");
        }
        if self.t_exec.is_empty() || self.t_exec.contains(&0) {
            return bad("t_exec", "list at least one T_exec, each at least 1");
        }
        for (field, v) in [
            ("rounds", self.rounds),
            ("failures", self.failures),
            ("corrections", self.corrections),
            ("tries", self.tries),
            ("gate.persist", self.gate.persist),
        ] {
            if v == 0 {
                return bad(field, "must be at least 1");
            }
        }
        if self.max_rollouts < self.failures {
            return bad("max_rollouts", "must be at least `failures`");
        }
        if !(self.gate.threshold.is_finite() && self.gate.threshold > 0.0) {
            return bad("gate.threshold", "must be a finite fraction > 0");
        }
        if self.finetune_steps == 0 {
            return bad("finetune_steps", "must be at least 1");
        }
        Ok(())
    }

    /// The base experiment's config, read from [`DaggerConfig::base`]. Errors with
    /// [`DaggerError::Base`] when it cannot be read or parsed, or lacks one of `t_exec`.
    pub fn base_config(&self) -> Result<ExperimentConfig, DaggerError> {
        let err = |message: String| DaggerError::Base {
            path: self.base.clone(),
            message,
        };
        let text = std::fs::read_to_string(&self.base).map_err(|e| err(e.to_string()))?;
        let cfg: ExperimentConfig = toml::from_str(&text).map_err(|e| err(e.to_string()))?;
        if let Some(t) = self.t_exec.iter().find(|t| !cfg.sweep.t_exec.contains(t)) {
            return Err(err(format!(
                "its sweep.t_exec {:?} lacks T_exec {t}, which the base round needs",
                cfg.sweep.t_exec
            )));
        }
        Ok(cfg)
    }
}

/// A failed episode replayed: the state and observation before every step.
#[derive(Debug, Clone)]
pub struct Replay {
    /// `states[t]`: the episode's state before action `t`.
    pub states: Vec<EnvState>,
    /// `observations[t]`: the observation before action `t` (one more than the actions: the
    /// last is the final observation).
    pub observations: Vec<Observation>,
}

/// Replays the episode of `seed` by stepping `actions` from `env.reset(seed)`, saving the
/// state before every step. Errors with the env's [`EnvError`] (e.g. an action of the wrong
/// length, or a step after the episode ended: the actions are not this env's episode).
pub fn replay(env: &mut dyn Env, seed: u64, actions: &[Vec<f64>]) -> Result<Replay, EnvError> {
    let mut observations = vec![env.reset(seed)?];
    let mut states = Vec::with_capacity(actions.len());
    for a in actions {
        states.push(env.snapshot()?);
        observations.push(env.step(a)?.obs);
    }
    Ok(Replay {
        states,
        observations,
    })
}

/// The largest per-dimension difference of `a` and `b` as a fraction of `spec`'s range (the
/// raw difference in a dimension without a finite, positive range).
pub fn action_deviation(a: &[f64], b: &[f64], spec: &ArraySpec) -> f64 {
    a.iter()
        .zip(b)
        .enumerate()
        .map(|(i, (x, y))| {
            let range = spec.high[i] - spec.low[i];
            let d = (x - y).abs();
            if range.is_finite() && range > 0.0 {
                d / range
            } else {
                d
            }
        })
        .fold(0.0, f64::max)
}

/// The gating step of a failed episode (see the module docs): the first step of the first
/// run of `rule.persist` consecutive steps where `actions[t]` deviates from `judge`'s action
/// at `replay.observations[..=t]` by more than `rule.threshold` ([`action_deviation`]).
/// `judge` is reset from `seed` first and sees every step in order. `None` when no step does.
pub fn gating_step(
    judge: &mut dyn Expert,
    seed: u64,
    replay: &Replay,
    actions: &[Vec<f64>],
    spec: &ArraySpec,
    rule: &GateRule,
) -> Option<usize> {
    judge.reset(seed);
    let mut run = 0;
    for (t, a) in actions.iter().enumerate() {
        let want = judge.act(&replay.observations[..=t]);
        if action_deviation(a, &want, spec) > rule.threshold {
            run += 1;
            if run >= rule.persist {
                return Some(t + 1 - run);
            }
        } else {
            run = 0;
        }
    }
    None
}

/// Restarts `expert` (reset from `seed`) from the saved state `from` with a fresh time limit
/// (the step count set to 0) and runs it until the episode ends. `Some(episode)` when it
/// succeeds: the observations from `from` on and the expert's actions. Errors with the env's
/// [`EnvError`] ([`EnvError::ForeignState`] for another env's state).
pub fn correct(
    env: &mut dyn Env,
    expert: &mut dyn Expert,
    from: &EnvState,
    seed: u64,
) -> Result<Option<ExpertEpisode>, EnvError> {
    let mut state = from.clone();
    state.step = 0;
    state.done = false;
    expert.reset(seed);
    let mut observations = vec![env.restore(&state)?];
    let mut actions = Vec::new();
    loop {
        let a = expert.act(&observations);
        let step = env.step(&a)?;
        actions.push(a);
        observations.push(step.obs);
        if step.done {
            return Ok(step.success.then_some(ExpertEpisode {
                outcome: ExpertOutcome {
                    seed,
                    success: true,
                    steps: actions.len(),
                    failure: None,
                },
                observations,
                actions,
            }));
        }
    }
}

/// One kept correction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Correction {
    /// The failed rollout's seed.
    pub seed: u64,
    /// Its length in steps.
    pub failed_steps: usize,
    /// Its gating step (`None`: no deviation; corrected from step 0).
    pub gate: Option<usize>,
    /// The step the successful try started from.
    pub start: usize,
    /// The successful try (0-based).
    pub attempt: usize,
    /// The correction's length in steps.
    pub steps: usize,
}

/// What one round of one branch did (also `round.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoundReport {
    /// The arm's id.
    pub arm: String,
    /// The branch's `T_exec`.
    pub t_exec: usize,
    /// The round (1-based).
    pub round: usize,
    /// The checkpoint rolled out.
    pub rolled_out: String,
    /// Rollouts run.
    pub rollouts: usize,
    /// Failures found among them (at most `failures` are used).
    pub failures: usize,
    /// Failures examined (until enough corrections were kept).
    pub examined: usize,
    /// Examined failures whose gate the rule found.
    pub gated: usize,
    /// Examined failures none of whose tries succeeded.
    pub uncorrected: usize,
    /// The kept corrections.
    pub corrections: Vec<Correction>,
    /// Episodes of the branch's data after this round.
    pub data_episodes: usize,
    /// The fine-tuning run.
    pub train: TrainJobReport,
    /// The evaluation at `T_exec` (best checkpoint).
    pub point: HorizonPoint,
}

/// One arm's results across rounds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DaggerArmResult {
    /// The arm's id.
    pub id: String,
    /// Its label in the base experiment.
    pub label: String,
    /// Per round (0 = base), the points at the branches' `T_exec`, shortest first.
    pub rounds: Vec<Vec<HorizonPoint>>,
}

/// What [`run_dagger`] did and found (also `dagger.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DaggerReport {
    /// The config run.
    pub config: DaggerConfig,
    /// The base experiment's report.
    pub base: ExperimentReport,
    /// Every finished round of every branch.
    pub rounds: Vec<RoundReport>,
    /// The branch rounds run in this run (`<arm>/texec<T>/round<r>`).
    pub ran: Vec<String>,
    /// Per arm, the curves of every round.
    pub arms: Vec<DaggerArmResult>,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// Wall-clock seconds of this run.
    pub total_s: f64,
}

struct Branch<'a> {
    arm: Arm,
    label: String,
    t_exec: usize,
    dir: PathBuf,
    /// The checkpoint the next round rolls out, and the data it adds to.
    checkpoint: String,
    data: PathBuf,
    base: &'a ExperimentConfig,
}

impl Branch<'_> {
    fn id(&self) -> String {
        format!("{}/texec{}", self.arm.id(), self.t_exec)
    }

    fn round_dir(&self, round: usize) -> PathBuf {
        self.dir.join(format!("round{round}"))
    }

    fn err(&self, round: usize) -> impl Fn(String) -> DaggerError + '_ {
        move |message| DaggerError::Branch {
            branch: self.id(),
            round,
            message,
        }
    }
}

/// Runs the HG-DAgger experiment of `cfg` (see the module docs), printing one line per stage
/// to stderr. Errors: [`DaggerError::InvalidConfig`] / [`DaggerError::Base`] before anything
/// is written, the base experiment's errors, and [`DaggerError::Branch`] naming the branch
/// and round of a failed stage; finished rounds stay on disk.
pub fn run_dagger(cfg: &DaggerConfig) -> Result<DaggerReport, DaggerError> {
    cfg.validate()?;
    let base_cfg = cfg.base_config()?;
    base_cfg.validate()?;
    let started = Instant::now();
    let base = run_experiment(&base_cfg)?;
    std::fs::create_dir_all(&cfg.out).map_err(io_err(&cfg.out))?;

    let mut branches = Vec::new();
    for r in &base.arms {
        for &t_exec in &cfg.t_exec {
            let p = r
                .points
                .iter()
                .find(|p| p.t_exec == t_exec)
                .ok_or_else(|| DaggerError::Base {
                    path: cfg.base.clone(),
                    message: format!("arm {} has no point at T_exec {t_exec}", r.id),
                })?;
            branches.push(Branch {
                arm: r.arm,
                label: r.label.clone(),
                t_exec,
                dir: cfg
                    .out
                    .join("branches")
                    .join(r.id.clone())
                    .join(format!("texec{t_exec}")),
                checkpoint: p.checkpoint.clone(),
                data: base_cfg
                    .out
                    .join("demos")
                    .join(format!("{}.zarr", r.arm.store_name())),
                base: &base_cfg,
            });
        }
    }

    let mut rounds = Vec::new();
    let mut ran = Vec::new();
    for round in 1..=cfg.rounds {
        // Finished rounds are read back; the others collect corrections, then train together.
        let mut todo = Vec::new();
        for (i, b) in branches.iter_mut().enumerate() {
            let dir = b.round_dir(round);
            if let Some(r) = read_round(&dir) {
                b.checkpoint = r.point.checkpoint.clone();
                b.data = dir.join("data.zarr");
                rounds.push(r);
                continue;
            }
            if dir.exists() {
                std::fs::remove_dir_all(&dir).map_err(io_err(&dir))?;
            }
            std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
            let t = Instant::now();
            let collected = collect_corrections(cfg, b, round)?;
            eprintln!(
                "[{}] {} round {round}: {} rollouts, {} failures, {} corrections in {:.1} s",
                cfg.name,
                b.id(),
                collected.rollouts,
                collected.failures,
                collected.corrections.len(),
                t.elapsed().as_secs_f64()
            );
            todo.push((i, collected));
        }
        if todo.is_empty() {
            continue;
        }
        let jobs: Vec<(String, TrainJobConfig)> = todo
            .iter()
            .map(|(i, _)| {
                let b = &branches[*i];
                let dir = b.round_dir(round);
                let mut train = base_cfg.train.train.clone();
                train.seed = train
                    .seed
                    .wrapping_add(b.arm.seed)
                    .wrapping_add(round as u64);
                let mut tc = TrainJobConfig {
                    task: b.arm.task,
                    dataset: dir.join("data.zarr"),
                    out: dir.join("run"),
                    t_o: b.arm.t_o,
                    max_train_episodes: None,
                    steps: Some(cfg.finetune_steps),
                    init_from: Some(PathBuf::from(&b.checkpoint)),
                    train,
                    ..base_cfg.train.clone()
                };
                tc.obs_keys = Some(tc.obs_keys_for(b.arm.expert));
                (format!("{} r{round}", b.id()), tc)
            })
            .collect();
        let t = Instant::now();
        let trained = train_policies(&jobs, base_cfg.train_jobs);
        eprintln!(
            "[{}] round {round}: fine-tuned {} branches in {:.1} s",
            cfg.name,
            jobs.len(),
            t.elapsed().as_secs_f64()
        );
        for ((i, collected), result) in todo.into_iter().zip(trained) {
            let b = &mut branches[i];
            let train = result.map_err(|e| b.err(round)(format!("fine-tuning: {e}")))?;
            let dir = b.round_dir(round);
            let point = evaluate(b, round, &train, &dir.join("eval"))?;
            eprintln!(
                "[{}] {} round {round}: {}/{} at T_exec {}",
                cfg.name,
                b.id(),
                point.rate.successes,
                point.rate.n,
                b.t_exec
            );
            let report = RoundReport {
                arm: b.arm.id(),
                t_exec: b.t_exec,
                round,
                rolled_out: b.checkpoint.clone(),
                rollouts: collected.rollouts,
                failures: collected.failures,
                examined: collected.examined,
                gated: collected.gated,
                uncorrected: collected.uncorrected,
                corrections: collected.corrections,
                data_episodes: collected.data_episodes,
                train,
                point,
            };
            write_json(&dir.join("round.json"), &report)?;
            b.checkpoint = report.point.checkpoint.clone();
            b.data = dir.join("data.zarr");
            ran.push(format!("{}/round{round}", b.id()));
            rounds.push(report);
        }
    }

    let (arms, files) = write_tables(cfg, &base_cfg, &base, &rounds)?;
    let report = DaggerReport {
        config: cfg.clone(),
        base,
        rounds,
        ran,
        arms,
        files,
        total_s: started.elapsed().as_secs_f64(),
    };
    write_json(&cfg.out.join("dagger.json"), &report)?;
    Ok(report)
}

fn read_round(dir: &Path) -> Option<RoundReport> {
    let text = std::fs::read(dir.join("round.json")).ok()?;
    serde_json::from_slice(&text).ok()
}

/// One failure after its gate and correction tries.
struct Examined {
    gate: Option<usize>,
    fix: Option<(Correction, ExpertEpisode)>,
}

struct Collected {
    rollouts: usize,
    failures: usize,
    examined: usize,
    gated: usize,
    uncorrected: usize,
    corrections: Vec<Correction>,
    data_episodes: usize,
}

/// Steps 1–3 of a round and the branch's new data store (`round<r>/data.zarr`).
fn collect_corrections(
    cfg: &DaggerConfig,
    b: &Branch,
    round: usize,
) -> Result<Collected, DaggerError> {
    let err = b.err(round);
    let task = b.arm.task;
    let max_steps = b.base.sweep.max_steps;
    let make_env = || task.make_env_with(None, max_steps);

    // 1. Roll out until enough failures.
    let mut policy = load_policy(task, Path::new(&b.checkpoint))
        .map_err(|e| err(format!("loading {}: {e}", b.checkpoint)))?;
    let n_envs = b.base.sweep.n_envs.max(1);
    let mut envs = (0..n_envs)
        .map(|_| make_env().map(ActionLogEnv::new))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| err(e.to_string()))?;
    let rollout_cfg = RolloutConfig {
        t_exec: b.t_exec,
        max_steps,
        policy_seed: derive_seed(b.base.sweep.policy_seed, &[round as u64]),
        ..RolloutConfig::default()
    };
    let first = cfg
        .rollout_seed_base
        .wrapping_add(round as u64 * 10_000_000);
    let mut failed: Vec<(u64, Vec<Vec<f64>>)> = Vec::new();
    let mut rollouts = 0;
    while failed.len() < cfg.failures && rollouts < cfg.max_rollouts {
        let n = (2 * n_envs).min(cfg.max_rollouts - rollouts);
        let seeds: Vec<u64> = (rollouts..rollouts + n)
            .map(|i| first.wrapping_add(i as u64))
            .collect();
        let out = rollout(&mut envs, &mut policy, &seeds, &rollout_cfg)
            .map_err(|e| err(format!("rollouts: {e}")))?;
        let mut logs: BTreeMap<u64, Vec<Vec<f64>>> = BTreeMap::new();
        for env in &mut envs {
            logs.extend(env.take_episodes());
        }
        for ep in out.episodes.iter().filter(|e| !e.success) {
            if let Some(actions) = logs.remove(&ep.seed) {
                failed.push((ep.seed, actions));
            }
        }
        rollouts += n;
    }
    let failures = failed.len();
    failed.truncate(cfg.failures);

    // 2–3. Gate and correct each failure (in parallel, each on its own env and experts).
    let injections = b
        .base
        .arm_injections(&b.arm)
        .map_err(|e| err(e.to_string()))?;
    let spec = envs[0].spec().action.clone();
    let expert_env = || task.make_env_with(None, task.demo_max_steps(b.arm.expert));
    let outcomes: Vec<Result<Examined, String>> = failed
        .par_iter()
        .map(|(seed, actions)| {
            let mut env = make_env().map_err(|e| e.to_string())?;
            let replayed = replay(&mut env, *seed, actions).map_err(|e| format!("replay: {e}"))?;
            let mut judge = ExpertName::Markovian.make(task);
            let gate = gating_step(&mut judge, *seed, &replayed, actions, &spec, &cfg.gate);
            let mut fixer = b
                .arm
                .expert
                .make_with(task, &injections)
                .map_err(|e| e.to_string())?;
            let mut cenv = expert_env().map_err(|e| e.to_string())?;
            let g = gate.unwrap_or(0);
            for attempt in 0..cfg.tries {
                let start = g.saturating_sub(attempt * cfg.gate.back_off);
                let s = derive_seed(*seed, &[round as u64, attempt as u64]);
                let state = &replayed.states[start.min(replayed.states.len() - 1)];
                if let Some(ep) = correct(&mut cenv, &mut fixer, state, s)
                    .map_err(|e| format!("correction: {e}"))?
                {
                    let c = Correction {
                        seed: *seed,
                        failed_steps: actions.len(),
                        gate,
                        start,
                        attempt,
                        steps: ep.actions.len(),
                    };
                    return Ok(Examined {
                        gate,
                        fix: Some((c, ep)),
                    });
                }
                if start == 0 && attempt > 0 {
                    break;
                }
            }
            Ok(Examined { gate, fix: None })
        })
        .collect();
    let mut examined = 0;
    let mut gated = 0;
    let mut uncorrected = 0;
    let mut kept: Vec<(Correction, ExpertEpisode)> = Vec::new();
    for o in outcomes {
        if kept.len() == cfg.corrections {
            break;
        }
        let Examined { gate, fix } = o.map_err(&err)?;
        examined += 1;
        gated += usize::from(gate.is_some());
        match fix {
            Some(c) => kept.push(c),
            None => uncorrected += 1,
        }
    }

    // The branch's data: its previous data (the base arm's demos only) plus the corrections.
    let dir = b.round_dir(round);
    let partial = dir.join("data.zarr.partial");
    let src = EpisodeStore::open(&b.data).map_err(|e| err(format!("{}: {e}", b.data.display())))?;
    let take = if round == 1 {
        b.arm.demos.min(src.n_episodes())
    } else {
        src.n_episodes()
    };
    let schema = src.schema().clone();
    let mut dst = EpisodeStore::create(&partial, schema.clone())
        .map_err(|e| err(format!("{}: {e}", partial.display())))?;
    dst.set_durable(false);
    for i in 0..take {
        let ep = src.episode(i).map_err(|e| err(e.to_string()))?;
        dst.append_episode(&ep).map_err(|e| err(e.to_string()))?;
    }
    let label = expert_label(task, b.arm.expert);
    for (c, ep) in &kept {
        let meta = EpisodeMeta {
            seed: c.seed,
            expert: label.clone(),
            expert_config: serde_json::Value::Null,
            success: true,
            extra: serde_json::json!({
                "task": task,
                "steps": c.steps,
                "hg_dagger": {"round": round, "t_exec": b.t_exec, "gate": c.gate,
                              "start": c.start, "attempt": c.attempt},
            }),
        };
        let e = to_dataset_episode(task, &schema, ep, meta).map_err(|e| err(e.to_string()))?;
        dst.append_episode(&e).map_err(|e| err(e.to_string()))?;
    }
    let data_episodes = dst.n_episodes();
    drop(dst);
    let data = dir.join("data.zarr");
    std::fs::rename(&partial, &data).map_err(io_err(&data))?;
    Ok(Collected {
        rollouts,
        failures,
        examined,
        gated,
        uncorrected,
        corrections: kept.into_iter().map(|(c, _)| c).collect(),
        data_episodes,
    })
}

/// Step 5: sweeps the round's checkpoints at the branch's `T_exec`; the best point.
fn evaluate(
    b: &Branch,
    round: usize,
    train: &TrainJobReport,
    out: &Path,
) -> Result<HorizonPoint, DaggerError> {
    let err = b.err(round);
    let sweep = SweepConfig {
        t_exec: vec![b.t_exec],
        title: format!("{}, round {round}", b.id()),
        print_table: false,
        policies: vec![PolicyEntry {
            name: round_name(&b.label, round),
            checkpoints: vec![train.checkpoint_dir.to_string_lossy().into_owned()],
        }],
        ..b.base.sweep.clone()
    };
    let s = run_sweep(&SweepJobConfig {
        task: b.arm.task,
        out: out.to_path_buf(),
        max_checkpoints: b.base.max_checkpoints,
        sweep,
        ..SweepJobConfig::default()
    })
    .map_err(|e| err(format!("evaluation: {e}")))?;
    s.points
        .into_iter()
        .next()
        .ok_or_else(|| err("evaluation ran no episodes".into()))
}

fn round_name(label: &str, round: usize) -> String {
    format!("{label}, round {round}")
}

/// The tables, plots and `RESULTS.md` from the base points and every round's evaluation.
fn write_tables(
    cfg: &DaggerConfig,
    base_cfg: &ExperimentConfig,
    base: &ExperimentReport,
    rounds: &[RoundReport],
) -> Result<(Vec<DaggerArmResult>, Vec<PathBuf>), DaggerError> {
    let mut records: Vec<EpisodeRecord> = Vec::new();
    for a in &base.arms {
        for &t in &cfg.t_exec {
            let path = base_cfg
                .out
                .join("points")
                .join(&a.id)
                .join(format!("texec{t}"))
                .join("episodes.csv");
            for mut r in read_episodes_csv(&path).map_err(io_err(&path))? {
                r.policy = round_name(&a.label, 0);
                records.push(r);
            }
        }
        for r in rounds.iter().filter(|r| r.arm == a.id) {
            let path = cfg
                .out
                .join("branches")
                .join(&r.arm)
                .join(format!("texec{}", r.t_exec))
                .join(format!("round{}", r.round))
                .join("eval")
                .join("episodes.csv");
            records.extend(read_episodes_csv(&path).map_err(io_err(&path))?);
        }
    }
    let points = success_horizon(&records);
    let mut arms = Vec::new();
    for a in &base.arms {
        let per_round = (0..=cfg.rounds)
            .map(|r| {
                let name = round_name(&a.label, r);
                points
                    .iter()
                    .filter(|p| p.policy == name)
                    .cloned()
                    .collect::<Vec<_>>()
            })
            .collect();
        arms.push(DaggerArmResult {
            id: a.id.clone(),
            label: a.label.clone(),
            rounds: per_round,
        });
    }
    let out = &cfg.out;
    let mut files = Vec::new();
    let episodes = out.join("episodes.csv");
    write_episodes_csv(&episodes, &records).map_err(io_err(&episodes))?;
    files.push(episodes);
    let table = out.join("success_horizon.csv");
    write_success_horizon_csv(&table, &points).map_err(io_err(&table))?;
    files.push(table);
    let tasks: Vec<TaskName> = {
        let mut t: Vec<TaskName> = base.arms.iter().map(|a| a.arm.task).collect();
        t.sort();
        t.dedup();
        t
    };
    for &task in &tasks {
        let ids: Vec<&str> = base
            .arms
            .iter()
            .filter(|a| a.arm.task == task)
            .map(|a| a.label.as_str())
            .collect();
        let pts: Vec<HorizonPoint> = points
            .iter()
            .filter(|p| {
                ids.iter()
                    .any(|l| p.policy.starts_with(&format!("{l}, round ")))
            })
            .cloned()
            .collect();
        let stem = if tasks.len() > 1 {
            out.join(format!("success_horizon_{task}"))
        } else {
            out.join("success_horizon")
        };
        let title = format!("{}: {}", cfg.name, task.title());
        match crate::plot::plot_success_horizon(&pts, &title, &stem) {
            Ok((png, svg)) => files.extend([png, svg]),
            Err(e) => eprintln!("warning: {task} plot not written: {e}"),
        }
    }
    let md = out.join("RESULTS.md");
    write_atomic(
        &md,
        results_markdown(cfg, base_cfg, &arms, rounds).as_bytes(),
    )
    .map_err(io_err(&md))?;
    files.push(md);
    Ok((arms, files))
}

fn percent(p: &HorizonPoint) -> String {
    format!(
        "{:.0}% [{:.0}, {:.0}]",
        100.0 * p.rate.rate(),
        100.0 * p.ci.low,
        100.0 * p.ci.high
    )
}

/// `RESULTS.md` of an HG-DAgger run: per arm, a table of `T_exec` × round (rate and 95%
/// Wilson interval), each round's peak and curve shape, and the correction counts.
pub fn results_markdown(
    cfg: &DaggerConfig,
    base_cfg: &ExperimentConfig,
    arms: &[DaggerArmResult],
    rounds: &[RoundReport],
) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# {}\n", cfg.name);
    let _ = writeln!(
        s,
        "Base policies: `{}` ({}). Per arm and T_exec {:?}, {} rounds of HG-DAgger by rule: \
         {} failures rolled out per round, gating step = first run of {} steps where the \
         executed action deviates from the Markovian scripted expert's by more than {} of \
         the action range, corrections by the arm's expert from the saved state (up to {} \
         tries, each {} steps earlier), {} corrections added per round, {} fine-tuning steps. \
         {} episodes per point, rates with 95% Wilson intervals.\n",
        cfg.base.display(),
        base_cfg.name,
        cfg.t_exec,
        cfg.rounds,
        cfg.failures,
        cfg.gate.persist,
        cfg.gate.threshold,
        cfg.tries,
        cfg.gate.back_off,
        cfg.corrections,
        cfg.finetune_steps,
        base_cfg.sweep.episodes
    );
    for a in arms {
        let _ = writeln!(s, "## {}\n", a.label);
        let mut head = "| T_exec |".to_string();
        let mut rule = "|---|".to_string();
        for r in 0..a.rounds.len() {
            let _ = write!(head, " round {r} |");
            rule.push_str("---|");
        }
        let _ = writeln!(s, "{head}\n{rule}");
        for &t in &cfg.t_exec {
            let mut row = format!("| {t} |");
            for pts in &a.rounds {
                let cell = pts
                    .iter()
                    .find(|p| p.t_exec == t)
                    .map_or("–".into(), percent);
                let _ = write!(row, " {cell} |");
            }
            let _ = writeln!(s, "{row}");
        }
        let mut peaks = "| peak T_exec |".to_string();
        let mut shapes = "| shape |".to_string();
        for pts in &a.rounds {
            let peak = pts.iter().min_by(|x, y| {
                y.rate
                    .rate()
                    .total_cmp(&x.rate.rate())
                    .then(x.t_exec.cmp(&y.t_exec))
            });
            let _ = write!(
                peaks,
                " {} |",
                peak.map_or("–".into(), |p| p.t_exec.to_string())
            );
            let shape = if pts.len() == cfg.t_exec.len() {
                format!("{:?}", classify(pts)).to_lowercase()
            } else {
                "–".into()
            };
            let _ = write!(shapes, " {shape} |");
        }
        let _ = writeln!(s, "{peaks}\n{shapes}\n");
        let mine: Vec<&RoundReport> = rounds.iter().filter(|r| r.arm == a.id).collect();
        if !mine.is_empty() {
            let _ = writeln!(
                s,
                "| T_exec | round | rollouts | failures | examined | gated by the rule | \
                 uncorrected | kept |\n|---|---|---|---|---|---|---|---|"
            );
            let mut mine = mine;
            mine.sort_by_key(|r| (r.t_exec, r.round));
            for r in mine {
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {} | {} | {} | {} | {} |",
                    r.t_exec,
                    r.round,
                    r.rollouts,
                    r.failures,
                    r.examined,
                    r.gated,
                    r.uncorrected,
                    r.corrections.len()
                );
            }
            let _ = writeln!(s);
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Fixed(Vec<f64>);
    impl Expert for Fixed {
        fn act(&mut self, _: &[Observation]) -> Vec<f64> {
            self.0.clone()
        }
        fn reset(&mut self, _: u64) {}
    }

    fn spec() -> ArraySpec {
        ArraySpec::new("action", vec![0.0, -1.0], vec![1.0, 1.0]).unwrap()
    }

    #[test]
    fn deviation_is_the_largest_fraction_of_the_range() {
        let d = action_deviation(&[0.5, 0.0], &[0.4, 0.5], &spec());
        assert!((d - 0.25).abs() < 1e-12, "{d}");
        assert_eq!(action_deviation(&[0.5, 0.0], &[0.5, 0.0], &spec()), 0.0);
    }

    #[test]
    fn the_gate_is_the_start_of_the_first_persistent_deviation() {
        let replay = Replay {
            states: Vec::new(),
            observations: vec![Observation::default(); 9],
        };
        let ok = vec![0.5, 0.0];
        let off = vec![0.9, 0.0];
        // A one-step blip at 1, then a run of three from 4.
        let actions = vec![
            ok.clone(),
            off.clone(),
            ok.clone(),
            ok.clone(),
            off.clone(),
            off.clone(),
            off.clone(),
            ok.clone(),
        ];
        let rule = GateRule::default();
        let mut judge = Fixed(ok.clone());
        assert_eq!(
            gating_step(&mut judge, 0, &replay, &actions, &spec(), &rule),
            Some(4)
        );
        let lenient = GateRule {
            persist: 1,
            ..rule.clone()
        };
        assert_eq!(
            gating_step(&mut judge, 0, &replay, &actions, &spec(), &lenient),
            Some(1)
        );
        let loose = GateRule {
            threshold: 0.5,
            ..rule
        };
        assert_eq!(
            gating_step(&mut judge, 0, &replay, &actions, &spec(), &loose),
            None
        );
    }

    #[test]
    fn bad_configs_are_named() {
        let mut cfg = DaggerConfig::default();
        let e = cfg.validate().unwrap_err();
        assert!(e.to_string().contains("`base`"), "{e}");
        cfg.base = "base.toml".into();
        cfg.validate().unwrap();
        cfg.corrections = 0;
        assert!(cfg
            .validate()
            .unwrap_err()
            .to_string()
            .contains("corrections"));
        cfg.corrections = 40;
        cfg.max_rollouts = 10;
        assert!(cfg
            .validate()
            .unwrap_err()
            .to_string()
            .contains("max_rollouts"));
    }
}
