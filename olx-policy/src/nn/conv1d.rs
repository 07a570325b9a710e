//! 1-D convolution as unfold + one matmul, in channels-last layout.
//!
//! `y[b, t, o] = bias[o] + Σ_{c, j} w[o, c, j] · x_pad[b, t·stride + j, c]`, where `x_pad` is `x`
//! zero-padded by `padding` frames on both ends of the time axis (PyTorch's `Conv1d` semantics).
//!
//! Shapes: input `(B, T, C_in)`, weight `(C_out, C_in, k)` (PyTorch layout), bias `(C_out)`,
//! output `(B, T_out, C_out)` with `T_out = (T + 2·padding − k) / stride + 1`.
//!
//! candle's native `conv1d` computes a wrong weight gradient in 0.11.1; this layer uses only
//! `index_select`, `reshape` and `matmul`, whose gradients are correct.
//!
//! ```
//! use candle_core::{DType, Device, Tensor};
//! use candle_nn::{VarBuilder, VarMap};
//! use olx_policy::nn::Conv1d;
//! let map = VarMap::new();
//! let vb = VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu);
//! let conv = Conv1d::new(3, 8, 5, 1, 2, true, vb.pp("conv"))?;
//! let x = Tensor::zeros((2, 16, 3), DType::F32, &Device::Cpu)?;
//! assert_eq!(conv.forward(&x)?.dims(), &[2, 16, 8]);
//! # Ok::<(), candle_core::Error>(())
//! ```

use super::prepared::Prepared;
use candle_core::{CpuStorage, CustomOp1, DType, Layout, Result, Shape, Tensor};
use candle_nn::{Init, VarBuilder};

/// Gathers the receptive fields of a channels-last sequence.
///
/// `x` `(B, T, C)` → `(B, T_out, k·C)` where column block `j` holds the padded input frame
/// `t·stride + j` (`T_out = (T + 2·padding − k) / stride + 1`). Errors if `k` or `stride` is 0 or
/// the padded sequence is shorter than `k`.
pub fn unfold1d(x: &Tensor, k: usize, stride: usize, padding: usize) -> Result<Tensor> {
    let (b, t, c) = x.dims3()?;
    if k == 0 || stride == 0 {
        candle_core::bail!("unfold1d: kernel size {k} and stride {stride} must be positive");
    }
    let t_pad = t + 2 * padding;
    if t_pad < k {
        candle_core::bail!("unfold1d: padded length {t_pad} (T = {t}) is shorter than kernel {k}");
    }
    let t_out = (t_pad - k) / stride + 1;
    if k == 1 && stride == 1 && padding == 0 {
        return Ok(x.clone());
    }
    // `index_select` needs a contiguous input (an attention block's output may not be, nor
    // its zero-padded copy).
    let x = if padding > 0 {
        x.pad_with_zeros(1, padding, padding)?.contiguous()?
    } else {
        x.contiguous()?
    };
    let mut idx = Vec::with_capacity(t_out * k);
    for o in 0..t_out {
        for j in 0..k {
            idx.push((o * stride + j) as u32);
        }
    }
    let idx = Tensor::from_vec(idx, t_out * k, x.device())?;
    x.index_select(&idx, 1)?.reshape((b, t_out, k * c))
}

/// The convolution weight `(O, C, k)` as the product's `(k·C, O)` matrix (row `j·C + c` holds
/// `w[·, c, j]`), i.e. `permute(2, 1, 0)` then `reshape`. On the CPU (f32/f64) one blocked pass
/// each way (the backward is the inverse transpose, a contiguous gradient); elsewhere candle's
/// strided copy. Errors if `weight` is not 3-D.
pub fn weight_matrix(weight: &Tensor) -> Result<Tensor> {
    let (o, c, k) = weight.dims3()?;
    if weight.device().is_cpu() && matches!(weight.dtype(), DType::F32 | DType::F64) {
        return weight.contiguous()?.apply_op1(WeightMatrixOp { o, c, k });
    }
    weight.permute((2, 1, 0))?.reshape((k * c, o))
}

