//! Detection over many images at once (`eval detect --images`): the images a list of files
//! and folders names, one predictions file in the format `eval score` reads, and an overlay
//! per image on request.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use detector::input::depth_beside;
use detector::{Detector, PoseOptions, PosedGrasp};
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::json;

use crate::predictions::{ImagePredictions, PredictedGrasp, Predictions};
use crate::render::{grasp_label, overlay_labelled};

/// The colour-image extensions a folder is searched for.
pub use cornell_data::format::IMAGE_EXTENSIONS;

/// The image files `args` name: each file as given, each folder searched recursively for
/// [`IMAGE_EXTENSIONS`] (sorted by path; `cornell_data::format::image_files_in`). Depth images
/// (`.tiff`), label files and the files a dataset format calls auxiliary (Jacquard's object
/// masks `N_ID_mask.png`) are not images here. A missing path is an error naming it.
pub fn image_files(args: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for a in args {
        if a.is_dir() {
            files.extend(cornell_data::format::image_files_in(a)?);
        } else if a.is_file() {
            files.push(a.clone());
        } else {
            bail!("{}: no such image file or folder", a.display());
        }
    }
    if files.is_empty() {
        bail!(
            "no images (.{}) in {}",
            IMAGE_EXTENSIONS.join(", ."),
            args.iter()
                .map(|a| a.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    Ok(files)
}

/// The predictions id of an image file: the image's name in its dataset format
/// (Cornell's `pcdNNNNr.png` is `pcdNNNN`, Jacquard's `N_ID_RGB.png` is `N_ID`: the names
/// `eval score` matches against a dataset), any other name its file stem
/// ([`cornell_data::format::image_name_of`]).
pub fn image_id(path: &Path) -> String {
    cornell_data::format::image_name_of(path)
}

/// What [`detect_images`] keeps and draws.
#[derive(Debug, Clone, Default)]
pub struct BatchOptions {
    /// Grasps kept per image, best first (`None`: every detection).
    pub keep: Option<usize>,
    /// Draw this many grasps per image into `OVERLAYS/<id>.png` (with `overlays`).
    pub draw: usize,
    /// The overlays folder (created).
    pub overlays: Option<PathBuf>,
    /// A progress bar on stderr.
    pub progress: bool,
    /// Give each grasp its metric pose (`--camera`).
    pub pose: Option<PoseOptions>,
    /// A folder of depth files named as the images (see [`depth_file_for`]); `None`: the
    /// depth beside each image in its dataset's naming. Read when the network reads depth or
    /// poses are asked for.
    pub depth_dir: Option<PathBuf>,
}

/// The depth file extensions [`depth_file_for`] looks for.
pub const DEPTH_EXTENSIONS: [&str; 4] = ["tiff", "tif", "png", "npy"];

/// The depth file of `image`: in `depth_dir`, the one file named as the image's file stem or
/// its id ([`image_id`]: `pcd0100r.png` → `pcd0100`) with a [`DEPTH_EXTENSIONS`] extension
/// (none or two is an error naming what was looked for); without a folder, the one beside
/// the image in its dataset's naming ([`depth_beside`]).
pub fn depth_file_for(image: &Path, depth_dir: Option<&Path>) -> Result<PathBuf> {
    let Some(dir) = depth_dir else {
        return depth_beside(image);
    };
    let stem = image
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or_default()
        .to_string();
    let mut names = vec![stem];
    let id = image_id(image);
    if !names.contains(&id) {
        names.push(id);
    }
    let candidates: Vec<PathBuf> = names
        .iter()
        .flat_map(|n| {
            DEPTH_EXTENSIONS
                .iter()
                .map(move |e| dir.join(format!("{n}.{e}")))
        })
        .collect();
    let found: Vec<&PathBuf> = candidates.iter().filter(|p| p.is_file()).collect();
    match found.as_slice() {
        [one] => Ok((*one).clone()),
        [] => bail!(
            "{}: no depth file for it in {} (looked for {}.{{{}}})",
            image.display(),
            dir.display(),
            names.join(" or "),
            DEPTH_EXTENSIONS.join(",")
        ),
        many => bail!(
            "{}: {} depth files for it in {} ({}): keep one",
            image.display(),
            many.len(),
            dir.display(),
            many.iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// Detects on one image with its metric poses: the depth read in the camera's unit, the
/// same depth the network reads when it reads depth.
pub fn detect_posed_file(
    detector: &Detector,
    image_path: &Path,
    image: &image::RgbImage,
    depth_path: &Path,
    options: &PoseOptions,
) -> Result<Vec<PosedGrasp>> {
    let depth = cornell_data::depth_file::read_depth(depth_path, options.camera.depth_unit)?;
    detector
        .detect_posed(image, &depth, options)
        .with_context(|| {
            format!(
                "{} with depth {}",
                image_path.display(),
                depth_path.display()
            )
        })
}

/// A grasp as a batch keeps it: the rectangle, its predictions entry and its overlay label.
pub type FoundGrasp = (grasp_geom::GraspRect, PredictedGrasp, String);

/// The predictions entries and overlay labels (score and width in mm) of posed grasps.
pub fn posed_predictions(posed: &[PosedGrasp]) -> Vec<FoundGrasp> {
    posed
        .iter()
        .map(|p| {
            let fields = p.fields();
            let label = grasp_label(p.grasp.score, fields.width_m);
            (
                p.grasp.rect,
                PredictedGrasp::from_rect(&p.grasp.rect, p.grasp.score).with_metric(fields),
                label,
            )
        })
        .collect()
}

/// Detects grasps on every file, in original pixels: one [`Predictions`] entry per image
/// (`id` by [`image_id`]; two files of one id are an error naming both), provenance in
/// `meta`, and an overlay per image on request. A file that does not decode, or is smaller
/// than the config's crop, is an error naming it.
pub fn detect_images(
    detector: &Detector,
    files: &[PathBuf],
    opts: &BatchOptions,
) -> Result<Predictions> {
    let mut seen: BTreeMap<String, &Path> = BTreeMap::new();
    for f in files {
        if let Some(other) = seen.insert(image_id(f), f) {
            bail!(
                "{} and {} are both image {}: one predictions entry per image id",
                other.display(),
                f.display(),
                image_id(f)
            );
        }
    }
    if let Some(dir) = &opts.overlays {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let bar = opts.progress.then(|| {
        let b = ProgressBar::new(files.len() as u64);
        b.set_style(
            ProgressStyle::with_template("detect [{bar:30}] {pos}/{len} {msg} ETA {eta}")
                .expect("template")
                .progress_chars("=> "),
        );
        b
    });
    let mut images = Vec::with_capacity(files.len());
    for f in files {
        let id = image_id(f);
        if let Some(b) = &bar {
            b.set_message(id.clone());
        }
        let image = cornell_data::load_rgb(f)?;
        let found: Vec<FoundGrasp> = match &opts.pose {
            Some(pose) => {
                let depth = depth_file_for(f, opts.depth_dir.as_deref())?;
                posed_predictions(&detect_posed_file(detector, f, &image, &depth, pose)?)
            }
            None => {
                let depth = if detector.input().uses_depth() {
                    Some(cornell_data::load_depth(&depth_file_for(
                        f,
                        opts.depth_dir.as_deref(),
                    )?)?)
                } else {
                    None
                };
                detector
                    .detect_with_depth(&image, depth.as_ref())
                    .with_context(|| format!("detecting on {}", f.display()))?
                    .iter()
                    .map(|g| {
                        (
                            g.rect,
                            PredictedGrasp::from_rect(&g.rect, g.score),
                            grasp_label(g.score, None),
                        )
                    })
                    .collect()
            }
        };
        let kept = opts.keep.unwrap_or(found.len()).min(found.len());
        if let Some(dir) = &opts.overlays {
            let labelled: Vec<_> = found
                .iter()
                .map(|(rect, _, label)| (*rect, label.clone()))
                .collect();
            let path = dir.join(format!("{id}.png"));
            overlay_labelled(&image, &labelled, opts.draw)
                .save(&path)
                .with_context(|| format!("writing {}", path.display()))?;
        }
        images.push(ImagePredictions {
            id,
            grasps: found.into_iter().take(kept).map(|(_, g, _)| g).collect(),
        });
        if let Some(b) = &bar {
            b.inc(1);
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    Ok(Predictions {
        meta: Some(json!({
            "checkpoint": detector.source().map(|p| p.display().to_string()),
            "inclined_nms": detector.inclined_nms(),
            "images": files.len(),
            "camera": opts.pose.as_ref().map(camera_json),
        })),
        images,
    })
}

/// What a batch or the service reports of its camera, gripper and approach.
pub fn camera_json(opts: &PoseOptions) -> serde_json::Value {
    let i = &opts.camera.intrinsics;
    json!({
        "fx": i.fx, "fy": i.fy, "cx": i.cx, "cy": i.cy,
        "width": i.width, "height": i.height,
        "depth_unit": opts.camera.depth_unit,
        "distortion": opts.camera.distortion.is_some(),
        "extrinsics": opts.camera.extrinsics.is_some(),
        "approach": match opts.approach {
            grasp_geom::Approach::OpticalAxis => "optical axis",
            grasp_geom::Approach::SurfaceNormal => "surface normal",
        },
        "gripper": opts.gripper.map(|g| json!({
            "max_opening": g.max_opening, "jaw_width": g.jaw_width, "finger_depth": g.finger_depth,
        })),
        "only_fitting": opts.only_fitting,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_follow_cornell_names_else_the_stem() {
        assert_eq!(image_id(Path::new("data/01/pcd0100r.png")), "pcd0100");
        assert_eq!(image_id(Path::new("cam/frame_0007.jpg")), "frame_0007");
        // Not Cornell's pattern: kept whole.
        assert_eq!(image_id(Path::new("pcd01r.png")), "pcd01r");
        assert_eq!(image_id(Path::new("pcdabcdr.png")), "pcdabcdr");
        assert_eq!(image_id(Path::new("jq/1a2b/3_1a2b_RGB.png")), "3_1a2b");
        assert_eq!(
            image_id(Path::new("jq/1a2b/3_1a2b_mask.png")),
            "3_1a2b_mask"
        );
        assert_eq!(
            depth_beside(Path::new("jq/1a2b/3_1a2b_RGB.png")).unwrap(),
            Path::new("jq/1a2b/3_1a2b_perfect_depth.tiff")
        );
        assert_eq!(
            depth_beside(Path::new("01/pcd0100r.png")).unwrap(),
            Path::new("01/pcd0100d.tiff")
        );
    }

    #[test]
    fn folders_are_searched_for_colour_images_only() {
        let dir = tempfile::tempdir().unwrap();
        let sub = dir.path().join("01");
        std::fs::create_dir(&sub).unwrap();
        for name in [
            "pcd0101r.png",
            "pcd0101d.tiff",
            "pcd0101cpos.txt",
            "b.JPG",
            "0_ab_mask.png",
        ] {
            std::fs::write(sub.join(name), b"x").unwrap();
        }
        std::fs::write(dir.path().join("a.jpeg"), b"x").unwrap();
        let files = image_files(&[dir.path().to_path_buf()]).unwrap();
        let names: Vec<_> = files
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["b.JPG", "pcd0101r.png", "a.jpeg"]);
        let e = format!("{:#}", image_files(&[dir.path().join("nope")]).unwrap_err());
        assert!(e.ends_with("nope: no such image file or folder"), "{e}");
        let empty = tempfile::tempdir().unwrap();
        let e = format!(
            "{:#}",
            image_files(&[empty.path().to_path_buf()]).unwrap_err()
        );
        assert!(e.starts_with("no images (.png, .jpg, .jpeg) in "), "{e}");
    }
}
