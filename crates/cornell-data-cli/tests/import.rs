//! `cornell-data import` and `export` end to end: the same two labelled images written in each
//! source format (each fixture follows its format's own description: see the module docs of
//! `cornell_data::import::*`), imported, and read back by `GraspDataset::open` as the
//! rectangles the fixtures describe; nothing written when any label is malformed; and round
//! trips between the Cornell and Jacquard layouts keeping every positive rectangle.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use cornell_data::import::export::export_jacquard;
use cornell_data::import::{ImportOptions, Source, read, write_cornell};
use cornell_data::synth::{SynthConfig, write_dataset, write_jacquard_dataset};
use cornell_data::{GraspDataset, GraspSample, OpenOptions};
use grasp_geom::GraspRect;

/// The two images' grasps as (centre x, y, opening, jaw, angle° counter-clockwise on screen,
/// positive): axis-aligned ones, so that every format can state them exactly.
const GRASPS: [(&str, [f64; 4], bool); 3] = [
    ("a.png", [100.0, 120.0, 40.0, 20.0], true),
    ("a.png", [200.0, 80.0, 50.0, 30.0], false),
    ("b.png", [150.0, 150.0, 60.0, 24.0], true),
];

fn rect(g: [f64; 4]) -> GraspRect {
    GraspRect::from_degrees(g[0], g[1], g[2], g[3], 0.0).unwrap()
}

/// Corners in Cornell's order (opening edge first), DOTA's / labelme's point lists.
fn corners(g: [f64; 4]) -> [[f64; 2]; 4] {
    let (x0, x1, y0, y1) = (
        g[0] - g[2] / 2.0,
        g[0] + g[2] / 2.0,
        g[1] - g[3] / 2.0,
        g[1] + g[3] / 2.0,
    );
    [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]
}

fn write_images(dir: &Path) {
    std::fs::create_dir_all(dir).unwrap();
    for (i, name) in ["a.png", "b.png"].iter().enumerate() {
        image::RgbImage::from_fn(400, 340, |x, y| {
            image::Rgb([(x % 256) as u8, (y % 256) as u8, i as u8])
        })
        .save(dir.join(name))
        .unwrap();
    }
}

/// The fixture of `source` for GRASPS: the label path to give.
fn fixture(source: Source, dir: &Path) -> PathBuf {
    match source {
        Source::Csv => {
            let mut s = String::from("image,x,y,w,h,angle_deg,label\n");
            for (img, g, pos) in GRASPS {
                let label = if pos { "grasp" } else { "negative" };
                s.push_str(&format!(
                    "{img},{},{},{},{},0,{label}\n",
                    g[0], g[1], g[2], g[3]
                ));
            }
            let p = dir.join("labels.csv");
            std::fs::write(&p, s).unwrap();
            p
        }
        Source::Dota => {
            let d = dir.join("labelTxt");
            std::fs::create_dir_all(&d).unwrap();
            let mut files: BTreeMap<&str, String> = BTreeMap::new();
            for (img, g, pos) in GRASPS {
                let s = files
                    .entry(img)
                    .or_insert_with(|| "imagesource:lab\ngsd:0.001\n".into());
                let pts: Vec<String> = corners(g).iter().flatten().map(|v| v.to_string()).collect();
                s.push_str(&format!(
                    "{} {} 0\n",
                    pts.join(" "),
                    if pos { "grasp" } else { "negative" }
                ));
            }
            for (img, s) in files {
                std::fs::write(d.join(img.replace(".png", ".txt")), s).unwrap();
            }
            d
        }
        Source::Cvat => {
            let mut s = String::from(
                "<?xml version=\"1.0\" encoding=\"utf-8\"?>\n<annotations>\n  <version>1.1</version>\n  <meta><task><name>t</name></task></meta>\n",
            );
            for (i, img) in ["a.png", "b.png"].iter().enumerate() {
                s.push_str(&format!(
                    "  <image id=\"{i}\" name=\"{img}\" width=\"400\" height=\"340\">\n"
                ));
                for (n, g, pos) in GRASPS {
                    if n != *img {
                        continue;
                    }
                    let label = if pos { "grasp" } else { "negative" };
                    if pos {
                        s.push_str(&format!(
                            "    <box label=\"{label}\" occluded=\"0\" source=\"manual\" xtl=\"{}\" ytl=\"{}\" xbr=\"{}\" ybr=\"{}\" rotation=\"0.0\" z_order=\"0\"/>\n",
                            g[0] - g[2] / 2.0, g[1] - g[3] / 2.0, g[0] + g[2] / 2.0, g[1] + g[3] / 2.0
                        ));
                    } else {
                        let pts: Vec<String> =
                            corners(g).iter().map(|[x, y]| format!("{x},{y}")).collect();
                        s.push_str(&format!(
                            "    <polygon label=\"{label}\" occluded=\"0\" source=\"manual\" points=\"{}\" z_order=\"0\"/>\n",
                            pts.join(";")
                        ));
                    }
                }
                s.push_str("  </image>\n");
            }
            s.push_str("</annotations>\n");
            let p = dir.join("annotations.xml");
            std::fs::write(&p, s).unwrap();
            p
        }
        Source::Labelme => {
            let d = dir.join("json");
            std::fs::create_dir_all(&d).unwrap();
            for img in ["a.png", "b.png"] {
                let shapes: Vec<String> = GRASPS
                    .iter()
                    .filter(|(n, _, _)| *n == img)
                    .map(|(_, g, pos)| {
                        let label = if *pos { "grasp" } else { "negative" };
                        let pts: Vec<String> = corners(*g).iter().map(|[x, y]| format!("[{x}, {y}]")).collect();
                        format!(
                            "{{\"label\": \"{label}\", \"points\": [{}], \"group_id\": null, \"shape_type\": \"polygon\", \"flags\": {{}}}}",
                            pts.join(", ")
                        )
                    })
                    .collect();
                std::fs::write(
                    d.join(img.replace(".png", ".json")),
                    format!(
                        "{{\"version\": \"5.5.0\", \"flags\": {{}}, \"shapes\": [{}], \"imagePath\": \"..\\\\images\\\\{img}\", \"imageData\": null, \"imageHeight\": 340, \"imageWidth\": 400}}",
                        shapes.join(", ")
                    ),
                )
                .unwrap();
            }
            d
        }
        Source::Jacquard | Source::Images => unreachable!(),
    }
}

