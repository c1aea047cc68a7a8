//! The pressure Poisson equation with the mixed source term (Eq. 8), its
//! assembly over the Laplacian model (Eq. 6) and a conjugate gradient
//! warm-started from the last pressure, preconditioned by Jacobi or by the
//! aggregation multigrid of [`crate::multigrid`].
//!
//! Unknowns are the fluid and wall particles that are not on the free
//! surface; free-surface particles are Dirichlet p = 0 (Eqs. 10-11) and drop
//! out, dummy particles are not in the equation. Multiplying Eq. 6 by
//! `-n0 lambda / 2D` gives, for each unknown i,
//! `sum_j W_ij (p_i - p_j) = -(n0 lambda / 2D) b_i`,
//! a symmetric, diagonally dominant M-matrix: positive definite wherever
//! the fluid touches a free surface.

use crate::kernel::weight;
use crate::multigrid::{self, CsrRef, Entry, Multigrid};
use crate::neighbours::NeighbourList;
use crate::reduce;
use crate::vector::Vector;
use rayon::prelude::*;

pub const NOT_UNKNOWN: u32 = u32::MAX;

/// What a PPE solve spread over ranks needs from them (issue 10): the
/// rows of one rank are its own particles' unknowns; the unknowns of its
/// ghost particles (owned by a neighbour rank) follow them as columns only.
/// [`OneRank`] in one process.
pub trait Ranks: Sync {
    /// Element-wise sum over the ranks, the same bits on every rank.
    fn sum(&self, v: &mut [f64]);
    /// Fills the ghost entries of an unknown vector `x` (indices past the
    /// rows) with their owners' values; `unknown` maps particles to unknowns.
    fn ghosts(&self, unknown: &[u32], x: &mut [f64]);
    /// How many ranks share the system.
    fn size(&self) -> usize {
        1
    }
    /// Every rank's `mine`, by rank, on every rank.
    fn all_gather(&self, mine: Vec<u8>) -> Vec<Vec<u8>> {
        vec![mine]
    }
}

/// One process: no ghosts, nothing to add.
#[derive(Clone, Copy, Debug, Default)]
pub struct OneRank;

impl Ranks for OneRank {
    fn sum(&self, _: &mut [f64]) {}
    fn ghosts(&self, _: &[u32], _: &mut [f64]) {}
}

/// The coarse level that ties the ranks' preconditioners together: each
/// rank's multigrid sees only its own block (block Jacobi), which leaves
/// the smooth error across the cuts to the CG (4 iterations became 18.5
/// on the 1 m dam break over 2 ranks). The unknowns are aggregated into
/// cubic cells of a global grid, the Galerkin operator A_c = P^T A P of
/// the piecewise-constant P is gathered and factored on every rank, and
/// each CG iteration adds P A_c^-1 P^T r to the multigrid's correction
/// (two-level additive Schwarz: symmetric, one more global sum).
#[derive(Clone, Debug, Default)]
pub struct Coarse {
    /// Edge of a coarse cell (m); 0 switches the level off.
    pub size: f64,
    /// Cell id of each unknown (rows, then ghosts), at assembly.
    cell: Vec<u64>,
    /// Coarse unknown of each row.
    of_row: Vec<u32>,
    /// The cells of the factored operator (global, sorted) and its age in
    /// solves.
    ids: Vec<u64>,
    age: usize,
    chol: Option<crate::sparse::Cholesky>,
}

/// Solves a coarse operator serves before it is rebuilt.
pub const COARSE_REBUILD: usize = 10;

/// The matrix a rank's multigrid works on: the whole system in one
/// process, the rows' own block when there are ghost columns; `upper` as
/// [`CsrRef::upper`].
fn own_block<'a>(
    row_start: &'a [u32],
    col: &'a [u32],
    val: &'a [Entry],
    block: &'a (Vec<u32>, Vec<u32>, Vec<Entry>),
    upper: Option<usize>,
) -> CsrRef<'a> {
    let (row_start, col, val) = if block.0.is_empty() {
        (row_start, col, val)
    } else {
        (&block.0[..], &block.1[..], &block.2[..])
    };
    CsrRef {
        row_start,
        col,
        val,
        upper,
    }
}

/// A cell id from per-axis cell coordinates (21 bits each, offset).
fn coarse_cell(c: &[i64]) -> u64 {
    c.iter().enumerate().fold(0u64, |id, (a, &x)| {
        id | (((x + (1 << 20)).clamp(0, (1 << 21) - 1) as u64) << (21 * a))
    })
}

/// Rows per parallel task in the solver: small systems run on one thread.
const CHUNK: usize = 4096;

/// Rows per parallel task in the assembly.
const FILL_ROWS: usize = 1024;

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

/// The preconditioner of the PPE's conjugate gradient.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PpeSolver {
    /// Diagonal scaling.
    #[default]
    Jacobi,
    /// One aggregation-multigrid K-cycle ([`crate::multigrid`]).
    Multigrid,
}

