#!/usr/bin/env python3
"""Checks of the hulls in hulls/ and of mps-gen / beam-props on them (issue 4).

    python tests/hulls_check.py                       # the hull checks only
    python tests/hulls_check.py --mps-gen target/release/mps-gen \\
                                --beam-props target/release/beam-props
    python tests/hulls_check.py --self-test           # the checks' own machinery, on fakes
    options: --dp 0.025 (counts), --dp-beam 0.01 (section areas), --keep DIR, --hulls DIR

Needs the packages of tests/requirements.txt (trimesh, numpy, rtree, scipy,
shapely, networkx, mapbox-earcut). Exit code 0 when every check passes, 1
when one fails (each failure says what, by how much, and the tolerance), 2 on
bad arguments. The last line is 'hulls: N passed, N failed'.

Tool checks (only with --mps-gen and --beam-props). For each hull, with
O = the bounding-box minimum minus 4 dp rounded down to a multiple of dp
(moved by dp/4 on an axis where a lattice plane would fall on a flat face),
so that the lattice is O + (k + 1/2) dp:

    mps-gen HULL --dp 0.025 --fill -o OUT.vtu --ascii --origin OX OY OZ
        (a) particle count (all kinds) = trimesh contains count on that
            lattice within 0.5 %
    beam-props OUT.vtu --nodes 30 -o beam.csv --density 945 --kinds all
        areas at dp 0.025 reported only (lattice resolution, see check_tools)
    mps-gen HULL --dp 0.01 --fill -o OUT2.vtu --ascii --origin ...
    beam-props OUT2.vtu --nodes 30 -o beam2.csv --density 945 --kinds all
        (b) 30 rows, mass_per_length = 945 area, and area = trimesh
            cross-section at the row's x within 3 % for x in the inner 80 %

OUT.vtu is read here: VTK XML UnstructuredGrid with Points, point array
`kind` (UInt8: 1 wall, 2 dummy, 3 interior) and FieldData `dp`, arrays ascii
or inline base64 (appended and compressed data are refused). beam.csv: `#`
comment lines, then a header naming x,area,mass_per_length,second_moment,
centroid_z (or no header and those columns in that order), one row a node.
"""

import argparse
import base64
import math
import os
import shutil
import re
import subprocess
import sys
import tempfile
import textwrap
import warnings
import xml.etree.ElementTree as ET

import numpy as np

try:
    import trimesh
except ImportError:  # pragma: no cover - the message is the point
    sys.stderr.write("hulls_check: trimesh is missing: pip install -r tests/requirements.txt\n")
    sys.exit(2)

warnings.filterwarnings("ignore", category=DeprecationWarning)

HERE = os.path.dirname(os.path.abspath(__file__))
HULLS = os.path.join(os.path.dirname(HERE), "hulls")

# ---------------------------------------------------------------- targets
# Table 3 of Zhang, Zhao & Wan (2022), ship model at 1:105 (also issue 4).
KV = {"L": 3.05, "B": 0.55, "D": 0.29, "T": 0.2, "disp": 0.27}
# Wigley: the paper has none; classic L/B = 10, L/T = 16 (hulls/make_hulls.py).
WG = {"L": 3.0, "B": 0.3, "T": 0.1875}
BOX = (1.0, 0.5, 0.3)

TOL_KV_DISP = 0.02     # issue 4: displacement at the 0.2 m draft within 2 % of 0.27 m^3
TOL_KV_DIM = 0.01      # brief: L, B, D within 1 % of Table 3
TOL_WG_DISP = 0.01     # brief: Wigley displacement within 1 % of (4/9) L B T
TOL_COUNT = 0.005      # issue 4: filled-lattice count = trimesh contains count within 0.5 %
TOL_AREA = 0.03        # issue 4: section areas within 3 % away from the ends ...
TOL_WALL_FORCE = 0.01  # wall areas: hydrostatic force within 1 % of rho g V (Archimedes; mps-fem's voxel test)
END_MARGIN = 0.10      # ... here: leaving out the first and last 10 % of the length
DENSITY = 945.0        # paper, Section 4.2.1: density of the ship model, kg/m^3
NODES = 30


class Report:
    def __init__(self, label=""):
        self.passed = 0
        self.failed = []
        self.label = label

    def check(self, ok, what, detail=""):
        tag = "ok  " if ok else "FAIL"
        print(f"  {self.label}{tag} {what}" + (f": {detail}" if detail else ""), flush=True)
        if ok:
            self.passed += 1
        else:
            self.failed.append(what + (f": {detail}" if detail else ""))
        return ok

    def info(self, text):
        print(f"       {text}", flush=True)


# ================================================================ geometry
def load_hull(path):
    """The STL as trimesh reads it (vertices merged), plus a raw size check."""
    with open(path, "rb") as fh:
        data = fh.read()
    if len(data) >= 84 and not data[:5].lower().startswith(b"solid"):
        n = int(np.frombuffer(data[80:84], "<u4")[0])
        if 84 + 50 * n != len(data):
            raise ValueError(f"{path}: binary STL says {n} triangles but has {len(data)} bytes")
    mesh = trimesh.load(path, file_type="stl", force="mesh", process=True)
    return mesh


def clipped_volume(mesh, h):
    """Exact volume of the closed outward mesh below z = h.

    Divergence theorem with F = (0, 0, z - h), which vanishes on the cut,
    summed over the triangle pieces below the plane: no cap needed."""
    tri = np.asarray(mesh.triangles, dtype=np.float64)
    below = tri[:, :, 2] < h
    nb = below.sum(1)
    pieces = [tri[nb == 3]]
    for case in (1, 2):
        sel, bl = tri[nb == case], below[nb == case]
        if not len(sel):
            continue
        k = np.argmax(bl if case == 1 else ~bl, axis=1)
        t = np.take_along_axis(sel, ((k[:, None] + np.arange(3)) % 3)[:, :, None], axis=1)
        a, b, c = t[:, 0], t[:, 1], t[:, 2]
        p = a + ((h - a[:, 2]) / (b[:, 2] - a[:, 2]))[:, None] * (b - a)
        q = a + ((h - a[:, 2]) / (c[:, 2] - a[:, 2]))[:, None] * (c - a)
        pieces += [np.stack([a, p, q], 1)] if case == 1 else [np.stack([p, b, c], 1), np.stack([p, c, q], 1)]
    t = np.concatenate(pieces)
    a_xy = 0.5 * np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])[:, 2]
    return float((a_xy * (t[:, :, 2].mean(1) - h)).sum())


