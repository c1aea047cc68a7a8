//! Fluid-structure coupling (Sections 2.3-2.4): the bodies' boundary
//! particles and the conventional serial staggered scheme (Fig. 3).
//!
//! A body with `boundary` carries a box of lattice particles (a rectangle
//! in 2D, one code path for both): the outer layer wall (in the pressure
//! Poisson equation), the inner layers dummy (number density, extrapolated
//! pressure). Over k fluid steps the wall particles' pressure is averaged
//! (Eq. 23); each wall particle then pushes on the body with p dp^(D-1)
//! along the inward normal of its nearest face (Eq. 24). A beam's particles
//! are grouped by section, each group tied to its nearest node (grouping
//! exchange, Fig. 4): the group's resultant force and moment about the node
//! load that node, and the group moves rigidly with the node's translation
//! and rotation (a rotation vector in 3D). A solid's particles each know
//! their host hexahedron and natural coordinates (SFBI): the force goes to
//! the element's 8 nodes as N_a f, and the particle moves to
//! sum N_a (r0_a + u_a), its normal the undeformed face's turned with the
//! frame. A rigid
//! body's particles give the total force and moment about the cg (Eqs.
//! 19-20) and move with the rigid kinematics.

use crate::body::{Body, ElasticModel};
use crate::case::{BodyKind, BodySpec, CaseError, WallPressure};
use crate::domain::Partition;
use crate::fluid::Fluid;
use crate::hexahedron::shape_functions;
use crate::particle_set::{kind as psk, ParticleSet};
use crate::particles::{Kind, NO_BODY, NO_WALL};
use crate::pressure::OneRank;
use crate::vector::Vector;
use nalgebra::{Matrix3, Vector3};
use std::path::Path;

/// What a boundary particle moves with and loads.
#[derive(Clone, Debug, PartialEq)]
pub enum Host {
    /// The rigid frame (rigid bodies): Eqs. 19-20 about the cg.
    Frame,
    /// A beam node: its section group (grouping exchange, Fig. 4).
    Node(u32),
    /// A hexahedron and the particle's natural coordinates xi in
    /// [-1, 1]^3 (SFBI): loads spread by N_a(xi), motion interpolated.
    Element(u32, [f64; 3]),
}

/// One boundary particle of a body.
#[derive(Clone, Debug)]
pub struct BoundaryParticle {
    /// Stable particle id in the fluid's particle set.
    pub id: u32,
    /// Wall (carries pressure to the body) or dummy.
    pub wall: bool,
    pub host: Host,
    /// Body frame: the offset from the node's undeformed position
    /// ([`Host::Node`]) or the undeformed position relative to the cg.
    pub offset: Vector3<f64>,
    /// Inward normal of the nearest face, body frame (undeformed).
    pub normal: Vector3<f64>,
    /// Inward area vector of the surface the particle stands for, body
    /// frame (undeformed): dp^(D-1) along the normal on boxes, the mesh's
    /// share from mps-gen's `area` on particle sets (Eq. 24's dp^(D-1) n).
    pub area: Vector3<f64>,
    /// Sum of the pressures over the fluid steps of this structural step.
    pub pressure_sum: f64,
}

/// A body's boundary particles.
#[derive(Clone, Debug)]
pub struct Boundary {
    pub particles: Vec<BoundaryParticle>,
    /// Fluid steps summed into `pressure_sum`.
    pub samples: usize,
    /// Last structural step's fluid force and moment about the cg (global).
    pub force: Vector3<f64>,
    pub moment: Vector3<f64>,
    /// Largest boundary-particle speed after the last structural step.
    pub max_speed: f64,
    /// The measured fluid force of the two structural steps before the
    /// last, and how many steps in a row it has flipped (see
    /// [`Boundary::force_flips`]).
    pub force_history: [Vector3<f64>; 2],
    pub flips: u32,
    /// Mean wall pressure (Pa) of the last structural step, over the wall
    /// particles with p > 0.
    pub mean_pressure: f64,
    /// The loads handed to the structure at the last structural step
    /// (after relaxation): total about the cg and per node.
    /// Pressure probes: (name, indices into `particles` of the wall
    /// particles read), in the case's order.
    pub probes: Vec<(String, Vec<usize>)>,
    pub used: Option<InterfaceLoads>,
}

/// The coupling state of a simulation.
#[derive(Clone, Debug)]
pub struct Coupling {
    /// Fluid steps per structural step (k).
    pub substeps: usize,
    pub face_pressure: bool,
    pub wall_pressure: WallPressure,
    pub growth_warning: f64,
    /// Under-relaxation of the fluid loads, 1 = none (see [`fluid_loads`]);
    /// with sub-iterations, Aitken's first factor.
    pub relaxation: f64,
    /// Sub-iterations per step at most (1: the explicit scheme) and their
    /// relative tolerance on the loads (`Simulation::implicit_step`).
    pub iterations: usize,
    pub tolerance: f64,
    /// Sub-iterations taken in all, and steps that hit `iterations`.
    pub sub_iterations: u64,
    pub unconverged: u64,
    /// Fluid steps and time since the last structural step.
    pub count: usize,
    pub elapsed: f64,
    pub structural_steps: u64,
    /// Added-mass warnings not yet logged, and how many there were.
    pub warnings: Vec<String>,
    pub warning_count: u64,
}

impl Coupling {
    pub fn new(s: &crate::case::CouplingSection) -> Self {
        Coupling {
            substeps: s.substeps.max(1),
            face_pressure: s.face_pressure,
            wall_pressure: s.wall_pressure,
            growth_warning: s.growth_warning,
            relaxation: s.relaxation,
            iterations: s.iterations.max(1),
            tolerance: s.tolerance,
            sub_iterations: 0,
            unconverged: 0,
            count: 0,
            elapsed: 0.0,
            structural_steps: 0,
            warnings: Vec::new(),
            warning_count: 0,
        }
    }
}

fn to3<const D: usize>(v: &Vector<D>) -> Vector3<f64> {
    let mut o = Vector3::zeros();
    for a in 0..D.min(3) {
        o[a] = v[a];
    }
    o
}

fn from3<const D: usize>(v: &Vector3<f64>) -> Vector<D> {
    Vector::<D>::from_fn(|a, _| v[a])
}

/// Rotation about z by `theta` (the 2D node rotation rz).
fn rot_z(theta: f64) -> Matrix3<f64> {
    let (s, c) = theta.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// The box (body frame) a body's boundary fills: its centre relative to
/// the cg and half sizes; in 2D only x and y count (the z half size is 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoundaryBox {
    pub centre: Vector3<f64>,
    pub half: Vector3<f64>,
}

impl BoundaryBox {
    /// Whether body-frame point `r` lies within `tol` of the box (first
    /// `dim` axes).
    fn holds(&self, r: &Vector3<f64>, dim: usize, tol: f64) -> bool {
        (0..dim).all(|a| (r[a] - self.centre[a]).abs() < self.half[a] + tol)
    }
}

