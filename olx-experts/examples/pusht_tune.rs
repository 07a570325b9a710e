//! Quick success-rate check of the Push-T expert: `cargo run -p olx-experts --example
//! pusht_tune -- <M|D> <episodes> [first_seed] [verbose]`.

use olx_core::stats::SuccessRate;
use olx_experts::pusht::MarkovianPushExpert;
use olx_experts::rollout::run_episode;
use olx_tasks::pusht::{PushT, PushTConfig, Variant};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let variant = if args.get(1).map(String::as_str) == Some("D") {
        Variant::D
    } else {
        Variant::M
    };
    let n: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(20);
    let first: u64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(0);
    let verbose = args.len() > 4;
    let mut env = PushT::new(variant)?;
    let mut expert = MarkovianPushExpert::new(PushTConfig::of(variant));
    let mut outcomes = Vec::new();
    let mut steps = 0;
    for seed in first..first + n {
        let ep = run_episode(&mut env, &mut expert, seed)?;
        if verbose || !ep.outcome.success {
            let last = ep.observations.last().unwrap();
            println!(
                "seed {seed}: success {} steps {} failure {:?} final T {:?} pusher {:?}",
                ep.outcome.success,
                ep.outcome.steps,
                ep.outcome.failure,
                last.privileged,
                &last.proprio[..2]
            );
        }
        steps += ep.outcome.steps;
        outcomes.push(ep.outcome.success);
    }
    let r = SuccessRate::from_outcomes(outcomes);
    println!(
        "{variant:?}: {r}, mean length {:.1}",
        steps as f64 / n as f64
    );
    Ok(())
}
