//! The paper's checkpoint-selection analysis: which training epoch wins at each `T_exec`, as a
//! fraction of the latest evaluated epoch, from the records of any sweep or experiment that
//! evaluated several checkpoints per policy (e.g. a `paper` preset, or an experiment run with
//! `--set max_checkpoints=3`).
//!
//! ```text
//! cargo run --release --example checkpoint_selection -- RESULTS_DIR_OR_EPISODES_CSV
//! ```
//! Prints every point's choice and the median fraction per `T_exec`, and writes
//! `checkpoint_selection.csv` next to the records. The paper's finding: shorter `T_exec`
//! prefer earlier checkpoints.

use olx::experiment::{
    checkpoint_selection, median_fraction_by_t_exec, write_checkpoint_selection_csv,
};
use olx::report::read_episodes_csv;
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let input = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .ok_or("usage: checkpoint_selection RESULTS_DIR_OR_EPISODES_CSV")?;
    let csv = if input.is_dir() {
        input.join("episodes.csv")
    } else {
        input
    };
    let records = read_episodes_csv(&csv).map_err(|e| format!("{}: {e}", csv.display()))?;
    let choices = checkpoint_selection(&records);
    if choices.is_empty() {
        return Err(format!(
            "{}: no policy has two or more evaluated checkpoints with epochs in their names",
            csv.display()
        )
        .into());
    }
    println!("policy, T_o, T_exec: best epoch / latest epoch");
    for c in &choices {
        println!(
            "{}, {}, {}: {} / {} = {:.2}",
            c.policy, c.t_o, c.t_exec, c.epoch, c.latest_epoch, c.fraction
        );
    }
    println!("\nT_exec  median fraction");
    for (t, m) in median_fraction_by_t_exec(&choices) {
        println!("{t:>6}  {m:.2}");
    }
    let out = csv.with_file_name("checkpoint_selection.csv");
    write_checkpoint_selection_csv(&out, &choices)?;
    eprintln!("wrote {}", out.display());
    Ok(())
}