def trimesh_volume_below(mesh, h):
    """The same with trimesh: slice below z = h and cap the cut."""
    part = trimesh.intersections.slice_mesh_plane(mesh, plane_normal=[0, 0, -1],
                                                  plane_origin=[0, 0, h], cap=True)
    return float(part.volume), bool(part.is_watertight)


def section_area(mesh, x):
    """Area of the cross-section x = const (trimesh section -> planar polygons)."""
    s = mesh.section(plane_origin=[x, 0.0, 0.0], plane_normal=[1.0, 0.0, 0.0])
    if s is None:
        return 0.0, 0, True
    planar, _ = s.to_2D()
    polys = planar.polygons_full
    return float(planar.area), len(polys), all(p.is_valid for p in polys)


# ================================================================ hull checks
def check_common(rep, name, mesh):
    rep.check(mesh.is_watertight, f"{name}: watertight (every edge shared by exactly two faces)")
    rep.check(mesh.is_winding_consistent, f"{name}: winding consistent")
    vol = float(mesh.volume)
    rep.check(vol > 0, f"{name}: positive volume (outward normals)", f"{vol:.6f} m^3")
    amin = float(mesh.area_faces.min())
    # degenerate faces: none, with area above 1e-10 m^2 (a 10 micron sliver at 1 cm)
    rep.check(amin > 1e-10, f"{name}: no degenerate triangles", f"smallest {amin:.3g} m^2")
    ext = mesh.bounds[1] - mesh.bounds[0]
    rep.info(f"{len(mesh.faces)} triangles, bbox {mesh.bounds[0].round(6).tolist()} .. "
             f"{mesh.bounds[1].round(6).tolist()}, L B H = {ext[0]:.4f} {ext[1]:.4f} {ext[2]:.4f} m, "
             f"volume {vol:.6f} m^3, surface {mesh.area:.4f} m^2")
    return vol


def check_sections_simple(rep, name, mesh, n=60):
    """Self-intersection smoke test: each cross-section is one valid polygon."""
    x0, x1 = mesh.bounds[0][0], mesh.bounds[1][0]
    bad = []
    for x in np.linspace(x0, x1, n + 2)[1:-1]:
        _, npoly, valid = section_area(mesh, x)
        if npoly != 1 or not valid:
            bad.append((round(float(x), 4), npoly, valid))
    rep.check(not bad, f"{name}: {n} cross-sections each one simple polygon (no self-intersection)",
              f"bad at {bad[:5]}" if bad else "")


def rel(a, b):
    return (a - b) / b


def check_hulls(rep, hulls_dir):
    meshes = {}
    print("kvlcc2-like", flush=True)
    m = load_hull(os.path.join(hulls_dir, "kvlcc2-like.stl"))
    meshes["kvlcc2-like"] = m
    check_common(rep, "kvlcc2-like", m)
    ext = m.bounds[1] - m.bounds[0]
    for key, val in (("L", ext[0]), ("B", ext[1]), ("D", ext[2])):
        rep.check(abs(rel(val, KV[key])) <= TOL_KV_DIM, f"kvlcc2-like: {key} within 1 % of Table 3",
                  f"{val:.4f} m vs {KV[key]} m ({100 * rel(val, KV[key]):+.3f} %)")
    rep.check(abs(m.bounds[0][2]) < 1e-9, "kvlcc2-like: keel at z = 0", f"z_min = {m.bounds[0][2]:.3g}")
    disp = clipped_volume(m, KV["T"])
    tv, tw = trimesh_volume_below(m, KV["T"])
    rep.check(abs(rel(disp, KV["disp"])) <= TOL_KV_DISP, "kvlcc2-like: displacement at 0.2 m within 2 % of 0.27 m^3",
              f"{disp:.6f} m^3 ({100 * rel(disp, KV['disp']):+.4f} %)")
    # two computations of the same polyhedron: agree to round-off (1e-6 relative)
    rep.check(tw and abs(rel(tv, disp)) < 1e-6, "kvlcc2-like: trimesh slice_mesh_plane(cap=True) agrees",
              f"{tv:.6f} m^3, capped part watertight: {tw}")
    cb = disp / (ext[0] * ext[1] * KV["T"])
    a_mid, _, _ = section_area(trimesh.intersections.slice_mesh_plane(
        m, plane_normal=[0, 0, -1], plane_origin=[0, 0, KV["T"]], cap=True), KV["L"] / 2)
    rep.info(f"Cb = {cb:.4f} (on L = {ext[0]:.3f}, B = {ext[1]:.3f}, T = 0.2), "
             f"Cm = {a_mid / (ext[1] * KV['T']):.4f}, paper/SIMMAN Cb 0.8098 (Table 3 rounded numbers give 0.8048)")
    check_sections_simple(rep, "kvlcc2-like", m)

    print("wigley", flush=True)
    m = load_hull(os.path.join(hulls_dir, "wigley.stl"))
    meshes["wigley"] = m
    check_common(rep, "wigley", m)
    ext = m.bounds[1] - m.bounds[0]
    for key, val in (("L", ext[0]), ("B", ext[1]), ("T", -m.bounds[0][2])):
        rep.check(abs(rel(val, WG[key])) <= TOL_KV_DIM, f"wigley: {key} within 1 %",
                  f"{val:.4f} m vs {WG[key]} m")
    exact = 4.0 / 9.0 * WG["L"] * WG["B"] * WG["T"]
    disp = clipped_volume(m, 0.0)
    tv, tw = trimesh_volume_below(m, 0.0)
    rep.check(abs(rel(disp, exact)) <= TOL_WG_DISP, "wigley: displacement below z = 0 within 1 % of (4/9) L B T",
              f"{disp:.6f} vs {exact:.6f} m^3 ({100 * rel(disp, exact):+.4f} %)")
    rep.check(tw and abs(rel(tv, disp)) < 1e-6, "wigley: trimesh slice_mesh_plane(cap=True) agrees", f"{tv:.6f} m^3")
    rep.info(f"Cb = {disp / (ext[0] * ext[1] * WG['T']):.4f} (analytic 4/9 = 0.4444)")
    check_sections_simple(rep, "wigley", m)

    print("box", flush=True)
    m = load_hull(os.path.join(hulls_dir, "box.stl"))
    meshes["box"] = m
    vol = check_common(rep, "box", m)
    rep.check(len(m.faces) == 12, "box: 12 triangles", str(len(m.faces)))
    # STL stores float32: 0.3 is stored as 0.30000001192..., so the stored box
    # holds 0.15 + 6e-9 m^3. Exact to 1e-12 against the stored extents (the
    # volume integral is exact), and to 1e-8 against the nominal 0.15.
    ext = m.bounds[1] - m.bounds[0]
    stored = float(np.prod(ext))
    rep.check(abs(vol - stored) <= 1e-12, "box: volume = product of its stored edges (1e-12)",
              f"{vol:.15f} vs {stored:.15f}")
    nominal = float(np.prod(BOX))
    rep.check(abs(vol - nominal) <= 1e-8, "box: volume = 1.0 x 0.5 x 0.3 within float32 rounding (1e-8)",
              f"{vol:.12f} vs {nominal} (diff {vol - nominal:.2e})")
    return meshes


