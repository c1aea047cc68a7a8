//! The lattice generator of mps-gen: body-fitted wall and dummy particles
//! (and optionally the interior) of a closed triangle mesh, and the tank
//! walls and fluid blocks of a case in the same particle-set format.
//!
//! The lattice points are `origin + (k + 1/2) dp` (k integer on each
//! axis), as the fluid solver places its particles at the cell centres
//! `tank.min + (k + 1/2) dp`: with `origin = tank.min` the body's lattice
//! and the fluid's are one.
//!
//! 1. **Inside test**: the winding number along lattice rows (parallel to
//!    x). Every triangle is projected on the (y, z) plane and rasterised
//!    onto the rows it covers; a row crossing counts +1 where the surface
//!    faces +x and -1 where it faces -x, and a point is inside when the
//!    crossings beyond it along +x sum to more than zero. Edge functions
//!    are evaluated with the edge's endpoints in a fixed order and ties are
//!    broken by a top-left rule (a symbolic perturbation of the row), so a
//!    row through an edge or vertex shared by several triangles is counted
//!    once: the count is exact for a closed, consistently oriented mesh,
//!    whatever the alignment of mesh and lattice. No point query is needed
//!    for this (a row costs a sort of its crossings), so it scales to
//!    large lattices. The unit tests compare it with parry3d-f64's
//!    `contains_local_point` on a mesh built with `TriMeshFlags::ORIENTED`.
//! 2. **Distances**: for every inside point, parry3d-f64's nearest-point
//!    query bounded by `layers dp` (deeper points are rejected by the BVH
//!    early). The layer is `floor(d / dp)`: 0 is the wall, 1 to layers - 1
//!    dummy, deeper the interior (kind 3, with `fill`). The normal is the
//!    outward normal of the face holding the nearest surface point, or,
//!    when that point is on an edge or a vertex, the unit vector from the
//!    particle to it; the sign parry's
//!    pseudo-normals give is compared with the winding number and
//!    disagreements are reported (they mean a self-intersecting mesh).
//! 3. **Body fitting**: each wall particle is moved along its normal to the
//!    depth `snap_depth dp` below the surface (default 0.5 dp: the wall
//!    particle then stands for the cell between the surface and the dummy
//!    layer, as the tank's wall particles sit half a spacing outside its
//!    inner faces; 0 puts them on the surface), if the move is at most
//!    0.5 dp and leaves the particle at least 0.5 dp from every other
//!    particle; candidates move in order of their move's length, so the
//!    minimum spacing of the set is at least 0.5 dp by construction. Dummy
//!    and interior particles stay on the lattice. The report gives the
//!    moves made and refused and the minimum spacing found.
//! 4. **Wall areas**: each wall particle's share of the mesh's surface, as
//!    an outward area vector (the set's `area` array; see `wall_areas`):
//!    the force of Eq. 24 on a curved hull, where dp^2 a particle along its
//!    normal carries too little: the KVLCC2-like hull at dp = 0.05, in
//!    hydrostatic pressure carried to its face, gets 89.8 % of its
//!    weight with dp^2 and 100.0 % with the areas (99.9 % at 0.025).

use crate::case::{Case, CaseError};
use crate::particle_set::{kind, ParticleSet};
use crate::scene::Scene;
use crate::stl::Mesh;
use parry3d_f64::math::Vector;
use parry3d_f64::query::PointQueryWithLocation;
use parry3d_f64::shape::{TriMesh, TriMeshFlags, TrianglePointLocation};
use rayon::prelude::*;
use std::collections::HashMap;
use std::path::Path;

/// What to generate.
#[derive(Clone, Debug, PartialEq)]
pub struct Options {
    /// Lattice spacing (m).
    pub dp: f64,
    /// Wall + dummy layers.
    pub layers: usize,
    /// Also the interior below the dummy layers (kind 3).
    pub fill: bool,
    /// Lattice points are `origin + (k + 1/2) dp`.
    pub origin: [f64; 3],
    /// Written to the `body` array.
    pub body: u32,
    /// Depth below the surface, in dp, that wall particles are moved to;
    /// None keeps them on the lattice.
    pub snap_depth: Option<f64>,
}

impl Options {
    /// Defaults: 4 layers (the fluid solver's tank layers in 3D), no fill,
    /// origin 0, body 0, walls snapped to 0.5 dp below the surface.
    pub fn new(dp: f64) -> Self {
        Options {
            dp,
            layers: 4,
            fill: false,
            origin: [0.0; 3],
            body: 0,
            snap_depth: Some(0.5),
        }
    }
}

