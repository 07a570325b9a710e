//! GELU with the exact (erf) form, `gelu(x) = x · Φ(x) = ½ x (1 + erf(x/√2))`, as PyTorch's
//! `nn.GELU()` default, fused into one CPU pass forward and one backward.
//!
//! candle's `gelu_erf` forward is one pass too, but its backward is eight tensor ops (square,
//! negate, divide, exp, scale, multiply, erf, add), each a full pass with its own allocation.
//! Here the derivative `Φ(x) + x φ(x)` is one pass, and f32 tensors use a branch-free `erf` and
//! `exp` that vectorize (the erf within 4e-7 of libm's, the exp within 4 ulp). Any shape in, same
//! shape out.

use super::elementwise::{exp_f32, fused_activation, scalar};
use candle_core::{Result, Tensor};

// f64 tensors: erf from libm (as candle's own gelu_erf uses). f32 tensors: the branch-free
// approximations below, so that a loop over them vectorizes (libm's scalar `erff` was 90% of
// the op, and PyTorch's vectorized GELU ten times faster).

/// `erf(x)` in f32 as `x·P(x²)/Q(x²)` on `|x| ≤ 4`, clamped to `[−1, 1]` (`erf` rounds to ±1 in
/// f32 beyond 3.92). P and Q (degree 5 in `x²`) are a weighted least-squares fit of `erf` on
/// `[0, 4]` made for olx by `bench/fit_erf.py` (Lawson-reweighted toward the minimax error,
/// 2.1e-8 in f64); evaluated in f32 the largest error is 3.2e-7 (the test
/// `erf_f32_is_within_4e_7_everywhere` checks it on a dense grid).
#[inline(always)]
// The coefficients are the fit's, written as printed: P[0] is near 2/√π but not it.
#[allow(clippy::approx_constant, clippy::excessive_precision)]
fn erf_f32(x: f32) -> f32 {
    const P: [f32; 6] = [
        1.128_379,
        0.196_251_47,
        0.053_467_866,
        0.004_003_771_3,
        2.880_468_3e-4,
        1.974_841_2e-6,
    ];
    const Q: [f32; 6] = [
        1.0,
        0.507_254_5,
        0.116_477_51,
        0.015_444_669,
        0.001_216_395_4,
        3.748_127e-5,
    ];
    let x = x.clamp(-4.0, 4.0);
    let z = x * x;
    let p = ((((P[5] * z + P[4]) * z + P[3]) * z + P[2]) * z + P[1]) * z + P[0];
    let q = ((((Q[5] * z + Q[4]) * z + Q[3]) * z + Q[2]) * z + Q[1]) * z + Q[0];
    (x * p / q).clamp(-1.0, 1.0)
}

#[inline(always)]
fn gelu_f32(x: f32) -> f32 {
    0.5 * x * (1.0 + erf_f32(x * std::f32::consts::FRAC_1_SQRT_2))
}

fn gelu_f64(x: f64) -> f64 {
    0.5 * x * (1.0 + libm::erf(x * std::f64::consts::FRAC_1_SQRT_2))
}

/// 1/√(2π), the standard normal density at 0.
const INV_SQRT_2PI_F64: f64 = 0.398_942_280_401_432_7;

#[inline(always)]
fn gelu_grad_f32(x: f32) -> f32 {
    let cdf = 0.5 * (1.0 + erf_f32(x * std::f32::consts::FRAC_1_SQRT_2));
    // x φ(x) is below 1e-20 beyond |x| = 10; clamping keeps −x²/2 finite for any x.
    let xd = x.clamp(-10.0, 10.0);
    cdf + xd * INV_SQRT_2PI_F64 as f32 * exp_f32(-0.5 * xd * xd)
}

fn gelu_grad_f64(x: f64) -> f64 {
    let cdf = 0.5 * (1.0 + libm::erf(x * std::f64::consts::FRAC_1_SQRT_2));
    cdf + x * INV_SQRT_2PI_F64 * (-0.5 * x * x).exp()
}

scalar!(Gelu, "olx-gelu", gelu_f32, gelu_f64);
scalar!(GeluGrad, "olx-gelu-grad", gelu_grad_f32, gelu_grad_f64);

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
    if let Some(y) = fused_activation::<Gelu, GeluGrad>(x) {
        return y;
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
    fn erf_f32_is_within_4e_7_everywhere() {
        let mut worst = (0.0f64, 0.0f32);
        for i in -70_000..=70_000 {
            let x = i as f32 * 1e-4;
            let err = (erf_f32(x) as f64 - libm::erf(x as f64)).abs();
            if err > worst.0 {
                worst = (err, x);
            }
        }
        assert!(worst.0 < 4e-7, "erf_f32 off by {} at {}", worst.0, worst.1);
        assert_eq!((erf_f32(1e30), erf_f32(-f32::INFINITY)), (1.0, -1.0));
        assert!(erf_f32(f32::NAN).is_nan());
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
        assert!(g[0].abs() < 1e-20 && g[4] == 1.0, "{g:?}");
        assert!((g[2] - 0.5).abs() < 1e-7, "{g:?}");
        Ok(())
    }
}
