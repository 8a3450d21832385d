//! The `eval` binary end to end on the embedded data: score (with the protocols report),
//! run, detect, gallery, plot, export, and the pointers of the commands that moved to `train`.

mod common;

use common::{correct_count, eval, root, tiny_run, tiny_run_with};

#[test]
fn score_prints_accuracy_and_the_protocols_table() {
    let dir = tempfile::tempdir().unwrap();
    // Predictions = the first positive of every embedded image, except pcd0100 (missing).
    let ds = cornell_data::GraspDataset::open(
        &cornell_data::embedded_dataset_dir(),
        &Default::default(),
    )
    .unwrap();
    let images: Vec<_> = ds
        .samples()
        .iter()
        .skip(1)
        .map(|s| {
            let g = s.positives[0];
            serde_json::json!({"id": s.id.to_string(), "grasps": [{"x": g.cx, "y": g.cy, "w": g.w, "h": g.h, "angle_deg": g.angle.degrees(), "score": 1.0}]})
        })
        .collect();
    let p = dir.path().join("p.json");
    std::fs::write(&p, serde_json::json!({ "images": images }).to_string()).unwrap();
    let results = dir.path().join("results.json");
    let sheet = dir.path().join("sheet.png");
    let (ok, out, err) = eval(&[
        "score",
        "--predictions",
        p.to_str().unwrap(),
        "--report",
        "protocols",
        "--out",
        results.to_str().unwrap(),
        "--gallery",
        sheet.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let n = ds.samples().len();
    assert!(
        out.starts_with(&format!(
            "accuracy: {:.1}% ({}/{n})\n",
            100.0 * (n - 1) as f64 / n as f64,
            n - 1
        )),
        "{out}"
    );
    assert!(
        out.contains("protocol: paper: top-1 grasp, angle < 30°, exact polygon Jaccard > 0.25")
    );
    assert!(
        out.contains("1 images had no predictions (counted wrong): pcd0100"),
        "{out}"
    );
    assert!(out.contains("| chu-10deg |"), "{out}");
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&results).unwrap()).unwrap();
    assert_eq!(r["images"][0]["status"], "missing");
    assert_eq!(r["images"][1]["correct"], true);
    assert_eq!(r["images"][1]["gt_index"], 0);
    assert!(image::open(&sheet).is_ok());

    // A bad file: the error names it and the line.
    std::fs::write(&p, "{\"images\": [\n  {\"id\": \"pcd0100\"}\n]}").unwrap();
    let (ok, _, err) = eval(&["score", "--predictions", p.to_str().unwrap()]);
    assert!(!ok);
    assert!(
        err.starts_with(&format!("error: {}:2:", p.display())),
        "{err}"
    );
    assert!(err.contains("missing field `grasps`"), "{err}");
}

