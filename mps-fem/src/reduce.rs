//! Reductions whose result does not depend on the thread count: fixed-size
//! chunks are summed in parallel and the partial sums added in order.

use rayon::prelude::*;

const CHUNK: usize = 4096;

/// Deterministic `sum_i f(i)` for `i in 0..n`.
pub fn sum(n: usize, f: impl Fn(usize) -> f64 + Sync) -> f64 {
    let parts: Vec<f64> = (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| (c * CHUNK..((c + 1) * CHUNK).min(n)).map(&f).sum::<f64>())
        .collect();
    parts.iter().sum()
}

/// Deterministic `(sum_i f(i).0, sum_i f(i).1)`: two sums in one pass.
pub fn sum2(n: usize, f: impl Fn(usize) -> (f64, f64) + Sync) -> (f64, f64) {
    let parts: Vec<(f64, f64)> = (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| {
            (c * CHUNK..((c + 1) * CHUNK).min(n)).fold((0.0, 0.0), |(a, b), i| {
                let (x, y) = f(i);
                (a + x, b + y)
            })
        })
        .collect();
    parts
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x, b + y))
}

/// Deterministic dot product.
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    sum(a.len(), |i| a[i] * b[i])
}

/// Deterministic maximum of `f(i)` (NaN wins, so it is never hidden).
pub fn max(n: usize, f: impl Fn(usize) -> f64 + Sync + Send) -> f64 {
    (0..n).into_par_iter().map(f).reduce(
        || f64::NEG_INFINITY,
        |a, b| {
            if a.is_nan() || b.is_nan() {
                f64::NAN
            } else {
                a.max(b)
            }
        },
    )
}
