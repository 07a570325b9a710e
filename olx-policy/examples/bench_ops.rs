//! Per-op speed of the Diffusion Policy U-Net's building blocks at a training step's shapes:
//! where candle's time goes against PyTorch's, op by op, and what olx's fused ops gain over
//! what they replace.
//!
//! Every timing is a forward and a backward through `sum(op(x) · w)` (gradients of the input
//! and of every weight) on f32 tensors of batch 64 at each U-Net level's channels `C` and
//! horizon `T` (laptop `[64, 128, 256]` at `T` 16, 8, 4; paper `[256, 512, 1024]`), the median
//! of `--rounds` runs after one warm-up. The ops:
//! - `conv1d k5`: `olx_policy::nn::Conv1d` `C → C`, kernel 5, padding 2 (an unfold and one
//!   matmul, `(B, T, C)` layout) — PyTorch's `nn.Conv1d` on `(B, C, T)`;
//! - `weight matrix k5`: that convolution's `(C, C, 5)` weight as its product's `(5C, C)` matrix
//!   (`olx_policy::nn::conv1d::weight_matrix`, rebuilt at every training step), against
//!   candle's `permute` + `reshape` (no PyTorch twin);
//! - `matmul (conv's)`: that convolution's product alone, `(B·T, 5C) × (5C, C)`, with both
//!   gradients — `torch.mm`;
//! - `group_norm 8`: `olx_policy::nn::GroupNorm` (8 groups, affine) — `nn.GroupNorm`;
//! - `mish`: `olx_policy::nn::mish` (fused) — `F.mish`; also against `mish_composed`;
//! - `gelu`: `olx_policy::nn::gelu` (fused) — `F.gelu`; also against candle's `gelu_erf`;
//! - `adamw + ema`: one optimizer step (`olx_policy::train::optim::AdamW`, Diffusion Policy's
//!   settings) and one EMA update over the laptop (4 159 874) and paper (64 887 690) U-Nets'
//!   parameter counts, as 64 Ki- and 1 Mi-element tensors — `torch.optim.AdamW` and
//!   diffusion_policy's `EMAModel` update (`mul_`, `add_` per parameter).
//!
//! ```text
//! cargo run --release -p olx-policy --example bench_ops -- [--rounds 20] [--quick] [--torch PYTHON_WITH_TORCH]
//! ```
//! `--quick`: the laptop levels only. `--torch` runs `bench/torch_ops.py` with that
//! interpreter on the same 2 threads in the same run and prints candle / PyTorch per row.

use candle_core::{DType, Device, Result, Tensor, Var};
use candle_nn::{VarBuilder, VarMap};
use olx_policy::nn::conv1d::weight_matrix;
use olx_policy::nn::{gelu, mish, mish_composed, Conv1d, GroupNorm};
use olx_policy::train::optim::{AdamW, AdamWConfig, Ema, EmaConfig};
use std::collections::BTreeMap;
use std::time::Instant;

mod torch_twin;

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

const BATCH: usize = 64;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// Median milliseconds of a forward and backward of `f` at `x`: `sum(f(x) · w)`, all
/// gradients (of `x` and of the vars `f` closes over).
fn time_fwd_bwd(f: &dyn Fn(&Tensor) -> Result<Tensor>, x: &Var, rounds: usize) -> Result<f64> {
    let w = Tensor::randn(0f32, 1.0, f(x.as_tensor())?.shape(), &Device::Cpu)?;
    let mut ts = Vec::new();
    for round in 0..=rounds {
        let t0 = Instant::now();
        let grads = (f(x.as_tensor())? * &w)?.sum_all()?.backward()?;
        std::hint::black_box(grads.get(x.as_tensor()));
        if round > 0 {
            ts.push(t0.elapsed().as_secs_f64() * 1e3);
        }
    }
    Ok(median(ts))
}