/// What the generator did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Report {
    /// Lattice points along each axis (the mesh's bounding box and a
    /// margin).
    pub lattice: [usize; 3],
    /// The first lattice point.
    pub lattice_min: [f64; 3],
    /// Lattice points inside the mesh (whatever their layer).
    pub inside: usize,
    /// Particles by kind (fluid, wall, dummy, interior).
    pub counts: [usize; 4],
    /// Wall particles moved onto their snap depth.
    pub snapped: usize,
    /// Moves refused because they would put two particles closer than
    /// 0.5 dp.
    pub snap_refused: usize,
    /// Moves not made because they were longer than 0.5 dp (with a snap
    /// depth other than 0.5).
    pub snap_too_far: usize,
    /// The longest move (m).
    pub max_move: f64,
    /// The smallest distance between two particles (m); dp when nothing
    /// moved; infinite with fewer than two particles.
    pub min_spacing: f64,
    /// Inside points whose parry pseudo-normal sign says outside.
    pub sign_disagreements: usize,
    /// Points of negative winding number (inverted parts): left out.
    pub negative_winding: usize,
    /// Nearest-point queries made.
    pub queries: usize,
    /// Signed volume of the mesh (m^3).
    pub mesh_volume: f64,
    /// The mesh's surface area (m^2), shared among the wall particles.
    pub mesh_area: f64,
    /// Mesh area (m^2) that found no wall particle within 3 dp (see
    /// [`generate`]'s wall areas); zero on a closed hull.
    pub unassigned_area: f64,
}

/// Lattice points allowed in the bounding box.
pub const MAX_LATTICE: f64 = 1e9;

/// Particles allowed in one set (estimated from the mesh's volume or area
/// before generating).
pub const MAX_PARTICLES: f64 = 1e8;

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    let d = sub(a, b);
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}

/// The (y, z) edge function of the directed edge u -> v at q, evaluated with
/// the endpoints in a fixed order, and whether an edge point counts (top-left
/// rule: a perturbation of q by (e, e d) with 0 < d << 1).
fn edge_fn(u: [f64; 2], v: [f64; 2], q: [f64; 2]) -> (f64, bool) {
    let orient =
        |a: [f64; 2], b: [f64; 2]| (b[0] - a[0]) * (q[1] - a[1]) - (b[1] - a[1]) * (q[0] - a[0]);
    let e = if (u[0], u[1]) < (v[0], v[1]) {
        orient(u, v)
    } else {
        -orient(v, u)
    };
    let d = [v[0] - u[0], v[1] - u[1]];
    (e, d[1] < 0.0 || (d[1] == 0.0 && d[0] > 0.0))
}

/// The lattice index range covering [lo, hi] on one axis, with a margin.
fn index_range(lo: f64, hi: f64, o: f64, dp: f64, margin: i64) -> (i64, i64) {
    (
        ((lo - o) / dp - 0.5).floor() as i64 - margin,
        ((hi - o) / dp - 0.5).ceil() as i64 + margin,
    )
}

/// The lattice's rows: per (j, k), the sorted (x, sign) crossings.
struct Rows {
    k0: [i64; 3],
    n: [usize; 3],
    crossings: Vec<Vec<(f64, i8)>>,
}

fn rasterise(mesh: &Mesh, opts: &Options, k0: [i64; 3], n: [usize; 3]) -> Rows {
    let (o, dp) = (opts.origin, opts.dp);
    let mut crossings: Vec<Vec<(f64, i8)>> = vec![Vec::new(); n[1] * n[2]];
    for t in 0..mesh.triangles.len() {
        let [a, b, c] = mesh.corners(t);
        let p2 = |p: [f64; 3]| [p[1], p[2]];
        let (pa, mut pb, mut pc) = (p2(a), p2(b), p2(c));
        let (xa, mut xb, mut xc) = (a[0], b[0], c[0]);
        let area = (pb[0] - pa[0]) * (pc[1] - pa[1]) - (pb[1] - pa[1]) * (pc[0] - pa[0]);
        if area == 0.0 || !area.is_finite() {
            continue;
        }
        let sign: i8 = if area > 0.0 { 1 } else { -1 };
        if area < 0.0 {
            std::mem::swap(&mut pb, &mut pc);
            std::mem::swap(&mut xb, &mut xc);
        }
        let ylo = pa[0].min(pb[0]).min(pc[0]);
        let yhi = pa[0].max(pb[0]).max(pc[0]);
        let zlo = pa[1].min(pb[1]).min(pc[1]);
        let zhi = pa[1].max(pb[1]).max(pc[1]);
        let j_lo = ((((ylo - o[1]) / dp - 0.5).ceil() as i64).max(k0[1])) - k0[1];
        let j_hi =
            ((((yhi - o[1]) / dp - 0.5).floor() as i64).min(k0[1] + n[1] as i64 - 1)) - k0[1];
        let k_lo = ((((zlo - o[2]) / dp - 0.5).ceil() as i64).max(k0[2])) - k0[2];
        let k_hi =
            ((((zhi - o[2]) / dp - 0.5).floor() as i64).min(k0[2] + n[2] as i64 - 1)) - k0[2];
        for kk in k_lo..=k_hi {
            let z = o[2] + ((kk + k0[2]) as f64 + 0.5) * dp;
            for jj in j_lo..=j_hi {
                let y = o[1] + ((jj + k0[1]) as f64 + 0.5) * dp;
                let q = [y, z];
                let (ea, ta) = edge_fn(pb, pc, q);
                let (eb, tb) = edge_fn(pc, pa, q);
                let (ec, tc) = edge_fn(pa, pb, q);
                let inside = |e: f64, t: bool| e > 0.0 || (e == 0.0 && t);
                if inside(ea, ta) && inside(eb, tb) && inside(ec, tc) {
                    let w = ea + eb + ec;
                    let x = if w > 0.0 {
                        (ea * xa + eb * xb + ec * xc) / w
                    } else {
                        xa
                    };
                    crossings[jj as usize + n[1] * kk as usize].push((x, sign));
                }
            }
        }
    }
    crossings
        .par_iter_mut()
        .for_each(|r| r.sort_by(|a, b| a.0.total_cmp(&b.0)));
    Rows { k0, n, crossings }
}

