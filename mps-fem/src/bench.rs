//! The fluid-step benchmark (`mps-fem bench`): dam-break scenes in 2D and 3D
//! at about 1e4 and 1e5 particles (1e6 with `--large`), timed after a few
//! warm-up steps. Prints particle-steps per second, the share of time in
//! neighbour search, PPE assembly, PPE solve and the rest, the mean PPE
//! iterations and the peak resident memory per particle.

use crate::case::Case;
use crate::state::Simulation;
use std::path::Path;
use std::time::Instant;

/// What a scene's target count counts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Count {
    /// All particles: fluid, wall and dummy.
    Particles,
    /// Fluid particles only. The walls' share of a small scene is large
    /// (87 % of the 3D scene of 1e4 particles, 35 % at 1e6) and a wall
    /// particle costs less than a fluid one, so scenes alike in their
    /// fluid show how the step's cost grows with the work it does.
    Fluid,
}

/// A dam-break case whose particle count is near `target`: a tank of
/// 2m x m (x m) cells, water filling its left half to 90 % of the height.
pub fn scene_case(dim: usize, target: usize) -> Case {
    scene_case_by(dim, target, Count::Particles)
}

/// [`scene_case`] with `target` counting all particles or the fluid only.
pub fn scene_case_by(dim: usize, target: usize, by: Count) -> Case {
    let dp = 0.01;
    let text = |m: usize| {
        let w = 2.0 * m as f64 * dp;
        let h = m as f64 * dp;
        let (tmax, bmax) = if dim == 2 {
            (format!("[{w}, {h}]"), format!("[{}, {}]", 0.5 * w, 0.9 * h))
        } else {
            (
                format!("[{w}, {h}, {h}]"),
                format!("[{}, {h}, {}]", 0.5 * w, 0.9 * h),
            )
        };
        let zero = if dim == 2 {
            "[0.0, 0.0]"
        } else {
            "[0.0, 0.0, 0.0]"
        };
        format!(
            "[simulation]\ndimension = {dim}\ndp = {dp}\nend_time = 10.0\ncourant = 0.2\noutput_interval = 1.0\n\
             [tank]\nmin = {zero}\nmax = {tmax}\nopen_top = false\n[[fluid_blocks]]\nmin = {zero}\nmax = {bmax}\n"
        )
    };
    let count = |m: usize| -> usize {
        let m = m as f64;
        let l = 4.0; // wall + dummy layers of the default case
        if by == Count::Fluid {
            return (0.9 * m.powi(dim as i32)) as usize;
        }
        if dim == 2 {
            (0.9 * m * m + (2.0 * m + 2.0 * l) * (m + 2.0 * l) - 2.0 * m * m) as usize
        } else {
            (0.9 * m * m * m + (2.0 * m + 2.0 * l) * (m + 2.0 * l) * (m + 2.0 * l)
                - 2.0 * m * m * m) as usize
        }
    };
    let mut m = 4;
    while count(m + 1) <= target {
        m += 1;
    }
    Case::parse(&text(m), Path::new("<bench>")).expect("bench case is valid")
}

/// One scene's figures.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct BenchRow {
    pub dim: usize,
    pub particles: usize,
    pub fluid: usize,
    pub steps: usize,
    pub seconds_per_step: f64,
    pub particle_steps_per_s: f64,
    pub share_neighbours: f64,
    pub share_ppe_assembly: f64,
    pub share_ppe_solve: f64,
    pub share_rest: f64,
    pub mean_ppe_iterations: f64,
    pub peak_bytes_per_particle: f64,
    pub model_bytes_per_particle: f64,
}

