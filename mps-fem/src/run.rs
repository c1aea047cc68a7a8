//! The run driver: steps a simulation to its end time and keeps the run
//! folder (DESIGN.md Section 1): `case.toml`, `log.txt`, `summary.json`,
//! `probes.csv`, `bodies.csv`, `nodes.csv`, `frames/` and `checkpoints/`;
//! continues a run from a checkpoint ([`resume`]). Every file a reader may
//! open mid-run is written whole (frames, summary and checkpoints by
//! rename, CSV rows whole and unbuffered).

use crate::case::Case;
use crate::checkpoint;
use crate::frame;
use crate::progress::{hms, Progress};
use crate::state::Simulation;
use crate::trouble::{Retry, Verdict};
use std::fs::{File, OpenOptions};
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// How the run ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    Finished,
    /// The physics stopped it (blow-up, particle out of the domain).
    Stopped(String),
    /// SIGINT or SIGTERM: a checkpoint was written, then the run stopped.
    Interrupted,
}

pub struct RunOptions {
    pub quiet: bool,
    /// The case text as run (written to case.toml).
    pub case_text: String,
    pub case_path: PathBuf,
    pub threads: usize,
    /// Every node of every elastic body in nodes.csv (default: the case's
    /// `output_nodes`).
    pub all_nodes: bool,
    /// [`checkpoint::case_fingerprint`] of the case.
    pub case_fingerprint: u64,
    /// A checkpoint every this many steps, and every this many minutes.
    pub checkpoint_steps: Option<u64>,
    pub checkpoint_minutes: f64,
    /// Set (by a signal handler) to checkpoint and stop.
    pub interrupt: Arc<AtomicBool>,
}

/// Wall minutes between checkpoints when the case does not say.
pub const DEFAULT_CHECKPOINT_MINUTES: f64 = 30.0;

impl RunOptions {
    /// The options of a run of `case` (text as run, read from `case_path`).
    pub fn new(case: &Case, case_text: String, case_path: &Path) -> RunOptions {
        RunOptions {
            quiet: false,
            case_text,
            // Absolute, so that a resume from elsewhere finds the case's files.
            case_path: std::path::absolute(case_path).unwrap_or_else(|_| case_path.to_owned()),
            threads: rayon::current_num_threads(),
            all_nodes: false,
            case_fingerprint: checkpoint::case_fingerprint(case),
            checkpoint_steps: case.simulation.checkpoint_every_steps,
            checkpoint_minutes: case
                .simulation
                .checkpoint_every_minutes
                .unwrap_or(DEFAULT_CHECKPOINT_MINUTES),
            interrupt: Arc::new(AtomicBool::new(false)),
        }
    }
}

/// The run folder's files.
struct RunFolder {
    dir: PathBuf,
    log: File,
    probes: File,
    /// bodies.csv and nodes.csv (cases with bodies).
    bodies: Option<File>,
    nodes: Option<File>,
    /// (body, node, label) rows of nodes.csv.
    node_rows: Vec<(usize, usize, String)>,
}

impl RunFolder {
    /// probes.csv, bodies.csv and nodes.csv, with their names.
    fn csvs(&mut self) -> [(Option<&mut File>, &'static str); 3] {
        [
            (Some(&mut self.probes), CSVS[0]),
            (self.bodies.as_mut(), CSVS[1]),
            (self.nodes.as_mut(), CSVS[2]),
        ]
    }

    fn sync_csvs(&mut self) -> std::io::Result<()> {
        let dir = self.dir.clone();
        for (f, name) in self.csvs() {
            if let Some(f) = f {
                f.sync_data().map_err(|e| io_context(&dir.join(name), e))?;
            }
        }
        Ok(())
    }

    /// The CSVs' lengths in bytes (whole rows: each is written at once).
    fn csv_lengths(&mut self) -> std::io::Result<[u64; 3]> {
        let dir = self.dir.clone();
        let mut out = [0u64; 3];
        for (k, (f, name)) in self.csvs().into_iter().enumerate() {
            if let Some(f) = f {
                out[k] = f
                    .metadata()
                    .map_err(|e| io_context(&dir.join(name), e))?
                    .len();
            }
        }
        Ok(out)
    }

    /// Back to a retry window's start: the CSVs cut to their lengths then,
    /// the frames from `next_frame` on removed.
    fn rewind(&mut self, lengths: [u64; 3], next_frame: u64) -> std::io::Result<()> {
        let dir = self.dir.clone();
        for (k, (f, name)) in self.csvs().into_iter().enumerate() {
            if let Some(f) = f {
                let path = dir.join(name);
                f.set_len(lengths[k]).map_err(|e| io_context(&path, e))?;
                f.seek(SeekFrom::End(0)).map_err(|e| io_context(&path, e))?;
            }
        }
        remove_frames_from(&dir, next_frame)
    }

    fn log(&mut self, line: &str) -> std::io::Result<()> {
        self.log
            .write_all(format!("{line}\n").as_bytes())
            .map_err(|e| io_context(&self.dir.join("log.txt"), e))
    }
}

fn io_context(path: &Path, e: std::io::Error) -> std::io::Error {
    std::io::Error::new(e.kind(), format!("{}: {e}", path.display()))
}

/// Creates the folder; refuses one that already holds a run.
pub fn prepare_folder(dir: &Path) -> std::io::Result<()> {
    if dir.join("summary.json").exists() || dir.join("frames").exists() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::AlreadyExists,
            format!(
                "{} already holds a run; give another --out folder or remove it",
                dir.display()
            ),
        ));
    }
    std::fs::create_dir_all(dir.join("frames")).map_err(|e| io_context(dir, e))
}

