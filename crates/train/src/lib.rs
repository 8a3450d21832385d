//! Training R2CNN on Cornell: `cargo run --release -p train -- --fold 3 --split object`.
//!
//! - [`config`]: defaults in code (the paper's), strict TOML / `--set` overlays;
//! - [`data`]: the fold's augmented training images and centre-cropped test images;
//! - [`run`]: the loop (SGD, logging to `metrics.jsonl`, validation, checkpoints, resume);
//! - [`parallel`]: data-parallel steps over several devices (`--devices 0,1`);
//! - [`predict`]: inference on original images (test transform there and back);
//! - [`sgd`]: PyTorch's SGD update (momentum, dampening, weight decay), lean on memory;
//! - [`checkpoint`]: the checkpoint file (atomic, checksummed).

pub mod checkpoint;
pub mod config;
pub mod data;
pub mod parallel;
pub mod predict;
pub mod run;
pub mod sgd;
