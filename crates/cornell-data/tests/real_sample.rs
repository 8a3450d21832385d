//! The parser and pipeline on real Cornell data: `$CORNELL_SAMPLE` (50 images, pcd0100–0149,
//! as published, CI points it at ../shared/cornell-sample). When it is unset every test here is
//! reported `ignored` with the reason (under `CI=true` it fails instead): the test-support
//! harness.
//!
//! Expected counts come from `scripts/count-cornell-labels $CORNELL_SAMPLE`, which counts with
//! find/awk, independently of this code: 50 images, 233 positive and 145 negative rectangles,
//! none dropped for NaN, 10 depth images.

use cornell_data::augment::{AugmentKey, TestTransform, TrainAugment};
use cornell_data::split::{Folds, SplitConfig, SplitKind};
use cornell_data::{GraspDataset, ImageId, Layout, OpenOptions};
use grasp_geom::{GraspRect, rotated_iou};
use test_support::{Outcome, Skip};

test_support::harness!(
    counts_match_the_files,
    rectangle_fit_reproduces_the_labelled_corners,
    depth_images_decode_as_metres,
    pipeline_keeps_real_grasps_on_content,
    folds_on_the_real_sample,
    real_depth_images_prepare_for_the_network,
);

fn open() -> Result<GraspDataset, Skip> {
    let dir = test_support::cornell_sample()?;
    Ok(GraspDataset::open(&dir, &OpenOptions::default()).expect("the real sample opens"))
}

fn counts_match_the_files() -> Outcome {
    let ds = open()?;
    let s = ds.stats();
    assert_eq!(s.images, 50);
    assert_eq!(s.positives, 233);
    assert_eq!(s.negatives, 145);
    assert_eq!((s.dropped_nan_pos, s.dropped_nan_neg), (0, 0));
    assert_eq!(s.with_depth, 10);
    assert_eq!(s.objects, None);
    assert_eq!(
        ds.layout(),
        &Layout::Release {
            folders: vec!["01".into()]
        }
    );
    assert_eq!(ds.ids().first(), Some(&ImageId(100)));
    assert_eq!(ds.ids().last(), Some(&ImageId(149)));
    assert!(
        ds.samples()
            .iter()
            .all(|x| (x.width, x.height) == (640, 480))
    );
    // pcd0100: 16 lines in cpos, 12 in cneg (wc -l).
    let first = ds.get(ImageId(100)).unwrap();
    assert_eq!((first.positives.len(), first.negatives.len()), (4, 3));
    Ok(())
}

fn rectangle_fit_reproduces_the_labelled_corners() -> Outcome {
    let ds = open()?;
    let (mut ccw, mut cw, mut worst) = (0, 0, 0.0f64);
    for s in ds.samples() {
        let file = cornell_data::rect_file::read_rect_file(&s.files.labels).unwrap();
        for (rect, corners) in file.rects.iter().zip(&file.corners) {
            // Cornell labels are near-rectangles: our corners land within 2 px of theirs
            // (for either winding, the fit keeps p0 → p1; compare as unordered sets).
            let mine = rect.corners();
            for c in corners {
                let d = mine
                    .iter()
                    .map(|m| (m.x - c.x).hypot(m.y - c.y))
                    .fold(f64::INFINITY, f64::min);
                worst = worst.max(d);
            }
            let refit = GraspRect::from_corners(*corners).unwrap();
            assert!((rotated_iou(rect, &refit) - 1.0).abs() < 1e-9);
            // Winding on screen: shoelace sign in (x right, y down) numbers.
            let area: f64 = (0..4)
                .map(|i| {
                    corners[i].x * corners[(i + 1) % 4].y - corners[(i + 1) % 4].x * corners[i].y
                })
                .sum();
            if area < 0.0 { ccw += 1 } else { cw += 1 }
        }
    }
    // Real files mix both windings (pcd0100–0199: 349 counter-clockwise, 124 clockwise).
    assert!(ccw > 0 && cw > 0, "ccw {ccw} cw {cw}");
    assert!(worst < 2.0, "worst corner deviation {worst} px");
    Ok(())
}

fn depth_images_decode_as_metres() -> Outcome {
    let ds = open()?;
    let s = ds.get(ImageId(100)).unwrap();
    let depth = s.load_depth().unwrap().expect("pcd0100d.tiff exists");
    assert_eq!((depth.width, depth.height), (640, 480));
    assert_eq!(depth.data.len(), 640 * 480);
    let mut finite: Vec<f32> = depth
        .data
        .iter()
        .copied()
        .filter(|v| v.is_finite() && *v > 0.0)
        .collect();
    finite.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let median = finite[finite.len() / 2];
    // A table about half a metre to two metres from the Kinect.
    assert!((0.5..2.0).contains(&median), "median depth {median} m");
    assert!(
        ds.get(ImageId(120))
            .unwrap()
            .load_depth()
            .unwrap()
            .is_none()
    );
    Ok(())
}

