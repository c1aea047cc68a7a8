//! Wave damping zones (the paper's "water damping district to avoid the
//! reflected wave at the end of the tank", Section 3.3): boxes in which the
//! fluid particles' velocities are relaxed towards zero after the
//! pressure-gradient correction of each fluid step.
//!
//! In a zone the relaxation rate rises quadratically from 0 at its inner
//! face (the face towards the rest of the tank, `inner`) to `strength` at
//! the opposite face: with s in [0, 1] the distance from the inner face
//! over the zone's depth, c(s) = strength s^2 (1/s), and each step
//! u <- u exp(-c(s) dt). The exact exponential keeps the factor in (0, 1]
//! for any dt, so a zone never reverses a velocity, and its effect per
//! second of simulated time does not depend on the step. Outside every
//! zone nothing changes; where zones overlap their rates add.

use crate::vector::Vector;
use serde::{Deserialize, Serialize};

/// The face of a zone across which waves enter it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum InnerFace {
    #[serde(rename = "min-x")]
    MinX,
    #[serde(rename = "max-x")]
    MaxX,
    #[serde(rename = "min-y")]
    MinY,
    #[serde(rename = "max-y")]
    MaxY,
    #[serde(rename = "min-z")]
    MinZ,
    #[serde(rename = "max-z")]
    MaxZ,
}

impl InnerFace {
    /// (axis, is the low face).
    pub fn axis(self) -> (usize, bool) {
        match self {
            InnerFace::MinX => (0, true),
            InnerFace::MaxX => (0, false),
            InnerFace::MinY => (1, true),
            InnerFace::MaxY => (1, false),
            InnerFace::MinZ => (2, true),
            InnerFace::MaxZ => (2, false),
        }
    }
}

fn default_inner() -> InnerFace {
    InnerFace::MinX
}

/// `[[damping_zones]]` as written in a case.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DampingZoneSpec {
    /// The zone's box (m).
    pub min: Vec<f64>,
    pub max: Vec<f64>,
    /// Relaxation rate at the zone's far face (1/s).
    pub strength: f64,
    /// The face the rate rises from (default "min-x": a zone at the
    /// tank's far right end).
    #[serde(default = "default_inner")]
    pub inner: InnerFace,
}

/// A zone ready for the fluid step.
#[derive(Clone, Debug, PartialEq)]
pub struct DampingZone<const D: usize> {
    pub min: Vector<D>,
    pub max: Vector<D>,
    pub strength: f64,
    /// Axis of the ramp and whether it rises from the low face.
    pub axis: usize,
    pub from_low: bool,
}

impl<const D: usize> DampingZone<D> {
    pub fn of(spec: &DampingZoneSpec) -> Self {
        let (axis, from_low) = spec.inner.axis();
        DampingZone {
            min: Vector::<D>::from_fn(|a, _| spec.min[a]),
            max: Vector::<D>::from_fn(|a, _| spec.max[a]),
            strength: spec.strength,
            axis,
            from_low,
        }
    }

    /// The relaxation rate (1/s) at `x`: 0 outside the zone.
    pub fn rate(&self, x: &Vector<D>) -> f64 {
        if (0..D).any(|a| x[a] < self.min[a] || x[a] > self.max[a]) {
            return 0.0;
        }
        let a = self.axis;
        let depth = self.max[a] - self.min[a];
        let s = if self.from_low {
            (x[a] - self.min[a]) / depth
        } else {
            (self.max[a] - x[a]) / depth
        };
        self.strength * s * s
    }
}

/// The zones of a validated case.
pub fn zones_of<const D: usize>(specs: &[DampingZoneSpec]) -> Vec<DampingZone<D>> {
    specs.iter().map(DampingZone::of).collect()
}

/// The factor exp(-sum of rates dt) a velocity at `x` is multiplied by;
/// exactly 1 outside every zone.
pub fn factor<const D: usize>(zones: &[DampingZone<D>], x: &Vector<D>, dt: f64) -> f64 {
    let c: f64 = zones.iter().map(|z| z.rate(x)).sum();
    if c > 0.0 {
        (-c * dt).exp()
    } else {
        1.0
    }
}

