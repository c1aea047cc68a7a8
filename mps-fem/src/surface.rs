//! Free-surface detection (Eqs. 10-11, after Zhang & Wan [55] and Khayyer et
//! al. [64]): a fluid or wall particle is on the free surface when its number
//! density is low, `n_i / n0 < beta` (Eq. 10), or when its neighbours are
//! arranged asymmetrically, `|<F>_i| > alpha |F|0` (Eq. 11). Dummy particles
//! are never surface particles: they are not in the pressure equation.

use crate::kernel::weight;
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

/// Marks the dry walls: wall particles with no fluid particle within the
/// Laplacian radius `re_lap`. They leave the PPE (Eq. 6) like dummies, so a
/// wall row beside them has no flux through them (not in the paper). Where
/// one solid covers another (a piston's bottom on the tank floor, a plate
/// standing on it) the covered walls are surrounded, so Eqs. 10-11 do not
/// flag them; solved, they would carry the water's pressure under the solid
/// to the dry side as a linear ramp, and the fluid at the corner would be
/// drawn into it. A fluid row never sees a dry wall: a wall within `re_lap`
/// of a fluid particle is wet.
pub fn dry_walls<const D: usize>(
    pos: &[Vector<D>],
    kind: &[Kind],
    nl: &NeighbourList,
    re_lap: f64,
    out: &mut Vec<bool>,
) {
    mark(out, pos.len(), |i| {
        kind[i] == Kind::Wall && !any_within(i, pos, nl, re_lap, |j| kind[j] == Kind::Fluid)
    });
}

/// `out[i] = flag(i)` for every particle, in parallel.
fn mark(out: &mut Vec<bool>, n: usize, flag: impl Fn(usize) -> bool + Sync) {
    out.resize(n, false);
    out.par_iter_mut()
        .with_min_len(512)
        .enumerate()
        .for_each(|(i, o)| *o = flag(i));
}

/// Whether a neighbour j of i with `pick(j)` lies closer than `reach`.
fn any_within<const D: usize>(
    i: usize,
    pos: &[Vector<D>],
    nl: &NeighbourList,
    reach: f64,
    pick: impl Fn(usize) -> bool,
) -> bool {
    let mut any = false;
    nl.for_each(i, |j| {
        any |= pick(j) && (pos[j] - pos[i]).norm() < reach;
    });
    any
}

/// Marks the particles that take the ghosts' terms: surface particles
/// (Eqs. 10-11) and those with a fluid surface particle within `reach`
/// ([`GhostTable::reach`]: the layers the table covers). Deeper down a
/// missing moment comes from disorder or from a crowded wall, not from a
/// surface: read as depth it would put p = 0 a few spacings above a
/// particle under metres of water and pull it into a sink (measured: a
/// fluid particle in the piston's corner of the solitary-wave tank, |m| =
/// 2.9 dp, read as the third layer: 3 % off its row's diagonal, 130 Pa
/// at 0.4 m depth, more than a layer's hydrostatic step).
pub fn near_surface<const D: usize>(
    pos: &[Vector<D>],
    kind: &[Kind],
    free_surface: &[bool],
    nl: &NeighbourList,
    reach: f64,
    out: &mut Vec<bool>,
) {
    mark(out, pos.len(), |i| {
        free_surface[i]
            || any_within(i, pos, nl, reach, |j| {
                free_surface[j] && kind[j] == Kind::Fluid
            })
    });
}

/// The ghost-fluid free surface (`mps.free_surface = "ghost"`, an option;
/// not in the paper). Surface particles become PPE unknowns, and the
/// neighbours a particle lacks beyond the surface are ghosts whose pressure
/// continues the particle's own linearly to zero at the surface:
/// `p_v = p_i (1 - r_v.n / h_i)`, with `n` the unit vector of the missing
/// sites' first moment `m_i = sum_missing W r_v = -sum_present W r_ij` and
/// `h_i` the particle's depth below the surface. In Eq. 6 the ghosts add
/// `(p_i / h_i) |m_i|` to the row; in Eq. 4 they add
/// `-(p_i / h_i) (D / n0) sum_missing W (r_v.n) r_v / |r_v|^2`. On a lattice
/// the depth of layer k is `(k + 1/2) l0` (the surface lies half a spacing
/// above the top layer) and both terms are tabulated against `|m|`, so a
/// particle's depth is read from its own neighbourhood.
#[derive(Clone, Debug, PartialEq)]
pub struct GhostTable {
    /// `|m|` of the layers from the top one down, strictly decreasing, the
    /// last 0 (the first layer that misses nothing).
    m: Vec<f64>,
    /// The Laplacian's ghost coefficient `|m| / h` of each layer.
    lap: Vec<f64>,
    /// The gradient's ghost coefficient `(D / n0) sum W (r.n)^2 / r^2 / h`.
    grad: Vec<f64>,
    /// The layer's number density over n0 (Eq. 9 without the missing sites):
    /// what Eq. 8's density term compares a particle at that depth with.
    density: Vec<f64>,
    /// Depth of the top layer, `l0 / 2`.
    h0: f64,
}

