//! The whole simulation state in one value: the fluid, the structures, the
//! clock, the time control, the probes, the wave maker and the counters.
//! Checkpoints, restarts and determinism rest on everything living here.

use crate::body::Body;
use crate::case::{build_body, Case, CaseError};
use crate::checkpoint;
use crate::comm::Comm;
use crate::coupling::{self, Coupling, InterfaceLoads};
use crate::domain::{self, Partition, Slabs};
use crate::fluid::{Fluid, FluidParams, StepError, StepReport};
use crate::particles::Kind;
use crate::pressure::{OneRank, SolveReport};
use crate::scene::Scene;
use crate::vector::Vector;
use crate::waves::WaveMaker;
use std::path::Path;

/// How dt is chosen.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub enum TimeControl {
    Fixed(f64),
    /// dt = courant dp / u_max, at most dt_max.
    Courant {
        courant: f64,
        dt_max: f64,
    },
}

#[derive(Clone, Debug)]
pub struct ProbePoint<const D: usize> {
    pub name: String,
    pub point: Vector<D>,
}

#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct Counters {
    /// Index of the next frame; frame k is written at t = k * output_interval.
    pub next_frame: u64,
    pub ppe_solves: u64,
    pub ppe_iterations: u64,
    pub ppe_unconverged: u64,
    /// Steps in a row (up to the last) whose PPE missed its tolerance.
    pub ppe_misses_in_a_row: u64,
    /// Steps redone as shorter ones after numerical trouble.
    pub retried_steps: u64,
    pub collisions: u64,
    pub max_courant: f64,
}

#[derive(Clone, Debug)]
pub struct Simulation<const D: usize> {
    /// The fluid; `None` in a structure-only case.
    pub fluid: Option<Fluid<D>>,
    /// The structures, in case order.
    pub bodies: Vec<Body>,
    pub time: f64,
    pub step: u64,
    /// The step the next call to [`Simulation::advance`] takes.
    pub dt: f64,
    pub control: TimeControl,
    pub end_time: f64,
    pub output_interval: f64,
    pub probe_every: usize,
    pub probes: Vec<ProbePoint<D>>,
    pub counters: Counters,
    /// Free-fall speed estimate sqrt(2 g H) + initial speed (m/s).
    pub speed_estimate: f64,
    /// The serial staggered scheme's state (cases with fluid and bodies).
    pub coupling: Coupling,
    /// The piston wave maker, driving one of `bodies`.
    pub wave_maker: Option<WaveMaker>,
    /// `mps.ppe_miss_limit`: PPE misses in a row that stop a step.
    pub ppe_miss_limit: u64,
    /// `simulation.retries`: halvings of a troubled step before a stop.
    pub retries: u32,
    /// The decomposition of an MPI run (issue 10): the fluid holds this
    /// rank's particles and its ghosts. `None` in one process.
    pub slabs: Option<Slabs<D>>,
    /// The whole domain's particle counts (fluid, wall, dummy) when
    /// decomposed.
    whole_counts: [usize; 3],
}

/// The added-mass warnings' further fix for an elastic body: its
/// element-scale modes, excited by the wall pressures' noise, ring
/// undamped with the average-acceleration Newmark step
/// (cases/moored-platform.toml).
fn elastic_fix(b: &Body) -> &'static str {
    match &b.elastic {
        Some(e) if e.newmark.params.gamma <= 0.5 => {
            "; for an elastic body also numerical dissipation in its Newmark step ([[bodies]] newmark = \
             { beta = 0.3025, gamma = 0.6 })"
        }
        _ => "",
    }
}

fn coupling_gravity<const D: usize>(g: &Vector<D>) -> nalgebra::Vector3<f64> {
    let mut o = nalgebra::Vector3::zeros();
    o.as_mut_slice()[..D].copy_from_slice(g.as_slice());
    o
}

/// Sets the wave maker's body for a structural step from t to t + dt.
fn drive(w: &Option<WaveMaker>, bodies: &mut [Body], t: f64, dt: f64) {
    if let Some(w) = w {
        w.drive(&mut bodies[w.body], t, dt);
    }
}

