//! Whole-network tests on tiny configurations: shapes, parameter counts, gradients, and the
//! double encoder's tokens and short-range dropout.

use candle_core::{DType, Device, Result, Tensor, Var};
use candle_nn::{VarBuilder, VarMap};
use olx_policy::encoder::{CameraConfig, ImageEncoderKind, LowDimEncoderKind};
use olx_policy::net::{DiffusionNet, NetConfig, ShortRange, UnetType};
use olx_policy::nn::gradcheck::{check_named_var_grads, test_tensor};
use olx_policy::noise_model::{Conditioning, FrameFeatures, Frames, NoiseModel};
use olx_policy::unet::{ConditionalUnet1d, TokenLayout, UnetConfig, UnetKind};

fn tiny(unet: UnetType, double: Option<ShortRange>) -> NetConfig {
    NetConfig {
        down_dims: vec![8, 16],
        n_groups: 4,
        diffusion_step_embed_dim: 8,
        kernel_size: 3,
        n_heads: 2,
        unet,
        double_encoder: double,
        low_dim_encoder: LowDimEncoderKind::Mlp {
            hidden_dim: 6,
            out_dim: 4,
        },
        ..NetConfig::laptop_lowdim(2, 3, 3)
    }
}

fn count(map: &VarMap) -> usize {
    map.all_vars().iter().map(|v| v.elem_count()).sum()
}

/// Encodes `B × T_o` frames and stacks them into the history the network conditions on.
fn history(net: &DiffusionNet, b: usize, dtype: DType) -> Result<FrameFeatures> {
    let to = net.n_obs_steps();
    let obs = test_tensor(&[b * to, 3], 0.4)?.to_dtype(dtype)?;
    let f = net.encode_frames(
        &Frames {
            low_dim: Some(obs),
            images: vec![],
        },
        false,
    )?;
    let stack = |t: &Tensor| t.reshape((b, to, t.dim(1)?));
    let ts = net.n_short_steps();
    Ok(FrameFeatures {
        long: stack(&f.long)?,
        short: match &f.short {
            Some(s) => Some(stack(s)?.narrow(1, to - ts, ts)?),
            None => None,
        },
    })
}

#[test]
fn every_variant_predicts_noise_of_the_action_shape() -> Result<()> {
    let dev = Device::Cpu;
    for unet in [UnetType::Film, UnetType::CrossAttention] {
        for double in [None, Some(ShortRange::default())] {
            for extra in [0, 5] {
                let cfg = NetConfig {
                    extra_cond_dim: extra,
                    ..tiny(unet, double)
                };
                let map = VarMap::new();
                let net = DiffusionNet::new(&cfg, VarBuilder::from_varmap(&map, DType::F32, &dev))?;
                let h = history(&net, 4, DType::F32)?;
                let e = (extra > 0)
                    .then(|| Tensor::ones((4, extra), DType::F32, &dev))
                    .transpose()?;
                let cond = net.condition(&h, e.as_ref(), true)?;
                let n_tok = cfg.n_obs_steps + cfg.n_short_steps();
                match (&cond, unet) {
                    (Conditioning::Global(g), UnetType::Film) => {
                        assert_eq!(g.dims(), &[4, n_tok * net.feature_dim() + extra])
                    }
                    (Conditioning::Tokens(t), UnetType::CrossAttention) => {
                        assert_eq!(t.dims(), &[4, n_tok, net.feature_dim() + extra])
                    }
                    _ => panic!("{unet:?}: wrong conditioning kind"),
                }
                let noisy = Tensor::zeros((4, cfg.horizon, 2), DType::F32, &dev)?;
                let t = Tensor::new(&[0u32, 10, 50, 99], &dev)?;
                let eps = net.predict_noise(&noisy, &t, &cond, true)?;
                assert_eq!(
                    eps.dims(),
                    &[4, cfg.horizon, 2],
                    "{unet:?} {double:?} extra {extra}"
                );
                let v: Vec<f32> = eps.flatten_all()?.to_vec1()?;
                assert!(v.iter().all(|x| x.is_finite()));
            }
        }
    }
    Ok(())
}

