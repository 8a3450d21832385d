//! Which images a config trains and tests on: the dataset it names, split into its folds.
//! Training adds augmentation on top ([`train::data`]); evaluation scores the test images.
//!
//! [`train::data`]: ../../train/data/index.html

use std::path::{Path, PathBuf};

use anyhow::Result;
use cornell_data::split::{Folds, SplitConfig};
use cornell_data::split_file::SplitFile;
use cornell_data::{GraspDataset, ImageId, OpenOptions, embedded_dataset_dir};

use crate::config::TrainConfig;

/// Resolves `data.dataset` ("" = the embedded `data/cornell-synth`).
pub fn dataset_dir(configured: &str) -> PathBuf {
    if configured.is_empty() {
        embedded_dataset_dir()
    } else {
        PathBuf::from(configured)
    }
}

/// Opens `data.dataset` in `data.format` (detected by default; images smaller than the crop,
/// `data.crop`, are refused by name).
pub fn open_dataset(cfg: &TrainConfig) -> Result<GraspDataset> {
    Ok(GraspDataset::open(
        &dataset_dir(&cfg.data.dataset),
        &OpenOptions {
            min_image_size: cfg.data.crop,
            z_file: None,
            format: cfg.data.format,
            unlabelled: false,
        },
    )?)
}

/// One fold of the configured dataset: which images train and which test.
pub struct Fold {
    /// The opened dataset.
    pub dataset: GraspDataset,
    /// Training images (at most `data.max_train_images` when that is set).
    pub train: Vec<ImageId>,
    /// Test images (at most `data.max_test_images` when that is set).
    pub test: Vec<ImageId>,
    /// Split warnings to show the user.
    pub warnings: Vec<String>,
}

impl Fold {
    /// Opens the dataset ([`open_dataset`]) and builds the configured split — the split file
    /// `data.splits`, or else the folds of `data.split`, `data.num_folds` and `run.seed` — and
    /// fold (`data.fold`).
    pub fn open(cfg: &TrainConfig) -> Result<Self> {
        let dataset = open_dataset(cfg)?;
        let mut warnings = Vec::new();
        let folds = if cfg.data.splits.is_empty() {
            let split = SplitConfig {
                kind: cfg.data.split,
                num_folds: cfg.data.num_folds,
                seed: cfg.run.seed,
            };
            Folds::new(&dataset.ids(), dataset.objects(), split)?
        } else {
            let path = Path::new(&cfg.data.splits);
            let file = SplitFile::read(path)?;
            if file.method != cfg.data.split.to_string() {
                warnings.push(format!(
                    "data.split = \"{}\", but the split file {} was made {}-wise: its folds are used",
                    cfg.data.split,
                    path.display(),
                    file.method
                ));
            }
            file.folds(&dataset, path)?
        };
        let mut train = folds.train_ids(cfg.data.fold)?;
        let mut test = folds.test_ids(cfg.data.fold)?;
        if cfg.data.max_train_images > 0 {
            train.truncate(cfg.data.max_train_images);
        }
        if cfg.data.max_test_images > 0 {
            test.truncate(cfg.data.max_test_images);
        }
        warnings.extend(folds.warnings().iter().cloned());
        warnings.extend(crop_warning(&dataset, cfg.data.crop));
        Ok(Fold {
            dataset,
            train,
            test,
            warnings,
        })
    }
}

/// The format's warning when `data.crop` suits its images badly ([`cornell_data::Format::crop_warning`]:
/// Jacquard's, for a crop of less than half its side), given the smallest image side.
fn crop_warning(dataset: &GraspDataset, crop: u32) -> Option<String> {
    let side = dataset
        .samples()
        .iter()
        .map(|s| s.width.min(s.height))
        .min()?;
    dataset.format().crop_warning(crop, side)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Cornell's crop on Jacquard-sized images is warned about; a crop near the image's side,
    /// or any crop on Cornell data, is not.
    #[test]
    fn a_cornell_crop_on_jacquard_images_is_warned_about() {
        let dir = tempfile::tempdir().unwrap();
        cornell_data::synth::write_jacquard_dataset(
            &cornell_data::synth::SynthConfig {
                images: 4,
                seed: 0,
                poses_per_object: 1,
            },
            700,
            dir.path(),
        )
        .unwrap();
        let open = |crop: u32| {
            TrainConfig::default()
                .set(&format!(
                    "data.dataset={:?}",
                    dir.path().display().to_string()
                ))
                .unwrap()
                .set(&format!("data.crop={crop}"))
                .unwrap()
                .set("data.num_folds=2")
                .unwrap()
        };
        let fold = Fold::open(&open(320)).unwrap();
        assert_eq!(fold.warnings.len(), 1, "{:?}", fold.warnings);
        assert!(
            fold.warnings[0]
                .starts_with("data.crop = 320 keeps the centre 320 px of 700 px Jacquard images"),
            "{:?}",
            fold.warnings
        );
        assert!(Fold::open(&open(700)).unwrap().warnings.is_empty());
        let cornell = TrainConfig::default().set("data.crop=100").unwrap();
        assert!(Fold::open(&cornell).unwrap().warnings.is_empty());
    }

    /// `data.splits` gives exactly the split file's folds (here an object-wise file under an
    /// image-wise config: the file wins, with a warning), and a file of another dataset is
    /// refused naming an image.
    #[test]
    fn a_split_file_gives_the_folds() {
        let t = tempfile::tempdir().unwrap();
        let file = t.path().join("splits.json");
        let ds = open_dataset(&TrainConfig::default()).unwrap();
        let made = Folds::new(
            &ds.ids(),
            ds.objects(),
            SplitConfig {
                kind: cornell_data::split::SplitKind::Object,
                num_folds: 4,
                seed: 9,
            },
        )
        .unwrap();
        SplitFile::of(&ds, &made).write(&file).unwrap();
        let cfg = TrainConfig::default()
            .set(&format!("data.splits={:?}", file.display().to_string()))
            .unwrap()
            .set("data.fold=4")
            .unwrap();
        let fold = Fold::open(&cfg).unwrap();
        assert_eq!(fold.test, made.test_ids(4).unwrap());
        assert_eq!(fold.train, made.train_ids(4).unwrap());
        assert!(
            fold.warnings
                .iter()
                .any(|w| w.contains("was made object-wise: its folds are used")),
            "{:?}",
            fold.warnings
        );
        let mut other = SplitFile::of(&ds, &made);
        other.folds.insert("pcd0990".into(), 1);
        other.write(&file).unwrap();
        let e = format!("{:#}", Fold::open(&cfg).err().unwrap());
        assert!(e.contains("image pcd0990 is not in the dataset"), "{e}");
    }
}