fn vec_of<const D: usize>(v: &[f64]) -> Vector<D> {
    Vector::<D>::from_fn(|a, _| v[a])
}

impl<const D: usize> Simulation<D> {
    /// The initial state of a validated case.
    pub fn from_case(case: &Case, path: &Path) -> Result<Self, CaseError> {
        assert_eq!(case.simulation.dimension, D);
        let s = &case.simulation;
        let g = vec_of::<D>(&case.gravity());
        let (fluid, control, dt, speed_estimate) = if case.has_fluid() {
            let (f, c, dt, u) = Self::fluid_of(case, path)?;
            (Some(f), c, dt, u)
        } else {
            let dt = s.dt.expect("validated: a structure-only case has dt");
            (None, TimeControl::Fixed(dt), dt, 0.0)
        };
        let mut g3 = nalgebra::Vector3::zeros();
        g3.as_mut_slice()[..D].copy_from_slice(g.as_slice());
        let bodies = case
            .bodies
            .iter()
            .enumerate()
            .map(|(k, b)| build_body(b, k, D, g3, dt, path))
            .collect::<Result<Vec<_>, _>>()?;
        let mut fluid = fluid;
        let mut bodies = bodies;
        let mut warnings = Vec::new();
        if let Some(f) = &mut fluid {
            warnings = coupling::attach(f, &mut bodies, &case.bodies, case.dp(), path)?;
            if case.coupling.one_sided_walls {
                for b in &bodies {
                    coupling::set_faces(f, b);
                }
            }
        }
        let cp = &case.coupling;
        let wave_maker = case.wave_maker.as_ref().and_then(|w| {
            let body = case.bodies.iter().position(|b| b.name == w.body)?;
            Some(WaveMaker {
                body,
                law: w.law(g.norm()),
                start_time: w.start_time,
                x0: bodies[body].rigid.position.x,
            })
        });
        Ok(Simulation {
            fluid,
            bodies,
            time: 0.0,
            step: 0,
            dt,
            control,
            end_time: s.end_time,
            output_interval: s.output_interval,
            probe_every: s.probe_every,
            probes: case
                .probes
                .iter()
                .map(|p| ProbePoint {
                    name: p.name.clone(),
                    point: vec_of::<D>(&p.point),
                })
                .collect(),
            counters: Counters::default(),
            speed_estimate,
            coupling: Coupling {
                warnings,
                ..Coupling::new(cp)
            },
            wave_maker,
            ppe_miss_limit: case.mps.ppe_miss_limit,
            retries: s.retries,
            slabs: None,
            whole_counts: [0; 3],
        })
    }

