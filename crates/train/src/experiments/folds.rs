//! One fold's outcome on disk, and merging whatever folds of an output folder are finished.
//!
//! Cross validation and Table 1 are many independent trainings (five folds; 2 anchor
//! settings x 2 splits x 5 folds). Each fold can run in its own process, on its own GPU or
//! machine, into one shared output folder: a fold's run directory (`fold-N`) gets a
//! `fold{SUFFIX}.json` when its evaluation is done, written atomically, and the reports are
//! merged from those files, not from what one process trained. A fold without the file is
//! missing: `started` when its run directory exists (training, killed, or waiting to resume),
//! `not started` otherwise.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use detector::RunLayout;
use detector::config::TrainConfig;
use serde::{Deserialize, Serialize};

use report::write_atomic;

/// One fold's outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
    /// Training wall time in seconds, of the invocation that trained it (0 when unknown).
    pub train_s: f64,
    /// Median inference fps.
    pub fps: f64,
    /// The protocol it was scored with, in words.
    pub protocol: String,
}

/// A fold that has no result yet.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct MissingFold {
    /// The fold.
    pub fold: usize,
    /// Whether its run directory exists (started, not finished).
    pub started: bool,
}

/// The finished folds of one setting, in fold order, and the missing ones.
#[derive(Debug, Clone, PartialEq)]
pub struct MergedFolds {
    /// Finished folds.
    pub finished: Vec<FoldResult>,
    /// Folds 1..=N without a result.
    pub missing: Vec<MissingFold>,
    /// The finished folds' stored configs (same order as `finished`).
    pub configs: Vec<TrainConfig>,
}

/// Mean and sample standard deviation (n − 1; 0 for one value, NaN for none).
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

/// The run directory of fold `fold` under `base`.
pub fn fold_dir(base: &Path, fold: usize) -> PathBuf {
    base.join(format!("fold-{fold}"))
}

/// `dir/fold{suffix}.json`.
pub fn result_path(dir: &Path, suffix: &str) -> PathBuf {
    dir.join(format!("fold{suffix}.json"))
}

/// Reads `dir/fold{suffix}.json`: `None` when it is not there, an error naming the file when it
/// cannot be read or parsed.
pub fn read_result(dir: &Path, suffix: &str) -> Result<Option<FoldResult>> {
    let path = result_path(dir, suffix);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    let r: FoldResult = serde_json::from_str(&text).map_err(|e| {
        anyhow::anyhow!(
            "{}:{}:{}: not a fold result: {e}",
            path.display(),
            e.line(),
            e.column()
        )
    })?;
    Ok(Some(r))
}

/// Writes `dir/fold{suffix}.json` atomically. A result whose `train_s` is 0 (the run was
/// complete before this invocation) keeps the training time an earlier result recorded.
pub fn write_result(dir: &Path, suffix: &str, r: &FoldResult) -> Result<()> {
    let mut r = r.clone();
    if r.train_s == 0.0
        && let Ok(Some(old)) = read_result(dir, suffix)
    {
        r.train_s = old.train_s;
    }
    let path = result_path(dir, suffix);
    write_atomic(&path, serde_json::to_string_pretty(&r)?.as_bytes())
        .with_context(|| format!("writing {}", path.display()))
}

/// The stored config of a run directory.
pub fn stored_config(dir: &Path) -> Result<TrainConfig> {
    let path = RunLayout::new(dir).config();
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    Ok(TrainConfig::from_stored(
        &text,
        &path.display().to_string(),
    )?)
}

/// The stored config of the lowest-numbered `fold-N` under `base` that has one (`None` when
/// `base` has none, or does not exist).
pub fn first_stored_config(base: &Path) -> Result<Option<TrainConfig>> {
    let entries = match std::fs::read_dir(base) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e).with_context(|| format!("reading {}", base.display())),
    };
    let mut folds: Vec<usize> = entries
        .filter_map(|e| e.ok())
        .filter_map(|e| e.file_name().to_str()?.strip_prefix("fold-")?.parse().ok())
        .filter(|&f| RunLayout::new(fold_dir(base, f)).config().is_file())
        .collect();
    folds.sort_unstable();
    folds
        .first()
        .map(|&f| stored_config(&fold_dir(base, f)))
        .transpose()
}

/// Collects folds 1..=`num_folds` under `base` (`base/fold-N/fold{suffix}.json`).
///
/// Every finished fold must agree with the others: its stored config is the first finished
/// fold's except for `data.fold` (which must be N), it was scored with the same protocol, and
/// `check` accepts its config (the caller's setting: anchors, split). A disagreement is an
/// error naming the file: merging runs of different settings would report a number nobody
/// trained.
pub fn merge(
    base: &Path,
    num_folds: usize,
    suffix: &str,
    check: impl Fn(&TrainConfig) -> std::result::Result<(), String>,
) -> Result<MergedFolds> {
    let mut merged = MergedFolds {
        finished: Vec::new(),
        missing: Vec::new(),
        configs: Vec::new(),
    };
    for fold in 1..=num_folds {
        let dir = fold_dir(base, fold);
        let Some(r) = read_result(&dir, suffix)? else {
            merged.missing.push(MissingFold {
                fold,
                started: dir.is_dir(),
            });
            continue;
        };
        let cfg = stored_config(&dir)?;
        let cfg_path = RunLayout::new(&dir).config();
        if cfg.data.fold != fold || r.fold != fold {
            bail!(
                "{}: a run of fold {} in the directory of fold {fold}",
                cfg_path.display(),
                cfg.data.fold
            );
        }
        check(&cfg).map_err(|e| anyhow::anyhow!("{}: {e}", cfg_path.display()))?;
        if let (Some(first), Some(first_r)) = (merged.configs.first(), merged.finished.first()) {
            let mut same = cfg.clone();
            same.data.fold = first.data.fold;
            if same != *first {
                bail!(
                    "{}: another config than fold {}'s ({}); the folds of one report must \
                     differ only in data.fold",
                    cfg_path.display(),
                    first.data.fold,
                    fold_dir(base, first.data.fold)
                        .join(RunLayout::CONFIG)
                        .display()
                );
            }
            if r.protocol != first_r.protocol {
                bail!(
                    "{}: scored with protocol `{}`, fold {} with `{}`",
                    result_path(&dir, suffix).display(),
                    r.protocol,
                    first_r.fold,
                    first_r.protocol
                );
            }
        }
        merged.finished.push(r);
        merged.configs.push(cfg);
    }
    Ok(merged)
}