/// The winding number at each lattice point of a row.
fn row_winding<'a>(
    row: &'a [(f64, i8)],
    xs: impl Iterator<Item = f64> + 'a,
) -> impl Iterator<Item = i32> + 'a {
    let total: i32 = row.iter().map(|c| c.1 as i32).sum();
    let mut passed = 0i32;
    let mut at = 0usize;
    xs.map(move |x| {
        while at < row.len() && row[at].0 <= x {
            passed += row[at].1 as i32;
            at += 1;
        }
        total - passed
    })
}

/// One particle before body fitting.
#[derive(Clone, Copy)]
struct Candidate {
    pos: [f64; 3],
    kind: u8,
    normal: [f64; 3],
    /// Nearest surface point and distance (walls and dummies).
    near: [f64; 3],
    d: f64,
}

fn unit(v: [f64; 3]) -> Option<[f64; 3]> {
    let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    (l > 0.0 && l.is_finite()).then(|| v.map(|x| x / l))
}

fn is_face(loc: &TrianglePointLocation) -> bool {
    matches!(
        loc,
        TrianglePointLocation::OnFace(..) | TrianglePointLocation::OnSolid
    )
}

/// The parry mesh of the non-degenerate triangles, and their unit normals.
fn parry_mesh(mesh: &Mesh) -> Result<(TriMesh, Vec<[f64; 3]>), String> {
    let mut idx = Vec::new();
    let mut normals = Vec::new();
    let thr = mesh.area_threshold();
    for t in 0..mesh.triangles.len() {
        if mesh.is_degenerate(t, thr) {
            continue;
        }
        if let Some(n) = unit(mesh.area_vector(t)) {
            idx.push(mesh.triangles[t]);
            normals.push(n);
        }
    }
    if idx.is_empty() {
        return Err("the mesh has no triangle of non-zero area".into());
    }
    let verts: Vec<Vector> = mesh
        .vertices
        .iter()
        .map(|p| Vector::new(p[0], p[1], p[2]))
        .collect();
    let tm = TriMesh::with_flags(verts, idx, TriMeshFlags::ORIENTED)
        .map_err(|e| format!("cannot build the distance structure: {e:?}"))?;
    Ok((tm, normals))
}