    /// The fluid of a case, its time control, first dt and speed estimate.
    fn fluid_of(case: &Case, path: &Path) -> Result<(Fluid<D>, TimeControl, f64, f64), CaseError> {
        let mut scene = Scene::<D>::build(case, path)?;
        scene.particles.shrink_to_fit();
        let s = &case.simulation;
        let dp = case.dp();
        let m = &case.mps;
        let g = vec_of::<D>(&case.gravity());
        let params = FluidParams {
            l0: dp,
            density: case.fluid.density,
            viscosity: case.fluid.kinematic_viscosity,
            gravity: g,
            gamma: m.gamma,
            beta: m.surface_beta,
            alpha: m.surface_alpha,
            collision_distance: m.collision_distance,
            collision_coefficient: m.collision_coefficient,
            ppe_tolerance: m.ppe_tolerance,
            ppe_max_iterations: m.ppe_max_iterations,
            clamp_negative_pressure: m.clamp_negative_pressure,
            gradient: m.gradient,
            ppe_solver: m.ppe_solver,
            ppe_upper_triangle: m.ppe_upper_triangle,
            void_dirichlet: m.void_dirichlet,
            free_surface: m.free_surface,
            dry_walls: m.dry_walls,
        };
        let v0 = scene
            .particles
            .vel
            .iter()
            .map(|v| v.norm())
            .fold(0.0f64, f64::max);
        // A body's initial (or prescribed) speed: the wedge enters at 30 m/s.
        let vb = case
            .bodies
            .iter()
            .filter_map(|b| b.velocity.as_ref())
            .map(|v| v.iter().map(|c| c * c).sum::<f64>().sqrt())
            .fold(0.0f64, f64::max);
        // A solitary wave maker's largest speed, c A / (H + A) (Eq. 31).
        let vw = case
            .wave_maker
            .as_ref()
            .map_or(0.0, |w| match w.law(g.norm()) {
                crate::waves::Law::Solitary(s) => s.c * s.amplitude / (s.depth + s.amplitude),
                crate::waves::Law::Regular(r) => 0.5 * r.stroke * r.omega,
            });
        let speed_estimate = (2.0 * g.norm() * scene.fluid_height).sqrt() + v0.max(vb).max(vw);
        let (control, dt) = match (s.dt, s.courant) {
            (Some(dt), _) => {
                let c = speed_estimate * dt / dp;
                if c > m.courant_max {
                    let limit = m.courant_max * dp / speed_estimate;
                    return Err(CaseError {
                        file: path.to_owned(),
                        field: "simulation.dt".into(),
                        message: format!(
                            "dt = {dt} s gives a Courant number u dt / dp = {c:.3} with the speed estimate \
                             u = sqrt(2 g H) + initial speed = {speed_estimate:.3} m/s, above mps.courant_max = {}: \
                             use dt <= {limit:.3e} s ({:.0} % smaller), or `courant = 0.2` for an adaptive step",
                            m.courant_max,
                            100.0 * (1.0 - limit / dt)
                        ),
                    });
                }
                (TimeControl::Fixed(dt), dt)
            }
            (None, Some(c)) => {
                let dt_max = s.dt_max.unwrap_or(s.output_interval.min(0.1 * s.end_time));
                let dt = if speed_estimate > 0.0 {
                    (c * dp / speed_estimate).min(dt_max)
                } else {
                    dt_max
                };
                (TimeControl::Courant { courant: c, dt_max }, dt)
            }
            (None, None) => unreachable!("validated"),
        };
        let re = m.re_density * dp;
        let re_lap = case.re_laplacian() * dp;
        let mut fluid = Fluid::new(scene.particles, params, re, re_lap, scene.lo, scene.hi);
        fluid.damping = crate::damping::zones_of(&case.damping_zones);
        Ok((fluid, control, dt, speed_estimate))
    }

    /// Turns the one-sided wall faces with the bodies' state (after a
    /// restore; the steps turn them as the bodies move).
    pub(crate) fn turn_faces(&mut self) {
        if let Some(f) = &mut self.fluid {
            if f.has_faces() {
                for b in &self.bodies {
                    coupling::set_faces(f, b);
                }
            }
        }
    }

    /// The fluid of a case that has one (bench scenes, tests).
    pub fn fluid(&self) -> &Fluid<D> {
        self.fluid.as_ref().expect("this simulation has fluid")
    }

    pub fn fluid_mut(&mut self) -> &mut Fluid<D> {
        self.fluid.as_mut().expect("this simulation has fluid")
    }

    /// Time of frame k.
    pub fn frame_time(&self, k: u64) -> f64 {
        k as f64 * self.output_interval
    }

    /// Is a frame due at the current time?
    pub fn frame_due(&self) -> bool {
        self.time >= self.frame_time(self.counters.next_frame) - 1e-9 * self.dt.max(1e-12)
    }

    pub fn finished(&self) -> bool {
        self.time >= self.end_time - 1e-9 * self.dt
    }

    /// The length of the next step: dt, except near the end time, which is
    /// met without a sliver of a step. The number-density term of Eq. 8
    /// scales as 1/dt^2, so a step much shorter than its predecessors would
    /// turn a small density error into a pressure spike: the last stretch
    /// shorter than 1.5 dt is split into two equal steps of at least dt/2.
    /// A rest within rounding of dt (the clock summed from many steps of
    /// dt falls short of a multiple of it by ~1e-13 s) is one step of dt:
    /// two halves there gave still water a +70 % pressure spike at its
    /// last step (tests/stability.rs).
    pub fn step_length(&self) -> f64 {
        let rest = self.end_time - self.time;
        if rest <= self.dt * (1.0 + 1e-6) {
            rest.max(1e-3 * self.dt)
        } else if rest < 1.5 * self.dt {
            0.5 * rest
        } else {
            self.dt
        }
    }

