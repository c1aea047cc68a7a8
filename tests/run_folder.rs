//! The run-folder contract, VTK export, and runs that stop on numerical
//! trouble with every frame written before intact.

mod common;
use common::*;
use mps_fem::case::Case;
use mps_fem::fluid::StepError;
use mps_fem::particles::Kind;
use mps_fem::run::Outcome;
use mps_fem::state::Simulation;
use mps_fem::vtk;
use std::path::Path;

#[test]
fn a_short_run_writes_the_contracted_files_and_post_exports_them() {
    let dir = tempfile::tempdir().unwrap();
    let case = repo().join("cases/hydrostatic-2d.toml");
    let out = run_case(&case, dir.path(), |c| c.simulation.end_time = 0.05);
    assert_eq!(out, Outcome::Finished);
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(s["status"], "finished");
    assert_eq!(s["steps"], 50);
    assert!((s["sim_time_s"].as_f64().unwrap() - 0.05).abs() < 1e-9);
    assert!(s["wall_s"].as_f64().unwrap() > 0.0);
    assert_eq!(s["particles"]["fluid"], 1500);
    assert!(
        s["particles"]["wall"].as_u64().unwrap() > 0
            && s["particles"]["dummy"].as_u64().unwrap() > 0
    );
    assert!(s["mean_ppe_iterations"].as_f64().unwrap() > 0.0);
    // The case as run parses back.
    Case::load(&dir.path().join("case.toml")).unwrap();
    assert!(std::fs::read_to_string(dir.path().join("log.txt"))
        .unwrap()
        .contains("finished"));
    let (header, rows) = read_csv(&dir.path().join("probes.csv"));
    assert_eq!(header[0], "t");
    assert_eq!(rows.len(), 51, "a row at t = 0 and one per step");
    // Frames at 0 and 0.05 s (output interval 0.1 s, plus the last step).
    let fr = frames(dir.path());
    assert_eq!(fr.len(), 2);
    assert_eq!(fr[0].time, 0.0);
    // A half-written frame (a run still writing) is skipped.
    std::fs::write(dir.path().join("frames/.frame_000002.bin.tmp"), b"MPSFRA").unwrap();
    std::fs::write(
        dir.path().join("frames/frame_000003.bin"),
        b"MPSFRAME\x01\x00",
    )
    .unwrap();
    let rep = vtk::export(dir.path(), &vtk::ExportOptions::default()).unwrap();
    assert_eq!(rep.frames, 2);
    assert_eq!(rep.skipped.len(), 2, "{:?}", rep.skipped); // the partial frame and the temporary file
    let pvd = std::fs::read_to_string(dir.path().join("fluid.pvd")).unwrap();
    assert_eq!(pvd.matches("<DataSet").count(), 2);
    assert!(pvd.contains("vtk/fluid_000000.vtu") && pvd.contains("timestep=\"5.0"));
    let bytes = std::fs::read(dir.path().join("vtk/fluid_000001.vtu")).unwrap();
    let vtu = vtk::read_vtu_arrays(&bytes).unwrap();
    assert_eq!(
        vtu.point_names(),
        ["pressure", "velocity", "kind", "free_surface", "id"]
    );
    assert_eq!(vtu.points, fr[1].id.len());
    assert_eq!(vtu.point_f64("pressure").unwrap(), fr[1].pressure);
}

const FLYING: &str = r#"
[simulation]
dimension = 2
dp = 0.01
end_time = 1.0
courant = 0.2
output_interval = 0.01

[tank]
min = [0.0, 0.0]
max = [0.3, 0.3]

[domain]
top_margin = 0.1

[[fluid_blocks]]
min = [0.1, 0.1]
max = [0.2, 0.2]
velocity = [0.0, 6.0]
"#;

#[test]
fn a_particle_leaving_the_domain_stops_the_run_with_a_reason_and_frames_intact() {
    let dir = tempfile::tempdir().unwrap();
    let case = dir.path().join("flying.toml");
    std::fs::write(&case, FLYING).unwrap();
    let run = dir.path().join("run");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mps-fem"))
        .args([
            "run",
            case.to_str().unwrap(),
            "--out",
            run.to_str().unwrap(),
            "--quiet",
        ])
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    let status = s["status"].as_str().unwrap();
    assert!(
        status.starts_with("stopped:") && status.contains("left the domain"),
        "{status}"
    );
    let fr = frames(&run);
    assert!(fr.len() >= 2, "frames before the stop: {}", fr.len());
    assert!(s["sim_time_s"].as_f64().unwrap() < 1.0);
}

