#!/usr/bin/env python3
"""`post vtk` output read back with the real VTK library (issue 6).

    python tests/vtk_check.py --mps-fem target/release/mps-fem --post target/release/post
    options: --keep DIR (keep the runs there)

Makes three short runs with mps-fem: the elastic plate under water (2D beam,
cases/hydrostatic-plate.toml at dp 0.025 to 0.06 s), its 3D analogue (a solid
of hexahedra, cases/hydrostatic-plate-3d.toml to 0.01 s) and the floating box
(a rigid body, cases/floating-rest.toml to 0.02 s); converts each with
`post vtk` (default: raw appended binary) and the 2D one again with
`--encoding base64` and with `--ascii`, and reads every .pvd
and every file it names with vtkXMLUnstructuredGridReader, checking against
the frames, read here from the binary format documented at the top of
mps-fem/src/frame.rs, frames/structure_NNNNNN.json and
frames/boundary_map.json:

    each series' times = the frames' times; point counts (fluid + boundary =
    the frame's particles; structure = the bodies' nodes, cells: a line per
    beam element, a hexahedron per solid element, a vertex per rigid body);
    the point-array names; points, pressure, velocity, kind, id equal to the
    frame's (raw and base64: bit for bit; ASCII: to 1e-15 relative, Rust's shortest
    round-trip printing parsed back); body, group, element equal to the map;
    normal = A(euler angles) R(beam node rotation) n_body, unit length;
    displacement, von_mises, area, second_moment, mass_per_length,
    bending_moment, shear_force equal to the structure frame's.

Then `--fields pressure,displacement` writes only those arrays, and an unknown
field name exits 2 listing the valid ones. Exit code 0 when every check
passes, 1 when one fails, 2 on bad arguments. The last line is
'vtk: N passed, N failed'.
"""

import argparse
import json
import math
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET

import numpy as np

try:
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkIOXML import vtkXMLUnstructuredGridReader
except ImportError:  # pragma: no cover - the message is the point
    sys.stderr.write("vtk_check: the vtk package is missing: pip install -r tests/requirements.txt\n")
    sys.exit(2)

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)

FLUID = ["pressure", "velocity", "kind", "free_surface", "id"]
BOUNDARY = ["pressure", "velocity", "normal", "kind", "body", "group", "element", "id"]
STRUCTURE = ["von_mises", "displacement", "rotation", "body", "area", "second_moment",
             "mass_per_length", "bending_moment", "shear_force"]

passed = 0
failed = 0


def check(ok, what):
    global passed, failed
    if ok:
        passed += 1
    else:
        failed += 1
        print(f"FAIL: {what}")


def read_frame(path):
    """A particle frame (mps-fem/src/frame.rs, version 1), vectors padded to 3."""
    b = open(path, "rb").read()
    assert b[:8] == b"MPSFRAME", path
    version, dim = struct.unpack_from("<II", b, 8)
    assert version == 1, (path, version)
    step, time, n = struct.unpack_from("<QdQ", b, 16)
    at = 40

    def take(dtype, count):
        nonlocal at
        a = np.frombuffer(b, dtype=dtype, count=count, offset=at)
        at += a.nbytes
        return a

    ids = take("<u4", n)
    kind = take("u1", n)
    fs = take("u1", n)
    pos = np.zeros((n, 3))
    vel = np.zeros((n, 3))
    pos[:, :dim] = take("<f8", n * dim).reshape(n, dim)
    vel[:, :dim] = take("<f8", n * dim).reshape(n, dim)
    p = take("<f8", n)
    assert b[at:at + 8] == b"ENDFRAME", path
    return {"dim": dim, "time": time, "id": ids, "kind": kind, "free_surface": fs,
            "pos": pos, "vel": vel, "pressure": p}


