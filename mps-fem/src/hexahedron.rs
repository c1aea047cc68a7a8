//! 8-node trilinear hexahedra, isotropic linear elastic, for solid
//! structures (Eq. 14: M and K, 2x2x2 Gauss, full integration; Eq. 22:
//! v = N u with the shape functions of [`shape_functions`]).
//!
//! Node order is VTK_HEXAHEDRON: nodes 0-3 the face zeta = -1, counter-
//! clockwise seen from +zeta, starting at (xi, eta) = (-1, -1); nodes 4-7
//! the face zeta = +1 in the same order. Fully integrated trilinear
//! hexahedra lock in bending (shear and Poisson locking): they need several
//! elements through the thickness.

use crate::beam::MassModel;
use crate::sparse::Triplets;
use serde::{Deserialize, Serialize};

/// Natural coordinates of the 8 corners (VTK_HEXAHEDRON order).
pub const CORNERS: [[f64; 3]; 8] = [
    [-1.0, -1.0, -1.0],
    [1.0, -1.0, -1.0],
    [1.0, 1.0, -1.0],
    [-1.0, 1.0, -1.0],
    [-1.0, -1.0, 1.0],
    [1.0, -1.0, 1.0],
    [1.0, 1.0, 1.0],
    [-1.0, 1.0, 1.0],
];

/// A Jacobian determinant at most this fraction of the element's volume
/// scale (half its longest edge, cubed) marks a degenerate element.
const MIN_JACOBIAN_FRACTION: f64 = 1e-8;

/// The trilinear shape functions N_a(xi) of Eq. 22.
pub fn shape_functions(xi: [f64; 3]) -> [f64; 8] {
    let mut n = [0.0; 8];
    for (a, c) in CORNERS.iter().enumerate() {
        n[a] = 0.125 * (1.0 + c[0] * xi[0]) * (1.0 + c[1] * xi[1]) * (1.0 + c[2] * xi[2]);
    }
    n
}

/// dN_a / dxi_j.
fn shape_derivatives(xi: [f64; 3]) -> [[f64; 3]; 8] {
    let mut d = [[0.0; 3]; 8];
    for (a, c) in CORNERS.iter().enumerate() {
        let f = [1.0 + c[0] * xi[0], 1.0 + c[1] * xi[1], 1.0 + c[2] * xi[2]];
        d[a] = [
            0.125 * c[0] * f[1] * f[2],
            0.125 * f[0] * c[1] * f[2],
            0.125 * f[0] * f[1] * c[2],
        ];
    }
    d
}

/// The 2x2x2 Gauss points (weights 1), in corner order scaled by 1/sqrt 3.
fn gauss_points() -> [[f64; 3]; 8] {
    let g = 1.0 / 3.0f64.sqrt();
    CORNERS.map(|c| [c[0] * g, c[1] * g, c[2] * g])
}

/// Physical shape-function gradients and det J at natural point `xi`.
/// Returns `None` where det J is not positive.
fn gradients(x: &[[f64; 3]; 8], xi: [f64; 3]) -> (f64, Option<[[f64; 3]; 8]>) {
    let dn = shape_derivatives(xi);
    // J[i][j] = dx_i / dxi_j.
    let mut j = [[0.0; 3]; 3];
    for a in 0..8 {
        for r in 0..3 {
            for c in 0..3 {
                j[r][c] += x[a][r] * dn[a][c];
            }
        }
    }
    let det = j[0][0] * (j[1][1] * j[2][2] - j[1][2] * j[2][1])
        - j[0][1] * (j[1][0] * j[2][2] - j[1][2] * j[2][0])
        + j[0][2] * (j[1][0] * j[2][1] - j[1][1] * j[2][0]);
    if det.is_nan() || det <= 0.0 {
        return (det, None);
    }
    // inv[i][j] = (J^-1)_ij; grad_x N = J^-T grad_xi N.
    let inv = [
        [
            (j[1][1] * j[2][2] - j[1][2] * j[2][1]) / det,
            (j[0][2] * j[2][1] - j[0][1] * j[2][2]) / det,
            (j[0][1] * j[1][2] - j[0][2] * j[1][1]) / det,
        ],
        [
            (j[1][2] * j[2][0] - j[1][0] * j[2][2]) / det,
            (j[0][0] * j[2][2] - j[0][2] * j[2][0]) / det,
            (j[0][2] * j[1][0] - j[0][0] * j[1][2]) / det,
        ],
        [
            (j[1][0] * j[2][1] - j[1][1] * j[2][0]) / det,
            (j[0][1] * j[2][0] - j[0][0] * j[2][1]) / det,
            (j[0][0] * j[1][1] - j[0][1] * j[1][0]) / det,
        ],
    ];
    let mut g = [[0.0; 3]; 8];
    for a in 0..8 {
        for i in 0..3 {
            g[a][i] = (0..3).map(|k| inv[k][i] * dn[a][k]).sum();
        }
    }
    (det, Some(g))
}

