//! R2CNN for grasp detection (Jiang et al., "Single-Grasp Detection based on Rotational Region
//! CNN"): a ResNet C4 backbone, an RPN over axis-aligned anchors, each proposal pooled 7x7,
//! 11x3 and 3x11, a triple-task head (grasp score, axis-aligned box, inclined rectangle) and
//! inclined NMS.
//!
//! Built on Burn 0.22 (no backend type parameter: tensors carry their device). Geometry and the
//! angle convention come from [`grasp_geom`]. Pieces, each with one job:
//!
//! - [`backbone`]: ResNet-18/34/50/101 up to `layer3` (C4), frozen BN, torchvision weights;
//! - [`anchors`], [`box_coder`], [`matcher`], [`sampler`]: torchvision's detection utilities;
//! - [`rpn`]: head, anchor targets, L_RPN, proposal selection;
//! - [`roi_heads`]: multi-pooled triple-task head (RoIAlign from `r2cnn_ops`), its targets, L_GCD,
//!   decoding and inclined NMS;
//! - [`host`]: the stages' host/device crossings (read-backs, index and target uploads);
//! - [`loss`]: loss functions and the named [`Losses`];
//! - [`model`]: [`R2cnn`], whose `forward_train` and `forward_infer` compose the stages.
//!
//! Every convolution, ReLU, max pool and RoIAlign goes through the compute crate
//! (`r2cnn-ops`), which decides the kernel for the tensor's backend and opens devices; this
//! crate holds no kernel and no unsafe code.

pub mod anchors;
pub mod backbone;
pub mod box_coder;
pub mod host;
pub mod input;
pub mod loss;
pub mod matcher;
pub mod model;
pub mod roi_heads;
pub mod rpn;
pub mod sampler;

pub use backbone::{ResNetC4, ResNetC4Config, ResNetDepth};
pub use loss::Losses;
pub use model::{Grasp, R2cnn, R2cnnConfig, StageTimes};
