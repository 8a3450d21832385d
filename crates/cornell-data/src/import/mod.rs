//! Labels people already have, into a dataset in the Cornell layout (`cornell-data import`),
//! and a dataset out to Jacquard's (`cornell-data export --to jacquard`).
//!
//! The sources ([`Source`]):
//! - [`csv`]: one grasp per row `image,x,y,w,h,angle_deg[,label]` in r2grasp's angle convention;
//! - [`dota`]: DOTA-style text files, one per image, of `x1 y1 … x4 y4 [category [difficult]]`;
//! - [`cvat`]: CVAT's "CVAT for images 1.1" XML (rotated `box`, 4-point `polygon`);
//! - [`labelme`]: labelme JSON files (4-point `polygon`, axis-aligned `rectangle`);
//! - `jacquard`: a Jacquard dataset folder, read by [`crate::format::jacquard`];
//! - `images`: no labels at all: every image of a folder (and its subfolders), written
//!   unlabelled (no `cpos`/`cneg` files yet) for `cornell-data label` to label.
//!
//! Corner lists (DOTA, CVAT and labelme polygons) follow Cornell's order: the first edge
//! `p0 → p1` is the gripper's opening, `p1 → p2` the jaw; either winding. A label names the
//! grasp's class ([`Polarity::parse`]: `grasp`/`positive` or `negative`/`non-grasp`).
//!
//! Everything is read and checked first — every label, every image's header, every depth
//! image — and only then written, into a staging folder beside `--out` that is renamed into
//! place: a malformed row leaves nothing behind. The written dataset is flat
//! (`pcdNNNNr.png`, `pcdNNNNcpos.txt`, `pcdNNNNcneg.txt`, `pcdNNNNd.tiff`), ids from
//! `pcd0000` in the sorted order of the source names, with `z.txt` when the objects are known
//! and `sources.tsv` (`pcdNNNN<TAB>source name`) to trace each image back.

pub mod csv;
pub mod cvat;
pub mod dota;
pub mod export;
pub mod labelme;

use std::collections::BTreeMap;
use std::path::{Component, Path, PathBuf};

use grasp_geom::{GraspRect, Point};

use crate::error::{DataError, Result};
use crate::format::cornell::rect_file::format_rect_file;
use crate::z_file::{ObjectInfo, ObjectMap};
use crate::{DatasetFormat, GraspDataset, ImageId, OpenOptions};

/// Where labels come from (`--from`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// A CSV file of `image,x,y,w,h,angle_deg[,label]` rows.
    Csv,
    /// A folder of DOTA-style `NAME.txt` files.
    Dota,
    /// A "CVAT for images 1.1" XML file.
    Cvat,
    /// A labelme JSON file, or a folder of them.
    Labelme,
    /// A Jacquard dataset folder.
    Jacquard,
    /// A folder of photos without labels, to be labelled.
    Images,
}

impl Source {
    /// Every source, in the order the docs list them.
    pub const ALL: [Source; 6] = [
        Source::Csv,
        Source::Dota,
        Source::Cvat,
        Source::Labelme,
        Source::Jacquard,
        Source::Images,
    ];

    /// The `--from` name.
    pub fn name(self) -> &'static str {
        match self {
            Source::Csv => "csv",
            Source::Dota => "dota",
            Source::Cvat => "cvat",
            Source::Labelme => "labelme",
            Source::Jacquard => "jacquard",
            Source::Images => "images",
        }
    }
}

impl std::str::FromStr for Source {
    type Err = DataError;

    fn from_str(s: &str) -> Result<Self> {
        Source::ALL
            .into_iter()
            .find(|f| f.name() == s)
            .ok_or_else(|| {
                DataError::Input(format!(
                    "unknown label source `{s}` (expected one of: {})",
                    Source::ALL.map(Source::name).join(", ")
                ))
            })
    }
}

impl std::fmt::Display for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A grasp label's class.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Polarity {
    /// A graspable rectangle (Cornell's `cpos`).
    Positive,
    /// A non-graspable one (`cneg`).
    Negative,
}

