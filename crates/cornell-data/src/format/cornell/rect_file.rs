//! Cornell's `pcdNNNNcpos.txt` / `pcdNNNNcneg.txt` rectangle files.
//!
//! Four lines per rectangle, each `x y` (x = column, y = row, origin top-left); real files
//! have CRLF line endings and trailing spaces. Blank lines are ignored. A rectangle with a
//! `NaN` on any of its lines is dropped and counted, as every public loader does.

use std::path::Path;

use grasp_geom::{GeomError, GraspRect, Point};

use crate::error::{DataError, RectLineProblem, Result};

/// The rectangles of one file.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RectFile {
    /// The valid rectangles, in file order.
    pub rects: Vec<GraspRect>,
    /// Their corners as written (p0..p3), in file order, for drawing and round-trip checks.
    pub corners: Vec<[Point; 4]>,
    /// How many rectangles were dropped because a line held NaN.
    pub dropped_nan: usize,
}

/// Reads and parses a rectangle file.
pub fn read_rect_file(path: &Path) -> Result<RectFile> {
    let text = std::fs::read_to_string(path).map_err(DataError::io(path))?;
    parse_rect_file(&text, path)
}

/// Parses the text of a rectangle file; `path` is only used in error messages.
pub fn parse_rect_file(text: &str, path: &Path) -> Result<RectFile> {
    let err = |line: usize, problem: RectLineProblem| DataError::RectFile {
        path: path.to_path_buf(),
        line,
        problem,
    };
    // (1-based line number, point or None for a NaN point)
    let mut points: Vec<(usize, Option<Point>)> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        // `lines()` strips "\n" and "\r\n"; trim catches stray "\r" and trailing spaces.
        let line = raw.trim();
        if line.is_empty() {
            continue;
        }
        let tokens: Vec<&str> = line.split_whitespace().collect();
        if tokens.len() != 2 {
            return Err(err(
                line_no,
                RectLineProblem::TokenCount {
                    found: tokens.len(),
                },
            ));
        }
        let mut xy = [0.0f64; 2];
        let mut has_nan = false;
        for (slot, tok) in xy.iter_mut().zip(&tokens) {
            let v: f64 = tok.parse().map_err(|_| {
                err(
                    line_no,
                    RectLineProblem::NotANumber {
                        token: tok.to_string(),
                    },
                )
            })?;
            if v.is_nan() {
                has_nan = true;
            } else if v.is_infinite() {
                return Err(err(
                    line_no,
                    RectLineProblem::Infinite {
                        token: tok.to_string(),
                    },
                ));
            }
            *slot = v;
        }
        points.push((line_no, (!has_nan).then_some(Point::new(xy[0], xy[1]))));
    }
    if !points.len().is_multiple_of(4) {
        let first_of_incomplete = points[points.len() - points.len() % 4].0;
        return Err(err(
            first_of_incomplete,
            RectLineProblem::IncompleteRectangle {
                point_lines: points.len(),
            },
        ));
    }
    let mut out = RectFile::default();
    for chunk in points.chunks_exact(4) {
        let Some(corners) = chunk
            .iter()
            .map(|(_, p)| *p)
            .collect::<Option<Vec<Point>>>()
        else {
            out.dropped_nan += 1;
            continue;
        };
        let corners = [corners[0], corners[1], corners[2], corners[3]];
        match GraspRect::from_corners(corners) {
            Ok(r) => {
                out.rects.push(r);
                out.corners.push(corners);
            }
            Err(
                GeomError::ZeroOpeningEdge | GeomError::NonFinite | GeomError::NegativeSize { .. },
            ) => {
                return Err(err(chunk[0].0, RectLineProblem::Degenerate));
            }
        }
    }
    Ok(out)
}

/// Writes rectangles in Cornell's exact format: `x y` with up to 3 decimals (integers without
/// a fraction, as in the release), a trailing space and CRLF endings.
pub fn format_rect_file(rects: &[GraspRect]) -> String {
    let mut s = String::new();
    for r in rects {
        for p in r.corners() {
            s.push_str(&format!(
                "{} {} \r\n",
                short_decimal(p.x),
                short_decimal(p.y)
            ));
        }
    }
    s
}

fn short_decimal(v: f64) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".to_string()
    } else {
        s.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn parse(text: &str) -> Result<RectFile> {
        parse_rect_file(text, &PathBuf::from("pcd0100cpos.txt"))
    }

    #[test]
    fn real_format_with_crlf_and_trailing_spaces() {
        // The first 8 lines of pcd0100cpos.txt, byte for byte.
        let text = "253 319.7 \r\n309 324 \r\n307 350 \r\n251 345.7\r\n255 324.877 \r\n308 332 \r\n313 295 \r\n260 287.877\r\n";
        let f = parse(text).unwrap();
        assert_eq!(f.rects.len(), 2);
        assert_eq!(f.dropped_nan, 0);
        assert_eq!(f.corners[0][3], Point::new(251.0, 345.7));
        assert!((f.rects[0].cx - 280.0).abs() < 1e-9);
    }

    #[test]
    fn nan_rectangles_are_dropped_and_counted() {
        let text = "1 1\n5 1\n5 3\n1 3\nNaN NaN\nNaN NaN\n3 4\n1 4\n10 10\n20 10\n20 15\n10 15\n";
        let f = parse(text).unwrap();
        assert_eq!(f.rects.len(), 2);
        assert_eq!(f.dropped_nan, 1);
        // Lower-case too (Rust's parser accepts both spellings).
        assert_eq!(parse("nan 1\n5 1\n5 3\n1 3\n").unwrap().dropped_nan, 1);
    }

    #[test]
    fn errors_name_file_and_line() {
        let e = parse("1 1\n5 1\n5 x3\n1 3\n").unwrap_err().to_string();
        assert_eq!(e, "pcd0100cpos.txt:3: `x3` is not a number");
        let e = parse("1 1\n5 1 7\n").unwrap_err().to_string();
        assert_eq!(
            e,
            "pcd0100cpos.txt:2: expected two numbers `x y`, found 3 token(s)"
        );
        // Six point lines: the incomplete rectangle starts at line 5 (after a blank line 3).
        let e = parse("1 1\n5 1\n\n5 3\n1 3\n2 2\n2 3\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("pcd0100cpos.txt:6: incomplete rectangle: the file has 6 point lines"),
            "{e}"
        );
        let e = parse("1 1\ninf 1\n5 3\n1 3\n").unwrap_err().to_string();
        assert_eq!(e, "pcd0100cpos.txt:2: `inf` is infinite");
        let e = parse("1 1\n1 1\n1 3\n1 3\n").unwrap_err().to_string();
        assert_eq!(
            e,
            "pcd0100cpos.txt:1: the rectangle starting here has a zero-length opening edge p0→p1"
        );
        let empty = parse(" \r\n\r\n").unwrap();
        assert!(empty.rects.is_empty() && empty.dropped_nan == 0);
    }

    #[test]
    fn format_round_trips() {
        let rects = vec![GraspRect::from_degrees(100.0, 80.0, 40.0, 20.0, 30.0).unwrap()];
        let text = format_rect_file(&rects);
        assert!(text.ends_with(" \r\n"));
        let back = parse(&text).unwrap();
        // Three decimals in the file: corners move by ≤ 0.0005 px.
        assert!(back.rects[0].approx_eq(&rects[0], 1e-3));
        assert_eq!(short_decimal(253.0), "253");
        assert_eq!(short_decimal(319.70), "319.7");
        assert_eq!(short_decimal(-0.0001), "0");
    }
}
