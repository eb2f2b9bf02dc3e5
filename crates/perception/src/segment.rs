//! Algorithm 7, line 4: Euclidean clustering of the filtered, fused cloud
//! with the k-d tree (region growing over neighbours within `radius`).

use nalgebra::Point3;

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
}
