//! A structure: a rigid body frame (Eqs. 16-20) carrying an optional elastic
//! model (Eqs. 14, 21-22), with moorings and applied loads.
//!
//! Rigid-flexible coupling: a material point sits at X = X_c + A (r0 + v)
//! (Eqs. 16, 21), v = N u (Eq. 22). The elastic field u lives in the body
//! frame; the frame's acceleration enters it as inertial loads
//! -M (a_c + alpha x r + omega x (omega x r) + 2 omega x u'), all in body
//! axes, and the rigid modes of u are removed by the constraints the case
//! names, so rigid motion and deformation never double count. The rigid
//! motion itself follows the total external force on the body (the paper's
//! choice: the body's mass and inertia are those of the undeformed body).

use crate::beam::{Beam, BeamGeometry, MassModel};
use crate::hexahedron::Solid;
use crate::mooring::Mooring;
use crate::newmark::{LinearSolver, Newmark, NewmarkError, NewmarkParams, NewtonSettings};
use crate::rigid::RigidBody;
use crate::sparse::Csr;
use nalgebra::{DMatrix, Matrix3, Vector3};

/// The elastic model of a body.
#[derive(Clone, Debug)]
pub enum ElasticModel {
    Beam(Beam),
    Solid(Solid),
}

impl ElasticModel {
    pub fn dofs_per_node(&self) -> usize {
        match self {
            ElasticModel::Beam(b) => b.dofs_per_node(),
            ElasticModel::Solid(s) => s.dofs_per_node(),
        }
    }
    pub fn n_nodes(&self) -> usize {
        match self {
            ElasticModel::Beam(b) => b.n_nodes(),
            ElasticModel::Solid(s) => s.n_nodes(),
        }
    }
    pub fn n_dofs(&self) -> usize {
        self.n_nodes() * self.dofs_per_node()
    }
    /// Node position in model coordinates.
    pub fn node_position(&self, i: usize) -> Vector3<f64> {
        let p = match self {
            ElasticModel::Beam(b) => b.node_position(i),
            ElasticModel::Solid(s) => s.node_position(i),
        };
        Vector3::new(p[0], p[1], p[2])
    }
    /// The model's dimension: 2 for a 2D beam, else 3.
    pub fn dim(&self) -> usize {
        match self {
            ElasticModel::Beam(b) => b.dim,
            ElasticModel::Solid(_) => 3,
        }
    }
    pub fn rotational_dofs(&self) -> bool {
        matches!(self, ElasticModel::Beam(_))
    }
    /// The beam, when it is corotational (geometrically nonlinear).
    pub fn corotational(&self) -> Option<&Beam> {
        match self {
            ElasticModel::Beam(b) if b.geometry == BeamGeometry::Corotational => Some(b),
            _ => None,
        }
    }
    pub fn stiffness(&self) -> Csr {
        match self {
            ElasticModel::Beam(b) => Csr::from_triplets(&b.stiffness()),
            ElasticModel::Solid(s) => Csr::from_triplets(&s.stiffness()),
        }
    }
    pub fn mass_matrix(&self) -> Csr {
        match self {
            ElasticModel::Beam(b) => Csr::from_triplets(&b.mass_matrix()),
            ElasticModel::Solid(s) => Csr::from_triplets(&s.mass_matrix()),
        }
    }
    /// The mass matrix of a unit line density (beam) or unit density
    /// (solid): M_unit q gives the consistent nodal loads of a uniform
    /// distributed load q (N/m or N/m^3).
    pub fn unit_mass_matrix(&self) -> Csr {
        match self {
            ElasticModel::Beam(b) => {
                let mut u = b.clone();
                u.mass = MassModel::Consistent;
                for s in &mut u.sections {
                    s.mass_per_length = 1.0;
                }
                Csr::from_triplets(&u.mass_matrix())
            }
            ElasticModel::Solid(s) => {
                let mut u = s.clone();
                u.material.density = 1.0;
                u.mass = MassModel::Consistent;
                Csr::from_triplets(&u.mass_matrix())
            }
        }
    }
    /// Von Mises stress at the nodes (solids; beams have none here).
    pub fn von_mises(&self, u: &[f64]) -> Option<Vec<f64>> {
        match self {
            ElasticModel::Beam(_) => None,
            ElasticModel::Solid(s) => Some(s.von_mises_nodal(u)),
        }
    }
    /// Translational DOF of node i along axis a (a < dim), and the first
    /// rotational DOF (beams): 2D (ux, uy, rz), 3D (ux, uy, uz, rx, ry, rz).
    pub fn dof(&self, node: usize, a: usize) -> usize {
        node * self.dofs_per_node() + a
    }
    /// The rotational DOF of node i about axis a (a = 2 only, in 2D).
    pub fn rot_dof(&self, node: usize, a: usize) -> Option<usize> {
        if !self.rotational_dofs() {
            return None;
        }
        let d = self.dim();
        if d == 2 {
            (a == 2).then_some(node * 3 + 2)
        } else {
            Some(node * 6 + 3 + a)
        }
    }
}

/// How the rigid modes of the elastic field are removed (rigid motion
/// belongs to the body frame).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Constraints {
    /// Only the supports the case lists.
    None,
    /// Cantilever: every DOF of the first node (beams) or of the nodes on
    /// the min-x face (solids) fixed.
    ClampedFirst,
    /// The paper's choice: translations fixed at both ends (and, for a 3D
    /// beam, the twist at the first end).
    #[default]
    PinnedEnds,
    /// Every DOF fixed at both ends.
    ClampedEnds,
    /// A statically determinate support, then the rigid part (mass-weighted
    /// mean translation and rotation) projected out of u.
    MeanAxis,
}

/// A load applied at a node, in global axes.
#[derive(Clone, Debug, PartialEq)]
pub struct NodalLoad {
    pub node: usize,
    pub force: Vector3<f64>,
    /// Moment (beams; rz only in 2D).
    pub moment: Vector3<f64>,
    /// Active for from <= t < until.
    pub from: f64,
    pub until: f64,
}

/// When loads are evaluated. `At(t)`: a load of [from, until) is on when
/// from <= t < until. `Static(t)`: the closed interval, for the state
/// `initial = "static"` solves: a load with `until = 0` is in the initial
/// equilibrium and released at t = 0 (a pluck).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LoadTime {
    At(f64),
    Static(f64),
}

impl LoadTime {
    pub fn on(self, from: f64, until: f64) -> bool {
        match self {
            LoadTime::At(t) => t >= from && t < until,
            LoadTime::Static(t) => t >= from && t <= until,
        }
    }
}

