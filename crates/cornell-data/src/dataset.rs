//! Finding and reading a grasp dataset on disk: Cornell or Jacquard, one interface.
//!
//! Cornell: two layouts are accepted, the release (`01` … `10` folders of `pcdNNNN*` files)
//! and a flat folder of `pcdNNNN*` files. Per image: `pcdNNNNr.png` (RGB), `pcdNNNNcpos.txt`
//! and `pcdNNNNcneg.txt` (required), `pcdNNNNd.tiff` (optional float32 depth in metres).
//! `z.txt` at the dataset root (or given explicitly) maps images to objects.
//!
//! Jacquard ([`crate::jacquard`]): object folders of `N_ID_*` files, directly in the dataset
//! folder or in the release's parts; the object of an image is its folder.
//!
//! Either way the result is a [`GraspDataset`]: samples with ids, names, files, sizes and
//! parsed positive (and, for Cornell, negative) rectangles, and an image → object map, so the
//! splits, the training and the evaluation never ask which format it was.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use grasp_geom::GraspRect;
use image::RgbImage;

use crate::ImageId;
use crate::error::{DataError, Result};
use crate::jacquard::{JacquardFile, read_grasps_file};
use crate::rect_file::read_rect_file;
use crate::z_file::{ObjectInfo, ObjectMap, read_z_file};

/// Which format a dataset folder is in (`data.format`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DatasetFormat {
    /// Detect it from the files: Cornell's `pcdNNNN*` names or Jacquard's `N_ID_grasps.txt`.
    #[default]
    Auto,
    /// The Cornell Grasp Dataset.
    Cornell,
    /// The Jacquard dataset.
    Jacquard,
}

impl DatasetFormat {
    /// Every value, in the order the docs list them.
    pub const ALL: [DatasetFormat; 3] = [
        DatasetFormat::Auto,
        DatasetFormat::Cornell,
        DatasetFormat::Jacquard,
    ];

    /// The config name: `auto`, `cornell`, `jacquard`.
    pub fn name(self) -> &'static str {
        match self {
            DatasetFormat::Auto => "auto",
            DatasetFormat::Cornell => "cornell",
            DatasetFormat::Jacquard => "jacquard",
        }
    }
}

impl std::str::FromStr for DatasetFormat {
    type Err = DataError;

    fn from_str(s: &str) -> Result<Self> {
        DatasetFormat::ALL
            .into_iter()
            .find(|f| f.name() == s)
            .ok_or_else(|| {
                DataError::Input(format!(
                    "unknown dataset format `{s}` (expected one of: {})",
                    DatasetFormat::ALL.map(DatasetFormat::name).join(", ")
                ))
            })
    }
}

impl std::fmt::Display for DatasetFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The side of the centre crop every image must hold (the paper crops 320x320).
pub const DEFAULT_MIN_IMAGE_SIZE: u32 = 320;

/// How to open a dataset.
#[derive(Debug, Clone)]
pub struct OpenOptions {
    /// Images smaller than this on either side are rejected (the centre crop size).
    pub min_image_size: u32,
    /// Where z.txt is; `None` looks for `z.txt` in the dataset root and goes on without it.
    /// (Cornell only: Jacquard's objects are its folders.)
    pub z_file: Option<PathBuf>,
    /// The format; [`DatasetFormat::Auto`] detects it.
    pub format: DatasetFormat,
}

impl Default for OpenOptions {
    fn default() -> Self {
        OpenOptions {
            min_image_size: DEFAULT_MIN_IMAGE_SIZE,
            z_file: None,
            format: DatasetFormat::Auto,
        }
    }
}

/// How the dataset directory is organised.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Layout {
    /// The release: numbered folders (`01` … `10`).
    Release {
        /// The folder names found, sorted.
        folders: Vec<String>,
    },
    /// All files directly in the dataset directory.
    Flat,
    /// Jacquard object folders, directly in the dataset directory (`parts` empty) or in the
    /// release's part folders.
    Jacquard {
        /// The part folders found, sorted (empty when the objects are directly below).
        parts: Vec<String>,
        /// The number of object folders.
        objects: usize,
    },
}

