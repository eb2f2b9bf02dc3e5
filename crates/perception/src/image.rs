//! Plain RGB images (row-major, like `RgbdFrame::color`) and their grayscale
//! conversion for SIFT (intensities 0..255, as kornia's SIFT expects).

use crate::PerceptionError;

/// An RGB image, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct RgbImage {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<[u8; 3]>,
}

impl RgbImage {
    /// Checks that the buffer matches the size.
    pub fn new(width: u32, height: u32, pixels: Vec<[u8; 3]>) -> Result<Self, PerceptionError> {
        if pixels.len() != width as usize * height as usize {
            return Err(PerceptionError::MalformedImage(format!(
                "{}x{} with {} pixels",
                width,
                height,
                pixels.len()
            )));
        }
        Ok(Self {
            width,
            height,
            pixels,
        })
    }

    /// From an `image` crate buffer (e.g. a PNG reference view).
    pub fn from_image(img: &image::RgbImage) -> Self {
        let pixels = img.pixels().map(|p| p.0).collect();
        Self {
            width: img.width(),
            height: img.height(),
            pixels,
        }
    }

    /// Loads a PNG (or any format the `image` build supports).
    pub fn load(path: &std::path::Path) -> Result<Self, PerceptionError> {
        let img = image::open(path).map_err(|e| PerceptionError::Io(e.to_string()))?;
        Ok(Self::from_image(&img.to_rgb8()))
    }
}

/// A grayscale float image.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GrayImage {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
}

/// ITU-R BT.601 luma in 0..255.
#[inline]
pub fn luma(p: [u8; 3]) -> f32 {
    0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32
}

/// Grayscale of the sub-rectangle `[u0, u1) x [v0, v1)` of a row-major RGB
/// buffer of width `w`, written into `out` (reused between calls).
pub fn gray_crop(
    pixels: &[[u8; 3]],
    w: usize,
    u0: usize,
    v0: usize,
    u1: usize,
    v1: usize,
    out: &mut GrayImage,
) {
    out.width = u1.saturating_sub(u0);
    out.height = v1.saturating_sub(v0);
    out.data.clear();
    for v in v0..v1 {
        let row = &pixels[v * w..(v + 1) * w];
        out.data.extend(row[u0..u1].iter().map(|&p| luma(p)));
    }
}
