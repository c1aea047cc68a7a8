//! The summary of a parameter sweep (Section 4.1: the floating box at five
//! Young's moduli): one row per run folder with the body's modulus, its
//! largest deformation ratio Delta = delta_max / l over the run (from
//! [`crate::deformation`]), the largest pressure at each of the body's
//! pressure probes (the rows of probes.csv: every step), the wall time and
//! the particle count (summary.json); and the maximum pressure along the
//! body per run (Fig. 21).

use crate::case::BodyKind;
use crate::deformation::{self, Peak};
use crate::series::{self, PostError};
use crate::table::Table;
use std::path::{Path, PathBuf};

/// One run of the sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepRow {
    pub run: PathBuf,
    /// The body's Young's modulus (Pa).
    pub youngs_modulus: f64,
    /// Its largest delta_max over the run, with Delta, t and s.
    pub peak: Peak,
    /// Per pressure probe: name, s (the probe's model x from the body's
    /// min-x end, m) and its largest pressure over the run (Pa).
    pub probes: Vec<(String, f64, f64)>,
    pub wall_s: f64,
    pub particles: u64,
}

/// Summarises one run folder for the elastic body `body`; writes the
/// body's deformation series to RUN/deformation.csv on the way.
pub fn summarise(run: &Path, body: &str, quiet: bool) -> Result<SweepRow, PostError> {
    series::check_run(run)?;
    let case = series::load_case(run)?;
    let names: Vec<&str> = case.bodies.iter().map(|b| b.name.as_str()).collect();
    let name = series::pick("body", body, &names)?;
    let spec = case
        .bodies
        .iter()
        .find(|b| b.name == name)
        .expect("picked from the list");
    let (youngs_modulus, x0) = match (spec.kind, &spec.solid, &spec.beam) {
        (BodyKind::Solid, Some(s), _) => (s.youngs_modulus, s.min.first().copied().unwrap_or(0.0)),
        (BodyKind::Beam, _, Some(b)) => (b.youngs_modulus, 0.0),
        _ => {
            return Err(PostError::Input(format!(
                "{}: body `{name}` is rigid: a sweep needs a beam or a solid (--body)",
                run.join("case.toml").display()
            )))
        }
    };
    let report = deformation::extract(run, Some(name), &run.join("deformation.csv"), None, quiet)?;
    let peak = report.peaks.into_iter().next().ok_or_else(|| {
        PostError::Failed(format!(
            "{}: no whole structure frame to measure the deformation from",
            run.join("frames").display()
        ))
    })?;
    let mut probes = Vec::new();
    if !spec.pressure_probes.is_empty() {
        let table = Table::read(&run.join("probes.csv")).map_err(PostError::Failed)?;
        for (p, point) in &spec.pressure_probes {
            let column = table.numbers(p).map_err(PostError::Failed)?;
            let max = column.iter().copied().fold(f64::NAN, f64::max);
            probes.push((p.clone(), point.first().copied().unwrap_or(0.0) - x0, max));
        }
    }
    let path = run.join("summary.json");
    let text = std::fs::read_to_string(&path)
        .map_err(|e| PostError::Input(format!("{}: cannot read: {e}", path.display())))?;
    let summary: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| PostError::Failed(format!("{}: not JSON: {e}", path.display())))?;
    let wall_s = summary["wall_s"].as_f64().unwrap_or(f64::NAN);
    let particles = summary["particles"]["total"].as_u64().unwrap_or(0);
    Ok(SweepRow {
        run: run.to_owned(),
        youngs_modulus,
        peak,
        probes,
        wall_s,
        particles,
    })
}

/// The CSV header and rows of a sweep, ordered by modulus: `E_MPa,
/// Delta_max, delta_max_m, t_at_max_s, s_at_max_m, pmax_<probe>_Pa...,
/// wall_s, particles`. Every run must have the same probes.
pub fn table(rows: &[SweepRow]) -> Result<(String, Vec<String>), PostError> {
    let mut rows: Vec<&SweepRow> = rows.iter().collect();
    rows.sort_by(|a, b| a.youngs_modulus.total_cmp(&b.youngs_modulus));
    let probes: Vec<&str> = rows
        .first()
        .map(|r| r.probes.iter().map(|p| p.0.as_str()).collect())
        .unwrap_or_default();
    if let Some(r) = rows.iter().find(|r| {
        r.probes
            .iter()
            .map(|p| p.0.as_str())
            .ne(probes.iter().copied())
    }) {
        return Err(PostError::Input(format!(
            "{}: its pressure probes differ from {}'s: sweep runs of one case",
            r.run.display(),
            rows[0].run.display()
        )));
    }
    let mut header = "E_MPa,Delta_max,delta_max_m,t_at_max_s,s_at_max_m".to_string();
    for p in &probes {
        header.push_str(&format!(",pmax_{p}_Pa"));
    }
    header.push_str(",wall_s,particles");
    let lines = rows
        .iter()
        .map(|r| {
            let mut l = [
                r.youngs_modulus / 1e6,
                r.peak.ratio,
                r.peak.delta_max,
                r.peak.t,
                r.peak.s,
            ]
            .map(series::cell)
            .join(",");
            for p in &r.probes {
                l.push(',');
                l.push_str(&series::cell(p.2));
            }
            l.push_str(&format!(",{},{}", series::cell(r.wall_s), r.particles));
            l
        })
        .collect();
    Ok((header, lines))
}

