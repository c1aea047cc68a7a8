//! How far a finished run is from its case's reference: the error
//! metrics of `mps-fem study` and of the validation tests (the tests call
//! these functions, so both report the same figures).
//!
//! - `front`: the dam-break surge front against Koshizuka & Oka's
//!   experiment ([`crate::front::errors`]);
//! - `plate`: the mid-span deflection of a clamped plate under still water
//!   against the clamped-beam formula, and the mean pressure on it
//!   against rho g H ([`plate`]);
//! - `wedge`: peak pressures at the probes A, C, D of the elastic wedge
//!   against the paper's Table 1 ([`wedge`]);
//! - `crest`: a solitary wave's crest height and arrival at two gauges
//!   against KdV ([`crests`]).

use crate::case::{BodyKind, Case, Motion};
use crate::frame::{self, Frame};
use crate::gauges;
use crate::table::Table;
use crate::waves::{WaveKind, WaveMaker};
use std::path::Path;

/// Linear interpolation in a series sorted by x; None outside it.
pub fn interp(series: &[(f64, f64)], x: f64) -> Option<f64> {
    series
        .windows(2)
        .find(|w| w[0].0 <= x && x <= w[1].0)
        .map(|w| {
            let (a, b) = (w[0], w[1]);
            if b.0 == a.0 {
                a.1
            } else {
                a.1 + (b.1 - a.1) * (x - a.0) / (b.0 - a.0)
            }
        })
}

/// The largest value of a series averaged over a centred window of
/// `window` (in x), over x in [x0, x1]: (value, x). (f64::MIN, 0) when
/// no point lies in [x0, x1].
pub fn windowed_peak(series: &[(f64, f64)], window: f64, x0: f64, x1: f64) -> (f64, f64) {
    let mut best = (f64::MIN, 0.0);
    for &(t, _) in series.iter().filter(|p| p.0 >= x0 && p.0 <= x1) {
        let inside: Vec<f64> = series
            .iter()
            .filter(|p| (p.0 - t).abs() <= 0.5 * window + 1e-12)
            .map(|p| p.1)
            .collect();
        let mean = inside.iter().sum::<f64>() / inside.len() as f64;
        if mean > best.0 {
            best = (mean, t);
        }
    }
    best
}

/// The error metrics `mps-fem study` knows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Metric {
    Front,
    Plate,
    Wedge,
    Crest,
}

/// The metric names, for messages.
pub const METRIC_NAMES: &str = "front, plate, wedge, crest";

impl std::str::FromStr for Metric {
    type Err = String;
    fn from_str(s: &str) -> Result<Metric, String> {
        match s {
            "front" => Ok(Metric::Front),
            "plate" => Ok(Metric::Plate),
            "wedge" => Ok(Metric::Wedge),
            "crest" => Ok(Metric::Crest),
            _ => Err(format!(
                "--metric {s}: unknown metric; give one of {METRIC_NAMES}"
            )),
        }
    }
}

const ALL: [Metric; 4] = [Metric::Front, Metric::Plate, Metric::Wedge, Metric::Crest];

