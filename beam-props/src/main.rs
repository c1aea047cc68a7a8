//! beam-props: section properties of a non-uniform beam (Eqs. 25-27) from
//! slices of a body's particles (`mps_fem::sections` does the work).

use clap::{Parser, ValueEnum};
use mps_fem::particle_set::{kind, ParticleSet};
use mps_fem::sections::{beam_sections, table_csv, Density, SectionOptions};
use std::io::Write;
use std::process::ExitCode;

#[derive(Clone, Copy, Debug, ValueEnum)]
enum Axis {
    X,
    Y,
}

#[derive(Clone, Copy, Debug, PartialEq, ValueEnum)]
enum Kinds {
    /// Wall, dummy and interior particles (whatever the set holds).
    All,
    /// Wall and dummy particles only (a hull's shell, as the paper's ship).
    Boundary,
}

#[derive(Parser)]
#[command(
    name = "beam-props",
    version,
    about = "Derives a non-uniform beam's section area, mass and second moment of area (Eqs. 25-27) from a body's particles",
    long_about = "Derives a non-uniform beam's section area, mass per length and second moment of area (Eqs. 25-27 of Zhang, Zhao & Wan 2022) from slices of a body's particles, and writes the beam table that mps-fem reads ([bodies.beam] table = ...).\n\nThe totals (length, mass = density x integral of A, and with --draft the displacement) go to stderr and into the table's header.",
    after_help = "Examples:\n  beam-props ship.vtu --nodes 113 --density 945 -o ship-beam.csv\n  mps-gen hulls/kvlcc2-like.stl --dp 0.025 --fill -o - | beam-props - --nodes 30 --draft 0.2 --kinds boundary -o -"
)]
struct Cli {
    /// The particle set (VTU from mps-gen), or - for stdin.
    particles: String,
    /// Beam nodes, equally spaced from one end of the body to the other.
    #[arg(long)]
    nodes: usize,
    /// The beam table (CSV), or - for stdout.
    #[arg(long, short)]
    out: String,
    /// Structure density (kg/m^3).
    #[arg(long, conflicts_with = "draft")]
    density: Option<f64>,
    /// Solve the density so that the body floats at this draft (m above its
    /// keel); needs the interior (mps-gen --fill).
    #[arg(long)]
    draft: Option<f64>,
    /// With --draft: make each slice as heavy as the water it displaces at
    /// the draft (a model ballasted to its buoyancy, which still water does
    /// not bend) instead of density x area (Eq. 26); the same total mass.
    #[arg(long, requires = "draft")]
    balanced: bool,
    /// Water density for --draft (kg/m^3).
    #[arg(long, default_value_t = 1000.0)]
    water_density: f64,
    /// The body's long axis (the vertical is z).
    #[arg(long, value_enum, default_value_t = Axis::X)]
    axis: Axis,
    /// Only this body's particles (default: all).
    #[arg(long)]
    body: Option<u32>,
    /// Which particles make the structure.
    #[arg(long, value_enum, default_value_t = Kinds::All)]
    kinds: Kinds,
    /// No summary on stderr.
    #[arg(long, short)]
    quiet: bool,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let set = match ParticleSet::read_path(&cli.particles) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let density = match (cli.density, cli.draft) {
        (Some(r), None) => Density::Given(r),
        (None, Some(d)) if cli.balanced => Density::Balanced {
            draft: d,
            water_density: cli.water_density,
        },
        (None, Some(d)) => Density::Draft {
            draft: d,
            water_density: cli.water_density,
        },
        _ => {
            eprintln!("error: give --density RHO (kg/m^3) or --draft D (m)");
            return ExitCode::from(2);
        }
    };
    let kinds = match cli.kinds {
        Kinds::All => vec![kind::WALL, kind::DUMMY, kind::INTERIOR],
        Kinds::Boundary => vec![kind::WALL, kind::DUMMY],
    };
    let opts = SectionOptions {
        nodes: cli.nodes,
        axis: match cli.axis {
            Axis::X => 0,
            Axis::Y => 1,
        },
        body: cli.body,
        kinds,
        density,
    };
    let (sections, totals) = match beam_sections(&set, &opts) {
        Ok(v) => v,
        Err(e) => {
            eprintln!("error: {}: {e}", cli.particles);
            return ExitCode::from(2);
        }
    };
    let csv = table_csv(&sections, &totals, set.dp, &cli.particles, &opts);
    let written = if cli.out == "-" {
        std::io::stdout().write_all(csv.as_bytes())
    } else {
        mps_fem::frame::write_atomic(std::path::Path::new(&cli.out), csv.as_bytes())
    };
    if let Err(e) = written {
        eprintln!("error: {}: {e}", cli.out);
        return ExitCode::from(1);
    }
    if !cli.quiet {
        eprintln!(
            "beam-props: {} particles, {} nodes; length {:.4} m, density {:.3} kg/m^3, total mass {:.4} kg (Eq. 26)",
            totals.particles, cli.nodes, totals.length, totals.density, totals.mass
        );
        if let Some((d, v, m)) = totals.displacement {
            eprintln!(
                "            draft {d} m: displacement {v:.6} m^3 = {m:.4} kg of water; mass / displacement = {:.6}",
                totals.mass / m
            );
        }
    }
    ExitCode::SUCCESS
}
