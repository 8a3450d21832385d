//! A dataset out to Jacquard's layout (`cornell-data export --to jacquard`).
//!
//! One folder per object (the dataset's object map; an image without one is an object of its
//! own), named `objNNNN-DESCRIPTION`; in it, per image, scene `N` (its place among the
//! object's images): `N_ID_RGB.png`, `N_ID_grasps.txt` (the positive rectangles in
//! Jacquard's lines, [`crate::jacquard::format_grasps_file`]) and `N_ID_perfect_depth.tiff`
//! when the image has depth. Jacquard has no negative labels: they are counted and left out.
//! `sources.tsv` maps each scene back to its image. Written like an import: into a staging
//! folder beside `--out`, renamed into place.

use std::collections::BTreeMap;
use std::path::Path;

use super::{copy_as_png, finish_out, prepare_out};
use crate::GraspDataset;
use crate::error::{DataError, Result};
use crate::jacquard::{GRASPS_SUFFIX, PERFECT_DEPTH_SUFFIX, RGB_SUFFIX, format_grasps_file};

/// What an export wrote.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ExportSummary {
    /// Images written.
    pub images: usize,
    /// Object folders written.
    pub objects: usize,
    /// Positive rectangles written.
    pub positives: usize,
    /// Negative rectangles left out (Jacquard has none).
    pub dropped_negatives: usize,
}

/// The folder-name form of a description: lower-case letters, digits and `-`.
fn slug(description: &str) -> String {
    let s: String = description
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect();
    let s = s.trim_matches('-').to_string();
    if s.is_empty() { "object".into() } else { s }
}

/// Writes `ds` to `out` (absent or an empty folder) in Jacquard's layout.
pub fn export_jacquard(ds: &GraspDataset, out: &Path) -> Result<ExportSummary> {
    // object key → (folder, images)
    let mut objects: BTreeMap<(u32, String), Vec<&crate::GraspSample>> = BTreeMap::new();
    let mut next_own = ds.objects().map_or(0, |m| {
        m.by_image.values().map(|o| o.object + 1).max().unwrap_or(0)
    });
    for s in ds.samples() {
        let key = match ds.objects().and_then(|m| m.by_image.get(&s.id)) {
            Some(o) => (o.object, o.description.clone()),
            None => {
                next_own += 1;
                (next_own - 1, s.name.clone())
            }
        };
        objects.entry(key).or_default().push(s);
    }
    let staging = prepare_out(out)?;
    let mut summary = ExportSummary::default();
    let written = (|| -> Result<()> {
        let mut sources = String::from("scene\tsource\n");
        for ((object, description), samples) in &objects {
            let id = format!("obj{object:04}-{}", slug(description));
            let folder = staging.join(&id);
            std::fs::create_dir(&folder).map_err(DataError::io(&folder))?;
            for (n, s) in samples.iter().enumerate() {
                let scene = format!("{n}_{id}");
                copy_as_png(&s.files.image, &folder.join(format!("{scene}{RGB_SUFFIX}")))?;
                let grasps = folder.join(format!("{scene}{GRASPS_SUFFIX}"));
                std::fs::write(&grasps, format_grasps_file(&s.positives))
                    .map_err(DataError::io(&grasps))?;
                if let Some(depth) = &s.files.depth {
                    let path = folder.join(format!("{scene}{PERFECT_DEPTH_SUFFIX}"));
                    std::fs::copy(depth, &path).map_err(DataError::io(&path))?;
                }
                sources.push_str(&format!("{id}/{scene}\t{}\n", s.name));
                summary.images += 1;
                summary.positives += s.positives.len();
                summary.dropped_negatives += s.negatives.len();
            }
            summary.objects += 1;
        }
        let path = staging.join("sources.tsv");
        std::fs::write(&path, sources).map_err(DataError::io(&path))
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_dir_all(&staging);
        return Err(e);
    }
    finish_out(&staging, out)?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn descriptions_become_folder_names() {
        assert_eq!(slug("red bar"), "red-bar");
        assert_eq!(slug("Shoe_2"), "shoe-2");
        assert_eq!(slug("  "), "object");
    }
}
