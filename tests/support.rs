//! Helpers for the workspace-level tests in this folder.

use std::path::PathBuf;

use cornell_data::split::{Folds, SplitConfig, SplitKind};
use cornell_data::{GraspDataset, OpenOptions};

/// The workspace root (the folder holding the top-level `Cargo.toml`).
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The embedded default dataset shipped in `data/`.
pub fn embedded_dataset() -> PathBuf {
    workspace_root().join("data/cornell-synth")
}

/// The embedded dataset, opened with the default options.
pub fn open_embedded() -> GraspDataset {
    GraspDataset::open(&embedded_dataset(), &OpenOptions::default()).expect("embedded data opens")
}

/// Object-wise five folds of `ds` with seed 0 (train's defaults).
pub fn object_folds(ds: &GraspDataset) -> Folds {
    Folds::new(
        &ds.ids(),
        ds.objects(),
        SplitConfig {
            kind: SplitKind::Object,
            num_folds: 5,
            seed: 0,
        },
    )
    .unwrap()
}
