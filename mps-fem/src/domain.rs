//! Domain decomposition of the fluid over ranks (issue 10; the paper's
//! Section 2.1 and Fig. 1): slabs of the background grid along x whose
//! widths follow the particle count, a halo of ghost particles copied from
//! the neighbouring slabs, migration of the particles that cross a cut,
//! and rebalancing when the counts drift apart.
//!
//! [`Partition`] is what the fractional step ([`crate::fluid::Fluid::step_in`])
//! asks of a decomposition; [`OneRank`] answers it for one process (every
//! call a no-op), [`Slabs`] over a [`Comm`]. A rank holds its own
//! particles and, as ghosts, every particle of another rank within
//! `halo` of its slab: wide enough (the Laplacian radius plus a margin)
//! that each of its own particles sees all its neighbours, and each ghost
//! that meets one of them in a collision has all of its own.

use crate::comm::{bytes_to_f64s, Comm};
use crate::fluid::StepError;
use crate::particles::{Kind, Particles};
use crate::pressure::{OneRank, Ranks, NOT_UNKNOWN};
use crate::vector::Vector;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// Edge of the PPE's coarse cells across ranks, in particle spacings
/// ([`crate::pressure::Coarse`]).
pub const COARSE_SPACINGS: f64 = 8.0;

/// Which per-step fields a ghost refresh copies from the owners.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Refresh(u8);

impl Refresh {
    /// Positions and velocities (after the correction of a step).
    pub const MOTION: Refresh = Refresh(1);
    /// Pressures (after the solve and the dummies' extrapolation).
    pub const PRESSURE: Refresh = Refresh(2);
    /// Free-surface flags (before the PPE is numbered).
    pub const SURFACE: Refresh = Refresh(4);

    fn has(self, f: Refresh) -> bool {
        self.0 & f.0 != 0
    }
}

/// What the fractional step needs from the decomposition it runs in.
pub trait Partition<const D: usize>: Ranks {
    /// Before the neighbour search at r*: particles go to the ranks that
    /// own their positions and the ghosts are rebuilt.
    fn redistribute(&mut self, _p: &mut Particles<D>) {}
    /// After the search put the particles in `order` (new k holds old
    /// `order[k]`); `ids` are the particles' ids in the new order.
    fn reordered(&mut self, _order: &[u32], _ids: &[u32]) {}
    /// Whether local particle `i` is this rank's own (not a ghost).
    fn owned(&self, _i: usize) -> bool {
        true
    }
    /// Ghosts take their owners' `fields`.
    fn refresh(&mut self, _p: &mut Particles<D>, _fields: Refresh) {}
    /// Ghosts take their owners' values of a per-particle flag that is not
    /// part of the particle state (the dry walls).
    fn refresh_flags(&mut self, _flags: &mut [bool]) {}
    /// Element-wise maximum over the ranks.
    fn max(&self, _v: &mut [f64]) {}
    /// A step error on any rank stops every rank: the first one's reason.
    fn agree(&self, r: Result<(), StepError>) -> Result<(), StepError> {
        r
    }
}

impl<const D: usize> Partition<D> for OneRank {}

/// Bytes and messages a rank sent, by purpose (for the scaling model).
#[derive(Debug, Default)]
pub struct Traffic {
    /// Ghost rebuilds and migration (once a step).
    pub redistribute_bytes: AtomicU64,
    /// Field refreshes of the ghosts (three a step).
    pub refresh_bytes: AtomicU64,
    /// The PPE's ghost unknowns (once per CG product).
    pub ppe_bytes: AtomicU64,
    /// Exchanges (the halo's with the neighbouring ranks, a migration
    /// after a rebalance with all).
    pub exchanges: AtomicU64,
    /// Messages sent to other ranks (empty ones included).
    pub messages: AtomicU64,
    /// Global reductions (all-gathers).
    pub reductions: AtomicU64,
}

impl Traffic {
    fn add(c: &AtomicU64, v: usize) {
        c.fetch_add(v as u64, Ordering::Relaxed);
    }

    pub fn get(c: &AtomicU64) -> u64 {
        c.load(Ordering::Relaxed)
    }
}

