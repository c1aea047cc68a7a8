//! The surge front of a dam break from a run's frames: the largest x of a
//! fluid particle plus dp/2 (a particle stands for a cell of width dp), as
//! the dam-break validation (tests/dam_break.rs) defines it. Made
//! dimensionless as the experiments are (Koshizuka & Oka 1996, Martin &
//! Moyce 1952): Z = (front - x0) / L, T = t sqrt(2 g / L), with L the
//! column's initial width and x0 its back wall.
//!
//! A second definition, [`Definition::Gauge`], measures the front as
//! DualSPHysics' surface-water-level gauge does in its 2D dam-break
//! validation case (`CaseDambreakVal2D`, the `Swl_z003` gauge 0.03 m above
//! the floor of the 1 m column): along a horizontal line at a given height,
//! the first point, walking from the back wall in steps of dp/2, where the
//! kernel-interpolated fluid fill falls below 0.4 (2D) or 0.5 (3D). It
//! compares mps-fem's front with DualSPHysics' like for like (issue 8);
//! the leading particle stays the definition of the validation test.

use crate::case::Case;
use crate::frame::{self, Frame};
use std::path::{Path, PathBuf};

/// The front (m) of one frame; None without fluid particles.
pub fn front_x(f: &Frame, dp: f64) -> Option<f64> {
    (0..f.kind.len())
        .filter(|&i| f.kind[i] == 0)
        .map(|i| f.pos[i][0])
        .reduce(f64::max)
        .map(|x| x + 0.5 * dp)
}

/// How the front of a frame is found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Definition {
    /// The leading fluid particle plus dp/2 ([`front_x`]).
    Leading,
    /// The surface-water-level gauge ([`gauge_front_x`]).
    Gauge(Gauge),
}

/// A horizontal gauge line for [`gauge_front_x`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gauge {
    /// Where the walk starts (m): the column's back wall.
    pub start: f64,
    /// The line's height (m, the last axis), the floor plus the gauge's
    /// height above it.
    pub level: f64,
    /// 3D: the line's y (m), the tank's mid-width; unused in 2D.
    pub mid: f64,
}

impl Gauge {
    /// The line `height` above `tank`'s floor (3D: at its mid-width),
    /// walked from `start`.
    pub fn in_tank(tank: &crate::case::Tank, start: f64, height: f64) -> Gauge {
        let v = tank.min.len() - 1;
        Gauge {
            start,
            level: tank.min[v] + height,
            mid: if v == 2 {
                0.5 * (tank.min[1] + tank.max[1])
            } else {
                0.0
            },
        }
    }
}

/// DualSPHysics' default fill limits of the gauge (`JDsGaugeSystem`:
/// `massfluid * (simulate2d ? 0.4 : 0.5)`).
pub fn gauge_limit(dim: usize) -> f64 {
    if dim == 2 {
        0.4
    } else {
        0.5
    }
}

/// Wendland's C2 kernel with support 2h, normalised in `dim` dimensions
/// (the kernel of DualSPHysics' gauges).
fn wendland(r: f64, h: f64, dim: usize) -> f64 {
    let q = r / h;
    if q >= 2.0 {
        return 0.0;
    }
    let a = if dim == 2 {
        7.0 / (4.0 * std::f64::consts::PI * h * h)
    } else {
        21.0 / (16.0 * std::f64::consts::PI * h * h * h)
    };
    let w = 1.0 - 0.5 * q;
    a * w * w * w * w * (2.0 * q + 1.0)
}