fn summary_json<const D: usize>(
    sim: &Simulation<D>,
    status: &str,
    wall: f64,
    opts: &RunOptions,
) -> String {
    let [f, w, d] = sim.counts();
    let t = sim.fluid.as_ref().map(|f| f.times).unwrap_or_default();
    // Per body: its mass and its boundary particles by kind.
    let body_list: Vec<serde_json::Value> = sim
        .bodies
        .iter()
        .map(|b| {
            let (bw, bd) = b.boundary.as_ref().map_or((0, 0), |bd| {
                let w = bd.particles.iter().filter(|p| p.wall).count();
                (w, bd.particles.len() - w)
            });
            serde_json::json!({ "name": b.name, "mass_kg": b.rigid.mass, "wall": bw, "dummy": bd })
        })
        .collect();
    let v = serde_json::json!({
        "status": status,
        "steps": sim.step,
        "sim_time_s": sim.time,
        "end_time_s": sim.end_time,
        "wall_s": wall,
        "peak_memory_bytes": crate::memory::peak_resident_bytes(),
        "particles": { "fluid": f, "wall": w, "dummy": d, "total": f + w + d },
        "mean_ppe_iterations": sim.mean_ppe_iterations(),
        "ppe_unconverged_steps": sim.counters.ppe_unconverged,
        "retried_steps": sim.counters.retried_steps,
        "frames": sim.counters.next_frame,
        "dimension": D,
        "dp": sim.fluid.as_ref().map(|f| f.params.l0),
        "bodies": sim.bodies.len(),
        "body_list": body_list,
        "dt_last_s": sim.dt,
        "max_courant": sim.counters.max_courant,
        "threads": opts.threads,
        "mpi": sim.slabs.as_ref().map(|s| {
            let t = &s.traffic;
            let per = |c: &std::sync::atomic::AtomicU64| {
                crate::domain::Traffic::get(c) as f64 / s.redistributions.max(1) as f64
            };
            serde_json::json!({
                "ranks": s.ranks(),
                "own_particles": s.last_counts,
                "worst_imbalance": s.worst_imbalance,
                "rebalances": s.rebalances,
                "cuts_m": s.cuts(),
                "halo_m": s.halo,
                "rank0_per_step": {
                    "redistribute_bytes": per(&t.redistribute_bytes),
                    "refresh_bytes": per(&t.refresh_bytes),
                    "ppe_bytes": per(&t.ppe_bytes),
                    "exchanges": per(&t.exchanges),
                    "messages": per(&t.messages),
                    "reductions": per(&t.reductions),
                },
            })
        }),
        "phase_wall_s": { "neighbours": t.neighbours, "ppe_assembly": t.ppe_assembly, "ppe_solve": t.ppe_solve, "rest": t.rest },
        "case": opts.case_path.display().to_string(),
        "coupling": {
            "substeps": sim.coupling.substeps,
            "structural_steps": sim.coupling.structural_steps,
            "added_mass_warnings": sim.coupling.warning_count,
            "iterations": sim.coupling.iterations,
            "mean_sub_iterations": if sim.coupling.structural_steps > 0 && sim.coupling.iterations > 1 {
                sim.coupling.sub_iterations as f64 / sim.coupling.structural_steps as f64
            } else {
                1.0
            },
            "unconverged_steps": sim.coupling.unconverged,
        },
    });
    serde_json::to_string_pretty(&v).unwrap() + "\n"
}

