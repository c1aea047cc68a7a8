//! Stability where methods fail (issue 8, section 3): each test pushes the
//! method where MPS or the partitioned coupling is known to break and
//! records whether the run survives, the symptom, how the solver detects
//! it and what a user should change (the table in cases/README.md, which
//! quotes the numbers these tests print: `cargo test --release -p mps-fem
//! --test stability -- --nocapture`). "Survives" means the run finished
//! and its frames are finite; "stops clearly" means the status names the
//! trouble and the fix. The 20 s still-water run is ignored (README:
//! `bash tests/run.sh --ignored`).
//!
//! Cited, not repeated: tests/checkpoint.rs runs a dam break at a fixed
//! dt near Courant 1.4 (forced with `mps.courant_max`): it stops naming
//! the particle that left the domain, keeps only finite frames, and
//! `simulation.retries` gets it through; and a cantilever under a load
//! 19x its length stops as an exploding structure before the step is
//! written.

mod common;
use common::*;
use mps_fem::case::Case;
use mps_fem::frame::Frame;
use mps_fem::run::Outcome;
use mps_fem::stability;
use std::path::Path;
use std::process::Command;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_mps-fem")
}

fn finite(f: &Frame) -> bool {
    f.pos.iter().chain(&f.vel).flatten().all(|x| x.is_finite())
        && f.pressure.iter().all(|p| p.is_finite())
}

/// Mean of a probe over t in [t0, t1) and its noise (std / mean).
fn window(series: &[(f64, f64)], t0: f64, t1: f64) -> (f64, f64) {
    let v: Vec<f64> = series
        .iter()
        .filter(|p| p.0 >= t0 && p.0 < t1)
        .map(|p| p.1)
        .collect();
    (v.iter().sum::<f64>() / v.len() as f64, stability::noise(&v))
}

/// Still water (cases/hydrostatic-2d.toml at its dp = 0.01, dt = 1 ms)
/// for `end` seconds: the pressure noise at the deepest probe over the
/// first and the last fifth of the run (after the first 0.2 s of
/// start-up), the particle spacing and drift, and particles through the
/// walls. Bounds: the noise of the last fifth at most twice that of the
/// first (no growth), and at most `noise_max` (twice the 1.5 % measured
/// over any second of a 20 s run); the nearest particle never closer than
/// 0.5 dp (the collision model acts below 0.8 dp: 0.5 is clustering it
/// failed to stop); the rms drift of the particles from where they started
/// at most `drift_max` (1.5 times the measured: the lattice relaxes by
/// 2.0 dp in the first second, then wanders, 2.7 dp at 4 s, 6.3 dp at
/// 20 s); no fluid particle outside the tank.
fn still_water(end: f64, noise_max: f64, drift_max: f64) {
    let tmp = tempfile::tempdir().unwrap();
    let case = repo().join("cases/hydrostatic-2d.toml");
    let out = run_case(&case, tmp.path(), |c| c.simulation.end_time = end);
    assert_eq!(out, Outcome::Finished);
    let p = probe_series(tmp.path(), "three_quarter_depth");
    let fifth = 0.2 * end;
    let (m0, n0) = window(&p, 0.2, 0.2 + fifth);
    let (m1, n1) = window(&p, end - fifth, end + 1.0);
    let fr = frames(tmp.path());
    let dp = 0.01;
    let min = fr
        .iter()
        .map(|f| stability::spacing(f, dp, 0.5).min)
        .fold(f64::INFINITY, f64::min);
    let drift = stability::rms_drift(&fr[0], fr.last().unwrap(), dp);
    let through: usize = fr
        .iter()
        .map(|f| stability::outside(f, &[0.0, 0.0], &[0.5, 0.45]))
        .sum();
    let (flagged, bulk) = stability::surface_in_bulk(fr.last().unwrap(), dp);
    let speed = stability::max_speed(fr.last().unwrap());
    let last = p.last().unwrap().1;
    println!(
        "still water {end} s: probe 3/4 depth mean {m0:.1} Pa, noise {n0:.4} (first fifth) -> \
         {m1:.1} Pa, noise {n1:.4} (last fifth); min spacing {min:.3} dp; drift {drift:.3} dp rms; \
         {through} particle-frames outside the tank; surface flags in the bulk {flagged} of {bulk}; \
         last step {last:.1} Pa; max speed {speed:.4} m/s"
    );
    assert!(fr.iter().all(finite));
    // The mean stays hydrostatic: rho g h = 1000 * 9.81 * 0.225 = 2207 Pa
    // at the probe, within the 5 % of tests/hydrostatic.rs.
    assert!((m1 - 2207.0).abs() < 0.05 * 2207.0, "mean {m1}");
    assert!(n1 <= 2.0 * n0 && n1 <= noise_max, "noise {n0} -> {n1}");
    // The last step is no spike (it was +24 % when the clock's rounding
    // split it into two half steps).
    assert!((last - m1).abs() < 0.05 * m1, "last step {last} Pa");
    assert_eq!(flagged, 0, "surface flags deep in still water");
    // Spurious currents: 0.18 m/s measured at 4 s, a tenth of sqrt(g H);
    // twice that is growth.
    assert!(speed < 0.36, "max speed {speed} m/s");
    assert!(min >= 0.5, "min spacing {min} dp");
    assert!(drift <= drift_max, "drift {drift} dp");
    assert_eq!(through, 0, "fluid particles through the walls");
}

