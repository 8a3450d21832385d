//! The paper's Table 1 ablation: anchor scales × inclined NMS × image-/object-wise, five-fold.
//!
//! Inclined NMS acts at inference only, so the two NMS settings of an anchor setting share
//! one trained network per fold: the ablation trains 2 × 2 × 5 networks, not 4 × 2 × 5, and
//! evaluates each with NMS off and on. Each (anchor setting, split, fold) is one run directory,
//! `OUT/{a8,a4}-{image,object}/fold-N`; an invocation trains the ones its flags select, and
//! the table is merged from every fold finished in `OUT` ([`super::folds`]). So the 20
//! trainings can run as 20 jobs (one GPU each, a Slurm job array) into one shared folder, and
//! `train table1 --report --out OUT` prints the table of whatever has finished, missing folds
//! shown as missing.

use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use anyhow::{Result, bail};
use cornell_data::split::SplitKind;
use detector::config::TrainConfig;
use serde::Serialize;
use serde_json::json;

use super::crossval::{CrossValidation, evaluate_fold, nms_suffix, train_fold};
use super::folds::{self, describe_missing, fold_dir};
use report::score::Protocol;
use report::write_atomic;

/// One row of the paper's Table 1.
#[derive(Debug, Clone, PartialEq)]
pub struct AblationRow {
    /// The anchor setting.
    pub anchors: Anchors,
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
pub static TABLE1: [AblationRow; 4] = [
    AblationRow {
        anchors: Anchors::A8,
        nms: false,
        config: "table1-a8-nms-off.toml",
        paper_image: 92.5,
        paper_object: 94.2,
    },
    AblationRow {
        anchors: Anchors::A8,
        nms: true,
        config: "table1-a8-nms-on.toml",
        paper_image: 93.4,
        paper_object: 95.1,
    },
    AblationRow {
        anchors: Anchors::A4,
        nms: false,
        config: "table1-a4-nms-off.toml",
        paper_image: 93.2,
        paper_object: 94.8,
    },
    AblationRow {
        anchors: Anchors::A4,
        nms: true,
        config: "table1-a4-nms-on.toml",
        paper_image: 94.8,
        paper_object: 95.6,
    },
];

/// Folds of the paper's cross validation.
pub const FOLDS: usize = 5;

/// An anchor setting of Table 1, named as its output folders are (`a8`, `a4`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Anchors {
    /// Scales (8, 16, 32).
    A8,
    /// Scales (4, 8, 16, 32).
    A4,
}

impl Anchors {
    /// Both, in the table's order.
    pub const ALL: [Anchors; 2] = [Anchors::A8, Anchors::A4];

    /// `a8` / `a4`.
    pub fn tag(self) -> &'static str {
        match self {
            Anchors::A8 => "a8",
            Anchors::A4 => "a4",
        }
    }

    /// The scales, as `model.net.anchors.scales` holds them.
    pub fn scales(self) -> &'static [f64] {
        match self {
            Anchors::A8 => &[8.0, 16.0, 32.0],
            Anchors::A4 => &[4.0, 8.0, 16.0, 32.0],
        }
    }

    /// As the paper prints them: `(8,16,32)`.
    pub fn printed(self) -> &'static str {
        match self {
            Anchors::A8 => "(8,16,32)",
            Anchors::A4 => "(4,8,16,32)",
        }
    }

    /// The table's two rows (NMS off, on) of this setting.
    pub fn rows(self) -> impl Iterator<Item = &'static AblationRow> {
        TABLE1.iter().filter(move |r| r.anchors == self)
    }
}

impl FromStr for Anchors {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "a8" => Ok(Anchors::A8),
            "a4" => Ok(Anchors::A4),
            other => Err(format!(
                "unknown anchor setting `{other}`: expected a8 (scales 8,16,32) or a4 (4,8,16,32)"
            )),
        }
    }
}

impl fmt::Display for Anchors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.tag())
    }
}

