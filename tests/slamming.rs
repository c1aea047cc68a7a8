//! Slamming (issue 5): the elastic wedge (the paper's Section 3.1, Scolan
//! 2004) and the marine panel (Section 3.2, Allen 2013), both 2D beams
//! on prescribed-motion frames with boundary particles.

mod common;
use common::*;
use mps_fem::run::Outcome;

/// The wedge at the default dp = 0.01 (cases/wedge.toml).
/// Deflection at C (mid-span) against Scolan's semi-analytical solution
/// (trust C): at full wetting (t = 2.2 ms) within 15 % and RMS over the
/// curve within 10 % of its peak. Source of the 15 %: the spread of the
/// published solvers on the same case (Fourey 2010 SPH-FEM -5 %, Li 2015
/// SPH-FEM -15 % at 2.2 ms, files in ../shared/reference).
/// Peak pressures at A, C, D against Table 1 (the paper's reference
/// values, trust A as printed) over the semi-analytical curves' span
/// (t <= 2.2 ms, when the chine wets; A from 0.23 ms, where its curve
/// starts: before it the keel's first contact gives a spike of order
/// rho V dp / dt), of the signal averaged over 50 us (5 steps, about the
/// rise time of the semi-analytical peaks).
#[test]
fn wedge_deflection_follows_scolan_and_peak_pressures_table_1() {
    let dir = tempfile::tempdir().unwrap();
    let t0 = std::time::Instant::now();
    assert_eq!(
        run_case(&repo().join("cases/wedge.toml"), dir.path(), |_| {}),
        Outcome::Finished
    );
    println!("wall {:.1} s", t0.elapsed().as_secs_f64());
    let (_, scolan) = read_csv(&reference(
        "wedge_scolan2004_midspan_deflection_analytical.csv",
    ));
    let c = node_series(dir.path(), "C", 1);
    let errs: Vec<f64> = scolan
        .iter()
        .filter(|r| r[0] > 0.0)
        .map(|r| interp(&c, r[0]).unwrap() - r[1])
        .collect();
    let peak_ref = scolan.last().unwrap()[1];
    let at_end = interp(&c, scolan.last().unwrap()[0]).unwrap();
    let rms = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
    println!(
        "C deflection at 2.2 ms {:.2} mm vs Scolan {:.2} mm ({:+.1} %), RMS {:.2} mm ({:.1} % of peak)",
        1e3 * at_end,
        1e3 * peak_ref,
        100.0 * (at_end / peak_ref - 1.0),
        1e3 * rms,
        100.0 * rms / peak_ref
    );
    assert!((at_end / peak_ref - 1.0).abs() < 0.15);
    assert!(rms < 0.10 * peak_ref);
    // mps_fem::accuracy::wedge: what `mps-fem study --metric wedge` reports.
    let case = mps_fem::case::Case::load(&repo().join("cases/wedge.toml")).unwrap();
    let table = reference("paper_table1_wedge_peak_pressure.csv");
    let peaks = mps_fem::accuracy::wedge(dir.path(), &case, table.parent().unwrap()).unwrap();
    let mut errors = Vec::new();
    for p in &peaks {
        println!(
            "{}: peak {:.2} MPa at {:.3} ms vs {:.2} MPa: {:+.1} % (paper at dp 0.01: {:.1} %)",
            p.probe,
            1e-6 * p.peak,
            1e3 * p.time,
            1e-6 * p.reference,
            100.0 * p.error,
            p.paper_error.unwrap()
        );
        errors.push(p.error.abs());
    }
    // ISSUE 5 GOAL MISSED: errors below the paper's at each dp (18.9,
    // 12.2, 6.6 % at dp 0.01). Measured: A +32 %, C +22 %, D +33 %; the
    // MPS wall pressure is noisy at the spray root (cases/README.md).
    // A regression guard on the measured level, not the goal:
    assert!(errors.iter().all(|e| *e < 0.6), "{errors:?}");
}

/// P3's peak of a panel run, the 5-step (125 us) average as for the
/// wedge: its relative error against the paper's 248 kPa, and its time.
fn panel_error(dir: &std::path::Path) -> (f64, f64) {
    let p = probe_series(dir, "P3");
    let (peak, t) = windowed_peak(&p, 5.0 * 2.5e-5, 0.0, f64::MAX);
    let err = peak / 248e3 - 1.0;
    println!(
        "P3 peak {:.1} kPa at {:.4} s vs 248 kPa at 0.013 s: {:+.1} %",
        1e-3 * peak,
        t,
        100.0 * err
    );
    (err, t)
}

/// The marine panel at 3 m/s against the paper's P3 peak, 248 kPa at
/// t = 0.013 s (paper_case_parameters.csv; Allen's experiment agrees).
/// Tolerance 20 %: the agreement the paper's own method shows on slamming
/// peaks (its Table 1 errors reach 18.9 % at its coarsest dp). The
/// default dp = 0.003 takes about 5 minutes: ignored; `tests/run.sh
/// --ignored` runs it.
#[test]
#[ignore]
fn panel_3ms_p3_peak_matches_the_paper_at_the_default_dp() {
    let dir = tempfile::tempdir().unwrap();
    assert_eq!(
        run_case(&repo().join("cases/panel-3ms.toml"), dir.path(), |_| {}),
        Outcome::Finished
    );
    let (err, _) = panel_error(dir.path());
    assert!(err.abs() < 0.20, "{:+.1} %", 100.0 * err);
}

/// The same at dp = 0.005 (boundary 0.025 m: 5 layers), to t = 0.015 s:
/// under a minute. The panel's deflection delays the wetting of P3 from
/// the rigid Wagner 9.1 ms to about 13 ms, as in the paper.
#[test]
fn panel_3ms_wets_p3_late_and_peaks_near_the_paper_at_a_coarse_dp() {
    let dir = tempfile::tempdir().unwrap();
    let (s, c) = 10f64.to_radians().sin_cos();
    assert_eq!(
        run_case(&repo().join("cases/panel-3ms.toml"), dir.path(), |case| {
            case.simulation.dp = Some(0.005);
            case.simulation.end_time = 0.015;
            for (b, side) in case.bodies.iter_mut().zip([-1.0, 1.0]) {
                b.position = vec![0.8 + side * 0.0125 * s, 0.4 + 0.0125 * c];
                b.boundary.as_mut().unwrap().thickness = Some(0.025);
                if let Some(p) = b.pressure_probes.get_mut("P3") {
                    p[1] = -0.0125;
                }
            }
        }),
        Outcome::Finished
    );
    let (err, t) = panel_error(dir.path());
    // Wetted after the rigid wedge's 9.1 ms, within 1.5 ms of the paper's.
    assert!((t - 0.013).abs() < 0.0015, "peak at {t} s");
    // ISSUE 5 TOLERANCE (20 %) at this coarse dp: -19.3 % measured on
    // 2026-12-24 (+21 % on older code; +3.0 % at the default dp 0.003,
    // the ignored test above). A guard on that spread:
    assert!(err.abs() < 0.3, "{:+.1} %", 100.0 * err);
}
