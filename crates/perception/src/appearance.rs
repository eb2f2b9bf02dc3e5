//! Appendix C's semantic score `s^y`, the colour part: a hue-saturation
//! histogram of the target (from the reference views' target pixels)
//! against that of each cluster (from its fused points' colours).
//!
//! Why a histogram of the cluster's points and not of its sub-image: an
//! object seen from 2-3 m at 320x240 covers 10-20 px, where SIFT finds no
//! features at all, and its rectangle is half background; the fused points
//! are the object's own and accumulate over every frame that saw it.
//! Hue and saturation, not RGB: Lambert shading scales RGB and leaves both
//! unchanged, so the faces of one object agree (Swain and Ballard's colour
//! indexing, with Bhattacharyya's coefficient for the comparison).

use crate::RgbImage;

/// Hue bins (soft: each chromatic colour is split between its two nearest).
const HUE_BINS: usize = 18;
/// Saturation bands of a chromatic colour: `[S_CHROMA, 0.5)`, `[0.5, 1]`.
const SAT_BANDS: usize = 2;
/// Achromatic colours (saturation below `S_CHROMA` or value below
/// `V_DARK`) by value: dark, mid, light.
const GREY_BINS: usize = 3;
/// Length of a [`ColorHistogram`].
pub const BINS: usize = HUE_BINS * SAT_BANDS + GREY_BINS;
const S_CHROMA: f32 = 0.15;
const V_DARK: f32 = 0.15;

/// A normalised hue-saturation histogram (sums to 1, or all zero when empty).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ColorHistogram {
    pub bins: [f32; BINS],
    /// How many colours went in.
    pub count: usize,
}

impl Default for ColorHistogram {
    fn default() -> Self {
        Self {
            bins: [0.0; BINS],
            count: 0,
        }
    }
}

/// Hue in [0, 1), saturation and value in [0, 1].
fn hsv(p: [u8; 3]) -> (f32, f32, f32) {
    let [r, g, b] = p.map(|c| c as f32 / 255.0);
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let c = max - min;
    let s = if max > 0.0 { c / max } else { 0.0 };
    let h = if c <= 0.0 {
        0.0
    } else if max == r {
        ((g - b) / c).rem_euclid(6.0) / 6.0
    } else if max == g {
        ((b - r) / c + 2.0) / 6.0
    } else {
        ((r - g) / c + 4.0) / 6.0
    };
    (h, s, max)
}

impl ColorHistogram {
    /// The histogram of some colours.
    pub fn from_colors<'a>(colors: impl IntoIterator<Item = &'a [u8; 3]>) -> Self {
        let mut h = Self::default();
        for &c in colors {
            h.add(c);
        }
        h.normalize();
        h
    }

    /// The histogram of the masked pixels of reference views (every pixel
    /// where a view has no mask).
    pub fn from_views(views: &[ReferenceView]) -> Self {
        let mut h = Self::default();
        for v in views {
            for (i, &p) in v.image.pixels.iter().enumerate() {
                if v.mask
                    .as_ref()
                    .is_none_or(|m| m.get(i).copied().unwrap_or(false))
                {
                    h.add(p);
                }
            }
        }
        h.normalize();
        h
    }

    /// The bins a colour falls in and their weights (summing to 1): two
    /// neighbouring hue bins for a chromatic colour, one grey bin otherwise.
    pub fn soft_bins(p: [u8; 3]) -> [(usize, f32); 2] {
        let (hue, s, v) = hsv(p);
        if s < S_CHROMA || v < V_DARK {
            let g = ((v * GREY_BINS as f32) as usize).min(GREY_BINS - 1);
            return [(HUE_BINS * SAT_BANDS + g, 1.0), (0, 0.0)];
        }
        let band = usize::from(s >= 0.5);
        let x = hue * HUE_BINS as f32 - 0.5;
        let lo = x.floor();
        let w = x - lo;
        let i0 = (lo as i64).rem_euclid(HUE_BINS as i64) as usize;
        let i1 = (i0 + 1) % HUE_BINS;
        [(band * HUE_BINS + i0, 1.0 - w), (band * HUE_BINS + i1, w)]
    }

    /// [`Self::from_views`], or `None` when the views hold no target pixel.
    pub fn of_target(views: &[ReferenceView]) -> Option<Self> {
        Some(Self::from_views(views)).filter(|h| h.count > 0)
    }

    fn add(&mut self, p: [u8; 3]) {
        self.count += 1;
        for (b, w) in Self::soft_bins(p) {
            self.bins[b] += w;
        }
    }

    fn normalize(&mut self) {
        let t: f32 = self.bins.iter().sum();
        if t > 0.0 {
            self.bins.iter_mut().for_each(|b| *b /= t);
        }
    }

    /// Bhattacharyya's coefficient `sum sqrt(p q)` in [0, 1] (1: the same
    /// distribution); 0 when either is empty.
    pub fn similarity(&self, o: &ColorHistogram) -> f32 {
        if self.count == 0 || o.count == 0 {
            return 0.0;
        }
        self.bins
            .iter()
            .zip(&o.bins)
            .map(|(a, b)| (a * b).sqrt())
            .sum::<f32>()
            .min(1.0)
    }
}

/// A reference view of the target: an image and, where known, which of its
/// pixels show the target (a rendered view's depth, a product photo's
/// matte). Without a mask the whole image counts as the target.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceView {
    pub image: RgbImage,
    pub mask: Option<Vec<bool>>,
}

