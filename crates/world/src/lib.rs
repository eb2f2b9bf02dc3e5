//! `world`: geometry and the simulated room for the object-search planner.
//!
//! It holds what the robot's world *is*, never what the robot *believes*:
//! oriented boxes and ray tests ([`geometry`]), furniture and its support
//! surfaces ([`furniture`]), scene files ([`scene`]), the Fetch-like robot and
//! its camera chain ([`robot`]), precomputed camera views ([`view`]), the fast
//! visibility queries the planner runs in every simulation ([`visibility`],
//! [`grid`]), RGB-D rendering for perception ([`render`]) and pictures ([`topdown`]).

pub mod analysis;
pub mod camera;
pub mod classes;
pub mod furniture;
pub mod geometry;
pub mod grid;
pub mod limits;
pub mod render;
pub mod robot;
pub mod scene;
pub mod topdown;
pub mod view;
pub mod visibility;

pub use camera::{Intrinsics, RgbdFrame};
pub use furniture::{Furniture, FurnitureKind, SupportSurface};
pub use geometry::{BoxHit, OBox, Ray, RayBox};
pub use grid::{
    GridCell, SurfaceGrid, grid_cell_visible, grid_cell_visible_masked, static_grid_mask,
    visible_grid_cells, visible_grid_cells_masked, visible_grid_subset_masked,
};
pub use render::{
    Appearance, NoiseModel, Renderer, Texture, frame_to_cloud, look_at, prior_map_cloud, render,
    render_reference_views, render_target_reference, render_with_pose_error,
};
pub use robot::{ArmSpec, CameraSpec, Config, Head, PoseError, RobotModel, Waypoint};
pub use scene::{RewardOverrides, Room, Scene, SceneError, SceneObject, SolverOverrides};
pub use topdown::{PictureError, TopDown, class_color, save_color_png, save_depth_png};
pub use view::View;
pub use visibility::{ALL, Occluders, active_mask, visible_cells, visible_cells_all};
