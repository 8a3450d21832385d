//! The predictions JSON reader (format, ids, finite positive grasps) and the top-1 choice.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data)
        && let Ok(p) = eval::predictions::Predictions::parse(text, "fuzz")
    {
        for img in &p.images {
            if let Some(top) = eval::predictions::Predictions::top1(&img.grasps) {
                let _ = top.rect();
            }
        }
    }
});
