//! L_GCD (paper eq. 3): the grasp / non-grasp log loss over the sampled proposals, and
//! λ2 · smooth-L1 of the axis-aligned deltas and λ3 · smooth-L1 of the inclined deltas (the
//! angle residual wrapped, see [`crate::loss::angle_residual`]) over the grasp ones, both
//! normalised by the number of sampled proposals.

use burn::prelude::*;
use grasp_geom::AxisBox;

use super::{RoiHeadsConfig, RoiOutput, RoiTargets};
use crate::box_coder::RotatedBoxCoder;
use crate::host::{index_tensor, rows_tensor};
use crate::loss::{angle_residual, cross_entropy_one_hot, smooth_l1};

/// The sampled proposals of a whole batch, image by image, in the order the head pools them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RoiBatchTargets {
    /// Per image, its sampled boxes (grasps first): what the head pools.
    pub boxes: Vec<Vec<AxisBox>>,
    labels: Vec<usize>,
    fg_rows: Vec<usize>,
    hbox: Vec<f32>,
    rbox: Vec<f32>,
}

impl RoiBatchTargets {
    /// Grasp and all sampled proposals so far.
    pub fn samples(&self) -> crate::loss::RoiSamples {
        crate::loss::RoiSamples {
            grasps: self.fg_rows.len(),
            sampled: self.labels.len(),
        }
    }

    /// Adds the next image's sampled proposals.
    pub fn push(&mut self, t: RoiTargets) {
        let row0 = self.labels.len();
        for (j, &l) in t.labels.iter().enumerate() {
            if l == 1 {
                self.fg_rows.push(row0 + j);
            }
        }
        self.labels.extend(t.labels.iter().copied());
        self.hbox
            .extend(t.hbox.iter().flat_map(|d| d.map(|v| v as f32)));
        self.rbox
            .extend(t.rbox.iter().flat_map(|d| d.map(|v| v as f32)));
        self.boxes.push(t.boxes);
    }
}

/// The named parts of L_GCD, each of shape `[1]`.
#[derive(Debug, Clone)]
pub struct GcdLoss {
    /// Grasp / non-grasp log loss.
    pub cls: Tensor<1>,
    /// λ2-weighted axis-aligned box loss.
    pub hbox: Tensor<1>,
    /// λ3-weighted inclined box loss.
    pub rbox: Tensor<1>,
}

/// L_GCD of the head's outputs for the sampled proposals of `targets` (`lambda_hbox` λ2,
/// `lambda_rbox` λ3; zero box losses without grasp proposals).
///
/// # Shapes
/// `out: class_logits [R, 2], hbox [R, 4], rbox [R, 5]` with R the sampled proposals
pub fn gcd_loss(
    out: RoiOutput,
    targets: &RoiBatchTargets,
    config: &RoiHeadsConfig,
    (lambda_hbox, lambda_rbox): (f64, f64),
    rotated: &RotatedBoxCoder,
) -> GcdLoss {
    let device = out.class_logits.device();
    let r = targets.labels.len();
    let one_hot: Vec<f32> = targets
        .labels
        .iter()
        .flat_map(|&l| if l == 1 { [0.0, 1.0] } else { [1.0, 0.0] })
        .collect();
    let cls = cross_entropy_one_hot(out.class_logits, rows_tensor(one_hot, 2, &device))
        .mean()
        .reshape([1]);
    if targets.fg_rows.is_empty() {
        return GcdLoss {
            cls,
            hbox: Tensor::zeros([1], &device),
            rbox: Tensor::zeros([1], &device),
        };
    }
    let rows = index_tensor(&targets.fg_rows, &device);
    let beta = config.smooth_l1_beta;
    let h = out.hbox.select(0, rows.clone()) - rows_tensor(targets.hbox.clone(), 4, &device);
    let hbox = smooth_l1(h, beta).sum().reshape([1]) * (lambda_hbox / r as f64);
    let pred = out.rbox.select(0, rows);
    let target = rows_tensor(targets.rbox.clone(), 5, &device);
    let nf = targets.fg_rows.len();
    let xywh = pred.clone().slice([0..nf, 0..4]) - target.clone().slice([0..nf, 0..4]);
    let theta = angle_residual(
        pred.slice([0..nf, 4..5]).reshape([nf]),
        target.slice([0..nf, 4..5]).reshape([nf]),
        rotated.weights[4],
    );
    let rsum = smooth_l1(xywh, beta).sum() + smooth_l1(theta, beta).sum();
    GcdLoss {
        cls,
        hbox,
        rbox: rsum.reshape([1]) * (lambda_rbox / r as f64),
    }
}