#[test]
fn still_water_for_4_s_stays_quiet_ordered_and_inside_the_tank() {
    still_water(4.0, 0.03, 4.0);
}

#[test]
#[ignore = "20 s of still water: about 3 minutes"]
fn still_water_for_20_s_stays_quiet_ordered_and_inside_the_tank() {
    still_water(20.0, 0.03, 10.0);
}

/// The elastic wedge at 30 m/s (cases/wedge.toml) at twice its dp (0.02)
/// with a fixed dt at the Courant limit `check` computes (0.5 dp / (30 +
/// sqrt(2 g H)) = 2.9e-4 s: accepted) blows up within 11 steps: the spray
/// jets are an order faster than the impact speed the estimate uses. The
/// run stops naming the particle that left the domain. With the case's
/// own step control (courant = 0.25, dt_max = 1e-5) the same coarse dp
/// goes through the impact.
#[test]
fn the_wedge_at_a_coarse_dp_and_a_large_dt_stops_clearly_and_survives_with_the_cases_dt() {
    let tmp = tempfile::tempdir().unwrap();
    let run = |name: &str, edit: fn(&mut Case)| {
        let case = write_case(tmp.path(), "cases/wedge.toml", name, |c| {
            c.simulation.dp = Some(0.02);
            edit(c);
        });
        let dir = tmp.path().join(name.trim_end_matches(".toml"));
        (run_quiet(bin(), &case, &dir), dir)
    };
    let (o, large) = run("large.toml", |c| {
        let s = &mut c.simulation;
        (s.dt, s.courant, s.dt_max) = (Some(2.9e-4), None, None);
        s.end_time = 0.01;
    });
    assert_eq!(o.status.code(), Some(1));
    let s = summary(&large);
    let st = s["status"].as_str().unwrap();
    let last = frames(&large).pop().unwrap();
    println!(
        "wedge dp 0.02, dt 2.9e-4: {st}; max Courant {}; last frame t = {:.5} s, max speed {:.0} m/s",
        s["max_courant"],
        last.time,
        stability::max_speed(&last)
    );
    assert!(
        st.starts_with("stopped: step") && st.contains("left the domain"),
        "{st}"
    );
    // The diagnosis (trouble::diagnose_left_domain): jets 34 times the
    // entry speed are a blown-up flow, and the fix is named.
    assert!(
        st.contains("the flow blew up") && st.contains("lower `courant` or `dt`"),
        "{st}"
    );
    assert!(s["max_courant"].as_f64().unwrap() > 1.0, "{s}");
    assert!(frames(&large).iter().all(finite));

    let (o, own) = run("own.toml", |_| {});
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(&own);
    let fr = frames(&own);
    let speed = fr.iter().map(stability::max_speed).fold(0.0, f64::max);
    println!(
        "wedge dp 0.02, courant 0.25, dt_max 1e-5: {}; {} steps; max Courant {}; max speed {speed:.0} m/s",
        s["status"], s["steps"], s["max_courant"]
    );
    assert!(fr.iter().all(finite));
    // The case's note: spray-root jets reach about 2 dc/dt = 500 m/s;
    // twice that is a blow-up.
    assert!(speed < 1000.0, "{speed} m/s");
}

