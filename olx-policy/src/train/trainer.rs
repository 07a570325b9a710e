//! The training loop.
//!
//! Per optimizer step on a batch of `B` windows: encode the `B·T_o` frames, build the
//! conditioning, draw `t ~ U{0..N−1}` and `ε ~ N(0, I)` of shape `(B, T, D_a)` from the seeded
//! RNG, noise the normalized actions, and minimize `mean((ε̂ − ε)²)` over all `T` positions
//! (past-token prediction is the full-horizon loss). Then clip the global gradient norm, step
//! AdamW at the cosine-with-warmup learning rate, and update the EMA.
//!
//! Every `val_every` epochs the EMA model samples the fixed validation batch with DDIM (fixed
//! noise) and the MSE against the true actions (raw units, full horizon) is recorded; every
//! `checkpoint_every` epochs a checkpoint is written to `<out>/checkpoints/`: `latest` always,
//! and `epoch=EEEE-val_ddim_mse=X` while it ranks in the top k. A run resumed from a checkpoint
//! continues bit-exactly on CPU: the trainer's RNG (shuffles, timesteps, noise) is saved in the
//! checkpoint, and the network's own generator (random crops, dropouts) is reseeded before every
//! step from `(seed, global_step)` (stream [`NET_RNG_STREAM`]), so it needs no saving.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use indicatif::{ProgressBar, ProgressStyle};

use super::data::{Batch, BatchSource, Normalization};
use super::init::SeededVarMap;
use super::optim::{clip_grad_norm, cosine_with_warmup, AdamW, Ema};
use super::rng::SeededRng;
use super::zarr_source::SourceKeys;
use crate::autocast::with_autocast;
use crate::checkpoint::{self, CheckpointMeta, EpochRecord, TopKEntry, WeightSet};
use crate::config::{ModelConfig, TrainConfig};
use crate::error::{PolicyError, Result};
use crate::noise_model::{FrameFeatures, Frames, NoiseModel};
use crate::policy::sample_ddim;
use crate::scheduler::{Ddim, NoiseSchedule};

/// Name of the [`SeededRng::stream_seed`] stream that reseeds the network's own randomness
/// (random crops, short-range and attention dropout) before every optimizer step.
pub const NET_RNG_STREAM: &str = "net";

/// What a training run did.
#[derive(Debug, Clone)]
pub struct TrainReport {
    /// Epochs completed in total (including those before a resume).
    pub epochs_done: usize,
    /// Optimizer steps in total.
    pub global_step: u64,
    /// The per-epoch log.
    pub history: Vec<EpochRecord>,
    /// The best kept checkpoint, if any was validated.
    pub best: Option<TopKEntry>,
    /// The `latest` checkpoint directory.
    pub latest: PathBuf,
}

/// Encodes a batch's observation windows: normalizes low-dim obs, folds time into the batch,
/// encodes, and stacks the features back into `(B, T_o, F)` (and the newest `T_s` short-range
/// features `(B, T_s, F_s)`).
pub(crate) fn encode_window<M: NoiseModel>(
    model: &M,
    norm: &Normalization,
    low_dim: Option<&Tensor>,
    images: &[Tensor],
    train: bool,
) -> Result<FrameFeatures> {
    let t_o = model.n_obs_steps();
    let b = match (low_dim, images.first()) {
        (Some(x), _) => x.dim(0)?,
        (None, Some(im)) => im.dim(0)?,
        (None, None) => {
            return Err(PolicyError::ShapeMismatch {
                what: "observation batch".into(),
                expected: "low-dim observations or images".into(),
                found: "neither".into(),
            })
        }
    };
    let check_t = |what: &str, t: &Tensor| -> Result<()> {
        if t.dims().len() < 2 || t.dim(0)? != b || t.dim(1)? != t_o {
            return Err(PolicyError::ShapeMismatch {
                what: what.to_string(),
                expected: format!("({b}, T_o = {t_o}, ...)"),
                found: format!("{:?}", t.dims()),
            });
        }
        Ok(())
    };
    let low_dim = match low_dim {
        Some(x) => {
            check_t("low-dim observation batch", x)?;
            let x = match &norm.low_dim {
                Some(n) => n.normalize(x)?,
                None => x.clone(),
            };
            Some(x.flatten_to(1)?)
        }
        None => None,
    };
    let mut ims = Vec::with_capacity(images.len());
    for (i, im) in images.iter().enumerate() {
        check_t(&format!("image batch of camera {i}"), im)?;
        ims.push(im.flatten_to(1)?);
    }
    let feats = model.encode_frames(
        &Frames {
            low_dim,
            images: ims,
        },
        train,
    )?;
    stack_history(model, &feats, b)
}