/// The files of one image.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SampleFiles {
    /// The colour image: `pcdNNNNr.png`, `N_ID_RGB.png`.
    pub image: PathBuf,
    /// The positive labels: `pcdNNNNcpos.txt`, `N_ID_grasps.txt`.
    pub labels: PathBuf,
    /// The negative labels: `pcdNNNNcneg.txt` (Jacquard has none).
    pub negative_labels: Option<PathBuf>,
    /// The depth image, when present: `pcdNNNNd.tiff`, `N_ID_perfect_depth.tiff`.
    pub depth: Option<PathBuf>,
}

/// One labelled image (labels parsed, pixels not loaded).
#[derive(Debug, Clone, PartialEq)]
pub struct GraspSample {
    /// The image id: Cornell's number (`pcd0100` is 100); for Jacquard the position in the
    /// dataset's sorted order.
    pub id: ImageId,
    /// The name predictions files and messages use: `pcd0100`; Jacquard's `N_ID`.
    pub name: String,
    /// Its files.
    pub files: SampleFiles,
    /// Image width in pixels (from the PNG header).
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Positive (graspable) rectangles: the ground truth.
    pub positives: Vec<GraspRect>,
    /// Negative rectangles.
    pub negatives: Vec<GraspRect>,
    /// Positive rectangles dropped because they held NaN.
    pub dropped_nan_pos: usize,
    /// Negative rectangles dropped because they held NaN.
    pub dropped_nan_neg: usize,
}

/// Totals over a dataset.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct DatasetStats {
    /// Number of images.
    pub images: usize,
    /// Valid positive rectangles.
    pub positives: usize,
    /// Valid negative rectangles.
    pub negatives: usize,
    /// Positive rectangles dropped for NaN.
    pub dropped_nan_pos: usize,
    /// Negative rectangles dropped for NaN.
    pub dropped_nan_neg: usize,
    /// Images with a depth TIFF.
    pub with_depth: usize,
    /// Distinct objects per z.txt, when there is one.
    pub objects: Option<usize>,
}

/// A float32 depth image (metres), row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `height * width` values, row-major.
    pub data: Vec<f32>,
}

/// An opened dataset, Cornell or Jacquard: every image's labels parsed and validated.
#[derive(Debug, Clone)]
pub struct GraspDataset {
    root: PathBuf,
    format: DatasetFormat,
    layout: Layout,
    samples: Vec<GraspSample>,
    objects: Option<ObjectMap>,
    z_path: Option<PathBuf>,
    by_name: BTreeMap<String, ImageId>,
}

#[derive(Default)]
struct FoundFiles {
    image: Option<PathBuf>,
    cpos: Option<PathBuf>,
    cneg: Option<PathBuf>,
    depth: Option<PathBuf>,
}

/// Splits `pcd0100cpos.txt` into (100, "cpos.txt").
fn classify(name: &str) -> Option<(ImageId, &str)> {
    let rest = name.strip_prefix("pcd")?;
    let digits = rest.bytes().take_while(u8::is_ascii_digit).count();
    if digits != 4 {
        return None;
    }
    let id: u32 = rest[..digits].parse().ok()?;
    let suffix = &rest[digits..];
    matches!(suffix, "r.png" | "cpos.txt" | "cneg.txt" | "d.tiff").then_some((ImageId(id), suffix))
}

fn read_dir_sorted(dir: &Path) -> Result<Vec<(String, PathBuf, bool)>> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(DataError::io(dir))? {
        let entry = entry.map_err(DataError::io(dir))?;
        let path = entry.path();
        let is_dir = path.is_dir();
        out.push((
            entry.file_name().to_string_lossy().into_owned(),
            path,
            is_dir,
        ));
    }
    out.sort();
    Ok(out)
}

/// Whether a folder's entries include a Cornell file (`pcdNNNN…`).
fn holds_cornell_files(entries: &[(String, PathBuf, bool)]) -> bool {
    entries.iter().any(|(n, _, d)| !d && classify(n).is_some())
}