/// Checks the zones of a case of dimension `d` with the given tank; the
/// error is (field, message) for [`crate::case::CaseError`].
pub fn validate(
    zones: &[DampingZoneSpec],
    d: usize,
    tank: Option<(&[f64], &[f64])>,
) -> Result<(), (String, String)> {
    for (k, z) in zones.iter().enumerate() {
        let f = |name: &str| format!("damping_zones[{k}].{name}");
        for (name, v) in [("min", &z.min), ("max", &z.max)] {
            if v.len() != d {
                return Err((
                    f(name),
                    format!("must have {d} components for a {d}D case (got {})", v.len()),
                ));
            }
            if v.iter().any(|x| !x.is_finite()) {
                return Err((f(name), "components must be finite numbers".into()));
            }
        }
        for a in 0..d {
            if z.max[a] <= z.min[a] {
                return Err((
                    f("max"),
                    format!(
                        "must exceed `min` along axis {a} (got min {}, max {}): give the zone's \
                         box with min < max",
                        z.min[a], z.max[a]
                    ),
                ));
            }
        }
        if !(z.strength.is_finite() && z.strength > 0.0) {
            return Err((
                f("strength"),
                format!(
                    "must be a positive relaxation rate in 1/s (got {}); e.g. 10 / (the wave \
                     period), or leave the zone out",
                    z.strength
                ),
            ));
        }
        let (axis, _) = z.inner.axis();
        if axis >= d {
            return Err((
                f("inner"),
                format!(
                    "a {d}D case has no axis {}: use \"min-x\", \"max-x\", \"min-y\" or \"max-y\"{}",
                    ["x", "y", "z"][axis],
                    if d == 3 { ", \"min-z\", \"max-z\"" } else { "" }
                ),
            ));
        }
        let Some((lo, hi)) = tank else {
            return Err((
                format!("damping_zones[{k}]"),
                "a damping zone acts on fluid: add [[fluid_blocks]] and a [tank], or remove it"
                    .into(),
            ));
        };
        if (0..d).any(|a| z.max[a] <= lo[a] || z.min[a] >= hi[a]) {
            return Err((
                f("min"),
                format!(
                    "the zone [{:?}, {:?}] does not overlap the tank [{lo:?}, {hi:?}]: move it \
                     inside the tank",
                    z.min, z.max
                ),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn zone() -> DampingZoneSpec {
        DampingZoneSpec {
            min: vec![1.0, 0.0],
            max: vec![2.0, 1.0],
            strength: 40.0,
            inner: InnerFace::MinX,
        }
    }

    #[test]
    fn the_rate_rises_quadratically_from_the_inner_face() {
        let z = DampingZone::<2>::of(&zone());
        assert_eq!(z.rate(&Vector::<2>::new(1.0, 0.5)), 0.0);
        assert!((z.rate(&Vector::<2>::new(1.5, 0.5)) - 10.0).abs() < 1e-12);
        assert!((z.rate(&Vector::<2>::new(2.0, 0.5)) - 40.0).abs() < 1e-12);
        assert_eq!(z.rate(&Vector::<2>::new(0.99, 0.5)), 0.0);
        assert_eq!(z.rate(&Vector::<2>::new(1.5, 1.01)), 0.0);
        let mut s = zone();
        s.inner = InnerFace::MaxX;
        let z = DampingZone::<2>::of(&s);
        assert!((z.rate(&Vector::<2>::new(1.25, 0.5)) - 40.0 * 0.5625).abs() < 1e-12);
    }

    #[test]
    fn the_factor_is_one_outside_and_exponential_inside() {
        let zs = zones_of::<2>(&[zone()]);
        assert_eq!(factor(&zs, &Vector::<2>::new(0.5, 0.5), 1e-3), 1.0);
        let f = factor(&zs, &Vector::<2>::new(2.0, 0.5), 1e-3);
        assert!((f - (-0.04f64).exp()).abs() < 1e-15);
        // Any dt keeps the factor in (0, 1].
        let f = factor(&zs, &Vector::<2>::new(2.0, 0.5), 10.0);
        assert!(f > 0.0 && f < 1e-100);
    }

    #[test]
    fn bad_zones_are_refused_naming_the_field() {
        let tank = Some((&[0.0, 0.0][..], &[2.0, 1.0][..]));
        assert!(validate(&[zone()], 2, tank).is_ok());
        let mut z = zone();
        z.strength = -1.0;
        let (field, msg) = validate(&[z], 2, tank).unwrap_err();
        assert_eq!(field, "damping_zones[0].strength");
        assert!(msg.contains("positive"), "{msg}");
        let mut z = zone();
        z.max[0] = 0.5;
        assert_eq!(
            validate(&[z], 2, tank).unwrap_err().0,
            "damping_zones[0].max"
        );
        let mut z = zone();
        z.min = vec![1.0];
        assert_eq!(
            validate(&[z], 2, tank).unwrap_err().0,
            "damping_zones[0].min"
        );
        let mut z = zone();
        z.inner = InnerFace::MinZ;
        assert_eq!(
            validate(&[z], 2, tank).unwrap_err().0,
            "damping_zones[0].inner"
        );
        let mut z = zone();
        z.min = vec![3.0, 0.0];
        z.max = vec![4.0, 1.0];
        assert!(validate(&[z], 2, tank).unwrap_err().1.contains("overlap"));
        assert_eq!(
            validate(&[zone()], 2, None).unwrap_err().0,
            "damping_zones[0]"
        );
    }
}
