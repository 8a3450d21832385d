//! Five-fold cross validation through the train crate's library, and the paper's Table 1
//! ablation (anchor scales × inclined NMS × image-/object-wise).
//!
//! Inclined NMS acts at inference only, so the two NMS settings of an anchor setting share
//! one trained network per fold: the ablation trains 2 × 2 × 5 networks, not 4 × 2 × 5, and
//! evaluates each with NMS off and on.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use detector::config::TrainConfig;
use detector::{Detector, Which};
use serde::Serialize;
use serde_json::json;
use train::run::{RunOptions, run};
use train::run_dir::Start;

use crate::runner::{EvalImages, evaluate};
use crate::score::Protocol;
use crate::write_atomic;

/// One fold's outcome.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FoldResult {
    /// Test fold.
    pub fold: usize,
    /// Top-1 accuracy under the protocol.
    pub accuracy: f64,
    /// Correct test images.
    pub correct: usize,
    /// Test images.
    pub total: usize,
    /// Where the run lives.
    pub run_dir: String,
    /// Training wall time of this invocation (0 when the run was already complete).
    pub train_s: f64,
    /// Median inference fps.
    pub fps: f64,
}

/// Mean and standard deviation over folds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CrossValidation {
    /// `image` or `object`.
    pub split: String,
    /// Protocol in words.
    pub protocol: String,
    /// Per fold.
    pub folds: Vec<FoldResult>,
    /// Mean accuracy.
    pub mean: f64,
    /// Sample standard deviation (n − 1) of the fold accuracies; 0 for one fold.
    pub std: f64,
}

/// Mean and sample standard deviation.
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    let var = if n > 1 {
        values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64
    } else {
        0.0
    };
    (mean, var.sqrt())
}

/// Trains (or finishes training) fold `fold` of `cfg` in `dir`, resuming a run already there.
pub fn train_fold(cfg: &TrainConfig, dir: &Path, quiet: bool) -> Result<f64> {
    // A fold already started (config.toml written, even before its first checkpoint) is
    // continued; `run` starts it over from its own config when no checkpoint came yet.
    let resume = dir.join("config.toml").is_file();
    if resume {
        let stored = std::fs::read_to_string(dir.join("config.toml"))
            .with_context(|| format!("reading {}/config.toml", dir.display()))?;
        let stored = TrainConfig::from_stored(&stored, &format!("{}/config.toml", dir.display()))?;
        if stored != *cfg {
            bail!(
                "{} holds a run with another config; use another --out, or move that run aside",
                dir.display()
            );
        }
    }
    let t = Instant::now();
    run(
        cfg,
        &RunOptions {
            out_dir: dir.to_path_buf(),
            start: if resume { Start::Resume } else { Start::Fresh },
            quiet,
        },
    )
    .with_context(|| format!("training fold {} in {}", cfg.data.fold, dir.display()))?;
    Ok(t.elapsed().as_secs_f64())
}

/// Evaluates the trained run in `dir` on its fold with inclined NMS `nms` (None = as
/// configured), writing `predictions[-nms-…].json` and `results[…].json` there.
pub fn evaluate_fold(
    cfg: &TrainConfig,
    dir: &Path,
    nms: Option<bool>,
    protocol: &Protocol,
) -> Result<FoldResult> {
    let mut detector = Detector::load(dir, Which::BestOrLast, None)?;
    if let Some(on) = nms {
        detector.set_inclined_nms(on);
    }
    let e = evaluate(&detector, cfg, EvalImages::FoldTest, protocol, 1)?;
    let suffix = match nms {
        None => String::new(),
        Some(true) => "-nms-on".into(),
        Some(false) => "-nms-off".into(),
    };
    e.predictions
        .write(&dir.join(format!("predictions{suffix}.json")))
        .with_context(|| format!("writing predictions in {}", dir.display()))?;
    write_atomic(
        &dir.join(format!("results{suffix}.json")),
        serde_json::to_string_pretty(&e.report)?.as_bytes(),
    )?;
    Ok(FoldResult {
        fold: cfg.data.fold,
        accuracy: e.report.accuracy,
        correct: e.report.correct,
        total: e.report.total,
        run_dir: dir.display().to_string(),
        train_s: 0.0,
        fps: e.timing.fps,
    })
}

