//! Frames: the whole particle state at one output time, in a compact binary
//! file written to a temporary name and renamed, so a reader sees a frame
//! whole or not at all.
//!
//! Layout (little-endian, version 1): `MPSFRAME`, u32 version, u32 dim,
//! u64 step, f64 time, u64 n; then id u32[n], kind u8[n], free_surface
//! u8[n], position f64[n*dim], velocity f64[n*dim], pressure f64[n];
//! then `ENDFRAME`. Particles are in id order.

use crate::particles::{Kind, Particles};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

const MAGIC: &[u8; 8] = b"MPSFRAME";
const END: &[u8; 8] = b"ENDFRAME";
pub const VERSION: u32 = 1;

/// A frame read back (dimension-free: vectors padded to 3 components).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Frame {
    pub dim: usize,
    pub step: u64,
    pub time: f64,
    pub id: Vec<u32>,
    pub kind: Vec<u8>,
    pub free_surface: Vec<u8>,
    pub pos: Vec<[f64; 3]>,
    pub vel: Vec<[f64; 3]>,
    pub pressure: Vec<f64>,
}

/// The whole of a file, or of stdin for `-`, with the name messages use
/// (`<stdin>` for `-`).
pub fn read_input(path: &Path) -> Result<(String, Vec<u8>), String> {
    let shown = if path.as_os_str() == "-" {
        "<stdin>".to_string()
    } else {
        path.display().to_string()
    };
    let mut bytes = Vec::new();
    let got = if path.as_os_str() == "-" {
        std::io::stdin().lock().read_to_end(&mut bytes).map(|_| ())
    } else {
        std::fs::File::open(path).and_then(|mut f| f.read_to_end(&mut bytes).map(|_| ()))
    };
    got.map_err(|e| format!("{shown}: cannot read: {e}"))?;
    Ok((shown, bytes))
}

/// The file name of frame k.
pub fn file_name(k: u64) -> String {
    format!("frame_{k:06}.bin")
}

/// Writes the particles in id order (ids are 0..n).
pub fn write<const D: usize>(
    path: &Path,
    step: u64,
    time: f64,
    p: &Particles<D>,
) -> std::io::Result<()> {
    let n = p.len();
    let mut order = vec![0u32; n];
    for (k, &id) in p.id.iter().enumerate() {
        order[id as usize] = k as u32;
    }
    let mut buf: Vec<u8> = Vec::with_capacity(48 + n * (6 + 8 * (2 * D + 1)) + 8);
    buf.extend_from_slice(MAGIC);
    buf.extend_from_slice(&VERSION.to_le_bytes());
    buf.extend_from_slice(&(D as u32).to_le_bytes());
    buf.extend_from_slice(&step.to_le_bytes());
    buf.extend_from_slice(&time.to_le_bytes());
    buf.extend_from_slice(&(n as u64).to_le_bytes());
    for &k in &order {
        buf.extend_from_slice(&p.id[k as usize].to_le_bytes());
    }
    for &k in &order {
        buf.push(p.kind[k as usize] as u8);
    }
    for &k in &order {
        buf.push(u8::from(p.free_surface[k as usize]));
    }
    for &k in &order {
        for a in 0..D {
            buf.extend_from_slice(&p.pos[k as usize][a].to_le_bytes());
        }
    }
    for &k in &order {
        for a in 0..D {
            buf.extend_from_slice(&p.vel[k as usize][a].to_le_bytes());
        }
    }
    for &k in &order {
        buf.extend_from_slice(&p.pressure[k as usize].to_le_bytes());
    }
    buf.extend_from_slice(END);
    write_atomic(path, &buf)
}

/// Writes `bytes` to `path` through a temporary file in the same folder,
/// synced and renamed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomic_with(path, |f| f.write_all(bytes))
}

