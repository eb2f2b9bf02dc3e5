//! Algorithm 7, line 4: Euclidean clustering of the filtered, fused cloud
//! with the k-d tree (region growing over neighbours within `radius`).

use nalgebra::{Point3, Vector2};

use crate::{PerceptionError, PointIndex};

/// Clustering parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct ClusterConfig {
    /// Neighbour radius (m); about 2 voxel sizes. 1.8 cm on rendered frames:
    /// 2.5 cm merged a cup standing 2 cm behind two bottles into them (hidden_4).
    pub radius: f32,
    /// Clusters with fewer points are noise and dropped ...
    pub min_size: usize,
    /// ... unless they hold at least this many and look like the target
    /// ([`euclidean_clusters_and_peeks`]'s second list; the pipeline keeps
    /// those whose colours match the target's): a target peeking out past
    /// the object in front of it shows a sliver of 15-25 fused points from
    /// the views that see it at all. `min_size` or more: off.
    pub peek_min_size: usize,
    /// Clusters with more points are not objects (unmapped structure) and dropped.
    pub max_size: usize,
    /// A cluster below `min_size` with a point within this of a cluster of at
    /// least `min_size` joins it (0: off). Lets `radius` be tight enough to
    /// keep objects 2 cm apart separate while the small pieces a tight radius
    /// cuts off an object (a face seen at a grazing angle) stay with it.
    pub attach_radius: f32,
}

impl Default for ClusterConfig {
    fn default() -> Self {
        Self {
            radius: 0.018,
            min_size: 30,
            peek_min_size: 15,
            max_size: 60_000,
            attach_radius: 0.022,
        }
    }
}

/// Point index lists, one per cluster (or peek).
pub type IndexLists = Vec<Vec<usize>>;

/// Algorithm 7, line 4: index lists of the clusters of `points`, in order of
/// their lowest point index (deterministic). `index` must index `points`.
pub fn euclidean_clusters(
    points: &[Point3<f32>],
    index: &PointIndex,
    cfg: &ClusterConfig,
) -> Result<IndexLists, PerceptionError> {
    let off = ClusterConfig {
        peek_min_size: cfg.min_size,
        ..cfg.clone()
    };
    Ok(euclidean_clusters_and_peeks(points, index, &off)?.0)
}

/// [`euclidean_clusters`], and beside them the components too small for a
/// cluster that hold at least `peek_min_size` points and joined none
/// (candidates for a target seen in part), in the same order.
pub fn euclidean_clusters_and_peeks(
    points: &[Point3<f32>],
    index: &PointIndex,
    cfg: &ClusterConfig,
) -> Result<(IndexLists, IndexLists), PerceptionError> {
    if index.len() != points.len() {
        return Err(PerceptionError::InvalidConfig(
            "index does not match the cloud".into(),
        ));
    }
    if cfg.radius <= 0.0 || cfg.min_size > cfg.max_size {
        return Err(PerceptionError::InvalidConfig(format!(
            "clustering: {cfg:?}"
        )));
    }
    let mut label = vec![usize::MAX; points.len()];
    let mut comps: Vec<Vec<usize>> = Vec::new();
    let mut queue: Vec<usize> = Vec::with_capacity(1024);
    for seed in 0..points.len() {
        if label[seed] != usize::MAX {
            continue;
        }
        let id = comps.len();
        label[seed] = id;
        queue.clear();
        queue.push(seed);
        let mut head = 0;
        while head < queue.len() {
            let p = points[queue[head]];
            head += 1;
            index.for_each_within(&p, cfg.radius, |j, _| {
                if label[j] == usize::MAX {
                    label[j] = id;
                    queue.push(j);
                }
            });
        }
        comps.push(queue.clone());
    }
    if cfg.attach_radius > 0.0 {
        // small components join the big one nearest to any of their points
        let big: Vec<bool> = comps.iter().map(|c| c.len() >= cfg.min_size).collect();
        let mut target: Vec<Option<usize>> = vec![None; comps.len()];
        for (ci, c) in comps.iter().enumerate() {
            if big[ci] {
                continue;
            }
            let mut best: Option<(f32, usize)> = None;
            for &i in c {
                index.for_each_within(&points[i], cfg.attach_radius, |j, d2| {
                    let l = label[j];
                    if big[l] && best.is_none_or(|(b, _)| d2 < b) {
                        best = Some((d2, l));
                    }
                });
            }
            target[ci] = best.map(|(_, l)| l);
        }
        for ci in 0..comps.len() {
            if let Some(t) = target[ci] {
                let moved = std::mem::take(&mut comps[ci]);
                comps[t].extend(moved);
            }
        }
    }
    let (mut clusters, mut peeks) = (Vec::new(), Vec::new());
    for mut c in comps {
        let n = c.len();
        let list = if n >= cfg.min_size.max(1) && n <= cfg.max_size {
            &mut clusters
        } else if n >= cfg.peek_min_size.max(1) && n < cfg.min_size {
            &mut peeks
        } else {
            continue;
        };
        c.sort_unstable();
        list.push(c);
    }
    clusters.sort_by_key(|c: &Vec<usize>| c[0]);
    peeks.sort_by_key(|c: &Vec<usize>| c[0]);
    Ok((clusters, peeks))
}