/// `(O, C, k)` → `(k·C, O)` ([`weight_matrix`]).
struct WeightMatrixOp {
    o: usize,
    c: usize,
    k: usize,
}

/// Its backward: `(k·C, O)` → `(O, C, k)`.
struct WeightMatrixBwdOp {
    o: usize,
    c: usize,
    k: usize,
}

/// Output channels per block of the transposes: the block's rows of both layouts stay in
/// cache while the channels advance.
const TRANSPOSE_BLOCK: usize = 16;

/// `to_matrix`: `w (O, C, k)` → `(k·C, O)`; otherwise the inverse, `(k·C, O)` → `(O, C, k)`.
fn transpose_weight<E: Copy + Default>(
    src: &[E],
    o: usize,
    c: usize,
    k: usize,
    to_matrix: bool,
) -> Vec<E> {
    let mut out = vec![E::default(); o * c * k];
    for o0 in (0..o).step_by(TRANSPOSE_BLOCK) {
        for ci in 0..c {
            for oi in o0..(o0 + TRANSPOSE_BLOCK).min(o) {
                let kernel = (oi * c + ci) * k;
                for j in 0..k {
                    let row = (j * c + ci) * o + oi;
                    if to_matrix {
                        out[row] = src[kernel + j];
                    } else {
                        out[kernel + j] = src[row];
                    }
                }
            }
        }
    }
    out
}

fn transpose_storage(
    name: &str,
    s: &CpuStorage,
    l: &Layout,
    (o, c, k): (usize, usize, usize),
    to_matrix: bool,
) -> Result<CpuStorage> {
    let Some((a, b)) = l.contiguous_offsets() else {
        candle_core::bail!("{name}: input must be contiguous");
    };
    if b - a != o * c * k {
        candle_core::bail!("{name}: {} elements, expected {o}·{c}·{k}", b - a);
    }
    Ok(match s {
        CpuStorage::F32(v) => CpuStorage::F32(transpose_weight(&v[a..b], o, c, k, to_matrix)),
        CpuStorage::F64(v) => CpuStorage::F64(transpose_weight(&v[a..b], o, c, k, to_matrix)),
        _ => candle_core::bail!("{name}: only f32 and f64 are supported"),
    })
}

impl CustomOp1 for WeightMatrixOp {
    fn name(&self) -> &'static str {
        "olx-conv-weight-matrix"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let out = transpose_storage(self.name(), s, l, (self.o, self.c, self.k), true)?;
        Ok((out, Shape::from((self.k * self.c, self.o))))
    }

    fn bwd(&self, _arg: &Tensor, _res: &Tensor, grad_res: &Tensor) -> Result<Option<Tensor>> {
        let back = WeightMatrixBwdOp {
            o: self.o,
            c: self.c,
            k: self.k,
        };
        Ok(Some(grad_res.contiguous()?.apply_op1_no_bwd(&back)?))
    }
}

impl CustomOp1 for WeightMatrixBwdOp {
    fn name(&self) -> &'static str {
        "olx-conv-weight-matrix-bwd"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let out = transpose_storage(self.name(), s, l, (self.o, self.c, self.k), false)?;
        Ok((out, Shape::from((self.o, self.c, self.k))))
    }
}

/// PyTorch's default initialization bound for a layer with `fan_in` inputs: `1/√fan_in`.
pub(crate) fn torch_uniform(fan_in: usize) -> Init {
    let bound = 1.0 / (fan_in.max(1) as f64).sqrt();
    Init::Uniform {
        lo: -bound,
        up: bound,
    }
}

/// A 1-D convolution (see the module docs for the formula and shapes).
#[derive(Debug, Clone)]
pub struct Conv1d {
    /// `(C_out, C_in, k)`.
    weight: Tensor,
    /// `(C_out)`.
    bias: Option<Tensor>,
    kernel_size: usize,
    stride: usize,
    padding: usize,
    /// The weight as the product's `(k·C_in, C_out)` matrix, kept for a frozen weight.
    matrix: Prepared<Tensor>,
}

