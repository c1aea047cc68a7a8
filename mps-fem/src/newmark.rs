//! Newmark-beta time integration of the structural equation of motion,
//! M u'' + C u' + K u = F (Eq. 14), with Rayleigh damping C = alpha M +
//! beta K (Eq. 15).
//!
//! The matrices are constant in the body frame, so the effective stiffness
//! K + a0 M + a1 C is factorised once (sparse Cholesky) and each step is
//! one back-substitution. The paper's solver, BiCGSTAB, stays available as a
//! cross-check (`LinearSolver::Bicgstab`).

use crate::block_sparse::BlockCsr;
use crate::envelope::{EnvelopeCholesky, Precision};
use crate::sparse::{bicgstab, Cholesky, Csr, FactorError};
use serde::{Deserialize, Serialize};

/// Newmark's beta and gamma. The default (1/4, 1/2) is the average
/// acceleration rule: unconditionally stable, no numerical damping.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NewmarkParams {
    pub beta: f64,
    pub gamma: f64,
}

impl Default for NewmarkParams {
    fn default() -> Self {
        NewmarkParams {
            beta: 0.25,
            gamma: 0.5,
        }
    }
}

impl NewmarkParams {
    /// Refuses parameters outside the unconditionally stable range
    /// (gamma >= 1/2, beta >= (gamma + 1/2)^2 / 4).
    pub fn validate(&self) -> Result<(), String> {
        let NewmarkParams { beta, gamma } = *self;
        if !(beta.is_finite() && gamma.is_finite() && beta > 0.0) {
            return Err(format!(
                "newmark beta = {beta}, gamma = {gamma}: both must be finite, beta > 0 (default 0.25, 0.5)"
            ));
        }
        if gamma < 0.5 || beta < 0.25 * (gamma + 0.5).powi(2) - 1e-12 {
            return Err(format!(
                "newmark beta = {beta}, gamma = {gamma} is not unconditionally stable: use gamma >= 0.5 \
                 and beta >= (gamma + 0.5)^2 / 4 (default: 0.25, 0.5, the average acceleration rule)"
            ));
        }
        Ok(())
    }
}

/// Newton iterations of a geometrically nonlinear structure (the
/// corotational beam): each step (and the static solve) iterates on the
/// residual until its norm is at most `tolerance` times the largest of the
/// norms of the terms it balances (load, internal force, inertia, damping).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NewtonSettings {
    pub tolerance: f64,
    pub max_iterations: usize,
}

impl Default for NewtonSettings {
    fn default() -> Self {
        NewtonSettings {
            tolerance: 1e-9,
            max_iterations: 25,
        }
    }
}

impl NewtonSettings {
    pub fn validate(&self) -> Result<(), String> {
        if !(self.tolerance.is_finite() && self.tolerance > 0.0 && self.tolerance < 1.0) {
            return Err(format!(
                "newton_tolerance = {}: it must lie in (0, 1) (default 1e-9)",
                self.tolerance
            ));
        }
        if self.max_iterations == 0 {
            return Err("newton_max_iterations = 0: it must be at least 1 (default 25)".into());
        }
        Ok(())
    }
}

/// The internal forces of a nonlinear structure at the displacement u
/// (the Newmark system's DOFs): f_int(u) and, when asked, the tangent
/// stiffness d f_int / d u (symmetric, on a pattern that does not change).
pub type Internal<'a> = dyn FnMut(&[f64], bool) -> (Vec<f64>, Option<Csr>) + 'a;

/// How the effective system is solved each step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LinearSolver {
    /// Factorise once, back-substitute each step.
    #[default]
    Cholesky,
    /// Jacobi-preconditioned BiCGSTAB every step (the paper's choice).
    Bicgstab,
}

/// Why a structural solve failed.
#[derive(Clone, Debug, PartialEq)]
pub enum NewmarkError {
    Factor(FactorError),
    /// BiCGSTAB did not reach its tolerance.
    NotConverged {
        iterations: usize,
    },
    NonFinite,
    /// The Newton iterations of a nonlinear structure did not converge.
    NewtonNotConverged {
        iterations: usize,
        /// Relative residual of the last iterate.
        residual: f64,
        tolerance: f64,
    },
}

impl std::fmt::Display for NewmarkError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            NewmarkError::Factor(e) => write!(f, "{e}"),
            NewmarkError::NotConverged { iterations } => write!(
                f,
                "BiCGSTAB did not converge in {iterations} iterations; use solver = \"cholesky\""
            ),
            NewmarkError::NonFinite => write!(f, "the structural solution is not finite"),
            NewmarkError::NewtonNotConverged {
                iterations,
                residual,
                tolerance,
            } => write!(
                f,
                "the Newton iterations of the corotational beam did not converge in {iterations} \
                 iterations (relative residual {residual:.2e}, tolerance {tolerance:.1e}): reduce \
                 the time step (simulation.dt_max) or raise [bodies.beam] newton_max_iterations"
            ),
        }
    }
}

