//! Inverted dropout with the network's seeded generator.
//!
//! Training: each element is zeroed with probability `p` and the survivors are scaled by
//! `1/(1 − p)`; evaluation (`train = false`) or `p = 0`: identity. Any shape.

use super::rng::SharedRng;
use candle_core::{Result, Tensor};

/// Applies dropout (see the module docs). Errors if `p` is outside `[0, 1)`.
pub fn dropout(x: &Tensor, p: f64, train: bool, rng: &SharedRng) -> Result<Tensor> {
    if !(0.0..1.0).contains(&p) {
        candle_core::bail!("dropout: probability {p} must be in [0, 1)");
    }
    if !train || p == 0.0 {
        return Ok(x.clone());
    }
    let scale = 1.0 / (1.0 - p) as f32;
    let mask: Vec<f32> = rng
        .uniforms(x.elem_count())
        .into_iter()
        .map(|u| if (u as f64) < p { 0.0 } else { scale })
        .collect();
    let mask = Tensor::from_vec(mask, x.dims(), x.device())?.to_dtype(x.dtype())?;
    x * mask
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn drops_about_p_and_keeps_the_mean() -> Result<()> {
        let rng = SharedRng::new(3);
        let x = Tensor::ones(10_000, candle_core::DType::F32, &Device::Cpu)?;
        let y: Vec<f32> = dropout(&x, 0.25, true, &rng)?.to_vec1()?;
        let zeros = y.iter().filter(|v| **v == 0.0).count();
        assert!((2200..2800).contains(&zeros), "{zeros} zeros");
        let mean = y.iter().sum::<f32>() / y.len() as f32;
        assert!((mean - 1.0).abs() < 0.05, "mean {mean}");
        let same: Vec<f32> = dropout(&x, 0.25, false, &rng)?.to_vec1()?;
        assert!(same.iter().all(|v| *v == 1.0));
        assert!(dropout(&x, 1.0, true, &rng).is_err());
        Ok(())
    }
}
