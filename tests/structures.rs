//! The structural solver on its own, against exact answers (issue 3):
//! beams (Euler-Bernoulli, Timoshenko), natural frequencies measured from
//! free vibration, Newmark energy and Rayleigh damping, hexahedra, rigid
//! bodies, moorings, and an elastic body in a moving frame. Every case is a
//! file in cases/, so what is tested is what users run.

mod common;
use common::{read_csv, repo, run_case};
use mps_fem::body::Body;
use mps_fem::case::Case;
use mps_fem::run::Outcome;
use mps_fem::state::Simulation;
use std::f64::consts::PI;
use std::path::{Path, PathBuf};

fn case_path(name: &str) -> PathBuf {
    repo().join("cases").join(name)
}

fn sim<const D: usize>(name: &str, edit: impl FnOnce(&mut Case)) -> Simulation<D> {
    let path = case_path(name);
    let mut case = Case::load(&path).unwrap();
    edit(&mut case);
    let text = toml::to_string(&case).unwrap();
    let case = Case::parse(&text, &path).unwrap();
    Simulation::<D>::from_case(&case, &path).unwrap()
}

/// Elastic displacement component `dof` (full numbering) of body 0.
fn u_of(b: &Body, dof: usize) -> f64 {
    b.elastic.as_ref().unwrap().displacement()[dof]
}

/// The steel section of the beam cases: E I and rho A.
const E: f64 = 2.1e11;
const I: f64 = 8.333333333333334e-6;
const RHO_A: f64 = 7850.0 * 0.01;

#[test]
fn cantilever_tip_load_matches_beam_theory_and_stays_static() {
    // Tolerance 0.5 % (issue 3); the Hermite element is exact at the nodes.
    let mut s = sim::<2>("cantilever-tip-2d.toml", |_| {});
    let exact = -1000.0 / (3.0 * E * I);
    let tip = 20 * 3 + 1;
    let u0 = u_of(&s.bodies[0], tip);
    let err = (u0 - exact).abs() / exact.abs();
    println!(
        "EB cantilever tip {u0:.6e} m, exact {exact:.6e} m, error {:.2e}",
        err
    );
    assert!(err < 0.005, "tip deflection error {err}");
    // Started in equilibrium under a constant load, it must stay there.
    for _ in 0..100 {
        s.advance().unwrap();
    }
    let drift = (u_of(&s.bodies[0], tip) - u0).abs() / u0.abs();
    assert!(drift < 1e-9, "a static state drifted by {drift}");
}

#[test]
fn thick_timoshenko_cantilever_matches_the_shear_corrected_deflection() {
    // Tolerance 1 % (issue 3). L = 0.25 m, h = 0.1 m: shear is 12 % of the tip deflection.
    let s = sim::<2>("timoshenko-thick-2d.toml", |_| {});
    let (l, p, a) = (0.25f64, 1000.0, 0.01);
    let g = E / (2.0 * 1.3);
    let bending = p * l.powi(3) / (3.0 * E * I);
    let shear = p * l / (5.0 / 6.0 * g * a);
    let exact = -(bending + shear);
    let tip = u_of(&s.bodies[0], 20 * 3 + 1);
    let err = (tip - exact).abs() / exact.abs();
    println!(
        "Timoshenko tip {tip:.6e} m, exact {exact:.6e} m (shear share {:.1} %), error {:.2e}",
        100.0 * shear / (bending + shear),
        err
    );
    assert!(err < 0.01, "Timoshenko tip error {err}");
    // Euler-Bernoulli misses the shear part: the test can tell them apart.
    let eb = sim::<2>("timoshenko-thick-2d.toml", |c| {
        c.bodies[0].beam.as_mut().unwrap().theory = mps_fem::beam::BeamTheory::EulerBernoulli
    });
    let tip_eb = u_of(&eb.bodies[0], 20 * 3 + 1);
    assert!((tip_eb - exact).abs() / exact.abs() > 0.05);
}

/// Mode n of a uniform beam: cantilever (clamped-free) or clamped-clamped,
/// shape phi(x) and slope phi'(x) with beta_n.
fn mode_shape(clamped_clamped: bool, beta_l: f64, l: f64, x: f64) -> (f64, f64) {
    let b = beta_l / l;
    let (ch, c, sh, s) = (beta_l.cosh(), beta_l.cos(), beta_l.sinh(), beta_l.sin());
    let sigma = if clamped_clamped {
        (ch - c) / (sh - s)
    } else {
        (ch + c) / (sh + s)
    };
    let bx = b * x;
    let phi = bx.cosh() - bx.cos() - sigma * (bx.sinh() - bx.sin());
    let dphi = b * (bx.sinh() + bx.sin() - sigma * (bx.cosh() - bx.cos()));
    (phi, dphi)
}

/// Period of a signal from its upward zero crossings (linear interpolation).
fn period(t: &[f64], y: &[f64]) -> f64 {
    let mut ups = Vec::new();
    for k in 1..y.len() {
        if y[k - 1] < 0.0 && y[k] >= 0.0 {
            let f = y[k - 1] / (y[k - 1] - y[k]);
            ups.push(t[k - 1] + f * (t[k] - t[k - 1]));
        }
    }
    assert!(ups.len() >= 3, "too few zero crossings ({})", ups.len());
    (ups[ups.len() - 1] - ups[0]) / (ups.len() - 1) as f64
}

