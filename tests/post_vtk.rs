//! `post vtk` on a coupled run (the elastic plate under water, a beam with
//! boundary particles): the three series hold what the frames hold, a run
//! folder cut off mid-write gives every whole frame and names the partial
//! one, and --from/--to/--every/--fields select what they say.

mod common;
use common::*;
use mps_fem::frame;
use mps_fem::run::Outcome;
use mps_fem::vtk::{self, Encoding, ExportOptions};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// One short run shared by the tests (each works on a copy): the plate at
/// dp 0.025 (2D, about 4300 particles) to 0.1 s, a frame every 0.02 s:
/// frames 0..=5 at t = 0, 0.02, ..., 0.1.
fn base_run() -> &'static Path {
    static RUN: OnceLock<tempfile::TempDir> = OnceLock::new();
    RUN.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let out = run_case(
            &repo().join("cases/hydrostatic-plate.toml"),
            dir.path(),
            |c| {
                c.simulation.dp = Some(0.025);
                c.simulation.end_time = 0.1;
                c.simulation.output_interval = 0.02;
            },
        );
        assert_eq!(out, Outcome::Finished);
        dir
    })
    .path()
}

/// A copy of the shared run in a new temporary folder.
fn copy_run() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    std::fs::create_dir_all(run.join("frames")).unwrap();
    for e in std::fs::read_dir(base_run().join("frames")).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), run.join("frames").join(e.file_name())).unwrap();
    }
    (dir, run)
}

