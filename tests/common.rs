//! Helpers shared by the workspace tests: run a case into a temporary run
//! folder through the library, read its outputs back.
#![allow(dead_code)]

use mps_fem::case::Case;
use mps_fem::frame::{self, Frame};
use mps_fem::run::{self, Outcome, RunOptions};
use mps_fem::state::Simulation;
use std::path::{Path, PathBuf};

/// The repository root (tests run from the mps-fem crate folder).
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_owned()
}

/// The shared reference data folder beside the repository.
pub fn reference(name: &str) -> PathBuf {
    let mut p = repo().parent().unwrap().join("shared/reference").join(name);
    if !p.exists() {
        // CI clones the repo next to a copy of shared/.
        p = repo().join("../shared/reference").join(name);
    }
    p
}

/// Reads a CSV with `#` comment lines and a header; returns header and rows.
pub fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty());
    let header = lines
        .next()
        .unwrap()
        .split(',')
        .map(|s| s.trim().to_owned())
        .collect();
    let rows = lines
        .map(|l| {
            l.split(',')
                .map(|s| s.trim().parse::<f64>().unwrap())
                .collect()
        })
        .collect();
    (header, rows)
}

/// Runs a case file (with optional overrides) into `dir`.
pub fn run_case(case_path: &Path, dir: &Path, edit: impl FnOnce(&mut Case)) -> Outcome {
    let mut case = Case::load(case_path).unwrap();
    edit(&mut case);
    let text = toml::to_string(&case).unwrap();
    let case = Case::parse(&text, case_path).unwrap();
    run::prepare_folder(dir).unwrap();
    let opts = RunOptions {
        quiet: true,
        ..RunOptions::new(&case, text, case_path)
    };
    match case.simulation.dimension {
        2 => run::run(
            &mut Simulation::<2>::from_case(&case, case_path).unwrap(),
            dir,
            &opts,
        )
        .unwrap(),
        _ => run::run(
            &mut Simulation::<3>::from_case(&case, case_path).unwrap(),
            dir,
            &opts,
        )
        .unwrap(),
    }
}

/// All frames of a run folder, in order.
pub fn frames(dir: &Path) -> Vec<Frame> {
    frame::list(dir)
        .unwrap()
        .iter()
        .map(|(_, p)| frame::read(p).unwrap())
        .collect()
}

/// The surge front z (m): the largest x of a fluid particle plus half a
/// spacing (`mps_fem::front`, which `post front` uses too).
pub fn front(f: &Frame, dp: f64) -> f64 {
    mps_fem::front::front_x(f, dp).expect("a frame with fluid")
}

/// Linear interpolation in a sorted (x, y) series (`mps_fem::accuracy`).
pub fn interp(series: &[(f64, f64)], x: f64) -> Option<f64> {
    mps_fem::accuracy::interp(series, x)
}

/// One column of a run folder's probes.csv as (t, value).
pub fn probe_series(dir: &Path, name: &str) -> Vec<(f64, f64)> {
    let text = std::fs::read_to_string(dir.join("probes.csv")).unwrap();
    let mut lines = text.lines();
    let k = lines
        .next()
        .unwrap()
        .split(',')
        .position(|c| c == name)
        .unwrap_or_else(|| panic!("no probe `{name}` in probes.csv"));
    lines
        .map(|l| {
            let c: Vec<f64> = l.split(',').map(|s| s.parse().unwrap()).collect();
            (c[0], c[k])
        })
        .collect()
}