/// Reshapes per-frame features of `B·T_o` frames `(B·T_o, F)` into the history layout.
pub(crate) fn stack_history<M: NoiseModel>(
    model: &M,
    feats: &FrameFeatures,
    b: usize,
) -> Result<FrameFeatures> {
    let t_o = model.n_obs_steps();
    let long = feats.long.reshape((b, t_o, ()))?;
    let short = match &feats.short {
        Some(s) => {
            let t_s = model.n_short_steps().min(t_o);
            Some(s.reshape((b, t_o, ()))?.narrow(1, t_o - t_s, t_s)?)
        }
        None => None,
    };
    Ok(FrameFeatures { long, short })
}

fn var_list(varmap: &VarMap) -> Result<BTreeMap<String, candle_core::Var>> {
    let data = varmap.data().lock().map_err(|_| PolicyError::NonFinite {
        what: "variable map lock poisoned".into(),
    })?;
    Ok(data.iter().map(|(k, v)| (k.clone(), v.clone())).collect())
}

/// A diffusion-policy training run (see the module doc).
pub struct Trainer<C: ModelConfig> {
    model_cfg: C,
    cfg: TrainConfig,
    device: Device,
    model: C::Model,
    ema_varmap: VarMap,
    ema_model: C::Model,
    opt: AdamW,
    ema: Option<Ema>,
    schedule: NoiseSchedule,
    ddim: Ddim,
    norm: Normalization,
    dataset_hash: Option<String>,
    inputs: Option<SourceKeys>,
    rng: SeededRng,
    epochs_done: usize,
    history: Vec<EpochRecord>,
    top_k: Vec<TopKEntry>,
    out_dir: PathBuf,
    bar: Option<ProgressBar>,
}

impl<C: ModelConfig> Trainer<C> {
    /// A fresh run writing checkpoints under `out_dir/checkpoints`. Weights are initialized from
    /// `cfg.seed`; normalizers are fitted on `train`. Errors on an invalid config or if the model
    /// does not build.
    pub fn new(
        model_cfg: C,
        cfg: TrainConfig,
        train: &dyn BatchSource,
        out_dir: impl AsRef<Path>,
        device: Device,
    ) -> Result<Self> {
        cfg.validate()?;
        let norm = train.normalization()?;
        Self::build(
            model_cfg,
            cfg,
            norm,
            train.dataset_hash(),
            train.source_keys(),
            out_dir.as_ref(),
            device,
        )
    }

    fn build(
        model_cfg: C,
        cfg: TrainConfig,
        norm: Normalization,
        dataset_hash: Option<String>,
        inputs: Option<SourceKeys>,
        out_dir: &Path,
        device: Device,
    ) -> Result<Self> {
        let varmap = VarMap::new();
        let model = model_cfg.build(SeededVarMap::var_builder(&varmap, cfg.seed, &device))?;
        let ema_varmap = VarMap::new();
        let ema_model =
            model_cfg.build(SeededVarMap::var_builder(&ema_varmap, cfg.seed, &device))?;
        let action_dim = model.action_dim();
        if norm.action.dim() != action_dim {
            return Err(PolicyError::ShapeMismatch {
                what: "action normalizer".into(),
                expected: format!("{action_dim} dimensions (the model's action_dim)"),
                found: format!("{}", norm.action.dim()),
            });
        }
        let opt = AdamW::new(var_list(&varmap)?, cfg.optimizer.clone())?;
        let ema = if cfg.ema.enabled {
            Some(Ema::new(opt.params(), cfg.ema.clone())?)
        } else {
            None
        };
        let schedule = NoiseSchedule::new(cfg.scheduler.clone())?;
        let ddim = Ddim::new(schedule.clone(), cfg.num_inference_steps)?;
        Ok(Self {
            rng: SeededRng::derived(cfg.seed, "train"),
            model_cfg,
            cfg,
            device,
            model,
            ema_varmap,
            ema_model,
            opt,
            ema,
            schedule,
            ddim,
            norm,
            dataset_hash,
            inputs,
            epochs_done: 0,
            history: Vec::new(),
            top_k: Vec::new(),
            out_dir: out_dir.to_path_buf(),
            bar: None,
        })
    }