impl From<FactorError> for NewmarkError {
    fn from(e: FactorError) -> Self {
        NewmarkError::Factor(e)
    }
}

/// The Newmark coefficients a0..a5 for a step dt (Bathe's notation).
fn coefficients(p: NewmarkParams, dt: f64) -> [f64; 6] {
    let NewmarkParams { beta, gamma } = p;
    [
        1.0 / (beta * dt * dt),
        gamma / (beta * dt),
        1.0 / (beta * dt),
        1.0 / (2.0 * beta) - 1.0,
        gamma / beta - 1.0,
        0.5 * dt * (gamma / beta - 2.0),
    ]
}

/// Euclidean norm.
fn norm(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum::<f64>().sqrt()
}

/// y += s x.
fn axpy(s: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += s * xi;
    }
}

/// The factor of the effective stiffness: faer's sparse Cholesky, or for a
/// band-ordered solid the envelope Cholesky solved on both cores.
#[derive(Clone, Debug)]
enum Factor {
    Sparse(Cholesky),
    Envelope(EnvelopeCholesky),
}

impl Factor {
    fn solve_in_place(&mut self, b: &mut [f64]) {
        match self {
            Factor::Sparse(c) => c.solve_in_place(b),
            Factor::Envelope(c) => c.solve_in_place(b),
        }
    }

    fn factor_len(&self) -> usize {
        match self {
            Factor::Sparse(c) => c.factor_len(),
            Factor::Envelope(c) => c.factor_len(),
        }
    }
}

/// Eq. 14 on the free DOFs of one structure: matrices, state and the
/// factorised effective stiffness.
#[derive(Clone, Debug)]
pub struct Newmark {
    pub params: NewmarkParams,
    pub solver: LinearSolver,
    /// Rayleigh coefficients of Eq. 15.
    pub rayleigh: (f64, f64),
    pub m: Csr,
    pub k: Csr,
    pub c: Csr,
    pub dt: f64,
    keff: Csr,
    factor: Option<Factor>,
    pub u: Vec<f64>,
    pub v: Vec<f64>,
    pub a: Vec<f64>,
    /// Scratch for the right-hand side.
    rhs: Vec<f64>,
    tmp: Vec<f64>,
    /// BiCGSTAB iterations of the last step (0 with Cholesky).
    pub last_iterations: usize,
    /// Elimination order tried besides AMD (the one that fills less wins).
    pub order: Option<Vec<usize>>,
    /// The last factor of a nonlinear step's effective tangent (its
    /// symbolic analysis is reused while the pattern stays).
    tangent_factor: Option<Cholesky>,
    /// M (and K when beta != 0) in f32 3 x 3 blocks, for the step's
    /// products when the factor is the f32 envelope (a solid's DOFs in
    /// aligned node triples).
    blocks: Option<BlockCsr>,
}

impl Newmark {
    /// Starts at rest; the effective stiffness for step `dt` is factorised here.
    pub fn new(
        m: Csr,
        k: Csr,
        rayleigh: (f64, f64),
        params: NewmarkParams,
        solver: LinearSolver,
        dt: f64,
    ) -> Result<Newmark, NewmarkError> {
        let n = k.n;
        let c = Csr::linear_combination(rayleigh.0, &m, rayleigh.1, &k);
        let mut s = Newmark {
            params,
            solver,
            rayleigh,
            keff: k.clone(),
            m,
            k,
            c,
            dt,
            factor: None,
            u: vec![0.0; n],
            v: vec![0.0; n],
            a: vec![0.0; n],
            rhs: vec![0.0; n],
            tmp: vec![0.0; n],
            last_iterations: 0,
            order: None,
            tangent_factor: None,
            blocks: None,
        };
        s.set_dt(dt)?;
        Ok(s)
    }

    pub fn n(&self) -> usize {
        self.k.n
    }

    /// Offers an elimination order (e.g. a band along the structure's
    /// length) and refactorises; kept only if it fills less than AMD.
    pub fn set_order(&mut self, order: Vec<usize>) -> Result<(), NewmarkError> {
        self.order = Some(order);
        self.set_dt(self.dt)
    }

    /// Entries of the factor (0 with BiCGSTAB).
    pub fn factor_len(&self) -> usize {
        self.factor.as_ref().map_or(0, |f| f.factor_len())
    }