/// Cross-validates `cfg` over `folds` (its split), one run directory per fold under `out`
/// (`out/fold-N`), then reports mean ± std. Runs already complete are only evaluated; a
/// killed one resumes.
pub fn cross_validate(
    cfg: &TrainConfig,
    folds: &[usize],
    out: &Path,
    protocol: &Protocol,
    quiet: bool,
) -> Result<CrossValidation> {
    let mut results = Vec::new();
    for &fold in folds {
        let mut c = cfg.clone();
        c.data.fold = fold;
        c.validate()?;
        let dir = out.join(format!("fold-{fold}"));
        let train_s = train_fold(&c, &dir, quiet)?;
        let mut r = evaluate_fold(&c, &dir, None, protocol)?;
        r.train_s = train_s;
        if !quiet {
            println!(
                "fold {fold}: accuracy {:.1}% ({}/{})",
                100.0 * r.accuracy,
                r.correct,
                r.total
            );
        }
        results.push(r);
    }
    let accs: Vec<f64> = results.iter().map(|r| r.accuracy).collect();
    let (mean, std) = mean_std(&accs);
    Ok(CrossValidation {
        split: cfg.data.split.to_string(),
        protocol: protocol.to_string(),
        folds: results,
        mean,
        std,
    })
}

impl CrossValidation {
    /// `mean ± std` in percent.
    pub fn mean_std_pct(&self) -> String {
        format!("{:.1} ± {:.1}", 100.0 * self.mean, 100.0 * self.std)
    }

    /// A markdown report.
    pub fn markdown(&self, title: &str) -> String {
        let mut s = format!(
            "# {title}\n\n{}-wise split, {} folds. Protocol: {}.\n\n| fold | accuracy | correct / total | train s | fps |\n|---|---|---|---|---|\n",
            self.split,
            self.folds.len(),
            self.protocol
        );
        for f in &self.folds {
            s.push_str(&format!(
                "| {} | {:.1}% | {}/{} | {:.0} | {:.2} |\n",
                f.fold,
                100.0 * f.accuracy,
                f.correct,
                f.total,
                f.train_s,
                f.fps
            ));
        }
        s.push_str(&format!(
            "| **mean ± std** | **{}%** | | | |\n",
            self.mean_std_pct()
        ));
        s
    }

    /// Writes `crossval.md` and `crossval.json` into `out`.
    pub fn write(&self, out: &Path, title: &str) -> Result<()> {
        write_atomic(&out.join("crossval.md"), self.markdown(title).as_bytes())?;
        write_atomic(
            &out.join("crossval.json"),
            serde_json::to_string_pretty(self)?.as_bytes(),
        )?;
        Ok(())
    }
}

/// One row of the paper's Table 1.
#[derive(Debug, Clone, PartialEq)]
pub struct AblationRow {
    /// Anchor scales as printed, e.g. `(4,8,16,32)`.
    pub anchors: &'static str,
    /// Inclined NMS.
    pub nms: bool,
    /// The config overlay in `configs/`.
    pub config: &'static str,
    /// The paper's image-wise accuracy (%).
    pub paper_image: f64,
    /// The paper's object-wise accuracy (%).
    pub paper_object: f64,
}

/// Table 1 of the paper, in its row order.
pub const TABLE1: [AblationRow; 4] = [
    AblationRow {
        anchors: "(8,16,32)",
        nms: false,
        config: "table1-a8-nms-off.toml",
        paper_image: 92.5,
        paper_object: 94.2,
    },
    AblationRow {
        anchors: "(8,16,32)",
        nms: true,
        config: "table1-a8-nms-on.toml",
        paper_image: 93.4,
        paper_object: 95.1,
    },
    AblationRow {
        anchors: "(4,8,16,32)",
        nms: false,
        config: "table1-a4-nms-off.toml",
        paper_image: 93.2,
        paper_object: 94.8,
    },
    AblationRow {
        anchors: "(4,8,16,32)",
        nms: true,
        config: "table1-a4-nms-on.toml",
        paper_image: 94.8,
        paper_object: 95.6,
    },
];

