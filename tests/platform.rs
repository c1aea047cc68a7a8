//! The moored deformable platform (the paper's Section 3.3), the heave
//! decay of the floating box, and damping-zone input (issue 5).

mod common;
use common::*;
use mps_fem::case::Case;
use mps_fem::run::Outcome;
use std::path::Path;

fn nearest_row(rows: &[Vec<f64>], t: f64) -> &Vec<f64> {
    rows.iter()
        .min_by(|a, b| (a[0] - t).abs().total_cmp(&(b[0] - t).abs()))
        .unwrap()
}

const THICKNESS: f64 = 0.008;
/// rho_s / rho_f t = 600 / 1000 x 0.008 m.
const DRAFT: f64 = 0.0048;

/// Draft errors (m) of the platform per frame in [from, until): the water
/// level over `ranges` minus the platform's bottom below its cg.
fn draft_errors(dir: &Path, dp: f64, ranges: &[(f64, f64)], from: f64, until: f64) -> Vec<f64> {
    let rows = body_rows(dir, "platform");
    frames(dir)
        .iter()
        .filter(|f| f.time >= from - 1e-9 && f.time < until)
        .map(|f| {
            let level = water_level(f, dp, ranges);
            let y = nearest_row(&rows, f.time)[2];
            let draft = level - (y - 0.5 * THICKNESS);
            println!(
                "t = {:.3} s level {:.5} m cg {:.5} m draft {:.3} mm ({:+.2} % of t, {:+.2} % of the draft)",
                f.time,
                level,
                y,
                1e3 * draft,
                100.0 * (draft - DRAFT) / THICKNESS,
                100.0 * (draft - DRAFT) / DRAFT
            );
            draft - DRAFT
        })
        .collect()
}

fn stats(e: &[f64]) -> (f64, f64) {
    let worst = e.iter().map(|x| x.abs()).fold(0.0f64, f64::max);
    let mean = e.iter().sum::<f64>() / e.len() as f64;
    (worst, mean)
}

/// The platform of cases/moored-platform.toml in still water (the dam's
/// column removed, walls cut to 0.1 m: still water 0.04 m deep needs no
/// walls 0.4 m high), at `dp`, dt = 4e-4, to `end`; `edit` changes the
/// case further. Prints the worst and mean draft errors; returns the run
/// folder, the errors per frame (m) and the worst.
fn still_water(
    dp: f64,
    end: f64,
    edit: impl FnOnce(&mut Case),
) -> (tempfile::TempDir, Vec<f64>, f64) {
    let dir = tempfile::tempdir().unwrap();
    let case = repo().join("cases/moored-platform.toml");
    let t0 = std::time::Instant::now();
    let out = run_case(&case, dir.path(), |c| {
        c.fluid_blocks.remove(0);
        c.simulation.dp = Some(dp);
        c.simulation.dt = Some(4e-4);
        c.simulation.end_time = end;
        c.tank.as_mut().expect("the case has a tank").max[1] = 0.1;
        edit(c);
    });
    assert_eq!(out, Outcome::Finished);
    println!("wall {:.1} s", t0.elapsed().as_secs_f64());
    let e = draft_errors(dir.path(), dp, &[(0.2, 0.38), (0.52, 0.64)], 0.0, end + 0.1);
    let (worst, mean) = stats(&e);
    println!(
        "draft error: worst {:.2} % of t ({:.2} % of the draft), mean {:+.2} % of t",
        100.0 * worst / THICKNESS,
        100.0 * worst / DRAFT,
        100.0 * mean / THICKNESS
    );
    (dir, e, worst)
}

