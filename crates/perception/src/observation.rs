//! The one observation type the planner receives, from the point-cloud
//! pipeline or from the oracle alike.

use nalgebra::Isometry3;
use world::OBox;

/// What perception reports about one object seen in the current frame.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectReport {
    /// Stable identity across frames (data association): index into the
    /// perception's list of known objects, `0..` in order of discovery.
    pub id: usize,
    /// Estimated box (minimal oriented bounding box of its points).
    pub obox: OBox,
    /// Detection score `s` in [0, 1]: how much it looks like the target.
    pub score: f32,
    /// Estimated move-ability `r_move` in [0, 1]; 0 for objects too large to grasp.
    pub r_move: f32,
    /// Which of the 8 octant cells of `obox` the frame saw (bit `i` = octant `i`,
    /// octant index = `ix + 2 * iy + 4 * iz` with `ix = 1` on the box's +x half).
    pub seen_cells: u8,
}

/// One frame's worth of perception output.
#[derive(Clone, Debug, PartialEq)]
pub struct Observation {
    /// The camera pose after localization correction (camera -> world).
    pub camera_pose: Isometry3<f32>,
    /// Objects seen in this frame (known ones and new ones).
    pub objects: Vec<ObjectReport>,
    /// Ids (among `objects`) seen for the first time in this frame: the growing state.
    pub new_objects: Vec<usize>,
    /// Ids of known objects found in this frame to be slivers of another
    /// (`association::ObjectTracker::absorb_slivers`): not objects of their
    /// own, so not the target. Each id is listed once.
    pub absorbed: Vec<usize>,
}