/// Isotropic linear elastic material.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HexMaterial {
    /// E, Pa.
    pub youngs_modulus: f64,
    pub poisson_ratio: f64,
    /// kg/m³.
    pub density: f64,
}

impl HexMaterial {
    pub fn validate(&self) -> Result<(), String> {
        if !(self.youngs_modulus > 0.0 && self.youngs_modulus.is_finite()) {
            return Err(format!(
                "youngs_modulus = {}: it must be a positive number (Pa)",
                self.youngs_modulus
            ));
        }
        if !(self.poisson_ratio > -1.0 && self.poisson_ratio < 0.5) {
            return Err(format!(
                "poisson_ratio = {}: it must lie in (-1, 0.5)",
                self.poisson_ratio
            ));
        }
        if !(self.density >= 0.0 && self.density.is_finite()) {
            return Err(format!(
                "density = {}: it must be a non-negative number (kg/m3)",
                self.density
            ));
        }
        Ok(())
    }

    /// Lame constants (lambda, mu).
    fn lame(&self) -> (f64, f64) {
        let (e, nu) = (self.youngs_modulus, self.poisson_ratio);
        (
            e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)),
            e / (2.0 * (1.0 + nu)),
        )
    }
}

/// Nodes and 8-node elements (VTK_HEXAHEDRON order).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HexMesh {
    pub nodes: Vec<[f64; 3]>,
    pub elements: Vec<[usize; 8]>,
}

