//! From the head's outputs to grasps: each proposal's inclined and axis-aligned deltas
//! decoded, low scores and non-finite rectangles dropped, then inclined NMS (the paper's) or
//! a plain sort by score, at most `detections_per_img` kept.

use grasp_geom::{AxisBox, GraspRect, ScoredGrasp, rotated_nms};

use super::RoiHeadsConfig;
use crate::box_coder::{AxisBoxCoder, RotatedBoxCoder};

/// One detected grasp, in the pixels of the network input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grasp {
    /// The inclined grasp rectangle.
    pub rect: GraspRect,
    /// The axis-aligned box the head regressed alongside.
    pub hbox: AxisBox,
    /// Grasp probability.
    pub score: f64,
}

/// The grasps of one image, best first. `scores` are the `[R, 2]` softmax probabilities
/// (background, grasp), `hbox` the `[R, 4]` and `rbox` the `[R, 5]` deltas of the R
/// `proposals`, all row-major on the host; `image_size` is `(width, height)` of the input.
pub fn decode_detections(
    proposals: &[AxisBox],
    (scores, hbox, rbox): (&[f32], &[f32], &[f32]),
    image_size: (usize, usize),
    config: &RoiHeadsConfig,
    inclined_nms: bool,
) -> Vec<Grasp> {
    let (img_w, img_h) = image_size;
    let rotated = RotatedBoxCoder::default();
    let mut grasps: Vec<Grasp> = Vec::new();
    for (i, p) in proposals.iter().enumerate() {
        let score = f64::from(scores[2 * i + 1]);
        if score.is_nan() || score <= config.score_thresh {
            continue;
        }
        let d5 = [0, 1, 2, 3, 4].map(|j| f64::from(rbox[5 * i + j]));
        let d4 = [0, 1, 2, 3].map(|j| f64::from(hbox[4 * i + j]));
        let rect = rotated.decode(p, d5);
        if rect.cx.is_finite() && rect.cy.is_finite() && rect.w.is_finite() && rect.h.is_finite() {
            grasps.push(Grasp {
                rect,
                hbox: AxisBoxCoder::ROI
                    .decode(p, d4)
                    .clipped(img_w as f64, img_h as f64),
                score,
            });
        }
    }
    let limit = config.detections_per_img;
    if inclined_nms {
        let scored: Vec<ScoredGrasp> = grasps
            .iter()
            .map(|g| ScoredGrasp {
                rect: g.rect,
                score: g.score,
            })
            .collect();
        rotated_nms(&scored, config.nms_thresh, Some(limit))
            .into_iter()
            .map(|i| grasps[i])
            .collect()
    } else {
        grasps.sort_by(|a, b| b.score.total_cmp(&a.score));
        grasps.truncate(limit);
        grasps
    }
}
