//! post: reads a run folder written by mps-fem and writes what users look at.

mod chart;

use chart::{ColumnSpec, Legend, Mark, ReferenceSpec, Where};
use clap::{Parser, Subcommand};
use mps_fem::series::{self, PostError};
use mps_fem::vtk::{self, Selection};
use mps_fem::{deformation, gauges, motions, probes, sweep};
use std::path::{Path, PathBuf};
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
    /// Write RUN/fluid.pvd, RUN/boundary.pvd and RUN/structure.pvd (ParaView series, files in RUN/vtk/) from a run's frames (works on a running or killed run: whole frames only).
    #[command(after_help = VTK_HELP)]
    Vtk {
        run: PathBuf,
        /// Only every N-th frame (of those in the time window).
        #[arg(long, default_value_t = 1)]
        every: usize,
        /// How the .vtu files store their arrays: raw (appended binary, the fastest), base64 (inline binary, plain text) or ascii (text, for debugging).
        #[arg(long, default_value = "raw", value_name = "raw|base64|ascii")]
        encoding: String,
        /// Text arrays, for debugging: the same as --encoding ascii.
        #[arg(long)]
        ascii: bool,
        /// Only fluid particles in fluid.pvd (default: fluid, and the tank's wall and dummy, told apart by `kind`).
        #[arg(long)]
        fluid_only: bool,
        /// Point arrays to write, comma-separated (default: all), e.g. pressure,velocity.
        #[arg(long)]
        fields: Option<String>,
        /// First time to convert, s.
        #[arg(long)]
        from: Option<f64>,
        /// Last time to convert, s.
        #[arg(long)]
        to: Option<f64>,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// No progress bar and no summary on stderr (warnings still shown).
        #[arg(short, long)]
        quiet: bool,
    },
    /// Pressure and velocity at points chosen after the run, from every whole frame: kernel-weighted over the fluid particles within the density radius re (Eq. 3 weights), the solver's own probe definition.
    #[command(
        after_help = "Columns: t, then NAME_p (Pa), NAME_vx, NAME_vy[, NAME_vz] (m/s) per point; 0 where no fluid particle is within re.\nWithout --point: the case's own [[probes]] (compare with the solver's probes.csv).\n\nExamples:\n  post probes runs/hs --point mid=0.25,0.15 --point low=0.25,0.05   # runs/hs/post_probes.csv\n  post probes runs/hs -o /tmp/p.csv"
    )]
    Probes {
        run: PathBuf,
        /// NAME=x,y (2D) or NAME=x,y,z (3D), metres; repeat for more points.
        #[arg(long = "point", value_name = "NAME=x,y[,z]")]
        points: Vec<String>,
        /// Output CSV (default RUN/post_probes.csv).
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// No progress on stderr.
        #[arg(short, long)]
        quiet: bool,
    },
    /// Free-surface elevation at wave-gauge stations from every whole frame: the highest fluid particle within |x - X| < dp (3D: also |y - Y| < dp), plus dp/2.
    #[command(
        after_help = "Columns: t, then one elevation per station (m, absolute vertical coordinate; NaN where the station is dry), named xX (3D xX_yY).\n\nExamples:\n  post gauges runs/db --x 0.3 --x 0.865       # runs/db/gauges.csv\n  post gauges runs/db3d --x 0.3 --y 0.1 --window 0.02"
    )]
    Gauges {
        run: PathBuf,
        /// Station x (m); repeat for more stations.
        #[arg(long = "x", value_name = "X", allow_negative_numbers = true)]
        xs: Vec<String>,
        /// Station y (m), 3D only: one per --x.
        #[arg(long = "y", value_name = "Y", allow_negative_numbers = true)]
        ys: Vec<String>,
        /// Half-width of the window around a station (m; default dp).
        #[arg(long)]
        window: Option<f64>,
        /// Output CSV (default RUN/gauges.csv).
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// No progress on stderr.
        #[arg(short, long)]
        quiet: bool,
    },
    /// Elastic deflection of beams and solids from the structure frames: delta_max (the largest elastic displacement perpendicular to the body axis, body frame), the body length l and Delta = delta_max / l (Section 4.1).
    #[command(
        after_help = "Columns: t, body, delta_max (m), Delta, s_at_max (m along the body from its first end), x_at_max (global x, m), node.\nPrints each body's largest delta_max over the run.\n\nExamples:\n  post deformation runs/platform --body platform        # runs/platform/deformation.csv\n  post deformation runs/cant --profile runs/cant/profile.csv"
    )]
    Deformation {
        run: PathBuf,
        /// The body (default: every elastic body).
        #[arg(long)]
        body: Option<String>,
        /// Output CSV (default RUN/deformation.csv).
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Also the deflection of every node: t,body,node,s,deflection.
        #[arg(long)]
        profile: Option<PathBuf>,
        /// No progress on stderr.
        #[arg(short, long)]
        quiet: bool,
    },
    /// Surge, heave and pitch (3D: surge, sway, heave, roll, pitch, yaw) of each body relative to its initial position, from bodies.csv.
    #[command(
        after_help = "Columns: t, body, surge, heave, pitch (m, m, rad; 3D surge, sway, heave, roll, pitch, yaw).\n--dimensionless (the paper's Fig. 16): t* = t sqrt(g/L), translations / L, angles in degrees; L = the body length or --length.\n\nExamples:\n  post motions runs/platform                      # runs/platform/motions.csv\n  post motions runs/platform --body platform --dimensionless"
    )]
    Motions {
        run: PathBuf,
        /// The body (default: every body).
        #[arg(long)]
        body: Option<String>,
        /// Scale as the paper's Fig. 16.
        #[arg(long)]
        dimensionless: bool,
        /// The length scale L of --dimensionless (m; default the body's length).
        #[arg(long)]
        length: Option<f64>,
        /// Output CSV (default RUN/motions.csv).
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Nothing on stderr but errors.
        #[arg(short, long)]
        quiet: bool,
    },
    /// Line chart (PNG or SVG, by the output's extension) of CSV columns against the first column, with reference data overlaid.
    #[command(after_help = CHART_HELP)]
    Chart {
        /// CSV files (a run folder's probes.csv, bodies.csv, nodes.csv, front.csv, or any CSV with a header).
        #[arg(required = true)]
        csv: Vec<PathBuf>,
        /// Output .png or .svg (default: beside the first CSV, its name with .png).
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Columns to chart, NAME[*FACTOR][=LABEL], comma-separated (default: every numeric column after the first).
        #[arg(long, value_delimiter = ',')]
        columns: Vec<ColumnSpec>,
        /// The x column (default: the first).
        #[arg(long)]
        x: Option<String>,
        /// Keep the rows with COLUMN=VALUE (long-format CSVs: body=platform, node=tip); repeatable. Without it, one line per body/node.
        #[arg(long = "where")]
        wheres: Vec<Where>,
        /// Reference data FILE[:[X,]Y[*FACTOR]][=LABEL], drawn with markers; repeatable. Default X: the column named as the data's x, else the first; Y: the one charted column's name, else the next numeric column.
        #[arg(long)]
        reference: Vec<ReferenceSpec>,
        /// A horizontal line VALUE[=LABEL] (an analytic value); repeatable.
        #[arg(long, value_parser = chart::parse_hline, allow_hyphen_values = true)]
        hline: Vec<(f64, String)>,
        /// A reference point X,Y[=LABEL] (a published peak); repeatable.
        #[arg(long, allow_hyphen_values = true)]
        mark: Vec<Mark>,
        /// Draw each charted column as points, each labelled with its row's value of COLUMN (a scatter of runs, e.g. `mps-fem study`'s study.csv: --x wall_s --labels label).
        #[arg(long, value_name = "COLUMN")]
        labels: Option<String>,
        /// Title (default: the CSV paths).
        #[arg(long)]
        title: Option<String>,
        /// x axis label (default: from the column, with its unit: `t (s)`).
        #[arg(long)]
        x_label: Option<String>,
        /// y axis label (default: from the columns and their unit).
        #[arg(long)]
        y_label: Option<String>,
        /// Image size WIDTHxHEIGHT in pixels.
        #[arg(long, default_value = "1000x600", value_parser = chart::parse_size)]
        size: (u32, u32),
        /// Where the legend goes.
        #[arg(long, value_enum, default_value = "upper-left")]
        legend: Legend,
        /// No message on success.
        #[arg(long)]
        quiet: bool,
    },
    /// Summary of a parameter sweep (Section 4.1: the floating box at five moduli): per run folder the body's Young's modulus, its largest Delta = delta_max / l, the largest pressure at each of its pressure probes, wall time and particles; and the maximum pressure along the body per run (Fig. 21).
    #[command(after_help = SWEEP_HELP)]
    Sweep {
        /// Run folders of one case at different moduli.
        #[arg(required = true)]
        runs: Vec<PathBuf>,
        /// The elastic body.
        #[arg(long)]
        body: String,
        /// Output CSV (default: sweep.csv beside the first run folder).
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// The maximum pressure along the body, s_m then one column per run (default: pressure_profile.csv beside the output).
        #[arg(long)]
        profile: Option<PathBuf>,
        /// A published ratio E_MPa=DELTA for the table's `paper` column; repeatable.
        #[arg(long, value_parser = parse_paper)]
        paper: Vec<(f64, f64)>,
        /// No progress on stderr, no message.
        #[arg(short, long)]
        quiet: bool,
    },
    /// Surge front of a dam-break run from its frames: RUN/front.csv (t, front_m, T, Z) and a chart of Z against T with references.
    #[command(after_help = FRONT_HELP)]
    Front {
        run: PathBuf,
        /// The CSV (default RUN/front.csv).
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// The chart, .png or .svg (default RUN/front.png).
        #[arg(long)]
        chart: Option<PathBuf>,
        /// Only the CSV.
        #[arg(long)]
        no_chart: bool,
        /// Reference data FILE[:[X,]Y][=LABEL] in T, Z (as chart --reference); repeatable.
        #[arg(long)]
        reference: Vec<ReferenceSpec>,
        /// Particle spacing (default: the run's case.toml).
        #[arg(long)]
        dp: Option<f64>,
        /// Column width L (default: the x extent of the case's fluid blocks).
        #[arg(long)]
        width: Option<f64>,
        /// Back wall x0 (default: the fluid blocks' smallest x).
        #[arg(long)]
        origin: Option<f64>,
        /// Measure the front as DualSPHysics' surface-water-level gauge does,
        /// on a horizontal line this high (m) above the tank's floor: where
        /// the Wendland-interpolated fluid fill first drops below 0.4 (2D) or
        /// 0.5 (3D), walking from x0 in steps of dp/2 (its dam-break
        /// validation case uses 0.03 m at L = 1 m). Default outputs
        /// RUN/front_gauge.csv and .png. Without it: the leading particle
        /// plus dp/2.
        #[arg(long, value_name = "METRES", allow_negative_numbers = true)]
        gauge_height: Option<f64>,
        /// Image size WIDTHxHEIGHT in pixels.
        #[arg(long, default_value = "1000x600", value_parser = chart::parse_size)]
        size: (u32, u32),
        /// No progress line or message.
        #[arg(long)]
        quiet: bool,
    },
}

