//! The case file (TOML): everything a run needs. Unknown keys are refused
//! with the key's name and the keys allowed; impossible values are refused
//! with the field's path, what is allowed and how to fix it.

pub use crate::damping::{DampingZoneSpec, InnerFace};
use crate::fluid::{FreeSurface, GradientModel};
use crate::pressure::PpeSolver;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

mod bodies;
pub use bodies::{
    build_body, resolve_nodes, BeamSpec, BodyKind, BodySpec, BoundarySpec, Initial, LoadSpec,
    MooringSpec, Motion, NodeRef, SolidSpec, SupportSpec,
};

/// A case as written in its file. `Serialize` gives back the case as run.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Case {
    pub simulation: Simulation,
    #[serde(default)]
    pub fluid: FluidSection,
    #[serde(default)]
    pub mps: MpsSection,
    /// The tank (needed with fluid).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tank: Option<Tank>,
    #[serde(default)]
    pub domain: DomainSection,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub fluid_blocks: Vec<FluidBlock>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub probes: Vec<Probe>,
    /// Wave damping zones (velocities relaxed towards zero; see `damping`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub damping_zones: Vec<DampingZoneSpec>,
    /// Structures: rigid bodies, beams, solids.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub bodies: Vec<BodySpec>,
    /// Fluid-structure coupling (cases with fluid and bodies).
    #[serde(default)]
    pub coupling: CouplingSection,
    /// A piston wave maker driving one of the bodies (see `waves`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wave_maker: Option<crate::waves::WaveMakerSpec>,
}

/// `[coupling]`: the serial staggered scheme (Section 2.3).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CouplingSection {
    /// Fluid steps per structural step (k of Eq. 23).
    #[serde(default = "one")]
    pub substeps: usize,
    /// Off (default): Eq. 24 with the wall particle's own pressure. On: the
    /// pressure is carried from the particle's centre to the body's face,
    /// half a spacing out, with the hydrostatic increment rho g . n dp / 2.
    /// The floating box at rest converges better with it off (README).
    #[serde(default)]
    pub face_pressure: bool,
    /// Which pressure a wall particle of a body carries into the loads
    /// (Eq. 24): "solver" (default: its own PPE pressure, as the paper)
    /// or "fluid" (the fluid particles' beside it, carried to it
    /// hydrostatically, after Adami et al. 2012; for thin floating bodies
    /// whose wall rows read low; noisy where a face is splashed, README).
    #[serde(default)]
    pub wall_pressure: WallPressure,
    /// On: each body wall particle's PPE row is one-sided, leaving out
    /// what lies behind its face (the other face of a thin body and the
    /// void beyond it; `pressure::WallFace`), as on a wall with full dummy
    /// layers. Off: a body thinner than its wall row and
    /// ceil(re_laplacian) layers reads low (README).
    #[serde(default)]
    pub one_sided_walls: bool,
    /// Log a warning when the structure's speed grows by more than this
    /// factor from one structural step to the next (added-mass
    /// instability); 0 turns the check off.
    #[serde(default = "growth_default")]
    pub growth_warning: f64,
    /// Under-relaxation omega of the fluid loads, 0 < omega <= 1 (1: none):
    /// F = F_prev + omega (F_new - F_prev), the remedy for the added-mass
    /// instability of a light structure.
    #[serde(default = "one_f64")]
    pub relaxation: f64,
    /// Sub-iterations per step at most: 1 (default) is the explicit
    /// serial staggered scheme; more iterates each step's fluid and
    /// structure to a common interface with Aitken relaxation (needs
    /// `substeps = 1`), the remedy for a light structure.
    #[serde(default = "one")]
    pub iterations: usize,
    /// Relative tolerance on the loads between sub-iterations.
    #[serde(default = "tolerance_default")]
    pub tolerance: f64,
}

/// The pressure of a body's wall particle in its loads (`coupling.wall_pressure`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WallPressure {
    /// Its own pressure from the PPE (Eq. 24 as printed).
    #[default]
    Solver,
    /// The Eq. 3-weighted mean of the fluid particles within re, carried
    /// hydrostatically from their weighted centre to the wall particle.
    Fluid,
}

