//! Which images a config trains and tests on: the dataset it names, split into its folds.
//! Training adds augmentation on top ([`train::data`]); evaluation scores the test images.
//!
//! [`train::data`]: ../../train/data/index.html

use std::path::PathBuf;

use anyhow::Result;
use cornell_data::split::{Folds, SplitConfig};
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
    /// Opens the dataset ([`open_dataset`]) and builds the configured split (`data.split`,
    /// `data.num_folds`, `run.seed`) and fold (`data.fold`).
    pub fn open(cfg: &TrainConfig) -> Result<Self> {
        let dataset = open_dataset(cfg)?;
        let split = SplitConfig {
            kind: cfg.data.split,
            num_folds: cfg.data.num_folds,
            seed: cfg.run.seed,
        };
        let folds = Folds::new(&dataset.ids(), dataset.objects(), split)?;
        let mut train = folds.train_ids(cfg.data.fold)?;
        let mut test = folds.test_ids(cfg.data.fold)?;
        if cfg.data.max_train_images > 0 {
            train.truncate(cfg.data.max_train_images);
        }
        if cfg.data.max_test_images > 0 {
            test.truncate(cfg.data.max_test_images);
        }
        Ok(Fold {
            dataset,
            train,
            test,
            warnings: folds.warnings().to_vec(),
        })
    }
}
