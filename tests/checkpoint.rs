//! Checkpoints and `mps-fem resume` (issue 9, items 1-2): a run killed
//! and resumed is bit for bit the run that went straight through, the
//! thread count does not change a bit, damaged or foreign checkpoints are
//! skipped or refused, Ctrl-C checkpoints, and a full disk ends the run
//! with its last checkpoint intact. Numerical trouble (item 3) stops the
//! run naming the particle, body or step, keeps the last good checkpoint,
//! and with `simulation.retries` redoes the troubled steps with smaller dt.

mod common;
use common::*;
use mps_fem::case::Case;
use mps_fem::checkpoint;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_mps-fem")
}

fn mps_fem(args: &[&str]) -> Output {
    Command::new(bin()).args(args).output().unwrap()
}

fn text(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The moored flexible platform (cases/moored-platform.toml: a floating
/// beam on two mooring springs, hit by a dam-break bore) at dp = 0.0025
/// (the coarsest its 8 mm boundary allows), 150 steps of 2e-4 s, a frame
/// every 25 steps and a floor probe: about 4 s of wall time.
fn platform(dir: &Path) -> PathBuf {
    write_case(dir, "cases/moored-platform.toml", "platform.toml", |c| {
        c.simulation.dp = Some(0.0025);
        c.simulation.end_time = 0.03;
        // Free from the start (the case holds it to 0.1 s): the state
        // checkpointed is a moving, bending body's.
        c.bodies[0].hold_until = None;
        c.simulation.output_interval = 0.005;
        c.probes = vec![toml::from_str("name = \"floor\"\npoint = [0.3, 0.005]").unwrap()];
    })
}

/// The files of run folder `a` that differ from (or are missing in) `b`:
/// every frame and the three CSVs; `b` holding extra frames counts too.
fn differences(a: &Path, b: &Path) -> Vec<String> {
    let names = |d: &Path| -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d.join("frames"))
            .unwrap()
            .map(|e| format!("frames/{}", e.unwrap().file_name().to_string_lossy()))
            .collect();
        v.sort();
        v
    };
    let (na, nb) = (names(a), names(b));
    let mut bad: Vec<String> = nb
        .iter()
        .filter(|n| !na.contains(n))
        .map(|n| format!("{n} (extra)"))
        .collect();
    for n in na
        .iter()
        .map(String::as_str)
        .chain(["probes.csv", "bodies.csv", "nodes.csv"])
    {
        let (x, y) = (std::fs::read(a.join(n)), std::fs::read(b.join(n)));
        match (x, y) {
            (Ok(x), Ok(y)) if x == y => {}
            (Err(_), Err(_)) => {}
            _ => bad.push(n.to_string()),
        }
    }
    bad
}

fn copy_dir(from: &Path, to: &Path) {
    let o = Command::new("cp")
        .args(["-a", from.to_str().unwrap(), to.to_str().unwrap()])
        .status()
        .unwrap();
    assert!(o.success());
}

fn status(dir: &Path) -> String {
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    s["status"].as_str().unwrap().to_string()
}

