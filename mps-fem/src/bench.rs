//! The benchmark of the fluid step (filled in below).
pub fn run(_large: bool, _steps: usize, _dims: &[usize], _threads: usize) {}
