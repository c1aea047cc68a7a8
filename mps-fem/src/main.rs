//! mps-fem: runs and checks cases. The physics lives in the `mps_fem` library.

use clap::{Parser, Subcommand};
use mps_fem::case::{Case, CaseError};
use mps_fem::checkpoint;
use mps_fem::comm::{Comm, Serial};
use mps_fem::run::{self, Outcome, RunOptions};
use mps_fem::state::Simulation;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

#[derive(Parser)]
#[command(
    name = "mps-fem",
    version,
    about = "MPS-FEM hydroelastic solver (Zhang, Zhao & Wan 2022): runs and checks cases",
    after_help = "Examples:\n  mps-fem check cases/dam-break-2d.toml\n  mps-fem run cases/dam-break-2d.toml --out runs/db2d\n  mps-fem run cases/dam-break-2d.toml --out runs/db2d-fine --dp 0.002 --threads 2\n  mps-fem run cases/dam-break-2d.toml --out runs/db2d --checkpoint-every 500\n  mps-fem resume runs/db2d\n  mps-fem study cases/dam-break-2d.toml --out runs/study --dp 0.0073,0.00487,0.00365\n  mps-fem bench"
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
        /// A study.csv of this case (`mps-fem study`): advise when dp is
        /// finer than the study shows is needed (the coarsest dp within
        /// 10 % or 1 point of the best error).
        #[arg(long)]
        study: Option<PathBuf>,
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
        #[command(flatten)]
        going: Going,
        /// Every node of every elastic body in nodes.csv (default: the case's output_nodes).
        #[arg(long)]
        all_nodes: bool,
    },
    /// Continue a run from the newest whole checkpoint in its run folder.
    #[command(
        after_help = "Examples:\n  mps-fem resume runs/db2d\n  mps-fem resume runs/db2d --end 4.0 --threads 2\n\nThe CSVs are cut back to the checkpoint's rows and the frames after it are written again: the continued run is bit for bit the run that was not interrupted. A damaged newest checkpoint is skipped with a warning."
    )]
    Resume {
        /// The run folder (holds case.toml and checkpoints/).
        dir: PathBuf,
        #[command(flatten)]
        going: Going,
    },
    /// Speed against accuracy: run a case at every combination of the given dp, PPE tolerances and Courant numbers (each run a child `mps-fem run` into OUT/<label>), then OUT/study.csv (error against the case's reference, wall time, particles, peak memory per run) and OUT/study.png (error against wall time).
    #[command(after_help = STUDY_HELP)]
    Study {
        /// The case file (TOML).
        case: PathBuf,
        /// The study folder (created): a run folder per run, study.csv, study.png.
        #[arg(long, short)]
        out: PathBuf,
        /// Particle spacings (m), comma-separated (default: the case's).
        #[arg(long, value_name = "DP,DP,...")]
        dp: Option<String>,
        /// PPE relative tolerances, comma-separated (default: the case's mps.ppe_tolerance).
        #[arg(long, value_name = "TOL,...")]
        ppe_tolerance: Option<String>,
        /// Courant numbers, comma-separated: an adaptive step at each (default: the case's step).
        #[arg(long, value_name = "C,...")]
        courant: Option<String>,
        /// Override simulation.end_time (s) of every run.
        #[arg(long)]
        end: Option<f64>,
        /// Worker threads of each run (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// The error: front, plate, wedge or crest (default: the one that fits the case).
        #[arg(long)]
        metric: Option<String>,
        /// The shared reference folder (default: shared/reference beside an ancestor of the case file or of the working directory).
        #[arg(long, value_name = "DIR")]
        reference_dir: Option<PathBuf>,
        /// No progress lines on stderr.
        #[arg(long, short)]
        quiet: bool,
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
        /// Only the memory bandwidth: a STREAM-like triad against the PPE's
        /// matrix product and solve on the 2D scene of 1e5 particles.
        #[arg(long)]
        memory: bool,
        /// Internal: run one scene DIM,PARTICLES and print its figures as JSON.
        #[arg(long, value_delimiter = ',', num_args = 1, hide = true)]
        scene: Option<Vec<usize>>,
        /// Store the PPE matrix as its upper triangle in every scene (as
        /// `mps.ppe_upper_triangle = true`): less memory, slower steps.
        #[arg(long)]
        ppe_upper_triangle: bool,
        /// Size the scenes by their fluid particles (1e4, 1e5, 1e6 fluid)
        /// instead of all particles: a small 3D scene is mostly walls.
        #[arg(long)]
        count_fluid: bool,
    },
}

