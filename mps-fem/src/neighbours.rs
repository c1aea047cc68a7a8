//! Background-grid neighbour search (Section 2.1, after Marrone et al. [67]).
//!
//! The grid covers a fixed box (the domain) with cells of one influence radius
//! and a one-cell pad on every side, so a particle's 3^D stencil never leaves
//! the grid. Particles are counting-sorted by cell; the caller permutes its
//! arrays into that order so that neighbours lie close in memory. The search
//! then builds one full neighbour list at the largest radius (the
//! Laplacian's), each particle's neighbours within the smaller density
//! radius first, so the operators at that radius (Eqs. 4, 5, 9, 11, the
//! collisions) visit a quarter of the pairs in 2D; every operator still
//! filters by its own radius. A neighbour is stored as its offset in its
//! stencil row's run of the sorted order (one byte), not as an index.
//! A later MPI build owns a set of cells plus a halo of this same grid.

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

/// Scenes of this many particles and more store their neighbours as byte
/// offsets (memory first: the 3D scene of 1e6 particles stepped as fast
/// either way); smaller ones as the particles themselves, which their
/// operators visit faster (decoding a byte a pair made the 2D scene of 1e5
/// particles 6-11 % slower a step).
pub const COMPACT_FROM: usize = 1 << 19;

/// The most rows a stencil has (3^(D-1), D <= 3).
const MAX_ROWS: usize = 9;

/// An unsigned integer that stores a neighbour's offset in its stencil row's
/// run, and a row's neighbour count.
trait Offset: Copy + Default + Send + Sync + 'static {
    fn from_usize(v: usize) -> Self;
    fn to_usize(self) -> usize;
}

macro_rules! offset {
    ($($t:ty),*) => {$(
        impl Offset for $t {
            #[inline(always)]
            fn from_usize(v: usize) -> Self {
                v as $t
            }
            #[inline(always)]
            fn to_usize(self) -> usize {
                self as usize
            }
        }
    )*};
}
offset!(u8, u16, u32);

/// The lists' records, in the narrowest integer that holds every stencil
/// row's run (one byte while no three cells along axis 0 hold more than
/// 255 particles: always, short of a collapse).
#[derive(Clone, Debug)]
enum Records {
    U8(Vec<Vec<u8>>),
    U16(Vec<Vec<u16>>),
    U32(Vec<Vec<u32>>),
}

impl Default for Records {
    fn default() -> Self {
        Records::U8(Vec::new())
    }
}

