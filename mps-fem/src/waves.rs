//! Waves: the piston wave maker (Section 4.2.2) and the theory it is
//! checked against.
//!
//! A wave maker drives one rigid body of the case (`motion =
//! "prescribed"`, its face to the water is the piston) along x:
//! - `solitary`: Goring's motion, dX/dt = c eta / (H + eta) (Eq. 31),
//!   integrated in closed form as X = A / (k H) tanh(k (c tau - X))
//!   (Eq. 32, implicit in X: solved by Newton's method each step), with
//!   the KdV wave eta = A sech^2(k (x - c t)), k = sqrt(3 A / (4 H^3)),
//!   c = sqrt(g (A + H)) (Eqs. 28-30); the stroke is S = sqrt(16 A H / 3)
//!   (Eq. 33). With `profile = "rayleigh"` the piston follows Rayleigh's
//!   (1876) profile instead, k = sqrt(3 A / (4 H^2 (H + A))), the same c:
//!   equal to KdV's at small A / H, broader at large A / H, nearer the
//!   steady solitary wave of the full equations, so the wave keeps more of
//!   its crest (the KdV piston's wave carries the volume of a lower steady
//!   wave); its stroke is 2 A / (k H). The motion starts at `start_time` from X = -S/2 (to
//!   tanh(3.8) = 0.999): tau = t - start_time - T, T = (3.8 / k + S / 2) / c,
//!   so the crest leaves the piston's mean position at tau = 0.
//! - `regular`: linear piston theory, X = (S / 2) r(t) sin(omega t) with
//!   the wave number from omega^2 = g k tanh(k H) and Biesel's transfer
//!   function H_w / S = 2 (cosh 2kH - 1) / (sinh 2kH + 2kH); r(t) ramps
//!   from 0 to 1 over `ramp` seconds, (1 - cos(pi t / ramp)) / 2.
//!
//! Each structural step the driven body's x-position is set to x0 + X(t)
//! and its x-velocity to (X(t + dt) - X(t)) / dt, so the piston follows X
//! exactly at every step whatever dt is.

use serde::{Deserialize, Serialize};

/// The kind of wave.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WaveKind {
    Solitary,
    Regular,
}

/// The solitary wave the piston is driven by (Goring's Eqs. 31-32 take
/// its k).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SolitaryProfile {
    /// The paper's KdV wave, k = sqrt(3 A / (4 H^3)) (Eq. 29).
    #[default]
    Kdv,
    /// Rayleigh's, k = sqrt(3 A / (4 H^2 (H + A))).
    Rayleigh,
}

/// `[wave_maker]` as written in a case.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WaveMakerSpec {
    /// The rigid, `motion = "prescribed"` body that is the piston.
    pub body: String,
    pub kind: WaveKind,
    /// Still-water depth H at the piston (m).
    pub depth: f64,
    /// Solitary wave amplitude A (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amplitude: Option<f64>,
    /// Regular wave height H_w, crest to trough (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height: Option<f64>,
    /// Regular wave period (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub period: Option<f64>,
    /// Regular waves: the ramp-up time (s); default two periods.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ramp: Option<f64>,
    /// When the piston starts moving (s).
    #[serde(default)]
    pub start_time: f64,
    /// Solitary waves: "kdv" (default, Eqs. 28-30) or "rayleigh".
    #[serde(default, skip_serializing_if = "is_kdv")]
    pub profile: SolitaryProfile,
}

fn is_kdv(p: &SolitaryProfile) -> bool {
    *p == SolitaryProfile::Kdv
}

/// Goring's solitary wave maker (Eqs. 28-33).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Solitary {
    pub amplitude: f64,
    pub depth: f64,
    /// k of Eq. 29 (1/m).
    pub k: f64,
    /// c of Eq. 30 (m/s).
    pub c: f64,
    /// Time from the start of the motion to the crest leaving the piston.
    pub lead: f64,
}

/// tanh(3.8) = 0.999: where the motion is taken to start and end.
const GORING_EDGE: f64 = 3.8;

