//! olx-policy's layers and tiny U-Nets against PyTorch (float64): forward values and gradients
//! (of every parameter and every input) written as literals by `tests/ref/gen_reference.py`.
//! Parameters and inputs come from a shared formula, so both sides compute the same function.

#[path = "ref/torch_values.rs"]
mod torch_values;

use candle_core::{DType, Device, Result, Tensor, Var};
use candle_nn::{VarBuilder, VarMap};
use olx_policy::nn::gradcheck::test_tensor as tt;
use olx_policy::nn::{
    Conv1d, Conv1dBlock, Downsample1d, LayerNorm, MultiHeadAttention, SharedRng, Upsample1d,
};
use olx_policy::unet::{
    AttnResBlock, ConditionalUnet1d, FilmResBlock, TokenLayout, UnetCond, UnetConfig, UnetKind,
};
use torch_values::*;

type Forward = Box<dyn Fn(&[Tensor]) -> Result<Tensor>>;

fn proj(g: &Tensor) -> Result<f64> {
    (g * tt(g.dims(), 2.5)?)?.sum_all()?.to_scalar::<f64>()
}

fn close(a: f64, b: f64, what: &str, case: &str) {
    let tol = 1e-8 * (1.0 + b.abs());
    assert!(
        (a - b).abs() <= tol,
        "{case}: {what}: candle {a:.12e} vs torch {b:.12e}"
    );
}

fn run_case(
    case: &RefCase,
    inputs: &[(&[usize], f64)],
    build: impl FnOnce(VarBuilder) -> Result<Forward>,
) -> Result<()> {
    let map = VarMap::new();
    let f = build(VarBuilder::from_varmap(&map, DType::F64, &Device::Cpu))?;
    let mut vars: Vec<(String, Var)> = map
        .data()
        .lock()
        .unwrap()
        .iter()
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    vars.sort_by(|a, b| a.0.cmp(&b.0));
    let names: Vec<&str> = vars.iter().map(|(n, _)| n.as_str()).collect();
    let want: Vec<&str> = case.params.iter().map(|p| p.0).collect();
    assert_eq!(
        names, want,
        "{}: parameter names differ from PyTorch's",
        case.name
    );
    for (k, (name, var)) in vars.iter().enumerate() {
        assert_eq!(
            var.dims(),
            case.params[k].1,
            "{}: shape of {name}",
            case.name
        );
        var.set(&(tt(var.dims(), 0.1 * k as f64 + 0.05)? * 0.4)?)?;
    }
    let xs: Vec<Var> = inputs
        .iter()
        .map(|(s, ph)| Var::from_tensor(&tt(s, *ph)?))
        .collect::<Result<_>>()?;
    let xt: Vec<Tensor> = xs.iter().map(|v| v.as_tensor().clone()).collect();
    let y = f(&xt)?;
    assert_eq!(y.dims(), case.output_shape, "{}: output shape", case.name);
    let yv: Vec<f64> = y.flatten_all()?.to_vec1()?;
    for (i, (a, b)) in yv.iter().zip(case.output).enumerate() {
        close(*a, *b, &format!("output[{i}]"), case.name);
    }
    close(
        y.sum_all()?.to_scalar::<f64>()?,
        case.output_sum,
        "output sum",
        case.name,
    );
    let grads = (&y * tt(y.dims(), 1.234)?)?.sum_all()?.backward()?;
    for (i, (x, want)) in xs.iter().zip(case.input_grads).enumerate() {
        let g = grads.get(x.as_tensor()).expect("input gradient");
        close(proj(g)?, *want, &format!("input {i} gradient"), case.name);
    }
    for ((name, var), (_, _, want)) in vars.iter().zip(case.params) {
        let got = match grads.get(var.as_tensor()) {
            Some(g) => proj(g)?,
            None => 0.0,
        };
        close(got, *want, &format!("gradient of {name}"), case.name);
    }
    Ok(())
}

#[test]
fn conv1d_matches_torch() -> Result<()> {
    run_case(&CONV1D, &[(&[2, 6, 3], 0.7)], |vb| {
        let m = Conv1d::new(3, 4, 5, 1, 2, true, vb.pp("conv"))?;
        Ok(Box::new(move |x| m.forward(&x[0])))
    })
}

