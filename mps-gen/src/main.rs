//! mps-gen: STL hulls to body-fitted boundary particles (the particle-set
//! VTU of DESIGN.md Section 1); also boxes and a case's tank and fluid.
//! The work is done in the `mps_fem` library: [`mps_fem::stl`] reads and
//! checks meshes, [`mps_fem::voxel`] generates, [`mps_fem::particle_set`]
//! writes.

use clap::{Args, Parser, Subcommand, ValueEnum};
use mps_fem::case::Case;
use mps_fem::particle_set::{kind, ParticleSet};
use mps_fem::stl::{self, Defect, Prepare};
use mps_fem::voxel::{self, Options, Report};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

const EXAMPLES: &str = "Examples:
  mps-gen hulls/kvlcc2-like.stl --dp 0.025 -o ship.vtu
  mps-gen hull.stl --dp 0.01 --fill --origin 0 0 0 -o - | beam-props - --nodes 112 -o beam.csv
  mps-gen hull_mm.stl --scale 0.001 --rotate 0 0 90 --translate 5.5 0 -0.2 --dp 0.025 -o ship.vtu
  mps-gen half_hull.stl --mirror y --cap --dp 0.025 -o ship.vtu
  mps-gen check hull.stl
  mps-gen box --min 0 0 0 --max 0.5 0.2 0.1 --dp 0.01 --fill -o box.vtu
  mps-gen tank cases/dam-break-3d.toml -o tank.vtu

Lattice points are origin + (k + 1/2) dp, like the fluid solver's particles (tank.min + (k + 1/2) dp):
give --origin the tank's min corner so that body and fluid share one lattice.
Transforms apply in this order: --scale, --mirror, --fix-normals/--cap, --rotate (degrees about x,
then y, then z, about the origin), --translate.
Output kinds: 1 wall (the first dp below the surface, moved to --snap-depth), 2 dummy (the next
layers - 1), 3 interior (--fill); normal = outward unit normal of the nearest surface point.
Exit codes: 0 ok, 2 bad input (the message names the file, the defect and the option that fixes it),
1 failure (e.g. cannot write).";

#[derive(Parser)]
#[command(
    name = "mps-gen",
    version,
    about = "Voxelizes STL hulls into body-fitted wall and dummy particles (particle-set VTU) for mps-fem",
    after_help = EXAMPLES,
    args_conflicts_with_subcommands = true,
    subcommand_negates_reqs = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// The STL hull (ASCII or binary), or - for stdin.
    hull: Option<PathBuf>,
    #[command(flatten)]
    mesh: MeshArgs,
    #[command(flatten)]
    lattice: LatticeArgs,
}

#[derive(Subcommand)]
enum Command {
    /// Report on an STL without generating: triangles, bounding box, closed, oriented,
    /// open edges and the largest hole, degenerate and duplicate triangles, volume.
    /// Exits 2 if mps-gen would refuse the mesh (with the options given).
    Check {
        /// The STL (ASCII or binary), or - for stdin.
        hull: PathBuf,
        #[command(flatten)]
        mesh: MeshArgs,
    },
    /// A box body through the same generator.
    Box {
        /// Lower corner (m).
        #[arg(long, num_args = 3, value_names = ["X", "Y", "Z"], allow_negative_numbers = true, required = true)]
        min: Vec<f64>,
        /// Upper corner (m).
        #[arg(long, num_args = 3, value_names = ["X", "Y", "Z"], allow_negative_numbers = true, required = true)]
        max: Vec<f64>,
        #[command(flatten)]
        lattice: LatticeArgs,
    },
    /// The tank walls and fluid blocks of a case, exactly as mps-fem builds them.
    Tank {
        /// The case file (TOML).
        case: PathBuf,
        /// Output particle set (.vtu), or - for stdout.
        #[arg(short, long)]
        out: Option<PathBuf>,
        /// Body index written to the `body` array.
        #[arg(long, default_value_t = 0)]
        body: u32,
        /// ASCII arrays instead of base64 binary.
        #[arg(long)]
        ascii: bool,
        /// No summary on stderr.
        #[arg(short, long)]
        quiet: bool,
    },
}

#[derive(Clone, Copy, ValueEnum)]
enum Axis {
    X,
    Y,
    Z,
}

