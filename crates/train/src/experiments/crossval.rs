//! Five-fold cross validation through the train crate's library.
//!
//! Each fold is one training run in `OUT/fold-N`. An invocation trains (or continues, or only
//! re-evaluates) the folds it is given, then the report is merged from every fold finished in
//! `OUT` ([`super::folds`]), so folds trained by separate processes, GPUs or machines into one
//! shared folder make one report, with the missing ones named.

use std::path::Path;
use std::time::Instant;

use crate::run::{RunOptions, run};
use crate::run_dir::Start;
use anyhow::{Context, Result, bail};
use detector::RunLayout;
use detector::config::TrainConfig;
use detector::{Detector, Which};
use serde::Serialize;

use super::folds::{self, FoldResult, MergedFolds, MissingFold, describe_missing, fold_dir};
use report::runner::{EvalImages, evaluate};
use report::score::Protocol;
use report::write_atomic;

/// Mean and standard deviation over the finished folds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CrossValidation {
    /// `image` or `object`.
    pub split: String,
    /// Protocol in words.
    pub protocol: String,
    /// Folds the split has.
    pub num_folds: usize,
    /// The finished folds.
    pub folds: Vec<FoldResult>,
    /// The folds without a result yet.
    pub missing: Vec<MissingFold>,
    /// Mean accuracy of the finished folds (NaN when none).
    pub mean: f64,
    /// Sample standard deviation (n − 1) of their accuracies; 0 for one fold.
    pub std: f64,
}