/// Whether an entry is one of the release's numbered folders (`01` … `10`).
fn is_release_folder(name: &str, is_dir: bool) -> bool {
    is_dir && name.len() == 2 && name.bytes().all(|b| b.is_ascii_digit())
}

/// Whether a folder holds Cornell files, directly or in a numbered release folder.
fn looks_like_cornell(top: &[(String, PathBuf, bool)]) -> Result<bool> {
    if holds_cornell_files(top) {
        return Ok(true);
    }
    for (name, path, is_dir) in top {
        if is_release_folder(name, *is_dir) && holds_cornell_files(&read_dir_sorted(path)?) {
            return Ok(true);
        }
    }
    Ok(false)
}

/// The Jacquard folders found below a dataset folder.
struct JacquardFolders {
    /// Each object folder as (its path relative to the dataset folder, its path), sorted.
    objects: Vec<(String, PathBuf)>,
    /// The part folders holding object folders, sorted.
    parts: Vec<String>,
}

/// The Jacquard object folders at or below `dir` (itself, its subfolders, their subfolders).
fn jacquard_folders(dir: &Path) -> Result<JacquardFolders> {
    let has_grasps = |entries: &[(String, PathBuf, bool)]| {
        entries.iter().any(|(n, _, d)| {
            !d && matches!(
                crate::jacquard::classify_name(n),
                Some((_, JacquardFile::Grasps | JacquardFile::Rgb))
            )
        })
    };
    let mut objects = Vec::new();
    let mut parts = Vec::new();
    let top = read_dir_sorted(dir)?;
    if has_grasps(&top) {
        let name = dir
            .file_name()
            .map_or_else(|| ".".into(), |n| n.to_string_lossy().into_owned());
        objects.push((name, dir.to_path_buf()));
    }
    for (name, path, is_dir) in &top {
        if !*is_dir {
            continue;
        }
        let entries = read_dir_sorted(path)?;
        if has_grasps(&entries) {
            objects.push((name.clone(), path.clone()));
            continue;
        }
        let mut in_part = false;
        for (sub, sub_path, sub_dir) in &entries {
            if *sub_dir && has_grasps(&read_dir_sorted(sub_path)?) {
                objects.push((format!("{name}/{sub}"), sub_path.clone()));
                in_part = true;
            }
        }
        if in_part {
            parts.push(name.clone());
        }
    }
    Ok(JacquardFolders { objects, parts })
}

impl GraspDataset {
    /// Opens a dataset: finds its format ([`OpenOptions::format`], detected by default) and
    /// layout, parses every label file, reads every image header (size check) and the object
    /// map (Cornell's z.txt; Jacquard's folders). Pixels are loaded later, one image at a time.
    pub fn open(dir: &Path, options: &OpenOptions) -> Result<Self> {
        if !dir.exists() {
            return Err(DataError::Layout {
                dir: dir.to_path_buf(),
                message: "does not exist (expected a Cornell dataset folder: the release's 01..10 folders, \
                          or a folder of pcdNNNNr.png + pcdNNNNcpos.txt + pcdNNNNcneg.txt files; \
                          or a Jacquard folder of object folders holding N_ID_RGB.png + N_ID_grasps.txt)"
                    .into(),
            });
        }
        if !dir.is_dir() {
            return Err(DataError::Layout {
                dir: dir.to_path_buf(),
                message: "is not a directory".into(),
            });
        }
        let mut dataset = match options.format {
            DatasetFormat::Auto => {
                let top = read_dir_sorted(dir)?;
                if looks_like_cornell(&top)? {
                    Self::open_cornell(dir, options)?
                } else {
                    // Walked once: the folders found decide the format and are then read.
                    let folders = jacquard_folders(dir)?;
                    if folders.objects.is_empty() {
                        return Err(Self::nothing_found(dir, &top, DatasetFormat::Auto));
                    }
                    Self::open_jacquard(dir, folders, options)?
                }
            }
            DatasetFormat::Jacquard => {
                let folders = jacquard_folders(dir)?;
                if folders.objects.is_empty() {
                    return Err(Self::nothing_found(
                        dir,
                        &read_dir_sorted(dir)?,
                        DatasetFormat::Jacquard,
                    ));
                }
                Self::open_jacquard(dir, folders, options)?
            }
            DatasetFormat::Cornell => Self::open_cornell(dir, options)?,
        };
        dataset.by_name = dataset
            .samples
            .iter()
            .map(|s| (s.name.clone(), s.id))
            .collect();
        Ok(dataset)
    }

