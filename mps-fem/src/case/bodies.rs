//! The `[[bodies]]` tables of a case: rigid bodies, beams and solids, their
//! supports, loads, moorings and output nodes (README, "Structures").

use crate::beam::{BeamGeometry, BeamTheory, MassModel};
use crate::body::Constraints;
use crate::newmark::{LinearSolver, NewmarkParams, NewtonSettings};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BodyKind {
    Rigid,
    Beam,
    Solid,
}

/// How the body frame moves.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Motion {
    /// Eqs. 19-20 under the loads (DOFs in `fixed` excepted).
    #[default]
    Free,
    /// The frame never moves (a cantilever clamped to the ground).
    Fixed,
    /// Constant `velocity` and `angular_velocity` whatever the loads.
    Prescribed,
}

/// The elastic state a body starts in.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Initial {
    /// Undeformed and at rest.
    #[default]
    Rest,
    /// In static equilibrium under the loads acting at t = 0 (a load with
    /// `until = 0` then releases it: a plucked beam).
    Static,
}

/// A node: its index, a point (the nearest node, model coordinates), or a
/// name: an `output_nodes` name, "first", "last", or "min-x" / "max-x"
/// (every node on that end face of a solid; the end node of a beam).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum NodeRef {
    Index(usize),
    Point(Vec<f64>),
    Name(String),
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BeamSpec {
    /// A beam table CSV (beam-props output), relative to the case file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub table: Option<String>,
    /// Uniform beam: length (m), elements, and section.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub length: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub elements: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub area: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub second_moment: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub second_moment_lateral: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub torsion_constant: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shear_area: Option<f64>,
    /// kg/m; or give `density` (kg/m^3) and mass_per_length = density area.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass_per_length: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub density: Option<f64>,
    pub youngs_modulus: f64,
    /// Give `shear_modulus` or `poisson_ratio` (default 0.3).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shear_modulus: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub poisson_ratio: Option<f64>,
    #[serde(default)]
    pub theory: BeamTheory,
    #[serde(default)]
    pub mass: MassModel,
    /// "linear" (default) or "corotational" (2D large deflections, Newton
    /// iterations each step; `motion = "fixed"` bodies only).
    #[serde(default, skip_serializing_if = "is_linear")]
    pub geometry: BeamGeometry,
    /// Corotational Newton iterations: relative residual tolerance
    /// (default 1e-9) and the most iterations per step (default 25).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub newton_tolerance: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub newton_max_iterations: Option<usize>,
}