const VTK_HELP: &str = "\
Series (each a .pvd collection of RUN/vtk/*.vtu, one file per frame):
  fluid.pvd      fluid particles and the tank's walls: pressure, velocity, kind, free_surface, id
  boundary.pvd   bodies' boundary particles: pressure, velocity, normal, kind, body, group, element, id
  structure.pvd  hexahedra, beam lines, rigid cgs: displacement, rotation, von_mises, body,
                 area, second_moment, mass_per_length, bending_moment, shear_force

Examples:
  post vtk runs/plate
  post vtk runs/plate --every 5 --from 0.5 --to 1.0 --fields pressure,velocity,displacement
  post vtk runs/plate --encoding base64 --threads 1 --quiet
  post vtk runs/plate --ascii";

const CHART_HELP: &str = "Examples:
  post chart runs/wedge/probes.csv --columns A -o runs/wedge/A.png \\
      --reference ../shared/reference/wedge_pressure_A_analytical.csv
  post chart runs/obst/nodes.csv --where node=tip --columns 'uy*-1=tip dx' \\
      --reference ../shared/reference/damimpact_elastic_plate_tip_x_sun2019_mpsdem.csv
  post chart runs/hydro/probes.csv --hline '735.75=rho g h, quarter depth' -o p.svg
  post chart runs/study/study.csv --x wall_s --columns deflection_err_pct --labels label
