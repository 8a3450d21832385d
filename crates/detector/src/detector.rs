//! [`Detector`]: a network with the config it was trained with, turning an original image into
//! grasps in that image's pixels — test transform (centre crop, resize), network, inverse
//! transform. Training's validation, `eval run` / `detect` / cross validation, and any binding
//! call this one path.

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use burn::prelude::*;
use cornell_data::DepthImage;
use cornell_data::augment::TestTransform;
use cornell_data::depth::{InputKind, prepare_depth};
use grasp_geom::{AxisBox, Point, Similarity};
use image::RgbImage;
use r2cnn_model::{Grasp, R2cnn};
use r2cnn_ops::backend::{BackendKind, DeviceSpec};

use crate::checkpoint::{Checkpoint, Progress};
use crate::config::TrainConfig;
use crate::input::{InputImage, input_tensor};
use crate::network::{init_model, load_model_bytes, model_bytes};

/// Which checkpoint of a run directory to load.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Which {
    /// `best.ckpt` when the run validated, else `last.ckpt`.
    #[default]
    BestOrLast,
    /// `last.ckpt`.
    Last,
}

impl Which {
    /// [`Which::Last`] when `last` (a `--last` flag), else [`Which::BestOrLast`].
    pub fn last_if(last: bool) -> Which {
        if last { Which::Last } else { Which::BestOrLast }
    }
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
    let layout = crate::RunLayout::new(arg);
    let (best, last) = (layout.best(), layout.last());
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

/// A trained (or freshly initialised) R2CNN ready for inference, with the test transform of
/// the config it belongs to.
pub struct Detector {
    model: R2cnn,
    config: TrainConfig,
    transform: TestTransform,
    device: Device,
    spec: DeviceSpec,
    source: Option<PathBuf>,
    progress: Option<Progress>,
}

impl Detector {
    /// Wraps a network built from `config` (e.g. the training loop's current one, as
    /// `model.valid()`) on `device`, the config's `run.device`.
    pub fn new(model: R2cnn, config: TrainConfig, device: Device) -> Self {
        let spec = config.run.device;
        Self::on(model, config, device, spec)
    }

    fn on(model: R2cnn, config: TrainConfig, device: Device, spec: DeviceSpec) -> Self {
        Detector {
            transform: config.test_transform(),
            model,
            config,
            device,
            spec,
            source: None,
            progress: None,
        }
    }

    /// A freshly initialised network of `config` on `device`; with `seed`, the same weights
    /// every time (see [`init_model`]).
    pub fn init(config: TrainConfig, device: Device, seed: Option<u64>) -> Self {
        let model = init_model(&config, &device, seed);
        Self::new(model, config, device)
    }

    /// Loads a checkpoint (file or run directory, see [`checkpoint_path`]) with the config it
    /// was made with. `device` overrides the config's `run.device`.
    pub fn load(arg: &Path, which: Which, device: Option<&str>) -> Result<Self> {
        let path = checkpoint_path(arg, which)?;
        let ck = Checkpoint::read(&path)?;
        Self::from_checkpoint(&ck, &path, device)
    }

    /// The network of a checkpoint already read; `path` names it in errors and in
    /// [`Detector::source`].
    pub fn from_checkpoint(ck: &Checkpoint, path: &Path, device: Option<&str>) -> Result<Self> {
        let config = ck.config(path)?;
        let spec: DeviceSpec = match device {
            Some(name) => name.parse().map_err(anyhow::Error::msg)?,
            None => config.run.device,
        };
        // Inference runs on one device: the name's own index, else the run's first.
        let spec = match spec.index {
            Some(_) => spec,
            None => spec.at(config.run.devices.first().copied().unwrap_or(0)),
        };
        let device = spec.device(0).map_err(anyhow::Error::msg)?;
        let fresh = init_model(&config, &device, None);
        let model = load_model_bytes(fresh, &ck.model, path)?;
        let mut d = Self::on(model, config, device, spec);
        d.source = Some(path.to_path_buf());
        d.progress = Some(ck.progress.clone());
        Ok(d)
    }

