//! How much an experiment runs, counted from its config before anything runs: the demos to
//! generate, the training steps, the sweep points and episodes, and upper bounds on the
//! environment steps and denoiser passes of the sweeps; and how much of it the output
//! folder already holds (an interrupted run goes on from there).
//!
//! ```
//! use olx::experiment::{size::experiment_size, ExperimentConfig};
//!
//! let cfg: ExperimentConfig = toml::from_str(r#"
//!     out = "results/size-example"
//!     [grid]
//!     experts = ["markovian", "non_markovian"]
//!     t_o = [2, 8]
//!     [train]
//!     steps = 1000
//!     [sweep]
//!     t_exec = [1, 8]
//!     episodes = 10
//! "#)?;
//! let size = experiment_size(&cfg)?;
//! assert_eq!(size.arms, 4);
//! assert_eq!(size.train_steps(), Some(4000));
//! assert_eq!(size.episodes, 4 * 2 * 10);
//! println!("{size}");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use super::{
    demo_stores, point_dir, run_dir, store_path, Arm, ExperimentConfig, ExperimentError, RUN_REPORT,
};
use crate::catalog::TaskName;
use olx_core::env::Env;
use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

/// One demo store an experiment generates.
#[derive(Debug, Clone, PartialEq)]
pub struct StoreSize {
    /// The store's name (`demos/<name>.zarr`).
    pub name: String,
    /// Successful episodes it holds (the most any arm trains on).
    pub episodes: usize,
    /// Whether the output folder already has the store.
    pub on_disk: bool,
}

/// What an experiment runs (see the module docs). The sweep bounds assume every episode runs
/// to its time limit; episodes that succeed end sooner.
#[derive(Debug, Clone, PartialEq)]
pub struct ExperimentSize {
    /// The experiment's name.
    pub name: String,
    /// Trained policies.
    pub arms: usize,
    /// The demo stores.
    pub stores: Vec<StoreSize>,
    /// Optimizer steps per arm when `train.steps` sets them (otherwise the epochs decide, and
    /// the steps depend on the demos' length).
    pub steps_per_arm: Option<u64>,
    /// Epochs per arm when `train.steps` is unset.
    pub epochs_per_arm: usize,
    /// Windows per optimizer step.
    pub batch_size: usize,
    /// Checkpoints swept per arm.
    pub checkpoints_per_arm: usize,
    /// Sweep points: arms × `T_exec` values (each point sweeps the arm's checkpoints).
    pub points: usize,
    /// Evaluation episodes: points × checkpoints × episodes per point.
    pub episodes: usize,
    /// At most this many environment steps in the sweeps.
    pub max_env_steps: u64,
    /// At most this many action chunks predicted in the sweeps (one per `T_exec` steps per
    /// episode).
    pub max_chunks: u64,
    /// Denoiser passes per chunk (`train.train.num_inference_steps`).
    pub denoiser_passes_per_chunk: usize,
    /// Arms whose run has finished (`runs/<arm>/train.json`; a run of other settings is
    /// still trained anew).
    pub arms_finished: usize,
    /// Arms without a finished run of their own whose run has finished in a
    /// `reuse_runs_from` folder (taken when its settings and demos match).
    pub arms_elsewhere: usize,
    /// Points whose `summary.json` is written (one of other settings is still redone).
    pub points_finished: usize,
}

impl ExperimentSize {
    /// Optimizer steps over all arms, when `train.steps` sets them.
    pub fn train_steps(&self) -> Option<u64> {
        self.steps_per_arm.map(|s| s * self.arms as u64)
    }

    /// Denoiser passes over all sweeps, at most.
    pub fn max_denoiser_passes(&self) -> u64 {
        self.max_chunks * self.denoiser_passes_per_chunk as u64
    }
}

