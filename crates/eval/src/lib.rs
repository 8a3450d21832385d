//! Turning checkpoints and predictions into the paper's numbers, and showing them to a person.
//!
//! The predictions file, scoring, evaluating a run and the pictures live in the `report` crate
//! (which `train` uses too) and are re-exported here under their names:
//! [`predictions`], [`score`], [`runner`], [`render`], [`plot`], [`write_atomic`]. Here:
//!
//! - [`batch`]: detection over many images into one predictions file, overlays on request;
//! - [`serve`]: the HTTP detection service (`eval serve`).
//!
//! Nothing here trains: cross validation and Table 1 are `train crossval` and `train table1`
//! (the train crate's `experiments`).

pub mod batch;
pub mod serve;

pub use report::{plot, predictions, render, runner, score, write_atomic};
