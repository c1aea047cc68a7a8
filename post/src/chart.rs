//! Line charts (PNG or SVG by the output's extension) of CSV columns
//! against their first column, with reference data overlaid: the
//! presentation side of `post chart` and `post front`. Reading and
//! filtering the CSVs is `mps_fem::table`; this module turns columns into
//! series and draws them with plotters and the bundled DejaVu Sans.
//!
//! Values are plotted in SI: a column whose name carries a unit
//! (`pressure_1e7Pa`, `p (kPa)`) is multiplied to its SI unit, so a
//! reference in 1e7 Pa overlays a probe in Pa.

use mps_fem::table::{self, Column, Table};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::{Path, PathBuf};
use std::sync::Once;

/// DejaVu Sans (post/fonts/LICENSE): charts need no system font.
static FONT: &[u8] = include_bytes!("../fonts/DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        if plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_err() {
            unreachable!("the bundled font parses");
        }
    });
}

/// One line of a chart.
#[derive(Clone, Debug)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    /// Reference data: drawn with markers at its points.
    pub reference: bool,
    /// Unit of the values (for the default y label).
    pub unit: Option<String>,
    /// One text per point (`--labels`): the series is drawn as labelled
    /// markers, not a line. Empty: no labels.
    pub point_labels: Vec<String>,
}

/// Where the legend goes.
#[derive(Clone, Copy, Debug, PartialEq, clap::ValueEnum)]
pub enum Legend {
    UpperLeft,
    UpperRight,
    LowerLeft,
    LowerRight,
    None,
}

/// A chart to draw.
#[derive(Clone, Debug)]
pub struct Chart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// Horizontal lines (value, label): analytic constants.
    pub hlines: Vec<(f64, String)>,
    pub size: (u32, u32),
    pub legend: Legend,
}

/// `NAME[*FACTOR][=LABEL]`: a column, a factor its values are multiplied
/// by (a sign, a unit), and its legend label.
#[derive(Clone, Debug, PartialEq)]
pub struct ColumnSpec {
    pub name: String,
    pub factor: f64,
    pub label: Option<String>,
}

impl std::str::FromStr for ColumnSpec {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (rest, label) = match s.split_once('=') {
            Some((a, b)) => (a, Some(b.trim().to_owned())),
            None => (s, None),
        };
        let (name, factor) = match rest.rsplit_once('*') {
            Some((n, f)) => (
                n,
                f.trim().parse::<f64>().map_err(|_| {
                    format!("`{s}`: `{f}` after `*` is not a number (NAME*FACTOR, e.g. uy*-1)")
                })?,
            ),
            None => (rest, 1.0),
        };
        if name.trim().is_empty() {
            return Err(format!("`{s}`: no column name (NAME[*FACTOR][=LABEL])"));
        }
        Ok(ColumnSpec {
            name: name.trim().to_owned(),
            factor,
            label,
        })
    }
}

/// `--reference FILE[:[X,]Y[*FACTOR]][=LABEL]`.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceSpec {
    pub file: PathBuf,
    pub x: Option<String>,
    pub y: Option<ColumnSpec>,
    pub label: Option<String>,
}

impl std::str::FromStr for ReferenceSpec {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (s, label) = match s.split_once('=') {
            Some((a, b)) => (a, Some(b.trim().to_owned())),
            None => (s, None),
        };
        // A file name may hold `:`; only split when the whole is no file.
        let split = if Path::new(s).exists() {
            None
        } else {
            s.rsplit_once(':')
        };
        let Some((file, cols)) = split else {
            return Ok(ReferenceSpec {
                file: s.into(),
                x: None,
                y: None,
                label,
            });
        };
        let (x, y) = match cols.split_once(',') {
            Some((x, y)) => (Some(x.trim().to_owned()), y),
            None => (None, cols),
        };
        Ok(ReferenceSpec {
            file: file.into(),
            x,
            y: Some(y.parse()?),
            label,
        })
    }
}

