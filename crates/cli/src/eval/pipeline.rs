//! The point-cloud pipeline's tunables for `gpomcp eval`: each unset one
//! keeps `perception::PipelineConfig::default()`'s value. Set by flags or by
//! a `[pipeline]` table in a TOML file (`--config FILE`, the keys are the
//! flags' names with `_` for `-`); a flag overrides the file.

use std::path::PathBuf;

use anyhow::Context;
use perception::PipelineConfig;

/// The `--config` file and the override flags.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct PipelineArgs {
    /// TOML file with a `[pipeline]` table of the overrides below (flags win).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    #[command(flatten)]
    pub overrides: PipelineOverrides,
}

/// The config file's layout.
#[derive(serde::Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct ConfigFile {
    #[serde(default)]
    pipeline: PipelineOverrides,
}

/// Pipeline settings replacing the defaults; `None` keeps the default.
#[derive(clap::Args, serde::Deserialize, Clone, Debug, Default, PartialEq)]
#[serde(deny_unknown_fields)]
#[command(next_help_heading = "Pipeline overrides")]
pub struct PipelineOverrides {
    /// Neighbour radius of the Euclidean clustering (m): `cluster.radius`.
    #[arg(long)]
    pub cluster_radius: Option<f32>,
    /// A cluster below `min-cluster` points joins a cluster with a point this close (m, 0: off): `cluster.attach_radius`.
    #[arg(long)]
    pub attach_radius: Option<f32>,
    /// Clusters with fewer points are noise and dropped: `cluster.min_size`.
    #[arg(long)]
    pub min_cluster: Option<usize>,
    /// Smaller components with at least this many points are kept when target-coloured (`min-cluster` or more: off): `cluster.peek_min_size`.
    #[arg(long)]
    pub peek_min_cluster: Option<usize>,
    /// Points of the frame inside an object's box for it to count as seen: `min_frame_points`.
    #[arg(long)]
    pub min_frame_points: Option<usize>,
    /// Octant centres seen through for an unseen object to be reported absent (9: off): `absent_min_cells`.
    #[arg(long)]
    pub absent_cells: Option<u32>,
    /// Frame points on an octant's face patches for the cell to count as seen (the point rule): `association.min_cell_points`.
    #[arg(long)]
    pub cell_points: Option<usize>,
    /// Points within this of a box face lie on its face patches (m): `association.face_tolerance`.
    #[arg(long)]
    pub face_tolerance: Option<f32>,
    /// A cluster whose lowest point is within this of a surface below it sits on it (m): `obb.support_tolerance`.
    #[arg(long)]
    pub support_tolerance: Option<f32>,
    /// Half-width of the depth smoothing window (pixels, 0: off): `depth_smoothing_radius`.
    #[arg(long)]
    pub depth_smoothing: Option<usize>,
    /// Width of the detector's size prior: `detector.size_sigma`.
    #[arg(long)]
    pub size_sigma: Option<f32>,
    /// Split the target off clusters it merged into (false: off): `backprojection.enabled`.
    #[arg(long, value_name = "BOOL")]
    pub target_split: Option<bool>,
    /// Weight of the newest frame in an object's score average: `score_ema`.
    #[arg(long)]
    pub score_ema: Option<f32>,
    /// Frames after which an object's score is kept (0: always score): `settle_frames`.
    #[arg(long)]
    pub settle_frames: Option<u32>,
    /// First correspondence threshold of a warm-started ICP (m): `icp_warm_dist_start`.
    #[arg(long)]
    pub icp_warm_start: Option<f32>,
    /// Score above which the target's box is completed to its nominal size (above 1: off): `complete_target_above`.
    #[arg(long)]
    pub complete_target_above: Option<f32>,
    /// Seen cells from the depth image (false: the point rule): `cells_from_depth`.
    #[arg(long, value_name = "BOOL")]
    pub cells_from_depth: Option<bool>,
    /// Voxels seen only from farther than this times the nearest range are left out: `range_ratio`.
    #[arg(long)]
    pub range_ratio: Option<f32>,
    /// New clusters also match a known object's completed box: `match_completed`.
    #[arg(long, value_name = "BOOL")]
    pub match_completed: Option<bool>,
    /// Also try a level grasp approach across the closing axis: `grasp.level_approach`.
    #[arg(long, value_name = "BOOL")]
    pub level_approach: Option<bool>,
    /// A known object of any thickness scored below 0.5 that lies mostly inside a bigger box matched later is absorbed into it: `association.absorb_contained`.
    #[arg(long, value_name = "BOOL")]
    pub absorb_contained: Option<bool>,
    /// Clusters whose top steps by at least this are split in two at the step (m, 0: off): `step_split.min_step`.
    #[arg(long)]
    pub top_step: Option<f32>,
    /// A frame's score weighs at least its cluster's points against the fullest view's before: `score_by_points`.
    #[arg(long, value_name = "BOOL")]
    pub score_by_points: Option<bool>,
}

