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
//! Expected values: recorded from this test's own runs (`cargo test -p train --test learning
//! -- --nocapture` prints them), on the 2-core machine, 2026-12-18: see [`MIN_CORRECT`].

use std::path::Path;

use burn::prelude::*;
use detector::config::TrainConfig;
use detector::fold::Fold;
use detector::{Detector, Which};
use grasp_geom::RectangleMetric;
use train::run::{RunOptions, run};
use train::run_dir::Start;

/// Training images fitted (the first of fold 1's image-wise training set).
const IMAGES: usize = 6;
/// Epochs over them (one step per image and epoch).
const EPOCHS: usize = 40;
/// Correct top-1 grasps required of [`IMAGES`] after training.
const MIN_CORRECT: usize = 3;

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
        "model.anchor_scales=[2.0, 4.0, 8.0]".into(),
        "model.trainable_layers=4".into(),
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
    assert!(
        after >= MIN_CORRECT && after > before,
        "the network did not learn: {after}/{IMAGES} correct after training \
         (at least {MIN_CORRECT} required), {before}/{IMAGES} before"
    );
}
