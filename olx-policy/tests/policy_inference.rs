//! Batched inference: cached features equal a full re-encoding, subsets leave other
//! environments alone, reproducible noise, and input errors.

use candle_core::{Device, Tensor};
use olx_policy::checkpoint::{self, WeightSet};
use olx_policy::config::TrainConfig;
use olx_policy::error::PolicyError;
use olx_policy::noise_model::{FrameFeatures, Frames, NoiseModel};
use olx_policy::policy::{sample_ddim, EnvObs, Policy};
use olx_policy::scheduler::{Ddim, NoiseSchedule};
use olx_policy::train::mlp_denoiser::MlpDenoiserConfig;
use olx_policy::train::rng::SeededRng;
use olx_policy::train::toy::reach_task;
use olx_policy::train::{InMemoryEpisodes, Trainer};

const T_O: usize = 3;
const H: usize = 6;

fn checkpoint_dir(dir: &std::path::Path) -> std::path::PathBuf {
    let src = InMemoryEpisodes::new(reach_task(4, 12, 1), 2, 2, T_O, H, 3).unwrap();
    let mut m = MlpDenoiserConfig::small(T_O, H, 2, 2);
    m.hidden = 32;
    let mut c = TrainConfig::laptop();
    c.num_epochs = 1;
    c.batch_size = 8;
    c.progress = false;
    let mut t = Trainer::new(m, c, &src, dir, Device::Cpu).unwrap();
    t.train(&src, None, None).unwrap().latest
}

fn frame(k: usize) -> Vec<f32> {
    vec![0.1 * k as f32, 1.0 - 0.05 * k as f32]
}

#[test]
fn cached_history_equals_full_window_encoding() {
    let dir = tempfile::tempdir().unwrap();
    let ckpt = checkpoint_dir(dir.path());
    let mut policy = Policy::<MlpDenoiserConfig>::load(&ckpt).unwrap();
    policy.reset(1);
    policy.set_seed(3);
    // Reference: the same model, re-encoding the whole padded window each call.
    let loaded =
        checkpoint::load_model::<MlpDenoiserConfig>(&ckpt, WeightSet::Ema, &Device::Cpu).unwrap();
    let (model, meta) = (loaded.model, loaded.meta);
    let ddim = Ddim::new(
        NoiseSchedule::new(meta.train.scheduler.clone()).unwrap(),
        10,
    )
    .unwrap();
    let mut rng = SeededRng::derived(3, "policy-noise");
    let norm = meta.normalization.low_dim.clone().unwrap();
    for t in 0..5usize {
        let chunk = policy
            .predict_subset(&[0], &[EnvObs::low_dim(frame(t))])
            .unwrap();
        let window: Vec<f32> = (0..T_O)
            .flat_map(|k| frame((t + k).saturating_sub(T_O - 1)))
            .collect();
        let x = norm
            .normalize(&Tensor::from_vec(window, (T_O, 2), &Device::Cpu).unwrap())
            .unwrap();
        let feats = model
            .encode_frames(
                &Frames {
                    low_dim: Some(x),
                    images: vec![],
                },
                false,
            )
            .unwrap();
        let hist = FrameFeatures {
            long: feats.long.unsqueeze(0).unwrap(),
            short: None,
        };
        let cond = model.condition(&hist, None, false).unwrap();
        let noise = rng.randn(&[1, H, 2], &Device::Cpu).unwrap();
        let out = sample_ddim(&model, &ddim, &cond, &noise).unwrap();
        let want: Vec<f32> = meta
            .normalization
            .action
            .unnormalize(&out)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1()
            .unwrap();
        for (a, b) in chunk.full.data.iter().zip(&want) {
            assert!(
                (a - b).abs() < 1e-5,
                "step {t}: cached {a} vs full window {b}"
            );
        }
    }
}

#[test]
fn subsets_only_touch_their_environments() {
    let dir = tempfile::tempdir().unwrap();
    let ckpt = checkpoint_dir(dir.path());
    let mut a = Policy::<MlpDenoiserConfig>::load(&ckpt).unwrap();
    let mut b = Policy::<MlpDenoiserConfig>::load(&ckpt).unwrap();
    a.reset(3);
    b.reset(3);
    // a: every env sees frames 0, 1; b: env 1 sees frames 0, 1 while envs 0 and 2 see others.
    a.act(&[
        EnvObs::low_dim(frame(0)),
        EnvObs::low_dim(frame(0)),
        EnvObs::low_dim(frame(0)),
    ])
    .unwrap();
    a.act(&[
        EnvObs::low_dim(frame(1)),
        EnvObs::low_dim(frame(1)),
        EnvObs::low_dim(frame(1)),
    ])
    .unwrap();
    b.act(&[
        EnvObs::low_dim(frame(7)),
        EnvObs::low_dim(frame(0)),
        EnvObs::low_dim(frame(9)),
    ])
    .unwrap();
    b.act_subset(&[1], &[EnvObs::low_dim(frame(1))]).unwrap();
    b.act_subset(
        &[0, 2],
        &[EnvObs::low_dim(frame(3)), EnvObs::low_dim(frame(4))],
    )
    .unwrap();
    a.set_seed(8);
    b.set_seed(8);
    let x = a.act_subset(&[1], &[EnvObs::low_dim(frame(2))]).unwrap();
    let y = b.act_subset(&[1], &[EnvObs::low_dim(frame(2))]).unwrap();
    assert_eq!(
        x, y,
        "env 1's history must not depend on the other environments"
    );
    // After reset_env the history is padded afresh: same as a brand-new policy.
    b.reset_env(1).unwrap();
    let mut c = Policy::<MlpDenoiserConfig>::load(&ckpt).unwrap();
    c.reset(1);
    b.set_seed(4);
    c.set_seed(4);
    assert_eq!(
        b.act_subset(&[1], &[EnvObs::low_dim(frame(5))]).unwrap(),
        c.act(&[EnvObs::low_dim(frame(5))]).unwrap()
    );
    // Different seeds give different samples.
    b.set_seed(5);
    c.set_seed(6);
    assert_ne!(
        b.act_subset(&[1], &[EnvObs::low_dim(frame(6))]).unwrap(),
        c.act(&[EnvObs::low_dim(frame(6))]).unwrap()
    );
}

