//! Split files end to end: `cornell-data split --write` on the embedded data, read back into
//! the very folds the split code makes (the reference is `Folds::new` with the same settings),
//! and every refusal of a file that does not fit the dataset, naming the image.

use std::path::Path;
use std::process::Command;

use cornell_data::split::{Folds, SplitConfig, SplitKind};
use cornell_data::split_file::SplitFile;
use cornell_data::{GraspDataset, OpenOptions, embedded_dataset_dir};

fn embedded() -> GraspDataset {
    GraspDataset::open(&embedded_dataset_dir(), &OpenOptions::default()).unwrap()
}

#[test]
fn a_written_split_file_reads_back_as_the_same_folds() {
    let t = tempfile::tempdir().unwrap();
    let file = t.path().join("splits.json");
    let out = Command::new(env!("CARGO_BIN_EXE_cornell-data"))
        .args(["split", "--split", "object", "--seed", "3", "--write"])
        .arg(&file)
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("(object-wise, seed 3: 40 images in folds of 8 / 8 / 8 / 8 / 8)"),
        "{stdout}"
    );
    let ds = embedded();
    let split = SplitFile::read(&file).unwrap();
    assert_eq!(
        (split.method.as_str(), split.seed, split.num_folds),
        ("object", Some(3), 5)
    );
    assert_eq!(split.folds.len(), 40);
    let from_file = split.folds(&ds, &file).unwrap();
    let computed = Folds::new(
        &ds.ids(),
        ds.objects(),
        SplitConfig {
            kind: SplitKind::Object,
            num_folds: 5,
            seed: 3,
        },
    )
    .unwrap();
    for f in 1..=5 {
        assert_eq!(
            from_file.test_ids(f).unwrap(),
            computed.test_ids(f).unwrap()
        );
        assert_eq!(
            from_file.train_ids(f).unwrap(),
            computed.train_ids(f).unwrap()
        );
    }
    // The file names images as the dataset does.
    let text = std::fs::read_to_string(&file).unwrap();
    assert!(text.contains("\"pcd0100\": "), "{text}");
}

#[test]
fn a_split_file_that_does_not_fit_is_refused_naming_the_image() {
    let ds = embedded();
    let made = Folds::new(&ds.ids(), ds.objects(), SplitConfig::default()).unwrap();
    let good = SplitFile::of(&ds, &made);
    let path = Path::new("splits.json");
    let refused = |f: &SplitFile| f.folds(&ds, path).unwrap_err().to_string();

    let mut missing = good.clone();
    missing.folds.remove("pcd0113");
    let e = refused(&missing);
    assert!(
        e.contains("splits.json: image pcd0113 of the dataset is in no fold (39 of 40"),
        "{e}"
    );

    let mut other = good.clone();
    other.folds.insert("pcd0999".into(), 2);
    let e = refused(&other);
    assert!(e.contains("image pcd0999 is not in the dataset"), "{e}");

    let mut twice = good.clone();
    twice.folds.insert("0113".into(), 1);
    assert!(refused(&twice).contains("is listed twice"));

    // What the file itself gets wrong, before any dataset.
    let parse = |f: &SplitFile| {
        SplitFile::parse(&f.to_json(), path)
            .unwrap_err()
            .to_string()
    };
    let mut out_of_range = good.clone();
    out_of_range.folds.insert("pcd0100".into(), 6);
    assert!(parse(&out_of_range).contains("image pcd0100 is in fold 6; folds are 1 to 5"));
    let mut newer = good.clone();
    newer.r2grasp_splits = 2;
    assert!(parse(&newer).contains("split file version 2, this build reads version 1"));
    let mut empty_fold = good.clone();
    for f in empty_fold.folds.values_mut() {
        if *f == 4 {
            *f = 3;
        }
    }
    assert!(parse(&empty_fold).contains("fold 4 holds no image"));
    let e = SplitFile::parse("{\n\"r2grasp_splits\": 1,\n\"colour\": 3}", path)
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("splits.json:3: not a split file: unknown field `colour`"),
        "{e}"
    );
    // And the good one reads back as itself.
    assert_eq!(SplitFile::parse(&good.to_json(), path).unwrap(), good);
}

/// GR-ConvNet's 90/10 split (`cornell-data split --protocol`): on the embedded data's 40
/// images (sorted pcd0100..pcd0139, as that code's glob + sort lists them), 36 train and 4 are
/// held out. Image-wise they are the positions NumPy's `np.random.seed(123);
/// np.random.shuffle(list(range(40)))` puts last: [17, 34, 28, 2] (NumPy 2.4.6's output);
/// object-wise the last four; with `--ds-rotate 0.25` the list starts at its 11th image
/// first, so the last four are pcd0106..pcd0109. The file reads back as two folds whose fold 1
/// is the held-out set.
#[test]
fn grconvnet_protocols_hold_out_that_codes_images() {
    let t = tempfile::tempdir().unwrap();
    let write = |file: &Path, args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_cornell-data"))
            .arg("split")
            .args(args)
            .arg("--write")
            .arg(file)
            .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
            .output()
            .unwrap();
        (
            out.status.success(),
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let ds = embedded();
    let held = |file: &Path| -> Vec<String> {
        let split = SplitFile::read(file).unwrap();
        let folds = split.folds(&ds, file).unwrap();
        assert_eq!(folds.train_ids(1).unwrap().len(), 36);
        folds
            .test_ids(1)
            .unwrap()
            .iter()
            .map(|&id| ds.get(id).unwrap().name.clone())
            .collect()
    };
    let names = |ns: &[u32]| -> Vec<String> {
        let mut v: Vec<String> = ns.iter().map(|n| format!("pcd{:04}", 100 + n)).collect();
        v.sort();
        v
    };
    let image = t.path().join("image.json");
    let (ok, out, err) = write(&image, &["--protocol", "grconvnet-image"]);
    assert!(ok, "{err}");
    assert!(
        out.contains("grconvnet-image: 4 of 40 images held out as fold 1"),
        "{out}"
    );
    assert_eq!(held(&image), names(&[17, 34, 28, 2]));
    let file = SplitFile::read(&image).unwrap();
    assert_eq!(
        (file.method.as_str(), file.seed, file.num_folds),
        ("grconvnet-image", Some(123), 2)
    );
    let object = t.path().join("object.json");
    assert!(write(&object, &["--protocol", "grconvnet-object"]).0);
    assert_eq!(held(&object), names(&[36, 37, 38, 39]));
    assert_eq!(SplitFile::read(&object).unwrap().seed, None);
    let rotated = t.path().join("rotated.json");
    assert!(
        write(
            &rotated,
            &["--protocol", "grconvnet-object", "--ds-rotate", "0.25"]
        )
        .0
    );
    assert_eq!(held(&rotated), names(&[6, 7, 8, 9]));
    // Refusals: a fraction that leaves nothing held out, a rotation out of [0, 1), and the
    // protocol's flags without it.
    let bad = t.path().join("bad.json");
    let (ok, _, err) = write(
        &bad,
        &["--protocol", "grconvnet-image", "--train-fraction", "1.0"],
    );
    assert!(!ok && err.contains("strictly between 0 and 1"), "{err}");
    let (ok, _, err) = write(
        &bad,
        &["--protocol", "grconvnet-object", "--ds-rotate", "1.5"],
    );
    assert!(!ok && err.contains("a fraction in [0, 1)"), "{err}");
    let (ok, _, err) = write(&bad, &["--random-seed", "5"]);
    assert!(!ok && err.contains("--protocol"), "{err}");
    assert!(!bad.exists());
}