#[test]
fn parameter_count_formula_matches_built_networks_and_pytorch() -> Result<()> {
    for unet in [UnetType::Film, UnetType::CrossAttention] {
        let cfg = tiny(unet, Some(ShortRange::default()));
        let map = VarMap::new();
        let net = DiffusionNet::new(
            &cfg,
            VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu),
        )?;
        let unet_vars: usize = map
            .data()
            .lock()
            .unwrap()
            .iter()
            .filter(|(k, _)| k.starts_with("unet."))
            .map(|(_, v)| v.elem_count())
            .sum();
        assert_eq!(
            ConditionalUnet1d::parameter_count(net.unet().config()),
            unet_vars,
            "{unet:?}"
        );
        assert!(count(&map) > unet_vars);
    }
    // Paper-size U-Nets, counted by bench/torch_reference.py's modules (PyTorch numel):
    // FiLM, D_a 2, global cond 132, dsed 128, [256, 512, 1024], k 5 → 64 873 346;
    // cross-attention, token dim 66, 8 heads → 129 227 650.
    let film = UnetConfig {
        input_dim: 2,
        down_dims: vec![256, 512, 1024],
        kernel_size: 5,
        n_groups: 8,
        diffusion_step_embed_dim: 128,
        kind: UnetKind::Film {
            global_cond_dim: 132,
            cond_predict_scale: true,
        },
    };
    assert_eq!(ConditionalUnet1d::parameter_count(&film), 64_873_346);
    let attn = UnetConfig {
        kind: UnetKind::CrossAttention {
            token_dim: 66,
            layout: TokenLayout::new(2, 2)?,
            n_heads: 8,
            dropout: 0.1,
        },
        ..film
    };
    assert_eq!(ConditionalUnet1d::parameter_count(&attn), 129_227_650);
    Ok(())
}

#[test]
fn whole_network_parameter_gradients_match_finite_differences() -> Result<()> {
    for unet in [UnetType::Film, UnetType::CrossAttention] {
        let cfg = NetConfig {
            horizon: 7,
            ..tiny(unet, Some(ShortRange::default()))
        };
        let map = VarMap::new();
        let net = DiffusionNet::new(
            &cfg,
            VarBuilder::from_varmap(&map, DType::F64, &Device::Cpu),
        )?;
        let noisy = test_tensor(&[2, 7, 2], 0.3)?;
        let t = Tensor::new(&[4u32, 71], &Device::Cpu)?;
        let pick = [
            "obs.long.low_dim.lin0.weight",
            "obs.short.low_dim.lin1.bias",
            "unet.down.0.res0.block0.conv.weight",
            "unet.up.0.upsample.conv.weight",
            "unet.final_conv.weight",
        ];
        let vars: Vec<(String, Var)> = {
            let data = map.data().lock().unwrap();
            pick.iter()
                .map(|n| {
                    (
                        n.to_string(),
                        data.get(*n)
                            .unwrap_or_else(|| panic!("{n} missing"))
                            .clone(),
                    )
                })
                .collect()
        };
        check_named_var_grads(
            || {
                let h = history(&net, 2, DType::F64)?;
                let c = net.condition(&h, None, false)?;
                net.predict_noise(&noisy, &t, &c, false)
            },
            &vars,
            1e-5,
        )?;
    }
    Ok(())
}

