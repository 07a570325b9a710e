//! Export of a checkpoint's FiLM U-Net under diffusion_policy's parameter names, so that a
//! PyTorch user can load olx weights into `ConditionalUnet1D`
//! (`diffusion_policy/model/diffusion/conditional_unet1d.py`) with `load_state_dict(strict=True)`.
//!
//! [`export_diffusion_policy_unet`] writes two files into a directory:
//!
//! ```text
//! unet.safetensors   the U-Net's weights, named as ConditionalUnet1D's state_dict names them
//!                    (prefix them with `model.` for DiffusionUnetLowdimPolicy's state_dict)
//! unet.json          DpUnetExport: ConditionalUnet1D's constructor arguments, T, T_o, the
//!                    normalizer (diffusion_policy's LinearNormalizer "limits" scale and offset),
//!                    the noise scheduler and what the global conditioning holds
//! ```
//!
//! The two U-Nets share their layout: olx's [`crate::unet::ConditionalUnet1d`] follows
//! `ConditionalUnet1D` layer for layer (the conditioning is `[step embedding | global]` in the
//! same order, tensors are in PyTorch's layouts), so the export renames and does not reshape.
//! Only the FiLM variant has a diffusion_policy counterpart; the cross-attention U-Net of the
//! paper's double encoder does not. The observation encoder is not part of the U-Net: for a
//! low-dim policy with the identity encoder (the default) the global conditioning is exactly
//! diffusion_policy's `obs_as_global_cond` input, the normalized observations of the `T_o`
//! frames flattened frame-major ([`DpUnetExport::lowdim_global_cond`]).
//!
//! ```no_run
//! use olx_policy::checkpoint::WeightSet;
//! use olx_policy::export::export_diffusion_policy_unet;
//!
//! let e = export_diffusion_policy_unet(
//!     "runs/policy/checkpoints/latest".as_ref(),
//!     "export/dp".as_ref(),
//!     WeightSet::Ema,
//! )?;
//! println!("{} tensors, global_cond_dim {}", e.tensors, e.config.kwargs.global_cond_dim);
//! # Ok::<(), olx_policy::error::PolicyError>(())
//! ```
//! `scripts/check_dp_export.py` loads such an export into diffusion_policy's class and
//! compares its output with olx's on a reference batch the export writes beside it.

use std::collections::HashMap;
use std::fs;
use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor};
use serde::{Deserialize, Serialize};

use crate::checkpoint::{self, WeightSet, MODEL_FILE};
use crate::encoder::LowDimEncoderKind;
use crate::error::{PolicyError, Result};
use crate::net::{NetConfig, UnetType};
use crate::nn::rng::SharedRng;
use crate::scheduler::SchedulerConfig;
use crate::train::Normalization;
use crate::unet::UnetCond;

/// Name of the exported weights file.
pub const DP_WEIGHTS_FILE: &str = "unet.safetensors";
/// Name of the reference batch: `sample` `(B, T, D_a)`, `timestep` `(B,)` (i64),
/// `global_cond` `(B, global_cond_dim)` and olx's U-Net `output` `(B, T, D_a)` on them.
pub const DP_REFERENCE_FILE: &str = "unet_reference.safetensors";
/// Name of the exported description.
pub const DP_CONFIG_FILE: &str = "unet.json";
/// The class the export loads into.
pub const DP_UNET_CLASS: &str =
    "diffusion_policy.model.diffusion.conditional_unet1d.ConditionalUnet1D";

/// `ConditionalUnet1D.__init__`'s arguments.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DpUnetKwargs {
    /// Action width `D_a`.
    pub input_dim: usize,
    /// Always `None`: olx has no local conditioning.
    pub local_cond_dim: Option<usize>,
    /// Width of the global conditioning vector.
    pub global_cond_dim: usize,
    /// Diffusion-step embedding width.
    pub diffusion_step_embed_dim: usize,
    /// Stage widths.
    pub down_dims: Vec<usize>,
    /// Convolution kernel size.
    pub kernel_size: usize,
    /// GroupNorm groups.
    pub n_groups: usize,
    /// FiLM scale and bias (`true`) or bias only.
    pub cond_predict_scale: bool,
}