/// Puts body 0 of `s` at rest in the analytic mode shape (amplitude 1e-4 m)
/// with the consistent initial acceleration.
fn start_in_mode(s: &mut Simulation<2>, clamped_clamped: bool, beta_l: f64) {
    let b = &mut s.bodies[0];
    let frame = mps_fem::body::FrameState::of(&b.rigid);
    let loads = b.loads.clone();
    let e = b.elastic.as_mut().unwrap();
    let mut full = vec![0.0; e.n_dofs()];
    for i in 0..=20 {
        let (phi, dphi) = mode_shape(clamped_clamped, beta_l, 1.0, i as f64 / 20.0);
        full[3 * i + 1] = 1e-4 * phi;
        full[3 * i + 2] = 1e-4 * dphi;
    }
    e.newmark.u = e.free.iter().map(|&d| full[d]).collect();
    e.initialise(&frame, &loads).unwrap();
}

/// Starts body 0 in mode n (analytic shape), runs `periods` periods free,
/// and returns the measured frequency (Hz) at node `probe`.
fn measured_frequency(case: &str, clamped_clamped: bool, beta_l: f64, probe: usize) -> (f64, f64) {
    let l = 1.0f64;
    let f_exact = beta_l * beta_l * (E * I / (RHO_A * l.powi(4))).sqrt() / (2.0 * PI);
    let dt = 1.0 / f_exact / 200.0;
    let mut s = sim::<2>(case, |c| {
        c.simulation.dt = Some(dt);
        c.simulation.end_time = 12.0 / f_exact;
        c.bodies[0].loads.clear();
        c.bodies[0].initial = mps_fem::case::Initial::Rest;
    });
    start_in_mode(&mut s, clamped_clamped, beta_l);
    let (mut t, mut y) = (vec![0.0], vec![u_of(&s.bodies[0], 3 * probe + 1)]);
    while !s.finished() {
        s.advance().unwrap();
        t.push(s.time);
        y.push(u_of(&s.bodies[0], 3 * probe + 1));
    }
    (1.0 / period(&t, &y), f_exact)
}

#[test]
fn first_three_frequencies_from_free_vibration() {
    // Tolerance 1 % (issue 3) against (beta_n L)^2 sqrt(E I / (rho A L^4)).
    // Probe nodes sit away from each mode's nodal points.
    let cantilever = [(1.875104069, 20), (4.694091133, 20), (7.854757438, 20)];
    let clamped = [(4.730040745, 10), (7.853204624, 6), (10.99560784, 10)];
    for (case, cc, modes) in [
        ("cantilever-vibration-2d.toml", false, cantilever),
        ("clamped-vibration-2d.toml", true, clamped),
    ] {
        for (n, (bl, probe)) in modes.iter().enumerate() {
            let (f, exact) = measured_frequency(case, cc, *bl, *probe);
            let err = (f - exact).abs() / exact;
            println!(
                "{case} mode {}: {f:.3} Hz measured, {exact:.3} Hz exact, error {:.3} %",
                n + 1,
                100.0 * err
            );
            assert!(err < 0.01, "{case} mode {}: error {err}", n + 1);
        }
    }
}

#[test]
fn newmark_conserves_energy_over_100_periods() {
    // Tolerance 0.1 % drift (issue 3); the average-acceleration rule conserves
    // the energy of an undamped linear system exactly, so this catches any
    // inconsistency in the update, not round-off.
    let t1 = 2.0 * PI / (1.875104069f64.powi(2) * (E * I / RHO_A).sqrt());
    let mut s = sim::<2>("cantilever-vibration-2d.toml", |c| {
        c.simulation.dt = Some(t1 / 100.0);
        c.simulation.end_time = 100.0 * t1;
    });
    let energy = |s: &Simulation<2>| {
        let (k, u) = s.bodies[0].elastic.as_ref().unwrap().newmark.energy();
        k + u
    };
    // The pluck is released in the first step; measure from its end.
    s.advance().unwrap();
    let e0 = energy(&s);
    // The pluck's strain energy, 1/2 P^2 L^3 / (3 E I), is what vibrates.
    let e_pluck = 0.5 * 1000.0f64.powi(2) / (3.0 * E * I);
    assert!(
        (e0 - e_pluck).abs() < 0.01 * e_pluck,
        "energy {e0} J, pluck {e_pluck} J"
    );
    let mut worst: f64 = 0.0;
    while !s.finished() {
        s.advance().unwrap();
        worst = worst.max((energy(&s) - e0).abs() / e0);
    }
    println!("energy drift over 100 periods: {:.3e}", worst);
    assert!(worst < 1e-3, "energy drift {worst}");
}

#[test]
fn rayleigh_damping_gives_the_predicted_decay_ratio() {
    // Tolerance 2 % (issue 3) on zeta = alpha / (2 omega) + beta omega / 2.
    let omega = 1.875104069f64.powi(2) * (E * I / RHO_A).sqrt();
    for (alpha, beta) in [
        (2.0 * 0.02 * omega, 0.0),
        (0.0, 2.0 * 0.02 / omega),
        (0.02 * omega, 0.02 / omega),
    ] {
        let zeta = alpha / (2.0 * omega) + beta * omega / 2.0;
        let mut s = sim::<2>("damped-vibration-2d.toml", |c| {
            c.bodies[0].rayleigh_alpha = alpha;
            c.bodies[0].rayleigh_beta = beta;
            c.bodies[0].loads.clear();
            c.bodies[0].initial = mps_fem::case::Initial::Rest;
            c.simulation.dt = Some(2.0 * PI / omega / 200.0);
        });
        start_in_mode(&mut s, false, 1.875104069);
        // Successive positive peaks of the tip.
        let mut y = vec![u_of(&s.bodies[0], 61)];
        while !s.finished() {
            s.advance().unwrap();
            y.push(u_of(&s.bodies[0], 61));
        }
        let peaks: Vec<f64> = (1..y.len() - 1)
            .filter(|&k| y[k] > y[k - 1] && y[k] >= y[k + 1] && y[k] > 0.0)
            .map(|k| y[k])
            .collect();
        let cycles = (peaks.len() - 1) as f64;
        let delta = (peaks[0] / peaks[peaks.len() - 1]).ln() / cycles;
        let measured = delta / (4.0 * PI * PI + delta * delta).sqrt();
        let err = (measured - zeta).abs() / zeta;
        println!(
            "Rayleigh alpha {alpha:.4} beta {beta:.3e}: zeta {measured:.5} measured over {cycles} cycles, {zeta:.5} predicted, error {:.2} %",
            100.0 * err
        );
        assert!(err < 0.02, "decay ratio error {err}");
    }
}

