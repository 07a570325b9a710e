//! Success rate of the Markovian Push-T expert on both variants.
//!
//! `cargo run --release --example pusht_expert -- [episodes] [first_seed]` (default 200 seeded
//! resets from seed 0). Prints, per variant, the success rate with its 95% Wilson interval and
//! the mean episode length in control steps (10 Hz).

use olx_core::stats::SuccessRate;
use olx_experts::pusht::MarkovianPushExpert;
use olx_experts::rollout::run_episode;
use olx_tasks::pusht::{PushT, PushTConfig, Variant};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let n: u64 = match args.get(1) {
        Some(s) => s.parse().map_err(|e| format!("episodes {s:?}: {e}"))?,
        None => 200,
    };
    let first: u64 = match args.get(2) {
        Some(s) => s.parse().map_err(|e| format!("first seed {s:?}: {e}"))?,
        None => 0,
    };
    for variant in [Variant::M, Variant::D] {
        let mut env = PushT::new(variant)?;
        let mut expert = MarkovianPushExpert::new(PushTConfig::of(variant));
        let (mut outcomes, mut steps, mut success_steps) = (Vec::new(), 0usize, 0usize);
        for seed in first..first + n {
            let ep = run_episode(&mut env, &mut expert, seed)?;
            steps += ep.outcome.steps;
            if ep.outcome.success {
                success_steps += ep.outcome.steps;
            }
            outcomes.push(ep.outcome.success);
        }
        let rate = SuccessRate::from_outcomes(outcomes);
        println!(
            "PushT-{variant:?}: success {rate}; mean episode length {:.1} steps ({:.1} over successes)",
            steps as f64 / n.max(1) as f64,
            success_steps as f64 / rate.successes.max(1) as f64
        );
    }
    Ok(())
}
