//! The Cornell Grasp Dataset's format.
//!
//! Two layouts are accepted: the release (`01` … `10` folders of `pcdNNNN*` files) and a flat
//! folder of `pcdNNNN*` files. Per image: `pcdNNNNr.png` (RGB), `pcdNNNNcpos.txt` and
//! `pcdNNNNcneg.txt` (required; [`rect_file`]), `pcdNNNNd.tiff` (optional float32 depth in
//! metres). `z.txt` at the dataset root (or given explicitly) maps images to objects
//! ([`z_file`]). An image's id is its number, its name `pcdNNNN`.

pub mod rect_file;
pub mod z_file;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::{Format, Labels, ListedSample, Listing, nothing_found, read_dir_sorted};
use crate::error::{DataError, Result};
use crate::synth::{SynthConfig, SynthSummary};
use crate::{ImageId, Layout, OpenOptions, SampleFiles};
use rect_file::{format_rect_file, read_rect_file};
use z_file::read_z_file;

/// The Cornell format (`cornell`).
pub struct Cornell;

/// The colour image's ending after `pcdNNNN`.
pub const RGB_SUFFIX: &str = "r.png";
/// The positive labels' ending.
pub const CPOS_SUFFIX: &str = "cpos.txt";
/// The negative labels' ending.
pub const CNEG_SUFFIX: &str = "cneg.txt";
/// The depth image's ending.
pub const DEPTH_SUFFIX: &str = "d.tiff";

/// Splits `pcd0100cpos.txt` into (100, "cpos.txt").
fn classify(name: &str) -> Option<(ImageId, &str)> {
    let rest = name.strip_prefix("pcd")?;
    let digits = rest.bytes().take_while(u8::is_ascii_digit).count();
    if digits != 4 {
        return None;
    }
    let id: u32 = rest[..digits].parse().ok()?;
    let suffix = &rest[digits..];
    [RGB_SUFFIX, CPOS_SUFFIX, CNEG_SUFFIX, DEPTH_SUFFIX]
        .contains(&suffix)
        .then_some((ImageId(id), suffix))
}

/// Whether a folder's entries include a Cornell file (`pcdNNNN…`).
fn holds_cornell_files(entries: &[(String, PathBuf, bool)]) -> bool {
    entries.iter().any(|(n, _, d)| !d && classify(n).is_some())
}

/// Whether an entry is one of the release's numbered folders (`01` … `10`).
fn is_release_folder(name: &str, is_dir: bool) -> bool {
    is_dir && name.len() == 2 && name.bytes().all(|b| b.is_ascii_digit())
}

#[derive(Default)]
struct FoundFiles {
    image: Option<PathBuf>,
    cpos: Option<PathBuf>,
    cneg: Option<PathBuf>,
    depth: Option<PathBuf>,
}

