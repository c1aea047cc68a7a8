//! Issue 10: the domain decomposition (slabs, ghosts, migration, the PPE
//! across ranks) against one process, with ranks as threads of this
//! process ([`mps_fem::comm::Threads`]), so the suite needs no MPI. The
//! same decomposition runs over MPI with the `mpi` feature (README,
//! "Beyond one machine").

mod common;
use common::*;
use mps_fem::case::Case;
use mps_fem::comm::Threads;
use mps_fem::domain::{gather, Slabs};
use mps_fem::fluid::Fluid;
use mps_fem::particles::Particles;
use mps_fem::state::Simulation;

fn fluid_of(case: &str) -> Fluid<2> {
    let path = repo().join("cases").join(case);
    let case = Case::load(&path).unwrap();
    let sim = Simulation::<2>::from_case(&case, &path).unwrap();
    sim.fluid().clone()
}

/// The particles after `steps` steps of `dt` on `ranks` ranks, in id
/// order, with each rank's own-particle count at every step.
fn run(fluid: &Fluid<2>, ranks: usize, steps: usize, dt: f64) -> (Particles<2>, Vec<Vec<usize>>) {
    let hs: Vec<_> = Threads::world(ranks)
        .into_iter()
        .map(|c| {
            let mut f = fluid.clone();
            std::thread::spawn(move || {
                // As Simulation::distribute does: the PPE's coarse level.
                f.ppe.coarse.size = mps_fem::domain::COARSE_SPACINGS * f.params.l0;
                let mut slabs = Slabs::for_fluid(Box::new(c), &f);
                slabs.split(&mut f.particles);
                f.invalidate();
                let mut counts = Vec::new();
                for _ in 0..steps {
                    f.step_in(dt, &mut slabs).unwrap();
                    counts.push(slabs.last_counts.clone());
                }
                (gather(&slabs, &f.particles), counts)
            })
        })
        .collect();
    let mut out = None;
    for h in hs {
        let (p, c) = h.join().unwrap();
        if let Some(p) = p {
            out = Some((p, c));
        }
    }
    out.unwrap()
}

fn one_process(fluid: &Fluid<2>, steps: usize, dt: f64) -> Particles<2> {
    let mut f = fluid.clone();
    for _ in 0..steps {
        f.step(dt).unwrap();
    }
    let mut p = f.particles.clone();
    let mut order: Vec<u32> = (0..p.len() as u32).collect();
    order.sort_by_key(|&k| p.id[k as usize]);
    p.permute(&order);
    p
}

/// Largest position difference (m) and largest pressure difference (Pa)
/// between two runs of the same particles.
fn differences(a: &Particles<2>, b: &Particles<2>) -> (f64, f64) {
    assert_eq!(a.id, b.id, "the same particles");
    let dx = (0..a.len())
        .map(|i| (a.pos[i] - b.pos[i]).norm())
        .fold(0.0, f64::max);
    let dpr = (0..a.len())
        .map(|i| (a.pressure[i] - b.pressure[i]).abs())
        .fold(0.0, f64::max);
    (dx, dpr)
}

#[test]
fn two_and_three_ranks_step_the_dam_break_as_one_process() {
    let fluid = fluid_of("dam-break-2d.toml");
    let (steps, dt) = (150, 5e-4);
    let one = one_process(&fluid, steps, dt);
    let dp = fluid.params.l0;
    for ranks in [2, 3] {
        let (many, counts) = run(&fluid, ranks, steps, dt);
        assert_eq!(many.len(), one.len(), "no particle lost or doubled");
        let (dx, dpr) = differences(&one, &many);
        let pmax = one.pressure.iter().fold(0.0f64, |a, &b| a.max(b));
        println!(
            "{ranks} ranks: max |dx| = {:.2e} dp, max |dp| = {:.2e} of the peak pressure {pmax:.0} Pa",
            dx / dp,
            dpr / pmax
        );
        // The runs differ only by the PPE's iterates (relative tolerance
        // 1e-7; the ranks' multigrid is block Jacobi): after 0.075 s the
        // positions agree to a millionth of dp and the pressures to 1e-4
        // of the peak.
        assert!(dx < 1e-6 * dp, "positions differ by {dx:e} m");
        assert!(dpr < 1e-4 * pmax, "pressures differ by {dpr:e} Pa");
        // Load balance: each rank's count within 10 % of the mean at
        // every step (issue 10).
        for c in &counts {
            let mean = c.iter().sum::<usize>() as f64 / ranks as f64;
            let most = *c.iter().max().unwrap() as f64;
            let least = *c.iter().min().unwrap() as f64;
            assert!(most <= 1.1 * mean && least >= 0.9 * mean, "counts {c:?}");
        }
    }
}

