//! Min–max normalization to `[−1, 1]` per feature dimension, as diffusion_policy's
//! `LinearNormalizer` in "limits" mode.
//!
//! Fitted per key over every frame of a buffer (train and validation episodes alike), after
//! flattening the key to `(−1, last_dim)`: `scale = 2 / (max − min)`, `offset = −1 − scale·min`,
//! `x_n = x·scale + offset`, `x = (x_n − offset) / scale`. A dimension whose range
//! `max − min < 1e-4` ([`RANGE_EPS`]) gets `scale = 1` and `offset = −min`, so it maps to 0 (the
//! authors' rule; LeRobot maps it to −1 instead). Images are not min–max normalized: the sampler
//! already gives them in `[0, 1]` and the encoder scales them; they (and conditioning labels such
//! as one-hots) get [`FieldNormalizer::Identity`]. Serializable so checkpoints carry it as JSON.

use std::collections::BTreeMap;

use ndarray::{Array, ArrayView, Dimension};
use serde::{Deserialize, Serialize};

use super::error::{DatasetError, Result};
use super::replay::ReplayBuffer;
use super::sampler::Batch;
use super::schema::KeyKind;

/// Dimensions with `max − min` below this are constant and map to 0.
pub const RANGE_EPS: f32 = 1e-4;

/// The normalization of one key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FieldNormalizer {
    /// `x·scale + offset` per dimension of the last axis.
    MinMax {
        /// Per-dimension minimum seen when fitting.
        min: Vec<f32>,
        /// Per-dimension maximum seen when fitting.
        max: Vec<f32>,
        /// Per-dimension scale.
        scale: Vec<f32>,
        /// Per-dimension offset.
        offset: Vec<f32>,
    },
    /// Passthrough (images, conditioning labels).
    Identity,
}

impl FieldNormalizer {
    /// The min–max normalizer of per-dimension bounds (module docs for the constant rule).
    ///
    /// # Errors
    /// [`DatasetError::Config`] if the lengths differ, are 0, or a bound is not finite or
    /// `min > max`.
    pub fn from_min_max(min: Vec<f32>, max: Vec<f32>) -> Result<Self> {
        if min.len() != max.len() || min.is_empty() {
            return Err(DatasetError::Config(format!(
                "min/max lengths {} and {} must be equal and positive",
                min.len(),
                max.len()
            )));
        }
        let mut scale = Vec::with_capacity(min.len());
        let mut offset = Vec::with_capacity(min.len());
        for (i, (&lo, &hi)) in min.iter().zip(&max).enumerate() {
            if !lo.is_finite() || !hi.is_finite() || lo > hi {
                return Err(DatasetError::Config(format!(
                    "bad bounds for dimension {i}: min {lo}, max {hi}"
                )));
            }
            if hi - lo < RANGE_EPS {
                scale.push(1.0);
                offset.push(-lo);
            } else {
                let s = 2.0 / (hi - lo);
                scale.push(s);
                offset.push(-1.0 - s * lo);
            }
        }
        Ok(Self::MinMax {
            min,
            max,
            scale,
            offset,
        })
    }

    /// The per-dimension size of the last axis (`None` for identity).
    pub fn dim(&self) -> Option<usize> {
        match self {
            Self::MinMax { scale, .. } => Some(scale.len()),
            Self::Identity => None,
        }
    }
}

/// Per-key normalizers.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Normalizer {
    fields: BTreeMap<String, FieldNormalizer>,
}

impl Normalizer {
    /// An empty normalizer.
    pub fn new() -> Self {
        Self::default()
    }

