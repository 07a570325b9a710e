//! Sweeps on a SLURM cluster: `olx sweep --slurm` turns a sweep config into a job array with
//! one task per grid point (policy, checkpoint, `T_exec`) and a merge job that runs after it.
//!
//! Everything lives under `<out>/slurm/`:
//!
//! - `plan.json`: the sweep with its run directories expanded to checkpoints, the grid points
//!   (array task `i` runs point `i`) and the folder the jobs run in;
//! - `points.sbatch` and `merge.sbatch`: the scripts submitted;
//! - `points/<i>/`: point `i` as a one-point sweep (`episodes.csv`, `summary.json`, …);
//! - `logs/`: the jobs' output.
//!
//! A task whose point already has its records (a `summary.json` of the same point) does
//! nothing, and a resubmission puts only the unfinished points in the array, so an interrupted
//! or partly failed sweep is continued by submitting it again. The merge job reads the points'
//! `episodes.csv` in grid order and writes `<out>` exactly as a local `olx sweep` of the same
//! config would (the same `episodes.csv`, tables and plot; [`crate::eval::write_sweep_outputs`]).
//!
//! ```no_run
//! use olx::evaluate::SweepJobConfig;
//! use olx::slurm::{submit, SubmitOptions};
//!
//! let mut cfg: SweepJobConfig = toml::from_str(&std::fs::read_to_string("sweep.toml")?)?;
//! cfg.slurm.partition = Some("cpu".into());
//! let s = submit(&cfg, &SubmitOptions { dry_run: true, wait: false })?;
//! print!("{}", s.points_script);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::eval::{write_sweep_outputs, EvalError, PolicyEntry, SweepConfig, SweepSummary};
use crate::evaluate::{expand_checkpoints, run_sweep, SweepJobConfig, SweepJobError};
use crate::report::{read_episodes_csv, write_atomic};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::process::Command;

/// How the SLURM jobs of a sweep are submitted (the `[slurm]` table of a sweep config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SlurmSettings {
    /// Job name of the array and the merge job (default `"olx-sweep"`).
    pub job_name: String,
    /// Partition (`--partition`); default none: the cluster's default partition.
    pub partition: Option<String>,
    /// Time limit of one task (`--time`; default `"02:00:00"`).
    pub time: String,
    /// Cores per task (`--cpus-per-task`; default 2). The task's rollouts and policy calls
    /// use this many threads unless the sweep sets `threads`.
    pub cpus_per_task: usize,
    /// Memory per task (`--mem`, e.g. `"8G"`); default none: the cluster's default.
    pub mem: Option<String>,
    /// Tasks running at once (the array's `%N`); default none: as many as the cluster allows.
    pub max_parallel: Option<usize>,
    /// Further `#SBATCH` options, one per entry (e.g. `"--account=robots"`, `"--gres=gpu:1"`).
    pub sbatch_options: Vec<String>,
    /// The `olx` binary the jobs run; default: the one submitting. It must be reachable from
    /// the compute nodes (a shared file system).
    pub olx: Option<PathBuf>,
}

impl Default for SlurmSettings {
    fn default() -> Self {
        Self {
            job_name: "olx-sweep".into(),
            partition: None,
            time: "02:00:00".into(),
            cpus_per_task: 2,
            mem: None,
            max_parallel: None,
            sbatch_options: Vec::new(),
            olx: None,
        }
    }
}

/// One grid point: array task `i` evaluates `points[i]` of the plan.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PlanPoint {
    /// Policy name.
    pub policy: String,
    /// The checkpoint folder.
    pub checkpoint: String,
    /// Execution horizon.
    pub t_exec: usize,
}

/// A sweep laid out for a job array (`<out>/slurm/plan.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SlurmPlan {
    /// The sweep job, its run directories expanded to the checkpoints they stand for.
    pub job: SweepJobConfig,
    /// The grid points in the order of a local sweep's records (policy, checkpoint, `T_exec`).
    pub points: Vec<PlanPoint>,
    /// The folder the jobs run in (where the sweep was submitted): relative paths of the
    /// config resolve against it.
    pub workdir: PathBuf,
}

