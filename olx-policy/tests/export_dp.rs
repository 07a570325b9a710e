//! Export of a FiLM U-Net under diffusion_policy's names: the names and shapes are those of
//! `ConditionalUnet1D`'s `state_dict` (its module tree written out below from its constructor),
//! the mapping is complete and one-to-one (a U-Net rebuilt from the exported tensors reproduces
//! the reference output), and a cross-attention U-Net is refused by name.

use std::collections::BTreeMap;

use candle_core::{DType, Device};
use candle_nn::{VarBuilder, VarMap};
use olx_policy::checkpoint::{self, WeightSet};
use olx_policy::config::TrainConfig;
use olx_policy::encoder::LowDimEncoderKind;
use olx_policy::error::PolicyError;
use olx_policy::export::{
    dp_unet_name, export_diffusion_policy_unet, DpUnetExport, DP_REFERENCE_FILE, DP_UNET_CLASS,
};
use olx_policy::net::{NetConfig, UnetType};
use olx_policy::nn::SharedRng;
use olx_policy::train::toy::reach_task;
use olx_policy::train::{InMemoryEpisodes, Trainer};
use olx_policy::unet::{ConditionalUnet1d, UnetCond, UnetConfig, UnetKind};

const T_O: usize = 3;
const H: usize = 8;
const DSED: usize = 16;
const DIMS: [usize; 3] = [8, 16, 32];

fn checkpoint(dir: &std::path::Path, unet: UnetType) -> std::path::PathBuf {
    let src = InMemoryEpisodes::new(reach_task(4, 10, 1), 2, 2, T_O, H, 3).unwrap();
    let mut n = NetConfig::laptop_lowdim(2, 2, T_O);
    n.horizon = H;
    n.down_dims = DIMS.to_vec();
    n.diffusion_step_embed_dim = DSED;
    n.low_dim_encoder = LowDimEncoderKind::Identity;
    n.unet = unet;
    let mut c = TrainConfig::laptop();
    c.num_epochs = 1;
    c.batch_size = 8;
    c.progress = false;
    let mut t = Trainer::new(n, c, &src, dir, Device::Cpu).unwrap();
    t.train(&src, None, None).unwrap().latest
}

/// `ConditionalUnet1D(input_dim, global_cond_dim=g, diffusion_step_embed_dim, down_dims,
/// kernel_size=k)`'s parameters, name → shape, from its constructor: a step encoder
/// `Sequential(SinusoidalPosEmb, Linear, Mish, Linear)`; per `(dim_in, dim_out)` of
/// `zip(all_dims[:-1], all_dims[1:])` a down module `[res(in,out), res(out,out),
/// Downsample1d or Identity on the last]`; two mid blocks; per pair of `reversed(in_out[1:])`
/// an up module `[res(2·out,in), res(in,in), Upsample1d]`; `final_conv =
/// Sequential(Conv1dBlock, Conv1d(·, input_dim, 1))`. A residual block is
/// `blocks = [Conv1dBlock, Conv1dBlock]`, `cond_encoder = Sequential(Mish, Linear, Rearrange)`
/// (to `2·out` channels with `cond_predict_scale`, else `out`),
/// `residual_conv` a 1×1 Conv1d only when `in ≠ out`; a Conv1dBlock is
/// `block = Sequential(Conv1d, GroupNorm, Mish)`.
fn dp_state_dict_shapes(
    input_dim: usize,
    g: usize,
    k: usize,
    predict_scale: bool,
) -> BTreeMap<String, Vec<usize>> {
    let mut m = BTreeMap::new();
    let mut put = |name: String, shape: Vec<usize>| {
        m.insert(format!("{name}.weight"), shape.clone());
        m.insert(format!("{name}.bias"), vec![shape[0]]);
    };
    // GroupNorm's weight is (C,), like its bias.
    let conv_block = |put: &mut dyn FnMut(String, Vec<usize>), p: &str, cin, cout| {
        put(format!("{p}.block.0"), vec![cout, cin, k]);
        put(format!("{p}.block.1"), vec![cout]);
    };
    let cond_dim = DSED + g;
    let res = |put: &mut dyn FnMut(String, Vec<usize>), p: &str, cin: usize, cout: usize| {
        conv_block(put, &format!("{p}.blocks.0"), cin, cout);
        conv_block(put, &format!("{p}.blocks.1"), cout, cout);
        let cond_channels = if predict_scale { 2 * cout } else { cout };
        put(format!("{p}.cond_encoder.1"), vec![cond_channels, cond_dim]);
        if cin != cout {
            put(format!("{p}.residual_conv"), vec![cout, cin, 1]);
        }
    };
    put("diffusion_step_encoder.1".into(), vec![4 * DSED, DSED]);
    put("diffusion_step_encoder.3".into(), vec![DSED, 4 * DSED]);
    let mut all = vec![input_dim];
    all.extend(DIMS);
    let in_out: Vec<(usize, usize)> = all.windows(2).map(|w| (w[0], w[1])).collect();
    for (i, &(din, dout)) in in_out.iter().enumerate() {
        res(&mut put, &format!("down_modules.{i}.0"), din, dout);
        res(&mut put, &format!("down_modules.{i}.1"), dout, dout);
        if i + 1 < in_out.len() {
            put(format!("down_modules.{i}.2.conv"), vec![dout, dout, 3]);
        }
    }
    let mid = DIMS[DIMS.len() - 1];
    res(&mut put, "mid_modules.0", mid, mid);
    res(&mut put, "mid_modules.1", mid, mid);
    for (j, &(din, dout)) in in_out[1..].iter().rev().enumerate() {
        res(&mut put, &format!("up_modules.{j}.0"), 2 * dout, din);
        res(&mut put, &format!("up_modules.{j}.1"), din, din);
        // ConvTranspose1d's weight is (in, out, k).
        put(format!("up_modules.{j}.2.conv"), vec![din, din, 4]);
    }
    conv_block(&mut put, "final_conv.0", DIMS[0], DIMS[0]);
    put("final_conv.1".into(), vec![input_dim, DIMS[0], 1]);
    m
}