# ================================================================ VTU reading
VTK_TYPES = {"Int8": "i1", "UInt8": "u1", "Int16": "i2", "UInt16": "u2", "Int32": "i4",
             "UInt32": "u4", "Int64": "i8", "UInt64": "u8", "Float32": "f4", "Float64": "f8"}


class VtuError(ValueError):
    pass


def _decode_array(el, where, endian, header_type):
    typ = el.get("type")
    if typ not in VTK_TYPES:
        raise VtuError(f"{where}: DataArray type {typ!r} not one of {sorted(VTK_TYPES)}")
    dt = np.dtype(endian + VTK_TYPES[typ])
    fmt = el.get("format", "ascii")
    text = (el.text or "").strip()
    if fmt == "ascii":
        try:
            return np.array(text.split(), dtype=np.float64).astype(dt) if dt.kind != "f" \
                else np.array(text.split(), dtype=dt)
        except ValueError as e:
            raise VtuError(f"{where}: bad ascii number ({e})") from None
    if fmt == "binary":
        hdt = np.dtype(endian + VTK_TYPES[header_type])
        raw = "".join(text.split())
        # inline base64: VTK encodes the byte-count header as its own base64
        # block (XXXXXXXX==...), other writers encode header+data together.
        hchars = 4 * math.ceil(hdt.itemsize / 3)
        try:
            head = base64.b64decode(raw[:hchars])
            nbytes = int(np.frombuffer(head[:hdt.itemsize], hdt)[0])
            if raw[:hchars].endswith("="):
                body = base64.b64decode(raw[hchars:])
            else:
                body = base64.b64decode(raw)[hdt.itemsize:]
        except (ValueError, IndexError) as e:
            raise VtuError(f"{where}: bad base64 ({e})") from None
        if len(body) < nbytes or nbytes % dt.itemsize:
            raise VtuError(f"{where}: binary block says {nbytes} bytes, has {len(body)}")
        return np.frombuffer(body[:nbytes], dt).copy()
    raise VtuError(f"{where}: DataArray format {fmt!r} not supported here (ascii or inline binary; "
                   f"write the file with --ascii)")


def read_vtu(path):
    """Points, point arrays and field data of a VTK XML UnstructuredGrid."""
    with open(path, "rb") as fh:
        data = fh.read()
    if b"<AppendedData" in data:
        raise VtuError(f"{path}: appended data not supported by this reader; write with --ascii")
    try:
        root = ET.fromstring(data)
    except ET.ParseError as e:
        raise VtuError(f"{path}: not XML ({e})") from None
    if root.tag != "VTKFile" or root.get("type") != "UnstructuredGrid":
        raise VtuError(f"{path}: not a VTKFile of type UnstructuredGrid (root {root.tag} type {root.get('type')})")
    if root.get("compressor"):
        raise VtuError(f"{path}: compressed ({root.get('compressor')}) not supported; write with --ascii")
    endian = ">" if root.get("byte_order") == "BigEndian" else "<"
    header_type = root.get("header_type", "UInt32")
    grid = root.find("UnstructuredGrid")
    if grid is None:
        raise VtuError(f"{path}: no <UnstructuredGrid>")
    field = {}
    for fd in list(grid.findall("FieldData")) + list(grid.findall("Piece/FieldData")):
        for el in fd.findall("DataArray"):
            field[el.get("Name")] = _decode_array(el, f"{path}: FieldData {el.get('Name')}", endian, header_type)
    pieces = grid.findall("Piece")
    if not pieces:
        raise VtuError(f"{path}: no <Piece>")
    pts_all, arrays = [], {}
    for ip, piece in enumerate(pieces):
        n = int(piece.get("NumberOfPoints", "-1"))
        pel = piece.find("Points/DataArray")
        if pel is None:
            raise VtuError(f"{path}: piece {ip} has no <Points><DataArray>")
        ncomp = int(pel.get("NumberOfComponents", "1"))
        pts = _decode_array(pel, f"{path}: piece {ip} Points", endian, header_type).astype(np.float64)
        if ncomp != 3 or pts.size != 3 * n:
            raise VtuError(f"{path}: piece {ip}: NumberOfPoints {n} but Points has {pts.size} values "
                           f"in {ncomp} components")
        pts_all.append(pts.reshape(n, 3))
        for el in piece.findall("PointData/DataArray"):
            name = el.get("Name")
            a = _decode_array(el, f"{path}: piece {ip} PointData {name}", endian, header_type)
            nc = int(el.get("NumberOfComponents", "1"))
            if a.size != n * nc:
                raise VtuError(f"{path}: piece {ip}: point array {name} has {a.size} values, "
                               f"expected {n} x {nc}")
            arrays.setdefault(name, []).append(a.reshape(n, nc) if nc > 1 else a)
    return (np.concatenate(pts_all), {k: np.concatenate(v) for k, v in arrays.items()}, field)


