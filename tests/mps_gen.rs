//! mps-gen: placeholder.
#[test]
fn runs() {}
