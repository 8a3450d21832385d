//! The Cornell rectangle-file parser (`pcdNNNNcpos.txt`): any bytes give Ok or an error naming
//! the file and line, never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = cornell_data::rect_file::parse_rect_file(text, std::path::Path::new("fuzz"));
    }
});
