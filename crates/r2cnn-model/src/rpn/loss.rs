//! L_RPN (paper eq. 2, torchvision's `fastrcnn`-style RPN loss): the log loss over the sampled
//! anchors of the batch and λ1 · smooth-L1 over the positive ones, both normalised by the
//! number of sampled anchors.

use burn::prelude::*;
use burn::tensor::TensorData;

use super::{RpnConfig, RpnOutput, RpnTargets};
use crate::host::{index_tensor, rows_tensor};
use crate::loss::{binary_cross_entropy_with_logits, smooth_l1};

/// The sampled anchors of a whole batch, flattened over images (row `image · A + anchor` of
/// the `[N·A]` objectness), in the order the images were added.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RpnBatchTargets {
    indices: Vec<usize>,
    labels: Vec<f32>,
    positives: Vec<usize>,
    deltas: Vec<f32>,
}

impl RpnBatchTargets {
    /// Adds image `image`'s sampled anchors (of `num_anchors` per image).
    pub fn push(&mut self, image: usize, num_anchors: usize, t: &RpnTargets) {
        let row = |a: usize| image * num_anchors + a;
        self.indices.extend(t.indices.iter().map(|&a| row(a)));
        self.labels.extend(t.labels.iter().copied());
        for (j, d) in &t.regression {
            self.positives.push(row(t.indices[*j]));
            self.deltas.extend(d.map(|v| v as f32));
        }
    }
}

/// `(rpn_cls, rpn_reg)`, each of shape `[1]`: the log loss averaged over the sampled anchors,
/// and `lambda_reg` · the summed smooth-L1 of the positives' deltas over the same count
/// (zero without positives).
///
/// # Shapes
/// `out.objectness: [N, A]`, `out.deltas: [N, A, 4]`
pub fn rpn_loss(
    out: RpnOutput,
    targets: &RpnBatchTargets,
    config: &RpnConfig,
    lambda_reg: f64,
) -> (Tensor<1>, Tensor<1>) {
    let [n, k] = out.objectness.dims();
    let device = out.objectness.device();
    let sampled = targets.indices.len().max(1) as f64;
    let logits = out
        .objectness
        .reshape([n * k])
        .select(0, index_tensor(&targets.indices, &device));
    let labels = Tensor::<1>::from_data(
        TensorData::new(targets.labels.clone(), [targets.indices.len()]),
        &device,
    );
    let cls = binary_cross_entropy_with_logits(logits, labels)
        .mean()
        .reshape([1]);
    let reg = if targets.positives.is_empty() {
        Tensor::zeros([1], &device)
    } else {
        let pred = out
            .deltas
            .reshape([n * k, 4])
            .select(0, index_tensor(&targets.positives, &device));
        let diff = pred - rows_tensor(targets.deltas.clone(), 4, &device);
        smooth_l1(diff, config.smooth_l1_beta).sum().reshape([1]) * (lambda_reg / sampled)
    };
    (cls, reg)
}
