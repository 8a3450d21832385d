//! Dataset formats: one [`Format`] per on-disk convention, registered in [`FORMATS`].
//!
//! A format knows its own files: whether a folder is in it ([`Format::detect`]), which images
//! it holds and where their files are ([`Format::list`]), how its label files read
//! ([`Format::read_labels`]), an image's name from its file name and the other way round
//! ([`Format::image_name`], [`Format::alias`]), where an image's depth lies
//! ([`Format::depth_file`]), and how to write a synthetic dataset in it
//! ([`Format::synthesize`]). Everything else — [`crate::GraspDataset`] (size checks, sorting,
//! lookup by name), the splits, training, `eval detect`'s file names, the CLIs — asks the
//! trait, never a format by name.
//!
//! **Adding a format** is one module implementing [`Format`] and one line in [`FORMATS`]. A
//! format defined outside this crate opens through [`crate::GraspDataset::open_as`]. Parse
//! errors of its own files can use [`DataError::LabelLine`] (file, line, message).

pub mod cornell;
pub mod jacquard;

use std::path::{Path, PathBuf};

use grasp_geom::GraspRect;

use crate::error::{DataError, Result};
use crate::synth::{SynthConfig, SynthSummary};
use crate::z_file::ObjectMap;
use crate::{ImageId, Layout, OpenOptions, SampleFiles};

/// Every format r2grasp reads, in the order [`DatasetFormat::AUTO`] tries them. **The
/// registration line:** a new format is added here and nowhere else.
pub static FORMATS: &[&dyn Format] = &[&cornell::Cornell, &jacquard::Jacquard];

/// One dataset format: its file names, its labels, its layout.
pub trait Format: Send + Sync + 'static {
    /// The config and CLI name (`data.format`, `--format`): lower case, e.g. `cornell`.
    fn name(&self) -> &'static str;

    /// How messages name it: `Cornell`.
    fn title(&self) -> &'static str;

    /// What a folder of this format holds, for the message when a folder holds none of it:
    /// `Cornell's pcdNNNNr.png with …`.
    fn expected(&self) -> &'static str;

    /// Whether `dir` (an existing folder) holds this format's files. Cheap: file names only.
    fn detect(&self, dir: &Path) -> Result<bool>;

    /// The images of the dataset in `dir`: each one's id, name and files (labels not read),
    /// the layout, and the image → object map when the format has one. An image whose label
    /// or colour file is missing is an error naming the file expected; a folder with no image
    /// of this format is the error [`nothing_found`] gives.
    fn list(&self, dir: &Path, options: &OpenOptions) -> Result<Listing>;

    /// Reads one image's labels from its files (as [`Format::list`] found them).
    fn read_labels(&self, files: &SampleFiles) -> Result<Labels>;

    /// [`Format::read_labels`] for a labelling tool, where an image may not be labelled yet:
    /// a label file that is missing or holds no rectangle reads as none. The default reads
    /// as `read_labels` does.
    fn read_labels_allowing_empty(&self, files: &SampleFiles) -> Result<Labels> {
        self.read_labels(files)
    }

    /// The text of each label file that holds `labels` for the image of `files`: what a
    /// labelling tool writes ([`SampleFiles::labels`] and, for formats with negatives,
    /// [`SampleFiles::negative_labels`]), so that [`Format::read_labels`] reads the same
    /// rectangles back (to the file format's precision). Labels the format cannot hold (a
    /// negative in a format without negatives) are an error; the default writes nothing.
    fn format_labels(
        &self,
        files: &SampleFiles,
        _labels: &Labels,
    ) -> Result<Vec<(PathBuf, String)>> {
        Err(DataError::Input(format!(
            "{}: {} labels cannot be written",
            files.labels.display(),
            self.title()
        )))
    }

    /// The name of the image a colour-image file holds, when the file name is this format's
    /// (`pcd0100r.png` → `pcd0100`); `None` for any other name.
    fn image_name(&self, file_name: &str) -> Option<String>;

    /// Whether a file that has an image extension is not a colour image of this format (a
    /// mask, say), so that a folder searched for images skips it.
    fn is_auxiliary_image(&self, _file_name: &str) -> bool {
        false
    }

    /// The depth image's file name beside a colour image of this format
    /// (`pcd0100r.png` → `pcd0100d.tiff`); `None` for a file name that is not this format's.
    fn depth_file(&self, image_file_name: &str) -> Option<String>;

    /// How [`Format::depth_file`] names depth, for messages: `pcdNNNNd.tiff beside pcdNNNNr.png`.
    fn depth_naming(&self) -> &'static str;

    /// Another spelling a user may give for an image name (Cornell takes `0100` for
    /// `pcd0100`): the canonical name, or `None`.
    fn alias(&self, _name: &str) -> Option<String> {
        None
    }

    /// A warning when a centre crop of `crop` px suits this format's images badly, given the
    /// smallest image side `side`.
    fn crop_warning(&self, _crop: u32, _side: u32) -> Option<String> {
        None
    }

    /// Writes a synthetic dataset of this format to `out` (`side`: the image side, for
    /// formats of square images).
    fn synthesize(&self, _config: &SynthConfig, _side: u32, out: &Path) -> Result<SynthSummary> {
        Err(DataError::Layout {
            dir: out.to_path_buf(),
            message: format!("cannot write a synthetic {} dataset", self.title()),
        })
    }
}