impl HexMesh {
    /// A structured mesh of the box `min`..`max` with `n` elements per axis
    /// (the paper's plate is 40 x 4 x 10). Node (i, j, k) has index
    /// i + (n0 + 1) (j + (n1 + 1) k). Never panics; [`HexMesh::validate`]
    /// refuses what a bad box gives (no elements, inverted elements).
    pub fn block(min: [f64; 3], max: [f64; 3], n: [usize; 3]) -> HexMesh {
        let [nx, ny, nz] = n;
        let index = |i: usize, j: usize, k: usize| i + (nx + 1) * (j + (ny + 1) * k);
        let coord = |d: usize, i: usize| {
            if n[d] == 0 {
                min[d]
            } else {
                min[d] + (max[d] - min[d]) * i as f64 / n[d] as f64
            }
        };
        let mut nodes = Vec::with_capacity((nx + 1) * (ny + 1) * (nz + 1));
        for k in 0..=nz {
            for j in 0..=ny {
                for i in 0..=nx {
                    nodes.push([coord(0, i), coord(1, j), coord(2, k)]);
                }
            }
        }
        let mut elements = Vec::with_capacity(nx * ny * nz);
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    elements.push([
                        index(i, j, k),
                        index(i + 1, j, k),
                        index(i + 1, j + 1, k),
                        index(i, j + 1, k),
                        index(i, j, k + 1),
                        index(i + 1, j, k + 1),
                        index(i + 1, j + 1, k + 1),
                        index(i, j + 1, k + 1),
                    ]);
                }
            }
        }
        HexMesh { nodes, elements }
    }

    fn corners(&self, e: usize) -> [[f64; 3]; 8] {
        self.elements[e].map(|a| self.nodes[a])
    }

    /// Refuses an empty mesh, non-finite coordinates, node indices out of
    /// range, nodes in no element (they would make K singular) and elements
    /// whose det J at a Gauss point is at most 1e-8 of their volume scale
    /// (flat, collapsed or inverted: wrong node order).
    pub fn validate(&self) -> Result<(), String> {
        if self.elements.is_empty() {
            return Err("the hexahedron mesh has no elements".into());
        }
        if let Some(i) = self
            .nodes
            .iter()
            .position(|p| p.iter().any(|c| !c.is_finite()))
        {
            return Err(format!(
                "node {i} has a non-finite coordinate {:?}",
                self.nodes[i]
            ));
        }
        let mut used = vec![false; self.nodes.len()];
        for (e, el) in self.elements.iter().enumerate() {
            if let Some(&a) = el.iter().find(|&&a| a >= self.nodes.len()) {
                return Err(format!(
                    "element {e} {el:?}: node {a} out of range (the mesh has {} nodes)",
                    self.nodes.len()
                ));
            }
            for &a in el {
                used[a] = true;
            }
            let x = self.corners(e);
            let mut longest = 0.0f64;
            for a in 0..8 {
                for b in a + 1..8 {
                    let d2: f64 = (0..3).map(|i| (x[a][i] - x[b][i]).powi(2)).sum();
                    longest = longest.max(d2.sqrt());
                }
            }
            let scale = (0.5 * longest).powi(3);
            for xi in gauss_points() {
                let (det, _) = gradients(&x, xi);
                if det.is_nan() || det <= MIN_JACOBIAN_FRACTION * scale {
                    return Err(format!(
                        "element {e} (nodes {el:?}) is degenerate or inverted: Jacobian \
                         determinant {det:.3e} at a Gauss point (volume scale {scale:.3e}); \
                         check its node order (VTK_HEXAHEDRON) and that it has a volume"
                    ));
                }
            }
        }
        if let Some(i) = used.iter().position(|u| !u) {
            return Err(format!("node {i} belongs to no element"));
        }
        Ok(())
    }

    /// The element holding point `x` and its natural coordinates xi (the
    /// inverse of x = sum N_a(xi) x_a, for SFBI): Newton from xi = 0 in each
    /// element whose bounding box, grown by `tol`, holds x. The first
    /// element with every |xi_j| <= 1 + 1e-9 wins; failing that, the one
    /// with the smallest max |xi_j| (a point just outside the mesh, within
    /// `tol`). `None` when no grown bounding box holds x.
    pub fn locate(&self, x: [f64; 3], tol: f64) -> Option<(usize, [f64; 3])> {
        let mut best: Option<(usize, [f64; 3], f64)> = None;
        for e in 0..self.elements.len() {
            let c = self.corners(e);
            let outside = (0..3).any(|i| {
                let lo = c.iter().map(|p| p[i]).fold(f64::INFINITY, f64::min);
                let hi = c.iter().map(|p| p[i]).fold(f64::NEG_INFINITY, f64::max);
                x[i] < lo - tol || x[i] > hi + tol
            });
            if outside {
                continue;
            }
            let mut xi = [0.0; 3];
            for _ in 0..20 {
                let n = shape_functions(xi);
                let dn = shape_derivatives(xi);
                let mut r = nalgebra::Vector3::from(x);
                let mut j = nalgebra::Matrix3::zeros();
                for a in 0..8 {
                    for i in 0..3 {
                        r[i] -= n[a] * c[a][i];
                        for k in 0..3 {
                            j[(i, k)] += c[a][i] * dn[a][k];
                        }
                    }
                }
                let Some(d) = j.lu().solve(&r) else { break };
                for k in 0..3 {
                    xi[k] += d[k];
                }
                if d.norm() < 1e-13 {
                    break;
                }
            }
            let worst = xi.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            if !worst.is_finite() {
                continue;
            }
            if worst <= 1.0 + 1e-9 {
                return Some((e, xi));
            }
            if best.as_ref().is_none_or(|b| worst < b.2) {
                best = Some((e, xi, worst));
            }
        }
        best.map(|(e, xi, _)| (e, xi))
    }

    /// The displacement v = N u (Eq. 22) at natural point `xi` of element
    /// `e`, from nodal displacements `u` (3 per node).
    pub fn interpolate(&self, e: usize, xi: [f64; 3], u: &[f64]) -> [f64; 3] {
        let n = shape_functions(xi);
        let mut v = [0.0; 3];
        for (a, &node) in self.elements[e].iter().enumerate() {
            for i in 0..3 {
                v[i] += n[a] * u[3 * node + i];
            }
        }
        v
    }
}

/// A linear elastic solid of hexahedra: 3 translations per node.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Solid {
    pub mesh: HexMesh,
    pub material: HexMaterial,
    #[serde(default)]
    pub mass: MassModel,
}

impl Solid {
    /// Validates the mesh and the material.
    pub fn new(mesh: HexMesh, material: HexMaterial, mass: MassModel) -> Result<Solid, String> {
        let s = Solid {
            mesh,
            material,
            mass,
        };
        s.validate()?;
        Ok(s)
    }