/// The assembled system in CSR form (diagonal included), reused step to step.
#[derive(Clone, Debug, Default)]
pub struct Ppe {
    /// Particle index of each unknown: the rows first, then the ghosts'.
    pub particle: Vec<u32>,
    /// Unknowns that are equations of this rank (all of them in one process).
    pub rows: usize,
    /// Unknown index of each particle, or [`NOT_UNKNOWN`].
    pub unknown: Vec<u32>,
    /// The matrix by rows, the diagonal first in each row; with `upper`
    /// its upper triangle: row k holds the columns j > k (a_kj stands for
    /// a_jk too) and every ghost column (ghosts have no rows here).
    pub row_start: Vec<u32>,
    pub col: Vec<u32>,
    /// Off-diagonal and diagonal entries, stored in single precision
    /// ([`Entry`]); `diag` keeps the diagonal in f64 for the preconditioners.
    pub val: Vec<Entry>,
    /// Store the upper triangle only (`mps.ppe_upper_triangle`): half the
    /// matrix's bytes, the largest item of a 3D step's memory, for a
    /// product that then scatters each entry's transpose and runs slower.
    pub upper: bool,
    /// With `upper`, the largest `j - k` of a stored entry between two
    /// rows (the symmetric product's blocks are at least this long).
    pub reach: usize,
    pub diag: Vec<f64>,
    pub rhs: Vec<f64>,
    /// Solution (and warm start).
    pub x: Vec<f64>,
    /// Preconditioner used by [`Ppe::solve`].
    pub solver: PpeSolver,
    /// When > 0 (the full-lattice n0 of the Laplacian), the Laplacian weight
    /// a row misses against it is taken as void at p = 0: the neighbours a
    /// particle lacks beyond a free surface are air at the Dirichlet value,
    /// not copies of itself (which Eq. 6 summed over present neighbours
    /// implies). Needs wall + dummy layers covering the Laplacian radius.
    pub void_n0: f64,
    /// With ghosts (`mps.free_surface = "ghost"`), the missing neighbours
    /// are ghosts that continue each row's pressure linearly to zero at the
    /// surface ([`crate::surface::GhostTable`]) instead of void at p = 0:
    /// [`Ppe::assemble_rows`]'s `ghost_term` gives each row their term,
    /// and `void_n0`'s term is then its lower bound.
    pub surface_ghosts: bool,
    /// Depth (m) behind a [`WallFace`] beyond which its row has no
    /// neighbours (half a spacing: the own layer is in front, the next
    /// one behind).
    pub face_depth: f64,
    /// Edge of the finest multigrid aggregates (m); 0 estimates it as twice
    /// the mean nearest-neighbour distance.
    pub aggregate_size: f64,
    /// Multigrid hierarchy, rebuilt at each solve.
    pub mg: Multigrid,
    /// Morton key of each unknown's aggregation cell (multigrid only).
    key: Vec<u64>,
    /// The rows' block without the ghost columns (multigrid with ghosts:
    /// each rank's preconditioner is its own block, block Jacobi).
    block: (Vec<u32>, Vec<u32>, Vec<Entry>),
    /// Spatial dimension of the last assembly.
    dim: usize,
    /// The ranks' coarse level (off in one process).
    pub coarse: Coarse,
    // CG work vectors.
    r: Vec<f64>,
    z: Vec<f64>,
    p: Vec<f64>,
    q: Vec<f64>,
}

/// A body's wall particle on a one-sided face (`coupling.one_sided_walls`):
/// its outward unit normal and the full lattice's Laplacian weight behind
/// its face ([`crate::kernel::weight_behind`] at [`Ppe::face_depth`]).
/// A thin body's wall rows would otherwise see through it: the bottom row
/// of a platform three particles thick has the top row (at p = 0 in air)
/// and the void above within its Laplacian radius, which pull its
/// pressure, and the buoyancy, towards zero. Two particles of opposed
/// faces (n_i . n_j < 0), either behind the other's face, are out of each
/// other's rows (the matrix stays symmetric; a corner's two faces, at
/// right angles, still see each other); the void term counts only the
/// weight missing in front, as on a wall with full dummy layers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WallFace<const D: usize> {
    pub normal: Vector<D>,
    pub behind: f64,
}

/// Where a CG stops: `|r| <= tol |b|` (`bnorm` = |b|) or `max_iter`.
#[derive(Clone, Copy, Debug)]
struct Goal {
    tol: f64,
    max_iter: usize,
    bnorm: f64,
}

impl Goal {
    /// Whether the CG goes on after `it` iterations at residual `rnorm`.
    fn going(&self, rnorm: f64, it: usize) -> bool {
        rnorm > self.tol * self.bnorm && it < self.max_iter && rnorm.is_finite()
    }

