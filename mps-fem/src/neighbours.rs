//! Background-grid neighbour search (Section 2.1, after Marrone et al. [67]).
//!
//! The grid covers a fixed box (the domain) with cells of one influence radius
//! and a one-cell pad on every side, so a particle's 3^D stencil never leaves
//! the grid. Particles are counting-sorted by cell; the caller permutes its
//! arrays into that order so that neighbours lie close in memory. The search
//! then builds one full neighbour list (CSR) at the largest radius (the
//! Laplacian's), each particle's neighbours within the smaller density
//! radius first, so the operators at that radius (Eqs. 4, 5, 9, 11, the
//! collisions) visit a quarter of the pairs in 2D; every operator still
//! filters by its own radius. A later MPI build owns a set of
//! cells plus a halo of this same grid.

use crate::vector::Vector;
use rayon::prelude::*;

/// A particle outside the grid's box.
#[derive(Debug, Clone, PartialEq)]
pub struct OutOfDomain {
    pub index: usize,
}

#[derive(Clone, Debug)]
pub struct Grid<const D: usize> {
    origin: Vector<D>,
    cell: f64,
    /// Cells along each axis, the pad included.
    dims: [usize; D],
    /// Linear offsets of the 3^(D-1) rows of the 3^D stencil, each row's
    /// middle cell: the three cells of a row are consecutive along axis 0,
    /// so their particles are one run of the sorted order.
    stencil: Vec<isize>,
    /// Particle indices sorted by cell (stable: equal cells keep index order).
    pub order: Vec<u32>,
    /// `order[cell_start[c]..cell_start[c+1]]` are the particles in cell c.
    cell_start: Vec<u32>,
    /// `order` is the identity (the caller permuted its arrays).
    sorted: bool,
}

impl<const D: usize> Grid<D> {
    /// A grid over the box `[lo, hi]` with cells of size `cell`.
    pub fn new(lo: Vector<D>, hi: Vector<D>, cell: f64) -> Self {
        let mut dims = [0usize; D];
        for a in 0..D {
            dims[a] = ((hi[a] - lo[a]) / cell).ceil().max(1.0) as usize + 2;
        }
        let origin = lo - Vector::<D>::repeat(cell);
        let mut stencil = vec![0isize];
        let mut stride = dims[0] as isize;
        for d in dims.iter().skip(1) {
            let prev = stencil.clone();
            stencil.clear();
            for k in -1..=1 {
                stencil.extend(prev.iter().map(|s| s + k * stride));
            }
            stride *= *d as isize;
        }
        let ncells: usize = dims.iter().product();
        Grid {
            origin,
            cell,
            dims,
            stencil,
            order: Vec::new(),
            cell_start: vec![0; ncells + 1],
            sorted: false,
        }
    }

    pub fn cell_size(&self) -> f64 {
        self.cell
    }

    /// The lower and upper corners of the region particles may occupy.
    pub fn bounds(&self) -> (Vector<D>, Vector<D>) {
        let lo = self.origin + Vector::<D>::repeat(self.cell);
        let mut hi = self.origin;
        for a in 0..D {
            hi[a] += (self.dims[a] - 1) as f64 * self.cell;
        }
        (lo, hi)
    }

    /// Linear cell of a point, or None outside the unpadded region.
    #[inline]
    fn cell_of(&self, p: &Vector<D>) -> Option<usize> {
        let mut c = 0usize;
        let mut stride = 1usize;
        for a in 0..D {
            let f = ((p[a] - self.origin[a]) / self.cell).floor();
            // NaN fails both comparisons and is refused too.
            if !(f >= 1.0 && f <= (self.dims[a] - 2) as f64) {
                return None;
            }
            c += f as usize * stride;
            stride *= self.dims[a];
        }
        Some(c)
    }

    /// Counting-sorts the particles by cell. Afterwards `order` lists them
    /// cell by cell; permute the particle arrays with it and call
    /// [`Grid::assume_sorted`], or use `order` as an indirection.
    pub fn build(&mut self, pos: &[Vector<D>]) -> Result<(), OutOfDomain> {
        let cells: Vec<u32> = pos
            .par_iter()
            .map(|p| self.cell_of(p).map(|c| c as u32).unwrap_or(u32::MAX))
            .collect();
        if let Some(index) = cells.iter().position(|&c| c == u32::MAX) {
            return Err(OutOfDomain { index });
        }
        self.cell_start.iter_mut().for_each(|c| *c = 0);
        for &c in &cells {
            self.cell_start[c as usize + 1] += 1;
        }
        for k in 1..self.cell_start.len() {
            self.cell_start[k] += self.cell_start[k - 1];
        }
        let mut next = self.cell_start.clone();
        self.sorted = false;
        self.order.resize(pos.len(), 0);
        for (i, &c) in cells.iter().enumerate() {
            let slot = &mut next[c as usize];
            self.order[*slot as usize] = i as u32;
            *slot += 1;
        }
        Ok(())
    }

