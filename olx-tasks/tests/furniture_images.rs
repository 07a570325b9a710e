//! FurnitureSimOneLeg image observations: the wrist and front cameras' specs and frames, and
//! the error without the `render` feature.

use olx_core::env::EnvError;
use olx_tasks::furniture::{load_model, FurnitureOneLeg, ImageObsConfig, OneLegConfig};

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
    let cfg = OneLegConfig::default().with_images(small());
    match FurnitureOneLeg::with_model(cfg, load_model().unwrap()).unwrap_err() {
        EnvError::InvalidSpec { name, reason } => {
            assert_eq!(name, "OneLegConfig.images");
            assert!(reason.contains("`render` feature"), "{reason}");
        }
        other => panic!("expected InvalidSpec, got {other:?}"),
    }
}

#[test]
fn unknown_camera_is_rejected_at_construction() {
    let cfg = OneLegConfig::default().with_images(ImageObsConfig {
        cameras: vec!["overhead".into()],
        ..small()
    });
    assert!(matches!(
        FurnitureOneLeg::with_model(cfg, load_model().unwrap()),
        Err(EnvError::InvalidSpec { .. })
    ));
}

#[cfg(feature = "render")]
#[test]
fn wrist_and_front_cameras_render_distinct_frames() {
    use olx_core::env::Env;
    let cfg = OneLegConfig::default().with_images(small());
    let mut env = FurnitureOneLeg::with_model(cfg, load_model().unwrap()).unwrap();
    for name in ["wrist_image", "front_image"] {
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
}
