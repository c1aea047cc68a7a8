//! The whole pipeline of the KVLCC2 case, as a user runs it:
//! `cases/kvlcc2-solitary/run.sh --quick` (mps-gen on the STL, beam-props
//! on its particles, mps-fem on the case, post vtk) at dp = 0.1 for 0.1 s,
//! then every stage's output checked against the next stage's.

mod common;

use common::{read_csv, run_script, tool_binaries};
use mps_fem::particle_set::ParticleSet;
use std::path::Path;

/// A value of a `# ... key = value unit, ...` header line of a beam table.
fn header_value(text: &str, key: &str) -> f64 {
    text.lines()
        .filter(|l| l.starts_with('#'))
        .flat_map(|l| l.trim_start_matches('#').split(','))
        .find_map(|kv| {
            let (k, v) = kv.split_once('=')?;
            (k.trim() == key).then(|| v.split_whitespace().next()?.parse().ok())?
        })
        .unwrap_or_else(|| panic!("no `{key} = ` in the beam table's header"))
}

/// Checks that `text` is well-formed VTK XML: every element closed in
/// order, the root a VTKFile; returns the attributes' text of the tags
/// named `name`.
fn vtk_tags(text: &str, path: &Path, name: &str) -> Vec<String> {
    let mut stack: Vec<String> = Vec::new();
    let mut found = Vec::new();
    let mut rest = text;
    let mut root = None;
    while let Some(open) = rest.find('<') {
        let close = rest[open..]
            .find('>')
            .unwrap_or_else(|| panic!("{}: a tag is not closed", path.display()));
        let tag = &rest[open + 1..open + close];
        rest = &rest[open + close + 1..];
        if tag.starts_with('?') || tag.starts_with('!') {
            continue;
        }
        if let Some(end) = tag.strip_prefix('/') {
            let top = stack.pop();
            assert_eq!(
                top.as_deref(),
                Some(end.trim()),
                "{}: </{end}>",
                path.display()
            );
            continue;
        }
        let tname = tag.split_whitespace().next().unwrap().trim_end_matches('/');
        root.get_or_insert_with(|| tname.to_owned());
        if tname == name {
            found.push(tag.to_owned());
        }
        if !tag.ends_with('/') {
            stack.push(tname.to_owned());
        }
    }
    assert!(stack.is_empty(), "{}: unclosed {stack:?}", path.display());
    assert_eq!(root.as_deref(), Some("VTKFile"), "{}", path.display());
    found
}

fn attribute(tag: &str, key: &str) -> String {
    let start = tag
        .find(&format!("{key}=\""))
        .unwrap_or_else(|| panic!("no {key} in <{tag}>"))
        + key.len()
        + 2;
    tag[start..start + tag[start..].find('"').unwrap()].to_owned()
}

