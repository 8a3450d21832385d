//! The Jacquard grasping dataset's files (Depierre, Dellandréa and Chen, IROS 2018).
//!
//! # Layout
//!
//! The release is split into parts (`Jacquard_Dataset_0` …); each part holds one folder per
//! object, named by its ShapeNet model id, and each object folder holds up to five rendered
//! scenes `N` of it, 1024x1024 pixels each:
//!
//! ```text
//! <part>/<ID>/N_ID_RGB.png             colour image
//! <part>/<ID>/N_ID_perfect_depth.tiff  float32 depth in metres, rendered (no holes)
//! <part>/<ID>/N_ID_stereo_depth.tiff   float32 depth from simulated stereo (not read)
//! <part>/<ID>/N_ID_mask.png            object mask (not read)
//! <part>/<ID>/N_ID_grasps.txt          the grasps
//! ```
//!
//! A dataset folder is a part (object folders directly below it) or the release (parts
//! below it); [`Jacquard`] reads both. An image's name is `N_ID`, the
//! prefix its five files share; its object is its folder.
//!
//! # Grasp lines
//!
//! One grasp per line, `x;y;θ;opening;jaw size`: the centre in pixels (x right, y down), θ in
//! degrees, the opening (the jaws' separation along the grasp axis) and the jaw size (the
//! fingers' width across it) in pixels. The dataset's own description, as quoted in public
//! loaders: "all values are in image coordinates … y is toward the bottom of the image (and
//! therefore the angle is horizontally mirrored)". Consecutive lines with the same centre
//! repeat one grasp with other jaw sizes; each line is a positive label here, as in the
//! public loaders. Jacquard has no negative labels.
//!
//! **Angle sign.** Jacquard's θ turns the grasp axis from the image x axis towards +y, which
//! is *clockwise* on screen: the axis points along `(cos θ, sin θ)` in pixel coordinates.
//! r2grasp's angle ([`grasp_geom::GraspAngle`]) is counter-clockwise on screen, so a line's
//! rectangle has angle `−θ`, opening `w` = the opening and jaw edge `h` = the jaw size. This
//! is GG-CNN's reading (`dougsm/ggcnn`, `utils/dataset_processing/grasp.py`,
//! `load_from_jacquard_file`: `Grasp(center=[y, x], angle=-θ·π/180, length=w, width=h)`,
//! where its angle is counter-clockwise on screen and `length` is the opening), followed by
//! GR-ConvNet; the sources are in `docs/depth-sources.md`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use grasp_geom::GraspRect;

use super::{Format, Labels, ListedSample, Listing, nothing_found, read_dir_sorted};
use crate::error::{DataError, Result};
use crate::synth::{SynthConfig, SynthSummary};
use crate::z_file::{ObjectInfo, ObjectMap};
use crate::{ImageId, Layout, OpenOptions, SampleFiles};

/// The file name endings of one Jacquard scene, after its `N_ID_` prefix.
pub const RGB_SUFFIX: &str = "_RGB.png";
/// The grasp file ending.
pub const GRASPS_SUFFIX: &str = "_grasps.txt";
/// The rendered depth ending (what depth inputs read).
pub const PERFECT_DEPTH_SUFFIX: &str = "_perfect_depth.tiff";
/// The simulated stereo depth ending (not read).
pub const STEREO_DEPTH_SUFFIX: &str = "_stereo_depth.tiff";
/// The object mask ending (not read).
pub const MASK_SUFFIX: &str = "_mask.png";

/// What one file of an object folder is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JacquardFile {
    /// `N_ID_RGB.png`.
    Rgb,
    /// `N_ID_grasps.txt`.
    Grasps,
    /// `N_ID_perfect_depth.tiff`.
    PerfectDepth,
    /// `N_ID_stereo_depth.tiff`.
    StereoDepth,
    /// `N_ID_mask.png`.
    Mask,
}