impl Metric {
    pub fn name(self) -> &'static str {
        match self {
            Metric::Front => "front",
            Metric::Plate => "plate",
            Metric::Wedge => "wedge",
            Metric::Crest => "crest",
        }
    }

    /// Whether the metric applies to `case`; Err says what it needs.
    pub fn fits(self, case: &Case) -> Result<(), String> {
        let ok = match self {
            Metric::Front => {
                case.has_fluid() && case.bodies.is_empty() && case.wave_maker.is_none()
            }
            Metric::Plate => plate_body(case).is_some(),
            Metric::Wedge => wedge_body(case).is_some(),
            Metric::Crest => case
                .wave_maker
                .as_ref()
                .is_some_and(|w| w.kind == WaveKind::Solitary),
        };
        if ok {
            return Ok(());
        }
        Err(format!(
            "--metric {}: the case is not {}",
            self.name(),
            match self {
                Metric::Front => "a dam break (fluid blocks and no bodies)",
                Metric::Plate =>
                    "a plate under still water (a fixed beam body with an output node `mid`, and fluid)",
                Metric::Wedge => "a wedge (a body with pressure probes A, C and D)",
                Metric::Crest => "a solitary wave (a [wave_maker] of kind \"solitary\")",
            }
        ))
    }

    /// The one metric that fits `case`; Err naming the choices when none
    /// or several do.
    pub fn infer(case: &Case) -> Result<Metric, String> {
        let fit: Vec<Metric> = ALL.into_iter().filter(|m| m.fits(case).is_ok()).collect();
        match fit.as_slice() {
            [m] => Ok(*m),
            [] => Err(format!(
                "--metric: no metric fits this case; the metrics are {METRIC_NAMES}"
            )),
            _ => Err(format!(
                "--metric: several fit this case ({}); give one",
                fit.iter().map(|m| m.name()).collect::<Vec<_>>().join(", ")
            )),
        }
    }

    /// Whether the metric reads the shared reference folder.
    pub fn needs_reference(self) -> bool {
        matches!(self, Metric::Front | Metric::Wedge)
    }

    /// Its error columns in study.csv (percent, magnitudes).
    pub fn columns(self) -> Vec<&'static str> {
        match self {
            Metric::Front => vec![
                "front_worst_pysph_pct",
                "front_mean_pysph_pct",
                "front_worst_dualsphysics_pct",
                "front_mean_dualsphysics_pct",
            ],
            Metric::Plate => vec!["deflection_err_pct", "pressure_err_pct"],
            Metric::Wedge => vec![
                "A_err_pct",
                "C_err_pct",
                "D_err_pct",
                "A_paper_err_pct",
                "C_paper_err_pct",
                "D_paper_err_pct",
            ],
            Metric::Crest => vec![
                "crest_near_err_pct",
                "crest_far_err_pct",
                "arrival_far_err_pct",
            ],
        }
    }

    /// The columns drawn against wall time (the paper's own errors are
    /// not this run's).
    pub fn charted(self) -> Vec<&'static str> {
        let mut c = self.columns();
        c.retain(|n| !n.contains("_paper_"));
        c
    }

    /// The run's errors, one per [`Metric::columns`], in percent; NaN
    /// where there is nothing to compare with (the paper's error at a dp
    /// Table 1 does not have).
    pub fn measure(self, run: &Path, case: &Case, reference: &Path) -> Result<Vec<f64>, String> {
        let pct = |e: f64| 100.0 * e.abs();
        Ok(match self {
            Metric::Front => {
                let scale = crate::front::Scale::from_case(case)?;
                let sim = crate::front::dimensionless_series(run, &scale)?;
                crate::front::errors(&sim, reference)?
                    .iter()
                    .flat_map(|e| [pct(e.worst), pct(e.mean)])
                    .collect()
            }
            Metric::Plate => {
                let p = plate(run, case)?;
                vec![pct(p.deflection_error), pct(p.pressure_error)]
            }
            Metric::Wedge => {
                let w = wedge(run, case, reference)?;
                let mut v: Vec<f64> = w.iter().map(|p| pct(p.error)).collect();
                v.extend(w.iter().map(|p| p.paper_error.unwrap_or(f64::NAN)));
                v
            }
            Metric::Crest => {
                let [near, far] = crest_stations(case)?;
                let fr = whole_frames(run)?;
                let c = crests(&fr, case, &[near, far])?;
                let a = solitary_amplitude(case)?;
                vec![
                    pct(c[0].height / a - 1.0),
                    pct(c[1].height / a - 1.0),
                    c[1].kdv_time.map_or(f64::NAN, |k| pct(c[1].time / k - 1.0)),
                ]
            }
        })
    }
}

/// Every whole frame of a run, in order (frames that cannot be read are
/// left out).
pub fn whole_frames(run: &Path) -> Result<Vec<Frame>, String> {
    let list =
        frame::list(run).map_err(|e| format!("{}: cannot list frames/: {e}", run.display()))?;
    let frames: Vec<Frame> = list
        .iter()
        .filter_map(|(_, p)| frame::read(p).ok())
        .collect();
    if frames.is_empty() {
        return Err(format!("{}: no whole frame", run.display()));
    }
    Ok(frames)
}

