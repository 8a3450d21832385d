//! The labelling service: the page, the dataset's images and labels, suggestions and the
//! review over HTTP (axum on tokio).
//!
//! - `GET /` (and `/app.js`, `/style.css`): the page, embedded in the binary ([`crate::page`]).
//! - `GET /api/dataset`: `{"dataset", "format", "images": [{"name", "file", "width", "height",
//!   "labelled"}], "suggestions", "review", "max_body_bytes"}`.
//! - `GET /api/labels/NAME`: `{"name", "version", "grasps": [{"x", "y", "w", "h",
//!   "angle_deg", "positive"}]}` (the README's angle convention, the image's pixels).
//! - `PUT /api/labels/NAME` with `{"version", "grasps": […]}` (`application/json`): saves
//!   ([`LabelStore::save`]); answers `{"version"}`, or 409 `{"error", "current_version"}` when
//!   the files changed on disk since that version, 422 for a malformed rectangle or body (the
//!   files untouched), 413 for a body over the bound.
//! - `GET /api/suggest/NAME` (with a model): the model's best grasps, each judged against the
//!   labels on disk, and the image's top-1 verdict ([`crate::suggest`]).
//! - `GET /api/review` (with a predictions file): [`crate::review::ReviewReport`].
//! - `GET /files/PATH`: an image file of the dataset, `PATH` relative to its folder
//!   ([`crate::guard::request_path`]: no `..`, no absolute path, no symlink out of the folder).
//!
//! Bound to loopback unless [`LabelOptions::allow_remote`]; on loopback, a request whose
//! `Host` is not a loopback name is refused (a web page cannot reach the service through DNS
//! rebinding), and saves need `Content-Type: application/json` (a cross-site form cannot send
//! one without the browser asking first, which the service never allows).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use axum::Router;
use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, Path as UrlPath, Request, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use cornell_data::format::Labels;
use grasp_geom::GraspRect;
use serde::{Deserialize, Serialize};
use serde_json::json;
use tokio::sync::Semaphore;

use crate::guard;
use crate::page;
use crate::review::Review;
use crate::store::{LabelStore, SaveError};
use crate::suggest::Suggester;

/// How the service listens and what it bounds.
#[derive(Debug, Clone)]
pub struct LabelOptions {
    /// Address to listen on (port 0: any free port; the bound address goes to `ready`).
    pub listen: SocketAddr,
    /// Listen on an address other than loopback (and accept any `Host`).
    pub allow_remote: bool,
    /// Largest request body, bytes.
    pub max_body_bytes: usize,
}

impl Default for LabelOptions {
    fn default() -> Self {
        LabelOptions {
            listen: SocketAddr::from(([127, 0, 0, 1], 8090)),
            allow_remote: false,
            max_body_bytes: 1 << 20,
        }
    }
}

/// What the service serves.
pub struct Labeller {
    /// The dataset.
    pub store: LabelStore,
    /// The model whose grasps are offered, when given.
    pub suggester: Option<Suggester>,
    /// The predictions under review, when given.
    pub review: Option<Review>,
}

struct Shared {
    labeller: Labeller,
    opts: LabelOptions,
    /// One detection at a time (the CPU backends use every core for one image).
    detecting: Semaphore,
}

type AppState = Arc<Shared>;

/// An error answer, sent as `{"error": message, …extra}`.
struct ApiError(StatusCode, String, Option<serde_json::Value>);

impl ApiError {
    fn new(status: StatusCode, message: impl Into<String>) -> Self {
        ApiError(status, message.into(), None)
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let mut body = json!({ "error": self.1 });
        if let (Some(extra), Some(map)) = (self.2, body.as_object_mut())
            && let Some(extra) = extra.as_object()
        {
            map.extend(extra.clone());
        }
        (self.0, axum::Json(body)).into_response()
    }
}

