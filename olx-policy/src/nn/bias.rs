//! Per-channel bias and FiLM modulation of channels-last activations, with backward passes that
//! reduce the gradient in one contiguous sweep.
//!
//! candle computes the gradient of a broadcast operand by `sum_keepdim` over the broadcast
//! dimensions, a strided reduction that took about a tenth of a U-Net training step on the CPU.
//! Here that reduction is one pass over contiguous rows. The forward results and gradients
//! equal `x.broadcast_add(bias)` and `x.broadcast_mul(scale)?.broadcast_add(shift)` exactly
//! (same operations, same order).
//!
//! Shapes: [`add_bias`] `x` `(…, C)` + `bias` `(C)` → `(…, C)`; [`film`] `x` `(B, T, C)`,
//! `scale` and `shift` `(B, 1, C)` → `(B, T, C)`.
//!
//! ```
//! use candle_core::{Device, Tensor};
//! use olx_policy::nn::bias::add_bias;
//! let x = Tensor::zeros((2, 3, 4), candle_core::DType::F32, &Device::Cpu)?;
//! let b = Tensor::new(&[1f32, 2., 3., 4.], &Device::Cpu)?;
//! assert_eq!(add_bias(&x, &b)?.dims(), &[2, 3, 4]);
//! # Ok::<(), candle_core::Error>(())
//! ```

use candle_core::{CpuStorage, CustomOp1, CustomOp2, DType, Layout, Result, Shape, Tensor};

fn fused_cpu(x: &Tensor, others: &[&Tensor]) -> bool {
    x.device().is_cpu()
        && matches!(x.dtype(), DType::F32 | DType::F64)
        && others.iter().all(|t| t.dtype() == x.dtype())
}

/// `x + bias` with `bias` `(C)` broadcast over the leading dimensions of `x` `(…, C)`. Errors
/// if the last dimension of `x` is not `C`.
pub fn add_bias(x: &Tensor, bias: &Tensor) -> Result<Tensor> {
    let c = bias.elem_count();
    if bias.rank() != 1 || x.dims().last() != Some(&c) {
        candle_core::bail!(
            "add_bias: bias of shape {:?} does not match the last dimension of {:?}",
            bias.dims(),
            x.dims()
        );
    }
    if fused_cpu(x, &[bias]) {
        return x.contiguous()?.apply_op2(&bias.contiguous()?, BiasAdd);
    }
    x.broadcast_add(bias)
}

/// FiLM modulation `x ⊙ scale + shift`: `x` `(B, T, C)`, `scale` and `shift` `(B, 1, C)`. Errors
/// on other shapes.
pub fn film(x: &Tensor, scale: &Tensor, shift: &Tensor) -> Result<Tensor> {
    let (b, _, c) = x.dims3()?;
    if scale.dims() != [b, 1, c] || shift.dims() != [b, 1, c] {
        candle_core::bail!(
            "film: scale {:?} and shift {:?} must both be ({b}, 1, {c}) for x {:?}",
            scale.dims(),
            shift.dims(),
            x.dims()
        );
    }
    if fused_cpu(x, &[scale, shift]) {
        // The scale's gradient Σ_t dy ⊙ x needs x, so the product keeps it; the shift is a
        // per-sample bias.
        let scaled = x.contiguous()?.apply_op2(&scale.contiguous()?, FilmScale)?;
        return scaled.apply_op2(&shift.contiguous()?, RowBiasAdd);
    }
    x.broadcast_mul(scale)?.broadcast_add(shift)
}

fn slice<'a, T>(v: &'a [T], l: &Layout, op: &str) -> Result<&'a [T]> {
    match l.contiguous_offsets() {
        Some((a, b)) => Ok(&v[a..b]),
        None => candle_core::bail!("{op}: inputs must be contiguous"),
    }
}

/// Maps two CPU storages of one float dtype with `f32`/`f64` versions of the same kernel.
macro_rules! float_pair {
    ($op:expr, $s1:expr, $l1:expr, $s2:expr, $l2:expr, |$a:ident, $b:ident| $body:expr) => {
        match ($s1, $s2) {
            (CpuStorage::F32(x), CpuStorage::F32(y)) => {
                let ($a, $b) = (slice(x, $l1, $op)?, slice(y, $l2, $op)?);
                CpuStorage::F32($body)
            }
            (CpuStorage::F64(x), CpuStorage::F64(y)) => {
                let ($a, $b) = (slice(x, $l1, $op)?, slice(y, $l2, $op)?);
                CpuStorage::F64($body)
            }
            _ => candle_core::bail!("{}: f32 or f64 inputs of one dtype expected", $op),
        }
    };
}