/// What a submission did (or, in a dry run, would do).
#[derive(Debug, Clone, PartialEq)]
pub struct Submission {
    /// `<out>/slurm/plan.json`.
    pub plan_path: PathBuf,
    /// Grid points in all.
    pub n_points: usize,
    /// The points still without records: the array's tasks.
    pub pending: Vec<usize>,
    /// The array script (`points.sbatch`).
    pub points_script: String,
    /// The merge script (`merge.sbatch`).
    pub merge_script: String,
    /// The array's job id, when one was submitted.
    pub array_job: Option<String>,
    /// The merge job's id, when one was submitted (none when every point had its records:
    /// then the merge ran here, into [`Submission::merged`]).
    pub merge_job: Option<String>,
    /// The merged sweep, when the merge ran here or `wait` waited for it.
    pub merged: Option<SweepSummary>,
}

/// Options of [`submit`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SubmitOptions {
    /// Write and submit nothing; return the scripts.
    pub dry_run: bool,
    /// Block until the merge job has ended (`sbatch --wait`) and read its results.
    pub wait: bool,
}

/// Why a SLURM sweep step failed.
#[derive(Debug, thiserror::Error)]
pub enum SlurmError {
    /// The sweep config or its checkpoints are wrong.
    #[error(transparent)]
    Sweep(Box<SweepJobError>),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// `plan.json` could not be parsed.
    #[error("{path} is not a sweep plan: {source}")]
    Plan {
        /// The file.
        path: PathBuf,
        /// The error.
        source: serde_json::Error,
    },
    /// `sbatch` is not installed here.
    #[error("sbatch not found: submit from a machine with SLURM's client (Debian: slurm-client), or use --dry-run to see the scripts")]
    NoSbatch,
    /// `sbatch` refused a script.
    #[error("sbatch {script} failed ({status}): {stderr}")]
    Sbatch {
        /// The script.
        script: PathBuf,
        /// Its exit status.
        status: String,
        /// What it printed on stderr.
        stderr: String,
    },
    /// An array index outside the plan.
    #[error("task index {index} is outside the plan's {n} points (0..{n})")]
    Index {
        /// The index.
        index: usize,
        /// Points in the plan.
        n: usize,
    },
    /// No index given and `SLURM_ARRAY_TASK_ID` unset or not a number.
    #[error("no task index: pass --index or run inside a SLURM array task (SLURM_ARRAY_TASK_ID)")]
    NoIndex,
    /// The merge found points without records.
    #[error("{} of {n} points have no records yet: {missing:?}; submit the sweep again to run them", missing.len())]
    Unfinished {
        /// Their indices.
        missing: Vec<usize>,
        /// Points in the plan.
        n: usize,
    },
    /// A `[slurm]` setting is invalid.
    #[error("slurm.{key}: {why}")]
    Settings {
        /// The setting.
        key: &'static str,
        /// What is wrong.
        why: String,
    },
}

