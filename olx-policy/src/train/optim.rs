//! AdamW (PyTorch semantics), global-norm gradient clipping, diffusers' cosine-with-warmup LR
//! schedule and the EMA of weights used by diffusion_policy.
//!
//! The optimizer keeps its moments as named tensors so that a checkpoint can store them and
//! training can resume bit-exactly.

use std::collections::BTreeMap;

use candle_core::{backprop::GradStore, CpuStorage, Storage, StorageRef, Tensor, Var};
use serde::{Deserialize, Serialize};

use crate::error::{PolicyError, Result};

/// AdamW hyper-parameters (defaults: Diffusion Policy's lr 1e-4, β (0.95, 0.999), eps 1e-8,
/// weight decay 1e-6).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AdamWConfig {
    /// Base learning rate (scaled by the LR schedule).
    pub lr: f64,
    /// `β_1`.
    pub beta1: f64,
    /// `β_2`.
    pub beta2: f64,
    /// `ε` added to the denominator.
    pub eps: f64,
    /// Decoupled weight decay (applied as `θ ← θ·(1 − lr·wd)`).
    pub weight_decay: f64,
}

impl Default for AdamWConfig {
    fn default() -> Self {
        Self {
            lr: 1e-4,
            beta1: 0.95,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 1e-6,
        }
    }
}

/// AdamW over a fixed, named parameter set.
///
/// Per step `k` (1-based) with learning rate `lr`: `θ ← θ(1 − lr·wd)`, `m ← β1 m + (1−β1) g`,
/// `v ← β2 v + (1−β2) g²`, `θ ← θ − lr/(1−β1^k) · m / (sqrt(v)/sqrt(1−β2^k) + ε)` — the order
/// of `torch.optim.AdamW`.
pub struct AdamW {
    config: AdamWConfig,
    params: Vec<(String, Var)>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    step: u64,
}

impl AdamW {
    /// An optimizer over `params` (sorted by name for a stable order), moments at zero.
    pub fn new(params: BTreeMap<String, Var>, config: AdamWConfig) -> Result<Self> {
        let params: Vec<(String, Var)> = params.into_iter().collect();
        let m = params
            .iter()
            .map(|(_, p)| p.as_tensor().zeros_like())
            .collect::<candle_core::Result<Vec<_>>>()?;
        let v = m.clone();
        Ok(Self {
            config,
            params,
            m,
            v,
            step: 0,
        })
    }

    /// Number of optimizer steps taken.
    pub fn step_count(&self) -> u64 {
        self.step
    }

    /// The parameters, sorted by name.
    pub fn params(&self) -> &[(String, Var)] {
        &self.params
    }

    /// Applies one AdamW step with learning rate `lr`. Parameters without a gradient are left
    /// unchanged (their moments too).
    pub fn step(&mut self, grads: &GradStore, lr: f64) -> Result<()> {
        self.step += 1;
        let c = &self.config;
        let k = self.step as i32;
        let bc1 = 1.0 - c.beta1.powi(k);
        let bc2_sqrt = (1.0 - c.beta2.powi(k)).sqrt();
        let coeffs = AdamWCoeffs {
            beta1: c.beta1 as f32,
            one_minus_beta1: (1.0 - c.beta1) as f32,
            beta2: c.beta2 as f32,
            one_minus_beta2: (1.0 - c.beta2) as f32,
            decay: (1.0 - lr * c.weight_decay) as f32,
            inv_bc2_sqrt: (1.0 / bc2_sqrt) as f32,
            eps: c.eps as f32,
            step_size: (lr / bc1) as f32,
        };
        for (i, (_, p)) in self.params.iter().enumerate() {
            let Some(g) = grads.get(p.as_tensor()) else {
                continue;
            };
            // (Side by side over the parameters with rayon was no faster: the pass is bound by
            // memory, not arithmetic.)
            if let Some((theta, m, v)) =
                fused_adamw_cpu(p.as_tensor(), g, &self.m[i], &self.v[i], &coeffs)?
            {
                p.set(&theta)?;
                self.m[i] = m;
                self.v[i] = v;
                continue;
            }
            let m = self.m[i]
                .affine(c.beta1, 0.0)?
                .add(&g.affine(1.0 - c.beta1, 0.0)?)?;
            let v = self.v[i]
                .affine(c.beta2, 0.0)?
                .add(&g.sqr()?.affine(1.0 - c.beta2, 0.0)?)?;
            let theta = p.as_tensor().affine(1.0 - lr * c.weight_decay, 0.0)?;
            let denom = v.sqrt()?.affine(1.0 / bc2_sqrt, c.eps)?;
            let upd = m.div(&denom)?.affine(lr / bc1, 0.0)?;
            p.set(&theta.sub(&upd)?)?;
            // Detached: otherwise each moment would keep the previous one (and the gradient's
            // graph) alive, and memory would grow with every step.
            self.m[i] = m.detach();
            self.v[i] = v.detach();
        }
        Ok(())
    }