fn open(dir: &Path) -> GraspDataset {
    GraspDataset::open(dir, &OpenOptions::default()).unwrap()
}

#[test]
fn every_label_format_imports_the_rectangles_it_describes() {
    for source in [Source::Csv, Source::Dota, Source::Cvat, Source::Labelme] {
        let t = tempfile::tempdir().unwrap();
        let images = t.path().join("images");
        write_images(&images);
        let labels = fixture(source, t.path());
        let objects = t.path().join("objects.csv");
        std::fs::write(&objects, "image,object\na.png,mug\nb.png,red bar\n").unwrap();
        let read = read(&ImportOptions {
            from: source,
            images: images.clone(),
            labels: Some(labels),
            depth: None,
            objects: Some(objects),
        })
        .unwrap_or_else(|e| panic!("{source}: {e}"));
        let out = t.path().join("ds");
        let summary = write_cornell(read, &out).unwrap();
        assert_eq!(
            (
                summary.images,
                summary.positives,
                summary.negatives,
                summary.objects
            ),
            (2, 2, 1, Some(2)),
            "{source}"
        );
        let ds = open(&out);
        assert_eq!(ds.format().name(), "cornell");
        let a = ds.get(ds.find("pcd0000").unwrap()).unwrap();
        let b = ds.get(ds.find("pcd0001").unwrap()).unwrap();
        let near = |got: &[GraspRect], want: &[GraspRect]| {
            got.len() == want.len() && got.iter().zip(want).all(|(g, w)| g.approx_eq(w, 1e-9))
        };
        assert!(
            near(&a.positives, &[rect(GRASPS[0].1)]),
            "{source}: {:?}",
            a.positives
        );
        assert!(
            near(&a.negatives, &[rect(GRASPS[1].1)]),
            "{source}: {:?}",
            a.negatives
        );
        assert!(
            near(&b.positives, &[rect(GRASPS[2].1)]),
            "{source}: {:?}",
            b.positives
        );
        assert!(b.negatives.is_empty());
        let objects = ds.objects().unwrap();
        assert_eq!(objects.by_image[&a.id].description, "mug");
        assert_eq!(objects.by_image[&b.id].description, "red_bar");
        // The images are the sources' pixels.
        assert_eq!(
            a.load_image().unwrap(),
            image::open(images.join("a.png")).unwrap().to_rgb8()
        );
        let sources = std::fs::read_to_string(out.join("sources.tsv")).unwrap();
        assert_eq!(
            sources, "id\tsource\npcd0000\ta.png\npcd0001\tb.png\n",
            "{source}"
        );
    }
}

