//! The assembled Diffusion Policy network: observation encoder(s) + conditional U-Net,
//! implementing [`NoiseModel`].
//!
//! * Long-range encoder ([`ObsEncoder`]) on every frame → `(B, T_o, F)`.
//! * Optional double encoder ([`ShortRange`]): an independently parameterized short-range encoder
//!   whose features of the newest `T_s` frames become `T_s` extra tokens; in training, with
//!   probability `dropout` per sample, all of a sample's short tokens are replaced by one learned
//!   null token (`obs.null_token`, zeros at init).
//! * FiLM U-Net: global conditioning `concat(long (T_o·F), short (T_s·F), extra (D_c))`.
//!   Cross-attention U-Net: tokens `[long_0..long_{T_o−1}, short…]` of width `F + D_c` (the extra
//!   conditioning vector is appended to every token), positions/ranges from [`TokenLayout`].
//!
//! Parameter names (checkpoint keys): `obs.long.*`, `obs.short.*`, `obs.null_token`, `unet.*`.

use crate::encoder::{CameraConfig, ImageEncoderKind, LowDimEncoderKind, ObsEncoder};
use crate::nn::SharedRng;
use crate::noise_model::{Conditioning, FrameFeatures, Frames, NoiseModel};
use crate::unet::{ConditionalUnet1d, TokenLayout, UnetCond, UnetConfig, UnetKind};
use candle_core::{Result, Tensor};
use candle_nn::{Init, VarBuilder};
use serde::{Deserialize, Serialize};

/// Which U-Net conditions on the observations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UnetType {
    /// FiLM-conditioned U-Net (Diffusion Policy).
    Film,
    /// Cross-attention U-Net (long-context Diffusion Policy).
    CrossAttention,
}

/// The double encoder's short-range branch.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ShortRange {
    /// Newest frames the short-range encoder sees, `T_s ≤ T_o` (2 in the paper).
    pub n_short_steps: usize,
    /// Per-sample probability of replacing all short tokens by the null token in training (0.3).
    pub dropout: f64,
}

impl Default for ShortRange {
    fn default() -> Self {
        Self {
            n_short_steps: 2,
            dropout: 0.3,
        }
    }
}

/// Network configuration (serde; missing fields take the [`Default`] laptop values).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct NetConfig {
    /// Action dimension `D_a`.
    pub action_dim: usize,
    /// Observation frames `T_o`.
    pub n_obs_steps: usize,
    /// Denoised sequence length `T` (`T_o + 14` with past-token prediction).
    pub horizon: usize,
    /// Low-dimensional observation width (0 = none).
    pub low_dim: usize,
    /// Low-dimensional encoder.
    pub low_dim_encoder: LowDimEncoderKind,
    /// Cameras (count 0 = state only).
    pub cameras: CameraConfig,
    /// Image encoder per camera.
    pub image_encoder: ImageEncoderKind,
    /// U-Net variant.
    pub unet: UnetType,
    /// U-Net stage widths (laptop `[64, 128, 256]`, paper `[256, 512, 1024]`).
    pub down_dims: Vec<usize>,
    /// Convolution kernel size (5).
    pub kernel_size: usize,
    /// GroupNorm groups in the U-Net (8).
    pub n_groups: usize,
    /// Diffusion-step embedding width.
    pub diffusion_step_embed_dim: usize,
    /// FiLM predicts scale and bias (true) or bias only.
    pub cond_predict_scale: bool,
    /// Double encoder, if any.
    pub double_encoder: Option<ShortRange>,
    /// Width of the extra per-sample conditioning vector (e.g. 28 for Kitchen's one-hot), 0 = none.
    pub extra_cond_dim: usize,
    /// Attention heads of the cross-attention U-Net (8).
    pub n_heads: usize,
    /// Dropout of the cross-attention blocks (0.1).
    pub attention_dropout: f64,
    /// Seed of the network's random crops and dropouts.
    pub seed: u64,
}

impl Default for NetConfig {
    fn default() -> Self {
        Self::laptop_lowdim(2, 5, 2)
    }
}