    /// The moments as named tensors (`m.<name>`, `v.<name>`), for a checkpoint.
    pub fn state_tensors(&self) -> Vec<(String, Tensor)> {
        let mut out = Vec::with_capacity(2 * self.params.len());
        for (i, (n, _)) in self.params.iter().enumerate() {
            out.push((format!("m.{n}"), self.m[i].clone()));
            out.push((format!("v.{n}"), self.v[i].clone()));
        }
        out
    }

    /// Restores the moments and the step count. `get(name)` returns the saved tensor of
    /// `m.<param>` / `v.<param>` or an error naming what is missing.
    pub fn load_state<F>(&mut self, step: u64, mut get: F) -> Result<()>
    where
        F: FnMut(&str, &[usize]) -> Result<Tensor>,
    {
        for (i, (n, p)) in self.params.iter().enumerate() {
            let dims = p.as_tensor().dims().to_vec();
            self.m[i] = get(&format!("m.{n}"), &dims)?;
            self.v[i] = get(&format!("v.{n}"), &dims)?;
        }
        self.step = step;
        Ok(())
    }
}

/// One AdamW step's scalars, in f32 as candle's `affine` applies them.
struct AdamWCoeffs {
    beta1: f32,
    one_minus_beta1: f32,
    beta2: f32,
    one_minus_beta2: f32,
    decay: f32,
    inv_bc2_sqrt: f32,
    eps: f32,
    step_size: f32,
}

/// The contiguous `f32` values of a CPU tensor, held under its storage's read lock.
struct CpuF32<'a> {
    storage: StorageRef<'a>,
    range: std::ops::Range<usize>,
}

impl CpuF32<'_> {
    /// A view of `t`'s values, or `None` for any tensor but a contiguous `f32` CPU one.
    fn of(t: &Tensor) -> Option<CpuF32<'_>> {
        let (storage, layout) = t.storage_and_layout();
        let (a, b) = layout.contiguous_offsets()?;
        matches!(&*storage, Storage::Cpu(CpuStorage::F32(_))).then_some(CpuF32 {
            storage,
            range: a..b,
        })
    }

    fn values(&self) -> &[f32] {
        match &*self.storage {
            Storage::Cpu(CpuStorage::F32(v)) => &v[self.range.clone()],
            _ => unreachable!("CpuF32::of admits only f32 CPU storage"),
        }
    }
}

/// The AdamW update of one parameter in one pass over its values, when the parameter, its
/// gradient and its moments are contiguous `f32` CPU tensors (else `None`): the same f32
/// operations, in the same order, as the composed tensor ops of [`AdamW::step`] (so the
/// result is bit for bit theirs), without their ten intermediate tensors.
fn fused_adamw_cpu(
    theta: &Tensor,
    g: &Tensor,
    m: &Tensor,
    v: &Tensor,
    k: &AdamWCoeffs,
) -> Result<Option<(Tensor, Tensor, Tensor)>> {
    let shape = theta.shape();
    if g.shape() != shape || m.shape() != shape || v.shape() != shape {
        return Ok(None);
    }
    let (Some(th), Some(g), Some(m), Some(v)) = (
        CpuF32::of(theta),
        CpuF32::of(g),
        CpuF32::of(m),
        CpuF32::of(v),
    ) else {
        return Ok(None);
    };
    let (th, g, m, v) = (th.values(), g.values(), m.values(), v.values());
    // Three zipped loops rather than one: each vectorizes.
    let m2: Vec<f32> = m
        .iter()
        .zip(g)
        .map(|(&m, &g)| m * k.beta1 + g * k.one_minus_beta1)
        .collect();
    let v2: Vec<f32> = v
        .iter()
        .zip(g)
        .map(|(&v, &g)| v * k.beta2 + (g * g) * k.one_minus_beta2)
        .collect();
    let th2: Vec<f32> = th
        .iter()
        .zip(&m2)
        .zip(&v2)
        .map(|((&th, &m), &v)| {
            let denom = v.sqrt() * k.inv_bc2_sqrt + k.eps;
            th * k.decay - (m / denom) * k.step_size
        })
        .collect();
    let dev = theta.device();
    Ok(Some((
        Tensor::from_vec(th2, shape, dev)?,
        Tensor::from_vec(m2, shape, dev)?,
        Tensor::from_vec(v2, shape, dev)?,
    )))
}

/// `w·d + p·(1 − d)` in one pass when both are contiguous `f32` CPU tensors of one shape
/// (else `None`): bit for bit the composed `affine`s and `add` of [`Ema::update`].
fn fused_ema_cpu(w: &Tensor, p: &Tensor, d: f64) -> Result<Option<Tensor>> {
    if w.shape() != p.shape() {
        return Ok(None);
    }
    let (Some(wv), Some(pv)) = (CpuF32::of(w), CpuF32::of(p)) else {
        return Ok(None);
    };
    let (d, e) = (d as f32, (1.0 - d) as f32);
    let values: Vec<f32> = wv
        .values()
        .iter()
        .zip(pv.values())
        .map(|(&w, &p)| w * d + p * e)
        .collect();
    Ok(Some(Tensor::from_vec(values, w.shape(), w.device())?))
}

