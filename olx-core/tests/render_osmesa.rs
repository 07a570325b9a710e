//! Offscreen rendering through OSMesa. Its own test binary: MuJoCo loads GL once per
//! process, so one backend per process (and EGL must not shadow OSMesa here).
#![cfg(feature = "render")]

mod render_common;

use olx_core::render::{active_backend, Backend, FreeCamera, RenderError, RenderOptions, Renderer};
use render_common as common;

const B: Backend = Backend::OsMesa;

#[test]
fn osmesa_frame_is_not_uniform() {
    common::check_non_uniform(B);
    let (model, _data) = common::scene();
    let r = common::renderer(&model, B, 16, 16);
    assert!(r.gl_info().platform.contains("OSMesa"), "{:?}", r.gl_info());
}

#[test]
fn osmesa_rows_are_top_down() {
    common::check_rows_top_down(B);
}

#[test]
fn osmesa_camera_change_changes_pixels() {
    common::check_camera_changes_pixels(B);
}

#[test]
fn osmesa_scene_change_changes_pixels() {
    common::check_scene_change_changes_pixels(B);
}

#[test]
fn osmesa_depth_matches_mj_ray() {
    common::check_depth_matches_ray(B);
}

#[test]
fn osmesa_size_above_offscreen_buffer_is_error() {
    common::check_size_above_offscreen_is_error(B);
}

#[test]
fn osmesa_then_egl_is_backend_mismatch() {
    let (model, data) = common::scene();
    let mut r = common::renderer(&model, B, 32, 32);
    r.render_rgb(&data, FreeCamera::default()).unwrap();
    assert_eq!(active_backend(), Some(Backend::OsMesa));
    let options = RenderOptions {
        backend: Backend::Egl,
        ..RenderOptions::default()
    };
    let err = Renderer::with_options(&model, 32, 32, options).unwrap_err();
    assert!(
        matches!(
            err,
            RenderError::BackendMismatch {
                requested: Backend::Egl,
                active: Backend::OsMesa
            }
        ),
        "{err}"
    );
}