impl std::fmt::Debug for dyn Format {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What [`Format::list`] finds in a dataset folder.
#[derive(Debug, Clone)]
pub struct Listing {
    /// How the folder is organised.
    pub layout: Layout,
    /// Every image, in any order (ids unique).
    pub samples: Vec<ListedSample>,
    /// The image → object map, when the format or the dataset has one.
    pub objects: Option<ObjectMap>,
    /// The file the object map was read from, when it came from one (Cornell's `z.txt`).
    pub objects_file: Option<PathBuf>,
}

/// One image as listed: not yet read.
#[derive(Debug, Clone)]
pub struct ListedSample {
    /// Its id (unique in the dataset).
    pub id: ImageId,
    /// Its name (unique in the dataset): what predictions files and `--id` use.
    pub name: String,
    /// Its files.
    pub files: SampleFiles,
}

/// One image's labels.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Labels {
    /// Positive (graspable) rectangles.
    pub positives: Vec<GraspRect>,
    /// Negative rectangles (none for formats without them).
    pub negatives: Vec<GraspRect>,
    /// Positive rectangles dropped because they held NaN.
    pub dropped_nan_pos: usize,
    /// Negative rectangles dropped because they held NaN.
    pub dropped_nan_neg: usize,
}

/// Which format to read a dataset folder as (`data.format`): one of [`FORMATS`], or
/// [`DatasetFormat::AUTO`] to detect it. Configs and the CLIs spell it by
/// [`Format::name`], or `auto`.
#[derive(Clone, Copy, Default)]
pub struct DatasetFormat(Option<&'static dyn Format>);

impl DatasetFormat {
    /// Detect the format: the first of [`FORMATS`] whose [`Format::detect`] holds.
    pub const AUTO: DatasetFormat = DatasetFormat(None);

    /// This format.
    pub fn of(format: &'static dyn Format) -> Self {
        DatasetFormat(Some(format))
    }

    /// The format, or `None` for auto.
    pub fn format(self) -> Option<&'static dyn Format> {
        self.0
    }

    /// The config name: `auto` or [`Format::name`].
    pub fn name(self) -> &'static str {
        self.0.map_or("auto", |f| f.name())
    }

    /// Every name a config may give, `auto` first.
    pub fn names() -> Vec<&'static str> {
        std::iter::once("auto")
            .chain(FORMATS.iter().map(|f| f.name()))
            .collect()
    }
}

impl PartialEq for DatasetFormat {
    fn eq(&self, other: &Self) -> bool {
        self.name() == other.name()
    }
}

impl Eq for DatasetFormat {}

impl std::fmt::Debug for DatasetFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::fmt::Display for DatasetFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for DatasetFormat {
    type Err = DataError;

    fn from_str(s: &str) -> Result<Self> {
        if s == "auto" {
            return Ok(DatasetFormat::AUTO);
        }
        by_name(s).map(DatasetFormat::of).ok_or_else(|| {
            DataError::Input(format!(
                "unknown dataset format `{s}` (expected one of: {})",
                DatasetFormat::names().join(", ")
            ))
        })
    }
}

/// The registered format called `name`.
pub fn by_name(name: &str) -> Option<&'static dyn Format> {
    FORMATS.iter().copied().find(|f| f.name() == name)
}

/// The first registered format whose [`Format::detect`] holds for `dir`.
pub fn detect(dir: &Path) -> Result<Option<&'static dyn Format>> {
    for f in FORMATS {
        if f.detect(dir)? {
            return Ok(Some(*f));
        }
    }
    Ok(None)
}

/// The name of the image in a colour-image file: the first format whose
/// [`Format::image_name`] knows the file name (`…/01/pcd0100r.png` → `pcd0100`,
/// `…/3_1a2b_RGB.png` → `3_1a2b`), else the file's stem (`frame_0007.jpg` → `frame_0007`).
pub fn image_name_of(path: &Path) -> String {
    let name = path
        .file_name()
        .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
    FORMATS
        .iter()
        .find_map(|f| f.image_name(&name))
        .unwrap_or_else(|| {
            path.file_stem()
                .map_or_else(String::new, |s| s.to_string_lossy().into_owned())
        })
}

/// Whether some format calls this file (which has an image extension) not a colour image.
pub fn is_auxiliary_image(file_name: &str) -> bool {
    FORMATS.iter().any(|f| f.is_auxiliary_image(file_name))
}