/// Scales all gradients of `params` so their global L2 norm is at most `max_norm`
/// (`torch.nn.utils.clip_grad_norm_`: factor `min(1, max_norm/(norm + 1e-6))`). Returns the norm
/// before clipping. Errors on a non-finite norm.
pub fn clip_grad_norm(
    grads: &mut GradStore,
    params: &[(String, Var)],
    max_norm: f64,
) -> Result<f64> {
    let mut total = 0f64;
    for (_, p) in params {
        if let Some(g) = grads.get(p.as_tensor()) {
            total += g
                .sqr()?
                .sum_all()?
                .to_dtype(candle_core::DType::F64)?
                .to_scalar::<f64>()?;
        }
    }
    let norm = total.sqrt();
    if !norm.is_finite() {
        return Err(PolicyError::NonFinite {
            what: "gradient norm".into(),
        });
    }
    let coef = max_norm / (norm + 1e-6);
    if coef < 1.0 {
        for (_, p) in params {
            if let Some(g) = grads.get(p.as_tensor()) {
                let scaled = g.affine(coef, 0.0)?;
                grads.insert(p.as_tensor(), scaled);
            }
        }
    }
    Ok(norm)
}

/// diffusers' `get_cosine_schedule_with_warmup` multiplier at optimizer step `step` (0-based):
/// `step/warmup` during warmup, then `max(0, ½(1 + cos(π·p)))` with
/// `p = (step − warmup)/(total − warmup)`.
pub fn cosine_with_warmup(step: u64, warmup: u64, total: u64) -> f64 {
    if step < warmup {
        return step as f64 / warmup.max(1) as f64;
    }
    let p = (step - warmup) as f64 / (total.saturating_sub(warmup)).max(1) as f64;
    (0.5 * (1.0 + (std::f64::consts::PI * p).cos())).max(0.0)
}

/// EMA settings of diffusion_policy's `EMAModel` (inv_gamma 1, power 0.75, min 0, max 0.9999,
/// update_after_step 0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct EmaConfig {
    /// Keep an EMA copy at all (otherwise inference uses the raw weights).
    pub enabled: bool,
    /// `inv_gamma`.
    pub inv_gamma: f64,
    /// `power`.
    pub power: f64,
    /// Lower clamp of the decay.
    pub min_value: f64,
    /// Upper clamp of the decay.
    pub max_value: f64,
    /// Steps before the decay becomes non-zero.
    pub update_after_step: u64,
}

impl Default for EmaConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            inv_gamma: 1.0,
            power: 0.75,
            min_value: 0.0,
            max_value: 0.9999,
            update_after_step: 0,
        }
    }
}

impl EmaConfig {
    /// The decay at EMA update number `n` (0-based): `k = max(0, n − update_after_step − 1)`,
    /// 0 if `k = 0`, else `clamp(1 − (1 + k/inv_gamma)^(−power), min, max)`.
    pub fn decay(&self, n: u64) -> f64 {
        let k = n.saturating_sub(self.update_after_step + 1);
        if k == 0 {
            return 0.0;
        }
        let d = 1.0 - (1.0 + k as f64 / self.inv_gamma).powf(-self.power);
        d.clamp(self.min_value, self.max_value)
    }
}

/// Exponential moving average of a named parameter set.
pub struct Ema {
    config: EmaConfig,
    weights: Vec<(String, Tensor)>,
    updates: u64,
}

impl Ema {
    /// Starts the EMA at the current values of `params`.
    pub fn new(params: &[(String, Var)], config: EmaConfig) -> Result<Self> {
        let weights = params
            .iter()
            .map(|(n, p)| Ok((n.clone(), p.as_tensor().copy()?)))
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            config,
            weights,
            updates: 0,
        })
    }

    /// Number of updates so far.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// `θ_ema ← d·θ_ema + (1 − d)·θ` with `d = config.decay(updates)`; `params` must be the same
    /// list (same order) as at construction.
    pub fn update(&mut self, params: &[(String, Var)]) -> Result<()> {
        let d = self.config.decay(self.updates);
        for ((_, w), (_, p)) in self.weights.iter_mut().zip(params) {
            // Detached, so the average does not hold the chain of all earlier averages.
            *w = if d == 0.0 {
                p.as_tensor().copy()?.detach()
            } else if let Some(avg) = fused_ema_cpu(w, p.as_tensor(), d)? {
                avg
            } else {
                w.affine(d, 0.0)?
                    .add(&p.as_tensor().affine(1.0 - d, 0.0)?)?
                    .detach()
            };
        }
        self.updates += 1;
        Ok(())
    }

    /// The averaged weights by name.
    pub fn weights(&self) -> &[(String, Tensor)] {
        &self.weights
    }

    /// Replaces the averaged weights and the update count (resume).
    pub fn restore(&mut self, weights: Vec<(String, Tensor)>, updates: u64) {
        self.weights = weights;
        self.updates = updates;
    }
}