fn is_linear(g: &BeamGeometry) -> bool {
    *g == BeamGeometry::Linear
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolidSpec {
    /// A structured block of hexahedra (model coordinates).
    pub min: Vec<f64>,
    pub max: Vec<f64>,
    pub cells: Vec<usize>,
    pub youngs_modulus: f64,
    pub poisson_ratio: f64,
    pub density: f64,
    #[serde(default)]
    pub mass: MassModel,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SupportSpec {
    pub node: NodeRef,
    /// "ux", "uy", "uz", "rx", "ry", "rz" or "all".
    pub dofs: Vec<String>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoadSpec {
    /// Where a point load acts; leave out for a distributed load, or for a
    /// force at the centre of gravity of a rigid body.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub node: Option<NodeRef>,
    /// N, global axes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub force: Option<Vec<f64>>,
    /// N m (beams); one component in 2D.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub moment: Option<Vec<f64>>,
    /// Uniform load, N/m on a beam, N/m^3 on a solid, global axes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distributed: Option<Vec<f64>>,
    /// Active for from <= t < until (s).
    #[serde(default)]
    pub from: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub until: Option<f64>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MooringSpec {
    /// Global anchor point.
    pub anchor: Vec<f64>,
    /// Attachment point, model coordinates (rigid: relative to the cg).
    pub attach: Vec<f64>,
    /// N/m (the paper's platform: 400).
    pub stiffness: f64,
    /// m; default: the initial anchor-attachment distance.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rest_length: Option<f64>,
    /// A cable: no force when shorter than its rest length.
    #[serde(default)]
    pub slack: bool,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodySpec {
    pub name: String,
    pub kind: BodyKind,
    #[serde(default)]
    pub motion: Motion,
    /// Rigid DOFs held fixed (global axes): "x", "y", "z", "rx", "ry", "rz".
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub fixed: Vec<String>,
    /// Global position of the centre of gravity (rigid) or of the model's
    /// origin (beam, solid).
    pub position: Vec<f64>,
    /// 2D: [theta]; 3D: [alpha, beta, theta] (rad), see README.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub euler_angles: Option<Vec<f64>>,
    /// Initial (or prescribed) velocity of the cg (m/s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity: Option<Vec<f64>>,
    /// 2D: [omega_z]; 3D: [wx, wy, wz] (rad/s, global axes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angular_velocity: Option<Vec<f64>>,
    /// kg; rigid: required; elastic: default from the model.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass: Option<f64>,
    /// kg m^2 about the cg, body axes: 2D [Izz]; 3D [Ixx, Iyy, Izz] or 9.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inertia: Option<Vec<f64>>,
    /// The body feels the case's gravity.
    #[serde(default = "yes")]
    pub gravity: bool,
    /// Held still (rigid frame and elastic field) until this time (s)
    /// while the fluid's pressure builds up from zero, its fluid loads
    /// measured and relaxed meanwhile: a start from equilibrium (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hold_until: Option<f64>,
    /// Added-mass correction of the weak coupling (kg; 2D: per metre): an
    /// estimate of the fluid's added mass m_a, solved with the body's
    /// rigid motion, (m + m_a) a_new = F + m_a a_prev (`body::AddedMass`),
    /// the cheap remedy for the added-mass instability of a light body.
    /// Default 0 (none).
    #[serde(default)]
    pub added_mass: f64,
    /// The rotational part (kg m^2 about the cg; 2D: per metre), about
    /// every axis; default: added_mass times the body's I / m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub added_inertia: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beam: Option<BeamSpec>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub solid: Option<SolidSpec>,
    #[serde(default)]
    pub constraints: Constraints,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub supports: Vec<SupportSpec>,
    /// Eq. 15: C = alpha M + beta K.
    #[serde(default)]
    pub rayleigh_alpha: f64,
    #[serde(default)]
    pub rayleigh_beta: f64,
    #[serde(default)]
    pub newmark: NewmarkParams,
    #[serde(default)]
    pub solver: LinearSolver,
    #[serde(default)]
    pub initial: Initial,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub loads: Vec<LoadSpec>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub moorings: Vec<MooringSpec>,
    /// Nodes written to nodes.csv, by name (`mps-fem run --all-nodes` for all).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub output_nodes: BTreeMap<String, NodeRef>,
    /// The body's boundary particles in the fluid: a box (a rectangle in
    /// 2D) of `size` about a rigid body's cg, of a beam's length times
    /// `thickness` (3D: times `width`), or a solid's hexahedron block.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub boundary: Option<BoundarySpec>,
    /// Pressure probes on the body's wetted surface, by name: points in
    /// the model frame (beams: x along the axis from node 0, y across it;
    /// rigid bodies: body axes about the cg). Each reads the wall
    /// particles nearest the point; columns of probes.csv.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub pressure_probes: BTreeMap<String, Vec<f64>>,
}

/// `boundary = { size = [w, h] }` / `{ size = [w, h, d] }` (rigid bodies,
/// centred on the cg, body axes), `{ thickness = T }` (2D beams),
/// `{ thickness = T, width = W }` (3D beams: W along y, T along z, centred
/// on the axis) or `{}` (solids: the hexahedron block); or, in 3D and for
/// any kind, `{ particles = "ship.vtu" }`: the wall and dummy particles of
/// an mps-gen particle set (global positions at t = 0, path relative to
/// the case file).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoundarySpec {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub particles: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thickness: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub width: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub size: Option<Vec<f64>>,
}

fn yes() -> bool {
    true
}

use super::CaseError;
use crate::beam::{Beam, BeamSection, BeamTable};
use crate::body::{
    mass_properties, AddedMass, Body, BodyLoads, DistributedLoad, Elastic, ElasticModel,
    FrameState, NodalLoad, RigidLoad,
};
use crate::hexahedron::{HexMaterial, HexMesh, Solid};
use crate::mooring::Mooring;
use crate::rigid::{Prescribed, RigidBody};
use nalgebra::{Matrix3, Vector3};
use std::path::Path;

/// Builds body k of a case: `dim` the case's dimension, `gravity` its
/// gravity (3 components), `dt` the structural step.
pub fn build_body(
    spec: &BodySpec,
    k: usize,
    dim: usize,
    gravity: Vector3<f64>,
    dt: f64,
    path: &Path,
) -> Result<Body, CaseError> {
    let field = |f: &str| format!("bodies[{k}].{f}");
    let err = |f: &str, m: String| CaseError {
        file: path.to_owned(),
        field: field(f),
        message: format!("body `{}`: {m}", spec.name),
    };
    let vec3 = |f: &str, v: &[f64], n: usize| -> Result<Vector3<f64>, CaseError> {
        if v.len() != n {
            return Err(err(
                f,
                format!("must have {n} components (got {})", v.len()),
            ));
        }
        if v.iter().any(|x| !x.is_finite()) {
            return Err(err(f, "components must be finite numbers".into()));
        }
        let mut out = Vector3::zeros();
        out.as_mut_slice()[..n].copy_from_slice(v);
        Ok(out)
    };
    // Rotations: 1 component in 2D (about z), 3 in 3D.
    let rot3 = |f: &str, v: &[f64]| -> Result<Vector3<f64>, CaseError> {
        if dim == 2 {
            let r = vec3(f, v, 1)?;
            Ok(Vector3::new(0.0, 0.0, r.x))
        } else {
            vec3(f, v, 3)
        }
    };
    let positive = |f: &str, v: Option<f64>, what: &str| -> Result<f64, CaseError> {
        match v {
            Some(x) if x.is_finite() && x > 0.0 => Ok(x),
            Some(x) => Err(err(
                f,
                format!("must be a positive number of {what} (got {x})"),
            )),
            None => Err(err(f, format!("missing: give the {what}"))),
        }
    };
    if spec.name.is_empty() || spec.name.contains(',') || spec.name.contains('"') {
        return Err(err(
            "name",
            "must be a non-empty name without commas or quotes".into(),
        ));
    }
    let position = vec3("position", &spec.position, dim)?;
    let angles = match &spec.euler_angles {
        None => [0.0; 3],
        Some(v) if dim == 2 => [0.0, 0.0, vec3("euler_angles", v, 1)?.x],
        Some(v) => {
            let a = vec3("euler_angles", v, 3)?;
            [a.x, a.y, a.z]
        }
    };
    let orientation = RigidBody::from_euler(angles[0], angles[1], angles[2]);
    let velocity = match &spec.velocity {
        Some(v) => vec3("velocity", v, dim)?,
        None => Vector3::zeros(),
    };
    let omega = match &spec.angular_velocity {
        Some(v) => rot3("angular_velocity", v)?,
        None => Vector3::zeros(),
    };
    for (f, v) in [
        ("rayleigh_alpha", spec.rayleigh_alpha),
        ("rayleigh_beta", spec.rayleigh_beta),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(err(f, format!("must be >= 0 (got {v}); 0 is no damping")));
        }
    }
    spec.newmark.validate().map_err(|m| err("newmark", m))?;

    // The elastic model.
    let model = match (spec.kind, &spec.beam, &spec.solid) {
        (BodyKind::Rigid, None, None) => None,
        (BodyKind::Rigid, _, _) => {
            return Err(err(
                "kind",
                "a rigid body takes no [bodies.beam] or [bodies.solid] table; use kind = \"beam\" or \"solid\"".into(),
            ))
        }
        (BodyKind::Beam, Some(b), None) => Some(ElasticModel::Beam(beam_of(b, dim, path, &err)?)),
        (BodyKind::Solid, None, Some(s)) => {
            if dim != 3 {
                return Err(err("kind", "solids need a 3D case; use a beam in 2D".into()));
            }
            let mesh = HexMesh::block(
                to3(&s.min).ok_or_else(|| err("solid.min", "must have 3 finite components".into()))?,
                to3(&s.max).ok_or_else(|| err("solid.max", "must have 3 finite components".into()))?,
                match s.cells.as_slice() {
                    [a, b, c] if *a > 0 && *b > 0 && *c > 0 => [*a, *b, *c],
                    _ => return Err(err("solid.cells", "must be 3 positive cell counts, e.g. [40, 4, 10]".into())),
                },
            );
            mesh.validate().map_err(|m| err("solid", m))?;
            positive("solid.youngs_modulus", Some(s.youngs_modulus), "pascals")?;
            positive("solid.density", Some(s.density), "kg/m^3")?;
            if !(s.poisson_ratio > -1.0 && s.poisson_ratio < 0.5) {
                return Err(err("solid.poisson_ratio", format!("must lie in (-1, 0.5) (got {})", s.poisson_ratio)));
            }
            Some(ElasticModel::Solid(Solid {
                mesh,
                material: HexMaterial {
                    youngs_modulus: s.youngs_modulus,
                    poisson_ratio: s.poisson_ratio,
                    density: s.density,
                },
                mass: s.mass,
            }))
        }
        (BodyKind::Beam, _, _) => {
            return Err(err("beam", "a beam body needs one [bodies.beam] table (and no [bodies.solid])".into()))
        }
        (BodyKind::Solid, _, _) => {
            return Err(err("solid", "a solid body needs one [bodies.solid] table (and no [bodies.beam])".into()))
        }
    };
    if let Some(m) = &model {
        if m.dim() != dim {
            return Err(err(
                "kind",
                format!("a {}D model in a {dim}D case", m.dim()),
            ));
        }
    }

    // Mass properties: given, or the model's.
    let (mass, cg_model, inertia) = match &model {
        Some(m) => {
            let (mm, cg, i) = mass_properties(m);
            (spec.mass.unwrap_or(mm), cg, i)
        }
        None => (
            positive("mass", spec.mass, "kilograms")?,
            Vector3::zeros(),
            Matrix3::zeros(),
        ),
    };
    positive("mass", Some(mass), "kilograms")?;
    let inertia = match (&spec.inertia, dim) {
        (Some(v), 2) if v.len() == 1 => {
            let mut i = inertia;
            i[(2, 2)] = v[0];
            i
        }
        (Some(v), 3) if v.len() == 3 => Matrix3::from_diagonal(&Vector3::new(v[0], v[1], v[2])),
        (Some(v), 3) if v.len() == 9 => Matrix3::from_row_slice(v),
        (Some(v), _) => {
            return Err(err(
                "inertia",
                format!(
                    "has {} components: give [Izz] in 2D, [Ixx, Iyy, Izz] or all 9 in 3D (kg m^2, body axes, about the cg)",
                    v.len()
                ),
            ))
        }
        (None, _) if model.is_none() => {
            return Err(err("inertia", "missing: a rigid body needs its inertia about the cg ([Izz] in 2D, [Ixx, Iyy, Izz] in 3D)".into()))
        }
        (None, _) => inertia,
    };
    let cg_global = position + orientation * cg_model;
    let mut rigid = RigidBody::new(dim, mass, inertia, cg_global);
    rigid.orientation = orientation;
    rigid.velocity = velocity;
    rigid.omega = omega;
    let spinning = spec.motion == Motion::Fixed && (velocity.norm() > 0.0 || omega.norm() > 0.0);
    if spinning {
        return Err(err(
            "motion",
            "a fixed body cannot have a velocity; use motion = \"prescribed\"".into(),
        ));
    }
    match spec.motion {
        Motion::Free => {}
        Motion::Fixed => rigid.fixed = [true; 6],
        Motion::Prescribed => {
            rigid.prescribed = Some(Prescribed { velocity, omega });
        }
    }
    let names: &[&str] = if dim == 2 {
        &["x", "y", "rz"]
    } else {
        &["x", "y", "z", "rx", "ry", "rz"]
    };
    for f in &spec.fixed {
        let idx = match f.as_str() {
            "x" => 0,
            "y" => 1,
            "z" if dim == 3 => 2,
            "rx" if dim == 3 => 3,
            "ry" if dim == 3 => 4,
            "rz" => 5,
            _ => {
                return Err(err(
                    "fixed",
                    format!("`{f}` is not a rigid DOF of a {dim}D body; use {names:?}"),
                ))
            }
        };
        rigid.fixed[idx] = true;
    }
    if dim == 2 {
        // In-plane motion only.
        rigid.fixed[2] = true;
        rigid.fixed[3] = true;
        rigid.fixed[4] = true;
    }
    rigid.validate().map_err(|m| err("inertia", m))?;

    // Loads.
    let g = if spec.gravity {
        gravity
    } else {
        Vector3::zeros()
    };
    let mut loads = BodyLoads {
        gravity: g,
        ..Default::default()
    };
    let names_map = &spec.output_nodes;
    for (j, l) in spec.loads.iter().enumerate() {
        let lf = |f: &str| format!("loads[{j}].{f}");
        let until = l.until.unwrap_or(f64::INFINITY);
        if !(l.from.is_finite() && l.from >= 0.0) || until.is_nan() || until < l.from {
            return Err(err(&lf("until"), "needs 0 <= from <= until (s)".into()));
        }
        let force = match &l.force {
            Some(v) => vec3(&lf("force"), v, dim)?,
            None => Vector3::zeros(),
        };
        let moment = match &l.moment {
            Some(v) => rot3(&lf("moment"), v)?,
            None => Vector3::zeros(),
        };
        match (&model, &l.node, &l.distributed) {
            (_, Some(_), Some(_)) => {
                return Err(err(
                    &lf("distributed"),
                    "a load is either at a `node` or `distributed`, not both".into(),
                ))
            }
            (Some(m), None, Some(q)) => {
                if l.force.is_some() || l.moment.is_some() {
                    return Err(err(
                        &lf("force"),
                        "a distributed load takes `distributed` only".into(),
                    ));
                }
                loads.distributed.push(DistributedLoad {
                    load: vec3(&lf("distributed"), q, dim)?,
                    from: l.from,
                    until,
                });
                let _ = m;
            }
            (None, None, None) => loads.at_cg.push(RigidLoad {
                force,
                moment,
                from: l.from,
                until,
            }),
            (Some(m), Some(n), None) => {
                let nodes = resolve_nodes(m, n, names_map).map_err(|e| err(&lf("node"), e))?;
                let share = 1.0 / nodes.len() as f64;
                if !m.rotational_dofs() && l.moment.is_some() {
                    return Err(err(
                        &lf("moment"),
                        "solids have no rotational DOFs; apply forces".into(),
                    ));
                }
                for i in nodes {
                    loads.nodal.push(NodalLoad {
                        node: i,
                        force: share * force,
                        moment: share * moment,
                        from: l.from,
                        until,
                    });
                }
            }
            (Some(_), None, None) => {
                return Err(err(
                    &lf("node"),
                    "missing: give the `node` a point load acts on, or `distributed`".into(),
                ))
            }
            (None, _, _) => {
                return Err(err(
                    &lf("node"),
                    "a rigid body takes loads at its cg: leave out `node` and `distributed`".into(),
                ))
            }
        }
    }
    let mut moorings = Vec::new();
    for (j, mo) in spec.moorings.iter().enumerate() {
        let mf = |f: &str| format!("moorings[{j}].{f}");
        let anchor = vec3(&mf("anchor"), &mo.anchor, dim)?;
        let attach = vec3(&mf("attach"), &mo.attach, dim)? - cg_model;
        let initial = (rigid.to_global(&attach) - anchor).norm();
        let m = Mooring {
            anchor,
            attach,
            stiffness: mo.stiffness,
            rest_length: mo.rest_length.unwrap_or(initial),
            slack: mo.slack,
        };
        m.validate().map_err(|e| err(&mf("stiffness"), e))?;
        moorings.push(m);
    }

    // The elastic part: constraints, supports, Newmark.
    let elastic = match model {
        None => None,
        Some(m) => {
            let mut supports = Vec::new();
            for (j, s) in spec.supports.iter().enumerate() {
                let nodes = resolve_nodes(&m, &s.node, names_map)
                    .map_err(|e| err(&format!("supports[{j}].node"), e))?;
                for i in nodes {
                    for d in &s.dofs {
                        supports.extend(
                            dof_names(&m, i, d)
                                .map_err(|e| err(&format!("supports[{j}].dofs"), e))?,
                        );
                    }
                }
            }
            let newton = newton_of(spec, &err)?;
            let mut e = Elastic::new(
                &spec.name,
                m,
                spec.constraints,
                &supports,
                cg_model,
                (spec.rayleigh_alpha, spec.rayleigh_beta),
                spec.newmark,
                spec.solver,
                dt,
            )
            .map_err(|b| err("constraints", b.message))?;
            e.newton = newton;
            let frame = FrameState::of(&rigid);
            let res = match spec.initial {
                Initial::Rest => e.initialise(&frame, &loads),
                // Equilibrium under the loads on just before t = 0, then
                // the acceleration of the loads at t = 0 (a released pluck).
                Initial::Static => e
                    .solve_static(&frame, &loads, 0.0)
                    .and_then(|_| e.initialise(&frame, &loads)),
            };
            res.map_err(|x| {
                err(
                    "initial",
                    format!("the initial state cannot be solved: {x}"),
                )
            })?;
            Some(e)
        }
    };
    let hold_until = match spec.hold_until {
        None => 0.0,
        Some(t) if t.is_finite() && t >= 0.0 => t,
        Some(t) => {
            return Err(err(
                "hold_until",
                format!("must be a time >= 0 in seconds (got {t}); 0 releases the body at once"),
            ))
        }
    };
    let added_mass = added_mass_of(spec, mass, &inertia, dim, &err)?;
    let mut output_nodes = Vec::new();
    for (name, n) in names_map {
        if let Some(e) = &elastic {
            let nodes = resolve_nodes(&e.model, n, names_map)
                .map_err(|m| err(&format!("output_nodes.{name}"), m))?;
            if nodes.len() != 1 {
                return Err(err(
                    &format!("output_nodes.{name}"),
                    "must name one node (an index or a point)".into(),
                ));
            }
            output_nodes.push((name.clone(), nodes[0]));
        } else {
            return Err(err(
                "output_nodes",
                "a rigid body has no nodes; its motion is in bodies.csv".into(),
            ));
        }
    }
    Ok(Body {
        name: spec.name.clone(),
        rigid,
        elastic,
        moorings,
        loads,
        model_origin: -cg_model,
        output_nodes,
        applied_force: Vector3::zeros(),
        applied_moment: Vector3::zeros(),
        boundary: None,
        hold_until,
        added_mass,
    })
}

/// The added-mass correction of a body spec (`added_mass`,
/// `added_inertia`), checked: finite and >= 0.
fn added_mass_of(
    spec: &BodySpec,
    mass: f64,
    inertia: &Matrix3<f64>,
    dim: usize,
    err: &impl Fn(&str, String) -> CaseError,
) -> Result<AddedMass, CaseError> {
    let ok = |v: f64| v.is_finite() && v >= 0.0;
    if !ok(spec.added_mass) {
        return Err(err(
            "added_mass",
            format!(
                "must be a mass >= 0 in kilograms{} (got {}); 0 turns the correction off",
                if dim == 2 { " per metre" } else { "" },
                spec.added_mass
            ),
        ));
    }
    // The body's own mean radius of gyration squared, I / m.
    let i_own = if dim == 2 {
        inertia[(2, 2)]
    } else {
        inertia.trace() / 3.0
    };
    let added_inertia = match spec.added_inertia {
        None => spec.added_mass * i_own / mass,
        Some(v) if ok(v) => v,
        Some(v) => {
            return Err(err(
                "added_inertia",
                format!("must be >= 0 in kg m^2 (got {v}); leave it out for added_mass I / m"),
            ))
        }
    };
    Ok(AddedMass {
        mass: spec.added_mass,
        inertia: added_inertia,
    })
}

fn to3(v: &[f64]) -> Option<[f64; 3]> {
    match v {
        [a, b, c] if v.iter().all(|x| x.is_finite()) => Some([*a, *b, *c]),
        _ => None,
    }
}

/// The beam of a `[bodies.beam]` table: from a beam-table CSV or uniform.
fn beam_of(
    b: &BeamSpec,
    dim: usize,
    path: &Path,
    err: &dyn Fn(&str, String) -> CaseError,
) -> Result<Beam, CaseError> {
    let e = b.youngs_modulus;
    if !(e.is_finite() && e > 0.0) {
        return Err(err(
            "beam.youngs_modulus",
            format!("must be a positive number of pascals (got {e})"),
        ));
    }
    let g = match (b.shear_modulus, b.poisson_ratio) {
        (Some(_), Some(_)) => {
            return Err(err(
                "beam.shear_modulus",
                "give `shear_modulus` or `poisson_ratio`, not both".into(),
            ))
        }
        (Some(g), None) => g,
        (None, nu) => {
            let nu = nu.unwrap_or(0.3);
            if !(nu > -1.0 && nu < 0.5) {
                return Err(err(
                    "beam.poisson_ratio",
                    format!("must lie in (-1, 0.5) (got {nu})"),
                ));
            }
            e / (2.0 * (1.0 + nu))
        }
    };
    if !(g.is_finite() && g > 0.0) {
        return Err(err(
            "beam.shear_modulus",
            format!("must be a positive number of pascals (got {g})"),
        ));
    }
    let beam = match &b.table {
        Some(t) => {
            let uniform = [
                ("length", b.length.is_some()),
                ("elements", b.elements.is_some()),
                ("area", b.area.is_some()),
                ("second_moment", b.second_moment.is_some()),
                ("mass_per_length", b.mass_per_length.is_some()),
                ("density", b.density.is_some()),
            ];
            if let Some((f, _)) = uniform.iter().find(|(_, set)| *set) {
                return Err(err(
                    &format!("beam.{f}"),
                    "comes from the beam table when `table` is given; leave it out".into(),
                ));
            }
            let file = path.parent().unwrap_or(Path::new(".")).join(t);
            let table = BeamTable::read(&file).map_err(|m| err("beam.table", m))?;
            Beam::from_table(dim, &table, e, g, b.theory, b.mass)
                .map_err(|m| err("beam.table", format!("{}: {m}", file.display())))?
        }
        None => {
            let need = |f: &str, v: Option<f64>, what: &str| -> Result<f64, CaseError> {
                match v {
                    Some(x) if x.is_finite() && x > 0.0 => Ok(x),
                    Some(x) => Err(err(
                        &format!("beam.{f}"),
                        format!("must be a positive number of {what} (got {x})"),
                    )),
                    None => Err(err(
                        &format!("beam.{f}"),
                        format!(
                            "missing: a uniform beam needs `{f}` ({what}), or give a beam `table`"
                        ),
                    )),
                }
            };
            let length = need("length", b.length, "metres")?;
            let area = need("area", b.area, "m^2")?;
            let second_moment = need("second_moment", b.second_moment, "m^4")?;
            let elements = match b.elements {
                Some(n) if n > 0 => n,
                _ => return Err(err("beam.elements", "must be at least 1 (e.g. 20)".into())),
            };
            let mass_per_length = match (b.mass_per_length, b.density) {
                (Some(_), Some(_)) => {
                    return Err(err(
                        "beam.density",
                        "give `mass_per_length` or `density`, not both".into(),
                    ))
                }
                (Some(m), None) => need("mass_per_length", Some(m), "kg/m")?,
                (None, Some(r)) => need("density", Some(r), "kg/m^3")? * area,
                (None, None) => {
                    return Err(err(
                        "beam.density",
                        "missing: give `density` (kg/m^3) or `mass_per_length` (kg/m)".into(),
                    ))
                }
            };
            let section = BeamSection {
                x: 0.0,
                area,
                mass_per_length,
                second_moment,
                centroid_z: 0.0,
                second_moment_lateral: b.second_moment_lateral,
                torsion_constant: b.torsion_constant,
                shear_area: b.shear_area,
            };
            Beam::uniform(dim, length, elements, &section, e, g, b.theory, b.mass)
                .map_err(|m| err("beam", m))?
        }
    };
    beam.validate().map_err(|m| err("beam", m))?;
    let beam = beam
        .with_geometry(b.geometry)
        .map_err(|m| err("beam.geometry", m))?;
    Ok(beam)
}

/// The Newton settings of a `[bodies.beam]` table, and the body-level
/// choices a corotational beam does not support, named by field.
fn newton_of(
    spec: &BodySpec,
    err: &dyn Fn(&str, String) -> CaseError,
) -> Result<NewtonSettings, CaseError> {
    let mut newton = NewtonSettings::default();
    let Some(b) = &spec.beam else {
        return Ok(newton);
    };
    if b.geometry == BeamGeometry::Linear {
        for (f, set) in [
            ("newton_tolerance", b.newton_tolerance.is_some()),
            ("newton_max_iterations", b.newton_max_iterations.is_some()),
        ] {
            if set {
                return Err(err(
                    &format!("beam.{f}"),
                    "applies to geometry = \"corotational\" only (a linear beam takes no Newton \
                     iterations)"
                        .into(),
                ));
            }
        }
        return Ok(newton);
    }
    if spec.motion != Motion::Fixed {
        return Err(err(
            "motion",
            "a corotational beam is implemented for motion = \"fixed\" only (its frame's \
             inertial loads and rigid modes are those of the linear beam): use motion = \"fixed\" \
             or geometry = \"linear\""
                .into(),
        ));
    }
    if spec.constraints == Constraints::MeanAxis {
        return Err(err(
            "constraints",
            "\"mean-axis\" is not supported with geometry = \"corotational\": use \
             \"clamped-first\", \"pinned-ends\", \"clamped-ends\" or supports"
                .into(),
        ));
    }
    if spec.solver != LinearSolver::Cholesky {
        return Err(err(
            "solver",
            "the corotational beam's Newton iterations use the Cholesky factorisation: leave \
             `solver` out (or \"cholesky\")"
                .into(),
        ));
    }
    if spec.rayleigh_beta != 0.0 {
        return Err(err(
            "rayleigh_beta",
            "stiffness-proportional damping is not implemented for geometry = \"corotational\" \
             (the undeformed K would damp rigid rotations): use rayleigh_alpha"
                .into(),
        ));
    }
    if let Some(t) = b.newton_tolerance {
        newton.tolerance = t;
    }
    if let Some(n) = b.newton_max_iterations {
        newton.max_iterations = n;
    }
    newton.validate().map_err(|m| {
        let f = if m.starts_with("newton_tolerance") {
            "beam.newton_tolerance"
        } else {
            "beam.newton_max_iterations"
        };
        err(f, m)
    })?;
    Ok(newton)
}

/// The nodes a reference names.
pub fn resolve_nodes(
    m: &ElasticModel,
    r: &NodeRef,
    names: &BTreeMap<String, NodeRef>,
) -> Result<Vec<usize>, String> {
    let n = m.n_nodes();
    match r {
        NodeRef::Index(i) if *i < n => Ok(vec![*i]),
        NodeRef::Index(i) => Err(format!("node {i} does not exist: the model has nodes 0 to {}", n - 1)),
        NodeRef::Point(p) => {
            if p.len() != m.dim() || p.iter().any(|x| !x.is_finite()) {
                return Err(format!("a point needs {} finite coordinates (model coordinates)", m.dim()));
            }
            let mut q = Vector3::zeros();
            q.as_mut_slice()[..p.len()].copy_from_slice(p);
            let best = (0..n)
                .min_by(|&a, &b| {
                    (m.node_position(a) - q)
                        .norm()
                        .total_cmp(&(m.node_position(b) - q).norm())
                })
                .unwrap_or(0);
            Ok(vec![best])
        }
        NodeRef::Name(s) => match s.as_str() {
            "first" => Ok(vec![0]),
            "last" => Ok(vec![n - 1]),
            "min-x" | "max-x" => {
                let xs: Vec<f64> = (0..n).map(|i| m.node_position(i).x).collect();
                let target = if s == "min-x" {
                    xs.iter().cloned().fold(f64::INFINITY, f64::min)
                } else {
                    xs.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
                };
                let tol = 1e-9 * (1.0 + target.abs());
                Ok((0..n).filter(|&i| (xs[i] - target).abs() <= tol).collect())
            }
            other => match names.get(other) {
                Some(NodeRef::Name(_)) | None => Err(format!(
                    "`{other}` is not a node: give an index, a point [x, y(, z)], \"first\", \"last\", \"min-x\", \"max-x\" or a name from output_nodes"
                )),
                Some(r) => resolve_nodes(m, r, names),
            },
        },
    }
}

/// The DOFs (full numbering) a DOF name picks at node i.
fn dof_names(m: &ElasticModel, i: usize, name: &str) -> Result<Vec<usize>, String> {
    let dim = m.dim();
    let dpn = m.dofs_per_node();
    let allowed: Vec<&str> = match (dim, m.rotational_dofs()) {
        (2, _) => vec!["ux", "uy", "rz"],
        (_, true) => vec!["ux", "uy", "uz", "rx", "ry", "rz"],
        (_, false) => vec!["ux", "uy", "uz"],
    };
    if name == "all" {
        return Ok((0..dpn).map(|a| i * dpn + a).collect());
    }
    match allowed.iter().position(|a| *a == name) {
        Some(k) => Ok(vec![i * dpn + k]),
        None => Err(format!(
            "`{name}` is not a DOF here; use {allowed:?} or \"all\""
        )),
    }
}
