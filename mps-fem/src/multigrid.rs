//! Aggregation-based algebraic multigrid preconditioner for the conjugate
//! gradient on the pressure Poisson equation (Eq. 8).
//!
//! Aggregates are geometric: each unknown carries the Morton key of its cell
//! on a grid of about two particle spacings, and every coarser level merges
//! the 2^D cells of the next-coarser grid (the key shifted right by D bits).
//! Prolongation is piecewise constant, coarse operators are Galerkin
//! products `A_c = P^T A P` (still symmetric M-matrices), the smoother is
//! damped Jacobi with the same sweeps before and after the coarse
//! correction, and the coarsest level is solved by dense Cholesky. Plain
//! aggregation underestimates smooth errors, so the coarse correction is
//! either over-weighted (a symmetric V-cycle, a fixed SPD preconditioner)
//! or, by default, computed by two flexible-CG steps on each coarse level
//! (Notay's K-cycle: iteration counts independent of the number of levels,
//! but nonlinear, so the outer CG must be flexible). Everything is parallel over fixed row chunks with ordered sums,
//! so the result does not depend on the thread count.

use crate::reduce;
use rayon::prelude::*;
use std::sync::Mutex;

/// Rows per parallel task.
const CHUNK: usize = 4096;
/// Coarse rows per parallel task in the Galerkin product.
const GALERKIN_CHUNK: usize = 512;
/// Chunks of coarse rows built at once (see [`chunk_rows`]).
const GALERKIN_BATCH: usize = 32;
/// Bits per axis in a Morton key.
const KEY_BITS: u32 = 21;

/// A stored matrix entry. Single precision halves the bytes of the PPE
/// matrix and of its coarse levels, which bound the solve's memory traffic
/// and the 3D scene's bytes per particle; every product, residual and dot
/// product still adds in f64, and the Galerkin sums are taken in f64 before
/// they are rounded. The relative rounding (6e-8) is far below the PPE's
/// tolerance, and a_ij = a_ji still holds bit for bit (both are -w(|r_ij|)).
pub type Entry = f32;

/// Bytes of one stored entry: its column (u32) and its value.
pub const ENTRY_BYTES: usize = 4 + std::mem::size_of::<Entry>();

/// A borrowed CSR matrix.
#[derive(Clone, Copy, Debug)]
pub struct CsrRef<'a> {
    pub row_start: &'a [u32],
    pub col: &'a [u32],
    pub val: &'a [Entry],
    /// `Some(reach)`: a symmetric matrix stored as its upper triangle, row
    /// k holding its diagonal first, then columns j > k (or zero entries
    /// in column k), each a_kj standing for a_jk too, and
    /// columns past the last row (ghosts) standing for themselves only;
    /// `reach` is the largest stored `j - k` between rows. `None`: every
    /// entry stored.
    pub upper: Option<usize>,
}

impl CsrRef<'_> {
    fn rows(&self) -> usize {
        self.row_start.len().saturating_sub(1)
    }
}

/// Morton key of an integer cell (at most 3 axes of [`KEY_BITS`] bits).
pub fn morton(cell: &[u64]) -> u64 {
    let d = cell.len() as u32;
    let mut key = 0u64;
    for b in 0..KEY_BITS {
        for (a, &c) in cell.iter().enumerate() {
            key |= ((c >> b) & 1) << (b * d + a as u32);
        }
    }
    key
}

/// The largest cell coordinate a Morton key holds.
pub const MAX_CELL: u64 = (1 << KEY_BITS) - 1;

#[derive(Clone, Debug, Default)]
struct Level {
    /// This level's operator (empty on level 0: the caller's matrix is used).
    row_start: Vec<u32>,
    col: Vec<u32>,
    val: Vec<Entry>,
    /// Jacobi weights `omega / a_ii`.
    wdiag: Vec<f64>,
    /// Morton key of each unknown's cell.
    key: Vec<u64>,
    /// Aggregate (unknown of the next level) of each unknown.
    agg: Vec<u32>,
    /// Members of aggregate c: `mem[mem_start[c]..mem_start[c + 1]]`.
    mem_start: Vec<u32>,
    mem: Vec<u32>,
}

/// Vectors of one level's cycle: right-hand side, solution, residual.
#[derive(Clone, Debug, Default)]
struct Work {
    b: Vec<f64>,
    x: Vec<f64>,
    t: Vec<f64>,
    // K-cycle vectors.
    v1: Vec<f64>,
    r2: Vec<f64>,
    c2: Vec<f64>,
    v2: Vec<f64>,
}

