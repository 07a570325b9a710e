//! Training windows over a [`ReplayBuffer`]: `horizon` consecutive steps, of which the first
//! `T_o` observation frames and all `horizon` actions are returned.
//!
//! Windows follow diffusion_policy's `create_indices`: with `L = horizon` and `pad_before`,
//! `pad_after` clamped to `[0, L − 1]`, every episode of length `n` yields one window per start
//! `idx ∈ [−pad_before, n − L + pad_after]` (so `n − L + pad_before + pad_after + 1` windows,
//! none if that is ≤ 0). Slot `j` of a window reads episode frame `idx + j`; outside the episode:
//! - observations and conditioning labels repeat the first frame before the start and the last
//!   frame after the end (both codebases);
//! - actions after the end repeat the last action (both codebases);
//! - actions before the start are **zeros in raw units** with [`ActionPrePad::Zero`] (the paper
//!   authors' `ImprovedDatasetSampler`; with past-token prediction these are the targets of the
//!   first `T_o − 1` slots of an episode), or the first action with
//!   [`ActionPrePad::RepeatFirst`] (diffusion_policy's `SequenceSampler`).
//!
//! Images become `f32` in `[0, 1]`, channel-first `(3, H, W)`. Nothing larger than the returned
//! arrays is allocated per sample.

use std::collections::BTreeMap;
use std::sync::Arc;

use ndarray::{Array2, Array3, ArrayD, IxDyn};
use serde::{Deserialize, Serialize};

use super::error::{DatasetError, Result};
use super::replay::ReplayBuffer;
use super::schema::{KeyKind, KeySpec};

/// What actions before an episode's first step are.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ActionPrePad {
    /// Zeros in raw action units (the paper authors' sampler).
    Zero,
    /// The episode's first action (diffusion_policy's sampler).
    RepeatFirst,
}

/// Window length, observation context and padding of a [`SequenceSampler`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SamplerConfig {
    /// Window length `T` (actions per sample).
    pub horizon: usize,
    /// Observation frames per sample `T_o` (the first `T_o` slots of the window), `1..=T`.
    pub n_obs_steps: usize,
    /// Slots a window may start before an episode (clamped to `T − 1`).
    pub pad_before: usize,
    /// Slots a window may extend past an episode (clamped to `T − 1`).
    pub pad_after: usize,
    /// Actions before the episode start.
    pub action_pre_pad: ActionPrePad,
}

impl SamplerConfig {
    /// The paper authors' sampler: `pad_before = T_o − 1`, `pad_after = T − 1` (windows may start
    /// at an episode's last frame), zero actions before the start.
    pub fn authors(horizon: usize, n_obs_steps: usize) -> Self {
        Self {
            horizon,
            n_obs_steps,
            pad_before: n_obs_steps.saturating_sub(1),
            pad_after: horizon.saturating_sub(1),
            action_pre_pad: ActionPrePad::Zero,
        }
    }

    /// diffusion_policy's sampler: `pad_before = T_o − 1`, `pad_after = T_a − 1`, the first action
    /// repeated before the start.
    pub fn diffusion_policy(horizon: usize, n_obs_steps: usize, n_action_steps: usize) -> Self {
        Self {
            horizon,
            n_obs_steps,
            pad_before: n_obs_steps.saturating_sub(1),
            pad_after: n_action_steps.saturating_sub(1),
            action_pre_pad: ActionPrePad::RepeatFirst,
        }
    }

    fn validate(&self) -> Result<()> {
        if self.horizon == 0 {
            return Err(DatasetError::Config("horizon must be at least 1".into()));
        }
        if self.n_obs_steps == 0 || self.n_obs_steps > self.horizon {
            return Err(DatasetError::Config(format!(
                "n_obs_steps must be in 1..={} (the horizon), got {}",
                self.horizon, self.n_obs_steps
            )));
        }
        Ok(())
    }
}

/// One window: episode `episode` (rows `episode_start .. episode_start + episode_len` of the
/// buffer), slot `j` reading episode frame `start + j`.
///
/// `buffer_start..buffer_end` are the real rows the window covers and
/// `sample_start..sample_end` the slots they fill, as in diffusion_policy's index arrays.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Window {
    /// Episode index in the buffer.
    pub episode: usize,
    /// First row of the episode in the buffer.
    pub episode_start: usize,
    /// Episode length.
    pub episode_len: usize,
    /// Episode frame of slot 0 (negative: the window starts before the episode).
    pub start: isize,
    /// First buffer row read.
    pub buffer_start: usize,
    /// One past the last buffer row read.
    pub buffer_end: usize,
    /// First slot filled with a real row.
    pub sample_start: usize,
    /// One past the last slot filled with a real row.
    pub sample_end: usize,
}

