//! The format seam from outside the crate: a dataset format of one's own — a folder of
//! `NAME.png` images with `NAME.csv` labels (`x,y,w,h,angle_deg` per line, r2grasp's angle
//! convention) and the object named by the part of NAME before its `-` — implemented here
//! against [`Format`] alone, opens as a [`GraspDataset`] and splits object-wise like Cornell.
//! The generic checks (image size, unique ids and names, lookup) are the dataset's, not the
//! format's. The expected labels are the rows this test writes.

use std::collections::BTreeMap;
use std::path::Path;

use cornell_data::format::{Format, Labels, ListedSample, Listing, nothing_found, read_dir_sorted};
use cornell_data::split::{Folds, SplitConfig, SplitKind};
use cornell_data::z_file::{ObjectInfo, ObjectMap};
use cornell_data::{DataError, GraspDataset, ImageId, Layout, OpenOptions, SampleFiles};
use grasp_geom::GraspRect;

/// The test's format: `NAME.png` + `NAME.csv`.
struct Csv;

impl Format for Csv {
    fn name(&self) -> &'static str {
        "csv-test"
    }
    fn title(&self) -> &'static str {
        "CSV"
    }
    fn expected(&self) -> &'static str {
        "NAME.png with NAME.csv"
    }
    fn detect(&self, dir: &Path) -> cornell_data::Result<bool> {
        Ok(read_dir_sorted(dir)?
            .iter()
            .any(|(n, _, _)| n.ends_with(".csv")))
    }
    fn list(&self, dir: &Path, _: &OpenOptions) -> cornell_data::Result<Listing> {
        let mut samples = Vec::new();
        let mut objects = ObjectMap::default();
        let mut object_ids: BTreeMap<String, u32> = BTreeMap::new();
        // Listed in reverse, so that the dataset's own sorting by id is what the test sees.
        for (name, path, _) in read_dir_sorted(dir)?.into_iter().rev() {
            let Some(stem) = name.strip_suffix(".csv") else {
                continue;
            };
            let id = ImageId(
                stem.bytes()
                    .fold(7u32, |h, b| h.wrapping_mul(31).wrapping_add(u32::from(b)))
                    % 1_000_000,
            );
            let object = stem.split('-').next().unwrap_or(stem).to_string();
            let next = object_ids.len() as u32;
            let number = *object_ids.entry(object.clone()).or_insert(next);
            objects.by_image.insert(
                id,
                ObjectInfo {
                    object: number,
                    description: object,
                    background: 0,
                },
            );
            samples.push(ListedSample {
                id,
                name: stem.to_string(),
                files: SampleFiles {
                    image: dir.join(format!("{stem}.png")),
                    labels: path,
                    negative_labels: None,
                    depth: None,
                },
            });
        }
        if samples.is_empty() {
            return Err(nothing_found(dir, Some(self)));
        }
        Ok(Listing {
            layout: Layout::Flat,
            samples,
            objects: Some(objects),
            objects_file: None,
        })
    }
    fn read_labels(&self, files: &SampleFiles) -> cornell_data::Result<Labels> {
        let text = std::fs::read_to_string(&files.labels).map_err(|source| DataError::Io {
            path: files.labels.clone(),
            source,
        })?;
        let mut positives = Vec::new();
        for (i, line) in text.lines().enumerate() {
            let bad = |message: String| DataError::LabelLine {
                path: files.labels.clone(),
                line: i + 1,
                message,
            };
            let v: Vec<f64> = line
                .split(',')
                .map(|t| t.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|e| bad(format!("{e}")))?;
            let [x, y, w, h, a] = v[..] else {
                return Err(bad(format!("expected 5 fields, found {}", v.len())));
            };
            positives.push(GraspRect::from_degrees(x, y, w, h, a).map_err(|e| bad(e.to_string()))?);
        }
        Ok(Labels {
            positives,
            ..Labels::default()
        })
    }
    fn image_name(&self, file_name: &str) -> Option<String> {
        file_name.strip_suffix(".png").map(str::to_string)
    }
    fn depth_file(&self, _: &str) -> Option<String> {
        None
    }
    fn depth_naming(&self) -> &'static str {
        "no depth"
    }
    fn alias(&self, name: &str) -> Option<String> {
        Some(name.to_ascii_lowercase())
    }
}

/// Lists one image twice under one name: the dataset refuses it.
struct Twice;

impl Format for Twice {
    fn name(&self) -> &'static str {
        "twice-test"
    }
    fn title(&self) -> &'static str {
        "Twice"
    }
    fn expected(&self) -> &'static str {
        "anything"
    }
    fn detect(&self, _: &Path) -> cornell_data::Result<bool> {
        Ok(true)
    }
    fn list(&self, dir: &Path, options: &OpenOptions) -> cornell_data::Result<Listing> {
        let mut listing = Csv.list(dir, options)?;
        let mut again = listing.samples[0].clone();
        again.id = ImageId(again.id.0 + 1_000_000);
        listing.samples.push(again);
        Ok(listing)
    }
    fn read_labels(&self, files: &SampleFiles) -> cornell_data::Result<Labels> {
        Csv.read_labels(files)
    }
    fn image_name(&self, _: &str) -> Option<String> {
        None
    }
    fn depth_file(&self, _: &str) -> Option<String> {
        None
    }
    fn depth_naming(&self) -> &'static str {
        "no depth"
    }
}

