//! `post probes`, `post gauges`, `post deformation` and `post motions`
//! (issue 6) on short runs, through the `post` binary that `cargo test`
//! has just built (a test of the post package): against the solver's own
//! output, against physics, on a run folder with a frame cut short, and on
//! bad input.

mod common;
use common::*;
use mps_fem::case::Case;
use mps_fem::kernel;
use mps_fem::run::Outcome;
use mps_fem::state::Simulation;
use std::path::Path;
use std::process::Command;

struct Out {
    code: i32,
    stdout: String,
    stderr: String,
}

fn post(args: &[&str]) -> Out {
    let o = Command::new(env!("CARGO_BIN_EXE_post"))
        .args(args)
        .output()
        .unwrap();
    Out {
        code: o.status.code().unwrap_or(-1),
        stdout: String::from_utf8_lossy(&o.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
    }
}

fn ok(args: &[&str]) -> Out {
    let o = post(args);
    assert_eq!(o.code, 0, "post {args:?}: {}", o.stderr);
    o
}

fn col(header: &[String], name: &str) -> usize {
    header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name} in {header:?}"))
}

/// The hydrostatic case, 0.3 s, a frame every 0.01 s and a probes.csv row
/// every step.
fn hydrostatic_run(dir: &Path) {
    let case = repo().join("cases/hydrostatic-2d.toml");
    let out = run_case(&case, dir, |c| {
        c.simulation.end_time = 0.3;
        c.simulation.output_interval = 0.01;
        c.simulation.probe_every = 1;
    });
    assert_eq!(out, Outcome::Finished);
}

