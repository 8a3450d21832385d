//! Malformed datasets: every failure is a typed error whose message names the file (and the
//! line where there is one), and nothing panics. Each test builds its dataset in a temp dir.

use std::fs;
use std::path::{Path, PathBuf};

use cornell_data::{DataError, GraspDataset, Layout, OpenOptions};
use image::{Rgb, RgbImage};

const GOOD: &str = "253 319.7 \r\n309 324 \r\n307 350 \r\n251 345.7\r\n";

/// Writes one complete image (640x480 PNG + cpos + cneg) named `id` into `dir`.
fn write_sample(dir: &Path, id: &str) {
    fs::create_dir_all(dir).unwrap();
    RgbImage::from_pixel(640, 480, Rgb([120, 100, 80]))
        .save(dir.join(format!("{id}r.png")))
        .unwrap();
    fs::write(dir.join(format!("{id}cpos.txt")), GOOD).unwrap();
    fs::write(dir.join(format!("{id}cneg.txt")), GOOD).unwrap();
}

fn open(dir: &Path) -> Result<GraspDataset, DataError> {
    GraspDataset::open(dir, &OpenOptions::default())
}

fn message(dir: &Path) -> String {
    open(dir).expect_err("should fail").to_string()
}

#[test]
fn flat_and_release_layouts_open() {
    let t = tempfile::tempdir().unwrap();
    write_sample(t.path(), "pcd0100");
    write_sample(t.path(), "pcd0101");
    let ds = open(t.path()).unwrap();
    assert_eq!(ds.layout(), &Layout::Flat);
    assert_eq!(ds.stats().images, 2);

    let r = tempfile::tempdir().unwrap();
    write_sample(&r.path().join("01"), "pcd0100");
    write_sample(&r.path().join("02"), "pcd0200");
    fs::create_dir(r.path().join("notes")).unwrap();
    let ds = open(r.path()).unwrap();
    assert_eq!(
        ds.layout(),
        &Layout::Release {
            folders: vec!["01".into(), "02".into()]
        }
    );
    assert_eq!(ds.stats().positives, 2);
}

#[test]
fn nan_rectangle_is_dropped_and_counted_not_an_error() {
    let t = tempfile::tempdir().unwrap();
    write_sample(t.path(), "pcd0165");
    fs::write(
        t.path().join("pcd0165cpos.txt"),
        format!("{GOOD}NaN NaN \r\nNaN NaN \r\n1 2\r\n3 4\r\n"),
    )
    .unwrap();
    let s = open(t.path()).unwrap().stats();
    assert_eq!((s.positives, s.dropped_nan_pos), (1, 1));
}

#[test]
fn odd_line_count_names_file_and_line() {
    let t = tempfile::tempdir().unwrap();
    write_sample(t.path(), "pcd0100");
    fs::write(
        t.path().join("pcd0100cneg.txt"),
        format!("{GOOD}1 2\r\n3 4\r\n"),
    )
    .unwrap();
    let m = message(t.path());
    assert!(m.contains("pcd0100cneg.txt:5: incomplete rectangle"), "{m}");
}

#[test]
fn non_numeric_token_names_file_and_line() {
    let t = tempfile::tempdir().unwrap();
    write_sample(t.path(), "pcd0100");
    fs::write(
        t.path().join("pcd0100cpos.txt"),
        "253 319.7\r\n309 3,24\r\n307 350\r\n251 345.7\r\n",
    )
    .unwrap();
    let m = message(t.path());
    assert!(
        m.ends_with("pcd0100cpos.txt:2: `3,24` is not a number"),
        "{m}"
    );
}

#[test]
fn empty_cpos_is_an_error_but_empty_cneg_is_not() {
    let t = tempfile::tempdir().unwrap();
    write_sample(t.path(), "pcd0100");
    fs::write(t.path().join("pcd0100cneg.txt"), "").unwrap();
    assert_eq!(open(t.path()).unwrap().stats().negatives, 0);
    fs::write(t.path().join("pcd0100cpos.txt"), "\r\n").unwrap();
    let m = message(t.path());
    assert!(m.contains("pcd0100cpos.txt: empty rectangle file"), "{m}");
}

