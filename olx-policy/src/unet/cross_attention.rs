//! Cross-attention conditioning and its residual block (`StaticAttentionConditionalUnet1D` of the
//! long-context Diffusion Policy work), channels-last.
//!
//! The conditioning is a token sequence in a unified width `U` (= `down_dims[0]`): one diffusion
//! step token followed by `N` observation tokens. Inside every block (channel width `C`):
//! 1. `cond = Linear(U→C)(tokens) + modality_emb[m] + range_emb[r] + PE[p]·mask` where the step
//!    token has modality 0, range 0 and no positional term, observation tokens have modality 1,
//!    range 1 (long) or 2 (short) and position = their frame index (see [`TokenLayout`]);
//! 2. `h = h + MHA(LN_q(h), LN_kv(cond), LN_kv(cond))` (8 heads, attention dropout);
//! 3. `h = h + Dropout(Linear(4C→C)(Dropout(GELU(Linear(C→4C)(LN_ffn(h))))))`.
//!
//! [`AttnResBlock`]: `h = Conv1dBlock(in→out)(x)` → cross-attention → `Conv1dBlock(out→out)` →
//! `+ res(x)`. Shapes: `x` `(B, T, in)`, tokens `(B, 1+N, U)` → `(B, T, out)`.

use crate::nn::{
    dropout, gelu, linear, sinusoidal_position_table, Conv1d, Conv1dBlock, LayerNorm, Linear,
    MultiHeadAttention, SharedRng,
};
use candle_core::{Result, Tensor};
use candle_nn::{Init, VarBuilder};

/// Length of the fixed positional table.
pub const MAX_POSITIONS: usize = 1000;
/// Modality embeddings: 0 = diffusion step, 1 = observation.
pub const N_MODALITIES: usize = 2;
/// Range embeddings: 0 = null (step token), 1 = long-range, 2 = short-range.
pub const N_RANGES: usize = 3;

/// Per-token indices of the conditioning sequence `[step, long_0..long_{T_o−1},
/// short_{T_o−T_s}..short_{T_o−1}]`.
#[derive(Debug, Clone, PartialEq)]
pub struct TokenLayout {
    /// Temporal position of every token (0 for the step token).
    pub positions: Vec<u32>,
    /// Modality index of every token.
    pub modalities: Vec<u32>,
    /// Range index of every token.
    pub ranges: Vec<u32>,
    /// 0 for the step token (no positional embedding), 1 for observation tokens.
    pub pos_mask: Vec<f32>,
}

impl TokenLayout {
    /// The layout for `n_obs_steps` long tokens and `n_short_steps` short tokens (the newest
    /// frames). Errors if `n_short_steps > n_obs_steps` or `n_obs_steps == 0`.
    pub fn new(n_obs_steps: usize, n_short_steps: usize) -> Result<Self> {
        if n_obs_steps == 0 || n_short_steps > n_obs_steps {
            candle_core::bail!(
                "TokenLayout: need 0 < T_o and T_s ≤ T_o, got T_o = {n_obs_steps}, T_s = {n_short_steps}"
            );
        }
        let mut l = Self {
            positions: vec![0],
            modalities: vec![0],
            ranges: vec![0],
            pos_mask: vec![0.0],
        };
        for p in 0..n_obs_steps {
            l.push(p as u32, 1);
        }
        for p in n_obs_steps - n_short_steps..n_obs_steps {
            l.push(p as u32, 2);
        }
        Ok(l)
    }

    fn push(&mut self, position: u32, range: u32) {
        self.positions.push(position);
        self.modalities.push(1);
        self.ranges.push(range);
        self.pos_mask.push(1.0);
    }

    /// Number of tokens including the step token (`1 + N`).
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Always false: the step token is always there.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }
}

/// The per-block cross-attention conditioning (see the module docs).
#[derive(Debug, Clone)]
pub struct CrossAttentionConditioning {
    cond_proj: Linear,
    modality_emb: Tensor,
    range_emb: Tensor,
    pos_table: Tensor,
    norm_cond: LayerNorm,
    norm_query: LayerNorm,
    attn: MultiHeadAttention,
    norm_ffn: LayerNorm,
    ffn_in: Linear,
    ffn_out: Linear,
    dropout: f64,
}

impl CrossAttentionConditioning {
    /// Builds the block for query width `channels` and token width `token_dim`. Errors if
    /// `n_heads` does not divide `channels`, `channels` is odd or `dropout ∉ [0, 1)`.
    pub fn new(
        channels: usize,
        token_dim: usize,
        n_heads: usize,
        dropout: f64,
        vb: VarBuilder,
    ) -> Result<Self> {
        let randn = Init::Randn {
            mean: 0.0,
            stdev: 1.0,
        };
        Ok(Self {
            cond_proj: linear(token_dim, channels, vb.pp("cond_proj"))?,
            modality_emb: vb.pp("modality_emb").get_with_hints(
                (N_MODALITIES, channels),
                "weight",
                randn,
            )?,
            range_emb: vb
                .pp("range_emb")
                .get_with_hints((N_RANGES, channels), "weight", randn)?,
            pos_table: sinusoidal_position_table(MAX_POSITIONS, channels, vb.dtype(), vb.device())?,
            norm_cond: LayerNorm::new(channels, vb.pp("norm_cond"))?,
            norm_query: LayerNorm::new(channels, vb.pp("norm_query"))?,
            attn: MultiHeadAttention::new(channels, n_heads, dropout, vb.pp("attn"))?,
            norm_ffn: LayerNorm::new(channels, vb.pp("norm_ffn"))?,
            ffn_in: linear(channels, 4 * channels, vb.pp("ffn_in"))?,
            ffn_out: linear(4 * channels, channels, vb.pp("ffn_out"))?,
            dropout,
        })
    }

