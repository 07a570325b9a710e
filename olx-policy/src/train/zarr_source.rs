//! A [`BatchSource`] over the Zarr datasets of `olx_core::dataset`: windows come from a
//! [`SequenceSampler`] (optionally restricted to the train or validation episodes of a
//! [`split_episodes`] split) and are mapped onto the trainer's [`Batch`]:
//!
//! - low-dim keys (in the configured order) are concatenated per frame into
//!   `low_dim (B, T_o, D_o)`, `D_o = Σ step_len(key)`;
//! - image keys become `images[i] (B, T_o, 3, H, W)` in `[0, 1]`, one per camera, in order;
//! - conditioning keys are concatenated from the **newest** observation frame (`T_o − 1`) into
//!   `extra (B, D_c)` (per-episode labels such as Kitchen's one-hot are constant in time);
//! - the schema's action key becomes `action (B, T, D_a)`.
//!
//! Normalization reuses `olx_core`'s fit ([`Normalizer::fit_keys`] on the whole buffer, train
//! and validation episodes alike, as diffusion_policy does) and converts its per-key min–max
//! parameters into the trainer's [`Normalization`] by concatenating them in key order, so the
//! fitting rule (constant dimensions map to 0) lives in one place. The dataset hash the
//! checkpoint records is the buffer's [`DatasetHash`](olx_core::dataset::DatasetHash) (equal to
//! the store's [`EpisodeStore::content_hash`]).

use std::path::Path;
use std::sync::Arc;

use candle_core::{Device, Tensor};
use olx_core::dataset::{
    split_episodes, DatasetError, EpisodeStore, FieldNormalizer, KeyKind, Normalizer, ReplayBuffer,
    SamplerConfig, SequenceSampler, SplitConfig,
};
use serde::{Deserialize, Serialize};

use super::data::{Batch, BatchSource, MinMax, Normalization};
use crate::error::{PolicyError, Result};

/// Which dataset keys feed which input of the policy.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct SourceKeys {
    /// Low-dim observation keys (kind `LowDim`), concatenated per frame in this order.
    pub low_dim: Vec<String>,
    /// Image keys (kind `Image`), one camera each, in this order.
    pub images: Vec<String>,
    /// Conditioning keys (kind `Condition`), concatenated into the per-sample `extra` vector.
    pub extra: Vec<String>,
    /// The action key; must be the schema's action key (empty: take the schema's).
    pub action: String,
}

impl SourceKeys {
    /// Keys for a state-only dataset: `low_dim` observation keys and the schema's action key.
    pub fn low_dim(keys: &[&str]) -> Self {
        Self {
            low_dim: keys.iter().map(|k| k.to_string()).collect(),
            ..Self::default()
        }
    }
}

/// Why a [`SequenceSource`] could not be built.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// A configured key is not in the dataset's schema.
    #[error("{role} key `{key}` is not in the dataset (keys: {available:?})")]
    MissingKey {
        /// The key asked for.
        key: String,
        /// Its role: `"low-dim"`, `"image"`, `"extra"` or `"action"`.
        role: &'static str,
        /// The keys the dataset has.
        available: Vec<String>,
    },
    /// A configured key exists but has another kind than its role needs.
    #[error("{role} key `{key}` has kind {found:?}, expected {expected:?}")]
    WrongKind {
        /// The key.
        key: String,
        /// Its role.
        role: &'static str,
        /// The kind the role needs.
        expected: KeyKind,
        /// The kind in the schema.
        found: KeyKind,
    },
    /// Neither low-dim nor image keys were configured.
    #[error("no observation keys configured (low-dim and image lists are both empty)")]
    NoObservation,
    /// The store, sampler, split or normalizer failed.
    #[error("dataset error: {0}")]
    Dataset(#[from] DatasetError),
    /// A low-dim or action normalizer could not be converted (unexpected dimension).
    #[error(
        "normalizer of `{key}` has {found} dimensions, the key has {step_len} values per step"
    )]
    NormalizerShape {
        /// The key.
        key: String,
        /// The normalizer's dimension count.
        found: usize,
        /// Values per step of the key.
        step_len: usize,
    },
}

/// Training windows of a Zarr dataset as a [`BatchSource`] (see the module doc).
#[derive(Debug, Clone)]
pub struct SequenceSource {
    sampler: SequenceSampler,
    keys: SourceKeys,
    low_dim_dim: usize,
    norm: Normalization,
    hash: String,
}

fn check_key(
    buffer: &ReplayBuffer,
    key: &str,
    role: &'static str,
    expected: KeyKind,
) -> std::result::Result<usize, SourceError> {
    let schema = buffer.schema();
    let spec = schema.get(key).ok_or_else(|| SourceError::MissingKey {
        key: key.to_string(),
        role,
        available: schema.names(),
    })?;
    if spec.kind != expected {
        return Err(SourceError::WrongKind {
            key: key.to_string(),
            role,
            expected,
            found: spec.kind,
        });
    }
    Ok(spec.step_len())
}

