//! Camera observations shared by the scenes: a [`CameraRig`] resolves the MJCF camera names of
//! an image-observation config once, publishes one image spec per camera and renders
//! [`CameraFrame`]s (RGB8, rows top-down) from a simulation state.
//!
//! Rendering needs the crate feature `render` (which enables `olx-core/render`). Without it a
//! rig cannot be built: [`CameraRig::new`] errors, so an env asked for images fails at
//! construction rather than at the first observation.
//!
//! # Threads and GL contexts
//! An OpenGL context is current on one thread at a time, so `olx_core::render::Renderer` is not
//! `Send`, while every [`olx_core::env::Env`] must be. A rig therefore holds no renderer: it
//! renders through a **per-thread** cache of renderers keyed by (model, image size), created
//! lazily on a thread's first frame. Envs stepped in parallel on worker threads (rayon, one env
//! per task) each render with their own thread's GL context; envs used one after another on the
//! same thread with the same model and image size share one renderer, which is sound because a
//! frame is a function of the state alone (the renderer's scene is rebuilt for every frame).
//! A cached renderer whose model is no longer used by anything else is dropped the next time
//! that thread creates a renderer, and all of a thread's renderers are dropped when it exits.

use olx_core::env::{ArraySpec, CameraFrame, EnvError};
use olx_core::mj::{self, CameraId, Data, Model};
use serde::{Deserialize, Serialize};

/// Which cameras an observation renders, and at what size: the `images` setting of every
/// scene. Every field has a serde default, so `images = {}` in a TOML config asks for the
/// scene's laptop preset, 96 × 96 from its default cameras.
///
/// ```
/// use olx_tasks::camera::ImageObsConfig;
///
/// let preset = ImageObsConfig::default();
/// assert_eq!(preset.resolved_cameras(&["front", "wrist"]), ["front", "wrist"]);
/// let one = ImageObsConfig::new(64, 48, &["wrist"]);
/// assert_eq!(one.resolved_cameras(&["front", "wrist"]), ["wrist"]);
/// ```
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct ImageObsConfig {
    /// Image width in pixels (at most the model's offscreen width, 640 in olx's scenes).
    pub width: u32,
    /// Image height in pixels (at most the model's offscreen height, 480).
    pub height: u32,
    /// MJCF camera names, in the order of `Observation::images`; empty (the default): the
    /// scene's default cameras (each scene's docs list them).
    pub cameras: Vec<String>,
}

impl Default for ImageObsConfig {
    /// The laptop preset: 96 × 96 from the scene's default cameras.
    fn default() -> Self {
        Self {
            width: 96,
            height: 96,
            cameras: Vec::new(),
        }
    }
}

impl ImageObsConfig {
    /// `width` × `height` images from `cameras` (MJCF names, in observation order).
    pub fn new(width: u32, height: u32, cameras: &[&str]) -> Self {
        Self {
            width,
            height,
            cameras: cameras.iter().map(|c| c.to_string()).collect(),
        }
    }

    /// The cameras to render: `cameras`, or `defaults` when it is empty.
    pub fn resolved_cameras(&self, defaults: &[&str]) -> Vec<String> {
        if self.cameras.is_empty() {
            defaults.iter().map(|c| c.to_string()).collect()
        } else {
            self.cameras.clone()
        }
    }
}

/// Name of the observation spec of `camera`'s images: `"<camera>_image"`.
pub fn image_spec_name(camera: &str) -> String {
    format!("{camera}_image")
}

/// The cameras of an image observation, resolved against one model, and their image size.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraRig {
    width: u32,
    height: u32,
    cameras: Vec<(String, CameraId)>,
    model_uid: u64,
}

/// The names of all cameras of `model`, in model order, comma-separated.
fn camera_names(model: &Model) -> String {
    let names: Vec<&str> = (0..model.ncam())
        .filter_map(|i| model.id_at::<CameraId>(i).ok())
        .filter_map(|id| model.name_of(id).ok())
        .collect();
    if names.is_empty() {
        "none".into()
    } else {
        names.join(", ")
    }
}

impl CameraRig {
    /// [`CameraRig::new`] for an image config, its empty camera list meaning
    /// `default_cameras`. Errors as [`CameraRig::new`].
    pub fn from_config(
        what: &str,
        model: &Model,
        config: &ImageObsConfig,
        default_cameras: &[&str],
    ) -> Result<Self, EnvError> {
        let cameras = config.resolved_cameras(default_cameras);
        Self::new(what, model, config.width, config.height, &cameras)
    }

