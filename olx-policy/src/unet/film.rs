//! FiLM-conditioned residual block (`ConditionalResidualBlock1D` of Diffusion Policy).
//!
//! `h = Conv1dBlock(in→out)(x)`; `e = Linear(Mish(cond))`; with `cond_predict_scale`
//! `e = [scale | bias]` (each `(B, out)`) and `h = scale ⊙ h + bias`, otherwise `h = h + e`;
//! `h = Conv1dBlock(out→out)(h)`; `y = h + res(x)` with `res` a 1×1 convolution when `in ≠ out`.
//! The Mish is applied to the conditioning vector before the Linear (research notes §12.4).
//!
//! Shapes: `x` `(B, T, in)`, `cond` `(B, cond_dim)` → `(B, T, out)`. Parameters:
//! `block0.*`, `block1.*` ([`Conv1dBlock`]), `cond_proj.{weight,bias}`, `residual.*` (if any).

use crate::nn::bias::film;
use crate::nn::{linear, mish, Conv1d, Conv1dBlock, Linear};
use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;

/// A FiLM residual block (see the module docs).
#[derive(Debug, Clone)]
pub struct FilmResBlock {
    block0: Conv1dBlock,
    block1: Conv1dBlock,
    cond_proj: Linear,
    residual: Option<Conv1d>,
    out_channels: usize,
    predict_scale: bool,
}

impl FilmResBlock {
    /// Builds the block. Errors if `n_groups` does not divide `out_channels`.
    pub fn new(
        in_channels: usize,
        out_channels: usize,
        cond_dim: usize,
        kernel_size: usize,
        n_groups: usize,
        predict_scale: bool,
        vb: VarBuilder,
    ) -> Result<Self> {
        let cond_out = if predict_scale {
            2 * out_channels
        } else {
            out_channels
        };
        let residual = if in_channels != out_channels {
            Some(Conv1d::new(
                in_channels,
                out_channels,
                1,
                1,
                0,
                true,
                vb.pp("residual"),
            )?)
        } else {
            None
        };
        Ok(Self {
            block0: Conv1dBlock::new(
                in_channels,
                out_channels,
                kernel_size,
                n_groups,
                vb.pp("block0"),
            )?,
            block1: Conv1dBlock::new(
                out_channels,
                out_channels,
                kernel_size,
                n_groups,
                vb.pp("block1"),
            )?,
            cond_proj: linear(cond_dim, cond_out, vb.pp("cond_proj"))?,
            residual,
            out_channels,
            predict_scale,
        })
    }

    /// `x` `(B, T, in)`, `cond` `(B, cond_dim)` → `(B, T, out)`.
    pub fn forward(&self, x: &Tensor, cond: &Tensor) -> Result<Tensor> {
        let h = self.block0.forward(x)?;
        let e = self.cond_proj.forward(&mish(cond)?)?.unsqueeze(1)?;
        let h = if self.predict_scale {
            let scale = e.narrow(2, 0, self.out_channels)?;
            let bias = e.narrow(2, self.out_channels, self.out_channels)?;
            film(&h, &scale, &bias)?
        } else {
            h.broadcast_add(&e)?
        };
        let h = self.block1.forward(&h)?;
        match &self.residual {
            Some(r) => h + r.forward(x)?,
            None => h + x,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{check_input_grad, check_var_grads, test_tensor};
    use candle_core::{DType, Device};
    use candle_nn::VarMap;

    #[test]
    fn gradients_match_finite_differences() -> Result<()> {
        for scale in [true, false] {
            let map = VarMap::new();
            let vb = VarBuilder::from_varmap(&map, DType::F64, &Device::Cpu);
            let block = FilmResBlock::new(3, 4, 5, 3, 2, scale, vb)?;
            let x = test_tensor(&[2, 4, 3], 0.3)?;
            let c = test_tensor(&[2, 5], 1.7)?;
            assert_eq!(block.forward(&x, &c)?.dims(), &[2, 4, 4]);
            check_input_grad(|x| block.forward(x, &c), &x, 1e-5)?;
            check_input_grad(|c| block.forward(&x, c), &c, 1e-5)?;
            check_var_grads(|| block.forward(&x, &c), &map, 1e-5)?;
        }
        Ok(())
    }
}
