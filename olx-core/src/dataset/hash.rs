//! A content hash of a dataset, recorded by checkpoints to detect training on the wrong data.
//!
//! The hash is XXH3-128 over, in order: a format tag, the schema (each key's name, kind, dtype and
//! per-step shape, sorted by name), the episode ends, then every key's rows `0..n_steps` as
//! little-endian bytes, keys sorted by name. Episode metadata (seeds, success flags) is not
//! hashed: two stores with the same arrays hash the same. A store on disk and the
//! [`super::ReplayBuffer`] loaded from it hash the same; the store streams its arrays, so hashing
//! 1000 image episodes never holds them all in memory. XXH3 runs at several GB/s, so hashing costs
//! far less than reading the data.

use std::fmt;

use serde::{Deserialize, Serialize};
use xxhash_rust::xxh3::Xxh3;

use super::schema::{KeyKind, Schema};

/// A dataset content hash: 32 lowercase hex digits (XXH3-128).
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(transparent)]
pub struct DatasetHash(pub String);

impl fmt::Display for DatasetHash {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// Streaming hasher behind [`DatasetHash`]: header first, then each key's rows in key order.
pub(crate) struct ContentHasher {
    inner: Xxh3,
}

impl ContentHasher {
    /// Hashes the format tag, schema and episode ends.
    pub(crate) fn new(schema: &Schema, episode_ends: &[usize]) -> Self {
        let mut inner = Xxh3::new();
        inner.update(b"olx-dataset-v1\0");
        inner.update(&(schema.keys().len() as u64).to_le_bytes());
        for k in schema.keys() {
            inner.update(&(k.name.len() as u64).to_le_bytes());
            inner.update(k.name.as_bytes());
            let kind: u8 = match k.kind {
                KeyKind::LowDim => 0,
                KeyKind::Image => 1,
                KeyKind::Condition => 2,
                KeyKind::Action => 3,
            };
            inner.update(&[kind]);
            inner.update(&(k.shape.len() as u64).to_le_bytes());
            for d in &k.shape {
                inner.update(&(*d as u64).to_le_bytes());
            }
        }
        inner.update(&(episode_ends.len() as u64).to_le_bytes());
        for e in episode_ends {
            inner.update(&(*e as u64).to_le_bytes());
        }
        Self { inner }
    }

    /// Feeds `u8` rows.
    pub(crate) fn update_u8(&mut self, bytes: &[u8]) {
        self.inner.update(bytes);
    }

    /// Feeds `f32` rows as little-endian bytes.
    pub(crate) fn update_f32(&mut self, values: &[f32]) {
        let mut buf = [0u8; 4 * 1024];
        for chunk in values.chunks(1024) {
            for (i, v) in chunk.iter().enumerate() {
                buf[4 * i..4 * i + 4].copy_from_slice(&v.to_le_bytes());
            }
            self.inner.update(&buf[..4 * chunk.len()]);
        }
    }

    /// The final hash.
    pub(crate) fn finish(self) -> DatasetHash {
        DatasetHash(format!("{:032x}", self.inner.digest128()))
    }
}