/// A fixed dt above the Courant limit: `check` refuses it (exit 2, naming
/// simulation.dt and the largest dt allowed). The same case forced with
/// `mps.courant_max` is tests/checkpoint.rs's rough dam break.
#[test]
fn check_refuses_a_dt_above_the_courant_limit() {
    let tmp = tempfile::tempdir().unwrap();
    let case = write_case(tmp.path(), "cases/dam-break-2d.toml", "rough.toml", |c| {
        let s = &mut c.simulation;
        s.dp = Some(0.0073);
        (s.dt, s.courant, s.dt_max) = (Some(0.005), None, None);
    });
    let o = Command::new(bin())
        .args(["check", case.to_str().unwrap()])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    println!("{e}");
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(
        e.contains("simulation.dt") && e.contains("mps.courant_max") && e.contains("use dt <="),
        "{e}"
    );
}

/// The floating box of cases/floating-rest.toml made very light (2 kg/m,
/// density 100, draft 1 cm = 1 dp), 0.15 s. The explicit staggered scheme
/// without relaxation (the paper's) goes on, but its fluid force flips
/// from step to step by about twice the weight: the added-mass
/// instability, which the coupling's growth check reports as warnings.
/// With sub-iterations (Aitken) the force is smooth and nothing is
/// reported.
#[test]
fn a_very_light_box_flips_without_the_remedy_and_is_smooth_with_sub_iterations() {
    let case = repo().join("cases/floating-rest.toml");
    let weight = 2.0 * 9.81;
    let run = |iterations: usize, relaxation: f64| {
        let dir = tempfile::tempdir().unwrap();
        let out = run_case(&case, dir.path(), |c| {
            // dp 0.01, the draft of 1 cm one spacing (the case: 0.005).
            c.simulation.dp = Some(0.01);
            c.simulation.end_time = 0.15;
            c.coupling.relaxation = relaxation;
            c.coupling.iterations = iterations;
            let b = &mut c.bodies[0];
            b.mass = Some(2.0);
            b.inertia = Some(vec![2.0 * (0.2f64.powi(2) + 0.1f64.powi(2)) / 12.0]);
            // The Archimedes cg height 0.3 - 0.01 + 0.05.
            b.position = vec![0.5, 0.34];
        });
        let fy: Vec<f64> = body_rows(dir.path(), "box").iter().map(|r| r[8]).collect();
        let change =
            fy.windows(2).map(|w| (w[1] - w[0]).abs()).sum::<f64>() / (fy.len() - 1) as f64;
        (out, change, summary(dir.path())["coupling"].clone())
    };
    let (out, flip, s0) = run(1, 1.0);
    println!("density 100, explicit, no relaxation: {out:?}, mean step change {flip:.2} N ({:.2} weights); {s0}", flip / weight);
    assert_eq!(out, Outcome::Finished);
    assert!(flip > weight, "no flip: {flip} N");
    assert!(s0["added_mass_warnings"].as_u64().unwrap() >= 5, "{s0}");
    let (out, smooth, s1) = run(20, 0.5);
    println!("density 100, sub-iterations: {out:?}, mean step change {smooth:.2} N; {s1}");
    assert_eq!(out, Outcome::Finished);
    // 5 % of the weight a step, as tests/coupling.rs bounds the box of
    // density 500.
    assert!(smooth < 0.05 * weight, "{smooth} N");
    assert_eq!(s1["added_mass_warnings"], 0, "{s1}");
    assert_eq!(s1["unconverged_steps"], 0, "{s1}");
}

/// The largest |uy| (m) of the platform's output nodes (left, mid, right).
fn largest_deflection(dir: &Path) -> f64 {
    let mut largest = 0.0f64;
    for node in ["left", "mid", "right"] {
        let rows = node_rows(dir, "platform", node);
        assert!(rows.iter().flatten().all(|x| x.is_finite()));
        largest = rows.iter().map(|r| r[2].abs()).fold(largest, f64::max);
    }
    largest
}

