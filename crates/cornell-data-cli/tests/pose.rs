//! `cornell-data pose` end to end on a synthetic Cornell dataset (its depth images are the
//! generator's): every labelled rectangle comes out in metres, checked against the pinhole
//! model's closed form — with `fx = fy` and no distortion, two points back-projected at one
//! depth `z` that are `d` pixels apart are `d·z/fx` metres apart, so the opening width is
//! `w·z/fx` and the jaw size `h·z/fx` exactly — and a camera of another size is refused.

use std::path::Path;
use std::process::Command;

use cornell_data::synth::{SynthConfig, write_dataset};

const FX: f64 = 600.0;

fn pose(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_cornell-data"))
        .arg("pose")
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

fn camera(dir: &Path, width: u32) -> String {
    let path = dir.join(format!("cam{width}.toml"));
    std::fs::write(
        &path,
        format!(
            "fx = {FX}\nfy = {FX}\ncx = 319.5\ncy = 239.5\nwidth = {width}\nheight = 480\ndepth_unit = 1.0\n"
        ),
    )
    .unwrap();
    path.display().to_string()
}

#[test]
fn labels_come_out_in_metres() {
    let t = tempfile::tempdir().unwrap();
    let ds = t.path().join("ds");
    write_dataset(
        &SynthConfig {
            images: 3,
            seed: 2,
            poses_per_object: 1,
        },
        &ds,
    )
    .unwrap();
    let gripper = t.path().join("gripper.toml");
    std::fs::write(
        &gripper,
        "max_opening = 0.07\njaw_width = 0.02\nfinger_depth = 0.04\n",
    )
    .unwrap();
    let cam = camera(t.path(), 640);
    let (ok, out, err) = pose(&[
        "--dataset",
        ds.to_str().unwrap(),
        "--camera",
        &cam,
        "--gripper",
        gripper.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let json: serde_json::Value = serde_json::from_str(&out).unwrap();
    let images = json["images"].as_array().unwrap();
    assert_eq!(images.len(), 3);
    let (mut posed, mut fitting, mut too_wide) = (0, 0, 0);
    for image in images {
        for g in image["grasps"].as_array().unwrap() {
            let Some(width) = g["width_m"].as_f64() else {
                assert!(g["no_pose"].is_string(), "{g}");
                continue;
            };
            posed += 1;
            let z = g["depth_m"].as_f64().unwrap();
            let (w, h) = (g["w"].as_f64().unwrap(), g["h"].as_f64().unwrap());
            assert!((width - w * z / FX).abs() < 1e-9, "{g}");
            assert!(
                (g["jaw_m"].as_f64().unwrap() - h * z / FX).abs() < 1e-9,
                "{g}"
            );
            let p = g["pose"]["position_m"].as_array().unwrap();
            assert!((p[2].as_f64().unwrap() - z).abs() < 1e-12, "{g}");
            let q: Vec<f64> = g["pose"]["quaternion_xyzw"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            assert!(
                (q.iter().map(|v| v * v).sum::<f64>() - 1.0).abs() < 1e-12,
                "{q:?}"
            );
            match g["fits_gripper"].as_bool().unwrap() {
                true => {
                    fitting += 1;
                    assert!(width <= 0.07);
                }
                false => {
                    too_wide += 1;
                    assert!(width > 0.07);
                }
            }
        }
    }
    assert!(posed > 10, "{posed} grasps posed");
    // The synthetic table is 0.68–0.74 m away: at fx = 600 a 7 cm opening is about 60 px,
    // and the generator labels openings on both sides of it (5.4 to 8.6 cm in these scenes).
    assert!(
        fitting > 0 && too_wide > 0,
        "{fitting} fit, {too_wide} too wide"
    );

    // A camera calibrated at another size: refused, naming both sizes and the image.
    let other = camera(t.path(), 1280);
    let (ok, _, err) = pose(&["--dataset", ds.to_str().unwrap(), "--camera", &other]);
    assert!(!ok);
    assert!(
        err.contains(
            "pcd0100r.png: the image is 640x480 but the camera was calibrated at 1280x480"
        ),
        "{err}"
    );
}

/// Without `--camera`, `pose` reads the dataset's own `camera.toml` (what `synth` writes): the
/// embedded data's labels come out as with the camera named; a dataset without one is refused
/// saying what to give.
#[test]
fn the_datasets_own_camera_is_the_default() {
    let embedded = cornell_data::embedded_dataset_dir();
    let d = embedded.to_str().unwrap();
    let cam = embedded.join("camera.toml");
    let (ok, named, err) = pose(&[
        "--dataset",
        d,
        "--camera",
        cam.to_str().unwrap(),
        "--id",
        "pcd0100",
    ]);
    assert!(ok, "{err}");
    let (ok, default, err) = pose(&["--dataset", d, "--id", "pcd0100"]);
    assert!(ok, "{err}");
    let strip = |s: &str| {
        let mut v: serde_json::Value = serde_json::from_str(s).unwrap();
        v.as_object_mut().unwrap().remove("camera");
        v
    };
    assert_eq!(strip(&default), strip(&named));
    assert!(
        strip(&default)["images"][0]["grasps"][0]["width_m"]
            .as_f64()
            .unwrap()
            > 0.0
    );
    let t = tempfile::tempdir().unwrap();
    let bare = t.path().join("bare");
    write_dataset(
        &SynthConfig {
            images: 1,
            seed: 0,
            poses_per_object: 1,
        },
        &bare,
    )
    .unwrap();
    std::fs::remove_file(bare.join("camera.toml")).unwrap();
    let (ok, _, err) = pose(&["--dataset", bare.to_str().unwrap()]);
    assert!(
        !ok && err.contains("has no camera.toml: give the camera with --camera FILE"),
        "{err}"
    );
}
