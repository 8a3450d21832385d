//! DOTA-style oriented-box text files: a folder of `NAME.txt`, one per image `NAME.png`
//! (or `.jpg`/`.jpeg`) in `--images`.
//!
//! As DOTA's own description of its `labelTxt` files gives them: optional header lines
//! `imagesource:…` and `gsd:…`, then one object per line, `x1 y1 x2 y2 x3 y3 x4 y4 category
//! difficult` — four corners in pixels, the category, a 0/1 difficulty. Here the category is
//! the grasp's class ([`Polarity::parse`]: `grasp`, `negative`, …; absent = positive), the
//! difficulty is read and not used, and the corners are in Cornell's order (`p0 → p1` the
//! opening).

use std::path::{Path, PathBuf};

use grasp_geom::GraspRect;

use super::{Collector, ImportedImage, Polarity, rect_from_points};
use crate::error::{DataError, Result};
use crate::format::read_dir_sorted;

/// The image extensions a label file's image is looked for with.
const EXTENSIONS: [&str; 3] = ["png", "jpg", "jpeg"];

/// The largest label file read.
pub const MAX_BYTES: u64 = 64 << 20;

/// Reads every `*.txt` in `labels` (not recursive); each names its image `images/NAME.EXT`.
pub fn read(labels: &Path, images: &Path) -> Result<Vec<ImportedImage>> {
    if !labels.is_dir() {
        return Err(DataError::Input(format!(
            "{}: --from dota reads a folder of NAME.txt files",
            labels.display()
        )));
    }
    let mut out = Collector::default();
    for (name, path, is_dir) in read_dir_sorted(labels)? {
        let Some(stem) = name.strip_suffix(".txt") else {
            continue;
        };
        if is_dir {
            continue;
        }
        let image = find_image(images, stem).ok_or_else(|| {
            DataError::Input(format!(
                "{}: no image {stem}.png (or .jpg, .jpeg) in {}",
                path.display(),
                images.display()
            ))
        })?;
        let image_name = image
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        out.touch(&image_name, &image);
        let text = super::read_bounded(&path, MAX_BYTES)?;
        for (rect, polarity) in parse(&text, &path)? {
            out.add(&image_name, &image, rect, polarity);
        }
    }
    Ok(out.finish())
}

/// Parses the lines of one DOTA file; `path` names it in errors.
pub fn parse(text: &str, path: &Path) -> Result<Vec<(GraspRect, Polarity)>> {
    let mut out = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.is_empty() || line.starts_with("imagesource:") || line.starts_with("gsd:") {
            continue;
        }
        let bad = |message: String| DataError::LabelLine {
            path: path.to_path_buf(),
            line: i + 1,
            message,
        };
        let tokens: Vec<&str> = line.split_whitespace().collect();
        if !(8..=10).contains(&tokens.len()) {
            return Err(bad(format!(
                "expected `x1 y1 x2 y2 x3 y3 x4 y4 [category [difficult]]`, found {} fields",
                tokens.len()
            )));
        }
        let mut v = [0.0f64; 8];
        for (slot, token) in v.iter_mut().zip(&tokens) {
            *slot = token
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| bad(format!("`{token}` is not a finite number")))?;
        }
        let polarity = match tokens.get(8) {
            None => Polarity::Positive,
            Some(c) => Polarity::parse(c).ok_or_else(|| bad(Polarity::unknown(c)))?,
        };
        if let Some(d) = tokens.get(9)
            && !matches!(*d, "0" | "1")
        {
            return Err(bad(format!("difficult `{d}` is not 0 or 1")));
        }
        let rect = rect_from_points([[v[0], v[1]], [v[2], v[3]], [v[4], v[5]], [v[6], v[7]]])
            .map_err(bad)?;
        out.push((rect, polarity));
    }
    Ok(out)
}

fn find_image(images: &Path, stem: &str) -> Option<PathBuf> {
    EXTENSIONS
        .iter()
        .flat_map(|e| [e.to_string(), e.to_ascii_uppercase()])
        .map(|e| images.join(format!("{stem}.{e}")))
        .find(|p| p.is_file())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A file as DOTA's description writes one (header lines, category, difficulty).
    #[test]
    fn files_read_as_documented() {
        let t = tempfile::tempdir().unwrap();
        let (labels, images) = (t.path().join("labelTxt"), t.path().join("images"));
        std::fs::create_dir_all(&labels).unwrap();
        std::fs::create_dir_all(&images).unwrap();
        std::fs::write(images.join("P0001.png"), b"x").unwrap();
        std::fs::write(
            labels.join("P0001.txt"),
            "imagesource:lab\ngsd:0.001\n\
             10 20 50 20 50 30 10 30 grasp 0\n\
             10 20 50 20 50 30 10 30 negative 1\n\
             110 20 150 20 150 30 110 30\n",
        )
        .unwrap();
        let got = read(&labels, &images).unwrap();
        assert_eq!(got.len(), 1);
        let expected = GraspRect::from_degrees(30.0, 25.0, 40.0, 10.0, 0.0).unwrap();
        assert!(got[0].positives[0].approx_eq(&expected, 1e-9));
        assert!(got[0].negatives[0].approx_eq(&expected, 1e-9));
        assert_eq!(
            (got[0].positives.len(), got[0].name.as_str()),
            (2, "P0001.png")
        );
    }

    #[test]
    fn bad_lines_name_the_file_and_line() {
        let t = tempfile::tempdir().unwrap();
        std::fs::write(t.path().join("a.png"), b"x").unwrap();
        let file = t.path().join("a.txt");
        let cases = [
            ("1 2 3 4 5 6 7", "found 7 fields"),
            ("1 2 3 4 5 6 7 x grasp", "`x` is not a finite number"),
            ("1 2 3 4 5 6 7 8 car", "unknown grasp label `car`"),
            ("1 2 3 4 5 6 7 8 grasp 2", "difficult `2` is not 0 or 1"),
            ("1 1 1 1 1 1 1 1", "not a grasp rectangle"),
        ];
        for (line, expected) in cases {
            std::fs::write(&file, format!("gsd:1\n{line}\n")).unwrap();
            let e = read(t.path(), t.path()).unwrap_err().to_string();
            assert!(
                e.starts_with(&format!("{}:2: ", file.display())) && e.contains(expected),
                "{line:?}: {e}"
            );
        }
        std::fs::remove_file(t.path().join("a.png")).unwrap();
        std::fs::write(&file, "").unwrap();
        let e = read(t.path(), t.path()).unwrap_err().to_string();
        assert!(e.contains("no image a.png (or .jpg, .jpeg)"), "{e}");
    }
}
