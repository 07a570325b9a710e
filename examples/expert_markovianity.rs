//! Experiment 1 of the paper: policies trained on Markovian vs non-Markovian scripted-expert
//! demos, `T_o = 2`, swept over `T_exec` (the paper's Section 4.1 and Figures 3–4).
//!
//! ```text
//! cargo run --release --example expert_markovianity -- [PRESET] [--set KEY=VALUE ...]
//! ```
//! `PRESET` names a file of `configs/experiments/expert_markovianity/` without `.toml`:
//! `laptop` (the default: Push-T (M), about half an hour on 2 cores) or `paper-<task>` for
//! `pusht-m`, `gear-insertion`, `furniture-one-leg`, `kitchen` (the paper's sizes). `--set`
//! overrides any key of the experiment config, e.g. `--set sweep.episodes=20`. The run writes
//! its tables, plot and `RESULTS.md` into the preset's `out` folder and prints `RESULTS.md`;
//! run it again after an interruption and it picks up where it stopped.

use olx::cli::{init_threads, resolve_config};
use olx::experiment::{results_markdown, run_experiment, ExperimentConfig};
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    init_threads();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut preset = "laptop".to_string();
    let mut sets = Vec::new();
    let mut it = args.into_iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--set" => sets.push(it.next().ok_or("--set needs KEY=VALUE")?),
            _ if a.starts_with("--set=") => sets.push(a["--set=".len()..].to_string()),
            _ => preset = a,
        }
    }
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("configs/experiments/expert_markovianity")
        .join(format!("{preset}.toml"));
    if !path.is_file() {
        return Err(format!("no preset {preset:?} ({} does not exist)", path.display()).into());
    }
    let cfg: ExperimentConfig = resolve_config(Some(&path), &sets)?;
    let report = run_experiment(&cfg)?;
    print!("{}", results_markdown(&cfg, &report.arms));
    eprintln!(
        "done in {:.1} min; results in {}",
        report.total_s / 60.0,
        cfg.out.display()
    );
    Ok(())
}
