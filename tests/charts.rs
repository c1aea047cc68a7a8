//! `post chart`, `post front` and `cases/charts.sh` (issue 6, item 6):
//! PNG and SVG charts of CSV columns with references overlaid, the surge
//! front of a dam-break run, and clear errors on bad input.

mod common;
use common::*;
use mps_fem::run::Outcome;
use std::path::Path;
use std::process::{Command, Output};

fn post(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_post"))
        .args(args)
        .output()
        .expect("post runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A probes.csv-like file: t and two sines, 200 rows.
fn series_csv(dir: &Path) -> String {
    let mut s = String::from("# a comment line\nt,a (Pa),b\n");
    for i in 0..200 {
        let t = i as f64 * 0.01;
        s.push_str(&format!("{t},{},{}\n", (3.0 * t).sin(), (2.0 * t).cos()));
    }
    let p = dir.join("series.csv");
    std::fs::write(&p, s).unwrap();
    p.to_string_lossy().into_owned()
}

/// The first data colour of post/src/chart.rs (31, 119, 180).
const LINE: [u8; 3] = [31, 119, 180];

/// Decodes an RGB PNG: (width, height, pixels).
fn decode(path: &Path) -> (u32, u32, Vec<[u8; 3]>) {
    let file = std::fs::File::open(path).unwrap();
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    let px = buf[..info.buffer_size()]
        .chunks(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    (info.width, info.height, px)
}

#[test]
fn png_chart_has_its_size_and_shows_the_line() {
    let dir = tempfile::tempdir().unwrap();
    let csv = series_csv(dir.path());
    let out = dir.path().join("chart.png");
    let o = post(&[
        "chart",
        &csv,
        "--columns",
        "a (Pa)",
        "--size",
        "800x500",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(std::fs::metadata(&out).unwrap().len() > 1000);
    let (w, h, px) = decode(&out);
    assert_eq!((w, h), (800, 500));
    let mut colours: Vec<[u8; 3]> = px.clone();
    colours.sort();
    colours.dedup();
    // Not blank: background, text, grid, axes and the line.
    assert!(colours.len() > 10, "{} colours", colours.len());
    // The line, 2 px wide over the plot's width (about 700 px): at least a
    // few hundred pixels of its colour.
    let line = px.iter().filter(|p| **p == LINE).count();
    assert!(line > 500, "{line} pixels of the line colour");
    let white = px.iter().filter(|p| **p == [255, 255, 255]).count();
    assert!(white > px.len() / 2, "mostly white background: {white}");
}

#[test]
fn svg_chart_with_reference_labels_and_units() {
    let dir = tempfile::tempdir().unwrap();
    let csv = series_csv(dir.path());
    // A reference in kPa: read as 1e3 Pa.
    let r = dir.path().join("ref.csv");
    std::fs::write(&r, "# source\ntime_s,p_kPa\n0,0.001\n1,0.0005\n2,-0.001\n").unwrap();
    let out = dir.path().join("chart.svg");
    let o = post(&[
        "chart",
        &csv,
        "--columns",
        "a (Pa)=probe a",
        "--reference",
        &format!("{}=the reference", r.display()),
        "--hline",
        "0.5=half",
        "-o",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).is_empty(), "--quiet: {}", stderr(&o));
    let svg = std::fs::read_to_string(&out).unwrap();
    assert!(svg.starts_with("<svg"));
    // The one column's label and unit on the y axis.
    for text in ["probe a", "the reference", "half", "t (s)", "probe a (Pa)"] {
        assert!(svg.contains(text), "no `{text}` in the SVG");
    }
    assert!(svg.contains("stroke=\"#1F77B4\""), "no data line");
    // Three reference markers, drawn as circles.
    assert!(svg.matches("<circle").count() >= 3);
}

#[test]
fn long_format_splits_by_node_or_keeps_the_where() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("nodes.csv");
    let mut s = String::from("t,body,node,ux,uy,rz\n");
    for i in 0..50 {
        let t = i as f64 * 0.01;
        s.push_str(&format!("{t},plate,tip,0,{},0\n", -t));
        s.push_str(&format!("{t},plate,mid,0,{},0\n", -0.5 * t));
    }
    std::fs::write(&p, s).unwrap();
    let out = dir.path().join("n.svg");
    let run = |extra: &[&str]| {
        let mut a = vec!["chart", p.to_str().unwrap(), "-o", out.to_str().unwrap()];
        a.extend_from_slice(extra);
        let o = post(&a);
        assert!(o.status.success(), "{}", stderr(&o));
        std::fs::read_to_string(&out).unwrap()
    };
    let svg = run(&["--columns", "uy"]);
    assert!(svg.contains("uy (tip)") && svg.contains("uy (mid)"));
    assert!(svg.contains("uy (m)"), "unit of nodes.csv's uy");
    let svg = run(&["--columns", "uy*-1=tip dx", "--where", "node=tip"]);
    assert!(svg.contains("tip dx") && !svg.contains("(mid)"));
    let o = post(&["chart", p.to_str().unwrap(), "--where", "node=top"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("values: tip, mid"), "{}", stderr(&o));
}

/// `--labels`: a scatter of runs (`mps-fem study`'s study.csv), each
/// point labelled with its row's label, the NaN row (a failed run) left
/// out, the text columns not splitting the series.
#[test]
fn labelled_points_name_each_run_and_skip_the_failed_one() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("study.csv");
    std::fs::write(
        &p,
        "label,wall_s,status,err_pct\nrunA,1.5,finished,12.5\nrunB,4.0,finished,8.0\nrunC,NaN,exit 1: blew up,NaN\n",
    )
    .unwrap();
    let out = dir.path().join("s.svg");
    let o = post(&[
        "chart",
        p.to_str().unwrap(),
        "--x",
        "wall_s",
        "--columns",
        "err_pct=error",
        "--labels",
        "label",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let svg = std::fs::read_to_string(&out).unwrap();
    assert!(svg.contains("runA") && svg.contains("runB"), "labels");
    assert!(!svg.contains("runC"), "the failed run has no point");
    // One series (not one per status): "error" as the y label and one
    // legend entry; two points and the legend's marker.
    assert_eq!(svg.matches("\nerror\n").count(), 2, "{svg}");
    assert_eq!(svg.matches("<circle").count(), 3, "{svg}");
    fails(
        &[
            "chart",
            p.to_str().unwrap(),
            "--x",
            "wall_s",
            "--labels",
            "name",
        ],
        2,
        "no column `name` for --labels; columns: label, wall_s, status, err_pct",
    );
}

/// Runs post expecting exit `code` and a one-line message holding `needle`.
fn fails(args: &[&str], code: i32, needle: &str) {
    let o = post(args);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(code), "{args:?}: {e}");
    assert!(e.contains(needle), "{args:?}: {e}");
    assert_eq!(e.lines().count(), 1, "{args:?}: {e}");
}

#[test]
fn bad_input_gives_one_clear_line_and_exit_code() {
    let dir = tempfile::tempdir().unwrap();
    let csv = series_csv(dir.path());
    let missing = dir.path().join("missing.csv");
    fails(
        &["chart", missing.to_str().unwrap()],
        2,
        "missing.csv: cannot read",
    );
    fails(
        &["chart", &csv, "--columns", "c"],
        2,
        "no column `c`; columns: t, a (Pa), b",
    );
    let r = format!("{csv}:t,zz");
    fails(&["chart", &csv, "--reference", &r], 2, "no column `zz`");
    fails(
        &["chart", &csv, "-o", "chart.jpg"],
        2,
        "must end in .png or .svg",
    );
    let bad = dir.path().join("no/such/folder/c.png");
    fails(
        &["chart", &csv, "-o", bad.to_str().unwrap()],
        1,
        "cannot write",
    );
    fails(
        &["front", dir.path().to_str().unwrap()],
        2,
        "not a run folder",
    );
}

/// A short 2D dam break (0.06 s, T = 0.7): `post front` writes front.csv
/// as the dam-break test computes the front, and charts it; then
/// `cases/charts.sh` makes the same chart from a run root.
#[test]
fn front_of_a_dam_break_run_and_the_charts_script() {
    let root = tempfile::tempdir().unwrap();
    let run = root.path().join("dam-break-2d");
    let case = repo().join("cases/dam-break-2d.toml");
    let out = run_case(&case, &run, |c| c.simulation.end_time = 0.06);
    assert_eq!(out, Outcome::Finished);
    let reference = reference("koshizuka_oka1996_front_pysph.csv");
    let o = post(&[
        "front",
        run.to_str().unwrap(),
        "--reference",
        reference.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("front: frame"), "progress line");
    let (h, rows) = read_csv(&run.join("front.csv"));
    assert_eq!(h, ["t", "front_m", "T", "Z"]);
    let fr = frames(&run);
    assert_eq!(rows.len(), fr.len());
    let (l, dp): (f64, f64) = (0.146, 0.00365);
    for (r, f) in rows.iter().zip(&fr) {
        // tests/dam_break.rs: Z = front / L, T = t sqrt(2 g / L); the CSV
        // has 10 significant digits.
        assert!((r[0] - f.time).abs() < 1e-9);
        assert!((r[1] - front(f, dp)).abs() < 1e-9);
        assert!((r[2] - f.time * (2.0 * 9.81 / l).sqrt()).abs() < 1e-9);
        assert!((r[3] - r[1] / l).abs() < 1e-9);
    }
    // The column starts L wide; the front moves out.
    assert!((rows[0][3] - 1.0).abs() < 1e-9, "{}", rows[0][3]);
    assert!(rows.last().unwrap()[3] > 1.1);
    let (w, h, _) = decode(&run.join("front.png"));
    assert_eq!((w, h), (1000, 600));
    // The gauge front (DualSPHysics' SWL gauge, 0.03 L above the floor):
    // its own CSV, one row a frame, at the column's edge at the start
    // (within dp/2) and never ahead of the leading particle by a spacing.
    let o = post(&[
        "front",
        run.to_str().unwrap(),
        "--gauge-height",
        &format!("{}", 0.03 * l),
        "--no-chart",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (gh, gauge) = read_csv(&run.join("front_gauge.csv"));
    assert_eq!(gh, ["t", "front_m", "T", "Z"]);
    assert_eq!(gauge.len(), rows.len());
    assert!((gauge[0][1] - l).abs() < 0.5 * dp, "{}", gauge[0][1]);
    for (g, r) in gauge.iter().zip(&rows) {
        assert!(
            g[1] <= r[1] + dp,
            "t = {}: gauge {} ahead of {}",
            g[0],
            g[1],
            r[1]
        );
    }
    assert!(gauge.last().unwrap()[3] > 1.1);
    std::fs::remove_file(run.join("front.png")).unwrap();
    let o = Command::new("bash")
        .arg(repo().join("cases/charts.sh"))
        .arg(root.path())
        .arg(reference.parent().unwrap())
        .env("POST", env!("CARGO_BIN_EXE_post"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("1 charts, 0 failed"), "{}", stderr(&o));
    assert!(std::fs::metadata(run.join("front.png")).unwrap().len() > 1000);
}