    fn report(&self, rnorm: f64, it: usize) -> SolveReport {
        let rel = rnorm / self.bnorm;
        SolveReport {
            iterations: it,
            relative_residual: rel,
            converged: rel <= self.tol,
        }
    }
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
    /// Assembles the system. `is_unknown(i)` selects the unknowns and
    /// `is_row(i)` those that are equations here (in one process all of
    /// them; on a rank of a decomposed domain its own particles', numbered
    /// first, the ghosts' unknowns being columns numbered after them);
    /// `in_laplacian(j)` the particles that count in a Laplacian sum (the
    /// unknowns and the Dirichlet surface particles), `rhs_of(i)` gives the
    /// right-hand side of the scaled equation and `guess(i)` the warm start.
    /// With [`Ppe::surface_ghosts`], `ghost_term(i)` is the weight the
    /// ghosts add to row i's diagonal (the table's coefficient, 0 far from
    /// a surface); without, it is not called. `face_of(i)` is particle i's
    /// [`WallFace`], if it is on one.
    #[allow(clippy::too_many_arguments)]
    pub fn assemble_rows<const D: usize>(
        &mut self,
        pos: &[Vector<D>],
        nl: &NeighbourList,
        re_lap: f64,
        is_unknown: impl Fn(usize) -> bool + Sync,
        is_row: impl Fn(usize) -> bool + Sync,
        in_laplacian: impl Fn(usize) -> bool + Sync,
        rhs_of: impl Fn(usize) -> f64 + Sync,
        guess: impl Fn(usize) -> f64 + Sync,
        ghost_term: impl Fn(usize) -> f64 + Sync,
        face_of: impl Fn(usize) -> Option<WallFace<D>> + Sync,
    ) {
        let n = pos.len();
        self.unknown.clear();
        self.unknown.resize(n, NOT_UNKNOWN);
        self.particle.clear();
        let mut ghosts = Vec::new();
        for i in 0..n {
            if is_unknown(i) {
                if is_row(i) {
                    self.unknown[i] = self.particle.len() as u32;
                    self.particle.push(i as u32);
                } else {
                    ghosts.push(i as u32);
                }
            }
        }
        let m = self.particle.len();
        self.rows = m;
        for (g, &i) in ghosts.iter().enumerate() {
            self.unknown[i as usize] = (m + g) as u32;
        }
        self.particle.extend_from_slice(&ghosts);
        // Row lengths: the diagonal plus the unknown neighbours numbered
        // after the row (the upper triangle; a_ij = a_ji); the reach is the
        // largest `j - k` of a stored entry between rows.
        let unknown = &self.unknown;
        let particle = &self.particle[..m];
        let upper = self.upper;
        let (lens, reaches): (Vec<u32>, Vec<u32>) = particle
            .par_iter()
            .enumerate()
            .map_init(Vec::new, |buf, (k, &i)| {
                let (mut len, mut reach) = (1u32, 0u32);
                for &j in nl.decode(i as usize, buf) {
                    let u = unknown[j as usize];
                    if u != NOT_UNKNOWN && (!upper || u as usize > k) {
                        len += 1;
                        if u as usize > k && (u as usize) < m {
                            reach = reach.max(u - k as u32);
                        }
                    }
                }
                (len, reach)
            })
            .unzip();
        self.reach = reaches.into_iter().max().unwrap_or(0) as usize;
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
        let multigrid = self.solver == PpeSolver::Multigrid;
        // Nearest-neighbour distance per row (multigrid cell size estimate).
        let mut near = vec![0.0; m];
        // Fill rows in parallel, FILL_ROWS rows a task, the CSR arrays split
        // at those rows' bounds (a slice per row cost 32 bytes a row at the
        // step's memory peak).
        let row_start = &self.row_start;
        let tasks = m.div_ceil(FILL_ROWS);
        let mut pieces: Vec<(&mut [u32], &mut [Entry])> = Vec::with_capacity(tasks);
        {
            let mut c = self.col.as_mut_slice();
            let mut v = self.val.as_mut_slice();
            for t in 0..tasks {
                let (k0, k1) = (t * FILL_ROWS, ((t + 1) * FILL_ROWS).min(m));
                let len = (row_start[k1] - row_start[k0]) as usize;
                let (a, b) = c.split_at_mut(len);
                c = b;
                let (x, y) = v.split_at_mut(len);
                v = y;
                pieces.push((a, x));
            }
        }
        let void_n0 = self.void_n0;
        let surface_ghosts = self.surface_ghosts;
        let depth = self.face_depth;
        let fill = |k: usize,
                    cols: &mut [u32],
                    vals: &mut [Entry],
                    diag: &mut f64,
                    buf: &mut Vec<u32>|
         -> f64 {
            let i = particle[k] as usize;
            let pi = pos[i];
            let mut d = 0.0;
            let mut slot = 1;
            let mut rmin = f64::INFINITY;
            // Weight of every neighbour, dummies included, for the void term
            // (on a face, of those in front of it).
            let mut d_all = 0.0;
            let face = face_of(i);
            for &j in nl.decode(i, buf) {
                let j = j as usize;
                let dx = pos[j] - pi;
                let r = dx.norm();
                let w = weight(r, re_lap);
                if let Some(f) = &face {
                    let back = dx.dot(&f.normal) < -depth;
                    if !back {
                        d_all += w;
                    }
                    let hidden = face_of(j).is_some_and(|g| {
                        f.normal.dot(&g.normal) < 0.0 && (back || dx.dot(&g.normal) > depth)
                    });
                    if hidden {
                        continue;
                    }
                } else {
                    d_all += w;
                }
                if !in_laplacian(j) {
                    continue;
                }
                rmin = rmin.min(r);
                d += w;
                let u = unknown[j];
                if u != NOT_UNKNOWN && (!upper || u as usize > k) {
                    cols[slot] = u;
                    vals[slot] = -w as Entry;
                    slot += 1;
                }
            }
            // Unknown neighbours beyond re_lap were counted with w = 0.
            for s in slot..cols.len() {
                cols[s] = k as u32;
                vals[s] = 0.0;
            }
            let behind = face.map_or(0.0, |f| f.behind);
            if surface_ghosts {
                // Ghosts lie beyond the surface (p_v <= 0): never less than
                // the void at p = 0, which a droplet's or a filament's
                // symmetric gaps (|m| ~ 0) would otherwise lose.
                d += ghost_term(i).max(void_n0 - behind - d_all).max(0.0);
            } else if void_n0 > 0.0 {
                d += (void_n0 - behind - d_all).max(0.0);
            }
            cols[0] = k as u32;
            vals[0] = d as Entry;
            *diag = d;
            rmin
        };
        pieces
            .into_par_iter()
            .zip(self.diag.par_chunks_mut(FILL_ROWS))
            .zip(near.par_chunks_mut(FILL_ROWS))
            .enumerate()
            .for_each(|(t, (((cols, vals), diag), near))| {
                let k0 = t * FILL_ROWS;
                let base = row_start[k0] as usize;
                let mut buf = Vec::new();
                for (o, (d, r)) in diag.iter_mut().zip(near.iter_mut()).enumerate() {
                    let k = k0 + o;
                    let (s, e) = (
                        row_start[k] as usize - base,
                        row_start[k + 1] as usize - base,
                    );
                    *r = fill(k, &mut cols[s..e], &mut vals[s..e], d, &mut buf);
                }
            });
        self.rhs = particle.par_iter().map(|&i| rhs_of(i as usize)).collect();
        self.x = self
            .particle
            .par_iter()
            .map(|&i| guess(i as usize))
            .collect();
        self.dim = D;
        self.key.clear();
        if multigrid && m > 0 {
            self.key = Self::cell_keys(pos, particle, &near, self.aggregate_size);
        }
        if self.coarse.size > 0.0 {
            let h = self.coarse.size;
            self.coarse.cell = self
                .particle
                .par_iter()
                .map(|&i| {
                    let p = &pos[i as usize];
                    let c: Vec<i64> = (0..D).map(|a| (p[a] / h).floor() as i64).collect();
                    coarse_cell(&c)
                })
                .collect();
        }
        self.block = if multigrid && !ghosts.is_empty() {
            self.owned_block()
        } else {
            Default::default()
        };
    }

    /// The rows' entries in their own columns (the ghosts' dropped, their
    /// slots kept as explicit zeros on the diagonal so row lengths stay).
    fn owned_block(&self) -> (Vec<u32>, Vec<u32>, Vec<Entry>) {
        let m = self.rows as u32;
        let col: Vec<u32> = self
            .row_start
            .par_windows(2)
            .enumerate()
            .flat_map_iter(|(k, w)| {
                self.col[w[0] as usize..w[1] as usize]
                    .iter()
                    .map(move |&c| if c < m { c } else { k as u32 })
            })
            .collect();
        let val: Vec<Entry> = self
            .col
            .par_iter()
            .zip(&self.val)
            .map(|(&c, &v)| if c < m { v } else { 0.0 })
            .collect();
        (self.row_start.clone(), col, val)
    }