def write_vtu(path, points, arrays, field, binary=False, vtk_header=True):
    """A small VTU writer (for --self-test and the fake tools)."""
    def data_array(name, a, ncomp=1):
        a = np.ascontiguousarray(a)
        typ = {v: k for k, v in VTK_TYPES.items()}[a.dtype.str[1:]]
        attrs = f'type="{typ}"' + (f' Name="{name}"' if name else "") + \
                (f' NumberOfComponents="{ncomp}"' if ncomp > 1 else "")
        if not binary:
            body = " ".join(repr(float(x)) if a.dtype.kind == "f" else str(int(x)) for x in a.ravel())
            return f'<DataArray {attrs} format="ascii">{body}</DataArray>'
        raw = a.astype(a.dtype.newbyteorder("<")).tobytes()
        head = np.array([len(raw)], "<u8").tobytes()
        enc = (base64.b64encode(head) + base64.b64encode(raw)) if vtk_header else base64.b64encode(head + raw)
        return f'<DataArray {attrs} format="binary">{enc.decode()}</DataArray>'
    n = len(points)
    pd = "".join(data_array(k, v, v.shape[1] if v.ndim > 1 else 1) for k, v in arrays.items())
    fd = "".join(data_array(k, np.atleast_1d(v)) for k, v in field.items())
    conn = np.arange(n, dtype="<i8")
    xml = (f'<?xml version="1.0"?>\n<VTKFile type="UnstructuredGrid" version="1.0" '
           f'byte_order="LittleEndian" header_type="UInt64"><UnstructuredGrid><FieldData>{fd}</FieldData>'
           f'<Piece NumberOfPoints="{n}" NumberOfCells="{n}"><PointData>{pd}</PointData>'
           f'<Points>{data_array(None, np.asarray(points, "<f8"), 3)}</Points><Cells>'
           f'{data_array("connectivity", conn)}{data_array("offsets", conn + 1)}'
           f'{data_array("types", np.ones(n, "u1"))}</Cells></Piece></UnstructuredGrid></VTKFile>\n')
    with open(path, "w") as fh:
        fh.write(xml)


def read_beam_csv(path):
    rows, header = [], None
    with open(path) as fh:
        for line in fh:
            s = line.strip()
            if not s or s.startswith("#"):
                continue
            cells = [c.strip() for c in s.split(",")]
            if header is None:
                try:
                    [float(c) for c in cells]
                    header = ["x", "area", "mass_per_length", "second_moment", "centroid_z"]
                except ValueError:
                    header = cells
                    continue
            try:
                rows.append([float(c) for c in cells])
            except ValueError:
                raise ValueError(f"{path}: not a number in row {s!r}") from None
    need = ["x", "area", "mass_per_length", "second_moment", "centroid_z"]
    missing = [c for c in need if c not in header]
    if missing:
        raise ValueError(f"{path}: columns {missing} missing (header {header})")
    a = np.array(rows, dtype=np.float64).reshape(-1, len(header))
    return {c: a[:, header.index(c)] for c in header}


# ================================================================ lattice
def lattice_origin(mesh, dp):
    """Bounding-box minimum minus 4 dp, rounded down to a multiple of dp.

    Lattice points are origin + (k + 1/2) dp. If a lattice plane falls on a
    flat face of the hull (an exact tie of inside/outside), shift by dp/4."""
    o = np.floor(np.round(mesh.bounds[0] / dp, 6)) * dp - 4 * dp
    n = mesh.face_normals
    for ax in range(3):
        flat = np.abs(np.abs(n[:, ax]) - 1.0) < 1e-9
        planes = np.unique(np.round(mesh.triangles[flat][:, 0, ax], 9))
        k = (planes - o[ax]) / dp - 0.5
        if np.any(np.abs(k - np.round(k)) < 1e-4):
            o[ax] += 0.25 * dp
    return np.round(o, 12)


def lattice_points(mesh, dp, origin):
    lo, hi = mesh.bounds
    axes = []
    for ax in range(3):
        k0 = int(np.floor((lo[ax] - origin[ax]) / dp - 0.5)) - 1
        k1 = int(np.ceil((hi[ax] - origin[ax]) / dp - 0.5)) + 1
        axes.append(origin[ax] + (np.arange(max(k0, 0), k1 + 1) + 0.5) * dp)
    g = np.meshgrid(*axes, indexing="ij")
    return np.stack([c.ravel() for c in g], 1), axes


def contains_count(mesh, pts, chunk=10000):
    n = 0
    for i in range(0, len(pts), chunk):
        n += int(mesh.contains(pts[i:i + chunk]).sum())
    return n


# ================================================================ tool checks
def run(cmd, what):
    print("     $ " + " ".join(cmd), flush=True)
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    except (OSError, subprocess.TimeoutExpired) as e:
        return None, f"{what} could not run: {e}"
    if p.returncode != 0:
        return None, f"{what} exit {p.returncode}: {(p.stderr or p.stdout).strip()[-800:]}"
    return p, ""


def generate(rep, name, hull, mesh, mps_gen, dp, work):
    """mps-gen --fill on the lattice of lattice_origin(); the VTU path and origin, or None."""
    origin = lattice_origin(mesh, dp)
    vtu = os.path.join(work, f"{name}-filled-{dp:g}.vtu")
    cmd = [mps_gen, hull, "--dp", repr(dp), "--fill", "-o", vtu, "--ascii",
           "--origin"] + [repr(float(c)) for c in origin]
    p, err = run(cmd, "mps-gen")
    if not rep.check(p is not None, f"{name}: mps-gen ran (dp {dp:g})", err):
        return None, origin
    return vtu, origin


def check_count(rep, name, mesh, vtu, origin, dp):
    """(a) the filled particle set against trimesh contains on the same lattice."""
    try:
        pts, arrays, field = read_vtu(vtu)
    except VtuError as e:
        rep.check(False, f"{name}: mps-gen wrote a readable VTU", str(e))
        return
    kind = arrays.get("kind")
    if not rep.check(kind is not None, f"{name}: VTU has point array 'kind'", f"arrays {sorted(arrays)}"):
        return
    vals, cnt = np.unique(kind, return_counts=True)
    rep.check(set(vals.tolist()) <= {1, 2, 3}, f"{name}: kind values in {{1 wall, 2 dummy, 3 interior}}",
              "counts " + ", ".join(f"{int(v)}: {int(c)}" for v, c in zip(vals, cnt)))
    fdp = field.get("dp")
    rep.check(fdp is not None and fdp.size == 1 and abs(float(fdp[0]) - dp) <= 1e-9 * dp,
              f"{name}: FieldData dp = {dp:g}", f"{None if fdp is None else fdp.tolist()}")
    # no particle outside the hull's box by more than half a spacing
    out = np.any((pts < mesh.bounds[0] - 0.5 * dp) | (pts > mesh.bounds[1] + 0.5 * dp), axis=1).sum()
    rep.check(out == 0, f"{name}: every particle within the hull's bounding box (+ dp/2)", f"{int(out)} outside")
    lat, _ = lattice_points(mesh, dp, origin)
    ref = contains_count(mesh, lat)
    n = len(pts)
    rep.check(ref > 0 and abs(n - ref) <= TOL_COUNT * ref,
              f"{name}: particle count = trimesh contains count on the same lattice within 0.5 %",
              f"{n} vs {ref} ({100 * (n - ref) / max(ref, 1):+.3f} %), dp {dp:g}, origin {origin.tolist()}")


