//! Grasp rectangle geometry for r2grasp: the one home of rotated-rectangle math.
//!
//! No tensors here, only `f64` geometry that the data pipeline, the model's target and
//! decode code and the evaluator all share; and the step from pixels to metres: a calibrated
//! [`Camera`] ([`camera`]) and the gripper pose of a grasp rectangle on a depth image
//! ([`pose`], [`grasp_pose`]).
//!
//! # The angle convention (the only one in the project)
//!
//! Image coordinates: `x` is the column, `y` is the row, the origin is the top-left corner
//! of the image and **`y` points down**. Coordinates are continuous: pixel `(col, row)`
//! covers `[col, col + 1) x [row, row + 1)`.
//!
//! A grasp is a rectangle `(cx, cy, w, h, θ)` ([`GraspRect`]):
//!
//! - `w` is the **opening** edge `p0 → p1`: the direction in which the parallel gripper opens
//!   and closes (Cornell's first edge);
//! - `h` is the **jaw** edge `p1 → p2`: the size of the gripper plates;
//! - `θ` is the angle of `p0 → p1` against the image x-axis, measured **counter-clockwise as
//!   seen on screen**, wrapped to `[-90°, 90°)`: a grasp turned by 180° is the same grasp
//!   ([`GraspAngle`]).
//!
//! ```text
//!  (0,0) ────────────────────────────▶ x        θ = 0:
//!    │                                          p3 ┌───────────┐ p2   jaw edge h = |p1 p2|
//!    │          p1                                 │     c     │
//!    │         ●   θ > 0: p0 → p1 turns         p0 └───────────┘ p1   opening edge w = |p0 p1|
//!    │       ╱     counter-clockwise on
//!    │     ╱  θ    screen, so its y DEcreases:
//!    │ p0 ●─────── +x    p1 = p0 + w·(cos θ, −sin θ)
//!    ▼
//!    y (rows grow downwards)
//! ```
//!
//! Corners produced by [`GraspRect::corners`] are counter-clockwise on screen:
//! `p1 = p0 + w·u`, `p2 = p1 + h·v`, `p3 = p0 + h·v` with `u = (cos θ, −sin θ)` and
//! `v = (−sin θ, −cos θ)` (`u` turned by +90° on screen). Cornell files use both windings;
//! [`GraspRect::from_corners`] accepts either, because it only relies on "`p0 → p1` is the
//! opening edge".

mod angle;
mod axis_box;
pub mod camera;
mod iou;
mod metric;
mod nms;
mod polygon;
pub mod pose;
mod raster;
mod rect;
pub mod rng;
mod transform;

pub use angle::GraspAngle;
pub use axis_box::AxisBox;
pub use camera::{Camera, CameraError, Distortion, Intrinsics};
pub use iou::{intersection_area, rotated_iou};
pub use metric::{GtMatch, RectangleMetric, ThresholdMode};
pub use nms::{ScoredGrasp, rotated_nms};
pub use polygon::ConvexPolygon;
pub use pose::{
    Approach, DepthMap, GraspPose, Gripper, MetricGrasp, PoseError, grasp_pose, median,
};
pub use raster::{raster_area, raster_iou};
pub use rect::{GeomError, GraspRect, Point};
pub use transform::Similarity;
