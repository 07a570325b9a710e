//! Episode stores on disk: Zarr v2 directories in diffusion_policy's `ReplayBuffer` layout.
//!
//! ```text
//! <root>/
//!   .zgroup  .zattrs                  root group; .zattrs = {"olx": {format, version, schema}}
//!   data/.zgroup
//!   data/<key>/.zarray + chunks       rows of every episode concatenated along axis 0
//!   meta/.zgroup
//!   meta/episode_ends/.zarray + chunks  int64 (E,), exclusive end row of each episode
//!   meta/episodes/000000.json ...     one JSON record per episode (plain files, not Zarr nodes)
//! ```
//!
//! Each episode record is `{"index", "start", "end", "length", "seed", "expert",
//! "expert_config", "success", "extra"}`; Python reads them with `json.load` (see
//! `scripts/check_zarr.py`). The `olx` schema in the root `.zattrs` lists each key's `name`,
//! `kind` (`low_dim`, `image`, `condition`, `action`) and per-step `shape`.
//!
//! # Commit protocol
//! The store is committed up to `meta/episode_ends`' shape. [`EpisodeStore::append_episode`]
//! writes, in order: the new rows of every `data/<key>` (and its `.zarray`), the episode record,
//! the new `episode_ends` entry, and last the `episode_ends/.zarray` with the new length — the
//! commit point. Every file is written to a temporary name and renamed, so each is either old or
//! new. A crash before the commit leaves rows past `episode_ends[-1]` (and maybe a record) that
//! readers ignore and the next append overwrites; after a crash the data arrays may be longer than
//! `episode_ends[-1]`, which diffusion_policy's own `ReplayBuffer` rejects until one more append
//! (or [`EpisodeStore::repair`]) trims them. This holds for a process crash; against power loss,
//! turn on [`StoreOptions::durable`] / [`EpisodeStore::set_durable`] (fsync before each rename).
//! One writer at a time.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::{Deserialize, Serialize};
use serde_json::json;
use zarrs::array::{Array, ArrayMetadata, ArrayMetadataV2, ArraySubset};
use zarrs::filesystem::FilesystemStore;

use super::atomic_fs::{write_atomic, AtomicFsStore, TMP_SUFFIX};
use super::episode::{ArrayData, Episode, EpisodeMeta};
use super::error::{DatasetError, Result};
use super::hash::{ContentHasher, DatasetHash};
use super::replay::{Column, ReplayBuffer};
use super::schema::{DType, KeySpec, Schema};

/// Value of `.zattrs["olx"]["format"]`.
pub const STORE_FORMAT: &str = "olx-episode-store";
/// Value of `.zattrs["olx"]["version"]`.
pub const STORE_VERSION: u32 = 1;
/// Path of the episode-ends array inside a store.
pub const EPISODE_ENDS: &str = "meta/episode_ends";
/// Directory of the per-episode JSON records inside a store.
pub const EPISODE_RECORDS: &str = "meta/episodes";

/// Compression of the chunks of every array.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Compression {
    /// Blosc with LZ4, no shuffle (diffusion_policy's default); `clevel` 0–9.
    BloscLz4 {
        /// Compression level 0–9.
        clevel: u8,
    },
    /// Blosc with Zstd and bit shuffle; `clevel` 0–9.
    BloscZstd {
        /// Compression level 0–9.
        clevel: u8,
    },
    /// Raw little-endian chunks.
    None,
}

impl Compression {
    fn v2_metadata(self) -> serde_json::Value {
        match self {
            Compression::BloscLz4 { clevel } => json!({
                "id": "blosc", "cname": "lz4", "clevel": clevel.min(9), "shuffle": 0, "blocksize": 0
            }),
            Compression::BloscZstd { clevel } => json!({
                "id": "blosc", "cname": "zstd", "clevel": clevel.min(9), "shuffle": 2, "blocksize": 0
            }),
            Compression::None => serde_json::Value::Null,
        }
    }
}

