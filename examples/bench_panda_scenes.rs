//! Env speed of the Panda scenes with the OSC in the physics loop, against raw `mj_step` of
//! the same model replaying the same controls, measured in the same run.
//!
//! ```text
//! cargo run --release --example bench_panda_scenes -- [EPISODES] [ROUNDS]
//! ```
//!
//! For GearInsertion and FurnitureSimOneLeg, each round and each seed `0..EPISODES`, the
//! scene's Markovian expert drives the env to the end of an episode while the env logs the
//! controls (and FurnitureSimOneLeg's thread wrenches) it writes at every physics step. Only
//! the `Env::step` calls are timed (the OSC, the gripper drive, the success test and the
//! observation included). The baseline then restores the episode's reset state into a bare
//! `Data` and replays those controls and wrenches with raw `mj_step`, plus the one
//! `mj_forward` per control step that the env also runs for its observation (it moves the
//! solver's warm start): the very same trajectory without any controller (its final `qpos` is
//! checked bit for bit; the run fails if it differs). One table row per scene: the median
//! physics steps/s of replay and env, their ratio, control steps/s, and how often the Clarabel
//! QP ran instead of the closed-form OSC (a torque or joint limit would have bound).

use olx::catalog::{ExpertName, TaskExpert, TaskName};
use olx::core::control::ControlLog;
use olx::core::env::Env;
use olx::core::mj::{sys, Data, State};
use olx::experts::Expert;
use olx::tasks::furniture::FurnitureOneLeg;
use olx::tasks::gear::GearInsertion;
use std::time::Instant;

/// A Panda scene that logs its controller.
trait LoggedScene: Env {
    fn sim(&self) -> &Data;
    fn take_log(&mut self, record: bool) -> ControlLog;
    fn substeps(&self) -> usize;
}

impl LoggedScene for GearInsertion {
    fn sim(&self) -> &Data {
        self.data()
    }
    fn take_log(&mut self, record: bool) -> ControlLog {
        self.take_control_log(record)
    }
    fn substeps(&self) -> usize {
        self.config().substeps
    }
}

impl LoggedScene for FurnitureOneLeg {
    fn sim(&self) -> &Data {
        self.data()
    }
    fn take_log(&mut self, record: bool) -> ControlLog {
        self.take_control_log(record)
    }
    fn substeps(&self) -> usize {
        self.config().substeps
    }
}

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// One episode: its reset state, the env's timed steps, its control log and final qpos.
struct Episode {
    start: State,
    steps: usize,
    env_s: f64,
    log: ControlLog,
    qpos: Vec<f64>,
}

fn run_episode(
    env: &mut impl LoggedScene,
    expert: &mut TaskExpert,
    seed: u64,
) -> Result<Episode, Box<dyn std::error::Error>> {
    let mut history = vec![env.reset(seed)?];
    expert.reset(seed);
    let start = env.snapshot()?.physics;
    env.take_log(true);
    let (mut steps, mut env_s) = (0usize, 0.0f64);
    loop {
        let action = expert.act(&history);
        let t = Instant::now();
        let step = env.step(&action)?;
        env_s += t.elapsed().as_secs_f64();
        steps += 1;
        if step.done {
            break;
        }
        history.push(step.obs);
    }
    Ok(Episode {
        start,
        steps,
        env_s,
        log: env.take_log(false),
        qpos: env.sim().qpos().to_vec(),
    })
}

