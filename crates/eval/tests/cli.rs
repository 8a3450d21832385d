//! The `eval` binary end to end on the embedded data: score (with the protocols report),
//! run, detect, gallery, plot, crossval and the tiny Table 1 reproduction.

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

#[test]
fn crossval_trains_each_fold_and_reports_mean_and_std() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cv");
    let args = [
        "crossval",
        "--split",
        "image",
        "--config",
        "configs/ci-smoke.toml",
        "--set",
        "run.max_steps=1",
        "--folds",
        "1,2",
        "--out",
        out.to_str().unwrap(),
    ];
    let (ok, stdout, err) = eval(&args);
    assert!(ok, "{err}");
    assert!(stdout.contains("| **mean ± std** |"), "{stdout}");
    let cv: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("crossval.json")).unwrap()).unwrap();
    assert_eq!(cv["folds"].as_array().unwrap().len(), 2);
    assert!(
        out.join("fold-1/last.ckpt").is_file() && out.join("fold-2/predictions.json").is_file()
    );
    // Run again: the folds are complete, so nothing trains and the numbers are the same.
    let ckpt = std::fs::read(out.join("fold-1/last.ckpt")).unwrap();
    let (ok, stdout2, err) = eval(&args);
    assert!(ok, "{err}");
    assert_eq!(std::fs::read(out.join("fold-1/last.ckpt")).unwrap(), ckpt);
    let table = |s: &str| {
        s[s.find("| fold").unwrap()..]
            .lines()
            .filter(|l| l.starts_with('|'))
            .map(|l| l.split('|').take(4).collect::<Vec<_>>().join("|"))
            .collect::<Vec<_>>()
    };
    assert_eq!(table(&stdout), table(&stdout2));
    assert!(stdout.contains("2 of 5 folds finished"), "{stdout}");
    assert!(
        stdout.contains("| 3 | missing (not started) |")
            && stdout.contains("Missing folds: 3 (not started), 4 (not started), 5 (not started)."),
        "{stdout}"
    );

    // --report trains nothing and merges what is there: the same table.
    let (ok, stdout3, err) = eval(&["crossval", "--report", "--out", out.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert_eq!(table(&stdout), table(&stdout3));
    assert_eq!(std::fs::read(out.join("fold-1/last.ckpt")).unwrap(), ckpt);
    // A fold of another split in the folder is refused, naming its config.
    let cfg = std::fs::read_to_string(out.join("fold-2/config.toml")).unwrap();
    let moved = cfg.replace("split = \"image\"", "split = \"object\"");
    assert_ne!(cfg, moved, "the stored config names its split");
    std::fs::write(out.join("fold-2/config.toml"), moved).unwrap();
    let (ok, _, err) = eval(&["crossval", "--report", "--out", out.to_str().unwrap()]);
    assert!(!ok);
    assert!(
        err.contains("fold-2/config.toml: another config than fold 1's")
            || err.contains("fold-2/config.toml: a object-wise run, not image-wise"),
        "{err}"
    );
}

/// Table 1 as independent jobs into one shared folder (what the README's Slurm array does):
/// each invocation trains its (anchors, split, folds) selection, and the table is merged from
/// every finished fold, with the missing ones listed; `--report` merges without training.
#[test]
fn table1_jobs_share_one_folder_and_the_report_merges_them() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("shared");
    let o = out.to_str().unwrap();
    let job = |sel: &[&str]| {
        let mut args = vec!["table1", "--tiny", "--out", o];
        args.extend_from_slice(sel);
        let (ok, stdout, err) = eval(&args);
        assert!(ok, "{sel:?}: {err}");
        stdout
    };
    job(&["--anchors", "a8", "--splits", "image", "--folds", "1"]);
    let second = job(&["--anchors", "a4", "--splits", "object", "--folds", "2,3"]);
    // The second job's table has the first job's fold too.
    assert!(second.contains("3 of 20 trainings finished"), "{second}");
    // A fold that started and has not finished (a job still training, or killed).
    std::fs::create_dir_all(out.join("a8-object/fold-4")).unwrap();

    let (ok, report, err) = eval(&["table1", "--report", "--out", o]);
    assert!(ok, "{err}");
    assert!(report.contains("3 of 20 trainings finished"), "{report}");
    let row = |prefix: &str| {
        report
            .lines()
            .find(|l| l.starts_with(prefix))
            .unwrap_or_else(|| panic!("no row {prefix}: {report}"))
            .split('|')
            .map(str::trim)
            .collect::<Vec<_>>()
    };
    // | anchors | nms | image ours | image paper | object ours | object paper |
    let a8_off = row("| (8,16,32) | No |");
    assert!(a8_off[3].ends_with("(1/5 folds)"), "{a8_off:?}");
    assert_eq!(a8_off[5], "—");
    let a4_on = row("|  | Yes | — | 94.8 |");
    assert!(a4_on[5].ends_with("(2/5 folds)"), "{a4_on:?}");
    assert!(
        report.contains("- `a8-object`: 1 (not started), 2 (not started), 3 (not started), 4 (started, not finished), 5 (not started)"),
        "{report}"
    );
    assert!(
        report.contains("- `a4-object`: 1 (not started), 4 (not started), 5 (not started)"),
        "{report}"
    );
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("table1.json")).unwrap()).unwrap();
    assert_eq!(t["embedded_data"], true);
    let folds_of = |anchors: &str, nms: bool, split: &str| {
        t["cells"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["anchors"] == anchors && c["nms"] == nms && c["split"] == split)
            .unwrap()["result"]["folds"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f["fold"].as_u64().unwrap())
            .collect::<Vec<_>>()
    };
    assert_eq!(folds_of("(8,16,32)", false, "image"), [1]);
    assert_eq!(folds_of("(4,8,16,32)", true, "object"), [2, 3]);
    assert!(folds_of("(4,8,16,32)", true, "image").is_empty());
    // --report again: nothing changed, the same table.
    let (ok, again, _) = eval(&["table1", "--report", "--out", o]);
    assert!(ok);
    assert_eq!(again, report);
    // --report trains nothing, so training flags are refused with it.
    let (ok, _, err) = eval(&["table1", "--report", "--tiny", "--out", o]);
    assert!(!ok && err.contains("cannot be used with"), "{err}");
}

