//! Windowless OpenGL contexts and the process-wide GL loading state.
//!
//! MuJoCo 2.2.2 resolves its OpenGL functions (glad) the first time `mjr_makeContext` runs and
//! caches the outcome for the whole process: if no context is current then, or the platform
//! library is not visible, every later attempt fails too. This module therefore
//! - creates and makes current a context *before* the first `mjr_makeContext`,
//! - loads the platform library at run time (`dlopen`, in `render_shim.c`) and makes it
//!   globally visible only once a context works, so a failed EGL attempt cannot shadow OSMesa,
//! - remembers which backend loaded GL (all later renderers must use it) or that loading
//!   failed (then every later renderer fails fast with [`RenderError::GlLoadFailedEarlier`]).

use std::ffi::CStr;
use std::os::raw::{c_char, c_int};
use std::ptr::NonNull;
use std::sync::Mutex;

use mujoco_sys as sys;

use super::error::RenderError;

/// Length of the message buffers handed to the C shim.
pub(crate) const MSG_LEN: usize = 1024;

/// Backend codes of `render_shim.h`.
const SHIM_GL_EGL: c_int = 1;
const SHIM_GL_OSMESA: c_int = 2;

/// Which OpenGL platform creates the offscreen context.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Backend {
    /// `OLX_GL` if set (`egl` or `osmesa`); else the backend this process already renders
    /// with; else EGL, falling back to OSMesa when no EGL context can be made.
    #[default]
    Auto,
    /// EGL: a hardware EGL device if there is one (NVIDIA on a GPU machine), else Mesa's
    /// surfaceless platform (llvmpipe on CPU), else a software EGL device. Needs `libEGL.so.1`
    /// (Debian: `libegl1 libegl-mesa0 libgl1-mesa-dri`).
    Egl,
    /// OSMesa (Mesa's off-screen software renderer). Needs `libOSMesa.so.8` (Debian:
    /// `libosmesa6`).
    OsMesa,
}

impl Backend {
    /// Reads `OLX_GL`: `None` when unset or empty, the backend for `egl` / `osmesa`
    /// (case-insensitive). Errors with [`RenderError::UnknownBackend`] on anything else.
    pub fn from_env() -> Result<Option<Backend>, RenderError> {
        match std::env::var("OLX_GL") {
            Ok(v) => Self::parse_env_value(&v),
            Err(std::env::VarError::NotPresent) => Ok(None),
            Err(std::env::VarError::NotUnicode(v)) => Err(RenderError::UnknownBackend {
                value: v.to_string_lossy().into_owned(),
            }),
        }
    }

    /// Parses a value of `OLX_GL` (see [`Backend::from_env`]).
    pub fn parse_env_value(value: &str) -> Result<Option<Backend>, RenderError> {
        match value.trim().to_ascii_lowercase().as_str() {
            "" => Ok(None),
            "egl" => Ok(Some(Backend::Egl)),
            "osmesa" => Ok(Some(Backend::OsMesa)),
            _ => Err(RenderError::UnknownBackend {
                value: value.to_string(),
            }),
        }
    }

    fn shim_code(self) -> c_int {
        match self {
            Backend::OsMesa => SHIM_GL_OSMESA,
            Backend::Egl | Backend::Auto => SHIM_GL_EGL,
        }
    }
}

/// What GL context a renderer got.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GlInfo {
    /// The backend in use ([`Backend::Egl`] or [`Backend::OsMesa`], never `Auto`).
    pub backend: Backend,
    /// Platform and display, e.g. `EGL 1.5 surfaceless (Mesa Project)`.
    pub platform: String,
    /// `GL_RENDERER`, e.g. `llvmpipe (LLVM 15.0.6, 256 bits)`.
    pub renderer: String,
    /// `GL_VERSION`, e.g. `4.5 (Compatibility Profile) Mesa 22.3.6`.
    pub version: String,
}

/// Process-wide GL loading state (see the module doc).
#[derive(Debug)]
enum LoadState {
    /// No `mjr_makeContext` has run yet.
    Unloaded,
    /// MuJoCo's GL functions come from this backend.
    Loaded(Backend),
    /// The first `mjr_makeContext` failed with this message; MuJoCo caches the failure.
    Failed(String),
}

static LOAD_STATE: Mutex<LoadState> = Mutex::new(LoadState::Unloaded);

/// Turns a NUL-terminated message buffer into a `String`.
pub(crate) fn message(buf: &[c_char]) -> String {
    let bytes: Vec<u8> = buf
        .iter()
        .take_while(|&&c| c != 0)
        .map(|&c| c as u8)
        .collect();
    String::from_utf8_lossy(&bytes).into_owned()
}

fn c_str(p: *const c_char) -> String {
    if p.is_null() {
        return String::new();
    }
    // SAFETY: the shim returns pointers to NUL-terminated buffers inside a live context.
    unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
}

/// An offscreen OpenGL context owned by this thread. Not `Send`: a GL context is current on
/// one thread, and MuJoCo's GL objects belong to it.
pub(crate) struct GlContext {
    raw: NonNull<sys::olx_shim_gl>,
    info: GlInfo,
}

