//! How far a trained policy's actions are from its expert's along the policy's own rollouts.
//!
//! ```text
//! cargo run --release --example policy_vs_expert -- --checkpoint RUN/checkpoints \
//!     [--task pusht-m] [--expert markovian] [--seeds 0,1,2] [--trace]
//! ```
//!
//! Loads the best checkpoint of a run on `--task` (default Push-T (M)) and rolls it out at
//! `T_exec = 1` from each seed. At every visited state it also asks a fresh copy of the expert
//! what it would do there (the Markovian expert acts on the last two frames, so its answer is
//! defined at any state the policy reaches) and prints, per episode, the mean and largest
//! distance between the two actions (in action units: metres for Push-T), the step where it
//! first exceeds 0.01, and the outcome. `--trace` prints every step. Demo seeds start at 0, so
//! seeds below the number of demos are states the policy was trained on: a large error there
//! at step 0 points at a train/eval mismatch, a growing one at compounding errors.

use olx::catalog::{ExpertName, TaskName};
use olx::eval::ChunkPolicy;
use olx::evaluate::{expand_checkpoints, load_policy};
use olx_core::env::Env;
use olx_experts::Expert;
use std::path::PathBuf;

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    olx::cli::init_threads();
    let args: Vec<String> = std::env::args().collect();
    let value = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let checkpoint = PathBuf::from(value("--checkpoint").ok_or("--checkpoint DIR is required")?);
    let expert_name: ExpertName = value("--expert")
        .unwrap_or_else(|| "markovian".into())
        .parse()?;
    let seeds: Vec<u64> = value("--seeds")
        .unwrap_or_else(|| "0,1,2,3,4".into())
        .split(',')
        .map(str::parse)
        .collect::<Result<_, _>>()?;
    let trace = args.iter().any(|a| a == "--trace");
    let task: TaskName = value("--task")
        .unwrap_or_else(|| "pusht-m".into())
        .parse()?;
    let ckpt = expand_checkpoints(&checkpoint, 1)?.remove(0);
    println!("checkpoint {}", ckpt.display());
    let mut policy = load_policy(task, &ckpt)?;
    let mut env = task.make_env()?;
    println!("seed  steps  success  mean |a−a*|  max |a−a*|  first |a−a*| > 0.01");
    for &seed in &seeds {
        policy.reset(1)?;
        policy.set_seed(seed);
        let mut history = vec![env.reset(seed)?];
        let (mut sum, mut max, mut first_far) = (0.0_f64, 0.0_f64, None);
        let success = loop {
            let obs = history.last().expect("not empty").clone();
            let chunk = policy.act_subset(&[0], &[&obs])?;
            let action = chunk[0][0].clone();
            // The expert's answer at this state, from a fresh copy (no memory of the episode).
            let mut expert = expert_name.make(task);
            expert.reset(seed);
            let from = history.len().saturating_sub(2);
            let wanted = expert.act(&history[from..]);
            let dist = action
                .iter()
                .zip(&wanted)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt();
            let t = history.len() - 1;
            if trace {
                let show = |a: &[f64]| {
                    a.iter()
                        .map(|v| format!("{v:+.4}"))
                        .collect::<Vec<_>>()
                        .join(" ")
                };
                println!(
                    "  t {t:3} policy [{}] expert [{}] |Δ| {dist:.4}",
                    show(&action),
                    show(&wanted)
                );
            }
            sum += dist;
            max = max.max(dist);
            if first_far.is_none() && dist > 0.01 {
                first_far = Some(t);
            }
            let step = env.step(&action)?;
            history.push(step.obs);
            if step.done {
                break step.success;
            }
        };
        let steps = history.len() - 1;
        println!(
            "{seed:4}  {steps:5}  {success:7}  {:11.4}  {max:10.4}  {}",
            sum / steps as f64,
            first_far.map_or_else(|| "never".to_string(), |t| format!("step {t}"))
        );
    }
    Ok(())
}
