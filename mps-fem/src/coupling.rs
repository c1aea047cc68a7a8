//! Fluid-structure coupling (Sections 2.3-2.4): the bodies' boundary
//! particles and the conventional serial staggered scheme (Fig. 3).
//!
//! A body with `boundary` carries a rectangle of lattice particles (2D):
//! the outer layer wall (in the pressure Poisson equation), the inner
//! layers dummy (number density, extrapolated pressure). Over k fluid steps
//! the wall particles' pressure is averaged (Eq. 23); each wall particle
//! then pushes on the body with p dp^(D-1) along the inward normal of its
//! nearest face (Eq. 24). A beam's particles are grouped by section, each
//! group tied to its nearest node (grouping exchange, Fig. 4): the group's
//! resultant force and moment about the node load that node, and the group
//! moves rigidly with the node's translation and rotation. A rigid body's
//! particles give the total force and moment about the cg (Eqs. 19-20) and
//! move with the rigid kinematics.

use crate::body::Body;
use crate::case::{BodyKind, BodySpec, CaseError};
use crate::fluid::Fluid;
use crate::particles::{Kind, NO_BODY, NO_WALL};
use crate::vector::Vector;
use nalgebra::{Matrix3, Vector3};
use std::path::Path;

/// Marks a rigid body's particle (no beam node).
pub const NO_NODE: u32 = u32::MAX;

