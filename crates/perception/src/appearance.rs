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

/// Colours darker than this sum of channels (0..765) say little about
/// their paint: sensor noise and rounding move their chromaticity far.
const MIN_BRIGHTNESS: u32 = 90;
/// Side of the chromaticity grid cell (in `r / S`, `g / S`) that seeds an
/// object's colour modes.
const MODE_CELL: f32 = 0.02;
/// Colours within this chromaticity distance of a mode's mean belong to it.
const MODE_RADIUS: f32 = 0.03;
/// Modes with less of an object's colours than this are left out: voxels
/// that straddle two paints blend them into colours neither has.
const MIN_MODE_SHARE: f32 = 0.01;
/// Fewest colours a mode needs: a share of a handful of voxels is noise.
const MIN_MODE_MEMBERS: usize = 4;
/// Most modes an object is split into.
const MAX_MODES: usize = 8;
/// A mode is one of the target's paints when a palette colour lies this
/// close in chromaticity.
const HELD_DISTANCE: f32 = 0.025;
/// Share of an object's colours, as pseudo-colours half of which the target
/// holds, that pulls [`Palette::containment`] towards 1/2 when the object
/// shows little beside its dominant colour.
const SECONDARY_PRIOR: f32 = 0.05;
/// Share of the references' colours a palette entry needs.
const PALETTE_SHARE: f32 = 0.002;

/// Shading-invariant chromaticity `(r / S, g / S)`, `S = r + g + b`, or
/// `None` for a colour too dark to tell ([`MIN_BRIGHTNESS`]).
fn chromaticity(p: [u8; 3]) -> Option<[f32; 2]> {
    let s = p.iter().map(|&c| c as u32).sum::<u32>();
    (s >= MIN_BRIGHTNESS).then(|| [p[0] as f32 / s as f32, p[1] as f32 / s as f32])
}

fn dist2(a: [f32; 2], b: [f32; 2]) -> f32 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

/// The target's paints: the chromaticities its reference views show, each
/// on at least [`PALETTE_SHARE`] of their target pixels.
///
/// Why beside the [`ColorHistogram`]: a look-alike with the target's main
/// colour scores high on the whole histogram, which that colour dominates,
/// but its stripes and prints are other paints. The palette asks the
/// asymmetric question "does the target have each colour this object
/// shows?", which a partial view of the target passes (it shows some of the
/// target's paints) and a look-alike fails.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Palette {
    colors: Vec<[f32; 2]>,
}

impl Palette {
    /// The palette of the masked pixels of reference views.
    pub fn of_target(views: &[ReferenceView]) -> Self {
        let xs = views.iter().flat_map(|v| {
            v.image
                .pixels
                .iter()
                .enumerate()
                .filter_map(move |(i, &p)| {
                    let masked = v
                        .mask
                        .as_ref()
                        .is_none_or(|m| m.get(i).copied().unwrap_or(false));
                    masked.then(|| chromaticity(p)).flatten()
                })
        });
        let cells = cell_means(xs, 0.005);
        let n: u32 = cells.values().map(|c| c.0).sum();
        let min = (PALETTE_SHARE * n as f32).max(1.0) as u32;
        let mut colors: Vec<[f32; 2]> = cells
            .into_values()
            .filter(|(c, _)| *c >= min)
            .map(|(_, mean)| mean)
            .collect();
        colors.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
        Self { colors }
    }

    fn holds(&self, x: [f32; 2]) -> bool {
        self.colors
            .iter()
            .any(|&c| dist2(c, x) <= HELD_DISTANCE * HELD_DISTANCE)
    }

    /// Palette containment in [0, 1]: how much of an object's secondary
    /// colour modes (all but its dominant one, by their colours) are paints
    /// of the target, shrunk towards 1/2 by [`SECONDARY_PRIOR`]; 0 when its
    /// dominant colour is not one; `None` when the object shows no mode
    /// bright enough to tell or the palette is empty.
    pub fn containment<'a>(&self, colors: impl IntoIterator<Item = &'a [u8; 3]>) -> Option<f32> {
        if self.colors.is_empty() {
            return None;
        }
        let mut xs: Vec<[f32; 2]> = colors
            .into_iter()
            .filter_map(|&p| chromaticity(p))
            .collect();
        let n = xs.len() as f32;
        let mut modes: Vec<([f32; 2], f32, bool)> = Vec::with_capacity(MAX_MODES);
        while modes.len() < MAX_MODES {
            let Some((mean, members)) = densest_mode(&xs) else {
                break;
            };
            let share = members as f32 / n;
            if share < MIN_MODE_SHARE || members < MIN_MODE_MEMBERS {
                break;
            }
            modes.push((mean, share, self.holds(mean)));
            xs.retain(|&x| dist2(x, mean) > MODE_RADIUS * MODE_RADIUS);
        }
        let paints: Vec<[f32; 2]> = modes.iter().filter(|m| m.2).map(|m| m.0).collect();
        let (dominant, secondary) = modes.split_first()?;
        if !dominant.2 {
            return Some(0.0);
        }
        // The dominant colour is the one a look-alike shares; the verdict
        // is in the others. A voxel across the border of two paints
        // averages them: its chromaticity lies between theirs.
        let (mut total, mut held) = (0.0f32, 0.0f32);
        // Sensor noise spreads the dominant paint's few voxels past its radius.
        let tail = |x: [f32; 2]| dist2(x, dominant.0) <= 4.0 * MODE_RADIUS * MODE_RADIUS;
        for &(x, share, h) in secondary.iter().filter(|m| !tail(m.0)) {
            total += share;
            if h || blends(&paints, x) {
                held += share;
            }
        }
        Some((held + 0.5 * SECONDARY_PRIOR) / (total + SECONDARY_PRIOR))
    }
}