/// The platform of cases/moored-platform.toml in still water (the dam's
/// column removed), started at its Archimedes draft 0.0048 m, with the
/// case's own settings (dp = 0.0016: the lattice fitted to the body;
/// relaxed loads; Newmark with numerical dissipation; held to 0.1 s), to
/// 1 s at dt = 4e-4. The draft before the bore arrives is checked in the
/// bore itself (the test below); this one shows that it stays there:
/// without the dissipation the relaxed platform drifts out of the water
/// (the next test).
#[test]
fn moored_platform_stays_at_its_archimedes_draft_in_still_water() {
    let (dir, _, worst) = still_water(0.0016, 1.0, |_| {});
    // Measured: worst 2.35 % of t (to 0.14 s 1.73 %), mean -0.2 %: a
    // slow heave of about +-2 % of t (0.15 mm, 0.1 dp) that the water's
    // start-up sets going. Issue 5 asks for 2 % before the wave arrives
    // (the next test but one); over a whole second in still water this
    // guards against the drift at twice that:
    assert!(
        worst / THICKNESS < 0.04,
        "draft off by {:.2} % of t in still water (measured 2.35 %)",
        100.0 * worst / THICKNESS
    );
    let log = std::fs::read_to_string(dir.path().join("log.txt")).unwrap();
    assert!(!log.contains("added-mass instability"), "flip warnings");
}

/// The same still water with the average-acceleration Newmark step (beta
/// 0.25, gamma 0.5: no numerical dissipation), the case otherwise as it
/// is: the beam's element-scale modes ring undamped under the noisy wall
/// pressures, the end nodes' rotations jitter from step to step, and the
/// jittering boundary pumps the water under the platform: it drifts up and
/// out while the fluid force stays at its weight, and the run warns (the
/// flip warning). Issue 8's light structure without its remedy.
#[test]
fn without_numerical_dissipation_the_platform_drifts_out_of_still_water_and_the_run_warns() {
    let (dir, e, _) = still_water(0.0016, 1.0, |c| {
        c.bodies[0].newmark = mps_fem::newmark::NewmarkParams::default();
    });
    let last = *e.last().unwrap();
    println!("draft error at 1 s {:+.2} % of t", 100.0 * last / THICKNESS);
    // Measured: -55 % of t at 1 s (-2.3 % at 0.4 s, -30 % at 0.8 s),
    // 5 flip warnings from 0.46 s.
    assert!(
        last < -0.10 * THICKNESS,
        "the platform held its draft ({:+.2} % of t) without the dissipation: the drift this test shows is gone",
        100.0 * last / THICKNESS
    );
    let log = std::fs::read_to_string(dir.path().join("log.txt")).unwrap();
    assert!(
        log.contains("added-mass instability"),
        "no added-mass warning in the log"
    );
    // The warning names the fix this body needs.
    assert!(
        log.contains("gamma = 0.6"),
        "the warning does not name the Newmark fix"
    );
}

