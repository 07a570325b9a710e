//! `Renderer`: MuJoCo's abstract scene (`mjvScene`) plus an OpenGL context (`mjrContext`) for
//! one model, rendering RGB and depth frames offscreen.

use std::ffi::CStr;
use std::os::raw::{c_char, c_int};
use std::sync::Arc;

use mujoco_sys as sys;

use crate::mj::{Data, Model, ObjectId};

use super::camera::Camera;
use super::error::RenderError;
use super::gl::{self, Backend, GlContext, GlInfo, MSG_LEN};
use super::image::{DepthImage, RgbImage};

/// Status bits of the guarded shim calls (`shim.h`).
const STATUS_ERROR: c_int = 1;
const STATUS_WARNED: c_int = 2;

/// Largest side accepted for an image (pixels); far above any offscreen buffer in practice.
const MAX_SIDE: u32 = 16384;

/// How a [`Renderer`] is set up. `Default` is what training pipelines want: cheap frames.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RenderOptions {
    /// OpenGL platform (see [`Backend`]); default [`Backend::Auto`].
    pub backend: Backend,
    /// Render shadows (`mjRND_SHADOW`). Default `false`: shadows cost 3–10× on llvmpipe.
    pub shadows: bool,
    /// Keep multisample anti-aliasing as the model's `<quality offsamples>` sets it (MuJoCo's
    /// default is 4). Default `false`: the offscreen buffer is created without MSAA.
    pub msaa: bool,
    /// Render reflective materials with reflections (`mjRND_REFLECTION`, MuJoCo's default on).
    pub reflections: bool,
    /// Capacity of the abstract scene in geoms; `None` means `ngeom + 500` (at least 1000).
    pub max_geom: Option<usize>,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            backend: Backend::Auto,
            shadows: false,
            msaa: false,
            reflections: true,
            max_geom: None,
        }
    }
}

/// Offscreen renderer of one model at one image size.
///
/// Owns an OpenGL context, so it is neither `Send` nor `Sync`: create it on the thread that
/// renders (one per worker thread; each has its own context). Several renderers may live on
/// one thread; each makes its own context current before drawing. All renderers of a process
/// use the same GL backend, because MuJoCo loads GL functions once per process.
///
/// Frames come out with rows top-down; depth is linear, in meters.
pub struct Renderer {
    model: Arc<Model>,
    width: u32,
    height: u32,
    scene: Box<sys::mjvScene>,
    context: Box<sys::mjrContext>,
    option: Box<sys::mjvOption>,
    rgb_bottom_up: Vec<u8>,
    depth_bottom_up: Vec<f32>,
    warnings: Vec<String>,
    near: f64,
    far: f64,
    // Declared last: dropped after the MuJoCo resources (see Drop), and makes Renderer !Send.
    gl: GlContext,
}

impl std::fmt::Debug for Renderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Renderer")
            .field("model", &self.model.uid())
            .field("width", &self.width)
            .field("height", &self.height)
            .field("gl", self.gl.info())
            .finish()
    }
}

fn take_message(buf: &[c_char]) -> String {
    gl::message(buf)
}