/// Counts what `cfg` runs and what its output folder already holds. Reads nothing but the
/// markers of finished stages. Errors: [`ExperimentError::InvalidConfig`] for a bad grid, and
/// [`ExperimentError::InvalidConfig`] on `sweep.max_steps` when a task's environment cannot
/// be made to read its time limit.
pub fn experiment_size(cfg: &ExperimentConfig) -> Result<ExperimentSize, ExperimentError> {
    cfg.validate()?;
    let arms = cfg.arms();
    let stores = demo_stores(&arms)
        .into_iter()
        .map(|(name, (_, episodes))| StoreSize {
            on_disk: store_path(&cfg.out, &name).exists(),
            name,
            episodes,
        })
        .collect();
    // Each task's time limit: the sweep's, else the task's own.
    let mut limits: BTreeMap<TaskName, usize> = BTreeMap::new();
    for &task in &cfg.grid.tasks {
        let limit = match cfg.sweep.max_steps {
            Some(l) => l,
            None => {
                task.make_env()
                    .map_err(|e| ExperimentError::InvalidConfig {
                        field: "sweep.max_steps",
                        reason: format!("unset, and the {task} environment to read it from: {e}"),
                    })?
                    .spec()
                    .max_steps
            }
        };
        limits.insert(task, limit);
    }
    let per_point = cfg.max_checkpoints.max(1) * cfg.sweep.episodes;
    let (mut max_env_steps, mut max_chunks) = (0u64, 0u64);
    for a in &arms {
        let steps = limits[&a.task] as u64;
        for &t_exec in &cfg.sweep.t_exec {
            max_env_steps += steps * per_point as u64;
            max_chunks += steps.div_ceil(t_exec.max(1) as u64) * per_point as u64;
        }
    }
    let finished_in = |out: &Path, a: &Arm| run_dir(out, &a.id()).join(RUN_REPORT).is_file();
    let finished = |a: &Arm| finished_in(&cfg.out, a);
    let elsewhere = |a: &Arm| !finished(a) && cfg.reuse_runs_from.iter().any(|o| finished_in(o, a));
    let points_finished = arms
        .iter()
        .flat_map(|a| {
            cfg.sweep
                .t_exec
                .iter()
                .map(move |&t| point_dir(&cfg.out, a, t))
        })
        .filter(|d| d.join("summary.json").is_file())
        .count();
    let points = arms.len() * cfg.sweep.t_exec.len();
    Ok(ExperimentSize {
        name: cfg.name.clone(),
        arms: arms.len(),
        stores,
        steps_per_arm: cfg.train.steps,
        epochs_per_arm: cfg.train.train.num_epochs,
        batch_size: cfg.train.train.batch_size,
        checkpoints_per_arm: cfg.max_checkpoints.max(1),
        points,
        episodes: points * per_point,
        max_env_steps,
        max_chunks,
        denoiser_passes_per_chunk: cfg.train.train.num_inference_steps,
        arms_finished: arms.iter().filter(|a| finished(a)).count(),
        arms_elsewhere: arms.iter().filter(|a| elsewhere(a)).count(),
        points_finished,
    })
}

/// `12 345 678`: thousands apart, as the README writes them.
fn grouped(n: u64) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i) % 3 == 0 {
            out.push(' ');
        }
        out.push(c);
    }
    out
}

