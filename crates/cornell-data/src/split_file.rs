//! Split files: the fold of every image, written once and read back, so that a number can be
//! reproduced on exactly the images it was measured on (`cornell-data split --write FILE`;
//! `data.splits` / `--splits FILE` in `train` and `eval`).
//!
//! A JSON object:
//!
//! ```json
//! {"r2grasp_splits": 1, "method": "object", "seed": 0, "num_folds": 5,
//!  "dataset": {"format": "cornell", "images": 885},
//!  "folds": {"pcd0100": 3, "pcd0101": 3, "pcd0102": 1}}
//! ```
//!
//! `folds` maps every image's name (its [`crate::GraspSample::name`]) to its fold, 1 to
//! `num_folds`. `method` and `seed` say how the folds were made (`image` or `object`, as
//! [`crate::split`] makes them; a file from elsewhere may name its own); `dataset` is a note
//! for people. Reading it against a dataset refuses an image of the dataset that the file
//! does not list and a name the dataset does not have (a file of another dataset), naming
//! the image.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{DataError, Result};
use crate::split::{Folds, SplitConfig, SplitKind};
use crate::{GraspDataset, ImageId};

/// The largest split file read (885 Cornell images take 20 kB).
pub const MAX_BYTES: u64 = 64 << 20;

/// A note on the dataset a split file was written for.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetNote {
    /// Its format's name.
    pub format: String,
    /// Its number of images.
    pub images: usize,
}

/// The contents of a split file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SplitFile {
    /// The format version, [`SplitFile::VERSION`].
    pub r2grasp_splits: u32,
    /// How the folds were made: `image`, `object`, or another method's name.
    pub method: String,
    /// The shuffle seed, when the method has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// The number of folds.
    pub num_folds: usize,
    /// The dataset it was written for.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dataset: Option<DatasetNote>,
    /// Image name → fold (1-based).
    pub folds: BTreeMap<String, usize>,
}

impl SplitFile {
    /// The version this build writes and reads.
    pub const VERSION: u32 = 1;

    /// The split file of `folds` over `dataset`.
    pub fn of(dataset: &GraspDataset, folds: &Folds) -> SplitFile {
        let config = folds.config();
        SplitFile {
            r2grasp_splits: Self::VERSION,
            method: config.kind.to_string(),
            seed: Some(config.seed),
            num_folds: config.num_folds,
            dataset: Some(DatasetNote {
                format: dataset.format().name().to_string(),
                images: dataset.samples().len(),
            }),
            folds: dataset
                .samples()
                .iter()
                .filter_map(|s| folds.fold_of(s.id).map(|f| (s.name.clone(), f)))
                .collect(),
        }
    }

    /// The file's JSON: one image per line.
    pub fn to_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self).expect("plain data");
        s.push('\n');
        s
    }

    /// Writes the file (a temporary file beside it, renamed into place).
    pub fn write(&self, path: &Path) -> Result<()> {
        let name = path
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
        let tmp = path.with_file_name(format!(".{name}.tmp{}", std::process::id()));
        std::fs::write(&tmp, self.to_json()).map_err(DataError::io(&tmp))?;
        std::fs::rename(&tmp, path).map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            DataError::Io {
                path: path.to_path_buf(),
                source: e,
            }
        })
    }

    /// Reads and checks a split file: its version, at least 2 folds, every fold number in
    /// range and every fold holding an image.
    pub fn read(path: &Path) -> Result<SplitFile> {
        let size = std::fs::metadata(path).map_err(DataError::io(path))?.len();
        if size > MAX_BYTES {
            return Err(DataError::Split(format!(
                "{}: {size} bytes, more than the {MAX_BYTES} a split file may have",
                path.display()
            )));
        }
        let text = std::fs::read_to_string(path).map_err(DataError::io(path))?;
        Self::parse(&text, path)
    }

    /// [`SplitFile::read`] from text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<SplitFile> {
        let file: SplitFile = serde_json::from_str(text).map_err(|e| DataError::LabelLine {
            path: path.to_path_buf(),
            line: e.line(),
            message: format!("not a split file: {e}"),
        })?;
        let bad = |m: String| DataError::Split(format!("{}: {m}", path.display()));
        if file.r2grasp_splits != Self::VERSION {
            return Err(bad(format!(
                "split file version {}, this build reads version {}",
                file.r2grasp_splits,
                Self::VERSION
            )));
        }
        if file.num_folds < 2 {
            return Err(bad(format!("num_folds is {}; at least 2", file.num_folds)));
        }
        if let Some((name, fold)) = file
            .folds
            .iter()
            .find(|&(_, &f)| f == 0 || f > file.num_folds)
        {
            return Err(bad(format!(
                "image {name} is in fold {fold}; folds are 1 to {}",
                file.num_folds
            )));
        }
        let mut sizes = vec![0usize; file.num_folds];
        for &f in file.folds.values() {
            sizes[f - 1] += 1;
        }
        if let Some(empty) = sizes.iter().position(|&n| n == 0) {
            return Err(bad(format!("fold {} holds no image", empty + 1)));
        }
        Ok(file)
    }

    /// The folds of `dataset` this file gives: every image of the dataset must be listed, and
    /// every listed name must be an image of the dataset. `path` names the file in errors.
    pub fn folds(&self, dataset: &GraspDataset, path: &Path) -> Result<Folds> {
        let bad = |m: String| DataError::Split(format!("{}: {m}", path.display()));
        let mut fold_of: BTreeMap<ImageId, usize> = BTreeMap::new();
        for (name, &fold) in &self.folds {
            let id = dataset.find(name).map_err(|_| {
                bad(format!(
                    "image {name} is not in the dataset {} (a split file of another dataset?)",
                    dataset.root().display()
                ))
            })?;
            if fold_of.insert(id, fold - 1).is_some() {
                return Err(bad(format!("image {name} is listed twice")));
            }
        }
        if let Some(missing) = dataset
            .samples()
            .iter()
            .find(|s| !fold_of.contains_key(&s.id))
        {
            return Err(bad(format!(
                "image {} of the dataset is in no fold ({} of {} images listed)",
                missing.name,
                fold_of.len(),
                dataset.samples().len()
            )));
        }
        let config = SplitConfig {
            kind: self.method.parse().unwrap_or(SplitKind::Image),
            num_folds: self.num_folds,
            seed: self.seed.unwrap_or(0),
        };
        Folds::from_assignment(config, fold_of)
    }
}
