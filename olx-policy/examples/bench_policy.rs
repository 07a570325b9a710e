//! Speed of the Diffusion Policy U-Nets in candle, against the same networks in PyTorch.
//!
//! Prints, for the laptop `[64, 128, 256]` and paper `[256, 512, 1024]` FiLM U-Nets (low-dim
//! conditioning, horizon 16): the training step time (forward + ε-MSE + backward + olx's AdamW step,
//! batch 64) and the DDIM-10 inference latency (10 network evaluations + the DDIM arithmetic) at
//! batch 1 and batch 50. Medians of `--rounds` runs after one warm-up.
//!
//! With `--torch <python>` it also runs `bench/torch_reference.py` with that interpreter (same
//! thread count) in the same process run and prints the candle/PyTorch ratios.
//!
//! ```text
//! cargo run --release -p olx-policy --example bench_policy -- [--quick] [--rounds 3] [--torch PYTHON_WITH_TORCH]
//! ```
//!
//! On a GPU: `--device cuda:0` (olx-policy built with `--features cuda`) runs both sides
//! there. Every timing waits for the device to finish. `--bf16` runs both sides under bf16
//! autocast as the paper trains (candle: `olx_policy::autocast`, PyTorch: `torch.autocast`), and
//! candle also in f32 in the same run, printing its bf16 / f32 ratios.
//!
//! candle's matmul thread count is pinned first (`olx_policy::device::pin_cpu_matmul_threads`,
//! as the `olx` binary does); `--unpinned` leaves it to candle, which then re-reads
//! `/proc/cpuinfo` at every product.
//!
//! `--infer` instead times the inference API on the laptop net (FiLM `[64, 128, 256]`, low-dim,
//! `T_o = 2`, horizon 16, from a checkpoint trained for one epoch on a toy task) at batch 1 and
//! 50: `Policy::act_subset` against the bare DDIM-10 pass on a prebuilt conditioning (its floor;
//! the difference is the per-call overhead), and `Policy::observe_subset` (a frame between two
//! refills) against what it replaces, a prediction whose actions are discarded.

use candle_core::{DType, Device, Result, Tensor};
use candle_nn::{VarBuilder, VarMap};
use olx_policy::autocast::with_autocast;
use olx_policy::nn::SharedRng;
use olx_policy::train::optim::{AdamW, AdamWConfig};
use olx_policy::unet::{ConditionalUnet1d, UnetCond, UnetConfig, UnetKind};
use std::time::Instant;

mod torch_twin;

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

const HORIZON: usize = 16;
const TRAIN_BATCH: usize = 64;

/// ᾱ_t of the squaredcos_cap_v2 schedule with 100 steps.
fn alphas_cumprod() -> Vec<f64> {
    let f = |t: f64| {
        ((t + 0.008) / 1.008 * std::f64::consts::FRAC_PI_2)
            .cos()
            .powi(2)
    };
    let mut a = 1.0;
    (0..100)
        .map(|i| {
            let beta = (1.0 - f((i + 1) as f64 / 100.0) / f(i as f64 / 100.0)).min(0.999);
            a *= 1.0 - beta;
            a
        })
        .collect()
}

struct Case {
    name: &'static str,
    dims: Vec<usize>,
    action_dim: usize,
    cond_dim: usize,
    dsed: usize,
}