    /// Fits min–max on the action and low-dim observation keys of `buffer`, identity on images and
    /// conditioning labels.
    ///
    /// # Errors
    /// [`DatasetError::Config`] if the buffer has no steps.
    pub fn fit(buffer: &ReplayBuffer) -> Result<Self> {
        let mut out = Self::new();
        for spec in buffer.schema().keys() {
            match spec.kind {
                KeyKind::Action | KeyKind::LowDim => {
                    out.fields
                        .insert(spec.name.clone(), fit_key(buffer, &spec.name)?);
                }
                KeyKind::Image | KeyKind::Condition => {
                    out.fields
                        .insert(spec.name.clone(), FieldNormalizer::Identity);
                }
            }
        }
        Ok(out)
    }

    /// Fits min–max on `keys` of `buffer` only.
    ///
    /// # Errors
    /// [`DatasetError::UnknownKey`]; [`DatasetError::WrongDtype`] for an image key;
    /// [`DatasetError::Config`] if the buffer has no steps.
    pub fn fit_keys(buffer: &ReplayBuffer, keys: &[&str]) -> Result<Self> {
        let mut out = Self::new();
        for key in keys {
            out.fields.insert(key.to_string(), fit_key(buffer, key)?);
        }
        Ok(out)
    }

    /// Sets the normalizer of `key`.
    pub fn insert(&mut self, key: &str, field: FieldNormalizer) {
        self.fields.insert(key.to_string(), field);
    }

    /// The normalizer of `key`.
    pub fn get(&self, key: &str) -> Option<&FieldNormalizer> {
        self.fields.get(key)
    }

    /// All keys and their normalizers.
    pub fn fields(&self) -> &BTreeMap<String, FieldNormalizer> {
        &self.fields
    }

    fn field(&self, key: &str, len: usize) -> Result<&FieldNormalizer> {
        let f = self
            .fields
            .get(key)
            .ok_or_else(|| DatasetError::NotNormalized {
                key: key.to_string(),
            })?;
        if let Some(dim) = f.dim() {
            if len % dim != 0 {
                return Err(DatasetError::NormalizerDim {
                    key: key.to_string(),
                    dim,
                    len,
                });
            }
        }
        Ok(f)
    }

    /// Normalizes `data` of `key` in place; `data` is row-major with the feature dimension last.
    ///
    /// # Errors
    /// [`DatasetError::NotNormalized`]; [`DatasetError::NormalizerDim`] if the length is not a
    /// multiple of the key's dimension.
    pub fn normalize(&self, key: &str, data: &mut [f32]) -> Result<()> {
        if let FieldNormalizer::MinMax { scale, offset, .. } = self.field(key, data.len())? {
            for row in data.chunks_exact_mut(scale.len()) {
                for ((x, s), o) in row.iter_mut().zip(scale).zip(offset) {
                    *x = *x * s + o;
                }
            }
        }
        Ok(())
    }

    /// Inverts [`Normalizer::normalize`] in place.
    ///
    /// # Errors
    /// As [`Normalizer::normalize`].
    pub fn unnormalize(&self, key: &str, data: &mut [f32]) -> Result<()> {
        if let FieldNormalizer::MinMax { scale, offset, .. } = self.field(key, data.len())? {
            for row in data.chunks_exact_mut(scale.len()) {
                for ((x, s), o) in row.iter_mut().zip(scale).zip(offset) {
                    *x = (*x - o) / s;
                }
            }
        }
        Ok(())
    }

    /// Normalized copy of an array of `key` whose last axis is the feature dimension.
    ///
    /// # Errors
    /// As [`Normalizer::normalize`], checked against the last axis.
    pub fn normalize_array<D: Dimension>(
        &self,
        key: &str,
        array: ArrayView<'_, f32, D>,
    ) -> Result<Array<f32, D>> {
        self.map_array(key, array, Self::normalize)
    }

    /// Unnormalized copy of an array of `key` whose last axis is the feature dimension.
    ///
    /// # Errors
    /// As [`Normalizer::normalize`], checked against the last axis.
    pub fn unnormalize_array<D: Dimension>(
        &self,
        key: &str,
        array: ArrayView<'_, f32, D>,
    ) -> Result<Array<f32, D>> {
        self.map_array(key, array, Self::unnormalize)
    }

