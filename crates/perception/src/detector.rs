//! Algorithm 7, line 6 and appendix C: the object detector.
//!
//! Each cluster is re-projected into the colour image with the corrected
//! camera pose and the intrinsics; the bounding rectangle of its visible
//! points is its sub-image `I^p_i`. SIFT features of the sub-image are
//! matched against the target's reference images with Lowe's ratio test,
//! and `s^d = matched / all features of the sub-image`. When a target class
//! is given, a [`SemanticScorer`] proposes its own boxes `I^y_j` with scores
//! `s^y_j`; they are associated to the cluster boxes by IoU (nearest, enough
//! common area) and the reported score is `(s^y + s^d) / 2`.

use kornia_imgproc::features::{
    FirstOctave, SiftConfig, SiftFeatures, SiftWorkspace, sift_detect_and_compute,
    sift_match_descriptors,
};
use nalgebra::{Isometry3, Point3, Vector3};
use world::{Intrinsics, OBox};

use crate::appearance::{ColorHistogram, ReferenceView};
use crate::image::{GrayImage, gray_crop, luma};
use crate::{PerceptionError, RgbImage};

/// A pixel rectangle `[u0, u1) x [v0, v1)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PixelRect {
    pub u0: u32,
    pub v0: u32,
    pub u1: u32,
    pub v1: u32,
}

impl PixelRect {
    /// Area in pixels (0 when empty).
    pub fn area(&self) -> u64 {
        self.u1.saturating_sub(self.u0) as u64 * self.v1.saturating_sub(self.v0) as u64
    }

    /// Intersection over union of two rectangles.
    pub fn iou(&self, o: &PixelRect) -> f32 {
        let w = self.u1.min(o.u1).saturating_sub(self.u0.max(o.u0)) as u64;
        let h = self.v1.min(o.v1).saturating_sub(self.v0.max(o.v0)) as u64;
        let i = w * h;
        let u = self.area() + o.area() - i;
        if u == 0 { 0.0 } else { i as f32 / u as f32 }
    }

    /// Centre in pixels.
    pub fn center(&self) -> (f32, f32) {
        (
            (self.u0 + self.u1) as f32 / 2.0,
            (self.v0 + self.v1) as f32 / 2.0,
        )
    }
}

/// A borrowed row-major RGB image (a frame's colour buffer).
#[derive(Clone, Copy, Debug)]
pub struct RgbView<'a> {
    pub width: u32,
    pub height: u32,
    pub pixels: &'a [[u8; 3]],
}

/// Detector parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct DetectorConfig {
    pub sift: SiftConfig,
    /// Lowe's ratio (on distances).
    pub ratio: f32,
    /// Sub-images whose smaller side is below this are upsampled 2x inside
    /// SIFT (`FirstOctave::Double`): object sub-images are small.
    pub double_below: u32,
    /// Padding around the projected rectangle (px).
    pub pad_px: u32,
    /// A cluster needs this many visible re-projected points to get a sub-image.
    pub min_visible_points: usize,
    /// Re-projected point visible when its depth is within this of the frame's depth (m).
    pub visibility_tolerance: f32,
    /// Sub-images with fewer features than this get `no_feature_score`: a
    /// ratio of a handful of features says nothing, and 0 would make the
    /// belief's logit infinitely sure that an untextured object is not the target.
    pub min_features: usize,
    pub no_feature_score: f32,
    /// Proposal-to-cluster association: least IoU.
    pub min_iou: f32,
    /// Semantic score of a cluster no proposal associates with.
    pub unmatched_semantic: f32,
    /// Calibration of the combined score `c = (s^d + s^y) / 2` (a sub-image
    /// with SIFT features) into the reported probability, clamped to
    /// `[score_min, 1 - score_min]`: the raw combination of the target is
    /// rarely above 0.5, so without it the belief's logit would count every
    /// sighting of the target as evidence against it. Fitted class-balanced
    /// on the objects_* episodes: see docs/results.md, "Scores and their
    /// calibration".
    pub calib_combined: Calibration,
    /// Calibration of `s^y` alone (a sub-image with fewer than `min_features`
    /// features): `s^y` alone lies on another scale than the combination, so
    /// one calibration for both made partial views of other objects look like
    /// the target. Class-balanced logistic fits on the objects_* episodes,
    /// checked on hidden_*: see docs/results.md, "Scores and their calibration".
    pub calib_semantic: Calibration,
    pub score_min: f32,
    /// Width of the size prior's log-ratio Gaussian ([`size_prior`]). Wide
    /// enough that a fused box a few centimetres larger than its object
    /// (points just behind a can seen from afar) does not by itself score the
    /// target low and make it an obstacle, without hurting the tour scores:
    /// see docs/results.md, "Scores and their calibration".
    pub size_sigma: f32,
}

