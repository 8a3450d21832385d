//! `train crossval` and `train table1`: the command lines of [`train::experiments`].

use std::path::PathBuf;

use anyhow::Result;
use cornell_data::split::SplitKind;
use report::score::Protocol;
use train::config_args::ConfigArgs;
use train::experiments::crossval::{cross_validate, crossval_report};
use train::experiments::table1::{self, Anchors, Table1Options, reproduce_table1, table1_report};

/// Experiments of many trainings (each is also `train --fold N ...` runs into one folder).
#[derive(clap::Subcommand, Debug)]
pub enum Experiment {
    /// Five-fold cross validation: train the selected folds, evaluate each, report mean ± std
    /// over every fold finished in --out.
    Crossval(CrossvalArgs),
    /// The paper's Table 1: anchor scales x inclined NMS x image-/object-wise, five folds each.
    Table1(Table1Args),
}

/// The options of `train crossval`.
#[derive(clap::Args, Debug)]
pub struct CrossvalArgs {
    /// `image` or `object`.
    #[arg(long, required_unless_present = "report")]
    split: Option<SplitKind>,
    #[command(flatten)]
    config: ConfigArgs,
    /// Folds to train and evaluate (default 1..=5); the report covers every fold finished in
    /// --out, whoever trained it.
    #[arg(long, value_delimiter = ',')]
    folds: Option<Vec<usize>>,
    /// Output folder, which may be shared by several jobs: one training run per fold in fold-N
    /// (a fold already there is continued when its config.toml is this config, refused
    /// otherwise; never overwritten), its predictions and results, and crossval.md /
    /// crossval.json merged from every finished fold (rewritten each time).
    #[arg(long)]
    out: PathBuf,
    /// Train nothing: merge the folds finished in --out into crossval.md / crossval.json.
    #[arg(long, conflicts_with_all = ["split", "folds"])]
    report: bool,
    /// Angle threshold in degrees of the folds' scoring (paper: 30, strict <).
    #[arg(long, default_value_t = 30.0)]
    angle_deg: f64,
    /// Jaccard threshold of the folds' scoring (paper: 0.25, strict >).
    #[arg(long, default_value_t = 0.25)]
    iou: f64,
}

/// The options of `train table1`.
#[derive(clap::Args, Debug)]
pub struct Table1Args {
    /// Dataset folder, Cornell or Jacquard (not needed with --tiny or --report).
    #[arg(long)]
    dataset: Option<PathBuf>,
    /// Folder with the table1-*.toml overlays.
    #[arg(long, default_value = "configs")]
    configs: PathBuf,
    /// Output folder, which may be shared by several jobs: one training run per (anchor
    /// setting, split, fold) in SETTING-SPLIT/fold-N, continued when already there with the
    /// same config and refused otherwise (never overwritten), and table1.md / table1.json
    /// merged from every finished fold (rewritten each time).
    #[arg(long)]
    out: PathBuf,
    /// One step per fold of a tiny network on the embedded data (what CI runs).
    #[arg(long)]
    tiny: bool,
    /// Anchor settings to train: a8 = scales (8,16,32), a4 = (4,8,16,32) (default both).
    #[arg(long, value_delimiter = ',')]
    anchors: Option<Vec<Anchors>>,
    /// Splits to train: image, object (default both).
    #[arg(long, value_delimiter = ',')]
    splits: Option<Vec<SplitKind>>,
    /// Folds to train (default 1..=5).
    #[arg(long, value_delimiter = ',')]
    folds: Option<Vec<usize>>,
    /// `key=value` overlays applied last (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// A split file (`cornell-data split --write FILE`, repeatable): the runs of the split it
    /// was made for (its method, image or object) use its folds.
    #[arg(long = "split-file", value_name = "FILE")]
    split_files: Vec<PathBuf>,
    /// Train nothing: merge the folds finished in --out into table1.md / table1.json.
    #[arg(long, conflicts_with_all = ["dataset", "tiny", "anchors", "splits", "folds", "set", "split_files"])]
    report: bool,
}

/// Runs one experiment, printing its report.
pub fn run(experiment: Experiment) -> Result<()> {
    match experiment {
        Experiment::Crossval(a) => crossval(a),
        Experiment::Table1(a) => table1(a),
    }
}

fn crossval(args: CrossvalArgs) -> Result<()> {
    let CrossvalArgs {
        split,
        config,
        folds,
        out,
        report,
        angle_deg,
        iou,
    } = args;
    let cv = match split {
        Some(split) if !report => {
            let cfg = config.resolve(|cfg| cfg.data.split = split)?;
            let folds = folds.unwrap_or_else(|| (1..=cfg.data.num_folds).collect());
            let protocol = Protocol::with_thresholds(angle_deg, iou);
            cross_validate(&cfg, &folds, &out, &protocol, false)?
        }
        _ => crossval_report(&out)?,
    };
    let title = format!("Cross validation ({}-wise)", cv.split);
    cv.write(&out, &title)?;
    print!("\n{}", cv.markdown(&title));
    println!("\nwritten: {}/crossval.md, crossval.json", out.display());
    Ok(())
}

fn table1(args: Table1Args) -> Result<()> {
    let Table1Args {
        dataset,
        configs,
        out,
        tiny,
        anchors,
        splits,
        folds,
        set,
        split_files,
        report,
    } = args;
    let table = if report {
        table1_report(&out)?
    } else {
        reproduce_table1(&Table1Options {
            dataset,
            configs_dir: configs,
            out: out.clone(),
            tiny,
            anchors: anchors.unwrap_or_else(|| Anchors::ALL.to_vec()),
            splits: splits.unwrap_or_else(|| vec![SplitKind::Image, SplitKind::Object]),
            folds: folds.unwrap_or_else(|| (1..=table1::FOLDS).collect()),
            sets: set,
            split_files: table1::split_files_by_kind(&split_files)?,
            quiet: tiny,
        })?
    };
    print!("{}", table.markdown());
    // Both NMS rows of an anchor setting share their trainings: count the NMS-on cells.
    let trained = table.cells.iter().filter(|c| c.nms);
    let finished: usize = trained.clone().map(|c| c.result.folds.len()).sum();
    let all: usize = trained.map(|c| c.result.num_folds).sum();
    println!(
        "\n{finished} of {all} trainings finished; written to {}/table1.md and table1.json",
        out.display()
    );
    Ok(())
}
