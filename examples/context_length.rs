//! The paper's "Long Context Provides an Alternative to Action Chunking": policies with longer
//! context lengths `T_o` (double encoder, cross-attention U-Net) on non-Markovian demos, swept
//! over `T_exec`.
//!
//! ```text
//! cargo run --release --example context_length -- [PRESET] [--size] [--set KEY=VALUE ...]
//! ```
//! `--size` prints how much the preset runs (demos, training steps, sweep episodes) and how
//! much of it its output folder already holds, and runs nothing.
//! `PRESET` names a file of `configs/experiments/context_length/` without `.toml`: `laptop` (the
//! default, Push-T (M) at laptop size), `paper` (FurnitureSimOneLeg at the paper's sizes, 200
//! and 1000 demos) or `paper-pusht-d`, `paper-gear-insertion`, `paper-kitchen` (the paper's
//! ablation on the other scenes, each with the architecture the paper used there). The
//! run writes its tables, plot and `RESULTS.md` into the preset's `out` folder, prints
//! `RESULTS.md`, and resumes where it stopped when run again (see `olx::experiment`).

// Training and inference allocate many short-lived tensors; mimalloc serves them faster than
// the system allocator (as in `olx` and the quick start).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    olx::cli::init_threads();
    olx::experiment::run_preset("context_length", std::env::args().skip(1))?;
    Ok(())
}
