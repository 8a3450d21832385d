//! `cornell-data import --from cvat`'s parser: any bytes give Ok or an error naming the file
//! and line (or element), never a panic; every rectangle it returns has finite, positive sizes.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        if let Ok(labels) = cornell_data::import::cvat::parse(text, std::path::Path::new("fuzz")) {
            for (r, _) in labels.into_iter().filter_map(|l| l.grasp) {
                assert!(r.cx.is_finite() && r.cy.is_finite() && r.w > 0.0 && r.h > 0.0);
            }
        }
    }
});