impl ReferenceView {
    /// A reference photograph from a PNG file. An alpha channel with any
    /// pixel below half opacity is the target's matte; an opaque image
    /// counts as the target throughout.
    pub fn load_png(path: &std::path::Path) -> Result<Self, crate::PerceptionError> {
        let img = image::open(path)
            .map_err(|e| crate::PerceptionError::Io(format!("{}: {e}", path.display())))?
            .to_rgba8();
        let (width, height) = img.dimensions();
        if width < 16 || height < 16 {
            return Err(crate::PerceptionError::MalformedImage(format!(
                "{}: {width}x{height} is too small for a reference view (at least 16x16)",
                path.display()
            )));
        }
        let pixels = img.pixels().map(|p| [p.0[0], p.0[1], p.0[2]]).collect();
        let mask: Vec<bool> = img.pixels().map(|p| p.0[3] >= 128).collect();
        let image = RgbImage::new(width, height, pixels)?;
        let matte = mask.iter().any(|&m| !m);
        if matte && !mask.iter().any(|&m| m) {
            return Err(crate::PerceptionError::MalformedImage(format!(
                "{}: fully transparent, no pixel shows the target",
                path.display()
            )));
        }
        Ok(Self {
            image,
            mask: matte.then_some(mask),
        })
    }

    /// Writes the view as an RGBA PNG whose alpha is the matte (what
    /// [`ReferenceView::load_png`] reads back).
    pub fn save_png(&self, path: &std::path::Path) -> Result<(), crate::PerceptionError> {
        let (w, h) = (self.image.width, self.image.height);
        let mut buf = image::RgbaImage::new(w, h);
        for (k, (px, p)) in buf.pixels_mut().zip(&self.image.pixels).enumerate() {
            let a = self
                .mask
                .as_ref()
                .map_or(255, |m| if m[k] { 255 } else { 0 });
            *px = image::Rgba([p[0], p[1], p[2], a]);
        }
        buf.save(path)
            .map_err(|e| crate::PerceptionError::Io(format!("{}: {e}", path.display())))
    }
}

impl From<RgbImage> for ReferenceView {
    fn from(image: RgbImage) -> Self {
        Self { image, mask: None }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_png_round_trip_keeps_pixels_and_matte() {
        let (w, h) = (20u32, 18u32);
        let pixels: Vec<[u8; 3]> = (0..w * h).map(|k| [k as u8, (k * 3) as u8, 7]).collect();
        let mask: Vec<bool> = (0..w * h).map(|k| k % 3 != 0).collect();
        let v = ReferenceView {
            image: RgbImage::new(w, h, pixels).unwrap(),
            mask: Some(mask),
        };
        let dir = std::env::temp_dir().join(format!("gpomcp-ref-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("v.png");
        v.save_png(&p).unwrap();
        assert_eq!(ReferenceView::load_png(&p).unwrap(), v);
        let opaque = ReferenceView {
            mask: None,
            ..v.clone()
        };
        opaque.save_png(&p).unwrap();
        assert_eq!(ReferenceView::load_png(&p).unwrap().mask, None);
        std::fs::write(&p, b"not a png").unwrap();
        let e = ReferenceView::load_png(&p).unwrap_err().to_string();
        assert!(e.contains("v.png"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    fn shade(p: [u8; 3], k: f32) -> [u8; 3] {
        p.map(|c| (c as f32 * k) as u8)
    }

    #[test]
    fn shading_keeps_the_histogram_and_hues_tell_apart() {
        let teal = [60u8, 170, 160];
        let orange = [220u8, 130, 40];
        let lit: Vec<[u8; 3]> = (0..50)
            .map(|i| shade(teal, 0.5 + i as f32 * 0.01))
            .collect();
        let dark: Vec<[u8; 3]> = (0..50)
            .map(|i| shade(teal, 0.3 + i as f32 * 0.01))
            .collect();
        let other: Vec<[u8; 3]> = (0..50)
            .map(|i| shade(orange, 0.5 + i as f32 * 0.01))
            .collect();
        let (a, b, c) = (
            ColorHistogram::from_colors(&lit),
            ColorHistogram::from_colors(&dark),
            ColorHistogram::from_colors(&other),
        );
        assert!(a.similarity(&b) > 0.95, "{}", a.similarity(&b));
        assert!(a.similarity(&c) < 0.05, "{}", a.similarity(&c));
        assert_eq!(a.similarity(&ColorHistogram::default()), 0.0);
        let s: f32 = a.bins.iter().sum();
        assert!((s - 1.0).abs() < 1e-5);
    }

    #[test]
    fn masks_leave_the_background_out() {
        let mut px = vec![[128u8; 3]; 100];
        let mut mask = vec![false; 100];
        for i in 0..20 {
            px[i] = [200, 40, 40];
            mask[i] = true;
        }
        let img = RgbImage::new(10, 10, px).unwrap();
        let red = ColorHistogram::from_colors(&[[200u8, 40, 40]]);
        let masked = ColorHistogram::from_views(&[ReferenceView {
            image: img.clone(),
            mask: Some(mask),
        }]);
        let whole = ColorHistogram::from_views(&[img.into()]);
        assert!(masked.similarity(&red) > 0.99);
        assert!(whole.similarity(&red) < 0.5, "{}", whole.similarity(&red));
    }
}
