//! The deformable floating box of Section 4.1 (issue 7 item 3):
//! cases/floating-box-3d.toml starts at equilibrium, and the sweep over the
//! five moduli (cases/floating-box-3d.sh) runs end to end.

mod common;

use common::{body_rows, read_csv, repo, run_case, run_script, tool_binaries};
use mps_fem::run::Outcome;

/// The box's height (m) and its cg at t = 0 (the case's geometry).
const H: f64 = 0.0384;
const CG: [f64; 3] = [0.592, 0.072, 0.0352];

/// The largest |x - x0|, |y - y0|, |z - z0| of the box's cg over the rows
/// with t <= t_end (bodies.csv rows as `body_rows` gives them).
fn drift(rows: &[Vec<f64>], t_end: f64) -> [f64; 3] {
    let mut d = [0.0f64; 3];
    for r in rows.iter().filter(|r| r[0] <= t_end + 1e-9) {
        for a in 0..3 {
            d[a] = d[a].max((r[1 + a] - CG[a]).abs());
        }
    }
    d
}

/// The issue's check: the box starts at equilibrium, "no drift in the
/// first 0.2 s beyond 1 % of the box height" (issue 7, What it must show).
/// The case holds the box for its first 0.1 s while the fluid's pressure
/// builds up from zero (`hold_until`), so 0.1 s of this is free floating;
/// the dam-break column is collapsing meanwhile (its bore reaches the bow
/// at about 0.3 s).
#[test]
fn the_floating_box_starts_at_equilibrium() {
    let dir = tempfile::tempdir().unwrap();
    let case = repo().join("cases/floating-box-3d.toml");
    let t0 = std::time::Instant::now();
    let out = run_case(&case, dir.path(), |c| c.simulation.end_time = 0.2);
    assert_eq!(out, Outcome::Finished);
    println!("wall {:.1} s", t0.elapsed().as_secs_f64());
    let rows = body_rows(dir.path(), "box");
    assert!(rows.len() > 150, "{} rows", rows.len());
    // Held: nothing moves before 0.1 s.
    let held = drift(&rows, 0.1 - 1e-3);
    assert!(held.iter().all(|&d| d == 0.0), "moved while held: {held:?}");
    let [dx, dy, dz] = drift(&rows, 0.2);
    // Mean fluid force over the free part against the weight (rho_s V g).
    let weight = 625.0 * 0.384 * 0.096 * H * 9.81;
    let free: Vec<f64> = rows.iter().filter(|r| r[0] > 0.1).map(|r| r[15]).collect();
    let fz = free.iter().sum::<f64>() / free.len() as f64;
    println!(
        "drift over 0.2 s: surge {:.3} mm, sway {:.3} mm, heave {:.3} mm ({:.2} % of h); \
         fz over (0.1, 0.2] s {fz:.3} N against the weight {weight:.3} N",
        1e3 * dx,
        1e3 * dy,
        1e3 * dz,
        100.0 * dz / H
    );
    for (what, d) in [("surge", dx), ("sway", dy), ("heave", dz)] {
        assert!(
            d <= 0.01 * H,
            "{what} drift {:.3} mm: more than 1 % of the box height ({:.3} mm)",
            1e3 * d,
            1e3 * 0.01 * H
        );
    }
}

/// The sweep script at a tiny resolution (dp 0.0128: the box 30 x 8 x 3
/// particles; 0.12 s, released at once: `--hold 0`, so the box bends
/// under its weight while the fluid's pressure builds up): five run
/// folders, sweep.csv with a row per modulus in order, the charts, and the
/// softer box deforming more (under the same loads the deflection scales
/// with 1/E; the softest, E = 0.1 MPa, has passed about a fifth of its
/// first period, 0.6 s, by 0.12 s, the others more).
#[test]
fn the_sweep_script_runs_end_to_end() {
    let out = tempfile::tempdir().unwrap();
    let bin = tool_binaries(env!("CARGO_BIN_EXE_mps-fem"));
    let sweep = out.path().join("sweep");
    let t0 = std::time::Instant::now();
    let args = ["--dp", "0.0128", "--end", "0.12", "--hold", "0"];
    let mut a = vec![sweep.as_os_str()];
    a.extend(args.iter().map(std::ffi::OsStr::new));
    let stdout = run_script("cases/floating-box-3d.sh", &a, &bin);
    println!("wall {:.1} s\n{stdout}", t0.elapsed().as_secs_f64());
    let (names, rows) = read_csv(&sweep.join("sweep.csv"));
    assert_eq!(&names[..2], ["E_MPa", "Delta_max"]);
    assert_eq!(rows.len(), 5);
    let e: Vec<f64> = rows.iter().map(|r| r[0]).collect();
    assert_eq!(e, [0.1, 0.5, 1.0, 5.0, 10.0]);
    let delta: Vec<f64> = rows.iter().map(|r| r[1]).collect();
    assert!(delta.iter().all(|d| d.is_finite() && *d > 0.0), "{delta:?}");
    assert!(
        delta.windows(2).all(|w| w[0] > w[1]),
        "Delta should fall as E rises: {delta:?}"
    );
    // Nine bottom probes, each with a positive maximum (the box is wetted).
    let probes: Vec<usize> = (0..names.len())
        .filter(|&j| names[j].starts_with("pmax_"))
        .collect();
    assert_eq!(probes.len(), 9, "{names:?}");
    assert!(rows.iter().all(|r| probes.iter().all(|&j| r[j] > 0.0)));
    let (pn, prof) = read_csv(&sweep.join("pressure_profile.csv"));
    assert_eq!(pn.len(), 6, "{pn:?}");
    assert_eq!(prof.len(), 9);
    for f in ["delta.png", "pressure_profile.png", "sweep.md"] {
        let len = std::fs::metadata(sweep.join(f)).map_or(0, |m| m.len());
        assert!(len > 0, "{f} missing or empty");
    }
    for e in ["0.1", "0.5", "1", "5", "10"] {
        assert!(sweep.join(format!("E{e}MPa/deformation.csv")).exists());
    }
    // Nothing written into the repository.
    assert!(!repo().join("cases/E0.1MPa.toml").exists());
}
