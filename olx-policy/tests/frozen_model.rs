//! A network loaded for inference with constant parameters (`checkpoint::load_frozen_model`,
//! which `Policy` uses) predicts exactly what the same checkpoint loaded with training
//! variables predicts, call after call (its convolutions keep their reordered weights).

use candle_core::{DType, Device, Tensor};
use olx_policy::checkpoint::{self, WeightSet};
use olx_policy::config::TrainConfig;
use olx_policy::net::{NetConfig, UnetType};
use olx_policy::noise_model::{FrameFeatures, Frames, NoiseModel};
use olx_policy::train::toy::reach_task;
use olx_policy::train::{InMemoryEpisodes, Trainer};

const T_O: usize = 2;
const H: usize = 8;

fn trained(unet: UnetType, dir: &std::path::Path) -> std::path::PathBuf {
    let src = InMemoryEpisodes::new(reach_task(4, 10, 1), 2, 2, T_O, H, 3).unwrap();
    let mut net = NetConfig::laptop_lowdim(2, 2, T_O);
    net.horizon = H;
    net.down_dims = vec![16, 32];
    net.diffusion_step_embed_dim = 16;
    net.unet = unet;
    let mut cfg = TrainConfig::laptop();
    cfg.num_epochs = 1;
    cfg.batch_size = 8;
    cfg.warmup_steps = 2;
    cfg.progress = false;
    let mut trainer = Trainer::new(net, cfg, &src, dir, Device::Cpu).unwrap();
    trainer.train(&src, None, None).unwrap().latest
}

fn prediction<M: NoiseModel>(model: &M, b: usize) -> Vec<f32> {
    let dev = Device::Cpu;
    let low = Tensor::arange(0f32, (b * T_O * 2) as f32, &dev)
        .unwrap()
        .affine(0.05, -0.4)
        .unwrap()
        .reshape((b * T_O, 2))
        .unwrap();
    let f = model
        .encode_frames(
            &Frames {
                low_dim: Some(low),
                images: vec![],
            },
            false,
        )
        .unwrap();
    let width = f.long.dim(1).unwrap();
    let history = FrameFeatures {
        long: f.long.reshape((b, T_O, width)).unwrap(),
        short: None,
    };
    let cond = model.condition(&history, None, false).unwrap();
    let noisy = Tensor::arange(0f32, (b * H * 2) as f32, &dev)
        .unwrap()
        .affine(0.01, -0.2)
        .unwrap()
        .reshape((b, H, 2))
        .unwrap();
    let steps = Tensor::new(vec![7u32; b], &dev).unwrap();
    model
        .predict_noise(&noisy, &steps, &cond, false)
        .unwrap()
        .to_dtype(DType::F32)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap()
}

#[test]
fn a_frozen_network_predicts_what_the_trainable_one_does() {
    for unet in [UnetType::Film, UnetType::CrossAttention] {
        let dir = tempfile::tempdir().unwrap();
        let ckpt = trained(unet, dir.path());
        let live =
            checkpoint::load_model::<NetConfig>(&ckpt, WeightSet::Ema, &Device::Cpu).unwrap();
        let frozen =
            checkpoint::load_frozen_model::<NetConfig>(&ckpt, WeightSet::Ema, &Device::Cpu)
                .unwrap();
        for b in [1, 3] {
            let want = prediction(&live.model, b);
            // The first call prepares the weights, the second uses the kept ones.
            assert_eq!(prediction(&frozen.model, b), want, "{unet:?}, batch {b}");
            assert_eq!(prediction(&frozen.model, b), want, "{unet:?}, batch {b}");
        }
    }
}
