//! `Policy::observe_subset`: a history built by observing frames (no denoiser) equals one built
//! by predictions on the same frames, for the MLP test denoiser and a double-encoder U-Net;
//! padding after `reset_env`; typed errors on bad queries; the same chunks with the feature
//! cache switched off.

use std::path::{Path, PathBuf};

use candle_core::Device;
use olx_policy::config::{ModelConfig, TrainConfig};
use olx_policy::encoder::LowDimEncoderKind;
use olx_policy::error::PolicyError;
use olx_policy::net::{NetConfig, ShortRange};
use olx_policy::policy::{EnvObs, ImageObs, Policy};
use olx_policy::train::mlp_denoiser::MlpDenoiserConfig;
use olx_policy::train::toy::reach_task;
use olx_policy::train::{InMemoryEpisodes, Trainer};

const T_O: usize = 3;

fn train_cfg() -> TrainConfig {
    let mut c = TrainConfig::laptop();
    c.num_epochs = 1;
    c.batch_size = 8;
    c.val_batch_size = 8;
    c.progress = false;
    c
}

fn checkpoint<C: ModelConfig>(model: C, horizon: usize, dir: &Path) -> PathBuf {
    let src = InMemoryEpisodes::new(reach_task(4, 12, 1), 2, 2, T_O, horizon, 3).unwrap();
    let mut t = Trainer::new(model, train_cfg(), &src, dir, Device::Cpu).unwrap();
    t.train(&src, None, None).unwrap().latest
}

fn mlp_checkpoint(dir: &Path) -> PathBuf {
    let mut m = MlpDenoiserConfig::small(T_O, 6, 2, 2);
    m.hidden = 32;
    checkpoint(m, 6, dir)
}

/// A tiny FiLM U-Net with an MLP low-dim encoder and a double encoder (`T_s = 2`).
fn net_checkpoint(dir: &Path) -> PathBuf {
    let mut n = NetConfig::laptop_lowdim(2, 2, T_O);
    n.horizon = 8;
    n.down_dims = vec![16, 32];
    n.diffusion_step_embed_dim = 16;
    n.low_dim_encoder = LowDimEncoderKind::Mlp {
        hidden_dim: 16,
        out_dim: 8,
    };
    n.double_encoder = Some(ShortRange {
        n_short_steps: 2,
        dropout: 0.3,
    });
    checkpoint(n, 8, dir)
}

fn frame(env: usize, k: usize) -> EnvObs {
    EnvObs::low_dim(vec![
        0.1 * k as f32 + 0.3 * env as f32,
        1.0 - 0.07 * k as f32,
    ])
}

/// Feeds frames `0..n` to envs `[0, 2]` of a 3-env policy: by discarded predictions (`a`) or by
/// observations (`b`), then predicts at frame `n` with the same seed in both.
fn observed_equals_predicted<C: ModelConfig>(ckpt: &Path, n: usize) {
    let mut a = Policy::<C>::load(ckpt).unwrap();
    let mut b = Policy::<C>::load(ckpt).unwrap();
    a.reset(3);
    b.reset(3);
    let envs = [0usize, 2];
    for k in 0..n {
        let obs: Vec<EnvObs> = envs.iter().map(|&e| frame(e, k)).collect();
        a.act_subset(&envs, &obs).unwrap();
        b.observe_subset(&envs, &obs).unwrap();
    }
    // Env 1 got no frame in either: both policies pad it now.
    let last: Vec<EnvObs> = [0usize, 1, 2].iter().map(|&e| frame(e, n)).collect();
    a.set_seed(17);
    b.set_seed(17);
    let pa = a.predict_subset(&[0, 1, 2], &last).unwrap();
    let pb = b.predict_subset(&[0, 1, 2], &last).unwrap();
    assert_eq!(
        pa.full, pb.full,
        "a history built by observe_subset must give the same chunk bit for bit"
    );
    // The history matters: a policy that saw only the newest frame predicts something else.
    let mut c = Policy::<C>::load(ckpt).unwrap();
    c.reset(3);
    c.set_seed(17);
    let pc = c.predict_subset(&[0, 1, 2], &last).unwrap();
    assert_eq!(
        pc.full.env(1),
        pa.full.env(1),
        "env 1 was padded in both cases"
    );
    assert_ne!(
        pc.full.env(0),
        pa.full.env(0),
        "env 0's history must come from the observed frames"
    );
}

/// The same frames through a cached and an uncached policy (observations and predictions
/// interleaved, env 1 joining late): the same chunks up to float rounding.
fn uncached_equals_cached<C: ModelConfig>(ckpt: &Path) {
    let mut cached = Policy::<C>::load(ckpt).unwrap();
    let mut uncached = Policy::<C>::load(ckpt).unwrap();
    cached.reset(3);
    uncached.reset(3);
    uncached.set_feature_cache(false);
    assert!(cached.feature_cache() && !uncached.feature_cache());
    assert_eq!(uncached.n_envs(), 3);
    for k in 0..7 {
        let envs: Vec<usize> = if k < 3 { vec![0, 2] } else { vec![0, 1, 2] };
        let obs: Vec<EnvObs> = envs.iter().map(|&e| frame(e, k)).collect();
        if k % 3 == 2 {
            cached.set_seed(k as u64);
            uncached.set_seed(k as u64);
            let a = cached.predict_subset(&envs, &obs).unwrap().full;
            let b = uncached.predict_subset(&envs, &obs).unwrap().full;
            assert_eq!((a.n_envs, a.steps), (b.n_envs, b.steps));
            let worst = a
                .data
                .iter()
                .zip(&b.data)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0f32, f32::max);
            assert!(
                worst < 1e-4,
                "step {k}: cached and uncached differ by {worst}"
            );
        } else {
            cached.observe_subset(&envs, &obs).unwrap();
            uncached.observe_subset(&envs, &obs).unwrap();
        }
    }
    // A bad frame is refused before it joins the uncached history.
    let bad = vec![EnvObs::low_dim(vec![0.0; 5])];
    assert!(uncached.predict_subset(&[0], &bad).is_err());
}

