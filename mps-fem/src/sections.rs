//! Beam section properties from particles (Section 4.2.1, Eqs. 25-27): a
//! body's particles are cut into slices along its length, and each slice
//! gives a beam node's area A_m = sum A_i (Eq. 25), mass per length
//! rho_s A_m (Eq. 26) and second moment I_m = sum y_i^2 A_i about the
//! slice's own neutral axis (Eq. 27).
//!
//! Particles sit on lattice planes normal to the axis; a slice holding k
//! particles on n planes has A_m = k dp^2 / n: Eq. 25 with A_i = dp^2,
//! averaged over the slice's planes (each plane goes whole to the node
//! nearest to it, so slices of any width see whole planes).
//! Eq. 27 gets each cell's own second moment dp^4 / 12 added, so a
//! lattice-filled rectangle b x h gives b h^3 / 12 exactly (Eq. 27 alone
//! gives b h^3 / 12 (1 - (dp/h)^2)).
//!
//! Nodes sit at equal spacing from one end of the body to the other; node
//! i's slice is the planes nearest to it (half a slice at each end), so
//! the slices tile the body and the total mass, rho_s sum_m A_m n_m dp =
//! rho_s k dp^3, is exact.

use crate::beam::BeamSection;
use crate::particle_set::{kind, ParticleSet};

/// How the structure's density is set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Density {
    /// kg/m^3.
    Given(f64),
    /// Solved so that the body floats at this draft (m above its keel) in
    /// water of this density.
    Draft { draft: f64, water_density: f64 },
    /// Floats at this draft with each slice as heavy as the water it
    /// displaces there: mass per length = rho_w V_m / l_m instead of
    /// Eq. 26's rho_s A_m (a model ballasted to its buoyancy, so still
    /// water does not bend it). The same total mass as `Draft`.
    Balanced { draft: f64, water_density: f64 },
}

#[derive(Clone, Debug, PartialEq)]
pub struct SectionOptions {
    /// Beam nodes (>= 2).
    pub nodes: usize,
    /// The body's long axis: 0 x, 1 y (the vertical is z).
    pub axis: usize,
    /// Only this body's particles (default: every body).
    pub body: Option<u32>,
    /// The particle kinds that make the structure (wall, dummy, interior).
    pub kinds: Vec<u8>,
    pub density: Density,
}

/// Totals of a body (Eq. 26 and the displacement).
#[derive(Clone, Debug, PartialEq)]
pub struct Totals {
    pub length: f64,
    /// Structure volume: particles x dp^3 (m^3).
    pub volume: f64,
    pub density: f64,
    /// rho_s integral A dl (kg).
    pub mass: f64,
    /// Lowest point of the body (m): particle cells' bottom.
    pub keel: f64,
    /// Displaced volume at the draft (m^3), when the particle set holds the
    /// body's interior; and its mass in water.
    pub displacement: Option<(f64, f64, f64)>,
    pub particles: usize,
}

/// The volume below the plane z = level of a set of lattice cells (each
/// particle a cube of side dp centred on it).
fn volume_below(z: impl Iterator<Item = f64>, level: f64, dp: f64) -> f64 {
    let d3 = dp * dp * dp;
    z.map(|zi| ((level - (zi - 0.5 * dp)) / dp).clamp(0.0, 1.0) * d3)
        .sum()
}

