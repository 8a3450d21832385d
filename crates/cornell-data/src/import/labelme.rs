//! labelme's JSON files: one per image, a file or a folder of them.
//!
//! As labelme writes them (its `LabelFile.save`): an object with `shapes` — each
//! `{"label", "points": [[x, y], …], "shape_type", "group_id", "flags"}` — and `imagePath`,
//! `imageHeight`, `imageWidth` (and `imageData`, the image itself, not read here). Read here:
//! - `"shape_type": "polygon"` with 4 points: the corners in Cornell's order (`p0 → p1` the
//!   opening);
//! - `"shape_type": "rectangle"` (2 points, opposite corners): an axis-aligned grasp whose
//!   horizontal side is the opening;
//! - any other shape type is refused, naming the shape, so that no label is dropped unseen.
//!
//! The shape's `label` is the grasp's class ([`Polarity::parse`]). `imagePath` is written by
//! labelme relative to the JSON file, often with `..` or Windows separators; the image is its
//! file name looked up in `--images`.

use std::path::Path;

use serde::Deserialize;

use super::{
    At, Collector, ImportedImage, ParsedLabel, Polarity, checked, rect_from_points, resolve,
};
use crate::error::{DataError, Result};
use crate::format::read_dir_sorted;

/// The largest JSON file read (labelme embeds the image as base64 in `imageData`).
pub const MAX_BYTES: u64 = 256 << 20;

#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct LabelFile {
    shapes: Vec<Shape>,
    image_path: String,
}

#[derive(Deserialize)]
struct Shape {
    #[serde(default)]
    label: String,
    points: Vec<[f64; 2]>,
    #[serde(default = "polygon")]
    shape_type: String,
}

fn polygon() -> String {
    "polygon".into()
}

/// Reads `labels` (a `.json` file, or every `*.json` in a folder); images are looked up in
/// `images` by file name.
pub fn read(labels: &Path, images: &Path) -> Result<Vec<ImportedImage>> {
    let files: Vec<_> = if labels.is_dir() {
        read_dir_sorted(labels)?
            .into_iter()
            .filter(|(n, _, d)| !d && n.ends_with(".json"))
            .map(|(_, p, _)| p)
            .collect()
    } else {
        vec![labels.to_path_buf()]
    };
    let mut out = Collector::default();
    for file in files {
        read_file(&file, images, &mut out)?;
    }
    Ok(out.finish())
}

fn read_file(file: &Path, images: &Path, out: &mut Collector) -> Result<()> {
    let text = super::read_bounded(file, MAX_BYTES)?;
    let labels = parse(&text, file)?;
    for label in resolve(labels, file, images)? {
        out.touch(&label.name, &label.image);
        for r in label.positives {
            out.add(&label.name, &label.image, r, Polarity::Positive);
        }
        for r in label.negatives {
            out.add(&label.name, &label.image, r, Polarity::Negative);
        }
    }
    Ok(())
}