/// The dam-break wave of cases/moored-platform.toml as it is (dp = 0.0016,
/// dt = 2e-4) for 0.5 s (the bore reaches the platform at about 0.14 s).
/// Issue 5: "the platform floats at its equilibrium draft before the wave
/// arrives (within 2 %)", taken as 2 % of the thickness (0.16 mm; 2 % of
/// the draft would be 0.096 mm), against the still level downstream.
/// Physical checks after it (no published curves,
/// /work/shared/reference/README.md): the wave pushes the platform
/// downstream (positive surge) and lifts it, it pitches, it bends
/// (nodes.csv), and the run stays finite.
#[test]
fn dam_break_wave_surges_heaves_pitches_and_bends_the_moored_platform() {
    let dir = tempfile::tempdir().unwrap();
    let case = repo().join("cases/moored-platform.toml");
    let dp = 0.0016;
    let t0 = std::time::Instant::now();
    let out = run_case(&case, dir.path(), |c| {
        assert_eq!(c.simulation.dp, Some(dp), "the case's dp");
        c.simulation.end_time = 0.5;
    });
    assert_eq!(out, Outcome::Finished);
    println!("wall {:.1} s", t0.elapsed().as_secs_f64());
    let fr = frames(dir.path());
    // Arrival: the level 2-8 cm upstream of the platform 2 mm above still water.
    let arrival = fr
        .iter()
        .find(|f| water_level(f, dp, &[(0.32, 0.38)]) > 0.04 + 0.002)
        .map(|f| f.time)
        .unwrap_or(f64::INFINITY);
    println!("the bore reaches x = 0.32-0.38 m at t = {arrival:.2} s");
    let e = draft_errors(dir.path(), dp, &[(0.52, 0.64)], 0.0, arrival);
    let (worst, mean) = stats(&e);
    println!(
        "draft before the wave: worst {:.2} % of t ({:.2} % of the draft), mean {:+.2} % of t",
        100.0 * worst / THICKNESS,
        100.0 * worst / DRAFT,
        100.0 * mean / THICKNESS
    );
    // Measured: worst 1.15 % of t, mean -0.8 % (arrival at 0.14 s).
    assert!(
        worst / THICKNESS <= 0.02,
        "draft before the wave off by {:.2} % of t (issue 5: 2 %)",
        100.0 * worst / THICKNESS
    );
    let rows = body_rows(dir.path(), "platform");
    let range = |k: usize| {
        let lo = rows.iter().map(|r| r[k]).fold(f64::MAX, f64::min);
        let hi = rows.iter().map(|r| r[k]).fold(f64::MIN, f64::max);
        (lo, hi)
    };
    let (x0, y0) = (0.45, 0.0392);
    let (sx, sy, sp) = (range(1), range(2), range(3));
    println!(
        "surge {:+.2} .. {:+.2} mm, heave {:+.2} .. {:+.2} mm, pitch {:+.4} .. {:+.4} rad",
        1e3 * (sx.0 - x0),
        1e3 * (sx.1 - x0),
        1e3 * (sy.0 - y0),
        1e3 * (sy.1 - y0),
        sp.0,
        sp.1
    );
    let mut bend = 0.0f64;
    for n in ["left", "mid", "right"] {
        let r = node_rows(dir.path(), "", n);
        assert!(r.len() > 1000, "node {n}");
        let m = r.iter().map(|q| q[2].abs()).fold(0.0f64, f64::max);
        println!("node {n}: largest |uy| {:.3e} m", m);
        bend = bend.max(m);
    }
    assert!(arrival > 0.1 && arrival < 0.4, "arrival {arrival}");
    assert!(sx.1 - x0 > 0.002, "the wave pushes the platform downstream");
    assert!(sy.1 - y0 > 0.002, "the wave lifts the platform");
    assert!(sp.1 - sp.0 > 0.02, "the platform pitches");
    // Sanity bounds only: it bends, by less than half its length.
    assert!(bend > 1e-5 && bend < 0.05, "elastic deflection {bend} m");
    assert!(rows.iter().all(|r| r.iter().all(|v| v.is_finite())));
}

