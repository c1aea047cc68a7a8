//! mps-fem: runs and checks cases. The physics lives in the `mps_fem` library.

use clap::{Parser, Subcommand};
use mps_fem::case::{Case, CaseError};
use mps_fem::run::{self, Outcome, RunOptions};
use mps_fem::state::Simulation;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "mps-fem",
    version,
    about = "MPS-FEM hydroelastic solver (Zhang, Zhao & Wan 2022): runs and checks cases",
    after_help = "Examples:\n  mps-fem check cases/dam-break-2d.toml\n  mps-fem run cases/dam-break-2d.toml --out runs/db2d\n  mps-fem run cases/dam-break-2d.toml --out runs/db2d-fine --dp 0.002 --threads 2\n  mps-fem bench"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Validate a case without running it: particle counts, time step, Courant number, memory.
    Check {
        case: PathBuf,
        /// Override simulation.dp (m).
        #[arg(long)]
        dp: Option<f64>,
    },
    /// Run a case into a run folder.
    Run {
        case: PathBuf,
        /// The run folder (created; must not hold a run already).
        #[arg(long, short)]
        out: PathBuf,
        /// Override simulation.dp (m).
        #[arg(long)]
        dp: Option<f64>,
        /// Override simulation.end_time (s).
        #[arg(long)]
        end: Option<f64>,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// No progress on stderr.
        #[arg(long, short)]
        quiet: bool,
        /// Every node of every elastic body in nodes.csv (default: the case's output_nodes).
        #[arg(long)]
        all_nodes: bool,
    },
    /// Benchmark the fluid step on 2D and 3D scenes of 1e4 and 1e5 particles, then the structural step.
    Bench {
        /// Also 1e6 particles (minutes, several GiB).
        #[arg(long)]
        large: bool,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Timed steps per scene.
        #[arg(long, default_value_t = 20)]
        steps: usize,
        /// Only these dimensions (2, 3 or both).
        #[arg(long, value_delimiter = ',', default_values_t = vec![2, 3])]
        dims: Vec<usize>,
        /// Only the structural steps (hexahedral box, ship beam).
        #[arg(long)]
        structures: bool,
        /// Internal: run one scene DIM,PARTICLES and print its figures as JSON.
        #[arg(long, value_delimiter = ',', num_args = 1, hide = true)]
        scene: Option<Vec<usize>>,
    },
}

/// Loads a case and applies command-line overrides (validated again).
fn load(path: &Path, dp: Option<f64>, end: Option<f64>) -> Result<(Case, String), CaseError> {
    let mut case = Case::load(path)?;
    if dp.is_some() || end.is_some() {
        if let Some(dp) = dp {
            case.simulation.dp = Some(dp);
        }
        if let Some(end) = end {
            case.simulation.end_time = end;
        }
        let text = toml::to_string(&case).expect("a case serialises");
        case = Case::parse(&text, path).map_err(|mut e| {
            e.message.push_str(" (after the command-line overrides)");
            e
        })?;
    }
    let text = toml::to_string(&case).expect("a case serialises");
    Ok((case, text))
}

fn set_threads(threads: Option<usize>) -> usize {
    if let Some(t) = threads {
        if t > 0 {
            let _ = rayon::ThreadPoolBuilder::new()
                .num_threads(t)
                .build_global();
        }
    }
    rayon::current_num_threads()
}

