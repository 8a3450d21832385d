//! The inference library end to end on the embedded data, without the training loop: a seeded
//! network written as a checkpoint and loaded back detects exactly what the in-memory one
//! does, in ORIGINAL image pixels, and bad input is an error, never a panic.

use std::path::Path;

use burn::prelude::*;
use detector::checkpoint::{Checkpoint, Progress};
use detector::config::TrainConfig;
use detector::{Detector, Which};
use r2cnn_model::input::images_to_tensor;

/// The CI smoke network (ResNet-18 C4, 256 px input, a 320 px centre crop).
fn smoke() -> TrainConfig {
    TrainConfig::default()
        .overlay_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/ci-smoke.toml"))
        .unwrap()
        // Score threshold aside, a random network proposes many grasps: keep them all.
        .set("model.inclined_nms=false")
        .unwrap()
}

fn embedded_image() -> image::RgbImage {
    cornell_data::load_rgb(&cornell_data::embedded_dataset_dir().join("01/pcd0100r.png")).unwrap()
}

#[test]
fn checkpoint_round_trip_detects_the_same_grasps_in_original_pixels() {
    let cfg = smoke();
    let fresh = Detector::init(cfg.clone(), Device::flex(), Some(7));
    let dir = tempfile::tempdir().unwrap();
    let progress = Progress {
        epoch: 1,
        step_in_epoch: 0,
        global_step: 3,
        best_accuracy: -1.0,
    };
    Checkpoint {
        progress: progress.clone(),
        config_toml: cfg.to_toml(),
        model: fresh.weights().unwrap(),
        optim: Vec::new(),
        written_by: None,
    }
    .write(&dir.path().join("last.ckpt"))
    .unwrap();

    // A run directory without best.ckpt falls back to last.ckpt.
    let loaded = Detector::load(dir.path(), Which::BestOrLast, None).unwrap();
    assert_eq!(
        loaded.source(),
        Some(dir.path().join("last.ckpt").as_path())
    );
    assert_eq!(loaded.progress(), Some(&progress));
    assert_eq!(loaded.config(), &cfg);
    assert!(!loaded.inclined_nms());

    let image = embedded_image();
    let a = fresh.detect(&image).unwrap();
    let b = loaded.detect(&image).unwrap();
    assert!(!a.is_empty(), "a random network still scores its proposals");
    assert_eq!(a, b, "the same weights give bit-identical grasps");

    // Original pixels: the test transform is a centre crop of 320 px (ci-smoke's data.crop)
    // resized to 256 (data.out_size), so a grasp at (x, y) in the network's input lies at
    // (x / 0.8 + (W - 320) / 2, y / 0.8 + (H - 320) / 2) in the image, sides / 0.8, the
    // same angle. The network's own output is the reference, mapped by hand here.
    let t = loaded.transform();
    assert_eq!((t.crop, t.pad, t.out_size), (320, 0, 256));
    let item = t.apply(&image, &[], &[]).unwrap();
    let raw = loaded
        .model()
        .forward_infer(images_to_tensor(&[&item.image], loaded.device()));
    assert_eq!(raw.len(), b.len());
    let (ox, oy) = (
        (image.width() as f64 - 320.0) / 2.0,
        (image.height() as f64 - 320.0) / 2.0,
    );
    for (r, g) in raw.iter().zip(&b) {
        let close = |x: f64, y: f64| (x - y).abs() < 1e-6 * (1.0 + y.abs());
        assert!(close(g.rect.cx, r.rect.cx / 0.8 + ox), "{g:?} vs {r:?}");
        assert!(close(g.rect.cy, r.rect.cy / 0.8 + oy), "{g:?} vs {r:?}");
        assert!(close(g.rect.w, r.rect.w / 0.8) && close(g.rect.h, r.rect.h / 0.8));
        assert!(close(g.rect.angle.radians(), r.rect.angle.radians()));
        assert!(close(g.hbox.x1, r.hbox.x1 / 0.8 + ox) && close(g.hbox.y2, r.hbox.y2 / 0.8 + oy));
        assert_eq!(g.score, r.score);
    }
    // Best first.
    assert!(b.windows(2).all(|w| w[0].score >= w[1].score));
}

#[test]
fn inclined_nms_is_a_switch_on_the_same_weights() {
    let mut det = Detector::init(smoke(), Device::flex(), Some(7));
    let image = embedded_image();
    let all = det.detect(&image).unwrap();
    det.set_inclined_nms(true);
    let kept = det.detect(&image).unwrap();
    assert!(det.inclined_nms());
    assert!(!kept.is_empty() && kept.len() <= all.len());
    // NMS keeps the best grasp.
    assert_eq!(kept[0], all[0]);
}

#[test]
fn bad_inputs_are_errors_naming_what_is_wrong() {
    let det = Detector::init(smoke(), Device::flex(), Some(7));
    // Smaller than the 320 px crop.
    let small = image::RgbImage::new(100, 80);
    let e = format!("{:#}", det.detect(&small).unwrap_err());
    assert!(e.contains("100") && e.contains("320"), "{e}");

    let dir = tempfile::tempdir().unwrap();
    let e = format!(
        "{:#}",
        Detector::load(dir.path(), Which::BestOrLast, None)
            .err()
            .unwrap()
    );
    assert!(e.contains("has no best.ckpt or last.ckpt"), "{e}");
    let missing = dir.path().join("nothing-here");
    let e = format!(
        "{:#}",
        Detector::load(&missing, Which::Last, None).err().unwrap()
    );
    assert!(
        e.contains("nothing-here: no such checkpoint file or run directory"),
        "{e}"
    );
    let garbage = dir.path().join("x.ckpt");
    std::fs::write(&garbage, b"not a checkpoint at all").unwrap();
    let e = format!(
        "{:#}",
        Detector::load(&garbage, Which::Last, None).err().unwrap()
    );
    assert!(e.contains("x.ckpt: corrupt checkpoint"), "{e}");
    // An unknown device is named.
    let cfg = smoke();
    Checkpoint {
        progress: Progress {
            epoch: 0,
            step_in_epoch: 0,
            global_step: 0,
            best_accuracy: -1.0,
        },
        config_toml: cfg.to_toml(),
        model: det.weights().unwrap(),
        optim: Vec::new(),
        written_by: None,
    }
    .write(&dir.path().join("last.ckpt"))
    .unwrap();
    let e = format!(
        "{:#}",
        Detector::load(dir.path(), Which::Last, Some("abacus"))
            .err()
            .unwrap()
    );
    assert!(e.contains("abacus"), "{e}");
}
