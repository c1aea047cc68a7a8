//! The MPS fractional step (Section 2.1): explicit viscosity and gravity,
//! the collision model, the pressure Poisson equation with the mixed source
//! term, and the pressure-gradient correction of velocity and position.

use crate::collision;
use crate::damping::{self, DampingZone};
use crate::domain::{Partition, Refresh};
use crate::neighbours::{Grid, NeighbourList};
use crate::operators::Operators;
use crate::particles::{Kind, Particles, NO_WALL};
use crate::pressure::{OneRank, Ppe, PpeSolver, SolveReport, WallFace, NOT_UNKNOWN};
use crate::reduce;
use crate::surface;
use crate::vector::Vector;
use rayon::prelude::*;
use std::time::Instant;

/// The physical and numerical constants of the fluid; every one is a case
/// setting, the defaults are the paper's.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct FluidParams<const D: usize> {
    /// Initial particle spacing l0 = dp (m).
    pub l0: f64,
    /// kg/m^3.
    pub density: f64,
    /// Kinematic viscosity (m^2/s).
    pub viscosity: f64,
    pub gravity: Vector<D>,
    /// Weight of the number-density term in Eq. 8 (paper: 0.01).
    pub gamma: f64,
    /// Eq. 10 threshold (paper: 0.8).
    pub beta: f64,
    /// Eq. 11 threshold (paper: 0.9).
    pub alpha: f64,
    /// Collision distance as a fraction of l0 (paper: 0.8).
    pub collision_distance: f64,
    /// Collision coefficient epsilon of Eqs. 12-13 (paper: 0.5).
    pub collision_coefficient: f64,
    /// Relative residual at which the PCG stops.
    pub ppe_tolerance: f64,
    pub ppe_max_iterations: usize,
    /// Negative pressures are set to zero before the gradient.
    pub clamp_negative_pressure: bool,
    /// Which pressure-gradient model moves the fluid.
    pub gradient: GradientModel,
    /// The preconditioner of the PPE's conjugate gradient.
    pub ppe_solver: PpeSolver,
    /// Store the PPE matrix as its upper triangle ([`Ppe::upper`]).
    pub ppe_upper_triangle: bool,
    /// Missing Laplacian neighbours count as void at p = 0 (see [`Ppe::void_n0`]).
    pub void_dirichlet: bool,
    /// The pressure condition at the free surface.
    #[serde(default)]
    pub free_surface: FreeSurface,
    /// Walls with no fluid within the Laplacian radius leave the PPE
    /// ([`surface::dry_walls`]); false solves every wall particle.
    #[serde(default = "yes")]
    pub dry_walls: bool,
}

fn yes() -> bool {
    true
}

/// The pressure condition at the free surface.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FreeSurface {
    /// Eqs. 10-11: surface particles are Dirichlet p = 0; missing Laplacian
    /// neighbours are void at p = 0 with `void_dirichlet`.
    #[default]
    Dirichlet,
    /// Surface particles are unknowns; the neighbours every particle lacks
    /// are ghosts whose pressure falls linearly to zero half a spacing above
    /// the top layer ([`surface::GhostTable`]). Not in the paper.
    Ghost,
}

/// The pressure-gradient model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GradientModel {
    /// Eq. 4 as printed: `(p_j + p_i)`. Its `2 p_i sum r_ij W / r^2` term
    /// pushes particles with an incomplete neighbourhood outwards with a
    /// force that grows as 1/dp where the pressure at the surface is not
    /// small (the dam-break toe): the surge front does not converge.
    Paper,
    /// Koshizuka & Oka (1996) [13]: `(p_j - p_min,i)` with `p_min,i` the
    /// smallest pressure among i and its neighbours; exact for a linear field
    /// on a lattice like Eq. 4, always repulsive, and convergent.
    Minimum,
    /// `(p_j + p_i - 2 p_min,i)`: Eq. 4 shifted by the neighbourhood minimum.
    /// Exact for a linear field on a lattice, always repulsive, keeps a
    /// regularising term twice as strong as `Minimum`'s; converges on the
    /// dam break like it, with a smaller hydrostatic shift.
    #[serde(rename = "minimum-symmetric")]
    MinimumSymmetric,
}

/// Wall-clock seconds spent in each phase, summed over steps.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct PhaseTimes {
    pub neighbours: f64,
    pub ppe_assembly: f64,
    pub ppe_solve: f64,
    pub rest: f64,
}

