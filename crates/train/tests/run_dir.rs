//! Faults a lab meets, tried for real with the `train` binary: re-typing last week's command
//! on a finished run, two trainings on one directory, a run killed mid-step, a disk that fills
//! up, a disk remounted read-only, a metrics log cut mid-line. Nothing is lost in any of them.
//!
//! The disk test mounts a small tmpfs (root, as in CI); where mounting is not permitted it is
//! reported `ignored` with mount's answer, and under `CI=true` it fails (the test-support
//! harness).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use detector::checkpoint::Checkpoint;
use detector::network::checkpoint_weights;
use test_support::{Outcome, Skip};

test_support::harness!(
    a_finished_run_is_never_replaced_and_restart_moves_it_aside,
    one_writer_per_directory_readers_welcome_and_a_killed_run_resumes,
    a_metrics_log_cut_mid_line_is_repaired_on_resume,
    a_full_disk_and_a_read_only_disk_stop_the_run_and_lose_nothing,
);

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// `train --config configs/ci-smoke.toml` with `sets` (`--set` each) and `args`.
fn train_cmd(sets: &[&str], args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_train"));
    c.current_dir(root());
    if !args.contains(&"--resume") {
        c.args([
            "--config",
            "configs/ci-smoke.toml",
            "--set",
            "run.validate_every=0",
        ]);
        for s in sets {
            c.args(["--set", s]);
        }
    }
    c.args(args);
    c
}

fn train(sets: &[&str], args: &[&str]) -> (bool, String) {
    let out = train_cmd(sets, args).output().unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.success(), text)
}

fn bytes(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn a_finished_run_is_never_replaced_and_restart_moves_it_aside() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let d = dir.to_str().unwrap();
    let (ok, out) = train(&["run.max_steps=2"], &["--out", d]);
    assert!(ok, "{out}");
    let (last, metrics) = (
        bytes(&dir.join("last.ckpt")),
        bytes(&dir.join("metrics.jsonl")),
    );
    // The same command again: refused, naming the directory and both ways on; nothing changed.
    let (ok, out) = train(&["run.max_steps=2"], &["--out", d]);
    assert!(!ok, "{out}");
    assert!(
        out.contains(&format!(
            "{d} already holds a run (config.toml, metrics.jsonl, last.ckpt"
        )) && out.contains("--resume")
            && out.contains("--restart")
            && out.contains("run.old-1"),
        "{out}"
    );
    assert_eq!(bytes(&dir.join("last.ckpt")), last);
    assert_eq!(bytes(&dir.join("metrics.jsonl")), metrics);
    // --restart: the old run moves to run.old-1, byte for byte; a new one starts in run.
    let (ok, out) = train(&["run.max_steps=1"], &["--out", d, "--restart"]);
    assert!(ok && out.contains("moved the previous run"), "{out}");
    let old = tmp.path().join("run.old-1");
    assert_eq!(bytes(&old.join("last.ckpt")), last);
    assert_eq!(bytes(&old.join("metrics.jsonl")), metrics);
    assert_eq!(
        Checkpoint::read(&dir.join("last.ckpt"))
            .unwrap()
            .progress
            .global_step,
        1
    );
    // --resume and --restart together make no sense.
    let (ok, out) = train(&[], &["--out", d, "--resume", "--restart"]);
    assert!(!ok && out.contains("cannot be used with"), "{out}");
}

/// Waits until `dir/last.ckpt` records at least `steps` steps (or panics after a minute).
fn wait_for_checkpoint(dir: &Path, steps: usize, child: &mut Child) {
    let t = Instant::now();
    loop {
        if let Ok(ck) = Checkpoint::read(&dir.join("last.ckpt"))
            && ck.progress.global_step >= steps
        {
            return;
        }
        if let Ok(Some(status)) = child.try_wait() {
            panic!("the training ended ({status}) before step {steps}");
        }
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "no checkpoint after a minute"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// One run of `steps` steps with a checkpoint at every step, from start to end in `dir`.
fn reference_weights(steps: usize) -> Vec<f32> {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("reference");
    let (ok, out) = train(
        &[&format!("run.max_steps={steps}"), "run.checkpoint_every=1"],
        &["--out", dir.to_str().unwrap()],
    );
    assert!(ok, "{out}");
    checkpoint_weights(&dir.join("last.ckpt")).unwrap().0
}

fn one_writer_per_directory_readers_welcome_and_a_killed_run_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let d = dir.to_str().unwrap();
    let sets = ["run.max_steps=16", "run.checkpoint_every=1"];
    let mut first = train_cmd(&sets, &["--out", d])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_for_checkpoint(&dir, 1, &mut first);
    // A second writer (resume or restart alike) is refused, naming the first one's PID.
    for extra in [&["--resume"][..], &["--restart"]] {
        let (ok, out) = train(&sets, &[&["--out", d][..], extra].concat());
        assert!(!ok, "{out}");
        assert!(
            out.contains(&format!("{d} is in use by PID {} (started ", first.id())),
            "{extra:?}: {out}"
        );
    }
    // A reader works meanwhile (the inference library, as `eval run` / `detect` use it),
    // on a whole checkpoint: each is replaced by an atomic rename.
    let image =
        cornell_data::load_rgb(&cornell_data::embedded_dataset_dir().join("01/pcd0100r.png"))
            .unwrap();
    for _ in 0..3 {
        let det = detector::Detector::load(&dir, detector::Which::Last, None).unwrap();
        assert!(det.detect(&image).is_ok());
    }
    // SIGKILL: the kernel drops the lock with the process; --resume takes over at once.
    first.kill().unwrap();
    first.wait().unwrap();
    let (ok, out) = train(&[], &["--out", d, "--resume"]);
    assert!(ok && out.contains("resuming"), "{out}");
    assert_eq!(
        checkpoint_weights(&dir.join("last.ckpt")).unwrap().0,
        reference_weights(16),
        "the killed and resumed run ends with the uninterrupted run's weights"
    );
}

fn a_metrics_log_cut_mid_line_is_repaired_on_resume() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let d = dir.to_str().unwrap();
    let (ok, out) = train(
        &["run.max_steps=3", "run.checkpoint_every=1"],
        &["--out", d],
    );
    assert!(ok, "{out}");
    let metrics = dir.join("metrics.jsonl");
    let whole = std::fs::read_to_string(&metrics).unwrap();
    // A record cut by a kill or a full disk, without its newline.
    std::fs::write(&metrics, format!("{whole}{{\"kind\":\"step\",\"glob")).unwrap();
    let (ok, out) = train(&[], &["--out", d, "--resume"]);
    assert!(ok, "{out}");
    let repaired = std::fs::read_to_string(&metrics).unwrap();
    assert_eq!(
        repaired, whole,
        "the cut record is dropped, every whole one kept"
    );
    for l in repaired.lines() {
        serde_json::from_str::<serde_json::Value>(l).unwrap_or_else(|e| panic!("{l}: {e}"));
    }
}

