//! The region proposal network (Ren et al. 2015; torchvision `models/detection/rpn.py`):
//! a 3x3 convolution over the C4 map, then per anchor an objectness logit and axis-aligned
//! box deltas. Proposals are decoded, clipped, filtered, cut to the pre-NMS top-n, suppressed
//! with axis-aligned NMS and cut to the post-NMS top-n.
//!
//! Proposal selection runs on the host: a few thousand scores per image, and the sorts and
//! NMS are data-dependent. NB: burn-vision's NMS works on device tensors; at these sizes the
//! host version is simpler and as fast on CPU.

mod loss;
mod targets;

use burn::module::Param;
use burn::nn::Initializer;
use burn::nn::PaddingConfig2d;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::prelude::*;
use grasp_geom::AxisBox;

use crate::box_coder::AxisBoxCoder;

pub use loss::{RpnBatchTargets, rpn_loss};
pub use targets::{RpnTargets, rpn_targets};

/// RPN hyper-parameters with torchvision's names and defaults.
#[derive(Config, Debug, PartialEq)]
pub struct RpnConfig {
    /// Proposals kept before NMS, training.
    #[config(default = 2000)]
    pub pre_nms_top_n_train: usize,
    /// Proposals kept after NMS, training.
    #[config(default = 2000)]
    pub post_nms_top_n_train: usize,
    /// Proposals kept before NMS, inference.
    #[config(default = 1000)]
    pub pre_nms_top_n_test: usize,
    /// Proposals kept after NMS, inference.
    #[config(default = 300)]
    pub post_nms_top_n_test: usize,
    /// IoU above which NMS suppresses a proposal.
    #[config(default = 0.7)]
    pub nms_thresh: f64,
    /// Anchors at or above this IoU with a ground truth are positive.
    #[config(default = 0.7)]
    pub fg_iou_thresh: f64,
    /// Anchors below this IoU with every ground truth are negative.
    #[config(default = 0.3)]
    pub bg_iou_thresh: f64,
    /// Anchors per image in the loss.
    #[config(default = 256)]
    pub batch_size_per_image: usize,
    /// Largest share of positive anchors in the loss.
    #[config(default = 0.5)]
    pub positive_fraction: f64,
    /// Proposals smaller than this (pixels, either side) are dropped.
    #[config(default = 1.0)]
    pub min_size: f64,
    /// Smooth-L1 beta of the box loss (torchvision: 1/9).
    #[config(default = "1.0 / 9.0")]
    pub smooth_l1_beta: f64,
}

/// The RPN head: `conv 3x3 → ReLU → {cls_logits 1x1, bbox_pred 1x1}` (torchvision `RPNHead`).
#[derive(Module, Debug)]
pub struct RpnHead {
    /// Shared 3x3 convolution.
    pub conv: Conv2d,
    /// One objectness logit per anchor.
    pub cls_logits: Conv2d,
    /// Four deltas per anchor.
    pub bbox_pred: Conv2d,
}

/// The raw RPN outputs of a batch, anchor-ordered `(y, x, a)` like [`crate::anchors`].
#[derive(Debug, Clone)]
pub struct RpnOutput {
    /// `[N, H·W·A]` objectness logits.
    pub objectness: Tensor<2>,
    /// `[N, H·W·A, 4]` deltas.
    pub deltas: Tensor<3>,
    /// Feature map height.
    pub height: usize,
    /// Feature map width.
    pub width: usize,
}

impl RpnHead {
    /// A head over `channels` input channels with `anchors` anchors per cell, initialised as
    /// torchvision does (normal, std 0.01, zero bias).
    pub fn new(channels: usize, anchors: usize, device: &Device) -> Self {
        let init = Initializer::Normal {
            mean: 0.0,
            std: 0.01,
        };
        let conv = |cin, cout, k: usize| {
            Conv2dConfig::new([cin, cout], [k, k])
                .with_padding(PaddingConfig2d::Explicit(k / 2, k / 2, k / 2, k / 2))
                .with_initializer(init.clone())
                .init(device)
        };
        let mut head = RpnHead {
            conv: conv(channels, channels, 3),
            cls_logits: conv(channels, anchors, 1),
            bbox_pred: conv(channels, anchors * 4, 1),
        };
        for c in [&mut head.conv, &mut head.cls_logits, &mut head.bbox_pred] {
            // torchvision zeroes the biases; a fresh trainable parameter, not a mapped one
            // (a mapped tensor would lose its gradient tracking).
            let out_channels = c.weight.val().dims()[0];
            c.bias = Some(Param::from_tensor(Tensor::zeros([out_channels], device)));
        }
        head
    }

