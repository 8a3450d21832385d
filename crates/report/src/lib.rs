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

use std::io::Write;
use std::path::Path;

/// Writes a file atomically: a temporary file beside it, fsync, then a rename, so a reader
/// never sees half a file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty());
    if let Some(d) = dir {
        std::fs::create_dir_all(d)?;
    }
    let name = path
        .file_name()
        .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
    let tmp = path.with_file_name(format!(".{name}.tmp{}", std::process::id()));
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)
}