fn write_frame<const D: usize>(
    sim: &mut Simulation<D>,
    folder: &mut RunFolder,
) -> std::io::Result<()> {
    let k = sim.counters.next_frame;
    let frames = folder.dir.join("frames");
    // Decomposed: rank 0 writes the gathered particles, the others only
    // send theirs.
    sim.on_whole(|sim| -> std::io::Result<()> {
        if let Some(fluid) = &sim.fluid {
            let path = frames.join(frame::file_name(k));
            frame::write(&path, sim.step, sim.time, &fluid.particles)
                .map_err(|e| io_context(&path, e))?;
        }
        if !sim.bodies.is_empty() {
            let path = frames.join(frame::structure_file_name(k));
            let sf = frame::StructureFrame {
                version: 1,
                dim: D,
                step: sim.step,
                time: sim.time,
                bodies: sim.bodies.iter().map(|b| b.snapshot()).collect(),
            };
            frame::write_structures(&path, &sf).map_err(|e| io_context(&path, e))?;
        }
        Ok(())
    })
    .transpose()?;
    sim.counters.next_frame += 1;
    Ok(())
}

fn write_probes<const D: usize>(
    sim: &Simulation<D>,
    folder: &mut RunFolder,
) -> std::io::Result<()> {
    let values = sim.probe_values();
    if values.is_empty() {
        return Ok(());
    }
    let mut row = format!("{:.9e}", sim.time);
    for v in values {
        row.push_str(&format!(",{v:.6e}"));
    }
    row.push('\n');
    // One write per row, unbuffered: a reader never sees half a row.
    folder
        .probes
        .write_all(row.as_bytes())
        .map_err(|e| io_context(&folder.dir.join(CSVS[0]), e))
}

/// Header of bodies.csv (DESIGN.md, run-folder contract).
fn bodies_header(dim: usize) -> &'static str {
    if dim == 2 {
        "t,body,x,y,theta,vx,vy,omega,fx,fy,m\n"
    } else {
        "t,body,x,y,z,alpha,beta,theta,vx,vy,vz,wx,wy,wz,fx,fy,fz,mx,my,mz\n"
    }
}

fn nodes_header(dim: usize) -> &'static str {
    if dim == 2 {
        "t,body,node,ux,uy,rz\n"
    } else {
        "t,body,node,ux,uy,uz,rx,ry,rz\n"
    }
}

fn push_all(row: &mut String, v: &[f64]) {
    for x in v {
        row.push_str(&format!(",{x:.9e}"));
    }
}

/// One row per body of bodies.csv and per output node of nodes.csv.
fn write_bodies<const D: usize>(
    sim: &Simulation<D>,
    folder: &mut RunFolder,
) -> std::io::Result<()> {
    let Some(file) = &mut folder.bodies else {
        return Ok(());
    };
    let mut rows = String::new();
    for b in &sim.bodies {
        let r = &b.rigid;
        let e = r.euler_angles();
        let (p, v, w, f, m) = (
            r.position,
            r.velocity,
            r.omega,
            b.applied_force,
            b.applied_moment,
        );
        rows.push_str(&format!("{:.9e},{}", sim.time, b.name));
        if D == 2 {
            push_all(&mut rows, &[p.x, p.y, e[2], v.x, v.y, w.z, f.x, f.y, m.z]);
        } else {
            push_all(&mut rows, &[p.x, p.y, p.z, e[0], e[1], e[2]]);
            push_all(&mut rows, &[v.x, v.y, v.z, w.x, w.y, w.z]);
            push_all(&mut rows, &[f.x, f.y, f.z, m.x, m.y, m.z]);
        }
        rows.push('\n');
    }
    file.write_all(rows.as_bytes())
        .map_err(|e| io_context(&folder.dir.join(CSVS[1]), e))?;
    let Some(file) = &mut folder.nodes else {
        return Ok(());
    };
    let mut rows = String::new();
    let mut cache: Option<(usize, Vec<f64>)> = None;
    for (bi, node, label) in &folder.node_rows {
        let b = &sim.bodies[*bi];
        let Some(el) = &b.elastic else { continue };
        if cache.as_ref().map(|c| c.0) != Some(*bi) {
            cache = Some((*bi, el.displacement()));
        }
        let u = &cache.as_ref().expect("just set").1;
        let (d, r) = b.node_motion(*node, u);
        rows.push_str(&format!("{:.9e},{},{label}", sim.time, b.name));
        if D == 2 {
            push_all(&mut rows, &[d[0], d[1], r[2]]);
        } else {
            push_all(&mut rows, &[d[0], d[1], d[2], r[0], r[1], r[2]]);
        }
        rows.push('\n');
    }
    file.write_all(rows.as_bytes())
        .map_err(|e| io_context(&folder.dir.join(CSVS[2]), e))
}