/// The box a body's `boundary` names, body frame (README, "Fluid-structure
/// coupling"): a rigid body's `size` about the cg; a beam's length times
/// `thickness` (2D; 3D: times `width` along y, `thickness` along z)
/// centred on its axis; a solid's hexahedron block.
fn boundary_box(
    spec: &BodySpec,
    body: &Body,
    k: usize,
    dim: usize,
    path: &Path,
) -> Result<BoundaryBox, CaseError> {
    let b = spec.boundary.as_ref().expect("a boundary");
    let err = |f: &str, m: String| CaseError {
        file: path.to_owned(),
        field: format!("bodies[{k}].boundary.{f}"),
        message: format!("body `{}`: {m}", spec.name),
    };
    let given = [
        ("size", b.size.is_some()),
        ("thickness", b.thickness.is_some()),
        ("width", b.width.is_some()),
    ];
    // The one allowed set of fields per kind and dimension.
    let (allowed, fix): (&[&str], String) = match (spec.kind, dim) {
        (BodyKind::Rigid, 2) => (&["size"], "a rigid body's boundary is a rectangle about the cg: give `size = [w, h]`".into()),
        (BodyKind::Rigid, _) => (&["size"], "a rigid body's boundary is a box about the cg: give `size = [w, h, d]` (body x, y, z)".into()),
        (BodyKind::Beam, 2) => (&["thickness"], "a 2D beam's boundary is its length times `thickness`: give `thickness` only".into()),
        (BodyKind::Beam, _) => (&["thickness", "width"], "a 3D beam's boundary is a box of its length x `width` (y) x `thickness` (z): give both".into()),
        (BodyKind::Solid, _) => (&[], "a solid's boundary is its hexahedron block: write `boundary = {}`".into()),
    };
    if let Some((f, _)) = given.iter().find(|(f, g)| *g && !allowed.contains(f)) {
        return Err(err(f, fix));
    }
    let positive = |f: &str, v: Option<f64>| match v {
        Some(t) if t.is_finite() && t > 0.0 => Ok(t),
        _ => Err(err(
            f,
            format!("missing or not a positive length (m): {fix}"),
        )),
    };
    match spec.kind {
        BodyKind::Rigid => match b.size.as_deref() {
            Some(s) if s.len() == dim && s.iter().all(|x| x.is_finite() && *x > 0.0) => {
                let mut half = Vector3::zeros();
                for a in 0..dim {
                    half[a] = 0.5 * s[a];
                }
                Ok(BoundaryBox {
                    centre: Vector3::zeros(),
                    half,
                })
            }
            _ => Err(err(
                "size",
                format!("must be {dim} positive lengths (m), body axes centred on the cg: {fix}"),
            )),
        },
        BodyKind::Beam => {
            let t = positive("thickness", b.thickness)?;
            let w = if dim == 3 {
                positive("width", b.width)?
            } else {
                0.0
            };
            let e = body.elastic.as_ref().expect("a beam body is elastic");
            let xs: Vec<f64> = e.r0.iter().map(|r| r.x).collect();
            let lo = xs.iter().cloned().fold(f64::INFINITY, f64::min);
            let hi = xs.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            // The beam axis: model y = z = 0, i.e. body (y, z) = model_origin's.
            let o = body.model_origin;
            let (centre, half) = if dim == 2 {
                (
                    Vector3::new(0.5 * (lo + hi), o.y, 0.0),
                    Vector3::new(0.5 * (hi - lo), 0.5 * t, 0.0),
                )
            } else {
                (
                    Vector3::new(0.5 * (lo + hi), o.y, o.z),
                    Vector3::new(0.5 * (hi - lo), 0.5 * w, 0.5 * t),
                )
            };
            Ok(BoundaryBox { centre, half })
        }
        BodyKind::Solid => {
            let e = body.elastic.as_ref().expect("a solid body is elastic");
            let lo =
                e.r0.iter()
                    .fold(Vector3::repeat(f64::INFINITY), |m, r| m.inf(r));
            let hi =
                e.r0.iter()
                    .fold(Vector3::repeat(f64::NEG_INFINITY), |m, r| m.sup(r));
            Ok(BoundaryBox {
                centre: 0.5 * (lo + hi),
                half: 0.5 * (hi - lo),
            })
        }
    }
}

impl Boundary {
    /// A boundary of these particles and probes, before any fluid step.
    pub fn new(particles: Vec<BoundaryParticle>, probes: Vec<(String, Vec<usize>)>) -> Self {
        Boundary {
            particles,
            probes,
            samples: 0,
            force: Vector3::zeros(),
            moment: Vector3::zeros(),
            max_speed: 0.0,
            force_history: [Vector3::zeros(); 2],
            flips: 0,
            mean_pressure: 0.0,
            used: None,
        }
    }

    /// The added-mass signature of the weak coupling: the measured fluid
    /// force flipping back and forth from one structural step to the next
    /// by more than half of `scale` (the body's weight, or the force
    /// itself if larger). Call once per structural step after the loads
    /// are measured; returns the number of flips in a row.
    pub fn force_flips(&mut self, scale: f64) -> u32 {
        let [f1, f2] = self.force_history;
        let (d1, d0) = (self.force - f1, f1 - f2);
        let big = d1.norm() > 0.5 * scale.max(self.force.norm());
        self.flips = if big && d1.dot(&d0) < 0.0 {
            self.flips + 1
        } else {
            0
        };
        self.force_history = [self.force, f1];
        self.flips
    }
}

/// The nearest face of lattice cell `idx` in a box of `n` cells per axis
/// (first `dim` axes): (axis, on the low side). Ties go to the later axis
/// (a plate's wetted faces across its thickness: y in 2D, z in 3D).
fn nearest_face(idx: [i64; 3], n: [i64; 3], dim: usize) -> (usize, bool) {
    let mut best = (0, i64::MAX);
    for a in 0..dim {
        let d = idx[a].min(n[a] - 1 - idx[a]);
        if d <= best.1 {
            best = (a, d);
        }
    }
    let a = best.0;
    (a, 2 * idx[a] < n[a] - 1)
}

/// Where a lattice cell of a body's box is tied to the structure: the rigid
/// frame, the nearest beam node along the axis (grouping exchange) or the
/// host hexahedron (SFBI); with the offset [`BoundaryParticle::offset`].
fn host_of(body: &Body, r: &Vector3<f64>, dp: f64) -> (Host, Vector3<f64>) {
    let Some(e) = &body.elastic else {
        return (Host::Frame, *r);
    };
    match &e.model {
        ElasticModel::Beam(_) => {
            let best = (0..e.r0.len())
                .min_by(|&a, &b| (e.r0[a].x - r.x).abs().total_cmp(&(e.r0[b].x - r.x).abs()))
                .unwrap_or(0);
            (Host::Node(best as u32), r - e.r0[best])
        }
        ElasticModel::Solid(s) => {
            // Model coordinates: body frame minus the model origin.
            let m = r - body.model_origin;
            let (el, xi) = s.mesh.locate([m.x, m.y, m.z], dp).unwrap_or((0, [0.0; 3]));
            (Host::Element(el as u32, xi), *r)
        }
    }
}