    /// Gathers and factors the coarse operator P^T A P (collective), or
    /// keeps the last one: it is rebuilt every [`COARSE_REBUILD`] solves,
    /// or sooner when some row's cell is new (particles move a fraction
    /// of a cell a step, so an older operator still preconditions well).
    fn coarse_setup<R: Ranks + ?Sized>(&mut self, ranks: &R) {
        let c = &mut self.coarse;
        let index = |ids: &[u64], id: u64| ids.binary_search(&id).ok();
        let missing = (0..self.rows).any(|k| index(&c.ids, c.cell[k]).is_none());
        let mut due = [f64::from(u8::from(
            missing || c.age >= COARSE_REBUILD || c.chol.is_none(),
        ))];
        ranks.sum(&mut due);
        if due[0] == 0.0 {
            c.age += 1;
            let ids = &c.ids;
            c.of_row = (0..self.rows)
                .map(|k| index(ids, c.cell[k]).expect("checked") as u32)
                .collect();
            return;
        }
        // Local cells, then each row's sums per neighbouring cell.
        let mut local = c.cell.clone();
        local.sort_unstable();
        local.dedup();
        let at: Vec<u32> = c
            .cell
            .par_iter()
            .map(|&id| local.binary_search(&id).expect("a local cell") as u32)
            .collect();
        let mut acc: Vec<Vec<(u32, f64)>> = vec![Vec::new(); local.len()];
        let mut add = |ci: u32, cj: u32, v: f64| {
            let row = &mut acc[ci as usize];
            match row.iter_mut().find(|(c, _)| *c == cj) {
                Some((_, s)) => *s += v,
                None => row.push((cj, v)),
            }
        };
        for k in 0..self.rows {
            for e in self.row_start[k] as usize..self.row_start[k + 1] as usize {
                let (u, v) = (self.col[e] as usize, f64::from(self.val[e]));
                add(at[k], at[u], v);
                // The stored upper triangle: a_ku stands for a_uk too.
                if self.upper && u > k && u < self.rows {
                    add(at[u], at[k], v);
                }
            }
        }
        let mut mine = Vec::new();
        for (i, row) in acc.iter().enumerate() {
            for &(j, v) in row {
                mine.extend_from_slice(&local[i].to_le_bytes());
                mine.extend_from_slice(&local[j as usize].to_le_bytes());
                mine.extend_from_slice(&v.to_le_bytes());
            }
        }
        let all = ranks.all_gather(mine);
        let word = |b: &[u8], at: usize| u64::from_le_bytes(b[at..at + 8].try_into().expect("8"));
        let mut ids: Vec<u64> = all
            .iter()
            .flat_map(|b| b.chunks_exact(24).map(|t| word(t, 0)))
            .collect();
        ids.sort_unstable();
        ids.dedup();
        let mut t = crate::sparse::Triplets::new(ids.len());
        for b in &all {
            for e in b.chunks_exact(24) {
                let v = f64::from_le_bytes(e[16..24].try_into().expect("8"));
                let (i, j) = (index(&ids, word(e, 0)), index(&ids, word(e, 8)));
                t.add(i.expect("gathered"), j.expect("gathered"), v);
            }
        }
        let a = crate::sparse::Csr::from_triplets(&t);
        c.chol = crate::sparse::Cholesky::factor(&a).ok();
        c.of_row = (0..self.rows)
            .map(|k| index(&ids, c.cell[k]).expect("gathered") as u32)
            .collect();
        c.ids = ids;
        c.age = 0;
    }

    /// z += P A_c^-1 P^T r (collective).
    fn coarse_correct<R: Ranks + ?Sized>(&mut self, ranks: &R) {
        let Some(ch) = &mut self.coarse.chol else {
            return;
        };
        let mut rc = vec![0.0; ch.n()];
        for (k, &c) in self.coarse.of_row.iter().enumerate() {
            rc[c as usize] += self.r[k];
        }
        ranks.sum(&mut rc);
        ch.solve_in_place(&mut rc);
        for (k, &c) in self.coarse.of_row.iter().enumerate() {
            self.z[k] += rc[c as usize];
        }
    }

    /// Morton keys of the unknowns' cells on a grid of edge `size`, or of
    /// twice the mean finite nearest-neighbour distance `near` if `size` is 0.
    fn cell_keys<const D: usize>(
        pos: &[Vector<D>],
        particle: &[u32],
        near: &[f64],
        size: f64,
    ) -> Vec<u64> {
        let h = if size > 0.0 {
            size
        } else {
            let fin = |k: usize| near[k].is_finite() && near[k] > 0.0;
            let count = reduce::sum(near.len(), |k| if fin(k) { 1.0 } else { 0.0 });
            let mean = reduce::sum(near.len(), |k| if fin(k) { near[k] } else { 0.0 }) / count;
            if mean.is_finite() && mean > 0.0 {
                2.0 * mean
            } else {
                1.0
            }
        };
        let mut lo = [0.0f64; D];
        for (a, l) in lo.iter_mut().enumerate() {
            // Minima are exact: any reduction order gives the same value.
            *l = particle
                .par_iter()
                .map(|&i| pos[i as usize][a])
                .reduce(|| f64::INFINITY, f64::min);
        }
        particle
            .par_iter()
            .map(|&i| {
                let p = &pos[i as usize];
                let mut cell = [0u64; D];
                for a in 0..D {
                    let c = ((p[a] - lo[a]) / h).floor();
                    cell[a] = if c > 0.0 {
                        (c as u64).min(multigrid::MAX_CELL)
                    } else {
                        0
                    };
                }
                multigrid::morton(&cell)
            })
            .collect()
    }

    /// `q = A p` and returns `p . q` (per-chunk partial sums added in
    /// order, so the result does not depend on the thread count).
    fn matvec_dot(
        row_start: &[u32],
        col: &[u32],
        val: &[Entry],
        upper: Option<usize>,
        p: &[f64],
        q: &mut [f64],
    ) -> f64 {
        let a = CsrRef {
            row_start,
            col,
            val,
            upper,
        };
        if upper.is_some() {
            multigrid::matvec(a, p, q);
            return reduce::dot(&p[..q.len()], q);
        }
        // Fused with the dot product, chunk by chunk.
        let parts: Vec<f64> = q
            .par_chunks_mut(CHUNK)
            .enumerate()
            .map(|(c, qc)| {
                let mut s = 0.0;
                for (o, qk) in qc.iter_mut().enumerate() {
                    let k = c * CHUNK + o;
                    let y = multigrid::row_product(a, k, p);
                    *qk = y;
                    s += p[k] * y;
                }
                s
            })
            .collect();
        parts.iter().sum()
    }

    /// `y = A x` with the assembled matrix; returns `x . y`.
    pub fn product(&self, x: &[f64], y: &mut [f64]) -> f64 {
        Self::matvec_dot(
            &self.row_start,
            &self.col,
            &self.val,
            self.upper_reach(),
            x,
            y,
        )
    }

