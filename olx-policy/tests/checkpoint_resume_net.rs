//! Bit-exact resume of a network that draws training randomness of its own: a FiLM U-Net with a
//! double encoder whose short-range dropout (p = 0.3) samples a mask every step. The network's
//! generator is not in the checkpoint; the trainer reseeds it from `(seed, global_step)`, so a
//! resumed run must draw the same masks as an uninterrupted one.

use candle_core::{Device, Tensor};
use olx_policy::checkpoint;
use olx_policy::config::TrainConfig;
use olx_policy::encoder::LowDimEncoderKind;
use olx_policy::net::{NetConfig, ShortRange};
use olx_policy::train::rng::SeededRng;
use olx_policy::train::toy::reach_task;
use olx_policy::train::{InMemoryEpisodes, Trainer};

const T_O: usize = 3;
const H: usize = 8;

fn source() -> InMemoryEpisodes {
    InMemoryEpisodes::new(reach_task(4, 10, 1), 2, 2, T_O, H, 3).unwrap()
}

fn net(dropout: f64) -> NetConfig {
    let mut n = NetConfig::laptop_lowdim(2, 2, T_O);
    n.horizon = H;
    n.down_dims = vec![16, 32];
    n.diffusion_step_embed_dim = 16;
    n.low_dim_encoder = LowDimEncoderKind::Mlp {
        hidden_dim: 16,
        out_dim: 8,
    };
    n.double_encoder = Some(ShortRange {
        n_short_steps: 2,
        dropout,
    });
    n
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

#[test]
fn resume_with_short_range_dropout_continues_bit_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let src = source();
    let epochs = 5;
    let mut full = Trainer::new(
        net(0.3),
        cfg(epochs),
        &src,
        dir.path().join("full"),
        Device::Cpu,
    )
    .unwrap();
    full.train(&src, None, None).unwrap();
    // Stopped after 3 epochs (the checkpoint of epoch 2 is `latest`), then resumed.
    let mut part = Trainer::new(
        net(0.3),
        cfg(epochs),
        &src,
        dir.path().join("part"),
        Device::Cpu,
    )
    .unwrap();
    part.train(&src, None, Some(3)).unwrap();
    let latest = part.checkpoint_root().join(checkpoint::LATEST);
    drop(part);
    let mut resumed =
        Trainer::<NetConfig>::resume(&latest, &src, dir.path().join("part"), Device::Cpu).unwrap();
    assert_eq!(resumed.epochs_done(), 3);
    resumed.train(&src, None, None).unwrap();
    assert_eq!(resumed.global_step(), full.global_step());
    assert_eq!(resumed.history(), full.history(), "loss curves must match");
    assert_eq!(
        bits(&resumed.raw_weights().unwrap()),
        bits(&full.raw_weights().unwrap()),
        "raw weights must match bit for bit"
    );
    assert_eq!(
        bits(&resumed.ema_weights().unwrap()),
        bits(&full.ema_weights().unwrap())
    );
}

#[test]
fn short_range_dropout_draws_change_training() {
    // Guards the test above: if the dropout drew nothing (or ignored its draws) the resume test
    // could not detect an unsaved generator.
    let dir = tempfile::tempdir().unwrap();
    let src = source();
    let run = |p: f64, name: &str| {
        let mut t = Trainer::new(net(p), cfg(1), &src, dir.path().join(name), Device::Cpu).unwrap();
        t.train(&src, None, None).unwrap();
        bits(&t.raw_weights().unwrap())
    };
    assert_ne!(run(0.0, "p0"), run(0.3, "p3"));
}

#[test]
fn stream_seeds_are_stable_and_distinct() {
    let a: Vec<u64> = (0..64)
        .map(|i| SeededRng::stream_seed(42, "net", i))
        .collect();
    let b: Vec<u64> = (0..64)
        .map(|i| SeededRng::stream_seed(42, "net", i))
        .collect();
    assert_eq!(a, b);
    let mut uniq = a.clone();
    uniq.sort_unstable();
    uniq.dedup();
    assert_eq!(uniq.len(), a.len(), "every step gets its own seed");
    assert_ne!(
        SeededRng::stream_seed(42, "net", 0),
        SeededRng::stream_seed(43, "net", 0)
    );
    assert_ne!(
        SeededRng::stream_seed(42, "net", 0),
        SeededRng::stream_seed(42, "crop", 0)
    );
}