    fn map_array<D: Dimension>(
        &self,
        key: &str,
        array: ArrayView<'_, f32, D>,
        f: fn(&Self, &str, &mut [f32]) -> Result<()>,
    ) -> Result<Array<f32, D>> {
        if let Some(dim) = self.field(key, 0)?.dim() {
            let last = array.shape().last().copied().unwrap_or(0);
            if last != dim {
                return Err(DatasetError::NormalizerDim {
                    key: key.to_string(),
                    dim,
                    len: last,
                });
            }
        }
        let mut out = array.as_standard_layout().into_owned();
        if let Some(slice) = out.as_slice_mut() {
            f(self, key, slice)?;
        }
        Ok(out)
    }

    /// Normalizes a sampler batch in place: every observation and conditioning key by its own
    /// entry (identity entries leave images in `[0, 1]`), and the actions by `action_key`'s.
    ///
    /// # Errors
    /// [`DatasetError::NotNormalized`] if a key of the batch (or `action_key`) has no entry;
    /// [`DatasetError::NormalizerDim`] on a dimension mismatch. On error the batch may be
    /// partly normalized.
    pub fn normalize_batch(&self, batch: &mut Batch, action_key: &str) -> Result<()> {
        for (key, arr) in batch.obs.iter_mut().chain(batch.cond.iter_mut()) {
            self.normalize_in_place(key, arr)?;
        }
        self.normalize_in_place(action_key, &mut batch.action)
    }

    fn normalize_in_place<D: Dimension>(&self, key: &str, arr: &mut Array<f32, D>) -> Result<()> {
        let f = self
            .fields
            .get(key)
            .ok_or_else(|| DatasetError::NotNormalized {
                key: key.to_string(),
            })?;
        if f.dim().is_none() {
            return Ok(());
        }
        if !arr.is_standard_layout() {
            *arr = arr.as_standard_layout().into_owned();
        }
        let last = arr.shape().last().copied().unwrap_or(0);
        match arr.as_slice_mut() {
            Some(slice) if f.dim() == Some(last) => self.normalize(key, slice),
            _ => Err(DatasetError::NormalizerDim {
                key: key.to_string(),
                dim: f.dim().unwrap_or(0),
                len: last,
            }),
        }
    }

    /// The normalizer as JSON.
    ///
    /// # Errors
    /// [`DatasetError::Config`] if serialization fails (non-finite values).
    pub fn to_json(&self) -> Result<String> {
        serde_json::to_string_pretty(self).map_err(|e| DatasetError::Config(e.to_string()))
    }

    /// A normalizer from [`Normalizer::to_json`] output.
    ///
    /// # Errors
    /// [`DatasetError::Config`] on malformed JSON.
    pub fn from_json(json: &str) -> Result<Self> {
        serde_json::from_str(json).map_err(|e| DatasetError::Config(e.to_string()))
    }
}

fn fit_key(buffer: &ReplayBuffer, key: &str) -> Result<FieldNormalizer> {
    let spec = buffer.schema().require(key)?;
    let data = buffer
        .f32_flat(key)
        .ok_or_else(|| DatasetError::WrongDtype {
            key: key.to_string(),
            expected: "f32",
            found: spec.dtype().name(),
        })?;
    let dim = spec.shape.last().copied().unwrap_or(1);
    if data.is_empty() {
        return Err(DatasetError::Config(format!(
            "cannot fit a normalizer for `{key}` on an empty buffer"
        )));
    }
    let mut min = vec![f32::INFINITY; dim];
    let mut max = vec![f32::NEG_INFINITY; dim];
    for row in data.chunks_exact(dim) {
        for (i, &x) in row.iter().enumerate() {
            min[i] = min[i].min(x);
            max[i] = max[i].max(x);
        }
    }
    FieldNormalizer::from_min_max(min, max)
}
