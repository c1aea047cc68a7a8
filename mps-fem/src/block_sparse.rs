//! 3 x 3 block sparse products for hexahedral solids: the Newmark step's
//! mass (and stiffness) products in a quarter of the bytes of CSR.
//!
//! A solid's DOFs come in node triples, so its matrices are made of 3 x 3
//! blocks: one u32 column index serves a block, and the entries are kept
//! in f32. A block of the form m I3 (the consistent or lumped mass of a
//! solid: the same coupling in each direction) is one entry; any other is
//! three columns padded to four rows, each one 256-bit lane of f64 once
//! widened. The sums are in f64, in a fixed order whatever the thread
//! count or the CPU (no FMA), and a second matrix on the pattern (the
//! stiffness, for stiffness-proportional damping) shares the pass.
//!
//! Rounding the entries to f32 perturbs the products by about 2^-24 of
//! |A| |x|: the order of the f32 envelope factor they are used with
//! ([`crate::envelope::Precision::Single`]).

use crate::sparse::Csr;

/// Block rows per parallel chunk (fixed: results do not depend on the
/// thread count).
const CHUNK: usize = 128;
/// Fewer stored f32 than this are multiplied on one thread.
const PARALLEL_MIN: usize = 256 * 1024;
/// f32 entries of a general 3 x 3 block: three columns of four (the
/// fourth zero).
const FULL: usize = 12;
/// f32 entries of an m I3 block.
const SCALAR: usize = 1;

/// One or two matrices on a shared 3 x 3 block pattern.
#[derive(Clone, Debug)]
pub struct BlockCsr {
    n: usize,
    /// Block row r holds blocks `ptr[r]..ptr[r + 1]`.
    ptr: Vec<u32>,
    /// Block column of each block.
    col: Vec<u32>,
    /// Entries per block of each matrix ([`SCALAR`] or [`FULL`]).
    sizes: Vec<usize>,
    /// The matrices' blocks, interleaved: block b's entries of all the
    /// matrices, one after the other, from `b * sizes.sum()`.
    val: Vec<f32>,
}

/// Whether every 3 x 3 block of `a` is m I3 (off-direction entries zero,
/// the three diagonal ones equal).
fn is_scalar_blocks(a: &Csr) -> bool {
    (0..a.n).all(|i| {
        let (c, v) = a.row(i);
        c.iter().zip(v).all(|(&j, &x)| {
            if i % 3 != j % 3 {
                x == 0.0
            } else {
                let (i0, j0) = (i - i % 3, j - j % 3);
                (0..3).all(|d| a.get(i0 + d, j0 + d) == x)
            }
        })
    })
}

impl BlockCsr {
    /// The matrices `mats` (one or two, same size) in blocks on the union
    /// of their patterns, or None when the size is not a multiple of 3 or
    /// there would be more than 5/4 of the blocks aligned triples need
    /// (DOFs not in node triples: CSR is then the better product).
    pub fn new(mats: &[&Csr]) -> Option<BlockCsr> {
        let n = mats.first()?.n;
        if mats.len() > 2
            || n % 3 != 0
            || mats.iter().any(|m| m.n != n)
            || n / 3 >= u32::MAX as usize
        {
            return None;
        }
        let nbr = n / 3;
        let sizes: Vec<usize> = mats
            .iter()
            .map(|m| if is_scalar_blocks(m) { SCALAR } else { FULL })
            .collect();
        // The blocks aligned triples would need (9 or 3 entries each).
        let ideal = mats
            .iter()
            .zip(&sizes)
            .map(|(m, &s)| m.nnz() / if s == FULL { 9 } else { 3 })
            .max()
            .unwrap_or(0);
        let mut ptr = Vec::with_capacity(nbr + 1);
        ptr.push(0u32);
        let mut col: Vec<u32> = Vec::new();
        let mut cols = Vec::new();
        for r in 0..nbr {
            cols.clear();
            for m in mats {
                for i in 3 * r..3 * r + 3 {
                    cols.extend(m.row(i).0.iter().map(|&j| (j / 3) as u32));
                }
            }
            cols.sort_unstable();
            cols.dedup();
            col.extend_from_slice(&cols);
            if col.len() > 5 * ideal / 4 + 1 {
                return None;
            }
            ptr.push(col.len() as u32);
        }
        let stride: usize = sizes.iter().sum();
        let mut val = vec![0.0f32; col.len() * stride];
        let mut start = 0;
        for (a, &size) in mats.iter().zip(&sizes) {
            for i in 0..n {
                let r = i / 3;
                let (s, e) = (ptr[r] as usize, ptr[r + 1] as usize);
                let (c, v) = a.row(i);
                for (&j, &x) in c.iter().zip(v) {
                    let b = s + col[s..e]
                        .binary_search(&((j / 3) as u32))
                        .expect("the union pattern holds each entry");
                    let at = b * stride + start;
                    if size == FULL {
                        val[at + 4 * (j % 3) + i % 3] = x as f32;
                    } else if i % 3 == j % 3 {
                        val[at] = x as f32;
                    }
                }
            }
            start += size;
        }
        Some(BlockCsr {
            n,
            ptr,
            col,
            sizes,
            val,
        })
    }

