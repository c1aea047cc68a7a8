//! Bad input ends with exit code 2 and a message naming the file and field.

mod common;
use std::path::Path;
use std::process::Command;

const GOOD: &str = r#"
[simulation]
dimension = 2
dp = 0.01
end_time = 0.1
dt = 0.001
output_interval = 0.05

[tank]
min = [0.0, 0.0]
max = [0.5, 0.45]

[[fluid_blocks]]
min = [0.0, 0.0]
max = [0.5, 0.3]
"#;

/// Runs `mps-fem ARGS CASE` on case text; returns (exit code, stderr).
fn mps_fem(args: &[&str], text: &str, dir: &Path) -> (i32, String) {
    let path = dir.join("bad case.toml");
    std::fs::write(&path, text).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_mps-fem"))
        .args(args)
        .arg(&path)
        .args(if args[0] == "run" {
            vec![
                "--out".to_owned(),
                dir.join("run").display().to_string(),
                "--quiet".into(),
            ]
        } else {
            vec![]
        })
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn refused(text: &str, field: &str, hint: &str) {
    let dir = tempfile::tempdir().unwrap();
    for cmd in ["check", "run"] {
        let (code, err) = mps_fem(&[cmd], text, dir.path());
        assert_eq!(code, 2, "{cmd}: exit code {code}, stderr: {err}");
        assert!(
            err.contains("bad case.toml"),
            "{cmd}: message does not name the file: {err}"
        );
        assert!(
            err.contains(field),
            "{cmd}: message does not name `{field}`: {err}"
        );
        assert!(err.contains(hint), "{cmd}: message lacks `{hint}`: {err}");
        assert!(
            !dir.path().join("run/frames").exists() || cmd == "check",
            "{cmd}: a refused case started a run"
        );
    }
}

#[test]
fn the_good_case_passes_check() {
    let dir = tempfile::tempdir().unwrap();
    let (code, err) = mps_fem(&["check"], GOOD, dir.path());
    assert_eq!(code, 0, "{err}");
}

#[test]
fn a_typo_in_a_key_is_refused_with_the_key_and_the_allowed_ones() {
    refused(
        &GOOD.replace("dp = 0.01", "dpp = 0.01"),
        "dpp",
        "expected one of",
    );
}

#[test]
fn a_negative_dp_is_refused() {
    refused(
        &GOOD.replace("dp = 0.01", "dp = -0.01"),
        "simulation.dp",
        "positive",
    );
}

#[test]
fn a_dt_above_the_courant_limit_is_refused_with_the_limit() {
    refused(
        &GOOD.replace("dt = 0.001", "dt = 0.01"),
        "simulation.dt",
        "use dt <=",
    );
}

#[test]
fn a_fluid_block_outside_the_tank_is_refused() {
    refused(
        &GOOD.replace("max = [0.5, 0.3]", "max = [0.7, 0.3]"),
        "fluid_blocks[0].max",
        "outside the tank",
    );
}

#[test]
fn a_vector_of_the_wrong_length_is_refused() {
    refused(
        &GOOD.replace(
            "min = [0.0, 0.0]\nmax = [0.5, 0.45]",
            "min = [0.0, 0.0, 0.0]\nmax = [0.5, 0.45]",
        ),
        "tank.min",
        "2 components",
    );
}

#[test]
fn too_few_wall_layers_for_the_void_dirichlet_laplacian_are_refused() {
    refused(
        &GOOD.replace("max = [0.5, 0.45]", "max = [0.5, 0.45]\nlayers = 3"),
        "tank.layers",
        "at least 4",
    );
}

#[test]
fn an_unknown_gradient_model_is_refused_with_the_ones_allowed() {
    refused(
        &GOOD.replace("[tank]", "[mps]\ngradient = \"koshizuka\"\n\n[tank]"),
        "gradient",
        "minimum-symmetric",
    );
}

#[test]
fn a_missing_case_file_is_refused() {
    let out = Command::new(env!("CARGO_BIN_EXE_mps-fem"))
        .args(["check", "no/such/case.toml"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no/such/case.toml"));
}

#[test]
fn a_run_folder_holding_a_run_is_not_overwritten() {
    let dir = tempfile::tempdir().unwrap();
    let (code, err) = mps_fem(
        &["run"],
        &GOOD.replace("end_time = 0.1", "end_time = 0.002"),
        dir.path(),
    );
    assert_eq!(code, 0, "{err}");
    let before = std::fs::read(dir.path().join("run/summary.json")).unwrap();
    let (code, err) = mps_fem(&["run"], GOOD, dir.path());
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("already holds a run"), "{err}");
    assert_eq!(
        std::fs::read(dir.path().join("run/summary.json")).unwrap(),
        before
    );
}

/// A structure-only case: a cantilever (issue 3's bad-input checks).
const BEAM: &str = r#"
[simulation]
dimension = 2
dt = 1e-4
end_time = 1e-3
output_interval = 5e-4

[[bodies]]
name = "plate"
kind = "beam"
motion = "fixed"
position = [0.0, 0.0]
constraints = "clamped-first"

[bodies.beam]
length = 1.0
elements = 10
area = 0.01
second_moment = 8.3e-6
density = 7850.0
youngs_modulus = 2.1e11
"#;

#[test]
fn the_good_beam_case_passes_check_and_runs() {
    let dir = tempfile::tempdir().unwrap();
    let (code, err) = mps_fem(&["check"], BEAM, dir.path());
    assert_eq!(code, 0, "{err}");
    let (code, err) = mps_fem(&["run"], BEAM, dir.path());
    assert_eq!(code, 0, "{err}");
    for f in ["bodies.csv", "nodes.csv", "frames/structure_000000.json"] {
        assert!(dir.path().join("run").join(f).exists(), "no {f}");
    }
}

#[test]
fn a_beam_table_with_a_negative_area_is_refused_naming_the_body() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("beam.csv"),
        "# dp = 0.025\nx,area,mass_per_length,second_moment,centroid_z\n0.0,0.01,78.5,8.3e-6,0.0\n0.5,-0.01,78.5,8.3e-6,0.0\n1.0,0.01,78.5,8.3e-6,0.0\n",
    )
    .unwrap();
    let text = BEAM.replace(
        "length = 1.0\nelements = 10\narea = 0.01\nsecond_moment = 8.3e-6\ndensity = 7850.0\n",
        "table = \"beam.csv\"\n",
    );
    for cmd in ["check", "run"] {
        let (code, err) = mps_fem(&[cmd], &text, dir.path());
        assert_eq!(code, 2, "{cmd}: {err}");
        for part in [
            "bad case.toml",
            "bodies[0].beam.table",
            "plate",
            "beam.csv:4",
            "area",
            "negative",
        ] {
            assert!(err.contains(part), "{cmd}: no `{part}` in: {err}");
        }
    }
    assert!(!dir.path().join("run/frames").exists());
}

