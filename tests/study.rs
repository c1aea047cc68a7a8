//! `mps-fem study` (issue 8): a case at several resolutions as child runs,
//! study.csv, the Markdown table and the chart; bad input exits 2, a
//! failed run is a row and exit code 1. Coarse 2D dam breaks to the end of
//! the front's comparison (T = 2.5 is t = 0.216 s): a few seconds each.

mod common;
use common::*;
use mps_fem::table::{Column, Table};
use std::path::Path;
use std::process::{Command, Output};

fn study(args: &[&std::ffi::OsStr]) -> Output {
    // `post` beside mps-fem draws study.png.
    tool_binaries(env!("CARGO_BIN_EXE_mps-fem"));
    Command::new(env!("CARGO_BIN_EXE_mps-fem"))
        .arg("study")
        .args(args)
        .output()
        .unwrap()
}

fn os<S: AsRef<std::ffi::OsStr> + ?Sized>(s: &S) -> &std::ffi::OsStr {
    s.as_ref()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn text(t: &Table, name: &str) -> Vec<String> {
    match &t.columns[t.index(name).unwrap()] {
        Column::Text(v) => v.clone(),
        Column::Numbers(v) => v.iter().map(|x| x.to_string()).collect(),
    }
}

#[test]
fn a_dam_break_study_at_two_coarse_dp_writes_the_table_and_the_chart() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s");
    let case = repo().join("cases/dam-break-2d.toml");
    let o = study(&[
        os(&case),
        os("--out"),
        os(&out),
        os("--dp"),
        os("0.0146,0.0073"),
        os("--end"),
        os("0.25"),
        os("--threads"),
        os("1"),
    ]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    // One progress line per run.
    assert_eq!(err.matches("study [").count(), 2, "{err}");
    let t = Table::read(&out.join("study.csv")).unwrap();
    assert_eq!(t.len(), 2);
    assert_eq!(text(&t, "label"), ["dp0.0146", "dp0.0073"]);
    assert_eq!(text(&t, "status"), ["finished", "finished"]);
    assert_eq!(t.numbers("dp").unwrap(), [0.0146, 0.0073]);
    // The case's own tolerance and Courant number where not swept.
    assert_eq!(t.numbers("ppe_tolerance").unwrap(), [1e-7, 1e-7]);
    assert_eq!(t.numbers("courant").unwrap(), [0.2, 0.2]);
    let particles = t.numbers("particles").unwrap();
    assert!(particles[1] > 2.0 * particles[0], "{particles:?}");
    for name in ["wall_s", "peak_memory_bytes", "steps"] {
        assert!(t.numbers(name).unwrap().iter().all(|v| *v > 0.0), "{name}");
    }
    // The front errors: finite, and at dp 0.0073 those of the README's
    // resolution table (L/dp = 20: worst 15.4 / 15.2 %, mean 9.2 / 10.7 %),
    // within 0.5 % (the runs are deterministic; a margin for round-off).
    let expect = [15.4, 9.2, 15.2, 10.7];
    for (c, e) in mps_fem::accuracy::Metric::Front
        .columns()
        .iter()
        .zip(expect)
    {
        let v = t.numbers(c).unwrap();
        assert!(v.iter().all(|x| x.is_finite() && *x > 0.0), "{c}: {v:?}");
        assert!((v[1] - e).abs() < 0.5, "{c}: {} vs {e}", v[1]);
    }
    // Each run's folder, and the Markdown table on stdout.
    assert!(out.join("dp0.0073/summary.json").exists());
    let md = String::from_utf8_lossy(&o.stdout);
    assert_eq!(md.lines().count(), 4, "{md}");
    assert!(md.contains("| dp0.0073 | 0.0073 |"), "{md}");
    let png = std::fs::read(out.join("study.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG") && png.len() > 10_000);
    // `check --study` on that study.csv: advice on dp 0.0073 exactly when
    // dp 0.0146's largest error (the paper's columns aside) is within
    // 10 % or 1 point of the best; never on dp 0.0146, the coarsest.
    let worst = |k: usize| {
        mps_fem::accuracy::Metric::Front
            .charted()
            .iter()
            .map(|c| t.numbers(c).unwrap()[k])
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let best = worst(0).min(worst(1));
    let expected = worst(0) <= 1.1 * best || worst(0) <= best + 1.0;
    let csv = out.join("study.csv");
    for (dp, advised) in [("0.0073", expected), ("0.0146", false)] {
        let c = Command::new(env!("CARGO_BIN_EXE_mps-fem"))
            .args([
                os("check"),
                os(&case),
                os("--dp"),
                os(dp),
                os("--study"),
                os(&csv),
            ])
            .output()
            .unwrap();
        assert!(c.status.success(), "{}", stderr(&c));
        let stdout = String::from_utf8_lossy(&c.stdout);
        assert_eq!(
            stdout.contains("is finer than the study"),
            advised,
            "dp {dp}, errors {} / {}: {stdout}",
            worst(0),
            worst(1)
        );
    }
    // A file that is not a study: exit 2, naming it.
    let c = Command::new(env!("CARGO_BIN_EXE_mps-fem"))
        .args([os("check"), os(&case), os("--study"), os(&case)])
        .output()
        .unwrap();
    assert_eq!(c.status.code(), Some(2));
    assert!(
        stderr(&c).contains("dam-break-2d.toml") && stderr(&c).contains("--study"),
        "{}",
        stderr(&c)
    );
}

/// `check` names the rigid DOFs a body's motion advances: the heave-decay
/// box has x and rz fixed, the piston is prescribed.
#[test]
fn check_names_the_rigid_dofs_each_body_advances() {
    for (case, line) in [
        (
            "cases/floating-heave-decay.toml",
            "box: rigid (no FEM), rigid DOFs y,",
        ),
        (
            "cases/solitary-wave.toml",
            "piston: rigid (no FEM), prescribed motion,",
        ),
        (
            "cases/floating-box-3d.toml",
            "6435 free), rigid DOFs x y z rx ry rz,",
        ),
    ] {
        let c = Command::new(env!("CARGO_BIN_EXE_mps-fem"))
            .args([os("check"), os(&repo().join(case))])
            .output()
            .unwrap();
        assert!(c.status.success(), "{case}: {}", stderr(&c));
        let stdout = String::from_utf8_lossy(&c.stdout);
        assert!(stdout.contains(line), "{case}: {stdout}");
    }
}

#[test]
fn a_run_that_blows_up_is_a_failed_row_and_the_study_exits_1() {
    let dir = tempfile::tempdir().unwrap();
    // The dam break with the Courant limit lifted, no dt_max and frames
    // 0.05 s apart: at Courant 50 the step is 0.05 s and the water leaves
    // the tank in a few steps.
    let src = repo().join("cases/dam-break-2d.toml");
    let mut case = mps_fem::case::Case::load(&src).unwrap();
    case.mps.courant_max = 100.0;
    case.simulation.dt_max = None;
    case.simulation.output_interval = 0.05;
    let path = dir.path().join("db.toml");
    std::fs::write(&path, toml::to_string(&case).unwrap()).unwrap();
    let out = dir.path().join("s");
    let o = study(&[
        os(&path),
        os("--out"),
        os(&out),
        os("--dp"),
        os("0.0146"),
        os("--courant"),
        os("0.2,50"),
        os("--end"),
        os("0.25"),
        os("--quiet"),
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("1 of 2 runs failed"), "{err}");
    let t = Table::read(&out.join("study.csv")).unwrap();
    let status = text(&t, "status");
    assert_eq!(status[0], "finished");
    assert!(status[1].starts_with("exit 1: run stopped"), "{status:?}");
    let worst = t.numbers("front_worst_pysph_pct").unwrap();
    assert!(worst[0].is_finite() && worst[1].is_nan(), "{worst:?}");
    // The edited copies of the case, one per Courant number.
    let copy = mps_fem::case::Case::load(&out.join("dp0.0146_c50.toml")).unwrap();
    assert_eq!(copy.simulation.courant, Some(50.0));
    // The chart still shows the run that finished.
    assert!(out.join("study.png").exists());
}

fn refused(args: &[&str], expect: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s");
    let case = repo().join("cases/dam-break-2d.toml");
    let mut all = vec![os(&case), os("--out"), os(&out)];
    all.extend(args.iter().map(os));
    let o = study(&all);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    for e in expect {
        assert!(err.contains(e), "{args:?}: `{e}` not in {err}");
    }
    assert!(!Path::new(&out).join("study.csv").exists());
}

#[test]
fn bad_metrics_lists_and_folders_exit_2_naming_the_option() {
    let help = study(&[os("--help")]);
    let text = String::from_utf8_lossy(&help.stdout);
    for s in ["Examples:", "--metric", "front", "crest", "--ppe-tolerance"] {
        assert!(text.contains(s), "`{s}` not in --help");
    }
    refused(
        &["--dp", "0.0146", "--metric", "speed"],
        &["--metric speed", "front, plate, wedge, crest"],
    );
    refused(
        &["--dp", "0.0146", "--metric", "plate"],
        &["--metric plate", "front, plate, wedge, crest"],
    );
    refused(&["--dp", "0.0146,abc"], &["--dp 0.0146,abc", "`abc`"]);
    refused(&["--dp", "0.0146,0.0146"], &["--dp", "twice"]);
    refused(&["--courant", "0.2,0.9"], &["--courant 0.9", "courant_max"]);
    refused(
        &["--dp", "0.0146", "--reference-dir", "/no/such/folder"],
        &["--reference-dir /no/such/folder"],
    );
}
