//! Mish activation, `mish(x) = x · tanh(softplus(x))`, written so that its gradient is finite
//! for every input.
//!
//! `softplus(x) = ln(1 + eˣ)` is evaluated as `max(x, 0) + ln(1 + e^{−|x|})`, which never
//! overflows (candle's `ops::mish` gives NaN gradients above x ≈ 89). Any shape in, same shape out.

use candle_core::{CpuStorage, CustomOp1, Layout, Result, Shape, Tensor};

/// Above this input Mish equals `x` to double precision (and `eˣ` would overflow `f32` later).
const LINEAR_ABOVE: f64 = 20.0;

fn mish_scalar(x: f64) -> f64 {
    if x > LINEAR_ABOVE {
        return x;
    }
    // tanh(ln(1 + e)) = ((1+e)² − 1)/((1+e)² + 1) = n/(n + 2) with n = e² + 2e.
    let e = x.exp();
    let n = e * (e + 2.0);
    x * n / (n + 2.0)
}

fn mish_grad_scalar(x: f64) -> f64 {
    if x > LINEAR_ABOVE {
        return 1.0;
    }
    let e = x.exp();
    let n = e * (e + 2.0);
    let t = n / (n + 2.0);
    let sigmoid = e / (1.0 + e);
    t + x * (1.0 - t * t) * sigmoid
}

fn map_cpu(
    op: &'static str,
    s: &CpuStorage,
    l: &Layout,
    f: fn(f64) -> f64,
) -> Result<(CpuStorage, Shape)> {
    let (start, end) = l
        .contiguous_offsets()
        .ok_or_else(|| candle_core::Error::msg(format!("{op}: input must be contiguous")))?;
    let out = match s {
        CpuStorage::F32(v) => {
            CpuStorage::F32(v[start..end].iter().map(|&x| f(x as f64) as f32).collect())
        }
        CpuStorage::F64(v) => CpuStorage::F64(v[start..end].iter().map(|&x| f(x)).collect()),
        _ => candle_core::bail!("{op}: only f32 and f64 are supported"),
    };
    Ok((out, l.shape().clone()))
}

/// Mish as one CPU pass, with its derivative as the backward.
struct MishOp;

/// The derivative of Mish, element-wise (no backward of its own).
struct MishGradOp;

impl CustomOp1 for MishOp {
    fn name(&self) -> &'static str {
        "olx-mish"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        map_cpu("olx-mish", s, l, mish_scalar)
    }

    fn bwd(&self, arg: &Tensor, _res: &Tensor, grad_res: &Tensor) -> Result<Option<Tensor>> {
        let d = arg.contiguous()?.apply_op1_no_bwd(&MishGradOp)?;
        Ok(Some(grad_res.mul(&d)?))
    }
}

impl CustomOp1 for MishGradOp {
    fn name(&self) -> &'static str {
        "olx-mish-grad"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        map_cpu("olx-mish-grad", s, l, mish_grad_scalar)
    }
}

/// Numerically stable softplus `ln(1 + eˣ)`, element-wise.
pub fn softplus(x: &Tensor) -> Result<Tensor> {
    let tail = (x.abs()?.neg()?.exp()? + 1.0)?.log()?;
    x.relu()? + tail
}

/// Mish, element-wise (see the module docs). On the CPU (f32/f64) one fused pass with a
/// hand-written derivative; elsewhere composed of candle ops.
pub fn mish(x: &Tensor) -> Result<Tensor> {
    if x.device().is_cpu() && matches!(x.dtype(), candle_core::DType::F32 | candle_core::DType::F64)
    {
        return x.contiguous()?.apply_op1(MishOp);
    }
    mish_composed(x)
}

/// Mish composed of differentiable candle ops (any device).
pub fn mish_composed(x: &Tensor) -> Result<Tensor> {
    x * softplus(x)?.tanh()?
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{check_input_grad, test_tensor};
    use candle_core::{DType, Device, Var};

    #[test]
    fn matches_definition_and_is_finite_far_out() -> Result<()> {
        let xs = [-30.0f64, -3.0, -0.5, 0.0, 0.7, 4.0, 95.0, 500.0];
        let x = Tensor::new(&xs, &Device::Cpu)?;
        let y: Vec<f64> = mish(&x)?.to_vec1()?;
        for (xi, yi) in xs.iter().zip(&y) {
            let want = xi * (xi.exp().ln_1p()).tanh();
            let want = if want.is_finite() { want } else { *xi };
            assert!(
                (yi - want).abs() < 1e-12 * (1.0 + want.abs()),
                "mish({xi}) = {yi}, want {want}"
            );
        }
        let v = Var::from_tensor(&x.to_dtype(DType::F32)?)?;
        let g = mish(v.as_tensor())?.sum_all()?.backward()?;
        let g: Vec<f32> = g.get(v.as_tensor()).unwrap().to_vec1()?;
        assert!(g.iter().all(|v| v.is_finite()), "gradients {g:?}");
        assert!(
            (g[7] - 1.0).abs() < 1e-6 && (g[6] - 1.0).abs() < 1e-6,
            "{g:?}"
        );
        Ok(())
    }

    #[test]
    fn gradient_matches_finite_differences() -> Result<()> {
        let x = (test_tensor(&[3, 7], 0.2)? * 4.0)?;
        check_input_grad(mish, &x, 1e-6)?;
        check_input_grad(mish_composed, &x, 1e-6)
    }

    #[test]
    fn fused_and_composed_agree_on_a_wide_range() -> Result<()> {
        let x = (test_tensor(&[200], 0.0)? * 40.0)?;
        let a: Vec<f64> = mish(&x)?.to_vec1()?;
        let b: Vec<f64> = mish_composed(&x)?.to_vec1()?;
        for (p, q) in a.iter().zip(&b) {
            assert!((p - q).abs() < 1e-12 * (1.0 + q.abs()), "{p} vs {q}");
        }
        Ok(())
    }
}
