//! Training and validation curves from a run's `metrics.jsonl`, as one PNG: the losses per
//! logged step on the left (total and each named loss), the validation accuracy per epoch on
//! the right. A small line-plot renderer on `image` with the 8x8 bitmap font.

use std::path::Path;

use anyhow::{Context, Result, bail};
use image::{Rgb, RgbImage};

use crate::render::{draw_text, text_width};

/// One curve.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend name.
    pub name: String,
    /// Line colour.
    pub color: [u8; 3],
    /// `(x, y)` points in x order.
    pub points: Vec<(f64, f64)>,
}

/// The curves of one run.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RunCurves {
    /// Loss series against the global step.
    pub losses: Vec<Series>,
    /// Validation accuracy (%) against the epoch.
    pub accuracy: Option<Series>,
}

const LOSS_KEYS: [(&str, [u8; 3]); 6] = [
    ("loss", [20, 20, 20]),
    ("rpn_cls", [31, 119, 180]),
    ("rpn_reg", [255, 127, 14]),
    ("cls", [44, 160, 44]),
    ("hbox", [214, 39, 40]),
    ("rbox", [148, 103, 189]),
];

/// Reads `metrics.jsonl` (one JSON object per line, `kind` = `step` or `val`); errors name
/// the file and line.
pub fn read_metrics(path: &Path) -> Result<RunCurves> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut curves = RunCurves {
        losses: LOSS_KEYS
            .iter()
            .map(|(k, c)| Series {
                name: (*k).to_string(),
                color: *c,
                points: Vec::new(),
            })
            .collect(),
        accuracy: None,
    };
    let mut acc = Vec::new();
    // A run training right now may be appending its last line: an unfinished last line (no
    // newline yet) that does not parse is left for the next read.
    let lines: Vec<&str> = text.lines().collect();
    let unfinished = !text.is_empty() && !text.ends_with('\n');
    for (i, line) in lines.iter().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let v: serde_json::Value = match serde_json::from_str(line) {
            Ok(v) => v,
            Err(_) if unfinished && i + 1 == lines.len() => break,
            Err(e) => {
                return Err(e)
                    .with_context(|| format!("{}:{}: not a JSON object", path.display(), i + 1));
            }
        };
        let num = |k: &str| v.get(k).and_then(serde_json::Value::as_f64);
        match v.get("kind").and_then(|k| k.as_str()) {
            Some("step") => {
                let Some(x) = num("global_step") else {
                    bail!(
                        "{}:{}: a step record without global_step",
                        path.display(),
                        i + 1
                    );
                };
                for s in &mut curves.losses {
                    if let Some(y) = num(&s.name).filter(|y| y.is_finite()) {
                        s.points.push((x, y));
                    }
                }
            }
            Some("val") => {
                let (Some(e), Some(a)) = (num("epoch"), num("accuracy")) else {
                    bail!(
                        "{}:{}: a val record without epoch/accuracy",
                        path.display(),
                        i + 1
                    );
                };
                acc.push((e, 100.0 * a));
            }
            _ => {}
        }
    }
    curves.losses.retain(|s| !s.points.is_empty());
    if !acc.is_empty() {
        curves.accuracy = Some(Series {
            name: "validation accuracy %".into(),
            color: [214, 39, 40],
            points: acc,
        });
    }
    Ok(curves)
}

fn nice_ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let span = (hi - lo).max(1e-12);
    let raw = span / n.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let mut t = (lo / step).ceil() * step;
    let mut out = Vec::new();
    while t <= hi + step * 1e-9 {
        out.push(if t.abs() < step * 1e-9 { 0.0 } else { t });
        t += step;
    }
    out
}

