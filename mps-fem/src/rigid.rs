//! Rigid-body motion of a floating structure (Section 2.2, Eqs. 16-20).
//!
//! A point fixed in the body at `r` (body axes, relative to the centre of
//! gravity) is at `X = X_c + A r` (Eq. 16), `A` the body -> global rotation.
//! One type serves 2D and 3D: in 2D the motion is in the x-y plane and the
//! rotation about z only, so `A` is Eq. 17.
//!
//! Euler angles `[alpha, beta, theta]` (roll about x, pitch about y, yaw
//! about z): `A = Rz(theta) Ry(beta) Rx(alpha)`. Eq. 18 *as printed* is the
//! transpose of this `A` (it maps global to body axes; with `alpha = beta =
//! 0` it is the transpose of Eq. 17); this module follows Eq. 17, and a test
//! checks the printed Eq. 18 against `rotation().transpose()`.
//!
//! The caller sums the external loads of Eqs. 19-20 (gravity, fluid
//! pressure, moorings) in global axes, the moment about the centre of
//! gravity. [`RigidBody::step`] and [`RigidBody::step_with`] are a
//! kick-drift-kick splitting: half a kick of the velocities by the loads,
//! the free motion over the step, half a kick. Translation and the 2D
//! rotation are then exact for constant loads. The free 3D rotation
//! (Euler's equations `I w' + w x (I w) = 0` in body axes) is the implicit
//! midpoint rule on the body angular momentum `pi`, which is a Cayley
//! rotation `pi' = C^T pi`; turning the body by the same `C` keeps the
//! global angular momentum `A pi` exact to round-off, and the midpoint rule
//! keeps the energy (a quadratic invariant) to the Newton tolerance.

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Newton iterations of the implicit midpoint rule (it converges
/// quadratically; a handful suffice when `|w| dt < 1`).
const MAX_NEWTON: usize = 30;

/// Constant-velocity motion (a wedge or panel driven into the water): the
/// body moves with it whatever the loads.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Prescribed {
    /// Velocity of the centre of gravity, global.
    pub velocity: Vector3<f64>,
    /// Angular velocity, global axes.
    pub omega: Vector3<f64>,
}

/// A rigid body (Eqs. 16-20). In 2D only `inertia[(2, 2)]` is used, z,
/// rx and ry are fixed whatever `fixed` says, and the z components of the
/// vectors (x and y of `omega`) must stay 0.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RigidBody {
    /// 2 or 3.
    pub dim: usize,
    /// kg (2D: per unit thickness).
    pub mass: f64,
    /// Body axes, about the centre of gravity.
    pub inertia: Matrix3<f64>,
    /// Centre of gravity, global (`X_c` of Eq. 16).
    pub position: Vector3<f64>,
    /// Velocity of the centre of gravity, global.
    pub velocity: Vector3<f64>,
    /// Body -> global (`A` of Eq. 16).
    pub orientation: UnitQuaternion<f64>,
    /// Angular velocity, global axes.
    pub omega: Vector3<f64>,
    /// x, y, z, rx, ry, rz in global axes; a fixed DOF keeps its velocity.
    pub fixed: [bool; 6],
    /// Constant-velocity motion that overrides the loads.
    pub prescribed: Option<Prescribed>,
    /// Mean acceleration of the last step, global.
    pub acceleration: Vector3<f64>,
    /// Mean angular acceleration of the last step, global axes.
    pub angular_acceleration: Vector3<f64>,
}

impl RigidBody {
    /// A body at rest at `position`, axes aligned with the global ones,
    /// nothing fixed. Call [`RigidBody::validate`] before stepping.
    pub fn new(dim: usize, mass: f64, inertia: Matrix3<f64>, position: Vector3<f64>) -> Self {
        RigidBody {
            dim,
            mass,
            inertia,
            position,
            velocity: Vector3::zeros(),
            orientation: UnitQuaternion::identity(),
            omega: Vector3::zeros(),
            fixed: [false; 6],
            prescribed: None,
            acceleration: Vector3::zeros(),
            angular_acceleration: Vector3::zeros(),
        }
    }