#[test]
fn hexahedral_cantilever_approaches_beam_theory() {
    // The issue asks for the errors at three meshes, converging; full
    // integration hexahedra lock in bending, so the coarse ones are stiff.
    // Tolerance of the finest (40 x 4 x 4): 5 %, the shear-corrected
    // Timoshenko value being the reference (L/h = 10).
    let (l, h, p) = (1.0f64, 0.1f64, 1000.0);
    let (a, i) = (h * h, h.powi(4) / 12.0);
    let g = E / 2.6;
    let exact = p * l.powi(3) / (3.0 * E * i) + p * l / (5.0 / 6.0 * g * a);
    let mut errors = Vec::new();
    for cells in [[10, 1, 1], [20, 2, 2], [40, 4, 4]] {
        let s = sim::<3>("hex-cantilever-3d.toml", |c| {
            c.bodies[0].solid.as_mut().unwrap().cells = cells.to_vec();
        });
        let b = &s.bodies[0];
        let (_, tip) = b.output_nodes[0].clone();
        let u = b.elastic.as_ref().unwrap().displacement();
        // Mean z displacement of the loaded face.
        let m = &b.elastic.as_ref().unwrap().model;
        let face: Vec<usize> = (0..m.n_nodes())
            .filter(|&k| (m.node_position(k).x - l).abs() < 1e-9)
            .collect();
        let uz = face.iter().map(|&k| u[3 * k + 2]).sum::<f64>() / face.len() as f64;
        let err = (-uz - exact) / exact;
        println!(
            "hex cantilever {cells:?}: tip {:.5e} m (node {tip}: {:.5e}), beam theory {exact:.5e} m, error {:+.2} %",
            -uz,
            -u[3 * tip + 2],
            100.0 * err
        );
        errors.push(err.abs());
    }
    assert!(
        errors[0] > errors[1] && errors[1] > errors[2],
        "not converging: {errors:?}"
    );
    assert!(errors[2] < 0.05, "40 x 4 x 4 error {}", errors[2]);
}

fn bodies_csv(dir: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    // The body column is a name: drop it.
    let text = std::fs::read_to_string(dir.join("bodies.csv")).unwrap();
    let tmp = dir.join("bodies-numeric.csv");
    let cleaned: String = text
        .lines()
        .map(|l| {
            let mut f: Vec<&str> = l.split(',').collect();
            f.remove(1);
            f.join(",") + "\n"
        })
        .collect();
    std::fs::write(&tmp, cleaned).unwrap();
    read_csv(&tmp)
}

#[test]
fn rigid_free_fall_is_exact_through_the_run_folder() {
    let dir = tempfile::tempdir().unwrap();
    assert_eq!(
        run_case(&case_path("free-fall-3d.toml"), dir.path(), |_| {}),
        Outcome::Finished
    );
    let (h, rows) = bodies_csv(dir.path());
    let iz = h.iter().position(|c| c == "z").unwrap();
    let ivz = h.iter().position(|c| c == "vz").unwrap();
    assert!(rows.len() > 900);
    for r in &rows {
        let t = r[0];
        let exact = 10.0 - 0.5 * 9.81 * t * t;
        assert!(
            (r[iz] - exact).abs() < 1e-9 * 10.0,
            "z({t}) = {} vs {exact}",
            r[iz]
        );
        assert!((r[ivz] + 9.81 * t).abs() < 1e-9 * 10.0);
    }
}

#[test]
fn mooring_spring_period_through_the_run_folder() {
    // Tolerance 0.5 % (issue 3) on 2 pi sqrt(m / k).
    let dir = tempfile::tempdir().unwrap();
    assert_eq!(
        run_case(&case_path("mooring-spring-2d.toml"), dir.path(), |_| {}),
        Outcome::Finished
    );
    let (h, rows) = bodies_csv(dir.path());
    let iy = h.iter().position(|c| c == "y").unwrap();
    let ix = h.iter().position(|c| c == "x").unwrap();
    let t: Vec<f64> = rows.iter().map(|r| r[0]).collect();
    let y: Vec<f64> = rows.iter().map(|r| r[iy] - 0.25475).collect();
    let measured = period(&t, &y);
    let exact = 2.0 * PI * (10.0f64 / 400.0).sqrt();
    let err = (measured - exact).abs() / exact;
    println!(
        "mooring period {measured:.5} s, exact {exact:.5} s, error {:.3} %",
        100.0 * err
    );
    assert!(err < 0.005, "period error {err}");
    // x is fixed.
    assert!(rows.iter().all(|r| r[ix] == 0.0));
}