impl From<SaveError> for ApiError {
    fn from(e: SaveError) -> Self {
        let status = match &e {
            SaveError::UnknownImage(_) => StatusCode::NOT_FOUND,
            SaveError::Conflict { .. } => StatusCode::CONFLICT,
            SaveError::Invalid(_) => StatusCode::UNPROCESSABLE_ENTITY,
            SaveError::Refused(_) => StatusCode::FORBIDDEN,
            SaveError::Io(_) => StatusCode::INTERNAL_SERVER_ERROR,
        };
        let extra = match &e {
            SaveError::Conflict { current, .. } => Some(json!({ "current_version": current })),
            _ => None,
        };
        ApiError(status, e.to_string(), extra)
    }
}

/// One rectangle as the page sends and receives it.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PageGrasp {
    /// Centre x, pixels.
    pub x: f64,
    /// Centre y.
    pub y: f64,
    /// Opening edge.
    pub w: f64,
    /// Jaw edge.
    pub h: f64,
    /// Opening-edge direction, degrees, counter-clockwise on screen.
    pub angle_deg: f64,
    /// A graspable (positive) or non-graspable (negative) rectangle.
    pub positive: bool,
}

impl PageGrasp {
    fn from_rect(r: &GraspRect, positive: bool) -> Self {
        PageGrasp {
            x: r.cx,
            y: r.cy,
            w: r.w,
            h: r.h,
            angle_deg: r.angle.degrees(),
            positive,
        }
    }
}

/// A save's body.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SaveBody {
    version: String,
    grasps: Vec<PageGrasp>,
}

/// A save's body (`{"version", "grasps"}`, JSON) as the version it names and the labels its
/// grasps make, or why it is malformed: what `PUT /api/labels/NAME` reads before the store
/// checks each rectangle against the image ([`crate::store::check_rect`]). The fuzz target
/// `label_save` calls it.
pub fn parse_save(body: &[u8]) -> Result<(String, Labels), String> {
    let body: SaveBody = serde_json::from_slice(body)
        .map_err(|e| format!("the save's body is not {{\"version\", \"grasps\"}}: {e}"))?;
    Ok((body.version, labels_of(&body.grasps)?))
}

/// The labels a save's grasps make, or why they are malformed.
fn labels_of(grasps: &[PageGrasp]) -> Result<Labels, String> {
    let mut labels = Labels::default();
    for (i, g) in grasps.iter().enumerate() {
        let r = GraspRect::from_degrees(g.x, g.y, g.w, g.h, g.angle_deg)
            .map_err(|e| format!("rectangle {}: {e}", i + 1))?;
        if g.positive {
            labels.positives.push(r);
        } else {
            labels.negatives.push(r);
        }
    }
    Ok(labels)
}

/// The router over a labeller.
pub fn router(labeller: Labeller, opts: LabelOptions) -> Router {
    let limit = opts.max_body_bytes;
    let state: AppState = Arc::new(Shared {
        labeller,
        opts,
        detecting: Semaphore::new(1),
    });
    Router::new()
        .route("/", get(index))
        .route("/app.js", get(script))
        .route("/style.css", get(style))
        .route("/api/dataset", get(dataset))
        .route("/api/labels/{name}", get(load_labels).put(save_labels))
        .route("/api/suggest/{name}", get(suggest))
        .route("/api/review", get(review))
        .route("/files/{*path}", get(file))
        .layer(DefaultBodyLimit::max(limit))
        .layer(middleware::from_fn_with_state(state.clone(), checks))
        .with_state(state)
}

/// Refuses a request whose `Host` is not loopback (on a loopback service), and sets the
/// headers every answer carries.
async fn checks(State(st): State<AppState>, req: Request, next: Next) -> Response {
    if !st.opts.allow_remote {
        let host = req
            .headers()
            .get(header::HOST)
            .and_then(|h| h.to_str().ok())
            .unwrap_or("");
        if !is_loopback_host(host) {
            return ApiError::new(
                StatusCode::FORBIDDEN,
                format!(
                    "Host `{host}` is not this machine: the labeller answers only requests \
                     for localhost (start it with --allow-remote to serve others)"
                ),
            )
            .into_response();
        }
    }
    let mut r = next.run(req).await;
    let h = r.headers_mut();
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(
            "default-src 'self'; img-src 'self' data: blob:; frame-ancestors 'none'",
        ),
    );
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    r
}

