//! Train a diffusion policy on the toy history task, then roll it out in batch from the saved
//! checkpoint and print the held-out action error.
//!
//! ```text
//! cargo run --release -p olx-policy --example train_toy -- [OUT_DIR] [T_O]
//! ```
//! The dataset is in memory (`olx_policy::train::toy`); any `BatchSource` (e.g. a Zarr-backed
//! sampler) plugs into the same `Trainer`.

use candle_core::Device;
use olx_policy::config::TrainConfig;
use olx_policy::policy::{EnvObs, Policy};
use olx_policy::train::mlp_denoiser::MlpDenoiserConfig;
use olx_policy::train::toy::history_task;
use olx_policy::train::{InMemoryEpisodes, Trainer};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    olx_policy::device::pin_cpu_matmul_threads();
    let mut args = std::env::args().skip(1);
    let out = args.next().unwrap_or_else(|| "runs/train_toy".into());
    let t_o: usize = args.next().map(|s| s.parse()).transpose()?.unwrap_or(8);
    let t_p = 4;
    let horizon = t_o + t_p - 1;
    let (len, period) = (24, 8);

    // Data: 160 training episodes, 48 held out.
    let train = InMemoryEpisodes::new(
        history_task(160, len, period, 1),
        3,
        1,
        t_o,
        horizon,
        t_p - 1,
    )?;
    let test = history_task(48, len, period, 2);

    // Model and training config (laptop preset, shortened).
    let mut model = MlpDenoiserConfig::small(t_o, horizon, 1, 3);
    model.hidden = 256;
    let mut cfg = TrainConfig::laptop();
    cfg.num_epochs = 30;
    cfg.batch_size = 64;
    cfg.warmup_steps = 50;
    cfg.optimizer.lr = 3e-3;
    cfg.ema.max_value = 0.99;
    let mut trainer = Trainer::new(model, cfg, &train, &out, Device::Cpu)?;
    let report = trainer.train(&train, None, None)?;
    println!(
        "trained {} epochs / {} steps, last loss {:.4}, best checkpoint {:?}",
        report.epochs_done,
        report.global_step,
        report.history.last().map_or(f64::NAN, |r| r.train_loss),
        report.best.as_ref().map(|b| &b.dir_name)
    );

    // Batched rollout of all held-out episodes from the saved checkpoint.
    let mut policy = Policy::<MlpDenoiserConfig>::load(&report.latest)?;
    policy.set_exec_horizon(1)?;
    policy.reset(test.len());
    let (mut se, mut n) = (0f64, 0usize);
    for t in 0..len {
        let obs: Vec<EnvObs> = test
            .iter()
            .map(|e| EnvObs::low_dim(e.obs[3 * t..3 * t + 3].to_vec()))
            .collect();
        let chunk = policy.act(&obs)?;
        for (i, e) in test.iter().enumerate() {
            se += ((chunk.action(i, 0)[0] - e.action[t]) as f64).powi(2);
            n += 1;
        }
    }
    println!(
        "T_o = {t_o}: held-out action MSE {:.4} over {n} steps",
        se / n as f64
    );
    Ok(())
}
