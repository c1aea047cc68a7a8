//! The checkpoint reader on arbitrary bytes, restored into the small case
//! `seeds/checkpoint-case.toml`. The input is the file without its checksum:
//! the target appends the right one, so the fuzzer reaches the state's
//! parser instead of stopping at the checksum. A state that restores is
//! stepped once.
#![no_main]
use libfuzzer_sys::fuzz_target;
use mps_fem::checkpoint;
use mps_fem::state::Simulation;
use std::sync::OnceLock;

fn base() -> &'static Simulation<2> {
    static SIM: OnceLock<Simulation<2>> = OnceLock::new();
    SIM.get_or_init(|| {
        let path = std::path::Path::new("checkpoint-case.toml");
        let case = mps_fem::case::Case::parse(include_str!("../seeds/checkpoint-case.toml"), path)
            .expect("the fuzz case parses");
        Simulation::<2>::from_case(&case, path).expect("the fuzz case builds")
    })
}

fuzz_target!(|data: &[u8]| {
    let mut bytes = data.to_vec();
    bytes.extend_from_slice(&checkpoint::fnv1a(data).to_le_bytes());
    let mut sim = base().clone();
    // A checkpoint that restores must also step: whatever it holds ends
    // in an error, never a panic.
    if checkpoint::restore(&bytes, &mut sim).is_ok() {
        let _ = sim.advance();
    }
});
