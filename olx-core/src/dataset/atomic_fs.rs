//! A filesystem store whose every write is write-to-temp-then-rename.
//!
//! zarrs' `FilesystemStore` rewrites files in place, so a crash while re-encoding the chunk that
//! holds the last committed rows could tear it. Here every `set` writes a temporary file and
//! renames it over the key, so each chunk and metadata file is either old or new, never
//! half-written, which is what the store's per-episode commit protocol relies on (see
//! [`super::store`]). Reads go through `FilesystemStore` with its file-handle cache disabled (its
//! default), so they always see the renamed file.
//!
//! `durable` additionally `fsync`s every file before its rename. Without it a process crash still
//! never loses a committed episode (the kernel holds the written data); a power loss or kernel
//! crash may lose the latest episodes. Measured here, each fsync costs 10–30 ms, which made
//! appends ~5× slower.

use std::fs;
use std::sync::atomic::{AtomicBool, Ordering};

use zarrs::filesystem::FilesystemStore;
use zarrs::storage::byte_range::ByteRangeIterator;
use zarrs::storage::{
    store_set_partial_many, Bytes, MaybeBytesIterator, OffsetBytesIterator, ReadableStorageTraits,
    StorageError, StoreKey, StorePrefix, WritableStorageTraits,
};

pub(crate) use crate::fsio::TMP_SUFFIX;

/// [`FilesystemStore`] with atomic whole-value writes.
#[derive(Debug)]
pub(crate) struct AtomicFsStore {
    inner: FilesystemStore,
    durable: AtomicBool,
}

impl AtomicFsStore {
    /// Wraps a filesystem store (with its file-handle cache disabled); `durable` fsyncs every
    /// write.
    pub(crate) fn new(inner: FilesystemStore, durable: bool) -> Self {
        Self {
            inner,
            durable: AtomicBool::new(durable),
        }
    }

    /// Whether writes are fsynced.
    pub(crate) fn durable(&self) -> bool {
        self.durable.load(Ordering::Relaxed)
    }

    /// Turns fsync of every write on or off.
    pub(crate) fn set_durable(&self, durable: bool) {
        self.durable.store(durable, Ordering::Relaxed);
    }
}

pub(crate) use crate::fsio::write_atomic;

impl ReadableStorageTraits for AtomicFsStore {
    fn get_partial_many<'a>(
        &'a self,
        key: &StoreKey,
        byte_ranges: ByteRangeIterator<'a>,
    ) -> Result<MaybeBytesIterator<'a>, StorageError> {
        self.inner.get_partial_many(key, byte_ranges)
    }

    fn size_key(&self, key: &StoreKey) -> Result<Option<u64>, StorageError> {
        self.inner.size_key(key)
    }

    fn supports_get_partial(&self) -> bool {
        self.inner.supports_get_partial()
    }
}

impl WritableStorageTraits for AtomicFsStore {
    fn set(&self, key: &StoreKey, value: Bytes) -> Result<(), StorageError> {
        let path = self.inner.key_to_fspath(key);
        if let Some(parent) = path.parent() {
            fs::create_dir_all(parent)?;
        }
        write_atomic(&path, &value, self.durable())?;
        Ok(())
    }

    fn set_partial_many(
        &self,
        key: &StoreKey,
        offset_values: OffsetBytesIterator,
    ) -> Result<(), StorageError> {
        // Read, patch, and write the whole value back atomically.
        store_set_partial_many(self, key, offset_values)
    }

    fn erase(&self, key: &StoreKey) -> Result<(), StorageError> {
        self.inner.erase(key)
    }

    fn erase_prefix(&self, prefix: &StorePrefix) -> Result<(), StorageError> {
        self.inner.erase_prefix(prefix)
    }

    fn supports_set_partial(&self) -> bool {
        false
    }
}
