//! The table of bad inputs that are not dataset files (those are in
//! `crates/cornell-data/tests/bad_inputs.rs`: NaN rectangle, odd line count, non-numeric
//! token, empty file, missing image, truncated PNG, wrong image size, empty dataset folder,
//! bad z.txt). One test per class; each asserts the message names the file (and line where
//! there is one) and that the call returns an error instead of panicking.

use cornell_data::{GraspDataset, OpenOptions};
use detector::checkpoint::Checkpoint;
use detector::config::TrainConfig;
use eval::predictions::Predictions;
use eval::score::{Protocol, Scope, score};
use r2grasp_tests::{object_folds, open_embedded};
use train::run::{RunOptions, run};

fn smoke() -> TrainConfig {
    let path = r2grasp_tests::workspace_root().join("configs/ci-smoke.toml");
    TrainConfig::default()
        .overlay_file(&path)
        .unwrap()
        .set("run.max_steps=1")
        .unwrap()
        .set("run.validate_every=0")
        .unwrap()
}

/// A one-step smoke run in a temporary directory, and its config.
fn trained() -> (tempfile::TempDir, TrainConfig) {
    let out = tempfile::tempdir().unwrap();
    let cfg = smoke();
    let opts = RunOptions {
        out_dir: out.path().to_path_buf(),
        start: train::run_dir::Start::Fresh,
        quiet: true,
    };
    run(&cfg, &opts).unwrap();
    (out, cfg)
}

#[test]
fn unknown_config_key() {
    let e = TrainConfig::default()
        .overlay_toml("[optim]\nlearnin_rate = 0.1\n", "configs/x.toml")
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "configs/x.toml: unknown config key `optim.learnin_rate`"
    );
}

#[test]
fn wrong_config_type() {
    let e = TrainConfig::default()
        .overlay_toml("[optim]\nepochs = \"many\"\n", "configs/x.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("configs/x.toml: config key `optim.epochs` expects an integer"),
        "{e}"
    );
}

#[test]
fn fold_out_of_range() {
    let e = TrainConfig::default()
        .set("data.fold=6")
        .unwrap()
        .validate()
        .unwrap_err()
        .to_string();
    assert!(e.contains("data.fold") && e.contains('6'), "{e}");
    let ds = open_embedded();
    let folds = object_folds(&ds);
    assert!(folds.test_ids(0).is_err() && folds.test_ids(6).is_err());
}

#[test]
fn dataset_folder_empty() {
    let dir = tempfile::tempdir().unwrap();
    let e = GraspDataset::open(dir.path(), &OpenOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains(&dir.path().display().to_string()), "{e}");
    // Through training: the run stops with the folder named, no panic.
    let cfg = smoke()
        .set(&format!(
            "data.dataset={:?}",
            dir.path().display().to_string()
        ))
        .unwrap();
    let out = tempfile::tempdir().unwrap();
    let e = format!(
        "{:#}",
        run(
            &cfg,
            &RunOptions {
                out_dir: out.path().join("r"),
                start: train::run_dir::Start::Fresh,
                quiet: true
            }
        )
        .unwrap_err()
    );
    assert!(e.contains(&dir.path().display().to_string()), "{e}");
}

#[test]
fn predictions_for_an_unknown_image_id() {
    let ds = open_embedded();
    let p = Predictions::parse(
        r#"{"images": [{"id": "pcd9999", "grasps": [{"x": 1, "y": 2, "w": 3, "h": 4, "angle_deg": 0, "score": 1}]}]}"#,
        "preds.json",
    )
    .unwrap();
    let e = score(&ds, &Scope::All, &p, "preds.json", &Protocol::paper())
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("preds.json: image pcd9999 is not in the dataset"),
        "{e}"
    );
}

