//! Experiment grids: one config describes a whole experiment of the paper (task × expert ×
//! demos × `T_o` × double encoder × training seed, optionally × demo noise × the
//! non-Markovian expert's injections, each policy swept over `T_exec`), and
//! [`run_experiment`] runs it, resuming after an interruption without redoing finished work.
//!
//! Every combination of the [`Grid`]'s lists is an *arm*: one trained policy. The stages, and
//! what a rerun reuses:
//! - **demos**: one store per (task, expert) with the most demos any arm asks of it
//!   (`demos/<task>_<expert>.zarr`); an arm with fewer trains on the first of them
//!   (`max_train_episodes`). A store made with other settings is regenerated.
//! - **training**: `runs/<arm>/`, finished when `runs/<arm>/train.json` (the run's report,
//!   written last) exists and its last checkpoint was not trained with other settings than
//!   asked for now (the same network, training settings and inputs: a changed `train.steps`,
//!   say, trains the arm anew; a finished run whose checkpoints were deleted stands, with its
//!   points). An unfinished run continues from its last checkpoint when that
//!   was written with the same settings (and ends as the uninterrupted run would have,
//!   [`crate::training::TrainJobConfig::resume`]); otherwise it starts over, and so does
//!   every run of a store made anew with other content (a store made again with the same
//!   content, e.g. in a fresh clone, keeps the finished runs that recorded its content hash).
//!   A run that starts over drops the arm's sweep points.
//! - **sweep points**: each (arm, `T_exec`) is its own sweep of the arm's best
//!   `max_checkpoints` checkpoints into `points/<arm>/texec<T>/`, finished when its
//!   `summary.json` exists and was made with the same episodes, seeds and time limit.
//! - **tables**: from every point's `episodes.csv`: `episodes.csv` (every episode, the policy
//!   named after its arm), `success_horizon.csv` (n, successes, rate, 95% Wilson interval and
//!   the checkpoint chosen per arm and `T_exec`: among the kept checkpoints, the one with the
//!   highest success rate, as the paper selects), `subtasks.csv` for tasks made of subtasks
//!   (Kitchen: the subtasks done, [`crate::report::subtask_table`]),
//!   `success_horizon[_<task>].png/.svg`, and
//!   `RESULTS.md`: each arm's curve shape against the paper's ([`Expectation`]).
//!
//! ```no_run
//! use olx::experiment::{run_experiment, ExperimentConfig};
//!
//! let cfg: ExperimentConfig = toml::from_str(r#"
//!     name = "expert_markovianity"
//!     out = "results/expert_markovianity"
//!     [grid]
//!     tasks = ["pusht-m"]
//!     experts = ["markovian", "non_markovian"]
//!     demos = [300]
//!     [[expect]]
//!     expert = "markovian"
//!     shape = "decreasing"
//! "#)?;
//! let report = run_experiment(&cfg)?;
//! for arm in &report.arms {
//!     println!("{}: {:?}", arm.label, arm.shape);
//! }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod size;

use crate::catalog::{ExpertName, Injection, Injections, TaskName};
use crate::demos::{generate_or_reuse_demos, DemosConfig, DemosError, DemosReport};
use crate::eval::{PolicyEntry, SweepConfig, SweepSummary};
use crate::evaluate::{run_sweep, SweepJobConfig, SweepJobError};
use crate::report::{
    read_episodes_csv, success_horizon, write_atomic, write_episodes_csv,
    write_success_horizon_csv, EpisodeRecord, HorizonPoint,
};
use crate::training::{train_policies_each, TrainJobConfig, TrainJobError, TrainJobReport};
use olx_experts::noise::ExecutionNoise;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The lists whose every combination is an arm (a trained policy).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Grid {
    /// Tasks (default `["pusht-m"]`).
    pub tasks: Vec<TaskName>,
    /// Experts whose demos train the policies (default both).
    pub experts: Vec<ExpertName>,
    /// Training demos per policy (default `[300]`).
    pub demos: Vec<usize>,
    /// Context lengths `T_o` (default `[2]`).
    pub t_o: Vec<usize>,
    /// Without (`false`) and/or with (`true`) the double encoder (default `[false]`); `true`
    /// uses `train.net.double_encoder`, or the default short-range branch when that is unset.
    pub double_encoder: Vec<bool>,
    /// Training seeds, added to `train.train.seed` (default `[0]`).
    pub seeds: Vec<u64>,
    /// Exploratory noise injection of the demos, one store per setting (default `[]`: no
    /// such dimension, every store executes [`ExperimentConfig::noise`] as it is). Each
    /// setting scales the base standard deviation `noise.std` (default 0.01 per action
    /// dimension) by `scale` (σ_u) and executes a `clean_fraction` (α) of the episodes
    /// without noise; `scale = 0` is the noise-free baseline.
    pub noise: Vec<NoiseLevel>,
    /// The non-Markovian expert's injections, one arm each (default `[]`: no such dimension,
    /// the expert runs with every injection as configured): `"all"` is that expert, and
    /// `"latent_plan"`, `"sticky"`, `"alignment"` or `"pauses"` switches that injection on
    /// alone and the task's other switchable ones off (each with its configured settings;
    /// [`Injections::only`]). Markovian arms have no such dimension. E.g. the paper's
    /// FurnitureSimOneLeg study of which injection restores the inverted U.
    pub injections: Vec<Injection>,
}

/// One setting of the noise-injection dimension (the paper's σ_u and α; see [`Grid::noise`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseLevel {
    /// σ_u: the factor on the base standard deviation (0 = no noise).
    pub scale: f64,
    /// α: the fraction of episodes executed without noise, in [0, 1].
    pub clean_fraction: f64,
}

impl NoiseLevel {
    /// The executed noise of this setting on top of `base` (`None` when `scale` is 0).
    pub fn execution_noise(&self, base: Option<&ExecutionNoise>) -> Option<ExecutionNoise> {
        if self.scale == 0.0 {
            return None;
        }
        let std = base
            .map_or_else(|| ExecutionNoise::default().std, |b| b.std.clone())
            .iter()
            .map(|s| s * self.scale)
            .collect();
        Some(ExecutionNoise {
            std,
            clean_fraction: self.clean_fraction,
        })
    }

    /// The setting's part of folder names: `_n<scale>_a<clean_fraction>`.
    fn suffix(&self) -> String {
        format!("_n{}_a{}", self.scale, self.clean_fraction)
    }
}

impl Default for Grid {
    fn default() -> Self {
        Self {
            tasks: vec![TaskName::PushTM],
            experts: crate::catalog::EXPERTS.to_vec(),
            demos: vec![300],
            t_o: vec![2],
            double_encoder: vec![false],
            seeds: vec![0],
            noise: Vec::new(),
            injections: Vec::new(),
        }
    }
}

/// The shape of a success-horizon curve, judged with two-proportion z-tests at 95%
/// ([`classify`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Shape {
    /// No `T_exec` is significantly better than the shortest, and the longest is
    /// significantly worse than it: reactive execution is best.
    Decreasing,
    /// The best `T_exec` is longer than the shortest and significantly better than both the
    /// shortest and the longest.
    InvertedU,
    /// The longest `T_exec` is significantly better than the shortest.
    Increasing,
    /// None of the above at this many episodes.
    Flat,
}

impl Shape {
    fn describe(self) -> &'static str {
        match self {
            Self::Decreasing => "decreasing",
            Self::InvertedU => "inverted U",
            Self::Increasing => "increasing",
            Self::Flat => "flat (no significant trend)",
        }
    }
}

/// What the paper found for the arms it matches (every set field must match; unset fields
/// match anything). Used for `RESULTS.md`'s agreement column.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Expectation {
    /// Only this task.
    pub task: Option<TaskName>,
    /// Only this expert.
    pub expert: Option<ExpertName>,
    /// Only this many training demos.
    pub demos: Option<usize>,
    /// Only this `T_o`.
    pub t_o: Option<usize>,
    /// Only with (or without) the double encoder.
    pub double_encoder: Option<bool>,
    /// Only the non-Markovian arms of this injection (`"all"`: with every injection).
    pub injection: Option<Injection>,
    /// The paper's curve shape.
    pub shape: Shape,
}