    /// One step; the clock, counters and next dt follow.
    pub fn advance(&mut self) -> Result<StepReport, StepError> {
        let dt = self.step_length();
        let implicit =
            self.fluid.is_some() && !self.bodies.is_empty() && self.coupling.iterations > 1;
        let rep = match &mut self.fluid {
            _ if implicit => self.implicit_step(dt)?,
            Some(f) => match &mut self.slabs {
                Some(s) => f.step_in(dt, s)?,
                None => f.step(dt)?,
            },
            None => StepReport {
                ppe: SolveReport {
                    iterations: 0,
                    relative_residual: 0.0,
                    converged: true,
                },
                max_speed: 0.0,
                collisions: 0,
                surface_particles: 0,
            },
        };
        if self.fluid.is_some() {
            let c = &mut self.counters;
            c.ppe_misses_in_a_row = if rep.ppe.converged {
                0
            } else {
                c.ppe_misses_in_a_row + 1
            };
            if self.ppe_miss_limit > 0 && c.ppe_misses_in_a_row >= self.ppe_miss_limit {
                return Err(StepError::PpeMissed {
                    steps: c.ppe_misses_in_a_row,
                    iterations: rep.ppe.iterations,
                    residual: rep.ppe.relative_residual,
                });
            }
        }
        if implicit {
            // Structures and fluid advanced together above.
        } else if self.fluid.is_some() && !self.bodies.is_empty() {
            self.coupled_structures(dt)?;
        } else {
            drive(&self.wave_maker, &mut self.bodies, self.time, dt);
            for b in &mut self.bodies {
                let zero = nalgebra::Vector3::zeros();
                b.step(self.time, dt, (zero, zero))
                    .map_err(|e| StepError::Structure(e.to_string()))?;
            }
        }
        self.time += dt;
        self.step += 1;
        let c = &mut self.counters;
        let Some(fluid) = &self.fluid else {
            return Ok(rep);
        };
        c.ppe_solves += 1;
        c.ppe_iterations += rep.ppe.iterations as u64;
        c.ppe_unconverged += u64::from(!rep.ppe.converged);
        c.collisions += rep.collisions as u64;
        let l0 = fluid.params.l0;
        let courant = rep.max_speed * dt / l0;
        c.max_courant = c.max_courant.max(courant);
        if let TimeControl::Courant { courant, dt_max } = self.control {
            let u = rep.max_speed.max(1e-12);
            // Grow at most 20 % a step so a calm start cannot jump to dt_max.
            self.dt = (courant * l0 / u).min(dt_max).min(1.2 * self.dt);
        }
        Ok(rep)
    }