fn tolerance_default() -> f64 {
    1e-3
}

fn one_f64() -> f64 {
    1.0
}

fn growth_default() -> f64 {
    10.0
}

impl Default for CouplingSection {
    fn default() -> Self {
        CouplingSection {
            substeps: 1,
            face_pressure: false,
            wall_pressure: WallPressure::Solver,
            one_sided_walls: false,
            growth_warning: growth_default(),
            relaxation: 1.0,
            iterations: 1,
            tolerance: tolerance_default(),
        }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Simulation {
    /// 2 or 3.
    pub dimension: usize,
    /// Particle spacing l0 (m); needed with fluid.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dp: Option<f64>,
    /// Simulated time at which the run ends (s).
    pub end_time: f64,
    /// Fixed time step (s). Give either `dt` or `courant`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt: Option<f64>,
    /// Target Courant number `u_max dt / dp` for an adaptive step.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub courant: Option<f64>,
    /// Upper bound of the adaptive step (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt_max: Option<f64>,
    /// Simulated time between frames (s).
    pub output_interval: f64,
    /// Steps between rows of probes.csv (1: every step).
    #[serde(default = "one")]
    pub probe_every: usize,
    /// A checkpoint every this many steps (`run --checkpoint-every`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checkpoint_every_steps: Option<u64>,
    /// A checkpoint every this many minutes of wall time (default 30).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checkpoint_every_minutes: Option<f64>,
    /// Numerical trouble in a step (NaN, a particle leaving the domain, a
    /// PPE that keeps missing, an exploding structure) retries it from its
    /// start as 2, 4, ... 2^retries shorter steps before the run stops;
    /// 0 (default): stop at once.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub retries: u32,
}

fn is_zero(n: &u32) -> bool {
    *n == 0
}

fn one() -> usize {
    1
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FluidSection {
    /// kg/m^3.
    #[serde(default = "default_density")]
    pub density: f64,
    /// m^2/s (paper: 1.01e-6).
    #[serde(default = "default_viscosity")]
    pub kinematic_viscosity: f64,
    /// m/s^2; default: -9.81 along the last axis.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gravity: Option<Vec<f64>>,
}

fn default_density() -> f64 {
    1000.0
}
fn default_viscosity() -> f64 {
    1.01e-6
}

impl Default for FluidSection {
    fn default() -> Self {
        FluidSection {
            density: default_density(),
            kinematic_viscosity: default_viscosity(),
            gravity: None,
        }
    }
}

/// The MPS constants. Defaults: the paper (Section 2.1) where it gives one.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MpsSection {
    /// Density / gradient / divergence radius in units of dp (2.1, as in
    /// Koshizuka & Oka and the SJTU MLParticle solver).
    #[serde(default = "default_re")]
    pub re_density: f64,
    /// Laplacian radius in dp; default 4.0 in 2D, 3.1 in 3D (DESIGN.md 2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub re_laplacian: Option<f64>,
    /// Eq. 8 (paper: 0.01).
    #[serde(default = "default_gamma")]
    pub gamma: f64,
    /// Eq. 10 (paper: 0.8).
    #[serde(default = "default_beta")]
    pub surface_beta: f64,
    /// Eq. 11 (paper: 0.9).
    #[serde(default = "default_alpha")]
    pub surface_alpha: f64,
    /// Collision distance in dp (paper: 0.8).
    #[serde(default = "default_collision_distance")]
    pub collision_distance: f64,
    /// Eqs. 12-13 (paper: 0.5).
    #[serde(default = "default_collision_coefficient")]
    pub collision_coefficient: f64,
    /// Relative PCG residual.
    #[serde(default = "default_ppe_tolerance")]
    pub ppe_tolerance: f64,
    #[serde(default = "default_ppe_max_iterations")]
    pub ppe_max_iterations: usize,
    /// Steps in a row whose PPE misses its tolerance within
    /// `ppe_max_iterations` before that counts as numerical trouble
    /// (stop, or retry with `simulation.retries`); 0: never.
    #[serde(default = "default_ppe_miss_limit")]
    pub ppe_miss_limit: u64,
    #[serde(default = "yes")]
    pub clamp_negative_pressure: bool,
    /// Pressure-gradient model: "minimum-symmetric" (default), "paper"
    /// (Eq. 4 as printed) or "minimum" (Koshizuka & Oka 1996); see README.
    #[serde(default = "default_gradient")]
    pub gradient: GradientModel,
    /// Missing Laplacian neighbours (beyond a free surface) count as void
    /// at p = 0 in the PPE; needs tank.layers >= ceil(re_laplacian).
    #[serde(default = "yes")]
    pub void_dirichlet: bool,
    /// The pressure condition at the free surface: "dirichlet" (Eqs. 10-11,
    /// default) or "ghost" (surface particles solved, ghost neighbours
    /// falling linearly to zero half a spacing above the top layer; see
    /// README). With "ghost", `void_dirichlet`'s void term is the lower
    /// bound of the ghosts' (and applies whatever `void_dirichlet` says).
    #[serde(default)]
    pub free_surface: FreeSurface,
    /// Wall particles with no fluid particle within the Laplacian radius
    /// leave the PPE (no flux through them; not in the paper): true
    /// (default) or false (every wall particle solved, as Eq. 6 is printed).
    /// Matters where one solid covers another: a piston on the tank floor.
    #[serde(default = "yes")]
    pub dry_walls: bool,
    /// PPE preconditioner: "multigrid" (default: aggregation K-cycle, about
    /// 10x fewer seconds per step at 1e5 particles in 2D) or "jacobi".
    #[serde(default = "default_ppe_solver")]
    pub ppe_solver: PpeSolver,
    /// Store the PPE matrix as its upper triangle: 20 % less memory in 3D
    /// (the matrix is its largest item), 10-25 % slower steps (the product
    /// scatters every entry's transpose). Default false.
    #[serde(default)]
    pub ppe_upper_triangle: bool,
    /// The largest Courant number a fixed dt may reach, from the free-fall
    /// speed estimate `sqrt(2 g H)`.
    #[serde(default = "default_courant_max")]
    pub courant_max: f64,
}

fn default_ppe_solver() -> PpeSolver {
    PpeSolver::Multigrid
}
fn default_gradient() -> GradientModel {
    GradientModel::MinimumSymmetric
}
fn default_re() -> f64 {
    2.1
}
fn default_gamma() -> f64 {
    0.01
}
fn default_beta() -> f64 {
    0.8
}
fn default_alpha() -> f64 {
    0.9
}
fn default_collision_distance() -> f64 {
    0.8
}
fn default_collision_coefficient() -> f64 {
    0.5
}
fn default_ppe_tolerance() -> f64 {
    1e-7
}
fn default_ppe_max_iterations() -> usize {
    5000
}
fn default_ppe_miss_limit() -> u64 {
    3
}
fn yes() -> bool {
    true
}
fn default_courant_max() -> f64 {
    0.5
}

impl Default for MpsSection {
    fn default() -> Self {
        MpsSection {
            re_density: default_re(),
            re_laplacian: None,
            gamma: default_gamma(),
            surface_beta: default_beta(),
            surface_alpha: default_alpha(),
            collision_distance: default_collision_distance(),
            collision_coefficient: default_collision_coefficient(),
            ppe_tolerance: default_ppe_tolerance(),
            ppe_max_iterations: default_ppe_max_iterations(),
            ppe_miss_limit: default_ppe_miss_limit(),
            clamp_negative_pressure: true,
            gradient: default_gradient(),
            ppe_solver: default_ppe_solver(),
            ppe_upper_triangle: false,
            void_dirichlet: true,
            free_surface: FreeSurface::Dirichlet,
            dry_walls: true,
            courant_max: default_courant_max(),
        }
    }
}

/// The tank: the inner box holds the water; wall and dummy layers lie outside it.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tank {
    pub min: Vec<f64>,
    pub max: Vec<f64>,
    /// Wall + dummy layers; default: enough for the density radius.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub layers: Option<usize>,
    /// No wall above the tank (the last axis is vertical).
    #[serde(default = "yes")]
    pub open_top: bool,
}

#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DomainSection {
    /// How far above the tank particles may fly before the run stops (m);
    /// default: the tank's height.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub top_margin: Option<f64>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FluidBlock {
    pub min: Vec<f64>,
    pub max: Vec<f64>,
    /// Initial velocity (m/s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity: Option<Vec<f64>>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Probe {
    pub name: String,
    pub point: Vec<f64>,
}