/// Splits `3_1a2b_grasps.txt` into (`3_1a2b`, Grasps): the scene name `N_ID` (N decimal, ID
/// not empty) and the kind; `None` for any other name.
pub fn classify_name(file_name: &str) -> Option<(&str, JacquardFile)> {
    let kinds = [
        (RGB_SUFFIX, JacquardFile::Rgb),
        (GRASPS_SUFFIX, JacquardFile::Grasps),
        (PERFECT_DEPTH_SUFFIX, JacquardFile::PerfectDepth),
        (STEREO_DEPTH_SUFFIX, JacquardFile::StereoDepth),
        (MASK_SUFFIX, JacquardFile::Mask),
    ];
    let (name, kind) = kinds
        .iter()
        .find_map(|(suffix, kind)| file_name.strip_suffix(suffix).map(|n| (n, *kind)))?;
    let (n, id) = name.split_once('_')?;
    (!n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()) && !id.is_empty())
        .then_some((name, kind))
}

/// What is wrong with one line of a Jacquard grasp file.
#[derive(Debug, Clone, PartialEq)]
pub enum GraspLineProblem {
    /// The line does not hold five `;`-separated fields.
    FieldCount {
        /// How many fields were found.
        found: usize,
    },
    /// A field is not a decimal number.
    NotANumber {
        /// Which field (`x`, `y`, `theta`, `opening`, `jaw size`).
        field: &'static str,
        /// The field as written.
        token: String,
    },
    /// A field is NaN or infinite.
    NonFinite {
        /// Which field.
        field: &'static str,
        /// The field as written.
        token: String,
    },
    /// The opening or the jaw size is negative.
    NegativeSize {
        /// Which field.
        field: &'static str,
        /// Its value.
        value: f64,
    },
}

const FIELDS: [&str; 5] = ["x", "y", "theta", "opening", "jaw size"];

impl std::fmt::Display for GraspLineProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            GraspLineProblem::FieldCount { found } => write!(
                f,
                "expected five fields `x;y;theta;opening;jaw size`, found {found}"
            ),
            GraspLineProblem::NotANumber { field, token } => {
                write!(f, "{field} `{token}` is not a number")
            }
            GraspLineProblem::NonFinite { field, token } => {
                write!(f, "{field} `{token}` is not finite")
            }
            GraspLineProblem::NegativeSize { field, value } => {
                write!(f, "{field} {value} is negative")
            }
        }
    }
}

/// The rectangle of one Jacquard grasp: centre `(x, y)`, opening `w`, jaw size `h`, and
/// Jacquard's clockwise-on-screen `theta_deg` turned into r2grasp's counter-clockwise angle.
pub fn rect_from_jacquard(
    x: f64,
    y: f64,
    theta_deg: f64,
    opening: f64,
    jaw: f64,
) -> std::result::Result<GraspRect, grasp_geom::GeomError> {
    GraspRect::from_degrees(x, y, opening, jaw, -theta_deg)
}

/// A rectangle as Jacquard writes it: `(x, y, θ, opening, jaw size)`, θ in degrees clockwise
/// on screen, in `(-90°, 90°]`.
pub fn rect_to_jacquard(r: &GraspRect) -> [f64; 5] {
    let theta = -r.angle.degrees();
    [r.cx, r.cy, theta, r.w, r.h]
}

/// Reads and parses a grasp file.
pub fn read_grasps_file(path: &Path) -> Result<Vec<GraspRect>> {
    let text = std::fs::read_to_string(path).map_err(DataError::io(path))?;
    parse_grasps_file(&text, path)
}

