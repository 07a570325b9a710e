//! Rendered images: 8-bit RGB and linear depth, rows top-down, with atomic PNG output.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use super::error::RenderError;

/// An 8-bit RGB image, row-major, rows from top to bottom (`data[(y * width + x) * 3 + c]`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    width: u32,
    height: u32,
    data: Vec<u8>,
}

impl RgbImage {
    /// Wraps `data` (`width * height * 3` bytes, rows top-down).
    ///
    /// Errors with [`RenderError::ImageDataLength`] when the length does not match.
    pub fn new(width: u32, height: u32, data: Vec<u8>) -> Result<RgbImage, RenderError> {
        check_len(width, height, 3, data.len())?;
        Ok(RgbImage {
            width,
            height,
            data,
        })
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The pixels, `width * height * 3` bytes, rows top-down.
    pub fn as_bytes(&self) -> &[u8] {
        &self.data
    }

    /// Gives the pixel buffer back.
    pub fn into_raw(self) -> Vec<u8> {
        self.data
    }

    /// The pixel at column `x`, row `y` (row 0 is the top), or `None` outside the image.
    pub fn pixel(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let i = (y as usize * self.width as usize + x as usize) * 3;
        Some([self.data[i], self.data[i + 1], self.data[i + 2]])
    }

    /// Writes the image as an 8-bit RGB PNG. The file appears atomically: it is written to a
    /// temporary file in the same directory and renamed over `path`, so a failure never leaves
    /// a partial file (and never clobbers an existing one).
    ///
    /// Errors with [`RenderError::Write`] (missing directory, permissions, disk full).
    pub fn save_png(&self, path: impl AsRef<Path>) -> Result<(), RenderError> {
        write_png_atomic(
            path.as_ref(),
            self.width,
            self.height,
            png::ColorType::Rgb,
            png::BitDepth::Eight,
            &self.data,
        )
    }
}

/// A depth image in meters along the camera's viewing axis (planar depth, not ray length),
/// row-major, rows top-down. Pixels that see no geometry read the far clipping distance.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    width: u32,
    height: u32,
    data: Vec<f32>,
}

impl DepthImage {
    /// Wraps `data` (`width * height` depths in meters, rows top-down).
    ///
    /// Errors with [`RenderError::ImageDataLength`] when the length does not match.
    pub fn new(width: u32, height: u32, data: Vec<f32>) -> Result<DepthImage, RenderError> {
        check_len(width, height, 1, data.len())?;
        Ok(DepthImage {
            width,
            height,
            data,
        })
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The depths (meters), `width * height` values, rows top-down.
    pub fn as_slice(&self) -> &[f32] {
        &self.data
    }

    /// Gives the depth buffer back.
    pub fn into_raw(self) -> Vec<f32> {
        self.data
    }

    /// Depth (meters) at column `x`, row `y` (row 0 is the top), or `None` outside the image.
    pub fn depth(&self, x: u32, y: u32) -> Option<f32> {
        if x >= self.width || y >= self.height {
            return None;
        }
        Some(self.data[y as usize * self.width as usize + x as usize])
    }

    /// Writes the depth as a 16-bit grayscale PNG in millimeters (values clamped to
    /// 0..=65535 mm, i.e. up to 65.5 m), atomically like [`RgbImage::save_png`].
    ///
    /// Errors with [`RenderError::Write`].
    pub fn save_png_mm(&self, path: impl AsRef<Path>) -> Result<(), RenderError> {
        let mut bytes = Vec::with_capacity(self.data.len() * 2);
        for &d in &self.data {
            // NaN maps to 0 (unknown), as in common depth-PNG conventions.
            let mm = (d as f64 * 1000.0).round().clamp(0.0, 65535.0) as u16;
            bytes.extend_from_slice(&mm.to_be_bytes());
        }
        write_png_atomic(
            path.as_ref(),
            self.width,
            self.height,
            png::ColorType::Grayscale,
            png::BitDepth::Sixteen,
            &bytes,
        )
    }
}

fn check_len(width: u32, height: u32, channels: usize, len: usize) -> Result<(), RenderError> {
    let expected = width as usize * height as usize * channels;
    if len != expected {
        return Err(RenderError::ImageDataLength {
            width,
            height,
            channels,
            expected,
            len,
        });
    }
    Ok(())
}

/// Temporary sibling of `path`: same directory, hidden name with the process id.
fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "image.png".to_string());
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

