//! `mps-fem study`: speed against accuracy. A case runs at every
//! combination of the given particle spacings, PPE tolerances and Courant
//! numbers, each run a child process (`mps-fem run`, so its peak memory is
//! its own) into OUT/<label>; then each run's error against the case's
//! reference ([`crate::accuracy`]), wall time, particles and peak memory
//! go into OUT/study.csv, a Markdown table and a chart of error against
//! wall time (`post chart --labels`).

use crate::accuracy::Metric;
use crate::case::Case;
use crate::series;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// One value of a swept list: the number and its text as typed (labels
/// use the text: `dp0.00730`).
#[derive(Clone, Debug, PartialEq)]
pub struct Value {
    pub value: f64,
    pub text: String,
}

/// Parses `--dp 0.0073,0.00487`: positive finite numbers, no repeats.
pub fn parse_list(option: &str, s: &str) -> Result<Vec<Value>, String> {
    let mut out: Vec<Value> = Vec::new();
    for item in s.split(',') {
        let text = item.trim();
        let value = text.parse::<f64>().ok().filter(|v| v.is_finite() && *v > 0.0).ok_or_else(|| {
            format!("{option} {s}: `{text}` is not a positive number; give a comma-separated list, e.g. {option} 0.0073,0.00487")
        })?;
        if out.iter().any(|v| v.value == value) {
            return Err(format!("{option} {s}: {text} is given twice"));
        }
        out.push(Value {
            value,
            text: text.to_owned(),
        });
    }
    Ok(out)
}

/// What to sweep; None: the case's own value.
#[derive(Clone, Debug, Default)]
pub struct Sweep {
    pub dp: Option<Vec<Value>>,
    pub ppe_tolerance: Option<Vec<Value>>,
    pub courant: Option<Vec<Value>>,
}

/// One run of a study.
#[derive(Clone, Debug)]
pub struct Point {
    /// Its folder name under OUT (`dp0.0073_tol1e-7_c0.2`).
    pub label: String,
    /// The case with this point's values (and `--end`), validated.
    pub case: Case,
    /// Whether the case differs from the file beyond dp and the end time
    /// (then OUT/<label>.toml holds it).
    pub edited: bool,
}

impl Point {
    pub fn dp(&self) -> f64 {
        self.case.dp()
    }
    pub fn ppe_tolerance(&self) -> f64 {
        self.case.mps.ppe_tolerance
    }
    /// NaN for a fixed-dt case.
    pub fn courant(&self) -> f64 {
        self.case.simulation.courant.unwrap_or(f64::NAN)
    }
}

/// Relative file references of a case (beam tables, particle sets) made
/// absolute against the case file, for a copy written elsewhere.
fn anchor_paths(case: &mut Case, case_path: &Path) {
    let dir = case_path.parent().unwrap_or(Path::new("."));
    let fix = |p: &mut String| {
        if Path::new(p.as_str()).is_relative() {
            let abs = dir.join(p.as_str());
            *p = std::path::absolute(&abs)
                .unwrap_or(abs)
                .display()
                .to_string();
        }
    };
    for b in &mut case.bodies {
        if let Some(t) = b.beam.as_mut().and_then(|m| m.table.as_mut()) {
            fix(t);
        }
        if let Some(p) = b.boundary.as_mut().and_then(|m| m.particles.as_mut()) {
            fix(p);
        }
    }
}

