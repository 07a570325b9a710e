//! Checks shared by the per-backend render tests (each backend runs in its own test binary,
//! because MuJoCo loads GL once per process).
#![allow(dead_code)] // each test binary uses a subset of these checks

use std::sync::Arc;

use olx_core::mj::{Data, Model, RayFilter};
use olx_core::render::{
    Backend, Camera, FreeCamera, RenderError, RenderOptions, Renderer, RgbImage,
};

/// The project's render test scene.
pub const SCENE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/render_test.xml");

/// Loads the test scene and settles it a little (0.2 s) so the bodies rest in view.
pub fn scene() -> (Arc<Model>, Data) {
    let model = Arc::new(Model::from_xml_path(SCENE).expect("load render_test.xml"));
    let mut data = Data::new(&model).expect("make data");
    for _ in 0..100 {
        data.step().expect("step");
    }
    (model, data)
}

/// A renderer of `backend` at `width` x `height` with default options.
pub fn renderer(model: &Arc<Model>, backend: Backend, width: u32, height: u32) -> Renderer {
    let options = RenderOptions {
        backend,
        ..RenderOptions::default()
    };
    Renderer::with_options(model, width, height, options).expect("make renderer")
}

/// Number of distinct RGB colors in an image.
pub fn distinct_colors(img: &RgbImage) -> usize {
    let mut colors: Vec<[u8; 3]> = img
        .as_bytes()
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    colors.sort_unstable();
    colors.dedup();
    colors.len()
}

/// Number of pixels whose color differs between two images of the same size.
pub fn changed_pixels(a: &RgbImage, b: &RgbImage) -> usize {
    assert_eq!((a.width(), a.height()), (b.width(), b.height()));
    a.as_bytes()
        .chunks_exact(3)
        .zip(b.as_bytes().chunks_exact(3))
        .filter(|(p, q)| p != q)
        .count()
}

/// A rendered frame is not uniform: many colors, several distinct regions.
pub fn check_non_uniform(backend: Backend) {
    let (model, data) = scene();
    let mut r = renderer(&model, backend, 96, 72);
    let img = r.render_rgb(&data, model.camera("front").unwrap()).unwrap();
    assert_eq!((img.width(), img.height()), (96, 72));
    assert_eq!(img.as_bytes().len(), 96 * 72 * 3);
    let n = distinct_colors(&img);
    assert!(n > 50, "only {n} distinct colors: the frame looks blank");
    // The top rows show sky, the bottom rows floor: rows must differ (catches a missing flip
    // only together with check_rows_top_down, but catches a constant image here).
    let top = img.pixel(48, 0).unwrap();
    let bottom = img.pixel(48, 71).unwrap();
    assert_ne!(top, bottom);
    assert_eq!(r.gl_info().backend, backend);
}

/// Row 0 is the top of the picture: with the oblique front camera the sky (bluish, bright)
/// is at the top and the floor at the bottom.
pub fn check_rows_top_down(backend: Backend) {
    let (model, data) = scene();
    let mut r = renderer(&model, backend, 64, 48);
    let img = r.render_rgb(&data, model.camera("front").unwrap()).unwrap();
    let [tr, tg, tb] = img.pixel(32, 0).unwrap();
    // Sky gradient of the scene: blue dominates at the top row.
    assert!(
        tb > tr && tb > tg,
        "top pixel {:?} is not sky",
        [tr, tg, tb]
    );
    let [br, bg, bb] = img.pixel(2, 47).unwrap();
    // Floor checker is gray (r ≈ g), unlike the sky.
    assert!(
        (br as i32 - bg as i32).abs() < 20,
        "bottom pixel {:?} is not floor",
        [br, bg, bb]
    );
}

/// Pixels change when the camera changes (fixed → other fixed, free azimuth).
pub fn check_camera_changes_pixels(backend: Backend) {
    let (model, data) = scene();
    let mut r = renderer(&model, backend, 64, 64);
    let front = r.render_rgb(&data, model.camera("front").unwrap()).unwrap();
    let top = r.render_rgb(&data, model.camera("top").unwrap()).unwrap();
    let n = changed_pixels(&front, &top);
    assert!(n > 64 * 64 / 4, "front vs top: only {n} pixels differ");
    let mut free = FreeCamera::overview(&model);
    let a = r.render_rgb(&data, free).unwrap();
    free.azimuth += 60.0;
    let b = r.render_rgb(&data, Camera::Free(free)).unwrap();
    let n = changed_pixels(&a, &b);
    assert!(
        n > 64 * 64 / 10,
        "free camera azimuth +60°: only {n} pixels differ"
    );
    // Same camera, same state: identical frame (rendering is deterministic).
    let again = r.render_rgb(&data, model.camera("front").unwrap()).unwrap();
    assert_eq!(changed_pixels(&front, &again), 0);
}