impl GlContext {
    /// Creates a context of one concrete backend and makes it current.
    fn create(backend: Backend, width: u32, height: u32) -> Result<GlContext, String> {
        let mut msg = [0 as c_char; MSG_LEN];
        // SAFETY: the message buffer is MSG_LEN long; creation is serialized by LOAD_STATE's
        // lock, which every caller holds.
        let raw = unsafe {
            sys::olx_shim_gl_create(
                backend.shim_code(),
                width as c_int,
                height as c_int,
                msg.as_mut_ptr(),
                MSG_LEN as c_int,
            )
        };
        let raw = NonNull::new(raw).ok_or_else(|| message(&msg))?;
        // SAFETY: `raw` is a live context; the strings live as long as it.
        let info = unsafe {
            GlInfo {
                backend,
                platform: c_str(sys::olx_shim_gl_platform(raw.as_ptr())),
                renderer: c_str(sys::olx_shim_gl_renderer(raw.as_ptr())),
                version: c_str(sys::olx_shim_gl_version(raw.as_ptr())),
            }
        };
        Ok(GlContext { raw, info })
    }

    /// Makes this context current on the calling thread (cheap when it already is).
    pub(crate) fn make_current(&self) -> Result<(), RenderError> {
        let mut msg = [0 as c_char; MSG_LEN];
        // SAFETY: `raw` is live and owned by this thread (GlContext is !Send).
        let rc = unsafe {
            sys::olx_shim_gl_make_current(self.raw.as_ptr(), msg.as_mut_ptr(), MSG_LEN as c_int)
        };
        if rc == 0 {
            Ok(())
        } else {
            Err(RenderError::MakeCurrent {
                message: message(&msg),
            })
        }
    }

    /// The context's backend and strings.
    pub(crate) fn info(&self) -> &GlInfo {
        &self.info
    }
}

impl Drop for GlContext {
    fn drop(&mut self) {
        let _guard = LOAD_STATE.lock().unwrap_or_else(|e| e.into_inner());
        // SAFETY: `raw` came from olx_shim_gl_create and is destroyed exactly once, on the
        // thread that owns it; destruction is serialized by the lock.
        unsafe { sys::olx_shim_gl_destroy(self.raw.as_ptr()) };
    }
}

/// Creates a current GL context for `requested` and runs `make_mjr` (which must call
/// `mjr_makeContext`) with it, keeping the process-wide loading state right: the first
/// `make_mjr` decides the backend for the process, or poisons rendering for the process if it
/// fails. `width` x `height` sizes the OSMesa default buffer.
pub(crate) fn with_new_context<T>(
    requested: Backend,
    width: u32,
    height: u32,
    make_mjr: impl FnOnce(&GlContext) -> Result<T, RenderError>,
) -> Result<(GlContext, T), RenderError> {
    let requested = match requested {
        Backend::Auto => Backend::from_env()?.unwrap_or(Backend::Auto),
        b => b,
    };
    let mut state = LOAD_STATE.lock().unwrap_or_else(|e| e.into_inner());
    let candidates: Vec<Backend> = match (&*state, requested) {
        (LoadState::Failed(first), _) => {
            return Err(RenderError::GlLoadFailedEarlier {
                first: first.clone(),
            })
        }
        (LoadState::Loaded(active), Backend::Auto) => vec![*active],
        (LoadState::Loaded(active), b) if b != *active => {
            return Err(RenderError::BackendMismatch {
                requested: b,
                active: *active,
            })
        }
        (_, Backend::Auto) => vec![Backend::Egl, Backend::OsMesa],
        (_, b) => vec![b],
    };
    let mut failures = Vec::new();
    let mut gl = None;
    for backend in candidates {
        match GlContext::create(backend, width, height) {
            Ok(c) => {
                gl = Some(c);
                break;
            }
            Err(m) => failures.push(format!("{backend:?}: {m}")),
        }
    }
    let Some(gl) = gl else {
        return Err(RenderError::Context {
            message: failures.join("; "),
        });
    };
    let first_load = matches!(*state, LoadState::Unloaded);
    match make_mjr(&gl) {
        Ok(v) => {
            if first_load {
                *state = LoadState::Loaded(gl.info.backend);
            }
            Ok((gl, v))
        }
        Err(e) => {
            if first_load {
                *state = if is_gl_load_failure(&e) {
                    LoadState::Failed(e.to_string())
                } else {
                    // mjr_makeContext loads GL before anything else, so a later failure (e.g.
                    // an incomplete framebuffer) means glad succeeded with this backend.
                    LoadState::Loaded(gl.info.backend)
                };
            }
            // The context is destroyed after the lock is released (Drop takes it).
            drop(state);
            drop(gl);
            Err(e)
        }
    }
}

/// Whether a failed `mjr_makeContext` failed while MuJoCo loaded GL (which it caches).
fn is_gl_load_failure(e: &RenderError) -> bool {
    match e {
        RenderError::Mujoco { message, .. } => {
            message.contains("gladLoadGL") || message.contains("OpenGL platform library")
        }
        _ => false,
    }
}

/// The backend MuJoCo's GL functions were loaded from in this process, if any renderer was
/// made successfully.
pub fn active_backend() -> Option<Backend> {
    match &*LOAD_STATE.lock().unwrap_or_else(|e| e.into_inner()) {
        LoadState::Loaded(b) => Some(*b),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn olx_gl_values_parse_or_error_with_the_value() {
        assert_eq!(Backend::parse_env_value("egl").unwrap(), Some(Backend::Egl));
        assert_eq!(
            Backend::parse_env_value(" OSMesa ").unwrap(),
            Some(Backend::OsMesa)
        );
        assert_eq!(Backend::parse_env_value("").unwrap(), None);
        let err = Backend::parse_env_value("glx").unwrap_err();
        assert_eq!(
            err,
            RenderError::UnknownBackend {
                value: "glx".to_string()
            }
        );
        assert!(err.to_string().contains("OLX_GL=egl"));
    }
}
