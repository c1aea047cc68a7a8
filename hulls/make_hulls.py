#!/usr/bin/env python3
"""Remake the three test hulls of hulls/ (issue 4): kvlcc2-like.stl, wigley.stl, box.stl.

    python3 hulls/make_hulls.py            # writes the three STL files next to this script
    python3 hulls/make_hulls.py --out DIR  # somewhere else

Needs Python 3.11 and numpy only. Writes binary STL by hand (80-byte header,
uint32 count, 50 bytes a triangle). Deterministic: the same bytes every run
(no time stamp in the header, no randomness).

Coordinates, SI units (m):
- kvlcc2-like: x from the aft perpendicular (x = 0) to the forward
  perpendicular (x = Lpp = 3.05), y across (-B/2..B/2), z up from the keel
  (z = 0), flat deck at z = D = 0.29. Draft T = 0.2.
- wigley: x in -L/2..L/2, y across, z = 0 the waterline, keel at z = -T,
  vertical sides above the waterline up to a flat deck at z = +FREEBOARD.
- box: x in 0..1, y in -0.25..0.25, z in 0..0.3.

kvlcc2-like is NOT the real KVLCC2: no public watertight KVLCC2 mesh exists.
It is a form built from the principal particulars of Table 3 of Zhang, Zhao &
Wan (2022) (the SIMMAN 2008 KVLCC2 at 1:105): a parallel middle body of
rounded-rectangle sections (bilge radius for Cm = 0.998), and a stern run and
a bow entrance in which the half-breadth shrinks and the bilge grows with a
polynomial s**p of the distance s into the run. The exponents p are tuned by
bisection so that the displacement below z = T is 0.27 m^3 and the LCB is
3.48 % Lpp forward of midship (the SIMMAN value). No bulb, no skeg, no stern
overhang: the hull ends in small vertical transom faces at x = 0 and x = Lpp.
"""

import argparse
import os
import struct
import sys

import numpy as np

# ---------------------------------------------------------------- KVLCC2-like
# Table 3 of the paper (ship model, scale 1:105).
KV_L = 3.05      # Lpp (m)
KV_B = 0.55      # waterline breadth (m)
KV_D = 0.29      # depth (m)
KV_T = 0.20      # draft (m)
KV_VOL = 0.27    # displacement volume (m^3)
# SIMMAN 2008 KVLCC2 (shared/reference/kvlcc2_principal_particulars.csv).
KV_CM = 0.998    # midship section coefficient -> bilge radius
KV_LCB = 0.0348  # LCB forward of midship, fraction of Lpp
# Form choices (this script's, not from a source).
KV_XI_AFT = 0.45     # parallel middle body from x/L = 0.45 ...
KV_XI_FWD = 0.75     # ... to x/L = 0.75 (long stern run: LCB 3.48 % fwd)
KV_END_B_AFT = 0.12  # half-breadth at the stern end / (B/2): transom face 6.6 cm wide
KV_END_B_FWD = 0.05  # half-breadth at the bow end / (B/2): stem face 2.75 cm wide
KV_END_C_AFT = 0.90  # bilge height at the stern end / D (narrow U sections aft)
KV_END_C_FWD = 0.60  # bilge height at the bow end / D
KV_FLAT_MIN = 0.05   # the flat of the bottom keeps at least this share of the half-breadth
KV_NX = 200          # station intervals along the length
KV_NDECK = 12        # segments across the deck
KV_NHALF = 30        # segments from the deck edge down to the keel centre, each side
# Bilge radius from Cm: A_mid = B T - 2 (1 - pi/4) R^2 = Cm B T.
KV_R0 = float(np.sqrt((1.0 - KV_CM) * KV_B * KV_T / (2.0 * (1.0 - np.pi / 4.0))))

# ---------------------------------------------------------------- Wigley
# The paper has no Wigley hull: the classic L/B = 10, L/T = 16 at L = 3 m.
WG_L = 3.0
WG_B = 0.3
WG_T = 0.1875
WG_FREEBOARD = 0.075  # vertical sides above the waterline up to the deck (0.4 T; chosen here)
WG_NX = 160           # intervals along the length
WG_NZ_WET = 24        # intervals from the keel to the waterline
WG_NZ_DRY = 4         # intervals from the waterline to the deck
WG_NY_DECK = 4        # intervals across the deck

# ---------------------------------------------------------------- box
BOX = (1.0, 0.5, 0.3)