/// What [`write_atomic`] does, for a file written by `write` (straight to
/// the file: buffer large writes yourself): a temporary file `.NAME.tmp`
/// in the same folder, synced and renamed; removed again if `write` fails.
pub fn write_atomic_with<T>(
    path: &Path,
    write: impl FnOnce(&mut std::fs::File) -> std::io::Result<T>,
) -> std::io::Result<T> {
    let tmp = temporary(path);
    let done = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        let out = write(&mut f)?;
        f.sync_all()?;
        Ok(out)
    })();
    match done.and_then(|out| std::fs::rename(&tmp, path).map(|_| out)) {
        Ok(out) => {
            // The rename itself reaches the disk with the folder (where
            // supported).
            if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                if let Ok(d) = std::fs::File::open(dir) {
                    let _ = d.sync_all();
                }
            }
            Ok(out)
        }
        Err(e) => {
            // A full disk: the half-written temporary goes, the old file stays.
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

/// The temporary name a file is written under before its rename:
/// `.NAME.tmp` in the same folder.
fn temporary(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp"))
}

/// A file written under its temporary name, waiting for sync and rename.
type Pending = (std::fs::File, PathBuf, PathBuf);

/// [`write_atomic_with`] with the sync and the rename done on a thread of
/// its own, in the order the files were written: the writers go on while
/// the disk catches up, and a file still appears under its name only once
/// it is synced. At most `depth` written files wait (then `write` waits);
/// [`Syncer::finish`] waits for all and gives the first error.
pub struct Syncer {
    tx: Option<std::sync::mpsc::SyncSender<Pending>>,
    thread: Option<std::thread::JoinHandle<std::io::Result<()>>>,
}

impl Syncer {
    pub fn new(depth: usize) -> Syncer {
        let (tx, rx) = std::sync::mpsc::sync_channel::<Pending>(depth);
        let thread = std::thread::spawn(move || {
            let mut first = Ok(());
            for (f, tmp, path) in rx {
                let done = f.sync_all().and_then(|_| {
                    drop(f);
                    std::fs::rename(&tmp, &path)
                });
                if let Err(e) = done {
                    let _ = std::fs::remove_file(&tmp);
                    if first.is_ok() {
                        first = Err(std::io::Error::new(
                            e.kind(),
                            format!("{}: {e}", path.display()),
                        ));
                    }
                }
            }
            first
        });
        Syncer {
            tx: Some(tx),
            thread: Some(thread),
        }
    }

    /// Writes `path` as [`write_atomic_with`] does, leaving the sync and
    /// the rename to the syncer's thread.
    pub fn write<T>(
        &self,
        path: &Path,
        write: impl FnOnce(&mut std::fs::File) -> std::io::Result<T>,
    ) -> std::io::Result<T> {
        let tmp = temporary(path);
        let written = std::fs::File::create(&tmp).and_then(|mut f| write(&mut f).map(|t| (f, t)));
        let (f, out) = match written {
            Ok(x) => x,
            Err(e) => {
                let _ = std::fs::remove_file(&tmp);
                return Err(e);
            }
        };
        let tx = self.tx.as_ref().expect("a syncer not finished");
        if tx.send((f, tmp.clone(), path.to_path_buf())).is_err() {
            let _ = std::fs::remove_file(&tmp);
            return Err(std::io::Error::other("the sync thread has stopped"));
        }
        Ok(out)
    }

    /// Waits until every file written is synced and renamed.
    pub fn finish(mut self) -> std::io::Result<()> {
        self.tx.take();
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(r)) => r,
            _ => Err(std::io::Error::other("the sync thread panicked")),
        }
    }
}