#[test]
fn double_encoder_tokens_and_short_range_dropout() -> Result<()> {
    let dev = Device::Cpu;
    for p in [1.0, 0.0] {
        let cfg = tiny(
            UnetType::CrossAttention,
            Some(ShortRange {
                n_short_steps: 2,
                dropout: p,
            }),
        );
        let map = VarMap::new();
        let net = DiffusionNet::new(&cfg, VarBuilder::from_varmap(&map, DType::F32, &dev))?;
        let null = Tensor::new(&[[0.5f32, -1.0, 2.0, 3.0]], &dev)?;
        map.data()
            .lock()
            .unwrap()
            .get("obs.null_token")
            .expect("null token")
            .set(&null)?;
        let h = history(&net, 3, DType::F32)?;
        let toks = match net.condition(&h, None, true)? {
            Conditioning::Tokens(t) => t,
            Conditioning::Global(_) => panic!("expected tokens"),
        };
        assert_eq!(toks.dims(), &[3, 3 + 2, 4]);
        let long = toks.narrow(1, 0, 3)?;
        let short = toks.narrow(1, 3, 2)?;
        assert_eq!(
            long.to_vec3::<f32>()?,
            h.long.to_vec3::<f32>()?,
            "long tokens pass unchanged"
        );
        let want = if p == 1.0 {
            null.unsqueeze(0)?.broadcast_as((3, 2, 4))?.contiguous()?
        } else {
            h.short.clone().unwrap()
        };
        assert_eq!(
            short.to_vec3::<f32>()?,
            want.to_vec3::<f32>()?,
            "dropout {p}"
        );
        // Evaluation never drops.
        if let Conditioning::Tokens(t) = net.condition(&h, None, false)? {
            assert_eq!(
                t.narrow(1, 3, 2)?.to_vec3::<f32>()?,
                h.short.clone().unwrap().to_vec3::<f32>()?
            );
        }
    }
    // The short-range encoder is independent of the long-range one.
    let map = VarMap::new();
    let net = DiffusionNet::new(
        &tiny(UnetType::Film, Some(ShortRange::default())),
        VarBuilder::from_varmap(&map, DType::F32, &dev),
    )?;
    let h = history(&net, 1, DType::F32)?;
    let (l, s) = (h.long.narrow(1, 1, 2)?, h.short.unwrap());
    assert_ne!(l.to_vec3::<f32>()?, s.to_vec3::<f32>()?);
    Ok(())
}

#[test]
fn image_networks_encode_frames_with_crops() -> Result<()> {
    let dev = Device::Cpu;
    for kind in [ImageEncoderKind::SmallCnn, ImageEncoderKind::ResNet18] {
        let cfg = NetConfig {
            cameras: CameraConfig {
                count: 2,
                height: 40,
                width: 44,
                crop_height: 32,
                crop_width: 36,
            },
            image_encoder: kind,
            ..tiny(UnetType::CrossAttention, Some(ShortRange::default()))
        };
        let map = VarMap::new();
        let net = DiffusionNet::new(&cfg, VarBuilder::from_varmap(&map, DType::F32, &dev))?;
        assert_eq!(net.feature_dim(), 2 * 64 + 4);
        let img = ((test_tensor(&[2, 3, 40, 44], 0.1)?.to_dtype(DType::F32)? + 1.0)? * 0.5)?;
        let frames = Frames {
            low_dim: Some(Tensor::zeros((2, 3), DType::F32, &dev)?),
            images: vec![img.clone(), img.clone()],
        };
        let eval_a = net.encode_frames(&frames, false)?.long.to_vec2::<f32>()?;
        let eval_b = net.encode_frames(&frames, false)?.long.to_vec2::<f32>()?;
        assert_eq!(eval_a.len(), 2);
        assert_eq!(eval_a, eval_b, "{kind:?}: center crops are deterministic");
        let train = net.encode_frames(&frames, true)?.long.to_vec2::<f32>()?;
        assert_ne!(train, eval_a, "{kind:?}: random crops change the features");
        let bad = Frames {
            low_dim: frames.low_dim.clone(),
            images: vec![img],
        };
        assert!(
            net.encode_frames(&bad, false).is_err(),
            "one camera missing"
        );
    }
    Ok(())
}

#[test]
fn invalid_configs_are_rejected_with_their_values() {
    let cfg = NetConfig {
        double_encoder: Some(ShortRange {
            n_short_steps: 5,
            dropout: 0.3,
        }),
        ..NetConfig::default()
    };
    let map = VarMap::new();
    let err = DiffusionNet::new(
        &cfg,
        VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("n_short_steps 5") && err.contains("n_obs_steps 2"),
        "{err}"
    );
    let cfg = NetConfig {
        down_dims: vec![64, 100],
        ..NetConfig::default()
    };
    assert!(cfg
        .validate()
        .unwrap_err()
        .to_string()
        .contains("[64, 100]"));
    let json = serde_json::to_string(&NetConfig::paper_image(10, 16, 2, 12)).unwrap();
    let back: NetConfig = serde_json::from_str(&json).unwrap();
    assert_eq!(back, NetConfig::paper_image(10, 16, 2, 12));
    assert_eq!(back.horizon, 26);
}