#[test]
fn spinning_body_conserves_momentum_and_flips_about_its_intermediate_axis() {
    let mut s = sim::<3>("spinning-body-3d.toml", |_| {});
    let l0 = s.bodies[0].rigid.angular_momentum();
    let e0 = s.bodies[0].rigid.kinetic_energy();
    let mut flipped = false;
    let mut worst_l: f64 = 0.0;
    let mut worst_e: f64 = 0.0;
    while !s.finished() {
        s.advance().unwrap();
        let r = &s.bodies[0].rigid;
        worst_l = worst_l.max((r.angular_momentum() - l0).norm() / l0.norm());
        worst_e = worst_e.max((r.kinetic_energy() - e0).abs() / e0);
        // The body-axis angular velocity along y changes sign: a flip.
        let wb = r.orientation.inverse() * r.omega;
        flipped |= wb.y < -0.5;
    }
    println!("spinning body: |dL|/|L| {worst_l:.2e}, dE/E {worst_e:.2e}, flipped {flipped}");
    assert!(worst_l < 1e-6, "angular momentum drift {worst_l}");
    assert!(worst_e < 1e-6, "energy drift {worst_e}");
    assert!(flipped, "no intermediate-axis flip in 60 s");
    // About the largest axis the same perturbation stays put.
    let mut s = sim::<3>("spinning-body-3d.toml", |c| {
        c.bodies[0].angular_velocity = Some(vec![1e-3, 1e-3, 1.0]);
    });
    while !s.finished() {
        s.advance().unwrap();
        let r = &s.bodies[0].rigid;
        let wb = r.orientation.inverse() * r.omega;
        assert!(wb.z > 0.99, "the stable axis wandered: {wb:?}");
    }
}

#[test]
fn a_moving_frame_leaves_an_unloaded_body_unbent() {
    // Constant translation and rotation: the frame's only inertial load is
    // centrifugal, which stretches the beam axially (exact nodal values for
    // linear bar elements) and never bends it.
    let mut s = sim::<2>("moving-frame-2d.toml", |_| {});
    let (rho, w, l) = (7850.0, 3.0f64, 1.0f64);
    let stretch = |x: f64| rho * w * w / (6.0 * E) * (l * l * x / 4.0 - x.powi(3));
    let check = |s: &Simulation<2>| {
        let b = &s.bodies[0];
        let u = b.elastic.as_ref().unwrap().displacement();
        let mut worst_axial: f64 = 0.0;
        for i in 0..=20 {
            let x = -0.5 + i as f64 / 20.0;
            let (d, r) = b.node_motion(i, &u);
            assert!(
                d[1].abs() < 1e-15 && r[2].abs() < 1e-14,
                "bending at node {i}: {d:?} {r:?}"
            );
            worst_axial = worst_axial.max((d[0] - stretch(x)).abs());
        }
        worst_axial / stretch(0.25)
    };
    let e0 = check(&s);
    let mut worst = e0;
    while !s.finished() {
        s.advance().unwrap();
        worst = worst.max(check(&s));
    }
    println!(
        "moving frame: axial stretch error {:.2e} of the quarter-point value",
        worst
    );
    assert!(worst < 1e-3, "axial error {worst}");
    // The nodes ride the frame: the middle node follows the cg exactly.
    let b = &s.bodies[0];
    let mid = b.node_global(10, &b.elastic.as_ref().unwrap().displacement());
    let t = s.time;
    assert!(
        (mid.x - 2.0 * t - 0.5).abs() < 1e-9 && mid.y.abs() < 1e-9,
        "{mid:?} at t = {t}"
    );
}

/// Rows of nodes.csv for one node label: (t, components...).
fn node_series(dir: &Path, label: &str) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(dir.join("nodes.csv")).unwrap();
    let mut lines = text.lines();
    assert!(lines.next().unwrap().starts_with("t,body,node,"));
    lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| f[2] == label)
        .map(|f| {
            std::iter::once(f[0])
                .chain(f[3..].iter().copied())
                .map(|x| x.parse().unwrap())
                .collect()
        })
        .collect()
}

#[test]
fn a_plucked_cantilever_through_the_run_folder_and_post() {
    // The case as users run it: nodes.csv carries the tip motion, whose
    // period is the first mode's (tolerance 1 %, issue 3); post vtk writes
    // the beam as line cells.
    let dir = tempfile::tempdir().unwrap();
    assert_eq!(
        run_case(
            &case_path("cantilever-vibration-2d.toml"),
            dir.path(),
            |_| {}
        ),
        Outcome::Finished
    );
    let rows = node_series(dir.path(), "tip");
    assert!(rows.len() > 1000, "{} rows", rows.len());
    let t: Vec<f64> = rows.iter().map(|r| r[0]).collect();
    let uy: Vec<f64> = rows.iter().map(|r| r[2]).collect();
    // Released from the static tip deflection.
    let exact_tip = -1000.0 / (3.0 * E * I);
    assert!((uy[0] - exact_tip).abs() < 1e-6 * exact_tip.abs());
    let f = 1.0 / period(&t, &uy);
    let f1 = 1.875104069f64.powi(2) * (E * I / RHO_A).sqrt() / (2.0 * PI);
    println!("plucked cantilever: {f:.3} Hz from nodes.csv, {f1:.3} Hz exact");
    assert!((f - f1).abs() / f1 < 0.01);
    let opts = mps_fem::vtk::ExportOptions {
        every: 10,
        encoding: mps_fem::vtk::Encoding::Ascii,
        ..Default::default()
    };
    let rep = mps_fem::vtk::export(dir.path(), &opts).unwrap();
    assert!(rep.skipped.is_empty());
    assert_eq!(rep.pvds.len(), 1);
    assert_eq!(rep.pvds[0].0, dir.path().join("structure.pvd"));
    let vtu = std::fs::read_to_string(dir.path().join("vtk/structure_000000.vtu")).unwrap();
    assert!(
        vtu.contains("NumberOfPoints=\"21\" NumberOfCells=\"20\""),
        "{}",
        &vtu[..400]
    );
    assert!(vtu.contains("Name=\"displacement\""));
}

