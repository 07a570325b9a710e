//! The paper's hardware table: SinglePillDispense and SlipIntoBaggie (the two simulated ARX-5
//! tasks) with `T_o` ∈ {2, 8, 12} × `T_exec` ∈ {2, 4, 8}, 20 trials per cell, success rates
//! with 95% Wilson intervals.
//!
//! ```text
//! cargo run --release --example bimanual_table -- [PRESET] [--size] [--set KEY=VALUE ...]
//! ```
//! `--size` prints how much the preset runs (demos, training steps, sweep episodes) and how
//! much of it its output folder already holds, and runs nothing.
//! `PRESET` names a file of `configs/experiments/bimanual_table/` without `.toml`: `laptop`
//! (the default: 100 demos per task, small low-dim policies) or `paper` (the paper's data
//! sizes and network). The run writes its tables, plot and `RESULTS.md` into the preset's
//! `out` folder, prints `RESULTS.md` (whose last table has the paper's layout: a row per
//! `T_o`, a column per task and `T_exec`), and resumes where it stopped when run again (see
//! `olx::experiment`).

// Training and inference allocate many short-lived tensors; mimalloc serves them faster than
// the system allocator (as in `olx` and the quick start).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    olx::cli::init_threads();
    olx::experiment::run_preset("bimanual_table", std::env::args().skip(1))?;
    Ok(())
}