/// The maximum pressure along the body (Fig. 21): `s_m`, then one column
/// per run, `E<modulus>MPa` (Pa), a row per probe.
pub fn profile(rows: &[SweepRow]) -> (String, Vec<String>) {
    let mut rows: Vec<&SweepRow> = rows.iter().collect();
    rows.sort_by(|a, b| a.youngs_modulus.total_cmp(&b.youngs_modulus));
    let mut header = "s_m".to_string();
    for r in &rows {
        header.push_str(&format!(",E{}MPa", r.youngs_modulus / 1e6));
    }
    let n = rows.first().map_or(0, |r| r.probes.len());
    let lines = (0..n)
        .map(|k| {
            let mut l = series::cell(rows[0].probes[k].1);
            for r in &rows {
                l.push(',');
                l.push_str(&series::cell(r.probes.get(k).map_or(f64::NAN, |p| p.2)));
            }
            l
        })
        .collect();
    (header, lines)
}

/// A Markdown table of the sweep against reference ratios (E in Pa,
/// Delta), for README lines.
pub fn markdown(rows: &[SweepRow], reference: &[(f64, f64)]) -> String {
    let mut rows: Vec<&SweepRow> = rows.iter().collect();
    rows.sort_by(|a, b| a.youngs_modulus.total_cmp(&b.youngs_modulus));
    let mut s = String::from(
        "| E (MPa) | Delta_max | paper | at t (s), s (m) | max bottom pressure (Pa), probe | wall time (s) | particles |\n\
         | --- | --- | --- | --- | --- | --- | --- |\n",
    );
    for r in rows {
        let paper = reference
            .iter()
            .find(|(e, _)| (e / r.youngs_modulus - 1.0).abs() < 1e-6)
            .map_or("-".to_string(), |(_, d)| format!("{d}"));
        let top = r
            .probes
            .iter()
            .max_by(|a, b| a.2.total_cmp(&b.2))
            .map_or("-".to_string(), |p| format!("{:.0}, {}", p.2, p.0));
        s.push_str(&format!(
            "| {} | {:.4} | {paper} | {:.3}, {:.3} | {top} | {:.0} | {} |\n",
            r.youngs_modulus / 1e6,
            r.peak.ratio,
            r.peak.t,
            r.peak.s,
            r.wall_s,
            r.particles
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(e: f64, ratio: f64, probes: &[(&str, f64, f64)]) -> SweepRow {
        SweepRow {
            run: PathBuf::from(format!("E{e}")),
            youngs_modulus: e,
            peak: Peak {
                body: "box".into(),
                length: 0.32,
                delta_max: ratio * 0.32,
                ratio,
                t: 0.5,
                s: 0.16,
                node: 3,
            },
            probes: probes
                .iter()
                .map(|(n, s, p)| (n.to_string(), *s, *p))
                .collect(),
            wall_s: 10.0,
            particles: 100,
        }
    }

    #[test]
    fn rows_come_out_by_modulus_with_one_column_per_probe() {
        let p = [("a", 0.0, 5.0), ("b", 0.1, 7.0)];
        let rows = [row(1e7, 0.001, &p), row(1e5, 0.03, &p)];
        let (h, l) = table(&rows).unwrap();
        assert_eq!(
            h,
            "E_MPa,Delta_max,delta_max_m,t_at_max_s,s_at_max_m,pmax_a_Pa,pmax_b_Pa,wall_s,particles"
        );
        assert!(l[0].starts_with("1e-1,3e-2,"), "{}", l[0]);
        assert!(l[1].starts_with("1e1,1e-3,"), "{}", l[1]);
        let (h, l) = profile(&rows);
        assert_eq!(h, "s_m,E0.1MPa,E10MPa");
        assert_eq!(l, vec!["0e0,5e0,5e0", "1e-1,7e0,7e0"]);
        let md = markdown(&rows, &[(1e5, 0.035)]);
        assert!(md.contains("| 0.1 | 0.0300 | 0.035 |"), "{md}");
        assert!(md.contains("| 10 | 0.0010 | - |"), "{md}");
    }

    #[test]
    fn runs_with_different_probes_are_refused() {
        let rows = [row(1e5, 0.03, &[("a", 0.0, 1.0)]), row(1e6, 0.01, &[])];
        assert!(matches!(table(&rows), Err(PostError::Input(_))));
    }
}