/// A refused case: the file, the field and what is wrong with it.
#[derive(Clone, Debug, PartialEq)]
pub struct CaseError {
    pub file: PathBuf,
    pub field: String,
    pub message: String,
}

impl std::fmt::Display for CaseError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.field.is_empty() {
            write!(f, "{}: {}", self.file.display(), self.message)
        } else {
            write!(
                f,
                "{}: field `{}`: {}",
                self.file.display(),
                self.field,
                self.message
            )
        }
    }
}

impl std::error::Error for CaseError {}

/// The dotted key (`table.key`) of the assignment on the line holding byte
/// `at`, for messages about a value of the wrong type or an unknown variant.
fn key_at(text: &str, at: usize) -> Option<String> {
    let at = at.min(text.len());
    let start = text[..at].rfind('\n').map_or(0, |k| k + 1);
    let line = text[start..].lines().next()?;
    let key = line
        .split('=')
        .next()
        .filter(|_| line.contains('='))?
        .trim();
    let table = text[..start]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .map(|l| l.trim_matches(|c| c == '[' || c == ']').trim().to_owned());
    Some(match table {
        Some(t) => format!("{t}.{key}"),
        None => key.to_owned(),
    })
}

impl Case {
    /// Reads and validates a case file.
    pub fn load(path: &Path) -> Result<Case, CaseError> {
        let text = std::fs::read_to_string(path).map_err(|e| CaseError {
            file: path.to_owned(),
            field: String::new(),
            message: format!("cannot read the case file: {e}"),
        })?;
        Case::parse(&text, path)
    }