/// Places each body's boundary particles in the fluid's particle set:
/// fluid, tank walls and dummies within half a spacing of a body's
/// box are removed first, then the body's lattice particles added.
pub fn attach<const D: usize>(
    fluid: &mut Fluid<D>,
    bodies: &mut [Body],
    specs: &[BodySpec],
    dp: f64,
    path: &Path,
) -> Result<Vec<String>, CaseError> {
    let mut boxes = Vec::new();
    let mut warnings = Vec::new();
    // A face with dry space behind it (a plate wetted on one side) reads
    // its full pressure only with a wall layer and ceil(re_lap / dp)
    // layers behind it: the fluid next to it counts the neighbours it
    // misses beyond the plate as void at p = 0.
    let needed = 1 + (fluid.ops.re_lap / dp - 1e-9).ceil() as i64;
    let mut sets = Vec::new();
    for (k, (spec, body)) in specs.iter().zip(bodies.iter()).enumerate() {
        if let Some(file) = spec.boundary.as_ref().and_then(|b| b.particles.as_ref()) {
            let set = load_set(spec, k, file, D, dp, path)?;
            remove_inside(fluid, &set, dp);
            sets.push((k, set));
            continue;
        }
        if spec.boundary.is_some() {
            let bx = boundary_box(spec, body, k, D, path)?;
            let cells: [i64; 3] = std::array::from_fn(|a| {
                if a < D {
                    (2.0 * bx.half[a] / dp).round() as i64
                } else {
                    1
                }
            });
            if cells[..D].iter().any(|&c| c < 3) {
                let sizes: Vec<String> =
                    (0..D).map(|a| format!("{:.4}", 2.0 * bx.half[a])).collect();
                let counts: Vec<String> = cells[..D].iter().map(|c| c.to_string()).collect();
                return Err(CaseError {
                    file: path.to_owned(),
                    field: format!("bodies[{k}].boundary"),
                    message: format!(
                        "body `{}`: the box {} m holds {} particles at dp = {dp}; \
                         at least 3 across are needed (a wall layer on each side and a dummy between)",
                        spec.name,
                        sizes.join(" x "),
                        counts.join(" x "),
                    ),
                });
            }
            let across = cells[..D].iter().copied().min().unwrap_or(0);
            if fluid.params.void_dirichlet && across < needed {
                warnings.push(format!(
                    "warning: body `{}`: {across} particle layers across its boundary at dp = {dp}; a face \
                     with dry space behind it needs {needed} (a wall layer and ceil(re_laplacian) behind it) \
                     to read its full pressure: make the boundary thicker (bodies[{k}].boundary), or wet \
                     both sides",
                    spec.name
                ));
            }
            boxes.push((k, bx, cells));
        }
    }
    if boxes.is_empty() {
        for (k, set) in &sets {
            add_set(fluid, &mut bodies[*k], &specs[*k], *k, set, dp, path)?;
        }
        return Ok(warnings);
    }
    // Remove what overlaps a body.
    let p = &mut fluid.particles;
    let tol = 0.5 * dp * (1.0 - 1e-3);
    // Placed boxes: the body's position and rotation, the box.
    let placed: Vec<(Vector3<f64>, Matrix3<f64>, BoundaryBox)> = boxes
        .iter()
        .map(|(k, bx, _)| (bodies[*k].rigid.position, bodies[*k].rigid.rotation(), *bx))
        .collect();
    let inside = |x: &Vector3<f64>, (pos, rot, bx): &(Vector3<f64>, Matrix3<f64>, BoundaryBox)| {
        bx.holds(&(rot.transpose() * (x - pos)), D, tol)
    };
    let keep: Vec<bool> = p
        .pos
        .iter()
        .map(|x| {
            let x3 = to3(x);
            !placed.iter().any(|pl| inside(&x3, pl))
        })
        .collect();
    p.retain(&keep);
    // Where two bodies' boxes overlap (the wedge's keel), the earlier
    // body keeps its particles: coincident particles would make the
    // kernel infinite.
    for (n_box, (k, bx, n)) in boxes.into_iter().enumerate() {
        let taken = |x: &Vector3<f64>| placed[..n_box].iter().any(|pl| inside(x, pl));
        let body = &mut bodies[k];
        // Lattice of the box: cell centres, spacing about dp.
        let local = |idx: [i64; 3]| {
            let mut r = bx.centre;
            for a in 0..D {
                let s = 2.0 * bx.half[a] / n[a] as f64;
                r[a] += -bx.half[a] + (idx[a] as f64 + 0.5) * s;
            }
            r
        };
        let mut list = Vec::new();
        let mut cell_of = Vec::new();
        let mut wall_id = std::collections::HashMap::new();
        let first = p.len();
        for kz in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let idx = [i, j, kz];
                    let wall = (0..D).any(|a| idx[a] == 0 || idx[a] == n[a] - 1);
                    let r = local(idx);
                    if taken(&body.rigid.to_global(&r)) {
                        continue;
                    }
                    let (axis, low) = nearest_face(idx, n, D);
                    let mut normal = Vector3::zeros();
                    normal[axis] = if low { 1.0 } else { -1.0 };
                    let (host, offset) = host_of(body, &r, dp);
                    let x = body.rigid.to_global(&r);
                    let v = body.rigid.velocity_at(&r);
                    let id = p.len() as u32;
                    p.push(
                        if wall { Kind::Wall } else { Kind::Dummy },
                        from3::<D>(&x),
                        from3::<D>(&v),
                    );
                    *p.body.last_mut().unwrap() = k as u32;
                    if wall {
                        wall_id.insert(idx, id);
                    }
                    cell_of.push(idx);
                    list.push(BoundaryParticle {
                        id,
                        wall,
                        host,
                        offset,
                        normal,
                        area: normal * dp.powi(D as i32 - 1),
                        pressure_sum: 0.0,
                    });
                }
            }
        }
        // Dummies take their pressure from the wall particle of the nearest face.
        for (m, bp) in list.iter().enumerate() {
            if bp.wall {
                continue;
            }
            let mut w = cell_of[m];
            let (axis, low) = nearest_face(w, n, D);
            w[axis] = if low { 0 } else { n[axis] - 1 };
            p.wall_ref[first + m] = wall_id.get(&w).copied().unwrap_or(NO_WALL);
        }
        let probes = probe_particles(&specs[k], body, &list, dp, k, path)?;
        body.boundary = Some(Boundary::new(list, probes));
    }
    debug_assert!(p.body.len() == p.len() && p.body.iter().all(|&b| b == NO_BODY || b < 1 << 20));
    // Set particles last: every removal (which renumbers ids) is done.
    for (k, set) in &sets {
        add_set(fluid, &mut bodies[*k], &specs[*k], *k, set, dp, path)?;
    }
    fluid.invalidate();
    Ok(warnings)
}

