//! A PPO Markovian expert for Push-T (M), trained on state from parallel envs as the paper's
//! RL expert (ManiSkill's `ppo_fast.py`: 3 × 256 tanh actor and critic, the dense reward of
//! the ManiSkill task), then evaluated with deterministic actions.
//!
//! `cargo run --release --example ppo_pusht -- [minutes] [n_envs]` (default the laptop
//! preset: 50 minutes, 16 envs). Prints the learning curve (success of the episodes that
//! ended in each iteration) and the deterministic success over 50 held-out seeds, and writes
//! `results/ppo_pusht/laptop/curve.csv`. The paper's run used 160 M steps on a GPU; this
//! preset is what 2 cores do in under an hour.

use olx_core::env::{Observation, Step};
use olx_core::stats::SuccessRate;
use olx_policy::ppo::{evaluate_ppo, train_ppo, PpoConfig};
use olx_tasks::pusht::{PushT, Variant};
use std::io::Write;

/// Policy features relative to the goal: pusher, T position, T yaw error, pusher to T.
fn features(goal: (f64, f64, f64)) -> impl Fn(&Observation) -> Vec<f32> + Copy {
    move |o: &Observation| {
        let (px, py) = (o.proprio[0], o.proprio[1]);
        let (tx, ty, tyaw) = (o.privileged[0], o.privileged[1], o.privileged[2]);
        let d = tyaw - goal.2;
        [
            px - goal.0,
            py - goal.1,
            tx - goal.0,
            ty - goal.1,
            d.cos(),
            d.sin(),
            px - tx,
            py - ty,
        ]
        .iter()
        .map(|&v| v as f32)
        .collect()
    }
}

/// ManiSkill PushT's dense reward (the rotation, translation and reach terms; success gives
/// the maximum, 3), normalized by 3.
fn reward(goal: (f64, f64, f64)) -> impl Fn(&Observation, &Step) -> f64 + Copy {
    move |o: &Observation, step: &Step| {
        if step.success {
            return 1.0;
        }
        let (px, py) = (o.proprio[0], o.proprio[1]);
        let (tx, ty, tyaw) = (o.privileged[0], o.privileged[1], o.privileged[2]);
        let rot = ((tyaw - goal.2).cos() + 1.0) / 2.0;
        let d_t = (tx - goal.0).hypot(ty - goal.1);
        let d_reach = (px - tx).hypot(py - ty);
        let r = rot * rot / 2.0
            + (1.0 - (5.0 * d_t).tanh()).powi(2) / 2.0
            + (1.0 - (5.0 * d_reach).tanh()).sqrt() / 40.0;
        r / 3.0
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let minutes: f64 = args.first().map_or(Ok(50.0), |a| a.parse())?;
    let n_envs: usize = args.get(1).map_or(Ok(16), |a| a.parse())?;
    let mut envs = (0..n_envs)
        .map(|_| PushT::new(Variant::M))
        .collect::<Result<Vec<_>, _>>()?;
    let g = envs[0].config().goal;
    let goal = (g.x, g.y, g.yaw);
    let cfg = PpoConfig {
        total_steps: usize::MAX,
        n_steps: 64,
        epochs: 8,
        minibatches: 8,
        time_limit_s: Some(minutes * 60.0),
        ..PpoConfig::default()
    };
    let dir = std::path::Path::new("results/ppo_pusht/laptop");
    std::fs::create_dir_all(dir)?;
    let mut csv = String::from("steps,episodes,success_rate,mean_return,approx_kl,elapsed_s\n");
    let (agent, report) = train_ppo(&mut envs, features(goal), reward(goal), &cfg, |it| {
        eprintln!(
            "{:>9} steps {:>7.0} s: {:>3} episodes, success {:.2}, return {:.2}, kl {:.4}",
            it.steps, it.elapsed_s, it.episodes, it.success_rate, it.mean_return, it.approx_kl
        );
    })?;
    for it in &report.iterations {
        csv.push_str(&format!(
            "{},{},{},{},{},{}\n",
            it.steps, it.episodes, it.success_rate, it.mean_return, it.approx_kl, it.elapsed_s
        ));
    }
    let path = dir.join("curve.csv");
    std::fs::File::create(&path)?.write_all(csv.as_bytes())?;
    let seeds: Vec<u64> = (100_000..100_050).collect();
    let mut env = PushT::new(Variant::M)?;
    let rate = evaluate_ppo(&agent, &mut env, features(goal), &seeds)?;
    let wins = (rate * seeds.len() as f64).round() as u64;
    let last = report.iterations.last().expect("at least one iteration");
    println!(
        "PPO on Push-T (M): {} steps in {:.1} min ({n_envs} envs); deterministic success on 50 held-out seeds {}; curve in {}",
        last.steps,
        last.elapsed_s / 60.0,
        SuccessRate::new(wins, seeds.len() as u64)?,
        path.display()
    );
    Ok(())
}
