//! mps-gen from the command line (issue 4): boxes and spheres against
//! analytic counts, volumes and normals; the bad-STL corpus of tests/stl
//! (made by tests/stl/make_corpus.py) refused with exit code 2 and the
//! defect named, or repaired into the good box's particle set; a case's
//! tank against the fluid solver's own scene; the speed on a hull-sized
//! mesh. A test of the mps-gen package, so that it runs the binary that
//! `cargo test` has just built.

use mps_fem::case::Case;
use mps_fem::particle_set::{kind, ParticleSet};
use mps_fem::scene::Scene;
use mps_fem::stl::{self, Mesh};
use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_mps-gen")
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_owned()
}

fn corpus(name: &str) -> PathBuf {
    repo().join("tests/stl").join(name)
}

struct Out {
    code: i32,
    stdout: String,
    stderr: String,
}

fn run(args: &[&str]) -> Out {
    run_with(args, None)
}

fn run_with(args: &[&str], stdin: Option<&[u8]>) -> Out {
    let mut child = Command::new(bin())
        .args(args)
        .stdin(if stdin.is_some() {
            Stdio::piped()
        } else {
            Stdio::null()
        })
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run mps-gen");
    if let Some(bytes) = stdin {
        child.stdin.take().unwrap().write_all(bytes).unwrap();
    }
    let o = child.wait_with_output().unwrap();
    Out {
        code: o.status.code().unwrap_or(-1),
        stdout: String::from_utf8_lossy(&o.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
    }
}

/// Runs mps-gen on `stl` with `args` into `dir`, expects success, reads
/// the set back; returns it and the stderr summary.
fn gen(stl: &Path, args: &[&str], dir: &Path) -> (ParticleSet, String) {
    let out = dir.join("out.vtu");
    let mut all = vec![stl.to_str().unwrap()];
    all.extend_from_slice(args);
    all.extend_from_slice(&["-o", out.to_str().unwrap()]);
    let o = run(&all);
    assert_eq!(o.code, 0, "mps-gen {all:?} failed:\n{}", o.stderr);
    let set = ParticleSet::read_path(&out).unwrap();
    (set, o.stderr)
}

fn write_stl(mesh: &Mesh, path: &Path) {
    std::fs::write(path, stl::to_binary_stl(mesh)).unwrap();
}

fn d3(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// The smallest distance between two particles (a grid of cell dp).
fn min_spacing(set: &ParticleSet) -> f64 {
    let dp = set.dp;
    let cell = |p: [f64; 3]| p.map(|x| (x / dp).floor() as i64);
    let mut grid: HashMap<[i64; 3], Vec<usize>> = HashMap::new();
    for (i, p) in set.pos.iter().enumerate() {
        grid.entry(cell(*p)).or_default().push(i);
    }
    let mut best = f64::INFINITY;
    for (i, p) in set.pos.iter().enumerate() {
        let c = cell(*p);
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    if let Some(v) = grid.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) {
                        for &j in v {
                            if j != i {
                                best = best.min(d3(*p, set.pos[j]));
                            }
                        }
                    }
                }
            }
        }
    }
    best
}

/// The number after `key` in a line starting with it.
fn value_after(text: &str, key: &str) -> f64 {
    let line = text
        .lines()
        .find(|l| l.starts_with(key))
        .unwrap_or_else(|| panic!("no line {key:?} in\n{text}"));
    line[key.len()..]
        .split_whitespace()
        .next()
        .unwrap()
        .parse()
        .unwrap()
}

