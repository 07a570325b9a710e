//! Atomic file writes: a file is either its old or its complete new content, never half-written.

use std::fs;
use std::io::Write;
use std::path::Path;

/// Suffix of temporary files; a crash may leave one behind, readers never look at them.
pub const TMP_SUFFIX: &str = ".olx-tmp";

/// Writes `bytes` to `path` through a temporary file beside it (`path` + [`TMP_SUFFIX`]) and a
/// rename; fsyncs the file first if `durable`. Errors on I/O failure (the old file is kept).
pub fn write_atomic(path: &Path, bytes: &[u8], durable: bool) -> std::io::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(TMP_SUFFIX);
    let mut file = fs::File::create(&tmp)?;
    file.write_all(bytes)?;
    if durable {
        file.sync_all()?;
    }
    drop(file);
    fs::rename(&tmp, path)
}
