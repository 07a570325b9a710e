//! Side-by-side jobs against one job at a time on all cores, in the same run: training the
//! quick start's two policies ([`olx::training::train_policies`]) and sweeping them
//! ([`olx::eval::SweepConfig::workers`]).
//!
//! ```text
//! cargo run --release --example bench_parallel -- [--steps 300] [--episodes 20] [--jobs 2]
//! ```
//!
//! Generates 100 Markovian and 100 non-Markovian Push-T (M) demos into a temporary folder,
//! trains the quick start's `[32, 64, 128]` FiLM U-Net on each for `--steps` steps, first one
//! after the other (each on all cores), then both at once (one core each), and sweeps the two
//! trained policies. With `--jobs N`, N policies train (the two stores in turn, each with its
//! own seed): on 2 cores an odd N shows how the last run fares once the others are done. It
//! then sweeps the first two
//! over `T_exec` ∈ {1, 2, 4, 8} × `--episodes` episodes with one worker
//! (each policy call on all cores) and with one worker per core. Prints wall times and the
//! ratios; the sweep tables must agree (they are compared).

use olx::catalog::{ExpertName, TaskName};
use olx::demos::{generate_demos, DemosConfig};
use olx::eval::{PolicyEntry, SweepConfig};
use olx::evaluate::{run_sweep, SweepJobConfig};
use olx::training::{train_policies, TrainJobConfig};
use std::time::Instant;

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn arg(name: &str, default: usize) -> usize {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .map(|v| {
            v.parse()
                .unwrap_or_else(|_| panic!("{name} takes a number, got {v}"))
        })
        .unwrap_or(default)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    olx::cli::init_threads();
    let steps = arg("--steps", 300) as u64;
    let episodes = arg("--episodes", 20);
    let n_jobs = arg("--jobs", 2).max(1);
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let dir = tempfile::tempdir()?;
    let experts = [ExpertName::Markovian, ExpertName::NonMarkovian];
    let mut jobs = Vec::new();
    for expert in experts {
        let d = generate_demos(&DemosConfig {
            task: TaskName::PushTM,
            expert,
            episodes: 100,
            out: dir.path().join(format!("{expert}.zarr")),
            ..DemosConfig::default()
        })?;
        let mut tc = TrainJobConfig {
            dataset: d.path,
            steps: Some(steps),
            ..olx::quickstart::QuickstartConfig::default().train
        };
        tc.train.progress = false;
        jobs.push((expert.as_str().to_string(), tc));
    }
    let stores = jobs.clone();
    jobs = (0..n_jobs)
        .map(|i| {
            let (name, mut tc) = stores[i % stores.len()].clone();
            tc.train.seed = tc.train.seed.wrapping_add(i as u64);
            (format!("{name}{i}"), tc)
        })
        .collect();
    let train = |at_once: usize, tag: &str| -> Result<f64, Box<dyn std::error::Error>> {
        let jobs: Vec<_> = jobs
            .iter()
            .map(|(n, tc)| {
                let mut tc = tc.clone();
                tc.out = dir.path().join(tag).join(n);
                (n.clone(), tc)
            })
            .collect();
        let t = Instant::now();
        for r in train_policies(&jobs, Some(at_once)) {
            r?;
        }
        Ok(t.elapsed().as_secs_f64())
    };
    println!("{cores} cores; {n_jobs} policies × {steps} training steps");
    let one_by_one = train(1, "sequential")?;
    let side_by_side = train(cores.min(2), "parallel")?;
    println!("training, one after the other (all cores each): {one_by_one:8.1} s");
    println!("training, side by side (a core each):          {side_by_side:8.1} s");
    println!(
        "  speed-up {:.2}× ({:.1} vs {:.1} steps/s in all)",
        one_by_one / side_by_side,
        n_jobs as f64 * steps as f64 / side_by_side,
        n_jobs as f64 * steps as f64 / one_by_one
    );

    let sweep = |workers: usize, tag: &str| -> Result<(f64, String), Box<dyn std::error::Error>> {
        let out = dir.path().join(format!("sweep-{tag}"));
        let cfg = SweepJobConfig {
            task: TaskName::PushTM,
            out: out.clone(),
            max_checkpoints: 1,
            sweep: SweepConfig {
                t_exec: vec![1, 2, 4, 8],
                episodes,
                n_envs: episodes,
                workers: Some(workers),
                print_table: false,
                policies: jobs
                    .iter()
                    .take(2)
                    .map(|(name, _)| PolicyEntry {
                        name: name.clone(),
                        checkpoints: vec![dir
                            .path()
                            .join("parallel")
                            .join(name)
                            .join("checkpoints")
                            .to_string_lossy()
                            .into_owned()],
                    })
                    .collect(),
                ..SweepConfig::default()
            },
            slurm: Default::default(),
        };
        let t = Instant::now();
        run_sweep(&cfg)?;
        let secs = t.elapsed().as_secs_f64();
        Ok((
            secs,
            std::fs::read_to_string(out.join("success_horizon.csv"))?,
        ))
    };
    let (one, table_one) = sweep(1, "one")?;
    let (many, table_many) = sweep(cores, "many")?;
    assert_eq!(
        table_one, table_many,
        "the sweep's results must not depend on the worker count"
    );
    let n = n_jobs.min(2) * 4 * episodes;
    println!("sweep of {n} episodes, 1 worker (policy calls on all cores): {one:8.1} s");
    println!("sweep of {n} episodes, {cores} workers (a core each):       {many:8.1} s");
    println!(
        "  speed-up {:.2}× ({:.2} vs {:.2} episodes/s); tables identical",
        one / many,
        n as f64 / many,
        n as f64 / one
    );
    Ok(())
}
