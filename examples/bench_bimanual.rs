//! Physics of the two ARX-5 scenes: steps per second of SinglePillDispense (its pills settled
//! in the bottle) and SlipIntoBaggie (the cloth slip hanging beside the baggie) with the
//! scenes' options (Euler integrator, pyramidal friction cones, impratio 1) against two
//! baselines measured in the same run (the implicit integrator; the robot model's elliptic
//! cones with impratio 10), and each env's control steps per second under its Markovian
//! expert.
//!
//! ```text
//! cargo run --release --example bench_bimanual -- [PHYSICS_STEPS]
//! ```
use olx::catalog::{ExpertName, TaskName};
use olx::core::env::Env;
use olx::core::mj::{Data, Model};
use olx::experts::Expert;
use olx::tasks::arx5::baggie_scene::{self, BaggieSceneConfig};
use olx::tasks::arx5::pill_scene::{self, PillSceneConfig};
use std::sync::Arc;
use std::time::Instant;

/// Physics steps per second from the state `qpos` of a scene, its servos holding `ctrl`.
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

/// The physics rates of `task`'s scene `xml` and its baselines, and the env's control rate.
fn bench(task: TaskName, xml: &str, steps: usize) -> Result<(), Box<dyn std::error::Error>> {
    let mut env = task.make_env()?;
    env.reset(0)?;
    let qpos = env.data().qpos().to_vec();
    let ctrl = env.data().ctrl().to_vec();
    let implicit = xml.replace("integrator=\"Euler\"", "integrator=\"implicit\"");
    assert_ne!(xml, implicit, "the scene's integrator option moved");
    let elliptic = xml.replacen(
        "cone=\"pyramidal\" impratio=\"1\"",
        "cone=\"elliptic\" impratio=\"10\"",
        1,
    );
    assert_ne!(elliptic, xml, "the scene's cone option moved");
    let c = rate(&elliptic, &qpos, &ctrl, steps)?;
    let e = rate(xml, &qpos, &ctrl, steps)?;
    let i = rate(&implicit, &qpos, &ctrl, steps)?;
    println!(
        "{} (seed 0's start), {steps} physics steps of 2 ms:",
        task.title()
    );
    println!("  implicit integrator (baseline)         {i:8.0} steps/s");
    println!("  elliptic cones, impratio 10 (baseline) {c:8.0} steps/s");
    println!(
        "  the scene's (Euler, pyramidal)         {e:8.0} steps/s   {:.2}x the implicit, {:.2}x the elliptic",
        e / i,
        e / c
    );

    // The env under the Markovian expert: control steps (0.1 s, 50 physics steps + IK) per s.
    let mut expert = ExpertName::Markovian.make(task);
    expert.reset(1);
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

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let steps: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(5000);
    bench(
        TaskName::SinglePillDispense,
        &pill_scene::scene_xml(&PillSceneConfig::default())?,
        steps,
    )?;
    bench(
        TaskName::SlipIntoBaggie,
        &baggie_scene::scene_xml(&BaggieSceneConfig::default())?,
        steps,
    )?;
    Ok(())
}