/// The multigrid hierarchy, rebuilt by [`Multigrid::setup`] every solve.
#[derive(Clone, Debug)]
pub struct Multigrid {
    /// Jacobi damping of the smoother.
    pub omega: f64,
    /// Smoothing sweeps before and after the coarse correction.
    pub sweeps: usize,
    /// Weight of the coarse-grid correction without the K-cycle (1 = plain
    /// Galerkin; measured best about 1.7).
    pub over_correction: f64,
    /// K-cycle on the coarse levels (the preconditioner is then nonlinear
    /// and the outer CG must be flexible).
    pub kcycle: bool,
    /// The K-cycle takes one Krylov step only if it reduces the residual
    /// below this fraction.
    pub kcycle_tol: f64,
    /// Coarsening stops at or below this many unknowns.
    pub coarsest: usize,
    levels: Vec<Level>,
    work: Vec<Work>,
    /// Dense Cholesky factor (lower, row-major) of the coarsest operator.
    chol: Vec<f64>,
    nc: usize,
    /// Unknowns and stored entries per level of the last setup (they
    /// outlive [`Multigrid::release_large`]).
    shape: Vec<(usize, usize)>,
}

impl Default for Multigrid {
    fn default() -> Self {
        Multigrid {
            omega: 0.9,
            sweeps: 1,
            over_correction: 1.7,
            kcycle: true,
            kcycle_tol: 0.25,
            coarsest: 64,
            levels: Vec::new(),
            work: Vec::new(),
            chol: Vec::new(),
            nc: 0,
            shape: Vec::new(),
        }
    }
}

/// Row k of `A x`. Four partial sums break the chain of dependent
/// additions (the product is then bound by memory, not by the adder's
/// latency); their order is fixed, so the result is too.
#[inline(always)]
pub fn row_product(a: CsrRef<'_>, k: usize, x: &[f64]) -> f64 {
    let (s, e) = (a.row_start[k] as usize, a.row_start[k + 1] as usize);
    let (val, col) = (&a.val[s..e], &a.col[s..e]);
    let mut acc = [0.0f64; 4];
    let (vq, vr) = val.split_at(val.len() & !3);
    let (cq, cr) = col.split_at(vq.len());
    for (v, c) in vq.chunks_exact(4).zip(cq.chunks_exact(4)) {
        for l in 0..4 {
            acc[l] += f64::from(v[l]) * x[c[l] as usize];
        }
    }
    for (v, c) in vr.iter().zip(cr) {
        acc[0] += f64::from(*v) * x[*c as usize];
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3])
}

/// `t = b - A x`.
fn residual(a: CsrRef<'_>, x: &[f64], b: &[f64], t: &mut [f64]) {
    if a.upper.is_some() {
        matvec(a, x, t);
        t.par_chunks_mut(CHUNK)
            .zip(b.par_chunks(CHUNK))
            .for_each(|(tc, bc)| tc.iter_mut().zip(bc).for_each(|(t, b)| *t = b - *t));
        return;
    }
    t.par_chunks_mut(CHUNK).enumerate().for_each(|(c, tc)| {
        for (o, tk) in tc.iter_mut().enumerate() {
            let k = c * CHUNK + o;
            *tk = b[k] - row_product(a, k, x);
        }
    });
}

/// `v = A x` (its rows: `x` may be longer, ghosts after the rows).
pub fn matvec(a: CsrRef<'_>, x: &[f64], v: &mut [f64]) {
    if let Some(reach) = a.upper {
        return upper_matvec(a, reach, x, v);
    }
    v.par_chunks_mut(CHUNK).enumerate().for_each(|(c, vc)| {
        for (o, vk) in vc.iter_mut().enumerate() {
            *vk = row_product(a, c * CHUNK + o, x);
        }
    });
}

/// `v = A x` for a matrix stored as its upper triangle. Each stored a_kj
/// adds a_kj x_j to row k and a_kj x_k to row j (j > k, j a row). Rows go
/// in blocks of at least `reach + 1` rows, so row k's updates land in its
/// own block or the next: the even blocks run in parallel, each with the
/// next block's slice of `v`, then the odd ones. The blocks depend on the
/// matrix alone and every row's additions come in a fixed order, so the
/// result does not depend on the thread count.
fn upper_matvec(a: CsrRef<'_>, reach: usize, x: &[f64], v: &mut [f64]) {
    let n = v.len();
    let block = (reach + 1).max(CHUNK);
    let pass = |v: &mut [f64], first: usize, zero: bool| {
        let pair = 2 * block;
        v[first.min(n)..]
            .par_chunks_mut(pair)
            .enumerate()
            .for_each(|(c, vc)| {
                let base = first + c * pair;
                if zero {
                    vc.iter_mut().for_each(|y| *y = 0.0);
                }
                let rows = base..(base + block).min(n);
                for k in rows {
                    let (s, e) = (a.row_start[k] as usize, a.row_start[k + 1] as usize);
                    let xk = x[k];
                    // The diagonal first, then the row's other entries with
                    // their transposes, four partial sums as in row_product
                    // (one loop doing both ran faster than two loops).
                    let mut acc = [f64::from(a.val[s]) * xk, 0.0, 0.0, 0.0];
                    let (val, col) = (&a.val[s + 1..e], &a.col[s + 1..e]);
                    let mut add = |l: usize, w: Entry, j: u32| {
                        let (j, w) = (j as usize, f64::from(w));
                        acc[l] += w * x[j];
                        if j < n {
                            vc[j - base] += w * xk;
                        }
                    };
                    let (vq, vr) = val.split_at(val.len() & !3);
                    let (cq, cr) = col.split_at(vq.len());
                    for (w, j) in vq.chunks_exact(4).zip(cq.chunks_exact(4)) {
                        for l in 0..4 {
                            add(l, w[l], j[l]);
                        }
                    }
                    for (w, j) in vr.iter().zip(cr) {
                        add(1, *w, *j);
                    }
                    vc[k - base] += (acc[0] + acc[1]) + (acc[2] + acc[3]);
                }
            });
    };
    // Even blocks (zeroing their pair of blocks first), then odd ones.
    pass(v, 0, true);
    pass(v, block, false);
}