impl Polarity {
    /// The class a label names, case-insensitive: empty, `1`, `pos`, `positive`, `grasp` →
    /// positive; `0`, `neg`, `negative`, `non-grasp`, `nongrasp`, `no-grasp` → negative;
    /// `None` for anything else.
    pub fn parse(label: &str) -> Option<Polarity> {
        match label.trim().to_ascii_lowercase().as_str() {
            "" | "1" | "pos" | "positive" | "grasp" => Some(Polarity::Positive),
            "0" | "neg" | "negative" | "non-grasp" | "nongrasp" | "no-grasp" => {
                Some(Polarity::Negative)
            }
            _ => None,
        }
    }

    /// The message for a label [`Polarity::parse`] does not know.
    pub fn unknown(label: &str) -> String {
        format!(
            "unknown grasp label `{label}` (expected grasp, positive, pos or 1; or negative, \
             non-grasp, neg or 0)"
        )
    }
}

/// One image of the source, labels parsed.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportedImage {
    /// The colour image file.
    pub image: PathBuf,
    /// Its name in the source (the CSV's `image` column, the file name a label file names).
    pub name: String,
    /// Positive rectangles, in source order.
    pub positives: Vec<GraspRect>,
    /// Negative rectangles, in source order.
    pub negatives: Vec<GraspRect>,
    /// Its object, when known.
    pub object: Option<String>,
    /// Its depth image (float32 TIFF, metres), when given.
    pub depth: Option<PathBuf>,
}

/// What `cornell-data import` reads.
#[derive(Debug, Clone)]
pub struct ImportOptions {
    /// The label format.
    pub from: Source,
    /// The folder the label files' image names are relative to (Jacquard: the dataset).
    pub images: PathBuf,
    /// The label file or folder (unused for Jacquard).
    pub labels: Option<PathBuf>,
    /// A folder of `NAME.tiff` depth images, one per image (`NAME`: the image's file stem).
    pub depth: Option<PathBuf>,
    /// A CSV of `image,object` rows naming every image's object.
    pub objects: Option<PathBuf>,
}

/// What was written.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ImportSummary {
    /// Images written.
    pub images: usize,
    /// Positive rectangles written.
    pub positives: usize,
    /// Negative rectangles written.
    pub negatives: usize,
    /// Distinct objects, when known.
    pub objects: Option<usize>,
    /// Images left out, with the reason (no positive rectangle).
    pub skipped: Vec<String>,
}

/// Reads every label of the source, checks that each image (and depth image) exists and
/// decodes, and attaches the depth images and objects asked for. Nothing is written.
pub fn read(opts: &ImportOptions) -> Result<Vec<ImportedImage>> {
    let labels = || {
        opts.labels.as_deref().ok_or_else(|| {
            DataError::Input(format!(
                "--from {} needs --labels (the label file or folder)",
                opts.from
            ))
        })
    };
    let mut images = match opts.from {
        Source::Csv => csv::read(labels()?, &opts.images)?,
        Source::Dota => dota::read(labels()?, &opts.images)?,
        Source::Cvat => cvat::read(labels()?, &opts.images)?,
        Source::Labelme => labelme::read(labels()?, &opts.images)?,
        Source::Jacquard => from_dataset(&opts.images, "jacquard")?,
        Source::Images => unlabelled(&opts.images)?,
    };
    if images.is_empty() {
        return Err(DataError::Input(format!(
            "{}: no labelled image found",
            opts.labels.as_deref().unwrap_or(&opts.images).display()
        )));
    }
    for im in &images {
        crate::image_dimensions(&im.image)?;
    }
    if let Some(dir) = &opts.depth {
        for im in &mut images {
            let stem = im.image.file_stem().unwrap_or_default().to_string_lossy();
            let path = dir.join(format!("{stem}.tiff"));
            if !path.is_file() {
                return Err(DataError::Input(format!(
                    "{}: no such depth image for {} (--depth reads NAME.tiff for every image NAME.png)",
                    path.display(),
                    im.image.display()
                )));
            }
            im.depth = Some(path);
        }
    }
    for im in &images {
        if let Some(d) = &im.depth {
            crate::load_depth(d)?;
        }
    }
    if let Some(file) = &opts.objects {
        let objects = read_objects(file)?;
        for im in &mut images {
            im.object = Some(objects.get(&im.name).cloned().ok_or_else(|| {
                DataError::Input(format!(
                    "{}: no object for image {} (every image needs a row `image,object`)",
                    file.display(),
                    im.name
                ))
            })?);
        }
    }
    Ok(images)
}

