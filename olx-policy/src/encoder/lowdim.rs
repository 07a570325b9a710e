//! Low-dimensional observation encoder: identity or a two-layer MLP.
//!
//! Shapes: `(N, low_dim)` → `(N, F)` with `F = low_dim` (identity) or `F = out_dim`
//! (`Linear(low_dim→hidden) → Mish → Linear(hidden→out)`, parameters `lin0`, `lin1`).

use crate::nn::{linear, mish, Linear};
use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;
use serde::{Deserialize, Serialize};

/// How low-dimensional observations are encoded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum LowDimEncoderKind {
    /// Pass the (normalized) values through unchanged, as Diffusion Policy does.
    Identity,
    /// A two-layer MLP with Mish.
    Mlp {
        /// Hidden width.
        hidden_dim: usize,
        /// Output width `F`.
        out_dim: usize,
    },
}

/// A built low-dimensional encoder (see the module docs).
#[derive(Debug, Clone)]
pub enum LowDimEncoder {
    /// Identity of the given width.
    Identity(usize),
    /// Two linear layers with Mish between them.
    Mlp(Linear, Linear),
}

impl LowDimEncoder {
    /// Builds the encoder for `low_dim` inputs under `vb`.
    pub fn new(kind: &LowDimEncoderKind, low_dim: usize, vb: VarBuilder) -> Result<Self> {
        Ok(match kind {
            LowDimEncoderKind::Identity => Self::Identity(low_dim),
            LowDimEncoderKind::Mlp {
                hidden_dim,
                out_dim,
            } => Self::Mlp(
                linear(low_dim, *hidden_dim, vb.pp("lin0"))?,
                linear(*hidden_dim, *out_dim, vb.pp("lin1"))?,
            ),
        })
    }

    /// Output width `F`.
    pub fn out_dim(&self) -> Result<usize> {
        match self {
            Self::Identity(d) => Ok(*d),
            Self::Mlp(_, l) => l.weight().dim(0),
        }
    }

    /// `(N, low_dim)` → `(N, F)`. Errors on a width mismatch.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        match self {
            Self::Identity(d) => {
                let (_, w) = x.dims2()?;
                if w != *d {
                    candle_core::bail!("low-dim encoder: input width {w}, expected {d}");
                }
                Ok(x.clone())
            }
            Self::Mlp(a, b) => b.forward(&mish(&a.forward(x)?)?),
        }
    }
}
