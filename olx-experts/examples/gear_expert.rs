//! Success rate of the GearInsertion experts over seeded resets.
//!
//! `cargo run --release -p olx-experts --example gear_expert -- [episodes] [first_seed] [--noise] [--non-markovian]`
//! (default 200 resets from seed 0, the clean Markovian expert). `--non-markovian` runs
//! [`NonMarkovianGearExpert`] with every injection on ([`NonMarkovianGearConfig::default`];
//! `GEAR_NM_CONFIG=<json>` overrides it, e.g. `{"pauses": {"enabled": false}}`) and reports
//! the stored phase at the end of a failed episode. Prints the success rate with its 95%
//! Wilson interval, the mean episode length (30 Hz control steps), and for each failed episode
//! its seed, length, failure reason and the expert's phase at the end. `--noise` switches on
//! IsaacLab's per-step target and action noise ([`GearNoise::default`]);
//! `GEAR_NOISE_PRECISION=<factor>` overrides its scale in the alignment phases (1 = IsaacLab's
//! noise everywhere). With
//! `GEAR_TRACE=<seed>` it instead prints that episode step by step (phase, tool, bore, shaft).

use olx_core::env::Env;
use olx_core::stats::SuccessRate;
use olx_experts::gear::{
    GearExpertConfig, GearNoise, GearView, MarkovianGearExpert, NonMarkovianGearConfig,
    NonMarkovianGearExpert,
};
use olx_experts::rollout::run_episode;
use olx_experts::Expert;
use olx_tasks::gear::GearInsertion;