impl NetConfig {
    /// Laptop preset for state observations: FiLM U-Net `[64, 128, 256]`, identity low-dim
    /// encoder, step embedding 64, horizon `T_o + 14`.
    pub fn laptop_lowdim(action_dim: usize, low_dim: usize, n_obs_steps: usize) -> Self {
        Self {
            action_dim,
            n_obs_steps,
            horizon: n_obs_steps + 14,
            low_dim,
            low_dim_encoder: LowDimEncoderKind::Identity,
            cameras: CameraConfig::default(),
            image_encoder: ImageEncoderKind::SmallCnn,
            unet: UnetType::Film,
            down_dims: vec![64, 128, 256],
            kernel_size: 5,
            n_groups: 8,
            diffusion_step_embed_dim: 64,
            cond_predict_scale: true,
            double_encoder: None,
            extra_cond_dim: 0,
            n_heads: 8,
            attention_dropout: 0.1,
            seed: 0,
        }
    }

    /// Paper preset for image observations: `n_cameras` ResNet-18 (GroupNorm, spatial softmax)
    /// on 240×320 images with 224×224 crops, cross-attention U-Net `[256, 512, 1024]`, step
    /// embedding 128, double encoder (`T_s = 2`, dropout 0.3), horizon `T_o + 14`.
    pub fn paper_image(
        action_dim: usize,
        low_dim: usize,
        n_cameras: usize,
        n_obs_steps: usize,
    ) -> Self {
        Self {
            cameras: CameraConfig {
                count: n_cameras,
                height: 240,
                width: 320,
                crop_height: 224,
                crop_width: 224,
            },
            image_encoder: ImageEncoderKind::ResNet18,
            unet: UnetType::CrossAttention,
            down_dims: vec![256, 512, 1024],
            diffusion_step_embed_dim: 128,
            double_encoder: Some(ShortRange {
                n_short_steps: 2.min(n_obs_steps),
                dropout: 0.3,
            }),
            ..Self::laptop_lowdim(action_dim, low_dim, n_obs_steps)
        }
    }

    /// `T_s`, or 0 without a double encoder.
    pub fn n_short_steps(&self) -> usize {
        self.double_encoder.map_or(0, |s| s.n_short_steps)
    }

    /// Checks the configuration; the error names the offending values.
    pub fn validate(&self) -> std::result::Result<(), NetConfigError> {
        if self.action_dim == 0 {
            return Err(NetConfigError::ZeroActionDim);
        }
        if self.n_obs_steps == 0 || self.horizon < self.n_obs_steps {
            return Err(NetConfigError::Horizon {
                n_obs_steps: self.n_obs_steps,
                horizon: self.horizon,
            });
        }
        if self.low_dim == 0 && self.cameras.count == 0 {
            return Err(NetConfigError::NoInput);
        }
        if self.down_dims.is_empty()
            || self
                .down_dims
                .iter()
                .any(|d| *d == 0 || d % self.n_groups.max(1) != 0)
            || self.n_groups == 0
        {
            return Err(NetConfigError::Widths {
                down_dims: self.down_dims.clone(),
                n_groups: self.n_groups,
            });
        }
        if self.unet == UnetType::CrossAttention
            && (self.n_heads == 0
                || self
                    .down_dims
                    .iter()
                    .any(|d| d % self.n_heads != 0 || d % 2 != 0))
        {
            return Err(NetConfigError::Heads {
                down_dims: self.down_dims.clone(),
                n_heads: self.n_heads,
            });
        }
        if self.kernel_size % 2 == 0 {
            return Err(NetConfigError::EvenKernel(self.kernel_size));
        }
        if let Some(s) = self.double_encoder {
            if s.n_short_steps == 0
                || s.n_short_steps > self.n_obs_steps
                || !(0.0..=1.0).contains(&s.dropout)
            {
                return Err(NetConfigError::ShortRange {
                    n_short_steps: s.n_short_steps,
                    n_obs_steps: self.n_obs_steps,
                    dropout: s.dropout,
                });
            }
        }
        if !(0.0..1.0).contains(&self.attention_dropout) {
            return Err(NetConfigError::AttentionDropout(self.attention_dropout));
        }
        Ok(())
    }
}