    /// Resumes the run saved in checkpoint `dir` (weights, EMA, optimizer moments, RNG, log,
    /// top-k), writing further checkpoints under `out_dir/checkpoints`. The checkpoint's configs
    /// are used. Errors on a missing/corrupt file, missing tensor, shape mismatch, or if `train`
    /// has another dataset hash than the checkpoint.
    pub fn resume(
        dir: impl AsRef<Path>,
        train: &dyn BatchSource,
        out_dir: impl AsRef<Path>,
        device: Device,
    ) -> Result<Self> {
        let dir = dir.as_ref();
        let meta: CheckpointMeta<C> = checkpoint::read_meta(dir)?;
        let hash = train.dataset_hash();
        if hash != meta.dataset_hash {
            return Err(PolicyError::DatasetHashMismatch {
                checkpoint: meta.dataset_hash,
                dataset: hash,
            });
        }
        let mut t = Self::build(
            meta.model.clone(),
            meta.train.clone(),
            meta.normalization.clone(),
            hash,
            meta.inputs.clone(),
            out_dir.as_ref(),
            device,
        )?;
        t.load_weights(dir, meta.ema_updates)?;
        let opt_t = checkpoint::read_tensors(dir, checkpoint::OPTIMIZER_FILE, &t.device)?;
        let opath = dir.join(checkpoint::OPTIMIZER_FILE);
        t.opt.load_state(meta.global_step, |k, dims| {
            checkpoint::take_checked(&opt_t, &opath, k, dims)
        })?;
        t.rng = meta.rng;
        t.epochs_done = meta.epochs_done;
        t.history = meta.history;
        t.top_k = meta.top_k;
        Ok(t)
    }

    /// A new run that starts from the weights of checkpoint `dir` (fine-tuning, e.g. a DAgger
    /// round): the raw and EMA weights, the model config and the normalizer come from the
    /// checkpoint, everything else from `cfg` (a fresh optimizer, schedule and epoch count;
    /// the EMA continues its decay from the checkpoint's update count). `train` may be another
    /// dataset than the checkpoint's (its hash is recorded), but it must feed the same keys.
    /// Errors on an invalid `cfg`, a missing/corrupt file or tensor, or
    /// [`PolicyError::ShapeMismatch`] when `train`'s keys are not the checkpoint's.
    pub fn warm_start(
        dir: impl AsRef<Path>,
        cfg: TrainConfig,
        train: &dyn BatchSource,
        out_dir: impl AsRef<Path>,
        device: Device,
    ) -> Result<Self> {
        cfg.validate()?;
        let dir = dir.as_ref();
        let meta: CheckpointMeta<C> = checkpoint::read_meta(dir)?;
        let keys = train.source_keys();
        if let (Some(want), Some(got)) = (&meta.inputs, &keys) {
            if want != got {
                return Err(PolicyError::ShapeMismatch {
                    what: format!("training data of the warm start from {}", dir.display()),
                    expected: format!("the checkpoint's keys {want:?}"),
                    found: format!("{got:?}"),
                });
            }
        }
        let mut t = Self::build(
            meta.model.clone(),
            cfg,
            meta.normalization.clone(),
            train.dataset_hash(),
            keys.or(meta.inputs.clone()),
            out_dir.as_ref(),
            device,
        )?;
        t.load_weights(dir, meta.ema_updates)?;
        Ok(t)
    }

    /// Loads the raw (and, with EMA on, the EMA) weights of checkpoint `dir`.
    fn load_weights(&mut self, dir: &Path, ema_updates: u64) -> Result<()> {
        let weights = checkpoint::read_tensors(dir, checkpoint::MODEL_FILE, &self.device)?;
        let wpath = dir.join(checkpoint::MODEL_FILE);
        let params = self.opt.params().to_vec();
        for (n, v) in &params {
            let x = checkpoint::take_checked(
                &weights,
                &wpath,
                &format!("raw.{n}"),
                v.as_tensor().dims(),
            )?;
            v.set(&x)?;
        }
        if let Some(ema) = &mut self.ema {
            let mut ws = Vec::with_capacity(params.len());
            for (n, v) in &params {
                ws.push((
                    n.clone(),
                    checkpoint::take_checked(
                        &weights,
                        &wpath,
                        &format!("ema.{n}"),
                        v.as_tensor().dims(),
                    )?,
                ));
            }
            ema.restore(ws, ema_updates);
        }
        Ok(())
    }

