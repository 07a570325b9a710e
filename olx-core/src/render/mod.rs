//! Offscreen rendering of MuJoCo scenes (feature `render`): RGB and linear depth images from
//! fixed or free cameras, without a window.
//!
//! - [`Renderer`]: one model, one image size, its own OpenGL context (not `Send`).
//! - [`Camera`] / [`FreeCamera`]: a camera of the MJCF or an orbiting one.
//! - [`RgbImage`] / [`DepthImage`]: rows top-down; depth in meters; PNG output.
//! - [`Backend`]: EGL (hardware device, else Mesa surfaceless, i.e. llvmpipe on CPU) or
//!   OSMesa, chosen by [`RenderOptions::backend`] or the `OLX_GL=egl|osmesa` variable.
//!
//! MuJoCo 2.2.2 loads its OpenGL functions once per process and caches the result: the first
//! renderer decides the backend for the whole process, and a failed first load cannot be
//! retried (later renderers fail with [`RenderError::GlLoadFailedEarlier`]). Rendering is
//! bounded by the model's offscreen buffer, `<visual><global offwidth offheight>` (default
//! 640x480). Shadows and multisampling are off by default because they dominate the cost on
//! CPU renderers; see [`RenderOptions`].
//!
//! ```no_run
//! use std::sync::Arc;
//! use olx_core::mj::{Data, Model};
//! use olx_core::render::{FreeCamera, Renderer};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let model = Arc::new(Model::from_xml_path("models/render_test.xml")?);
//! let mut data = Data::new(&model)?;
//! data.forward()?;
//! let mut renderer = Renderer::new(&model, 96, 96)?;
//! let rgb = renderer.render_rgb(&data, model.camera("front")?)?;
//! let depth = renderer.render_depth(&data, FreeCamera::overview(&model))?;
//! rgb.save_png("front.png")?;
//! println!("centre depth {} m", depth.depth(48, 48).unwrap_or(f32::NAN));
//! # Ok(())
//! # }
//! ```

mod camera;
mod error;
mod gl;
mod image;
mod renderer;

pub use camera::{Camera, FreeCamera};
pub use error::RenderError;
pub use gl::{active_backend, Backend, GlInfo};
pub use image::{DepthImage, RgbImage};
pub use renderer::{linear_depth, RenderOptions, Renderer};
