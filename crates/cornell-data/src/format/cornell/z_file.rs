//! `z.txt` from Cornell's processed-data package: image → object.
//!
//! One line per labelled rectangle with four whitespace-separated fields: image id (e.g.
//! `0100`), object id, a short description, background id. The description may contain
//! spaces, so the first two and the last field are taken by position and the rest is the
//! description. Lines repeat per rectangle; they are deduplicated, and an image that is given
//! two different objects is an error naming the line.

use std::collections::BTreeMap;
use std::path::Path;

use crate::ImageId;
use crate::error::{DataError, Result};

/// What z.txt says about one image.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ObjectInfo {
    /// The object instance in the image.
    pub object: u32,
    /// The short description (`"shoe"`, `"red bar"`…).
    pub description: String,
    /// The background id.
    pub background: u32,
}

/// Image → object, as read from z.txt.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ObjectMap {
    /// One entry per image id.
    pub by_image: BTreeMap<ImageId, ObjectInfo>,
}

impl ObjectMap {
    /// The object of an image, if z.txt mentions it.
    pub fn object_of(&self, id: ImageId) -> Option<u32> {
        self.by_image.get(&id).map(|o| o.object)
    }

    /// The number of distinct objects.
    pub fn num_objects(&self) -> usize {
        let mut objs: Vec<u32> = self.by_image.values().map(|o| o.object).collect();
        objs.sort_unstable();
        objs.dedup();
        objs.len()
    }

    /// Writes z.txt lines for the given (image, info, number of rectangles) triples: one
    /// line per rectangle, like the original file.
    pub fn format_lines<'a>(
        entries: impl IntoIterator<Item = (ImageId, &'a ObjectInfo, usize)>,
    ) -> String {
        let mut s = String::new();
        for (id, info, n) in entries {
            for _ in 0..n.max(1) {
                s.push_str(&format!(
                    "{:04} {} {} {}\n",
                    id.0, info.object, info.description, info.background
                ));
            }
        }
        s
    }
}

/// Reads z.txt.
pub fn read_z_file(path: &Path) -> Result<ObjectMap> {
    let text = std::fs::read_to_string(path).map_err(DataError::io(path))?;
    parse_z_file(&text, path)
}

/// Parses the text of z.txt; `path` is used in error messages.
pub fn parse_z_file(text: &str, path: &Path) -> Result<ObjectMap> {
    let err = |line: usize, message: String| DataError::ZFile {
        path: path.to_path_buf(),
        line,
        message,
    };
    let mut map = ObjectMap::default();
    // image → line that first gave its object, to name both lines on a conflict.
    let mut first_line: BTreeMap<ImageId, usize> = BTreeMap::new();
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = raw.trim();
        if line.is_empty() {
            continue;
        }
        let tokens: Vec<&str> = line.split_whitespace().collect();
        if tokens.len() < 4 {
            return Err(err(
                line_no,
                format!(
                    "expected 4 fields `image_id object_id description background_id`, found {}",
                    tokens.len()
                ),
            ));
        }
        let id: ImageId = tokens[0].parse().map_err(|m: String| err(line_no, m))?;
        let object: u32 = tokens[1].parse().map_err(|_| {
            err(
                line_no,
                format!("object id `{}` is not a non-negative integer", tokens[1]),
            )
        })?;
        let last = tokens[tokens.len() - 1];
        let background: u32 = last.parse().map_err(|_| {
            err(
                line_no,
                format!("background id `{last}` is not a non-negative integer"),
            )
        })?;
        let description = tokens[2..tokens.len() - 1].join(" ");
        let info = ObjectInfo {
            object,
            description,
            background,
        };
        match map.by_image.get(&id) {
            Some(existing) if existing.object != info.object => {
                return Err(err(
                    line_no,
                    format!(
                        "image {id} is object {} here but object {} on line {}",
                        info.object, existing.object, first_line[&id]
                    ),
                ));
            }
            Some(_) => {}
            None => {
                first_line.insert(id, line_no);
                map.by_image.insert(id, info);
            }
        }
    }
    if map.by_image.is_empty() {
        return Err(DataError::ZFile {
            path: path.to_path_buf(),
            line: 1,
            message: "no entries".into(),
        });
    }
    Ok(map)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn parse(t: &str) -> Result<ObjectMap> {
        parse_z_file(t, &PathBuf::from("z.txt"))
    }

    #[test]
    fn dedups_and_keeps_multiword_descriptions() {
        let m = parse("0100 0 shoe 1\n0100 0 shoe 1\r\n0101 0 shoe 1\n0102 3 red plastic bar 2\n")
            .unwrap();
        assert_eq!(m.by_image.len(), 3);
        assert_eq!(m.num_objects(), 2);
        assert_eq!(m.object_of(ImageId(102)), Some(3));
        assert_eq!(m.by_image[&ImageId(102)].description, "red plastic bar");
        assert_eq!(m.by_image[&ImageId(102)].background, 2);
        assert_eq!(m.object_of(ImageId(999)), None);
    }

    #[test]
    fn errors_name_the_line() {
        assert_eq!(
            parse("0100 0 shoe 1\n0100 7 shoe 1\n")
                .unwrap_err()
                .to_string(),
            "z.txt:2: image pcd0100 is object 7 here but object 0 on line 1"
        );
        assert_eq!(
            parse("0100 x shoe 1\n").unwrap_err().to_string(),
            "z.txt:1: object id `x` is not a non-negative integer"
        );
        assert!(
            parse("0100 0 1\n")
                .unwrap_err()
                .to_string()
                .starts_with("z.txt:1: expected 4 fields")
        );
        assert!(
            parse("abc 0 shoe 1\n")
                .unwrap_err()
                .to_string()
                .starts_with("z.txt:1: `abc` is not an image id")
        );
        assert!(
            parse("\n\n")
                .unwrap_err()
                .to_string()
                .contains("no entries")
        );
    }

    #[test]
    fn format_round_trips() {
        let info = ObjectInfo {
            object: 4,
            description: "ring".into(),
            background: 2,
        };
        let text = ObjectMap::format_lines([(ImageId(105), &info, 3)]);
        assert_eq!(text.lines().count(), 3);
        assert_eq!(parse(&text).unwrap().by_image[&ImageId(105)], info);
    }
}