/// Generates the particles of a closed, outward-oriented mesh (check it
/// first with [`Mesh::check`]).
pub fn generate(mesh: &Mesh, opts: &Options) -> Result<(ParticleSet, Report), String> {
    let dp = opts.dp;
    if !(dp.is_finite() && dp > 0.0) {
        return Err(format!("dp = {dp} is not a positive spacing"));
    }
    if opts.layers == 0 {
        return Err("layers must be at least 1 (the wall layer)".into());
    }
    if opts.origin.iter().any(|x| !x.is_finite()) {
        return Err("the lattice origin is not finite".into());
    }
    if let Some(s) = opts.snap_depth {
        if !(s.is_finite() && (0.0..=1.0).contains(&s)) {
            return Err(format!("the snap depth {s} dp is outside [0, 1]"));
        }
    }
    if mesh.triangles.is_empty() {
        return Err("the mesh has no triangles".into());
    }
    let (lo, hi) = mesh.bbox();
    if (0..3).any(|a| !(lo[a].is_finite() && hi[a].is_finite())) {
        return Err("the mesh has non-finite coordinates".into());
    }
    if (0..3).any(|a| {
        ((lo[a] - opts.origin[a]) / dp)
            .abs()
            .max(((hi[a] - opts.origin[a]) / dp).abs())
            > 1e15
    }) {
        return Err(format!(
            "the lattice origin {:?} is more than 1e15 dp from the mesh: give an --origin near it",
            opts.origin
        ));
    }
    let mut k0 = [0i64; 3];
    let mut n = [0usize; 3];
    let mut total = 1.0f64;
    for a in 0..3 {
        let span = (hi[a] - lo[a]) / dp;
        if !span.is_finite() || span > MAX_LATTICE {
            total = f64::INFINITY;
            break;
        }
        let (k_lo, k_hi) = index_range(lo[a], hi[a], opts.origin[a], dp, 1);
        k0[a] = k_lo;
        n[a] = (k_hi - k_lo + 1) as usize;
        total *= n[a] as f64;
    }
    if total > MAX_LATTICE {
        return Err(format!(
            "dp = {dp} m puts {total:.3e} lattice points in the mesh's bounding box (extent {:.4} x {:.4} x {:.4} m; at most {MAX_LATTICE:e}): use a larger dp, or --scale 0.001 if the hull is in millimetres",
            hi[0] - lo[0],
            hi[1] - lo[1],
            hi[2] - lo[2]
        ));
    }
    // The particles to expect (each costs about 100 bytes while made).
    let expect = if opts.fill {
        mesh.signed_volume().abs() / dp.powi(3)
    } else {
        surface_area(mesh) * opts.layers as f64 / (dp * dp)
    };
    if expect > MAX_PARTICLES {
        return Err(format!(
            "dp = {dp} m would make about {expect:.3e} particles (at most {MAX_PARTICLES:e}): use a larger dp{}",
            if opts.fill { " or leave out --fill" } else { "" }
        ));
    }
    let (tm, face_normals) = parry_mesh(mesh)?;
    let rows = rasterise(mesh, opts, k0, n);
    let o = opts.origin;
    let coord = |a: usize, k: i64| o[a] + ((k + rows.k0[a]) as f64 + 0.5) * dp;
    let band = opts.layers as f64 * dp;
    let layer_of = |d: f64| (d / dp + 1e-9).floor() as usize;

    struct RowOut {
        parts: Vec<Candidate>,
        inside: usize,
        negative: usize,
        disagree: usize,
        queries: usize,
    }
    let outs: Vec<RowOut> = (0..rows.n[1] * rows.n[2])
        .into_par_iter()
        .map(|r| {
            let (jj, kk) = ((r % rows.n[1]) as i64, (r / rows.n[1]) as i64);
            let (y, z) = (coord(1, jj), coord(2, kk));
            let mut out = RowOut {
                parts: Vec::new(),
                inside: 0,
                negative: 0,
                disagree: 0,
                queries: 0,
            };
            let row = &rows.crossings[r];
            if row.is_empty() {
                return out;
            }
            let xs = (0..rows.n[0] as i64).map(|i| coord(0, i));
            for (i, w) in row_winding(row, xs).enumerate() {
                if w < 0 {
                    out.negative += 1;
                }
                if w <= 0 {
                    continue;
                }
                out.inside += 1;
                let p = [coord(0, i as i64), y, z];
                let pv = Vector::new(p[0], p[1], p[2]);
                out.queries += 1;
                let hit = tm.project_local_point_and_get_location_with_max_dist(pv, false, band);
                let (kind_, near, d, tri, on_face, parry_inside) = match hit {
                    Some((proj, (tri, loc))) => {
                        let q = [proj.point.x, proj.point.y, proj.point.z];
                        let d = dist(p, q);
                        let l = layer_of(d);
                        let k = if l == 0 {
                            kind::WALL
                        } else if l < opts.layers {
                            kind::DUMMY
                        } else {
                            kind::INTERIOR
                        };
                        (k, q, d, tri, is_face(&loc), proj.is_inside)
                    }
                    None => {
                        if !opts.fill {
                            continue;
                        }
                        out.queries += 1;
                        let (proj, (tri, loc)) = tm.project_local_point_and_get_location(pv, false);
                        let q = [proj.point.x, proj.point.y, proj.point.z];
                        (kind::INTERIOR, q, dist(p, q), tri, is_face(&loc), true)
                    }
                };
                if kind_ == kind::INTERIOR && !opts.fill {
                    continue;
                }
                if !parry_inside && d > 1e-9 * dp {
                    out.disagree += 1;
                }
                // The face's normal where the nearest point is inside a
                // face; towards the edge or vertex otherwise.
                let face = face_normals.get(tri as usize).copied().unwrap_or([0.0; 3]);
                let normal = if on_face || d <= 1e-9 * dp {
                    face
                } else {
                    match unit(sub(near, p)) {
                        // On an edge between coplanar faces: the face's.
                        Some(u)
                            if u[0] * face[0] + u[1] * face[1] + u[2] * face[2] < 1.0 - 1e-12 =>
                        {
                            u
                        }
                        _ => face,
                    }
                }
                .map(|x| x + 0.0);
                out.parts.push(Candidate {
                    pos: p,
                    kind: kind_,
                    normal,
                    near,
                    d,
                });
            }
            out
        })
        .collect();

    let mut rep = Report {
        lattice: n,
        lattice_min: [coord(0, 0), coord(1, 0), coord(2, 0)],
        mesh_volume: mesh.signed_volume(),
        min_spacing: f64::INFINITY,
        ..Default::default()
    };
    let mut parts: Vec<Candidate> = Vec::new();
    for o in outs {
        rep.inside += o.inside;
        rep.negative_winding += o.negative;
        rep.sign_disagreements += o.disagree;
        rep.queries += o.queries;
        parts.extend(o.parts);
    }
    // Walls, then dummies, then the interior; lattice order within each.
    parts.sort_by_key(|c| c.kind);
    snap(&mut parts, opts, &mut rep);

    let mut set = ParticleSet::new(dp);
    for c in &parts {
        set.push(c.pos, c.kind, c.normal, opts.body);
        rep.counts[c.kind as usize] += 1;
    }
    let (area, unassigned) = wall_areas(mesh, &set);
    rep.unassigned_area = unassigned;
    rep.mesh_area = surface_area(mesh);
    set.area = Some(area);
    Ok((set, rep))
}