/// A logistic calibration `sigmoid(slope (c - center))` of a raw score.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Calibration {
    pub slope: f32,
    pub center: f32,
}

impl Calibration {
    pub fn apply(&self, c: f32) -> f32 {
        1.0 / (1.0 + (-self.slope * (c - self.center)).exp())
    }
}

impl DetectorConfig {
    /// The calibrated probability of a raw score: `(s^d + s^y) / 2` when SIFT
    /// was `informative`, else `s^y` alone.
    pub fn calibrate(&self, c: f32, informative: bool) -> f32 {
        let cal = if informative {
            self.calib_combined
        } else {
            self.calib_semantic
        };
        cal.apply(c).clamp(self.score_min, 1.0 - self.score_min)
    }
}

impl Default for DetectorConfig {
    fn default() -> Self {
        Self {
            sift: SiftConfig::default(),
            ratio: 0.6,
            double_below: 64,
            pad_px: 4,
            min_visible_points: 15,
            visibility_tolerance: 0.03,
            min_features: 5,
            no_feature_score: 0.1,
            min_iou: 0.3,
            unmatched_semantic: 0.0,
            calib_combined: Calibration {
                slope: 31.0,
                center: 0.08,
            },
            calib_semantic: Calibration {
                slope: 30.0,
                center: 0.10,
            },
            score_min: 0.05,
            size_sigma: 0.4,
        }
    }
}

/// The SIFT ratio of one sub-image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DetectionScore {
    pub matched: usize,
    pub features: usize,
    /// `s^d` in [0, 1].
    pub score: f32,
}

/// SIFT feature matching against the target's reference images.
pub struct SiftMatcher {
    cfg: DetectorConfig,
    refs: Vec<SiftFeatures>,
    ws: SiftWorkspace,
    matched: Vec<bool>,
}

impl SiftMatcher {
    /// Extracts the reference images' features once.
    pub fn new<'a>(
        cfg: DetectorConfig,
        refs: impl IntoIterator<Item = &'a RgbImage>,
    ) -> Result<Self, PerceptionError> {
        let mut ws = SiftWorkspace::new();
        let mut feats = Vec::new();
        for r in refs {
            if r.pixels.len() != r.width as usize * r.height as usize {
                return Err(PerceptionError::MalformedImage("reference image".into()));
            }
            let mut g = GrayImage::default();
            gray_crop(
                &r.pixels,
                r.width as usize,
                0,
                0,
                r.width as usize,
                r.height as usize,
                &mut g,
            );
            feats.push(extract(&mut ws, &g, &cfg)?);
        }
        Ok(Self {
            cfg,
            refs: feats,
            ws,
            matched: Vec::new(),
        })
    }

    /// Total reference features (0 means every score is the prior).
    pub fn reference_features(&self) -> usize {
        self.refs.iter().map(|f| f.len()).sum()
    }

    /// `s^d` of a grayscale sub-image: the share of its features that pass
    /// the ratio test against any reference image.
    pub fn score(&mut self, sub: &GrayImage) -> Result<DetectionScore, PerceptionError> {
        let f = extract(&mut self.ws, sub, &self.cfg)?;
        let n = f.len();
        if n < self.cfg.min_features || self.refs.is_empty() {
            return Ok(DetectionScore {
                matched: 0,
                features: n,
                score: self.cfg.no_feature_score,
            });
        }
        self.matched.clear();
        self.matched.resize(n, false);
        for r in &self.refs {
            for m in sift_match_descriptors(
                &f.descriptors,
                n,
                &r.descriptors,
                r.len(),
                self.cfg.ratio,
                false,
            ) {
                if let Some(slot) = self.matched.get_mut(m[0] as usize) {
                    *slot = true;
                }
            }
        }
        let matched = self.matched.iter().filter(|&&b| b).count();
        Ok(DetectionScore {
            matched,
            features: n,
            score: matched as f32 / n as f32,
        })
    }
}

/// SIFT on a grayscale image (0..255); images too small for one octave give none.
fn extract(
    ws: &mut SiftWorkspace,
    g: &GrayImage,
    cfg: &DetectorConfig,
) -> Result<SiftFeatures, PerceptionError> {
    if g.width < 8 || g.height < 8 || g.data.len() != g.width * g.height {
        return Ok(SiftFeatures::default());
    }
    let fo = if (g.width.min(g.height) as u32) < cfg.double_below {
        FirstOctave::Double
    } else {
        FirstOctave::Native
    };
    sift_detect_and_compute(
        ws,
        &g.data,
        g.width,
        g.height,
        &cfg.sift,
        fo,
        usize::MAX,
        false,
    )
    .map_err(|e| PerceptionError::Features(format!("{e:?}")))
}