def waterline(name, mesh):
    """The level the hull floats at in these checks: kvlcc2-like its 0.2 m
    design draft above the keel, Wigley z = 0 (its design waterline), the
    box half its height."""
    lo, hi = mesh.bounds[0][2], mesh.bounds[1][2]
    return {"kvlcc2-like": lo + KV["T"], "wigley": 0.0}.get(name, 0.5 * (lo + hi))


def check_wall_areas(rep, name, mesh, vtu, dp, strict):
    """(c) mps-gen's wall areas against trimesh: the area vectors of a
    closed hull sum to zero (up to slivers thinner than dp, which hold no
    lattice point: 1e-4 of the area), and the hydrostatic pressure at each
    wall particle's face (half a dp out along its normal) times its area
    vector gives Archimedes' force rho g V(below the waterline) within 1 %
    (strict: at the section check's spacing, 55 cells across the beam;
    reported only at 0.025, where the Wigley hull's fine ends are thinner
    than dp: -1.4 %)."""
    try:
        pts, arrays, _ = read_vtu(vtu)
    except VtuError as e:
        rep.check(False, f"{name}: mps-gen wrote a readable VTU", str(e))
        return
    area, normal, kind = arrays.get("area"), arrays.get("normal"), arrays.get("kind")
    if not rep.check(area is not None and normal is not None, f"{name}: VTU has point arrays 'area' and 'normal'",
                     f"arrays {sorted(arrays)}"):
        return
    wall = kind == 1
    a = area[wall]
    total = np.abs(a.sum(0)).max()
    rep.check(total <= 1e-4 * mesh.area, f"{name}: wall area vectors sum to zero (closed hull), dp {dp:g}",
              f"|sum| {total:.2e} m^2 of {mesh.area:.4f} m^2")
    level = waterline(name, mesh)
    face_z = pts[wall, 2] + 0.5 * dp * normal[wall, 2]
    rho_g = 1000.0 * 9.81
    fz = float((-rho_g * np.clip(level - face_z, 0.0, None) * a[:, 2]).sum())
    fz_dp2 = float((-rho_g * np.clip(level - face_z, 0.0, None) * dp * dp * normal[wall, 2]).sum())
    exact = rho_g * clipped_volume(mesh, level)
    err = fz / exact - 1.0
    detail = (f"{fz:.2f} vs {exact:.2f} N ({100 * err:+.3f} %; dp^2 along the normal "
              f"{100 * (fz_dp2 / exact - 1):+.2f} %), dp {dp:g}")
    if strict:
        rep.check(abs(err) <= TOL_WALL_FORCE,
                  f"{name}: hydrostatic force on the wall areas = rho g V below z = {level:g} within 1 %", detail)
    else:
        print(f"       {name}: hydrostatic force on the wall areas against rho g V: {detail} (reported only)")


def check_beam(rep, name, mesh, vtu, beam_props, dp, work, strict):
    """(b) beam-props section areas of the filled set against trimesh sections."""
    csv = os.path.join(work, f"{name}-beam-{dp:g}.csv")
    cmd = [beam_props, vtu, "--nodes", str(NODES), "-o", csv, "--density", repr(DENSITY), "--kinds", "all"]
    p, err = run(cmd, "beam-props")
    if not rep.check(p is not None, f"{name}: beam-props ran (dp {dp:g})", err):
        return
    try:
        beam = read_beam_csv(csv)
    except (OSError, ValueError) as e:
        rep.check(False, f"{name}: beam-props wrote a readable CSV", str(e))
        return
    if strict:
        rep.check(len(beam["x"]) == NODES, f"{name}: {NODES} beam rows", str(len(beam["x"])))
        # Eq. 26: mass per length = rho_s A_m (relative 1e-6: printed digits)
        mpl_err = float(np.max(np.abs(beam["mass_per_length"] - DENSITY * beam["area"]) /
                               np.maximum(DENSITY * np.abs(beam["area"]), 1e-30)))
        rep.check(mpl_err <= 1e-6, f"{name}: mass_per_length = {DENSITY:g} x area (Eq. 26)", f"max rel {mpl_err:.2e}")
    x0, x1 = mesh.bounds[0][0], mesh.bounds[1][0]
    length = x1 - x0
    inner = (beam["x"] >= x0 + END_MARGIN * length) & (beam["x"] <= x1 - END_MARGIN * length)
    worst, lines = 0.0, []
    for x, a in zip(beam["x"][inner], beam["area"][inner]):
        ref_a, _, _ = section_area(mesh, float(x))
        e = (a - ref_a) / ref_a if ref_a > 0 else float("inf")
        lines.append(f"x={x:.3f} {a:.5f}/{ref_a:.5f} ({100 * e:+.2f} %)")
        worst = max(worst, abs(e))
    what = f"{name}: section areas (dp {dp:g}) = trimesh sections within 3 % (inner 80 % of the length)"
    detail = f"{int(inner.sum())} sections, worst {100 * worst:.2f} %"
    if strict:
        rep.check(inner.sum() > 0 and worst <= TOL_AREA, what, detail)
        if worst > TOL_AREA:
            for ln in lines:
                rep.info(ln)
    else:
        rep.info(f"{name}: at dp {dp:g} the section areas differ from trimesh sections by up to "
                 f"{100 * worst:.2f} % (lattice resolution; not a pass/fail check)")
    if len(beam["x"]) > 1:
        w = (beam["x"][-1] - beam["x"][0]) / (len(beam["x"]) - 1)
        rep.info(f"sum of mass_per_length x row spacing {float(beam['mass_per_length'].sum() * w):.1f} kg; "
                 f"{DENSITY:g} x mesh volume {DENSITY * mesh.volume:.1f} kg")


