//! What the trainer consumes: raw training windows ([`Batch`]) from a [`BatchSource`], and the
//! min–max [`Normalization`] that is fitted on the dataset and saved in checkpoints.
//!
//! [`InMemoryEpisodes`] is a small in-memory source with diffusion_policy's window and padding
//! rules (pad with the first frame before an episode, the last frame after it), used by the toy
//! tasks and tests; the Zarr-backed `olx_core::dataset` sampler can implement [`BatchSource`] too.

use candle_core::{Device, Tensor};
use serde::{Deserialize, Serialize};

use crate::error::{PolicyError, Result};

/// Per-dimension affine min–max normalization to `[−1, 1]` (diffusion_policy "limits" mode):
/// `x_n = x·scale + offset`. Dimensions whose range is below `1e-4` map to 0 (`scale = 1`,
/// `offset = −min`) and are recorded in [`MinMax::constant`], so that a policy can output
/// their value instead of unnormalizing its network's output there
/// ([`MinMax::unnormalize_actions`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MinMax {
    /// Per-dimension scale.
    pub scale: Vec<f32>,
    /// Per-dimension offset.
    pub offset: Vec<f32>,
    /// Per dimension, the value of a dimension that never varied in the fitted data (`None`
    /// for the others); empty when unknown (normalizers saved before it was recorded).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub constant: Vec<Option<f32>>,
}

/// Ranges below this count as constant dimensions (diffusion_policy's `range_eps`).
const CONSTANT_RANGE: f32 = 1e-4;

impl MinMax {
    /// Fits on rows of `dim` values (`data.len()` a multiple of `dim`). Errors on empty data,
    /// a ragged length or non-finite values.
    pub fn fit(data: &[f32], dim: usize) -> Result<Self> {
        if dim == 0 || data.is_empty() || data.len() % dim != 0 {
            return Err(PolicyError::ShapeMismatch {
                what: "normalizer fit data".into(),
                expected: format!("a non-empty multiple of {dim} values"),
                found: format!("{} values", data.len()),
            });
        }
        let mut lo = vec![f32::INFINITY; dim];
        let mut hi = vec![f32::NEG_INFINITY; dim];
        for row in data.chunks(dim) {
            for (j, &x) in row.iter().enumerate() {
                if !x.is_finite() {
                    return Err(PolicyError::NonFinite {
                        what: format!("normalizer fit data, dimension {j}"),
                    });
                }
                lo[j] = lo[j].min(x);
                hi[j] = hi[j].max(x);
            }
        }
        let (mut scale, mut offset) = (vec![0.0; dim], vec![0.0; dim]);
        let mut constant = vec![None; dim];
        for j in 0..dim {
            let range = hi[j] - lo[j];
            if range < CONSTANT_RANGE {
                scale[j] = 1.0;
                offset[j] = -lo[j];
                constant[j] = Some(lo[j]);
            } else {
                scale[j] = 2.0 / range;
                offset[j] = -1.0 - scale[j] * lo[j];
            }
        }
        Ok(Self {
            scale,
            offset,
            constant,
        })
    }

    /// The constants of the dimensions whose fitted bounds `min`, `max` are less than `1e-4`
    /// apart ([`MinMax::constant`]).
    pub fn with_constants(mut self, min: &[f32], max: &[f32]) -> Self {
        self.constant = min
            .iter()
            .zip(max)
            .map(|(lo, hi)| (hi - lo < CONSTANT_RANGE).then_some(*lo))
            .collect();
        self
    }

    /// The `(scale, offset)` that unnormalizes actions: [`MinMax::scale`] and
    /// [`MinMax::offset`], except that a constant dimension gets `(2·10⁴, −2·10⁴·c)`, so its
    /// action is its constant `c` (within 5·10⁻⁵ for a network output in `[−1, 1]`). With
    /// diffusion_policy's unit scale a network's error there would come out in raw units: a
    /// scripted expert that never moves an arm gives policies that move it by centimetres.
    pub fn unnormalize_actions(&self) -> (Vec<f32>, Vec<f32>) {
        let held = 2.0 / CONSTANT_RANGE;
        let mut scale = self.scale.clone();
        let mut offset = self.offset.clone();
        for (j, c) in self.constant.iter().enumerate().take(scale.len()) {
            if let Some(c) = c {
                scale[j] = held;
                offset[j] = -held * c;
            }
        }
        (scale, offset)
    }

    /// The identity map for `dim` dimensions.
    pub fn identity(dim: usize) -> Self {
        Self {
            scale: vec![1.0; dim],
            offset: vec![0.0; dim],
            constant: Vec::new(),
        }
    }

    /// Number of dimensions.
    pub fn dim(&self) -> usize {
        self.scale.len()
    }

    /// Per-dimension scale `s` of `normalized = x·s + o` (`dim` values).
    pub fn scale(&self) -> &[f32] {
        &self.scale
    }