/// The `--tiny` overlay: the CI smoke network, one step per fold, two test images, on the
/// embedded data. It exercises every path of the ablation; its numbers mean nothing.
pub const TINY: &str = r#"
[data]
dataset = ""
copies = 1
out_size = 256
max_train_images = 2
max_test_images = 2

[model.backbone]
depth = "resnet18"
[model.rpn]
post_nms_top_n_train = 200
pre_nms_top_n_train = 200
post_nms_top_n_test = 50
[model.roi_heads]
reduce_channels = 16
hidden = 32
batch_size_per_image = 64

[optim]
epochs = 1

[run]
max_steps = 1
validate_every = 0
log_every = 1
"#;

/// What one `train table1` invocation trains.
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
    /// Anchor settings to train (default both).
    pub anchors: Vec<Anchors>,
    /// Splits to train (default both).
    pub splits: Vec<SplitKind>,
    /// Folds to train (default all five).
    pub folds: Vec<usize>,
    /// Extra `key=value` overlays applied last.
    pub sets: Vec<String>,
    /// Split files by the split they serve (`data.splits` of that split's runs).
    pub split_files: Vec<(SplitKind, PathBuf)>,
    /// Quiet training.
    pub quiet: bool,
}

/// The split files `--split-file` names, each serving the split its `method` names (`image`
/// or `object`; one file per split).
pub fn split_files_by_kind(files: &[PathBuf]) -> Result<Vec<(SplitKind, PathBuf)>> {
    let mut out: Vec<(SplitKind, PathBuf)> = Vec::new();
    for f in files {
        let file = cornell_data::split_file::SplitFile::read(f)?;
        let kind: SplitKind = file.method.parse().map_err(|_| {
            anyhow::anyhow!(
                "{}: method `{}`; table1's splits are image and object",
                f.display(),
                file.method
            )
        })?;
        if let Some((_, other)) = out.iter().find(|(k, _)| *k == kind) {
            anyhow::bail!(
                "{} and {} are both {kind}-wise split files: give one per split",
                other.display(),
                f.display()
            );
        }
        out.push((kind, f.clone()));
    }
    Ok(out)
}

/// One cell of the table: a row's cross validation on one split.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Table1Cell {
    /// Anchor scales as printed.
    pub anchors: String,
    /// Inclined NMS.
    pub nms: bool,
    /// `image` or `object`.
    pub split: String,
    /// The finished folds' cross validation.
    pub result: CrossValidation,
    /// The paper's number (%).
    pub paper: f64,
}

/// The merged table.
#[derive(Debug, Clone, PartialEq)]
pub struct Table1 {
    /// Every cell, in the table's order (rows, then image before object).
    pub cells: Vec<Table1Cell>,
    /// Whether any finished fold trained on the embedded synthetic data (`data.dataset = ""`).
    pub embedded: bool,
}

fn load_config(opts: &Table1Options, file: &str, split: SplitKind) -> Result<TrainConfig> {
    let path = opts.configs_dir.join(file);
    let text = std::fs::read_to_string(&path)
        .map_err(|e| anyhow::anyhow!("reading {}: {e}", path.display()))?;
    let mut cfg = TrainConfig::default().overlay_toml(&text, &path.display().to_string())?;
    if opts.tiny {
        cfg = cfg.overlay_toml(TINY, "the --tiny overlay")?;
    } else if let Some(d) = &opts.dataset {
        cfg.data.dataset = d.display().to_string();
    }
    cfg.data.split = split;
    if let Some((_, file)) = opts.split_files.iter().find(|(k, _)| *k == split) {
        cfg.data.splits = file.display().to_string();
    }
    for s in &opts.sets {
        cfg = cfg.set(s)?;
    }
    cfg.validate()?;
    Ok(cfg)
}