/// An id that no particle of this rank has (in `index_of_id`).
pub const NOT_HERE: u32 = u32::MAX;

/// Why a step could not be taken.
#[derive(Clone, Debug, PartialEq)]
pub enum StepError {
    /// A particle left the grid (or its position is not finite), at
    /// `speed` (m/s); `max_speed` is the fastest fluid particle's then,
    /// from which the caller can tell a step too long for the flow
    /// ([`crate::trouble::diagnose_left_domain`]).
    LeftDomain {
        id: u32,
        pos: Vec<f64>,
        lo: Vec<f64>,
        hi: Vec<f64>,
        speed: f64,
        max_speed: f64,
    },
    /// The pressure solve produced a NaN or infinite value.
    NonFinitePressure { id: u32, residual: f64 },
    /// A particle's position turned NaN or infinite.
    NonFinitePosition { id: u32 },
    /// A structure's step failed (the message names the body).
    Structure(String),
    /// The PPE missed its tolerance on `steps` steps in a row
    /// (`mps.ppe_miss_limit`).
    PpeMissed {
        steps: u64,
        iterations: usize,
        residual: f64,
    },
}

impl std::fmt::Display for StepError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StepError::LeftDomain {
                id,
                pos,
                lo,
                hi,
                speed,
                max_speed,
            } => write!(
                f,
                "particle {id} left the domain: position {pos:?} is outside [{lo:?}, {hi:?}] \
                 at {speed:.3} m/s (the fastest fluid particle {max_speed:.3} m/s)"
            ),
            StepError::Structure(m) => write!(f, "{m}"),
            StepError::PpeMissed {
                steps,
                iterations,
                residual,
            } => write!(
                f,
                "the pressure solve missed its tolerance on {steps} steps in a row (the last: \
                 {iterations} iterations, relative residual {residual:.2e}); lower dt, raise \
                 mps.ppe_max_iterations or mps.ppe_tolerance, or set mps.ppe_miss_limit = 0 to go on"
            ),
            StepError::NonFinitePosition { id } => write!(
                f,
                "the position of particle {id} turned NaN or infinite; the time step is probably too large"
            ),
            StepError::NonFinitePressure { id, residual } => write!(
                f,
                "pressure turned NaN or infinite at particle {id} (PPE residual {residual:e}); \
                 the time step is probably too large"
            ),
        }
    }
}

/// The smallest pressure among particle i and its neighbours within `ops.re`.
fn min_pressure<const D: usize>(
    i: usize,
    pos: &[Vector<D>],
    p: &[f64],
    nl: &NeighbourList,
    ops: &Operators,
) -> f64 {
    let re = ops.re;
    let mut m = p[i];
    ops.for_each_within_re(i, nl, |j| {
        if (pos[j] - pos[i]).norm_squared() < re * re {
            m = m.min(p[j]);
        }
    });
    m
}

/// What one step did.
#[derive(Clone, Copy, Debug, Default)]
pub struct StepReport {
    pub ppe: SolveReport,
    pub max_speed: f64,
    pub collisions: usize,
    pub surface_particles: usize,
}

/// The fluid: particles, constants, and the derived search structures.
#[derive(Clone, Debug)]
pub struct Fluid<const D: usize> {
    pub particles: Particles<D>,
    pub params: FluidParams<D>,
    pub ops: Operators,
    pub grid: Grid<D>,
    pub nl: NeighbourList,
    pub ppe: Ppe,
    pub times: PhaseTimes,
    /// Number density at the last pressure solve (Eq. 9).
    pub number_density: Vec<f64>,
    /// Wave damping zones: fluid velocities relaxed towards zero after the
    /// pressure correction (see [`crate::damping`]); empty by default.
    pub damping: Vec<DampingZone<D>>,
    index_of_id: Vec<u32>,
    scratch: Vec<Vector<D>>,
    /// With `mps.free_surface = "ghost"`: the ghosts' coefficients by
    /// missing moment.
    ghost_table: Option<surface::GhostTable>,
    /// With ghosts: the particles that take them, those near a free
    /// surface ([`surface::near_surface`]).
    near_surface: Vec<bool>,
    /// With ghosts: each particle's missing first moment at r* and its
    /// table coefficients, shared by Eq. 8's source, its PPE row and Eq. 4.
    ghost_of: Vec<(Vector<D>, surface::Ghost)>,
    /// Walls out of the PPE this step ([`surface::dry_walls`]).
    dry: Vec<bool>,
    /// The one-sided faces of bodies' wall particles by particle id
    /// (`coupling.one_sided_walls`; empty: off): [`Fluid::set_face`].
    faces: Vec<Option<WallFace<D>>>,
    have_list: bool,
    /// The positions of the last neighbour search (checkpoints rebuild
    /// the list from them).
    search_pos: Vec<Vector<D>>,
}

