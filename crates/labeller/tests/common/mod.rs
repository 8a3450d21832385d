//! What the labeller's tests share: a copy of the embedded dataset, the service on a loopback
//! port of its own runtime, a real HTTP client, and the tiny trained run whose grasps the page
//! suggests.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::time::Duration;

use labeller::{LabelOptions, LabelStore, Labeller, router};
use serde_json::Value;

/// The repository's root.
pub fn root() -> PathBuf {
    test_support::workspace_root()
}

/// A copy of data/cornell-synth (40 images, release layout) in `dir/data`.
pub fn dataset_copy(dir: &Path) -> PathBuf {
    let out = dir.join("data");
    test_support::copy_dir(&root().join("data/cornell-synth"), &out).unwrap();
    out
}

/// A labelling service on a free loopback port, stopped when dropped.
pub struct Running {
    /// `http://127.0.0.1:PORT`.
    pub base: String,
    _rt: tokio::runtime::Runtime,
}

impl Running {
    /// The address of `path`.
    pub fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    /// `host:port`.
    pub fn addr(&self) -> String {
        self.base.trim_start_matches("http://").to_string()
    }
}

/// Serves `labeller` with `opts` (its `listen` is ignored: a free loopback port is used).
pub fn start(labeller: Labeller, opts: LabelOptions) -> Running {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let listener = rt
        .block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))
        .unwrap();
    let addr = listener.local_addr().unwrap();
    let app = router(labeller, opts);
    rt.spawn(async move { axum::serve(listener, app).await.unwrap() });
    Running {
        base: format!("http://{addr}"),
        _rt: rt,
    }
}

/// The service over the dataset in `dir` without a model or predictions.
pub fn start_plain(dir: &Path) -> Running {
    let store = LabelStore::open(dir, cornell_data::DatasetFormat::AUTO).unwrap();
    start(
        Labeller {
            store,
            suggester: None,
            review: None,
        },
        LabelOptions::default(),
    )
}

/// A client that returns 4xx/5xx answers instead of errors.
pub fn agent() -> ureq::Agent {
    ureq::Agent::config_builder()
        .http_status_as_error(false)
        .timeout_global(Some(Duration::from_secs(120)))
        .build()
        .into()
}

/// Status and JSON (or the text as a JSON string) of an answer.
pub fn answer(r: Result<ureq::http::Response<ureq::Body>, ureq::Error>) -> (u16, Value) {
    let mut r = r.unwrap();
    let status = r.status().as_u16();
    let text = r.body_mut().read_to_string().unwrap();
    let v = serde_json::from_str(&text).unwrap_or(Value::String(text));
    (status, v)
}

/// `GET`.
pub fn get(a: &ureq::Agent, url: &str) -> (u16, Value) {
    answer(a.get(url).call())
}

/// `PUT` of a JSON text.
pub fn put_json(a: &ureq::Agent, url: &str, body: &str) -> (u16, Value) {
    answer(
        a.put(url)
            .header("Content-Type", "application/json")
            .send(body.as_bytes()),
    )
}

/// A tiny trained run (one step of configs/ci-smoke.toml, data/cornell-synth) in `dir/run`.
pub fn tiny_run(dir: &Path) -> PathBuf {
    let cfg = detector::config::TrainConfig::default()
        .overlay_file(&root().join("configs/ci-smoke.toml"))
        .unwrap()
        .set("run.max_steps=1")
        .unwrap();
    let out = dir.join("run");
    train::run::run(
        &cfg,
        &train::run::RunOptions {
            out_dir: out.clone(),
            start: train::run_dir::Start::Fresh,
            quiet: true,
        },
    )
    .unwrap();
    out
}
