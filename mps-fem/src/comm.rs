//! The message passing that a domain-decomposed run needs (issue 10,
//! the paper's Section 2.1 and Fig. 1): an all-to-all of bytes for the
//! halo and migration, an all-gather for the reductions, and a gather to
//! rank 0 for the output. Three implementations: [`Serial`] (one process),
//! [`Threads`] (ranks as threads of one process, so the decomposition is
//! tested without MPI) and, behind the `mpi` cargo feature, `Mpi`
//! (rsmpi on Open MPI).
//!
//! Every reduction is an all-gather summed in rank order, so each rank gets
//! bitwise the same value and the CG's control flow cannot diverge.

use std::sync::{Arc, Barrier, Mutex};

/// A communicator of `size()` ranks.
pub trait Comm: Send + Sync {
    fn rank(&self) -> usize;
    fn size(&self) -> usize;
    /// Sends `out[s]` to rank s (out has `size()` entries) and returns
    /// what each rank sent to this one, by source rank.
    fn exchange(&self, out: Vec<Vec<u8>>) -> Vec<Vec<u8>>;
    /// Sends `out[k]` to rank `peers[k]` and returns what each peer sent
    /// to this one, in `peers`' order: the halo exchange of Fig. 1, with
    /// the neighbouring ranks only. The relation must be symmetric (each
    /// rank in `peers` lists this one) and every rank of the world calls
    /// it at the same point. By default an [`Comm::exchange`] with empty
    /// messages to the other ranks; over MPI, point-to-point messages to
    /// the peers alone.
    fn exchange_with(&self, peers: &[usize], out: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
        let mut all = vec![Vec::new(); self.size()];
        for (&p, m) in peers.iter().zip(out) {
            all[p] = m;
        }
        let mut got = self.exchange(all);
        peers.iter().map(|&p| std::mem::take(&mut got[p])).collect()
    }
    /// Every rank's `mine`, by rank, on every rank.
    fn all_gather(&self, mine: Vec<u8>) -> Vec<Vec<u8>>;
    /// Every rank's `mine`, by rank, on rank 0 (`None` elsewhere).
    fn gather(&self, mine: Vec<u8>) -> Option<Vec<Vec<u8>>> {
        let all = self.all_gather(mine);
        (self.rank() == 0).then_some(all)
    }

    /// Element-wise sum over the ranks, added in rank order (the same
    /// bits on every rank).
    fn sum(&self, v: &mut [f64]) {
        if self.size() == 1 {
            return;
        }
        let all = self.all_gather(f64s_to_bytes(v));
        v.iter_mut().for_each(|x| *x = 0.0);
        for b in &all {
            for (x, y) in v.iter_mut().zip(bytes_to_f64s(b)) {
                *x += y;
            }
        }
    }

    /// Element-wise maximum over the ranks (NaN wins).
    fn max(&self, v: &mut [f64]) {
        if self.size() == 1 {
            return;
        }
        let all = self.all_gather(f64s_to_bytes(v));
        v.iter_mut().for_each(|x| *x = f64::NEG_INFINITY);
        for b in &all {
            for (x, y) in v.iter_mut().zip(bytes_to_f64s(b)) {
                *x = if x.is_nan() || y.is_nan() {
                    f64::NAN
                } else {
                    x.max(y)
                };
            }
        }
    }
}

pub fn f64s_to_bytes(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

pub fn bytes_to_f64s(b: &[u8]) -> impl Iterator<Item = f64> + '_ {
    b.chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
}

/// One process: every call returns at once.
#[derive(Clone, Copy, Debug, Default)]
pub struct Serial;

impl Comm for Serial {
    fn rank(&self) -> usize {
        0
    }
    fn size(&self) -> usize {
        1
    }
    fn exchange(&self, out: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
        out
    }
    fn all_gather(&self, mine: Vec<u8>) -> Vec<Vec<u8>> {
        vec![mine]
    }
}

/// The mailboxes that [`Threads`] ranks share.
struct World {
    size: usize,
    barrier: Barrier,
    /// `slots[from][to]`.
    slots: Mutex<Vec<Vec<Option<Vec<u8>>>>>,
}

/// A rank of an in-process world: ranks are threads that meet at a barrier
/// and pass bytes through shared mailboxes. Each collective is two barrier
/// waits: post, then read.
#[derive(Clone)]
pub struct Threads {
    rank: usize,
    world: Arc<World>,
}

