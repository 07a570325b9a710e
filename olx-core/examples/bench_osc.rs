//! Cost of the operational-space controller in the physics loop of the Panda
//! (`models/panda.xml`, 500 Hz), against raw `mj_step` of the same model in the same run.
//!
//! ```text
//! cargo run --release -p olx-core --example bench_osc [-- STEPS ROUNDS]
//! ```
//!
//! Each round starts every loop from the home keyframe and runs `STEPS` physics steps:
//! - the baseline: raw `mj_step` replaying the torques the 10 cm OSC run below wrote, so it
//!   integrates the very same trajectory (checked bit for bit) without any controller;
//! - raw `mj_step` with the home gravity-compensation torques held fixed (the arm nearly still);
//! - OSC fast path: `step1`, read the arm state, closed-form OSC (QP only if a limit binds),
//!   write the torques, `step2`, reaching a target 10 cm away;
//! - OSC fast path toward a far target (the torque limits bind, so the QP runs);
//! - OSC always QP: the same with the Clarabel QP on every step;
//! - and, to separate the controller's cost from the loop's, the split step with the state read
//!   and gravity-compensation torques but no controller.
//!
//! The loops alternate their order per round so load changes on a shared machine hit all
//! alike; the report gives median steps/s, the ratio to raw, and the median times of one
//! closed-form solve, one QP solve and one state read, timed on the states of the runs.

use std::sync::Arc;
use std::time::Instant;

use olx_core::control::{Arm, ArmState, Osc, OscConfig, OscPath, OscTarget};
use olx_core::mj::{sys, Data, Model};

const MODEL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/panda.xml");