/// The three timings `bench` returns, in order.
const MEASURES: [&str; 3] = [
    "train step, batch 64",
    "DDIM-10, batch 1",
    "DDIM-10, batch 50",
];

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// Median milliseconds of `rounds` calls of `f` after one warm-up, each waited for on `dev`
/// (a GPU runs asynchronously).
fn timed(dev: &Device, rounds: usize, mut f: impl FnMut() -> Result<()>) -> Result<f64> {
    f()?;
    dev.synchronize()?;
    let mut ts = Vec::with_capacity(rounds);
    for _ in 0..rounds {
        let t0 = Instant::now();
        f()?;
        dev.synchronize()?;
        ts.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    Ok(median(ts))
}

fn ddim(
    net: &ConditionalUnet1d,
    cond: &Tensor,
    da: usize,
    acp: &[f64],
    rng: &SharedRng,
) -> Result<Tensor> {
    let b = cond.dim(0)?;
    let dev = cond.device();
    let mut x = Tensor::randn(0f32, 1.0, (b, HORIZON, da), dev)?;
    let steps: Vec<usize> = (0..10).rev().map(|i| i * 10).collect();
    for (i, &t) in steps.iter().enumerate() {
        let tt = Tensor::full(t as u32, b, dev)?;
        let eps = net.forward(&x, &tt, UnetCond::Global(cond), false, rng)?;
        let a_t = acp[t];
        let a_prev = steps.get(i + 1).map_or(1.0, |&p| acp[p]);
        let x0 = ((&x - (eps * (1.0 - a_t).sqrt())?)? / a_t.sqrt())?.clamp(-1f32, 1f32)?;
        let eps = ((&x - (&x0 * a_t.sqrt())?)? / (1.0 - a_t).sqrt())?;
        x = ((x0 * a_prev.sqrt())? + (eps * (1.0 - a_prev).sqrt())?)?;
    }
    Ok(x)
}

fn bench(case: &Case, rounds: usize, dev: &Device, low: Option<DType>) -> Result<[f64; 3]> {
    with_autocast(low, || bench_in(case, rounds, dev, low))
}

fn bench_in(case: &Case, rounds: usize, dev: &Device, low: Option<DType>) -> Result<[f64; 3]> {
    let dev = dev.clone();
    let cfg = UnetConfig {
        input_dim: case.action_dim,
        down_dims: case.dims.clone(),
        kernel_size: 5,
        n_groups: 8,
        diffusion_step_embed_dim: case.dsed,
        kind: UnetKind::Film {
            global_cond_dim: case.cond_dim,
            cond_predict_scale: true,
        },
    };
    let map = VarMap::new();
    let net = ConditionalUnet1d::new(&cfg, VarBuilder::from_varmap(&map, DType::F32, &dev))?;
    // olx's own AdamW (what its trainer steps with), at Diffusion Policy's settings.
    let params = AdamWConfig {
        lr: 1e-4,
        beta1: 0.95,
        beta2: 0.999,
        eps: 1e-8,
        weight_decay: 1e-6,
    };
    let vars = map
        .data()
        .lock()
        .map_err(|_| candle_core::Error::Msg("variable map lock poisoned".into()))?
        .clone()
        .into_iter()
        .collect();
    let err = |e: olx_policy::error::PolicyError| candle_core::Error::Msg(e.to_string());
    let mut opt = AdamW::new(vars, params).map_err(err)?;
    let acp = alphas_cumprod();
    let rng = SharedRng::new(0);
    let da = case.action_dim;
    let train = timed(&dev, rounds, || {
        let x0 = Tensor::randn(0f32, 1.0, (TRAIN_BATCH, HORIZON, da), &dev)?;
        let cond = Tensor::randn(0f32, 1.0, (TRAIN_BATCH, case.cond_dim), &dev)?;
        let noise = Tensor::randn(0f32, 1.0, (TRAIN_BATCH, HORIZON, da), &dev)?;
        let ts: Vec<u32> = (0..TRAIN_BATCH)
            .map(|_| (rng.uniform() * 100.0) as u32)
            .collect();
        let sa: Vec<f32> = ts.iter().map(|&t| acp[t as usize].sqrt() as f32).collect();
        let sb: Vec<f32> = ts
            .iter()
            .map(|&t| (1.0 - acp[t as usize]).sqrt() as f32)
            .collect();
        let sa = Tensor::from_vec(sa, (TRAIN_BATCH, 1, 1), &dev)?;
        let sb = Tensor::from_vec(sb, (TRAIN_BATCH, 1, 1), &dev)?;
        let noisy = (x0.broadcast_mul(&sa)? + noise.broadcast_mul(&sb)?)?;
        let t = Tensor::from_vec(ts, TRAIN_BATCH, &dev)?;
        let pred = net.forward(&noisy, &t, UnetCond::Global(&cond), true, &rng)?;
        let loss = (pred - &noise)?.sqr()?.mean_all()?;
        opt.step(&loss.backward()?, 1e-4).map_err(err)
    })?;
    let mut out = [train, 0.0, 0.0];
    // Inference runs as a loaded policy's does (`checkpoint::load_frozen_model`): on the
    // trained weights as constants, so the convolutions keep their reordered weights.
    let constants = map
        .data()
        .lock()
        .map_err(|_| candle_core::Error::Msg("variable map lock poisoned".into()))?
        .iter()
        .map(|(name, var)| (name.clone(), var.as_tensor().detach()))
        .collect();
    let frozen =
        ConditionalUnet1d::new(&cfg, VarBuilder::from_tensors(constants, DType::F32, &dev))?;
    for (slot, b) in [(1, 1usize), (2, 50)] {
        let cond = Tensor::randn(0f32, 1.0, (b, case.cond_dim), &dev)?;
        out[slot] = timed(&dev, rounds, || {
            ddim(&frozen, &cond, da, &acp, &rng).map(|_| ())
        })?;
    }
    let n: usize = map.all_vars().iter().map(|v| v.elem_count()).sum();
    println!(
        "{} ({}): params {n}  train step (batch {TRAIN_BATCH}) {:.1} ms  DDIM-10 batch 1 {:.1} ms  batch 50 {:.1} ms",
        case.name,
        if low.is_some() { "bf16 autocast" } else { "f32" },
        out[0],
        out[1],
        out[2]
    );
    Ok(out)
}

fn torch_results(
    python: &str,
    rounds: usize,
    quick: bool,
    device: &str,
    bf16: bool,
) -> Option<Vec<(String, [f64; 3])>> {
    let mut args: Vec<String> = ["--threads", "2", "--rounds"].map(String::from).to_vec();
    args.push(rounds.to_string());
    if quick {
        args.push("--quick".into());
    }
    args.extend(["--device".to_string(), device.to_string()]);
    if bf16 {
        args.push("--bf16".into());
    }
    // RESULT <network> <train ms> <DDIM b1 ms> <DDIM b50 ms>
    let results = torch_twin::run(python, "torch_reference.py", &args)?;
    let p = |s: &str| s.parse::<f64>().unwrap_or(f64::NAN);
    Some(
        results
            .iter()
            .filter_map(|r| match r.split_whitespace().collect::<Vec<_>>()[..] {
                [name, a, b, c] => Some((name.to_string(), [p(a), p(b), p(c)])),
                _ => None,
            })
            .collect(),
    )
}

/// The `--infer` mode (see the module doc).
fn bench_inference(rounds: usize) -> std::result::Result<(), Box<dyn std::error::Error>> {
    use olx_policy::config::TrainConfig;
    use olx_policy::net::NetConfig;
    use olx_policy::noise_model::{FrameFeatures, NoiseModel};
    use olx_policy::policy::{sample_ddim, DiffusionPolicy, EnvObs};
    use olx_policy::scheduler::{Ddim, NoiseSchedule};
    use olx_policy::train::rng::SeededRng;
    use olx_policy::train::toy::reach_task;
    use olx_policy::train::{InMemoryEpisodes, Trainer};

    let dir = tempfile::tempdir()?;
    let net = NetConfig::laptop_lowdim(2, 2, 2);
    let src = InMemoryEpisodes::new(reach_task(4, 20, 1), 2, 2, 2, net.horizon, 7)?;
    let mut cfg = TrainConfig::laptop();
    cfg.num_epochs = 1;
    cfg.batch_size = 16;
    cfg.val_batch_size = 16;
    cfg.progress = false;
    let ckpt = Trainer::new(net, cfg, &src, dir.path(), Device::Cpu)?
        .train(&src, None, None)?
        .latest;
    let mut policy = DiffusionPolicy::load(&ckpt)?;
    let meta = policy.meta().clone();
    let ddim = Ddim::new(
        NoiseSchedule::new(meta.train.scheduler.clone())?,
        meta.train.num_inference_steps,
    )?;
    let model = olx_policy::checkpoint::load_model::<NetConfig>(
        &ckpt,
        olx_policy::checkpoint::WeightSet::Ema,
        &Device::Cpu,
    )?
    .model;
    println!("inference API, laptop net (FiLM [64,128,256], T_o 2, T 16), medians of {rounds}:");
    let frame = |e: usize, k: usize| EnvObs::low_dim(vec![0.01 * e as f32, 0.05 * k as f32]);
    for b in [1usize, 50] {
        let envs: Vec<usize> = (0..b).collect();
        policy.reset(b);
        let mut k = 0usize;
        let mut next = || {
            k += 1;
            envs.iter().map(|&e| frame(e, k)).collect::<Vec<_>>()
        };
        let hist = FrameFeatures {
            long: Tensor::zeros((b, 2, 2), DType::F32, &Device::Cpu)?,
            short: None,
        };
        let cond = model.condition(&hist, None, false)?;
        let mut rng = SeededRng::new(1);
        // Interleaved rounds (one warm-up), so load from other processes hits all three alike.
        let (mut act, mut bare, mut observe, mut ratio) = (vec![], vec![], vec![], vec![]);
        for round in 0..=rounds {
            let o = next();
            let t0 = Instant::now();
            policy.act_subset(&envs, &o)?;
            let ta = t0.elapsed().as_secs_f64() * 1e3;
            let noise = rng.randn(&[b, 16, 2], &Device::Cpu)?;
            let t0 = Instant::now();
            sample_ddim(&model, &ddim, &cond, &noise)?;
            let tb = t0.elapsed().as_secs_f64() * 1e3;
            let o = next();
            let t0 = Instant::now();
            policy.observe_subset(&envs, &o)?;
            let to = t0.elapsed().as_secs_f64() * 1e3;
            if round > 0 {
                act.push(ta);
                bare.push(tb);
                observe.push(to);
                ratio.push(ta / tb);
            }
        }
        let min = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
        let (act_min, bare_min, obs_min) = (min(&act), min(&bare), min(&observe));
        let (act, bare, observe, ratio) =
            (median(act), median(bare), median(observe), median(ratio));
        println!(
            "  batch {b:2}: act_subset median {act:.2} ms (min {act_min:.2}), bare DDIM-10 median \
             {bare:.2} ms (min {bare_min:.2}); act/bare per round median {ratio:.3}x"
        );
        println!(
            "            observe_subset median {observe:.3} ms (min {obs_min:.3}) vs a discarded \
             prediction {act:.2} ms: {:.0}x cheaper",
            act / observe
        );
    }
    Ok(())
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    // As the olx binary does: candle's matmuls stop re-reading /proc/cpuinfo. `--unpinned`
    // leaves candle as it comes, for comparison.
    if !args.iter().any(|a| a == "--unpinned") {
        olx_policy::device::pin_cpu_matmul_threads();
    }
    if args.iter().any(|a| a == "--infer") {
        let rounds = args
            .iter()
            .position(|a| a == "--rounds")
            .and_then(|i| args.get(i + 1))
            .and_then(|r| r.parse().ok())
            .unwrap_or(5usize)
            .max(1);
        return bench_inference(rounds).map_err(|e| candle_core::Error::Msg(e.to_string()));
    }
    let quick = args.iter().any(|a| a == "--quick");
    let arg = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let rounds = arg("--rounds")
        .and_then(|r| r.parse().ok())
        .unwrap_or(3usize)
        .max(1);
    let device_name = arg("--device").unwrap_or_else(|| "cpu".to_string());
    let dev = olx_policy::device::parse_device(&device_name)
        .map_err(|e| candle_core::Error::Msg(e.to_string()))?;
    let bf16 = args.iter().any(|a| a == "--bf16");
    println!(
        "candle {} threads (mimalloc, matmul threads {}), {device_name}, {}",
        candle_core::utils::get_num_threads(),
        if std::env::var_os("RAYON_NUM_THREADS").is_some() {
            "pinned"
        } else {
            "unpinned"
        },
        if bf16 {
            "bf16 autocast (and f32)"
        } else {
            "f32"
        }
    );
    let mut cases = vec![Case {
        name: "laptop [64,128,256]",
        dims: vec![64, 128, 256],
        action_dim: 2,
        cond_dim: 20,
        dsed: 64,
    }];
    if !quick {
        cases.push(Case {
            name: "paper [256,512,1024]",
            dims: vec![256, 512, 1024],
            action_dim: 10,
            cond_dim: 132,
            dsed: 128,
        });
    }
    let low = bf16.then_some(DType::BF16);
    let mut ours = Vec::new();
    for c in &cases {
        ours.push(bench(c, rounds, &dev, low)?);
    }
    if bf16 {
        let full: Vec<[f64; 3]> = cases
            .iter()
            .map(|c| bench(c, rounds, &dev, None))
            .collect::<Result<_>>()?;
        println!("\n| network | measure | candle f32 ms | candle bf16 ms | bf16 / f32 |\n|---|---|---|---|---|");
        for ((c, o), f) in cases.iter().zip(&ours).zip(&full) {
            for (i, m) in MEASURES.iter().enumerate() {
                println!(
                    "| {} | {m} | {:.1} | {:.1} | {:.2}× |",
                    c.name,
                    f[i],
                    o[i],
                    o[i] / f[i]
                );
            }
        }
    }
    if let Some(py) = arg("--torch") {
        if let Some(theirs) = torch_results(&py, rounds, quick, &device_name, bf16) {
            println!("\n| network | measure | PyTorch ms | candle ms | candle / PyTorch |\n|---|---|---|---|---|");
            for (c, o) in cases.iter().zip(&ours) {
                let key = c.name.split_whitespace().next().unwrap_or("");
                if let Some((_, t)) = theirs.iter().find(|(k, _)| k == key) {
                    for (i, m) in MEASURES.iter().enumerate() {
                        println!(
                            "| {} | {m} | {:.1} | {:.1} | {:.2}× |",
                            c.name,
                            t[i],
                            o[i],
                            o[i] / t[i]
                        );
                    }
                }
            }
        }
    }
    Ok(())
}
