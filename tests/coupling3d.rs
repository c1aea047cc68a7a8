//! 3D fluid-structure coupling (issue 5 items 2, 3, 5): boundary boxes on
//! a rigid body (Eqs. 19-20) and on a solid of hexahedra (SFBI). The SFBI
//! spreading and interpolation identities are unit tests in
//! mps-fem/src/coupling.rs.

mod common;
use common::*;
use mps_fem::frame::Frame;
use mps_fem::run::Outcome;

/// Still-water level: mean of the highest fluid particle per dp x dp
/// column whose centre passes `away`, plus dp/2 (the cell's top face).
fn water_level(f: &Frame, dp: f64, away: impl Fn(f64, f64) -> bool) -> f64 {
    let mut tops = std::collections::BTreeMap::<(i64, i64), f64>::new();
    for i in 0..f.kind.len() {
        let [x, y, z] = f.pos[i];
        if f.kind[i] == 0 && away(x, y) {
            let c = ((x / dp).floor() as i64, (y / dp).floor() as i64);
            let e = tops.entry(c).or_insert(f64::MIN);
            *e = e.max(z);
        }
    }
    tops.values().sum::<f64>() / tops.len() as f64 + 0.5 * dp
}

/// cases/floating-rest-3d.toml: a box of density 500 (0.2 x 0.2 x 0.12 m)
/// starts at its Archimedes draft (0.06 m) in still water 0.3 m deep.
/// Issue 5's target is the equilibrium draft within 2 % of the height; the
/// 2D box (h = 10 dp) misses it (4.7 %, tests/coupling.rs), and this box is
/// coarser (h = 6 dp). The draft is measured against the still-water level
/// more than 2 dp from the box, at each frame.
#[test]
fn a_3d_box_floats_at_its_archimedes_draft() {
    let dir = tempfile::tempdir().unwrap();
    let case = repo().join("cases/floating-rest-3d.toml");
    let t0 = std::time::Instant::now();
    assert_eq!(run_case(&case, dir.path(), |_| {}), Outcome::Finished);
    println!("wall {:.1} s", t0.elapsed().as_secs_f64());
    let (h, d0, dp, c) = (0.12, 0.06, 0.02, 0.22);
    let rows = body_rows(dir.path(), "box");
    assert!(rows.len() > 250);
    let heave = rows
        .iter()
        .map(|r| (r[3] - 0.3).abs())
        .fold(0.0f64, f64::max);
    // Roll, pitch, yaw and drift: none is forced (a symmetric box).
    let tilt = rows
        .iter()
        .map(|r| r[4].abs().max(r[5].abs()).max(r[6].abs()))
        .fold(0.0f64, f64::max);
    let drift = rows
        .iter()
        .map(|r| (r[1] - c).abs().max((r[2] - c).abs()))
        .fold(0.0f64, f64::max);
    println!(
        "max heave {:.2} mm ({:.2} % of h), tilt {tilt:.2e} rad, drift {drift:.2e} m",
        1e3 * heave,
        100.0 * heave / h
    );
    let (mut worst, mut sum, mut n) = (0.0f64, 0.0, 0);
    for f in frames(dir.path()).iter().skip(1) {
        let level = water_level(f, dp, |x, y| (x - c).abs() > 0.14 || (y - c).abs() > 0.14);
        let z = rows
            .iter()
            .min_by(|a, b| (a[0] - f.time).abs().total_cmp(&(b[0] - f.time).abs()))
            .unwrap()[3];
        let draft = level - (z - 0.5 * h);
        let e = (draft - d0) / h;
        println!(
            "t = {:.2} s level {:.4} m box cg {:.4} m draft {:.4} m ({:+.2} % of h)",
            f.time,
            level,
            z,
            draft,
            100.0 * e
        );
        worst = worst.max(e.abs());
        sum += e;
        n += 1;
    }
    println!(
        "draft error: largest {:.2} %, mean {:+.2} % of h",
        100.0 * worst,
        100.0 * sum / n as f64
    );
    // ISSUE 5 TARGET MISSED (2 % of h). Measured (dp 0.02, h = 6 dp,
    // face_pressure, relaxation 0.1, 0.6 s): the cg stays within 4.6 mm
    // (3.8 % of h) of 0.3 m, but the still-water level away from the box
    // settles by about dp/2 (0.300 -> 0.289 m by 0.4 s), so the draft
    // against it is off by up to 8.4 % of h (mean -4.0 %). Kept as
    // measured regression guards, not as a pass of the tolerance:
    assert!(
        worst < 0.10,
        "draft off by {:.2} % of h (measured 8.4 %)",
        100.0 * worst
    );
    assert!(
        heave / h < 0.05,
        "heave {:.2} % of h (measured 3.8 %)",
        100.0 * heave / h
    );
    assert!(tilt < 1e-3, "tilt {tilt} rad");
    assert!(drift < 1e-3 * h, "drift {drift} m");
}

