//! Turning checkpoints and predictions into the paper's numbers, and showing them to a person.
//!
//! - [`predictions`]: the predictions file (original image pixels, documented convention);
//! - [`score`]: the rectangle metric over a dataset, the paper's protocol and the variants
//!   found in public code;
//! - [`runner`]: a trained run on its fold's test images (or a whole dataset): predictions,
//!   results, fps;
//! - [`batch`]: detection over many images into one predictions file, overlays on request;
//! - [`render`]: overlays like the paper's Fig. 3 and contact sheets of right and wrong;
//! - [`plot`]: training / validation curves from `metrics.jsonl` as a PNG;
//! - [`serve`]: the HTTP detection service (`eval serve`);
//! - [`crossval`]: five folds through the train crate's library, and the Table 1 ablation.

pub mod batch;
pub mod crossval;
pub mod plot;
pub mod predictions;
pub mod render;
pub mod runner;
pub mod score;
pub mod serve;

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
