//! Memory bandwidth of the pressure solve against the machine's
//! (`mps-fem bench --memory`): a STREAM-like triad `a = b + s c` gives what
//! the machine sustains, and the PPE's matrix-vector product (Eq. 8, the
//! kernel of every CG and multigrid iteration) what the solve achieves, on
//! the benchmark's dam-break scene after a few steps.
//!
//! Traffic is counted as STREAM does, the least a kernel must move: 24 bytes
//! per triad element; per product the matrix once (value and column of each
//! entry, the row starts), the input and output vectors once.

use crate::bench::scene_case;
use crate::state::Simulation;
use rayon::prelude::*;
use std::path::Path;
use std::time::Instant;

/// Rows per parallel task of the triad.
const CHUNK: usize = 1 << 16;

/// What the benchmark measured.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Bandwidth {
    /// Triad elements (each array 8 bytes an element).
    pub triad_elements: usize,
    /// Best triad rate over the repetitions (GB/s, as STREAM reports).
    pub triad_gb_s: f64,
    pub unknowns: usize,
    pub nonzeros: usize,
    /// Best time of one product (s) and its rate (GB/s).
    pub product_s: f64,
    pub product_gb_s: f64,
    /// Median time of a whole solve from zero (s), its
    /// iterations, and the share of it the fine-level products take at the
    /// measured rate (three a K-cycle iteration: residual, smoothing,
    /// the outer CG's product).
    pub solve_s: f64,
    /// The multigrid setup and the first residual (s).
    pub setup_s: f64,
    pub solve_iterations: usize,
    pub solve_share_in_products: f64,
}

/// Best-of-`reps` triad over arrays of `n` elements, in GB/s.
pub fn triad(n: usize, reps: usize) -> f64 {
    let b = vec![1.0f64; n];
    let c = vec![2.0f64; n];
    let mut a = vec![0.0f64; n];
    let s = 3.0;
    let mut best = f64::INFINITY;
    for _ in 0..reps.max(1) {
        let t = Instant::now();
        a.par_chunks_mut(CHUNK)
            .zip(b.par_chunks(CHUNK))
            .zip(c.par_chunks(CHUNK))
            .for_each(|((a, b), c)| {
                for ((a, b), c) in a.iter_mut().zip(b).zip(c) {
                    *a = b + s * c;
                }
            });
        best = best.min(t.elapsed().as_secs_f64());
    }
    // Keep the result observable so the loop is not optimised away.
    assert!(a[n / 2] == 7.0, "triad result");
    24.0 * n as f64 / best / 1e9
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Measures the triad (`triad_elements` per array) and the PPE of the 2D
/// scene of about `particles` particles (its upper triangle stored if
/// `upper`).
pub fn measure(particles: usize, triad_elements: usize, reps: usize, upper: bool) -> Bandwidth {
    let triad_gb_s = triad(triad_elements, reps);
    let mut case = scene_case(2, particles);
    case.mps.ppe_upper_triangle = upper;
    let mut sim =
        Simulation::<2>::from_case(&case, Path::new("<bench>")).expect("bench scene builds");
    for _ in 0..3 {
        sim.advance().expect("bench warm-up step");
    }
    let ppe = sim.fluid().ppe.clone();
    let (m, nnz) = (ppe.rhs.len(), ppe.val.len());
    let x = vec![1.0f64; m];
    let mut y = vec![0.0f64; m];
    // Best of the repetitions, as the triad (and STREAM); before each, a
    // pass over a buffer larger than the caches evicts the matrix, so the
    // product reads it from memory as a step's first product does.
    let mut flush = vec![0u64; triad_elements.max(1 << 20)];
    let product_s = (0..reps.max(1))
        .map(|r| {
            flush
                .par_chunks_mut(CHUNK)
                .for_each(|c| c.iter_mut().for_each(|v| *v = v.wrapping_add(r as u64)));
            let t = Instant::now();
            ppe.product(&x, &mut y);
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min);
    // Per stored entry a column and a value; per row its start, x and y
    // (read and written too with the upper triangle, whose transposes add
    // into it).
    let y = if ppe.upper { 16 } else { 8 };
    let bytes = crate::multigrid::ENTRY_BYTES * nnz + 4 * (m + 1) + (8 + y) * m;
    // Solves from zero (the step's warm start is already converged), and
    // the same stopped before the first iteration: the multigrid setup.
    let tol = sim.fluid().params.ppe_tolerance;
    let (mut solve_times, mut setup_times, mut iterations) = (Vec::new(), Vec::new(), 0);
    for _ in 0..reps.clamp(1, 5) {
        for (max_iter, times) in [(5000, &mut solve_times), (0, &mut setup_times)] {
            let mut p = ppe.clone();
            p.x.iter_mut().for_each(|x| *x = 0.0);
            let t = Instant::now();
            let rep = p.solve(tol, max_iter);
            times.push(t.elapsed().as_secs_f64());
            if max_iter > 0 {
                iterations = rep.iterations;
            }
        }
    }
    let solve_s = median(solve_times);
    let setup_s = median(setup_times);
    Bandwidth {
        triad_elements,
        triad_gb_s,
        unknowns: m,
        nonzeros: nnz,
        product_s,
        product_gb_s: bytes as f64 / product_s / 1e9,
        solve_s,
        setup_s,
        solve_iterations: iterations,
        solve_share_in_products: (3 * iterations + 1) as f64 * product_s / solve_s,
    }
}

/// Prints the figures as `mps-fem bench --memory` does.
pub fn print(b: &Bandwidth) {
    println!(
        "memory bandwidth: triad {:.2} GB/s ({} elements, 3 arrays of {:.0} MB, best of the repetitions)",
        b.triad_gb_s,
        b.triad_elements,
        8.0 * b.triad_elements as f64 / 1e6
    );
    println!(
        "PPE product: {} unknowns, {} nonzeros, {:.3} ms, {:.2} GB/s = {:.0} % of the triad",
        b.unknowns,
        b.nonzeros,
        1e3 * b.product_s,
        b.product_gb_s,
        100.0 * b.product_gb_s / b.triad_gb_s
    );
    println!(
        "PPE solve from zero: {:.1} ms, {} iterations, {:.0} % of it in fine-level products; multigrid setup {:.1} ms",
        1e3 * b.solve_s,
        b.solve_iterations,
        100.0 * b.solve_share_in_products,
        1e3 * b.setup_s
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn triad_rate_is_positive_and_finite() {
        let r = triad(1 << 16, 3);
        assert!(r.is_finite() && r > 0.0, "{r}");
    }
}