/// The sections and totals of a body's particles.
pub fn beam_sections(
    set: &ParticleSet,
    opts: &SectionOptions,
) -> Result<(Vec<BeamSection>, Totals), String> {
    let dp = set.dp;
    if opts.nodes < 2 {
        return Err(format!(
            "--nodes {}: a beam needs at least 2 nodes",
            opts.nodes
        ));
    }
    if opts.axis > 1 {
        return Err("--axis must be x or y: z is the vertical".into());
    }
    let of_body = |i: usize| opts.body.is_none_or(|b| set.body[i] == b);
    let pick: Vec<usize> = (0..set.len())
        .filter(|&i| of_body(i) && opts.kinds.contains(&set.kind[i]))
        .collect();
    if pick.is_empty() {
        let bodies: std::collections::BTreeSet<u32> = set.body.iter().copied().collect();
        return Err(format!(
            "no particles of the chosen kinds ({}){}: the set holds bodies {bodies:?} and kinds {:?} (fluid, wall, dummy, interior)",
            opts.kinds
                .iter()
                .map(|&k| kind::NAMES.get(k as usize).copied().unwrap_or("?"))
                .collect::<Vec<_>>()
                .join(", "),
            opts.body.map(|b| format!(" in body {b}")).unwrap_or_default(),
            set.count_by_kind()
        ));
    }
    let ax = opts.axis;
    let lat = 1 - ax;
    let x = |i: usize| set.pos[i][ax];
    let lo = pick.iter().map(|&i| x(i)).fold(f64::INFINITY, f64::min) - 0.5 * dp;
    let hi = pick.iter().map(|&i| x(i)).fold(f64::NEG_INFINITY, f64::max) + 0.5 * dp;
    let length = hi - lo;
    let w = length / (opts.nodes - 1) as f64;
    if w < dp {
        return Err(format!(
            "--nodes {}: slices of {w:.4} m are thinner than dp = {dp} m; use at most {} nodes",
            opts.nodes,
            (length / dp).floor() as usize + 1
        ));
    }
    // Particles sit on lattice planes normal to the axis (wall particles
    // may be moved off them by body fitting; the others are not): each
    // particle's plane, and each plane's slice, the nearest node.
    let reference = pick
        .iter()
        .copied()
        .find(|&i| set.kind[i] != kind::WALL)
        .unwrap_or(pick[0]);
    let x_ref = x(reference);
    let plane = |i: usize| ((x(i) - x_ref) / dp).round() as i64;
    let slice_of = |i: usize| {
        let xp = x_ref + plane(i) as f64 * dp;
        (((xp - lo) / w).round().max(0.0) as usize).min(opts.nodes - 1)
    };
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); opts.nodes];
    let mut planes: Vec<std::collections::BTreeSet<i64>> = vec![Default::default(); opts.nodes];
    for &i in &pick {
        let k = slice_of(i);
        members[k].push(i);
        planes[k].insert(plane(i));
    }
    let volume = pick.len() as f64 * dp * dp * dp;
    let keel = pick
        .iter()
        .map(|&i| set.pos[i][2])
        .fold(f64::INFINITY, f64::min)
        - 0.5 * dp;
    // Displacement: every particle of the body (the interior included)
    // below the waterline, in all and per slice.
    let hull: Vec<usize> = (0..set.len())
        .filter(|&i| of_body(i) && set.kind[i] != kind::FLUID)
        .collect();
    let has_interior = hull.iter().any(|&i| set.kind[i] == kind::INTERIOR);
    let displacement = |draft: f64| -> Option<f64> {
        has_interior.then(|| volume_below(hull.iter().map(|&i| set.pos[i][2]), keel + draft, dp))
    };
    let (density, disp, balanced) = match opts.density {
        Density::Given(rho) => {
            if !(rho.is_finite() && rho > 0.0) {
                return Err(format!(
                    "--density {rho}: must be a positive number of kg/m^3"
                ));
            }
            (rho, None, None)
        }
        Density::Draft {
            draft,
            water_density,
        }
        | Density::Balanced {
            draft,
            water_density,
        } => {
            if !(water_density.is_finite() && water_density > 0.0) {
                return Err(format!(
                    "--water-density {water_density}: must be a positive number of kg/m^3"
                ));
            }
            let top = pick
                .iter()
                .map(|&i| set.pos[i][2])
                .fold(f64::NEG_INFINITY, f64::max)
                + 0.5 * dp;
            if !(draft.is_finite() && draft > 0.0 && keel + draft <= top) {
                return Err(format!(
                    "--draft {draft}: must lie between 0 and the body's depth {:.4} m (from its keel at z = {keel:.4} m)",
                    top - keel
                ));
            }
            let Some(v) = displacement(draft) else {
                return Err(
                    "--draft needs the body's interior to measure the displacement: make the particles with `mps-gen --fill`, or give --density"
                        .into(),
                );
            };
            let rho = water_density * v / volume;
            // Balanced: each slice's displaced volume (the slices' sum is v).
            let balanced = matches!(opts.density, Density::Balanced { .. }).then(|| {
                let mut per = vec![0.0; opts.nodes];
                for &i in &hull {
                    per[slice_of(i)] +=
                        volume_below(std::iter::once(set.pos[i][2]), keel + draft, dp);
                }
                per.iter()
                    .map(|vk| water_density * vk)
                    .collect::<Vec<f64>>()
            });
            (rho, Some((draft, v, water_density * v)), balanced)
        }
    };
    let mut sections = Vec::with_capacity(opts.nodes);
    for (k, m) in members.iter().enumerate() {
        let xk = lo + k as f64 * w;
        if m.is_empty() {
            return Err(format!(
                "the slice around x = {xk:.4} m holds no particles: the body has a gap there; use fewer --nodes"
            ));
        }
        // Eq. 25 per particle plane, averaged over the slice's planes.
        let cell = dp * dp / planes[k].len() as f64;
        let area = m.len() as f64 * cell;
        let zc = m.iter().map(|&i| set.pos[i][2]).sum::<f64>() / m.len() as f64;
        let yc = m.iter().map(|&i| set.pos[i][lat]).sum::<f64>() / m.len() as f64;
        let own = dp * dp / 12.0;
        let iz: f64 = m
            .iter()
            .map(|&i| (set.pos[i][2] - zc).powi(2) + own)
            .sum::<f64>()
            * cell;
        let iy: f64 = m
            .iter()
            .map(|&i| (set.pos[i][lat] - yc).powi(2) + own)
            .sum::<f64>()
            * cell;
        // Eq. 26, or the slice's displaced water over its length.
        let mass_per_length = match &balanced {
            Some(m) => m[k] / (planes[k].len() as f64 * dp),
            None => density * area,
        };
        let mut s = BeamSection::new(xk, area, mass_per_length, iz, zc);
        s.second_moment_lateral = Some(iy);
        sections.push(s);
    }
    let totals = Totals {
        length,
        volume,
        density,
        mass: density * volume,
        keel,
        displacement: disp,
        particles: pick.len(),
    };
    Ok((sections, totals))
}