/// Appendix C: the sub-image rectangle of a cluster in this frame: its points
/// re-projected with `camera_pose` (camera -> world) and the intrinsics,
/// keeping those that land in the image in front of the camera and agree
/// with the frame's depth there (not occluded). `None` when fewer than
/// `min_visible_points` are visible.
pub fn project_cluster(
    points: &[Point3<f32>],
    camera_pose: &Isometry3<f32>,
    k: &Intrinsics,
    depth: &[f32],
    cfg: &DetectorConfig,
) -> Option<(PixelRect, usize)> {
    let inv = camera_pose.inverse();
    let (w, h) = (k.width as i64, k.height as i64);
    let (mut u0, mut v0, mut u1, mut v1) = (i64::MAX, i64::MAX, i64::MIN, i64::MIN);
    let mut n = 0;
    for p in points {
        let pc = inv * p;
        let Some(px) = k.project(&pc) else { continue };
        let (u, v) = (px.x.floor() as i64, px.y.floor() as i64);
        if u < 0 || v < 0 || u >= w || v >= h {
            continue;
        }
        let d = depth.get((v * w + u) as usize).copied().unwrap_or(0.0);
        if !(d > 0.0 && (d - pc.z).abs() <= cfg.visibility_tolerance) {
            continue;
        }
        n += 1;
        (u0, v0, u1, v1) = (u0.min(u), v0.min(v), u1.max(u), v1.max(v));
    }
    if n < cfg.min_visible_points.max(1) {
        return None;
    }
    let pad = cfg.pad_px as i64;
    let rect = PixelRect {
        u0: (u0 - pad).max(0) as u32,
        v0: (v0 - pad).max(0) as u32,
        u1: (u1 + 1 + pad).min(w) as u32,
        v1: (v1 + 1 + pad).min(h) as u32,
    };
    Some((rect, n))
}

/// The target class the task may name (appendix C's "semantic words").
#[derive(Clone, Debug, PartialEq)]
pub struct TargetClass {
    pub name: String,
    /// Nominal full size (m), any axis order: the class's, not the instance's.
    pub nominal_size: Vector3<f32>,
    /// Relative tolerance on `nominal_size`: an instance may be this much larger.
    pub tolerance: f32,
}

impl TargetClass {
    /// The largest size an instance of the class may have.
    pub fn largest_size(&self) -> Vector3<f32> {
        self.nominal_size * (1.0 + self.tolerance.max(0.0))
    }
}

/// A cluster offered to the semantic scorer: its rectangle in this frame,
/// its box, and the colours of its fused points (every frame's).
#[derive(Clone, Copy, Debug)]
pub struct Candidate<'a> {
    pub rect: PixelRect,
    pub obox: OBox,
    pub colors: &'a [[u8; 3]],
}

/// A semantic detection: a 2D box and its class score `s^y`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SemanticProposal {
    pub rect: PixelRect,
    pub score: f32,
}

/// Appendix C's semantic detector (YOLO in the paper), pluggable: it sees the
/// whole image and the cluster candidates and proposes boxes with scores,
/// which are associated to the candidates by IoU. A whole-image detector
/// ignores `candidates`; a per-candidate scorer returns one proposal per
/// candidate on its rectangle.
pub trait SemanticScorer: Send {
    fn propose(
        &mut self,
        image: RgbView<'_>,
        candidates: &[Candidate<'_>],
        target: &TargetClass,
    ) -> Vec<SemanticProposal>;
}

/// A real, simple semantic scorer: a colour prior (the [`ColorHistogram`]
/// similarity of the cluster's point colours, or of its sub-image when it
/// has none, with the target pixels of the reference views) gated by a size
/// prior: `s^y = colour * size`.
///
/// The size prior only penalises extents larger than the class's nominal
/// size (sorted, log-ratio Gaussian with `size_sigma`): a book cannot be a
/// cup, but a cup seen behind a book is a sliver of itself, so a smaller box
/// says nothing. A product, not a mean: an object must look like the target
/// and fit it (a mean scored the right colour at the wrong size 0.5).
pub struct SizeColorScorer {
    pub size_sigma: f32,
    ref_hist: Option<ColorHistogram>,
    palette: crate::appearance::Palette,
}

impl SizeColorScorer {
    /// `refs` may be empty: then only the size prior counts.
    pub fn new(refs: &[ReferenceView], size_sigma: f32) -> Self {
        Self {
            size_sigma,
            ref_hist: ColorHistogram::of_target(refs),
            palette: crate::appearance::Palette::of_target(refs),
        }
    }