/// One named node's displacement component (0: ux, 1: uy, ...) from a
/// run folder's nodes.csv as (t, value).
pub fn node_series(dir: &Path, node: &str, component: usize) -> Vec<(f64, f64)> {
    let text = std::fs::read_to_string(dir.join("nodes.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|c| c[2] == node)
        .map(|c| (c[0].parse().unwrap(), c[3 + component].parse().unwrap()))
        .collect()
}

/// The largest value of a series averaged over a centred window of
/// `window` seconds, over t in [t0, t1]: (value, time) (`mps_fem::accuracy`).
pub fn windowed_peak(series: &[(f64, f64)], window: f64, t0: f64, t1: f64) -> (f64, f64) {
    mps_fem::accuracy::windowed_peak(series, window, t0, t1)
}

/// bodies.csv rows of one body, the name column left out: 2D t, x, y,
/// theta, vx, vy, omega, fx, fy, m; 3D t, x, y, z, alpha, beta, theta, vx,
/// vy, vz, wx, wy, wz, fx, fy, fz, mx, my, mz.
pub fn body_rows(dir: &Path, name: &str) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(dir.join("bodies.csv")).unwrap();
    text.lines()
        .skip(1)
        .filter(|l| l.split(',').nth(1) == Some(name))
        .map(|l| {
            l.split(',')
                .enumerate()
                .filter(|(i, _)| *i != 1)
                .map(|(_, s)| s.parse::<f64>().unwrap())
                .collect()
        })
        .collect()
}

/// Still-water level (2D): mean over the given x ranges of the highest
/// fluid particle per dp-wide column, plus dp/2 (`mps_fem::gauges`).
pub fn water_level(f: &Frame, dp: f64, ranges: &[(f64, f64)]) -> f64 {
    mps_fem::gauges::still_level(f, dp, ranges)
}

/// nodes.csv rows of one named node, of body `body` (any body if empty):
/// (t, ux, uy, rz) in 2D, body frame.
pub fn node_rows(dir: &Path, body: &str, node: &str) -> Vec<[f64; 4]> {
    let text = std::fs::read_to_string(dir.join("nodes.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|c| (body.is_empty() || c[1] == body) && c[2] == node)
        .map(|c| {
            let v: Vec<f64> = c[3..].iter().map(|s| s.parse().unwrap()).collect();
            [c[0].parse().unwrap(), v[0], v[1], v[2]]
        })
        .collect()
}

/// Runs a repository shell script (`cases/...`) with `args` and the
/// tools of `bin` (`MPS_FEM_BIN`); asserts it succeeds and returns its
/// standard output.
pub fn run_script(script: &str, args: &[&std::ffi::OsStr], bin: &Path) -> String {
    let done = std::process::Command::new("bash")
        .arg(repo().join(script))
        .args(args)
        .env("MPS_FEM_BIN", bin)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&done.stdout).into_owned();
    assert!(
        done.status.success(),
        "{script} failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&done.stderr)
    );
    stdout
}

/// The folder of this profile's binaries, with mps-gen, beam-props and
/// post built (or rebuilt, when stale) beside mps-fem: cargo builds only
/// the binaries of a test's own package. `mps_fem` is the test's
/// `env!("CARGO_BIN_EXE_mps-fem")`.
pub fn tool_binaries(mps_fem: &str) -> PathBuf {
    let dir = Path::new(mps_fem).parent().unwrap().to_owned();
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = std::process::Command::new(cargo);
    cmd.current_dir(repo())
        .args(["build", "-p", "mps-gen", "-p", "beam-props", "-p", "post"]);
    if !cfg!(debug_assertions) {
        cmd.arg("--release");
    }
    assert!(cmd.status().unwrap().success(), "cargo build of the tools");
    dir
}

/// A repository case, edited, written to `dir/name`.
pub fn write_case(dir: &Path, src: &str, name: &str, edit: impl FnOnce(&mut Case)) -> PathBuf {
    let mut c = Case::load(&repo().join(src)).unwrap();
    edit(&mut c);
    let p = dir.join(name);
    std::fs::write(&p, toml::to_string(&c).unwrap()).unwrap();
    p
}

/// cases/dam-break-2d.toml made rough: dp = 0.0073 (800 fluid particles)
/// at a fixed dt of 5e-3 s, a Courant number near 1.4 at the bore (check
/// refuses it; `mps.courant_max` lets it run), so that near t = 0.145 s a
/// particle is pushed out through the floor; to 0.3 s, a frame every
/// 0.05 s, `retries` allowed.
pub fn make_rough(c: &mut Case, retries: u32) {
    let s = &mut c.simulation;
    s.dp = Some(0.0073);
    (s.dt, s.courant, s.dt_max) = (Some(0.005), None, None);
    s.end_time = 0.3;
    s.output_interval = 0.05;
    s.retries = retries;
    c.mps.courant_max = 100.0;
}

/// A run folder's summary.json.
pub fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// `BIN run CASE --out RUN --quiet` (BIN: the mps-fem binary).
pub fn run_quiet(bin: &str, case: &Path, run: &Path) -> std::process::Output {
    std::process::Command::new(bin)
        .args(["run", case.to_str().unwrap(), "--out"])
        .arg(run)
        .arg("--quiet")
        .output()
        .unwrap()
}

/// A frame's positions in id order.
pub fn by_id(f: &Frame) -> Vec<[f64; 3]> {
    let mut v = vec![[f64::NAN; 3]; f.id.len()];
    for (k, &id) in f.id.iter().enumerate() {
        v[id as usize] = f.pos[k];
    }
    v
}

/// The largest coordinate difference (m) of the same particles in two
/// frames.
pub fn positions_apart(a: &Frame, b: &Frame) -> f64 {
    by_id(a)
        .iter()
        .zip(&by_id(b))
        .map(|(p, q)| (0..3).map(|k| (p[k] - q[k]).abs()).fold(0.0, f64::max))
        .fold(0.0, f64::max)
}