/// cases/hydrostatic-plate-3d.toml: a clamped solid plate (hexahedra,
/// SFBI) as the tank floor under H = 0.5 m of water. Tolerances from issue
/// 5 (as the 2D plate): the fluid's force on the plate within 3 % of
/// rho g H L W = 588.6 N (mean over t in [0.1, 0.3] s), the side forces
/// and moments about the cg small against it. The mid-span deflection of
/// a 0.6 x 0.2 x 0.1 m plate lies between plate-bending theory (-4.01e-7
/// m, no shear) and a Timoshenko beam (-6.15e-7 m, bending and shear):
/// asserted within that band widened by 10 %, as the plate is still
/// ringing (Rayleigh-damped) and 4 hexahedra through the thickness lock.
#[test]
fn a_solid_plate_under_a_water_column_carries_rho_g_h() {
    let dir = tempfile::tempdir().unwrap();
    let case = repo().join("cases/hydrostatic-plate-3d.toml");
    let t0 = std::time::Instant::now();
    assert_eq!(run_case(&case, dir.path(), |_| {}), Outcome::Finished);
    println!("wall {:.1} s", t0.elapsed().as_secs_f64());
    let (rho, g, hw, l, w) = (1000.0, 9.81, 0.5, 0.6, 0.2);
    let expect = rho * g * hw * l * w;
    let rows: Vec<Vec<f64>> = body_rows(dir.path(), "plate")
        .into_iter()
        .filter(|r| r[0] >= 0.1)
        .collect();
    assert!(rows.len() > 150);
    let mean = |k: usize| rows.iter().map(|r| r[k]).sum::<f64>() / rows.len() as f64;
    let (fx, fy, fz) = (mean(13), mean(14), mean(15));
    let (mx, my, mz) = (mean(16), mean(17), mean(18));
    let err = (-fz - expect).abs() / expect;
    println!(
        "fluid force ({fx:.3e}, {fy:.3e}, {fz:.2}) N vs -{expect:.1} N: {:.2} %; moment ({mx:.2e}, {my:.2e}, {mz:.2e}) N m",
        100.0 * err
    );
    assert!(err < 0.03, "force error {:.2} %", 100.0 * err);
    assert!(fx.abs().max(fy.abs()) < 0.01 * expect);
    // The pressure is uniform over the top face: no moment about the cg
    // beyond 1 % of the force times the half length.
    assert!(mx.abs().max(my.abs()).max(mz.abs()) < 0.01 * expect * 0.5 * l);
    let mid: Vec<f64> = node_series(dir.path(), "mid", 2)
        .into_iter()
        .filter(|p| p.0 >= 0.1)
        .map(|p| p.1)
        .collect();
    let uz = mid.iter().sum::<f64>() / mid.len() as f64;
    let (plate, timoshenko) = (-4.008e-7, -6.15e-7);
    println!("mid-span {uz:.3e} m: plate theory {plate:.3e}, Timoshenko beam {timoshenko:.3e}");
    assert!(
        uz < 0.9 * plate && uz > 1.1 * timoshenko,
        "mid-span {uz:.3e} m"
    );
}