impl GhostTable {
    /// Direct sums over a lattice half-space; `re` (gradient) and `re_lap`
    /// are absolute radii, `n0` the lattice number density at `re`.
    pub fn new(dim: usize, l0: f64, re: f64, re_lap: f64, n0: f64) -> Self {
        let reach = (re.max(re_lap) / l0).ceil() as i64 + 1;
        let (mut m, mut lap, mut grad) = (Vec::new(), Vec::new(), Vec::new());
        let mut density = Vec::new();
        for layer in 0.. {
            let h = (layer as f64 + 0.5) * l0;
            let (mut mk, mut gk, mut nk) = (0.0, 0.0, 0.0);
            crate::kernel::for_each_offset(dim, reach, |k| {
                // Missing sites lie more than `layer` spacings above.
                if k[dim - 1] > layer {
                    let r2: f64 = k.iter().map(|&c| (c as f64 * l0).powi(2)).sum();
                    let r = r2.sqrt();
                    let up = k[dim - 1] as f64 * l0;
                    mk += weight(r, re_lap) * up;
                    gk += weight(r, re) * up * up / r2;
                    nk += weight(r, re);
                }
            });
            m.push(mk);
            lap.push(mk / h);
            grad.push(dim as f64 / n0 * gk / h);
            density.push(1.0 - nk / n0);
            if mk == 0.0 {
                break;
            }
        }
        GhostTable {
            m,
            lap,
            grad,
            density,
            h0: 0.5 * l0,
        }
    }

    /// How far below a surface particle the table's layers reach: the
    /// deepest layer that misses a site, plus half a spacing.
    pub fn reach(&self) -> f64 {
        (self.m.len() as f64 - 1.5) * 2.0 * self.h0
    }

    /// The Laplacian and gradient coefficients and the expected number
    /// density for a missing moment of norm `m`: linear between the
    /// layers; beyond the top layer's (a thin sheet, a splash) the depth
    /// stays `l0 / 2` and the rest as the top layer's.
    pub fn coefficients(&self, m: f64) -> Ghost {
        if m >= self.m[0] {
            return Ghost {
                laplacian: m / self.h0,
                gradient: self.grad[0],
                density: self.density[0],
            };
        }
        for k in 1..self.m.len() {
            if m >= self.m[k] {
                let t = (m - self.m[k]) / (self.m[k - 1] - self.m[k]);
                let mix = |v: &[f64]| v[k] + t * (v[k - 1] - v[k]);
                return Ghost {
                    laplacian: mix(&self.lap),
                    gradient: mix(&self.grad),
                    density: mix(&self.density),
                };
            }
        }
        Ghost::DEEP
    }
}

/// What [`GhostTable::coefficients`] gives for one particle.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Ghost {
    /// Added to the particle's row of Eq. 6 (times `p_i`).
    pub laplacian: f64,
    /// The ghosts' share of Eq. 4 is `-p_i gradient m / |m|`.
    pub gradient: f64,
    /// The number density of a lattice particle at that depth, over n0.
    pub density: f64,
}

impl Ghost {
    /// A particle whose neighbourhood misses nothing.
    pub const DEEP: Ghost = Ghost {
        laplacian: 0.0,
        gradient: 0.0,
        density: 1.0,
    };
}