/// Every file a .pvd lists exists and is VTK XML with `points` points (when
/// given) whose first point array (Float64) has one value per point.
fn check_pvd(run: &Path, name: &str, frames: usize, points: Option<usize>) {
    let pvd = run.join(name);
    let text = std::fs::read_to_string(&pvd).unwrap_or_else(|e| panic!("{}: {e}", pvd.display()));
    let sets = vtk_tags(&text, &pvd, "DataSet");
    assert_eq!(sets.len(), frames, "{name}: one DataSet per frame");
    for set in sets {
        let file = run.join(attribute(&set, "file"));
        let bytes = std::fs::read(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        let vtu = mps_fem::vtk::read_vtu_arrays(&bytes)
            .unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        if let Some(p) = points {
            assert_eq!(vtu.points, p, "{}: points", file.display());
        }
        // The first point array is a Float64 scalar per point.
        let first = &vtu.arrays[0];
        assert_eq!(first.section, "PointData", "{}", file.display());
        assert!(
            matches!(first.values, mps_fem::vtk::Values::F64(_)) && first.components == 1,
            "{}: first array {}",
            file.display(),
            first.name
        );
        assert_eq!(
            first.values.len(),
            vtu.points,
            "{}: first array's length",
            file.display()
        );
    }
}

#[test]
fn run_sh_pipes_mps_gen_beam_props_mps_fem_and_post_consistently() {
    let bin = tool_binaries(env!("CARGO_BIN_EXE_mps-fem"));
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("kvlcc2");
    let mut args: Vec<&std::ffi::OsStr> = ["--quick", "--threads", "2", "--out"]
        .iter()
        .map(std::ffi::OsStr::new)
        .collect();
    args.push(out.as_os_str());
    let stdout = run_script("cases/kvlcc2-solitary/run.sh", &args, &bin);
    // The closing lines name the ParaView files.
    for pvd in ["fluid.pvd", "structure.pvd"] {
        assert!(stdout.contains(&format!(
            "ParaView file:  {}",
            out.join("run").join(pvd).display()
        )));
    }
    let run = out.join("run");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["status"], "finished");

    // mps-gen -> mps-fem: every wall and dummy particle of the set is one
    // of the ship's boundary particles.
    let set = ParticleSet::read_path(out.join("ship.vtu")).unwrap();
    assert_eq!(set.dp, 0.1);
    let [_, wall, dummy, _] = set.count_by_kind();
    let ship = summary["body_list"]
        .as_array()
        .unwrap()
        .iter()
        .find(|b| b["name"] == "ship")
        .expect("the ship in summary.json's body_list");
    assert!(wall > 0);
    assert_eq!(
        ship["wall"].as_u64().unwrap() as usize,
        wall,
        "wall particles"
    );
    assert_eq!(
        ship["dummy"].as_u64().unwrap() as usize,
        dummy,
        "dummy particles"
    );

    // beam-props -> mps-fem: 30 nodes at dp = 0.1 (floor(3.05 / dp)), the
    // density for the 0.2 m draft, and the body's mass the table's. The
    // beam's lumped masses integrate the nodal mass per length by the
    // trapezoid rule where beam-props sums its slices: measured 0.02 % (30
    // nodes) to 0.17 % (61 nodes) apart; 0.5 % allowed.
    let table_path = out.join("beam.csv");
    let table = std::fs::read_to_string(&table_path).unwrap();
    let (_, rows) = read_csv(&table_path);
    assert_eq!(rows.len(), 30, "beam nodes");
    assert_eq!(header_value(&table, "nodes"), 30.0);
    assert!((header_value(&table, "mass / displacement") - 1.0).abs() < 1e-6);
    let table_mass = header_value(&table, "total mass");
    // The hull's displacement at the design draft is 0.27 m^3 (hulls/README.md);
    // the dp = 0.025 lattice holds it within 1 % (+0.42 % measured).
    assert!(
        (table_mass / 270.0 - 1.0).abs() < 0.01,
        "table mass {table_mass}"
    );
    let mass = ship["mass_kg"].as_f64().unwrap();
    assert!(
        (mass / table_mass - 1.0).abs() < 0.005,
        "body {mass} vs table {table_mass} kg"
    );

    // mps-fem: 0.1 s at 0.05 s a frame: 3 frames of particles and structures,
    // the histories of the probes and nodes the case names.
    let frames = summary["frames"].as_u64().unwrap() as usize;
    assert_eq!(frames, 3);
    let listed = |prefix: &str| {
        std::fs::read_dir(run.join("frames"))
            .unwrap()
            .filter(|e| {
                e.as_ref()
                    .unwrap()
                    .file_name()
                    .to_string_lossy()
                    .starts_with(prefix)
            })
            .count()
    };
    assert_eq!(listed("frame_"), frames);
    assert_eq!(listed("structure_"), frames);
    let (probes, prow) = read_csv(&run.join("probes.csv"));
    for p in ["ahead_bottom", "bow", "mid", "stern"] {
        assert!(probes.iter().any(|h| h == p), "probes.csv column {p}");
    }
    assert!(prow.len() >= 20, "probes.csv rows: {}", prow.len());
    assert!(
        common::body_rows(&run, "ship").len() >= 20,
        "bodies.csv rows of the ship"
    );
    for n in ["bow", "mid", "stern"] {
        assert!(
            !common::node_rows(&run, "ship", n).is_empty(),
            "nodes.csv node {n}"
        );
    }

    // post: the .pvd files list every frame, each a readable VTU: the
    // bodies' boundary particles (piston and ship) in boundary.pvd, every
    // other particle in fluid.pvd, and the ship's nodes plus the piston's
    // cg vertex in structure.pvd.
    let total = summary["particles"]["total"].as_u64().unwrap() as usize;
    let boundary: usize = summary["body_list"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| (b["wall"].as_u64().unwrap() + b["dummy"].as_u64().unwrap()) as usize)
        .sum();
    assert!(boundary > 0 && boundary < total);
    check_pvd(&run, "fluid.pvd", frames, Some(total - boundary));
    check_pvd(&run, "boundary.pvd", frames, Some(boundary));
    check_pvd(&run, "structure.pvd", frames, Some(rows.len() + 1));
}

