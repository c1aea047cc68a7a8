//! The particle-set reader (mps-gen's VTU) on arbitrary text.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = mps_fem::particle_set::ParticleSet::read_vtu(text);
    }
});