#[test]
fn switching_the_feature_cache_off_gives_the_same_chunks() {
    let dir = tempfile::tempdir().unwrap();
    uncached_equals_cached::<MlpDenoiserConfig>(&mlp_checkpoint(dir.path()));
    let dir = tempfile::tempdir().unwrap();
    uncached_equals_cached::<NetConfig>(&net_checkpoint(dir.path()));
}

#[test]
fn observed_history_equals_predicted_history_mlp() {
    let dir = tempfile::tempdir().unwrap();
    let ckpt = mlp_checkpoint(dir.path());
    observed_equals_predicted::<MlpDenoiserConfig>(&ckpt, 5);
}

#[test]
fn observed_history_equals_predicted_history_double_encoder_unet() {
    let dir = tempfile::tempdir().unwrap();
    let ckpt = net_checkpoint(dir.path());
    observed_equals_predicted::<NetConfig>(&ckpt, 4);
}

#[test]
fn observe_after_reset_env_pads_the_new_history() {
    let dir = tempfile::tempdir().unwrap();
    let ckpt = mlp_checkpoint(dir.path());
    let mut a = Policy::<MlpDenoiserConfig>::load(&ckpt).unwrap();
    a.reset(2);
    for k in 0..4 {
        a.observe_subset(&[0, 1], &[frame(0, k), frame(1, k)])
            .unwrap();
    }
    a.reset_env(1).unwrap();
    // Env 1's first frame after the reset is observed (padding), the next one predicted.
    a.observe_subset(&[1], &[frame(1, 10)]).unwrap();
    let mut fresh = Policy::<MlpDenoiserConfig>::load(&ckpt).unwrap();
    fresh.reset(1);
    fresh.observe_subset(&[0], &[frame(1, 10)]).unwrap();
    a.set_seed(2);
    fresh.set_seed(2);
    let x = a.act_subset(&[1], &[frame(1, 11)]).unwrap();
    let y = fresh.act_subset(&[0], &[frame(1, 11)]).unwrap();
    assert_eq!(x, y, "reset_env must start a freshly padded history");
    // Padding with T_o copies: observing frame 10 then acting on 11 equals acting on a fresh
    // history built from [10, 10, 11] by predictions.
    let mut p = Policy::<MlpDenoiserConfig>::load(&ckpt).unwrap();
    p.reset(1);
    p.act_subset(&[0], &[frame(1, 10)]).unwrap();
    p.set_seed(2);
    assert_eq!(p.act_subset(&[0], &[frame(1, 11)]).unwrap(), x);
}

#[test]
fn observe_subset_rejects_bad_queries_without_touching_histories() {
    let dir = tempfile::tempdir().unwrap();
    let ckpt = mlp_checkpoint(dir.path());
    let mut p = Policy::<MlpDenoiserConfig>::load(&ckpt).unwrap();
    p.reset(2);
    let e = p.observe_subset(&[0, 1], &[frame(0, 0)]).unwrap_err();
    assert!(
        matches!(&e, PolicyError::ShapeMismatch { expected, found, .. }
            if expected.contains("2 indices") && found.contains("1 observations")),
        "{e}"
    );
    let e = p.observe_subset(&[5], &[frame(0, 0)]).unwrap_err();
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
        .observe_subset(&[1, 1], &[frame(0, 0), frame(0, 1)])
        .unwrap_err();
    assert!(
        matches!(&e, PolicyError::ShapeMismatch { found, .. } if found.contains("1 repeated")),
        "{e}"
    );
    let e = p
        .observe_subset(&[0, 1], &[frame(0, 0), EnvObs::low_dim(vec![1.0; 3])])
        .unwrap_err();
    assert!(
        matches!(&e, PolicyError::ShapeMismatch { what, expected, found }
            if what.contains("observation 1") && expected.contains('2') && found.contains('3')),
        "{e}"
    );
    let mut with_image = frame(0, 0);
    with_image.images.push(ImageObs {
        height: 2,
        width: 2,
        data: vec![0.0; 12],
    });
    let e = p
        .observe_subset(&[0, 1], &[frame(0, 0), with_image])
        .unwrap_err();
    assert!(
        matches!(&e, PolicyError::ShapeMismatch { what, .. } if what.contains("observation 1")),
        "{e}"
    );
    // None of the failed calls appended anything: env 0 still pads from its next frame.
    let mut fresh = Policy::<MlpDenoiserConfig>::load(&ckpt).unwrap();
    fresh.reset(2);
    p.set_seed(9);
    fresh.set_seed(9);
    assert_eq!(
        p.act_subset(&[0], &[frame(0, 3)]).unwrap(),
        fresh.act_subset(&[0], &[frame(0, 3)]).unwrap()
    );
    // An empty query is a no-op.
    p.observe_subset(&[], &[]).unwrap();
}