    /// Refuses values that `step` cannot integrate.
    pub fn validate(&self) -> Result<(), String> {
        if self.dim != 2 && self.dim != 3 {
            return Err(format!("rigid body: dim = {}, give 2 or 3", self.dim));
        }
        if !(self.mass.is_finite() && self.mass > 0.0) {
            return Err(format!(
                "rigid body: mass = {}, give a finite mass > 0 kg",
                self.mass
            ));
        }
        if self.inertia.iter().any(|x| !x.is_finite()) {
            return Err("rigid body: inertia has a non-finite entry, give finite values".into());
        }
        if self.dim == 2 {
            let izz = self.inertia[(2, 2)];
            if izz <= 0.0 {
                return Err(format!(
                    "rigid body (2D): inertia izz = {izz}, give the moment of inertia about z \
                     through the centre of gravity, > 0"
                ));
            }
        } else {
            let scale = self.inertia.amax();
            for i in 0..3 {
                for j in i + 1..3 {
                    let (a, b) = (self.inertia[(i, j)], self.inertia[(j, i)]);
                    if (a - b).abs() > 1e-12 * scale {
                        return Err(format!(
                            "rigid body: inertia is not symmetric: I[{i}][{j}] = {a} but \
                             I[{j}][{i}] = {b}, give a symmetric tensor"
                        ));
                    }
                }
            }
            if self.inertia.cholesky().is_none() {
                let ev = self.inertia.symmetric_eigenvalues();
                return Err(format!(
                    "rigid body: inertia is not positive definite (eigenvalues {:.6e}, {:.6e}, \
                     {:.6e}), give the tensor about the centre of gravity with all principal \
                     moments > 0",
                    ev[0], ev[1], ev[2]
                ));
            }
        }
        let vectors = [
            ("position", self.position),
            ("velocity", self.velocity),
            ("omega", self.omega),
            ("acceleration", self.acceleration),
            ("angular_acceleration", self.angular_acceleration),
        ];
        for (name, v) in vectors {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(format!("rigid body: {name} = {v:?} is not finite"));
            }
        }
        let q = self.orientation.quaternion();
        if q.coords.iter().any(|x| !x.is_finite()) || (q.norm() - 1.0).abs() > 1e-9 {
            return Err(format!(
                "rigid body: orientation {:?} is not a unit quaternion, normalise it",
                q.coords
            ));
        }
        if let Some(p) = &self.prescribed {
            if p.velocity
                .iter()
                .chain(p.omega.iter())
                .any(|x| !x.is_finite())
            {
                return Err("rigid body: prescribed velocity or omega is not finite".into());
            }
        }
        if self.dim == 2 {
            let mut out = vec![
                ("position z", self.position.z),
                ("velocity z", self.velocity.z),
                ("omega x", self.omega.x),
                ("omega y", self.omega.y),
                ("orientation (rotation about x or y)", q.i.hypot(q.j)),
            ];
            if let Some(p) = &self.prescribed {
                out.push(("prescribed velocity z", p.velocity.z));
                out.push(("prescribed omega x", p.omega.x));
                out.push(("prescribed omega y", p.omega.y));
            }
            for (name, v) in out {
                if v != 0.0 {
                    return Err(format!(
                        "rigid body (2D): {name} = {v}, the motion is in the x-y plane: set it to 0"
                    ));
                }
            }
        }
        Ok(())
    }

    /// Body -> global rotation, the `A` of Eqs. 16-17.
    pub fn rotation(&self) -> Matrix3<f64> {
        self.orientation.to_rotation_matrix().into_inner()
    }

    /// Global position of a body point `r_body` (relative to the centre of
    /// gravity): `X_c + A r` (Eq. 16).
    pub fn to_global(&self, r_body: &Vector3<f64>) -> Vector3<f64> {
        self.position + self.orientation.transform_vector(r_body)
    }

    /// Global velocity of a body point: `v + omega x A r`.
    pub fn velocity_at(&self, r_body: &Vector3<f64>) -> Vector3<f64> {
        self.velocity + self.omega.cross(&self.orientation.transform_vector(r_body))
    }

    /// `[alpha, beta, theta]` with `A = Rz(theta) Ry(beta) Rx(alpha)`,
    /// `|beta| <= pi/2`. At `|beta| = pi/2` only a combination of alpha and
    /// theta is defined: theta is then 0.
    pub fn euler_angles(&self) -> [f64; 3] {
        let a = self.rotation();
        let cb = a[(0, 0)].hypot(a[(1, 0)]);
        let beta = (-a[(2, 0)]).atan2(cb);
        if cb > 1e-12 {
            let alpha = a[(2, 1)].atan2(a[(2, 2)]);
            let theta = a[(1, 0)].atan2(a[(0, 0)]);
            [alpha, beta, theta]
        } else {
            // A = Ry(+-pi/2) Rx(alpha): A01 = +-sin(alpha), A11 = cos(alpha).
            let alpha = (-a[(2, 0)] * a[(0, 1)]).atan2(a[(1, 1)]);
            [alpha, beta, 0.0]
        }
    }

    /// The orientation `Rz(theta) Ry(beta) Rx(alpha)` (Eqs. 17-18; see the
    /// module doc for Eq. 18's transposition).
    pub fn from_euler(alpha: f64, beta: f64, theta: f64) -> UnitQuaternion<f64> {
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), beta)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), alpha)
    }

    /// Inertia about the centre of gravity in global axes, `A I A^T`; in 2D
    /// only the `[2][2]` entry (izz), the rest 0.
    pub fn inertia_global(&self) -> Matrix3<f64> {
        if self.dim == 2 {
            let mut m = Matrix3::zeros();
            m[(2, 2)] = self.inertia[(2, 2)];
            m
        } else {
            let a = self.rotation();
            a * self.inertia * a.transpose()
        }
    }

    /// `m v.v / 2 + w.(I w) / 2`.
    pub fn kinetic_energy(&self) -> f64 {
        0.5 * self.mass * self.velocity.norm_squared()
            + 0.5 * self.omega.dot(&(self.inertia_global() * self.omega))
    }

    /// Angular momentum about the centre of gravity, global axes.
    pub fn angular_momentum(&self) -> Vector3<f64> {
        self.inertia_global() * self.omega
    }

    /// One step under the TOTAL external force and moment (global axes, the
    /// moment about the centre of gravity) held constant over the step.
    /// Translation: `x += v dt + a dt^2/2`, `v += a dt` (exact); 2D
    /// rotation likewise with `theta'' = M_z / I_zz`. With loads that
    /// depend on the position (a spring) this explicit update is only
    /// first-order accurate in energy: an oscillator's energy grows by
    /// `(w dt)^2 / 2` per step (10 % a period at 200 steps a period); its
    /// period is right to about `(w dt)^2 / 9`. Use [`RigidBody::step_with`].
    pub fn step(&mut self, force: Vector3<f64>, moment: Vector3<f64>, dt: f64) {
        self.step_with(dt, |_| (force, moment));
    }

    /// One velocity-Verlet step: `loads` gives the total force and moment
    /// (global, moment about the centre of gravity) of a body state; it is
    /// called at the start and again after the motion, with the new
    /// position and orientation and the half-kicked velocities, for the
    /// second half kick. Second-order and symplectic for position-dependent
    /// loads (an oscillator's period is right to `(w dt)^2 / 24`).
    pub fn step_with(
        &mut self,
        dt: f64,
        mut loads: impl FnMut(&RigidBody) -> (Vector3<f64>, Vector3<f64>),
    ) {
        if dt == 0.0 {
            return;
        }
        if let Some(p) = self.prescribed {
            self.velocity = p.velocity;
            self.omega = p.omega;
            self.position += p.velocity * dt;
            self.orientation = UnitQuaternion::from_scaled_axis(p.omega * dt) * self.orientation;
            self.orientation.renormalize();
            self.acceleration = Vector3::zeros();
            self.angular_acceleration = Vector3::zeros();
            return;
        }
        let fixed = self.effective_fixed();
        let free_rotation = !(fixed[3] || fixed[4] || fixed[5]);
        let w0 = self.omega;
        let h = 0.5 * dt;

        let (f0, m0) = loads(self);
        let a0 = self.kick(&fixed, free_rotation, f0, m0, h);
        self.position += self.velocity * dt;
        if free_rotation {
            self.rotate_free(dt);
        } else {
            self.orientation = UnitQuaternion::from_scaled_axis(self.omega * dt) * self.orientation;
            self.orientation.renormalize();
        }
        let (f1, m1) = loads(self);
        let a1 = self.kick(&fixed, free_rotation, f1, m1, h);

        self.acceleration = (a0 + a1) * 0.5;
        self.angular_acceleration = (self.omega - w0) / dt;
    }

    /// The rigid DOFs the integrator advances (global x, y, z, rx, ry, rz;
    /// 2D: of x, y, rz): the ones `fixed` leaves free, none for a
    /// prescribed motion. A fixed DOF is skipped, not integrated and reset:
    /// a body given only heave advances one DOF.
    pub fn free_dofs(&self) -> Vec<&'static str> {
        if self.prescribed.is_some() {
            return Vec::new();
        }
        const NAMES: [&str; 6] = ["x", "y", "z", "rx", "ry", "rz"];
        NAMES
            .iter()
            .zip(self.effective_fixed())
            .filter(|(_, f)| !f)
            .map(|(n, _)| *n)
            .collect()
    }

    /// The fixed DOFs, with z, rx and ry added in 2D.
    fn effective_fixed(&self) -> [bool; 6] {
        let mut f = self.fixed;
        if self.dim == 2 {
            f[2] = true;
            f[3] = true;
            f[4] = true;
        }
        f
    }

    /// Velocities += loads over `h`; returns the linear acceleration.
    fn kick(
        &mut self,
        fixed: &[bool; 6],
        free_rotation: bool,
        force: Vector3<f64>,
        moment: Vector3<f64>,
        h: f64,
    ) -> Vector3<f64> {
        let mut a = force / self.mass;
        for (ai, &f) in a.iter_mut().zip(&fixed[..3]) {
            if f {
                *ai = 0.0;
            }
        }
        self.velocity += a * h;
        if free_rotation {
            // The gyroscopic term is in `rotate_free`: here L += M h.
            let q = self.orientation;
            if let Some(inv) = self.inertia.try_inverse() {
                self.omega += q.transform_vector(&(inv * q.inverse_transform_vector(&moment))) * h;
            }
        } else {
            // Constrained: (I_g w' + w x I_g w)_free = M_free, w'_fixed = 0.
            let ig = self.inertia_global();
            let rhs = moment - self.omega.cross(&(ig * self.omega));
            let mut m = Matrix3::identity();
            let mut b = Vector3::zeros();
            for i in 0..3 {
                if !fixed[3 + i] {
                    b[i] = rhs[i];
                    for j in 0..3 {
                        if !fixed[3 + j] {
                            m[(i, j)] = ig[(i, j)];
                        }
                    }
                }
            }
            if let Some(alpha) = m.lu().solve(&b) {
                self.omega += alpha * h;
            }
        }
        a
    }

    /// Torque-free rotation over `dt` (3D): implicit midpoint on the body
    /// angular momentum, `pi_m = pi + dt/2 pi_m x I^-1 pi_m` by Newton; the
    /// body turns by the Cayley rotation `C` of `dt I^-1 pi_m` (quaternion
    /// `(1, dt w_m / 2)`), and `pi' = C^T pi`, so `A' pi' = A pi`.
    fn rotate_free(&mut self, dt: f64) {
        let Some(binv) = self.inertia.try_inverse() else {
            return;
        };
        let q = self.orientation;
        let pi0 = self.inertia * q.inverse_transform_vector(&self.omega);
        let h = 0.5 * dt;
        let mut p = pi0;
        for _ in 0..MAX_NEWTON {
            let bp = binv * p;
            let g = p - pi0 - p.cross(&bp) * h;
            let jac = Matrix3::identity() - (p.cross_matrix() * binv - bp.cross_matrix()) * h;
            let Some(dp) = jac.lu().solve(&(-g)) else {
                break;
            };
            p += dp;
            if dp.norm() <= 1e-12 * p.norm() {
                break;
            }
        }
        let half = binv * p * h;
        let qc = UnitQuaternion::new_normalize(Quaternion::new(1.0, half.x, half.y, half.z));
        let pi1 = qc.inverse_transform_vector(&pi0);
        let mut q1 = q * qc;
        q1.renormalize();
        self.orientation = q1;
        self.omega = q1.transform_vector(&(binv * pi1));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// xorshift64*: reproducible numbers in [0, 1).
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
        }
        fn range(&mut self, a: f64, b: f64) -> f64 {
            a + (b - a) * self.next()
        }
    }

    fn body3(inertia: Matrix3<f64>) -> RigidBody {
        RigidBody::new(3, 2.0, inertia, Vector3::new(1.0, 2.0, 3.0))
    }

    fn body2(izz: f64) -> RigidBody {
        RigidBody::new(
            2,
            2.0,
            Matrix3::from_diagonal(&Vector3::new(0.0, 0.0, izz)),
            Vector3::zeros(),
        )
    }

    #[test]
    fn free_fall_is_exact() {
        // 1000 steps, each rounding at a few 1e-16 relative: 1e-12 bounds
        // the accumulated round-off with margin.
        for dim in [2, 3] {
            let mut b = RigidBody::new(dim, 3.0, Matrix3::identity(), Vector3::new(1.0, 2.0, 0.0));
            if dim == 3 {
                b.position.z = 3.0;
            }
            let v0 = if dim == 3 {
                Vector3::new(0.5, -0.25, 2.0)
            } else {
                Vector3::new(0.5, 2.0, 0.0)
            };
            b.velocity = v0;
            let x0 = b.position;
            let g = if dim == 3 {
                Vector3::new(0.0, 0.0, -9.81)
            } else {
                Vector3::new(0.0, -9.81, 0.0)
            };
            let dt = 1e-3;
            for _ in 0..1000 {
                b.step(g * b.mass, Vector3::zeros(), dt);
            }
            let t = 1000.0 * dt;
            let x = x0 + v0 * t + g * (0.5 * t * t);
            let v = v0 + g * t;
            let ex = (b.position - x).norm() / x.norm();
            let ev = (b.velocity - v).norm() / v.norm();
            eprintln!("{dim}D free fall: relative error position {ex:.2e}, velocity {ev:.2e}");
            assert!(
                ex < 1e-12 && ev < 1e-12,
                "dim {dim}: position {ex:e}, velocity {ev:e}"
            );
            assert!((b.acceleration - g).norm() < 1e-15 * g.norm());
            assert_eq!(b.omega, Vector3::zeros());
            assert_eq!(b.orientation, UnitQuaternion::identity());
        }
    }

    #[test]
    fn euler_angles_follow_eq_17_and_eq_18_is_printed_transposed() {
        let mut rng = Rng(0x1234_5678_9abc_def1);
        let mut b = body3(Matrix3::identity());
        for _ in 0..1000 {
            let (a, be, t) = (
                rng.range(-PI, PI),
                rng.range(-1.57, 1.57),
                rng.range(-PI, PI),
            );
            b.orientation = RigidBody::from_euler(a, be, t);
            let (sa, ca, sb, cb, st, ct) = (a.sin(), a.cos(), be.sin(), be.cos(), t.sin(), t.cos());
            #[rustfmt::skip]
            let eq18 = Matrix3::new(
                cb * ct, cb * st, -sb,
                sa * sb * ct - ca * st, sa * sb * st + ca * ct, sa * cb,
                ca * sb * ct + sa * st, ca * sb * st - sa * ct, ca * cb,
            );
            // Entries are products of three sines/cosines: a few ulp.
            assert!((eq18 - b.rotation().transpose()).amax() < 1e-14);
            // Round trip; |beta| < 1.57 keeps 1/cos(beta) < 1300, so the
            // angles keep ~1e-13.
            let e = b.euler_angles();
            for (got, want) in e.iter().zip([a, be, t]) {
                assert!((got - want).abs() < 1e-12, "{e:?} vs {:?}", [a, be, t]);
            }
        }
        // Gimbal lock: only alpha - theta (beta = pi/2) is defined.
        for s in [1.0, -1.0] {
            b.orientation = RigidBody::from_euler(0.3, s * PI / 2.0, 0.5);
            let e = b.euler_angles();
            let back = RigidBody::from_euler(e[0], e[1], e[2]);
            assert!(back.angle_to(&b.orientation) < 1e-12, "{e:?}");
        }
        // 2D: theta alone, A = Eq. 17.
        let mut b = body2(1.0);
        for _ in 0..100 {
            let t = rng.range(-PI, PI);
            b.orientation = RigidBody::from_euler(0.0, 0.0, t);
            let a = b.rotation();
            #[rustfmt::skip]
            let eq17 = Matrix3::new(
                t.cos(), -t.sin(), 0.0,
                t.sin(), t.cos(), 0.0,
                0.0, 0.0, 1.0,
            );
            assert!((a - eq17).amax() < 1e-15);
            let e = b.euler_angles();
            assert!(
                e[0] == 0.0 && e[1] == 0.0 && (e[2] - t).abs() < 1e-12,
                "{e:?} vs {t}"
            );
            assert!(b.validate().is_ok());
        }
    }

    #[test]
    fn to_global_and_velocity_at_by_hand() {
        let mut b = body3(Matrix3::identity());
        b.orientation = RigidBody::from_euler(0.0, 0.0, PI / 2.0);
        b.velocity = Vector3::new(0.5, 0.0, 0.0);
        b.omega = Vector3::new(0.0, 0.0, 2.0);
        let r = Vector3::new(1.0, 0.0, 0.0);
        // A r = (0, 1, 0); X = (1, 2, 3) + (0, 1, 0); v + (0, 0, 2) x (0, 1, 0).
        assert!((b.to_global(&r) - Vector3::new(1.0, 3.0, 3.0)).norm() < 1e-15);
        assert!((b.velocity_at(&r) - Vector3::new(-1.5, 0.0, 0.0)).norm() < 1e-15);
        // Roll by pi/2: body y -> global z; omega = (1, 0, 0):
        // (1, 0, 0) x (0, 0, 2) = (0, -2, 0).
        b.orientation = RigidBody::from_euler(PI / 2.0, 0.0, 0.0);
        b.velocity = Vector3::zeros();
        b.omega = Vector3::new(1.0, 0.0, 0.0);
        let r = Vector3::new(0.0, 2.0, 0.0);
        assert!((b.to_global(&r) - Vector3::new(1.0, 2.0, 5.0)).norm() < 1e-15);
        assert!((b.velocity_at(&r) - Vector3::new(0.0, -2.0, 0.0)).norm() < 1e-15);
        // Pitch by pi/2: body x -> global -z.
        b.orientation = RigidBody::from_euler(0.0, PI / 2.0, 0.0);
        assert!((b.to_global(&Vector3::x()) - Vector3::new(1.0, 2.0, 2.0)).norm() < 1e-15);
    }

    /// Body inertia with principal moments (1, 2, 3) on rotated axes.
    fn rotated_inertia() -> Matrix3<f64> {
        let r = RigidBody::from_euler(0.4, -0.7, 1.1)
            .to_rotation_matrix()
            .into_inner();
        r * Matrix3::from_diagonal(&Vector3::new(1.0, 2.0, 3.0)) * r.transpose()
    }

    #[test]
    fn torque_free_spin_conserves_momentum_and_energy() {
        let mut b = body3(rotated_inertia());
        b.orientation = RigidBody::from_euler(0.3, 0.2, -0.5);
        b.omega = Vector3::new(0.3, -0.8, 0.5);
        let l0 = b.angular_momentum();
        let e0 = b.kinetic_energy();
        // 200 steps per 2 pi / |w|, 50 such periods.
        let dt = 2.0 * PI / b.omega.norm() / 200.0;
        let (mut dl, mut de) = (0.0f64, 0.0f64);
        for _ in 0..10_000 {
            b.step(Vector3::zeros(), Vector3::zeros(), dt);
            dl = dl.max((b.angular_momentum() - l0).norm() / l0.norm());
            de = de.max((b.kinetic_energy() - e0).abs() / e0);
        }
        eprintln!("torque-free: max |dL|/|L| = {dl:.2e}, max |dE|/E = {de:.2e}");
        // Both are exact but for round-off (1e-16 a step, random walk).
        assert!(dl < 1e-12 && de < 1e-12, "dL {dl:e}, dE {de:e}");
        assert!((b.orientation.norm() - 1.0).abs() < 1e-15);
    }

    #[test]
    fn constant_moment_changes_angular_momentum_by_m_t() {
        let mut b = body3(rotated_inertia());
        b.omega = Vector3::new(0.3, -0.8, 0.5);
        let l0 = b.angular_momentum();
        let m = Vector3::new(0.2, 0.1, -0.3);
        let dt = 0.01;
        for _ in 0..2000 {
            b.step(Vector3::zeros(), m, dt);
        }
        let l = l0 + m * 20.0;
        let err = (b.angular_momentum() - l).norm() / l.norm();
        // The kicks add M dt/2 twice a step exactly; the free rotation keeps L.
        assert!(err < 1e-12, "{err:e}");
    }

    #[test]
    fn symmetric_top_precesses_at_the_analytic_rate_second_order() {
        // I = (1, 1, 2), w_body = (a cos t, a sin t, 1): Euler's equations
        // give w1' = -w2 w3, w2' = w1 w3, so the rate is (I3 - I1)/I1 w3 = 1.
        let run = |steps_per_period: usize| {
            let mut b = body3(Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 2.0)));
            b.orientation = RigidBody::from_euler(0.2, 0.4, 0.1);
            b.omega = b.orientation.transform_vector(&Vector3::new(0.3, 0.0, 1.0));
            let dt = 2.0 * PI / steps_per_period as f64;
            let n = 10 * steps_per_period;
            for _ in 0..n {
                b.step(Vector3::zeros(), Vector3::zeros(), dt);
            }
            let t = n as f64 * dt;
            let wb = b.orientation.inverse_transform_vector(&b.omega);
            (wb - Vector3::new(0.3 * t.cos(), 0.3 * t.sin(), 1.0)).norm()
        };
        let (e1, e2) = (run(200), run(400));
        eprintln!("symmetric top after 10 periods: error {e1:.3e} (T/200), {e2:.3e} (T/400)");
        // Phase error of a second-order rule: ~ t (w dt)^2 / 12 * 0.3.
        assert!(e1 < 2e-3, "{e1:e}");
        let order = (e1 / e2).log2();
        assert!((order - 2.0).abs() < 0.1, "order {order}");
    }

    /// Largest angle between the body angular velocity and `axis`, and the
    /// first time its component along `axis` becomes negative.
    fn spin_about(axis: usize) -> (f64, Option<f64>) {
        let mut b = body3(Matrix3::from_diagonal(&Vector3::new(1.0, 2.0, 3.0)));
        let mut w = Vector3::repeat(1e-3);
        w[axis] = 1.0;
        b.omega = w;
        let dt = 2.0 * PI / 200.0;
        let (mut worst, mut flip) = (0.0f64, None);
        for n in 1..=200 * 50 {
            b.step(Vector3::zeros(), Vector3::zeros(), dt);
            let wb = b.orientation.inverse_transform_vector(&b.omega);
            worst = worst.max((wb[axis] / wb.norm()).clamp(-1.0, 1.0).acos());
            if flip.is_none() && wb[axis] < 0.0 {
                flip = Some(n as f64 * dt / (2.0 * PI));
            }
        }
        (worst, flip)
    }

    #[test]
    fn tennis_racket_intermediate_axis_flips() {
        let (small, f0) = spin_about(0);
        let (large, f2) = spin_about(2);
        let (_, f1) = spin_about(1);
        eprintln!(
            "spin: max angle from axis {small:.2e} (I=1), {large:.2e} (I=3); \
             intermediate flips after {f1:?} periods"
        );
        // The perturbation is 1.4e-3 rad; stable spins keep it of that order.
        assert!(small < 1e-2 && large < 1e-2 && f0.is_none() && f2.is_none());
        // Growth rate sqrt((I2-I1)(I3-I2)/(I1 I3)) w = 0.58 w: 1e-3 -> 1 in
        // about 2 periods.
        assert!(f1.is_some_and(|p| p < 30.0), "{f1:?}");
    }

    #[test]
    fn free_dofs_name_what_the_integrator_advances() {
        let mut b = RigidBody::new(2, 1.0, Matrix3::identity(), Vector3::zeros());
        assert_eq!(b.free_dofs(), ["x", "y", "rz"]);
        b.fixed = [true, false, false, false, false, true];
        assert_eq!(b.free_dofs(), ["y"]);
        let mut c = RigidBody::new(3, 1.0, Matrix3::identity(), Vector3::zeros());
        assert_eq!(c.free_dofs().len(), 6);
        c.prescribed = Some(Prescribed {
            velocity: Vector3::zeros(),
            omega: Vector3::zeros(),
        });
        assert!(c.free_dofs().is_empty());
    }

    #[test]
    fn fixed_dofs_only_heave() {
        let mut b = body3(rotated_inertia());
        b.fixed = [true, true, false, true, true, true];
        let (f, m) = (Vector3::new(1.0, 2.0, 3.0), Vector3::new(4.0, 5.0, 6.0));
        let x0 = b.position;
        for _ in 0..100 {
            b.step(f, m, 0.01);
        }
        let mut x = x0;
        x.z += 0.5 * 3.0 / b.mass;
        assert_eq!((b.position.x, b.position.y), (x0.x, x0.y));
        assert!((b.position.z - x.z).abs() < 1e-13);
        assert_eq!(b.velocity.xy(), nalgebra::Vector2::zeros());
        assert_eq!(b.omega, Vector3::zeros());
        assert_eq!(b.orientation, UnitQuaternion::identity());
        assert_eq!(b.acceleration, Vector3::new(0.0, 0.0, 1.5));
        // 2D, only heave (y) free.
        let mut b = body2(1.0);
        b.fixed = [true, false, false, false, false, true];
        for _ in 0..100 {
            b.step(f, m, 0.01);
        }
        assert_eq!(b.position.x, 0.0);
        assert!((b.position.y - 0.5 * 2.0 / b.mass).abs() < 1e-13);
        assert_eq!(b.position.z, 0.0);
        assert_eq!(b.orientation, UnitQuaternion::identity());
        assert!(b.validate().is_ok());
    }

    #[test]
    fn single_free_rotation_is_exact_for_constant_moment() {
        // Yaw only, 3D, non-diagonal inertia: theta = M_z / Izz_g t^2 / 2.
        let mut b = body3(rotated_inertia());
        b.fixed = [true, true, true, true, true, false];
        let izz = b.inertia_global()[(2, 2)];
        let m = Vector3::new(1.0, 2.0, 0.3);
        for _ in 0..100 {
            b.step(Vector3::zeros(), m, 0.01);
        }
        let theta = 0.5 * 0.3 / izz;
        let e = b.euler_angles();
        assert!(e[0].abs() < 1e-15 && e[1].abs() < 1e-15 && (e[2] - theta).abs() < 1e-13);
        assert!((b.omega - Vector3::new(0.0, 0.0, 0.3 / izz)).norm() < 1e-13);
        assert!((b.angular_acceleration.z - 0.3 / izz).abs() < 1e-12);
        // 2D with a force and a moment: theta'' = M_z / I_zz.
        let mut b = body2(4.0);
        for _ in 0..100 {
            b.step(Vector3::new(1.0, -2.0, 5.0), m, 0.01);
        }
        let e = b.euler_angles();
        assert!((e[2] - 0.5 * 0.3 / 4.0).abs() < 1e-13);
        assert!((b.position - Vector3::new(0.25, -0.5, 0.0)).norm() < 1e-13);
        assert!(b.validate().is_ok());
    }

    #[test]
    fn prescribed_motion_ignores_loads() {
        let mut b = body3(rotated_inertia());
        let (v, w) = (Vector3::new(1.0, 0.0, -2.0), Vector3::new(0.0, 0.5, 0.0));
        b.prescribed = Some(Prescribed {
            velocity: v,
            omega: w,
        });
        let x0 = b.position;
        for _ in 0..1000 {
            b.step(
                Vector3::new(1e6, -3e5, 7e4),
                Vector3::new(5e3, 1e2, -8e3),
                1e-3,
            );
        }
        assert!((b.position - (x0 + v)).norm() < 1e-12);
        let q = UnitQuaternion::from_scaled_axis(w);
        assert!(b.orientation.angle_to(&q) < 1e-12);
        assert_eq!((b.velocity, b.omega), (v, w));
        assert_eq!(b.acceleration, Vector3::zeros());
    }

    #[test]
    fn validate_refusals() {
        assert!(body3(Matrix3::identity()).validate().is_ok());
        let bad_mass = [0.0, -1.0, f64::NAN, f64::INFINITY];
        for m in bad_mass {
            let mut b = body3(Matrix3::identity());
            b.mass = m;
            assert!(b.validate().unwrap_err().contains("mass"));
        }
        let mut i = Matrix3::identity();
        i[(0, 1)] = 0.1;
        assert!(body3(i).validate().unwrap_err().contains("symmetric"));
        let i = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0));
        assert!(body3(i)
            .validate()
            .unwrap_err()
            .contains("positive definite"));
        let mut i = Matrix3::identity();
        i[(2, 2)] = f64::NAN;
        assert!(body3(i).validate().unwrap_err().contains("finite"));
        assert!(body2(0.0).validate().unwrap_err().contains("izz"));
        assert!(body2(-1.0).validate().unwrap_err().contains("izz"));
        let mut b = body2(1.0);
        b.velocity.z = 1.0;
        assert!(b.validate().unwrap_err().contains("velocity z"));
        let mut b = body2(1.0);
        b.orientation = RigidBody::from_euler(0.1, 0.0, 0.0);
        assert!(b.validate().unwrap_err().contains("orientation"));
        let mut b = body3(Matrix3::identity());
        b.dim = 4;
        assert!(b.validate().unwrap_err().contains("dim"));
        let mut b = body3(Matrix3::identity());
        b.orientation = UnitQuaternion::new_unchecked(Quaternion::new(2.0, 0.0, 0.0, 0.0));
        assert!(b.validate().unwrap_err().contains("unit quaternion"));
        let mut b = body3(Matrix3::identity());
        b.position.x = f64::NAN;
        assert!(b.validate().unwrap_err().contains("position"));
    }

    #[test]
    fn checkpoint_round_trip() {
        let mut b = body3(rotated_inertia());
        b.orientation = RigidBody::from_euler(0.3, 0.2, -0.5);
        b.omega = Vector3::new(0.1, 0.2, 0.3);
        b.prescribed = Some(Prescribed {
            velocity: Vector3::x(),
            omega: Vector3::zeros(),
        });
        let text = serde_json::to_string(&b).expect("serialise");
        let back: RigidBody = serde_json::from_str(&text).expect("deserialise");
        // serde_json without its `float_roundtrip` feature may parse a
        // number 1 ulp off (seen here): bitwise restarts need that feature.
        let q = (back.orientation.coords - b.orientation.coords).amax();
        assert!(q <= 2.0 * f64::EPSILON, "{q:e}");
        assert!((back.inertia - b.inertia).amax() <= 4.0 * f64::EPSILON);
        assert!((back.omega - b.omega).amax() <= f64::EPSILON);
        assert_eq!(back.prescribed, b.prescribed);
        assert_eq!((back.dim, back.mass, back.fixed), (b.dim, b.mass, b.fixed));
        assert!(back.validate().is_ok());
    }
}
