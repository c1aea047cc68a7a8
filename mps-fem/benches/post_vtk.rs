//! `post vtk` speed: 100 synthetic frames of 10^5 particles (2D, the
//! frame format the solver writes) converted with 1 and 2 threads; prints
//! the wall time and the MB/s of `.vtu` written. Run with
//! `cargo bench -p mps-fem --bench post_vtk` (README, "post vtk").
//! `POST_VTK_BENCH_RUN=DIR` keeps the run folder there (frames written
//! once; later runs reuse them), e.g. to time or profile `post vtk DIR`.

use mps_fem::frame;
use mps_fem::particles::{Kind, Particles};
use mps_fem::vtk::{self, ExportOptions};
use std::io::Write;
use std::time::Instant;

fn main() {
    let (n, frames) = (100_000usize, 100u64);
    let dir = tempfile::tempdir().expect("a temporary folder");
    let kept = std::env::var_os("POST_VTK_BENCH_RUN").map(std::path::PathBuf::from);
    let run = kept.as_deref().unwrap_or(dir.path());
    std::fs::create_dir_all(run.join("frames")).unwrap();
    let side = (n as f64).sqrt().ceil() as usize;
    let mut p = Particles::<2>::default();
    for i in 0..n {
        let (x, y) = ((i % side) as f64 * 0.01, (i / side) as f64 * 0.01);
        let kind = if i % 17 == 0 { Kind::Wall } else { Kind::Fluid };
        p.push(
            kind,
            nalgebra::Vector2::new(x, y),
            nalgebra::Vector2::new(0.1 * y, -0.2 * x),
        );
        p.pressure[i] = 1000.0 * 9.81 * y;
    }
    for k in 0..frames {
        for v in p.pos.iter_mut() {
            v[1] += 1e-4;
        }
        let path = run.join("frames").join(frame::file_name(k));
        if !path.exists() {
            frame::write(&path, k, k as f64 * 0.01, &p).unwrap();
        }
    }
    println!("post vtk: {frames} frames of {n} particles (2D), raw binary; 3 runs each");
    // Before each run: the disk as `dd if=/dev/zero of=FILE bs=8M
    // count=128 conv=fsync` measures it (the machine may be shared).
    let disk = || {
        let path = run.join("disk.tmp");
        // Not zeros: a calloc'd block would be the kernel's one zero page,
        // copied from cache.
        let block: Vec<u8> = (0..8usize << 20).map(|i| (i * 31 % 251) as u8).collect();
        let t = Instant::now();
        let mut f = std::fs::File::create(&path).unwrap();
        for _ in 0..128 {
            f.write_all(&block).unwrap();
        }
        f.sync_all().unwrap();
        let mbs = 128.0 * block.len() as f64 / 1e6 / t.elapsed().as_secs_f64();
        std::fs::remove_file(&path).unwrap();
        mbs
    };
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    for threads in [1, 2] {
        let opts = ExportOptions {
            threads: Some(threads),
            ..Default::default()
        };
        let (mut speeds, mut disks) = (Vec::new(), Vec::new());
        for _ in 0..3 {
            // A first conversion: no .vtu of an earlier one to replace.
            let _ = std::fs::remove_dir_all(run.join("vtk"));
            disks.push(disk());
            let t = Instant::now();
            let rep = vtk::export(run, &opts).unwrap();
            let wall = t.elapsed().as_secs_f64();
            let mb = rep.bytes as f64 / 1e6;
            println!(
                "  threads {threads}: {wall:.2} s, {mb:.0} MB written, {:.0} MB/s, {:.1} frames/s (disk {:.0} MB/s)",
                mb / wall,
                rep.files as f64 / wall,
                disks.last().unwrap()
            );
            speeds.push(mb / wall);
        }
        let (s, d) = (median(speeds), median(disks));
        println!(
            "  threads {threads}: median {s:.0} MB/s, disk {d:.0} MB/s, ratio {:.2}",
            s / d
        );
    }
}
