//! The in-memory replay buffer: every key's rows concatenated over episodes, plus
//! `episode_ends`, exactly the layout of a store on disk.

use std::collections::BTreeMap;
use std::ops::Range;

use ndarray::{ArrayD, ArrayViewD, IxDyn};

use super::episode::{check_array, ArrayData, Episode, EpisodeMeta};
use super::error::{DatasetError, Result};
use super::hash::{ContentHasher, DatasetHash};
use super::schema::{DType, Schema};

/// The rows of one key, flat and row-major: `n_steps × step_len` elements.
#[derive(Debug, Clone, PartialEq)]
pub enum Column {
    /// `f32` rows.
    F32(Vec<f32>),
    /// `u8` rows.
    U8(Vec<u8>),
}

impl Column {
    fn empty(dtype: DType) -> Self {
        match dtype {
            DType::F32 => Column::F32(Vec::new()),
            DType::U8 => Column::U8(Vec::new()),
        }
    }

    fn extend(&mut self, arr: &ArrayData) {
        match (self, arr) {
            (Column::F32(v), ArrayData::F32(a)) => v.extend(a.iter().copied()),
            (Column::U8(v), ArrayData::U8(a)) => v.extend(a.iter().copied()),
            // Dtypes were checked against the schema before.
            _ => {}
        }
    }

    fn slice(&self, elems: Range<usize>, shape: Vec<usize>) -> ArrayData {
        match self {
            Column::F32(v) => ArrayData::F32(
                ArrayD::from_shape_vec(IxDyn(&shape), v[elems].to_vec())
                    .unwrap_or_else(|_| ArrayD::zeros(IxDyn(&[0]))),
            ),
            Column::U8(v) => ArrayData::U8(
                ArrayD::from_shape_vec(IxDyn(&shape), v[elems].to_vec())
                    .unwrap_or_else(|_| ArrayD::zeros(IxDyn(&[0]))),
            ),
        }
    }
}

/// All episodes of a dataset in memory, laid out like diffusion_policy's `ReplayBuffer`:
/// per-key rows concatenated along the time axis and `episode_ends` (exclusive ends).
///
/// Invariants: every key has exactly `n_steps()` rows; `episode_ends` is strictly increasing;
/// one [`EpisodeMeta`] per episode; `f32` data is finite.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayBuffer {
    schema: Schema,
    columns: BTreeMap<String, Column>,
    episode_ends: Vec<usize>,
    metas: Vec<EpisodeMeta>,
}

impl ReplayBuffer {
    /// An empty buffer of `schema`.
    pub fn new(schema: Schema) -> Self {
        let columns = schema
            .keys()
            .iter()
            .map(|k| (k.name.clone(), Column::empty(k.dtype())))
            .collect();
        Self {
            schema,
            columns,
            episode_ends: Vec::new(),
            metas: Vec::new(),
        }
    }

