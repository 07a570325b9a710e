//! Checkpoints: one directory per checkpoint, written atomically.
//!
//! ```text
//! <dir>/model.safetensors      ema.<param> (inference weights) and raw.<param> (training weights)
//! <dir>/optimizer.safetensors  m.<param>, v.<param> (AdamW moments)
//! <dir>/config.json            CheckpointMeta: model + train config, normalizer, T_o, T_p,
//!                              horizon, dataset hash, epoch/step, val loss, RNG state, version
//! ```
//! A checkpoint is first written to a hidden temporary directory beside the target and then
//! renamed into place, so a crash never leaves a half-written checkpoint under the final name.
//! Loading checks every tensor's presence and shape against the model built from the stored
//! config and reports the first problem with a typed [`PolicyError`].

use std::collections::HashMap;
use std::fs;
use std::path::{Path, PathBuf};

use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use serde::{Deserialize, Serialize};

use crate::config::{ModelConfig, TrainConfig};
use crate::error::{PolicyError, Result};
use crate::train::data::Normalization;
use crate::train::rng::SeededRng;

/// File with the weights.
pub const MODEL_FILE: &str = "model.safetensors";
/// File with the optimizer state.
pub const OPTIMIZER_FILE: &str = "optimizer.safetensors";
/// File with the metadata.
pub const CONFIG_FILE: &str = "config.json";
/// Name of the most recent checkpoint inside a run's checkpoint directory.
pub const LATEST: &str = "latest";

/// One epoch of the training log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochRecord {
    /// Epoch index (0-based).
    pub epoch: usize,
    /// Optimizer steps done after this epoch.
    pub global_step: u64,
    /// Mean training ε-MSE of the epoch (normalized units).
    pub train_loss: f64,
    /// Validation DDIM action MSE (raw action units, full horizon), if validated this epoch.
    pub val_ddim_mse: Option<f64>,
    /// Learning rate of the epoch's last step.
    pub lr: f64,
}

/// A kept top-k checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TopKEntry {
    /// Directory name inside the run's checkpoint directory.
    pub dir_name: String,
    /// Its validation DDIM MSE.
    pub val_ddim_mse: f64,
    /// Its epoch.
    pub epoch: usize,
}

/// The content of `config.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(bound(
    serialize = "C: Serialize",
    deserialize = "C: serde::de::DeserializeOwned"
))]
pub struct CheckpointMeta<C> {
    /// olx-policy version that wrote it.
    pub olx_version: String,
    /// Network config (rebuilds the model).
    pub model: C,
    /// Training config.
    pub train: TrainConfig,
    /// Normalizers fitted on the dataset.
    pub normalization: Normalization,
    /// `T_o`.
    pub n_obs_steps: usize,
    /// `T_p = T − T_o + 1`, number of predicted future actions (the newest included).
    pub n_pred_steps: usize,
    /// `T`.
    pub horizon: usize,
    /// `D_a`.
    pub action_dim: usize,
    /// Hash of the training dataset.
    pub dataset_hash: Option<String>,
    /// The dataset keys the policy was trained on (low-dim keys in concatenation order,
    /// image and conditioning keys), when the training source named them; `None` in
    /// checkpoints written before this field existed.
    #[serde(default)]
    pub inputs: Option<crate::train::SourceKeys>,
    /// Epochs completed.
    pub epochs_done: usize,
    /// Optimizer steps done.
    pub global_step: u64,
    /// EMA updates done.
    pub ema_updates: u64,
    /// Validation DDIM MSE of this checkpoint, if validated.
    pub val_ddim_mse: Option<f64>,
    /// State of the training RNG after the last completed epoch.
    pub rng: SeededRng,
    /// Training log up to here.
    pub history: Vec<EpochRecord>,
    /// The top-k checkpoints kept so far.
    pub top_k: Vec<TopKEntry>,
}

/// The version string written into checkpoints.
pub fn olx_version() -> String {
    env!("CARGO_PKG_VERSION").to_string()
}

fn named(prefix: &str, ts: &[(String, Tensor)]) -> HashMap<String, Tensor> {
    ts.iter()
        .map(|(n, t)| (format!("{prefix}{n}"), t.clone()))
        .collect()
}

