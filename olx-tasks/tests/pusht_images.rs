//! Push-T image observations: spec shapes, content, motion, determinism, threads, bad
//! configs, and the error without the `render` feature.

use olx_core::env::{Env, EnvError};
use olx_tasks::pusht::{ImageObsConfig, PushT, PushTConfig, Variant};

fn images(width: u32, height: u32, cameras: &[&str]) -> ImageObsConfig {
    ImageObsConfig {
        width,
        height,
        cameras: cameras.iter().map(|s| s.to_string()).collect(),
    }
}

#[cfg(not(feature = "render"))]
#[test]
fn images_without_the_render_feature_are_an_error() {
    let cfg = PushTConfig::m().with_images(ImageObsConfig::default());
    let err = PushT::with_model(cfg, olx_tasks::pusht::load_model().unwrap()).unwrap_err();
    match err {
        EnvError::InvalidSpec { name, reason } => {
            assert_eq!(name, "PushTConfig.images");
            assert!(reason.contains("`render` feature"), "{reason}");
        }
        other => panic!("expected InvalidSpec, got {other:?}"),
    }
}

#[test]
fn unknown_camera_is_rejected_at_construction() {
    let model = olx_tasks::pusht::load_model().unwrap();
    let cfg = PushTConfig::m().with_images(images(32, 32, &["overhead", "ceiling"]));
    let err = PushT::with_model(cfg, model.clone()).unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, EnvError::InvalidSpec { .. }), "{err:?}");
    if cfg!(feature = "render") {
        assert!(msg.contains("\"ceiling\""), "{msg}");
        for name in ["overhead", "front", "wrist"] {
            assert!(msg.contains(name), "{msg} should list {name}");
        }
    }
    let too_big = PushTConfig::m().with_images(images(641, 32, &["overhead"]));
    assert!(matches!(
        PushT::with_model(too_big, model),
        Err(EnvError::InvalidSpec { .. })
    ));
}

#[test]
fn state_only_config_has_no_images() {
    let mut env = PushT::new(Variant::M).unwrap();
    assert!(env.cameras().is_none());
    assert!(env
        .spec()
        .observation
        .iter()
        .all(|s| !s.name.ends_with("_image")));
    assert!(env.reset(0).unwrap().images.is_empty());
}

#[cfg(feature = "render")]
mod rendered {
    use super::*;
    use olx_core::env::{CameraFrame, Observation};

    fn env(variant: Variant, cfg: ImageObsConfig) -> PushT {
        PushT::with_model(
            PushTConfig::of(variant).with_images(cfg),
            olx_tasks::pusht::load_model().unwrap(),
        )
        .unwrap()
    }

    fn distinct_colours(f: &CameraFrame) -> usize {
        let mut px: Vec<[u8; 3]> = f.rgb.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        px.sort_unstable();
        px.dedup();
        px.len()
    }

    /// Pixels where green clearly dominates: only the goal marker is green in this scene.
    fn green_pixels(f: &CameraFrame) -> usize {
        f.rgb
            .chunks_exact(3)
            .filter(|c| c[1] as i32 > c[0] as i32 + 15 && c[1] as i32 > c[2] as i32 + 15)
            .count()
    }

    /// Asserts two observations are equal without printing whole images on failure.
    fn assert_same(a: &Observation, b: &Observation, what: &str) {
        assert_eq!(a.proprio, b.proprio, "{what}: proprio");
        assert_eq!(a.privileged, b.privileged, "{what}: privileged");
        assert_same_images(a, b, what);
    }

    fn assert_same_images(a: &Observation, b: &Observation, what: &str) {
        assert_eq!(a.images.len(), b.images.len(), "{what}: image count");
        for (x, y) in a.images.iter().zip(&b.images) {
            assert_eq!(
                (&x.camera, x.width, x.height),
                (&y.camera, y.width, y.height),
                "{what}"
            );
            let differing = x.rgb.iter().zip(&y.rgb).filter(|(p, q)| p != q).count();
            assert_eq!(
                differing, 0,
                "{what}: {} bytes of {} differ",
                differing, x.camera
            );
        }
    }

    fn mean_abs_diff(a: &CameraFrame, b: &CameraFrame) -> f64 {
        let s: u64 = a
            .rgb
            .iter()
            .zip(&b.rgb)
            .map(|(x, y)| (*x as i64 - *y as i64).unsigned_abs())
            .sum();
        s as f64 / a.rgb.len() as f64
    }

    #[test]
    fn frames_match_the_spec_and_show_the_scene() {
        let mut e = env(Variant::M, images(64, 48, &["overhead", "wrist"]));
        let obs = e.reset(3).unwrap();
        assert_eq!(obs.images.len(), 2);
        for (frame, name) in obs.images.iter().zip(["overhead", "wrist"]) {
            assert_eq!(frame.camera, name);
            let spec = e.spec().observation(&format!("{name}_image")).unwrap();
            assert_eq!(spec.shape, vec![48, 64, 3]);
            assert_eq!((frame.height, frame.width), (48, 64));
            assert_eq!(frame.rgb.len(), spec.len());
            assert!(
                distinct_colours(frame) > 8,
                "{name}: only {} colours",
                distinct_colours(frame)
            );
        }
        // The goal T is drawn in the overhead view (about 3% of the workspace image).
        let green = green_pixels(&obs.images[0]);
        assert!(green > 20, "goal marker shows {green} green pixels");
    }

    #[test]
    fn frames_follow_the_pusher_and_repeat_for_equal_states() {
        let cfg = images(48, 48, &["overhead", "wrist"]);
        let model = olx_tasks::pusht::load_model().unwrap();
        let mut a =
            PushT::with_model(PushTConfig::m().with_images(cfg.clone()), model.clone()).unwrap();
        let mut b = PushT::with_model(PushTConfig::m().with_images(cfg), model).unwrap();
        let first = a.reset(11).unwrap();
        assert_same(&first, &b.reset(11).unwrap(), "same seed");
        let snap = a.snapshot().unwrap();
        let mut last = first.clone();
        for _ in 0..3 {
            last = a.step(&[0.05, 0.0]).unwrap().obs;
        }
        for (before, after) in first.images.iter().zip(&last.images) {
            let d = mean_abs_diff(before, after);
            assert!(d > 0.05, "{}: images barely changed ({d})", before.camera);
        }
        // Restoring the snapshot restores the picture, bit for bit. (Only the images: the
        // T's yaw may come back 1 ulp off after restore's `forward`, which is not an image
        // matter.)
        assert_same_images(&a.restore(&snap).unwrap(), &first, "restored");
        assert_same_images(
            &a.observation().unwrap(),
            &first,
            "observation after restore",
        );
    }

    #[test]
    fn envs_on_other_threads_render_the_same_frames() {
        let cfg = images(32, 32, &["wrist", "overhead"]);
        let mut here = env(Variant::D, cfg.clone());
        let expected = here.reset(5).unwrap();
        let handles: Vec<_> = (0..2)
            .map(|_| {
                let cfg = cfg.clone();
                std::thread::spawn(move || {
                    let mut e = env(Variant::D, cfg);
                    e.reset(5).unwrap()
                })
            })
            .collect();
        for h in handles {
            assert_same(&h.join().unwrap(), &expected, "other thread");
        }
        // An env moved to another thread keeps working there (it holds no GL context).
        let moved = std::thread::spawn(move || here.observation().unwrap())
            .join()
            .unwrap();
        assert_same(&moved, &expected, "moved env");
    }
}
