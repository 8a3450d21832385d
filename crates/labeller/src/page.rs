//! The labelling page: one HTML file, one script, one style sheet, embedded in the binary
//! (`crates/labeller/page/`). Plain JavaScript on a canvas, no framework and no build step.

/// `GET /`.
pub const INDEX_HTML: &str = include_str!("../page/index.html");
/// `GET /app.js`.
pub const APP_JS: &str = include_str!("../page/app.js");
/// `GET /style.css`.
pub const STYLE_CSS: &str = include_str!("../page/style.css");