/// The content of `unet.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DpUnetExport {
    /// The Python class (`DP_UNET_CLASS`).
    pub target: String,
    /// Its constructor arguments.
    pub kwargs: DpUnetKwargs,
    /// `"ema"` or `"raw"`: which of the checkpoint's weights were exported.
    pub weights: String,
    /// Denoised actions `T` (diffusion_policy's `horizon`).
    pub horizon: usize,
    /// `T_o` (`n_obs_steps`).
    pub n_obs_steps: usize,
    /// Low-dim observation width per frame.
    pub obs_dim: usize,
    /// True when the global conditioning is diffusion_policy's low-dim `obs_as_global_cond`
    /// input: the normalized observations of the `T_o` frames, flattened frame-major (an
    /// identity low-dim encoder, no cameras, no double encoder, no extra conditioning).
    /// Otherwise it is olx's encoder features, which diffusion_policy cannot compute.
    pub lowdim_global_cond: bool,
    /// The normalizers (`x_n = x·scale + offset`, as diffusion_policy's LinearNormalizer).
    pub normalizer: Normalization,
    /// The noise scheduler (the subset of diffusers' `DDPMScheduler` config olx uses).
    pub noise_scheduler: SchedulerConfig,
    /// The checkpoint it came from.
    pub source: PathBuf,
}

/// What [`export_diffusion_policy_unet`] wrote.
#[derive(Debug, Clone)]
pub struct DpExportReport {
    /// The weights file.
    pub weights: PathBuf,
    /// The description file.
    pub config_file: PathBuf,
    /// The reference batch ([`DP_REFERENCE_FILE`]).
    pub reference: PathBuf,
    /// Its content.
    pub config: DpUnetExport,
    /// Number of exported tensors.
    pub tensors: usize,
}

/// diffusion_policy's name of the olx U-Net parameter `name` (relative to the U-Net, without
/// the network's `unet.` prefix), or `None` when diffusion_policy's U-Net has no such
/// parameter (e.g. the cross-attention blocks).
///
/// ```
/// use olx_policy::export::dp_unet_name;
/// assert_eq!(
///     dp_unet_name("down.1.res0.block0.norm.weight").as_deref(),
///     Some("down_modules.1.0.blocks.0.block.1.weight")
/// );
/// assert_eq!(dp_unet_name("final_conv.bias").as_deref(), Some("final_conv.1.bias"));
/// assert_eq!(dp_unet_name("down.0.res0.attn.q.weight"), None);
/// ```
pub fn dp_unet_name(name: &str) -> Option<String> {
    let (head, leaf) = name.rsplit_once('.')?;
    if leaf != "weight" && leaf != "bias" {
        return None;
    }
    let parts: Vec<&str> = head.split('.').collect();
    let module = match parts.as_slice() {
        ["step_encoder", "lin0"] => "diffusion_step_encoder.1".to_string(),
        ["step_encoder", "lin1"] => "diffusion_step_encoder.3".to_string(),
        ["down", i, "downsample", "conv"] => format!("down_modules.{}.2.conv", index(i)?),
        ["up", j, "upsample", "conv"] => format!("up_modules.{}.2.conv", index(j)?),
        ["down", i, res, rest @ ..] => {
            format!(
                "down_modules.{}.{}.{}",
                index(i)?,
                res_index(res)?,
                res_block(rest)?
            )
        }
        ["up", j, res, rest @ ..] => {
            format!(
                "up_modules.{}.{}.{}",
                index(j)?,
                res_index(res)?,
                res_block(rest)?
            )
        }
        ["mid", k, rest @ ..] => format!("mid_modules.{}.{}", index(k)?, res_block(rest)?),
        ["final_block", "conv"] => "final_conv.0.block.0".to_string(),
        ["final_block", "norm"] => "final_conv.0.block.1".to_string(),
        ["final_conv"] => "final_conv.1".to_string(),
        _ => return None,
    };
    Some(format!("{module}.{leaf}"))
}

