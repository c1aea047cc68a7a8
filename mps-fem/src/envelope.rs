//! Envelope (profile) Cholesky for band-ordered solids: the structural
//! step's back-substitution (Eq. 14 with Newmark's effective stiffness) on
//! both cores.
//!
//! A slender hexahedral body ordered along its length has a band matrix;
//! storing each row of L from its first nonzero column on (the envelope)
//! holds fewer entries than faer's supernodal factor (40 x 4 x 10 box:
//! 1.21 M against 1.48 M) and every solve is a stream of contiguous dot
//! products (forward) and axpys (backward, the same rows last first: the
//! rows the forward pass left in cache are read again first, and the next
//! step's forward pass starts where the backward one ended). The matrix is split by a separator S, the DOFs of
//! the second half joined to the first: the first half A (in band order)
//! and the second half B (in reverse band order) have no entries between
//! them, so their forward and backward substitutions run at once on two
//! threads, and only the few rows of S, last, are sequential. Results do
//! not depend on the thread count.

use crate::sparse::{Csr, FactorError, SINGULAR_PIVOT_RATIO};

/// Fewer unknowns than this are not split (the thread hand-off would cost
/// more than the half solve saves).
const SPLIT_MIN: usize = 2000;

/// A row of L: up to two column ranges `[start, end)`, the last one ending
/// with the diagonal, stored one after the other from `offset`.
#[derive(Clone, Debug)]
struct Row {
    segs: [(usize, usize); 2],
    offset: usize,
}

impl Row {
    fn segments(&self) -> impl Iterator<Item = (usize, usize, usize)> + '_ {
        let mut off = self.offset;
        self.segs.iter().filter(|s| s.1 > s.0).map(move |&(a, b)| {
            let o = off;
            off += b - a;
            (a, b, o)
        })
    }
}

/// `L L^T = P A P^T` in envelope storage with an optional two-way split.
#[derive(Clone, Debug)]
pub struct EnvelopeCholesky {
    /// `perm[k]`: the original row eliminated k-th.
    perm: Vec<usize>,
    rows: Vec<Row>,
    /// The rows' entries.
    storage: Storage,
    /// The diagonal of L (f64 whatever the storage).
    diag: Vec<f64>,
    /// Rows `0..na` (A) and `na..na + nb` (B) are independent; the rest is S.
    na: usize,
    nb: usize,
    work: Vec<f64>,
}

/// How the entries of L are kept.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precision {
    Double,
    /// Entries rounded to f32 after an f64 factorisation (the diagonal
    /// stays f64): the solve is then exact for L~ L~^T = A + E, a fixed
    /// symmetric positive definite perturbation with |E| of order 2^-24
    /// |L| |L^T|, and each pass streams half the bytes.
    Single,
}

#[derive(Clone, Debug)]
enum Storage {
    Double(Vec<f64>),
    Single(Vec<f32>),
}

/// The split of a band order: A the first half, S the DOFs of the second
/// half with an entry in A, B the rest of the second half (reversed, so
/// that its rows next to S come last). Returns the new order and the sizes
/// of A and B, or the order unsplit when the separator is not small.
fn split(a: &Csr, order: &[usize]) -> (Vec<usize>, usize, usize) {
    let n = order.len();
    if n < SPLIT_MIN {
        return (order.to_vec(), n, 0);
    }
    let half = n / 2;
    let mut in_a = vec![false; n];
    for &d in &order[..half] {
        in_a[d] = true;
    }
    let touches_a = |d: usize| a.row(d).0.iter().any(|&j| in_a[j]);
    let (s, b): (Vec<usize>, Vec<usize>) = order[half..].iter().partition(|&&d| touches_a(d));
    if s.len() > n / 8 {
        return (order.to_vec(), n, 0);
    }
    let mut out = order[..half].to_vec();
    let nb = b.len();
    out.extend(b.into_iter().rev());
    out.extend(s);
    (out, half, nb)
}