/// An experiment (TOML; every field has a default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExperimentConfig {
    /// Name (the heading of `RESULTS.md`; default `"experiment"`).
    pub name: String,
    /// Output folder (default `"results/experiment"`).
    pub out: PathBuf,
    /// The arms.
    pub grid: Grid,
    /// First demo seed (default 0).
    pub demo_seed_base: u64,
    /// Executed-action noise of the demos (default none; see [`DemosConfig::noise`]).
    pub noise: Option<ExecutionNoise>,
    /// The non-Markovian injections per task name (e.g. `[non_markovian.pusht-m]`; default
    /// the experts' defaults).
    pub non_markovian: BTreeMap<String, Injections>,
    /// Training of every arm (`task`, `dataset`, `out`, `t_o`, `max_train_episodes`,
    /// `obs_keys` and the double encoder are set per arm; `train.seed` is offset by the
    /// arm's seed). Default: the quick start's.
    pub train: TrainJobConfig,
    /// Policies trained at once (default one per core, see `QuickstartConfig::train_jobs`).
    pub train_jobs: Option<usize>,
    /// Sweep points (arm, `T_exec`) evaluated at once, each on its own thread with a share of
    /// the cores for stepping (default one per core). The results do not depend on it: every
    /// point resets its environments from the same seeds and its policy from `policy_seed`.
    pub sweep_jobs: Option<usize>,
    /// Checkpoints evaluated per arm, best validation DDIM MSE first (default 1; the paper: 5).
    pub max_checkpoints: usize,
    /// The sweep of every arm (`policies` and `title` are filled in). Default: the quick
    /// start's (the paper's ten `T_exec`, 50 episodes on 50 environments).
    pub sweep: SweepConfig,
    /// The paper's curve shapes, for `RESULTS.md` (default none).
    pub expect: Vec<Expectation>,
    /// Output folders of other experiments whose finished runs stand in for this one's arms
    /// (default none). An arm without a finished run of its own takes `<folder>/runs/<arm>`
    /// when that run finished and its last checkpoint has this arm's network, training
    /// settings, inputs and demo content (the check a resumed run makes); its points are
    /// still swept into this experiment's folder. E.g. `double_encoder`'s double-encoder arm
    /// is `context_length`'s arm of the same `T_o`.
    pub reuse_runs_from: Vec<PathBuf>,
}

impl Default for ExperimentConfig {
    fn default() -> Self {
        let q = crate::quickstart::QuickstartConfig::default();
        Self {
            name: "experiment".into(),
            out: PathBuf::from("results/experiment"),
            grid: Grid::default(),
            demo_seed_base: 0,
            noise: None,
            non_markovian: BTreeMap::new(),
            train: q.train,
            train_jobs: None,
            sweep_jobs: None,
            max_checkpoints: 1,
            sweep: q.sweep,
            expect: Vec::new(),
            reuse_runs_from: Vec::new(),
        }
    }
}

/// One trained policy of the grid.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Arm {
    /// The task.
    pub task: TaskName,
    /// The expert whose demos train it.
    pub expert: ExpertName,
    /// Training demos.
    pub demos: usize,
    /// Context length.
    pub t_o: usize,
    /// With the double encoder.
    pub double_encoder: bool,
    /// Training seed offset.
    pub seed: u64,
    /// The demos' noise-injection setting, when the grid has that dimension.
    #[serde(default)]
    pub noise: Option<NoiseLevel>,
    /// The non-Markovian expert's injection, when the grid has that dimension (`None` for
    /// other experts).
    #[serde(default)]
    pub injection: Option<Injection>,
}

impl Arm {
    /// The arm's folder name:
    /// `<task>_<expert>[_only_<injection>]_d<demos>_to<T_o>[_de][_n<σ_u>_a<α>]_s<seed>` (the
    /// arm of injection `all` is the expert's arm without that dimension).
    pub fn id(&self) -> String {
        format!(
            "{}_{}{}_d{}_to{}{}{}_s{}",
            self.task,
            self.expert,
            self.injection_suffix(),
            self.demos,
            self.t_o,
            if self.double_encoder { "_de" } else { "" },
            self.noise.map_or(String::new(), |n| n.suffix()),
            self.seed
        )
    }

    /// The name of the demo store this arm trains on:
    /// `<task>_<expert>[_only_<injection>][_n<σ_u>_a<α>]`.
    pub fn store_name(&self) -> String {
        format!(
            "{}_{}{}{}",
            self.task,
            self.expert,
            self.injection_suffix(),
            self.noise.map_or(String::new(), |n| n.suffix())
        )
    }

    /// `_only_<injection>` for one injection switched on alone, else nothing.
    fn injection_suffix(&self) -> String {
        match self.injection {
            Some(i) if i != Injection::All => format!("_only_{i}"),
            _ => String::new(),
        }
    }

    /// The injections of the arm's expert: `Some(Injection::All)` for a non-Markovian arm
    /// without the dimension, `None` for other experts.
    fn injections_on(&self) -> Option<Injection> {
        (self.expert == ExpertName::NonMarkovian).then(|| self.injection.unwrap_or(Injection::All))
    }

    /// The arm's name in tables and plots: the values of the grid's dimensions that vary,
    /// e.g. `non_markovian` or `markovian, T_o=8, DE`.
    pub fn label(&self, grid: &Grid) -> String {
        let mut parts = Vec::new();
        if grid.tasks.len() > 1 {
            parts.push(self.task.to_string());
        }
        if grid.experts.len() > 1 {
            parts.push(self.expert.to_string());
        }
        if grid.demos.len() > 1 {
            parts.push(format!("{} demos", self.demos));
        }
        if grid.t_o.len() > 1 {
            parts.push(format!("T_o={}", self.t_o));
        }
        if grid.double_encoder.len() > 1 {
            parts.push(if self.double_encoder { "DE" } else { "no DE" }.into());
        }
        if let (true, Some(n)) = (grid.noise.len() > 1, self.noise) {
            parts.push(format!("sigma_u={}, alpha={}", n.scale, n.clean_fraction));
        }
        match self.injection {
            _ if grid.injections.len() <= 1 => {}
            Some(Injection::All) => parts.push("all injections".into()),
            Some(i) => parts.push(format!("{i} only")),
            None => {}
        }
        if grid.seeds.len() > 1 {
            parts.push(format!("seed {}", self.seed));
        }
        if parts.is_empty() {
            self.expert.to_string()
        } else {
            parts.join(", ")
        }
    }

    fn matches(&self, e: &Expectation) -> bool {
        e.task.is_none_or(|t| t == self.task)
            && e.expert.is_none_or(|x| x == self.expert)
            && e.demos.is_none_or(|d| d == self.demos)
            && e.t_o.is_none_or(|t| t == self.t_o)
            && e.double_encoder.is_none_or(|d| d == self.double_encoder)
            && e.injection.is_none_or(|i| self.injections_on() == Some(i))
    }
}

impl ExperimentConfig {
    /// Every arm, in the grid's order (task, expert, injection, demos, `T_o`, double
    /// encoder, noise, seed).
    pub fn arms(&self) -> Vec<Arm> {
        let g = &self.grid;
        let noises: Vec<Option<NoiseLevel>> = if g.noise.is_empty() {
            vec![None]
        } else {
            g.noise.iter().copied().map(Some).collect()
        };
        let injections = |expert: ExpertName| -> Vec<Option<Injection>> {
            if expert == ExpertName::NonMarkovian && !g.injections.is_empty() {
                g.injections.iter().copied().map(Some).collect()
            } else {
                vec![None]
            }
        };
        let mut out = Vec::new();
        for &task in &g.tasks {
            for (expert, injection) in g
                .experts
                .iter()
                .flat_map(|&x| injections(x).into_iter().map(move |i| (x, i)))
            {
                for &demos in &g.demos {
                    for &t_o in &g.t_o {
                        for &double_encoder in &g.double_encoder {
                            for &noise in &noises {
                                for &seed in &g.seeds {
                                    out.push(Arm {
                                        task,
                                        expert,
                                        demos,
                                        t_o,
                                        double_encoder,
                                        seed,
                                        noise,
                                        injection,
                                    });
                                }
                            }
                        }
                    }
                }
            }
        }
        out
    }

