//! Fixed sinusoidal embeddings (no parameters).
//!
//! Two different formulas, as in the reference implementations (research notes §12.3):
//! * [`SinusoidalStepEmbedding`] for the diffusion step `t`: `half = d/2`,
//!   `f_i = exp(−i·ln(10000)/(half − 1))`, `emb = [sin(t·f) | cos(t·f)]` (halves, not interleaved).
//! * [`sinusoidal_position_table`] for observation-token positions: channel `2j` is
//!   `sin(p·w_j)`, channel `2j+1` is `cos(p·w_j)`, `w_j = exp(−2j·ln(10000)/C)` (interleaved).

use candle_core::{DType, Device, Result, Tensor};

/// Sinusoidal embedding of integer diffusion steps: `(B,)` u32 → `(B, dim)`.
#[derive(Debug, Clone)]
pub struct SinusoidalStepEmbedding {
    dim: usize,
}

impl SinusoidalStepEmbedding {
    /// An embedding of even width `dim ≥ 4`; errors otherwise (the `half − 1` denominator
    /// needs `half ≥ 2`).
    pub fn new(dim: usize) -> Result<Self> {
        if dim < 4 || dim % 2 != 0 {
            candle_core::bail!("SinusoidalStepEmbedding: width {dim} must be even and ≥ 4");
        }
        Ok(Self { dim })
    }

    /// Embedding width.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// `timesteps` `(B,)` (any integer or float dtype) → `(B, dim)` in `dtype`.
    pub fn forward(&self, timesteps: &Tensor, dtype: DType) -> Result<Tensor> {
        let half = self.dim / 2;
        let scale = (10000f64).ln() / (half as f64 - 1.0);
        let freqs: Vec<f64> = (0..half).map(|i| (-(i as f64) * scale).exp()).collect();
        let freqs = Tensor::from_vec(freqs, (1, half), timesteps.device())?;
        let t = timesteps.to_dtype(DType::F64)?.unsqueeze(1)?;
        let args = t.broadcast_mul(&freqs)?;
        Tensor::cat(&[&args.sin()?, &args.cos()?], 1)?.to_dtype(dtype)
    }
}

/// The fixed positional table `(max_positions, width)` (interleaved sin/cos, see module docs).
/// Errors if `width` is odd or zero.
pub fn sinusoidal_position_table(
    max_positions: usize,
    width: usize,
    dtype: DType,
    device: &Device,
) -> Result<Tensor> {
    if width == 0 || width % 2 != 0 {
        candle_core::bail!("sinusoidal_position_table: width {width} must be even and positive");
    }
    let mut v = Vec::with_capacity(max_positions * width);
    for p in 0..max_positions {
        for ch in 0..width {
            let j = ch / 2;
            let w = (-(2.0 * j as f64) * (10000f64).ln() / width as f64).exp();
            let a = p as f64 * w;
            v.push(if ch % 2 == 0 { a.sin() } else { a.cos() });
        }
    }
    Tensor::from_vec(v, (max_positions, width), device)?.to_dtype(dtype)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_embedding_uses_half_minus_one_denominator() -> Result<()> {
        let emb = SinusoidalStepEmbedding::new(8)?;
        let t = Tensor::new(&[0u32, 7], &Device::Cpu)?;
        let y: Vec<Vec<f64>> = emb.forward(&t, DType::F64)?.to_vec2()?;
        // half = 4: f_i = 10000^(−i/3).
        for (row, &tt) in y.iter().zip(&[0.0f64, 7.0]) {
            for i in 0..4 {
                let f = 10000f64.powf(-(i as f64) / 3.0);
                assert!((row[i] - (tt * f).sin()).abs() < 1e-12);
                assert!((row[4 + i] - (tt * f).cos()).abs() < 1e-12);
            }
        }
        assert!(SinusoidalStepEmbedding::new(5).is_err());
        Ok(())
    }

    #[test]
    fn position_table_is_interleaved() -> Result<()> {
        let pe: Vec<Vec<f64>> =
            sinusoidal_position_table(5, 6, DType::F64, &Device::Cpu)?.to_vec2()?;
        for (p, row) in pe.iter().enumerate() {
            for j in 0..3 {
                let w = 10000f64.powf(-(2.0 * j as f64) / 6.0);
                assert!((row[2 * j] - (p as f64 * w).sin()).abs() < 1e-12);
                assert!((row[2 * j + 1] - (p as f64 * w).cos()).abs() < 1e-12);
            }
        }
        Ok(())
    }
}
