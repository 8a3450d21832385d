//! Five-fold cross validation, image-wise and object-wise (paper section 4.1).
//!
//! **Folds are numbered 1 to k** (k = 5 by default); anything else is an error.
//!
//! - Image-wise: the sorted image ids are shuffled with the seed (Fisher–Yates over
//!   [`SplitMix64`]); fold `f` is positions `[(f−1)·n/k, f·n/k)` of the shuffled list.
//! - Object-wise: the sorted object ids from z.txt are shuffled with the seed; each object in
//!   turn goes, with all its images, to the fold that has the fewest images so far (ties: the
//!   lowest fold number), so folds stay balanced in images although objects have different
//!   numbers of images.
//! - Object-wise without z.txt: contiguous folds over the sorted image list (the same object's
//!   images are adjacent in Cornell), with a warning in [`Folds::warnings`]; the seed is
//!   unused then.
//!
//! The same ids, objects, k and seed give the same folds on every machine.

use std::collections::BTreeMap;
use std::fmt;
use std::str::FromStr;

use crate::ImageId;
use crate::error::{DataError, Result};
use crate::rng::SplitMix64;
use crate::z_file::ObjectMap;

/// How images are grouped into folds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SplitKind {
    /// Images at random: tests new positions and orientations of seen objects.
    Image,
    /// Whole objects: tests novel objects.
    Object,
}

impl FromStr for SplitKind {
    type Err = DataError;

    fn from_str(s: &str) -> Result<Self> {
        match s {
            "image" | "image-wise" => Ok(SplitKind::Image),
            "object" | "object-wise" => Ok(SplitKind::Object),
            other => Err(DataError::Split(format!(
                "unknown split `{other}`: expected `image` or `object`"
            ))),
        }
    }
}

impl fmt::Display for SplitKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            SplitKind::Image => "image",
            SplitKind::Object => "object",
        })
    }
}

/// Split settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SplitConfig {
    /// Image-wise or object-wise.
    pub kind: SplitKind,
    /// Number of folds (the paper: 5).
    pub num_folds: usize,
    /// Shuffle seed.
    pub seed: u64,
}

impl Default for SplitConfig {
    fn default() -> Self {
        SplitConfig {
            kind: SplitKind::Image,
            num_folds: 5,
            seed: 0,
        }
    }
}

/// A cross-validation split: every image assigned to one fold.
#[derive(Debug, Clone, PartialEq)]
pub struct Folds {
    config: SplitConfig,
    /// 0-based fold index per image.
    fold_of: BTreeMap<ImageId, usize>,
    warnings: Vec<String>,
}

impl Folds {
    /// Assigns `ids` to folds. `objects` is required for a true object-wise split; without it
    /// object-wise falls back to contiguous folds (with a warning).
    pub fn new(ids: &[ImageId], objects: Option<&ObjectMap>, config: SplitConfig) -> Result<Folds> {
        let k = config.num_folds;
        if k < 2 {
            return Err(DataError::Split(format!("need at least 2 folds, got {k}")));
        }
        let mut sorted = ids.to_vec();
        sorted.sort_unstable();
        sorted.dedup();
        if sorted.len() < k {
            return Err(DataError::Split(format!(
                "{} images cannot make {k} folds",
                sorted.len()
            )));
        }
        let mut warnings = Vec::new();
        let contiguous = |list: &[ImageId]| -> BTreeMap<ImageId, usize> {
            let n = list.len();
            (0..k)
                .flat_map(|f| {
                    list[f * n / k..(f + 1) * n / k]
                        .iter()
                        .map(move |&id| (id, f))
                })
                .collect()
        };
        let fold_of = match (config.kind, objects) {
            (SplitKind::Image, _) => {
                let mut shuffled = sorted.clone();
                SplitMix64::new(config.seed).shuffle(&mut shuffled);
                contiguous(&shuffled)
            }
            (SplitKind::Object, Some(map)) => {
                let mut by_object: BTreeMap<u32, Vec<ImageId>> = BTreeMap::new();
                for &id in &sorted {
                    let obj = map.object_of(id).ok_or_else(|| {
                        DataError::Split(format!(
                            "object-wise split: image {id} is not listed in z.txt"
                        ))
                    })?;
                    by_object.entry(obj).or_default().push(id);
                }
                if by_object.len() < k {
                    return Err(DataError::Split(format!(
                        "object-wise split: {} objects cannot make {k} folds",
                        by_object.len()
                    )));
                }
                let mut objs: Vec<u32> = by_object.keys().copied().collect();
                SplitMix64::new(config.seed).shuffle(&mut objs);
                let mut load = vec![0usize; k];
                let mut out = BTreeMap::new();
                for obj in objs {
                    let f = (0..k).min_by_key(|&f| (load[f], f)).expect("k >= 2");
                    for &id in &by_object[&obj] {
                        out.insert(id, f);
                    }
                    load[f] += by_object[&obj].len();
                }
                out
            }
            (SplitKind::Object, None) => {
                warnings.push(
                    "no z.txt: object-wise folds are approximated by contiguous folds over the sorted image \
                     list (images of one object are adjacent in Cornell); pass --z FILE for true object-wise folds"
                        .to_string(),
                );
                contiguous(&sorted)
            }
        };
        Ok(Folds {
            config,
            fold_of,
            warnings,
        })
    }