#[test]
fn chunk_shape_and_input_errors() {
    let dir = tempfile::tempdir().unwrap();
    let ckpt = checkpoint_dir(dir.path());
    let mut p = Policy::<MlpDenoiserConfig>::load(&ckpt).unwrap();
    assert_eq!(p.max_exec_horizon(), H - T_O + 1);
    assert_eq!(p.exec_horizon(), H - T_O + 1);
    p.set_exec_horizon(2).unwrap();
    assert!(matches!(
        p.set_exec_horizon(0),
        Err(PolicyError::InvalidConfig { .. })
    ));
    assert!(matches!(
        p.set_exec_horizon(H - T_O + 2),
        Err(PolicyError::InvalidConfig { .. })
    ));
    p.reset(2);
    let c = p
        .act(&[EnvObs::low_dim(frame(0)), EnvObs::low_dim(frame(1))])
        .unwrap();
    assert_eq!(
        (c.n_envs, c.steps, c.action_dim, c.data.len()),
        (2, 2, 2, 8)
    );
    assert_eq!(c.action(1, 1), &c.data[6..8]);
    assert!(c.action(2, 0).is_empty());
    for v in &c.data {
        assert!(v.is_finite());
    }
    let e = p.act(&[EnvObs::low_dim(frame(0))]).unwrap_err();
    assert!(matches!(e, PolicyError::ShapeMismatch { .. }), "{e}");
    let e = p
        .act(&[EnvObs::low_dim(vec![1.0]), EnvObs::low_dim(frame(1))])
        .unwrap_err();
    assert!(
        matches!(&e, PolicyError::ShapeMismatch { what, .. } if what.contains("observation 0")),
        "{e}"
    );
    let e = p
        .act_subset(&[5], &[EnvObs::low_dim(frame(0))])
        .unwrap_err();
    assert!(
        matches!(
            e,
            PolicyError::EnvIndex {
                index: 5,
                n_envs: 2
            }
        ),
        "{e}"
    );
    let e = p
        .act_subset(
            &[1, 1],
            &[EnvObs::low_dim(frame(0)), EnvObs::low_dim(frame(0))],
        )
        .unwrap_err();
    assert!(matches!(e, PolicyError::ShapeMismatch { .. }), "{e}");
    assert!(matches!(p.reset_env(2), Err(PolicyError::EnvIndex { .. })));
    assert!(p.act_subset(&[], &[]).unwrap().data.is_empty());
}

#[test]
fn an_action_the_demos_never_vary_comes_out_as_its_constant() {
    // The reach task with its second action dimension held at 0.25: after one epoch the
    // network is far from exact, yet that dimension of every predicted action is 0.25.
    let mut eps = reach_task(4, 12, 1);
    for e in &mut eps {
        for a in e.action.chunks_mut(2) {
            a[1] = 0.25;
        }
    }
    let src = InMemoryEpisodes::new(eps, 2, 2, T_O, H, 3).unwrap();
    let mut m = MlpDenoiserConfig::small(T_O, H, 2, 2);
    m.hidden = 32;
    let mut c = TrainConfig::laptop();
    c.num_epochs = 1;
    c.batch_size = 8;
    c.progress = false;
    let dir = tempfile::tempdir().unwrap();
    let mut t = Trainer::new(m, c, &src, dir.path(), Device::Cpu).unwrap();
    let ckpt = t.train(&src, None, None).unwrap().latest;
    let mut policy = Policy::<MlpDenoiserConfig>::load(&ckpt).unwrap();
    assert_eq!(
        policy.normalization().action.constant,
        vec![None, Some(0.25)]
    );
    policy.reset(2);
    let chunk = policy
        .act(&[EnvObs::low_dim(frame(0)), EnvObs::low_dim(frame(3))])
        .unwrap();
    for e in 0..2 {
        for k in 0..chunk.steps {
            let a = chunk.action(e, k);
            assert!((a[1] - 0.25).abs() < 1e-4, "env {e}, step {k}: {a:?}");
        }
    }
    // The other dimension still comes from the network.
    assert!(chunk
        .data
        .chunks(2)
        .any(|a| (a[0] - chunk.data[0]).abs() > 1e-6));
}