# ================================================================ mesh tools
def merge_vertices(points, faces):
    """Merge bitwise-equal vertices, drop faces that repeat a vertex."""
    pts = np.asarray(points, dtype=np.float64) + 0.0  # +0.0 turns -0.0 into 0.0
    uniq, inverse = np.unique(pts, axis=0, return_inverse=True)
    f = inverse.reshape(-1)[np.asarray(faces)]
    keep = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    return uniq, f[keep]


def signed_volume(v, f):
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def surface_area(v, f):
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return float(0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())


def check_closed_oriented(v, f, name):
    """Every directed edge exactly once and its reverse exactly once; no tiny faces."""
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    key = e[:, 0].astype(np.int64) * len(v) + e[:, 1]
    rkey = e[:, 1].astype(np.int64) * len(v) + e[:, 0]
    if len(np.unique(key)) != len(key):
        raise SystemExit(f"{name}: a directed edge is used twice (inconsistent winding or non-manifold)")
    if not np.all(np.isin(rkey, key)):
        raise SystemExit(f"{name}: open edges (an edge without its reverse)")
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    if area.min() < 1e-9:
        raise SystemExit(f"{name}: degenerate triangle (area {area.min():.3g} m^2)")
    if signed_volume(v, f) <= 0:
        raise SystemExit(f"{name}: normals point inward")


def clip_below(v, f, h):
    """Pieces of the triangles below the plane z = h, orientation kept.

    Returns three (n, 3) arrays of corner coordinates (triangles)."""
    tri = v[f]                                  # (n, 3, 3)
    below = tri[:, :, 2] < h
    nb = below.sum(axis=1)
    out = [tri[nb == 3]]
    for n_lonely_case in (1, 2):
        sel = tri[nb == n_lonely_case]
        if len(sel) == 0:
            continue
        bl = below[nb == n_lonely_case]
        # the lonely vertex: the one below (case 1) or the one above (case 2)
        lonely = np.argmax(bl if n_lonely_case == 1 else ~bl, axis=1)
        idx = (lonely[:, None] + np.arange(3)[None, :]) % 3   # cyclic: orientation kept
        t = np.take_along_axis(sel, idx[:, :, None], axis=1)
        A, Bv, C = t[:, 0], t[:, 1], t[:, 2]
        tp = ((h - A[:, 2]) / (Bv[:, 2] - A[:, 2]))[:, None]
        tq = ((h - A[:, 2]) / (C[:, 2] - A[:, 2]))[:, None]
        P = A + tp * (Bv - A)
        Q = A + tq * (C - A)
        P[:, 2] = h
        Q[:, 2] = h
        if n_lonely_case == 1:
            out.append(np.stack([A, P, Q], axis=1))
        else:
            out.append(np.stack([P, Bv, C], axis=1))
            out.append(np.stack([P, C, Q], axis=1))
    return np.concatenate(out)


def hydrostatics(v, f, h):
    """Exact hydrostatics of a closed outward mesh cut at z = h.

    Divergence theorem with F = (0, 0, z - h): F vanishes on the waterplane,
    so the submerged volume is the sum over the wetted pieces of
    integral (z - h) n_z dA; the moment for the LCB uses
    integral of a product of two linear functions over a triangle =
    A/12 (sum f_i g_i + sum f_i sum g_i)."""
    t = clip_below(v, f, h)
    cr = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    a_xy = 0.5 * cr[:, 2]                       # signed area projected on z (n_z dA)
    d = t[:, :, 2] - h
    vol = float((a_xy * d.mean(axis=1)).sum())
    x = t[:, :, 0]
    mx = float((a_xy / 12.0 * ((x * d).sum(axis=1) + x.sum(axis=1) * d.sum(axis=1))).sum())
    wetted = float(0.5 * np.linalg.norm(cr, axis=1).sum())
    waterplane = float(-a_xy.sum())            # the missing cap closes the surface
    return {"volume": vol, "lcb_x": mx / vol if vol > 0 else float("nan"),
            "wetted": wetted, "waterplane": waterplane}