impl Solitary {
    /// The paper's KdV wave maker (Eqs. 28-33).
    pub fn new(amplitude: f64, depth: f64, g: f64) -> Self {
        Self::with_profile(amplitude, depth, g, SolitaryProfile::Kdv)
    }

    pub fn with_profile(amplitude: f64, depth: f64, g: f64, profile: SolitaryProfile) -> Self {
        let k = match profile {
            SolitaryProfile::Kdv => (3.0 * amplitude / (4.0 * depth.powi(3))).sqrt(),
            SolitaryProfile::Rayleigh => {
                (3.0 * amplitude / (4.0 * depth * depth * (depth + amplitude))).sqrt()
            }
        };
        let c = (g * (amplitude + depth)).sqrt();
        let s = 2.0 * amplitude / (k * depth);
        Solitary {
            amplitude,
            depth,
            k,
            c,
            lead: (GORING_EDGE / k + 0.5 * s) / c,
        }
    }

    /// The stroke 2 A / (k H): S = sqrt(16 A H / 3) for the KdV wave (Eq. 33).
    pub fn stroke(&self) -> f64 {
        2.0 * self.amplitude / (self.k * self.depth)
    }

    /// X(tau) of Eq. 32 about the mean position: Newton's method on
    /// f(X) = X - a tanh(k (c tau - X)), a = A / (k H); f' >= 1, so it
    /// converges from X = 0 in a few iterations.
    pub fn position(&self, tau: f64) -> f64 {
        let a = self.amplitude / (self.k * self.depth);
        let mut x = 0.0f64;
        for _ in 0..50 {
            let th = (self.k * (self.c * tau - x)).tanh();
            let f = x - a * th;
            let df = 1.0 + a * self.k * (1.0 - th * th);
            let dx = f / df;
            x -= dx;
            if dx.abs() <= 1e-15 * (1.0 + x.abs()) {
                break;
            }
        }
        x
    }

    /// The piston speed of Eq. 31 at (X, tau).
    pub fn speed(&self, x: f64, tau: f64) -> f64 {
        let eta = self.elevation(x, tau);
        self.c * eta / (self.depth + eta)
    }

    /// The KdV elevation (Eq. 28) at distance x from the piston's mean
    /// position, tau after the crest left it.
    pub fn elevation(&self, x: f64, tau: f64) -> f64 {
        let s = 1.0 / (self.k * (x - self.c * tau)).cosh();
        self.amplitude * s * s
    }
}

/// S = sqrt(16 A H / 3) (Eq. 33).
pub fn stroke(amplitude: f64, depth: f64) -> f64 {
    (16.0 * amplitude * depth / 3.0).sqrt()
}

/// The wave number of linear waves of angular frequency omega in depth h:
/// omega^2 = g k tanh(k h), by Newton's method from the deep-water value.
pub fn wave_number(omega: f64, h: f64, g: f64) -> f64 {
    let mut k = (omega * omega / g).max((omega / (g * h).sqrt()).max(1e-12));
    for _ in 0..100 {
        let t = (k * h).tanh();
        let f = g * k * t - omega * omega;
        let df = g * t + g * k * h * (1.0 - t * t);
        let dk = f / df;
        k -= dk;
        if dk.abs() <= 1e-14 * k {
            break;
        }
    }
    k
}

/// Biesel's piston transfer function H_w / S at wave number k, depth h.
pub fn piston_transfer(k: f64, h: f64) -> f64 {
    let q = 2.0 * k * h;
    2.0 * (q.cosh() - 1.0) / (q.sinh() + q)
}

/// Linear piston theory for regular waves.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Regular {
    pub omega: f64,
    /// Wave number (1/m).
    pub k: f64,
    pub stroke: f64,
    pub ramp: f64,
}

impl Regular {
    pub fn new(height: f64, period: f64, depth: f64, ramp: f64, g: f64) -> Self {
        let omega = 2.0 * std::f64::consts::PI / period;
        let k = wave_number(omega, depth, g);
        Regular {
            omega,
            k,
            stroke: height / piston_transfer(k, depth),
            ramp,
        }
    }

