//! Image observations of the two ARX-5 scenes: the two wrist cameras and the overhead one by
//! default, their specs and frames, named errors for an unknown camera and without the
//! `render` feature.

use olx_core::env::EnvError;
use olx_tasks::arx5::baggie::{BaggieConfig, SlipIntoBaggie};
use olx_tasks::arx5::pill::{ImageObsConfig, PillDispenseConfig, SinglePillDispense};

fn small() -> ImageObsConfig {
    ImageObsConfig {
        width: 64,
        height: 48,
        ..ImageObsConfig::default()
    }
}

fn pill(images: ImageObsConfig) -> Result<SinglePillDispense, EnvError> {
    SinglePillDispense::new(PillDispenseConfig {
        images: Some(images),
        ..PillDispenseConfig::default()
    })
}

fn baggie(images: ImageObsConfig) -> Result<SlipIntoBaggie, EnvError> {
    SlipIntoBaggie::new(BaggieConfig {
        images: Some(images),
        ..BaggieConfig::default()
    })
}

#[cfg(not(feature = "render"))]
#[test]
fn images_without_the_render_feature_are_an_error() {
    for (what, err) in [
        ("PillDispenseConfig.images", pill(small()).unwrap_err()),
        ("BaggieConfig.images", baggie(small()).unwrap_err()),
    ] {
        match err {
            EnvError::InvalidSpec { name, reason } => {
                assert_eq!(name, what);
                assert!(reason.contains("`render` feature"), "{reason}");
            }
            other => panic!("expected InvalidSpec, got {other:?}"),
        }
    }
}

#[test]
fn an_unknown_camera_is_named() {
    let cameras = ImageObsConfig {
        cameras: vec!["front".into()],
        ..small()
    };
    for err in [
        pill(cameras.clone()).unwrap_err(),
        baggie(cameras).unwrap_err(),
    ] {
        assert!(matches!(err, EnvError::InvalidSpec { .. }), "{err:?}");
    }
}

#[cfg(feature = "render")]
fn three_distinct_frames(env: &mut dyn olx_core::env::Env) {
    for name in ["left_wrist_image", "right_wrist_image", "overhead_image"] {
        assert_eq!(env.spec().observation(name).unwrap().shape, vec![48, 64, 3]);
    }
    let obs = env.reset(0).unwrap();
    assert_eq!(obs.images.len(), 3);
    for f in &obs.images {
        assert_eq!(f.rgb.len(), 48 * 64 * 3);
        let (lo, hi) = (f.rgb.iter().min().unwrap(), f.rgb.iter().max().unwrap());
        assert!(hi - lo > 50, "{}: flat image", f.camera);
    }
    assert_ne!(obs.images[0].rgb, obs.images[1].rgb);
    assert_ne!(obs.images[1].rgb, obs.images[2].rgb);
    // The right wrist camera moves with the hand: 3 cm up changes its frame.
    let mut a = vec![0.0; 14];
    (a[6], a[13]) = (obs.proprio[7], obs.proprio[15]);
    a[9] = 0.03;
    let next = env.step(&a).unwrap().obs;
    assert_ne!(next.images[1].rgb, obs.images[1].rgb);
}

#[cfg(feature = "render")]
#[test]
fn the_wrist_and_overhead_cameras_render_distinct_frames() {
    three_distinct_frames(&mut pill(small()).unwrap());
    three_distinct_frames(&mut baggie(small()).unwrap());
}