/// A malformed label anywhere leaves nothing behind: no dataset, no staging folder.
#[test]
fn a_bad_label_writes_nothing() {
    let t = tempfile::tempdir().unwrap();
    let images = t.path().join("images");
    write_images(&images);
    let labels = t.path().join("labels.csv");
    std::fs::write(
        &labels,
        "a.png,100,120,40,20,0\nb.png,150,150,60,24,0\nb.png,1,2,3,4\n",
    )
    .unwrap();
    let out = t.path().join("ds");
    let e = read(&ImportOptions {
        from: Source::Csv,
        images: images.clone(),
        labels: Some(labels.clone()),
        depth: None,
        objects: None,
    })
    .unwrap_err()
    .to_string();
    assert!(
        e.starts_with(&format!("{}:3: expected 6 or 7 fields", labels.display())),
        "{e}"
    );
    // Through the binary, as a user runs it: the same message, a failure, nothing written.
    let run = Command::new(env!("CARGO_BIN_EXE_cornell-data"))
        .args(["import", "--from", "csv", "--images"])
        .arg(&images)
        .arg("--labels")
        .arg(&labels)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains(":3: expected 6 or 7 fields"), "{err}");
    assert!(!out.exists());
    let left: Vec<_> = std::fs::read_dir(t.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left.len(), 2, "{left:?}");

    // A depth folder missing one image's depth is refused, naming the file expected.
    let depth = t.path().join("depth");
    std::fs::create_dir(&depth).unwrap();
    std::fs::write(&labels, "a.png,100,120,40,20,0\n").unwrap();
    let e = read(&ImportOptions {
        from: Source::Csv,
        images: images.clone(),
        labels: Some(labels.clone()),
        depth: Some(depth.clone()),
        objects: None,
    })
    .unwrap_err()
    .to_string();
    assert!(
        e.contains(&format!(
            "{}: no such depth image",
            depth.join("a.tiff").display()
        )),
        "{e}"
    );

    // An image without an object in --objects is refused, naming it.
    let objects = t.path().join("objects.csv");
    std::fs::write(&objects, "b.png,mug\n").unwrap();
    let e = read(&ImportOptions {
        from: Source::Csv,
        images: images.clone(),
        labels: Some(labels.clone()),
        depth: None,
        objects: Some(objects),
    })
    .unwrap_err()
    .to_string();
    assert!(e.contains("no object for image a.png"), "{e}");

    // An output folder that holds files is never written into.
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("keep.txt"), "mine").unwrap();
    let images_read = read(&ImportOptions {
        from: Source::Csv,
        images,
        labels: Some(labels),
        depth: None,
        objects: None,
    })
    .unwrap();
    let e = write_cornell(images_read, &out).unwrap_err().to_string();
    assert!(e.contains("is not empty"), "{e}");
    assert_eq!(
        std::fs::read_to_string(out.join("keep.txt")).unwrap(),
        "mine"
    );
}

/// `sources.tsv` of a written folder: written name → source name.
fn sources(dir: &Path) -> BTreeMap<String, String> {
    std::fs::read_to_string(dir.join("sources.tsv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let (a, b) = l.split_once('\t').unwrap();
            (a.rsplit('/').next().unwrap().to_string(), b.to_string())
        })
        .collect()
}

fn same_rects(a: &GraspSample, b: &GraspSample) {
    assert_eq!(
        a.positives.len(),
        b.positives.len(),
        "{} vs {}",
        a.name,
        b.name
    );
    for (x, y) in a.positives.iter().zip(&b.positives) {
        // Both text formats keep 3 decimals (pixels; Jacquard's angle in degrees).
        assert!(
            x.approx_eq(y, 3e-3),
            "{} vs {}: {x:?} {y:?}",
            a.name,
            b.name
        );
    }
}