    /// X(t) from the start of the motion.
    pub fn position(&self, t: f64) -> f64 {
        let r = if t >= self.ramp {
            1.0
        } else {
            0.5 * (1.0 - (std::f64::consts::PI * t / self.ramp).cos())
        };
        0.5 * self.stroke * r * (self.omega * t).sin()
    }
}

/// The motion law of a wave maker.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Law {
    Solitary(Solitary),
    Regular(Regular),
}

/// A wave maker ready to drive its body (part of the simulation state).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WaveMaker {
    /// Index of the driven body.
    pub body: usize,
    pub law: Law,
    pub start_time: f64,
    /// The body's x at rest (m).
    pub x0: f64,
}

impl WaveMaker {
    /// The piston's displacement from its rest position at time t: 0
    /// before `start_time`.
    pub fn displacement(&self, t: f64) -> f64 {
        let s = (t - self.start_time).max(0.0);
        match &self.law {
            Law::Solitary(w) => w.position(s - w.lead) - w.position(-w.lead),
            Law::Regular(w) => w.position(s),
        }
    }

    /// Sets the driven body for a structural step from t to t + dt: its
    /// x at x0 + X(t), its x-velocity (X(t + dt) - X(t)) / dt.
    pub fn drive(&self, body: &mut crate::body::Body, t: f64, dt: f64) {
        let x = self.displacement(t);
        let v = (self.displacement(t + dt) - x) / dt;
        let r = &mut body.rigid;
        r.position.x = self.x0 + x;
        if let Some(p) = &mut r.prescribed {
            p.velocity.x = v;
        }
        r.velocity.x = v;
    }

    /// Crest arrival time of a solitary wave at `x` (global), with the
    /// wave speed c: the crest leaves the piston's mean position (its
    /// face at rest plus S/2) at start_time + lead. `face0` is the x of
    /// the piston's face at rest.
    pub fn crest_time(&self, x: f64, face0: f64) -> Option<f64> {
        match &self.law {
            Law::Solitary(w) => {
                Some(self.start_time + w.lead + (x - face0 - 0.5 * w.stroke()) / w.c)
            }
            Law::Regular(_) => None,
        }
    }
}

