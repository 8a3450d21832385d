//! The pictures a finished run leaves in its directory, the ones `eval plot` and
//! `eval run --gallery` write: `curves.png` (losses and validation accuracy from
//! `metrics.jsonl`) and `gallery.png` (the run's network — `best.ckpt`, else `last.ckpt` — on
//! its fold's test images: correct and wrong top-1 grasps beside the ground truth).

use std::path::{Path, PathBuf};

use anyhow::Result;
use detector::{Detector, Which};
use report::runner::{EvalImages, evaluate};
use report::score::Protocol;
use report::{plot, render};

/// Writes `DIR/curves.png` and, when the fold has test images, `DIR/gallery.png` (scored
/// with the paper's protocol); returns the files written.
pub fn write(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    let layout = detector::RunLayout::new(dir);
    let metrics = layout.metrics();
    let curves = layout.curves();
    render::write_png(
        &curves,
        &plot::render(
            &plot::read_metrics(&metrics)?,
            &metrics.display().to_string(),
        ),
    )?;
    written.push(curves);
    let detector = Detector::load(dir, Which::BestOrLast, None)?;
    let cfg = detector.config().clone();
    let e = evaluate(&detector, &cfg, EvalImages::FoldTest, &Protocol::paper(), 0)?;
    if e.report.total > 0 {
        let gallery = layout.gallery();
        render::write_png(&gallery, &render::run_gallery(&cfg, &e.report)?)?;
        written.push(gallery);
    }
    Ok(written)
}