    /// A buffer holding `episodes`, in order.
    ///
    /// # Errors
    /// [`DatasetError::SchemaMismatch`] if an episode was built for another schema.
    pub fn from_episodes<'a>(
        schema: Schema,
        episodes: impl IntoIterator<Item = &'a Episode>,
    ) -> Result<Self> {
        let mut buf = Self::new(schema);
        for ep in episodes {
            buf.push_episode(ep)?;
        }
        Ok(buf)
    }

    /// A buffer from concatenated arrays `(N, per-step shape...)` and exclusive `episode_ends`;
    /// `metas` defaults to [`EpisodeMeta::default`] per episode.
    ///
    /// # Errors
    /// Per-key validation as [`Episode::new`]; [`DatasetError::EpisodeEndsNotIncreasing`];
    /// [`DatasetError::EpisodeEndsPastData`] / [`DatasetError::LengthMismatch`] when an array's
    /// length is not `episode_ends[-1]`; [`DatasetError::Config`] when `metas` has the wrong length.
    pub fn from_arrays(
        schema: Schema,
        data: BTreeMap<String, ArrayData>,
        episode_ends: Vec<usize>,
        metas: Option<Vec<EpisodeMeta>>,
    ) -> Result<Self> {
        check_ends(&episode_ends)?;
        let n = episode_ends.last().copied().unwrap_or(0);
        for key in data.keys() {
            schema.require(key)?;
        }
        let mut columns = BTreeMap::new();
        for spec in schema.keys() {
            let arr = data
                .get(&spec.name)
                .ok_or_else(|| DatasetError::MissingKey {
                    key: spec.name.clone(),
                })?;
            check_array(spec, arr)?;
            if arr.len() != n {
                return Err(DatasetError::EpisodeEndsPastData {
                    array: format!("data/{}", spec.name),
                    end: n as u64,
                    len: arr.len() as u64,
                });
            }
            let mut col = Column::empty(spec.dtype());
            col.extend(arr);
            columns.insert(spec.name.clone(), col);
        }
        let metas = match metas {
            Some(m) if m.len() != episode_ends.len() => {
                return Err(DatasetError::Config(format!(
                    "{} episode metadata records for {} episodes",
                    m.len(),
                    episode_ends.len()
                )))
            }
            Some(m) => m,
            None => vec![EpisodeMeta::default(); episode_ends.len()],
        };
        Ok(Self {
            schema,
            columns,
            episode_ends,
            metas,
        })
    }

    /// Appends one episode.
    ///
    /// # Errors
    /// [`DatasetError::SchemaMismatch`] if the episode's schema differs from the buffer's.
    pub fn push_episode(&mut self, episode: &Episode) -> Result<()> {
        if episode.schema() != &self.schema {
            return Err(DatasetError::SchemaMismatch {
                detail: format!(
                    "episode keys {:?} vs buffer keys {:?}",
                    episode.schema().keys(),
                    self.schema.keys()
                ),
            });
        }
        for (name, col) in &mut self.columns {
            if let Some(arr) = episode.array(name) {
                col.extend(arr);
            }
        }
        self.episode_ends.push(self.n_steps() + episode.len());
        self.metas.push(episode.meta().clone());
        Ok(())
    }

    /// The schema.
    pub fn schema(&self) -> &Schema {
        &self.schema
    }

    /// Number of episodes.
    pub fn n_episodes(&self) -> usize {
        self.episode_ends.len()
    }

    /// Total number of steps over all episodes.
    pub fn n_steps(&self) -> usize {
        self.episode_ends.last().copied().unwrap_or(0)
    }

    /// Exclusive end row of each episode.
    pub fn episode_ends(&self) -> &[usize] {
        &self.episode_ends
    }

    /// Number of steps of each episode.
    pub fn episode_lengths(&self) -> Vec<usize> {
        let mut prev = 0;
        self.episode_ends
            .iter()
            .map(|&e| {
                let l = e - prev;
                prev = e;
                l
            })
            .collect()
    }

    /// Rows `start..end` of episode `i`.
    ///
    /// # Errors
    /// [`DatasetError::IndexOutOfRange`] if `i >= n_episodes()`.
    pub fn episode_range(&self, i: usize) -> Result<Range<usize>> {
        let end = *self
            .episode_ends
            .get(i)
            .ok_or(DatasetError::IndexOutOfRange {
                what: "episode",
                index: i,
                len: self.n_episodes(),
            })?;
        let start = if i == 0 { 0 } else { self.episode_ends[i - 1] };
        Ok(start..end)
    }

    /// Metadata of every episode.
    pub fn metas(&self) -> &[EpisodeMeta] {
        &self.metas
    }

    /// A copy of episode `i`.
    ///
    /// # Errors
    /// [`DatasetError::IndexOutOfRange`] if `i >= n_episodes()`.
    pub fn episode(&self, i: usize) -> Result<Episode> {
        let rows = self.episode_range(i)?;
        let mut data = BTreeMap::new();
        for spec in self.schema.keys() {
            let step = spec.step_len();
            let mut shape = vec![rows.len()];
            shape.extend_from_slice(&spec.shape);
            let col = &self.columns[&spec.name];
            data.insert(
                spec.name.clone(),
                col.slice(rows.start * step..rows.end * step, shape),
            );
        }
        Episode::new(&self.schema, data, self.metas[i].clone())
    }

    /// The flat rows of `key`, if it is an `f32` key.
    pub fn f32_flat(&self, key: &str) -> Option<&[f32]> {
        match self.columns.get(key)? {
            Column::F32(v) => Some(v),
            Column::U8(_) => None,
        }
    }

    /// The flat rows of `key`, if it is a `u8` key.
    pub fn u8_flat(&self, key: &str) -> Option<&[u8]> {
        match self.columns.get(key)? {
            Column::U8(v) => Some(v),
            Column::F32(_) => None,
        }
    }

    /// The rows of `f32` key `key` as `(n_steps, per-step shape...)`.
    pub fn f32(&self, key: &str) -> Option<ArrayViewD<'_, f32>> {
        let flat = self.f32_flat(key)?;
        ArrayViewD::from_shape(IxDyn(&self.full_shape(key)?), flat).ok()
    }

    /// The rows of `u8` key `key` as `(n_steps, per-step shape...)`.
    pub fn u8(&self, key: &str) -> Option<ArrayViewD<'_, u8>> {
        let flat = self.u8_flat(key)?;
        ArrayViewD::from_shape(IxDyn(&self.full_shape(key)?), flat).ok()
    }

    /// The flat column of `key`.
    pub fn column(&self, key: &str) -> Option<&Column> {
        self.columns.get(key)
    }

    fn full_shape(&self, key: &str) -> Option<Vec<usize>> {
        let spec = self.schema.get(key)?;
        let mut shape = vec![self.n_steps()];
        shape.extend_from_slice(&spec.shape);
        Some(shape)
    }

    /// The content hash (see [`super::hash`]); equal to the hash of the store it was loaded from.
    pub fn content_hash(&self) -> DatasetHash {
        let mut h = ContentHasher::new(&self.schema, &self.episode_ends);
        for col in self.columns.values() {
            match col {
                Column::F32(v) => h.update_f32(v),
                Column::U8(v) => h.update_u8(v),
            }
        }
        h.finish()
    }

    pub(crate) fn from_parts(
        schema: Schema,
        columns: BTreeMap<String, Column>,
        episode_ends: Vec<usize>,
        metas: Vec<EpisodeMeta>,
    ) -> Self {
        Self {
            schema,
            columns,
            episode_ends,
            metas,
        }
    }
}

