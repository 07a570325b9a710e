//! One recorded episode: per-key arrays of equal length plus its metadata, and the builder that
//! records it step by step.
//!
//! Every array is `(len, per-step shape...)`, row-major; `f32` arrays hold no NaN or infinity.

use std::collections::BTreeMap;

use ndarray::{ArrayD, ArrayViewD, IxDyn};
use serde::{Deserialize, Serialize};

use super::error::{DatasetError, Result};
use super::schema::{DType, KeySpec, Schema};

/// An array of one key with the time axis first: `(steps, per-step shape...)`.
#[derive(Debug, Clone, PartialEq)]
pub enum ArrayData {
    /// `f32` data (low-dim observations, conditioning labels, actions).
    F32(ArrayD<f32>),
    /// `u8` data (images `(steps, H, W, 3)`).
    U8(ArrayD<u8>),
}

impl ArrayData {
    /// The element type.
    pub fn dtype(&self) -> DType {
        match self {
            ArrayData::F32(_) => DType::F32,
            ArrayData::U8(_) => DType::U8,
        }
    }

    /// The full shape, time axis first.
    pub fn shape(&self) -> &[usize] {
        match self {
            ArrayData::F32(a) => a.shape(),
            ArrayData::U8(a) => a.shape(),
        }
    }

    /// Number of steps (length of axis 0; 0 for a 0-d array).
    pub fn len(&self) -> usize {
        self.shape().first().copied().unwrap_or(0)
    }

    /// Whether the array has no steps.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The `f32` array, if this is one.
    pub fn as_f32(&self) -> Option<&ArrayD<f32>> {
        match self {
            ArrayData::F32(a) => Some(a),
            ArrayData::U8(_) => None,
        }
    }

    /// The `u8` array, if this is one.
    pub fn as_u8(&self) -> Option<&ArrayD<u8>> {
        match self {
            ArrayData::U8(a) => Some(a),
            ArrayData::F32(_) => None,
        }
    }

    /// Little-endian bytes of the array in row-major order (as stored on disk).
    pub fn to_le_bytes(&self) -> Vec<u8> {
        match self {
            ArrayData::F32(a) => a.iter().flat_map(|v| v.to_le_bytes()).collect(),
            ArrayData::U8(a) => a.iter().copied().collect(),
        }
    }
}

/// Per-episode metadata, stored as JSON next to the arrays (see the module docs of
/// [`crate::dataset`] for the file).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct EpisodeMeta {
    /// The environment seed of the episode.
    pub seed: u64,
    /// Name of the expert (or policy) that produced it.
    pub expert: String,
    /// The expert's configuration, as JSON.
    #[serde(default)]
    pub expert_config: serde_json::Value,
    /// Whether the episode succeeded.
    pub success: bool,
    /// Anything else (failure mode, corrections, timing), as JSON.
    #[serde(default)]
    pub extra: serde_json::Value,
}

/// A validated episode: one array per schema key, all of the same length ≥ 1.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    schema: Schema,
    data: BTreeMap<String, ArrayData>,
    len: usize,
    meta: EpisodeMeta,
}

impl Episode {
    /// Builds an episode from whole arrays, validating them against `schema`.
    ///
    /// # Errors
    /// [`DatasetError::UnknownKey`] / [`DatasetError::MissingKey`] if the keys differ from the
    /// schema's, [`DatasetError::WrongDtype`], [`DatasetError::WrongShape`] (per-step shape),
    /// [`DatasetError::LengthMismatch`], [`DatasetError::EmptyEpisode`], and
    /// [`DatasetError::NonFinite`] naming the key and step of the first NaN/inf.
    pub fn new(
        schema: &Schema,
        data: BTreeMap<String, ArrayData>,
        meta: EpisodeMeta,
    ) -> Result<Self> {
        for key in data.keys() {
            schema.require(key)?;
        }
        let mut len: Option<(String, usize)> = None;
        for spec in schema.keys() {
            let arr = data
                .get(&spec.name)
                .ok_or_else(|| DatasetError::MissingKey {
                    key: spec.name.clone(),
                })?;
            check_array(spec, arr)?;
            match &len {
                None => len = Some((spec.name.clone(), arr.len())),
                Some((k, n)) if *n != arr.len() => {
                    return Err(DatasetError::LengthMismatch {
                        key: k.clone(),
                        len: *n,
                        other_key: spec.name.clone(),
                        other_len: arr.len(),
                    })
                }
                Some(_) => {}
            }
        }
        let len = len.map(|(_, n)| n).unwrap_or(0);
        if len == 0 {
            return Err(DatasetError::EmptyEpisode);
        }
        Ok(Self {
            schema: schema.clone(),
            data,
            len,
            meta,
        })
    }