impl<const D: usize> Fluid<D> {
    /// `re` and `re_lap` are absolute radii; `lo`, `hi` bound the domain.
    pub fn new(
        particles: Particles<D>,
        params: FluidParams<D>,
        re: f64,
        re_lap: f64,
        lo: Vector<D>,
        hi: Vector<D>,
    ) -> Self {
        let ops = Operators::new(D, params.l0, re, re_lap);
        let grid = Grid::new(lo, hi, re.max(re_lap));
        let mut ppe = Ppe::default();
        ppe.solver = params.ppe_solver;
        ppe.upper = params.ppe_upper_triangle;
        ppe.face_depth = 0.5 * params.l0;
        // Finest multigrid aggregates of 2 x 2 (x 2) particles.
        ppe.aggregate_size = 2.0 * params.l0;
        if params.void_dirichlet {
            ppe.void_n0 = ops.lattice.n0_lap;
        }
        let ghost_table = (params.free_surface == FreeSurface::Ghost).then(|| {
            ppe.void_n0 = ops.lattice.n0_lap;
            ppe.surface_ghosts = true;
            surface::GhostTable::new(D, params.l0, re, re_lap, ops.lattice.n0)
        });
        Fluid {
            particles,
            params,
            ops,
            grid,
            nl: NeighbourList::default(),
            ppe,
            times: PhaseTimes::default(),
            number_density: Vec::new(),
            damping: Vec::new(),
            index_of_id: Vec::new(),
            scratch: Vec::new(),
            ghost_table,
            near_surface: Vec::new(),
            ghost_of: Vec::new(),
            dry: Vec::new(),
            faces: Vec::new(),
            have_list: false,
            search_pos: Vec::new(),
        }
    }

    /// Puts the wall particle with id `id` on a one-sided face of outward
    /// unit normal `normal` (see [`WallFace`]): its PPE row leaves out
    /// what lies behind the face.
    pub fn set_face(&mut self, id: u32, normal: Vector<D>) {
        let behind = crate::kernel::weight_behind(
            D,
            self.params.l0,
            self.ops.re_lap,
            normal.as_slice(),
            self.ppe.face_depth,
        );
        let k = id as usize;
        if self.faces.len() <= k {
            self.faces.resize(k + 1, None);
        }
        self.faces[k] = Some(WallFace { normal, behind });
    }

    /// Whether any wall particle is on a one-sided face.
    pub fn has_faces(&self) -> bool {
        !self.faces.is_empty()
    }

    /// Current array index of the particle with stable id `id` (valid after
    /// a neighbour search; ids are dense).
    pub fn index_of(&self, id: u32) -> usize {
        self.local_index(id).expect("a particle id")
    }

    /// Current array index of the particle with id `id` if this rank
    /// holds it (always in one process).
    pub fn local_index(&self, id: u32) -> Option<usize> {
        if self.have_list {
            match self.index_of_id.get(id as usize) {
                Some(&k) if k != NOT_HERE => Some(k as usize),
                _ => None,
            }
        } else {
            self.particles.id.iter().position(|&i| i == id)
        }
    }

    /// Whether a neighbour list is built (false before the first step).
    pub fn has_list(&self) -> bool {
        self.have_list
    }

    /// Forces a neighbour search before the next step (after particles were
    /// added or removed).
    pub fn invalidate(&mut self) {
        self.have_list = false;
    }

    fn left_domain(&self, index: usize) -> StepError {
        if !self.particles.pos[index].iter().all(|x| x.is_finite()) {
            return StepError::NonFinitePosition {
                id: self.particles.id[index],
            };
        }
        let (lo, hi) = self.grid.bounds();
        let p = &self.particles;
        let max_speed = (0..p.len())
            .filter(|&i| p.kind[i] == Kind::Fluid)
            .map(|i| p.vel[i].norm())
            .fold(0.0, f64::max);
        StepError::LeftDomain {
            id: p.id[index],
            pos: p.pos[index].iter().copied().collect(),
            lo: lo.iter().copied().collect(),
            hi: hi.iter().copied().collect(),
            speed: p.vel[index].norm(),
            max_speed,
        }
    }

