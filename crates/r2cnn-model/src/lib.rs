//! R2CNN for grasp detection (Jiang et al., "Single-Grasp Detection based on Rotational Region
//! CNN"): a ResNet C4 backbone, an RPN over axis-aligned anchors, each proposal pooled 7x7,
//! 11x3 and 3x11, a triple-task head (grasp score, axis-aligned box, inclined rectangle) and
//! inclined NMS.
//!
//! Built on Burn 0.22 (no backend type parameter: tensors carry their device). Geometry and the
//! angle convention come from [`grasp_geom`].

pub mod backbone;

pub use backbone::{ResNetC4, ResNetC4Config, ResNetDepth};