#[test]
fn probes_and_gauges_on_still_water_and_on_a_killed_run() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    hydrostatic_run(dir);
    let run = dir.to_str().unwrap();
    // The case's own probes (no --point), and one in the air.
    ok(&["probes", run, "-q"]);
    let (h, rows) = read_csv(&dir.join("post_probes.csv"));
    assert_eq!(rows.len(), 31, "one row per frame, t = 0 to 0.3 s");
    let (sh, solver) = read_csv(&dir.join("probes.csv"));
    let (rho, g, surface) = (1000.0, 9.81, 0.3);
    let mut worst_solver = 0.0f64;
    let mut worst_rgh = 0.0f64;
    for (name, y) in [
        ("quarter_depth", 0.225),
        ("half_depth", 0.15),
        ("three_quarter_depth", 0.075),
    ] {
        let (k, ks) = (col(&h, &format!("{name}_p")), col(&sh, name));
        for r in &rows {
            // The solver writes its probes after the step, from the state
            // the frame of that step holds: the same time, the same particles.
            let s = solver
                .iter()
                .find(|s| (s[0] - r[0]).abs() < 1e-9)
                .unwrap_or_else(|| panic!("no probes.csv row at t = {}", r[0]));
            if s[ks] == 0.0 {
                assert_eq!(r[k], 0.0, "t = {}: {name}", r[0]);
                continue;
            }
            // Issue 6: within 0.1 % of the solver's probe (probes.csv has 7
            // significant digits, so 5e-7 is what is left).
            let e = (r[k] - s[ks]).abs() / s[ks].abs();
            worst_solver = worst_solver.max(e);
            assert!(
                e < 1e-3,
                "t = {}: {name} {} vs solver {}",
                r[0],
                r[k],
                s[ks]
            );
            // Issue 6: within 3 % of rho g h, after the start-up transient
            // (the run starts at p = 0; by 0.1 s every probe has settled).
            if r[0] >= 0.1 - 1e-9 {
                let exact = rho * g * (surface - y);
                let e = (r[k] - exact).abs() / exact;
                worst_rgh = worst_rgh.max(e);
                assert!(
                    e < 0.03,
                    "t = {}: {name} {} Pa vs rho g h {exact} Pa",
                    r[0],
                    r[k]
                );
            }
        }
    }
    println!(
        "post probes: worst {:.1e} from the solver's probes.csv, worst {:.2} % from rho g h after 0.1 s",
        worst_solver,
        100.0 * worst_rgh
    );
    // Pressure and velocity by brute force (Eq. 3 weights over every fluid
    // particle within re = 2.1 dp) at a point off the probes, on the last
    // frame; and 0 in the air.
    ok(&[
        "probes",
        run,
        "-q",
        "--point",
        "a=0.1234,0.0567",
        "--point",
        "air=0.25,0.4",
        "-o",
        dir.join("pts.csv").to_str().unwrap(),
    ]);
    let (h, rows) = read_csv(&dir.join("pts.csv"));
    assert_eq!(h, ["t", "a_p", "a_vx", "a_vy", "air_p", "air_vx", "air_vy"]);
    let f = frames(dir).pop().unwrap();
    let last = rows.last().unwrap();
    assert_eq!(last[0], f.time);
    let re = 2.1 * 0.01;
    let (mut sw, mut s) = (0.0, [0.0; 3]);
    for i in 0..f.kind.len() {
        let r = ((f.pos[i][0] - 0.1234f64).powi(2) + (f.pos[i][1] - 0.0567f64).powi(2)).sqrt();
        if f.kind[i] == 0 && r < re {
            let w = kernel::weight(r, re);
            sw += w;
            s[0] += w * f.pressure[i];
            s[1] += w * f.vel[i][0];
            s[2] += w * f.vel[i][1];
        }
    }
    for (k, v) in s.iter().enumerate() {
        let want = v / sw;
        // Summation order differs from the grid's: rounding only.
        let tol = 1e-12 * (want.abs() + s[1].abs().max(s[2].abs()) / sw + 1e-300);
        assert!(
            (last[1 + k] - want).abs() <= tol.max(1e-15),
            "column {k}: {} vs brute force {want}",
            last[1 + k]
        );
    }
    assert!(last[4..].iter().all(|&v| v == 0.0), "air: {last:?}");

    // Gauges: on still water the elevation equals the depth within dp / 2
    // (issue 6); on the initial lattice it is the block's top exactly.
    ok(&[
        "gauges", run, "-q", "--x", "0.05", "--x", "0.25", "--x", "0.45",
    ]);
    let (h, rows) = read_csv(&dir.join("gauges.csv"));
    assert_eq!(h, ["t", "x0.05", "x0.25", "x0.45"]);
    assert_eq!(rows.len(), 31);
    let mut worst = 0.0f64;
    for r in &rows {
        for &e in &r[1..] {
            worst = worst.max((e - surface).abs());
            assert!((e - surface).abs() <= 0.005, "t = {}: elevation {e}", r[0]);
        }
    }
    assert!(rows[0][1..].iter().all(|e| (e - surface).abs() < 1e-12));
    println!("post gauges: elevation within {worst:.2e} m of the 0.3 m depth (dp/2 = 5e-3 m)");

    // A run killed mid-write: a frame cut short and a temporary file. Every
    // whole frame still gives its row, and the warning names the cut one.
    let whole = std::fs::read(dir.join("frames/frame_000030.bin")).unwrap();
    std::fs::write(
        dir.join("frames/frame_000031.bin"),
        &whole[..whole.len() / 2],
    )
    .unwrap();
    std::fs::write(dir.join("frames/.frame_000032.bin.tmp"), &whole[..100]).unwrap();
    let before = std::fs::read_to_string(dir.join("gauges.csv")).unwrap();
    let o = ok(&["gauges", run, "--x", "0.05", "--x", "0.25", "--x", "0.45"]);
    assert!(
        o.stderr.contains("warning: skipped") && o.stderr.contains("frame_000031.bin"),
        "{}",
        o.stderr
    );
    assert!(!o.stderr.contains("frame_000032"), "{}", o.stderr);
    assert_eq!(
        std::fs::read_to_string(dir.join("gauges.csv")).unwrap(),
        before
    );
    let o = ok(&["probes", run, "-q"]);
    assert!(o.stderr.contains("frame_000031.bin"), "{}", o.stderr);
    assert_eq!(read_csv(&dir.join("post_probes.csv")).1.len(), 31);

    // Bad input: exit code 2 and a message that says what is expected.
    let o = post(&["probes", run, "--point", "a=0.1"]);
    assert_eq!(o.code, 2);
    assert!(
        o.stderr.contains("--point `a=0.1`") && o.stderr.contains("NAME=x,y"),
        "{}",
        o.stderr
    );
    let o = post(&[
        "probes",
        run,
        "-o",
        dir.join("probes.csv").to_str().unwrap(),
    ]);
    assert_eq!(o.code, 2, "the solver's probes.csv is not overwritten");
    let o = post(&["gauges", run, "--x", "abc"]);
    assert_eq!(o.code, 2);
    assert!(o.stderr.contains("--x `abc`"), "{}", o.stderr);
    let o = post(&["gauges", dir.join("nope").to_str().unwrap(), "--x", "0.1"]);
    assert_eq!(o.code, 2);
    assert!(o.stderr.contains("not a run folder"), "{}", o.stderr);
    for sub in ["probes", "gauges", "deformation", "motions"] {
        let o = ok(&[sub, "--help"]);
        assert!(
            o.stdout.contains("Examples:"),
            "post {sub} --help: {}",
            o.stdout
        );
    }
}