/// cases/floating-heave-decay.toml: the box of floating-rest released 1 cm
/// above equilibrium, heave only. Reference (/work/shared/reference/README.md):
/// omega = sqrt(rho g B / (m + a33)). a33 is not printed there; the band
/// taken is a33 / (rho B d) from 1.0 to 2.14: the upper end the
/// high-frequency 2D added mass of a B x 2d rectangle with its free-surface
/// image (DNV-RP-C205 Table A-1, a/b = 2: C_A = 1.36 on rho pi (B/2)^2,
/// halved), the lower end the drop of the added mass towards this
/// frequency (omega sqrt(B / 2g) = 0.8) that Vugts-type data for B/d = 4
/// show (an estimate, not read off the data). Tolerance: the measured
/// period within the band's periods, 0.634 to 0.795 s.
#[test]
fn heave_decay_period_lies_in_the_added_mass_band() {
    let dir = tempfile::tempdir().unwrap();
    let case = repo().join("cases/floating-heave-decay.toml");
    let t0 = std::time::Instant::now();
    assert_eq!(run_case(&case, dir.path(), |_| {}), Outcome::Finished);
    println!("wall {:.1} s", t0.elapsed().as_secs_f64());
    let rows = body_rows(dir.path(), "box");
    let (rho, g, b, d, m) = (1000.0, 9.81, 0.2, 0.05, 10.0);
    let period = |a33: f64| 2.0 * std::f64::consts::PI * ((m + a33) / (rho * g * b)).sqrt();
    let (t_lo, t_hi) = (period(1.0 * rho * b * d), period(2.14 * rho * b * d));
    // Zero crossings of y - y_eq, y_eq the mean over the last 1.2 s.
    let late: Vec<f64> = rows.iter().filter(|r| r[0] > 0.8).map(|r| r[2]).collect();
    let y_eq = late.iter().sum::<f64>() / late.len() as f64;
    let mut crossings = Vec::new();
    for w in rows.windows(2) {
        let (a, c) = (w[0][2] - y_eq, w[1][2] - y_eq);
        if a != 0.0 && a.signum() != c.signum() {
            crossings.push(w[0][0] + (w[1][0] - w[0][0]) * a / (a - c));
        }
    }
    println!("equilibrium cg {y_eq:.5} m (Archimedes 0.3), crossings {crossings:.3?}");
    let peaks: Vec<f64> = crossings
        .windows(2)
        .map(|w| {
            rows.iter()
                .filter(|r| r[0] > w[0] && r[0] < w[1])
                .map(|r| (r[2] - y_eq).abs())
                .fold(0.0f64, f64::max)
        })
        .collect();
    println!("half-cycle amplitudes {peaks:.5?} m");
    assert!(crossings.len() >= 3, "fewer than 3 crossings");
    // Two half periods per period, from the first three crossings (later
    // ones are small against the MPS pressure noise).
    let t = crossings[2] - crossings[0];
    println!(
        "heave period {t:.3} s; analytic band {t_lo:.3} .. {t_hi:.3} s (no added mass {:.3} s)",
        period(0.0)
    );
    let a33 = (t / (2.0 * std::f64::consts::PI)).powi(2) * rho * g * b - m;
    println!(
        "implied a33 = {a33:.2} kg/m = {:.3} rho B d; inside the band: {}",
        a33 / (rho * b * d),
        t > t_lo && t < t_hi
    );
    // Issue 5's band. Measured at dp = 0.01: 0.775 s (implied a33 =
    // 1.98 rho B d; 0.752 s on an earlier build). The period is fragile: the first three crossings come
    // from a heave of a few mm that the MPS pressure noise soon swamps. A
    // regrouping of the PPE's density term at rounding level gave 0.768 s,
    // an earlier build 0.797 s (just above the band), and the case with
    // `face_pressure` and ghosts 0.854 s (0.759 s before the ghosts' lower
    // bound): the band's upper end lies within that spread.
    assert!(
        t > t_lo && t < t_hi,
        "heave period {t:.3} s outside {t_lo:.3} .. {t_hi:.3} s (measured 0.775 s)"
    );
}

/// A bad damping zone is refused with the file, the field and a fix.
#[test]
fn bad_damping_zones_are_refused() {
    let path = repo().join("cases/moored-platform.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    for (from, to, field) in [
        (
            "strength = 20.0",
            "strength = -1.0",
            "damping_zones[0].strength",
        ),
        (
            "strength = 20.0",
            "strength = 0.0",
            "damping_zones[0].strength",
        ),
        (
            "min = [0.65, 0.0]\nmax = [0.8, 0.4]",
            "min = [0.65, 0.0]\nmax = [0.6, 0.4]",
            "damping_zones[0].max",
        ),
        (
            "min = [0.65, 0.0]\nmax = [0.8, 0.4]",
            "min = [0.9, 0.0]\nmax = [1.0, 0.4]",
            "damping_zones[0].min",
        ),
        (
            "inner = \"min-x\"",
            "inner = \"min-z\"",
            "damping_zones[0].inner",
        ),
    ] {
        assert!(text.contains(from), "{from}");
        let e = Case::parse(&text.replace(from, to), &path).unwrap_err();
        println!("{e}");
        assert_eq!(e.field, field);
        assert!(e.to_string().contains("moored-platform.toml"));
    }
    let e = Case::parse(
        &text.replace("inner = \"min-x\"", "inner = \"left\""),
        &path,
    )
    .unwrap_err();
    println!("{e}");
    assert!(e.to_string().contains("inner"), "{e}");
}