    /// Sorts the particles by cell and rebuilds the neighbour list.
    pub fn search(&mut self) -> Result<(), StepError> {
        self.search_in(&mut OneRank)
    }

    /// [`Fluid::search`] on one rank of a decomposed domain: the partition
    /// hears of the new order.
    pub fn search_in<P: Partition<D> + ?Sized>(&mut self, part: &mut P) -> Result<(), StepError> {
        let t = Instant::now();
        let built = self.grid.build(&self.particles.pos);
        part.agree(built.map_err(|e| self.left_domain(e.index)))?;
        let order = std::mem::take(&mut self.grid.order);
        self.particles.permute_with(&order, &mut self.scratch);
        part.reordered(&order, &self.particles.id);
        self.grid.order = order;
        self.grid.assume_sorted();
        let radius = self.ops.re.max(self.ops.re_lap);
        // Dummy particles only appear in other lists: they need none of their own.
        let kind = &self.particles.kind;
        // Each list starts with the neighbours within the density radius.
        self.nl.build_split(
            &self.grid,
            &self.particles.pos,
            radius,
            self.ops.re.min(radius),
            |i| kind[i] != Kind::Dummy,
        );
        // Ids are dense over the whole domain; a rank holds some of them.
        let ids = self
            .particles
            .id
            .iter()
            .max()
            .map_or(0, |&m| m as usize + 1);
        self.index_of_id.clear();
        self.index_of_id.resize(ids, NOT_HERE);
        for (k, &id) in self.particles.id.iter().enumerate() {
            self.index_of_id[id as usize] = k as u32;
        }
        self.have_list = true;
        self.search_pos.clone_from(&self.particles.pos);
        self.times.neighbours += t.elapsed().as_secs_f64();
        Ok(())
    }

    /// The positions the neighbour list was built at (the current ones
    /// before the first search).
    pub fn search_positions(&self) -> Vec<Vector<D>> {
        if self.have_list {
            self.search_pos.clone()
        } else {
            self.particles.pos.clone()
        }
    }

    /// Rebuilds the neighbour list (and the cell grid) as it was at the
    /// last search, from the positions `at` of that search, for particles
    /// that are still in that search's order (a checkpoint's restart).
    pub fn restore_search(&mut self, at: Vec<Vector<D>>) -> Result<(), StepError> {
        let ids = self.particles.id.clone();
        let now = std::mem::replace(&mut self.particles.pos, at);
        let res = self.search();
        let at = std::mem::replace(&mut self.particles.pos, now);
        res?;
        if self.particles.id != ids {
            return Err(StepError::Structure(
                "the particles are not in the order of their last neighbour search".into(),
            ));
        }
        self.search_pos = at;
        Ok(())
    }

    /// One fractional step of length `dt`.
    pub fn step(&mut self, dt: f64) -> Result<StepReport, StepError> {
        self.step_in(dt, &mut OneRank)
    }