    /// Checks the grid: no empty list, no zero demos or `T_o`, no repeated value, and
    /// `non_markovian` keys that name tasks. Errors with [`ExperimentError::InvalidConfig`].
    pub fn validate(&self) -> Result<(), ExperimentError> {
        let bad = |field: &'static str, reason: String| {
            Err(ExperimentError::InvalidConfig { field, reason })
        };
        fn repeated<T: PartialEq>(v: &[T]) -> bool {
            v.iter().enumerate().any(|(i, x)| v[..i].contains(x))
        }
        let g = &self.grid;
        let lists = [
            ("grid.tasks", g.tasks.is_empty(), repeated(&g.tasks)),
            ("grid.experts", g.experts.is_empty(), repeated(&g.experts)),
            ("grid.demos", g.demos.is_empty(), repeated(&g.demos)),
            ("grid.t_o", g.t_o.is_empty(), repeated(&g.t_o)),
            (
                "grid.double_encoder",
                g.double_encoder.is_empty(),
                repeated(&g.double_encoder),
            ),
            ("grid.seeds", g.seeds.is_empty(), repeated(&g.seeds)),
        ];
        for (field, empty, rep) in lists {
            if empty {
                return bad(field, "must list at least one value".into());
            }
            if rep {
                return bad(field, "lists a value twice".into());
            }
        }
        if g.demos.contains(&0) {
            return bad("grid.demos", "0 demos".into());
        }
        if g.t_o.contains(&0) {
            return bad("grid.t_o", "T_o must be at least 1".into());
        }
        for key in self.non_markovian.keys() {
            if key.parse::<TaskName>().is_err() {
                return bad(
                    "non_markovian",
                    format!("`{key}` is not a task name (tables are keyed by task)"),
                );
            }
        }
        if repeated(&g.noise) {
            return bad("grid.noise", "lists a setting twice".into());
        }
        if repeated(&g.injections) {
            return bad("grid.injections", "lists an injection twice".into());
        }
        if !g.injections.is_empty() && !g.experts.contains(&ExpertName::NonMarkovian) {
            return bad(
                "grid.injections",
                "applies to the non_markovian expert, which grid.experts does not list".into(),
            );
        }
        for &task in &g.tasks {
            let base = self.injections(task);
            for &i in &g.injections {
                if let Err(e) = base.only(task, i) {
                    return bad("grid.injections", e.to_string());
                }
            }
        }
        for n in &g.noise {
            if !(n.scale.is_finite() && n.scale >= 0.0) {
                return bad(
                    "grid.noise",
                    format!("scale {} must be finite and ≥ 0", n.scale),
                );
            }
            if !(0.0..=1.0).contains(&n.clean_fraction) {
                return bad(
                    "grid.noise",
                    format!("clean_fraction {} must be in [0, 1]", n.clean_fraction),
                );
            }
        }
        if self.sweep.t_exec.is_empty() {
            return bad("sweep.t_exec", "must list at least one T_exec".into());
        }
        if self.sweep_jobs == Some(0) {
            return bad("sweep_jobs", "must be at least 1".into());
        }
        Ok(())
    }

    pub(crate) fn injections(&self, task: TaskName) -> Injections {
        self.non_markovian
            .get(task.as_str())
            .cloned()
            .unwrap_or_default()
    }

    /// The injections `arm`'s expert runs with: the task's `[non_markovian]` table, with only
    /// the arm's injection switched on when the grid has that dimension. Errors with
    /// [`ExperimentError::InvalidConfig`] where [`Injections::only`] does (which
    /// [`ExperimentConfig::validate`] checks first).
    pub fn arm_injections(&self, arm: &Arm) -> Result<Injections, ExperimentError> {
        let base = self.injections(arm.task);
        match arm.injection {
            Some(i) => base
                .only(arm.task, i)
                .map_err(|e| ExperimentError::InvalidConfig {
                    field: "grid.injections",
                    reason: e.to_string(),
                }),
            None => Ok(base),
        }
    }
}

/// One arm's results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmResult {
    /// The arm.
    pub arm: Arm,
    /// Its folder name.
    pub id: String,
    /// Its name in the tables.
    pub label: String,
    /// Its curve, one point per `T_exec` (best checkpoint each).
    pub points: Vec<HorizonPoint>,
    /// The curve's shape.
    pub shape: Shape,
    /// The best point.
    pub peak: Option<HorizonPoint>,
    /// The paper's shape for this arm, if an [`Expectation`] matches it.
    pub expected: Option<Shape>,
}

/// What [`run_experiment`] did and found (also written as `experiment.json`, unless the run
/// only reused finished stages: then the file keeps the record of the run that did the work).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ExperimentReport {
    /// The config run.
    pub config: ExperimentConfig,
    /// Every arm's results.
    pub arms: Vec<ArmResult>,
    /// Demo stores made or reused.
    pub demos: Vec<DemosReport>,
    /// Arms trained in this run (finished ones are reused).
    pub trained: Vec<String>,
    /// Arms whose finished run came from another experiment's folder
    /// ([`ExperimentConfig::reuse_runs_from`]), with that run's folder.
    #[serde(default)]
    pub reused_runs: BTreeMap<String, PathBuf>,
    /// Sweep points run in this run, as `<arm>/texec<T>` (finished ones are reused).
    pub swept: Vec<String>,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// Wall-clock seconds of this run.
    pub total_s: f64,
}

