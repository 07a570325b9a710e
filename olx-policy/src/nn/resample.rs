//! Temporal down- and upsampling of the U-Net, channels-last.
//!
//! * [`Downsample1d`]: `Conv1d(C→C, k=3, stride 2, padding 1)`, `(B, T, C)` → `(B, ⌈T/2⌉, C)`.
//! * [`Upsample1d`]: `ConvTranspose1d(C→C, k=4, stride 2, padding 1)`, `(B, T, C)` → `(B, 2T, C)`,
//!   weight `(C_in, C_out, 4)` in PyTorch's layout.
//!
//! The transposed convolution is built from ordinary ops (candle's `conv_transpose1d` has no
//! backward and is wrong for batch ≥ 2 with padding 0). With `W_k = w[:, :, k]` and `x[−1] =
//! x[T] = 0`, PyTorch's definition `y[2i − 1 + k] += x[i]·W_k` gives
//! `y[2m] = x[m−1]·W_3 + x[m]·W_1` and `y[2m+1] = x[m]·W_2 + x[m+1]·W_0`: an unfold of width 3
//! times the block matrix `[[W_3, 0], [W_1, W_2], [0, W_0]]` `(3·C_in, 2·C_out)`, whose output
//! rows `(B·T, 2·C_out)` reshape to the interleaved `(B, 2T, C_out)`.

use super::conv1d::{torch_uniform, unfold1d, Conv1d};
use super::prepared::Prepared;
use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;

/// Halves the time axis with a strided convolution (see the module docs).
#[derive(Debug, Clone)]
pub struct Downsample1d {
    conv: Conv1d,
}

impl Downsample1d {
    /// Builds `conv.weight` `(C, C, 3)` and `conv.bias` `(C)` under `vb`.
    pub fn new(channels: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            conv: Conv1d::new(channels, channels, 3, 2, 1, true, vb.pp("conv"))?,
        })
    }

    /// `(B, T, C)` → `(B, ⌈T/2⌉, C)`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.conv.forward(x)
    }
}

/// Doubles the time axis with a transposed convolution (see the module docs).
#[derive(Debug, Clone)]
pub struct Upsample1d {
    /// `(C_in, C_out, 4)`.
    weight: Tensor,
    /// `(C_out)`.
    bias: Tensor,
    /// The block matrix `(3·C_in, 2·C_out)` and the doubled bias `(2·C_out)`, kept for frozen
    /// parameters.
    block: Prepared<(Tensor, Tensor)>,
}

impl Upsample1d {
    /// Builds `conv.weight` `(C, C, 4)` and `conv.bias` `(C)` under `vb` (PyTorch's
    /// `ConvTranspose1d` initialization bound 1/√(C·4)).
    pub fn new(channels: usize, vb: VarBuilder) -> Result<Self> {
        let vb = vb.pp("conv");
        let init = torch_uniform(channels * 4);
        Ok(Self {
            weight: vb.get_with_hints((channels, channels, 4), "weight", init)?,
            bias: vb.get_with_hints(channels, "bias", init)?,
            block: Prepared::default(),
        })
    }

    /// The weight `(C_in, C_out, 4)`.
    pub fn weight(&self) -> &Tensor {
        &self.weight
    }

    /// The bias `(C_out)`.
    pub fn bias(&self) -> &Tensor {
        &self.bias
    }