fn pipeline_keeps_real_grasps_on_content() -> Outcome {
    let ds = open()?;
    let aug = TrainAugment::default();
    let (mut kept, mut total, mut empty_copies) = (0, 0, 0);
    for s in ds.samples().iter().take(10) {
        let img = s.load_image().unwrap();
        let test = TestTransform::default()
            .apply(&img, &s.positives, &s.negatives)
            .unwrap();
        assert_eq!(test.image.dimensions(), (512, 512));
        // Cornell objects sit in the centre: the 320 crop keeps every positive of these images.
        assert_eq!(test.positives.len(), s.positives.len(), "{}", s.id);
        for copy in 0..3 {
            let a = aug
                .apply(
                    AugmentKey {
                        seed: 1,
                        epoch: 0,
                        image: s.id,
                        copy,
                    },
                    &img,
                    &s.positives,
                    &s.negatives,
                )
                .unwrap();
            kept += a.positives.len();
            total += s.positives.len();
            empty_copies += usize::from(a.positives.is_empty());
            // Labels map back to the original pixels through the inverse transform.
            let inv = a.transform.inverse();
            for r in &a.positives {
                let back = r.transformed(&inv);
                assert!(
                    s.positives.iter().any(|o| o.approx_eq(&back, 1e-6)),
                    "{}: {back:?}",
                    s.id
                );
            }
        }
    }
    assert_eq!(empty_copies, 0);
    assert!(kept as f64 >= 0.9 * total as f64, "kept {kept} of {total}");
    Ok(())
}

fn folds_on_the_real_sample() -> Outcome {
    let ds = open()?;
    let ids = ds.ids();
    let image = Folds::new(
        &ids,
        None,
        SplitConfig {
            kind: SplitKind::Image,
            num_folds: 5,
            seed: 0,
        },
    )
    .unwrap();
    assert_eq!(image.fold_sizes(), vec![10; 5]);
    let object = Folds::new(
        &ids,
        None,
        SplitConfig {
            kind: SplitKind::Object,
            num_folds: 5,
            seed: 0,
        },
    )
    .unwrap();
    assert_eq!(object.warnings().len(), 1);
    assert_eq!(
        object.test_ids(1).unwrap(),
        (100..110).map(ImageId).collect::<Vec<_>>()
    );
    Ok(())
}

/// The 10 real depth images (GG-CNN's `pcdNNNNd.tiff`: float32 metres on the 640x480 grid):
/// they decode, hold the rig's table-top distances (the Kinect sees its table half a metre to
/// two metres away: metres, not millimetres; the sample's medians are 1.20 m, numpy over
/// the TIFFs), and prepare into a finite standardised image (holes filled, |z| <= 4) of the
/// colour image's size, which the augmentation takes.
fn real_depth_images_prepare_for_the_network() -> Outcome {
    let ds = open()?;
    let mut seen = 0;
    for s in ds.samples().iter().filter(|s| s.files.depth.is_some()) {
        let path = s.files.depth.clone().unwrap();
        let raw = s.load_depth().unwrap().unwrap();
        assert_eq!(
            (raw.width, raw.height),
            (s.width, s.height),
            "{}",
            path.display()
        );
        let valid: Vec<f32> = raw
            .data
            .iter()
            .copied()
            .filter(|&d| !cornell_data::depth::is_hole(d))
            .collect();
        assert!(
            valid.len() > raw.data.len() / 2,
            "{}: mostly holes",
            path.display()
        );
        let median = {
            let mut v = valid.clone();
            v.sort_by(f32::total_cmp);
            v[v.len() / 2]
        };
        assert!(
            (0.5..2.0).contains(&median),
            "{}: median depth {median} m",
            path.display()
        );
        let z = cornell_data::depth::prepare_depth(&raw, &path).unwrap();
        assert!(
            z.data
                .iter()
                .all(|v| v.is_finite() && v.abs() <= cornell_data::depth::Z_CLIP)
        );
        let img = s.load_image().unwrap();
        let out = TestTransform::default()
            .transform()
            .apply_with_depth(&img, Some(&z), &s.positives, &[])
            .unwrap();
        assert_eq!(out.depth.unwrap().data.len(), 512 * 512);
        println!(
            "{}: {} holes of {}, median {median:.3} m",
            s.id,
            raw.data.len() - valid.len(),
            raw.data.len()
        );
        seen += 1;
    }
    assert_eq!(seen, 10);
    Ok(())
}
