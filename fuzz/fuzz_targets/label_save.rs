//! The labelling service's inputs: a save's body (JSON `{"version", "grasps"}`) parsed and
//! each rectangle checked against a 640x480 image, and the same bytes as a request path under
//! a folder. Neither may panic; an accepted path never holds `..` and lies inside the folder.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok((_, labels)) = labeller::server::parse_save(data) {
        for r in labels.positives.iter().chain(&labels.negatives) {
            let _ = labeller::store::check_rect(r, 640, 480);
        }
    }
    if let Ok(text) = std::str::from_utf8(data) {
        let root = std::env::temp_dir().canonicalize().unwrap();
        if let Ok(p) = labeller::guard::request_path(&root, text) {
            assert!(p.starts_with(&root));
            assert!(!p.components().any(|c| c == std::path::Component::ParentDir));
        }
    }
});