/// How a new store chunks and compresses its arrays.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct StoreOptions {
    /// Compression of every chunk (default blosc-lz4 level 5).
    pub compression: Compression,
    /// Target uncompressed bytes per chunk of a low-dim array (default 256 KiB); rows per chunk
    /// = target / row bytes, at least 1.
    pub low_dim_chunk_bytes: usize,
    /// Target uncompressed bytes per chunk of an image array (default 1 MiB: 37 frames of
    /// 96×96, 6 of 224×224); frames per chunk = target / frame bytes, at least 1. Fewer, larger
    /// files write faster: measured here, 1 frame per chunk cost ~2× the time of 32.
    pub image_chunk_bytes: usize,
    /// Fsync every file before its rename (default off; see [`EpisodeStore::set_durable`]).
    pub durable: bool,
}

impl Default for StoreOptions {
    fn default() -> Self {
        Self {
            compression: Compression::BloscLz4 { clevel: 5 },
            low_dim_chunk_bytes: 256 * 1024,
            image_chunk_bytes: 1024 * 1024,
            durable: false,
        }
    }
}

impl StoreOptions {
    fn chunk_rows(&self, spec: &KeySpec) -> u64 {
        let target = match spec.kind {
            super::schema::KeyKind::Image => self.image_chunk_bytes,
            _ => self.low_dim_chunk_bytes,
        };
        let row = spec.step_len() * spec.dtype().size();
        (target / row.max(1)).max(1) as u64
    }
}

/// Entries per chunk of `meta/episode_ends`.
const ENDS_CHUNK: u64 = 1024;

#[derive(Debug, Serialize, Deserialize)]
struct RootAttrs {
    format: String,
    version: u32,
    schema: Schema,
}

/// The JSON record of one episode (`meta/episodes/<index:06>.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct EpisodeRecord {
    index: usize,
    start: usize,
    end: usize,
    length: usize,
    #[serde(flatten)]
    meta: EpisodeMeta,
}

/// The fields of a `.zarray` that a reader validates.
#[derive(Debug, Deserialize)]
pub(crate) struct ZarrayHeader {
    pub(crate) shape: Vec<u64>,
    pub(crate) dtype: String,
}

/// Points at which [`EpisodeStore::append_episode_interrupted`] stops, to simulate a crash.
#[doc(hidden)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InterruptAt {
    /// After the data rows and their `.zarray` files.
    AfterRows,
    /// After the rows and the episode record.
    AfterRecord,
    /// After rows, record and the new `episode_ends` chunk, before its `.zarray` (the commit).
    AfterEndsChunk,
}

pub(crate) type ZArray = Array<AtomicFsStore>;

/// An episode store on disk (module docs: layout and commit protocol).
pub struct EpisodeStore {
    root: PathBuf,
    storage: Arc<AtomicFsStore>,
    schema: Schema,
    arrays: BTreeMap<String, ZArray>,
    ends_array: ZArray,
    episode_ends: Vec<usize>,
    metas: Vec<EpisodeMeta>,
}

impl std::fmt::Debug for EpisodeStore {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EpisodeStore")
            .field("root", &self.root)
            .field("schema", &self.schema)
            .field("n_episodes", &self.episode_ends.len())
            .field("n_steps", &self.n_steps())
            .finish()
    }
}

fn array_path(key: &str) -> String {
    format!("data/{key}")
}

fn write_json(path: &Path, value: &impl Serialize, durable: bool) -> Result<()> {
    let bytes = serde_json::to_vec_pretty(value).map_err(|e| DatasetError::BadMetadata {
        file: path.display().to_string(),
        detail: e.to_string(),
    })?;
    write_atomic(path, &bytes, durable).map_err(|e| DatasetError::io(path, e))
}

fn read_json<T: for<'de> Deserialize<'de>>(root: &Path, rel: &str) -> Result<Option<T>> {
    let path = root.join(rel);
    let bytes = match fs::read(&path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(DatasetError::io(path, e)),
    };
    serde_json::from_slice(&bytes)
        .map(Some)
        .map_err(|e| DatasetError::BadMetadata {
            file: rel.to_string(),
            detail: e.to_string(),
        })
}

fn record_rel(index: usize) -> String {
    format!("{EPISODE_RECORDS}/{index:06}.json")
}

impl EpisodeStore {
    /// Creates an empty store of `schema` at `path` with [`StoreOptions::default`].
    ///
    /// # Errors
    /// [`DatasetError::StoreExists`] if `path` exists and is not an empty directory;
    /// [`DatasetError::Io`] / [`DatasetError::Zarr`] on write failures.
    pub fn create(path: impl AsRef<Path>, schema: Schema) -> Result<Self> {
        Self::create_with(path, schema, StoreOptions::default())
    }