#[derive(Args, Clone)]
struct MeshArgs {
    /// Scale factor applied first (0.001 for a hull drawn in millimetres).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    scale: f64,
    /// Rotation in degrees about x, then y, then z (about the origin, after --scale).
    #[arg(long, num_args = 3, value_names = ["RX", "RY", "RZ"], allow_negative_numbers = true)]
    rotate: Option<Vec<f64>>,
    /// Translation (m), applied last.
    #[arg(long, num_args = 3, value_names = ["X", "Y", "Z"], allow_negative_numbers = true)]
    translate: Option<Vec<f64>>,
    /// Repair: close holes (an open deck) by triangulating their outline.
    #[arg(long)]
    cap: bool,
    /// Repair: complete a half hull open at the plane AXIS = 0 by its mirror image.
    #[arg(long, value_name = "AXIS")]
    mirror: Option<Axis>,
    /// Repair: orient triangles consistently, and outward.
    #[arg(long)]
    fix_normals: bool,
}

#[derive(Args, Clone)]
struct LatticeArgs {
    /// Lattice spacing (m).
    #[arg(long, allow_negative_numbers = true)]
    dp: Option<f64>,
    /// Output particle set (.vtu), or - for stdout.
    #[arg(short, long)]
    out: Option<PathBuf>,
    /// Wall + dummy layers [default: 4, the fluid solver's tank layers in 3D:
    /// ceil of the largest influence radius, 3.1 dp]
    #[arg(long)]
    layers: Option<usize>,
    /// Also the interior below the dummy layers (kind 3).
    #[arg(long)]
    fill: bool,
    /// Lattice origin: points at origin + (k + 1/2) dp.
    #[arg(long, num_args = 3, value_names = ["X", "Y", "Z"], allow_negative_numbers = true)]
    origin: Option<Vec<f64>>,
    /// Body index written to the `body` array.
    #[arg(long, default_value_t = 0)]
    body: u32,
    /// Depth below the surface, in dp, that wall particles are moved to
    /// (body fitting; 0 = on the surface).
    #[arg(long, default_value_t = 0.5)]
    snap_depth: f64,
    /// Leave wall particles on the lattice.
    #[arg(long)]
    no_snap: bool,
    /// ASCII arrays instead of base64 binary.
    #[arg(long)]
    ascii: bool,
    /// No summary or warnings on stderr.
    #[arg(short, long)]
    quiet: bool,
}

/// Exit 2 (bad input) or 1 (failure), with the message.
enum Fail {
    Input(String),
    Run(String),
}

fn three(v: &Option<Vec<f64>>) -> [f64; 3] {
    match v {
        Some(v) if v.len() == 3 => [v[0], v[1], v[2]],
        _ => [0.0; 3],
    }
}

fn prepare_of(m: &MeshArgs) -> Prepare {
    Prepare {
        scale: m.scale,
        mirror: m.mirror.map(|a| a as usize),
        fix_normals: m.fix_normals,
        cap: m.cap,
        rotate: three(&m.rotate),
        translate: three(&m.translate),
    }
}

fn options_of(l: &LatticeArgs, what: &str) -> Result<Options, Fail> {
    let dp = l.dp.ok_or_else(|| {
        Fail::Input(format!(
            "{what}: --dp DP (the lattice spacing, m) is required"
        ))
    })?;
    if !(dp.is_finite() && dp > 0.0) {
        return Err(Fail::Input(format!(
            "--dp {dp}: the spacing must be a positive number of metres"
        )));
    }
    let layers = l.layers.unwrap_or(4);
    if layers == 0 {
        return Err(Fail::Input(
            "--layers 0: at least the wall layer (1) is needed".into(),
        ));
    }
    if !(l.snap_depth.is_finite() && (0.0..=1.0).contains(&l.snap_depth)) {
        return Err(Fail::Input(format!(
            "--snap-depth {}: give a depth from 0 (on the surface) to 1 dp",
            l.snap_depth
        )));
    }
    let origin = three(&l.origin);
    if origin.iter().any(|x| !x.is_finite()) {
        return Err(Fail::Input("--origin: give finite numbers".into()));
    }
    Ok(Options {
        dp,
        layers,
        fill: l.fill,
        origin,
        body: l.body,
        snap_depth: (!l.no_snap).then_some(l.snap_depth),
    })
}

fn out_of(out: &Option<PathBuf>, what: &str) -> Result<PathBuf, Fail> {
    out.clone().ok_or_else(|| {
        Fail::Input(format!(
            "{what}: -o OUT.vtu (or -o - for stdout) is required"
        ))
    })
}

fn write(set: &ParticleSet, out: &Path, ascii: bool) -> Result<usize, Fail> {
    let text = set.write_vtu(ascii);
    let res = if out.as_os_str() == "-" {
        use std::io::Write;
        let mut o = std::io::stdout().lock();
        o.write_all(text.as_bytes()).and_then(|_| o.flush())
    } else {
        mps_fem::frame::write_atomic(out, text.as_bytes())
    };
    res.map_err(|e| Fail::Run(format!("cannot write {}: {e}", out.display())))?;
    Ok(text.len())
}