/// One scene in this process (its peak memory is this process's).
/// `upper`: the PPE matrix stored as its upper triangle
/// (`mps.ppe_upper_triangle`).
pub fn bench_one<const D: usize>(target: usize, by: Count, steps: usize, upper: bool) -> BenchRow {
    let mut case = scene_case_by(D, target, by);
    case.mps.ppe_upper_triangle = upper;
    crate::memory::reset_peak();
    let mut sim =
        Simulation::<D>::from_case(&case, Path::new("<bench>")).expect("bench scene builds");
    for _ in 0..3 {
        sim.advance().expect("bench warm-up step");
    }
    let t0 = sim.fluid().times;
    let it0 = sim.counters.ppe_iterations;
    // The median step: robust to a shared machine's noise.
    let mut times = Vec::with_capacity(steps);
    for _ in 0..steps {
        let start = Instant::now();
        sim.advance().expect("bench step");
        times.push(start.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    let t = sim.fluid().times;
    let (nb, asm, sol, rest) = (
        t.neighbours - t0.neighbours,
        t.ppe_assembly - t0.ppe_assembly,
        t.ppe_solve - t0.ppe_solve,
        t.rest - t0.rest,
    );
    let total = (nb + asm + sol + rest).max(1e-12);
    let n = sim.fluid().particles.len();
    BenchRow {
        dim: D,
        particles: n,
        fluid: sim.counts()[0],
        steps,
        seconds_per_step: median,
        particle_steps_per_s: n as f64 / median,
        share_neighbours: nb / total,
        share_ppe_assembly: asm / total,
        share_ppe_solve: sol / total,
        share_rest: rest / total,
        mean_ppe_iterations: (sim.counters.ppe_iterations - it0) as f64 / steps as f64,
        peak_bytes_per_particle: crate::memory::peak_resident_bytes()
            .map(|b| b as f64 / n as f64)
            .unwrap_or(f64::NAN),
        model_bytes_per_particle: sim.fluid().bytes() as f64 / n as f64,
    }
}

/// Runs one scene in a child process (`mps-fem bench --scene D,N`), so each
/// scene's peak memory is its own; None if the child cannot be run.
fn scene_in_child(
    dim: usize,
    n: usize,
    by: Count,
    steps: usize,
    threads: usize,
    upper: bool,
) -> Option<BenchRow> {
    let exe = std::env::current_exe().ok()?;
    if exe.file_stem()?.to_str()? != "mps-fem" {
        return None;
    }
    let out = std::process::Command::new(exe)
        .args([
            "bench",
            "--scene",
            &format!("{dim},{n}"),
            "--steps",
            &steps.to_string(),
        ])
        .args(["--threads", &threads.to_string()])
        .args(upper.then_some("--ppe-upper-triangle"))
        .args((by == Count::Fluid).then_some("--count-fluid"))
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    serde_json::from_slice(&out.stdout).ok()
}

/// Runs the benchmark and prints a table, then per dimension how the cost
/// of a step grows from the smallest scene to the largest.
pub fn run(
    large: bool,
    by: Count,
    steps: usize,
    dims: &[usize],
    threads: usize,
    upper: bool,
) -> Vec<BenchRow> {
    let mut sizes = vec![10_000usize, 100_000];
    if large {
        sizes.push(1_000_000);
    }
    let counted = match by {
        Count::Particles => "particles",
        Count::Fluid => "fluid particles",
    };
    println!("mps-fem bench: dam-break scenes of about 1e4, 1e5{} {counted}, median of {steps} timed steps after 3 warm-up steps, {threads} threads",
        if large { ", 1e6" } else { "" });
    println!(
        "{:>3} {:>9} {:>8} {:>10} {:>12} {:>12} {:>7} {:>7} {:>7} {:>7} {:>7} {:>9} {:>9}",
        "dim",
        "particles",
        "fluid",
        "s/step",
        "part-step/s",
        "fluid-st/s",
        "neigh%",
        "asm%",
        "solve%",
        "rest%",
        "PPE it",
        "peak B/p",
        "model B/p"
    );
    let mut rows = Vec::new();
    for &d in dims {
        for &n in &sizes {
            let r = scene_in_child(d, n, by, steps, threads, upper).unwrap_or_else(|| {
                if d == 2 {
                    bench_one::<2>(n, by, steps, upper)
                } else {
                    bench_one::<3>(n, by, steps, upper)
                }
            });
            println!(
                "{:>3} {:>9} {:>8} {:>10.4} {:>12.3e} {:>12.3e} {:>7.1} {:>7.1} {:>7.1} {:>7.1} {:>7.1} {:>9.0} {:>9.0}",
                r.dim,
                r.particles,
                r.fluid,
                r.seconds_per_step,
                r.particle_steps_per_s,
                r.fluid as f64 / r.seconds_per_step,
                100.0 * r.share_neighbours,
                100.0 * r.share_ppe_assembly,
                100.0 * r.share_ppe_solve,
                100.0 * r.share_rest,
                r.mean_ppe_iterations,
                r.peak_bytes_per_particle,
                r.model_bytes_per_particle
            );
            rows.push(r);
        }
    }
    for &d in dims {
        let mine: Vec<&BenchRow> = rows.iter().filter(|r| r.dim == d).collect();
        if let (Some(a), Some(b)) = (mine.first(), mine.last()) {
            if let Some((e, f)) = growth(a, b) {
                println!(
                    "{d}D cost per step from {} to {} particles ({} to {} fluid): grows as N^{e:.2} in all particles, N^{f:.2} in fluid particles",
                    a.particles, b.particles, a.fluid, b.fluid
                );
            }
        }
    }
    rows
}

/// The exponents x and y of `cost ~ N^x` (all particles) and `cost ~
/// N_fluid^y` between two scenes; None unless `b` is the larger.
pub fn growth(a: &BenchRow, b: &BenchRow) -> Option<(f64, f64)> {
    if b.particles <= a.particles || b.fluid <= a.fluid || a.seconds_per_step <= 0.0 {
        return None;
    }
    let cost = (b.seconds_per_step / a.seconds_per_step).ln();
    Some((
        cost / (b.particles as f64 / a.particles as f64).ln(),
        cost / (b.fluid as f64 / a.fluid as f64).ln(),
    ))
}

/// Timings of one structural model: the factorisation once, then a step.
#[derive(Clone, Debug, serde::Serialize)]
pub struct StructureBenchRow {
    pub model: String,
    pub dofs: usize,
    pub factorise_s: f64,
    pub median_step_s: f64,
    pub bicgstab_step_s: f64,
}

/// The structural steps the coupled runs take: the paper's 40 x 4 x 10
/// hexahedral box (Section 4.1; with mass-proportional Rayleigh damping,
/// and again with stiffness-proportional damping) and a 112-element 3D
/// ship beam (Section 4.2.3), each with frame inertial loads and a load
/// change every step.
pub fn bench_structures(steps: usize) -> Vec<StructureBenchRow> {
    use crate::beam::{Beam, BeamSection, BeamTheory, MassModel};
    use crate::body::{BodyLoads, Constraints, Elastic, ElasticModel, FrameState, NodalLoad};
    use crate::hexahedron::{HexMaterial, HexMesh, Solid};
    use crate::newmark::{LinearSolver, NewmarkParams};
    use nalgebra::{Matrix3, Vector3};
    let hex = ElasticModel::Solid(Solid {
        mesh: HexMesh::block([0.0; 3], [0.4, 0.04, 0.1], [40, 4, 10]),
        material: HexMaterial {
            youngs_modulus: 1e6,
            poisson_ratio: 0.3,
            density: 625.0,
        },
        mass: MassModel::Consistent,
    });
    let section = BeamSection {
        x: 0.0,
        area: 0.05,
        mass_per_length: 87.0,
        second_moment: 1e-4,
        centroid_z: 0.0,
        second_moment_lateral: Some(3e-4),
        torsion_constant: None,
        shear_area: None,
    };
    let ship = ElasticModel::Beam(
        Beam::uniform(
            3,
            3.05,
            112,
            &section,
            2e9,
            2e9 / 2.6,
            BeamTheory::EulerBernoulli,
            MassModel::Consistent,
        )
        .expect("bench beam builds"),
    );
    let mut rows = Vec::new();
    // Rayleigh (alpha, beta) of Eq. 15: mass-proportional damping costs no
    // product of its own; stiffness-proportional damping adds one with K.
    for (name, model, rayleigh) in [
        ("hex box 40x4x10", hex.clone(), (1.0, 0.0)),
        ("hex box, beta K", hex, (0.0, 1e-4)),
        ("ship beam 112 el.", ship, (1.0, 0.0)),
    ] {
        let mut times = [0.0; 3];
        for (k, solver) in [LinearSolver::Cholesky, LinearSolver::Bicgstab]
            .into_iter()
            .enumerate()
        {
            let t0 = Instant::now();
            let mut e = Elastic::new(
                name,
                model.clone(),
                Constraints::PinnedEnds,
                &[],
                Vector3::zeros(),
                rayleigh,
                NewmarkParams::default(),
                solver,
                5e-4,
            )
            .expect("bench structure builds");
            if k == 0 {
                times[0] = t0.elapsed().as_secs_f64();
            }
            let last = model.n_nodes() - 1;
            let mut loads = BodyLoads {
                gravity: Vector3::new(0.0, 0.0, -9.81),
                ..Default::default()
            };
            let mut step_times = Vec::with_capacity(steps);
            let n = if solver == LinearSolver::Cholesky {
                steps
            } else {
                steps.min(5)
            };
            for s in 0..n {
                loads.nodal = vec![NodalLoad {
                    node: last,
                    force: Vector3::new(0.0, 0.0, 10.0 * (s as f64 * 0.1).sin()),
                    moment: Vector3::zeros(),
                    from: 0.0,
                    until: f64::INFINITY,
                }];
                let frame = FrameState {
                    rotation: Matrix3::identity(),
                    acceleration: Vector3::new(0.0, 0.0, 0.1),
                    angular_acceleration: Vector3::new(0.0, 0.01, 0.0),
                    omega: Vector3::new(0.0, 0.05, 0.0),
                };
                let t = Instant::now();
                e.step(&frame, &loads, s as f64 * 5e-4)
                    .expect("bench structure steps");
                step_times.push(t.elapsed().as_secs_f64());
            }
            step_times.sort_by(f64::total_cmp);
            times[1 + k] = step_times[step_times.len() / 2];
        }
        rows.push(StructureBenchRow {
            model: name.into(),
            dofs: model.n_dofs(),
            factorise_s: times[0],
            median_step_s: times[1],
            bicgstab_step_s: times[2],
        });
    }
    println!(
        "structures: median of {steps} steps (BiCGSTAB: of 5), frame inertial loads and a new load each step"
    );
    println!(
        "{:>18} {:>7} {:>14} {:>14} {:>16}",
        "model", "DOFs", "factorise ms", "step ms", "BiCGSTAB step ms"
    );
    for r in &rows {
        println!(
            "{:>18} {:>7} {:>14.3} {:>14.4} {:>16.3}",
            r.model,
            r.dofs,
            1e3 * r.factorise_s,
            1e3 * r.median_step_s,
            1e3 * r.bicgstab_step_s
        );
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fluid_of(case: &Case) -> f64 {
        let b = &case.fluid_blocks[0];
        (0..case.simulation.dimension)
            .map(|a| ((b.max[a] - b.min[a]) / case.dp()).round())
            .product()
    }

    #[test]
    fn scenes_sized_by_fluid_hold_about_that_much_fluid() {
        for (dim, target) in [(2, 10_000), (3, 10_000), (3, 100_000)] {
            let by_fluid = fluid_of(&scene_case_by(dim, target, Count::Fluid));
            assert!(
                by_fluid <= target as f64 && by_fluid > 0.85 * target as f64,
                "{dim}D: {by_fluid} fluid for {target}"
            );
            // The same target over all particles holds much less fluid in
            // 3D (the walls' share).
            let by_all = fluid_of(&scene_case(dim, target));
            assert!(by_all < by_fluid, "{dim}D: {by_all} >= {by_fluid}");
        }
    }

    fn row(particles: usize, fluid: usize, s: f64) -> BenchRow {
        BenchRow {
            dim: 3,
            particles,
            fluid,
            steps: 1,
            seconds_per_step: s,
            particle_steps_per_s: particles as f64 / s,
            share_neighbours: 0.0,
            share_ppe_assembly: 0.0,
            share_ppe_solve: 0.0,
            share_rest: 0.0,
            mean_ppe_iterations: 0.0,
            peak_bytes_per_particle: 0.0,
            model_bytes_per_particle: 0.0,
        }
    }

    #[test]
    fn growth_exponents_of_cost_against_counts() {
        // 100x the particles, 1000x the fluid, 100x the cost: N^1, N_f^(2/3).
        let (x, y) = growth(&row(10_000, 1_000, 0.01), &row(1_000_000, 1_000_000, 1.0)).unwrap();
        assert!(
            (x - 1.0).abs() < 1e-12 && (y - 2.0 / 3.0).abs() < 1e-12,
            "{x} {y}"
        );
        let (x, _) = growth(&row(10_000, 1_000, 0.01), &row(100_000, 10_000, 0.2)).unwrap();
        assert!((x - 2f64.log10() - 1.0).abs() < 1e-12, "{x}");
        assert!(growth(&row(10_000, 1_000, 0.01), &row(10_000, 1_000, 0.02)).is_none());
    }
}