    /// Per-dimension offset `o` of `normalized = x·s + o` (`dim` values).
    pub fn offset(&self) -> &[f32] {
        &self.offset
    }

    fn params(&self, x: &Tensor) -> Result<(Tensor, Tensor)> {
        let d = self.dim();
        if x.dims().last() != Some(&d) {
            return Err(PolicyError::ShapeMismatch {
                what: "normalizer input".into(),
                expected: format!("last dimension {d}"),
                found: format!("{:?}", x.dims()),
            });
        }
        let s = Tensor::from_slice(&self.scale, d, x.device())?;
        let o = Tensor::from_slice(&self.offset, d, x.device())?;
        Ok((s, o))
    }

    /// Normalizes a `(..., dim)` tensor.
    pub fn normalize(&self, x: &Tensor) -> Result<Tensor> {
        let (s, o) = self.params(x)?;
        Ok(x.broadcast_mul(&s)?.broadcast_add(&o)?)
    }

    /// Inverts [`MinMax::normalize`] on a `(..., dim)` tensor.
    pub fn unnormalize(&self, x: &Tensor) -> Result<Tensor> {
        let (s, o) = self.params(x)?;
        Ok(x.broadcast_sub(&o)?.broadcast_div(&s)?)
    }
}

/// The normalizers a policy needs: actions, and the low-dimensional observations if any.
/// Images are passed through (the encoders scale them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normalization {
    /// Action normalizer, `D_a` dimensions.
    pub action: MinMax,
    /// Low-dim observation normalizer, `D_o` dimensions.
    pub low_dim: Option<MinMax>,
}

/// One batch of raw (unnormalized) training windows.
#[derive(Debug, Clone)]
pub struct Batch {
    /// Low-dim observations `(B, T_o, D_o)` f32, raw units.
    pub low_dim: Option<Tensor>,
    /// Images per camera, `(B, T_o, 3, H, W)` f32 in `[0, 1]`.
    pub images: Vec<Tensor>,
    /// Per-sample conditioning `(B, D_c)` (e.g. a subtask one-hot), passed through unnormalized.
    pub extra: Option<Tensor>,
    /// Actions `(B, T, D_a)` f32, raw units (index `T_o − 1` aligned with the newest observation).
    pub action: Tensor,
}

/// A set of training windows that can be batched by index.
pub trait BatchSource {
    /// Number of windows.
    fn len(&self) -> usize;
    /// True if there are no windows.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The windows at `indices` (each `< len()`), as tensors on `device`.
    fn batch(&self, indices: &[usize], device: &Device) -> Result<Batch>;
    /// Normalizers fitted on the whole dataset.
    fn normalization(&self) -> Result<Normalization>;
    /// A hash identifying the dataset (stored in checkpoints, checked on resume).
    fn dataset_hash(&self) -> Option<String>;
    /// The dataset keys the batches are built from, when the source reads named keys
    /// (stored in checkpoints, so that evaluation feeds the policy the same observations;
    /// default `None`).
    fn source_keys(&self) -> Option<super::SourceKeys> {
        None
    }
}

/// One episode held in memory: per-frame low-dim observations and actions.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    /// `(n, D_o)` row-major observations.
    pub obs: Vec<f32>,
    /// `(n, D_a)` row-major actions.
    pub action: Vec<f32>,
    /// Optional per-episode conditioning vector (`D_c`).
    pub extra: Option<Vec<f32>>,
}

/// In-memory low-dim episodes sampled as windows of `horizon` frames with diffusion_policy's
/// padding (`pad_before = T_o − 1` repeats the first frame, `pad_after` repeats the last).
#[derive(Debug, Clone)]
pub struct InMemoryEpisodes {
    episodes: Vec<Episode>,
    obs_dim: usize,
    action_dim: usize,
    n_obs_steps: usize,
    horizon: usize,
    /// (episode, window start relative to the episode, may be negative)
    windows: Vec<(usize, isize)>,
}

