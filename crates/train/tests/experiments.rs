//! `train crossval` and `train table1` end to end on the embedded data: folds trained into one
//! shared folder, the reports merged from whatever finished, and the tiny Table 1 reproduction
//! CI runs through `scripts/reproduce-table1 --tiny`.

mod common;

use common::train;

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
    let (ok, stdout, err) = train(&args);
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
    let (ok, stdout2, err) = train(&args);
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
    let (ok, stdout3, err) = train(&["crossval", "--report", "--out", out.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert_eq!(table(&stdout), table(&stdout3));
    assert_eq!(std::fs::read(out.join("fold-1/last.ckpt")).unwrap(), ckpt);
    // A fold of another split in the folder is refused, naming its config.
    let cfg = std::fs::read_to_string(out.join("fold-2/config.toml")).unwrap();
    let moved = cfg.replace("split = \"image\"", "split = \"object\"");
    assert_ne!(cfg, moved, "the stored config names its split");
    std::fs::write(out.join("fold-2/config.toml"), moved).unwrap();
    let (ok, _, err) = train(&["crossval", "--report", "--out", out.to_str().unwrap()]);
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
        let (ok, stdout, err) = train(&args);
        assert!(ok, "{sel:?}: {err}");
        stdout
    };
    job(&["--anchors", "a8", "--splits", "image", "--folds", "1"]);
    let second = job(&["--anchors", "a4", "--splits", "object", "--folds", "2,3"]);
    // The second job's table has the first job's fold too.
    assert!(second.contains("3 of 20 trainings finished"), "{second}");
    // A fold that started and has not finished (a job still training, or killed).
    std::fs::create_dir_all(out.join("a8-object/fold-4")).unwrap();

    let (ok, report, err) = train(&["table1", "--report", "--out", o]);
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
    let (ok, again, _) = train(&["table1", "--report", "--out", o]);
    assert!(ok);
    assert_eq!(again, report);
    // --report trains nothing, so training flags are refused with it.
    let (ok, _, err) = train(&["table1", "--report", "--tiny", "--out", o]);
    assert!(!ok && err.contains("cannot be used with"), "{err}");
}

/// The whole Table 1 path (both anchor settings x NMS off/on x both splits x five folds) on
/// the embedded data: what `scripts/reproduce-table1 --tiny` runs.
#[test]
fn tiny_table1_reproduction() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t1");
    let (ok, stdout, err) = train(&["table1", "--tiny", "--out", out.to_str().unwrap()]);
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