#[test]
fn a_zero_volume_solid_element_is_refused_naming_the_body() {
    let text = r#"
[simulation]
dimension = 3
dt = 1e-4
end_time = 1e-3
output_interval = 5e-4

[[bodies]]
name = "box"
kind = "solid"
motion = "fixed"
position = [0.0, 0.0, 0.0]
constraints = "clamped-first"

[bodies.solid]
min = [0.0, 0.0, 0.0]
max = [1.0, 0.1, 0.0]
cells = [4, 1, 1]
youngs_modulus = 1e6
poisson_ratio = 0.3
density = 600.0
"#;
    refused(text, "bodies[0].solid", "box");
}

#[test]
fn a_structure_without_supports_is_refused_as_singular() {
    refused(
        &BEAM.replace("constraints = \"clamped-first\"", "constraints = \"none\""),
        "bodies[0].constraints",
        "singular",
    );
    // One pinned end leaves the rotation about it: still singular.
    let text = BEAM.replace(
        "constraints = \"clamped-first\"",
        "constraints = \"none\"\nsupports = [{ node = 0, dofs = [\"ux\", \"uy\"] }]",
    );
    refused(&text, "bodies[0].constraints", "rotation");
}

#[test]
fn a_boundary_without_fluid_is_refused() {
    refused(
        &BEAM.replacen(
            "[[bodies]]\n",
            "[[bodies]]\nboundary = { thickness = 0.1 }\n",
            1,
        ),
        "bodies[0].boundary",
        "need fluid",
    );
}

#[test]
fn a_coupling_relaxation_out_of_range_is_refused() {
    refused(
        &format!("{GOOD}\n[coupling]\nrelaxation = 0.0\n"),
        "coupling.relaxation",
        "(0, 1]",
    );
}

#[test]
fn an_unknown_constraint_is_refused_with_the_ones_allowed() {
    refused(
        &BEAM.replace("\"clamped-first\"", "\"clamped\""),
        "constraints",
        "pinned-ends",
    );
}

/// A rigid box floating in GOOD's water, with boundary particles.
fn floating(extra_body: &str, extra_coupling: &str) -> String {
    format!(
        "{GOOD}\n[coupling]\n{extra_coupling}\n[[bodies]]\nname = \"box\"\nkind = \"rigid\"\nposition = [0.25, 0.3]\n\
         mass = 5.0\ninertia = [0.02]\nboundary = {{ size = [0.2, 0.1] }}\n{extra_body}\n"
    )
}