#[test]
fn post_writes_hexahedra_with_von_mises_stress() {
    let dir = tempfile::tempdir().unwrap();
    assert_eq!(
        run_case(&case_path("hex-cantilever-3d.toml"), dir.path(), |c| {
            c.bodies[0].solid.as_mut().unwrap().cells = vec![10, 2, 2];
        }),
        Outcome::Finished
    );
    let ascii = mps_fem::vtk::ExportOptions {
        encoding: mps_fem::vtk::Encoding::Ascii,
        ..Default::default()
    };
    mps_fem::vtk::export(dir.path(), &ascii).unwrap();
    let vtu = std::fs::read_to_string(dir.path().join("vtk/structure_000000.vtu")).unwrap();
    assert!(vtu.contains("NumberOfPoints=\"99\" NumberOfCells=\"40\""));
    // Cell types: 40 hexahedra (VTK type 12).
    let types = vtu.split("Name=\"types\"").nth(1).unwrap();
    let values = types.split('>').nth(1).unwrap().split('<').next().unwrap();
    assert!(values.split_whitespace().all(|v| v == "12"));
    // The clamped root carries the largest bending stress: sigma = M c / I
    // = P L (h/2) / I = 6e6 Pa at the surface; the nodal von Mises there is
    // of that order (extrapolated to the nodes and averaged; the coarse
    // mesh is stiff, so below it).
    let vm = vtu.split("Name=\"von_mises\"").nth(1).unwrap();
    let vm: Vec<f64> = vm
        .split('>')
        .nth(1)
        .unwrap()
        .split('<')
        .next()
        .unwrap()
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    let max = vm.iter().cloned().fold(0.0, f64::max);
    println!("hex cantilever 10x2x2: max nodal von Mises {max:.3e} Pa (beam theory 6e6 at the root surface)");
    assert!(max > 2e6 && max < 1.2e7, "{max}");
}

#[test]
fn mean_axis_removes_exactly_the_rigid_part() {
    // A free beam (no gravity) pushed at one end: the frame accelerates
    // and turns under the load (Eqs. 19-20), the elastic field carries the
    // rest. With `mean-axis` the elastic field has no mass-weighted mean
    // translation or rotation, and it differs from the `pinned-ends` field
    // (same supports in 2D, ends held) by a rigid motion only.
    let edit = |c: &mut Case, constraints: &str| {
        let b = &mut c.bodies[0];
        b.motion = mps_fem::case::Motion::Free;
        b.initial = mps_fem::case::Initial::Rest;
        b.constraints = toml::Value::String(constraints.into()).try_into().unwrap();
        b.loads[0].until = None;
        b.loads[0].force = Some(vec![0.0, 1000.0]);
        c.simulation.end_time = 0.02;
        c.simulation.dt = Some(1e-4);
    };
    let mut ma = sim::<2>("cantilever-tip-2d.toml", |c| edit(c, "mean-axis"));
    let mut pe = sim::<2>("cantilever-tip-2d.toml", |c| edit(c, "pinned-ends"));
    while !ma.finished() {
        ma.advance().unwrap();
        pe.advance().unwrap();
    }
    let (bm, bp) = (&ma.bodies[0], &pe.bodies[0]);
    // The rigid motion does not depend on the elastic constraints.
    assert!((bm.rigid.position - bp.rigid.position).norm() < 1e-12);
    assert!(bm.rigid.omega.z > 0.1, "the end load turns the body");
    let e = bm.elastic.as_ref().unwrap();
    let u = e.displacement();
    let phi = mps_fem::body::rigid_modes(&e.model, &e.r0);
    let mut mu = vec![0.0; u.len()];
    e.m_full.mul_vec(&u, &mut mu);
    let scale = u.iter().map(|x| x.abs()).fold(0.0, f64::max);
    assert!(scale > 1e-7, "no deformation: {scale}");
    for k in 0..3 {
        let c: f64 = (0..u.len()).map(|i| phi[(i, k)] * mu[i]).sum();
        let mass = bm.rigid.mass;
        assert!(c.abs() < 1e-9 * mass * scale, "rigid mode {k} content {c}");
    }
    // Pinned-ends field minus its rigid part equals the mean-axis field in
    // bending (uy, rz): both hold uy at the ends. Axially they differ by
    // design: pinned-ends also holds ux at the far end against the
    // centrifugal stretch of the turning body.
    let ep = bp.elastic.as_ref().unwrap();
    let up = ep.displacement();
    let m = nalgebra::DMatrix::from_fn(3, 3, |a, b| {
        let col: Vec<f64> = (0..up.len()).map(|i| phi[(i, b)]).collect();
        let mut mc = vec![0.0; up.len()];
        e.m_full.mul_vec(&col, &mut mc);
        (0..up.len()).map(|i| phi[(i, a)] * mc[i]).sum::<f64>()
    });
    let mut mup = vec![0.0; up.len()];
    e.m_full.mul_vec(&up, &mut mup);
    let rhs = nalgebra::DVector::from_fn(3, |a, _| {
        (0..up.len()).map(|i| phi[(i, a)] * mup[i]).sum::<f64>()
    });
    let c = m.lu().solve(&rhs).unwrap();
    let worst = (0..up.len())
        .filter(|i| i % 3 != 0)
        .map(|i| (up[i] - (0..3).map(|k| phi[(i, k)] * c[k]).sum::<f64>() - u[i]).abs())
        .fold(0.0, f64::max);
    println!(
        "mean axis vs pinned ends minus rigid part: {:.2e} of {scale:.2e}",
        worst
    );
    assert!(worst < 1e-6 * scale, "{worst}");
}

