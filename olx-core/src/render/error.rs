//! Errors of the rendering layer.

use std::path::PathBuf;

use super::gl::Backend;

/// Everything that can go wrong while creating a renderer, rendering a frame or writing an
/// image. Every variant carries the offending values.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RenderError {
    /// Width or height is zero or too large for an OpenGL viewport.
    #[error("invalid image size {width}x{height}: both sides must be between 1 and 16384 pixels")]
    InvalidSize {
        /// Requested width (pixels).
        width: u32,
        /// Requested height (pixels).
        height: u32,
    },
    /// The requested image does not fit MuJoCo's offscreen framebuffer, whose size the model
    /// fixes (default 640x480).
    #[error(
        "requested image {width}x{height} exceeds the model's offscreen buffer \
         {offwidth}x{offheight}; raise it in the MJCF with \
         <visual><global offwidth=\"{width}\" offheight=\"{height}\"/> (or larger)"
    )]
    ExceedsOffscreenBuffer {
        /// Requested width (pixels).
        width: u32,
        /// Requested height (pixels).
        height: u32,
        /// The model's `<visual><global offwidth>`.
        offwidth: i32,
        /// The model's `<visual><global offheight>`.
        offheight: i32,
    },
    /// The `OLX_GL` environment variable holds something other than `egl` or `osmesa`.
    #[error("OLX_GL={value:?} is not a GL backend; use OLX_GL=egl or OLX_GL=osmesa (or unset it)")]
    UnknownBackend {
        /// The variable's value.
        value: String,
    },
    /// No OpenGL context could be created with the backend(s) tried.
    #[error("cannot create an offscreen OpenGL context: {message}")]
    Context {
        /// The backend(s) tried and why each failed.
        message: String,
    },
    /// MuJoCo's GL loader (glad) failed earlier in this process. It caches that failure, so no
    /// renderer can be made in this process any more.
    #[error(
        "OpenGL loading failed earlier in this process and MuJoCo caches the failure; restart the \
         process to render (first failure: {first})"
    )]
    GlLoadFailedEarlier {
        /// The first failure's message.
        first: String,
    },
    /// MuJoCo resolved its GL functions through another backend in this process; all renderers
    /// of a process must share one backend.
    #[error(
        "GL backend {requested:?} requested, but this process already renders with {active:?} \
         (MuJoCo loads GL once per process); use Backend::Auto or run a separate process"
    )]
    BackendMismatch {
        /// The backend asked for.
        requested: Backend,
        /// The backend this process uses.
        active: Backend,
    },
    /// MuJoCo raised `mju_error` in a rendering call (caught; the process goes on).
    #[error("MuJoCo error in {call}: {message}")]
    Mujoco {
        /// The MuJoCo call, e.g. `mjr_makeContext`.
        call: &'static str,
        /// MuJoCo's message.
        message: String,
    },
    /// The renderer's GL context could not be made current on this thread.
    #[error("cannot make the renderer's GL context current: {message}")]
    MakeCurrent {
        /// The platform's reason.
        message: String,
    },
    /// A `Data` of another model was passed to a renderer.
    #[error("the simulation belongs to model #{data_model}, but the renderer was built for model #{renderer_model}")]
    ForeignData {
        /// Unique id of the simulation's model.
        data_model: u64,
        /// Unique id of the renderer's model.
        renderer_model: u64,
    },
    /// The simulation hit a MuJoCo error earlier and must be reset before it is rendered.
    #[error(
        "the simulation needs reset() after an earlier MuJoCo error before it can be rendered"
    )]
    DataNeedsReset,
    /// A camera id that does not belong to the renderer's model.
    #[error("camera id {index} was made for model #{id_model}, but the renderer was built for model #{renderer_model}")]
    ForeignCamera {
        /// The camera index.
        index: usize,
        /// Unique id of the model the id came from.
        id_model: u64,
        /// Unique id of the renderer's model.
        renderer_model: u64,
    },
    /// A free camera with a non-finite coordinate or a non-positive distance.
    #[error("invalid free camera: {field} = {value} (lookat/azimuth/elevation must be finite, distance > 0)")]
    InvalidCamera {
        /// The bad field (`lookat[1]`, `distance`, ...).
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// Pixel buffer and dimensions disagree.
    #[error("image data has {len} values, but a {width}x{height} image with {channels} channel(s) needs {expected}")]
    ImageDataLength {
        /// Image width (pixels).
        width: u32,
        /// Image height (pixels).
        height: u32,
        /// Values per pixel.
        channels: usize,
        /// Values required.
        expected: usize,
        /// Values given.
        len: usize,
    },
    /// Writing an image file failed; nothing was left at `path`.
    #[error("cannot write image {path}: {message}")]
    Write {
        /// The destination.
        path: PathBuf,
        /// The I/O or encoder error.
        message: String,
    },
}