/// `COLUMN=VALUE`: keep the rows of a long-format CSV (`body=platform`,
/// `node=tip`).
#[derive(Clone, Debug, PartialEq)]
pub struct Where {
    pub column: String,
    pub value: String,
}

impl std::str::FromStr for Where {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.split_once('=') {
            Some((c, v)) if !c.trim().is_empty() => Ok(Where {
                column: c.trim().into(),
                value: v.trim().into(),
            }),
            _ => Err(format!("`{s}`: give COLUMN=VALUE, e.g. node=tip")),
        }
    }
}

/// `X,Y[=LABEL]`: a single reference point (a published peak).
#[derive(Clone, Debug, PartialEq)]
pub struct Mark {
    pub x: f64,
    pub y: f64,
    pub label: String,
}

impl std::str::FromStr for Mark {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (xy, label) = s.split_once('=').unwrap_or((s, ""));
        let bad = || format!("`{s}`: give X,Y[=LABEL], e.g. 0.013,248e3=paper peak");
        let (x, y) = xy.split_once(',').ok_or_else(bad)?;
        Ok(Mark {
            x: x.trim().parse().map_err(|_| bad())?,
            y: y.trim().parse().map_err(|_| bad())?,
            label: if label.is_empty() {
                format!("({}, {})", x.trim(), y.trim())
            } else {
                label.trim().into()
            },
        })
    }
}

/// `VALUE[=LABEL]`: a horizontal line (an analytic value).
pub fn parse_hline(s: &str) -> Result<(f64, String), String> {
    let (v, label) = s.split_once('=').unwrap_or((s, ""));
    let v: f64 = v
        .trim()
        .parse()
        .map_err(|_| format!("`{s}`: give VALUE[=LABEL], e.g. 2943=rho g h"))?;
    let label = if label.is_empty() {
        format!("{v}")
    } else {
        label.trim().into()
    };
    Ok((v, label))
}

/// `WxH` in pixels.
pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let bad = || format!("`{s}`: give WIDTHxHEIGHT in pixels, e.g. 1000x600");
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let (w, h): (u32, u32) = (
        w.trim().parse().map_err(|_| bad())?,
        h.trim().parse().map_err(|_| bad())?,
    );
    if !(200..=10000).contains(&w) || !(150..=10000).contains(&h) {
        return Err(format!("`{s}`: from 200x150 to 10000x10000 pixels"));
    }
    Ok((w, h))
}

/// A column's values in SI, with its unit (named in the column or known
/// from the run-folder contract).
fn si_values(t: &Table, name: &str) -> Result<(Vec<f64>, Option<String>), String> {
    let v = t.numbers(name)?;
    let file = t.path.to_string_lossy();
    match table::unit(&file, name) {
        Some(u) => Ok((v.iter().map(|x| x * u.factor).collect(), Some(u.unit))),
        None => Ok((v.to_vec(), None)),
    }
}

/// A column's label for an axis: `t (s)`, `pressure (Pa)`, `Z`.
pub fn axis_label(file: &str, name: &str) -> String {
    match table::unit(file, name) {
        Some(u) if u.unit != "-" => format!("{} ({})", u.quantity, u.unit),
        Some(u) => u.quantity,
        None => name.into(),
    }
}

/// What `post chart` was asked for, read into series.
pub struct Request<'a> {
    pub csvs: &'a [PathBuf],
    pub x: Option<&'a str>,
    pub columns: &'a [ColumnSpec],
    pub wheres: &'a [Where],
    pub references: &'a [ReferenceSpec],
    pub marks: &'a [Mark],
    /// A column whose value labels each point (a scatter of runs).
    pub labels: Option<&'a str>,
}