    pub fn n(&self) -> usize {
        self.n
    }

    /// Stored blocks.
    pub fn blocks(&self) -> usize {
        self.col.len()
    }

    /// Stored f32 entries (of all the matrices).
    pub fn stored(&self) -> usize {
        self.val.len()
    }

    /// y = add + sum over the matrices of A_m xs[m] (`add` empty: zero).
    ///
    /// # Panics
    /// If the number of vectors is not the number of matrices or a length
    /// is not n.
    pub fn mul_add(&self, xs: &[&[f64]], add: &[f64], y: &mut [f64]) {
        use rayon::prelude::*;
        let n = self.n;
        assert!(
            xs.len() == self.sizes.len()
                && xs.iter().all(|x| x.len() == n)
                && y.len() == n
                && (add.is_empty() || add.len() == n),
            "BlockCsr::mul_add: lengths"
        );
        let run = |r0: usize, ys: &mut [f64]| {
            let adds = if add.is_empty() {
                &[][..]
            } else {
                &add[3 * r0..3 * r0 + ys.len()]
            };
            rows(self, r0, xs, adds, ys);
        };
        if self.val.len() < PARALLEL_MIN {
            run(0, y);
        } else {
            y.par_chunks_mut(3 * CHUNK)
                .enumerate()
                .for_each(|(c, ys)| run(c * CHUNK, ys));
        }
    }
}

/// Block rows from `r0` into `ys`: AVX2 where the CPU has it, the same
/// operations in the same order otherwise (so the same bits).
fn rows(a: &BlockCsr, r0: usize, xs: &[&[f64]], add: &[f64], ys: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        return unsafe { rows_avx2(a, r0, xs, add, ys) };
    }
    rows_portable(a, r0, xs, add, ys)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn rows_avx2(a: &BlockCsr, r0: usize, xs: &[&[f64]], add: &[f64], ys: &mut [f64]) {
    rows_portable(a, r0, xs, add, ys)
}

/// The kernel for the matrices' layouts, one instance for each.
#[inline(always)]
fn rows_portable(a: &BlockCsr, r0: usize, xs: &[&[f64]], add: &[f64], ys: &mut [f64]) {
    match (a.sizes.as_slice(), xs) {
        ([SCALAR], [x]) => kernel::<SCALAR, 0>(a, r0, [x, x], add, ys),
        ([FULL], [x]) => kernel::<FULL, 0>(a, r0, [x, x], add, ys),
        ([SCALAR, SCALAR], [x, z]) => kernel::<SCALAR, SCALAR>(a, r0, [x, z], add, ys),
        ([SCALAR, FULL], [x, z]) => kernel::<SCALAR, FULL>(a, r0, [x, z], add, ys),
        ([FULL, SCALAR], [x, z]) => kernel::<FULL, SCALAR>(a, r0, [x, z], add, ys),
        ([FULL, FULL], [x, z]) => kernel::<FULL, FULL>(a, r0, [x, z], add, ys),
        _ => unreachable!("BlockCsr holds one or two matrices"),
    }
}

