//! Cost of the operational-space controller in the physics loop of the Panda
//! (`models/panda.xml`, 500 Hz), against raw `mj_step` of the same model in the same run.
//!
//! ```text
//! cargo run --release -p olx-core --example bench_osc [-- STEPS ROUNDS]
//! ```
//!
//! Each round starts every loop from the home keyframe and runs `STEPS` physics steps:
//! - raw: `mj_step` with the home gravity-compensation torques held fixed (no controller);
//! - OSC fast path: `step1`, read the arm state, closed-form OSC (QP only if a limit binds),
//!   write the torques, `step2`, reaching a target 10 cm away;
//! - OSC always QP: the same with the Clarabel QP on every step.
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

struct Run {
    rate: f64,
    qp_steps: usize,
    states: Vec<ArmState<7>>,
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
    let start = Instant::now();
    for i in 0..steps {
        data.step1()?;
        let state = arm.state(data)?;
        let cmd = osc.compute(&state, target)?;
        arm.apply(data, &cmd.tau)?;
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

    println!(
        "olx bench_osc: Panda at {} Hz, {steps} steps per loop, {rounds} alternating rounds",
        (1.0 / model.timestep()).round()
    );
    let (mut raw, mut fast_rates, mut qp_rates) = (Vec::new(), Vec::new(), Vec::new());
    let (mut fast_ratio, mut qp_ratio) = (Vec::new(), Vec::new());
    let mut states = Vec::new();
    let mut fast_qp_steps = 0;
    // Warm-up.
    raw_rate(&mut data, &home_ctrl, steps / 4 + 1)?;
    osc_rate(&mut data, &arm, &fast, &target, steps / 4 + 1)?;
    for round in 0..rounds {
        let (r, f, q) = if round % 2 == 0 {
            let r = raw_rate(&mut data, &home_ctrl, steps)?;
            let f = osc_rate(&mut data, &arm, &fast, &target, steps)?;
            let q = osc_rate(&mut data, &arm, &always_qp, &target, steps)?;
            (r, f, q)
        } else {
            let q = osc_rate(&mut data, &arm, &always_qp, &target, steps)?;
            let f = osc_rate(&mut data, &arm, &fast, &target, steps)?;
            let r = raw_rate(&mut data, &home_ctrl, steps)?;
            (r, f, q)
        };
        raw.push(r);
        fast_rates.push(f.rate);
        qp_rates.push(q.rate);
        fast_ratio.push(f.rate / r);
        qp_ratio.push(q.rate / r);
        fast_qp_steps += f.qp_steps;
        if round == 0 {
            states = f.states;
        }
    }
    let raw_med = median(&mut raw);
    println!(
        "{:<34} {:>12} {:>10} {:>14}",
        "loop", "steps/s", "ratio", "paired ratio"
    );
    println!(
        "{:<34} {:>12.0} {:>10.3} {:>14}",
        "raw mj_step", raw_med, 1.0, "-"
    );
    for (name, rates, ratios) in [
        (
            "OSC fast path (closed form first)",
            &mut fast_rates,
            &mut fast_ratio,
        ),
        ("OSC, QP every step", &mut qp_rates, &mut qp_ratio),
    ] {
        let med = median(rates);
        println!(
            "{:<34} {:>12.0} {:>10.3} {:>14.3}",
            name,
            med,
            med / raw_med,
            median(ratios)
        );
    }
    println!(
        "fast path: the QP ran on {fast_qp_steps} of {} steps",
        steps * rounds
    );

    let reps = 20;
    let cf = median_us(&states, reps, |s| {
        fast.closed_form(s, &target).map(|c| c.tau)
    });
    let qp = median_us(&states, reps, |s| fast.solve_qp(s, &target).map(|c| c.tau));
    data.reset_keyframe("home")?;
    data.forward()?;
    let read = median_us(&states[..1], reps * states.len(), |_| {
        arm.state(&data).map(|s| s.q)
    });
    println!(
        "median over {} states x {reps}: closed form {cf:.2} us, QP {qp:.1} us ({:.0}x), \
         state read {read:.2} us",
        states.len(),
        qp / cf
    );
    Ok(())
}
