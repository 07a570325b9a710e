//! A small CNN for 76–96 px images (laptop preset), with spatial-softmax keypoints.
//!
//! Four 3×3 convolutions with GroupNorm(C/16) and ReLU: 3→32 /2, 32→64 /2, 64→128 /2, 128→128 /1
//! (an 84 px crop gives an 11×11 map), then [`SpatialSoftmax`] (32 keypoints) → `Linear(64→64)`.
//! Input `(N, 3, H, W)` in `[−1, 1]`, output `(N, 64)`. Parameters `conv{i}`, `norm{i}`, `pool`,
//! `proj`.

use super::{SpatialSoftmax, IMAGE_FEATURE_DIM};
use crate::nn::{linear, GroupNorm, Linear};
use candle_core::{Result, Tensor};
use candle_nn::{Conv2d, Conv2dConfig, VarBuilder};

/// The small CNN encoder (see the module docs).
#[derive(Debug, Clone)]
pub struct SmallCnnEncoder {
    layers: Vec<(Conv2d, GroupNorm)>,
    pool: SpatialSoftmax,
    proj: Linear,
}

impl SmallCnnEncoder {
    /// Builds the encoder under `vb`.
    pub fn new(vb: VarBuilder) -> Result<Self> {
        let spec = [(3, 32, 2), (32, 64, 2), (64, 128, 2), (128, 128, 1)];
        let mut layers = Vec::new();
        for (i, &(cin, cout, stride)) in spec.iter().enumerate() {
            let cfg = Conv2dConfig {
                padding: 1,
                stride,
                ..Default::default()
            };
            layers.push((
                candle_nn::conv2d(cin, cout, 3, cfg, vb.pp(format!("conv{i}")))?,
                GroupNorm::new(cout / 16, cout, vb.pp(format!("norm{i}")))?,
            ));
        }
        Ok(Self {
            layers,
            pool: SpatialSoftmax::new(128, 32, vb.pp("pool"))?,
            proj: linear(64, IMAGE_FEATURE_DIM, vb.pp("proj"))?,
        })
    }

    /// `(N, 3, H, W)` → `(N, 64)`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let mut h = x.clone();
        for (c, n) in &self.layers {
            h = n.forward_nchw(&crate::autocast::conv2d(c, &h)?)?.relu()?;
        }
        self.proj.forward(&self.pool.forward(&h)?)
    }
}