/// Writes a checkpoint directory atomically (temp dir + rename, replacing an existing one).
///
/// `raw` and `ema` are the training and averaged weights by parameter name; `optimizer` the
/// moment tensors (already prefixed `m.`/`v.`). Errors on I/O failures, naming the path.
pub fn save<C: ModelConfig>(
    dir: &Path,
    meta: &CheckpointMeta<C>,
    raw: &[(String, Tensor)],
    ema: &[(String, Tensor)],
    optimizer: &[(String, Tensor)],
) -> Result<()> {
    write_dir_atomic(dir, |tmp| {
        let mut weights = named("raw.", raw);
        weights.extend(named("ema.", ema));
        let p = tmp.join(MODEL_FILE);
        candle_core::safetensors::save(&weights, &p).map_err(|e| PolicyError::CorruptFile {
            path: p.clone(),
            message: format!("writing failed: {e}"),
        })?;
        let p = tmp.join(OPTIMIZER_FILE);
        let opt: HashMap<String, Tensor> = optimizer.iter().cloned().collect();
        candle_core::safetensors::save(&opt, &p).map_err(|e| PolicyError::CorruptFile {
            path: p.clone(),
            message: format!("writing failed: {e}"),
        })?;
        let p = tmp.join(CONFIG_FILE);
        let json = serde_json::to_string_pretty(meta).map_err(|e| PolicyError::CorruptFile {
            path: p.clone(),
            message: format!("serializing failed: {e}"),
        })?;
        fs::write(&p, json).map_err(|e| PolicyError::io(&p, e))
    })
}

/// Makes folder `dir` atomically: `fill` writes its files into a fresh temporary folder
/// beside it, which then replaces `dir` (an existing one is moved aside first, as a folder
/// cannot be renamed over a non-empty one). A crash leaves the old folder or the new one.
/// Errors: those of `fill`, and [`PolicyError::Io`] naming the folder that failed.
pub(crate) fn write_dir_atomic(dir: &Path, fill: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let parent = match dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "checkpoint".into());
    fs::create_dir_all(parent).map_err(|e| PolicyError::io(parent, e))?;
    let tmp = parent.join(format!(".{name}.tmp-{}", std::process::id()));
    if tmp.exists() {
        fs::remove_dir_all(&tmp).map_err(|e| PolicyError::io(&tmp, e))?;
    }
    fs::create_dir_all(&tmp).map_err(|e| PolicyError::io(&tmp, e))?;
    fill(&tmp)?;
    let old = parent.join(format!(".{name}.old-{}", std::process::id()));
    if dir.exists() {
        fs::rename(dir, &old).map_err(|e| PolicyError::io(dir, e))?;
    }
    fs::rename(&tmp, dir).map_err(|e| PolicyError::io(dir, e))?;
    if old.exists() {
        fs::remove_dir_all(&old).map_err(|e| PolicyError::io(&old, e))?;
    }
    Ok(())
}

fn require(dir: &Path, file: &str) -> Result<PathBuf> {
    let p = dir.join(file);
    if !p.is_file() {
        return Err(PolicyError::MissingFile {
            dir: dir.to_path_buf(),
            file: file.to_string(),
        });
    }
    Ok(p)
}

/// Reads `config.json` of a checkpoint. Errors: missing directory or file, bad JSON (with the
/// parser's message, e.g. the missing key).
pub fn read_meta<C: ModelConfig>(dir: &Path) -> Result<CheckpointMeta<C>> {
    let p = require(dir, CONFIG_FILE)?;
    let s = fs::read_to_string(&p).map_err(|e| PolicyError::io(&p, e))?;
    serde_json::from_str(&s).map_err(|e| PolicyError::CorruptFile {
        path: p,
        message: e.to_string(),
    })
}

/// Reads a safetensors file of a checkpoint into named tensors on `device`.
pub fn read_tensors(dir: &Path, file: &str, device: &Device) -> Result<HashMap<String, Tensor>> {
    let p = require(dir, file)?;
    candle_core::safetensors::load(&p, device).map_err(|e| PolicyError::CorruptFile {
        path: p,
        message: e.to_string(),
    })
}

