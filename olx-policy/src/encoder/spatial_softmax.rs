//! Spatial softmax keypoints (robomimic `SpatialSoftmax`, temperature 1).
//!
//! A 1×1 convolution maps the `(N, C, H, W)` feature map to `K` heat maps; each is normalized by
//! a softmax over its `H·W` pixels and reduced to its expected `(x, y)` on the grid
//! `x ∈ linspace(−1, 1, W)`, `y ∈ linspace(−1, 1, H)`. Output `(N, 2K)` ordered
//! `[x_0, y_0, x_1, y_1, …]`. Parameters `conv.{weight,bias}`.

use candle_core::{Result, Tensor, D};
use candle_nn::{Conv2d, Conv2dConfig, VarBuilder};

/// Spatial softmax (see the module docs).
#[derive(Debug, Clone)]
pub struct SpatialSoftmax {
    conv: Conv2d,
    keypoints: usize,
}

fn linspace(n: usize) -> Vec<f32> {
    if n == 1 {
        return vec![0.0];
    }
    (0..n)
        .map(|i| -1.0 + 2.0 * i as f32 / (n - 1) as f32)
        .collect()
}

impl SpatialSoftmax {
    /// Builds the 1×1 convolution `channels → keypoints` under `vb`.
    pub fn new(channels: usize, keypoints: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            conv: candle_nn::conv2d(
                channels,
                keypoints,
                1,
                Conv2dConfig::default(),
                vb.pp("conv"),
            )?,
            keypoints,
        })
    }

    /// `(N, C, H, W)` → `(N, 2K)`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let (n, _, h, w) = x.dims4()?;
        let k = self.keypoints;
        let maps = crate::autocast::conv2d(&self.conv, x)?.reshape((n, k, h * w))?;
        let p = candle_nn::ops::softmax(&maps, D::Minus1)?;
        let (xs, ys) = (linspace(w), linspace(h));
        let mut grid = Vec::with_capacity(h * w * 2);
        for y in &ys {
            for x in &xs {
                grid.push(*x);
                grid.push(*y);
            }
        }
        let grid = Tensor::from_vec(grid, (h * w, 2), x.device())?.to_dtype(x.dtype())?;
        // (N, K, HW) · (HW, 2) → (N, K, 2).
        p.reshape((n * k, h * w))?
            .matmul(&grid)?
            .reshape((n, 2 * k))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{check_input_grad, test_tensor};
    use candle_core::{DType, Device};
    use candle_nn::VarMap;

    #[test]
    fn expected_coordinates_and_gradient() -> Result<()> {
        let map = VarMap::new();
        let ss = SpatialSoftmax::new(
            2,
            3,
            VarBuilder::from_varmap(&map, DType::F64, &Device::Cpu),
        )?;
        let x = (test_tensor(&[2, 2, 3, 4], 0.2)? * 3.0)?;
        let y: Vec<Vec<f64>> = ss.forward(&x)?.to_vec2()?;
        assert_eq!(y[0].len(), 6);
        assert!(y.iter().flatten().all(|v| (-1.0..=1.0).contains(v)));
        check_input_grad(|x| ss.forward(x), &x, 1e-6)
    }
}