    /// The stored form for [`CsrRef::upper`].
    fn upper_reach(&self) -> Option<usize> {
        self.upper.then_some(self.reach)
    }

    /// Solves the assembled system to `|r| <= tol |b|` (at most `max_iter`
    /// iterations), warm-started from `x`.
    pub fn solve(&mut self, tol: f64, max_iter: usize) -> SolveReport {
        self.solve_on(tol, max_iter, &OneRank)
    }

    /// [`Ppe::solve`] over the ranks of a decomposed domain: ghost entries
    /// are refreshed before each product, every dot product is summed over
    /// the ranks, and the ghosts of `x` hold their owners' solution at the
    /// end.
    pub fn solve_on<R: Ranks + ?Sized>(
        &mut self,
        tol: f64,
        max_iter: usize,
        ranks: &R,
    ) -> SolveReport {
        let done = SolveReport {
            iterations: 0,
            relative_residual: 0.0,
            converged: true,
        };
        let m = self.rows;
        let mut g = [m as f64, reduce::dot(&self.rhs, &self.rhs)];
        ranks.sum(&mut g);
        if g[0] == 0.0 {
            return done;
        }
        let bnorm = g[1].sqrt();
        if bnorm == 0.0 {
            self.x.iter_mut().for_each(|x| *x = 0.0);
            return done;
        }
        let goal = Goal {
            tol,
            max_iter,
            bnorm,
        };
        let rep = match self.solver {
            PpeSolver::Jacobi => self.solve_jacobi(goal, ranks),
            PpeSolver::Multigrid => self.solve_multigrid(goal, ranks),
        };
        ranks.ghosts(&self.unknown, &mut self.x);
        self.release();
        rep
    }

    /// Sizes the CG's vectors (taken only after the multigrid setup, so
    /// that they are not held through its Galerkin products).
    fn work_vectors(&mut self) {
        let m = self.rows;
        for v in [&mut self.r, &mut self.z, &mut self.q] {
            v.resize(m, 0.0);
        }
        self.p.resize(self.x.len(), 0.0);
    }

    /// Frees what only the solve needs, where it is large (blocks of their
    /// own mapping, [`crate::memory::LARGE_BLOCK`]): the CG's vectors and
    /// the multigrid hierarchy, rebuilt by the next solve anyway. Held until
    /// then they sat next to the next step's new matrix at its assembly,
    /// the step's memory peak (83 MB at 1e6 particles in 3D). Small ones
    /// stay: taking them again cost the 2D scene of 1e5 particles 5 % a step.
    fn release(&mut self) {
        for v in [&mut self.r, &mut self.z, &mut self.q, &mut self.p] {
            crate::memory::release_large(v);
        }
        self.mg.release_large();
    }

    /// `q = A x` for the current `x` (its ghosts refreshed first).
    fn residual_product<R: Ranks + ?Sized>(&mut self, ranks: &R) {
        ranks.ghosts(&self.unknown, &mut self.x);
        Self::matvec_dot(
            &self.row_start,
            &self.col,
            &self.val,
            self.upper_reach(),
            &self.x,
            &mut self.q,
        );
    }

    /// `q = A p` (ghosts of p refreshed first) and the global `p . q`.
    fn direction_product<R: Ranks + ?Sized>(&mut self, ranks: &R) -> f64 {
        ranks.ghosts(&self.unknown, &mut self.p);
        let mut pq = [Self::matvec_dot(
            &self.row_start,
            &self.col,
            &self.val,
            self.upper_reach(),
            &self.p,
            &mut self.q,
        )];
        ranks.sum(&mut pq);
        pq[0]
    }

    /// `p = z + beta p` over the rows.
    fn next_direction(&mut self, beta: f64) {
        let m = self.rows;
        self.p[..m]
            .par_chunks_mut(CHUNK)
            .zip(self.z.par_chunks(CHUNK))
            .for_each(|(p, z)| {
                for (pk, zk) in p.iter_mut().zip(z) {
                    *pk = zk + beta * *pk;
                }
            });
    }

    /// Jacobi-preconditioned CG.
    fn solve_jacobi<R: Ranks + ?Sized>(&mut self, goal: Goal, ranks: &R) -> SolveReport {
        let m = self.rows;
        self.work_vectors();
        self.residual_product(ranks);
        // r = b - A x, z = D^-1 r, p = z.
        let mut s: [f64; 2] = chunked2(
            self.p[..m]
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
        )
        .into();
        ranks.sum(&mut s);
        let [mut rz, rr0] = s;
        let mut rnorm = rr0.sqrt();
        let mut it = 0;
        while goal.going(rnorm, it) {
            let pq = self.direction_product(ranks);
            let alpha = rz / pq;
            // x += alpha p, r -= alpha q, z = D^-1 r; r.z and r.r.
            let mut s: [f64; 2] = chunked2(
                self.x[..m]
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
            )
            .into();
            ranks.sum(&mut s);
            let [rz_new, rr] = s;
            let beta = rz_new / rz;
            rz = rz_new;
            self.next_direction(beta);
            rnorm = rr.sqrt();
            it += 1;
        }
        goal.report(rnorm, it)
    }

