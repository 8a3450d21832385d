//! The grasp labelling page behind `cornell-data label`.
//!
//! A lab's own objects need labels: this crate serves a small page (embedded in the binary,
//! no build step) on which the images of a dataset are browsed and grasp rectangles drawn,
//! moved, rotated, marked positive or negative and saved into the dataset's own label files.
//!
//! - [`store`]: the dataset's images and label files; saves that are atomic, keep the previous
//!   file and refuse a file that changed on disk since it was loaded.
//! - [`guard`]: the paths a request may name: inside the dataset folder only.
//! - [`suggest`]: a trained run's best grasps as suggestions, judged by the rectangle metric.
//! - [`review`]: a predictions file against the labels, worst image first.
//! - [`server`]: the HTTP API and its bounds; [`page`]: the page itself.

pub mod guard;
pub mod page;
pub mod review;
pub mod server;
pub mod store;
pub mod suggest;

pub use server::{LabelOptions, Labeller, router, serve};
pub use store::LabelStore;
