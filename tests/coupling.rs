//! Fluid-structure coupling (issue 5): the serial staggered scheme with
//! boundary particles on a rigid box and on an elastic plate.

mod common;
use common::*;
use mps_fem::run::Outcome;
use std::path::Path;

/// cases/floating-rest.toml: a box of density 500 (0.2 x 0.1 m) starts at
/// its Archimedes draft (0.05 m) in still water. Tolerance from issue 5:
/// the platform floats at its equilibrium draft within 2 % (of its
/// height, here 2 mm). The draft is measured against the still-water
/// level away from the box (MPS free surfaces settle by a fraction of dp).
#[test]
fn floating_box_stays_at_its_archimedes_draft() {
    let dir = tempfile::tempdir().unwrap();
    let case = repo().join("cases/floating-rest.toml");
    let t0 = std::time::Instant::now();
    assert_eq!(run_case(&case, dir.path(), |_| {}), Outcome::Finished);
    println!("wall {:.1} s", t0.elapsed().as_secs_f64());
    let (h, d0, dp) = (0.1, 0.05, 0.005);
    let rows = body_rows(dir.path(), "box");
    assert!(rows.len() > 1000);
    let heave = rows
        .iter()
        .map(|r| (r[2] - 0.3).abs())
        .fold(0.0f64, f64::max);
    let roll = rows.iter().map(|r| r[3].abs()).fold(0.0f64, f64::max);
    println!(
        "max heave {:.2} mm ({:.2} % of h), max roll {:.4} rad",
        1e3 * heave,
        100.0 * heave / h,
        roll
    );
    let mut worst = 0.0f64;
    for f in frames(dir.path()) {
        let level = water_level(&f, dp, &[(0.05, 0.25), (0.75, 0.95)]);
        let y = rows
            .iter()
            .min_by(|a, b| (a[0] - f.time).abs().total_cmp(&(b[0] - f.time).abs()))
            .unwrap()[2];
        let draft = level - (y - 0.5 * h);
        println!(
            "t = {:.2} s level {:.4} m box cg {:.4} m draft {:.4} m ({:+.2} % of h)",
            f.time,
            level,
            y,
            draft,
            100.0 * (draft - d0) / h
        );
        worst = worst.max((draft - d0).abs() / h);
    }
    // Issue 5's tolerance: 2 % of h. The case carries the wall pressures
    // to the box's faces (`face_pressure`), puts the water's zero of
    // pressure half a spacing above its top layer (`mps.free_surface =
    // "ghost"`) and resolves h with 20 spacings (dp = 0.005). Measured:
    // at most 1.1 % of h, mean +0.06 %, RMS 0.5 % (to 3 s the same worst,
    // mean -0.08 %). At dp = 0.01 the box's heave about its draft reaches
    // 2.8 % by 1.5 s and 3.7 % by 3 s; with Eqs. 10-11's p = 0 on the top
    // layer it was 5.6 % with the faces and 4.6 % without either.
    assert!(
        worst < 0.02,
        "draft off by {:.2} % of h (measured 1.1 %, target 2 %)",
        100.0 * worst
    );
    assert!(
        heave / h < 0.04,
        "heave {:.2} % of h (measured 1.2 %)",
        100.0 * heave / h
    );
    assert!(roll < 0.05, "roll {roll} rad");
}

/// cases/hydrostatic-plate.toml (Fourey et al. 2017): tolerances from
/// issue 5: mid-span deflection within 5 % of the analytic
/// -g (rho_f H + rho_s h) L^4 / (384 D) = -6.860e-5 m (own weight
/// included) after the oscillation settles (mean over t in [0.7, 1] s);
/// pressure on the plate within 3 % of rho g H (the fluid's total force on
/// the plate over its length, same window).
#[test]
fn hydrostatic_plate_deflects_as_the_clamped_plate_formula() {
    let dir = tempfile::tempdir().unwrap();
    let case = repo().join("cases/hydrostatic-plate.toml");
    let t0 = std::time::Instant::now();
    assert_eq!(run_case(&case, dir.path(), |_| {}), Outcome::Finished);
    println!("wall {:.1} s", t0.elapsed().as_secs_f64());
    // mps_fem::accuracy::plate (what `mps-fem study --metric plate`
    // reports) takes E I, rho_s A, L and H from the case; the case's plate
    // modulus is E / (1 - nu^2) of the formula's D with E = 67.5 GPa,
    // nu = 0.34, h = 0.05 m.
    let p =
        mps_fem::accuracy::plate(dir.path(), &mps_fem::case::Case::load(&case).unwrap()).unwrap();
    let (e, nu, h): (f64, f64, f64) = (67.5e9, 0.34, 0.05);
    let d = e * h * h * h / (12.0 * (1.0 - nu * nu));
    let w = -9.81 * (1000.0 * 2.0 + 2700.0 * h) / (384.0 * d);
    assert!((p.analytic / w - 1.0).abs() < 1e-6, "{} vs {w}", p.analytic);
    assert!(p.samples > 200);
    println!(
        "mid-span {:.4e} m vs {:.4e} m: error {:.2} %, spread {:.2e} m",
        p.deflection,
        p.analytic,
        100.0 * p.deflection_error,
        p.spread
    );
    assert!(
        p.deflection_error < 0.05,
        "deflection error {:.2} %",
        100.0 * p.deflection_error
    );
    println!(
        "mean pressure on the plate {:.1} Pa vs rho g H {:.1} Pa: {:.2} %",
        p.pressure,
        p.hydrostatic,
        100.0 * p.pressure_error
    );
    assert!(
        p.pressure_error < 0.03,
        "pressure error {:.2} %",
        100.0 * p.pressure_error
    );
}