    /// Changes the step; refactorises the effective stiffness.
    pub fn set_dt(&mut self, dt: f64) -> Result<(), NewmarkError> {
        let [a0, a1, ..] = coefficients(self.params, dt);
        let km = Csr::linear_combination(1.0, &self.k, a0, &self.m);
        self.keff = Csr::linear_combination(1.0, &km, a1, &self.c);
        self.factor = match self.solver {
            LinearSolver::Cholesky => {
                let amd = Cholesky::factor(&self.keff)?;
                match &self.order {
                    // The envelope's rows are contiguous and its two halves
                    // are solved at once: it wins unless it fills far more.
                    Some(o) => {
                        let band = EnvelopeCholesky::factor(&self.keff, o, Precision::Single)?;
                        Some(if band.factor_len() < 3 * amd.factor_len() / 2 {
                            Factor::Envelope(band)
                        } else {
                            Factor::Sparse(amd)
                        })
                    }
                    None => Some(Factor::Sparse(amd)),
                }
            }
            LinearSolver::Bicgstab => None,
        };
        // The products in f32 blocks go with the f32 factor: both round
        // the step's matrices by about 2^-24.
        let single = matches!(self.factor, Some(Factor::Envelope(_)));
        if !single {
            self.blocks = None;
        } else if self.blocks.is_none() {
            self.blocks = if self.rayleigh.1 == 0.0 {
                BlockCsr::new(&[&self.m])
            } else {
                BlockCsr::new(&[&self.m, &self.k])
            };
        }
        self.dt = dt;
        Ok(())
    }

    /// a = M^-1 r: the acceleration for the residual force r.
    fn set_acceleration(&mut self, mut r: Vec<f64>) -> Result<(), NewmarkError> {
        let mut mf = Cholesky::factor(&self.m)?;
        mf.solve_in_place(&mut r);
        if r.iter().any(|x| !x.is_finite()) {
            return Err(NewmarkError::NonFinite);
        }
        self.a = r;
        Ok(())
    }

    /// The acceleration consistent with the current u, v and load f:
    /// M a = f - C v - K u.
    pub fn initialise(&mut self, f: &[f64]) -> Result<(), NewmarkError> {
        let mut r = f.to_vec();
        self.c.mul_vec(&self.v, &mut self.tmp);
        axpy(-1.0, &self.tmp, &mut r);
        self.k.mul_vec(&self.u, &mut self.tmp);
        axpy(-1.0, &self.tmp, &mut r);
        self.set_acceleration(r)
    }

    /// One step of length `self.dt` to the load `f` at the step's end.
    pub fn step(&mut self, f: &[f64]) -> Result<(), NewmarkError> {
        self.step_with_mass_load(f, &[])
    }

    /// One step to the load `f + M g` (`g` empty: none): an inertial load
    /// `M g` shares the step's own mass product instead of taking another.
    pub fn step_with_mass_load(&mut self, f: &[f64], g: &[f64]) -> Result<(), NewmarkError> {
        let n = self.n();
        let [a0, a1, a2, a3, a4, a5] = coefficients(self.params, self.dt);
        let (alpha, beta) = self.rayleigh;
        // rhs = f + M (a0 u + a2 v + a3 a + g) + C (a1 u + a4 v + a5 a),
        // C = alpha M + beta K (Eq. 15): the alpha part joins the mass
        // product, the beta part is a product with K.
        let xc = |i: usize| a1 * self.u[i] + a4 * self.v[i] + a5 * self.a[i];
        let mut xm = std::mem::take(&mut self.tmp);
        for (i, x) in xm.iter_mut().enumerate() {
            *x = a0 * self.u[i] + a2 * self.v[i] + a3 * self.a[i];
            if !g.is_empty() {
                *x += g[i];
            }
            if alpha != 0.0 && (beta == 0.0 || self.blocks.is_some()) {
                *x += alpha * xc(i);
            }
        }
        let mut rhs = std::mem::take(&mut self.rhs);
        match &self.blocks {
            Some(b) if beta != 0.0 => {
                let z: Vec<f64> = (0..n).map(|i| beta * xc(i)).collect();
                b.mul_add(&[&xm, &z], f, &mut rhs);
            }
            Some(b) => b.mul_add(&[&xm], f, &mut rhs),
            None => {
                self.m.mul_vec(&xm, &mut rhs);
                axpy(1.0, f, &mut rhs);
                if beta != 0.0 {
                    let mut w = vec![0.0; n];
                    let z: Vec<f64> = (0..n).map(xc).collect();
                    self.c.mul_vec(&z, &mut w);
                    axpy(1.0, &w, &mut rhs);
                }
            }
        }
        self.tmp = xm;
        let solved = self.solve_effective(&mut rhs);
        if let Err(e) = solved {
            self.rhs = rhs;
            return Err(e);
        }
        let u_new = &rhs;
        let (g, dt) = (self.params.gamma, self.dt);
        for (((u, v), a), un) in self
            .u
            .iter_mut()
            .zip(&mut self.v)
            .zip(&mut self.a)
            .zip(u_new)
        {
            let a_new = a0 * (un - *u) - a2 * *v - a3 * *a;
            *v += dt * ((1.0 - g) * *a + g * a_new);
            *a = a_new;
            *u = *un;
        }
        self.rhs = rhs;
        Ok(())
    }