/// The moored platform of cases/moored-platform.toml (dp 0.0025, the
/// coarsest its 8 mm boundary allows; dt 4e-4 as cases/README.md's
/// coupling study; the case holds it to 0.1 s and the bore reaches it at
/// about 0.14 s) made softer, to 0.3 s. 100 times softer (E = 0.004 MPa)
/// it survives, bending by a fifth of its 0.1 m length. 1000 times softer
/// again (E = 400 Pa) it folds under the bore by more than a tenth of its
/// length, the coupling reports the added-mass flip, and a fluid particle
/// is pushed through the tank floor beneath it: the run stops naming it
/// (a structure that runs away itself is stopped by the
/// exploding-structure check, tests/checkpoint.rs). A linear beam is not
/// valid at such deflections (`geometry = "corotational"`). Nor do the
/// coupling's sub-iterations rescue the soft body: with Aitken's
/// (`iterations = 10`, first factor 0.5, tolerance 1e-2) even the
/// 100-times-softer platform stops, after its hold, under the bore: the
/// sub-iterations stop converging and the flow blows up. For a soft body
/// the relaxed loads are the remedy, for a light stiff one the
/// sub-iterations.
#[test]
fn a_very_soft_platform_survives_at_e_4_kpa_and_stops_clearly_at_400_pa() {
    let tmp = tempfile::tempdir().unwrap();
    let case = repo().join("cases/moored-platform.toml");
    let run = |name: &str, e: f64, aitken: bool| {
        let dir = tmp.path().join(name);
        let out = run_case(&case, &dir, |c| {
            let s = &mut c.simulation;
            (s.dp, s.dt, s.end_time, s.output_interval) = (Some(0.0025), Some(4e-4), 0.3, 0.01);
            c.bodies[0].beam.as_mut().unwrap().youngs_modulus = e;
            if aitken {
                // Aitken's sub-iterations (README, "Fluid-structure coupling").
                let k = &mut c.coupling;
                (k.relaxation, k.iterations, k.tolerance) = (0.5, 10, 1e-2);
            }
        });
        assert!(frames(&dir).iter().all(finite));
        let s = summary(&dir);
        let d = largest_deflection(&dir);
        println!(
            "platform E = {e} Pa: {}; largest end/mid |uy| {d:.4} m; coupling {}",
            s["status"], s["coupling"]
        );
        (out, d, s)
    };
    let (out, d, _) = run("soft", 0.004e6, false);
    assert_eq!(out, Outcome::Finished);
    // Measured 23.5 mm, 3 flip warnings (2026-12-25, the case with its
    // hold and Newmark dissipation; to 0.2 s without them 2.5 mm, 3.6 mm
    // before one-sided walls); the paper's E = 0.4 MPa platform bends by
    // 7.8 mm at most over 2 s (cases/README.md).
    assert!(d > 0.002 && d < 0.1, "{d} m");
    let (out, d, s) = run("softer", 400.0, false);
    let st = s["status"].as_str().unwrap();
    assert!(matches!(out, Outcome::Stopped(_)), "{out:?}");
    assert!(st.contains("left the domain"), "{st}");
    assert!(s["coupling"]["added_mass_warnings"].as_u64().unwrap() >= 1);
    assert!(d > 0.01, "{d} m");
    // Measured: stopped at 0.206 s, a particle at 49 m/s out through the
    // floor, 30 mm of fold by then; the frames before it finite (checked
    // in `run`). With Aitken, E = 4 kPa: stopped at 0.193 s (3.5
    // sub-iterations a step, 63 of 482 steps at the limit), a particle
    // out through the floor.
    let (out, _, s) = run("soft-aitken", 0.004e6, true);
    assert!(matches!(out, Outcome::Stopped(_)), "{out:?}");
    assert!(s["status"].as_str().unwrap().contains("left the domain"));
}