def check_ship_mass(rep, mesh, vtu, beam_props, work):
    """The paper's ship (Table 3, Fig. 24): boundary particles at dp 0.025.

    With the density 945 kg/m^3 the total mass is reported next to the
    paper's 265.4 kg (the paper's particles are not ours: no tolerance).
    With --draft 0.2 the density is solved so that mass = 1000 x the
    particles' displacement; that must equal 1000 x the mesh's displacement
    at 0.2 m (trimesh) within 1 % (issue 4)."""
    out = os.path.join(work, "ship-beam-945.csv")
    p, err = run([beam_props, vtu, "--nodes", "30", "--density", "945", "--kinds", "boundary", "-o", out],
                 "beam-props --density 945")
    rep.check(p is not None, "kvlcc2-like: beam-props --density 945 --kinds boundary ran", err)
    if p is not None:
        m = re.search(r"total mass ([0-9.]+) kg", p.stderr)
        rep.info(f"kvlcc2-like: boundary particles (wall + dummy) at dp 0.025 x 945 kg/m^3: "
                 f"total mass {m.group(1) if m else '?'} kg (the paper's ship: 265.4 kg)")
    out = os.path.join(work, "ship-beam-draft.csv")
    p, err = run([beam_props, vtu, "--nodes", "30", "--draft", "0.2", "--kinds", "boundary", "-o", out],
                 "beam-props --draft 0.2")
    rep.check(p is not None, "kvlcc2-like: beam-props --draft 0.2 ran", err)
    if p is None:
        return
    m = re.search(r"total mass ([0-9.]+) kg", p.stderr)
    rho = re.search(r"density ([0-9.]+) kg/m\^3", p.stderr)
    disp = 1000.0 * trimesh_volume_below(mesh, 0.2)[0]
    mass = float(m.group(1)) if m else float("nan")
    rep.check(m is not None and abs(mass - disp) <= 0.01 * disp,
              f"kvlcc2-like: --draft 0.2 gives total mass = 1000 x displacement within 1 %: "
              f"{mass:.2f} kg vs {disp:.2f} kg ({100 * (mass / disp - 1):+.2f} %), "
              f"density {rho.group(1) if rho else '?'} kg/m^3")


def check_tools(rep, meshes, hulls_dir, mps_gen, beam_props, dp, dp_beam, work):
    """(a) at dp (the paper's 0.025): counts; (b) at dp_beam: section areas.

    (b) needs a finer lattice than 0.025: kvlcc2-like is D = 0.29 = 11.6 dp
    deep, so a 0.025 lattice holds 12 layers (0.30 m, +3.4 %) or 11 (-5 %)
    whatever beam-props does; at 0.01 it holds 29 (exact). The 0.025 areas
    are reported beside.

    dp_beam is the spacing for kvlcc2-like (B = 0.55 m, 55 cells across);
    the other hulls get the same number of cells across their beam, so
    every section is resolved alike (Wigley, B = 0.3 m: dp 0.0055; at 0.01
    its sections near the ends, 15 cells wide and 26 deep, miss by up to
    3.1 %)."""
    for name, mesh in meshes.items():
        beam_b = float(mesh.bounds[1][1] - mesh.bounds[0][1])
        dp_b = round(min(dp_beam, dp_beam * beam_b / 0.55), 6)
        print(f"{name}: mps-gen --fill (dp {dp:g}) and beam-props (dp {dp_b:g})", flush=True)
        hull = os.path.join(hulls_dir, f"{name}.stl")
        vtu, origin = generate(rep, name, hull, mesh, mps_gen, dp, work)
        if vtu:
            check_count(rep, name, mesh, vtu, origin, dp)
            check_wall_areas(rep, name, mesh, vtu, dp, strict=dp_b == dp)
            if dp_beam != dp:
                check_beam(rep, name, mesh, vtu, beam_props, dp, work, strict=False)
        if name == "kvlcc2-like" and vtu:
            check_ship_mass(rep, mesh, vtu, beam_props, work)
        if dp_b != dp:
            vtu, _ = generate(rep, name, hull, mesh, mps_gen, dp_b, work)
        if vtu:
            if dp_b != dp:
                check_wall_areas(rep, name, mesh, vtu, dp_b, strict=True)
            check_beam(rep, name, mesh, vtu, beam_props, dp_b, work, strict=True)


# ================================================================ self-test
FAKE_MPS_GEN = r'''
import sys, os
sys.path.insert(0, {here!r})
import numpy as np, trimesh
import hulls_check as hc
a = sys.argv[1:]
hull = a[0]; dp = float(a[a.index("--dp") + 1]); out = a[a.index("-o") + 1]
assert "--fill" in a and "--ascii" in a
i = a.index("--origin"); origin = np.array([float(v) for v in a[i + 1:i + 4]])
mesh = trimesh.load(hull, force="mesh")
_, axes = hc.lattice_points(mesh, dp, origin)
inside = hc.parity_inside(mesh, axes)          # independent of trimesh.contains
# wall: inside with a 6-neighbour outside; dummy: the next layer; interior: the rest
def erode(m):
    e = m.copy()
    for ax in range(3):
        for s in (1, -1):
            e &= np.roll(m, s, axis=ax)
    return e
e1 = erode(inside); e2 = erode(e1)
kind = np.where(inside & ~e1, 1, np.where(e1 & ~e2, 2, 3)).astype(np.uint8)
g = np.meshgrid(*axes, indexing="ij")
pts = np.stack([c[inside] for c in g], 1)
kind = kind[inside]
drop = float(os.environ.get("FAKE_DROP", "0"))
if drop:
    pts, kind = pts[int(drop * len(pts)):], kind[int(drop * len(kind)):]
# body fitting and wall areas as mps-gen documents them: each wall particle
# moved to 0.5 dp below its nearest surface point, each piece of the surface
# (faces cut to edges under dp / 2) to the nearest wall particle
from scipy.spatial import cKDTree
w = kind == 1
q, _, tri = trimesh.proximity.closest_point(mesh, pts[w])
nrm = np.zeros_like(pts); nrm[w] = mesh.face_normals[tri]
pts = pts.copy(); pts[w] = q - 0.5 * dp * nrm[w]
fine = mesh.subdivide_to_size(0.5 * dp)
pieces = fine.area_faces[:, None] * fine.face_normals
if os.environ.get("FAKE_WALL_AREA") == "dp2":
    area = np.zeros_like(pts); area[w] = dp * dp * nrm[w]
else:
    _, near = cKDTree(pts[w]).query(fine.triangles_center)
    aw = np.zeros((w.sum(), 3)); np.add.at(aw, near, pieces)
    area = np.zeros_like(pts); area[w] = aw
hc.write_vtu(out, pts, {{"kind": kind, "normal": nrm, "area": area}}, {{"dp": np.array([dp])}}, binary=os.environ.get("FAKE_BINARY") == "1")
print(f"fake mps-gen: {{len(pts)}} particles", file=sys.stderr)
'''