#[test]
fn a_pressure_probe_off_the_body_is_refused_naming_it() {
    refused(
        &floating("pressure_probes = { keel = [0.0, -0.2] }", ""),
        "bodies[0].pressure_probes.keel",
        "wetted surface",
    );
}

#[test]
fn a_pressure_probe_named_like_another_probe_is_refused() {
    let text = floating("pressure_probes = { keel = [0.0, -0.05] }", "")
        + "\n[[probes]]\nname = \"keel\"\npoint = [0.1, 0.1]\n";
    refused(&text, "pressure_probes.keel", "two probes");
}

#[test]
fn a_negative_added_mass_is_refused_naming_the_body() {
    refused(
        &floating("added_mass = -2.0", ""),
        "bodies[0].added_mass",
        "0 turns the correction off",
    );
}

#[test]
fn sub_iterations_with_substeps_are_refused() {
    refused(
        &floating("", "iterations = 10\nsubsteps = 2"),
        "coupling.iterations",
        "substeps = 1",
    );
}

/// A 3D tank of water with one body `body` (TOML lines of its table).
fn water_3d(body: &str) -> String {
    format!(
        "[simulation]\ndimension = 3\ndp = 0.02\nend_time = 0.01\ndt = 0.001\noutput_interval = 0.01\n\n\
         [tank]\nmin = [0.0, 0.0, 0.0]\nmax = [0.4, 0.4, 0.4]\n\n\
         [[fluid_blocks]]\nmin = [0.0, 0.0, 0.0]\nmax = [0.4, 0.4, 0.2]\n\n[[bodies]]\n{body}\n"
    )
}

const BOX_3D: &str = "name = \"box\"\nkind = \"rigid\"\nposition = [0.2, 0.2, 0.2]\nmass = 1.0\n\
                      inertia = [0.01, 0.01, 0.01]\n";

#[test]
fn a_3d_box_boundary_passes_check() {
    let dir = tempfile::tempdir().unwrap();
    let text = water_3d(&format!("{BOX_3D}boundary = {{ size = [0.1, 0.1, 0.08] }}"));
    let (code, err) = mps_fem(&["check"], &text, dir.path());
    assert_eq!(code, 0, "{err}");
}

#[test]
fn a_3d_rigid_boundary_with_a_2d_size_is_refused() {
    refused(
        &water_3d(&format!("{BOX_3D}boundary = {{ size = [0.1, 0.1] }}")),
        "bodies[0].boundary.size",
        "size = [w, h, d]",
    );
}

#[test]
fn a_3d_boundary_too_thin_for_three_layers_is_refused() {
    refused(
        &water_3d(&format!("{BOX_3D}boundary = {{ size = [0.1, 0.1, 0.03] }}")),
        "bodies[0].boundary",
        "at least 3 across",
    );
}

#[test]
fn a_3d_beam_boundary_without_width_is_refused() {
    let beam = "name = \"plate\"\nkind = \"beam\"\nmotion = \"fixed\"\nposition = [0.0, 0.2, 0.1]\n\
                constraints = \"clamped-ends\"\nboundary = { thickness = 0.1 }\n\n[bodies.beam]\n\
                length = 0.4\nelements = 10\narea = 0.01\nsecond_moment = 8.3e-6\ndensity = 7850.0\n\
                youngs_modulus = 2.1e11\n";
    refused(
        &water_3d(beam),
        "bodies[0].boundary.width",
        "`width` (y) x `thickness` (z)",
    );
}

#[test]
fn a_solid_boundary_with_a_thickness_is_refused() {
    let solid =
        "name = \"plate\"\nkind = \"solid\"\nmotion = \"fixed\"\nposition = [0.0, 0.0, 0.1]\n\
                 constraints = \"clamped-ends\"\nboundary = { thickness = 0.1 }\n\n[bodies.solid]\n\
                 min = [0.0, 0.0, 0.0]\nmax = [0.4, 0.4, 0.1]\ncells = [4, 4, 2]\n\
                 youngs_modulus = 1e9\npoisson_ratio = 0.3\ndensity = 1000.0\n";
    refused(
        &water_3d(solid),
        "bodies[0].boundary.thickness",
        "boundary = {}",
    );
}

