//! mps-gen: STL hulls to body-fitted boundary particles (issue 4 fills it in).

use clap::Parser;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "mps-gen",
    version,
    about = "Voxelizes STL hulls into body-fitted wall and dummy particles (VTU) for mps-fem",
    long_about = "Voxelizes STL hulls into body-fitted wall and dummy particles (VTU) for mps-fem.\n\nNot implemented yet: this release only answers --help. Tank walls and fluid blocks are made by mps-fem itself from the case file.",
    after_help = "Example (planned):\n  mps-gen hulls/kvlcc2.stl --dp 0.025 -o ship.vtu"
)]
struct Cli {
    /// The STL hull (ASCII or binary), or - for stdin.
    hull: Option<String>,
}

fn main() -> ExitCode {
    let _cli = Cli::parse();
    eprintln!("error: mps-gen is not implemented yet in this release (see README: status); tank walls and fluid blocks come from the case file");
    ExitCode::from(1)
}