fn trace(seed: u64, expert: &mut MarkovianGearExpert) -> Result<(), Box<dyn std::error::Error>> {
    let mut env = GearInsertion::new()?;
    expert.reset(seed);
    let mut obs = env.reset(seed)?;
    loop {
        let v = GearView::of(&obs).ok_or("unreadable observation")?;
        let t = expert.target(&v);
        let a = expert.act(std::slice::from_ref(&obs));
        let s = env.step(&a)?;
        println!(
            "{:3} {:?} tool [{:.4} {:.4} {:.4}] w {:.4} gear z {:.4} bore [{:.4} {:.4} {:.4}] off {:.4} a [{:.3} {:.3} {:.3} | {:.3} {:.3} {:.3} | {}]",
            env.steps(),
            t.phase,
            v.tool.pos[0],
            v.tool.pos[1],
            v.tool.pos[2],
            v.width,
            v.gear.0[2],
            v.bore[0],
            v.bore[1],
            v.bore[2],
            v.misalignment(),
            a[0], a[1], a[2], a[3], a[4], a[5], a[6]
        );
        if std::env::var("GEAR_CONTACTS").is_ok() && v.tool.pos[2] < 0.06 {
            let m = env.data().model().clone();
            for c in env.data().contacts() {
                let (g1, g2) = (
                    m.name_of(c.geom1).unwrap_or("?"),
                    m.name_of(c.geom2).unwrap_or("?"),
                );
                if !g2.starts_with("foot") {
                    println!("    {g1} {g2} dist {:.5} pos {:.4?}", c.dist, c.pos);
                }
            }
        }
        obs = s.obs;
        if s.done {
            println!("done: success {} failure {:?}", s.success, s.failure);
            println!("final arm joints {:.4?}", &env.data().qpos()[..7]);
            return Ok(());
        }
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let noise = args.iter().any(|a| a == "--noise");
    let non_markovian = args.iter().any(|a| a == "--non-markovian");
    let nums: Vec<&String> = args.iter().filter(|a| !a.starts_with("--")).collect();
    let n: u64 = match nums.first() {
        Some(s) => s.parse().map_err(|e| format!("episodes {s:?}: {e}"))?,
        None => 200,
    };
    let first: u64 = match nums.get(1) {
        Some(s) => s.parse().map_err(|e| format!("first seed {s:?}: {e}"))?,
        None => 0,
    };
    let cfg = GearExpertConfig {
        noise: noise.then(|| {
            let mut n = GearNoise::default();
            if let Some(v) = std::env::var("GEAR_NOISE_PRECISION")
                .ok()
                .and_then(|v| v.parse().ok())
            {
                n.precision_scale = v;
            }
            n
        }),
        ..GearExpertConfig::default()
    };
    if non_markovian {
        let nm: NonMarkovianGearConfig = match std::env::var("GEAR_NM_CONFIG") {
            Ok(json) => serde_json::from_str(&json)?,
            Err(_) => NonMarkovianGearConfig::default(),
        };
        let mut expert = NonMarkovianGearExpert::wrap(MarkovianGearExpert::with_config(cfg), nm)?;
        if let Ok(seed) = std::env::var("GEAR_TRACE") {
            return trace_nm(seed.parse()?, &mut expert);
        }
        return success_rate(n, first, "non-Markovian", &mut expert, |e, _| {
            format!("{:?}", e.phase())
        });
    }
    let mut expert = MarkovianGearExpert::with_config(cfg);
    if let Ok(seed) = std::env::var("GEAR_TRACE") {
        return trace(seed.parse()?, &mut expert);
    }
    let name = if noise {
        "Markovian (with noise)"
    } else {
        "Markovian"
    };
    success_rate(n, first, name, &mut expert, |e, last| {
        format!("{:?}", last.map(|v| e.phase(&v)))
    })
}

/// Prints the success rate of `expert` over seeds `first..first + n`, and for each failure
/// its seed, length, reason and `phase` of the expert at the end.
fn success_rate<X: Expert>(
    n: u64,
    first: u64,
    name: &str,
    expert: &mut X,
    phase: impl Fn(&X, Option<GearView>) -> String,
) -> Result<(), Box<dyn std::error::Error>> {
    let mut env = GearInsertion::new()?;
    let started = std::time::Instant::now();
    let (mut outcomes, mut steps) = (Vec::new(), 0usize);
    for seed in first..first + n {
        let ep = run_episode(&mut env, expert, seed)?;
        steps += ep.outcome.steps;
        if !ep.outcome.success {
            let last = ep.observations.last().and_then(GearView::of);
            println!(
                "seed {seed}: failed after {} steps ({:?}), last phase {}",
                ep.outcome.steps,
                ep.outcome.failure,
                phase(expert, last)
            );
        }
        outcomes.push(ep.outcome.success);
    }
    let rate = SuccessRate::from_outcomes(outcomes);
    println!(
        "GearInsertion {name} expert: success {rate}; mean episode length {:.1} steps; {:.1} s wall",
        steps as f64 / n.max(1) as f64,
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Prints one episode of the non-Markovian expert step by step (stored phase, mode, tool,
/// bore, action).
fn trace_nm(
    seed: u64,
    expert: &mut NonMarkovianGearExpert,
) -> Result<(), Box<dyn std::error::Error>> {
    let mut env = GearInsertion::new()?;
    expert.reset(seed);
    let mut obs = env.reset(seed)?;
    loop {
        let v = GearView::of(&obs).ok_or("unreadable observation")?;
        let a = expert.act(std::slice::from_ref(&obs));
        let s = env.step(&a)?;
        println!(
            "{:3} {:?} {:?} tool [{:.4} {:.4} {:.4}] w {:.4} bore [{:.4} {:.4} {:.4}] off {:.4} a [{:.3} {:.3} {:.3} | {:.3} {:.3} {:.3} | {}]",
            env.steps(),
            expert.phase(),
            expert.last_mode(),
            v.tool.pos[0],
            v.tool.pos[1],
            v.tool.pos[2],
            v.width,
            v.bore[0],
            v.bore[1],
            v.bore[2],
            v.misalignment(),
            a[0], a[1], a[2], a[3], a[4], a[5], a[6]
        );
        obs = s.obs;
        if s.done {
            println!("done: success {} failure {:?}", s.success, s.failure);
            return Ok(());
        }
    }
}
