//! Sparse matrices for the structural solver (Eq. 14): assembly from
//! triplets into CSR, the sparse Cholesky factorisation of faer (symbolic
//! analysis with an AMD fill-reducing ordering, done once; each structural
//! step is a back-substitution) and the paper's Jacobi-preconditioned
//! BiCGSTAB, kept as a cross-check.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::{LltError, LltRegularization};
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, supernodal::SupernodalLltRef, LltRef, SymbolicCholesky,
    SymbolicCholeskyRaw, SymmetricOrdering,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};
use std::fmt;
use std::sync::Arc;

/// Matrix entries `(row, column, value)` of an n x n matrix, in any order;
/// duplicates are summed by [`Csr::from_triplets`] (element assembly).
#[derive(Clone, Debug, Default)]
pub struct Triplets {
    pub n: usize,
    entries: Vec<(usize, usize, f64)>,
}

impl Triplets {
    pub fn new(n: usize) -> Triplets {
        Triplets {
            n,
            entries: Vec::new(),
        }
    }

    /// Adds `v` at `(i, j)`.
    ///
    /// # Panics
    /// If `i` or `j` is not below `n` (an assembly bug, not bad input).
    pub fn add(&mut self, i: usize, j: usize, v: f64) {
        assert!(
            i < self.n && j < self.n,
            "triplet ({i}, {j}) outside a {0} x {0} matrix",
            self.n
        );
        self.entries.push((i, j, v));
    }

    /// Adds the dense row-major block `k` (`dofs.len()`² values) at the rows
    /// and columns `dofs`: one element matrix.
    ///
    /// # Panics
    /// If `k.len() != dofs.len()²` or a DOF is out of range.
    pub fn add_block(&mut self, dofs: &[usize], k: &[f64]) {
        let m = dofs.len();
        assert_eq!(
            k.len(),
            m * m,
            "element block of {} values for {m} DOFs",
            k.len()
        );
        self.entries.reserve(m * m);
        for (a, &i) in dofs.iter().enumerate() {
            for (b, &j) in dofs.iter().enumerate() {
                self.add(i, j, k[a * m + b]);
            }
        }
    }

    /// The entries as added, duplicates not summed.
    pub fn entries(&self) -> &[(usize, usize, f64)] {
        &self.entries
    }

    /// Number of entries added (duplicates counted).
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
}

/// A square matrix in compressed sparse rows, both triangles stored, the
/// columns of each row sorted and unique.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Csr {
    pub n: usize,
    pub row_ptr: Vec<usize>,
    pub col: Vec<usize>,
    pub val: Vec<f64>,
}

impl Csr {
    /// Assembles triplets, summing duplicates (explicit zeros are kept, so
    /// the pattern depends only on the element connectivity).
    pub fn from_triplets(t: &Triplets) -> Csr {
        let n = t.n;
        let mut count = vec![0usize; n + 1];
        for &(i, _, _) in &t.entries {
            count[i + 1] += 1;
        }
        for i in 0..n {
            count[i + 1] += count[i];
        }
        let mut next = count.clone();
        let mut cv = vec![(0usize, 0.0f64); t.entries.len()];
        for &(i, j, v) in &t.entries {
            cv[next[i]] = (j, v);
            next[i] += 1;
        }
        let mut row_ptr = Vec::with_capacity(n + 1);
        let mut col = Vec::with_capacity(cv.len());
        let mut val = Vec::with_capacity(cv.len());
        row_ptr.push(0);
        for i in 0..n {
            let row = &mut cv[count[i]..count[i + 1]];
            // Stable sort: duplicates are summed in the order they were added.
            row.sort_by_key(|&(j, _)| j);
            let start = col.len();
            for &(j, v) in row.iter() {
                if col.len() > start && col[col.len() - 1] == j {
                    *val.last_mut().expect("non-empty") += v;
                } else {
                    col.push(j);
                    val.push(v);
                }
            }
            row_ptr.push(col.len());
        }
        Csr {
            n,
            row_ptr,
            col,
            val,
        }
    }