fn index(s: &str) -> Option<usize> {
    s.parse().ok()
}

fn res_index(s: &str) -> Option<usize> {
    match s {
        "res0" => Some(0),
        "res1" => Some(1),
        _ => None,
    }
}

/// A FiLM residual block's module path: `blocks.{0,1}.block.{0,1}`, `cond_encoder.1`,
/// `residual_conv`.
fn res_block(rest: &[&str]) -> Option<String> {
    let conv_block = |b: usize, layer: &str| {
        let l = match layer {
            "conv" => 0,
            "norm" => 1,
            _ => return None,
        };
        Some(format!("blocks.{b}.block.{l}"))
    };
    match rest {
        ["block0", layer] => conv_block(0, layer),
        ["block1", layer] => conv_block(1, layer),
        ["cond_proj"] => Some("cond_encoder.1".to_string()),
        ["residual"] => Some("residual_conv".to_string()),
        _ => None,
    }
}

/// Writes the U-Net of the checkpoint `checkpoint` (a directory such as `…/checkpoints/latest`)
/// into `out_dir` as `unet.safetensors` + `unet.json` (see the module docs), each file written
/// to a temporary name and renamed into place. `which` picks the EMA (inference) or the raw
/// training weights.
///
/// Errors: the checkpoint's errors ([`PolicyError::MissingFile`], [`PolicyError::CorruptFile`]);
/// [`PolicyError::InvalidConfig`] for a cross-attention U-Net (diffusion_policy has none) or a
/// U-Net parameter without a diffusion_policy name; [`PolicyError::Io`] when writing fails.
pub fn export_diffusion_policy_unet(
    checkpoint: &Path,
    out_dir: &Path,
    which: WeightSet,
) -> Result<DpExportReport> {
    let meta = checkpoint::read_meta::<NetConfig>(checkpoint)?;
    let net = &meta.model;
    if net.unet != UnetType::Film {
        return Err(PolicyError::config(
            "unet",
            format!("{:?}", net.unet),
            "diffusion_policy's ConditionalUnet1D is the FiLM U-Net; the cross-attention \
             U-Net has no counterpart there",
        ));
    }
    let tensors = checkpoint::read_tensors(checkpoint, MODEL_FILE, &Device::Cpu)?;
    let prefix = match which {
        WeightSet::Ema => "ema.unet.",
        WeightSet::Raw => "raw.unet.",
    };
    let mut out: HashMap<String, Tensor> = HashMap::new();
    for (name, t) in &tensors {
        let Some(ours) = name.strip_prefix(prefix) else {
            continue;
        };
        let theirs = dp_unet_name(ours).ok_or_else(|| {
            PolicyError::config(
                "unet parameter",
                ours,
                "has no counterpart in diffusion_policy's ConditionalUnet1D",
            )
        })?;
        out.insert(theirs, t.to_dtype(DType::F32)?);
    }
    let key = format!("{prefix}down.0.res0.cond_proj.weight");
    let cond_in = tensors
        .get(&key)
        .ok_or_else(|| PolicyError::MissingTensor {
            path: checkpoint.join(MODEL_FILE),
            name: key.clone(),
        })?;
    let global_cond_dim = cond_in.dim(1)? - net.diffusion_step_embed_dim;
    let config = DpUnetExport {
        target: DP_UNET_CLASS.to_string(),
        kwargs: DpUnetKwargs {
            input_dim: net.action_dim,
            local_cond_dim: None,
            global_cond_dim,
            diffusion_step_embed_dim: net.diffusion_step_embed_dim,
            down_dims: net.down_dims.clone(),
            kernel_size: net.kernel_size,
            n_groups: net.n_groups,
            cond_predict_scale: net.cond_predict_scale,
        },
        weights: match which {
            WeightSet::Ema => "ema",
            WeightSet::Raw => "raw",
        }
        .to_string(),
        horizon: net.horizon,
        n_obs_steps: net.n_obs_steps,
        obs_dim: net.low_dim,
        lowdim_global_cond: net.low_dim_encoder == LowDimEncoderKind::Identity
            && net.cameras.count == 0
            && net.double_encoder.is_none()
            && net.extra_cond_dim == 0,
        normalizer: meta.normalization.clone(),
        noise_scheduler: meta.train.scheduler.clone(),
        source: checkpoint.to_path_buf(),
    };
    let reference = reference_batch(checkpoint, which, &config)?;
    fs::create_dir_all(out_dir).map_err(|e| PolicyError::io(out_dir, e))?;
    let weights = out_dir.join(DP_WEIGHTS_FILE);
    save_atomic(&out, &weights)?;
    save_atomic(&reference, &out_dir.join(DP_REFERENCE_FILE))?;
    let config_file = out_dir.join(DP_CONFIG_FILE);
    let json = serde_json::to_string_pretty(&config).map_err(|e| PolicyError::CorruptFile {
        path: config_file.clone(),
        message: format!("serializing failed: {e}"),
    })?;
    let tmp = out_dir.join(format!(".{DP_CONFIG_FILE}.tmp-{}", std::process::id()));
    fs::write(&tmp, json).map_err(|e| PolicyError::io(&tmp, e))?;
    fs::rename(&tmp, &config_file).map_err(|e| PolicyError::io(&config_file, e))?;
    Ok(DpExportReport {
        reference: out_dir.join(DP_REFERENCE_FILE),
        weights,
        config_file,
        config,
        tensors: out.len(),
    })
}