    /// One fluid step and one structural step of length `dt`, iterated
    /// to a common interface (sub-iterations, `coupling.iterations` > 1):
    /// from the state at t, the structures step under trial loads F_i,
    /// their boundary particles move, the fluid steps, and the loads
    /// measured on the new configuration give the residual r_i = F~_i -
    /// F_i. The trial loads follow Aitken's relaxation, F_{i+1} = F_i +
    /// w_i r_i with w_i = -w_{i-1} r_{i-1}.(r_i - r_{i-1}) / |r_i -
    /// r_{i-1}|^2 (w_0 = `coupling.relaxation`), until |r_i| <= tolerance
    /// |F~_i| (forces and moments in N and N m; a floor of the bodies'
    /// weight keeps the test meaningful near zero load). The first trial
    /// is the previous step's loads. The remedy for the added-mass
    /// instability of the explicit scheme, at one fluid step per
    /// sub-iteration.
    fn implicit_step(&mut self, dt: f64) -> Result<StepReport, StepError> {
        let fluid0 = self.fluid.take().expect("a coupled case has fluid");
        let bodies0 = self.bodies.clone();
        let dp = fluid0.params.l0;
        let rho = fluid0.params.density;
        let g = coupling_gravity(&fluid0.params.gravity);
        let face = self.coupling.face_pressure;
        let floor = bodies0
            .iter()
            .map(|b| b.rigid.mass * g.norm())
            .sum::<f64>()
            .max(1e-12);
        // Trial loads per body (flat), from the last step's.
        let mut trial: Vec<Vec<f64>> = bodies0
            .iter()
            .map(
                |b| match b.boundary.as_ref().and_then(|bd| bd.used.as_ref()) {
                    Some(l) => l.flat(),
                    None => {
                        let n = b.elastic.as_ref().map_or(0, |e| e.model.n_nodes());
                        vec![0.0; 6 + 6 * n]
                    }
                },
            )
            .collect();
        let (max_it, tol) = (self.coupling.iterations, self.coupling.tolerance);
        let mut omega = self.coupling.relaxation;
        let mut prev: Option<Vec<f64>> = None;
        let t = self.time;
        let slabs0 = self.slabs.take();
        let mut one = OneRank;
        for it in 0..max_it {
            let mut fluid = fluid0.clone();
            let mut bodies = bodies0.clone();
            let mut slabs = slabs0.clone();
            let part: &mut dyn Partition<D> = match &mut slabs {
                Some(s) => s,
                None => &mut one,
            };
            drive(&self.wave_maker, &mut bodies, t, dt);
            for (b, f) in bodies.iter_mut().zip(&trial) {
                let external = if b.boundary.is_some() {
                    coupling::apply_loads(b, InterfaceLoads::from_flat(f))
                } else {
                    Default::default()
                };
                b.step(t, dt, external)
                    .map_err(|e| StepError::Structure(e.to_string()))?;
                coupling::move_boundary_in(&mut fluid, b, dt, part);
            }
            let rep = match fluid.step_in(dt, part) {
                Ok(r) => r,
                Err(e) => {
                    self.slabs = slabs0;
                    return Err(e);
                }
            };
            coupling::accumulate_in(&fluid, &mut bodies, part, self.coupling.wall_pressure);
            let mut r = Vec::new();
            let (mut rn, mut fnorm) = (0.0, 0.0);
            let mut measured = Vec::new();
            for (b, f) in bodies.iter_mut().zip(&trial) {
                let new = coupling::measure_loads(b, dp, rho, g, face)
                    .map_or_else(|| vec![0.0; f.len()], |l| l.flat());
                for (x, y) in new.iter().zip(f) {
                    r.push(x - y);
                    rn += (x - y) * (x - y);
                    fnorm += x * x;
                }
                measured.push(new);
            }
            let rel = rn.sqrt() / fnorm.sqrt().max(floor);
            if rel <= tol || it + 1 == max_it {
                let c = &mut self.coupling;
                c.sub_iterations += it as u64 + 1;
                c.unconverged += u64::from(rel > tol);
                c.structural_steps += 1;
                // The next step starts from the loads measured last.
                for (b, m) in bodies.iter_mut().zip(&measured) {
                    if let Some(bd) = &mut b.boundary {
                        bd.used = Some(InterfaceLoads::from_flat(m));
                    }
                }
                self.fluid = Some(fluid);
                self.bodies = bodies;
                self.slabs = slabs;
                return Ok(rep);
            }
            if let Some(p) = &prev {
                let (mut num, mut den) = (0.0, 0.0);
                for (ri, pi) in r.iter().zip(p) {
                    num += pi * (ri - pi);
                    den += (ri - pi) * (ri - pi);
                }
                if den > 0.0 {
                    omega = (-omega * num / den).clamp(1e-3, 1.0);
                }
            }
            let mut k = 0;
            for f in &mut trial {
                for x in f.iter_mut() {
                    *x += omega * r[k];
                    k += 1;
                }
            }
            prev = Some(r);
        }
        unreachable!("the loop returns at its last iteration")
    }

