//! Group normalization for channels-last sequences and for NCHW images.
//!
//! The `C` channels are split into `G` contiguous groups; each sample's group is normalized over
//! its channels and all time steps (or pixels), `x̂ = (x − μ)/√(σ² + ε)` with the biased variance,
//! then scaled and shifted per channel: `y = γ ⊙ x̂ + β` (PyTorch's `GroupNorm`, `ε = 1e-5`).
//!
//! Shapes: [`GroupNorm::forward`] `(B, T, C)` → `(B, T, C)`; [`GroupNorm::forward_nchw`]
//! `(N, C, H, W)` → `(N, C, H, W)`. Parameters `weight` (γ, ones) and `bias` (β, zeros), `(C)`.

use candle_core::{CpuStorage, CustomOp3, DType, Layout, Result, Shape, Tensor};
use candle_nn::{Init, VarBuilder};

/// PyTorch's default `GroupNorm` epsilon.
pub const GROUP_NORM_EPS: f64 = 1e-5;

/// Group normalization (see the module docs).
#[derive(Debug, Clone)]
pub struct GroupNorm {
    weight: Tensor,
    bias: Tensor,
    groups: usize,
    eps: f64,
}

impl GroupNorm {
    /// Builds `weight` and `bias` `(C)` under `vb`. Errors if `groups` is 0 or does not divide
    /// `channels`.
    pub fn new(groups: usize, channels: usize, vb: VarBuilder) -> Result<Self> {
        if groups == 0 || channels % groups != 0 {
            candle_core::bail!(
                "GroupNorm: {channels} channels cannot be split into {groups} groups"
            );
        }
        Ok(Self {
            weight: vb.get_with_hints(channels, "weight", Init::Const(1.0))?,
            bias: vb.get_with_hints(channels, "bias", Init::Const(0.0))?,
            groups,
            eps: GROUP_NORM_EPS,
        })
    }

    /// Number of groups `G`.
    pub fn groups(&self) -> usize {
        self.groups
    }

    /// Channels-last: `(B, T, C)` → `(B, T, C)`. Errors if `C` differs from the layer's.
    ///
    /// On the CPU (f32/f64) this is one fused pass with a hand-written backward; elsewhere it is
    /// composed of candle ops ([`GroupNorm::forward_composed`]).
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let (_, _, c) = x.dims3()?;
        self.check_channels(c)?;
        if x.device().is_cpu()
            && matches!(x.dtype(), DType::F32 | DType::F64)
            && self.weight.dtype() == x.dtype()
        {
            let op = FusedGroupNorm {
                groups: self.groups,
                eps: self.eps,
            };
            return x.contiguous()?.apply_op3(
                &self.weight.contiguous()?,
                &self.bias.contiguous()?,
                op,
            );
        }
        self.forward_composed(x)
    }

    /// [`GroupNorm::forward`] composed of differentiable candle ops (any device).
    pub fn forward_composed(&self, x: &Tensor) -> Result<Tensor> {
        let (b, t, c) = x.dims3()?;
        self.check_channels(c)?;
        let g = self.groups;
        let xg = x.reshape((b, t, g, c / g))?;
        let mean = xg.mean_keepdim((1, 3))?;
        let xc = xg.broadcast_sub(&mean)?;
        let var = xc.sqr()?.mean_keepdim((1, 3))?;
        let xn = xc.broadcast_div(&(var + self.eps)?.sqrt()?)?;
        xn.reshape((b, t, c))?
            .broadcast_mul(&self.weight)?
            .broadcast_add(&self.bias)
    }

    /// Images: `(N, C, H, W)` → `(N, C, H, W)`. Errors if `C` differs from the layer's.
    pub fn forward_nchw(&self, x: &Tensor) -> Result<Tensor> {
        let (n, c, h, w) = x.dims4()?;
        self.check_channels(c)?;
        let g = self.groups;
        let xg = x.reshape((n, g, (c / g) * h * w))?;
        let mean = xg.mean_keepdim(2)?;
        let xc = xg.broadcast_sub(&mean)?;
        let var = xc.sqr()?.mean_keepdim(2)?;
        let xn = xc.broadcast_div(&(var + self.eps)?.sqrt()?)?;
        let gamma = self.weight.reshape((1, c, 1, 1))?;
        let beta = self.bias.reshape((1, c, 1, 1))?;
        xn.reshape((n, c, h, w))?
            .broadcast_mul(&gamma)?
            .broadcast_add(&beta)
    }

    fn check_channels(&self, c: usize) -> Result<()> {
        let want = self.weight.dim(0)?;
        if c != want {
            candle_core::bail!("GroupNorm: input has {c} channels, the layer has {want}");
        }
        Ok(())
    }
}