#[test]
fn a_film_unet_exports_under_conditional_unet1d_names_and_reproduces_its_output() {
    let dir = tempfile::tempdir().unwrap();
    let ckpt = checkpoint(dir.path(), UnetType::Film);
    let out = dir.path().join("dp");
    let r = export_diffusion_policy_unet(&ckpt, &out, WeightSet::Ema).unwrap();

    let cfg: DpUnetExport =
        serde_json::from_slice(&std::fs::read(&r.config_file).unwrap()).unwrap();
    assert_eq!(cfg, r.config);
    assert_eq!(cfg.target, DP_UNET_CLASS);
    assert_eq!(cfg.kwargs.input_dim, 2);
    assert_eq!(
        cfg.kwargs.global_cond_dim,
        T_O * 2,
        "T_o frames of 2 values"
    );
    assert_eq!(cfg.kwargs.down_dims, DIMS);
    assert_eq!((cfg.horizon, cfg.n_obs_steps, cfg.obs_dim), (H, T_O, 2));
    assert!(cfg.lowdim_global_cond);
    assert_eq!(cfg.weights, "ema");

    // Every name and shape is ConditionalUnet1D's, and nothing is missing.
    let exported = candle_core::safetensors::load(&r.weights, &Device::Cpu).unwrap();
    let got: BTreeMap<String, Vec<usize>> = exported
        .iter()
        .map(|(n, t)| (n.clone(), t.dims().to_vec()))
        .collect();
    let want = dp_state_dict_shapes(
        2,
        T_O * 2,
        cfg.kwargs.kernel_size,
        cfg.kwargs.cond_predict_scale,
    );
    assert_eq!(got, want);
    assert_eq!(r.tensors, want.len());

    // The EMA weights went out unchanged.
    let ours = checkpoint::read_tensors(&ckpt, checkpoint::MODEL_FILE, &Device::Cpu).unwrap();
    let a = &ours["ema.unet.down.0.res0.cond_proj.weight"];
    let b = &exported["down_modules.0.0.cond_encoder.1.weight"];
    let diff = (a - b).unwrap().abs().unwrap().max_all().unwrap();
    assert_eq!(diff.to_scalar::<f32>().unwrap(), 0.0);

    // A U-Net built from the exported tensors (each olx name looked up under its
    // diffusion_policy name) gives the reference output: the mapping is complete and one-to-one.
    let unet_cfg = UnetConfig {
        input_dim: 2,
        down_dims: DIMS.to_vec(),
        kernel_size: cfg.kwargs.kernel_size,
        n_groups: cfg.kwargs.n_groups,
        diffusion_step_embed_dim: DSED,
        kind: UnetKind::Film {
            global_cond_dim: cfg.kwargs.global_cond_dim,
            cond_predict_scale: cfg.kwargs.cond_predict_scale,
        },
    };
    let map = VarMap::new();
    let unet = ConditionalUnet1d::new(
        &unet_cfg,
        VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu),
    )
    .unwrap();
    let mut used = 0;
    for (name, var) in map.data().lock().unwrap().iter() {
        let theirs = dp_unet_name(name).unwrap_or_else(|| panic!("{name} has no export name"));
        var.set(&exported[&theirs]).unwrap();
        used += 1;
    }
    assert_eq!(used, exported.len());
    let reference =
        candle_core::safetensors::load(out.join(DP_REFERENCE_FILE), &Device::Cpu).unwrap();
    let y = unet
        .forward(
            &reference["sample"],
            &reference["timestep"],
            UnetCond::Global(&reference["global_cond"]),
            false,
            &SharedRng::new(0),
        )
        .unwrap();
    let want: Vec<f32> = reference["output"]
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap();
    let got: Vec<f32> = y.flatten_all().unwrap().to_vec1().unwrap();
    assert_eq!(got, want);
    assert!(want.iter().any(|v| v.abs() > 1e-3), "a trivial reference");
    assert_eq!(reference["timestep"].dtype(), DType::I64);

    // The raw weights export too, and differ from the EMA ones after training.
    let raw = export_diffusion_policy_unet(&ckpt, &dir.path().join("raw"), WeightSet::Raw).unwrap();
    assert_eq!(raw.config.weights, "raw");
    let raw_t = candle_core::safetensors::load(&raw.weights, &Device::Cpu).unwrap();
    let d = (&raw_t["final_conv.1.weight"] - &exported["final_conv.1.weight"])
        .unwrap()
        .abs()
        .unwrap()
        .max_all()
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();
    assert!(d > 0.0);
    // Nothing half-written is left behind.
    let names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.starts_with('.')), "{names:?}");
}

#[test]
fn a_cross_attention_unet_or_a_missing_checkpoint_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let ckpt = checkpoint(dir.path(), UnetType::CrossAttention);
    let out = dir.path().join("dp");
    let e = export_diffusion_policy_unet(&ckpt, &out, WeightSet::Ema).unwrap_err();
    assert!(
        matches!(e, PolicyError::InvalidConfig { field: "unet", .. }),
        "{e}"
    );
    assert!(e.to_string().contains("cross-attention"), "{e}");
    assert!(!out.exists(), "nothing is written for a refused export");
    let e =
        export_diffusion_policy_unet(&dir.path().join("nope"), &out, WeightSet::Ema).unwrap_err();
    assert!(e.to_string().contains("nope"), "{e}");
}