/// Moves the MuJoCo warnings waiting in this thread's shim list into `out`.
fn drain_warnings(out: &mut Vec<String>) {
    // SAFETY: the shim's warning list is thread-local; each pointer stays valid until the
    // clear below and points at a NUL-terminated string.
    unsafe {
        for i in 0..sys::olx_shim_warning_count() {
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

impl Renderer {
    /// A renderer with [`RenderOptions::default`] (no shadows, no MSAA, backend from `OLX_GL`
    /// or automatic) for `width` x `height` images.
    ///
    /// Errors: see [`Renderer::with_options`].
    pub fn new(model: &Arc<Model>, width: u32, height: u32) -> Result<Renderer, RenderError> {
        Renderer::with_options(model, width, height, RenderOptions::default())
    }

    /// A renderer for `width` x `height` images of `model`.
    ///
    /// Errors:
    /// - [`RenderError::InvalidSize`] for a zero side;
    /// - [`RenderError::ExceedsOffscreenBuffer`] when the size exceeds the model's
    ///   `<visual><global offwidth offheight>` (names the attribute values to set);
    /// - [`RenderError::UnknownBackend`] for a bad `OLX_GL`;
    /// - [`RenderError::Context`] when no GL context can be created (names the packages);
    /// - [`RenderError::BackendMismatch`] when another backend already renders in this process;
    /// - [`RenderError::GlLoadFailedEarlier`] after a failed first GL load in this process;
    /// - [`RenderError::Mujoco`] when `mjv_makeScene` / `mjr_makeContext` fail.
    pub fn with_options(
        model: &Arc<Model>,
        width: u32,
        height: u32,
        options: RenderOptions,
    ) -> Result<Renderer, RenderError> {
        if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
            return Err(RenderError::InvalidSize { width, height });
        }
        let (offwidth, offheight) = (model.offwidth(), model.offheight());
        if width as usize > offwidth || height as usize > offheight {
            return Err(RenderError::ExceedsOffscreenBuffer {
                width,
                height,
                offwidth: offwidth as i32,
                offheight: offheight as i32,
            });
        }
        let m = model.as_raw();
        let max_geom = options
            .max_geom
            .unwrap_or_else(|| (model.ngeom() + 500).max(1000))
            .min(i32::MAX as usize) as c_int;

        let mut scene: Box<sys::mjvScene> = Box::default();
        let mut context: Box<sys::mjrContext> = Box::default();
        let mut option: Box<sys::mjvOption> = Box::default();
        let mut warnings = Vec::new();
        let mut msg = vec![0 as c_char; MSG_LEN];
        // SAFETY: the default* functions only fill the structs; m is a live model.
        unsafe {
            sys::mjv_defaultScene(scene.as_mut());
            sys::mjv_defaultOption(option.as_mut());
            sys::mjr_defaultContext(context.as_mut());
        }
        // SAFETY: scene is a default-initialized mjvScene; the call is guarded by the shim.
        let rc = unsafe {
            sys::olx_shim_mjv_make_scene(
                m,
                scene.as_mut(),
                max_geom,
                msg.as_mut_ptr(),
                MSG_LEN as c_int,
            )
        };
        if rc & STATUS_WARNED != 0 {
            drain_warnings(&mut warnings);
        }
        if rc & STATUS_ERROR != 0 {
            // SAFETY: freeing a (partially) made scene is what mjv_freeScene is for; it only
            // frees buffers that were allocated.
            unsafe { sys::mjv_freeScene(scene.as_mut()) };
            return Err(RenderError::Mujoco {
                call: "mjv_makeScene",
                message: take_message(&msg),
            });
        }
        scene.flags[sys::mjtRndFlag__mjRND_SHADOW as usize] = options.shadows as u8;
        scene.flags[sys::mjtRndFlag__mjRND_REFLECTION as usize] = options.reflections as u8;

        let offsamples: c_int = if options.msaa { -1 } else { 0 };
        let made = gl::with_new_context(options.backend, width, height, |_gl| {
            // SAFETY: the new GL context is current on this thread (with_new_context made it
            // so); context is default-initialized; the call is guarded by the shim.
            let rc = unsafe {
                sys::olx_shim_mjr_make_context(
                    m,
                    context.as_mut(),
                    sys::mjtFontScale__mjFONTSCALE_100 as c_int,
                    offsamples,
                    msg.as_mut_ptr(),
                    MSG_LEN as c_int,
                )
            };
            if rc & STATUS_WARNED != 0 {
                drain_warnings(&mut warnings);
            }
            if rc & STATUS_ERROR != 0 {
                // No mjr_freeContext: after a failed GL load MuJoCo's GL pointers may be null.
                // Destroying the GL context releases whatever was created.
                return Err(RenderError::Mujoco {
                    call: "mjr_makeContext",
                    message: take_message(&msg),
                });
            }
            Ok(())
        });
        let gl = match made {
            Ok((gl, ())) => gl,
            Err(e) => {
                // SAFETY: the scene was made above and is freed once.
                unsafe { sys::mjv_freeScene(scene.as_mut()) };
                return Err(e);
            }
        };
        // SAFETY: plain field reads of a live, never-mutated model.
        let (znear, zfar, extent) =
            unsafe { ((*m).vis.map.znear, (*m).vis.map.zfar, (*m).stat.extent) };
        let n = width as usize * height as usize;
        Ok(Renderer {
            model: Arc::clone(model),
            width,
            height,
            scene,
            context,
            option,
            rgb_bottom_up: vec![0; n * 3],
            depth_bottom_up: vec![0.0; n],
            warnings,
            near: znear as f64 * extent,
            far: zfar as f64 * extent,
            gl,
        })
    }

    /// Image width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Image height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The model this renderer draws.
    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }

    /// Backend, platform and GL strings of this renderer's context.
    pub fn gl_info(&self) -> &GlInfo {
        self.gl.info()
    }

    /// Near and far clipping distances (meters): `znear * extent` and `zfar * extent` of the
    /// model's `<visual><map>` and statistic. Depth is exact between them; background pixels
    /// read `far`.
    pub fn clip_planes(&self) -> (f64, f64) {
        (self.near, self.far)
    }

    /// MuJoCo warnings raised while making or using this renderer (e.g. a full scene);
    /// drained by the call.
    pub fn take_warnings(&mut self) -> Vec<String> {
        std::mem::take(&mut self.warnings)
    }

    /// Renders `data`'s current state from `camera` as an RGB image (rows top-down).
    ///
    /// Errors: [`RenderError::ForeignData`] / [`RenderError::ForeignCamera`] for a simulation
    /// or camera of another model, [`RenderError::InvalidCamera`] for a bad free camera,
    /// [`RenderError::Mujoco`] when MuJoCo fails, [`RenderError::MakeCurrent`].
    pub fn render_rgb(
        &mut self,
        data: &Data,
        camera: impl Into<Camera>,
    ) -> Result<RgbImage, RenderError> {
        self.draw(data, camera.into(), true, false)?;
        Ok(self.rgb_image())
    }

    /// Renders `data`'s current state from `camera` as a depth image in meters (planar depth
    /// along the viewing axis, rows top-down; background reads the far plane).
    ///
    /// Errors: as [`Renderer::render_rgb`].
    pub fn render_depth(
        &mut self,
        data: &Data,
        camera: impl Into<Camera>,
    ) -> Result<DepthImage, RenderError> {
        self.draw(data, camera.into(), false, true)?;
        Ok(self.depth_image())
    }

    /// Renders RGB and depth of the same frame in one pass.
    ///
    /// Errors: as [`Renderer::render_rgb`].
    pub fn render_rgbd(
        &mut self,
        data: &Data,
        camera: impl Into<Camera>,
    ) -> Result<(RgbImage, DepthImage), RenderError> {
        self.draw(data, camera.into(), true, true)?;
        Ok((self.rgb_image(), self.depth_image()))
    }

    fn mjv_camera(&self, camera: Camera) -> Result<sys::mjvCamera, RenderError> {
        let mut cam = sys::mjvCamera::default();
        // SAFETY: fills a plain struct.
        unsafe { sys::mjv_defaultCamera(&mut cam) };
        match camera {
            Camera::Fixed(id) => {
                if id.model_uid() != self.model.uid() {
                    return Err(RenderError::ForeignCamera {
                        index: id.index(),
                        id_model: id.model_uid(),
                        renderer_model: self.model.uid(),
                    });
                }
                // A CameraId of this model is always < ncam; checked again because the index
                // goes straight into MuJoCo's arrays.
                if id.index() >= self.model.ncam() {
                    return Err(RenderError::ForeignCamera {
                        index: id.index(),
                        id_model: id.model_uid(),
                        renderer_model: self.model.uid(),
                    });
                }
                cam.type_ = sys::mjtCamera__mjCAMERA_FIXED as c_int;
                cam.fixedcamid = id.index() as c_int;
            }
            Camera::Free(free) => {
                free.validate()?;
                cam.type_ = sys::mjtCamera__mjCAMERA_FREE as c_int;
                cam.lookat = free.lookat;
                cam.distance = free.distance;
                cam.azimuth = free.azimuth;
                cam.elevation = free.elevation;
            }
        }
        Ok(cam)
    }

    /// Updates the scene from `data`, renders and reads the requested buffers (bottom-up).
    fn draw(
        &mut self,
        data: &Data,
        camera: Camera,
        want_rgb: bool,
        want_depth: bool,
    ) -> Result<(), RenderError> {
        if data.model().uid() != self.model.uid() {
            return Err(RenderError::ForeignData {
                data_model: data.model().uid(),
                renderer_model: self.model.uid(),
            });
        }
        if data.needs_reset() {
            return Err(RenderError::DataNeedsReset);
        }
        let mut cam = self.mjv_camera(camera)?;
        self.gl.make_current()?;
        let mut msg = [0 as c_char; MSG_LEN];
        let rgb = if want_rgb {
            self.rgb_bottom_up.as_mut_ptr()
        } else {
            std::ptr::null_mut()
        };
        let depth = if want_depth {
            self.depth_bottom_up.as_mut_ptr()
        } else {
            std::ptr::null_mut()
        };
        // SAFETY: model, scene, option and context belong together and are live; this
        // renderer's GL context is current (above). The buffers hold width*height*3 bytes and
        // width*height floats. mjv_updateScene takes a mutable mjData but only reads the
        // state (it may use the scratch stack and restore it); Data is !Sync, so no other
        // thread can touch it meanwhile, and no Rust reference to that memory is in use.
        let rc = unsafe {
            sys::olx_shim_render_frame(
                self.model.as_raw(),
                data.as_raw() as *mut sys::mjData,
                self.option.as_ref(),
                &mut cam,
                self.scene.as_mut(),
                self.context.as_mut(),
                self.width as c_int,
                self.height as c_int,
                rgb,
                depth,
                msg.as_mut_ptr(),
                MSG_LEN as c_int,
            )
        };
        if rc & STATUS_WARNED != 0 {
            drain_warnings(&mut self.warnings);
        }
        if rc & STATUS_ERROR != 0 {
            return Err(RenderError::Mujoco {
                call: "mjv_updateScene/mjr_render/mjr_readPixels",
                message: take_message(&msg),
            });
        }
        Ok(())
    }

    fn rgb_image(&self) -> RgbImage {
        let row = self.width as usize * 3;
        let mut out = Vec::with_capacity(self.rgb_bottom_up.len());
        for src in self.rgb_bottom_up.chunks_exact(row).rev() {
            out.extend_from_slice(src);
        }
        RgbImage::new(self.width, self.height, out).expect("buffer sized width*height*3")
    }

    fn depth_image(&self) -> DepthImage {
        let row = self.width as usize;
        let (near, far) = (self.near, self.far);
        let mut out = Vec::with_capacity(self.depth_bottom_up.len());
        for src in self.depth_bottom_up.chunks_exact(row).rev() {
            out.extend(src.iter().map(|&z| linear_depth(z, near, far) as f32));
        }
        DepthImage::new(self.width, self.height, out).expect("buffer sized width*height")
    }
}

/// MuJoCo 2.2.2 depth-buffer value `z` in [0, 1] to meters, for clip planes `near`, `far`
/// (meters): `near / (1 − z·(1 − near/far))`. (3.x uses reverse-Z and another formula.)
pub fn linear_depth(z: f32, near: f64, far: f64) -> f64 {
    near / (1.0 - z as f64 * (1.0 - near / far))
}

impl Drop for Renderer {
    fn drop(&mut self) {
        // mjr_freeContext must run with this renderer's context current; if that fails the GL
        // objects are released with the context anyway, so only MuJoCo's bookkeeping is skipped.
        if self.gl.make_current().is_ok() {
            // SAFETY: the context was made by mjr_makeContext in this GL context, which is
            // current; freed once.
            unsafe { sys::mjr_freeContext(self.context.as_mut()) };
        }
        // SAFETY: the scene was made by mjv_makeScene; freed once.
        unsafe { sys::mjv_freeScene(self.scene.as_mut()) };
        // self.gl drops after this body, destroying the GL context.
    }
}

#[cfg(test)]
mod tests {
    use super::linear_depth;

    #[test]
    fn depth_formula_hits_the_clip_planes() {
        let (near, far) = (0.05, 20.0);
        assert!((linear_depth(0.0, near, far) - near).abs() < 1e-12);
        assert!((linear_depth(1.0, near, far) - far).abs() < 1e-9);
        // Inverse of the perspective depth map z = (1/near - 1/d) / (1/near - 1/far).
        let d: f64 = 1.7;
        let z = ((1.0 / near - 1.0 / d) / (1.0 / near - 1.0 / far)) as f32;
        assert!((linear_depth(z, near, far) - d).abs() < 1e-4);
    }
}