/// A `.vtu` read back with the library's reader (any encoding).
fn read_vtu(path: &Path) -> vtk::Vtu {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    vtk::read_vtu_arrays(&bytes).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The values of the point array `name` (None if absent).
fn array(v: &vtk::Vtu, name: &str) -> Option<Vec<f64>> {
    v.point_f64(name)
}

/// The (time, file) entries of a `.pvd`.
fn entries(pvd: &Path) -> Vec<(f64, String)> {
    let text = std::fs::read_to_string(pvd).unwrap();
    text.lines()
        .filter(|l| l.contains("<DataSet"))
        .map(|l| {
            let attr = |a: &str| {
                let s = l.find(&format!("{a}=\"")).unwrap() + a.len() + 2;
                l[s..s + l[s..].find('"').unwrap()].to_string()
            };
            (attr("timestep").parse().unwrap(), attr("file"))
        })
        .collect()
}

fn encoded(encoding: Encoding) -> ExportOptions {
    ExportOptions {
        encoding,
        ..Default::default()
    }
}

/// The last particle frame cut in half (a run killed while writing it, on
/// a file system without atomic renames) and a temporary file of the next
/// frame left behind: every other frame is written whole and equals its
/// frame; the partial and the temporary file are named as skipped.
#[test]
fn a_run_cut_off_mid_write_gives_every_whole_frame_and_names_the_partial_one() {
    let (_dir, run) = copy_run();
    let last = run.join("frames").join(frame::file_name(5));
    let bytes = std::fs::read(&last).unwrap();
    std::fs::write(&last, &bytes[..bytes.len() / 2]).unwrap();
    let tmp = run.join("frames/.frame_000006.bin.tmp");
    std::fs::write(&tmp, &bytes[..100]).unwrap();
    let rep = vtk::export(&run, &ExportOptions::default()).unwrap();
    let named = |p: &Path, what: &str| {
        rep.skipped
            .iter()
            .any(|(q, why)| q == p && why.contains(what))
    };
    assert!(named(&last, "truncated"), "{:?}", rep.skipped);
    assert!(named(&tmp, "being written"), "{:?}", rep.skipped);
    assert_eq!(rep.skipped.len(), 2, "{:?}", rep.skipped);
    let fluid = entries(&run.join("fluid.pvd"));
    let boundary = entries(&run.join("boundary.pvd"));
    let structure = entries(&run.join("structure.pvd"));
    assert_eq!(fluid.len(), 5, "frames 0..=4 whole");
    assert_eq!(boundary.len(), 5);
    assert_eq!(structure.len(), 6, "the structure frame 5 is whole");
    let map = frame::read_boundary_map(&run).unwrap().unwrap();
    let mut owned = std::collections::HashSet::new();
    owned.extend(map.id.iter().copied());
    for k in 0..5u64 {
        let f = frame::read(&run.join("frames").join(frame::file_name(k))).unwrap();
        // Times as the .pvd prints them (%.9e).
        assert!((fluid[k as usize].0 - f.time).abs() <= 1e-9 * f.time.max(1e-9));
        let vtu = read_vtu(&run.join(&fluid[k as usize].1));
        let ids = array(&vtu, "id").unwrap();
        let p = array(&vtu, "pressure").unwrap();
        assert_eq!(
            ids.len(),
            f.id.len() - owned.len(),
            "frame {k}: fluid and tank"
        );
        for (j, &id) in ids.iter().enumerate() {
            assert!(!owned.contains(&(id as u32)));
            // Raw bytes: the same f64 back, bit for bit.
            assert_eq!(
                p[j].to_bits(),
                f.pressure[id as usize].to_bits(),
                "frame {k} particle {id}"
            );
        }
        let vtu = read_vtu(&run.join(&boundary[k as usize].1));
        let ids = array(&vtu, "id").unwrap();
        let p = array(&vtu, "pressure").unwrap();
        let group = array(&vtu, "group").unwrap();
        let element = array(&vtu, "element").unwrap();
        assert_eq!(ids.len(), map.id.len());
        for j in 0..ids.len() {
            assert_eq!(p[j], f.pressure[ids[j] as usize]);
            assert_eq!(group[j], map.group[j] as f64);
            assert!((0.0..=20.0).contains(&group[j]), "a beam of 21 nodes");
            assert_eq!(element[j], -1.0, "not a solid");
        }
    }
    // The structure: the beam's 21 nodes, 20 lines, section properties
    // and resultants as the frame has them.
    let s =
        frame::read_structures(&run.join("frames").join(frame::structure_file_name(5))).unwrap();
    let b = &s.bodies[0];
    let vtu = read_vtu(&run.join(&structure[5].1));
    assert_eq!((vtu.points, vtu.cells), (21, 20));
    assert_eq!(array(&vtu, "area").unwrap(), b.area);
    assert!(b.area.iter().all(|&a| a == 0.05), "the case's area");
    let m = array(&vtu, "bending_moment").unwrap();
    assert_eq!(m.len(), 63);
    assert!(m.iter().any(|&x| x != 0.0), "a loaded plate bends");
    for i in 0..21 {
        assert_eq!(m[3 * i + 2], b.bending_moment[i][2]);
    }
}

/// --from/--to keep the frames in the window, --every every N-th of
/// those, --fields only the named point arrays (in every series), and an
/// unknown name is refused with the valid ones listed.
#[test]
fn from_to_every_and_fields_select_what_they_say() {
    let (_dir, run) = copy_run();
    let opts = ExportOptions {
        from: Some(0.03),
        to: Some(0.09),
        every: 2,
        fields: Some(vtk::parse_fields("pressure,displacement").unwrap()),
        ..Default::default()
    };
    let rep = vtk::export(&run, &opts).unwrap();
    assert!(rep.skipped.is_empty(), "{:?}", rep.skipped);
    // In the window: frames 2, 3, 4 (t = 0.04, 0.06, 0.08); every 2nd: 2, 4.
    for series in ["fluid", "boundary", "structure"] {
        let e = entries(&run.join(format!("{series}.pvd")));
        let files: Vec<&str> = e.iter().map(|x| x.1.as_str()).collect();
        assert_eq!(
            files,
            [
                format!("vtk/{series}_000002.vtu"),
                format!("vtk/{series}_000004.vtu")
            ]
        );
        // Times 0.04 and 0.08 s to the dt of 1e-3 s the case steps with.
        assert!(
            (e[0].0 - 0.04).abs() < 1e-3 && (e[1].0 - 0.08).abs() < 1e-3,
            "{e:?}"
        );
        let vtu = read_vtu(&run.join(&e[0].1));
        let names = vtu.point_names();
        let want: &[&str] = if series == "structure" {
            &["displacement"]
        } else {
            &["pressure"]
        };
        assert_eq!(names, want, "{series}");
    }
    assert!(!run.join("vtk/fluid_000003.vtu").exists());
    let err = vtk::parse_fields("pressure,presure").unwrap_err();
    assert!(
        err.contains("`presure`") && err.contains("velocity") && err.contains("bending_moment"),
        "{err}"
    );
}

/// Both series of particles hold each particle once: fluid.pvd's and
/// boundary.pvd's point counts add up to the frame's, and a run without
/// bodies has no boundary or structure series.
#[test]
fn fluid_and_boundary_split_the_particles_and_a_run_without_bodies_has_fluid_only() {
    let (_dir, run) = copy_run();
    let rep = vtk::export(&run, &ExportOptions::default()).unwrap();
    assert_eq!(rep.pvds.len(), 3);
    assert!(rep.pvds.iter().all(|(_, n)| *n == 6), "{:?}", rep.pvds);
    let f = frame::read(&run.join("frames").join(frame::file_name(3))).unwrap();
    let count = |name: &str| -> usize { read_vtu(&run.join("vtk").join(name)).points };
    assert_eq!(
        count("fluid_000003.vtu") + count("boundary_000003.vtu"),
        f.id.len()
    );
    assert!(rep.bytes > 0 && rep.files == 18);
    std::fs::remove_file(frame::boundary_map_path(&run)).unwrap();
    for k in 0..6 {
        std::fs::remove_file(run.join("frames").join(frame::structure_file_name(k))).unwrap();
    }
    for s in ["fluid", "boundary", "structure"] {
        std::fs::remove_file(run.join(format!("{s}.pvd"))).unwrap();
    }
    let rep = vtk::export(&run, &ExportOptions::default()).unwrap();
    assert_eq!(rep.pvds.len(), 1);
    assert!(run.join("fluid.pvd").exists() && !run.join("boundary.pvd").exists());
    assert_eq!(count("fluid_000003.vtu"), f.id.len());
}

/// A structure frame written before the beam fields existed (no `area`,
/// `second_moment`, `mass_per_length`, `bending_moment`, `shear_force`)
/// still reads and converts: those arrays are 0, the rest as before.
#[test]
fn a_structure_frame_without_the_beam_fields_still_converts() {
    let (_dir, run) = copy_run();
    let path = run.join("frames").join(frame::structure_file_name(3));
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    for b in v["bodies"].as_array_mut().unwrap() {
        for key in [
            "area",
            "second_moment",
            "mass_per_length",
            "bending_moment",
            "shear_force",
        ] {
            assert!(b.as_object_mut().unwrap().remove(key).is_some(), "{key}");
        }
    }
    std::fs::write(&path, v.to_string()).unwrap();
    let s = frame::read_structures(&path).unwrap();
    assert!(s.bodies[0].area.is_empty() && s.bodies[0].bending_moment.is_empty());
    let rep = vtk::export(&run, &encoded(Encoding::Base64)).unwrap();
    assert!(rep.skipped.is_empty(), "{:?}", rep.skipped);
    let vtu = read_vtu(&run.join("vtk/structure_000003.vtu"));
    assert!(array(&vtu, "area").unwrap().iter().all(|&a| a == 0.0));
    let d = array(&vtu, "displacement").unwrap();
    let want: Vec<f64> = s.bodies[0].displacement.iter().flatten().copied().collect();
    assert_eq!(d, want);
}

/// The default encoding is raw appended data (`format="appended"` with
/// offsets into one `<AppendedData encoding="raw">`); base64 and ASCII
/// hold the same arrays (ASCII: Rust's shortest round-trip printing, the
/// same f64s back); raw values are the frame's bit for bit; raw is about
/// 3/4 the size of base64; a raw file cut short is refused by the reader
/// naming the array it cuts.
#[test]
fn raw_base64_and_ascii_hold_the_same_arrays() {
    let (_dir, run) = copy_run();
    let names = [
        "fluid_000003.vtu",
        "boundary_000003.vtu",
        "structure_000003.vtu",
    ];
    let mut got = Vec::new();
    for enc in [Encoding::Raw, Encoding::Base64, Encoding::Ascii] {
        let rep = vtk::export(&run, &encoded(enc)).unwrap();
        assert!(rep.skipped.is_empty(), "{:?}", rep.skipped);
        got.push(names.map(|n| std::fs::read(run.join("vtk").join(n)).unwrap()));
    }
    let raw = &got[0][0];
    let head = String::from_utf8_lossy(&raw[..2000]);
    assert!(
        head.contains("<AppendedData encoding=\"raw\">")
            && head.contains("format=\"appended\" offset=\"0\"/>")
            && !head.contains("format=\"binary\""),
        "{head}"
    );
    for k in 0..3 {
        let a: Vec<vtk::Vtu> = got
            .iter()
            .map(|g| vtk::read_vtu_arrays(&g[k]).unwrap())
            .collect();
        assert!(a[0].arrays.len() >= 8, "{}", names[k]);
        assert_eq!(a[0], a[1], "{}: raw vs base64", names[k]);
        assert_eq!(a[0], a[2], "{}: raw vs ascii", names[k]);
    }
    // 8 bytes of Float64 become 10.7 characters of base64.
    assert!(
        (raw.len() as f64) < 0.8 * got[1][0].len() as f64,
        "{} vs {}",
        raw.len(),
        got[1][0].len()
    );
    let f = frame::read(&run.join("frames").join(frame::file_name(3))).unwrap();
    let v = vtk::read_vtu_arrays(raw).unwrap();
    let ids = v.point_f64("id").unwrap();
    let pts = v.get("Points", "Points").unwrap().values.to_f64();
    let vel = v.point_f64("velocity").unwrap();
    assert_eq!(pts.len(), 3 * ids.len());
    for (j, &id) in ids.iter().enumerate() {
        for a in 0..3 {
            assert_eq!(pts[3 * j + a].to_bits(), f.pos[id as usize][a].to_bits());
            assert_eq!(vel[3 * j + a].to_bits(), f.vel[id as usize][a].to_bits());
        }
    }
    let err = vtk::read_vtu_arrays(&raw[..raw.len() - 100]).unwrap_err();
    assert!(err.contains("types") && err.contains("truncated"), "{err}");
}