Units: a column named with its unit (`p (kPa)`, `time_s`, `pressure_1e7Pa`) is
converted to SI; the run folder's own columns have the units of the run-folder
contract (t s, probes Pa, ux/uy m, theta rad, fx N).";

const SWEEP_HELP: &str =
    "Columns of the CSV: E_MPa, Delta_max, delta_max_m, t_at_max_s, s_at_max_m,
pmax_<probe>_Pa (largest over every step of probes.csv), wall_s, particles.
Also writes RUN/deformation.csv per run; prints a Markdown table on stdout.

Examples:
  post sweep runs/box/E0.1MPa runs/box/E10MPa --body box --paper 0.1=0.035 --paper 10=0.001
  post sweep runs/box/E* --body box -o runs/box/sweep.csv --profile runs/box/profile.csv";

/// `E_MPa=DELTA`.
fn parse_paper(s: &str) -> Result<(f64, f64), String> {
    let bad = || format!("`{s}`: give E_MPa=DELTA, e.g. 0.1=0.035");
    let (e, d) = s.split_once('=').ok_or_else(bad)?;
    let e: f64 = e.trim().parse().map_err(|_| bad())?;
    let d: f64 = d.trim().parse().map_err(|_| bad())?;
    if !(e.is_finite() && e > 0.0 && d.is_finite()) {
        return Err(bad());
    }
    Ok((e * 1e6, d))
}