/// Every combination of the sweep (dp outermost), each case edited and
/// validated; Err names the option of a value the case refuses.
pub fn points(
    case: &Case,
    case_path: &Path,
    sweep: &Sweep,
    end: Option<f64>,
) -> Result<Vec<Point>, String> {
    let axis = |v: &Option<Vec<Value>>| -> Vec<Option<Value>> {
        match v {
            Some(v) => v.iter().cloned().map(Some).collect(),
            None => vec![None],
        }
    };
    let mut out = Vec::new();
    for dp in axis(&sweep.dp) {
        for tol in axis(&sweep.ppe_tolerance) {
            for c in axis(&sweep.courant) {
                let mut case = case.clone();
                let mut parts = Vec::new();
                if let Some(dp) = &dp {
                    case.simulation.dp = Some(dp.value);
                    parts.push(format!("dp{}", dp.text));
                }
                if let Some(t) = &tol {
                    case.mps.ppe_tolerance = t.value;
                    parts.push(format!("tol{}", t.text));
                }
                if let Some(c) = &c {
                    // An adaptive step at this Courant number (a fixed
                    // `dt` gives way to it).
                    case.simulation.courant = Some(c.value);
                    case.simulation.dt = None;
                    parts.push(format!("c{}", c.text));
                }
                if let Some(end) = end {
                    case.simulation.end_time = end;
                }
                let edited = tol.is_some() || c.is_some();
                if edited {
                    anchor_paths(&mut case, case_path);
                }
                let text = toml::to_string(&case).expect("a case serialises");
                let case = Case::parse(&text, case_path).map_err(|e| {
                    let which = [("--dp", &dp), ("--ppe-tolerance", &tol), ("--courant", &c)]
                        .iter()
                        .filter_map(|(o, v)| v.as_ref().map(|v| format!("{o} {}", v.text)))
                        .collect::<Vec<_>>()
                        .join(" ");
                    format!("{which}: {}: {}: {}", e.file.display(), e.field, e.message)
                })?;
                let label = if parts.is_empty() {
                    "case".to_string()
                } else {
                    parts.join("_")
                };
                out.push(Point {
                    label,
                    case,
                    edited,
                });
            }
        }
    }
    Ok(out)
}

/// The shared reference folder (`shared/reference`) beside an ancestor of
/// the case file or of the working directory, as the tests find it
/// (tests/common.rs: the repository's parent holds shared/).
pub fn default_reference(case_path: &Path) -> Option<PathBuf> {
    let mut starts = Vec::new();
    if let Ok(p) = std::path::absolute(case_path) {
        starts.push(p);
    }
    if let Ok(p) = std::env::current_dir() {
        starts.push(p);
    }
    starts
        .iter()
        .flat_map(|s| s.ancestors())
        .map(|a| a.join("shared/reference"))
        .find(|p| p.is_dir())
}

/// How the runs are made.
#[derive(Clone, Debug)]
pub struct Options {
    /// The mps-fem program (`std::env::current_exe()`).
    pub exe: PathBuf,
    /// The case file as given.
    pub case_path: PathBuf,
    pub out: PathBuf,
    pub threads: Option<usize>,
    pub metric: Metric,
    pub reference: PathBuf,
}

/// What the command line asked for, as typed.
#[derive(Clone, Debug)]
pub struct Request<'a> {
    pub case_path: &'a Path,
    pub out: &'a Path,
    /// The lists (`0.0073,0.00487`) of --dp, --ppe-tolerance, --courant.
    pub dp: Option<&'a str>,
    pub ppe_tolerance: Option<&'a str>,
    pub courant: Option<&'a str>,
    pub end: Option<f64>,
    pub threads: Option<usize>,
    pub metric: Option<&'a str>,
    pub reference_dir: Option<&'a Path>,
}

