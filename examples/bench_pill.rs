//! SinglePillDispense physics: steps per second of the scene with its pills settled in the
//! bottle, with the scene's options (Euler integrator, pyramidal friction cones, impratio 1)
//! against two baselines measured in the same run (the implicit integrator; the robot model's
//! elliptic cones with impratio 10), and the env's control steps per second under the
//! Markovian expert.
//!
//! ```text
//! cargo run --release --example bench_pill -- [PHYSICS_STEPS]
//! ```
use olx::core::env::Env;
use olx::core::mj::{Data, Model};
use olx::experts::pill::PillExpert;
use olx::experts::Expert;
use olx::tasks::arx5::pill::{PillDispenseConfig, SinglePillDispense};
use olx::tasks::arx5::pill_scene::{scene_xml, PillSceneConfig};
use std::sync::Arc;
use std::time::Instant;

/// Physics steps per second from the settled state `qpos` of the env's scene, its servos
/// holding `ctrl`.
fn rate(
    xml: &str,
    qpos: &[f64],
    ctrl: &[f64],
    steps: usize,
) -> Result<f64, Box<dyn std::error::Error>> {
    let model = Arc::new(Model::from_xml_str(xml, None)?);
    let mut data = Data::new(&model)?;
    data.set_qpos(qpos)?;
    data.set_ctrl(ctrl)?;
    data.forward()?;
    let t = Instant::now();
    for _ in 0..steps {
        data.step()?;
    }
    Ok(steps as f64 / t.elapsed().as_secs_f64())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let steps: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(5000);
    let mut env = SinglePillDispense::new(PillDispenseConfig::default())?;
    env.reset(0)?;
    let qpos = env.data().qpos().to_vec();
    let ctrl = env.data().ctrl().to_vec();
    let euler = scene_xml(&PillSceneConfig::default())?;
    let implicit = euler.replace("integrator=\"Euler\"", "integrator=\"implicit\"");
    assert_ne!(euler, implicit, "the scene's integrator option moved");
    let elliptic = euler.replacen(
        "cone=\"pyramidal\" impratio=\"1\"",
        "cone=\"elliptic\" impratio=\"10\"",
        1,
    );
    assert_ne!(elliptic, euler, "the scene's cone option moved");
    let c = rate(&elliptic, &qpos, &ctrl, steps)?;
    let e = rate(&euler, &qpos, &ctrl, steps)?;
    let i = rate(&implicit, &qpos, &ctrl, steps)?;
    println!(
        "pill scene, {} pills settled in the bottle, {steps} physics steps of 2 ms:",
        env.pills_in_play()
    );
    println!("  implicit integrator (baseline)        {i:8.0} steps/s");
    println!("  elliptic cones, impratio 10 (baseline) {c:8.0} steps/s");
    println!(
        "  the scene's (Euler, pyramidal)         {e:8.0} steps/s   {:.2}x the implicit, {:.2}x the elliptic",
        e / i,
        e / c
    );

    // The env under the Markovian expert: control steps (0.1 s, 50 physics steps + IK) per s.
    let mut expert = PillExpert::default();
    let mut history = vec![env.reset(1)?];
    let t = Instant::now();
    let mut n = 0;
    for _ in 0..40 {
        let a = expert.act(&history);
        let s = env.step(&a)?;
        n += 1;
        let done = s.done;
        history.push(s.obs);
        if done {
            break;
        }
    }
    println!(
        "  env + Markovian expert: {:.1} control steps/s ({n} steps)",
        n as f64 / t.elapsed().as_secs_f64()
    );
    Ok(())
}