#[test]
fn deformation_of_a_cantilever_is_the_structural_models_own() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let case = repo().join("cases/cantilever-tip-2d.toml");
    assert_eq!(run_case(&case, dir, |_| {}), Outcome::Finished);
    let run = dir.to_str().unwrap();
    let o = ok(&["deformation", run, "--body", "cantilever"]);
    assert!(o.stdout.contains("cantilever: l = 1"), "{}", o.stdout);
    let (h, rows) = read_csv_text(&dir.join("deformation.csv"));
    assert_eq!(
        h,
        [
            "t",
            "body",
            "delta_max",
            "Delta",
            "s_at_max",
            "x_at_max",
            "node"
        ]
    );
    assert_eq!(rows.len(), 3, "structure frames at 0, 0.005 and 0.01 s");
    // The model's own nodal displacements, stepped alongside to each frame's
    // time (the static start under the tip load, `initial = "static"`,
    // drifts by ~1e-11 relative): the largest |u_y| over the nodes.
    let c = Case::load(&case).unwrap();
    let mut sim = Simulation::<2>::from_case(&c, &case).unwrap();
    let mut model_at = |t: f64| {
        while sim.time < t - 1e-9 {
            sim.advance().unwrap();
        }
        let b = &sim.bodies[0];
        let e = b.elastic.as_ref().unwrap();
        let u = e.displacement();
        (0..e.model.n_nodes())
            .map(|i| (i, b.node_motion(i, &u).0[1].abs()))
            .fold((0, 0.0), |m, x| if x.1 > m.1 { x } else { m })
    };
    let tip_csv = node_rows(dir, "cantilever", "tip");
    for r in &rows {
        let t: f64 = r[0].parse().unwrap();
        let delta: f64 = r[2].parse().unwrap();
        let ratio: f64 = r[3].parse().unwrap();
        let (node, model) = model_at(t);
        // The case starts and stays static: the model's value at every
        // frame, to rounding (the frames carry f64 exactly).
        assert!(
            (delta - model).abs() <= 1e-12 * model,
            "t = {t}: {delta} vs {model}"
        );
        // l = 1 m: Delta = delta_max / l.
        assert!(
            (ratio - model / 1.0).abs() <= 1e-12 * model,
            "Delta {ratio}"
        );
        assert_eq!(r[6], node.to_string());
        assert_eq!(r[6], "20", "the tip");
        assert!((r[4].parse::<f64>().unwrap() - 1.0).abs() < 1e-12);
        // nodes.csv's tip at the same time (printed to 10 digits).
        let tip = tip_csv.iter().find(|n| (n[0] - t).abs() < 1e-9).unwrap();
        assert!(
            (delta - tip[2].abs()).abs() <= 1e-9 * delta,
            "nodes.csv tip {}",
            tip[2]
        );
    }
    // Beam theory P L^3 / (3 E I); Euler-Bernoulli elements are exact at
    // the nodes for a tip load, so 0.5 % (tests/structures.rs) is generous.
    let exact = 1000.0 / (3.0 * 2.1e11 * 8.333333333333334e-6);
    let delta: f64 = rows[0][2].parse().unwrap();
    println!("post deformation: delta_max {delta:.9e} m, P L^3/3EI {exact:.9e} m");
    assert!((delta - exact).abs() < 0.005 * exact);
    // The profile: every node, the deflection growing along the beam.
    ok(&[
        "deformation",
        run,
        "-q",
        "--profile",
        dir.join("profile.csv").to_str().unwrap(),
    ]);
    let (h, prof) = read_csv_text(&dir.join("profile.csv"));
    assert_eq!(h, ["t", "body", "node", "s", "deflection"]);
    assert_eq!(prof.len(), 3 * 21);
    let w: Vec<f64> = prof[..21].iter().map(|r| r[4].parse().unwrap()).collect();
    assert_eq!(w[0], 0.0, "clamped");
    assert!(w.windows(2).all(|p| p[1] > p[0]));
    // The body length is the default L of `post motions --dimensionless`.
    ok(&["motions", run, "-q", "--dimensionless"]);
    let (_, m) = read_csv_text(&dir.join("motions.csv"));
    let t_last: f64 = m.last().unwrap()[0].parse().unwrap();
    assert!(
        (t_last - 0.01 * 9.81f64.sqrt()).abs() < 1e-12,
        "t* = {t_last}"
    );
    // Unknown body: exit 2, the valid ones listed.
    let o = post(&["deformation", run, "--body", "beam"]);
    assert_eq!(o.code, 2);
    assert!(
        o.stderr.contains("`beam`") && o.stderr.contains("cantilever"),
        "{}",
        o.stderr
    );
}

