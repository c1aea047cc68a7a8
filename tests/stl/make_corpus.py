#!/usr/bin/env python3
"""Writes the STL corpus of tests/mps_gen.rs (issue 4): a good box hull and
the defects users bring. Standard library only; run from anywhere:

    python3 tests/stl/make_corpus.py

The box is 1 x 0.5 x 0.25 m (x 0..1, y -0.25..0.25, z 0..0.25): dyadic
coordinates, exact in f32, so that the repaired files must give exactly
the good box's particle set.
"""
import os
import struct

HERE = os.path.dirname(os.path.abspath(__file__))
LO = (0.0, -0.25, 0.0)
HI = (1.0, 0.25, 0.25)


def corner(i, lo=LO, hi=HI):
    return (
        hi[0] if i & 1 else lo[0],
        hi[1] if i & 2 else lo[1],
        hi[2] if i & 4 else lo[2],
    )


# Faces of the box, two triangles each, counter-clockwise seen from outside
# (the same as mps_fem::stl::box_mesh).
FACES = {
    "z_min": [(0, 2, 1), (1, 2, 3)],
    "z_max": [(4, 5, 6), (5, 7, 6)],
    "y_min": [(0, 1, 4), (1, 5, 4)],
    "y_max": [(2, 6, 3), (3, 6, 7)],
    "x_min": [(0, 4, 2), (2, 4, 6)],
    "x_max": [(1, 3, 5), (3, 7, 5)],
}


def box(lo=LO, hi=HI, skip=()):
    tris = []
    for name, ts in FACES.items():
        if name in skip:
            continue
        for t in ts:
            tris.append(tuple(corner(i, lo, hi) for i in t))
    return tris


def normal(t):
    a, b, c = t
    u = [b[k] - a[k] for k in range(3)]
    v = [c[k] - a[k] for k in range(3)]
    n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]
    length = sum(x * x for x in n) ** 0.5 or 1.0
    return [x / length for x in n]


def binary(tris, count=None, header=b"mps-gen test corpus"):
    out = bytearray(header.ljust(80, b" ")[:80])
    out += struct.pack("<I", len(tris) if count is None else count)
    for t in tris:
        out += struct.pack("<3f", *normal(t))
        for p in t:
            out += struct.pack("<3f", *p)
        out += struct.pack("<H", 0)
    return bytes(out)


def ascii(tris, name="box"):
    lines = ["solid " + name]
    for t in tris:
        n = normal(t)
        lines.append("  facet normal %r %r %r" % tuple(n))
        lines.append("    outer loop")
        for p in t:
            lines.append("      vertex %r %r %r" % tuple(p))
        lines.append("    endloop")
        lines.append("  endfacet")
    lines.append("endsolid " + name)
    return ("\n".join(lines) + "\n").encode()


def flip(t):
    return (t[0], t[2], t[1])


def write(name, data):
    with open(os.path.join(HERE, name), "wb") as f:
        f.write(data)


def main():
    good = box()
    write("good-box.stl", ascii(good))
    write("good-box-binary.stl", binary(good))
    # The box in millimetres (needs --scale 0.001).
    mm_lo = tuple(1000 * x for x in LO)
    mm_hi = tuple(1000 * x for x in HI)
    write("box-mm.stl", binary(box(mm_lo, mm_hi)))

    # Reading defects.
    full = binary(good)
    write("truncated.stl", full[: 84 + 50 * 5 + 20])
    text = ascii(good).decode()
    write("bad-number.stl", text.replace("vertex 1.0 0.25 0.0", "vertex 1.0 0.2.5 0.0", 1).encode())
    write("zero-triangles.stl", binary([]))
    write("empty.stl", b"")
    nan = bytearray(full)
    # Triangle 3, vertex 2, y.
    off = 84 + 50 * 2 + 12 + 12 + 4
    nan[off : off + 4] = struct.pack("<f", float("nan"))
    write("nan.stl", bytes(nan))
    write("lying-count.stl", binary(good, count=4_000_000_000))

    # Geometry defects.
    write("open-deck.stl", binary(box(skip=("z_max",))))
    # A half hull y >= 0, open at its symmetry plane y = 0.
    half_lo = (LO[0], 0.0, LO[2])
    write("half-hull.stl", binary(box(half_lo, HI, skip=("y_min",))))
    # The half hull open at y = 0 and at the deck.
    write("half-open-deck.stl", binary(box(half_lo, HI, skip=("y_min", "z_max"))))
    write("flipped-normals.stl", binary([flip(t) for t in good]))
    mixed = list(good)
    mixed[7] = flip(mixed[7])
    write("mixed-orientation.stl", binary(mixed))
    # Duplicate and degenerate triangles on a good box: a same-facing copy,
    # an opposite-facing pair, a triangle with a repeated vertex.
    a, b = corner(0), corner(1)
    extra = [good[0], good[5], flip(good[5]), (a, a, b)]
    write("duplicates-degenerate.stl", binary(good + extra))


if __name__ == "__main__":
    main()