impl PipelineArgs {
    /// The overrides: the file's, then the flags on top.
    pub fn resolve(&self) -> anyhow::Result<PipelineOverrides> {
        let file = match &self.config {
            None => PipelineOverrides::default(),
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("cannot read --config {}", path.display()))?;
                let f: ConfigFile = toml::from_str(&text)
                    .with_context(|| format!("--config {}", path.display()))?;
                f.pipeline
            }
        };
        let o = self.overrides.clone().or(file);
        o.check()?;
        Ok(o)
    }
}

impl PipelineOverrides {
    /// Each field of `self`, else of `other`.
    fn or(self, other: Self) -> Self {
        Self {
            cluster_radius: self.cluster_radius.or(other.cluster_radius),
            attach_radius: self.attach_radius.or(other.attach_radius),
            min_cluster: self.min_cluster.or(other.min_cluster),
            peek_min_cluster: self.peek_min_cluster.or(other.peek_min_cluster),
            min_frame_points: self.min_frame_points.or(other.min_frame_points),
            absent_cells: self.absent_cells.or(other.absent_cells),
            cell_points: self.cell_points.or(other.cell_points),
            face_tolerance: self.face_tolerance.or(other.face_tolerance),
            support_tolerance: self.support_tolerance.or(other.support_tolerance),
            depth_smoothing: self.depth_smoothing.or(other.depth_smoothing),
            size_sigma: self.size_sigma.or(other.size_sigma),
            target_split: self.target_split.or(other.target_split),
            score_ema: self.score_ema.or(other.score_ema),
            settle_frames: self.settle_frames.or(other.settle_frames),
            icp_warm_start: self.icp_warm_start.or(other.icp_warm_start),
            complete_target_above: self.complete_target_above.or(other.complete_target_above),
            cells_from_depth: self.cells_from_depth.or(other.cells_from_depth),
            range_ratio: self.range_ratio.or(other.range_ratio),
            match_completed: self.match_completed.or(other.match_completed),
            level_approach: self.level_approach.or(other.level_approach),
            absorb_contained: self.absorb_contained.or(other.absorb_contained),
            top_step: self.top_step.or(other.top_step),
            score_by_points: self.score_by_points.or(other.score_by_points),
        }
    }

    /// Refuses values no pipeline can run with, naming the setting.
    fn check(&self) -> anyhow::Result<()> {
        let non_negative = [
            ("cluster-radius", self.cluster_radius),
            ("attach-radius", self.attach_radius),
            ("face-tolerance", self.face_tolerance),
            ("support-tolerance", self.support_tolerance),
            ("size-sigma", self.size_sigma),
            ("icp-warm-start", self.icp_warm_start),
            ("complete-target-above", self.complete_target_above),
            ("range-ratio", self.range_ratio),
            ("top-step", self.top_step),
        ];
        for (name, v) in non_negative {
            if let Some(v) = v {
                anyhow::ensure!(
                    v.is_finite() && v >= 0.0,
                    "--{name} must be finite and >= 0, got {v}"
                );
            }
        }
        if let Some(v) = self.score_ema {
            anyhow::ensure!(
                v.is_finite() && v > 0.0 && v <= 1.0,
                "--score-ema must be in (0, 1], got {v}"
            );
        }
        if let Some(v) = self.depth_smoothing {
            anyhow::ensure!(
                v <= 16,
                "--depth-smoothing must be at most 16 pixels, got {v}"
            );
        }
        Ok(())
    }

    /// The default pipeline configuration with `seed` and these overrides.
    pub fn config(&self, seed: u64) -> PipelineConfig {
        let mut cfg = PipelineConfig {
            seed,
            ..Default::default()
        };
        let set = |dst: &mut f32, v: Option<f32>| {
            if let Some(v) = v {
                *dst = v;
            }
        };
        set(&mut cfg.cluster.radius, self.cluster_radius);
        set(&mut cfg.cluster.attach_radius, self.attach_radius);
        set(&mut cfg.association.face_tolerance, self.face_tolerance);
        set(&mut cfg.obb.support_tolerance, self.support_tolerance);
        set(&mut cfg.detector.size_sigma, self.size_sigma);
        set(&mut cfg.score_ema, self.score_ema);
        set(&mut cfg.icp_warm_dist_start, self.icp_warm_start);
        set(&mut cfg.complete_target_above, self.complete_target_above);
        set(&mut cfg.range_ratio, self.range_ratio);
        if let Some(v) = self.min_cluster {
            cfg.cluster.min_size = v;
        }
        if let Some(v) = self.peek_min_cluster {
            cfg.cluster.peek_min_size = v;
        }
        if let Some(v) = self.min_frame_points {
            cfg.min_frame_points = v;
        }
        if let Some(v) = self.absent_cells {
            cfg.absent_min_cells = v;
        }
        if let Some(v) = self.cell_points {
            cfg.association.min_cell_points = v;
        }
        if let Some(v) = self.depth_smoothing {
            cfg.depth_smoothing_radius = v;
        }
        if let Some(v) = self.target_split {
            cfg.backprojection.enabled = v;
        }
        if let Some(v) = self.settle_frames {
            cfg.settle_frames = v;
        }
        if let Some(v) = self.cells_from_depth {
            cfg.cells_from_depth = v;
        }
        if let Some(v) = self.match_completed {
            cfg.match_completed = v;
        }
        if let Some(v) = self.level_approach {
            cfg.grasp.level_approach = v;
        }
        if let Some(v) = self.absorb_contained {
            cfg.association.absorb_contained = v;
        }
        if let Some(v) = self.top_step {
            cfg.step_split.min_step = v;
        }
        if let Some(v) = self.score_by_points {
            cfg.score_by_points = v;
        }
        cfg
    }