/// The front (m) of one frame by the surface-water-level gauge `g`: the
/// fill at a point is sum_j W(|x - x_j|, h) dp^D over the fluid particles
/// (a particle's volume is dp^D; Wendland's kernel with h = sqrt(D) dp,
/// DualSPHysics' `coefh = 1`); walking along the line from `g.start` in
/// steps of dp/2, the front is where the fill first drops below
/// [`gauge_limit`] after exceeding it, interpolated linearly between the
/// two points. None if the fill never exceeds the limit on the line.
pub fn gauge_front_x(f: &Frame, dp: f64, g: &Gauge) -> Option<f64> {
    let dim = f.dim;
    let v = dim - 1;
    let h = (dim as f64).sqrt() * dp;
    let reach = 2.0 * h;
    // The fluid particles within the kernel's reach of the line, by x.
    let mut band: Vec<[f64; 3]> = (0..f.kind.len())
        .filter(|&i| f.kind[i] == 0)
        .map(|i| f.pos[i])
        .filter(|p| (p[v] - g.level).abs() < reach && (dim == 2 || (p[1] - g.mid).abs() < reach))
        .collect();
    band.sort_by(|a, b| a[0].total_cmp(&b[0]));
    let end = band.last()?[0] + reach;
    let volume = dp.powi(dim as i32);
    let limit = gauge_limit(dim);
    let step = 0.5 * dp;
    // 2D: (x, level); 3D: (x, mid, level).
    let mut point = [g.start, g.mid, g.level];
    point[v] = g.level;
    let mut lo = 0;
    let mut prev: Option<(f64, f64)> = None;
    let mut k = 0usize;
    loop {
        let x = g.start + k as f64 * step;
        if x > end {
            return None;
        }
        point[0] = x;
        while lo < band.len() && band[lo][0] < x - reach {
            lo += 1;
        }
        let fill: f64 = band[lo..]
            .iter()
            .take_while(|p| p[0] <= x + reach)
            .map(|p| {
                let r2: f64 = (0..dim).map(|a| (p[a] - point[a]).powi(2)).sum();
                wendland(r2.sqrt(), h, dim) * volume
            })
            .sum();
        match prev {
            Some((xp, fp)) if fill < limit => {
                return Some(xp + (limit - fp) / (fill - fp) * (x - xp));
            }
            _ if fill > limit => prev = Some((x, fill)),
            _ => {}
        }
        k += 1;
    }
}

/// What the front is made dimensionless with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scale {
    /// The particle spacing (m).
    pub dp: f64,
    /// The column's back wall x0 (m).
    pub origin: f64,
    /// The column's initial width L (m).
    pub width: f64,
    /// |g| (m/s^2).
    pub gravity: f64,
}

impl Scale {
    /// From a case: dp, the x extent of its fluid blocks (x0 = the smallest
    /// min, L = the largest max - x0) and |g|.
    pub fn from_case(case: &Case) -> Result<Scale, String> {
        if case.fluid_blocks.is_empty() {
            return Err("the case has no fluid blocks: no surge front".into());
        }
        let origin = case
            .fluid_blocks
            .iter()
            .map(|b| b.min[0])
            .fold(f64::MAX, f64::min);
        let end = case
            .fluid_blocks
            .iter()
            .map(|b| b.max[0])
            .fold(f64::MIN, f64::max);
        let gravity = case.gravity().iter().map(|g| g * g).sum::<f64>().sqrt();
        Ok(Scale {
            dp: case.dp(),
            origin,
            width: end - origin,
            gravity,
        })
    }

    /// (T, Z) of a dimensional (t, front).
    pub fn dimensionless(&self, t: f64, x: f64) -> (f64, f64) {
        (
            t * (2.0 * self.gravity / self.width).sqrt(),
            (x - self.origin) / self.width,
        )
    }
}

/// The front of a run's frames.
#[derive(Clone, Debug, Default)]
pub struct Series {
    /// (t, front) per whole frame, in order.
    pub points: Vec<(f64, f64)>,
    /// Frames that could not be read (or hold no fluid), with why.
    pub skipped: Vec<(PathBuf, String)>,
}

/// The front of every whole frame of a run by the leading particle;
/// `progress(done, total)` is called after each frame.
pub fn series(
    run_dir: &Path,
    dp: f64,
    progress: impl FnMut(usize, usize),
) -> Result<Series, String> {
    series_by(run_dir, dp, Definition::Leading, progress)
}

/// [`series`] by the front definition `def`.
pub fn series_by(
    run_dir: &Path,
    dp: f64,
    def: Definition,
    mut progress: impl FnMut(usize, usize),
) -> Result<Series, String> {
    let list = frame::list(run_dir)
        .map_err(|e| format!("{}: cannot list frames/: {e}", run_dir.display()))?;
    let mut out = Vec::with_capacity(list.len());
    let mut skipped = Vec::new();
    for (k, (_, p)) in list.iter().enumerate() {
        match frame::read(p) {
            Ok(f) => match def {
                Definition::Leading => match front_x(&f, dp) {
                    Some(x) => out.push((f.time, x)),
                    None => skipped.push((p.clone(), "no fluid particles".into())),
                },
                Definition::Gauge(g) => match gauge_front_x(&f, dp, &g) {
                    Some(x) => out.push((f.time, x)),
                    None => skipped.push((
                        p.clone(),
                        format!("no fluid on the gauge line at height {} m", g.level),
                    )),
                },
            },
            Err(e) => skipped.push((p.clone(), e.to_string())),
        }
        progress(k + 1, list.len());
    }
    Ok(Series {
        points: out,
        skipped,
    })
}

/// (T, Z) of every whole frame of a run (frames that cannot be read are
/// left out, as in [`series`]).
pub fn dimensionless_series(run_dir: &Path, scale: &Scale) -> Result<Vec<(f64, f64)>, String> {
    let s = series(run_dir, scale.dp, |_, _| {})?;
    Ok(s.points
        .iter()
        .map(|&(t, x)| scale.dimensionless(t, x))
        .collect())
}