/// A force and moment at the centre of gravity, global axes.
#[derive(Clone, Debug, PartialEq)]
pub struct RigidLoad {
    pub force: Vector3<f64>,
    pub moment: Vector3<f64>,
    pub from: f64,
    pub until: f64,
}

/// A uniform distributed load in global axes: N/m on a beam, N/m^3 on a
/// solid.
#[derive(Clone, Debug, PartialEq)]
pub struct DistributedLoad {
    pub load: Vector3<f64>,
    pub from: f64,
    pub until: f64,
}

/// The elastic part of a body: model, constraints and Newmark state.
#[derive(Clone, Debug)]
pub struct Elastic {
    pub model: ElasticModel,
    pub constraints: Constraints,
    /// Free DOFs (full numbering), in the order of the Newmark system.
    pub free: Vec<usize>,
    /// Node positions in the body frame (relative to the centre of gravity).
    pub r0: Vec<Vector3<f64>>,
    /// Full mass matrix and unit-density mass matrix (for loads).
    pub m_full: Csr,
    pub m_unit: Csr,
    /// The entries of `m_full` in a free row (index in `free`) and a fixed
    /// column (full numbering): the fixed DOFs' share of an inertial load.
    m_free_fixed: Vec<(usize, usize, f64)>,
    pub newmark: Newmark,
    /// Newton settings of a corotational beam (unused by linear models).
    pub newton: NewtonSettings,
    /// Newton iterations of the last nonlinear step, and the total so far.
    pub newton_iterations: (usize, usize),
    /// Rigid modes (full DOFs x modes) and M-weighted projector pieces, for
    /// the mean-axis constraint.
    mean_axis: Option<(DMatrix<f64>, DMatrix<f64>)>,
    /// The body's largest extent (m): an elastic translation beyond twice
    /// it (no bending of the body gets there) means the solution exploded.
    pub size: f64,
}

/// Names of the rigid modes in the order [`rigid_modes`] makes them.
fn mode_name(dim: usize, k: usize) -> &'static str {
    if dim == 2 {
        [
            "translation along x",
            "translation along y",
            "rotation about z",
        ][k]
    } else {
        [
            "translation along x",
            "translation along y",
            "translation along z",
            "rotation about x",
            "rotation about y",
            "rotation about z",
        ][k]
    }
}

/// The rigid-body modes of a model about the body-frame origin: columns
/// of (full DOFs x 3) in 2D, (full DOFs x 6) in 3D.
pub fn rigid_modes(model: &ElasticModel, r0: &[Vector3<f64>]) -> DMatrix<f64> {
    let dim = model.dim();
    let nm = if dim == 2 { 3 } else { 6 };
    let mut phi = DMatrix::zeros(model.n_dofs(), nm);
    for (i, p) in r0.iter().enumerate() {
        for a in 0..dim {
            phi[(model.dof(i, a), a)] = 1.0;
        }
        if dim == 2 {
            phi[(model.dof(i, 0), 2)] = -p.y;
            phi[(model.dof(i, 1), 2)] = p.x;
            if let Some(r) = model.rot_dof(i, 2) {
                phi[(r, 2)] = 1.0;
            }
        } else {
            for k in 0..3 {
                let mut e = Vector3::zeros();
                e[k] = 1.0;
                let u = e.cross(p);
                for a in 0..3 {
                    phi[(model.dof(i, a), 3 + k)] = u[a];
                }
                if let Some(r) = model.rot_dof(i, k) {
                    phi[(r, 3 + k)] = 1.0;
                }
            }
        }
    }
    phi
}

/// Constrained DOFs (full numbering) of a constraint choice.
fn constrained_dofs(model: &ElasticModel, c: Constraints) -> Vec<usize> {
    let n = model.n_nodes();
    let dim = model.dim();
    let dpn = model.dofs_per_node();
    let mut out = Vec::new();
    // End node sets: beams their first/last node, solids the min/max-x faces.
    let (first, last): (Vec<usize>, Vec<usize>) = match model {
        ElasticModel::Beam(_) => (vec![0], vec![n - 1]),
        ElasticModel::Solid(_) => {
            let xs: Vec<f64> = (0..n).map(|i| model.node_position(i).x).collect();
            let lo = xs.iter().cloned().fold(f64::INFINITY, f64::min);
            let hi = xs.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let tol = 1e-9 * (hi - lo).abs().max(1e-12);
            (
                (0..n).filter(|&i| (xs[i] - lo).abs() <= tol).collect(),
                (0..n).filter(|&i| (xs[i] - hi).abs() <= tol).collect(),
            )
        }
    };
    let all = |nodes: &[usize], out: &mut Vec<usize>| {
        for &i in nodes {
            out.extend((0..dpn).map(|a| i * dpn + a));
        }
    };
    let trans = |nodes: &[usize], out: &mut Vec<usize>| {
        for &i in nodes {
            out.extend((0..dim).map(|a| model.dof(i, a)));
        }
    };
    match c {
        Constraints::None => {}
        Constraints::ClampedFirst => all(&first, &mut out),
        Constraints::PinnedEnds => {
            trans(&first, &mut out);
            trans(&last, &mut out);
            // A 3D beam would still twist freely about its axis.
            if let (ElasticModel::Beam(_), 3) = (model, dim) {
                out.extend(model.rot_dof(first[0], 0));
            }
        }
        Constraints::ClampedEnds => {
            all(&first, &mut out);
            all(&last, &mut out);
        }
        Constraints::MeanAxis => {
            // A statically determinate support: the projection does the rest.
            let a = first[0];
            let b = *last.last().unwrap_or(&a);
            match model {
                ElasticModel::Beam(_) if dim == 2 => {
                    out.extend([model.dof(a, 0), model.dof(a, 1), model.dof(b, 1)]);
                }
                ElasticModel::Beam(_) => {
                    out.extend((0..3).map(|k| model.dof(a, k)));
                    out.extend(model.rot_dof(a, 0));
                    out.extend([model.dof(b, 1), model.dof(b, 2)]);
                }
                ElasticModel::Solid(_) => {
                    // 3-2-1: all of node a, y and z of node b, and z of a
                    // third node off the a-b line.
                    out.extend((0..3).map(|k| model.dof(a, k)));
                    out.extend([model.dof(b, 1), model.dof(b, 2)]);
                    let pa = model.node_position(a);
                    let ab = model.node_position(b) - pa;
                    let c3 = (0..n)
                        .max_by(|&i, &j| {
                            let di = ab.cross(&(model.node_position(i) - pa)).norm();
                            let dj = ab.cross(&(model.node_position(j) - pa)).norm();
                            di.total_cmp(&dj)
                        })
                        .unwrap_or(a);
                    let d3 = ab.cross(&(model.node_position(c3) - pa));
                    // Fix the component normal to the plane through a, b, c3.
                    let axis = if d3.y.abs() > d3.z.abs() { 2 } else { 1 };
                    out.push(model.dof(c3, axis));
                }
            }
        }
    }
    out
}