/// Checks a `[wave_maker]` against the case's bodies; returns (field,
/// message) on error. `bodies`: (name, is rigid with prescribed motion).
pub fn validate(
    spec: &WaveMakerSpec,
    bodies: &[(String, bool)],
) -> Result<usize, (String, String)> {
    let err = |f: &str, m: String| Err((format!("wave_maker.{f}"), m));
    let Some(k) = bodies.iter().position(|(n, _)| *n == spec.body) else {
        let names: Vec<&str> = bodies.iter().map(|(n, _)| n.as_str()).collect();
        return err(
            "body",
            format!(
                "no body named `{}`: the piston is one of the [[bodies]] ({}), kind = \"rigid\", \
                 motion = \"prescribed\"",
                spec.body,
                if names.is_empty() {
                    "none given".to_string()
                } else {
                    names.join(", ")
                }
            ),
        );
    };
    if !bodies[k].1 {
        return err(
            "body",
            format!(
                "body `{}` must be kind = \"rigid\" with motion = \"prescribed\" (the wave maker sets its velocity)",
                spec.body
            ),
        );
    }
    if !(spec.depth.is_finite() && spec.depth > 0.0) {
        return err("depth", format!("must be > 0 m (got {})", spec.depth));
    }
    if !(spec.start_time.is_finite() && spec.start_time >= 0.0) {
        return err(
            "start_time",
            format!("must be >= 0 s (got {})", spec.start_time),
        );
    }
    match spec.kind {
        WaveKind::Solitary => {
            let Some(a) = spec.amplitude else {
                return err(
                    "amplitude",
                    "a solitary wave needs `amplitude` A (m), e.g. 0.6 x depth".into(),
                );
            };
            if !(a > 0.0 && a <= 0.78 * spec.depth) {
                return err(
                    "amplitude",
                    format!(
                        "must lie in (0, 0.78 depth] = (0, {:.4}] m: a solitary wave breaks above A/H = 0.78 (got {a})",
                        0.78 * spec.depth
                    ),
                );
            }
            for (f, v) in [
                ("height", spec.height),
                ("period", spec.period),
                ("ramp", spec.ramp),
            ] {
                if v.is_some() {
                    return err(
                        f,
                        "is for kind = \"regular\"; a solitary wave takes `amplitude`".into(),
                    );
                }
            }
        }
        WaveKind::Regular => {
            let (Some(h), Some(t)) = (spec.height, spec.period) else {
                return err(
                    if spec.height.is_none() {
                        "height"
                    } else {
                        "period"
                    },
                    "regular waves need `height` (m, crest to trough) and `period` (s)".into(),
                );
            };
            if !(h > 0.0 && h.is_finite()) {
                return err("height", format!("must be > 0 m (got {h})"));
            }
            if !(t > 0.0 && t.is_finite()) {
                return err("period", format!("must be > 0 s (got {t})"));
            }
            if let Some(r) = spec.ramp {
                if !(r >= 0.0 && r.is_finite()) {
                    return err("ramp", format!("must be >= 0 s (got {r})"));
                }
            }
            if spec.amplitude.is_some() {
                return err(
                    "amplitude",
                    "is for kind = \"solitary\"; regular waves take `height`".into(),
                );
            }
            if spec.profile != SolitaryProfile::Kdv {
                return err(
                    "profile",
                    "is for kind = \"solitary\" (regular waves follow linear piston theory)".into(),
                );
            }
        }
    }
    Ok(k)
}

