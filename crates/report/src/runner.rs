//! A trained run on its fold's test images: predictions in original pixels, the rectangle
//! metric, and the measured inference speed.

use std::time::Instant;

use anyhow::{Context, Result};
use detector::Detector;
use detector::config::TrainConfig;
use detector::fold::{Fold, open_dataset};
use r2cnn_ops::backend::threads;
use serde::Serialize;
use serde_json::json;

use crate::predictions::{ImagePredictions, PredictedGrasp, Predictions};
use crate::score::{Protocol, Scope, ScoreReport, score};

/// Inference timing over the evaluated images.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Timing {
    /// Median seconds per image (image in → grasps out: crop, resize, network, NMS).
    pub median_s: f64,
    /// Fastest image.
    pub min_s: f64,
    /// Slowest image.
    pub max_s: f64,
    /// `1 / median_s`.
    pub fps: f64,
    /// Images timed.
    pub images: usize,
    /// Untimed warm-up passes before them.
    pub warmup: usize,
    /// Compute device name.
    pub backend: String,
    /// Worker threads (RAYON_NUM_THREADS, else the available cores).
    pub threads: usize,
}

impl Timing {
    /// `inference: 12.3 fps (median 81.3 ms, min …, max …) on flex, 2 threads`.
    pub fn summary_line(&self) -> String {
        format!(
            "inference: {:.2} fps (median {:.1} ms, min {:.1} ms, max {:.1} ms over {} images after {} warm-up) on {}, {} threads",
            self.fps,
            1e3 * self.median_s,
            1e3 * self.min_s,
            1e3 * self.max_s,
            self.images,
            self.warmup,
            self.backend,
            self.threads
        )
    }
}

/// The median of a non-empty list (grasp-geom's, its one home).
pub use grasp_geom::median;

/// What evaluating a run produced.
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// The predictions (original pixels), with provenance in `meta`.
    pub predictions: Predictions,
    /// The score under the requested protocol.
    pub report: ScoreReport,
    /// The speed.
    pub timing: Timing,
    /// e.g. `fold 3 (object-wise) test`.
    pub scope: String,
}

/// Which images [`evaluate`] scores.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum EvalImages {
    /// The test images of the fold the config describes.
    #[default]
    FoldTest,
    /// Every image of the config's dataset (a dataset the run was not trained on, say).
    All,
}

/// Evaluates `detector` on the images of `config`'s dataset that `which` says: the test
/// images of the fold `config` describes (its split, fold and seed) or all of them.
/// `config` is usually the detector's own with `--fold/--split/--dataset` overrides.
/// `warmup` untimed passes run on the first image.
pub fn evaluate(
    detector: &Detector,
    config: &TrainConfig,
    which: EvalImages,
    protocol: &Protocol,
    warmup: usize,
) -> Result<Evaluation> {
    let (dataset, ids, scope) = match which {
        EvalImages::FoldTest => {
            let fold = Fold::open(config)?;
            let scope = format!(
                "fold {} ({}-wise) test",
                config.data.fold, config.data.split
            );
            (fold.dataset, fold.test, scope)
        }
        EvalImages::All => {
            let dataset = open_dataset(config)?;
            let ids = dataset.ids();
            let scope = format!("all {} images", ids.len());
            (dataset, ids, scope)
        }
    };
    let mut images = Vec::with_capacity(ids.len());
    let mut times = Vec::with_capacity(ids.len());
    for (k, id) in ids.iter().enumerate() {
        let sample = dataset.get(*id)?;
        let image = sample
            .load_image()
            .with_context(|| format!("loading {}", sample.name))?;
        // The raw depth when the network reads depth (an rgb network opens no depth file).
        let depth = sample.depth_for(detector.input())?;
        if k == 0 {
            for _ in 0..warmup {
                detector.detect_with_depth(&image, depth.as_ref())?;
            }
        }
        let t = Instant::now();
        let grasps = detector.detect_with_depth(&image, depth.as_ref())?;
        times.push(t.elapsed().as_secs_f64());
        images.push(ImagePredictions {
            id: sample.name.clone(),
            grasps: grasps
                .iter()
                .map(|g| PredictedGrasp::from_rect(&g.rect, g.score))
                .collect(),
        });
    }
    let timing = if times.is_empty() {
        Timing {
            median_s: f64::NAN,
            min_s: f64::NAN,
            max_s: f64::NAN,
            fps: f64::NAN,
            images: 0,
            warmup,
            backend: config.run.device.to_string(),
            threads: threads(),
        }
    } else {
        let m = median(&times);
        Timing {
            median_s: m,
            min_s: times.iter().copied().fold(f64::INFINITY, f64::min),
            max_s: times.iter().copied().fold(0.0, f64::max),
            fps: 1.0 / m,
            images: times.len(),
            warmup,
            backend: detector.config().run.device.to_string(),
            threads: threads(),
        }
    };
    let predictions = Predictions {
        meta: Some(json!({
            "checkpoint": detector.source().map(|p| p.display().to_string()),
            "epoch": detector.progress().map(|p| p.epoch),
            "global_step": detector.progress().map(|p| p.global_step),
            "scope": scope,
            "inclined_nms": detector.inclined_nms(),
            "test_transform": {"crop": config.data.crop, "pad": config.data.test_pad, "out_size": config.data.out_size},
            "timing": timing,
        })),
        images,
    };
    let report = score(
        &dataset,
        &Scope::Images(scope.clone(), ids),
        &predictions,
        "(the run's predictions)",
        protocol,
    )?;
    Ok(Evaluation {
        predictions,
        report,
        timing,
        scope,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_and_even_lists() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
    }
}