/// Why a body cannot be built.
#[derive(Clone, Debug, PartialEq)]
pub struct BodyError {
    pub body: String,
    pub message: String,
}

impl std::fmt::Display for BodyError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "body `{}`: {}", self.body, self.message)
    }
}

impl Elastic {
    /// Assembles the model, applies the constraints plus the listed extra
    /// supports (full DOF numbers), checks that no rigid mode is left free
    /// and factorises the effective stiffness for step `dt`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        name: &str,
        model: ElasticModel,
        constraints: Constraints,
        supports: &[usize],
        cg: Vector3<f64>,
        rayleigh: (f64, f64),
        params: NewmarkParams,
        solver: LinearSolver,
        dt: f64,
    ) -> Result<Elastic, BodyError> {
        let err = |m: String| BodyError {
            body: name.to_owned(),
            message: m,
        };
        let n = model.n_dofs();
        if model.corotational().is_some() {
            // What the corotational beam does not support (the case reader
            // refuses these first, naming the field).
            if constraints == Constraints::MeanAxis {
                return Err(err(
                    "constraints = \"mean-axis\" projects out linearised rigid modes, which a \
                     corotational beam's large rotations do not have: use \"clamped-first\", \
                     \"pinned-ends\", \"clamped-ends\" or supports"
                        .into(),
                ));
            }
            if solver != LinearSolver::Cholesky {
                return Err(err(
                    "solver = \"bicgstab\" is not implemented for the corotational beam's Newton \
                     iterations: use \"cholesky\""
                        .into(),
                ));
            }
            if rayleigh.1 != 0.0 {
                return Err(err(
                    "rayleigh_beta > 0 (stiffness-proportional damping) is not implemented for \
                     the corotational beam (it would damp rigid rotations): use rayleigh_alpha"
                        .into(),
                ));
            }
        }
        let r0: Vec<Vector3<f64>> = (0..model.n_nodes())
            .map(|i| model.node_position(i) - cg)
            .collect();
        let mut fixed = vec![false; n];
        for d in constrained_dofs(&model, constraints)
            .into_iter()
            .chain(supports.iter().copied())
        {
            if d >= n {
                return Err(err(format!(
                    "support DOF {d} is beyond the model's {n} DOFs"
                )));
            }
            fixed[d] = true;
        }
        // No rigid mode may survive the supports: the rows of the modes at
        // the fixed DOFs must have full column rank.
        let phi = rigid_modes(&model, &r0);
        let rows: Vec<usize> = (0..n).filter(|&d| fixed[d]).collect();
        let nm = phi.ncols();
        let pc = DMatrix::from_fn(rows.len(), nm, |i, j| phi[(rows[i], j)]);
        let scale = r0.iter().map(|p| p.norm()).fold(1.0f64, f64::max);
        let rank = if rows.is_empty() {
            0
        } else {
            pc.clone().svd(false, false).rank(1e-9 * scale)
        };
        if rank < nm {
            let free_modes: Vec<&str> = (0..nm)
                .filter(|&j| (0..rows.len()).all(|i| pc[(i, j)] == 0.0))
                .map(|j| mode_name(model.dim(), j))
                .collect();
            let what = if free_modes.is_empty() {
                "a rigid rotation".to_string()
            } else {
                free_modes.join(", ")
            };
            return Err(err(format!(
                "the structure is singular: its supports leave {what} free ({rank} of {nm} rigid modes held); \
                 set `constraints = \"pinned-ends\"` (the paper's), \"clamped-first\", \"clamped-ends\" or \
                 \"mean-axis\", or add [[bodies.supports]]"
            )));
        }
        let free: Vec<usize> = (0..n).filter(|&d| !fixed[d]).collect();
        let k_full = model.stiffness();
        let m_full = model.mass_matrix();
        let m_free_fixed = free
            .iter()
            .enumerate()
            .flat_map(|(r, &d)| {
                let (c, v) = m_full.row(d);
                c.iter()
                    .zip(v)
                    .filter(|&(&j, _)| fixed[j])
                    .map(move |(&j, &x)| (r, j, x))
                    .collect::<Vec<_>>()
            })
            .collect();
        let m_unit = model.unit_mass_matrix();
        let newmark = Newmark::new(
            m_full.submatrix(&free),
            k_full.submatrix(&free),
            rayleigh,
            params,
            solver,
            dt,
        )
        .map_err(|e| err(format!("the structural matrices cannot be factorised: {e}")))?;
        let mut newmark = newmark;
        if matches!(model, ElasticModel::Solid(_)) {
            // A band ordering along the longest axis: slender solids fill
            // less than with AMD (40 x 4 x 10 box: see README).
            let pos: Vec<Vector3<f64>> = free
                .iter()
                .map(|&d| model.node_position(d / model.dofs_per_node()))
                .collect();
            let ext = pos
                .iter()
                .fold([f64::INFINITY, f64::NEG_INFINITY].repeat(3), |mut e, p| {
                    for a in 0..3 {
                        e[2 * a] = e[2 * a].min(p[a]);
                        e[2 * a + 1] = e[2 * a + 1].max(p[a]);
                    }
                    e
                });
            let long = (0..3)
                .max_by(|&a, &b| {
                    (ext[2 * a + 1] - ext[2 * a]).total_cmp(&(ext[2 * b + 1] - ext[2 * b]))
                })
                .unwrap_or(0);
            let mut order: Vec<usize> = (0..free.len()).collect();
            order.sort_by(|&i, &j| pos[i][long].total_cmp(&pos[j][long]).then(i.cmp(&j)));
            newmark
                .set_order(order)
                .map_err(|e| err(format!("the structural matrices cannot be factorised: {e}")))?;
        }
        let mean_axis = (constraints == Constraints::MeanAxis).then(|| {
            // u_rigid = Phi (Phi' M Phi)^-1 Phi' M u
            // M Phi, one product per mode.
            let mut mphi = DMatrix::zeros(n, nm);
            for j in 0..nm {
                let col: Vec<f64> = phi.column(j).iter().copied().collect();
                let mut out = vec![0.0; n];
                m_full.mul_vec(&col, &mut out);
                mphi.column_mut(j).copy_from_slice(&out);
            }
            let g = phi.transpose() * &mphi;
            let ginv = g.try_inverse().unwrap_or_else(|| DMatrix::identity(nm, nm));
            (phi.clone(), mphi * ginv.transpose())
        });
        let size = (0..3)
            .map(|a| {
                let (lo, hi) = r0
                    .iter()
                    .fold((f64::MAX, f64::MIN), |(l, h), r| (l.min(r[a]), h.max(r[a])));
                hi - lo
            })
            .fold(0.0, f64::max);
        Ok(Elastic {
            size,
            model,
            constraints,
            free,
            r0,
            m_free_fixed,
            m_full,
            m_unit,
            newmark,
            newton: NewtonSettings::default(),
            newton_iterations: (0, 0),
            mean_axis,
        })
    }

    /// The node with the largest elastic translation component (from the
    /// Newmark state: no allocation) and that component's size (m).
    pub fn largest_translation(&self) -> (usize, f64) {
        let per = self.model.dofs_per_node();
        let dim = self.model.dim();
        self.free
            .iter()
            .zip(&self.newmark.u)
            .filter(|(d, _)| *d % per < dim)
            .map(|(d, u)| (d / per, u.abs()))
            .fold(
                (0, 0.0),
                |b, c| if c.1 > b.1 || c.1.is_nan() { c } else { b },
            )
    }

    /// Kinetic and strain energy of the elastic field (J): 1/2 v'Mv and
    /// 1/2 u'Ku, or the corotational elements' strain energy.
    pub fn energy(&self) -> (f64, f64) {
        match self.model.corotational() {
            Some(b) => (
                self.newmark.kinetic_energy(),
                b.corotational(&self.expand(&self.newmark.u), false)
                    .strain_energy,
            ),
            None => self.newmark.energy(),
        }
    }

    pub fn n_dofs(&self) -> usize {
        self.model.n_dofs()
    }

    fn expand(&self, reduced: &[f64]) -> Vec<f64> {
        let mut full = vec![0.0; self.n_dofs()];
        for (k, &d) in self.free.iter().enumerate() {
            full[d] = reduced[k];
        }
        full
    }

    fn remove_rigid(&self, mut full: Vec<f64>) -> Vec<f64> {
        if let Some((phi, w)) = &self.mean_axis {
            // coefficients c = W' u, with W = M Phi (Phi' M Phi)^-T
            let u = nalgebra::DVector::from_column_slice(&full);
            let c = w.transpose() * &u;
            let r = phi * c;
            for (x, y) in full.iter_mut().zip(r.iter()) {
                *x -= y;
            }
        }
        full
    }

    /// Elastic displacement (full DOFs, body frame).
    pub fn displacement(&self) -> Vec<f64> {
        self.remove_rigid(self.expand(&self.newmark.u))
    }

    /// Elastic velocity (full DOFs, body frame).
    pub fn velocity(&self) -> Vec<f64> {
        self.remove_rigid(self.expand(&self.newmark.v))
    }

    fn reduce(&self, full: &[f64]) -> Vec<f64> {
        self.free.iter().map(|&d| full[d]).collect()
    }

    /// Full-DOF nodal field with a translation per node and, on rotational
    /// DOFs, a rotation vector (body axes).
    fn nodal_field(&self, trans: impl Fn(usize) -> Vector3<f64>, rot: Vector3<f64>) -> Vec<f64> {
        let m = &self.model;
        let dim = m.dim();
        let mut f = vec![0.0; m.n_dofs()];
        for i in 0..m.n_nodes() {
            let t = trans(i);
            for a in 0..dim {
                f[m.dof(i, a)] = t[a];
            }
            for a in 0..3 {
                if let Some(r) = m.rot_dof(i, a) {
                    f[r] = rot[a];
                }
            }
        }
        f
    }

    fn times(mat: &Csr, x: &[f64]) -> Vec<f64> {
        let mut y = vec![0.0; x.len()];
        mat.mul_vec(x, &mut y);
        y
    }

    /// The load vector (full DOFs, body axes) at time t: applied loads,
    /// gravity and the frame's inertial loads.
    pub fn load(&self, frame: &FrameState, loads: &BodyLoads, when: LoadTime) -> Vec<f64> {
        let (acc, mut f) = self.load_parts(frame, loads, when);
        let ma = Self::times(&self.m_full, &acc);
        for (a, b) in f.iter_mut().zip(ma) {
            *a -= b;
        }
        f
    }

    /// The load in two parts (full DOFs, body axes): the frame acceleration
    /// field `acc` whose inertial load is `-M acc` (Eqs. 21-22; gravity
    /// enters as the opposite of a frame acceleration), and the applied
    /// loads.
    fn load_parts(
        &self,
        frame: &FrameState,
        loads: &BodyLoads,
        when: LoadTime,
    ) -> (Vec<f64>, Vec<f64>) {
        let m = &self.model;
        let rt = frame.rotation.transpose();
        let mut f = vec![0.0; m.n_dofs()];
        let mut add = |v: Vec<f64>, s: f64| {
            for (a, b) in f.iter_mut().zip(v) {
                *a += s * b;
            }
        };
        let ac = rt * (frame.acceleration - loads.gravity);
        let al = rt * frame.angular_acceleration;
        let om = rt * frame.omega;
        let vel = self.velocity();
        let dim = m.dim();
        let acc = self.nodal_field(
            |i| {
                let r = self.r0[i];
                let mut vi = Vector3::zeros();
                for a in 0..dim {
                    vi[a] = vel[m.dof(i, a)];
                }
                ac + al.cross(&r) + om.cross(&om.cross(&r)) + 2.0 * om.cross(&vi)
            },
            al,
        );
        for d in &loads.distributed {
            if when.on(d.from, d.until) {
                let q = rt * d.load;
                add(
                    Self::times(&self.m_unit, &self.nodal_field(|_| q, Vector3::zeros())),
                    1.0,
                );
            }
        }
        for l in &loads.nodal {
            if when.on(l.from, l.until) && l.node < m.n_nodes() {
                let fb = rt * l.force;
                for a in 0..dim {
                    f[m.dof(l.node, a)] += fb[a];
                }
                let mb = rt * l.moment;
                for a in 0..3 {
                    if let Some(r) = m.rot_dof(l.node, a) {
                        f[r] += mb[a];
                    }
                }
            }
        }
        for (node, (force, moment)) in loads.fluid.iter().enumerate().take(m.n_nodes()) {
            let fb = rt * force;
            for a in 0..dim {
                f[m.dof(node, a)] += fb[a];
            }
            let mb = rt * moment;
            for a in 0..3 {
                if let Some(r) = m.rot_dof(node, a) {
                    f[r] += mb[a];
                }
            }
        }
        (acc, f)
    }

    /// Total force and moment (global, about the cg) of the applied loads.
    pub fn applied_resultant(
        &self,
        frame: &FrameState,
        loads: &BodyLoads,
        when: LoadTime,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let m = &self.model;
        let mut force = Vector3::zeros();
        let mut moment = Vector3::zeros();
        for d in &loads.distributed {
            if when.on(d.from, d.until) {
                let q = frame.rotation.transpose() * d.load;
                let fv = Self::times(&self.m_unit, &self.nodal_field(|_| q, Vector3::zeros()));
                for i in 0..m.n_nodes() {
                    let mut fi = Vector3::zeros();
                    for a in 0..m.dim() {
                        fi[a] = fv[m.dof(i, a)];
                    }
                    let fg = frame.rotation * fi;
                    force += fg;
                    moment += (frame.rotation * self.r0[i]).cross(&fg);
                }
            }
        }
        for l in &loads.nodal {
            if when.on(l.from, l.until) && l.node < m.n_nodes() {
                force += l.force;
                moment += (frame.rotation * self.r0[l.node]).cross(&l.force) + l.moment;
            }
        }
        for (node, (fo, mo)) in loads.fluid.iter().enumerate().take(m.n_nodes()) {
            force += fo;
            moment += (frame.rotation * self.r0[node]).cross(fo) + mo;
        }
        (force, moment)
    }

    /// Static equilibrium under the loads at time t (frame at rest).
    pub fn solve_static(
        &mut self,
        frame: &FrameState,
        loads: &BodyLoads,
        t: f64,
    ) -> Result<(), NewmarkError> {
        let f = self.reduce(&self.load(frame, loads, LoadTime::Static(t)));
        let Some(beam) = self.model.corotational() else {
            return self.newmark.solve_static(&f);
        };
        let mut internal = corotational_internal(beam, &self.free);
        let it = self
            .newmark
            .solve_static_nonlinear(&f, &mut internal, self.newton)?;
        let mut full = self.expand(&self.newmark.u);
        let fixed: Vec<bool> = {
            let mut x = vec![true; full.len()];
            self.free.iter().for_each(|&d| x[d] = false);
            x
        };
        beam.unwrap_rotations(&mut full, |d| !fixed[d]);
        self.newmark.u = self.reduce(&full);
        self.newton_iterations = (it, self.newton_iterations.1 + it);
        Ok(())
    }

    /// One Newmark step to time t (the loads at the step's end).
    pub fn step(
        &mut self,
        frame: &FrameState,
        loads: &BodyLoads,
        t: f64,
    ) -> Result<(), NewmarkError> {
        let Some(beam) = self.model.corotational() else {
            // -M acc joins Newmark's own mass product: reduced, -M_ff acc_f
            // there and -M_fc acc_c here (the few fixed DOFs' coupling).
            let (acc, f) = self.load_parts(frame, loads, LoadTime::At(t));
            let mut f = self.reduce(&f);
            for &(r, c, v) in &self.m_free_fixed {
                f[r] -= v * acc[c];
            }
            let g: Vec<f64> = self.free.iter().map(|&d| -acc[d]).collect();
            return self.newmark.step_with_mass_load(&f, &g);
        };
        let f = self.reduce(&self.load(frame, loads, LoadTime::At(t)));
        let mut internal = corotational_internal(beam, &self.free);
        let it = self
            .newmark
            .step_nonlinear(&f, &mut internal, self.newton)?;
        self.newton_iterations = (it, self.newton_iterations.1 + it);
        Ok(())
    }

    /// Consistent initial acceleration at t = 0.
    pub fn initialise(
        &mut self,
        frame: &FrameState,
        loads: &BodyLoads,
    ) -> Result<(), NewmarkError> {
        let f = self.reduce(&self.load(frame, loads, LoadTime::At(0.0)));
        match self.model.corotational() {
            Some(beam) => {
                let mut internal = corotational_internal(beam, &self.free);
                self.newmark.initialise_nonlinear(&f, &mut internal)
            }
            None => self.newmark.initialise(&f),
        }
    }

    /// Total mass (kg): 1' M 1 along x.
    pub fn total_mass(&self) -> f64 {
        let t = self.nodal_field(|_| Vector3::new(1.0, 0.0, 0.0), Vector3::zeros());
        Self::times(&self.m_full, &t)
            .iter()
            .enumerate()
            .filter(|(d, _)| d % self.model.dofs_per_node() == 0)
            .map(|(_, x)| x)
            .sum()
    }
}

