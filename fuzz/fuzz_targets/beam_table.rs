//! The beam-table reader (beam-props' CSV) on arbitrary text.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = mps_fem::beam::BeamTable::parse(text, std::path::Path::new("fuzz.csv"));
    }
});
