//! `ckpt-diff A.ckpt B.ckpt`: the largest absolute difference between the weights of two
//! checkpoints of the same architecture (exit 0), for resume checks such as
//! `scripts/kill-resume-check`. Prints `max_abs_diff D over N values (K differ)`.

use std::path::Path;
use std::process::ExitCode;

use anyhow::{Result, bail};
use detector::network::checkpoint_weights;

fn run(a: &Path, b: &Path) -> Result<()> {
    let ((wa, ca), (wb, cb)) = (checkpoint_weights(a)?, checkpoint_weights(b)?);
    let (ba, bb) = (ca.model.net.backbone.depth, cb.model.net.backbone.depth);
    if wa.len() != wb.len() || ba != bb {
        bail!(
            "{} ({ba}, {} values) and {} ({bb}, {} values) are different architectures",
            a.display(),
            wa.len(),
            b.display(),
            wb.len()
        );
    }
    let (mut max, mut differ) = (0.0f32, 0usize);
    for (x, y) in wa.iter().zip(&wb) {
        let d = (x - y).abs();
        if d > 0.0 || x.is_nan() != y.is_nan() {
            differ += 1;
        }
        max = max.max(d);
    }
    println!(
        "max_abs_diff {max:e} over {} values ({differ} differ)",
        wa.len()
    );
    Ok(())
}

fn main() -> ExitCode {
    sigpipe::reset();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [a, b] = args.as_slice() else {
        eprintln!("usage: ckpt-diff A.ckpt B.ckpt");
        return ExitCode::from(2);
    };
    match run(Path::new(a), Path::new(b)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
