//! Checkpoints: the dynamic state of a [`Simulation`] in a small versioned
//! binary file, `DIR/checkpoints/checkpoint_<step>.bin`, from which
//! `mps-fem resume` continues the run bit for bit.
//!
//! Only what changes while a run goes is stored; the static parts (case
//! constants, matrices, the boundary maps) are rebuilt from the run's
//! `case.toml` by [`Simulation::from_case`], and every stored array must
//! match the shape the case gives (else the checkpoint is refused). One
//! list of the dynamic fields ([`Simulation::visit_state`] and the `visit`
//! functions below) serves both writing and reading.
//!
//! Layout (little-endian): magic `MPSFEMCK`, version u32, then the header
//! (dimension, step, time, the case's fingerprint, the CSV byte lengths,
//! the options the run was started with), the state, and an FNV-1a 64
//! checksum of everything before it, so that a half-written or damaged
//! file is detected. Floats are stored as their raw bits.

use crate::body::Body;
use crate::coupling::{Boundary, Coupling, InterfaceLoads};
use crate::fluid::Fluid;
use crate::particles::{Kind, Particles};
use crate::rigid::{Prescribed, RigidBody};
use crate::state::{Counters, Simulation};
use nalgebra::{Quaternion, SVector, UnitQuaternion, Vector3};
use std::fmt;
use std::path::{Path, PathBuf};

const MAGIC: &[u8; 8] = b"MPSFEMCK";
pub const VERSION: u32 = 2;
/// Checkpoints kept in a run folder (the newest ones).
pub const KEEP: usize = 2;

/// Why a checkpoint cannot be used.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckpointError(pub String);

impl fmt::Display for CheckpointError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for CheckpointError {}

fn err<T>(msg: impl Into<String>) -> Result<T, CheckpointError> {
    Err(CheckpointError(msg.into()))
}

/// FNV-1a, 64 bit: the file checksum and the case fingerprint.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// A fixed-size value stored as little-endian bytes.
pub trait Word: Copy {
    const SIZE: usize;
    fn put(self, out: &mut Vec<u8>);
    /// From exactly `SIZE` bytes; `None` for an invalid value.
    fn get(b: &[u8]) -> Option<Self>;
}

