//! Checkpoints of every format this build reads, kept as fixtures so that a change that
//! breaks reading them fails CI: `fixtures/format1.ckpt` (the layout before the header carried
//! a format; its config predates `model.rpn_pre_nms_top_n_train`) and `fixtures/format2.ckpt`
//! (today's layout). Both hold the CI smoke run's config (object-wise fold 2), in the flat
//! `[model]` keys of their day (so they pin the migration to the sections too), and small stand-in
//! payloads in place of real weights (a real network's are 27 MB; the weights' own layout is
//! pinned by the model's tests). `cargo test -p detector --test checkpoint_formats --
//! --ignored` regenerates format2.ckpt with the current writer; format1.ckpt is written by
//! hand here as the earlier writer laid it out, and must never be regenerated with a newer
//! layout.

use std::path::{Path, PathBuf};

use detector::checkpoint::{Checkpoint, CheckpointError, FORMAT, Progress};
use detector::config::TrainConfig;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn smoke() -> TrainConfig {
    TrainConfig::default()
        .overlay_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/ci-smoke.toml"))
        .unwrap()
        .set("data.split=object")
        .unwrap()
        .set("data.fold=2")
        .unwrap()
}

fn progress() -> Progress {
    Progress {
        epoch: 1,
        step_in_epoch: 3,
        global_step: 7,
        best_accuracy: 0.5,
    }
}

/// The stand-in payloads.
fn payloads() -> (Vec<u8>, Vec<u8>) {
    (
        (0..600u32).map(|i| (i * 7 % 251) as u8).collect(),
        vec![3; 40],
    )
}

/// Today's config text without the keys added since format 1 (format 1's writer knew only
/// the first 14 `[model]` keys).
fn format1_config_text() -> String {
    let added = [
        "rpn_pre_nms_top_n_train",
        "rpn_pre_nms_top_n_test",
        "rpn_nms_thresh",
        "rpn_fg_iou_thresh",
        "rpn_bg_iou_thresh",
        "rpn_positive_fraction",
        "roi_fg_iou_thresh",
        "roi_bg_iou_thresh",
        "score_thresh",
        "nms_thresh",
        "detections_per_img",
        "lambda_rpn_reg",
        "lambda_hbox",
        "lambda_rbox",
    ];
    smoke()
        .to_toml()
        .lines()
        .filter(|l| !added.iter().any(|k| l.starts_with(&format!("{k} = "))))
        .map(|l| format!("{l}\n"))
        .collect()
}

#[test]
#[ignore = "regenerates fixtures/format2.ckpt"]
fn regenerate_format2_fixture() {
    let (model, optim) = payloads();
    Checkpoint {
        progress: progress(),
        config_toml: smoke().to_toml(),
        model,
        optim,
        written_by: None,
    }
    .write(&fixture("format2.ckpt"))
    .unwrap();
}

/// Writes format1.ckpt as format 1's writer did: magic, header length, a header JSON without
/// `format`/`writer`, the payloads; CRC-32 over config, model and optimiser bytes.
#[test]
#[ignore = "regenerates fixtures/format1.ckpt"]
fn regenerate_format1_fixture() {
    let (model, optim) = payloads();
    let config = format1_config_text();
    let mut h = crc32fast::Hasher::new();
    h.update(config.as_bytes());
    h.update(&model);
    h.update(&optim);
    let header = serde_json::json!({
        "progress": {"epoch": 1, "step_in_epoch": 3, "global_step": 7, "best_accuracy": 0.5},
        "config_toml": config,
        "model_len": model.len(),
        "optim_len": optim.len(),
        "crc32": h.finalize(),
    })
    .to_string();
    let mut bytes = b"R2GCKPT1".to_vec();
    bytes.extend((header.len() as u64).to_le_bytes());
    bytes.extend(header.as_bytes());
    bytes.extend(&model);
    bytes.extend(&optim);
    std::fs::write(fixture("format1.ckpt"), bytes).unwrap();
}

#[test]
fn every_format_this_build_reads() {
    let (model, optim) = payloads();
    for (name, format) in [("format1.ckpt", 1), ("format2.ckpt", 2)] {
        let path = fixture(name);
        let ck = Checkpoint::read(&path).unwrap_or_else(|e| panic!("{e}"));
        let by = ck.written_by.clone().unwrap();
        assert_eq!(by.format, format, "{name}");
        assert_eq!(by.writer.is_empty(), format == 1, "{name}: {by:?}");
        assert_eq!(ck.progress, progress(), "{name}");
        assert_eq!((&ck.model, &ck.optim), (&model, &optim), "{name}");
        let cfg = ck.config(&path).unwrap();
        if format == 1 {
            // Written before rpn_pre_nms_top_n_train existed: it meant the post-NMS count.
            let mut want = smoke();
            want.model.net.rpn.pre_nms_top_n_train = want.model.net.rpn.post_nms_top_n_train;
            assert_eq!(cfg, want);
        } else {
            assert_eq!(cfg, smoke(), "{name}");
        }
    }
    assert_eq!(FORMAT, 2, "a new format needs its own fixture here");
}

#[test]
fn a_newer_format_or_a_renamed_key_is_refused_naming_the_writer() {
    let dir = tempfile::tempdir().unwrap();
    // A format from the future: the header says so, and the file is refused by name.
    let bytes = std::fs::read(fixture("format2.ckpt")).unwrap();
    let needle = b"\"format\":2";
    let at = bytes
        .windows(needle.len())
        .position(|w| w == needle)
        .expect("format field in the header");
    let mut future = bytes.clone();
    future[at + 9] = b'9';
    let path = dir.path().join("future.ckpt");
    std::fs::write(&path, &future).unwrap();
    let e = Checkpoint::read(&path).unwrap_err();
    assert!(
        matches!(e, CheckpointError::NewerFormat { format: 9, .. }),
        "{e}"
    );
    let e = e.to_string();
    assert!(
        e.contains("future.ckpt: checkpoint format 9 (written by r2grasp ")
            && e.contains("newer than this build reads (format 2 and older)"),
        "{e}"
    );
    // A stored config whose key this build no longer has names the key, the file and the
    // checkpoint's format and writer.
    let mut ck = Checkpoint::read(&fixture("format2.ckpt")).unwrap();
    ck.config_toml = ck
        .config_toml
        .replace("[optim]\n", "[optim]\nlearning_rate = 0.1\n");
    let e = ck
        .config(Path::new("old/last.ckpt"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("old/last.ckpt (stored config, checkpoint format 2 written by r2grasp ")
            && e.contains("unknown config key `optim.learning_rate`"),
        "{e}"
    );
}