    /// [`Fluid::step`] on one rank of a decomposed domain (issue 10): the
    /// rank steps its own particles and its ghosts; particles move to
    /// their owners at r* before the search, the ghosts take their owners'
    /// values after each phase that changes what neighbours read, the PPE
    /// is solved across the ranks, and the step's sums are global.
    pub fn step_in<P: Partition<D> + ?Sized>(
        &mut self,
        dt: f64,
        part: &mut P,
    ) -> Result<StepReport, StepError> {
        if !self.have_list {
            self.search_in(part)?;
        }
        let t_rest = Instant::now();
        let prm = self.params.clone();
        let ops = self.ops;
        // 1. Explicit viscosity and gravity: u* = u + dt (nu lap u + g).
        //    (Uses the list of the last search; pairs drift by < C l0.)
        {
            let p = &self.particles;
            let nl = &self.nl;
            self.scratch.resize(p.len(), Vector::<D>::zeros());
            self.scratch
                .par_iter_mut()
                .with_min_len(512)
                .enumerate()
                .for_each(|(i, u)| {
                    *u = if p.kind[i] == Kind::Fluid {
                        let lap = if prm.viscosity > 0.0 {
                            ops.laplacian_vector(i, &p.pos, nl, &p.vel)
                        } else {
                            Vector::<D>::zeros()
                        };
                        p.vel[i] + (lap * prm.viscosity + prm.gravity) * dt
                    } else {
                        p.vel[i]
                    };
                });
        }
        std::mem::swap(&mut self.scratch, &mut self.particles.vel);
        // 2. r* = r + dt u*.
        {
            let p = &mut self.particles;
            let (pos, vel, kind) = (&mut p.pos, &p.vel, &p.kind);
            pos.par_iter_mut()
                .with_min_len(512)
                .enumerate()
                .for_each(|(i, x)| {
                    if kind[i] == Kind::Fluid {
                        *x += vel[i] * dt;
                    }
                });
        }
        // 3. Collisions on (r*, u*), over the list of the last search: a
        //    pair now within the collision distance was within that plus
        //    twice the largest displacement since then at the search, most
        //    often inside the list's near prefix.
        let collisions = {
            let p = &self.particles;
            let (pos, at) = (&p.pos, &self.search_pos);
            let moved = reduce::max(p.len(), |i| (pos[i] - at[i]).norm());
            let reach = prm.collision_distance * prm.l0 + 2.0 * moved;
            collision::corrections(
                &p.pos,
                &p.vel,
                &p.kind,
                self.nl.within(reach),
                prm.collision_distance * prm.l0,
                prm.collision_coefficient,
                &mut self.scratch,
            )
        };
        if collisions > 0 {
            let du = &self.scratch;
            let p = &mut self.particles;
            p.vel
                .par_iter_mut()
                .with_min_len(1024)
                .zip(&mut p.pos)
                .zip(du)
                .for_each(|((v, x), d)| {
                    *v += d;
                    *x += d * dt;
                });
        }
        self.times.rest += t_rest.elapsed().as_secs_f64();
        // 4. Each particle to the rank that owns its r*; neighbours at r*.
        part.redistribute(&mut self.particles);
        self.search_in(part)?;
        // 5. Number density and free surface at r*.
        let t_asm = Instant::now();
        {
            let p = &self.particles;
            let nl = &self.nl;
            self.number_density.resize(p.len(), 0.0);
            self.number_density
                .par_iter_mut()
                .with_min_len(512)
                .enumerate()
                .for_each(|(i, n)| {
                    *n = if p.kind[i] == Kind::Dummy {
                        0.0
                    } else {
                        ops.number_density(i, &p.pos, nl, |_| true)
                    };
                });
        }
        {
            let p = &mut self.particles;
            surface::detect(
                &ops,
                &p.pos,
                &p.kind,
                &self.number_density,
                &self.nl,
                prm.beta,
                prm.alpha,
                &mut p.free_surface,
            );
            part.refresh(p, Refresh::SURFACE);
        }
        if prm.dry_walls {
            let p = &self.particles;
            surface::dry_walls(&p.pos, &p.kind, &self.nl, ops.re_lap, &mut self.dry);
            part.refresh_flags(&mut self.dry);
        } else {
            self.dry.clear();
            self.dry.resize(self.particles.len(), false);
        }
        // 6. PPE (Eq. 8), scaled by -n0 lambda / 2D.
        let scale = -1.0 / ops.laplacian_factor(D);
        if let Some(t) = &self.ghost_table {
            let (p, nl) = (&self.particles, &self.nl);
            let near = &mut self.near_surface;
            surface::near_surface(&p.pos, &p.kind, &p.free_surface, nl, t.reach(), near);
            let near = &self.near_surface;
            self.ghost_of
                .resize(p.len(), (Vector::<D>::zeros(), surface::Ghost::default()));
            self.ghost_of
                .par_iter_mut()
                .with_min_len(512)
                .enumerate()
                .for_each(|(i, g)| {
                    *g = if near[i] {
                        let m = surface::missing_moment(i, &p.pos, nl, ops.re_lap);
                        (m, t.coefficients(m.norm()))
                    } else {
                        (Vector::<D>::zeros(), surface::Ghost::DEEP)
                    };
                });
        }
        {
            let p = &self.particles;
            let nl = &self.nl;
            let n = &self.number_density;
            let n0 = ops.lattice.n0;
            let rho = prm.density;
            let g = prm.gamma;
            let own = &*part;
            let ghost = prm.free_surface == FreeSurface::Ghost;
            let ghost_of = &self.ghost_of;
            let dry = &self.dry;
            let faces = &self.faces;
            self.ppe.assemble_rows(
                &p.pos,
                nl,
                ops.re_lap,
                |i| p.kind[i] != Kind::Dummy && !dry[i] && (ghost || !p.free_surface[i]),
                |i| own.owned(i),
                |j| p.kind[j] != Kind::Dummy && !dry[j],
                |i| {
                    let div = ops.divergence(i, &p.pos, nl, &p.vel);
                    let b = if ghost {
                        // Near a free surface the number density is low for
                        // want of neighbours, not from expansion: compared
                        // with a lattice particle's at the same depth.
                        let expect = ghost_of[i].1.density;
                        (1.0 - g) * rho / dt * div - g * rho / (dt * dt) * (n[i] / n0 - expect)
                    } else {
                        (1.0 - g) * rho / dt * div - g * rho / (dt * dt) * (n[i] - n0) / n0
                    };
                    scale * b
                },
                |i| p.pressure[i],
                |i| ghost_of[i].1.laplacian,
                |i| faces.get(p.id[i] as usize).copied().flatten(),
            );
        }
        self.times.ppe_assembly += t_asm.elapsed().as_secs_f64();
        let t_solve = Instant::now();
        let rep = self
            .ppe
            .solve_on(prm.ppe_tolerance, prm.ppe_max_iterations, &*part);
        self.times.ppe_solve += t_solve.elapsed().as_secs_f64();
        let t_rest = Instant::now();
        let bad = (0..self.ppe.rows)
            .find(|&k| !self.ppe.x[k].is_finite() || !self.ppe.rhs[k].is_finite());
        let bad =
            bad.or_else(|| (!rep.relative_residual.is_finite() && self.ppe.rows > 0).then_some(0));
        part.agree(match bad {
            Some(k) => Err(StepError::NonFinitePressure {
                id: self.particles.id[self.ppe.particle[k] as usize],
                residual: rep.relative_residual,
            }),
            None => Ok(()),
        })?;
        // 7. Pressures: solved, Dirichlet, then dummies from their wall particle
        //    with the hydrostatic increment rho g . (r_dummy - r_wall).
        {
            let p = &mut self.particles;
            let ppe = &self.ppe;
            let clamp = prm.clamp_negative_pressure;
            p.pressure
                .par_iter_mut()
                .with_min_len(512)
                .enumerate()
                .for_each(|(i, pr)| {
                    let u = ppe.unknown[i];
                    *pr = if u == NOT_UNKNOWN {
                        0.0
                    } else {
                        ppe.x[u as usize]
                    };
                    if clamp && *pr < 0.0 {
                        *pr = 0.0;
                    }
                });
            let idx = &self.index_of_id;
            let (pos, kind, wall_ref, fs) = (&p.pos, &p.kind, &p.wall_ref, &p.free_surface);
            let dry = &self.dry;
            let solved = p.pressure.clone();
            p.pressure
                .par_iter_mut()
                .with_min_len(512)
                .enumerate()
                .for_each(|(i, pr)| {
                    let w = match wall_ref[i] {
                        NO_WALL => NOT_HERE,
                        w => idx.get(w as usize).copied().unwrap_or(NOT_HERE),
                    };
                    if kind[i] == Kind::Dummy && w != NOT_HERE {
                        let w = w as usize;
                        *pr = if dry[w] || fs[w] && prm.free_surface == FreeSurface::Dirichlet {
                            0.0
                        } else {
                            (solved[w] + prm.density * prm.gravity.dot(&(pos[i] - pos[w]))).max(0.0)
                        };
                    }
                });
        }
        // A ghost dummy whose wall particle is not on this rank.
        part.refresh(&mut self.particles, Refresh::PRESSURE);
        // 8. Pressure gradient (Eq. 4): u = u* - dt/rho grad p, r = r* + dt du.
        {
            let p = &self.particles;
            let nl = &self.nl;
            let ghost = prm.free_surface == FreeSurface::Ghost;
            let ghost_of = &self.ghost_of;
            self.scratch.resize(p.len(), Vector::<D>::zeros());
            self.scratch
                .par_iter_mut()
                .with_min_len(512)
                .enumerate()
                .for_each(|(i, du)| {
                    *du = if p.kind[i] == Kind::Fluid {
                        // Eq. 4 takes phi_i; the minimum model passes -p_min.
                        let phi_i = match prm.gradient {
                            GradientModel::Paper => p.pressure[i],
                            GradientModel::Minimum => {
                                -min_pressure(i, &p.pos, &p.pressure, nl, &ops)
                            }
                            GradientModel::MinimumSymmetric => {
                                p.pressure[i] - 2.0 * min_pressure(i, &p.pos, &p.pressure, nl, &ops)
                            }
                        };
                        let mut g = ops.gradient(i, &p.pos, nl, phi_i, |j| Some(p.pressure[j]));
                        if ghost {
                            // The ghosts' share of Eq. 4 (surface::GhostTable).
                            let (m, c) = &ghost_of[i];
                            let norm = m.norm();
                            if norm > 0.0 {
                                g -= m * (p.pressure[i] * c.gradient / norm);
                            }
                        }
                        g * (-dt / prm.density)
                    } else {
                        Vector::<D>::zeros()
                    };
                });
        }
        {
            let du = &self.scratch;
            let p = &mut self.particles;
            p.vel
                .par_iter_mut()
                .with_min_len(1024)
                .zip(&mut p.pos)
                .zip(du)
                .for_each(|((v, x), d)| {
                    *v += d;
                    *x += d * dt;
                });
        }
        // 9. Damping zones: u <- u exp(-c(x) dt) for fluid particles in a zone.
        if !self.damping.is_empty() {
            let zones = &self.damping;
            let p = &mut self.particles;
            let (vel, pos, kind) = (&mut p.vel, &p.pos, &p.kind);
            vel.par_iter_mut()
                .with_min_len(1024)
                .enumerate()
                .for_each(|(i, v)| {
                    if kind[i] == Kind::Fluid {
                        *v *= damping::factor(zones, &pos[i], dt);
                    }
                });
        }
        part.refresh(&mut self.particles, Refresh::MOTION);
        let p = &self.particles;
        let own = &*part;
        let mut max_speed = [reduce::max(p.len(), |i| {
            if p.kind[i] == Kind::Fluid && own.owned(i) {
                p.vel[i].norm()
            } else {
                0.0
            }
        })];
        part.max(&mut max_speed);
        let mut counts = [
            (0..p.len())
                .filter(|&i| p.free_surface[i] && own.owned(i))
                .count() as f64,
            collisions as f64,
        ];
        part.sum(&mut counts);
        self.times.rest += t_rest.elapsed().as_secs_f64();
        Ok(StepReport {
            ppe: rep,
            max_speed: max_speed[0],
            collisions: counts[1] as usize,
            surface_particles: counts[0] as usize,
        })
    }