    /// Grasps of one original image, in its pixels, best first (after inclined NMS when it is
    /// on). The first is the single-grasp answer. An image smaller than the config's crop is
    /// an error, and so is a network that reads depth ([`Detector::detect_with_depth`]).
    pub fn detect(&self, image: &RgbImage) -> Result<Vec<Grasp>> {
        self.detect_with_depth(image, None)
    }

    /// [`Detector::detect`] with the image's raw depth (metres, 0 or NaN for holes, as
    /// Cornell's `pcdNNNNd.tiff`), which networks of a depth input (`rgd`, `rgbd`, `depth`)
    /// need and `rgb` ones ignore. The depth is prepared as in training (holes filled,
    /// standardised: `cornell_data::depth`) and goes through the same test transform.
    pub fn detect_with_depth(
        &self,
        image: &RgbImage,
        depth: Option<&DepthImage>,
    ) -> Result<Vec<Grasp>> {
        let (x, forward) = self.network_input(image, depth)?;
        let back = forward.inverse();
        let dets = self.model.forward_infer(x);
        Ok(dets
            .into_iter()
            .map(|g| Grasp {
                rect: g.rect.transformed(&back),
                hbox: map_box(&g.hbox, &back),
                score: g.score,
            })
            .collect())
    }

    /// What the network reads for one image: the `[1, C, S, S]` tensor [`Self::detect_with_depth`]
    /// runs it on (the test transform's output, ImageNet-normalised colour and the prepared
    /// depth as [`crate::input`] lays them out), and the similarity from the image's pixels to
    /// the tensor's. `depth` is the raw depth, as for `detect_with_depth`.
    pub fn network_input(
        &self,
        image: &RgbImage,
        depth: Option<&DepthImage>,
    ) -> Result<(Tensor<4>, Similarity)> {
        let kind = self.input();
        let prepared = match (kind.uses_depth(), depth) {
            (false, _) => None,
            (true, Some(d)) => Some(prepare_depth(d, Path::new("the depth image"))?),
            (true, None) => bail!(
                "this network reads data.input = \"{kind}\": give the image's depth too (eval detect --depth FILE)"
            ),
        };
        let item =
            self.transform
                .transform()
                .apply_with_depth(image, prepared.as_ref(), &[], &[])?;
        let x = input_tensor(
            kind,
            &[InputImage {
                rgb: &item.image,
                depth: item.depth.as_ref(),
            }],
            &self.device,
        );
        Ok((x, item.transform))
    }

    /// What the network reads (`data.input` of its config).
    pub fn input(&self) -> InputKind {
        self.config.data.input
    }

    /// The network's weights as the bytes a checkpoint stores (see [`model_bytes`]).
    pub fn weights(&self) -> Result<Vec<u8>> {
        model_bytes(&self.model)
    }

    /// The network.
    pub fn model(&self) -> &R2cnn {
        &self.model
    }

    /// The config the network belongs to.
    pub fn config(&self) -> &TrainConfig {
        &self.config
    }

    /// The test transform, built once from the config.
    pub fn transform(&self) -> &TestTransform {
        &self.transform
    }

    /// The compute device.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// The backend the network runs on.
    pub fn backend(&self) -> BackendKind {
        self.spec.backend
    }

    /// The device the network runs on, by name (`flex`, `cuda:0`, `wgpu:cpu`…).
    pub fn device_name(&self) -> String {
        self.spec.to_string()
    }

    /// The checkpoint file the weights came from (`None` for an in-memory network).
    pub fn source(&self) -> Option<&Path> {
        self.source.as_deref()
    }

    /// Training progress stored with the weights (`None` for an in-memory network).
    pub fn progress(&self) -> Option<&Progress> {
        self.progress.as_ref()
    }

    /// Whether inclined NMS runs on the final rectangles.
    pub fn inclined_nms(&self) -> bool {
        self.model.config.inclined_nms
    }

    /// Turns inclined NMS on or off (it acts at inference only: the Table 1 ablation scores
    /// one trained network both ways).
    pub fn set_inclined_nms(&mut self, on: bool) {
        self.model.config.inclined_nms = on;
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