    /// The n x n identity.
    pub fn identity(n: usize) -> Csr {
        Csr {
            n,
            row_ptr: (0..=n).collect(),
            col: (0..n).collect(),
            val: vec![1.0; n],
        }
    }

    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.col.len()
    }

    /// Checks the invariants (pointer lengths, sorted unique columns in
    /// range), for matrices built by hand through the public fields.
    pub fn check(&self) -> Result<(), String> {
        if self.row_ptr.len() != self.n + 1 {
            return Err(format!(
                "row_ptr has {} entries for n = {} (needs n + 1)",
                self.row_ptr.len(),
                self.n
            ));
        }
        if self.row_ptr[0] != 0
            || self.row_ptr[self.n] != self.col.len()
            || self.col.len() != self.val.len()
        {
            return Err("row_ptr, col and val lengths disagree".into());
        }
        for i in 0..self.n {
            let (s, e) = (self.row_ptr[i], self.row_ptr[i + 1]);
            if s > e {
                return Err(format!("row_ptr decreases at row {i}"));
            }
            let cols = &self.col[s..e];
            if cols.iter().any(|&j| j >= self.n) {
                return Err(format!("row {i} has a column out of range"));
            }
            if cols.windows(2).any(|w| w[0] >= w[1]) {
                return Err(format!("row {i}: columns not sorted and unique"));
            }
        }
        Ok(())
    }

    /// Column indices and values of row i.
    pub fn row(&self, i: usize) -> (&[usize], &[f64]) {
        let (s, e) = (self.row_ptr[i], self.row_ptr[i + 1]);
        (&self.col[s..e], &self.val[s..e])
    }

    /// y = A x.
    ///
    /// # Panics
    /// If `x` or `y` is not of length n.
    ///
    /// Rows are shared among rayon's threads in blocks when the matrix is
    /// large (each row's sum is the same whatever the thread count).
    pub fn mul_vec(&self, x: &[f64], y: &mut [f64]) {
        use rayon::prelude::*;
        assert!(x.len() == self.n && y.len() == self.n, "mul_vec: length");
        const BLOCK: usize = 1024;
        // Four partial sums a row: the additions overlap instead of
        // waiting on one another.
        let rows = |i0: usize, ys: &mut [f64]| {
            for (k, yi) in ys.iter_mut().enumerate() {
                let (c, v) = self.row(i0 + k);
                let mut s = [0.0; 4];
                let (cc, vc) = (c.chunks_exact(4), v.chunks_exact(4));
                let (cr, vr) = (cc.remainder(), vc.remainder());
                for (j4, a4) in cc.zip(vc) {
                    for q in 0..4 {
                        s[q] += a4[q] * x[j4[q]];
                    }
                }
                let mut t = (s[0] + s[1]) + (s[2] + s[3]);
                for (&j, &a) in cr.iter().zip(vr) {
                    t += a * x[j];
                }
                *yi = t;
            }
        };
        if self.nnz() < 64 * BLOCK {
            rows(0, y);
        } else {
            y.par_chunks_mut(BLOCK)
                .enumerate()
                .for_each(|(b, ys)| rows(b * BLOCK, ys));
        }
    }

    /// x^T A x.
    pub fn quad_form(&self, x: &[f64]) -> f64 {
        assert_eq!(x.len(), self.n, "quad_form: length");
        (0..self.n)
            .map(|i| {
                let (c, v) = self.row(i);
                x[i] * c.iter().zip(v).map(|(&j, &a)| a * x[j]).sum::<f64>()
            })
            .sum()
    }

    /// a P + b Q on the union of the two patterns (the Newmark effective
    /// stiffness K + a0 M + a1 C).
    ///
    /// # Panics
    /// If the two sizes differ.
    pub fn linear_combination(a: f64, p: &Csr, b: f64, q: &Csr) -> Csr {
        assert_eq!(p.n, q.n, "linear_combination of different sizes");
        let n = p.n;
        let mut row_ptr = Vec::with_capacity(n + 1);
        let mut col = Vec::with_capacity(p.nnz().max(q.nnz()));
        let mut val = Vec::with_capacity(p.nnz().max(q.nnz()));
        row_ptr.push(0);
        for i in 0..n {
            let (pc, pv) = p.row(i);
            let (qc, qv) = q.row(i);
            let (mut x, mut y) = (0, 0);
            while x < pc.len() || y < qc.len() {
                let jp = pc.get(x).copied().unwrap_or(usize::MAX);
                let jq = qc.get(y).copied().unwrap_or(usize::MAX);
                if jp == jq {
                    col.push(jp);
                    val.push(a * pv[x] + b * qv[y]);
                    x += 1;
                    y += 1;
                } else if jp < jq {
                    col.push(jp);
                    val.push(a * pv[x]);
                    x += 1;
                } else {
                    col.push(jq);
                    val.push(b * qv[y]);
                    y += 1;
                }
            }
            row_ptr.push(col.len());
        }
        Csr {
            n,
            row_ptr,
            col,
            val,
        }
    }

    /// The diagonal (zero where not stored).
    pub fn diagonal(&self) -> Vec<f64> {
        (0..self.n).map(|i| self.get(i, i)).collect()
    }

    /// The entry (i, j), zero where not stored.
    pub fn get(&self, i: usize, j: usize) -> f64 {
        if i >= self.n {
            return 0.0;
        }
        let (c, v) = self.row(i);
        match c.binary_search(&j) {
            Ok(k) => v[k],
            Err(_) => 0.0,
        }
    }

    /// The rows and columns `keep`, in that order (elimination of
    /// constrained DOFs: `keep` lists the free ones).
    ///
    /// # Panics
    /// If an index in `keep` is out of range or repeated.
    pub fn submatrix(&self, keep: &[usize]) -> Csr {
        let mut new_index = vec![usize::MAX; self.n];
        for (k, &i) in keep.iter().enumerate() {
            assert!(i < self.n, "submatrix: DOF {i} out of range");
            assert!(new_index[i] == usize::MAX, "submatrix: DOF {i} repeated");
            new_index[i] = k;
        }
        let mut row_ptr = Vec::with_capacity(keep.len() + 1);
        let mut col = Vec::new();
        let mut val = Vec::new();
        let mut row: Vec<(usize, f64)> = Vec::new();
        row_ptr.push(0);
        for &i in keep {
            let (c, v) = self.row(i);
            row.clear();
            row.extend(
                c.iter()
                    .zip(v)
                    .filter(|(&j, _)| new_index[j] != usize::MAX)
                    .map(|(&j, &a)| (new_index[j], a)),
            );
            row.sort_by_key(|&(j, _)| j);
            for &(j, a) in &row {
                col.push(j);
                val.push(a);
            }
            row_ptr.push(col.len());
        }
        Csr {
            n: keep.len(),
            row_ptr,
            col,
            val,
        }
    }

    /// Whether |a_ij - a_ji| <= tol * max |a| for every entry.
    pub fn is_symmetric(&self, tol: f64) -> bool {
        let scale = self.val.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        (0..self.n).all(|i| {
            let (c, v) = self.row(i);
            c.iter()
                .zip(v)
                .all(|(&j, &a)| (a - self.get(j, i)).abs() <= tol * scale)
        })
    }
}