    fn nothing_found(
        dir: &Path,
        top: &[(String, PathBuf, bool)],
        format: DatasetFormat,
    ) -> DataError {
        const CORNELL: &str = "Cornell's pcdNNNNr.png with pcdNNNNcpos.txt and pcdNNNNcneg.txt, \
                               directly in this folder or in the release's numbered folders 01..10";
        const JACQUARD: &str = "Jacquard's object folders of N_ID_RGB.png with N_ID_grasps.txt \
                                (this folder, its subfolders, or the folders of its part folders)";
        let (what, expected) = match format {
            DatasetFormat::Cornell => ("Cornell", CORNELL.to_string()),
            DatasetFormat::Jacquard => ("Jacquard", JACQUARD.to_string()),
            DatasetFormat::Auto => ("Cornell or Jacquard", format!("{CORNELL}, or {JACQUARD}")),
        };
        let seen: Vec<&str> = top.iter().take(5).map(|(n, _, _)| n.as_str()).collect();
        DataError::Layout {
            dir: dir.to_path_buf(),
            message: format!(
                "no {what} images found: expected {expected}; found {} entr{}{}",
                top.len(),
                if top.len() == 1 { "y" } else { "ies" },
                if seen.is_empty() {
                    String::new()
                } else {
                    format!(
                        " ({}{})",
                        seen.join(", "),
                        if top.len() > 5 { ", …" } else { "" }
                    )
                }
            ),
        }
    }

    /// Reads the object folders `jacquard_folders` found below `dir` (at least one).
    fn open_jacquard(dir: &Path, found: JacquardFolders, options: &OpenOptions) -> Result<Self> {
        let JacquardFolders {
            objects: folders,
            parts,
        } = found;
        let mut samples = Vec::new();
        let mut objects = ObjectMap::default();
        let mut seen: BTreeMap<String, PathBuf> = BTreeMap::new();
        for (object, (rel, folder)) in folders.iter().enumerate() {
            // scene name → (number, files)
            let mut scenes: BTreeMap<String, (u64, FoundFiles)> = BTreeMap::new();
            for (name, path, is_dir) in read_dir_sorted(folder)? {
                if is_dir {
                    continue;
                }
                let Some((scene, kind)) = crate::jacquard::classify_name(&name) else {
                    continue;
                };
                if matches!(kind, JacquardFile::StereoDepth | JacquardFile::Mask) {
                    continue;
                }
                let n: u64 = scene
                    .split_once('_')
                    .and_then(|(n, _)| n.parse().ok())
                    .unwrap_or(u64::MAX);
                let slot = &mut scenes
                    .entry(scene.to_string())
                    .or_insert((n, FoundFiles::default()))
                    .1;
                let field = match kind {
                    JacquardFile::Rgb => &mut slot.image,
                    JacquardFile::Grasps => &mut slot.cpos,
                    _ => &mut slot.depth,
                };
                *field = Some(path);
            }
            let mut scenes: Vec<(String, (u64, FoundFiles))> = scenes.into_iter().collect();
            scenes.sort_by(|a, b| (a.1.0, &a.0).cmp(&(b.1.0, &b.0)));
            for (scene, (_, f)) in scenes {
                let here = folder.join(format!("{scene}{}", crate::jacquard::RGB_SUFFIX));
                if let Some(previous) = seen.insert(scene.clone(), here.clone()) {
                    return Err(DataError::Layout {
                        dir: dir.to_path_buf(),
                        message: format!(
                            "image {scene} appears twice: {} and {}",
                            previous.display(),
                            here.display()
                        ),
                    });
                }
                let id = ImageId(samples.len() as u32);
                let image = f.image.ok_or_else(|| DataError::MissingImage {
                    labels: f.cpos.clone().or(f.depth.clone()).expect("one file"),
                    expected: here.clone(),
                })?;
                let labels = f.cpos.ok_or_else(|| DataError::MissingLabels {
                    image: image.clone(),
                    expected: folder.join(format!("{scene}{}", crate::jacquard::GRASPS_SUFFIX)),
                })?;
                let positives = read_grasps_file(&labels)?;
                let (width, height) = checked_size(&image, options)?;
                samples.push(GraspSample {
                    id,
                    name: scene,
                    files: SampleFiles {
                        image,
                        labels,
                        negative_labels: None,
                        depth: f.depth,
                    },
                    width,
                    height,
                    positives,
                    negatives: Vec::new(),
                    dropped_nan_pos: 0,
                    dropped_nan_neg: 0,
                });
                objects.by_image.insert(
                    id,
                    ObjectInfo {
                        object: object as u32,
                        description: rel.clone(),
                        background: 0,
                    },
                );
            }
        }
        Ok(GraspDataset {
            root: dir.to_path_buf(),
            format: DatasetFormat::Jacquard,
            layout: Layout::Jacquard {
                parts,
                objects: folders.len(),
            },
            samples,
            objects: Some(objects),
            z_path: None,
            by_name: BTreeMap::new(),
        })
    }