    /// Starts recording an episode of `schema`, step by step or key by key.
    pub fn builder(schema: &Schema) -> EpisodeBuilder {
        EpisodeBuilder::new(schema)
    }

    /// Number of steps.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Always false: a validated episode has at least one step.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The schema it was validated against.
    pub fn schema(&self) -> &Schema {
        &self.schema
    }

    /// Its metadata.
    pub fn meta(&self) -> &EpisodeMeta {
        &self.meta
    }

    /// Mutable metadata (e.g. to set `success` after the fact).
    pub fn meta_mut(&mut self) -> &mut EpisodeMeta {
        &mut self.meta
    }

    /// All arrays by key.
    pub fn arrays(&self) -> &BTreeMap<String, ArrayData> {
        &self.data
    }

    /// The array of `key`, `(len, per-step shape...)`.
    pub fn array(&self, key: &str) -> Option<&ArrayData> {
        self.data.get(key)
    }

    /// The `f32` array of `key`, if it exists and is `f32`.
    pub fn f32(&self, key: &str) -> Option<ArrayViewD<'_, f32>> {
        self.data.get(key)?.as_f32().map(|a| a.view())
    }

    /// The `u8` array of `key`, if it exists and is `u8`.
    pub fn u8(&self, key: &str) -> Option<ArrayViewD<'_, u8>> {
        self.data.get(key)?.as_u8().map(|a| a.view())
    }

    /// Splits into arrays and metadata.
    pub fn into_parts(self) -> (BTreeMap<String, ArrayData>, EpisodeMeta) {
        (self.data, self.meta)
    }
}

/// Checks dtype, per-step shape and finiteness of one key's array.
pub(crate) fn check_array(spec: &KeySpec, arr: &ArrayData) -> Result<()> {
    if arr.dtype() != spec.dtype() {
        return Err(DatasetError::WrongDtype {
            key: spec.name.clone(),
            expected: spec.dtype().name(),
            found: arr.dtype().name(),
        });
    }
    let shape = arr.shape();
    if shape.len() != spec.shape.len() + 1 || shape[1..] != spec.shape[..] {
        return Err(DatasetError::WrongShape {
            key: spec.name.clone(),
            expected: spec.shape.clone(),
            found: shape.get(1..).unwrap_or(&[]).to_vec(),
        });
    }
    if let ArrayData::F32(a) = arr {
        check_finite(&spec.name, a.iter().copied(), spec.step_len(), 0)?;
    }
    Ok(())
}

/// Finds the first non-finite value; `first_step` offsets the reported step.
fn check_finite(
    key: &str,
    values: impl Iterator<Item = f32>,
    step_len: usize,
    first_step: usize,
) -> Result<()> {
    for (i, v) in values.enumerate() {
        if !v.is_finite() {
            return Err(DatasetError::NonFinite {
                key: key.to_string(),
                step: first_step + i / step_len.max(1),
                element: i % step_len.max(1),
                value: v,
            });
        }
    }
    Ok(())
}

enum Column {
    F32(Vec<f32>),
    U8(Vec<u8>),
}