/// Parses one labelme file's text; `file` names it in errors. The image is `imagePath`'s
/// file name.
pub fn parse(text: &str, file: &Path) -> Result<Vec<ParsedLabel>> {
    let parsed: LabelFile = serde_json::from_str(text).map_err(|e| DataError::LabelLine {
        path: file.to_path_buf(),
        line: e.line(),
        message: format!("not a labelme file: {e}"),
    })?;
    let name = parsed
        .image_path
        .rsplit(['/', '\\'])
        .next()
        .unwrap_or_default()
        .to_string();
    let mut out = vec![ParsedLabel {
        image: name.clone(),
        at: At::Element("imagePath".into()),
        grasp: None,
    }];
    for (i, shape) in parsed.shapes.iter().enumerate() {
        let at = At::Element(format!("shapes[{i}]"));
        let bad = |message: String| at.error(file, message);
        let rect = match (shape.shape_type.as_str(), shape.points.as_slice()) {
            ("polygon", &[a, b, c, d]) => rect_from_points([a, b, c, d]).map_err(bad)?,
            ("polygon", p) => {
                return Err(bad(format!(
                    "a grasp polygon has 4 points, this one {}",
                    p.len()
                )));
            }
            ("rectangle", &[[x0, y0], [x1, y1]]) => {
                if ![x0, y0, x1, y1].iter().all(|v| v.is_finite()) {
                    return Err(bad("a corner is not finite".into()));
                }
                let rect = grasp_geom::GraspRect::new(
                    (x0 + x1) / 2.0,
                    (y0 + y1) / 2.0,
                    (x1 - x0).abs(),
                    (y1 - y0).abs(),
                    0.0,
                )
                .map_err(|e| bad(e.to_string()))?;
                checked(rect).map_err(bad)?
            }
            ("rectangle", p) => {
                return Err(bad(format!(
                    "a rectangle has 2 points, this one {}",
                    p.len()
                )));
            }
            (other, _) => {
                return Err(bad(format!(
                    "shape_type `{other}` is not a grasp shape (a 4-point polygon or a rectangle)"
                )));
            }
        };
        let polarity =
            Polarity::parse(&shape.label).ok_or_else(|| bad(Polarity::unknown(&shape.label)))?;
        out.push(ParsedLabel {
            image: name.clone(),
            at: at.clone(),
            grasp: Some((rect, polarity)),
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use grasp_geom::GraspRect;

    /// A file as labelme writes one (imagePath relative to the JSON, with `..`).
    const JSON: &str = r#"{
  "version": "5.5.0",
  "flags": {},
  "shapes": [
    {"label": "grasp", "points": [[10.0, 20.0], [50.0, 20.0], [50.0, 30.0], [10.0, 30.0]],
     "group_id": null, "description": "", "shape_type": "polygon", "flags": {}, "mask": null},
    {"label": "negative", "points": [[100.0, 50.0], [140.0, 70.0]],
     "group_id": null, "shape_type": "rectangle", "flags": {}}
  ],
  "imagePath": "..\\images\\a.png",
  "imageData": null,
  "imageHeight": 480,
  "imageWidth": 640
}"#;

    #[test]
    fn files_read_as_documented() {
        let t = tempfile::tempdir().unwrap();
        std::fs::write(t.path().join("a.png"), b"x").unwrap();
        let file = t.path().join("a.json");
        std::fs::write(&file, JSON).unwrap();
        let got = read(&file, t.path()).unwrap();
        assert_eq!(got.len(), 1);
        assert_eq!(got[0].name, "a.png");
        let grasp = GraspRect::from_degrees(30.0, 25.0, 40.0, 10.0, 0.0).unwrap();
        assert!(got[0].positives[0].approx_eq(&grasp, 1e-9));
        let neg = GraspRect::from_degrees(120.0, 60.0, 40.0, 20.0, 0.0).unwrap();
        assert!(got[0].negatives[0].approx_eq(&neg, 1e-9));
        // The folder form reads the same file.
        assert_eq!(read(t.path(), t.path()).unwrap(), got);
    }

    #[test]
    fn bad_shapes_name_the_file_and_shape() {
        let t = tempfile::tempdir().unwrap();
        std::fs::write(t.path().join("a.png"), b"x").unwrap();
        let file = t.path().join("a.json");
        let with = |shape: &str| {
            format!(
                r#"{{"shapes": [{{"label": "grasp", "points": [[1,2],[3,2],[3,4],[1,4]]}}, {shape}], "imagePath": "a.png"}}"#
            )
        };
        let cases = [
            (
                with(
                    r#"{"label": "grasp", "points": [[1,2],[3,4],[5,6]], "shape_type": "polygon"}"#,
                ),
                "shapes[1]: a grasp polygon has 4 points, this one 3",
            ),
            (
                with(r#"{"label": "grasp", "points": [[1,2]], "shape_type": "rectangle"}"#),
                "shapes[1]: a rectangle has 2 points, this one 1",
            ),
            (
                with(r#"{"label": "grasp", "points": [[1,2],[1,8]], "shape_type": "rectangle"}"#),
                "shapes[1]: the rectangle has zero size",
            ),
            (
                with(r#"{"label": "grasp", "points": [[1,2],[3,4]], "shape_type": "circle"}"#),
                "shapes[1]: shape_type `circle` is not a grasp shape",
            ),
            (
                with(
                    r#"{"label": "mug", "points": [[1,2],[3,2],[3,4],[1,4]], "shape_type": "polygon"}"#,
                ),
                "shapes[1]: unknown grasp label `mug`",
            ),
            (
                r#"{"shapes": [], "imagePath": "b.png"}"#.to_string(),
                "imagePath: no such image file",
            ),
        ];
        for (json, expected) in cases {
            std::fs::write(&file, &json).unwrap();
            let e = read(&file, t.path()).unwrap_err().to_string();
            assert!(
                e.starts_with(&format!("{}: ", file.display())) && e.contains(expected),
                "{json}: {e}"
            );
        }
        std::fs::write(&file, "{\"shapes\": [\n  {\"points\": 3}\n]}").unwrap();
        let e = read(&file, t.path()).unwrap_err().to_string();
        assert!(
            e.starts_with(&format!("{}:2: not a labelme file", file.display())),
            "{e}"
        );
    }
}