    /// The additive embeddings of the layout, `(1+N, C)`.
    fn token_embeddings(&self, layout: &TokenLayout) -> Result<Tensor> {
        let dev = self.modality_emb.device();
        let n = layout.len();
        if let Some(&p) = layout.positions.iter().max() {
            if p as usize >= MAX_POSITIONS {
                candle_core::bail!("token position {p} exceeds the table of {MAX_POSITIONS}");
            }
        }
        let idx = |v: &Vec<u32>| Tensor::from_vec(v.clone(), n, dev);
        let m = self
            .modality_emb
            .index_select(&idx(&layout.modalities)?, 0)?;
        let r = self.range_emb.index_select(&idx(&layout.ranges)?, 0)?;
        let mask = Tensor::from_vec(layout.pos_mask.clone(), (n, 1), dev)?
            .to_dtype(self.pos_table.dtype())?;
        let p = self
            .pos_table
            .index_select(&idx(&layout.positions)?, 0)?
            .broadcast_mul(&mask)?;
        (m + r)? + p
    }

    /// `h` `(B, T, C)`, `tokens` `(B, 1+N, U)` → `(B, T, C)`. Errors if the token count differs
    /// from the layout's.
    pub fn forward(
        &self,
        h: &Tensor,
        tokens: &Tensor,
        layout: &TokenLayout,
        train: bool,
        rng: &SharedRng,
    ) -> Result<Tensor> {
        let n = tokens.dim(1)?;
        if n != layout.len() {
            candle_core::bail!(
                "cross-attention: {n} conditioning tokens, the layout has {}",
                layout.len()
            );
        }
        let cond = self
            .cond_proj
            .forward(tokens)?
            .broadcast_add(&self.token_embeddings(layout)?)?;
        let kv = self.norm_cond.forward(&cond)?;
        let q = self.norm_query.forward(h)?;
        let h = (h + self.attn.forward(&q, &kv, train, rng)?)?;
        let f = gelu(&self.ffn_in.forward(&self.norm_ffn.forward(&h)?)?)?;
        let f = dropout(&f, self.dropout, train, rng)?;
        let f = dropout(&self.ffn_out.forward(&f)?, self.dropout, train, rng)?;
        h + f
    }
}

/// A residual block with cross-attention between its two convolutions (see the module docs).
/// Parameters: `block0.*`, `attn.*` ([`CrossAttentionConditioning`]), `block1.*`, `residual.*`.
#[derive(Debug, Clone)]
pub struct AttnResBlock {
    block0: Conv1dBlock,
    attn: CrossAttentionConditioning,
    block1: Conv1dBlock,
    residual: Option<Conv1d>,
}

impl AttnResBlock {
    /// Builds the block. Errors as [`Conv1dBlock::new`] and [`CrossAttentionConditioning::new`].
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        in_channels: usize,
        out_channels: usize,
        token_dim: usize,
        kernel_size: usize,
        n_groups: usize,
        n_heads: usize,
        dropout: f64,
        vb: VarBuilder,
    ) -> Result<Self> {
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
            attn: CrossAttentionConditioning::new(
                out_channels,
                token_dim,
                n_heads,
                dropout,
                vb.pp("attn"),
            )?,
            block1: Conv1dBlock::new(
                out_channels,
                out_channels,
                kernel_size,
                n_groups,
                vb.pp("block1"),
            )?,
            residual,
        })
    }

    /// `x` `(B, T, in)`, `tokens` `(B, 1+N, U)` → `(B, T, out)`.
    pub fn forward(
        &self,
        x: &Tensor,
        tokens: &Tensor,
        layout: &TokenLayout,
        train: bool,
        rng: &SharedRng,
    ) -> Result<Tensor> {
        let h = self.block0.forward(x)?;
        let h = self.attn.forward(&h, tokens, layout, train, rng)?;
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
    fn layout_follows_the_double_encoder_order() -> Result<()> {
        let l = TokenLayout::new(4, 2)?;
        assert_eq!(l.positions, vec![0, 0, 1, 2, 3, 2, 3]);
        assert_eq!(l.ranges, vec![0, 1, 1, 1, 1, 2, 2]);
        assert_eq!(l.modalities, vec![0, 1, 1, 1, 1, 1, 1]);
        assert_eq!(l.pos_mask, vec![0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]);
        assert!(TokenLayout::new(2, 3).is_err());
        Ok(())
    }

    #[test]
    fn gradients_match_finite_differences() -> Result<()> {
        let map = VarMap::new();
        let vb = VarBuilder::from_varmap(&map, DType::F64, &Device::Cpu);
        let block = AttnResBlock::new(3, 4, 6, 3, 2, 2, 0.1, vb)?;
        let layout = TokenLayout::new(2, 1)?;
        let rng = SharedRng::new(1);
        let x = test_tensor(&[2, 4, 3], 0.3)?;
        let tok = test_tensor(&[2, 4, 6], 1.1)?;
        assert_eq!(
            block.forward(&x, &tok, &layout, false, &rng)?.dims(),
            &[2, 4, 4]
        );
        check_input_grad(|x| block.forward(x, &tok, &layout, false, &rng), &x, 1e-5)?;
        check_input_grad(|t| block.forward(&x, t, &layout, false, &rng), &tok, 1e-5)?;
        check_var_grads(|| block.forward(&x, &tok, &layout, false, &rng), &map, 1e-5)
    }
}
