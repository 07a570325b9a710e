//! End to end on a Zarr store: `EpisodeStore` on disk → `SequenceSource` → `Trainer` with a tiny
//! `DiffusionNet` → checkpoint recording the store's hash → `Policy::load` → batched `act`.

use std::path::Path;
use std::sync::Arc;

use candle_core::Device;
use olx_core::dataset::{
    Episode, EpisodeMeta, EpisodeStore, SamplerConfig, Schema, SequenceSampler, SplitConfig,
};
use olx_policy::checkpoint;
use olx_policy::config::TrainConfig;
use olx_policy::net::NetConfig;
use olx_policy::policy::{EnvObs, Policy};
use olx_policy::train::{BatchSource, SequenceSource, SourceError, SourceKeys, Trainer};

const T_O: usize = 2;
const H: usize = 8;
const EPISODES: usize = 8;
const STEPS: usize = 20;

/// A 2-D point moving toward its goal with a proportional step (clipped to 0.1 per step);
/// the task one-hot says which half of the plane the goal is in.
fn write_store(path: &Path) -> EpisodeStore {
    let schema = Schema::builder()
        .low_dim("pos", 2)
        .low_dim("goal", 2)
        .condition("task", 2)
        .action("action", 2)
        .build()
        .unwrap();
    let mut store = EpisodeStore::create(path, schema.clone()).unwrap();
    for e in 0..EPISODES {
        let a = e as f32 * 0.7;
        let goal = [a.cos(), a.sin()];
        let task = if goal[1] >= 0.0 {
            [1.0, 0.0]
        } else {
            [0.0, 1.0]
        };
        let mut p = [0.0f32, 0.0];
        let mut b = Episode::builder(&schema);
        for _ in 0..STEPS {
            let act = [
                (0.3 * (goal[0] - p[0])).clamp(-0.1, 0.1),
                (0.3 * (goal[1] - p[1])).clamp(-0.1, 0.1),
            ];
            b.push_f32("pos", &p).unwrap();
            b.push_f32("goal", &goal).unwrap();
            b.push_f32("task", &task).unwrap();
            b.push_f32("action", &act).unwrap();
            p = [p[0] + act[0], p[1] + act[1]];
        }
        let ep = b
            .meta(EpisodeMeta {
                seed: e as u64,
                success: true,
                ..Default::default()
            })
            .build()
            .unwrap();
        store.append_episode(&ep).unwrap();
    }
    store
}

fn keys() -> SourceKeys {
    SourceKeys {
        low_dim: vec!["pos".into(), "goal".into()],
        extra: vec!["task".into()],
        ..SourceKeys::default()
    }
}

fn split() -> SplitConfig {
    SplitConfig {
        val_ratio: 0.25,
        seed: 3,
        max_train_episodes: None,
    }
}