/// Where a dataset keeps the depth image of a colour image: the first format whose
/// [`Format::depth_file`] knows its name (Cornell's `pcdNNNNd.tiff` beside `pcdNNNNr.png`,
/// Jacquard's `N_ID_perfect_depth.tiff` beside `N_ID_RGB.png`); `None` for other names.
pub fn depth_path_beside(image: &Path) -> Option<PathBuf> {
    let name = image.file_name()?.to_str()?;
    FORMATS
        .iter()
        .find_map(|f| f.depth_file(name))
        .map(|depth| image.with_file_name(depth))
}

/// How each format names depth beside its colour images, for messages:
/// `Cornell's pcdNNNNd.tiff beside pcdNNNNr.png, or Jacquard's …`.
pub fn depth_namings() -> String {
    FORMATS
        .iter()
        .map(|f| format!("{}'s {}", f.title(), f.depth_naming()))
        .collect::<Vec<_>>()
        .join(", or ")
}

/// The error for a folder that holds no image of `format` (`None`: of any format), naming
/// what each format expects and the first entries found.
pub fn nothing_found(dir: &Path, format: Option<&dyn Format>) -> DataError {
    let formats: Vec<&dyn Format> = match format {
        Some(f) => vec![f],
        None => FORMATS.to_vec(),
    };
    let what = formats
        .iter()
        .map(|f| f.title())
        .collect::<Vec<_>>()
        .join(" or ");
    let expected = formats
        .iter()
        .map(|f| f.expected())
        .collect::<Vec<_>>()
        .join(", or ");
    let top = read_dir_sorted(dir).unwrap_or_default();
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

/// The colour-image extensions a folder of images is searched for.
pub const IMAGE_EXTENSIONS: [&str; 3] = ["png", "jpg", "jpeg"];

/// Every colour image below `dir` (its subfolders too), sorted by path: files of
/// [`IMAGE_EXTENSIONS`] (any case) that no format calls auxiliary ([`is_auxiliary_image`],
/// Jacquard's masks). Depth images (`.tiff`) and label files are not images here.
pub fn image_files_in(dir: &Path) -> Result<Vec<PathBuf>> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
        for (name, path, is_dir) in read_dir_sorted(dir)? {
            if is_dir {
                walk(&path, out)?;
            } else if !is_auxiliary_image(&name)
                && Path::new(&name)
                    .extension()
                    .and_then(|e| e.to_str())
                    .is_some_and(|e| IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
            {
                out.push(path);
            }
        }
        Ok(())
    }
    let mut out = Vec::new();
    walk(dir, &mut out)?;
    Ok(out)
}

/// `path` relative to `root`, `/`-separated whatever the platform (`shelf/cup-3.jpg`); `path`
/// itself when it is not below `root`.
pub fn relative_name(root: &Path, path: &Path) -> String {
    path.strip_prefix(root)
        .unwrap_or(path)
        .components()
        .map(|c| c.as_os_str().to_string_lossy())
        .collect::<Vec<_>>()
        .join("/")
}

/// A folder's entries as (name, path, is a folder), sorted by name.
pub fn read_dir_sorted(dir: &Path) -> Result<Vec<(String, PathBuf, bool)>> {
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Names are unique and `auto` is no format's, so a config's `data.format` reads back as
    /// what was written.
    #[test]
    fn names_are_unique_and_round_trip() {
        let names = DatasetFormat::names();
        let mut sorted = names.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), names.len(), "{names:?}");
        for n in names {
            assert_eq!(n.parse::<DatasetFormat>().unwrap().name(), n);
        }
        let e = "jpeg".parse::<DatasetFormat>().unwrap_err().to_string();
        assert_eq!(
            e,
            "unknown dataset format `jpeg` (expected one of: auto, cornell, jacquard)"
        );
    }

    /// File names resolve through the formats: each format's own names, anything else its stem.
    #[test]
    fn file_names_resolve_through_the_formats() {
        assert_eq!(image_name_of(Path::new("d/01/pcd0100r.png")), "pcd0100");
        assert_eq!(image_name_of(Path::new("jq/1a2b/3_1a2b_RGB.png")), "3_1a2b");
        assert_eq!(image_name_of(Path::new("cam/frame_0007.jpg")), "frame_0007");
        assert_eq!(image_name_of(Path::new("pcd01r.png")), "pcd01r");
        assert!(is_auxiliary_image("3_1a2b_mask.png"));
        assert!(!is_auxiliary_image("3_1a2b_RGB.png") && !is_auxiliary_image("pcd0100r.png"));
        assert_eq!(
            depth_path_beside(Path::new("01/pcd0100r.png")).unwrap(),
            Path::new("01/pcd0100d.tiff")
        );
        assert_eq!(
            depth_path_beside(Path::new("jq/1a2b/3_1a2b_RGB.png")).unwrap(),
            Path::new("jq/1a2b/3_1a2b_perfect_depth.tiff")
        );
        assert_eq!(depth_path_beside(Path::new("frame.png")), None);
    }
}