    /// After the caller permuted its arrays by `order`, index k is particle k.
    pub fn assume_sorted(&mut self) {
        self.order
            .iter_mut()
            .enumerate()
            .for_each(|(k, o)| *o = k as u32);
        self.sorted = true;
    }

    /// Calls `f(j)` for every particle in the 3^D cells around point `p`
    /// (candidates: the caller filters by distance). `p` must be in the grid.
    #[inline]
    pub fn for_each_candidate(&self, p: &Vector<D>, mut f: impl FnMut(usize)) {
        let Some(c) = self.cell_of(p) else { return };
        for s in &self.stencil {
            let cc = (c as isize + s) as usize;
            // Cells cc - 1, cc, cc + 1 (the pad keeps them in the grid).
            let (a, b) = (self.cell_start[cc - 1], self.cell_start[cc + 2]);
            if self.sorted {
                (a as usize..b as usize).for_each(&mut f);
            } else {
                for k in a..b {
                    f(self.order[k as usize] as usize);
                }
            }
        }
    }

    /// Every particle within `radius` (<= the cell size) of point `p`, with its
    /// offset `r_j - p` and distance.
    pub fn for_each_near_point(
        &self,
        pos: &[Vector<D>],
        p: &Vector<D>,
        radius: f64,
        mut f: impl FnMut(usize, Vector<D>, f64),
    ) {
        let r2max = radius * radius;
        self.for_each_candidate(p, |j| {
            let d = pos[j] - p;
            let r2 = d.norm_squared();
            if r2 < r2max {
                f(j, d, r2.sqrt());
            }
        });
    }
}

/// Particles per chunk of the lists: each chunk is built by one task and
/// stored in its own vector.
const CHUNK: usize = 1024;

/// Full neighbour lists, stored per chunk of [`CHUNK`] particles: the
/// particles `j != i` within the radius of particle i, the first `near[i]`
/// of them within the near radius, each part in grid order. Each chunk's
/// task writes its lists into a scratch buffer and copies them into the
/// chunk's own vector, which keeps its capacity from step to step: the
/// lists are never held twice (one contiguous list joined from per-task
/// pieces was, at the peak of every search).
#[derive(Clone, Debug, Default)]
pub struct NeighbourList {
    /// Per chunk c, its particles' lists back to back.
    chunks: Vec<Vec<u32>>,
    /// Particle i's list is `chunks[c][start[i + c]..start[i + c + 1]]`,
    /// c = i / CHUNK: each chunk's offsets end with its length.
    start: Vec<u32>,
    near: Vec<u32>,
    /// The radius of the near prefix (the build's radius if none was given).
    pub near_radius: f64,
}

impl NeighbourList {
    /// Builds the lists at `radius` (at most the grid's cell size).
    pub fn build<const D: usize>(&mut self, grid: &Grid<D>, pos: &[Vector<D>], radius: f64) {
        self.build_for(grid, pos, radius, |_| true);
    }

    /// Builds the lists of the particles that `wanted(i)` selects (the
    /// others get empty lists but still appear in everyone else's).
    pub fn build_for<const D: usize>(
        &mut self,
        grid: &Grid<D>,
        pos: &[Vector<D>],
        radius: f64,
        wanted: impl Fn(usize) -> bool + Sync,
    ) {
        self.build_split(grid, pos, radius, radius, wanted);
    }

    /// As [`NeighbourList::build_for`], each list starting with the
    /// neighbours within `near_radius` (at most `radius`).
    pub fn build_split<const D: usize>(
        &mut self,
        grid: &Grid<D>,
        pos: &[Vector<D>],
        radius: f64,
        near_radius: f64,
        wanted: impl Fn(usize) -> bool + Sync,
    ) {
        debug_assert!(radius <= grid.cell_size() * (1.0 + 1e-12));
        debug_assert!(near_radius <= radius);
        let r2max = radius * radius;
        let r2near = near_radius * near_radius;
        let n = pos.len();
        let nchunks = n.div_ceil(CHUNK);
        self.near_radius = near_radius;
        self.chunks.truncate(nchunks);
        self.chunks.resize_with(nchunks, Vec::new);
        self.start.resize(n + nchunks, 0);
        self.near.resize(n, 0);
        // The chunks' pieces of `start` (CHUNK + 1 each, the last shorter)
        // and `near`.
        let mut starts: Vec<&mut [u32]> = Vec::with_capacity(nchunks);
        let mut rest = self.start.as_mut_slice();
        for c in 0..nchunks {
            let len = ((c + 1) * CHUNK).min(n) - c * CHUNK + 1;
            let (a, b) = rest.split_at_mut(len);
            starts.push(a);
            rest = b;
        }
        self.chunks
            .par_iter_mut()
            .zip(starts)
            .zip(self.near.par_chunks_mut(CHUNK))
            .enumerate()
            .for_each_init(
                || (Vec::new(), Vec::new()),
                |(list, far), (c, ((dst, start), nears))| {
                    list.clear();
                    for (o, i) in (c * CHUNK..((c + 1) * CHUNK).min(n)).enumerate() {
                        start[o] = list.len() as u32;
                        let before = list.len();
                        if wanted(i) {
                            let pi = pos[i];
                            grid.for_each_candidate(&pi, |j| {
                                let r2 = (pos[j] - pi).norm_squared();
                                if j != i && r2 < r2max {
                                    if r2 < r2near {
                                        list.push(j as u32);
                                    } else {
                                        far.push(j as u32);
                                    }
                                }
                            });
                        }
                        nears[o] = (list.len() - before) as u32;
                        list.append(far);
                    }
                    *start.last_mut().expect("a chunk's end") = list.len() as u32;
                    // Exact capacity (a little slack), not the doubling of
                    // a growing vector.
                    if dst.capacity() < list.len() {
                        *dst = Vec::with_capacity(list.len() + list.len() / 32);
                    }
                    dst.clear();
                    dst.extend_from_slice(list);
                },
            );
    }