/// The config an anchor setting trains with: its two rows' configs must differ only in
/// `model.inclined_nms`, and training stores it on (NMS acts at inference).
fn training_config(
    opts: &Table1Options,
    anchors: Anchors,
    split: SplitKind,
) -> Result<TrainConfig> {
    let rows: Vec<&AblationRow> = anchors.rows().collect();
    let mut shared: Option<TrainConfig> = None;
    for row in &rows {
        let mut c = load_config(opts, row.config, split)?;
        c.model.net.inclined_nms = true;
        match &shared {
            None => shared = Some(c),
            Some(s) if *s != c => bail!(
                "{} and {} differ in more than model.inclined_nms; they cannot share trained networks",
                rows[0].config,
                row.config
            ),
            Some(_) => {}
        }
    }
    let cfg = shared.expect("every anchor setting has two rows");
    if cfg.model.net.anchors.scales != anchors.scales() {
        bail!(
            "{}: model.net.anchors.scales is {:?}, but the {} rows need {}",
            opts.configs_dir.join(rows[0].config).display(),
            cfg.model.net.anchors.scales,
            anchors.tag(),
            anchors.printed()
        );
    }
    Ok(cfg)
}

/// The run directories of one (anchor setting, split): `OUT/a8-image`.
pub fn setting_dir(out: &Path, anchors: Anchors, split: SplitKind) -> PathBuf {
    out.join(format!("{}-{split}", anchors.tag()))
}

/// Trains and evaluates the selected (anchor setting, split, fold) runs in `opts.out`, then
/// merges everything finished there and writes `table1.md` / `table1.json`.
pub fn reproduce_table1(opts: &Table1Options) -> Result<Table1> {
    if !opts.tiny && opts.dataset.is_none() {
        bail!("table1 needs --dataset DIR (or --tiny for the embedded smoke run)");
    }
    let protocol = Protocol::paper();
    for &split in &opts.splits {
        for &anchors in &opts.anchors {
            let train_cfg = training_config(opts, anchors, split)?;
            let base = setting_dir(&opts.out, anchors, split);
            for &fold in &opts.folds {
                let mut c = train_cfg.clone();
                c.data.fold = fold;
                c.validate()?;
                let dir = fold_dir(&base, fold);
                let train_s = train_fold(&c, &dir, opts.quiet)?;
                for row in anchors.rows() {
                    evaluate_fold(&c, &dir, Some(row.nms), &protocol, train_s)?;
                }
            }
        }
    }
    table1_report(&opts.out)
}

/// Merges the finished folds in `out` into the table (training nothing) and writes
/// `table1.md` / `table1.json` there.
pub fn table1_report(out: &Path) -> Result<Table1> {
    let protocol = Protocol::paper().to_string();
    let mut cells = Vec::new();
    let mut embedded = false;
    for row in &TABLE1 {
        for split in [SplitKind::Image, SplitKind::Object] {
            let base = setting_dir(out, row.anchors, split);
            let num_folds = folds::first_stored_config(&base)?.map_or(FOLDS, |c| c.data.num_folds);
            let merged = folds::merge(&base, num_folds, nms_suffix(Some(row.nms)), |c| {
                if c.model.net.anchors.scales != row.anchors.scales() {
                    Err(format!(
                        "model.anchors.scales {:?} in the folder of anchors {}",
                        c.model.net.anchors.scales,
                        row.anchors.printed()
                    ))
                } else if c.data.split != split {
                    Err(format!(
                        "a {}-wise run in a {split}-wise folder",
                        c.data.split
                    ))
                } else {
                    Ok(())
                }
            })?;
            if let Some(r) = merged.finished.iter().find(|r| r.protocol != protocol) {
                bail!(
                    "{}: scored with protocol `{}`, Table 1 uses `{protocol}`",
                    folds::result_path(&fold_dir(&base, r.fold), nms_suffix(Some(row.nms)))
                        .display(),
                    r.protocol
                );
            }
            embedded |= merged.configs.iter().any(|c| c.data.dataset.is_empty());
            cells.push(Table1Cell {
                anchors: row.anchors.printed().to_string(),
                nms: row.nms,
                split: split.to_string(),
                result: CrossValidation::from_merged(
                    &split.to_string(),
                    &protocol,
                    num_folds,
                    merged,
                ),
                paper: match split {
                    SplitKind::Image => row.paper_image,
                    SplitKind::Object => row.paper_object,
                },
            });
        }
    }
    let table = Table1 { cells, embedded };
    write_atomic(&out.join("table1.md"), table.markdown().as_bytes())?;
    write_atomic(
        &out.join("table1.json"),
        serde_json::to_string_pretty(&json!({
            "protocol": protocol,
            "embedded_data": table.embedded,
            "cells": table.cells,
        }))?
        .as_bytes(),
    )?;
    Ok(table)
}