    /// Parses and validates case text; `path` is used in messages.
    pub fn parse(text: &str, path: &Path) -> Result<Case, CaseError> {
        let case: Case = toml::from_str(text).map_err(|e| {
            let msg = e.message().to_string();
            let line = e
                .span()
                .map(|s| {
                    format!(
                        " (line {})",
                        text[..s.start.min(text.len())].lines().count().max(1)
                    )
                })
                .unwrap_or_default();
            let field = msg
                .strip_prefix("unknown field `")
                .and_then(|r| r.split('`').next())
                .map(str::to_owned)
                .or_else(|| e.span().and_then(|s| key_at(text, s.start)))
                .unwrap_or_default();
            CaseError {
                file: path.to_owned(),
                field,
                message: format!("{msg}{line}; see the case format in README.md"),
            }
        })?;
        case.validate(path)?;
        Ok(case)
    }

    /// The Laplacian radius in dp.
    pub fn re_laplacian(&self) -> f64 {
        self.mps
            .re_laplacian
            .unwrap_or(if self.simulation.dimension == 2 {
                4.0
            } else {
                3.1
            })
    }

    /// Gravity as given, or -9.81 m/s^2 along the vertical (last) axis.
    pub fn gravity(&self) -> Vec<f64> {
        self.fluid.gravity.clone().unwrap_or_else(|| {
            let mut g = vec![0.0; self.simulation.dimension];
            g[self.simulation.dimension - 1] = -9.81;
            g
        })
    }

    /// The fewest wall + dummy layers: a wall particle must see a full
    /// neighbourhood at the density radius, and at the Laplacian radius too
    /// when missing neighbours count as void (`mps.void_dirichlet`).
    pub fn min_layers(&self) -> usize {
        let mut r = self.mps.re_density;
        if self.mps.void_dirichlet || self.mps.free_surface == FreeSurface::Ghost {
            r = r.max(self.re_laplacian());
        }
        ((r - 1e-9).ceil() as usize).max(2)
    }

