//! The MPS kernel (Eq. 3) and the constants of a full lattice: the initial
//! particle number density n0 (Eq. 9 on a perfect lattice), the Laplacian
//! parameter lambda (Eq. 7) and the surface-asymmetry norm |F|0 (Eq. 11).

/// Kernel of Eq. 3: `W(r) = r_e / (0.85 r + 0.15 r_e) - 1` for `r < r_e`, else 0.
#[inline(always)]
pub fn weight(r: f64, re: f64) -> f64 {
    if r < re {
        re / (0.85 * r + 0.15 * re) - 1.0
    } else {
        0.0
    }
}

/// Constants of a full square (2D) or cubic (3D) lattice of spacing `l0`,
/// measured around one lattice point with neighbours `j != i`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LatticeConstants {
    /// n0 at the density / gradient radius (Eq. 9 summed on the lattice).
    pub n0: f64,
    /// n0 at the Laplacian radius.
    pub n0_lap: f64,
    /// lambda of Eq. 7 at the Laplacian radius.
    pub lambda: f64,
    /// |F|0 of Eq. 11: the asymmetry norm of a particle on a flat free surface
    /// (its own layer and those below it occupied), at the density radius.
    pub f0: f64,
}

/// Visits every lattice offset `k * l0` (k integer, not all zero) within `reach` cells.
pub(crate) fn for_each_offset(dim: usize, reach: i64, mut f: impl FnMut(&[i64])) {
    let mut k = vec![-reach; dim];
    loop {
        if k.iter().any(|&c| c != 0) {
            f(&k);
        }
        let mut a = 0;
        loop {
            if a == dim {
                return;
            }
            k[a] += 1;
            if k[a] <= reach {
                break;
            }
            k[a] = -reach;
            a += 1;
        }
    }
}

/// The kernel weight (Eq. 3, radius `re`) of the lattice points behind a
/// wall particle's face: the sum over the offsets `k l0` with
/// `k l0 . n < -depth` (`n` the face's outward unit normal, first `dim`
/// components used). A body's wall row on a one-sided face has no
/// neighbours there, by design: its void term counts only the weight
/// missing in front.
pub fn weight_behind(dim: usize, l0: f64, re: f64, n: &[f64], depth: f64) -> f64 {
    let reach = (re / l0).ceil() as i64 + 1;
    let mut sum = 0.0;
    for_each_offset(dim, reach, |k| {
        let along: f64 = k.iter().zip(n).map(|(&c, &m)| c as f64 * l0 * m).sum();
        if along < -depth {
            let r = k
                .iter()
                .map(|&c| (c as f64 * l0).powi(2))
                .sum::<f64>()
                .sqrt();
            sum += weight(r, re);
        }
    });
    sum
}

impl LatticeConstants {
    /// Direct sums over the lattice; `re` and `re_lap` are absolute radii (m).
    pub fn new(dim: usize, l0: f64, re: f64, re_lap: f64) -> Self {
        let reach = (re.max(re_lap) / l0).ceil() as i64 + 1;
        let (mut n0, mut n0_lap, mut lam_num) = (0.0, 0.0, 0.0);
        let mut f = [0.0f64; 3];
        for_each_offset(dim, reach, |k| {
            let r2: f64 = k.iter().map(|&c| (c as f64 * l0).powi(2)).sum();
            let r = r2.sqrt();
            let w = weight(r, re);
            n0 += w;
            let wl = weight(r, re_lap);
            n0_lap += wl;
            lam_num += wl * r2;
            // Surface particle: neighbours in its own layer and below (last axis <= 0).
            if k[dim - 1] <= 0 {
                for a in 0..dim {
                    f[a] += k[a] as f64 * l0 / r * w;
                }
            }
        });
        let fnorm = f.iter().map(|v| v * v).sum::<f64>().sqrt() * dim as f64 / n0;
        LatticeConstants {
            n0,
            n0_lap,
            lambda: lam_num / n0_lap,
            f0: fnorm,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernel_is_zero_at_and_beyond_radius_and_decreasing() {
        let re = 2.1;
        assert_eq!(weight(re, re), 0.0);
        assert_eq!(weight(3.0, re), 0.0);
        assert!((weight(0.0, re) - (1.0 / 0.15 - 1.0)).abs() < 1e-12);
        let mut last = f64::INFINITY;
        for i in 0..100 {
            let w = weight(i as f64 * re / 100.0, re);
            assert!(w < last);
            last = w;
        }
    }

    #[test]
    fn n0_and_lambda_match_hand_sums_in_2d() {
        // re = 2.1 l0 in 2D: neighbours at 1 (x4), sqrt2 (x4), 2 (x4).
        let l0 = 0.01;
        let c = LatticeConstants::new(2, l0, 2.1 * l0, 2.1 * l0);
        let w = |r: f64| weight(r * l0, 2.1 * l0);
        let n0 = 4.0 * (w(1.0) + w(2f64.sqrt()) + w(2.0));
        assert!((c.n0 - n0).abs() < 1e-12 * n0);
        let lam = 4.0 * (w(1.0) + 2.0 * w(2f64.sqrt()) + 4.0 * w(2.0)) * l0 * l0 / n0;
        assert!((c.lambda - lam).abs() < 1e-12 * lam);
        // |F|0: missing (0,1), (+-1,1), (0,2) from a full lattice.
        let fy = w(1.0) + 2.0 * w(2f64.sqrt()) / 2f64.sqrt() + w(2.0);
        assert!((c.f0 - 2.0 * fy / n0).abs() < 1e-12);
    }

    /// Behind a face at depth l0 / 2 lies the half lattice below the
    /// point's own layer: on an axis the sum is (n0 - own layer) / 2, by
    /// symmetry; a diagonal normal's half excludes the points on the
    /// plane through the point, so it is smaller than n0 / 2.
    #[test]
    fn weight_behind_an_axis_face_is_half_the_lattice_off_its_layer() {
        let l0 = 0.5;
        let re = 3.1 * l0;
        let c = LatticeConstants::new(2, l0, re, re);
        let layer: f64 = (1..4).map(|i| 2.0 * weight(i as f64 * l0, re)).sum();
        for n in [[0.0, -1.0], [1.0, 0.0]] {
            let b = weight_behind(2, l0, re, &n, 0.5 * l0);
            assert!((b - 0.5 * (c.n0 - layer)).abs() < 1e-12, "{b}");
        }
        let s = 0.5f64.sqrt();
        let d = weight_behind(2, l0, re, &[s, s], 0.5 * l0);
        assert!(d < 0.5 * c.n0 && d > 0.25 * c.n0, "{d}");
        // Nothing lies behind a face deeper than the radius.
        assert_eq!(weight_behind(2, l0, re, &[0.0, 1.0], re), 0.0);
    }

    #[test]
    fn n0_in_3d_counts_all_26_plus_6_neighbours() {
        // re = 2.1 l0 in 3D: 6 at 1, 12 at sqrt2, 8 at sqrt3, 6 at 2.
        let l0 = 1.0;
        let c = LatticeConstants::new(3, l0, 2.1, 3.1);
        let w = |r: f64| weight(r, 2.1);
        let n0 = 6.0 * w(1.0) + 12.0 * w(2f64.sqrt()) + 8.0 * w(3f64.sqrt()) + 6.0 * w(2.0);
        assert!((c.n0 - n0).abs() < 1e-12);
        assert!(c.lambda > 0.0 && c.lambda < 3.1 * 3.1);
    }
}
