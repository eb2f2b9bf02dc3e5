//! Algorithm 7, line 4, refined: a cluster that merged the target with its
//! neighbours is split along the target's colours (Swain and Ballard's
//! histogram backprojection).
//!
//! Euclidean clustering of a fused cloud joins objects that stand closer
//! than its radius once depth noise bridges the gap (a cup 2 cm behind two
//! bottles, hidden_4). Each point of such a cluster gets the ratio
//! `min(M_b / I_b, 1)` of its colour bin `b` (M: the target's histogram, I:
//! the cluster's): near 1 for colours the target has more of than the
//! cluster, low for the neighbours' colours. The points above
//! `ratio_min` that form the largest spatial component are the target
//! candidate. The split is taken only when it explains the cluster better:
//! the cluster is too large for the target, the candidate is not, and the
//! candidate looks like the target. A cluster that is the target alone has
//! `I ~ M`, is not oversize, and is left whole.

use nalgebra::{Point3, Vector3};

use crate::appearance::ColorHistogram;
use crate::detector::size_prior;
use crate::obb::{ObbConfig, fit_obox, inside_share};
use crate::segment::{ClusterConfig, euclidean_clusters};
use crate::{PerceptionError, PointIndex, Workspace};

/// When and how a cluster is split.
#[derive(Clone, Debug, PartialEq)]
pub struct BackprojectionConfig {
    pub enabled: bool,
    /// A point belongs to the target candidate at this ratio or above.
    pub ratio_min: f32,
    /// The cluster's size prior must be below this (it is too large for the target) ...
    pub oversize_below: f32,
    /// ... the candidate's at least this ...
    pub candidate_size_min: f32,
    /// ... and the candidate's colour similarity with the target at least this,
    pub min_similarity: f32,
    /// ... this much above the rest's (where the rest is a cluster) ...
    pub min_contrast: f32,
    /// ... and at most this share of the candidate's box inside the rest's:
    /// two objects side by side do not interpenetrate, while a target-coloured
    /// patch of one object's texture lies inside that object's box.
    pub max_overlap: f32,
    /// Points of the rest within this of the candidate's box join the candidate (m).
    pub absorb_margin: f32,
}

impl Default for BackprojectionConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            ratio_min: 0.5,
            oversize_below: 0.5,
            candidate_size_min: 0.6,
            min_similarity: 0.6,
            min_contrast: 0.3,
            max_overlap: 0.25,
            absorb_margin: 0.01,
        }
    }
}

/// What the target looks like, for [`split_target`].
#[derive(Clone, Copy, Debug)]
pub struct TargetModel<'a> {
    pub colors: &'a ColorHistogram,
    /// The largest size the target class allows ([`crate::TargetClass::largest_size`]).
    pub nominal_size: Vector3<f32>,
    pub size_sigma: f32,
}

/// The split of one cluster: the target candidate and the rest (either may
/// hold fewer points than a cluster needs; the caller decides).
#[derive(Clone, Debug, PartialEq)]
pub struct Split {
    pub candidate: Vec<usize>,
    pub rest: Vec<usize>,
}

/// Splits `members` (indices into `points`/`colors`) when it merged the
/// target with other objects (see the module doc); `None` leaves it whole.
#[allow(clippy::too_many_arguments)]
pub fn split_target(
    points: &[Point3<f32>],
    colors: &[[u8; 3]],
    members: &[usize],
    target: &TargetModel<'_>,
    cfg: &BackprojectionConfig,
    cluster: &ClusterConfig,
    ws: Option<&Workspace>,
    obb: &ObbConfig,
) -> Result<Option<Split>, PerceptionError> {
    if !cfg.enabled || members.len() < 2 * cluster.min_size || colors.len() != points.len() {
        return Ok(None);
    }
    let whole = fit_obox(points, members, ws, obb)?;
    if size_prior(&whole, &target.nominal_size, target.size_sigma) >= cfg.oversize_below {
        return Ok(None);
    }
    let high = target_coloured(colors, members, target.colors, cfg.ratio_min);
    if high.len() < cluster.min_size {
        return Ok(None);
    }
    let Some(mut candidate) = largest_component(points, &high, cluster)? else {
        return Ok(None);
    };
    let cand_box = fit_obox(points, &candidate, ws, obb)?;
    let cand_sim = similarity(colors, &candidate, target.colors);
    if size_prior(&cand_box, &target.nominal_size, target.size_sigma) < cfg.candidate_size_min
        || cand_sim < cfg.min_similarity
    {
        return Ok(None);
    }
    let rest = absorb_inside(
        points,
        members,
        &mut candidate,
        &cand_box,
        cfg.absorb_margin,
    );
    if rest.len() >= cluster.min_size {
        let rest_box = fit_obox(points, &rest, ws, obb)?;
        let rest_sim = similarity(colors, &rest, target.colors);
        if cand_sim - rest_sim < cfg.min_contrast
            || inside_share(&cand_box, &rest_box) > cfg.max_overlap
        {
            return Ok(None);
        }
    }
    Ok(Some(Split { candidate, rest }))
}