    /// Overwrites the right-hand side `b` with the solution of the
    /// effective system (the factor, or BiCGSTAB from the last u).
    fn solve_effective(&mut self, b: &mut [f64]) -> Result<(), NewmarkError> {
        match &mut self.factor {
            Some(fac) => {
                fac.solve_in_place(b);
                self.last_iterations = 0;
            }
            None => {
                let rhs = b.to_vec();
                b.copy_from_slice(&self.u);
                let n = self.k.n;
                let (it, ok) = bicgstab(&self.keff, &rhs, b, 1e-12, 10 * n + 100);
                self.last_iterations = it;
                if !ok {
                    return Err(NewmarkError::NotConverged { iterations: it });
                }
            }
        }
        if b.iter().any(|x| !x.is_finite()) {
            return Err(NewmarkError::NonFinite);
        }
        Ok(())
    }

    /// Kinetic and strain energy, 1/2 v'Mv and 1/2 u'Ku (J).
    pub fn energy(&self) -> (f64, f64) {
        (
            0.5 * self.m.quad_form(&self.v),
            0.5 * self.k.quad_form(&self.u),
        )
    }

    /// Factorises `a` into the cached tangent factor (reusing its analysis
    /// when the pattern is the same) and solves a x = b in place.
    fn tangent_solve(&mut self, a: &Csr, b: &mut [f64]) -> Result<(), NewmarkError> {
        let reused = match &mut self.tangent_factor {
            Some(f) if f.n() == a.n => f.refactor(a).is_ok(),
            _ => false,
        };
        if !reused {
            self.tangent_factor = Some(Cholesky::factor(a)?);
        }
        if let Some(f) = &mut self.tangent_factor {
            f.solve_in_place(b);
        }
        if b.iter().any(|x| !x.is_finite()) {
            return Err(NewmarkError::NonFinite);
        }
        Ok(())
    }

    /// One step of a geometrically nonlinear structure, M a + C v +
    /// f_int(u) = f at the step's end, by Newton iterations on u with the
    /// Newmark relations for a and v; each iteration reassembles the
    /// tangent and factorises K_t + a0 M + a1 C. Starts from the last
    /// step's u. Returns the iterations taken (also in `last_iterations`).
    pub fn step_nonlinear(
        &mut self,
        f: &[f64],
        internal: &mut Internal,
        newton: NewtonSettings,
    ) -> Result<usize, NewmarkError> {
        let n = self.n();
        let [a0, a1, a2, a3, ..] = coefficients(self.params, self.dt);
        let (g, dt) = (self.params.gamma, self.dt);
        let damped = self.rayleigh != (0.0, 0.0);
        let mut u = self.u.clone();
        let (mut acc, mut vel) = (vec![0.0; n], vec![0.0; n]);
        let (mut ma, mut cv) = (vec![0.0; n], vec![0.0; n]);
        let mut last = f64::NAN;
        for it in 0..=newton.max_iterations {
            for i in 0..n {
                acc[i] = a0 * (u[i] - self.u[i]) - a2 * self.v[i] - a3 * self.a[i];
                vel[i] = self.v[i] + dt * ((1.0 - g) * self.a[i] + g * acc[i]);
            }
            let (fint, kt) = internal(&u, it < newton.max_iterations);
            self.m.mul_vec(&acc, &mut ma);
            if damped {
                self.c.mul_vec(&vel, &mut cv);
            }
            let mut r: Vec<f64> = (0..n).map(|i| f[i] - ma[i] - cv[i] - fint[i]).collect();
            let scale = norm(f).max(norm(&fint)).max(norm(&ma)).max(norm(&cv));
            let res = norm(&r);
            if !res.is_finite() {
                return Err(NewmarkError::NonFinite);
            }
            if res <= newton.tolerance * scale {
                self.u = u;
                self.v = vel;
                self.a = acc;
                self.last_iterations = it;
                return Ok(it);
            }
            last = res / scale;
            if it == newton.max_iterations {
                break;
            }
            let kt = kt.expect("the tangent was asked for");
            let mut keff = Csr::linear_combination(1.0, &kt, a0, &self.m);
            if damped {
                keff = Csr::linear_combination(1.0, &keff, a1, &self.c);
            }
            self.tangent_solve(&keff, &mut r)?;
            axpy(1.0, &r, &mut u);
        }
        Err(NewmarkError::NewtonNotConverged {
            iterations: newton.max_iterations,
            residual: last,
            tolerance: newton.tolerance,
        })
    }