const STUDY_HELP: &str = "\
Examples:
  mps-fem study cases/dam-break-2d.toml --out runs/study-db --dp 0.0073,0.00487,0.00365
  mps-fem study cases/dam-break-2d.toml --out runs/study-tol --dp 0.0073 --ppe-tolerance 1e-7,1e-5 --courant 0.2,0.3
  mps-fem study cases/wedge.toml --out runs/study-wedge --dp 0.01,0.008 --threads 2
  mps-fem study cases/hydrostatic-plate.toml --out runs/study-plate --dp 0.04,0.02 --metric plate

Metrics (errors in percent, magnitudes):
  front  dam break (no bodies): surge front, worst and mean over T in (0, 2.5] against
         Koshizuka & Oka (pysph and DualSPHysics digitizations in the reference folder)
  plate  a fixed beam with node `mid` under still water: mid-span deflection against
         -g (rho H + rho_s A) L^4 / (384 E I) and the pressure on it against rho g H,
         means over the last 30 % of the run
  wedge  a body with pressure probes A, C, D: peak pressures (50 us average, t <= 2.2 ms)
         against Table 1 (paper_table1_wedge_peak_pressure.csv), with the paper's own
         errors at the same dp where the table has them
  crest  a solitary [wave_maker]: crest height 1 m from the piston and 0.5 m before the
         damping zone, and the arrival there, against KdV
Runs are labelled by their values (dp0.0073_tol1e-7_c0.2); a run given --ppe-tolerance or
--courant runs an edited copy of the case, OUT/<label>.toml. A failed run is a row with
its status; the study then exits 1. The chart needs `post` beside mps-fem.";

/// The options `run` and `resume` share.
#[derive(clap::Args)]
struct Going {
    /// Override simulation.end_time (s); on resume, after the checkpoint's time.
    #[arg(long)]
    end: Option<f64>,
    /// Worker threads (default: all cores); the results do not depend on it.
    #[arg(long)]
    threads: Option<usize>,
    /// No progress on stderr.
    #[arg(long, short)]
    quiet: bool,
    /// A checkpoint every N steps (overrides simulation.checkpoint_every_steps).
    #[arg(long, value_name = "N")]
    checkpoint_every: Option<u64>,
}

/// Command-line overrides of a case.
#[derive(Default)]
struct Overrides {
    dp: Option<f64>,
    end: Option<f64>,
    checkpoint_every: Option<u64>,
}

/// Loads a case and applies command-line overrides (validated again).
fn load(path: &Path, o: &Overrides) -> Result<(Case, String), CaseError> {
    overridden(Case::load(path)?, path, o)
}

fn overridden(mut case: Case, path: &Path, o: &Overrides) -> Result<(Case, String), CaseError> {
    if o.dp.is_some() || o.end.is_some() || o.checkpoint_every.is_some() {
        if let Some(dp) = o.dp {
            case.simulation.dp = Some(dp);
        }
        if let Some(end) = o.end {
            case.simulation.end_time = end;
        }
        if let Some(n) = o.checkpoint_every {
            case.simulation.checkpoint_every_steps = Some(n);
        }
        let text = toml::to_string(&case).expect("a case serialises");
        case = Case::parse(&text, path).map_err(|mut e| {
            e.message.push_str(" (after the command-line overrides)");
            e
        })?;
    }
    case.check_memory(path, mps_fem::state::memory_available())?;
    let text = toml::to_string(&case).expect("a case serialises");
    Ok((case, text))
}

