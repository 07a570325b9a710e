//! Success of the SlipIntoBaggie experts over seeded resets.
//!
//! ```text
//! cargo run --release -p olx-experts --example baggie_expert -- [EPISODES] [FIRST_SEED] [--non-markovian] [--verbose] [KEY=VALUE ...]
//! ```
//! `KEY=VALUE` sets a number of `BaggieExpertConfig` (e.g. `insert_speed=0.003`).
use olx_experts::baggie::{
    BaggieExpert, BaggieExpertConfig, BaggieInjections, NonMarkovianBaggieExpert,
};
use olx_experts::rollout::run_episode;
use olx_experts::Expert;
use olx_tasks::arx5::baggie::{BaggieConfig, SlipIntoBaggie};
use std::collections::BTreeMap;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let nm = args.iter().any(|a| a == "--non-markovian");
    let verbose = args.iter().any(|a| a == "--verbose");
    let nums: Vec<u64> = args.iter().filter_map(|a| a.parse().ok()).collect();
    let mut sets = serde_json::Map::new();
    for a in &args {
        if let Some((k, v)) = a.split_once('=') {
            sets.insert(k.to_string(), serde_json::json!(v.parse::<f64>()?));
        }
    }
    let rules: BaggieExpertConfig = serde_json::from_value(serde_json::Value::Object(sets))?;
    let episodes = nums.first().copied().unwrap_or(20);
    let first = nums.get(1).copied().unwrap_or(0);
    let mut env = SlipIntoBaggie::new(BaggieConfig::default())?;
    let phases = BaggieExpert::new(rules.clone());
    let mut expert: Box<dyn Expert> = if nm {
        Box::new(NonMarkovianBaggieExpert::new(
            rules,
            BaggieInjections::default(),
        ))
    } else {
        Box::new(BaggieExpert::new(rules))
    };
    let t = std::time::Instant::now();
    let (mut ok, mut steps) = (0, 0);
    let mut failures: BTreeMap<String, usize> = BTreeMap::new();
    for seed in first..first + episodes {
        let ep = run_episode(&mut env, expert.as_mut(), seed)?;
        if verbose {
            for (k, o) in ep.observations.iter().enumerate() {
                let p = &o.privileged;
                println!(
                    "  {k:4} {:?} bend {:.3} inside {:.2} grasp [{:.4} {:.4} {:.4}]",
                    phases.phase(o),
                    p[0],
                    p[1],
                    p[2 + 9],
                    p[2 + 10],
                    p[2 + 11]
                );
            }
        }
        let last = ep.observations.last().unwrap();
        if ep.outcome.success {
            ok += 1;
            steps += ep.outcome.steps;
        } else {
            let why = ep.outcome.failure.clone().unwrap_or("timeout".into());
            *failures.entry(why.clone()).or_default() += 1;
            println!(
                "seed {seed}: {why} after {} steps (bend {:.2}, inside {:.2}, phase {:?})",
                ep.outcome.steps,
                last.privileged[0],
                last.privileged[1],
                phases.phase(last)
            );
        }
    }
    println!(
        "{} expert: {ok}/{episodes} successful ({:.0}%), {:.1} steps on average when successful; failures {failures:?}; {:.1} s",
        if nm { "non-Markovian" } else { "Markovian" },
        100.0 * ok as f64 / episodes as f64,
        steps as f64 / ok.max(1) as f64,
        t.elapsed().as_secs_f64()
    );
    Ok(())
}