/// `m_i = -sum_j W(r_ij, re_lap) r_ij` over every neighbour (dummies
/// included): the first moment of the sites particle i lacks, zero in a
/// full lattice neighbourhood.
pub fn missing_moment<const D: usize>(
    i: usize,
    pos: &[Vector<D>],
    nl: &NeighbourList,
    re_lap: f64,
) -> Vector<D> {
    let pi = pos[i];
    let mut m = Vector::<D>::zeros();
    nl.for_each(i, |j| {
        let d = pos[j] - pi;
        m -= d * weight(d.norm(), re_lap);
    });
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::LatticeConstants;
    use crate::neighbours::Grid;

    /// A 2D lattice of `kind_at(x, y)` over `0..w` x `0..h` (spacing 1)
    /// and its neighbour list at `re`.
    fn lattice_2d(
        w: usize,
        h: usize,
        re: f64,
        kind_at: impl Fn(usize, usize) -> Kind,
    ) -> (Vec<Vector<2>>, Vec<Kind>, NeighbourList) {
        let (mut pos, mut kind) = (Vec::new(), Vec::new());
        for y in 0..h {
            for x in 0..w {
                pos.push(Vector::<2>::new(x as f64, y as f64));
                kind.push(kind_at(x, y));
            }
        }
        let mut g = Grid::new(
            Vector::<2>::repeat(-1.0),
            Vector::<2>::new(w as f64 + 1.0, h as f64 + 1.0),
            re,
        );
        g.build(&pos).unwrap();
        let mut nl = NeighbourList::default();
        nl.build(&g, &pos, re);
        (pos, kind, nl)
    }

    /// A block resting on the tank floor (the piston of a wave tank): the
    /// floor's wall row runs under it and the block's bottom row lies on
    /// the floor, all surrounded. Water fills x >= 20 above the floor. The
    /// walls within re_lap = 4 of a fluid particle are wet; those further
    /// under the block, and the block's walls, are dry; no fluid or dummy
    /// particle is ever dry.
    #[test]
    fn walls_covered_by_another_solid_beyond_re_lap_of_the_water_are_dry() {
        let re_lap = 4.0;
        // The block: x < 14, y >= 4, its outer layer walls (bottom row and
        // the face column x = 13), its inside dummies.
        let (pos, kind, nl) = lattice_2d(40, 12, re_lap, |x, y| match (x, y) {
            (_, 0..=2) => Kind::Dummy,
            (_, 3) => Kind::Wall,
            (0..=13, 4) | (13, _) => Kind::Wall,
            (0..=12, _) => Kind::Dummy,
            _ => Kind::Fluid,
        });
        let mut dry = Vec::new();
        dry_walls(&pos, &kind, &nl, re_lap, &mut dry);
        let at = |x: usize, y: usize| y * 40 + x;
        let nearest_water = |i: usize| {
            (0..pos.len())
                .filter(|&j| kind[j] == Kind::Fluid)
                .map(|j| (pos[j] - pos[i]).norm())
                .fold(f64::INFINITY, f64::min)
        };
        let mut wet_under = 0;
        for i in 0..pos.len() {
            match kind[i] {
                Kind::Wall => {
                    assert_eq!(dry[i], nearest_water(i) >= re_lap, "{:?}", pos[i]);
                    if !dry[i] && pos[i][1] == 3.0 && pos[i][0] < 14.0 {
                        wet_under += 1;
                    }
                }
                _ => assert!(!dry[i]),
            }
        }
        // Under the block the floor is wet within re_lap of the corner
        // particle (14, 4): x = 11..13.
        assert!(!dry[at(11, 3)] && dry[at(10, 3)] && dry[at(2, 3)]);
        assert_eq!(wet_under, 3);
        // The block's bottom row likewise; its face column all wet.
        assert!(!dry[at(11, 4)] && dry[at(10, 4)] && !dry[at(13, 11)]);
    }

    /// Only surface particles and those with a fluid surface particle
    /// within the table's reach take the ghosts' terms: in still water 12
    /// layers deep, the top three layers (those the 2D table at re_lap = 4
    /// covers: below them a lattice particle misses nothing), none below,
    /// whatever their neighbourhoods.
    #[test]
    fn ghosts_reach_only_the_layers_near_a_surface() {
        let re_lap = 4.0;
        let lat = LatticeConstants::new(2, 1.0, 2.1, re_lap);
        let table = GhostTable::new(2, 1.0, 2.1, re_lap, lat.n0);
        assert_eq!(table.reach(), 2.5);
        assert!(table.coefficients(0.0) == Ghost::DEEP);
        let (pos, kind, nl) = lattice_2d(30, 12, re_lap, |_, _| Kind::Fluid);
        let fs: Vec<bool> = pos.iter().map(|p| p[1] == 11.0).collect();
        let mut near = Vec::new();
        near_surface(&pos, &kind, &fs, &nl, table.reach(), &mut near);
        for (i, p) in pos.iter().enumerate() {
            assert_eq!(near[i], p[1] > 8.0, "{p:?}");
        }
        // A wall surface particle does not gate the fluid beside it in.
        let kind: Vec<Kind> = pos
            .iter()
            .map(|p| if p[0] == 0.0 { Kind::Wall } else { Kind::Fluid })
            .collect();
        let fs: Vec<bool> = pos.iter().map(|p| p[0] == 0.0).collect();
        near_surface(&pos, &kind, &fs, &nl, table.reach(), &mut near);
        for (i, p) in pos.iter().enumerate() {
            assert_eq!(near[i], p[0] == 0.0, "{p:?}");
        }
    }

    /// With hydrostatic pressure p = (l0/2 - y) below a flat top layer at
    /// y = 0, the ghosts make each layer's Laplacian vanish and its gradient
    /// exact, as in a full neighbourhood; the layers the table interpolates
    /// between are the lattice's own, so this checks the sums and the moment.
    #[test]
    fn ghosts_continue_a_hydrostatic_field_exactly_on_a_lattice() {
        fn check<const D: usize>(width: usize, re_lap: f64) {
            let (l0, re, depth) = (1.0, 2.1, 8usize);
            let mut pos = Vec::new();
            let cells = width.pow(D as u32 - 1);
            for y in 0..depth {
                for c in 0..cells {
                    let mut p = Vector::<D>::zeros();
                    let mut c = c;
                    for a in 0..D - 1 {
                        p[a] = (c % width) as f64 * l0;
                        c /= width;
                    }
                    p[D - 1] = -(y as f64) * l0;
                    pos.push(p);
                }
            }
            let mut g = Grid::new(
                Vector::<D>::repeat(-(depth as f64) - 1.0),
                Vector::<D>::repeat(width as f64 + 1.0),
                re_lap,
            );
            g.build(&pos).unwrap();
            let mut nl = NeighbourList::default();
            nl.build(&g, &pos, re_lap);
            let lat = LatticeConstants::new(D, l0, re, re_lap);
            let table = GhostTable::new(D, l0, re, re_lap, lat.n0);
            let p = |i: usize| 0.5 * l0 - pos[i][D - 1];
            let mid = {
                let mut c = 0;
                for _ in 0..D - 1 {
                    c = c * width + width / 2;
                }
                c
            };
            for layer in 0..5 {
                let i = layer * cells + mid;
                let m = missing_moment(i, &pos, &nl, re_lap);
                let c = table.coefficients(m.norm());
                let (lap_c, grad_c) = (c.laplacian, c.gradient);
                let (mut lap, mut scale) = (lap_c * p(i), 0.0);
                let mut grad = Vector::<D>::zeros();
                nl.for_each(i, |j| {
                    let d = pos[j] - pos[i];
                    let r = d.norm();
                    lap += weight(r, re_lap) * (p(i) - p(j));
                    scale += weight(r, re_lap) * (p(i) - p(j)).abs();
                    if r < re {
                        grad += d * ((p(j) - p(i)) * weight(r, re) / (r * r));
                    }
                });
                grad *= D as f64 / lat.n0;
                if m.norm() > 0.0 {
                    grad -= m * (p(i) * grad_c / m.norm());
                }
                assert!(
                    lap.abs() < 1e-12 * scale,
                    "{D}D layer {layer}: {lap} of {scale}"
                );
                let mut exact = Vector::<D>::zeros();
                exact[D - 1] = -1.0;
                assert!(
                    (grad - exact).norm() < 1e-12,
                    "{D}D layer {layer}: {grad:?}"
                );
            }
            let none = table.coefficients(0.0);
            assert_eq!(
                (none.laplacian, none.gradient, none.density),
                (0.0, 0.0, 1.0)
            );
            // The top layer's number density, summed directly.
            let top = mid;
            let mut n = 0.0;
            nl.for_each(top, |j| n += weight((pos[j] - pos[top]).norm(), re));
            let c = table.coefficients(missing_moment(top, &pos, &nl, re_lap).norm());
            assert!(
                (c.density - n / lat.n0).abs() < 1e-12,
                "{} vs {}",
                c.density,
                n / lat.n0
            );
        }
        check::<2>(13, 4.0);
        check::<3>(9, 3.1);
    }
}