    pub fn validate(&self) -> Result<(), String> {
        self.material.validate()?;
        self.mesh.validate()
    }

    pub fn dofs_per_node(&self) -> usize {
        3
    }

    pub fn n_nodes(&self) -> usize {
        self.mesh.nodes.len()
    }

    pub fn n_dofs(&self) -> usize {
        3 * self.n_nodes()
    }

    pub fn node_position(&self, i: usize) -> [f64; 3] {
        self.mesh.nodes[i]
    }

    /// Solids carry no rotations.
    pub fn rotational_dofs(&self) -> bool {
        false
    }

    fn element_dofs(&self, e: usize) -> [usize; 24] {
        let el = self.mesh.elements[e];
        std::array::from_fn(|k| 3 * el[k / 3] + k % 3)
    }

    /// Calls `f(element, det J, N, grad N)` at each Gauss point of each
    /// element with a positive det J (an invalid mesh contributes nothing
    /// where it is inverted).
    fn each_gauss_point(&self, mut f: impl FnMut(usize, f64, &[f64; 8], &[[f64; 3]; 8])) {
        for e in 0..self.mesh.elements.len() {
            if self.mesh.elements[e]
                .iter()
                .any(|&a| a >= self.mesh.nodes.len())
            {
                continue;
            }
            let x = self.mesh.corners(e);
            for xi in gauss_points() {
                if let (det, Some(g)) = gradients(&x, xi) {
                    f(e, det, &shape_functions(xi), &g);
                }
            }
        }
    }

    /// The stiffness K of Eq. 14: K_aibj = ∫ lambda N_a,i N_b,j + mu N_a,j N_b,i
    /// + mu delta_ij grad N_a . grad N_b, 2x2x2 Gauss.
    pub fn stiffness(&self) -> Triplets {
        let (lambda, mu) = self.material.lame();
        let mut t = Triplets::new(self.n_dofs());
        let mut ke = [0.0; 24 * 24];
        let mut current = usize::MAX;
        let flush = |t: &mut Triplets, e: usize, ke: &mut [f64; 576]| {
            if e != usize::MAX {
                t.add_block(&self.element_dofs(e), ke);
                ke.fill(0.0);
            }
        };
        self.each_gauss_point(|e, det, _, g| {
            if e != current {
                flush(&mut t, current, &mut ke);
                current = e;
            }
            for a in 0..8 {
                for b in 0..8 {
                    let dot: f64 = (0..3).map(|k| g[a][k] * g[b][k]).sum();
                    for i in 0..3 {
                        for j in 0..3 {
                            let mut v = lambda * g[a][i] * g[b][j] + mu * g[a][j] * g[b][i];
                            if i == j {
                                v += mu * dot;
                            }
                            ke[(3 * a + i) * 24 + 3 * b + j] += v * det;
                        }
                    }
                }
            }
        });
        flush(&mut t, current, &mut ke);
        t
    }

    /// The mass M of Eq. 14: consistent rho ∫ N_a N_b (2x2x2 Gauss) on each
    /// direction, or lumped: its row sums rho ∫ N_a on the diagonal.
    pub fn mass_matrix(&self) -> Triplets {
        let rho = self.material.density;
        let lumped = self.mass == MassModel::Lumped;
        let mut t = Triplets::new(self.n_dofs());
        let mut me = [0.0; 64];
        let mut current = usize::MAX;
        let flush = |t: &mut Triplets, e: usize, me: &mut [f64; 64]| {
            if e == usize::MAX {
                return;
            }
            let el = self.mesh.elements[e];
            for a in 0..8 {
                for b in 0..8 {
                    for i in 0..3 {
                        if lumped {
                            if a == b {
                                let row: f64 = me[a * 8..a * 8 + 8].iter().sum();
                                t.add(3 * el[a] + i, 3 * el[a] + i, row);
                            }
                        } else {
                            t.add(3 * el[a] + i, 3 * el[b] + i, me[a * 8 + b]);
                        }
                    }
                }
            }
            me.fill(0.0);
        };
        self.each_gauss_point(|e, det, n, _| {
            if e != current {
                flush(&mut t, current, &mut me);
                current = e;
            }
            for a in 0..8 {
                for b in 0..8 {
                    me[a * 8 + b] += rho * n[a] * n[b] * det;
                }
            }
        });
        flush(&mut t, current, &mut me);
        t
    }

