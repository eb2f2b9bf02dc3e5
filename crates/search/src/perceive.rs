//! Perception as the episode loop sees it: one trait, two implementations.
//! The oracle turns the true scene into the same [`Observation`] that the
//! point-cloud pipeline produces, so that the planner cannot tell them apart.

use perception::{ObjectReport, Observation};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use world::visibility::{Occluders, visible_cells};
use world::{OBox, Scene, View};

use crate::robot_io::SensorFrame;
use crate::sim::std_normal;

/// Why perception could not produce an observation.
#[derive(Debug, thiserror::Error)]
pub enum PerceiveError {
    #[error(
        "oracle perception needs simulator ground truth; this robot provides none (use --perception pointcloud)"
    )]
    NoTruth,
    #[error("point-cloud perception needs an RGB-D frame; the robot sent none")]
    NoFrame,
    #[error("perception failed")]
    Pipeline(#[from] perception::PerceptionError),
}

/// Anything that turns a sensor frame into an observation.
pub trait Perceiver {
    fn perceive(&mut self, frame: &SensorFrame) -> Result<Observation, PerceiveError>;
    /// A short name for logs (`oracle`, `pointcloud`).
    fn name(&self) -> &'static str;
}

/// Noise of the oracle's reports.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OracleNoise {
    /// Mean detection score of the target (non-targets get `1 - mean`).
    pub score_mean: f32,
    /// Standard deviation of each score.
    pub score_sigma: f32,
    /// Standard deviation of the box centre (m) and size (m), drawn once per object.
    pub box_sigma: f32,
    /// Standard deviation of the move-ability estimate.
    pub r_move_sigma: f32,
}

impl Default for OracleNoise {
    fn default() -> Self {
        Self {
            score_mean: 0.8,
            score_sigma: 0.08,
            box_sigma: 0.01,
            r_move_sigma: 0.05,
        }
    }
}

/// Oracle perception: true visibility, noisy scores, boxes and move-ability.
pub struct OraclePerception {
    scene: Scene,
    occluders: Occluders,
    noise: OracleNoise,
    /// Scene object index -> (perception id, its noisy box).
    ids: Vec<Option<(usize, OBox)>>,
    next_id: usize,
    rng: Pcg64Mcg,
}

impl OraclePerception {
    pub fn new(scene: Scene, noise: OracleNoise, seed: u64) -> Self {
        let occluders = Occluders::from_scene(&scene);
        let ids = vec![None; scene.objects.len()];
        Self {
            scene,
            occluders,
            noise,
            ids,
            next_id: 0,
            rng: Pcg64Mcg::seed_from_u64(seed),
        }
    }

    fn noisy_box(&mut self, b: &OBox) -> OBox {
        let s = self.noise.box_sigma;
        let mut nb = *b;
        nb.center.x += s * std_normal(&mut self.rng);
        nb.center.y += s * std_normal(&mut self.rng);
        for k in 0..3 {
            nb.half[k] = (nb.half[k] + 0.5 * s * std_normal(&mut self.rng)).max(0.005);
        }
        // Keep it standing on its surface: perception clamps the bottom too.
        nb.center.z = b.center.z - b.half.z + nb.half.z;
        nb
    }
}

impl Perceiver for OraclePerception {
    fn perceive(&mut self, frame: &SensorFrame) -> Result<Observation, PerceiveError> {
        let truth = frame.truth.as_ref().ok_or(PerceiveError::NoTruth)?;
        let view = View::new(truth.camera_pose, &self.scene.robot.intrinsics());
        let boxes: Vec<OBox> = self.scene.objects.iter().map(|o| o.obox).collect();
        let active = world::active_mask(truth.present.iter().copied());
        let mut obs = Observation {
            camera_pose: truth.camera_pose,
            objects: Vec::new(),
            new_objects: Vec::new(),
            absorbed: Vec::new(),
        };
        for i in 0..boxes.len() {
            if !truth.present.get(i).copied().unwrap_or(false) {
                continue;
            }
            let seen = visible_cells(&view, &boxes[i], &self.occluders, &boxes, active, i);
            if seen == 0 {
                continue;
            }
            let (id, obox) = match self.ids[i] {
                Some(known) => known,
                None => {
                    let nb = self.noisy_box(&boxes[i]);
                    let id = self.next_id;
                    self.next_id += 1;
                    self.ids[i] = Some((id, nb));
                    obs.new_objects.push(id);
                    (id, nb)
                }
            };
            let o = &self.scene.objects[i];
            let mean = if o.is_target {
                self.noise.score_mean
            } else {
                1.0 - self.noise.score_mean
            };
            let score =
                (mean + self.noise.score_sigma * std_normal(&mut self.rng)).clamp(0.02, 0.98);
            let r_move = if self.scene.robot.fits_gripper(&o.obox) {
                (o.movable + self.noise.r_move_sigma * std_normal(&mut self.rng)).clamp(0.0, 1.0)
            } else {
                0.0
            };
            obs.objects.push(ObjectReport {
                id,
                obox,
                score,
                r_move,
                seen_cells: seen,
            });
        }
        Ok(obs)
    }

    fn name(&self) -> &'static str {
        "oracle"
    }
}