impl EnvelopeCholesky {
    /// Factorises the symmetric positive definite `a` eliminating in `order`
    /// (a band order along the body; `order[k]` is the row eliminated k-th).
    /// Refuses what [`crate::sparse::Cholesky`] refuses: broken or
    /// non-symmetric input, non-positive and vanishing pivots.
    pub fn factor(
        a: &Csr,
        order: &[usize],
        precision: Precision,
    ) -> Result<EnvelopeCholesky, FactorError> {
        a.check().map_err(FactorError::Invalid)?;
        if a.val.iter().any(|v| !v.is_finite()) {
            return Err(FactorError::Invalid("a non-finite entry".into()));
        }
        if !a.is_symmetric(1e-12) {
            return Err(FactorError::NotSymmetric);
        }
        let n = a.n;
        let mut seen = vec![false; n];
        if order.len() != n
            || order
                .iter()
                .any(|&k| k >= n || std::mem::replace(&mut seen[k], true))
        {
            return Err(FactorError::Invalid(
                "the ordering is not a permutation".into(),
            ));
        }
        let (perm, na, nb) = split(a, order);
        let mut inv = vec![0usize; n];
        for (k, &p) in perm.iter().enumerate() {
            inv[p] = k;
        }
        // Envelope of each row: in A or B one range; in S a range in A's
        // columns and one from B's (or S's) first column to the diagonal.
        let nab = na + nb;
        let mut rows = Vec::with_capacity(n);
        let mut offset = 0;
        for (i, &old) in perm.iter().enumerate() {
            let cols = a.row(old).0.iter().map(|&j| inv[j]).filter(|&j| j <= i);
            let segs = if i < nab {
                let first = cols.min().unwrap_or(i);
                [(i, i), (first, i + 1)]
            } else {
                let (mut fa, mut fb) = (na, nab);
                for j in cols {
                    if j < na {
                        fa = fa.min(j);
                    } else {
                        fb = fb.min(j);
                    }
                }
                [(fa, na), (fb, i + 1)]
            };
            let len: usize = segs.iter().map(|s| s.1 - s.0).sum();
            rows.push(Row { segs, offset });
            offset += len;
        }
        let mut val = vec![0.0; offset];
        let at = |r: &Row, j: usize| {
            r.segments()
                .find(|&(s, e, _)| j >= s && j < e)
                .map(|(s, _, o)| o + j - s)
        };
        for (i, &old) in perm.iter().enumerate() {
            let (c, v) = a.row(old);
            for (&j, &x) in c.iter().zip(v) {
                let j = inv[j];
                if j <= i {
                    let p = at(&rows[i], j).expect("the envelope holds the pattern");
                    val[p] = x;
                }
            }
        }
        // Row-by-row (Crout) elimination: L_ij = (A_ij - L_i. L_j.) / L_jj.
        for i in 0..n {
            let ri = rows[i].clone();
            for (s, e, o) in ri.segments() {
                for j in s..e {
                    let mut sum = val[o + j - s];
                    for (si, ei, oi) in ri.segments() {
                        for (sj, ej, oj) in rows[j].segments() {
                            let lo = si.max(sj);
                            let hi = ei.min(ej).min(j);
                            if lo < hi {
                                sum -= dot(
                                    &val[oi + lo - si..oi + hi - si],
                                    &val[oj + lo - sj..oj + hi - sj],
                                );
                            }
                        }
                    }
                    if j < i {
                        let rj = &rows[j];
                        let diag =
                            rj.offset + rj.segments().map(|(a, b, _)| b - a).sum::<usize>() - 1;
                        val[o + j - s] = sum / val[diag];
                    } else {
                        let orig = a.get(perm[i], perm[i]);
                        if sum.is_nan() || sum <= 0.0 {
                            return Err(FactorError::NotPositiveDefinite { pivot: i });
                        }
                        let ratio = sum / orig;
                        if ratio.is_nan() || ratio <= SINGULAR_PIVOT_RATIO {
                            return Err(FactorError::Singular {
                                dof: perm[i],
                                ratio,
                            });
                        }
                        val[o + j - s] = sum.sqrt();
                    }
                }
            }
        }
        let diag = rows
            .iter()
            .map(|r| {
                let (s, e, o) = r.segments().last().expect("a row holds its diagonal");
                val[o + e - s - 1]
            })
            .collect();
        let storage = match precision {
            Precision::Double => Storage::Double(val),
            Precision::Single => Storage::Single(val.iter().map(|&v| v as f32).collect()),
        };
        Ok(EnvelopeCholesky {
            perm,
            rows,
            storage,
            diag,
            na,
            nb,
            work: vec![0.0; n],
        })
    }

    /// Stored entries of L.
    pub fn factor_len(&self) -> usize {
        match &self.storage {
            Storage::Double(v) => v.len(),
            Storage::Single(v) => v.len(),
        }
    }

    /// Unknowns in each of the two halves solved at once (0 and all when
    /// the matrix was not split), and in the separator.
    pub fn split_sizes(&self) -> (usize, usize, usize) {
        (self.na, self.nb, self.perm.len() - self.na - self.nb)
    }

