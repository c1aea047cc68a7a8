//! Issue 10 over real MPI: `mpirun -np N mps-fem run` against one process.
//! Built only with the `mpi` feature, where Open MPI is installed:
//! `cargo test --release -p mps-fem --features mpi --test mpi` (README,
//! "Beyond one machine"). The default suite checks the same decomposition
//! with ranks as threads (`tests/decomposition.rs`).
#![cfg(feature = "mpi")]

mod common;
use common::*;
use std::path::Path;
use std::process::Command;

fn mps_fem() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mps-fem"))
}

/// `mpirun -np ranks mps-fem ARGS` (one thread a rank); the exit status.
fn mpirun(ranks: usize, args: &[&str]) -> std::process::Output {
    Command::new("mpirun")
        .args(["--allow-run-as-root", "--oversubscribe", "-np"])
        .arg(ranks.to_string())
        .arg(env!("CARGO_BIN_EXE_mps-fem"))
        .args(args)
        .args(["--threads", "1", "--quiet"])
        .output()
        .expect("mpirun (Open MPI: apt-get install openmpi-bin libopenmpi-dev)")
}

fn one(args: &[&str]) {
    let o = mps_fem()
        .args(args)
        .args(["--threads", "1", "--quiet"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn ok(o: std::process::Output) {
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Largest difference of the probe columns of two runs (Pa).
fn probes_apart(a: &Path, b: &Path) -> f64 {
    let (ha, ra) = read_csv(&a.join("probes.csv"));
    let (hb, rb) = read_csv(&b.join("probes.csv"));
    assert_eq!(ha, hb);
    assert_eq!(ra.len(), rb.len(), "as many probe rows");
    ra.iter()
        .zip(&rb)
        .flat_map(|(x, y)| x.iter().zip(y).skip(1).map(|(p, q)| (p - q).abs()))
        .fold(0.0, f64::max)
}

/// Asserts the probe histories of the still tank within ten times the
/// PPE's relative tolerance (1e-7) of rho g H (probes.csv keeps 7 digits:
/// its rounding is 3e-7 of rho g H).
fn probes_within_ppe_tolerance(a: &Path, b: &Path, what: &str) {
    let rgh = 1000.0 * 9.81 * 0.3;
    let d = probes_apart(a, b);
    println!("{what}: probes apart by {:.2e} of rho g H", d / rgh);
    assert!(d < 1e-6 * rgh, "{what}: probes apart by {d} Pa");
}

fn case(name: &str) -> String {
    repo().join("cases").join(name).display().to_string()
}

/// Runs `cases/NAME` (with `extra` options) in one process into `one` and
/// on two ranks into `two`, in a temporary folder.
fn one_and_two(
    name: &str,
    extra: &[&str],
) -> (tempfile::TempDir, std::path::PathBuf, std::path::PathBuf) {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("one"), tmp.path().join("two"));
    let c = case(name);
    let args = |dir: &Path| {
        let mut v = vec![
            "run".to_string(),
            c.clone(),
            "--out".into(),
            dir.display().to_string(),
        ];
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let (va, vb) = (args(&a), args(&b));
    one(&va.iter().map(String::as_str).collect::<Vec<_>>());
    ok(mpirun(
        2,
        &vb.iter().map(String::as_str).collect::<Vec<_>>(),
    ));
    (tmp, a, b)
}

/// Mean of each probe column over t >= t0, with its standard error (the
/// samples' spread over the square root of their effective number, from
/// the lag-1 autocorrelation: N (1 - rho) / (1 + rho)).
fn means(dir: &Path, t0: f64) -> Vec<(f64, f64)> {
    let (_, rows) = read_csv(&dir.join("probes.csv"));
    let late: Vec<&Vec<f64>> = rows.iter().filter(|r| r[0] >= t0).collect();
    let n = late.len() as f64;
    (1..rows[0].len())
        .map(|c| {
            let x: Vec<f64> = late.iter().map(|r| r[c]).collect();
            let m = x.iter().sum::<f64>() / n;
            let var = x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / n;
            let lag = x.windows(2).map(|w| (w[0] - m) * (w[1] - m)).sum::<f64>() / (n - 1.0);
            let rho = (lag / var).clamp(0.0, 0.999);
            let n_eff = n * (1.0 - rho) / (1.0 + rho);
            (m, (var / n_eff).sqrt())
        })
        .collect()
}

// Two runs that differ by the PPE's iterates alone (the ranks' multigrid
// is block Jacobi: its error gathers at the cuts) part like any two MPS
// runs whose solves differ within tolerance: the difference grows about
// tenfold every 0.05 s in the still tank (one process at PPE tolerance
// 1e-6 against 1e-7 parts the same way: 5e-9 m at 0.2 s, 5e-5 m at
// 0.5 s). So the histories are compared step by step while that growth is
// below the tolerance, and by what a user reads off them after.

#[test]
fn two_ranks_hold_the_hydrostatic_tank_as_one_process() {
    let (_tmp, a, b) = one_and_two("hydrostatic-2d.toml", &["--end", "0.2"]);
    assert_eq!(summary(&b)["mpi"]["ranks"], 2);
    assert_eq!(summary(&a)["particles"], summary(&b)["particles"]);
    probes_within_ppe_tolerance(&a, &b, "hydrostatic, 0.2 s");
}

#[test]
fn two_ranks_hold_the_tank_for_two_seconds_with_the_same_mean_pressures() {
    let (_tmp, a, b) = one_and_two("hydrostatic-2d.toml", &[]);
    // The hydrostatic check's own measure (issue 2: the time average over
    // the second second, within 3 % of rho g h): the two averages of the
    // noisy signals agree within three standard errors of their
    // difference.
    for ((x, ex), (y, ey)) in means(&a, 1.0).iter().zip(means(&b, 1.0)) {
        let se = (ex * ex + ey * ey).sqrt();
        println!(
            "mean over 1-2 s: {x:.2} Pa (one process), {y:.2} Pa (2 ranks), standard error of the difference {se:.2} Pa"
        );
        assert!((x - y).abs() < 3.0 * se, "{x} vs {y} Pa");
    }
}

#[test]
fn two_ranks_break_the_dam_as_one_process_and_stay_balanced() {
    let (_tmp, a, b) = one_and_two("dam-break-2d.toml", &[]);
    let (fa, fb) = (frames(&a), frames(&b));
    assert_eq!(fa.len(), fb.len());
    let dp = 0.00365;
    let mut worst = 0.0f64;
    for (x, y) in fa.iter().zip(&fb) {
        assert_eq!(x.pos.len(), y.pos.len(), "the same particle count");
        worst = worst.max((front(x, dp) - front(y, dp)).abs());
    }
    println!("dam break: fronts apart by {:.2} dp at most", worst / dp);
    // The front is one particle's x: half a spacing is its resolution
    // (and 1.25 % of L, against the experiment's 15 % tolerance).
    assert!(worst < 0.5 * dp, "fronts apart by {worst} m");
    // Issue 10: the counts per rank stay within 10 % of each other.
    let s = summary(&b);
    let imb = s["mpi"]["worst_imbalance"].as_f64().unwrap();
    println!("dam break: worst imbalance {:.1} %", 100.0 * imb);
    assert!(imb <= 0.10, "imbalance {imb}");
}

#[test]
fn a_run_on_two_ranks_resumes_on_three_and_on_one() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("one"), tmp.path().join("many"));
    let c = case("hydrostatic-2d.toml");
    one(&["run", &c, "--out", a.to_str().unwrap(), "--end", "0.2"]);
    let bs = b.to_str().unwrap();
    ok(mpirun(2, &["run", &c, "--out", bs, "--end", "0.1"]));
    ok(mpirun(3, &["resume", bs, "--end", "0.15"]));
    assert_eq!(summary(&b)["mpi"]["ranks"], 3);
    one(&["resume", bs, "--end", "0.2"]);
    let s = summary(&b);
    assert!(s["mpi"].is_null(), "the last leg ran in one process");
    assert_eq!(s["status"], "finished");
    // Each leg writes a frame at its end: b has one at 0.15 s too.
    let (fa, fb) = (frames(&a), frames(&b));
    let (la, lb) = (fa.last().unwrap(), fb.last().unwrap());
    assert_eq!((la.step, la.pos.len()), (lb.step, lb.pos.len()));
    assert_eq!(fb.len(), fa.len() + 1);
    probes_within_ppe_tolerance(&a, &b, "resumed 2 -> 3 -> 1 ranks");
}

#[test]
fn two_ranks_deflect_the_hydrostatic_plate_as_one_process() {
    let (_tmp, a, b) = one_and_two("hydrostatic-plate.toml", &[]);
    // The plate's own measure (issue 5, `mps_fem::accuracy::plate`): the
    // mean mid-span deflection over the last 30 % of the run. Step by
    // step the histories part like the tank's (0.5 % of the peak at 1 s;
    // tests/decomposition.rs checks the first 0.3 s step by step).
    let case = mps_fem::case::Case::load(Path::new(&case("hydrostatic-plate.toml"))).unwrap();
    let (x, y) = (
        mps_fem::accuracy::plate(&a, &case).unwrap(),
        mps_fem::accuracy::plate(&b, &case).unwrap(),
    );
    let apart = (x.deflection - y.deflection).abs() / x.deflection.abs();
    println!(
        "plate: mean deflection {:.5e} m (one process), {:.5e} m (2 ranks): {:.3} % apart",
        x.deflection,
        y.deflection,
        100.0 * apart
    );
    // Issue 10: the structure's deflections within 0.1 %.
    assert!(apart <= 1e-3);
}

#[test]
fn two_ranks_break_the_3d_dam_as_one_process() {
    let (_tmp, a, b) = one_and_two("dam-break-3d.toml", &["--end", "0.02"]);
    let (fa, fb) = (frames(&a), frames(&b));
    assert_eq!(fa.len(), fb.len());
    let dp = mps_fem::case::Case::load(Path::new(&case("dam-break-3d.toml")))
        .unwrap()
        .dp();
    for (x, y) in fa.iter().zip(&fb) {
        assert_eq!(x.pos.len(), y.pos.len(), "the same particle count");
        let dx = positions_apart(x, y);
        println!(
            "3D dam break, step {}: positions {:.1e} dp apart",
            x.step,
            dx / dp
        );
        // Within a millionth of dp over the first 0.02 s (measured 4e-9).
        assert!(dx < 1e-6 * dp);
    }
}

/// The rough dam break of tests/checkpoint.rs (a fixed dt of 5e-3 s at
/// dp = 0.0073: particles pushed out through the floor from t = 0.145 s)
/// with three retries, on two ranks: the ranks agree on the trouble,
/// rewind their own particles together and finish, with one probe row a
/// step.
#[test]
fn two_ranks_retry_a_troubled_window_together() {
    let tmp = tempfile::tempdir().unwrap();
    let file = write_case(tmp.path(), "cases/dam-break-2d.toml", "rough.toml", |c| {
        make_rough(c, 3)
    });
    let run = tmp.path().join("run");
    let (f, r) = (file.display().to_string(), run.display().to_string());
    ok(mpirun(2, &["run", &f, "--out", &r]));
    let s = summary(&run);
    assert_eq!(s["status"], "finished", "{s}");
    assert_eq!(s["mpi"]["ranks"], 2);
    assert!(s["retried_steps"].as_u64().unwrap() >= 1, "{s}");
    let log = std::fs::read_to_string(run.join("log.txt")).unwrap();
    assert!(log.contains("retrying with dt/2"), "{log}");
    let (_, rows) = read_csv(&run.join("probes.csv"));
    assert_eq!(rows.len() as u64, s["steps"].as_u64().unwrap() + 1);
    assert!(rows.windows(2).all(|w| w[1][0] > w[0][0]));
    assert_eq!(frames(&run).len(), 7);
}
