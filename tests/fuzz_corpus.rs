//! Replays the fuzz corpus (`fuzz/corpus/<target>/`) through the same entry points the
//! cargo-fuzz targets in `fuzz/fuzz_targets/` call, on stable Rust, so every input the
//! fuzzers kept (and every crash they found, once fixed) is checked in CI without fuzzing.
//! Each input must give Ok or an error, never a panic.

use std::path::Path;

fn corpus(target: &str) -> Vec<(String, Vec<u8>)> {
    let dir = r2grasp_tests::workspace_root()
        .join("fuzz/corpus")
        .join(target);
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    assert!(!files.is_empty(), "{} is empty", dir.display());
    files
        .into_iter()
        .map(|p| (p.display().to_string(), std::fs::read(&p).unwrap()))
        .collect()
}

fn text(bytes: &[u8]) -> Option<&str> {
    std::str::from_utf8(bytes).ok()
}

#[test]
fn rect_file_corpus() {
    for (name, bytes) in corpus("rect_file") {
        if let Some(t) = text(&bytes) {
            let _ = cornell_data::rect_file::parse_rect_file(t, Path::new(&name));
        }
    }
}

#[test]
fn z_file_corpus() {
    for (name, bytes) in corpus("z_file") {
        if let Some(t) = text(&bytes) {
            let _ = cornell_data::z_file::parse_z_file(t, Path::new(&name));
        }
    }
}

#[test]
fn jacquard_grasps_corpus() {
    for (name, bytes) in corpus("jacquard_grasps") {
        if let Some(t) = text(&bytes)
            && let Ok(rects) = cornell_data::jacquard::parse_grasps_file(t, Path::new(&name))
        {
            for r in rects {
                assert!(r.cx.is_finite() && r.cy.is_finite() && r.w >= 0.0 && r.h >= 0.0);
            }
        }
    }
}

#[test]
fn config_overlay_corpus() {
    for (name, bytes) in corpus("config_overlay") {
        if let Some(t) = text(&bytes)
            && let Ok(cfg) = detector::config::TrainConfig::default().overlay_toml(t, &name)
        {
            let _ = cfg.validate();
            let _ = cfg.to_toml();
        }
    }
}

#[test]
fn predictions_corpus() {
    for (name, bytes) in corpus("predictions") {
        if let Some(t) = text(&bytes)
            && let Ok(p) = eval::predictions::Predictions::parse(t, &name)
        {
            for img in &p.images {
                if let Some(top) = eval::predictions::Predictions::top1(&img.grasps) {
                    let _ = top.rect();
                }
            }
        }
    }
}

#[test]
fn checkpoint_corpus() {
    let mut valid = 0;
    for (name, bytes) in corpus("checkpoint") {
        valid += usize::from(
            detector::checkpoint::Checkpoint::from_bytes(&bytes, Path::new(&name)).is_ok(),
        );
    }
    // The hand-made seed `small-valid` is a well-formed checkpoint.
    assert!(valid >= 1);
}

/// The rectangles an import parser returns have finite centres and positive sizes.
fn finite_positive(rects: impl IntoIterator<Item = grasp_geom::GraspRect>) {
    for r in rects {
        assert!(
            r.cx.is_finite() && r.cy.is_finite() && r.w > 0.0 && r.h > 0.0,
            "{r:?}"
        );
    }
}

fn grasps(labels: Vec<cornell_data::import::ParsedLabel>) -> Vec<grasp_geom::GraspRect> {
    labels
        .into_iter()
        .filter_map(|l| l.grasp.map(|g| g.0))
        .collect()
}

#[test]
fn import_parsers_corpus() {
    use cornell_data::import::{csv, cvat, dota, labelme};
    for (name, bytes) in corpus("import_csv") {
        if let Some(Ok(l)) = text(&bytes).map(|t| csv::parse(t, Path::new(&name))) {
            finite_positive(grasps(l));
        }
    }
    for (name, bytes) in corpus("import_cvat") {
        if let Some(Ok(l)) = text(&bytes).map(|t| cvat::parse(t, Path::new(&name))) {
            finite_positive(grasps(l));
        }
    }
    for (name, bytes) in corpus("import_labelme") {
        if let Some(Ok(l)) = text(&bytes).map(|t| labelme::parse(t, Path::new(&name))) {
            finite_positive(grasps(l));
        }
    }
    for (name, bytes) in corpus("import_dota") {
        if let Some(Ok(l)) = text(&bytes).map(|t| dota::parse(t, Path::new(&name))) {
            finite_positive(l.into_iter().map(|g| g.0));
        }
    }
}

/// Camera files, the format told by the text (as for an uploaded `camera` part): a camera
/// returned is a valid one.
#[test]
fn camera_file_corpus() {
    use cornell_data::camera_file::{CameraFormat, parse_camera};
    let mut parsed = 0;
    for (name, bytes) in corpus("camera_file") {
        if let Some(t) = text(&bytes)
            && let Ok(c) = parse_camera(t, CameraFormat::sniff(t), Path::new(&name))
        {
            assert!(c.validate().is_ok(), "{name}");
            parsed += 1;
        }
    }
    // The seeds of the three formats parse (the corpus is not all refusals).
    assert!(parsed >= 3, "{parsed} cameras parsed");
}

/// Depth files, the format told by the bytes (as for an uploaded `depth` part): one reading
/// per pixel, each missing (NaN) or finite and positive.
#[test]
fn depth_file_corpus() {
    use cornell_data::depth_file::{DepthFormat, parse_depth};
    let mut parsed = 0;
    for (name, bytes) in corpus("depth_file") {
        if let Some(format) = DepthFormat::sniff(&bytes)
            && let Ok(d) = parse_depth(&bytes, format, 0.001)
        {
            assert_eq!(
                d.data.len() as u64,
                u64::from(d.width) * u64::from(d.height),
                "{name}"
            );
            assert!(
                d.data
                    .iter()
                    .all(|v| v.is_nan() || (v.is_finite() && *v > 0.0)),
                "{name}"
            );
            parsed += 1;
        }
    }
    // The npy (both dtypes), 16-bit PNG and float TIFF seeds parse.
    assert!(parsed >= 4, "{parsed} depth images parsed");
}

#[test]
fn label_save_corpus() {
    let root = std::env::temp_dir().canonicalize().unwrap();
    for (_, bytes) in corpus("label_save") {
        if let Ok((_, labels)) = labeller::server::parse_save(&bytes) {
            for r in labels.positives.iter().chain(&labels.negatives) {
                let _ = labeller::store::check_rect(r, 640, 480);
            }
        }
        if let Some(t) = text(&bytes)
            && let Ok(p) = labeller::guard::request_path(&root, t)
        {
            assert!(p.starts_with(&root), "{t:?} -> {}", p.display());
        }
    }
}