/// Why a matrix could not be factorised.
#[derive(Clone, Debug, PartialEq)]
pub enum FactorError {
    /// A pivot was zero or negative: the matrix is indefinite (or singular
    /// in a way round-off made negative). `pivot` counts in the factor's
    /// elimination order.
    NotPositiveDefinite { pivot: usize },
    /// A pivot fell below [`SINGULAR_PIVOT_RATIO`] times its diagonal entry:
    /// the matrix is singular to working precision (typically a structure
    /// with a rigid-body mode left unconstrained).
    Singular { dof: usize, ratio: f64 },
    /// a_ij and a_ji differ.
    NotSymmetric,
    /// Broken CSR structure, a non-finite entry, or faer out of memory.
    Invalid(String),
}

impl fmt::Display for FactorError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FactorError::NotPositiveDefinite { pivot } => write!(
                f,
                "the matrix is not positive definite (singular or indefinite: \
                 non-positive pivot {pivot} in elimination order): check the material \
                 constants and that the structure is constrained against rigid-body motion"
            ),
            FactorError::Singular { dof, ratio } => write!(
                f,
                "the matrix is singular (DOF {dof}: pivot / diagonal = {ratio:.1e}): \
                 a rigid-body mode or a mechanism is not constrained"
            ),
            FactorError::NotSymmetric => write!(f, "the matrix is not symmetric"),
            FactorError::Invalid(m) => write!(f, "cannot factorise the matrix: {m}"),
        }
    }
}