/// An invalid [`NetConfig`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NetConfigError {
    /// `action_dim` is 0.
    #[error("action_dim must be positive")]
    ZeroActionDim,
    /// `horizon < n_obs_steps` or `n_obs_steps == 0`.
    #[error("horizon {horizon} must be ≥ n_obs_steps {n_obs_steps} ≥ 1")]
    Horizon {
        /// `T_o`.
        n_obs_steps: usize,
        /// `T`.
        horizon: usize,
    },
    /// Neither low-dim observations nor cameras.
    #[error("the network has no input: low_dim is 0 and there is no camera")]
    NoInput,
    /// Empty widths or a width not divisible by the GroupNorm groups.
    #[error("down_dims {down_dims:?} must be non-empty multiples of n_groups {n_groups}")]
    Widths {
        /// The widths.
        down_dims: Vec<usize>,
        /// The groups.
        n_groups: usize,
    },
    /// A width not divisible by the attention heads (or odd).
    #[error("down_dims {down_dims:?} must be even multiples of n_heads {n_heads}")]
    Heads {
        /// The widths.
        down_dims: Vec<usize>,
        /// The heads.
        n_heads: usize,
    },
    /// Even kernel size.
    #[error("kernel_size {0} must be odd")]
    EvenKernel(usize),
    /// Bad double-encoder settings.
    #[error("short range needs 1 ≤ n_short_steps {n_short_steps} ≤ n_obs_steps {n_obs_steps} and dropout {dropout} in [0, 1]")]
    ShortRange {
        /// `T_s`.
        n_short_steps: usize,
        /// `T_o`.
        n_obs_steps: usize,
        /// Dropout probability.
        dropout: f64,
    },
    /// Attention dropout outside `[0, 1)`.
    #[error("attention_dropout {0} must be in [0, 1)")]
    AttentionDropout(f64),
}

/// The Diffusion Policy network (see the module docs).
#[derive(Debug)]
pub struct DiffusionNet {
    cfg: NetConfig,
    long: ObsEncoder,
    short: Option<ObsEncoder>,
    null_token: Option<Tensor>,
    unet: ConditionalUnet1d,
    feature_dim: usize,
    rng: SharedRng,
}

impl DiffusionNet {
    /// Builds the network under `vb`. Errors (wrapping [`NetConfigError`]) on an invalid config,
    /// or when `vb` holds a parameter with another shape.
    pub fn new(cfg: &NetConfig, vb: VarBuilder) -> Result<Self> {
        cfg.validate().map_err(candle_core::Error::wrap)?;
        let ovb = vb.pp("obs");
        let enc = |name: &str| {
            ObsEncoder::new(
                cfg.low_dim,
                &cfg.low_dim_encoder,
                cfg.cameras,
                cfg.image_encoder,
                ovb.pp(name),
            )
        };
        let long = enc("long")?;
        let feature_dim = long.feature_dim();
        let (short, null_token) = match cfg.double_encoder {
            Some(_) => (
                Some(enc("short")?),
                Some(ovb.get_with_hints((1, feature_dim), "null_token", Init::Const(0.0))?),
            ),
            None => (None, None),
        };
        let n_tokens = cfg.n_obs_steps + cfg.n_short_steps();
        let kind = match cfg.unet {
            UnetType::Film => UnetKind::Film {
                global_cond_dim: feature_dim * n_tokens + cfg.extra_cond_dim,
                cond_predict_scale: cfg.cond_predict_scale,
            },
            UnetType::CrossAttention => UnetKind::CrossAttention {
                token_dim: feature_dim + cfg.extra_cond_dim,
                layout: TokenLayout::new(cfg.n_obs_steps, cfg.n_short_steps())?,
                n_heads: cfg.n_heads,
                dropout: cfg.attention_dropout,
            },
        };
        let unet_cfg = UnetConfig {
            input_dim: cfg.action_dim,
            down_dims: cfg.down_dims.clone(),
            kernel_size: cfg.kernel_size,
            n_groups: cfg.n_groups,
            diffusion_step_embed_dim: cfg.diffusion_step_embed_dim,
            kind,
        };
        Ok(Self {
            cfg: cfg.clone(),
            long,
            short,
            null_token,
            unet: ConditionalUnet1d::new(&unet_cfg, vb.pp("unet"))?,
            feature_dim,
            rng: SharedRng::new(cfg.seed),
        })
    }

    /// The configuration it was built from.
    pub fn config(&self) -> &NetConfig {
        &self.cfg
    }

    /// Per-frame feature width `F` of each encoder.
    pub fn feature_dim(&self) -> usize {
        self.feature_dim
    }

    /// The U-Net.
    pub fn unet(&self) -> &ConditionalUnet1d {
        &self.unet
    }

    /// Restarts the random crops and dropouts from `seed`.
    pub fn reseed(&self, seed: u64) {
        self.rng.reseed(seed);
    }

    fn check_features(&self, t: &Tensor, steps: usize, what: &str) -> Result<usize> {
        let (b, n, f) = t.dims3()?;
        if n != steps || f != self.feature_dim {
            candle_core::bail!(
                "{what} features {:?}, expected (B, {steps}, {})",
                t.dims(),
                self.feature_dim
            );
        }
        Ok(b)
    }

