//! Rollout videos: animated GIFs from RGB8 frames (camera observations, rendered images or raw
//! buffers), written atomically.
//!
//! - [`write_gif`] / [`encode_gif`]: a whole list of frames at a frame rate.
//! - [`GifWriter`]: the same, one frame at a time (e.g. while an episode runs).
//! - [`RgbFrame`]: what counts as a frame — [`CameraFrame`], [`RgbView`], and with the
//!   `render` feature `olx_core::render::RgbImage`.
//!
//! **Quantization.** GIF frames hold at most 256 colours. Every frame is mapped onto one fixed
//! global palette ([`PALETTE`]: a 6×6×6 colour cube plus 40 extra greys) by exact
//! nearest-colour search, which takes a few integer operations per pixel. That is far cheaper
//! than learning a palette per frame (NeuQuant, the `gif` crate's `Frame::from_rgb_speed`),
//! keeps colours identical from frame to frame (no palette flicker), makes the output a pure
//! function of the pixels, and leaves `color_quant` out of the dependency tree. The cost is
//! banding on smooth gradients: a colour comes back at most 25.5·√3 ≈ 44 away (Euclidean, in
//! 0–255 units; the half-diagonal of a cube cell), a grey at most 3.2 per channel, which the
//! flat-shaded benchmark scenes hardly show.
//!
//! ```
//! use olx::video::{encode_gif, RgbView};
//!
//! let red = [255u8, 0, 0].repeat(4 * 2);
//! let blue = [0u8, 0, 255].repeat(4 * 2);
//! let frames = [RgbView::new(4, 2, &red), RgbView::new(4, 2, &blue)];
//! let bytes = encode_gif(&frames, 10.0)?;
//! assert_eq!(&bytes[..6], b"GIF89a");
//! # Ok::<(), olx::video::VideoError>(())
//! ```

use std::path::{Path, PathBuf};

use olx_core::env::CameraFrame;

/// Largest frame rate (Hz): GIF delays count hundredths of a second.
pub const MAX_FPS: f64 = 100.0;

/// Smallest frame rate (Hz): one frame per `u16::MAX` hundredths of a second.
pub const MIN_FPS: f64 = 100.0 / u16::MAX as f64;

/// Errors of video encoding and writing. Every variant carries the offending values.
#[derive(Debug, thiserror::Error)]
pub enum VideoError {
    /// No frames were given (a GIF needs at least one).
    #[error("a GIF needs at least one frame, got none")]
    NoFrames,
    /// A frame rate that is not finite or outside [`MIN_FPS`]..=[`MAX_FPS`].
    #[error("frame rate {fps} Hz is not between {MIN_FPS:.4} and {MAX_FPS} Hz")]
    InvalidFps {
        /// The rate given.
        fps: f64,
    },
    /// A zero side, or a side above the GIF limit of 65535 pixels.
    #[error("frame size {width}x{height}: both sides must be between 1 and 65535 pixels")]
    InvalidSize {
        /// Frame width (pixels).
        width: u32,
        /// Frame height (pixels).
        height: u32,
    },
    /// A frame whose size differs from the first frame's (all frames share one canvas).
    #[error("frame {index} is {width}x{height}, but the video is {video_width}x{video_height}")]
    SizeMismatch {
        /// Position of the frame (0-based).
        index: usize,
        /// Its width (pixels).
        width: u32,
        /// Its height (pixels).
        height: u32,
        /// The video's width (pixels).
        video_width: u32,
        /// The video's height (pixels).
        video_height: u32,
    },
    /// A frame whose buffer is not `width × height × 3` bytes.
    #[error("frame {index} ({width}x{height}) has {got} bytes, RGB8 needs {expected}")]
    BufferLength {
        /// Position of the frame (0-based).
        index: usize,
        /// Its width (pixels).
        width: u32,
        /// Its height (pixels).
        height: u32,
        /// `width × height × 3`.
        expected: usize,
        /// Bytes given.
        got: usize,
    },
    /// The GIF encoder failed.
    #[error("GIF encoding failed: {0}")]
    Encode(String),
    /// Writing the file failed; an existing file at `path` was left as it was.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The destination.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// An RGB8 image: `height` rows of `width` pixels, top row first, 3 bytes per pixel.
pub trait RgbFrame {
    /// `(width, height)` in pixels.
    fn size(&self) -> (u32, u32);
    /// The pixels, `width × height × 3` bytes, rows top-down.
    fn rgb(&self) -> &[u8];
}

impl RgbFrame for CameraFrame {
    fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }
    fn rgb(&self) -> &[u8] {
        &self.rgb
    }
}

