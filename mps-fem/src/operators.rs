//! The MPS particle-interaction models: number density (Eq. 9), gradient
//! (Eq. 4), divergence (Eq. 5), Laplacian (Eq. 6) and the surface-asymmetry
//! vector (Eq. 11), evaluated for one particle over its neighbour list.
//! The list may be longer than an operator's radius: each filters by its own,
//! and those at the density radius visit only the list's near prefix when
//! it covers that radius ([`NeighbourList::for_each_near`]).

use crate::kernel::{weight, LatticeConstants};
use crate::neighbours::NeighbourList;
use crate::vector::Vector;

/// Radii and lattice constants shared by the operators.
#[derive(Clone, Copy, Debug, serde::Serialize, serde::Deserialize)]
pub struct Operators {
    /// Influence radius of density, gradient and divergence (m).
    pub re: f64,
    /// Influence radius of the Laplacian (m).
    pub re_lap: f64,
    pub lattice: LatticeConstants,
}

impl Operators {
    /// Calls `f(j)` for the neighbours of i to visit at the density radius
    /// `re`: the list's near part where it covers `re`, else the whole list.
    #[inline(always)]
    pub fn for_each_within_re(&self, i: usize, nl: &NeighbourList, f: impl FnMut(usize)) {
        nl.for_each_within(i, self.re, f)
    }

    pub fn new(dim: usize, l0: f64, re: f64, re_lap: f64) -> Self {
        Operators {
            re,
            re_lap,
            lattice: LatticeConstants::new(dim, l0, re, re_lap),
        }
    }

    /// Eq. 9: `n_i = sum_j W(r_ij)` over the neighbours that `take(j)` admits.
    #[inline]
    pub fn number_density<const D: usize>(
        &self,
        i: usize,
        pos: &[Vector<D>],
        nl: &NeighbourList,
        take: impl Fn(usize) -> bool,
    ) -> f64 {
        let pi = pos[i];
        let mut n = 0.0;
        self.for_each_within_re(i, nl, |j| {
            if take(j) {
                n += weight((pos[j] - pi).norm(), self.re);
            }
        });
        n
    }

    /// Eq. 4: `<grad phi>_i = D/n0 sum_j (phi_j + phi_i) r_ij W / |r_ij|^2`,
    /// with `phi_j` given by `value(j)` (None leaves j out).
    #[inline]
    pub fn gradient<const D: usize>(
        &self,
        i: usize,
        pos: &[Vector<D>],
        nl: &NeighbourList,
        phi_i: f64,
        value: impl Fn(usize) -> Option<f64>,
    ) -> Vector<D> {
        let pi = pos[i];
        let mut g = Vector::<D>::zeros();
        self.for_each_within_re(i, nl, |j| {
            let d = pos[j] - pi;
            let r2 = d.norm_squared();
            if r2 < self.re * self.re {
                if let Some(phi_j) = value(j) {
                    g += d * ((phi_j + phi_i) * weight(r2.sqrt(), self.re) / r2);
                }
            }
        });
        g * (D as f64 / self.lattice.n0)
    }

    /// Eq. 5: `<div u>_i = D/n0 sum_j (u_j - u_i).r_ij W / |r_ij|^2`.
    #[inline]
    pub fn divergence<const D: usize>(
        &self,
        i: usize,
        pos: &[Vector<D>],
        nl: &NeighbourList,
        u: &[Vector<D>],
    ) -> f64 {
        let pi = pos[i];
        let ui = u[i];
        let mut s = 0.0;
        self.for_each_within_re(i, nl, |j| {
            let d = pos[j] - pi;
            let r2 = d.norm_squared();
            if r2 < self.re * self.re {
                s += (u[j] - ui).dot(&d) * weight(r2.sqrt(), self.re) / r2;
            }
        });
        s * D as f64 / self.lattice.n0
    }