/// Trains (or finishes training) fold `fold` of `cfg` in `dir`, resuming a run already there.
pub fn train_fold(cfg: &TrainConfig, dir: &Path, quiet: bool) -> Result<f64> {
    // A fold already started (config.toml written, even before its first checkpoint) is
    // continued; `run` starts it over from its own config when no checkpoint came yet.
    let resume = RunLayout::new(dir).config().is_file();
    if resume {
        let stored = folds::stored_config(dir)?;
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
/// configured), writing `predictions[-nms-…].json`, `results[…].json` and, last, the fold's
/// result `fold[…].json` there (its presence marks the fold finished).
pub fn evaluate_fold(
    cfg: &TrainConfig,
    dir: &Path,
    nms: Option<bool>,
    protocol: &Protocol,
    train_s: f64,
) -> Result<FoldResult> {
    let mut detector = Detector::load(dir, Which::BestOrLast, None)?;
    if let Some(on) = nms {
        detector.set_inclined_nms(on);
    }
    let e = evaluate(&detector, cfg, EvalImages::FoldTest, protocol, 1)?;
    let suffix = nms_suffix(nms);
    e.predictions
        .write(&dir.join(format!("predictions{suffix}.json")))
        .with_context(|| format!("writing predictions in {}", dir.display()))?;
    write_atomic(
        &dir.join(format!("results{suffix}.json")),
        serde_json::to_string_pretty(&e.report)?.as_bytes(),
    )?;
    let r = FoldResult {
        fold: cfg.data.fold,
        accuracy: e.report.accuracy,
        correct: e.report.correct,
        total: e.report.total,
        run_dir: dir.display().to_string(),
        train_s,
        fps: e.timing.fps,
        protocol: protocol.to_string(),
    };
    folds::write_result(dir, suffix, &r)?;
    Ok(r)
}

/// The file-name suffix of an NMS setting: ``, `-nms-on`, `-nms-off`.
pub fn nms_suffix(nms: Option<bool>) -> &'static str {
    match nms {
        None => "",
        Some(true) => "-nms-on",
        Some(false) => "-nms-off",
    }
}

/// Cross-validates `cfg` (its split): trains and evaluates each of `train` (fold numbers) in
/// `out/fold-N` — a complete run is only re-evaluated, a killed one resumes — then merges
/// every fold finished in `out`, including ones other processes trained there.
pub fn cross_validate(
    cfg: &TrainConfig,
    train: &[usize],
    out: &Path,
    protocol: &Protocol,
    quiet: bool,
) -> Result<CrossValidation> {
    for &fold in train {
        let mut c = cfg.clone();
        c.data.fold = fold;
        c.validate()?;
        let dir = fold_dir(out, fold);
        let train_s = train_fold(&c, &dir, quiet)?;
        let r = evaluate_fold(&c, &dir, None, protocol, train_s)?;
        if !quiet {
            println!(
                "fold {fold}: accuracy {:.1}% ({}/{})",
                100.0 * r.accuracy,
                r.correct,
                r.total
            );
        }
    }
    let split = cfg.data.split;
    let merged = merge_split(out, cfg)?;
    if let Some(first) = merged.finished.first()
        && first.protocol != protocol.to_string()
    {
        bail!(
            "{}: scored with protocol `{}`, this run asks for `{protocol}`",
            folds::result_path(&fold_dir(out, first.fold), "").display(),
            first.protocol
        );
    }
    Ok(CrossValidation::from_merged(
        &split.to_string(),
        &protocol.to_string(),
        cfg.data.num_folds,
        merged,
    ))
}

/// Merges the folds in `out` of `cfg`'s split (`cfg.data.num_folds` of them).
fn merge_split(out: &Path, cfg: &TrainConfig) -> Result<MergedFolds> {
    let split = cfg.data.split;
    folds::merge(out, cfg.data.num_folds, "", |c| {
        if c.data.split == split {
            Ok(())
        } else {
            Err(format!("a {}-wise run, not {split}-wise", c.data.split))
        }
    })
}

/// Merges the folds finished in `out` without training anything (`train crossval --report`):
/// the split, fold count and protocol are the stored runs'.
pub fn crossval_report(out: &Path) -> Result<CrossValidation> {
    let cfg = folds::first_stored_config(out)?.with_context(|| {
        format!(
            "{}: no fold-N run directory with a config.toml to report on",
            out.display()
        )
    })?;
    let split = cfg.data.split;
    let merged = merge_split(out, &cfg)?;
    let protocol = merged
        .finished
        .first()
        .map_or_else(|| Protocol::paper().to_string(), |r| r.protocol.clone());
    Ok(CrossValidation::from_merged(
        &split.to_string(),
        &protocol,
        cfg.data.num_folds,
        merged,
    ))
}

impl CrossValidation {
    /// The report of merged folds.
    pub fn from_merged(split: &str, protocol: &str, num_folds: usize, m: MergedFolds) -> Self {
        let (mean, std) = m.mean_std();
        CrossValidation {
            split: split.to_string(),
            protocol: protocol.to_string(),
            num_folds,
            folds: m.finished,
            missing: m.missing,
            mean,
            std,
        }
    }

    /// `mean ± std` in percent, with `(k/N folds)` when some are missing; `—` for none.
    pub fn mean_std_pct(&self) -> String {
        if self.folds.is_empty() {
            return "—".into();
        }
        let mut s = format!("{:.1} ± {:.1}", 100.0 * self.mean, 100.0 * self.std);
        if !self.missing.is_empty() {
            s.push_str(&format!(" ({}/{} folds)", self.folds.len(), self.num_folds));
        }
        s
    }

    /// A markdown report.
    pub fn markdown(&self, title: &str) -> String {
        let mut s = format!(
            "# {title}\n\n{}-wise split, {} of {} folds finished. Protocol: {}.\n\n| fold | accuracy | correct / total | train s | fps |\n|---|---|---|---|---|\n",
            self.split,
            self.folds.len(),
            self.num_folds,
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
        for m in &self.missing {
            s.push_str(&format!(
                "| {} | missing ({}) | | | |\n",
                m.fold,
                if m.started {
                    "started, not finished"
                } else {
                    "not started"
                }
            ));
        }
        let mean = if self.folds.is_empty() {
            "—".to_string()
        } else {
            let mut m = format!("**{:.1} ± {:.1}%**", 100.0 * self.mean, 100.0 * self.std);
            if !self.missing.is_empty() {
                m.push_str(&format!(" ({}/{} folds)", self.folds.len(), self.num_folds));
            }
            m
        };
        s.push_str(&format!("| **mean ± std** | {mean} | | | |\n"));
        if !self.missing.is_empty() {
            s.push_str(&format!(
                "\nMissing folds: {}.\n",
                describe_missing(&self.missing)
            ));
        }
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