impl Word for u64 {
    const SIZE: usize = 8;
    fn put(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
    fn get(b: &[u8]) -> Option<Self> {
        Some(u64::from_le_bytes(b.try_into().ok()?))
    }
}

impl Word for f64 {
    const SIZE: usize = 8;
    fn put(self, out: &mut Vec<u8>) {
        self.to_bits().put(out);
    }
    fn get(b: &[u8]) -> Option<Self> {
        u64::get(b).map(f64::from_bits)
    }
}

impl Word for u32 {
    const SIZE: usize = 4;
    fn put(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
    fn get(b: &[u8]) -> Option<Self> {
        Some(u32::from_le_bytes(b.try_into().ok()?))
    }
}

impl Word for u8 {
    const SIZE: usize = 1;
    fn put(self, out: &mut Vec<u8>) {
        out.push(self);
    }
    fn get(b: &[u8]) -> Option<Self> {
        b.first().copied()
    }
}

impl Word for bool {
    const SIZE: usize = 1;
    fn put(self, out: &mut Vec<u8>) {
        out.push(u8::from(self));
    }
    fn get(b: &[u8]) -> Option<Self> {
        match b {
            [0] => Some(false),
            [1] => Some(true),
            _ => None,
        }
    }
}

impl Word for Kind {
    const SIZE: usize = 1;
    fn put(self, out: &mut Vec<u8>) {
        out.push(self as u8);
    }
    fn get(b: &[u8]) -> Option<Self> {
        Kind::from_u8(*b.first()?)
    }
}

impl<const N: usize> Word for SVector<f64, N> {
    const SIZE: usize = 8 * N;
    fn put(self, out: &mut Vec<u8>) {
        self.iter().for_each(|x| x.put(out));
    }
    fn get(b: &[u8]) -> Option<Self> {
        let mut v = SVector::<f64, N>::zeros();
        for (k, c) in b.chunks_exact(8).enumerate() {
            v[k] = f64::get(c)?;
        }
        Some(v)
    }
}

/// One pass over the dynamic state: writing it out or reading it back in
/// place. Reading checks that every array has the length the case gives.
pub enum Pass<'a> {
    Save(&'a mut Vec<u8>),
    Load { bytes: &'a [u8], at: usize },
}

impl Pass<'_> {
    fn take(&mut self, n: usize, what: &str) -> Result<&[u8], CheckpointError> {
        match self {
            Pass::Load { bytes, at } => {
                if *at + n > bytes.len() {
                    return err(format!("the file ends inside `{what}`"));
                }
                let s = &bytes[*at..*at + n];
                *at += n;
                Ok(s)
            }
            Pass::Save(_) => unreachable!("take is for loading"),
        }
    }

    /// One value.
    pub fn value<T: Word>(&mut self, what: &str, x: &mut T) -> Result<(), CheckpointError> {
        match self {
            Pass::Save(out) => {
                x.put(out);
                Ok(())
            }
            Pass::Load { .. } => {
                let b = self.take(T::SIZE, what)?;
                *x = T::get(b).ok_or_else(|| CheckpointError(format!("invalid `{what}`")))?;
                Ok(())
            }
        }
    }

    /// A usize stored as u64.
    pub fn size(&mut self, what: &str, x: &mut usize) -> Result<(), CheckpointError> {
        let mut v = *x as u64;
        self.value(what, &mut v)?;
        *x = usize::try_from(v).map_err(|_| CheckpointError(format!("invalid `{what}`")))?;
        Ok(())
    }

    /// An array whose length the case fixes: a different stored length
    /// means the checkpoint belongs to another case.
    pub fn array<T: Word>(&mut self, what: &str, v: &mut [T]) -> Result<(), CheckpointError> {
        let mut n = v.len() as u64;
        self.value(&format!("{what} length"), &mut n)?;
        if n != v.len() as u64 {
            return err(format!(
                "`{what}` holds {n} values in the checkpoint but {} in the case: the checkpoint \
                 belongs to another case (or another --dp)",
                v.len()
            ));
        }
        match self {
            Pass::Save(out) => {
                out.reserve(v.len() * T::SIZE);
                v.iter().for_each(|x| x.put(out));
            }
            Pass::Load { .. } => {
                let b = self.take(v.len() * T::SIZE, what)?;
                for (x, c) in v.iter_mut().zip(b.chunks_exact(T::SIZE)) {
                    *x = T::get(c).ok_or_else(|| CheckpointError(format!("invalid `{what}`")))?;
                }
            }
        }
        Ok(())
    }

    /// An array of any length (bounded by the file's size when read).
    pub fn any_array<T: Word + Default>(
        &mut self,
        what: &str,
        v: &mut Vec<T>,
    ) -> Result<(), CheckpointError> {
        let mut n = v.len() as u64;
        self.value(&format!("{what} length"), &mut n)?;
        if let Pass::Load { bytes, at } = self {
            if n > ((bytes.len() - *at) / T::SIZE) as u64 {
                return err(format!("the file ends inside `{what}`"));
            }
            v.clear();
            v.resize(n as usize, T::default());
        }
        self.array(what, v)
    }

    /// A marker between sections: a file read with another field list
    /// (another version of the program) fails here, naming the section.
    pub fn section(&mut self, name: &str) -> Result<(), CheckpointError> {
        let tag = fnv1a(name.as_bytes());
        let mut t = tag;
        self.value(name, &mut t)?;
        if t != tag {
            return err(format!(
                "section `{name}` not where expected: the file was written by another version"
            ));
        }
        Ok(())
    }

    /// A flag for an optional part: `Some` where the case has one.
    fn present(&mut self, what: &str, has: bool) -> Result<(), CheckpointError> {
        let mut h = has;
        self.value(what, &mut h)?;
        if h != has {
            return err(format!(
                "`{what}` is {} in the checkpoint but {} in the case: the checkpoint belongs to another case",
                if h { "present" } else { "absent" },
                if has { "present" } else { "absent" }
            ));
        }
        Ok(())
    }
}

fn visit_particles<const D: usize>(
    p: &mut Particles<D>,
    v: &mut Pass,
) -> Result<(), CheckpointError> {
    v.section("particles")?;
    v.array("particle ids", &mut p.id)?;
    v.array("particle kinds", &mut p.kind)?;
    v.array("positions", &mut p.pos)?;
    v.array("velocities", &mut p.vel)?;
    // The PPE's warm start is the pressure itself.
    v.array("pressures", &mut p.pressure)?;
    v.array("free-surface flags", &mut p.free_surface)?;
    v.array("dummy wall references", &mut p.wall_ref)?;
    v.array("particle bodies", &mut p.body)
}

/// What the case fixes for each particle id: its kind, its dummy's wall
/// reference and its body. A checkpoint must agree with it, or its ids
/// would index past the arrays (a crafted or mismatched file).
struct Identity {
    by_id: Vec<(Kind, u32, u32)>,
}

impl Identity {
    fn of<const D: usize>(p: &Particles<D>) -> Identity {
        let mut by_id = vec![(Kind::Fluid, 0, 0); p.len()];
        for k in 0..p.len() {
            if let Some(e) = by_id.get_mut(p.id[k] as usize) {
                *e = (p.kind[k], p.wall_ref[k], p.body[k]);
            }
        }
        Identity { by_id }
    }