/// Reads the particle set of `bodies[k].boundary.particles` (3D only; its
/// spacing must be the case's dp).
fn load_set(
    spec: &BodySpec,
    k: usize,
    file: &str,
    dim: usize,
    dp: f64,
    path: &Path,
) -> Result<ParticleSet, CaseError> {
    let err = |m: String| CaseError {
        file: path.to_owned(),
        field: format!("bodies[{k}].boundary.particles"),
        message: format!("body `{}`: {m}", spec.name),
    };
    let b = spec.boundary.as_ref().expect("a boundary");
    if b.size.is_some() || b.thickness.is_some() || b.width.is_some() {
        return Err(err(
            "give either `particles` (an mps-gen particle set) or the box fields (size, thickness, width), not both"
                .into(),
        ));
    }
    if dim != 3 {
        return Err(err(
            "particle sets from mps-gen are 3D; a 2D body's boundary is a box: `size`, or `thickness` for a beam"
                .into(),
        ));
    }
    let full = path.parent().unwrap_or(Path::new(".")).join(file);
    let set = ParticleSet::read_path(&full).map_err(|e| err(format!("{}: {e}", full.display())))?;
    if ((set.dp - dp) / dp).abs() > 1e-6 {
        return Err(err(format!(
            "{} was made at dp = {} m, the case runs at dp = {dp} m: run mps-gen again with --dp {dp}",
            full.display(),
            set.dp
        )));
    }
    let walls = set.kind.iter().filter(|&&c| c == psk::WALL).count();
    if walls == 0 {
        return Err(err(format!(
            "{} holds no wall particles (kind 1): give the output of mps-gen for this hull",
            full.display()
        )));
    }
    Ok(set)
}

/// A uniform hash grid of points, cell size h: the points near a point.
pub(crate) struct PointGrid {
    h: f64,
    cells: std::collections::HashMap<[i64; 3], Vec<usize>>,
}

impl PointGrid {
    pub(crate) fn new(pts: &[[f64; 3]], h: f64) -> Self {
        let mut cells = std::collections::HashMap::<[i64; 3], Vec<usize>>::new();
        for (i, p) in pts.iter().enumerate() {
            cells.entry(Self::cell(p, h)).or_default().push(i);
        }
        PointGrid { h, cells }
    }

    fn cell(p: &[f64; 3], h: f64) -> [i64; 3] {
        std::array::from_fn(|a| (p[a] / h).floor() as i64)
    }

    /// The nearest of `pts` to x within `reach` cells, with its squared
    /// distance.
    pub(crate) fn nearest(
        &self,
        pts: &[[f64; 3]],
        x: &[f64; 3],
        reach: i64,
    ) -> Option<(usize, f64)> {
        let c = Self::cell(x, self.h);
        let mut best: Option<(usize, f64)> = None;
        for dz in -reach..=reach {
            for dy in -reach..=reach {
                for dx in -reach..=reach {
                    let Some(list) = self.cells.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) else {
                        continue;
                    };
                    for &i in list {
                        let d: f64 = (0..3).map(|a| (pts[i][a] - x[a]).powi(2)).sum();
                        if best.is_none_or(|(_, b)| d < b) {
                            best = Some((i, d));
                        }
                    }
                }
            }
        }
        best
    }
}

/// Removes the fluid and tank particles inside a particle set's hull or
/// within half a spacing of its particles. Inside: the nearest set
/// particle, within two spacings, sees the point behind its outward
/// normal (a point level with it, beside an edge, is outside); farther in, the point's cell is enclosed by the set's cells
/// (not reached by a flood fill from outside). Interior particles (kind
/// 3) only mark the inside.
fn remove_inside<const D: usize>(fluid: &mut Fluid<D>, set: &ParticleSet, dp: f64) {
    let pts = &set.pos;
    let grid = PointGrid::new(pts, dp);
    // The enclosed cells: cells of the set's bounding box (one cell of
    // margin) not reachable from its corner through cells without a set
    // particle.
    let lo: [i64; 3] =
        std::array::from_fn(|a| grid.cells.keys().map(|c| c[a]).min().unwrap_or(0) - 1);
    let hi: [i64; 3] =
        std::array::from_fn(|a| grid.cells.keys().map(|c| c[a]).max().unwrap_or(0) + 1);
    let n: [usize; 3] = std::array::from_fn(|a| (hi[a] - lo[a] + 1) as usize);
    let at = |c: [i64; 3]| {
        ((c[2] - lo[2]) as usize * n[1] + (c[1] - lo[1]) as usize) * n[0] + (c[0] - lo[0]) as usize
    };
    let mut outside = vec![false; n[0] * n[1] * n[2]];
    let mut stack = vec![lo];
    outside[at(lo)] = true;
    while let Some(c) = stack.pop() {
        for a in 0..3 {
            for s in [-1, 1] {
                let mut m = c;
                m[a] += s;
                if m[a] < lo[a] || m[a] > hi[a] || outside[at(m)] || grid.cells.contains_key(&m) {
                    continue;
                }
                outside[at(m)] = true;
                stack.push(m);
            }
        }
    }
    let enclosed = |c: [i64; 3]| {
        (0..3).all(|a| c[a] >= lo[a] && c[a] <= hi[a])
            && !grid.cells.contains_key(&c)
            && !outside[at(c)]
    };
    let p = &mut fluid.particles;
    let keep: Vec<bool> = p
        .pos
        .iter()
        .map(|x| {
            let x3 = [x[0], x[1], x[2.min(D - 1)]];
            if enclosed(PointGrid::cell(&x3, dp)) {
                return false;
            }
            match grid.nearest(pts, &x3, 2) {
                Some((i, d2)) => {
                    let behind: f64 = (0..3).map(|a| (x3[a] - pts[i][a]) * set.normal[i][a]).sum();
                    d2.sqrt() >= 0.5 * dp * (1.0 - 1e-3) && behind > -1e-6 * dp
                }
                None => true,
            }
        })
        .collect();
    p.retain(&keep);
}