/// Checks a request before anything runs: the lists, the case, the
/// metric (given or inferred) and whether it fits, the reference folder,
/// every point's edited case, and run folders already there. Err is bad
/// input (exit code 2), naming the option. `exe` runs the points.
pub fn prepare(req: &Request, exe: PathBuf) -> Result<(Vec<Point>, Options), String> {
    let list = |o: &str, v: Option<&str>| v.map(|s| parse_list(o, s)).transpose();
    let sweep = Sweep {
        dp: list("--dp", req.dp)?,
        ppe_tolerance: list("--ppe-tolerance", req.ppe_tolerance)?,
        courant: list("--courant", req.courant)?,
    };
    if let Some(t) = req.end.filter(|t| !(t.is_finite() && *t > 0.0)) {
        return Err(format!("--end {t}: give a positive time in seconds"));
    }
    if req.threads == Some(0) {
        return Err("--threads 0: give a whole number >= 1".into());
    }
    let case = Case::load(req.case_path).map_err(|e| e.to_string())?;
    let metric = match req.metric {
        Some(m) => m.parse::<Metric>()?,
        None => Metric::infer(&case)?,
    };
    metric
        .fits(&case)
        .map_err(|e| format!("{e}; the metrics are {}", crate::accuracy::METRIC_NAMES))?;
    let reference = match req
        .reference_dir
        .map(Path::to_owned)
        .or_else(|| default_reference(req.case_path))
    {
        Some(d) if d.is_dir() || !metric.needs_reference() => d,
        Some(d) => return Err(format!("--reference-dir {}: not a folder", d.display())),
        None if !metric.needs_reference() => PathBuf::new(),
        None => {
            return Err(format!(
                "no shared/reference folder found beside {} or the working directory: give --reference-dir DIR (the folder of {})",
                req.case_path.display(),
                crate::front::REFERENCES[0].1
            ))
        }
    };
    let points = points(&case, req.case_path, &sweep, req.end)?;
    for p in &points {
        let dir = req.out.join(&p.label);
        if dir.join("summary.json").exists() || dir.join("frames").exists() {
            return Err(format!(
                "{} already holds a run; give another --out folder or remove it",
                dir.display()
            ));
        }
    }
    let opts = Options {
        exe,
        case_path: req.case_path.to_owned(),
        out: req.out.to_owned(),
        threads: req.threads,
        metric,
        reference,
    };
    Ok((points, opts))
}

/// Runs every point in order into OUT, rewriting OUT/study.csv after each
/// (a study cut short keeps what it has); `progress(k, n, row)` after
/// each run. Err: OUT or study.csv cannot be written.
pub fn run_all(
    points: &[Point],
    o: &Options,
    mut progress: impl FnMut(usize, usize, &Row),
) -> Result<Vec<Row>, String> {
    std::fs::create_dir_all(&o.out)
        .map_err(|e| format!("{}: cannot create: {e}", o.out.display()))?;
    let csv = o.out.join("study.csv");
    let mut rows = Vec::new();
    for (k, p) in points.iter().enumerate() {
        let row = run_point(p, o);
        progress(k, points.len(), &row);
        rows.push(row);
        let lines: Vec<String> = rows.iter().map(csv_row).collect();
        series::write_csv(&csv, &header(o.metric), &lines).map_err(|e| e.to_string())?;
    }
    Ok(rows)
}

/// One run's figures: a row of study.csv.
#[derive(Clone, Debug)]
pub struct Row {
    pub label: String,
    pub dp: f64,
    pub ppe_tolerance: f64,
    pub courant: f64,
    pub particles: Option<u64>,
    pub steps: Option<u64>,
    /// The child process's wall time (s): building the scene included.
    pub wall_s: f64,
    pub peak_memory_bytes: Option<u64>,
    /// `finished`, or what went wrong (exit code and message, a stopped
    /// run's reason, a metric that could not be computed).
    pub status: String,
    pub failed: bool,
    /// The metric's errors (percent; NaN where unknown).
    pub errors: Vec<f64>,
}

/// A one-line message: no commas or line breaks (a CSV cell).
fn one_line(s: &str) -> String {
    s.split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
        .replace(',', ";")
}

/// At most `n` characters of a status (tables and progress lines).
pub fn short(s: &str, n: usize) -> String {
    if s.chars().count() <= n {
        s.to_owned()
    } else {
        s.chars().take(n).collect::<String>() + "..."
    }
}