/// The corotational beam's internal force and tangent on the free DOFs
/// `free` (the fixed DOFs stay at zero).
fn corotational_internal<'a>(
    beam: &'a Beam,
    free: &'a [usize],
) -> impl FnMut(&[f64], bool) -> (Vec<f64>, Option<Csr>) + 'a {
    move |u: &[f64], tangent: bool| {
        let mut full = vec![0.0; beam.n_dofs()];
        for (k, &d) in free.iter().enumerate() {
            full[d] = u[k];
        }
        let s = beam.corotational(&full, tangent);
        let f = free.iter().map(|&d| s.force[d]).collect();
        let k = s.tangent.map(|t| Csr::from_triplets(&t).submatrix(free));
        (f, k)
    }
}

/// Mass, centre of gravity (model coordinates) and inertia about it (body
/// axes) of an elastic model: nodal masses from the mass matrix times a
/// unit translation, plus for beams the sections' own rotary inertia
/// (mass_per_length I / A).
pub fn mass_properties(model: &ElasticModel) -> (f64, Vector3<f64>, Matrix3<f64>) {
    let m = model.mass_matrix();
    let n = model.n_nodes();
    let mut t = vec![0.0; model.n_dofs()];
    for i in 0..n {
        t[model.dof(i, 0)] = 1.0;
    }
    let mut y = vec![0.0; t.len()];
    m.mul_vec(&t, &mut y);
    let mi: Vec<f64> = (0..n).map(|i| y[model.dof(i, 0)]).collect();
    let total: f64 = mi.iter().sum();
    let cg = (0..n).fold(Vector3::zeros(), |a, i| a + mi[i] * model.node_position(i))
        / total.max(f64::MIN_POSITIVE);
    let mut inertia = Matrix3::zeros();
    for (i, m) in mi.iter().enumerate() {
        let p = model.node_position(i) - cg;
        inertia += *m * (Matrix3::identity() * p.norm_squared() - p * p.transpose());
    }
    if let ElasticModel::Beam(b) = model {
        for (i, s) in b.sections.iter().enumerate() {
            let iy = s.second_moment;
            let iz = s.second_moment_lateral.unwrap_or(iy);
            let r = mi[i] / s.area;
            if b.dim == 2 {
                inertia[(2, 2)] += r * iy;
            } else {
                inertia[(0, 0)] += r * (iy + iz);
                inertia[(1, 1)] += r * iy;
                inertia[(2, 2)] += r * iz;
            }
        }
    }
    (total, cg, inertia)
}