#[test]
fn run_detect_gallery_and_plot_on_a_trained_run() {
    let dir = tempfile::tempdir().unwrap();
    let run = tiny_run(dir.path());
    let r = run.to_str().unwrap();
    let (ok, out, err) = eval(&["run", "--checkpoint", r, "--warmup", "1", "--gallery"]);
    assert!(ok, "{err}");
    assert!(out.contains("fold 2 (object-wise) test"), "{out}");
    assert!(out.contains("accuracy: "), "{out}");
    assert!(
        out.contains("fps (median") && out.contains("on flex"),
        "{out}"
    );
    let preds = eval::predictions::Predictions::read(&run.join("predictions.json")).unwrap();
    // ci-smoke evaluates two test images.
    assert_eq!(preds.images.len(), 2);
    assert!(run.join("results.json").is_file() && run.join("gallery.png").is_file());
    // The written predictions score to the same number with `score`.
    let (ok, out2, err) = eval(&[
        "score",
        "--predictions",
        run.join("predictions.json").to_str().unwrap(),
        "--fold",
        "2",
        "--split",
        "object",
    ]);
    assert!(ok, "{err}");
    // Same correct count; the fold has 8 test images and the run predicted 2 of them
    // (ci-smoke's max_test_images), so 6 count as missing.
    assert_eq!(correct_count(&out), correct_count(&out2));
    assert!(
        out2.contains("/8)") && out2.contains("6 images had no predictions"),
        "{out2}"
    );

    let img = cornell_data::embedded_dataset_dir().join("01/pcd0100r.png");
    let overlay = dir.path().join("overlay.png");
    let (ok, out, err) = eval(&[
        "detect",
        "--checkpoint",
        r,
        "--image",
        img.to_str().unwrap(),
        "--top",
        "3",
        "--out",
        overlay.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    // The seeded one-step network keeps more grasps than asked for above the score threshold,
    // so `--top 3` gives three (the comparisons below would hold on empty output otherwise).
    assert_eq!(v["grasps"].as_array().unwrap().len(), 3, "{v}");
    assert_eq!(image::image_dimensions(&overlay).unwrap(), (640, 480));

    // With a camera, each grasp also comes in metres, from the depth beside the image: with
    // fx = fy and no distortion the opening is w·z/fx exactly (the pinhole closed form).
    let cam = dir.path().join("camera.toml");
    std::fs::write(
        &cam,
        "fx = 600.0\nfy = 600.0\ncx = 319.5\ncy = 239.5\nwidth = 640\nheight = 480\ndepth_unit = 1.0\n",
    )
    .unwrap();
    let (ok, out, err) = eval(&[
        "detect",
        "--checkpoint",
        r,
        "--image",
        img.to_str().unwrap(),
        "--top",
        "3",
        "--camera",
        cam.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let grasps = v["grasps"].as_array().unwrap();
    assert_eq!(grasps.len(), 3, "{v}");
    for g in grasps {
        let (w, z) = (g["w"].as_f64().unwrap(), g["depth_m"].as_f64().unwrap());
        assert!(
            (g["width_m"].as_f64().unwrap() - w * z / 600.0).abs() < 1e-9,
            "{g}"
        );
        assert!((0.5..1.0).contains(&z), "{g}");
        assert_eq!(g["pose"]["quaternion_xyzw"].as_array().unwrap().len(), 4);
    }

    // Batch detection: a folder (recursive) and a JPEG file given as such, one predictions
    // file `score` reads, an overlay per image.
    let jpeg = dir.path().join("camera_frame.jpg");
    image::open(&img).unwrap().to_rgb8().save(&jpeg).unwrap();
    let batch = dir.path().join("batch.json");
    let overlays = dir.path().join("overlays");
    let folder = cornell_data::embedded_dataset_dir().join("01");
    let (ok, out, err) = eval(&[
        "detect",
        "--checkpoint",
        r,
        "--images",
        folder.to_str().unwrap(),
        jpeg.to_str().unwrap(),
        "--predictions",
        batch.to_str().unwrap(),
        "--overlays",
        overlays.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    // Folder 01 of the embedded data holds all 40 images, pcd0100..pcd0139; then the JPEG.
    assert!(out.contains("41 images: predictions "), "{out}");
    let b = eval::predictions::Predictions::read(&batch).unwrap();
    let ids: Vec<&str> = b.images.iter().map(|i| i.id.as_str()).collect();
    let mut want: Vec<String> = (100..140).map(|n| format!("pcd0{n}")).collect();
    want.push("camera_frame".into());
    assert_eq!(ids, want);
    assert!(b.images.iter().all(|i| i.grasps.len() == 1));
    for id in &ids {
        assert_eq!(
            image::image_dimensions(overlays.join(format!("{id}.png"))).unwrap(),
            (640, 480)
        );
    }
    // The same network on the same image gives the same top grasp alone or in a batch.
    let single = v["grasps"][0]["score"].as_f64().unwrap();
    assert_eq!(b.images[0].grasps[0].score, single);
    // The Cornell ids score (the JPEG's id is not in the dataset: an error naming it).
    let cornell_only = dir.path().join("cornell.json");
    eval::predictions::Predictions {
        meta: None,
        images: b.images[..40].to_vec(),
    }
    .write(&cornell_only)
    .unwrap();
    let (ok, out, err) = eval(&["score", "--predictions", cornell_only.to_str().unwrap()]);
    assert!(ok && out.contains("/40)"), "{out}{err}");
    let (ok, _, err) = eval(&["score", "--predictions", batch.to_str().unwrap()]);
    assert!(!ok && err.contains("camera_frame"), "{err}");
    // Bad input: a path that is not there, named.
    let (ok, _, err) = eval(&[
        "detect",
        "--checkpoint",
        r,
        "--images",
        "no/such/dir",
        "--predictions",
        batch.to_str().unwrap(),
    ]);
    assert!(
        !ok && err.contains("no/such/dir: no such image file or folder"),
        "{err}"
    );

    // A run on a whole dataset it was not trained on (here: a synthetic one of 20 images).
    let other = dir.path().join("other-data");
    cornell_data::synth::write_dataset(
        &cornell_data::synth::SynthConfig {
            images: 20,
            seed: 5,
            poses_per_object: 4,
        },
        &other,
    )
    .unwrap();
    let on_other = dir.path().join("on-other");
    let (ok, out, err) = eval(&[
        "run",
        "--checkpoint",
        r,
        "--dataset",
        other.to_str().unwrap(),
        "--all",
        "--warmup",
        "0",
        "--out",
        on_other.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(
        out.contains("all 20 images") && out.contains("/20)"),
        "{out}"
    );
    assert_eq!(
        eval::predictions::Predictions::read(&on_other.join("predictions.json"))
            .unwrap()
            .images
            .len(),
        20
    );

    let sheet = dir.path().join("g.png");
    let (ok, out, err) = eval(&[
        "gallery",
        "--predictions",
        run.join("predictions.json").to_str().unwrap(),
        "--out",
        sheet.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("gallery: "), "{out}");
    assert!(sheet.is_file());

    let (ok, out, err) = eval(&["plot", "--run", r]);
    assert!(ok, "{err}");
    assert!(out.contains("curves.png"));
    assert_eq!(
        image::image_dimensions(run.join("curves.png")).unwrap(),
        (1200, 460)
    );

    // A missing checkpoint is a clear error.
    let (ok, _, err) = eval(&["run", "--checkpoint", "/nonexistent/run"]);
    assert!(!ok);
    assert_eq!(
        err.trim_end(),
        "error: /nonexistent/run: no such checkpoint file or run directory"
    );
}

/// Cross validation and Table 1 moved to `train`: the old command lines say where.
#[test]
fn crossval_and_table1_say_they_moved_to_train() {
    for cmd in ["crossval", "table1"] {
        let (ok, out, err) = eval(&[cmd, "--tiny", "--out", "/nonexistent"]);
        assert!(!ok && out.is_empty());
        assert!(
            err.starts_with(&format!(
                "error: `eval {cmd}` is now `train {cmd}`, with the same options"
            )) && err.contains(&format!("cargo run --release -p train -- {cmd} ...")),
            "{err}"
        );
    }
}

/// Jacquard-format data end to end: the synthetic generator's Jacquard set (object folders of
/// `N_ID_*` files, found by layout detection), an RGB-D network trained on it object-wise,
/// `eval run` on its test fold (ids `N_ID`), `eval score` of those predictions against the
/// dataset (the same correct count), and `eval detect` on the folder, each image's perfect depth
/// found beside it and the object masks left out.
#[test]
fn jacquard_data_trains_runs_and_scores_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("jq");
    cornell_data::synth::write_jacquard_dataset(
        &cornell_data::synth::SynthConfig {
            images: 10,
            seed: 2,
            poses_per_object: 2,
        },
        480,
        &data,
    )
    .unwrap();
    let d = data.to_str().unwrap();
    let dataset = format!("data.dataset={d:?}");
    let run = tiny_run_with(
        dir.path(),
        &[
            &dataset,
            "data.input=rgbd",
            "data.crop=480",
            "data.pad=75",
            "data.max_shift=75",
            "run.max_steps=2",
        ],
    );
    let r = run.to_str().unwrap();
    let (ok, out, err) = eval(&["run", "--checkpoint", r, "--warmup", "0"]);
    assert!(ok, "{err}");
    assert!(
        out.contains("fold 2 (object-wise) test") && out.contains("/2)"),
        "{out}"
    );
    let preds = eval::predictions::Predictions::read(&run.join("predictions.json")).unwrap();
    let ds = cornell_data::GraspDataset::open(&data, &Default::default()).unwrap();
    assert_eq!(preds.images.len(), 2);
    for p in &preds.images {
        let s = ds.get(ds.find(&p.id).unwrap()).unwrap();
        assert!(
            s.files.image.ends_with(format!("{}_RGB.png", p.id)),
            "{}",
            p.id
        );
    }
    let (ok, out2, err) = eval(&[
        "score",
        "--dataset",
        d,
        "--predictions",
        run.join("predictions.json").to_str().unwrap(),
        "--fold",
        "2",
        "--split",
        "object",
    ]);
    assert!(ok, "{err}");
    assert_eq!(correct_count(&out), correct_count(&out2));
    assert!(out2.contains("/2)"), "{out2}");

    let batch = dir.path().join("batch.json");
    let (ok, _, err) = eval(&[
        "detect",
        "--checkpoint",
        r,
        "--images",
        d,
        "--predictions",
        batch.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let batch = eval::predictions::Predictions::read(&batch).unwrap();
    let mut ids: Vec<&str> = batch.images.iter().map(|i| i.id.as_str()).collect();
    ids.sort_unstable();
    let mut names: Vec<&str> = ds.samples().iter().map(|s| s.name.as_str()).collect();
    names.sort_unstable();
    assert_eq!(ids, names);
    // The whole set's predictions score against the dataset.
    let (ok, out3, err) = eval(&[
        "score",
        "--dataset",
        d,
        "--predictions",
        dir.path().join("batch.json").to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(out3.contains("/10)"), "{out3}");
}

/// `eval score ... | head -0`: SIGPIPE ends it quietly (no "failed printing to stdout"
/// panic); the pipe's read end is closed before it starts.
#[cfg(unix)]
#[test]
fn a_closed_stdout_ends_quietly() {
    use std::os::unix::process::ExitStatusExt;
    let dir = tempfile::tempdir().unwrap();
    let preds = dir.path().join("p.json");
    std::fs::write(
        &preds,
        r#"{"images": [{"id": "pcd0100", "grasps": [{"x": 320.5, "y": 240.0, "w": 60.0, "h": 20.0, "angle_deg": 35.0, "score": 0.97}]}]}"#,
    )
    .unwrap();
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_eval"))
        .args(["score", "--predictions", preds.to_str().unwrap()])
        .current_dir(root())
        .stdout(writer)
        .stderr(std::process::Stdio::piped())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(out.status.signal(), Some(13), "{:?} {stderr}", out.status);
}
