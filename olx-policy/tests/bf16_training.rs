//! bf16 autocast in training (`TrainConfig::precision = Bf16`): a small FiLM U-Net trained the
//! same way in f32 and in bf16 learns in both, follows nearly the same loss curve, and the bf16
//! run really computed in bf16 (its weights differ from the f32 run's). The precision is kept
//! in the checkpoint, so a resumed run trains in the precision it started with.

use std::path::PathBuf;

use candle_core::{Device, Tensor};
use olx_policy::checkpoint;
use olx_policy::config::{Precision, TrainConfig};
use olx_policy::encoder::LowDimEncoderKind;
use olx_policy::net::NetConfig;
use olx_policy::train::toy::reach_task;
use olx_policy::train::{InMemoryEpisodes, Trainer};

const T_O: usize = 2;
const H: usize = 8;

fn source() -> InMemoryEpisodes {
    InMemoryEpisodes::new(reach_task(8, 12, 3), 2, 2, T_O, H, H - T_O).unwrap()
}

fn net() -> NetConfig {
    let mut n = NetConfig::laptop_lowdim(2, 2, T_O);
    n.horizon = H;
    n.down_dims = vec![16, 32];
    n.diffusion_step_embed_dim = 16;
    n.low_dim_encoder = LowDimEncoderKind::Mlp {
        hidden_dim: 16,
        out_dim: 8,
    };
    n
}

fn cfg(precision: Precision) -> TrainConfig {
    let mut c = TrainConfig::laptop();
    c.num_epochs = 12;
    c.batch_size = 16;
    c.val_batch_size = 16;
    c.warmup_steps = 5;
    c.optimizer.lr = 3e-3;
    c.val_every = 12;
    c.checkpoint_every = 12;
    c.top_k = 1;
    c.progress = false;
    c.precision = precision;
    c
}

/// Trains and returns the per-epoch training losses, the final weights and the `latest` checkpoint.
fn train(
    precision: Precision,
    dir: &std::path::Path,
) -> (Vec<f64>, Vec<(String, Tensor)>, PathBuf) {
    let src = source();
    let mut t = Trainer::new(net(), cfg(precision), &src, dir, Device::Cpu).unwrap();
    let report = t.train(&src, None, None).unwrap();
    let mut weights: Vec<(String, Tensor)> =
        checkpoint::read_tensors(&report.latest, checkpoint::MODEL_FILE, &Device::Cpu)
            .unwrap()
            .into_iter()
            .collect();
    weights.sort_by(|a, b| a.0.cmp(&b.0));
    let losses = report.history.iter().map(|r| r.train_loss).collect();
    (losses, weights, report.latest)
}

#[test]
fn bf16_autocast_learns_like_f32_but_computes_in_bf16() {
    let dir = tempfile::tempdir().unwrap();
    let (f32_loss, f32_w, _) = train(Precision::F32, &dir.path().join("f32"));
    let (bf_loss, bf_w, bf_latest) = train(Precision::Bf16, &dir.path().join("bf16"));
    for (name, l) in [("f32", &f32_loss), ("bf16", &bf_loss)] {
        let (first, last) = (l[0], *l.last().unwrap());
        assert!(
            last < 0.6 * first,
            "{name}: loss {first:.4} -> {last:.4} did not fall"
        );
    }
    // Close curves: the last epochs' losses within 25% of each other.
    let (a, b) = (*f32_loss.last().unwrap(), *bf_loss.last().unwrap());
    assert!(
        (a - b).abs() < 0.25 * a.max(b),
        "final losses differ too much: f32 {a:.4}, bf16 {b:.4}"
    );
    // Not the same computation: some weight differs.
    assert_eq!(f32_w.len(), bf_w.len());
    let differs = f32_w.iter().zip(&bf_w).any(|((na, ta), (nb, tb))| {
        assert_eq!(na, nb);
        let d: f32 = ta
            .sub(tb)
            .unwrap()
            .abs()
            .unwrap()
            .max_all()
            .unwrap()
            .to_scalar()
            .unwrap();
        d > 0.0
    });
    assert!(differs, "bf16 training gave the f32 weights bit for bit");
    // The checkpoint keeps the precision (a resume reads its training config from there).
    let meta = checkpoint::read_meta::<NetConfig>(&bf_latest).unwrap();
    assert_eq!(meta.train.precision, Precision::Bf16);
}
