//! `Conv1dBlock`: Conv1d(k, padding k/2) → GroupNorm(G) → Mish, channels-last.
//!
//! Shapes: `(B, T, C_in)` → `(B, T, C_out)` (odd `k` keeps the length). Parameters under
//! `conv.{weight,bias}` and `norm.{weight,bias}`.

use super::{mish, Conv1d, GroupNorm};
use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;

/// Convolution, group normalization and Mish (see the module docs).
#[derive(Debug, Clone)]
pub struct Conv1dBlock {
    conv: Conv1d,
    norm: GroupNorm,
}

impl Conv1dBlock {
    /// Builds the block. Errors if `n_groups` does not divide `out_channels`.
    pub fn new(
        in_channels: usize,
        out_channels: usize,
        kernel_size: usize,
        n_groups: usize,
        vb: VarBuilder,
    ) -> Result<Self> {
        Ok(Self {
            conv: Conv1d::new(
                in_channels,
                out_channels,
                kernel_size,
                1,
                kernel_size / 2,
                true,
                vb.pp("conv"),
            )?,
            norm: GroupNorm::new(n_groups, out_channels, vb.pp("norm"))?,
        })
    }

    /// `(B, T, C_in)` → `(B, T, C_out)`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        mish(&self.norm.forward(&self.conv.forward(x)?)?)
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
        let map = VarMap::new();
        let block = Conv1dBlock::new(
            3,
            4,
            3,
            2,
            VarBuilder::from_varmap(&map, DType::F64, &Device::Cpu),
        )?;
        let x = test_tensor(&[2, 5, 3], 0.8)?;
        assert_eq!(block.forward(&x)?.dims(), &[2, 5, 4]);
        check_input_grad(|x| block.forward(x), &x, 1e-5)?;
        check_var_grads(|| block.forward(&x), &map, 1e-5)
    }
}