    /// Checks that the loaded ids are a permutation of the case's, each
    /// with the case's kind, wall reference and body.
    fn check<const D: usize>(&self, p: &Particles<D>) -> Result<(), CheckpointError> {
        let mut seen = vec![false; self.by_id.len()];
        for k in 0..p.len() {
            let id = p.id[k] as usize;
            let Some(&(kind, wall, body)) = self.by_id.get(id) else {
                return err(format!(
                    "particle {k} has id {id}, but the case has {} particles: the checkpoint is                      damaged or belongs to another case",
                    self.by_id.len()
                ));
            };
            if std::mem::replace(&mut seen[id], true) {
                return err(format!(
                    "particle id {id} appears twice: the checkpoint is damaged"
                ));
            }
            if (p.kind[k], p.wall_ref[k], p.body[k]) != (kind, wall, body) {
                return err(format!(
                    "particle id {id} differs from the case's in its kind, dummy wall reference                      or body: the checkpoint belongs to another case"
                ));
            }
        }
        Ok(())
    }
}

fn visit_fluid<const D: usize>(f: &mut Fluid<D>, v: &mut Pass) -> Result<(), CheckpointError> {
    let case = matches!(v, Pass::Load { .. }).then(|| Identity::of(&f.particles));
    visit_particles(&mut f.particles, v)?;
    if let Some(case) = case {
        case.check(&f.particles)?;
    }
    v.section("neighbour search")?;
    // The positions of the last neighbour search: the next step's
    // viscosity and collisions use that list, rebuilt from them on load.
    let mut searched = f.has_list();
    v.value("neighbour list built", &mut searched)?;
    let mut at = f.search_positions();
    v.array("positions at the last neighbour search", &mut at)?;
    let t = &mut f.times;
    for (name, x) in [
        ("neighbour time", &mut t.neighbours),
        ("assembly time", &mut t.ppe_assembly),
        ("solve time", &mut t.ppe_solve),
        ("rest time", &mut t.rest),
    ] {
        v.value(name, x)?;
    }
    if let Pass::Load { .. } = v {
        if !searched {
            // Taken before the first step (a retry window's start): that
            // step searches anyway.
            f.invalidate();
            return Ok(());
        }
        f.restore_search(at).map_err(|e| {
            CheckpointError(format!(
                "the neighbour search of the checkpoint cannot be rebuilt: {e}"
            ))
        })?;
    }
    Ok(())
}

fn visit_rigid(r: &mut RigidBody, v: &mut Pass) -> Result<(), CheckpointError> {
    v.value("position", &mut r.position)?;
    v.value("velocity", &mut r.velocity)?;
    let mut q = r.orientation.into_inner().coords;
    v.value("orientation", &mut q)?;
    r.orientation = UnitQuaternion::new_unchecked(Quaternion::from(q));
    v.value("angular velocity", &mut r.omega)?;
    v.value("acceleration", &mut r.acceleration)?;
    v.value("angular acceleration", &mut r.angular_acceleration)?;
    let mut has = r.prescribed.is_some();
    v.value("prescribed motion flag", &mut has)?;
    let mut p = r.prescribed.unwrap_or(Prescribed {
        velocity: Vector3::zeros(),
        omega: Vector3::zeros(),
    });
    if has {
        v.value("prescribed velocity", &mut p.velocity)?;
        v.value("prescribed angular velocity", &mut p.omega)?;
    }
    r.prescribed = has.then_some(p);
    Ok(())
}

/// A list of (force, moment) pairs, flattened.
fn visit_pairs(
    what: &str,
    pairs: &mut Vec<(Vector3<f64>, Vector3<f64>)>,
    v: &mut Pass,
) -> Result<(), CheckpointError> {
    let mut flat: Vec<Vector3<f64>> = pairs.iter().flat_map(|(f, m)| [*f, *m]).collect();
    v.any_array(what, &mut flat)?;
    if !flat.len().is_multiple_of(2) {
        return err(format!("`{what}` holds an odd number of vectors"));
    }
    *pairs = flat.chunks_exact(2).map(|c| (c[0], c[1])).collect();
    Ok(())
}

fn visit_boundary(b: &mut Boundary, v: &mut Pass) -> Result<(), CheckpointError> {
    // The pressure-averaging window (Eqs. 23-24).
    let mut sums: Vec<f64> = b.particles.iter().map(|p| p.pressure_sum).collect();
    v.array("boundary pressure sums", &mut sums)?;
    b.particles
        .iter_mut()
        .zip(&sums)
        .for_each(|(p, s)| p.pressure_sum = *s);
    v.size("pressure samples", &mut b.samples)?;
    v.value("fluid force", &mut b.force)?;
    v.value("fluid moment", &mut b.moment)?;
    v.value("boundary speed", &mut b.max_speed)?;
    v.value("force history 1", &mut b.force_history[0])?;
    v.value("force history 2", &mut b.force_history[1])?;
    let mut flips = u64::from(b.flips);
    v.value("force flips", &mut flips)?;
    b.flips = flips as u32;
    v.value("mean pressure", &mut b.mean_pressure)?;
    // The relaxed loads of the last structural step.
    let mut has = b.used.is_some();
    v.value("relaxed loads flag", &mut has)?;
    if has {
        let mut l = b.used.take().unwrap_or(InterfaceLoads {
            force: Vector3::zeros(),
            moment: Vector3::zeros(),
            nodal: Vec::new(),
        });
        v.value("relaxed force", &mut l.force)?;
        v.value("relaxed moment", &mut l.moment)?;
        visit_pairs("relaxed nodal loads", &mut l.nodal, v)?;
        b.used = Some(l);
    } else {
        b.used = None;
    }
    Ok(())
}

fn visit_body(b: &mut Body, v: &mut Pass) -> Result<(), CheckpointError> {
    v.section(&format!("body {}", b.name))?;
    visit_rigid(&mut b.rigid, v)?;
    v.value("applied force", &mut b.applied_force)?;
    v.value("applied moment", &mut b.applied_moment)?;
    visit_pairs("fluid nodal loads", &mut b.loads.fluid, v)?;
    let mut slack: Vec<bool> = b.moorings.iter().map(|m| m.slack).collect();
    v.array("mooring slack flags", &mut slack)?;
    b.moorings
        .iter_mut()
        .zip(&slack)
        .for_each(|(m, s)| m.slack = *s);
    v.present("elastic model", b.elastic.is_some())?;
    if let Some(e) = &mut b.elastic {
        // The Newmark history.
        let nm = &mut e.newmark;
        v.array("Newmark u", &mut nm.u)?;
        v.array("Newmark v", &mut nm.v)?;
        v.array("Newmark a", &mut nm.a)?;
        let mut dt = nm.dt;
        v.value("Newmark dt", &mut dt)?;
        v.size("linear iterations", &mut nm.last_iterations)?;
        v.size("Newton iterations", &mut e.newton_iterations.0)?;
        v.size("Newton iterations in all", &mut e.newton_iterations.1)?;
        if let Pass::Load { .. } = v {
            // The effective stiffness is factorised at the stored step.
            if dt != e.newmark.dt {
                e.newmark.set_dt(dt).map_err(|er| {
                    CheckpointError(format!(
                        "body `{}`: refactorising at dt = {dt}: {er}",
                        b.name
                    ))
                })?;
            }
        }
    }
    v.present("boundary particles", b.boundary.is_some())?;
    if let Some(bd) = &mut b.boundary {
        visit_boundary(bd, v)?;
    }
    Ok(())
}

fn visit_coupling(c: &mut Coupling, v: &mut Pass) -> Result<(), CheckpointError> {
    v.section("coupling")?;
    v.value("sub-iterations", &mut c.sub_iterations)?;
    v.value("unconverged sub-iterations", &mut c.unconverged)?;
    v.size("fluid steps since the structural step", &mut c.count)?;
    v.value("time since the structural step", &mut c.elapsed)?;
    v.value("structural steps", &mut c.structural_steps)?;
    v.value("added-mass warnings", &mut c.warning_count)
}

fn visit_counters(c: &mut Counters, v: &mut Pass) -> Result<(), CheckpointError> {
    v.section("counters")?;
    v.value("next frame", &mut c.next_frame)?;
    v.value("PPE solves", &mut c.ppe_solves)?;
    v.value("PPE iterations", &mut c.ppe_iterations)?;
    v.value("PPE misses", &mut c.ppe_unconverged)?;
    v.value("PPE misses in a row", &mut c.ppe_misses_in_a_row)?;
    v.value("retried steps", &mut c.retried_steps)?;
    v.value("collisions", &mut c.collisions)?;
    v.value("largest Courant number", &mut c.max_courant)
}

impl<const D: usize> Simulation<D> {
    /// Writes (`Pass::Save`) or restores (`Pass::Load`) every field that
    /// changes during a run. The end time is not among them: `resume
    /// --end` may move it.
    pub fn visit_state(&mut self, v: &mut Pass) -> Result<(), CheckpointError> {
        v.section("clock")?;
        v.value("time", &mut self.time)?;
        v.value("step", &mut self.step)?;
        v.value("dt", &mut self.dt)?;
        visit_counters(&mut self.counters, v)?;
        v.present("fluid", self.fluid.is_some())?;
        if let Some(f) = &mut self.fluid {
            visit_fluid(f, v)?;
        }
        let mut n = self.bodies.len();
        v.size("bodies", &mut n)?;
        if n != self.bodies.len() {
            return err(format!(
                "the checkpoint holds {n} bodies, the case {}: the checkpoint belongs to another case",
                self.bodies.len()
            ));
        }
        for b in &mut self.bodies {
            visit_body(b, v)?;
        }
        visit_coupling(&mut self.coupling, v)?;
        v.section("end")
    }
}

/// What a checkpoint says about the run besides the state.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Header {
    pub dimension: u64,
    pub step: u64,
    pub time: f64,
    /// [`case_fingerprint`] of the case as run.
    pub case: u64,
    /// Where the case was read from (its relative file references resolve
    /// against it).
    pub case_path: String,
    /// Byte lengths of probes.csv, bodies.csv and nodes.csv when written.
    pub csv_lengths: [u64; 3],
    /// `run --all-nodes`.
    pub all_nodes: bool,
    /// Wall time of the run so far (s).
    pub wall_s: f64,
}

impl Header {
    fn visit(&mut self, v: &mut Pass) -> Result<(), CheckpointError> {
        v.section("header")?;
        v.value("dimension", &mut self.dimension)?;
        v.value("step", &mut self.step)?;
        v.value("time", &mut self.time)?;
        v.value("case fingerprint", &mut self.case)?;
        let mut p = self.case_path.clone().into_bytes();
        v.any_array("case path", &mut p)?;
        self.case_path =
            String::from_utf8(p).map_err(|_| CheckpointError("invalid `case path`".into()))?;
        for (k, x) in self.csv_lengths.iter_mut().enumerate() {
            v.value(&format!("CSV length {k}"), x)?;
        }
        v.value("all nodes", &mut self.all_nodes)?;
        v.value("wall time", &mut self.wall_s)
    }
}

/// The case's fingerprint: its TOML as run, with the end time (which
/// `resume --end` may change) and the checkpoint settings left out.
pub fn case_fingerprint(case: &crate::case::Case) -> u64 {
    let mut c = case.clone();
    c.simulation.end_time = 0.0;
    c.simulation.checkpoint_every_steps = None;
    c.simulation.checkpoint_every_minutes = None;
    // A policy for trouble that has not happened yet: `resume` may add it.
    c.simulation.retries = 0;
    fnv1a(toml::to_string(&c).expect("a case serialises").as_bytes())
}

/// The bytes of a checkpoint.
pub fn encode<const D: usize>(
    header: &Header,
    sim: &mut Simulation<D>,
) -> Result<Vec<u8>, CheckpointError> {
    let mut out = Vec::new();
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    let mut h = header.clone();
    let mut v = Pass::Save(&mut out);
    h.visit(&mut v)?;
    sim.visit_state(&mut v)?;
    let sum = fnv1a(&out);
    out.extend_from_slice(&sum.to_le_bytes());
    Ok(out)
}

/// The header of a checkpoint's bytes, after checking magic, version and
/// checksum; returns it with the offset where the state starts.
pub fn decode_header(bytes: &[u8]) -> Result<(Header, usize), CheckpointError> {
    if bytes.len() < 20 || &bytes[..8] != MAGIC {
        return err("not a checkpoint (no MPSFEMCK magic)");
    }
    let (body, tail) = bytes.split_at(bytes.len() - 8);
    let sum = u64::from_le_bytes(tail.try_into().expect("8 bytes"));
    if fnv1a(body) != sum {
        return err("checksum mismatch: the file is incomplete or damaged");
    }
    let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    if version != VERSION {
        return err(format!(
            "version {version}; this mps-fem reads version {VERSION}"
        ));
    }
    let mut h = Header::default();
    let mut v = Pass::Load {
        bytes: body,
        at: 12,
    };
    h.visit(&mut v)?;
    let Pass::Load { at, .. } = v else {
        unreachable!()
    };
    Ok((h, at))
}

/// Restores `sim` (built from the same case) from a checkpoint's bytes.
pub fn restore<const D: usize>(
    bytes: &[u8],
    sim: &mut Simulation<D>,
) -> Result<Header, CheckpointError> {
    let (h, at) = decode_header(bytes)?;
    if h.dimension != D as u64 {
        return err(format!("a {}D checkpoint for a {D}D case", h.dimension));
    }
    let body = &bytes[..bytes.len() - 8];
    let mut v = Pass::Load { bytes: body, at };
    sim.visit_state(&mut v)?;
    let Pass::Load { at, .. } = v else {
        unreachable!()
    };
    if at != body.len() {
        return err(format!(
            "{} bytes left over after the state: the checkpoint belongs to another case",
            body.len() - at
        ));
    }
    sim.turn_faces();
    Ok(h)
}

/// The checkpoint folder of a run folder.
pub fn folder(dir: &Path) -> PathBuf {
    dir.join("checkpoints")
}

pub fn file_name(step: u64) -> String {
    format!("checkpoint_{step:09}.bin")
}

/// The checkpoints of a run folder, newest (largest step) first.
pub fn list(dir: &Path) -> Vec<(u64, PathBuf)> {
    let Ok(rd) = std::fs::read_dir(folder(dir)) else {
        return Vec::new();
    };
    let mut v: Vec<(u64, PathBuf)> = rd
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let step = name
                .strip_prefix("checkpoint_")?
                .strip_suffix(".bin")?
                .parse()
                .ok()?;
            Some((step, e.path()))
        })
        .collect();
    v.sort_by_key(|c| std::cmp::Reverse(c.0));
    v
}