/// Full neighbour lists: the particles `j != i` within the radius of
/// particle i, those within the near radius first, each part in grid
/// order. Particle i's neighbours lie in the runs of its stencil's rows
/// (three cells along axis 0 are one run of the sorted order), so its
/// record holds, per part and row, a count, then each neighbour's offset
/// in its row's run: one byte a pair instead of four (3D, 1e6 particles:
/// 88 M pairs, 360 MB as `u32` indices). The records are stored per chunk
/// of [`CHUNK`] particles; each chunk's task builds them in a scratch
/// buffer and copies them into the chunk's own vector, which keeps its
/// capacity from step to step.
#[derive(Clone, Debug, Default)]
pub struct NeighbourList {
    records: Records,
    /// Particle i's record is `records[c][start[i + c]..start[i + c + 1]]`,
    /// c = i / CHUNK: each chunk's offsets end with its length. An empty
    /// record: no neighbours (a particle not wanted).
    start: Vec<u32>,
    /// Each particle's cell at the build.
    cell: Vec<u32>,
    /// The grid's cell starts and stencil rows at the build: they turn a
    /// row and an offset into a particle.
    cell_start: Vec<u32>,
    stencil: Vec<isize>,
    /// Rows a record counts: the stencil's, or one whose offsets are the
    /// particles themselves (`absolute`: a scene below
    /// [`COMPACT_FROM`] particles, or a grid not sorted, whose runs are not
    /// runs of particles).
    rows: usize,
    absolute: bool,
    /// Byte offsets for every scene (tests), not only large ones.
    pub always_compact: bool,
    /// The radius of the near part (the build's radius if none was given).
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
        assert!(grid.stencil.len() <= MAX_ROWS);
        self.near_radius = near_radius;
        self.cell_start.clone_from(&grid.cell_start);
        self.stencil.clone_from(&grid.stencil);
        self.absolute = !grid.sorted || (pos.len() < COMPACT_FROM && !self.always_compact);
        self.rows = if self.absolute { 1 } else { grid.stencil.len() };
        // The longest run of three cells along axis 0.
        let longest = grid
            .cell_start
            .windows(4)
            .map(|w| (w[3] - w[0]) as usize)
            .max()
            .unwrap_or(0);
        // Keep the chunks' vectors (their capacity) while the width holds.
        let mut records = std::mem::take(&mut self.records);
        let width = match longest {
            _ if self.absolute => 4,
            0..=0xff => 1,
            0x100..=0xffff => 2,
            _ => 4,
        };
        match (&records, width) {
            (Records::U8(_), 1) | (Records::U16(_), 2) | (Records::U32(_), 4) => {}
            (_, 1) => records = Records::U8(Vec::new()),
            (_, 2) => records = Records::U16(Vec::new()),
            _ => records = Records::U32(Vec::new()),
        }
        macro_rules! fill {
            ($c:expr) => {
                match (grid.sorted, self.absolute) {
                    (true, false) => self.fill::<_, D, true, false>($c, grid, pos, radius, &wanted),
                    (true, true) => self.fill::<_, D, true, true>($c, grid, pos, radius, &wanted),
                    _ => self.fill::<_, D, false, true>($c, grid, pos, radius, &wanted),
                }
            };
        }
        match &mut records {
            Records::U8(c) => fill!(c),
            Records::U16(c) => fill!(c),
            Records::U32(c) => fill!(c),
        }
        self.records = records;
    }

    /// Fills the records for a grid `SORTED` or not, with particles
    /// (`ABSOLUTE`) or offsets in the stencil rows' runs: one loop per
    /// storage, the tests out of the candidates' loop.
    fn fill<O: Offset, const D: usize, const SORTED: bool, const ABSOLUTE: bool>(
        &mut self,
        chunks: &mut Vec<Vec<O>>,
        grid: &Grid<D>,
        pos: &[Vector<D>],
        radius: f64,
        wanted: &(impl Fn(usize) -> bool + Sync),
    ) {
        let r2max = radius * radius;
        let r2near = self.near_radius * self.near_radius;
        let n = pos.len();
        let nchunks = n.div_ceil(CHUNK);
        let rows = self.rows;
        chunks.truncate(nchunks);
        chunks.resize_with(nchunks, Vec::new);
        self.start.resize(n + nchunks, 0);
        self.cell.resize(n, 0);
        // The chunks' pieces of `start` (CHUNK + 1 each, the last shorter)
        // and `cell`.
        let mut starts: Vec<&mut [u32]> = Vec::with_capacity(nchunks);
        let mut rest = self.start.as_mut_slice();
        for c in 0..nchunks {
            let len = ((c + 1) * CHUNK).min(n) - c * CHUNK + 1;
            let (a, b) = rest.split_at_mut(len);
            starts.push(a);
            rest = b;
        }
        chunks
            .par_iter_mut()
            .zip(starts)
            .zip(self.cell.par_chunks_mut(CHUNK))
            .enumerate()
            .for_each_init(
                || (Vec::new(), Vec::new(), Vec::new(), Vec::new()),
                |(list, far, near, far_row): &mut (Vec<O>, Vec<O>, Vec<O>, Vec<O>),
                 (c, ((dst, start), cells))| {
                    list.clear();
                    for (o, i) in (c * CHUNK..((c + 1) * CHUNK).min(n)).enumerate() {
                        start[o] = list.len() as u32;
                        if !wanted(i) {
                            continue;
                        }
                        let pi = pos[i];
                        let Some(cell) = grid.cell_of(&pi) else {
                            continue;
                        };
                        if !ABSOLUTE {
                            cells[o] = cell as u32;
                        }
                        let counts = list.len();
                        list.resize(counts + 2 * rows, O::default());
                        far.clear();
                        // Counted in registers (one row holds all when
                        // absolute).
                        let (mut tn, mut tf) = (0usize, 0usize);
                        for (q, s) in grid.stencil.iter().enumerate() {
                            let cc = (cell as isize + s) as usize;
                            let (a, b) = (grid.cell_start[cc - 1], grid.cell_start[cc + 2]);
                            // Branch-free: each candidate is written to
                            // both scratch rows and kept by advancing their
                            // ends (the hits are too irregular to predict).
                            let len = (b - a) as usize;
                            if near.len() < len {
                                near.resize(len, O::default());
                                far_row.resize(len, O::default());
                            }
                            let (mut nn, mut nf) = (0usize, 0usize);
                            for k in a..b {
                                let j = if SORTED {
                                    k as usize
                                } else {
                                    grid.order[k as usize] as usize
                                };
                                let r2 = (pos[j] - pi).norm_squared();
                                let inside = (j != i) & (r2 < r2max);
                                let is_near = inside & (r2 < r2near);
                                let off =
                                    O::from_usize(if ABSOLUTE { j } else { (k - a) as usize });
                                near[nn] = off;
                                far_row[nf] = off;
                                nn += usize::from(is_near);
                                nf += usize::from(inside & !is_near);
                            }
                            list.extend_from_slice(&near[..nn]);
                            far.extend_from_slice(&far_row[..nf]);
                            if ABSOLUTE {
                                (tn, tf) = (tn + nn, tf + nf);
                            } else {
                                list[counts + q] = O::from_usize(nn);
                                list[counts + rows + q] = O::from_usize(nf);
                            }
                        }
                        if ABSOLUTE {
                            list[counts] = O::from_usize(tn);
                            list[counts + 1] = O::from_usize(tf);
                        }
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

    /// Calls `f(j)` for the neighbours of i: the near part, then (`all`)
    /// the far part.
    #[inline(always)]
    fn walk(&self, i: usize, all: bool, f: impl FnMut(usize)) {
        match &self.records {
            Records::U8(c) => self.walk_in(c, i, all, f),
            Records::U16(c) => self.walk_in(c, i, all, f),
            Records::U32(c) => self.walk_in(c, i, all, f),
        }
    }

    #[inline(always)]
    fn walk_in<O: Offset>(&self, chunks: &[Vec<O>], i: usize, all: bool, mut f: impl FnMut(usize)) {
        let c = i / CHUNK;
        let (s, e) = (self.start[i + c] as usize, self.start[i + c + 1] as usize);
        if s == e {
            return;
        }
        let rows = self.rows;
        let (counts, mut rest) = chunks[c][s..e].split_at(2 * rows);
        let mut lo = [0usize; MAX_ROWS];
        if !self.absolute {
            let cell = self.cell[i] as isize;
            for (l, st) in lo.iter_mut().zip(&self.stencil) {
                *l = self.cell_start[(cell + st - 1) as usize] as usize;
            }
        }
        let parts = if all { 2 } else { 1 };
        for part in counts.chunks_exact(rows).take(parts) {
            for (&count, &base) in part.iter().zip(&lo) {
                let (row, tail) = rest.split_at(count.to_usize());
                rest = tail;
                for &o in row {
                    f(base + o.to_usize());
                }
            }
        }
    }

    /// Calls `f(j)` for every neighbour j of i (within the build's radius),
    /// the near part first.
    #[inline(always)]
    pub fn for_each(&self, i: usize, f: impl FnMut(usize)) {
        self.walk(i, true, f);
    }

    /// Calls `f(j)` for the neighbours of i within
    /// [`NeighbourList::near_radius`] (at the positions of the build).
    #[inline(always)]
    pub fn for_each_near(&self, i: usize, f: impl FnMut(usize)) {
        self.walk(i, false, f);
    }

    /// Calls `f(j)` for the part of i's list to visit for pairs within
    /// `reach` at the positions of the build: the near part where it covers
    /// `reach`, else the whole list.
    #[inline(always)]
    pub fn for_each_within(&self, i: usize, reach: f64, f: impl FnMut(usize)) {
        self.within(reach).for_each(i, f);
    }

    /// The part of every list that holds the pairs within `reach` (at the
    /// positions of the build).
    #[inline(always)]
    pub fn within(&self, reach: f64) -> Within<'_> {
        Within {
            list: self,
            all: reach > self.near_radius,
        }
    }

    /// Every neighbour of i, in the order [`NeighbourList::for_each`]
    /// visits them, decoded into `buf` (a hot loop then runs over a plain
    /// slice, its sums kept in registers).
    /// Particles stored as themselves come as they are, `buf` unused.
    #[inline]
    pub fn decode<'a>(&'a self, i: usize, buf: &'a mut Vec<u32>) -> &'a [u32] {
        if let (Records::U32(chunks), true) = (&self.records, self.absolute) {
            let c = i / CHUNK;
            let (s, e) = (self.start[i + c] as usize, self.start[i + c + 1] as usize);
            return if s == e { &[] } else { &chunks[c][s + 2..e] };
        }
        buf.clear();
        self.for_each(i, |j| buf.push(j as u32));
        buf
    }

    /// Every neighbour of i, in the order [`NeighbourList::for_each`]
    /// visits them (allocates: for tests and diagnostics).
    pub fn of(&self, i: usize) -> Vec<u32> {
        let mut v = Vec::new();
        self.for_each(i, |j| v.push(j as u32));
        v
    }

    /// The neighbours of i within the near radius (allocates).
    pub fn near(&self, i: usize) -> Vec<u32> {
        let mut v = Vec::new();
        self.for_each_near(i, |j| v.push(j as u32));
        v
    }

    pub fn bytes(&self) -> usize {
        let records = match &self.records {
            Records::U8(c) => c.iter().map(Vec::capacity).sum::<usize>(),
            Records::U16(c) => 2 * c.iter().map(Vec::capacity).sum::<usize>(),
            Records::U32(c) => 4 * c.iter().map(Vec::capacity).sum::<usize>(),
        };
        records
            + 4 * (self.start.capacity() + self.cell.capacity() + self.cell_start.capacity())
            + 8 * self.stencil.capacity()
    }
}

/// The part of each list that [`NeighbourList::within`] chose.
#[derive(Clone, Copy, Debug)]
pub struct Within<'a> {
    list: &'a NeighbourList,
    all: bool,
}

impl Within<'_> {
    /// Calls `f(j)` for the neighbours j of i in this part.
    #[inline(always)]
    pub fn for_each(&self, i: usize, f: impl FnMut(usize)) {
        self.list.walk(i, self.all, f);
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

    /// The lists against a brute-force search of `pos`, with the grid
    /// used as an indirection and with the points permuted into its order.
    fn check_against_brute_force<const D: usize>(pos: Vec<Vector<D>>, r: f64, width: usize) {
        let mut g = Grid::new(Vector::<D>::zeros(), Vector::<D>::repeat(1.0), r);
        g.build(&pos).unwrap();
        let sorted: Vec<Vector<D>> = g.order.iter().map(|&k| pos[k as usize]).collect();
        let mut nl = NeighbourList::default();
        let cases = [
            (pos.clone(), false, true),
            (sorted.clone(), true, true),
            (sorted, true, false),
        ];
        for (pos, permuted, compact) in cases {
            if permuted {
                g.build(&pos).unwrap();
                g.assume_sorted();
            }
            nl.always_compact = compact;
            nl.build(&g, &pos, r);
            let stored = match &nl.records {
                Records::U8(_) => 1,
                Records::U16(_) => 2,
                Records::U32(_) => 4,
            };
            // A grid used as an indirection, or a small scene, stores the
            // particles themselves.
            let expect = if permuted && compact { width } else { 4 };
            assert_eq!(stored, expect, "bytes an offset");
            let mut buf = Vec::new();
            for i in 0..pos.len() {
                let mut mine: Vec<u32> = nl.of(i);
                assert_eq!(nl.decode(i, &mut buf), &mine[..]);
                mine.sort();
                let brute: Vec<u32> = (0..pos.len() as u32)
                    .filter(|&j| j as usize != i && (pos[j as usize] - pos[i]).norm() < r)
                    .collect();
                assert_eq!(
                    mine, brute,
                    "particle {i}, permuted {permuted}, compact {compact}"
                );
            }
            // The near part at half the radius, then the far part.
            nl.build_split(&g, &pos, r, 0.5 * r, |_| true);
            for i in 0..pos.len() {
                let near = nl.near(i);
                let all = nl.of(i);
                assert_eq!(&all[..near.len()], &near[..]);
                let mut near = near;
                near.sort();
                let brute: Vec<u32> = (0..pos.len() as u32)
                    .filter(|&j| j as usize != i && (pos[j as usize] - pos[i]).norm() < 0.5 * r)
                    .collect();
                assert_eq!(
                    near, brute,
                    "particle {i}, permuted {permuted}, compact {compact}"
                );
            }
        }
    }

    #[test]
    fn lists_match_brute_force_in_2d_and_3d() {
        fn check<const D: usize>() {
            let mut rnd = uniform(12345);
            let pos = (0..800).map(|_| Vector::<D>::from_fn(|_, _| rnd()));
            check_against_brute_force::<D>(pos.collect(), 0.13, 1);
        }
        check::<2>();
        check::<3>();
    }

    /// More than 255 particles in three cells along axis 0 (a collapse):
    /// the offsets widen to two bytes and the lists stay exact.
    #[test]
    fn crowded_cells_widen_the_offsets() {
        fn check<const D: usize>() {
            let mut rnd = uniform(4242);
            let pos = (0..1500).map(|k| {
                // A third of the points in one corner cell.
                let s = if k % 3 == 0 { 0.1 } else { 1.0 };
                Vector::<D>::from_fn(|_, _| s * rnd())
            });
            check_against_brute_force::<D>(pos.collect(), 0.13, 2);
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
            let count = |reach: f64| {
                let mut k = 0;
                nl.for_each_within(i, reach, |_| k += 1);
                k
            };
            assert_eq!(count(near), nl.near(i).len());
            assert_eq!(count(1.5 * near), all.len());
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
