//! Reviewing a run's predictions against the labels (`cornell-data label --predictions FILE`):
//! per image, whether its top-1 grasp is correct under the rectangle metric, the rank of the
//! first correct one among its five best (as `eval score` reports it), sorted worst first.
//! The labels are read at each request, so a label fixed on the page re-judges at once.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use report::predictions::Predictions;
use report::score::TOP_K;
use serde::Serialize;

use crate::store::{LabelStore, SaveError};
use crate::suggest::{Suggestion, judged};

/// A predictions file under review.
pub struct Review {
    predictions: BTreeMap<String, Vec<report::predictions::PredictedGrasp>>,
    path: PathBuf,
}

/// One image's verdict.
#[derive(Debug, Clone, Serialize)]
pub struct ReviewedImage {
    /// The image.
    pub name: String,
    /// Whether the top-1 grasp is correct (false without predictions or positive labels).
    pub correct: bool,
    /// The 1-based rank of the first correct grasp among the five best, if any.
    pub correct_rank: Option<usize>,
    /// The top-1's best Jaccard index against a positive label.
    pub best_jaccard: Option<f64>,
    /// Why the image could not be judged: `no predictions`, `no grasps`, `no positive labels`.
    pub missing: Option<String>,
    /// Its five best predicted grasps, best first, each judged.
    pub grasps: Vec<Suggestion>,
}

/// The review of every image of the dataset.
#[derive(Debug, Clone, Serialize)]
pub struct ReviewReport {
    /// The predictions file.
    pub predictions: String,
    /// Images whose top-1 is correct.
    pub correct: usize,
    /// Images judged (every image of the dataset).
    pub total: usize,
    /// Ids in the predictions file that are not in the dataset.
    pub unknown_ids: Vec<String>,
    /// Worst first: not judged, then incorrect by rising Jaccard, then correct by rising
    /// Jaccard.
    pub images: Vec<ReviewedImage>,
}

impl Review {
    /// Reads a predictions file (`eval run`'s `predictions.json`, any program's).
    pub fn open(path: &Path) -> Result<Self> {
        let p = Predictions::read(path)
            .with_context(|| format!("reading the predictions {}", path.display()))?;
        let predictions = p.images.into_iter().map(|i| (i.id, i.grasps)).collect();
        Ok(Review {
            predictions,
            path: path.to_path_buf(),
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Judges every image of `store` against its labels on disk now.
    pub fn report(&self, store: &LabelStore) -> Result<ReviewReport, SaveError> {
        let k = *TOP_K.last().expect("top-k values");
        let mut images = Vec::with_capacity(store.images().len());
        for image in store.images() {
            let labels = store.load(&image.name)?.labels;
            let predicted = self.predictions.get(&image.name);
            let grasps: Vec<Suggestion> = match predicted {
                Some(g) => Predictions::ranked(g)
                    .into_iter()
                    .take(k)
                    .filter_map(|g| {
                        g.rect()
                            .ok()
                            .map(|r| judged(&r, g.score, &labels.positives))
                    })
                    .collect(),
                None => Vec::new(),
            };
            let missing = if predicted.is_none() {
                Some("no predictions".to_string())
            } else if grasps.is_empty() {
                Some("no grasps".to_string())
            } else if labels.positives.is_empty() {
                Some("no positive labels".to_string())
            } else {
                None
            };
            images.push(ReviewedImage {
                name: image.name.clone(),
                correct: grasps.first().is_some_and(|g| g.correct),
                correct_rank: grasps.iter().position(|g| g.correct).map(|i| i + 1),
                best_jaccard: grasps.first().and_then(|g| g.best_jaccard),
                missing,
                grasps,
            });
        }
        images.sort_by(|a, b| {
            let key = |r: &ReviewedImage| (r.missing.is_none(), r.correct);
            key(a)
                .cmp(&key(b))
                .then(
                    a.best_jaccard
                        .unwrap_or(-1.0)
                        .total_cmp(&b.best_jaccard.unwrap_or(-1.0)),
                )
                .then_with(|| a.name.cmp(&b.name))
        });
        let unknown_ids = self
            .predictions
            .keys()
            .filter(|id| store.image(id).is_err())
            .cloned()
            .collect();
        Ok(ReviewReport {
            predictions: self.path.display().to_string(),
            correct: images.iter().filter(|i| i.correct).count(),
            total: images.len(),
            unknown_ids,
            images,
        })
    }
}