/// Every image of a folder and its subfolders ([`crate::format::image_files_in`]), without
/// labels; named by their path relative to the folder (`shelf/cup-3.jpg`).
fn unlabelled(dir: &Path) -> Result<Vec<ImportedImage>> {
    let files = crate::format::image_files_in(dir)?;
    Ok(files
        .into_iter()
        .map(|image| {
            let name = crate::format::relative_name(dir, &image);
            ImportedImage {
                image,
                name,
                positives: Vec::new(),
                negatives: Vec::new(),
                object: None,
                depth: None,
            }
        })
        .collect())
}

/// The images of a dataset folder of a registered format, as imported images.
pub fn from_dataset(dir: &Path, format: &str) -> Result<Vec<ImportedImage>> {
    let ds = GraspDataset::open(
        dir,
        &OpenOptions {
            format: format.parse::<DatasetFormat>()?,
            min_image_size: 1,
            ..OpenOptions::default()
        },
    )?;
    Ok(ds
        .samples()
        .iter()
        .map(|s| ImportedImage {
            image: s.files.image.clone(),
            name: s.name.clone(),
            positives: s.positives.clone(),
            negatives: s.negatives.clone(),
            object: ds
                .objects()
                .and_then(|m| m.by_image.get(&s.id))
                .map(|o| o.description.clone()),
            depth: s.files.depth.clone(),
        })
        .collect())
}

/// A label file's text, refused past `max` bytes.
pub(crate) fn read_bounded(file: &Path, max: u64) -> Result<String> {
    let size = std::fs::metadata(file).map_err(DataError::io(file))?.len();
    if size > max {
        return Err(DataError::Input(format!(
            "{}: {size} bytes, more than the {max} a label file may have",
            file.display()
        )));
    }
    std::fs::read_to_string(file).map_err(DataError::io(file))
}

/// Reads `image,object` rows (a header row `image,object` is skipped).
fn read_objects(file: &Path) -> Result<BTreeMap<String, String>> {
    let text = read_bounded(file, csv::MAX_BYTES)?;
    let mut reader = csv::reader(&text);
    let mut out = BTreeMap::new();
    for record in reader.records() {
        let record = record.map_err(|e| csv::csv_error(file, e))?;
        let line = record.position().map_or(0, |p| p.line() as usize);
        let bad = |message: String| DataError::LabelLine {
            path: file.to_path_buf(),
            line,
            message,
        };
        if record.len() != 2 {
            return Err(bad(format!(
                "expected 2 fields `image,object`, found {}",
                record.len()
            )));
        }
        if line == 1 && &record[0] == "image" && &record[1] == "object" {
            continue;
        }
        if record[1].is_empty() {
            return Err(bad("the object is empty".into()));
        }
        if let Some(previous) = out.insert(record[0].to_string(), record[1].to_string())
            && previous != record[1]
        {
            return Err(bad(format!(
                "image {} is given two objects: {previous} and {}",
                &record[0], &record[1]
            )));
        }
    }
    Ok(out)
}

/// Where in a label file a label is, for messages.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum At {
    /// A 1-based line.
    Line(usize),
    /// A named element (`imagePath`, `shapes[2]`).
    Element(String),
}

impl At {
    /// The error `message` at this place of `file`.
    pub fn error(&self, file: &Path, message: String) -> DataError {
        match self {
            At::Line(line) => DataError::LabelLine {
                path: file.to_path_buf(),
                line: *line,
                message,
            },
            At::Element(element) => DataError::LabelElement {
                path: file.to_path_buf(),
                element: element.clone(),
                message,
            },
        }
    }
}

/// One label as a parser reads it from text, before its image is looked up (so that the
/// parsers run, and are fuzzed, without a filesystem).
#[derive(Debug, Clone, PartialEq)]
pub struct ParsedLabel {
    /// The image's name, relative to `--images`.
    pub image: String,
    /// Where the label is.
    pub at: At,
    /// The grasp; `None` for an image listed without one.
    pub grasp: Option<(GraspRect, Polarity)>,
}

