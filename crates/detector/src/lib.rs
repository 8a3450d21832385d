//! The inference library of r2grasp: a trained R2CNN as a [`Detector`] that turns an image
//! into grasps in its own pixels, usable without the training loop.
//!
//! ```no_run
//! use detector::{Detector, Which};
//! let det = Detector::load("runs/my-run".as_ref(), Which::BestOrLast, None)?;
//! let image = cornell_data::load_rgb("pcd0100r.png".as_ref())?;
//! for g in det.detect(&image)?.iter().take(1) {
//!     println!("{:?} score {:.3}", g.rect, g.score);
//! }
//! # Ok::<(), anyhow::Error>(())
//! ```
//!
//! - [`config`]: the run config (defaults in code, the paper's; strict TOML / `--set`
//!   overlays), stored in every checkpoint;
//! - [`network`]: config → `R2cnnConfig`, seeded initialisation, weights as bytes in and out;
//! - [`checkpoint`]: the checkpoint file (atomic, checksummed);
//! - [`layout`]: the run directory's file names, and the one atomic write;
//! - [`detector`]: [`Detector`] (checkpoint → network + test transform → grasps);
//! - [`export`]: the network as safetensors with the PyTorch peer's key names;
//! - [`input`]: colour and depth images into the network's input tensor (`data.input`);
//! - [`pose`]: detected grasps with their gripper poses in metres (camera + depth);
//! - [`init`]: another run's weights as a new run's start (fine-tuning);
//! - [`fold`]: which images of the configured dataset a fold trains and tests on.

pub mod checkpoint;
pub mod config;
pub mod detector;
pub mod export;
pub mod fold;
pub mod init;
pub mod input;
pub mod layout;
pub mod network;
pub mod pose;

pub use checkpoint::{Checkpoint, Progress};
pub use config::TrainConfig;
pub use detector::{Detector, Which, checkpoint_path};
pub use layout::RunLayout;
pub use pose::{PoseOptions, PosedGrasp};
pub use r2cnn_model::Grasp;
/// The allocator setting of the inference entry points: call it once, first, in a program
/// that runs a [`Detector`] (see `r2cnn_ops::memory`; [`tune_for_inference`] makes it too).
pub use r2cnn_ops::memory::keep_freed_memory;

/// The process settings of the inference entry points (`eval`, the inference bench): freed
/// buffers kept in glibc's heap ([`keep_freed_memory`]) and the Winograd convolutions'
/// transformed weights kept from one image to the next, up to 256 MiB
/// (`r2cnn_ops::conv::keep_transformed_weights`: about 200 MB for ResNet-50 C4 and the RPN,
/// 0.02 s less per 512 px image on 2 cores). Call it once, first, in a program that runs a
/// [`Detector`] and trains nothing in the same process. Returns whether the allocator setting
/// took (false where the allocator is not glibc's).
pub fn tune_for_inference() -> bool {
    r2cnn_ops::conv::keep_transformed_weights(r2cnn_ops::conv::DEFAULT_TRANSFORMED_WEIGHT_BYTES);
    keep_freed_memory()
}