/// The PPE matrix stored as its upper triangle (`mps.ppe_upper_triangle`)
/// on two ranks, whose rows hold ghost columns without their transposes,
/// steps as one process storing the whole matrix; same tolerances as above.
#[test]
fn two_ranks_with_the_upper_triangle_step_as_one_process() {
    let full = fluid_of("dam-break-2d.toml");
    let mut upper = full.clone();
    upper.ppe.upper = true;
    upper.params.ppe_upper_triangle = true;
    let (steps, dt) = (100, 5e-4);
    let one = one_process(&full, steps, dt);
    let (many, _) = run(&upper, 2, steps, dt);
    let (dx, dpr) = differences(&one, &many);
    let pmax = one.pressure.iter().fold(0.0f64, |a, &b| a.max(b));
    let dp = full.params.l0;
    println!(
        "upper triangle, 2 ranks: max |dx| = {:.2e} dp, max |dp| = {:.2e} of the peak",
        dx / dp,
        dpr / pmax
    );
    assert!(dx < 1e-6 * dp, "positions differ by {dx:e} m");
    assert!(dpr < 1e-4 * pmax, "pressures differ by {dpr:e} Pa");
}

/// Runs `case` (edited) on `ranks` thread ranks as `mps-fem run` does
/// under mpirun: rank 0 writes `dir`, the others a scratch folder. With
/// `resume`, goes on from the newest checkpoint in `dir` instead (as
/// `mps-fem resume`). A checkpoint every 50 steps.
fn run_on_ranks(
    case_file: &str,
    ranks: usize,
    dir: &std::path::Path,
    edit: fn(&mut Case),
    resume: bool,
) {
    use mps_fem::checkpoint;
    use mps_fem::run::{self, RunOptions};
    let path = repo().join("cases").join(case_file);
    let mut case = Case::load(&path).unwrap();
    edit(&mut case);
    let text = toml::to_string(&case).unwrap();
    let cp = resume.then(|| std::fs::read(&checkpoint::list(dir)[0].1).unwrap());
    let hs: Vec<_> = Threads::world(ranks)
        .into_iter()
        .map(|c| {
            let (case, text, path, dir) =
                (case.clone(), text.clone(), path.clone(), dir.to_owned());
            let cp = cp.clone();
            std::thread::spawn(move || {
                let mut sim = Simulation::<2>::from_case(&case, &path).unwrap();
                if let Some(b) = &cp {
                    checkpoint::restore(b, &mut sim).unwrap();
                }
                sim.distribute(Box::new(c)).unwrap();
                let scratch = tempfile::tempdir().unwrap();
                let dir = if sim.is_root() {
                    dir
                } else {
                    scratch.path().join("run")
                };
                let opts = RunOptions {
                    quiet: true,
                    checkpoint_steps: Some(50),
                    ..RunOptions::new(&case, text, &path)
                };
                match &cp {
                    None => {
                        run::prepare_folder(&dir).unwrap();
                        run::run(&mut sim, &dir, &opts).unwrap()
                    }
                    Some(b) => {
                        std::fs::create_dir_all(dir.join("frames")).unwrap();
                        let (h, _) = checkpoint::decode_header(b).unwrap();
                        run::resume(&mut sim, &dir, &opts, &h).unwrap()
                    }
                }
            })
        })
        .collect();
    for h in hs {
        assert_eq!(h.join().unwrap(), mps_fem::run::Outcome::Finished);
    }
}