/// Whether `x` lies within [`HELD_DISTANCE`] of the segment between two of
/// `paints` (an average of the two colours).
fn blends(paints: &[[f32; 2]], x: [f32; 2]) -> bool {
    paints.iter().enumerate().any(|(i, &a)| {
        paints[i + 1..].iter().any(|&b| {
            let ab = [b[0] - a[0], b[1] - a[1]];
            let l2 = ab[0] * ab[0] + ab[1] * ab[1];
            let t = if l2 > 0.0 {
                (((x[0] - a[0]) * ab[0] + (x[1] - a[1]) * ab[1]) / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            dist2(x, [a[0] + t * ab[0], a[1] + t * ab[1]]) <= HELD_DISTANCE * HELD_DISTANCE
        })
    })
}

/// The mean of the colours near the densest [`MODE_CELL`] cell, and how
/// many there are (one mean-shift step from the cell's centroid).
fn densest_mode(xs: &[[f32; 2]]) -> Option<([f32; 2], usize)> {
    let (_, (_, seed)) = cell_means(xs.iter().copied(), MODE_CELL)
        .into_iter()
        .max_by_key(|(k, (c, _))| (*c, std::cmp::Reverse(*k)))?;
    let (mut sum, mut m) = ([0.0f32; 2], 0usize);
    for &x in xs {
        if dist2(x, seed) <= MODE_RADIUS * MODE_RADIUS {
            sum[0] += x[0];
            sum[1] += x[1];
            m += 1;
        }
    }
    (m > 0).then(|| ([sum[0] / m as f32, sum[1] / m as f32], m))
}

/// Chromaticities binned on a grid of side `cell`: per cell, how many and
/// their mean.
fn cell_means(
    xs: impl IntoIterator<Item = [f32; 2]>,
    cell: f32,
) -> rustc_hash::FxHashMap<(i32, i32), (u32, [f32; 2])> {
    let mut cells: rustc_hash::FxHashMap<(i32, i32), (u32, [f32; 2])> = Default::default();
    for x in xs {
        let e = cells
            .entry(((x[0] / cell) as i32, (x[1] / cell) as i32))
            .or_insert((0, [0.0; 2]));
        e.0 += 1;
        e.1[0] += x[0];
        e.1[1] += x[1];
    }
    for (c, s) in cells.values_mut() {
        *s = [s[0] / *c as f32, s[1] / *c as f32];
    }
    cells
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

    /// `n` copies of each colour, shaded by factors from 0.6 to 1.0.
    fn shaded(paints: &[([u8; 3], usize)]) -> Vec<[u8; 3]> {
        paints
            .iter()
            .flat_map(|&(p, n)| (0..n).map(move |i| shade(p, 0.6 + 0.4 * i as f32 / n as f32)))
            .collect()
    }

    #[test]
    fn the_palette_tells_a_look_alike_from_a_partial_view() {
        let base = [200u8, 170, 150];
        let (red, blue, green) = ([210u8, 40, 40], [40u8, 60, 200], [50u8, 190, 60]);
        let target = shaded(&[(base, 300), (red, 40), (blue, 40), (green, 40)]);
        let refs = [ReferenceView::from(RgbImage::new(42, 10, target).unwrap())];
        let palette = Palette::of_target(&refs);
        // One face of the target: its main colour, one print, and voxels
        // that straddle the two.
        let mix = [205u8, 105, 95];
        let partial = shaded(&[(base, 60), (red, 15), (mix, 6)]);
        // A look-alike: the same main colour, other prints.
        let (orange, violet) = ([230u8, 140, 20], [150u8, 40, 190]);
        let look_alike = shaded(&[(base, 60), (orange, 12), (violet, 12)]);
        let (p, l) = (
            palette.containment(&partial).unwrap(),
            palette.containment(&look_alike).unwrap(),
        );
        assert!(p > 0.8, "partial view {p}");
        assert!(l < 0.2, "look-alike {l}");
        // The whole histogram cannot tell them apart.
        let h = ColorHistogram::of_target(&refs).unwrap();
        let hl = ColorHistogram::from_colors(&look_alike).similarity(&h);
        assert!(hl > 0.7, "{hl}");
        // Another main colour is not the target whatever its prints.
        let other = shaded(&[([60u8, 170, 160], 60), (red, 15)]);
        assert_eq!(palette.containment(&other), Some(0.0));
        // Nothing beside the main colour: the prior's 1/2.
        let plain = shaded(&[(base, 60)]);
        assert!((palette.containment(&plain).unwrap() - 0.5).abs() < 1e-6);
        // Too dark to tell, or no references.
        assert_eq!(palette.containment(&[[10u8, 10, 10]; 20]), None);
        assert_eq!(Palette::default().containment(&partial), None);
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