#[test]
fn motions_of_a_body_on_a_mooring_spring() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let case = repo().join("cases/mooring-spring-2d.toml");
    assert_eq!(
        run_case(&case, dir, |c| c.simulation.end_time = 1.0),
        Outcome::Finished
    );
    let run = dir.to_str().unwrap();
    ok(&["motions", run, "-q"]);
    let (h, rows) = read_csv_text(&dir.join("motions.csv"));
    assert_eq!(h, ["t", "body", "surge", "heave", "pitch"]);
    let bodies = body_rows(dir, "float");
    assert_eq!(rows.len(), bodies.len());
    let num = |r: &Vec<String>, k: usize| r[k].parse::<f64>().unwrap();
    let mut top = 0.0f64;
    for (r, b) in rows.iter().zip(&bodies) {
        assert_eq!(num(r, 0), b[0]);
        // Relative to the first row of bodies.csv, exactly.
        assert_eq!(num(r, 2), b[1] - bodies[0][1], "surge");
        assert_eq!(num(r, 3), b[2] - bodies[0][2], "heave");
        assert_eq!(num(r, 4), b[3] - bodies[0][3], "pitch");
        assert_eq!(num(r, 2), 0.0, "x is fixed");
        top = top.max(num(r, 3));
    }
    // Released 5 cm below equilibrium: it rises 10 cm at half a period
    // (0.497 s). 0.5 %: the period tolerance of tests/structures.rs; the
    // sampling every 1 ms misses the crest by (omega dt)^2 / 2 = 2e-5.
    println!("post motions: largest heave {top:.6} m (undamped: 0.1 m)");
    assert!((top - 0.1).abs() < 5e-4, "heave crest {top}");
    // Dimensionless as Fig. 16 with L = 0.1 m: t sqrt(g / L), heave / L,
    // pitch in degrees.
    ok(&[
        "motions",
        run,
        "-q",
        "--dimensionless",
        "--length",
        "0.1",
        "--body",
        "float",
    ]);
    let (h, dl) = read_csv_text(&dir.join("motions.csv"));
    assert_eq!(h, ["t*", "body", "surge/L", "heave/L", "pitch_deg"]);
    for (d, r) in dl.iter().zip(&rows) {
        let ts = num(r, 0) * (9.81f64 / 0.1).sqrt();
        assert!((num(d, 0) - ts).abs() <= 1e-12 * ts.abs());
        assert!((num(d, 3) - num(r, 3) / 0.1).abs() <= 1e-12 * num(r, 3).abs());
    }
    // A rigid body with no size: --length is needed, and said.
    let o = post(&["motions", run, "--dimensionless"]);
    assert_eq!(o.code, 2);
    assert!(o.stderr.contains("--length"), "{}", o.stderr);
    let o = post(&["motions", run, "--body", "box"]);
    assert_eq!(o.code, 2);
    assert!(
        o.stderr.contains("`box`") && o.stderr.contains("float"),
        "{}",
        o.stderr
    );
    // A row being written (a running run): left out.
    let p = dir.join("bodies.csv");
    let mut text = std::fs::read_to_string(&p).unwrap();
    text.push_str("1.001,float,0.0,0.2");
    std::fs::write(&p, text).unwrap();
    ok(&["motions", run, "-q"]);
    assert_eq!(
        read_csv_text(&dir.join("motions.csv")).1.len(),
        bodies.len()
    );
}

