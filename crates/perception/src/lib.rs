//! `perception`: the appendix's Algorithm 7 on RGB-D frames.
//!
//! Each line of Algorithm 7 is one module holding plain functions on
//! nalgebra types, testable on synthetic clouds:
//!
//! | line | stage | module |
//! |---|---|---|
//! | 1 | ICP scan matching against the prior map | [`icp`] |
//! | 2 | fusion `P_j = M u F_0 u ... u F_j` in a voxel grid | [`fusion`] |
//! | 3 | workspace crop and prior-map removal | [`filter`] |
//! | 4 | Euclidean clustering, clusters split where their top steps, and the target split off merged clusters | [`segment`], [`backproject`] |
//! | 5 | minimal oriented bounding boxes | [`obb`] |
//! | 6 | SIFT (+ semantic) detector, appendix C | [`detector`] |
//! | 7 | move-ability from grasp candidates, appendix D | [`grasp`] |
//! | 8 | data association, seen cells, the observation | [`association`], [`freespace`] |
//!
//! [`Pipeline`] ties them together: `process(frame, base_pose, lift)` turns one
//! [`world::RgbdFrame`] into the planner's [`Observation`]. [`synthetic`] holds
//! the deterministic scenes, textures and ray-caster the tests and benches use.

pub mod appearance;
pub mod association;
pub mod backproject;
pub mod cloud;
pub mod detector;
pub mod error;
pub mod filter;
pub mod freespace;
pub mod fusion;
pub mod grasp;
pub mod icp;
pub mod image;
pub mod kdtree;
pub mod obb;
pub mod observation;
pub mod pipeline;
pub mod ply;
pub mod segment;
pub mod synthetic;
pub mod timing;

pub use appearance::{ColorHistogram, ReferenceView};
pub use association::{KnownObject, ObjectTracker};
pub use detector::{SemanticScorer, SizeColorScorer, TargetClass};
pub use error::PerceptionError;
pub use filter::{Surface, Workspace};
pub use grasp::{BasePose, ReachModel};
pub use icp::{IcpConfig, IcpDof, IcpMetric, IcpResult, PriorMap};
pub use image::{GrayImage, RgbImage};
pub use kdtree::PointIndex;
pub use observation::{ObjectReport, Observation};
pub use pipeline::{FrameDebug, Pipeline, PipelineConfig, StageTimings};
pub use ply::write_ply;