/// A fixed batch of two (timesteps 0 and 57 of the schedule, smooth deterministic inputs) and
/// the U-Net's prediction on it, computed by the checkpoint's own network.
fn reference_batch(
    checkpoint: &Path,
    which: WeightSet,
    config: &DpUnetExport,
) -> Result<HashMap<String, Tensor>> {
    let loaded = checkpoint::load_model::<NetConfig>(checkpoint, which, &Device::Cpu)?;
    let (b, t, da, g) = (
        2,
        config.horizon,
        config.kwargs.input_dim,
        config.kwargs.global_cond_dim,
    );
    let wave = |n: usize, phase: f32| -> Vec<f32> {
        (0..n).map(|i| (0.37 * i as f32 + phase).sin()).collect()
    };
    let sample = Tensor::from_vec(wave(b * t * da, 0.1), (b, t, da), &Device::Cpu)?;
    let last = config.noise_scheduler.num_train_timesteps.saturating_sub(1) as i64;
    let timestep = Tensor::from_vec(vec![0i64, 57.min(last)], b, &Device::Cpu)?;
    let global_cond = Tensor::from_vec(wave(b * g, 0.7), (b, g), &Device::Cpu)?;
    let output = loaded.model.unet().forward(
        &sample,
        &timestep,
        UnetCond::Global(&global_cond),
        false,
        &SharedRng::new(0),
    )?;
    Ok(HashMap::from([
        ("sample".to_string(), sample),
        ("timestep".to_string(), timestep),
        ("global_cond".to_string(), global_cond),
        ("output".to_string(), output),
    ]))
}

/// Writes `tensors` to `path` through a temporary file renamed into place.
fn save_atomic(tensors: &HashMap<String, Tensor>, path: &Path) -> Result<()> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
    candle_core::safetensors::save(tensors, &tmp).map_err(|e| PolicyError::CorruptFile {
        path: tmp.clone(),
        message: format!("writing failed: {e}"),
    })?;
    fs::rename(&tmp, path).map_err(|e| PolicyError::io(path, e))
}
