//! The paper's Intervention 2, HG-DAgger, with the gating steps found by rule instead of by a
//! human annotator (see `olx::dagger` for the rule).
//!
//! ```text
//! cargo run --release --example hg_dagger -- [PRESET] [--set KEY=VALUE ...]
//! ```
//! `PRESET` names a file of `configs/experiments/hg_dagger/` without `.toml`: `laptop` (the
//! default: Push-T (M), on the `expert_markovianity` laptop preset's policies) or `paper`
//! (FurnitureSimOneLeg at the paper's sizes). The base experiment runs first (or is reused);
//! each (arm, `T_exec`, round) is kept on disk, so a rerun goes on where it stopped. Prints
//! `RESULTS.md`: per arm, each round's curve, peak and shape, and the correction counts.

// Training and inference allocate many short-lived tensors; mimalloc serves them faster than
// the system allocator (as in `olx` and the quick start).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    olx::cli::init_threads();
    let (path, sets) = olx::experiment::preset_args("hg_dagger", std::env::args().skip(1))?;
    let cfg: olx::dagger::DaggerConfig = olx::cli::resolve_config(Some(&path), &sets)?;
    let report = olx::dagger::run_dagger(&cfg)?;
    print!(
        "{}",
        std::fs::read_to_string(cfg.out.join("RESULTS.md")).unwrap_or_default()
    );
    eprintln!(
        "done in {:.1} min ({} rounds run now); results in {}",
        report.total_s / 60.0,
        report.ran.len(),
        cfg.out.display()
    );
    Ok(())
}
