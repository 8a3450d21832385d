//! Helpers of the eval binary's tests: the repository root, running `eval`, a trained run.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

pub fn eval(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_eval"))
        .args(args)
        .current_dir(root())
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

/// A one-step run of the CI smoke network (object-wise fold 2).
pub fn tiny_run(dir: &Path) -> PathBuf {
    tiny_run_with(dir, &[])
}

/// [`tiny_run`] with `key=value` overlays on top, into `dir/run`.
pub fn tiny_run_with(dir: &Path, sets: &[&str]) -> PathBuf {
    let mut cfg = detector::config::TrainConfig::default()
        .overlay_file(&root().join("configs/ci-smoke.toml"))
        .unwrap()
        .set("run.max_steps=1")
        .unwrap()
        .set("data.split=object")
        .unwrap()
        .set("data.fold=2")
        .unwrap();
    for s in sets {
        cfg = cfg.set(s).unwrap();
    }
    let out = dir.join("run");
    train::run::run(
        &cfg,
        &train::run::RunOptions {
            out_dir: out.clone(),
            start: train::run_dir::Start::Fresh,
            quiet: true,
        },
    )
    .unwrap();
    out
}