#[test]
fn malformed_predictions_file() {
    let e = Predictions::parse(
        "{\"images\": [\n  {\"id\": \"pcd0100\", \"grasps\": [1]}\n]}",
        "preds.json",
    )
    .unwrap_err()
    .to_string();
    assert!(e.starts_with("preds.json:2:"), "{e}");
}

#[test]
fn truncated_checkpoint() {
    let (out, _) = trained();
    let p = out.path().join("last.ckpt");
    let bytes = std::fs::read(&p).unwrap();
    for cut in [0, 7, 16, 100, bytes.len() / 2, bytes.len() - 1] {
        let e = Checkpoint::from_bytes(&bytes[..cut], &p)
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with(&format!("{}: corrupt checkpoint", p.display())),
            "{e}"
        );
    }
}

#[test]
fn checkpoint_from_a_different_architecture() {
    let (out, cfg) = trained();
    let p = out.path().join("last.ckpt");
    let ck = Checkpoint::read(&p).unwrap();
    // The weights of the ci-smoke network into a ResNet-34 with other head widths.
    let other = cfg
        .clone()
        .set("model.backbone.depth=resnet34")
        .unwrap()
        .set("model.roi_heads.hidden=64")
        .unwrap();
    let device = burn::prelude::Device::flex();
    let fresh = detector::network::init_model(&other, &device, None);
    let e = format!(
        "{:#}",
        detector::network::load_model_bytes(fresh, &ck.model, &p).unwrap_err()
    );
    assert!(e.starts_with(&format!("{}: ", p.display())), "{e}");
    assert!(
        e.contains("do not fit this model") || e.contains("loading weights"),
        "{e}"
    );
    // And --resume with another config refuses the checkpoint, naming it.
    let e = format!(
        "{:#}",
        run(
            &other,
            &RunOptions {
                out_dir: out.path().to_path_buf(),
                start: train::run_dir::Start::Resume,
                quiet: true
            }
        )
        .unwrap_err()
    );
    assert!(
        e.contains("last.ckpt: was made with a different config"),
        "{e}"
    );
}

#[test]
fn run_directory_that_is_a_file() {
    // A run directory that cannot be created stops the run before any work, naming it.
    let f = tempfile::NamedTempFile::new().unwrap();
    let e = format!(
        "{:#}",
        run(
            &smoke(),
            &RunOptions {
                out_dir: f.path().join("run"),
                start: train::run_dir::Start::Fresh,
                quiet: true
            }
        )
        .unwrap_err()
    );
    assert!(e.contains(&f.path().display().to_string()), "{e}");
}

#[test]
fn checkpoint_that_cannot_be_written_keeps_the_good_one() {
    // A run with a good last.ckpt; then its temp file cannot be created (a folder sits
    // where it would go — what a full disk or a permission change does to the write).
    let out = tempfile::tempdir().unwrap();
    let cfg = smoke().set("run.max_steps=2").unwrap();
    let first = cfg.clone().set("run.max_steps=1").unwrap();
    let opts = |resume: bool| RunOptions {
        out_dir: out.path().to_path_buf(),
        start: if resume {
            train::run_dir::Start::Resume
        } else {
            train::run_dir::Start::Fresh
        },
        quiet: true,
    };
    run(&first, &opts(false)).unwrap();
    let last = out.path().join("last.ckpt");
    // Resume under the longer cap (the config must match the checkpoint's).
    let ck = Checkpoint::read(&last).unwrap();
    Checkpoint {
        config_toml: cfg.to_toml(),
        ..ck
    }
    .write(&last)
    .unwrap();
    let good = std::fs::read(&last).unwrap();
    // A folder where the checkpoint's temporary file would go: the write fails.
    std::fs::create_dir(detector::layout::temporary_path(&last)).unwrap();
    let e = format!("{:#}", run(&cfg, &opts(true)).unwrap_err());
    assert!(e.contains("last.ckpt"), "{e}");
    assert_eq!(
        std::fs::read(&last).unwrap(),
        good,
        "the good checkpoint was replaced"
    );
}
