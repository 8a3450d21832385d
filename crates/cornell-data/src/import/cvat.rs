//! CVAT's "CVAT for images 1.1" XML (`annotations.xml` of a task export).
//!
//! As CVAT's description of the format gives it: an `<annotations>` root with a `<version>`,
//! a `<meta>` block and one `<image id name width height>` per image, holding its shapes.
//! Read here:
//! - `<box label xtl ytl xbr ybr [rotation]>`: an axis-aligned box turned by `rotation`
//!   degrees about its centre. CVAT turns it clockwise on screen (its own conversion of rotated
//!   boxes to polygons, `RotatedBoxesToPolygons` in `cvat/apps/dataset_manager`, maps a point
//!   by `x' = cx + cos a·(x − cx) − sin a·(y − cy)`, `y' = cy + sin a·(x − cx) + cos a·(y − cy)`
//!   in image coordinates, y down), so the grasp's angle is `−rotation`; the box's width
//!   `xbr − xtl` is the opening, its height the jaw.
//! - `<polygon label points="x,y;x,y;x,y;x,y">`: four corners in Cornell's order.
//! - `<tag>` (an image-level label) is skipped; any other shape (`polyline`, `points`,
//!   `ellipse`, `mask`, `cuboid`, `skeleton`) is refused, naming its line, so that no label
//!   is dropped unseen.
//!
//! The shape's `label` is the grasp's class ([`Polarity::parse`]). The image's `name` is its
//! path relative to `--images`.

use std::path::Path;

use grasp_geom::GraspRect;

use super::{At, ImportedImage, ParsedLabel, Polarity, checked, rect_from_points, resolve};
use crate::error::{DataError, Result};

/// The largest XML file read (a 100 k-image task is about 50 MB).
pub const MAX_BYTES: u64 = 512 << 20;

/// Reads `file`; image names are relative to `images`.
pub fn read(file: &Path, images: &Path) -> Result<Vec<ImportedImage>> {
    let text = super::read_bounded(file, MAX_BYTES)?;
    resolve(parse(&text, file)?, file, images)
}

/// Parses the text of an annotations file; `file` names it in errors.
pub fn parse(text: &str, file: &Path) -> Result<Vec<ParsedLabel>> {
    let doc = roxmltree::Document::parse(text).map_err(|e| DataError::LabelLine {
        path: file.to_path_buf(),
        line: e.pos().row as usize,
        message: format!("not well-formed XML: {e}"),
    })?;
    let line_of = |node: roxmltree::Node| doc.text_pos_at(node.range().start).row as usize;
    let root = doc.root_element();
    if root.tag_name().name() != "annotations" {
        return Err(DataError::LabelLine {
            path: file.to_path_buf(),
            line: line_of(root),
            message: format!(
                "the root element is <{}>, not CVAT's <annotations>",
                root.tag_name().name()
            ),
        });
    }
    let mut out = Vec::new();
    for image in root.children().filter(|n| n.has_tag_name("image")) {
        let line = line_of(image);
        let name = image
            .attribute("name")
            .ok_or_else(|| DataError::LabelLine {
                path: file.to_path_buf(),
                line,
                message: "<image> without a name".into(),
            })?;
        out.push(ParsedLabel {
            image: name.to_string(),
            at: At::Line(line),
            grasp: None,
        });
        for shape in image.children().filter(roxmltree::Node::is_element) {
            let line = line_of(shape);
            let bad = |message: String| DataError::LabelLine {
                path: file.to_path_buf(),
                line,
                message,
            };
            let kind = shape.tag_name().name();
            let rect = match kind {
                "tag" => continue,
                "box" => box_rect(shape).map_err(bad)?,
                "polygon" => polygon_rect(shape).map_err(bad)?,
                other => {
                    return Err(bad(format!(
                        "<{other}> is not a grasp shape (a rotated <box> or a 4-point <polygon>)"
                    )));
                }
            };
            let label = shape.attribute("label").unwrap_or("");
            let polarity = Polarity::parse(label).ok_or_else(|| bad(Polarity::unknown(label)))?;
            out.push(ParsedLabel {
                image: name.to_string(),
                at: At::Line(line),
                grasp: Some((rect, polarity)),
            });
        }
    }
    Ok(out)
}

fn number(node: roxmltree::Node, key: &str) -> std::result::Result<f64, String> {
    let token = node
        .attribute(key)
        .ok_or_else(|| format!("<{}> without `{key}`", node.tag_name().name()))?;
    token
        .trim()
        .parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| format!("{key}=\"{token}\" is not a finite number"))
}

fn box_rect(node: roxmltree::Node) -> std::result::Result<GraspRect, String> {
    let (xtl, ytl, xbr, ybr) = (
        number(node, "xtl")?,
        number(node, "ytl")?,
        number(node, "xbr")?,
        number(node, "ybr")?,
    );
    let rotation = match node.attribute("rotation") {
        None => 0.0,
        Some(_) => number(node, "rotation")?,
    };
    if xbr < xtl || ybr < ytl {
        return Err(format!(
            "the box's corners are swapped (xtl {xtl} > xbr {xbr} or ytl {ytl} > ybr {ybr})"
        ));
    }
    let rect = GraspRect::from_degrees(
        (xtl + xbr) / 2.0,
        (ytl + ybr) / 2.0,
        xbr - xtl,
        ybr - ytl,
        -rotation,
    )
    .map_err(|e| e.to_string())?;
    checked(rect)
}

