//! The checkpoint reader (magic, header JSON, lengths, CRC-32).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = detector::checkpoint::Checkpoint::from_bytes(data, std::path::Path::new("fuzz"));
});
