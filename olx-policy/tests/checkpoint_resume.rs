//! Checkpoints: round trip, bit-exact resume, top-k, and typed errors on bad checkpoints.

use std::path::Path;

use candle_core::{Device, Tensor};
use olx_policy::checkpoint::{self, CONFIG_FILE, MODEL_FILE, OPTIMIZER_FILE};
use olx_policy::config::TrainConfig;
use olx_policy::error::PolicyError;
use olx_policy::policy::{EnvObs, Policy};
use olx_policy::train::mlp_denoiser::MlpDenoiserConfig;
use olx_policy::train::toy::reach_task;
use olx_policy::train::{InMemoryEpisodes, Trainer};

const T_O: usize = 2;
const H: usize = 5;

fn source(seed: u64) -> InMemoryEpisodes {
    InMemoryEpisodes::new(reach_task(4, 12, seed), 2, 2, T_O, H, 3).unwrap()
}

fn model() -> MlpDenoiserConfig {
    let mut m = MlpDenoiserConfig::small(T_O, H, 2, 2);
    m.hidden = 32;
    m
}

fn cfg(epochs: usize) -> TrainConfig {
    let mut c = TrainConfig::laptop();
    c.num_epochs = epochs;
    c.batch_size = 8;
    c.val_batch_size = 8;
    c.warmup_steps = 5;
    c.val_every = 1;
    c.checkpoint_every = 2;
    c.top_k = 2;
    c.progress = false;
    c
}

fn bits(ws: &[(String, Tensor)]) -> Vec<(String, Vec<u32>)> {
    ws.iter()
        .map(|(n, t)| {
            let v: Vec<f32> = t.flatten_all().unwrap().to_vec1().unwrap();
            (n.clone(), v.into_iter().map(f32::to_bits).collect())
        })
        .collect()
}

fn trained(dir: &Path, epochs: usize) -> Trainer<MlpDenoiserConfig> {
    let src = source(1);
    let mut t = Trainer::new(model(), cfg(epochs), &src, dir, Device::Cpu).unwrap();
    t.train(&src, None, None).unwrap();
    t
}

#[test]
fn resume_continues_bit_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let src = source(1);
    // One uninterrupted run of 6 epochs.
    let full = trained(&dir.path().join("full"), 6);
    // The same run stopped after 3 epochs (checkpoint at epoch 2 = `latest`), then resumed.
    let mut part =
        Trainer::new(model(), cfg(6), &src, dir.path().join("part"), Device::Cpu).unwrap();
    part.train(&src, None, Some(3)).unwrap();
    assert_eq!(part.epochs_done(), 3);
    let latest = part.checkpoint_root().join(checkpoint::LATEST);
    drop(part);
    let mut resumed =
        Trainer::<MlpDenoiserConfig>::resume(&latest, &src, dir.path().join("part"), Device::Cpu)
            .unwrap();
    assert_eq!(resumed.epochs_done(), 3);
    resumed.train(&src, None, None).unwrap();
    assert_eq!(resumed.global_step(), full.global_step());
    assert_eq!(
        resumed.history(),
        full.history(),
        "loss curve must be identical"
    );
    assert_eq!(
        bits(&resumed.raw_weights().unwrap()),
        bits(&full.raw_weights().unwrap())
    );
    assert_eq!(
        bits(&resumed.ema_weights().unwrap()),
        bits(&full.ema_weights().unwrap())
    );
    // Sanity: training changed the weights at all.
    let fresh = Trainer::new(model(), cfg(6), &src, dir.path().join("fresh"), Device::Cpu).unwrap();
    assert_ne!(
        bits(&fresh.raw_weights().unwrap()),
        bits(&full.raw_weights().unwrap())
    );
}