/// The CSV files of a run folder, in [`checkpoint::Header::csv_lengths`] order.
const CSVS: [&str; 3] = ["probes.csv", "bodies.csv", "nodes.csv"];

/// Opens the run folder's files for a new run: headers, and the rows and
/// frame of t = 0.
fn open_new<const D: usize>(
    sim: &mut Simulation<D>,
    dir: &Path,
    opts: &RunOptions,
    log: File,
) -> std::io::Result<RunFolder> {
    let mut folder = open_files(sim, dir, opts, log)?;
    if let Some(m) = crate::coupling::boundary_map(&sim.bodies, D) {
        let path = frame::boundary_map_path(dir);
        frame::write_boundary_map(&path, &m).map_err(|e| io_context(&path, e))?;
    }
    write_probes(sim, &mut folder)?;
    write_bodies(sim, &mut folder)?;
    write_frame(sim, &mut folder)?;
    Ok(folder)
}

/// Creates the CSV files with their headers.
fn open_files<const D: usize>(
    sim: &Simulation<D>,
    dir: &Path,
    opts: &RunOptions,
    log: File,
) -> std::io::Result<RunFolder> {
    let probes_path = dir.join(CSVS[0]);
    let mut probes = File::create(&probes_path).map_err(|e| io_context(&probes_path, e))?;
    let mut header = String::from("t");
    for name in sim.probe_names() {
        header.push(',');
        header.push_str(&name);
    }
    header.push('\n');
    probes
        .write_all(header.as_bytes())
        .map_err(|e| io_context(&probes_path, e))?;
    let (bodies, nodes, node_rows) = if sim.bodies.is_empty() {
        (None, None, Vec::new())
    } else {
        let bp = dir.join(CSVS[1]);
        let mut b = File::create(&bp).map_err(|e| io_context(&bp, e))?;
        b.write_all(bodies_header(D).as_bytes())
            .map_err(|e| io_context(&bp, e))?;
        let np = dir.join(CSVS[2]);
        let mut n = File::create(&np).map_err(|e| io_context(&np, e))?;
        n.write_all(nodes_header(D).as_bytes())
            .map_err(|e| io_context(&np, e))?;
        (Some(b), Some(n), node_rows(sim, opts.all_nodes))
    };
    Ok(RunFolder {
        dir: dir.to_owned(),
        log,
        probes,
        bodies,
        nodes,
        node_rows,
    })
}

/// Removes the frames numbered `first` and later (written again after a
/// resume or a retry).
fn remove_frames_from(dir: &Path, first: u64) -> std::io::Result<()> {
    let Ok(rd) = std::fs::read_dir(dir.join("frames")) else {
        return Ok(());
    };
    for e in rd.filter_map(|e| e.ok()) {
        let name = e.file_name().to_string_lossy().into_owned();
        let k = name
            .strip_prefix("frame_")
            .or_else(|| name.strip_prefix("structure_"))
            .and_then(|r| r.split('.').next())
            .and_then(|n| n.parse::<u64>().ok());
        if k.is_some_and(|k| k >= first) {
            std::fs::remove_file(e.path()).map_err(|er| io_context(&e.path(), er))?;
        }
    }
    Ok(())
}