impl std::error::Error for FactorError {}

/// A pivot `L_kk²` at most this fraction of its original diagonal entry
/// `A_kk` means a singular matrix. The ratio is invariant under diagonal
/// scaling and bounded below by 1 / kappa, kappa the condition number of
/// the Jacobi-scaled matrix, so this only refuses kappa beyond about 1e13.
pub const SINGULAR_PIVOT_RATIO: f64 = 1e-13;

/// The symbolic analysis and the pattern it was made for.
struct Analysis {
    symbolic: SymbolicCholesky<usize>,
    row_ptr: Vec<usize>,
    col: Vec<usize>,
}

/// The sparse Cholesky factor `A = L L^T` (faer, AMD ordering, sequential).
///
/// Clone copies the numeric factor and shares the symbolic analysis
/// (`Arc`): no refactorisation. [`Cholesky::refactor`] reuses the analysis
/// for new values on the same pattern (a new time step size). The solve
/// workspace lives in the struct, so [`Cholesky::solve_in_place`] takes
/// `&mut self` and allocates nothing.
pub struct Cholesky {
    n: usize,
    /// `None` for an empty matrix.
    analysis: Option<Arc<Analysis>>,
    l_values: Vec<f64>,
    solve_req: StackReq,
    work: MemBuffer,
}

impl Clone for Cholesky {
    fn clone(&self) -> Cholesky {
        Cholesky {
            n: self.n,
            analysis: self.analysis.clone(),
            l_values: self.l_values.clone(),
            solve_req: self.solve_req,
            work: MemBuffer::new(self.solve_req),
        }
    }
}

impl fmt::Debug for Cholesky {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Cholesky")
            .field("n", &self.n)
            .field("factor_values", &self.l_values.len())
            .finish()
    }
}

/// The checks every factorisation makes on its input.
fn check_input(a: &Csr) -> Result<(), FactorError> {
    a.check().map_err(FactorError::Invalid)?;
    if let Some(k) = a.val.iter().position(|v| !v.is_finite()) {
        return Err(FactorError::Invalid(format!(
            "non-finite entry at position {k}"
        )));
    }
    if !a.is_symmetric(1e-12) {
        return Err(FactorError::NotSymmetric);
    }
    Ok(())
}

/// The numeric factor of `a` on `analysis`'s pattern.
fn numeric(analysis: &Analysis, a: &Csr) -> Result<Vec<f64>, FactorError> {
    let n = a.n;
    let symbolic = &analysis.symbolic;
    let pattern = SymbolicSparseColMatRef::new_checked(n, n, &a.row_ptr, None, &a.col);
    let mut l_values = vec![0.0; symbolic.len_val()];
    let scratch = symbolic.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default());
    let mut buf = MemBuffer::try_new(scratch)
        .map_err(|_| FactorError::Invalid("out of memory for the factor".into()))?;
    symbolic
        .factorize_numeric_llt(
            &mut l_values,
            SparseColMatRef::new(pattern, &a.val),
            Side::Lower,
            LltRegularization::default(),
            Par::Seq,
            MemStack::new(&mut buf),
            Default::default(),
        )
        .map_err(
            |LltError::NonPositivePivot { index }| FactorError::NotPositiveDefinite {
                pivot: index,
            },
        )?;
    check_pivots(symbolic, &l_values, &a.diagonal())?;
    Ok(l_values)
}

impl Cholesky {
    /// Factorises a symmetric positive definite matrix (full storage; the
    /// lower triangle is read after checking symmetry to 1e-12 relative).
    pub fn factor(a: &Csr) -> Result<Cholesky, FactorError> {
        Cholesky::factor_ordered(a, None)
    }