/// The experiment's surge front (Koshizuka & Oka 1996, L = 0.146 m) in
/// two digitizations in the shared reference folder: (name, file, the
/// column of T).
pub const REFERENCES: [(&str, &str); 2] = [
    ("pysph", "koshizuka_oka1996_front_pysph.csv"),
    ("dualsphysics", "koshizuka_oka1996_front_dualsphysics.csv"),
];

/// The span the front is compared over: T in (0, T_MAX] (the
/// experiment's gate has lifted; later the surge reaches the far wall).
pub const T_MAX: f64 = 2.5;

/// A front's error against one digitization.
#[derive(Clone, Debug, PartialEq)]
pub struct FrontError {
    /// The digitization's name ([`REFERENCES`]).
    pub reference: &'static str,
    /// The largest and the mean relative error |Z - Z_ref| / Z_ref.
    pub worst: f64,
    pub mean: f64,
    /// Reference points compared.
    pub points: usize,
}

/// The relative error of a simulated front `sim` ((T, Z), T increasing)
/// against each digitization in `reference_dir`, at its points with T in
/// (0, [`T_MAX`]], the simulated Z interpolated linearly.
pub fn errors(sim: &[(f64, f64)], reference_dir: &Path) -> Result<Vec<FrontError>, String> {
    errors_within(sim, reference_dir, T_MAX)
}

/// [`errors`] at the points with T in (0, `t_max`] (`f64::INFINITY`: all
/// of them, as DualSPHysics' validation script compares its file's 15).
pub fn errors_within(
    sim: &[(f64, f64)],
    reference_dir: &Path,
    t_max: f64,
) -> Result<Vec<FrontError>, String> {
    let mut out = Vec::new();
    for (name, file) in REFERENCES {
        let path = reference_dir.join(file);
        let t = crate::table::Table::read(&path)?;
        let (tt, zz) = (t.numbers("T")?, t.numbers("Z")?);
        let mut errs = Vec::new();
        for (&tr, &zr) in tt.iter().zip(zz) {
            if tr <= 0.0 || tr > t_max {
                continue;
            }
            let z = crate::accuracy::interp(sim, tr).ok_or_else(|| {
                format!(
                    "no simulated front at T = {tr} (the run's frames span T = {:.3} .. {:.3}): run to T >= {tr}, t >= T sqrt(L / 2g)",
                    sim.first().map_or(f64::NAN, |p| p.0),
                    sim.last().map_or(f64::NAN, |p| p.0)
                )
            })?;
            errs.push((z - zr).abs() / zr);
        }
        if errs.is_empty() {
            return Err(format!(
                "{}: no point with T in (0, {t_max}]",
                path.display()
            ));
        }
        out.push(FrontError {
            reference: name,
            worst: errs.iter().cloned().fold(0.0, f64::max),
            mean: errs.iter().sum::<f64>() / errs.len() as f64,
            points: errs.len(),
        });
    }
    Ok(out)
}

