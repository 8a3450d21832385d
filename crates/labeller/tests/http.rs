//! The labelling service over real HTTP (ureq) on a copy of the embedded dataset: the page,
//! saves that reach the files on disk (read back by the dataset reader training uses), the
//! refusals (conflicting saves, malformed rectangles and bodies, paths out of the folder,
//! foreign hosts), model suggestions against `Detector::detect` and the predictions review
//! on predictions built to a known verdict.

mod common;

use std::path::Path;

use common::{agent, dataset_copy, get, put_json, start, start_plain, tiny_run};
use cornell_data::rect_file::read_rect_file;
use cornell_data::{DatasetFormat, GraspDataset, OpenOptions};
use grasp_geom::GraspRect;
use labeller::review::Review;
use labeller::store::previous_path;
use labeller::suggest::Suggester;
use labeller::{LabelOptions, LabelStore, Labeller};
use serde_json::{Value, json};

const CPOS: &str = "01/pcd0100cpos.txt";
const CNEG: &str = "01/pcd0100cneg.txt";

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap()
}

#[test]
fn the_page_and_the_dataset_are_served() {
    let dir = tempfile::tempdir().unwrap();
    let data = dataset_copy(dir.path());
    let s = start_plain(&data);
    let a = agent();
    let mut r = a.get(&s.url("/")).call().unwrap();
    assert_eq!(r.status(), 200);
    let csp = r
        .headers()
        .get("content-security-policy")
        .unwrap()
        .to_str()
        .unwrap();
    assert!(csp.contains("default-src 'self'"), "{csp}");
    let html = r.body_mut().read_to_string().unwrap();
    assert!(html.contains("r2grasp labeller") && html.contains("/app.js"));
    let r = a.get(&s.url("/app.js")).call().unwrap();
    assert!(
        r.headers()["content-type"]
            .to_str()
            .unwrap()
            .starts_with("text/javascript")
    );
    let (st, ds) = get(&a, &s.url("/api/dataset"));
    assert_eq!(st, 200);
    assert_eq!(ds["format"], "cornell");
    let images = ds["images"].as_array().unwrap();
    assert_eq!(images.len(), 40);
    assert_eq!(images[0]["name"], "pcd0100");
    assert_eq!(images[0]["file"], "01/pcd0100r.png");
    assert_eq!(
        (images[0]["width"].as_u64(), images[0]["height"].as_u64()),
        (Some(640), Some(480))
    );
    assert!(ds["suggestions"].is_null() && ds["review"].is_null());
    // The image itself, byte for byte.
    let mut r = a.get(&s.url("/files/01/pcd0100r.png")).call().unwrap();
    assert_eq!(r.headers()["content-type"], "image/png");
    assert_eq!(
        r.body_mut().read_to_vec().unwrap(),
        read(&data.join("01/pcd0100r.png"))
    );
}