/// Pixels change when the scene changes: moving the red box changes the frame from "top".
pub fn check_scene_change_changes_pixels(backend: Backend) {
    let (model, mut data) = scene();
    let mut r = renderer(&model, backend, 64, 64);
    let cam = model.camera("top").unwrap();
    let before = r.render_rgb(&data, cam).unwrap();
    let joint = model.joint("box").unwrap();
    let mut q = data.joint_qpos(joint).unwrap().to_vec();
    q[0] += 0.3; // slide the box 30 cm along x
    data.set_joint_qpos(joint, &q).unwrap();
    data.forward().unwrap();
    let after = r.render_rgb(&data, cam).unwrap();
    let n = changed_pixels(&before, &after);
    assert!(n > 40, "moving the box changed only {n} pixels");
    // Red pixels (the box) moved: count red pixels left and right of the centre column.
    let red_right = |img: &RgbImage| {
        (0..img.height())
            .flat_map(|y| (img.width() / 2..img.width()).map(move |x| (x, y)))
            .filter(|&(x, y)| {
                let [r, g, b] = img.pixel(x, y).unwrap();
                r > 120 && r as i32 > 2 * g as i32 && r as i32 > 2 * b as i32
            })
            .count()
    };
    assert!(
        red_right(&after) > red_right(&before) + 10,
        "the box did not move right in the image ({} -> {} red pixels on the right)",
        red_right(&before),
        red_right(&after)
    );
}

/// Depth at the image centre (odd size: the centre pixel lies on the optical axis) matches
/// the distance `mj_ray` measures along the camera's viewing direction, within 1 mm.
pub fn check_depth_matches_ray(backend: Backend) {
    let (model, data) = scene();
    let mut r = renderer(&model, backend, 63, 63);
    for name in ["top", "front"] {
        let cam = model.camera(name).unwrap();
        let depth = r.render_depth(&data, cam).unwrap();
        let centre = depth.depth(31, 31).unwrap() as f64;
        // SAFETY: cam_xpos / cam_xmat hold 3 and 9 values per camera, and `cam` is a camera
        // of this model; the data is not mutated meanwhile.
        let (pos, dir) = unsafe {
            let d = &*data.as_raw();
            let i = cam.index();
            let p = std::slice::from_raw_parts(d.cam_xpos.add(3 * i), 3);
            let m = std::slice::from_raw_parts(d.cam_xmat.add(9 * i), 9);
            // The camera looks along its local −z axis: minus the third column of xmat.
            ([p[0], p[1], p[2]], [-m[2], -m[5], -m[8]])
        };
        let hit = data
            .ray(pos, dir, &RayFilter::default())
            .unwrap()
            .expect("the camera's axis hits the scene");
        assert!(
            (centre - hit.distance).abs() < 1e-3,
            "camera {name}: rendered depth {centre} m vs mj_ray {} m",
            hit.distance
        );
        // Depth must be linear meters, not the raw [0, 1] buffer.
        assert!(hit.distance > 0.5 && centre > 0.5);
        if name == "front" {
            // Rows top-down: the oblique camera sees far at the top, the near floor at the
            // bottom.
            let (top, bottom) = (depth.depth(31, 0).unwrap(), depth.depth(31, 62).unwrap());
            assert!(
                top > bottom + 0.5,
                "top row depth {top} m, bottom row {bottom} m"
            );
        }
    }
}

/// Sizes above `<visual><global offwidth offheight>` are a clear error naming the numbers.
pub fn check_size_above_offscreen_is_error(backend: Backend) {
    let (model, _data) = scene();
    let options = RenderOptions {
        backend,
        ..RenderOptions::default()
    };
    let err = Renderer::with_options(&model, 321, 240, options.clone()).unwrap_err();
    let text = err.to_string();
    assert!(
        text.contains("321x240") && text.contains("320x240"),
        "{text}"
    );
    assert!(text.contains("offwidth"), "{text}");
    let err = Renderer::with_options(&model, 100, 241, options.clone()).unwrap_err();
    assert!(err.to_string().contains("offheight"), "{err}");
    assert!(Renderer::with_options(&model, 0, 10, options.clone()).is_err());
    // The exact limit is fine.
    let mut r = Renderer::with_options(&model, 320, 240, options).unwrap();
    let (_m, data) = scene();
    // A simulation of another model is rejected.
    let err = r.render_rgb(&data, FreeCamera::default()).unwrap_err();
    assert!(matches!(err, RenderError::ForeignData { .. }), "{err}");
}

/// Like [`renderer`], returning the error.
pub fn renderer_result(
    model: &Arc<Model>,
    backend: Backend,
    width: u32,
    height: u32,
) -> Result<Renderer, RenderError> {
    let options = RenderOptions {
        backend,
        ..RenderOptions::default()
    };
    Renderer::with_options(model, width, height, options)
}
