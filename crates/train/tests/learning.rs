//! The network learns: a small network (ResNet-18 at 256 px, `configs/ci-smoke.toml`'s narrow
//! head) trained on a handful of embedded images must find a correct top-1 grasp on most of
//! them, under the paper's rectangle metric, where its untrained self finds fewer.
//!
//! This is the one test a broken loss, target assignment, box encoding or decoding, score
//! ranking or optimiser cannot pass: the golden losses pin this code's own earlier output, and
//! a falling loss alone says nothing of the grasps. `docs/testing.md` lists the breakages
//! tried by hand and which test caught each.
//!
//! The fit: [`IMAGES`] training images of the embedded set without augmentation (no padding,
//! shift or rotation, so a training image is exactly what the detector sees at test time), a
//! fixed seed, [`EPOCHS`] epochs. Scored as a user scores a model: the run's checkpoint loaded
//! into a [`Detector`], each image's top-1 grasp mapped back to original pixels and judged
//! against the image's positive rectangles (angle within 30°, Jaccard above 0.25).
//!
//! The top-1 count alone passes a network whose inclined branch learnt nothing (its boxes
//! near 0° meet the metric on several images), so the inclined branch is checked on its own
//! too: given each label's bounding box as the proposal, its rectangles must come closer to
//! the labels (Jaccard and angle) than the untrained head's.
//!
//! Expected values: recorded from this test's own runs (`cargo test --workspace --test
//! learning -- --nocapture` prints them), on the 2-core machine, 2026-12-18: see
//! [`MIN_CORRECT`] and [`MIN_JACCARD_GAIN`].

use std::path::Path;

use burn::prelude::*;
use detector::config::TrainConfig;
use detector::fold::Fold;
use detector::input::{InputImage, input_tensor};
use detector::{Detector, Which};
use grasp_geom::{AxisBox, GraspRect, RectangleMetric, rotated_iou};
use r2cnn_model::box_coder::RotatedBoxCoder;
use r2cnn_model::host::to_host;
use train::run::{RunOptions, run};
use train::run_dir::Start;

/// Training images fitted (the first of fold 1's image-wise training set).
const IMAGES: usize = 6;
/// Epochs over them (one step per image and epoch).
const EPOCHS: usize = 40;
/// Correct top-1 grasps required of [`IMAGES`] after training.
const MIN_CORRECT: usize = 3;
/// Given the labels' own boxes (see [`head_on_labelled_boxes`]), the trained head's mean
/// Jaccard index with the labels must exceed its untrained self's by this much, and its mean
/// angle error must be this many degrees lower. Recorded on 2026-12-18 (2-core Xeon): Jaccard
/// 0.373 -> 0.524, angle error 31.3° -> 25.8°; with `rbox` left out of `Losses::total` both
/// stayed at 0.373 and 31.3° (the untrained head's deltas are near zero whatever the
/// features). The margins are half the recorded gains.
const MIN_JACCARD_GAIN: f64 = 0.075;
const MIN_ANGLE_GAIN_DEG: f64 = 2.5;

fn config() -> TrainConfig {
    let sets = [
        format!("data.max_train_images={IMAGES}"),
        "data.max_test_images=1".into(),
        "data.copies=1".into(),
        "data.pad=0".into(),
        "data.max_shift=0".into(),
        "data.rotate=false".into(),
        "data.test_pad=0".into(),
        // Anchors of 32-128 px for the embedded set's ~30 px grasps at 256 px (cpu-small's).
        "model.anchors.scales=[2.0, 4.0, 8.0]".into(),
        "model.backbone.trainable_layers=4".into(),
        format!("optim.epochs={EPOCHS}"),
        "optim.lr=0.01".into(),
        "run.validate_every=0".into(),
        "run.log_every=1000".into(),
        "run.seed=3".into(),
    ];
    let mut cfg = TrainConfig::default()
        .overlay_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/ci-smoke.toml"))
        .unwrap();
    for s in &sets {
        cfg = cfg.set(s).unwrap();
    }
    cfg
}

/// Correct top-1 grasps of `detector` on the fold's training images, scored in original pixels.
fn correct_on_training_images(detector: &Detector, fold: &Fold) -> usize {
    let metric = RectangleMetric::default();
    let mut correct = 0;
    for id in &fold.train {
        let sample = fold.dataset.get(*id).unwrap();
        let grasps = detector.detect(&sample.load_image().unwrap()).unwrap();
        let ok = grasps
            .first()
            .is_some_and(|top| metric.is_correct(&top.rect, &sample.positives));
        println!(
            "  {}: {} grasps, top-1 {}",
            sample.name,
            grasps.len(),
            if ok { "correct" } else { "wrong" }
        );
        correct += usize::from(ok);
    }
    correct
}