    /// Overwrites `b` with the solution of A x = b.
    ///
    /// # Panics
    /// If `b.len()` is not the matrix dimension.
    pub fn solve_in_place(&mut self, b: &mut [f64]) {
        let n = self.perm.len();
        assert_eq!(b.len(), n, "EnvelopeCholesky::solve_in_place: length");
        let x = &mut self.work;
        for (xk, &p) in x.iter_mut().zip(&self.perm) {
            *xk = b[p];
        }
        let parts = Parts {
            rows: &self.rows,
            diag: &self.diag,
            na: self.na,
            nab: self.na + self.nb,
        };
        match &self.storage {
            Storage::Double(v) => parts.solve(v, x),
            Storage::Single(v) => parts.solve(v, x),
        }
        for (xk, &p) in x.iter().zip(&self.perm) {
            b[p] = *xk;
        }
    }
}

/// A stored entry of L: f64, or f32 for half the memory traffic.
trait Entry: Copy + Into<f64> + Send + Sync {
    /// Four consecutive entries widened to f64 lanes.
    ///
    /// # Safety
    /// `p` must point at four readable entries and the CPU must have AVX.
    #[cfg(target_arch = "x86_64")]
    unsafe fn load4(p: *const Self) -> std::arch::x86_64::__m256d;
}

impl Entry for f64 {
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn load4(p: *const f64) -> std::arch::x86_64::__m256d {
        // SAFETY: the caller's contract.
        unsafe { std::arch::x86_64::_mm256_loadu_pd(p) }
    }
}

impl Entry for f32 {
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn load4(p: *const f32) -> std::arch::x86_64::__m256d {
        use std::arch::x86_64::{_mm256_cvtps_pd, _mm_loadu_ps};
        // SAFETY: the caller's contract.
        unsafe { _mm256_cvtps_pd(_mm_loadu_ps(p)) }
    }
}

/// A contiguous dot product in a fixed order: sixteen accumulators (four
/// groups of four lanes) over blocks of 16, then blocks of 4 into the first
/// group, the groups and lanes summed pairwise, the last 0-3 terms one by
/// one. Four independent chains of additions keep a core's adders busy on
/// the substitutions' rows (about 190 entries each for the 40 x 4 x 10 box).
fn dot_portable<T: Entry>(a: &[T], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (m16, m4) = (n - n % 16, n - n % 4);
    let mut s = [0.0; 16];
    for k in (0..m16).step_by(16) {
        for q in 0..16 {
            s[q] += a[k + q].into() * b[k + q];
        }
    }
    for k in (m16..m4).step_by(4) {
        for l in 0..4 {
            s[l] += a[k + l].into() * b[k + l];
        }
    }
    let v: [f64; 4] = std::array::from_fn(|l| (s[l] + s[4 + l]) + (s[8 + l] + s[12 + l]));
    let mut t = (v[0] + v[1]) + (v[2] + v[3]);
    for (x, y) in a[m4..n].iter().zip(&b[m4..n]) {
        t += (*x).into() * y;
    }
    t
}

/// [`dot_portable`] in 256-bit lanes: the same products and sums in the
/// same order (no FMA), so the same bits.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn dot_avx2<T: Entry>(a: &[T], b: &[f64]) -> f64 {
    use std::arch::x86_64::*;
    let n = a.len().min(b.len());
    let (m16, m4) = (n - n % 16, n - n % 4);
    let (pa, pb) = (a.as_ptr(), b.as_ptr());
    let mut s = [_mm256_setzero_pd(); 4];
    let mut k = 0;
    while k < m16 {
        for (q, sq) in s.iter_mut().enumerate() {
            // SAFETY: k + 16 <= m16 <= both lengths.
            unsafe {
                let o = k + 4 * q;
                *sq = _mm256_add_pd(
                    *sq,
                    _mm256_mul_pd(T::load4(pa.add(o)), _mm256_loadu_pd(pb.add(o))),
                );
            }
        }
        k += 16;
    }
    while k < m4 {
        // SAFETY: k + 4 <= m4 <= both lengths.
        unsafe {
            s[0] = _mm256_add_pd(
                s[0],
                _mm256_mul_pd(T::load4(pa.add(k)), _mm256_loadu_pd(pb.add(k))),
            );
        }
        k += 4;
    }
    let mut v = [0.0; 4];
    let sum = _mm256_add_pd(_mm256_add_pd(s[0], s[1]), _mm256_add_pd(s[2], s[3]));
    // SAFETY: v holds four f64.
    unsafe { _mm256_storeu_pd(v.as_mut_ptr(), sum) };
    let mut t = (v[0] + v[1]) + (v[2] + v[3]);
    for (x, y) in a[m4..n].iter().zip(&b[m4..n]) {
        t += (*x).into() * y;
    }
    t
}

