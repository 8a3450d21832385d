//! RoI-head training targets: proposals (plus the ground-truth boxes themselves, as
//! torchvision adds them) matched at IoU 0.5 to the ground-truth axis-aligned boxes, 128
//! sampled per image with at most 25 % grasps, and the regression targets of both boxes.

use grasp_geom::rng::SplitMix64;
use grasp_geom::{AxisBox, GraspRect};

use super::RoiHeadsConfig;
use crate::box_coder::{AxisBoxCoder, RotatedBoxCoder};
use crate::matcher::Matcher;
use crate::sampler::{BalancedSampler, match_and_sample};

/// The sampled proposals of one image and their targets.
#[derive(Debug, Clone, PartialEq)]
pub struct RoiTargets {
    /// Sampled boxes, grasps first.
    pub boxes: Vec<AxisBox>,
    /// 1 for grasp, 0 for background, per box.
    pub labels: Vec<usize>,
    /// For each grasp box (the first `num_fg` boxes): axis-aligned targets …
    pub hbox: Vec<[f64; 4]>,
    /// … and inclined targets.
    pub rbox: Vec<[f64; 5]>,
}

/// Builds the targets of one image from its proposals and inclined ground truth.
pub fn roi_targets(
    proposals: &[AxisBox],
    ground_truth: &[GraspRect],
    config: &RoiHeadsConfig,
    rotated: &RotatedBoxCoder,
    rng: &mut SplitMix64,
) -> RoiTargets {
    let gt_boxes: Vec<AxisBox> = ground_truth.iter().map(GraspRect::bounding_box).collect();
    let mut candidates = proposals.to_vec();
    candidates.extend_from_slice(&gt_boxes);
    let matcher = Matcher {
        fg_iou_thresh: config.fg_iou_thresh,
        bg_iou_thresh: config.bg_iou_thresh,
        allow_low_quality_matches: false,
    };
    let sampler = BalancedSampler {
        batch_size_per_image: config.batch_size_per_image,
        positive_fraction: config.positive_fraction,
    };
    let sampled = match_and_sample(&candidates, &gt_boxes, &matcher, &sampler, rng);
    let mut t = RoiTargets {
        boxes: Vec::new(),
        labels: Vec::new(),
        hbox: Vec::new(),
        rbox: Vec::new(),
    };
    for &(i, g) in &sampled.positives {
        let p = candidates[i];
        t.boxes.push(p);
        t.labels.push(1);
        t.hbox.push(AxisBoxCoder::ROI.encode(&p, &gt_boxes[g]));
        t.rbox.push(rotated.encode(&p, &ground_truth[g]));
    }
    for &i in &sampled.negatives {
        t.boxes.push(candidates[i]);
        t.labels.push(0);
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ground_truth_boxes_are_candidates_and_targets_decode_back() {
        let gt = [GraspRect::from_degrees(200.0, 200.0, 60.0, 20.0, 30.0).unwrap()];
        // Only background proposals: the ground-truth box itself becomes the positive.
        let proposals = vec![
            AxisBox::new(0.0, 0.0, 50.0, 50.0),
            AxisBox::new(400.0, 400.0, 500.0, 500.0),
        ];
        let coder = RotatedBoxCoder::default();
        let t = roi_targets(
            &proposals,
            &gt,
            &RoiHeadsConfig::new(),
            &coder,
            &mut SplitMix64::new(3),
        );
        assert_eq!(t.labels, vec![1, 0, 0]);
        assert_eq!(t.boxes[0], gt[0].bounding_box());
        let back = coder.decode(&t.boxes[0], t.rbox[0]);
        assert!(back.approx_eq(&gt[0], 1e-9));
        assert!(t.hbox[0].iter().all(|v| v.abs() < 1e-9));
    }
}
