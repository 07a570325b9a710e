//! Observation encoders: one encoder per camera (shared over time), plus the low-dimensional
//! encoder; their features are concatenated per frame.
//!
//! [`ObsEncoder::forward`]: `Frames` of `N` frames → `(N, F)` with
//! `F = 64 · n_cameras + F_low` (camera features first, in camera order, then low-dim). Images
//! `(N, 3, H, W)` in `[0, 1]` are cropped (random per image in training, centered otherwise) and
//! mapped to `[−1, 1]` before the CNN. Parameters `cam{i}.*`, `low_dim.*`.

pub mod crop;
pub mod lowdim;
pub mod resnet;
pub mod small_cnn;
pub mod spatial_softmax;

pub use crop::crop_images;
pub use lowdim::{LowDimEncoder, LowDimEncoderKind};
pub use resnet::{ResNet18Encoder, IMAGE_FEATURE_DIM};
pub use small_cnn::SmallCnnEncoder;
pub use spatial_softmax::SpatialSoftmax;

use crate::nn::SharedRng;
use crate::noise_model::Frames;
use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;
use serde::{Deserialize, Serialize};

/// Which CNN encodes each camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ImageEncoderKind {
    /// [`SmallCnnEncoder`] (laptop preset).
    SmallCnn,
    /// [`ResNet18Encoder`] with GroupNorm and spatial softmax (paper preset).
    ResNet18,
}

/// A built camera encoder.
#[derive(Debug, Clone)]
pub enum ImageEncoder {
    /// See [`SmallCnnEncoder`].
    SmallCnn(SmallCnnEncoder),
    /// See [`ResNet18Encoder`].
    ResNet18(ResNet18Encoder),
}

impl ImageEncoder {
    /// Builds the encoder of the given kind under `vb`.
    pub fn new(kind: ImageEncoderKind, vb: VarBuilder) -> Result<Self> {
        Ok(match kind {
            ImageEncoderKind::SmallCnn => Self::SmallCnn(SmallCnnEncoder::new(vb)?),
            ImageEncoderKind::ResNet18 => Self::ResNet18(ResNet18Encoder::new(vb)?),
        })
    }

    /// `(N, 3, h, w)` in `[−1, 1]` → `(N, 64)`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        match self {
            Self::SmallCnn(e) => e.forward(x),
            Self::ResNet18(e) => e.forward(x),
        }
    }
}

/// Camera settings shared by all cameras of a policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct CameraConfig {
    /// Number of cameras (0 = state-only policy).
    pub count: usize,
    /// Image height in pixels.
    pub height: usize,
    /// Image width in pixels.
    pub width: usize,
    /// Crop height (≤ height).
    pub crop_height: usize,
    /// Crop width (≤ width).
    pub crop_width: usize,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            count: 0,
            height: 96,
            width: 96,
            crop_height: 84,
            crop_width: 84,
        }
    }
}

/// The per-frame observation encoder (see the module docs).
#[derive(Debug, Clone)]
pub struct ObsEncoder {
    cameras: Vec<ImageEncoder>,
    camera_cfg: CameraConfig,
    low_dim: Option<LowDimEncoder>,
    feature_dim: usize,
}

impl ObsEncoder {
    /// Builds the encoder: `cameras.count` image encoders of `image_kind` and, if `low_dim > 0`,
    /// a low-dim encoder. Errors if there is no input at all or a crop does not fit its image.
    pub fn new(
        low_dim: usize,
        low_dim_kind: &LowDimEncoderKind,
        cameras: CameraConfig,
        image_kind: ImageEncoderKind,
        vb: VarBuilder,
    ) -> Result<Self> {
        if low_dim == 0 && cameras.count == 0 {
            candle_core::bail!("observation encoder: no low-dim input and no camera");
        }
        if cameras.count > 0
            && (cameras.crop_height == 0
                || cameras.crop_width == 0
                || cameras.crop_height > cameras.height
                || cameras.crop_width > cameras.width)
        {
            candle_core::bail!(
                "observation encoder: crop {}×{} does not fit images of {}×{}",
                cameras.crop_height,
                cameras.crop_width,
                cameras.height,
                cameras.width
            );
        }
        let cams = (0..cameras.count)
            .map(|i| ImageEncoder::new(image_kind, vb.pp(format!("cam{i}"))))
            .collect::<Result<Vec<_>>>()?;
        let low = if low_dim > 0 {
            Some(LowDimEncoder::new(low_dim_kind, low_dim, vb.pp("low_dim"))?)
        } else {
            None
        };
        let feature_dim = IMAGE_FEATURE_DIM * cameras.count
            + match &low {
                Some(l) => l.out_dim()?,
                None => 0,
            };
        Ok(Self {
            cameras: cams,
            camera_cfg: cameras,
            low_dim: low,
            feature_dim,
        })
    }

    /// Per-frame feature width `F`.
    pub fn feature_dim(&self) -> usize {
        self.feature_dim
    }

    /// Encodes `N` frames: → `(N, F)`. Errors if the frames lack an input the encoder needs,
    /// carry a different number of cameras, or have images of another size.
    pub fn forward(&self, frames: &Frames, train: bool, rng: &SharedRng) -> Result<Tensor> {
        if frames.images.len() != self.cameras.len() {
            candle_core::bail!(
                "observation encoder: {} camera images, expected {}",
                frames.images.len(),
                self.cameras.len()
            );
        }
        let mut feats = Vec::with_capacity(self.cameras.len() + 1);
        let c = &self.camera_cfg;
        for (i, (enc, img)) in self.cameras.iter().zip(&frames.images).enumerate() {
            let (_, ch, h, w) = img.dims4()?;
            if ch != 3 || h != c.height || w != c.width {
                candle_core::bail!(
                    "camera {i}: image {:?}, expected (N, 3, {}, {})",
                    img.dims(),
                    c.height,
                    c.width
                );
            }
            let x = crop_images(img, c.crop_height, c.crop_width, train, rng)?;
            feats.push(enc.forward(&((x * 2.0)? - 1.0)?)?);
        }
        match (&self.low_dim, &frames.low_dim) {
            (Some(enc), Some(x)) => feats.push(enc.forward(x)?),
            (Some(_), None) => {
                candle_core::bail!("observation encoder: low-dim observations missing")
            }
            (None, Some(_)) => {
                candle_core::bail!("observation encoder: unexpected low-dim observations")
            }
            (None, None) => {}
        }
        let n0 = feats[0].dim(0)?;
        for f in &feats {
            if f.dim(0)? != n0 {
                candle_core::bail!("observation encoder: inputs have different frame counts");
            }
        }
        Tensor::cat(&feats, 1)
    }
}