/// The series of a request and the default axis labels (x, y).
pub fn series(req: &Request) -> Result<(Vec<Series>, String, String), String> {
    let mut out = Vec::new();
    let mut x_label = String::new();
    let mut x_name = String::new();
    let mut y_names = Vec::new();
    let several = req.csvs.len() > 1;
    let mut used = vec![false; req.wheres.len()];
    for csv in req.csvs {
        let mut t = Table::read(csv)?;
        for (w, used) in req.wheres.iter().zip(used.iter_mut()) {
            // A filter applies to the files that have its column.
            if t.index(&w.column).is_some() {
                t = t.filter(&w.column, &w.value)?;
                *used = true;
            } else if req.csvs.len() == 1 {
                return Err(format!(
                    "{}: no column `{}` for --where; columns: {}",
                    csv.display(),
                    w.column,
                    t.names.join(", ")
                ));
            }
        }
        if t.is_empty() {
            return Err(format!("{}: no data rows", csv.display()));
        }
        let file = csv.to_string_lossy().into_owned();
        let x = req.x.unwrap_or(&t.names[0]).to_owned();
        let (xs, _) = si_values(&t, &x)?;
        if x_label.is_empty() {
            x_label = axis_label(&file, &x);
            x_name = x.clone();
        }
        let texts = t.text_columns();
        let columns: Vec<ColumnSpec> = if req.columns.is_empty() {
            t.names
                .iter()
                .zip(&t.columns)
                .filter(|(n, c)| **n != x && matches!(c, Column::Numbers(_)))
                .map(|(n, _)| ColumnSpec {
                    name: n.clone(),
                    factor: 1.0,
                    label: None,
                })
                .collect()
        } else {
            req.columns.to_vec()
        };
        if columns.is_empty() {
            return Err(format!(
                "{}: no numeric column besides `{x}` to chart",
                csv.display()
            ));
        }
        // Long format: one line per value of each text column left
        // (with --labels the rows are points of one series each column).
        let split: Vec<usize> = texts
            .iter()
            .cloned()
            .filter(|&j| req.labels.is_none() && t.distinct(j).len() > 1)
            .collect();
        let texts_of = |name: &str| -> Result<Vec<String>, String> {
            match t.index(name).map(|j| &t.columns[j]) {
                Some(Column::Text(v)) => Ok(v.clone()),
                Some(Column::Numbers(v)) => Ok(v.iter().map(|x| x.to_string()).collect()),
                None => Err(format!(
                    "{}: no column `{name}` for --labels; columns: {}",
                    csv.display(),
                    t.names.join(", ")
                )),
            }
        };
        let point_text = req.labels.map(texts_of).transpose()?;
        let groups = groups(&t, &split);
        for c in &columns {
            let (ys, unit) = si_values(&t, &c.name)?;
            y_names.push((file.clone(), c.name.clone(), c.label.clone()));
            for (key, rows) in &groups {
                let mut label = c.label.clone().unwrap_or_else(|| {
                    if c.factor == 1.0 {
                        c.name.clone()
                    } else {
                        format!("{} * {}", c.name, c.factor)
                    }
                });
                if !key.is_empty() {
                    label = format!("{label} ({key})");
                }
                if several {
                    label = format!("{}: {label}", short(csv));
                }
                let kept: Vec<usize> = rows
                    .iter()
                    .cloned()
                    .filter(|&i| xs[i].is_finite() && (c.factor * ys[i]).is_finite())
                    .collect();
                out.push(Series {
                    label,
                    points: kept.iter().map(|&i| (xs[i], c.factor * ys[i])).collect(),
                    reference: false,
                    unit: unit.clone(),
                    point_labels: point_text
                        .as_ref()
                        .map_or(Vec::new(), |v| kept.iter().map(|&i| v[i].clone()).collect()),
                });
            }
        }
    }
    if let Some(k) = used.iter().position(|u| !u) {
        return Err(format!(
            "--where {}={}: no CSV has a column `{}`",
            req.wheres[k].column, req.wheres[k].value, req.wheres[k].column
        ));
    }
    for r in req.references {
        out.push(reference_series(r, &x_name, &y_names)?);
    }
    for m in req.marks {
        out.push(Series {
            label: m.label.clone(),
            points: vec![(m.x, m.y)],
            reference: true,
            unit: None,
            point_labels: Vec::new(),
        });
    }
    let y_label = if let [(file, name, label)] = y_names.as_slice() {
        // One column: its label (`tip dx`) or name, with its unit.
        match (label, table::unit(file, name)) {
            (Some(l), Some(u)) if u.unit != "-" => format!("{l} ({})", u.unit),
            (Some(l), _) => l.clone(),
            _ => axis_label(file, name),
        }
    } else {
        let units: Vec<&str> = out
            .iter()
            .filter(|s| !s.reference)
            .filter_map(|s| s.unit.as_deref())
            .collect();
        let quantity = if y_names.iter().all(|(f, _, _)| f.ends_with("probes.csv")) {
            "pressure"
        } else {
            "value"
        };
        match units.first() {
            Some(u) if units.iter().all(|v| v == u) && *u != "-" => format!("{quantity} ({u})"),
            _ => quantity.into(),
        }
    };
    Ok((out, x_label, y_label))
}