/// One key's value at one step (flat, row-major), for [`EpisodeBuilder::push_step`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepValue<'a> {
    /// An `f32` key's step.
    F32(&'a [f32]),
    /// A `u8` key's step (e.g. an `H·W·3` image).
    U8(&'a [u8]),
}

/// Records an [`Episode`] step by step ([`EpisodeBuilder::push_f32`], [`EpisodeBuilder::push_u8`])
/// or key by key ([`EpisodeBuilder::extend_f32`], [`EpisodeBuilder::extend_u8`]).
///
/// Each push is checked at once (key, dtype, per-step length, finiteness); equal lengths across
/// keys are checked by [`EpisodeBuilder::build`].
pub struct EpisodeBuilder {
    schema: Schema,
    columns: BTreeMap<String, (Column, usize)>,
    meta: EpisodeMeta,
}

impl EpisodeBuilder {
    /// An empty builder for `schema`.
    pub fn new(schema: &Schema) -> Self {
        let columns = schema
            .keys()
            .iter()
            .map(|k| {
                let col = match k.dtype() {
                    DType::F32 => Column::F32(Vec::new()),
                    DType::U8 => Column::U8(Vec::new()),
                };
                (k.name.clone(), (col, 0))
            })
            .collect();
        Self {
            schema: schema.clone(),
            columns,
            meta: EpisodeMeta::default(),
        }
    }

    /// Sets the metadata.
    pub fn meta(mut self, meta: EpisodeMeta) -> Self {
        self.meta = meta;
        self
    }

    /// Sets the metadata in place.
    pub fn set_meta(&mut self, meta: EpisodeMeta) {
        self.meta = meta;
    }

    /// Number of steps recorded so far for `key` (0 for an unknown key).
    pub fn steps(&self, key: &str) -> usize {
        self.columns.get(key).map(|c| c.1).unwrap_or(0)
    }

    fn column(&mut self, key: &str) -> Result<(&KeySpec, &mut (Column, usize))> {
        let spec = self.schema.require(key)?;
        // Every schema key has a column (built in `new`).
        let col = self
            .columns
            .get_mut(key)
            .ok_or_else(|| DatasetError::MissingKey {
                key: key.to_string(),
            })?;
        Ok((spec, col))
    }

    /// Appends one step of `f32` key `key` (flat, row-major, `step_len` elements).
    ///
    /// # Errors
    /// [`DatasetError::UnknownKey`], [`DatasetError::WrongDtype`], [`DatasetError::WrongShape`]
    /// (wrong length), [`DatasetError::NonFinite`] (names the step).
    pub fn push_f32(&mut self, key: &str, values: &[f32]) -> Result<()> {
        self.extend_flat_f32(key, values, 1)
    }

    /// Appends one step of `u8` key `key` (flat, row-major, e.g. `H·W·3` bytes).
    ///
    /// # Errors
    /// [`DatasetError::UnknownKey`], [`DatasetError::WrongDtype`], [`DatasetError::WrongShape`].
    pub fn push_u8(&mut self, key: &str, values: &[u8]) -> Result<()> {
        self.extend_flat_u8(key, values, 1)
    }

    /// Appends one step of every key at once; nothing is recorded unless every value is valid,
    /// so a rejected step leaves all keys at the same length.
    ///
    /// # Errors
    /// [`DatasetError::MissingKey`] if a schema key is absent, [`DatasetError::DuplicateKey`] if
    /// one is given twice, and the errors of [`EpisodeBuilder::push_f32`] /
    /// [`EpisodeBuilder::push_u8`].
    pub fn push_step(&mut self, values: &[(&str, StepValue<'_>)]) -> Result<()> {
        let mut seen = std::collections::BTreeSet::new();
        for (key, value) in values {
            let spec = self.schema.require(key)?;
            if !seen.insert(*key) {
                return Err(DatasetError::DuplicateKey {
                    key: key.to_string(),
                });
            }
            let (dtype, len) = match value {
                StepValue::F32(v) => (DType::F32, v.len()),
                StepValue::U8(v) => (DType::U8, v.len()),
            };
            if dtype != spec.dtype() {
                return Err(DatasetError::WrongDtype {
                    key: key.to_string(),
                    expected: spec.dtype().name(),
                    found: dtype.name(),
                });
            }
            if len != spec.step_len() {
                return Err(DatasetError::WrongShape {
                    key: key.to_string(),
                    expected: spec.shape.clone(),
                    found: vec![len],
                });
            }
            if let StepValue::F32(v) = value {
                check_finite(key, v.iter().copied(), spec.step_len(), self.steps(key))?;
            }
        }
        if let Some(spec) = self
            .schema
            .keys()
            .iter()
            .find(|k| !seen.contains(k.name.as_str()))
        {
            return Err(DatasetError::MissingKey {
                key: spec.name.clone(),
            });
        }
        for (key, value) in values {
            match value {
                StepValue::F32(v) => self.push_f32(key, v)?,
                StepValue::U8(v) => self.push_u8(key, v)?,
            }
        }
        Ok(())
    }

    /// Appends whole steps of `f32` key `key` from an array `(n, per-step shape...)`.
    ///
    /// # Errors
    /// As [`EpisodeBuilder::push_f32`]; the shape must be `(n, per-step shape...)`.
    pub fn extend_f32(&mut self, key: &str, array: ArrayViewD<'_, f32>) -> Result<()> {
        let n = check_block_shape(&self.schema, key, array.shape())?;
        let flat: Vec<f32> = array.iter().copied().collect();
        self.extend_flat_f32(key, &flat, n)
    }

    /// Appends whole steps of `u8` key `key` from an array `(n, per-step shape...)`.
    ///
    /// # Errors
    /// As [`EpisodeBuilder::push_u8`]; the shape must be `(n, per-step shape...)`.
    pub fn extend_u8(&mut self, key: &str, array: ArrayViewD<'_, u8>) -> Result<()> {
        let n = check_block_shape(&self.schema, key, array.shape())?;
        let flat: Vec<u8> = array.iter().copied().collect();
        self.extend_flat_u8(key, &flat, n)
    }

    fn extend_flat_f32(&mut self, key: &str, values: &[f32], n: usize) -> Result<()> {
        let (spec, (col, steps)) = self.column(key)?;
        let Column::F32(buf) = col else {
            return Err(DatasetError::WrongDtype {
                key: key.to_string(),
                expected: spec.dtype().name(),
                found: "f32",
            });
        };
        if values.len() != n * spec.step_len() {
            return Err(DatasetError::WrongShape {
                key: key.to_string(),
                expected: spec.shape.clone(),
                found: vec![values.len()],
            });
        }
        check_finite(key, values.iter().copied(), spec.step_len(), *steps)?;
        buf.extend_from_slice(values);
        *steps += n;
        Ok(())
    }

    fn extend_flat_u8(&mut self, key: &str, values: &[u8], n: usize) -> Result<()> {
        let (spec, (col, steps)) = self.column(key)?;
        let Column::U8(buf) = col else {
            return Err(DatasetError::WrongDtype {
                key: key.to_string(),
                expected: spec.dtype().name(),
                found: "u8",
            });
        };
        if values.len() != n * spec.step_len() {
            return Err(DatasetError::WrongShape {
                key: key.to_string(),
                expected: spec.shape.clone(),
                found: vec![values.len()],
            });
        }
        buf.extend_from_slice(values);
        *steps += n;
        Ok(())
    }

    /// Validates equal lengths and builds the episode.
    ///
    /// # Errors
    /// [`DatasetError::LengthMismatch`] naming two keys of different lengths,
    /// [`DatasetError::EmptyEpisode`] if no step was recorded.
    pub fn build(self) -> Result<Episode> {
        let mut data = BTreeMap::new();
        for (name, (col, steps)) in self.columns {
            // `require` cannot fail: columns were made from the schema.
            let spec = self.schema.require(&name)?;
            let mut shape = vec![steps];
            shape.extend_from_slice(&spec.shape);
            let arr = match col {
                Column::F32(v) => ArrayData::F32(to_array(&name, shape, v)?),
                Column::U8(v) => ArrayData::U8(to_array(&name, shape, v)?),
            };
            data.insert(name, arr);
        }
        Episode::new(&self.schema, data, self.meta)
    }
}

fn to_array<T>(key: &str, shape: Vec<usize>, v: Vec<T>) -> Result<ArrayD<T>> {
    let len = v.len();
    ArrayD::from_shape_vec(IxDyn(&shape), v).map_err(|_| DatasetError::WrongShape {
        key: key.to_string(),
        expected: shape[1..].to_vec(),
        found: vec![len],
    })
}

fn check_block_shape(schema: &Schema, key: &str, shape: &[usize]) -> Result<usize> {
    let spec = schema.require(key)?;
    if shape.len() != spec.shape.len() + 1 || shape[1..] != spec.shape[..] {
        return Err(DatasetError::WrongShape {
            key: key.to_string(),
            expected: spec.shape.clone(),
            found: shape.get(1..).unwrap_or(&[]).to_vec(),
        });
    }
    Ok(shape[0])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn schema() -> Schema {
        Schema::builder()
            .low_dim("state", 2)
            .image("cam", 2, 2)
            .action("action", 1)
            .build()
            .unwrap()
    }

    #[test]
    fn builder_records_steps_in_order() {
        let s = schema();
        let mut b = Episode::builder(&s);
        for t in 0..3 {
            b.push_f32("state", &[t as f32, -(t as f32)]).unwrap();
            b.push_u8("cam", &[t as u8; 12]).unwrap();
            b.push_f32("action", &[0.5 * t as f32]).unwrap();
        }
        let ep = b.build().unwrap();
        assert_eq!(ep.len(), 3);
        let st = ep.f32("state").unwrap();
        assert_eq!(st.shape(), &[3, 2]);
        assert_eq!(st[[2, 1]], -2.0);
        assert_eq!(ep.u8("cam").unwrap().shape(), &[3, 2, 2, 3]);
        assert_eq!(ep.f32("action").unwrap()[[1, 0]], 0.5);
    }

    #[test]
    fn push_step_is_all_or_nothing() {
        let s = schema();
        let mut b = Episode::builder(&s);
        let img = [7u8; 12];
        b.push_step(&[
            ("state", StepValue::F32(&[1.0, 2.0])),
            ("cam", StepValue::U8(&img)),
            ("action", StepValue::F32(&[3.0])),
        ])
        .unwrap();
        let bad = b.push_step(&[
            ("state", StepValue::F32(&[1.0, 2.0])),
            ("cam", StepValue::U8(&img)),
            ("action", StepValue::F32(&[f32::INFINITY])),
        ]);
        assert!(matches!(bad, Err(DatasetError::NonFinite { step: 1, .. })));
        let missing = b.push_step(&[("state", StepValue::F32(&[1.0, 2.0]))]);
        assert!(matches!(missing, Err(DatasetError::MissingKey { .. })));
        let twice = b.push_step(&[
            ("state", StepValue::F32(&[1.0, 2.0])),
            ("state", StepValue::F32(&[1.0, 2.0])),
        ]);
        assert!(matches!(twice, Err(DatasetError::DuplicateKey { .. })));
        // The rejected steps recorded nothing.
        assert_eq!(b.steps("state"), 1);
        let ep = b.build().unwrap();
        assert_eq!(ep.len(), 1);
        assert_eq!(ep.f32("action").unwrap()[[0, 0]], 3.0);
    }

    #[test]
    fn builder_rejects_bad_steps() {
        let s = schema();
        let mut b = Episode::builder(&s);
        assert!(matches!(
            b.push_f32("state", &[1.0]),
            Err(DatasetError::WrongShape { .. })
        ));
        assert!(matches!(
            b.push_u8("state", &[1, 2]),
            Err(DatasetError::WrongDtype { .. })
        ));
        assert!(matches!(
            b.push_f32("velocity", &[1.0]),
            Err(DatasetError::UnknownKey { .. })
        ));
        b.push_f32("state", &[1.0, 2.0]).unwrap();
        let err = b.push_f32("state", &[1.0, f32::NAN]).unwrap_err();
        match err {
            DatasetError::NonFinite {
                key, step, element, ..
            } => {
                assert_eq!((key.as_str(), step, element), ("state", 1, 1));
            }
            other => panic!("unexpected {other}"),
        }
        b.push_u8("cam", &[0; 12]).unwrap();
        // `action` has no steps while the others have one.
        assert!(matches!(
            b.build(),
            Err(DatasetError::LengthMismatch { .. })
        ));
    }
}