/// Splitting clusters where their top steps: two objects standing closer
/// than the clustering radius fuse into one cluster, and a box over both is
/// wider than the gripper opens, so neither is ever put away (two_deep's jar
/// and flour bag, 1.5 cm apart). Where the two differ in height, the
/// cluster's top, binned along its long horizontal axis, is two flat runs
/// joined by a step. The constants were set before any run, from the
/// fusion voxel (1 cm: bins of one voxel, a step of four, runs of four) and
/// not changed after (docs/results.md, "Point cloud against the oracle").
#[derive(Clone, Debug, PartialEq)]
pub struct StepSplitConfig {
    /// Least height difference between the two runs' tops (m; 0: off;
    /// `gpomcp eval ... --top-step`).
    pub min_step: f32,
    /// Each run's tops may stray from their median by this share of the step
    /// on average (its mean absolute deviation), so a sloping or ragged top
    /// is not taken for two objects: a straight slope split anywhere strays
    /// by at least a quarter of the step between the two medians.
    pub max_spread: f32,
    /// Least length of each run along the axis (m).
    pub min_width: f32,
    /// Bin width along the axis (m), about the fusion voxel.
    pub bin: f32,
}

/// Most bins a profile may have (2.56 m at 1 cm).
const MAX_BINS: usize = 256;

impl Default for StepSplitConfig {
    fn default() -> Self {
        Self {
            min_step: 0.04,
            max_spread: 0.2,
            min_width: 0.04,
            bin: 0.01,
        }
    }
}

/// Algorithm 7, line 4, refined: the two parts of cluster `members` on
/// either side of a step in its top ([`StepSplitConfig`]), each with at
/// least `min_points`; `None` when its top is one flat run. `axis` is the
/// cluster's long horizontal axis (unit). Of the cuts whose runs pass, the
/// one whose runs stray least, measured in steps, wins.
pub fn split_at_top_step(
    points: &[Point3<f32>],
    members: &[usize],
    axis: Vector2<f32>,
    min_points: usize,
    cfg: &StepSplitConfig,
) -> Option<(Vec<usize>, Vec<usize>)> {
    if cfg.min_step <= 0.0 || cfg.bin <= 0.0 || members.len() < 2 * min_points.max(1) {
        return None;
    }
    let along = |i: usize| points[i].x * axis.x + points[i].y * axis.y;
    let (lo, hi) = members
        .iter()
        .map(|&i| along(i))
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), a| {
            (lo.min(a), hi.max(a))
        });
    let n = ((hi - lo) / cfg.bin).floor() as usize + 1;
    let min_bins = (cfg.min_width / cfg.bin).round().max(1.0) as usize;
    // wider than MAX_BINS bins: structure the map left behind, not an object
    if n < 2 * min_bins || n > MAX_BINS {
        return None;
    }
    let bin_of = |i: usize| (((along(i) - lo) / cfg.bin) as usize).min(n - 1);
    let mut top = vec![f32::NEG_INFINITY; n];
    for &i in members {
        let b = bin_of(i);
        top[b] = top[b].max(points[i].z);
    }
    // bins with no point (gaps in the profile) take no part in the fit
    let tops: Vec<(usize, f32)> = top
        .iter()
        .enumerate()
        .filter(|(_, t)| t.is_finite())
        .map(|(k, &t)| (k, t))
        .collect();
    let mut best: Option<(f32, usize)> = None; // (cost, first bin of the right run)
    for s in 1..tops.len() {
        let (l, r) = tops.split_at(s);
        if l[s - 1].0 + 1 < min_bins || n - r[0].0 < min_bins {
            continue;
        }
        let (ml, dl) = median_and_deviation(l);
        let (mr, dr) = median_and_deviation(r);
        let step = (ml - mr).abs();
        if step < cfg.min_step || dl > cfg.max_spread * step || dr > cfg.max_spread * step {
            continue;
        }
        let cost = (dl * l.len() as f32 + dr * r.len() as f32) / step;
        if best.is_none_or(|(c, ..)| cost < c) {
            best = Some((cost, r[0].0));
        }
    }
    let (_, cut) = best?;
    let (left, right): (Vec<usize>, Vec<usize>) = members.iter().partition(|&&i| bin_of(i) < cut);
    (left.len() >= min_points && right.len() >= min_points).then_some((left, right))
}