/// Runs one point as a child process into OUT/<label> and measures it.
pub fn run_point(p: &Point, o: &Options) -> Row {
    let dir = o.out.join(&p.label);
    let mut row = Row {
        label: p.label.clone(),
        dp: p.dp(),
        ppe_tolerance: p.ppe_tolerance(),
        courant: p.courant(),
        particles: None,
        steps: None,
        wall_s: f64::NAN,
        peak_memory_bytes: None,
        status: String::new(),
        failed: true,
        errors: vec![f64::NAN; o.metric.columns().len()],
    };
    let case_file = if p.edited {
        let f = o.out.join(format!("{}.toml", p.label));
        let text = toml::to_string(&p.case).expect("a case serialises");
        if let Err(e) = std::fs::write(&f, text) {
            row.status = one_line(&format!("cannot write {}: {e}", f.display()));
            return row;
        }
        f
    } else {
        o.case_path.clone()
    };
    let mut cmd = Command::new(&o.exe);
    cmd.arg("run")
        .arg(&case_file)
        .arg("--out")
        .arg(&dir)
        .arg("--dp")
        .arg(format!("{:e}", p.dp()))
        .arg("--end")
        .arg(format!("{:e}", p.case.simulation.end_time))
        .arg("--quiet");
    if let Some(t) = o.threads {
        cmd.arg("--threads").arg(t.to_string());
    }
    let start = Instant::now();
    let done = cmd.output();
    row.wall_s = start.elapsed().as_secs_f64();
    let summary: Option<serde_json::Value> = std::fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    if let Some(s) = &summary {
        row.particles = s["particles"]["total"].as_u64();
        row.steps = s["steps"].as_u64();
        row.peak_memory_bytes = s["peak_memory_bytes"].as_u64();
    }
    let done = match done {
        Ok(d) => d,
        Err(e) => {
            row.status = one_line(&format!("cannot start {}: {e}", o.exe.display()));
            return row;
        }
    };
    let stderr = String::from_utf8_lossy(&done.stderr);
    if !stderr.trim().is_empty() {
        let _ = std::fs::write(o.out.join(format!("{}.stderr.txt", p.label)), &*stderr);
    }
    if !done.status.success() {
        let why = stderr
            .lines()
            .find_map(|l| l.strip_prefix("error: "))
            .or_else(|| stderr.lines().rev().find(|l| !l.trim().is_empty()))
            .unwrap_or("no message");
        row.status = one_line(&match done.status.code() {
            Some(c) => format!("exit {c}: {why}"),
            None => format!("killed by a signal: {why}"),
        });
        return row;
    }
    match o.metric.measure(&dir, &p.case, &o.reference) {
        Ok(e) => {
            row.errors = e;
            row.status = summary
                .as_ref()
                .and_then(|s| s["status"].as_str().map(one_line))
                .unwrap_or_else(|| "finished".into());
            row.failed = row.status != "finished";
            // The solver's warnings (too thin a boundary at this dp, ...)
            // go to log.txt: counted, the first quoted.
            let log = std::fs::read_to_string(dir.join("log.txt")).unwrap_or_default();
            let warnings: Vec<&str> = log
                .lines()
                .filter_map(|l| l.strip_prefix("warning: "))
                .collect();
            if let Some(first) = warnings.first() {
                row.status = one_line(&format!(
                    "{}; {} warning{} in log.txt: {first}",
                    row.status,
                    warnings.len(),
                    if warnings.len() > 1 { "s" } else { "" }
                ));
            }
        }
        Err(e) => row.status = one_line(&format!("metric {}: {e}", o.metric.name())),
    }
    row
}

/// study.csv's header.
pub fn header(metric: Metric) -> String {
    let mut h = String::from(
        "label,dp,ppe_tolerance,courant,particles,steps,wall_s,peak_memory_bytes,status",
    );
    for c in metric.columns() {
        h.push(',');
        h.push_str(c);
    }
    h
}