/// Opens the run folder's files to continue from a checkpoint: the CSVs
/// cut back to the rows written up to it, and the frames after it removed
/// (they are written again).
fn open_resumed<const D: usize>(
    sim: &Simulation<D>,
    dir: &Path,
    opts: &RunOptions,
    log: File,
    lengths: [u64; 3],
) -> std::io::Result<RunFolder> {
    let mut files = Vec::new();
    for (name, &len) in CSVS.iter().zip(&lengths) {
        let path = dir.join(name);
        let wanted = *name == CSVS[0] || !sim.bodies.is_empty();
        if !wanted {
            files.push(None);
            continue;
        }
        let mut f = OpenOptions::new()
            .read(true)
            .write(true)
            .open(&path)
            .map_err(|e| io_context(&path, e))?;
        let have = f.metadata().map_err(|e| io_context(&path, e))?.len();
        if have < len {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!(
                    "{}: {have} bytes, but the checkpoint was written after {len}: rows were lost \
                     (the file was edited or the disk lost data); restore the file or start the run again",
                    path.display()
                ),
            ));
        }
        f.set_len(len).map_err(|e| io_context(&path, e))?;
        f.seek(SeekFrom::End(0)).map_err(|e| io_context(&path, e))?;
        files.push(Some(f));
    }
    remove_frames_from(dir, sim.counters.next_frame)?;
    let mut files = files.into_iter();
    let probes = files.next().flatten().expect("probes.csv is opened");
    Ok(RunFolder {
        dir: dir.to_owned(),
        log,
        probes,
        bodies: files.next().flatten(),
        nodes: files.next().flatten(),
        node_rows: node_rows(sim, opts.all_nodes),
    })
}

/// Writes a checkpoint of `sim` after the outputs of its current step.
fn write_checkpoint<const D: usize>(
    sim: &mut Simulation<D>,
    folder: &mut RunFolder,
    opts: &RunOptions,
    wall: f64,
) -> std::io::Result<PathBuf> {
    // The rows the checkpoint counts are on disk before it is.
    folder.sync_csvs()?;
    let lengths = folder.csv_lengths()?;
    let header = checkpoint::Header {
        dimension: D as u64,
        step: sim.step,
        time: sim.time,
        case: opts.case_fingerprint,
        case_path: opts.case_path.display().to_string(),
        csv_lengths: lengths,
        all_nodes: opts.all_nodes,
        wall_s: wall,
    };
    // Decomposed: rank 0 writes the whole domain as one process would, so
    // a resume may take any number of ranks.
    let dir = folder.dir.clone();
    let saved = sim
        .on_whole(|sim| {
            let bytes = checkpoint::encode(&header, sim)
                .map_err(|e| std::io::Error::other(e.to_string()))?;
            checkpoint::save(&dir, sim.step, &bytes)
        })
        .transpose()?;
    let Some(path) = saved else {
        return Ok(checkpoint::folder(&folder.dir));
    };
    folder.log(&format!(
        "checkpoint: step {} t = {:.6} s -> {}",
        sim.step,
        sim.time,
        path.display()
    ))?;
    Ok(path)
}

/// Runs `sim` to its end time in the (prepared) folder `dir`.
pub fn run<const D: usize>(
    sim: &mut Simulation<D>,
    dir: &Path,
    opts: &RunOptions,
) -> std::io::Result<Outcome> {
    drive_run(sim, dir, opts, None)
}

/// Continues a run from a checkpoint already restored into `sim`
/// (`header` is the checkpoint's).
pub fn resume<const D: usize>(
    sim: &mut Simulation<D>,
    dir: &Path,
    opts: &RunOptions,
    header: &checkpoint::Header,
) -> std::io::Result<Outcome> {
    drive_run(sim, dir, opts, Some(header))
}