/// One boundary particle of a body.
#[derive(Clone, Debug)]
pub struct BoundaryParticle {
    /// Stable particle id in the fluid's particle set.
    pub id: u32,
    /// Wall (carries pressure to the body) or dummy.
    pub wall: bool,
    /// The beam node of its section group; [`NO_NODE`] on a rigid body.
    pub node: u32,
    /// Body frame: the offset from the node's undeformed position (beams)
    /// or the position relative to the cg (rigid bodies).
    pub offset: Vector3<f64>,
    /// Inward normal of the nearest face, body frame.
    pub normal: Vector3<f64>,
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

/// The rectangle (body frame, relative to the cg) a body's boundary fills:
/// (centre, half sizes).
fn rectangle(
    spec: &BodySpec,
    body: &Body,
    k: usize,
    path: &Path,
) -> Result<(Vector3<f64>, [f64; 2]), CaseError> {
    let b = spec.boundary.as_ref().expect("a boundary");
    let err = |f: &str, m: String| CaseError {
        file: path.to_owned(),
        field: format!("bodies[{k}].boundary.{f}"),
        message: format!("body `{}`: {m}", spec.name),
    };
    match spec.kind {
        BodyKind::Beam => {
            if b.size.is_some() {
                return Err(err(
                    "size",
                    "a beam's boundary is its length times `thickness`: give `thickness` only"
                        .into(),
                ));
            }
            let t = match b.thickness {
                Some(t) if t.is_finite() && t > 0.0 => t,
                _ => {
                    return Err(err(
                        "thickness",
                        "missing or not positive: give the plate's thickness (m)".into(),
                    ))
                }
            };
            let e = body.elastic.as_ref().expect("a beam body is elastic");
            let n = e.model.n_nodes();
            let xs: Vec<f64> = (0..n).map(|i| e.r0[i].x).collect();
            let lo = xs.iter().cloned().fold(f64::INFINITY, f64::min);
            let hi = xs.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            // The beam axis: model y = 0, i.e. body y = model_origin.y.
            let c = Vector3::new(0.5 * (lo + hi), body.model_origin.y, 0.0);
            Ok((c, [0.5 * (hi - lo), 0.5 * t]))
        }
        BodyKind::Rigid => {
            if b.thickness.is_some() {
                return Err(err(
                    "thickness",
                    "a rigid body's boundary is a rectangle: give `size = [w, h]`".into(),
                ));
            }
            match b.size.as_deref() {
                Some([w, h]) if *w > 0.0 && *h > 0.0 && w.is_finite() && h.is_finite() => {
                    Ok((Vector3::zeros(), [0.5 * w, 0.5 * h]))
                }
                _ => Err(err(
                    "size",
                    "must be [w, h] (m), both positive, body axes centred on the cg".into(),
                )),
            }
        }
        BodyKind::Solid => Err(err(
            "thickness",
            "solids (SFBI) have no boundary particles in this version".into(),
        )),
    }
}

impl Boundary {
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

/// A placed body rectangle: the body's position and rotation, the
/// rectangle's centre (body frame) and half sizes.
type Placed = (Vector3<f64>, Matrix3<f64>, Vector3<f64>, [f64; 2]);

/// Places each body's boundary particles in the fluid's particle set:
/// fluid, tank walls and dummies within half a spacing of a body's
/// rectangle are removed first, then the body's lattice particles added.
pub fn attach<const D: usize>(
    fluid: &mut Fluid<D>,
    bodies: &mut [Body],
    specs: &[BodySpec],
    dp: f64,
    path: &Path,
) -> Result<Vec<String>, CaseError> {
    let mut rects = Vec::new();
    let mut warnings = Vec::new();
    // A face with dry space behind it (a plate wetted on one side) reads
    // its full pressure only with a wall layer and ceil(re_lap / dp)
    // layers behind it: the void-Dirichlet Laplacian counts missing
    // neighbours as void at p = 0.
    let needed = 1 + (fluid.ops.re_lap / dp - 1e-9).ceil() as i64;
    for (k, (spec, body)) in specs.iter().zip(bodies.iter()).enumerate() {
        if spec.boundary.is_some() {
            let (c, h) = rectangle(spec, body, k, path)?;
            let cells = [
                (2.0 * h[0] / dp).round() as i64,
                (2.0 * h[1] / dp).round() as i64,
            ];
            if cells[0] < 3 || cells[1] < 3 {
                return Err(CaseError {
                    file: path.to_owned(),
                    field: format!("bodies[{k}].boundary"),
                    message: format!(
                        "body `{}`: the rectangle {:.4} x {:.4} m holds {} x {} particles at dp = {dp}; \
                         at least 3 across are needed (a wall layer on each side and a dummy between)",
                        spec.name,
                        2.0 * h[0],
                        2.0 * h[1],
                        cells[0],
                        cells[1]
                    ),
                });
            }
            let across = cells[0].min(cells[1]);
            if fluid.params.void_dirichlet && across < needed {
                warnings.push(format!(
                    "warning: body `{}`: {across} particle layers across its boundary at dp = {dp}; a face \
                     with dry space behind it needs {needed} (a wall layer and ceil(re_laplacian) behind it) \
                     to read its full pressure: make the boundary thicker (bodies[{k}].boundary), or wet \
                     both sides",
                    spec.name
                ));
            }
            rects.push((k, c, h, cells));
        }
    }
    if rects.is_empty() {
        return Ok(warnings);
    }
    // Remove what overlaps a body.
    let p = &mut fluid.particles;
    let tol = 0.5 * dp * (1.0 - 1e-3);
    let inside = |x: &Vector3<f64>, body: &Body, c: &Vector3<f64>, h: &[f64; 2]| {
        let r = body.rigid.rotation().transpose() * (x - body.rigid.position) - c;
        r.x.abs() < h[0] + tol && r.y.abs() < h[1] + tol
    };
    let keep: Vec<bool> = p
        .pos
        .iter()
        .map(|x| {
            let x3 = to3(x);
            !rects
                .iter()
                .any(|(k, c, h, _)| inside(&x3, &bodies[*k], c, h))
        })
        .collect();
    p.retain(&keep);
    // Where two bodies' rectangles overlap (the wedge's keel), the earlier
    // body keeps its particles: coincident particles would make the
    // kernel infinite.
    let placed: Vec<Placed> = rects
        .iter()
        .map(|(k, c, h, _)| {
            let b = &bodies[*k];
            (b.rigid.position, b.rigid.rotation(), *c, *h)
        })
        .collect();
    for (n_rect, (k, c, h, cells)) in rects.into_iter().enumerate() {
        let taken = |x: &Vector3<f64>| {
            placed[..n_rect].iter().any(|(pos, rot, c, h)| {
                let r = rot.transpose() * (x - pos) - c;
                r.x.abs() < h[0] + tol && r.y.abs() < h[1] + tol
            })
        };
        let body = &mut bodies[k];
        let (nx, ny) = (cells[0], cells[1]);
        // Lattice of the rectangle: spacing dp, cell centres.
        let sx = 2.0 * h[0] / nx as f64;
        let sy = 2.0 * h[1] / ny as f64;
        let local = |i: i64, j: i64| {
            c + Vector3::new(
                -h[0] + (i as f64 + 0.5) * sx,
                -h[1] + (j as f64 + 0.5) * sy,
                0.0,
            )
        };
        // The nearest face of cell (i, j): (along y?, low side?); ties go
        // to the faces across the thickness (a plate's wetted faces).
        let face = |i: i64, j: i64| {
            let dx = i.min(nx - 1 - i);
            let dy = j.min(ny - 1 - j);
            if dy <= dx {
                (true, 2 * j < ny - 1)
            } else {
                (false, 2 * i < nx - 1)
            }
        };
        let nodes: Vec<Vector3<f64>> = match &body.elastic {
            Some(e) => e.r0.clone(),
            None => Vec::new(),
        };
        let mut list = Vec::new();
        let mut cell_of = Vec::new();
        let mut wall_id = std::collections::HashMap::new();
        let first = p.len();
        for j in 0..ny {
            for i in 0..nx {
                let wall = i == 0 || j == 0 || i == nx - 1 || j == ny - 1;
                let r = local(i, j);
                if taken(&body.rigid.to_global(&r)) {
                    continue;
                }
                let (along_y, low) = face(i, j);
                let normal = match (along_y, low) {
                    (true, true) => Vector3::y(),
                    (true, false) => -Vector3::y(),
                    (false, true) => Vector3::x(),
                    (false, false) => -Vector3::x(),
                };
                let (node, offset) = if nodes.is_empty() {
                    (NO_NODE, r)
                } else {
                    let best = (0..nodes.len())
                        .min_by(|&a, &b| {
                            (nodes[a].x - r.x)
                                .abs()
                                .total_cmp(&(nodes[b].x - r.x).abs())
                        })
                        .unwrap_or(0);
                    (best as u32, r - nodes[best])
                };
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
                    wall_id.insert((i, j), id);
                }
                cell_of.push((i, j));
                list.push(BoundaryParticle {
                    id,
                    wall,
                    node,
                    offset,
                    normal,
                    pressure_sum: 0.0,
                });
            }
        }
        // Dummies take their pressure from the wall particle of the nearest face.
        for (n, bp) in list.iter().enumerate() {
            if bp.wall {
                continue;
            }
            let (i, j) = cell_of[n];
            let w = match face(i, j) {
                (true, true) => (i, 0),
                (true, false) => (i, ny - 1),
                (false, true) => (0, j),
                (false, false) => (nx - 1, j),
            };
            p.wall_ref[first + n] = wall_id.get(&w).copied().unwrap_or(NO_WALL);
        }
        let probes = probe_particles(&specs[k], body, &list, dp, k, path)?;
        body.boundary = Some(Boundary {
            particles: list,
            probes,
            samples: 0,
            force: Vector3::zeros(),
            moment: Vector3::zeros(),
            max_speed: 0.0,
            force_history: [Vector3::zeros(); 2],
            flips: 0,
            mean_pressure: 0.0,
            used: None,
        });
    }
    debug_assert!(p.body.len() == p.len() && p.body.iter().all(|&b| b == NO_BODY || b < 1 << 20));
    fluid.invalidate();
    Ok(warnings)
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
    let rest = |bp: &BoundaryParticle| match &body.elastic {
        Some(e) if bp.node != NO_NODE => e.r0[bp.node as usize] + bp.offset,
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
    let mut out = Vec::new();
    for b in bodies {
        let Some(bd) = &b.boundary else { continue };
        for (_, ids) in &bd.probes {
            let sum: f64 = ids
                .iter()
                .map(|&n| fluid.particles.pressure[fluid.index_of(bd.particles[n].id)])
                .sum();
            out.push(sum / ids.len().max(1) as f64);
        }
    }
    out
}

/// Adds the fluid step's wall pressures to each body's sums (Eq. 23).
pub fn accumulate<const D: usize>(fluid: &Fluid<D>, bodies: &mut [Body]) {
    for b in bodies {
        let Some(bd) = &mut b.boundary else { continue };
        for bp in &mut bd.particles {
            if bp.wall {
                bp.pressure_sum += fluid.particles.pressure[fluid.index_of(bp.id)];
            }
        }
        bd.samples += 1;
    }
}

/// The global position and velocity rotation of a boundary particle for the
/// body's current state: (position, A R(theta_node), node position).
fn placement(
    body: &Body,
    bp: &BoundaryParticle,
    u: Option<&[f64]>,
) -> (Vector3<f64>, Matrix3<f64>, Vector3<f64>) {
    let a = body.rigid.rotation();
    match (&body.elastic, u) {
        (Some(e), Some(u)) if bp.node != NO_NODE => {
            let i = bp.node as usize;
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
    dim: usize,
    dp: f64,
    density: f64,
    gravity: Vector3<f64>,
    face_pressure: bool,
) -> Option<InterfaceLoads> {
    let bd = body.boundary.as_ref()?;
    let u = body.elastic.as_ref().map(|e| e.displacement());
    let n_nodes = body.elastic.as_ref().map_or(0, |e| e.model.n_nodes());
    let mut nodal = vec![(Vector3::zeros(), Vector3::zeros()); n_nodes];
    let area = dp.powi(dim as i32 - 1);
    let samples = bd.samples.max(1) as f64;
    let (mut ft, mut mt) = (Vector3::zeros(), Vector3::zeros());
    let (mut psum, mut pn) = (0.0, 0usize);
    for bp in bd.particles.iter().filter(|b| b.wall) {
        let mut p = bp.pressure_sum / samples;
        let (x, rot, xn) = placement(body, bp, u.as_deref());
        let n_in = rot * bp.normal;
        if face_pressure && p > 0.0 {
            // The face lies half a spacing out along -n_in.
            p = (p - density * gravity.dot(&n_in) * 0.5 * dp).max(0.0);
        }
        if p > 0.0 {
            psum += p;
            pn += 1;
        }
        let f = n_in * (p * area);
        ft += f;
        mt += (x - body.rigid.position).cross(&f);
        if bp.node != NO_NODE {
            let i = bp.node as usize;
            nodal[i].0 += f;
            nodal[i].1 += (x - xn).cross(&f);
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
    dim: usize,
    dp: f64,
    density: f64,
    gravity: Vector3<f64>,
    face_pressure: bool,
    relaxation: f64,
) -> (Vector3<f64>, Vector3<f64>) {
    let Some(new) = measure_loads(body, dim, dp, density, gravity, face_pressure) else {
        return (Vector3::zeros(), Vector3::zeros());
    };
    let loads = match body.boundary.as_ref().and_then(|bd| bd.used.as_ref()) {
        Some(prev) => prev.towards(&new, relaxation),
        None => new,
    };
    apply_loads(body, loads)
}

/// Moves a body's boundary particles to its new state; velocities are the
/// rigid kinematics (rigid bodies) or the displacement over the structural
/// step `dt` (beams). Returns the largest speed.
pub fn move_boundary<const D: usize>(fluid: &mut Fluid<D>, body: &mut Body, dt: f64) -> f64 {
    let Some(bd) = &body.boundary else {
        return 0.0;
    };
    let u = body.elastic.as_ref().map(|e| e.displacement());
    let mut vmax = 0.0f64;
    for bp in &bd.particles {
        let (x, _, _) = placement(body, bp, u.as_deref());
        let v = if body.elastic.is_none() {
            body.rigid.velocity_at(&bp.offset)
        } else {
            let k = fluid.index_of(bp.id);
            (x - to3(&fluid.particles.pos[k])) / dt
        };
        let k = fluid.index_of(bp.id);
        fluid.particles.pos[k] = from3::<D>(&x);
        fluid.particles.vel[k] = from3::<D>(&v);
        vmax = vmax.max(v.norm());
    }
    if let Some(bd) = &mut body.boundary {
        bd.max_speed = vmax;
    }
    vmax
}