/// The largest difference between two runs' probe histories, over the
/// probes, as a fraction of rho g H of the hydrostatic tank.
fn probe_differences(one: &std::path::Path, two: &std::path::Path) -> f64 {
    let rgh = 1000.0 * 9.81 * 0.3;
    let mut all = 0.0f64;
    for name in ["quarter_depth", "half_depth", "three_quarter_depth"] {
        let (pa, pb) = (probe_series(one, name), probe_series(two, name));
        assert_eq!(pa.len(), pb.len(), "{name}: as many rows");
        let worst = pa
            .iter()
            .zip(&pb)
            .map(|(x, y)| {
                assert!((x.0 - y.0).abs() < 1e-12, "the same times");
                (x.1 - y.1).abs()
            })
            .fold(0.0, f64::max);
        println!("{name}: largest difference {:.2e} of rho g H", worst / rgh);
        all = all.max(worst / rgh);
    }
    all
}

fn short(c: &mut Case) {
    c.simulation.end_time = 0.1;
}

fn longer(c: &mut Case) {
    c.simulation.end_time = 0.2;
}

/// The still tank to `edit`'s end in one process (into `one`) and to 0.1
/// s on two thread ranks (into `two`), in a temporary folder.
fn tank_on_one_and_two(
    edit: fn(&mut Case),
) -> (tempfile::TempDir, std::path::PathBuf, std::path::PathBuf) {
    let tmp = tempfile::tempdir().unwrap();
    let (one, two) = (tmp.path().join("one"), tmp.path().join("two"));
    run_case(&repo().join("cases/hydrostatic-2d.toml"), &one, edit);
    run_on_ranks("hydrostatic-2d.toml", 2, &two, short, false);
    (tmp, one, two)
}

#[test]
fn a_run_on_two_ranks_writes_the_run_folder_of_one_process() {
    let (_tmp, one, two) = tank_on_one_and_two(short);
    // Frames: as many, each with the same particles at the same places.
    let (a, b) = (frames(&one), frames(&two));
    assert_eq!(a.len(), b.len());
    for (fa, fb) in a.iter().zip(&b) {
        assert_eq!(fa.step, fb.step);
        assert_eq!(fa.pos.len(), fb.pos.len());
        let dx = positions_apart(fa, fb);
        assert!(
            dx < 1e-6 * 0.01,
            "positions differ by {dx} m at step {}",
            fa.step
        );
    }
    // Probe histories within ten times the PPE's relative tolerance
    // (1e-7) of rho g H: the two runs differ only by the CG's iterates.
    let worst = probe_differences(&one, &two);
    assert!(worst < 1e-6, "probes differ by {worst:e} of rho g H");
    let s = summary(&two);
    assert_eq!(s["mpi"]["ranks"], 2);
    assert_eq!(s["status"], "finished");
    let own: Vec<u64> = s["mpi"]["own_particles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    assert_eq!(
        own.iter().sum::<u64>(),
        s["particles"]["total"].as_u64().unwrap()
    );
}

#[test]
fn a_checkpoint_of_two_ranks_goes_on_on_three() {
    let (_tmp, one, many) = tank_on_one_and_two(longer);
    run_on_ranks("hydrostatic-2d.toml", 3, &many, longer, true);
    let s = summary(&many);
    assert_eq!(s["mpi"]["ranks"], 3);
    assert_eq!(s["steps"], 200);
    // Three slabs of the 0.5 m tank, each wider than the halo: rank 0's
    // only neighbour is rank 1, so its halo exchanges send one message
    // each (an all-to-all would send two).
    let t = &s["mpi"]["rank0_per_step"];
    let (msgs, exch) = (
        t["messages"].as_f64().unwrap(),
        t["exchanges"].as_f64().unwrap(),
    );
    println!("rank 0 per step: {exch} exchanges, {msgs} messages");
    assert!(exch > 0.0 && msgs < 1.1 * exch, "{t}");
    assert_eq!(frames(&many).len(), frames(&one).len());
    // The resumed run rebuilds its neighbour lists at the checkpoint's
    // positions (one process keeps those of the last search, at r*): the
    // same tolerance still holds.
    let worst = probe_differences(&one, &many);
    assert!(worst < 1e-6, "probes differ by {worst:e} of rho g H");
}