/// Element types of the fused kernels: per-element arithmetic runs in the tensor's own
/// precision, sums over a group or over time in `f64`.
trait Elem:
    Copy
    + Default
    + Send
    + Sync
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
{
    fn to64(self) -> f64;
    fn from64(v: f64) -> Self;
}

impl Elem for f32 {
    fn to64(self) -> f64 {
        self as f64
    }
    fn from64(v: f64) -> Self {
        v as f32
    }
}

impl Elem for f64 {
    fn to64(self) -> f64 {
        self
    }
    fn from64(v: f64) -> Self {
        v
    }
}

/// `Σ xs` and `Σ (xs − m)²` in `f64`, over four independent partial sums (so the loop can use
/// vector lanes).
fn sums<E: Elem>(xs: &[E], m: f64) -> (f64, f64) {
    let (mut s, mut q) = ([0.0f64; 4], [0.0f64; 4]);
    let mut quads = xs.chunks_exact(4);
    for quad in &mut quads {
        for i in 0..4 {
            let v = quad[i].to64();
            s[i] += v;
            q[i] += (v - m) * (v - m);
        }
    }
    for &v in quads.remainder() {
        let v = v.to64();
        s[0] += v;
        q[0] += (v - m) * (v - m);
    }
    (s.iter().sum(), q.iter().sum())
}

/// Per-group mean and 1/σ of one sample `(T, C)` (two passes: mean, then variance).
fn group_stats<E: Elem>(x: &[E], c: usize, g: usize, eps: f64) -> (Vec<f64>, Vec<f64>) {
    let cg = c / g;
    let n = (x.len() / c * cg) as f64;
    let mut mean = vec![0.0; g];
    for row in x.chunks_exact(c) {
        for (m, grp) in mean.iter_mut().zip(row.chunks_exact(cg)) {
            *m += sums(grp, 0.0).0;
        }
    }
    mean.iter_mut().for_each(|m| *m /= n);
    let mut var = vec![0.0; g];
    for row in x.chunks_exact(c) {
        for ((v, grp), &m) in var.iter_mut().zip(row.chunks_exact(cg)).zip(&mean) {
            *v += sums(grp, m).1;
        }
    }
    let rstd = var.iter().map(|v| 1.0 / (v / n + eps).sqrt()).collect();
    (mean, rstd)
}

/// A per-group value repeated for each of the group's `cg` channels.
fn per_channel(per_group: &[f64], cg: usize) -> impl Iterator<Item = f64> + '_ {
    per_group
        .iter()
        .flat_map(move |&v| std::iter::repeat_n(v, cg))
}