FAKE_BEAM_PROPS = r'''
import sys, os
sys.path.insert(0, {here!r})
import numpy as np
import hulls_check as hc
a = sys.argv[1:]
vtu = a[0]; n = int(a[a.index("--nodes") + 1]); out = a[a.index("-o") + 1]
kinds = a[a.index("--kinds") + 1]; assert kinds in ("all", "boundary")
pts, arrays, field = hc.read_vtu(vtu)
dp = float(field["dp"][0])
kind = arrays["kind"]
# Lattice planes from a particle that body fitting did not move (as beam-props).
ref = pts[kind != 1][0, 0] if (kind != 1).any() else pts[0, 0]
plane = np.round((pts[:, 0] - ref) / dp)
if "--draft" in a:
    # the density that floats the set at the draft: water of the cells below it
    keel = pts[:, 2].min() - dp / 2; level = keel + float(a[a.index("--draft") + 1])
    below = np.clip((level - (pts[:, 2] - dp / 2)) / dp, 0, 1).sum() * dp ** 3
    sel = kind != 3 if kinds == "boundary" else np.ones(len(kind), bool)
    rho = 1000.0 * below / (sel.sum() * dp ** 3)
else:
    rho = float(a[a.index("--density") + 1])
if kinds == "boundary":
    pts, plane = pts[kind != 3], plane[kind != 3]
xs = ref + plane * dp
x0, x1 = xs.min() - dp / 2, xs.max() + dp / 2
edges = np.linspace(x0, x1, n + 1)
scale = float(os.environ.get("FAKE_AREA_SCALE", "1"))
with open(out, "w") as fh:
    fh.write(f"# fake beam-props dp={{dp}} density={{rho}}\nx,area,mass_per_length,second_moment,centroid_z\n")
    for i in range(n):
        s = (xs >= edges[i]) & (xs < edges[i + 1]) if i < n - 1 else (xs >= edges[i])
        layers = np.unique(plane[s])
        area = s.sum() * dp * dp / max(len(layers), 1) * scale
        zc = pts[s, 2].mean() if s.any() else 0.0
        inert = ((pts[s, 2] - zc) ** 2).sum() * dp * dp / max(len(layers), 1)
        x = xs[s].mean() if s.any() else 0.5 * (edges[i] + edges[i + 1])
        fh.write(f"{{x:.9g}},{{area:.9g}},{{rho * area:.9g}},{{inert:.9g}},{{zc:.9g}}\n")
print(f"fake beam-props: density {{rho:.3f}} kg/m^3, total mass {{rho * len(pts) * dp ** 3:.4f}} kg", file=sys.stderr)
'''


def parity_inside(mesh, axes):
    """Inside test by ray parity along z for every (x, y) lattice column (numpy).

    Independent of trimesh.contains; for the fake mps-gen of --self-test."""
    xs, ys, zs = axes
    tri = np.asarray(mesh.triangles)
    inside = np.zeros((len(xs), len(ys), len(zs)), bool)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    den = (b[:, 1] - c[:, 1]) * (a[:, 0] - c[:, 0]) + (c[:, 0] - b[:, 0]) * (a[:, 1] - c[:, 1])
    ok = np.abs(den) > 1e-15          # faces seen edge-on from above are never crossed
    a, b, c, den = a[ok], b[ok], c[ok], den[ok]
    tlo, thi = np.minimum(np.minimum(a, b), c), np.maximum(np.maximum(a, b), c)
    # the rays are moved off the lattice by ~1e-7 m so that none runs exactly
    # through a mesh edge or vertex (lattice columns can meet station lines);
    # a lattice point changes side only if it is within 1e-7 m of the surface
    for i, x in enumerate(xs + 1.2345e-7):
        cand = (tlo[:, 0] <= x) & (thi[:, 0] >= x)
        aa, bb, cc, dd = a[cand], b[cand], c[cand], den[cand]
        for j, y in enumerate(ys + 2.3456e-7):
            l1 = ((bb[:, 1] - cc[:, 1]) * (x - cc[:, 0]) + (cc[:, 0] - bb[:, 0]) * (y - cc[:, 1])) / dd
            l2 = ((cc[:, 1] - aa[:, 1]) * (x - cc[:, 0]) + (aa[:, 0] - cc[:, 0]) * (y - cc[:, 1])) / dd
            l3 = 1.0 - l1 - l2
            hit = (l1 >= 0) & (l2 >= 0) & (l3 >= 0)
            zh = np.sort(l1[hit] * aa[hit, 2] + l2[hit] * bb[hit, 2] + l3[hit] * cc[hit, 2])
            if len(zh) % 2:
                continue                  # a column grazing an edge: leave it empty (rare, visible in counts)
            inside[i, j] = np.searchsorted(zh, zs) % 2 == 1
    return inside