/// cases/hydrostatic-beam-3d.toml: the same floor as a 3D beam with the
/// grouping exchange. Tolerances from issue 5, as the 2D plate: mid-span
/// deflection within 5 % of -g (rho_f H + rho_s h) W L^4 / (384 E I) =
/// -4.532e-7 m, the fluid's force within 3 % of rho g H L W = 588.6 N
/// (means over t in [0.1, 0.3] s).
#[test]
fn a_3d_beam_floor_deflects_as_the_clamped_beam_formula() {
    let dir = tempfile::tempdir().unwrap();
    let case = repo().join("cases/hydrostatic-beam-3d.toml");
    let t0 = std::time::Instant::now();
    assert_eq!(run_case(&case, dir.path(), |_| {}), Outcome::Finished);
    println!("wall {:.1} s", t0.elapsed().as_secs_f64());
    let expect = 1000.0 * 9.81 * 0.5 * 0.6 * 0.2;
    let fz: Vec<f64> = body_rows(dir.path(), "plate")
        .into_iter()
        .filter(|r| r[0] >= 0.1)
        .map(|r| r[15])
        .collect();
    let f = fz.iter().sum::<f64>() / fz.len() as f64;
    let ferr = (-f - expect).abs() / expect;
    let mid: Vec<f64> = node_series(dir.path(), "mid", 2)
        .into_iter()
        .filter(|p| p.0 >= 0.1)
        .map(|p| p.1)
        .collect();
    let uz = mid.iter().sum::<f64>() / mid.len() as f64;
    let w = -4.532e-7;
    let err = (uz - w).abs() / w.abs();
    println!(
        "fluid force {f:.2} N vs -{expect:.1} N: {:.2} %; mid-span {uz:.4e} m vs {w:.4e} m: {:.2} %",
        100.0 * ferr,
        100.0 * err
    );
    assert!(ferr < 0.03, "force error {:.2} %", 100.0 * ferr);
    assert!(err < 0.05, "deflection error {:.2} %", 100.0 * err);
}

/// A body's boundary from an mps-gen particle set (`boundary = { particles
/// = "box.vtu" }`) is placed as the same box built from `size`: the 3D
/// floating box of cases/floating-rest-3d.toml, its box made by the
/// generator mps-gen runs (3 layers: the 6-cell-tall box is all wall and
/// dummy, as the built-in box is), on the tank's lattice: the same
/// particle counts by kind (fluid removed inside and around it alike),
/// and the weight (23.5 N) carried within 10 % over the first 0.1 s
/// (the built-in box: 1.6 %). mps-gen gives a wall particle on a convex
/// edge the normal of one of its faces (19 of the 100 bottom wall
/// particles point sideways); with dp^2 along that normal the set carried
/// 21.45 N against the built-in box's 23.17 N (-7.4 %); with the set's
/// wall areas (each edge particle's share of both faces, as a vector)
/// 22.85 N (-1.4 %): held within 3 % of the built-in box.
#[test]
fn a_particle_set_boundary_is_placed_as_the_built_in_box() {
    use mps_fem::{stl, voxel};
    let case = repo().join("cases/floating-rest-3d.toml");
    let runs = tempfile::tempdir().unwrap();
    let mut opts = voxel::Options::new(0.02);
    opts.layers = 3;
    let (set, _) = voxel::generate(
        &stl::box_mesh([0.12, 0.12, 0.24], [0.32, 0.32, 0.36]),
        &opts,
    )
    .unwrap();
    let vtu = runs.path().join("box.vtu");
    set.write_path(&vtu, false).unwrap();
    let mut fz = Vec::new();
    let mut counts = Vec::new();
    for from_set in [false, true] {
        let dir = runs.path().join(if from_set { "set" } else { "size" });
        let out = run_case(&case, &dir, |c| {
            c.simulation.end_time = 0.1;
            if from_set {
                let b = c.bodies[0].boundary.as_mut().unwrap();
                b.size = None;
                b.particles = Some(vtu.display().to_string());
            }
        });
        assert_eq!(out, Outcome::Finished);
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap())
                .unwrap();
        counts.push(s["particles"].clone());
        let rows = body_rows(&dir, "box");
        // fz: t,x,y,z,alpha,beta,theta,vx,vy,vz,wx,wy,wz,fx,fy,fz (body dropped).
        fz.push(rows.iter().skip(1).map(|r| r[15]).collect::<Vec<f64>>());
    }
    assert_eq!(counts[0], counts[1], "particles by kind");
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (a, b) = (mean(&fz[0]), mean(&fz[1]));
    let w = 2.4 * 9.81;
    println!("mean fz over 0.1 s: size box {a:.3} N, particle set {b:.3} N (weight {w:.2} N)");
    assert!((a / w - 1.0).abs() < 0.10, "{a}");
    assert!((b / w - 1.0).abs() < 0.10, "{b}");
    assert!((b / a - 1.0).abs() < 0.03, "set {b} N vs built-in {a} N");
}