    /// Every neighbour of i (within the build's radius).
    #[inline(always)]
    pub fn of(&self, i: usize) -> &[u32] {
        let c = i / CHUNK;
        let (s, e) = (self.start[i + c] as usize, self.start[i + c + 1] as usize);
        &self.chunks[c][s..e]
    }

    /// The neighbours of i within [`NeighbourList::near_radius`] (at the
    /// positions of the build).
    #[inline(always)]
    pub fn near(&self, i: usize) -> &[u32] {
        let c = i / CHUNK;
        let s = self.start[i + c] as usize;
        &self.chunks[c][s..s + self.near[i] as usize]
    }

    /// The part of i's list to visit for pairs within `reach` at the
    /// positions of the build: the near prefix where it covers `reach`.
    #[inline(always)]
    pub fn within(&self, i: usize, reach: f64) -> &[u32] {
        if reach <= self.near_radius {
            self.near(i)
        } else {
            self.of(i)
        }
    }

    pub fn bytes(&self) -> usize {
        let lists: usize = self.chunks.iter().map(Vec::capacity).sum();
        4 * (self.start.capacity() + lists + self.near.capacity())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Uniform numbers in [0, 1) from a linear congruential generator.
    fn uniform(seed: u64) -> impl FnMut() -> f64 {
        let mut s = seed;
        move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    #[test]
    fn lists_match_brute_force_in_2d_and_3d() {
        fn check<const D: usize>() {
            let mut rnd = uniform(12345);
            let pos: Vec<Vector<D>> = (0..800)
                .map(|_| Vector::<D>::from_fn(|_, _| rnd()))
                .collect();
            let r = 0.13;
            let mut g = Grid::new(Vector::<D>::zeros(), Vector::<D>::repeat(1.0), r);
            g.build(&pos).unwrap();
            let mut nl = NeighbourList::default();
            nl.build(&g, &pos, r);
            for i in 0..pos.len() {
                let mut mine: Vec<u32> = nl.of(i).to_vec();
                mine.sort();
                let brute: Vec<u32> = (0..pos.len() as u32)
                    .filter(|&j| j as usize != i && (pos[j as usize] - pos[i]).norm() < r)
                    .collect();
                assert_eq!(mine, brute, "particle {i}");
            }
        }
        check::<2>();
        check::<3>();
    }

    #[test]
    fn near_prefix_holds_exactly_the_neighbours_within_the_near_radius() {
        let mut rnd = uniform(777);
        let pos: Vec<Vector<2>> = (0..600).map(|_| Vector::<2>::new(rnd(), rnd())).collect();
        let (r, near) = (0.12, 0.05);
        let mut g = Grid::new(Vector::<2>::zeros(), Vector::<2>::repeat(1.0), r);
        g.build(&pos).unwrap();
        let mut nl = NeighbourList::default();
        nl.build_split(&g, &pos, r, near, |_| true);
        let mut full = NeighbourList::default();
        full.build(&g, &pos, r);
        for i in 0..pos.len() {
            let close = |j: &u32| (pos[*j as usize] - pos[i]).norm() < near;
            assert!(nl.near(i).iter().all(close), "particle {i}");
            let mut all = nl.of(i).to_vec();
            assert!(all[nl.near(i).len()..].iter().all(|j| !close(j)));
            all.sort();
            let mut expect = full.of(i).to_vec();
            expect.sort();
            assert_eq!(all, expect, "particle {i}");
            assert_eq!(nl.within(i, near).len(), nl.near(i).len());
            assert_eq!(nl.within(i, 1.5 * near).len(), all.len());
        }
    }

    #[test]
    fn outside_points_are_reported() {
        let mut g = Grid::<2>::new(Vector::<2>::zeros(), Vector::<2>::repeat(1.0), 0.1);
        let pos = vec![Vector::<2>::new(0.5, 0.5), Vector::<2>::new(0.5, 1.5)];
        assert_eq!(g.build(&pos), Err(OutOfDomain { index: 1 }));
        let nan = vec![Vector::<2>::new(f64::NAN, 0.5)];
        assert_eq!(g.build(&nan), Err(OutOfDomain { index: 0 }));
    }
}
