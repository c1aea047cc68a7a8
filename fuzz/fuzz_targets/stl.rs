//! The STL reader (ASCII and binary) on arbitrary bytes: an error, never a
//! panic, a hang or an allocation beyond what the bytes can hold.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = mps_fem::stl::parse(data);
});