def write_stl(path, v, f, title):
    """Binary STL, float32, unit facet normals, attribute 0."""
    v32 = v.astype(np.float32)
    tri = v32[f].astype(np.float64)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1)[:, None]
    rec = np.zeros(len(f), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    rec["n"] = n
    rec["v"] = v32[f]
    header = title.encode("ascii")[:80].ljust(80, b" ")
    with open(path, "wb") as fh:
        fh.write(header)
        fh.write(struct.pack("<I", len(f)))
        fh.write(rec.tobytes())


def as_float32(v):
    """The coordinates as the STL stores them."""
    return v.astype(np.float32).astype(np.float64)


# ================================================================ KVLCC2-like
def kv_station(x, p_aft, p_fwd):
    """Half-breadth b, bilge semi-axes a (across) and c (up) at station x."""
    xi = x / KV_L
    if xi < KV_XI_AFT:
        s, p, e_b, e_c = (KV_XI_AFT - xi) / KV_XI_AFT, p_aft, KV_END_B_AFT, KV_END_C_AFT
    elif xi > KV_XI_FWD:
        s, p, e_b, e_c = (xi - KV_XI_FWD) / (1.0 - KV_XI_FWD), p_fwd, KV_END_B_FWD, KV_END_C_FWD
    else:
        return KV_B / 2, KV_R0, KV_R0
    s = min(max(s, 0.0), 1.0)
    g = s ** p                                   # 0 at the middle body, 1 at the end; C1 there (p > 1)
    b = KV_B / 2 * (1.0 - (1.0 - e_b) * g)
    a_max = (1.0 - KV_FLAT_MIN) * b
    a = min(KV_R0 * (1.0 - g) + a_max * g, a_max)
    c = KV_R0 * (1.0 - g) + e_c * KV_D * g
    return b, a, c


def kv_half_loop(b, a, c, n):
    """n+1 points (y, z) from the deck edge (b, D) down to the keel centre (0, 0).

    Vertical side z from D to c, elliptic bilge (centre (b - a, c), semi-axes
    a, c), flat bottom to y = 0. Points spaced evenly in arc length plus
    0.02 m per radian of turning, so that the bilge gets its share."""
    m = 4000
    u = np.linspace(0.0, 1.0, m + 1)
    l_side, l_bilge_guess, l_flat = KV_D - c, 0.5 * np.pi * np.sqrt(0.5 * (a * a + c * c)), b - a
    tot = l_side + l_bilge_guess + l_flat
    u1, u2 = l_side / tot, (l_side + l_bilge_guess) / tot

    def curve(u):
        y = np.empty_like(u)
        z = np.empty_like(u)
        s1 = u <= u1
        y[s1] = b
        z[s1] = KV_D - (KV_D - c) * (u[s1] / u1)
        s2 = (u > u1) & (u <= u2)
        th = -0.5 * np.pi * (u[s2] - u1) / (u2 - u1)
        y[s2] = b - a + a * np.cos(th)
        z[s2] = c + c * np.sin(th)
        s3 = u > u2
        y[s3] = (b - a) * (1.0 - (u[s3] - u2) / (1.0 - u2))
        z[s3] = 0.0
        return y, z

    y, z = curve(u)
    dy, dz = np.diff(y), np.diff(z)
    ds = np.hypot(dy, dz)
    ang = np.unwrap(np.arctan2(dz, dy))
    dturn = np.abs(np.diff(ang, prepend=ang[0]))
    w = np.concatenate([[0.0], np.cumsum(ds + 0.02 * dturn)])
    target = np.linspace(0.0, w[-1], n + 1)
    ut = np.interp(target, w, u)
    ut[0], ut[-1] = 0.0, 1.0
    yt, zt = curve(ut)
    yt[-1] = 0.0
    return yt, zt


def kv_mesh(p_aft, p_fwd):
    xs = np.linspace(0.0, KV_L, KV_NX + 1)
    loops = []
    for x in xs:
        b, a, c = kv_station(x, p_aft, p_fwd)
        yh, zh = kv_half_loop(b, a, c, KV_NHALF)
        # loop: deck edge +y, down +y side to the keel, up the -y side, across the deck back
        y = np.concatenate([yh, -yh[-2::-1], np.linspace(-b, b, KV_NDECK + 1)[1:-1]])
        z = np.concatenate([zh, zh[-2::-1], np.full(KV_NDECK - 1, KV_D)])
        loops.append(np.stack([np.full_like(y, x), y, z], axis=1))
    loops = np.array(loops)                        # (nx+1, m, 3)
    ns, m = loops.shape[0], loops.shape[1]
    pts = loops.reshape(-1, 3)
    idx = np.arange(ns * m).reshape(ns, m)
    i0, j0 = idx[:-1, :], idx[1:, :]
    i1, j1 = np.roll(i0, -1, axis=1), np.roll(j0, -1, axis=1)
    faces = [np.stack([i0, j0, j1], -1).reshape(-1, 3), np.stack([i0, j1, i1], -1).reshape(-1, 3)]
    # end caps: fans from a centre point (the sections are convex)
    ca = len(pts)
    cf = ca + 1
    pts = np.vstack([pts, [[0.0, 0.0, 0.5 * KV_D], [KV_L, 0.0, 0.5 * KV_D]]])
    k = np.arange(m)
    faces.append(np.stack([np.full(m, ca), idx[0, k], idx[0, (k + 1) % m]], -1))
    faces.append(np.stack([np.full(m, cf), idx[-1, (k + 1) % m], idx[-1, k]], -1))
    v, f = merge_vertices(pts, np.vstack(faces))
    if signed_volume(v, f) < 0:
        f = f[:, ::-1].copy()
    return v, f


def root_bracketed(fn, lo, hi, xtol, ftol):
    """Root of fn in [lo, hi] (signs differ at the ends): the Illinois variant
    of false position, a bracketing method that needs few mesh builds."""
    a, b = lo, hi
    fa, fb = fn(a), fn(b)
    if fa * fb > 0:
        raise SystemExit(f"tuning: no root in [{lo}, {hi}] ({fa:.3g}, {fb:.3g}); widen the bracket")
    side = 0
    for _ in range(200):
        c = (a * fb - b * fa) / (fb - fa)
        fc = fn(c)
        if abs(fc) < ftol or abs(b - a) < xtol:
            return c
        if fc * fb > 0:
            b, fb = c, fc
            if side == -1:
                fa *= 0.5
            side = -1
        else:
            a, fa = c, fc
            if side == +1:
                fb *= 0.5
            side = +1
    raise SystemExit("tuning did not converge")


def kv_tune():
    """Exponents of the run and the entrance: displacement 0.27 at T, LCB 3.48 % Lpp fwd.

    Inner: bisection (Illinois) on the fullness p (p_fwd = p, p_aft = ratio * p;
    fuller ends, more volume). Outer: the same on the ratio (fuller stern, LCB aft)."""
    def disp(p_aft, p_fwd):
        vv, ff = kv_mesh(p_aft, p_fwd)
        return hydrostatics(vv, ff, KV_T)

    def fullness(ratio):
        return root_bracketed(lambda p: disp(ratio * p, p)["volume"] / KV_VOL - 1.0,
                              1.1, 20.0, 1e-9, 1e-7)

    def lcb_error(ratio):
        p = fullness(ratio)
        return (disp(ratio * p, p)["lcb_x"] - KV_L / 2) / KV_L - KV_LCB

    ratio = root_bracketed(lcb_error, 0.3, 2.0, 1e-6, 1e-5)
    p = fullness(ratio)
    return ratio * p, p


# ================================================================ Wigley
def wigley_mesh():
    xs = np.linspace(-WG_L / 2, WG_L / 2, WG_NX + 1)
    zs = np.concatenate([np.linspace(-WG_T, 0.0, WG_NZ_WET + 1),
                         np.linspace(0.0, WG_FREEBOARD, WG_NZ_DRY + 1)[1:]])
    X, Z = np.meshgrid(xs, zs, indexing="ij")
    fx = 1.0 - (2.0 * X / WG_L) ** 2
    fz = 1.0 - (np.minimum(Z, 0.0) / WG_T) ** 2
    Y = 0.5 * WG_B * fx * fz
    Y[0, :] = Y[-1, :] = 0.0        # the stems
    Y[:, 0] = 0.0                   # the keel
    nxp, nzp = X.shape
    pts, faces = [], []
    base = 0
    for side in (+1.0, -1.0):
        P = np.stack([X, side * Y, Z], axis=-1).reshape(-1, 3)
        idx = base + np.arange(nxp * nzp).reshape(nxp, nzp)
        zero = (Y == 0.0)
        for i in range(nxp - 1):
            for j in range(nzp - 1):
                q = [idx[i, j], idx[i + 1, j], idx[i + 1, j + 1], idx[i, j + 1]]
                zq = [zero[i, j], zero[i + 1, j], zero[i + 1, j + 1], zero[i, j + 1]]
                # at the corners keel/stem three of the four points lie on the
                # centreplane: split along the diagonal through the fourth, or
                # both sides would share a triangle lying in y = 0
                k = zq.index(False) if sum(zq) == 3 else 0
                q = q[k:] + q[:k]
                for t in ((q[0], q[1], q[2]), (q[0], q[2], q[3])):
                    faces.append(t if side < 0 else (t[0], t[2], t[1]))  # outward: -y side as built, +y reversed
        pts.append(P)
        base += nxp * nzp
    # deck at z = freeboard: grid across, collapsing to the stems
    eta = np.linspace(-1.0, 1.0, WG_NY_DECK + 1)
    yd = Y[:, -1][:, None] * eta[None, :]
    D = np.stack([np.repeat(xs[:, None], len(eta), 1), yd, np.full_like(yd, WG_FREEBOARD)], -1)
    idx = base + np.arange(D.shape[0] * D.shape[1]).reshape(D.shape[0], D.shape[1])
    for i in range(nxp - 1):
        for k in range(len(eta) - 1):
            a, b, c, d = idx[i, k], idx[i + 1, k], idx[i + 1, k + 1], idx[i, k + 1]
            faces += [(a, b, c), (a, c, d)]
    pts.append(D.reshape(-1, 3))
    v, f = merge_vertices(np.vstack(pts), np.array(faces))
    if signed_volume(v, f) < 0:
        f = f[:, ::-1].copy()
    return v, f


# ================================================================ box
def box_mesh():
    lx, ly, lz = BOX
    x0, x1, y0, y1, z0, z1 = 0.0, lx, -ly / 2, ly / 2, 0.0, lz
    v = np.array([[x, y, z] for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)])
    # vertex index = 4*ix + 2*iy + iz
    f = np.array([
        [0, 1, 3], [0, 3, 2],   # x = x0 (normal -x)
        [4, 6, 7], [4, 7, 5],   # x = x1
        [0, 4, 5], [0, 5, 1],   # y = y0
        [2, 3, 7], [2, 7, 6],   # y = y1
        [0, 2, 6], [0, 6, 4],   # z = z0
        [1, 5, 7], [1, 7, 3],   # z = z1
    ])
    return v, f