impl Table1 {
    /// The table laid out like the paper's Table 1, ours beside the paper's, then the folds
    /// still missing.
    pub fn markdown(&self) -> String {
        let find = |row: &AblationRow, split: &str| {
            self.cells.iter().find(|c| {
                c.anchors == row.anchors.printed() && c.nms == row.nms && c.split == split
            })
        };
        let mut s = String::from("# Table 1: anchor scales x inclined NMS\n\n");
        if self.embedded {
            s.push_str("**Embedded synthetic data** (`--tiny`: one training step per fold of a tiny network). It checks the ablation path; its accuracies mean nothing.\n\n");
        }
        let protocol = Protocol::paper();
        s.push_str(&format!(
            "Protocol: {protocol}. Ours: mean ± std over the finished folds (%), with (k/N folds) where some are missing.\n\n"
        ));
        s.push_str("| Anchor scale | Inclined NMS | Image-wise (ours) | Image-wise (paper) | Object-wise (ours) | Object-wise (paper) |\n|---|---|---|---|---|---|\n");
        for (i, row) in TABLE1.iter().enumerate() {
            let anchors = if i % 2 == 0 {
                row.anchors.printed()
            } else {
                ""
            };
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
        // Missing folds per trained setting (both NMS rows share them: list the NMS-on row's).
        let missing: Vec<String> = self
            .cells
            .iter()
            .filter(|c| c.nms && !c.result.missing.is_empty())
            .map(|c| {
                let tag = if c.anchors == Anchors::A4.printed() {
                    "a4"
                } else {
                    "a8"
                };
                format!(
                    "- `{tag}-{}`: {}",
                    c.split,
                    describe_missing(&c.result.missing)
                )
            })
            .collect();
        if !missing.is_empty() {
            s.push_str("\nMissing folds:\n");
            s.push_str(&missing.join("\n"));
            s.push('\n');
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tiny_overlay_and_the_shipped_configs_are_valid() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        let opts = Table1Options {
            dataset: None,
            configs_dir: root,
            out: PathBuf::new(),
            tiny: true,
            anchors: Anchors::ALL.to_vec(),
            splits: vec![SplitKind::Object],
            folds: vec![1],
            sets: vec![],
            split_files: vec![(SplitKind::Object, PathBuf::from("object.json"))],
            quiet: true,
        };
        for row in &TABLE1 {
            let c = load_config(&opts, row.config, SplitKind::Object).unwrap();
            assert_eq!(c.model.net.inclined_nms, row.nms);
            assert_eq!(c.model.net.anchors.scales, row.anchors.scales());
            assert_eq!(c.run.max_steps, 1);
            assert_eq!(c.data.split, SplitKind::Object);
            assert_eq!(c.data.splits, "object.json");
        }
        // The image-wise runs have no file: their folds are computed.
        assert_eq!(
            load_config(&opts, TABLE1[0].config, SplitKind::Image)
                .unwrap()
                .data
                .splits,
            ""
        );
        for a in Anchors::ALL {
            assert_eq!(a.rows().count(), 2);
            training_config(&opts, a, SplitKind::Image).unwrap();
            assert_eq!(a.tag().parse::<Anchors>().unwrap(), a);
        }
        assert!(
            "a16"
                .parse::<Anchors>()
                .unwrap_err()
                .contains("expected a8")
        );
    }
}