/// Places a body's boundary from an mps-gen particle set (after
/// [`remove_inside`]): its wall and dummy particles, with their host
/// (rigid frame, beam node, host hexahedron) and the inward normal; each
/// dummy reads the pressure of its nearest wall particle.
fn add_set<const D: usize>(
    fluid: &mut Fluid<D>,
    body: &mut Body,
    spec: &BodySpec,
    k: usize,
    set: &ParticleSet,
    dp: f64,
    path: &Path,
) -> Result<(), CaseError> {
    let pts = &set.pos;
    let p = &mut fluid.particles;
    let walls: Vec<usize> = (0..pts.len())
        .filter(|&i| set.kind[i] == psk::WALL)
        .collect();
    let wall_pts: Vec<[f64; 3]> = walls.iter().map(|&i| pts[i]).collect();
    let wall_grid = PointGrid::new(&wall_pts, dp);
    let first = p.len();
    let mut list = Vec::new();
    let mut id_of_wall = std::collections::HashMap::new();
    let rot = body.rigid.rotation();
    for (i, x) in pts.iter().enumerate() {
        let wall = set.kind[i] == psk::WALL;
        if !(wall || set.kind[i] == psk::DUMMY) {
            continue;
        }
        let xg = Vector3::from(*x);
        let r = rot.transpose() * (xg - body.rigid.position);
        let (host, offset) = host_of(body, &r, dp);
        let v = body.rigid.velocity_at(&r);
        let id = p.len() as u32;
        p.push(
            if wall { Kind::Wall } else { Kind::Dummy },
            from3::<D>(&xg),
            from3::<D>(&v),
        );
        *p.body.last_mut().unwrap() = k as u32;
        if wall {
            id_of_wall.insert(i, id);
        }
        let normal = -(rot.transpose() * Vector3::from(set.normal[i]));
        // The mesh's share where mps-gen measured it (3D sets), else dp^2
        // along the normal (sets written before the `area` array).
        let area = match (&set.area, D) {
            (Some(a), 3) if wall => -(rot.transpose() * Vector3::from(a[i])),
            _ => normal * dp.powi(D as i32 - 1),
        };
        list.push((
            i,
            BoundaryParticle {
                id,
                wall,
                host,
                offset,
                normal,
                area,
                pressure_sum: 0.0,
            },
        ));
    }
    for (m, (i, bp)) in list.iter().enumerate() {
        if bp.wall {
            continue;
        }
        // The nearest wall particle: the shell is at most `layers` deep.
        let near = wall_grid
            .nearest(&wall_pts, &pts[*i], 8)
            .map(|(w, _)| walls[w]);
        p.wall_ref[first + m] = near
            .and_then(|w| id_of_wall.get(&w).copied())
            .unwrap_or(NO_WALL);
    }
    let list: Vec<BoundaryParticle> = list.into_iter().map(|(_, bp)| bp).collect();
    let probes = probe_particles(spec, body, &list, dp, k, path)?;
    body.boundary = Some(Boundary::new(list, probes));
    fluid.invalidate();
    Ok(())
}

/// The wall particles each of a body's pressure probes reads: the one
/// nearest the probe point (within 2 dp of it) and those of the same face
/// within one spacing of it: a sensor about 3 dp wide on a flat face.
fn probe_particles(
    spec: &BodySpec,
    body: &Body,
    list: &[BoundaryParticle],
    dp: f64,
    k: usize,
    path: &Path,
) -> Result<Vec<(String, Vec<usize>)>, CaseError> {
    let rest = |bp: &BoundaryParticle| match (&body.elastic, &bp.host) {
        (Some(e), Host::Node(i)) => e.r0[*i as usize] + bp.offset,
        _ => bp.offset,
    };
    let mut out = Vec::new();
    for (name, point) in &spec.pressure_probes {
        let mut x = body.model_origin;
        for (a, v) in point.iter().enumerate().take(3) {
            x[a] += v;
        }
        let dist: Vec<(usize, f64)> = list
            .iter()
            .enumerate()
            .filter(|(_, bp)| bp.wall)
            .map(|(n, bp)| (n, (rest(bp) - x).norm()))
            .collect();
        let (nearest, near) = dist
            .iter()
            .copied()
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((0, f64::INFINITY));
        if near > 2.0 * dp {
            return Err(CaseError {
                file: path.to_owned(),
                field: format!("bodies[{k}].pressure_probes.{name}"),
                message: format!(
                    "body `{}`: the point {point:?} (model frame) is {near:.4} m from the nearest wall \
                     particle, more than 2 dp: put it on the body's wetted surface",
                    spec.name
                ),
            });
        }
        // The nearest wall particle and its neighbours on the same face.
        let face = list[nearest].normal;
        let ids = dist
            .iter()
            .filter(|d| d.1 <= near + 1.01 * dp && list[d.0].normal == face)
            .map(|d| d.0)
            .collect();
        out.push((name.clone(), ids));
    }
    Ok(out)
}

/// The current pressure (Pa) at each of the bodies' pressure probes: the
/// mean over its wall particles, in body then probe order.
pub fn probe_pressures<const D: usize>(fluid: &Fluid<D>, bodies: &[Body]) -> Vec<f64> {
    probe_pressures_in(fluid, bodies, &OneRank)
}

/// [`probe_pressures`] on the ranks of a decomposed run (collective): each
/// rank sums the probe particles it owns.
pub fn probe_pressures_in<const D: usize>(
    fluid: &Fluid<D>,
    bodies: &[Body],
    part: &dyn Partition<D>,
) -> Vec<f64> {
    let mut sums = Vec::new();
    let mut counts = Vec::new();
    for b in bodies {
        let Some(bd) = &b.boundary else { continue };
        for (_, ids) in &bd.probes {
            sums.push(
                ids.iter()
                    .map(|&n| owned_pressure(fluid, part, bd.particles[n].id))
                    .sum::<f64>(),
            );
            counts.push(ids.len().max(1) as f64);
        }
    }
    part.sum(&mut sums);
    sums.iter().zip(&counts).map(|(s, c)| s / c).collect()
}

/// The pressure of particle `id` where this rank owns it, else 0 (so that
/// a sum over the ranks counts it once).
fn owned_pressure<const D: usize>(fluid: &Fluid<D>, part: &dyn Partition<D>, id: u32) -> f64 {
    match fluid.local_index(id) {
        Some(k) if part.owned(k) => fluid.particles.pressure[k],
        _ => 0.0,
    }
}

/// The pressure at wall particle `id` from the fluid beside it, after
/// Adami, Hu & Adams (2012): the Eq. 3-weighted mean of the fluid
/// particles' pressures within re, carried hydrostatically from their
/// weighted centre to the wall particle, `p_w = p_mean + rho g . (r_w -
/// r_mean)`; 0 where no fluid particle is near or the rank does not own it.
fn fluid_side_pressure<const D: usize>(fluid: &Fluid<D>, part: &dyn Partition<D>, id: u32) -> f64 {
    let Some(k) = fluid.local_index(id).filter(|&k| part.owned(k)) else {
        return 0.0;
    };
    let p = &fluid.particles;
    let x = p.pos[k];
    let avg = crate::probes::kernel_average::<D, 4>(
        &fluid.grid,
        &p.pos,
        &x,
        fluid.ops.re,
        |j| p.kind[j] == crate::particles::Kind::Fluid,
        |j| {
            let mut v = [p.pressure[j], 0.0, 0.0, 0.0];
            for a in 0..D {
                v[1 + a] = p.pos[j][a];
            }
            v
        },
    );
    let Some(v) = avg else { return 0.0 };
    let mut gh = 0.0;
    for a in 0..D {
        gh += fluid.params.gravity[a] * (x[a] - v[1 + a]);
    }
    (v[0] + fluid.params.density * gh).max(0.0)
}

/// Adds the fluid step's wall pressures (their own, `WallPressure::Solver`) to each body's sums (Eq. 23).
pub fn accumulate<const D: usize>(fluid: &Fluid<D>, bodies: &mut [Body]) {
    accumulate_in(fluid, bodies, &OneRank, WallPressure::Solver)
}

