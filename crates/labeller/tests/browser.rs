//! The labelling page in a real browser: Debian's headless Chromium driven over WebDriver
//! (chromedriver; the client is `webdriver/mod.rs`) against the service on a copy of the embedded dataset
//! with a tiny trained run's suggestions. The pointer draws a rectangle as a user does (drag
//! the closing axis, move to set the jaw size, click), keys save, accept a suggestion and
//! edit; the label files on disk are read back with the dataset reader training uses.
//!
//! Needs `/usr/bin/chromium` and `/usr/bin/chromedriver` (packages chromium and
//! chromium-driver; `.ci/run` installs them), or `CHROMEDRIVER` / `CHROMIUM` naming them.
//! Without them the test is reported ignored with that reason, and fails under `CI=true`.
//! `R2GRASP_SCREENSHOT=FILE` also saves a screenshot of the page (the README's).

mod common;
mod webdriver;

use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::{dataset_copy, start, tiny_run};
use cornell_data::DatasetFormat;
use cornell_data::rect_file::read_rect_file;
use grasp_geom::GraspRect;
use labeller::review::Review;
use labeller::suggest::Suggester;
use labeller::{LabelOptions, LabelStore, Labeller};
use serde_json::{Value, json};
use test_support::{Outcome, Skip};
use webdriver::{Session, base64_decodes_rfc4648s_examples};

test_support::harness!(
    draw_save_accept_and_conflict_in_headless_chromium,
    base64_decodes_rfc4648s_examples
);

/// A program from its variable or its Debian path.
fn program(var: &str, debian: &str) -> Result<PathBuf, Skip> {
    let p = std::env::var_os(var).map_or_else(|| PathBuf::from(debian), PathBuf::from);
    if p.is_file() {
        Ok(p)
    } else {
        Err(Skip::new(format!(
            "{} not found (set {var}, or apt-get install chromium chromium-driver)",
            p.display()
        )))
    }
}

