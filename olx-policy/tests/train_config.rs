//! Presets, config validation, data windows and trainer input errors.

use candle_core::Device;
use olx_policy::config::TrainConfig;
use olx_policy::error::PolicyError;
use olx_policy::train::mlp_denoiser::MlpDenoiserConfig;
use olx_policy::train::{BatchSource, Episode, InMemoryEpisodes, MinMax, Trainer};

#[test]
fn paper_preset_has_the_paper_numbers() {
    let c = TrainConfig::paper();
    assert_eq!(c.batch_size, 64);
    assert_eq!(c.optimizer.lr, 1e-4);
    assert_eq!((c.optimizer.beta1, c.optimizer.beta2), (0.95, 0.999));
    assert_eq!((c.optimizer.eps, c.optimizer.weight_decay), (1e-8, 1e-6));
    assert_eq!(c.warmup_steps, 500);
    assert_eq!(c.grad_clip, Some(1.0));
    assert_eq!(
        (c.ema.power, c.ema.max_value, c.ema.min_value),
        (0.75, 0.9999, 0.0)
    );
    assert_eq!(
        (c.scheduler.num_train_timesteps, c.num_inference_steps),
        (100, 10)
    );
    assert_eq!((c.checkpoint_every, c.top_k), (5, 5));
    assert_eq!(TrainConfig::default(), c);
    c.validate().unwrap();
    TrainConfig::laptop().validate().unwrap();
    // serde round trip, and missing fields fall back to defaults.
    let s = serde_json::to_string(&TrainConfig::laptop()).unwrap();
    assert_eq!(
        serde_json::from_str::<TrainConfig>(&s).unwrap(),
        TrainConfig::laptop()
    );
    let partial: TrainConfig = serde_json::from_str(r#"{"batch_size": 8}"#).unwrap();
    assert_eq!(partial.batch_size, 8);
    assert_eq!(partial.warmup_steps, 500);
}

#[test]
fn invalid_configs_name_the_field() {
    let mut c = TrainConfig::paper();
    c.batch_size = 0;
    assert!(matches!(
        c.validate(),
        Err(PolicyError::InvalidConfig {
            field: "batch_size",
            ..
        })
    ));
    let mut c = TrainConfig::paper();
    c.optimizer.lr = f64::NAN;
    assert!(matches!(
        c.validate(),
        Err(PolicyError::InvalidConfig {
            field: "optimizer.lr",
            ..
        })
    ));
    let mut c = TrainConfig::paper();
    c.num_inference_steps = 200;
    assert!(matches!(
        c.validate(),
        Err(PolicyError::InvalidConfig {
            field: "num_inference_steps",
            ..
        })
    ));
    let mut c = TrainConfig::paper();
    c.ema.max_value = 1.0;
    assert!(matches!(
        c.validate(),
        Err(PolicyError::InvalidConfig { field: "ema", .. })
    ));
}

#[test]
fn windows_pad_with_first_and_last_frames() {
    // One episode of 4 frames, obs = action = frame index; T_o = 2, T = 3, pad_after = 1.
    let ep = Episode {
        obs: vec![0.0, 1.0, 2.0, 3.0],
        action: vec![0.0, 1.0, 2.0, 3.0],
        extra: None,
    };
    let src = InMemoryEpisodes::new(vec![ep], 1, 1, 2, 3, 1).unwrap();
    // starts −1 ..= 4 − 3 + 1 = 2  → 4 windows
    assert_eq!(src.len(), 4);
    assert_eq!(
        src.window(0).unwrap(),
        (vec![0.0, 0.0], vec![0.0, 0.0, 1.0])
    );
    assert_eq!(
        src.window(1).unwrap(),
        (vec![0.0, 1.0], vec![0.0, 1.0, 2.0])
    );
    assert_eq!(
        src.window(3).unwrap(),
        (vec![2.0, 3.0], vec![2.0, 3.0, 3.0])
    );
    assert!(src.window(4).is_none());
    let b = src.batch(&[1, 3], &Device::Cpu).unwrap();
    assert_eq!(b.action.dims(), &[2, 3, 1]);
    assert_eq!(b.low_dim.unwrap().dims(), &[2, 2, 1]);
    assert!(src.batch(&[4], &Device::Cpu).is_err());
    let bad = Episode {
        obs: vec![0.0; 3],
        action: vec![0.0; 4],
        extra: None,
    };
    assert!(matches!(
        InMemoryEpisodes::new(vec![bad], 1, 1, 2, 3, 1),
        Err(PolicyError::ShapeMismatch { .. })
    ));
}

#[test]
fn min_max_maps_to_unit_range_and_constants_to_zero() {
    let n = MinMax::fit(&[0.0, 5.0, 2.0, 5.0, 4.0, 5.0], 2).unwrap();
    let x =
        candle_core::Tensor::from_slice(&[0.0f32, 5.0, 4.0, 5.0], (2, 2), &Device::Cpu).unwrap();
    let y: Vec<f32> = n
        .normalize(&x)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap();
    assert_eq!(y, vec![-1.0, 0.0, 1.0, 0.0]);
    let back: Vec<f32> = n
        .unnormalize(&n.normalize(&x).unwrap())
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap();
    assert_eq!(back, vec![0.0, 5.0, 4.0, 5.0]);
    assert!(MinMax::fit(&[1.0, f32::NAN], 1).is_err());
    assert!(MinMax::fit(&[1.0, 2.0, 3.0], 2).is_err());
}

#[test]
fn an_action_that_never_varies_unnormalizes_to_its_constant() {
    // Dimension 1 is 5 throughout: normalized to 0 with a unit scale (the training targets
    // are diffusion_policy's), recorded as constant, and held at 5 when actions come out.
    let n = MinMax::fit(&[0.0, 5.0, 2.0, 5.0, 4.0, 5.0], 2).unwrap();
    assert_eq!(n.constant, vec![None, Some(5.0)]);
    assert_eq!((n.scale[1], n.offset[1]), (1.0, -5.0));
    let (scale, offset) = n.unnormalize_actions();
    assert_eq!((scale[0], offset[0]), (n.scale[0], n.offset[0]));
    // A network output 0.5 off there: an observation-style inverse gives 5.5, the action
    // inverse 5.000025.
    let off = (0.5 - offset[1]) / scale[1];
    assert!((off - 5.0).abs() < 1e-4, "{off}");
    assert!((((0.5 - n.offset[1]) / n.scale[1]) - 5.5).abs() < 1e-6);
    // Normalizers saved before constants were recorded unnormalize as before.
    let old = MinMax {
        constant: Vec::new(),
        ..n.clone()
    };
    assert_eq!(
        old.unnormalize_actions(),
        (old.scale.clone(), old.offset.clone())
    );
    let json = serde_json::to_string(&old).unwrap();
    assert!(!json.contains("constant"), "{json}");
    assert_eq!(serde_json::from_str::<MinMax>(&json).unwrap(), old);
}

#[test]
fn trainer_rejects_tiny_or_changed_datasets() {
    let dir = tempfile::tempdir().unwrap();
    let eps = olx_policy::train::toy::reach_task(1, 4, 1);
    let src = InMemoryEpisodes::new(eps, 2, 2, 2, 3, 0).unwrap();
    let mut c = TrainConfig::laptop();
    c.batch_size = 64;
    c.progress = false;
    let mut t = Trainer::new(
        MlpDenoiserConfig::small(2, 3, 2, 2),
        c,
        &src,
        dir.path(),
        Device::Cpu,
    )
    .unwrap();
    assert!(matches!(
        t.train(&src, None, Some(1)),
        Err(PolicyError::DatasetTooSmall { .. })
    ));
    let other =
        InMemoryEpisodes::new(olx_policy::train::toy::reach_task(2, 4, 1), 2, 2, 2, 3, 0).unwrap();
    assert!(matches!(
        t.train(&other, None, Some(1)),
        Err(PolicyError::DatasetHashMismatch { .. })
    ));
    // A model whose action_dim differs from the data is refused up front.
    let e = Trainer::new(
        MlpDenoiserConfig::small(2, 3, 3, 2),
        TrainConfig::laptop(),
        &src,
        dir.path(),
        Device::Cpu,
    )
    .err()
    .unwrap();
    assert!(matches!(e, PolicyError::ShapeMismatch { .. }), "{e}");
}