impl InMemoryEpisodes {
    /// Builds the window index. Errors if an episode's arrays do not match the dimensions, an
    /// episode is empty, `n_obs_steps` is 0 or exceeds `horizon`, or the extras are ragged.
    pub fn new(
        episodes: Vec<Episode>,
        obs_dim: usize,
        action_dim: usize,
        n_obs_steps: usize,
        horizon: usize,
        pad_after: usize,
    ) -> Result<Self> {
        if n_obs_steps == 0 || n_obs_steps > horizon {
            return Err(PolicyError::config(
                "n_obs_steps",
                n_obs_steps,
                format!("must be in 1..={horizon} (the horizon)"),
            ));
        }
        let extra_dim = episodes
            .first()
            .and_then(|e| e.extra.as_ref().map(|x| x.len()));
        let pad_before = (n_obs_steps - 1) as isize;
        let pad_after = pad_after.min(horizon - 1) as isize;
        let mut windows = Vec::new();
        for (i, e) in episodes.iter().enumerate() {
            let n = e.action.len() / action_dim.max(1);
            if n == 0 || e.action.len() != n * action_dim || e.obs.len() != n * obs_dim {
                return Err(PolicyError::ShapeMismatch {
                    what: format!("episode {i}"),
                    expected: format!("n·{obs_dim} obs and n·{action_dim} action values, n ≥ 1"),
                    found: format!("{} obs, {} action values", e.obs.len(), e.action.len()),
                });
            }
            if e.extra.as_ref().map(|x| x.len()) != extra_dim {
                return Err(PolicyError::ShapeMismatch {
                    what: format!("extra conditioning of episode {i}"),
                    expected: format!("{extra_dim:?}"),
                    found: format!("{:?}", e.extra.as_ref().map(|x| x.len())),
                });
            }
            let last = n as isize - horizon as isize + pad_after;
            for s in -pad_before..=last {
                windows.push((i, s));
            }
        }
        Ok(Self {
            episodes,
            obs_dim,
            action_dim,
            n_obs_steps,
            horizon,
            windows,
        })
    }

    /// The episodes.
    pub fn episodes(&self) -> &[Episode] {
        &self.episodes
    }

    /// Window `w` as (obs `T_o·D_o`, action `T·D_a`) raw values.
    pub fn window(&self, w: usize) -> Option<(Vec<f32>, Vec<f32>)> {
        let &(e, s) = self.windows.get(w)?;
        let ep = &self.episodes[e];
        let n = (ep.action.len() / self.action_dim) as isize;
        let frame = |k: usize| (s + k as isize).clamp(0, n - 1) as usize;
        let mut obs = Vec::with_capacity(self.n_obs_steps * self.obs_dim);
        for k in 0..self.n_obs_steps {
            let f = frame(k);
            obs.extend_from_slice(&ep.obs[f * self.obs_dim..(f + 1) * self.obs_dim]);
        }
        let mut act = Vec::with_capacity(self.horizon * self.action_dim);
        for k in 0..self.horizon {
            let f = frame(k);
            act.extend_from_slice(&ep.action[f * self.action_dim..(f + 1) * self.action_dim]);
        }
        Some((obs, act))
    }
}

impl BatchSource for InMemoryEpisodes {
    fn len(&self) -> usize {
        self.windows.len()
    }

    fn batch(&self, indices: &[usize], device: &Device) -> Result<Batch> {
        let b = indices.len();
        let mut obs = Vec::with_capacity(b * self.n_obs_steps * self.obs_dim);
        let mut act = Vec::with_capacity(b * self.horizon * self.action_dim);
        let mut extra = Vec::new();
        for &w in indices {
            let (o, a) = self.window(w).ok_or_else(|| PolicyError::ShapeMismatch {
                what: "window index".into(),
                expected: format!("< {}", self.windows.len()),
                found: w.to_string(),
            })?;
            obs.extend(o);
            act.extend(a);
            if let Some(x) = &self.episodes[self.windows[w].0].extra {
                extra.extend_from_slice(x);
            }
        }
        let extra = if extra.is_empty() {
            None
        } else {
            let d = extra.len() / b;
            Some(Tensor::from_vec(extra, (b, d), device)?)
        };
        Ok(Batch {
            low_dim: Some(Tensor::from_vec(
                obs,
                (b, self.n_obs_steps, self.obs_dim),
                device,
            )?),
            images: Vec::new(),
            extra,
            action: Tensor::from_vec(act, (b, self.horizon, self.action_dim), device)?,
        })
    }

    fn normalization(&self) -> Result<Normalization> {
        let obs: Vec<f32> = self
            .episodes
            .iter()
            .flat_map(|e| e.obs.iter().copied())
            .collect();
        let act: Vec<f32> = self
            .episodes
            .iter()
            .flat_map(|e| e.action.iter().copied())
            .collect();
        Ok(Normalization {
            action: MinMax::fit(&act, self.action_dim)?,
            low_dim: Some(MinMax::fit(&obs, self.obs_dim)?),
        })
    }

    fn dataset_hash(&self) -> Option<String> {
        // FNV-1a over the raw bits of every value and the episode boundaries.
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let mut eat = |x: u32| {
            for b in x.to_le_bytes() {
                h ^= b as u64;
                h = h.wrapping_mul(0x0100_0000_01b3);
            }
        };
        for e in &self.episodes {
            eat(e.action.len() as u32);
            e.obs.iter().chain(&e.action).for_each(|v| eat(v.to_bits()));
            e.extra.iter().flatten().for_each(|v| eat(v.to_bits()));
        }
        Some(format!("fnv1a64:{h:016x}"))
    }
}