/// Groups unknowns by `key >> shift` (`order` sorted by key): aggregate ids
/// follow the key order. Returns the key of each aggregate.
fn group(lv: &mut Level, order: &[u32], shift: u32) -> Vec<u64> {
    let n = order.len();
    lv.agg.resize(n, 0);
    lv.mem_start.clear();
    let mut keys = Vec::new();
    let mut last = u64::MAX;
    for (k, &i) in order.iter().enumerate() {
        let key = lv.key[i as usize] >> shift;
        if k == 0 || key != last {
            lv.mem_start.push(k as u32);
            keys.push(key);
            last = key;
        }
        lv.agg[i as usize] = (keys.len() - 1) as u32;
    }
    lv.mem_start.push(n as u32);
    lv.mem.clear();
    lv.mem.extend_from_slice(order);
    keys
}

/// CSR pieces: row starts (or a chunk's row lengths), columns, values
/// and diagonal.
type Rows<S> = (Vec<u32>, Vec<u32>, Vec<S>, Vec<f64>);
/// A CSR matrix of stored entries.
type CsrParts = Rows<Entry>;

/// Adds `v` to column `cj` of the row begun at `start` of `cols`/`vals`
/// (`mark[cj]` its slot there, or u32::MAX).
fn accumulate(
    mark: &mut [u32],
    cols: &mut Vec<u32>,
    vals: &mut Vec<f64>,
    start: usize,
    cj: usize,
    v: f64,
) {
    if mark[cj] == u32::MAX {
        mark[cj] = (cols.len() - start) as u32;
        cols.push(cj as u32);
        vals.push(v);
    } else {
        vals[start + mark[cj] as usize] += v;
    }
}

/// Ends a row begun at `start`: clears its marks and returns its entry in
/// column `ci` (0 if none).
fn close_row(mark: &mut [u32], cols: &[u32], vals: &[f64], start: usize, ci: usize) -> f64 {
    let mut d = 0.0;
    for s in start..cols.len() {
        let cj = cols[s] as usize;
        mark[cj] = u32::MAX;
        if cj == ci {
            d = vals[s];
        }
    }
    d
}

/// Coarse rows per chunk of [`GALERKIN_CHUNK`]: `row(ci, add)` adds row
/// ci's terms by `add(cj, v)` (summed in f64 per column) and may return its
/// diagonal (else the row's entry in column ci is); `round` maps the sums.
/// The chunks are built [`GALERKIN_BATCH`] at a time and appended to the
/// CSR before the next batch starts: the chunks' pieces of the whole matrix
/// are never held next to it (26 MB at the setup's peak, 1e6 particles in
/// 3D).
fn chunk_rows<T: Send + Copy>(
    nc: usize,
    row: impl Fn(usize, &mut dyn FnMut(usize, f64)) -> Option<f64> + Sync,
    round: impl Fn(f64) -> T + Sync,
) -> Rows<T> {
    let nchunks = nc.div_ceil(GALERKIN_CHUNK);
    let mut row_start = Vec::with_capacity(nc + 1);
    row_start.push(0u32);
    let (mut col, mut val) = (Vec::new(), Vec::new());
    let mut diag = Vec::with_capacity(nc);
    let mut acc = 0u32;
    // Mark arrays (all `u32::MAX` between rows) kept for every batch, not
    // made anew by each of a batch's tasks.
    let pool = Mutex::new(Vec::new());
    for batch in (0..nchunks).step_by(GALERKIN_BATCH) {
        let parts: Vec<Rows<T>> = (batch..(batch + GALERKIN_BATCH).min(nchunks))
            .into_par_iter()
            .map_init(
                || Pooled::take(&pool, || vec![u32::MAX; nc]),
                |mark, c| {
                    let mark = &mut mark.0;
                    let rows = c * GALERKIN_CHUNK..((c + 1) * GALERKIN_CHUNK).min(nc);
                    let mut lens = Vec::with_capacity(rows.len());
                    let mut cols: Vec<u32> = Vec::new();
                    let mut vals: Vec<f64> = Vec::new();
                    let mut diag = Vec::with_capacity(rows.len());
                    for ci in rows {
                        let start = cols.len();
                        let given = row(ci, &mut |cj, v| {
                            accumulate(mark, &mut cols, &mut vals, start, cj, v)
                        });
                        let d = close_row(mark, &cols, &vals, start, ci);
                        lens.push((cols.len() - start) as u32);
                        diag.push(given.unwrap_or(d));
                    }
                    // Rounded per chunk: the f64 sums are never all held at once.
                    (lens, cols, vals.iter().map(|&v| round(v)).collect(), diag)
                },
            )
            .collect();
        for (lens, c, v, d) in parts {
            for l in lens {
                acc += l;
                row_start.push(acc);
            }
            col.extend_from_slice(&c);
            val.extend_from_slice(&v);
            diag.extend_from_slice(&d);
        }
    }
    (row_start, col, val, diag)
}

