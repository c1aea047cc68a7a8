//! The pressure Poisson equation with the mixed source term (Eq. 8), its
//! assembly over the Laplacian model (Eq. 6) and a Jacobi-preconditioned
//! conjugate gradient warm-started from the last pressure.
//!
//! Unknowns are the fluid and wall particles that are not on the free
//! surface; free-surface particles are Dirichlet p = 0 (Eqs. 10-11) and drop
//! out, dummy particles are not in the equation. Multiplying Eq. 6 by
//! `-n0 lambda / 2D` gives, for each unknown i,
//! `sum_j W_ij (p_i - p_j) = -(n0 lambda / 2D) b_i`,
//! a symmetric, diagonally dominant M-matrix: positive definite wherever
//! the fluid touches a free surface.

use crate::kernel::weight;
use crate::neighbours::NeighbourList;
use crate::reduce;
use crate::vector::Vector;
use rayon::prelude::*;

pub const NOT_UNKNOWN: u32 = u32::MAX;

/// Rows per parallel task in the solver: small systems run on one thread.
const CHUNK: usize = 4096;

type Chunks3<'a> = rayon::iter::Zip<
    rayon::iter::Zip<rayon::slice::ChunksMut<'a, f64>, rayon::slice::ChunksMut<'a, f64>>,
    rayon::slice::ChunksMut<'a, f64>,
>;

/// Applies `f((a, b, c), u, v, d)` element by element over three mutable
/// and three shared vectors, chunk by chunk, and returns the deterministic
/// sums of `b * c` and `b * b` (the CG's `r.z` and `r.r` when b = r, c = z).
fn chunked2(
    chunks: Chunks3<'_>,
    u: &[f64],
    v: &[f64],
    d: &[f64],
    f: impl Fn((&mut f64, &mut f64, &mut f64), f64, f64, f64) + Sync,
) -> (f64, f64) {
    let parts: Vec<(f64, f64)> = chunks
        .enumerate()
        .map(|(c, ((a, b), cc))| {
            let off = c * CHUNK;
            let (mut s1, mut s2) = (0.0, 0.0);
            for k in 0..a.len() {
                f(
                    (&mut a[k], &mut b[k], &mut cc[k]),
                    u[off + k],
                    v[off + k],
                    d[off + k],
                );
                s1 += b[k] * cc[k];
                s2 += b[k] * b[k];
            }
            (s1, s2)
        })
        .collect();
    parts
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x, b + y))
}

/// The assembled system in CSR form (diagonal included), reused step to step.
#[derive(Clone, Debug, Default)]
pub struct Ppe {
    /// Particle index of each unknown.
    pub particle: Vec<u32>,
    /// Unknown index of each particle, or [`NOT_UNKNOWN`].
    pub unknown: Vec<u32>,
    pub row_start: Vec<u32>,
    pub col: Vec<u32>,
    pub val: Vec<f64>,
    pub diag: Vec<f64>,
    pub rhs: Vec<f64>,
    /// Solution (and warm start).
    pub x: Vec<f64>,
    // CG work vectors.
    r: Vec<f64>,
    z: Vec<f64>,
    p: Vec<f64>,
    q: Vec<f64>,
}

/// How one solve went.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SolveReport {
    pub iterations: usize,
    /// `|r| / |b|` at the end.
    pub relative_residual: f64,
    pub converged: bool,
}