    /// The size prior of a box for a class ([`size_prior`]).
    pub fn size_score(&self, b: &OBox, nominal: &Vector3<f32>) -> f32 {
        size_prior(b, nominal, self.size_sigma)
    }

    /// Colour similarity of a candidate with the references (`None` without references).
    pub fn color_score(&self, img: RgbView<'_>, c: &Candidate<'_>) -> Option<f32> {
        let rh = self.ref_hist.as_ref()?;
        let h =
            if c.colors.is_empty() {
                let r = &c.rect;
                let (u1, v1) = (r.u1.min(img.width), r.v1.min(img.height));
                ColorHistogram::from_colors((r.v0..v1).flat_map(|v| {
                    (r.u0..u1).map(move |u| &img.pixels[(v * img.width + u) as usize])
                }))
            } else {
                ColorHistogram::from_colors(c.colors)
            };
        // The palette needs the fused points: a sub-image is half background.
        let contained = if c.colors.is_empty() {
            None
        } else {
            self.palette.containment(c.colors)
        };
        (h.count > 0).then(|| h.similarity(rh) * contained.unwrap_or(0.5))
    }
}

impl SemanticScorer for SizeColorScorer {
    fn propose(
        &mut self,
        image: RgbView<'_>,
        candidates: &[Candidate<'_>],
        target: &TargetClass,
    ) -> Vec<SemanticProposal> {
        candidates
            .iter()
            .map(|c| {
                let s = self.size_score(&c.obox, &target.largest_size());
                let score = s * self.color_score(image, c).unwrap_or(1.0);
                SemanticProposal {
                    rect: c.rect,
                    score,
                }
            })
            .collect()
    }
}

/// The size prior of a box for a class of nominal full size `nominal`: 1 up
/// to the nominal size, then a log-ratio Gaussian of width `sigma` on each
/// sorted extent that exceeds it.
pub fn size_prior(b: &OBox, nominal: &Vector3<f32>, sigma: f32) -> f32 {
    let mut a = [b.half.x * 2.0, b.half.y * 2.0, b.half.z * 2.0];
    let mut n = [nominal.x, nominal.y, nominal.z];
    a.sort_by(f32::total_cmp);
    n.sort_by(f32::total_cmp);
    let e: f32 = a
        .iter()
        .zip(&n)
        .map(|(x, y)| (x.max(1e-3) / y.max(1e-3)).ln().max(0.0).powi(2))
        .sum();
    (-e / (2.0 * sigma * sigma)).exp()
}

/// Appendix C's association of the semantic boxes `I^y` to the cluster
/// boxes `I^p`: greedily, highest IoU first (ties: nearest centres), each
/// used once, at least `min_iou`. Returns the proposal index per candidate.
pub fn associate_proposals(
    cands: &[PixelRect],
    props: &[SemanticProposal],
    min_iou: f32,
) -> Vec<Option<usize>> {
    let mut pairs: Vec<(f32, f32, usize, usize)> = Vec::new();
    for (i, c) in cands.iter().enumerate() {
        for (j, p) in props.iter().enumerate() {
            let iou = c.iou(&p.rect);
            if iou >= min_iou && iou > 0.0 {
                let ((a, b), (x, y)) = (c.center(), p.rect.center());
                pairs.push((iou, (a - x).hypot(b - y), i, j));
            }
        }
    }
    pairs.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.total_cmp(&b.1)));
    let mut out = vec![None; cands.len()];
    let mut used = vec![false; props.len()];
    for (_, _, i, j) in pairs {
        if out[i].is_none() && !used[j] {
            out[i] = Some(j);
            used[j] = true;
        }
    }
    out
}

/// Grayscale of a view's rectangle (for [`SiftMatcher::score`]).
pub fn crop_gray(img: RgbView<'_>, r: &PixelRect, out: &mut GrayImage) {
    let (u1, v1) = (r.u1.min(img.width) as usize, r.v1.min(img.height) as usize);
    gray_crop(
        img.pixels,
        img.width as usize,
        r.u0 as usize,
        r.v0 as usize,
        u1,
        v1,
        out,
    );
}