/// A vector lent by a pool, given back when dropped.
struct Pooled<'a, V: Default>(V, &'a Mutex<Vec<V>>);

impl<'a, V: Default> Pooled<'a, V> {
    fn take(pool: &'a Mutex<Vec<V>>, new: impl FnOnce() -> V) -> Self {
        let v = pool.lock().unwrap_or_else(|e| e.into_inner()).pop();
        Pooled(v.unwrap_or_else(new), pool)
    }
}

impl<V: Default> Drop for Pooled<'_, V> {
    fn drop(&mut self) {
        let v = std::mem::take(&mut self.0);
        self.1.lock().unwrap_or_else(|e| e.into_inner()).push(v);
    }
}

/// Rows of `P^T A P` over `a`'s stored entries, values mapped by `round`.
/// With `off_diagonal` the fine diagonal entries are left out of the rows
/// and their sum over each aggregate is the returned diagonal.
fn coarse_rows<T: Send + Copy>(
    a: CsrRef<'_>,
    lv: &Level,
    nc: usize,
    off_diagonal: bool,
    round: impl Fn(f64) -> T + Sync,
) -> Rows<T> {
    let n = a.rows();
    let row = |ci: usize, add: &mut dyn FnMut(usize, f64)| {
        let (ms, me) = (lv.mem_start[ci] as usize, lv.mem_start[ci + 1] as usize);
        let mut dsum = 0.0;
        for &i in &lv.mem[ms..me] {
            let i = i as usize;
            for q in a.row_start[i] as usize..a.row_start[i + 1] as usize {
                let j = a.col[q] as usize;
                let v = f64::from(a.val[q]);
                if off_diagonal && j == i {
                    dsum += v;
                } else if j < n {
                    add(lv.agg[j] as usize, v);
                }
            }
        }
        off_diagonal.then_some(dsum)
    };
    chunk_rows(nc, row, round)
}

/// Galerkin product `P^T A P` for piecewise-constant P: the coarse CSR
/// (every entry stored) and its diagonal.
fn galerkin(a: CsrRef<'_>, lv: &Level, nc: usize) -> CsrParts {
    if a.upper.is_none() {
        return coarse_rows(a, lv, nc, false, |v| v as Entry);
    }
    // A = D + U + U^T (U the stored strict upper triangle), so with
    // G = P^T U P: P^T A P = P^T D P + G + G^T. G(ci, cj) + G(cj, ci) is
    // the same sum both ways, so the coarse matrix is exactly symmetric.
    // G's sums are rounded to entries as the matrix's are (8 MB less
    // scratch at the setup's peak at 1e6 particles in 3D; both halves
    // round alike, so the coarse matrix stays exactly symmetric).
    let g = coarse_rows(a, lv, nc, true, |v| v as Entry);
    let (gs, gc, gv, dsum) = &g;
    // G^T by counting sort: for each column, the G rows holding it (in
    // order) and where their entries are.
    let mut ts = vec![0u32; nc + 1];
    for &c in gc {
        ts[c as usize + 1] += 1;
    }
    for k in 1..=nc {
        ts[k] += ts[k - 1];
    }
    let mut next = ts.clone();
    let (mut tr, mut tq) = (vec![0u32; gc.len()], vec![0u32; gc.len()]);
    for r in 0..nc {
        for q in gs[r] as usize..gs[r + 1] as usize {
            let slot = &mut next[gc[q] as usize];
            tr[*slot as usize] = r as u32;
            tq[*slot as usize] = q as u32;
            *slot += 1;
        }
    }
    drop(next);
    let row = |ci: usize, add: &mut dyn FnMut(usize, f64)| {
        for q in gs[ci] as usize..gs[ci + 1] as usize {
            add(gc[q] as usize, f64::from(gv[q]));
        }
        for t in ts[ci] as usize..ts[ci + 1] as usize {
            add(tr[t] as usize, f64::from(gv[tq[t] as usize]));
        }
        add(ci, dsum[ci]);
        None
    };
    chunk_rows(nc, row, |v| v as Entry)
}