/// Why an experiment stopped.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// A config field is out of range.
    #[error("experiment config: `{field}`: {reason}")]
    InvalidConfig {
        /// The field.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// Demo generation failed.
    #[error("demos of {task} `{expert}`: {source}")]
    Demos {
        /// The task.
        task: TaskName,
        /// The expert.
        expert: ExpertName,
        /// The error.
        source: DemosError,
    },
    /// Training an arm failed.
    #[error("training arm {arm}: {source}")]
    Train {
        /// The arm's id.
        arm: String,
        /// The error.
        source: Box<TrainJobError>,
    },
    /// A sweep point failed.
    #[error("sweep of arm {arm}: {source}")]
    Sweep {
        /// The arm's id.
        arm: String,
        /// The error.
        source: Box<SweepJobError>,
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

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> ExperimentError + '_ {
    move |source| ExperimentError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), ExperimentError> {
    let json = serde_json::to_vec_pretty(value).map_err(|e| ExperimentError::Io {
        path: path.to_path_buf(),
        source: e.into(),
    })?;
    write_atomic(path, &json).map_err(io_err(path))
}

/// A two-proportion z-test at 95% (pooled): whether `a`'s rate is significantly above `b`'s.
pub fn significantly_above(a: &HorizonPoint, b: &HorizonPoint) -> bool {
    let (ka, na) = (a.rate.successes as f64, a.rate.n as f64);
    let (kb, nb) = (b.rate.successes as f64, b.rate.n as f64);
    if na == 0.0 || nb == 0.0 {
        return false;
    }
    let (pa, pb) = (ka / na, kb / nb);
    let p = (ka + kb) / (na + nb);
    let se = (p * (1.0 - p) * (1.0 / na + 1.0 / nb)).sqrt();
    if se == 0.0 {
        return false;
    }
    (pa - pb) / se > 1.959_963_984_540_054
}

/// The shape of one curve (`points` of one arm, any order; see [`Shape`]).
pub fn classify(points: &[HorizonPoint]) -> Shape {
    let mut p: Vec<&HorizonPoint> = points.iter().collect();
    p.sort_by_key(|x| x.t_exec);
    let (Some(first), Some(last)) = (p.first(), p.last()) else {
        return Shape::Flat;
    };
    let peak = best(points).expect("non-empty");
    if peak.t_exec > first.t_exec
        && significantly_above(peak, first)
        && significantly_above(peak, last)
    {
        return Shape::InvertedU;
    }
    let any_above_first = p.iter().any(|x| significantly_above(x, first));
    if !any_above_first && significantly_above(first, last) {
        return Shape::Decreasing;
    }
    if significantly_above(last, first) {
        return Shape::Increasing;
    }
    Shape::Flat
}

/// The point with the highest rate (the shortest `T_exec` among ties).
fn best(points: &[HorizonPoint]) -> Option<&HorizonPoint> {
    points.iter().min_by(|a, b| {
        b.rate
            .rate()
            .total_cmp(&a.rate.rate())
            .then(a.t_exec.cmp(&b.t_exec))
    })
}

/// Whether a finished point's sweep used the settings `want` asks for.
fn same_sweep(done: &SweepConfig, want: &SweepConfig) -> bool {
    done.episodes == want.episodes
        && done.seed_base == want.seed_base
        && done.policy_seed == want.policy_seed
        && done.max_steps == want.max_steps
        && done.latency_steps == want.latency_steps
        && done.transition_ms == want.transition_ms
        && done.feature_cache == want.feature_cache
}

/// Whether the run in `tc.out` was trained with `tc`'s network, training settings, inputs and
/// demo content, as its last checkpoint records them; `None` without a readable checkpoint.
fn trained_as(tc: &TrainJobConfig, id: &str) -> Result<Option<bool>, ExperimentError> {
    crate::training::checkpoint_matches(tc).map_err(|source| ExperimentError::Train {
        arm: id.to_string(),
        source: Box::new(source),
    })
}

/// The first finished run of arm `id` among `cfg.reuse_runs_from` that `tc` would continue
/// (the same network, training settings, inputs and demo content), with its report.
fn finished_elsewhere(
    cfg: &ExperimentConfig,
    id: &str,
    tc: &TrainJobConfig,
) -> Result<Option<(PathBuf, TrainJobReport)>, ExperimentError> {
    for folder in &cfg.reuse_runs_from {
        let run = run_dir(folder, id);
        let Some(report) = std::fs::read(run.join(RUN_REPORT))
            .ok()
            .and_then(|text| serde_json::from_slice::<TrainJobReport>(&text).ok())
        else {
            continue;
        };
        let there = TrainJobConfig {
            out: run.clone(),
            ..tc.clone()
        };
        let same =
            crate::training::resumable_run(&there).map_err(|source| ExperimentError::Train {
                arm: id.to_string(),
                source: Box::new(source),
            })?;
        if same.is_some() {
            return Ok(Some((run, report)));
        }
    }
    Ok(None)
}

/// Runs `f` on every item, `jobs` items at a time on threads of their own, and returns the
/// results in the items' order, or the first error (the other threads stop taking items).
fn run_concurrently<T: Sync, R: Send>(
    items: &[T],
    jobs: usize,
    f: impl Fn(&T) -> Result<R, ExperimentError> + Sync,
) -> Result<Vec<R>, ExperimentError> {
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
    if jobs <= 1 {
        return items.iter().map(f).collect();
    }
    let (next, failed) = (AtomicUsize::new(0), AtomicBool::new(false));
    let work = || {
        let mut done = Vec::new();
        while !failed.load(Ordering::Relaxed) {
            let i = next.fetch_add(1, Ordering::Relaxed);
            let Some(item) = items.get(i) else { break };
            match f(item) {
                Ok(r) => done.push((i, r)),
                Err(e) => {
                    failed.store(true, Ordering::Relaxed);
                    return Err(e);
                }
            }
        }
        Ok(done)
    };
    let results: Vec<Result<Vec<(usize, R)>, ExperimentError>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..jobs).map(|_| scope.spawn(work)).collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
            .collect()
    });
    let mut all = Vec::new();
    for r in results {
        all.extend(r?);
    }
    all.sort_by_key(|(i, _)| *i);
    Ok(all.into_iter().map(|(_, r)| r).collect())
}

/// The demo stores of `arms`: one per [`Arm::store_name`], as large as its largest arm
/// (name → one of its arms and the episodes it holds).
fn demo_stores(arms: &[Arm]) -> BTreeMap<String, (Arm, usize)> {
    let mut stores: BTreeMap<String, (Arm, usize)> = BTreeMap::new();
    for a in arms {
        let n = &mut stores.entry(a.store_name()).or_insert((*a, 0)).1;
        *n = (*n).max(a.demos);
    }
    stores
}

/// `<out>/demos/<store>.zarr`.
fn store_path(out: &Path, store: &str) -> PathBuf {
    out.join("demos").join(format!("{store}.zarr"))
}

/// `<out>/runs/<arm id>`: an arm's training run.
fn run_dir(out: &Path, arm_id: &str) -> PathBuf {
    out.join("runs").join(arm_id)
}

/// The report a run writes last, which marks it finished.
const RUN_REPORT: &str = "train.json";

fn point_dir(out: &Path, arm: &Arm, t_exec: usize) -> PathBuf {
    out.join("points")
        .join(arm.id())
        .join(format!("texec{t_exec}"))
}

fn finished_point(dir: &Path, want: &SweepConfig) -> bool {
    let Ok(text) = std::fs::read(dir.join("summary.json")) else {
        return false;
    };
    match serde_json::from_slice::<SweepSummary>(&text) {
        Ok(s) => same_sweep(&s.config, want) && dir.join("episodes.csv").is_file(),
        Err(_) => false,
    }
}