/// Writes `NAME.png` (side x side) and `NAME.csv` with `rows`.
fn write(dir: &Path, name: &str, side: u32, rows: &[[f64; 5]]) {
    image::RgbImage::new(side, side)
        .save(dir.join(format!("{name}.png")))
        .unwrap();
    let text: String = rows
        .iter()
        .map(|r| format!("{},{},{},{},{}\n", r[0], r[1], r[2], r[3], r[4]))
        .collect();
    std::fs::write(dir.join(format!("{name}.csv")), text).unwrap();
}

const ROWS: [[f64; 5]; 2] = [
    [100.0, 120.0, 40.0, 20.0, 30.0],
    [200.0, 80.0, 50.0, 25.0, -45.0],
];

#[test]
fn a_format_of_ones_own_opens_and_splits_like_cornell() {
    let t = tempfile::tempdir().unwrap();
    for name in ["mug-01", "mug-02", "can-01", "can-02", "box-01", "box-02"] {
        write(t.path(), name, 330, &ROWS);
    }
    let ds = GraspDataset::open_as(t.path(), &Csv, &OpenOptions::default()).unwrap();
    assert_eq!(ds.format().name(), "csv-test");
    assert_eq!(ds.samples().len(), 6);
    let ids = ds.ids();
    assert!(ids.windows(2).all(|w| w[0] < w[1]), "sorted by id: {ids:?}");
    let mug = ds.get(ds.find("mug-02").unwrap()).unwrap();
    assert_eq!(
        (mug.name.as_str(), mug.width, mug.height),
        ("mug-02", 330, 330)
    );
    let expected: Vec<GraspRect> = ROWS
        .iter()
        .map(|r| GraspRect::from_degrees(r[0], r[1], r[2], r[3], r[4]).unwrap())
        .collect();
    assert_eq!(mug.positives, expected);
    assert!(mug.negatives.is_empty());
    // The format's alias is asked when the name itself is not found.
    assert_eq!(ds.find("MUG-02").unwrap(), mug.id);
    assert!(matches!(
        ds.find("cup-01"),
        Err(DataError::UnknownImage { .. })
    ));
    assert_eq!(ds.stats().objects, Some(3));

    // Object-wise folds keep each object's two images together.
    let folds = Folds::new(
        &ds.ids(),
        ds.objects(),
        SplitConfig {
            kind: SplitKind::Object,
            num_folds: 3,
            seed: 1,
        },
    )
    .unwrap();
    for object in ["mug", "can", "box"] {
        let a = ds.find(&format!("{object}-01")).unwrap();
        let b = ds.find(&format!("{object}-02")).unwrap();
        assert_eq!(folds.fold_of(a), folds.fold_of(b), "{object}");
    }
}

#[test]
fn the_dataset_checks_what_every_format_shares() {
    // A malformed row: the format's own error names the file and line.
    let t = tempfile::tempdir().unwrap();
    write(t.path(), "mug-01", 330, &ROWS);
    std::fs::write(t.path().join("mug-01.csv"), "1,2,3,4,5\n1,2,x,4,5\n").unwrap();
    let e = GraspDataset::open_as(t.path(), &Csv, &OpenOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with(&format!("{}:2: ", t.path().join("mug-01.csv").display())),
        "{e}"
    );

    // An image smaller than the crop is refused by the dataset, naming the image.
    let t = tempfile::tempdir().unwrap();
    write(t.path(), "mug-01", 200, &ROWS);
    let e = GraspDataset::open_as(t.path(), &Csv, &OpenOptions::default()).unwrap_err();
    assert!(
        matches!(
            &e,
            DataError::ImageTooSmall {
                width: 200,
                height: 200,
                min: 320,
                ..
            }
        ),
        "{e}"
    );

    // One name listed twice is refused, naming both files.
    let t = tempfile::tempdir().unwrap();
    write(t.path(), "mug-01", 330, &ROWS);
    let e = GraspDataset::open_as(t.path(), &Twice, &OpenOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("image name mug-01 appears twice"), "{e}");

    // A folder holding none of it: the format's own description of what it expected.
    let t = tempfile::tempdir().unwrap();
    std::fs::write(t.path().join("notes.txt"), "x").unwrap();
    let e = GraspDataset::open_as(t.path(), &Csv, &OpenOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains(
            "no CSV images found: expected NAME.png with NAME.csv; found 1 entry (notes.txt)"
        ),
        "{e}"
    );
}