/// Whether a `Host` header names this machine: `localhost`, `127.x.x.x` or `[::1]`, any port.
pub fn is_loopback_host(host: &str) -> bool {
    let name = if let Some(rest) = host.strip_prefix('[') {
        rest.split(']').next().unwrap_or("")
    } else {
        host.rsplit_once(':').map_or(host, |(n, _)| n)
    };
    name.eq_ignore_ascii_case("localhost")
        || name
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

async fn index() -> Response {
    (
        [(header::CONTENT_TYPE, "text/html; charset=utf-8")],
        page::INDEX_HTML,
    )
        .into_response()
}

async fn script() -> Response {
    (
        [(header::CONTENT_TYPE, "text/javascript; charset=utf-8")],
        page::APP_JS,
    )
        .into_response()
}

async fn style() -> Response {
    (
        [(header::CONTENT_TYPE, "text/css; charset=utf-8")],
        page::STYLE_CSS,
    )
        .into_response()
}

async fn dataset(State(st): State<AppState>) -> Response {
    let store = &st.labeller.store;
    let images: Vec<_> = store
        .images()
        .iter()
        .map(|i| {
            json!({
                "name": i.name,
                "file": i.file,
                "width": i.width,
                "height": i.height,
                "labelled": i.files.labels.exists(),
            })
        })
        .collect();
    axum::Json(json!({
        "dataset": store.root().display().to_string(),
        "format": store.format().name(),
        "images": images,
        "suggestions": st.labeller.suggester.as_ref().map(|s| json!({
            "checkpoint": s.source(),
            "top": s.top(),
        })),
        "review": st.labeller.review.as_ref().map(|r| r.path().display().to_string()),
        "max_body_bytes": st.opts.max_body_bytes,
    }))
    .into_response()
}

/// An image's labels as the page shows them.
fn labels_json(name: &str, version: &str, labels: &Labels) -> serde_json::Value {
    let grasps: Vec<PageGrasp> = labels
        .positives
        .iter()
        .map(|r| PageGrasp::from_rect(r, true))
        .chain(
            labels
                .negatives
                .iter()
                .map(|r| PageGrasp::from_rect(r, false)),
        )
        .collect();
    json!({ "name": name, "version": version, "grasps": grasps })
}

async fn load_labels(
    State(st): State<AppState>,
    UrlPath(name): UrlPath<String>,
) -> Result<Response, ApiError> {
    let loaded = st.labeller.store.load(&name)?;
    Ok(axum::Json(labels_json(&name, &loaded.version, &loaded.labels)).into_response())
}

async fn save_labels(
    State(st): State<AppState>,
    UrlPath(name): UrlPath<String>,
    headers: HeaderMap,
    body: Bytes,
) -> Result<Response, ApiError> {
    let json_type = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| {
            v.split(';')
                .next()
                .is_some_and(|t| t.trim() == "application/json")
        });
    if !json_type {
        return Err(ApiError::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "a save is a JSON body: Content-Type: application/json",
        ));
    }
    let (expected, labels) = parse_save(&body)
        .map_err(|e| ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, format!("{name}: {e}")))?;
    let st2 = st.clone();
    let name2 = name.clone();
    let version =
        tokio::task::spawn_blocking(move || st2.labeller.store.save(&name2, &expected, &labels))
            .await
            .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))??;
    Ok(axum::Json(json!({ "name": name, "version": version })).into_response())
}