    /// Kernel-weighted pressure of the fluid particles around `x` (Eq. 3
    /// weights at the density radius, [`crate::probes::kernel_average`]);
    /// 0 Pa where no fluid particle is near.
    pub fn probe_pressure(&self, x: &Vector<D>) -> f64 {
        let p = &self.particles;
        crate::probes::kernel_average(
            &self.grid,
            &p.pos,
            x,
            self.ops.re,
            |j| p.kind[j] == Kind::Fluid,
            |j| [p.pressure[j]],
        )
        .map_or(0.0, |v| v[0])
    }

    /// Bytes held by the particle arrays and the solver structures.
    pub fn bytes(&self) -> usize {
        let n = self.particles.len();
        let per = 4 + 1 + 2 * 8 * D + 8 + 1 + 4; // id kind pos vel p fs wall_ref
        n * per
            + self.nl.bytes()
            + self.ppe.bytes()
            + self.scratch.capacity() * 8 * D
            + self.number_density.capacity() * 8
            + self.dry.capacity()
            + self.near_surface.capacity()
            + self.ghost_of.capacity() * std::mem::size_of::<(Vector<D>, surface::Ghost)>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// All three gradient models give the exact gradient of a linear pressure
    /// field at an interior lattice point.
    #[test]
    fn every_gradient_model_is_exact_for_a_linear_field_on_a_lattice() {
        let l0 = 0.01;
        let m = 11;
        let pos: Vec<Vector<2>> = (0..m * m)
            .map(|k| Vector::<2>::new((k % m) as f64 * l0, (k / m) as f64 * l0))
            .collect();
        let ops = Operators::new(2, l0, 2.1 * l0, 4.0 * l0);
        let mut g = Grid::new(
            Vector::<2>::repeat(-l0),
            Vector::<2>::repeat(m as f64 * l0),
            4.0 * l0,
        );
        g.build(&pos).unwrap();
        let mut nl = NeighbourList::default();
        nl.build_split(&g, &pos, 4.0 * l0, ops.re, |_| true);
        let b = Vector::<2>::new(300.0, -9810.0);
        let p: Vec<f64> = pos.iter().map(|x| 5000.0 + b.dot(x)).collect();
        let i = m / 2 + (m / 2) * m;
        let pmin = min_pressure(i, &pos, &p, &nl, &ops);
        let brute = (0..pos.len())
            .filter(|&j| (pos[j] - pos[i]).norm() < ops.re)
            .map(|j| p[j])
            .fold(f64::MAX, f64::min);
        assert_eq!(pmin, brute);
        for phi_i in [p[i], -pmin, p[i] - 2.0 * pmin] {
            let grad = ops.gradient(i, &pos, &nl, phi_i, |j| Some(p[j]));
            assert!((grad - b).norm() < 1e-9 * b.norm(), "{grad:?}");
        }
    }
}

#[cfg(test)]
mod damping_tests {
    use super::*;
    use crate::damping::{zones_of, DampingZoneSpec, InnerFace};