#[test]
fn two_ranks_deflect_the_hydrostatic_plate_as_one_process() {
    // The cut between the two slabs falls across the plate: each rank
    // sums the wall pressures it owns, and both step the same beam.
    fn short(c: &mut Case) {
        c.simulation.end_time = 0.3;
    }
    let tmp = tempfile::tempdir().unwrap();
    let (one, two) = (tmp.path().join("one"), tmp.path().join("two"));
    run_case(&repo().join("cases/hydrostatic-plate.toml"), &one, short);
    run_on_ranks("hydrostatic-plate.toml", 2, &two, short, false);
    let s = summary(&two);
    assert_eq!(s["mpi"]["ranks"], 2);
    let (a, b) = (node_series(&one, "mid", 1), node_series(&two, "mid", 1));
    assert_eq!(a.len(), b.len());
    let peak = a.iter().map(|v| v.1.abs()).fold(0.0, f64::max);
    let worst = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x.1 - y.1).abs())
        .fold(0.0, f64::max);
    println!(
        "plate: mid-span deflection peak {peak:.3e} m, runs apart by {:.2e} of it",
        worst / peak
    );
    // Issue 10: the structure's deflections within 0.1 %.
    assert!(worst <= 1e-3 * peak, "deflections apart by {worst:e} m");
}

/// The rough dam break (`make_rough`) with three retries.
fn rough(c: &mut Case) {
    make_rough(c, 3);
}

/// The log lines of a run's retries.
fn retries_logged(dir: &std::path::Path) -> Vec<String> {
    std::fs::read_to_string(dir.join("log.txt"))
        .unwrap()
        .lines()
        .filter(|l| l.contains("retrying with dt/"))
        .map(str::to_owned)
        .collect()
}

#[test]
fn two_ranks_retry_a_troubled_window_together() {
    let tmp = tempfile::tempdir().unwrap();
    let (one, two) = (tmp.path().join("one"), tmp.path().join("two"));
    let case = repo().join("cases/dam-break-2d.toml");
    assert_eq!(
        run_case(&case, &one, rough),
        mps_fem::run::Outcome::Finished
    );
    // Every rank rewinds its own particles and the ranks split the whole
    // set anew; run_on_ranks asserts that every rank finishes.
    run_on_ranks("dam-break-2d.toml", 2, &two, rough, false);
    for dir in [&one, &two] {
        let s = summary(dir);
        assert_eq!(s["status"], "finished", "{s}");
        assert!(s["retried_steps"].as_u64().unwrap() >= 1, "{s}");
        // The rewound windows left one probe row a step, times strictly
        // increasing to the end, and a frame every 0.05 s.
        let (_, rows) = read_csv(&dir.join("probes.csv"));
        assert_eq!(rows.len() as u64, s["steps"].as_u64().unwrap() + 1);
        assert!(rows.windows(2).all(|w| w[1][0] > w[0][0]));
        assert!((rows.last().unwrap()[0] - 0.3).abs() < 1e-9);
        assert_eq!(frames(dir).len(), 7);
    }
    assert_eq!(summary(&two)["mpi"]["ranks"], 2);
    // The same trouble at the same step sends both runs back to the same
    // window start: two ranks step as one process does until then.
    let (a, b) = (retries_logged(&one), retries_logged(&two));
    println!("one process: {a:?}\ntwo ranks: {b:?}");
    let window = |l: &str| l.split("going back to ").nth(1).map(str::to_owned);
    assert_eq!(window(&a[0]), window(&b[0]));
}