# ================================================================ main
def report(name, v, f, draft, extra=""):
    v = as_float32(v)
    check_closed_oriented(v, f, name)
    lo, hi = v.min(axis=0), v.max(axis=0)
    ext = hi - lo
    vol = signed_volume(v, f)
    hs = hydrostatics(v, f, draft) if draft is not None else None
    print(f"{name}: {len(f)} triangles, {len(v)} vertices")
    print(f"  bbox min {lo.round(6).tolist()} max {hi.round(6).tolist()}  (L B H = {ext[0]:.6f} {ext[1]:.6f} {ext[2]:.6f} m)")
    print(f"  volume {vol:.6f} m^3, surface {surface_area(v, f):.6f} m^2")
    if hs:
        keel = lo[2]
        t = draft - keel
        cb = hs["volume"] / (ext[0] * ext[1] * t)
        print(f"  at z = {draft}: displacement {hs['volume']:.6f} m^3, Cb = {cb:.4f} (on bbox L, B and T = {t:.4f}),"
              f" wetted surface {hs['wetted']:.4f} m^2, waterplane {hs['waterplane']:.4f} m^2,"
              f" LCB x = {hs['lcb_x']:.4f} m")
    if extra:
        print("  " + extra)
    return hs


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=os.path.dirname(os.path.abspath(__file__)),
                    help="folder for the STL files (default: the folder of this script)")
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)

    p_aft, p_fwd = kv_tune()
    v, f = kv_mesh(p_aft, p_fwd)
    hs = report("kvlcc2-like", v, f, KV_T,
                f"tuned exponents p_aft = {p_aft:.6f}, p_fwd = {p_fwd:.6f}; bilge radius {KV_R0:.5f} m")
    print(f"  displacement vs 0.27: {100 * (hs['volume'] / KV_VOL - 1):+.4f} %;"
          f" LCB {100 * (hs['lcb_x'] - KV_L / 2) / KV_L:+.3f} % Lpp fwd of midship (target +3.48)", flush=True)
    write_stl(os.path.join(args.out, "kvlcc2-like.stl"), v, f,
              "kvlcc2-like hull from Table 3 particulars (not the real KVLCC2 lines); hulls/make_hulls.py")

    v, f = wigley_mesh()
    hs = report("wigley", v, f, 0.0)
    exact = 4.0 / 9.0 * WG_L * WG_B * WG_T
    print(f"  (4/9) L B T = {exact:.6f} m^3; mesh {100 * (hs['volume'] / exact - 1):+.4f} %")
    write_stl(os.path.join(args.out, "wigley.stl"), v, f,
              "Wigley hull L=3 B=0.3 T=0.1875, waterline z=0, deck z=0.075; hulls/make_hulls.py")

    v, f = box_mesh()
    report("box", v, f, None)
    write_stl(os.path.join(args.out, "box.stl"), v, f, "box 1.0 x 0.5 x 0.3 m; hulls/make_hulls.py")
    return 0


if __name__ == "__main__":
    sys.exit(main())