impl Conv1d {
    /// Builds the layer with parameters `weight` `(C_out, C_in, k)` and (if `bias`) `bias`
    /// `(C_out)` under `vb`, initialized like PyTorch (uniform ±1/√(C_in·k)). Errors if a
    /// parameter exists in `vb` with another shape, or if `k` or `stride` is 0.
    pub fn new(
        in_channels: usize,
        out_channels: usize,
        kernel_size: usize,
        stride: usize,
        padding: usize,
        bias: bool,
        vb: VarBuilder,
    ) -> Result<Self> {
        if kernel_size == 0 || stride == 0 {
            candle_core::bail!(
                "Conv1d: kernel size {kernel_size} and stride {stride} must be positive"
            );
        }
        let init = torch_uniform(in_channels * kernel_size);
        let weight = vb.get_with_hints((out_channels, in_channels, kernel_size), "weight", init)?;
        let bias = if bias {
            Some(vb.get_with_hints(out_channels, "bias", init)?)
        } else {
            None
        };
        Ok(Self {
            weight,
            bias,
            kernel_size,
            stride,
            padding,
            matrix: Prepared::default(),
        })
    }

    /// The weight `(C_out, C_in, k)`.
    pub fn weight(&self) -> &Tensor {
        &self.weight
    }

    /// The bias `(C_out)`, if any.
    pub fn bias(&self) -> Option<&Tensor> {
        self.bias.as_ref()
    }

    /// `(B, T, C_in)` → `(B, T_out, C_out)`. Errors on a channel mismatch or a too short input.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let (b, _, c) = x.dims3()?;
        let (o, ci, k) = self.weight.dims3()?;
        if c != ci {
            candle_core::bail!("Conv1d: input has {c} channels, the weight expects {ci}");
        }
        let cols = unfold1d(x, k, self.stride, self.padding)?;
        let t_out = cols.dim(1)?;
        // (O, C, k) -> (k, C, O) -> (k·C, O): row j·C + c matches unfold's column j·C + c.
        let w = self
            .matrix
            .get_or_make(&[&self.weight], || weight_matrix(&self.weight))?;
        let y = crate::autocast::matmul(&cols.reshape((b * t_out, k * c))?, &w)?;
        let y = match &self.bias {
            Some(bias) => super::bias::add_bias(&y, bias)?,
            None => y,
        };
        debug_assert_eq!(k, self.kernel_size);
        y.reshape((b, t_out, o))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{check_input_grad, check_var_grads, test_tensor};
    use candle_core::{DType, Device};
    use candle_nn::VarMap;

    /// The direct definition of the convolution, element by element.
    #[allow(clippy::needless_range_loop)]
    fn reference(x: &Tensor, w: &Tensor, b: &Tensor, stride: usize, pad: usize) -> Vec<f64> {
        let xv: Vec<Vec<Vec<f64>>> = x.to_vec3().unwrap();
        let wv: Vec<Vec<Vec<f64>>> = w.to_vec3().unwrap();
        let bv: Vec<f64> = b.to_vec1().unwrap();
        let (nb, t, c) = (xv.len(), xv[0].len(), xv[0][0].len());
        let (o, k) = (wv.len(), wv[0][0].len());
        let t_out = (t + 2 * pad - k) / stride + 1;
        let mut out = Vec::new();
        for bi in 0..nb {
            for ti in 0..t_out {
                for oi in 0..o {
                    let mut s = bv[oi];
                    for j in 0..k {
                        let p = (ti * stride + j) as isize - pad as isize;
                        if p < 0 || p >= t as isize {
                            continue;
                        }
                        for ci in 0..c {
                            s += wv[oi][ci][j] * xv[bi][p as usize][ci];
                        }
                    }
                    out.push(s);
                }
            }
        }
        out
    }

