//! Measures of a run's health for the stability tests (issue 8, section 3):
//! pressure noise at a probe, particle disorder (spacing, clustering,
//! drift), wall penetration and false free-surface flags inside the bulk,
//! all from the run folder's outputs (probes.csv series, particle frames).

use crate::frame::Frame;
use std::collections::HashMap;

/// Standard deviation over mean of a series (the pressure noise of a
/// probe in still water); NaN for an empty series or a zero mean.
pub fn noise(values: &[f64]) -> f64 {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    var.sqrt() / mean
}

/// The particles of a frame in a hash grid of cells `cell` wide, for the
/// local queries below (post-processing: a frame at a time).
struct Grid<'a> {
    frame: &'a Frame,
    cell: f64,
    cells: HashMap<[i64; 3], Vec<u32>>,
}

impl<'a> Grid<'a> {
    fn new(frame: &'a Frame, cell: f64) -> Grid<'a> {
        let mut cells: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
        for (i, p) in frame.pos.iter().enumerate() {
            cells.entry(Self::key(p, cell)).or_default().push(i as u32);
        }
        Grid { frame, cell, cells }
    }

    fn key(p: &[f64; 3], cell: f64) -> [i64; 3] {
        p.map(|x| (x / cell).floor() as i64)
    }

    /// Calls `f(j, offset)` for every other particle j within one cell of
    /// particle i's (offset = pos_j - pos_i).
    fn around(&self, i: usize, mut f: impl FnMut(usize, [f64; 3])) {
        let p = self.frame.pos[i];
        let k = Self::key(&p, self.cell);
        let dz = if self.frame.dim == 3 { 1 } else { 0 };
        for a in -1..=1 {
            for b in -1..=1 {
                for c in -dz..=dz {
                    let Some(list) = self.cells.get(&[k[0] + a, k[1] + b, k[2] + c]) else {
                        continue;
                    };
                    for &j in list {
                        let j = j as usize;
                        if j != i {
                            let q = self.frame.pos[j];
                            f(j, [q[0] - p[0], q[1] - p[1], q[2] - p[2]]);
                        }
                    }
                }
            }
        }
    }
}

fn norm(d: [f64; 3]) -> f64 {
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}

fn fluid(frame: &Frame) -> impl Iterator<Item = usize> + '_ {
    (0..frame.kind.len()).filter(|&i| frame.kind[i] == 0)
}

/// Particle disorder and clustering of one frame, in units of dp.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spacing {
    /// The smallest distance from a fluid particle to any other particle.
    pub min: f64,
    /// The fraction of fluid particles whose nearest particle is closer
    /// than `close` (clustered pairs).
    pub close_fraction: f64,
}

/// Nearest-particle distances of the fluid particles (any partner kind),
/// over dp; `close` (in dp) is the clustering threshold. Distances beyond
/// 2 dp count as 2 dp (an isolated droplet is not a cluster).
pub fn spacing(frame: &Frame, dp: f64, close: f64) -> Spacing {
    let grid = Grid::new(frame, 2.0 * dp);
    let (mut min, mut n, mut closer) = (f64::INFINITY, 0usize, 0usize);
    for i in fluid(frame) {
        let mut d = 2.0 * dp;
        grid.around(i, |_, o| d = d.min(norm(o)));
        min = min.min(d / dp);
        n += 1;
        if d < close * dp {
            closer += 1;
        }
    }
    Spacing {
        min,
        close_fraction: closer as f64 / n.max(1) as f64,
    }
}

/// Root-mean-square displacement (in dp) of the fluid particles of `now`
/// from where the same ids were in `start` (the drift of still water).
pub fn rms_drift(start: &Frame, now: &Frame, dp: f64) -> f64 {
    let at: HashMap<u32, [f64; 3]> = fluid(start).map(|i| (start.id[i], start.pos[i])).collect();
    let (mut sum, mut n) = (0.0, 0usize);
    for i in fluid(now) {
        if let Some(p) = at.get(&now.id[i]) {
            let q = now.pos[i];
            sum += norm([q[0] - p[0], q[1] - p[1], q[2] - p[2]]).powi(2);
            n += 1;
        }
    }
    (sum / n.max(1) as f64).sqrt() / dp
}