/// One sample's forward: `y = x · a + s` per channel, with `a = γ/σ` and `s = β − μ γ/σ`.
fn gn_sample_forward<E: Elem>(x: &[E], gamma: &[E], beta: &[E], g: usize, eps: f64, y: &mut [E]) {
    let c = gamma.len();
    let (mean, rstd) = group_stats(x, c, g, eps);
    let (mut a, mut s) = (Vec::with_capacity(c), Vec::with_capacity(c));
    for (((m, r), gm), bt) in per_channel(&mean, c / g)
        .zip(per_channel(&rstd, c / g))
        .zip(gamma)
        .zip(beta)
    {
        let scale = r * gm.to64();
        a.push(E::from64(scale));
        s.push(E::from64(bt.to64() - m * scale));
    }
    for (row, out) in x.chunks_exact(c).zip(y.chunks_exact_mut(c)) {
        for (((o, &v), &a), &s) in out.iter_mut().zip(row).zip(&a).zip(&s) {
            *o = v * a + s;
        }
    }
}

fn gn_forward<E: Elem>(x: &[E], gamma: &[E], beta: &[E], b: usize, g: usize, eps: f64) -> Vec<E> {
    let mut y = vec![E::default(); x.len()];
    let per = x.len() / b.max(1);
    super::elementwise::for_each_chunk_mut(&mut y, per, |i, ys| {
        gn_sample_forward(&x[i * per..(i + 1) * per], gamma, beta, g, eps, ys)
    });
    y
}

/// One sample's backward: writes `dx` and returns its `[dγ (C) | dβ (C)]` terms.
///
/// With `x̂ = (x − μ)/σ`, `dβ = Σ_t dy`, `dγ = Σ_t dy x̂`, and per group `s1 = Σ γ dβ`,
/// `s2 = Σ γ dγ` over the group's channels: `dx = (γ dy − s1/n − x̂ s2/n)/σ`, computed as
/// `dx = A dy − q x + r` with `A = γ/σ`, `q = s2/(n σ²)`, `r = q μ − s1/(n σ)`.
fn gn_sample_backward<E: Elem>(
    x: &[E],
    gamma: &[E],
    dy: &[E],
    g: usize,
    eps: f64,
    dx: &mut [E],
) -> Vec<f64> {
    let c = gamma.len();
    let cg = c / g;
    let n = (x.len() / c * cg) as f64;
    let (mean, rstd) = group_stats(x, c, g, eps);
    let mean_c: Vec<E> = per_channel(&mean, cg).map(E::from64).collect();
    let rstd_c: Vec<E> = per_channel(&rstd, cg).map(E::from64).collect();
    let (mut dgamma, mut dbeta) = (vec![0.0f64; c], vec![0.0f64; c]);
    for (row, drow) in x.chunks_exact(c).zip(dy.chunks_exact(c)) {
        for ((((dg, db), (&v, &d)), &m), &r) in dgamma
            .iter_mut()
            .zip(dbeta.iter_mut())
            .zip(row.iter().zip(drow))
            .zip(&mean_c)
            .zip(&rstd_c)
        {
            *dg += (d * ((v - m) * r)).to64();
            *db += d.to64();
        }
    }
    let (mut s1, mut s2) = (vec![0.0; g], vec![0.0; g]);
    for (ch, gm) in gamma.iter().enumerate() {
        s1[ch / cg] += gm.to64() * dbeta[ch];
        s2[ch / cg] += gm.to64() * dgamma[ch];
    }
    let (mut a, mut q, mut r) = (
        Vec::with_capacity(c),
        Vec::with_capacity(c),
        Vec::with_capacity(c),
    );
    for (ch, gm) in gamma.iter().enumerate() {
        let k = ch / cg;
        let qk = s2[k] / n * rstd[k] * rstd[k];
        a.push(E::from64(gm.to64() * rstd[k]));
        q.push(E::from64(qk));
        r.push(E::from64(qk * mean[k] - s1[k] / n * rstd[k]));
    }
    for ((row, drow), out) in x
        .chunks_exact(c)
        .zip(dy.chunks_exact(c))
        .zip(dx.chunks_exact_mut(c))
    {
        for (((((o, &v), &d), &a), &q), &r) in
            out.iter_mut().zip(row).zip(drow).zip(&a).zip(&q).zip(&r)
        {
            *o = a * d - q * v + r;
        }
    }
    dgamma.extend(dbeta);
    dgamma
}

