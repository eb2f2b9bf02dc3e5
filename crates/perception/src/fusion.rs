//! Algorithm 7, line 2: point-cloud fusion `P_j = M u F_0 u ... u F_j`,
//! kept bounded by a voxel grid (voxel index -> running centroid, colour
//! and count): re-observing a surface refines its voxels instead of adding
//! points, so memory grows with the observed surface area, not the frame count.
//!
//! The pipeline fuses the *filtered* frames (line 3 applied per frame before
//! fusing). Both filters are point-wise (a workspace test and a distance to
//! the fixed map), so filtering the union equals the union of the filtered
//! frames, and the map part `M` (all of which the filter removes) need not
//! be stored twice: it lives in the map's k-d tree.

use std::collections::HashMap;

use nalgebra::{Point3, Vector3};
use world::OBox;

use crate::cloud::voxel_key;

#[derive(Clone, Copy, Debug)]
struct Cell {
    sum: Vector3<f32>,
    rgb: [u32; 3],
    count: u32,
    last_frame: u32,
    /// Smallest camera range the voxel was seen from (m; infinite when unknown).
    min_range: f32,
}

/// A voxel-hashed fused cloud.
#[derive(Clone, Debug)]
pub struct VoxelCloud {
    voxel: f32,
    /// Per-voxel count saturates here so that the running centroid keeps
    /// following slow drift and the sums cannot overflow.
    max_count: u32,
    cells: HashMap<(i32, i32, i32), Cell>,
    frame: u32,
}

impl VoxelCloud {
    /// An empty grid with voxel edge `voxel` (m; 0.01 default for objects).
    pub fn new(voxel: f32) -> Self {
        Self {
            voxel: voxel.max(1e-4),
            max_count: 64,
            cells: HashMap::new(),
            frame: 0,
        }
    }

    /// Voxel edge length.
    pub fn voxel(&self) -> f32 {
        self.voxel
    }

    /// Number of occupied voxels (= points of the fused cloud).
    pub fn len(&self) -> usize {
        self.cells.len()
    }

    /// Whether nothing has been fused yet.
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    /// Fuses one frame's points (non-finite ones are skipped). Colours are
    /// optional (`colors.len() != points.len()` means none).
    pub fn insert(&mut self, points: &[Point3<f32>], colors: &[[u8; 3]]) {
        self.insert_from(points, colors, None);
    }

    /// [`Self::insert`], recording the range from `origin` (the camera) per voxel.
    pub fn insert_from(
        &mut self,
        points: &[Point3<f32>],
        colors: &[[u8; 3]],
        origin: Option<&Point3<f32>>,
    ) {
        self.frame += 1;
        let with_color = colors.len() == points.len();
        for (i, p) in points.iter().enumerate() {
            if !p.coords.iter().all(|c| c.is_finite()) {
                continue;
            }
            let c = self.cells.entry(voxel_key(p, self.voxel)).or_insert(Cell {
                sum: Vector3::zeros(),
                rgb: [0; 3],
                count: 0,
                last_frame: 0,
                min_range: f32::INFINITY,
            });
            if let Some(o) = origin {
                c.min_range = c.min_range.min((p - o).norm());
            }
            if c.count >= self.max_count {
                // keep the mean, make room for the new sample
                let keep = (c.count - 1) as f32 / c.count as f32;
                c.sum *= keep;
                for ch in &mut c.rgb {
                    *ch = (*ch as f32 * keep) as u32;
                }
                c.count -= 1;
            }
            c.sum += p.coords;
            if with_color {
                for (acc, &ch) in c.rgb.iter_mut().zip(&colors[i]) {
                    *acc += ch as u32;
                }
            }
            c.count += 1;
            c.last_frame = self.frame;
        }
    }