/// Writes a checkpoint (temporary name, fsync, rename) and removes all
/// but the newest [`KEEP`]. On failure the older checkpoints stay intact.
pub fn save(dir: &Path, step: u64, bytes: &[u8]) -> std::io::Result<PathBuf> {
    let d = folder(dir);
    std::fs::create_dir_all(&d)?;
    let path = d.join(file_name(step));
    crate::frame::write_atomic(&path, bytes)
        .map_err(|e| std::io::Error::new(e.kind(), format!("writing {}: {e}", path.display())))?;
    for (_, old) in list(dir).into_iter().skip(KEEP) {
        let _ = std::fs::remove_file(old);
    }
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn words_round_trip_and_a_flipped_bit_fails_the_checksum() {
        let mut out = Vec::new();
        let mut v = Pass::Save(&mut out);
        let (mut a, mut b, mut c) = (-0.0f64, f64::MIN_POSITIVE, vec![7u32, u32::MAX]);
        v.value("a", &mut a).unwrap();
        v.value("b", &mut b).unwrap();
        v.any_array("c", &mut c).unwrap();
        let (mut a2, mut b2, mut c2) = (1.0, 1.0, Vec::new());
        let mut r = Pass::Load { bytes: &out, at: 0 };
        r.value("a", &mut a2).unwrap();
        r.value("b", &mut b2).unwrap();
        r.any_array("c", &mut c2).unwrap();
        assert_eq!(
            (a.to_bits(), b.to_bits(), &c),
            (a2.to_bits(), b2.to_bits(), &c2)
        );
        // A truncated array is refused, not allocated.
        let mut r = Pass::Load {
            bytes: &out[..20],
            at: 16,
        };
        let mut huge: Vec<u64> = Vec::new();
        assert!(r.any_array("c", &mut huge).is_err());
        let h = Header {
            dimension: 2,
            case_path: "x.toml".into(),
            ..Header::default()
        };
        let mut bytes = Vec::new();
        bytes.extend_from_slice(MAGIC);
        bytes.extend_from_slice(&VERSION.to_le_bytes());
        h.clone().visit(&mut Pass::Save(&mut bytes)).unwrap();
        let sum = fnv1a(&bytes);
        bytes.extend_from_slice(&sum.to_le_bytes());
        assert_eq!(decode_header(&bytes).unwrap().0, h);
        bytes[14] ^= 1;
        assert!(decode_header(&bytes).unwrap_err().0.contains("checksum"));
    }

    /// A checkpoint whose checksum is right but whose particle ids do not
    /// fit the case (a crafted file; the fuzzer's first find panicked in
    /// the neighbour search) is refused, and a sound one still restores.
    #[test]
    fn particle_ids_that_do_not_fit_the_case_are_refused() {
        let path = Path::new("checkpoint-case.toml");
        let case =
            crate::case::Case::parse(include_str!("../../fuzz/seeds/checkpoint-case.toml"), path)
                .unwrap();
        let fresh = Simulation::<2>::from_case(&case, path).unwrap();
        let h = Header {
            dimension: 2,
            ..Header::default()
        };
        let mut sim = fresh.clone();
        sim.advance().unwrap();
        let good = encode(&h, &mut sim.clone()).unwrap();
        restore(&good, &mut fresh.clone()).unwrap();
        let n = sim.fluid().particles.len() as u32;
        let damage = |f: &dyn Fn(&mut Particles<2>)| {
            let mut bad = sim.clone();
            f(&mut bad.fluid_mut().particles);
            let bytes = encode(&h, &mut bad).unwrap();
            restore(&bytes, &mut fresh.clone()).unwrap_err().0
        };
        assert!(damage(&|p| p.id[3] = 4 * n).contains("has id"));
        assert!(damage(&|p| p.id[3] = p.id[4]).contains("twice"));
        let dummy = sim
            .fluid()
            .particles
            .kind
            .iter()
            .position(|&k| k == Kind::Dummy)
            .unwrap();
        assert!(damage(&|p| p.wall_ref[dummy] ^= 1).contains("another case"));
        assert!(damage(&|p| p.kind[dummy] = Kind::Fluid).contains("another case"));
    }
}