    /// The settings given, as JSON, or `None` when none is: what a run's
    /// report and an experiment's folder record, and its hash folds in.
    pub fn recorded(&self) -> Option<serde_json::Value> {
        (*self != Self::default()).then(|| self.to_json())
    }

    /// The settings given, as JSON (for the report's numbers).
    pub fn to_json(&self) -> serde_json::Value {
        let mut m = serde_json::Map::new();
        let mut put = |k: &str, v: Option<serde_json::Value>| {
            if let Some(v) = v {
                m.insert(k.to_string(), v);
            }
        };
        use serde_json::json;
        put("cluster_radius", self.cluster_radius.map(|v| json!(v)));
        put("attach_radius", self.attach_radius.map(|v| json!(v)));
        put("min_cluster", self.min_cluster.map(|v| json!(v)));
        put("peek_min_cluster", self.peek_min_cluster.map(|v| json!(v)));
        put("min_frame_points", self.min_frame_points.map(|v| json!(v)));
        put("absent_cells", self.absent_cells.map(|v| json!(v)));
        put("cell_points", self.cell_points.map(|v| json!(v)));
        put("face_tolerance", self.face_tolerance.map(|v| json!(v)));
        put(
            "support_tolerance",
            self.support_tolerance.map(|v| json!(v)),
        );
        put("depth_smoothing", self.depth_smoothing.map(|v| json!(v)));
        put("size_sigma", self.size_sigma.map(|v| json!(v)));
        put("target_split", self.target_split.map(|v| json!(v)));
        put("score_ema", self.score_ema.map(|v| json!(v)));
        put("settle_frames", self.settle_frames.map(|v| json!(v)));
        put("icp_warm_start", self.icp_warm_start.map(|v| json!(v)));
        put(
            "complete_target_above",
            self.complete_target_above.map(|v| json!(v)),
        );
        put("cells_from_depth", self.cells_from_depth.map(|v| json!(v)));
        put("range_ratio", self.range_ratio.map(|v| json!(v)));
        put("match_completed", self.match_completed.map(|v| json!(v)));
        put("level_approach", self.level_approach.map(|v| json!(v)));
        put("absorb_contained", self.absorb_contained.map(|v| json!(v)));
        put("top_step", self.top_step.map(|v| json!(v)));
        put("score_by_points", self.score_by_points.map(|v| json!(v)));
        serde_json::Value::Object(m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_override_the_file_and_unset_keeps_the_default() {
        let dir = std::env::temp_dir().join(format!("gpomcp-eval-cfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("p.toml");
        std::fs::write(
            &path,
            "[pipeline]\ncluster_radius = 0.05\nsettle_frames = 7\ntarget_split = false\nabsorb_contained = true\npeek_min_cluster = 20\ntop_step = 0.07\n",
        )
        .unwrap();
        let args = PipelineArgs {
            config: Some(path.clone()),
            overrides: PipelineOverrides {
                settle_frames: Some(2),
                ..Default::default()
            },
        };
        let o = args.resolve().unwrap();
        let cfg = o.config(9);
        let d = PipelineConfig::default();
        assert_eq!(cfg.seed, 9);
        assert_eq!(cfg.cluster.radius, 0.05);
        assert_eq!(cfg.settle_frames, 2);
        assert!(!cfg.backprojection.enabled);
        assert!(cfg.association.absorb_contained && !d.association.absorb_contained);
        assert_eq!(cfg.cluster.peek_min_size, 20);
        assert!(cfg.step_split.min_step == 0.07 && d.step_split.min_step != 0.07);
        assert_eq!(cfg.min_frame_points, d.min_frame_points);
        assert_eq!(cfg.score_ema, d.score_ema);
        // an unknown key is an error naming it
        std::fs::write(&path, "[pipeline]\ncluster_radiu = 0.05\n").unwrap();
        let e = format!("{:#}", args.resolve().unwrap_err());
        assert!(e.contains("cluster_radiu"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn no_override_is_the_default() {
        let a = PipelineOverrides::default().config(3);
        let b = PipelineConfig {
            seed: 3,
            ..Default::default()
        };
        assert_eq!(format!("{a:?}"), format!("{b:?}"));
        assert!(
            PipelineOverrides {
                score_ema: Some(0.0),
                ..Default::default()
            }
            .check()
            .is_err()
        );
    }
}
