//! Loss functions as plain functions, and the named loss components the model returns.
//!
//! `L_total = L_RPN + L_GCD` (paper eq. 2–4):
//! `L_RPN = rpn_cls + λ1·rpn_reg`, `L_GCD = cls + λ2·hbox + λ3·rbox`. The classification terms
//! are log losses averaged over the sampled boxes; the regression terms are smooth-L1 summed
//! over the positives and divided by the number of sampled boxes, as torchvision does.

use std::f64::consts::PI;

use burn::prelude::*;
use burn::tensor::activation::{log_sigmoid, log_softmax};

/// The five loss components, each a scalar tensor `[1]`.
#[derive(Debug, Clone)]
pub struct Losses {
    /// RPN objectness log loss.
    pub rpn_cls: Tensor<1>,
    /// RPN axis-aligned box regression (positives only), already weighted by λ1.
    pub rpn_reg: Tensor<1>,
    /// Grasp / non-grasp log loss of the RoI head.
    pub cls: Tensor<1>,
    /// Axis-aligned box regression of the RoI head, weighted by λ2.
    pub hbox: Tensor<1>,
    /// Inclined rectangle regression of the RoI head, weighted by λ3.
    pub rbox: Tensor<1>,
    /// The RoI head's sampled proposals, grasp ones and all: `hbox` and `rbox` sum over the
    /// grasp ones and divide by all, so their value per grasp proposal is
    /// `value · sampled / grasps` (what a learning curve compares across steps; detectron2
    /// logs the same count as `num_fg_samples`).
    pub roi_samples: RoiSamples,
}

/// How many proposals the RoI head's loss sampled in a step.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RoiSamples {
    /// Matched to a grasp (the regression terms' rows).
    pub grasps: usize,
    /// All sampled, grasp and background (the terms' divisor).
    pub sampled: usize,
}

impl Losses {
    /// `L_RPN + L_GCD`: what training differentiates.
    pub fn total(&self) -> Tensor<1> {
        self.rpn_cls.clone()
            + self.rpn_reg.clone()
            + self.cls.clone()
            + self.hbox.clone()
            + self.rbox.clone()
    }

    /// `(name, value)` pairs for logging, in a fixed order.
    pub fn values(&self) -> Vec<(&'static str, f64)> {
        let v = |t: &Tensor<1>| t.clone().into_scalar::<f32>() as f64;
        vec![
            ("rpn_cls", v(&self.rpn_cls)),
            ("rpn_reg", v(&self.rpn_reg)),
            ("cls", v(&self.cls)),
            ("hbox", v(&self.hbox)),
            ("rbox", v(&self.rbox)),
        ]
    }
}

/// Smooth-L1 (Huber with `beta`), elementwise: `0.5·d²/β` for `|d| < β`, else `|d| − 0.5·β`.
pub fn smooth_l1<const D: usize>(diff: Tensor<D>, beta: f64) -> Tensor<D> {
    let a = diff.abs();
    let quad = a.clone().clamp_max(beta);
    quad.clone().powi_scalar(2) * (0.5 / beta) + (a - quad)
}

/// Binary log loss from logits, elementwise: `−(y·log σ(x) + (1 − y)·log σ(−x))`.
pub fn binary_cross_entropy_with_logits(logits: Tensor<1>, targets: Tensor<1>) -> Tensor<1> {
    let pos = log_sigmoid(logits.clone()) * targets.clone();
    let neg = log_sigmoid(logits.neg()) * (targets.neg() + 1.0);
    (pos + neg).neg()
}

/// Softmax cross-entropy from logits `[R, K]` and one-hot targets `[R, K]`, per row `[R]`.
pub fn cross_entropy_one_hot(logits: Tensor<2>, one_hot: Tensor<2>) -> Tensor<1> {
    (log_softmax(logits, 1) * one_hot)
        .sum_dim(1)
        .squeeze_dim::<1>(1)
        .neg()
}

/// The angle part of an inclined-box residual, `pred − target` wrapped into `[-π/2, π/2)`
/// (scaled by the coder's angle weight `w`), so a grasp predicted at 89° against a target at
/// −89° is 2° off, not 178°. `round` has zero gradient, so d/dpred = 1 everywhere else.
pub fn angle_residual(pred: Tensor<1>, target: Tensor<1>, weight: f64) -> Tensor<1> {
    let period = PI * weight;
    let d = pred - target;
    let turns = (d.clone() / period).round().detach();
    d - turns * period
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::TensorData;

    fn t1(v: &[f32]) -> Tensor<1> {
        Tensor::from_data(TensorData::new(v.to_vec(), [v.len()]), &Device::flex())
    }

    fn vals(t: Tensor<1>) -> Vec<f32> {
        t.into_data().try_to_vec().unwrap()
    }

    #[test]
    fn smooth_l1_values() {
        // beta 1: 0.5·0.5² = 0.125; |2| − 0.5 = 1.5; 0.
        let v = vals(smooth_l1(t1(&[0.5, -2.0, 0.0]), 1.0));
        assert!((v[0] - 0.125).abs() < 1e-6 && (v[1] - 1.5).abs() < 1e-6 && v[2] == 0.0);
        // beta 1/9: 0.05 → 0.5·0.0025·9 = 0.01125.
        let v = vals(smooth_l1(t1(&[0.05]), 1.0 / 9.0));
        assert!((v[0] - 0.01125).abs() < 1e-6);
    }

    #[test]
    fn bce_and_ce_values() {
        // x = 0: ln 2 for either label; x = 3, y = 1: ln(1 + e^−3) = 0.048587.
        let v = vals(binary_cross_entropy_with_logits(
            t1(&[0.0, 0.0, 3.0]),
            t1(&[1.0, 0.0, 1.0]),
        ));
        assert!((v[0] - 2f32.ln()).abs() < 1e-6 && (v[1] - 2f32.ln()).abs() < 1e-6);
        assert!((v[2] - (1.0 + (-3f32).exp()).ln()).abs() < 1e-6);
        // Logits (0, ln 3): p = (1/4, 3/4); target class 1 → −ln 0.75.
        let logits = Tensor::<2>::from_data(
            TensorData::new(vec![0.0f32, 3f32.ln()], [1, 2]),
            &Device::flex(),
        );
        let one_hot =
            Tensor::<2>::from_data(TensorData::new(vec![0.0f32, 1.0], [1, 2]), &Device::flex());
        let v = vals(cross_entropy_one_hot(logits, one_hot));
        assert!((v[0] + 0.75f32.ln()).abs() < 1e-6);
    }

    #[test]
    fn angle_residual_wraps() {
        let d89 = 89f32.to_radians();
        let v = vals(angle_residual(t1(&[d89, 0.1]), t1(&[-d89, 0.3]), 1.0));
        assert!((v[0] - (-2f32.to_radians())).abs() < 1e-5, "{v:?}");
        assert!((v[1] + 0.2).abs() < 1e-6);
    }
}
