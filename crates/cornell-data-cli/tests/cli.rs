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

/// `show --input rgbd` draws the prepared depth beside the colour image, with the same
/// rectangles: twice as wide, and the object (nearer the camera) brighter than the table.
#[test]
fn show_draws_depth_beside_the_colour_image() {
    let t = tempfile::tempdir().unwrap();
    let png = t.path().join("rgbd.png");
    let (ok, out, err) = run(&[
        "show",
        "--id",
        "pcd0100",
        "--input",
        "rgbd",
        "--no-negatives",
        "--out",
        png.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    // Two 640x480 tiles with 4 px gaps.
    assert!(out.contains("(1292x488)"), "{out}");
    let img = image::open(&png).unwrap().to_rgb8();
    let ds = cornell_data::GraspDataset::open(
        &cornell_data::embedded_dataset_dir(),
        &Default::default(),
    )
    .unwrap();
    let s = ds.get(cornell_data::ImageId(100)).unwrap();
    // The embedded scene's positives are centred on the object; the depth tile starts at x = 648.
    // Grey pixels (not a drawn edge) at the positives' centres are brighter than the table.
    let table = img.get_pixel(648 + 10, 4 + 470).0;
    let (mut brighter, mut grey) = (0, 0);
    for r in &s.positives {
        let p = img.get_pixel(648 + r.cx as u32, 4 + r.cy as u32).0;
        if p[0] == p[1] && p[1] == p[2] {
            grey += 1;
            brighter += usize::from(p[0] > table[0] + 40);
        }
    }
    assert!(
        grey > 0 && brighter == grey,
        "{brighter} of {grey} brighter than the table {table:?}"
    );
    let (ok, _, err) = run(&[
        "show",
        "--id",
        "pcd0100",
        "--input",
        "rgb-d",
        "--out",
        png.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("unknown input `rgb-d`"), "{err}");
}

/// `synth --format jacquard`, then `inspect` and `show` on it with the format detected: the
/// label picture of a Jacquard scene, its rectangles drawn where the grasp file puts them.
#[test]
fn jacquard_synth_inspect_and_show() {
    let t = tempfile::tempdir().unwrap();
    let dir = t.path().join("jq");
    let d = dir.to_str().unwrap();
    let (ok, out, err) = run(&[
        "synth",
        "--format",
        "jacquard",
        "--size",
        "480",
        "--out",
        d,
        "--images",
        "4",
        "--poses-per-object",
        "2",
    ]);
    assert!(ok, "{err}");
    assert!(
        out.starts_with("wrote 4 images of 2 objects") && out.contains("(jacquard format)"),
        "{out}"
    );
    let (ok, out, err) = run(&[
        "inspect",
        "--dataset",
        d,
        "--split",
        "object",
        "--folds",
        "2",
        "--verify",
    ]);
    assert!(ok, "{err}");
    for line in [
        "format: jacquard",
        "layout: 2 object folders",
        "objects: 2 (one per folder)",
        "depth images: 4",
        "negative rectangles: 0",
    ] {
        assert!(out.contains(line), "{line}: {out}");
    }
    assert!(
        out.contains("object-wise folds (seed 0, numbered 1..2): 2 / 2 images"),
        "{out}"
    );
    let object = cornell_data::synth::jacquard_object_id(0, 1);
    let png = t.path().join("jq.png");
    let id = format!("1_{object}");
    let (ok, out, err) = run(&[
        "show",
        "--dataset",
        d,
        "--id",
        &id,
        "--input",
        "rgbd",
        "--out",
        png.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("(972x488)"), "{out}");
    let (ok, _, err) = run(&[
        "show",
        "--dataset",
        d,
        "--id",
        "pcd0100",
        "--out",
        png.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("no image `pcd0100`"), "{err}");
    let (ok, _, err) = run(&[
        "synth",
        "--format",
        "auto",
        "--out",
        t.path().join("x").to_str().unwrap(),
    ]);
    assert!(
        !ok && err.contains("--format is one of cornell, jacquard, not auto"),
        "{err}"
    );
    let (ok, _, err) = run(&["inspect", "--dataset", d, "--format", "jpeg"]);
    assert!(
        !ok && err.contains("unknown dataset format `jpeg`"),
        "{err}"
    );
}

/// `cornell-data inspect | head -0`: a reader that is gone ends the tool by SIGPIPE, quietly,
/// as any Unix tool, not with a panic ("failed printing to stdout: Broken pipe"). The pipe's
/// read end is closed before the tool starts, so its first write fails every time.
#[cfg(unix)]
#[test]
fn a_closed_stdout_ends_quietly() {
    use std::os::unix::process::ExitStatusExt;
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = cli()
        .args(["inspect"])
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
        .stdout(writer)
        .stderr(std::process::Stdio::piped())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(out.status.signal(), Some(13), "{:?} {stderr}", out.status);
}