    fn open_cornell(dir: &Path, options: &OpenOptions) -> Result<Self> {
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
                    "r.png" => &mut slot.image,
                    "cpos.txt" => &mut slot.cpos,
                    "cneg.txt" => &mut slot.cneg,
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
            return Err(Self::nothing_found(dir, &top, DatasetFormat::Cornell));
        }
        let layout = if folders.is_empty() {
            Layout::Flat
        } else {
            Layout::Release { folders }
        };

        let mut samples = Vec::with_capacity(found.len());
        for (id, f) in found {
            samples.push(Self::load_sample(id, f, options)?);
        }

        let z_path = match &options.z_file {
            Some(p) => Some(p.clone()),
            None => Some(dir.join("z.txt")).filter(|p| p.is_file()),
        };
        let objects = z_path.as_deref().map(read_z_file).transpose()?;
        Ok(GraspDataset {
            root: dir.to_path_buf(),
            format: DatasetFormat::Cornell,
            layout,
            samples,
            objects,
            z_path,
            by_name: BTreeMap::new(),
        })
    }

    fn load_sample(id: ImageId, f: FoundFiles, options: &OpenOptions) -> Result<GraspSample> {
        // Name the missing file next to one that exists, so the message points at the folder.
        let anchor = f
            .cpos
            .clone()
            .or(f.cneg.clone())
            .or(f.image.clone())
            .or(f.depth.clone())
            .expect("at least one file");
        let sibling = |suffix: &str| anchor.with_file_name(format!("{id}{suffix}"));
        let image = match f.image {
            Some(p) => p,
            None => {
                return Err(DataError::MissingImage {
                    labels: anchor.clone(),
                    expected: sibling("r.png"),
                });
            }
        };
        let cpos = f.cpos.ok_or_else(|| DataError::MissingLabels {
            image: image.clone(),
            expected: sibling("cpos.txt"),
        })?;
        let cneg = f.cneg.ok_or_else(|| DataError::MissingLabels {
            image: image.clone(),
            expected: sibling("cneg.txt"),
        })?;

        let pos = read_rect_file(&cpos)?;
        if pos.rects.is_empty() && pos.dropped_nan == 0 {
            return Err(DataError::EmptyRectFile { path: cpos });
        }
        // An empty cneg is a legitimate "no negatives labelled".
        let neg = read_rect_file(&cneg)?;

        let (width, height) = checked_size(&image, options)?;
        Ok(GraspSample {
            id,
            name: id.to_string(),
            files: SampleFiles {
                image,
                labels: cpos,
                negative_labels: Some(cneg),
                depth: f.depth,
            },
            width,
            height,
            positives: pos.rects,
            negatives: neg.rects,
            dropped_nan_pos: pos.dropped_nan,
            dropped_nan_neg: neg.dropped_nan,
        })
    }

    /// The dataset directory.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The format it was read as (never [`DatasetFormat::Auto`]).
    pub fn format(&self) -> DatasetFormat {
        self.format
    }

    /// The id of the image called `name`: its [`GraspSample::name`] (`pcd0100`, Jacquard's
    /// `N_ID`); Cornell also takes `0100`.
    pub fn find(&self, name: &str) -> Result<ImageId> {
        let unknown = || DataError::UnknownImage {
            id: name.to_string(),
            dir: self.root.clone(),
        };
        if let Some(id) = self.by_name.get(name) {
            return Ok(*id);
        }
        if self.format == DatasetFormat::Cornell {
            let id: ImageId = name.parse().map_err(|_| unknown())?;
            return self.get(id).map(|s| s.id).map_err(|_| unknown());
        }
        Err(unknown())
    }

    /// The layout found.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// All images, sorted by id.
    pub fn samples(&self) -> &[GraspSample] {
        &self.samples
    }

    /// All image ids, sorted.
    pub fn ids(&self) -> Vec<ImageId> {
        self.samples.iter().map(|s| s.id).collect()
    }

    /// One image by id.
    pub fn get(&self, id: ImageId) -> Result<&GraspSample> {
        self.samples
            .binary_search_by_key(&id, |s| s.id)
            .map(|i| &self.samples[i])
            .map_err(|_| DataError::UnknownImage {
                id: id.to_string(),
                dir: self.root.clone(),
            })
    }

    /// The image → object map: Cornell's z.txt, when the dataset has one; Jacquard's
    /// folders (the object's description is its folder).
    pub fn objects(&self) -> Option<&ObjectMap> {
        self.objects.as_ref()
    }

    /// Where z.txt was read from.
    pub fn z_path(&self) -> Option<&Path> {
        self.z_path.as_deref()
    }

    /// Totals.
    pub fn stats(&self) -> DatasetStats {
        let mut s = DatasetStats {
            images: self.samples.len(),
            objects: self.objects.as_ref().map(ObjectMap::num_objects),
            ..Default::default()
        };
        for x in &self.samples {
            s.positives += x.positives.len();
            s.negatives += x.negatives.len();
            s.dropped_nan_pos += x.dropped_nan_pos;
            s.dropped_nan_neg += x.dropped_nan_neg;
            s.with_depth += usize::from(x.files.depth.is_some());
        }
        s
    }

    /// Decodes every image fully (headers were checked at open; this catches truncated or
    /// corrupt pixel data). Returns the first failure.
    pub fn verify_images(&self) -> Result<()> {
        for s in &self.samples {
            load_rgb(&s.files.image)?;
        }
        Ok(())
    }
}