/// Waits for `path` to appear (at most a minute).
fn wait_for(path: &Path, child: &mut std::process::Child) {
    let t = Instant::now();
    while !path.exists() {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before {} appeared",
            path.display()
        );
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "no {}",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn a_run_killed_and_resumed_is_bit_for_bit_the_straight_run_whatever_the_thread_count() {
    let tmp = tempfile::tempdir().unwrap();
    let case = platform(tmp.path());
    let case = case.to_str().unwrap();
    let dir = |n: &str| tmp.path().join(n);
    let t0 = Instant::now();
    let o = mps_fem(&[
        "run",
        case,
        "--out",
        dir("straight").to_str().unwrap(),
        "--threads",
        "2",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let straight = t0.elapsed().as_secs_f64();

    // Killed (SIGKILL) soon after its checkpoint at step 70 of 150.
    let killed = dir("killed");
    let mut child = Command::new(bin())
        .args([
            "run",
            case,
            "--out",
            killed.to_str().unwrap(),
            "--threads",
            "2",
            "--quiet",
        ])
        .args(["--checkpoint-every", "70"])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_for(
        &checkpoint::folder(&killed).join(checkpoint::file_name(70)),
        &mut child,
    );
    std::thread::sleep(Duration::from_millis(300));
    child.kill().unwrap();
    child.wait().unwrap();
    assert_eq!(status(&killed), "running", "killed mid-run");
    let rows = std::fs::read_to_string(killed.join("probes.csv"))
        .unwrap()
        .lines()
        .count();
    println!("killed at {rows} probe rows (the checkpoint holds 71 with the header)");
    let o = mps_fem(&[
        "resume",
        killed.to_str().unwrap(),
        "--threads",
        "2",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(status(&killed), "finished");
    let d = differences(&dir("straight"), &killed);
    assert!(d.is_empty(), "resumed run differs: {d:?}");
    let frames = std::fs::read_dir(killed.join("frames")).unwrap().count();
    assert!(frames >= 15, "{frames} frame files compared");

    // One thread against two: every frame and CSV the same bits.
    let t1 = Instant::now();
    let o = mps_fem(&[
        "run",
        case,
        "--out",
        dir("one").to_str().unwrap(),
        "--threads",
        "1",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    println!(
        "wall: 2 threads {straight:.1} s, 1 thread {:.1} s",
        t1.elapsed().as_secs_f64()
    );
    let d = differences(&dir("straight"), &dir("one"));
    assert!(d.is_empty(), "1 thread differs from 2: {d:?}");
}

/// Still water (cases/hydrostatic-2d.toml), 50 steps, a checkpoint every 20.
fn hydrostatic_run(dir: &Path, end: &str) -> Output {
    mps_fem(&[
        "run",
        repo().join("cases/hydrostatic-2d.toml").to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--end",
        end,
        "--checkpoint-every",
        "20",
        "--quiet",
    ])
}

#[test]
fn a_damaged_newest_checkpoint_is_skipped_and_another_cases_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let a = tmp.path().join("a");
    let o = hydrostatic_run(&a, "0.05");
    assert!(o.status.success(), "{}", text(&o));
    // Steps 40 and 50 (the end) are kept, 20 is removed.
    let kept: Vec<u64> = checkpoint::list(&a).iter().map(|c| c.0).collect();
    assert_eq!(kept, vec![50, 40]);
    let reference = tmp.path().join("reference");
    copy_dir(&a, &reference);
    // Half-written newest checkpoint (as after a crash mid-write).
    let newest = checkpoint::folder(&a).join(checkpoint::file_name(50));
    let bytes = std::fs::read(&newest).unwrap();
    std::fs::write(&newest, &bytes[..bytes.len() / 2]).unwrap();
    let o = mps_fem(&["resume", a.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", text(&o));
    let e = text(&o);
    assert!(
        e.contains("skipping") && e.contains("checkpoint_000000050.bin"),
        "{e}"
    );
    assert!(e.contains("checksum"), "{e}");
    let d = differences(&reference, &a);
    assert!(d.is_empty(), "resumed from step 40: {d:?}");
    assert_eq!(status(&a), "finished");

    // Another case's checkpoint (a deeper end time is not a difference:
    // `resume --end` may move it; another dp is).
    let b = tmp.path().join("b");
    let o = mps_fem(&[
        "run",
        repo().join("cases/hydrostatic-2d.toml").to_str().unwrap(),
        "--out",
        b.to_str().unwrap(),
        "--end",
        "0.02",
        "--dp",
        "0.02",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let foreign = checkpoint::list(&b)[0].1.clone();
    let planted = checkpoint::folder(&a).join(checkpoint::file_name(999));
    std::fs::copy(&foreign, &planted).unwrap();
    let o = mps_fem(&["resume", a.to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("another case"), "{}", text(&o));
    std::fs::remove_file(&planted).unwrap();

    // No checkpoints, no run folder, an --end before the checkpoint.
    std::fs::remove_dir_all(checkpoint::folder(&b)).unwrap();
    let o = mps_fem(&["resume", b.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("no checkpoint"), "{}", text(&o));
    let o = mps_fem(&["resume", tmp.path().join("nothing").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("not a run folder"), "{}", text(&o));
    let o = mps_fem(&["resume", a.to_str().unwrap(), "--end", "0.01"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("not after"), "{}", text(&o));
    let case = repo().join("cases/hydrostatic-2d.toml");
    let c = tmp.path().join("c");
    let o = mps_fem(&[
        "run",
        case.to_str().unwrap(),
        "--out",
        c.to_str().unwrap(),
        "--checkpoint-every",
        "0",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("checkpoint_every_steps"), "{}", text(&o));
}

#[test]
fn ctrl_c_writes_a_checkpoint_and_the_resumed_run_matches_the_straight_one() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    let o = hydrostatic_run(&a, "0.3");
    assert!(o.status.success(), "{}", text(&o));
    let case = repo().join("cases/hydrostatic-2d.toml");
    let mut child = Command::new(bin())
        .args(["run", case.to_str().unwrap(), "--out", b.to_str().unwrap()])
        .args(["--end", "0.3", "--checkpoint-every", "20", "--quiet"])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for(
        &checkpoint::folder(&b).join(checkpoint::file_name(20)),
        &mut child,
    );
    let k = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(k.success());
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(130), "{}", text(&out));
    assert!(text(&out).contains("mps-fem resume"), "{}", text(&out));
    assert_eq!(status(&b), "interrupted");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(b.join("summary.json")).unwrap()).unwrap();
    let step = s["steps"].as_u64().unwrap();
    assert!(step < 300, "interrupted at step {step} of 300");
    assert_eq!(
        checkpoint::list(&b)[0].0,
        step,
        "the checkpoint is of the last step"
    );
    let o = mps_fem(&["resume", b.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", text(&o));
    let d = differences(&a, &b);
    assert!(d.is_empty(), "{d:?}");
}

/// A file-size limit (`ulimit -f`, SIGXFSZ ignored so that writes fail
/// with EFBIG) stops a structure-only run whose nodes.csv outgrows it:
/// the message names the file and the last checkpoint, which is whole;
/// resumed without the limit, the run ends as the straight one.
#[test]
fn a_write_failure_ends_the_run_clearly_and_keeps_the_last_checkpoint() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    let case = repo().join("cases/cantilever-vibration-2d.toml");
    let args = |d: &Path| {
        format!(
            "{} run {} --out {} --end 0.03 --all-nodes --checkpoint-every 50 --quiet",
            bin(),
            case.display(),
            d.display()
        )
    };
    let o = Command::new("bash")
        .args(["-c", &args(&a)])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    // nodes.csv grows 1.5 kB a step: 256 kB last to about step 165.
    let o = Command::new("bash")
        .args([
            "-c",
            &format!("trap '' XFSZ; ulimit -f 256; exec {}", args(&b)),
        ])
        .output()
        .unwrap();
    let e = text(&o);
    println!("{e}");
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(
        e.contains("nodes.csv") && e.contains("last checkpoint"),
        "{e}"
    );
    let cps = checkpoint::list(&b);
    assert!(!cps.is_empty() && cps[0].0 < 500, "{cps:?}");
    let bytes = std::fs::read(&cps[0].1).unwrap();
    checkpoint::decode_header(&bytes).expect("the last checkpoint is whole");
    assert!(status(&b).starts_with("failed"), "{}", status(&b));
    let o = mps_fem(&["resume", b.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", text(&o));
    let d = differences(&a, &b);
    assert!(d.is_empty(), "{d:?}");
}

/// A full disk: a 1 MiB tmpfs (needs root; skipped where it cannot be
/// mounted) fills with frames and checkpoints; the run ends with a clear
/// message, the checkpoints on the disk are whole, a resume on the disk
/// made read-only says so, and the folder moved to a bigger disk resumes
/// to the straight run's results.
#[test]
fn a_full_disk_ends_the_run_clearly_and_keeps_the_last_checkpoint() {
    let tmp = tempfile::tempdir().unwrap();
    let mnt = tmp.path().join("small");
    std::fs::create_dir_all(&mnt).unwrap();
    let ok = Command::new("mount")
        .args([
            "-t",
            "tmpfs",
            "-o",
            "size=1m",
            "tmpfs",
            mnt.to_str().unwrap(),
        ])
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        println!("skipped: cannot mount a tmpfs here (not root)");
        return;
    }
    struct Unmount(PathBuf);
    impl Drop for Unmount {
        fn drop(&mut self) {
            let _ = Command::new("umount").arg(&self.0).status();
        }
    }
    let _guard = Unmount(mnt.clone());
    // A frame (96 kB) every 10 steps, a checkpoint (147 kB) every 10.
    let case = write_case(tmp.path(), "cases/hydrostatic-2d.toml", "h.toml", |c| {
        c.simulation.output_interval = 0.01;
        c.simulation.end_time = 0.15;
    });
    let run = |d: &Path| {
        mps_fem(&[
            "run",
            case.to_str().unwrap(),
            "--out",
            d.to_str().unwrap(),
            "--checkpoint-every",
            "10",
            "--quiet",
        ])
    };
    let a = tmp.path().join("a");
    let o = run(&a);
    assert!(o.status.success(), "{}", text(&o));
    let b = mnt.join("b");
    let o = run(&b);
    let e = text(&o);
    println!("{e}");
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(
        e.contains("No space left") && e.contains("last checkpoint"),
        "{e}"
    );
    let cps = checkpoint::list(&b);
    assert!(
        !cps.is_empty(),
        "a checkpoint was written before the disk filled"
    );
    for (_, p) in &cps {
        checkpoint::decode_header(&std::fs::read(p).unwrap()).expect("whole");
    }
    let leftover: Vec<_> = std::fs::read_dir(checkpoint::folder(&b))
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftover.is_empty(), "no half-written temporary is left");
    // The same disk read-only: resume says so and leaves the checkpoints.
    let ro = Command::new("mount")
        .args(["-o", "remount,ro", mnt.to_str().unwrap()])
        .status()
        .unwrap();
    assert!(ro.success());
    let o = mps_fem(&["resume", b.to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("Read-only file system"), "{}", text(&o));
    assert_eq!(checkpoint::list(&b), cps);
    let moved = tmp.path().join("moved");
    copy_dir(&b, &moved);
    let o = mps_fem(&["resume", moved.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", text(&o));
    let d = differences(&a, &moved);
    assert!(d.is_empty(), "{d:?}");
}

/// A small dam break (cases/dam-break-2d.toml at dp = 0.0073, 800 fluid
/// particles) forced to a fixed dt of 5e-3 s, a Courant number near 1.4
/// at the bore's speed (check refuses it; `mps.courant_max` lets it run):
/// near t = 0.145 s a particle is pushed out through the floor.
fn rough_dam_break(dir: &Path, retries: u32) -> PathBuf {
    write_case(dir, "cases/dam-break-2d.toml", "rough.toml", |c| {
        make_rough(c, retries);
        c.simulation.checkpoint_every_steps = Some(10);
    })
}

#[test]
fn numerical_trouble_stops_naming_particle_and_step_keeps_the_last_good_checkpoint_and_retries_on_resume(
) {
    let tmp = tempfile::tempdir().unwrap();
    let case = rough_dam_break(tmp.path(), 0);
    let run = tmp.path().join("run");
    let o = run_quiet(bin(), &case, &run);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let st = status(&run);
    // "stopped: step N at t = T s: particle I left the domain: position ..."
    let step: u64 = st
        .strip_prefix("stopped: step ")
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{st}"));
    assert!(
        st.contains("particle ") && st.contains("left the domain"),
        "{st}"
    );
    // The diagnosis: at 1.4 times the Courant limit of a fixed step the
    // fastest particle moves more than a spacing a step.
    assert!(
        st.contains("more than one spacing a step") && st.contains("lower `dt`"),
        "{st}"
    );
    // The newest checkpoint is the last good state, named with the way on.
    let (last, path) = checkpoint::list(&run)[0].clone();
    assert!(last < step, "checkpoint {last}, trouble at {step}");
    assert!(
        st.contains(&format!("The last good checkpoint is {}", path.display()))
            && st.contains("add `retries = 3`"),
        "{st}"
    );
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(checkpoint::decode_header(&bytes).unwrap().0.step, last);
    // Nothing of the troubled step was written: every frame is finite.
    for f in frames(&run) {
        assert!(f.pos.iter().flatten().all(|x| x.is_finite()));
    }
    // Allowing retries in the run's case and resuming goes through.
    let rc = run.join("case.toml");
    let mut c = Case::load(&rc).unwrap();
    c.simulation.retries = 3;
    std::fs::write(&rc, toml::to_string(&c).unwrap()).unwrap();
    let o = mps_fem(&["resume", run.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", text(&o));
    let s = summary(&run);
    assert_eq!(s["status"], "finished", "{s}");
    assert!(s["retried_steps"].as_u64().unwrap() >= 1, "{s}");
    let log = std::fs::read_to_string(run.join("log.txt")).unwrap();
    assert!(
        log.contains("trouble at step") && log.contains("retrying with dt/2"),
        "{log}"
    );
    // The rewound windows left no duplicated or missing probe rows: one
    // row a step, times strictly increasing, to the end time.
    let (_, rows) = read_csv(&run.join("probes.csv"));
    assert_eq!(rows.len() as u64, s["steps"].as_u64().unwrap() + 1);
    assert!(rows.windows(2).all(|w| w[1][0] > w[0][0]));
    assert!((rows.last().unwrap()[0] - 0.3).abs() < 1e-9);
    let fr = frames(&run);
    assert_eq!(fr.len(), 7, "a frame every 0.05 s to 0.3 s");
}

#[test]
fn a_retry_allowance_changes_nothing_while_there_is_no_trouble() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = |n: &str| tmp.path().join(n);
    for (name, retries) in [("plain", 0), ("allowed", 3)] {
        let file = format!("{name}.toml");
        let case = write_case(tmp.path(), "cases/hydrostatic-2d.toml", &file, |c| {
            c.simulation.end_time = 0.05;
            c.simulation.output_interval = 0.01;
            c.simulation.retries = retries;
        });
        let o = run_quiet(bin(), &case, &dir(name));
        assert!(o.status.success(), "{}", text(&o));
    }
    assert_eq!(summary(&dir("allowed"))["retried_steps"], 0);
    let d = differences(&dir("plain"), &dir("allowed"));
    assert!(d.is_empty(), "{d:?}");
}

#[test]
fn a_pressure_solve_that_keeps_missing_stops_the_run_at_the_miss_limit() {
    let tmp = tempfile::tempdir().unwrap();
    for limit in [3, 0] {
        let name = format!("limit{limit}.toml");
        let case = write_case(tmp.path(), "cases/hydrostatic-2d.toml", &name, |c| {
            c.simulation.end_time = 0.02;
            c.mps.ppe_max_iterations = 1;
            c.mps.ppe_tolerance = 1e-14;
            c.mps.ppe_miss_limit = limit;
        });
        let run = tmp.path().join(format!("run{limit}"));
        let o = run_quiet(bin(), &case, &run);
        let s = summary(&run);
        if limit == 0 {
            // Told to go on: every step missed, counted, none stopped it.
            assert!(o.status.success(), "{}", text(&o));
            assert_eq!(s["ppe_unconverged_steps"], s["steps"], "{s}");
        } else {
            assert_eq!(o.status.code(), Some(1), "{}", text(&o));
            let st = s["status"].as_str().unwrap();
            assert!(
                st.starts_with("stopped: step 3 ")
                    && st.contains("missed its tolerance on 3 steps in a row")
                    && st.contains("mps.ppe_max_iterations"),
                "{st}"
            );
        }
    }
}

#[test]
fn an_exploding_structure_stops_naming_the_body_and_node_before_it_is_written() {
    let tmp = tempfile::tempdir().unwrap();
    // The 1 m steel cantilever of cases/cantilever-tip-2d.toml from rest
    // under a tip load of 1e8 N (a static deflection of 19 m).
    let case = write_case(tmp.path(), "cases/cantilever-tip-2d.toml", "c.toml", |c| {
        let b = &mut c.bodies[0];
        b.initial = Default::default();
        b.loads[0].force = Some(vec![0.0, -1e8]);
    });
    let run = tmp.path().join("run");
    let o = run_quiet(bin(), &case, &run);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let st = status(&run);
    assert!(
        st.contains("body `cantilever`")
            && st.contains("exploded")
            && st.contains("node 20 moved")
            && st.contains("twice the body's size 1.000e0 m"),
        "{st}"
    );
    // What was written stays within the bound: the exploded step is not.
    let tip = node_series(&run, "tip", 1);
    assert!(!tip.is_empty());
    assert!(tip.iter().all(|(_, u)| u.abs() <= 2.0), "{tip:?}");
}