/// [`accumulate`] on the ranks of a decomposed run (collective): the wall
/// pressures of the particles each rank owns, summed over the ranks, so
/// every rank's bodies hold the same sums and step alike.
pub fn accumulate_in<const D: usize>(
    fluid: &Fluid<D>,
    bodies: &mut [Body],
    part: &dyn Partition<D>,
    wall_pressure: WallPressure,
) {
    let mut p: Vec<f64> = bodies
        .iter()
        .filter_map(|b| b.boundary.as_ref())
        .flat_map(|bd| bd.particles.iter().filter(|bp| bp.wall))
        .map(|bp| match wall_pressure {
            WallPressure::Solver => owned_pressure(fluid, part, bp.id),
            WallPressure::Fluid => fluid_side_pressure(fluid, part, bp.id),
        })
        .collect();
    part.sum(&mut p);
    let mut p = p.into_iter();
    for b in bodies {
        let Some(bd) = &mut b.boundary else { continue };
        for bp in &mut bd.particles {
            if bp.wall {
                bp.pressure_sum += p.next().expect("one pressure a wall particle");
            }
        }
        bd.samples += 1;
    }
}

/// Who owns each boundary particle of `bodies` (for post: the boundary
/// series and its `body`, `group` and `element` arrays); `None` when no
/// body has a boundary.
pub fn boundary_map(bodies: &[Body], dim: usize) -> Option<crate::frame::BoundaryMap> {
    let mut m = crate::frame::BoundaryMap {
        version: 1,
        dim,
        bodies: bodies.iter().map(|b| b.name.clone()).collect(),
        id: Vec::new(),
        body: Vec::new(),
        group: Vec::new(),
        element: Vec::new(),
        normal: Vec::new(),
    };
    for (k, b) in bodies.iter().enumerate() {
        let Some(bd) = &b.boundary else { continue };
        for bp in &bd.particles {
            let (group, element) = match bp.host {
                Host::Frame => (-1, -1),
                Host::Node(i) => (i as i64, -1),
                Host::Element(e, _) => (-1, e as i64),
            };
            m.id.push(bp.id);
            m.body.push(k as u32);
            m.group.push(group);
            m.element.push(element);
            m.normal.push([bp.normal.x, bp.normal.y, bp.normal.z]);
        }
    }
    (!m.id.is_empty()).then_some(m)
}

/// The global position and velocity rotation of a boundary particle for the
/// body's current state: (position, A R(theta_node), node position).
fn placement(
    body: &Body,
    bp: &BoundaryParticle,
    u: Option<&[f64]>,
) -> (Vector3<f64>, Matrix3<f64>, Vector3<f64>) {
    let a = body.rigid.rotation();
    match (&body.elastic, u, &bp.host) {
        (Some(e), Some(u), Host::Element(el, xi)) => {
            let ElasticModel::Solid(s) = &e.model else {
                unreachable!("element hosts are on solids")
            };
            let r = sfbi_position(&s.mesh.elements[*el as usize], *xi, &e.r0, u);
            let x = body.rigid.to_global(&r);
            // The undeformed face normal, turned with the frame only.
            (x, a, x)
        }
        (Some(e), Some(u), Host::Node(i)) => {
            let i = *i as usize;
            let (d, r) = body.node_motion(i, u);
            let rot = if e.model.dim() == 2 {
                rot_z(r[2])
            } else {
                nalgebra::Rotation3::new(Vector3::new(r[0], r[1], r[2])).into_inner()
            };
            let node = e.r0[i] + Vector3::new(d[0], d[1], d[2]);
            let x = body.rigid.to_global(&(node + rot * bp.offset));
            (x, a * rot, body.rigid.to_global(&node))
        }
        _ => (body.rigid.to_global(&bp.offset), a, body.rigid.position),
    }
}

/// SFBI: the body-frame position of natural point `xi` of the hexahedron
/// with nodes `el`: sum N_a(xi) (r0_a + u_a), r0 the nodes' undeformed
/// body-frame positions, u the solid's displacements (3 per node).
/// Trilinear interpolation reproduces any affine field, so a rigid
/// translation or rotation of the nodes moves the point rigidly.
pub fn sfbi_position(
    el: &[usize; 8],
    xi: [f64; 3],
    r0: &[Vector3<f64>],
    u: &[f64],
) -> Vector3<f64> {
    let n = shape_functions(xi);
    el.iter().zip(n).fold(Vector3::zeros(), |x, (&a, na)| {
        x + na * (r0[a] + Vector3::new(u[3 * a], u[3 * a + 1], u[3 * a + 2]))
    })
}

/// SFBI: a force `f` acting at natural point `xi` of the hexahedron with
/// nodes `el`, as nodal forces N_a(xi) f. They sum to f (sum N_a = 1) and,
/// the element being isoparametric (x = sum N_a x_a), their moment about
/// any point is that of f applied at x.
pub fn sfbi_spread(el: &[usize; 8], xi: [f64; 3], f: Vector3<f64>) -> [(usize, Vector3<f64>); 8] {
    let n = shape_functions(xi);
    std::array::from_fn(|a| (el[a], n[a] * f))
}

/// The fluid's loads on one body over a structural step: the total force
/// and moment about the cg (global) and, on an elastic body, the per-node
/// force and moment about the node (grouping exchange, Fig. 4).
#[derive(Clone, Debug, PartialEq)]
pub struct InterfaceLoads {
    pub force: Vector3<f64>,
    pub moment: Vector3<f64>,
    pub nodal: Vec<(Vector3<f64>, Vector3<f64>)>,
}

impl InterfaceLoads {
    /// The loads as one vector (sub-iterations: residuals, Aitken).
    pub fn flat(&self) -> Vec<f64> {
        let mut v: Vec<f64> = self
            .force
            .iter()
            .chain(self.moment.iter())
            .copied()
            .collect();
        for (f, m) in &self.nodal {
            v.extend(f.iter().chain(m.iter()));
        }
        v
    }

    /// The inverse of [`InterfaceLoads::flat`].
    pub fn from_flat(v: &[f64]) -> Self {
        let v3 = |k: usize| Vector3::new(v[k], v[k + 1], v[k + 2]);
        InterfaceLoads {
            force: v3(0),
            moment: v3(3),
            nodal: (6..v.len())
                .step_by(6)
                .map(|k| (v3(k), v3(k + 3)))
                .collect(),
        }
    }

    /// `self + w (other - self)`.
    pub fn towards(&self, other: &InterfaceLoads, w: f64) -> InterfaceLoads {
        let a = self.flat();
        let b = other.flat();
        Self::from_flat(
            &a.iter()
                .zip(&b)
                .map(|(x, y)| x + w * (y - x))
                .collect::<Vec<_>>(),
        )
    }
}