impl Format for Cornell {
    fn name(&self) -> &'static str {
        "cornell"
    }

    fn title(&self) -> &'static str {
        "Cornell"
    }

    fn expected(&self) -> &'static str {
        "Cornell's pcdNNNNr.png with pcdNNNNcpos.txt and pcdNNNNcneg.txt, directly in this \
         folder or in the release's numbered folders 01..10"
    }

    fn detect(&self, dir: &Path) -> Result<bool> {
        let top = read_dir_sorted(dir)?;
        if holds_cornell_files(&top) {
            return Ok(true);
        }
        for (name, path, is_dir) in &top {
            if is_release_folder(name, *is_dir) && holds_cornell_files(&read_dir_sorted(path)?) {
                return Ok(true);
            }
        }
        Ok(false)
    }

    fn list(&self, dir: &Path, options: &OpenOptions) -> Result<Listing> {
        let mut found: BTreeMap<ImageId, FoundFiles> = BTreeMap::new();
        let mut folders = Vec::new();
        let top = read_dir_sorted(dir)?;
        let mut scan = |entries: &[(String, PathBuf, bool)]| -> Result<()> {
            for (name, path, is_dir) in entries {
                if *is_dir {
                    continue;
                }
                let Some((id, suffix)) = classify(name) else {
                    continue;
                };
                let slot = found.entry(id).or_default();
                let field = match suffix {
                    RGB_SUFFIX => &mut slot.image,
                    CPOS_SUFFIX => &mut slot.cpos,
                    CNEG_SUFFIX => &mut slot.cneg,
                    _ => &mut slot.depth,
                };
                if let Some(previous) = field.replace(path.clone()) {
                    return Err(DataError::Layout {
                        dir: dir.to_path_buf(),
                        message: format!(
                            "{name} appears twice: {} and {}",
                            previous.display(),
                            path.display()
                        ),
                    });
                }
            }
            Ok(())
        };
        scan(&top)?;
        for (name, path, is_dir) in &top {
            if is_release_folder(name, *is_dir) {
                let entries = read_dir_sorted(path)?;
                if holds_cornell_files(&entries) {
                    folders.push(name.clone());
                    scan(&entries)?;
                }
            }
        }
        if found.is_empty() {
            return Err(nothing_found(dir, Some(self)));
        }
        let layout = if folders.is_empty() {
            Layout::Flat
        } else {
            Layout::Release { folders }
        };
        let samples = found
            .into_iter()
            .map(|(id, f)| listed(id, f, options.unlabelled))
            .collect::<Result<_>>()?;
        let objects_file = match &options.z_file {
            Some(p) => Some(p.clone()),
            None => Some(dir.join("z.txt")).filter(|p| p.is_file()),
        };
        let objects = objects_file.as_deref().map(read_z_file).transpose()?;
        Ok(Listing {
            layout,
            samples,
            objects,
            objects_file,
        })
    }

    fn read_labels(&self, files: &SampleFiles) -> Result<Labels> {
        read_label_files(files, false)
    }

    fn read_labels_allowing_empty(&self, files: &SampleFiles) -> Result<Labels> {
        read_label_files(files, true)
    }

    /// `pcdNNNNcpos.txt` and `pcdNNNNcneg.txt` (an empty file for no rectangles).
    fn format_labels(
        &self,
        files: &SampleFiles,
        labels: &Labels,
    ) -> Result<Vec<(PathBuf, String)>> {
        let cneg = files.negative_labels.clone().ok_or_else(|| {
            DataError::Input(format!(
                "{}: no negative label file beside it",
                files.labels.display()
            ))
        })?;
        Ok(vec![
            (files.labels.clone(), format_rect_file(&labels.positives)),
            (cneg, format_rect_file(&labels.negatives)),
        ])
    }

    /// `pcdNNNNr.<ext>` → `pcdNNNN` (any image extension: a re-encoded `pcd0100r.jpg` too).
    fn image_name(&self, file_name: &str) -> Option<String> {
        let stem = Path::new(file_name).file_stem()?.to_str()?;
        let id = stem.strip_suffix('r')?;
        (id.len() == 7 && id.starts_with("pcd") && id[3..].bytes().all(|b| b.is_ascii_digit()))
            .then(|| id.to_string())
    }

    /// Any `…r.png` → `…d.tiff`.
    fn depth_file(&self, image_file_name: &str) -> Option<String> {
        let stem = image_file_name.strip_suffix(RGB_SUFFIX)?;
        Some(format!("{stem}{DEPTH_SUFFIX}"))
    }

    fn depth_naming(&self) -> &'static str {
        "pcdNNNNd.tiff beside pcdNNNNr.png"
    }

    /// `0100` (or `100`) → `pcd0100`.
    fn alias(&self, name: &str) -> Option<String> {
        name.parse::<ImageId>().ok().map(|id| id.to_string())
    }

    fn synthesize(&self, config: &SynthConfig, _side: u32, out: &Path) -> Result<SynthSummary> {
        crate::synth::write_dataset(config, out)
    }
}

/// An image's `cpos` and `cneg` files. An empty `cneg` is a legitimate "no negatives
/// labelled"; a `cpos` without rectangles is refused, unless `allowing_empty` (a labelling
/// tool's image not labelled yet), which also reads a missing file as one without any.
fn read_label_files(files: &SampleFiles, allowing_empty: bool) -> Result<Labels> {
    let read = |p: &Path| {
        if allowing_empty && !p.exists() {
            Ok(Default::default())
        } else {
            read_rect_file(p)
        }
    };
    let pos = read(&files.labels)?;
    if !allowing_empty && pos.rects.is_empty() && pos.dropped_nan == 0 {
        return Err(DataError::EmptyRectFile {
            path: files.labels.clone(),
        });
    }
    let neg = match &files.negative_labels {
        Some(p) => read(p)?,
        None => Default::default(),
    };
    Ok(Labels {
        positives: pos.rects,
        negatives: neg.rects,
        dropped_nan_pos: pos.dropped_nan,
        dropped_nan_neg: neg.dropped_nan,
    })
}

/// One image's files, the missing ones named next to one that exists (so the message points
/// at the folder); with `unlabelled`, missing label files are named beside the image instead
/// of refused.
fn listed(id: ImageId, f: FoundFiles, unlabelled: bool) -> Result<ListedSample> {
    let anchor = f
        .cpos
        .clone()
        .or(f.cneg.clone())
        .or(f.image.clone())
        .or(f.depth.clone())
        .expect("at least one file");
    let sibling = |suffix: &str| anchor.with_file_name(format!("{id}{suffix}"));
    let image = f.image.ok_or_else(|| DataError::MissingImage {
        labels: anchor.clone(),
        expected: sibling(RGB_SUFFIX),
    })?;
    // A file to be written goes beside the image (another label file may sit elsewhere).
    let beside_image = |suffix: &str| image.with_file_name(format!("{id}{suffix}"));
    let label_file = |found: Option<PathBuf>, suffix: &str| match found {
        Some(p) => Ok(p),
        None if unlabelled => Ok(beside_image(suffix)),
        None => Err(DataError::MissingLabels {
            image: image.clone(),
            expected: sibling(suffix),
        }),
    };
    let cpos = label_file(f.cpos, CPOS_SUFFIX)?;
    let cneg = label_file(f.cneg, CNEG_SUFFIX)?;
    Ok(ListedSample {
        id,
        name: id.to_string(),
        files: SampleFiles {
            image,
            labels: cpos,
            negative_labels: Some(cneg),
            depth: f.depth,
        },
    })
}
