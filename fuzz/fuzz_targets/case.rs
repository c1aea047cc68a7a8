//! The case parser (TOML, then every field's validation) on arbitrary text.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = mps_fem::case::Case::parse(text, std::path::Path::new("fuzz.toml"));
    }
});
