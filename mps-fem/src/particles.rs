//! The particle set: fluid, wall and dummy particles in one structure of arrays.

use crate::vector::Vector;

/// What a particle is. Wall particles take part in the pressure Poisson
/// equation; dummy particles behind them only complete the number density
/// (and carry an extrapolated pressure for the gradient).
#[repr(u8)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Kind {
    Fluid = 0,
    Wall = 1,
    Dummy = 2,
}

impl Kind {
    pub fn from_u8(v: u8) -> Option<Kind> {
        match v {
            0 => Some(Kind::Fluid),
            1 => Some(Kind::Wall),
            2 => Some(Kind::Dummy),
            _ => None,
        }
    }
}

/// Marks a dummy particle's missing wall reference.
pub const NO_WALL: u32 = u32::MAX;

#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct Particles<const D: usize> {
    /// Stable identity; arrays are reordered by cell every step.
    pub id: Vec<u32>,
    pub kind: Vec<Kind>,
    pub pos: Vec<Vector<D>>,
    pub vel: Vec<Vector<D>>,
    /// Pa. Fluid and wall particles: from the PPE; dummies: extrapolated.
    pub pressure: Vec<f64>,
    /// Dirichlet p = 0 (Eqs. 10-11) at the last pressure solve.
    pub free_surface: Vec<bool>,
    /// For a dummy: the id of the wall particle its pressure comes from.
    pub wall_ref: Vec<u32>,
    /// The body (case order) a boundary particle belongs to; [`NO_BODY`]
    /// for the fluid and the tank.
    #[serde(default)]
    pub body: Vec<u32>,
}

/// Marks a particle that belongs to no body (fluid, tank walls).
pub const NO_BODY: u32 = u32::MAX;

impl<const D: usize> Particles<D> {
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    pub fn push(&mut self, kind: Kind, pos: Vector<D>, vel: Vector<D>) {
        self.id.push(self.pos.len() as u32);
        self.kind.push(kind);
        self.pos.push(pos);
        self.vel.push(vel);
        self.pressure.push(0.0);
        self.free_surface.push(false);
        self.wall_ref.push(NO_WALL);
        self.body.push(NO_BODY);
    }

    /// Drops the spare capacity that pushing left (up to half of each
    /// array; the step's scratch inherits one of them at the first search).
    pub fn shrink_to_fit(&mut self) {
        self.id.shrink_to_fit();
        self.kind.shrink_to_fit();
        self.pos.shrink_to_fit();
        self.vel.shrink_to_fit();
        self.pressure.shrink_to_fit();
        self.free_surface.shrink_to_fit();
        self.wall_ref.shrink_to_fit();
        self.body.shrink_to_fit();
    }

    /// Keeps the particles with `keep[index]`, renumbering ids to the new
    /// indices (ids must equal indices, as right after building a scene);
    /// dummies whose wall particle goes lose their reference.
    pub fn retain(&mut self, keep: &[bool]) {
        assert!(self.id.iter().enumerate().all(|(k, &id)| id as usize == k));
        let mut new_id = vec![NO_WALL; self.len()];
        let mut order = Vec::new();
        for (k, &kp) in keep.iter().enumerate() {
            if kp {
                new_id[k] = order.len() as u32;
                order.push(k as u32);
            }
        }
        self.permute(&order);
        for (k, id) in self.id.iter_mut().enumerate() {
            *id = k as u32;
        }
        for w in &mut self.wall_ref {
            if *w != NO_WALL {
                *w = new_id[*w as usize];
            }
        }
    }

    pub fn count(&self, kind: Kind) -> usize {
        self.kind.iter().filter(|&&k| k == kind).count()
    }

    /// Reorders every array so that new index k holds old particle `order[k]`.
    pub fn permute(&mut self, order: &[u32]) {
        self.permute_with(order, &mut Vec::new());
    }

    /// [`Particles::permute`], the positions and velocities through
    /// `spare` (left holding the old velocities): a step's search reuses
    /// its scratch vectors instead of a new array of each (23 MB at 1e6
    /// particles in 3D, the search's transient peak).
    pub fn permute_with(&mut self, order: &[u32], spare: &mut Vec<Vector<D>>) {
        use rayon::prelude::*;
        fn gather<T: Copy + Send + Sync>(v: &[T], order: &[u32], out: &mut Vec<T>) {
            out.clear();
            out.par_extend(order.par_iter().with_min_len(4096).map(|&o| v[o as usize]));
        }
        fn apply<T: Copy + Send + Sync>(v: &mut Vec<T>, order: &[u32]) {
            let mut new = Vec::with_capacity(order.len());
            gather(v, order, &mut new);
            *v = new;
        }
        apply(&mut self.id, order);
        apply(&mut self.kind, order);
        for v in [&mut self.pos, &mut self.vel] {
            gather(v, order, spare);
            std::mem::swap(v, spare);
        }
        apply(&mut self.pressure, order);
        apply(&mut self.free_surface, order);
        apply(&mut self.wall_ref, order);
        apply(&mut self.body, order);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Through a spare buffer of any contents, every array is reordered as
    /// `order` says, and the spare keeps its allocation for the next call.
    #[test]
    fn permuting_through_a_spare_reorders_every_array() {
        let mut p = Particles::<2>::default();
        for k in 0..5 {
            let x = k as f64;
            p.push(
                Kind::Fluid,
                Vector::<2>::new(x, -x),
                Vector::<2>::new(10.0 * x, 0.5),
            );
            p.pressure[k] = 100.0 * x;
            p.wall_ref[k] = k as u32 + 7;
        }
        p.kind[3] = Kind::Wall;
        p.free_surface[1] = true;
        let order = [4u32, 1, 3, 0, 2];
        let mut plain = p.clone();
        plain.permute(&order);
        let mut spare = vec![Vector::<2>::repeat(9.0); 2];
        p.permute_with(&order, &mut spare);
        for (k, &o) in order.iter().enumerate() {
            let x = o as f64;
            assert_eq!(p.id[k], o);
            assert_eq!(p.pos[k], Vector::<2>::new(x, -x));
            assert_eq!(p.vel[k], Vector::<2>::new(10.0 * x, 0.5));
            assert_eq!(p.pressure[k], 100.0 * x);
            assert_eq!(p.wall_ref[k], o + 7);
            assert_eq!(p.free_surface[k], o == 1);
            assert_eq!(p.kind[k] == Kind::Wall, o == 3);
        }
        assert_eq!((p.pos.clone(), p.vel.clone()), (plain.pos, plain.vel));
        assert_eq!(p.id, plain.id);
        assert!(spare.capacity() >= order.len());
    }
}