/// The mesh's surface area (m^2).
fn surface_area(mesh: &Mesh) -> f64 {
    (0..mesh.triangles.len())
        .map(|t| {
            let a = mesh.area_vector(t);
            0.5 * (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
        })
        .sum()
}

/// Each wall particle's share of the mesh's surface as an outward area
/// vector (m^2; zero for the other kinds), for the force of Eq. 24: every
/// triangle is cut into m^2 equal sub-triangles (edges at most dp/2), and
/// each sub-triangle's area vector goes to the wall particle nearest its
/// centroid. The wall layer is the lattice points within dp inside the
/// surface, one per dp^2 of a flat face whatever its slope, but fewer on a
/// convex curve (the layer's mid-surface is smaller than the face, by about
/// dp / 2R on a radius R): there dp^2 along the normal under-counts the
/// surface, so a hull's bilges, bow and stern carry too little pressure;
/// and a particle whose nearest face is the flat bottom may stand for a
/// piece of the bilge as well, which the vector sum tilts correctly. The
/// vectors sum to zero over a closed mesh (no net force from a uniform
/// pressure), less what found no wall particle within 3 dp (its area is
/// returned, m^2).
fn wall_areas(mesh: &Mesh, set: &ParticleSet) -> (Vec<[f64; 3]>, f64) {
    let dp = set.dp;
    let walls: Vec<usize> = (0..set.len())
        .filter(|&i| set.kind[i] == kind::WALL)
        .collect();
    let pts: Vec<[f64; 3]> = walls.iter().map(|&i| set.pos[i]).collect();
    let grid = crate::coupling::PointGrid::new(&pts, dp);
    let shares: Vec<Vec<(usize, [f64; 3])>> = (0..mesh.triangles.len())
        .into_par_iter()
        .map(|t| {
            let [a, b, c] = mesh.corners(t);
            let av = mesh.area_vector(t);
            let longest = [dist(a, b), dist(b, c), dist(c, a)]
                .into_iter()
                .fold(0.0, f64::max);
            let m = ((longest / (0.5 * dp)).ceil() as usize).clamp(1, 4096);
            // area_vector is twice the area.
            let piece = av.map(|x| 0.5 * x / (m * m) as f64);
            let at = |u: f64, v: f64| -> [f64; 3] {
                std::array::from_fn(|k| a[k] + u * (b[k] - a[k]) + v * (c[k] - a[k]))
            };
            let mut out = Vec::new();
            let mut give = |x: [f64; 3]| {
                let near = grid
                    .nearest(&pts, &x, 1)
                    .filter(|&(_, d2)| d2 <= dp * dp)
                    .or_else(|| grid.nearest(&pts, &x, 3));
                out.push((near.map_or(usize::MAX, |(w, _)| w), piece));
            };
            let mf = m as f64;
            for i in 0..m {
                for j in 0..m - i {
                    let (u, v) = (i as f64, j as f64);
                    give(at((u + 1.0 / 3.0) / mf, (v + 1.0 / 3.0) / mf));
                    if i + j + 1 < m {
                        give(at((u + 2.0 / 3.0) / mf, (v + 2.0 / 3.0) / mf));
                    }
                }
            }
            out
        })
        .collect();
    let mut area = vec![[0.0; 3]; set.len()];
    let mut lost = 0.0;
    for (w, a) in shares.into_iter().flatten() {
        match walls.get(w) {
            Some(&i) => (0..3).for_each(|k| area[i][k] += a[k]),
            None => lost += (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt(),
        }
    }
    (area, lost)
}

/// Moves wall particles to their snap depth where spacing allows (see the
/// module doc), and measures the minimum spacing.
fn snap(parts: &mut [Candidate], opts: &Options, rep: &mut Report) {
    let dp = opts.dp;
    let o = opts.origin;
    let cell = |p: [f64; 3]| -> [i64; 3] { [0, 1, 2].map(|a| ((p[a] - o[a]) / dp).floor() as i64) };
    let min_gap = 0.5 * dp;
    if parts.len() >= 2 {
        rep.min_spacing = dp;
    }
    let Some(depth) = opts.snap_depth else { return };
    // Only particles within reach of a moved wall particle matter.
    let reach = 3.0 * dp;
    let mut grid: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
    for (i, c) in parts.iter().enumerate() {
        if c.kind == kind::WALL || c.d < reach {
            grid.entry(cell(c.pos)).or_default().push(i as u32);
        }
    }
    let mut order: Vec<(f64, u32)> = parts
        .iter()
        .enumerate()
        .filter(|(_, c)| c.kind == kind::WALL)
        .map(|(i, c)| ((c.d - depth * dp).abs(), i as u32))
        .collect();
    order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut moved = Vec::new();
    for &(len, i) in &order {
        let c = parts[i as usize];
        if len <= 1e-12 * dp {
            continue;
        }
        if len > 0.5 * dp + 1e-12 * dp || c.normal == [0.0; 3] {
            rep.snap_too_far += 1;
            continue;
        }
        let t = [0, 1, 2].map(|a| c.near[a] - depth * dp * c.normal[a]);
        let ct = cell(t);
        let mut clear = true;
        'scan: for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    if let Some(v) = grid.get(&[ct[0] + dx, ct[1] + dy, ct[2] + dz]) {
                        for &j in v {
                            if j != i && dist(parts[j as usize].pos, t) < min_gap {
                                clear = false;
                                break 'scan;
                            }
                        }
                    }
                }
            }
        }
        if !clear {
            rep.snap_refused += 1;
            continue;
        }
        let old = cell(c.pos);
        if old != ct {
            if let Some(v) = grid.get_mut(&old) {
                v.retain(|&j| j != i);
            }
            grid.entry(ct).or_default().push(i);
        }
        rep.max_move = rep.max_move.max(dist(c.pos, t));
        parts[i as usize].pos = t;
        rep.snapped += 1;
        moved.push(i);
    }
    for &i in &moved {
        let p = parts[i as usize].pos;
        let ct = cell(p);
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    if let Some(v) = grid.get(&[ct[0] + dx, ct[1] + dy, ct[2] + dz]) {
                        for &j in v {
                            if j != i {
                                rep.min_spacing =
                                    rep.min_spacing.min(dist(parts[j as usize].pos, p));
                            }
                        }
                    }
                }
            }
        }
    }
}