/// Mean luma of an image (a cheap check that a crop is not blank).
pub fn mean_luma(img: &RgbImage) -> f32 {
    if img.pixels.is_empty() {
        return 0.0;
    }
    img.pixels.iter().map(|&p| luma(p)).sum::<f32>() / img.pixels.len() as f32
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::texture_image;

    fn gray(img: &RgbImage) -> GrayImage {
        let mut g = GrayImage::default();
        gray_crop(
            &img.pixels,
            img.width as usize,
            0,
            0,
            img.width as usize,
            img.height as usize,
            &mut g,
        );
        g
    }

    #[test]
    fn the_target_texture_outranks_distractors() {
        // reference: texture 1 rotated 25 deg at 0.12 cells/px; views: 0.2 cells/px (smaller), unrotated
        let refs = vec![texture_image(1, 160, 160, 0.12, 0.45)];
        let mut m = SiftMatcher::new(DetectorConfig::default(), &refs).unwrap();
        assert!(m.reference_features() > 50, "{}", m.reference_features());
        let target = m.score(&gray(&texture_image(1, 96, 96, 0.2, 0.0))).unwrap();
        let mut others = Vec::new();
        for seed in [2, 3, 4, 5] {
            others.push(
                m.score(&gray(&texture_image(seed, 96, 96, 0.2, 0.0)))
                    .unwrap(),
            );
        }
        println!("target {target:?}, others {others:?}");
        assert!(target.features >= 5);
        for o in &others {
            assert!(target.score > o.score + 0.15, "{target:?} vs {o:?}");
        }
        // a flat image has no features: the prior
        let flat = RgbImage {
            width: 64,
            height: 64,
            pixels: vec![[128; 3]; 64 * 64],
        };
        let f = m.score(&gray(&flat)).unwrap();
        assert_eq!(
            (f.features, f.score),
            (0, DetectorConfig::default().no_feature_score)
        );
    }

    #[test]
    fn proposals_associate_by_iou() {
        let r = |u0, v0, u1, v1| PixelRect { u0, v0, u1, v1 };
        let cands = [r(0, 0, 10, 10), r(20, 20, 40, 40), r(100, 100, 110, 110)];
        let props = [
            SemanticProposal {
                rect: r(22, 22, 40, 42),
                score: 0.9,
            },
            SemanticProposal {
                rect: r(1, 0, 10, 11),
                score: 0.2,
            },
            SemanticProposal {
                rect: r(60, 60, 70, 70),
                score: 0.7,
            },
        ];
        assert_eq!(
            associate_proposals(&cands, &props, 0.3),
            vec![Some(1), Some(0), None]
        );
    }

    #[test]
    fn size_prior_prefers_the_nominal_size() {
        let s = SizeColorScorer::new(&[], 0.25);
        let nominal = Vector3::new(0.08, 0.08, 0.12);
        let good = OBox::new(Point3::origin(), 0.0, Vector3::new(0.12, 0.08, 0.085));
        let bad = OBox::new(Point3::origin(), 0.0, Vector3::new(0.3, 0.3, 0.3));
        // a sliver of the target (seen past an obstacle) is not penalised
        let sliver = OBox::new(Point3::origin(), 0.0, Vector3::new(0.012, 0.03, 0.1));
        assert!(s.size_score(&good, &nominal) > 0.9);
        assert!(s.size_score(&bad, &nominal) < 0.01);
        assert_eq!(s.size_score(&sliver, &nominal), 1.0);
    }

    #[test]
    fn projection_finds_the_rectangle_and_respects_occlusion() {
        let k = Intrinsics::from_hfov(100, 100, 1.0, 0.1, 10.0);
        let pose = Isometry3::identity(); // camera at origin looking along +z (world = optical here)
        let pts: Vec<Point3<f32>> = (0..100)
            .map(|i| {
                Point3::new(
                    -0.1 + (i % 10) as f32 * 0.02,
                    -0.1 + (i / 10) as f32 * 0.02,
                    2.0,
                )
            })
            .collect();
        let mut depth = vec![2.0f32; 100 * 100];
        let cfg = DetectorConfig {
            pad_px: 0,
            ..Default::default()
        };
        let (r, n) = project_cluster(&pts, &pose, &k, &depth, &cfg).unwrap();
        assert_eq!(n, 100);
        let f = k.fx;
        assert!((r.u0 as f32 - (50.0 - 0.1 * f / 2.0)).abs() <= 1.5, "{r:?}");
        depth.iter_mut().for_each(|d| *d = 1.0); // something nearer hides it
        assert!(project_cluster(&pts, &pose, &k, &depth, &cfg).is_none());
    }
}