/// The plate of [`plate`]: the fixed beam body with an output node `mid`.
fn plate_body(case: &Case) -> Option<usize> {
    if !case.has_fluid() {
        return None;
    }
    case.bodies.iter().position(|b| {
        b.kind == BodyKind::Beam
            && b.motion == Motion::Fixed
            && b.output_nodes.contains_key("mid")
            && b.beam.as_ref().is_some_and(|m| {
                m.length.is_some()
                    && m.area.is_some()
                    && m.second_moment.is_some()
                    && m.density.is_some()
            })
    })
}

/// The body of [`wedge`]: the first with pressure probes A, C and D.
fn wedge_body(case: &Case) -> Option<usize> {
    case.bodies.iter().position(|b| {
        WEDGE_PROBES
            .iter()
            .all(|p| b.pressure_probes.contains_key(*p))
    })
}

/// The hydrostatic plate's figures.
#[derive(Clone, Debug, PartialEq)]
pub struct PlateError {
    /// -g (rho H + rho_s A) L^4 / (384 E I) (m): the clamped-clamped beam
    /// under the water's weight and its own, per unit width.
    pub analytic: f64,
    /// The mid-span node's mean vertical displacement over the last 30 %
    /// of the run (m), and its spread (max - min) there.
    pub deflection: f64,
    pub spread: f64,
    /// Samples averaged.
    pub samples: usize,
    /// |deflection - analytic| / |analytic|.
    pub deflection_error: f64,
    /// The fluid's mean force on the plate over the same window per unit
    /// length (Pa), against rho g H.
    pub pressure: f64,
    pub hydrostatic: f64,
    pub pressure_error: f64,
}

/// The plate window: the last 30 % of the run, after the oscillation has
/// settled (hydrostatic-plate.toml: t in [0.7, 1] s).
const PLATE_WINDOW: f64 = 0.7;

/// Column `column` of `t`'s rows with t >= `t0`; an error naming the
/// file and `what` if there are none.
fn from_time(t: &Table, column: &str, t0: f64, what: &str) -> Result<Vec<f64>, String> {
    let v: Vec<f64> = t
        .numbers("t")?
        .iter()
        .zip(t.numbers(column)?)
        .filter(|p| *p.0 >= t0)
        .map(|p| *p.1)
        .collect();
    if v.is_empty() {
        return Err(format!(
            "{}: no row of {what} at t >= {t0} s",
            t.path.display()
        ));
    }
    Ok(v)
}

/// The hydrostatic plate (cases/hydrostatic-plate.toml, Fourey et al.
/// 2017): mid-span deflection (nodes.csv, node `mid`) and mean pressure
/// (bodies.csv, fy over the plate's length) against the clamped-beam
/// formula and rho g H, H the water's height over the fluid blocks, over
/// t >= 0.7 end_time. A 2D case.
pub fn plate(run: &Path, case: &Case) -> Result<PlateError, String> {
    let k = plate_body(case).ok_or_else(|| Metric::Plate.fits(case).unwrap_err())?;
    let b = &case.bodies[k];
    let beam = b.beam.as_ref().expect("plate_body checked");
    let (l, a, i, rho_s) = (
        beam.length.unwrap_or_default(),
        beam.area.unwrap_or_default(),
        beam.second_moment.unwrap_or_default(),
        beam.density.unwrap_or_default(),
    );
    let up = case.simulation.dimension - 1;
    let g = case.gravity()[up].abs();
    let top = case
        .fluid_blocks
        .iter()
        .map(|f| f.max[up])
        .fold(f64::MIN, f64::max);
    let bottom = case
        .fluid_blocks
        .iter()
        .map(|f| f.min[up])
        .fold(f64::MAX, f64::min);
    let (rho, h) = (case.fluid.density, top - bottom);
    let analytic = -g * (rho * h + rho_s * a) * l.powi(4) / (384.0 * beam.youngs_modulus * i);
    let t0 = PLATE_WINDOW * case.simulation.end_time;
    let nodes = Table::read(&run.join("nodes.csv"))?
        .filter("body", &b.name)?
        .filter("node", "mid")?;
    let late = from_time(&nodes, "uy", t0, "node `mid`")?;
    let deflection = late.iter().sum::<f64>() / late.len() as f64;
    let spread = late.iter().cloned().fold(f64::MIN, f64::max)
        - late.iter().cloned().fold(f64::MAX, f64::min);
    let bodies = Table::read(&run.join("bodies.csv"))?.filter("body", &b.name)?;
    let fy = from_time(&bodies, "fy", t0, &format!("body `{}`", b.name))?;
    let pressure = -fy.iter().sum::<f64>() / fy.len() as f64 / l;
    let hydrostatic = rho * g * h;
    Ok(PlateError {
        analytic,
        deflection,
        spread,
        samples: late.len(),
        deflection_error: (deflection - analytic).abs() / analytic.abs(),
        pressure,
        hydrostatic,
        pressure_error: (pressure - hydrostatic).abs() / hydrostatic,
    })
}