/// The fluid loads of the structural step from the averaged pressures
/// (Eqs. 23-24), measured on the body's current configuration; records
/// the totals and the mean wall pressure in the boundary and resets the
/// pressure sums. `None` for a body without boundary particles.
pub fn measure_loads(
    body: &mut Body,
    dp: f64,
    density: f64,
    gravity: Vector3<f64>,
    face_pressure: bool,
) -> Option<InterfaceLoads> {
    let bd = body.boundary.as_ref()?;
    let u = body.elastic.as_ref().map(|e| e.displacement());
    let n_nodes = body.elastic.as_ref().map_or(0, |e| e.model.n_nodes());
    let mut nodal = vec![(Vector3::zeros(), Vector3::zeros()); n_nodes];
    let samples = bd.samples.max(1) as f64;
    let (mut ft, mut mt) = (Vector3::zeros(), Vector3::zeros());
    let (mut psum, mut pn) = (0.0, 0usize);
    for bp in bd.particles.iter().filter(|b| b.wall) {
        let mut p = bp.pressure_sum / samples;
        let (x, rot, xn) = placement(body, bp, u.as_deref());
        let n_in = rot * bp.normal;
        let a_in = rot * bp.area;
        if face_pressure && p > 0.0 {
            // The face lies half a spacing out along -n_in.
            p = (p - density * gravity.dot(&n_in) * 0.5 * dp).max(0.0);
        }
        if p > 0.0 {
            psum += p;
            pn += 1;
        }
        let f = a_in * p;
        ft += f;
        mt += (x - body.rigid.position).cross(&f);
        match &bp.host {
            Host::Frame => {}
            Host::Node(i) => {
                let i = *i as usize;
                nodal[i].0 += f;
                nodal[i].1 += (x - xn).cross(&f);
            }
            Host::Element(el, xi) => {
                if let Some(ElasticModel::Solid(s)) = body.elastic.as_ref().map(|e| &e.model) {
                    for (a, fa) in sfbi_spread(&s.mesh.elements[*el as usize], *xi, f) {
                        nodal[a].0 += fa;
                    }
                }
            }
        }
    }
    let bd = body.boundary.as_mut().expect("a boundary");
    bd.force = ft;
    bd.moment = mt;
    bd.mean_pressure = if pn > 0 { psum / pn as f64 } else { 0.0 };
    bd.samples = 0;
    for bp in &mut bd.particles {
        bp.pressure_sum = 0.0;
    }
    Some(InterfaceLoads {
        force: ft,
        moment: mt,
        nodal,
    })
}

/// Hands loads to the body for its next step and remembers them: per node
/// into `loads.fluid` (elastic bodies, whose frame feels them through
/// `applied_resultant`), or as the returned external force and moment
/// about the cg for `Body::step` (rigid bodies; zero for elastic ones).
pub fn apply_loads(body: &mut Body, loads: InterfaceLoads) -> (Vector3<f64>, Vector3<f64>) {
    let zero = (Vector3::zeros(), Vector3::zeros());
    let out = if body.elastic.is_some() {
        body.loads.fluid = loads.nodal.clone();
        zero
    } else {
        (loads.force, loads.moment)
    };
    if let Some(bd) = &mut body.boundary {
        bd.used = Some(loads);
    }
    out
}

/// The explicit scheme's loads: [`measure_loads`], under-relaxed against
/// the previous step's, F = F_prev + omega (F_new - F_prev), then applied.
/// omega < 1 is a remedy for the added-mass instability of the weak
/// coupling (a light structure in much fluid), at the price of a lag of
/// about dt_s / omega in the loads.
pub fn fluid_loads(
    body: &mut Body,
    dp: f64,
    density: f64,
    gravity: Vector3<f64>,
    face_pressure: bool,
    relaxation: f64,
) -> (Vector3<f64>, Vector3<f64>) {
    let Some(new) = measure_loads(body, dp, density, gravity, face_pressure) else {
        return (Vector3::zeros(), Vector3::zeros());
    };
    let loads = match body.boundary.as_ref().and_then(|bd| bd.used.as_ref()) {
        Some(prev) => prev.towards(&new, relaxation),
        None => new,
    };
    apply_loads(body, loads)
}

/// Puts a body's wall particles on one-sided faces (`coupling.one_sided_walls`,
/// [`crate::pressure::WallFace`]) along their current outward normals.
pub fn set_faces<const D: usize>(fluid: &mut Fluid<D>, body: &Body) {
    let Some(bd) = &body.boundary else {
        return;
    };
    let u = body.elastic.as_ref().map(|e| e.displacement());
    for bp in bd.particles.iter().filter(|b| b.wall) {
        let (_, rot, _) = placement(body, bp, u.as_deref());
        let n = -(rot * bp.normal);
        let n = from3::<D>(&n);
        let norm = n.norm();
        if norm > 0.0 {
            fluid.set_face(bp.id, n / norm);
        }
    }
}

/// Moves a body's boundary particles to its new state; velocities are the
/// rigid kinematics (rigid bodies) or the displacement over the structural
/// step `dt` (beams, solids). Returns the largest speed.
pub fn move_boundary<const D: usize>(fluid: &mut Fluid<D>, body: &mut Body, dt: f64) -> f64 {
    move_boundary_in(fluid, body, dt, &OneRank)
}