/// Fluid particles whose centre is outside the box [min, max] (the tank's
/// inner faces): particles that went through a wall.
pub fn outside(frame: &Frame, min: &[f64], max: &[f64]) -> usize {
    fluid(frame)
        .filter(|&i| (0..frame.dim).any(|k| frame.pos[i][k] < min[k] || frame.pos[i][k] > max[k]))
        .count()
}

/// Free-surface flags inside the bulk: (flagged bulk particles, bulk
/// particles). A fluid particle is in the bulk when the particles (any
/// kind) within 3.1 dp number at least 95 % of a full square (cubic)
/// lattice's (28 in 2D, 122 in 3D): on a lattice, the particles 2.5 dp
/// or more from the edge (the third row in and deeper, corners out), where
/// a correct detection flags nothing.
pub fn surface_in_bulk(frame: &Frame, dp: f64) -> (usize, usize) {
    let r = 3.1 * dp;
    let full = lattice_count(frame.dim, 3.1);
    let grid = Grid::new(frame, r);
    let (mut flagged, mut bulk) = (0, 0);
    for i in fluid(frame) {
        let mut n = 0usize;
        grid.around(i, |_, o| n += usize::from(norm(o) < r));
        if n as f64 >= 0.95 * full as f64 {
            bulk += 1;
            flagged += usize::from(frame.free_surface[i] != 0);
        }
    }
    (flagged, bulk)
}

/// Points of the unit lattice within `r` of a point of it, itself left out.
fn lattice_count(dim: usize, r: f64) -> usize {
    let m = r.ceil() as i64;
    let z = if dim == 3 { m } else { 0 };
    let mut n = 0;
    for a in -m..=m {
        for b in -m..=m {
            for c in -z..=z {
                n += usize::from(((a * a + b * b + c * c) as f64) < r * r);
            }
        }
    }
    n - 1
}

/// The largest fluid speed of a frame (m/s).
pub fn max_speed(frame: &Frame) -> f64 {
    fluid(frame).map(|i| norm(frame.vel[i])).fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An nx x ny block of fluid on a dp lattice, every particle flagged
    /// as free surface when `flag`.
    fn block(nx: usize, ny: usize, dp: f64, flag: bool) -> Frame {
        let mut f = Frame {
            dim: 2,
            step: 0,
            time: 0.0,
            id: vec![],
            kind: vec![],
            free_surface: vec![],
            pos: vec![],
            vel: vec![],
            pressure: vec![],
        };
        for a in 0..nx {
            for b in 0..ny {
                f.id.push(f.id.len() as u32);
                f.kind.push(0);
                f.free_surface.push(u8::from(flag));
                f.pos
                    .push([(a as f64 + 0.5) * dp, (b as f64 + 0.5) * dp, 0.0]);
                f.vel.push([0.0, a as f64, 0.0]);
                f.pressure.push(0.0);
            }
        }
        f
    }

    #[test]
    fn measures_of_a_lattice() {
        assert_eq!(lattice_count(2, 3.1), 28);
        assert_eq!(lattice_count(3, 3.1), 122);
        let dp = 0.01;
        let mut f = block(20, 20, dp, true);
        let s = spacing(&f, dp, 0.5);
        assert!((s.min - 1.0).abs() < 1e-9 && s.close_fraction == 0.0);
        // Bulk: the third row in and deeper, the 4 corners out: 16^2 - 4.
        assert_eq!(surface_in_bulk(&f, dp), (252, 252));
        assert_eq!(outside(&f, &[0.0, 0.0], &[0.2, 0.2]), 0);
        assert_eq!(outside(&f, &[0.0, 0.0], &[0.19, 0.2]), 20);
        assert_eq!(max_speed(&f), 19.0);
        let start = f.clone();
        f.pos[0][0] += 0.3 * dp;
        let s = spacing(&f, dp, 0.8);
        assert!((s.min - 0.7).abs() < 1e-9, "{s:?}");
        assert_eq!(s.close_fraction, 2.0 / 400.0);
        assert!((rms_drift(&start, &f, dp) - 0.3 / 20.0).abs() < 1e-12);
        assert!((noise(&[1.0, 3.0]) - 0.5).abs() < 1e-12);
    }
}