const FRONT_HELP: &str = "Examples:
  post front runs/db2d --reference ../shared/reference/koshizuka_oka1996_front_pysph.csv
  post front runs/db2d --no-chart --quiet      # runs/db2d/front.csv only
  post front runs/db1m --gauge-height 0.03     # DualSPHysics' gauge: front_gauge.csv
The front is the largest x of a fluid particle plus dp/2 (with --gauge-height,
the gauge's); Z = (front - x0)/L, T = t sqrt(2g/L).";

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Vtk {
            run,
            every,
            encoding,
            ascii,
            fluid_only,
            fields,
            from,
            to,
            threads,
            quiet,
        } => vtk_command(
            run, every, &encoding, ascii, fluid_only, fields, from, to, threads, quiet,
        ),
        Command::Probes {
            run,
            points,
            output,
            quiet,
        } => finish(
            output_for(&run, output, "post_probes.csv").and_then(|out| {
                let rep = probes::extract(&run, &points, &out, quiet)?;
                warn_skipped(&rep.skipped);
                say(quiet, &format!("wrote {} ({} frames)", out.display(), rep.rows));
                Ok(())
            }),
        ),
        Command::Gauges {
            run,
            xs,
            ys,
            window,
            output,
            quiet,
        } => finish(output_for(&run, output, "gauges.csv").and_then(|out| {
            let (n, skipped) = gauges::extract(&run, &xs, &ys, window, &out, quiet)?;
            warn_skipped(&skipped);
            say(quiet, &format!("wrote {} ({n} frames)", out.display()));
            Ok(())
        })),
        Command::Deformation {
            run,
            body,
            output,
            profile,
            quiet,
        } => finish(output_for(&run, output, "deformation.csv").and_then(|out| {
            let rep = deformation::extract(&run, body.as_deref(), &out, profile.as_deref(), quiet)?;
            warn_skipped(&rep.skipped);
            for p in &rep.peaks {
                println!(
                    "{}: l = {:.6e} m, max delta_max = {:.6e} m at t = {:.6} s (s = {:.6e} m, node {}), Delta = {:.6e}",
                    p.body, p.length, p.delta_max, p.t, p.s, p.node, p.ratio
                );
            }
            say(quiet, &format!("wrote {} ({} rows)", out.display(), rep.rows));
            Ok(())
        })),
        Command::Sweep {
            runs,
            body,
            output,
            profile,
            paper,
            quiet,
        } => finish(sweep_command(&runs, &body, output, profile, &paper, quiet)),
        Command::Motions {
            run,
            body,
            dimensionless,
            length,
            output,
            quiet,
        } => finish(output_for(&run, output, "motions.csv").and_then(|out| {
            let n = motions::extract(&run, body.as_deref(), dimensionless, length, &out)?;
            say(quiet, &format!("wrote {} ({n} rows)", out.display()));
            Ok(())
        })),
        Command::Chart {
            csv,
            output,
            columns,
            x,
            wheres,
            reference,
            hline,
            mark,
            labels,
            title,
            x_label,
            y_label,
            size,
            legend,
            quiet,
        } => {
            let out = output.unwrap_or_else(|| csv[0].with_extension("png"));
            if let Err(e) = check_image_path(&out) {
                eprintln!("error: {e}");
                return ExitCode::from(2);
            }
            let req = chart::Request {
                csvs: &csv,
                x: x.as_deref(),
                columns: &columns,
                wheres: &wheres,
                references: &reference,
                marks: &mark,
                labels: labels.as_deref(),
            };
            let (series, xl, yl) = match chart::series(&req) {
                Ok(s) => s,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(2);
                }
            };
            let c = chart::Chart {
                title: title.unwrap_or_else(|| {
                    csv.iter()
                        .map(|p| p.display().to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                }),
                x_label: x_label.unwrap_or(xl),
                y_label: y_label.unwrap_or(yl),
                series,
                hlines: hline,
                size,
                legend,
            };
            write_chart(&c, &out, quiet)
        }
        Command::Front {
            run,
            output,
            chart: chart_path,
            no_chart,
            reference,
            dp,
            width,
            origin,
            gauge_height,
            size,
            quiet,
        } => {
            if !run.join("frames").is_dir() {
                eprintln!("error: {}: not a run folder (no frames/ inside); give the --out folder of `mps-fem run`", run.display());
                return ExitCode::from(2);
            }
            if let Some(h) = gauge_height {
                if !(h.is_finite() && h > 0.0) {
                    eprintln!("error: --gauge-height {h}: give a height above the floor > 0 m (DualSPHysics' dam-break case: 0.03 at L = 1 m)");
                    return ExitCode::from(2);
                }
            }
            let stem = if gauge_height.is_some() { "front_gauge" } else { "front" };
            let chart_path = chart_path.unwrap_or_else(|| run.join(format!("{stem}.png")));
            if !no_chart {
                if let Err(e) = check_image_path(&chart_path) {
                    eprintln!("error: {e}");
                    return ExitCode::from(2);
                }
            }
            let case_path = run.join("case.toml");
            let case = mps_fem::case::Case::load(&case_path).map_err(|e| e.to_string());
            let from_case = case
                .as_ref()
                .map_err(String::clone)
                .and_then(mps_fem::front::Scale::from_case);
            let mut scale = match from_case {
                Ok(s) => s,
                Err(_) if dp.is_some() && width.is_some() => mps_fem::front::Scale {
                    dp: 0.0,
                    origin: 0.0,
                    width: 1.0,
                    gravity: 9.81,
                },
                Err(e) => {
                    eprintln!("error: {e}; or give --dp and --width (and --origin)");
                    return ExitCode::from(2);
                }
            };
            scale.dp = dp.unwrap_or(scale.dp);
            scale.width = width.unwrap_or(scale.width);
            scale.origin = origin.unwrap_or(scale.origin);
            if !scale.width.is_finite()
                || scale.width <= 0.0
                || !scale.dp.is_finite()
                || scale.dp < 0.0
            {
                eprintln!("error: --width must be positive and --dp not negative");
                return ExitCode::from(2);
            }
            let definition = match gauge_height {
                None => mps_fem::front::Definition::Leading,
                Some(h) => match case.as_ref().map(|c| c.tank.as_ref()) {
                    Ok(Some(tank)) => mps_fem::front::Definition::Gauge(
                        mps_fem::front::Gauge::in_tank(tank, scale.origin, h),
                    ),
                    Ok(None) => {
                        eprintln!("error: {}: the case has no tank to place the gauge line in", case_path.display());
                        return ExitCode::from(2);
                    }
                    Err(e) => {
                        eprintln!("error: {}: cannot read the case (its tank places the gauge line): {e}", case_path.display());
                        return ExitCode::from(2);
                    }
                },
            };
            let mps_fem::front::Series { points, skipped } =
                match mps_fem::front::series_by(&run, scale.dp, definition, |k, n| {
                    if !quiet && (k % 20 == 0 || k == n) {
                        eprint!("\rfront: frame {k}/{n}");
                    }
                }) {
                    Ok(r) => r,
                    Err(e) => {
                        eprintln!("error: {e}");
                        return ExitCode::from(1);
                    }
                };
            if !quiet {
                eprintln!();
            }
            for (p, why) in &skipped {
                eprintln!("warning: skipped {}: {why}", p.display());
            }
            if points.is_empty() {
                eprintln!("error: {}: no whole frame with fluid", run.display());
                return ExitCode::from(1);
            }
            let csv_path = output.unwrap_or_else(|| run.join(format!("{stem}.csv")));
            let text = mps_fem::front::csv(&points, &scale);
            if let Err(e) = mps_fem::frame::write_atomic(&csv_path, text.as_bytes()) {
                eprintln!("error: {}: cannot write: {e}", csv_path.display());
                return ExitCode::from(1);
            }
            if !quiet {
                eprintln!(
                    "wrote {} ({} frames; L = {} m, x0 = {} m, dp = {} m)",
                    csv_path.display(),
                    points.len(),
                    scale.width,
                    scale.origin,
                    scale.dp
                );
            }
            if no_chart {
                return ExitCode::SUCCESS;
            }
            let req = chart::Request {
                csvs: std::slice::from_ref(&csv_path),
                x: Some("T"),
                columns: &[ColumnSpec {
                    name: "Z".into(),
                    factor: 1.0,
                    label: Some("front (this run)".into()),
                }],
                wheres: &[],
                references: &reference,
                marks: &[],
                labels: None,
            };
            let series = match chart::series(&req) {
                Ok((s, _, _)) => s,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(2);
                }
            };
            let c = chart::Chart {
                title: format!("surge front, {}", run.display()),
                x_label: "T = t sqrt(2g/L)".into(),
                y_label: "Z = (front - x0)/L".into(),
                series,
                hlines: Vec::new(),
                size,
                legend: Legend::UpperLeft,
            };
            write_chart(&c, &chart_path, quiet)
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn vtk_command(
    run: PathBuf,
    every: usize,
    encoding: &str,
    ascii: bool,
    fluid_only: bool,
    fields: Option<String>,
    from: Option<f64>,
    to: Option<f64>,
    threads: Option<usize>,
    quiet: bool,
) -> ExitCode {
    let bad = |m: String| {
        eprintln!("error: {m}");
        ExitCode::from(2)
    };
    if !run.join("frames").is_dir() {
        return bad(format!(
            "{}: not a run folder (no frames/ inside); give the --out folder of `mps-fem run`",
            run.display()
        ));
    }
    if every == 0 {
        return bad("--every 0: give a whole number >= 1".into());
    }
    if threads == Some(0) {
        return bad("--threads 0: give a whole number >= 1".into());
    }
    for (name, t) in [("--from", from), ("--to", to)] {
        if t.is_some_and(|t| !t.is_finite()) {
            return bad(format!("{name} {}: give a time in seconds", t.unwrap()));
        }
    }
    if let (Some(a), Some(b)) = (from, to) {
        if a > b {
            return bad(format!("--from {a} is after --to {b}: give --from <= --to"));
        }
    }
    let fields = match fields.as_deref().map(vtk::parse_fields).transpose() {
        Ok(f) => f,
        Err(e) => return bad(e),
    };
    let encoding = match vtk::Encoding::parse(encoding) {
        Ok(_) if ascii && encoding != "ascii" && encoding != "raw" => {
            return bad(format!(
                "--ascii with --encoding {encoding}: give one of them"
            ))
        }
        Ok(_) if ascii => vtk::Encoding::Ascii,
        Ok(e) => e,
        Err(e) => return bad(e),
    };
    let opts = vtk::ExportOptions {
        every,
        encoding,
        selection: if fluid_only {
            Selection::Fluid
        } else {
            Selection::All
        },
        fields,
        from,
        to,
        progress: !quiet,
        threads,
    };
    let start = std::time::Instant::now();
    match vtk::export(&run, &opts) {
        Ok(rep) => {
            for (p, why) in &rep.skipped {
                eprintln!("warning: skipped {}: {why}", p.display());
            }
            if !quiet {
                let wall = start.elapsed().as_secs_f64();
                let pvds: Vec<String> = rep
                    .pvds
                    .iter()
                    .map(|(p, n)| format!("{} ({n} frames)", p.display()))
                    .collect();
                eprintln!(
                    "wrote {} files, {:.1} MB in {wall:.2} s ({:.0} MB/s, {} threads); open {} in ParaView",
                    rep.files,
                    rep.bytes as f64 / 1e6,
                    rep.bytes as f64 / 1e6 / wall.max(1e-9),
                    rep.threads,
                    pvds.join(", ")
                );
            }
            if rep.files == 0 {
                eprintln!(
                    "error: {}: no frame converted (none whole in the time window); check --from/--to and frames/",
                    run.display()
                );
                return ExitCode::from(1);
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {}: {e}", run.display());
            ExitCode::from(1)
        }
    }
}

/// `post sweep`: summarise each run, write the CSVs, print the table.
fn sweep_command(
    runs: &[PathBuf],
    body: &str,
    output: Option<PathBuf>,
    profile: Option<PathBuf>,
    paper: &[(f64, f64)],
    quiet: bool,
) -> Result<(), PostError> {
    let beside = runs[0]
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
        .to_owned();
    let out = output.unwrap_or_else(|| beside.join("sweep.csv"));
    let prof = profile.unwrap_or_else(|| {
        out.parent()
            .unwrap_or(Path::new("."))
            .join("pressure_profile.csv")
    });
    let mut rows = Vec::new();
    for run in runs {
        let row = sweep::summarise(run, body, quiet)?;
        say(
            quiet,
            &format!(
                "{}: E = {} MPa, Delta_max = {:.4e}",
                run.display(),
                row.youngs_modulus / 1e6,
                row.peak.ratio
            ),
        );
        rows.push(row);
    }
    let (header, lines) = sweep::table(&rows)?;
    series::write_csv(&out, &header, &lines)?;
    let (header, lines) = sweep::profile(&rows);
    series::write_csv(&prof, &header, &lines)?;
    print!("{}", sweep::markdown(&rows, paper));
    say(
        quiet,
        &format!("wrote {} and {}", out.display(), prof.display()),
    );
    Ok(())
}

/// The output file: `-o`, or RUN/name.
fn output_for(run: &Path, given: Option<PathBuf>, name: &str) -> Result<PathBuf, PostError> {
    series::output_path(run, given.as_deref(), name)
}

fn warn_skipped(skipped: &[(PathBuf, String)]) {
    for (p, why) in skipped {
        eprintln!("warning: skipped {}: {why} (a frame being written, or cut short when the run was killed)", p.display());
    }
}

fn say(quiet: bool, line: &str) {
    if !quiet {
        eprintln!("{line}");
    }
}

/// Exit code 0, or the error on stderr with 2 (bad input) or 1 (failure).
fn finish(r: Result<(), PostError>) -> ExitCode {
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

/// An image output must end in .png or .svg (bad input otherwise).
fn check_image_path(out: &std::path::Path) -> Result<(), String> {
    match out.extension().and_then(|e| e.to_str()) {
        Some(e) if e.eq_ignore_ascii_case("png") || e.eq_ignore_ascii_case("svg") => Ok(()),
        _ => Err(format!(
            "{}: the chart must end in .png or .svg",
            out.display()
        )),
    }
}

/// Draws a chart; a failure to write is exit code 1.
fn write_chart(c: &chart::Chart, out: &std::path::Path, quiet: bool) -> ExitCode {
    match chart::render(c, out) {
        Ok(()) => {
            if !quiet {
                eprintln!("wrote {} ({} series)", out.display(), c.series.len());
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}
