//! Success rate of the Markovian and the non-Markovian Push-T experts on both variants.
//!
//! `cargo run --release --example pusht_expert -- [episodes] [first_seed]` (default 200 seeded
//! resets from seed 0). Prints, per expert and variant, the success rate with its 95% Wilson
//! interval and the mean episode length in control steps (10 Hz). The non-Markovian expert
//! runs with every injection on ([`NonMarkovianConfig::default`]) and draws its latent
//! variables from each episode's seed.

use olx_core::stats::SuccessRate;
use olx_experts::pusht::{MarkovianPushExpert, NonMarkovianConfig, NonMarkovianPushExpert};
use olx_experts::rollout::run_episode;
use olx_experts::Expert;
use olx_tasks::pusht::{PushT, PushTConfig, Variant};

/// Runs `expert` on seeds `first..first + n` and prints one summary line.
fn report(
    name: &str,
    variant: Variant,
    expert: &mut dyn Expert,
    first: u64,
    n: u64,
) -> Result<(), Box<dyn std::error::Error>> {
    let mut env = PushT::new(variant)?;
    let (mut outcomes, mut steps, mut success_steps) = (Vec::new(), 0usize, 0usize);
    for seed in first..first + n {
        let ep = run_episode(&mut env, expert, seed)?;
        steps += ep.outcome.steps;
        if ep.outcome.success {
            success_steps += ep.outcome.steps;
        }
        outcomes.push(ep.outcome.success);
    }
    let rate = SuccessRate::from_outcomes(outcomes);
    println!(
        "PushT-{variant:?} {name}: success {rate}; mean episode length {:.1} steps ({:.1} over successes)",
        steps as f64 / n.max(1) as f64,
        success_steps as f64 / rate.successes.max(1) as f64
    );
    Ok(())
}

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
        let mut markovian = MarkovianPushExpert::new(PushTConfig::of(variant));
        report("Markovian", variant, &mut markovian, first, n)?;
        let mut nm =
            NonMarkovianPushExpert::new(PushTConfig::of(variant), NonMarkovianConfig::default())?;
        report("non-Markovian", variant, &mut nm, first, n)?;
    }
    Ok(())
}