/// Slabs along x, one a rank. A clone shares the communicator and the
/// traffic counters.
#[derive(Clone)]
pub struct Slabs<const D: usize> {
    comm: Arc<dyn Comm>,
    /// Rank r owns x in `[cuts[r], cuts[r + 1])`; the ends are infinite.
    cuts: Vec<f64>,
    /// Ghost width (m).
    pub halo: f64,
    /// Rebalance when the largest count exceeds the mean by this fraction.
    pub threshold: f64,
    /// Times the cuts were moved since the start.
    pub rebalances: u64,
    /// Per local particle: a ghost (permuted with the particles).
    ghost: Vec<bool>,
    /// Per rank: ids of this rank's particles it sends as ghosts there, in
    /// message order, and their local indices after the last search.
    send_ids: Vec<Vec<u32>>,
    send_idx: Vec<Vec<u32>>,
    /// Per rank: ids of the ghosts received from there, and local indices.
    recv_ids: Vec<Vec<u32>>,
    recv_idx: Vec<Vec<u32>>,
    /// Local index of each id (dense over the domain), scratch.
    index: Vec<u32>,
    pub traffic: Arc<Traffic>,
    /// Own-particle counts of the ranks at the last redistribution.
    pub last_counts: Vec<usize>,
    /// The largest (most / mean - 1) seen at a redistribution, after any
    /// rebalancing.
    pub worst_imbalance: f64,
    /// Redistributions (steps) so far.
    pub redistributions: u64,
}

impl<const D: usize> std::fmt::Debug for Slabs<D> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Slabs")
            .field("rank", &self.rank())
            .field("ranks", &self.ranks())
            .field("cuts", &self.cuts)
            .field("halo", &self.halo)
            .finish_non_exhaustive()
    }
}

const GONE: u32 = u32::MAX;

/// One particle's record on the wire.
fn pack<const D: usize>(p: &Particles<D>, i: usize, out: &mut Vec<u8>) {
    out.extend_from_slice(&p.id[i].to_le_bytes());
    out.push(p.kind[i] as u8);
    out.push(p.free_surface[i] as u8);
    for a in 0..D {
        out.extend_from_slice(&p.pos[i][a].to_le_bytes());
    }
    for a in 0..D {
        out.extend_from_slice(&p.vel[i][a].to_le_bytes());
    }
    out.extend_from_slice(&p.pressure[i].to_le_bytes());
    out.extend_from_slice(&p.wall_ref[i].to_le_bytes());
    out.extend_from_slice(&p.body[i].to_le_bytes());
}

fn record_len(d: usize) -> usize {
    4 + 2 + 16 * d + 8 + 4 + 4
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes"))
}