    /// # Shapes
    /// `[N, C, H, W] → objectness [N, H·W·A], deltas [N, H·W·A, 4]`
    pub fn forward(&self, features: Tensor<4>) -> RpnOutput {
        let [n, _, h, w] = features.dims();
        let t = r2cnn_ops::conv_layer::forward_relu(&self.conv, features);
        let logits = r2cnn_ops::conv_layer::forward(&self.cls_logits, t.clone()); // [N, A, H, W]
        let a = logits.dims()[1];
        let objectness = logits.permute([0, 2, 3, 1]).reshape([n, h * w * a]);
        let deltas = r2cnn_ops::conv_layer::forward(&self.bbox_pred, t) // [N, A·4, H, W]
            .reshape([n, a, 4, h, w])
            .permute([0, 3, 4, 1, 2])
            .reshape([n, h * w * a, 4]);
        RpnOutput {
            objectness,
            deltas,
            height: h,
            width: w,
        }
    }
}

/// Greedy axis-aligned NMS over boxes sorted by descending score; returns kept indices.
pub fn nms_axis(boxes: &[AxisBox], scores: &[f32], iou_thresh: f64, max_keep: usize) -> Vec<usize> {
    let mut order: Vec<usize> = (0..boxes.len()).collect();
    order.sort_by(|&i, &j| scores[j].total_cmp(&scores[i]));
    let mut keep: Vec<usize> = Vec::new();
    for i in order {
        if keep.len() >= max_keep {
            break;
        }
        if keep.iter().all(|&k| boxes[k].iou(&boxes[i]) <= iou_thresh) {
            keep.push(i);
        }
    }
    keep
}

/// Turns one image's objectness logits and deltas (host copies, anchor order) into
/// proposals: decode, clip to `(width, height)`, drop boxes under `min_size`, keep the
/// `pre_nms_top_n` best, NMS, keep `post_nms_top_n`. Returns boxes with their logits, best
/// first.
pub fn select_proposals(
    anchors: &[AxisBox],
    objectness: &[f32],
    deltas: &[f32],
    image_size: (usize, usize),
    config: &RpnConfig,
    training: bool,
) -> Vec<(AxisBox, f32)> {
    let (pre, post) = if training {
        (config.pre_nms_top_n_train, config.post_nms_top_n_train)
    } else {
        (config.pre_nms_top_n_test, config.post_nms_top_n_test)
    };
    let (w, h) = (image_size.0 as f64, image_size.1 as f64);
    let mut order: Vec<usize> = (0..anchors.len()).collect();
    order.sort_by(|&i, &j| objectness[j].total_cmp(&objectness[i]));
    order.truncate(pre);
    let mut boxes = Vec::with_capacity(order.len());
    let mut scores = Vec::with_capacity(order.len());
    for i in order {
        let d = [
            deltas[4 * i],
            deltas[4 * i + 1],
            deltas[4 * i + 2],
            deltas[4 * i + 3],
        ]
        .map(f64::from);
        let b = AxisBoxCoder::RPN.decode(&anchors[i], d).clipped(w, h);
        if b.width() >= config.min_size
            && b.height() >= config.min_size
            && objectness[i].is_finite()
        {
            boxes.push(b);
            scores.push(objectness[i]);
        }
    }
    nms_axis(&boxes, &scores, config.nms_thresh, post)
        .into_iter()
        .map(|k| (boxes[k], scores[k]))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn head_shapes_follow_anchor_order() {
        let device = Device::flex();
        let head = RpnHead::new(8, 12, &device);
        let out = head.forward(Tensor::random(
            [2, 8, 3, 5],
            burn::tensor::Distribution::Default,
            &device,
        ));
        assert_eq!(out.objectness.dims(), [2, 3 * 5 * 12]);
        assert_eq!(out.deltas.dims(), [2, 3 * 5 * 12, 4]);
    }

    #[test]
    fn proposal_selection() {
        let anchors = vec![
            AxisBox::new(0.0, 0.0, 10.0, 10.0),
            AxisBox::new(1.0, 1.0, 11.0, 11.0),
            AxisBox::new(50.0, 50.0, 70.0, 70.0),
            AxisBox::new(-30.0, -30.0, -20.0, -20.0), // clipped to nothing
        ];
        let scores = [0.9, 0.8, 0.1, 5.0];
        let deltas = vec![0.0; 16];
        let cfg = RpnConfig::new();
        let p = select_proposals(&anchors, &scores, &deltas, (100, 100), &cfg, true);
        // The off-image anchor clips to nothing and is dropped. Boxes 0 and 1 overlap with
        // IoU 81/119 = 0.68, under the 0.7 threshold, so all three on-image boxes survive.
        assert_eq!(p.len(), 3);
        assert_eq!(p[0].0, anchors[0]);
        let strict = RpnConfig::new().with_nms_thresh(0.5);
        let p = select_proposals(&anchors, &scores, &deltas, (100, 100), &strict, true);
        assert_eq!(
            p.iter().map(|x| x.0).collect::<Vec<_>>(),
            vec![anchors[0], anchors[2]]
        );
        let few = RpnConfig::new().with_post_nms_top_n_test(1);
        assert_eq!(
            select_proposals(&anchors, &scores, &deltas, (100, 100), &few, false).len(),
            1
        );
    }
}