/// Looks each label's image up below `images` ([`image_path`]) and collects the grasps of
/// each image, in the order they come.
pub fn resolve(labels: Vec<ParsedLabel>, file: &Path, images: &Path) -> Result<Vec<ImportedImage>> {
    let mut out = Collector::default();
    let mut paths: BTreeMap<String, PathBuf> = BTreeMap::new();
    for label in labels {
        let path = match paths.get(&label.image) {
            Some(p) => p.clone(),
            None => {
                let p = image_path(images, &label.image).map_err(|m| label.at.error(file, m))?;
                paths.insert(label.image.clone(), p.clone());
                p
            }
        };
        match label.grasp {
            Some((rect, polarity)) => out.add(&label.image, &path, rect, polarity),
            None => {
                out.touch(&label.image, &path);
            }
        }
    }
    Ok(out.finish())
}

/// The image file `name` (relative, as a label file gives it) below `images`: an absolute
/// name, or one that climbs out with `..`, is refused, and so is a file that does not exist.
pub fn image_path(images: &Path, name: &str) -> std::result::Result<PathBuf, String> {
    let rel = Path::new(name);
    if name.is_empty()
        || rel
            .components()
            .any(|c| !matches!(c, Component::Normal(_) | Component::CurDir))
    {
        return Err(format!(
            "image `{name}` must be a relative path inside the images folder (no `..`, not absolute)"
        ));
    }
    let path = images.join(rel);
    if !path.is_file() {
        return Err(format!("no such image file {}", path.display()));
    }
    Ok(path)
}

/// Collects the rectangles of each image name, in the order they come.
#[derive(Default)]
pub(crate) struct Collector {
    by_name: BTreeMap<String, ImportedImage>,
}

impl Collector {
    /// Adds a rectangle of `name` (its file `image`).
    pub(crate) fn add(&mut self, name: &str, image: &Path, rect: GraspRect, polarity: Polarity) {
        let entry = self.touch(name, image);
        match polarity {
            Polarity::Positive => entry.positives.push(rect),
            Polarity::Negative => entry.negatives.push(rect),
        }
    }

    /// The image `name`, added without rectangles when it is new (a label file without
    /// labels still lists its image, so that it is reported).
    pub(crate) fn touch(&mut self, name: &str, image: &Path) -> &mut ImportedImage {
        self.by_name
            .entry(name.to_string())
            .or_insert_with(|| ImportedImage {
                image: image.to_path_buf(),
                name: name.to_string(),
                positives: Vec::new(),
                negatives: Vec::new(),
                object: None,
                depth: None,
            })
    }

    pub(crate) fn finish(self) -> Vec<ImportedImage> {
        self.by_name.into_values().collect()
    }
}

/// The rectangle of four corners in Cornell's order, or the reason it is not one.
pub(crate) fn rect_from_points(p: [[f64; 2]; 4]) -> std::result::Result<GraspRect, String> {
    if p.iter().flatten().any(|v| !v.is_finite()) {
        return Err("a corner is not finite".into());
    }
    let rect = GraspRect::from_corners(p.map(|[x, y]| Point::new(x, y)))
        .map_err(|e| format!("not a grasp rectangle: {e}"))?;
    checked(rect)
}

/// A rectangle with both sides positive, else the reason.
pub(crate) fn checked(rect: GraspRect) -> std::result::Result<GraspRect, String> {
    if !(rect.w > 0.0 && rect.h > 0.0) {
        return Err(format!(
            "the rectangle has zero size (opening {}, jaw {})",
            rect.w, rect.h
        ));
    }
    Ok(rect)
}

/// The most images a Cornell-named dataset holds (`pcd0000` … `pcd9999`).
pub const MAX_IMAGES: usize = 10_000;

/// Writes `images` to `out` (absent or an empty folder) in the flat Cornell layout; see the
/// module docs. Images without a positive rectangle are left out and listed in the summary
/// (Cornell needs one). Written into a staging folder beside `out`, then renamed into place.
pub fn write_cornell(images: Vec<ImportedImage>, out: &Path) -> Result<ImportSummary> {
    write_cornell_as(images, out, false)
}