/// Runs the experiment of `cfg` (see the module docs), printing one line per stage to
/// stderr. Errors: [`ExperimentError::InvalidConfig`] for a bad grid, and the stage's error
/// (naming the arm) when demos, training or a sweep fails; finished stages stay on disk.
pub fn run_experiment(cfg: &ExperimentConfig) -> Result<ExperimentReport, ExperimentError> {
    cfg.validate()?;
    let started = Instant::now();
    let arms = cfg.arms();
    std::fs::create_dir_all(&cfg.out).map_err(io_err(&cfg.out))?;

    // Demos: one store per (task, expert, noise setting), as large as its largest arm.
    let stores = demo_stores(&arms);
    let mut demos = Vec::new();
    let mut store_of = BTreeMap::new();
    // Stores made in this run: the arms trained on an older one start over.
    let mut fresh = Vec::new();
    for (name, &(a, episodes)) in &stores {
        let (task, expert) = (a.task, a.expert);
        let dc = DemosConfig {
            task,
            expert,
            episodes,
            seed_base: cfg.demo_seed_base,
            out: store_path(&cfg.out, name),
            noise: match a.noise {
                Some(level) => level.execution_noise(cfg.noise.as_ref()),
                None => cfg.noise.clone(),
            },
            non_markovian: cfg.arm_injections(&a)?,
            ..DemosConfig::default()
        };
        let r = generate_or_reuse_demos(&dc).map_err(|source| ExperimentError::Demos {
            task,
            expert,
            source,
        })?;
        eprintln!(
            "[{}] demos {name}: {} episodes{}",
            cfg.name,
            r.episodes,
            if r.reused { ", reused" } else { "" }
        );
        store_of.insert(name.clone(), r.path.clone());
        if !r.reused {
            fresh.push(name.clone());
        }
        demos.push(r);
    }

    // Training: the arms without a finished run.
    let mut jobs = Vec::new();
    let mut reports: BTreeMap<String, TrainJobReport> = BTreeMap::new();
    // Content hashes of the stores, computed when a finished run asks.
    let mut hashes: BTreeMap<String, String> = BTreeMap::new();
    let mut reused_runs = BTreeMap::new();
    for a in &arms {
        let id = a.id();
        let run = run_dir(&cfg.out, &id);
        let mut net = cfg.train.net.clone();
        net.double_encoder = if a.double_encoder {
            Some(net.double_encoder.unwrap_or_default())
        } else {
            None
        };
        let mut train = cfg.train.train.clone();
        train.seed = train.seed.wrapping_add(a.seed);
        let mut tc = TrainJobConfig {
            task: a.task,
            dataset: store_of[&a.store_name()].clone(),
            out: run.clone(),
            t_o: a.t_o,
            max_train_episodes: Some(a.demos),
            net,
            train,
            resume: true,
            ..cfg.train.clone()
        };
        tc.obs_keys = Some(tc.obs_keys_for(a.expert));
        // What the arm's last checkpoint says of its settings, read at most once.
        let checkpoint = std::cell::OnceCell::new();
        let trained_with_these = || -> Result<Option<bool>, ExperimentError> {
            if let Some(&known) = checkpoint.get() {
                return Ok(known);
            }
            let known = trained_as(&tc, &id)?;
            Ok(*checkpoint.get_or_init(|| known))
        };
        let done = run.join(RUN_REPORT);
        if let Some(mut r) = std::fs::read(&done)
            .ok()
            .and_then(|text| serde_json::from_slice::<TrainJobReport>(&text).ok())
        {
            let store = a.store_name();
            let mut hash = || -> Result<String, ExperimentError> {
                if let Some(h) = hashes.get(&store) {
                    return Ok(h.clone());
                }
                let h = crate::training::store_hash(&store_of[&store]).map_err(|source| {
                    ExperimentError::Train {
                        arm: id.clone(),
                        source: Box::new(source),
                    }
                })?;
                hashes.insert(store.clone(), h.clone());
                Ok(h)
            };
            // A finished run stands unless its store was made anew with other content (a report
            // from before the hash was recorded gets it from the unchanged store)…
            let same_data = if fresh.contains(&store) {
                r.store_hash.is_some() && r.store_hash == Some(hash()?)
            } else {
                if r.store_hash.is_none() {
                    r.store_hash = Some(hash()?);
                    write_json(&done, &r)?;
                }
                true
            };
            // …and was not trained with other settings than asked for now, as far as its last
            // checkpoint says (a run whose checkpoints were deleted keeps its points).
            let same_settings = same_data && trained_with_these()? != Some(false);
            if same_settings {
                reports.insert(id, r);
                continue;
            }
            if same_data {
                eprintln!(
                    "[{}] {id}: its finished run was trained with other settings; training it anew",
                    cfg.name
                );
            }
        }
        if let Some((from, r)) = finished_elsewhere(cfg, &id, &tc)? {
            eprintln!(
                "[{}] {id}: reusing the finished run {} (same settings and demos)",
                cfg.name,
                from.display()
            );
            reused_runs.insert(id.clone(), from);
            reports.insert(id, r);
            continue;
        }
        // An interrupted run of these settings continues; any other old run of the arm, and
        // its sweep points, go.
        let resumable = !fresh.contains(&a.store_name()) && trained_with_these()? == Some(true);
        let points = cfg.out.join("points").join(&id);
        let stale: &[&PathBuf] = if resumable {
            &[&points]
        } else {
            &[&run, &points]
        };
        for dir in stale {
            if dir.exists() {
                std::fs::remove_dir_all(dir).map_err(io_err(dir))?;
            }
        }
        if resumable {
            eprintln!("[{}] {id}: continuing its interrupted training", cfg.name);
        }
        jobs.push((id, tc));
    }
    let trained: Vec<String> = jobs.iter().map(|(id, _)| id.clone()).collect();
    if !jobs.is_empty() {
        let t = Instant::now();
        // Each finished run is recorded at once, so a rerun after an interruption keeps it.
        let record = |i: usize, r: &Result<TrainJobReport, TrainJobError>| {
            if let Ok(r) = r {
                if let Err(e) = write_json(&jobs[i].1.out.join(RUN_REPORT), r) {
                    eprintln!("[{}] {}: {e}", cfg.name, jobs[i].0);
                }
            }
        };
        let trained = train_policies_each(&jobs, cfg.train_jobs, &record);
        for ((id, tc), r) in jobs.iter().zip(trained) {
            let r = r.map_err(|source| ExperimentError::Train {
                arm: id.clone(),
                source: Box::new(source),
            })?;
            write_json(&tc.out.join(RUN_REPORT), &r)?;
            reports.insert(id.clone(), r);
        }
        eprintln!(
            "[{}] trained {} arms in {:.1} s",
            cfg.name,
            jobs.len(),
            t.elapsed().as_secs_f64()
        );
    }

    // Sweep points: each (arm, T_exec) not yet finished, `sweep_jobs` at a time.
    let mut pending = Vec::new();
    for a in &arms {
        let id = a.id();
        for &t_exec in &cfg.sweep.t_exec {
            let dir = point_dir(&cfg.out, a, t_exec);
            let want = SweepConfig {
                t_exec: vec![t_exec],
                title: format!("{id}, T_exec = {t_exec}"),
                print_table: false,
                policies: vec![PolicyEntry {
                    name: a.label(&cfg.grid),
                    checkpoints: vec![reports[&id].checkpoint_dir.to_string_lossy().into_owned()],
                }],
                ..cfg.sweep.clone()
            };
            if !finished_point(&dir, &want) {
                pending.push((*a, t_exec, dir, want));
            }
        }
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let jobs = cfg.sweep_jobs.unwrap_or(cores).min(pending.len()).max(1);
    let run_point = |(a, t_exec, dir, want): &(Arm, usize, PathBuf, SweepConfig)| {
        let id = a.id();
        let mut want = want.clone();
        if jobs > 1 {
            // One worker per point, a share of the cores for its stepping.
            want.workers = Some(1);
            want.threads = Some(want.threads.unwrap_or((cores / jobs).max(1)));
        }
        let t = Instant::now();
        let s = run_sweep(&SweepJobConfig {
            task: a.task,
            out: dir.clone(),
            max_checkpoints: cfg.max_checkpoints,
            sweep: want,
            ..SweepJobConfig::default()
        })
        .map_err(|source| ExperimentError::Sweep {
            arm: id.clone(),
            source: Box::new(source),
        })?;
        let p = s.points.first();
        eprintln!(
            "[{}] {id} T_exec {t_exec}: {} in {:.1} s",
            cfg.name,
            p.map_or("no episodes".into(), |p| format!(
                "{}/{}",
                p.rate.successes, p.rate.n
            )),
            t.elapsed().as_secs_f64()
        );
        Ok(format!("{id}/texec{t_exec}"))
    };
    let swept = run_concurrently(&pending, jobs, run_point)?;

    let (results, files) = write_tables(cfg, &arms)?;
    let report = ExperimentReport {
        config: cfg.clone(),
        arms: results,
        demos,
        trained,
        reused_runs,
        swept,
        files,
        total_s: started.elapsed().as_secs_f64(),
    };
    // A run that only reused finished stages, and found the same points, leaves the record of
    // the run that did the work (its config may predate fields added since, or other
    // `[[expect]]`s; RESULTS.md is written from the current config).
    let record = cfg.out.join("experiment.json");
    let unchanged = report.trained.is_empty()
        && report.swept.is_empty()
        && report.demos.iter().all(|d| d.reused)
        && std::fs::read(&record)
            .ok()
            .and_then(|t| serde_json::from_slice::<ExperimentReport>(&t).ok())
            .is_some_and(|old| {
                old.arms.len() == report.arms.len()
                    && old
                        .arms
                        .iter()
                        .zip(&report.arms)
                        .all(|(a, b)| a.id == b.id && a.points == b.points)
            });
    if !unchanged {
        write_json(&record, &report)?;
    }
    Ok(report)
}

/// Reads every point of `arms` and writes the experiment's tables, plots and `RESULTS.md`.
fn write_tables(
    cfg: &ExperimentConfig,
    arms: &[Arm],
) -> Result<(Vec<ArmResult>, Vec<PathBuf>), ExperimentError> {
    let mut records: Vec<EpisodeRecord> = Vec::new();
    let mut results = Vec::new();
    for a in arms {
        let mut arm_records = Vec::new();
        for &t_exec in &cfg.sweep.t_exec {
            let path = point_dir(&cfg.out, a, t_exec).join("episodes.csv");
            arm_records.extend(read_episodes_csv(&path).map_err(io_err(&path))?);
        }
        let points = success_horizon(&arm_records);
        let expected = cfg
            .expect
            .iter()
            .rev()
            .find(|e| a.matches(e))
            .map(|e| e.shape);
        results.push(ArmResult {
            arm: *a,
            id: a.id(),
            label: a.label(&cfg.grid),
            shape: classify(&points),
            peak: best(&points).cloned(),
            points,
            expected,
        });
        records.extend(arm_records);
    }
    let out = &cfg.out;
    let mut files = Vec::new();
    let episodes = out.join("episodes.csv");
    write_episodes_csv(&episodes, &records).map_err(io_err(&episodes))?;
    files.push(episodes);
    let all: Vec<HorizonPoint> = results.iter().flat_map(|r| r.points.clone()).collect();
    let table = out.join("success_horizon.csv");
    write_success_horizon_csv(&table, &all).map_err(io_err(&table))?;
    files.push(table);
    let subtasks = crate::report::subtask_table(&records);
    if !subtasks.is_empty() {
        let path = out.join("subtasks.csv");
        crate::report::write_subtasks_csv(&path, &subtasks).map_err(io_err(&path))?;
        files.push(path);
    }
    for &task in &cfg.grid.tasks {
        let points: Vec<HorizonPoint> = results
            .iter()
            .filter(|r| r.arm.task == task)
            .flat_map(|r| r.points.clone())
            .collect();
        let stem = if cfg.grid.tasks.len() > 1 {
            out.join(format!("success_horizon_{task}"))
        } else {
            out.join("success_horizon")
        };
        let title = format!("{}: {}", cfg.name, task.title());
        match crate::plot::plot_success_horizon(&points, &title, &stem) {
            Ok((png, svg)) => files.extend([png, svg]),
            Err(e) => eprintln!("warning: {task} plot not written: {e}"),
        }
    }
    let choices = checkpoint_selection(&records);
    if !choices.is_empty() {
        let path = out.join("checkpoint_selection.csv");
        write_checkpoint_selection_csv(&path, &choices).map_err(io_err(&path))?;
        files.push(path);
    }
    let md = out.join("RESULTS.md");
    let mut text = results_markdown(cfg, &results);
    if !choices.is_empty() {
        let _ = writeln!(
            text,
            "\nBest checkpoint's epoch / latest evaluated epoch, median over arms \
             (`checkpoint_selection.csv`):\n\n| T_exec | median fraction |\n|---|---|"
        );
        for (t, m) in median_fraction_by_t_exec(&choices) {
            let _ = writeln!(text, "| {t} | {m:.2} |");
        }
    }
    write_atomic(&md, text.as_bytes()).map_err(io_err(&md))?;
    files.push(md);
    Ok((results, files))
}

fn percent(p: &HorizonPoint) -> String {
    format!(
        "{:.0}% [{:.0}, {:.0}] (T_exec {}, {}/{})",
        100.0 * p.rate.rate(),
        100.0 * p.ci.low,
        100.0 * p.ci.high,
        p.t_exec,
        p.rate.successes,
        p.rate.n
    )
}

/// The rates of every arm at every `T_exec` as a Markdown table in the layout of the paper's
/// hardware table: one row per arm (named without its task), a group of `T_exec` columns per
/// task, each cell the success rate with its 95% Wilson interval, the best nonzero rate of
/// each task in bold. A cell without a point is `–`.
pub fn rates_table_markdown(cfg: &ExperimentConfig, results: &[ArmResult]) -> String {
    let tasks = &cfg.grid.tasks;
    let t_exec = &cfg.sweep.t_exec;
    let one_task = Grid {
        tasks: tasks.first().copied().into_iter().collect(),
        ..cfg.grid.clone()
    };
    // Rows: the arms' labels without the task, in the grid's order.
    let mut rows: Vec<String> = Vec::new();
    for r in results {
        let label = r.arm.label(&one_task);
        if !rows.contains(&label) {
            rows.push(label);
        }
    }
    let cell = |task: TaskName, row: &str, t: usize| {
        results
            .iter()
            .find(|r| r.arm.task == task && r.arm.label(&one_task) == row)
            .and_then(|r| r.points.iter().find(|p| p.t_exec == t))
    };
    let mut s = String::from("|");
    let mut rule = String::from("|---|");
    for task in tasks {
        for t in t_exec {
            let _ = write!(s, " {} T_exec={t} |", task.title());
            rule.push_str("---|");
        }
    }
    s = format!("| {s}\n{rule}\n");
    // The best rate of each task, over all its rows and T_exec.
    let best: Vec<f64> = tasks
        .iter()
        .map(|&task| {
            t_exec
                .iter()
                .flat_map(|&t| rows.iter().filter_map(move |r| cell(task, r, t)))
                .map(|p| p.rate.rate())
                .fold(f64::NEG_INFINITY, f64::max)
        })
        .collect();
    for row in &rows {
        let _ = write!(s, "| {row} |");
        for (&task, &best) in tasks.iter().zip(&best) {
            for &t in t_exec {
                match cell(task, row, t) {
                    Some(p) => {
                        let text = format!(
                            "{:.0}% [{:.1}, {:.1}]",
                            100.0 * p.rate.rate(),
                            100.0 * p.ci.low,
                            100.0 * p.ci.high
                        );
                        if p.rate.rate() == best && best > 0.0 {
                            let _ = write!(s, " **{text}** |");
                        } else {
                            let _ = write!(s, " {text} |");
                        }
                    }
                    None => s.push_str(" – |"),
                }
            }
        }
        s.push('\n');
    }
    s
}

/// `RESULTS.md` of one experiment: per arm the rate at the shortest `T_exec`, the peak, the
/// curve's shape and whether it agrees with the paper's.
pub fn results_markdown(cfg: &ExperimentConfig, results: &[ArmResult]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# {}\n", cfg.name);
    let _ = writeln!(
        s,
        "{} arms, {} episodes per point, T_exec {:?}; the best of each arm's {} kept \
         checkpoint(s) (by validation DDIM MSE) is chosen per T_exec by success rate. \
         Rates with 95% Wilson intervals; shapes by two-proportion z-tests at 95% (see \
         `olx::experiment::classify`).\n",
        results.len(),
        cfg.sweep.episodes,
        cfg.sweep.t_exec,
        cfg.max_checkpoints
    );
    let _ = writeln!(
        s,
        "| arm | shortest T_exec | peak | shape | paper | agrees |\n|---|---|---|---|---|---|"
    );
    for r in results {
        let first = r.points.iter().min_by_key(|p| p.t_exec);
        let (paper, agrees) = match r.expected {
            Some(e) => (e.describe(), if e == r.shape { "yes" } else { "no" }),
            None => ("–", "–"),
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} |",
            r.label,
            first.map_or("–".into(), percent),
            r.peak.as_ref().map_or("–".into(), percent),
            r.shape.describe(),
            paper,
            agrees
        );
    }
    let disagreements = results
        .iter()
        .filter(|r| r.expected.is_some_and(|e| e != r.shape))
        .count();
    let judged = results.iter().filter(|r| r.expected.is_some()).count();
    if judged > 0 {
        let _ = writeln!(
            s,
            "\n{} of {judged} arms agree with the paper's shape.",
            judged - disagreements
        );
    }
    if !results.is_empty() {
        let _ = write!(
            s,
            "\nSuccess rate at every T_exec [95% Wilson interval], the best of each task in \
             bold:\n\n{}",
            rates_table_markdown(cfg, results)
        );
    }
    s
}