/// The ship of the main job in still water (issue 7: "before the wave
/// arrives it floats at its draft (within 2 %)"): `run.sh` at the default
/// dp = 0.05 to t = 2.0 s (the crest passes the bow at about 3.3 s; its
/// leading edge, 1 % of A, reaches the bow near 2.4 s). The draft is the
/// sinkage of the centre of mass: 0.56 m minus the mass-weighted mean z of
/// the beam's nodes (the axis sits 0.16 m above the keel, the still water
/// at 0.4 m), the lumped masses of the frames' `mass_per_length`. It is the
/// rigid-body heave, because the elastic modes are mass-orthogonal to the
/// rigid ones; the plain mean over the nodes and the end nodes' drafts are
/// printed too (the soft ends sag under the moment of the end pressures,
/// which act below the beam's axis: the bow and stern drafts reach +23 %
/// and +30 % by 1.6-1.8 s while the centre holds; cases/README.md).
/// Measured 2026-12-24 with `mps.free_surface = "ghost"`: the centre within
/// -1.31 .. +0.72 % to 2.4 s (plain mean up to +3.3 %); before the ghosts
/// (Eqs. 10-11) -2.6 % (plain mean -2.4 % at 0.6 s). Issue 7's 2 % is the
/// tolerance. About 3-6 minutes on 2 cores: `bash tests/run.sh --ignored`.
#[test]
#[ignore]
fn kvlcc2_floats_near_its_draft_in_still_water() {
    let bin = tool_binaries(env!("CARGO_BIN_EXE_mps-fem"));
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("kvlcc2");
    let mut args: Vec<&std::ffi::OsStr> = ["--end", "2.0", "--out"]
        .iter()
        .map(std::ffi::OsStr::new)
        .collect();
    args.push(out.as_os_str());
    run_script("cases/kvlcc2-solitary/run.sh", &args, &bin);
    let ships: Vec<(f64, mps_fem::frame::BodyFrame)> =
        mps_fem::frame::list_structures(&out.join("run"))
            .unwrap()
            .iter()
            .map(|(_, p)| {
                let f = mps_fem::frame::read_structures(p).unwrap();
                let ship = f.bodies.into_iter().find(|b| b.name == "ship").unwrap();
                (f.time, ship)
            })
            .collect();
    assert!(ships.len() >= 40, "{} structure frames", ships.len());
    // Lumped node masses as the beam's (half of each element's mean m L
    // to either node), from the undeformed frame.
    let (x0, m) = (&ships[0].1.points, &ships[0].1.mass_per_length);
    let mut mass = vec![0.0; x0.len()];
    for e in 0..x0.len() - 1 {
        let me = 0.5 * (m[e] + m[e + 1]) * (x0[e + 1][0] - x0[e][0]);
        mass[e] += 0.5 * me;
        mass[e + 1] += 0.5 * me;
    }
    let total: f64 = mass.iter().sum();
    let mut worst = 0.0f64;
    let mut worst_plain = 0.0f64;
    for (t, ship) in &ships {
        let z: Vec<f64> = ship.points.iter().map(|q| q[2]).collect();
        let cg = 0.56 - z.iter().zip(&mass).map(|(z, m)| z * m).sum::<f64>() / total;
        let plain = 0.56 - z.iter().sum::<f64>() / z.len() as f64;
        let err = cg / 0.2 - 1.0;
        println!(
            "t = {t:.2} s draft of the centre {cg:.4} m ({:+.2} %), plain mean {:+.2} %, bow {:.4} m, stern {:.4} m",
            100.0 * err,
            100.0 * (plain / 0.2 - 1.0),
            0.56 - z[0],
            0.56 - z[z.len() - 1]
        );
        worst = worst.max(err.abs());
        worst_plain = worst_plain.max((plain / 0.2 - 1.0).abs());
    }
    println!(
        "worst {:.2} % (issue 7: 2 %); plain mean over the nodes {:.2} %",
        100.0 * worst,
        100.0 * worst_plain
    );
    assert!(worst < 0.02, "draft off by {:.2} %", 100.0 * worst);
}
