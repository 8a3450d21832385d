//! The fold's data: training images with the paper's augmentation, test images with the
//! centre crop. Decoded images are cached in memory (Cornell is 885 images of 0.9 MB).

use std::collections::HashMap;
use std::path::PathBuf;

use anyhow::{Context, Result};
use cornell_data::augment::{AugmentKey, Augmented, TestTransform, TrainAugment};
use cornell_data::split::{Folds, SplitConfig};
use cornell_data::{CornellDataset, GraspSample, ImageId, OpenOptions, embedded_dataset_dir};
use image::RgbImage;

use crate::config::TrainConfig;

/// Resolves `data.dataset` ("" = the embedded `data/cornell-synth`).
pub fn dataset_dir(configured: &str) -> PathBuf {
    if configured.is_empty() {
        embedded_dataset_dir()
    } else {
        PathBuf::from(configured)
    }
}

/// One fold: which images train and test, and how they are transformed.
pub struct FoldData {
    /// The opened dataset.
    pub dataset: CornellDataset,
    /// Training images.
    pub train: Vec<ImageId>,
    /// Test images.
    pub test: Vec<ImageId>,
    /// Training augmentation.
    pub augment: TrainAugment,
    /// Test transform.
    pub test_transform: TestTransform,
    /// Split warnings to show the user.
    pub warnings: Vec<String>,
    cache: HashMap<ImageId, RgbImage>,
}

impl FoldData {
    /// Opens the dataset and builds the configured fold.
    pub fn new(cfg: &TrainConfig) -> Result<Self> {
        let dir = dataset_dir(&cfg.data.dataset);
        let dataset = CornellDataset::open(
            &dir,
            &OpenOptions {
                min_image_size: cfg.data.crop,
                z_file: None,
            },
        )?;
        let split = SplitConfig {
            kind: cfg.data.split.parse()?,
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
        let augment = TrainAugment {
            crop: cfg.data.crop,
            pad: cfg.data.pad,
            max_shift: cfg.data.max_shift,
            rotate: cfg.data.rotate,
            out_size: cfg.data.out_size,
            copies: cfg.data.copies,
            fill: [0, 0, 0],
            resample_each_epoch: cfg.data.resample_each_epoch,
        };
        let test_transform = TestTransform {
            crop: cfg.data.crop,
            pad: cfg.data.test_pad,
            out_size: cfg.data.out_size,
            fill: [0, 0, 0],
        };
        Ok(FoldData {
            dataset,
            train,
            test,
            augment,
            test_transform,
            warnings: folds.warnings().to_vec(),
            cache: HashMap::new(),
        })
    }

    /// The labelled sample of an id.
    pub fn sample(&self, id: ImageId) -> Result<&GraspSample> {
        Ok(self.dataset.get(id)?)
    }

    /// One augmented training copy.
    pub fn train_item(&mut self, key: AugmentKey) -> Result<Augmented> {
        let s = self.dataset.get(key.image)?;
        let img = cached_image(&mut self.cache, s)?;
        Ok(self.augment.apply(key, img, &s.positives, &s.negatives)?)
    }

    /// One test image as it is on disk, with its positives (original pixels).
    pub fn test_image(&mut self, id: ImageId) -> Result<(&RgbImage, &[grasp_geom::GraspRect])> {
        let s = self.dataset.get(id)?;
        let img = cached_image(&mut self.cache, s)?;
        Ok((img, &s.positives))
    }
}

/// The decoded image of a sample, decoding it on first use. A free function over the cache
/// alone, so callers can hold the sample (borrowed from the dataset) at the same time.
fn cached_image<'a>(
    cache: &'a mut HashMap<ImageId, RgbImage>,
    sample: &GraspSample,
) -> Result<&'a RgbImage> {
    Ok(match cache.entry(sample.id) {
        std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
        std::collections::hash_map::Entry::Vacant(e) => e.insert(
            sample
                .load_image()
                .with_context(|| format!("loading {}", sample.id))?,
        ),
    })
}