/// Returns `[dx (B·T·C) | dγ (C) | dβ (C)]` packed in one buffer.
fn gn_backward<E: Elem>(x: &[E], gamma: &[E], dy: &[E], b: usize, g: usize, eps: f64) -> Vec<E> {
    let c = gamma.len();
    let per = x.len() / b.max(1);
    let mut dx = vec![E::default(); x.len()];
    let terms: Vec<std::sync::Mutex<Vec<f64>>> =
        (0..b).map(|_| std::sync::Mutex::new(Vec::new())).collect();
    super::elementwise::for_each_chunk_mut(&mut dx, per, |i, out| {
        let t = gn_sample_backward(
            &x[i * per..(i + 1) * per],
            gamma,
            &dy[i * per..(i + 1) * per],
            g,
            eps,
            out,
        );
        *terms[i].lock().unwrap_or_else(|p| p.into_inner()) = t;
    });
    // The samples' dγ and dβ terms, summed in sample order (the same on any thread count).
    let mut sum = vec![0.0f64; 2 * c];
    for t in terms {
        let t = t.into_inner().unwrap_or_else(|p| p.into_inner());
        sum.iter_mut().zip(&t).for_each(|(s, v)| *s += v);
    }
    dx.extend(sum.into_iter().map(E::from64));
    dx
}

fn contiguous<'a, E>(v: &'a [E], l: &Layout, op: &str) -> Result<&'a [E]> {
    match l.contiguous_offsets() {
        Some((a, b)) => Ok(&v[a..b]),
        None => candle_core::bail!("{op}: inputs must be contiguous"),
    }
}

/// Fused channels-last GroupNorm on the CPU: args `(x (B,T,C), γ (C), β (C))`.
struct FusedGroupNorm {
    groups: usize,
    eps: f64,
}

/// Its backward: args `(x, γ, dy)` → packed `[dx | dγ | dβ]`.
struct FusedGroupNormBwd {
    groups: usize,
    eps: f64,
}

impl CustomOp3 for FusedGroupNorm {
    fn name(&self) -> &'static str {
        "olx-group-norm"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let b = l1.dims()[0];
        let n = "olx-group-norm";
        let out = match (s1, s2, s3) {
            (CpuStorage::F32(x), CpuStorage::F32(w), CpuStorage::F32(bb)) => {
                CpuStorage::F32(gn_forward(
                    contiguous(x, l1, n)?,
                    contiguous(w, l2, n)?,
                    contiguous(bb, l3, n)?,
                    b,
                    self.groups,
                    self.eps,
                ))
            }
            (CpuStorage::F64(x), CpuStorage::F64(w), CpuStorage::F64(bb)) => {
                CpuStorage::F64(gn_forward(
                    contiguous(x, l1, n)?,
                    contiguous(w, l2, n)?,
                    contiguous(bb, l3, n)?,
                    b,
                    self.groups,
                    self.eps,
                ))
            }
            _ => candle_core::bail!("{n}: f32 or f64 inputs of one dtype expected"),
        };
        Ok((out, l1.shape().clone()))
    }

    fn bwd(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        _beta: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let op = FusedGroupNormBwd {
            groups: self.groups,
            eps: self.eps,
        };
        let packed = x.apply_op3_no_bwd(gamma, &grad.contiguous()?, &op)?;
        let (n, c) = (x.elem_count(), gamma.elem_count());
        let dx = packed.narrow(0, 0, n)?.reshape(x.shape())?;
        let dg = packed.narrow(0, n, c)?;
        let db = packed.narrow(0, n + c, c)?;
        Ok((Some(dx), Some(dg), Some(db)))
    }
}