/// The dam break (cases/dam-break-2d.toml at dp = 0.0073, 800 fluid
/// particles, the case's courant = 0.2) through its impact on the right
/// wall (from about 0.23 s) and run-up, to 0.45 s. With the collision
/// model (collision_distance = 0.8, the default) the run survives and no
/// two particles come closer than 0.5 dp; without it
/// (collision_distance = 0) particles cluster at the impact, the step
/// shrinks and one is shot out of the domain: the run stops, naming it.
/// Free-surface detection at the splash: of the particles in the bulk
/// (stability::surface_in_bulk), few are flagged.
#[test]
fn dam_break_impact_clusters_without_the_collision_model_and_splash_flags_stay_at_the_surface() {
    let tmp = tempfile::tempdir().unwrap();
    let run = |name: &str, distance: f64| {
        let case = write_case(tmp.path(), "cases/dam-break-2d.toml", name, |c| {
            let s = &mut c.simulation;
            (s.dp, s.end_time, s.output_interval) = (Some(0.0073), 0.45, 0.01);
            c.mps.collision_distance = distance;
        });
        let dir = tmp.path().join(name.trim_end_matches(".toml"));
        (run_quiet(bin(), &case, &dir), dir)
    };
    let dp = 0.0073;
    let (o, on) = run("on.toml", 0.8);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let fr: Vec<Frame> = frames(&on).into_iter().filter(|f| f.time >= 0.2).collect();
    assert!(fr.iter().all(finite));
    let min = fr
        .iter()
        .map(|f| stability::spacing(f, dp, 0.5).min)
        .fold(f64::INFINITY, f64::min);
    let (mut flagged, mut bulk, mut worst) = (0, 0, 0.0f64);
    for f in &fr {
        let (a, b) = stability::surface_in_bulk(f, dp);
        (flagged, bulk) = (flagged + a, bulk + b);
        worst = worst.max(a as f64 / b.max(1) as f64);
    }
    let through: usize = fr
        .iter()
        .map(|f| stability::outside(f, &[0.0, 0.0], &[0.584, 0.438 + 1.0]))
        .sum();
    println!(
        "collisions on: {}; t >= 0.2 s: min spacing {min:.3} dp; surface flags in the bulk \
         {flagged} of {bulk} particle-frames ({:.2} %, worst frame {:.2} %); {through} through the walls",
        summary(&on)["status"],
        100.0 * flagged as f64 / bulk as f64,
        100.0 * worst
    );
    assert!(min >= 0.5, "{min} dp");
    assert_eq!(through, 0);
    assert!(bulk > 1000, "{bulk}: a bulk to judge");
    assert!((flagged as f64) < 0.05 * bulk as f64, "{flagged} of {bulk}");

    let (o, off) = run("off.toml", 0.0);
    assert_eq!(o.status.code(), Some(1));
    let s = summary(&off);
    let st = s["status"].as_str().unwrap();
    let last = frames(&off).pop().unwrap();
    println!(
        "collisions off: {st}; {} steps, max Courant {}; last frame t = {:.3} s: min spacing {:.3} dp",
        s["steps"],
        s["max_courant"],
        last.time,
        stability::spacing(&last, dp, 0.5).min
    );
    assert!(st.contains("left the domain"), "{st}");
    // The adaptive step collapsed to keep its Courant number: the
    // diagnosis names the blow-up and the collision model, not the
    // domain's height, though the particle left over the top.
    assert!(
        st.contains("the flow blew up") && st.contains("collision model"),
        "{st}"
    );
    assert!(!st.contains("top_margin"), "{st}");
    assert!(s["sim_time_s"].as_f64().unwrap() < 0.45);
    assert!(frames(&off).iter().all(finite));
}

/// The last step of a fixed-dt run that ends on a multiple of dt is one
/// step of dt although the clock, summed from 3,999 steps of 1 ms, falls
/// 3e-13 s short of 3.999 s (it was split into two half steps, and the
/// 1/dt^2 density source gave still water a pressure spike there); a rest
/// of 1.4 dt is still split in two.
#[test]
fn the_last_step_is_not_split_for_the_clocks_rounding() {
    let path = repo().join("cases/hydrostatic-2d.toml");
    let mut case = Case::load(&path).unwrap();
    case.simulation.end_time = 4.0;
    let mut sim = mps_fem::state::Simulation::<2>::from_case(&case, &path).unwrap();
    sim.time = (0..3999).fold(0.0, |t, _| t + 0.001);
    assert!(4.0 - sim.time > 0.001, "the clock's rounding: {}", sim.time);
    // One step of the rest (dt + 3e-13), which lands on the end time.
    assert!(
        (sim.step_length() - 0.001).abs() < 1e-9,
        "{}",
        sim.step_length()
    );
    sim.time = 4.0 - 0.0014;
    assert!((sim.step_length() - 0.0007).abs() < 1e-12);
}
