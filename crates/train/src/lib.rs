//! Training R2CNN on Cornell: `cargo run --release -p train -- --fold 3 --split object`.
//!
//! The trained network, its config and checkpoints belong to the inference library
//! ([`detector`]); this crate is the training loop around it:
//!
//! - [`config_args`]: `--config` / `--set` / `--dataset` over the defaults, and the compiled-in
//!   CPU setting;
//! - [`data`]: the fold's augmented training images and the test images;
//! - [`run`]: the loop (SGD, logging to `metrics.jsonl`, validation, checkpoints, resume);
//! - [`run_dir`]: a run directory is never overwritten implicitly, one writer at a time;
//! - [`pictures`]: the curves and gallery a finished run leaves in its directory;
//! - [`parallel`]: data-parallel steps over several devices (`--devices 0,1`);
//! - [`sgd`]: PyTorch's SGD update (momentum, dampening, weight decay), lean on memory;
//! - [`experiments`]: cross validation and the paper's Table 1, many runs into one folder
//!   (`train crossval`, `train table1`).

pub mod config_args;
pub mod data;
pub mod experiments;
pub mod parallel;
pub mod pictures;
pub mod run;
pub mod run_dir;
pub mod sgd;