fn fmt_tick(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 1000.0 || (v.fract() == 0.0 && v.abs() >= 1.0) {
        format!("{v:.0}")
    } else if v.abs() >= 1.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

fn line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), color: [u8; 3]) {
    let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).max(1);
    for k in 0..=n {
        let t = k as f64 / n as f64;
        let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
        for (dx, dy) in [(0, 0), (1, 0), (0, 1)] {
            let (px, py) = (x.round() as i64 + dx, y.round() as i64 + dy);
            if px >= 0 && py >= 0 && (px as u32) < img.width() && (py as u32) < img.height() {
                img.put_pixel(px as u32, py as u32, Rgb(color));
            }
        }
    }
}

/// Draws one panel (axes, ticks, curves, legend) into the box `(x0, y0, w, h)`.
pub fn panel(
    img: &mut RgbImage,
    area: (u32, u32, u32, u32),
    title: &str,
    x_label: &str,
    series: &[Series],
    y_range: Option<(f64, f64)>,
) {
    let (x0, y0, w, h) = area;
    let (left, right, top, bottom) = (56.0, 12.0, 24.0, 36.0);
    let (px0, py0) = (f64::from(x0) + left, f64::from(y0) + top);
    let (pw, ph) = (f64::from(w) - left - right, f64::from(h) - top - bottom);
    let pts = series.iter().flat_map(|s| s.points.iter());
    let (mut xl, mut xh, mut yl, mut yh) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in pts {
        xl = xl.min(x);
        xh = xh.max(x);
        yl = yl.min(y);
        yh = yh.max(y);
    }
    if xl > xh {
        (xl, xh, yl, yh) = (0.0, 1.0, 0.0, 1.0);
    }
    if let Some((a, b)) = y_range {
        (yl, yh) = (a, b);
    } else {
        yl = yl.min(0.0);
    }
    if xh - xl < 1e-9 {
        xh = xl + 1.0;
    }
    if yh - yl < 1e-9 {
        yh = yl + 1.0;
    }
    let to_px = |x: f64, y: f64| {
        (
            px0 + (x - xl) / (xh - xl) * pw,
            py0 + ph - (y - yl) / (yh - yl) * ph,
        )
    };
    let grey = [200, 200, 200];
    for t in nice_ticks(yl, yh, 5) {
        let (_, py) = to_px(xl, t);
        line(img, (px0, py), (px0 + pw, py), [235, 235, 235]);
        let label = fmt_tick(t);
        let lw = i64::from(text_width(&label, 1));
        draw_text(
            img,
            px0 as i64 - 6 - lw,
            py as i64 - 4,
            &label,
            [60, 60, 60],
            1,
            None,
        );
    }
    for t in nice_ticks(xl, xh, 6) {
        let (px, _) = to_px(t, yl);
        line(img, (px, py0 + ph), (px, py0 + ph + 4.0), grey);
        let label = fmt_tick(t);
        let lw = i64::from(text_width(&label, 1));
        draw_text(
            img,
            px as i64 - lw / 2,
            (py0 + ph) as i64 + 8,
            &label,
            [60, 60, 60],
            1,
            None,
        );
    }
    line(img, (px0, py0), (px0, py0 + ph), [80, 80, 80]);
    line(img, (px0, py0 + ph), (px0 + pw, py0 + ph), [80, 80, 80]);
    for s in series {
        for pair in s.points.windows(2) {
            line(
                img,
                to_px(pair[0].0, pair[0].1),
                to_px(pair[1].0, pair[1].1),
                s.color,
            );
        }
        if s.points.len() == 1 {
            let (x, y) = to_px(s.points[0].0, s.points[0].1);
            line(img, (x - 2.0, y), (x + 2.0, y), s.color);
        }
    }
    draw_text(
        img,
        px0 as i64,
        i64::from(y0) + 6,
        title,
        [20, 20, 20],
        1,
        None,
    );
    let xw = i64::from(text_width(x_label, 1));
    draw_text(
        img,
        (px0 + pw / 2.0) as i64 - xw / 2,
        (py0 + ph) as i64 + 22,
        x_label,
        [20, 20, 20],
        1,
        None,
    );
    for (i, s) in series.iter().enumerate() {
        let y = py0 as i64 + 4 + 12 * i as i64;
        let x = (px0 + pw) as i64 - 8 - i64::from(text_width(&s.name, 1)) - 16;
        line(
            img,
            (x as f64, y as f64 + 4.0),
            (x as f64 + 10.0, y as f64 + 4.0),
            s.color,
        );
        draw_text(
            img,
            x + 14,
            y,
            &s.name,
            [40, 40, 40],
            1,
            Some([255, 255, 255]),
        );
    }
}