#[cfg(feature = "render")]
impl RgbFrame for olx_core::render::RgbImage {
    fn size(&self) -> (u32, u32) {
        (self.width(), self.height())
    }
    fn rgb(&self) -> &[u8] {
        self.as_bytes()
    }
}

impl<T: RgbFrame + ?Sized> RgbFrame for &T {
    fn size(&self) -> (u32, u32) {
        (**self).size()
    }
    fn rgb(&self) -> &[u8] {
        (**self).rgb()
    }
}

/// A borrowed RGB8 buffer as a frame (the length is checked when the frame is encoded).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RgbView<'a> {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width × height × 3` bytes, rows top-down.
    pub data: &'a [u8],
}

impl<'a> RgbView<'a> {
    /// Views `data` as a `width` x `height` RGB8 image.
    pub fn new(width: u32, height: u32, data: &'a [u8]) -> Self {
        Self {
            width,
            height,
            data,
        }
    }
}

impl RgbFrame for RgbView<'_> {
    fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }
    fn rgb(&self) -> &[u8] {
        self.data
    }
}

/// Channel levels of the colour cube (palette indices `0..216`, `36 r + 6 g + b`).
const CUBE: [u8; 6] = [0, 51, 102, 153, 204, 255];
/// Number of extra greys (palette indices `216..256`).
const GREYS: usize = 40;

const fn grey_level(k: usize) -> u8 {
    // Evenly spaced strictly between black and white: 255 (k + 1) / 41, rounded.
    const STEPS: usize = GREYS + 1;
    ((255 * (k + 1) + STEPS / 2) / STEPS) as u8
}

const fn make_palette() -> [u8; 768] {
    let mut p = [0u8; 768];
    let mut i = 0;
    while i < 216 {
        p[3 * i] = CUBE[i / 36];
        p[3 * i + 1] = CUBE[(i / 6) % 6];
        p[3 * i + 2] = CUBE[i % 6];
        i += 1;
    }
    let mut k = 0;
    while k < GREYS {
        let g = grey_level(k);
        p[3 * (216 + k)] = g;
        p[3 * (216 + k) + 1] = g;
        p[3 * (216 + k) + 2] = g;
        k += 1;
    }
    p
}

/// The global palette of every GIF written here, `[r, g, b]` × 256: a 6×6×6 cube of the
/// levels 0, 51, …, 255 (index `36 r + 6 g + b`), then 40 greys evenly spaced between black
/// and white.
pub const PALETTE: [u8; 768] = make_palette();

fn sq(a: i32, b: i32) -> i32 {
    (a - b) * (a - b)
}

/// Index in [`PALETTE`] of the colour nearest to `rgb` (squared Euclidean distance; ties go
/// to the cube).
pub fn palette_index(rgb: [u8; 3]) -> u8 {
    let [r, g, b] = rgb.map(i32::from);
    // The cube is a product grid: rounding each channel gives its nearest point.
    let level = |c: i32| (c + 25) / 51;
    let (lr, lg, lb) = (level(r), level(g), level(b));
    let cube_d = sq(r, lr * 51) + sq(g, lg * 51) + sq(b, lb * 51);
    // Distance to a grey v is |c − m|² + 3 (m − v)² with m the mean: the nearest grey is the
    // one nearest to m; check the neighbours of the rounded index to be safe.
    let sum = r + g + b;
    let guess =
        ((sum * (GREYS as i32 + 1) + 3 * 255 / 2) / (3 * 255) - 1).clamp(0, GREYS as i32 - 1);
    let mut best = (cube_d, (36 * lr + 6 * lg + lb) as u8);
    for k in (guess - 1).max(0)..=(guess + 1).min(GREYS as i32 - 1) {
        let v = i32::from(grey_level(k as usize));
        let d = sq(r, v) + sq(g, v) + sq(b, v);
        if d < best.0 {
            best = (d, (216 + k) as u8);
        }
    }
    best.1
}