fn drive_run<const D: usize>(
    sim: &mut Simulation<D>,
    dir: &Path,
    opts: &RunOptions,
    from: Option<&checkpoint::Header>,
) -> std::io::Result<Outcome> {
    let start = Instant::now();
    let wall0 = from.map_or(0.0, |h| h.wall_s);
    let case_path = dir.join("case.toml");
    frame::write_atomic(&case_path, opts.case_text.as_bytes())
        .map_err(|e| io_context(&case_path, e))?;
    let log_path = dir.join("log.txt");
    let log = OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log_path)
        .map_err(|e| io_context(&log_path, e))?;
    let mut folder = match from {
        None => open_new(sim, dir, opts, log)?,
        // The other ranks of a resumed MPI run keep their copies of the
        // small files in a scratch folder (see `mps-fem run`).
        Some(_) if !sim.is_root() => open_files(sim, dir, opts, log)?,
        Some(h) => open_resumed(sim, dir, opts, log, h.csv_lengths)?,
    };
    let [f, w, d] = sim.counts();
    let dp = match &sim.fluid {
        Some(fl) => format!("dp {} m", fl.params.l0),
        None => "no fluid".into(),
    };
    let what = match from {
        None => "case".to_string(),
        Some(h) => {
            format!(
                "resumed at step {} t = {:.6} s (checkpoint of case",
                h.step, h.time
            ) + ")"
        }
    };
    folder.log(&format!(
        "mps-fem {} {what} {} | {D}D | {dp} | particles fluid {f} wall {w} dummy {d} | bodies {} | dt {:e} s ({:?}) | threads {}{}",
        env!("CARGO_PKG_VERSION"),
        opts.case_path.display(),
        sim.bodies.len(),
        sim.dt,
        sim.control,
        opts.threads,
        match &sim.slabs {
            Some(s) => format!(
                " | MPI ranks {}, slabs cut at x = {:?} m, own particles {:?}, halo {:.4} m",
                s.ranks(),
                s.cuts(),
                s.last_counts,
                s.halo
            ),
            None => String::new(),
        }
    ))?;
    let summary_path = dir.join("summary.json");
    frame::write_atomic(
        &summary_path,
        summary_json(sim, "running", wall0, opts).as_bytes(),
    )
    .map_err(|e| io_context(&summary_path, e))?;
    let mut last: Option<PathBuf> = checkpoint::list(dir).first().map(|c| c.1.clone());
    let res = step_loop(sim, &mut folder, opts, start, wall0, &mut last);
    let outcome = match res {
        Ok(o) => o,
        Err(e) => {
            // Disk full, folder read-only, ...: the checkpoints on disk
            // were written whole (temporary name, rename) and stay.
            let hint = match &last {
                Some(p) => format!(
                    "; the last checkpoint {} is intact: fix the cause and `mps-fem resume {}`",
                    p.display(),
                    dir.display()
                ),
                None => "; no checkpoint was written yet".into(),
            };
            let _ = folder.log(&format!("FAILED: {e}{hint}"));
            let _ = frame::write_atomic(
                &summary_path,
                summary_json(
                    sim,
                    &format!("failed: {e}"),
                    wall0 + start.elapsed().as_secs_f64(),
                    opts,
                )
                .as_bytes(),
            );
            return Err(std::io::Error::new(e.kind(), format!("{e}{hint}")));
        }
    };
    let wall = wall0 + start.elapsed().as_secs_f64();
    let status = match &outcome {
        Outcome::Finished => "finished".to_string(),
        Outcome::Stopped(m) => format!("stopped: {m}"),
        Outcome::Interrupted => "interrupted".to_string(),
    };
    folder.log(&format!(
        "{status}: {} steps, {:.4} s simulated, wall {:.2} s",
        sim.step, sim.time, wall
    ))?;
    frame::write_atomic(
        &summary_path,
        summary_json(sim, &status, wall, opts).as_bytes(),
    )
    .map_err(|e| io_context(&summary_path, e))?;
    Ok(outcome)
}

/// Where a stopped run can go on from, and how.
fn last_good(folder: &RunFolder, last: &Option<PathBuf>, retries: u32) -> String {
    let allow = if retries == 0 {
        "add `retries = 3` to [simulation] in its case.toml and "
    } else {
        ""
    };
    match last {
        Some(p) => format!(
            "The last good checkpoint is {}: {allow}`mps-fem resume {}` goes on from it",
            p.display(),
            folder.dir.display()
        ),
        None => "No checkpoint was written before the trouble \
                 (simulation.checkpoint_every_steps)"
            .to_string(),
    }
}