/// A particle-set boundary that cannot be used: a missing file (3D), and
/// any set in a 2D case.
#[test]
fn a_particle_set_boundary_that_cannot_be_used_is_refused() {
    let three =
        std::fs::read_to_string(common::repo().join("cases/floating-rest-3d.toml")).unwrap();
    let missing = three.replace(
        "boundary = { size = [0.2, 0.2, 0.12] }",
        "boundary = { particles = \"no-such-hull.vtu\" }",
    );
    assert_ne!(missing, three);
    refused(&missing, "bodies[0].boundary.particles", "no-such-hull.vtu");
    let two = std::fs::read_to_string(common::repo().join("cases/floating-rest.toml")).unwrap();
    let flat = two.replace(
        "boundary = { size = [0.2, 0.1] }",
        "boundary = { particles = \"box.vtu\" }",
    );
    assert_ne!(flat, two);
    refused(
        &flat,
        "bodies[0].boundary.particles",
        "particle sets from mps-gen are 3D",
    );
}

#[test]
fn a_case_beyond_the_machines_memory_is_refused_before_allocating() {
    // dp = 1e-5 m puts about 2e9 particles in the 0.5 x 0.45 m tank
    // (hundreds of GiB). Under a 4 GB address-space limit an attempt to
    // build them would abort; the refusal comes first, with exit 2.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad case.toml");
    std::fs::write(&path, GOOD).unwrap();
    for cmd in ["check", "run"] {
        let out = Command::new("bash")
            .arg("-c")
            .arg(format!(
                "ulimit -v 4000000; exec \"$0\" {cmd} \"$1\" --dp 0.00001 {}",
                if cmd == "run" {
                    "--out \"$2\" --quiet"
                } else {
                    ""
                }
            ))
            .arg(env!("CARGO_BIN_EXE_mps-fem"))
            .arg(&path)
            .arg(dir.path().join("run"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{cmd}: {err}");
        for part in [
            "bad case.toml",
            "simulation.dp",
            "GiB",
            "available",
            "raise dp",
        ] {
            assert!(err.contains(part), "{cmd}: `{part}` missing from: {err}");
        }
    }
}

#[test]
fn the_memory_bound_counts_the_particles_it_would_build() {
    // The estimate from the boxes against the scene actually built: within
    // 10 % (cells of dp in the fluid blocks, the tank shell open at the top).
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("case.toml");
    std::fs::write(&path, GOOD).unwrap();
    let case = mps_fem::case::Case::parse(GOOD, &path).unwrap();
    let sim = mps_fem::state::Simulation::<2>::from_case(&case, &path).unwrap();
    let built: usize = sim.counts().iter().sum();
    let est = case.particle_estimate();
    assert!(
        (est - built as f64).abs() < 0.1 * built as f64,
        "estimate {est} against {built} built"
    );
    // Refused only beyond what is available.
    assert!(case.check_memory(&path, Some(1e12)).is_ok());
    assert!(case.check_memory(&path, Some(1e3)).is_err());
    assert!(case.check_memory(&path, None).is_ok());
}

/// The corpus `tests/bad-cases/*.toml`: typos, wrong types, missing
/// fields, values out of range, files that do not exist or are not particle
/// sets. Each file's first lines name the field and a piece of the fix its
/// message must hold (`# field: ...`, `# hint: ...`); `check` and `run` both
/// exit 2 with the file, the field and the hint, and nothing panics.
#[test]
fn every_case_of_the_bad_case_corpus_is_refused_clearly() {
    let dir = common::repo().join("tests/bad-cases");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 30, "{} files", files.len());
    let out_dir = tempfile::tempdir().unwrap();
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        let tag = |k: &str| {
            text.lines()
                .find_map(|l| l.strip_prefix(&format!("# {k}: ")))
                .unwrap_or_else(|| panic!("{}: no `# {k}:` line", f.display()))
                .to_owned()
        };
        let (field, hint) = (tag("field"), tag("hint"));
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        for cmd in ["check", "run"] {
            let mut c = Command::new(env!("CARGO_BIN_EXE_mps-fem"));
            c.arg(cmd).arg(f);
            let run_dir = out_dir.path().join(&name);
            if cmd == "run" {
                c.arg("--out").arg(&run_dir).arg("--quiet");
            }
            let out = c.output().unwrap();
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{name} {cmd}: {err}");
            assert!(!err.contains("panicked"), "{name} {cmd}: {err}");
            for part in [&name, &field, &hint] {
                assert!(
                    err.contains(part.as_str()),
                    "{name} {cmd}: `{part}` missing: {err}"
                );
            }
            assert!(
                !run_dir.join("frames").exists(),
                "{name}: a refused case ran"
            );
        }
    }
    println!(
        "bad-case corpus: {} files refused by check and run",
        files.len()
    );
}

#[test]
fn a_negative_hold_time_is_refused_naming_the_body() {
    refused(
        &water_3d(&format!("{BOX_3D}hold_until = -0.1")),
        "bodies[0].hold_until",
        "0 releases the body at once",
    );
}