def self_test(rep, meshes, hulls_dir, dp, dp_beam):
    print("self-test: VTU reader round trips", flush=True)
    work = tempfile.mkdtemp(prefix="hulls-selftest-")
    try:
        rng = np.random.default_rng(4)
        pts = rng.uniform(-1, 1, (257, 3))
        kind = rng.integers(1, 4, 257).astype(np.uint8)
        normal = rng.normal(size=(257, 3)).astype(np.float32)
        for label, kw in (("ascii", {}), ("binary, VTK header block", {"binary": True}),
                          ("binary, header+data one block", {"binary": True, "vtk_header": False})):
            f = os.path.join(work, "rt.vtu")
            write_vtu(f, pts, {"kind": kind, "normal": normal}, {"dp": np.array([0.025])}, **kw)
            p2, ar, fd = read_vtu(f)
            ok = (np.array_equal(p2, pts) and np.array_equal(ar["kind"], kind) and ar["kind"].dtype == np.uint8
                  and np.array_equal(ar["normal"], normal) and fd["dp"][0] == 0.025)
            rep.check(ok, f"reader round trip ({label})")
        bad = {"not xml": "<VTKFile", "no kind values": None,
               "appended": '<VTKFile type="UnstructuredGrid"><AppendedData encoding="raw">_xx</AppendedData></VTKFile>',
               "bad number": '<VTKFile type="UnstructuredGrid"><UnstructuredGrid><Piece NumberOfPoints="1">'
                             '<Points><DataArray type="Float64" NumberOfComponents="3" format="ascii">1 2 x'
                             '</DataArray></Points></Piece></UnstructuredGrid></VTKFile>'}
        for label, text in bad.items():
            f = os.path.join(work, "bad.vtu")
            if text is None:  # a kind array one value short
                write_vtu(f, pts, {"kind": kind}, {"dp": np.array([0.025])})
                text = open(f).read().replace(f'format="ascii">{kind[0]} ', 'format="ascii">', 1)
            with open(f, "w") as fh:
                fh.write(text)
            try:
                read_vtu(f)
                rep.check(False, f"reader refuses a bad VTU ({label})", "accepted")
            except VtuError as e:
                rep.check(True, f"reader refuses a bad VTU ({label})", str(e)[:90])

        print("self-test: the hull checks catch broken hulls", flush=True)
        box = load_hull(os.path.join(hulls_dir, "box.stl"))
        broken = {"a triangle missing": (box.vertices, box.faces[1:], "watertight"),
                  "all normals inward": (box.vertices, box.faces[:, ::-1], "positive volume"),
                  "one triangle flipped": (box.vertices, np.vstack([box.faces[:1, ::-1], box.faces[1:]]),
                                           "winding consistent")}
        for label, (v, f, must_fail) in broken.items():
            path = os.path.join(work, "broken.stl")
            trimesh.Trimesh(v, f, process=False).export(path)
            inner = Report()
            with open(os.devnull, "w") as quiet:
                old, sys.stdout = sys.stdout, quiet
                try:
                    check_common(inner, "broken", load_hull(path))
                finally:
                    sys.stdout = old
            rep.check(any(must_fail in x for x in inner.failed), f"hull checks catch a box with {label}",
                      "; ".join(inner.failed)[:120])

        print("self-test: the tool checks against fake mps-gen / beam-props", flush=True)
        fakes = {}
        for name, src in (("mps-gen", FAKE_MPS_GEN), ("beam-props", FAKE_BEAM_PROPS)):
            path = os.path.join(work, f"fake-{name}")
            with open(path, "w") as fh:
                fh.write(f"#!{sys.executable}\n" + textwrap.dedent(src.format(here=HERE)))
            os.chmod(path, 0o755)
            fakes[name] = path
        inner = Report("[fake] ")
        check_tools(inner, meshes, hulls_dir, fakes["mps-gen"], fakes["beam-props"], dp, dp_beam, work)
        rep.check(not inner.failed, "tool checks pass on truthful fakes (parity-count lattice, slab areas)",
                  f"{inner.passed} passed, failed: {inner.failed}" if inner.failed else f"{inner.passed} passed")
        # the checks must catch wrong tools
        for env, label, must_fail in (({"FAKE_DROP": "0.01"}, "1 % of the particles missing", "particle count"),
                                      ({"FAKE_AREA_SCALE": "1.05"}, "areas 5 % high", "section areas"),
                                      ({"FAKE_WALL_AREA": "dp2"}, "dp^2 along the normal as wall areas", "hydrostatic force"),
                                      ({"FAKE_BINARY": "1"}, "binary VTU (no failure expected)", None)):
            os.environ.update(env)
            try:
                inner = Report("[fake, a FAIL is expected] " if must_fail else "[fake] ")
                check_tools(inner, {"box": meshes["box"]}, hulls_dir, fakes["mps-gen"], fakes["beam-props"], dp, dp_beam, work)
            finally:
                for k in env:
                    del os.environ[k]
            if must_fail:
                caught = any(must_fail in f for f in inner.failed)
                rep.check(caught, f"tool checks catch a fake with {label}", "; ".join(inner.failed)[:200])
            else:
                rep.check(not inner.failed, f"tool checks pass with a {label}", "; ".join(inner.failed)[:200])
    finally:
        shutil.rmtree(work, ignore_errors=True)


# ================================================================ main
def main(argv=None):
    ap = argparse.ArgumentParser(description="Checks of hulls/*.stl, and of mps-gen/beam-props on them (issue 4).")
    ap.add_argument("--hulls", default=HULLS, help="folder with kvlcc2-like.stl, wigley.stl, box.stl")
    ap.add_argument("--mps-gen", metavar="PATH", help="mps-gen binary: run the particle-count checks")
    ap.add_argument("--beam-props", metavar="PATH", help="beam-props binary: run the section-area checks")
    ap.add_argument("--dp", type=float, default=0.025, help="particle spacing of the tool checks (paper: 0.025)")
    ap.add_argument("--dp-beam", type=float, default=0.01,
                    help="particle spacing of the section-area checks (default 0.01; see check_tools)")
    ap.add_argument("--keep", metavar="DIR", help="keep the tools' outputs in DIR")
    ap.add_argument("--self-test", action="store_true", help="also test this script's reader and checks on fakes")
    args = ap.parse_args(argv)
    if bool(args.mps_gen) != bool(args.beam_props):
        ap.error("--mps-gen and --beam-props go together")

    rep = Report()
    try:
        meshes = check_hulls(rep, args.hulls)
    except (OSError, ValueError) as e:
        rep.check(False, "hulls readable", str(e))
        meshes = None
    if meshes and args.self_test:
        self_test(rep, meshes, args.hulls, args.dp, args.dp_beam)
    if meshes and args.mps_gen:
        work = args.keep or tempfile.mkdtemp(prefix="hulls-check-")
        os.makedirs(work, exist_ok=True)
        try:
            check_tools(rep, meshes, args.hulls, os.path.abspath(args.mps_gen), os.path.abspath(args.beam_props),
                        args.dp, args.dp_beam, work)
        finally:
            if not args.keep:
                shutil.rmtree(work, ignore_errors=True)
    elif meshes:
        print("tool checks not asked for (give --mps-gen PATH --beam-props PATH)", flush=True)
    if rep.failed:
        print("\nfailed:", flush=True)
        for f in rep.failed:
            print("  - " + f)
    print(f"hulls: {rep.passed} passed, {len(rep.failed)} failed", flush=True)
    return 1 if rep.failed else 0


if __name__ == "__main__":
    sys.exit(main())