impl Threads {
    /// The `size` ranks of a new world, to be moved one to a thread.
    pub fn world(size: usize) -> Vec<Threads> {
        assert!(size > 0);
        let world = Arc::new(World {
            size,
            barrier: Barrier::new(size),
            slots: Mutex::new(vec![vec![None; size]; size]),
        });
        (0..size)
            .map(|rank| Threads {
                rank,
                world: world.clone(),
            })
            .collect()
    }

    fn post(&self, out: Vec<Vec<u8>>) {
        let mut s = self.world.slots.lock().expect("mailboxes");
        for (to, m) in out.into_iter().enumerate() {
            s[self.rank][to] = Some(m);
        }
    }
}

impl Comm for Threads {
    fn rank(&self) -> usize {
        self.rank
    }
    fn size(&self) -> usize {
        self.world.size
    }
    fn exchange(&self, out: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
        assert_eq!(out.len(), self.size(), "one message per rank");
        self.post(out);
        self.world.barrier.wait();
        let got = {
            let mut s = self.world.slots.lock().expect("mailboxes");
            (0..self.size())
                .map(|from| s[from][self.rank].take().unwrap_or_default())
                .collect()
        };
        self.world.barrier.wait();
        got
    }
    fn all_gather(&self, mine: Vec<u8>) -> Vec<Vec<u8>> {
        let out = vec![mine; self.size()];
        self.exchange(out)
    }
}

#[cfg(feature = "mpi")]
pub use self::mpi_comm::Mpi;

#[cfg(feature = "mpi")]
mod mpi_comm {
    use super::Comm;
    use mpi::datatype::{Partition, PartitionMut};
    use mpi::topology::SimpleCommunicator;
    use mpi::traits::*;
    use mpi::Count;

    /// MPI_COMM_WORLD through rsmpi. MPI is finalised when the universe
    /// that [`Mpi::init`] returns drops: keep it on the main thread.
    pub struct Mpi {
        world: SimpleCommunicator,
    }

    // rsmpi's handles are plain integers into Open MPI; the solver calls
    // MPI from one thread at a time (the step's), which MPI_THREAD_FUNNELED
    // or better allows.
    unsafe impl Send for Mpi {}
    unsafe impl Sync for Mpi {}

    impl Mpi {
        /// Initialises MPI (calls from one thread at a time, any thread);
        /// `None` when it was initialised already.
        pub fn init() -> Option<(mpi::environment::Universe, Mpi)> {
            let (universe, _) = mpi::initialize_with_threading(mpi::Threading::Serialized)?;
            let world = universe.world();
            Some((universe, Mpi { world }))
        }
    }

    /// The tag of the halo's point-to-point messages.
    const HALO_TAG: i32 = 7;

    fn displs(counts: &[Count]) -> Vec<Count> {
        counts
            .iter()
            .scan(0, |acc, &c| {
                let d = *acc;
                *acc += c;
                Some(d)
            })
            .collect()
    }

    /// Splits a received buffer by counts, dropping each message's lead
    /// byte (see [`framed`]).
    fn split(buf: Vec<u8>, counts: &[Count]) -> Vec<Vec<u8>> {
        let mut out = Vec::with_capacity(counts.len());
        let mut at = 0usize;
        for &c in counts {
            out.push(buf[at + 1..at + c as usize].to_vec());
            at += c as usize;
        }
        out
    }

    /// A message with one lead byte: Open MPI refuses a collective whose
    /// buffers are all empty (MPI_ERR_ARG), as a step's "no error" is.
    fn framed(m: &[u8]) -> Vec<u8> {
        let mut v = Vec::with_capacity(m.len() + 1);
        v.push(1);
        v.extend_from_slice(m);
        v
    }