impl MergedFolds {
    /// Mean and sample standard deviation of the finished folds' accuracies.
    pub fn mean_std(&self) -> (f64, f64) {
        let accs: Vec<f64> = self.finished.iter().map(|r| r.accuracy).collect();
        mean_std(&accs)
    }
}

/// `4 (started), 5 (not started)`, or `none`.
pub fn describe_missing(missing: &[MissingFold]) -> String {
    if missing.is_empty() {
        return "none".into();
    }
    missing
        .iter()
        .map(|m| {
            format!(
                "{} ({})",
                m.fold,
                if m.started {
                    "started, not finished"
                } else {
                    "not started"
                }
            )
        })
        .collect::<Vec<_>>()
        .join(", ")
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
        assert!(mean_std(&[]).0.is_nan());
    }

    fn result(fold: usize, acc: f64, protocol: &str) -> FoldResult {
        FoldResult {
            fold,
            accuracy: acc,
            correct: (acc * 4.0) as usize,
            total: 4,
            run_dir: String::new(),
            train_s: 0.0,
            fps: 1.0,
            protocol: protocol.into(),
        }
    }

    fn store(base: &Path, fold: usize, cfg: &TrainConfig, r: Option<&FoldResult>) {
        let dir = fold_dir(base, fold);
        std::fs::create_dir_all(&dir).unwrap();
        let mut c = cfg.clone();
        c.data.fold = fold;
        std::fs::write(dir.join("config.toml"), c.to_toml()).unwrap();
        if let Some(r) = r {
            write_result(&dir, "-x", r).unwrap();
        }
    }

    /// Folds written by separate "jobs" merge; absent and unfinished ones are told apart;
    /// a fold of another config or protocol, or a corrupt result, is an error naming its file.
    #[test]
    fn merging_finished_folds_of_a_shared_folder() {
        let dir = tempfile::tempdir().unwrap();
        let base = dir.path().join("a8-image");
        let cfg = TrainConfig::default();
        store(&base, 1, &cfg, Some(&result(1, 0.75, "p")));
        store(&base, 3, &cfg, Some(&result(3, 0.25, "p")));
        store(&base, 4, &cfg, None);
        let m = merge(&base, 5, "-x", |_| Ok(())).unwrap();
        assert_eq!(
            m.finished.iter().map(|r| r.fold).collect::<Vec<_>>(),
            [1, 3]
        );
        assert_eq!(m.mean_std().0, 0.5);
        assert_eq!(
            describe_missing(&m.missing),
            "2 (not started), 4 (started, not finished), 5 (not started)"
        );

        // The caller's setting check names the file.
        let e = merge(
            &base,
            5,
            "-x",
            |_| Err("anchors (4,8,16,32), not a8".into()),
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.ends_with("a8-image/fold-1/config.toml: anchors (4,8,16,32), not a8"),
            "{e}"
        );

        // Another config in fold 4 (another learning rate).
        let mut other = cfg.clone();
        other.optim.lr *= 2.0;
        store(&base, 4, &other, Some(&result(4, 1.0, "p")));
        let e = format!("{:#}", merge(&base, 5, "-x", |_| Ok(())).unwrap_err());
        assert!(
            e.contains("fold-4/config.toml: another config than fold 1's"),
            "{e}"
        );

        // Another protocol in fold 4.
        store(&base, 4, &cfg, Some(&result(4, 1.0, "q")));
        let e = format!("{:#}", merge(&base, 5, "-x", |_| Ok(())).unwrap_err());
        assert!(
            e.contains("fold-4/fold-x.json: scored with protocol `q`, fold 1 with `p`"),
            "{e}"
        );

        // A truncated result file: file, line and column.
        std::fs::write(result_path(&fold_dir(&base, 4), "-x"), "{\"fold\": 4,\n").unwrap();
        let e = format!("{:#}", merge(&base, 5, "-x", |_| Ok(())).unwrap_err());
        assert!(e.contains("fold-4/fold-x.json:2:"), "{e}");
        assert!(e.contains("not a fold result"), "{e}");
    }

    #[test]
    fn a_re_evaluation_keeps_the_recorded_training_time() {
        let dir = tempfile::tempdir().unwrap();
        let mut r = result(2, 0.5, "p");
        r.train_s = 120.0;
        write_result(dir.path(), "", &r).unwrap();
        r.train_s = 0.0;
        r.accuracy = 0.75;
        write_result(dir.path(), "", &r).unwrap();
        let back = read_result(dir.path(), "").unwrap().unwrap();
        assert_eq!((back.train_s, back.accuracy), (120.0, 0.75));
    }
}