/// Checks a frame rate and returns it.
fn check_fps(fps: f64) -> Result<f64, VideoError> {
    if fps.is_finite() && (MIN_FPS..=MAX_FPS).contains(&fps) {
        Ok(fps)
    } else {
        Err(VideoError::InvalidFps { fps })
    }
}

/// Streaming GIF encoder: frames are quantized and compressed as they are pushed; the file
/// appears only when [`GifWriter::save`] succeeds. Loops forever when played.
pub struct GifWriter {
    encoder: gif::Encoder<Vec<u8>>,
    width: u32,
    height: u32,
    fps: f64,
    frames: usize,
    /// Delay time already handed out (hundredths of a second), so rounding never drifts.
    elapsed_cs: u64,
    indices: Vec<u8>,
}

impl std::fmt::Debug for GifWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GifWriter")
            .field("width", &self.width)
            .field("height", &self.height)
            .field("fps", &self.fps)
            .field("frames", &self.frames)
            .finish()
    }
}

impl GifWriter {
    /// A writer for `width` x `height` frames shown at `fps` frames per second.
    ///
    /// GIF delays are whole hundredths of a second: frame `i` is shown from
    /// `round(100 i / fps)` to `round(100 (i + 1) / fps)` cs, so the total duration is exact
    /// (note that many viewers play delays under 2 cs, i.e. `fps > 50`, slower).
    ///
    /// Errors with [`VideoError::InvalidFps`] and [`VideoError::InvalidSize`].
    pub fn new(width: u32, height: u32, fps: f64) -> Result<Self, VideoError> {
        let fps = check_fps(fps)?;
        let side_ok = |s: u32| (1..=u32::from(u16::MAX)).contains(&s);
        if !side_ok(width) || !side_ok(height) {
            return Err(VideoError::InvalidSize { width, height });
        }
        let mut encoder = gif::Encoder::new(Vec::new(), width as u16, height as u16, &PALETTE)
            .map_err(|e| VideoError::Encode(e.to_string()))?;
        encoder
            .set_repeat(gif::Repeat::Infinite)
            .map_err(|e| VideoError::Encode(e.to_string()))?;
        Ok(Self {
            encoder,
            width,
            height,
            fps,
            frames: 0,
            elapsed_cs: 0,
            indices: Vec::with_capacity(width as usize * height as usize),
        })
    }

    /// Frame width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Frame height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Frames pushed so far.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Quantizes `frame` onto [`PALETTE`] and appends it.
    ///
    /// Errors with [`VideoError::SizeMismatch`] (a size other than the writer's),
    /// [`VideoError::BufferLength`] (a buffer that is not `width × height × 3` bytes) or
    /// [`VideoError::Encode`]; a rejected frame is not added.
    pub fn push(&mut self, frame: &impl RgbFrame) -> Result<(), VideoError> {
        let index = self.frames;
        let (width, height) = frame.size();
        if (width, height) != (self.width, self.height) {
            return Err(VideoError::SizeMismatch {
                index,
                width,
                height,
                video_width: self.width,
                video_height: self.height,
            });
        }
        let rgb = frame.rgb();
        let expected = width as usize * height as usize * 3;
        if rgb.len() != expected {
            return Err(VideoError::BufferLength {
                index,
                width,
                height,
                expected,
                got: rgb.len(),
            });
        }
        self.indices.clear();
        self.indices.extend(
            rgb.chunks_exact(3)
                .map(|p| palette_index([p[0], p[1], p[2]])),
        );
        let end_cs = ((index as f64 + 1.0) * 100.0 / self.fps).round() as u64;
        // At most 100 / MIN_FPS + 1 = u16::MAX + 1; clamped for that last rounding step.
        let delay = end_cs
            .saturating_sub(self.elapsed_cs)
            .min(u64::from(u16::MAX)) as u16;
        let gif_frame = gif::Frame {
            delay,
            width: width as u16,
            height: height as u16,
            buffer: std::borrow::Cow::Borrowed(&self.indices),
            ..gif::Frame::default()
        };
        self.encoder
            .write_frame(&gif_frame)
            .map_err(|e| VideoError::Encode(e.to_string()))?;
        self.elapsed_cs = end_cs;
        self.frames += 1;
        Ok(())
    }

    /// Ends the GIF and returns its bytes. Errors with [`VideoError::NoFrames`] when no frame
    /// was pushed, [`VideoError::Encode`].
    pub fn into_bytes(self) -> Result<Vec<u8>, VideoError> {
        if self.frames == 0 {
            return Err(VideoError::NoFrames);
        }
        self.encoder
            .into_inner()
            .map_err(|e| VideoError::Encode(e.to_string()))
    }