    /// Eq. 6 applied to a vector field: `2D/(n0 lambda) sum_j (u_j - u_i) W`,
    /// at the Laplacian radius.
    #[inline]
    pub fn laplacian_vector<const D: usize>(
        &self,
        i: usize,
        pos: &[Vector<D>],
        nl: &NeighbourList,
        u: &[Vector<D>],
    ) -> Vector<D> {
        let pi = pos[i];
        let ui = u[i];
        let mut s = Vector::<D>::zeros();
        nl.for_each(i, |j| {
            let w = weight((pos[j] - pi).norm(), self.re_lap);
            s += (u[j] - ui) * w;
        });
        s * self.laplacian_factor(D)
    }

    /// Eq. 6 applied to a scalar field.
    #[inline]
    pub fn laplacian_scalar<const D: usize>(
        &self,
        i: usize,
        pos: &[Vector<D>],
        nl: &NeighbourList,
        phi: &[f64],
    ) -> f64 {
        let pi = pos[i];
        let mut s = 0.0;
        nl.for_each(i, |j| {
            s += (phi[j] - phi[i]) * weight((pos[j] - pi).norm(), self.re_lap);
        });
        s * self.laplacian_factor(D)
    }

    /// `2D / (n0 lambda)` of Eq. 6.
    #[inline]
    pub fn laplacian_factor(&self, dim: usize) -> f64 {
        2.0 * dim as f64 / (self.lattice.n0_lap * self.lattice.lambda)
    }