#[test]
fn three_dimensional_runs() {
    // A free fall: heave -g t^2 / 2 (the integrator is exact for constant
    // acceleration up to rounding: 1e-9 m), the five other motions 0.
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("fall");
    let case = repo().join("cases/free-fall-3d.toml");
    assert_eq!(
        run_case(&case, &dir, |c| c.simulation.end_time = 0.2),
        Outcome::Finished
    );
    let run = dir.to_str().unwrap();
    ok(&["motions", run, "-q"]);
    let (h, rows) = read_csv_text(&dir.join("motions.csv"));
    assert_eq!(
        h,
        ["t", "body", "surge", "sway", "heave", "roll", "pitch", "yaw"]
    );
    assert_eq!(rows.len(), 201);
    for r in &rows {
        let v: Vec<f64> = r
            .iter()
            .filter(|c| *c != "box")
            .map(|c| c.parse().unwrap())
            .collect();
        assert!((v[3] + 0.5 * 9.81 * v[0] * v[0]).abs() < 1e-9, "{r:?}");
        for k in [1, 2, 4, 5, 6] {
            assert_eq!(v[k], 0.0, "{r:?}");
        }
    }
    // The 3D dam break, coarse: a gauge in the column reads its height
    // 2L = 0.292 m on the initial lattice, one beyond it is dry; probes
    // have a vz column.
    let dir = tmp.path().join("db");
    let case = repo().join("cases/dam-break-3d.toml");
    let out = run_case(&case, &dir, |c| {
        c.simulation.end_time = 0.01;
        c.simulation.dp = Some(0.0146);
    });
    assert_eq!(out, Outcome::Finished);
    let run = dir.to_str().unwrap();
    ok(&[
        "gauges", run, "-q", "--x", "0.05", "--y", "0.03", "--x", "0.4", "--y", "0.03",
    ]);
    let (h, rows) = read_csv_text(&dir.join("gauges.csv"));
    assert_eq!(h, ["t", "x0.05_y0.03", "x0.4_y0.03"]);
    assert!(
        (rows[0][1].parse::<f64>().unwrap() - 0.292).abs() < 1e-12,
        "{:?}",
        rows[0]
    );
    assert!(rows.iter().all(|r| r[2] == "NaN"), "dry: {rows:?}");
    ok(&["probes", run, "-q", "--point", "a=0.05,0.03,0.05"]);
    let (h, rows) = read_csv(&dir.join("post_probes.csv"));
    assert_eq!(h, ["t", "a_p", "a_vx", "a_vy", "a_vz"]);
    // In the water (the start-up pressure, 10 ms in, is not yet
    // hydrostatic at this coarse dp: only its sign is checked here).
    assert!(rows[1..].iter().all(|r| r[1] > 0.0), "{rows:?}");
    let o = post(&["gauges", run, "--x", "0.05"]);
    assert_eq!(o.code, 2);
    assert!(o.stderr.contains("one --y per --x"), "{}", o.stderr);
}