    /// As [`Cholesky::factor`], with a fill-reducing ordering of one's own
    /// (`order[k]` is the row eliminated k-th) instead of AMD: a band
    /// ordering along a slender structure's length fills less.
    pub fn factor_ordered(a: &Csr, order: Option<&[usize]>) -> Result<Cholesky, FactorError> {
        check_input(a)?;
        let n = a.n;
        if n == 0 {
            return Ok(Cholesky {
                n,
                analysis: None,
                l_values: Vec::new(),
                solve_req: StackReq::EMPTY,
                work: MemBuffer::new(StackReq::EMPTY),
            });
        }
        // CSR of a symmetric matrix is the CSC of its transpose, i.e. itself.
        let pattern = SymbolicSparseColMatRef::new_checked(n, n, &a.row_ptr, None, &a.col);
        let (fwd, inv);
        let ordering = match order {
            Some(o) => {
                let mut seen = vec![false; n];
                if o.len() != n
                    || o.iter()
                        .any(|&k| k >= n || std::mem::replace(&mut seen[k], true))
                {
                    return Err(FactorError::Invalid(
                        "the ordering is not a permutation".into(),
                    ));
                }
                fwd = o.to_vec();
                let mut iv = vec![0usize; n];
                for (k, &r) in fwd.iter().enumerate() {
                    iv[r] = k;
                }
                inv = iv;
                SymmetricOrdering::Custom(faer::perm::PermRef::new_checked(&fwd, &inv, n))
            }
            None => SymmetricOrdering::Amd,
        };
        let symbolic =
            factorize_symbolic_cholesky(pattern, Side::Lower, ordering, Default::default())
                .map_err(|_| {
                    FactorError::Invalid("faer: out of memory or index overflow".into())
                })?;
        let analysis = Analysis {
            symbolic,
            row_ptr: a.row_ptr.clone(),
            col: a.col.clone(),
        };
        let l_values = numeric(&analysis, a)?;
        let solve_req = analysis.symbolic.solve_in_place_scratch::<f64>(1, Par::Seq);
        Ok(Cholesky {
            n,
            analysis: Some(Arc::new(analysis)),
            l_values,
            solve_req,
            work: MemBuffer::new(solve_req),
        })
    }

    /// Refactorises with new values on the same pattern, reusing the
    /// symbolic analysis. On error the previous factor is kept.
    pub fn refactor(&mut self, a: &Csr) -> Result<(), FactorError> {
        check_input(a)?;
        let Some(analysis) = &self.analysis else {
            return if a.n == 0 {
                Ok(())
            } else {
                Err(FactorError::Invalid("the sparsity pattern changed".into()))
            };
        };
        if a.row_ptr != analysis.row_ptr || a.col != analysis.col {
            return Err(FactorError::Invalid(
                "the sparsity pattern changed: factor it anew".into(),
            ));
        }
        self.l_values = numeric(analysis, a)?;
        Ok(())
    }

    /// Stored entries of the factor L.
    pub fn factor_len(&self) -> usize {
        self.l_values.len()
    }

    /// Dimension of the factored matrix.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Overwrites `b` with the solution x of A x = b.
    ///
    /// # Panics
    /// If `b.len()` is not the matrix dimension.
    pub fn solve_in_place(&mut self, b: &mut [f64]) {
        assert_eq!(b.len(), self.n, "Cholesky::solve_in_place: length");
        let Some(analysis) = &self.analysis else {
            return;
        };
        let n = self.n;
        LltRef::new(&analysis.symbolic, &self.l_values).solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(b, n, 1),
            Par::Seq,
            MemStack::new(&mut self.work),
        );
    }
}

/// Refuses pivots `L_kk²` that are a vanishing fraction of `A_kk`: faer only
/// refuses pivots <= 0, and a singular matrix often leaves a round-off sized
/// positive one.
fn check_pivots(
    symbolic: &SymbolicCholesky<usize>,
    l_values: &[f64],
    diag: &[f64],
) -> Result<(), FactorError> {
    let n = symbolic.nrows();
    let mut pivots = vec![0.0; n];
    match symbolic.raw() {
        SymbolicCholeskyRaw::Simplicial(s) => {
            // The diagonal comes first in each column of L.
            for (k, p) in pivots.iter_mut().enumerate() {
                *p = l_values[s.col_ptr()[k]];
            }
        }
        SymbolicCholeskyRaw::Supernodal(s) => {
            let l = SupernodalLltRef::new(s, l_values);
            for sn in 0..s.n_supernodes() {
                let node = l.supernode(sn);
                let block = node.val();
                for c in 0..block.ncols() {
                    pivots[node.start() + c] = block[(c, c)];
                }
            }
        }
    }
    for (k, &p) in pivots.iter().enumerate() {
        let dof = match symbolic.perm() {
            Some(perm) => perm.arrays().0[k],
            None => k,
        };
        let ratio = p * p / diag[dof];
        if ratio.is_nan() || ratio <= SINGULAR_PIVOT_RATIO {
            return Err(FactorError::Singular { dof, ratio });
        }
    }
    Ok(())
}

