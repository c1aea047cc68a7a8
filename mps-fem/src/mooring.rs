//! Moorings: linear springs (Hooke) from a fixed anchor to a point of a
//! [`RigidBody`]; their force and moment join the external loads of
//! Eqs. 19-20.

use crate::rigid::RigidBody;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// A linear spring from `anchor` to the body point `attach`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Mooring {
    /// Global, fixed.
    pub anchor: Vector3<f64>,
    /// Body frame, relative to the centre of gravity.
    pub attach: Vector3<f64>,
    /// N/m (2D: N/m per unit thickness).
    pub stiffness: f64,
    /// m.
    pub rest_length: f64,
    /// A cable: no force when shorter than the rest length.
    pub slack: bool,
}

impl Mooring {
    /// Refuses values `force_on` cannot use.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.stiffness.is_finite() && self.stiffness > 0.0) {
            return Err(format!(
                "mooring: stiffness = {}, give a finite stiffness > 0 N/m",
                self.stiffness
            ));
        }
        if !(self.rest_length.is_finite() && self.rest_length >= 0.0) {
            return Err(format!(
                "mooring: rest_length = {}, give a finite length >= 0 m",
                self.rest_length
            ));
        }
        for (name, v) in [("anchor", self.anchor), ("attach", self.attach)] {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(format!("mooring: {name} = {v:?} is not finite"));
            }
        }
        Ok(())
    }

    /// Force on the body and its moment about the centre of gravity, both
    /// global: `F = -k (L - L0) d / L`, `d` from the anchor to the attachment
    /// point, `M = (A attach) x F` (Eq. 20's `r x F`). A zero-length spring
    /// has no direction: zero force (exact when `L0 = 0`, `F = -k d`).
    pub fn force_on(&self, body: &RigidBody) -> (Vector3<f64>, Vector3<f64>) {
        let r = body.orientation.transform_vector(&self.attach);
        let d = body.position + r - self.anchor;
        let len = d.norm();
        let force = if self.rest_length == 0.0 {
            -d * self.stiffness
        } else if len == 0.0 || (self.slack && len <= self.rest_length) {
            Vector3::zeros()
        } else {
            -d * (self.stiffness * (len - self.rest_length) / len)
        };
        (force, r.cross(&force))
    }

    /// `k (L - L0)`: positive in tension; a non-slack spring gives a
    /// negative value when compressed, a slack one 0.
    pub fn tension(&self, body: &RigidBody) -> f64 {
        let d = body.to_global(&self.attach) - self.anchor;
        let t = self.stiffness * (d.norm() - self.rest_length);
        if self.slack {
            t.max(0.0)
        } else {
            t
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;
    use std::f64::consts::PI;

    fn spring(slack: bool, rest_length: f64) -> Mooring {
        Mooring {
            anchor: Vector3::zeros(),
            attach: Vector3::new(0.0, 4.0, 0.0),
            stiffness: 10.0,
            rest_length,
            slack,
        }
    }

    fn body_at_3_0_0() -> RigidBody {
        RigidBody::new(3, 1.0, Matrix3::identity(), Vector3::new(3.0, 0.0, 0.0))
    }

    #[test]
    fn force_and_moment_by_hand() {
        // Attachment at (3, 4, 0): L = 5, L0 = 2, T = 30 along -(3, 4)/5;
        // M = (0, 4, 0) x (-18, -24, 0) = (0, 0, 72).
        let b = body_at_3_0_0();
        for slack in [true, false] {
            let s = spring(slack, 2.0);
            assert!(s.validate().is_ok());
            let (f, m) = s.force_on(&b);
            assert!((f - Vector3::new(-18.0, -24.0, 0.0)).norm() < 1e-13);
            assert!((m - Vector3::new(0.0, 0.0, 72.0)).norm() < 1e-13);
            assert!((s.tension(&b) - 30.0).abs() < 1e-13);
        }
        // Rotated body: the arm is A attach.
        let mut b = body_at_3_0_0();
        b.orientation = RigidBody::from_euler(0.0, 0.0, -std::f64::consts::FRAC_PI_2);
        let s = spring(false, 2.0);
        let (f, m) = s.force_on(&b);
        // A attach = (4, 0, 0): attachment at (7, 0, 0), L = 7, T = 50.
        assert!((f - Vector3::new(-50.0, 0.0, 0.0)).norm() < 1e-12);
        assert!(m.norm() < 1e-12);
        let arm = b.to_global(&s.attach) - b.position;
        assert!((m - arm.cross(&f)).norm() < 1e-12);
    }

    #[test]
    fn slack_cable_carries_no_compression() {
        // L = 5 < L0 = 7: compressed by 2.
        let b = body_at_3_0_0();
        let (f, m) = spring(true, 7.0).force_on(&b);
        assert_eq!((f, m), (Vector3::zeros(), Vector3::zeros()));
        assert_eq!(spring(true, 7.0).tension(&b), 0.0);
        let (f, _) = spring(false, 7.0).force_on(&b);
        assert!((f - Vector3::new(12.0, 16.0, 0.0)).norm() < 1e-13);
        assert!((spring(false, 7.0).tension(&b) + 20.0).abs() < 1e-13);
    }

    #[test]
    fn zero_length_is_finite() {
        let mut b = body_at_3_0_0();
        b.position = Vector3::new(0.0, -4.0, 0.0);
        for (slack, l0) in [(true, 0.0), (false, 0.0), (true, 1.0), (false, 1.0)] {
            let (f, m) = spring(slack, l0).force_on(&b);
            assert_eq!(
                (f, m),
                (Vector3::zeros(), Vector3::zeros()),
                "slack {slack} L0 {l0}"
            );
            assert!(spring(slack, l0).tension(&b).is_finite());
        }
    }

    #[test]
    fn validate_refusals() {
        for k in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let mut s = spring(true, 1.0);
            s.stiffness = k;
            assert!(s.validate().unwrap_err().contains("stiffness"));
        }
        for l in [-1e-9, f64::NAN] {
            assert!(spring(true, l)
                .validate()
                .unwrap_err()
                .contains("rest_length"));
        }
        let mut s = spring(true, 1.0);
        s.anchor.y = f64::INFINITY;
        assert!(s.validate().unwrap_err().contains("anchor"));
    }

    /// A mass hanging on a vertical cable (m = 2 kg, k = 200 N/m, so
    /// w = 10 rad/s), released 2 cm below equilibrium, 200 steps a period,
    /// 20 periods. Returns the period from upward zero crossings of
    /// `y - y_eq` and the final energy over the initial one.
    fn hanging_mass(dim: usize, verlet: bool) -> (f64, f64) {
        let (m, k, g) = (2.0, 200.0, 9.81);
        let up = dim - 1;
        let mut anchor = Vector3::zeros();
        anchor[up] = 10.0;
        let cable = Mooring {
            anchor,
            attach: Vector3::zeros(),
            stiffness: k,
            rest_length: 5.0,
            slack: true,
        };
        let inertia = Matrix3::from_diagonal(&Vector3::new(1.0, 2.0, 3.0));
        let mut b = RigidBody::new(dim, m, inertia, Vector3::zeros());
        let y_eq = 10.0 - 5.0 - m * g / k;
        b.position[up] = y_eq - 0.02;
        assert!(b.validate().is_ok() && cable.validate().is_ok());
        let mut gravity = Vector3::zeros();
        gravity[up] = -m * g;
        let loads = |b: &RigidBody| {
            let (f, mo) = cable.force_on(b);
            (f + gravity, mo)
        };
        let energy = |b: &RigidBody| {
            let y = b.position[up] - y_eq;
            0.5 * m * b.velocity.norm_squared() + 0.5 * k * y * y
        };
        let e0 = energy(&b);
        let period = 2.0 * PI * (m / k).sqrt();
        let dt = period / 200.0;
        let mut crossings = Vec::new();
        let mut last = b.position[up] - y_eq;
        for n in 1..=200 * 20 + 100 {
            if verlet {
                b.step_with(dt, loads);
            } else {
                let (f, mo) = loads(&b);
                b.step(f, mo, dt);
            }
            let y = b.position[up] - y_eq;
            if last < 0.0 && y >= 0.0 {
                crossings.push((n as f64 - y / (y - last)) * dt);
            }
            last = y;
        }
        assert!(crossings.len() >= 11, "{} crossings", crossings.len());
        let measured =
            (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64;
        // The cable stays taut and pulls only along the vertical.
        assert!(b
            .position
            .iter()
            .enumerate()
            .all(|(i, &x)| i == up || x == 0.0));
        assert_eq!(b.omega, Vector3::zeros());
        (measured / period - 1.0, energy(&b) / e0)
    }

    #[test]
    fn hanging_mass_period() {
        let s = 10.0 * 2.0 * PI * (2.0f64 / 200.0).sqrt() / 200.0; // w dt
        for dim in [2, 3] {
            let (err, growth) = hanging_mass(dim, true);
            let (err_explicit, growth_explicit) = hanging_mass(dim, false);
            eprintln!(
                "{dim}D hanging mass: period error {:.4} % (step_with), {:.4} % (step); \
                 energy ratio after 20 periods {growth:.6} (step_with), {growth_explicit:.3} (step)",
                err * 100.0,
                err_explicit * 100.0
            );
            // Issue requirement 0.5 %; velocity Verlet's is -(w dt)^2/24.
            assert!(err.abs() < 5e-3 && err_explicit.abs() < 5e-3);
            assert!((err + s * s / 24.0).abs() < 1e-5, "{err:e}");
            // Verlet's energy error is bounded, O((w dt)^2).
            assert!((growth - 1.0).abs() < s * s, "{growth}");
            // The explicit update's energy grows by (1 + s^2/2) a step (the
            // determinant of its update matrix), give or take an O(s)
            // oscillation of the energy about the invariant quadratic form.
            let predicted = (1.0 + s * s / 2.0).powi(200 * 20 + 100);
            assert!(
                (growth_explicit / predicted - 1.0).abs() < 0.1,
                "{growth_explicit} vs {predicted}"
            );
        }
    }
}
