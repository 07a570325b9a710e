//! Whether a Kitchen policy's first action at home follows the plan it is given.
//!
//! ```text
//! cargo run --release --example kitchen_plan_probe -- RUN/checkpoints [--seed 0] [--samples 10]
//! ```
//!
//! Loads the best checkpoint of a Kitchen run trained with the plan (`subtask_sequence`) in
//! its input, resets the env at `--seed` and, for each of the seven subtasks, writes a plan
//! that starts with it into the first observation. At home the Markovian expert's first
//! action depends on the plan alone (its first subtask), so a policy that reads the plan
//! should move as the expert does for each. For each plan the probe samples `--samples`
//! first actions (sampling seeds 0, 1, …), prints how many come within 0.5 of the expert's
//! (Euclidean, action units) and their joint-1 component beside the expert's. Then it
//! compares how much the actions change with the plan: the mean distance between the
//! policy's actions for two different plans with the same sampling seed, beside the same for
//! the expert. A ratio near 0 means the policy ignores the plan.

use olx::catalog::{ExpertName, TaskName};
use olx::eval::ChunkPolicy;
use olx::evaluate::{expand_checkpoints, load_policy};
use olx_core::env::{Env, Observation};
use olx_experts::Expert;
use olx_tasks::kitchen::{layout, Plan, Subtask};
use std::path::PathBuf;

fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// `obs` with its plan (and the stage, which the expert reads) replaced by `plan`.
fn with_plan(obs: &Observation, plan: Plan) -> Observation {
    let mut obs = obs.clone();
    obs.privileged[layout::PLAN].copy_from_slice(&plan.one_hot());
    for (i, v) in obs.privileged[layout::STAGE].iter_mut().enumerate() {
        *v = f64::from(u8::from(plan.tasks()[0].id() == i));
    }
    obs
}

/// Mean distance between the actions of different plans with the same sampling seed.
fn spread(actions: &[Vec<Vec<f64>>]) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for i in 0..actions.len() {
        for j in i + 1..actions.len() {
            for (a, b) in actions[i].iter().zip(&actions[j]) {
                sum += distance(a, b);
                n += 1;
            }
        }
    }
    sum / n.max(1) as f64
}

// Training and inference allocate many short-lived tensors; mimalloc serves them faster than
// the system allocator (as in `olx` and the quick start).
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
    let dir = args
        .get(1)
        .filter(|a| !a.starts_with("--"))
        .ok_or("usage: kitchen_plan_probe RUN/checkpoints [--seed S] [--samples N]")?;
    let seed: u64 = value("--seed").map_or(Ok(0), |s| s.parse())?;
    let samples: u64 = value("--samples").map_or(Ok(10), |s| s.parse())?;
    let ckpt = expand_checkpoints(&PathBuf::from(dir), 1)?.remove(0);
    println!("checkpoint {}", ckpt.display());
    let task = TaskName::Kitchen;
    let mut policy = load_policy(task, &ckpt)?;
    let mut env = task.make_env()?;
    let home = env.reset(seed)?;
    let mut policy_actions = Vec::new();
    let mut expert_actions = Vec::new();
    println!("first subtask  within 0.5 of the expert  joint 1: expert | policy samples");
    for first in Subtask::ALL {
        let obs = with_plan(&home, Plan::starting_with(first));
        let mut expert = ExpertName::Markovian.make(task);
        expert.reset(seed);
        let want = expert.act(&[obs.clone(), obs.clone()]);
        let mut actions = Vec::new();
        for s in 0..samples {
            policy.reset(1)?;
            policy.set_seed(s);
            actions.push(policy.act_subset(&[0], &[&obs])?.remove(0).remove(0));
        }
        let close = actions.iter().filter(|a| distance(a, &want) < 0.5).count();
        let j1: Vec<String> = actions.iter().map(|a| format!("{:+.2}", a[0])).collect();
        println!(
            "{:<13}  {close:>3}/{samples:<21} {:+.2} | {}",
            first.name(),
            want[0],
            j1.join(" ")
        );
        policy_actions.push(actions);
        expert_actions.push(vec![want]);
    }
    let (p, e) = (spread(&policy_actions), spread(&expert_actions));
    println!(
        "change of the first action between plans: policy {p:.3}, expert {e:.3} (ratio {:.2})",
        p / e
    );
    Ok(())
}
