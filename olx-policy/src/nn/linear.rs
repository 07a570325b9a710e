//! Fully connected layer with PyTorch's initialization, for any leading shape.
//!
//! `y = x·Wᵀ + b`: input `(…, in)`, weight `(out, in)`, bias `(out)`, output `(…, out)`.

use super::conv1d::torch_uniform;
use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;

/// A linear layer (see the module docs).
#[derive(Debug, Clone)]
pub struct Linear {
    weight: Tensor,
    bias: Option<Tensor>,
}

/// Builds `weight` `(out, in)` and `bias` `(out)` under `vb`, uniform ±1/√in like PyTorch.
pub fn linear(in_dim: usize, out_dim: usize, vb: VarBuilder) -> Result<Linear> {
    Linear::new(in_dim, out_dim, true, vb)
}

impl Linear {
    /// Builds the layer; `bias = false` omits the bias parameter.
    pub fn new(in_dim: usize, out_dim: usize, bias: bool, vb: VarBuilder) -> Result<Self> {
        let init = torch_uniform(in_dim);
        let weight = vb.get_with_hints((out_dim, in_dim), "weight", init)?;
        let bias = if bias {
            Some(vb.get_with_hints(out_dim, "bias", init)?)
        } else {
            None
        };
        Ok(Self { weight, bias })
    }

    /// Builds the layer from existing tensors (`weight` `(out, in)`, `bias` `(out)`).
    pub fn from_tensors(weight: Tensor, bias: Option<Tensor>) -> Self {
        Self { weight, bias }
    }

    /// The weight `(out, in)`.
    pub fn weight(&self) -> &Tensor {
        &self.weight
    }

    /// `(…, in)` → `(…, out)`. Errors on a width mismatch.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let dims = x.dims().to_vec();
        if dims.is_empty() {
            candle_core::bail!("Linear: input is a scalar, expected (…, in)");
        }
        let (out, inp) = self.weight.dims2()?;
        let last = *dims.last().unwrap_or(&0);
        if last != inp {
            candle_core::bail!("Linear: input width {last}, the layer expects {inp}");
        }
        let rows: usize = dims[..dims.len() - 1].iter().product();
        let y = crate::autocast::matmul(&x.reshape((rows, inp))?, &self.weight.t()?)?;
        let y = match &self.bias {
            Some(b) => super::bias::add_bias(&y, b)?,
            None => y,
        };
        let mut out_dims = dims;
        *out_dims.last_mut().expect("checked above") = out;
        y.reshape(out_dims)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{check_input_grad, check_var_grads, test_tensor};
    use candle_core::{DType, Device};
    use candle_nn::VarMap;

    #[test]
    fn gradients_match_finite_differences_on_3d_input() -> Result<()> {
        let map = VarMap::new();
        let lin = linear(
            3,
            2,
            VarBuilder::from_varmap(&map, DType::F64, &Device::Cpu),
        )?;
        let x = test_tensor(&[2, 4, 3], 0.1)?;
        assert_eq!(lin.forward(&x)?.dims(), &[2, 4, 2]);
        check_input_grad(|x| lin.forward(x), &x, 1e-6)?;
        check_var_grads(|| lin.forward(&x), &map, 1e-6)
    }
}