fn median(values: &mut [f64]) -> f64 {
    values.sort_by(|a, b| a.total_cmp(b));
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

/// Steps/s of raw `mj_step` from home with fixed torques.
fn raw_rate(data: &mut Data, home_ctrl: &[f64], steps: usize) -> Result<f64, olx_core::mj::Error> {
    data.reset_keyframe("home")?;
    data.set_ctrl(home_ctrl)?;
    let m = data.model().as_raw();
    let d = data.as_raw_mut();
    let start = Instant::now();
    for _ in 0..steps {
        // SAFETY: model and data are valid and belong together; the Panda steps from home
        // without mju_error (its tests check this).
        unsafe { sys::mj_step(m, d) };
    }
    Ok(steps as f64 / start.elapsed().as_secs_f64())
}

/// Steps/s of raw `mj_step` from home replaying recorded controls (`nu` per step); also
/// returns the final qpos.
fn replay_rate(
    data: &mut Data,
    ctrls: &[f64],
    steps: usize,
) -> Result<(f64, Vec<f64>), olx_core::mj::Error> {
    data.reset_keyframe("home")?;
    let nu = data.model().nu();
    let m = data.model().as_raw();
    let start = Instant::now();
    for i in 0..steps {
        data.ctrl_mut()
            .copy_from_slice(&ctrls[i * nu..(i + 1) * nu]);
        // SAFETY: as in `raw_rate`.
        unsafe { sys::mj_step(m, data.as_raw_mut()) };
    }
    let rate = steps as f64 / start.elapsed().as_secs_f64();
    Ok((rate, data.qpos().to_vec()))
}

/// The controls the OSC loop writes on each of `steps` steps from home, and the final qpos.
fn record_ctrls(
    data: &mut Data,
    arm: &Arm<7>,
    osc: &Osc<7>,
    target: &OscTarget,
    steps: usize,
) -> Result<(Vec<f64>, Vec<f64>), Box<dyn std::error::Error>> {
    data.reset_keyframe("home")?;
    let mut ctrls = Vec::with_capacity(steps * data.model().nu());
    for _ in 0..steps {
        data.step1()?;
        let cmd = osc.compute(&arm.state(data)?, target)?;
        arm.apply(data, &cmd.tau)?;
        ctrls.extend_from_slice(data.ctrl());
        data.step2()?;
    }
    Ok((ctrls, data.qpos().to_vec()))
}

/// Steps/s of the split step with the state read and the home torques, no controller: what the
/// OSC loop costs apart from the controller itself.
fn split_rate(
    data: &mut Data,
    arm: &Arm<7>,
    steps: usize,
) -> Result<f64, Box<dyn std::error::Error>> {
    data.reset_keyframe("home")?;
    let start = Instant::now();
    for _ in 0..steps {
        data.step1()?;
        let state = arm.state(data)?;
        arm.apply(data, &state.bias.into())?;
        data.step2()?;
    }
    Ok(steps as f64 / start.elapsed().as_secs_f64())
}

struct Run {
    rate: f64,
    qp_steps: usize,
    states: Vec<ArmState<7>>,
    /// Mean time per step of state read + OSC + torque write, timed inside the loop (µs).
    controller_us: f64,
}

/// Steps/s of the OSC loop from home; keeps every 50th arm state for the solve timings.
fn osc_rate(
    data: &mut Data,
    arm: &Arm<7>,
    osc: &Osc<7>,
    target: &OscTarget,
    steps: usize,
) -> Result<Run, Box<dyn std::error::Error>> {
    data.reset_keyframe("home")?;
    let mut qp_steps = 0;
    let mut states = Vec::new();
    let mut controller = 0.0;
    let start = Instant::now();
    for i in 0..steps {
        data.step1()?;
        let t = Instant::now();
        let state = arm.state(data)?;
        let cmd = osc.compute(&state, target)?;
        arm.apply(data, &cmd.tau)?;
        controller += t.elapsed().as_secs_f64();
        data.step2()?;
        if matches!(cmd.path, OscPath::Qp { .. }) {
            qp_steps += 1;
        }
        if i % 50 == 0 {
            states.push(state);
        }
    }
    let rate = steps as f64 / start.elapsed().as_secs_f64();
    Ok(Run {
        rate,
        qp_steps,
        states,
        controller_us: controller / steps as f64 * 1e6,
    })
}

/// Median time (µs) of `f` over the states, each timed `reps` times.
fn median_us<T>(states: &[ArmState<7>], reps: usize, mut f: impl FnMut(&ArmState<7>) -> T) -> f64 {
    let mut times = Vec::with_capacity(states.len() * reps);
    for s in states {
        for _ in 0..reps {
            let t = Instant::now();
            std::hint::black_box(f(std::hint::black_box(s)));
            times.push(t.elapsed().as_secs_f64() * 1e6);
        }
    }
    median(&mut times)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let steps: usize = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(1_000);
    let rounds: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(7);
    let model = Arc::new(Model::from_xml_path(MODEL)?);
    let arm = Arm::panda(&model)?;
    let mut data = Data::new(&model)?;
    data.reset_keyframe("home")?;
    data.forward()?;
    let home_state = arm.state(&data)?;
    let mut home_ctrl = vec![0.0; model.nu()];
    home_ctrl[..7].copy_from_slice(home_state.bias.as_slice());
    let posture: [f64; 7] = home_state.q.into();
    let fast = Osc::new(OscConfig::default(), *arm.limits(), posture)?;
    let always_qp = Osc::new(
        OscConfig {
            fast_path: false,
            ..OscConfig::default()
        },
        *arm.limits(),
        posture,
    )?;
    let target = OscTarget::hold(home_state.pose.offset([0.06, 0.0, -0.08], [0.0; 3])?);

    // Far enough that the torque limits bind for the first part of the motion.
    let far = OscTarget::hold(
        home_state
            .pose
            .offset([0.0, 0.35, -0.25], [0.0, 0.0, 1.0])?,
    );

    println!(
        "olx bench_osc: Panda at {} Hz, {steps} steps per loop, {rounds} alternating rounds",
        (1.0 / model.timestep()).round()
    );
    // The baseline: raw mj_step along the very trajectory of the 10 cm OSC run, its torques
    // replayed; the split step integrates exactly as mj_step, so the final states match.
    let (ctrls, osc_final) = record_ctrls(&mut data, &arm, &fast, &target, steps)?;
    let (_, replay_final) = replay_rate(&mut data, &ctrls, steps)?;
    let identical = osc_final
        .iter()
        .zip(&replay_final)
        .all(|(a, b)| a.to_bits() == b.to_bits());
    println!("replayed trajectory bit-identical to the OSC run: {identical}");
    const NAMES: [&str; 6] = [
        "raw mj_step, replayed OSC torques",
        "raw mj_step, fixed torques",
        "step1/state/step2, no controller",
        "OSC fast path, 10 cm target",
        "OSC fast path, far target",
        "OSC QP every step, 10 cm target",
    ];
    const N_LOOPS: usize = NAMES.len();
    let mut rates: [Vec<f64>; N_LOOPS] = Default::default();
    let mut ratios: [Vec<f64>; N_LOOPS] = Default::default();
    let mut qp_steps = [0usize; N_LOOPS];
    let mut controller_us: [Vec<f64>; N_LOOPS] = Default::default();
    let mut states = Vec::new();
    // Warm-up.
    raw_rate(&mut data, &home_ctrl, steps / 4 + 1)?;
    osc_rate(&mut data, &arm, &fast, &target, steps / 4 + 1)?;
    for round in 0..rounds {
        let mut order = [0, 1, 2, 3, 4, 5];
        if round % 2 == 1 {
            order.reverse();
        }
        let mut got = [0.0; N_LOOPS];
        for &k in &order {
            got[k] = match k {
                0 => replay_rate(&mut data, &ctrls, steps)?.0,
                1 => raw_rate(&mut data, &home_ctrl, steps)?,
                2 => split_rate(&mut data, &arm, steps)?,
                _ => {
                    let (osc, tgt) = match k {
                        3 => (&fast, &target),
                        4 => (&fast, &far),
                        _ => (&always_qp, &target),
                    };
                    let run = osc_rate(&mut data, &arm, osc, tgt, steps)?;
                    qp_steps[k] += run.qp_steps;
                    controller_us[k].push(run.controller_us);
                    if k == 3 && round == 0 {
                        states = run.states;
                    }
                    run.rate
                }
            };
        }
        for k in 0..N_LOOPS {
            rates[k].push(got[k]);
            ratios[k].push(got[k] / got[0]);
        }
    }
    let raw_med = median(&mut rates[0].clone());
    println!(
        "{:<34} {:>10} {:>8} {:>8} {:>12} {:>14}",
        "loop", "steps/s", "ratio", "paired", "QP steps", "ctrl us/step"
    );
    for k in 0..N_LOOPS {
        let med = median(&mut rates[k]);
        println!(
            "{:<34} {:>10.0} {:>8.3} {:>8.3} {:>12} {:>14}",
            NAMES[k],
            med,
            med / raw_med,
            median(&mut ratios[k]),
            if k >= 3 {
                format!("{}/{}", qp_steps[k], steps * rounds)
            } else {
                "-".to_string()
            },
            if k >= 3 {
                format!("{:.2}", median(&mut controller_us[k]))
            } else {
                "-".to_string()
            }
        );
    }

    let reps = 20;
    let cf = median_us(&states, reps, |s| {
        fast.closed_form(s, &target).map(|c| c.tau)
    });
    let qp = median_us(&states, reps, |s| fast.solve_qp(s, &target).map(|c| c.tau));
    let compute = median_us(&states, reps, |s| fast.compute(s, &target).map(|c| c.tau));
    data.reset_keyframe("home")?;
    data.forward()?;
    let read = median_us(&states[..1], reps * states.len(), |_| {
        arm.state(&data).map(|s| s.q)
    });
    println!(
        "median over {} states x {reps}: closed form {cf:.2} us, fast-path compute \
         {compute:.2} us, QP {qp:.1} us ({:.0}x), state read {read:.2} us",
        states.len(),
        qp / cf
    );
    Ok(())
}
