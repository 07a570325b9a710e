//! Kitchen image observations: the scene and wrist cameras' specs and frames, and the error
//! without the `render` feature.

use olx_core::env::EnvError;
use olx_tasks::kitchen::{load_model, ImageObsConfig, Kitchen, KitchenConfig};

fn small() -> ImageObsConfig {
    ImageObsConfig {
        width: 64,
        height: 48,
        ..ImageObsConfig::default()
    }
}

#[cfg(not(feature = "render"))]
#[test]
fn images_without_the_render_feature_are_an_error() {
    let cfg = KitchenConfig::default().with_images(small());
    match Kitchen::with_model(cfg, load_model().unwrap()).unwrap_err() {
        EnvError::InvalidSpec { name, reason } => {
            assert_eq!(name, "KitchenConfig.images");
            assert!(reason.contains("`render` feature"), "{reason}");
        }
        other => panic!("expected InvalidSpec, got {other:?}"),
    }
}

#[test]
fn unknown_camera_is_rejected_at_construction() {
    let cfg = KitchenConfig::default().with_images(ImageObsConfig {
        cameras: vec!["overhead".into()],
        ..small()
    });
    assert!(matches!(
        Kitchen::with_model(cfg, load_model().unwrap()),
        Err(EnvError::InvalidSpec { .. })
    ));
}

#[cfg(feature = "render")]
#[test]
fn scene_and_wrist_cameras_render_distinct_frames_that_follow_the_arm() {
    use olx_core::env::Env;
    let cfg = KitchenConfig::default().with_images(small());
    let mut env = Kitchen::with_model(cfg, load_model().unwrap()).unwrap();
    for name in ["scene_cam_image", "wrist_image"] {
        assert_eq!(env.spec().observation(name).unwrap().shape, vec![48, 64, 3]);
    }
    let obs = env.reset(0).unwrap();
    assert_eq!(obs.images.len(), 2);
    for f in &obs.images {
        assert_eq!(f.rgb.len(), 48 * 64 * 3);
        let (lo, hi) = (f.rgb.iter().min().unwrap(), f.rgb.iter().max().unwrap());
        assert!(hi - lo > 50, "{}: flat image", f.camera);
    }
    assert_ne!(obs.images[0].rgb, obs.images[1].rgb);
    // The wrist camera moves with the hand.
    let mut moved = obs.clone();
    for _ in 0..5 {
        moved = env
            .step(&[0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
            .unwrap()
            .obs;
    }
    assert_ne!(moved.images[1].rgb, obs.images[1].rgb);
    assert_eq!(env.observation().unwrap(), moved);
}
