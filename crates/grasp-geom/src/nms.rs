use crate::{GraspRect, rotated_iou};

/// A grasp rectangle with a confidence score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScoredGrasp {
    /// The rectangle.
    pub rect: GraspRect,
    /// Its confidence, higher is better.
    pub score: f64,
}

/// Inclined (rotated) non-maximum suppression, as used by R2CNN on its final boxes.
///
/// Greedy: visit grasps by descending score (ties keep input order) and keep one unless its
/// rotated IoU with an already kept grasp is **greater than** `iou_threshold`. Stops after
/// `max_keep` kept grasps when given. NaN scores are ranked last.
///
/// Returns the indices of the kept grasps into `grasps`, best first.
pub fn rotated_nms(
    grasps: &[ScoredGrasp],
    iou_threshold: f64,
    max_keep: Option<usize>,
) -> Vec<usize> {
    let mut order: Vec<usize> = (0..grasps.len()).collect();
    // Stable sort: equal scores keep their input order, so results are deterministic.
    order.sort_by(|&i, &j| {
        let (a, b) = (grasps[i].score, grasps[j].score);
        match (a.is_nan(), b.is_nan()) {
            (true, true) => std::cmp::Ordering::Equal,
            (true, false) => std::cmp::Ordering::Greater,
            (false, true) => std::cmp::Ordering::Less,
            (false, false) => b.partial_cmp(&a).expect("non-NaN scores compare"),
        }
    });
    let limit = max_keep.unwrap_or(usize::MAX);
    let mut keep: Vec<usize> = Vec::new();
    for i in order {
        if keep.len() >= limit {
            break;
        }
        let candidate = &grasps[i].rect;
        if keep
            .iter()
            .all(|&k| rotated_iou(&grasps[k].rect, candidate) <= iou_threshold)
        {
            keep.push(i);
        }
    }
    keep
}

#[cfg(test)]
mod tests {
    use super::*;

    fn g(cx: f64, deg: f64, score: f64) -> ScoredGrasp {
        ScoredGrasp {
            rect: GraspRect::from_degrees(cx, 0.0, 4.0, 2.0, deg).unwrap(),
            score,
        }
    }

    #[test]
    fn keeps_best_of_overlapping_cluster() {
        // Two near-duplicates and one far away; the better duplicate survives.
        let gs = [g(0.0, 0.0, 0.5), g(0.1, 2.0, 0.9), g(50.0, 0.0, 0.7)];
        assert_eq!(rotated_nms(&gs, 0.3, None), vec![1, 2]);
    }

    #[test]
    fn crossed_grasps_survive_a_threshold_above_their_iou() {
        // Same centre, 90° apart: a 2x2 overlap over a union of 8 + 8 − 4, IoU = 1/3.
        let gs = [g(0.0, 0.0, 0.9), g(0.0, 90.0, 0.8)];
        assert_eq!(rotated_nms(&gs, 0.35, None), vec![0, 1]);
        assert_eq!(rotated_nms(&gs, 0.3, None), vec![0]);
    }

    #[test]
    fn threshold_is_strict_greater() {
        // IoU exactly 1/3 against threshold 1/3 is NOT suppressed.
        let a = ScoredGrasp {
            rect: GraspRect::from_degrees(0.0, 0.0, 2.0, 2.0, 0.0).unwrap(),
            score: 1.0,
        };
        let b = ScoredGrasp {
            rect: GraspRect::from_degrees(1.0, 0.0, 2.0, 2.0, 0.0).unwrap(),
            score: 0.5,
        };
        let iou = rotated_iou(&a.rect, &b.rect);
        assert_eq!(rotated_nms(&[a, b], iou, None), vec![0, 1]);
        assert_eq!(rotated_nms(&[a, b], iou - 1e-9, None), vec![0]);
    }

    #[test]
    fn ties_nan_and_limits() {
        let gs = [
            g(0.0, 0.0, 0.5),
            g(20.0, 0.0, f64::NAN),
            g(40.0, 0.0, 0.5),
            g(60.0, 0.0, 0.9),
        ];
        assert_eq!(rotated_nms(&gs, 0.5, None), vec![3, 0, 2, 1]);
        assert_eq!(rotated_nms(&gs, 0.5, Some(2)), vec![3, 0]);
        assert!(rotated_nms(&[], 0.5, None).is_empty());
    }
}