/// A CSV with a text column: header and rows of fields.
fn read_csv_text(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let split = |l: &str| l.split(',').map(str::to_owned).collect::<Vec<_>>();
    let h = split(lines.next().unwrap());
    (h, lines.map(split).collect())
}

/// `post vtk --encoding`: raw appended data by default, base64 or ASCII
/// inline on request (each read back to the same arrays), and an unknown
/// encoding or `--ascii` with another encoding exits 2 naming the choices.
#[test]
fn post_vtk_encodings_through_the_binary() {
    let dir = tempfile::tempdir().unwrap();
    let case = repo().join("cases/hydrostatic-2d.toml");
    let out = run_case(&case, dir.path(), |c| {
        c.simulation.end_time = 0.02;
        c.simulation.output_interval = 0.01;
    });
    assert_eq!(out, Outcome::Finished);
    let run = dir.path().to_str().unwrap();
    let file = dir.path().join("vtk/fluid_000001.vtu");
    let mut got = Vec::new();
    for (args, marker) in [
        (vec![], "format=\"appended\""),
        (vec!["--encoding", "base64"], "format=\"binary\""),
        (vec!["--ascii"], "format=\"ascii\""),
    ] {
        let mut a = vec!["vtk", run, "--quiet"];
        a.extend(args);
        ok(&a);
        let bytes = std::fs::read(&file).unwrap();
        assert!(
            String::from_utf8_lossy(&bytes[..3000.min(bytes.len())]).contains(marker),
            "{a:?}"
        );
        got.push(mps_fem::vtk::read_vtu_arrays(&bytes).unwrap());
    }
    assert!(got[0].points > 100);
    assert_eq!(got[0], got[1]);
    assert_eq!(got[0], got[2]);
    let o = post(&["vtk", run, "--encoding", "zip"]);
    assert_eq!(o.code, 2);
    assert!(
        o.stderr.contains("--encoding zip") && o.stderr.contains("raw, base64, ascii"),
        "{}",
        o.stderr
    );
    let o = post(&["vtk", run, "--ascii", "--encoding", "base64"]);
    assert_eq!(o.code, 2, "{}", o.stderr);
}

/// The bad-argument corpus of `post` (tests/bad-post-args.txt): each
/// line's arguments, with {run} a short 2D fluid run, {srun} a
/// structure-only run and {tmp} a scratch folder, exit with the line's
/// code and a message holding its text, and none panics.
#[test]
fn every_line_of_the_bad_post_argument_corpus_is_refused_clearly() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let srun = tmp.path().join("srun");
    for (case, dir) in [("hydrostatic-2d", &run), ("cantilever-tip-2d", &srun)] {
        let o = run_case(&repo().join(format!("cases/{case}.toml")), dir, |c| {
            c.simulation.end_time = 4.0 * c.simulation.dt.unwrap();
        });
        assert!(matches!(o, Outcome::Finished));
    }
    let corpus = std::fs::read_to_string(repo().join("tests/bad-post-args.txt")).unwrap();
    let mut n = 0;
    for line in corpus
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
    {
        let parts: Vec<&str> = line.splitn(3, " | ").collect();
        assert_eq!(parts.len(), 3, "corpus line `{line}`");
        let code: i32 = parts[0].parse().unwrap();
        let args = parts[2]
            .replace("{run}", run.to_str().unwrap())
            .replace("{srun}", srun.to_str().unwrap())
            .replace("{tmp}", tmp.path().to_str().unwrap());
        let args: Vec<&str> = args.split_whitespace().collect();
        let o = post(&args);
        assert_eq!(o.code, code, "post {args:?}: {}", o.stderr);
        assert!(o.stderr.contains(parts[1]), "post {args:?}: {}", o.stderr);
        assert!(
            !o.stderr.contains("panicked"),
            "post {args:?}: {}",
            o.stderr
        );
        n += 1;
    }
    assert!(n >= 20, "the corpus has {n} lines");
}