    /// The structural side of the serial staggered scheme (Fig. 3), after
    /// a fluid step of length `dt` from `self.time`: the wall pressures are
    /// summed; every k-th fluid step (and at the end) the structures take
    /// one step over the k fluid steps under the averaged pressures (Eqs.
    /// 23-24) and their boundary particles move.
    fn coupled_structures(&mut self, dt: f64) -> Result<(), StepError> {
        let fluid = self.fluid.as_mut().expect("a coupled case has fluid");
        let mut one = OneRank;
        let part: &mut dyn Partition<D> = match &mut self.slabs {
            Some(s) => s,
            None => &mut one,
        };
        coupling::accumulate_in(fluid, &mut self.bodies, part, self.coupling.wall_pressure);
        let c = &mut self.coupling;
        c.count += 1;
        c.elapsed += dt;
        let end = self.time + dt >= self.end_time - 1e-9 * dt;
        if c.count < c.substeps && !end {
            return Ok(());
        }
        let dts = c.elapsed;
        let t0 = self.time + dt - dts;
        c.count = 0;
        c.elapsed = 0.0;
        c.structural_steps += 1;
        let dp = fluid.params.l0;
        let rho = fluid.params.density;
        let g = coupling_gravity(&fluid.params.gravity);
        drive(&self.wave_maker, &mut self.bodies, t0, dts);
        for b in &mut self.bodies {
            let external = coupling::fluid_loads(b, dp, rho, g, c.face_pressure, c.relaxation);
            let weight = b.rigid.mass * g.norm();
            let flips = b.boundary.as_mut().map_or(0, |bd| bd.force_flips(weight));
            // Three flips in a row: warn once per episode.
            if c.growth_warning > 0.0 && flips == 3 {
                c.warning_count += 1;
                if c.warnings.len() < 20 {
                    c.warnings.push(format!(
                        "warning: t = {:.6} s: body `{}`: the fluid force flips back and forth by more than half \
                         the body's weight from one structural step to the next: the added-mass instability of \
                         the weak coupling (a light structure); set [coupling] iterations = 10 (sub-iterations) \
                         or relaxation = 0.1{}",
                        t0 + dts,
                        b.name,
                        elastic_fix(b)
                    ));
                }
            }
            let before = b.boundary.as_ref().map_or(0.0, |bd| bd.max_speed);
            b.step(t0, dts, external)
                .map_err(|e| StepError::Structure(e.to_string()))?;
            let after = coupling::move_boundary_in(fluid, b, dts, part);
            // Added-mass instability: the structure's speed jumping by a
            // large factor from one structural step to the next.
            let floor = 1e-3 * dp / dts;
            if c.growth_warning > 0.0
                && after > floor
                && after > c.growth_warning * before.max(floor)
            {
                c.warning_count += 1;
                if c.warnings.len() < 20 {
                    c.warnings.push(format!(
                        "warning: t = {:.6} s: body `{}`: boundary speed grew from {before:.3e} to {after:.3e} m/s \
                         in one structural step (factor > {}): a possible added-mass instability of the \
                         weak coupling; try [coupling] iterations = 10 (sub-iterations) or relaxation = 0.1{}",
                        t0 + dts,
                        b.name,
                        c.growth_warning,
                        elastic_fix(b)
                    ));
                }
            }
        }
        Ok(())
    }

    pub fn mean_ppe_iterations(&self) -> f64 {
        if self.counters.ppe_solves == 0 {
            0.0
        } else {
            self.counters.ppe_iterations as f64 / self.counters.ppe_solves as f64
        }
    }

    /// Pressure at each probe (Pa): the fluid probes, then the bodies'
    /// pressure probes ([`Simulation::probe_names`] order).
    /// Collective when decomposed: each probe is read on the rank whose
    /// slab holds its point (its ghosts cover the kernel's reach).
    pub fn probe_values(&self) -> Vec<f64> {
        match &self.fluid {
            Some(f) => {
                let mine = |x: &Vector<D>| {
                    self.slabs
                        .as_ref()
                        .is_none_or(|s| s.owner_of(x[0]) == s.rank())
                };
                let mut v: Vec<f64> = self
                    .probes
                    .iter()
                    .map(|p| {
                        if mine(&p.point) {
                            f.probe_pressure(&p.point)
                        } else {
                            0.0
                        }
                    })
                    .collect();
                if let Some(s) = &self.slabs {
                    s.comm().sum(&mut v);
                }
                let one = OneRank;
                let part: &dyn Partition<D> = match &self.slabs {
                    Some(s) => s,
                    None => &one,
                };
                v.extend(coupling::probe_pressures_in(f, &self.bodies, part));
                v
            }
            None => Vec::new(),
        }
    }