/// [`write_cornell`] of images to be labelled (`--from images`): every image is kept, and an
/// image without any rectangle gets no label files (the labelling page lists it unlabelled;
/// training refuses the dataset, naming the missing file, until every image is labelled).
pub fn write_cornell_unlabelled(images: Vec<ImportedImage>, out: &Path) -> Result<ImportSummary> {
    write_cornell_as(images, out, true)
}

fn write_cornell_as(
    mut images: Vec<ImportedImage>,
    out: &Path,
    unlabelled: bool,
) -> Result<ImportSummary> {
    let mut summary = ImportSummary::default();
    images.sort_by(|a, b| a.name.cmp(&b.name));
    images.retain(|im| {
        let keep = unlabelled || !im.positives.is_empty();
        if !keep {
            summary
                .skipped
                .push(format!("{}: no positive grasp rectangle", im.name));
        }
        keep
    });
    if images.is_empty() {
        return Err(DataError::Input(format!(
            "{}: none of the images has a positive grasp rectangle; nothing to write",
            out.display()
        )));
    }
    if images.len() > MAX_IMAGES {
        return Err(DataError::Input(format!(
            "{} images; a Cornell-named dataset holds at most {MAX_IMAGES} (pcd0000 to pcd9999)",
            images.len()
        )));
    }
    let known = images.iter().filter(|im| im.object.is_some()).count();
    if known != 0 && known != images.len() {
        let missing = images.iter().find(|im| im.object.is_none()).expect("one");
        return Err(DataError::Input(format!(
            "the objects of {known} images are known but not that of {}: give every image's object or none",
            missing.name
        )));
    }
    let staging = prepare_out(out)?;
    let written = write_files(&images, &staging, &mut summary);
    if let Err(e) = written {
        let _ = std::fs::remove_dir_all(&staging);
        return Err(e);
    }
    finish_out(&staging, out)?;
    Ok(summary)
}

fn write_files(images: &[ImportedImage], dir: &Path, summary: &mut ImportSummary) -> Result<()> {
    let mut sources = String::from("id\tsource\n");
    let mut objects: BTreeMap<&str, u32> = BTreeMap::new();
    let mut z = String::new();
    for (i, im) in images.iter().enumerate() {
        let id = ImageId(i as u32);
        let png = dir.join(format!("{id}r.png"));
        copy_as_png(&im.image, &png)?;
        // An image to be labelled (no rectangle at all) gets no label files yet.
        let labelled = !(im.positives.is_empty() && im.negatives.is_empty());
        for (suffix, rects) in [("cpos", &im.positives), ("cneg", &im.negatives)] {
            if labelled {
                let path = dir.join(format!("{id}{suffix}.txt"));
                std::fs::write(&path, format_rect_file(rects)).map_err(DataError::io(&path))?;
            }
        }
        if let Some(depth) = &im.depth {
            let path = dir.join(format!("{id}d.tiff"));
            std::fs::copy(depth, &path).map_err(DataError::io(&path))?;
        }
        if let Some(object) = &im.object {
            let next = objects.len() as u32;
            let number = *objects.entry(object.as_str()).or_insert(next);
            let info = ObjectInfo {
                object: number,
                // z.txt's description is whitespace-separated fields' middle: keep it one token.
                description: object.split_whitespace().collect::<Vec<_>>().join("_"),
                background: 0,
            };
            z.push_str(&ObjectMap::format_lines([(id, &info, im.positives.len())]));
        }
        sources.push_str(&format!("{id}\t{}\n", im.name));
        summary.images += 1;
        summary.positives += im.positives.len();
        summary.negatives += im.negatives.len();
    }
    if !objects.is_empty() {
        let path = dir.join("z.txt");
        std::fs::write(&path, z).map_err(DataError::io(&path))?;
        summary.objects = Some(objects.len());
    }
    let path = dir.join("sources.tsv");
    std::fs::write(&path, sources).map_err(DataError::io(&path))?;
    Ok(())
}

