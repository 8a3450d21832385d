//! RPN training targets: anchors matched to the axis-aligned bounding boxes of the inclined
//! ground truth (paper eq. 2: "the horizontal box rotated from the inclined ground truth box").

use grasp_geom::AxisBox;
use grasp_geom::rng::SplitMix64;

use super::RpnConfig;
use crate::box_coder::AxisBoxCoder;
use crate::matcher::Matcher;
use crate::sampler::{BalancedSampler, Sampled, match_and_sample};

/// The sampled anchors of one image and their targets.
#[derive(Debug, Clone, PartialEq)]
pub struct RpnTargets {
    /// Sampled anchor indices (positives first), their labels (1 or 0) …
    pub indices: Vec<usize>,
    /// … and labels.
    pub labels: Vec<f32>,
    /// Indices (into `indices`) of the positives, with their 4 regression targets.
    pub regression: Vec<(usize, [f64; 4])>,
}

/// Matches anchors to ground-truth boxes (0.7 / 0.3, low-quality matches allowed) and samples
/// 256 anchors with at most half positive.
pub fn rpn_targets(
    anchors: &[AxisBox],
    gt_boxes: &[AxisBox],
    config: &RpnConfig,
    rng: &mut SplitMix64,
) -> RpnTargets {
    let matcher = Matcher {
        fg_iou_thresh: config.fg_iou_thresh,
        bg_iou_thresh: config.bg_iou_thresh,
        allow_low_quality_matches: true,
    };
    let sampler = BalancedSampler {
        batch_size_per_image: config.batch_size_per_image,
        positive_fraction: config.positive_fraction,
    };
    let Sampled {
        positives,
        negatives,
    } = match_and_sample(anchors, gt_boxes, &matcher, &sampler, rng);
    let mut t = RpnTargets {
        indices: Vec::new(),
        labels: Vec::new(),
        regression: Vec::new(),
    };
    for (k, &(a, g)) in positives.iter().enumerate() {
        t.indices.push(a);
        t.labels.push(1.0);
        t.regression
            .push((k, AxisBoxCoder::RPN.encode(&anchors[a], &gt_boxes[g])));
    }
    for a in negatives {
        t.indices.push(a);
        t.labels.push(0.0);
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anchors::AnchorConfig;

    #[test]
    fn every_ground_truth_gets_an_anchor() {
        let anchors = AnchorConfig::new().grid(32, 32);
        let gts = [
            AxisBox::new(200.0, 220.0, 260.0, 250.0),
            AxisBox::new(100.0, 100.0, 120.0, 180.0),
        ];
        let t = rpn_targets(&anchors, &gts, &RpnConfig::new(), &mut SplitMix64::new(0));
        assert_eq!(t.indices.len(), 256);
        let pos = t.labels.iter().filter(|&&l| l == 1.0).count();
        assert!(pos >= 2 && pos == t.regression.len(), "{pos}");
        // Positives come first and decode back onto their ground truth.
        for &(k, d) in &t.regression {
            let a = anchors[t.indices[k]];
            let b = AxisBoxCoder::RPN.decode(&a, d);
            assert!(
                gts.iter()
                    .any(|g| (g.x1 - b.x1).abs() < 1e-6 && (g.y2 - b.y2).abs() < 1e-6)
            );
        }
    }
}
