//! ResNet-18 trunk with GroupNorm (robomimic `ResNet18Conv` with BatchNorm replaced by
//! `GroupNorm(C/16, C)`), followed by spatial-softmax keypoints and a linear projection.
//!
//! Trunk: `conv1` 7×7/2 (pad 3, no bias) → GN → ReLU → max-pool 3×3/2 (pad 1) → four stages of two
//! BasicBlocks (64, 128/2, 256/2, 512/2; a 1×1/2 convolution + GN on the shortcut when the
//! shape changes) → `(N, 512, ⌈H/32⌉, ⌈W/32⌉)`. Head: [`SpatialSoftmax`] with 32 keypoints →
//! `Linear(64 → 64)`. Input `(N, 3, H, W)` in `[−1, 1]`, output `(N, 64)`.
//! Parameter names follow torchvision (`conv1`, `bn1`, `layer1.0.conv1`, `layer2.0.downsample.0`).

use super::SpatialSoftmax;
use crate::autocast::conv2d;
use crate::nn::{linear, max_pool2d_padded, GroupNorm, Linear};
use candle_core::{Result, Tensor};
use candle_nn::{Conv2d, Conv2dConfig, VarBuilder};

/// Output feature width of the image encoders.
pub const IMAGE_FEATURE_DIM: usize = 64;

fn conv(cin: usize, cout: usize, k: usize, stride: usize, vb: VarBuilder) -> Result<Conv2d> {
    let cfg = Conv2dConfig {
        padding: k / 2,
        stride,
        ..Default::default()
    };
    candle_nn::conv2d_no_bias(cin, cout, k, cfg, vb)
}

fn gn(c: usize, vb: VarBuilder) -> Result<GroupNorm> {
    GroupNorm::new(c / 16, c, vb)
}

#[derive(Debug, Clone)]
struct BasicBlock {
    conv1: Conv2d,
    bn1: GroupNorm,
    conv2: Conv2d,
    bn2: GroupNorm,
    downsample: Option<(Conv2d, GroupNorm)>,
}

impl BasicBlock {
    fn new(cin: usize, cout: usize, stride: usize, vb: VarBuilder) -> Result<Self> {
        let downsample = if stride != 1 || cin != cout {
            Some((
                conv(cin, cout, 1, stride, vb.pp("downsample.0"))?,
                gn(cout, vb.pp("downsample.1"))?,
            ))
        } else {
            None
        };
        Ok(Self {
            conv1: conv(cin, cout, 3, stride, vb.pp("conv1"))?,
            bn1: gn(cout, vb.pp("bn1"))?,
            conv2: conv(cout, cout, 3, 1, vb.pp("conv2"))?,
            bn2: gn(cout, vb.pp("bn2"))?,
            downsample,
        })
    }

    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let h = self.bn1.forward_nchw(&conv2d(&self.conv1, x)?)?.relu()?;
        let h = self.bn2.forward_nchw(&conv2d(&self.conv2, &h)?)?;
        let s = match &self.downsample {
            Some((c, n)) => n.forward_nchw(&conv2d(c, x)?)?,
            None => x.clone(),
        };
        (h + s)?.relu()
    }
}

/// ResNet-18 + GroupNorm + spatial softmax (see the module docs).
#[derive(Debug, Clone)]
pub struct ResNet18Encoder {
    conv1: Conv2d,
    bn1: GroupNorm,
    blocks: Vec<BasicBlock>,
    pool: SpatialSoftmax,
    proj: Linear,
}

impl ResNet18Encoder {
    /// Builds the encoder under `vb` (`trunk.*`, `pool.*`, `proj.*`).
    pub fn new(vb: VarBuilder) -> Result<Self> {
        let t = vb.pp("trunk");
        let mut blocks = Vec::new();
        let widths = [64, 128, 256, 512];
        let mut cin = 64;
        for (s, &c) in widths.iter().enumerate() {
            let stride = if s == 0 { 1 } else { 2 };
            blocks.push(BasicBlock::new(
                cin,
                c,
                stride,
                t.pp(format!("layer{}.0", s + 1)),
            )?);
            blocks.push(BasicBlock::new(c, c, 1, t.pp(format!("layer{}.1", s + 1)))?);
            cin = c;
        }
        Ok(Self {
            conv1: conv(3, 64, 7, 2, t.pp("conv1"))?,
            bn1: gn(64, t.pp("bn1"))?,
            blocks,
            pool: SpatialSoftmax::new(512, 32, vb.pp("pool"))?,
            proj: linear(64, IMAGE_FEATURE_DIM, vb.pp("proj"))?,
        })
    }

    /// `(N, 3, H, W)` → `(N, 64)`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let h = self.bn1.forward_nchw(&conv2d(&self.conv1, x)?)?.relu()?;
        let mut h = max_pool2d_padded(&h, 3, 2, 1)?;
        for b in &self.blocks {
            h = b.forward(&h)?;
        }
        self.proj.forward(&self.pool.forward(&h)?)
    }
}
