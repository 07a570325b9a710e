//! Mish activation, `mish(x) = x · tanh(softplus(x))`, written so that its gradient is finite
//! for every input.
//!
//! `softplus(x) = ln(1 + eˣ)` is evaluated as `max(x, 0) + ln(1 + e^{−|x|})`, which never
//! overflows (candle's `ops::mish` gives NaN gradients above x ≈ 89). Any shape in, same shape out.

use super::elementwise::{exp_f32, fused_activation, scalar};
use candle_core::{Result, Tensor};

/// Above this input Mish equals `x` to double precision (and `eˣ` would overflow `f32` later).
const LINEAR_ABOVE: f64 = 20.0;

// The same formulas in each precision (an f32 tensor is computed in f32 throughout, with the
// branch-free `exp_f32` so that the loop vectorizes; f64 with `f64::exp`). Both sides of the
// `x > LINEAR_ABOVE` choice are computed, so it is a select, not a branch; NaN stays NaN.
macro_rules! mish_fns {
    ($t:ty, $exp:path, $mish:ident, $grad:ident) => {
        #[inline(always)]
        fn $mish(x: $t) -> $t {
            let linear = x > LINEAR_ABOVE as $t;
            let xc = if linear { LINEAR_ABOVE as $t } else { x };
            // tanh(ln(1 + e)) = ((1+e)² − 1)/((1+e)² + 1) = n/(n + 2) with n = e² + 2e.
            let e = $exp(xc);
            let n = e * (e + 2.0);
            let y = xc * n / (n + 2.0);
            if linear {
                x
            } else {
                y
            }
        }

        #[inline(always)]
        fn $grad(x: $t) -> $t {
            let linear = x > LINEAR_ABOVE as $t;
            let xc = if linear { LINEAR_ABOVE as $t } else { x };
            let e = $exp(xc);
            let n = e * (e + 2.0);
            let t = n / (n + 2.0);
            let sigmoid = e / (1.0 + e);
            let g = t + xc * (1.0 - t * t) * sigmoid;
            if linear {
                1.0
            } else {
                g
            }
        }
    };
}

mish_fns!(f32, exp_f32, mish_f32, mish_grad_f32);
mish_fns!(f64, f64::exp, mish_f64, mish_grad_f64);

scalar!(Mish, "olx-mish", mish_f32, mish_f64);
scalar!(MishGrad, "olx-mish-grad", mish_grad_f32, mish_grad_f64);

/// Numerically stable softplus `ln(1 + eˣ)`, element-wise.
pub fn softplus(x: &Tensor) -> Result<Tensor> {
    let tail = (x.abs()?.neg()?.exp()? + 1.0)?.log()?;
    x.relu()? + tail
}

/// Mish, element-wise (see the module docs). On the CPU (f32/f64) one fused pass with a
/// hand-written derivative; elsewhere composed of candle ops.
pub fn mish(x: &Tensor) -> Result<Tensor> {
    if let Some(y) = fused_activation::<Mish, MishGrad>(x) {
        return y;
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
    fn f32_is_computed_in_f32_within_a_few_ulp_of_f64() -> Result<()> {
        let x = (test_tensor(&[400], 0.3)? * 30.0)?;
        let wide: Vec<f64> = mish(&x)?.to_vec1()?;
        let narrow: Vec<f32> = mish(&x.to_dtype(DType::F32)?)?.to_vec1()?;
        let xs: Vec<f32> = x.to_dtype(DType::F32)?.to_vec1()?;
        for ((w, n), x) in wide.iter().zip(&narrow).zip(&xs) {
            // The f32 input itself rounds x by up to half an ulp, and |mish'| ≤ 1.1.
            let tol = 4.0 * f32::EPSILON as f64 * (1.0 + w.abs() + 1.1 * (*x as f64).abs());
            assert!(
                (*n as f64 - w).abs() < tol,
                "mish({x}) = {n} in f32, {w} in f64"
            );
        }
        let (g32, g64) = (mish_grad_f32(-1.3), mish_grad_f64(-1.3f32 as f64));
        assert!((g32 as f64 - g64).abs() < 1e-6, "{g32} vs {g64}");
        Ok(())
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