    /// Folds given image by image (a split file, [`crate::split_file`]): `fold_of` maps each
    /// image to its 0-based fold, below `config.num_folds`; every fold must hold an image.
    pub fn from_assignment(
        config: SplitConfig,
        fold_of: BTreeMap<ImageId, usize>,
    ) -> Result<Folds> {
        let k = config.num_folds;
        if k < 2 {
            return Err(DataError::Split(format!("need at least 2 folds, got {k}")));
        }
        let mut sizes = vec![0usize; k];
        for (id, &f) in &fold_of {
            if f >= k {
                return Err(DataError::Split(format!(
                    "image {id} is in fold {}; folds are 1 to {k}",
                    f + 1
                )));
            }
            sizes[f] += 1;
        }
        if let Some(empty) = sizes.iter().position(|&n| n == 0) {
            return Err(DataError::Split(format!(
                "fold {} holds no image",
                empty + 1
            )));
        }
        Ok(Folds {
            config,
            fold_of,
            warnings: Vec::new(),
        })
    }

    /// The settings this split was made with.
    pub fn config(&self) -> SplitConfig {
        self.config
    }

    /// Warnings to show the user (e.g. the object-wise fallback).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// Checks a 1-based fold number and returns its 0-based index.
    fn index(&self, fold: usize) -> Result<usize> {
        let k = self.config.num_folds;
        if fold == 0 || fold > k {
            return Err(DataError::Split(format!(
                "fold {fold} is out of range: folds are numbered 1 to {k}"
            )));
        }
        Ok(fold - 1)
    }

    /// The images of fold `fold` (1-based): the test set of that fold, sorted.
    pub fn test_ids(&self, fold: usize) -> Result<Vec<ImageId>> {
        let f = self.index(fold)?;
        Ok(self
            .fold_of
            .iter()
            .filter(|&(_, &g)| g == f)
            .map(|(&id, _)| id)
            .collect())
    }

    /// All images not in fold `fold` (1-based): the training set of that fold, sorted.
    pub fn train_ids(&self, fold: usize) -> Result<Vec<ImageId>> {
        let f = self.index(fold)?;
        Ok(self
            .fold_of
            .iter()
            .filter(|&(_, &g)| g != f)
            .map(|(&id, _)| id)
            .collect())
    }

    /// The 1-based fold of an image.
    pub fn fold_of(&self, id: ImageId) -> Option<usize> {
        self.fold_of.get(&id).map(|f| f + 1)
    }

