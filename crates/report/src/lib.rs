//! What a grasp detector's answers mean, for people and machines: the predictions file, the
//! rectangle metric over a dataset, a trained run evaluated on a fold, and the pictures of it
//! (overlays, galleries, training curves). Shared by `train` (a finished run writes its curves
//! and gallery) and `eval` (which re-exports every module under the same names).
//!
//! - [`predictions`]: the predictions file (original image pixels, documented convention);
//! - [`score`]: the rectangle metric over a dataset, the paper's protocol and the variants
//!   found in public code;
//! - [`runner`]: a trained run on its fold's test images (or a whole dataset): predictions,
//!   results, fps;
//! - [`render`]: overlays like the paper's Fig. 3 and contact sheets of right and wrong;
//! - [`plot`]: training / validation curves from `metrics.jsonl` as a PNG.

pub mod plot;
pub mod predictions;
pub mod render;
pub mod runner;
pub mod score;

/// Writes a file atomically (a temporary file beside it, fsync, a rename, the folder synced),
/// so a reader never sees half a file: the run directory's one atomic write,
/// [`detector::layout::write_atomic`].
pub use detector::layout::write_atomic;
