//! The surge front of a dam break from a run's frames: the largest x of a
//! fluid particle plus dp/2 (a particle stands for a cell of width dp), as
//! the dam-break validation (tests/dam_break.rs) defines it. Made
//! dimensionless as the experiments are (Koshizuka & Oka 1996, Martin &
//! Moyce 1952): Z = (front - x0) / L, T = t sqrt(2 g / L), with L the
//! column's initial width and x0 its back wall.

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

/// The front of every whole frame of a run; `progress(done, total)` is
/// called after each frame.
pub fn series(
    run_dir: &Path,
    dp: f64,
    mut progress: impl FnMut(usize, usize),
) -> Result<Series, String> {
    let list = frame::list(run_dir)
        .map_err(|e| format!("{}: cannot list frames/: {e}", run_dir.display()))?;
    let mut out = Vec::with_capacity(list.len());
    let mut skipped = Vec::new();
    for (k, (_, p)) in list.iter().enumerate() {
        match frame::read(p) {
            Ok(f) => match front_x(&f, dp) {
                Some(x) => out.push((f.time, x)),
                None => skipped.push((p.clone(), "no fluid particles".into())),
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
    let mut out = Vec::new();
    for (name, file) in REFERENCES {
        let path = reference_dir.join(file);
        let t = crate::table::Table::read(&path)?;
        let (tt, zz) = (t.numbers("T")?, t.numbers("Z")?);
        let mut errs = Vec::new();
        for (&tr, &zr) in tt.iter().zip(zz) {
            if tr <= 0.0 || tr > T_MAX {
                continue;
            }
            let z = crate::accuracy::interp(sim, tr).ok_or_else(|| {
                format!(
                    "no simulated front at T = {tr} (the run's frames span T = {:.3} .. {:.3}): run to T >= {T_MAX}, t >= T_MAX sqrt(L / 2g)",
                    sim.first().map_or(f64::NAN, |p| p.0),
                    sim.last().map_or(f64::NAN, |p| p.0)
                )
            })?;
            errs.push((z - zr).abs() / zr);
        }
        if errs.is_empty() {
            return Err(format!(
                "{}: no point with T in (0, {T_MAX}]",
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
        // A run that stops before T = 2 cannot be compared.
        let short = [(0.0, 1.0), (1.5, 2.5)];
        let m = errors(&short, dir.path()).unwrap_err();
        assert!(m.contains("T = 2"), "{m}");
    }
}