/// acc += B x for one block of `S` entries.
#[inline(always)]
fn block<const S: usize>(b: &[f32], x: &[f64], acc: &mut [f64; 4]) {
    if S == SCALAR {
        let m = b[0] as f64;
        for l in 0..3 {
            acc[l] += m * x[l];
        }
    } else {
        let mut t = [0.0f64; 4];
        for l in 0..4 {
            t[l] = (b[l] as f64 * x[0] + b[4 + l] as f64 * x[1]) + b[8 + l] as f64 * x[2];
        }
        for l in 0..4 {
            acc[l] += t[l];
        }
    }
}

/// Each block row's three sums in four f64 lanes, one block after the
/// other: matrix A (`A` entries a block) times xs[0], then matrix B (`B`
/// entries, 0: none) times xs[1].
#[inline(always)]
fn kernel<const A: usize, const B: usize>(
    a: &BlockCsr,
    r0: usize,
    xs: [&[f64]; 2],
    add: &[f64],
    ys: &mut [f64],
) {
    let stride = A + B;
    for (k, y3) in ys.chunks_exact_mut(3).enumerate() {
        let r = r0 + k;
        let (s, e) = (a.ptr[r] as usize, a.ptr[r + 1] as usize);
        let mut acc = [0.0f64; 4];
        for (&c, v) in a.col[s..e]
            .iter()
            .zip(a.val[s * stride..e * stride].chunks_exact(stride))
        {
            let c = 3 * c as usize;
            block::<A>(&v[..A], &xs[0][c..c + 3], &mut acc);
            if B > 0 {
                block::<B>(&v[A..], &xs[1][c..c + 3], &mut acc);
            }
        }
        if add.is_empty() {
            y3.copy_from_slice(&acc[..3]);
        } else {
            for l in 0..3 {
                y3[l] = add[3 * k + l] + acc[l];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sparse::Triplets;

    /// A symmetric matrix of 3 x 3 blocks on a chain of `nodes` nodes
    /// (each coupled to the next two), entries of varied size.
    fn chain(nodes: usize, seed: f64) -> Csr {
        let n = 3 * nodes;
        let mut t = Triplets::new(n);
        for p in 0..nodes {
            for q in p..(p + 3).min(nodes) {
                for a in 0..3 {
                    for b in 0..3 {
                        let (i, j) = (3 * p + a, 3 * q + b);
                        let v = ((i * 7 + j * 13) as f64 * seed).sin() * 1e3;
                        t.add(i, j, v);
                        if i != j {
                            t.add(j, i, v);
                        }
                    }
                }
            }
        }
        Csr::from_triplets(&t)
    }

    /// A chain's scalar couplings times I3: the form of a solid's mass.
    fn kron(nodes: usize, seed: f64) -> Csr {
        let mut t = Triplets::new(3 * nodes);
        for p in 0..nodes {
            for q in p..(p + 3).min(nodes) {
                let v = 1.0 + ((p * 3 + q) as f64 * seed).sin().abs();
                for a in 0..3 {
                    t.add(3 * p + a, 3 * q + a, v);
                    if p != q {
                        t.add(3 * q + a, 3 * p + a, v);
                    }
                }
            }
        }
        Csr::from_triplets(&t)
    }

    fn csr_product(a: &Csr, x: &[f64]) -> Vec<f64> {
        let mut y = vec![0.0; a.n];
        a.mul_vec(x, &mut y);
        y
    }

    /// Against the f64 CSR product: the f32 entries' rounding, 2^-24
    /// relative to |A| |x| (and some, for the sums: 1e-6).
    #[test]
    fn block_products_match_csr_to_the_rounding_of_f32() {
        // Large enough for the parallel path (> PARALLEL_MIN blocks).
        let (m, k) = (kron(7000, 0.37), chain(7000, 1.1));
        let n = m.n;
        let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.013).cos()).collect();
        let z: Vec<f64> = (0..n).map(|i| ((i * 5 % 11) as f64) - 5.0).collect();
        let f: Vec<f64> = (0..n).map(|i| i as f64).collect();
        let one = BlockCsr::new(&[&m]).expect("aligned blocks");
        assert_eq!(one.sizes, [SCALAR]);
        let two = BlockCsr::new(&[&m, &k]).expect("aligned blocks");
        assert_eq!(two.sizes, [SCALAR, FULL]);
        // The parallel path is taken.
        assert!(two.stored() > PARALLEL_MIN);
        let (mut y1, mut y2) = (vec![0.0; n], vec![0.0; n]);
        one.mul_add(&[&x], &[], &mut y1);
        two.mul_add(&[&x, &z], &f, &mut y2);
        let (mx, kz) = (csr_product(&m, &x), csr_product(&k, &z));
        let absx: Vec<f64> = x.iter().map(|v| v.abs()).collect();
        let absz: Vec<f64> = z.iter().map(|v| v.abs()).collect();
        let abs = |a: &Csr| Csr {
            val: a.val.iter().map(|v| v.abs()).collect(),
            ..a.clone()
        };
        let (bm, bk) = (csr_product(&abs(&m), &absx), csr_product(&abs(&k), &absz));
        let mut rounding_seen = false;
        for i in 0..n {
            assert!((y1[i] - mx[i]).abs() <= 1e-6 * bm[i], "row {i}");
            let want = f[i] + mx[i] + kz[i];
            assert!((y2[i] - want).abs() <= 1e-6 * (bm[i] + bk[i]) + 1e-12 * f[i]);
            rounding_seen |= y1[i] != mx[i];
        }
        assert!(rounding_seen, "f32 entries leave a trace");
    }

    /// The AVX2 kernel gives the portable one's bits.
    #[test]
    fn the_vector_kernel_is_bitwise_the_portable_one() {
        let (m, k) = (chain(50, 0.37), chain(50, 1.1));
        let b = BlockCsr::new(&[&m, &k]).unwrap();
        let x: Vec<f64> = (0..m.n).map(|i| (i as f64 * 0.7).sin()).collect();
        let z: Vec<f64> = (0..m.n).map(|i| (i as f64 * 0.3).cos() * 1e-3).collect();
        let (mut p, mut q) = (vec![0.0; m.n], vec![0.0; m.n]);
        rows(&b, 0, &[&x, &z], &[], &mut p);
        rows_portable(&b, 0, &[&x, &z], &[], &mut q);
        assert!(p.iter().zip(&q).all(|(a, b)| a.to_bits() == b.to_bits()));
        let s = BlockCsr::new(&[&kron(50, 0.2), &m]).unwrap();
        assert_eq!(s.sizes, [SCALAR, FULL]);
        rows(&s, 0, &[&x, &z], &[], &mut p);
        rows_portable(&s, 0, &[&x, &z], &[], &mut q);
        assert!(p.iter().zip(&q).all(|(a, b)| a.to_bits() == b.to_bits()));
    }

    /// DOFs not in aligned triples (one DOF dropped at the front) are left
    /// to CSR; sizes not a multiple of 3 too.
    #[test]
    fn unaligned_matrices_are_refused() {
        let m = chain(40, 0.5);
        let shifted = m.submatrix(&(1..m.n - 2).collect::<Vec<_>>());
        assert!(BlockCsr::new(&[&shifted]).is_none());
        let odd = m.submatrix(&(0..m.n - 1).collect::<Vec<_>>());
        assert!(BlockCsr::new(&[&odd]).is_none());
        assert!(BlockCsr::new(&[&m]).is_some());
    }
}
