//! Wave gauges: the free-surface elevation at stations, from the frames.
//!
//! Definition: at a station X (3D: (X, Y)), the elevation is the vertical
//! coordinate of the highest fluid particle whose horizontal position lies
//! within the window |x_i - X| < w (3D: also |y_i - Y| < w), w = dp by
//! default, plus dp / 2. A particle stands for a cell of side dp, so the
//! highest one's centre lies dp / 2 below the water surface: on the initial
//! lattice the elevation is exactly the fluid block's top. A window of
//! half-width dp always holds at least one particle column (two on the
//! lattice), so a station never falls between columns. The elevation is
//! absolute (the tank's vertical coordinate, as wave-gauge data measured
//! from the floor), `NaN` where the window holds no fluid (a dry station).
//! Spray or a droplet above the station counts as water: the highest
//! particle is taken as it is.

use crate::frame::Frame;
use crate::series::{self, PostError, Skipped};
use std::path::Path;

/// A station: x, and y in 3D; `name` is the CSV column.
#[derive(Clone, Debug, PartialEq)]
pub struct Station {
    pub name: String,
    pub x: f64,
    pub y: Option<f64>,
}

/// Elevation at `s` in frame `f` (see the module doc); `half_width` w,
/// `dp` the particle spacing.
pub fn elevation(f: &Frame, s: &Station, half_width: f64, dp: f64) -> f64 {
    let up = f.dim - 1;
    let mut top = f64::NEG_INFINITY;
    for i in 0..f.kind.len() {
        let p = &f.pos[i];
        if f.kind[i] != 0 || (p[0] - s.x).abs() >= half_width {
            continue;
        }
        if let Some(y) = s.y {
            if (p[1] - y).abs() >= half_width {
                continue;
            }
        }
        top = top.max(p[up]);
    }
    if top.is_finite() {
        top + 0.5 * dp
    } else {
        f64::NAN
    }
}

/// The still-water level of a frame: the mean over the x ranges of the
/// highest fluid particle per dp-wide column, plus dp/2 (the cell's top
/// face; on the initial lattice, the fluid block's top exactly).
pub fn still_level(f: &Frame, dp: f64, ranges: &[(f64, f64)]) -> f64 {
    let up = f.dim - 1;
    let mut tops = std::collections::BTreeMap::<i64, f64>::new();
    for i in 0..f.kind.len() {
        let x = f.pos[i][0];
        if f.kind[i] == 0 && ranges.iter().any(|(a, b)| x > *a && x < *b) {
            let e = tops.entry((x / dp).floor() as i64).or_insert(f64::MIN);
            *e = e.max(f.pos[i][up]);
        }
    }
    tops.values().sum::<f64>() / tops.len() as f64 + 0.5 * dp
}

/// Stations from `--x` (and `--y` in 3D, one per --x), named `x<X>`
/// (3D: `x<X>_y<Y>`) as typed.
pub fn stations(xs: &[String], ys: &[String], dim: usize) -> Result<Vec<Station>, PostError> {
    let num = |opt: &str, s: &str| {
        s.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| {
                PostError::Input(format!(
                    "{opt} `{s}`: not a number; expected a position in metres, e.g. {opt} 0.3"
                ))
            })
    };
    if xs.is_empty() {
        return Err(PostError::Input(
            "no station: give --x X (one per gauge; in 3D with a --y Y each)".into(),
        ));
    }
    if dim == 2 && !ys.is_empty() {
        return Err(PostError::Input(
            "--y: this run is 2D, a station is its --x alone".into(),
        ));
    }
    if dim == 3 && ys.len() != xs.len() {
        return Err(PostError::Input(format!(
            "this run is 3D: give one --y per --x ({} --x, {} --y), e.g. --x 0.3 --y 0.1",
            xs.len(),
            ys.len()
        )));
    }
    xs.iter()
        .enumerate()
        .map(|(k, x)| {
            let xv = num("--x", x)?;
            Ok(match ys.get(k) {
                Some(y) => Station {
                    name: format!("x{}_y{}", x.trim(), y.trim()),
                    x: xv,
                    y: Some(num("--y", y)?),
                },
                None => Station {
                    name: format!("x{}", x.trim()),
                    x: xv,
                    y: None,
                },
            })
        })
        .collect()
}

/// Writes `out` (`t`, then one elevation column per station, m) from the
/// whole frames of `run`; `half_width` defaults to dp.
pub fn extract(
    run: &Path,
    xs: &[String],
    ys: &[String],
    half_width: Option<f64>,
    out: &Path,
    quiet: bool,
) -> Result<(usize, Skipped), PostError> {
    series::check_run(run)?;
    let case = series::load_case(run)?;
    let dp = case.dp();
    if !case.has_fluid() {
        return Err(PostError::Input(format!(
            "{}: the case has no fluid: no free surface to gauge",
            run.join("case.toml").display()
        )));
    }
    let st = stations(xs, ys, case.simulation.dimension)?;
    let w = half_width.unwrap_or(dp);
    if w.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return Err(PostError::Input(format!(
            "--window {w}: give a positive half-width in metres (default dp = {dp})"
        )));
    }
    let mut rows = Vec::new();
    let skipped = series::particle_frames(run, quiet, |f| {
        let mut row = series::cell(f.time);
        for s in &st {
            row.push(',');
            row.push_str(&series::cell(elevation(&f, s, w, dp)));
        }
        rows.push(row);
        Ok(())
    })?;
    let header: Vec<&str> = std::iter::once("t")
        .chain(st.iter().map(|s| s.name.as_str()))
        .collect();
    series::write_csv(out, &header.join(","), &rows)?;
    Ok((rows.len(), skipped))
}