/// The tank walls and fluid blocks of a case, as the fluid solver builds
/// them ([`Scene::build`]), as a particle set: fluid (kind 0, normal 0),
/// wall and dummy particles with the unit normal towards the tank's inner
/// box (into the fluid). 2D cases have z = 0.
pub fn scene_set(case: &Case, path: &Path, body: u32) -> Result<ParticleSet, CaseError> {
    if case.tank.is_none() || case.dp() <= 0.0 {
        return Err(CaseError {
            file: path.to_owned(),
            field: "tank".into(),
            message: "the case has no tank and fluid (a structure-only case): there are no tank particles to make".into(),
        });
    }
    match case.simulation.dimension {
        2 => scene_set_d::<2>(case, path, body),
        _ => scene_set_d::<3>(case, path, body),
    }
}

fn scene_set_d<const D: usize>(
    case: &Case,
    path: &Path,
    body: u32,
) -> Result<ParticleSet, CaseError> {
    let scene = Scene::<D>::build(case, path)?;
    let dp = case.dp();
    let tmin = &case.tank().min;
    let p = &scene.particles;
    let mut set = ParticleSet::new(dp);
    for i in 0..p.len() {
        let mut pos = [0.0; 3];
        let mut n = [0.0; 3];
        for a in 0..D {
            pos[a] = p.pos[i][a];
            let lo = tmin[a];
            let hi = tmin[a] + scene.cells[a] as f64 * dp;
            n[a] = pos[a].clamp(lo, hi) - pos[a];
        }
        let k = p.kind[i] as u8;
        let normal = if k == kind::FLUID {
            [0.0; 3]
        } else {
            unit(n).unwrap_or([0.0; 3])
        };
        set.push(pos, k, normal, body);
    }
    Ok(set)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stl::{box_mesh, icosphere};
    use parry3d_f64::query::PointQuery;

    /// Inside by the row winding number, for points on a lattice.
    fn winding_inside(mesh: &Mesh, dp: f64, origin: [f64; 3]) -> Vec<([f64; 3], bool)> {
        let opts = Options {
            origin,
            ..Options::new(dp)
        };
        let (lo, hi) = mesh.bbox();
        let mut k0 = [0; 3];
        let mut n = [0; 3];
        for a in 0..3 {
            let (l, h) = index_range(lo[a], hi[a], origin[a], dp, 1);
            k0[a] = l;
            n[a] = (h - l + 1) as usize;
        }
        let rows = rasterise(mesh, &opts, k0, n);
        let c = |a: usize, k: usize| origin[a] + ((k as i64 + k0[a]) as f64 + 0.5) * dp;
        let mut out = Vec::new();
        for kk in 0..n[2] {
            for jj in 0..n[1] {
                let row = &rows.crossings[jj + n[1] * kk];
                for (i, w) in row_winding(row, (0..n[0]).map(|i| c(0, i))).enumerate() {
                    out.push(([c(0, i), c(1, jj), c(2, kk)], w > 0));
                }
            }
        }
        out
    }

    #[test]
    fn winding_matches_parry_and_the_analytic_inside() {
        // Lattice rows through the box's edges and vertices (origin on the
        // faces minus half a spacing) and through nothing special.
        let boxm = box_mesh([0.0, 0.0, 0.0], [1.0, 0.5, 0.25]);
        let sphere = icosphere([0.1, -0.05, 0.02], 0.4, 3);
        for (mesh, name) in [(&boxm, "box"), (&sphere, "sphere")] {
            let (tm, _) = parry_mesh(mesh).unwrap();
            for origin in [[-0.025, -0.025, -0.025], [0.0113, 0.0071, -0.0029]] {
                let mut disagree = 0;
                let pts = winding_inside(mesh, 0.05, origin);
                for (p, inside) in &pts {
                    let parry = tm.contains_local_point(Vector::new(p[0], p[1], p[2]));
                    let on_surface =
                        tm.distance_to_local_point(Vector::new(p[0], p[1], p[2]), false) < 1e-12;
                    if parry != *inside && !on_surface {
                        disagree += 1;
                    }
                    if name == "box" && !on_surface {
                        let exact = (0..3).all(|a| p[a] > 0.0 && p[a] < [1.0, 0.5, 0.25][a]);
                        assert_eq!(*inside, exact, "box at {p:?}");
                    }
                }
                assert_eq!(
                    disagree,
                    0,
                    "{name}, origin {origin:?}, {} points",
                    pts.len()
                );
            }
        }
    }

    fn octahedron(c: [f64; 3], r: f64) -> Mesh {
        let mut v = Vec::new();
        for a in 0..3 {
            for sgn in [1.0, -1.0] {
                let mut p = c;
                p[a] += sgn * r;
                v.push(p);
            }
        }
        // Vertices: 0 +x, 1 -x, 2 +y, 3 -y, 4 +z, 5 -z.
        let mut t = Vec::new();
        for (x, y, z) in [
            (0, 2, 4),
            (0, 4, 3),
            (0, 3, 5),
            (0, 5, 2),
            (1, 4, 2),
            (1, 3, 4),
            (1, 5, 3),
            (1, 2, 5),
        ] {
            t.push([x, y, z]);
        }
        Mesh {
            vertices: v,
            triangles: t,
        }
    }

    #[test]
    fn rows_through_shared_vertices_and_edges_count_once() {
        // Rows at (k + 1/2) 0.1 pass exactly through the apexes and the
        // equator vertices of the octahedron, and along the edges and faces
        // of the box.
        let dp = 0.1;
        let oct = octahedron([0.05, 0.05, 0.05], 0.3);
        assert!(oct.check().problem().is_none());
        let boxm = box_mesh([0.05, 0.05, 0.05], [0.85, 0.45, 0.25]);
        for m in [&oct, &boxm] {
            let opts = Options::new(dp);
            let (lo, hi) = m.bbox();
            let mut k0 = [0; 3];
            let mut n = [0; 3];
            for a in 0..3 {
                let (l, h) = index_range(lo[a], hi[a], 0.0, dp, 1);
                k0[a] = l;
                n[a] = (h - l + 1) as usize;
            }
            let rows = rasterise(m, &opts, k0, n);
            let mut crossed = 0;
            for r in &rows.crossings {
                // Crossings at one x (a tangent row) are passed together.
                let mut w = 0;
                for (k, c) in r.iter().enumerate().rev() {
                    w += c.1 as i32;
                    if k == 0 || r[k - 1].0 != c.0 {
                        assert!((0..=1).contains(&w), "winding {w} in a row {r:?}");
                    }
                }
                assert_eq!(w, 0, "{r:?}");
                crossed += r.len();
            }
            assert!(crossed > 0);
        }
        // The row through both apexes: one crossing at each.
        let pts = winding_inside(&oct, dp, [0.0; 3]);
        for (p, inside) in pts {
            let l1 = (p[0] - 0.05).abs() + (p[1] - 0.05).abs() + (p[2] - 0.05).abs();
            if (l1 - 0.3).abs() > 1e-9 {
                assert_eq!(inside, l1 < 0.3, "{p:?}");
            }
        }
    }

    #[test]
    fn rough_star_shaped_meshes_agree_with_parry() {
        // A sphere with its vertices pushed in and out along their radius:
        // rough, but star-shaped, so never self-intersecting: the winding
        // number and parry's pseudo-normal signs must agree everywhere.
        let mut seed = 7u64;
        for round in 0..20 {
            let mut m = icosphere([0.0; 3], 0.5, 2);
            for v in m.vertices.iter_mut() {
                seed = seed
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let f = 1.0
                    + 0.8 * (((seed >> 33) % 1000) as f64 / 1000.0 - 0.5) * (round as f64 / 10.0);
                *v = v.map(|x| x * f);
            }
            let opts = Options {
                fill: round % 2 == 0,
                ..Options::new(0.05)
            };
            let (set, rep) = generate(&m, &opts).unwrap();
            assert!(set.validate().is_ok());
            assert!(rep.min_spacing >= 0.5 * 0.05 || set.len() < 2);
            assert_eq!(
                (rep.sign_disagreements, rep.negative_winding),
                (0, 0),
                "round {round}"
            );
            assert!(rep.inside > 0);
        }
    }

    #[test]
    fn refuses_far_origins_and_huge_lattices() {
        let m = box_mesh([0.0; 3], [1.0; 3]);
        let far = Options {
            origin: [1e300, 0.0, 0.0],
            ..Options::new(0.1)
        };
        assert!(generate(&m, &far).unwrap_err().contains("origin"));
        assert!(generate(&m, &Options::new(1e-4))
            .unwrap_err()
            .contains("lattice points"));
        assert!(generate(&m, &Options::new(f64::NAN)).is_err());
        let fill = Options {
            fill: true,
            ..Options::new(0.002)
        };
        assert!(generate(&m, &fill)
            .unwrap_err()
            .contains("leave out --fill"));
    }

    #[test]
    fn overlapping_shells_fill_their_union_and_are_reported() {
        // Two boxes, one mesh, overlapping: the winding number is 2 in the
        // overlap (still inside); parry's nearest face there is the other
        // box's, facing the wrong way: reported as disagreements.
        let mut m = box_mesh([0.0; 3], [1.0, 0.5, 0.5]);
        let b = box_mesh([0.5, 0.0, 0.0], [1.5, 0.5, 0.5]);
        let off = m.vertices.len() as u32;
        m.vertices.extend(b.vertices);
        m.triangles
            .extend(b.triangles.iter().map(|t| t.map(|i| i + off)));
        let opts = Options {
            fill: true,
            ..Options::new(0.05)
        };
        let (set, rep) = generate(&m, &opts).unwrap();
        assert_eq!(rep.inside, 30 * 10 * 10, "the union's lattice points");
        assert_eq!(set.len(), 30 * 10 * 10);
        assert!(rep.sign_disagreements > 0);
    }

    /// The wall areas of a sphere half in water: a closed surface, so the
    /// area vectors sum to zero and their sizes to the mesh's area; the
    /// hydrostatic pressure at each wall particle's face (half a dp out
    /// along its normal, as `face_pressure`) times its area vector is
    /// Archimedes' force. Tolerance 1 %: what the areas gave on the
    /// KVLCC2-like hull (0.03 % at dp = 0.05, 4 cells across the draft);
    /// measured +0.62 % on this sphere of 5 dp radius, where dp^2 along
    /// the normal misses by -12.6 % (asserted beyond 5 %: the convex curve).
    #[test]
    fn wall_areas_tile_the_mesh_and_carry_archimedes_force() {
        let (r, dp) = (0.25, 0.05);
        let m = icosphere([0.0; 3], r, 4);
        let (set, rep) = generate(&m, &Options::new(dp)).unwrap();
        let area = set.area.as_ref().expect("mps-gen measures the areas");
        assert_eq!(rep.unassigned_area, 0.0);
        let mut sum = [0.0; 3];
        let mut size = 0.0;
        for (i, a) in area.iter().enumerate() {
            if set.kind[i] != kind::WALL {
                assert_eq!(*a, [0.0; 3], "only wall particles carry area");
            }
            (0..3).for_each(|k| sum[k] += a[k]);
            size += (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        }
        assert!(sum.iter().all(|x| x.abs() < 1e-12), "{sum:?}");
        // Each particle's pieces of a curved face add up to a little less
        // than their areas.
        println!("sizes {:.5} of the mesh's area", size / rep.mesh_area);
        assert!(size <= rep.mesh_area && size > 0.99 * rep.mesh_area);
        // Water to z = 0 (the equator): p = rho g (-z) at the face.
        let rg = 1000.0 * 9.81;
        let force = |with_areas: bool| -> f64 {
            (0..set.len())
                .filter(|&i| set.kind[i] == kind::WALL)
                .map(|i| {
                    let n = set.normal[i];
                    let face_z = set.pos[i][2] + 0.5 * dp * n[2];
                    let p = (rg * -face_z).max(0.0);
                    let az = if with_areas {
                        area[i][2]
                    } else {
                        dp * dp * n[2]
                    };
                    -p * az
                })
                .sum()
        };
        // The mesh's own volume below z = 0: half of it (symmetric).
        let archimedes = rg * 0.5 * m.signed_volume();
        let (a, d) = (
            force(true) / archimedes - 1.0,
            force(false) / archimedes - 1.0,
        );
        println!("areas {:+.2} %, dp^2 {:+.2} %", 100.0 * a, 100.0 * d);
        assert!(a.abs() < 0.01, "with the areas {:+.2} %", 100.0 * a);
        assert!(d.abs() > 0.05, "dp^2 along the normal {:+.2} %", 100.0 * d);
    }
}
