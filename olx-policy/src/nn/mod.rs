//! Building blocks of the Diffusion Policy networks, written so that every gradient is right.
//!
//! candle 0.11.1 on CPU computes wrong Conv1d weight gradients, has no backward for
//! `conv_transpose1d` and for padded max-pooling, gives NaN Mish gradients for large inputs,
//! and its fused `LayerNorm`/`softmax_last_dim` kernels have no backward at all. The layers here
//! avoid all of these: 1-D convolutions are an unfold (one `index_select`) followed by one matmul,
//! transposed convolutions are the same unfold with a block weight matrix, max-pooling is an
//! element-wise maximum over strided gathers, and the normalizations and activations are either
//! composed of differentiable ops or custom ops with a hand-written backward.
//!
//! 1-D layers use the **channels-last** layout `(batch, time, channels)`: it makes every
//! convolution one large matmul and matches the attention blocks' `(batch, tokens, channels)`.
//! Weights keep PyTorch's layouts (`Conv1d`: `(out, in, k)`, `ConvTranspose1d`: `(in, out, k)`),
//! so a PyTorch state dict maps onto them name by name.

pub mod attention;
pub mod bias;
pub mod conv1d;
pub mod conv_block;
pub mod dropout;
mod elementwise;
pub mod embedding;
pub mod gelu;
pub mod gradcheck;
pub mod linear;
pub mod mish;
pub mod norm;
pub mod pool;
mod prepared;
pub mod resample;
pub mod rng;

pub use attention::{LayerNorm, MultiHeadAttention};
pub use conv1d::Conv1d;
pub use conv_block::Conv1dBlock;
pub use dropout::dropout;
pub use embedding::{sinusoidal_position_table, SinusoidalStepEmbedding};
pub use gelu::gelu;
pub use linear::{linear, Linear};
pub use mish::{mish, mish_composed};
pub use norm::GroupNorm;
pub use pool::max_pool2d_padded;
pub use resample::{Downsample1d, Upsample1d};
pub use rng::SharedRng;
