//! Inference on original images: the test transform (centre crop, resize), the network, and
//! the grasps mapped back to ORIGINAL image pixels. Validation during training and the eval
//! crate's `run` / `detect` use this one path.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use burn::prelude::*;
use cornell_data::augment::TestTransform;
use grasp_geom::{AxisBox, Point, Similarity};
use image::RgbImage;
use r2cnn_model::input::images_to_tensor;
use r2cnn_model::{Grasp, R2cnn, backend};

use crate::checkpoint::{Checkpoint, Progress};
use crate::config::TrainConfig;
use crate::run::{init_model, load_model_bytes};

/// A network ready for inference with the test transform of its config.
pub struct Predictor {
    /// The network (no autodiff).
    pub model: R2cnn,
    /// The config it was trained with.
    pub config: TrainConfig,
    /// Where its weights came from.
    pub source: PathBuf,
    /// Training progress stored with the weights.
    pub progress: Option<Progress>,
    /// The compute device.
    pub device: Device,
}

/// Which checkpoint of a run directory to load.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Which {
    /// `best.ckpt` when the run validated, else `last.ckpt`.
    #[default]
    BestOrLast,
    /// `last.ckpt`.
    Last,
}

/// The checkpoint file a `--checkpoint` argument names: a `.ckpt` file itself, or a run
/// directory (then `best.ckpt`, falling back to `last.ckpt`).
pub fn checkpoint_path(arg: &Path, which: Which) -> Result<PathBuf> {
    if arg.is_file() {
        return Ok(arg.to_path_buf());
    }
    if !arg.is_dir() {
        bail!(
            "{}: no such checkpoint file or run directory",
            arg.display()
        );
    }
    let best = arg.join("best.ckpt");
    let last = arg.join("last.ckpt");
    if which == Which::BestOrLast && best.is_file() {
        Ok(best)
    } else if last.is_file() {
        Ok(last)
    } else {
        bail!(
            "{}: the run directory has no best.ckpt or last.ckpt",
            arg.display()
        )
    }
}

/// Maps an axis-aligned box through a similarity without rotation (the test transform).
fn map_box(b: &AxisBox, t: &Similarity) -> AxisBox {
    let p = t.apply(Point::new(b.x1, b.y1));
    let q = t.apply(Point::new(b.x2, b.y2));
    AxisBox {
        x1: p.x.min(q.x),
        y1: p.y.min(q.y),
        x2: p.x.max(q.x),
        y2: p.y.max(q.y),
    }
}

impl Predictor {
    /// Loads a checkpoint (file or run directory, see [`checkpoint_path`]) with the config it
    /// was made with. `device` overrides the config's `run.device`.
    pub fn load(arg: &Path, which: Which, device: Option<&str>) -> Result<Self> {
        let path = checkpoint_path(arg, which)?;
        let ck = Checkpoint::read(&path)?;
        let config = TrainConfig::default()
            .overlay_toml(
                &ck.config_toml,
                &format!("{} (stored config)", path.display()),
            )
            .with_context(|| format!("{}: the stored config", path.display()))?;
        let name = device.unwrap_or(&config.run.device).to_string();
        let device = backend::device(&name, 0).map_err(anyhow::Error::msg)?;
        let fresh = init_model(&config, &device, &device, None);
        let model = load_model_bytes(fresh, &ck.model, &path)?;
        Ok(Predictor {
            model,
            config,
            source: path,
            progress: Some(ck.progress),
            device,
        })
    }

    /// The test transform of the config.
    pub fn transform(&self) -> TestTransform {
        TestTransform {
            crop: self.config.data.crop,
            pad: self.config.data.test_pad,
            out_size: self.config.data.out_size,
            fill: [0, 0, 0],
        }
    }

    /// Grasps of one original image, in its pixels, best first (after inclined NMS when the
    /// config has it on). The first is the single-grasp answer.
    pub fn predict(&self, image: &RgbImage) -> Result<Vec<Grasp>> {
        predict_image(&self.model, &self.transform(), image, &self.device)
    }
}

/// Grasps of one original image in its pixels, best first: `transform`, the network on
/// `device`, and the inverse transform.
pub fn predict_image(
    model: &R2cnn,
    transform: &TestTransform,
    image: &RgbImage,
    device: &Device,
) -> Result<Vec<Grasp>> {
    let item = transform.apply(image, &[], &[])?;
    let back = item.transform.inverse();
    let dets = model.forward_infer(images_to_tensor(&[&item.image], device));
    Ok(dets
        .into_iter()
        .map(|g| Grasp {
            rect: g.rect.transformed(&back),
            hbox: map_box(&g.hbox, &back),
            score: g.score,
        })
        .collect())
}
