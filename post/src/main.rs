//! post: reads a run folder written by mps-fem and writes what users look at.

use clap::{Parser, Subcommand};
use mps_fem::vtk::{self, Selection};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "post",
    version,
    about = "Post-processing of mps-fem run folders: VTK for ParaView",
    after_help = "Examples:\n  post vtk runs/db2d            # runs/db2d/fluid.pvd + runs/db2d/vtk/*.vtu\n  post vtk runs/db2d --every 5 --ascii"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Write RUN/vtk/fluid_NNNNNN.vtu per frame and RUN/fluid.pvd, and structure_NNNNNN.vtu and RUN/structure.pvd for runs with bodies (works on a running or killed run).
    Vtk {
        run: PathBuf,
        /// Only every N-th frame.
        #[arg(long, default_value_t = 1)]
        every: usize,
        /// ASCII arrays instead of base64 binary (for debugging).
        #[arg(long)]
        ascii: bool,
        /// Only fluid particles (default: fluid, wall and dummy, told apart by `kind`).
        #[arg(long)]
        fluid_only: bool,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Vtk {
            run,
            every,
            ascii,
            fluid_only,
        } => {
            if !run.join("frames").is_dir() {
                eprintln!("error: {}: not a run folder (no frames/ inside); give the --out folder of `mps-fem run`", run.display());
                return ExitCode::from(2);
            }
            let sel = if fluid_only {
                Selection::Fluid
            } else {
                Selection::All
            };
            match vtk::export(&run, every, sel, ascii) {
                Ok(rep) => {
                    for (p, why) in &rep.skipped {
                        eprintln!("warning: skipped {}: {why}", p.display());
                    }
                    let pvds: Vec<String> =
                        rep.pvds.iter().map(|p| p.display().to_string()).collect();
                    eprintln!(
                        "wrote {} frames; open {} in ParaView",
                        rep.frames,
                        pvds.join(" and ")
                    );
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {}: {e}", run.display());
                    ExitCode::from(1)
                }
            }
        }
    }
}