    /// CG preconditioned by one multigrid cycle per iteration (flexible CG
    /// when the cycle is a K-cycle). With ghosts, each rank's cycle works
    /// on its own block (block Jacobi across ranks).
    fn solve_multigrid<R: Ranks + ?Sized>(&mut self, goal: Goal, ranks: &R) -> SolveReport {
        let m = self.rows;
        if self.key.len() != m {
            // Assembled without keys (multigrid switched on after assembly).
            self.key = (0..m as u64).collect();
        }
        let upper = self.upper_reach();
        let a = own_block(&self.row_start, &self.col, &self.val, &self.block, upper);
        self.mg.setup(a, &self.diag, &mut self.key, self.dim.max(1));
        let two_level = self.coarse.size > 0.0 && ranks.size() > 1;
        if two_level {
            self.coarse_setup(ranks);
        }
        self.work_vectors();
        self.residual_product(ranks);
        // r = b - A x.
        let rhs = &self.rhs;
        let q = &self.q;
        self.r
            .par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, rc)| {
                for (o, rk) in rc.iter_mut().enumerate() {
                    let k = c * CHUNK + o;
                    *rk = rhs[k] - q[k];
                }
            });
        let mut rr = [reduce::dot(&self.r, &self.r)];
        ranks.sum(&mut rr);
        let mut rnorm = rr[0].sqrt();
        let mut rz = 0.0;
        let mut alpha = 0.0;
        let mut it = 0;
        // Flexible CG (Notay's K-cycle is not a fixed linear operator):
        // beta = -alpha z.q_old / r.z_old, using r_new = r_old - alpha q_old:
        // z.r_old = z.r + alpha z.q_old.
        let flexible = self.mg.kcycle;
        while goal.going(rnorm, it) {
            let a = own_block(&self.row_start, &self.col, &self.val, &self.block, upper);
            self.mg.apply(a, &self.r, &mut self.z);
            if two_level {
                self.coarse_correct(ranks);
            }
            let (r, z, q) = (&self.r, &self.z, &self.q);
            let mut s: [f64; 2] = if flexible && it > 0 {
                reduce::sum2(m, |k| (r[k] * z[k], z[k] * q[k])).into()
            } else {
                [reduce::dot(r, z), 0.0]
            };
            ranks.sum(&mut s);
            let [rz_new, zq] = s;
            let beta = if it == 0 {
                0.0
            } else if flexible {
                -alpha * zq / rz
            } else {
                rz_new / rz
            };
            rz = rz_new;
            self.next_direction(beta);
            let pq = self.direction_product(ranks);
            alpha = rz / pq;
            // x += alpha p, r -= alpha q; rr.
            let mut s: [f64; 2] = chunked2(
                self.x[..m]
                    .par_chunks_mut(CHUNK)
                    .zip(self.r.par_chunks_mut(CHUNK))
                    .zip(self.z.par_chunks_mut(CHUNK)),
                &self.p,
                &self.q,
                &self.diag,
                |(x, r, _), p, q, _| {
                    *x += alpha * p;
                    *r -= alpha * q;
                },
            )
            .into();
            ranks.sum(&mut s);
            rnorm = s[1].sqrt();
            it += 1;
        }
        goal.report(rnorm, it)
    }

    /// Bytes held by the system.
    pub fn bytes(&self) -> usize {
        4 * (self.particle.capacity()
            + self.unknown.capacity()
            + self.row_start.capacity()
            + self.col.capacity()
            + self.block.0.capacity()
            + self.block.1.capacity())
            + std::mem::size_of::<Entry>() * (self.val.capacity() + self.block.2.capacity())
            + 8 * (self.diag.capacity() + self.rhs.capacity() + self.x.capacity())
            + 8 * (self.r.capacity() + self.z.capacity() + self.p.capacity() + self.q.capacity())
            + 8 * self.key.capacity()
            + self.mg.bytes()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The void term fills a surface row's diagonal up to the lattice n0
    /// (missing neighbours at p = 0) and leaves full rows alone. With
    /// ghosts a flat surface row gets the table's coefficient, more than
    /// the void would add, and a lone particle (no neighbours, |m| = 0)
    /// still the void's n0: a zero row made the CG divide by zero when a
    /// droplet flew off a bore.
    #[test]
    fn void_and_ghost_terms_fill_incomplete_rows() {
        use crate::kernel::LatticeConstants;
        use crate::neighbours::Grid;
        let (l0, m) = (1.0, 15);
        let re = 4.0;
        let mut pos: Vec<Vector<2>> = (0..m * m)
            .map(|k| Vector::<2>::new((k % m) as f64, (k / m) as f64) * l0)
            .collect();
        let lone = pos.len();
        pos.push(Vector::<2>::new(7.0, 30.0));
        let mut g = Grid::new(Vector::<2>::repeat(-1.0), Vector::<2>::new(16.0, 32.0), re);
        g.build(&pos).unwrap();
        let mut nl = NeighbourList::default();
        nl.build(&g, &pos, re);
        let lat = LatticeConstants::new(2, l0, 2.1, re);
        let n0 = lat.n0_lap;
        let table = crate::surface::GhostTable::new(2, l0, 2.1, re, lat.n0);
        let centre = m / 2 + (m / 2) * m;
        let top = m / 2 + (m - 1) * m;
        let diag_of = |void: bool, ghost: bool, i: usize| {
            let mut ppe = Ppe {
                void_n0: if void { n0 } else { 0.0 },
                surface_ghosts: ghost,
                ..Ppe::default()
            };
            ppe.solver = PpeSolver::Jacobi;
            ppe.assemble_rows(
                &pos,
                &nl,
                re,
                |_| true,
                |_| true,
                |_| true,
                |_| 1.0,
                |_| 0.0,
                |i| {
                    let m = crate::surface::missing_moment(i, &pos, &nl, re);
                    table.coefficients(m.norm()).laplacian
                },
                |_| None,
            );
            ppe.diag[ppe.unknown[i] as usize]
        };
        let tol = 1e-12 * n0;
        assert!((diag_of(false, false, centre) - n0).abs() < tol);
        assert!((diag_of(true, false, centre) - n0).abs() < tol);
        assert!(
            diag_of(false, false, top) < 0.7 * n0,
            "a top row misses its upper half"
        );
        assert!((diag_of(true, false, top) - n0).abs() < tol);
        // Ghosts: the top row's present weight plus the table's term.
        let (mut present, mut moment) = (0.0, Vector::<2>::zeros());
        nl.for_each(top, |j| {
            let d = pos[j] - pos[top];
            present += weight(d.norm(), re);
            moment -= d * weight(d.norm(), re);
        });
        let ghost = table.coefficients(moment.norm()).laplacian;
        assert!(ghost > n0 - present, "{ghost} vs {}", n0 - present);
        assert!((diag_of(true, true, top) - present - ghost).abs() < tol);
        assert!((diag_of(true, true, centre) - n0).abs() < tol);
        assert_eq!(diag_of(true, true, lone), n0);
    }

    /// One-sided wall faces ([`WallFace`]): a plate three rows thick (rows
    /// 0-2 of a unit lattice, the middle row dummies out of the
    /// Laplacian) with fluid below and air above, radius 4. With faces,
    /// the bottom row's PPE row has no entry in the top row and the
    /// diagonal of a wall row of a thick wall (dummy rows filling the
    /// radius above it); without, its diagonal carries the top row's
    /// weight and the void above. The matrix stays symmetric. The sums
    /// are the same terms in another order: tolerance 1e-12 relative.
    #[test]
    fn one_sided_faces_keep_a_thin_plate_s_faces_apart() {
        let (re, nx) = (4.0, 21i64);
        let n0: f64 = {
            let mut s = 0.0;
            crate::kernel::for_each_offset(2, 5, |k| {
                s += weight(((k[0] * k[0] + k[1] * k[1]) as f64).sqrt(), re)
            });
            s
        };
        // (the system, each particle's lattice row, the bottom row's centre)
        let build = |top: i64, faces: bool| {
            let mut pos = Vec::new();
            let mut row = Vec::new();
            for iy in -6..=top {
                for ix in 0..nx {
                    pos.push(Vector::<2>::new(ix as f64, iy as f64));
                    row.push(iy);
                }
            }
            let mut g = Grid::new(
                Vector::<2>::new(-1.0, -7.0),
                Vector::<2>::new(nx as f64, top as f64 + 1.0),
                re,
            );
            g.build(&pos).unwrap();
            let mut nl = NeighbourList::default();
            nl.build(&g, &pos, re);
            let dummy = |i: usize| row[i] > 0 && (row[i] < top || top > 2);
            let face = |i: usize| {
                let n = match row[i] {
                    0 => -1.0,
                    r if r == top && !dummy(i) => 1.0,
                    _ => return None,
                };
                let normal = Vector::<2>::new(0.0, n);
                let behind = crate::kernel::weight_behind(2, 1.0, re, normal.as_slice(), 0.5);
                faces.then_some(WallFace { normal, behind })
            };
            let mut ppe = Ppe {
                void_n0: n0,
                face_depth: 0.5,
                ..Ppe::default()
            };
            ppe.assemble_rows(
                &pos,
                &nl,
                re,
                |i| !dummy(i),
                |_| true,
                |i| !dummy(i),
                |_| 1.0,
                |_| 0.0,
                |_| 0.0,
                face,
            );
            let centre = (6 * nx + nx / 2) as usize;
            (ppe, row, centre)
        };
        let diag = |(ppe, _, c): &(Ppe, Vec<i64>, usize)| ppe.diag[ppe.unknown[*c] as usize];
        let thick = build(6, false);
        let thin_faces = build(2, true);
        let thin = build(2, false);
        let d0 = diag(&thick);
        assert!(
            (diag(&thin_faces) - d0).abs() < 1e-12 * d0,
            "{} vs {d0}",
            diag(&thin_faces)
        );
        assert!(diag(&thin) > 1.05 * d0, "{} vs {d0}", diag(&thin));
        let (ppe, row, c) = &thin_faces;
        let k = ppe.unknown[*c] as usize;
        let (a, b) = (ppe.row_start[k] as usize, ppe.row_start[k + 1] as usize);
        let sees_top = (a..b)
            .filter(|&s| ppe.val[s] != 0.0)
            .any(|s| row[ppe.particle[ppe.col[s] as usize] as usize] == 2);
        assert!(!sees_top, "the bottom row sees the top row");
        let mut entries = std::collections::HashMap::new();
        for k in 0..ppe.rows {
            for s in ppe.row_start[k] as usize..ppe.row_start[k + 1] as usize {
                if ppe.val[s] != 0.0 && ppe.col[s] as usize != k {
                    entries.insert((k, ppe.col[s] as usize), ppe.val[s]);
                }
            }
        }
        for (&(k, l), v) in &entries {
            assert_eq!(
                entries.get(&(l, k)),
                Some(v),
                "a_{k}{l} without its transpose"
            );
        }
    }

    use crate::neighbours::Grid;

    /// Particles on an `n x n` lattice of unit spacing, jittered by up to
    /// `jitter`, with the outer row on each side Dirichlet; radius 4 as in 2D.
    fn lattice_ppe(n: usize, jitter: f64, solver: PpeSolver) -> Ppe {
        lattice_ppe_stored(n, jitter, solver, false)
    }

    /// [`lattice_ppe`], the upper triangle stored if `upper`.
    fn lattice_ppe_stored(n: usize, jitter: f64, solver: PpeSolver, upper: bool) -> Ppe {
        let mut seed = 12345u64;
        let mut rnd = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut pos = Vec::with_capacity(n * n);
        for iy in 0..n {
            for ix in 0..n {
                let (dx, dy) = (jitter * rnd(), jitter * rnd());
                pos.push(Vector::<2>::new(ix as f64 + dx, iy as f64 + dy));
            }
        }
        let re = 4.0;
        let mut g = Grid::new(
            Vector::<2>::new(-1.0, -1.0),
            Vector::<2>::new(n as f64, n as f64),
            re,
        );
        g.build(&pos).unwrap();
        let mut nl = NeighbourList::default();
        nl.build(&g, &pos, re);
        let boundary = |i: usize| {
            let (ix, iy) = (i % n, i / n);
            ix == 0 || iy == 0 || ix == n - 1 || iy == n - 1
        };
        let mut ppe = Ppe {
            solver,
            upper,
            ..Ppe::default()
        };
        ppe.assemble_rows(
            &pos,
            &nl,
            re,
            |i| !boundary(i),
            |_| true,
            |_| true,
            |i| 1.0 + ((i % n) as f64 * 0.3).sin(),
            |_| 0.0,
            |_| 0.0,
            |_| None,
        );
        ppe
    }

    fn relative_difference(a: &[f64], b: &[f64]) -> f64 {
        let num = reduce::sum(a.len(), |k| (a[k] - b[k]).powi(2)).sqrt();
        num / reduce::dot(b, b).sqrt()
    }

    #[test]
    fn multigrid_matches_jacobi_and_scales_on_a_2d_lattice() {
        let mut its = Vec::new();
        for n in [50, 100] {
            let mut j = lattice_ppe(n, 0.2, PpeSolver::Jacobi);
            let mut g = lattice_ppe(n, 0.2, PpeSolver::Multigrid);
            let rj = j.solve(1e-12, 20_000);
            let rg = g.solve(1e-12, 1000);
            assert!(rj.converged && rg.converged, "{rj:?} {rg:?}");
            assert!(g.mg.levels() >= 3, "{:?}", g.mg.sizes());
            let d = relative_difference(&g.x, &j.x);
            assert!(d < 1e-8, "relative difference {d:e}");
            its.push(rg.iterations);
        }
        println!("multigrid iterations at 48^2 and 98^2 unknowns: {its:?}");
        // 4x the unknowns: the iteration count grows by less than 1.5x.
        assert!((its[1] as f64) < 1.5 * its[0] as f64, "iterations {its:?}");
    }

    #[test]
    fn multigrid_result_does_not_depend_on_the_thread_count() {
        for upper in [false, true] {
            let run = |k: usize| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(k)
                    .build()
                    .unwrap()
                    .install(|| {
                        let mut g = lattice_ppe_stored(110, 0.3, PpeSolver::Multigrid, upper);
                        let rep = g.solve(1e-10, 1000);
                        (rep, g.x)
                    })
            };
            let (r1, x1) = run(1);
            let (r2, x2) = run(2);
            assert!(r1.converged, "{r1:?}");
            assert_eq!(r1, r2);
            assert!(x1.iter().zip(&x2).all(|(a, b)| a.to_bits() == b.to_bits()));
        }
    }

    /// The upper triangle holds the diagonal and half the off-diagonal
    /// entries, and both solvers reach the full matrix's solution on it.
    #[test]
    fn upper_triangle_ppe_solves_as_the_full_one() {
        for solver in [PpeSolver::Jacobi, PpeSolver::Multigrid] {
            let mut full = lattice_ppe_stored(120, 0.3, solver, false);
            let mut up = lattice_ppe_stored(120, 0.3, solver, true);
            let m = full.rows;
            assert_eq!(up.val.len(), (full.val.len() + m) / 2);
            assert!(up.reach > 0 && up.reach < m);
            let (rf, ru) = (full.solve(1e-11, 20_000), up.solve(1e-11, 20_000));
            assert!(rf.converged && ru.converged, "{rf:?} {ru:?}");
            let d = relative_difference(&up.x, &full.x);
            assert!(d < 1e-8, "{solver:?}: relative difference {d:e}");
            // The same iterations give the same residuals, up to rounding.
            assert!(ru.iterations.abs_diff(rf.iterations) <= 1, "{rf:?} {ru:?}");
        }
    }

    /// Prints Jacobi against multigrid on the benchmark's 2D scene
    /// (`MG_N` particles, `MG_DIM` 2 or 3) after a few steps.
    #[test]
    #[ignore]
    fn compare_solvers_on_bench_scene() {
        let env = |k: &str, d: f64| {
            std::env::var(k)
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(d)
        };
        let n = env("MG_N", 1e4) as usize;
        if env("MG_DIM", 2.0) as usize == 2 {
            compare::<2>(n);
        } else {
            compare::<3>(n);
        }
    }

    fn compare<const D: usize>(n: usize) {
        use std::time::Instant;
        let case = crate::bench::scene_case(D, n);
        let mut sim =
            crate::state::Simulation::<D>::from_case(&case, std::path::Path::new("<t>")).unwrap();
        sim.fluid_mut().ppe.solver = PpeSolver::Multigrid;
        for _ in 0..4 {
            sim.advance().unwrap();
        }
        let mut g = sim.fluid().ppe.clone();
        g.x.iter_mut().for_each(|x| *x = 0.0);
        let mut j = g.clone();
        j.solver = PpeSolver::Jacobi;
        let t = Instant::now();
        let rj = j.solve(1e-7, 5000);
        println!(
            "jacobi from 0: {rj:?} {:.4} s, m = {}",
            t.elapsed().as_secs_f64(),
            j.rhs.len()
        );
        // The hierarchy's setup alone (a solve stopped before its first
        // iteration), then whole solves at two tolerances, medians of 5.
        let median = |tol: f64, max_iter: usize| {
            let mut ts: Vec<f64> = (0..5)
                .map(|_| {
                    let mut h = g.clone();
                    let t = Instant::now();
                    h.solve(tol, max_iter);
                    t.elapsed().as_secs_f64()
                })
                .collect();
            ts.sort_by(f64::total_cmp);
            ts[2]
        };
        println!(
            "multigrid setup {:.4} s, solve 1e-7 {:.4} s, solve 1e-4 {:.4} s",
            median(1e-7, 0),
            median(1e-7, 5000),
            median(1e-4, 5000)
        );
        let t = Instant::now();
        let rg = g.solve(1e-7, 5000);
        println!(
            "multigrid from 0: {rg:?} {:.4} s, sizes {:?}, fine nonzeros {}, coarse {:?}",
            t.elapsed().as_secs_f64(),
            g.mg.sizes(),
            g.val.len(),
            g.mg.nonzeros()
        );
        println!(
            "relative difference {:.3e}",
            relative_difference(&g.x, &j.x)
        );
    }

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
        // Jacobi; multigrid as one exact coarse solve and with a forced
        // hierarchy of several levels, K-cycle and V-cycle.
        for (solver, coarsest, kcycle) in [
            (PpeSolver::Jacobi, 300, true),
            (PpeSolver::Multigrid, 300, true),
            (PpeSolver::Multigrid, 4, true),
            (PpeSolver::Multigrid, 4, false),
        ] {
            let mut ppe = Ppe {
                solver,
                ..Ppe::default()
            };
            ppe.mg.coarsest = coarsest;
            ppe.mg.kcycle = kcycle;
            // With only nearest neighbours and W = w1: w1 (2 p_i - p_{i-1} - p_{i+1}) = 1.
            ppe.assemble_rows(
                &pos,
                &nl,
                1.5,
                |i| i > 0 && i < n - 1,
                |_| true,
                |_| true,
                |_| 1.0,
                |_| 0.0,
                |_| 0.0,
                |_| None,
            );
            let rep = ppe.solve(1e-12, 1000);
            assert!(rep.converged, "{rep:?}");
            let w1 = weight(1.0, 1.5);
            // The stored entries are w1 rounded to an Entry (2 w1 and -w1
            // round alike), so the stored system's exact solution is
            // p_i = i (N - i) / (2 w1') with N = n - 1: the CG must reach it
            // to 1e-8, and it lies within the rounding (6e-8) of the f64 one.
            let w1s = f64::from(w1 as Entry);
            for k in 0..ppe.particle.len() {
                let i = ppe.particle[k] as f64;
                let exact = i * ((n - 1) as f64 - i) / (2.0 * w1s);
                assert!(
                    (ppe.x[k] - exact).abs() < 1e-8 * exact,
                    "{} vs {exact}",
                    ppe.x[k]
                );
                let exact64 = i * ((n - 1) as f64 - i) / (2.0 * w1);
                assert!((ppe.x[k] - exact64).abs() < 1e-7 * exact64);
            }
        }
    }
}
