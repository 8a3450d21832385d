//! Matching reference boxes (anchors, proposals) to ground truth by IoU, as torchvision's
//! `det_utils.Matcher`, with named outcomes instead of −1/−2.

/// The outcome for one reference box.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Match {
    /// Assigned to this ground truth.
    Foreground(usize),
    /// Background: best IoU below `bg_iou_thresh`.
    Background,
    /// Between the thresholds: neither, left out of the loss.
    Ignore,
}

/// IoU matcher.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Matcher {
    /// IoU at or above which a box is foreground (RPN 0.7, RoI heads 0.5).
    pub fg_iou_thresh: f64,
    /// IoU below which a box is background (RPN 0.3, RoI heads 0.5).
    pub bg_iou_thresh: f64,
    /// Also make foreground, for each ground truth, the boxes that overlap it best (even below
    /// `fg_iou_thresh`), so every ground truth gets a box (RPN: yes).
    pub allow_low_quality_matches: bool,
}

/// The ground truth that overlaps reference box `r` most, and that IoU; ties go to the lowest
/// index.
fn best_ground_truth(iou: &[Vec<f64>], r: usize) -> (usize, f64) {
    iou.iter()
        .enumerate()
        .fold((0, f64::NEG_INFINITY), |acc, (g, row)| {
            if row[r] > acc.1 { (g, row[r]) } else { acc }
        })
}

impl Matcher {
    /// Matches every reference box. `iou[g][r]` is the IoU of ground truth `g` and reference
    /// box `r`. With no ground truth, everything is background.
    pub fn assign(&self, iou: &[Vec<f64>], num_refs: usize) -> Vec<Match> {
        let mut out = vec![Match::Background; num_refs];
        if iou.is_empty() {
            return out;
        }
        for (r, slot) in out.iter_mut().enumerate() {
            let (g, best) = best_ground_truth(iou, r);
            *slot = if best >= self.fg_iou_thresh {
                Match::Foreground(g)
            } else if best < self.bg_iou_thresh {
                Match::Background
            } else {
                Match::Ignore
            };
        }
        if self.allow_low_quality_matches {
            for row in iou {
                let best = row.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                if best <= 0.0 {
                    continue;
                }
                for (r, &v) in row.iter().enumerate() {
                    if v == best {
                        // torchvision keeps the box's own best ground truth here.
                        out[r] = Match::Foreground(best_ground_truth(iou, r).0);
                    }
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thresholds_and_low_quality_matches() {
        let m = Matcher {
            fg_iou_thresh: 0.7,
            bg_iou_thresh: 0.3,
            allow_low_quality_matches: false,
        };
        // Two ground truths, four boxes.
        let iou = vec![vec![0.8, 0.5, 0.1, 0.0], vec![0.75, 0.2, 0.25, 0.0]];
        assert_eq!(
            m.assign(&iou, 4),
            vec![
                Match::Foreground(0),
                Match::Ignore,
                Match::Background,
                Match::Background
            ]
        );
        // Ground truth 1's best box is box 0 (0.75, already taken by gt 0 with 0.8) — it stays
        // with gt 0; gt 0's best is box 0 too. Box 2 is gt 1's second best: not promoted.
        let low = Matcher {
            allow_low_quality_matches: true,
            ..m
        };
        assert_eq!(
            low.assign(&iou, 4),
            vec![
                Match::Foreground(0),
                Match::Ignore,
                Match::Background,
                Match::Background
            ]
        );
        // A ground truth whose best overlap is only 0.4 still gets its box.
        let iou = vec![vec![0.4, 0.1]];
        assert_eq!(
            low.assign(&iou, 2),
            vec![Match::Foreground(0), Match::Background]
        );
        assert_eq!(m.assign(&iou, 2), vec![Match::Ignore, Match::Background]);
        assert_eq!(m.assign(&[], 3), vec![Match::Background; 3]);
    }
}
