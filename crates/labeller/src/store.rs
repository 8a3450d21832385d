//! A dataset's images and their label files, as the labelling page reads and writes them.
//!
//! Every image of the dataset is listed, labelled or not (a Cornell image without its
//! `cpos`/`cneg` files yet is shown with none). Each image's labels carry a **version**: a
//! digest of its label files' bytes (absent files included), so a save names the version it
//! was edited from and [`LabelStore::save`] refuses it when the files changed on disk since
//! (another labeller, another tab, an editor): [`SaveError::Conflict`]. A save:
//!
//! 1. checks every rectangle ([`check_rect`]): finite, of positive size, its centre on the
//!    image, no side longer than the image's diagonal; a bad one refuses the whole save, and
//!    the files stay as they were;
//! 2. takes the dataset's lock (`.labeller.lock` in the folder, the operating system's file
//!    lock, so two labelling services on one folder wait for each other), compares versions;
//! 3. writes each label file atomically (`detector::layout::write_atomic_keeping`: a temporary
//!    file synced, then renamed), keeping the file it replaces as `NAME.prev`.
//!
//! Label files are written in the dataset's own format ([`Format::format_labels`]): Cornell's
//! corner lines, so a hand-labelled quadrilateral that is saved again is written as the
//! rectangle r2grasp reads from it (what training sees is unchanged).

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use cornell_data::format::{self, Format, Labels};
use cornell_data::{DatasetFormat, OpenOptions, SampleFiles};
use grasp_geom::GraspRect;

use crate::guard;

/// Most rectangles one image's save may hold.
pub const MAX_RECTS: usize = 2000;

/// One image of the dataset.
#[derive(Debug, Clone)]
pub struct StoredImage {
    /// Its name (`pcd0100`): what the API and predictions files use.
    pub name: String,
    /// Its colour file relative to the dataset folder, `/`-separated (`01/pcd0100r.png`).
    pub file: String,
    /// Its files (absolute).
    pub files: SampleFiles,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
}

/// One image's labels as read from disk.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedLabels {
    /// The rectangles (none when its label files are missing or empty).
    pub labels: Labels,
    /// The digest of its label files; a save names it.
    pub version: String,
}

/// Why a save or load was refused.
#[derive(Debug, Clone, PartialEq)]
pub enum SaveError {
    /// No image of that name.
    UnknownImage(String),
    /// The label files changed on disk since the version the save was edited from.
    Conflict {
        /// The image.
        name: String,
        /// The version on disk now.
        current: String,
    },
    /// A rectangle or the request is malformed; nothing was written.
    Invalid(String),
    /// A label file lies outside the dataset folder or is a symlink.
    Refused(String),
    /// Reading or writing failed (a full disk: the files are as they were, or whole).
    Io(String),
}

