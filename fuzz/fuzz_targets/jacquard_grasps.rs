//! The Jacquard grasp-file parser (`N_ID_grasps.txt`, `x;y;theta;opening;jaw size` lines): any
//! bytes give Ok or an error naming the file and line, never a panic; every rectangle it
//! returns is finite with non-negative sizes.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        if let Ok(rects) = cornell_data::jacquard::parse_grasps_file(text, std::path::Path::new("fuzz")) {
            for r in rects {
                assert!(r.cx.is_finite() && r.cy.is_finite() && r.w >= 0.0 && r.h >= 0.0);
                assert!(r.angle.radians().is_finite());
            }
        }
    }
});