    /// The columns of probes.csv after `t`.
    pub fn probe_names(&self) -> Vec<String> {
        let mut v: Vec<String> = self.probes.iter().map(|p| p.name.clone()).collect();
        for b in &self.bodies {
            if let Some(bd) = &b.boundary {
                v.extend(bd.probes.iter().map(|p| p.0.clone()));
            }
        }
        v
    }

    /// Particle counts: fluid, wall, dummy (of the whole domain).
    pub fn counts(&self) -> [usize; 3] {
        if self.slabs.is_some() {
            return self.whole_counts;
        }
        let Some(f) = &self.fluid else {
            return [0; 3];
        };
        let p = &f.particles;
        [
            p.count(Kind::Fluid),
            p.count(Kind::Wall),
            p.count(Kind::Dummy),
        ]
    }

    /// Spreads the fluid over the ranks of `comm` (issue 10): every rank
    /// holds the same whole state (the case just built, or a checkpoint
    /// read) and keeps its slab and its ghosts. The structures stay whole
    /// on every rank: each rank sums the wall pressures of the boundary
    /// particles it owns, the sums are added over the ranks, and every
    /// rank steps the same structures from the same loads to the same
    /// bits (in place of a reduce to one rank and a broadcast back).
    pub fn distribute(&mut self, comm: Box<dyn Comm>) -> Result<(), String> {
        if comm.size() == 1 {
            return Ok(());
        }
        self.whole_counts = self.counts();
        let Some(fluid) = &mut self.fluid else {
            return Err("a structure-only case has no fluid to decompose".into());
        };
        // The ranks' PPE coarse level: cells of 8 spacings.
        fluid.ppe.coarse.size = domain::COARSE_SPACINGS * fluid.params.l0;
        let mut slabs = Slabs::for_fluid(comm, fluid);
        slabs.split(&mut fluid.particles);
        fluid.invalidate();
        self.slabs = Some(slabs);
        Ok(())
    }

    /// The state at a retry window's start ([`crate::trouble::Retry`]) as
    /// bytes. In one process it is a checkpoint. Decomposed, it is this
    /// rank's own particles, packed as a migration packs them, followed by a
    /// checkpoint of the rest (clock, structures, coupling: the same on every
    /// rank). No rank talks to another here, so the window costs no traffic.
    pub fn snapshot(&mut self, h: &checkpoint::Header) -> Result<Vec<u8>, String> {
        let Some(slabs) = &self.slabs else {
            return checkpoint::encode(h, self).map_err(|e| e.to_string());
        };
        let fluid = self.fluid.as_ref().expect("a decomposed run has fluid");
        let own = domain::pack_owned(slabs, &fluid.particles);
        let mut out = (own.len() as u64).to_le_bytes().to_vec();
        out.extend_from_slice(&own);
        let rest = self.without_fluid(|s| checkpoint::encode(h, s));
        out.extend_from_slice(&rest.map_err(|e| e.to_string())?);
        Ok(out)
    }

    /// Runs `f` with the fluid set aside (a checkpoint of everything else).
    fn without_fluid<T>(&mut self, f: impl FnOnce(&mut Self) -> T) -> T {
        let fluid = self.fluid.take();
        let r = f(self);
        self.fluid = fluid;
        r
    }

