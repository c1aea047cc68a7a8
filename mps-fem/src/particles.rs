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
        use rayon::prelude::*;
        fn apply<T: Copy + Send + Sync>(v: &mut Vec<T>, order: &[u32]) {
            let new: Vec<T> = order
                .par_iter()
                .with_min_len(4096)
                .map(|&o| v[o as usize])
                .collect();
            *v = new;
        }
        apply(&mut self.id, order);
        apply(&mut self.kind, order);
        apply(&mut self.pos, order);
        apply(&mut self.vel, order);
        apply(&mut self.pressure, order);
        apply(&mut self.free_surface, order);
        apply(&mut self.wall_ref, order);
        apply(&mut self.body, order);
    }
}