/// `y[r, c] = x[r, c] + b[c]` over rows of width `b.len()`.
fn add_rows<T: Copy + std::ops::Add<Output = T>>(x: &[T], b: &[T]) -> Vec<T> {
    let mut out = Vec::with_capacity(x.len());
    for row in x.chunks_exact(b.len()) {
        out.extend(row.iter().zip(b).map(|(&v, &w)| v + w));
    }
    out
}

/// `y[s, t, c] = x[s, t, c] ∘ p[s, c]` where each sample `s` spans `x.len() / samples` values.
fn per_sample<T: Copy>(x: &[T], p: &[T], c: usize, f: impl Fn(T, T) -> T) -> Vec<T> {
    let samples = p.len() / c;
    let per = x.len() / samples;
    let mut out = Vec::with_capacity(x.len());
    for (xs, ps) in x.chunks_exact(per).zip(p.chunks_exact(c)) {
        for row in xs.chunks_exact(c) {
            out.extend(row.iter().zip(ps).map(|(&v, &w)| f(v, w)));
        }
    }
    out
}

/// Column sums of each sample's rows: `x` holds `groups` blocks of rows of width `c`; the result
/// is `(groups, c)`.
fn column_sums<T: Copy + std::ops::Add<Output = T> + Default>(
    x: &[T],
    groups: usize,
    c: usize,
) -> Vec<T> {
    let mut out = vec![T::default(); groups * c];
    let per = x.len() / groups;
    for (block, acc) in x.chunks_exact(per).zip(out.chunks_exact_mut(c)) {
        for row in block.chunks_exact(c) {
            for (a, &v) in acc.iter_mut().zip(row) {
                *a = *a + v;
            }
        }
    }
    out
}

/// Column sums of `x ⊙ y` per sample (the gradient of a FiLM scale).
fn product_column_sums<T>(x: &[T], y: &[T], groups: usize, c: usize) -> Vec<T>
where
    T: Copy + std::ops::Add<Output = T> + std::ops::Mul<Output = T> + Default,
{
    let mut out = vec![T::default(); groups * c];
    let per = x.len() / groups;
    for ((xb, yb), acc) in x
        .chunks_exact(per)
        .zip(y.chunks_exact(per))
        .zip(out.chunks_exact_mut(c))
    {
        for (xr, yr) in xb.chunks_exact(c).zip(yb.chunks_exact(c)) {
            for ((a, &u), &v) in acc.iter_mut().zip(xr).zip(yr) {
                *a = *a + u * v;
            }
        }
    }
    out
}

/// `x + bias`, bias shared by all rows.
struct BiasAdd;

/// `x + shift`, one shift row per sample (`(B, 1, C)` over `(B, T, C)`).
struct RowBiasAdd;

/// `x ⊙ scale`, one scale row per sample.
struct FilmScale;

/// Column sums of a gradient: `groups` blocks of rows of width `c` → `(groups, c)`.
struct ColumnSums {
    groups: usize,
    c: usize,
}

/// Column sums of `x ⊙ dy` per sample (`groups` blocks of rows of width `c`).
struct ProductColumnSums {
    groups: usize,
    c: usize,
}

impl CustomOp2 for BiasAdd {
    fn name(&self) -> &'static str {
        "olx-bias-add"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let out = float_pair!(self.name(), s1, l1, s2, l2, |x, b| add_rows(x, b));
        Ok((out, l1.shape().clone()))
    }

    fn bwd(
        &self,
        _x: &Tensor,
        bias: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let c = bias.elem_count();
        let db = grad
            .contiguous()?
            .apply_op1_no_bwd(&ColumnSums { groups: 1, c })?
            .reshape(c)?;
        Ok((Some(grad.clone()), Some(db)))
    }
}

impl CustomOp2 for RowBiasAdd {
    fn name(&self) -> &'static str {
        "olx-row-bias-add"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let c = l2.dims()[2];
        let out = float_pair!(self.name(), s1, l1, s2, l2, |x, p| per_sample(
            x,
            p,
            c,
            |a, b| a + b
        ));
        Ok((out, l1.shape().clone()))
    }

    fn bwd(
        &self,
        _x: &Tensor,
        shift: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let (b, _, c) = shift.dims3()?;
        let ds = grad
            .contiguous()?
            .apply_op1_no_bwd(&ColumnSums { groups: b, c })?
            .reshape((b, 1, c))?;
        Ok((Some(grad.clone()), Some(ds)))
    }
}

