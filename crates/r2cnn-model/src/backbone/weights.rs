//! Loading torchvision ImageNet checkpoints into [`ResNetC4`].
//!
//! Accepts the `resnet50-0676ba61.pth` style files torchvision downloads (a pickled state
//! dict, read by burn-store's PyTorch reader; no Python needed) and `.safetensors` files with
//! the same keys. Get one with torchvision on any machine that has network access:
//!
//! ```text
//! python -c "import torchvision; torchvision.models.resnet50(weights='IMAGENET1K_V1')"
//! # then use ~/.cache/torch/hub/checkpoints/resnet50-0676ba61.pth
//! ```
//!
//! Key mapping: torchvision keys are used as they are, except `downsample.0.*` →
//! `downsample.conv.*` and `downsample.1.*` → `downsample.bn.*`. `layer4.*`, `fc.*` and
//! `*.num_batches_tracked` are not part of C4 and are ignored. Any other difference — a key
//! the backbone needs that the file lacks, a tensor of the wrong shape, a key the file has
//! that the backbone does not know — is an error that lists the keys.

use std::path::{Path, PathBuf};

use burn::store::{
    ApplyError, ApplyResult, KeyRemapper, ModuleSnapshot, ModuleStore, PyTorchToBurnAdapter,
    PytorchStore, SafetensorsStore,
};

use super::ResNetC4;

/// Why a checkpoint could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum WeightsError {
    /// The file could not be read or parsed.
    #[error("{}: cannot read checkpoint: {message}", path.display())]
    Read {
        /// The checkpoint.
        path: PathBuf,
        /// The reader's message.
        message: String,
    },
    /// The file extension is neither `.pth`/`.pt` nor `.safetensors`.
    #[error("{}: unknown checkpoint format (expected .pth, .pt or .safetensors)", path.display())]
    UnknownFormat {
        /// The checkpoint.
        path: PathBuf,
    },
    /// Keys missing, tensors of the wrong shape, or keys nobody expected.
    #[error("{}: checkpoint does not fit {model}:{}", path.display(), details(missing, mismatched, unexpected))]
    Mismatch {
        /// The checkpoint.
        path: PathBuf,
        /// The model it was loaded into.
        model: String,
        /// Backbone keys the file lacks.
        missing: Vec<String>,
        /// `key: expected …, found …` lines.
        mismatched: Vec<String>,
        /// File keys the backbone does not have (other than the ignored ones).
        unexpected: Vec<String>,
    },
}

fn details(missing: &[String], mismatched: &[String], unexpected: &[String]) -> String {
    let mut s = String::new();
    let mut list = |title: &str, keys: &[String]| {
        if !keys.is_empty() {
            let shown: Vec<&str> = keys.iter().take(20).map(String::as_str).collect();
            let more = if keys.len() > 20 {
                format!(" … and {} more", keys.len() - 20)
            } else {
                String::new()
            };
            s.push_str(&format!(
                " {} {title}: {}{more};",
                keys.len(),
                shown.join(", ")
            ));
        }
    };
    list("missing", missing);
    list("with the wrong shape", mismatched);
    list("unexpected", unexpected);
    s.pop();
    s
}

/// What a successful load did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LoadReport {
    /// Tensors loaded into the backbone.
    pub loaded: usize,
    /// File tensors ignored because C4 does not use them (`layer4.*`, `fc.*`, counters).
    pub ignored: usize,
}

fn ignored_key(key: &str) -> bool {
    key.starts_with("layer4.") || key.starts_with("fc.") || key.ends_with("num_batches_tracked")
}

/// torchvision's names for the projection shortcut (`downsample.0` / `.1`) to ours.
fn torchvision_keys() -> KeyRemapper {
    KeyRemapper::from_patterns(vec![
        (r"\.downsample\.0\.", ".downsample.conv."),
        (r"\.downsample\.1\.", ".downsample.bn."),
    ])
    .expect("the patterns are valid regular expressions")
}

/// Applies `store` to `backbone` (partially: the caller reports what is missing).
fn apply(backbone: &mut ResNetC4, mut store: impl ModuleStore) -> Result<ApplyResult, String> {
    backbone.load_from(&mut store).map_err(|e| e.to_string())
}

/// Loads a torchvision ResNet checkpoint into `backbone` and re-applies its freezing policy.
pub fn load_torchvision(
    mut backbone: ResNetC4,
    path: &Path,
) -> Result<(ResNetC4, LoadReport), WeightsError> {
    let read = |message: String| WeightsError::Read {
        path: path.to_path_buf(),
        message,
    };
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    if !path.is_file() {
        return Err(read("no such file".into()));
    }
    let result: ApplyResult = match ext.as_str() {
        "pth" | "pt" => {
            let store = PytorchStore::from_file(path)
                .remap(torchvision_keys())
                .map_indices_contiguous(false)
                .validate(false)
                .allow_partial(true);
            apply(&mut backbone, store).map_err(read)?
        }
        "safetensors" => {
            let store = SafetensorsStore::from_file(path)
                .with_from_adapter(PyTorchToBurnAdapter)
                .remap(torchvision_keys())
                .map_indices_contiguous(false)
                .validate(false)
                .allow_partial(true);
            apply(&mut backbone, store).map_err(read)?
        }
        _ => {
            return Err(WeightsError::UnknownFormat {
                path: path.to_path_buf(),
            });
        }
    };
    let missing: Vec<String> = result.missing.iter().map(|(k, _)| k.clone()).collect();
    let mismatched: Vec<String> = result
        .errors
        .iter()
        .map(|e| match e {
            ApplyError::ShapeMismatch {
                path,
                expected,
                found,
            } => {
                format!(
                    "{path} (expected {:?}, found {:?})",
                    expected.as_slice(),
                    found.as_slice()
                )
            }
            other => other.to_string(),
        })
        .collect();
    let unexpected: Vec<String> = result
        .unused
        .iter()
        .filter(|k| !ignored_key(k))
        .cloned()
        .collect();
    if !missing.is_empty() || !mismatched.is_empty() || !unexpected.is_empty() {
        return Err(WeightsError::Mismatch {
            path: path.to_path_buf(),
            model: backbone.describe(),
            missing,
            mismatched,
            unexpected,
        });
    }
    let report = LoadReport {
        loaded: result.applied.len(),
        ignored: result.unused.len(),
    };
    Ok((backbone.apply_freezing(), report))
}