/// Jacobi-preconditioned BiCGSTAB (the paper's solver), from the initial
/// guess in `x`, until `|b - A x| <= tol |b|`. Returns the iterations used
/// and whether it converged; a zero diagonal entry is treated as 1 in the
/// preconditioner.
pub fn bicgstab(
    a: &Csr,
    b: &[f64],
    x: &mut [f64],
    tol: f64,
    max_iterations: usize,
) -> (usize, bool) {
    let n = a.n;
    assert!(b.len() == n && x.len() == n, "bicgstab: length");
    let dot = |u: &[f64], v: &[f64]| u.iter().zip(v).map(|(p, q)| p * q).sum::<f64>();
    let inv_diag: Vec<f64> = a
        .diagonal()
        .iter()
        .map(|&d| {
            if d != 0.0 && d.is_finite() {
                1.0 / d
            } else {
                1.0
            }
        })
        .collect();
    let b_norm = dot(b, b).sqrt();
    if b_norm == 0.0 {
        x.fill(0.0);
        return (0, true);
    }
    let target = tol * b_norm;
    let mut r = vec![0.0; n];
    a.mul_vec(x, &mut r);
    for (ri, bi) in r.iter_mut().zip(b) {
        *ri = bi - *ri;
    }
    if dot(&r, &r).sqrt() <= target {
        return (0, true);
    }
    let r_hat = r.clone();
    let (mut rho, mut alpha, mut omega) = (1.0, 1.0, 1.0);
    let mut p = vec![0.0; n];
    let mut v = vec![0.0; n];
    let mut y = vec![0.0; n];
    let mut s = vec![0.0; n];
    let mut z = vec![0.0; n];
    let mut t = vec![0.0; n];
    for it in 1..=max_iterations {
        let rho_new = dot(&r_hat, &r);
        if rho_new == 0.0 || !rho_new.is_finite() || omega == 0.0 {
            return (it - 1, false);
        }
        let beta = (rho_new / rho) * (alpha / omega);
        rho = rho_new;
        for i in 0..n {
            p[i] = r[i] + beta * (p[i] - omega * v[i]);
            y[i] = inv_diag[i] * p[i];
        }
        a.mul_vec(&y, &mut v);
        let rv = dot(&r_hat, &v);
        if rv == 0.0 || !rv.is_finite() {
            return (it - 1, false);
        }
        alpha = rho / rv;
        for i in 0..n {
            s[i] = r[i] - alpha * v[i];
        }
        if dot(&s, &s).sqrt() <= target {
            for i in 0..n {
                x[i] += alpha * y[i];
            }
            return (it, true);
        }
        for i in 0..n {
            z[i] = inv_diag[i] * s[i];
        }
        a.mul_vec(&z, &mut t);
        let tt = dot(&t, &t);
        omega = if tt > 0.0 { dot(&t, &s) / tt } else { 0.0 };
        for i in 0..n {
            x[i] += alpha * y[i] + omega * z[i];
            r[i] = s[i] - omega * t[i];
        }
        if dot(&r, &r).sqrt() <= target {
            return (it, true);
        }
    }
    (max_iterations, false)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The 1D Laplacian of springs k_i = 1 + (i % 3) / 7 (not exactly
    /// representable) between n nodes; `fixed` ties node 0 to the ground,
    /// otherwise it is singular (constants are in the kernel).
    fn laplacian(n: usize, fixed: bool) -> Csr {
        let mut t = Triplets::new(n);
        if fixed {
            t.add(0, 0, 1.0);
        }
        for i in 0..n - 1 {
            let k = 1.0 + (i % 3) as f64 / 7.0;
            t.add_block(&[i, i + 1], &[k, -k, -k, k]);
        }
        Csr::from_triplets(&t)
    }

    /// tridiag(-1, 2, -1).
    fn dirichlet_laplacian(n: usize) -> Csr {
        let mut t = Triplets::new(n);
        for i in 0..n {
            t.add(i, i, 2.0);
            if i + 1 < n {
                t.add(i, i + 1, -1.0);
                t.add(i + 1, i, -1.0);
            }
        }
        Csr::from_triplets(&t)
    }

    #[test]
    fn triplet_duplicates_are_summed_and_columns_sorted() {
        let mut t = Triplets::new(3);
        t.add(0, 2, 1.0);
        t.add(0, 0, 2.0);
        t.add(0, 2, 3.0);
        t.add_block(&[2, 0], &[1.0, 2.0, 3.0, 4.0]);
        let a = Csr::from_triplets(&t);
        assert_eq!(a.row_ptr, vec![0, 2, 2, 4]);
        assert_eq!(a.col, vec![0, 2, 0, 2]);
        assert_eq!(a.get(0, 0), 6.0);
        assert_eq!(a.get(0, 2), 7.0);
        assert_eq!(a.get(2, 0), 2.0);
        assert_eq!(a.get(2, 2), 1.0);
        assert_eq!(a.get(1, 1), 0.0);
        assert!(a.check().is_ok());
        assert!(!a.is_symmetric(1e-12));
        let x = [1.0, 2.0, 3.0];
        let mut y = [0.0; 3];
        a.mul_vec(&x, &mut y);
        assert_eq!(y, [27.0, 0.0, 5.0]);
        assert_eq!(a.quad_form(&x), 27.0 + 15.0);
    }

    #[test]
    fn submatrix_keeps_rows_and_columns_in_order() {
        let a = dirichlet_laplacian(5);
        let s = a.submatrix(&[4, 1, 2]);
        assert!(s.check().is_ok());
        assert_eq!(s.n, 3);
        let dense: Vec<f64> = (0..3)
            .flat_map(|i| (0..3).map(move |j| (i, j)))
            .map(|(i, j)| s.get(i, j))
            .collect();
        assert_eq!(dense, vec![2.0, 0.0, 0.0, 0.0, 2.0, -1.0, 0.0, -1.0, 2.0]);
        assert_eq!(s.diagonal(), vec![2.0; 3]);
    }

    #[test]
    fn linear_combination_unites_patterns() {
        let k = dirichlet_laplacian(4);
        let m = Csr::identity(4);
        let e = Csr::linear_combination(1.0, &k, 10.0, &m);
        assert!(e.check().is_ok());
        assert_eq!(e.nnz(), k.nnz());
        assert_eq!(e.get(1, 1), 12.0);
        assert_eq!(e.get(1, 2), -1.0);
        let d = Csr::linear_combination(0.0, &m, 2.0, &k);
        assert_eq!(d.get(0, 1), -2.0);
        assert_eq!(d.get(3, 3), 4.0);
    }

    #[test]
    fn cholesky_solves_the_1d_laplacian_exactly() {
        // -u'' = 1 on (0, 1), u(0) = u(1) = 0, h = 1/(n+1): the central
        // difference solution is exact for a quadratic, u_i = x_i (1 - x_i)/2.
        let n = 1000;
        let a = dirichlet_laplacian(n);
        let h = 1.0 / (n + 1) as f64;
        let mut b = vec![h * h; n];
        let mut chol = Cholesky::factor(&a).expect("SPD");
        chol.solve_in_place(&mut b);
        let err = (0..n)
            .map(|i| {
                let x = (i + 1) as f64 * h;
                (b[i] - x * (1.0 - x) / 2.0).abs()
            })
            .fold(0.0, f64::max);
        eprintln!("laplacian max error {err:e}");
        assert!(err < 1e-10, "max error {err:e}");
        // Refactorised with 2 A: half the solution.
        let mut twice = chol.clone();
        let a2 = Csr::linear_combination(2.0, &a, 0.0, &a);
        twice.refactor(&a2).unwrap();
        let mut half = vec![h * h; n];
        twice.solve_in_place(&mut half);
        assert!(half
            .iter()
            .zip(&b)
            .all(|(p, q)| (2.0 * p - q).abs() < 1e-12));
        assert!(twice.refactor(&Csr::identity(n)).is_err());
        // A clone solves the same.
        let mut again = chol.clone();
        let mut c = vec![h * h; n];
        again.solve_in_place(&mut c);
        assert_eq!(b, c);
    }

    #[test]
    fn cholesky_refuses_indefinite_and_singular() {
        let mut t = Triplets::new(2);
        t.add_block(&[0, 1], &[1.0, 2.0, 2.0, 1.0]);
        let err = Cholesky::factor(&Csr::from_triplets(&t)).unwrap_err();
        assert!(
            matches!(err, FactorError::NotPositiveDefinite { .. }),
            "{err:?}"
        );
        assert!(err.to_string().contains("not positive definite"));
        for n in [2, 10, 1000] {
            assert!(Cholesky::factor(&laplacian(n, true)).is_ok());
            let err = Cholesky::factor(&laplacian(n, false)).unwrap_err();
            eprintln!("singular n = {n}: {err:?}");
            // n = 2 is exact in floating point (pivot 0, faer refuses it);
            // the longer chains leave a round-off pivot that only the ratio
            // check catches.
            if n == 2 {
                assert!(
                    matches!(err, FactorError::NotPositiveDefinite { .. }),
                    "{err:?}"
                );
            } else {
                assert!(
                    matches!(err, FactorError::Singular { .. }),
                    "n = {n}: {err:?}"
                );
                assert!(err.to_string().contains("singular"));
            }
        }
        // An unconstrained zero row (a DOF no element touches).
        let mut t = Triplets::new(3);
        t.add(0, 0, 1.0);
        t.add(2, 2, 1.0);
        assert!(Cholesky::factor(&Csr::from_triplets(&t)).is_err());
        let mut t = Triplets::new(2);
        t.add(0, 1, 1.0);
        t.add(0, 0, 3.0);
        t.add(1, 1, 3.0);
        assert_eq!(
            Cholesky::factor(&Csr::from_triplets(&t)).unwrap_err(),
            FactorError::NotSymmetric
        );
    }

    #[test]
    fn bicgstab_agrees_with_cholesky() {
        // A 2D Laplacian plus a varying diagonal (SPD, not Toeplitz).
        let m = 30;
        let n = m * m;
        let mut t = Triplets::new(n);
        for i in 0..m {
            for j in 0..m {
                let p = i * m + j;
                t.add(p, p, 4.0 + (p % 7) as f64 * 0.1);
                if i + 1 < m {
                    t.add_block(&[p, p + m], &[0.0, -1.0, -1.0, 0.0]);
                }
                if j + 1 < m {
                    t.add_block(&[p, p + 1], &[0.0, -1.0, -1.0, 0.0]);
                }
            }
        }
        let a = Csr::from_triplets(&t);
        assert!(a.is_symmetric(0.0));
        let b: Vec<f64> = (0..n).map(|i| ((i * 37) % 11) as f64 - 5.0).collect();
        let mut direct = b.clone();
        Cholesky::factor(&a).unwrap().solve_in_place(&mut direct);
        let mut x = vec![0.0; n];
        let (its, ok) = bicgstab(&a, &b, &mut x, 1e-12, 1000);
        assert!(ok, "bicgstab did not converge in {its}");
        let scale = direct.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let diff = x
            .iter()
            .zip(&direct)
            .fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
        eprintln!("bicgstab {its} its diff {diff:e} scale {scale}");
        assert!(diff <= 1e-8 * scale, "difference {diff:e} after {its}");
        let mut zero = vec![1.0; n];
        assert_eq!(bicgstab(&a, &vec![0.0; n], &mut zero, 1e-12, 10), (0, true));
        // Warm start from the answer: no iteration.
        assert_eq!(bicgstab(&a, &b, &mut direct, 1e-8, 10), (0, true));
    }

    #[test]
    fn cholesky_is_send_sync_and_handles_empty() {
        fn send_sync<T: Send + Sync + Clone>() {}
        send_sync::<Cholesky>();
        let mut c = Cholesky::factor(&Csr::identity(0)).unwrap();
        c.solve_in_place(&mut []);
        let broken = Csr {
            n: 2,
            row_ptr: vec![0, 1],
            col: vec![0],
            val: vec![1.0],
        };
        assert!(matches!(
            Cholesky::factor(&broken),
            Err(FactorError::Invalid(_))
        ));
        let mut nan = Csr::identity(2);
        nan.val[1] = f64::NAN;
        assert!(matches!(
            Cholesky::factor(&nan),
            Err(FactorError::Invalid(_))
        ));
    }
}
