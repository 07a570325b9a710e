//! Experiment 1 of the paper: policies trained on Markovian vs non-Markovian scripted-expert
//! demos, `T_o = 2`, swept over `T_exec` (the paper's "Policies Trained on Markovian Expert
//! Demonstrations Exhibit Optimal Execution Horizon 1").
//!
//! ```text
//! cargo run --release --example expert_markovianity -- [PRESET] [--size] [--set KEY=VALUE ...]
//! ```
//! `--size` prints how much the preset runs (demos, training steps, sweep episodes) and how
//! much of it its output folder already holds, and runs nothing.
//! `PRESET` names a file of `configs/experiments/expert_markovianity/` without `.toml`:
//! `laptop` (the default: Push-T (M), about half an hour on 2 cores) or `paper-<task>` for
//! `pusht-m`, `gear-insertion`, `furniture-one-leg`, `kitchen` (the paper's sizes), and
//! `laptop-injections` / `paper-furniture-one-leg-injections`: one non-Markovian arm per
//! injection switched on alone (`grid.injections`), to see which one a `T_o = 2` policy
//! cannot imitate. `--set`
//! overrides any key of the experiment config, e.g. `--set sweep.episodes=20`. The run writes
//! its tables, plot and `RESULTS.md` into the preset's `out` folder and prints `RESULTS.md`;
//! run it again after an interruption and it picks up where it stopped.

// Training and inference allocate many short-lived tensors; mimalloc serves them faster than
// the system allocator (as in `olx` and the quick start).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    olx::cli::init_threads();
    olx::experiment::run_preset("expert_markovianity", std::env::args().skip(1))?;
    Ok(())
}