/// Steps to the end time, writing the outputs and the checkpoints.
fn step_loop<const D: usize>(
    sim: &mut Simulation<D>,
    folder: &mut RunFolder,
    opts: &RunOptions,
    start: Instant,
    wall0: f64,
    last: &mut Option<PathBuf>,
) -> std::io::Result<Outcome> {
    let summary_path = folder.dir.join("summary.json");
    let mut bar = Progress::new(opts.quiet, false);
    let tty = bar.is_tty();
    let mut warned_ppe = false;
    let mut last_checkpoint = Instant::now();
    let mut retry = Retry::default();
    let mut window_lengths = [0u64; 3];
    let outcome = loop {
        let wall = || wall0 + start.elapsed().as_secs_f64();
        if sim.any_rank(opts.interrupt.load(Ordering::Relaxed)) {
            bar.finish();
            *last = Some(write_checkpoint(sim, folder, opts, wall())?);
            break Outcome::Interrupted;
        }
        if sim.finished() {
            // A last checkpoint: `resume --end` can carry the run on.
            *last = Some(write_checkpoint(sim, folder, opts, wall())?);
            break Outcome::Finished;
        }
        if retry.before_step(sim).map_err(std::io::Error::other)? {
            window_lengths = folder.csv_lengths()?;
        }
        let rep = match sim.advance() {
            Ok(r) => r,
            Err(e) => match retry.on_trouble(sim, &e) {
                Verdict::Retry(line) => {
                    folder.log(&line)?;
                    folder.rewind(window_lengths, sim.counters.next_frame)?;
                    continue;
                }
                Verdict::Stop(msg) => {
                    let msg = format!("{msg}. {}", last_good(folder, last, sim.retries));
                    folder.log(&format!("STOPPED: {msg}"))?;
                    break Outcome::Stopped(msg);
                }
            },
        };
        retry.after_step(sim);
        for w in std::mem::take(&mut sim.coupling.warnings) {
            folder.log(&w)?;
        }
        if !rep.ppe.converged && !warned_ppe {
            warned_ppe = true;
            folder.log(&format!(
                "warning: step {}: PPE stopped at {} iterations with relative residual {:.2e} (mps.ppe_max_iterations); further misses are counted in summary.json",
                sim.step, rep.ppe.iterations, rep.ppe.relative_residual
            ))?;
        }
        if sim.step.is_multiple_of(sim.probe_every as u64) {
            write_probes(sim, folder)?;
            write_bodies(sim, folder)?;
        }
        if sim.frame_due() || sim.finished() {
            write_frame(sim, folder)?;
            folder.log(&format!(
                "t = {:.5} s step {} dt {:.3e} s frame {} | PPE {} it (mean {:.1}) | surface {} | max speed {:.3} m/s | wall {:.1} s",
                sim.time,
                sim.step,
                sim.dt,
                sim.counters.next_frame - 1,
                rep.ppe.iterations,
                sim.mean_ppe_iterations(),
                rep.surface_particles,
                rep.max_speed,
                wall()
            ))?;
            frame::write_atomic(
                &summary_path,
                summary_json(sim, "running", wall(), opts).as_bytes(),
            )
            .map_err(|e| io_context(&summary_path, e))?;
            if !opts.quiet && !tty {
                eprintln!(
                    "t = {:.4}/{:.4} s, step {}, wall {:.1} s",
                    sim.time,
                    sim.end_time,
                    sim.step,
                    wall()
                );
            }
        }
        let by_steps = opts
            .checkpoint_steps
            .is_some_and(|n| sim.step.is_multiple_of(n));
        let by_time =
            sim.any_rank(last_checkpoint.elapsed().as_secs_f64() >= 60.0 * opts.checkpoint_minutes);
        if (by_steps || by_time) && !sim.finished() && !retry.busy() {
            *last = Some(write_checkpoint(sim, folder, opts, wall())?);
            last_checkpoint = Instant::now();
        }
        if tty {
            bar.update(sim.time / sim.end_time, || {
                let w = start.elapsed().as_secs_f64();
                let rate = sim.step as f64 / w.max(1e-9);
                let eta = (sim.end_time - sim.time) / sim.time.max(1e-12) * w;
                format!(
                    "t = {:.4}/{:.4} s  step {}  {:.1} steps/s  ETA {}",
                    sim.time,
                    sim.end_time,
                    sim.step,
                    rate,
                    hms(eta)
                )
            });
        }
    };
    bar.finish();
    Ok(outcome)
}

/// The rows of nodes.csv: each elastic body's `output_nodes` (by name), or
/// every node (by index) with `all`.
fn node_rows<const D: usize>(sim: &Simulation<D>, all: bool) -> Vec<(usize, usize, String)> {
    let mut out = Vec::new();
    for (bi, b) in sim.bodies.iter().enumerate() {
        let Some(e) = &b.elastic else { continue };
        if all {
            out.extend((0..e.model.n_nodes()).map(|i| (bi, i, i.to_string())));
        } else {
            for (name, i) in &b.output_nodes {
                out.push((bi, *i, name.clone()));
            }
        }
    }
    out
}