    /// Eq. 11: `<F>_i = D/n0 sum_j r_ij/|r_ij| W(r_ij)`.
    #[inline]
    pub fn asymmetry<const D: usize>(
        &self,
        i: usize,
        pos: &[Vector<D>],
        nl: &NeighbourList,
    ) -> Vector<D> {
        let pi = pos[i];
        let mut f = Vector::<D>::zeros();
        self.for_each_within_re(i, nl, |j| {
            let d = pos[j] - pi;
            let r = d.norm();
            if r < self.re {
                f += d * (weight(r, self.re) / r);
            }
        });
        f * (D as f64 / self.lattice.n0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::neighbours::Grid;

    /// A square / cubic lattice of `m^D` points of spacing `l0`, slightly
    /// perturbed when `jitter > 0`.
    fn lattice<const D: usize>(m: usize, l0: f64, jitter: f64) -> Vec<Vector<D>> {
        let mut s = 99u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let total = m.pow(D as u32);
        (0..total)
            .map(|mut k| {
                let mut p = Vector::<D>::zeros();
                for a in 0..D {
                    p[a] = (k % m) as f64 * l0 + jitter * l0 * rnd();
                    k /= m;
                }
                p
            })
            .collect()
    }

    fn setup<const D: usize>(
        m: usize,
        jitter: f64,
        re_lap: f64,
    ) -> (Vec<Vector<D>>, NeighbourList, Operators, usize) {
        let l0 = 0.01;
        let pos = lattice::<D>(m, l0, jitter);
        let ops = Operators::new(D, l0, 2.1 * l0, re_lap * l0);
        let mut g = Grid::new(
            Vector::<D>::repeat(-l0),
            Vector::<D>::repeat((m + 1) as f64 * l0),
            ops.re_lap.max(ops.re),
        );
        g.build(&pos).unwrap();
        let mut nl = NeighbourList::default();
        nl.build(&g, &pos, ops.re_lap.max(ops.re));
        // The centre point of the lattice.
        let mid = (0..D).map(|a| (m / 2) * m.pow(a as u32)).sum();
        (pos, nl, ops, mid)
    }

    #[test]
    fn number_density_of_an_interior_lattice_point_is_n0() {
        let (pos, nl, ops, mid) = setup::<2>(11, 0.0, 4.0);
        let n = ops.number_density(mid, &pos, &nl, |_| true);
        assert!((n - ops.lattice.n0).abs() < 1e-12 * n);
        let (pos, nl, ops, mid) = setup::<3>(9, 0.0, 3.1);
        let n = ops.number_density(mid, &pos, &nl, |_| true);
        assert!((n - ops.lattice.n0).abs() < 1e-12 * n);
    }

    #[test]
    fn lambda_matches_direct_sum_around_a_point() {
        let (pos, nl, ops, mid) = setup::<2>(13, 0.0, 4.0);
        let (mut num, mut den) = (0.0, 0.0);
        for j in nl.of(mid) {
            let r = (pos[j as usize] - pos[mid]).norm();
            let w = weight(r, ops.re_lap);
            num += w * r * r;
            den += w;
        }
        assert!((num / den - ops.lattice.lambda).abs() < 1e-12 * ops.lattice.lambda);
        assert!((den - ops.lattice.n0_lap).abs() < 1e-12 * den);
    }

    #[test]
    fn gradient_of_a_linear_field_is_exact_on_a_lattice() {
        fn check<const D: usize>(m: usize, re_lap: f64) {
            let (pos, nl, ops, mid) = setup::<D>(m, 0.0, re_lap);
            let b = Vector::<D>::from_fn(|a, _| 1000.0 * (a as f64 + 1.0));
            let phi: Vec<f64> = pos.iter().map(|p| 5.0 + b.dot(p)).collect();
            let g = ops.gradient(mid, &pos, &nl, phi[mid], |j| Some(phi[j]));
            assert!((g - b).norm() < 1e-9 * b.norm(), "{g:?} vs {b:?}");
        }
        check::<2>(11, 4.0);
        check::<3>(9, 3.1);
    }

    #[test]
    fn divergence_of_a_linear_velocity_is_exact_on_a_lattice() {
        fn check<const D: usize>(m: usize, re_lap: f64) {
            let (pos, nl, ops, mid) = setup::<D>(m, 0.0, re_lap);
            // u = G x with trace(G) = 1 + 2 (+ 3).
            let u: Vec<Vector<D>> = pos
                .iter()
                .map(|p| {
                    Vector::<D>::from_fn(|a, _| (a as f64 + 1.0) * p[a] + 0.5 * p[(a + 1) % D])
                })
                .collect();
            let want = (1..=D).sum::<usize>() as f64;
            let div = ops.divergence(mid, &pos, &nl, &u);
            assert!((div - want).abs() < 1e-9 * want, "{div} vs {want}");
        }
        check::<2>(11, 4.0);
        check::<3>(9, 3.1);
    }

    #[test]
    fn laplacian_of_a_quadratic_is_close_on_a_lattice_and_a_perturbed_one() {
        fn check<const D: usize>(m: usize, re_lap: f64, jitter: f64, tol: f64) {
            let (pos, nl, ops, mid) = setup::<D>(m, jitter, re_lap);
            // phi = |x - c|^2 has Laplacian 2D everywhere.
            let c = pos[mid];
            let phi: Vec<f64> = pos.iter().map(|p| (p - c).norm_squared()).collect();
            let lap = ops.laplacian_scalar(mid, &pos, &nl, &phi);
            let want = 2.0 * D as f64;
            assert!(
                (lap - want).abs() < tol * want,
                "D={D} jitter={jitter}: {lap} vs {want}"
            );
            let u: Vec<Vector<D>> = phi.iter().map(|&f| Vector::<D>::repeat(f)).collect();
            let lv = ops.laplacian_vector(mid, &pos, &nl, &u);
            assert!((lv[0] - lap).abs() < 1e-12 * want);
        }
        // On the lattice Eq. 6 with lambda of Eq. 7 is exact for |x|^2.
        check::<2>(13, 4.0, 0.0, 1e-9);
        check::<3>(9, 3.1, 0.0, 1e-9);
        // A 5 % jitter costs a few percent: the known consistency error of Eq. 6.
        check::<2>(13, 4.0, 0.05, 0.05);
    }

    #[test]
    fn asymmetry_vanishes_inside_and_matches_f0_at_a_flat_surface() {
        let m = 11;
        let (pos, nl, ops, mid) = setup::<2>(m, 0.0, 4.0);
        assert!(ops.asymmetry(mid, &pos, &nl).norm() < 1e-12);
        // The centre of the top row: its own row and those below are occupied.
        let top = m / 2 + (m - 1) * m;
        let f = ops.asymmetry(top, &pos, &nl);
        assert!((f.norm() - ops.lattice.f0).abs() < 1e-12);
        assert!(f[1] < 0.0, "F points into the fluid");
    }
}