/// The dot product of the solve: AVX2 where the CPU has it.
fn dot<T: Entry>(a: &[T], b: &[f64]) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        return unsafe { dot_avx2(a, b) };
    }
    dot_portable(a, b)
}

/// The structure of the factor, borrowed for a solve.
struct Parts<'a> {
    rows: &'a [Row],
    diag: &'a [f64],
    na: usize,
    nab: usize,
}

impl Parts<'_> {
    /// Forward substitution of single-range rows (`x` starts at column
    /// `base`).
    fn forward<T: Entry>(&self, range: (usize, usize), val: &[T], x: &mut [f64]) {
        let base = range.0;
        for i in range.0..range.1 {
            let r = &self.rows[i];
            let s = r.segs[1].0;
            let sum = dot(&val[r.offset..r.offset + i - s], &x[s - base..i - base]);
            x[i - base] = (x[i - base] - sum) / self.diag[i];
        }
    }

    /// Backward substitution (L^T) of single-range rows, last first: each
    /// solved unknown is taken out of the rows above by an axpy along its
    /// row of L.
    fn backward<T: Entry>(&self, range: (usize, usize), val: &[T], x: &mut [f64]) {
        let base = range.0;
        for i in (range.0..range.1).rev() {
            let r = &self.rows[i];
            let s = r.segs[1].0;
            let k = i - base;
            let xi = x[k] / self.diag[i];
            x[k] = xi;
            sub_scaled(&val[r.offset..r.offset + i - s], xi, &mut x[s - base..k]);
        }
    }

    fn solve<T: Entry>(&self, val: &[T], x: &mut [f64]) {
        let (na, nab, n) = (self.na, self.nab, x.len());
        {
            let (xa, rest) = x.split_at_mut(na);
            let xb = &mut rest[..nab - na];
            rayon::join(
                || self.forward((0, na), val, xa),
                || self.forward((na, nab), val, xb),
            );
        }
        // The separator: rows of two ranges, forward then backward.
        for i in nab..n {
            let mut sum = 0.0;
            for (s, e, o) in self.rows[i].segments() {
                let hi = e.min(i);
                sum += dot(&val[o..o + hi - s], &x[s..hi]);
            }
            x[i] = (x[i] - sum) / self.diag[i];
        }
        for i in (nab..n).rev() {
            let xi = x[i] / self.diag[i];
            x[i] = xi;
            for (s, e, o) in self.rows[i].segments() {
                let hi = e.min(i);
                sub_scaled(&val[o..o + hi - s], xi, &mut x[s..hi]);
            }
        }
        let (xa, rest) = x.split_at_mut(na);
        let xb = &mut rest[..nab - na];
        rayon::join(
            || self.backward((0, na), val, xa),
            || self.backward((na, nab), val, xb),
        );
    }
}

/// y -= s a, entry by entry (no FMA: the same bits with or without AVX2).
fn sub_scaled<T: Entry>(a: &[T], s: f64, y: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        return unsafe { sub_scaled_avx2(a, s, y) };
    }
    sub_scaled_portable(a, s, y)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn sub_scaled_avx2<T: Entry>(a: &[T], s: f64, y: &mut [f64]) {
    sub_scaled_portable(a, s, y)
}