    /// Removes every voxel whose centroid lies inside `b` grown by `margin`
    /// (an object that was taken away must stop occluding and clustering).
    pub fn clear_box(&mut self, b: &OBox, margin: f32) {
        let grown = OBox {
            half: b.half + Vector3::repeat(margin),
            ..*b
        };
        self.cells
            .retain(|_, c| !grown.contains(&Point3::from(c.sum / c.count as f32)));
    }

    /// Drops voxels seen in fewer than `min_count` samples (speckle).
    pub fn prune(&mut self, min_count: u32) {
        self.cells.retain(|_, c| c.count >= min_count);
    }

    /// The fused cloud: voxel centroids and mean colours, in a deterministic
    /// (sorted voxel index) order.
    /// Per voxel, in the order of [`Self::points`], the smallest range it was seen from.
    pub fn min_ranges(&self, out: &mut Vec<f32>) {
        let mut keys: Vec<&(i32, i32, i32)> = self.cells.keys().collect();
        keys.sort_unstable();
        out.clear();
        out.extend(keys.into_iter().map(|k| self.cells[k].min_range));
    }

    pub fn points(&self, out_points: &mut Vec<Point3<f32>>, out_colors: &mut Vec<[u8; 3]>) {
        let mut keys: Vec<&(i32, i32, i32)> = self.cells.keys().collect();
        keys.sort_unstable();
        out_points.clear();
        out_colors.clear();
        for k in keys {
            let c = &self.cells[k];
            let n = c.count as f32;
            out_points.push(Point3::from(c.sum / n));
            out_colors.push([
                (c.rgb[0] as f32 / n) as u8,
                (c.rgb[1] as f32 / n) as u8,
                (c.rgb[2] as f32 / n) as u8,
            ]);
        }
    }

    /// Bytes held by the hash map's table (an estimate: capacity x entry size).
    pub fn approx_bytes(&self) -> usize {
        self.cells.capacity() * (std::mem::size_of::<((i32, i32, i32), Cell)>() + 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{add_noise, sample_box_surface};
    use rand::SeedableRng;

    #[test]
    fn fifty_noisy_frames_of_one_scene_stay_bounded() {
        let b = OBox::new(
            Point3::new(1.0, 1.0, 0.8),
            0.3,
            Vector3::new(0.2, 0.15, 0.1),
        );
        let clean = sample_box_surface(&b, 0.004);
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(7);
        let mut grid = VoxelCloud::new(0.01);
        let mut after_first = 0;
        for f in 0..50 {
            let mut pts = clean.clone();
            add_noise(&mut pts, 0.002, &mut rng);
            grid.insert(&pts, &[]);
            if f == 0 {
                after_first = grid.len();
            }
        }
        let raw_points = 50 * clean.len();
        assert!(
            grid.len() < after_first * 3 / 2,
            "{} vs {}",
            grid.len(),
            after_first
        );
        assert!(grid.len() * 20 < raw_points);
        // area 2*(0.2*0.15+0.2*0.1+0.15*0.1) = 0.13 m^2 -> about 1300 cm^2 voxels, surface thickness ~ 1-2
        assert!(grid.len() > 1000 && grid.len() < 4500, "{}", grid.len());
        let (mut p, mut c) = (Vec::new(), Vec::new());
        grid.points(&mut p, &mut c);
        let max_off = p
            .iter()
            .map(|q| (b.to_local(q).coords.abs() - b.half).max())
            .fold(f32::MIN, f32::max);
        assert!(max_off < 0.01, "{max_off}");
    }

    #[test]
    fn clear_box_removes_an_object() {
        let b = OBox::new(Point3::new(0.0, 0.0, 0.0), 0.0, Vector3::new(0.1, 0.1, 0.1));
        let mut grid = VoxelCloud::new(0.01);
        grid.insert(&sample_box_surface(&b, 0.01), &[]);
        grid.insert(&[Point3::new(1.0, 1.0, 1.0)], &[]);
        grid.clear_box(&b, 0.01);
        assert_eq!(grid.len(), 1);
    }
}
