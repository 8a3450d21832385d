//! Jacquard datasets behind the same interface as Cornell: the synthetic generator's files,
//! read back through layout detection, with the release's part folders, and malformed sets
//! refused with the file (and line) named. The expected labels come from the generator's own
//! scenes ([`render_scene_on`]), which are independent of the reader.

use std::fs;
use std::path::Path;

use cornell_data::split::{Folds, SplitConfig, SplitKind};
use cornell_data::synth::{
    Canvas, SynthConfig, jacquard_object_id, render_scene_on, write_jacquard_dataset,
};
use cornell_data::{DatasetFormat, GraspDataset, Layout, OpenOptions, depth::InputKind};

const SIZE: u32 = 400;

fn config() -> SynthConfig {
    SynthConfig {
        images: 6,
        seed: 3,
        poses_per_object: 3,
    }
}

fn open(dir: &Path) -> cornell_data::Result<GraspDataset> {
    GraspDataset::open(dir, &OpenOptions::default())
}

#[test]
fn synthetic_jacquard_reads_back_through_layout_detection() {
    let t = tempfile::tempdir().unwrap();
    let summary = write_jacquard_dataset(&config(), SIZE, t.path()).unwrap();
    assert_eq!(
        (summary.images, summary.objects, summary.negatives),
        (6, 2, 0)
    );
    let ds = open(t.path()).unwrap();
    assert_eq!(ds.format().name(), "jacquard");
    assert_eq!(
        ds.layout(),
        &Layout::ObjectFolders {
            parts: vec![],
            objects: 2
        }
    );
    let stats = ds.stats();
    assert_eq!(
        (stats.images, stats.with_depth, stats.objects),
        (6, 6, Some(2))
    );
    assert_eq!(stats.negatives, 0);
    assert_eq!(stats.positives, summary.positives);

    let mut objects = Vec::new();
    for index in 0..6 {
        let scene = render_scene_on(&config(), index, &Canvas::jacquard(SIZE));
        let object = jacquard_object_id(3, index / 3);
        let name = format!("{}_{object}", index % 3);
        let id = ds.find(&name).unwrap();
        let s = ds.get(id).unwrap();
        assert_eq!(s.name, name);
        assert_eq!((s.width, s.height), (SIZE, SIZE));
        assert!(s.files.image.ends_with(format!("{object}/{name}_RGB.png")));
        assert!(s.files.negative_labels.is_none());
        // The positives as drawn, plus the first one repeated with a 1.5x jaw (Jacquard's
        // repeated jaw sizes), to the file's three decimals; angles in r2grasp's convention.
        assert_eq!(s.positives.len(), scene.positives.len() + 1);
        let mut expected = scene.positives.clone();
        expected.insert(
            1,
            grasp_geom::GraspRect {
                h: scene.positives[0].h * 1.5,
                ..scene.positives[0]
            },
        );
        for (a, b) in expected.iter().zip(&s.positives) {
            assert!(
                (a.cx - b.cx).abs() < 1e-3 && (a.cy - b.cy).abs() < 1e-3,
                "{name}"
            );
            assert!(
                (a.w - b.w).abs() < 1e-3 && (a.h - b.h).abs() < 1e-3,
                "{name}"
            );
            assert!(a.angle.difference_degrees(b.angle) < 1e-3, "{name}");
        }
        // Depth inputs read the perfect depth: no holes, the object nearer than the table.
        let depth = s.depth_for(InputKind::Rgbd).unwrap().unwrap();
        assert_eq!(depth, scene.perfect_depth);
        assert!(depth.data.iter().all(|&d| d > 1.3 && d <= 1.5));
        assert!(s.depth_for(InputKind::Rgb).unwrap().is_none());
        objects.push(ds.objects().unwrap().object_of(id).unwrap());
    }
    // One object per folder: the generator's objects 0 and 1, in folder order.
    assert!(objects[..3].iter().all(|&o| o == objects[0]), "{objects:?}");
    assert!(
        objects[3..].iter().all(|&o| o == objects[3]) && objects[0] != objects[3],
        "{objects:?}"
    );
    // The colour image decodes as written.
    let first = ds
        .get(ds.find(&format!("0_{}", jacquard_object_id(3, 0))).unwrap())
        .unwrap();
    assert_eq!(
        first.load_image().unwrap(),
        render_scene_on(&config(), 0, &Canvas::jacquard(SIZE)).image
    );
    assert!(ds.find("pcd0100").is_err());

    // Object-wise folds keep each folder's scenes together.
    let folds = Folds::new(
        &ds.ids(),
        ds.objects(),
        SplitConfig {
            kind: SplitKind::Object,
            num_folds: 2,
            seed: 0,
        },
    )
    .unwrap();
    for fold in 1..=2 {
        let test = folds.test_ids(fold).unwrap();
        assert_eq!(test.len(), 3);
        let objects: Vec<_> = test
            .iter()
            .map(|id| ds.objects().unwrap().object_of(*id))
            .collect();
        assert!(objects.iter().all(|o| *o == objects[0]), "{objects:?}");
    }
}