/// The file name without folders, for labels.
fn short(p: &Path) -> String {
    let parent = p
        .parent()
        .and_then(|d| d.file_name())
        .map(|d| format!("{}/", d.to_string_lossy()))
        .unwrap_or_default();
    format!(
        "{parent}{}",
        p.file_name().unwrap_or_default().to_string_lossy()
    )
}

/// Rows grouped by the values of the text columns `split` (one group of
/// all rows if none), keyed `a, b`, in order of first appearance.
fn groups(t: &Table, split: &[usize]) -> Vec<(String, Vec<usize>)> {
    let mut out: Vec<(String, Vec<usize>)> = Vec::new();
    for i in 0..t.len() {
        let key = split
            .iter()
            .map(|&j| match &t.columns[j] {
                Column::Text(v) => v[i].clone(),
                Column::Numbers(v) => v[i].to_string(),
            })
            .collect::<Vec<_>>()
            .join(", ");
        match out.iter_mut().find(|g| g.0 == key) {
            Some(g) => g.1.push(i),
            None => out.push((key, vec![i])),
        }
    }
    out
}

/// A reference file's series: x the column named as the data's x if it
/// has one (`T`), else its first column; y as given, else the column
/// named as the one charted column, else its first numeric column after x.
fn reference_series(
    r: &ReferenceSpec,
    data_x: &str,
    data_y: &[(String, String, Option<String>)],
) -> Result<Series, String> {
    let t = Table::read(&r.file)?;
    let numeric: Vec<&String> = t
        .names
        .iter()
        .zip(&t.columns)
        .filter(|(_, c)| matches!(c, Column::Numbers(_)))
        .map(|(n, _)| n)
        .collect();
    let x = match &r.x {
        Some(x) => x.clone(),
        None if t.index(data_x).is_some() => data_x.to_owned(),
        None => numeric
            .first()
            .map(|s| s.to_string())
            .ok_or_else(|| format!("{}: no numeric column", r.file.display()))?,
    };
    let y = match &r.y {
        Some(y) => y.clone(),
        None => {
            let name = match data_y {
                [(_, n, _)] if t.index(n).is_some() && *n != x => n.clone(),
                _ => numeric
                    .iter()
                    .find(|n| ***n != x)
                    .map(|s| s.to_string())
                    .ok_or_else(|| {
                        format!(
                            "{}: no numeric column besides `{x}`; name one as FILE:COLUMN",
                            r.file.display()
                        )
                    })?,
            };
            ColumnSpec {
                name,
                factor: 1.0,
                label: None,
            }
        }
    };
    let (xs, _) = si_values(&t, &x)?;
    let (ys, unit) = si_values(&t, &y.name)?;
    let stem = r
        .file
        .file_stem()
        .unwrap_or_default()
        .to_string_lossy()
        .into_owned();
    let points: Vec<(f64, f64)> = xs
        .iter()
        .zip(&ys)
        .map(|(a, b)| (*a, y.factor * b))
        .filter(|p| p.0.is_finite() && p.1.is_finite())
        .collect();
    if points.is_empty() {
        return Err(format!("{}: no data rows", r.file.display()));
    }
    // File order: a digitized curve may step back in x (a steep rise).
    Ok(Series {
        label: r.label.clone().or(y.label).unwrap_or(stem),
        points,
        reference: true,
        unit,
        point_labels: Vec::new(),
    })
}