/// The `--tiny` overlay: the CI smoke network, one step per fold, two test images, on the
/// embedded data. It exercises every path of the ablation; its numbers mean nothing.
pub const TINY: &str = r#"
[data]
dataset = ""
copies = 1
out_size = 256
max_train_images = 2
max_test_images = 2

[model]
backbone = "resnet18"
reduce_channels = 16
hidden = 32
rpn_post_nms_top_n_train = 200
rpn_pre_nms_top_n_train = 200
rpn_post_nms_top_n_test = 50
roi_batch_size_per_image = 64

[optim]
epochs = 1

[run]
max_steps = 1
validate_every = 0
log_every = 1
"#;

/// Table 1 settings.
#[derive(Debug, Clone)]
pub struct Table1Options {
    /// Dataset folder (ignored with `tiny`: the embedded data).
    pub dataset: Option<PathBuf>,
    /// Where the four `table1-*.toml` overlays live.
    pub configs_dir: PathBuf,
    /// Output folder: one sub-folder per (anchors, split), `table1.md`, `table1.json`.
    pub out: PathBuf,
    /// The CI switch.
    pub tiny: bool,
    /// Folds to run (default all five).
    pub folds: Vec<usize>,
    /// Extra `key=value` overlays applied last.
    pub sets: Vec<String>,
    /// Quiet training.
    pub quiet: bool,
}

/// One measured cell.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Table1Cell {
    /// Anchor scales.
    pub anchors: String,
    /// Inclined NMS.
    pub nms: bool,
    /// `image` or `object`.
    pub split: String,
    /// The cross validation.
    pub result: CrossValidation,
    /// The paper's number (%).
    pub paper: f64,
}

fn load_config(opts: &Table1Options, file: &str, split: &str) -> Result<TrainConfig> {
    let path = opts.configs_dir.join(file);
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let mut cfg = TrainConfig::default().overlay_toml(&text, &path.display().to_string())?;
    if opts.tiny {
        cfg = cfg.overlay_toml(TINY, "the --tiny overlay")?;
    } else if let Some(d) = &opts.dataset {
        cfg.data.dataset = d.display().to_string();
    }
    cfg.data.split = split.parse()?;
    for s in &opts.sets {
        cfg = cfg.set(s)?;
    }
    cfg.validate()?;
    Ok(cfg)
}

