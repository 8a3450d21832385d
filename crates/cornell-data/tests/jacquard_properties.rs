//! The Jacquard grasp-file parser on generated input (proptest), as its fuzz target
//! (`fuzz/fuzz_targets/jacquard_grasps.rs`) checks it but on stable, in CI: text made of the
//! characters grasp lines are made of never panics; whatever parses is finite with
//! non-negative sizes; every error names the file and a line of the text; and lines written by
//! `format_grasps_file` read back to the same rectangles.

use std::path::Path;

use cornell_data::jacquard::{format_grasps_file, parse_grasps_file};
use grasp_geom::GraspRect;
use proptest::prelude::*;
use std::sync::atomic::{AtomicUsize, Ordering};

/// How many generated files of near-numbers parsed (checked after the cases run).
static PARSED: AtomicUsize = AtomicUsize::new(0);
static REFUSED: AtomicUsize = AtomicUsize::new(0);

/// One field: mostly numbers a grasp line holds, sometimes one it must refuse.
fn field() -> impl Strategy<Value = &'static str> {
    prop_oneof![
        6 => prop::sample::select(vec!["0", "1", "512.5", "-0", "1e3", "+4", ".5", "5.", "30", "-45.25"]),
        1 => prop::sample::select(vec![
            "-30", "1e400", "-1e400", "NaN", "inf", "-inf", "", " ", "x", "1.2.3", "1_0", "0x10",
        ]),
    ]
}

/// A line: mostly five fields, sometimes three to seven.
fn line() -> impl Strategy<Value = Vec<&'static str>> {
    prop_oneof![
        4 => prop::collection::vec(field(), 5..=5),
        1 => prop::collection::vec(field(), 3..8),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 2000,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn any_text_of_grasp_characters_parses_or_names_its_line(text in "[0-9;.eE+\\-naNIfinty \t\r\n]{0,120}") {
        match parse_grasps_file(&text, Path::new("g.txt")) {
            Ok(rects) => {
                prop_assert!(!rects.is_empty());
                for r in rects {
                    prop_assert!(r.cx.is_finite() && r.cy.is_finite() && r.angle.radians().is_finite());
                    prop_assert!(r.w >= 0.0 && r.h >= 0.0);
                }
            }
            Err(e) => {
                let m = e.to_string();
                prop_assert!(m.starts_with("g.txt"), "{}", m);
                // `g.txt:LINE: …` for a bad line, `g.txt: no grasps …` for a file without one.
                match m.strip_prefix("g.txt:").and_then(|r| r.split(':').next()?.parse::<usize>().ok()) {
                    Some(line) => prop_assert!(line >= 1 && line <= text.lines().count(), "{}", m),
                    None => prop_assert!(m.starts_with("g.txt: no grasps"), "{}", m),
                }
            }
        }
    }

    /// Lines of 3 to 7 fields drawn from numbers and near-numbers, so that many files parse
    /// and the rest fail on a field, not only on the field count.
    #[test]
    fn lines_of_near_numbers_parse_or_name_their_line(
        lines in prop::collection::vec(line(), 0..6),
        crlf in any::<bool>(),
    ) {
        let end = if crlf { "\r\n" } else { "\n" };
        let text: String = lines.iter().map(|f| f.join(";") + end).collect();
        match parse_grasps_file(&text, Path::new("g.txt")) {
            Ok(rects) => {
                for r in &rects {
                    prop_assert!(r.cx.is_finite() && r.cy.is_finite() && r.w >= 0.0 && r.h >= 0.0);
                }
                // Every line with a field that is not blank is one rectangle.
                let nonblank = lines.iter().filter(|f| !f.join(";").trim().is_empty()).count();
                prop_assert_eq!(rects.len(), nonblank);
                PARSED.fetch_add(1, Ordering::Relaxed);
            }
            Err(e) => {
                let m = e.to_string();
                prop_assert!(m.starts_with("g.txt:"), "{}", m);
                REFUSED.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    #[test]
    fn written_grasps_read_back(
        grasps in prop::collection::vec(
            (0.0f64..1024.0, 0.0f64..1024.0, 0.0f64..300.0, 0.0f64..100.0, -180.0f64..180.0),
            1..8,
        )
    ) {
        let rects: Vec<GraspRect> = grasps
            .iter()
            .map(|&(x, y, w, h, a)| GraspRect::from_degrees(x, y, w, h, a).unwrap())
            .collect();
        let back = parse_grasps_file(&format_grasps_file(&rects), Path::new("g.txt")).unwrap();
        prop_assert_eq!(back.len(), rects.len());
        for (a, b) in rects.iter().zip(&back) {
            // Three decimals in the file.
            prop_assert!((a.cx - b.cx).abs() <= 5e-4 && (a.cy - b.cy).abs() <= 5e-4);
            prop_assert!((a.w - b.w).abs() <= 5e-4 && (a.h - b.h).abs() <= 5e-4);
            prop_assert!(a.angle.difference_degrees(b.angle) <= 5e-4);
        }
    }
}

/// Both outcomes occur among the near-number files (a generator that only produced errors
/// would test nothing of the accepted path).
#[test]
fn near_number_files_both_parse_and_fail() {
    lines_of_near_numbers_parse_or_name_their_line();
    let (ok, bad) = (
        PARSED.load(Ordering::Relaxed),
        REFUSED.load(Ordering::Relaxed),
    );
    assert!(ok >= 100 && bad >= 100, "parsed {ok}, refused {bad}");
}
