//! torchvision's `BalancedPositiveNegativeSampler`: a fixed number of boxes per image with at
//! most a given fraction of positives, chosen at random (seeded).

use grasp_geom::AxisBox;
use grasp_geom::rng::SplitMix64;

use crate::matcher::{Match, Matcher};

/// Balanced sampler settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BalancedSampler {
    /// Boxes per image in the loss (RPN 256, RoI heads 128).
    pub batch_size_per_image: usize,
    /// Largest share of positives (RPN 0.5, RoI heads 0.25).
    pub positive_fraction: f64,
}

/// The boxes that enter the loss.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Sampled {
    /// `(box index, ground-truth index)` of the positives, by box index.
    pub positives: Vec<(usize, usize)>,
    /// Box indices of the negatives, ascending.
    pub negatives: Vec<usize>,
}

fn pick(mut v: Vec<usize>, k: usize, rng: &mut SplitMix64) -> Vec<usize> {
    if v.len() > k {
        rng.shuffle(&mut v);
        v.truncate(k);
    }
    v.sort_unstable();
    v
}

impl BalancedSampler {
    /// Samples positives (up to `fraction · batch`) and fills the rest with negatives; ignored
    /// boxes never enter.
    pub fn sample(&self, matches: &[Match], rng: &mut SplitMix64) -> Sampled {
        let pos: Vec<usize> = (0..matches.len())
            .filter(|&i| matches!(matches[i], Match::Foreground(_)))
            .collect();
        let neg: Vec<usize> = (0..matches.len())
            .filter(|&i| matches[i] == Match::Background)
            .collect();
        let max_pos = (self.batch_size_per_image as f64 * self.positive_fraction) as usize;
        let pos = pick(pos, max_pos, rng);
        let neg = pick(neg, self.batch_size_per_image - pos.len(), rng);
        let positives = pos
            .into_iter()
            .map(|i| match matches[i] {
                Match::Foreground(g) => (i, g),
                _ => unreachable!("filtered to foreground"),
            })
            .collect();
        Sampled {
            positives,
            negatives: neg,
        }
    }
}

/// The pipeline both stages' training targets share (torchvision's RPN and RoI heads alike):
/// the IoU matrix of `gt_boxes` × `boxes`, each box matched by `matcher`, then a balanced
/// sample of the matched boxes drawn from `rng`.
pub fn match_and_sample(
    boxes: &[AxisBox],
    gt_boxes: &[AxisBox],
    matcher: &Matcher,
    sampler: &BalancedSampler,
    rng: &mut SplitMix64,
) -> Sampled {
    let iou: Vec<Vec<f64>> = gt_boxes
        .iter()
        .map(|g| boxes.iter().map(|b| b.iou(g)).collect())
        .collect();
    sampler.sample(&matcher.assign(&iou, boxes.len()), rng)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn respects_budget_and_fraction() {
        let mut matches = vec![Match::Background; 1000];
        for i in 0..300 {
            matches[i * 3] = Match::Foreground(i % 2);
        }
        matches[1] = Match::Ignore;
        let s = BalancedSampler {
            batch_size_per_image: 256,
            positive_fraction: 0.5,
        };
        let out = s.sample(&matches, &mut SplitMix64::new(1));
        assert_eq!(out.positives.len(), 128);
        assert_eq!(out.negatives.len(), 128);
        assert!(
            out.negatives
                .iter()
                .all(|&i| matches[i] == Match::Background)
        );
        assert!(
            out.positives
                .iter()
                .all(|&(i, g)| matches[i] == Match::Foreground(g))
        );
        // Few positives: the negatives fill the batch.
        let mut few = vec![Match::Background; 1000];
        few[5] = Match::Foreground(0);
        let out = s.sample(&few, &mut SplitMix64::new(1));
        assert_eq!((out.positives.len(), out.negatives.len()), (1, 255));
        // Seeded.
        assert_eq!(
            s.sample(&matches, &mut SplitMix64::new(9)),
            s.sample(&matches, &mut SplitMix64::new(9))
        );
    }
}