/// The wedge's pressure probes (Table 1's points).
pub const WEDGE_PROBES: [&str; 3] = ["A", "C", "D"];
/// The peaks are of the signal averaged over 50 us (5 steps at the
/// paper's dt, about the rise time of the semi-analytical peaks) ...
pub const WEDGE_WINDOW: f64 = 5e-5;
/// ... over the semi-analytical curves' span, t <= 2.2 ms (the chine wets)
/// ...
pub const WEDGE_UNTIL: f64 = 2.2e-3;
/// ... and, at A, from 0.23 ms where its curve starts (before it the keel's
/// first contact gives a spike of order rho V dp / dt).
pub const WEDGE_A_FROM: f64 = 2.3e-4;

/// One probe's peak pressure against Table 1.
#[derive(Clone, Debug, PartialEq)]
pub struct PeakError {
    pub probe: String,
    /// The windowed peak (Pa) and its time (s).
    pub peak: f64,
    pub time: f64,
    /// Table 1's reference (Pa).
    pub reference: f64,
    /// peak / reference - 1.
    pub error: f64,
    /// The paper's own error at the run's dp (percent, as printed), where
    /// Table 1 has that dp.
    pub paper_error: Option<f64>,
}

/// The file of the paper's Table 1 in the reference folder.
pub const TABLE1: &str = "paper_table1_wedge_peak_pressure.csv";

/// The elastic wedge (cases/wedge.toml): peak pressure at A, C, D
/// (probes.csv; [`WEDGE_WINDOW`], [`WEDGE_UNTIL`], [`WEDGE_A_FROM`])
/// against Table 1 in `reference_dir`, with the paper's error at the
/// case's dp.
pub fn wedge(run: &Path, case: &Case, reference_dir: &Path) -> Result<Vec<PeakError>, String> {
    wedge_body(case).ok_or_else(|| Metric::Wedge.fits(case).unwrap_err())?;
    let path = reference_dir.join(TABLE1);
    let table = Table::read(&path)?;
    let refs = table.numbers("reference_MPa")?;
    let points = match table
        .columns
        .get(table.index("point").unwrap_or(usize::MAX))
    {
        Some(crate::table::Column::Text(v)) => v.clone(),
        _ => return Err(format!("{}: no text column `point`", path.display())),
    };
    // `dp0.01_err_pct`: the paper's error at dp 0.01.
    let dp = case.dp();
    let paper_col = table.names.iter().find(|n| {
        n.strip_prefix("dp")
            .and_then(|r| r.strip_suffix("_err_pct"))
            .and_then(|v| v.parse::<f64>().ok())
            .is_some_and(|v| (v - dp).abs() <= 1e-9 * dp.max(1e-12))
    });
    let paper = paper_col.map(|c| table.numbers(c)).transpose()?;
    let probes = Table::read(&run.join("probes.csv"))?;
    let t = probes.numbers("t")?;
    let mut out = Vec::new();
    for name in WEDGE_PROBES {
        let row = points
            .iter()
            .position(|p| p == name)
            .ok_or_else(|| format!("{}: no row for point {name}", path.display()))?;
        let p: Vec<(f64, f64)> = t
            .iter()
            .cloned()
            .zip(probes.numbers(name)?.iter().cloned())
            .collect();
        let from = if name == "A" { WEDGE_A_FROM } else { 0.0 };
        let (peak, time) = windowed_peak(&p, WEDGE_WINDOW, from, WEDGE_UNTIL);
        if peak == f64::MIN {
            return Err(format!(
                "{}: no row of probe {name} in t in [{from}, {WEDGE_UNTIL}] s",
                run.join("probes.csv").display()
            ));
        }
        let reference = 1e6 * refs[row];
        out.push(PeakError {
            probe: name.into(),
            peak,
            time,
            reference,
            error: peak / reference - 1.0,
            paper_error: paper.map(|v| v[row]),
        });
    }
    Ok(out)
}

