//! The collision model (Eqs. 12-13, Koshizuka et al. [66], Lee et al. [63]):
//! two particles closer than `alpha l0` that approach each other exchange
//! the normal part of their relative velocity,
//! `u_i' = u_i - (1 + eps) u_ij^n`, `u_j' = u_j + (1 + eps) u_ij^n`,
//! with `u_ij^n = m_j / (m_i + m_j) ((u_i - u_j) . n) n` (equal masses: a
//! half; a wall or dummy partner is infinitely heavy: one). Every fluid
//! particle sums the corrections from all its partners at once (a Jacobi
//! sweep), so the result is independent of order and thread count, and
//! fluid-fluid pairs conserve momentum exactly.

use crate::neighbours::Within;
use crate::particles::Kind;
use crate::vector::Vector;
use rayon::prelude::*;

/// Velocity corrections for the fluid particles; returns how many particles
/// collided. `pos` and `vel` are the predicted r* and u*; `neighbours`
/// holds at least the particles within `distance` of each.
pub fn corrections<const D: usize>(
    pos: &[Vector<D>],
    vel: &[Vector<D>],
    kind: &[Kind],
    neighbours: Within,
    distance: f64,
    coefficient: f64,
    out: &mut Vec<Vector<D>>,
) -> usize {
    let d2 = distance * distance;
    out.resize(pos.len(), Vector::<D>::zeros());
    out.par_iter_mut()
        .with_min_len(512)
        .enumerate()
        .map(|(i, du)| {
            *du = Vector::<D>::zeros();
            if kind[i] != Kind::Fluid {
                return 0usize;
            }
            neighbours.for_each(i, |j| {
                let d = pos[j] - pos[i];
                let r2 = d.norm_squared();
                if r2 >= d2 || r2 == 0.0 {
                    return;
                }
                let n = d / r2.sqrt();
                let approach = (vel[i] - vel[j]).dot(&n);
                if approach > 0.0 {
                    let share = if kind[j] == Kind::Fluid { 0.5 } else { 1.0 };
                    *du -= n * ((1.0 + coefficient) * share * approach);
                }
            });
            usize::from(*du != Vector::<D>::zeros())
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::neighbours::{Grid, NeighbourList};

    #[test]
    fn head_on_pair_conserves_momentum_and_loses_energy_by_eps() {
        let pos = vec![Vector::<2>::new(0.5, 0.5), Vector::<2>::new(0.505, 0.5)];
        let vel = vec![Vector::<2>::new(1.0, 0.3), Vector::<2>::new(-1.0, 0.0)];
        let kind = vec![Kind::Fluid, Kind::Fluid];
        let mut g = Grid::new(Vector::<2>::zeros(), Vector::<2>::repeat(1.0), 0.04);
        g.build(&pos).unwrap();
        let mut nl = NeighbourList::default();
        nl.build(&g, &pos, 0.04);
        let mut du = Vec::new();
        let eps = 0.5;
        assert_eq!(
            corrections(
                &pos,
                &vel,
                &kind,
                nl.within(f64::INFINITY),
                0.008,
                eps,
                &mut du
            ),
            2
        );
        let u: Vec<_> = (0..2).map(|i| vel[i] + du[i]).collect();
        assert!((u[0] + u[1] - vel[0] - vel[1]).norm() < 1e-14);
        // Normal relative velocity reverses and shrinks by eps.
        assert!(((u[0] - u[1])[0] + eps * (vel[0] - vel[1])[0]).abs() < 1e-14);
        // Tangential velocity untouched.
        assert!((u[0][1] - 0.3).abs() < 1e-14);
        // Separating particles do not collide.
        let away = vec![vel[1], vel[0]];
        assert_eq!(
            corrections(
                &pos,
                &away,
                &kind,
                nl.within(f64::INFINITY),
                0.008,
                eps,
                &mut du
            ),
            0
        );
    }
}