/// Runs the ablation and writes `table1.md` / `table1.json` into `opts.out`.
pub fn reproduce_table1(opts: &Table1Options) -> Result<Vec<Table1Cell>> {
    if !opts.tiny && opts.dataset.is_none() {
        bail!("table1 needs --dataset DIR (or --tiny for the embedded smoke run)");
    }
    let protocol = Protocol::paper();
    let mut cells = Vec::new();
    for split in ["image", "object"] {
        // Rows sharing an anchor setting share their trained networks.
        for pair in TABLE1.chunks(2) {
            let cfgs: Vec<TrainConfig> = pair
                .iter()
                .map(|r| load_config(opts, r.config, split))
                .collect::<Result<_>>()?;
            let mut train_cfg = cfgs[0].clone();
            train_cfg.model.inclined_nms = true;
            for c in &cfgs {
                let mut c = c.clone();
                c.model.inclined_nms = true;
                if c != train_cfg {
                    bail!(
                        "{} and {} differ in more than model.inclined_nms; they cannot share trained networks",
                        pair[0].config,
                        pair[1].config
                    );
                }
            }
            let tag = if pair[0].anchors.starts_with("(4") {
                "a4"
            } else {
                "a8"
            };
            let base = opts.out.join(format!("{tag}-{split}"));
            let mut per_row: Vec<Vec<FoldResult>> = vec![Vec::new(); pair.len()];
            for &fold in &opts.folds {
                let mut c = train_cfg.clone();
                c.data.fold = fold;
                c.validate()?;
                let dir = base.join(format!("fold-{fold}"));
                let train_s = train_fold(&c, &dir, opts.quiet)?;
                for (k, row) in pair.iter().enumerate() {
                    let mut r = evaluate_fold(&c, &dir, Some(row.nms), &protocol)?;
                    r.train_s = train_s;
                    per_row[k].push(r);
                }
            }
            for (row, folds) in pair.iter().zip(per_row) {
                let accs: Vec<f64> = folds.iter().map(|f| f.accuracy).collect();
                let (mean, std) = mean_std(&accs);
                cells.push(Table1Cell {
                    anchors: row.anchors.to_string(),
                    nms: row.nms,
                    split: split.to_string(),
                    result: CrossValidation {
                        split: split.to_string(),
                        protocol: protocol.to_string(),
                        folds,
                        mean,
                        std,
                    },
                    paper: if split == "image" {
                        row.paper_image
                    } else {
                        row.paper_object
                    },
                });
            }
        }
    }
    let md = table1_markdown(&cells, opts, &protocol);
    write_atomic(&opts.out.join("table1.md"), md.as_bytes())?;
    write_atomic(
        &opts.out.join("table1.json"),
        serde_json::to_string_pretty(&json!({
            "protocol": protocol.to_string(),
            "tiny": opts.tiny,
            "folds": opts.folds,
            "cells": cells,
        }))?
        .as_bytes(),
    )?;
    Ok(cells)
}

/// The table laid out like the paper's Table 1, ours beside the paper's.
pub fn table1_markdown(cells: &[Table1Cell], opts: &Table1Options, protocol: &Protocol) -> String {
    let find = |row: &AblationRow, split: &str| {
        cells
            .iter()
            .find(|c| c.anchors == row.anchors && c.nms == row.nms && c.split == split)
    };
    let mut s = String::from("# Table 1: anchor scales x inclined NMS\n\n");
    if opts.tiny {
        s.push_str("**--tiny smoke run**: one training step per fold of a tiny network on the embedded synthetic data. It checks the ablation path; its accuracies mean nothing.\n\n");
    }
    s.push_str(&format!(
        "Protocol: {protocol}. Folds: {:?}. Ours: mean ± std over folds (%).\n\n",
        opts.folds
    ));
    s.push_str("| Anchor scale | Inclined NMS | Image-wise (ours) | Image-wise (paper) | Object-wise (ours) | Object-wise (paper) |\n|---|---|---|---|---|---|\n");
    for (i, row) in TABLE1.iter().enumerate() {
        let anchors = if i % 2 == 0 { row.anchors } else { "" };
        let ours = |split| find(row, split).map_or("—".into(), |c| c.result.mean_std_pct());
        s.push_str(&format!(
            "| {anchors} | {} | {} | {:.1} | {} | {:.1} |\n",
            if row.nms { "Yes" } else { "No" },
            ours("image"),
            row.paper_image,
            ours("object"),
            row.paper_object
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sample_standard_deviation() {
        let (m, s) = mean_std(&[0.9, 0.95, 1.0]);
        assert!((m - 0.95).abs() < 1e-12);
        assert!((s - 0.05).abs() < 1e-12);
        assert_eq!(mean_std(&[0.5]), (0.5, 0.0));
    }

    #[test]
    fn the_tiny_overlay_and_the_shipped_configs_are_valid() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        let opts = Table1Options {
            dataset: None,
            configs_dir: root,
            out: PathBuf::new(),
            tiny: true,
            folds: vec![1],
            sets: vec![],
            quiet: true,
        };
        for row in &TABLE1 {
            let c = load_config(&opts, row.config, "object").unwrap();
            assert_eq!(c.model.inclined_nms, row.nms);
            assert_eq!(c.run.max_steps, 1);
            assert_eq!(c.data.split, cornell_data::split::SplitKind::Object);
        }
    }
}