/// The beam table (DESIGN.md Section 1) with a header of what made it.
pub fn table_csv(
    sections: &[BeamSection],
    t: &Totals,
    dp: f64,
    source: &str,
    opts: &SectionOptions,
) -> String {
    let mut s = String::new();
    s.push_str("# beam table v1, written by beam-props (Eqs. 25-27)\n");
    s.push_str(&format!(
        "# source = {source}, dp = {dp}, body = {}, nodes = {}, particles = {}\n",
        opts.body.map_or("all".into(), |b| b.to_string()),
        opts.nodes,
        t.particles
    ));
    s.push_str(&format!(
        "# density = {:.6} kg/m^3, length = {:.6} m, volume = {:.6e} m^3, total mass = {:.6} kg\n",
        t.density, t.length, t.volume, t.mass
    ));
    if let Some((d, v, m)) = t.displacement {
        s.push_str(&format!(
            "# draft = {d} m, displacement = {v:.6e} m^3 ({m:.6} kg of water), mass / displacement = {:.6}\n",
            t.mass / m
        ));
    }
    if matches!(opts.density, Density::Balanced { .. }) {
        s.push_str("# mass per length = balanced: each slice the water it displaces at the draft (not density x area)\n");
    }
    s.push_str("x,area,mass_per_length,second_moment,centroid_z,second_moment_lateral\n");
    for r in sections {
        s.push_str(&format!(
            "{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e}\n",
            r.x,
            r.area,
            r.mass_per_length,
            r.second_moment,
            r.centroid_z,
            r.second_moment_lateral.unwrap_or(r.second_moment)
        ));
    }
    s
}

