//! Kendall's τ-b in O(n log n) (Knight 1966): sort by the first argument (ties by the
//! second), count the pairs tied in the first and in both, then count the discordant pairs as
//! the inversions of a merge sort on the second. A 10 000-node map has 5·10⁷ pairs; the
//! direct double loop cost half a second per ranking, and a run ranks every robot.
//!
//! The counts are the integers the direct definition counts, so τ-b comes out as the same
//! floating-point number: `n_c − n_d = n₀ − n₁ − n₂ + n₃ − 2·n_d` with `n₃` the pairs tied in
//! both arguments.

/// `(n_c − n_d, n₁, n₂)` of finite `x`, `y` of equal length (`−0.0` counts as `0.0`, as `==`
/// has it).
pub(super) fn pair_counts(x: &[f64], y: &[f64]) -> (i64, i64, i64) {
    let n = x.len();
    let mut p: Vec<(f64, f64)> = x.iter().zip(y).map(|(&a, &b)| (a + 0.0, b + 0.0)).collect();
    p.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let tied_x = tied_pairs(&p, |a, b| a.0 == b.0);
    let tied_both = tied_pairs(&p, |a, b| a == b);
    let mut ys: Vec<f64> = p.iter().map(|q| q.1).collect();
    let mut buf = vec![0.0; n];
    let discordant = inversions(&mut ys, &mut buf);
    let tied_y = tied_pairs(&ys, |a, b| a == b);
    let n0 = (n * n.saturating_sub(1) / 2) as i64;
    (
        n0 - tied_x - tied_y + tied_both - 2 * discordant,
        tied_x,
        tied_y,
    )
}

/// Pairs within runs of consecutive elements equal under `eq` (the slice is sorted so equal
/// elements are adjacent).
fn tied_pairs<T>(v: &[T], eq: impl Fn(&T, &T) -> bool) -> i64 {
    let (mut total, mut run) = (0i64, 1i64);
    for w in v.windows(2) {
        if eq(&w[0], &w[1]) {
            run += 1;
        } else {
            total += run * (run - 1) / 2;
            run = 1;
        }
    }
    total + run * (run - 1) / 2
}

/// Sorts `v` ascending (bottom-up merge sort) and returns the pairs `i < j` with
/// `v[i] > v[j]` before sorting (equal values are no inversion).
fn inversions(v: &mut [f64], buf: &mut [f64]) -> i64 {
    let n = v.len();
    let mut count = 0i64;
    let mut width = 1;
    while width < n {
        let mut lo = 0;
        while lo < n {
            let mid = (lo + width).min(n);
            let hi = (lo + 2 * width).min(n);
            let (mut i, mut j, mut k) = (lo, mid, lo);
            while i < mid && j < hi {
                if v[i] <= v[j] {
                    buf[k] = v[i];
                    i += 1;
                } else {
                    buf[k] = v[j];
                    j += 1;
                    count += (mid - i) as i64;
                }
                k += 1;
            }
            buf[k..k + (mid - i)].copy_from_slice(&v[i..mid]);
            k += mid - i;
            buf[k..k + (hi - j)].copy_from_slice(&v[j..hi]);
            v[lo..hi].copy_from_slice(&buf[lo..hi]);
            lo = hi;
        }
        width *= 2;
    }
    count
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Stream, rng_for};
    use rand::RngExt;

    /// The direct double loop.
    fn direct(x: &[f64], y: &[f64]) -> (i64, i64, i64) {
        let sign = |v: f64| (v > 0.0) as i64 - (v < 0.0) as i64;
        let (mut s, mut tx, mut ty) = (0i64, 0i64, 0i64);
        for i in 0..x.len() {
            for j in i + 1..x.len() {
                s += sign(x[i] - x[j]) * sign(y[i] - y[j]);
                tx += i64::from(x[i] == x[j]);
                ty += i64::from(y[i] == y[j]);
            }
        }
        (s, tx, ty)
    }

    #[test]
    fn counts_equal_the_double_loop_with_many_ties() {
        let mut rng = rng_for(7, Stream::Calibration);
        for n in [0, 1, 2, 3, 10, 57, 300] {
            for levels in [2, 5, 1000] {
                let draw = |rng: &mut crate::rng::SimRng| {
                    let v = f64::from(rng.random_range(0..levels as u32)) - 1.0;
                    if v == 0.0 && rng.random_bool(0.5) {
                        -0.0
                    } else {
                        v
                    }
                };
                let x: Vec<f64> = (0..n).map(|_| draw(&mut rng)).collect();
                let y: Vec<f64> = (0..n).map(|_| draw(&mut rng)).collect();
                assert_eq!(
                    pair_counts(&x, &y),
                    direct(&x, &y),
                    "n {n}, levels {levels}"
                );
            }
        }
    }
}