fn f64_at(b: &[u8], at: usize) -> f64 {
    f64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

/// Appends the records in `b` to `p`; returns their ids.
fn unpack<const D: usize>(b: &[u8], p: &mut Particles<D>) -> Vec<u32> {
    let len = record_len(D);
    let mut ids = Vec::with_capacity(b.len() / len);
    for r in b.chunks_exact(len) {
        let id = u32_at(r, 0);
        let kind = Kind::from_u8(r[4]).expect("a particle kind on the wire");
        let mut pos = Vector::<D>::zeros();
        let mut vel = Vector::<D>::zeros();
        for a in 0..D {
            pos[a] = f64_at(r, 6 + 8 * a);
            vel[a] = f64_at(r, 6 + 8 * (D + a));
        }
        let at = 6 + 16 * D;
        p.id.push(id);
        p.kind.push(kind);
        p.free_surface.push(r[5] != 0);
        p.pos.push(pos);
        p.vel.push(vel);
        p.pressure.push(f64_at(r, at));
        p.wall_ref.push(u32_at(r, at + 8));
        p.body.push(u32_at(r, at + 12));
        ids.push(id);
    }
    ids
}

/// Keeps the particles with `keep[i]`, in order (ids unchanged).
fn keep_only<const D: usize>(p: &mut Particles<D>, keep: &[bool]) {
    let order: Vec<u32> = (0..p.len() as u32).filter(|&i| keep[i as usize]).collect();
    p.permute(&order);
}

impl<const D: usize> Slabs<D> {
    /// A decomposition over `comm` with ghosts within `halo` of each slab.
    pub fn new(comm: Box<dyn Comm>, halo: f64) -> Self {
        let r = comm.size();
        Slabs {
            comm: Arc::from(comm),
            cuts: vec![f64::NEG_INFINITY; r + 1],
            halo,
            threshold: 0.05,
            rebalances: 0,
            ghost: Vec::new(),
            send_ids: vec![Vec::new(); r],
            send_idx: vec![Vec::new(); r],
            recv_ids: vec![Vec::new(); r],
            recv_idx: vec![Vec::new(); r],
            index: Vec::new(),
            traffic: Arc::default(),
            last_counts: vec![0; r],
            worst_imbalance: 0.0,
            redistributions: 0,
        }
    }

    /// A decomposition of `fluid`'s domain with the ghost width its
    /// radii need: the larger radius plus two particle spacings (what the
    /// particles may travel in the two steps a ghost set serves at the
    /// Courant numbers the solver accepts, and the collision reach).
    pub fn for_fluid(comm: Box<dyn Comm>, fluid: &crate::fluid::Fluid<D>) -> Self {
        let halo = fluid.ops.re.max(fluid.ops.re_lap) + 2.0 * fluid.params.l0;
        Self::new(comm, halo)
    }

    pub fn comm(&self) -> &dyn Comm {
        &*self.comm
    }

    pub fn rank(&self) -> usize {
        self.comm.rank()
    }

    pub fn ranks(&self) -> usize {
        self.comm.size()
    }

    /// The cuts between the slabs (size - 1 of them).
    pub fn cuts(&self) -> &[f64] {
        &self.cuts[1..self.cuts.len() - 1]
    }

    /// The rank whose slab holds `x`.
    pub fn owner_of(&self, x: f64) -> usize {
        // cuts[0] = -inf <= x always; the last r with cuts[r] <= x.
        let inner = &self.cuts[1..self.cuts.len() - 1];
        inner.partition_point(|&c| c <= x)
    }

    /// Takes this rank's part of the whole particle set `p` (every rank
    /// holds the same whole set: a case just built, or a checkpoint read)
    /// and builds its ghosts.
    pub fn split(&mut self, p: &mut Particles<D>) {
        let xs: Vec<f64> = p.pos.iter().map(|x| x[0]).collect();
        self.cuts = cuts_of(&mut xs.clone(), self.ranks());
        let me = self.rank();
        let keep: Vec<bool> = xs.iter().map(|&x| self.owner_of(x) == me).collect();
        keep_only(p, &keep);
        self.build_ghosts(p);
        self.last_counts = self.counts();
    }

    /// Own-particle counts of every rank (collective).
    pub fn counts(&self) -> Vec<usize> {
        let own = self.ghost.iter().filter(|g| !**g).count() as f64;
        let mut v = vec![0.0; self.ranks()];
        v[self.rank()] = own;
        self.sum(&mut v);
        v.iter().map(|&c| c as usize).collect()
    }

    /// New cuts at the quantiles of every rank's own particles' x.
    fn rebalance(&mut self, p: &Particles<D>) {
        let mut ext = [f64::NEG_INFINITY, f64::NEG_INFINITY];
        for x in &p.pos {
            ext[0] = ext[0].max(-x[0]);
            ext[1] = ext[1].max(x[0]);
        }
        Traffic::add(&self.traffic.reductions, 1);
        self.comm.max(&mut ext);
        let (lo, hi) = (-ext[0], ext[1]);
        if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
            return;
        }
        const BINS: usize = 8192;
        let w = (hi - lo) / BINS as f64;
        let mut h = vec![0.0; BINS];
        for x in &p.pos {
            let b = (((x[0] - lo) / w) as usize).min(BINS - 1);
            h[b] += 1.0;
        }
        Traffic::add(&self.traffic.reductions, 1);
        self.comm.sum(&mut h);
        let total: f64 = h.iter().sum();
        let r = self.ranks();
        let mut cuts = vec![f64::NEG_INFINITY];
        let mut acc = 0.0;
        let mut b = 0;
        for k in 1..r {
            let want = total * k as f64 / r as f64;
            while b < BINS && acc + h[b] <= want {
                acc += h[b];
                b += 1;
            }
            // Cut at the edge nearer the quantile.
            let cut = if b < BINS && want - acc > 0.5 * h[b] {
                acc += h[b];
                b += 1;
                b
            } else {
                b
            };
            cuts.push(lo + cut as f64 * w);
        }
        cuts.push(f64::INFINITY);
        self.cuts = cuts;
        self.rebalances += 1;
    }

    /// Sends the ghosts each rank needs and receives this rank's.
    fn build_ghosts(&mut self, p: &mut Particles<D>) {
        let r = self.ranks();
        let me = self.rank();
        let mut out = vec![Vec::new(); r];
        for s in &mut self.send_ids {
            s.clear();
        }
        for i in 0..p.len() {
            let x = p.pos[i][0];
            for (s, (o, ids)) in out.iter_mut().zip(&mut self.send_ids).enumerate() {
                if s != me && x >= self.cuts[s] - self.halo && x < self.cuts[s + 1] + self.halo {
                    pack(p, i, o);
                    ids.push(p.id[i]);
                }
            }
        }
        Traffic::add(
            &self.traffic.redistribute_bytes,
            out.iter().map(Vec::len).sum(),
        );
        let got = self.exchange_peers(out);
        let own = p.len();
        for (s, b) in got.iter().enumerate() {
            self.recv_ids[s] = if s == me { Vec::new() } else { unpack(b, p) };
        }
        self.ghost.clear();
        self.ghost.resize(own, false);
        self.ghost.resize(p.len(), true);
        // The local indices of the lists follow at the neighbour search
        // that comes next ([`Partition::reordered`]).
    }

    /// Local indices of the send and receive lists from the ids.
    fn index_lists(&mut self, ids: &[u32]) {
        let n = ids.iter().max().map_or(0, |&m| m as usize + 1);
        self.index.clear();
        self.index.resize(n, GONE);
        for (k, &id) in ids.iter().enumerate() {
            self.index[id as usize] = k as u32;
        }
        let index = &self.index;
        let map = |l: &Vec<u32>| -> Vec<u32> { l.iter().map(|&id| index[id as usize]).collect() };
        self.send_idx = self.send_ids.iter().map(map).collect();
        self.recv_idx = self.recv_ids.iter().map(map).collect();
    }

    /// Sends `get(i)` (W values a particle) for each particle in the send
    /// lists; returns what arrived, by source rank (for [`Slabs::receive`]).
    fn send<const W: usize>(
        &self,
        counter: &AtomicU64,
        get: impl Fn(usize) -> [f64; W],
    ) -> Vec<Vec<u8>> {
        let out: Vec<Vec<u8>> = self
            .send_idx
            .iter()
            .map(|l| {
                let mut b = Vec::with_capacity(8 * W * l.len());
                for &i in l {
                    for v in get(i as usize) {
                        b.extend_from_slice(&v.to_le_bytes());
                    }
                }
                b
            })
            .collect();
        Traffic::add(counter, out.iter().map(Vec::len).sum());
        self.exchange_peers(out)
    }

    /// The ranks whose slabs lie within the halo of this one's: those its
    /// ghosts come from and go to (a symmetric relation: the halo is the
    /// same for all).
    pub fn peers(&self) -> Vec<usize> {
        let me = self.rank();
        let (lo, hi) = (self.cuts[me], self.cuts[me + 1]);
        (0..self.ranks())
            .filter(|&s| {
                s != me && self.cuts[s] - self.halo < hi && self.cuts[s + 1] + self.halo > lo
            })
            .collect()
    }

    /// Sends `out[s]` (by rank; empty for every rank but the peers) to the
    /// peers alone and returns what arrived, by rank.
    fn exchange_peers(&self, mut out: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
        let peers = self.peers();
        debug_assert!(out
            .iter()
            .enumerate()
            .all(|(s, m)| m.is_empty() || peers.contains(&s)));
        let msgs = peers.iter().map(|&p| std::mem::take(&mut out[p])).collect();
        Traffic::add(&self.traffic.exchanges, 1);
        Traffic::add(&self.traffic.messages, peers.len());
        let got = self.comm.exchange_with(&peers, msgs);
        let mut all = vec![Vec::new(); self.ranks()];
        for (&p, m) in peers.iter().zip(got) {
            all[p] = m;
        }
        all
    }

    /// Calls `put(i, values)` for each ghost i in what [`Slabs::send`] got.
    fn receive<const W: usize>(&self, got: &[Vec<u8>], mut put: impl FnMut(usize, [f64; W])) {
        for (s, b) in got.iter().enumerate() {
            for (&i, rec) in self.recv_idx[s].iter().zip(b.chunks_exact(8 * W)) {
                let mut v = [0.0; W];
                for (x, y) in v.iter_mut().zip(bytes_to_f64s(rec)) {
                    *x = y;
                }
                put(i as usize, v);
            }
        }
    }
}