/// A row of study.csv.
pub fn csv_row(r: &Row) -> String {
    let opt = |v: Option<u64>| v.map_or("NaN".into(), |v| v.to_string());
    let mut s = format!(
        "{},{},{},{},{},{},{},{},{}",
        r.label,
        series::cell(r.dp),
        series::cell(r.ppe_tolerance),
        series::cell(r.courant),
        opt(r.particles),
        opt(r.steps),
        series::cell(r.wall_s),
        opt(r.peak_memory_bytes),
        r.status
    );
    for e in &r.errors {
        s.push(',');
        s.push_str(&series::cell(*e));
    }
    s
}

/// The rows as a Markdown table (what cases/README.md shows).
pub fn markdown(rows: &[Row], metric: Metric) -> String {
    let cols = metric.columns();
    let mut s = String::from("| run | dp (m) | PPE tol. | Courant | particles | steps | wall (s) | peak memory (MiB) | status |");
    for c in &cols {
        s.push_str(&format!(
            " {} |",
            c.trim_end_matches("_pct").replace('_', " ")
        ));
    }
    s.push_str("\n|");
    s.push_str(&" --- |".repeat(9 + cols.len()));
    s.push('\n');
    let num = |v: f64, d: usize| {
        if v.is_finite() {
            format!("{v:.d$}")
        } else {
            "-".into()
        }
    };
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {:e} | {} | {} | {} | {} | {} | {} |",
            r.label,
            r.dp,
            r.ppe_tolerance,
            num(r.courant, 2),
            r.particles.map_or("-".into(), |v| v.to_string()),
            r.steps.map_or("-".into(), |v| v.to_string()),
            num(r.wall_s, 1),
            r.peak_memory_bytes
                .map_or("-".into(), |b| format!("{:.0}", b as f64 / 1048576.0)),
            short(&r.status, 60)
        ));
        for e in &r.errors {
            s.push_str(&format!(" {} |", num(*e, 1)));
        }
        s.push('\n');
    }
    s
}

/// One stderr line of a finished run.
pub fn progress_line(k: usize, n: usize, r: &Row, metric: Metric) -> String {
    let errs = metric
        .columns()
        .iter()
        .zip(&r.errors)
        .filter(|(_, e)| e.is_finite())
        .map(|(c, e)| format!("{} {e:.1} %", c.trim_end_matches("_pct")))
        .collect::<Vec<_>>()
        .join(", ");
    format!(
        "study [{}/{n}] {}: {:.1} s{}{}; {}",
        k + 1,
        r.label,
        r.wall_s,
        r.peak_memory_bytes.map_or(String::new(), |b| format!(
            ", {:.0} MiB",
            b as f64 / 1048576.0
        )),
        if errs.is_empty() {
            String::new()
        } else {
            format!("; {errs}")
        },
        short(&r.status, 200)
    )
}