    /// The acceleration of a nonlinear structure at the current u and v:
    /// M a = f - C v - f_int(u).
    pub fn initialise_nonlinear(
        &mut self,
        f: &[f64],
        internal: &mut Internal,
    ) -> Result<(), NewmarkError> {
        let (fint, _) = internal(&self.u, false);
        let mut r: Vec<f64> = f.iter().zip(&fint).map(|(a, b)| a - b).collect();
        self.c.mul_vec(&self.v, &mut self.tmp);
        axpy(-1.0, &self.tmp, &mut r);
        self.set_acceleration(r)
    }

    /// Static equilibrium f_int(u) = f of a nonlinear structure, as the
    /// state (v = a = 0): Newton iterations with the load applied in
    /// increments, the first the whole load; an increment whose iterations
    /// fail is halved (down to 1/4096 of the load), one that converges is
    /// followed by one twice as large. Returns the total iterations.
    pub fn solve_static_nonlinear(
        &mut self,
        f: &[f64],
        internal: &mut Internal,
        newton: NewtonSettings,
    ) -> Result<usize, NewmarkError> {
        let (mut lambda, mut step, mut total) = (0.0f64, 1.0f64, 0);
        let mut u = self.u.clone();
        while lambda < 1.0 {
            let target = (lambda + step).min(1.0);
            let load: Vec<f64> = f.iter().map(|x| target * x).collect();
            match self.newton_static(&u, &load, internal, newton) {
                Ok((un, it)) => {
                    u = un;
                    lambda = target;
                    total += it;
                    step = (2.0 * step).min(1.0);
                }
                Err(e) => {
                    step *= 0.5;
                    if step < 1.0 / 4096.0 {
                        return Err(e);
                    }
                }
            }
        }
        self.u = u;
        self.v.iter_mut().for_each(|x| *x = 0.0);
        self.a.iter_mut().for_each(|x| *x = 0.0);
        Ok(total)
    }

    /// Newton iterations on f_int(u) = load from u0.
    fn newton_static(
        &mut self,
        u0: &[f64],
        load: &[f64],
        internal: &mut Internal,
        newton: NewtonSettings,
    ) -> Result<(Vec<f64>, usize), NewmarkError> {
        let mut u = u0.to_vec();
        let mut last = f64::NAN;
        for it in 0..=newton.max_iterations {
            let (fint, kt) = internal(&u, it < newton.max_iterations);
            let mut r: Vec<f64> = load.iter().zip(&fint).map(|(a, b)| a - b).collect();
            let scale = norm(load).max(norm(&fint));
            let res = norm(&r);
            if !res.is_finite() {
                return Err(NewmarkError::NonFinite);
            }
            if res <= newton.tolerance * scale {
                return Ok((u, it));
            }
            last = res / scale;
            if it == newton.max_iterations {
                break;
            }
            let kt = kt.expect("the tangent was asked for");
            self.tangent_solve(&kt, &mut r)?;
            axpy(1.0, &r, &mut u);
        }
        Err(NewmarkError::NewtonNotConverged {
            iterations: newton.max_iterations,
            residual: last,
            tolerance: newton.tolerance,
        })
    }

    /// Kinetic energy 1/2 v'Mv (J).
    pub fn kinetic_energy(&self) -> f64 {
        0.5 * self.m.quad_form(&self.v)
    }

    /// Static equilibrium K u = f, as the state (v = a = 0).
    pub fn solve_static(&mut self, f: &[f64]) -> Result<(), NewmarkError> {
        let mut kf = Cholesky::factor(&self.k)?;
        let mut u = f.to_vec();
        kf.solve_in_place(&mut u);
        if u.iter().any(|x| !x.is_finite()) {
            return Err(NewmarkError::NonFinite);
        }
        self.u = u;
        self.v.iter_mut().for_each(|x| *x = 0.0);
        self.a.iter_mut().for_each(|x| *x = 0.0);
        Ok(())
    }
}