/// The members whose colour's backprojection ratio `min(M_b / I_b, 1)`
/// (M: `target`'s histogram, I: the members') is at least `ratio_min`.
fn target_coloured(
    colors: &[[u8; 3]],
    members: &[usize],
    target: &ColorHistogram,
    ratio_min: f32,
) -> Vec<usize> {
    let hist = ColorHistogram::from_colors(members.iter().map(|&i| &colors[i]));
    let ratio = |c: [u8; 3]| -> f32 {
        ColorHistogram::soft_bins(c)
            .iter()
            .map(|&(b, w)| {
                let i = hist.bins[b];
                if i <= 0.0 {
                    0.0
                } else {
                    w * (target.bins[b] / i).min(1.0)
                }
            })
            .sum()
    };
    members
        .iter()
        .copied()
        .filter(|&i| ratio(colors[i]) >= ratio_min)
        .collect()
}

/// The largest spatial component of the points `high` (indices into
/// `points`) as sorted indices, `None` when it has fewer than a cluster's
/// `min_size`.
fn largest_component(
    points: &[Point3<f32>],
    high: &[usize],
    cluster: &ClusterConfig,
) -> Result<Option<Vec<usize>>, PerceptionError> {
    let sub: Vec<Point3<f32>> = high.iter().map(|&i| points[i]).collect();
    let sub_index = PointIndex::new(&sub)?;
    let sub_cfg = ClusterConfig {
        min_size: 1,
        attach_radius: 0.0,
        ..cluster.clone()
    };
    let Some(best) = euclidean_clusters(&sub, &sub_index, &sub_cfg)?
        .into_iter()
        .max_by_key(|c| c.len())
    else {
        return Ok(None);
    };
    if best.len() < cluster.min_size {
        return Ok(None);
    }
    let mut candidate: Vec<usize> = best.iter().map(|&k| high[k]).collect();
    candidate.sort_unstable();
    Ok(Some(candidate))
}

/// Colour similarity of the points `idx` with the target's histogram.
pub(crate) fn similarity(colors: &[[u8; 3]], idx: &[usize], target: &ColorHistogram) -> f32 {
    ColorHistogram::from_colors(idx.iter().map(|&i| &colors[i])).similarity(target)
}