    /// Creates an empty store of `schema` at `path` with explicit chunking and compression.
    ///
    /// # Errors
    /// As [`EpisodeStore::create`].
    pub fn create_with(
        path: impl AsRef<Path>,
        schema: Schema,
        options: StoreOptions,
    ) -> Result<Self> {
        let root = path.as_ref().to_path_buf();
        if root.exists() {
            let empty = root.is_dir()
                && fs::read_dir(&root)
                    .map_err(|e| DatasetError::io(&root, e))?
                    .next()
                    .is_none();
            if !empty {
                return Err(DatasetError::StoreExists { path: root });
            }
        }
        for dir in ["", "data", "meta", EPISODE_RECORDS] {
            let d = root.join(dir);
            fs::create_dir_all(&d).map_err(|e| DatasetError::io(&d, e))?;
        }
        let storage = open_storage(&root, options.durable)?;
        let compressor = options.compression.v2_metadata();
        let mut arrays = BTreeMap::new();
        for spec in schema.keys() {
            let mut shape = vec![0u64];
            shape.extend(spec.shape.iter().map(|&d| d as u64));
            let mut chunks = vec![options.chunk_rows(spec)];
            chunks.extend(spec.shape.iter().map(|&d| d as u64));
            let fill = match spec.dtype() {
                DType::F32 => json!(0.0),
                DType::U8 => json!(0),
            };
            let arr = new_v2_array(
                &storage,
                &array_path(&spec.name),
                shape,
                chunks,
                spec.dtype().zarr_v2(),
                fill,
                &compressor,
            )?;
            arrays.insert(spec.name.clone(), arr);
        }
        let ends_array = new_v2_array(
            &storage,
            EPISODE_ENDS,
            vec![0],
            vec![ENDS_CHUNK],
            "<i8",
            json!(0),
            &compressor,
        )?;
        let group = json!({"zarr_format": 2});
        for dir in ["", "data", "meta"] {
            write_json(&root.join(dir).join(".zgroup"), &group, options.durable)?;
        }
        // The root attributes last: a store without them is not a store (open fails cleanly).
        let attrs = json!({ "olx": RootAttrs {
            format: STORE_FORMAT.to_string(),
            version: STORE_VERSION,
            schema: schema.clone(),
        }});
        write_json(&root.join(".zattrs"), &attrs, options.durable)?;
        Ok(Self {
            root,
            storage,
            schema,
            arrays,
            ends_array,
            episode_ends: Vec::new(),
            metas: Vec::new(),
        })
    }

    /// Opens an existing store, validating every array against the stored schema.
    ///
    /// # Errors
    /// [`DatasetError::NoStore`]; [`DatasetError::BadMetadata`] (missing or malformed `.zattrs`
    /// schema, `.zarray` or episode record); [`DatasetError::MissingArray`];
    /// [`DatasetError::ArrayDtype`]; [`DatasetError::ArrayShape`] (wrong trailing shape);
    /// [`DatasetError::EpisodeEndsNotIncreasing`]; [`DatasetError::EpisodeEndsPastData`].
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let root = path.as_ref().to_path_buf();
        if !root.is_dir() {
            return Err(DatasetError::NoStore { path: root });
        }
        let attrs: serde_json::Value =
            read_json(&root, ".zattrs")?.ok_or_else(|| DatasetError::BadMetadata {
                file: ".zattrs".into(),
                detail: "missing (not an olx episode store)".into(),
            })?;
        let olx = attrs.get("olx").ok_or_else(|| DatasetError::BadMetadata {
            file: ".zattrs".into(),
            detail: "no \"olx\" entry (not an olx episode store)".into(),
        })?;
        let attrs: RootAttrs =
            serde_json::from_value(olx.clone()).map_err(|e| DatasetError::BadMetadata {
                file: ".zattrs".into(),
                detail: e.to_string(),
            })?;
        if attrs.format != STORE_FORMAT || attrs.version != STORE_VERSION {
            return Err(DatasetError::BadMetadata {
                file: ".zattrs".into(),
                detail: format!(
                    "format {:?} version {}, expected {STORE_FORMAT:?} version {STORE_VERSION}",
                    attrs.format, attrs.version
                ),
            });
        }
        // Re-validate: the JSON may have been edited.
        let schema = Schema::new(attrs.schema.keys().to_vec())?;

