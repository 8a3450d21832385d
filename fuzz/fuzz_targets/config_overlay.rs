//! The strict TOML config overlay, then validation of whatever it accepted.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data)
        && let Ok(cfg) = detector::config::TrainConfig::default().overlay_toml(text, "fuzz")
    {
        let _ = cfg.validate();
        let _ = cfg.to_toml();
    }
});