/// The frame's kinematics that the elastic model needs (global axes).
#[derive(Clone, Debug)]
pub struct FrameState {
    pub rotation: Matrix3<f64>,
    pub acceleration: Vector3<f64>,
    pub angular_acceleration: Vector3<f64>,
    pub omega: Vector3<f64>,
}

impl FrameState {
    pub fn of(r: &RigidBody) -> FrameState {
        FrameState {
            rotation: r.rotation(),
            acceleration: r.acceleration,
            angular_acceleration: r.angular_acceleration,
            omega: r.omega,
        }
    }
}

/// A body's applied loads and the gravity it feels.
#[derive(Clone, Debug, Default)]
pub struct BodyLoads {
    pub nodal: Vec<NodalLoad>,
    pub distributed: Vec<DistributedLoad>,
    /// Gravity acting on the body (zero vector when the case turns it off).
    pub gravity: Vector3<f64>,
    /// Force and moment at the centre of gravity (global).
    pub at_cg: Vec<RigidLoad>,
    /// The fluid's nodal loads of the current structural step (grouping
    /// exchange, Section 2.4): (force, moment about the node) per node,
    /// global axes; empty when the body has no boundary particles.
    pub fluid: Vec<(Vector3<f64>, Vector3<f64>)>,
}

/// The added-mass correction of the weak coupling (Section 2.3's serial
/// staggered scheme): the fluid load measured on the last configuration
/// lags the structure's acceleration, F = F_0 - m_f a_prev, and the
/// explicit rigid step m a_new = F diverges when the fluid's added mass
/// m_f exceeds the body's m (a_new = -(m_f / m) a_prev + ...). With an
/// estimate m_a of m_f solved with the body, (m + m_a) a_new = F + m_a
/// a_prev, the step's amplification is (m_a - m_f) / (m + m_a): stable
/// for any m_a > (m_f - m) / 2, exact for m_a = m_f, and consistent (the
/// extra term vanishes when a_new = a_prev). The same about the cg with
/// an isotropic added inertia. Zero: the explicit scheme.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AddedMass {
    /// kg (2D: per metre).
    pub mass: f64,
    /// kg m^2 about the cg, every axis (2D: per metre).
    pub inertia: f64,
}

