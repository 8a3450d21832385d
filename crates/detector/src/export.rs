//! Weights out: a [`Detector`]'s network as a safetensors file with the PyTorch peer's key
//! names (`scripts/pytorch-peer`, torchvision's naming), so the trained model runs in PyTorch.
//!
//! The file (`eval export`):
//! - tensors: F32, named exactly as the peer's `R2cnn(cfg).state_dict()` (torchvision's
//!   `backbone.layer1.0.downsample.0.weight`, `rpn_head.conv.0.0.weight`, …), Linear weights
//!   in torch's `[out, in]` layout;
//! - `__metadata__`: `format` ([`EXPORT_FORMAT`]), `writer`, `model` (JSON, the peer's
//!   `R2cnnConfig` fields plus `backbone`, `norm_groups` and `input`, the `data.input` conv1
//!   reads: `rgb`, `rgd`, `rgbd` or `depth`), `transform` (JSON, the test
//!   transform: `crop`, `pad`, `out_size`, `fill`), `config_toml` (the whole run config) and,
//!   for a trained network, `source`, `epoch` and `global_step`.
//!
//! Burn's module paths differ from torchvision's in two places, mapped here: a downsample
//! branch is `downsample.{conv,bn}` (torchvision's `Sequential` indices `downsample.{0,1}`),
//! and the RPN's 3x3 convolution is `rpn_head.conv` (torchvision's `RPNHead` wraps it as
//! `conv.0.0`). Linear weights are transposed by Burn's own `BurnToPyTorchAdapter`.

use std::path::Path;

use anyhow::{Context, Result};
use burn::store::{BurnToPyTorchAdapter, ModuleSnapshot, SafetensorsStore};
use cornell_data::depth::InputKind;
use r2cnn_model::R2cnnConfig;
use r2cnn_model::box_coder::{AxisBoxCoder, RotatedBoxCoder};
use serde_json::json;

use crate::Detector;

/// The `format` an export file carries (the peer refuses any other).
pub const EXPORT_FORMAT: &str = "r2grasp-torch/1";

/// Burn's module path → torchvision's, as regex rules in the order they apply.
const TORCH_NAMES: [(&str, &str); 3] = [
    (r"\.downsample\.conv\.", ".downsample.0."),
    (r"\.downsample\.bn\.", ".downsample.1."),
    (r"^rpn_head\.conv\.", "rpn_head.conv.0.0."),
];

/// The network config in the peer's field names (`R2cnnConfig` in `scripts/pytorch-peer/r2cnn.py`),
/// with `input`, what the network reads (the peer builds the same input tensor from the image
/// and its depth: `cornell_input.prepare_depth`, `r2cnn.images_to_tensor`).
pub fn peer_model_json(net: &R2cnnConfig, input: InputKind) -> serde_json::Value {
    let (rpn, roi) = (&net.rpn, &net.roi_heads);
    json!({
        "backbone": net.backbone.depth.torchvision_name(),
        "input": input.name(),
        "norm_groups": net.backbone.norm_groups,
        "trainable_layers": net.backbone.trainable_layers,
        "scales": net.anchors.scales,
        "ratios": net.anchors.ratios,
        "stride": net.anchors.stride,
        "pre_nms_top_n_train": rpn.pre_nms_top_n_train,
        "post_nms_top_n_train": rpn.post_nms_top_n_train,
        "pre_nms_top_n_test": rpn.pre_nms_top_n_test,
        "post_nms_top_n_test": rpn.post_nms_top_n_test,
        "rpn_nms_thresh": rpn.nms_thresh,
        "rpn_fg_iou_thresh": rpn.fg_iou_thresh,
        "rpn_bg_iou_thresh": rpn.bg_iou_thresh,
        "rpn_batch_size_per_image": rpn.batch_size_per_image,
        "rpn_positive_fraction": rpn.positive_fraction,
        "rpn_min_size": rpn.min_size,
        "rpn_smooth_l1_beta": rpn.smooth_l1_beta,
        "reduce_channels": roi.reduce_channels,
        "hidden": roi.hidden,
        "pooled_sizes": roi.pooled_sizes,
        "sampling_ratio": roi.sampling_ratio,
        "roi_fg_iou_thresh": roi.fg_iou_thresh,
        "roi_bg_iou_thresh": roi.bg_iou_thresh,
        "roi_batch_size_per_image": roi.batch_size_per_image,
        "roi_positive_fraction": roi.positive_fraction,
        "roi_smooth_l1_beta": roi.smooth_l1_beta,
        "score_thresh": roi.score_thresh,
        "nms_thresh": roi.nms_thresh,
        "detections_per_img": roi.detections_per_img,
        "rpn_weights": AxisBoxCoder::RPN.weights,
        "roi_weights": AxisBoxCoder::ROI.weights,
        "rotated_weights": RotatedBoxCoder::default().weights,
        "lambda_rpn_reg": net.lambda_rpn_reg,
        "lambda_hbox": net.lambda_hbox,
        "lambda_rbox": net.lambda_rbox,
        "inclined_nms": net.inclined_nms,
    })
}

/// Writes `detector`'s network to `out` (atomically: a file already there is replaced only
/// once the new one is complete). Returns the number of tensors written.
pub fn export_safetensors(detector: &Detector, out: &Path) -> Result<usize> {
    let model = detector.model();
    let t = detector.transform();
    let mut store = SafetensorsStore::from_file(out)
        .overwrite(true)
        .with_to_adapter(BurnToPyTorchAdapter)
        .clear_metadata()
        .metadata("format", EXPORT_FORMAT)
        .metadata(
            "writer",
            format!("r2grasp {} eval export", env!("CARGO_PKG_VERSION")),
        )
        .metadata(
            "model",
            peer_model_json(&model.config, detector.input()).to_string(),
        )
        .metadata(
            "transform",
            json!({"crop": t.crop, "pad": t.pad, "out_size": t.out_size, "fill": t.fill})
                .to_string(),
        )
        .metadata("config_toml", detector.config().to_toml());
    for (from, to) in TORCH_NAMES {
        store = store.with_key_remapping(from, to);
    }
    if let Some(src) = detector.source() {
        store = store.metadata("source", src.display().to_string());
    }
    if let Some(p) = detector.progress() {
        store = store
            .metadata("epoch", p.epoch.to_string())
            .metadata("global_step", p.global_step.to_string());
    }
    let n = model.collect(None, None, false).len();
    model
        .save_into(&mut store)
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("writing {}", out.display()))?;
    Ok(n)
}