    /// Wall + dummy layers: as given, or the fewest that suffice.
    pub fn layers(&self) -> usize {
        self.tank
            .as_ref()
            .and_then(|t| t.layers)
            .unwrap_or_else(|| self.min_layers())
    }

    /// Particles the scene will hold, estimated from its boxes before
    /// anything is built: the fluid blocks' cells of size dp and the tank's
    /// wall + dummy shell (sides and bottom, open at the top; bodies'
    /// boundaries left out).
    pub fn particle_estimate(&self) -> f64 {
        let dp = self.dp();
        if dp <= 0.0 || !self.has_fluid() {
            return 0.0;
        }
        let d = self.simulation.dimension;
        let layers = self.layers() as f64;
        // Cells along each axis, padded by `pad` layers (the top, the last
        // axis, only below).
        let cells = |min: &[f64], max: &[f64], pad: f64| -> f64 {
            (0..d.min(min.len()).min(max.len()))
                .map(|a| {
                    let sides = if a + 1 == d { 1.0 } else { 2.0 };
                    ((max[a] - min[a]) / dp + sides * pad).max(0.0)
                })
                .product()
        };
        let fluid: f64 = self
            .fluid_blocks
            .iter()
            .map(|b| cells(&b.min, &b.max, 0.0))
            .sum();
        let shell = self.tank.as_ref().map_or(0.0, |t| {
            cells(&t.min, &t.max, layers) - cells(&t.min, &t.max, 0.0)
        });
        fluid + shell
    }

    /// Refuses, before anything is allocated, a case whose estimated peak
    /// memory exceeds what the machine has available (`available`, bytes;
    /// `None`: not known, no check).
    pub fn check_memory(&self, path: &Path, available: Option<f64>) -> Result<(), CaseError> {
        let Some(avail) = available else {
            return Ok(());
        };
        let n = self.particle_estimate();
        let r = self.mps.re_density.max(self.re_laplacian());
        let need = n * crate::state::bytes_per_particle(
            self.simulation.dimension,
            r,
            self.mps.ppe_upper_triangle,
        );
        if need > avail {
            let gib = |b: f64| b / 1073741824.0;
            return Err(CaseError {
                file: path.to_owned(),
                field: "simulation.dp".into(),
                message: format!(
                    "the run needs about {:.1} GiB (about {:.3e} particles at dp = {} m) but this \
                     machine has {:.1} GiB available: raise dp (simulation.dp or --dp), shrink the \
                     tank and fluid blocks, or run on a larger machine",
                    gib(need),
                    n,
                    self.dp(),
                    gib(avail)
                ),
            });
        }
        Ok(())
    }

    /// The particle spacing (m); 0 in a structure-only case.
    pub fn dp(&self) -> f64 {
        self.simulation.dp.unwrap_or(0.0)
    }

    /// Does the case hold fluid?
    pub fn has_fluid(&self) -> bool {
        !self.fluid_blocks.is_empty()
    }

    /// The tank of a case with fluid (validated to exist).
    pub fn tank(&self) -> &Tank {
        self.tank
            .as_ref()
            .expect("a validated case with fluid has a tank")
    }