/// [`move_boundary`] on the ranks of a decomposed run (collective): each
/// rank moves the copies it holds (its own and its ghosts) alike; the
/// largest speed is the ranks' largest.
pub fn move_boundary_in<const D: usize>(
    fluid: &mut Fluid<D>,
    body: &mut Body,
    dt: f64,
    part: &dyn Partition<D>,
) -> f64 {
    let Some(bd) = &body.boundary else {
        return 0.0;
    };
    let u = body.elastic.as_ref().map(|e| e.displacement());
    let mut vmax = 0.0f64;
    for bp in &bd.particles {
        let Some(k) = fluid.local_index(bp.id) else {
            continue;
        };
        let (x, _, _) = placement(body, bp, u.as_deref());
        let v = if body.elastic.is_none() {
            body.rigid.velocity_at(&bp.offset)
        } else {
            (x - to3(&fluid.particles.pos[k])) / dt
        };
        fluid.particles.pos[k] = from3::<D>(&x);
        fluid.particles.vel[k] = from3::<D>(&v);
        vmax = vmax.max(v.norm());
    }
    if fluid.has_faces() {
        set_faces(fluid, body);
    }
    let mut m = [vmax];
    part.max(&mut m);
    let vmax = m[0];
    if let Some(bd) = &mut body.boundary {
        bd.max_speed = vmax;
    }
    vmax
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hexahedron::HexMesh;
    use nalgebra::Rotation3;

    /// A distorted hexahedron (VTK order), nodes 0-7.
    fn skewed() -> (Vec<Vector3<f64>>, [usize; 8]) {
        let x = [
            [0.0, 0.0, 0.0],
            [1.2, 0.1, -0.1],
            [1.1, 0.9, 0.05],
            [-0.1, 1.0, 0.0],
            [0.05, -0.1, 0.8],
            [1.0, 0.0, 1.1],
            [1.3, 1.2, 0.9],
            [0.0, 0.95, 1.0],
        ];
        (
            x.iter().map(|p| Vector3::from(*p)).collect(),
            [0, 1, 2, 3, 4, 5, 6, 7],
        )
    }

    /// SFBI's force spreading: the nodal forces N_a f sum to f and their
    /// moment about the origin is x x f. Both hold exactly in exact
    /// arithmetic (sum N_a = 1, x = sum N_a x_a): tolerance 1e-12
    /// relative, rounding.
    #[test]
    fn sfbi_spreads_a_force_keeping_its_resultant_and_moment() {
        let (x, el) = skewed();
        let f = Vector3::new(1.5, -2.0, 0.7);
        for xi in [
            [0.3, -0.7, 0.55],
            [-1.0, 1.0, -1.0],
            [0.0, 0.0, 0.0],
            [0.9, 0.2, -0.4],
        ] {
            let p = sfbi_position(&el, xi, &x, &[0.0; 24]);
            let spread = sfbi_spread(&el, xi, f);
            let sum = spread.iter().fold(Vector3::zeros(), |s, (_, fa)| s + fa);
            let moment = spread
                .iter()
                .fold(Vector3::zeros(), |m, (a, fa)| m + x[*a].cross(fa));
            assert!((sum - f).norm() < 1e-12 * f.norm(), "{sum} vs {f}");
            let m = p.cross(&f);
            assert!(
                (moment - m).norm() < 1e-12 * p.norm() * f.norm(),
                "{moment} vs {m}"
            );
        }
    }

    /// SFBI's interpolation of a rigid motion of the nodes, u_a = t + (R -
    /// I) x_a with a finite rotation R, moves every point rigidly: the
    /// trilinear shape functions reproduce affine fields exactly
    /// (tolerance 1e-12, rounding).
    #[test]
    fn sfbi_interpolation_reproduces_a_rigid_translation_and_rotation() {
        let (x, el) = skewed();
        let t = Vector3::new(0.2, -0.5, 1.0);
        let r = Rotation3::new(Vector3::new(0.3, -0.2, 0.5));
        let u: Vec<f64> = x
            .iter()
            .flat_map(|p| (t + r * p - p).iter().copied().collect::<Vec<_>>())
            .collect();
        for xi in [[0.3, -0.7, 0.55], [1.0, 1.0, 1.0], [-0.25, 0.6, 0.0]] {
            let p0 = sfbi_position(&el, xi, &x, &[0.0; 24]);
            let p1 = sfbi_position(&el, xi, &x, &u);
            assert!((p1 - (t + r * p0)).norm() < 1e-12, "{p1} vs {}", t + r * p0);
        }
    }

    /// `HexMesh::locate` inverts the trilinear map: the point it finds
    /// interpolates back to the one asked for (1e-12), with xi in [-1, 1]^3.
    #[test]
    fn locate_finds_the_host_element_and_natural_coordinates() {
        let mesh = HexMesh::block([0.0, 0.0, 0.0], [1.0, 0.4, 0.1], [5, 2, 2]);
        let r0: Vec<Vector3<f64>> = mesh.nodes.iter().map(|p| Vector3::from(*p)).collect();
        let u = vec![0.0; 3 * r0.len()];
        for q in [
            [0.123, 0.31, 0.07],
            [0.005, 0.005, 0.005],
            [0.999, 0.2, 0.05],
        ] {
            let (e, xi) = mesh.locate(q, 1e-3).unwrap();
            assert!(xi.iter().all(|v| v.abs() <= 1.0 + 1e-9), "{xi:?}");
            let p = sfbi_position(&mesh.elements[e], xi, &r0, &u);
            assert!((p - Vector3::from(q)).norm() < 1e-12, "{p} vs {q:?}");
        }
        assert!(mesh.locate([2.0, 0.0, 0.0], 1e-3).is_none());
    }

    /// The nearest face of a lattice cell; ties go to the later axis.
    #[test]
    fn nearest_face_prefers_the_later_axis_on_ties() {
        assert_eq!(nearest_face([0, 0, 0], [5, 5, 5], 3), (2, true));
        assert_eq!(nearest_face([0, 0, 0], [5, 5, 1], 2), (1, true));
        assert_eq!(nearest_face([4, 2, 2], [5, 5, 5], 3), (0, false));
        assert_eq!(nearest_face([2, 1, 3], [5, 5, 5], 3), (2, false));
        assert_eq!(nearest_face([2, 1, 2], [5, 5, 5], 3), (1, true));
    }

    /// The fluid-side wall pressure (`wall_pressure = "fluid"`) of a box
    /// floating in still water whose fluid holds the hydrostatic field
    /// p = rho g (H - y): the weighted mean of a linear field is its value
    /// at the weighted centre, so the carry gives the field at each wetted
    /// wall particle exactly (to rounding: 1e-9 relative), and 0 above
    /// the water, where no fluid particle is within re.
    #[test]
    fn fluid_side_pressure_reproduces_a_hydrostatic_field_at_the_wall() {
        let text = "[simulation]\ndimension = 2\ndp = 0.01\nend_time = 0.1\ndt = 1e-3\noutput_interval = 0.1\n\
            [tank]\nmin = [0.0, 0.0]\nmax = [0.6, 0.4]\n\
            [[fluid_blocks]]\nmin = [0.0, 0.0]\nmax = [0.6, 0.2]\n\
            [coupling]\nwall_pressure = \"fluid\"\n\
            [[bodies]]\nname = \"box\"\nkind = \"rigid\"\nposition = [0.3, 0.2]\nmass = 10.0\n\
            inertia = [0.04]\nboundary = { size = [0.2, 0.1] }\n";
        let case = crate::case::Case::parse(text, std::path::Path::new("<test>")).unwrap();
        assert_eq!(case.coupling.wall_pressure, WallPressure::Fluid);
        let mut sim =
            crate::state::Simulation::<2>::from_case(&case, std::path::Path::new("<test>"))
                .unwrap();
        // One step builds the search grid (after a step, as in a run).
        sim.advance().unwrap();
        let (rho, g, h) = (1000.0, 9.81, 0.2);
        {
            let f = sim.fluid_mut();
            for k in 0..f.particles.len() {
                f.particles.pressure[k] = rho * g * (h - f.particles.pos[k][1]);
            }
        }
        let f = sim.fluid();
        let bd = sim.bodies[0].boundary.as_ref().unwrap();
        let (mut wet, mut dry) = (0, 0);
        for bp in bd.particles.iter().filter(|b| b.wall) {
            let k = f.local_index(bp.id).unwrap();
            let y = f.particles.pos[k][1];
            let p = fluid_side_pressure(f, &OneRank, bp.id);
            let near_fluid = (0..f.particles.len()).any(|j| {
                f.particles.kind[j] == crate::particles::Kind::Fluid
                    && (f.particles.pos[j] - f.particles.pos[k]).norm() < f.ops.re
            });
            if near_fluid && y < h {
                let exact = rho * g * (h - y);
                assert!(
                    (p - exact).abs() <= 1e-9 * rho * g * h,
                    "y {y}: {p} vs {exact}"
                );
                wet += 1;
            } else if !near_fluid {
                assert_eq!(p, 0.0);
                dry += 1;
            }
        }
        assert!(wet >= 20 && dry >= 10, "wet {wet}, dry {dry}");
    }
}