#[test]
fn checkpoints_are_kept_top_k_plus_latest() {
    let dir = tempfile::tempdir().unwrap();
    let t = trained(dir.path(), 6); // checkpoints at epochs 0, 2, 4, 5
    let mut names: Vec<String> = std::fs::read_dir(t.checkpoint_root())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert!(names.contains(&"latest".to_string()), "{names:?}");
    let kept: Vec<&String> = names.iter().filter(|n| n.starts_with("epoch=")).collect();
    assert_eq!(kept.len(), 2, "top 2 kept: {names:?}");
    assert!(
        !names.iter().any(|n| n.starts_with('.')),
        "no temporary directories left: {names:?}"
    );
    // The kept ones are the two best validated checkpoints.
    let mut vals: Vec<(f64, usize)> = t
        .history()
        .iter()
        .filter(|r| [0, 2, 4, 5].contains(&r.epoch))
        .map(|r| (r.val_ddim_mse.unwrap(), r.epoch))
        .collect();
    vals.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (_, e) in &vals[..2] {
        assert!(
            kept.iter()
                .any(|n| n.starts_with(&format!("epoch={e:04}-"))),
            "epoch {e} should be kept: {names:?}"
        );
    }
    let meta =
        checkpoint::read_meta::<MlpDenoiserConfig>(&t.checkpoint_root().join("latest")).unwrap();
    assert_eq!(meta.epochs_done, 6);
    assert_eq!(meta.n_obs_steps, T_O);
    assert_eq!(meta.horizon, H);
    assert_eq!(meta.n_pred_steps, H - T_O + 1);
    assert_eq!(meta.dataset_hash, {
        use olx_policy::train::BatchSource;
        source(1).dataset_hash()
    });
}

#[test]
fn save_load_round_trip_gives_identical_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let t = trained(dir.path(), 2);
    let latest = t.checkpoint_root().join("latest");
    let mut a = Policy::<MlpDenoiserConfig>::load(&latest).unwrap();
    let mut b = Policy::<MlpDenoiserConfig>::load(&latest).unwrap();
    // The loaded weights are the trainer's EMA weights, bit for bit.
    let loaded = checkpoint::load_model::<MlpDenoiserConfig>(
        &latest,
        checkpoint::WeightSet::Ema,
        &Device::Cpu,
    )
    .unwrap();
    let mut lw: Vec<(String, Tensor)> = loaded
        .varmap
        .data()
        .lock()
        .unwrap()
        .iter()
        .map(|(k, v)| (k.clone(), v.as_tensor().clone()))
        .collect();
    lw.sort_by(|x, y| x.0.cmp(&y.0));
    assert_eq!(bits(&lw), bits(&t.ema_weights().unwrap()));
    let obs = vec![
        EnvObs::low_dim(vec![0.25, 0.5]),
        EnvObs::low_dim(vec![0.75, 0.1]),
    ];
    for p in [&mut a, &mut b] {
        p.reset(2);
        p.set_seed(11);
    }
    for _ in 0..3 {
        assert_eq!(a.act(&obs).unwrap(), b.act(&obs).unwrap());
    }
}

fn expect_err(r: Result<Policy<MlpDenoiserConfig>, PolicyError>) -> PolicyError {
    match r {
        Ok(_) => panic!("loading a broken checkpoint must fail"),
        Err(e) => e,
    }
}