impl CustomOp3 for FusedGroupNormBwd {
    fn name(&self) -> &'static str {
        "olx-group-norm-bwd"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let b = l1.dims()[0];
        let n = "olx-group-norm-bwd";
        let c = l2.shape().elem_count();
        let out = match (s1, s2, s3) {
            (CpuStorage::F32(x), CpuStorage::F32(w), CpuStorage::F32(d)) => {
                CpuStorage::F32(gn_backward(
                    contiguous(x, l1, n)?,
                    contiguous(w, l2, n)?,
                    contiguous(d, l3, n)?,
                    b,
                    self.groups,
                    self.eps,
                ))
            }
            (CpuStorage::F64(x), CpuStorage::F64(w), CpuStorage::F64(d)) => {
                CpuStorage::F64(gn_backward(
                    contiguous(x, l1, n)?,
                    contiguous(w, l2, n)?,
                    contiguous(d, l3, n)?,
                    b,
                    self.groups,
                    self.eps,
                ))
            }
            _ => candle_core::bail!("{n}: f32 or f64 inputs of one dtype expected"),
        };
        Ok((out, Shape::from(l1.shape().elem_count() + 2 * c)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{check_input_grad, check_var_grads, test_tensor};
    use candle_core::{DType, Device, Var};
    use candle_nn::VarMap;

    #[test]
    fn normalizes_each_group_to_zero_mean_unit_variance() -> Result<()> {
        let map = VarMap::new();
        let gn = GroupNorm::new(
            2,
            4,
            VarBuilder::from_varmap(&map, DType::F64, &Device::Cpu),
        )?;
        let x = test_tensor(&[2, 5, 4], 0.3)?;
        let y: Vec<Vec<Vec<f64>>> = gn.forward(&x)?.to_vec3()?;
        for sample in &y {
            for g in 0..2 {
                let vals: Vec<f64> = sample
                    .iter()
                    .flat_map(|row| row[2 * g..2 * g + 2].to_vec())
                    .collect();
                let mean = vals.iter().sum::<f64>() / vals.len() as f64;
                let var = vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / vals.len() as f64;
                assert!(mean.abs() < 1e-12, "group {g} mean {mean}");
                assert!((var - 1.0).abs() < 1e-3, "group {g} variance {var}");
            }
        }
        Ok(())
    }

    #[test]
    fn nchw_agrees_with_channels_last() -> Result<()> {
        let map = VarMap::new();
        let gn = GroupNorm::new(
            2,
            4,
            VarBuilder::from_varmap(&map, DType::F64, &Device::Cpu),
        )?;
        // (N, C, H, W) with H·W = 6 viewed as (N, T = 6, C).
        let x = test_tensor(&[2, 4, 2, 3], 0.9)?;
        let a = gn.forward_nchw(&x)?;
        let xl = x.reshape((2, 4, 6))?.transpose(1, 2)?.contiguous()?;
        let b = gn.forward(&xl)?.transpose(1, 2)?.reshape((2, 4, 2, 3))?;
        let d = (a - b)?.abs()?.max_all()?.to_scalar::<f64>()?;
        assert!(d < 1e-12, "max diff {d}");
        Ok(())
    }

    #[test]
    fn gradients_match_finite_differences() -> Result<()> {
        let map = VarMap::new();
        let gn = GroupNorm::new(
            2,
            4,
            VarBuilder::from_varmap(&map, DType::F64, &Device::Cpu),
        )?;
        // Non-trivial affine parameters.
        for (name, var) in map.data().lock().unwrap().iter() {
            let phase = if name.contains("weight") { 0.2 } else { 1.1 };
            var.set(&(test_tensor(&[4], phase)? + 1.5)?)?;
        }
        let x = test_tensor(&[2, 3, 4], 0.4)?;
        check_input_grad(|x| gn.forward(x), &x, 1e-6)?;
        check_var_grads(|| gn.forward(&x), &map, 1e-6)?;
        check_input_grad(|x| gn.forward_composed(x), &x, 1e-6)?;
        check_var_grads(|| gn.forward_composed(&x), &map, 1e-6)?;
        let fused = gn.forward(&x)?;
        let composed = gn.forward_composed(&x)?;
        let d = (fused - composed)?.abs()?.max_all()?.to_scalar::<f64>()?;
        assert!(d < 1e-12, "fused vs composed: {d}");
        let img = test_tensor(&[2, 4, 2, 2], 0.6)?;
        check_input_grad(|x| gn.forward_nchw(x), &img, 1e-6)?;
        Ok(())
    }

    #[test]
    fn large_f32_batches_on_the_workers_match_the_composed_f64_layer() -> Result<()> {
        // 9 × 16 × 512 = 73 728 elements: split over candle's workers by sample.
        let (b, t, c) = (9, 16, 512);
        let dev = Device::Cpu;
        let map = VarMap::new();
        let gn64 = GroupNorm::new(8, c, VarBuilder::from_varmap(&map, DType::F64, &dev))?;
        for (name, var) in map.data().lock().unwrap().iter() {
            let phase = if name.contains("weight") { 0.2 } else { 1.1 };
            var.set(&(test_tensor(&[c], phase)? + 1.5)?)?;
        }
        let map32 = VarMap::new();
        let gn32 = GroupNorm::new(8, c, VarBuilder::from_varmap(&map32, DType::F32, &dev))?;
        for (name, var) in map32.data().lock().unwrap().iter() {
            let wide = map.data().lock().unwrap()[name].as_tensor().clone();
            var.set(&wide.to_dtype(DType::F32)?)?;
        }
        let x64 = ((test_tensor(&[b, t, c], 0.4)? * 3.0)? + 0.5)?;
        let w64 = test_tensor(&[b, t, c], 2.3)?;
        let grads =
            |gn: &GroupNorm, x: &Tensor, w: &Tensor, composed: bool| -> Result<Vec<Tensor>> {
                let v = Var::from_tensor(x)?;
                let y = if composed {
                    gn.forward_composed(v.as_tensor())?
                } else {
                    gn.forward(v.as_tensor())?
                };
                let g = (&y * w)?.sum_all()?.backward()?;
                let mut out = vec![
                    y.to_dtype(DType::F64)?,
                    g.get(v.as_tensor()).unwrap().to_dtype(DType::F64)?,
                ];
                for p in [&gn.weight, &gn.bias] {
                    if let Some(gp) = g.get(p) {
                        out.push(gp.to_dtype(DType::F64)?);
                    }
                }
                Ok(out)
            };
        let want = grads(&gn64, &x64, &w64, true)?;
        let f64_fused = grads(&gn64, &x64, &w64, false)?;
        let f32_fused = grads(
            &gn32,
            &x64.to_dtype(DType::F32)?,
            &w64.to_dtype(DType::F32)?,
            false,
        )?;
        assert_eq!(want.len(), 4, "the composed layer's parameter gradients");
        for (what, tol, got) in [("f64", 1e-10, &f64_fused), ("f32", 2e-4, &f32_fused)] {
            assert_eq!(got.len(), 4, "{what}: y, dx, dγ, dβ");
            for (i, (a, b)) in got.iter().zip(&want).enumerate() {
                let scale = b.abs()?.max_all()?.to_scalar::<f64>()?.max(1.0);
                let d = (a - b)?.abs()?.max_all()?.to_scalar::<f64>()?;
                assert!(
                    d < tol * scale,
                    "{what} output {i}: off by {d} (scale {scale})"
                );
            }
        }
        Ok(())
    }

    #[test]
    fn rejects_groups_that_do_not_divide_channels() {
        let map = VarMap::new();
        let err = GroupNorm::new(
            3,
            8,
            VarBuilder::from_varmap(&map, DType::F64, &Device::Cpu),
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("8 channels") && err.contains("3 groups"),
            "{err}"
        );
    }
}