#[test]
fn missing_image_and_missing_labels_are_named() {
    let t = tempfile::tempdir().unwrap();
    write_sample(t.path(), "pcd0100");
    fs::remove_file(t.path().join("pcd0100r.png")).unwrap();
    let m = message(t.path());
    assert!(m.contains("pcd0100r.png: missing image for labels"), "{m}");

    let u = tempfile::tempdir().unwrap();
    write_sample(u.path(), "pcd0100");
    fs::remove_file(u.path().join("pcd0100cneg.txt")).unwrap();
    let m = message(u.path());
    assert!(
        m.contains("pcd0100cneg.txt: missing label file for image"),
        "{m}"
    );
}

#[test]
fn truncated_png_header_fails_at_open_truncated_data_at_verify() {
    let t = tempfile::tempdir().unwrap();
    write_sample(t.path(), "pcd0100");
    let png = t.path().join("pcd0100r.png");
    let bytes = fs::read(&png).unwrap();
    fs::write(&png, &bytes[..20]).unwrap();
    let m = message(t.path());
    assert!(m.contains("pcd0100r.png: cannot decode image"), "{m}");

    // Header intact, pixel data cut: open succeeds (it reads headers only), decoding fails.
    fs::write(&png, &bytes[..bytes.len() / 2]).unwrap();
    let ds = open(t.path()).unwrap();
    let m = ds.verify_images().unwrap_err().to_string();
    assert!(m.contains("pcd0100r.png: cannot decode image"), "{m}");
    assert!(ds.samples()[0].load_image().is_err());
}

#[test]
fn image_smaller_than_the_crop_is_rejected() {
    let t = tempfile::tempdir().unwrap();
    write_sample(t.path(), "pcd0100");
    RgbImage::new(300, 480)
        .save(t.path().join("pcd0100r.png"))
        .unwrap();
    let m = message(t.path());
    assert!(
        m.contains("pcd0100r.png: image is 300x480, smaller than the 320x320 centre crop"),
        "{m}"
    );
}

#[test]
fn empty_missing_and_wrong_directories_say_what_was_expected() {
    let t = tempfile::tempdir().unwrap();
    let m = message(t.path());
    assert!(
        m.contains("no Cornell or Jacquard images found: expected Cornell's pcdNNNNr.png with pcdNNNNcpos.txt")
            && m.contains("or Jacquard's object folders of N_ID_RGB.png with N_ID_grasps.txt"),
        "{m}"
    );
    fs::write(t.path().join("readme.txt"), "hello").unwrap();
    assert!(message(t.path()).contains("found 1 entry (readme.txt)"));
    let missing: PathBuf = t.path().join("nope");
    assert!(message(&missing).contains("does not exist"));
    assert!(message(&t.path().join("readme.txt")).contains("is not a directory"));
}

#[test]
fn same_image_in_two_folders_is_an_error() {
    let t = tempfile::tempdir().unwrap();
    write_sample(&t.path().join("01"), "pcd0100");
    write_sample(&t.path().join("02"), "pcd0100");
    assert!(message(t.path()).contains("pcd0100cneg.txt appears twice"));
}

#[test]
fn bad_z_file_names_the_line() {
    let t = tempfile::tempdir().unwrap();
    write_sample(t.path(), "pcd0100");
    fs::write(t.path().join("z.txt"), "0100 0 mug 1\n0100 zero mug 1\n").unwrap();
    let m = message(t.path());
    assert!(
        m.contains("z.txt:2: object id `zero` is not a non-negative integer"),
        "{m}"
    );
}

#[test]
fn bad_depth_is_an_error_naming_the_file() {
    let t = tempfile::tempdir().unwrap();
    write_sample(t.path(), "pcd0100");
    fs::write(t.path().join("pcd0100d.tiff"), b"II*\0garbage").unwrap();
    let ds = open(t.path()).unwrap();
    let m = ds.samples()[0].load_depth().unwrap_err().to_string();
    assert!(m.contains("pcd0100d.tiff"), "{m}");
    // An 8-bit TIFF is not a float32 depth map.
    RgbImage::new(640, 480)
        .save(t.path().join("pcd0100d.tiff"))
        .unwrap();
    let m = ds.samples()[0].load_depth().unwrap_err().to_string();
    assert!(
        m.contains("expected a single-channel float32 depth image"),
        "{m}"
    );
}