/// A tmpfs of `size` mounted at `at`, unmounted when dropped.
struct Tmpfs(PathBuf);

impl Tmpfs {
    /// The mounted tmpfs, or a [`Skip`] with mount's answer (it needs root).
    fn mount(at: &Path, size: &str) -> Result<Tmpfs, Skip> {
        std::fs::create_dir_all(at).unwrap();
        let out = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(at)
            .output();
        match out {
            Ok(o) if o.status.success() => Ok(Tmpfs(at.to_path_buf())),
            Ok(o) => Err(Skip::new(format!(
                "cannot mount a tmpfs here (needs root), so no disk-full test: mount said {:?}",
                String::from_utf8_lossy(&o.stderr).trim()
            ))),
            Err(e) => Err(Skip::new(format!(
                "cannot mount a tmpfs here (needs root), so no disk-full test: mount: {e}"
            ))),
        }
    }

    fn remount(&self, options: &str) {
        let s = Command::new("mount")
            .args(["-o", &format!("remount,{options}")])
            .arg(&self.0)
            .status()
            .unwrap();
        assert!(s.success(), "remount {options}");
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.0).status();
    }
}

fn a_full_disk_and_a_read_only_disk_stop_the_run_and_lose_nothing() -> Outcome {
    let tmp = tempfile::tempdir().unwrap();
    let disk = Tmpfs::mount(&tmp.path().join("disk"), "64m")?;
    let steps = 8;
    let sets = [
        &format!("run.max_steps={steps}")[..],
        "run.checkpoint_every=1",
    ];
    let reference = reference_weights(steps);

    // Full: 64 MiB hold two checkpoints of the smoke network (27 MB each) but not a third,
    // so the third save runs out of space.
    let dir = disk.0.join("full");
    let d = dir.to_str().unwrap();
    let (ok, out) = train(&sets, &["--out", d]);
    assert!(!ok, "{out}");
    assert!(
        out.contains("No space left on device") && out.contains(d),
        "the error names the file and the cause: {out}"
    );
    assert_eq!(out.matches("No space left").count(), 1, "said once: {out}");
    let good = Checkpoint::read(&dir.join("last.ckpt")).expect("the last good checkpoint");
    assert!(good.progress.global_step >= 1 && good.progress.global_step < steps);
    let temporary: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp"))
        .collect();
    assert!(
        temporary.is_empty(),
        "no half-written file left: {temporary:?}"
    );
    eprintln!(
        "full disk: {}",
        out.trim().lines().last().unwrap_or_default()
    );
    checkpoint_weights(&dir.join("last.ckpt")).expect("and it loads");
    // Space freed (the disk grown): --resume continues exactly.
    disk.remount("size=256m");
    let (ok, out) = train(&[], &["--out", d, "--resume"]);
    assert!(ok, "{out}");
    assert_eq!(
        checkpoint_weights(&dir.join("last.ckpt")).unwrap().0,
        reference
    );

    // Read-only mid-run: the run stops at its next write, naming it; after the disk is
    // writable again --resume continues exactly.
    let dir = disk.0.join("ro");
    let d = dir.to_str().unwrap();
    let mut child = train_cmd(&sets, &["--out", d])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for_checkpoint(&dir, 2, &mut child);
    disk.remount("ro");
    let out = child.wait_with_output().unwrap();
    disk.remount("rw");
    let err = String::from_utf8_lossy(&out.stderr);
    // Six steps of margin after the remount: the run cannot have finished first.
    assert!(
        !out.status.success(),
        "the run went on on a read-only disk: {err}"
    );
    assert!(
        err.contains("Read-only file system") && err.contains(d),
        "the error names the file and the cause: {err}"
    );
    Checkpoint::read(&dir.join("last.ckpt")).expect("the last good checkpoint");
    eprintln!("read-only disk: {}", err.trim());
    let (ok, out) = train(&[], &["--out", d, "--resume"]);
    assert!(ok, "{out}");
    assert_eq!(
        checkpoint_weights(&dir.join("last.ckpt")).unwrap().0,
        reference
    );
    Ok(())
}