impl Window {
    /// The buffer row that slot `j` copies (clamped into the episode).
    fn row(&self, j: usize) -> usize {
        let f = (self.start + j as isize).clamp(0, self.episode_len as isize - 1);
        self.episode_start + f as usize
    }

    /// Whether slot `j` lies before the episode start.
    fn before_start(&self, j: usize) -> bool {
        self.start + (j as isize) < 0
    }
}

/// One training sample.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// Observation keys: low-dim `(T_o, per-step shape...)`, images `(T_o, 3, H, W)` in `[0, 1]`.
    pub obs: BTreeMap<String, ArrayD<f32>>,
    /// Actions `(T, Da)` in raw units.
    pub action: Array2<f32>,
    /// Conditioning keys `(T_o, per-step shape...)`; empty if the schema has none.
    pub cond: BTreeMap<String, ArrayD<f32>>,
}

/// Stacked samples.
#[derive(Debug, Clone, PartialEq)]
pub struct Batch {
    /// Observation keys: low-dim `(B, T_o, per-step shape...)`, images `(B, T_o, 3, H, W)`.
    pub obs: BTreeMap<String, ArrayD<f32>>,
    /// Actions `(B, T, Da)` in raw units.
    pub action: Array3<f32>,
    /// Conditioning keys `(B, T_o, per-step shape...)`; empty if the schema has none.
    pub cond: BTreeMap<String, ArrayD<f32>>,
}

impl Batch {
    /// Batch size `B`.
    pub fn len(&self) -> usize {
        self.action.shape()[0]
    }

    /// Whether the batch holds no sample.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Windows of `horizon` steps over the episodes of a buffer selected by a mask.
#[derive(Debug, Clone)]
pub struct SequenceSampler {
    buffer: Arc<ReplayBuffer>,
    config: SamplerConfig,
    windows: Vec<Window>,
}

impl SequenceSampler {
    /// Indexes every window of the episodes where `episode_mask` is true (all if `None`).
    ///
    /// # Errors
    /// [`DatasetError::Config`] if `horizon` is 0, `n_obs_steps` not in `1..=horizon`, or the
    /// mask length differs from the number of episodes.
    pub fn new(
        buffer: Arc<ReplayBuffer>,
        config: SamplerConfig,
        episode_mask: Option<&[bool]>,
    ) -> Result<Self> {
        config.validate()?;
        if let Some(mask) = episode_mask {
            if mask.len() != buffer.n_episodes() {
                return Err(DatasetError::Config(format!(
                    "episode mask has {} entries for {} episodes",
                    mask.len(),
                    buffer.n_episodes()
                )));
            }
        }
        let l = config.horizon as isize;
        let pad_before = config.pad_before.min(config.horizon - 1) as isize;
        let pad_after = config.pad_after.min(config.horizon - 1) as isize;
        let mut windows = Vec::new();
        let mut start = 0usize;
        for (e, &end) in buffer.episode_ends().iter().enumerate() {
            let n = (end - start) as isize;
            if episode_mask.is_none_or(|m| m[e]) {
                for idx in -pad_before..=(n - l + pad_after) {
                    let b0 = idx.max(0);
                    let b1 = (idx + l).min(n);
                    windows.push(Window {
                        episode: e,
                        episode_start: start,
                        episode_len: n as usize,
                        start: idx,
                        buffer_start: start + b0 as usize,
                        buffer_end: start + b1 as usize,
                        sample_start: (b0 - idx) as usize,
                        sample_end: (l - ((idx + l) - b1)) as usize,
                    });
                }
            }
            start = end;
        }
        Ok(Self {
            buffer,
            config,
            windows,
        })
    }

    /// Number of windows.
    pub fn len(&self) -> usize {
        self.windows.len()
    }

    /// Whether there is no window.
    pub fn is_empty(&self) -> bool {
        self.windows.is_empty()
    }

    /// The configuration.
    pub fn config(&self) -> &SamplerConfig {
        &self.config
    }

    /// The buffer sampled from.
    pub fn buffer(&self) -> &Arc<ReplayBuffer> {
        &self.buffer
    }

    /// All windows, in episode order.
    pub fn windows(&self) -> &[Window] {
        &self.windows
    }

    fn window(&self, i: usize) -> Result<&Window> {
        self.windows.get(i).ok_or(DatasetError::IndexOutOfRange {
            what: "window",
            index: i,
            len: self.windows.len(),
        })
    }

    fn obs_out_shape(&self, spec: &KeySpec) -> Vec<usize> {
        let mut shape = vec![self.config.n_obs_steps];
        if spec.kind == KeyKind::Image {
            shape.extend_from_slice(&[3, spec.shape[0], spec.shape[1]]);
        } else {
            shape.extend_from_slice(&spec.shape);
        }
        shape
    }