fn defect(file: &str, d: Defect) -> Fail {
    Fail::Input(format!("{file}: {d}"))
}

fn summary(
    name: &str,
    check: &stl::Check,
    opts: &Options,
    rep: &Report,
    out: &Path,
    bytes: usize,
    t: f64,
) {
    let dp = opts.dp;
    eprintln!(
        "mps-gen: {name}: {} triangles, closed, consistently oriented, volume {:.6} m^3, bounding box {} to {}",
        check.triangles,
        check.volume,
        stl::fmt3(check.min),
        stl::fmt3(check.max)
    );
    eprintln!(
        "mps-gen: lattice {} x {} x {} points of dp = {dp} m from {}; {} layers ({} wall + {} dummy){}",
        rep.lattice[0],
        rep.lattice[1],
        rep.lattice[2],
        stl::fmt3(rep.lattice_min),
        opts.layers,
        1,
        opts.layers - 1,
        if opts.fill { ", filled" } else { "" }
    );
    let c = rep.counts;
    eprintln!(
        "mps-gen: particles: {} wall, {} dummy, {} interior ({} in all), body {}",
        c[1],
        c[2],
        c[3],
        c[1] + c[2] + c[3],
        opts.body
    );
    let filled = rep.inside as f64 * dp.powi(3);
    eprintln!(
        "mps-gen: filled lattice: {} points x dp^3 = {filled:.6} m^3 against the mesh volume {:.6} m^3 ({:+.3} %)",
        rep.inside,
        rep.mesh_volume,
        100.0 * (filled / rep.mesh_volume - 1.0)
    );
    match opts.snap_depth {
        Some(s) => eprintln!(
            "mps-gen: body fitting: {} of {} wall particles moved to {s} dp below the surface (longest move {:.3} dp), {} left on the lattice to keep 0.5 dp spacing{}; minimum spacing {:.3} dp",
            rep.snapped,
            c[1],
            rep.max_move / dp,
            rep.snap_refused,
            if rep.snap_too_far > 0 {
                format!(", {} more than 0.5 dp from their target", rep.snap_too_far)
            } else {
                String::new()
            },
            rep.min_spacing / dp
        ),
        None => eprintln!("mps-gen: body fitting off (--no-snap): particles on the lattice"),
    }
    eprintln!(
        "mps-gen: wall areas: the mesh's {:.6} m^2 shared among the {} wall particles ({:.3} dp^2 each on average){}",
        rep.mesh_area,
        c[1],
        rep.mesh_area / (c[1].max(1) as f64 * dp * dp),
        if rep.unassigned_area > 0.0 {
            format!(
                "; {:.3e} m^2 found no wall particle within 3 dp (a sliver thinner than dp?)",
                rep.unassigned_area
            )
        } else {
            String::new()
        }
    );
    eprintln!(
        "mps-gen: wrote {} ({bytes} bytes) in {t:.2} s",
        if out.as_os_str() == "-" {
            "<stdout>".into()
        } else {
            out.display().to_string()
        }
    );
}

fn warn_report(rep: &Report, quiet: bool) {
    if quiet {
        return;
    }
    if rep.sign_disagreements > 0 {
        eprintln!(
            "mps-gen: warning: at {} inside points the surface's pseudo-normals say outside: the mesh may intersect itself",
            rep.sign_disagreements
        );
    }
    if rep.negative_winding > 0 {
        eprintln!(
            "mps-gen: warning: {} lattice points have a negative winding number (an inverted part?): left out",
            rep.negative_winding
        );
    }
}

fn run_mesh(
    name: &str,
    mesh: stl::Mesh,
    prep: &Prepare,
    lat: &LatticeArgs,
    start: Instant,
) -> Result<(), Fail> {
    let opts = options_of(lat, name)?;
    let out = out_of(&lat.out, name)?;
    let p = stl::prepare(mesh, prep).map_err(|d| defect(name, d))?;
    if !lat.quiet {
        for w in &p.warnings {
            eprintln!("mps-gen: warning: {name}: {w}");
        }
        let largest = (0..3)
            .map(|a| p.check.max[a] - p.check.min[a])
            .fold(0.0, f64::max);
        if largest > 100.0 {
            eprintln!(
                "mps-gen: warning: {name}: the largest extent is {largest:.1} m: if the hull was drawn in millimetres, use --scale 0.001"
            );
        }
    }
    let (set, rep) =
        voxel::generate(&p.mesh, &opts).map_err(|e| Fail::Input(format!("{name}: {e}")))?;
    if set.is_empty() {
        return Err(Fail::Input(format!(
            "{name}: no lattice point lies inside the mesh (dp = {} m against an extent of {}): use a smaller --dp",
            opts.dp,
            stl::fmt3([0, 1, 2].map(|a| p.check.max[a] - p.check.min[a]))
        )));
    }
    set.validate()
        .map_err(|e| Fail::Run(format!("{name}: internal error, the set is invalid: {e}")))?;
    let bytes = write(&set, &out, lat.ascii)?;
    warn_report(&rep, lat.quiet);
    if !lat.quiet {
        summary(
            name,
            &p.check,
            &opts,
            &rep,
            &out,
            bytes,
            start.elapsed().as_secs_f64(),
        );
    }
    Ok(())
}