/// An image's size from its header, refused when smaller than the crop.
fn checked_size(image: &Path, options: &OpenOptions) -> Result<(u32, u32)> {
    let (width, height) = image_dimensions(image)?;
    if width < options.min_image_size || height < options.min_image_size {
        return Err(DataError::ImageTooSmall {
            path: image.to_path_buf(),
            width,
            height,
            min: options.min_image_size,
        });
    }
    Ok((width, height))
}

/// Reads an image's size from its header, without decoding pixels.
pub fn image_dimensions(path: &Path) -> Result<(u32, u32)> {
    let reader = image::ImageReader::open(path).map_err(DataError::io(path))?;
    let reader = reader.with_guessed_format().map_err(DataError::io(path))?;
    reader
        .into_dimensions()
        .map_err(|e| DataError::ImageDecode {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
}

/// Decodes an image file to 8-bit RGB.
pub fn load_rgb(path: &Path) -> Result<RgbImage> {
    let reader = image::ImageReader::open(path).map_err(DataError::io(path))?;
    let reader = reader.with_guessed_format().map_err(DataError::io(path))?;
    let img = reader.decode().map_err(|e| DataError::ImageDecode {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    Ok(img.into_rgb8())
}

impl GraspSample {
    /// Decodes this sample's RGB image.
    pub fn load_image(&self) -> Result<RgbImage> {
        load_rgb(&self.files.image)
    }

    /// Decodes this sample's depth image, if it has one.
    pub fn load_depth(&self) -> Result<Option<DepthImage>> {
        self.files.depth.as_deref().map(load_depth).transpose()
    }

    /// The raw depth image (metres) an input of `kind` reads: `None` for `rgb`, which never
    /// opens a depth file; an error naming the missing `pcdNNNNd.tiff` (Jacquard's
    /// `N_ID_perfect_depth.tiff`) when `kind` needs it and the dataset has none for this image.
    pub fn depth_for(&self, kind: crate::depth::InputKind) -> Result<Option<DepthImage>> {
        if !kind.uses_depth() {
            return Ok(None);
        }
        let Some(path) = &self.files.depth else {
            // Every sample's image has one of the two names depth_path_beside knows.
            let expected =
                depth_path_beside(&self.files.image).unwrap_or_else(|| self.files.image.clone());
            return Err(DataError::Input(format!(
                "{}: no such depth image; data.input = \"{kind}\" reads one for every image",
                expected.display()
            )));
        };
        load_depth(path).map(Some)
    }
}

/// Where a dataset keeps the depth image of a colour image: Cornell's `pcdNNNNd.tiff` beside
/// `pcdNNNNr.png` (any `…r.png` → `…d.tiff`), Jacquard's `N_ID_perfect_depth.tiff` beside
/// `N_ID_RGB.png`; `None` for a file of neither name.
pub fn depth_path_beside(image: &Path) -> Option<PathBuf> {
    let name = image.file_name()?.to_str()?;
    if let Some((scene, JacquardFile::Rgb)) = crate::jacquard::classify_name(name) {
        return Some(
            image.with_file_name(format!("{scene}{}", crate::jacquard::PERFECT_DEPTH_SUFFIX)),
        );
    }
    let stem = name.strip_suffix("r.png")?;
    Some(image.with_file_name(format!("{stem}d.tiff")))
}

/// Decodes a single-channel float32 TIFF depth image (ggcnn's `pcdNNNNd.tiff`, Jacquard's
/// `N_ID_perfect_depth.tiff`).
pub fn load_depth(path: &Path) -> Result<DepthImage> {
    let file = std::fs::File::open(path).map_err(DataError::io(path))?;
    decode_depth(std::io::BufReader::new(file)).map_err(|message| DataError::Depth {
        path: path.to_path_buf(),
        message,
    })
}

/// Decodes a single-channel float32 TIFF depth image from memory (an upload); the error says
/// what is wrong with it.
pub fn depth_from_tiff_bytes(bytes: &[u8]) -> std::result::Result<DepthImage, String> {
    decode_depth(std::io::Cursor::new(bytes))
}

fn decode_depth<R: std::io::Read + std::io::Seek>(
    reader: R,
) -> std::result::Result<DepthImage, String> {
    let mut dec = tiff::decoder::Decoder::new(reader).map_err(|e| e.to_string())?;
    let (width, height) = dec.dimensions().map_err(|e| e.to_string())?;
    let color = dec.colortype().map_err(|e| e.to_string())?;
    if color != tiff::ColorType::Gray(32) {
        return Err(format!(
            "expected a single-channel float32 depth image, found {color:?}"
        ));
    }
    match dec.read_image().map_err(|e| e.to_string())? {
        tiff::decoder::DecodingResult::F32(data) => Ok(DepthImage {
            width,
            height,
            data,
        }),
        _ => Err("expected float32 samples".into()),
    }
}