#[test]
fn distributed_load_and_gravity_match_beam_theory() {
    // Uniform load q on a cantilever: tip q L^4 / (8 E I), exact at the
    // nodes with consistent nodal loads (tolerance 0.5 %, as the tip load).
    let q = 500.0;
    let s = sim::<2>("cantilever-tip-2d.toml", |c| {
        let l = &mut c.bodies[0].loads[0];
        l.node = None;
        l.force = None;
        l.distributed = Some(vec![0.0, -q]);
    });
    let exact = -q / (8.0 * E * I);
    let tip = u_of(&s.bodies[0], 61);
    println!("distributed load: tip {tip:.6e} m, exact {exact:.6e} m");
    assert!((tip - exact).abs() < 0.005 * exact.abs());
    // Its own weight: q = rho A g.
    let s = sim::<2>("cantilever-tip-2d.toml", |c| {
        c.bodies[0].loads.clear();
        c.bodies[0].gravity = true;
    });
    let exact = -RHO_A * 9.81 / (8.0 * E * I);
    let tip = u_of(&s.bodies[0], 61);
    println!("own weight: tip {tip:.6e} m, exact {exact:.6e} m");
    assert!((tip - exact).abs() < 0.005 * exact.abs());
}

#[test]
fn bicgstab_cross_checks_the_factorised_solve() {
    // The paper's solver each step against one factorisation: the same
    // plucked-cantilever history (BiCGSTAB stops at 1e-12 relative).
    let run = |solver: &str| {
        let mut s = sim::<2>("cantilever-vibration-2d.toml", |c| {
            c.bodies[0].solver = toml::Value::String(solver.into()).try_into().unwrap();
            c.simulation.end_time = 0.012;
        });
        let mut y = Vec::new();
        while !s.finished() {
            s.advance().unwrap();
            y.push(u_of(&s.bodies[0], 61));
        }
        y
    };
    let (a, b) = (run("cholesky"), run("bicgstab"));
    let scale = a.iter().map(|x| x.abs()).fold(0.0, f64::max);
    let worst = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    println!("BiCGSTAB vs Cholesky: {worst:.2e} of {scale:.2e}");
    assert!(worst < 1e-8 * scale, "{worst}");
}

// --- Large deflections: the corotational 2D beam --------------------------

use mps_fem::beam::BeamGeometry;
use mps_fem::body::Constraints;
use mps_fem::case::Motion;
use mps_fem::newmark::LinearSolver;
const COROT: BeamGeometry = BeamGeometry::Corotational;

/// The slender steel cantilever of the elastica tests: 1 m, 0.01 x 1 m
/// section (E A L² / E I = 1.2e5, so stretching is 1e-4 of the deflection
/// at P L² / E I = 10: the beam is nearly inextensible, as the elastica).
const SLENDER_I: f64 = 1.0e-2 * 1.0e-4 / 12.0;

/// The tip-loaded cantilever case with the slender section, `elements`
/// elements, the given geometry and a downward tip load of alpha E I / L².
fn slender_cantilever(c: &mut Case, elements: usize, geometry: BeamGeometry, alpha: f64) {
    let b = &mut c.bodies[0];
    let beam = b.beam.as_mut().unwrap();
    beam.elements = Some(elements);
    beam.second_moment = Some(SLENDER_I);
    beam.geometry = geometry;
    b.output_nodes.clear();
    b.loads[0].force = Some(vec![0.0, -alpha * E * SLENDER_I]);
}