impl Ppe {
    /// Assembles the system. `is_unknown(i)` selects the unknowns,
    /// `in_laplacian(j)` the particles that count in a Laplacian sum (the
    /// unknowns and the Dirichlet surface particles), `rhs_of(i)` gives the
    /// right-hand side of the scaled equation and `guess(i)` the warm start.
    #[allow(clippy::too_many_arguments)]
    pub fn assemble<const D: usize>(
        &mut self,
        pos: &[Vector<D>],
        nl: &NeighbourList,
        re_lap: f64,
        is_unknown: impl Fn(usize) -> bool + Sync,
        in_laplacian: impl Fn(usize) -> bool + Sync,
        rhs_of: impl Fn(usize) -> f64 + Sync,
        guess: impl Fn(usize) -> f64 + Sync,
    ) {
        let n = pos.len();
        self.unknown.clear();
        self.unknown.resize(n, NOT_UNKNOWN);
        self.particle.clear();
        for i in 0..n {
            if is_unknown(i) {
                self.unknown[i] = self.particle.len() as u32;
                self.particle.push(i as u32);
            }
        }
        let m = self.particle.len();
        // Row lengths: the diagonal plus unknown neighbours.
        let unknown = &self.unknown;
        let particle = &self.particle;
        let lens: Vec<u32> = particle
            .par_iter()
            .map(|&i| {
                1 + nl
                    .of(i as usize)
                    .iter()
                    .filter(|&&j| unknown[j as usize] != NOT_UNKNOWN)
                    .count() as u32
            })
            .collect();
        self.row_start.clear();
        self.row_start.reserve(m + 1);
        self.row_start.push(0);
        let mut acc = 0u32;
        for l in &lens {
            acc += l;
            self.row_start.push(acc);
        }
        let nnz = acc as usize;
        self.col.resize(nnz, 0);
        self.val.resize(nnz, 0.0);
        self.diag.resize(m, 0.0);
        // Fill rows in parallel: split the CSR arrays at row boundaries.
        let row_start = &self.row_start;
        let mut col_rows: Vec<&mut [u32]> = Vec::with_capacity(m);
        let mut val_rows: Vec<&mut [f64]> = Vec::with_capacity(m);
        {
            let mut c = self.col.as_mut_slice();
            let mut v = self.val.as_mut_slice();
            for k in 0..m {
                let len = (row_start[k + 1] - row_start[k]) as usize;
                let (a, b) = c.split_at_mut(len);
                col_rows.push(a);
                c = b;
                let (a, b) = v.split_at_mut(len);
                val_rows.push(a);
                v = b;
            }
        }
        col_rows
            .into_par_iter()
            .zip(val_rows.into_par_iter())
            .zip(self.diag.par_iter_mut())
            .enumerate()
            .for_each(|(k, ((cols, vals), diag))| {
                let i = particle[k] as usize;
                let pi = pos[i];
                let mut d = 0.0;
                let mut slot = 1;
                for &j in nl.of(i) {
                    let j = j as usize;
                    if !in_laplacian(j) {
                        continue;
                    }
                    let w = weight((pos[j] - pi).norm(), re_lap);
                    d += w;
                    let u = unknown[j];
                    if u != NOT_UNKNOWN {
                        cols[slot] = u;
                        vals[slot] = -w;
                        slot += 1;
                    }
                }
                // Unknown neighbours beyond re_lap were counted with w = 0.
                for s in slot..cols.len() {
                    cols[s] = k as u32;
                    vals[s] = 0.0;
                }
                cols[0] = k as u32;
                vals[0] = d;
                *diag = d;
            });
        self.rhs = particle.par_iter().map(|&i| rhs_of(i as usize)).collect();
        self.x = particle.par_iter().map(|&i| guess(i as usize)).collect();
    }

    /// `q = A p` and returns `p . q` (fused; per-chunk partial sums added
    /// in order, so the result does not depend on the thread count).
    fn matvec_dot(row_start: &[u32], col: &[u32], val: &[f64], p: &[f64], q: &mut [f64]) -> f64 {
        let parts: Vec<f64> = q
            .par_chunks_mut(CHUNK)
            .enumerate()
            .map(|(c, qc)| {
                let mut s = 0.0;
                for (o, qk) in qc.iter_mut().enumerate() {
                    let k = c * CHUNK + o;
                    let (a, b) = (row_start[k] as usize, row_start[k + 1] as usize);
                    let mut y = 0.0;
                    for e in a..b {
                        y += val[e] * p[col[e] as usize];
                    }
                    *qk = y;
                    s += p[k] * y;
                }
                s
            })
            .collect();
        parts.iter().sum()
    }