/// Parses the text of a grasp file (blank lines and CRLF endings are accepted); `path` names
/// it in errors, each with its 1-based line. A file without a grasp is an error.
pub fn parse_grasps_file(text: &str, path: &Path) -> Result<Vec<GraspRect>> {
    let err = |line: usize, problem: GraspLineProblem| DataError::GraspFile {
        path: path.to_path_buf(),
        line,
        problem,
    };
    let mut rects = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = raw.trim();
        if line.is_empty() {
            continue;
        }
        let tokens: Vec<&str> = line.split(';').map(str::trim).collect();
        if tokens.len() != 5 {
            return Err(err(
                line_no,
                GraspLineProblem::FieldCount {
                    found: tokens.len(),
                },
            ));
        }
        let mut v = [0.0f64; 5];
        for ((slot, token), field) in v.iter_mut().zip(&tokens).zip(FIELDS) {
            let value: f64 = token.parse().map_err(|_| {
                err(
                    line_no,
                    GraspLineProblem::NotANumber {
                        field,
                        token: (*token).to_string(),
                    },
                )
            })?;
            if !value.is_finite() {
                return Err(err(
                    line_no,
                    GraspLineProblem::NonFinite {
                        field,
                        token: (*token).to_string(),
                    },
                ));
            }
            *slot = value;
        }
        for (k, field) in [(3, FIELDS[3]), (4, FIELDS[4])] {
            if v[k] < 0.0 {
                return Err(err(
                    line_no,
                    GraspLineProblem::NegativeSize { field, value: v[k] },
                ));
            }
        }
        rects.push(rect_from_jacquard(v[0], v[1], v[2], v[3], v[4]).expect("checked finite"));
    }
    if rects.is_empty() {
        return Err(DataError::EmptyGraspFile {
            path: path.to_path_buf(),
        });
    }
    Ok(rects)
}

/// Writes rectangles as a grasp file, one `x;y;θ;opening;jaw size` line each (three
/// decimals, `\n` endings).
pub fn format_grasps_file(rects: &[GraspRect]) -> String {
    let mut s = String::new();
    for r in rects {
        let [x, y, theta, w, h] = rect_to_jacquard(r);
        // `+ 0.0` writes -0.0 as 0.
        s.push_str(&format!(
            "{:.3};{:.3};{:.3};{:.3};{:.3}\n",
            x + 0.0,
            y + 0.0,
            theta + 0.0,
            w + 0.0,
            h + 0.0
        ));
    }
    s
}

/// The Jacquard format (`jacquard`).
pub struct Jacquard;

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
                classify_name(n),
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

/// The files of one scene, as found.
#[derive(Default)]
struct SceneFiles {
    image: Option<PathBuf>,
    grasps: Option<PathBuf>,
    depth: Option<PathBuf>,
}