    /// Ends the GIF and writes it to `path` atomically (a temporary file beside it, then a
    /// rename: a reader never sees half a file, and a failure keeps any old file). The parent
    /// directory must exist.
    ///
    /// Errors as [`GifWriter::into_bytes`], and with [`VideoError::Write`].
    pub fn save(self, path: impl AsRef<Path>) -> Result<(), VideoError> {
        let path = path.as_ref();
        let bytes = self.into_bytes()?;
        olx_core::fsio::write_atomic(path, &bytes, false).map_err(|source| VideoError::Write {
            path: path.to_path_buf(),
            source,
        })
    }
}

/// Encodes `frames` (all of one size) as a looping GIF shown at `fps` frames per second.
///
/// Errors with [`VideoError::NoFrames`], [`VideoError::InvalidFps`],
/// [`VideoError::InvalidSize`], [`VideoError::SizeMismatch`] and [`VideoError::BufferLength`]
/// (naming the frame), [`VideoError::Encode`].
pub fn encode_gif<F: RgbFrame>(frames: &[F], fps: f64) -> Result<Vec<u8>, VideoError> {
    let first = frames.first().ok_or(VideoError::NoFrames)?;
    check_fps(fps)?;
    let (width, height) = first.size();
    let mut writer = GifWriter::new(width, height, fps)?;
    for f in frames {
        writer.push(f)?;
    }
    writer.into_bytes()
}

/// Writes `frames` as a looping GIF at `fps` frames per second to `path`, atomically (see
/// [`GifWriter::save`]); nothing is written when a frame is rejected.
///
/// Errors as [`encode_gif`], and with [`VideoError::Write`].
pub fn write_gif<F: RgbFrame>(
    path: impl AsRef<Path>,
    frames: &[F],
    fps: f64,
) -> Result<(), VideoError> {
    let path = path.as_ref();
    let bytes = encode_gif(frames, fps)?;
    olx_core::fsio::write_atomic(path, &bytes, false).map_err(|source| VideoError::Write {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn colour(i: u8) -> [u8; 3] {
        let p = &PALETTE[3 * i as usize..3 * i as usize + 3];
        [p[0], p[1], p[2]]
    }

    fn dist2(a: [u8; 3], b: [u8; 3]) -> i32 {
        (0..3).map(|c| sq(a[c] as i32, b[c] as i32)).sum()
    }

    #[test]
    fn palette_colours_map_to_themselves() {
        for i in 0..=255u8 {
            assert_eq!(colour(palette_index(colour(i))), colour(i), "index {i}");
        }
    }

    #[test]
    fn quantization_is_the_exact_nearest_colour() {
        // A deterministic spread of colours (an LCG), checked against brute force.
        let mut x: u32 = 12345;
        for _ in 0..3000 {
            x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            let c = [(x >> 24) as u8, (x >> 16) as u8, (x >> 8) as u8];
            let best = (0..=255u8).map(|i| dist2(c, colour(i))).min().unwrap();
            let got = dist2(c, colour(palette_index(c)));
            assert_eq!(got, best, "{c:?} -> {:?}", colour(palette_index(c)));
            // Never worse than the cube alone: half a cell's diagonal, 25.5² · 3.
            assert!(got <= 1950, "{c:?}: squared error {got}");
        }
        for v in 0..=255u8 {
            let q = colour(palette_index([v, v, v]));
            assert!(q.iter().all(|&c| c.abs_diff(v) <= 4), "grey {v} -> {q:?}");
        }
    }

    #[test]
    fn bad_rates_and_sizes_are_rejected() {
        for fps in [0.0, -1.0, f64::NAN, f64::INFINITY, 100.5, MIN_FPS / 2.0] {
            assert!(matches!(
                GifWriter::new(4, 4, fps),
                Err(VideoError::InvalidFps { .. })
            ));
        }
        assert!(matches!(
            GifWriter::new(0, 4, 10.0),
            Err(VideoError::InvalidSize { width: 0, .. })
        ));
        assert!(matches!(
            GifWriter::new(70_000, 4, 10.0),
            Err(VideoError::InvalidSize { .. })
        ));
    }
}