#[test]
fn downsample_matches_torch() -> Result<()> {
    run_case(&DOWNSAMPLE, &[(&[2, 7, 3], 0.3)], |vb| {
        let m = Downsample1d::new(3, vb)?;
        Ok(Box::new(move |x| m.forward(&x[0])))
    })
}

#[test]
fn upsample_matches_torch_conv_transpose() -> Result<()> {
    run_case(&UPSAMPLE, &[(&[3, 5, 3], 0.1)], |vb| {
        let m = Upsample1d::new(3, vb)?;
        Ok(Box::new(move |x| m.forward(&x[0])))
    })
}

#[test]
fn conv1d_block_matches_torch() -> Result<()> {
    run_case(&CONV1D_BLOCK, &[(&[2, 5, 3], 0.8)], |vb| {
        let m = Conv1dBlock::new(3, 4, 3, 2, vb)?;
        Ok(Box::new(move |x| m.forward(&x[0])))
    })
}

#[test]
fn film_block_matches_torch() -> Result<()> {
    run_case(&FILM_BLOCK, &[(&[2, 4, 3], 0.3), (&[2, 5], 1.7)], |vb| {
        let m = FilmResBlock::new(3, 4, 5, 3, 2, true, vb)?;
        Ok(Box::new(move |x| m.forward(&x[0], &x[1])))
    })
}

#[test]
fn layer_norm_and_attention_match_torch() -> Result<()> {
    run_case(&ATTENTION, &[(&[2, 3, 4], 0.1), (&[2, 5, 4], 0.9)], |vb| {
        let attn = MultiHeadAttention::new(4, 2, 0.0, vb.pp("attn"))?;
        let norm = LayerNorm::new(4, vb.pp("norm"))?;
        let rng = SharedRng::new(0);
        Ok(Box::new(move |x| {
            attn.forward(&norm.forward(&x[0])?, &x[1], false, &rng)
        }))
    })
}

#[test]
fn attention_block_matches_torch() -> Result<()> {
    run_case(&ATTN_BLOCK, &[(&[2, 4, 3], 0.3), (&[2, 4, 6], 1.1)], |vb| {
        let m = AttnResBlock::new(3, 4, 6, 3, 2, 2, 0.1, vb)?;
        let layout = TokenLayout::new(2, 1)?;
        let rng = SharedRng::new(0);
        Ok(Box::new(move |x| {
            m.forward(&x[0], &x[1], &layout, false, &rng)
        }))
    })
}

fn unet_case(
    case: &RefCase,
    dims: &[usize],
    groups: usize,
    kind: UnetKind,
    horizon: usize,
    cond: &[usize],
) -> Result<()> {
    let cfg = UnetConfig {
        input_dim: 2,
        down_dims: dims.to_vec(),
        kernel_size: 3,
        n_groups: groups,
        diffusion_step_embed_dim: 8,
        kind: kind.clone(),
    };
    run_case(case, &[(&[2, horizon, 2], 0.2), (cond, 0.6)], |vb| {
        let m = ConditionalUnet1d::new(&cfg, vb)?;
        let rng = SharedRng::new(0);
        let t = Tensor::new(&[3u32, 57], &Device::Cpu)?;
        let film = matches!(kind, UnetKind::Film { .. });
        Ok(Box::new(move |x| {
            let c = if film {
                UnetCond::Global(&x[1])
            } else {
                UnetCond::Tokens(&x[1])
            };
            m.forward(&x[0], &t, c, false, &rng)
        }))
    })
}

#[test]
fn film_unet_matches_torch() -> Result<()> {
    let kind = UnetKind::Film {
        global_cond_dim: 6,
        cond_predict_scale: true,
    };
    unet_case(&FILM_UNET, &[8, 16, 32], 4, kind.clone(), 8, &[2, 6])?;
    // Odd horizon: the up path crops to the skip and the output to the input length.
    unet_case(&FILM_UNET_ODD, &[8, 16], 4, kind, 7, &[2, 6])
}

#[test]
fn cross_attention_unet_matches_torch() -> Result<()> {
    let kind = UnetKind::CrossAttention {
        token_dim: 5,
        layout: TokenLayout::new(2, 1)?,
        n_heads: 2,
        dropout: 0.1,
    };
    unet_case(&ATTN_UNET, &[8, 16], 2, kind, 8, &[2, 3, 5])
}
