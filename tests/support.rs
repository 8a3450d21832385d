//! Helpers for the workspace-level tests in this folder.

use std::path::PathBuf;

/// The workspace root (the folder holding the top-level `Cargo.toml`).
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The embedded default dataset shipped in `data/`.
pub fn embedded_dataset() -> PathBuf {
    workspace_root().join("data/cornell-synth")
}