impl Drop for Syncer {
    fn drop(&mut self) {
        self.tx.take();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn bad(path: &Path, what: &str) -> std::io::Error {
    std::io::Error::new(
        std::io::ErrorKind::InvalidData,
        format!("{}: {what}", path.display()),
    )
}

/// The step and time of a frame from its header alone (a frame whose tail
/// is missing still names its time).
pub fn read_header(path: &Path) -> std::io::Result<(u64, f64)> {
    let mut head = [0u8; 32];
    std::fs::File::open(path)?
        .read_exact(&mut head)
        .map_err(|_| bad(path, "truncated frame"))?;
    if &head[..8] != MAGIC {
        return Err(bad(path, "not an mps-fem frame"));
    }
    let step = u64::from_le_bytes(head[16..24].try_into().unwrap());
    let time = f64::from_le_bytes(head[24..32].try_into().unwrap());
    Ok((step, time))
}

/// Reads a frame, refusing a truncated or foreign file.
pub fn read(path: &Path) -> std::io::Result<Frame> {
    let mut f = Frame::default();
    read_into(path, &mut Vec::new(), &mut f)?;
    Ok(f)
}

/// [`read`] into `out`, reusing its arrays and `buf` (the file's bytes)
/// from an earlier frame: no allocation when the sizes do not grow. On
/// error `out` holds no frame in particular.
pub fn read_into(path: &Path, buf: &mut Vec<u8>, out: &mut Frame) -> std::io::Result<()> {
    buf.clear();
    std::fs::File::open(path)?.read_to_end(buf)?;
    let bytes = &buf[..];
    let mut at = 0usize;
    let mut take = |k: usize| -> std::io::Result<&[u8]> {
        if at + k > bytes.len() {
            return Err(bad(path, "truncated frame"));
        }
        at += k;
        Ok(&bytes[at - k..at])
    };
    if take(8)? != MAGIC {
        return Err(bad(path, "not an mps-fem frame"));
    }
    let u32_ = |b: &[u8]| u32::from_le_bytes(b.try_into().unwrap());
    let u64_ = |b: &[u8]| u64::from_le_bytes(b.try_into().unwrap());
    let f64_ = |b: &[u8]| f64::from_le_bytes(b.try_into().unwrap());
    let version = u32_(take(4)?);
    if version != VERSION {
        return Err(bad(
            path,
            &format!("frame version {version}, this post reads {VERSION}"),
        ));
    }
    let dim = u32_(take(4)?) as usize;
    if dim != 2 && dim != 3 {
        return Err(bad(path, "dimension is not 2 or 3"));
    }
    out.dim = dim;
    out.step = u64_(take(8)?);
    out.time = f64_(take(8)?);
    let n = u64_(take(8)?) as usize;
    // Each particle takes id, kind, flag, position, velocity and pressure.
    if n.saturating_mul(6 + 8 * (2 * dim + 1)) > bytes.len() {
        return Err(bad(
            path,
            "particle count larger than the file: truncated frame",
        ));
    }
    out.id.clear();
    out.id.extend(take(4 * n)?.chunks_exact(4).map(u32_));
    out.kind.clear();
    out.kind.extend_from_slice(take(n)?);
    if out.kind.iter().any(|&k| Kind::from_u8(k).is_none()) {
        return Err(bad(path, "unknown particle kind"));
    }
    out.free_surface.clear();
    out.free_surface.extend_from_slice(take(n)?);
    let vecs = |b: &[u8], v: &mut Vec<[f64; 3]>| {
        v.clear();
        v.extend(b.chunks_exact(8 * dim).map(|c| {
            let mut v = [0.0; 3];
            for a in 0..dim {
                v[a] = f64_(&c[8 * a..8 * a + 8]);
            }
            v
        }));
    };
    vecs(take(8 * dim * n)?, &mut out.pos);
    vecs(take(8 * dim * n)?, &mut out.vel);
    out.pressure.clear();
    out.pressure.extend(take(8 * n)?.chunks_exact(8).map(f64_));
    if take(8)? != END {
        return Err(bad(path, "frame does not end where it should"));
    }
    Ok(())
}

/// The whole frames of a run folder, in frame order (temporary files skipped).
pub fn list(run_dir: &Path) -> std::io::Result<Vec<(u64, PathBuf)>> {
    list_named(run_dir, "frame_", ".bin")
}

/// Files `frames/PREFIX<k>SUFFIX` of a run folder, in order of k.
fn list_named(run_dir: &Path, prefix: &str, suffix: &str) -> std::io::Result<Vec<(u64, PathBuf)>> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(run_dir.join("frames"))? {
        let e = e?;
        let name = e.file_name().to_string_lossy().into_owned();
        if let Some(k) = name
            .strip_prefix(prefix)
            .and_then(|r| r.strip_suffix(suffix))
        {
            if let Ok(k) = k.parse::<u64>() {
                out.push((k, e.path()));
            }
        }
    }
    out.sort();
    Ok(out)
}

/// The structures at one output time (`frames/structure_NNNNNN.json`,
/// written whole by rename like the particle frames).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StructureFrame {
    pub version: u32,
    pub dim: usize,
    pub step: u64,
    pub time: f64,
    pub bodies: Vec<BodyFrame>,
}

/// One body in a structure frame.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BodyFrame {
    pub name: String,
    /// "rigid", "beam" or "solid".
    pub kind: String,
    /// Centre of gravity (global) and Euler angles [alpha, beta, theta].
    pub cg: [f64; 3],
    pub euler_angles: [f64; 3],
    /// Node positions, global and deformed (a rigid body: its cg).
    pub points: Vec<[f64; 3]>,
    /// Elastic displacement per node, body frame.
    pub displacement: Vec<[f64; 3]>,
    /// Elastic rotation per node, body frame (beams; empty otherwise).
    pub rotation: Vec<[f64; 3]>,
    /// Von Mises stress per node (solids; empty otherwise), Pa.
    pub von_mises: Vec<f64>,
    /// Cells: 2 nodes (beam segments) or 8 (hexahedra, VTK order).
    pub cells: Vec<Vec<usize>>,
    /// Beams: per node section area (m²), vertical second moment (m⁴) and
    /// mass per length (kg/m) from the beam's sections; empty otherwise
    /// (and in frames written before these fields).
    #[serde(default)]
    pub area: Vec<f64>,
    #[serde(default)]
    pub second_moment: Vec<f64>,
    #[serde(default)]
    pub mass_per_length: Vec<f64>,
    /// Beams: per node stress resultants (section moment [T, My, Mz], N m,
    /// and force [N, Vy, Vz], N) in the body frame, from the element end
    /// forces K_e u_e ([`crate::beam::Beam::section_resultants`]).
    #[serde(default)]
    pub bending_moment: Vec<[f64; 3]>,
    #[serde(default)]
    pub shear_force: Vec<[f64; 3]>,
}