impl AddedMass {
    pub fn is_on(&self) -> bool {
        self.mass > 0.0 || self.inertia > 0.0
    }
}

/// A structure: rigid frame, elastic model, moorings, loads.
#[derive(Clone, Debug)]
pub struct Body {
    pub name: String,
    pub rigid: RigidBody,
    pub elastic: Option<Elastic>,
    pub moorings: Vec<Mooring>,
    pub loads: BodyLoads,
    /// Where the model origin sits relative to the cg (body frame): node
    /// i is at cg + A (r0_i + u_i).
    pub model_origin: Vector3<f64>,
    /// Nodes written to nodes.csv: (name, node).
    pub output_nodes: Vec<(String, usize)>,
    /// Last step's external force and moment other than gravity (global).
    pub applied_force: Vector3<f64>,
    pub applied_moment: Vector3<f64>,
    /// The body's boundary particles in the fluid (coupled cases).
    pub boundary: Option<crate::coupling::Boundary>,
    /// Steps ending at or before this time (s) leave the body where it is
    /// (`hold_until` of the case).
    pub hold_until: f64,
    /// The added-mass correction of the rigid step (`added_mass` of the
    /// case; zero: none).
    pub added_mass: AddedMass,
}

impl Body {
    /// Force and moment about the cg (global) on the body in state `rigid`
    /// at time t, gravity included, plus an external contribution (the
    /// fluid's, Eqs. 19-20). Returns (total, applied without gravity).
    #[allow(clippy::type_complexity)]
    pub fn resultant(
        &self,
        rigid: &RigidBody,
        t: f64,
        external: (Vector3<f64>, Vector3<f64>),
    ) -> ((Vector3<f64>, Vector3<f64>), (Vector3<f64>, Vector3<f64>)) {
        let (mut f, mut m) = external;
        for moor in &self.moorings {
            let (fm, mm) = moor.force_on(rigid);
            f += fm;
            m += mm;
        }
        for l in &self.loads.at_cg {
            if LoadTime::At(t).on(l.from, l.until) {
                f += l.force;
                m += l.moment;
            }
        }
        if let Some(e) = &self.elastic {
            let (fa, ma) =
                e.applied_resultant(&FrameState::of(rigid), &self.loads, LoadTime::At(t));
            f += fa;
            m += ma;
        }
        let applied = (f, m);
        let total = (f + rigid.mass * self.loads.gravity, m);
        (total, applied)
    }