fn check<const D: usize>(case: &Case, path: &Path) -> Result<(), CaseError> {
    let sim = Simulation::<D>::from_case(case, path)?;
    for w in &sim.coupling.warnings {
        eprintln!("{w}");
    }
    let dt = sim.dt;
    println!("case        {}", path.display());
    if sim.fluid.is_some() {
        let [f, w, d] = sim.counts();
        println!("dimension   {D}D, dp = {} m", case.dp());
        println!(
            "particles   {} total: fluid {f}, wall {w}, dummy {d}",
            f + w + d
        );
    } else {
        println!("dimension   {D}D, structures only (no fluid)");
    }
    println!("time step   {:e} s ({:?})", dt, sim.control);
    if sim.fluid.is_some() {
        println!(
            "courant     {:.3} (u dt / dp with the speed estimate u = sqrt(2 g H) + initial speed = {:.3} m/s; limit mps.courant_max = {})",
            sim.speed_estimate * dt / case.dp(),
            sim.speed_estimate,
            case.mps.courant_max
        );
    }
    for b in &sim.bodies {
        let what = match &b.elastic {
            None => "rigid".to_string(),
            Some(e) => format!(
                "{}, {} nodes, {} DOFs ({} free)",
                b.kind_name(),
                e.model.n_nodes(),
                e.model.n_dofs(),
                e.free.len()
            ),
        };
        println!(
            "body        {}: {what}, mass {:.6} kg, cg {:?}",
            b.name,
            b.rigid.mass,
            b.rigid.position.as_slice()[..D].to_vec()
        );
    }
    println!(
        "steps       about {}",
        (case.simulation.end_time / dt).ceil()
    );
    println!(
        "frames      {}",
        (case.simulation.end_time / case.simulation.output_interval).floor() as u64 + 1
    );
    println!(
        "memory      about {:.1} MiB",
        sim.memory_estimate() as f64 / 1048576.0
    );
    println!("probes      {}", sim.probe_names().len());
    println!("ok");
    Ok(())
}

fn run_case<const D: usize>(
    case: &Case,
    path: &Path,
    text: String,
    out: &Path,
    quiet: bool,
    threads: usize,
    all_nodes: bool,
) -> ExitCode {
    let mut sim = match Simulation::<D>::from_case(case, path) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    if let Err(e) = run::prepare_folder(out) {
        eprintln!("error: {e}");
        return ExitCode::from(2);
    }
    let opts = RunOptions {
        quiet,
        case_text: text,
        case_path: path.to_owned(),
        threads,
        all_nodes,
    };
    match run::run(&mut sim, out, &opts) {
        Ok(Outcome::Finished) => {
            if !quiet {
                eprintln!("finished: {} steps; results in {}", sim.step, out.display());
            }
            ExitCode::SUCCESS
        }
        Ok(Outcome::Stopped(m)) => {
            eprintln!(
                "error: run stopped: {m}\nframes written so far are intact in {}",
                out.join("frames").display()
            );
            ExitCode::from(1)
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Check { case, dp } => {
            let res = load(&case, dp, None).and_then(|(c, _)| match c.simulation.dimension {
                2 => check::<2>(&c, &case),
                _ => check::<3>(&c, &case),
            });
            match res {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(2)
                }
            }
        }
        Command::Run {
            case,
            out,
            dp,
            end,
            threads,
            quiet,
            all_nodes,
        } => {
            let threads = set_threads(threads);
            let (c, text) = match load(&case, dp, end) {
                Ok(v) => v,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(2);
                }
            };
            match c.simulation.dimension {
                2 => run_case::<2>(&c, &case, text, &out, quiet, threads, all_nodes),
                _ => run_case::<3>(&c, &case, text, &out, quiet, threads, all_nodes),
            }
        }
        Command::Bench {
            large,
            threads,
            steps,
            dims,
            structures,
            scene,
        } => {
            let threads = set_threads(threads);
            match scene.as_deref() {
                Some([d, n]) => {
                    let row = if *d == 2 {
                        mps_fem::bench::bench_one::<2>(*n, steps)
                    } else {
                        mps_fem::bench::bench_one::<3>(*n, steps)
                    };
                    println!("{}", serde_json::to_string(&row).expect("a row serialises"));
                }
                Some(_) => {
                    eprintln!("error: --scene takes DIM,PARTICLES");
                    return ExitCode::from(2);
                }
                None => {
                    if !structures {
                        mps_fem::bench::run(large, steps, &dims, threads);
                    }
                    mps_fem::bench::bench_structures(steps.max(20));
                }
            }
            ExitCode::SUCCESS
        }
    }
}