#[test]
fn broken_checkpoints_give_typed_errors() {
    let dir = tempfile::tempdir().unwrap();
    let t = trained(&dir.path().join("run"), 1);
    let good = t.checkpoint_root().join("latest");
    let copy = |name: &str| {
        let d = dir.path().join(name);
        std::fs::create_dir_all(&d).unwrap();
        for f in [MODEL_FILE, OPTIMIZER_FILE, CONFIG_FILE] {
            std::fs::copy(good.join(f), d.join(f)).unwrap();
        }
        d
    };

    let d = copy("truncated");
    let bytes = std::fs::read(d.join(MODEL_FILE)).unwrap();
    std::fs::write(d.join(MODEL_FILE), &bytes[..bytes.len() / 2]).unwrap();
    let e = expect_err(Policy::load(&d));
    assert!(
        matches!(&e, PolicyError::CorruptFile { path, .. } if path.ends_with(MODEL_FILE)),
        "{e}"
    );

    let d = copy("no_config");
    std::fs::remove_file(d.join(CONFIG_FILE)).unwrap();
    let e = expect_err(Policy::load(&d));
    assert!(
        matches!(&e, PolicyError::MissingFile { file, .. } if file == CONFIG_FILE),
        "{e}"
    );

    let d = copy("missing_tensor");
    let mut ws = candle_core::safetensors::load(d.join(MODEL_FILE), &Device::Cpu).unwrap();
    ws.remove("ema.out.bias").unwrap();
    candle_core::safetensors::save(&ws, d.join(MODEL_FILE)).unwrap();
    let e = expect_err(Policy::load(&d));
    assert!(
        matches!(&e, PolicyError::MissingTensor { name, .. } if name == "ema.out.bias"),
        "{e}"
    );

    let d = copy("shape");
    let s = std::fs::read_to_string(d.join(CONFIG_FILE)).unwrap();
    std::fs::write(
        d.join(CONFIG_FILE),
        s.replace("\"hidden\": 32", "\"hidden\": 48"),
    )
    .unwrap();
    let e = expect_err(Policy::load(&d));
    assert!(
        matches!(&e, PolicyError::TensorShapeMismatch { found, expected, .. } if found.contains(&32) && expected.contains(&48)),
        "{e}"
    );

    let d = copy("missing_key");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join(CONFIG_FILE)).unwrap()).unwrap();
    v.as_object_mut().unwrap().remove("normalization");
    std::fs::write(d.join(CONFIG_FILE), v.to_string()).unwrap();
    let e = expect_err(Policy::load(&d));
    assert!(
        matches!(&e, PolicyError::CorruptFile { message, .. } if message.contains("normalization")),
        "{e}"
    );

    // Resuming on another dataset is refused.
    let other = source(99);
    let e = Trainer::<MlpDenoiserConfig>::resume(&good, &other, dir.path().join("r"), Device::Cpu)
        .err()
        .unwrap();
    assert!(matches!(e, PolicyError::DatasetHashMismatch { .. }), "{e}");
    // Resuming with a missing optimizer file is refused.
    let d = copy("no_opt");
    std::fs::remove_file(d.join(OPTIMIZER_FILE)).unwrap();
    let e =
        Trainer::<MlpDenoiserConfig>::resume(&d, &source(1), dir.path().join("r2"), Device::Cpu)
            .err()
            .unwrap();
    assert!(
        matches!(&e, PolicyError::MissingFile { file, .. } if file == OPTIMIZER_FILE),
        "{e}"
    );
}

#[test]
fn a_warm_start_begins_at_the_checkpoint_weights_and_trains_on_new_data() {
    let dir = tempfile::tempdir().unwrap();
    let base = trained(&dir.path().join("base"), 4);
    let latest = base.checkpoint_root().join(checkpoint::LATEST);
    // Fine-tuning data: another dataset (a DAgger round's aggregate).
    let more = source(7);
    let warm = Trainer::<MlpDenoiserConfig>::warm_start(
        &latest,
        cfg(2),
        &more,
        dir.path().join("warm"),
        Device::Cpu,
    )
    .unwrap();
    // It starts exactly where the checkpoint stopped, with the checkpoint's normalizer and a
    // fresh epoch count…
    assert_eq!(
        bits(&warm.raw_weights().unwrap()),
        bits(&base.raw_weights().unwrap())
    );
    assert_eq!(
        bits(&warm.ema_weights().unwrap()),
        bits(&base.ema_weights().unwrap())
    );
    assert_eq!(warm.normalization(), base.normalization());
    assert_eq!((warm.epochs_done(), warm.global_step()), (0, 0));
    // …and training moves it.
    let mut warm = warm;
    warm.train(&more, None, None).unwrap();
    assert_eq!(warm.epochs_done(), 2);
    assert_ne!(
        bits(&warm.raw_weights().unwrap()),
        bits(&base.raw_weights().unwrap())
    );
    // A checkpoint that is not there is named.
    let e = Trainer::<MlpDenoiserConfig>::warm_start(
        dir.path().join("nowhere"),
        cfg(2),
        &more,
        dir.path().join("w2"),
        Device::Cpu,
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("nowhere"), "{e}");
}