/// The front as CSV: `t,front_m,T,Z`.
pub fn csv(points: &[(f64, f64)], scale: &Scale) -> String {
    let mut s = String::from("t,front_m,T,Z\n");
    for &(t, x) in points {
        let (tt, z) = scale.dimensionless(t, x);
        s.push_str(&format!("{t:.9e},{x:.9e},{tt:.9e},{z:.9e}\n"));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn front_is_the_largest_fluid_x_plus_half_a_spacing() {
        let f = Frame {
            dim: 2,
            step: 0,
            time: 0.0,
            id: vec![0, 1, 2],
            kind: vec![0, 1, 0],
            free_surface: vec![0; 3],
            pos: vec![[0.1, 0.0, 0.0], [0.9, 0.0, 0.0], [0.3, 0.0, 0.0]],
            vel: vec![[0.0; 3]; 3],
            pressure: vec![0.0; 3],
        };
        assert_eq!(front_x(&f, 0.02), Some(0.31));
        let s = Scale {
            dp: 0.02,
            origin: 0.0,
            width: 0.146,
            gravity: 9.81,
        };
        let (t, z) = s.dimensionless(0.1, 0.292);
        assert!((t - 0.1 * (2.0 * 9.81 / 0.146f64).sqrt()).abs() < 1e-12);
        assert!((z - 2.0).abs() < 1e-12);
        assert!(csv(&[(0.0, 0.146)], &s).starts_with("t,front_m,T,Z\n0.0"));
    }

    /// A frame of fluid particles on a lattice of spacing dp filling
    /// [0, width] x [0, depth] (2D), plus `extra` fluid particles.
    fn block(dp: f64, width: f64, depth: f64, extra: &[[f64; 3]]) -> Frame {
        let (nx, ny) = ((width / dp).round() as usize, (depth / dp).round() as usize);
        let mut pos: Vec<[f64; 3]> = (0..nx * ny)
            .map(|k| {
                [
                    (k % nx) as f64 * dp + 0.5 * dp,
                    (k / nx) as f64 * dp + 0.5 * dp,
                    0.0,
                ]
            })
            .collect();
        pos.extend_from_slice(extra);
        let n = pos.len();
        Frame {
            dim: 2,
            step: 0,
            time: 0.0,
            id: (0..n as u32).collect(),
            kind: vec![0; n],
            free_surface: vec![0; n],
            pos,
            vel: vec![[0.0; 3]; n],
            pressure: vec![0.0; n],
        }
    }

    #[test]
    fn the_gauge_front_sits_at_the_fluid_edge_and_ignores_a_droplet_ahead() {
        let dp = 0.01;
        let g = Gauge {
            start: 0.0,
            level: 0.03,
            mid: 0.0,
        };
        // The block's edge is at x = 1 (the last particles at 1 - dp/2):
        // the fill there is about half of the interior's, so the 0.4
        // limit lies within a fraction of dp of it.
        let f = block(dp, 1.0, 0.1, &[]);
        let x = gauge_front_x(&f, dp, &g).unwrap();
        assert!((x - 1.0).abs() < 0.5 * dp, "gauge front {x}");
        // The interior's fill is 1 (the Shepard sum of a full lattice).
        let h = 2f64.sqrt() * dp;
        let fill: f64 = f
            .pos
            .iter()
            .map(|p| {
                wendland(((p[0] - 0.5).powi(2) + (p[1] - 0.05).powi(2)).sqrt(), h, 2) * dp * dp
            })
            .sum();
        assert!((fill - 1.0).abs() < 0.01, "interior fill {fill}");
        // A droplet 0.5 m ahead moves the leading particle, not the gauge.
        let d = block(dp, 1.0, 0.1, &[[1.5, 0.03, 0.0]]);
        assert_eq!(front_x(&d, dp), Some(1.5 + 0.5 * dp));
        assert_eq!(gauge_front_x(&d, dp, &g), Some(x));
        // A layer thinner than the gauge's height is not seen at its level
        // far from it; one above the line's reach gives no front at all.
        let thin = block(dp, 1.0, 0.01, &[]);
        assert_eq!(gauge_front_x(&thin, dp, &Gauge { level: 0.1, ..g }), None);
        assert_eq!(gauge_limit(2), 0.4);
        assert_eq!(gauge_limit(3), 0.5);
    }

    #[test]
    fn front_errors_against_a_synthetic_reference() {
        let dir = tempfile::tempdir().unwrap();
        // Both digitizations: Z = 1 + T at T = 0, 1, 2, 3 (T = 0 and 3 are
        // outside (0, 2.5] and must not count).
        for (_, file) in REFERENCES {
            std::fs::write(dir.path().join(file), "# test\nT,Z\n0,1\n1,2\n2,3\n3,4\n").unwrap();
        }
        // The simulated front 10 % ahead at T = 1, exact at T = 2.
        let sim = [(0.0, 1.0), (1.0, 2.2), (2.0, 3.0), (2.6, 3.6)];
        let e = errors(&sim, dir.path()).unwrap();
        assert_eq!(e.len(), 2);
        assert_eq!(e[0].points, 2);
        assert!((e[0].worst - 0.1).abs() < 1e-12, "{e:?}");
        assert!((e[0].mean - 0.05).abs() < 1e-12, "{e:?}");
        // Within T = 2.6 the same two points (T = 3 lies beyond).
        let all = errors_within(&sim, dir.path(), 2.6).unwrap();
        assert_eq!(all[0].points, 2);
        // All points (T = 3 too, 10 % ahead there).
        let long = [(0.0, 1.0), (1.0, 2.2), (2.0, 3.0), (3.0, 4.4)];
        let all = errors_within(&long, dir.path(), f64::INFINITY).unwrap();
        assert_eq!(all[0].points, 3);
        assert!((all[0].worst - 0.1).abs() < 1e-12, "{all:?}");
        assert!((all[0].mean - 0.2 / 3.0).abs() < 1e-12, "{all:?}");
        // A run that stops before T = 2 cannot be compared.
        let short = [(0.0, 1.0), (1.5, 2.5)];
        let m = errors(&short, dir.path()).unwrap_err();
        assert!(m.contains("T = 2"), "{m}");
    }
}