/// How far the largest count exceeds the mean, as a fraction of it.
pub fn imbalance(counts: &[usize]) -> f64 {
    let mean = counts.iter().sum::<usize>() as f64 / counts.len().max(1) as f64;
    let most = counts.iter().copied().max().unwrap_or(0) as f64;
    if mean > 0.0 {
        most / mean - 1.0
    } else {
        0.0
    }
}

/// Cuts at the quantiles of `xs` (sorted in place) for `r` ranks, with
/// the infinite ends.
fn cuts_of(xs: &mut [f64], r: usize) -> Vec<f64> {
    xs.sort_by(f64::total_cmp);
    let mut cuts = vec![f64::NEG_INFINITY];
    for k in 1..r {
        let at = (xs.len() * k / r).min(xs.len().saturating_sub(1));
        // The cut falls before the first particle of the next share; all
        // particles at the same x go to one side.
        cuts.push(xs.get(at).copied().unwrap_or(0.0));
    }
    cuts.push(f64::INFINITY);
    cuts
}

impl<const D: usize> Ranks for Slabs<D> {
    fn sum(&self, v: &mut [f64]) {
        Traffic::add(&self.traffic.reductions, 1);
        self.comm.sum(v);
    }

    fn size(&self) -> usize {
        self.comm.size()
    }