/// The epoch in a checkpoint's name (`…/epoch=0012-val_ddim_mse=…` → 12), if it has one.
pub fn checkpoint_epoch(name: &str) -> Option<usize> {
    let rest = &name[name.rfind("epoch=")? + "epoch=".len()..];
    let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
    digits.parse().ok()
}

/// Which checkpoint won one sweep point, against how far training went.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointChoice {
    /// The policy (arm label).
    pub policy: String,
    /// Its context length.
    pub t_o: usize,
    /// The execution horizon.
    pub t_exec: usize,
    /// Epoch of the checkpoint with the highest success rate at this `T_exec`.
    pub epoch: usize,
    /// Epoch of the policy's latest evaluated checkpoint.
    pub latest_epoch: usize,
    /// `epoch / latest_epoch`: the paper's "optimal training duration".
    pub fraction: f64,
}

/// The paper's checkpoint-selection analysis from sweep records: for every (policy, `T_o`,
/// `T_exec`) whose policy had at least two checkpoints with epochs in their names evaluated,
/// the winning checkpoint's epoch ([`success_horizon`]'s choice) over the latest evaluated
/// one's. Sorted as [`success_horizon`].
pub fn checkpoint_selection(records: &[EpisodeRecord]) -> Vec<CheckpointChoice> {
    let mut epochs: BTreeMap<(&str, usize), Vec<usize>> = BTreeMap::new();
    for r in records {
        if let Some(e) = checkpoint_epoch(&r.checkpoint) {
            let v = epochs.entry((&r.policy, r.t_o)).or_default();
            if !v.contains(&e) {
                v.push(e);
            }
        }
    }
    success_horizon(records)
        .into_iter()
        .filter_map(|p| {
            let seen = epochs.get(&(p.policy.as_str(), p.t_o))?;
            let latest = *seen.iter().max()?;
            let epoch = checkpoint_epoch(&p.checkpoint)?;
            (seen.len() >= 2 && latest > 0).then(|| CheckpointChoice {
                fraction: epoch as f64 / latest as f64,
                policy: p.policy,
                t_o: p.t_o,
                t_exec: p.t_exec,
                epoch,
                latest_epoch: latest,
            })
        })
        .collect()
}