/// The file name of structure frame k.
pub fn structure_file_name(k: u64) -> String {
    format!("structure_{k:06}.json")
}

pub fn write_structures(path: &Path, f: &StructureFrame) -> std::io::Result<()> {
    let text = serde_json::to_string(f).map_err(std::io::Error::other)?;
    write_atomic(path, text.as_bytes())
}

pub fn read_structures(path: &Path) -> std::io::Result<StructureFrame> {
    let text = std::fs::read_to_string(path)?;
    serde_json::from_str(&text)
        .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidData, e.to_string()))
}

/// The structure frames of a run folder, in frame order.
pub fn list_structures(run_dir: &Path) -> std::io::Result<Vec<(u64, PathBuf)>> {
    list_named(run_dir, "structure_", ".json")
}

/// Which body owns each boundary particle (`frames/boundary_map.json`,
/// written once at the start of a run with bodies that have a `boundary`).
/// Ownership is fixed for a run: particle ids are stable. One entry per
/// boundary particle, in the bodies' order.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BoundaryMap {
    pub version: u32,
    pub dim: usize,
    /// Body names, indexed by `body` (the case's order).
    pub bodies: Vec<String>,
    /// Particle id in the frames.
    pub id: Vec<u32>,
    pub body: Vec<u32>,
    /// Beam section group: the node the particle moves with; -1 elsewhere.
    pub group: Vec<i64>,
    /// Solid host hexahedron (SFBI); -1 elsewhere.
    pub element: Vec<i64>,
    /// Inward normal of the nearest face, body frame, undeformed.
    pub normal: Vec<[f64; 3]>,
}

/// The boundary map's path in a run folder.
pub fn boundary_map_path(run_dir: &Path) -> PathBuf {
    run_dir.join("frames").join("boundary_map.json")
}

pub fn write_boundary_map(path: &Path, m: &BoundaryMap) -> std::io::Result<()> {
    let text = serde_json::to_string(m).map_err(std::io::Error::other)?;
    write_atomic(path, text.as_bytes())
}

/// The run's boundary map; `None` for runs without one (no body
/// boundaries, or written before the map existed).
pub fn read_boundary_map(run_dir: &Path) -> std::io::Result<Option<BoundaryMap>> {
    let path = boundary_map_path(run_dir);
    if !path.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path)?;
    let m: BoundaryMap = serde_json::from_str(&text).map_err(|e| bad(&path, &e.to_string()))?;
    let n = m.id.len();
    if [m.body.len(), m.group.len(), m.element.len(), m.normal.len()]
        .iter()
        .any(|&k| k != n)
    {
        return Err(bad(&path, "arrays of different lengths"));
    }
    Ok(Some(m))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Files written through a syncer are all under their names, whole,
    /// once it finishes, with no temporary file left; a file that cannot
    /// be created is an error at once and leaves nothing.
    #[test]
    fn a_syncer_renames_every_file_written_and_reports_a_failed_one() {
        let dir = tempfile::tempdir().unwrap();
        let s = Syncer::new(2);
        for k in 0..10u8 {
            let n = s
                .write(&dir.path().join(format!("f{k}")), |f| {
                    f.write_all(&[k; 1000]).map(|_| 1000)
                })
                .unwrap();
            assert_eq!(n, 1000);
        }
        let missing = dir.path().join("no-such-folder/x");
        assert!(s.write(&missing, |f| f.write_all(b"x")).is_err());
        s.finish().unwrap();
        let mut names: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        assert_eq!(names, (0..10).map(|k| format!("f{k}")).collect::<Vec<_>>());
        for k in 0..10u8 {
            assert_eq!(
                std::fs::read(dir.path().join(format!("f{k}"))).unwrap(),
                [k; 1000]
            );
        }
    }
}