        let mut lens = BTreeMap::new();
        for spec in schema.keys() {
            let name = array_path(&spec.name);
            let header = read_zarray(&root, &name)?;
            if header.dtype != spec.dtype().zarr_v2() {
                return Err(DatasetError::ArrayDtype {
                    array: name,
                    expected: spec.dtype().zarr_v2().into(),
                    found: header.dtype,
                });
            }
            let trailing: Vec<u64> = spec.shape.iter().map(|&d| d as u64).collect();
            if header.shape.len() != trailing.len() + 1 || header.shape[1..] != trailing[..] {
                return Err(DatasetError::ArrayShape {
                    array: name,
                    expected: trailing,
                    found: header.shape,
                });
            }
            lens.insert(spec.name.clone(), header.shape[0]);
        }
        let ends_header = read_zarray(&root, EPISODE_ENDS)?;
        if ends_header.dtype != "<i8" {
            return Err(DatasetError::ArrayDtype {
                array: EPISODE_ENDS.into(),
                expected: "<i8".into(),
                found: ends_header.dtype,
            });
        }
        if ends_header.shape.len() != 1 {
            return Err(DatasetError::ArrayShape {
                array: EPISODE_ENDS.into(),
                expected: vec![],
                found: ends_header.shape,
            });
        }

        let storage = open_storage(&root, false)?;
        let mut arrays = BTreeMap::new();
        for spec in schema.keys() {
            let name = array_path(&spec.name);
            let arr = Array::open(storage.clone(), &format!("/{name}"))
                .map_err(|e| DatasetError::zarr(&name, e))?;
            arrays.insert(spec.name.clone(), arr);
        }
        let ends_array = Array::open(storage.clone(), &format!("/{EPISODE_ENDS}"))
            .map_err(|e| DatasetError::zarr(EPISODE_ENDS, e))?;
        let n_ends = ends_header.shape[0];
        let raw_ends: Vec<i64> = ends_array
            .retrieve_array_subset(&rows_subset(0..n_ends, &[]))
            .map_err(|e| DatasetError::zarr(EPISODE_ENDS, e))?;
        let mut episode_ends = Vec::with_capacity(raw_ends.len());
        let mut prev = 0i64;
        for (i, &e) in raw_ends.iter().enumerate() {
            if e <= prev {
                return Err(DatasetError::EpisodeEndsNotIncreasing {
                    index: i,
                    previous: prev,
                    value: e,
                });
            }
            prev = e;
            episode_ends.push(e as usize);
        }
        let n_steps = prev as u64;
        for (key, &len) in &lens {
            if len < n_steps {
                return Err(DatasetError::EpisodeEndsPastData {
                    array: array_path(key),
                    end: n_steps,
                    len,
                });
            }
        }
        let mut metas = Vec::with_capacity(episode_ends.len());
        let mut start = 0;
        for (i, &end) in episode_ends.iter().enumerate() {
            let rel = record_rel(i);
            let rec: EpisodeRecord =
                read_json(&root, &rel)?.ok_or_else(|| DatasetError::BadMetadata {
                    file: rel.clone(),
                    detail: "missing episode record".into(),
                })?;
            if rec.index != i || rec.start != start || rec.end != end || rec.length != end - start {
                return Err(DatasetError::BadMetadata {
                    file: rel,
                    detail: format!(
                        "record says index {} rows {}..{} (length {}), episode_ends says index {i} rows {start}..{end}",
                        rec.index, rec.start, rec.end, rec.length
                    ),
                });
            }
            metas.push(rec.meta);
            start = end;
        }
        Ok(Self {
            root,
            storage,
            schema,
            arrays,
            ends_array,
            episode_ends,
            metas,
        })
    }

    /// The store's root directory.
    pub fn path(&self) -> &Path {
        &self.root
    }

    /// Turns fsync-before-rename of every written file on or off (off after [`EpisodeStore::open`]
    /// unless set). Off, a process crash never loses a committed episode but a power loss may
    /// lose the latest ones; on, appends cost one fsync per written file (10–30 ms each measured
    /// here).
    pub fn set_durable(&mut self, durable: bool) {
        self.storage.set_durable(durable);
    }

    /// The schema.
    pub fn schema(&self) -> &Schema {
        &self.schema
    }

    /// Number of committed episodes.
    pub fn n_episodes(&self) -> usize {
        self.episode_ends.len()
    }

    /// Number of committed steps (`episode_ends[-1]`, 0 when empty).
    pub fn n_steps(&self) -> usize {
        self.episode_ends.last().copied().unwrap_or(0)
    }

    /// Exclusive end row of each committed episode.
    pub fn episode_ends(&self) -> &[usize] {
        &self.episode_ends
    }

    /// Metadata of each committed episode.
    pub fn metas(&self) -> &[EpisodeMeta] {
        &self.metas
    }

    /// Appends `episode` and commits it (module docs: commit protocol). Returns its index.
    ///
    /// # Errors
    /// [`DatasetError::SchemaMismatch`] if the episode's schema is not the store's;
    /// [`DatasetError::Io`] / [`DatasetError::Zarr`] on write failures, after which the store on
    /// disk still holds every previously committed episode.
    pub fn append_episode(&mut self, episode: &Episode) -> Result<usize> {
        self.append_inner(episode, None)
    }

    /// Test hook: runs [`EpisodeStore::append_episode`] up to `stop` and returns as if the
    /// process had died there (nothing after it is written; this handle keeps the old state).
    ///
    /// # Errors
    /// As [`EpisodeStore::append_episode`].
    #[doc(hidden)]
    pub fn append_episode_interrupted(
        &mut self,
        episode: &Episode,
        stop: InterruptAt,
    ) -> Result<()> {
        self.append_inner(episode, Some(stop)).map(|_| ())
    }

    fn append_inner(&mut self, episode: &Episode, stop: Option<InterruptAt>) -> Result<usize> {
        if episode.schema() != &self.schema {
            return Err(DatasetError::SchemaMismatch {
                detail: format!(
                    "episode keys {:?} vs store keys {:?}",
                    episode.schema().keys(),
                    self.schema.keys()
                ),
            });
        }
        let n0 = self.n_steps() as u64;
        let n1 = n0 + episode.len() as u64;
        let index = self.episode_ends.len();
        let result = self.write_episode(episode, index, n0, n1, stop);
        if result.is_err() || stop.is_some() {
            // Keep the handle's in-memory shapes at the committed state.
            let _ = self.reset_shapes(n0);
        }
        result?;
        if stop.is_some() {
            return Ok(index);
        }
        self.episode_ends.push(n1 as usize);
        self.metas.push(episode.meta().clone());
        Ok(index)
    }

    fn write_episode(
        &mut self,
        episode: &Episode,
        index: usize,
        n0: u64,
        n1: u64,
        stop: Option<InterruptAt>,
    ) -> Result<()> {
        for spec in self.schema.keys() {
            let name = array_path(&spec.name);
            let arr =
                self.arrays
                    .get_mut(&spec.name)
                    .ok_or_else(|| DatasetError::MissingArray {
                        array: name.clone(),
                    })?;
            let mut shape = vec![n1];
            shape.extend(spec.shape.iter().map(|&d| d as u64));
            arr.set_shape(shape)
                .map_err(|e| DatasetError::zarr(&name, e))?;
            let subset = rows_subset(n0..n1, &spec.shape);
            let data = episode
                .array(&spec.name)
                .ok_or_else(|| DatasetError::MissingKey {
                    key: spec.name.clone(),
                })?;
            let stored = match data {
                ArrayData::F32(a) => arr.store_array_subset(&subset, a),
                ArrayData::U8(a) => arr.store_array_subset(&subset, a),
            };
            stored.map_err(|e| DatasetError::zarr(&name, e))?;
            arr.store_metadata()
                .map_err(|e| DatasetError::zarr(&name, e))?;
        }
        if stop == Some(InterruptAt::AfterRows) {
            return Ok(());
        }
        let record = EpisodeRecord {
            index,
            start: n0 as usize,
            end: n1 as usize,
            length: (n1 - n0) as usize,
            meta: episode.meta().clone(),
        };
        write_json(
            &self.root.join(record_rel(index)),
            &record,
            self.storage.durable(),
        )?;
        if stop == Some(InterruptAt::AfterRecord) {
            return Ok(());
        }
        let e = index as u64;
        self.ends_array
            .set_shape(vec![e + 1])
            .map_err(|err| DatasetError::zarr(EPISODE_ENDS, err))?;
        self.ends_array
            .store_array_subset(&rows_subset(e..e + 1, &[]), &[n1 as i64][..])
            .map_err(|err| DatasetError::zarr(EPISODE_ENDS, err))?;
        if stop == Some(InterruptAt::AfterEndsChunk) {
            return Ok(());
        }
        // The commit point.
        self.ends_array
            .store_metadata()
            .map_err(|err| DatasetError::zarr(EPISODE_ENDS, err))?;
        Ok(())
    }

    fn reset_shapes(&mut self, n0: u64) -> Result<()> {
        for spec in self.schema.keys() {
            if let Some(arr) = self.arrays.get_mut(&spec.name) {
                let mut shape = vec![n0];
                shape.extend(spec.shape.iter().map(|&d| d as u64));
                arr.set_shape(shape)
                    .map_err(|e| DatasetError::zarr(&spec.name, e))?;
            }
        }
        self.ends_array
            .set_shape(vec![self.episode_ends.len() as u64])
            .map_err(|e| DatasetError::zarr(EPISODE_ENDS, e))?;
        Ok(())
    }

    /// Trims every data array to `episode_ends[-1]` rows and removes uncommitted episode records,
    /// so that the store again satisfies diffusion_policy's `ReplayBuffer` check
    /// (`len(data/*) == episode_ends[-1]`) after a crash.
    ///
    /// # Errors
    /// [`DatasetError::Io`] / [`DatasetError::Zarr`] on write failures.
    pub fn repair(&mut self) -> Result<()> {
        let n = self.n_steps() as u64;
        self.reset_shapes(n)?;
        for spec in self.schema.keys() {
            let name = array_path(&spec.name);
            self.arrays[&spec.name]
                .store_metadata()
                .map_err(|e| DatasetError::zarr(&name, e))?;
        }
        let dir = self.root.join(EPISODE_RECORDS);
        let entries = fs::read_dir(&dir).map_err(|e| DatasetError::io(&dir, e))?;
        for entry in entries {
            let entry = entry.map_err(|e| DatasetError::io(&dir, e))?;
            let name = entry.file_name();
            let name = name.to_string_lossy();
            let stale = match name.strip_suffix(".json") {
                Some(stem) => stem.parse::<usize>().is_ok_and(|i| i >= self.n_episodes()),
                None => name.ends_with(TMP_SUFFIX),
            };
            if stale {
                fs::remove_file(entry.path()).map_err(|e| DatasetError::io(entry.path(), e))?;
            }
        }
        Ok(())
    }

    fn read_rows(&self, spec: &KeySpec, rows: std::ops::Range<u64>) -> Result<Column> {
        let name = array_path(&spec.name);
        let arr = self
            .arrays
            .get(&spec.name)
            .ok_or_else(|| DatasetError::MissingArray {
                array: name.clone(),
            })?;
        let subset = rows_subset(rows, &spec.shape);
        match spec.dtype() {
            DType::F32 => arr
                .retrieve_array_subset::<Vec<f32>>(&subset)
                .map(Column::F32),
            DType::U8 => arr
                .retrieve_array_subset::<Vec<u8>>(&subset)
                .map(Column::U8),
        }
        .map_err(|e| DatasetError::zarr(&name, e))
    }

    /// Reads episode `i` from disk.
    ///
    /// # Errors
    /// [`DatasetError::IndexOutOfRange`]; [`DatasetError::Zarr`] on read/decode failures;
    /// [`DatasetError::NonFinite`] if the stored `f32` data holds NaN/inf.
    pub fn episode(&self, i: usize) -> Result<Episode> {
        let end = *self
            .episode_ends
            .get(i)
            .ok_or(DatasetError::IndexOutOfRange {
                what: "episode",
                index: i,
                len: self.n_episodes(),
            })?;
        let start = if i == 0 { 0 } else { self.episode_ends[i - 1] };
        let mut data = BTreeMap::new();
        for spec in self.schema.keys() {
            let col = self.read_rows(spec, start as u64..end as u64)?;
            let mut shape = vec![end - start];
            shape.extend_from_slice(&spec.shape);
            let arr = match col {
                Column::F32(v) => ArrayData::F32(
                    ndarray::ArrayD::from_shape_vec(shape, v)
                        .map_err(|e| DatasetError::zarr(&array_path(&spec.name), e))?,
                ),
                Column::U8(v) => ArrayData::U8(
                    ndarray::ArrayD::from_shape_vec(shape, v)
                        .map_err(|e| DatasetError::zarr(&array_path(&spec.name), e))?,
                ),
            };
            data.insert(spec.name.clone(), arr);
        }
        Episode::new(&self.schema, data, self.metas[i].clone())
    }

    /// Loads every committed episode into memory.
    ///
    /// # Errors
    /// [`DatasetError::Zarr`] on read/decode failures; [`DatasetError::NonFinite`] (naming the
    /// key and the global row) if the stored `f32` data holds NaN/inf.
    pub fn load(&self) -> Result<ReplayBuffer> {
        let n = self.n_steps() as u64;
        let mut columns = BTreeMap::new();
        for spec in self.schema.keys() {
            let col = self.read_rows(spec, 0..n)?;
            if let Column::F32(v) = &col {
                let step = spec.step_len();
                if let Some(p) = v.iter().position(|x| !x.is_finite()) {
                    return Err(DatasetError::NonFinite {
                        key: spec.name.clone(),
                        step: p / step,
                        element: p % step,
                        value: v[p],
                    });
                }
            }
            columns.insert(spec.name.clone(), col);
        }
        Ok(ReplayBuffer::from_parts(
            self.schema.clone(),
            columns,
            self.episode_ends.clone(),
            self.metas.clone(),
        ))
    }

    /// The content hash of the committed data, streamed from disk in blocks of rows; equal to
    /// `self.load()?.content_hash()`.
    ///
    /// # Errors
    /// [`DatasetError::Zarr`] on read/decode failures.
    pub fn content_hash(&self) -> Result<DatasetHash> {
        let mut h = ContentHasher::new(&self.schema, &self.episode_ends);
        let n = self.n_steps() as u64;
        for spec in self.schema.keys() {
            let row_bytes = (spec.step_len() * spec.dtype().size()).max(1) as u64;
            let block = (16 * 1024 * 1024 / row_bytes).max(1);
            let mut start = 0;
            while start < n {
                let end = (start + block).min(n);
                match self.read_rows(spec, start..end)? {
                    Column::F32(v) => h.update_f32(&v),
                    Column::U8(v) => h.update_u8(&v),
                }
                start = end;
            }
        }
        Ok(h.finish())
    }
}