/// Draws OUT/study.png from OUT/study.csv with `post chart` (the program
/// beside mps-fem): the metric's errors against wall time, one labelled
/// point per run.
pub fn chart(o: &Options) -> Result<PathBuf, String> {
    let name = o.case_path.file_name().unwrap_or(o.case_path.as_os_str());
    let title = format!("{}: error against wall time", name.to_string_lossy());
    let post = o
        .exe
        .with_file_name(format!("post{}", std::env::consts::EXE_SUFFIX));
    let png = o.out.join("study.png");
    let columns = o
        .metric
        .charted()
        .iter()
        .map(|c| format!("{c}={}", c.trim_end_matches("_pct").replace('_', " ")))
        .collect::<Vec<_>>()
        .join(",");
    let done = Command::new(&post)
        .arg("chart")
        .arg(o.out.join("study.csv"))
        .args(["--x", "wall_s", "--labels", "label", "--columns", &columns])
        .args(["--title", &title, "--x-label", "wall time (s)"])
        .args([
            "--y-label",
            "error (%)",
            "--legend",
            "upper-right",
            "--quiet",
            "-o",
        ])
        .arg(&png)
        .output()
        .map_err(|e| {
            format!(
                "cannot run {} for the chart: {e}; build it (cargo build --release -p post)",
                post.display()
            )
        })?;
    if !done.status.success() {
        return Err(format!(
            "post chart: {}",
            String::from_utf8_lossy(&done.stderr).trim()
        ));
    }
    Ok(png)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists_parse_and_refuse_bad_items() {
        let v = parse_list("--dp", "0.0073, 0.00487").unwrap();
        assert_eq!(v.len(), 2);
        assert_eq!((v[1].value, v[1].text.as_str()), (0.00487, "0.00487"));
        for bad in ["0.01,x", "0.01,,0.02", "-0.01", "0", "inf", "0.01,0.010"] {
            let e = parse_list("--dp", bad).unwrap_err();
            assert!(e.starts_with("--dp "), "{e}");
        }
    }

    const DAM: &str = "[simulation]\ndimension = 2\ndp = 0.02\nend_time = 0.1\ncourant = 0.2\noutput_interval = 0.05\n\
        [tank]\nmin = [0.0, 0.0]\nmax = [1.0, 1.0]\n[[fluid_blocks]]\nmin = [0.0, 0.0]\nmax = [0.2, 0.4]\n";

    #[test]
    fn points_are_the_cartesian_product_and_a_refused_value_names_its_option() {
        let case = Case::parse(DAM, Path::new("c.toml")).unwrap();
        let sweep = Sweep {
            dp: Some(parse_list("--dp", "0.02,0.01").unwrap()),
            ppe_tolerance: None,
            courant: Some(parse_list("--courant", "0.1,0.3").unwrap()),
        };
        let p = points(&case, Path::new("c.toml"), &sweep, Some(0.05)).unwrap();
        let labels: Vec<&str> = p.iter().map(|p| p.label.as_str()).collect();
        assert_eq!(
            labels,
            ["dp0.02_c0.1", "dp0.02_c0.3", "dp0.01_c0.1", "dp0.01_c0.3"]
        );
        assert_eq!((p[3].dp(), p[3].courant()), (0.01, 0.3));
        assert_eq!(p[0].case.simulation.end_time, 0.05);
        assert!(p.iter().all(|p| p.edited));
        // mps.courant_max = 0.5: 0.9 is refused before anything runs.
        let sweep = Sweep {
            courant: Some(parse_list("--courant", "0.2,0.9").unwrap()),
            ..Sweep::default()
        };
        let e = points(&case, Path::new("c.toml"), &sweep, None).unwrap_err();
        assert!(
            e.starts_with("--courant 0.9: ") && e.contains("courant_max"),
            "{e}"
        );
        // No sweep: the case itself, not edited.
        let p = points(&case, Path::new("c.toml"), &Sweep::default(), None).unwrap();
        assert_eq!(
            (p.len(), p[0].label.as_str(), p[0].edited),
            (1, "case", false)
        );
    }

    #[test]
    fn rows_write_csv_and_markdown() {
        let r = Row {
            label: "dp0.02".into(),
            dp: 0.02,
            ppe_tolerance: 1e-7,
            courant: f64::NAN,
            particles: Some(1000),
            steps: None,
            wall_s: 1.5,
            peak_memory_bytes: Some(3 << 20),
            status: "finished".into(),
            failed: false,
            errors: vec![1.5, f64::NAN],
        };
        let h = header(Metric::Plate);
        let line = csv_row(&r);
        assert_eq!(h.split(',').count(), line.split(',').count());
        assert!(
            line.starts_with("dp0.02,2e-2,1e-7,NaN,1000,NaN,1.5e0,3145728,finished,1.5e0,NaN"),
            "{line}"
        );
        let md = markdown(&[r], Metric::Plate);
        assert!(
            md.contains("| dp0.02 | 0.02 | 1e-7 | - | 1000 | - | 1.5 | 3 | finished | 1.5 | - |"),
            "{md}"
        );
    }
}