    fn all_gather(&self, mine: Vec<u8>) -> Vec<Vec<u8>> {
        Traffic::add(&self.traffic.reductions, 1);
        self.comm.all_gather(mine)
    }

    fn ghosts(&self, unknown: &[u32], x: &mut [f64]) {
        let got = self.send(&self.traffic.ppe_bytes, |i| match unknown[i] {
            NOT_UNKNOWN => [0.0],
            u => [x[u as usize]],
        });
        self.receive(&got, |i, [v]| {
            if unknown[i] != NOT_UNKNOWN {
                x[unknown[i] as usize] = v;
            }
        });
    }
}

impl<const D: usize> Partition<D> for Slabs<D> {
    fn redistribute(&mut self, p: &mut Particles<D>) {
        // Drop the ghosts.
        let keep: Vec<bool> = self.ghost.iter().map(|g| !g).collect();
        keep_only(p, &keep);
        // Until this migration each rank owns what it owned at the last
        // one: its counts are those.
        let rebalanced = imbalance(&self.last_counts) > self.threshold;
        if rebalanced {
            self.rebalance(p);
        }
        // Migrate the particles outside this slab: to the neighbouring
        // ranks, except after a rebalance (the cuts moved) or when a
        // particle went further than a halo in a step (agreed by all).
        let me = self.rank();
        let peers = self.peers();
        let mut out = vec![Vec::new(); self.ranks()];
        let mut far = false;
        let stay: Vec<bool> = (0..p.len())
            .map(|i| {
                let o = self.owner_of(p.pos[i][0]);
                if o != me {
                    pack(p, i, &mut out[o]);
                    far |= !peers.contains(&o);
                }
                o == me
            })
            .collect();
        Traffic::add(
            &self.traffic.redistribute_bytes,
            out.iter().map(Vec::len).sum(),
        );
        keep_only(p, &stay);
        // After a rebalance (agreed) it is all-to-all anyway: no reduction.
        let all_to_all = rebalanced || {
            let mut flag = [far as u8 as f64];
            Traffic::add(&self.traffic.reductions, 1);
            self.comm.max(&mut flag);
            flag[0] > 0.0
        };
        let got = if all_to_all {
            Traffic::add(&self.traffic.exchanges, 1);
            Traffic::add(&self.traffic.messages, self.ranks() - 1);
            self.comm.exchange(out)
        } else {
            self.exchange_peers(out)
        };
        for b in got {
            unpack(&b, p);
        }
        self.build_ghosts(p);
        self.last_counts = self.counts();
        self.worst_imbalance = self.worst_imbalance.max(imbalance(&self.last_counts));
        self.redistributions += 1;
    }

    fn reordered(&mut self, order: &[u32], ids: &[u32]) {
        let g: Vec<bool> = order.iter().map(|&o| self.ghost[o as usize]).collect();
        self.ghost = g;
        self.index_lists(ids);
    }

    fn owned(&self, i: usize) -> bool {
        !self.ghost[i]
    }