/// The elastica of a cantilever under a dead tip load P normal to its
/// undeformed axis (inextensible, unshearable): theta'' = -alpha cos theta
/// on s in [0, 1], theta(0) = 0, theta'(1) = 0, alpha = P L² / E I. Shoots
/// on theta'(0) (bisection, RK4 with 4000 steps); returns the tip's
/// displacement along and across the axis over L, (u/L, v/L), and the
/// tip rotation.
fn elastica(alpha: f64) -> (f64, f64, f64) {
    // State (theta, kappa, x, y).
    let integrate = |k0: f64| -> [f64; 4] {
        let n = 4000;
        let h = 1.0 / n as f64;
        let rhs = |s: [f64; 4]| [s[1], -alpha * s[0].cos(), s[0].cos(), s[0].sin()];
        let mut s = [0.0, k0, 0.0, 0.0];
        for _ in 0..n {
            let add = |a: [f64; 4], b: [f64; 4], w: f64| {
                [
                    a[0] + w * b[0],
                    a[1] + w * b[1],
                    a[2] + w * b[2],
                    a[3] + w * b[3],
                ]
            };
            let k1 = rhs(s);
            let k2 = rhs(add(s, k1, h / 2.0));
            let k3 = rhs(add(s, k2, h / 2.0));
            let k4 = rhs(add(s, k3, h));
            for i in 0..4 {
                s[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
        s
    };
    // kappa(1) < 0 at kappa(0) = 0, >= 0 at kappa(0) = alpha (the moment
    // at the root is P times the tip's lever arm, at most P L).
    let (mut lo, mut hi) = (0.0, alpha);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if integrate(mid)[1] < 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let s = integrate(0.5 * (lo + hi));
    (1.0 - s[2], s[3], s[0])
}

#[test]
fn corotational_cantilever_matches_the_elastica() {
    // The reference: the elastica computed above, checked against the
    // tables of Mattiasson (1981), as quoted by e.g. Battini (2002) and
    // Crisfield (1991): P L²/EI = 1: u/L 0.05643, v/L 0.30172;
    // P L²/EI = 10: 0.55500, 0.81061 (the task's 0.0566 and 0.3015 are
    // these rounded differently). The tip rotation is the ODE's (0.46135
    // and 1.43029 rad, 81.9 degrees).
    for (alpha, tab) in [(1.0, [0.05643, 0.30172]), (10.0, [0.55500, 0.81061])] {
        let (u, v, r) = elastica(alpha);
        println!("elastica P L^2/EI = {alpha}: u/L {u:.5}, v/L {v:.5}, tip rotation {r:.5} rad");
        for (a, b) in [u, v].iter().zip(tab) {
            assert!((a - b).abs() < 2e-5, "elastica {alpha}: {a} vs table {b}");
        }
    }
    // Tolerance: 0.1 % on both tip displacements and the tip rotation with
    // 20 and 40 elements (the task asked 1 %), decreasing with the mesh
    // (second order: measured at P L²/EI = 10, v/L +0.152 %, +0.044 %,
    // +0.017 % with 10, 20, 40 elements). Static Newton, load increments.
    for alpha in [1.0, 3.0, 10.0] {
        let (u_ref, v_ref, r_ref) = elastica(alpha);
        let mut errs = Vec::new();
        for n in [5, 10, 20, 40] {
            let t0 = std::time::Instant::now();
            let s = sim::<2>("cantilever-tip-2d.toml", |c| {
                slender_cantilever(c, n, COROT, alpha)
            });
            let wall = t0.elapsed().as_secs_f64();
            let e = s.bodies[0].elastic.as_ref().unwrap();
            let d = e.displacement();
            let (u, v, r) = (-d[3 * n], -d[3 * n + 1], -d[3 * n + 2]);
            let eu = (u - u_ref).abs() / u_ref;
            let ev = (v - v_ref).abs() / v_ref;
            let er = (r - r_ref).abs() / r_ref;
            println!(
                "corotational P L^2/EI = {alpha}, {n:2} elements: u/L {u:.5} ({:+.3} %), v/L {v:.5} ({:+.3} %), \
                 rotation {r:.5} ({:+.3} %); {} Newton iterations, {:.1} ms",
                100.0 * (u - u_ref) / u_ref,
                100.0 * (v - v_ref) / v_ref,
                100.0 * (r - r_ref) / r_ref,
                e.newton_iterations.1,
                1e3 * wall
            );
            errs.push(eu.max(ev).max(er));
        }
        assert!(
            errs[2] < 1e-3 && errs[3] < 1e-3,
            "P L^2/EI = {alpha}: {errs:?}"
        );
        assert!(
            errs[3] < errs[2] && errs[2] < errs[1],
            "no convergence: {errs:?}"
        );
    }
}

#[test]
fn corotational_beam_agrees_with_the_linear_beam_under_small_loads() {
    // Tolerance 1e-3 relative at P L²/EI = 1e-3, where the geometric
    // effect is O(alpha²) ~ 1e-6; and its own static state stays put.
    let alpha = 1e-3;
    let tip = 20 * 3 + 1;
    let lin = sim::<2>("cantilever-tip-2d.toml", |c| {
        slender_cantilever(c, 20, BeamGeometry::Linear, alpha)
    });
    let mut cor = sim::<2>("cantilever-tip-2d.toml", |c| {
        slender_cantilever(c, 20, COROT, alpha)
    });
    let (ul, uc) = (u_of(&lin.bodies[0], tip), u_of(&cor.bodies[0], tip));
    let exact = -alpha / 3.0;
    println!(
        "small load: linear tip {ul:.6e} m, corotational {uc:.6e} m, P L^3/(3EI) {exact:.6e} m"
    );
    assert!((uc - ul).abs() < 1e-3 * ul.abs());
    assert!((ul - exact).abs() < 1e-9 * exact.abs());
    for _ in 0..100 {
        cor.advance().unwrap();
    }
    let drift = (u_of(&cor.bodies[0], tip) - uc).abs() / uc.abs();
    println!("corotational static state drift over 100 steps: {drift:.1e}");
    assert!(drift < 1e-6, "{drift}");
}

#[test]
fn corotational_plucked_cantilever_conserves_energy_at_large_amplitude() {
    // Released from the static state under P L²/EI = 3 (tip 0.6 L below
    // the axis, rotated 0.95 rad), free, undamped: the total elastic
    // energy must stay within 0.1 % over 10 periods at dt = T1/400. The
    // average-acceleration rule conserves energy exactly only for linear
    // systems: measured drift 6e-5 at T1/400 and 1.6e-5 at T1/1000, but at
    // T1/200 the energy grows after 3 periods (+3.4 % in the 4th) and the
    // Newton iterations fail in the 5th (the stiff axial modes, E A L² /
    // E I = 1.2e5, are far from resolved); gamma = 0.52 keeps it stable at
    // T1/200 but dissipates 0.6 % of the energy per period.
    let alpha = 3.0;
    let t1 = 2.0 * PI / (1.875104069f64.powi(2) * (E * SLENDER_I / RHO_A).sqrt());
    let t0 = std::time::Instant::now();
    let mut s = sim::<2>("cantilever-vibration-2d.toml", |c| {
        slender_cantilever(c, 20, COROT, alpha);
        c.simulation.dt = Some(t1 / 400.0);
        c.simulation.end_time = 10.0 * t1;
    });
    let energy = |s: &Simulation<2>| {
        let (k, u) = s.bodies[0].elastic.as_ref().unwrap().energy();
        (k, u)
    };
    let (_, e_static) = energy(&s);
    s.advance().unwrap();
    let (k, u) = energy(&s);
    let e0 = k + u;
    println!("pluck strain energy {e_static:.4} J; after the release step {e0:.4} J");
    let tip = 20 * 3 + 1;
    let (mut worst, mut lowest, mut highest): (f64, f64, f64) = (0.0, 0.0, f64::MIN);
    let mut steps = 0;
    let mut kmax: f64 = 0.0;
    while !s.finished() {
        s.advance().unwrap();
        steps += 1;
        let (k, u) = energy(&s);
        kmax = kmax.max(k);
        worst = worst.max((k + u - e0).abs() / e0);
        let y = u_of(&s.bodies[0], tip);
        if steps % 400 == 0 {
            println!(
                "t {:.4}: tip uy {y:.4}, E {:.6e} ({:+.2e}), it {}",
                s.time,
                k + u,
                (k + u - e0) / e0,
                s.bodies[0].elastic.as_ref().unwrap().newton_iterations.0
            );
        }
        lowest = lowest.min(y);
        highest = highest.max(y);
    }
    let e = s.bodies[0].elastic.as_ref().unwrap();
    println!(
        "corotational pluck: {steps} steps, tip uy from {lowest:.4} to {highest:.4} m, kinetic \
         up to {kmax:.4} J; energy drift {worst:.3e}; {} Newton iterations ({:.2} per step), {:.2} s",
        e.newton_iterations.1,
        e.newton_iterations.1 as f64 / steps as f64,
        t0.elapsed().as_secs_f64()
    );
    assert!(
        kmax > 0.9 * e0,
        "the energy must swing through the kinetic energy"
    );
    assert!(lowest < -0.5 && highest > 0.4, "a large-amplitude swing");
    assert!(worst < 1e-3, "energy drift {worst}");
}

#[test]
fn corotational_refusals_and_newton_failure_are_clear_errors() {
    let path = case_path("cantilever-tip-2d.toml");
    let build = |edit: &dyn Fn(&mut Case)| {
        let mut case = Case::load(&path).unwrap();
        slender_cantilever(&mut case, 20, COROT, 1.0);
        edit(&mut case);
        let text = toml::to_string(&case).unwrap();
        let case = Case::parse(&text, &path).unwrap();
        Simulation::<2>::from_case(&case, &path).map(|_| ())
    };
    type Edit<'a> = &'a dyn Fn(&mut Case);
    let cases: [(Edit, &str); 5] = [
        (&|c| c.bodies[0].motion = Motion::Free, "bodies[0].motion"),
        (
            &|c| c.bodies[0].rayleigh_beta = 1e-4,
            "bodies[0].rayleigh_beta",
        ),
        (
            &|c| c.bodies[0].solver = LinearSolver::Bicgstab,
            "bodies[0].solver",
        ),
        (
            &|c| c.bodies[0].beam.as_mut().unwrap().newton_tolerance = Some(0.0),
            "bodies[0].beam.newton_tolerance",
        ),
        (
            &|c| c.bodies[0].constraints = Constraints::MeanAxis,
            "bodies[0].constraints",
        ),
    ];
    for (edit, field) in cases {
        let e = build(edit).unwrap_err();
        println!("{e}");
        assert_eq!(e.field, field, "{e}");
        assert!(
            e.message.contains("corotational") || e.message.contains("newton_tolerance"),
            "{e}"
        );
    }
    // Newton settings on a linear beam are refused.
    let mut case = Case::load(&path).unwrap();
    case.bodies[0].beam.as_mut().unwrap().newton_max_iterations = Some(3);
    let text = toml::to_string(&case).unwrap();
    let case = Case::parse(&text, &path).unwrap();
    let e = Simulation::<2>::from_case(&case, &path).unwrap_err();
    assert_eq!(e.field, "bodies[0].beam.newton_max_iterations", "{e}");
    // Iterations that cannot converge end with an error, no panic: the
    // static initial state with one Newton iteration allowed (a case
    // error), and a step of the plucked slender cantilever.
    let mut case = Case::load(&path).unwrap();
    slender_cantilever(&mut case, 20, COROT, 3.0);
    case.bodies[0].beam.as_mut().unwrap().newton_max_iterations = Some(1);
    let text = toml::to_string(&case).unwrap();
    let case = Case::parse(&text, &path).unwrap();
    let e = Simulation::<2>::from_case(&case, &path).unwrap_err();
    println!("{e}");
    assert!(
        e.field == "bodies[0].initial" && e.message.contains("did not converge"),
        "{e}"
    );
    let mut s = sim::<2>("cantilever-vibration-2d.toml", |c| {
        slender_cantilever(c, 20, COROT, 3.0);
    });
    s.bodies[0].elastic.as_mut().unwrap().newton.max_iterations = 1;
    let err = (0..10)
        .find_map(|_| s.advance().err())
        .expect("a step must fail");
    let text = format!("{err}");
    println!("{text}");
    assert!(
        text.contains("did not converge in 1 iterations") && text.contains("cantilever"),
        "{text}"
    );
}