/// The median of each `T_exec`'s fractions in `choices`, by `T_exec`.
pub fn median_fraction_by_t_exec(choices: &[CheckpointChoice]) -> Vec<(usize, f64)> {
    let mut by: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
    for c in choices {
        by.entry(c.t_exec).or_default().push(c.fraction);
    }
    by.into_iter()
        .map(|(t, mut v)| {
            v.sort_by(f64::total_cmp);
            let n = v.len();
            let m = if n % 2 == 1 {
                v[n / 2]
            } else {
                0.5 * (v[n / 2 - 1] + v[n / 2])
            };
            (t, m)
        })
        .collect()
}

/// Writes `choices` as CSV: `policy,t_o,t_exec,epoch,latest_epoch,fraction`.
pub fn write_checkpoint_selection_csv(
    path: &Path,
    choices: &[CheckpointChoice],
) -> std::io::Result<()> {
    let mut s = String::from("policy,t_o,t_exec,epoch,latest_epoch,fraction\n");
    for c in choices {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{:.4}",
            c.policy, c.t_o, c.t_exec, c.epoch, c.latest_epoch, c.fraction
        );
    }
    write_atomic(path, s.as_bytes())
}

/// The folder of `experiment`'s presets in the source tree
/// (`configs/experiments/<experiment>/`).
pub fn preset_dir(experiment: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("configs/experiments")
        .join(experiment)
}

/// Parses an experiment example's `[PRESET] [--set KEY=VALUE ...]` (`args` without the
/// program's name): the preset's file in [`preset_dir`]`(experiment)` (default `laptop`) and
/// the overrides. Errors name a missing preset, listing those there.
pub fn preset_args(
    experiment: &str,
    args: impl IntoIterator<Item = String>,
) -> Result<(PathBuf, Vec<String>), Box<dyn std::error::Error>> {
    let mut preset = "laptop".to_string();
    let mut sets = Vec::new();
    let mut it = args.into_iter();
    while let Some(a) = it.next() {
        if a == "--set" {
            sets.push(it.next().ok_or("--set needs KEY=VALUE")?);
        } else if let Some(kv) = a.strip_prefix("--set=") {
            sets.push(kv.to_string());
        } else {
            preset = a;
        }
    }
    let dir = preset_dir(experiment);
    let path = dir.join(format!("{preset}.toml"));
    if !path.is_file() {
        let mut known: Vec<String> = std::fs::read_dir(&dir)
            .into_iter()
            .flatten()
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .filter_map(|p| Some(p.file_stem()?.to_string_lossy().into_owned()))
            .collect();
        known.sort();
        return Err(format!("{experiment} has no preset `{preset}` (presets: {known:?})").into());
    }
    Ok((path, sets))
}

/// The `main` of an experiment example: `[PRESET] [--size] [--set KEY=VALUE ...]` from `args`
/// (the program's arguments without its name). Loads `PRESET.toml` (default `laptop`) from
/// [`preset_dir`]`(experiment)`, applies the overrides, runs it ([`run_experiment`]) and prints
/// `RESULTS.md`. With `--size` it prints what the run would do instead
/// ([`size::experiment_size`]), runs nothing and returns `None`. Errors name a missing preset
/// (listing those there), a bad override or config, or the stage that failed.
pub fn run_preset(
    experiment: &str,
    args: impl IntoIterator<Item = String>,
) -> Result<Option<ExperimentReport>, Box<dyn std::error::Error>> {
    let (size_only, args): (Vec<String>, Vec<String>) =
        args.into_iter().partition(|a| a == "--size");
    let (path, sets) = preset_args(experiment, args)?;
    let cfg: ExperimentConfig = crate::cli::resolve_config(Some(&path), &sets)?;
    if !size_only.is_empty() {
        println!("{}", size::experiment_size(&cfg)?);
        return Ok(None);
    }
    let report = run_experiment(&cfg)?;
    print!("{}", results_markdown(&cfg, &report.arms));
    eprintln!(
        "done in {:.1} min; results in {}",
        report.total_s / 60.0,
        cfg.out.display()
    );
    Ok(Some(report))
}

#[cfg(test)]
mod tests {
    use super::*;
    use olx_core::stats::SuccessRate;

    fn point(t_exec: usize, successes: u64, n: u64) -> HorizonPoint {
        let rate = SuccessRate::new(successes, n).unwrap();
        HorizonPoint {
            policy: "p".into(),
            t_o: 2,
            t_exec,
            checkpoint: "c".into(),
            ci: rate.wilson95(),
            rate,
        }
    }

    #[test]
    fn the_rates_table_has_a_row_per_context_and_a_column_group_per_task() {
        let mut cfg = ExperimentConfig::default();
        cfg.grid.tasks = vec![TaskName::SinglePillDispense, TaskName::SlipIntoBaggie];
        cfg.grid.experts = vec![ExpertName::NonMarkovian];
        cfg.grid.t_o = vec![2, 8];
        cfg.sweep.t_exec = vec![2, 4];
        let results: Vec<ArmResult> = cfg
            .arms()
            .into_iter()
            .enumerate()
            .map(|(i, arm)| ArmResult {
                id: arm.id(),
                label: arm.label(&cfg.grid),
                points: vec![point(2, 10 + i as u64, 20), point(4, 4, 20)],
                shape: Shape::Flat,
                peak: None,
                expected: None,
                arm,
            })
            .collect();
        let table = rates_table_markdown(&cfg, &results);
        let lines: Vec<&str> = table.lines().collect();
        assert_eq!(lines.len(), 4, "{table}");
        assert_eq!(
            lines[0],
            "| | SinglePillDispense T_exec=2 | SinglePillDispense T_exec=4 | \
             SlipIntoBaggie T_exec=2 | SlipIntoBaggie T_exec=4 |"
        );
        // Arms in grid order: pill T_o 2 (10/20), pill T_o 8 (11/20), baggie 2 (12), 8 (13).
        assert!(
            lines[2].starts_with("| T_o=2 | 50% [29.9, 70.1] | 20% "),
            "{}",
            lines[2]
        );
        assert!(lines[3].starts_with("| T_o=8 | **55% "), "{}", lines[3]);
        assert!(
            lines[3].contains("| **65% [43.3, 81.9]** |"),
            "{}",
            lines[3]
        );
        assert!(results_markdown(&cfg, &results).contains(&table));
    }