fn run(cli: Cli) -> Result<(), Fail> {
    let start = Instant::now();
    match cli.command {
        None => {
            let hull = cli.hull.ok_or_else(|| {
                Fail::Input(
                    "no hull given: mps-gen HULL.stl --dp DP -o OUT.vtu (see --help)".into(),
                )
            })?;
            let name = stl::display_name(&hull);
            let loaded = stl::read_path(&hull).map_err(Fail::Input)?;
            if !cli.lattice.quiet {
                for w in &loaded.warnings {
                    eprintln!("mps-gen: warning: {name}: {w}");
                }
            }
            run_mesh(
                &name,
                loaded.mesh,
                &prepare_of(&cli.mesh),
                &cli.lattice,
                start,
            )
        }
        Some(Command::Box { min, max, lattice }) => {
            let (lo, hi) = ([min[0], min[1], min[2]], [max[0], max[1], max[2]]);
            if (0..3).any(|a| !(lo[a].is_finite() && hi[a].is_finite() && hi[a] > lo[a])) {
                return Err(Fail::Input(format!(
                    "box: --min {lo:?} --max {hi:?}: each max must be finite and above its min"
                )));
            }
            run_mesh(
                "box",
                stl::box_mesh(lo, hi),
                &Prepare::default(),
                &lattice,
                start,
            )
        }
        Some(Command::Check { hull, mesh }) => {
            let name = stl::display_name(&hull);
            let loaded = stl::read_path(&hull).map_err(Fail::Input)?;
            let mut raw = loaded.mesh.clone();
            if mesh.scale.is_finite() && mesh.scale > 0.0 && mesh.scale != 1.0 {
                raw.transform(mesh.scale, [0.0; 3], [0.0; 3]);
            }
            println!("file: {name}");
            println!(
                "format: {}",
                match loaded.format {
                    stl::Format::Ascii => "ASCII STL",
                    stl::Format::Binary => "binary STL",
                }
            );
            for w in &loaded.warnings {
                println!("warning: {w}");
            }
            print!("{}", raw.check().report());
            let prep = prepare_of(&mesh);
            match stl::prepare(loaded.mesh, &prep) {
                Ok(p) => {
                    for w in &p.warnings {
                        println!("note: {w}");
                    }
                    if prep != Prepare::default() {
                        println!("after the options given:");
                        print!("{}", p.check.report());
                    }
                    println!("verdict: ready: mps-gen can fill it");
                    Ok(())
                }
                Err(d) => {
                    println!("verdict: refused: {d}");
                    Err(defect(&name, d))
                }
            }
        }
        Some(Command::Tank {
            case,
            out,
            body,
            ascii,
            quiet,
        }) => {
            let out = out_of(&out, "tank")?;
            let c = Case::load(&case).map_err(|e| Fail::Input(e.to_string()))?;
            let set = voxel::scene_set(&c, &case, body).map_err(|e| Fail::Input(e.to_string()))?;
            let bytes = write(&set, &out, ascii)?;
            if !quiet {
                let k = set.count_by_kind();
                eprintln!(
                    "mps-gen: {}: {}D tank, dp = {} m: {} fluid, {} wall, {} dummy ({} in all); wrote {} ({bytes} bytes)",
                    case.display(),
                    c.simulation.dimension,
                    set.dp,
                    k[kind::FLUID as usize],
                    k[kind::WALL as usize],
                    k[kind::DUMMY as usize],
                    set.len(),
                    if out.as_os_str() == "-" { "<stdout>".into() } else { out.display().to_string() }
                );
            }
            Ok(())
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match std::panic::catch_unwind(move || run(cli)) {
        Ok(Ok(())) => ExitCode::SUCCESS,
        Ok(Err(Fail::Input(m))) => {
            eprintln!("mps-gen: error: {m}");
            ExitCode::from(2)
        }
        Ok(Err(Fail::Run(m))) => {
            eprintln!("mps-gen: error: {m}");
            ExitCode::from(1)
        }
        Err(_) => {
            eprintln!("mps-gen: internal error (a bug: please report it with the input)");
            ExitCode::from(1)
        }
    }
}