    /// The volume, ∫ dV by 2x2x2 Gauss (exact for trilinear elements).
    pub fn volume(&self) -> f64 {
        let mut v = 0.0;
        self.each_gauss_point(|_, det, _, _| v += det);
        v
    }

    /// The stress (xx, yy, zz, xy, yz, zx) at each Gauss point of element
    /// `e` (corner order), from displacements `u`.
    fn gauss_stresses(&self, e: usize, u: &[f64], lambda: f64, mu: f64) -> [[f64; 6]; 8] {
        let x = self.mesh.corners(e);
        let el = self.mesh.elements[e];
        let mut out = [[0.0; 6]; 8];
        for (q, xi) in gauss_points().into_iter().enumerate() {
            let (_, Some(g)) = gradients(&x, xi) else {
                continue;
            };
            // Displacement gradient H_ij = du_i / dx_j.
            let mut h = [[0.0; 3]; 3];
            for a in 0..8 {
                for i in 0..3 {
                    for j in 0..3 {
                        h[i][j] += u[3 * el[a] + i] * g[a][j];
                    }
                }
            }
            let tr = h[0][0] + h[1][1] + h[2][2];
            out[q] = [
                lambda * tr + 2.0 * mu * h[0][0],
                lambda * tr + 2.0 * mu * h[1][1],
                lambda * tr + 2.0 * mu * h[2][2],
                mu * (h[0][1] + h[1][0]),
                mu * (h[1][2] + h[2][1]),
                mu * (h[2][0] + h[0][2]),
            ];
        }
        out
    }

    /// Nodal von Mises stress from displacements `u` (3 per node): the
    /// stress components at the 8 Gauss points are extrapolated to the
    /// element's corners (the trilinear interpolant through the Gauss
    /// points, evaluated at xi = ±sqrt 3), averaged over the elements that
    /// share the node, then turned into von Mises. Exact for uniform
    /// stress; nodes in no element get 0.
    ///
    /// # Panics
    /// If `u.len()` is not `n_dofs()`.
    pub fn von_mises_nodal(&self, u: &[f64]) -> Vec<f64> {
        assert_eq!(
            u.len(),
            self.n_dofs(),
            "von_mises_nodal: displacement length"
        );
        let (lambda, mu) = self.material.lame();
        let mut sum = vec![[0.0; 6]; self.n_nodes()];
        let mut count = vec![0usize; self.n_nodes()];
        // Extrapolation weights: Gauss point q's trilinear function at corner a.
        let s3 = 3.0f64.sqrt();
        let w: [[f64; 8]; 8] = CORNERS.map(|c| shape_functions([c[0] * s3, c[1] * s3, c[2] * s3]));
        for e in 0..self.mesh.elements.len() {
            let el = self.mesh.elements[e];
            if el.iter().any(|&a| a >= self.n_nodes()) {
                continue;
            }
            let sg = self.gauss_stresses(e, u, lambda, mu);
            for (a, &node) in el.iter().enumerate() {
                for (q, s) in sg.iter().enumerate() {
                    for c in 0..6 {
                        sum[node][c] += w[a][q] * s[c];
                    }
                }
                count[node] += 1;
            }
        }
        sum.iter()
            .zip(&count)
            .map(|(s, &c)| {
                if c == 0 {
                    return 0.0;
                }
                let s = s.map(|v| v / c as f64);
                von_mises(&s)
            })
            .collect()
    }
}