    #[test]
    fn concurrent_points_keep_their_order_and_the_first_error_stops_the_rest() {
        let items: Vec<u64> = (0..20).collect();
        let square = |x: &u64| -> Result<u64, ExperimentError> {
            std::thread::sleep(std::time::Duration::from_millis(20 - x));
            Ok(x * x)
        };
        let one = run_concurrently(&items, 1, square).unwrap();
        assert_eq!(run_concurrently(&items, 3, square).unwrap(), one);
        assert_eq!(one[7], 49);
        let calls = std::sync::atomic::AtomicUsize::new(0);
        let fail_at_5 = |x: &u64| -> Result<u64, ExperimentError> {
            calls.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            if *x == 5 {
                return Err(ExperimentError::InvalidConfig {
                    field: "x",
                    reason: "five".into(),
                });
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
            Ok(*x)
        };
        let err = run_concurrently(&items, 2, fail_at_5).unwrap_err();
        assert!(err.to_string().contains("five"), "{err}");
        assert!(
            calls.into_inner() < items.len(),
            "the other thread stops taking items"
        );
    }

    #[test]
    fn shapes_need_significant_differences() {
        let curve = |k: &[u64]| -> Vec<HorizonPoint> {
            k.iter()
                .enumerate()
                .map(|(i, &k)| point(i + 1, k, 50))
                .collect()
        };
        assert_eq!(classify(&curve(&[45, 40, 30, 20])), Shape::Decreasing);
        assert_eq!(classify(&curve(&[10, 30, 35, 12])), Shape::InvertedU);
        assert_eq!(classify(&curve(&[10, 20, 30, 40])), Shape::Increasing);
        // 11 vs 7 of 50 is noise, not a trend.
        assert_eq!(classify(&curve(&[11, 9, 10, 7])), Shape::Flat);
        // A peak at the first point that later points do not beat is not an inverted U.
        assert_eq!(classify(&curve(&[40, 41, 20])), Shape::Decreasing);
        assert_eq!(classify(&[]), Shape::Flat);
    }

    #[test]
    fn checkpoint_selection_divides_the_winning_epoch_by_the_latest() {
        assert_eq!(
            checkpoint_epoch("runs/a/checkpoints/epoch=0012-val_ddim_mse=0.1"),
            Some(12)
        );
        assert_eq!(checkpoint_epoch("runs/a/checkpoints/latest"), None);
        let ep = |t_exec, epoch: usize, seed, success| EpisodeRecord {
            policy: "m".into(),
            t_o: 2,
            t_exec,
            checkpoint: format!("c/epoch={epoch:04}-val_ddim_mse=0.1"),
            seed,
            success,
            steps: 10,
            failure: None,
            subtasks_done: None,
        };
        // T_exec 1 prefers epoch 5, T_exec 8 epoch 20 (the latest).
        let records = vec![
            ep(1, 5, 0, true),
            ep(1, 5, 1, true),
            ep(1, 20, 0, false),
            ep(1, 20, 1, true),
            ep(8, 5, 0, false),
            ep(8, 5, 1, false),
            ep(8, 20, 0, true),
            ep(8, 20, 1, false),
        ];
        let c = checkpoint_selection(&records);
        assert_eq!(c.len(), 2);
        assert_eq!((c[0].t_exec, c[0].epoch, c[0].latest_epoch), (1, 5, 20));
        assert!((c[0].fraction - 0.25).abs() < 1e-12);
        assert_eq!((c[1].epoch, c[1].fraction), (20, 1.0));
        assert_eq!(median_fraction_by_t_exec(&c), vec![(1, 0.25), (8, 1.0)]);
        // One checkpoint per policy: nothing to analyse.
        assert!(checkpoint_selection(&records[..2]).is_empty());
    }

    #[test]
    fn the_grid_expands_to_every_combination_with_readable_labels() {
        let mut cfg = ExperimentConfig::default();
        cfg.grid.demos = vec![100, 200];
        cfg.grid.t_o = vec![2, 8];
        let arms = cfg.arms();
        assert_eq!(arms.len(), 2 * 2 * 2);
        assert_eq!(arms[0].id(), "pusht-m_markovian_d100_to2_s0");
        assert_eq!(arms[0].label(&cfg.grid), "markovian, 100 demos, T_o=2");
        let mut one = ExperimentConfig::default();
        one.grid.experts = vec![ExpertName::NonMarkovian];
        assert_eq!(one.arms()[0].label(&one.grid), "non_markovian");
        cfg.validate().unwrap();
        cfg.grid.t_o = vec![2, 2];
        let e = cfg.validate().unwrap_err();
        assert!(e.to_string().contains("grid.t_o"), "{e}");
        let mut bad = ExperimentConfig::default();
        bad.non_markovian
            .insert("pusht".into(), Injections::default());
        let e = bad.validate().unwrap_err();
        assert!(e.to_string().contains("pusht"), "{e}");
    }

    #[test]
    fn each_injection_alone_is_a_non_markovian_arm_with_its_own_store() {
        let mut cfg: ExperimentConfig = toml::from_str(
            r#"
            [grid]
            injections = ["all", "sticky", "pauses"]
            [non_markovian.pusht-m]
            pauses = { enabled = false }
            [[expect]]
            injection = "sticky"
            shape = "inverted_u"
            "#,
        )
        .unwrap();
        cfg.validate().unwrap();
        let arms = cfg.arms();
        let ids: Vec<String> = arms.iter().map(Arm::id).collect();
        assert_eq!(
            ids,
            [
                "pusht-m_markovian_d300_to2_s0",
                "pusht-m_non_markovian_d300_to2_s0",
                "pusht-m_non_markovian_only_sticky_d300_to2_s0",
                "pusht-m_non_markovian_only_pauses_d300_to2_s0",
            ]
        );
        assert_eq!(arms[2].store_name(), "pusht-m_non_markovian_only_sticky");
        let labels: Vec<String> = arms.iter().map(|a| a.label(&cfg.grid)).collect();
        assert_eq!(
            labels,
            [
                "markovian",
                "non_markovian, all injections",
                "non_markovian, sticky only",
                "non_markovian, pauses only"
            ]
        );
        let on = |a: &Arm| {
            let expert =
                ExpertName::NonMarkovian.make_with(a.task, &cfg.arm_injections(a).unwrap());
            let c = expert.unwrap().config_json();
            ["latent_plan", "sticky", "alignment", "pauses"].map(|k| c[k]["enabled"] == true)
        };
        // "all" keeps the configured table (pauses off here); "pauses" switches it back on.
        assert_eq!(on(&arms[1]), [true, true, true, false]);
        assert_eq!(on(&arms[2]), [false, true, false, false]);
        assert_eq!(on(&arms[3]), [false, false, false, true]);
        let matching: Vec<bool> = arms.iter().map(|a| a.matches(&cfg.expect[0])).collect();
        assert_eq!(matching, [false, false, true, false]);

        cfg.grid.injections = vec![Injection::Sticky, Injection::Sticky];
        let e = cfg.validate().unwrap_err();
        assert!(e.to_string().contains("twice"), "{e}");
        cfg.grid.injections = vec![Injection::Alignment];
        cfg.grid.tasks = vec![TaskName::Kitchen];
        let e = cfg.validate().unwrap_err();
        assert!(e.to_string().contains("sticky, pauses"), "{e}");
        cfg.grid.tasks = vec![TaskName::PushTM];
        cfg.grid.experts = vec![ExpertName::Markovian];
        let e = cfg.validate().unwrap_err();
        assert!(e.to_string().contains("grid.experts"), "{e}");
    }

    #[test]
    fn noise_settings_are_arms_with_their_own_stores_and_scaled_noise() {
        let mut cfg = ExperimentConfig::default();
        cfg.grid.experts = vec![ExpertName::NonMarkovian];
        cfg.grid.t_o = vec![1];
        cfg.grid.noise = vec![
            NoiseLevel {
                scale: 0.0,
                clean_fraction: 1.0,
            },
            NoiseLevel {
                scale: 0.25,
                clean_fraction: 0.8,
            },
        ];
        cfg.validate().unwrap();
        let arms = cfg.arms();
        assert_eq!(arms.len(), 2);
        assert_eq!(arms[1].id(), "pusht-m_non_markovian_d300_to1_n0.25_a0.8_s0");
        assert_eq!(arms[1].store_name(), "pusht-m_non_markovian_n0.25_a0.8");
        assert_ne!(arms[0].store_name(), arms[1].store_name());
        assert_eq!(arms[1].label(&cfg.grid), "sigma_u=0.25, alpha=0.8");
        // No noise dimension: the folder names of before.
        let plain = ExperimentConfig::default().arms();
        assert_eq!(plain[0].store_name(), "pusht-m_markovian");
        // σ_u scales the base standard deviation; 0 is no noise at all.
        assert_eq!(cfg.grid.noise[0].execution_noise(None), None);
        let base = ExecutionNoise {
            std: vec![0.02, 0.04],
            clean_fraction: 0.0,
        };
        let n = cfg.grid.noise[1].execution_noise(Some(&base)).unwrap();
        assert_eq!((n.std, n.clean_fraction), (vec![0.005, 0.01], 0.8));
        let d = cfg.grid.noise[1].execution_noise(None).unwrap();
        assert_eq!(d.std, vec![0.0025]);
        // Bad settings are named.
        cfg.grid.noise[1].clean_fraction = 1.5;
        let e = cfg.validate().unwrap_err();
        assert!(e.to_string().contains("clean_fraction 1.5"), "{e}");
        cfg.grid.noise[1] = cfg.grid.noise[0];
        let e = cfg.validate().unwrap_err();
        assert!(e.to_string().contains("grid.noise"), "{e}");
    }
}