#[test]
fn a_save_writes_the_label_files_atomically_and_keeps_the_previous_ones() {
    let dir = tempfile::tempdir().unwrap();
    let data = dataset_copy(dir.path());
    let (old_pos, old_neg) = (read(&data.join(CPOS)), read(&data.join(CNEG)));
    let s = start_plain(&data);
    let a = agent();
    let (st, loaded) = get(&a, &s.url("/api/labels/pcd0100"));
    assert_eq!(st, 200);
    // What the page shows is what the dataset reader reads.
    let ds = GraspDataset::open(&data, &OpenOptions::default()).unwrap();
    let truth = ds.get(ds.find("pcd0100").unwrap()).unwrap();
    let shown = loaded["grasps"].as_array().unwrap();
    assert_eq!(shown.len(), truth.positives.len() + truth.negatives.len());
    assert!((shown[0]["x"].as_f64().unwrap() - truth.positives[0].cx).abs() < 1e-9);
    assert_eq!(
        shown.last().unwrap()["positive"],
        truth.negatives.is_empty()
    );

    let body = json!({
        "version": loaded["version"],
        "grasps": [
            {"x": 320.0, "y": 240.0, "w": 60.0, "h": 20.0, "angle_deg": 35.0, "positive": true},
            {"x": 100.5, "y": 80.25, "w": 40.0, "h": 15.0, "angle_deg": -60.0, "positive": true},
            {"x": 500.0, "y": 400.0, "w": 30.0, "h": 12.0, "angle_deg": 0.0, "positive": false},
        ]
    });
    let (st, saved) = put_json(&a, &s.url("/api/labels/pcd0100"), &body.to_string());
    assert_eq!(st, 200, "{saved}");
    assert_ne!(saved["version"], loaded["version"]);
    // The files hold exactly those rectangles (Cornell's corner lines, 3 decimals) ...
    let pos = read_rect_file(&data.join(CPOS)).unwrap().rects;
    let neg = read_rect_file(&data.join(CNEG)).unwrap().rects;
    let want = [
        GraspRect::from_degrees(320.0, 240.0, 60.0, 20.0, 35.0).unwrap(),
        GraspRect::from_degrees(100.5, 80.25, 40.0, 15.0, -60.0).unwrap(),
    ];
    assert_eq!(pos.len(), 2);
    for (p, w) in pos.iter().zip(&want) {
        assert!(p.approx_eq(w, 2e-3), "{p:?} vs {w:?}");
    }
    assert!(
        neg.len() == 1
            && neg[0].approx_eq(
                &GraspRect::from_degrees(500.0, 400.0, 30.0, 12.0, 0.0).unwrap(),
                2e-3
            )
    );
    // ... the previous files are kept beside them, no temporary file is left, and the
    // dataset still opens for training.
    assert_eq!(read(&previous_path(&data.join(CPOS))), old_pos);
    assert_eq!(read(&previous_path(&data.join(CNEG))), old_neg);
    let stray: Vec<_> = std::fs::read_dir(data.join("01"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp"))
        .collect();
    assert!(stray.is_empty(), "{stray:?}");
    GraspDataset::open(&data, &OpenOptions::default()).unwrap();
    // Loading again gives the saved version.
    let (_, again) = get(&a, &s.url("/api/labels/pcd0100"));
    assert_eq!(again["version"], saved["version"]);
    assert_eq!(again["grasps"].as_array().unwrap().len(), 3);
}

#[test]
fn a_save_from_a_stale_version_is_refused_and_the_file_kept() {
    let dir = tempfile::tempdir().unwrap();
    let data = dataset_copy(dir.path());
    let s = start_plain(&data);
    let a = agent();
    let (_, first) = get(&a, &s.url("/api/labels/pcd0100"));
    let v0 = first["version"].as_str().unwrap().to_string();
    let grasp = |x: f64| json!({"x": x, "y": 200.0, "w": 50.0, "h": 20.0, "angle_deg": 10.0, "positive": true});
    // Two labellers loaded version v0; the first saves ...
    let (st, saved) = put_json(
        &a,
        &s.url("/api/labels/pcd0100"),
        &json!({"version": v0, "grasps": [grasp(300.0)]}).to_string(),
    );
    assert_eq!(st, 200);
    let after_first = read(&data.join(CPOS));
    // ... and the second, still at v0, is refused with the version on disk.
    let (st, refused) = put_json(
        &a,
        &s.url("/api/labels/pcd0100"),
        &json!({"version": v0, "grasps": [grasp(100.0)]}).to_string(),
    );
    assert_eq!(st, 409, "{refused}");
    assert_eq!(refused["current_version"], saved["version"]);
    assert!(
        refused["error"]
            .as_str()
            .unwrap()
            .contains("changed on disk"),
        "{refused}"
    );
    assert_eq!(read(&data.join(CPOS)), after_first);
    // An edit outside the service (an editor) is a change on disk too.
    std::fs::write(data.join(CPOS), b"1 1 \r\n9 1 \r\n9 5 \r\n1 5 \r\n").unwrap();
    let (st, _) = put_json(
        &a,
        &s.url("/api/labels/pcd0100"),
        &json!({"version": saved["version"], "grasps": [grasp(100.0)]}).to_string(),
    );
    assert_eq!(st, 409);
    assert_eq!(read(&data.join(CPOS)), b"1 1 \r\n9 1 \r\n9 5 \r\n1 5 \r\n");
}

#[test]
fn malformed_saves_are_refused_with_the_reason_and_nothing_written() {
    let dir = tempfile::tempdir().unwrap();
    let data = dataset_copy(dir.path());
    let before = (read(&data.join(CPOS)), read(&data.join(CNEG)));
    let s = start(
        Labeller {
            store: LabelStore::open(&data, DatasetFormat::AUTO).unwrap(),
            suggester: None,
            review: None,
        },
        LabelOptions {
            max_body_bytes: 4096,
            ..LabelOptions::default()
        },
    );
    let a = agent();
    let (_, loaded) = get(&a, &s.url("/api/labels/pcd0100"));
    let v = loaded["version"].as_str().unwrap();
    let one = |g: &str| format!(r#"{{"version": "{v}", "grasps": [{g}]}}"#);
    let cases: Vec<(String, u16, &str)> = vec![
        (
            one(r#"{"x": NaN, "y": 1, "w": 10, "h": 5, "angle_deg": 0, "positive": true}"#),
            422,
            "body",
        ),
        (
            one(r#"{"x": 1e999, "y": 1, "w": 10, "h": 5, "angle_deg": 0, "positive": true}"#),
            422,
            "body",
        ),
        (
            one(r#"{"x": 100, "y": 100, "w": 0, "h": 5, "angle_deg": 0, "positive": true}"#),
            422,
            "zero size",
        ),
        (
            one(r#"{"x": 100, "y": 100, "w": 10, "h": -5, "angle_deg": 0, "positive": true}"#),
            422,
            "rectangle 1",
        ),
        (
            one(r#"{"x": -5, "y": 100, "w": 10, "h": 5, "angle_deg": 0, "positive": true}"#),
            422,
            "off the 640x480 image",
        ),
        (
            one(r#"{"x": 100, "y": 481, "w": 10, "h": 5, "angle_deg": 0, "positive": false}"#),
            422,
            "off the",
        ),
        (
            one(r#"{"x": 100, "y": 100, "w": 9000, "h": 5, "angle_deg": 0, "positive": true}"#),
            422,
            "diagonal",
        ),
        (
            one(
                r#"{"x": 100, "y": 100, "w": 10, "h": 5, "angle_deg": 0, "positive": true, "extra": 1}"#,
            ),
            422,
            "unknown field",
        ),
        (
            one(r#"{"x": 100, "y": 100, "w": 10, "h": 5, "angle_deg": 0}"#),
            422,
            "positive",
        ),
        ("not json".to_string(), 422, "body"),
        (
            format!(
                r#"{{"version": "{v}", "grasps": [{}]}}"#,
                vec![
                    r#"{"x": 100, "y": 100, "w": 10, "h": 5, "angle_deg": 0, "positive": true}"#;
                    80
                ]
                .join(",")
            ),
            413,
            "",
        ),
    ];
    for (body, status, says) in &cases {
        let (st, e) = put_json(&a, &s.url("/api/labels/pcd0100"), body);
        assert_eq!(st, *status, "{body}: {e}");
        if !says.is_empty() {
            let msg = e["error"].as_str().unwrap_or_default();
            assert!(msg.contains(says), "{body}: {msg}");
        }
        assert_eq!(
            (read(&data.join(CPOS)), read(&data.join(CNEG))),
            before,
            "{body}"
        );
        assert!(!previous_path(&data.join(CPOS)).exists(), "{body}");
    }
    // A save that is not JSON by its type (a cross-site form) is refused too.
    let (st, _) = common::answer(
        a.put(&s.url("/api/labels/pcd0100"))
            .header("Content-Type", "text/plain")
            .send(
                one(r#"{"x": 100, "y": 100, "w": 10, "h": 5, "angle_deg": 0, "positive": true}"#)
                    .as_bytes(),
            ),
    );
    assert_eq!(st, 415);
    let (st, e) = put_json(
        &a,
        &s.url("/api/labels/pcd9999"),
        &one(r#"{"x": 100, "y": 100, "w": 10, "h": 5, "angle_deg": 0, "positive": true}"#),
    );
    assert_eq!(st, 404, "{e}");
    assert_eq!((read(&data.join(CPOS)), read(&data.join(CNEG))), before);
}

#[test]
fn paths_out_of_the_dataset_folder_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let data = dataset_copy(dir.path());
    std::fs::write(dir.path().join("secret.png"), b"not yours").unwrap();
    #[cfg(unix)]
    std::os::unix::fs::symlink(dir.path().join("secret.png"), data.join("leak.png")).unwrap();
    let s = start_plain(&data);
    let a = agent();
    for (path, status, says) in [
        ("/files/..%2Fsecret.png", 403, "`..`"),
        ("/files/01/..%2F..%2Fsecret.png", 403, "`..`"),
        ("/files/%2F%2Fetc%2Fpasswd", 403, "absolute"),
        ("/files/%2Fetc%2Fpasswd", 403, "absolute"),
        ("/files/01%5C..%5Csecret.png", 403, "backslash"),
        ("/files/01/pcd0100cpos.txt", 403, "not an image"),
        ("/files/01/pcd0999r.png", 404, "no file"),
    ] {
        let (st, e) = get(&a, &s.url(path));
        assert_eq!(st, status, "{path}: {e}");
        assert!(e["error"].as_str().unwrap().contains(says), "{path}: {e}");
    }
    // The raw `..` too, as a client that does not normalise paths sends it.
    let raw = raw_get(&s.addr(), "/files/../secret.png");
    assert!(
        raw.starts_with("HTTP/1.1 403") || raw.starts_with("HTTP/1.1 404"),
        "{raw}"
    );
    assert!(!raw.contains("not yours"));
    #[cfg(unix)]
    {
        let (st, e) = get(&a, &s.url("/files/leak.png"));
        assert_eq!(st, 403, "{e}");
        assert!(
            e["error"]
                .as_str()
                .unwrap()
                .contains("outside the dataset folder"),
            "{e}"
        );
    }
}

/// A GET sent byte for byte over TCP: the path exactly as written.
fn raw_get(addr: &str, path: &str) -> String {
    use std::io::{Read, Write};
    let mut c = std::net::TcpStream::connect(addr).unwrap();
    write!(
        c,
        "GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut out = String::new();
    c.read_to_string(&mut out).unwrap();
    out
}

#[cfg(unix)]
#[test]
fn label_files_that_are_symlinks_are_never_written_through() {
    let dir = tempfile::tempdir().unwrap();
    let data = dataset_copy(dir.path());
    // A label file linked out of the folder: the dataset is refused when opened, naming it.
    let outside = dir.path().join("elsewhere.txt");
    std::fs::rename(data.join("01/pcd0101cpos.txt"), &outside).unwrap();
    std::os::unix::fs::symlink(&outside, data.join("01/pcd0101cpos.txt")).unwrap();
    let e = LabelStore::open(&data, DatasetFormat::AUTO)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("pcd0101cpos.txt") && e.contains("outside the dataset folder"),
        "{e}"
    );
    // A label file linked inside the folder opens, but a save refuses to replace the link.
    std::fs::remove_file(data.join("01/pcd0101cpos.txt")).unwrap();
    std::fs::copy(&outside, data.join("01/copy.txt")).unwrap();
    std::os::unix::fs::symlink(data.join("01/copy.txt"), data.join("01/pcd0101cpos.txt")).unwrap();
    let s = start_plain(&data);
    let a = agent();
    let (_, loaded) = get(&a, &s.url("/api/labels/pcd0101"));
    let body = json!({"version": loaded["version"], "grasps": [{"x": 10.0, "y": 10.0, "w": 5.0, "h": 5.0, "angle_deg": 0.0, "positive": true}]});
    let (st, e) = put_json(&a, &s.url("/api/labels/pcd0101"), &body.to_string());
    assert_eq!(st, 403, "{e}");
    assert!(e["error"].as_str().unwrap().contains("symlink"), "{e}");
    assert_eq!(read(&data.join("01/copy.txt")), read(&outside));
}

#[test]
fn requests_for_another_host_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let data = dataset_copy(dir.path());
    let s = start_plain(&data);
    let a = agent();
    // A page of another site that rebinds its name to 127.0.0.1 sends its own Host.
    let (st, e) = common::answer(
        a.get(&s.url("/api/dataset"))
            .header("Host", "evil.example:8090")
            .call(),
    );
    assert_eq!(st, 403, "{e}");
    assert!(e["error"].as_str().unwrap().contains("evil.example"));
    let (st, _) = common::answer(
        a.get(&s.url("/api/dataset"))
            .header("Host", "localhost:8090")
            .call(),
    );
    assert_eq!(st, 200);
    // And the service will not listen beyond loopback unless told.
    let store = LabelStore::open(&data, DatasetFormat::AUTO).unwrap();
    let e = labeller::serve(
        Labeller {
            store,
            suggester: None,
            review: None,
        },
        LabelOptions {
            listen: "0.0.0.0:0".parse().unwrap(),
            ..LabelOptions::default()
        },
        |_| panic!("must not listen"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("--allow-remote"), "{e}");
}

#[test]
fn unlabelled_images_are_listed_and_their_first_save_creates_the_files() {
    let dir = tempfile::tempdir().unwrap();
    let data = dataset_copy(dir.path());
    std::fs::remove_file(data.join("01/pcd0102cpos.txt")).unwrap();
    std::fs::remove_file(data.join("01/pcd0102cneg.txt")).unwrap();
    let s = start_plain(&data);
    let a = agent();
    let (_, ds) = get(&a, &s.url("/api/dataset"));
    let entry = ds["images"]
        .as_array()
        .unwrap()
        .iter()
        .find(|i| i["name"] == "pcd0102")
        .unwrap()
        .clone();
    assert_eq!(entry["labelled"], false);
    let (st, loaded) = get(&a, &s.url("/api/labels/pcd0102"));
    assert_eq!(st, 200);
    assert_eq!(loaded["grasps"], json!([]));
    assert_eq!(loaded["version"], "-.-");
    let body = json!({"version": "-.-", "grasps": [{"x": 200.0, "y": 150.0, "w": 40.0, "h": 18.0, "angle_deg": 90.0, "positive": true}]});
    let (st, e) = put_json(&a, &s.url("/api/labels/pcd0102"), &body.to_string());
    assert_eq!(st, 200, "{e}");
    assert_eq!(
        read_rect_file(&data.join("01/pcd0102cpos.txt"))
            .unwrap()
            .rects
            .len(),
        1
    );
    assert_eq!(read(&data.join("01/pcd0102cneg.txt")), b"");
    GraspDataset::open(&data, &OpenOptions::default()).unwrap();
}

#[test]
fn jacquard_datasets_are_labelled_in_their_own_files() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("jq");
    cornell_data::synth::write_jacquard_dataset(
        &cornell_data::synth::SynthConfig {
            images: 3,
            ..Default::default()
        },
        320,
        &data,
    )
    .unwrap();
    let s = start_plain(&data);
    let a = agent();
    let (_, ds) = get(&a, &s.url("/api/dataset"));
    assert_eq!(ds["format"], "jacquard");
    let name = ds["images"][0]["name"].as_str().unwrap().to_string();
    let (_, loaded) = get(&a, &s.url(&format!("/api/labels/{name}")));
    let neg = json!({"version": loaded["version"], "grasps": [{"x": 100.0, "y": 100.0, "w": 30.0, "h": 10.0, "angle_deg": 20.0, "positive": false}]});
    let (st, e) = put_json(&a, &s.url(&format!("/api/labels/{name}")), &neg.to_string());
    assert_eq!(st, 422, "{e}");
    assert!(
        e["error"].as_str().unwrap().contains("no negative labels"),
        "{e}"
    );
    let pos = json!({"version": loaded["version"], "grasps": [{"x": 100.0, "y": 100.0, "w": 30.0, "h": 10.0, "angle_deg": 20.0, "positive": true}]});
    let (st, e) = put_json(&a, &s.url(&format!("/api/labels/{name}")), &pos.to_string());
    assert_eq!(st, 200, "{e}");
    let ds = GraspDataset::open(&data, &OpenOptions::default()).unwrap();
    let sample = ds.get(ds.find(&name).unwrap()).unwrap();
    assert_eq!(sample.positives.len(), 1);
    // A scene without its grasp file yet is listed unlabelled; its first save writes it.
    let second = sample.files.labels.clone();
    let other = ds
        .samples()
        .iter()
        .find(|s| s.name != name)
        .unwrap()
        .clone();
    std::fs::remove_file(&other.files.labels).unwrap();
    let s = start_plain(&data);
    let (_, listed) = get(&a, &s.url("/api/dataset"));
    let entry = listed["images"]
        .as_array()
        .unwrap()
        .iter()
        .find(|i| i["name"] == other.name.as_str())
        .unwrap()
        .clone();
    assert_eq!(entry["labelled"], false);
    let (_, loaded) = get(&a, &s.url(&format!("/api/labels/{}", other.name)));
    assert_eq!(loaded["grasps"], json!([]));
    let first = json!({"version": loaded["version"], "grasps": [{"x": 50.0, "y": 60.0, "w": 30.0, "h": 10.0, "angle_deg": -20.0, "positive": true}]});
    let (st, e) = put_json(
        &a,
        &s.url(&format!("/api/labels/{}", other.name)),
        &first.to_string(),
    );
    assert_eq!(st, 200, "{e}");
    assert!(other.files.labels.is_file() && second.is_file());
    GraspDataset::open(&data, &OpenOptions::default()).unwrap();
    assert!(sample.positives[0].approx_eq(
        &GraspRect::from_degrees(100.0, 100.0, 30.0, 10.0, 20.0).unwrap(),
        2e-3
    ));
}

#[test]
fn suggestions_are_the_detectors_grasps_judged_against_the_labels_and_the_review_sorts_worst_first()
{
    let dir = tempfile::tempdir().unwrap();
    let data = dataset_copy(dir.path());
    let run = tiny_run(dir.path());
    // Predictions of a known verdict: pcd0100's first label itself (correct), pcd0101's label
    // turned by 90 degrees (wrong angle), none for the others.
    let ds = GraspDataset::open(&data, &OpenOptions::default()).unwrap();
    let label = |name: &str| ds.get(ds.find(name).unwrap()).unwrap().positives[0];
    let (a0, a1) = (label("pcd0100"), label("pcd0101"));
    let turned =
        GraspRect::from_degrees(a1.cx, a1.cy, a1.w, a1.h, a1.angle.degrees() + 90.0).unwrap();
    let pred = |r: &GraspRect| json!({"x": r.cx, "y": r.cy, "w": r.w, "h": r.h, "angle_deg": r.angle.degrees(), "score": 0.9});
    let predictions = dir.path().join("predictions.json");
    std::fs::write(
        &predictions,
        json!({"images": [{"id": "pcd0100", "grasps": [pred(&a0)]}, {"id": "pcd0101", "grasps": [pred(&turned)]}]}).to_string(),
    )
    .unwrap();
    let s = start(
        Labeller {
            store: LabelStore::open(&data, DatasetFormat::AUTO).unwrap(),
            suggester: Some(Suggester::open(&run, 3, None).unwrap()),
            review: Some(Review::open(&predictions).unwrap()),
        },
        LabelOptions::default(),
    );
    let a = agent();
    let (st, sug) = get(&a, &s.url("/api/suggest/pcd0100"));
    assert_eq!(st, 200, "{sug}");
    // The same grasps as the Detector on the same image, best first.
    let detector = detector::Detector::load(&run, detector::Which::BestOrLast, None).unwrap();
    let rgb = image::open(data.join("01/pcd0100r.png")).unwrap().to_rgb8();
    let want = detector.detect(&rgb).unwrap();
    let got = sug["grasps"].as_array().unwrap();
    assert_eq!(got.len(), want.len().min(3));
    for (g, w) in got.iter().zip(&want) {
        assert!((g["x"].as_f64().unwrap() - w.rect.cx).abs() < 1e-9);
        assert!((g["score"].as_f64().unwrap() - w.score).abs() < 1e-6);
    }
    assert_eq!(
        sug["top1_correct"],
        got.first()
            .map_or(Value::Bool(false), |g| g["correct"].clone())
    );

    // The review: the image without predictions first (by name), then pcd0101 (wrong), and
    // pcd0100 (correct) last.
    let (st, rev) = get(&a, &s.url("/api/review"));
    assert_eq!(st, 200, "{rev}");
    let order: Vec<&str> = rev["images"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["name"].as_str().unwrap())
        .collect();
    assert_eq!(order.len(), 40);
    assert_eq!(order[0], "pcd0102");
    assert_eq!(&order[38..], ["pcd0101", "pcd0100"]);
    assert_eq!(rev["correct"], 1);
    assert_eq!(rev["images"][0]["missing"], "no predictions");
    assert_eq!(rev["images"][39]["correct_rank"], 1);
    // Labelling pcd0101 as the prediction says makes it correct at the next review.
    let (_, l) = get(&a, &s.url("/api/labels/pcd0101"));
    let body = json!({"version": l["version"], "grasps": [{"x": turned.cx, "y": turned.cy, "w": turned.w, "h": turned.h, "angle_deg": turned.angle.degrees(), "positive": true}]});
    assert_eq!(
        put_json(&a, &s.url("/api/labels/pcd0101"), &body.to_string()).0,
        200
    );
    let (_, rev) = get(&a, &s.url("/api/review"));
    assert_eq!(rev["correct"], 2);
}
