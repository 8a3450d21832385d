//! The `cornell-data` binary end to end: exit codes, what it prints, what it writes.

use std::process::Command;

fn cli() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cornell-data"))
}

fn run(args: &[&str]) -> (bool, String, String) {
    let out = cli()
        .args(args)
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

#[test]
fn inspect_defaults_to_the_embedded_data() {
    let (ok, out, err) = run(&["inspect", "--split", "object"]);
    assert!(ok, "{err}");
    assert!(out.contains("images: 40"), "{out}");
    assert!(out.contains("objects: 10"), "{out}");
    // 10 objects of 4 images: object-wise folds are 2 objects = 8 images each.
    assert!(
        out.contains("object-wise folds (seed 0, numbered 1..5): 8 / 8 / 8 / 8 / 8 images"),
        "{out}"
    );
}

#[test]
fn synth_then_inspect_then_show() {
    let t = tempfile::tempdir().unwrap();
    let dir = t.path().join("ds");
    let d = dir.to_str().unwrap();
    let (ok, out, err) = run(&[
        "synth",
        "--out",
        d,
        "--images",
        "7",
        "--seed",
        "5",
        "--poses-per-object",
        "2",
    ]);
    assert!(ok, "{err}");
    assert!(out.starts_with("wrote 7 images of 4 objects"), "{out}");
    let (ok, out, _) = run(&["inspect", "--dataset", d, "--folds", "3", "--verify"]);
    assert!(ok);
    assert!(
        out.contains("image-wise folds (seed 0, numbered 1..3): 2 / 2 / 3 images"),
        "{out}"
    );
    assert!(out.contains("verified: all 7 images decode"));
    let png = t.path().join("grid.png");
    let (ok, out, err) = run(&[
        "show",
        "--dataset",
        d,
        "--id",
        "pcd0103",
        "--augment",
        "3",
        "--out",
        png.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    // Test crop + 3 copies: a 2x2 grid of 512 px tiles with 4 px gaps.
    assert!(out.contains("(1036x1036)"), "{out}");
    let img = image::open(&png).unwrap();
    assert_eq!((img.width(), img.height()), (1036, 1036));
    // Writing into a non-empty folder is refused.
    let (ok, _, err) = run(&["synth", "--out", d]);
    assert!(!ok && err.contains("is not empty"), "{err}");
}

#[test]
fn errors_are_one_line_and_exit_non_zero() {
    let (ok, _, err) = run(&["inspect", "--dataset", "/definitely/not/here"]);
    assert!(!ok);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.starts_with("error: /definitely/not/here: does not exist"),
        "{err}"
    );
    let (ok, _, err) = run(&["show", "--id", "pcd9999", "--out", "/tmp/never.png"]);
    assert!(!ok && err.contains("no image `pcd9999`"), "{err}");
    let (ok, _, err) = run(&["inspect", "--folds", "1"]);
    assert!(!ok && err.contains("need at least 2 folds"), "{err}");
    let (ok, _, err) = run(&["inspect", "--split", "diagonal"]);
    assert!(!ok && err.contains("diagonal"), "{err}");
}