/// The crest (height above still water, time) of a gauge's series
/// (t, elevation): the largest elevation, refined by the parabola
/// through it and its two neighbours (frames are a fraction of the
/// crest's passage apart).
pub fn crest_peak(series: &[(f64, f64)]) -> (f64, f64) {
    let Some(k) = (0..series.len()).max_by(|&a, &b| series[a].1.total_cmp(&series[b].1)) else {
        return (f64::NAN, f64::NAN);
    };
    if k == 0 || k + 1 == series.len() {
        return (series[k].1, series[k].0);
    }
    let (t0, y0) = series[k - 1];
    let (t1, y1) = series[k];
    let (_, y2) = series[k + 1];
    let h = t1 - t0;
    let den = y0 - 2.0 * y1 + y2;
    if den >= 0.0 || !den.is_finite() {
        return (y1, t1);
    }
    let s = 0.5 * (y0 - y2) / den;
    (y1 - 0.25 * (y0 - y2) * s, t1 + s * h)
}

/// A crest at a gauge.
#[derive(Clone, Debug, PartialEq)]
pub struct Crest {
    /// The station (m).
    pub x: f64,
    /// Height above the still water (m) and time (s).
    pub height: f64,
    pub time: f64,
    /// The KdV crest's arrival (Eqs. 28-30).
    pub kdv_time: Option<f64>,
}

/// The case's solitary amplitude A (m).
fn solitary_amplitude(case: &Case) -> Result<f64, String> {
    case.wave_maker
        .as_ref()
        .filter(|w| w.kind == WaveKind::Solitary)
        .and_then(|w| w.amplitude)
        .ok_or_else(|| Metric::Crest.fits(case).unwrap_err())
}

/// The crest metric's two gauges: 1 m from the piston's face (the water's
/// smallest x), and half a metre before the first damping zone (the tank's
/// far end, 1.5 m, without one): x = 1 and 5.5 m (the ship's bow) in
/// cases/solitary-wave.toml.
pub fn crest_stations(case: &Case) -> Result<[f64; 2], String> {
    solitary_amplitude(case)?;
    let face = case
        .fluid_blocks
        .iter()
        .map(|b| b.min[0])
        .fold(f64::MAX, f64::min);
    let far = match case.damping_zones.first() {
        Some(z) => z.min[0] - 0.5,
        None => {
            case.fluid_blocks
                .iter()
                .map(|b| b.max[0])
                .fold(f64::MIN, f64::max)
                - 1.5
        }
    };
    Ok([face + 1.0, far])
}