async fn suggest(
    State(st): State<AppState>,
    UrlPath(name): UrlPath<String>,
) -> Result<Response, ApiError> {
    if st.labeller.suggester.is_none() {
        return Err(ApiError::new(
            StatusCode::NOT_FOUND,
            "no model: start the labeller with --checkpoint RUN for suggestions",
        ));
    }
    let image = st.labeller.store.image(&name)?.clone();
    let labels = st.labeller.store.load(&name)?.labels;
    let _slot = st
        .detecting
        .acquire()
        .await
        .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?;
    let st2 = st.clone();
    let out = tokio::task::spawn_blocking(move || {
        st2.labeller
            .suggester
            .as_ref()
            .expect("checked above")
            .suggest(&image, &labels)
    })
    .await
    .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?
    .map_err(|e| ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, format!("{e:#}")))?;
    Ok(axum::Json(out).into_response())
}

async fn review(State(st): State<AppState>) -> Result<Response, ApiError> {
    if st.labeller.review.is_none() {
        return Err(ApiError::new(
            StatusCode::NOT_FOUND,
            "no predictions: start the labeller with --predictions FILE to review them",
        ));
    }
    let st2 = st.clone();
    let report = tokio::task::spawn_blocking(move || {
        st2.labeller
            .review
            .as_ref()
            .expect("checked above")
            .report(&st2.labeller.store)
    })
    .await
    .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))??;
    Ok(axum::Json(report).into_response())
}

/// The image files the page may fetch, by extension, with their content types.
const SERVED: &[(&str, &str)] = &[
    ("png", "image/png"),
    ("jpg", "image/jpeg"),
    ("jpeg", "image/jpeg"),
];

async fn file(
    State(st): State<AppState>,
    UrlPath(rel): UrlPath<String>,
) -> Result<Response, ApiError> {
    let root = st.labeller.store.root();
    let path: PathBuf = guard::request_path(root, &rel)
        .map_err(|r| ApiError::new(StatusCode::FORBIDDEN, format!("refused: {r}")))?;
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    let Some((_, mime)) = SERVED.iter().find(|(e, _)| *e == ext) else {
        return Err(ApiError::new(
            StatusCode::FORBIDDEN,
            format!("refused: `{rel}` is not an image file (served: .png, .jpg, .jpeg)"),
        ));
    };
    let read = tokio::task::spawn_blocking(move || std::fs::read(&path))
        .await
        .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?;
    match read {
        Ok(bytes) => Ok(([(header::CONTENT_TYPE, *mime)], bytes).into_response()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Err(ApiError::new(
            StatusCode::NOT_FOUND,
            format!("no file `{rel}` in the dataset"),
        )),
        Err(e) => Err(ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            format!("reading `{rel}`: {e}"),
        )),
    }
}

/// Serves `labeller` until SIGINT or SIGTERM; `ready` gets the bound address.
pub fn serve(labeller: Labeller, opts: LabelOptions, ready: impl FnOnce(SocketAddr)) -> Result<()> {
    if !opts.listen.ip().is_loopback() && !opts.allow_remote {
        bail!(
            "--listen {}: not a loopback address; the labeller writes your label files, so it \
             listens on 127.0.0.1 unless started with --allow-remote",
            opts.listen
        );
    }
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    rt.block_on(async move {
        let listener = tokio::net::TcpListener::bind(opts.listen)
            .await
            .with_context(|| format!("listening on {}", opts.listen))?;
        let addr = listener.local_addr()?;
        let app = router(labeller, opts);
        ready(addr);
        axum::serve(listener, app)
            .with_graceful_shutdown(shutdown_signal())
            .await
            .context("serving")
    })
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => {},
        () = term => {},
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loopback_hosts() {
        for ok in [
            "localhost",
            "localhost:8090",
            "127.0.0.1:1",
            "[::1]:80",
            "LOCALHOST",
        ] {
            assert!(is_loopback_host(ok), "{ok}");
        }
        for bad in [
            "evil.example:8090",
            "10.0.0.1",
            "",
            "localhost.evil.example",
            "[::2]:1",
        ] {
            assert!(!is_loopback_host(bad), "{bad}");
        }
    }
}
