//! Speed of the fused activations (`olx_policy::nn::gelu`, `olx_policy::nn::mish`) against
//! what they replace, measured in the same run: candle's `gelu_erf` (one forward pass, an
//! eight-op backward) and Mish composed of candle ops (`mish_composed`).
//!
//! Each timing is a forward and a backward through `sum(act(x) · w)` on an f32 tensor the
//! size of a training batch's activations (batch 64 × horizon 16 × channels), the median of
//! `--rounds` runs after one warm-up, on one thread as the activations run.
//!
//! ```text
//! cargo run --release -p olx-policy --example bench_activations -- [--rounds 20]
//! ```

use candle_core::{DType, Device, Result, Tensor, Var};
use olx_policy::nn::{gelu, mish, mish_composed};
use std::time::Instant;

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// Median milliseconds of a forward and backward of `f` at `x`, and of the forward alone.
fn time_fwd_bwd(
    f: &dyn Fn(&Tensor) -> Result<Tensor>,
    x: &Var,
    w: &Tensor,
    rounds: usize,
) -> Result<(f64, f64)> {
    let (mut both, mut fwd) = (Vec::new(), Vec::new());
    for round in 0..=rounds {
        let t0 = Instant::now();
        let y = f(x.as_tensor())?;
        let t1 = Instant::now();
        let grads = (y * w)?.sum_all()?.backward()?;
        let g = grads
            .get(x.as_tensor())
            .ok_or_else(|| candle_core::Error::Msg("no gradient".into()))?;
        std::hint::black_box(g);
        if round > 0 {
            fwd.push((t1 - t0).as_secs_f64() * 1e3);
            both.push(t0.elapsed().as_secs_f64() * 1e3);
        }
    }
    Ok((median(both), median(fwd)))
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let rounds = args
        .iter()
        .position(|a| a == "--rounds")
        .and_then(|i| args.get(i + 1))
        .map_or(Ok(20), |v| v.parse::<usize>())
        .map_err(|e| candle_core::Error::Msg(format!("--rounds: {e}")))?;
    let dev = Device::Cpu;
    type Act = fn(&Tensor) -> Result<Tensor>;
    let cases: [(&str, usize, Act, &str, Act); 2] = [
        ("gelu", 1024, gelu, "candle gelu_erf", |x| x.gelu_erf()),
        ("mish", 256, mish, "mish_composed", mish_composed),
    ];
    println!("| activation | elements | measure | fused ms | baseline | baseline ms | fused / baseline |");
    println!("|---|---|---|---|---|---|---|");
    for (name, channels, fused, base_name, base) in cases {
        let shape = (64, 16, channels);
        let x = Var::from_tensor(&(Tensor::randn(0f32, 1.0, shape, &dev)? * 2.0)?)?;
        let w = Tensor::randn(0f32, 1.0, shape, &dev)?.to_dtype(DType::F32)?;
        let (fb, ff) = time_fwd_bwd(&fused, &x, &w, rounds)?;
        let (bb, bf) = time_fwd_bwd(&base, &x, &w, rounds)?;
        let n = x.elem_count();
        for (measure, a, b) in [("forward", ff, bf), ("forward + backward", fb, bb)] {
            println!(
                "| {name} | {n} | {measure} | {a:.2} | {base_name} | {b:.2} | {:.2} |",
                a / b
            );
        }
    }
    Ok(())
}