    /// The network being trained (raw weights).
    pub fn model(&self) -> &C::Model {
        &self.model
    }
    /// The training config.
    pub fn config(&self) -> &TrainConfig {
        &self.cfg
    }
    /// The fitted normalizers.
    pub fn normalization(&self) -> &Normalization {
        &self.norm
    }
    /// Epochs completed.
    pub fn epochs_done(&self) -> usize {
        self.epochs_done
    }
    /// Optimizer steps done.
    pub fn global_step(&self) -> u64 {
        self.opt.step_count()
    }
    /// The per-epoch log.
    pub fn history(&self) -> &[EpochRecord] {
        &self.history
    }
    /// The directory holding this run's checkpoints.
    pub fn checkpoint_root(&self) -> PathBuf {
        self.out_dir.join("checkpoints")
    }
    /// The raw weights by name (copies).
    pub fn raw_weights(&self) -> Result<Vec<(String, Tensor)>> {
        Ok(self
            .opt
            .params()
            .iter()
            .map(|(n, v)| Ok((n.clone(), v.as_tensor().copy()?)))
            .collect::<candle_core::Result<Vec<_>>>()?)
    }
    /// The EMA weights by name (the raw ones if EMA is disabled).
    pub fn ema_weights(&self) -> Result<Vec<(String, Tensor)>> {
        match &self.ema {
            Some(e) => Ok(e.weights().to_vec()),
            None => self.raw_weights(),
        }
    }

    /// Draws the progress of [`Trainer::train`] on `bar` (e.g. one line of an indicatif
    /// `MultiProgress` when several runs train at once) instead of a bar of its own, whatever
    /// `progress` says. Its length is set to the run's total steps; its style is kept if set.
    pub fn set_progress_bar(&mut self, bar: ProgressBar) {
        self.bar = Some(bar);
    }

    fn steps_per_epoch(&self, n: usize) -> usize {
        let b = self.cfg.batch_size;
        if self.cfg.drop_last {
            n / b
        } else {
            n.div_ceil(b)
        }
    }

