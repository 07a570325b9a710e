//! Success rate of the FurnitureSimOneLeg expert over seeded resets.
//!
//! `cargo run --release -p olx-experts --example furniture_expert -- [episodes] [first_seed] [--non-markovian]`
//! (default 200 resets from seed 0, the Markovian expert; `--non-markovian` runs
//! [`NonMarkovianOneLegExpert`] with every injection on, `ONE_LEG_NM_CONFIG=<json>` overriding
//! its config, under the env's 900-step cap). Prints the success rate with its 95%
//! Wilson interval, the mean episode length (0.05 s control steps), the throughput, and for each
//! failed episode its seed, length, failure reason and the Markovian phase of its last frame. With
//! `ONE_LEG_TRACE=<seed>` it instead prints that episode step by step: phase, tool, finger
//! width, the Markovian FSM's target, parts and thread state (with `--non-markovian`, first
//! what the expert did and then its stored phase).

use olx_core::env::Env;
use olx_core::stats::SuccessRate;
use olx_experts::furniture::{
    MarkovianOneLegExpert, NonMarkovianOneLegConfig, NonMarkovianOneLegExpert, OneLegView,
};
use olx_experts::rollout::run_episode;
use olx_experts::Expert;
use olx_tasks::furniture::{load_model, FurnitureOneLeg, OneLegConfig};
use std::time::Instant;

fn trace(
    seed: u64,
    nm: Option<NonMarkovianOneLegConfig>,
) -> Result<(), Box<dyn std::error::Error>> {
    let config = OneLegConfig {
        max_steps: if nm.is_some() { 900 } else { 700 },
        ..OneLegConfig::default()
    };
    let mut env = FurnitureOneLeg::with_model(config, load_model()?)?;
    let expert = MarkovianOneLegExpert::new();
    let mut stored = nm.map(NonMarkovianOneLegExpert::new).transpose()?;
    if let Some(e) = stored.as_mut() {
        e.reset(seed);
    }
    let mut obs = env.reset(seed)?;
    loop {
        let v = OneLegView::of(&obs).ok_or("unreadable observation")?;
        let mut t = expert.target(&v);
        let a = match stored.as_mut() {
            Some(e) => {
                let a = e.act(std::slice::from_ref(&obs));
                if let Some(p) = e.phase() {
                    t.phase = p;
                }
                print!("{:?} ", e.last_mode());
                a
            }
            None => expert.action(&obs),
        };
        let s = env.step(&a)?;
        let th = v.thread;
        println!(
            "{:3} {:?} tcp [{:.4} {:.4} {:.4}] yaw {:.3} tilt {:.3} w {:.4} tgt [{:.4} {:.4} {:.4}] leg [{:.4} {:.4} {:.4}] plate [{:.4} {:.4}] h {:.4} th {:.3} depth {:.4} r {:.4}",
            env.steps(),
            t.phase,
            v.tcp.x, v.tcp.y, v.tcp.z,
            v.tool_yaw(),
            v.tool_tilt(),
            v.width,
            t.pos.x, t.pos.y, t.pos.z,
            v.leg.0.x, v.leg.0.y, v.leg.0.z,
            v.plate.0.x, v.plate.0.y,
            th.h, th.theta, th.depth, th.radial,
        );
        obs = s.obs;
        if s.done {
            println!("done: success {} failure {:?}", s.success, s.failure);
            return Ok(());
        }
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let all: Vec<String> = std::env::args().skip(1).collect();
    let non_markovian = all.iter().any(|a| a == "--non-markovian");
    let nm_config = || -> Result<NonMarkovianOneLegConfig, serde_json::Error> {
        match std::env::var("ONE_LEG_NM_CONFIG") {
            Ok(json) => serde_json::from_str(&json),
            Err(_) => Ok(NonMarkovianOneLegConfig::default()),
        }
    };
    if let Ok(seed) = std::env::var("ONE_LEG_TRACE") {
        let nm = if non_markovian {
            Some(nm_config()?)
        } else {
            None
        };
        return trace(seed.parse()?, nm);
    }
    let args: Vec<&String> = all.iter().filter(|a| !a.starts_with("--")).collect();
    let n: u64 = match args.first() {
        Some(s) => s.parse().map_err(|e| format!("episodes {s:?}: {e}"))?,
        None => 200,
    };
    let first: u64 = match args.get(1) {
        Some(s) => s.parse().map_err(|e| format!("first seed {s:?}: {e}"))?,
        None => 0,
    };
    let config = OneLegConfig {
        max_steps: if non_markovian { 900 } else { 700 },
        ..OneLegConfig::default()
    };
    let mut env = FurnitureOneLeg::with_model(config, load_model()?)?;
    let markovian = MarkovianOneLegExpert::new();
    let mut expert: Box<dyn Expert> = if non_markovian {
        Box::new(NonMarkovianOneLegExpert::new(nm_config()?)?)
    } else {
        Box::new(markovian.clone())
    };
    let (mut wins, mut steps) = (0u64, 0usize);
    let start = Instant::now();
    for seed in first..first + n {
        let ep = run_episode(&mut env, expert.as_mut(), seed)?;
        steps += ep.outcome.steps;
        if ep.outcome.success {
            wins += 1;
        } else {
            let last = ep.observations.last().and_then(OneLegView::of);
            let phase = last.map(|v| markovian.phase(&v));
            println!(
                "seed {seed}: failed after {} steps ({:?}), phase {:?}",
                ep.outcome.steps, ep.outcome.failure, phase
            );
        }
    }
    let secs = start.elapsed().as_secs_f64();
    let rate = SuccessRate::new(wins, n)?;
    let ci = rate.wilson95();
    println!(
        "{} one-leg expert: {wins}/{n} = {:.1}% (95% Wilson {:.1}–{:.1}%), mean length {:.1} steps, {:.0} steps/s",
        if non_markovian { "non-Markovian" } else { "Markovian" },
        100.0 * rate.rate(),
        100.0 * ci.low,
        100.0 * ci.high,
        steps as f64 / n as f64,
        steps as f64 / secs
    );
    Ok(())
}
