//! Experiments made of many trainings, each fold its own run directory so that separate
//! processes, GPUs or machines can share one output folder:
//!
//! - [`crossval`]: five-fold cross validation (`train crossval`);
//! - [`table1`]: the paper's Table 1 ablation (`train table1`);
//! - [`folds`]: one fold's result on disk, and merging the finished folds of a folder.
//!
//! They train through [`crate::run`] and score through the `report` crate, as a user would.

pub mod crossval;
pub mod folds;
pub mod table1;