pub(crate) fn open_storage(root: &Path, durable: bool) -> Result<Arc<AtomicFsStore>> {
    let fs_store = FilesystemStore::new(root).map_err(|e| DatasetError::Zarr {
        array: "/".into(),
        message: e.to_string(),
    })?;
    Ok(Arc::new(AtomicFsStore::new(fs_store, durable)))
}

/// The subset of `rows` along axis 0 and everything along the trailing axes.
pub(crate) fn rows_subset(rows: std::ops::Range<u64>, trailing: &[usize]) -> ArraySubset {
    let ranges: Vec<std::ops::Range<u64>> = std::iter::once(rows)
        .chain(trailing.iter().map(|&d| 0..d as u64))
        .collect();
    ArraySubset::new_with_ranges(&ranges)
}

pub(crate) fn read_zarray(root: &Path, array: &str) -> Result<ZarrayHeader> {
    let rel = format!("{array}/.zarray");
    read_json(root, &rel)?.ok_or_else(|| DatasetError::MissingArray {
        array: array.to_string(),
    })
}

fn new_v2_array(
    storage: &Arc<AtomicFsStore>,
    path: &str,
    shape: Vec<u64>,
    chunks: Vec<u64>,
    dtype: &str,
    fill_value: serde_json::Value,
    compressor: &serde_json::Value,
) -> Result<ZArray> {
    let meta = json!({
        "zarr_format": 2,
        "shape": shape,
        "chunks": chunks,
        "dtype": dtype,
        "compressor": compressor,
        "fill_value": fill_value,
        "order": "C",
        "filters": null,
        "dimension_separator": ".",
    });
    let meta: ArrayMetadataV2 =
        serde_json::from_value(meta).map_err(|e| DatasetError::zarr(path, e))?;
    let arr = Array::new_with_metadata(
        storage.clone(),
        &format!("/{path}"),
        ArrayMetadata::V2(meta),
    )
    .map_err(|e| DatasetError::zarr(path, e))?;
    arr.store_metadata()
        .map_err(|e| DatasetError::zarr(path, e))?;
    Ok(arr)
}