/// Adds the n x n sparse `a` into the row-major dense `out`.
fn add_dense(a: CsrRef<'_>, out: &mut [f64]) {
    let n = a.rows();
    for i in 0..n {
        for q in a.row_start[i] as usize..a.row_start[i + 1] as usize {
            let (j, v) = (a.col[q] as usize, f64::from(a.val[q]));
            out[i * n + j] += v;
            if a.upper.is_some() && j != i {
                out[j * n + i] += v;
            }
        }
    }
}

/// In-place dense Cholesky (lower triangle, row-major). A pivot that is not
/// clearly positive (a floating, pure-Neumann cluster) gets a zero inverse,
/// so that component's correction is dropped instead of blowing up.
fn cholesky(a: &mut [f64], n: usize) {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        let scale = a[j * n + j].abs().max(f64::MIN_POSITIVE);
        let ljj = if d > 1e-12 * scale { d.sqrt() } else { 0.0 };
        a[j * n + j] = ljj;
        let inv = if ljj > 0.0 { 1.0 / ljj } else { 0.0 };
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s * inv;
        }
    }
}

fn cholesky_solve(l: &[f64], n: usize, b: &[f64], x: &mut [f64]) {
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i * n + k] * x[k];
        }
        let d = l[i * n + i];
        x[i] = if d > 0.0 { s / d } else { 0.0 };
    }
    for i in (0..n).rev() {
        let mut s = x[i];
        for k in i + 1..n {
            s -= l[k * n + i] * x[k];
        }
        let d = l[i * n + i];
        x[i] = if d > 0.0 { s / d } else { 0.0 };
    }
}

impl Multigrid {
    /// Number of levels, the fine one included.
    pub fn levels(&self) -> usize {
        self.shape.len()
    }

    /// Stored entries per coarse level (the fine one is the caller's).
    pub fn nonzeros(&self) -> Vec<usize> {
        self.shape.iter().skip(1).map(|s| s.1).collect()
    }

    /// Unknowns per level, finest first.
    pub fn sizes(&self) -> Vec<usize> {
        self.shape.iter().map(|s| s.0).collect()
    }

    /// Builds the hierarchy for the fine matrix `a` with diagonal `diag`,
    /// whose unknown i lies in the cell of Morton key `key[i]` (cells of
    /// about two particle spacings, D = `dim` axes interleaved).
    /// `key` is the hierarchy's for the setup and handed back after it (the
    /// caller's keys are not copied).
    pub fn setup(&mut self, a: CsrRef<'_>, diag: &[f64], key: &mut Vec<u64>, dim: usize) {
        let dim = dim as u32;
        let omega = self.omega;
        let weights = |d: &[f64]| -> Vec<f64> {
            d.par_iter()
                .map(|&d| if d > 0.0 { omega / d } else { 0.0 })
                .collect()
        };
        let mut levels: Vec<Level> = std::mem::take(&mut self.levels);
        levels.truncate(1);
        if levels.is_empty() {
            levels.push(Level::default());
        }
        {
            let l0 = &mut levels[0];
            l0.row_start.clear();
            l0.col.clear();
            l0.val.clear();
            l0.wdiag = weights(diag);
            std::mem::swap(&mut l0.key, key);
        }
        let mut n = diag.len();
        let mut first = true;
        while n > self.coarsest && levels.len() < 24 {
            let l = levels.len() - 1;
            // Level 0 is in arbitrary order: sort by key. Coarser levels are
            // numbered in key order already.
            let order: Vec<u32> = if first {
                let mut pairs: Vec<(u64, u32)> = levels[l]
                    .key
                    .par_iter()
                    .enumerate()
                    .map(|(i, &k)| (k, i as u32))
                    .collect();
                pairs.par_sort_unstable();
                pairs.into_iter().map(|(_, i)| i).collect()
            } else {
                (0..n as u32).collect()
            };
            // The first aggregation uses the cells themselves; later ones
            // merge 2^D cells, or more where that barely coarsens.
            let mut shift = if first { 0 } else { dim };
            let mut keys = group(&mut levels[l], &order, shift);
            while keys.len() as f64 > 0.7 * n as f64 && shift < 60 {
                shift += dim;
                keys = group(&mut levels[l], &order, shift);
            }
            let nc = keys.len();
            let (rs, c, v, d) = {
                let lv = &levels[l];
                let op = if l == 0 {
                    a
                } else {
                    CsrRef {
                        row_start: &lv.row_start,
                        col: &lv.col,
                        val: &lv.val,
                        upper: None,
                    }
                };
                galerkin(op, lv, nc)
            };
            levels.push(Level {
                row_start: rs,
                col: c,
                val: v,
                wdiag: weights(&d),
                key: keys,
                ..Level::default()
            });
            n = nc;
            first = false;
        }
        // Dense factor of the coarsest operator.
        let last = levels.len() - 1;
        {
            let lv = &mut levels[last];
            lv.agg.clear();
            lv.mem.clear();
            lv.mem_start.clear();
        }
        let nc = n;
        self.chol.clear();
        self.chol.resize(nc * nc, 0.0);
        {
            let lv = &levels[last];
            let op = if last == 0 {
                a
            } else {
                CsrRef {
                    row_start: &lv.row_start,
                    col: &lv.col,
                    val: &lv.val,
                    upper: None,
                }
            };
            add_dense(op, &mut self.chol);
        }
        cholesky(&mut self.chol, nc);
        self.nc = nc;
        self.shape = levels
            .iter()
            .map(|l| (l.wdiag.len(), l.val.len()))
            .collect();
        self.work.resize(levels.len(), Work::default());
        for (l, (w, lv)) in self.work.iter_mut().zip(&levels).enumerate() {
            let m = lv.wdiag.len();
            w.t.clear();
            w.t.resize(m, 0.0);
            // The fine level's cycle works on the caller's r and z (and
            // its t): its b, x and K-cycle vectors would go unused (31 MB
            // at 1e6 particles in 3D).
            let m = if l == 0 { 0 } else { m };
            for v in [&mut w.b, &mut w.x] {
                v.clear();
                v.resize(m, 0.0);
            }
            let mk = if self.kcycle { m } else { 0 };
            for v in [&mut w.v1, &mut w.r2, &mut w.c2, &mut w.v2] {
                v.clear();
                v.resize(mk, 0.0);
            }
        }
        // The fine keys go back to the caller.
        std::mem::swap(&mut levels[0].key, key);
        self.levels = levels;
    }

