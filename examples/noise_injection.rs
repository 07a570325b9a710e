//! The paper's exploratory noise-injection experiment: non-Markovian scripted demos executed
//! with Gaussian action noise (scale σ_u) in a fraction 1 − α of their episodes, the clean
//! expert action recorded, policies with `T_o = 1`.
//!
//! ```text
//! cargo run --release --example noise_injection -- [PRESET] [--size] [--set KEY=VALUE ...]
//! ```
//! `--size` prints how much the preset runs (demos, training steps, sweep episodes) and how
//! much of it its output folder already holds, and runs nothing.
//! `PRESET` names a file of `configs/experiments/noise_injection/` without `.toml`: `laptop`
//! (the default, Push-T (M) at laptop size) or `paper` (FurnitureSimOneLeg at the paper's
//! sizes, velocities removed from the robot state). The run writes its tables, plot and
//! `RESULTS.md` into the preset's `out` folder, prints `RESULTS.md`, and resumes where it
//! stopped when run again (see `olx::experiment`; the settings are `grid.noise`).

// Training and inference allocate many short-lived tensors; mimalloc serves them faster than
// the system allocator (as in `olx` and the quick start).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    olx::cli::init_threads();
    olx::experiment::run_preset("noise_injection", std::env::args().skip(1))?;
    Ok(())
}