    /// Two lone fluid particles (free surface, p = 0, no gravity): the one
    /// inside a damping zone slows by exp(-c dt) per step, the one outside
    /// keeps its velocity to the bit.
    #[test]
    fn a_damping_zone_relaxes_velocities_inside_and_leaves_the_rest() {
        let l0 = 0.01;
        let mut p = Particles::<2>::default();
        let u0 = Vector::<2>::new(0.3, -0.2);
        p.push(Kind::Fluid, Vector::<2>::new(0.1, 0.1), u0);
        p.push(Kind::Fluid, Vector::<2>::new(0.9, 0.1), u0);
        let params = FluidParams::<2> {
            l0,
            density: 1000.0,
            viscosity: 0.0,
            gravity: Vector::<2>::zeros(),
            gamma: 0.01,
            beta: 0.8,
            alpha: 0.9,
            collision_distance: 0.8,
            collision_coefficient: 0.5,
            ppe_tolerance: 1e-7,
            ppe_max_iterations: 100,
            clamp_negative_pressure: true,
            gradient: GradientModel::MinimumSymmetric,
            ppe_solver: PpeSolver::Jacobi,
            ppe_upper_triangle: false,
            void_dirichlet: true,
            free_surface: FreeSurface::Dirichlet,
            dry_walls: true,
        };
        let mut f = Fluid::new(
            p,
            params,
            2.1 * l0,
            4.0 * l0,
            Vector::<2>::new(-1.0, -1.0),
            Vector::<2>::new(3.0, 2.0),
        );
        let spec = DampingZoneSpec {
            min: vec![0.5, 0.0],
            max: vec![1.0, 0.5],
            strength: 50.0,
            inner: InnerFace::MinX,
        };
        f.damping = zones_of(&[spec]);
        let dt = 1e-3;
        let mut expect = u0;
        for _ in 0..100 {
            // The zone's rate where the particle is at the step's end.
            let k = f.index_of(1);
            let x = f.particles.pos[k] + f.particles.vel[k] * dt;
            let c = 50.0 * ((x[0] - 0.5) / 0.5).powi(2);
            f.step(dt).unwrap();
            expect *= (-c * dt).exp();
        }
        let (a, b) = (f.index_of(0), f.index_of(1));
        assert_eq!(f.particles.vel[a], u0, "outside: untouched");
        let v = f.particles.vel[b];
        println!("inside: |u| {:.4e} -> {:.4e} m/s", u0.norm(), v.norm());
        assert!(
            (v - expect).norm() < 1e-6 * u0.norm(),
            "{v:?} vs {expect:?}"
        );
        // The particle drifts from x = 0.9 to 0.93 where c = 32 to 37 /s:
        // about exp(-3.3) = 0.037 of its speed is left after 0.1 s.
        assert!(v.norm() < 0.05 * u0.norm());
    }
}