    /// Back to a [`Simulation::snapshot`]. Decomposed, this is collective:
    /// the ranks gather every rank's own particles into the whole set, and
    /// each rank splits it anew (fresh cuts and ghosts), as `distribute`
    /// does. The trouble that calls for a rewind is agreed by all ranks
    /// ([`Partition::agree`]), so every rank calls this together.
    pub fn rewind(&mut self, bytes: &[u8]) -> Result<(), String> {
        if self.slabs.is_none() {
            return checkpoint::restore(bytes, self)
                .map(|_| ())
                .map_err(|e| e.to_string());
        }
        let n = bytes
            .get(..8)
            .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")) as usize)
            .filter(|&n| n <= bytes.len() - 8)
            .ok_or("a retry snapshot too short for its particles")?;
        let (own, rest) = bytes[8..].split_at(n);
        self.without_fluid(|s| checkpoint::restore(rest, s))
            .map_err(|e| e.to_string())?;
        let (Some(slabs), Some(fluid)) = (&mut self.slabs, &mut self.fluid) else {
            unreachable!("checked above: a decomposed run has slabs and fluid")
        };
        let parts = slabs.comm().all_gather(own.to_vec());
        fluid.particles = domain::whole_of(&parts);
        slabs.split(&mut fluid.particles);
        fluid.invalidate();
        self.turn_faces();
        Ok(())
    }

    /// Whether this process writes the run's files (rank 0, or the only one).
    pub fn is_root(&self) -> bool {
        self.slabs.as_ref().is_none_or(|s| s.rank() == 0)
    }

    /// Whether `flag` holds on any rank (collective when decomposed): the
    /// ranks agree on a signal or a wall-clock checkpoint.
    pub fn any_rank(&self, flag: bool) -> bool {
        match &self.slabs {
            Some(s) => {
                let mut v = [flag as u8 as f64];
                s.comm().max(&mut v);
                v[0] > 0.0
            }
            None => flag,
        }
    }

    /// Runs `f` on a state holding the whole domain's particles: in one
    /// process `self` itself; in a decomposed run (collective) rank 0 gets
    /// the particles of every rank, gathered in id order, and the other
    /// ranks get `None`. Frames and checkpoints are written through it, so
    /// they look the same whatever the number of ranks.
    pub fn on_whole<T>(&mut self, f: impl FnOnce(&mut Self) -> T) -> Option<T> {
        let Some(slabs) = self.slabs.take() else {
            return Some(f(self));
        };
        let local = self.fluid.take().expect("a decomposed run has fluid");
        let out = domain::gather(&slabs, &local.particles).map(|whole| {
            let (lo, hi) = local.grid.bounds();
            let mut view = Fluid::new(
                whole,
                local.params.clone(),
                local.ops.re,
                local.ops.re_lap,
                lo,
                hi,
            );
            view.damping = local.damping.clone();
            view.times = local.times;
            self.fluid = Some(view);
            let r = f(self);
            self.fluid = None;
            r
        });
        self.fluid = Some(local);
        self.slabs = Some(slabs);
        out
    }

    /// Estimated peak memory of a run (bytes): particle arrays, neighbour
    /// lists and the PPE matrix at the lattice neighbour count.
    pub fn memory_estimate(&self) -> usize {
        let Some(fluid) = &self.fluid else {
            return 0;
        };
        let n = fluid.particles.len();
        let l0 = fluid.params.l0;
        let r = fluid.ops.re.max(fluid.ops.re_lap) / l0;
        (n as f64 * bytes_per_particle(D, r, fluid.ppe.upper)) as usize
    }
}

/// Estimated peak bytes a particle costs in dimension `dim` with the
/// largest interaction radius `r` (in particle spacings): its neighbour
/// list (4 B) and its PPE row entries (a u32 column and an
/// [`crate::multigrid::Entry`] each; half of them if `upper`, the upper
/// triangle) at the lattice neighbour count, its arrays and scratch.
pub fn bytes_per_particle(dim: usize, r: f64, upper: bool) -> f64 {
    let ball = if dim == 2 {
        std::f64::consts::PI * r * r
    } else {
        4.0 / 3.0 * std::f64::consts::PI * r * r * r
    };
    // Per neighbour: its list entry and a PPE entry (half of one with the
    // upper triangle).
    let entry = crate::multigrid::ENTRY_BYTES as f64 / if upper { 2.0 } else { 1.0 };
    ball * (4.0 + entry) + (2 * 8 * dim + 18) as f64 * 2.0 + 80.0
}

/// The memory this machine has free for a run (bytes): `MemAvailable` of
/// /proc/meminfo; `None` where that cannot be read.
pub fn memory_available() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024.0)
}