#[test]
fn box_counts_layers_normals_spacing_and_volume() {
    let dir = tempfile::tempdir().unwrap();
    let (lo, hi) = ([0.013, 0.021, -0.007], [1.013, 0.521, 0.293]);
    let path = dir.path().join("box.stl");
    write_stl(&stl::box_mesh(lo, hi), &path);
    // The file holds f32 coordinates.
    let lo = lo.map(|x| x as f32 as f64);
    let hi = hi.map(|x| x as f32 as f64);
    let dp = 0.02;
    let (set, summary) = gen(&path, &["--dp", "0.02", "--fill"], dir.path());

    // The lattice points strictly inside, their depth and layer.
    let mut expect = [0usize; 4];
    let mut inside = 0;
    let ks = |a: usize| {
        let k0 = (lo[a] / dp - 0.5).floor() as i64 - 1;
        let k1 = (hi[a] / dp - 0.5).ceil() as i64 + 1;
        k0..=k1
    };
    for k in ks(2) {
        for j in ks(1) {
            for i in ks(0) {
                let p = [
                    (i as f64 + 0.5) * dp,
                    (j as f64 + 0.5) * dp,
                    (k as f64 + 0.5) * dp,
                ];
                if (0..3).all(|a| p[a] > lo[a] && p[a] < hi[a]) {
                    inside += 1;
                    let depth = (0..3)
                        .map(|a| (p[a] - lo[a]).min(hi[a] - p[a]))
                        .fold(f64::INFINITY, f64::min);
                    let layer = (depth / dp).floor() as usize;
                    expect[match layer {
                        0 => 1,
                        1..=3 => 2,
                        _ => 3,
                    }] += 1;
                }
            }
        }
    }
    assert_eq!(set.count_by_kind(), expect, "counts by kind");
    assert_eq!(
        set.len(),
        inside,
        "the filled lattice is every point inside"
    );
    assert_eq!(inside, 50 * 25 * 15);
    assert!(
        summary.contains(&format!("filled lattice: {inside} points")),
        "{summary}"
    );

    // Normals are face normals; walls sit 0.5 dp below their face.
    let faces: [([f64; 3], usize, f64); 6] = [
        ([-1.0, 0.0, 0.0], 0, lo[0]),
        ([1.0, 0.0, 0.0], 0, hi[0]),
        ([0.0, -1.0, 0.0], 1, lo[1]),
        ([0.0, 1.0, 0.0], 1, hi[1]),
        ([0.0, 0.0, -1.0], 2, lo[2]),
        ([0.0, 0.0, 1.0], 2, hi[2]),
    ];
    let mut snapped = 0;
    for i in 0..set.len() {
        let (p, n, k) = (set.pos[i], set.normal[i], set.kind[i]);
        let f = faces
            .iter()
            .find(|f| f.0 == n)
            .unwrap_or_else(|| panic!("normal {n:?} at {p:?} is not a face normal"));
        let to_face = (p[f.1] - f.2).abs();
        let depth = (0..3)
            .map(|a| (p[a] - lo[a]).min(hi[a] - p[a]))
            .fold(f64::INFINITY, f64::min);
        if k == kind::WALL {
            if (to_face - 0.5 * dp).abs() < 1e-9 {
                snapped += 1;
            } else {
                assert!(to_face < dp, "wall at {p:?} is {to_face} from its face");
            }
        } else {
            // Dummies and the interior stay on the lattice, facing their
            // nearest face, in the layer of their depth.
            for a in 0..3 {
                let k = p[a] / dp - 0.5;
                assert!((k - k.round()).abs() < 1e-9, "{p:?} is off the lattice");
            }
            assert!(
                (to_face - depth).abs() < 1e-12,
                "{p:?}: normal {n:?} is not its nearest face's"
            );
            let layer = (depth / dp).floor() as usize;
            assert_eq!(
                k == kind::DUMMY,
                (1..=3).contains(&layer),
                "{p:?} depth {depth}"
            );
        }
    }
    let walls = set.count_by_kind()[1];
    assert!(
        snapped as f64 >= 0.95 * walls as f64,
        "{snapped} of {walls} walls snapped"
    );
    let gap = min_spacing(&set);
    assert!(gap >= 0.5 * dp, "minimum spacing {gap} < 0.5 dp");
    eprintln!(
        "box: {walls} walls, {snapped} snapped, minimum spacing {:.3} dp",
        gap / dp
    );

    // check: the volume, exact.
    let o = run(&["check", path.to_str().unwrap()]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    let v = value_after(&o.stdout, "volume:");
    let exact = (hi[0] - lo[0]) * (hi[1] - lo[1]) * (hi[2] - lo[2]);
    assert!(
        (v / exact - 1.0).abs() < 1e-12,
        "volume {v} against {exact}"
    );
    for line in [
        "closed: yes",
        "consistently oriented: yes",
        "open edges: 0",
        "triangles: 12",
        "verdict: ready",
    ] {
        assert!(o.stdout.contains(line), "{line:?} not in\n{}", o.stdout);
    }
}

#[test]
fn sphere_volume_and_radial_normals() {
    let dir = tempfile::tempdir().unwrap();
    let (c, r) = ([0.0101, -0.0203, 0.0307], 0.3);
    let mesh = stl::icosphere(c, r, 5);
    let path = dir.path().join("sphere.stl");
    write_stl(&mesh, &path);
    let dp: f64 = 0.01;
    let (set, _) = gen(&path, &["--dp", "0.01", "--fill"], dir.path());
    let read = stl::read_path(&path).unwrap().mesh;
    let volume = read.check().volume;
    let filled = set.len() as f64 * dp.powi(3);
    let err = filled / volume - 1.0;
    eprintln!("sphere: {} particles, filled {filled:.6} m^3 against the mesh's {volume:.6} m^3 ({:+.3} %)", set.len(), 100.0 * err);
    assert!(
        err.abs() < 0.01,
        "filled volume off by {:.3} %",
        100.0 * err
    );
    let mut worst = 0.0f64;
    for i in 0..set.len() {
        if set.kind[i] == kind::INTERIOR {
            continue;
        }
        let p = set.pos[i];
        let radial = [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
        let l = d3(p, c);
        let n = set.normal[i];
        let cos = (radial[0] * n[0] + radial[1] * n[1] + radial[2] * n[2]) / l;
        worst = worst.max(cos.clamp(-1.0, 1.0).acos().to_degrees());
    }
    eprintln!("sphere: largest angle between a normal and the radius {worst:.2} deg");
    assert!(worst < 3.0, "a normal is {worst} deg off the radius");
    assert!(min_spacing(&set) >= 0.5 * dp);
}

#[test]
fn binary_ascii_stdin_and_stdout_give_one_set() {
    let dir = tempfile::tempdir().unwrap();
    let good = corpus("good-box.stl");
    let args = ["--dp", "0.05", "--fill", "--origin", "0", "0.013", "0"];
    let (a, _) = gen(&good, &args, dir.path());
    let mut ascii_args = args.to_vec();
    ascii_args.push("--ascii");
    let (b, _) = gen(&good, &ascii_args, dir.path());
    assert_eq!(a, b, "--ascii reads back to the same set");
    let (c, _) = gen(&corpus("good-box-binary.stl"), &args, dir.path());
    assert_eq!(a, c, "ASCII and binary STL give the same set");
    let bytes = std::fs::read(corpus("good-box-binary.stl")).unwrap();
    let mut piped = vec!["-"];
    piped.extend_from_slice(&args);
    piped.extend_from_slice(&["-o", "-", "--quiet"]);
    let o = run_with(&piped, Some(&bytes));
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert!(o.stderr.is_empty(), "--quiet: {}", o.stderr);
    assert_eq!(
        ParticleSet::read_vtu(&o.stdout).unwrap(),
        a,
        "stdin to stdout"
    );
    assert_eq!(a.body, vec![0; a.len()]);
    let (d, _) = gen(&good, &["--dp", "0.05", "--body", "3"], dir.path());
    assert!(d.body.iter().all(|&b| b == 3));
}

/// Each bad file: exit code 2 and a message naming the file, the defect
/// and the fix.
#[test]
fn corpus_refusals_name_the_file_and_the_defect() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.vtu");
    let cases: &[(&str, &[&str], &[&str])] = &[
        (
            "truncated.stl",
            &[],
            &[
                "header says 12 triangles (684 bytes)",
                "354 bytes",
                "truncated",
            ],
        ),
        (
            "bad-number.stl",
            &[],
            &["bad number `0.2.5`", "facet 2", "line 9"],
        ),
        ("zero-triangles.stl", &[], &["no triangles"]),
        ("empty.stl", &[], &["empty file"]),
        ("nan.stl", &[], &["triangle 3", "NaN"]),
        (
            "lying-count.stl",
            &[],
            &["header says 4000000000 triangles", "684 bytes"],
        ),
        (
            "open-deck.stl",
            &[],
            &["open: 4 open edges", "z = 0.25", "--cap"],
        ),
        (
            "half-hull.stl",
            &[],
            &["open at the plane y = 0", "--mirror y"],
        ),
        ("half-open-deck.stl", &[], &["y = 0", "--mirror y", "--cap"]),
        (
            "flipped-normals.stl",
            &[],
            &["inverted", "-0.125", "--fix-normals"],
        ),
        (
            "mixed-orientation.stl",
            &[],
            &["not consistently oriented", "--fix-normals"],
        ),
        (
            "mixed-orientation.stl",
            &["--cap"],
            &["not consistently oriented", "--fix-normals"],
        ),
        ("good-box.stl", &["--mirror", "y"], &["both sides of y = 0"]),
        ("good-box.stl", &["--scale", "-1"], &["--scale -1"]),
        (
            "good-box.stl",
            &["--scale", "0.001"],
            &["no lattice point lies inside", "--dp"],
        ),
    ];
    for (file, extra, needles) in cases {
        let path = corpus(file);
        let mut args = vec![
            path.to_str().unwrap(),
            "--dp",
            "0.05",
            "-o",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let o = run(&args);
        assert_eq!(o.code, 2, "{file} {extra:?}: exit {}\n{}", o.code, o.stderr);
        assert!(
            o.stderr.contains(file),
            "{file}: the message does not name the file:\n{}",
            o.stderr
        );
        for n in *needles {
            assert!(
                o.stderr.contains(n),
                "{file} {extra:?}: {n:?} not in\n{}",
                o.stderr
            );
        }
        assert!(!o.stderr.contains("panicked"), "{}", o.stderr);
        assert!(!out.exists(), "{file}: wrote an output");
    }
    // Options that are wrong whatever the file.
    let good = corpus("good-box.stl");
    let g = good.to_str().unwrap();
    for (args, needle) in [
        (vec![g, "--dp", "0", "-o", "x.vtu"], "--dp 0"),
        (vec![g, "-o", "x.vtu"], "--dp DP"),
        (vec![g, "--dp", "0.05"], "-o OUT.vtu"),
        (
            vec![g, "--dp", "0.05", "--layers", "0", "-o", "x.vtu"],
            "--layers 0",
        ),
        (vec![g, "--dp", "1e-6", "-o", "x.vtu"], "lattice points"),
    ] {
        let o = run(&args);
        assert_eq!(o.code, 2, "{args:?}: {}", o.stderr);
        assert!(o.stderr.contains(needle), "{needle:?} not in {}", o.stderr);
    }
    // check reports where the hole is.
    let o = run(&["check", corpus("open-deck.stl").to_str().unwrap()]);
    assert_eq!(o.code, 2);
    for n in [
        "closed: no",
        "open edges: 4",
        "holes: 1",
        "largest hole: 4 edges, (0.000000, -0.250000, 0.250000) to (1.000000, 0.250000, 0.250000), centre (0.500000, 0.000000, 0.250000), in the plane z = 0.250000",
        "verdict: refused",
        "--cap",
    ] {
        assert!(o.stdout.contains(n), "{n:?} not in\n{}", o.stdout);
    }
    let o = run(&[
        "check",
        corpus("duplicates-degenerate.stl").to_str().unwrap(),
    ]);
    assert_eq!(o.code, 0, "{}", o.stdout);
    for n in [
        "degenerate triangles: 1 (1 with a repeated vertex",
        "duplicate triangles: 2 (1 facing the same way, 1 opposite pairs)",
        "verdict: ready",
    ] {
        assert!(o.stdout.contains(n), "{n:?} not in\n{}", o.stdout);
    }
    let o = run(&["check", corpus("box-mm.stl").to_str().unwrap()]);
    assert!(o.stdout.contains("use --scale 0.001"), "{}", o.stdout);
    let o = run(&["check", corpus("flipped-normals.stl").to_str().unwrap()]);
    assert!(
        o.stdout.contains("volume: -0.125 m^3 (negative: inverted"),
        "{}",
        o.stdout
    );
}

/// With the repair option, each defective file gives the good box's set.
#[test]
fn corpus_repairs_give_the_good_set() {
    let dir = tempfile::tempdir().unwrap();
    // An origin off the faces, so that wall particles are snapped.
    let args = [
        "--dp", "0.05", "--fill", "--layers", "2", "--origin", "0.011", "0.013", "0.007",
    ];
    let (good, _) = gen(&corpus("good-box.stl"), &args, dir.path());
    assert_eq!(good.count_by_kind()[0], 0);
    assert!(good.count_by_kind()[3] > 0);
    for (file, repair) in [
        ("open-deck.stl", vec!["--cap"]),
        ("half-hull.stl", vec!["--mirror", "y"]),
        ("half-open-deck.stl", vec!["--mirror", "y", "--cap"]),
        ("flipped-normals.stl", vec!["--fix-normals"]),
        ("mixed-orientation.stl", vec!["--fix-normals"]),
        ("duplicates-degenerate.stl", vec![]),
        ("box-mm.stl", vec!["--scale", "0.001"]),
    ] {
        let mut a = args.to_vec();
        a.extend(repair.iter());
        let (set, summary) = gen(&corpus(file), &a, dir.path());
        assert_eq!(set.count_by_kind(), good.count_by_kind(), "{file}");
        assert_eq!(set.kind, good.kind, "{file}");
        for i in 0..set.len() {
            assert!(
                d3(set.pos[i], good.pos[i]) < 1e-9,
                "{file}: particle {i} at {:?}, not {:?}",
                set.pos[i],
                good.pos[i]
            );
            assert!(
                d3(set.normal[i], good.normal[i]) < 1e-9,
                "{file}: normal {i}"
            );
        }
        if file == "duplicates-degenerate.stl" {
            for w in [
                "repeated vertex: dropped",
                "duplicate triangles",
                "opposite-facing",
            ] {
                assert!(summary.contains(w), "{w:?} not in {summary}");
            }
        }
    }
}

#[test]
fn tank_matches_the_fluid_solvers_scene() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["hydrostatic-2d.toml", "dam-break-3d.toml"] {
        let case_path = repo().join("cases").join(name);
        let out = dir.path().join("tank.vtu");
        let o = run(&[
            "tank",
            case_path.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ]);
        assert_eq!(o.code, 0, "{}", o.stderr);
        let set = ParticleSet::read_path(&out).unwrap();
        let case = Case::load(&case_path).unwrap();
        let (kinds, pos): (Vec<u8>, Vec<[f64; 3]>) = if case.simulation.dimension == 2 {
            let s = Scene::<2>::build(&case, &case_path).unwrap();
            let p = &s.particles;
            (
                p.kind.iter().map(|&k| k as u8).collect(),
                p.pos.iter().map(|x| [x[0], x[1], 0.0]).collect(),
            )
        } else {
            let s = Scene::<3>::build(&case, &case_path).unwrap();
            let p = &s.particles;
            (
                p.kind.iter().map(|&k| k as u8).collect(),
                p.pos.iter().map(|x| [x[0], x[1], x[2]]).collect(),
            )
        };
        let mut by_kind = [0usize; 4];
        kinds.iter().for_each(|&k| by_kind[k as usize] += 1);
        assert_eq!(set.count_by_kind(), by_kind, "{name}");
        assert_eq!(set.kind, kinds, "{name}");
        assert_eq!(set.pos, pos, "{name}");
        assert_eq!(set.dp, case.dp());
        eprintln!(
            "{name}: {:?} particles by kind (fluid, wall, dummy, interior)",
            by_kind
        );
        // Wall and dummy normals point into the tank's inner box.
        let t = case.tank();
        for i in 0..set.len() {
            let (p, n) = (set.pos[i], set.normal[i]);
            if set.kind[i] == kind::FLUID {
                assert_eq!(n, [0.0; 3]);
                continue;
            }
            let norm = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            assert!((norm - 1.0).abs() < 1e-12, "{name}: |n| = {norm} at {p:?}");
            for a in 0..case.simulation.dimension {
                if p[a] < t.min[a] {
                    assert!(n[a] > 0.0, "{name}: {p:?} below the tank's min faces {n:?}");
                }
            }
        }
    }
    let o = run(&[
        "tank",
        repo()
            .join("cases/hex-cantilever-3d.toml")
            .to_str()
            .unwrap(),
        "-o",
        "-",
    ]);
    assert_eq!(o.code, 2);
    assert!(o.stderr.contains("no tank"), "{}", o.stderr);
}

/// A closed, boxy hull of the paper's model size (3.05 x 0.55 x 0.29 m): a
/// superellipsoid |x/a|^8 + |y/b|^8 + |z/c|^8 = 1 triangulated from a cube
/// of n x n quads a face (12 n^2 triangles), keel at z = 0.
fn boxy_hull(n: usize) -> Mesh {
    let half = [3.05 / 2.0, 0.55 / 2.0, 0.29 / 2.0];
    let centre = [half[0], 0.0, half[2]];
    let mut vertices = Vec::new();
    let mut index: HashMap<[i64; 3], u32> = HashMap::new();
    let mut triangles = Vec::new();
    let m = 8.0;
    let mut vid = |g: [i64; 3], vertices: &mut Vec<[f64; 3]>| -> u32 {
        *index.entry(g).or_insert_with(|| {
            let u = g.map(|k| k as f64 / n as f64 * 2.0 - 1.0);
            let s: f64 = (0..3).map(|a| (u[a] / half[a]).abs().powf(m)).sum();
            let r = s.powf(-1.0 / m);
            vertices.push([
                centre[0] + r * u[0],
                centre[1] + r * u[1],
                centre[2] + r * u[2],
            ]);
            (vertices.len() - 1) as u32
        })
    };
    let n = n as i64;
    for axis in 0..3 {
        for side in [0, n] {
            let (b, c) = ((axis + 1) % 3, (axis + 2) % 3);
            for i in 0..n {
                for j in 0..n {
                    let at = |di: i64, dj: i64| {
                        let mut g = [0i64; 3];
                        g[axis] = side;
                        g[b] = i + di;
                        g[c] = j + dj;
                        g
                    };
                    let q = [at(0, 0), at(1, 0), at(1, 1), at(0, 1)];
                    let ids = q.map(|g| vid(g, &mut vertices));
                    // Outward: (b, c, axis) is right-handed.
                    if side == n {
                        triangles.push([ids[0], ids[1], ids[2]]);
                        triangles.push([ids[0], ids[2], ids[3]]);
                    } else {
                        triangles.push([ids[0], ids[2], ids[1]]);
                        triangles.push([ids[0], ids[3], ids[2]]);
                    }
                }
            }
        }
    }
    Mesh {
        vertices,
        triangles,
    }
}

#[test]
fn hull_sized_mesh_at_dp_001_takes_seconds() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = boxy_hull(90);
    let c = mesh.check();
    assert!(c.problem().is_none(), "{}", c.report());
    assert_eq!(c.triangles, 12 * 90 * 90);
    let path = dir.path().join("hull.stl");
    write_stl(&mesh, &path);
    for fill in [false, true] {
        let mut args = vec!["--dp", "0.01"];
        if fill {
            args.push("--fill");
        }
        let t = Instant::now();
        let (set, summary) = gen(&path, &args, dir.path());
        let secs = t.elapsed().as_secs_f64();
        let k = set.count_by_kind();
        eprintln!(
            "hull 3.05 x 0.55 x 0.29 m, {} triangles, dp = 0.01, fill = {fill}: {} wall + {} dummy + {} interior in {secs:.2} s\n{summary}",
            c.triangles, k[1], k[2], k[3]
        );
        assert!(k[1] > 40_000, "{k:?}");
        assert!(secs < 60.0, "{secs} s");
        let filled = value_after(
            &summary.replace("mps-gen: filled lattice:", "filled"),
            "filled",
        );
        assert!((filled * 1e-6 / c.volume - 1.0).abs() < 0.01, "{summary}");
        assert!(min_spacing(&set) >= 0.5 * 0.01);
    }
}

#[test]
fn lying_header_does_not_allocate() {
    // Under a 2 GiB address-space limit, allocating for the header's 4e9
    // triangles (200 GB) would abort; the count is checked first.
    if Command::new("bash").arg("-c").arg("true").status().is_err() {
        return;
    }
    let cmd = format!(
        "ulimit -v 2000000; exec '{}' '{}' --dp 0.05 -o /dev/null",
        bin(),
        corpus("lying-count.stl").display()
    );
    let o = Command::new("bash").arg("-c").arg(&cmd).output().unwrap();
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("header says 4000000000 triangles"));
}

#[test]
fn help_has_examples() {
    let o = run(&["--help"]);
    assert_eq!(o.code, 0);
    for n in [
        "Examples:",
        "mps-gen check",
        "--mirror",
        "--cap",
        "--fix-normals",
        "Exit codes",
    ] {
        assert!(o.stdout.contains(n), "{n:?} not in --help");
    }
}