/// A PNG copy of an image: the file itself when it is a PNG, else decoded and re-encoded.
pub(crate) fn copy_as_png(image: &Path, to: &Path) -> Result<()> {
    let is_png = image
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    if is_png {
        std::fs::copy(image, to).map_err(DataError::io(to))?;
        return Ok(());
    }
    crate::load_rgb(image)?.save(to).map_err(|e| DataError::Io {
        path: to.to_path_buf(),
        source: std::io::Error::other(e),
    })
}

/// Checks that `out` is absent or an empty folder and makes the staging folder beside it.
pub(crate) fn prepare_out(out: &Path) -> Result<PathBuf> {
    if out.exists() {
        let mut entries = std::fs::read_dir(out).map_err(DataError::io(out))?;
        if entries.next().is_some() {
            return Err(DataError::Layout {
                dir: out.to_path_buf(),
                message: "is not empty; refusing to write a dataset over existing files".into(),
            });
        }
    }
    let name = out
        .file_name()
        .ok_or_else(|| DataError::Layout {
            dir: out.to_path_buf(),
            message: "names no folder".into(),
        })?
        .to_string_lossy();
    let parent = out.parent().filter(|p| !p.as_os_str().is_empty());
    let parent = parent.unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).map_err(DataError::io(parent))?;
    let staging = parent.join(format!(".{name}.import{}", std::process::id()));
    if staging.exists() {
        std::fs::remove_dir_all(&staging).map_err(DataError::io(&staging))?;
    }
    std::fs::create_dir(&staging).map_err(DataError::io(&staging))?;
    Ok(staging)
}

/// Renames the staging folder to `out` (removing `out` first when it is an empty folder).
pub(crate) fn finish_out(staging: &Path, out: &Path) -> Result<()> {
    if out.is_dir() {
        std::fs::remove_dir(out).map_err(DataError::io(out))?;
    }
    std::fs::rename(staging, out).map_err(|e| {
        let _ = std::fs::remove_dir_all(staging);
        DataError::Io {
            path: out.to_path_buf(),
            source: e,
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_name_their_class() {
        for p in ["", "1", "POS", "positive", "Grasp"] {
            assert_eq!(Polarity::parse(p), Some(Polarity::Positive), "{p}");
        }
        for n in ["0", "neg", "Negative", "non-grasp", "nongrasp", "no-grasp"] {
            assert_eq!(Polarity::parse(n), Some(Polarity::Negative), "{n}");
        }
        assert_eq!(Polarity::parse("mug"), None);
        assert_eq!("cvat".parse::<Source>().unwrap(), Source::Cvat);
        assert!(
            "yolo"
                .parse::<Source>()
                .unwrap_err()
                .to_string()
                .contains("expected one of: csv, dota, cvat, labelme, jacquard")
        );
    }

    #[test]
    fn label_files_past_their_bound_are_refused() {
        let t = tempfile::tempdir().unwrap();
        let f = t.path().join("big.csv");
        std::fs::write(&f, "0123456789a").unwrap();
        assert_eq!(read_bounded(&f, 11).unwrap(), "0123456789a");
        let e = read_bounded(&f, 10).unwrap_err().to_string();
        assert!(
            e.ends_with("big.csv: 11 bytes, more than the 10 a label file may have"),
            "{e}"
        );
    }

    #[test]
    fn image_names_stay_inside_the_images_folder() {
        let t = tempfile::tempdir().unwrap();
        std::fs::create_dir(t.path().join("sub")).unwrap();
        std::fs::write(t.path().join("sub/a.png"), b"x").unwrap();
        assert_eq!(
            image_path(t.path(), "sub/a.png").unwrap(),
            t.path().join("sub/a.png")
        );
        for name in ["../a.png", "sub/../../a.png", "/etc/passwd", ""] {
            let e = image_path(t.path(), name).unwrap_err();
            assert!(e.starts_with("image `"), "{name}: {e}");
            assert!(e.contains("relative path inside the images folder"), "{e}");
        }
        let e = image_path(t.path(), "b.png").unwrap_err();
        assert!(e.starts_with("no such image file"), "{e}");
        let e = At::Line(4).error(Path::new("labels.csv"), e).to_string();
        assert!(e.starts_with("labels.csv:4: no such image file"), "{e}");
    }
}