/// The whole Table 1 path (both anchor settings x NMS off/on x both splits x five folds) on
/// the embedded data: what `scripts/reproduce-table1 --tiny` runs.
#[test]
fn tiny_table1_reproduction() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t1");
    let (ok, stdout, err) = eval(&["table1", "--tiny", "--out", out.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(
        stdout.contains("| Anchor scale | Inclined NMS | Image-wise (ours) | Image-wise (paper) |"),
        "{stdout}"
    );
    assert!(stdout.contains("| (4,8,16,32) | No |"), "{stdout}");
    assert!(
        stdout.contains("| 94.8 |") && stdout.contains("| 95.6 |"),
        "{stdout}"
    );
    assert!(
        stdout.contains("Protocol: paper: top-1 grasp, angle < 30°"),
        "{stdout}"
    );
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("table1.json")).unwrap()).unwrap();
    let cells = t["cells"].as_array().unwrap();
    assert_eq!(cells.len(), 8);
    for c in cells {
        assert_eq!(c["result"]["folds"].as_array().unwrap().len(), 5);
    }
    // One network per (anchors, split, fold), evaluated with NMS off and on.
    for tag in ["a4-image", "a4-object", "a8-image", "a8-object"] {
        for f in 1..=5 {
            let d = out.join(format!("{tag}/fold-{f}"));
            assert!(
                d.join("predictions-nms-off.json").is_file(),
                "{}",
                d.display()
            );
            assert!(
                d.join("predictions-nms-on.json").is_file(),
                "{}",
                d.display()
            );
        }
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