    fn refresh(&mut self, p: &mut Particles<D>, fields: Refresh) {
        let t = &self.traffic.refresh_bytes;
        if fields.has(Refresh::MOTION) {
            // Positions and velocities in one message (at most 3 + 3).
            let got = self.send::<6>(t, |i| {
                let mut v = [0.0; 6];
                for a in 0..D {
                    v[a] = p.pos[i][a];
                    v[3 + a] = p.vel[i][a];
                }
                v
            });
            self.receive::<6>(&got, |i, v| {
                for a in 0..D {
                    p.pos[i][a] = v[a];
                    p.vel[i][a] = v[3 + a];
                }
            });
        }
        if fields.has(Refresh::PRESSURE) {
            let got = self.send(t, |i| [p.pressure[i]]);
            self.receive(&got, |i, [v]| p.pressure[i] = v);
        }
        if fields.has(Refresh::SURFACE) {
            let got = self.send(t, |i| [p.free_surface[i] as u8 as f64]);
            self.receive(&got, |i, [v]| p.free_surface[i] = v != 0.0);
        }
    }

    fn refresh_flags(&mut self, flags: &mut [bool]) {
        let got = self.send(&self.traffic.refresh_bytes, |i| [flags[i] as u8 as f64]);
        self.receive(&got, |i, [v]| flags[i] = v != 0.0);
    }

    fn max(&self, v: &mut [f64]) {
        Traffic::add(&self.traffic.reductions, 1);
        self.comm.max(v);
    }

    fn agree(&self, r: Result<(), StepError>) -> Result<(), StepError> {
        let mine = match &r {
            Ok(()) => Vec::new(),
            Err(e) => format!("rank {}: {e}", self.rank()).into_bytes(),
        };
        Traffic::add(&self.traffic.reductions, 1);
        let all = self.comm.all_gather(mine);
        r?;
        match all.iter().find(|m| !m.is_empty()) {
            Some(m) => Err(StepError::Structure(
                String::from_utf8_lossy(m).into_owned(),
            )),
            None => Ok(()),
        }
    }
}

/// Each rank's own particles, gathered on rank 0 in id order (for frames
/// and checkpoints, which then look as if one process wrote them).
pub fn gather<const D: usize>(slabs: &Slabs<D>, p: &Particles<D>) -> Option<Particles<D>> {
    let all = slabs.comm().gather(pack_owned(slabs, p))?;
    Some(whole_of(&all))
}

/// This rank's own particles, packed as a migration sends them (every
/// field of [`Particles`]).
pub fn pack_owned<const D: usize>(slabs: &Slabs<D>, p: &Particles<D>) -> Vec<u8> {
    let mut mine = Vec::new();
    for i in 0..p.len() {
        if slabs.owned(i) {
            pack(p, i, &mut mine);
        }
    }
    mine
}

/// The whole particle set, in id order, from every rank's
/// [`pack_owned`].
pub fn whole_of<const D: usize>(parts: &[Vec<u8>]) -> Particles<D> {
    let mut whole = Particles::<D>::default();
    for b in parts {
        unpack(&b[..], &mut whole);
    }
    let mut order: Vec<u32> = (0..whole.len() as u32).collect();
    order.sort_by_key(|&k| whole.id[k as usize]);
    whole.permute(&order);
    whole
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn peers_are_the_slabs_within_a_halo_and_the_relation_is_symmetric() {
        // Five slabs along x: [-inf, 0), [0, 1), [1, 1.05), [1.05, 3),
        // [3, inf), a halo of 0.5: the thin third slab's halo reaches past
        // the second and fourth.
        let cuts = vec![f64::NEG_INFINITY, 0.0, 1.0, 1.05, 3.0, f64::INFINITY];
        let peers: Vec<Vec<usize>> = crate::comm::Threads::world(5)
            .into_iter()
            .map(|c| {
                let mut s = Slabs::<2>::new(Box::new(c), 0.5);
                s.cuts = cuts.clone();
                s.peers()
            })
            .collect();
        assert_eq!(
            peers,
            vec![vec![1], vec![0, 2, 3], vec![1, 3], vec![1, 2, 4], vec![3]]
        );
        for (r, ps) in peers.iter().enumerate() {
            assert!(ps.iter().all(|&p| peers[p].contains(&r)), "{peers:?}");
        }
    }

    #[test]
    fn cuts_split_a_row_of_particles_into_equal_shares() {
        let mut xs: Vec<f64> = (0..100).map(|k| k as f64 * 0.01).collect();
        let c = cuts_of(&mut xs, 4);
        assert_eq!(c.len(), 5);
        let owner = |x: f64| c[1..4].partition_point(|&k| k <= x);
        let mut n = [0; 4];
        for k in 0..100 {
            n[owner(k as f64 * 0.01)] += 1;
        }
        assert_eq!(n, [25, 25, 25, 25]);
    }
}