impl WaveMakerSpec {
    /// The motion law under gravity g (m/s^2).
    pub fn law(&self, g: f64) -> Law {
        match self.kind {
            WaveKind::Solitary => Law::Solitary(Solitary::with_profile(
                self.amplitude.expect("validated"),
                self.depth,
                g,
                self.profile,
            )),
            WaveKind::Regular => {
                let t = self.period.expect("validated");
                Law::Regular(Regular::new(
                    self.height.expect("validated"),
                    t,
                    self.depth,
                    self.ramp.unwrap_or(2.0 * t),
                    g,
                ))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Eq. 32 solved by Newton satisfies Eq. 31: its numerical derivative
    /// equals c eta / (H + eta) at X (central differences, h = 1e-5 s:
    /// truncation ~1e-10 relative, tolerance 1e-6).
    #[test]
    fn goring_position_integrates_the_piston_speed() {
        let w = Solitary::new(0.24, 0.4, 9.81);
        for tau in [-1.0, -0.3, -0.05, 0.0, 0.1, 0.6] {
            let h = 1e-5;
            let v = (w.position(tau + h) - w.position(tau - h)) / (2.0 * h);
            let x = w.position(tau);
            let expect = w.speed(x, tau);
            assert!(
                (v - expect).abs() <= 1e-6 * w.c,
                "tau {tau}: {v} vs {expect}"
            );
            // Eq. 32 holds at the solution.
            let a = w.amplitude / (w.k * w.depth);
            assert!((x - a * (w.k * (w.c * tau - x)).tanh()).abs() < 1e-13);
        }
    }

    /// The piston's travel from start to end is the stroke of Eq. 33 to
    /// within tanh(3.8) (0.05 %); issue 7 asks for 1 %.
    #[test]
    fn the_solitary_piston_travels_its_stroke() {
        for (a, h) in [(0.24, 0.4), (0.08, 0.4), (0.1, 0.5)] {
            let w = Solitary::new(a, h, 9.81);
            let m = WaveMaker {
                body: 0,
                law: Law::Solitary(w),
                start_time: 0.5,
                x0: 0.0,
            };
            assert_eq!(m.displacement(0.2), 0.0);
            let travel = m.displacement(0.5 + 4.0 * w.lead);
            let s = (16.0 * a * h / 3.0).sqrt();
            assert!((travel / s - 1.0).abs() < 1e-3, "{travel} vs {s}");
            // Monotone: the piston only pushes.
            let mut last = 0.0;
            for i in 0..400 {
                let x = m.displacement(0.5 + i as f64 * 0.01);
                assert!(x >= last - 1e-15);
                last = x;
            }
        }
    }

    /// Rayleigh's profile is broader (k smaller by sqrt(H / (H + A))), the
    /// same speed, and its piston travels 2 A / (k H); both profiles meet
    /// at small A / H.
    #[test]
    fn rayleighs_piston_strokes_the_volume_of_its_broader_wave() {
        for (a, h) in [(0.24, 0.4), (0.08, 0.4), (0.001, 0.5)] {
            let kdv = Solitary::new(a, h, 9.81);
            let r = Solitary::with_profile(a, h, 9.81, SolitaryProfile::Rayleigh);
            assert!((kdv.k / r.k - (1.0 + a / h).sqrt()).abs() < 1e-12);
            assert_eq!(kdv.c, r.c);
            assert!((kdv.stroke() / stroke(a, h) - 1.0).abs() < 1e-12);
            let m = WaveMaker {
                body: 0,
                law: Law::Solitary(r),
                start_time: 0.0,
                x0: 0.0,
            };
            let travel = m.displacement(4.0 * r.lead);
            assert!(
                (travel / (2.0 * a / (r.k * h)) - 1.0).abs() < 1e-3,
                "{travel}"
            );
            assert!(r.stroke() > kdv.stroke() && r.stroke() / kdv.stroke() < 1.0 + a / h);
        }
    }

    /// The dispersion relation holds, and in shallow water the transfer
    /// function tends to k h (H_w / S -> k h for k h -> 0), in deep water
    /// to 2.
    #[test]
    fn linear_piston_theory_limits() {
        let g = 9.81;
        for (t, h) in [(1.0, 0.5), (2.0, 0.3), (0.6, 2.0)] {
            let omega = 2.0 * std::f64::consts::PI / t;
            let k = wave_number(omega, h, g);
            assert!((g * k * (k * h).tanh() - omega * omega).abs() < 1e-9 * omega * omega);
        }
        let kh = 1e-3;
        assert!((piston_transfer(kh, 1.0) / kh - 1.0).abs() < 1e-3);
        assert!((piston_transfer(20.0, 1.0) - 2.0).abs() < 1e-6);
        let r = Regular::new(0.02, 1.0, 0.5, 2.0, g);
        assert!((r.stroke * piston_transfer(r.k, 0.5) - 0.02).abs() < 1e-15);
        assert_eq!(r.position(0.0), 0.0);
        assert!((r.position(2.25) - 0.5 * r.stroke).abs() < 1e-12);
    }

    #[test]
    fn a_wave_maker_without_its_body_is_refused_naming_the_bodies() {
        let spec: WaveMakerSpec = toml::from_str(
            "body = \"paddle\"\nkind = \"solitary\"\ndepth = 0.4\namplitude = 0.24\n",
        )
        .unwrap();
        let (f, m) = validate(&spec, &[("piston".into(), true)]).unwrap_err();
        assert_eq!(f, "wave_maker.body");
        assert!(m.contains("piston"), "{m}");
        let (f, _) = validate(&spec, &[("paddle".into(), false)]).unwrap_err();
        assert_eq!(f, "wave_maker.body");
        let mut big = spec.clone();
        big.body = "paddle".into();
        big.amplitude = Some(0.35);
        let (f, m) = validate(&big, &[("paddle".into(), true)]).unwrap_err();
        assert_eq!(f, "wave_maker.amplitude");
        assert!(m.contains("0.78"), "{m}");
        assert_eq!(
            validate(&spec, &[("x".into(), true), ("paddle".into(), true)]),
            Ok(1)
        );
    }
}
