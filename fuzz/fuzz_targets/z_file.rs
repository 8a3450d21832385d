//! The `z.txt` parser (image → object id).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = cornell_data::z_file::parse_z_file(text, std::path::Path::new("fuzz"));
    }
});