    /// Applies short-range dropout: each sample's short tokens `(B, T_s, F)` are all replaced by
    /// the null token with probability `p`.
    fn drop_short(&self, short: &Tensor, p: f64) -> Result<Tensor> {
        let null = match &self.null_token {
            Some(n) => n,
            None => return Ok(short.clone()),
        };
        let b = short.dim(0)?;
        let m: Vec<f32> = self
            .rng
            .uniforms(b)
            .into_iter()
            .map(|u| if (u as f64) < p { 1.0 } else { 0.0 })
            .collect();
        let m = Tensor::from_vec(m, (b, 1, 1), short.device())?.to_dtype(short.dtype())?;
        let keep = (1.0 - &m)?;
        short
            .broadcast_mul(&keep)?
            .broadcast_add(&m.broadcast_mul(&null.unsqueeze(0)?)?)
    }
}

impl NoiseModel for DiffusionNet {
    fn n_obs_steps(&self) -> usize {
        self.cfg.n_obs_steps
    }

    fn horizon(&self) -> usize {
        self.cfg.horizon
    }

    fn action_dim(&self) -> usize {
        self.cfg.action_dim
    }

    fn n_short_steps(&self) -> usize {
        self.cfg.n_short_steps()
    }

    fn reseed(&self, seed: u64) {
        self.rng.reseed(seed);
    }

    /// Encodes with the long-range encoder and, for double-encoder policies, also with the
    /// short-range one (every given frame; the caller keeps the newest `T_s`).
    fn encode_frames(&self, frames: &Frames, train: bool) -> Result<FrameFeatures> {
        let long = self.long.forward(frames, train, &self.rng)?;
        let short = match &self.short {
            Some(s) => Some(s.forward(frames, train, &self.rng)?),
            None => None,
        };
        Ok(FrameFeatures { long, short })
    }

    fn condition(
        &self,
        history: &FrameFeatures,
        extra: Option<&Tensor>,
        train: bool,
    ) -> Result<Conditioning> {
        let b = self.check_features(&history.long, self.cfg.n_obs_steps, "long-range")?;
        let mut parts = vec![history.long.clone()];
        if let Some(sr) = self.cfg.double_encoder {
            let short = history.short.as_ref().ok_or_else(|| {
                candle_core::Error::msg("double encoder: short-range features missing")
            })?;
            let bs = self.check_features(short, sr.n_short_steps, "short-range")?;
            if bs != b {
                candle_core::bail!("short-range batch {bs} differs from long-range batch {b}");
            }
            parts.push(if train && sr.dropout > 0.0 {
                self.drop_short(short, sr.dropout)?
            } else {
                short.clone()
            });
        }
        let extra = match (extra, self.cfg.extra_cond_dim) {
            (None, 0) => None,
            (Some(e), d) if d > 0 && e.dims() == [b, d] => Some(e),
            (e, d) => candle_core::bail!(
                "extra conditioning {:?}, expected {}",
                e.map(|e| e.dims().to_vec()),
                if d == 0 {
                    "none".to_string()
                } else {
                    format!("({b}, {d})")
                }
            ),
        };
        let tokens = Tensor::cat(&parts, 1)?;
        match self.cfg.unet {
            UnetType::Film => {
                let mut g = vec![tokens.flatten_from(1)?];
                if let Some(e) = extra {
                    g.push(e.clone());
                }
                Ok(Conditioning::Global(Tensor::cat(&g, 1)?))
            }
            UnetType::CrossAttention => {
                let tokens = match extra {
                    Some(e) => {
                        let n = tokens.dim(1)?;
                        let e = e.unsqueeze(1)?.broadcast_as((b, n, e.dim(1)?))?;
                        Tensor::cat(&[&tokens, &e.contiguous()?], 2)?
                    }
                    None => tokens,
                };
                Ok(Conditioning::Tokens(tokens))
            }
        }
    }

    fn predict_noise(
        &self,
        noisy: &Tensor,
        timesteps: &Tensor,
        cond: &Conditioning,
        train: bool,
    ) -> Result<Tensor> {
        let (_, t, _) = noisy.dims3()?;
        if t != self.cfg.horizon {
            candle_core::bail!(
                "noisy actions have length {t}, the network's horizon is {}",
                self.cfg.horizon
            );
        }
        let c = match cond {
            Conditioning::Global(g) => UnetCond::Global(g),
            Conditioning::Tokens(t) => UnetCond::Tokens(t),
        };
        self.unet.forward(noisy, timesteps, c, train, &self.rng)
    }
}