#[inline(always)]
fn sub_scaled_portable<T: Entry>(a: &[T], s: f64, y: &mut [f64]) {
    for (yi, ai) in y.iter_mut().zip(a) {
        *yi -= s * (*ai).into();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sparse::{Cholesky, Triplets};

    /// A 3D grid graph Laplacian (degree on the diagonal) plus a diagonal
    /// shift: SPD with a band structure for shift > 0, singular at 0.
    fn grid(nx: usize, ny: usize, nz: usize, shift: f64) -> Csr {
        let id = |i: usize, j: usize, k: usize| i + nx * (j + ny * k);
        let n = nx * ny * nz;
        let mut t = Triplets::new(n);
        let mut degree = vec![shift; n];
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let p = id(i, j, k);
                    let mut link = |q: usize| {
                        t.add(p, q, -1.0);
                        t.add(q, p, -1.0);
                        degree[p] += 1.0;
                        degree[q] += 1.0;
                    };
                    if i + 1 < nx {
                        link(id(i + 1, j, k));
                    }
                    if j + 1 < ny {
                        link(id(i, j + 1, k));
                    }
                    if k + 1 < nz {
                        link(id(i, j, k + 1));
                    }
                }
            }
        }
        for (p, d) in degree.into_iter().enumerate() {
            t.add(p, p, d);
        }
        Csr::from_triplets(&t)
    }

    fn check_against_faer(
        (nx, ny, nz): (usize, usize, usize),
        shift: f64,
        precision: Precision,
        tol: f64,
    ) -> (usize, usize, usize) {
        let a = grid(nx, ny, nz, shift);
        let n = a.n;
        // Band order along the long axis x (index order is x fastest).
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by_key(|&p| (p % nx, p / nx));
        let mut env = EnvelopeCholesky::factor(&a, &order, precision).unwrap();
        let mut faer = Cholesky::factor(&a).unwrap();
        let b: Vec<f64> = (0..n).map(|i| ((i * 37) % 17) as f64 - 8.0).collect();
        let (mut x, mut y) = (b.clone(), b.clone());
        env.solve_in_place(&mut x);
        faer.solve_in_place(&mut y);
        let scale = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let err = x
            .iter()
            .zip(&y)
            .fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
        assert!(err < tol * scale, "envelope vs faer: {err:e} of {scale:e}");
        env.split_sizes()
    }

    #[test]
    fn a_small_band_is_solved_unsplit() {
        let (na, nb, ns) = check_against_faer((20, 3, 4), 0.01, Precision::Double, 1e-12);
        assert_eq!((na, nb, ns), (240, 0, 0));
    }

    #[test]
    fn a_long_band_is_split_in_two_halves_and_a_thin_separator() {
        let (na, nb, ns) = check_against_faer((200, 4, 5), 0.01, Precision::Double, 1e-12);
        assert_eq!(na, 2000);
        // The separator is one slab of the grid (4 x 5 nodes).
        assert_eq!(ns, 20);
        assert_eq!(nb, 4000 - na - ns);
    }

    /// Single-precision entries: the error is that of a solve with a
    /// matrix perturbed by about kappa 2^-24 (kappa about 13 with shift 1).
    #[test]
    fn single_precision_entries_solve_to_the_rounding_of_f32() {
        check_against_faer((200, 4, 5), 1.0, Precision::Single, 1e-5);
        // And it is not simply exact: f32 rounding shows at 1e-9.
        let a = grid(200, 4, 5, 1.0);
        let order: Vec<usize> = (0..a.n).collect();
        let mut s = EnvelopeCholesky::factor(&a, &order, Precision::Single).unwrap();
        let mut d = EnvelopeCholesky::factor(&a, &order, Precision::Double).unwrap();
        let b: Vec<f64> = (0..a.n).map(|i| (i % 7) as f64).collect();
        let (mut x, mut y) = (b.clone(), b.clone());
        s.solve_in_place(&mut x);
        d.solve_in_place(&mut y);
        let err = x
            .iter()
            .zip(&y)
            .fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
        assert!(err > 1e-12, "{err:e}");
    }

    /// The AVX2 dot product gives the portable one's bits (same products,
    /// same order of sums), so results do not depend on the CPU.
    #[test]
    fn the_vector_dot_product_is_bitwise_the_portable_one() {
        let a: Vec<f64> = (0..203).map(|i| (i as f64 * 0.37).sin() * 1e3).collect();
        let a32: Vec<f32> = a.iter().map(|&v| v as f32).collect();
        let b: Vec<f64> = (0..203).map(|i| (i as f64 * 1.3).cos() / 7.0).collect();
        for n in [0, 1, 3, 4, 5, 7, 8, 9, 15, 16, 17, 20, 31, 64, 203] {
            assert_eq!(
                dot(&a[..n], &b[..n]).to_bits(),
                dot_portable(&a[..n], &b[..n]).to_bits()
            );
            assert_eq!(
                dot(&a32[..n], &b[..n]).to_bits(),
                dot_portable(&a32[..n], &b[..n]).to_bits()
            );
        }
    }

    #[test]
    fn singular_and_indefinite_matrices_are_refused() {
        // Laplacian without shift on a free grid: singular (constant mode).
        let a = grid(50, 3, 3, 0.0);
        let order: Vec<usize> = (0..a.n).collect();
        assert!(matches!(
            EnvelopeCholesky::factor(&a, &order, Precision::Double),
            Err(FactorError::Singular { .. }) | Err(FactorError::NotPositiveDefinite { .. })
        ));
        let b = grid(10, 2, 2, -3.0);
        let order: Vec<usize> = (0..b.n).collect();
        assert!(matches!(
            EnvelopeCholesky::factor(&b, &order, Precision::Double),
            Err(FactorError::NotPositiveDefinite { .. })
        ));
        assert!(matches!(
            EnvelopeCholesky::factor(&b, &[0, 0, 1], Precision::Double),
            Err(FactorError::Invalid(_))
        ));
    }
}