#[test]
fn a_nan_pressure_stops_the_step_naming_the_particle() {
    let path = repo().join("cases/hydrostatic-2d.toml");
    let mut case = Case::load(&path).unwrap();
    // Without viscosity the wall velocity reaches the fluid only through Eq. 5.
    case.fluid.kinematic_viscosity = 0.0;
    let mut sim = Simulation::<2>::from_case(&case, Path::new(&path)).unwrap();
    sim.advance().unwrap();
    // A wall particle with a NaN velocity poisons its divergence (Eq. 5).
    let w = sim
        .fluid()
        .particles
        .kind
        .iter()
        .position(|&k| k == Kind::Wall)
        .unwrap();
    let id = sim.fluid().particles.id[w];
    sim.fluid_mut().particles.vel[w][0] = f64::NAN;
    match sim.advance() {
        Err(StepError::NonFinitePressure { .. }) => {}
        other => panic!("expected a NaN-pressure stop, got {other:?} (wall particle {id})"),
    }
}

#[test]
fn a_nan_velocity_stops_the_step_naming_the_particle() {
    let path = repo().join("cases/hydrostatic-2d.toml");
    let case = Case::load(&path).unwrap();
    let mut sim = Simulation::<2>::from_case(&case, Path::new(&path)).unwrap();
    sim.advance().unwrap();
    let f = sim
        .fluid()
        .particles
        .kind
        .iter()
        .position(|&k| k == Kind::Fluid)
        .unwrap();
    sim.fluid_mut().particles.vel[f][1] = f64::INFINITY;
    let err = sim.advance().unwrap_err();
    assert!(
        matches!(err, StepError::NonFinitePosition { .. }),
        "{err:?}"
    );
    assert!(err.to_string().contains("NaN or infinite"), "{err}");
}

#[test]
fn the_end_time_is_met_without_a_sliver_of_a_step() {
    let path = repo().join("cases/hydrostatic-2d.toml");
    let mut case = Case::load(&path).unwrap();
    case.simulation.end_time = 0.0104;
    let mut sim = Simulation::<2>::from_case(&case, Path::new(&path)).unwrap();
    let mut lengths = Vec::new();
    while !sim.finished() {
        lengths.push(sim.step_length());
        sim.advance().unwrap();
    }
    assert!((sim.time - 0.0104).abs() < 1e-12, "ended at {}", sim.time);
    assert!(
        lengths.iter().all(|&l| l >= 0.5 * 0.001 - 1e-15),
        "{lengths:?}"
    );
    assert_eq!(lengths.len(), 11, "{lengths:?}");
}

/// The result does not depend on the thread count (deterministic reductions,
/// stable sorts): README's claim, which checkpoints and restarts rely on.
#[test]
fn one_and_two_threads_give_bitwise_identical_states() {
    let path = repo().join("cases/dam-break-2d.toml");
    let case = Case::load(&path).unwrap();
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut sim = Simulation::<2>::from_case(&case, Path::new(&path)).unwrap();
            for _ in 0..40 {
                sim.advance().unwrap();
            }
            let p = &sim.fluid().particles;
            (
                sim.time,
                p.id.clone(),
                p.pos.clone(),
                p.vel.clone(),
                p.pressure.clone(),
            )
        })
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(a.0.to_bits(), b.0.to_bits());
    assert_eq!(a.1, b.1);
    for k in 0..a.2.len() {
        assert!(
            a.2[k]
                .iter()
                .zip(b.2[k].iter())
                .all(|(x, y)| x.to_bits() == y.to_bits()),
            "position {k}"
        );
        assert!(
            a.3[k]
                .iter()
                .zip(b.3[k].iter())
                .all(|(x, y)| x.to_bits() == y.to_bits()),
            "velocity {k}"
        );
        assert_eq!(a.4[k].to_bits(), b.4[k].to_bits(), "pressure {k}");
    }
}
