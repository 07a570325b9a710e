//! Conditional 1-D temporal U-Nets that predict diffusion noise for action sequences.
//!
//! Both variants share one skeleton (research notes §2.2), in channels-last layout:
//! with `down_dims = [d0, …, d_{n−1}]` and `all = [D_a, d0, …]`,
//! * down stage `i`: two residual blocks `all[i] → d_i → d_i`, then [`Downsample1d`] unless last;
//!   the pre-downsample activation is kept as a skip (the first stage's skip is never used);
//! * mid: two residual blocks `d_{n−1} → d_{n−1}`;
//! * up stages for the pairs `(d_{i−1}, d_i)`, `i = n−1 … 1`: concatenate the popped skip along
//!   channels, residual blocks `2·d_i → d_{i−1} → d_{i−1}`, then [`Upsample1d`] (every up stage
//!   upsamples);
//! * final: `Conv1dBlock(d0 → d0, k)` → `Conv1d(d0 → D_a, 1)`.
//!
//! Odd horizons are allowed: in the up path the activation is cropped to the skip's length, and
//! the output to the input length, before the final convolutions.
//!
//! The diffusion step `t` goes through `SinusoidalStepEmbedding(dsed) → Linear(dsed→4·dsed) →
//! Mish → Linear(4·dsed→dsed)`. The [`UnetKind::Film`] variant conditions every residual block on
//! `concat(step, global_cond)` by FiLM; the [`UnetKind::CrossAttention`] variant turns the step
//! into a token and every block cross-attends to `[step token, observation tokens]`.
//!
//! Shapes: sample `(B, T, D_a)`, timesteps `(B,)` → `(B, T, D_a)`.

pub mod cross_attention;
pub mod film;

pub use cross_attention::{AttnResBlock, CrossAttentionConditioning, TokenLayout};
pub use film::FilmResBlock;

use crate::nn::{
    linear, mish, Conv1d, Conv1dBlock, Downsample1d, Linear, SharedRng, SinusoidalStepEmbedding,
    Upsample1d,
};
use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;

/// Which conditioning the U-Net uses.
#[derive(Debug, Clone, PartialEq)]
pub enum UnetKind {
    /// FiLM on `concat(step embedding, global_cond)`, `global_cond` `(B, global_cond_dim)`.
    Film {
        /// Width of the global conditioning vector.
        global_cond_dim: usize,
        /// Predict a scale and a bias (true in every reference config) instead of a bias only.
        cond_predict_scale: bool,
    },
    /// Cross-attention to `[step token, observation tokens]`, tokens `(B, N, token_dim)`.
    CrossAttention {
        /// Width of one observation token before its projection to `down_dims[0]`.
        token_dim: usize,
        /// Token indices (positions, ranges) of `[step, observation tokens…]`.
        layout: TokenLayout,
        /// Attention heads (8).
        n_heads: usize,
        /// Dropout on attention weights and in the feed-forward network (0.1).
        dropout: f64,
    },
}

/// The U-Net's shape parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct UnetConfig {
    /// Action dimension `D_a` (input and output channels).
    pub input_dim: usize,
    /// Channel widths of the stages, e.g. `[64, 128, 256]` or `[256, 512, 1024]`.
    pub down_dims: Vec<usize>,
    /// Convolution kernel size (5).
    pub kernel_size: usize,
    /// GroupNorm groups (8).
    pub n_groups: usize,
    /// Width of the diffusion-step embedding.
    pub diffusion_step_embed_dim: usize,
    /// The conditioning variant.
    pub kind: UnetKind,
}