    /// One structural step of length dt from time t, with an external force
    /// and moment (global, about the cg) held over the step. The rigid
    /// motion is velocity Verlet: moorings and loads are evaluated again at
    /// the step's end (energy-stable springs).
    pub fn step(
        &mut self,
        t: f64,
        dt: f64,
        external: (Vector3<f64>, Vector3<f64>),
    ) -> Result<(), BodyError> {
        if t + dt <= self.hold_until * (1.0 + 1e-12) {
            // Held: the loads are reported, nothing moves.
            (self.applied_force, self.applied_moment) = self.resultant(&self.rigid, t, external).1;
            return Ok(());
        }
        let mut rigid = self.rigid.clone();
        let mut applied = None;
        // The added-mass correction: (m + m_a) a_new = F + m_a a_prev, and
        // the same about the cg (`AddedMass`).
        let am = self.added_mass;
        let (a_prev, al_prev) = (rigid.acceleration, rigid.angular_acceleration);
        rigid.mass += am.mass;
        rigid.inertia += Matrix3::identity() * am.inertia;
        rigid.step_with(dt, |r| {
            // First call: the state at t (whose applied loads are reported);
            // second: at t + dt. The total holds (m + m_a) g: the body
            // feels only its own weight.
            let (total, app) =
                self.resultant(r, if applied.is_none() { t } else { t + dt }, external);
            applied.get_or_insert(app);
            (
                total.0 + am.mass * (a_prev - self.loads.gravity),
                total.1 + am.inertia * al_prev,
            )
        });
        (self.applied_force, self.applied_moment) =
            applied.unwrap_or_else(|| self.resultant(&self.rigid, t, external).1);
        rigid.mass = self.rigid.mass;
        rigid.inertia = self.rigid.inertia;
        self.rigid = rigid;
        let mut frame = FrameState::of(&self.rigid);
        if am.is_on() {
            // The elastic part's frame is the one its loads balance: the
            // fluid loads sum to m a_new + m_a (a_new - a_prev).
            let r = &self.rigid;
            frame.acceleration += am.mass / r.mass * (r.acceleration - a_prev);
            let d_alpha = am.inertia * (r.angular_acceleration - al_prev);
            let ig = r.inertia_global();
            if r.dim == 2 {
                if ig[(2, 2)] > 0.0 {
                    frame.angular_acceleration.z += d_alpha.z / ig[(2, 2)];
                }
            } else if let Some(inv) = ig.try_inverse() {
                frame.angular_acceleration += inv * d_alpha;
            }
        }
        if let Some(e) = &mut self.elastic {
            if (e.newmark.dt - dt).abs() > 1e-12 * dt {
                e.newmark.set_dt(dt).map_err(|er| BodyError {
                    body: self.name.clone(),
                    message: format!("{er}"),
                })?;
            }
            e.step(&frame, &self.loads, t + dt)
                .map_err(|er| BodyError {
                    body: self.name.clone(),
                    message: format!("structural step failed at t = {:.6} s: {er}", t + dt),
                })?;
            let (node, u) = e.largest_translation();
            if u.is_nan() || u > 2.0 * e.size {
                return Err(BodyError {
                    body: self.name.clone(),
                    message: format!(
                        "the structure exploded at t = {:.6} s: node {node} moved {u:.3e} m \
                         elastically, more than twice the body's size {:.3e} m; lower dt (or the \
                         coupling's relaxation), or check its stiffness and constraints",
                        t + dt,
                        e.size
                    ),
                });
            }
        }
        let finite = self.rigid.position.iter().all(|x| x.is_finite())
            && self.rigid.velocity.iter().all(|x| x.is_finite())
            && self.rigid.omega.iter().all(|x| x.is_finite());
        if !finite {
            return Err(BodyError {
                body: self.name.clone(),
                message: format!("the rigid motion is not finite at t = {:.6} s", t + dt),
            });
        }
        Ok(())
    }

    /// Global position of node i (deformed).
    pub fn node_global(&self, i: usize, u: &[f64]) -> Vector3<f64> {
        let e = self.elastic.as_ref().expect("elastic body");
        let m = &e.model;
        let mut d = Vector3::zeros();
        for a in 0..m.dim() {
            d[a] = u[m.dof(i, a)];
        }
        self.rigid.to_global(&(e.r0[i] + d))
    }
}

