//! The paper's Intervention 1: the success-horizon curve at several dataset sizes,
//! Markovian and non-Markovian scripted demos.
//!
//! ```text
//! cargo run --release --example data_scale -- [PRESET] [--size] [--set KEY=VALUE ...]
//! ```
//! `--size` prints how much the preset runs (demos, training steps, sweep episodes) and how
//! much of it its output folder already holds, and runs nothing.
//! `PRESET` names a file of `configs/experiments/data_scale/` without `.toml`: `laptop` (the
//! default, Push-T (M) at laptop size) or `paper` (FurnitureSimOneLeg at the paper's sizes). The
//! run writes its tables, plot and `RESULTS.md` into the preset's `out` folder, prints
//! `RESULTS.md`, and resumes where it stopped when run again (see `olx::experiment`).

// Training and inference allocate many short-lived tensors; mimalloc serves them faster than
// the system allocator (as in `olx` and the quick start).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    olx::cli::init_threads();
    olx::experiment::run_preset("data_scale", std::env::args().skip(1))?;
    Ok(())
}