    /// Writes the `T_o` frames of `spec` for window `w` into `out` (flat, output layout).
    fn fill_frames(&self, w: &Window, spec: &KeySpec, out: &mut [f32]) {
        let step = spec.step_len();
        if spec.kind == KeyKind::Image {
            let src = self.buffer.u8_flat(&spec.name).unwrap_or(&[]);
            let (h, wd) = (spec.shape[0], spec.shape[1]);
            let plane = h * wd;
            for (j, frame_out) in out.chunks_exact_mut(step).enumerate() {
                let row = w.row(j);
                let frame = &src[row * step..(row + 1) * step];
                let (r, rest) = frame_out.split_at_mut(plane);
                let (g, b) = rest.split_at_mut(plane);
                for (((px, r), g), b) in frame.chunks_exact(3).zip(r).zip(g).zip(b) {
                    *r = f32::from(px[0]) / 255.0;
                    *g = f32::from(px[1]) / 255.0;
                    *b = f32::from(px[2]) / 255.0;
                }
            }
        } else {
            let src = self.buffer.f32_flat(&spec.name).unwrap_or(&[]);
            for (j, frame_out) in out.chunks_exact_mut(step).enumerate() {
                let row = w.row(j);
                frame_out.copy_from_slice(&src[row * step..(row + 1) * step]);
            }
        }
    }

    fn fill_actions(&self, w: &Window, out: &mut [f32]) {
        let spec = self.buffer.schema().action();
        let da = spec.step_len();
        let src = self.buffer.f32_flat(&spec.name).unwrap_or(&[]);
        for (j, slot) in out.chunks_exact_mut(da).enumerate() {
            if w.before_start(j) && self.config.action_pre_pad == ActionPrePad::Zero {
                slot.fill(0.0);
            } else {
                let row = w.row(j);
                slot.copy_from_slice(&src[row * da..(row + 1) * da]);
            }
        }
    }

    /// Window `i` as a sample.
    ///
    /// # Errors
    /// [`DatasetError::IndexOutOfRange`] if `i >= len()`.
    pub fn get(&self, i: usize) -> Result<Sample> {
        let mut batch = self.batch(&[i])?;
        let take = |m: &mut BTreeMap<String, ArrayD<f32>>| -> BTreeMap<String, ArrayD<f32>> {
            std::mem::take(m)
                .into_iter()
                .map(|(k, a)| (k, a.index_axis_move(ndarray::Axis(0), 0)))
                .collect()
        };
        Ok(Sample {
            obs: take(&mut batch.obs),
            cond: take(&mut batch.cond),
            action: batch.action.index_axis_move(ndarray::Axis(0), 0),
        })
    }

    /// Windows `indices` stacked into a batch (an index may repeat).
    ///
    /// # Errors
    /// [`DatasetError::IndexOutOfRange`] if any index is `>= len()`.
    pub fn batch(&self, indices: &[usize]) -> Result<Batch> {
        let windows: Vec<&Window> = indices
            .iter()
            .map(|&i| self.window(i))
            .collect::<Result<_>>()?;
        let b = windows.len();
        let schema = self.buffer.schema();
        let mut obs = BTreeMap::new();
        let mut cond = BTreeMap::new();
        for spec in schema.keys() {
            if spec.kind == KeyKind::Action {
                continue;
            }
            let mut shape = vec![b];
            shape.extend(self.obs_out_shape(spec));
            let per = self.config.n_obs_steps * spec.step_len();
            let mut flat = vec![0.0f32; b * per];
            for (w, out) in windows.iter().zip(flat.chunks_exact_mut(per.max(1))) {
                self.fill_frames(w, spec, out);
            }
            let arr = ArrayD::from_shape_vec(IxDyn(&shape), flat).map_err(|e| {
                DatasetError::Config(format!("batch shape for `{}`: {e}", spec.name))
            })?;
            if spec.kind == KeyKind::Condition {
                cond.insert(spec.name.clone(), arr);
            } else {
                obs.insert(spec.name.clone(), arr);
            }
        }
        let da = schema.action_dim();
        let per = self.config.horizon * da;
        let mut flat = vec![0.0f32; b * per];
        for (w, out) in windows.iter().zip(flat.chunks_exact_mut(per)) {
            self.fill_actions(w, out);
        }
        let action = Array3::from_shape_vec((b, self.config.horizon, da), flat)
            .map_err(|e| DatasetError::Config(format!("batch shape for actions: {e}")))?;
        Ok(Batch { obs, action, cond })
    }
}