    /// Runs up to `max_epochs` more epochs (all remaining with `None`), validating and
    /// checkpointing on schedule. `val` is the validation source (the fixed validation batch is
    /// drawn from `train` if `None`). Errors if `train` differs from the dataset the run started
    /// with (hash), is too small for one batch, or the loss becomes non-finite.
    pub fn train(
        &mut self,
        train: &dyn BatchSource,
        val: Option<&dyn BatchSource>,
        max_epochs: Option<usize>,
    ) -> Result<TrainReport> {
        let hash = train.dataset_hash();
        if hash != self.dataset_hash {
            return Err(PolicyError::DatasetHashMismatch {
                checkpoint: self.dataset_hash.clone(),
                dataset: hash,
            });
        }
        let n = train.len();
        let spe = self.steps_per_epoch(n);
        if spe == 0 {
            return Err(PolicyError::DatasetTooSmall {
                what: format!(
                    "{n} windows for one training batch of {}",
                    self.cfg.batch_size
                ),
            });
        }
        let total_steps = (spe * self.cfg.num_epochs) as u64;
        let val_src: &dyn BatchSource = val.unwrap_or(train);
        if val_src.is_empty() {
            return Err(PolicyError::DatasetTooSmall {
                what: "validation source has no windows".into(),
            });
        }
        let val_batch = {
            let mut idx: Vec<usize> = (0..val_src.len()).collect();
            SeededRng::derived(self.cfg.seed, "val-batch").shuffle(&mut idx);
            idx.truncate(self.cfg.val_batch_size);
            val_src.batch(&idx, &self.device)?
        };
        let end = match max_epochs {
            Some(m) => (self.epochs_done + m).min(self.cfg.num_epochs),
            None => self.cfg.num_epochs,
        };
        let bar = if let Some(b) = &self.bar {
            b.set_length(total_steps);
            b.set_position(self.opt.step_count());
            b.clone()
        } else if self.cfg.progress {
            let b =
                ProgressBar::with_draw_target(Some(total_steps), olx_core::progress::draw_target());
            b.set_position(self.opt.step_count());
            if let Ok(style) = ProgressStyle::with_template(
                "{bar:30} {pos}/{len} steps {per_sec} | {msg} [{elapsed_precise}<{eta_precise}]",
            ) {
                b.set_style(style);
            }
            b
        } else {
            ProgressBar::hidden()
        };
        let n_train_t = self.schedule.num_train_timesteps();
        for epoch in self.epochs_done..end {
            let mut idx: Vec<usize> = (0..n).collect();
            self.rng.shuffle(&mut idx);
            let (mut loss_sum, mut lr) = (0f64, 0f64);
            for s in 0..spe {
                let chunk = &idx[s * self.cfg.batch_size..((s + 1) * self.cfg.batch_size).min(n)];
                let batch = train.batch(chunk, &self.device)?;
                let step = self.opt.step_count();
                lr = self.cfg.optimizer.lr
                    * cosine_with_warmup(step, self.cfg.warmup_steps, total_steps);
                let loss = self.train_step(&batch, lr, n_train_t)?;
                if !loss.is_finite() {
                    return Err(PolicyError::NonFinite {
                        what: format!("training loss at step {step} (epoch {epoch})"),
                    });
                }
                loss_sum += loss;
                bar.inc(1);
                bar.set_message(format!("epoch {epoch} loss {loss:.5}"));
            }
            let last = epoch + 1 == self.cfg.num_epochs;
            let do_ckpt = epoch % self.cfg.checkpoint_every == 0 || last;
            let val_mse = if epoch % self.cfg.val_every == 0 || last || do_ckpt {
                Some(self.validate(&val_batch)?)
            } else {
                None
            };
            self.history.push(EpochRecord {
                epoch,
                global_step: self.opt.step_count(),
                train_loss: loss_sum / spe as f64,
                val_ddim_mse: val_mse,
                lr,
            });
            self.epochs_done = epoch + 1;
            if do_ckpt {
                self.checkpoint(val_mse)?;
            }
        }
        bar.finish_and_clear();
        let best = self
            .top_k
            .iter()
            .min_by(|a, b| a.val_ddim_mse.total_cmp(&b.val_ddim_mse))
            .cloned();
        Ok(TrainReport {
            epochs_done: self.epochs_done,
            global_step: self.opt.step_count(),
            history: self.history.clone(),
            best,
            latest: self.checkpoint_root().join(checkpoint::LATEST),
        })
    }

    fn train_step(&mut self, batch: &Batch, lr: f64, n_train_t: usize) -> Result<f64> {
        let model = &self.model;
        // The network's crops and dropouts draw from its own generator, which the checkpoint
        // does not hold: restart it from (seed, step) so a resumed run draws the same.
        model.reseed(SeededRng::stream_seed(
            self.cfg.seed,
            NET_RNG_STREAM,
            self.opt.step_count(),
        ));
        let x0 = self.norm.action.normalize(&batch.action)?;
        let b = x0.dim(0)?;
        let ts: Vec<usize> = (0..b).map(|_| self.rng.below(n_train_t)).collect();
        let eps = self.rng.randn(x0.dims(), &self.device)?;
        let xt = self.schedule.add_noise(&x0, &eps, &ts)?;
        let tt = NoiseSchedule::timesteps_tensor(&ts, &self.device)?;
        // The forward pass under the configured autocast; the loss and backward stay f32.
        let pred = with_autocast(self.cfg.precision.autocast(), || -> Result<Tensor> {
            let hist = encode_window(
                model,
                &self.norm,
                batch.low_dim.as_ref(),
                &batch.images,
                true,
            )?;
            let cond = model.condition(&hist, batch.extra.as_ref(), true)?;
            Ok(model.predict_noise(&xt, &tt, &cond, true)?)
        })?;
        let loss = pred.sub(&eps)?.sqr()?.mean_all()?;
        let loss_v = loss.to_scalar::<f32>()? as f64;
        let mut grads = loss.backward()?;
        if let Some(c) = self.cfg.grad_clip {
            clip_grad_norm(&mut grads, self.opt.params(), c)?;
        }
        self.opt.step(&grads, lr)?;
        if let Some(ema) = &mut self.ema {
            ema.update(self.opt.params())?;
        }
        Ok(loss_v)
    }

