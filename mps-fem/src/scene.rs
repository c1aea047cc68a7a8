//! Builds the initial particle set of a case: fluid blocks and the tank's
//! wall and dummy layers on one lattice of spacing dp, aligned with the
//! tank's inner corner so that each particle stands for one dp^D cell (the
//! tank's inner faces lie half a spacing outside the outermost fluid
//! particles).

use crate::case::{Case, CaseError};
use crate::particles::{Kind, Particles};
use crate::vector::Vector;
use std::collections::{BTreeSet, HashMap};
use std::path::Path;

/// The initial state of a case's fluid and walls.
pub struct Scene<const D: usize> {
    pub particles: Particles<D>,
    /// The domain particles may occupy.
    pub lo: Vector<D>,
    pub hi: Vector<D>,
    /// Cells of the tank's inner box along each axis.
    pub cells: [i64; D],
    /// Highest fluid point above the tank floor (m), for the speed estimate.
    pub fluid_height: f64,
}

fn vec_of<const D: usize>(v: &[f64]) -> Vector<D> {
    Vector::<D>::from_fn(|a, _| v[a])
}

impl<const D: usize> Scene<D> {
    pub fn build(case: &Case, path: &Path) -> Result<Self, CaseError> {
        let dp = case.dp();
        let tmin = vec_of::<D>(&case.tank().min);
        let tmax = vec_of::<D>(&case.tank().max);
        let mut cells = [0i64; D];
        for a in 0..D {
            cells[a] = ((tmax[a] - tmin[a]) / dp).round() as i64;
        }
        let total: f64 = cells.iter().map(|&c| c as f64).product();
        if total > 5e8 {
            return Err(CaseError {
                file: path.to_owned(),
                field: "simulation.dp".into(),
                message: format!("dp = {dp} m puts {total:.3e} cells in the tank; use a larger dp"),
            });
        }
        let centre = |k: &[i64; D]| Vector::<D>::from_fn(|a, _| tmin[a] + (k[a] as f64 + 0.5) * dp);
        let mut p = Particles::<D>::default();
        // Fluid: every tank cell whose centre lies in a block (blocks may overlap).
        let mut fluid: BTreeSet<[i64; D]> = BTreeSet::new();
        let mut vel_of: HashMap<[i64; D], Vector<D>> = HashMap::new();
        for b in &case.fluid_blocks {
            let mut lo = [0i64; D];
            let mut hi = [0i64; D];
            for a in 0..D {
                lo[a] = (((b.min[a] - tmin[a]) / dp - 0.5 - 1e-9).ceil() as i64).max(0);
                hi[a] = (((b.max[a] - tmin[a]) / dp - 0.5 + 1e-9).floor() as i64).min(cells[a] - 1);
            }
            let v = b
                .velocity
                .as_deref()
                .map(vec_of::<D>)
                .unwrap_or_else(Vector::<D>::zeros);
            for_each_index(&lo, &hi, |k| {
                fluid.insert(*k);
                vel_of.insert(*k, v);
            });
        }
        let mut fluid_height = 0.0f64;
        for k in &fluid {
            let x = centre(k);
            fluid_height = fluid_height.max(x[D - 1] + 0.5 * dp - tmin[D - 1]);
            p.push(Kind::Fluid, x, vel_of[k]);
        }
        // Walls and dummies: the layers outside the inner box, by Chebyshev
        // distance in cells: layer 1 is wall, the rest dummy.
        let layers = case.layers() as i64;
        let mut lo = [0i64; D];
        let mut hi = [0i64; D];
        for a in 0..D {
            lo[a] = -layers;
            hi[a] = cells[a] - 1 + layers;
        }
        if case.tank().open_top {
            hi[D - 1] = cells[D - 1] - 1;
        }
        let depth = |k: &[i64; D]| -> i64 {
            (0..D)
                .map(|a| {
                    if k[a] < 0 {
                        -k[a]
                    } else if k[a] >= cells[a] {
                        k[a] - cells[a] + 1
                    } else {
                        0
                    }
                })
                .max()
                .unwrap_or(0)
        };
        let mut wall_id: HashMap<[i64; D], u32> = HashMap::new();
        let mut dummies: Vec<[i64; D]> = Vec::new();
        for_each_index(&lo, &hi, |k| match depth(k) {
            0 => {}
            1 => {
                wall_id.insert(*k, p.len() as u32);
                p.push(Kind::Wall, centre(k), Vector::<D>::zeros());
            }
            _ => dummies.push(*k),
        });
        for k in dummies {
            let mut w = k;
            for a in 0..D {
                w[a] = w[a].clamp(-1, cells[a]);
            }
            p.push(Kind::Dummy, centre(&k), Vector::<D>::zeros());
            if let Some(&id) = wall_id.get(&w) {
                *p.wall_ref.last_mut().unwrap() = id;
            }
        }
        let margin = layers as f64 * dp + 1e-6 * dp;
        let mut dlo = tmin - Vector::<D>::repeat(margin);
        let mut dhi = tmax + Vector::<D>::repeat(margin);
        for a in 0..D {
            dlo[a] = tmin[a] - margin;
            dhi[a] = tmin[a] + cells[a] as f64 * dp + margin;
        }
        let height = cells[D - 1] as f64 * dp;
        dhi[D - 1] = tmin[D - 1] + height + case.domain.top_margin.unwrap_or(height).max(margin);
        for (k, pr) in case.probes.iter().enumerate() {
            let x = vec_of::<D>(&pr.point);
            if (0..D).any(|a| x[a] < dlo[a] || x[a] > dhi[a]) {
                return Err(CaseError {
                    file: path.to_owned(),
                    field: format!("probes[{k}].point"),
                    message: format!(
                        "{:?} lies outside the domain [{:?}, {:?}]",
                        pr.point,
                        dlo.as_slice(),
                        dhi.as_slice()
                    ),
                });
            }
        }
        Ok(Scene {
            particles: p,
            lo: dlo,
            hi: dhi,
            cells,
            fluid_height,
        })
    }
}

/// Visits every integer index in the box `[lo, hi]` (inclusive), last axis slowest.
fn for_each_index<const D: usize>(lo: &[i64; D], hi: &[i64; D], mut f: impl FnMut(&[i64; D])) {
    if (0..D).any(|a| hi[a] < lo[a]) {
        return;
    }
    let mut k = *lo;
    loop {
        f(&k);
        let mut a = 0;
        loop {
            if a == D {
                return;
            }
            k[a] += 1;
            if k[a] <= hi[a] {
                break;
            }
            k[a] = lo[a];
            a += 1;
        }
    }
}