fn write_png_atomic(
    path: &Path,
    width: u32,
    height: u32,
    color: png::ColorType,
    depth: png::BitDepth,
    data: &[u8],
) -> Result<(), RenderError> {
    let fail = |message: String| RenderError::Write {
        path: path.to_path_buf(),
        message,
    };
    if path.file_name().is_none() {
        return Err(fail("the path names no file".to_string()));
    }
    let tmp = temp_path(path);
    let result = (|| -> Result<(), String> {
        let file = File::create(&tmp).map_err(|e| format!("{e} (creating {})", tmp.display()))?;
        let mut out = BufWriter::new(file);
        {
            let mut encoder = png::Encoder::new(&mut out, width, height);
            encoder.set_color(color);
            encoder.set_depth(depth);
            let mut writer = encoder.write_header().map_err(|e| e.to_string())?;
            writer.write_image_data(data).map_err(|e| e.to_string())?;
            writer.finish().map_err(|e| e.to_string())?;
        }
        let file = out.into_inner().map_err(|e| e.error().to_string())?;
        file.sync_all().map_err(|e| e.to_string())?;
        drop(file);
        std::fs::rename(&tmp, path).map_err(|e| format!("{e} (renaming {})", tmp.display()))
    })();
    if let Err(message) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(fail(message));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pixel_indexing_is_row_major_top_down() {
        // 2x2: red, green / blue, white.
        let data = vec![255, 0, 0, 0, 255, 0, 0, 0, 255, 255, 255, 255];
        let img = RgbImage::new(2, 2, data).unwrap();
        assert_eq!(img.pixel(1, 0), Some([0, 255, 0]));
        assert_eq!(img.pixel(0, 1), Some([0, 0, 255]));
        assert_eq!(img.pixel(2, 0), None);
    }

    #[test]
    fn wrong_length_is_an_error_with_the_numbers() {
        let err = RgbImage::new(4, 3, vec![0; 35]).unwrap_err();
        assert_eq!(
            err,
            RenderError::ImageDataLength {
                width: 4,
                height: 3,
                channels: 3,
                expected: 36,
                len: 35
            }
        );
        assert!(DepthImage::new(2, 2, vec![0.0; 3]).is_err());
    }

    #[test]
    fn png_round_trip_and_no_leftover_temp_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.png");
        let data: Vec<u8> = (0..5 * 3 * 3).map(|i| (i * 7 % 256) as u8).collect();
        let img = RgbImage::new(5, 3, data.clone()).unwrap();
        img.save_png(&path).unwrap();
        let decoder = png::Decoder::new(std::io::BufReader::new(File::open(&path).unwrap()));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (5, 3));
        assert_eq!(&buf[..info.buffer_size()], &data[..]);
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 1, "temporary file left behind");
    }

    #[test]
    fn png_into_missing_directory_is_an_error_and_writes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("missing").join("a.png");
        let img = RgbImage::new(1, 1, vec![1, 2, 3]).unwrap();
        let err = img.save_png(&path).unwrap_err();
        assert!(matches!(err, RenderError::Write { .. }), "{err}");
        assert!(!path.exists());
    }

    #[test]
    fn depth_png_is_millimeters() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.png");
        let img = DepthImage::new(2, 1, vec![1.2345, 70.0]).unwrap();
        img.save_png_mm(&path).unwrap();
        let decoder = png::Decoder::new(std::io::BufReader::new(File::open(&path).unwrap()));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        reader.next_frame(&mut buf).unwrap();
        assert_eq!(u16::from_be_bytes([buf[0], buf[1]]), 1235);
        assert_eq!(u16::from_be_bytes([buf[2], buf[3]]), 65535);
    }
}
