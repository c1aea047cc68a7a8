//! Free-surface detection (Eqs. 10-11, after Zhang & Wan [55] and Khayyer et
//! al. [64]): a fluid or wall particle is on the free surface when its number
//! density is low, `n_i / n0 < beta` (Eq. 10), or when its neighbours are
//! arranged asymmetrically, `|<F>_i| > alpha |F|0` (Eq. 11). Dummy particles
//! are never surface particles: they are not in the pressure equation.

use crate::neighbours::NeighbourList;
use crate::operators::Operators;
use crate::particles::Kind;
use crate::vector::Vector;
use rayon::prelude::*;

/// Marks the surface particles. `n` is the number density of Eq. 9.
#[allow(clippy::too_many_arguments)]
pub fn detect<const D: usize>(
    ops: &Operators,
    pos: &[Vector<D>],
    kind: &[Kind],
    n: &[f64],
    nl: &NeighbourList,
    beta: f64,
    alpha: f64,
    out: &mut Vec<bool>,
) {
    let n0 = ops.lattice.n0;
    let f0 = ops.lattice.f0;
    out.resize(pos.len(), false);
    out.par_iter_mut()
        .with_min_len(512)
        .enumerate()
        .for_each(|(i, s)| {
            *s = kind[i] != Kind::Dummy
                && (n[i] < beta * n0 || ops.asymmetry(i, pos, nl).norm() > alpha * f0);
        });
}