/// Sets the worker count (default: all cores) and runs `f` on one of the
/// workers. From outside the pool each of a step's few hundred parallel
/// loops is injected into it while the caller blocks on a latch; on a
/// worker they start without that round trip (the 2D 1 m dam break runs
/// about 17 % faster, to the same bytes).
fn on_workers<R: Send>(threads: Option<usize>, f: impl FnOnce(usize) -> R + Send) -> R {
    let n = set_threads(threads);
    rayon::scope(|_| f(n))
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

fn check<const D: usize>(case: &Case, path: &Path, study: Option<&Path>) -> Result<(), CaseError> {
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
        let dofs = b.rigid.free_dofs();
        let moves = if b.rigid.prescribed.is_some() {
            "prescribed motion".to_string()
        } else if dofs.is_empty() {
            "held fixed".to_string()
        } else {
            format!("rigid DOFs {}", dofs.join(" "))
        };
        let what = match &b.elastic {
            None => format!("rigid (no FEM), {moves}"),
            Some(e) => format!(
                "{}, {} nodes, {} DOFs ({} free), {moves}",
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
    let mut advice = mps_fem::advice::advise(case, &sim);
    if let Some(study) = study {
        let dp = mps_fem::advice::dp_from_study(case.dp(), study).map_err(|message| CaseError {
            file: study.to_owned(),
            field: String::new(),
            message: format!(
                "{} (the --study file)",
                message
                    .strip_prefix(&format!("{}: ", study.display()))
                    .unwrap_or(&message)
            ),
        })?;
        advice.extend(dp);
    }
    for a in advice {
        println!("advice      {a}");
    }
    println!("ok");
    Ok(())
}

/// What keeps MPI initialised (finalised when it drops, on the main thread).
#[cfg(feature = "mpi")]
type MpiGuard = Option<mpi::environment::Universe>;
#[cfg(not(feature = "mpi"))]
type MpiGuard = ();

/// The number of ranks a launcher (mpirun, srun, mpiexec) started, if any.
fn launched_ranks() -> Option<usize> {
    ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE"]
        .iter()
        .find_map(|v| std::env::var(v).ok()?.parse().ok())
}

/// The ranks this process runs among: MPI's world when a launcher started
/// it (with the `mpi` feature), else one process alone. Several ranks of
/// a build without MPI would each run the whole case into the same
/// folder: refused.
fn world() -> Result<(MpiGuard, Box<dyn Comm>), String> {
    let ranks = launched_ranks().unwrap_or(1);
    #[cfg(feature = "mpi")]
    if launched_ranks().is_some() {
        return match mps_fem::comm::Mpi::init() {
            Some((u, c)) => Ok((Some(u), Box::new(c))),
            None => Err("MPI could not be initialised".into()),
        };
    }
    if ranks > 1 {
        return Err(format!(
            "started as one of {ranks} MPI ranks, but this mps-fem was built without MPI: \
             build it with `cargo build --release --features mpi` (README, \"Beyond one machine\") \
             or run it without mpirun"
        ));
    }
    Ok((MpiGuard::default(), Box::new(Serial)))
}

/// Where a rank writes: the run folder on rank 0; on the others a scratch
/// folder for their copies of the log and CSVs (every rank runs the same
/// loop so that the collective calls line up; frames and checkpoints are
/// gathered to rank 0), removed when the run ends.
fn rank_folder<const D: usize>(sim: &Simulation<D>, out: &Path) -> PathBuf {
    match &sim.slabs {
        Some(s) if s.rank() > 0 => {
            std::env::temp_dir().join(format!("mps-fem-rank{}-{}", s.rank(), std::process::id()))
        }
        _ => out.to_owned(),
    }
}

/// Spreads `sim` over `comm`'s ranks; a refusal (the case cannot run
/// decomposed) is the same on every rank.
fn distributed<const D: usize>(sim: &mut Simulation<D>, comm: Box<dyn Comm>) -> Result<(), String> {
    let rank = comm.rank();
    sim.distribute(comm)
        .map_err(|e| if rank == 0 { e } else { String::new() })
}

#[allow(clippy::too_many_arguments)]
fn run_case<const D: usize>(
    case: &Case,
    path: &Path,
    text: String,
    out: &Path,
    quiet: bool,
    threads: usize,
    all_nodes: bool,
    comm: Box<dyn Comm>,
) -> ExitCode {
    let mut sim = match Simulation::<D>::from_case(case, path) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    if let Err(e) = distributed(&mut sim, comm) {
        if !e.is_empty() {
            eprintln!("error: {}: {e}", path.display());
        }
        return ExitCode::from(2);
    }
    let root = sim.is_root();
    let dir = rank_folder(&sim, out);
    let prepared = run::prepare_folder(&dir);
    if sim.any_rank(prepared.is_err()) {
        if let Err(e) = prepared {
            eprintln!("error: {e}");
        }
        return ExitCode::from(2);
    }
    let quiet = quiet || !root;
    let opts = RunOptions {
        quiet,
        threads,
        all_nodes,
        interrupt: interrupt_flag(),
        ..RunOptions::new(case, text, path)
    };
    let res = run::run(&mut sim, &dir, &opts);
    if !root {
        let _ = std::fs::remove_dir_all(&dir);
    }
    report(res, &sim, out, quiet)
}

/// A flag that SIGINT (Ctrl-C) and SIGTERM set: the run writes a
/// checkpoint and stops. A second signal ends the process at once.
fn interrupt_flag() -> Arc<AtomicBool> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [SIGINT, SIGTERM] {
        let _ = signal_hook::flag::register_conditional_shutdown(sig, 130, flag.clone());
        let _ = signal_hook::flag::register(sig, flag.clone());
    }
    flag
}

/// The message and exit code of a run's end.
fn report<const D: usize>(
    res: std::io::Result<Outcome>,
    sim: &Simulation<D>,
    out: &Path,
    quiet: bool,
) -> ExitCode {
    match res {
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
        Ok(Outcome::Interrupted) => {
            eprintln!(
                "interrupted at step {} (t = {:.6} s): checkpoint written; continue with `mps-fem resume {}`",
                sim.step,
                sim.time,
                out.display()
            );
            ExitCode::from(130)
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}

/// The newest checkpoint of `dir` whose file is whole, with its bytes;
/// damaged ones are skipped with a warning.
fn newest_checkpoint(dir: &Path) -> Result<(PathBuf, Vec<u8>, checkpoint::Header), String> {
    let all = checkpoint::list(dir);
    for (_, path) in &all {
        let res = std::fs::read(path)
            .map_err(|e| e.to_string())
            .and_then(|b| {
                checkpoint::decode_header(&b)
                    .map(|(h, _)| (b, h))
                    .map_err(|e| e.0)
            });
        match res {
            Ok((b, h)) => return Ok((path.clone(), b, h)),
            Err(e) => eprintln!("warning: skipping {}: {e}", path.display()),
        }
    }
    Err(format!(
        "{}: {}; a run writes them every simulation.checkpoint_every_steps steps (run --checkpoint-every N) and every {} minutes",
        checkpoint::folder(dir).display(),
        if all.is_empty() { "no checkpoint" } else { "no whole checkpoint" },
        run::DEFAULT_CHECKPOINT_MINUTES
    ))
}

fn resume(dir: &Path, o: &Overrides, threads: usize, quiet: bool, comm: Box<dyn Comm>) -> ExitCode {
    let end = o.end;
    let bad = |m: String| {
        eprintln!("error: {m}");
        ExitCode::from(2)
    };
    let case_file = dir.join("case.toml");
    let text = match std::fs::read_to_string(&case_file) {
        Ok(t) => t,
        Err(e) => {
            return bad(format!(
                "{}: {e}: not a run folder (give the --out folder of `mps-fem run`)",
                case_file.display()
            ))
        }
    };
    let (cp, bytes, header) = match newest_checkpoint(dir) {
        Ok(v) => v,
        Err(m) => return bad(m),
    };
    // Relative file references resolve against the case as first read.
    let case_path = PathBuf::from(&header.case_path);
    let case = match Case::parse(&text, &case_path).and_then(|c| {
        overridden(
            c,
            &case_path,
            &Overrides {
                end,
                ..Overrides::default()
            },
        )
    }) {
        Ok((c, _)) => c,
        Err(e) => return bad(format!("{}: {e}", case_file.display())),
    };
    if checkpoint::case_fingerprint(&case) != header.case {
        return bad(format!(
            "{}: written by another case than {}: resume the run folder the checkpoint came from",
            cp.display(),
            case_file.display()
        ));
    }
    if end.is_some_and(|t| t <= header.time) {
        return bad(format!(
            "--end {} is not after the checkpoint's time {} s ({})",
            end.unwrap_or_default(),
            header.time,
            cp.display()
        ));
    }
    let text = toml::to_string(&case).expect("a case serialises");
    match case.simulation.dimension {
        2 => resume_case::<2>(&case, text, dir, &cp, &bytes, &header, threads, quiet, comm),
        _ => resume_case::<3>(&case, text, dir, &cp, &bytes, &header, threads, quiet, comm),
    }
}

#[allow(clippy::too_many_arguments)]
fn resume_case<const D: usize>(
    case: &Case,
    text: String,
    dir: &Path,
    cp: &Path,
    bytes: &[u8],
    header: &checkpoint::Header,
    threads: usize,
    quiet: bool,
    comm: Box<dyn Comm>,
) -> ExitCode {
    let case_path = PathBuf::from(&header.case_path);
    let mut sim = match Simulation::<D>::from_case(case, &case_path) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    // The warnings of building the case were logged by the first run.
    sim.coupling.warnings.clear();
    if let Err(e) = checkpoint::restore(bytes, &mut sim) {
        eprintln!("error: {}: {e}", cp.display());
        return ExitCode::from(2);
    }
    // A checkpoint holds the whole domain: any number of ranks goes on.
    if let Err(e) = distributed(&mut sim, comm) {
        if !e.is_empty() {
            eprintln!("error: {}: {e}", cp.display());
        }
        return ExitCode::from(2);
    }
    let root = sim.is_root();
    let quiet = quiet || !root;
    let run_dir = rank_folder(&sim, dir);
    if !root {
        let _ = std::fs::create_dir_all(run_dir.join("frames"));
    }
    if !quiet {
        eprintln!(
            "resuming {} from step {} (t = {:.6} s)",
            dir.display(),
            header.step,
            header.time
        );
    }
    let opts = RunOptions {
        quiet,
        threads,
        all_nodes: header.all_nodes,
        interrupt: interrupt_flag(),
        ..RunOptions::new(case, text, &case_path)
    };
    let res = run::resume(&mut sim, &run_dir, &opts, header);
    if !root {
        let _ = std::fs::remove_dir_all(&run_dir);
    }
    report(res, &sim, dir, quiet)
}

/// `mps-fem study`: check everything, run every point, write the table
/// and the chart.
fn study(req: &mps_fem::study::Request, quiet: bool) -> ExitCode {
    use mps_fem::study;
    let exe = match std::env::current_exe() {
        Ok(e) => e,
        Err(e) => {
            eprintln!("error: cannot find this program to run the cases: {e}");
            return ExitCode::from(1);
        }
    };
    let (points, opts) = match study::prepare(req, exe) {
        Ok(v) => v,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    if !quiet {
        eprintln!(
            "study: {} runs of {} into {}, metric {}",
            points.len(),
            req.case_path.display(),
            req.out.display(),
            opts.metric.name()
        );
    }
    let rows = match study::run_all(&points, &opts, |k, n, row| {
        if !quiet {
            eprintln!("{}", study::progress_line(k, n, row, opts.metric));
        }
    }) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    print!("{}", study::markdown(&rows, opts.metric));
    let csv = req.out.join("study.csv");
    let chart = study::chart(&opts);
    match &chart {
        Ok(png) if !quiet => eprintln!("wrote {} and {}", csv.display(), png.display()),
        Ok(_) => {}
        Err(e) => eprintln!(
            "error: {} not drawn: {e}",
            req.out.join("study.png").display()
        ),
    }
    let failed = rows.iter().filter(|r| r.failed).count();
    if failed > 0 {
        eprintln!(
            "error: {failed} of {} runs failed (see the status column of {})",
            rows.len(),
            csv.display()
        );
    }
    if failed > 0 || chart.is_err() {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    }
}

fn main() -> ExitCode {
    mps_fem::memory::return_large_blocks();
    let cli = Cli::parse();
    match cli.command {
        Command::Check { case, dp, study } => {
            let o = Overrides {
                dp,
                ..Overrides::default()
            };
            let res = load(&case, &o).and_then(|(c, _)| match c.simulation.dimension {
                2 => check::<2>(&c, &case, study.as_deref()),
                _ => check::<3>(&c, &case, study.as_deref()),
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
            going:
                Going {
                    end,
                    threads,
                    quiet,
                    checkpoint_every,
                },
            all_nodes,
        } => {
            let o = Overrides {
                dp,
                end,
                checkpoint_every,
            };
            let (c, text) = match load(&case, &o) {
                Ok(v) => v,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(2);
                }
            };
            let (_mpi, comm) = match world() {
                Ok(w) => w,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(2);
                }
            };
            on_workers(threads, |threads| match c.simulation.dimension {
                2 => run_case::<2>(&c, &case, text, &out, quiet, threads, all_nodes, comm),
                _ => run_case::<3>(&c, &case, text, &out, quiet, threads, all_nodes, comm),
            })
        }
        Command::Resume {
            dir,
            going:
                Going {
                    end,
                    threads,
                    quiet,
                    checkpoint_every,
                },
        } => {
            let o = Overrides {
                end,
                checkpoint_every,
                ..Overrides::default()
            };
            let (_mpi, comm) = match world() {
                Ok(w) => w,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(2);
                }
            };
            on_workers(threads, |threads| resume(&dir, &o, threads, quiet, comm))
        }
        Command::Study {
            case,
            out,
            dp,
            ppe_tolerance,
            courant,
            end,
            threads,
            metric,
            reference_dir,
            quiet,
        } => study(
            &mps_fem::study::Request {
                case_path: &case,
                out: &out,
                dp: dp.as_deref(),
                ppe_tolerance: ppe_tolerance.as_deref(),
                courant: courant.as_deref(),
                end,
                threads,
                metric: metric.as_deref(),
                reference_dir: reference_dir.as_deref(),
            },
            quiet,
        ),
        Command::Bench {
            large,
            threads,
            steps,
            dims,
            structures,
            memory,
            scene,
            ppe_upper_triangle,
            count_fluid,
        } => on_workers(threads, |threads| {
            let by = if count_fluid {
                mps_fem::bench::Count::Fluid
            } else {
                mps_fem::bench::Count::Particles
            };
            bench(
                large,
                by,
                steps,
                &dims,
                structures,
                memory,
                scene.as_deref(),
                threads,
                ppe_upper_triangle,
            )
        }),
    }
}

/// `mps-fem bench`: one scene (`--scene`, the child a scene runs in) or all.
#[allow(clippy::too_many_arguments)]
fn bench(
    large: bool,
    by: mps_fem::bench::Count,
    steps: usize,
    dims: &[usize],
    structures: bool,
    memory: bool,
    scene: Option<&[usize]>,
    threads: usize,
    upper: bool,
) -> ExitCode {
    match scene {
        Some([d, n]) => {
            let row = if *d == 2 {
                mps_fem::bench::bench_one::<2>(*n, by, steps, upper)
            } else {
                mps_fem::bench::bench_one::<3>(*n, by, steps, upper)
            };
            println!("{}", serde_json::to_string(&row).expect("a row serialises"));
        }
        Some(_) => {
            eprintln!("error: --scene takes DIM,PARTICLES");
            return ExitCode::from(2);
        }
        None => {
            if !structures && !memory {
                mps_fem::bench::run(large, by, steps, dims, threads, upper);
            }
            if !memory {
                mps_fem::bench::bench_structures(steps.max(20));
            }
            if memory || !structures {
                // 3 arrays of 32 MB: far beyond the caches.
                let b = mps_fem::bandwidth::measure(100_000, 1 << 22, steps.max(5), upper);
                mps_fem::bandwidth::print(&b);
            }
        }
    }
    ExitCode::SUCCESS
}
