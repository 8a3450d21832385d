//! The R2CNN RoI head: each proposal pooled three times (7x7, 11x3 and 3x11, Jiang et al.
//! 2017), concatenated, two fully connected layers, then in parallel the grasp/non-grasp
//! score, the axis-aligned box deltas and the inclined rectangle deltas
//! `δ = (δx, δy, δw, δh, δθ)`.
//!
//! NB: C4 has 1024 channels (ResNet-50); 1024 · (49 + 33 + 33) = 117,760 inputs to a 1024-wide
//! fully connected layer would be 120 M parameters. A 1x1 convolution first reduces the map to
//! `reduce_channels` (default 256): fc1 then has 256 · 115 · 1024 = 30 M parameters, the same
//! order as Faster R-CNN's VGG head.

mod decode;
mod loss;
mod targets;

use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{Initializer, Linear, LinearConfig};
use burn::prelude::*;
use grasp_geom::AxisBox;
use r2cnn_ops::relu;

use r2cnn_ops::RoiAlign;

pub use decode::{Grasp, decode_detections};
pub use loss::{GcdLoss, RoiBatchTargets, gcd_loss};
pub use targets::{RoiTargets, roi_targets};

/// RoI-head hyper-parameters (torchvision names where they exist).
#[derive(Config, Debug, PartialEq)]
pub struct RoiHeadsConfig {
    /// Channels after the 1x1 reduction of C4 (0 = no reduction).
    #[config(default = 256)]
    pub reduce_channels: usize,
    /// Width of the two fully connected layers.
    #[config(default = 1024)]
    pub hidden: usize,
    /// Pooled sizes `[h, w]`: 7x7, 11x3 (11 wide, 3 tall) and 3x11, as R2CNN.
    #[config(default = "vec![[7, 7], [3, 11], [11, 3]]")]
    pub pooled_sizes: Vec<[usize; 2]>,
    /// RoIAlign samples per bin and axis.
    #[config(default = 2)]
    pub sampling_ratio: usize,
    /// Proposals at or above this IoU with a ground-truth box are grasps.
    #[config(default = 0.5)]
    pub fg_iou_thresh: f64,
    /// Proposals below this IoU with every ground-truth box are background.
    #[config(default = 0.5)]
    pub bg_iou_thresh: f64,
    /// Proposals per image in the loss.
    #[config(default = 128)]
    pub batch_size_per_image: usize,
    /// Largest share of grasp proposals in the loss.
    #[config(default = 0.25)]
    pub positive_fraction: f64,
    /// Smooth-L1 beta of both box losses (torchvision: 1/9).
    #[config(default = "1.0 / 9.0")]
    pub smooth_l1_beta: f64,
    /// Detections below this grasp probability are dropped at inference.
    #[config(default = 0.05)]
    pub score_thresh: f64,
    /// Rotated IoU above which inclined NMS suppresses a detection.
    #[config(default = 0.3)]
    pub nms_thresh: f64,
    /// Detections kept per image.
    #[config(default = 100)]
    pub detections_per_img: usize,
}

/// The head's raw outputs for R proposals.
#[derive(Debug, Clone)]
pub struct RoiOutput {
    /// `[R, 2]` logits: background, grasp.
    pub class_logits: Tensor<2>,
    /// `[R, 4]` axis-aligned deltas.
    pub hbox: Tensor<2>,
    /// `[R, 5]` inclined deltas.
    pub rbox: Tensor<2>,
}

/// The multi-pooled triple-task head.
#[derive(Module, Debug)]
pub struct RoiHeads {
    /// 1x1 channel reduction of C4 (with ReLU).
    pub reduce: Option<Conv2d>,
    /// First fully connected layer.
    pub fc1: Linear,
    /// Second fully connected layer.
    pub fc2: Linear,
    /// Grasp / non-grasp logits.
    pub cls_score: Linear,
    /// Axis-aligned box deltas.
    pub hbox_pred: Linear,
    /// Inclined rectangle deltas.
    pub rbox_pred: Linear,
    /// Pooled sizes `[h, w]`.
    pub pooled_sizes: Vec<[usize; 2]>,
    /// RoIAlign samples per bin.
    pub sampling_ratio: usize,
    /// Feature units per pixel.
    pub spatial_scale: f64,
}

impl RoiHeadsConfig {
    /// Builds the head over `in_channels` C4 channels at `stride` pixels per cell.
    pub fn init(&self, in_channels: usize, stride: usize, device: &Device) -> RoiHeads {
        let c = if self.reduce_channels == 0 {
            in_channels
        } else {
            self.reduce_channels
        };
        let bins: usize = self.pooled_sizes.iter().map(|[h, w]| h * w).sum();
        let reduce = (self.reduce_channels > 0)
            .then(|| Conv2dConfig::new([in_channels, c], [1, 1]).init(device));
        let head = |cout: usize, std: f64| {
            LinearConfig::new(self.hidden, cout)
                .with_initializer(Initializer::Normal { mean: 0.0, std })
                .init(device)
        };
        RoiHeads {
            reduce,
            fc1: LinearConfig::new(c * bins, self.hidden).init(device),
            fc2: LinearConfig::new(self.hidden, self.hidden).init(device),
            // torchvision FastRCNNPredictor-style init: small normal weights.
            cls_score: head(2, 0.01),
            hbox_pred: head(4, 0.001),
            rbox_pred: head(5, 0.001),
            pooled_sizes: self.pooled_sizes.clone(),
            sampling_ratio: self.sampling_ratio,
            spatial_scale: 1.0 / stride as f64,
        }
    }
}

impl RoiHeads {
    /// Pools and classifies the boxes of every image.
    ///
    /// # Shapes
    /// `features: [N, C4, H, W]`, `boxes[i]`: the R_i boxes of image i (pixels)
    /// `→ class_logits [R, 2], hbox [R, 4], rbox [R, 5]` with `R = Σ R_i`, image-major.
    pub fn forward(&self, features: Tensor<4>, boxes: &[Vec<AxisBox>]) -> RoiOutput {
        let [n, _, h, w] = features.dims();
        assert_eq!(n, boxes.len(), "one box list per image");
        let features = match &self.reduce {
            Some(conv) => r2cnn_ops::conv_layer::forward_relu(conv, features),
            None => features,
        };
        let c = features.dims()[1];
        // Per pooled shape, the `[R, C·h·w]` features of every image's boxes, image-major.
        let mut per_shape: Vec<Vec<Tensor<2>>> = vec![Vec::new(); self.pooled_sizes.len()];
        for (i, b) in boxes.iter().enumerate() {
            if b.is_empty() {
                continue;
            }
            let f = features.clone().slice([i..i + 1, 0..c, 0..h, 0..w]);
            for (&[ph, pw], shape) in self.pooled_sizes.iter().zip(&mut per_shape) {
                let align = RoiAlign {
                    out_h: ph,
                    out_w: pw,
                    spatial_scale: self.spatial_scale,
                    sampling_ratio: self.sampling_ratio,
                };
                shape.push(align.forward(f.clone(), b).flatten::<2>(1, 3));
            }
        }
        let parts: Vec<Tensor<2>> = per_shape.into_iter().map(|s| Tensor::cat(s, 0)).collect();
        // fc1 over the shapes side by side, without concatenating them at inference.
        let x = relu(r2cnn_ops::linear::forward_cat(&self.fc1, parts));
        let x = relu(self.fc2.forward(x));
        RoiOutput {
            class_logits: self.cls_score.forward(x.clone()),
            hbox: self.hbox_pred.forward(x.clone()),
            rbox: self.rbox_pred.forward(x),
        }
    }
}