impl Format for Jacquard {
    fn name(&self) -> &'static str {
        "jacquard"
    }

    fn title(&self) -> &'static str {
        "Jacquard"
    }

    fn expected(&self) -> &'static str {
        "Jacquard's object folders of N_ID_RGB.png with N_ID_grasps.txt (this folder, its \
         subfolders, or the folders of its part folders)"
    }

    fn detect(&self, dir: &Path) -> Result<bool> {
        Ok(!jacquard_folders(dir)?.objects.is_empty())
    }

    /// Images are numbered in folder order, then by scene number; the object of an image is
    /// its folder.
    fn list(&self, dir: &Path, options: &OpenOptions) -> Result<Listing> {
        let JacquardFolders {
            objects: folders,
            parts,
        } = jacquard_folders(dir)?;
        if folders.is_empty() {
            return Err(nothing_found(dir, Some(self)));
        }
        let mut samples = Vec::new();
        let mut objects = ObjectMap::default();
        let mut seen: BTreeMap<String, PathBuf> = BTreeMap::new();
        for (object, (rel, folder)) in folders.iter().enumerate() {
            // scene name → (number, files)
            let mut scenes: BTreeMap<String, (u64, SceneFiles)> = BTreeMap::new();
            for (name, path, is_dir) in read_dir_sorted(folder)? {
                if is_dir {
                    continue;
                }
                let Some((scene, kind)) = classify_name(&name) else {
                    continue;
                };
                let slot = &mut scenes
                    .entry(scene.to_string())
                    .or_insert_with(|| {
                        let n = scene
                            .split_once('_')
                            .and_then(|(n, _)| n.parse().ok())
                            .unwrap_or(u64::MAX);
                        (n, SceneFiles::default())
                    })
                    .1;
                match kind {
                    JacquardFile::Rgb => slot.image = Some(path),
                    JacquardFile::Grasps => slot.grasps = Some(path),
                    JacquardFile::PerfectDepth => slot.depth = Some(path),
                    JacquardFile::StereoDepth | JacquardFile::Mask => {}
                }
            }
            let mut scenes: Vec<(String, (u64, SceneFiles))> = scenes
                .into_iter()
                .filter(|(_, (_, f))| f.image.is_some() || f.grasps.is_some() || f.depth.is_some())
                .collect();
            scenes.sort_by(|a, b| (a.1.0, &a.0).cmp(&(b.1.0, &b.0)));
            for (scene, (_, f)) in scenes {
                let here = folder.join(format!("{scene}{RGB_SUFFIX}"));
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
                    labels: f.grasps.clone().or(f.depth.clone()).expect("one file"),
                    expected: here.clone(),
                })?;
                let expected = folder.join(format!("{scene}{GRASPS_SUFFIX}"));
                let labels = match f.grasps {
                    Some(p) => p,
                    None if options.unlabelled => expected,
                    None => {
                        return Err(DataError::MissingLabels {
                            image: image.clone(),
                            expected,
                        });
                    }
                };
                samples.push(ListedSample {
                    id,
                    name: scene,
                    files: SampleFiles {
                        image,
                        labels,
                        negative_labels: None,
                        depth: f.depth,
                    },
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
        Ok(Listing {
            layout: Layout::ObjectFolders {
                parts,
                objects: folders.len(),
            },
            samples,
            objects: Some(objects),
            objects_file: None,
        })
    }

    fn read_labels(&self, files: &SampleFiles) -> Result<Labels> {
        Ok(Labels {
            positives: read_grasps_file(&files.labels)?,
            ..Labels::default()
        })
    }

    fn read_labels_allowing_empty(&self, files: &SampleFiles) -> Result<Labels> {
        let text = match std::fs::read_to_string(&files.labels) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
            Err(e) => return Err(DataError::io(&files.labels)(e)),
        };
        if text.trim().is_empty() {
            return Ok(Labels::default());
        }
        Ok(Labels {
            positives: parse_grasps_file(&text, &files.labels)?,
            ..Labels::default()
        })
    }

    /// `N_ID_grasps.txt`; Jacquard has no negatives, so a negative is refused.
    fn format_labels(
        &self,
        files: &SampleFiles,
        labels: &Labels,
    ) -> Result<Vec<(PathBuf, String)>> {
        if !labels.negatives.is_empty() {
            return Err(DataError::Input(format!(
                "{}: Jacquard has no negative labels ({} given)",
                files.labels.display(),
                labels.negatives.len()
            )));
        }
        Ok(vec![(
            files.labels.clone(),
            format_grasps_file(&labels.positives),
        )])
    }

    fn image_name(&self, file_name: &str) -> Option<String> {
        match classify_name(file_name)? {
            (scene, JacquardFile::Rgb) => Some(scene.to_string()),
            _ => None,
        }
    }

    /// The object masks `N_ID_mask.png`.
    fn is_auxiliary_image(&self, file_name: &str) -> bool {
        matches!(classify_name(file_name), Some((_, JacquardFile::Mask)))
    }

    fn depth_file(&self, image_file_name: &str) -> Option<String> {
        match classify_name(image_file_name)? {
            (scene, JacquardFile::Rgb) => Some(format!("{scene}{PERFECT_DEPTH_SUFFIX}")),
            _ => None,
        }
    }

    fn depth_naming(&self) -> &'static str {
        "N_ID_perfect_depth.tiff beside N_ID_RGB.png"
    }

    /// The paper's 320 px crop suits Cornell's 640x480 frames, not Jacquard's 1024x1024
    /// renders, where it cuts most grasps off.
    fn crop_warning(&self, crop: u32, side: u32) -> Option<String> {
        (crop * 2 < side).then(|| {
            format!(
                "data.crop = {crop} keeps the centre {crop} px of {side} px Jacquard images, where \
                 most grasps lie outside it; configs/jacquard.toml crops the whole image (data.crop = 1024)"
            )
        })
    }

    fn synthesize(&self, config: &SynthConfig, side: u32, out: &Path) -> Result<SynthSummary> {
        crate::synth::write_jacquard_dataset(config, side, out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Vec<GraspRect>> {
        parse_grasps_file(text, Path::new("3_abc_grasps.txt"))
    }

    #[test]
    fn names_split_into_scene_and_kind() {
        assert_eq!(
            classify_name("3_1a2b3c_grasps.txt"),
            Some(("3_1a2b3c", JacquardFile::Grasps))
        );
        assert_eq!(
            classify_name("0_1a2b3c_perfect_depth.tiff"),
            Some(("0_1a2b3c", JacquardFile::PerfectDepth))
        );
        assert_eq!(
            classify_name("12_a_b_RGB.png"),
            Some(("12_a_b", JacquardFile::Rgb))
        );
        for other in [
            "x_1a2b_RGB.png",
            "_1a2b_RGB.png",
            "3__RGB.png",
            "3_1a2b_rgb.png",
            "pcd0100r.png",
        ] {
            assert_eq!(classify_name(other), None, "{other}");
        }
    }

    /// The convention of the module docs, checked on the axis: a line with θ = 30° has its
    /// opening axis along (cos 30°, sin 30°) in pixel coordinates (x right, y down), i.e.
    /// turned clockwise on screen, and its opening is the rectangle's `w`.
    #[test]
    fn positive_theta_turns_the_axis_clockwise_on_screen() {
        let r = &parse("100.5;200;30;40;10\n").unwrap()[0];
        let (u, _) = r.axes();
        let t = 30f64.to_radians();
        assert!(
            (u.x - t.cos()).abs() < 1e-12 && (u.y - t.sin()).abs() < 1e-12,
            "{u:?}"
        );
        assert_eq!((r.cx, r.cy, r.w, r.h), (100.5, 200.0, 40.0, 10.0));
        assert!((r.angle.degrees() + 30.0).abs() < 1e-12);
        // And back.
        let [x, y, theta, w, h] = rect_to_jacquard(r);
        assert_eq!((x, y, w, h), (100.5, 200.0, 40.0, 10.0));
        assert!((theta - 30.0).abs() < 1e-12);
    }

    #[test]
    fn files_round_trip_through_the_writer() {
        let rects = vec![
            GraspRect::from_degrees(512.25, 480.0, 60.5, 20.0, 12.5).unwrap(),
            GraspRect::from_degrees(10.0, 1000.0, 0.0, 5.0, -89.0).unwrap(),
        ];
        let text = format_grasps_file(&rects);
        let back = parse(&text).unwrap();
        assert_eq!(back.len(), 2);
        for (a, b) in rects.iter().zip(&back) {
            assert!((a.cx - b.cx).abs() < 1e-3 && (a.cy - b.cy).abs() < 1e-3);
            assert!((a.w - b.w).abs() < 1e-3 && (a.h - b.h).abs() < 1e-3);
            assert!(a.angle.difference_degrees(b.angle) < 1e-3);
        }
        // CRLF, blank lines and spaces around fields, as hand-edited files have.
        let back = parse("\r\n 1;2;3;4;5 \r\n\r\n6 ; 7 ; -8 ; 9 ; 10\r\n").unwrap();
        assert_eq!(back.len(), 2);
    }

    #[test]
    fn bad_lines_name_the_file_and_line() {
        let cases = [
            (
                "1;2;3;4;5\n1;2;3;4\n",
                "3_abc_grasps.txt:2: expected five fields `x;y;theta;opening;jaw size`, found 4",
            ),
            (
                "1 2 3 4 5\n",
                "3_abc_grasps.txt:1: expected five fields `x;y;theta;opening;jaw size`, found 1",
            ),
            (
                "\n1;2;x3;4;5\n",
                "3_abc_grasps.txt:2: theta `x3` is not a number",
            ),
            (
                "1;2;3;NaN;5\n",
                "3_abc_grasps.txt:1: opening `NaN` is not finite",
            ),
            ("1;inf;3;4;5\n", "3_abc_grasps.txt:1: y `inf` is not finite"),
            (
                "1;2;3;4;-5\n",
                "3_abc_grasps.txt:1: jaw size -5 is negative",
            ),
            (
                "\n \r\n",
                "3_abc_grasps.txt: no grasps (expected lines `x;y;theta;opening;jaw size`)",
            ),
        ];
        for (text, expected) in cases {
            let e = parse(text).unwrap_err().to_string();
            assert_eq!(e, expected, "{text:?}");
        }
    }
}