/// Data line colours (the first, 31 119 180, is what tests/charts.rs
/// looks for in a PNG), then reference colours (markers).
const DATA: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];
const REFERENCE: [RGBColor; 4] = [
    RGBColor(0, 0, 0),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(110, 110, 20),
];

/// A closed interval (lo, hi).
type Range = (f64, f64);

/// Axis ranges, padded by 5 %: x over the data series (over everything
/// when there are none: references alone), so that a longer reference does
/// not squeeze the run; y over every point within that x range, and the
/// horizontal lines.
fn ranges(c: &Chart) -> Result<(Range, Range), String> {
    let span = |data_only: bool| {
        c.series
            .iter()
            .filter(|s| !data_only || !s.reference)
            .flat_map(|s| s.points.iter())
            .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)))
    };
    let (mut x0, mut x1) = span(true);
    if x0 > x1 {
        (x0, x1) = span(false);
    }
    if x0 > x1 {
        return Err("nothing to chart: every series is empty".into());
    }
    let (mut y0, mut y1) = c
        .series
        .iter()
        .flat_map(|s| s.points.iter())
        .filter(|p| p.0 >= x0 && p.0 <= x1)
        .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.1), b.max(p.1)));
    for (v, _) in &c.hlines {
        y0 = y0.min(*v);
        y1 = y1.max(*v);
    }
    if y0 > y1 {
        (y0, y1) = (0.0, 1.0);
    }
    let pad = |a: f64, b: f64| {
        let d = if b > a {
            0.05 * (b - a)
        } else {
            0.05 * a.abs().max(1e-12)
        };
        (a - d, b + d)
    };
    let (xr, mut yr) = (pad(x0, x1), pad(y0, y1));
    if c.series.iter().any(|s| !s.point_labels.is_empty()) {
        // Labelled points: room above them for the legend.
        yr.1 += 0.4 * (yr.1 - yr.0);
    }
    Ok((xr, yr))
}

/// A tick label: plain decimals from 1e-3 to 1e5, else `2.5e7`.
fn tick(v: f64) -> String {
    let trim = |s: String| {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_owned()
        } else {
            s
        }
    };
    let a = v.abs();
    if a < 1e-12 {
        "0".into()
    } else if !(1e-3..1e5).contains(&a) {
        let s = format!("{v:.3e}");
        let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
        format!("{}e{e}", trim(m.to_owned()))
    } else {
        trim(format!("{v:.6}"))
    }
}