    /// Jacobi-preconditioned CG until `|r| <= tol |b|` or `max_iter`,
    /// starting from the warm start in `x`.
    pub fn solve(&mut self, tol: f64, max_iter: usize) -> SolveReport {
        let m = self.rhs.len();
        if m == 0 {
            return SolveReport {
                iterations: 0,
                relative_residual: 0.0,
                converged: true,
            };
        }
        for v in [&mut self.r, &mut self.z, &mut self.p, &mut self.q] {
            v.resize(m, 0.0);
        }
        let bnorm = reduce::dot(&self.rhs, &self.rhs).sqrt();
        if bnorm == 0.0 {
            self.x.iter_mut().for_each(|x| *x = 0.0);
            return SolveReport {
                iterations: 0,
                relative_residual: 0.0,
                converged: true,
            };
        }
        Self::matvec_dot(&self.row_start, &self.col, &self.val, &self.x, &mut self.q);
        // r = b - A x, z = r / diag, p = z; rz and rr.
        let (rz0, rr0) = chunked2(
            self.p
                .par_chunks_mut(CHUNK)
                .zip(self.r.par_chunks_mut(CHUNK))
                .zip(self.z.par_chunks_mut(CHUNK)),
            &self.rhs,
            &self.q,
            &self.diag,
            |(p, r, z), b, q, d| {
                *r = b - q;
                *z = *r / d;
                *p = *z;
            },
        );
        let mut rz = rz0;
        let mut rnorm = rr0.sqrt();
        let mut it = 0;
        while rnorm > tol * bnorm && it < max_iter && rnorm.is_finite() {
            let pq = Self::matvec_dot(&self.row_start, &self.col, &self.val, &self.p, &mut self.q);
            let alpha = rz / pq;
            // x += alpha p, r -= alpha q, z = r / diag; rz and rr.
            let (rz_new, rr) = chunked2(
                self.x
                    .par_chunks_mut(CHUNK)
                    .zip(self.r.par_chunks_mut(CHUNK))
                    .zip(self.z.par_chunks_mut(CHUNK)),
                &self.p,
                &self.q,
                &self.diag,
                |(x, r, z), p, q, d| {
                    *x += alpha * p;
                    *r -= alpha * q;
                    *z = *r / d;
                },
            );
            let beta = rz_new / rz;
            rz = rz_new;
            self.p
                .par_chunks_mut(CHUNK)
                .zip(self.z.par_chunks(CHUNK))
                .for_each(|(p, z)| {
                    for (pk, zk) in p.iter_mut().zip(z) {
                        *pk = zk + beta * *pk;
                    }
                });
            rnorm = rr.sqrt();
            it += 1;
        }
        let rel = rnorm / bnorm;
        SolveReport {
            iterations: it,
            relative_residual: rel,
            converged: rel <= tol,
        }
    }

    /// Bytes held by the system.
    pub fn bytes(&self) -> usize {
        4 * (self.particle.capacity()
            + self.unknown.capacity()
            + self.row_start.capacity()
            + self.col.capacity())
            + 8 * (self.val.capacity()
                + self.diag.capacity()
                + self.rhs.capacity()
                + self.x.capacity())
            + 8 * (self.r.capacity() + self.z.capacity() + self.p.capacity() + self.q.capacity())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::neighbours::Grid;

    #[test]
    fn cg_solves_a_1d_poisson_chain_with_dirichlet_ends() {
        // Particles on a line; the two end particles are Dirichlet (p = 0).
        let n = 60;
        let l0 = 1.0;
        let pos: Vec<Vector<2>> = (0..n)
            .map(|i| Vector::<2>::new(i as f64 * l0, 0.0))
            .collect();
        let mut g = Grid::new(
            Vector::<2>::new(0.0, -1.0),
            Vector::<2>::new(n as f64, 1.0),
            1.5,
        );
        g.build(&pos).unwrap();
        let mut nl = NeighbourList::default();
        nl.build(&g, &pos, 1.5);
        let mut ppe = Ppe::default();
        // With only nearest neighbours and W = w1: w1 (2 p_i - p_{i-1} - p_{i+1}) = 1.
        ppe.assemble(
            &pos,
            &nl,
            1.5,
            |i| i > 0 && i < n - 1,
            |_| true,
            |_| 1.0,
            |_| 0.0,
        );
        let rep = ppe.solve(1e-12, 1000);
        assert!(rep.converged, "{rep:?}");
        let w1 = weight(1.0, 1.5);
        // Exact: p_i = i (N - i) / (2 w1) with N = n - 1.
        for k in 0..ppe.particle.len() {
            let i = ppe.particle[k] as f64;
            let exact = i * ((n - 1) as f64 - i) / (2.0 * w1);
            assert!(
                (ppe.x[k] - exact).abs() < 1e-8 * exact,
                "{} vs {exact}",
                ppe.x[k]
            );
        }
    }
}