/// The trainer's min–max parameters for `key`, tiled to its `step_len` values per step (the
/// core normalizer fits per last axis).
fn key_min_max(
    norm: &Normalizer,
    key: &str,
    step_len: usize,
) -> std::result::Result<MinMax, SourceError> {
    let shape_err = |found| SourceError::NormalizerShape {
        key: key.to_string(),
        found,
        step_len,
    };
    match norm.get(key) {
        Some(FieldNormalizer::MinMax {
            scale,
            offset,
            min,
            max,
        }) if !scale.is_empty() && step_len % scale.len() == 0 => {
            let reps = step_len / scale.len();
            Ok(MinMax {
                scale: scale.repeat(reps),
                offset: offset.repeat(reps),
                constant: Vec::new(),
            }
            .with_constants(&min.repeat(reps), &max.repeat(reps)))
        }
        Some(FieldNormalizer::MinMax { scale, .. }) => Err(shape_err(scale.len())),
        _ => Err(shape_err(0)),
    }
}

fn concat(parts: Vec<MinMax>) -> MinMax {
    let mut out = MinMax {
        scale: Vec::new(),
        offset: Vec::new(),
        constant: Vec::new(),
    };
    for p in parts {
        let n = p.scale.len();
        out.scale.extend(p.scale);
        out.offset.extend(p.offset);
        out.constant.extend(
            p.constant
                .into_iter()
                .chain(std::iter::repeat(None))
                .take(n),
        );
    }
    out
}

impl SequenceSource {
    /// Windows of `sampler` over the episodes of `buffer` where `episode_mask` is true (all if
    /// `None`). Normalizers are fitted on the whole buffer and the hash is the whole buffer's,
    /// so a train and a validation source of one buffer agree on both.
    ///
    /// # Errors
    /// [`SourceError::MissingKey`] / [`SourceError::WrongKind`] for a configured key that is
    /// absent or of the wrong kind (also when `keys.action` is not the schema's action key),
    /// [`SourceError::NoObservation`], [`SourceError::Dataset`] for a bad sampler config, mask
    /// length or an empty buffer.
    pub fn new(
        buffer: Arc<ReplayBuffer>,
        sampler: SamplerConfig,
        keys: SourceKeys,
        episode_mask: Option<&[bool]>,
    ) -> std::result::Result<Self, SourceError> {
        let mut keys = keys;
        let action_name = buffer.schema().action().name.clone();
        if keys.action.is_empty() {
            keys.action = action_name.clone();
        }
        let action_len = check_key(&buffer, &keys.action, "action", KeyKind::Action)?;
        if keys.low_dim.is_empty() && keys.images.is_empty() {
            return Err(SourceError::NoObservation);
        }
        let mut low_lens = Vec::with_capacity(keys.low_dim.len());
        for k in &keys.low_dim {
            low_lens.push(check_key(&buffer, k, "low-dim", KeyKind::LowDim)?);
        }
        for k in &keys.images {
            check_key(&buffer, k, "image", KeyKind::Image)?;
        }
        for k in &keys.extra {
            check_key(&buffer, k, "extra", KeyKind::Condition)?;
        }
        let mut fit: Vec<&str> = keys.low_dim.iter().map(String::as_str).collect();
        fit.push(&keys.action);
        let core = Normalizer::fit_keys(&buffer, &fit)?;
        let action = key_min_max(&core, &keys.action, action_len)?;
        let low_dim = if keys.low_dim.is_empty() {
            None
        } else {
            let parts = keys
                .low_dim
                .iter()
                .zip(&low_lens)
                .map(|(k, &n)| key_min_max(&core, k, n))
                .collect::<std::result::Result<Vec<_>, _>>()?;
            Some(concat(parts))
        };
        let hash = buffer.content_hash().to_string();
        let sampler = SequenceSampler::new(buffer, sampler, episode_mask)?;
        Ok(Self {
            sampler,
            keys,
            low_dim_dim: low_lens.iter().sum(),
            norm: Normalization { action, low_dim },
            hash,
        })
    }

    /// Train and validation sources of `buffer`, split by episode with `split`
    /// (see [`split_episodes`]). Errors as [`SequenceSource::new`] and on a bad split config.
    pub fn split(
        buffer: Arc<ReplayBuffer>,
        sampler: SamplerConfig,
        keys: SourceKeys,
        split: &SplitConfig,
    ) -> std::result::Result<(Self, Self), SourceError> {
        let s = split_episodes(buffer.n_episodes(), split)?;
        let train = Self::new(buffer.clone(), sampler, keys.clone(), Some(&s.train))?;
        let val = Self::new(buffer, sampler, keys, Some(&s.val))?;
        Ok((train, val))
    }