/// The part of a polyline within x0 <= x <= x1, cut where it crosses
/// them (plotters would clamp points outside the axes onto its edges).
fn clip(points: &[(f64, f64)], x0: f64, x1: f64) -> Vec<(f64, f64)> {
    let at =
        |a: (f64, f64), b: (f64, f64), x: f64| (x, a.1 + (b.1 - a.1) * (x - a.0) / (b.0 - a.0));
    let inside = |p: (f64, f64)| p.0 >= x0 && p.0 <= x1;
    let mut out = Vec::new();
    for (k, &p) in points.iter().enumerate() {
        if k > 0 {
            let q = points[k - 1];
            // The crossings of x0 and x1, in the segment's direction.
            let mut cuts: Vec<f64> = [x0, x1]
                .into_iter()
                .filter(|&x| (q.0 < x && p.0 > x) || (q.0 > x && p.0 < x))
                .collect();
            if p.0 < q.0 {
                cuts.reverse();
            }
            out.extend(cuts.into_iter().map(|x| at(q, p, x)));
        }
        if inside(p) {
            out.push(p);
        }
    }
    out
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, c: &Chart) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| format!("drawing the chart: {e}");
    let ((x0, x1), (y0, y1)) = ranges(c)?;
    root.fill(&WHITE).map_err(e)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(&c.title, (FAMILY, 22))
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(84)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(&c.x_label)
        .y_desc(&c.y_label)
        .label_style((FAMILY, 14))
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .axis_desc_style((FAMILY, 16))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(e)?;
    let (mut kd, mut kr) = (0, 0);
    // Only the first labelled series carries the texts: the points of one
    // row share x, their labels would stack.
    let mut labelled = false;
    for s in &c.series {
        if !s.reference && !s.point_labels.is_empty() {
            let col = DATA[kd % DATA.len()];
            kd += 1;
            let show = !labelled;
            labelled = true;
            let font = (FAMILY, 13).into_font().color(&RGBColor(40, 40, 40));
            let mid = 0.5 * (x0 + x1);
            chart
                .draw_series(s.points.iter().zip(&s.point_labels).map(|(p, l)| {
                    // Right of the point in the left half, left of it in
                    // the right half: inside the axes.
                    let (pos, dx) = if p.0 <= mid {
                        (Pos::new(HPos::Left, VPos::Bottom), 7)
                    } else {
                        (Pos::new(HPos::Right, VPos::Bottom), -7)
                    };
                    EmptyElement::at(*p)
                        + Circle::new((0, 0), 5, col.filled())
                        + Text::new(
                            if show { l.clone() } else { String::new() },
                            (dx, -4),
                            font.clone().pos(pos),
                        )
                }))
                .map_err(e)?
                .label(&s.label)
                .legend(move |(x, y)| Circle::new((x + 10, y), 5, col.filled()));
        } else if s.reference {
            let col = REFERENCE[kr % REFERENCE.len()];
            let shape = kr % 3;
            kr += 1;
            if s.points.len() > 1 {
                chart
                    .draw_series(LineSeries::new(clip(&s.points, x0, x1), col.mix(0.45)))
                    .map_err(e)?;
            }
            let st = col.stroke_width(1);
            let pts = s.points.iter().cloned().filter(|p| p.0 >= x0 && p.0 <= x1);
            let ann = match shape {
                0 => chart
                    .draw_series(pts.map(|p| Circle::new(p, 4, st)))
                    .map_err(e)?
                    .legend(move |(x, y)| Circle::new((x + 10, y), 4, st)),
                1 => chart
                    .draw_series(pts.map(|p| TriangleMarker::new(p, 5, st)))
                    .map_err(e)?
                    .legend(move |(x, y)| TriangleMarker::new((x + 10, y), 5, st)),
                _ => chart
                    .draw_series(pts.map(|p| Cross::new(p, 4, st)))
                    .map_err(e)?
                    .legend(move |(x, y)| Cross::new((x + 10, y), 4, st)),
            };
            ann.label(&s.label);
        } else {
            let col = DATA[kd % DATA.len()];
            kd += 1;
            chart
                .draw_series(LineSeries::new(s.points.clone(), col.stroke_width(2)))
                .map_err(e)?
                .label(&s.label)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2))
                });
        }
    }
    for (k, (v, label)) in c.hlines.iter().enumerate() {
        let col = REFERENCE[k % REFERENCE.len()];
        let style = ShapeStyle {
            color: col.mix(0.8),
            filled: false,
            stroke_width: 1,
        };
        chart
            .draw_series(DashedLineSeries::new(vec![(x0, *v), (x1, *v)], 6, 4, style))
            .map_err(e)?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
    }
    let pos = match c.legend {
        Legend::None => None,
        Legend::UpperLeft => Some(SeriesLabelPosition::UpperLeft),
        Legend::UpperRight => Some(SeriesLabelPosition::UpperRight),
        Legend::LowerLeft => Some(SeriesLabelPosition::LowerLeft),
        Legend::LowerRight => Some(SeriesLabelPosition::LowerRight),
    };
    if let Some(pos) = pos {
        chart
            .configure_series_labels()
            .position(pos)
            .label_font((FAMILY, 14))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .draw()
            .map_err(e)?;
    }
    root.present().map_err(e)
}

