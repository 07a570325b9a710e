//! Push-T pipeline speed, each figure against a baseline measured in the same run:
//!
//! 1. **Env steps with the expert in the loop** against the raw physics rate of the same
//!    model: `PushT::step` (20 physics steps of 5 ms, servo, success test) driven by the
//!    Markovian expert, as physics steps/s, over raw `Data::step` calls on the Push-T model.
//! 2. **Demos per minute**: `olx::demos::generate_demos` (Markovian expert, successful
//!    episodes written to a Zarr store) on 1 thread and on all threads.
//! 3. **Evaluation episodes per minute, batched against unbatched inference**: the same
//!    seeds rolled out with one batched policy call per refill and with one call per
//!    environment, for a trained checkpoint (`--checkpoint DIR`; default: a small policy
//!    trained here for a few steps — its quality does not matter for the timing, and both
//!    modes run the same episodes).
//!
//! ```text
//! cargo run --release --example bench_pusht -- [--episodes 20] [--n-envs 10] [--t-exec 2] [--checkpoint DIR]
//! ```

use olx::catalog::{ExpertName, TaskName};
use olx::core::env::Env;
use olx::core::mj::Data;
use olx::demos::{generate_demos, DemosConfig};
use olx::eval::{rollout, RolloutConfig};
use olx::evaluate::{expand_checkpoints, load_policy};
use olx::experts::Expert;
use olx::training::{train_policy, NetSettings, TrainJobConfig};
use std::path::PathBuf;
use std::time::Instant;

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

struct Args {
    episodes: usize,
    n_envs: usize,
    t_exec: usize,
    checkpoint: Option<PathBuf>,
}

fn parse_args() -> Result<Args, String> {
    let mut a = Args {
        episodes: 20,
        n_envs: 10,
        t_exec: 2,
        checkpoint: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or(format!("{flag} needs a value"));
        match flag.as_str() {
            "--episodes" => a.episodes = value()?.parse().map_err(|e| format!("{e}"))?,
            "--n-envs" => a.n_envs = value()?.parse().map_err(|e| format!("{e}"))?,
            "--t-exec" => a.t_exec = value()?.parse().map_err(|e| format!("{e}"))?,
            "--checkpoint" => a.checkpoint = Some(PathBuf::from(value()?)),
            other => return Err(format!("unknown argument {other}")),
        }
    }
    Ok(a)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = parse_args()?;
    let task = TaskName::PushTM;
    let threads = rayon::current_num_threads();
    println!("Push-T (M) pipeline speed, {threads} rayon threads");

    // 1. Expert-in-the-loop env steps vs raw physics steps, interleaved in 3 rounds.
    let mut env = task.make_env()?;
    let substeps = env.as_pusht().expect("a Push-T task").config().substeps;
    let mut expert = ExpertName::Markovian.make(task);
    let mut raw = Data::new(&olx::tasks::pusht::load_model()?)?;
    let (mut env_rates, mut raw_rates) = (Vec::new(), Vec::new());
    for round in 0..3u64 {
        let t = Instant::now();
        let mut steps = 0usize;
        for seed in 0..4 {
            let mut hist = vec![env.reset(100 * round + seed)?];
            expert.reset(100 * round + seed);
            loop {
                let a = expert.act(&hist[hist.len().saturating_sub(2)..]);
                let s = env.step(&a)?;
                steps += 1;
                if s.done {
                    break;
                }
                hist.push(s.obs);
            }
        }
        env_rates.push((steps * substeps) as f64 / t.elapsed().as_secs_f64());
        let n = steps * substeps;
        let t = Instant::now();
        for _ in 0..n {
            raw.step()?;
        }
        raw_rates.push(n as f64 / t.elapsed().as_secs_f64());
    }
    let med = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (e, r) = (med(env_rates), med(raw_rates));
    println!(
        "physics steps/s: raw Data::step {r:.0}, env + expert {e:.0} ({:.0} env steps/s); ratio {:.3}",
        e / substeps as f64,
        e / r
    );

    // 2. Demos per minute, 1 thread and all threads.
    let dir = tempfile::tempdir()?;
    let mut demo_rates = Vec::new();
    for n in [1, threads] {
        let cfg = DemosConfig {
            task,
            expert: ExpertName::Markovian,
            episodes: 8 * n,
            threads: Some(n),
            out: dir.path().join(format!("demos-{n}.zarr")),
            ..DemosConfig::default()
        };
        let r = generate_demos(&cfg)?;
        let per_min = r.episodes as f64 / r.elapsed_s * 60.0;
        println!(
            "demos/min on {n} thread(s): {per_min:.1} ({} episodes, {} steps, {:.1} s)",
            r.episodes, r.steps, r.elapsed_s
        );
        demo_rates.push(per_min);
    }
    if demo_rates.len() == 2 {
        println!(
            "demo generation speed-up {threads} threads / 1 thread: {:.2}",
            demo_rates[1] / demo_rates[0]
        );
    }

    // 3. Batched vs unbatched evaluation.
    let ckpt = match args.checkpoint {
        Some(c) => expand_checkpoints(&c, 1)?.remove(0),
        None => {
            let mut tc = TrainJobConfig {
                dataset: dir.path().join(format!("demos-{threads}.zarr")),
                out: dir.path().join("run"),
                steps: Some(20),
                net: NetSettings {
                    down_dims: vec![32, 64, 128],
                    diffusion_step_embed_dim: 32,
                    ..NetSettings::default()
                },
                ..TrainJobConfig::default()
            };
            tc.train.progress = false;
            tc.train.val_every = 1000;
            tc.train.checkpoint_every = 1000;
            train_policy(&tc)?
                .checkpoints
                .pop()
                .ok_or("no checkpoint")?
        }
    };
    println!("policy: {}", ckpt.display());
    let seeds: Vec<u64> = (0..args.episodes as u64).map(|s| 500_000 + s).collect();
    let mut envs = (0..args.n_envs)
        .map(|_| task.make_env())
        .collect::<Result<Vec<_>, _>>()?;
    let mut rates = Vec::new();
    for batched in [false, true] {
        let mut policy = load_policy(task, &ckpt)?;
        let cfg = RolloutConfig {
            t_exec: args.t_exec,
            batched,
            ..RolloutConfig::default()
        };
        let t = Instant::now();
        let out = rollout(&mut envs, &mut policy, &seeds, &cfg)?;
        let s = t.elapsed().as_secs_f64();
        let per_min = out.episodes.len() as f64 / s * 60.0;
        println!(
            "eval episodes/min ({}, {} envs, T_exec {}): {per_min:.1} ({} episodes, {:.1} s, {} policy calls)",
            if batched { "batched" } else { "unbatched" },
            args.n_envs,
            args.t_exec,
            out.episodes.len(),
            s,
            out.stats.policy_calls
        );
        rates.push(per_min);
    }
    println!("batched / unbatched: {:.2}", rates[1] / rates[0]);
    Ok(())
}
