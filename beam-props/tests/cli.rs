//! beam-props on particle sets: a box gives b h and b h^3 / 12 and the
//! exact mass (issue 4); a draft sets the density; bad input exits 2.

use mps_fem::sections::lattice_box;
use std::path::Path;
use std::process::Command;

fn beam_props(args: &[&str], dir: &Path) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_beam-props"))
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn rows(csv: &str) -> Vec<Vec<f64>> {
    csv.lines()
        .filter(|l| !l.starts_with('#'))
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect()
}

#[test]
fn a_box_of_particles_gives_its_section_and_mass() {
    let dir = tempfile::tempdir().unwrap();
    let (l, b, h, dp) = (1.2, 0.3, 0.1, 0.01);
    lattice_box(l, b, h, dp)
        .write_path(dir.path().join("box.vtu"), false)
        .unwrap();
    let (code, out, err) = beam_props(
        &["box.vtu", "--nodes", "13", "--density", "945", "-o", "-"],
        dir.path(),
    );
    assert_eq!(code, 0, "{err}");
    let r = rows(&out);
    assert_eq!(r.len(), 13);
    for row in &r {
        let (a, mpl, i) = (row[1], row[2], row[3]);
        assert!((a - b * h).abs() < 1e-9 * b * h, "area {a}");
        assert!((mpl - 945.0 * b * h).abs() < 1e-9 * mpl);
        assert!(
            (i - b * h.powi(3) / 12.0).abs() < 1e-9 * b * h.powi(3),
            "I {i}"
        );
        assert!((row[4] - h / 2.0).abs() < 1e-12);
    }
    // The mass: rho times the particles' volume, exactly.
    let mass = 945.0 * l * b * h;
    assert!(err.contains(&format!("total mass {mass:.4} kg")), "{err}");
    assert!(out.contains("total mass"));
}

#[test]
fn a_draft_sets_the_density_and_pipes_from_stdin() {
    let dir = tempfile::tempdir().unwrap();
    let (l, b, h, dp) = (1.0, 0.2, 0.2, 0.02);
    lattice_box(l, b, h, dp)
        .write_path(dir.path().join("box.vtu"), true)
        .unwrap();
    let out = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "cat box.vtu | {} - --nodes 6 --draft 0.08 -o beam.csv",
            env!("CARGO_BIN_EXE_beam-props")
        ))
        .current_dir(dir.path())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    // Floating at 0.08 m of a 0.2 m deep solid box: density 400 kg/m^3.
    assert!(err.contains("density 400.000 kg/m^3"), "{err}");
    assert!(err.contains("mass / displacement = 1.000000"), "{err}");
    let csv = std::fs::read_to_string(dir.path().join("beam.csv")).unwrap();
    assert!(csv.contains("# draft = 0.08 m"));
    // The table is one mps-fem reads.
    let t = mps_fem::beam::BeamTable::read(&dir.path().join("beam.csv")).unwrap();
    assert_eq!(t.sections.len(), 6);
}

#[test]
fn bad_input_exits_2_naming_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("junk.vtu"), "<VTKFile>not a particle set").unwrap();
    lattice_box(0.5, 0.1, 0.1, 0.05)
        .write_path(dir.path().join("shell.vtu"), false)
        .unwrap();
    for (args, what) in [
        (
            vec!["missing.vtu", "--nodes", "5", "--density", "1", "-o", "-"],
            "missing.vtu",
        ),
        (
            vec!["junk.vtu", "--nodes", "5", "--density", "1", "-o", "-"],
            "junk.vtu",
        ),
        (vec!["shell.vtu", "--nodes", "5", "-o", "-"], "--density"),
        (
            vec!["shell.vtu", "--nodes", "1", "--density", "1", "-o", "-"],
            "2 nodes",
        ),
        (
            vec![
                "shell.vtu",
                "--nodes",
                "5",
                "--density",
                "1",
                "--body",
                "3",
                "-o",
                "-",
            ],
            "body 3",
        ),
        (
            vec![
                "shell.vtu",
                "--nodes",
                "5",
                "--density",
                "1",
                "--draft",
                "0.1",
                "-o",
                "-",
            ],
            "cannot be used",
        ),
    ] {
        let (code, _, err) = beam_props(&args, dir.path());
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(what), "{args:?}: no `{what}` in {err}");
    }
}