    /// `z = M^-1 r`: one cycle on the fine matrix `a` (the one of setup).
    pub fn apply(&mut self, a: CsrRef<'_>, r: &[f64], z: &mut [f64]) {
        let mut work = std::mem::take(&mut self.work);
        let (w0, rest) = work.split_first_mut().expect("setup before apply");
        self.cycle(0, a, r, z, &mut w0.t, rest);
        self.work = work;
    }

    fn op(&self, l: usize) -> CsrRef<'_> {
        let lv = &self.levels[l];
        CsrRef {
            row_start: &lv.row_start,
            col: &lv.col,
            val: &lv.val,
            upper: None,
        }
    }

    fn cycle(
        &self,
        l: usize,
        a: CsrRef<'_>,
        b: &[f64],
        x: &mut [f64],
        t: &mut [f64],
        deeper: &mut [Work],
    ) {
        if l + 1 == self.levels.len() {
            cholesky_solve(&self.chol, self.nc, b, x);
            return;
        }
        let lv = &self.levels[l];
        debug_assert_eq!(a.rows(), b.len());
        // Pre-smoothing from x = 0.
        x.par_chunks_mut(CHUNK).enumerate().for_each(|(c, xc)| {
            for (o, xk) in xc.iter_mut().enumerate() {
                let k = c * CHUNK + o;
                *xk = lv.wdiag[k] * b[k];
            }
        });
        for _ in 1..self.sweeps {
            self.sweep(lv, a, b, x, t);
        }
        residual(a, x, b, t);
        let (next, rest) = deeper.split_first_mut().expect("work per level");
        // Restriction: sum over each aggregate's members.
        {
            let t = &*t;
            next.b
                .par_chunks_mut(CHUNK)
                .enumerate()
                .for_each(|(c, bc)| {
                    for (o, bk) in bc.iter_mut().enumerate() {
                        let k = c * CHUNK + o;
                        let (s, e) = (lv.mem_start[k] as usize, lv.mem_start[k + 1] as usize);
                        let mut sum = 0.0;
                        for &i in &lv.mem[s..e] {
                            sum += t[i as usize];
                        }
                        *bk = sum;
                    }
                });
        }
        let alpha = self.coarse_correction(l + 1, next, rest);
        // Over-weighted, piecewise-constant prolongation.
        let xc = &next.x;
        x.par_chunks_mut(CHUNK).enumerate().for_each(|(c, xs)| {
            for (o, xk) in xs.iter_mut().enumerate() {
                let k = c * CHUNK + o;
                *xk += alpha * xc[lv.agg[k] as usize];
            }
        });
        for _ in 0..self.sweeps {
            self.sweep(lv, a, b, x, t);
        }
    }

    /// Approximates `A_l x = b` on coarse level l (`w.b` to `w.x`) and
    /// returns the weight of its prolongation: one cycle, over-weighted, or
    /// with `kcycle` two flexible-CG steps preconditioned by the cycle
    /// (Notay's K-cycle) where level l is not the coarsest.
    fn coarse_correction(&self, l: usize, w: &mut Work, rest: &mut [Work]) -> f64 {
        let a = self.op(l);
        if !self.kcycle || l + 1 == self.levels.len() {
            self.cycle(l, a, &w.b, &mut w.x, &mut w.t, rest);
            // Exact coarsest solves are not over-weighted within a K-cycle.
            return if self.kcycle {
                1.0
            } else {
                self.over_correction
            };
        }
        // c1 = B b, v1 = A c1.
        self.cycle(l, a, &w.b, &mut w.x, &mut w.t, rest);
        matvec(a, &w.x, &mut w.v1);
        let rho1 = reduce::dot(&w.x, &w.v1);
        let a1 = reduce::dot(&w.x, &w.b);
        if rho1.is_nan() || rho1 <= 0.0 {
            return 0.0;
        }
        let s1 = a1 / rho1;
        // r2 = b - s1 v1.
        {
            let (b, v1) = (&w.b, &w.v1);
            w.r2.par_chunks_mut(CHUNK).enumerate().for_each(|(c, rc)| {
                for (o, rk) in rc.iter_mut().enumerate() {
                    let k = c * CHUNK + o;
                    *rk = b[k] - s1 * v1[k];
                }
            });
        }
        let rr2 = reduce::dot(&w.r2, &w.r2);
        let bb = reduce::dot(&w.b, &w.b);
        if rr2 <= self.kcycle_tol * self.kcycle_tol * bb {
            w.x.par_iter_mut().for_each(|x| *x *= s1);
            return 1.0;
        }
        // c2 = B r2, v2 = A c2.
        self.cycle(l, a, &w.r2, &mut w.c2, &mut w.t, rest);
        matvec(a, &w.c2, &mut w.v2);
        let gamma = reduce::dot(&w.c2, &w.v1);
        let beta = reduce::dot(&w.c2, &w.v2);
        let a2 = reduce::dot(&w.c2, &w.r2);
        let rho2 = beta - gamma * gamma / rho1;
        if rho2.is_nan() || rho2 <= 0.0 {
            w.x.par_iter_mut().for_each(|x| *x *= s1);
            return 1.0;
        }
        let f1 = s1 - gamma * a2 / (rho1 * rho2);
        let f2 = a2 / rho2;
        let c2 = &w.c2;
        w.x.par_chunks_mut(CHUNK).enumerate().for_each(|(c, xc)| {
            for (o, xk) in xc.iter_mut().enumerate() {
                let k = c * CHUNK + o;
                *xk = f1 * *xk + f2 * c2[k];
            }
        });
        1.0
    }

    /// One damped Jacobi sweep `x += omega D^-1 (b - A x)`.
    fn sweep(&self, lv: &Level, a: CsrRef<'_>, b: &[f64], x: &mut [f64], t: &mut [f64]) {
        residual(a, x, b, t);
        let t = &*t;
        x.par_chunks_mut(CHUNK).enumerate().for_each(|(c, xc)| {
            for (o, xk) in xc.iter_mut().enumerate() {
                let k = c * CHUNK + o;
                *xk += lv.wdiag[k] * t[k];
            }
        });
    }

    /// Frees the hierarchy ([`Multigrid::setup`] rebuilds it) if its first
    /// coarse matrix is a large block ([`crate::memory::LARGE_BLOCK`]).
    pub fn release_large(&mut self) {
        let large = self.levels.get(1).is_some_and(|l| {
            l.val.capacity() * std::mem::size_of::<Entry>() >= crate::memory::LARGE_BLOCK
        });
        if large {
            self.levels = Vec::new();
            self.work = Vec::new();
            self.chol = Vec::new();
            self.nc = 0;
        }
    }

    /// Bytes held by the hierarchy.
    pub fn bytes(&self) -> usize {
        let lv: usize = self
            .levels
            .iter()
            .map(|l| {
                4 * (l.row_start.capacity()
                    + l.col.capacity()
                    + l.agg.capacity()
                    + l.mem_start.capacity()
                    + l.mem.capacity())
                    + std::mem::size_of::<Entry>() * l.val.capacity()
                    + 8 * (l.wdiag.capacity() + l.key.capacity())
            })
            .sum();
        let wk: usize = self
            .work
            .iter()
            .map(|w| {
                8 * (w.b.capacity()
                    + w.x.capacity()
                    + w.t.capacity()
                    + w.v1.capacity()
                    + w.r2.capacity()
                    + w.c2.capacity()
                    + w.v2.capacity())
            })
            .sum();
        lv + wk + 8 * self.chol.capacity()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn morton_keys_of_halved_cells_drop_d_bits() {
        for cell in [[5u64, 9, 0], [1023, 7, 300], [MAX_CELL, 0, 12]] {
            for d in 1..=3 {
                let half: Vec<u64> = cell[..d].iter().map(|c| c / 2).collect();
                assert_eq!(morton(&cell[..d]) >> d, morton(&half));
            }
        }
    }

    /// A random symmetric matrix of `n` rows whose entries lie within
    /// `reach` of the diagonal, as (full CSR, upper-triangle CSR, reach).
    #[allow(clippy::type_complexity)]
    fn banded(
        n: usize,
        reach: usize,
    ) -> (
        (Vec<u32>, Vec<u32>, Vec<Entry>),
        (Vec<u32>, Vec<u32>, Vec<Entry>),
        usize,
    ) {
        let mut seed = 99u64;
        let mut rnd = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as usize
        };
        let mut rows: Vec<Vec<(u32, Entry)>> = vec![Vec::new(); n];
        let mut far = 0;
        for k in 0..n {
            rows[k].push((k as u32, 10.0 + (k % 7) as Entry));
            for _ in 0..3 {
                let j = k + 1 + rnd() % reach;
                if j < n && !rows[k].iter().any(|e| e.0 as usize == j) {
                    let v = -((rnd() % 1000) as Entry) / 997.0;
                    rows[k].push((j as u32, v));
                    rows[j].push((k as u32, v));
                    far = far.max(j - k);
                }
            }
        }
        let csr = |keep: &dyn Fn(usize, u32) -> bool| {
            let (mut rs, mut c, mut v) = (vec![0u32], Vec::new(), Vec::new());
            for (k, r) in rows.iter().enumerate() {
                for &(j, w) in r.iter().filter(|e| keep(k, e.0)) {
                    c.push(j);
                    v.push(w);
                }
                rs.push(c.len() as u32);
            }
            (rs, c, v)
        };
        (csr(&|_, _| true), csr(&|k, j| j as usize >= k), far)
    }

    /// The upper-triangle product and Galerkin product equal the full
    /// storage's, across blocks longer than a chunk (reach > CHUNK).
    #[test]
    fn upper_triangle_storage_gives_the_full_products() {
        for (n, reach) in [(3000, 40), (30_000, 300), (40_000, 6000)] {
            let (f, u, far) = banded(n, reach);
            let full = CsrRef {
                row_start: &f.0,
                col: &f.1,
                val: &f.2,
                upper: None,
            };
            let up = CsrRef {
                row_start: &u.0,
                col: &u.1,
                val: &u.2,
                upper: Some(far),
            };
            let x: Vec<f64> = (0..n)
                .map(|k| ((k * 37 % 101) as f64 * 0.1).sin())
                .collect();
            let (mut yf, mut yu) = (vec![0.0; n], vec![7.0; n]);
            matvec(full, &x, &mut yf);
            matvec(up, &x, &mut yu);
            let err = (0..n).map(|k| (yf[k] - yu[k]).abs()).fold(0.0, f64::max);
            assert!(err < 1e-12, "n {n}: product differs by {err:e}");
            let (mut tf, mut tu) = (vec![0.0; n], vec![0.0; n]);
            residual(full, &x, &yf, &mut tf);
            residual(up, &x, &yf, &mut tu);
            assert!(tu.iter().all(|t| t.abs() < 1e-12), "residual of an exact b");
            // Aggregates of 8 consecutive unknowns.
            let mut lv = Level {
                key: (0..n as u64).map(|k| k / 8).collect(),
                ..Level::default()
            };
            let order: Vec<u32> = (0..n as u32).collect();
            let nc = group(&mut lv, &order, 0).len();
            let (gf, gu) = (galerkin(full, &lv, nc), galerkin(up, &lv, nc));
            let dense = |g: &CsrParts| {
                let a = CsrRef {
                    row_start: &g.0,
                    col: &g.1,
                    val: &g.2,
                    upper: None,
                };
                let mut d = vec![0.0; nc.min(2000) * nc.min(2000)];
                for i in 0..nc.min(2000) {
                    for q in a.row_start[i] as usize..a.row_start[i + 1] as usize {
                        if (a.col[q] as usize) < nc.min(2000) {
                            d[i * nc.min(2000) + a.col[q] as usize] += f64::from(a.val[q]);
                        }
                    }
                }
                d
            };
            let (df, du) = (dense(&gf), dense(&gu));
            let err = df
                .iter()
                .zip(&du)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(err < 1e-5, "n {n}: coarse matrices differ by {err:e}");
            let derr =
                gf.3.iter()
                    .zip(&gu.3)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
            assert!(derr < 1e-5, "n {n}: coarse diagonals differ by {derr:e}");
            // Exactly symmetric.
            let m = nc.min(2000);
            assert!((0..m).all(|i| (0..m).all(|j| du[i * m + j] == du[j * m + i])));
        }
    }

    #[test]
    fn dense_cholesky_solves_a_small_spd_system() {
        let n = 3;
        let a = [4.0, -1.0, 0.0, -1.0, 4.0, -1.0, 0.0, -1.0, 4.0];
        let mut l = a.to_vec();
        cholesky(&mut l, n);
        let b = [1.0, 2.0, 3.0];
        let mut x = [0.0; 3];
        cholesky_solve(&l, n, &b, &mut x);
        for i in 0..n {
            let ax: f64 = (0..n).map(|j| a[i * n + j] * x[j]).sum();
            assert!((ax - b[i]).abs() < 1e-12);
        }
    }
}
