//! Max pooling with padding (ResNet-18's stem: 3×3, stride 2, padding 1), with a backward.
//!
//! candle's `max_pool2d` takes no padding and has no backward when kernel ≠ stride. Here the input
//! is padded with −∞ (so padding never wins), each of the `k²` window offsets is gathered with
//! strided `index_select`s, and the result is their element-wise `maximum` — all ops with
//! gradients. Shapes: `(N, C, H, W)` → `(N, C, H_out, W_out)`, `H_out = (H + 2p − k)/s + 1`.

use candle_core::{Result, Tensor};

fn strided_indices(len_out: usize, stride: usize, offset: usize) -> Vec<u32> {
    (0..len_out).map(|i| (i * stride + offset) as u32).collect()
}

fn pad_neg_inf(x: &Tensor, dim: usize, p: usize) -> Result<Tensor> {
    if p == 0 {
        return Ok(x.clone());
    }
    let mut shape = x.dims().to_vec();
    shape[dim] = p;
    let pad = Tensor::full(f32::NEG_INFINITY, shape, x.device())?.to_dtype(x.dtype())?;
    Tensor::cat(&[&pad, x, &pad], dim)
}

/// Padded max pooling (see the module docs). Errors if `kernel` or `stride` is 0, if
/// `padding ≥ kernel` (a window could be all padding), or if the padded input is smaller than
/// the kernel.
pub fn max_pool2d_padded(
    x: &Tensor,
    kernel: usize,
    stride: usize,
    padding: usize,
) -> Result<Tensor> {
    let (_, _, h, w) = x.dims4()?;
    if kernel == 0 || stride == 0 || padding >= kernel {
        candle_core::bail!(
            "max_pool2d_padded: kernel {kernel}, stride {stride}, padding {padding} invalid"
        );
    }
    if h + 2 * padding < kernel || w + 2 * padding < kernel {
        candle_core::bail!("max_pool2d_padded: input {h}×{w} smaller than kernel {kernel}");
    }
    let h_out = (h + 2 * padding - kernel) / stride + 1;
    let w_out = (w + 2 * padding - kernel) / stride + 1;
    let xp = pad_neg_inf(&pad_neg_inf(x, 2, padding)?, 3, padding)?;
    let dev = x.device();
    let mut out: Option<Tensor> = None;
    for dy in 0..kernel {
        let iy = Tensor::from_vec(strided_indices(h_out, stride, dy), h_out, dev)?;
        let rows = xp.index_select(&iy, 2)?;
        for dx in 0..kernel {
            let ix = Tensor::from_vec(strided_indices(w_out, stride, dx), w_out, dev)?;
            let win = rows.index_select(&ix, 3)?;
            out = Some(match out {
                None => win,
                Some(m) => m.maximum(&win)?,
            });
        }
    }
    out.ok_or_else(|| candle_core::Error::msg("max_pool2d_padded: empty kernel"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{check_input_grad, test_tensor};

    #[test]
    #[allow(clippy::needless_range_loop)]
    fn matches_definition_and_gradient() -> Result<()> {
        let x = test_tensor(&[1, 2, 5, 6], 0.3)?;
        let y = max_pool2d_padded(&x, 3, 2, 1)?;
        assert_eq!(y.dims(), &[1, 2, 3, 3]);
        let xv: Vec<Vec<Vec<Vec<f64>>>> = vec![x.squeeze(0)?.to_vec3()?];
        let yv: Vec<Vec<Vec<f64>>> = y.squeeze(0)?.to_vec3()?;
        for c in 0..2 {
            for i in 0..3 {
                for j in 0..3 {
                    let mut m = f64::NEG_INFINITY;
                    for dy in 0..3 {
                        for dx in 0..3 {
                            let (r, s) = ((2 * i + dy) as isize - 1, (2 * j + dx) as isize - 1);
                            if (0..5).contains(&r) && (0..6).contains(&s) {
                                m = m.max(xv[0][c][r as usize][s as usize]);
                            }
                        }
                    }
                    assert_eq!(yv[c][i][j], m, "c {c} ({i},{j})");
                }
            }
        }
        check_input_grad(|x| max_pool2d_padded(x, 3, 2, 1), &x, 1e-6)
    }
}
