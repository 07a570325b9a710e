//! GELU with the exact (erf) form, `gelu(x) = x · Φ(x) = ½ x (1 + erf(x/√2))`, as PyTorch's
//! `nn.GELU()` default, fused into one CPU pass forward and one backward.
//!
//! candle's `gelu_erf` forward is one pass too, but its backward is eight tensor ops (square,
//! negate, divide, exp, scale, multiply, erf, add), each a full pass with its own allocation.
//! Here the derivative `Φ(x) + x φ(x)` is one pass. Any shape in, same shape out.

use super::elementwise::{map_cpu, Scalar};
use candle_core::{CpuStorage, CustomOp1, Layout, Result, Shape, Tensor};

// The same formulas in each precision: erf from libm (as candle's own gelu_erf uses).
fn gelu_f32(x: f32) -> f32 {
    0.5 * x * (1.0 + libm::erff(x * std::f32::consts::FRAC_1_SQRT_2))
}

fn gelu_f64(x: f64) -> f64 {
    0.5 * x * (1.0 + libm::erf(x * std::f64::consts::FRAC_1_SQRT_2))
}

/// 1/√(2π), the standard normal density at 0.
const INV_SQRT_2PI_F64: f64 = 0.398_942_280_401_432_7;

fn gelu_grad_f32(x: f32) -> f32 {
    let cdf = 0.5 * (1.0 + libm::erff(x * std::f32::consts::FRAC_1_SQRT_2));
    cdf + x * INV_SQRT_2PI_F64 as f32 * (-0.5 * x * x).exp()
}

fn gelu_grad_f64(x: f64) -> f64 {
    let cdf = 0.5 * (1.0 + libm::erf(x * std::f64::consts::FRAC_1_SQRT_2));
    cdf + x * INV_SQRT_2PI_F64 * (-0.5 * x * x).exp()
}

struct Gelu;

impl Scalar for Gelu {
    fn f32(x: f32) -> f32 {
        gelu_f32(x)
    }
    fn f64(x: f64) -> f64 {
        gelu_f64(x)
    }
}

struct GeluGrad;

impl Scalar for GeluGrad {
    fn f32(x: f32) -> f32 {
        gelu_grad_f32(x)
    }
    fn f64(x: f64) -> f64 {
        gelu_grad_f64(x)
    }
}

/// GELU as one CPU pass, with its derivative as the backward.
struct GeluOp;

/// The derivative of GELU, element-wise (no backward of its own).
struct GeluGradOp;

impl CustomOp1 for GeluOp {
    fn name(&self) -> &'static str {
        "olx-gelu"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        map_cpu::<Gelu>("olx-gelu", s, l)
    }

    fn bwd(&self, arg: &Tensor, _res: &Tensor, grad_res: &Tensor) -> Result<Option<Tensor>> {
        let d = arg.contiguous()?.apply_op1_no_bwd(&GeluGradOp)?;
        Ok(Some(grad_res.mul(&d)?))
    }
}

impl CustomOp1 for GeluGradOp {
    fn name(&self) -> &'static str {
        "olx-gelu-grad"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        map_cpu::<GeluGrad>("olx-gelu-grad", s, l)
    }
}

/// GELU (erf form), element-wise (see the module docs). On the CPU (f32/f64) one fused pass
/// with a hand-written derivative; elsewhere (and for other dtypes) candle's `gelu_erf`, which
/// computes the same function.
///
/// ```
/// use candle_core::{Device, Tensor};
/// let x = Tensor::new(&[-1.0f32, 0.0, 2.0], &Device::Cpu)?;
/// let y: Vec<f32> = olx_policy::nn::gelu(&x)?.to_vec1()?;
/// assert!((y[0] + 0.158_655_25).abs() < 1e-6 && y[1] == 0.0 && (y[2] - 1.954_499_7).abs() < 1e-6);
/// # Ok::<(), candle_core::Error>(())
/// ```
pub fn gelu(x: &Tensor) -> Result<Tensor> {
    if x.device().is_cpu() && matches!(x.dtype(), candle_core::DType::F32 | candle_core::DType::F64)
    {
        return x.contiguous()?.apply_op1(GeluOp);
    }
    x.gelu_erf()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{check_input_grad, test_tensor};
    use candle_core::{DType, Var};

    #[test]
    fn matches_candles_gelu_erf_and_its_gradient() -> Result<()> {
        for dtype in [DType::F64, DType::F32] {
            let x = (test_tensor(&[5, 41], 0.4)? * 6.0)?.to_dtype(dtype)?;
            let tol = if dtype == DType::F64 { 1e-12 } else { 1e-6 };
            let ours: Vec<f64> = gelu(&x)?.to_dtype(DType::F64)?.flatten_all()?.to_vec1()?;
            let theirs: Vec<f64> = x
                .gelu_erf()?
                .to_dtype(DType::F64)?
                .flatten_all()?
                .to_vec1()?;
            for (a, b) in ours.iter().zip(&theirs) {
                assert!(
                    (a - b).abs() < tol * (1.0 + b.abs()),
                    "{dtype:?}: {a} vs {b}"
                );
            }
            let v = Var::from_tensor(&x)?;
            let w = test_tensor(&[5, 41], 2.0)?.to_dtype(dtype)?;
            let g = |y: Tensor| -> Result<Vec<f64>> {
                let grads = (y * &w)?.sum_all()?.backward()?;
                grads
                    .get(v.as_tensor())
                    .unwrap()
                    .to_dtype(DType::F64)?
                    .flatten_all()?
                    .to_vec1()
            };
            let (ga, gb) = (g(gelu(v.as_tensor())?)?, g(v.as_tensor().gelu_erf()?)?);
            // candle's backward rounds 1/√(2π) to 0.398942.
            for (a, b) in ga.iter().zip(&gb) {
                assert!(
                    (a - b).abs() < 1e-5 * (1.0 + b.abs()),
                    "{dtype:?} grad: {a} vs {b}"
                );
            }
        }
        Ok(())
    }

    #[test]
    fn gradient_matches_finite_differences() -> Result<()> {
        let x = (test_tensor(&[3, 7], 0.2)? * 4.0)?;
        check_input_grad(gelu, &x, 1e-6)
    }

    #[test]
    fn known_values_and_far_tails() -> Result<()> {
        let x = Tensor::new(&[-40.0f64, -1.0, 0.0, 1.0, 40.0], &candle_core::Device::Cpu)?;
        let y: Vec<f64> = gelu(&x)?.to_vec1()?;
        // Φ(1) = 0.8413447460685429.
        let want = [
            0.0,
            -0.158_655_253_931_457_1,
            0.0,
            0.841_344_746_068_542_9,
            40.0,
        ];
        for (a, b) in y.iter().zip(&want) {
            assert!((a - b).abs() < 1e-12, "{y:?}");
        }
        let v = Var::from_tensor(&x.to_dtype(DType::F32)?)?;
        let grads = gelu(v.as_tensor())?.sum_all()?.backward()?;
        let g: Vec<f32> = grads.get(v.as_tensor()).unwrap().to_vec1()?;
        assert_eq!((g[0], g[4]), (0.0, 1.0), "{g:?}");
        assert!((g[2] - 0.5).abs() < 1e-7, "{g:?}");
        Ok(())
    }
}