/// The crest at each station `xs` (`mps_fem::gauges`' elevation, window
/// dp) over the frames, above the still water of the first frame (its
/// level between the first and last station), with the KdV arrival.
pub fn crests(frames: &[Frame], case: &Case, xs: &[f64]) -> Result<Vec<Crest>, String> {
    let spec = case
        .wave_maker
        .as_ref()
        .ok_or_else(|| Metric::Crest.fits(case).unwrap_err())?;
    let (Some(first), Some(lo), Some(hi)) = (
        frames.first(),
        xs.iter().cloned().reduce(f64::min),
        xs.iter().cloned().reduce(f64::max),
    ) else {
        return Err("no frame or no station".into());
    };
    let dp = case.dp();
    let still = gauges::still_level(first, dp, &[(lo - dp, hi + dp)]);
    let g = case.gravity().iter().map(|v| v * v).sum::<f64>().sqrt();
    let piston = case.bodies.iter().find(|b| b.name == spec.body);
    let maker = WaveMaker {
        body: 0,
        law: spec.law(g),
        start_time: spec.start_time,
        x0: piston.map_or(0.0, |b| b.position[0]),
    };
    let face0 = case
        .fluid_blocks
        .iter()
        .map(|b| b.min[0])
        .fold(f64::MAX, f64::min);
    Ok(xs
        .iter()
        .map(|&x| {
            let station = gauges::Station {
                name: format!("x{x}"),
                x,
                y: None,
            };
            let series: Vec<(f64, f64)> = frames
                .iter()
                .map(|f| (f.time, gauges::elevation(f, &station, dp, dp) - still))
                .collect();
            let (height, time) = crest_peak(&series);
            Crest {
                x,
                height,
                time,
                kdv_time: maker.crest_time(x, face0),
            }
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interp_and_windowed_peak_on_known_series() {
        let s = [(0.0, 0.0), (1.0, 10.0), (2.0, 0.0)];
        assert_eq!(interp(&s, 0.5), Some(5.0));
        assert_eq!(interp(&s, 2.5), None);
        // A spike of one sample is averaged down by a 3-sample window.
        let p: Vec<(f64, f64)> = (0..10)
            .map(|i| (i as f64, if i == 5 { 9.0 } else { 1.0 }))
            .collect();
        assert_eq!(windowed_peak(&p, 0.5, 0.0, 9.0), (9.0, 5.0));
        let (v, t) = windowed_peak(&p, 2.0, 0.0, 9.0);
        assert!((v - 11.0 / 3.0).abs() < 1e-12 && (t - 4.0).abs() < 1e-12);
        // Outside the span: nothing.
        assert_eq!(windowed_peak(&p, 2.0, 20.0, 30.0).0, f64::MIN);
    }

    #[test]
    fn the_crest_parabola_finds_a_peak_between_samples() {
        // y = 1 - (t - 1.3)^2 sampled at 0, 0.5, ..., 3: the peak is at
        // 1.3, not on a sample, and the parabola is exact.
        let s: Vec<(f64, f64)> = (0..7)
            .map(|i| {
                let t = 0.5 * i as f64;
                (t, 1.0 - (t - 1.3) * (t - 1.3))
            })
            .collect();
        let (h, t) = crest_peak(&s);
        assert!(
            (h - 1.0).abs() < 1e-12 && (t - 1.3).abs() < 1e-12,
            "{h} {t}"
        );
        // At the end of the series: the sample itself.
        assert_eq!(crest_peak(&[(0.0, 1.0), (1.0, 2.0)]), (2.0, 1.0));
    }

    #[test]
    fn metrics_parse_and_name_the_choices() {
        assert_eq!("wedge".parse::<Metric>(), Ok(Metric::Wedge));
        let e = "speed".parse::<Metric>().unwrap_err();
        assert!(e.contains("--metric") && e.contains(METRIC_NAMES), "{e}");
        assert!(Metric::Wedge.charted().iter().all(|c| !c.contains("paper")));
        assert_eq!(Metric::Wedge.charted().len(), 3);
    }

    fn case(text: &str) -> Case {
        Case::parse(text, Path::new("<test>")).unwrap()
    }

    const DAM: &str = "[simulation]\ndimension = 2\ndp = 0.02\nend_time = 0.1\ncourant = 0.2\noutput_interval = 0.05\n\
        [tank]\nmin = [0.0, 0.0]\nmax = [1.0, 1.0]\n[[fluid_blocks]]\nmin = [0.0, 0.0]\nmax = [0.2, 0.4]\n";

    #[test]
    fn a_dam_break_infers_front_and_refuses_the_others() {
        let c = case(DAM);
        assert_eq!(Metric::infer(&c), Ok(Metric::Front));
        for m in [Metric::Plate, Metric::Wedge, Metric::Crest] {
            let e = m.fits(&c).unwrap_err();
            assert!(e.starts_with(&format!("--metric {}", m.name())), "{e}");
        }
    }

    /// A plate run folder written by hand: the analytic deflection and the
    /// errors follow from the case's numbers.
    #[test]
    fn plate_errors_from_a_synthetic_run() {
        let text = format!(
            "{}[[bodies]]\nname = \"plate\"\nkind = \"beam\"\nmotion = \"fixed\"\nposition = [0.0, -0.05]\n\
             constraints = \"clamped-ends\"\noutput_nodes = {{ mid = 2 }}\nboundary = {{ thickness = 0.1 }}\n\
             [bodies.beam]\nlength = 1.0\nelements = 4\narea = 0.05\nsecond_moment = 1e-5\ndensity = 2000.0\nyoungs_modulus = 1e9\n",
            DAM.replace("max = [0.2, 0.4]", "max = [1.0, 0.4]")
        );
        let c = case(&text);
        assert_eq!(Metric::infer(&c), Ok(Metric::Plate));
        let w = -9.81 * (1000.0 * 0.4 + 2000.0 * 0.05) / (384.0 * 1e9 * 1e-5);
        let dir = tempfile::tempdir().unwrap();
        // Before the window (t < 0.07) a wrong value that must not count;
        // in it 1 % more than the analytic deflection, and 2 % less force.
        let mut nodes = String::from("t,body,node,ux,uy,rz\n");
        let mut bodies = String::from("t,body,x,y,theta,vx,vy,omega,fx,fy,m\n");
        for k in 0..=10 {
            let t = 0.01 * k as f64;
            let uy = if t < 0.07 { 5.0 * w } else { 1.01 * w };
            nodes.push_str(&format!("{t},plate,mid,0,{uy},0\n"));
            let fy = -0.98 * 1000.0 * 9.81 * 0.4;
            bodies.push_str(&format!("{t},plate,0,0,0,0,0,0,0,{fy},0\n"));
        }
        std::fs::write(dir.path().join("nodes.csv"), nodes).unwrap();
        std::fs::write(dir.path().join("bodies.csv"), bodies).unwrap();
        let p = plate(dir.path(), &c).unwrap();
        assert!((p.analytic - w).abs() < 1e-15, "{p:?}");
        assert_eq!(p.samples, 4);
        assert!((p.deflection_error - 0.01).abs() < 1e-9, "{p:?}");
        assert!((p.pressure_error - 0.02).abs() < 1e-9, "{p:?}");
        let e = Metric::Plate
            .measure(dir.path(), &c, Path::new("/nonexistent"))
            .unwrap();
        assert!(
            (e[0] - 1.0).abs() < 1e-7 && (e[1] - 2.0).abs() < 1e-7,
            "{e:?}"
        );
    }

    /// Table 1 and probes written by hand: the peak, the error and the
    /// paper's error at the run's dp (none at a dp Table 1 lacks).
    #[test]
    fn wedge_errors_from_a_synthetic_run() {
        let text = format!(
            "{}[[bodies]]\nname = \"w\"\nkind = \"rigid\"\nmotion = \"prescribed\"\nposition = [0.5, 0.6]\n\
             mass = 1.0\ninertia = [1.0]\nvelocity = [0.0, -1.0]\nboundary = {{ size = [0.2, 0.1] }}\n\
             pressure_probes = {{ A = [0.0, -0.05], C = [0.05, -0.05], D = [0.08, -0.05] }}\n",
            DAM.replace("max = [0.2, 0.4]", "max = [1.0, 0.4]")
        );
        let mut c = case(&text);
        assert_eq!(Metric::infer(&c), Ok(Metric::Wedge));
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(
            dir.path().join(TABLE1),
            "# t\npoint,reference_MPa,dp0.02_MPa,dp0.02_err_pct\nA,1.0,1.1,10\nC,2.0,2.2,10\nD,4.0,4.0,0.5\n",
        )
        .unwrap();
        // A: a 2 MPa spike at 0.1 ms (before WEDGE_A_FROM) and 1.2 MPa
        // held over 0.5-1.0 ms; C 1.5 MPa; D 5 MPa, but after 2.2 ms.
        let mut probes = String::from("t,A,C,D\n");
        for k in 0..=300 {
            let t = 1e-5 * k as f64;
            let a = if k == 10 {
                2e6
            } else if (50..=100).contains(&k) {
                1.2e6
            } else {
                0.0
            };
            let d = if k > 250 { 5e6 } else { 3e6 };
            probes.push_str(&format!("{t},{a},1.5e6,{d}\n"));
        }
        std::fs::write(dir.path().join("probes.csv"), probes).unwrap();
        let w = wedge(dir.path(), &c, dir.path()).unwrap();
        assert!((w[0].peak - 1.2e6).abs() < 1.0, "{w:?}");
        assert!((w[0].error - 0.2).abs() < 1e-9, "{w:?}");
        assert!((w[1].error + 0.25).abs() < 1e-9, "{w:?}");
        assert!((w[2].error + 0.25).abs() < 1e-9, "{w:?}");
        assert_eq!(w[2].paper_error, Some(0.5));
        c.simulation.dp = Some(0.03);
        let w = wedge(dir.path(), &c, dir.path()).unwrap();
        assert_eq!(w[0].paper_error, None);
    }
}
