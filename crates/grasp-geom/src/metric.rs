use crate::{GraspRect, rotated_iou};

/// How a threshold is compared.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ThresholdMode {
    /// `angle < max` and `jaccard > min`: the paper's protocol and what public code does.
    #[default]
    Strict,
    /// `angle <= max` and `jaccard >= min`: a variant some re-implementations use.
    Inclusive,
    /// `angle <= max` and `jaccard > min`: ggcnn / GR-ConvNet (their IoU is zeroed only when
    /// the angle difference EXCEEDS the threshold).
    InclusiveAngle,
}

/// The rectangle metric (Jiang 2011, Redmon 2015; section 4.4 of the paper): a predicted grasp
/// is correct if, for ANY ground truth, the orientation differs by less than
/// `max_angle_diff_deg` (modulo 180°) and the Jaccard index exceeds `min_jaccard`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RectangleMetric {
    /// Largest allowed orientation difference in degrees (paper: 30).
    pub max_angle_diff_deg: f64,
    /// Jaccard index that must be exceeded (paper: 0.25).
    pub min_jaccard: f64,
    /// Strict (paper) or inclusive comparisons.
    pub mode: ThresholdMode,
}

impl Default for RectangleMetric {
    fn default() -> Self {
        RectangleMetric {
            max_angle_diff_deg: 30.0,
            min_jaccard: 0.25,
            mode: ThresholdMode::Strict,
        }
    }
}

/// How a prediction relates to the ground truth it was scored against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GtMatch {
    /// Index of the ground truth: the best-Jaccard one that satisfies both conditions when
    /// the prediction is correct, otherwise the best-Jaccard one overall.
    pub gt_index: usize,
    /// Jaccard index against that ground truth.
    pub jaccard: f64,
    /// Orientation difference against it, in degrees, in `[0, 90]`.
    pub angle_diff_deg: f64,
    /// Whether the prediction is correct under the metric.
    pub correct: bool,
}

impl RectangleMetric {
    /// Whether one (jaccard, angle difference) pair passes both thresholds.
    pub fn passes(&self, jaccard: f64, angle_diff_deg: f64) -> bool {
        match self.mode {
            ThresholdMode::Strict => {
                angle_diff_deg < self.max_angle_diff_deg && jaccard > self.min_jaccard
            }
            ThresholdMode::Inclusive => {
                angle_diff_deg <= self.max_angle_diff_deg && jaccard >= self.min_jaccard
            }
            ThresholdMode::InclusiveAngle => {
                angle_diff_deg <= self.max_angle_diff_deg && jaccard > self.min_jaccard
            }
        }
    }

    /// Scores one prediction against all ground truths of its image, with the exact polygon
    /// Jaccard index. `None` when there is no ground truth (which counts as wrong).
    pub fn match_prediction(
        &self,
        prediction: &GraspRect,
        ground_truth: &[GraspRect],
    ) -> Option<GtMatch> {
        self.match_with(prediction, ground_truth, rotated_iou)
    }

    /// Like [`RectangleMetric::match_prediction`] with another Jaccard implementation (for
    /// protocol variants such as rasterised IoU).
    pub fn match_with(
        &self,
        prediction: &GraspRect,
        ground_truth: &[GraspRect],
        jaccard: impl Fn(&GraspRect, &GraspRect) -> f64,
    ) -> Option<GtMatch> {
        let mut best_correct: Option<GtMatch> = None;
        let mut best_any: Option<GtMatch> = None;
        for (i, gt) in ground_truth.iter().enumerate() {
            let j = jaccard(prediction, gt);
            let a = prediction.angle.difference_degrees(gt.angle);
            let m = GtMatch {
                gt_index: i,
                jaccard: j,
                angle_diff_deg: a,
                correct: self.passes(j, a),
            };
            if m.correct && best_correct.is_none_or(|b| j > b.jaccard) {
                best_correct = Some(m);
            }
            if best_any.is_none_or(|b| j > b.jaccard) {
                best_any = Some(m);
            }
        }
        best_correct.or(best_any)
    }

    /// Whether the prediction is correct for this image's ground truth.
    pub fn is_correct(&self, prediction: &GraspRect, ground_truth: &[GraspRect]) -> bool {
        self.match_prediction(prediction, ground_truth)
            .is_some_and(|m| m.correct)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn r(cx: f64, w: f64, deg: f64) -> GraspRect {
        GraspRect::from_degrees(cx, 0.0, w, 2.0, deg).unwrap()
    }

    #[test]
    fn angle_threshold_is_strict_and_modulo_180() {
        let m = RectangleMetric::default();
        let gt = [r(0.0, 10.0, 0.0)];
        assert!(m.is_correct(&r(0.0, 10.0, 29.9), &gt));
        assert!(!m.is_correct(&r(0.0, 10.0, 30.1), &gt));
        // 170° is 10° away from 0° modulo 180°.
        assert!(m.is_correct(&r(0.0, 10.0, 170.0), &gt));
        // The boundary itself, on the comparison (two rectangles "exactly 30° apart" land a
        // rounding error either side of 30 after the degree → radian round trip).
        assert!(!m.passes(0.5, 30.0));
        assert!(!m.passes(0.25, 10.0));
        let inclusive = RectangleMetric {
            mode: ThresholdMode::Inclusive,
            ..m
        };
        assert!(inclusive.passes(0.5, 30.0));
        assert!(inclusive.passes(0.25, 10.0));
        let ggcnn = RectangleMetric {
            mode: ThresholdMode::InclusiveAngle,
            ..m
        };
        assert!(ggcnn.passes(0.5, 30.0));
        assert!(!ggcnn.passes(0.25, 10.0));
    }

    #[test]
    fn jaccard_threshold() {
        let m = RectangleMetric::default();
        let gt = [r(0.0, 10.0, 0.0)];
        // Same angle, shifted by s along x: IoU = (10 − s) / (10 + s); 0.25 at s = 6.
        assert!(m.is_correct(&r(5.9, 10.0, 0.0), &gt));
        assert!(!m.is_correct(&r(6.1, 10.0, 0.0), &gt));
        let loose = RectangleMetric {
            min_jaccard: 0.1,
            ..m
        };
        assert!(loose.is_correct(&r(6.1, 10.0, 0.0), &gt));
    }

    #[test]
    fn any_ground_truth_suffices_and_the_match_is_reported() {
        let m = RectangleMetric::default();
        // gt 0: right place, wrong angle; gt 1: far away; gt 2: right angle, overlapping.
        let gts = [r(0.0, 10.0, 90.0), r(100.0, 10.0, 0.0), r(2.0, 10.0, 5.0)];
        let pred = r(0.0, 10.0, 0.0);
        let hit = m.match_prediction(&pred, &gts).unwrap();
        assert!(hit.correct);
        assert_eq!(hit.gt_index, 2);
        assert!((hit.angle_diff_deg - 5.0).abs() < 1e-9);
        // Without gt 2 the best-Jaccard miss is gt 0 (IoU of a crossed 10x2 pair: 4/36).
        let miss = m.match_prediction(&pred, &gts[..2]).unwrap();
        assert!(!miss.correct);
        assert_eq!(miss.gt_index, 0);
        assert!((miss.jaccard - 4.0 / 36.0).abs() < 1e-9);
        assert!(m.match_prediction(&pred, &[]).is_none());
        assert!(!m.is_correct(&pred, &[]));
    }
}
