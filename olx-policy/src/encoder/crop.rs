//! Image crops: a random crop per image in training, the center crop in evaluation.
//!
//! Shapes: `(N, C, H, W)` → `(N, C, h, w)`. Random offsets are drawn independently for every
//! image of the (batch × time) stack from the network's seeded generator.

use crate::nn::SharedRng;
use candle_core::{Result, Tensor};

/// Crops every image to `(h, w)`: at a random position when `train`, else centered. Errors if
/// the crop is larger than the image or empty.
pub fn crop_images(x: &Tensor, h: usize, w: usize, train: bool, rng: &SharedRng) -> Result<Tensor> {
    let (n, _, ih, iw) = x.dims4()?;
    if h == 0 || w == 0 || h > ih || w > iw {
        candle_core::bail!("crop {h}×{w} does not fit images of {ih}×{iw}");
    }
    if h == ih && w == iw {
        return Ok(x.clone());
    }
    if !train {
        return x.narrow(2, (ih - h) / 2, h)?.narrow(3, (iw - w) / 2, w);
    }
    let mut parts = Vec::with_capacity(n);
    for i in 0..n {
        let top = rng.below_or_equal(ih - h);
        let left = rng.below_or_equal(iw - w);
        parts.push(x.narrow(0, i, 1)?.narrow(2, top, h)?.narrow(3, left, w)?);
    }
    Tensor::cat(&parts, 0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};

    #[test]
    fn center_and_random_crops_take_windows_of_the_image() -> Result<()> {
        // Pixel value = 10·row + col, so a crop's top-left value tells its offset.
        let v: Vec<f32> = (0..2 * 6 * 7)
            .map(|i| ((i % 42) / 7 * 10 + (i % 7)) as f32)
            .collect();
        let x = Tensor::from_vec(v, (2, 1, 6, 7), &Device::Cpu)?;
        let rng = SharedRng::new(5);
        let c = crop_images(&x, 4, 4, false, &rng)?;
        assert_eq!(c.dims(), &[2, 1, 4, 4]);
        assert_eq!(c.get(0)?.get(0)?.get(0)?.get(0)?.to_scalar::<f32>()?, 11.0);
        let mut offsets = std::collections::HashSet::new();
        for _ in 0..20 {
            let r = crop_images(&x, 4, 4, true, &rng)?;
            let a: Vec<Vec<f32>> = r.get(0)?.get(0)?.to_vec2()?;
            let (top, left) = ((a[0][0] / 10.0) as usize, (a[0][0] % 10.0) as usize);
            assert!(top <= 2 && left <= 3);
            assert_eq!(a[3][3], a[0][0] + 33.0, "window must be contiguous");
            offsets.insert((top, left));
        }
        assert!(offsets.len() > 3, "random crops should vary: {offsets:?}");
        assert!(crop_images(&x.to_dtype(DType::F32)?, 7, 4, false, &rng).is_err());
        Ok(())
    }
}