/// chromedriver on a free port, killed when dropped.
struct Driver {
    child: Child,
    url: String,
}

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn start_driver(chromedriver: &Path) -> Driver {
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let child = Command::new(chromedriver)
        .arg(format!("--port={port}"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let url = format!("http://127.0.0.1:{port}");
    let deadline = Instant::now() + Duration::from_secs(30);
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            Instant::now() < deadline,
            "chromedriver did not start on {url}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    Driver { child, url }
}

fn session(driver: &Driver, chromium: &Path, profile: &Path) -> Session {
    Session::new(
        &driver.url,
        json!({
            "browserName": "chrome",
            "goog:chromeOptions": {
                "binary": chromium,
                "args": [
                    "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                    "--window-size=1400,900", "--no-first-run", "--disable-background-networking",
                    "--disable-component-update", "--disable-sync", "--disable-quic",
                    format!("--user-data-dir={}", profile.display()),
                ],
            },
        }),
    )
}

/// Evaluates `expr` in the page.
fn js(c: &Session, expr: &str) -> Value {
    c.execute(&format!("return ({expr});"))
}

/// Waits until `expr` is true in the page.
fn wait_until(c: &Session, expr: &str, what: &str) {
    let deadline = Instant::now() + Duration::from_secs(180);
    loop {
        if js(c, expr) == Value::Bool(true) {
            return;
        }
        if Instant::now() > deadline {
            let status = js(c, "document.getElementById('status').textContent");
            panic!("timed out waiting for {what} ({expr}); the page says {status}");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Viewport coordinates of an image point, whole pixels (as a pointer moves).
fn client_point(c: &Session, x: f64, y: f64) -> (i64, i64) {
    let v = js(c, &format!("window.labeller.imageToClient({x}, {y})"));
    (
        v[0].as_f64().unwrap().round() as i64,
        v[1].as_f64().unwrap().round() as i64,
    )
}

fn press(c: &Session, key: char) {
    let k = key.to_string();
    c.actions(json!({
        "type": "key", "id": "keyboard",
        "actions": [{"type": "keyDown", "value": k}, {"type": "keyUp", "value": k}],
    }));
}

/// The pointer moving to viewport points and pressing: `Some(true)` down, `Some(false)` up.
fn pointer(c: &Session, steps: &[((i64, i64), Option<bool>)]) {
    let mut actions = Vec::new();
    for &((x, y), press) in steps {
        actions.push(
            json!({"type": "pointerMove", "duration": 50, "origin": "viewport", "x": x, "y": y}),
        );
        match press {
            Some(true) => actions.push(json!({"type": "pointerDown", "button": 0})),
            Some(false) => actions.push(json!({"type": "pointerUp", "button": 0})),
            None => {}
        }
    }
    c.actions(json!({
        "type": "pointer", "id": "mouse", "parameters": {"pointerType": "mouse"},
        "actions": actions,
    }));
}

/// Clears the status line (so that a wait sees this save's answer, not the last one's),
/// then presses `s`.
fn save(c: &Session) {
    js(
        c,
        "(document.getElementById('status').textContent = '') === ''",
    );
    press(c, 's');
}

/// The page's status line.
fn status_line(c: &Session) -> String {
    js(c, "document.getElementById('status').textContent")
        .as_str()
        .unwrap_or_default()
        .to_string()
}

fn positives(data: &Path) -> Vec<GraspRect> {
    read_rect_file(&data.join("01/pcd0100cpos.txt"))
        .unwrap()
        .rects
}

fn draw_save_accept_and_conflict_in_headless_chromium() -> Outcome {
    let chromedriver = program("CHROMEDRIVER", "/usr/bin/chromedriver")?;
    let chromium = program("CHROMIUM", "/usr/bin/chromium")?;
    let dir = tempfile::tempdir().unwrap();
    let data = dataset_copy(dir.path());
    let run = tiny_run(dir.path());
    let predictions = dir.path().join("predictions.json");
    std::fs::write(&predictions, json!({"images": []}).to_string()).unwrap();
    let server = start(
        Labeller {
            store: LabelStore::open(&data, DatasetFormat::AUTO).unwrap(),
            suggester: Some(Suggester::open(&run, 3, None).unwrap()),
            review: Some(Review::open(&predictions).unwrap()),
        },
        LabelOptions::default(),
    );
    let driver = start_driver(&chromedriver);
    {
        let c = session(&driver, &chromium, &dir.path().join("profile"));
        c.goto(&server.url("/"));
        // The review puts images without predictions first, by name: pcd0100 opens.
        wait_until(
            &c,
            "window.labeller && window.labeller.state.version !== null && window.labeller.state.image !== null",
            "the first image",
        );
        assert_eq!(
            js(
                &c,
                "window.labeller.state.dataset.images[window.labeller.state.current].name"
            ),
            "pcd0100"
        );
        let before = positives(&data);
        let shown = js(&c, "window.labeller.state.grasps.length")
            .as_u64()
            .unwrap() as usize;
        assert!(shown >= before.len());

        // Draw: a closing axis of 100 px along x starting where no rectangle lies (a press
        // on one would move it), then the jaw 20 px off it (h = 40), click.
        let (ax, ay) = {
            let spots = [
                (40.0, 40.0),
                (480.0, 40.0),
                (40.0, 420.0),
                (480.0, 420.0),
                (200.0, 300.0),
            ];
            let mut free = None;
            for (x, y) in spots {
                let hit = js(
                    &c,
                    &format!(
                        "window.labeller.state.grasps.some((g) => window.labeller.contains(g, [{x}, {y}]))"
                    ),
                );
                if hit == Value::Bool(false) {
                    free = Some((x, y));
                    break;
                }
            }
            free.expect("a free spot on pcd0100")
        };
        let (x0, y0) = client_point(&c, ax, ay);
        let (x1, y1) = client_point(&c, ax + 100.0, ay);
        let (x2, y2) = client_point(&c, ax + 50.0, ay + 20.0);
        pointer(
            &c,
            &[
                ((x0, y0), Some(true)),
                (((x0 + x1) / 2, y0), None),
                ((x1, y1), Some(false)),
                ((x2, y2), Some(true)),
                ((x2, y2), Some(false)),
            ],
        );
        assert_eq!(
            js(&c, "window.labeller.state.grasps.length")
                .as_u64()
                .unwrap() as usize,
            shown + 1
        );
        let drawn = js(
            &c,
            "window.labeller.state.grasps[window.labeller.state.grasps.length - 1]",
        );
        // The new rectangle is selected: `r` turns it by 5 degrees, `]` grows its jaw, `z`
        // twice undoes both.
        let last = "window.labeller.state.grasps[window.labeller.state.grasps.length - 1]";
        press(&c, 'r');
        press(&c, ']');
        let turned = js(&c, last);
        let a0 = drawn["angle_deg"].as_f64().unwrap();
        assert!(
            (turned["angle_deg"].as_f64().unwrap() - (a0 + 5.0)).abs() < 1e-9,
            "{turned}"
        );
        assert!((turned["h"].as_f64().unwrap() - drawn["h"].as_f64().unwrap() - 2.0).abs() < 1e-9);
        press(&c, 'z');
        press(&c, 'z');
        assert_eq!(js(&c, last), drawn);
        save(&c);
        wait_until(
            &c,
            "document.getElementById('status').textContent.startsWith('Saved')",
            "the save",
        );

        // The file on disk holds the drawn rectangle: where the pointer put it (to the
        // pointer's whole-pixel steps on screen) and exactly what the page held.
        let after = positives(&data);
        assert_eq!(after.len(), before.len() + 1);
        let new = after.last().unwrap();
        let page = GraspRect::from_degrees(
            drawn["x"].as_f64().unwrap(),
            drawn["y"].as_f64().unwrap(),
            drawn["w"].as_f64().unwrap(),
            drawn["h"].as_f64().unwrap(),
            drawn["angle_deg"].as_f64().unwrap(),
        )
        .unwrap();
        assert!(new.approx_eq(&page, 2e-3), "{new:?} vs the page's {page:?}");
        let want = GraspRect::from_degrees(ax + 50.0, ay, 100.0, 40.0, 0.0).unwrap();
        assert!(
            (new.cx - want.cx).abs() < 2.0 && (new.cy - want.cy).abs() < 2.0,
            "{new:?}"
        );
        assert!(
            (new.w - want.w).abs() < 3.0 && (new.h - want.h).abs() < 3.0,
            "{new:?}"
        );
        assert!(new.angle.difference_degrees(want.angle) < 2.0, "{new:?}");
        for (a, b) in before.iter().zip(&after) {
            assert!(
                a.approx_eq(b, 2e-3),
                "an untouched rectangle moved: {a:?} -> {b:?}"
            );
        }

        // Accept the model's best suggestion with one key, save: the file gains it.
        wait_until(
            &c,
            "window.labeller.state.suggestions !== null",
            "the suggestions",
        );
        let suggested = js(&c, "window.labeller.state.suggestions.grasps");
        let suggested = suggested.as_array().unwrap();
        assert!(
            !suggested.is_empty(),
            "the tiny run suggested nothing on pcd0100"
        );
        if let Some(path) = std::env::var_os("R2GRASP_SCREENSHOT") {
            std::fs::write(path, c.screenshot()).unwrap();
        }
        press(&c, 'a');
        save(&c);
        wait_until(
            &c,
            "document.getElementById('status').textContent.startsWith('Saved')",
            "the second save",
        );
        let accepted = positives(&data);
        assert_eq!(accepted.len(), after.len() + 1);
        let s0 = &suggested[0];
        let s0 = GraspRect::from_degrees(
            s0["x"].as_f64().unwrap(),
            s0["y"].as_f64().unwrap(),
            s0["w"].as_f64().unwrap(),
            s0["h"].as_f64().unwrap(),
            s0["angle_deg"].as_f64().unwrap(),
        )
        .unwrap();
        assert!(
            accepted.last().unwrap().approx_eq(&s0, 2e-3),
            "{:?} vs {s0:?}",
            accepted.last()
        );

        // Someone else changes the file; an edit saved from the page is refused, saying so,
        // and the file keeps their version.
        let theirs = b"10 10 \r\n60 10 \r\n60 30 \r\n10 30 \r\n";
        std::fs::write(data.join("01/pcd0100cpos.txt"), theirs).unwrap();
        press(&c, ']'); // the accepted rectangle is selected: its jaw grows
        save(&c);
        wait_until(
            &c,
            "document.getElementById('status').textContent.startsWith('Not saved')",
            "the refusal",
        );
        let refusal = status_line(&c);
        assert!(refusal.contains("changed on disk"), "{refusal}");
        assert_eq!(
            std::fs::read(data.join("01/pcd0100cpos.txt")).unwrap(),
            theirs
        );
    }
    Ok(())
}