    impl Comm for Mpi {
        fn rank(&self) -> usize {
            self.world.rank() as usize
        }
        fn size(&self) -> usize {
            self.world.size() as usize
        }
        fn exchange(&self, out: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
            let out: Vec<Vec<u8>> = out.iter().map(|m| framed(m)).collect();
            let send_counts: Vec<Count> = out.iter().map(|m| m.len() as Count).collect();
            let mut recv_counts = vec![0 as Count; self.size()];
            self.world
                .all_to_all_into(&send_counts[..], &mut recv_counts[..]);
            let send: Vec<u8> = out.concat();
            let sd = displs(&send_counts);
            let rd = displs(&recv_counts);
            let total: Count = recv_counts.iter().sum();
            let mut recv = vec![0u8; total as usize];
            {
                let sp = Partition::new(&send[..], &send_counts[..], &sd[..]);
                let mut rp = PartitionMut::new(&mut recv[..], &recv_counts[..], &rd[..]);
                self.world.all_to_all_varcount_into(&sp, &mut rp);
            }
            split(recv, &recv_counts)
        }
        fn exchange_with(&self, peers: &[usize], out: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
            // Non-blocking sends to every peer, then a blocking receive of
            // any length from each (probe, then receive), then the sends
            // complete: no order of the peers can deadlock.
            let out: Vec<Vec<u8>> = out.iter().map(|m| framed(m)).collect();
            mpi::request::multiple_scope(peers.len(), |scope, sends| {
                for (&p, m) in peers.iter().zip(&out) {
                    let r = self
                        .world
                        .process_at_rank(p as i32)
                        .immediate_send_with_tag(scope, &m[..], HALO_TAG);
                    sends.add(r);
                }
                let got: Vec<Vec<u8>> = peers
                    .iter()
                    .map(|&p| {
                        let (m, _) = self
                            .world
                            .process_at_rank(p as i32)
                            .receive_vec_with_tag::<u8>(HALO_TAG);
                        m[1..].to_vec()
                    })
                    .collect();
                let mut done = Vec::new();
                sends.wait_all(&mut done);
                got
            })
        }
        fn all_gather(&self, mine: Vec<u8>) -> Vec<Vec<u8>> {
            let mine = framed(&mine);
            let n = mine.len() as Count;
            let mut counts = vec![0 as Count; self.size()];
            self.world.all_gather_into(&n, &mut counts[..]);
            let d = displs(&counts);
            let total: Count = counts.iter().sum();
            let mut recv = vec![0u8; total as usize];
            {
                let mut rp = PartitionMut::new(&mut recv[..], &counts[..], &d[..]);
                self.world.all_gather_varcount_into(&mine[..], &mut rp);
            }
            split(recv, &counts)
        }
        fn gather(&self, mine: Vec<u8>) -> Option<Vec<Vec<u8>>> {
            let root = self.world.process_at_rank(0);
            let mine = framed(&mine);
            let n = mine.len() as Count;
            if self.rank() == 0 {
                let mut counts = vec![0 as Count; self.size()];
                root.gather_into_root(&n, &mut counts[..]);
                let d = displs(&counts);
                let total: Count = counts.iter().sum();
                let mut recv = vec![0u8; total as usize];
                {
                    let mut rp = PartitionMut::new(&mut recv[..], &counts[..], &d[..]);
                    root.gather_varcount_into_root(&mine[..], &mut rp);
                }
                Some(split(recv, &counts))
            } else {
                root.gather_into(&n);
                root.gather_varcount_into(&mine[..]);
                None
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn on_threads<T: Send + 'static>(
        size: usize,
        f: impl Fn(Threads) -> T + Send + Sync + 'static,
    ) -> Vec<T> {
        let f = Arc::new(f);
        let hs: Vec<_> = Threads::world(size)
            .into_iter()
            .map(|c| {
                let f = f.clone();
                std::thread::spawn(move || f(c))
            })
            .collect();
        hs.into_iter().map(|h| h.join().expect("rank")).collect()
    }

    #[test]
    fn threads_exchange_delivers_each_message_to_its_rank() {
        let got = on_threads(3, |c| {
            let out = (0..3).map(|to| vec![c.rank() as u8, to as u8]).collect();
            c.exchange(out)
        });
        for (me, g) in got.iter().enumerate() {
            for (from, m) in g.iter().enumerate() {
                assert_eq!(m, &vec![from as u8, me as u8]);
            }
        }
    }

    #[test]
    fn sums_and_maxima_are_the_same_bits_on_every_rank() {
        let got = on_threads(4, |c| {
            let mut v = [0.1 * (c.rank() + 1) as f64, -(c.rank() as f64)];
            c.sum(&mut v);
            let mut m = [c.rank() as f64];
            c.max(&mut m);
            (v, m[0])
        });
        let want = 0.1 + 0.2 + 0.30000000000000004 + 0.4;
        for (v, m) in &got {
            assert_eq!(v[0].to_bits(), got[0].0[0].to_bits());
            assert!((v[0] - want).abs() < 1e-15);
            assert_eq!(v[1], -6.0);
            assert_eq!(*m, 3.0);
        }
    }

    #[test]
    fn gather_reaches_rank_zero_only() {
        let got = on_threads(2, |c| c.gather(vec![c.rank() as u8; c.rank() + 1]));
        assert_eq!(got[0], Some(vec![vec![0u8], vec![1u8, 1u8]]));
        assert_eq!(got[1], None);
    }
}