def read_vtu(path):
    r = vtkXMLUnstructuredGridReader()
    r.SetFileName(path)
    r.Update()
    g = r.GetOutput()
    pd = g.GetPointData()
    arrays = {pd.GetArrayName(i): vtk_to_numpy(pd.GetArray(i)) for i in range(pd.GetNumberOfArrays())}
    pts = vtk_to_numpy(g.GetPoints().GetData()) if g.GetNumberOfPoints() else np.zeros((0, 3))
    types = [g.GetCellType(i) for i in range(g.GetNumberOfCells())]
    return g.GetNumberOfPoints(), pts, arrays, types


def read_pvd(path):
    root = ET.parse(path).getroot()
    return [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")]


def same(a, b, exact, what):
    a = np.asarray(a, dtype=float).reshape(-1)
    b = np.asarray(b, dtype=float).reshape(-1)
    if a.shape != b.shape:
        check(False, f"{what}: shape {a.shape} vs {b.shape}")
        return
    if exact:
        ok = np.array_equal(a, b)
    else:
        ok = np.allclose(a, b, rtol=1e-15, atol=1e-300)
    check(ok, f"{what}: max difference {np.max(np.abs(a - b)) if a.size else 0}")


def rotation(euler):
    """A = Rz(theta) Ry(beta) Rx(alpha) (mps-fem/src/rigid.rs)."""
    a, b, t = euler
    rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    rz = np.array([[math.cos(t), -math.sin(t), 0], [math.sin(t), math.cos(t), 0], [0, 0, 1]])
    return rz @ ry @ rx


def axis_angle(r):
    """The rotation of rotation vector r (Rodrigues)."""
    r = np.asarray(r, dtype=float)
    th = np.linalg.norm(r)
    if th == 0:
        return np.eye(3)
    k = r / th
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(th) * kx + (1 - math.cos(th)) * kx @ kx


def check_run(run, label, exact):
    frames = os.path.join(run, "frames")
    bmap_path = os.path.join(frames, "boundary_map.json")
    bmap = json.load(open(bmap_path)) if os.path.exists(bmap_path) else None
    owned = set(bmap["id"]) if bmap else set()
    fluid = read_pvd(os.path.join(run, "fluid.pvd"))
    nframes = len([f for f in os.listdir(frames) if f.startswith("frame_")])
    check(len(fluid) == nframes and nframes >= 2, f"{label}: fluid.pvd has {len(fluid)} of {nframes} frames")
    for t, name in fluid:
        k = int(name[-10:-4])
        f = read_frame(os.path.join(frames, f"frame_{k:06d}.bin"))
        check(abs(t - f["time"]) <= 1e-9 * max(f["time"], 1e-9), f"{label} {name}: time {t} vs {f['time']}")
        n, pts, arr, types = read_vtu(os.path.join(run, name))
        keep = np.array([i for i in range(len(f["id"])) if int(f["id"][i]) not in owned], dtype=int)
        check(n == len(keep), f"{label} {name}: {n} points, frame has {len(keep)} unowned")
        check(list(arr) == FLUID, f"{label} {name}: arrays {list(arr)}")
        check(set(types) == {1}, f"{label} {name}: cell types {set(types)}")
        if n != len(keep) or list(arr) != FLUID:
            continue
        same(arr["id"], f["id"][keep], True, f"{label} {name}: id")
        same(pts, f["pos"][keep], exact, f"{label} {name}: points")
        same(arr["pressure"], f["pressure"][keep], exact, f"{label} {name}: pressure")
        same(arr["velocity"], f["vel"][keep], exact, f"{label} {name}: velocity")
        same(arr["kind"], f["kind"][keep], True, f"{label} {name}: kind")
        same(arr["free_surface"], f["free_surface"][keep], True, f"{label} {name}: free_surface")
    if bmap:
        boundary = read_pvd(os.path.join(run, "boundary.pvd"))
        check(len(boundary) == nframes, f"{label}: boundary.pvd has {len(boundary)} of {nframes}")
        for t, name in boundary:
            k = int(name[-10:-4])
            f = read_frame(os.path.join(frames, f"frame_{k:06d}.bin"))
            s = json.load(open(os.path.join(frames, f"structure_{k:06d}.json")))
            n, pts, arr, types = read_vtu(os.path.join(run, name))
            ids = np.array(bmap["id"])
            check(n == len(ids), f"{label} {name}: {n} points, map has {len(ids)}")
            check(list(arr) == BOUNDARY, f"{label} {name}: arrays {list(arr)}")
            if n != len(ids) or list(arr) != BOUNDARY:
                continue
            same(arr["id"], ids, True, f"{label} {name}: id")
            same(pts, f["pos"][ids], exact, f"{label} {name}: points")
            same(arr["pressure"], f["pressure"][ids], exact, f"{label} {name}: pressure")
            same(arr["velocity"], f["vel"][ids], exact, f"{label} {name}: velocity")
            same(arr["kind"], f["kind"][ids], True, f"{label} {name}: kind")
            check(set(arr["kind"].tolist()) <= {1, 2}, f"{label} {name}: kinds {set(arr['kind'].tolist())}")
            for key in ["body", "group", "element"]:
                same(arr[key], bmap[key], True, f"{label} {name}: {key}")
            want = []
            for j in range(len(ids)):
                b = s["bodies"][bmap["body"][j]]
                r = rotation(b["euler_angles"])
                g = bmap["group"][j]
                if g >= 0:
                    r = r @ axis_angle(b["rotation"][g])
                want.append(r @ np.array(bmap["normal"][j]))
            # Rotations composed in another order: rounding, 1e-12.
            check(np.allclose(arr["normal"], np.array(want), rtol=0, atol=1e-12),
                  f"{label} {name}: normal off by {np.max(np.abs(arr['normal'] - np.array(want)))}")
            norms = np.linalg.norm(arr["normal"], axis=1)
            check(np.allclose(norms, 1.0, atol=1e-12), f"{label} {name}: |normal| in {norms.min()}..{norms.max()}")
    structure = read_pvd(os.path.join(run, "structure.pvd"))
    check(len(structure) == nframes, f"{label}: structure.pvd has {len(structure)} of {nframes}")
    for t, name in structure:
        k = int(name[-10:-4])
        s = json.load(open(os.path.join(frames, f"structure_{k:06d}.json")))
        check(abs(t - s["time"]) <= 1e-9 * max(s["time"], 1e-9), f"{label} {name}: time")
        n, pts, arr, types = read_vtu(os.path.join(run, name))
        bodies = s["bodies"]
        nodes = sum(len(b["points"]) for b in bodies)
        want_types = []
        for b in bodies:
            if not b["cells"]:
                want_types += [1] * len(b["points"])
            want_types += [12 if len(c) == 8 else 3 for c in b["cells"]]
        check(n == nodes, f"{label} {name}: {n} points, {nodes} nodes")
        check(types == want_types, f"{label} {name}: cell types {sorted(set(types))} vs {sorted(set(want_types))}")
        check(list(arr) == STRUCTURE, f"{label} {name}: arrays {list(arr)}")
        if n != nodes or list(arr) != STRUCTURE:
            continue

        def per_node(key, comps):
            out = []
            for b in bodies:
                v = b.get(key) or []
                for i in range(len(b["points"])):
                    out.append(v[i] if i < len(v) else ([0.0] * comps if comps > 1 else 0.0))
            return np.array(out, dtype=float)

        same(pts, np.array([p for b in bodies for p in b["points"]]), exact, f"{label} {name}: points")
        for key, comps in [("displacement", 3), ("rotation", 3), ("von_mises", 1), ("area", 1),
                           ("second_moment", 1), ("mass_per_length", 1), ("bending_moment", 3),
                           ("shear_force", 3)]:
            same(arr[key], per_node(key, comps), exact, f"{label} {name}: {key}")
        same(arr["body"], [k for k, b in enumerate(bodies) for _ in b["points"]], True, f"{label} {name}: body")
        kinds = {b["kind"] for b in bodies}
        if "beam" in kinds and k > 0:
            check(np.any(arr["bending_moment"] != 0) and np.all(arr["area"] > 0),
                  f"{label} {name}: a beam with section properties and a bending moment")
        if "solid" in kinds and k > 0:
            check(np.any(arr["von_mises"] > 0), f"{label} {name}: a loaded solid has stress")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mps-fem", required=True)
    ap.add_argument("--post", required=True)
    ap.add_argument("--keep")
    a = ap.parse_args()
    for exe in (a.mps_fem, a.post):
        if not os.access(exe, os.X_OK):
            sys.stderr.write(f"vtk_check: {exe}: not an executable; build with cargo build --release\n")
            return 2
    work = a.keep or tempfile.mkdtemp(prefix="vtk_check_")
    os.makedirs(work, exist_ok=True)
    runs = [
        ("plate-2d", "hydrostatic-plate.toml", ["--dp", "0.025", "--end", "0.06"]),
        ("plate-3d", "hydrostatic-plate-3d.toml", ["--end", "0.01"]),
        ("floating", "floating-rest.toml", ["--end", "0.02"]),
    ]
    try:
        for label, case, extra in runs:
            run = os.path.join(work, label)
            shutil.rmtree(run, ignore_errors=True)
            subprocess.run([a.mps_fem, "run", os.path.join(REPO, "cases", case), "--out", run, "--quiet"] + extra,
                           check=True)
            subprocess.run([a.post, "vtk", run, "--quiet"], check=True)
            check_run(run, label, exact=True)
        # The default is raw appended data, read natively by VTK.
        with open(os.path.join(work, "plate-2d", "vtk", "fluid_000000.vtu"), "rb") as f:
            head = f.read(4000)
        check(b'<AppendedData encoding="raw">' in head and b'format="appended"' in head,
              "plate-2d: the default .vtu holds raw appended data")
        # base64 (bit for bit) and ASCII: the same values inline.
        src = os.path.join(work, "plate-2d")
        for label, args, exact in [("base64", ["--encoding", "base64"], True), ("ascii", ["--ascii"], False)]:
            run = os.path.join(work, f"plate-2d-{label}")
            shutil.rmtree(run, ignore_errors=True)
            os.makedirs(run)
            shutil.copytree(os.path.join(src, "frames"), os.path.join(run, "frames"))
            subprocess.run([a.post, "vtk", run, "--quiet"] + args, check=True)
            with open(os.path.join(run, "vtk", "fluid_000000.vtu"), "rb") as f:
                head = f.read(4000)
            want = b'format="binary"' if label == "base64" else b'format="ascii"'
            check(want in head and b"AppendedData" not in head, f"plate-2d {label}: inline arrays")
            check_run(run, f"plate-2d {' '.join(args)}", exact=exact)
        # --fields: only the named arrays, in every series.
        subprocess.run([a.post, "vtk", run, "--fields", "pressure,displacement", "--quiet"], check=True)
        for series, want in [("fluid", ["pressure"]), ("boundary", ["pressure"]), ("structure", ["displacement"])]:
            for _, name in read_pvd(os.path.join(run, f"{series}.pvd")):
                names = list(read_vtu(os.path.join(run, name))[2])
                check(names == want, f"--fields: {name} has {names}")
        p = subprocess.run([a.post, "vtk", run, "--fields", "pressure,presure"], capture_output=True, text=True)
        check(p.returncode == 2 and "`presure`" in p.stderr and "bending_moment" in p.stderr,
              f"unknown field: exit {p.returncode}, {p.stderr.strip()}")
    finally:
        if not a.keep:
            shutil.rmtree(work, ignore_errors=True)
    print(f"vtk: {passed} passed, {failed} failed")
    return 0 if failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