impl fmt::Display for ExperimentSize {
    /// A few lines: demos, training, sweeps and what is already on disk.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "{}: {} arms", self.name, self.arms)?;
        let demos: usize = self.stores.iter().map(|s| s.episodes).sum();
        writeln!(
            f,
            "  demos:    {} store{}, {} episodes ({} on disk)",
            self.stores.len(),
            if self.stores.len() == 1 { "" } else { "s" },
            grouped(demos as u64),
            self.stores.iter().filter(|s| s.on_disk).count()
        )?;
        let done = if self.arms_elsewhere > 0 {
            format!(
                "{} arms finished, {} more in reuse_runs_from",
                self.arms_finished, self.arms_elsewhere
            )
        } else {
            format!("{} arms finished", self.arms_finished)
        };
        match self.train_steps() {
            Some(total) => writeln!(
                f,
                "  training: {} arms x {} steps of batch {} = {} steps ({done})",
                self.arms,
                grouped(self.steps_per_arm.unwrap_or(0)),
                self.batch_size,
                grouped(total),
            )?,
            None => writeln!(
                f,
                "  training: {} arms x {} epochs of batch {} (steps depend on the demos; {done})",
                self.arms, self.epochs_per_arm, self.batch_size
            )?,
        }
        writeln!(
            f,
            "  sweeps:   {} points x {} checkpoint{} = {} episodes ({} points finished)",
            self.points,
            self.checkpoints_per_arm,
            if self.checkpoints_per_arm == 1 {
                ""
            } else {
                "s"
            },
            grouped(self.episodes as u64),
            self.points_finished
        )?;
        write!(
            f,
            "            at most {} environment steps and {} chunks ({} denoiser passes)",
            grouped(self.max_env_steps),
            grouped(self.max_chunks),
            grouped(self.max_denoiser_passes())
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(toml_text: &str) -> ExperimentConfig {
        toml::from_str(toml_text).unwrap()
    }

    #[test]
    fn counts_arms_stores_steps_and_episodes() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = config(&format!(
            r#"
            out = "{}"
            max_checkpoints = 2
            [grid]
            experts = ["markovian", "non_markovian"]
            demos = [100, 200]
            t_o = [2, 8]
            [train]
            steps = 500
            [sweep]
            t_exec = [1, 4, 15]
            episodes = 3
            max_steps = 30
            "#,
            dir.path().display()
        ));
        let s = experiment_size(&cfg).unwrap();
        assert_eq!(s.arms, 8);
        // One store per expert, as large as its largest arm.
        assert_eq!(s.stores.len(), 2);
        assert!(s.stores.iter().all(|st| st.episodes == 200 && !st.on_disk));
        assert_eq!(s.train_steps(), Some(4000));
        assert_eq!(s.points, 24);
        assert_eq!(s.episodes, 24 * 2 * 3);
        assert_eq!(s.max_env_steps, 8 * 3 * 2 * 3 * 30);
        // ceil(30 / 1) + ceil(30 / 4) + ceil(30 / 15) chunks per episode.
        assert_eq!(s.max_chunks, 8 * 2 * 3 * (30 + 8 + 2));
        assert_eq!(
            s.max_denoiser_passes(),
            s.max_chunks * cfg.train.train.num_inference_steps as u64
        );
        assert_eq!((s.arms_finished, s.points_finished), (0, 0));
        let text = s.to_string();
        assert!(text.contains("8 arms x 500 steps"), "{text}");
        assert!(text.contains("144 episodes"), "{text}");
    }

    #[test]
    fn finished_stages_on_disk_are_counted() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = config(&format!(
            r#"
            out = "{}"
            [grid]
            experts = ["markovian"]
            t_o = [2, 8]
            [sweep]
            t_exec = [1, 2]
            max_steps = 10
            "#,
            dir.path().display()
        ));
        // Without `train.steps` (the quick start's default sets them) the epochs decide.
        let mut cfg = cfg;
        cfg.train.steps = None;
        let arms = cfg.arms();
        let run = dir.path().join("runs").join(arms[1].id());
        std::fs::create_dir_all(&run).unwrap();
        std::fs::write(run.join("train.json"), "{}").unwrap();
        let point = point_dir(dir.path(), &arms[0], 2);
        std::fs::create_dir_all(&point).unwrap();
        std::fs::write(point.join("summary.json"), "{}").unwrap();
        std::fs::create_dir_all(dir.path().join("demos/pusht-m_markovian.zarr")).unwrap();
        let other = tempfile::tempdir().unwrap();
        for a in &arms {
            let run = other.path().join("runs").join(a.id());
            std::fs::create_dir_all(&run).unwrap();
            std::fs::write(run.join("train.json"), "{}").unwrap();
        }
        cfg.reuse_runs_from = vec![other.path().to_path_buf()];
        let s = experiment_size(&cfg).unwrap();
        assert_eq!((s.arms_finished, s.points_finished), (1, 1));
        // The arm finished here is not counted again.
        assert_eq!(s.arms_elsewhere, 1);
        assert!(s.to_string().contains("1 more in reuse_runs_from"), "{s}");
        assert!(s.stores[0].on_disk);
        assert_eq!(s.train_steps(), None);
        assert!(s.to_string().contains("epochs"), "{s}");
    }

    #[test]
    fn a_bad_grid_is_refused() {
        let cfg = config("[grid]\nt_o = []\n");
        assert!(matches!(
            experiment_size(&cfg),
            Err(ExperimentError::InvalidConfig { .. })
        ));
    }

    #[test]
    fn thousands_are_grouped() {
        assert_eq!(grouped(7), "7");
        assert_eq!(grouped(1000), "1 000");
        assert_eq!(grouped(300_000), "300 000");
        assert_eq!(grouped(12_345_678), "12 345 678");
    }
}