/// The conditioning a U-Net forward takes.
#[derive(Debug, Clone, Copy)]
pub enum UnetCond<'a> {
    /// `(B, global_cond_dim)` for [`UnetKind::Film`].
    Global(&'a Tensor),
    /// `(B, N, token_dim)` for [`UnetKind::CrossAttention`].
    Tokens(&'a Tensor),
}

#[derive(Debug, Clone)]
enum ResBlock {
    Film(FilmResBlock),
    Attn(AttnResBlock),
}

/// What every block sees: the FiLM vector or the token sequence.
enum BlockCond<'a> {
    Film(Tensor),
    Tokens(Tensor, &'a TokenLayout),
}

impl ResBlock {
    fn new(cfg: &UnetConfig, cin: usize, cout: usize, vb: VarBuilder) -> Result<Self> {
        match &cfg.kind {
            UnetKind::Film {
                global_cond_dim,
                cond_predict_scale,
            } => Ok(Self::Film(FilmResBlock::new(
                cin,
                cout,
                cfg.diffusion_step_embed_dim + global_cond_dim,
                cfg.kernel_size,
                cfg.n_groups,
                *cond_predict_scale,
                vb,
            )?)),
            UnetKind::CrossAttention {
                n_heads, dropout, ..
            } => Ok(Self::Attn(AttnResBlock::new(
                cin,
                cout,
                cfg.down_dims[0],
                cfg.kernel_size,
                cfg.n_groups,
                *n_heads,
                *dropout,
                vb,
            )?)),
        }
    }

    fn forward(
        &self,
        x: &Tensor,
        cond: &BlockCond,
        train: bool,
        rng: &SharedRng,
    ) -> Result<Tensor> {
        match (self, cond) {
            (Self::Film(b), BlockCond::Film(c)) => b.forward(x, c),
            (Self::Attn(b), BlockCond::Tokens(t, l)) => b.forward(x, t, l, train, rng),
            _ => candle_core::bail!("U-Net block and conditioning kinds differ"),
        }
    }
}

#[derive(Debug, Clone)]
struct DownStage {
    res0: ResBlock,
    res1: ResBlock,
    downsample: Option<Downsample1d>,
}

#[derive(Debug, Clone)]
struct UpStage {
    res0: ResBlock,
    res1: ResBlock,
    upsample: Upsample1d,
}

/// A conditional 1-D U-Net (see the module docs). Parameter names: `step_encoder.{lin0,lin1}`,
/// `down.{i}.{res0,res1,downsample}`, `mid.{0,1}`, `up.{i}.{res0,res1,upsample}`,
/// `final_block`, `final_conv`, and for cross-attention `timestep_to_token`, `global_to_token`.
#[derive(Debug, Clone)]
pub struct ConditionalUnet1d {
    cfg: UnetConfig,
    step_embedding: SinusoidalStepEmbedding,
    step_lin0: Linear,
    step_lin1: Linear,
    tokens: Option<(Linear, Linear)>,
    down: Vec<DownStage>,
    mid: Vec<ResBlock>,
    up: Vec<UpStage>,
    final_block: Conv1dBlock,
    final_conv: Conv1d,
}

impl ConditionalUnet1d {
    /// Builds the U-Net under `vb`. Errors if `down_dims` is empty, a width is not divisible by
    /// `n_groups` (or by the heads for cross-attention), the kernel size is even, or the step
    /// embedding width is odd or < 4.
    pub fn new(cfg: &UnetConfig, vb: VarBuilder) -> Result<Self> {
        let dims = &cfg.down_dims;
        if dims.is_empty() {
            candle_core::bail!("U-Net: down_dims is empty");
        }
        if cfg.kernel_size % 2 == 0 {
            candle_core::bail!(
                "U-Net: kernel size {} must be odd to keep the length",
                cfg.kernel_size
            );
        }
        let dsed = cfg.diffusion_step_embed_dim;
        let step_embedding = SinusoidalStepEmbedding::new(dsed)?;
        let svb = vb.pp("step_encoder");
        let step_lin0 = linear(dsed, 4 * dsed, svb.pp("lin0"))?;
        let step_lin1 = linear(4 * dsed, dsed, svb.pp("lin1"))?;
        let tokens = match &cfg.kind {
            UnetKind::CrossAttention { token_dim, .. } => Some((
                linear(dsed, dims[0], vb.pp("timestep_to_token"))?,
                linear(*token_dim, dims[0], vb.pp("global_to_token"))?,
            )),
            UnetKind::Film { .. } => None,
        };
        let mut all = vec![cfg.input_dim];
        all.extend_from_slice(dims);
        let n = dims.len();
        let mut down = Vec::with_capacity(n);
        for i in 0..n {
            let svb = vb.pp(format!("down.{i}"));
            down.push(DownStage {
                res0: ResBlock::new(cfg, all[i], all[i + 1], svb.pp("res0"))?,
                res1: ResBlock::new(cfg, all[i + 1], all[i + 1], svb.pp("res1"))?,
                downsample: if i + 1 < n {
                    Some(Downsample1d::new(all[i + 1], svb.pp("downsample"))?)
                } else {
                    None
                },
            });
        }
        let last = dims[n - 1];
        let mid = vec![
            ResBlock::new(cfg, last, last, vb.pp("mid.0"))?,
            ResBlock::new(cfg, last, last, vb.pp("mid.1"))?,
        ];
        let mut up = Vec::with_capacity(n.saturating_sub(1));
        for (j, i) in (1..n).rev().enumerate() {
            let (din, dout) = (dims[i - 1], dims[i]);
            let svb = vb.pp(format!("up.{j}"));
            up.push(UpStage {
                res0: ResBlock::new(cfg, 2 * dout, din, svb.pp("res0"))?,
                res1: ResBlock::new(cfg, din, din, svb.pp("res1"))?,
                upsample: Upsample1d::new(din, svb.pp("upsample"))?,
            });
        }
        Ok(Self {
            cfg: cfg.clone(),
            step_embedding,
            step_lin0,
            step_lin1,
            tokens,
            down,
            mid,
            up,
            final_block: Conv1dBlock::new(
                dims[0],
                dims[0],
                cfg.kernel_size,
                cfg.n_groups,
                vb.pp("final_block"),
            )?,
            final_conv: Conv1d::new(dims[0], cfg.input_dim, 1, 1, 0, true, vb.pp("final_conv"))?,
        })
    }

    /// The configuration it was built from.
    pub fn config(&self) -> &UnetConfig {
        &self.cfg
    }

    /// Number of trainable parameters of a U-Net built from `cfg`, computed from the layer
    /// list without building it (the fixed positional table is not a parameter). Used to check
    /// paper-size networks against PyTorch's count.
    pub fn parameter_count(cfg: &UnetConfig) -> usize {
        let k = cfg.kernel_size;
        let conv = |ci: usize, co: usize, k: usize| ci * co * k + co;
        let lin = |i: usize, o: usize| i * o + o;
        let cb = |ci: usize, co: usize| conv(ci, co, k) + 2 * co;
        let res = |ci: usize, co: usize| if ci != co { conv(ci, co, 1) } else { 0 };
        let dsed = cfg.diffusion_step_embed_dim;
        let u = cfg.down_dims.first().copied().unwrap_or(0);
        let block = |ci: usize, co: usize| -> usize {
            let inner = match &cfg.kind {
                UnetKind::Film {
                    global_cond_dim,
                    cond_predict_scale,
                } => lin(
                    dsed + global_cond_dim,
                    if *cond_predict_scale { 2 * co } else { co },
                ),
                UnetKind::CrossAttention { .. } => {
                    lin(u, co)
                        + (cross_attention::N_MODALITIES + cross_attention::N_RANGES) * co
                        + 3 * 2 * co
                        + (3 * co * co + 3 * co)
                        + lin(co, co)
                        + lin(co, 4 * co)
                        + lin(4 * co, co)
                }
            };
            cb(ci, co) + cb(co, co) + inner + res(ci, co)
        };
        let mut n = lin(dsed, 4 * dsed) + lin(4 * dsed, dsed);
        if let UnetKind::CrossAttention { token_dim, .. } = &cfg.kind {
            n += lin(dsed, u) + lin(*token_dim, u);
        }
        let dims = &cfg.down_dims;
        let mut all = vec![cfg.input_dim];
        all.extend_from_slice(dims);
        for i in 0..dims.len() {
            n += block(all[i], all[i + 1]) + block(all[i + 1], all[i + 1]);
            if i + 1 < dims.len() {
                n += conv(all[i + 1], all[i + 1], 3);
            }
        }
        if let Some(&last) = dims.last() {
            n += 2 * block(last, last);
        }
        for i in (1..dims.len()).rev() {
            n += block(2 * dims[i], dims[i - 1])
                + block(dims[i - 1], dims[i - 1])
                + conv(dims[i - 1], dims[i - 1], 4);
        }
        n + cb(u, u) + conv(u, cfg.input_dim, 1)
    }

    /// Diffusion-step features `(B,)` → `(B, dsed)`.
    fn encode_step(&self, timesteps: &Tensor, dtype: candle_core::DType) -> Result<Tensor> {
        let e = self.step_embedding.forward(timesteps, dtype)?;
        self.step_lin1.forward(&mish(&self.step_lin0.forward(&e)?)?)
    }

    /// Predicts noise: `sample` `(B, T, D_a)`, `timesteps` `(B,)` (integer steps), `cond` of the
    /// kind the U-Net was built for → `(B, T, D_a)`. `train` enables the attention dropouts.
    /// Errors on a kind, batch or width mismatch.
    pub fn forward(
        &self,
        sample: &Tensor,
        timesteps: &Tensor,
        cond: UnetCond,
        train: bool,
        rng: &SharedRng,
    ) -> Result<Tensor> {
        let (b, t, da) = sample.dims3()?;
        if da != self.cfg.input_dim {
            candle_core::bail!(
                "U-Net: sample has {da} channels, expected {}",
                self.cfg.input_dim
            );
        }
        if timesteps.dims() != [b] {
            candle_core::bail!("U-Net: timesteps {:?} but batch {b}", timesteps.dims());
        }
        let step = self.encode_step(timesteps, sample.dtype())?;
        let block_cond = match (&self.cfg.kind, cond, &self.tokens) {
            (
                UnetKind::Film {
                    global_cond_dim, ..
                },
                UnetCond::Global(g),
                _,
            ) => {
                if g.dims() != [b, *global_cond_dim] {
                    candle_core::bail!(
                        "U-Net: global cond {:?}, expected [{b}, {global_cond_dim}]",
                        g.dims()
                    );
                }
                BlockCond::Film(Tensor::cat(&[&step, g], 1)?)
            }
            (
                UnetKind::CrossAttention {
                    token_dim, layout, ..
                },
                UnetCond::Tokens(obs),
                Some((t2t, g2t)),
            ) => {
                let (ob, on, od) = obs.dims3()?;
                if ob != b || od != *token_dim || on + 1 != layout.len() {
                    candle_core::bail!(
                        "U-Net: tokens {:?}, expected [{b}, {}, {token_dim}]",
                        obs.dims(),
                        layout.len() - 1
                    );
                }
                let st = t2t.forward(&step)?.unsqueeze(1)?;
                BlockCond::Tokens(Tensor::cat(&[&st, &g2t.forward(obs)?], 1)?, layout)
            }
            _ => candle_core::bail!("U-Net: conditioning does not match the U-Net kind"),
        };
        let mut x = sample.clone();
        let mut skips = Vec::with_capacity(self.down.len());
        for stage in &self.down {
            x = stage.res0.forward(&x, &block_cond, train, rng)?;
            x = stage.res1.forward(&x, &block_cond, train, rng)?;
            skips.push(x.clone());
            if let Some(ds) = &stage.downsample {
                x = ds.forward(&x)?;
            }
        }
        for m in &self.mid {
            x = m.forward(&x, &block_cond, train, rng)?;
        }
        for stage in &self.up {
            let skip = skips
                .pop()
                .ok_or_else(|| candle_core::Error::msg("U-Net: skip stack empty"))?;
            let len = skip.dim(1)?;
            if x.dim(1)? > len {
                x = x.narrow(1, 0, len)?;
            }
            x = Tensor::cat(&[&x, &skip], 2)?;
            x = stage.res0.forward(&x, &block_cond, train, rng)?;
            x = stage.res1.forward(&x, &block_cond, train, rng)?;
            x = stage.upsample.forward(&x)?;
        }
        if x.dim(1)? > t {
            x = x.narrow(1, 0, t)?;
        }
        self.final_conv.forward(&self.final_block.forward(&x)?)
    }
}
