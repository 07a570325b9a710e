//! Layer normalization and multi-head attention (PyTorch `nn.LayerNorm` and
//! `nn.MultiheadAttention(batch_first = true)` semantics), built from differentiable ops.
//!
//! candle's `LayerNorm` module takes a fused path without backward for contiguous inputs, so
//! it must not be used for training; [`LayerNorm`] here is composed of ordinary ops.
//!
//! [`MultiHeadAttention`]: queries `(B, T, C)`, keys/values `(B, N, C)` → `(B, T, C)`; `H` heads
//! of width `C/H`; packed input projection `in_proj_weight` `(3C, C)` and `in_proj_bias` `(3C)`
//! (rows `0..C` for queries, `C..2C` keys, `2C..3C` values), output projection
//! `out_proj.{weight,bias}`; dropout on the attention weights in training; no mask.

use super::{dropout, linear::Linear, SharedRng};
use candle_core::{Result, Tensor, D};
use candle_nn::{Init, VarBuilder};

/// PyTorch's default `LayerNorm` epsilon.
pub const LAYER_NORM_EPS: f64 = 1e-5;

/// Layer normalization over the last axis: `(…, C)` → `(…, C)`, parameters `weight` (ones) and
/// `bias` (zeros) `(C)`.
#[derive(Debug, Clone)]
pub struct LayerNorm {
    weight: Tensor,
    bias: Tensor,
    eps: f64,
}

impl LayerNorm {
    /// Builds `weight` and `bias` `(C)` under `vb`.
    pub fn new(channels: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            weight: vb.get_with_hints(channels, "weight", Init::Const(1.0))?,
            bias: vb.get_with_hints(channels, "bias", Init::Const(0.0))?,
            eps: LAYER_NORM_EPS,
        })
    }

    /// `(…, C)` → `(…, C)`. Errors if the last axis is not `C`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let c = self.weight.dim(0)?;
        if x.dim(D::Minus1)? != c {
            candle_core::bail!(
                "LayerNorm: input width {} but the layer has {c}",
                x.dim(D::Minus1)?
            );
        }
        let mean = x.mean_keepdim(D::Minus1)?;
        let xc = x.broadcast_sub(&mean)?;
        let var = xc.sqr()?.mean_keepdim(D::Minus1)?;
        xc.broadcast_div(&(var + self.eps)?.sqrt()?)?
            .broadcast_mul(&self.weight)?
            .broadcast_add(&self.bias)
    }
}

/// Multi-head attention (see the module docs).
#[derive(Debug, Clone)]
pub struct MultiHeadAttention {
    in_proj_weight: Tensor,
    in_proj_bias: Tensor,
    out_proj: Linear,
    n_heads: usize,
    dropout: f64,
}

impl MultiHeadAttention {
    /// Builds the projections under `vb` (PyTorch's initialization: Xavier-uniform packed input
    /// projection, zero biases). Errors if `n_heads` does not divide `channels` or `dropout` is
    /// outside `[0, 1)`.
    pub fn new(channels: usize, n_heads: usize, dropout: f64, vb: VarBuilder) -> Result<Self> {
        if n_heads == 0 || channels % n_heads != 0 {
            candle_core::bail!(
                "MultiHeadAttention: {channels} channels cannot be split into {n_heads} heads"
            );
        }
        if !(0.0..1.0).contains(&dropout) {
            candle_core::bail!("MultiHeadAttention: dropout {dropout} must be in [0, 1)");
        }
        let bound = (6.0 / (4 * channels) as f64).sqrt();
        let in_proj_weight = vb.get_with_hints(
            (3 * channels, channels),
            "in_proj_weight",
            Init::Uniform {
                lo: -bound,
                up: bound,
            },
        )?;
        let in_proj_bias = vb.get_with_hints(3 * channels, "in_proj_bias", Init::Const(0.0))?;
        let out_vb = vb.pp("out_proj");
        let b = 1.0 / (channels as f64).sqrt();
        let w = out_vb.get_with_hints(
            (channels, channels),
            "weight",
            Init::Uniform { lo: -b, up: b },
        )?;
        let bias = out_vb.get_with_hints(channels, "bias", Init::Const(0.0))?;
        Ok(Self {
            in_proj_weight,
            in_proj_bias,
            out_proj: Linear::from_tensors(w, Some(bias)),
            n_heads,
            dropout,
        })
    }

