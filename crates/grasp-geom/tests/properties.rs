//! Property tests over random rectangles: the invariants of the rotated IoU, and agreement
//! with an independent implementation (parry2d-f64's convex polygon intersection).

mod common;

use grasp_geom::{GraspRect, ScoredGrasp, rotated_iou, rotated_nms};
use proptest::prelude::*;

fn rect() -> impl Strategy<Value = GraspRect> {
    // Cornell-like ranges: centres in a 640x480 image, sizes 1..120 px, any angle.
    (
        0.0..640.0f64,
        0.0..480.0f64,
        1.0..120.0f64,
        1.0..120.0f64,
        -720.0..720.0f64,
    )
        .prop_map(|(x, y, w, h, a)| GraspRect::from_degrees(x, y, w, h, a).unwrap())
}

/// Pairs that actually overlap most of the time: the second is the first, perturbed.
fn near_pair() -> impl Strategy<Value = (GraspRect, GraspRect)> {
    (
        rect(),
        -30.0..30.0f64,
        -30.0..30.0f64,
        0.5..2.0f64,
        0.5..2.0f64,
        -90.0..90.0f64,
    )
        .prop_map(|(a, dx, dy, sw, sh, da)| {
            let b = GraspRect::from_degrees(
                a.cx + dx,
                a.cy + dy,
                a.w * sw,
                a.h * sh,
                a.angle.degrees() + da,
            )
            .unwrap();
            (a, b)
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn iou_is_symmetric_and_bounded((a, b) in near_pair()) {
        let ab = rotated_iou(&a, &b);
        let ba = rotated_iou(&b, &a);
        prop_assert!((0.0..=1.0).contains(&ab), "iou {ab}");
        prop_assert!((ab - ba).abs() < 1e-9, "{ab} vs {ba}");
    }

    #[test]
    fn iou_is_invariant_to_180_degree_turns((a, b) in near_pair()) {
        let turned = GraspRect { angle: a.angle.rotated(std::f64::consts::PI), ..a };
        prop_assert!((rotated_iou(&a, &b) - rotated_iou(&turned, &b)).abs() < 1e-9);
        prop_assert!((rotated_iou(&a, &turned) - 1.0).abs() < 1e-9);
    }

    #[test]
    fn iou_agrees_with_parry((a, b) in near_pair()) {
        let ours = rotated_iou(&a, &b);
        let theirs = common::parry_iou(&a, &b);
        prop_assert!((ours - theirs).abs() < 1e-6, "ours {ours}, parry {theirs}, a {a:?}, b {b:?}");
    }

    #[test]
    fn iou_with_self_is_one_and_with_far_copy_zero(a in rect()) {
        prop_assert!((rotated_iou(&a, &a) - 1.0).abs() < 1e-9);
        let far = GraspRect { cx: a.cx + 1000.0, ..a };
        prop_assert_eq!(rotated_iou(&a, &far), 0.0);
    }

    #[test]
    fn nms_output_is_pairwise_below_threshold(
        rects in proptest::collection::vec(near_pair(), 1..30),
        thresh in 0.1..0.9f64,
    ) {
        let grasps: Vec<ScoredGrasp> = rects
            .iter()
            .enumerate()
            .map(|(i, (a, _))| ScoredGrasp { rect: *a, score: (i * 37 % 11) as f64 })
            .collect();
        let keep = rotated_nms(&grasps, thresh, None);
        for (n, &i) in keep.iter().enumerate() {
            for &j in &keep[n + 1..] {
                prop_assert!(rotated_iou(&grasps[i].rect, &grasps[j].rect) <= thresh);
            }
            if n > 0 {
                prop_assert!(grasps[keep[n - 1]].score >= grasps[i].score);
            }
        }
        // Every dropped grasp overlaps some kept grasp with a score at least its own.
        for i in 0..grasps.len() {
            if !keep.contains(&i) {
                prop_assert!(keep.iter().any(|&k| grasps[k].score >= grasps[i].score
                    && rotated_iou(&grasps[k].rect, &grasps[i].rect) > thresh));
            }
        }
    }
}