/// Cornell → Jacquard → Cornell keeps every positive rectangle, the depth and the objects;
/// Jacquard → Cornell → Jacquard the same.
#[test]
fn cornell_and_jacquard_round_trip() {
    let t = tempfile::tempdir().unwrap();
    let config = SynthConfig {
        images: 6,
        seed: 5,
        poses_per_object: 2,
    };
    let cornell = t.path().join("cornell");
    write_dataset(&config, &cornell).unwrap();
    let original = open(&cornell);
    let jq = t.path().join("jq");
    let s = export_jacquard(&original, &jq).unwrap();
    assert_eq!((s.images, s.objects), (6, 3));
    assert_eq!(s.dropped_negatives, original.stats().negatives);
    let back = t.path().join("back");
    let imported = read(&ImportOptions {
        from: Source::Jacquard,
        images: jq.clone(),
        labels: None,
        depth: None,
        objects: None,
    })
    .unwrap();
    write_cornell(imported, &back).unwrap();
    let back_ds = open(&back);
    let (to_jq, to_back) = (sources(&jq), sources(&back));
    assert_eq!(back_ds.samples().len(), 6);
    let objects =
        |ds: &GraspDataset, s: &GraspSample| ds.objects().unwrap().object_of(s.id).unwrap();
    let mut pairs = Vec::new();
    for s in back_ds.samples() {
        let scene = &to_back[&s.name];
        let o = original.get(original.find(&to_jq[scene]).unwrap()).unwrap();
        same_rects(o, s);
        assert!(s.files.depth.is_some());
        assert_eq!(s.load_depth().unwrap(), o.load_depth().unwrap());
        pairs.push((objects(&original, o), objects(&back_ds, s)));
    }
    // The same grouping of images into objects.
    pairs.sort_unstable();
    pairs.dedup();
    assert_eq!(pairs.len(), 3, "{pairs:?}");

    // Jacquard → Cornell → Jacquard.
    let jq0 = t.path().join("jq0");
    write_jacquard_dataset(&config, 400, &jq0).unwrap();
    let jq0_ds = GraspDataset::open(&jq0, &OpenOptions::default()).unwrap();
    let mid = t.path().join("mid");
    let imported = read(&ImportOptions {
        from: Source::Jacquard,
        images: jq0.clone(),
        labels: None,
        depth: None,
        objects: None,
    })
    .unwrap();
    write_cornell(imported, &mid).unwrap();
    let jq1 = t.path().join("jq1");
    export_jacquard(&open(&mid), &jq1).unwrap();
    let jq1_ds = GraspDataset::open(&jq1, &OpenOptions::default()).unwrap();
    let (to_mid, to_jq1) = (sources(&mid), sources(&jq1));
    for s in jq1_ds.samples() {
        let original_name = &to_mid[&to_jq1[&s.name]];
        let o = jq0_ds.get(jq0_ds.find(original_name).unwrap()).unwrap();
        same_rects(o, s);
    }
    assert_eq!(jq1_ds.samples().len(), jq0_ds.samples().len());
}

/// `--from images`: every photo of a folder and its subfolders (not a mask, not depth) into an
/// unlabelled Cornell dataset, traced back by sources.tsv; the labelling page lists each image
/// unlabelled, and training refuses the dataset, naming the missing label file.
#[test]
fn a_folder_of_photos_becomes_an_unlabelled_dataset() {
    let t = tempfile::tempdir().unwrap();
    let photos = t.path().join("photos");
    write_images(&photos);
    std::fs::create_dir_all(photos.join("shelf")).unwrap();
    std::fs::copy(photos.join("a.png"), photos.join("shelf/cup.PNG")).unwrap();
    std::fs::copy(photos.join("a.png"), photos.join("shelf/1_ab12_mask.png")).unwrap();
    std::fs::write(photos.join("notes.txt"), "not an image").unwrap();
    let out = t.path().join("ds");
    let run = Command::new(env!("CARGO_BIN_EXE_cornell-data"))
        .args(["import", "--from", "images", "--images"])
        .arg(&photos)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let mut names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "pcd0000r.png",
            "pcd0001r.png",
            "pcd0002r.png",
            "sources.tsv"
        ]
    );
    assert_eq!(
        std::fs::read_to_string(out.join("sources.tsv")).unwrap(),
        "id\tsource\npcd0000\ta.png\npcd0001\tb.png\npcd0002\tshelf/cup.PNG\n"
    );
    let store = labeller::LabelStore::open(&out, cornell_data::DatasetFormat::AUTO).unwrap();
    assert_eq!(store.images().len(), 3);
    assert!(store.images().iter().all(|i| !i.files.labels.exists()));
    let e = GraspDataset::open(&out, &OpenOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("pcd0000cpos.txt"), "{e}");
}