/// Checks that ends are strictly increasing and positive.
fn check_ends(ends: &[usize]) -> Result<()> {
    let mut prev = 0usize;
    for (i, &e) in ends.iter().enumerate() {
        if e <= prev {
            return Err(DatasetError::EpisodeEndsNotIncreasing {
                index: i,
                previous: prev as i64,
                value: e as i64,
            });
        }
        prev = e;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::array;

    fn schema() -> Schema {
        Schema::builder()
            .low_dim("obs", 1)
            .action("action", 1)
            .build()
            .unwrap()
    }

    #[test]
    fn from_arrays_splits_episodes() {
        let mut data = BTreeMap::new();
        data.insert(
            "obs".to_string(),
            ArrayData::F32(array![[0.0f32], [1.0], [2.0], [3.0], [4.0]].into_dyn()),
        );
        data.insert(
            "action".to_string(),
            ArrayData::F32(array![[10.0f32], [11.0], [12.0], [13.0], [14.0]].into_dyn()),
        );
        let buf = ReplayBuffer::from_arrays(schema(), data.clone(), vec![2, 5], None).unwrap();
        assert_eq!(buf.episode_lengths(), vec![2, 3]);
        let ep = buf.episode(1).unwrap();
        assert_eq!(
            ep.f32("action")
                .unwrap()
                .iter()
                .copied()
                .collect::<Vec<_>>(),
            vec![12.0, 13.0, 14.0]
        );
        let back = ReplayBuffer::from_episodes(schema(), [&buf.episode(0).unwrap(), &ep]).unwrap();
        assert_eq!(back, buf);
        assert_eq!(back.content_hash(), buf.content_hash());

        let bad = ReplayBuffer::from_arrays(schema(), data.clone(), vec![3, 2], None);
        assert!(matches!(
            bad,
            Err(DatasetError::EpisodeEndsNotIncreasing { index: 1, .. })
        ));
        let short = ReplayBuffer::from_arrays(schema(), data, vec![2, 6], None);
        assert!(matches!(
            short,
            Err(DatasetError::EpisodeEndsPastData { end: 6, len: 5, .. })
        ));
    }
}