/// von Mises stress of (xx, yy, zz, xy, yz, zx).
pub fn von_mises(s: &[f64; 6]) -> f64 {
    (0.5 * ((s[0] - s[1]).powi(2) + (s[1] - s[2]).powi(2) + (s[2] - s[0]).powi(2))
        + 3.0 * (s[3] * s[3] + s[4] * s[4] + s[5] * s[5]))
        .sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sparse::{Cholesky, Csr};

    const STEEL: HexMaterial = HexMaterial {
        youngs_modulus: 2.0e11,
        poisson_ratio: 0.3,
        density: 7850.0,
    };

    /// A deterministic pseudo-random number in [-0.5, 0.5).
    fn jitter(k: usize) -> f64 {
        let mut z = (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xD1B5_4A32_D192_ED03;
        z = (z ^ (z >> 31)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        (z >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }

    /// A 3x3x3 block of the box [0,3]x[0,2]x[0,1.5] with its interior nodes
    /// moved by up to 30 % of an element: distorted elements.
    fn distorted() -> (Solid, Vec<bool>) {
        let n = [3, 3, 3];
        let mut mesh = HexMesh::block([0.0; 3], [3.0, 2.0, 1.5], n);
        let mut interior = vec![false; mesh.nodes.len()];
        for k in 1..n[2] {
            for j in 1..n[1] {
                for i in 1..n[0] {
                    let p = i + 4 * (j + 4 * k);
                    interior[p] = true;
                    for d in 0..3 {
                        mesh.nodes[p][d] += 0.3 * 0.5 * jitter(3 * p + d);
                    }
                }
            }
        }
        (
            Solid::new(mesh, STEEL, MassModel::Consistent).unwrap(),
            interior,
        )
    }

    fn apply(k: &Csr, u: &[f64]) -> Vec<f64> {
        let mut f = vec![0.0; u.len()];
        k.mul_vec(u, &mut f);
        f
    }

    #[test]
    fn patch_test_reproduces_a_uniform_strain() {
        let (solid, interior) = distorted();
        let k = Csr::from_triplets(&solid.stiffness());
        assert!(k.is_symmetric(1e-13));
        let a = [
            [1e-3, 2e-4, -3e-4],
            [5e-4, -2e-3, 1e-4],
            [-4e-4, 3e-4, 7e-4],
        ];
        let mut u = vec![0.0; solid.n_dofs()];
        for (p, x) in solid.mesh.nodes.iter().enumerate() {
            for i in 0..3 {
                u[3 * p + i] =
                    1e-4 * (i as f64 + 1.0) + (0..3).map(|j| a[i][j] * x[j]).sum::<f64>();
            }
        }
        let f = apply(&k, &u);
        let scale = f.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let worst = (0..solid.n_nodes())
            .filter(|&p| interior[p])
            .flat_map(|p| (0..3).map(move |i| 3 * p + i))
            .fold(0.0f64, |m, d| m.max(f[d].abs()));
        eprintln!("patch: interior |f| {worst:.2e}, boundary max {scale:.2e}");
        assert!(
            worst < 1e-11 * scale,
            "interior force {worst:e} vs {scale:e}"
        );
        // The stress is uniform: the nodal von Mises is the same everywhere.
        let (lambda, mu) = STEEL.lame();
        let tr = a[0][0] + a[1][1] + a[2][2];
        let s = [
            lambda * tr + 2.0 * mu * a[0][0],
            lambda * tr + 2.0 * mu * a[1][1],
            lambda * tr + 2.0 * mu * a[2][2],
            mu * (a[0][1] + a[1][0]),
            mu * (a[1][2] + a[2][1]),
            mu * (a[2][0] + a[0][2]),
        ];
        let vm = von_mises(&s);
        for v in solid.von_mises_nodal(&u) {
            assert!((v - vm).abs() < 1e-9 * vm, "{v} vs {vm}");
        }
    }

    #[test]
    fn rigid_modes_give_no_force() {
        let (solid, _) = distorted();
        let k = Csr::from_triplets(&solid.stiffness());
        let scale = k.diagonal().iter().fold(0.0f64, |m, d| m.max(*d)) * 1e-3;
        for mode in 0..6 {
            let mut u = vec![0.0; solid.n_dofs()];
            for (p, x) in solid.mesh.nodes.iter().enumerate() {
                let d = if mode < 3 {
                    let mut t = [0.0; 3];
                    t[mode] = 1e-3;
                    t
                } else {
                    // Small rotation omega x r about axis mode - 3.
                    let mut w = [0.0; 3];
                    w[mode - 3] = 1e-3;
                    [
                        w[1] * x[2] - w[2] * x[1],
                        w[2] * x[0] - w[0] * x[2],
                        w[0] * x[1] - w[1] * x[0],
                    ]
                };
                u[3 * p..3 * p + 3].copy_from_slice(&d);
            }
            let worst = apply(&k, &u).iter().fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(worst < 1e-12 * scale, "mode {mode}: {worst:e} vs {scale:e}");
            // Unconstrained, the rigid modes make K singular.
            if mode == 0 {
                assert!(Cholesky::factor(&k).is_err());
            }
            // Rigid motion has no stress either.
            let vm = solid.von_mises_nodal(&u);
            assert!(vm.iter().all(|v| *v < 1e-9 * STEEL.youngs_modulus * 1e-3));
        }
    }

    #[test]
    fn total_mass_is_density_times_volume() {
        let (mut solid, _) = distorted();
        let volume = 3.0 * 2.0 * 1.5;
        assert!(
            (solid.volume() - volume).abs() < 1e-12 * volume,
            "{}",
            solid.volume()
        );
        for mass in [MassModel::Consistent, MassModel::Lumped] {
            solid.mass = mass;
            let m = Csr::from_triplets(&solid.mass_matrix());
            assert!(m.is_symmetric(1e-14));
            for dir in 0..3 {
                let mut one = vec![0.0; solid.n_dofs()];
                for p in 0..solid.n_nodes() {
                    one[3 * p + dir] = 1.0;
                }
                let total = m.quad_form(&one);
                let exact = STEEL.density * volume;
                assert!(
                    (total - exact).abs() < 1e-12 * exact,
                    "{mass:?}: {total} vs {exact}"
                );
            }
            if mass == MassModel::Lumped {
                assert_eq!(m.nnz(), solid.n_dofs());
            }
            assert!(Cholesky::factor(&m).is_ok());
        }
    }

    #[test]
    fn von_mises_of_uniaxial_stress_is_its_magnitude() {
        let mesh = HexMesh::block([0.0; 3], [2.0, 1.0, 1.0], [2, 1, 1]);
        let solid = Solid::new(mesh, STEEL, MassModel::Lumped).unwrap();
        let nu = STEEL.poisson_ratio;
        for eps in [1e-4, -2e-4] {
            let mut u = vec![0.0; solid.n_dofs()];
            for (p, x) in solid.mesh.nodes.iter().enumerate() {
                u[3 * p] = eps * x[0];
                u[3 * p + 1] = -nu * eps * x[1];
                u[3 * p + 2] = -nu * eps * x[2];
            }
            let sigma = STEEL.youngs_modulus * eps;
            for v in solid.von_mises_nodal(&u) {
                assert!(
                    (v - sigma.abs()).abs() < 1e-9 * sigma.abs(),
                    "{v} vs {sigma}"
                );
            }
            assert!((von_mises(&[sigma, 0.0, 0.0, 0.0, 0.0, 0.0]) - sigma.abs()).abs() < 1e-6);
        }
        // Pure shear tau: von Mises sqrt 3 tau.
        assert!((von_mises(&[0.0, 0.0, 0.0, 2.0, 0.0, 0.0]) - 2.0 * 3.0f64.sqrt()).abs() < 1e-12);
    }

    /// Tip deflection of the 10 x 1 x 1 cantilever (x = 0 face clamped) under
    /// a total load P along z spread on the x = L face with the consistent
    /// bilinear weights; the mean uz of that face.
    fn cantilever_tip(n: [usize; 3], p: f64) -> f64 {
        let l = 10.0;
        let mesh = HexMesh::block([0.0, -0.5, -0.5], [l, 0.5, 0.5], n);
        let solid = Solid::new(mesh, STEEL, MassModel::Consistent).unwrap();
        let k = Csr::from_triplets(&solid.stiffness());
        let nodes = &solid.mesh.nodes;
        let keep: Vec<usize> = (0..solid.n_dofs())
            .filter(|&d| nodes[d / 3][0] > 1e-9)
            .collect();
        let mut chol = Cholesky::factor(&k.submatrix(&keep)).unwrap();
        let (ny, nz) = (n[1], n[2]);
        let mut f = vec![0.0; keep.len()];
        let mut face = Vec::new();
        for (row, &d) in keep.iter().enumerate() {
            let x = nodes[d / 3];
            if (x[0] - l).abs() < 1e-9 && d % 3 == 2 {
                let j = ((x[1] + 0.5) * ny as f64).round() as usize;
                let kk = ((x[2] + 0.5) * nz as f64).round() as usize;
                let wy = if j == 0 || j == ny { 0.5 } else { 1.0 };
                let wz = if kk == 0 || kk == nz { 0.5 } else { 1.0 };
                f[row] = p * wy * wz / (ny * nz) as f64;
                face.push(row);
            }
        }
        assert!((f.iter().sum::<f64>() - p).abs() < 1e-9 * p);
        chol.solve_in_place(&mut f);
        face.iter().map(|&r| f[r]).sum::<f64>() / face.len() as f64
    }

    #[test]
    fn hex_cantilever_converges_to_beam_theory() {
        let (p, l) = (1.0e5, 10.0f64);
        let (e, nu) = (STEEL.youngs_modulus, STEEL.poisson_ratio);
        let g = e / (2.0 * (1.0 + nu));
        let kappa = 10.0 * (1.0 + nu) / (12.0 + 11.0 * nu);
        let exact = p * l.powi(3) / (3.0 * e / 12.0) + p * l / (kappa * g);
        let mut errors = Vec::new();
        for n in [[10, 1, 1], [20, 2, 2], [40, 4, 4]] {
            let tip = cantilever_tip(n, p);
            let err = (tip - exact).abs() / exact;
            eprintln!(
                "hex cantilever {n:?}: tip {tip:.6e}, beam theory {exact:.6e}, error {:.2} %",
                100.0 * err
            );
            errors.push(err);
        }
        assert!(errors[0] > errors[1] && errors[1] > errors[2], "{errors:?}");
        assert!(errors[2] < 0.05, "{errors:?}");
    }

    #[test]
    fn degenerate_and_broken_meshes_are_refused() {
        let good = HexMesh::block([0.0; 3], [2.0, 1.0, 1.0], [2, 1, 1]);
        assert!(good.validate().is_ok());
        assert_eq!(good.nodes.len(), 12);
        // Flatten element 1: its top face (nodes 4-7) onto its bottom face.
        let mut flat = good.clone();
        for a in 4..8 {
            let node = flat.elements[1][a];
            flat.nodes[node][2] = 0.0;
        }
        let err = flat.validate().unwrap_err();
        assert!(
            err.contains("element 1") && err.contains("degenerate"),
            "{err}"
        );
        assert!(err.contains(&format!("{:?}", flat.elements[1])), "{err}");
        // Wrong node order (mirror): inverted.
        let mut inverted = good.clone();
        inverted.elements[0].swap(1, 3);
        inverted.elements[0].swap(5, 7);
        assert!(inverted.validate().unwrap_err().contains("element 0"));
        let mut out = good.clone();
        out.elements[1][6] = 99;
        let err = out.validate().unwrap_err();
        assert!(err.contains("element 1") && err.contains("99"), "{err}");
        let mut nan = good.clone();
        nan.nodes[3][1] = f64::NAN;
        assert!(nan.validate().unwrap_err().contains("node 3"));
        let mut orphan = good.clone();
        orphan.nodes.push([5.0, 5.0, 5.0]);
        assert!(orphan.validate().unwrap_err().contains("no element"));
        assert!(HexMesh::block([0.0; 3], [1.0; 3], [0, 1, 1])
            .validate()
            .is_err());
        assert!(HexMesh::block([1.0; 3], [0.0, 1.0, 1.0], [1, 1, 1])
            .validate()
            .is_err());
        // Bad materials.
        let bad = HexMaterial {
            poisson_ratio: 0.5,
            ..STEEL
        };
        assert!(Solid::new(good.clone(), bad, MassModel::Lumped)
            .unwrap_err()
            .contains("poisson_ratio"));
        let bad = HexMaterial {
            youngs_modulus: 0.0,
            ..STEEL
        };
        assert!(Solid::new(good, bad, MassModel::Lumped).is_err());
        // An invalid solid still assembles without panicking.
        let broken = Solid {
            mesh: out,
            material: STEEL,
            mass: MassModel::Lumped,
        };
        let _ = (broken.stiffness(), broken.mass_matrix(), broken.volume());
        assert_eq!(
            broken.von_mises_nodal(&vec![0.0; broken.n_dofs()]).len(),
            12
        );
    }

    #[test]
    fn shape_functions_interpolate() {
        for (a, c) in CORNERS.iter().enumerate() {
            let n = shape_functions(*c);
            for (b, v) in n.iter().enumerate() {
                assert_eq!(*v, if a == b { 1.0 } else { 0.0 });
            }
        }
        let n = shape_functions([0.3, -0.2, 0.7]);
        assert!((n.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        let mesh = HexMesh::block([0.0; 3], [2.0, 1.0, 1.0], [1, 1, 1]);
        let u: Vec<f64> = mesh
            .nodes
            .iter()
            .flat_map(|x| [x[0], 2.0 * x[1], 0.0])
            .collect();
        let v = mesh.interpolate(0, [0.0, 0.5, -1.0], &u);
        assert!((v[0] - 1.0).abs() < 1e-15 && (v[1] - 1.5).abs() < 1e-15 && v[2] == 0.0);
    }
}
