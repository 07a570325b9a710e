//! GearInsertion image observations: the three cameras' specs and frames, and the error
//! without the `render` feature.

use olx_core::env::EnvError;
use olx_tasks::gear::{load_model, GearConfig, GearInsertion, ImageObsConfig};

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
    let cfg = GearConfig::default().with_images(small());
    match GearInsertion::with_model(cfg, load_model().unwrap()).unwrap_err() {
        EnvError::InvalidSpec { name, reason } => {
            assert_eq!(name, "GearConfig.images");
            assert!(reason.contains("`render` feature"), "{reason}");
        }
        other => panic!("expected InvalidSpec, got {other:?}"),
    }
}

#[test]
fn unknown_camera_is_rejected_at_construction() {
    let cfg = GearConfig::default().with_images(ImageObsConfig {
        cameras: vec!["overhead".into()],
        ..small()
    });
    assert!(matches!(
        GearInsertion::with_model(cfg, load_model().unwrap()),
        Err(EnvError::InvalidSpec { .. })
    ));
}

#[cfg(feature = "render")]
#[test]
fn three_cameras_render_distinct_frames_that_follow_the_arm() {
    use olx_core::env::Env;
    let cfg = GearConfig::default().with_images(small());
    let mut env = GearInsertion::with_model(cfg, load_model().unwrap()).unwrap();
    for name in ["front_image", "wrist_image", "rear_left_image"] {
        assert_eq!(env.spec().observation(name).unwrap().shape, vec![48, 64, 3]);
    }
    let obs = env.reset(0).unwrap();
    assert_eq!(obs.images.len(), 3);
    for f in &obs.images {
        assert_eq!(f.rgb.len(), 48 * 64 * 3);
        let (lo, hi) = (f.rgb.iter().min().unwrap(), f.rgb.iter().max().unwrap());
        assert!(hi - lo > 50, "{}: flat image", f.camera);
    }
    assert_ne!(obs.images[0].rgb, obs.images[2].rgb);
    // The wrist camera moves with the hand.
    let mut moved = obs.clone();
    for _ in 0..10 {
        moved = env.step(&[0.1, 0.1, -0.1, 0.0, 0.0, 0.0, 1.0]).unwrap().obs;
    }
    assert_ne!(moved.images[1].rgb, obs.images[1].rgb);
    assert_eq!(env.observation().unwrap(), moved);
}
