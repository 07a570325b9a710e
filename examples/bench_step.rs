//! Physics step rate: `olx_core::mj::Data::step` (guarded C call + warning-counter diff) against
//! a raw `mj_step` loop on the same model, in the same run.
//!
//! ```text
//! cargo run --release --example bench_step [-- STEPS ROUNDS]
//! ```
//! For each model, a raw `mjData` and a `Data` start from the same state and advance in lockstep:
//! each round times `STEPS` steps of one, then of the other (alternating which goes first), so
//! load changes on a shared machine hit both alike. The report gives the median steps/s of each,
//! the ratio of the medians and the median of the per-round ratios; the two final states must
//! be bit-identical.

use std::sync::Arc;
use std::time::Instant;

use olx_core::mj::{sys, Data, Model};

const MODELS: [&str; 4] = [
    "/usr/share/mujoco/model/humanoid/humanoid.xml",
    "/usr/share/mujoco/model/slider_crank/slider_crank.xml",
    "/usr/share/mujoco/model/tendon_arm/arm26.xml",
    "/usr/share/mujoco/model/mug/mug.xml",
];

/// A raw `mjData` for the baseline loop, freed on drop.
struct RawData {
    m: *const sys::mjModel,
    d: *mut sys::mjData,
}

impl RawData {
    fn new(model: &Model) -> RawData {
        let m = model.as_raw();
        // SAFETY: the model is valid and outlives this value (both live in `main`).
        let d = unsafe { sys::mj_makeData(m) };
        assert!(!d.is_null(), "mj_makeData failed");
        RawData { m, d }
    }

    /// Steps/s of `steps` raw `mj_step` calls.
    fn rate(&mut self, steps: usize) -> f64 {
        let start = Instant::now();
        for _ in 0..steps {
            // SAFETY: model and data are valid and belong together. The sample models step
            // without mju_error (olx-core's tests check this); if one did not, olx's fallback
            // handler would abort with the message.
            unsafe { sys::mj_step(self.m, self.d) };
        }
        steps as f64 / start.elapsed().as_secs_f64()
    }

    fn qpos(&self, nq: usize) -> Vec<f64> {
        // SAFETY: d->qpos holds nq values.
        unsafe { std::slice::from_raw_parts((*self.d).qpos, nq).to_vec() }
    }
}

impl Drop for RawData {
    fn drop(&mut self) {
        // SAFETY: made by mj_makeData, freed once.
        unsafe { sys::mj_deleteData(self.d) }
    }
}

/// Steps/s of `steps` calls of `Data::step`.
fn wrapper_rate(data: &mut Data, steps: usize) -> f64 {
    let start = Instant::now();
    for _ in 0..steps {
        if let Err(e) = data.step() {
            panic!("{}: step failed: {e}", data.model().origin());
        }
    }
    steps as f64 / start.elapsed().as_secs_f64()
}

fn median(values: &mut [f64]) -> f64 {
    values.sort_by(|a, b| a.total_cmp(b));
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let steps: usize = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(2_000);
    let rounds: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(21);
    println!("olx bench_step: {steps} steps per timing, {rounds} alternating rounds");
    println!(
        "{:<14} {:>14} {:>14} {:>12} {:>14}",
        "model", "raw mj_step/s", "Data::step/s", "ratio", "paired ratio"
    );
    for path in MODELS {
        let model = Arc::new(Model::from_xml_path(path)?);
        // Fewer steps for the big model so that every model takes similar time.
        let n = if model.nbody() > 500 {
            (steps / 20).max(1)
        } else {
            steps
        };
        // Both simulations start from the same state and take the same steps, so every round
        // times the same physics; the final states are compared below.
        let mut raw = RawData::new(&model);
        let mut data = Data::new(&model)?;
        raw.rate(n / 4 + 1);
        wrapper_rate(&mut data, n / 4 + 1);
        let (mut raw_rates, mut wrapped_rates, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
        for round in 0..rounds {
            let (r, w) = if round % 2 == 0 {
                let r = raw.rate(n);
                (r, wrapper_rate(&mut data, n))
            } else {
                let w = wrapper_rate(&mut data, n);
                (raw.rate(n), w)
            };
            raw_rates.push(r);
            wrapped_rates.push(w);
            ratios.push(w / r);
        }
        let same = raw
            .qpos(model.nq())
            .iter()
            .map(|v| v.to_bits())
            .eq(data.qpos().iter().map(|v| v.to_bits()));
        assert!(same, "{path}: wrapper and raw loop diverged");
        let (raw_med, wrapped_med) = (median(&mut raw_rates), median(&mut wrapped_rates));
        let name = std::path::Path::new(path)
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or(path);
        println!(
            "{:<14} {:>14.0} {:>14.0} {:>12.3} {:>14.3}",
            name,
            raw_med,
            wrapped_med,
            wrapped_med / raw_med,
            median(&mut ratios)
        );
    }
    Ok(())
}