    #[test]
    fn the_weight_matrix_and_its_gradient_are_the_permuted_ones() -> Result<()> {
        for (o, c, k) in [(7, 3, 5), (40, 33, 3), (1, 1, 1)] {
            let w = test_tensor(&[o, c, k], 0.7)?.to_dtype(DType::F32)?;
            let v = candle_core::Var::from_tensor(&w)?;
            let ours = weight_matrix(v.as_tensor())?;
            let theirs = v.as_tensor().permute((2, 1, 0))?.reshape((k * c, o))?;
            let same = |a: &Tensor, b: &Tensor| -> Result<bool> {
                Ok(a.flatten_all()?.to_vec1::<f32>()? == b.flatten_all()?.to_vec1::<f32>()?)
            };
            assert!(same(&ours, &theirs)?, "{o}x{c}x{k}: matrix");
            let r = test_tensor(&[k * c, o], 1.9)?.to_dtype(DType::F32)?;
            let grad = |m: &Tensor| -> Result<Tensor> {
                Ok((m * &r)?
                    .sum_all()?
                    .backward()?
                    .get(v.as_tensor())
                    .unwrap()
                    .clone())
            };
            assert!(
                same(&grad(&ours)?, &grad(&theirs)?)?,
                "{o}x{c}x{k}: gradient"
            );
        }
        Ok(())
    }

    #[test]
    fn forward_matches_definition_for_strides_and_paddings() -> Result<()> {
        for &(k, stride, pad, t) in &[(5, 1, 2, 7), (3, 2, 1, 8), (3, 2, 1, 7), (1, 1, 0, 4)] {
            let map = VarMap::new();
            let vb = VarBuilder::from_varmap(&map, DType::F64, &Device::Cpu);
            let conv = Conv1d::new(3, 4, k, stride, pad, true, vb)?;
            let x = test_tensor(&[2, t, 3], 0.3)?;
            let y = conv.forward(&x)?;
            let want = reference(&x, conv.weight(), conv.bias().unwrap(), stride, pad);
            let got: Vec<f64> = y.flatten_all()?.to_vec1()?;
            assert_eq!(got.len(), want.len(), "k {k} s {stride} p {pad}");
            for (g, w) in got.iter().zip(&want) {
                assert!(
                    (g - w).abs() < 1e-12,
                    "k {k} s {stride} p {pad}: {g} vs {w}"
                );
            }
        }
        Ok(())
    }

    /// A strided view (as an attention block's output can be) convolves as its contiguous
    /// copy does, padded or not.
    #[test]
    fn non_contiguous_inputs_convolve_like_contiguous_ones() -> Result<()> {
        for &(k, stride, pad) in &[(5, 1, 2), (3, 2, 0)] {
            let map = VarMap::new();
            let vb = VarBuilder::from_varmap(&map, DType::F64, &Device::Cpu);
            let conv = Conv1d::new(3, 4, k, stride, pad, true, vb)?;
            let x = test_tensor(&[2, 3, 7], 0.3)?.transpose(1, 2)?;
            assert!(!x.is_contiguous());
            let got: Vec<f64> = conv.forward(&x)?.flatten_all()?.to_vec1()?;
            let want: Vec<f64> = conv.forward(&x.contiguous()?)?.flatten_all()?.to_vec1()?;
            assert_eq!(got, want, "k {k} s {stride} p {pad}");
        }
        Ok(())
    }

    #[test]
    fn gradients_match_finite_differences() -> Result<()> {
        let map = VarMap::new();
        let vb = VarBuilder::from_varmap(&map, DType::F64, &Device::Cpu);
        let conv = Conv1d::new(3, 4, 5, 1, 2, true, vb)?;
        let x = test_tensor(&[2, 6, 3], 0.7)?;
        check_input_grad(|x| conv.forward(x), &x, 1e-6)?;
        check_var_grads(|| conv.forward(&x), &map, 1e-6)?;
        let strided = Conv1d::new(
            3,
            3,
            3,
            2,
            1,
            true,
            VarBuilder::from_varmap(&map, DType::F64, &Device::Cpu).pp("s"),
        )?;
        check_input_grad(|x| strided.forward(x), &x, 1e-6)?;
        Ok(())
    }
}
