//! `ckpt-diff A.ckpt B.ckpt`: the largest absolute difference between the weights of two
//! checkpoints of the same architecture (exit 0), for resume checks such as
//! `scripts/kill-resume-check`. Prints `max_abs_diff D over N values (K differ)`.

use std::path::Path;
use std::process::ExitCode;

use anyhow::{Result, bail};
use burn::module::{Module, ModuleVisitor, Param};
use burn::prelude::*;
use train::checkpoint::Checkpoint;
use train::config::TrainConfig;
use train::run::{init_model, load_model_bytes};

struct Values(Vec<f32>);

impl ModuleVisitor for Values {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Ok(v) = param.val().into_data().convert::<f32>().try_to_vec::<f32>() {
            self.0.extend(v);
        }
    }
}

fn weights(path: &Path) -> Result<(Vec<f32>, String)> {
    let ck = Checkpoint::read(path)?;
    let cfg = TrainConfig::default().overlay_toml(&ck.config_toml, &path.display().to_string())?;
    let model = load_model_bytes(
        init_model(&cfg, &Device::flex(), &Device::flex(), None),
        &ck.model,
        path,
    )?;
    let mut v = Values(Vec::new());
    model.visit(&mut v);
    Ok((v.0, cfg.model.backbone))
}

fn run(a: &Path, b: &Path) -> Result<()> {
    let ((wa, ba), (wb, bb)) = (weights(a)?, weights(b)?);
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
