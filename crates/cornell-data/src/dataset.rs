//! An opened grasp dataset, whatever its format: [`GraspDataset::open`] asks the format
//! ([`crate::format`]) which images a folder holds and what their labels are, then checks every
//! image's size, sorts by id and indexes the names. The result — samples with ids, names,
//! files, sizes and parsed positive (and negative, where the format has them) rectangles,
//! and an image → object map — is what the splits, the training and the evaluation read, so
//! they never ask which format it was.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use grasp_geom::GraspRect;
use image::RgbImage;

use crate::ImageId;
use crate::error::{DataError, Result};
use crate::format::{self, DatasetFormat, Format, Labels, depth_path_beside};
use crate::z_file::ObjectMap;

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
    /// The format; [`DatasetFormat::AUTO`] detects it.
    pub format: DatasetFormat,
    /// List images whose label files are missing too, with the label paths where the format
    /// would keep them ([`crate::format::Format::list`] only, for a labelling tool: a dataset
    /// opened with it still refuses a missing label file when it reads the labels). Cornell
    /// and Jacquard name them beside the image; a format that cannot may refuse such an image
    /// anyway.
    pub unlabelled: bool,
}

impl Default for OpenOptions {
    fn default() -> Self {
        OpenOptions {
            min_image_size: DEFAULT_MIN_IMAGE_SIZE,
            z_file: None,
            format: DatasetFormat::AUTO,
            unlabelled: false,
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
    /// One folder per object (Jacquard's), directly in the dataset directory (`parts` empty)
    /// or in part folders.
    ObjectFolders {
        /// The part folders found, sorted (empty when the objects are directly below).
        parts: Vec<String>,
        /// The number of object folders.
        objects: usize,
    },
}

impl std::fmt::Display for Layout {
    /// `release folders 01 02`, `flat`, `12 object folders`, `12 object folders in parts a b`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Layout::Release { folders } => write!(f, "release folders {}", folders.join(" ")),
            Layout::Flat => f.write_str("flat"),
            Layout::ObjectFolders { parts, objects } if parts.is_empty() => {
                write!(f, "{objects} object folders")
            }
            Layout::ObjectFolders { parts, objects } => {
                write!(f, "{objects} object folders in parts {}", parts.join(" "))
            }
        }
    }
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

/// An opened dataset, of any format: every image's labels parsed and validated.
#[derive(Debug, Clone)]
pub struct GraspDataset {
    root: PathBuf,
    format: &'static dyn Format,
    layout: Layout,
    samples: Vec<GraspSample>,
    objects: Option<ObjectMap>,
    z_path: Option<PathBuf>,
    by_name: BTreeMap<String, ImageId>,
}

impl GraspDataset {
    /// Opens a dataset: finds its format ([`OpenOptions::format`], detected by default), lets
    /// the format list its images and read their labels, reads every image header (size check)
    /// and the object map. Pixels are loaded later, one image at a time.
    pub fn open(dir: &Path, options: &OpenOptions) -> Result<Self> {
        check_folder(dir)?;
        let format = match options.format.format() {
            Some(f) => f,
            None => format::detect(dir)?.ok_or_else(|| format::nothing_found(dir, None))?,
        };
        Self::open_as(dir, format, options)
    }

    /// Opens a dataset in `format`, which need not be one of [`format::FORMATS`] (a format of
    /// one's own); [`OpenOptions::format`] is not read.
    pub fn open_as(dir: &Path, format: &'static dyn Format, options: &OpenOptions) -> Result<Self> {
        check_folder(dir)?;
        let listing = format.list(dir, options)?;
        let mut samples = Vec::with_capacity(listing.samples.len());
        for listed in listing.samples {
            let Labels {
                positives,
                negatives,
                dropped_nan_pos,
                dropped_nan_neg,
            } = format.read_labels(&listed.files)?;
            let (width, height) = checked_size(&listed.files.image, options)?;
            samples.push(GraspSample {
                id: listed.id,
                name: listed.name,
                files: listed.files,
                width,
                height,
                positives,
                negatives,
                dropped_nan_pos,
                dropped_nan_neg,
            });
        }
        samples.sort_by_key(|s| s.id);
        let mut by_name = BTreeMap::new();
        for (i, s) in samples.iter().enumerate() {
            let twice = |what: String| DataError::Layout {
                dir: dir.to_path_buf(),
                message: format!(
                    "{what} appears twice: {} and {}",
                    samples[i - 1].files.image.display(),
                    s.files.image.display()
                ),
            };
            if i > 0 && samples[i - 1].id == s.id {
                return Err(twice(format!("image id {}", s.id.0)));
            }
            if by_name.insert(s.name.clone(), s.id).is_some() {
                return Err(twice(format!("image name {}", s.name)));
            }
        }
        Ok(GraspDataset {
            root: dir.to_path_buf(),
            format,
            layout: listing.layout,
            samples,
            objects: listing.objects,
            z_path: listing.objects_file,
            by_name,
        })
    }

    /// The dataset directory.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The format it was read as.
    pub fn format(&self) -> &'static dyn Format {
        self.format
    }

    /// The id of the image called `name`: its [`GraspSample::name`] (`pcd0100`, Jacquard's
    /// `N_ID`), or a spelling the format takes for it ([`Format::alias`]: Cornell's `0100`).
    pub fn find(&self, name: &str) -> Result<ImageId> {
        let unknown = || DataError::UnknownImage {
            id: name.to_string(),
            dir: self.root.clone(),
        };
        let canonical = self.format.alias(name);
        [Some(name), canonical.as_deref()]
            .into_iter()
            .flatten()
            .find_map(|n| self.by_name.get(n).copied())
            .ok_or_else(unknown)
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

    /// The image → object map, when the dataset has one: Cornell's z.txt; Jacquard's folders
    /// (the object's description is its folder).
    pub fn objects(&self) -> Option<&ObjectMap> {
        self.objects.as_ref()
    }

    /// Where the object map was read from (Cornell's z.txt).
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

/// A dataset folder must exist and be a folder.
fn check_folder(dir: &Path) -> Result<()> {
    if !dir.exists() {
        let expected: Vec<&str> = format::FORMATS.iter().map(|f| f.expected()).collect();
        return Err(DataError::Layout {
            dir: dir.to_path_buf(),
            message: format!(
                "does not exist (expected a dataset folder: {})",
                expected.join("; or ")
            ),
        });
    }
    if !dir.is_dir() {
        return Err(DataError::Layout {
            dir: dir.to_path_buf(),
            message: "is not a directory".into(),
        });
    }
    Ok(())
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