/// A lattice-filled box: length l along x from 0, breadth b along y
/// centred on 0, height h along z from 0; the outer cells wall, the rest
/// interior (a known body for tests and examples).
pub fn lattice_box(l: f64, b: f64, h: f64, dp: f64) -> ParticleSet {
    let mut s = ParticleSet::new(dp);
    let n = |a: f64| (a / dp).round() as usize;
    for i in 0..n(l) {
        for j in 0..n(b) {
            for k in 0..n(h) {
                let p = [
                    (i as f64 + 0.5) * dp,
                    (j as f64 + 0.5) * dp - b / 2.0,
                    (k as f64 + 0.5) * dp,
                ];
                let shell = j == 0 || k == 0 || j + 1 == n(b) || k + 1 == n(h);
                s.push(
                    p,
                    if shell { kind::WALL } else { kind::INTERIOR },
                    [0.0; 3],
                    0,
                );
            }
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn opts(nodes: usize, density: Density) -> SectionOptions {
        SectionOptions {
            nodes,
            axis: 0,
            body: None,
            kinds: vec![kind::WALL, kind::DUMMY, kind::INTERIOR],
            density,
        }
    }

    #[test]
    fn a_box_gives_b_h_and_b_h3_over_12_and_the_exact_mass() {
        let (l, b, h, dp) = (2.0, 0.4, 0.2, 0.02);
        let set = lattice_box(l, b, h, dp);
        let (sec, t) = beam_sections(&set, &opts(11, Density::Given(500.0))).unwrap();
        assert_eq!(sec.len(), 11);
        assert!((t.length - l).abs() < 1e-12);
        assert!(
            (t.mass - 500.0 * l * b * h).abs() < 1e-9 * t.mass,
            "{}",
            t.mass
        );
        for s in &sec {
            assert!((s.area - b * h).abs() < 1e-9 * b * h, "A = {}", s.area);
            assert!((s.second_moment - b * h.powi(3) / 12.0).abs() < 1e-9 * b * h.powi(3));
            assert!(
                (s.second_moment_lateral.unwrap() - h * b.powi(3) / 12.0).abs()
                    < 1e-9 * h * b.powi(3)
            );
            assert!((s.centroid_z - h / 2.0).abs() < 1e-12);
            assert!((s.mass_per_length - 500.0 * b * h).abs() < 1e-9);
        }
        assert!((sec[0].x - 0.0).abs() < 1e-12 && (sec[10].x - l).abs() < 1e-12);
    }

    #[test]
    fn a_draft_sets_the_density_so_the_box_floats_there() {
        let (l, b, h, dp) = (1.0, 0.4, 0.2, 0.02);
        let set = lattice_box(l, b, h, dp);
        let (_, t) = beam_sections(
            &set,
            &opts(
                6,
                Density::Draft {
                    draft: 0.05,
                    water_density: 1000.0,
                },
            ),
        )
        .unwrap();
        let (_, v, m) = t.displacement.unwrap();
        assert!((v - l * b * 0.05).abs() < 1e-12, "{v}");
        assert!((t.mass - m).abs() < 1e-9 * m);
        assert!((t.density - 250.0).abs() < 1e-9, "{}", t.density);
        // Without the interior there is nothing to measure it from.
        let keep: Vec<usize> = (0..set.len())
            .filter(|&i| set.kind[i] != kind::INTERIOR)
            .collect();
        let shell = set.select(&keep);
        let e = beam_sections(
            &shell,
            &opts(
                6,
                Density::Draft {
                    draft: 0.05,
                    water_density: 1000.0,
                },
            ),
        )
        .unwrap_err();
        assert!(e.contains("--fill"), "{e}");
    }

    /// A wedge-ended box (a lattice box whose cells above a sloping line
    /// at one end are cut away): balanced slices carry the water each one
    /// displaces, so mass per length follows the submerged section, and
    /// the total is the displacement as with a uniform density.
    #[test]
    fn balanced_slices_weigh_the_water_they_displace() {
        let (l, b, h, dp, draft) = (1.0, 0.2, 0.2, 0.025, 0.1);
        let set = lattice_box(l, b, h, dp);
        // Keep only cells below z = h (x / l) + 0.02 at the x < l/2 end: a
        // bow that rises from the keel.
        let keep: Vec<usize> = (0..set.len())
            .filter(|&i| {
                set.pos[i][0] > 0.5 * l || set.pos[i][2] < 2.0 * h * set.pos[i][0] / l + 0.02
            })
            .collect();
        let set = set.select(&keep);
        let d = |balanced| {
            let density = if balanced {
                Density::Balanced {
                    draft,
                    water_density: 1000.0,
                }
            } else {
                Density::Draft {
                    draft,
                    water_density: 1000.0,
                }
            };
            beam_sections(&set, &opts(11, density)).unwrap()
        };
        let (uniform, tu) = d(false);
        let (bal, tb) = d(true);
        let integral = |s: &[BeamSection]| {
            // Each slice is w = 4 dp long, the end ones half that.
            let w = l / 10.0;
            s.iter()
                .enumerate()
                .map(|(k, r)| r.mass_per_length * if k == 0 || k == 10 { w / 2.0 } else { w })
                .sum::<f64>()
        };
        let (_, _, water) = tb.displacement.unwrap();
        assert!((tb.mass - tu.mass).abs() < 1e-9 * tu.mass);
        assert!(
            (integral(&bal) - water).abs() < 1e-9 * water,
            "{} vs {water}",
            integral(&bal)
        );
        assert!((integral(&uniform) - water).abs() < 1e-9 * water);
        // The full-depth part: b x draft of water per metre.
        for s in &bal[6..] {
            assert!(
                (s.mass_per_length - 1000.0 * b * draft).abs() < 1e-9,
                "{}",
                s.mass_per_length
            );
        }
        // Where the section is shallower than the draft it displaces its
        // own area; a uniform density would make it lighter than that
        // at the deep sections and heavier at the shallow ones.
        assert!(bal[1].mass_per_length < bal[4].mass_per_length);
        assert!(
            bal[0].mass_per_length / uniform[0].mass_per_length
                > bal[8].mass_per_length / uniform[8].mass_per_length
        );
        let csv = table_csv(
            &bal,
            &tb,
            dp,
            "box",
            &opts(
                11,
                Density::Balanced {
                    draft,
                    water_density: 1000.0,
                },
            ),
        );
        assert!(csv.contains("balanced"), "{csv}");
    }

    #[test]
    fn bad_options_are_refused() {
        let set = lattice_box(1.0, 0.2, 0.2, 0.05);
        for (o, what) in [
            (opts(1, Density::Given(1.0)), "2 nodes"),
            (opts(100, Density::Given(1.0)), "thinner than dp"),
            (opts(5, Density::Given(-1.0)), "positive"),
            (
                opts(
                    5,
                    Density::Draft {
                        draft: 0.5,
                        water_density: 1000.0,
                    },
                ),
                "depth",
            ),
        ] {
            let e = beam_sections(&set, &o).unwrap_err();
            assert!(e.contains(what), "{e}");
        }
        let mut o = opts(5, Density::Given(1.0));
        o.body = Some(7);
        let e = beam_sections(&set, &o).unwrap_err();
        assert!(e.contains("in body 7") && e.contains("bodies {0}"), "{e}");
    }
}