/// Replays `ep`'s controls from its reset state with raw `mj_step`; seconds and final qpos.
fn replay(
    data: &mut Data,
    ep: &Episode,
    substeps: usize,
) -> Result<(f64, Vec<f64>), Box<dyn std::error::Error>> {
    data.restore(&ep.start)?;
    let nu = data.model().nu();
    let nx = 6 * data.model().nbody();
    let ctrls = ep.log.ctrls.as_deref().unwrap_or_default();
    let wrenches = ep.log.wrenches.as_deref().unwrap_or_default();
    let m = data.model().as_raw();
    let t = Instant::now();
    for (k, control_step) in ctrls.chunks(nu * substeps).enumerate() {
        for (i, c) in control_step.chunks_exact(nu).enumerate() {
            data.ctrl_mut().copy_from_slice(c);
            if !wrenches.is_empty() {
                let at = (k * substeps + i) * nx;
                data.xfrc_applied_mut()
                    .copy_from_slice(&wrenches[at..at + nx]);
            }
            // SAFETY: model and data are valid and belong together; the env stepped this very
            // trajectory without mju_error.
            unsafe { sys::mj_step(m, data.as_raw_mut()) };
        }
        // The env's `mj_forward` for the observation (it also moves the solver's warm start).
        // SAFETY: as above.
        unsafe { sys::mj_forward(m, data.as_raw_mut()) };
    }
    Ok((t.elapsed().as_secs_f64(), data.qpos().to_vec()))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let episodes: u64 = args.next().map_or(Ok(10), |s| s.parse())?;
    let rounds: usize = args.next().map_or(Ok(3), |s| s.parse())?;
    let rows = [
        bench(
            "GearInsertion",
            &mut GearInsertion::new()?,
            TaskName::GearInsertion,
            episodes,
            rounds,
        )?,
        bench(
            "FurnitureSimOneLeg",
            &mut FurnitureOneLeg::new()?,
            TaskName::FurnitureOneLeg,
            episodes,
            rounds,
        )?,
    ];
    println!();
    println!("| scene | raw `mj_step` replay, physics steps/s | env, physics steps/s | ratio | control steps/s | QP steps | QP iterations |");
    println!("|---|---|---|---|---|---|---|");
    for r in rows {
        println!("{r}");
    }
    Ok(())
}

/// Runs the rounds on one scene and returns its table row.
fn bench(
    name: &str,
    env: &mut impl LoggedScene,
    task: TaskName,
    episodes: u64,
    rounds: usize,
) -> Result<String, Box<dyn std::error::Error>> {
    let mut expert = ExpertName::Markovian.make(task);
    // The same compiled model: snapshots restore only into data of the model they came from.
    let mut raw = Data::new(env.sim().model())?;
    let substeps = env.substeps();
    println!(
        "{name}: {episodes} Markovian-expert episodes × {rounds} rounds, \
         {substeps} physics steps of {:.3} ms per control step",
        1e3 * env.sim().model().timestep()
    );
    let (mut env_rates, mut raw_rates, mut ctrl_rates) = (Vec::new(), Vec::new(), Vec::new());
    let (mut substeps_total, mut qp, mut iters, mut identical) = (0u64, 0u64, 0u64, true);
    for round in 0..rounds {
        let (mut env_s, mut raw_s, mut steps, mut phys) = (0.0, 0.0, 0usize, 0u64);
        for seed in 0..episodes {
            let ep = run_episode(env, &mut expert, seed)?;
            let (s, qpos) = replay(&mut raw, &ep, substeps)?;
            identical &= qpos == ep.qpos;
            env_s += ep.env_s;
            raw_s += s;
            steps += ep.steps;
            phys += ep.log.substeps;
            qp += ep.log.qp_solves;
            iters += ep.log.qp_iterations;
        }
        substeps_total += phys;
        env_rates.push(phys as f64 / env_s);
        ctrl_rates.push(steps as f64 / env_s);
        raw_rates.push(phys as f64 / raw_s);
        println!(
            "  round {round}: env {:.0} physics steps/s ({:.0} control steps/s), raw replay {:.0}",
            env_rates[round], ctrl_rates[round], raw_rates[round]
        );
    }
    if !identical {
        return Err(format!("{name}: the replay left the env's trajectory").into());
    }
    let (env_rate, raw_rate) = (median(env_rates), median(raw_rates));
    Ok(format!(
        "| {name} | {raw_rate:.0} | {env_rate:.0} | {:.3} | {:.0} | {qp} / {substeps_total} ({:.2}%) | {:.1} |",
        env_rate / raw_rate,
        median(ctrl_rates),
        100.0 * qp as f64 / substeps_total.max(1) as f64,
        iters as f64 / qp.max(1) as f64
    ))
}