/// Renders a run's curves: losses (left) and validation accuracy (right).
pub fn render(curves: &RunCurves, title: &str) -> RgbImage {
    let (w, h) = (1200, 460);
    let mut img = RgbImage::from_pixel(w, h, Rgb([255, 255, 255]));
    draw_text(&mut img, 10, 6, title, [0, 0, 0], 1, None);
    panel(
        &mut img,
        (0, 20, w / 2, h - 20),
        "training losses",
        "global step",
        &curves.losses,
        None,
    );
    let acc: Vec<Series> = curves.accuracy.iter().cloned().collect();
    panel(
        &mut img,
        (w / 2, 20, w / 2, h - 20),
        "validation (rectangle metric, top-1)",
        "epoch",
        &acc,
        Some((0.0, 100.0)),
    );
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_numbers_covering_the_range() {
        assert_eq!(
            nice_ticks(0.0, 1.0, 5),
            vec![0.0, 0.2, 0.4, 0.6000000000000001, 0.8, 1.0]
        );
        assert_eq!(
            nice_ticks(0.0, 100.0, 5),
            vec![0.0, 20.0, 40.0, 60.0, 80.0, 100.0]
        );
        assert_eq!(fmt_tick(1500.0), "1500");
        assert_eq!(fmt_tick(0.25), "0.25");
        assert_eq!(fmt_tick(0.0), "0");
    }

    #[test]
    fn reads_records_and_names_bad_lines() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("metrics.jsonl");
        std::fs::write(
            &p,
            concat!(
                r#"{"kind":"step","global_step":0,"loss":2.0,"rpn_cls":0.7,"cls":0.6}"#,
                "\n",
                r#"{"kind":"step","global_step":4,"loss":1.5,"rpn_cls":0.5,"cls":0.4}"#,
                "\n",
                r#"{"kind":"val","epoch":1,"global_step":5,"accuracy":0.25,"correct":1,"total":4}"#,
                "\n"
            ),
        )
        .unwrap();
        let c = read_metrics(&p).unwrap();
        let names: Vec<&str> = c.losses.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(names, ["loss", "rpn_cls", "cls"]);
        assert_eq!(c.losses[0].points, vec![(0.0, 2.0), (4.0, 1.5)]);
        assert_eq!(c.accuracy.as_ref().unwrap().points, vec![(1.0, 25.0)]);
        let img = render(&c, "run");
        assert_eq!(img.dimensions(), (1200, 460));
        // The loss curve's colour appears in the picture.
        assert!(img.pixels().any(|p| p.0 == LOSS_KEYS[1].1));
        // A line still being appended by a training run (no newline yet) is left for later;
        // the same text as a finished line is an error naming it.
        let whole = r#"{"kind":"step","global_step":0,"loss":2.0}"#;
        std::fs::write(&p, format!("{whole}\n{{\"kind\":\"st")).unwrap();
        assert_eq!(read_metrics(&p).unwrap().losses[0].points, vec![(0.0, 2.0)]);
        std::fs::write(&p, format!("{whole}\n{{\"kind\":\"st\n")).unwrap();
        let e = format!("{:#}", read_metrics(&p).unwrap_err());
        assert!(e.contains("metrics.jsonl:2: not a JSON object"), "{e}");
        std::fs::write(&p, "{\"kind\":\"step\"}\nnot json\n").unwrap();
        let e = format!("{:#}", read_metrics(&p).unwrap_err());
        assert!(
            e.contains("metrics.jsonl:1: a step record without global_step"),
            "{e}"
        );
    }
}