    /// `(B, T, C_in)` → `(B, 2T, C_out)`. Errors on a channel mismatch.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let (b, t, c) = x.dims3()?;
        let (ci, o, _) = self.weight.dims3()?;
        if c != ci {
            candle_core::bail!("Upsample1d: input has {c} channels, the weight expects {ci}");
        }
        let (w, bias) = self.block.get_or_make(&[&self.weight, &self.bias], || {
            let wk = |k: usize| self.weight.narrow(2, k, 1)?.squeeze(2);
            let zero = Tensor::zeros((ci, o), self.weight.dtype(), self.weight.device())?;
            let top = Tensor::cat(&[&wk(3)?, &zero], 1)?;
            let mid = Tensor::cat(&[&wk(1)?, &wk(2)?], 1)?;
            let bot = Tensor::cat(&[&zero, &wk(0)?], 1)?;
            let w = Tensor::cat(&[&top, &mid, &bot], 0)?;
            Ok((w, Tensor::cat(&[&self.bias, &self.bias], 0)?))
        })?;
        let cols = unfold1d(x, 3, 1, 1)?.reshape((b * t, 3 * c))?;
        super::bias::add_bias(&crate::autocast::matmul(&cols, &w)?, &bias)?.reshape((b, 2 * t, o))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{check_input_grad, check_var_grads, test_tensor};
    use candle_core::{DType, Device};
    use candle_nn::VarMap;

    /// PyTorch's scatter definition of the transposed convolution, element by element.
    #[allow(clippy::needless_range_loop)]
    fn reference(x: &Tensor, w: &Tensor, b: &Tensor) -> Vec<f64> {
        let xv: Vec<Vec<Vec<f64>>> = x.to_vec3().unwrap();
        let wv: Vec<Vec<Vec<f64>>> = w.to_vec3().unwrap();
        let bv: Vec<f64> = b.to_vec1().unwrap();
        let (nb, t, c) = (xv.len(), xv[0].len(), xv[0][0].len());
        let o = wv[0].len();
        let mut y = vec![vec![vec![0.0; o]; 2 * t]; nb];
        for bi in 0..nb {
            for i in 0..t {
                for k in 0..4 {
                    let n = (2 * i + k) as isize - 1;
                    if n < 0 || n >= 2 * t as isize {
                        continue;
                    }
                    for ci in 0..c {
                        for oi in 0..o {
                            y[bi][n as usize][oi] += xv[bi][i][ci] * wv[ci][oi][k];
                        }
                    }
                }
            }
        }
        y.into_iter()
            .flatten()
            .flat_map(|row| {
                row.into_iter()
                    .zip(&bv)
                    .map(|(v, bb)| v + bb)
                    .collect::<Vec<_>>()
            })
            .collect()
    }

    #[test]
    fn upsample_matches_scatter_definition() -> Result<()> {
        let map = VarMap::new();
        let vb = VarBuilder::from_varmap(&map, DType::F64, &Device::Cpu);
        let up = Upsample1d::new(3, vb)?;
        let x = test_tensor(&[3, 5, 3], 0.1)?;
        let got: Vec<f64> = up.forward(&x)?.flatten_all()?.to_vec1()?;
        let want = reference(&x, up.weight(), up.bias());
        assert_eq!(got.len(), want.len());
        for (g, w) in got.iter().zip(&want) {
            assert!((g - w).abs() < 1e-12, "{g} vs {w}");
        }
        Ok(())
    }

    #[test]
    fn downsample_halves_time_rounding_up() -> Result<()> {
        let map = VarMap::new();
        let vb = VarBuilder::from_varmap(&map, DType::F64, &Device::Cpu);
        let down = Downsample1d::new(2, vb)?;
        for (t, want) in [(16, 8), (7, 4), (1, 1)] {
            let y = down.forward(&test_tensor(&[1, t, 2], 0.0)?)?;
            assert_eq!(y.dims(), &[1, want, 2], "T = {t}");
        }
        Ok(())
    }

    #[test]
    fn gradients_match_finite_differences() -> Result<()> {
        let map = VarMap::new();
        let vb = VarBuilder::from_varmap(&map, DType::F64, &Device::Cpu);
        let up = Upsample1d::new(3, vb.pp("up"))?;
        let down = Downsample1d::new(3, vb.pp("down"))?;
        let x = test_tensor(&[2, 4, 3], 0.5)?;
        check_input_grad(|x| up.forward(x), &x, 1e-6)?;
        check_input_grad(|x| down.forward(x), &x, 1e-6)?;
        check_var_grads(|| down.forward(&up.forward(&x)?), &map, 1e-6)?;
        Ok(())
    }
}