/// Takes `<prefix><name>` from `tensors`, checking that it exists and has shape `dims`.
pub fn take_checked(
    tensors: &HashMap<String, Tensor>,
    path: &Path,
    key: &str,
    dims: &[usize],
) -> Result<Tensor> {
    let t = tensors.get(key).ok_or_else(|| PolicyError::MissingTensor {
        path: path.to_path_buf(),
        name: key.to_string(),
    })?;
    if t.dims() != dims {
        return Err(PolicyError::TensorShapeMismatch {
            path: path.to_path_buf(),
            name: key.to_string(),
            expected: dims.to_vec(),
            found: t.dims().to_vec(),
        });
    }
    Ok(t.to_dtype(candle_core::DType::F32)?)
}

/// Sets every variable of `varmap` from `tensors[prefix + name]`, checking names and shapes.
pub fn load_into_varmap(
    varmap: &VarMap,
    tensors: &HashMap<String, Tensor>,
    path: &Path,
    prefix: &str,
) -> Result<()> {
    let data = varmap.data().lock().map_err(|_| PolicyError::CorruptFile {
        path: path.to_path_buf(),
        message: "variable map lock poisoned".into(),
    })?;
    let mut names: Vec<&String> = data.keys().collect();
    names.sort();
    for n in names {
        let var = &data[n];
        let t = take_checked(
            tensors,
            path,
            &format!("{prefix}{n}"),
            var.as_tensor().dims(),
        )?;
        var.set(&t)?;
    }
    Ok(())
}

/// A model rebuilt from a checkpoint directory.
pub struct LoadedModel<C: ModelConfig> {
    /// The network with the requested weights.
    pub model: C::Model,
    /// Its variables.
    pub varmap: VarMap,
    /// The checkpoint metadata.
    pub meta: CheckpointMeta<C>,
}

/// Which weights to load from `model.safetensors`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WeightSet {
    /// The EMA weights (inference).
    Ema,
    /// The raw training weights.
    Raw,
}

impl WeightSet {
    fn prefix(self) -> &'static str {
        match self {
            WeightSet::Ema => "ema.",
            WeightSet::Raw => "raw.",
        }
    }
}

/// A model rebuilt from a checkpoint directory with its weights as constants, for inference
/// (see [`load_frozen_model`]).
pub struct FrozenModel<C: ModelConfig> {
    /// The network, its parameters constants (no gradients, prepared weights kept).
    pub model: C::Model,
    /// The checkpoint metadata.
    pub meta: CheckpointMeta<C>,
}

/// [`load_model`] for inference: the network's parameters are constants, not training
/// variables, so layers that multiply by a reordered or assembled copy of their weight make it
/// once and keep it (`nn::Conv1d`, `nn::Upsample1d`) instead of at every call. The outputs are
/// those of [`load_model`]'s network. Errors: those of [`load_model`].
pub fn load_frozen_model<C: ModelConfig>(
    dir: &Path,
    which: WeightSet,
    device: &Device,
) -> Result<FrozenModel<C>> {
    let loaded = load_model::<C>(dir, which, device)?;
    let constants: HashMap<String, Tensor> = {
        let data = loaded
            .varmap
            .data()
            .lock()
            .map_err(|_| PolicyError::CorruptFile {
                path: dir.join(MODEL_FILE),
                message: "variable map lock poisoned".into(),
            })?;
        data.iter()
            .map(|(name, var)| (name.clone(), var.as_tensor().detach()))
            .collect()
    };
    let vb = candle_nn::VarBuilder::from_tensors(constants, candle_core::DType::F32, device);
    Ok(FrozenModel {
        model: loaded.meta.model.build(vb)?,
        meta: loaded.meta,
    })
}

/// Rebuilds the model stored in `dir` and loads its `which` weights. Errors: a missing file, a
/// corrupt file, a missing tensor or a shape mismatch, each naming the file and tensor.
pub fn load_model<C: ModelConfig>(
    dir: &Path,
    which: WeightSet,
    device: &Device,
) -> Result<LoadedModel<C>> {
    let meta: CheckpointMeta<C> = read_meta(dir)?;
    let varmap = VarMap::new();
    let vb = crate::train::init::SeededVarMap::var_builder(&varmap, 0, device);
    let model = meta.model.build(vb)?;
    let tensors = read_tensors(dir, MODEL_FILE, device)?;
    load_into_varmap(&varmap, &tensors, &dir.join(MODEL_FILE), which.prefix())?;
    Ok(LoadedModel {
        model,
        varmap,
        meta,
    })
}