impl std::fmt::Display for SaveError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SaveError::UnknownImage(n) => write!(f, "no image `{n}` in the dataset"),
            SaveError::Conflict { name, current } => write!(
                f,
                "the labels of {name} changed on disk since they were loaded (now version \
                 {current}): reload them, then redo the edit"
            ),
            SaveError::Invalid(m) | SaveError::Refused(m) | SaveError::Io(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for SaveError {}

/// The dataset being labelled.
#[derive(Debug)]
pub struct LabelStore {
    root: PathBuf,
    format: &'static dyn Format,
    images: Vec<StoredImage>,
    by_name: BTreeMap<String, usize>,
}

impl LabelStore {
    /// Lists the dataset in `dir` (its format detected unless given). Every file the listing
    /// names must lie inside the folder once symlinks are followed: one that does not is an
    /// error naming it.
    pub fn open(dir: &Path, dataset_format: DatasetFormat) -> Result<Self> {
        let root = dir
            .canonicalize()
            .with_context(|| format!("opening the dataset folder {}", dir.display()))?;
        if !root.is_dir() {
            bail!("{}: not a folder", dir.display());
        }
        let format = match dataset_format.format() {
            Some(f) => f,
            None => format::detect(&root)?.ok_or_else(|| format::nothing_found(&root, None))?,
        };
        let listing = format.list(
            &root,
            &OpenOptions {
                min_image_size: 1,
                unlabelled: true,
                ..OpenOptions::default()
            },
        )?;
        let mut images = Vec::with_capacity(listing.samples.len());
        for s in listing.samples {
            let files = s.files;
            for p in std::iter::once(&files.image)
                .chain(std::iter::once(&files.labels))
                .chain(files.negative_labels.iter())
                .chain(files.depth.iter())
            {
                guard::inside(&root, p).map_err(|r| anyhow::anyhow!("{r}"))?;
            }
            let (width, height) = image::image_dimensions(&files.image)
                .with_context(|| format!("reading the size of {}", files.image.display()))?;
            let file = format::relative_name(&root, &files.image);
            images.push(StoredImage {
                name: s.name,
                file,
                files,
                width,
                height,
            });
        }
        images.sort_by(|a, b| a.name.cmp(&b.name));
        let by_name = images
            .iter()
            .enumerate()
            .map(|(i, s)| (s.name.clone(), i))
            .collect();
        Ok(LabelStore {
            root,
            format,
            images,
            by_name,
        })
    }

    /// The dataset folder (canonical).
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The dataset's format.
    pub fn format(&self) -> &'static dyn Format {
        self.format
    }

    /// Every image, by name.
    pub fn images(&self) -> &[StoredImage] {
        &self.images
    }

    /// The image called `name`.
    pub fn image(&self, name: &str) -> Result<&StoredImage, SaveError> {
        self.by_name
            .get(name)
            .map(|&i| &self.images[i])
            .ok_or_else(|| SaveError::UnknownImage(name.to_string()))
    }

    /// The label files of an image: positives, then negatives when the format has them.
    fn label_files(files: &SampleFiles) -> Vec<&Path> {
        std::iter::once(files.labels.as_path())
            .chain(files.negative_labels.as_deref())
            .collect()
    }

    /// An image's labels and their version.
    pub fn load(&self, name: &str) -> Result<LoadedLabels, SaveError> {
        let image = self.image(name)?;
        let version = version_of(&Self::label_files(&image.files))?;
        let labels = self
            .format
            .read_labels_allowing_empty(&image.files)
            .map_err(|e| SaveError::Io(e.to_string()))?;
        Ok(LoadedLabels { labels, version })
    }

    /// Replaces an image's labels with `labels`, when its files are still at `expected`
    /// (the version they were loaded at). Returns the new version.
    pub fn save(&self, name: &str, expected: &str, labels: &Labels) -> Result<String, SaveError> {
        let image = self.image(name)?;
        let count = labels.positives.len() + labels.negatives.len();
        if count > MAX_RECTS {
            return Err(SaveError::Invalid(format!(
                "{count} rectangles for {name} (at most {MAX_RECTS})"
            )));
        }
        for (kind, rects) in [
            ("positive", &labels.positives),
            ("negative", &labels.negatives),
        ] {
            for (i, r) in rects.iter().enumerate() {
                check_rect(r, image.width, image.height).map_err(|why| {
                    SaveError::Invalid(format!("{name}: {kind} rectangle {}: {why}", i + 1))
                })?;
            }
        }
        let contents = self
            .format
            .format_labels(&image.files, labels)
            .map_err(|e| SaveError::Invalid(e.to_string()))?;
        for (path, _) in &contents {
            guard::writable(&self.root, path).map_err(|r| SaveError::Refused(r.0))?;
        }
        let _lock = self.lock()?;
        let current = version_of(&Self::label_files(&image.files))?;
        if current != expected {
            return Err(SaveError::Conflict {
                name: name.to_string(),
                current,
            });
        }
        for (path, text) in &contents {
            let prev = previous_path(path);
            detector::layout::write_atomic_keeping(path, Some(&prev), |f| {
                std::io::Write::write_all(f, text.as_bytes())
            })
            .map_err(|e| SaveError::Io(format!("writing {}: {}", e.path.display(), e.cause)))?;
        }
        version_of(&Self::label_files(&image.files))
    }

    /// The dataset's label lock, held while a save compares and writes.
    fn lock(&self) -> Result<File, SaveError> {
        let path = self.root.join(LOCK_FILE);
        let f = File::options()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .map_err(|e| SaveError::Io(format!("opening {}: {e}", path.display())))?;
        f.lock()
            .map_err(|e| SaveError::Io(format!("locking {}: {e}", path.display())))?;
        Ok(f)
    }
}

/// The lock file a save holds, in the dataset folder.
pub const LOCK_FILE: &str = ".labeller.lock";

/// Where a save keeps the file it replaced: `NAME.prev` beside it (no format reads it).
pub fn previous_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".prev");
    path.with_file_name(name)
}

/// The version of a set of label files: per file its length and CRC-32, `-` when absent.
pub fn version_of(files: &[&Path]) -> Result<String, SaveError> {
    let mut parts = Vec::with_capacity(files.len());
    for p in files {
        match std::fs::read(p) {
            Ok(bytes) => parts.push(format!("{:08x}-{}", crc32fast::hash(&bytes), bytes.len())),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => parts.push("-".into()),
            Err(e) => return Err(SaveError::Io(format!("reading {}: {e}", p.display()))),
        }
    }
    Ok(parts.join("."))
}

/// Why a rectangle cannot be saved on a `width` x `height` image, or `Ok`.
pub fn check_rect(r: &GraspRect, width: u32, height: u32) -> Result<(), String> {
    let values = [r.cx, r.cy, r.w, r.h, r.angle.radians()];
    if values.iter().any(|v| !v.is_finite()) {
        return Err("a value is not a finite number".into());
    }
    if r.w <= 0.0 || r.h <= 0.0 {
        return Err(format!("zero size ({} x {} px)", r.w, r.h));
    }
    let (w, h) = (f64::from(width), f64::from(height));
    if r.cx < 0.0 || r.cy < 0.0 || r.cx > w || r.cy > h {
        return Err(format!(
            "its centre ({:.1}, {:.1}) is off the {width}x{height} image",
            r.cx, r.cy
        ));
    }
    let diagonal = w.hypot(h);
    if r.w > diagonal || r.h > diagonal {
        return Err(format!(
            "{:.1} x {:.1} px is larger than the image's diagonal ({diagonal:.1} px)",
            r.w, r.h
        ));
    }
    Ok(())
}