/// A body's pressure probe reads its wall particles: the keel probe of a
/// box floating at its Archimedes draft d = 0.05 m reads rho g d. The
/// tolerance, 5 %, is the hydrostatic case's (issue 2: 3 % on the fluid
/// pressure) plus the box's heave about its draft (about 2 % of d here).
#[test]
fn a_body_pressure_probe_reads_the_hydrostatic_pressure_at_the_keel() {
    let dir = tempfile::tempdir().unwrap();
    let case = repo().join("cases/floating-rest.toml");
    let outcome = run_case(&case, dir.path(), |c| {
        // The case's dp 0.005 resolves the draft finely; the probe's
        // reading needs no more than dp 0.01.
        c.simulation.dp = Some(0.01);
        c.simulation.end_time = 0.5;
        c.bodies[0]
            .pressure_probes
            .insert("keel".into(), vec![0.0, -0.05]);
        c.bodies[0]
            .pressure_probes
            .insert("deck".into(), vec![0.0, 0.05]);
    });
    assert_eq!(outcome, Outcome::Finished);
    let text = std::fs::read_to_string(dir.path().join("probes.csv")).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    assert_eq!(header, ["t", "deck", "keel"]);
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|s| s.parse().unwrap()).collect())
        .filter(|r: &Vec<f64>| r[0] >= 0.25)
        .collect();
    let mean = |k: usize| rows.iter().map(|r| r[k]).sum::<f64>() / rows.len() as f64;
    let expect = 1000.0 * 9.81 * 0.05;
    println!(
        "keel {:.1} Pa vs rho g d {expect:.1} Pa; deck {:.1} Pa",
        mean(2),
        mean(1)
    );
    assert!((mean(2) - expect).abs() < 0.05 * expect, "keel {}", mean(2));
    // The deck is dry.
    assert!(mean(1).abs() < 0.02 * expect, "deck {}", mean(1));
}

/// The added-mass instability on the floating box (density 500) and its
/// remedies. Without relaxation the explicit scheme's fluid force flips by
/// about twice the box's weight from step to step, and the run must say
/// so; with sub-iterations (Aitken) the force changes by under 5 % of the
/// weight a step (the relaxed explicit scheme: about 0.3 %), every step
/// converges, and it takes few sub-iterations. The 5 % is a bound on what
/// is a smooth force at dt = 1 ms for a box heaving by millimetres. The
/// added-mass correction (`added_mass`, one fluid step a step, no
/// relaxation) must meet the same bound with m_a = 16 kg/m, the heave
/// added mass of a flat 0.2 m face on a free surface, rho pi B^2 / 8 =
/// 15.7 kg/m (1.6 times the box's 10 kg/m: the explicit step's factor).
#[test]
fn sub_iterations_remove_the_added_mass_flip_that_the_explicit_scheme_reports() {
    let case = repo().join("cases/floating-rest.toml");
    let weight = 10.0 * 9.81;
    let run = |iterations: usize, relaxation: f64| run_box(&case, iterations, relaxation, 0.0);
    let (explicit, s0) = run(1, 1.0);
    println!("explicit, no relaxation: mean step change {explicit:.2} N; {s0}");
    assert!(explicit > weight, "no flip: {explicit} N");
    assert!(s0["added_mass_warnings"].as_u64().unwrap() >= 1, "{s0}");
    let (implicit, s1) = run(20, 0.5);
    println!("sub-iterations: mean step change {implicit:.2} N; {s1}");
    assert!(implicit < 0.05 * weight, "{implicit} N");
    assert_eq!(s1["unconverged_steps"], 0, "{s1}");
    assert_eq!(s1["added_mass_warnings"], 0, "{s1}");
    let mean = s1["mean_sub_iterations"].as_f64().unwrap();
    assert!(mean > 1.0 && mean < 5.0, "{mean}");
    let (corrected, s2) = run_box(&case, 1, 1.0, 16.0);
    println!("added-mass correction: mean step change {corrected:.2} N; {s2}");
    assert!(corrected < 0.05 * weight, "{corrected} N");
    assert_eq!(s2["added_mass_warnings"], 0, "{s2}");
}

/// The floating box of cases/floating-rest.toml at dp 0.01 for 0.3 s
/// with these coupling settings and added mass: the mean step-to-step
/// change of its fluid force fy (N) and summary.json's coupling block.
fn run_box(
    case: &Path,
    iterations: usize,
    relaxation: f64,
    added_mass: f64,
) -> (f64, serde_json::Value) {
    let dir = tempfile::tempdir().unwrap();
    let out = run_case(case, dir.path(), |c| {
        // dp 0.01 (the case's 0.005 resolves the draft; the coupling's
        // flip shows at either).
        c.simulation.dp = Some(0.01);
        c.simulation.end_time = 0.3;
        c.coupling.relaxation = relaxation;
        c.coupling.iterations = iterations;
        c.bodies[0].added_mass = added_mass;
    });
    assert_eq!(out, Outcome::Finished);
    let fy: Vec<f64> = body_rows(dir.path(), "box").iter().map(|r| r[8]).collect();
    let change = fy.windows(2).map(|w| (w[1] - w[0]).abs()).sum::<f64>() / (fy.len() - 1) as f64;
    (change, summary(dir.path())["coupling"].clone())
}
