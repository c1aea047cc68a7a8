//! beam-props: section properties of a non-uniform beam (Eqs. 25-27) from
//! slices of a body's particles (issue 4 fills it in).

use clap::Parser;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "beam-props",
    version,
    about = "Derives a non-uniform beam's section area, mass and second moment of area (Eqs. 25-27) from a body's particles",
    long_about = "Derives a non-uniform beam's section area, mass and second moment of area (Eqs. 25-27 of Zhang, Zhao & Wan 2022) from slices of a body's particles.\n\nNot implemented yet: this release only answers --help.",
    after_help = "Example (planned):\n  mps-gen hull.stl --dp 0.025 -o - | beam-props - -o beam.csv"
)]
struct Cli {
    /// The particle set (VTU from mps-gen), or - for stdin.
    particles: Option<String>,
}

fn main() -> ExitCode {
    let _cli = Cli::parse();
    eprintln!("error: beam-props is not implemented yet in this release (see README: status)");
    ExitCode::from(1)
}
