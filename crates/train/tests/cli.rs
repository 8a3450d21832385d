//! The `train` binary: a smoke run from the command line and its one-line errors.

mod common;

use common::train;

#[test]
fn smoke_run_from_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = out.to_str().unwrap();
    let (ok, stdout, stderr) = train(&[
        "--config",
        "configs/ci-smoke.toml",
        "--fold",
        "2",
        "--split",
        "object",
        "--set",
        "run.max_steps=2",
        "--out",
        o,
    ]);
    assert!(ok, "{stderr}");
    assert!(stdout.contains("fold 2 (object-wise)"), "{stdout}");
    assert!(stdout.contains(&format!("run directory: {o}")), "{stdout}");
    // Plain log lines (stdout is not a terminal here).
    assert!(stdout.contains("epoch 1/2 step 1/4 loss"), "{stdout}");
    assert!(out.join("last.ckpt").exists() && out.join("config.toml").exists());
    // The finished run's pictures: what `eval plot` and `eval run --gallery` write.
    for name in ["curves.png", "gallery.png"] {
        let path = out.join(name);
        assert!(
            stdout.contains(&format!("wrote {}", path.display())),
            "{stdout}"
        );
        let img = image::open(&path).unwrap();
        assert!(img.width() > 100 && img.height() > 100, "{name}");
    }
    // Resuming a run that already reached its step cap does no further step.
    let (ok, stdout, stderr) = train(&["--resume", "--out", o]);
    assert!(ok, "{stderr}");
    assert!(
        stdout.contains("resuming") && !stdout.contains("step 3/4"),
        "{stdout}"
    );
    let c = detector::checkpoint::Checkpoint::read(&out.join("last.ckpt")).unwrap();
    assert_eq!(c.progress.global_step, 2);
    // A resumed run keeps its own config: each config option is refused, not silently dropped.
    for extra in [
        &["--set", "optim.epochs=3"][..],
        &["--config", "configs/ci-smoke.toml"],
        &["--dataset", "elsewhere"],
        &["--fold", "1"],
    ] {
        let (ok, _, err) = train(&[&["--resume", "--out", o][..], extra].concat());
        assert!(
            !ok && err.contains("drop the other config options"),
            "{extra:?}: {err}"
        );
    }
}

#[test]
fn config_errors_are_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[optim]\nlearnin_rate = 0.1\n").unwrap();
    let (ok, _, err) = train(&["--config", bad.to_str().unwrap()]);
    assert!(!ok);
    assert_eq!(
        err.trim_end(),
        format!(
            "error: {}: unknown config key `optim.learnin_rate`",
            bad.display()
        )
    );
    let (ok, _, err) = train(&["--fold", "6"]);
    assert!(
        !ok && err.contains("data.fold 6 is out of range: folds are numbered 1 to 5"),
        "{err}"
    );
    let (ok, _, err) = train(&["--set", "optim.epochs=many"]);
    assert!(
        !ok && err.contains("`optim.epochs` expects an integer, got a string"),
        "{err}"
    );
    let (ok, _, err) = train(&["--resume"]);
    assert!(!ok && err.contains("--resume needs --out"), "{err}");
    let (ok, _, err) = train(&[
        "--device",
        "abacus",
        "--out",
        dir.path().join("x").to_str().unwrap(),
    ]);
    assert!(
        !ok && err
            .contains("unknown device `abacus`: expected one of flex, ndarray, tch, cuda, wgpu"),
        "{err}"
    );
    // A known backend this build lacks is named as such (the default build has flex only).
    if !r2cnn_ops::backend::BackendKind::Cuda.compiled_in() {
        let (ok, _, err) = train(&[
            "--device",
            "cuda",
            "--out",
            dir.path().join("y").to_str().unwrap(),
        ]);
        assert!(
            !ok && err.contains("device `cuda` is not compiled in: this build has flex"),
            "{err}"
        );
        // Refused before the run directory is made.
        assert!(!dir.path().join("y").exists());
    }
    // A device name's own index and --devices are not both given.
    let (ok, _, err) = train(&[
        "--devices",
        "0,1",
        "--set",
        "run.device=\"cuda:1\"",
        "--out",
        dir.path().join("z").to_str().unwrap(),
    ]);
    assert!(
        !ok && err.contains(
            "device `cuda:1` names its index and run.devices says [0, 1]: give the index once"
        ),
        "{err}"
    );
}