    fn project(&self, x: &Tensor, part: usize) -> Result<Tensor> {
        let c = self.in_proj_weight.dim(1)?;
        let w = self.in_proj_weight.narrow(0, part * c, c)?;
        let b = self.in_proj_bias.narrow(0, part * c, c)?;
        Linear::from_tensors(w, Some(b)).forward(x)
    }

    fn split_heads(&self, x: &Tensor) -> Result<Tensor> {
        let (b, n, c) = x.dims3()?;
        x.reshape((b, n, self.n_heads, c / self.n_heads))?
            .transpose(1, 2)?
            .contiguous()
    }

    /// `query` `(B, T, C)`, `kv` `(B, N, C)` → `(B, T, C)`. `train` enables attention dropout.
    pub fn forward(
        &self,
        query: &Tensor,
        kv: &Tensor,
        train: bool,
        rng: &SharedRng,
    ) -> Result<Tensor> {
        let (b, t, c) = query.dims3()?;
        let q = self.split_heads(&self.project(query, 0)?)?;
        let k = self.split_heads(&self.project(kv, 1)?)?;
        let v = self.split_heads(&self.project(kv, 2)?)?;
        let scale = 1.0 / ((c / self.n_heads) as f64).sqrt();
        let scores = (crate::autocast::matmul(&q, &k.transpose(2, 3)?.contiguous()?)? * scale)?;
        let att = candle_nn::ops::softmax(&scores, D::Minus1)?;
        let att = dropout(&att, self.dropout, train, rng)?;
        let out = crate::autocast::matmul(&att, &v)?
            .transpose(1, 2)?
            .reshape((b, t, c))?;
        self.out_proj.forward(&out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{check_input_grad, check_var_grads, test_tensor};
    use candle_core::{DType, Device};
    use candle_nn::VarMap;

    #[test]
    fn layer_norm_gradients() -> Result<()> {
        let map = VarMap::new();
        let ln = LayerNorm::new(5, VarBuilder::from_varmap(&map, DType::F64, &Device::Cpu))?;
        let x = test_tensor(&[2, 3, 5], 0.2)?;
        check_input_grad(|x| ln.forward(x), &x, 1e-6)?;
        check_var_grads(|| ln.forward(&x), &map, 1e-6)
    }

    #[test]
    fn attention_with_one_key_returns_projected_value() -> Result<()> {
        // With one key the softmax is 1: out = out_proj(v_proj(kv)) for every query.
        let map = VarMap::new();
        let mha = MultiHeadAttention::new(
            4,
            2,
            0.0,
            VarBuilder::from_varmap(&map, DType::F64, &Device::Cpu),
        )?;
        let q = test_tensor(&[1, 3, 4], 0.1)?;
        let kv = test_tensor(&[1, 1, 4], 0.9)?;
        let rng = SharedRng::new(0);
        let y = mha.forward(&q, &kv, false, &rng)?;
        let want = mha.out_proj.forward(&mha.project(&kv, 2)?)?;
        let d = y
            .broadcast_sub(&want)?
            .abs()?
            .max_all()?
            .to_scalar::<f64>()?;
        assert!(d < 1e-12, "max diff {d}");
        Ok(())
    }

    #[test]
    fn attention_gradients() -> Result<()> {
        let map = VarMap::new();
        let mha = MultiHeadAttention::new(
            4,
            2,
            0.1,
            VarBuilder::from_varmap(&map, DType::F64, &Device::Cpu),
        )?;
        // Non-zero biases so their gradients are exercised too.
        for (name, var) in map.data().lock().unwrap().iter() {
            if name.contains("bias") {
                var.set(&(test_tensor(var.dims(), 0.4)? * 0.3)?)?;
            }
        }
        let rng = SharedRng::new(0);
        let q = test_tensor(&[2, 3, 4], 0.1)?;
        let kv = test_tensor(&[2, 5, 4], 0.9)?;
        check_input_grad(|q| mha.forward(q, &kv, false, &rng), &q, 1e-6)?;
        check_input_grad(|kv| mha.forward(&q, kv, false, &rng), &kv, 1e-6)?;
        check_var_grads(|| mha.forward(&q, &kv, false, &rng), &map, 1e-6)
    }
}