    fn validate(&self, path: &Path) -> Result<(), CaseError> {
        let err = |field: &str, message: String| CaseError {
            file: path.to_owned(),
            field: field.to_owned(),
            message,
        };
        let s = &self.simulation;
        if s.dimension != 2 && s.dimension != 3 {
            return Err(err(
                "simulation.dimension",
                format!("must be 2 or 3 (got {})", s.dimension),
            ));
        }
        let d = s.dimension;
        let positive = |field: &str, v: f64, what: &str| -> Result<(), CaseError> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(err(
                    field,
                    format!("must be a positive number of {what} (got {v})"),
                ))
            }
        };
        positive("simulation.end_time", s.end_time, "seconds")?;
        positive("simulation.output_interval", s.output_interval, "seconds")?;
        match (s.dt, s.courant) {
            (Some(dt), None) => positive("simulation.dt", dt, "seconds")?,
            (None, Some(c)) => {
                positive("simulation.courant", c, "(typically 0.1 to 0.3)")?;
                if c > self.mps.courant_max {
                    return Err(err(
                        "simulation.courant",
                        format!(
                            "{c} exceeds mps.courant_max = {}; use a smaller Courant number",
                            self.mps.courant_max
                        ),
                    ));
                }
                if let Some(m) = s.dt_max {
                    positive("simulation.dt_max", m, "seconds")?;
                }
            }
            (Some(_), Some(_)) => {
                return Err(err(
                    "simulation.dt",
                    "give either `dt` (fixed step) or `courant` (adaptive), not both".into(),
                ))
            }
            (None, None) => {
                return Err(err(
                    "simulation.dt",
                    "missing: give `dt` (fixed step, s) or `courant` (e.g. 0.2)".into(),
                ))
            }
        }
        if s.dt.is_some() && s.dt_max.is_some() {
            return Err(err("simulation.dt_max", "only goes with `courant`".into()));
        }
        if s.checkpoint_every_steps == Some(0) {
            return Err(err(
                "simulation.checkpoint_every_steps",
                "must be at least 1 (steps between checkpoints); leave it out for none by step count".into(),
            ));
        }
        if let Some(m) = s.checkpoint_every_minutes {
            positive(
                "simulation.checkpoint_every_minutes",
                m,
                "minutes of wall time",
            )?;
        }
        if s.retries > 10 {
            return Err(err(
                "simulation.retries",
                format!(
                    "{} would retry down to dt/2^{}: use at most 10 (3 is plenty; \
                     trouble that dt/8 does not cure needs a smaller dt or a case fix)",
                    s.retries, s.retries
                ),
            ));
        }
        if s.probe_every == 0 {
            return Err(err(
                "simulation.probe_every",
                "must be at least 1 (steps between probe rows)".into(),
            ));
        }
        let vec_len = |field: &str, v: &[f64]| -> Result<(), CaseError> {
            if v.len() != d {
                return Err(err(
                    field,
                    format!("must have {d} components for a {d}D case (got {})", v.len()),
                ));
            }
            if v.iter().any(|x| !x.is_finite()) {
                return Err(err(field, "components must be finite numbers".into()));
            }
            Ok(())
        };
        positive("fluid.density", self.fluid.density, "kg/m^3")?;
        if self.fluid.kinematic_viscosity.is_nan()
            || self.fluid.kinematic_viscosity < 0.0
            || !self.fluid.kinematic_viscosity.is_finite()
        {
            return Err(err(
                "fluid.kinematic_viscosity",
                "must be >= 0 (m^2/s; water: 1.01e-6)".into(),
            ));
        }
        if let Some(g) = &self.fluid.gravity {
            vec_len("fluid.gravity", g)?;
        }
        let m = &self.mps;
        positive(
            "mps.re_density",
            m.re_density,
            "particle spacings (paper: 2.1)",
        )?;
        if let Some(r) = m.re_laplacian {
            positive(
                "mps.re_laplacian",
                r,
                "particle spacings (4.0 in 2D, 3.1 in 3D)",
            )?;
        }
        if m.re_density < 1.5 || self.re_laplacian() < 1.5 {
            return Err(err(
                "mps.re_density",
                "influence radii below 1.5 dp leave particles without neighbours".into(),
            ));
        }
        if !(0.0..=1.0).contains(&m.gamma) {
            return Err(err(
                "mps.gamma",
                format!("must lie in [0, 1] (paper: 0.01; got {})", m.gamma),
            ));
        }
        if !(m.surface_beta > 0.0 && m.surface_beta < 1.0) {
            return Err(err(
                "mps.surface_beta",
                format!("must lie in (0, 1) (paper: 0.8; got {})", m.surface_beta),
            ));
        }
        if m.surface_alpha.is_nan() || m.surface_alpha <= 0.0 {
            return Err(err(
                "mps.surface_alpha",
                format!("must be > 0 (paper: 0.9; got {})", m.surface_alpha),
            ));
        }
        if !(m.collision_distance >= 0.0 && m.collision_distance < 1.0) {
            return Err(err(
                "mps.collision_distance",
                format!(
                    "must lie in [0, 1) dp (paper: 0.8; got {})",
                    m.collision_distance
                ),
            ));
        }
        if !(0.0..=1.0).contains(&m.collision_coefficient) {
            return Err(err(
                "mps.collision_coefficient",
                format!(
                    "must lie in [0, 1] (paper: 0.5; got {})",
                    m.collision_coefficient
                ),
            ));
        }
        if !(m.ppe_tolerance > 0.0 && m.ppe_tolerance < 1.0) {
            return Err(err(
                "mps.ppe_tolerance",
                format!("must lie in (0, 1), e.g. 1e-7 (got {})", m.ppe_tolerance),
            ));
        }
        if m.ppe_max_iterations == 0 {
            return Err(err("mps.ppe_max_iterations", "must be at least 1".into()));
        }
        positive("mps.courant_max", m.courant_max, "(e.g. 0.5)")?;
        if let Some(t) = self.domain.top_margin {
            if t.is_nan() || t < 0.0 {
                return Err(err("domain.top_margin", "must be >= 0 (m)".into()));
            }
        }
        let mut names = std::collections::HashSet::new();
        for (k, b) in self.bodies.iter().enumerate() {
            if !names.insert(b.name.clone()) {
                return Err(err(
                    &format!("bodies[{k}].name"),
                    format!("`{}` is used twice; give each body its own name", b.name),
                ));
            }
        }
        if !self.has_fluid() {
            crate::damping::validate(&self.damping_zones, d, None)
                .map_err(|(field, message)| err(&field, message))?;
            if self.bodies.is_empty() {
                return Err(err(
                    "fluid_blocks",
                    "a case needs at least one [[fluid_blocks]] table with `min` and `max`, or [[bodies]]".into(),
                ));
            }
            if s.dt.is_none() {
                return Err(err(
                    "simulation.dt",
                    "a structure-only case needs a fixed `dt` (s); `courant` follows the fluid"
                        .into(),
                ));
            }
            if self.tank.is_some() || !self.probes.is_empty() || self.wave_maker.is_some() {
                return Err(err(
                    if self.tank.is_some() {
                        "tank"
                    } else if self.wave_maker.is_some() {
                        "wave_maker"
                    } else {
                        "probes"
                    },
                    "a case without [[fluid_blocks]] has no fluid: remove it, or add fluid".into(),
                ));
            }
            if let Some(k) = self.bodies.iter().position(|b| b.boundary.is_some()) {
                return Err(err(
                    &format!("bodies[{k}].boundary"),
                    "boundary particles need fluid: add [[fluid_blocks]] and a [tank], or remove it"
                        .into(),
                ));
            }
            return Ok(());
        }
        let w = self.coupling.relaxation;
        if !(w > 0.0 && w <= 1.0) {
            return Err(err(
                "coupling.relaxation",
                format!("must lie in (0, 1] (got {w}); 1 is no relaxation"),
            ));
        }
        if self.coupling.iterations == 0 {
            return Err(err(
                "coupling.iterations",
                "must be at least 1 (1: the explicit scheme; more: sub-iterations)".into(),
            ));
        }
        if self.coupling.iterations > 1 && self.coupling.substeps != 1 {
            return Err(err(
                "coupling.iterations",
                format!(
                    "sub-iterations take one fluid step per structural step: set substeps = 1 (got {})",
                    self.coupling.substeps
                ),
            ));
        }
        let tol = self.coupling.tolerance;
        if !(tol > 0.0 && tol < 1.0) {
            return Err(err(
                "coupling.tolerance",
                format!("must lie in (0, 1) (got {tol}); 1e-3 is the default"),
            ));
        }
        if self.coupling.substeps == 0 {
            return Err(err(
                "coupling.substeps",
                "must be at least 1 (fluid steps per structural step)".into(),
            ));
        }
        let dp =
            match s.dp {
                Some(dp) => dp,
                None => return Err(err(
                    "simulation.dp",
                    "missing: a case with fluid needs the particle spacing `dp` (m), e.g. 0.005"
                        .into(),
                )),
            };
        positive("simulation.dp", dp, "metres, e.g. 0.005")?;
        let Some(tank) = &self.tank else {
            return Err(err(
                "tank",
                "missing: a case with fluid needs a [tank] table with `min` and `max`".into(),
            ));
        };
        vec_len("tank.min", &tank.min)?;
        vec_len("tank.max", &tank.max)?;
        for a in 0..d {
            if tank.max[a] - tank.min[a] < 2.0 * dp {
                return Err(err(
                    "tank.max",
                    format!("must exceed tank.min by at least 2 dp along axis {a}"),
                ));
            }
        }
        if let Some(l) = tank.layers {
            let need = self.min_layers();
            if l < need {
                return Err(err(
                    "tank.layers",
                    format!(
                        "{l} layers leave wall particles short of neighbours: use at least {need} \
                         (ceil of mps.re_density{}), or leave `layers` out",
                        if m.void_dirichlet {
                            " and of the Laplacian radius, as mps.void_dirichlet needs"
                        } else {
                            ""
                        }
                    ),
                ));
            }
        }
        let tol = 1e-9 * (1.0 + tank.max.iter().fold(0.0f64, |a, b| a.max(b.abs())));
        for (k, b) in self.fluid_blocks.iter().enumerate() {
            vec_len(&format!("fluid_blocks[{k}].min"), &b.min)?;
            vec_len(&format!("fluid_blocks[{k}].max"), &b.max)?;
            if let Some(v) = &b.velocity {
                vec_len(&format!("fluid_blocks[{k}].velocity"), v)?;
            }
            for a in 0..d {
                if b.max[a] <= b.min[a] {
                    return Err(err(
                        &format!("fluid_blocks[{k}].max"),
                        format!("must exceed `min` along axis {a}"),
                    ));
                }
                if b.min[a] < tank.min[a] - tol || b.max[a] > tank.max[a] + tol {
                    let which = if b.min[a] < tank.min[a] - tol {
                        "min"
                    } else {
                        "max"
                    };
                    return Err(err(
                        &format!("fluid_blocks[{k}].{which}"),
                        format!(
                            "the block [{:?}, {:?}] lies outside the tank [{:?}, {:?}] along axis {a}; move it inside the tank",
                            b.min, b.max, tank.min, tank.max
                        ),
                    ));
                }
            }
        }
        let mut names = std::collections::HashSet::new();
        for (k, p) in self.probes.iter().enumerate() {
            if p.name.is_empty() || p.name.contains(',') || p.name.contains('"') || p.name == "t" {
                return Err(err(
                    &format!("probes[{k}].name"),
                    format!("`{}` is not a usable CSV column name", p.name),
                ));
            }
            if !names.insert(p.name.clone()) {
                return Err(err(
                    &format!("probes[{k}].name"),
                    format!("`{}` is used twice", p.name),
                ));
            }
            vec_len(&format!("probes[{k}].point"), &p.point)?;
        }
        for (k, b) in self.bodies.iter().enumerate() {
            for (name, point) in &b.pressure_probes {
                let f = format!("bodies[{k}].pressure_probes.{name}");
                if b.boundary.is_none() {
                    return Err(err(
                        &f,
                        "a pressure probe reads the body's boundary particles: give the body a `boundary`".into(),
                    ));
                }
                if name.is_empty() || name.contains(',') || name.contains('"') || name == "t" {
                    return Err(err(&f, format!("`{name}` is not a usable CSV column name")));
                }
                if !names.insert(name.clone()) {
                    return Err(err(
                        &f,
                        format!("`{name}` names two probes: probes.csv needs one column each"),
                    ));
                }
                vec_len(&f, point)?;
            }
        }
        crate::damping::validate(&self.damping_zones, d, Some((&tank.min[..], &tank.max[..])))
            .map_err(|(field, message)| err(&field, message))?;
        if let Some(w) = &self.wave_maker {
            let bodies: Vec<(String, bool)> = self
                .bodies
                .iter()
                .map(|b| {
                    (
                        b.name.clone(),
                        b.kind == BodyKind::Rigid && b.motion == Motion::Prescribed,
                    )
                })
                .collect();
            crate::waves::validate(w, &bodies).map_err(|(field, message)| err(&field, message))?;
        }
        Ok(())
    }
}