impl CustomOp2 for FilmScale {
    fn name(&self) -> &'static str {
        "olx-film-scale"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let c = l2.dims()[2];
        let out = float_pair!(self.name(), s1, l1, s2, l2, |x, p| per_sample(
            x,
            p,
            c,
            |a, b| a * b
        ));
        Ok((out, l1.shape().clone()))
    }

    fn bwd(
        &self,
        x: &Tensor,
        scale: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let (b, _, c) = scale.dims3()?;
        let grad = grad.contiguous()?;
        let dx = grad.apply_op2_no_bwd(scale, &FilmScale)?;
        let dscale = x
            .apply_op2_no_bwd(&grad, &ProductColumnSums { groups: b, c })?
            .reshape((b, 1, c))?;
        Ok((Some(dx), Some(dscale)))
    }
}

impl CustomOp1 for ColumnSums {
    fn name(&self) -> &'static str {
        "olx-column-sums"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let (g, c) = (self.groups, self.c);
        let out = match s {
            CpuStorage::F32(v) => CpuStorage::F32(column_sums(slice(v, l, self.name())?, g, c)),
            CpuStorage::F64(v) => CpuStorage::F64(column_sums(slice(v, l, self.name())?, g, c)),
            _ => candle_core::bail!("{}: f32 or f64 expected", self.name()),
        };
        Ok((out, Shape::from((g, c))))
    }
}

impl CustomOp2 for ProductColumnSums {
    fn name(&self) -> &'static str {
        "olx-product-column-sums"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (g, c) = (self.groups, self.c);
        let out = float_pair!(self.name(), s1, l1, s2, l2, |x, y| product_column_sums(
            x, y, g, c
        ));
        Ok((out, Shape::from((g, c))))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{check_input_grad, test_tensor};
    use candle_core::{Device, Var};

    fn assert_same(a: &Tensor, b: &Tensor) -> Result<()> {
        assert_eq!(a.dims(), b.dims());
        let (a, b): (Vec<f64>, Vec<f64>) =
            (a.flatten_all()?.to_vec1()?, b.flatten_all()?.to_vec1()?);
        for (p, q) in a.iter().zip(&b) {
            assert!((p - q).abs() < 1e-12, "{p} vs {q}");
        }
        Ok(())
    }

    #[test]
    fn forward_and_gradients_equal_the_broadcast_ops() -> Result<()> {
        let x = Var::from_tensor(&test_tensor(&[3, 5, 4], 0.1)?)?;
        let bias = Var::from_tensor(&test_tensor(&[4], 0.7)?)?;
        let scale = Var::from_tensor(&test_tensor(&[3, 1, 4], 1.1)?)?;
        let shift = Var::from_tensor(&test_tensor(&[3, 1, 4], 2.3)?)?;
        let fused = film(&add_bias(&x, &bias)?, &scale, &shift)?;
        let plain = x
            .broadcast_add(&bias)?
            .broadcast_mul(&scale)?
            .broadcast_add(&shift)?;
        assert_same(&fused, &plain)?;
        let r = test_tensor(&[3, 5, 4], 0.5)?;
        let gf = (fused * &r)?.sum_all()?.backward()?;
        let gp = (plain * &r)?.sum_all()?.backward()?;
        for v in [&x, &bias, &scale, &shift] {
            assert_same(gf.get(v).unwrap(), gp.get(v).unwrap())?;
        }
        Ok(())
    }

    #[test]
    fn gradients_match_finite_differences() -> Result<()> {
        let x = test_tensor(&[2, 3, 4], 0.3)?;
        let bias = test_tensor(&[4], 0.9)?;
        let scale = test_tensor(&[2, 1, 4], 1.7)?;
        let shift = test_tensor(&[2, 1, 4], 2.9)?;
        check_input_grad(|x| film(&add_bias(x, &bias)?, &scale, &shift), &x, 1e-6)?;
        check_input_grad(|b| film(&add_bias(&x, b)?, &scale, &shift), &bias, 1e-6)?;
        check_input_grad(|s| film(&x, s, &shift), &scale, 1e-6)?;
        check_input_grad(|s| film(&x, &scale, s), &shift, 1e-6)
    }

    #[test]
    fn shape_mismatches_are_errors() -> Result<()> {
        let x = Tensor::zeros((2, 3, 4), DType::F32, &Device::Cpu)?;
        let b5 = Tensor::zeros(5, DType::F32, &Device::Cpu)?;
        let err = add_bias(&x, &b5).unwrap_err().to_string();
        assert!(err.contains("[5]") && err.contains("[2, 3, 4]"), "{err}");
        let s = Tensor::zeros((2, 1, 4), DType::F32, &Device::Cpu)?;
        let wrong = Tensor::zeros((1, 1, 4), DType::F32, &Device::Cpu)?;
        let err = film(&x, &s, &wrong).unwrap_err().to_string();
        assert!(err.contains("(2, 1, 4)"), "{err}");
        Ok(())
    }
}
