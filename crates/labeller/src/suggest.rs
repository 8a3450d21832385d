//! Model-assisted labelling: a trained run's best grasps on an image, each judged against the
//! image's labels under the rectangle metric (`grasp_geom::metric`, the paper's: angle within
//! 30°, Jaccard above 0.25).

use std::collections::HashMap;
use std::path::Path;
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use cornell_data::format::Labels;
use detector::{Detector, Which};
use grasp_geom::{GraspRect, RectangleMetric};
use serde::Serialize;

use crate::store::StoredImage;

/// A trained detector that proposes grasps.
pub struct Suggester {
    detector: Detector,
    top: usize,
    source: String,
    /// Each image's detections (its best `top`), computed once: a save re-judges them
    /// against the new labels without running the network again.
    cache: Mutex<HashMap<String, Cached>>,
}

/// One image's detections and the time the network took.
#[derive(Clone)]
struct Cached {
    grasps: Vec<(GraspRect, f64)>,
    inference_ms: f64,
}

/// One proposed grasp.
#[derive(Debug, Clone, Serialize)]
pub struct Suggestion {
    /// Centre x, pixels.
    pub x: f64,
    /// Centre y.
    pub y: f64,
    /// Opening edge.
    pub w: f64,
    /// Jaw edge.
    pub h: f64,
    /// Opening-edge direction, degrees (the README's convention).
    pub angle_deg: f64,
    /// The network's confidence.
    pub score: f64,
    /// Whether it is correct against the image's positive labels (false without any).
    pub correct: bool,
    /// Its best Jaccard index against a positive label.
    pub best_jaccard: Option<f64>,
}

/// The proposals for one image, best first.
#[derive(Debug, Clone, Serialize)]
pub struct Suggestions {
    /// The image.
    pub name: String,
    /// The best `top` grasps.
    pub grasps: Vec<Suggestion>,
    /// Whether the model's top-1 grasp is correct against the labels it was judged on:
    /// the image's score under the rectangle metric (`None` with no positive label).
    pub top1_correct: Option<bool>,
    /// Time the network took on the image (when it first ran on it), ms.
    pub inference_ms: f64,
}

impl Suggester {
    /// Loads the run or checkpoint at `path` (a run's `best.ckpt` when it has one, else
    /// `last.ckpt`); `top` grasps per image.
    pub fn open(path: &Path, top: usize, device: Option<&str>) -> Result<Self> {
        if top == 0 {
            bail!("--top must be at least 1");
        }
        let detector = Detector::load(path, Which::BestOrLast, device)
            .with_context(|| format!("loading the suggestions' model from {}", path.display()))?;
        let source = detector
            .source()
            .map_or_else(|| path.display().to_string(), |p| p.display().to_string());
        Ok(Suggester {
            detector,
            top,
            source,
            cache: Mutex::new(HashMap::new()),
        })
    }

    /// The checkpoint file.
    pub fn source(&self) -> &str {
        &self.source
    }

    /// Grasps per image.
    pub fn top(&self) -> usize {
        self.top
    }

    /// The best grasps on `image`, judged against `labels`.
    pub fn suggest(&self, image: &StoredImage, labels: &Labels) -> Result<Suggestions> {
        let cached = self
            .cache
            .lock()
            .expect("no panic holds it")
            .get(&image.name)
            .cloned();
        let cached = match cached {
            Some(c) => c,
            None => {
                let c = self.detect(image)?;
                self.cache
                    .lock()
                    .expect("no panic holds it")
                    .insert(image.name.clone(), c.clone());
                c
            }
        };
        let grasps: Vec<Suggestion> = cached
            .grasps
            .iter()
            .map(|(r, score)| judged(r, *score, &labels.positives))
            .collect();
        let top1_correct =
            (!labels.positives.is_empty()).then(|| grasps.first().is_some_and(|g| g.correct));
        Ok(Suggestions {
            name: image.name.clone(),
            grasps,
            top1_correct,
            inference_ms: cached.inference_ms,
        })
    }

    /// Runs the network on one image.
    fn detect(&self, image: &StoredImage) -> Result<Cached> {
        let rgb = image::open(&image.files.image)
            .with_context(|| format!("reading {}", image.files.image.display()))?
            .to_rgb8();
        let depth = if self.detector.input().uses_depth() {
            let path = image.files.depth.as_ref().with_context(|| {
                format!(
                    "the model reads depth ({}) and {} has no depth file",
                    self.detector.input().name(),
                    image.name
                )
            })?;
            Some(cornell_data::load_depth(path)?)
        } else {
            None
        };
        let start = Instant::now();
        let grasps = self.detector.detect_with_depth(&rgb, depth.as_ref())?;
        let inference_ms = start.elapsed().as_secs_f64() * 1e3;
        Ok(Cached {
            grasps: grasps
                .iter()
                .take(self.top)
                .map(|g| (g.rect, g.score))
                .collect(),
            inference_ms,
        })
    }
}

/// A grasp with its verdict against `truth`.
pub fn judged(rect: &GraspRect, score: f64, truth: &[GraspRect]) -> Suggestion {
    let m = RectangleMetric::default().match_prediction(rect, truth);
    Suggestion {
        x: rect.cx,
        y: rect.cy,
        w: rect.w,
        h: rect.h,
        angle_deg: rect.angle.degrees(),
        score,
        correct: m.is_some_and(|m| m.correct),
        best_jaccard: m.map(|m| m.jaccard),
    }
}