#[test]
fn batches_concatenate_keys_in_order() {
    let dir = tempfile::tempdir().unwrap();
    let store = write_store(&dir.path().join("demo.zarr"));
    let buffer = Arc::new(store.load().unwrap());
    let sampler_cfg = SamplerConfig::authors(H, T_O);
    let src = SequenceSource::new(buffer.clone(), sampler_cfg, keys(), None).unwrap();
    let reference = SequenceSampler::new(buffer, sampler_cfg, None).unwrap();
    assert_eq!(src.len(), reference.len());
    assert_eq!(
        (src.low_dim_dim(), src.extra_dim(), src.action_dim()),
        (4, 2, 2)
    );
    let idx = [0, 5, src.len() - 1];
    let b = src.batch(&idx, &Device::Cpu).unwrap();
    let r = reference.batch(&idx).unwrap();
    let low: Vec<Vec<Vec<f32>>> = b.low_dim.unwrap().to_vec3().unwrap();
    let extra: Vec<Vec<f32>> = b.extra.unwrap().to_vec2().unwrap();
    let act: Vec<Vec<Vec<f32>>> = b.action.to_vec3().unwrap();
    assert!(b.images.is_empty());
    for s in 0..idx.len() {
        assert_eq!((low[s].len(), act[s].len()), (T_O, H));
        for (t, got) in low[s].iter().enumerate() {
            let mut want = vec![r.obs["pos"][[s, t, 0]], r.obs["pos"][[s, t, 1]]];
            want.extend([r.obs["goal"][[s, t, 0]], r.obs["goal"][[s, t, 1]]]);
            assert_eq!(got, &want, "sample {s}, frame {t}");
        }
        let newest = vec![
            r.cond["task"][[s, T_O - 1, 0]],
            r.cond["task"][[s, T_O - 1, 1]],
        ];
        assert_eq!(extra[s], newest);
        for (t, got) in act[s].iter().enumerate() {
            assert_eq!(got, &vec![r.action[[s, t, 0]], r.action[[s, t, 1]]]);
        }
    }
    // Normalizers: concatenated pos ‖ goal, and every fitted value maps into [−1, 1].
    let norm = src.normalization().unwrap();
    let ld = norm.low_dim.unwrap();
    assert_eq!((ld.dim(), norm.action.dim()), (4, 2));
    for ((si, t, j), v) in r.action.indexed_iter() {
        let x = v * norm.action.scale[j] + norm.action.offset[j];
        // Zero pre-padding (before an episode) may fall outside the fitted range.
        let ok = (-1.0 - 1e-5..=1.0 + 1e-5).contains(&x) || *v == 0.0;
        assert!(ok, "sample {si}, slot {t}, dim {j}: {v} -> {x}");
    }
}

#[test]
fn missing_or_wrong_keys_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let store = write_store(&dir.path().join("demo.zarr"));
    let buffer = Arc::new(store.load().unwrap());
    let cfg = SamplerConfig::authors(H, T_O);
    let err = SequenceSource::new(
        buffer.clone(),
        cfg,
        SourceKeys::low_dim(&["pos", "vel"]),
        None,
    )
    .unwrap_err();
    match &err {
        SourceError::MissingKey {
            key,
            role,
            available,
        } => {
            assert_eq!((key.as_str(), *role), ("vel", "low-dim"));
            assert!(available.contains(&"pos".to_string()));
        }
        other => panic!("expected MissingKey, got {other:?}"),
    }
    assert!(err.to_string().contains("vel"));
    let wrong = SourceKeys {
        extra: vec!["goal".into()],
        ..SourceKeys::low_dim(&["pos"])
    };
    assert!(matches!(
        SequenceSource::new(buffer.clone(), cfg, wrong, None),
        Err(SourceError::WrongKind { ref key, role: "extra", .. }) if key == "goal"
    ));
    let bad_action = SourceKeys {
        action: "act".into(),
        ..SourceKeys::low_dim(&["pos"])
    };
    assert!(matches!(
        SequenceSource::new(buffer.clone(), cfg, bad_action, None),
        Err(SourceError::MissingKey { role: "action", .. })
    ));
    assert!(matches!(
        SequenceSource::new(buffer, cfg, SourceKeys::default(), None),
        Err(SourceError::NoObservation)
    ));
}

