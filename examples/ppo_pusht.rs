//! The PPO Markovian expert for Push-T (M) at the laptop preset: `olx ppo`'s job
//! ([`olx::ppo_expert`]: 3 × 256 tanh actor and critic on state from parallel environments,
//! the dense reward of ManiSkill's PushT task), then a deterministic evaluation on 50
//! held-out seeds.
//!
//! `cargo run --release --example ppo_pusht -- [minutes] [n_envs]` (default the laptop
//! preset: 50 minutes, 32 envs). Writes the agent, the learning curve (`curve.csv`,
//! `curve.png`) and `report.json` into `results/ppo_pusht/laptop/`. The paper's run used
//! 160 M steps on a GPU; this preset is what 2 cores do in under an hour.

use olx::ppo_expert::{train_ppo_expert, PpoJobConfig};

// Training and inference allocate many short-lived tensors; mimalloc serves them faster than
// the system allocator (as in `olx` and the quick start).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    olx::cli::init_threads();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let minutes: f64 = args.first().map_or(Ok(50.0), |a| a.parse())?;
    let n_envs: usize = args.get(1).map_or(Ok(32), |a| a.parse())?;
    let cfg = PpoJobConfig {
        out: "results/ppo_pusht/laptop".into(),
        n_envs,
        minutes: Some(minutes),
        ..PpoJobConfig::default()
    };
    let r = train_ppo_expert(&cfg)?;
    println!(
        "PPO on Push-T (M): {} steps in {:.1} min ({n_envs} envs); deterministic success on {} held-out seeds {}; curve in {}",
        r.steps,
        r.train_s / 60.0,
        cfg.eval_episodes,
        r.success,
        r.curve.display()
    );
    Ok(())
}