/// The members within `margin` of the candidate's box join the (sorted)
/// candidate; returns the rest. Why: the candidate's other colours (a cup's
/// less target-like patches and shading) lie inside its box: objects do not
/// interpenetrate, so they are the candidate's, and left in the rest they
/// would stretch the rest's box over the candidate, and the split's overlap
/// guard would refuse it (hidden_4's cup behind the bottles).
fn absorb_inside(
    points: &[Point3<f32>],
    members: &[usize],
    candidate: &mut Vec<usize>,
    cand_box: &world::OBox,
    margin: f32,
) -> Vec<usize> {
    let grown = cand_box.half + Vector3::repeat(margin);
    let (inside, rest): (Vec<usize>, Vec<usize>) = members
        .iter()
        .copied()
        .filter(|i| candidate.binary_search(i).is_err())
        .partition(|&i| {
            let l = cand_box.to_local(&points[i]);
            l.x.abs() <= grown.x && l.y.abs() <= grown.y && l.z.abs() <= grown.z
        });
    candidate.extend(inside);
    candidate.sort_unstable();
    rest
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A box surface sampled at 5 mm, coloured by `color(point)`.
    fn box_cloud(
        c: Point3<f32>,
        size: [f32; 3],
        color: impl Fn(&Point3<f32>) -> [u8; 3],
        pts: &mut Vec<Point3<f32>>,
        cols: &mut Vec<[u8; 3]>,
    ) {
        let s = 0.005;
        let n = size.map(|x| (x / s).round() as i32);
        for i in 0..=n[0] {
            for j in 0..=n[1] {
                for k in 0..=n[2] {
                    let on = i == 0 || j == 0 || k == 0 || i == n[0] || j == n[1] || k == n[2];
                    if on {
                        let p = Point3::new(
                            c.x - size[0] / 2.0 + i as f32 * s,
                            c.y - size[1] / 2.0 + j as f32 * s,
                            c.z - size[2] / 2.0 + k as f32 * s,
                        );
                        cols.push(color(&p));
                        pts.push(p);
                    }
                }
            }
        }
    }

    fn target_colors(p: &Point3<f32>) -> [u8; 3] {
        if (p.z * 100.0) as i32 % 3 == 0 {
            [40, 40, 200]
        } else {
            [60, 170, 160]
        }
    }

    fn setup(touching: bool) -> (Vec<Point3<f32>>, Vec<[u8; 3]>, usize) {
        let (mut pts, mut cols) = (Vec::new(), Vec::new());
        box_cloud(
            Point3::new(0.0, 0.0, 0.05),
            [0.08, 0.08, 0.1],
            target_colors,
            &mut pts,
            &mut cols,
        );
        let n_target = pts.len();
        if touching {
            // a bottle 1 cm away: one cluster at a 1.8 cm radius
            box_cloud(
                Point3::new(0.0, -0.085, 0.11),
                [0.07, 0.07, 0.22],
                |_| [220, 120, 30],
                &mut pts,
                &mut cols,
            );
        }
        (pts, cols, n_target)
    }

    fn run(pts: &[Point3<f32>], cols: &[[u8; 3]], model: &ColorHistogram) -> Option<Split> {
        let members: Vec<usize> = (0..pts.len()).collect();
        let target = TargetModel {
            colors: model,
            nominal_size: Vector3::new(0.08, 0.08, 0.1),
            size_sigma: 0.5,
        };
        split_target(
            pts,
            cols,
            &members,
            &target,
            &BackprojectionConfig::default(),
            &ClusterConfig::default(),
            None,
            &ObbConfig::default(),
        )
        .unwrap()
    }

    #[test]
    fn a_merged_target_is_split_off_and_a_lone_one_is_left_whole() {
        let (pts, cols, n_target) = setup(true);
        let (tp, tc, _) = setup(false);
        let model = ColorHistogram::from_colors(&tc);
        let s = run(&pts, &cols, &model).expect("split");
        let right = s.candidate.iter().filter(|&&i| i < n_target).count();
        assert!(
            right as f32 >= 0.95 * s.candidate.len() as f32,
            "{right} of {}",
            s.candidate.len()
        );
        assert!(s.candidate.len() as f32 >= 0.9 * n_target as f32);
        assert_eq!(s.candidate.len() + s.rest.len(), pts.len());
        assert!(run(&tp, &tc, &model).is_none());
    }

    /// A target with a band of the bottle's colour (shading, a label): the
    /// band's points fall below the ratio, but they lie inside the
    /// candidate's box and go with it, so the rest's box does not reach over
    /// the target and the split holds.
    #[test]
    fn the_targets_off_colour_points_go_with_it() {
        let (mut pts, mut cols) = (Vec::new(), Vec::new());
        let band = |p: &Point3<f32>| (0.03..0.04).contains(&p.z);
        box_cloud(
            Point3::new(0.0, 0.0, 0.05),
            [0.08, 0.08, 0.1],
            |p| {
                if band(p) {
                    [220, 120, 30]
                } else {
                    target_colors(p)
                }
            },
            &mut pts,
            &mut cols,
        );
        let n_target = pts.len();
        let n_band = pts.iter().filter(|p| band(p)).count();
        box_cloud(
            Point3::new(0.0, -0.085, 0.11),
            [0.07, 0.07, 0.22],
            |_| [220, 120, 30],
            &mut pts,
            &mut cols,
        );
        let (_, tc, _) = setup(false);
        let model = ColorHistogram::from_colors(&tc);
        let s = run(&pts, &cols, &model).expect("split");
        let band_in = s
            .candidate
            .iter()
            .filter(|&&i| i < n_target && band(&pts[i]))
            .count();
        assert!(
            band_in as f32 >= 0.8 * n_band as f32,
            "{band_in} of {n_band} band points"
        );
        assert!(s.candidate.len() as f32 >= 0.9 * n_target as f32);
        let wrong = s.candidate.iter().filter(|&&i| i >= n_target).count();
        assert!(
            wrong as f32 <= 0.1 * s.candidate.len() as f32,
            "{wrong} bottle points"
        );
    }

    #[test]
    fn a_target_coloured_patch_of_another_object_is_not_split_off() {
        // a bottle whose middle band has the target's colours
        let (mut pts, mut cols) = (Vec::new(), Vec::new());
        box_cloud(
            Point3::new(0.0, 0.0, 0.11),
            [0.07, 0.07, 0.22],
            |p| {
                if (0.08..0.16).contains(&p.z) {
                    target_colors(p)
                } else {
                    [220, 120, 30]
                }
            },
            &mut pts,
            &mut cols,
        );
        let (_, tc, _) = setup(false);
        let model = ColorHistogram::from_colors(&tc);
        assert!(run(&pts, &cols, &model).is_none());
    }

    #[test]
    fn a_large_object_of_the_targets_colours_is_not_split() {
        // a box 3x the target, in the target's colours: oversize, but the
        // candidate is the whole box, still oversize
        let (mut pts, mut cols) = (Vec::new(), Vec::new());
        box_cloud(
            Point3::new(0.0, 0.0, 0.1),
            [0.25, 0.2, 0.2],
            target_colors,
            &mut pts,
            &mut cols,
        );
        let model = ColorHistogram::from_colors(&cols);
        assert!(run(&pts, &cols, &model).is_none());
    }
}