/// The median of the tops in `run` and their mean absolute deviation from it.
fn median_and_deviation(run: &[(usize, f32)]) -> (f32, f32) {
    let mut t: Vec<f32> = run.iter().map(|&(_, z)| z).collect();
    t.sort_by(f32::total_cmp);
    let m = t[t.len() / 2];
    let d = t.iter().map(|z| (z - m).abs()).sum::<f32>() / t.len() as f32;
    (m, d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::sample_box_surface;
    use nalgebra::Vector3;
    use world::OBox;

    #[test]
    fn three_separated_boxes_give_three_clusters_of_the_right_size() {
        let boxes = [
            OBox::new(Point3::new(0.0, 0.0, 0.1), 0.0, Vector3::new(0.1, 0.1, 0.2)),
            OBox::new(
                Point3::new(0.3, 0.0, 0.05),
                0.5,
                Vector3::new(0.2, 0.1, 0.1),
            ),
            OBox::new(
                Point3::new(0.0, 0.4, 0.05),
                0.0,
                Vector3::new(0.05, 0.05, 0.1),
            ),
        ];
        let mut pts = Vec::new();
        let mut sizes = Vec::new();
        for b in &boxes {
            let s = sample_box_surface(b, 0.01);
            sizes.push(s.len());
            pts.extend(s);
        }
        pts.push(Point3::new(1.0, 1.0, 1.0)); // an isolated speck: noise
        let idx = PointIndex::new(&pts).unwrap();
        let cl = euclidean_clusters(
            &pts,
            &idx,
            &ClusterConfig {
                radius: 0.02,
                min_size: 10,
                peek_min_size: 10,
                max_size: 100_000,
                attach_radius: 0.0,
            },
        )
        .unwrap();
        assert_eq!(cl.len(), 3);
        let got: Vec<usize> = cl.iter().map(|c| c.len()).collect();
        assert_eq!(got, sizes);
    }

    #[test]
    fn components_between_the_peek_floor_and_the_cluster_floor_are_peeks() {
        // a 40-point row, a 20-point row and a 5-point row, far apart
        let row =
            |x0: f32, n: usize| (0..n).map(move |i| Point3::new(x0 + 0.01 * i as f32, 0.0, 0.0));
        let pts: Vec<Point3<f32>> = row(0.0, 40)
            .chain(row(2.0, 20))
            .chain(row(4.0, 5))
            .collect();
        let idx = PointIndex::new(&pts).unwrap();
        let cfg = ClusterConfig {
            radius: 0.015,
            min_size: 30,
            peek_min_size: 15,
            max_size: 1000,
            attach_radius: 0.0,
        };
        let (cl, peeks) = euclidean_clusters_and_peeks(&pts, &idx, &cfg).unwrap();
        assert_eq!(cl.iter().map(Vec::len).collect::<Vec<_>>(), [40]);
        assert_eq!(peeks, [(40..60).collect::<Vec<usize>>()]);
        assert_eq!(euclidean_clusters(&pts, &idx, &cfg).unwrap(), cl);
        let off = ClusterConfig {
            peek_min_size: 30,
            ..cfg
        };
        assert!(
            euclidean_clusters_and_peeks(&pts, &idx, &off)
                .unwrap()
                .1
                .is_empty()
        );
    }

    #[test]
    fn max_size_drops_big_structure() {
        let b = OBox::new(Point3::new(0.0, 0.0, 0.0), 0.0, Vector3::new(1.0, 1.0, 0.1));
        let pts = sample_box_surface(&b, 0.01);
        let idx = PointIndex::new(&pts).unwrap();
        let cl = euclidean_clusters(
            &pts,
            &idx,
            &ClusterConfig {
                radius: 0.02,
                min_size: 10,
                peek_min_size: 10,
                max_size: 1000,
                attach_radius: 0.0,
            },
        )
        .unwrap();
        assert!(cl.is_empty());
        assert!(
            euclidean_clusters(
                &[],
                &PointIndex::new(&[]).unwrap(),
                &ClusterConfig::default()
            )
            .unwrap()
            .is_empty()
        );
    }

    /// Surface samples of boxes standing on z = 0 (no bottom faces: the
    /// camera never sees them), with each box's index per point.
    fn standing(boxes: &[OBox]) -> (Vec<Point3<f32>>, Vec<usize>) {
        let (mut pts, mut owner) = (Vec::new(), Vec::new());
        for (k, b) in boxes.iter().enumerate() {
            for p in sample_box_surface(b, 0.01) {
                if p.z > 0.005 {
                    pts.push(p);
                    owner.push(k);
                }
            }
        }
        (pts, owner)
    }

    #[test]
    fn a_cluster_of_two_objects_of_different_heights_splits_at_the_step() {
        // two_deep's jar and flour bag: 9 and 18 cm wide, 18 and 28 cm high, 1.5 cm apart
        let jar = OBox::new(
            Point3::new(0.045, 0.0, 0.09),
            0.0,
            Vector3::new(0.09, 0.09, 0.18),
        );
        let bag = OBox::new(
            Point3::new(0.195, 0.0, 0.14),
            0.0,
            Vector3::new(0.18, 0.12, 0.28),
        );
        let (pts, owner) = standing(&[jar, bag]);
        let all: Vec<usize> = (0..pts.len()).collect();
        let cfg = StepSplitConfig::default();
        let (l, r) = split_at_top_step(&pts, &all, Vector2::x(), 30, &cfg).expect("a split");
        assert!(l.iter().all(|&i| owner[i] == 0), "left part: the jar only");
        assert!(r.iter().all(|&i| owner[i] == 1), "right part: the bag only");
        assert_eq!(l.len() + r.len(), pts.len());
        // the same cluster seen along the other axis has no step; off splits nothing
        assert!(split_at_top_step(&pts, &all, Vector2::y(), 30, &cfg).is_none());
        let off = StepSplitConfig {
            min_step: 0.0,
            ..cfg.clone()
        };
        assert!(split_at_top_step(&pts, &all, Vector2::x(), 30, &off).is_none());
        // a step lower than min_step is one object's ragged top
        let low = OBox::new(
            Point3::new(0.195, 0.0, 0.1),
            0.0,
            Vector3::new(0.18, 0.12, 0.2),
        );
        let (pts, _) = standing(&[jar, low]);
        let all: Vec<usize> = (0..pts.len()).collect();
        assert!(split_at_top_step(&pts, &all, Vector2::x(), 30, &cfg).is_none());
    }

    #[test]
    fn a_flat_or_sloping_top_is_one_object() {
        let wide = OBox::new(Point3::new(0.0, 0.0, 0.1), 0.0, Vector3::new(0.3, 0.1, 0.2));
        let (pts, _) = standing(&[wide]);
        let all: Vec<usize> = (0..pts.len()).collect();
        let cfg = StepSplitConfig::default();
        assert!(split_at_top_step(&pts, &all, Vector2::x(), 30, &cfg).is_none());
        // a wedge whose top rises 10 cm over 30 cm: no two flat runs
        let mut wedge = Vec::new();
        for i in 0..30 {
            let x = i as f32 * 0.01;
            let top = 0.1 + 0.1 * x / 0.3;
            for j in 0..10 {
                wedge.push(Point3::new(x, j as f32 * 0.01, top));
            }
            for k in 1..(top / 0.01) as usize {
                wedge.push(Point3::new(x, 0.0, k as f32 * 0.01));
            }
        }
        let all: Vec<usize> = (0..wedge.len()).collect();
        assert!(split_at_top_step(&wedge, &all, Vector2::x(), 30, &cfg).is_none());
    }
}
