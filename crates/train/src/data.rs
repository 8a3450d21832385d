//! The fold's data: training images with the paper's augmentation, test images as they are on
//! disk (the [`detector::Detector`] applies the test transform). Decoded images are cached in
//! memory (Cornell is 885 images of 0.9 MB), and so are their depth images when the run reads
//! depth (`data.input`; an `rgb` run never opens them).

use std::collections::HashMap;

use anyhow::{Context, Result};
use cornell_data::augment::{AugmentKey, Augmented, TrainAugment};
use cornell_data::depth::{InputKind, prepare_depth};
use cornell_data::{DepthImage, GraspDataset, GraspSample, ImageId};
use detector::config::TrainConfig;
use detector::fold::Fold;
use image::RgbImage;

/// One fold: which images train and test, and how training images are augmented.
pub struct FoldData {
    /// The opened dataset.
    pub dataset: GraspDataset,
    /// Training images.
    pub train: Vec<ImageId>,
    /// Test images.
    pub test: Vec<ImageId>,
    /// Training augmentation.
    pub augment: TrainAugment,
    /// Split warnings to show the user.
    pub warnings: Vec<String>,
    /// What the network reads.
    pub input: InputKind,
    cache: HashMap<ImageId, RgbImage>,
    depth_cache: HashMap<ImageId, Option<DepthImage>>,
}

impl FoldData {
    /// Opens the dataset and builds the configured fold.
    pub fn new(cfg: &TrainConfig) -> Result<Self> {
        let Fold {
            dataset,
            train,
            test,
            warnings,
        } = Fold::open(cfg)?;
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
        Ok(FoldData {
            dataset,
            train,
            test,
            augment,
            warnings,
            input: cfg.data.input,
            cache: HashMap::new(),
            depth_cache: HashMap::new(),
        })
    }

    /// The labelled sample of an id.
    pub fn sample(&self, id: ImageId) -> Result<&GraspSample> {
        Ok(self.dataset.get(id)?)
    }

    /// One augmented training copy, with its prepared depth when the run reads depth.
    pub fn train_item(&mut self, key: AugmentKey) -> Result<Augmented> {
        let s = self.dataset.get(key.image)?;
        let img = cached_image(&mut self.cache, s)?;
        let depth = cached_depth(&mut self.depth_cache, s, self.input)?
            .map(|d| prepare_depth(d, s.files.depth.as_deref().unwrap_or(&s.files.image)))
            .transpose()?;
        Ok(self
            .augment
            .apply_with_depth(key, img, depth.as_ref(), &s.positives, &s.negatives)?)
    }

    /// One test image as it is on disk, with its raw depth when the run reads depth (the
    /// [`detector::Detector`] prepares it) and its positives (original pixels).
    pub fn test_image(
        &mut self,
        id: ImageId,
    ) -> Result<(&RgbImage, Option<&DepthImage>, &[grasp_geom::GraspRect])> {
        let s = self.dataset.get(id)?;
        let img = cached_image(&mut self.cache, s)?;
        let depth = cached_depth(&mut self.depth_cache, s, self.input)?;
        Ok((img, depth, &s.positives))
    }
}

/// The raw depth of a sample for `input` (`None` for rgb), decoded on first use.
fn cached_depth<'a>(
    cache: &'a mut HashMap<ImageId, Option<DepthImage>>,
    sample: &GraspSample,
    input: InputKind,
) -> Result<Option<&'a DepthImage>> {
    Ok(match cache.entry(sample.id) {
        std::collections::hash_map::Entry::Occupied(e) => e.into_mut().as_ref(),
        std::collections::hash_map::Entry::Vacant(e) => e
            .insert(
                sample
                    .depth_for(input)
                    .with_context(|| format!("loading the depth of {}", sample.name))?,
            )
            .as_ref(),
    })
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
                .with_context(|| format!("loading {}", sample.name))?,
        ),
    })
}