/// Draws `c` into `out`: SVG for `.svg`, PNG for `.png` (written whole, by
/// rename, so a viewer never sees half a file).
pub fn render(c: &Chart, out: &Path) -> Result<(), String> {
    register_font();
    let ext = out
        .extension()
        .map(|e| e.to_string_lossy().to_lowercase())
        .unwrap_or_default();
    let bytes = match ext.as_str() {
        "svg" => {
            let mut s = String::new();
            draw(
                SVGBackend::with_string(&mut s, c.size).into_drawing_area(),
                c,
            )?;
            s.into_bytes()
        }
        "png" => {
            let (w, h) = c.size;
            let mut rgb = vec![255u8; 3 * w as usize * h as usize];
            draw(
                BitMapBackend::with_buffer(&mut rgb, c.size).into_drawing_area(),
                c,
            )?;
            let mut png_bytes = Vec::new();
            let mut enc = png::Encoder::new(&mut png_bytes, w, h);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            let mut wr = enc
                .write_header()
                .map_err(|e| format!("encoding the PNG: {e}"))?;
            wr.write_image_data(&rgb)
                .map_err(|e| format!("encoding the PNG: {e}"))?;
            wr.finish().map_err(|e| format!("encoding the PNG: {e}"))?;
            png_bytes
        }
        _ => {
            return Err(format!(
                "{}: the output must end in .png or .svg",
                out.display()
            ))
        }
    };
    mps_fem::frame::write_atomic(out, &bytes)
        .map_err(|e| format!("{}: cannot write: {e}", out.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_read_well() {
        assert_eq!(tick(2.5e7), "2.5e7");
        assert_eq!(tick(0.0015000000001), "0.0015");
        assert_eq!(tick(-4e-5), "-4e-5");
        assert_eq!(tick(0.0), "0");
        assert_eq!(tick(300.0), "300");
    }

    #[test]
    fn clip_cuts_at_the_axes() {
        let c = clip(&[(0.0, 0.0), (2.0, 2.0), (4.0, 4.0)], 1.0, 3.0);
        assert_eq!(c, [(1.0, 1.0), (2.0, 2.0), (3.0, 3.0)]);
        let c = clip(&[(4.0, 4.0), (0.0, 0.0)], 1.0, 3.0);
        assert_eq!(c, [(3.0, 3.0), (1.0, 1.0)]);
    }

    #[test]
    fn specs_parse() {
        let c: ColumnSpec = "uy*-1=tip dx".parse().unwrap();
        assert_eq!((c.name.as_str(), c.factor), ("uy", -1.0));
        assert_eq!(c.label.as_deref(), Some("tip dx"));
        assert!("uy*x".parse::<ColumnSpec>().is_err());
        let r: ReferenceSpec = "no/such.csv:T,Z=Martin & Moyce, a = 2.25 in"
            .parse()
            .unwrap();
        assert_eq!(r.x.as_deref(), Some("T"));
        assert_eq!(r.y.unwrap().name, "Z");
        assert_eq!(r.label.as_deref(), Some("Martin & Moyce, a = 2.25 in"));
        let r: ReferenceSpec = "no/such.csv=exp".parse().unwrap();
        assert_eq!(r.file, Path::new("no/such.csv"));
        assert_eq!((r.x, r.y), (None, None));
        let w: Where = "node=tip".parse().unwrap();
        assert_eq!((w.column.as_str(), w.value.as_str()), ("node", "tip"));
        assert!("tip".parse::<Where>().is_err());
        assert_eq!(parse_size("800x500").unwrap(), (800, 500));
        assert!(parse_size("80x50").is_err());
        assert_eq!(parse_hline("2943=rho g h").unwrap().0, 2943.0);
        let m: Mark = "0.013,248e3=paper".parse().unwrap();
        assert_eq!((m.x, m.y), (0.013, 248e3));
    }
}