    /// DDIM action MSE (raw units, full horizon) of the EMA model on `batch` with fixed noise.
    fn validate(&mut self, batch: &Batch) -> Result<f64> {
        let ws = self.ema_weights()?;
        {
            let data = self
                .ema_varmap
                .data()
                .lock()
                .map_err(|_| PolicyError::NonFinite {
                    what: "variable map lock poisoned".into(),
                })?;
            for (n, w) in &ws {
                if let Some(v) = data.get(n) {
                    v.set(w)?;
                }
            }
        }
        let model = &self.ema_model;
        let hist = encode_window(
            model,
            &self.norm,
            batch.low_dim.as_ref(),
            &batch.images,
            false,
        )?;
        let cond = model.condition(&hist, batch.extra.as_ref(), false)?;
        let noise = SeededRng::derived(self.cfg.seed, "val-noise")
            .randn(batch.action.dims(), &self.device)?;
        let x = sample_ddim(model, &self.ddim, &cond, &noise)?;
        let pred = self.norm.action.unnormalize(&x)?;
        let mse = pred
            .sub(&batch.action)?
            .sqr()?
            .mean_all()?
            .to_scalar::<f32>()? as f64;
        Ok(mse)
    }

    fn meta(&self, val: Option<f64>) -> CheckpointMeta<C> {
        let t = self.model.horizon();
        let t_o = self.model.n_obs_steps();
        CheckpointMeta {
            olx_version: checkpoint::olx_version(),
            model: self.model_cfg.clone(),
            train: self.cfg.clone(),
            normalization: self.norm.clone(),
            n_obs_steps: t_o,
            n_pred_steps: t + 1 - t_o,
            horizon: t,
            action_dim: self.model.action_dim(),
            dataset_hash: self.dataset_hash.clone(),
            inputs: self.inputs.clone(),
            epochs_done: self.epochs_done,
            global_step: self.opt.step_count(),
            ema_updates: self.ema.as_ref().map_or(0, |e| e.updates()),
            val_ddim_mse: val,
            rng: self.rng.clone(),
            history: self.history.clone(),
            top_k: self.top_k.clone(),
        }
    }

    fn write(&self, dir: &Path, val: Option<f64>) -> Result<()> {
        let raw = self.raw_weights()?;
        let ema = self.ema_weights()?;
        checkpoint::save(dir, &self.meta(val), &raw, &ema, &self.opt.state_tensors())
    }

    fn checkpoint(&mut self, val: Option<f64>) -> Result<()> {
        let root = self.checkpoint_root();
        if let Some(v) = val {
            let epoch = self.epochs_done - 1;
            let name = format!("epoch={epoch:04}-val_ddim_mse={v:.6}");
            let worst = self
                .top_k
                .iter()
                .enumerate()
                .max_by(|a, b| a.1.val_ddim_mse.total_cmp(&b.1.val_ddim_mse))
                .map(|(i, e)| (i, e.val_ddim_mse));
            let keep = match worst {
                _ if self.top_k.len() < self.cfg.top_k => true,
                Some((i, w)) if v < w => {
                    let old = self.top_k.remove(i);
                    let p = root.join(&old.dir_name);
                    if p.exists() {
                        std::fs::remove_dir_all(&p).map_err(|e| PolicyError::io(&p, e))?;
                    }
                    true
                }
                _ => false,
            };
            if keep {
                self.top_k.push(TopKEntry {
                    dir_name: name.clone(),
                    val_ddim_mse: v,
                    epoch,
                });
                self.write(&root.join(&name), val)?;
            }
        }
        self.write(&root.join(checkpoint::LATEST), val)
    }
}

/// Loads the inference model (EMA weights) from a checkpoint directory.
pub fn load_inference_model<C: ModelConfig>(
    dir: &Path,
    device: &Device,
) -> Result<checkpoint::LoadedModel<C>> {
    checkpoint::load_model(dir, WeightSet::Ema, device)
}
