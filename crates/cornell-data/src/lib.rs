//! The grasp datasets for r2grasp: Cornell's and Jacquard's.
//!
//! - [`GraspDataset::open`] reads a Cornell dataset (the release layout or a flat folder: the
//!   `cpos`/`cneg` rectangle files, dropping and counting NaN rectangles, and `z.txt`) or a
//!   Jacquard one ([`jacquard`]: object folders of `N_ID_grasps.txt` lines), detecting which,
//!   and rejects malformed input with errors that name the file and line ([`DataError`]).
//! - [`split`] builds the seeded five-fold image-wise and object-wise cross validation.
//! - [`augment`] is the paper's augmentation (centre crop 320, pad 50, shift ±50, rotate,
//!   resize 512) and the test-time centre crop.
//! - [`depth`]: which channels a run reads ([`depth::InputKind`]) and depth images made
//!   ready for the network (holes filled, normalised per image).
//! - [`synth`] writes a synthetic dataset in the exact Cornell or Jacquard format.
//! - [`draw`] draws grasp rectangles for a person to look at.
//!
//! Geometry (rectangles, angles, IoU) comes from [`grasp_geom`]; see its docs for the one
//! angle convention.

pub mod augment;
mod dataset;
pub mod depth;
pub mod draw;
mod error;
mod id;
pub mod jacquard;
pub mod rect_file;
pub mod split;
pub mod synth;
pub mod z_file;

pub use dataset::{
    DEFAULT_MIN_IMAGE_SIZE, DatasetFormat, DatasetStats, DepthImage, GraspDataset, GraspSample,
    Layout, OpenOptions, SampleFiles, depth_from_tiff_bytes, depth_path_beside, image_dimensions,
    load_depth, load_rgb,
};
pub use error::{DataError, RectLineProblem, Result};
pub use grasp_geom::rng;
pub use id::ImageId;

/// The embedded default dataset, relative to the workspace root.
pub const EMBEDDED_DATASET: &str = "data/cornell-synth";

/// Where the embedded dataset is: `data/cornell-synth` below the current folder when it
/// exists (running from the workspace root, as the README does), else in the workspace this
/// crate was built from.
pub fn embedded_dataset_dir() -> std::path::PathBuf {
    let local = std::path::PathBuf::from(EMBEDDED_DATASET);
    if local.is_dir() {
        local
    } else {
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../..")
            .join(EMBEDDED_DATASET)
    }
}
