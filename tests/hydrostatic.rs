//! Hydrostatics (cases/hydrostatic-2d.toml): still water 0.3 m deep in a
//! 0.5 m wide tank, 2 s. Tolerance from the issue: the pressure averaged over
//! t in [1, 2] s at 1/4, 1/2 and 3/4 depth within 3 % of rho g h (h below the
//! still-water surface, the top of the fluid block); no fluid particle passes
//! a wall; free-surface flags only near the top.

mod common;
use common::*;
use mps_fem::run::Outcome;

#[test]
fn still_water_holds_hydrostatic_pressure_and_stays_in_the_tank() {
    let dir = tempfile::tempdir().unwrap();
    let case = repo().join("cases/hydrostatic-2d.toml");
    assert_eq!(run_case(&case, dir.path(), |_| {}), Outcome::Finished);
    let (header, rows) = read_csv(&dir.path().join("probes.csv"));
    assert_eq!(
        header,
        ["t", "quarter_depth", "half_depth", "three_quarter_depth"]
    );
    let (rho, g, surface) = (1000.0, 9.81, 0.3);
    for (k, y) in [(1, 0.225), (2, 0.15), (3, 0.075)] {
        let late: Vec<f64> = rows.iter().filter(|r| r[0] >= 1.0).map(|r| r[k]).collect();
        assert!(late.len() > 500, "probe rows after 1 s: {}", late.len());
        let mean = late.iter().sum::<f64>() / late.len() as f64;
        let exact = rho * g * (surface - y);
        let err = (mean - exact).abs() / exact;
        println!(
            "{}: mean {mean:.1} Pa, rho g h {exact:.1} Pa, error {:.2} %",
            header[k],
            100.0 * err
        );
        assert!(
            err < 0.03,
            "{}: {mean:.1} Pa vs {exact:.1} Pa ({:.2} %)",
            header[k],
            100.0 * err
        );
    }
    let dp = 0.01;
    for f in frames(dir.path()) {
        for i in 0..f.kind.len() {
            if f.kind[i] != 0 {
                continue;
            }
            let [x, y, _] = f.pos[i];
            assert!(
                (0.0..=0.5).contains(&x) && y >= 0.0,
                "t = {}: fluid particle {} at ({x}, {y}) passed a wall",
                f.time,
                f.id[i]
            );
            if f.free_surface[i] == 1 && f.time > 0.0 {
                assert!(
                    y > surface - 3.0 * dp,
                    "t = {}: particle {} at depth {:.3} m flagged free surface",
                    f.time,
                    f.id[i],
                    surface - y
                );
            }
        }
    }
}