#[test]
fn tiny_diffusion_net_trains_from_zarr_and_acts() {
    let dir = tempfile::tempdir().unwrap();
    let store_path = dir.path().join("demo.zarr");
    let store = write_store(&store_path);
    let store_hash = store.content_hash().unwrap().to_string();
    let (train, val) = SequenceSource::open_split(
        &store_path,
        SamplerConfig::authors(H, T_O),
        keys(),
        &split(),
    )
    .unwrap();
    assert!(!train.is_empty() && !val.is_empty());

    let mut net = NetConfig::laptop_lowdim(2, train.low_dim_dim(), T_O);
    net.horizon = H;
    net.down_dims = vec![16, 32];
    net.diffusion_step_embed_dim = 16;
    net.extra_cond_dim = train.extra_dim();
    let mut cfg = TrainConfig::laptop();
    cfg.num_epochs = 12;
    cfg.batch_size = 16;
    cfg.val_batch_size = 16;
    cfg.warmup_steps = 5;
    cfg.optimizer.lr = 2e-3;
    cfg.val_every = 12;
    cfg.checkpoint_every = 12;
    cfg.top_k = 1;
    cfg.progress = false;

    let out = dir.path().join("run");
    let mut trainer = Trainer::new(net, cfg, &train, &out, Device::Cpu).unwrap();
    let report = trainer.train(&train, Some(&val), None).unwrap();
    let losses: Vec<f64> = report.history.iter().map(|r| r.train_loss).collect();
    eprintln!("train loss per epoch: {losses:?}");
    let (first, last) = (losses[0], *losses.last().unwrap());
    assert!(last < 0.6 * first, "loss must decrease clearly: {losses:?}");

    let meta = checkpoint::read_meta::<NetConfig>(&report.latest).unwrap();
    assert_eq!(meta.dataset_hash.as_deref(), Some(store_hash.as_str()));
    assert_eq!(meta.normalization, train.normalization().unwrap());
    // The checkpoint names the keys the policy reads, for evaluation to rebuild its inputs.
    let mut trained_on = keys();
    trained_on.action = "action".into();
    assert_eq!(meta.inputs.as_ref(), Some(&trained_on));

    let mut policy = Policy::<NetConfig>::load(&report.latest).unwrap();
    policy.reset(2);
    policy.set_exec_horizon(4).unwrap();
    let obs = |p: [f32; 2], g: [f32; 2], task: [f32; 2]| EnvObs {
        low_dim: Some(vec![p[0], p[1], g[0], g[1]]),
        extra: Some(task.to_vec()),
        ..EnvObs::default()
    };
    let frames = [
        obs([0.0, 0.0], [1.0, 0.0], [1.0, 0.0]),
        obs([0.1, -0.1], [0.2, -0.9], [0.0, 1.0]),
    ];
    let chunk = policy.act(&frames).unwrap();
    assert_eq!((chunk.n_envs, chunk.steps, chunk.action_dim), (2, 4, 2));
    assert_eq!(chunk.data.len(), 2 * 4 * 2);
    assert!(chunk.data.iter().all(|v| v.is_finite()), "{:?}", chunk.data);
}

#[test]
fn a_constant_action_dimension_is_recorded_from_the_store() {
    // Action dimension 1 is 0.5 in every step of every episode; dimension 0 varies.
    let dir = tempfile::tempdir().unwrap();
    let schema = Schema::builder()
        .low_dim("pos", 2)
        .action("action", 2)
        .build()
        .unwrap();
    let mut store = EpisodeStore::create(dir.path().join("c.zarr"), schema.clone()).unwrap();
    for e in 0..3 {
        let mut b = Episode::builder(&schema);
        for t in 0..10 {
            let x = 0.1 * t as f32 + e as f32;
            b.push_f32("pos", &[x, 1.0]).unwrap();
            b.push_f32("action", &[0.05 * x, 0.5]).unwrap();
        }
        let ep = b
            .meta(EpisodeMeta {
                seed: e,
                success: true,
                ..Default::default()
            })
            .build()
            .unwrap();
        store.append_episode(&ep).unwrap();
    }
    let buffer = Arc::new(store.load().unwrap());
    let src = SequenceSource::new(
        buffer,
        SamplerConfig::authors(H, T_O),
        SourceKeys::low_dim(&["pos"]),
        None,
    )
    .unwrap();
    let norm = src.normalization().unwrap();
    assert_eq!(norm.action.constant, vec![None, Some(0.5)]);
    // The observation's constant second coordinate is recorded too (policies only hold
    // actions); its training normalization keeps diffusion_policy's unit scale.
    let ld = norm.low_dim.unwrap();
    assert_eq!(ld.constant, vec![None, Some(1.0)]);
    assert_eq!(ld.scale[1], 1.0);
    assert_eq!(norm.action.scale[1], 1.0);
}