    /// Resolves `cameras` (MJCF camera names, in observation order) of `model` for
    /// `width` x `height` images (pixels).
    ///
    /// Errors with [`EnvError::InvalidSpec`] (named `what`, e.g. `"PushTConfig.images"`) when
    /// the crate was built without the `render` feature, when `cameras` is empty or repeats a
    /// name, when a camera is unknown (the message lists the model's cameras), when a side is
    /// zero, or when the size exceeds the model's offscreen buffer
    /// (`<visual><global offwidth offheight>`).
    pub fn new(
        what: &str,
        model: &Model,
        width: u32,
        height: u32,
        cameras: &[String],
    ) -> Result<Self, EnvError> {
        let bad = |reason: String| EnvError::InvalidSpec {
            name: what.to_string(),
            reason,
        };
        if !cfg!(feature = "render") {
            return Err(bad(format!(
                "image observations ({} camera(s) at {width}x{height}) need olx-tasks' `render` \
                 feature (enable it, or the `render` feature of the olx crate)",
                cameras.len()
            )));
        }
        if cameras.is_empty() {
            return Err(bad(format!(
                "the camera list is empty; the model has cameras: {}",
                camera_names(model)
            )));
        }
        if width == 0 || height == 0 {
            return Err(bad(format!(
                "image size {width}x{height}: both sides must be positive"
            )));
        }
        let (ow, oh) = (model.offwidth(), model.offheight());
        if width as usize > ow || height as usize > oh {
            return Err(bad(format!(
                "image size {width}x{height} exceeds the model's offscreen buffer {ow}x{oh} \
                 (<visual><global offwidth offheight> in the MJCF)"
            )));
        }
        let mut resolved: Vec<(String, CameraId)> = Vec::with_capacity(cameras.len());
        for name in cameras {
            if resolved.iter().any(|(n, _)| n == name) {
                return Err(bad(format!("camera {name:?} is listed twice")));
            }
            let id = model.camera(name).map_err(|_| {
                bad(format!(
                    "unknown camera {name:?}; the model has cameras: {}",
                    camera_names(model)
                ))
            })?;
            resolved.push((name.clone(), id));
        }
        Ok(Self {
            width,
            height,
            cameras: resolved,
            model_uid: model.uid(),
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

    /// Camera names, in observation order.
    pub fn camera_names(&self) -> Vec<&str> {
        self.cameras.iter().map(|(n, _)| n.as_str()).collect()
    }

    /// One spec per camera, in order: named [`image_spec_name`], shape `[height, width, 3]`,
    /// bounds `0..=255` (RGB8).
    pub fn specs(&self) -> Vec<ArraySpec> {
        let n = self.height as usize * self.width as usize * 3;
        self.cameras
            .iter()
            .map(|(name, _)| ArraySpec {
                name: image_spec_name(name),
                shape: vec![self.height as usize, self.width as usize, 3],
                low: vec![0.0; n],
                high: vec![255.0; n],
            })
            .collect()
    }

    /// Renders every camera from `data`'s current state (call after `forward` or a step), in
    /// order, with this thread's cached renderer (created on first use; see the module docs).
    ///
    /// Errors with [`EnvError::Physics`]: [`mj::Error::ForeignId`] when `data` belongs to
    /// another model than the rig's, [`mj::Error::InvalidArgument`] naming the camera when GL
    /// context creation or rendering fails (the message carries the renderer's error).
    pub fn render(&self, data: &Data) -> Result<Vec<CameraFrame>, EnvError> {
        let model = data.model();
        if model.uid() != self.model_uid {
            return Err(EnvError::Physics(mj::Error::ForeignId {
                kind: mj::ObjKind::Camera,
                index: self.cameras.first().map_or(0, |(_, id)| id.index()),
                id_model: self.model_uid,
                model: model.uid(),
            }));
        }
        render_frames(self, data)
    }
}

#[cfg(feature = "render")]
fn render_frames(rig: &CameraRig, data: &Data) -> Result<Vec<CameraFrame>, EnvError> {
    cache::with_renderer(data.model(), rig.width, rig.height, |renderer| {
        rig.cameras
            .iter()
            .map(|(name, id)| {
                let img = renderer
                    .render_rgb(data, *id)
                    .map_err(|e| render_error(name, e))?;
                Ok(CameraFrame {
                    camera: name.clone(),
                    width: img.width(),
                    height: img.height(),
                    rgb: img.into_raw(),
                })
            })
            .collect()
    })
    .map_err(|e| render_error(&rig.camera_names().join(", "), e))?
}

#[cfg(not(feature = "render"))]
fn render_frames(rig: &CameraRig, _data: &Data) -> Result<Vec<CameraFrame>, EnvError> {
    // Unreachable in practice: `CameraRig::new` refuses to build a rig without the feature.
    Err(EnvError::Physics(mj::Error::InvalidArgument(format!(
        "rendering cameras {:?} needs olx-tasks' `render` feature",
        rig.camera_names()
    ))))
}

#[cfg(feature = "render")]
fn render_error(camera: &str, e: olx_core::render::RenderError) -> EnvError {
    EnvError::Physics(mj::Error::InvalidArgument(format!(
        "rendering camera {camera:?} failed: {e}"
    )))
}

#[cfg(feature = "render")]
mod cache {
    //! The per-thread renderer cache (see the module docs of `camera`).

    use olx_core::mj::Model;
    use olx_core::render::{RenderError, Renderer};
    use std::cell::RefCell;
    use std::sync::Arc;

    thread_local! {
        static RENDERERS: RefCell<Vec<Renderer>> = const { RefCell::new(Vec::new()) };
    }

    /// Runs `f` with this thread's renderer for `model` at `width` x `height`, creating it
    /// first if needed. Errors with the renderer's creation error.
    pub(super) fn with_renderer<R>(
        model: &Arc<Model>,
        width: u32,
        height: u32,
        f: impl FnOnce(&mut Renderer) -> R,
    ) -> Result<R, RenderError> {
        RENDERERS.with(|cell| {
            let mut list = cell.borrow_mut();
            let found = list.iter().position(|r| {
                r.model().uid() == model.uid() && r.width() == width && r.height() == height
            });
            let index = match found {
                Some(i) => i,
                None => {
                    // A renderer holding the only reference to its model can never be asked
                    // for again (a new model gets a new uid): free its GL context now.
                    list.retain(|r| Arc::strong_count(r.model()) > 1);
                    list.push(Renderer::new(model, width, height)?);
                    list.len() - 1
                }
            };
            Ok(f(&mut list[index]))
        })
    }

    /// Number of renderers cached on this thread (for tests).
    #[cfg(test)]
    pub(super) fn cached() -> usize {
        RENDERERS.with(|cell| cell.borrow().len())
    }
}

#[cfg(all(test, feature = "render"))]
mod tests {
    use super::*;
    use std::sync::Arc;

    const XML: &str = r#"<mujoco>
      <visual><global offwidth="64" offheight="64"/></visual>
      <worldbody>
        <light pos="0 0 2" dir="0 0 -1" directional="true"/>
        <geom type="plane" size="1 1 0.01" rgba="0.8 0.8 0.8 1"/>
        <body name="ball" pos="0 0 0.1">
          <joint name="x" type="slide" axis="1 0 0"/>
          <geom type="sphere" size="0.1" rgba="1 0 0 1"/>
        </body>
        <camera name="top" pos="0 0 1.5" xyaxes="1 0 0 0 1 0"/>
        <camera name="side" pos="0 -1.5 0.3" xyaxes="1 0 0 0 0 1"/>
      </worldbody>
    </mujoco>"#;

    fn model() -> Arc<Model> {
        Arc::new(Model::from_xml_str(XML, None).unwrap())
    }

    #[test]
    fn rig_validates_names_and_sizes() {
        let m = model();
        let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let err = CameraRig::new("cfg", &m, 32, 32, &names(&["top", "nope"])).unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("\"nope\"") && msg.contains("top, side"),
            "{msg}"
        );
        assert!(CameraRig::new("cfg", &m, 32, 32, &[]).is_err());
        assert!(CameraRig::new("cfg", &m, 32, 32, &names(&["top", "top"])).is_err());
        assert!(CameraRig::new("cfg", &m, 0, 32, &names(&["top"])).is_err());
        let big = CameraRig::new("cfg", &m, 65, 32, &names(&["top"])).unwrap_err();
        assert!(big.to_string().contains("64x64"), "{big}");
        let rig = CameraRig::new("cfg", &m, 16, 8, &names(&["side", "top"])).unwrap();
        assert_eq!(rig.camera_names(), vec!["side", "top"]);
        let specs = rig.specs();
        assert_eq!(specs[0].name, "side_image");
        assert_eq!(specs[1].shape, vec![8, 16, 3]);
        assert_eq!(specs[1].len(), 8 * 16 * 3);
    }

    #[test]
    fn renderers_are_cached_per_model_and_freed_with_it() {
        let names = vec!["top".to_string()];
        let m1 = model();
        let d1 = Data::new(&m1).unwrap();
        let rig1 = CameraRig::new("cfg", &m1, 16, 16, &names).unwrap();
        let before = cache::cached();
        let a = rig1.render(&d1).unwrap();
        let b = rig1.render(&d1).unwrap();
        assert_eq!(a, b);
        assert_eq!(cache::cached(), before + 1);
        // A rig of another model refuses the first model's data.
        let m2 = model();
        let rig2 = CameraRig::new("cfg", &m2, 16, 16, &names).unwrap();
        assert!(rig2.render(&d1).is_err());
        // Once the first model is gone, making the second renderer frees the first one.
        drop((d1, rig1, m1));
        let d2 = Data::new(&m2).unwrap();
        rig2.render(&d2).unwrap();
        assert_eq!(cache::cached(), before + 1);
    }
}