/// One timed row: the op, its shape, candle's time and, for a fused op, its baseline's.
struct Row {
    op: &'static str,
    shape: String,
    ms: f64,
    baseline: Option<(&'static str, f64)>,
}

fn input(shape: (usize, usize, usize)) -> Result<Var> {
    Var::from_tensor(&(Tensor::randn(0f32, 1.0, shape, &Device::Cpu)? * 2.0)?)
}

fn level_rows(c: usize, t: usize, rounds: usize) -> Result<Vec<Row>> {
    let dev = Device::Cpu;
    let shape = format!("C={c} T={t}");
    let map = VarMap::new();
    let vb = VarBuilder::from_varmap(&map, DType::F32, &dev);
    let conv = Conv1d::new(c, c, 5, 1, 2, true, vb.pp("conv"))?;
    let norm = GroupNorm::new(8, c, vb.pp("norm"))?;
    let x = input((BATCH, t, c))?;
    let mut rows = vec![
        Row {
            op: "conv1d k5",
            shape: shape.clone(),
            ms: time_fwd_bwd(&|x| conv.forward(x), &x, rounds)?,
            baseline: None,
        },
        Row {
            op: "group_norm 8",
            shape: shape.clone(),
            ms: time_fwd_bwd(&|x| norm.forward(x), &x, rounds)?,
            baseline: None,
        },
    ];
    // The convolution's weight as its product's matrix (rebuilt at every training step).
    let wv = Var::from_tensor(conv.weight())?;
    rows.push(Row {
        op: "weight matrix k5",
        shape: shape.clone(),
        ms: time_fwd_bwd(&weight_matrix, &wv, rounds)?,
        baseline: Some((
            "permute + reshape",
            time_fwd_bwd(&|w| w.permute((2, 1, 0))?.reshape((5 * c, c)), &wv, rounds)?,
        )),
    });
    // The convolution's product alone, with the gradient of its weight matrix too.
    let cols = input((1, BATCH * t, 5 * c))?;
    let wm = Var::from_tensor(&(Tensor::randn(0f32, 1.0, (5 * c, c), &dev)? * 0.05)?)?;
    rows.push(Row {
        op: "matmul (conv's)",
        shape: shape.clone(),
        ms: time_fwd_bwd(&|x| x.squeeze(0)?.matmul(wm.as_tensor()), &cols, rounds)?,
        baseline: None,
    });
    rows.push(Row {
        op: "mish",
        shape: shape.clone(),
        ms: time_fwd_bwd(&mish, &x, rounds)?,
        baseline: Some(("mish_composed", time_fwd_bwd(&mish_composed, &x, rounds)?)),
    });
    // The cross-attention U-Net's feed-forward runs GELU on 4C channels.
    let wide = input((BATCH, t, 4 * c))?;
    rows.push(Row {
        op: "gelu",
        shape: format!("C={} T={t}", 4 * c),
        ms: time_fwd_bwd(&gelu, &wide, rounds)?,
        baseline: Some((
            "candle gelu_erf",
            time_fwd_bwd(&|x| x.gelu_erf(), &wide, rounds)?,
        )),
    });
    Ok(rows)
}

/// `(op, shape) → ms` from `bench/torch_ops.py`, or `None` (with the reason on stderr).
fn torch_results(
    python: &str,
    rounds: usize,
    quick: bool,
) -> Option<BTreeMap<(String, String), f64>> {
    let mut args: Vec<String> = ["--threads", "2", "--rounds"].map(String::from).to_vec();
    args.push(rounds.to_string());
    if quick {
        args.push("--quick".into());
    }
    // RESULT <op>|<shape>|<ms>
    let results = torch_twin::run(python, "torch_ops.py", &args)?;
    Some(
        results
            .iter()
            .filter_map(|r| match r.split('|').collect::<Vec<_>>()[..] {
                [op, shape, ms] => Some((
                    (op.to_string(), shape.to_string()),
                    ms.parse().unwrap_or(f64::NAN),
                )),
                _ => None,
            })
            .collect(),
    )
}

/// Median milliseconds of one AdamW step plus one EMA update over `n_params` parameters in
/// tensors of `chunk` elements (gradients fixed, from one backward pass).
fn optimizer_row(name: &'static str, n_params: usize, chunk: usize, rounds: usize) -> Result<Row> {
    let dev = Device::Cpu;
    let mut params = std::collections::BTreeMap::new();
    let (mut left, mut i) = (n_params, 0);
    while left > 0 {
        let n = left.min(chunk);
        let p = Var::from_tensor(&(Tensor::randn(0f32, 1.0, n, &dev)? * 0.1)?)?;
        params.insert(format!("p{i:05}"), p);
        (left, i) = (left - n, i + 1);
    }
    let list: Vec<(String, Var)> = params.clone().into_iter().collect();
    let err = |e: olx_policy::error::PolicyError| candle_core::Error::Msg(e.to_string());
    let mut opt = AdamW::new(params, AdamWConfig::default()).map_err(err)?;
    let mut ema = Ema::new(&list, EmaConfig::default()).map_err(err)?;
    let mut loss = Tensor::zeros((), DType::F32, &dev)?;
    for (_, p) in &list {
        let w = Tensor::randn(0f32, 1.0, p.as_tensor().shape(), &dev)?;
        loss = (loss + (p.as_tensor() * w)?.sum_all()?)?;
    }
    let grads = loss.backward()?;
    let mut ts = Vec::new();
    for round in 0..=rounds {
        let t0 = Instant::now();
        opt.step(&grads, 1e-4).map_err(err)?;
        ema.update(&list).map_err(err)?;
        if round > 0 {
            ts.push(t0.elapsed().as_secs_f64() * 1e3);
        }
    }
    Ok(Row {
        op: "adamw + ema",
        shape: format!("{name} {n_params}"),
        ms: median(ts),
        baseline: None,
    })
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let arg = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let rounds = arg("--rounds")
        .map_or(Ok(20), |v| v.parse::<usize>())
        .map_err(|e| candle_core::Error::Msg(format!("--rounds: {e}")))?;
    let quick = args.iter().any(|a| a == "--quick");
    olx_policy::device::pin_cpu_matmul_threads();
    let mut levels = vec![(64, 16), (128, 8), (256, 4)];
    if !quick {
        levels.extend([(256, 16), (512, 8), (1024, 4)]);
    }
    let mut rows = Vec::new();
    for &(c, t) in &levels {
        rows.extend(level_rows(c, t, rounds)?);
    }
    rows.push(optimizer_row("laptop", 4_159_874, 64 * 1024, rounds)?);
    if !quick {
        rows.push(optimizer_row("paper", 64_887_690, 1024 * 1024, rounds)?);
    }
    let torch = arg("--torch").and_then(|py| torch_results(&py, rounds, quick));
    println!("forward + backward, batch {BATCH}, f32, median of {rounds}");
    println!("\n| op | shape | candle ms | PyTorch ms | candle / PyTorch | olx fused against | its ms | fused / it |");
    println!("|---|---|---|---|---|---|---|---|");
    for r in &rows {
        let t = torch
            .as_ref()
            .and_then(|m| m.get(&(r.op.to_string(), r.shape.clone())).copied());
        let (tm, ratio) = match t {
            Some(t) => (format!("{t:.2}"), format!("{:.2}", r.ms / t)),
            None => ("—".into(), "—".into()),
        };
        let (bn, bm, br) = match r.baseline {
            Some((name, ms)) => (
                name.to_string(),
                format!("{ms:.2}"),
                format!("{:.2}", r.ms / ms),
            ),
            None => ("—".into(), "—".into(), "—".into()),
        };
        println!(
            "| {} | {} | {:.2} | {tm} | {ratio} | {bn} | {bm} | {br} |",
            r.op, r.shape, r.ms
        );
    }
    Ok(())
}
