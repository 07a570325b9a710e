//! The one error type of the dataset layer.
//!
//! Every variant names what was wrong (the array, key, episode or step) and carries the offending
//! values, so a malformed store or a bad episode can be fixed from the message alone.

use std::path::PathBuf;

use thiserror::Error;

/// Errors of [`crate::dataset`]: building episodes, reading and writing stores, sampling and
/// normalizing.
#[derive(Debug, Error)]
pub enum DatasetError {
    /// The schema declares the same key twice.
    #[error("schema declares key `{key}` twice")]
    DuplicateKey {
        /// The repeated key.
        key: String,
    },
    /// A key name that cannot be a Zarr array name (empty, contains `/` or `\`, starts with `.`).
    #[error("invalid key name `{key}`: {reason}")]
    InvalidKeyName {
        /// The rejected name.
        key: String,
        /// Why it was rejected.
        reason: &'static str,
    },
    /// The schema has no action key, or more than one.
    #[error("schema must declare exactly one action key, found {found}")]
    ActionKeyCount {
        /// The number of action keys declared.
        found: usize,
    },
    /// A per-step shape that is empty, has a zero dimension, or is not `(H, W, 3)` for an image.
    #[error("invalid per-step shape {shape:?} for key `{key}`: {reason}")]
    InvalidShape {
        /// The key.
        key: String,
        /// The declared per-step shape.
        shape: Vec<usize>,
        /// Why it was rejected.
        reason: &'static str,
    },
    /// A key that the schema does not declare.
    #[error("unknown key `{key}` (schema keys: {known:?})")]
    UnknownKey {
        /// The key that was asked for.
        key: String,
        /// The keys the schema declares.
        known: Vec<String>,
    },
    /// Data of the wrong element type for a key (e.g. `u8` pushed to an `f32` key).
    #[error("key `{key}` holds {expected} values, got {found}")]
    WrongDtype {
        /// The key.
        key: String,
        /// The schema's element type.
        expected: &'static str,
        /// The element type given.
        found: &'static str,
    },
    /// Data whose per-step shape or length does not match the schema.
    #[error("key `{key}`: expected per-step shape {expected:?}, got {found:?}")]
    WrongShape {
        /// The key.
        key: String,
        /// The schema's per-step shape.
        expected: Vec<usize>,
        /// The shape (or `[len]` for a flat slice) that was given.
        found: Vec<usize>,
    },
    /// A NaN or infinite value in an `f32` array.
    #[error("key `{key}` has a non-finite value {value} at step {step} (element {element})")]
    NonFinite {
        /// The key.
        key: String,
        /// The step (row along axis 0, within the episode) that holds it.
        step: usize,
        /// The flat element index within that step.
        element: usize,
        /// The value (NaN or ±inf).
        value: f32,
    },
    /// Keys of one episode with different numbers of steps.
    #[error("episode keys have different lengths: `{key}` has {len} steps, `{other_key}` has {other_len}")]
    LengthMismatch {
        /// One key.
        key: String,
        /// Its length.
        len: usize,
        /// A key with a different length.
        other_key: String,
        /// That key's length.
        other_len: usize,
    },
    /// A schema key without data in an episode.
    #[error("episode has no data for key `{key}`")]
    MissingKey {
        /// The key.
        key: String,
    },
    /// An episode with zero steps.
    #[error("episode has no steps")]
    EmptyEpisode,
    /// An episode whose schema differs from the store's or buffer's.
    #[error("episode schema does not match: {detail}")]
    SchemaMismatch {
        /// What differs.
        detail: String,
    },
    /// An episode, window or sample index past the end.
    #[error("{what} index {index} out of range (len {len})")]
    IndexOutOfRange {
        /// What was indexed (`episode`, `window`, ...).
        what: &'static str,
        /// The index.
        index: usize,
        /// The number of items.
        len: usize,
    },
    /// `EpisodeStore::create` on a path that already holds something.
    #[error("cannot create a store at {path}: it already exists and is not empty")]
    StoreExists {
        /// The path.
        path: PathBuf,
    },
    /// A store path that does not exist or is not a directory.
    #[error("no store at {path}")]
    NoStore {
        /// The path.
        path: PathBuf,
    },
    /// A required array (`data/<key>` or `meta/episode_ends`) is missing from the store.
    #[error("store is missing array `{array}`")]
    MissingArray {
        /// The array path inside the store.
        array: String,
    },
    /// An array whose Zarr dtype differs from the schema's.
    #[error("array `{array}` has dtype `{found}`, expected `{expected}`")]
    ArrayDtype {
        /// The array path inside the store.
        array: String,
        /// The expected Zarr v2 dtype string (e.g. `<f4`).
        expected: String,
        /// The dtype found in `.zarray`.
        found: String,
    },
    /// An array whose trailing (per-step) shape differs from the schema's.
    #[error("array `{array}` has shape {found:?}, expected (N, {expected:?})")]
    ArrayShape {
        /// The array path inside the store.
        array: String,
        /// The expected per-step shape.
        expected: Vec<u64>,
        /// The full shape found in `.zarray`.
        found: Vec<u64>,
    },
    /// `meta/episode_ends` is not strictly increasing (or starts at 0 or below).
    #[error(
        "meta/episode_ends is not strictly increasing: entry {index} is {value} after {previous}"
    )]
    EpisodeEndsNotIncreasing {
        /// The index of the offending entry.
        index: usize,
        /// The previous end (0 for the first entry).
        previous: i64,
        /// The offending end.
        value: i64,
    },
    /// `meta/episode_ends` points past the rows an array holds.
    #[error("meta/episode_ends[-1] = {end} is past the length {len} of array `{array}`")]
    EpisodeEndsPastData {
        /// The short array.
        array: String,
        /// The last episode end.
        end: u64,
        /// The array's length along axis 0.
        len: u64,
    },
    /// Malformed or missing store metadata (`.zattrs` schema, `.zarray`, episode records).
    #[error("bad store metadata in `{file}`: {detail}")]
    BadMetadata {
        /// The file inside the store.
        file: String,
        /// What was wrong.
        detail: String,
    },
    /// Invalid sampler, split or normalizer configuration.
    #[error("invalid configuration: {0}")]
    Config(String),
    /// Normalizer asked for a key it was not fitted on.
    #[error("normalizer has no entry for key `{key}`")]
    NotNormalized {
        /// The key.
        key: String,
    },
    /// Data whose length is not a multiple of the normalizer's per-key dimension.
    #[error("normalizer for `{key}` has dimension {dim}, data length {len} is not a multiple")]
    NormalizerDim {
        /// The key.
        key: String,
        /// The per-key feature dimension.
        dim: usize,
        /// The data length.
        len: usize,
    },
    /// A filesystem error, with the path it happened on.
    #[error("I/O error at {path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// An error reading or writing a Parquet file (LeRobotDataset interchange), with the file.
    #[error("parquet error in `{file}`: {message}")]
    Parquet {
        /// The file inside the dataset.
        file: String,
        /// The library's message.
        message: String,
    },
    /// An error from the Zarr library, with the array it happened on.
    #[error("zarr error on `{array}`: {message}")]
    Zarr {
        /// The array path inside the store.
        array: String,
        /// zarrs' message.
        message: String,
    },
}

impl DatasetError {
    /// Wraps an I/O error with its path.
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }

    /// Wraps a zarrs error with the array it happened on.
    pub(crate) fn zarr(array: &str, err: impl std::fmt::Display) -> Self {
        Self::Zarr {
            array: array.to_string(),
            message: err.to_string(),
        }
    }
}

/// Result alias of the dataset layer.
pub type Result<T, E = DatasetError> = std::result::Result<T, E>;