    /// Number of images per fold, fold 1 first.
    pub fn fold_sizes(&self) -> Vec<usize> {
        let mut sizes = vec![0; self.config.num_folds];
        for &f in self.fold_of.values() {
            sizes[f] += 1;
        }
        sizes
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::z_file::ObjectInfo;

    fn ids(n: u32) -> Vec<ImageId> {
        (100..100 + n).map(ImageId).collect()
    }

    fn objects(ids: &[ImageId], per_object: usize) -> ObjectMap {
        let mut m = ObjectMap::default();
        for (i, &id) in ids.iter().enumerate() {
            let info = ObjectInfo {
                object: (i / per_object) as u32,
                description: "x".into(),
                background: 0,
            };
            m.by_image.insert(id, info);
        }
        m
    }

    fn cfg(kind: SplitKind, seed: u64) -> SplitConfig {
        SplitConfig {
            kind,
            num_folds: 5,
            seed,
        }
    }

    #[test]
    fn image_wise_partitions_and_is_seeded() {
        let all = ids(53);
        let a = Folds::new(&all, None, cfg(SplitKind::Image, 1)).unwrap();
        // 53 = 10 + 11 + 10 + 11 + 11 by the floor(f·n/k) boundaries 0, 10, 21, 31, 42, 53.
        assert_eq!(a.fold_sizes(), vec![10, 11, 10, 11, 11]);
        let mut union: Vec<ImageId> = (1..=5).flat_map(|f| a.test_ids(f).unwrap()).collect();
        union.sort();
        assert_eq!(union, all);
        for f in 1..=5 {
            let (tr, te) = (a.train_ids(f).unwrap(), a.test_ids(f).unwrap());
            assert_eq!(tr.len() + te.len(), 53);
            assert!(te.iter().all(|id| !tr.contains(id)));
        }
        assert_eq!(a, Folds::new(&all, None, cfg(SplitKind::Image, 1)).unwrap());
        assert_ne!(
            a.test_ids(1).unwrap(),
            Folds::new(&all, None, cfg(SplitKind::Image, 2))
                .unwrap()
                .test_ids(1)
                .unwrap()
        );
        // Shuffled: fold 1 is not simply the first ten ids.
        assert_ne!(a.test_ids(1).unwrap(), all[..10].to_vec());
    }

    #[test]
    fn object_wise_keeps_objects_together_and_balances_images() {
        let all = ids(60);
        let map = objects(&all, 4); // 15 objects of 4 images
        let folds = Folds::new(&all, Some(&map), cfg(SplitKind::Object, 3)).unwrap();
        assert!(folds.warnings().is_empty());
        assert_eq!(folds.fold_sizes(), vec![12; 5]);
        for &id in &all {
            let obj = map.object_of(id).unwrap();
            let same: Vec<_> = all
                .iter()
                .filter(|&&o| map.object_of(o) == Some(obj))
                .collect();
            assert!(same.iter().all(|&&o| folds.fold_of(o) == folds.fold_of(id)));
        }
        // Shuffled: object 0 (the first four ids) does not land in fold 1 for every seed.
        let firsts: Vec<usize> = (0..8)
            .map(|s| {
                Folds::new(&all, Some(&map), cfg(SplitKind::Object, s))
                    .unwrap()
                    .fold_of(ImageId(100))
                    .unwrap()
            })
            .collect();
        assert!(firsts.iter().any(|&f| f != firsts[0]), "{firsts:?}");
    }

    #[test]
    fn object_wise_without_z_falls_back_to_contiguous_with_warning() {
        let all = ids(10);
        let folds = Folds::new(&all, None, cfg(SplitKind::Object, 9)).unwrap();
        assert_eq!(folds.warnings().len(), 1);
        assert_eq!(folds.test_ids(1).unwrap(), vec![ImageId(100), ImageId(101)]);
        assert_eq!(folds.test_ids(5).unwrap(), vec![ImageId(108), ImageId(109)]);
    }

    #[test]
    fn bad_settings_are_clear_errors() {
        let all = ids(10);
        let folds = Folds::new(&all, None, cfg(SplitKind::Image, 0)).unwrap();
        assert_eq!(
            folds.test_ids(0).unwrap_err().to_string(),
            "fold 0 is out of range: folds are numbered 1 to 5"
        );
        assert!(folds.train_ids(6).is_err());
        assert!(Folds::new(&ids(3), None, cfg(SplitKind::Image, 0)).is_err());
        let map = objects(&all, 5); // 2 objects
        assert!(
            Folds::new(&all, Some(&map), cfg(SplitKind::Object, 0))
                .unwrap_err()
                .to_string()
                .contains("2 objects")
        );
        let partial = objects(&all[..5], 1);
        assert!(
            Folds::new(&all, Some(&partial), cfg(SplitKind::Object, 0))
                .unwrap_err()
                .to_string()
                .contains("pcd0105 is not listed")
        );
        assert_eq!(
            "diagonal".parse::<SplitKind>().unwrap_err().to_string(),
            "unknown split `diagonal`: expected `image` or `object`"
        );
    }
}
