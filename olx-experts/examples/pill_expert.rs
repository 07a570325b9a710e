//! Success of the SinglePillDispense experts over seeded resets.
//!
//! ```text
//! cargo run --release -p olx-experts --example pill_expert -- [EPISODES] [FIRST_SEED] [--non-markovian] [KEY=VALUE ...]
//! ```
//! `KEY=VALUE` sets a number of `PillExpertConfig` (e.g. `slow_rate=0.01`).
use olx_experts::pill::{NonMarkovianPillExpert, PillExpert, PillExpertConfig, PillInjections};
use olx_experts::rollout::run_episode;
use olx_experts::Expert;
use olx_tasks::arx5::pill::{PillDispenseConfig, SinglePillDispense};
use std::collections::BTreeMap;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let nm = args.iter().any(|a| a == "--non-markovian");
    let nums: Vec<u64> = args.iter().filter_map(|a| a.parse().ok()).collect();
    let mut sets = serde_json::Map::new();
    for a in &args {
        if let Some((k, v)) = a.split_once('=') {
            sets.insert(k.to_string(), serde_json::json!(v.parse::<f64>()?));
        }
    }
    let rules: PillExpertConfig = serde_json::from_value(serde_json::Value::Object(sets))?;
    let episodes = nums.first().copied().unwrap_or(20);
    let first = nums.get(1).copied().unwrap_or(0);
    let mut env = SinglePillDispense::new(PillDispenseConfig::default())?;
    let mut expert: Box<dyn Expert> = if nm {
        Box::new(NonMarkovianPillExpert::new(
            rules,
            PillInjections::default(),
        ))
    } else {
        Box::new(PillExpert::new(rules))
    };
    let t = std::time::Instant::now();
    let (mut ok, mut steps) = (0, 0);
    let mut failures: BTreeMap<String, usize> = BTreeMap::new();
    for seed in first..first + episodes {
        let ep = run_episode(&mut env, expert.as_mut(), seed)?;
        let last = ep.observations.last().unwrap();
        if ep.outcome.success {
            ok += 1;
            steps += ep.outcome.steps;
        } else {
            let why = ep.outcome.failure.clone().unwrap_or("timeout".into());
            *failures.entry(why.clone()).or_default() += 1;
            println!(
                "seed {seed}: {why} after {} steps (pills {}, dispensed {}, in cap {}, tilt {:.2})",
                ep.outcome.steps,
                last.privileged[3],
                last.privileged[1],
                last.privileged[2],
                last.privileged[0]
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