impl Body {
    pub fn kind_name(&self) -> &'static str {
        match &self.elastic {
            None => "rigid",
            Some(e) => match e.model {
                ElasticModel::Beam(_) => "beam",
                ElasticModel::Solid(_) => "solid",
            },
        }
    }

    /// Elastic displacement and rotation of node i (body frame); zeros for
    /// what the model lacks.
    pub fn node_motion(&self, i: usize, u: &[f64]) -> ([f64; 3], [f64; 3]) {
        let e = self.elastic.as_ref().expect("elastic body");
        let m = &e.model;
        let mut d = [0.0; 3];
        let mut r = [0.0; 3];
        for (a, x) in d.iter_mut().enumerate().take(m.dim()) {
            *x = u[m.dof(i, a)];
        }
        for (a, x) in r.iter_mut().enumerate() {
            if let Some(k) = m.rot_dof(i, a) {
                *x = u[k];
            }
        }
        (d, r)
    }

    /// The body in a structure frame.
    pub fn snapshot(&self) -> crate::frame::BodyFrame {
        let p = self.rigid.position;
        let mut bf = crate::frame::BodyFrame {
            name: self.name.clone(),
            kind: self.kind_name().into(),
            cg: [p.x, p.y, p.z],
            euler_angles: self.rigid.euler_angles(),
            points: vec![[p.x, p.y, p.z]],
            displacement: vec![[0.0; 3]],
            rotation: Vec::new(),
            von_mises: Vec::new(),
            cells: Vec::new(),
            area: Vec::new(),
            second_moment: Vec::new(),
            mass_per_length: Vec::new(),
            bending_moment: Vec::new(),
            shear_force: Vec::new(),
        };
        if let Some(e) = &self.elastic {
            let u = e.displacement();
            let n = e.model.n_nodes();
            bf.points = (0..n)
                .map(|i| {
                    let x = self.node_global(i, &u);
                    [x.x, x.y, x.z]
                })
                .collect();
            let motion: Vec<_> = (0..n).map(|i| self.node_motion(i, &u)).collect();
            bf.displacement = motion.iter().map(|m| m.0).collect();
            match &e.model {
                ElasticModel::Beam(beam) => {
                    bf.rotation = motion.iter().map(|m| m.1).collect();
                    bf.cells = (1..n).map(|i| vec![i - 1, i]).collect();
                    let sec = &beam.sections;
                    bf.area = sec.iter().map(|s| s.area).collect();
                    bf.second_moment = sec.iter().map(|s| s.second_moment).collect();
                    bf.mass_per_length = sec.iter().map(|s| s.mass_per_length).collect();
                    let r = beam.section_resultants(&u);
                    bf.bending_moment = r.iter().map(|x| x.0).collect();
                    bf.shear_force = r.iter().map(|x| x.1).collect();
                }
                ElasticModel::Solid(s) => {
                    bf.von_mises = s.von_mises_nodal(&u);
                    bf.cells = s.mesh.elements.iter().map(|c| c.to_vec()).collect();
                }
            }
        }
        bf
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::beam::MassModel;
    use crate::hexahedron::{HexMaterial, HexMesh, Solid};
    use crate::newmark::{LinearSolver, NewmarkParams};

    /// The added-mass correction (`AddedMass`) on a 1 kg body whose
    /// "fluid" load lags its acceleration by a step, F = F0 - m_f a_prev
    /// (the weak coupling's signature), with m_f = 4 kg and the same about
    /// the cg (I = 0.1, I_f = 0.4): the explicit step diverges by the
    /// factor m_f / m a step; the corrected one settles at the coupled
    /// answer F0 / (m + m_f), for m_a = m_f at once and for an
    /// overestimate m_a = 2 m_f geometrically.
    #[test]
    fn the_added_mass_correction_holds_the_body_the_explicit_step_loses() {
        use crate::case::{build_body, BodySpec};
        let spec: BodySpec = toml::from_str(
            "name = \"b\"\nkind = \"rigid\"\nposition = [0.0, 0.0]\nmass = 1.0\n\
             inertia = [0.1]\ngravity = false\n",
        )
        .unwrap();
        let (f0, m0, mf, i_f, dt) = (1.0, 0.1, 4.0, 0.4, 1e-3);
        let run = |am: f64, ai: f64| {
            let mut s = spec.clone();
            s.added_mass = am;
            s.added_inertia = Some(ai);
            let mut b = build_body(
                &s,
                0,
                2,
                Vector3::zeros(),
                dt,
                std::path::Path::new("t.toml"),
            )
            .unwrap();
            for n in 0..60 {
                let f = Vector3::new(0.0, f0 - mf * b.rigid.acceleration.y, 0.0);
                let m = Vector3::new(0.0, 0.0, m0 - i_f * b.rigid.angular_acceleration.z);
                b.step(n as f64 * dt, dt, (f, m)).unwrap();
            }
            (b.rigid.acceleration.y, b.rigid.angular_acceleration.z)
        };
        let (a, al) = run(0.0, 0.0);
        assert!(a.abs() > 1e20 && al.abs() > 1e20, "explicit: {a} {al}");
        for k in [1.0, 2.0] {
            let (a, al) = run(k * mf, k * i_f);
            assert!((a - f0 / (1.0 + mf)).abs() < 1e-9, "m_a = {k} m_f: a = {a}");
            assert!(
                (al - m0 / (0.1 + i_f)).abs() < 1e-9,
                "I_a = {k} I_f: alpha = {al}"
            );
        }
    }

    /// The step's inertial load through Newmark's own mass product (and the
    /// fixed DOFs' share) equals the load vector of [`Elastic::load`]
    /// stepped the plain way, on a split-envelope hexahedral solid in a
    /// rotating, accelerating frame.
    #[test]
    fn the_shared_mass_product_steps_as_the_full_load() {
        let model = ElasticModel::Solid(Solid {
            mesh: HexMesh::block([0.0; 3], [0.4, 0.04, 0.1], [40, 4, 4]),
            material: HexMaterial {
                youngs_modulus: 1e6,
                poisson_ratio: 0.3,
                density: 625.0,
            },
            mass: MassModel::Consistent,
        });
        let mut a = Elastic::new(
            "box",
            model,
            Constraints::PinnedEnds,
            &[],
            Vector3::new(0.2, 0.02, 0.05),
            (2.0, 0.0),
            NewmarkParams::default(),
            LinearSolver::Cholesky,
            5e-4,
        )
        .unwrap();
        let mut b = a.clone();
        let loads = BodyLoads {
            gravity: Vector3::new(0.0, 0.0, -9.81),
            ..Default::default()
        };
        for s in 1..=30 {
            let t = s as f64 * 5e-4;
            let frame = FrameState {
                rotation: nalgebra::Rotation3::from_euler_angles(0.1 * t, 0.3 * t, 0.2)
                    .into_inner(),
                acceleration: Vector3::new(0.3, 0.0, 0.1 * t),
                angular_acceleration: Vector3::new(0.0, 0.02, 0.01),
                omega: Vector3::new(0.05, 0.4, 0.0),
            };
            a.step(&frame, &loads, t).unwrap();
            let f = b.reduce(&b.load(&frame, &loads, LoadTime::At(t)));
            b.newmark.step(&f).unwrap();
        }
        let scale = b.newmark.u.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let diff = a
            .newmark
            .u
            .iter()
            .zip(&b.newmark.u)
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
        assert!(scale > 1e-9, "the loads bend the box: {scale:e}");
        // Newmark's mass product is in f32 blocks (block_sparse), the load
        // of `Elastic::load` in f64: the paths differ by M's rounding,
        // 2^-24 = 6e-8 relative (measured 1.8e-8).
        assert!(diff <= 1e-7 * scale, "{diff:e} of {scale:e}");
        assert!(!a.m_free_fixed.is_empty(), "pinned ends fix some DOFs");
    }

    /// The envelope factor's single-precision entries against BiCGSTAB in
    /// f64 (to 1e-12) on the paper's 40 x 4 x 10 box under a moving frame
    /// and a tip load, E from 0.1 to 10 MPa: the f32 rounding is a fixed
    /// perturbation of K_eff of order kappa 2^-24, so the histories agree
    /// to kappa 2^-24, kappa about 100 here (bound: 1e-5 of the largest
    /// displacement; measured 1.2e-6 and 6.7e-7).
    #[test]
    fn the_single_precision_envelope_steps_as_bicgstab_in_double() {
        for e in [1e5, 1e7] {
            let model = ElasticModel::Solid(Solid {
                mesh: HexMesh::block([0.0; 3], [0.4, 0.04, 0.1], [40, 4, 10]),
                material: HexMaterial {
                    youngs_modulus: e,
                    poisson_ratio: 0.3,
                    density: 625.0,
                },
                mass: MassModel::Consistent,
            });
            let make = |solver| {
                Elastic::new(
                    "box",
                    model.clone(),
                    Constraints::PinnedEnds,
                    &[],
                    Vector3::new(0.2, 0.02, 0.05),
                    (1.0, 0.0),
                    NewmarkParams::default(),
                    solver,
                    5e-4,
                )
                .unwrap()
            };
            let (mut a, mut b) = (make(LinearSolver::Cholesky), make(LinearSolver::Bicgstab));
            let mut worst = 0.0f64;
            let mut scale = 0.0f64;
            for s in 1..=40 {
                let t = s as f64 * 5e-4;
                let loads = BodyLoads {
                    gravity: Vector3::new(0.0, 0.0, -9.81),
                    nodal: vec![NodalLoad {
                        node: 40,
                        force: Vector3::new(0.0, 0.0, 2.0 * (300.0 * t).sin()),
                        moment: Vector3::zeros(),
                        from: 0.0,
                        until: f64::INFINITY,
                    }],
                    ..Default::default()
                };
                let frame = FrameState {
                    rotation: Matrix3::identity(),
                    acceleration: Vector3::new(0.0, 0.0, 0.5),
                    angular_acceleration: Vector3::new(0.0, 0.1, 0.0),
                    omega: Vector3::new(0.0, 0.3, 0.0),
                };
                a.step(&frame, &loads, t).unwrap();
                b.step(&frame, &loads, t).unwrap();
                for (x, y) in a.newmark.u.iter().zip(&b.newmark.u) {
                    worst = worst.max((x - y).abs());
                    scale = scale.max(y.abs());
                }
            }
            assert!(a.newmark.factor_len() > 1_000_000, "the envelope factor");
            assert!(scale > 1e-8, "E = {e}: the box moves: {scale:e}");
            println!(
                "E = {e:e}: single envelope vs BiCGSTAB {:.1e} of the largest u",
                worst / scale
            );
            assert!(worst < 1e-5 * scale, "E = {e}: {worst:e} of {scale:e}");
        }
    }
}