/// The RoI head's inclined branch on its own: each training image's labelled rectangles,
/// their axis-aligned bounding boxes given to the head as the proposals and decoded back into
/// inclined rectangles, each compared with the rectangle it came from (in network pixels):
/// `(mean angle difference in degrees, mean Jaccard index, labels)`.
///
/// Where the top-1 count cannot tell (a head that never learnt angles still outputs each
/// proposal's box near 0°, which meets the rectangle metric on several of these images), this
/// does: an untrained inclined branch returns about the boxes themselves, at 0°.
fn head_on_labelled_boxes(detector: &Detector, fold: &Fold) -> (f64, f64, usize) {
    let coder = RotatedBoxCoder::default();
    let model = detector.model();
    let (mut angle, mut jaccard, mut labelled) = (0.0, 0.0, 0);
    for id in &fold.train {
        let sample = fold.dataset.get(*id).unwrap();
        let item = detector
            .transform()
            .transform()
            .apply(&sample.load_image().unwrap(), &sample.positives, &[])
            .unwrap();
        let x = input_tensor(
            detector.input(),
            &[InputImage {
                rgb: &item.image,
                depth: None,
            }],
            detector.device(),
        );
        let boxes: Vec<AxisBox> = item.positives.iter().map(GraspRect::bounding_box).collect();
        let out = model
            .roi_heads
            .forward(model.backbone.forward(x), std::slice::from_ref(&boxes));
        let deltas = to_host(out.rbox);
        for (i, (b, label)) in boxes.iter().zip(&item.positives).enumerate() {
            let rect = coder.decode(b, std::array::from_fn(|j| f64::from(deltas[5 * i + j])));
            angle += rect.angle.difference_degrees(label.angle);
            jaccard += rotated_iou(&rect, label);
            labelled += 1;
        }
    }
    (angle / labelled as f64, jaccard / labelled as f64, labelled)
}

#[test]
fn a_small_network_fits_a_handful_of_images_under_the_rectangle_metric() {
    let cfg = config();
    let fold = Fold::open(&cfg).unwrap();
    assert_eq!(fold.train.len(), IMAGES);

    let untrained = Detector::init(cfg.clone(), Device::flex(), Some(cfg.run.seed));
    println!("untrained:");
    let before = correct_on_training_images(&untrained, &fold);

    let dir = tempfile::tempdir().unwrap();
    let opts = RunOptions {
        out_dir: dir.path().to_path_buf(),
        start: Start::Fresh,
        quiet: true,
    };
    let summary = run(&cfg, &opts).unwrap();
    assert_eq!(summary.global_step, IMAGES * EPOCHS);
    let trained = Detector::load(dir.path(), Which::Last, None).unwrap();
    println!("trained ({} steps):", summary.global_step);
    let after = correct_on_training_images(&trained, &fold);
    println!(
        "correct top-1: {before}/{IMAGES} untrained, {after}/{IMAGES} trained; loss {:.3} -> {:.3}",
        summary.losses[0],
        summary.losses.last().unwrap()
    );
    let (angle0, jaccard0, n) = head_on_labelled_boxes(&untrained, &fold);
    let (angle1, jaccard1, _) = head_on_labelled_boxes(&trained, &fold);
    println!(
        "the head on the {n} labels' boxes: angle error {angle0:.1}° -> {angle1:.1}°, \
         Jaccard {jaccard0:.3} -> {jaccard1:.3}"
    );
    assert!(
        jaccard1 >= jaccard0 + MIN_JACCARD_GAIN && angle1 <= angle0 - MIN_ANGLE_GAIN_DEG,
        "the inclined branch did not learn: given the {n} labels' boxes, its rectangles meet \
         them at Jaccard {jaccard1:.3} and {angle1:.1}° off after training, {jaccard0:.3} and \
         {angle0:.1}° before (a gain of {MIN_JACCARD_GAIN} and {MIN_ANGLE_GAIN_DEG}° required)"
    );
    assert!(
        after >= MIN_CORRECT && after > before,
        "the network did not learn: {after}/{IMAGES} correct after training \
         (at least {MIN_CORRECT} required), {before}/{IMAGES} before"
    );
}
