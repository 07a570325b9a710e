//! Offscreen rendering through EGL (Mesa surfaceless on CPU, an EGL device on a GPU machine).
//! Its own test binary: MuJoCo loads GL once per process, so one backend per process.
#![cfg(feature = "render")]

mod render_common;

use olx_core::render::{active_backend, Backend, FreeCamera, RenderError, RenderOptions, Renderer};
use render_common as common;

const B: Backend = Backend::Egl;

#[test]
fn egl_frame_is_not_uniform() {
    common::check_non_uniform(B);
}

#[test]
fn egl_rows_are_top_down() {
    common::check_rows_top_down(B);
}

#[test]
fn egl_camera_change_changes_pixels() {
    common::check_camera_changes_pixels(B);
}

#[test]
fn egl_scene_change_changes_pixels() {
    common::check_scene_change_changes_pixels(B);
}

#[test]
fn egl_depth_matches_mj_ray() {
    common::check_depth_matches_ray(B);
}

#[test]
fn egl_size_above_offscreen_buffer_is_error() {
    common::check_size_above_offscreen_is_error(B);
}

/// Once EGL renders in this process, asking for OSMesa is a clear error (not a broken
/// context), and Auto follows the active backend.
#[test]
fn egl_then_osmesa_is_backend_mismatch() {
    let (model, data) = common::scene();
    let mut r = common::renderer(&model, B, 32, 32);
    r.render_rgb(&data, FreeCamera::default()).unwrap();
    assert_eq!(active_backend(), Some(Backend::Egl));
    let options = RenderOptions {
        backend: Backend::OsMesa,
        ..RenderOptions::default()
    };
    let err = Renderer::with_options(&model, 32, 32, options).unwrap_err();
    assert!(
        matches!(
            err,
            RenderError::BackendMismatch {
                requested: Backend::OsMesa,
                active: Backend::Egl
            }
        ),
        "{err}"
    );
    // OLX_GL is not set in the test environment; Auto reuses EGL.
    if std::env::var_os("OLX_GL").is_none() {
        let auto = Renderer::new(&model, 32, 32).unwrap();
        assert_eq!(auto.gl_info().backend, Backend::Egl);
    }
}

/// A MuJoCo error inside mjr_makeContext (an offscreen buffer larger than GL allows) comes
/// back as an error; the process survives and other renderers keep working.
#[test]
fn egl_mujoco_render_error_is_an_err_not_an_exit() {
    let xml = std::fs::read_to_string(common::SCENE).unwrap().replace(
        r#"offwidth="320" offheight="240""#,
        r#"offwidth="40000" offheight="32""#,
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("huge_offscreen.xml");
    std::fs::write(&path, xml).unwrap();
    let model = std::sync::Arc::new(olx_core::mj::Model::from_xml_path(&path).unwrap());
    let err = common::renderer_result(&model, B, 32, 32).unwrap_err();
    assert!(
        matches!(
            err,
            RenderError::Mujoco {
                call: "mjr_makeContext",
                ..
            }
        ),
        "expected a MuJoCo error from mjr_makeContext, got {err}"
    );
    // Rendering still works in this process.
    let (model, data) = common::scene();
    let mut r = common::renderer(&model, B, 32, 32);
    let img = r.render_rgb(&data, model.camera("front").unwrap()).unwrap();
    assert!(common::distinct_colors(&img) > 10);
}

/// Several renderers on one thread each use their own context; two threads render at once.
#[test]
fn egl_renderers_on_one_and_two_threads() {
    let (model, data) = common::scene();
    let cam = model.camera("front").unwrap();
    let mut a = common::renderer(&model, B, 48, 48);
    let mut b = common::renderer(&model, B, 32, 32);
    let ia = a.render_rgb(&data, cam).unwrap();
    let ib = b.render_rgb(&data, cam).unwrap();
    let ia2 = a.render_rgb(&data, cam).unwrap();
    assert_eq!(ia, ia2, "interleaving renderers changed a frame");
    assert_eq!((ib.width(), ib.height()), (32, 32));
    let handle = std::thread::spawn(|| {
        let (model, data) = common::scene();
        let mut r = common::renderer(&model, B, 48, 48);
        r.render_rgb(&data, model.camera("front").unwrap()).unwrap()
    });
    let other = handle.join().unwrap();
    // Same scene, same state, same size, same backend: the same picture.
    assert_eq!(common::changed_pixels(&ia, &other), 0);
}

/// A rendered frame survives a PNG round trip.
#[test]
fn egl_frame_saves_as_png() {
    let (model, data) = common::scene();
    let mut r = common::renderer(&model, B, 40, 30);
    let img = r.render_rgb(&data, model.camera("front").unwrap()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("frame.png");
    img.save_png(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    assert!(bytes.len() > 100);
}
