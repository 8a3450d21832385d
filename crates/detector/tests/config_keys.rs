//! `configs/README.md` lists every config key with its default; this test reads that table
//! and compares it with the defaults in code (`TrainConfig::default()`, whose `[model]`
//! values are `R2cnnConfig::new()`'s), so the document cannot drift from the code.

use std::collections::BTreeMap;
use std::path::Path;

use detector::config::TrainConfig;

/// Every leaf of the defaults as `dotted.key -> TOML value`.
fn flatten(prefix: &str, v: &toml::Value, out: &mut BTreeMap<String, String>) {
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&key, v, out);
            }
        }
        leaf => {
            out.insert(prefix.to_string(), leaf.to_string());
        }
    }
}

/// The `| `key` | `default` | meaning |` rows between the `keys:start` / `keys:end` markers.
fn documented() -> BTreeMap<String, String> {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/README.md"),
    )
    .unwrap();
    let start = text.find("<!-- keys:start -->").expect("keys:start marker");
    let end = text.find("<!-- keys:end -->").expect("keys:end marker");
    let mut rows = BTreeMap::new();
    for line in text[start..end].lines() {
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        // ["", "`key`", "`default`", "meaning", ""]
        if cells.len() < 4 || !cells[1].starts_with('`') {
            continue;
        }
        let key = cells[1].trim_matches('`').to_string();
        let default = cells[2].trim_matches('`').to_string();
        assert!(
            rows.insert(key.clone(), default).is_none(),
            "{key} is listed twice"
        );
    }
    rows
}

#[test]
fn configs_readme_lists_every_key_with_its_default() {
    let tree = toml::Value::try_from(TrainConfig::default()).unwrap();
    let mut code = BTreeMap::new();
    flatten("", &tree, &mut code);
    let doc = documented();
    let table: String = code
        .iter()
        .map(|(k, v)| format!("| `{k}` | `{v}` |\n"))
        .collect();
    for (k, v) in &code {
        match doc.get(k) {
            None => panic!(
                "configs/README.md does not list `{k}` (default {v}); the keys and defaults in code:\n{table}"
            ),
            Some(d) => assert_eq!(
                d, v,
                "configs/README.md gives `{k}` the default {d}, the code {v}"
            ),
        }
    }
    for k in doc.keys() {
        assert!(
            code.contains_key(k),
            "configs/README.md lists `{k}`, which the config does not have"
        );
    }
    // Every listed key is accepted by the strict overlay with its documented default.
    for (k, v) in &doc {
        TrainConfig::default()
            .set(&format!("{k}={v}"))
            .unwrap_or_else(|e| panic!("{e}"));
    }
}

/// Every file in `configs/` is a valid strict overlay (and passes validation), and
/// `configs/README.md`'s file table names each of them.
#[test]
fn every_config_file_loads_and_is_listed() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
    let readme = std::fs::read_to_string(dir.join("README.md")).unwrap();
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".toml"))
        .collect();
    names.sort();
    assert!(names.len() >= 8, "{names:?}");
    for name in &names {
        let cfg = TrainConfig::default()
            .overlay_file(&dir.join(name))
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        cfg.validate().unwrap_or_else(|e| panic!("{name}: {e}"));
        let listed = readme.contains(&format!("`{name}`"))
            || (name.starts_with("table1-") && readme.contains("`table1-a8-nms-off.toml` …"));
        assert!(listed, "configs/README.md does not list {name}");
    }
    let jacquard = TrainConfig::default()
        .overlay_file(&dir.join("jacquard.toml"))
        .unwrap();
    assert_eq!(
        (
            jacquard.data.format,
            jacquard.data.crop,
            jacquard.data.pad,
            jacquard.data.max_shift
        ),
        (
            "jacquard".parse::<cornell_data::DatasetFormat>().unwrap(),
            1024,
            160,
            160
        )
    );
}