fn polygon_rect(node: roxmltree::Node) -> std::result::Result<GraspRect, String> {
    let points = node
        .attribute("points")
        .ok_or("<polygon> without `points`")?;
    let parsed: Vec<[f64; 2]> = points
        .split(';')
        .map(|p| {
            let (x, y) = p.split_once(',')?;
            let x: f64 = x.trim().parse().ok()?;
            let y: f64 = y.trim().parse().ok()?;
            Some([x, y])
        })
        .collect::<Option<_>>()
        .ok_or_else(|| format!("points=\"{points}\" is not `x,y;x,y;…`"))?;
    let corners: [[f64; 2]; 4] = parsed.try_into().map_err(|p: Vec<[f64; 2]>| {
        format!("a grasp polygon has 4 points, this one {}", p.len())
    })?;
    rect_from_points(corners)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A task export as CVAT's format description lays one out.
    const XML: &str = r#"<?xml version="1.0" encoding="utf-8"?>
<annotations>
  <version>1.1</version>
  <meta>
    <task><id>1</id><name>grasps</name><size>2</size><mode>annotation</mode></task>
  </meta>
  <image id="0" name="imgs/a.png" width="640" height="480">
    <box label="grasp" occluded="0" source="manual" xtl="80" ytl="110" xbr="120" ybr="130" rotation="30.0" z_order="0">
    </box>
    <tag label="scene" source="manual"/>
    <polygon label="negative" occluded="0" source="manual" points="10.0,20.0;50.0,20.0;50.0,30.0;10.0,30.0" z_order="0"/>
  </image>
  <image id="1" name="imgs/b.png" width="640" height="480">
  </image>
</annotations>
"#;

    #[test]
    fn exports_read_as_documented() {
        let t = tempfile::tempdir().unwrap();
        std::fs::create_dir(t.path().join("imgs")).unwrap();
        for n in ["a.png", "b.png"] {
            std::fs::write(t.path().join("imgs").join(n), b"x").unwrap();
        }
        let got = resolve(
            parse(XML, Path::new("annotations.xml")).unwrap(),
            Path::new("annotations.xml"),
            t.path(),
        )
        .unwrap();
        assert_eq!(got.len(), 2);
        let a = &got[0];
        // rotation 30 (clockwise on screen) is r2grasp's −30° (counter-clockwise positive).
        let expected = GraspRect::from_degrees(100.0, 120.0, 40.0, 20.0, -30.0).unwrap();
        assert!(
            a.positives[0].approx_eq(&expected, 1e-9),
            "{:?}",
            a.positives
        );
        // CVAT's formula turns the box's top edge (the opening, (1, 0) before turning) to
        // (cos 30°, sin 30°) in image coordinates: the rectangle's p0 → p1.
        let c = a.positives[0].corners();
        let (dx, dy) = (c[1].x - c[0].x, c[1].y - c[0].y);
        let a30 = 30f64.to_radians();
        assert!(
            (dx - 40.0 * a30.cos()).abs() < 1e-9 && (dy - 40.0 * a30.sin()).abs() < 1e-9,
            "{c:?}"
        );
        assert!(a.negatives[0].approx_eq(
            &GraspRect::from_degrees(30.0, 25.0, 40.0, 10.0, 0.0).unwrap(),
            1e-9
        ));
        assert!(got[1].positives.is_empty() && got[1].negatives.is_empty());
    }

    #[test]
    fn bad_elements_name_the_file_and_line() {
        let t = tempfile::tempdir().unwrap();
        std::fs::write(t.path().join("a.png"), b"x").unwrap();
        let wrap = |shape: &str| {
            format!(
                "<annotations>\n<image id=\"0\" name=\"a.png\">\n{shape}\n</image>\n</annotations>"
            )
        };
        let cases = [
            (
                wrap(r#"<box label="grasp" xtl="1" ytl="2" xbr="x" ybr="4"/>"#),
                3,
                "xbr=\"x\" is not a finite number",
            ),
            (
                wrap(r#"<box label="grasp" xtl="1" ytl="2" ybr="4"/>"#),
                3,
                "without `xbr`",
            ),
            (
                wrap(r#"<box label="grasp" xtl="5" ytl="2" xbr="1" ybr="4"/>"#),
                3,
                "swapped",
            ),
            (
                wrap(r#"<box label="grasp" xtl="1" ytl="2" xbr="1" ybr="4"/>"#),
                3,
                "zero size",
            ),
            (
                wrap(r#"<box label="car" xtl="1" ytl="2" xbr="3" ybr="4"/>"#),
                3,
                "unknown grasp label `car`",
            ),
            (
                wrap(r#"<polygon label="grasp" points="1,2;3,4;5,6"/>"#),
                3,
                "has 4 points, this one 3",
            ),
            (
                wrap(r#"<polygon label="grasp" points="1,2;3;5,6;7,8"/>"#),
                3,
                "is not `x,y;x,y;…`",
            ),
            (
                wrap(r#"<ellipse label="grasp" cx="1" cy="2" rx="3" ry="4"/>"#),
                3,
                "<ellipse> is not a grasp shape",
            ),
            (
                "<annotations>\n<image id=\"0\" name=\"../a.png\"/>\n</annotations>".into(),
                2,
                "inside the images folder",
            ),
            (
                "<annotations>\n<image id=\"0\"/>\n</annotations>".into(),
                2,
                "without a name",
            ),
            (
                "<annotations>\n<image name=\"a.png\">\n</annotations>".into(),
                3,
                "not well-formed XML",
            ),
            ("<dataset/>".into(), 1, "not CVAT's <annotations>"),
        ];
        for (xml, line, expected) in cases {
            let file = Path::new("ann.xml");
            let e = parse(&xml, file)
                .and_then(|l| resolve(l, file, t.path()))
                .unwrap_err()
                .to_string();
            assert!(
                e.starts_with(&format!("ann.xml:{line}: ")) && e.contains(expected),
                "{xml}: {e}"
            );
        }
    }
}