impl From<SweepJobError> for SlurmError {
    fn from(e: SweepJobError) -> Self {
        Self::Sweep(Box::new(e))
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> SlurmError {
    let path = path.to_path_buf();
    move |source| SlurmError::Io { path, source }
}

/// The plan of `cfg`: its run directories expanded (at most `max_checkpoints` each, as
/// [`run_sweep`] does) and its grid points listed, to run from `workdir`.
///
/// Errors: [`SlurmError::Sweep`] for an invalid sweep (no policies, horizons or episodes) or a
/// path that is not a checkpoint, [`SlurmError::Settings`] for zero `cpus_per_task` or
/// `max_parallel`.
pub fn plan_sweep(cfg: &SweepJobConfig, workdir: &Path) -> Result<SlurmPlan, SlurmError> {
    crate::eval::validate_sweep(&cfg.sweep).map_err(SweepJobError::from)?;
    if cfg.slurm.cpus_per_task == 0 {
        return Err(SlurmError::Settings {
            key: "cpus_per_task",
            why: "must be at least 1".into(),
        });
    }
    if cfg.slurm.max_parallel == Some(0) {
        return Err(SlurmError::Settings {
            key: "max_parallel",
            why: "must be at least 1 (or unset)".into(),
        });
    }
    let mut job = cfg.clone();
    let mut points = Vec::new();
    for entry in &mut job.sweep.policies {
        let mut expanded = Vec::new();
        for c in &entry.checkpoints {
            let path = workdir.join(c);
            for p in expand_checkpoints(&path, cfg.max_checkpoints)? {
                // Keep the config's spelling (relative paths stay relative) so the records
                // name checkpoints as a local sweep's do.
                let p = match Path::new(c).is_relative() {
                    true => p.strip_prefix(workdir).unwrap_or(&p).to_path_buf(),
                    false => p,
                };
                expanded.push(p.to_string_lossy().into_owned());
            }
        }
        for ckpt in &expanded {
            for &t_exec in &cfg.sweep.t_exec {
                points.push(PlanPoint {
                    policy: entry.name.clone(),
                    checkpoint: ckpt.clone(),
                    t_exec,
                });
            }
        }
        entry.checkpoints = expanded;
    }
    Ok(SlurmPlan {
        job,
        points,
        workdir: workdir.to_path_buf(),
    })
}

impl SlurmPlan {
    /// `<out>/slurm`, resolved against the plan's folder.
    pub fn slurm_dir(&self) -> PathBuf {
        self.workdir.join(&self.job.out).join("slurm")
    }

    /// The folder of point `index`'s records.
    pub fn point_dir(&self, index: usize) -> PathBuf {
        self.slurm_dir().join("points").join(index.to_string())
    }

    /// Point `index` as a one-point sweep job writing into [`SlurmPlan::point_dir`]. Errors
    /// with [`SlurmError::Index`] outside the plan.
    pub fn point_job(&self, index: usize) -> Result<SweepJobConfig, SlurmError> {
        let p = self.points.get(index).ok_or(SlurmError::Index {
            index,
            n: self.points.len(),
        })?;
        let sweep = &self.job.sweep;
        Ok(SweepJobConfig {
            out: self.point_dir(index),
            max_checkpoints: 1,
            sweep: SweepConfig {
                t_exec: vec![p.t_exec],
                threads: sweep.threads.or(Some(self.job.slurm.cpus_per_task)),
                workers: Some(1),
                print_table: false,
                policies: vec![PolicyEntry {
                    name: p.policy.clone(),
                    checkpoints: vec![p.checkpoint.clone()],
                }],
                ..sweep.clone()
            },
            ..self.job.clone()
        })
    }

    /// Whether point `index` has its records: a `summary.json` of that very point (a point
    /// of an older, different plan does not count) and its `episodes.csv`.
    pub fn is_finished(&self, index: usize) -> bool {
        self.finished_summary(index).is_some()
    }

    fn finished_summary(&self, index: usize) -> Option<SweepSummary> {
        let job = self.point_job(index).ok()?;
        let dir = self.point_dir(index);
        let text = std::fs::read(dir.join("summary.json")).ok()?;
        let summary: SweepSummary = serde_json::from_slice(&text).ok()?;
        (summary.config == job.sweep && dir.join("episodes.csv").is_file()).then_some(summary)
    }

    /// The points without records, in order.
    pub fn pending(&self) -> Vec<usize> {
        (0..self.points.len())
            .filter(|&i| !self.is_finished(i))
            .collect()
    }

    /// Reads a plan written by [`submit`]. Errors with [`SlurmError::Io`] or
    /// [`SlurmError::Plan`].
    pub fn load(path: &Path) -> Result<Self, SlurmError> {
        let text = std::fs::read(path).map_err(io(path))?;
        serde_json::from_slice(&text).map_err(|source| SlurmError::Plan {
            path: path.to_path_buf(),
            source,
        })
    }
}

/// A SLURM array spec of `indices` (ascending): ranges joined by commas, e.g. `0-3,7,9-10`,
/// with `%max_parallel` appended when set.
pub fn array_spec(indices: &[usize], max_parallel: Option<usize>) -> String {
    let mut parts = Vec::new();
    let mut i = 0;
    while i < indices.len() {
        let start = indices[i];
        let mut end = start;
        while i + 1 < indices.len() && indices[i + 1] == end + 1 {
            i += 1;
            end = indices[i];
        }
        parts.push(if end == start {
            start.to_string()
        } else {
            format!("{start}-{end}")
        });
        i += 1;
    }
    let mut spec = parts.join(",");
    if let Some(n) = max_parallel {
        spec.push_str(&format!("%{n}"));
    }
    spec
}

/// `s` quoted for a POSIX shell.
fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

fn sbatch_header(s: &SlurmSettings, name: &str, output: &Path) -> String {
    let mut h = format!(
        "#!/bin/bash\n#SBATCH --job-name={name}\n#SBATCH --output={}\n",
        output.display()
    );
    if let Some(p) = &s.partition {
        h.push_str(&format!("#SBATCH --partition={p}\n"));
    }
    if let Some(m) = &s.mem {
        h.push_str(&format!("#SBATCH --mem={m}\n"));
    }
    for o in &s.sbatch_options {
        h.push_str(&format!("#SBATCH {o}\n"));
    }
    h
}

/// The array script of `plan` for the points `pending` and the merge script, running
/// `olx`.
pub fn render_scripts(plan: &SlurmPlan, pending: &[usize], olx: &Path) -> (String, String) {
    let s = &plan.job.slurm;
    let dir = plan.slurm_dir();
    let plan_path = dir.join("plan.json");
    let olx = shell_quote(&olx.to_string_lossy());
    let cd = format!("cd {}\n", shell_quote(&plan.workdir.to_string_lossy()));
    let mut points = format!(
        "{}#SBATCH --array={}\n#SBATCH --cpus-per-task={}\n#SBATCH --time={}\n",
        sbatch_header(s, &s.job_name, &dir.join("logs/point_%a_job%A.out")),
        array_spec(pending, s.max_parallel),
        s.cpus_per_task,
        s.time,
    );
    points.push_str(&format!(
        "# {} of {} sweep points; task i evaluates point i of plan.json into points/i/.\n\
         set -euo pipefail\n{cd}exec {olx} sweep-point --plan {} --index \"$SLURM_ARRAY_TASK_ID\"\n",
        pending.len(),
        plan.points.len(),
        shell_quote(&plan_path.to_string_lossy()),
    ));
    let mut merge = format!(
        "{}#SBATCH --cpus-per-task=1\n#SBATCH --time=00:30:00\n",
        sbatch_header(
            s,
            &format!("{}-merge", s.job_name),
            &dir.join("logs/merge_job%j.out")
        ),
    );
    merge.push_str(&format!(
        "# Puts the points' records together into {}.\nset -euo pipefail\n{cd}exec {olx} sweep-merge --plan {}\n",
        plan.job.out.display(),
        shell_quote(&plan_path.to_string_lossy()),
    ));
    (points, merge)
}

fn sbatch(script: &Path, args: &[String]) -> Result<String, SlurmError> {
    let out = Command::new("sbatch")
        .arg("--parsable")
        .args(args)
        .arg(script)
        .output()
        .map_err(|e| match e.kind() {
            std::io::ErrorKind::NotFound => SlurmError::NoSbatch,
            _ => SlurmError::Io {
                path: "sbatch".into(),
                source: e,
            },
        })?;
    if !out.status.success() {
        return Err(SlurmError::Sbatch {
            script: script.to_path_buf(),
            status: out.status.to_string(),
            stderr: String::from_utf8_lossy(&out.stderr).trim().to_string(),
        });
    }
    // `--parsable` prints `jobid` or `jobid;cluster`; with `--wait`, sbatch may print more
    // lines after it.
    let stdout = String::from_utf8_lossy(&out.stdout);
    let first = stdout.lines().next().unwrap_or_default();
    Ok(first
        .split(';')
        .next()
        .unwrap_or_default()
        .trim()
        .to_string())
}

/// Submits `cfg` as a SLURM job array and a merge job (see the module docs), from the current
/// folder. Only the points without records are submitted; when none is left the merge runs
/// here at once. With `dry_run`, nothing is written or submitted and the scripts are returned.
///
/// Errors: those of [`plan_sweep`], [`SlurmError::NoSbatch`] and [`SlurmError::Sbatch`] when
/// submitting fails, [`SlurmError::Io`] when the plan or scripts cannot be written, and with
/// `wait`, those of [`merge`] when the merge job failed.
pub fn submit(cfg: &SweepJobConfig, opts: &SubmitOptions) -> Result<Submission, SlurmError> {
    let workdir = std::env::current_dir().map_err(io(Path::new(".")))?;
    let plan = plan_sweep(cfg, &workdir)?;
    let olx = match &cfg.slurm.olx {
        Some(p) => workdir.join(p),
        None => std::env::current_exe().map_err(io(Path::new("olx")))?,
    };
    let pending = plan.pending();
    let (points_script, merge_script) = render_scripts(&plan, &pending, &olx);
    let dir = plan.slurm_dir();
    let plan_path = dir.join("plan.json");
    let mut s = Submission {
        plan_path: plan_path.clone(),
        n_points: plan.points.len(),
        pending: pending.clone(),
        points_script,
        merge_script,
        array_job: None,
        merge_job: None,
        merged: None,
    };
    if opts.dry_run {
        return Ok(s);
    }
    let logs = dir.join("logs");
    std::fs::create_dir_all(&logs).map_err(io(&logs))?;
    let json = serde_json::to_vec_pretty(&plan).expect("a plan serializes");
    write_atomic(&plan_path, &json).map_err(io(&plan_path))?;
    if pending.is_empty() {
        s.merged = Some(merge(&plan_path)?);
        return Ok(s);
    }
    let points_path = dir.join("points.sbatch");
    let merge_path = dir.join("merge.sbatch");
    write_atomic(&points_path, s.points_script.as_bytes()).map_err(io(&points_path))?;
    write_atomic(&merge_path, s.merge_script.as_bytes()).map_err(io(&merge_path))?;
    let array = sbatch(&points_path, &[])?;
    // A failed task leaves the merge's dependency unsatisfiable: cancel the merge then,
    // rather than leave it pending (and `--wait` waiting) for ever.
    let mut args = vec![
        format!("--dependency=afterok:{array}"),
        "--kill-on-invalid-dep=yes".to_string(),
    ];
    if opts.wait {
        args.push("--wait".into());
    }
    s.array_job = Some(array);
    let merge_job = sbatch(&merge_path, &args);
    s.merge_job = Some(merge_job?);
    if opts.wait {
        s.merged = Some(merged_summary(&plan)?);
    }
    Ok(s)
}

/// What [`run_point`] did.
#[derive(Debug, Clone, PartialEq)]
pub enum PointRun {
    /// The point was evaluated now.
    Ran(Box<SweepSummary>),
    /// The point already had its records; nothing ran.
    AlreadyDone,
}

/// Evaluates point `index` of the plan at `plan_path` (`None`: the `SLURM_ARRAY_TASK_ID` of
/// the array task this runs in) into its folder, unless it has its records already.
///
/// Errors: [`SlurmError::NoIndex`], [`SlurmError::Index`], those of [`SlurmPlan::load`], and
/// the sweep's ([`SlurmError::Sweep`]).
pub fn run_point(plan_path: &Path, index: Option<usize>) -> Result<PointRun, SlurmError> {
    let index = match index {
        Some(i) => i,
        None => std::env::var("SLURM_ARRAY_TASK_ID")
            .ok()
            .and_then(|v| v.trim().parse().ok())
            .ok_or(SlurmError::NoIndex)?,
    };
    let plan = SlurmPlan::load(plan_path)?;
    let job = plan.point_job(index)?;
    if plan.is_finished(index) {
        return Ok(PointRun::AlreadyDone);
    }
    Ok(PointRun::Ran(Box::new(run_sweep(&job)?)))
}

/// Puts the records of every point of the plan at `plan_path` together, in grid order, and
/// writes the sweep's files into its `out` ([`write_sweep_outputs`]); the summary's
/// `elapsed_s` is the points' time added up.
///
/// Errors: [`SlurmError::Unfinished`] naming the points without records (nothing is written),
/// those of [`SlurmPlan::load`], [`SlurmError::Io`] for an unreadable `episodes.csv`, and
/// [`SlurmError::Sweep`] when writing the files fails.
pub fn merge(plan_path: &Path) -> Result<SweepSummary, SlurmError> {
    merged_summary(&SlurmPlan::load(plan_path)?)
}

fn merged_summary(plan: &SlurmPlan) -> Result<SweepSummary, SlurmError> {
    let mut records = Vec::new();
    let mut elapsed_s = 0.0;
    let mut missing = Vec::new();
    for i in 0..plan.points.len() {
        match plan.finished_summary(i) {
            Some(s) => {
                let csv = plan.point_dir(i).join("episodes.csv");
                records.extend(read_episodes_csv(&csv).map_err(io(&csv))?);
                elapsed_s += s.elapsed_s;
            }
            None => missing.push(i),
        }
    }
    if !missing.is_empty() {
        return Err(SlurmError::Unfinished {
            missing,
            n: plan.points.len(),
        });
    }
    let out = plan.workdir.join(&plan.job.out);
    write_sweep_outputs(&plan.job.sweep, &out, records, elapsed_s)
        .map_err(|e: EvalError| SweepJobError::from(e).into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_specs_compress_runs_of_indices() {
        assert_eq!(array_spec(&[0, 1, 2, 3], None), "0-3");
        assert_eq!(array_spec(&[0, 1, 2, 3, 7, 9, 10], Some(4)), "0-3,7,9-10%4");
        assert_eq!(array_spec(&[5], None), "5");
    }

    #[test]
    fn shell_quoting_survives_quotes_and_spaces() {
        assert_eq!(shell_quote("a b"), "'a b'");
        assert_eq!(shell_quote("it's"), r"'it'\''s'");
    }
}