#[test]
fn the_release_parts_open_and_an_explicit_format_is_obeyed() {
    let t = tempfile::tempdir().unwrap();
    let flat = t.path().join("flat");
    write_jacquard_dataset(&config(), SIZE, &flat).unwrap();
    let release = t.path().join("release");
    for (k, object) in [0, 1].map(|o| jacquard_object_id(3, o)).iter().enumerate() {
        let part = release.join(format!("Jacquard_Dataset_{k}"));
        fs::create_dir_all(&part).unwrap();
        fs::rename(flat.join(object), part.join(object)).unwrap();
    }
    let ds = open(&release).unwrap();
    assert_eq!(
        ds.layout(),
        &Layout::ObjectFolders {
            parts: vec!["Jacquard_Dataset_0".into(), "Jacquard_Dataset_1".into()],
            objects: 2
        }
    );
    assert_eq!(ds.stats().images, 6);
    let object = ds.objects().unwrap().by_image.values().next().unwrap();
    assert!(
        object.description.starts_with("Jacquard_Dataset_"),
        "{object:?}"
    );

    // One object folder alone is a dataset too.
    let one = release
        .join("Jacquard_Dataset_1")
        .join(jacquard_object_id(3, 1));
    assert_eq!(open(&one).unwrap().stats().images, 3);

    // Asking for Cornell in a Jacquard folder says what Cornell looks like.
    let e = GraspDataset::open(
        &release,
        &OpenOptions {
            format: DatasetFormat::of(&cornell_data::format::cornell::Cornell),
            ..Default::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("no Cornell images found") && !e.contains("N_ID"),
        "{e}"
    );
    // Three levels down is too deep to be searched.
    let e = GraspDataset::open(
        t.path(),
        &OpenOptions {
            format: DatasetFormat::of(&cornell_data::format::jacquard::Jacquard),
            ..Default::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("no Jacquard images found") && e.contains("found 2 entries (flat, release)"),
        "{e}"
    );
    let e = GraspDataset::open(
        &release,
        &OpenOptions {
            format: DatasetFormat::of(&cornell_data::format::jacquard::Jacquard),
            min_image_size: 500,
            ..Default::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("_RGB.png: image is 400x400, smaller than the 500x500"),
        "{e}"
    );
}

#[test]
fn malformed_jacquard_sets_name_the_file() {
    let t = tempfile::tempdir().unwrap();
    write_jacquard_dataset(&config(), SIZE, t.path()).unwrap();
    let object = jacquard_object_id(3, 0);
    let folder = t.path().join(&object);

    // A bad grasp line: file and line.
    let grasps = folder.join(format!("1_{object}_grasps.txt"));
    let text = fs::read_to_string(&grasps).unwrap();
    fs::write(&grasps, format!("{text}200;210;15;30\n")).unwrap();
    let e = open(t.path()).unwrap_err().to_string();
    let line = text.lines().count() + 1;
    assert!(
        e.ends_with(&format!("1_{object}_grasps.txt:{line}: expected five fields `x;y;theta;opening;jaw size`, found 4")),
        "{e}"
    );
    fs::write(&grasps, "").unwrap();
    let e = open(t.path()).unwrap_err().to_string();
    assert!(
        e.ends_with(&format!(
            "1_{object}_grasps.txt: no grasps (expected lines `x;y;theta;opening;jaw size`)"
        )),
        "{e}"
    );

    // An image without its grasp file, and grasps without their image.
    fs::remove_file(&grasps).unwrap();
    let e = open(t.path()).unwrap_err().to_string();
    assert!(
        e.contains(&format!(
            "1_{object}_grasps.txt: missing label file for image"
        )),
        "{e}"
    );
    fs::write(&grasps, text).unwrap();
    fs::remove_file(folder.join(format!("2_{object}_RGB.png"))).unwrap();
    let e = open(t.path()).unwrap_err().to_string();
    assert!(
        e.contains(&format!("2_{object}_RGB.png: missing image for labels")),
        "{e}"
    );

    // A depth input on a scene without perfect depth names the file it looked for.
    let t2 = tempfile::tempdir().unwrap();
    write_jacquard_dataset(&config(), SIZE, t2.path()).unwrap();
    let depth = t2
        .path()
        .join(&object)
        .join(format!("0_{object}_perfect_depth.tiff"));
    fs::remove_file(&depth).unwrap();
    let ds = open(t2.path()).unwrap();
    let s = ds.get(ds.find(&format!("0_{object}")).unwrap()).unwrap();
    let e = s.depth_for(InputKind::Depth).unwrap_err().to_string();
    assert!(
        e.contains(&format!(
            "0_{object}_perfect_depth.tiff: no such depth image"
        )),
        "{e}"
    );

    // The same scene in two folders.
    let other = jacquard_object_id(3, 1);
    fs::copy(
        t2.path().join(&other).join(format!("0_{other}_RGB.png")),
        t2.path().join(&object).join(format!("0_{other}_RGB.png")),
    )
    .unwrap();
    fs::copy(
        t2.path().join(&other).join(format!("0_{other}_grasps.txt")),
        t2.path()
            .join(&object)
            .join(format!("0_{other}_grasps.txt")),
    )
    .unwrap();
    let e = open(t2.path()).unwrap_err().to_string();
    assert!(e.contains(&format!("image 0_{other} appears twice")), "{e}");

    // A folder of neither format.
    let empty = tempfile::tempdir().unwrap();
    fs::write(empty.path().join("readme.txt"), "x").unwrap();
    let e = open(empty.path()).unwrap_err().to_string();
    assert!(
        e.contains("no Cornell or Jacquard images found") && e.contains("N_ID_grasps.txt"),
        "{e}"
    );
}

/// Jacquard's 1024x1024 images through the paper's augmentation with the sizes of
/// `configs/jacquard.toml` (crop 1024, pad and shift 160, 512 px out): the colour, the depth
/// and the labels move together, and the object's labels stay inside the network input.
#[test]
fn full_size_scenes_go_through_the_augmentation_with_jacquard_sizes() {
    use cornell_data::augment::{AugmentKey, TestTransform, TrainAugment};
    let cfg = SynthConfig {
        images: 2,
        seed: 9,
        poses_per_object: 1,
    };
    let aug = TrainAugment {
        crop: 1024,
        pad: 160,
        max_shift: 160,
        out_size: 512,
        ..TrainAugment::default()
    };
    let test = TestTransform {
        crop: 1024,
        out_size: 512,
        ..TestTransform::default()
    };
    for index in 0..2 {
        let scene = render_scene_on(&cfg, index, &Canvas::jacquard(1024));
        assert_eq!(scene.image.dimensions(), (1024, 1024));
        let depth =
            cornell_data::depth::prepare_depth(&scene.perfect_depth, Path::new("d")).unwrap();
        let t = test
            .transform()
            .apply_with_depth(&scene.image, Some(&depth), &scene.positives, &[])
            .unwrap();
        assert_eq!(t.image.dimensions(), (512, 512));
        // The test transform of the whole image is a plain halving.
        for (a, b) in scene.positives.iter().zip(&t.positives) {
            assert!((a.cx / 2.0 - b.cx).abs() < 1e-9 && (a.w / 2.0 - b.w).abs() < 1e-9);
        }
        for copy in 0..3 {
            let key = AugmentKey {
                seed: 1,
                epoch: 0,
                image: cornell_data::ImageId(index as u32),
                copy,
            };
            let a = aug
                .apply_with_depth(key, &scene.image, Some(&depth), &scene.positives, &[])
                .unwrap();
            assert_eq!(a.image.dimensions(), (512, 512));
            let d = a.depth.as_ref().unwrap();
            assert_eq!((d.width, d.height), (512, 512));
            assert_eq!(a.positives.len() + a.dropped, scene.positives.len());
            assert!(a.positives.len() * 2 > scene.positives.len());
            for r in &a.positives {
                assert!(
                    (0.0..512.0).contains(&r.cx) && (0.0..512.0).contains(&r.cy),
                    "{r:?}"
                );
                // Each grasp centre lies on the object: in the standardised depth the small,
                // near object is far below the table (about +0.2) and the padding (0).
                let z = d.data[(r.cy as usize) * 512 + r.cx as usize];
                assert!(z < -1.0, "{r:?}: z = {z}");
            }
        }
    }
}
