//! Grasps as CSV rows: `image,x,y,w,h,angle_deg[,label]`.
//!
//! One grasp per row, in r2grasp's angle convention (the README's): `image` the image file
//! relative to `--images`, `(x, y)` the centre in pixels (x right, y down), `w` the opening
//! (the edge `p0 → p1`), `h` the jaw size, `angle_deg` the opening edge's angle in degrees,
//! counter-clockwise on screen; `label` optional ([`Polarity::parse`]; positive when absent
//! or empty). A first row `image,x,y,…` is a header and skipped; `#` starts a comment row;
//! fields may be quoted (RFC 4180, the `csv` crate's reader).

use std::path::Path;

use grasp_geom::GraspRect;

use super::{At, ImportedImage, ParsedLabel, Polarity, checked, resolve};
use crate::error::{DataError, Result};

/// The largest CSV file read.
pub const MAX_BYTES: u64 = 512 << 20;

/// Reads the rows of `file`; image names are relative to `images`.
pub fn read(file: &Path, images: &Path) -> Result<Vec<ImportedImage>> {
    let text = super::read_bounded(file, MAX_BYTES)?;
    resolve(parse(&text, file)?, file, images)
}

/// Parses the rows of a CSV text; `file` names it in errors.
pub fn parse(text: &str, file: &Path) -> Result<Vec<ParsedLabel>> {
    let mut reader = reader(text);
    let mut out = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| csv_error(file, e))?;
        let line = record.position().map_or(0, |p| p.line() as usize);
        let bad = |message: String| At::Line(line).error(file, message);
        if line == 1 && record.get(1) == Some("x") {
            continue;
        }
        if !(6..=7).contains(&record.len()) {
            return Err(bad(format!(
                "expected 6 or 7 fields `image,x,y,w,h,angle_deg[,label]`, found {}",
                record.len()
            )));
        }
        let mut v = [0.0f64; 5];
        for (k, (slot, field)) in v
            .iter_mut()
            .zip(["x", "y", "w", "h", "angle_deg"])
            .enumerate()
        {
            let token = &record[k + 1];
            *slot = token
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| bad(format!("{field} `{token}` is not a finite number")))?;
        }
        let polarity = match record.get(6) {
            None => Polarity::Positive,
            Some(label) => Polarity::parse(label).ok_or_else(|| bad(Polarity::unknown(label)))?,
        };
        let rect = GraspRect::from_degrees(v[0], v[1], v[2], v[3], v[4])
            .map_err(|e| bad(e.to_string()))
            .and_then(|r| checked(r).map_err(bad))?;
        out.push(ParsedLabel {
            image: record[0].to_string(),
            at: At::Line(line),
            grasp: Some((rect, polarity)),
        });
    }
    Ok(out)
}

/// The reader of r2grasp's CSV files: no header row (a first row of names is skipped by
/// the caller), rows of any length, fields trimmed, `#` comment rows.
pub(crate) fn reader(text: &str) -> ::csv::Reader<&[u8]> {
    ::csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(::csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(text.as_bytes())
}

/// A CSV reader's error, naming the file (and the line where it has one).
pub(crate) fn csv_error(file: &Path, e: ::csv::Error) -> DataError {
    let line = e.position().map_or(0, |p| p.line() as usize);
    match e.into_kind() {
        ::csv::ErrorKind::Io(source) => DataError::Io {
            path: file.to_path_buf(),
            source,
        },
        kind => DataError::LabelLine {
            path: file.to_path_buf(),
            line,
            message: format!("{kind:?}"),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rows written as the module docs (the README's angle convention) describe them.
    #[test]
    fn rows_read_as_documented() {
        let t = tempfile::tempdir().unwrap();
        std::fs::write(t.path().join("a.png"), b"x").unwrap();
        std::fs::create_dir(t.path().join("cam")).unwrap();
        std::fs::write(t.path().join("cam/b.jpg"), b"x").unwrap();
        let file = t.path().join("labels.csv");
        std::fs::write(
            &file,
            "image,x,y,w,h,angle_deg,label\n\
             a.png,100,120,40,20,30\n\
             # a comment\n\
             \"cam/b.jpg\", 50.5, 60, 30, 10, -45, negative\n\
             a.png,200,80,50,25,90,grasp\n",
        )
        .unwrap();
        let images = read(&file, t.path()).unwrap();
        assert_eq!(images.len(), 2);
        let a = &images[0];
        assert_eq!(
            (a.name.as_str(), a.positives.len(), a.negatives.len()),
            ("a.png", 2, 0)
        );
        assert_eq!(
            a.positives[0],
            GraspRect::from_degrees(100.0, 120.0, 40.0, 20.0, 30.0).unwrap()
        );
        // 90° wraps to −90° (the same grasp).
        assert!((a.positives[1].angle.degrees() + 90.0).abs() < 1e-9);
        let b = &images[1];
        assert_eq!((b.name.as_str(), b.positives.len()), ("cam/b.jpg", 0));
        assert_eq!(
            b.negatives,
            [GraspRect::from_degrees(50.5, 60.0, 30.0, 10.0, -45.0).unwrap()]
        );
        assert_eq!(b.image, t.path().join("cam/b.jpg"));
    }

    #[test]
    fn bad_rows_name_the_file_and_line() {
        let t = tempfile::tempdir().unwrap();
        std::fs::write(t.path().join("a.png"), b"x").unwrap();
        let file = t.path().join("l.csv");
        let cases = [
            ("a.png,1,2,3,4\n", "expected 6 or 7 fields"),
            ("a.png,1,2,3,4,5,6,7\n", "found 8"),
            ("a.png,1,2,x,4,5\n", "w `x` is not a finite number"),
            ("a.png,1,2,3,NaN,5\n", "h `NaN` is not a finite number"),
            ("a.png,1,2,0,4,5\n", "zero size"),
            ("a.png,1,2,-3,4,5\n", "negative"),
            ("a.png,1,2,3,4,5,maybe\n", "unknown grasp label `maybe`"),
            ("b.png,1,2,3,4,5\n", "no such image file"),
            ("../a.png,1,2,3,4,5\n", "inside the images folder"),
        ];
        for (text, expected) in cases {
            std::fs::write(&file, format!("a.png,1,2,3,4,5\n{text}")).unwrap();
            let e = read(&file, t.path()).unwrap_err().to_string();
            assert!(
                e.starts_with(&format!("{}:2: ", file.display())) && e.contains(expected),
                "{text:?}: {e}"
            );
        }
    }
}