    /// Loads the store at `path` into memory and splits it (see [`SequenceSource::split`]).
    /// Errors additionally when the store cannot be opened or read.
    pub fn open_split(
        path: impl AsRef<Path>,
        sampler: SamplerConfig,
        keys: SourceKeys,
        split: &SplitConfig,
    ) -> std::result::Result<(Self, Self), SourceError> {
        let buffer = Arc::new(EpisodeStore::open(path)?.load()?);
        Self::split(buffer, sampler, keys, split)
    }

    /// The underlying sampler.
    pub fn sampler(&self) -> &SequenceSampler {
        &self.sampler
    }

    /// The key mapping (with the action key filled in).
    pub fn keys(&self) -> &SourceKeys {
        &self.keys
    }

    /// Width `D_o` of the concatenated low-dim observation (0 without low-dim keys).
    pub fn low_dim_dim(&self) -> usize {
        self.low_dim_dim
    }

    /// Width `D_c` of the concatenated conditioning vector (0 without extra keys).
    pub fn extra_dim(&self) -> usize {
        let schema = self.sampler.buffer().schema();
        self.keys
            .extra
            .iter()
            .filter_map(|k| schema.get(k))
            .map(|s| s.step_len())
            .sum()
    }

    /// Action width `D_a`.
    pub fn action_dim(&self) -> usize {
        self.sampler.buffer().schema().action_dim()
    }
}

fn missing_in_batch(key: &str) -> PolicyError {
    PolicyError::ShapeMismatch {
        what: format!("sampled batch key `{key}`"),
        expected: "present in the sampler's batch".into(),
        found: "absent".into(),
    }
}

impl BatchSource for SequenceSource {
    fn len(&self) -> usize {
        self.sampler.len()
    }

    fn batch(&self, indices: &[usize], device: &Device) -> Result<Batch> {
        let mut raw = self.sampler.batch(indices)?;
        let b = indices.len();
        let t_o = self.sampler.config().n_obs_steps;
        let low_dim = if self.keys.low_dim.is_empty() {
            None
        } else {
            let d = self.low_dim_dim;
            let mut flat = vec![0.0f32; b * t_o * d];
            let mut col = 0;
            for k in &self.keys.low_dim {
                let arr = raw.obs.get(k).ok_or_else(|| missing_in_batch(k))?;
                let arr = arr.as_standard_layout();
                let src = arr.as_slice().ok_or_else(|| missing_in_batch(k))?;
                let n = src.len() / (b * t_o).max(1);
                for (row, vals) in src.chunks_exact(n.max(1)).enumerate() {
                    flat[row * d + col..row * d + col + n].copy_from_slice(vals);
                }
                col += n;
            }
            Some(Tensor::from_vec(flat, (b, t_o, d), device)?)
        };
        let mut images = Vec::with_capacity(self.keys.images.len());
        for k in &self.keys.images {
            let arr = raw.obs.remove(k).ok_or_else(|| missing_in_batch(k))?;
            let shape = arr.shape().to_vec();
            let (data, _) = arr
                .as_standard_layout()
                .into_owned()
                .into_raw_vec_and_offset();
            images.push(Tensor::from_vec(data, shape, device)?);
        }
        let extra = if self.keys.extra.is_empty() {
            None
        } else {
            let mut flat = Vec::with_capacity(b * self.extra_dim());
            let mut per_key = Vec::with_capacity(self.keys.extra.len());
            for k in &self.keys.extra {
                let arr = raw.cond.get(k).ok_or_else(|| missing_in_batch(k))?;
                let std = arr.as_standard_layout();
                let v: Vec<f32> = std.iter().copied().collect();
                per_key.push((v.len() / (b * t_o).max(1), v));
            }
            for s in 0..b {
                for (n, v) in &per_key {
                    let row = s * t_o + (t_o - 1);
                    flat.extend_from_slice(&v[row * n..(row + 1) * n]);
                }
            }
            let dc = flat.len() / b.max(1);
            Some(Tensor::from_vec(flat, (b, dc), device)?)
        };
        let action_shape = raw.action.shape().to_vec();
        let (act, _) = raw
            .action
            .as_standard_layout()
            .into_owned()
            .into_raw_vec_and_offset();
        Ok(Batch {
            low_dim,
            images,
            extra,
            action: Tensor::from_vec(act, action_shape, device)?,
        })
    }

    fn normalization(&self) -> Result<Normalization> {
        Ok(self.norm.clone())
    }

    fn dataset_hash(&self) -> Option<String> {
        Some(self.hash.clone())
    }

    fn source_keys(&self) -> Option<SourceKeys> {
        Some(self.keys.clone())
    }
}
