//! Small unsafe helpers shared by the wrapper: one-time initialization, the shim's warning list,
//! the heap-allocated VFS and raw-slice views.

use std::ffi::{c_char, c_int, CStr, CString};
use std::mem::MaybeUninit;
use std::sync::OnceLock;

use mujoco_sys as sys;

use super::error::{Error, Result};

/// Size of the message buffers handed to the shim's guarded calls.
pub(crate) const MSG_LEN: usize = sys::OLX_SHIM_MSG_LEN as usize;

/// Status bit: `mju_error` fired during the guarded call.
pub(crate) const STATUS_ERROR: c_int = sys::OLX_SHIM_ERROR as c_int;
/// Status bit: warnings wait in this thread's list.
pub(crate) const STATUS_WARNED: c_int = sys::OLX_SHIM_WARNED as c_int;

/// The MuJoCo version olx is written for (`mjVERSION_HEADER`).
pub const REQUIRED_VERSION: i32 = 222;

/// Checks the library version once per process and installs the shim's process-wide warning
/// and error handlers (so MuJoCo never writes `MUJOCO_LOG.TXT` nor exits).
///
/// Errors with [`Error::VersionMismatch`] when `mj_version()` is not 222.
pub(crate) fn init() -> Result<()> {
    static INIT: OnceLock<i32> = OnceLock::new();
    let version = *INIT.get_or_init(|| {
        // SAFETY: mj_version only returns a constant; olx_shim_install_handlers assigns two
        // process-wide function pointers and runs once, before olx makes any other MuJoCo call.
        unsafe {
            sys::olx_shim_install_handlers();
            sys::mj_version()
        }
    });
    if version != REQUIRED_VERSION {
        return Err(Error::VersionMismatch { found: version });
    }
    Ok(())
}

/// Moves the warnings that MuJoCo raised on this thread into `out` and clears the list.
pub(crate) fn drain_thread_warnings(out: &mut Vec<String>) {
    // SAFETY: the shim's warning list is thread-local; each pointer is valid until the clear
    // below, and the strings are NUL-terminated by the shim.
    unsafe {
        let n = sys::olx_shim_warning_count();
        for i in 0..n {
            let p = sys::olx_shim_warning(i);
            if !p.is_null() {
                out.push(CStr::from_ptr(p).to_string_lossy().into_owned());
            }
        }
        let dropped = sys::olx_shim_dropped_warnings();
        if dropped > 0 {
            out.push(format!("({dropped} more MuJoCo warnings were dropped)"));
        }
        sys::olx_shim_clear_warnings();
    }
}

/// Discards whatever warnings wait in this thread's list.
pub(crate) fn clear_thread_warnings() {
    // SAFETY: only resets the thread-local counters of the shim.
    unsafe { sys::olx_shim_clear_warnings() }
}

/// Reads a NUL-terminated message out of a shim buffer.
pub(crate) fn message_from(buf: &[c_char]) -> String {
    let bytes: Vec<u8> = buf
        .iter()
        .take_while(|&&c| c != 0)
        .map(|&c| c as u8)
        .collect();
    String::from_utf8_lossy(&bytes).trim().to_string()
}

/// Turns `s` into a C string, rejecting interior NUL bytes.
pub(crate) fn c_string(what: &str, s: &str) -> Result<CString> {
    CString::new(s).map_err(|_| Error::InvalidArgument(format!("{what} {s:?} contains a NUL byte")))
}

/// A shared slice view of `len` elements at `ptr` (empty when `len == 0` or `ptr` is null).
///
/// # Safety
/// When `len > 0` and `ptr` is non-null, `ptr` must point to `len` initialized elements that
/// stay valid and unmodified for `'a`.
pub(crate) unsafe fn view<'a, T>(ptr: *const T, len: usize) -> &'a [T] {
    if len == 0 || ptr.is_null() {
        &[]
    } else {
        // SAFETY: guaranteed by the caller.
        unsafe { std::slice::from_raw_parts(ptr, len) }
    }
}

/// A mutable slice view of `len` elements at `ptr` (empty when `len == 0` or `ptr` is null).
///
/// # Safety
/// As [`view`], and nothing else may access the elements during `'a`.
pub(crate) unsafe fn view_mut<'a, T>(ptr: *mut T, len: usize) -> &'a mut [T] {
    if len == 0 || ptr.is_null() {
        &mut []
    } else {
        // SAFETY: guaranteed by the caller.
        unsafe { std::slice::from_raw_parts_mut(ptr, len) }
    }
}

/// MuJoCo's virtual file system, on the heap (`mjVFS` is about 2 MB), freed on drop.
pub(crate) struct Vfs {
    raw: Box<sys::mjVFS>,
}

impl Vfs {
    /// An empty VFS.
    pub(crate) fn new() -> Self {
        let mut raw: Box<MaybeUninit<sys::mjVFS>> = Box::new_uninit();
        // SAFETY: mj_defaultVFS initializes every field of the struct it is given.
        let raw = unsafe {
            sys::mj_defaultVFS(raw.as_mut_ptr());
            raw.assume_init()
        };
        Vfs { raw }
    }

    /// Adds an in-memory file named `name` (MuJoCo matches names with the directory stripped).
    ///
    /// Errors when the name has a NUL byte, is already present, the VFS is full, or the
    /// contents exceed `i32::MAX` bytes.
    pub(crate) fn add(&mut self, name: &str, contents: &[u8]) -> Result<()> {
        let c_name = c_string("VFS file name", name)?;
        let size = c_int::try_from(contents.len()).map_err(|_| {
            Error::InvalidArgument(format!("{name}: {} bytes is too large", contents.len()))
        })?;
        // SAFETY: the VFS is initialized and c_name is NUL-terminated.
        let rc = unsafe { sys::mj_makeEmptyFileVFS(&mut *self.raw, c_name.as_ptr(), size.max(1)) };
        match rc {
            0 => {}
            1 => {
                return Err(Error::InvalidArgument(format!(
                    "MuJoCo VFS is full, cannot add {name}"
                )))
            }
            2 => {
                return Err(Error::InvalidArgument(format!(
                    "MuJoCo VFS already holds {name}"
                )))
            }
            other => {
                return Err(Error::InvalidArgument(format!(
                    "mj_makeEmptyFileVFS({name}) returned {other}"
                )))
            }
        }
        // SAFETY: the file was just created, so the index is valid and its buffer holds at
        // least `size` bytes.
        unsafe {
            let idx = sys::mj_findFileVFS(&*self.raw, c_name.as_ptr());
            if idx < 0 {
                return Err(Error::InvalidArgument(format!("MuJoCo VFS lost {name}")));
            }
            let dst = self.raw.filedata[idx as usize] as *mut u8;
            std::ptr::copy_nonoverlapping(contents.as_ptr(), dst, contents.len());
            self.raw.filesize[idx as usize] = size;
        }
        Ok(())
    }

    /// Pointer for MuJoCo's loaders.
    pub(crate) fn as_ptr(&self) -> *const sys::mjVFS {
        &*self.raw
    }
}

impl Drop for Vfs {
    fn drop(&mut self) {
        // SAFETY: the VFS was initialized by mj_defaultVFS; mj_deleteVFS frees its file buffers.
        unsafe { sys::mj_deleteVFS(&mut *self.raw) }
    }
}
