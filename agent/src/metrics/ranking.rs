//! How well an estimate ranks the nodes against the ground truth: Spearman ρ, Kendall τ-b,
//! top-k precision, and the mean squared error.
//!
//! Conventions (those of scipy's `spearmanr` / `kendalltau` defaults):
//! * **Spearman ρ** = Pearson correlation of the *average* ranks (tied values share the mean
//!   of the ranks they span).
//! * **Kendall τ-b** = `(n_c − n_d) / sqrt((n₀ − n₁)(n₀ − n₂))`, `n₀ = n(n−1)/2`, `n₁`, `n₂` the
//!   pairs tied in the first / second argument. O(n log n) by Knight's algorithm
//!   (`super::kendall`), which counts the same integers as the definition.
//! * Both are `None` when undefined (fewer than 2 values, or one side constant).
//! * **Top-k precision** = `|top-k by estimate ∩ top-k by truth| / k`, "top" meaning highest
//!   value. Ties are broken by the lower node id, on both sides, so the sets are always exactly
//!   k nodes and deterministic.
//!
//! **Unknown nodes** ([`rank_estimates`]): ρ, τ and MSE are computed over the *known* nodes
//! only; top-k takes the truth's top-k over all nodes and the estimate's top-k among the known
//! nodes only (an Unknown node is ranked last and never counts as a hit, so its absence costs
//! precision). The report carries the number of unknown nodes; a caller should flag any figure
//! computed with `unknown > 0` as censored.
//!
//! Slices of different lengths, non-finite values, `k = 0` or `k > n` give `None`.

use serde::{Deserialize, Serialize};

use crate::estimate::Estimate;

fn all_finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// 1-based ranks, ascending, ties getting the average of the ranks they span.
pub fn average_ranks(values: &[f64]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..values.len()).collect();
    order.sort_by(|&a, &b| values[a].total_cmp(&values[b]).then(a.cmp(&b)));
    let mut ranks = vec![0.0; values.len()];
    let mut start = 0;
    while start < order.len() {
        let mut end = start + 1;
        while end < order.len() && values[order[end]] == values[order[start]] {
            end += 1;
        }
        // Positions start..end hold ranks start+1..=end; their mean is (start + 1 + end) / 2.
        let r = (start + 1 + end) as f64 / 2.0;
        for &i in &order[start..end] {
            ranks[i] = r;
        }
        start = end;
    }
    ranks
}

/// Pearson correlation, `None` if either side has zero variance or fewer than 2 values.
fn pearson(x: &[f64], y: &[f64]) -> Option<f64> {
    let n = x.len();
    if n < 2 || y.len() != n {
        return None;
    }
    let mx = x.iter().sum::<f64>() / n as f64;
    let my = y.iter().sum::<f64>() / n as f64;
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        let (dx, dy) = (a - mx, b - my);
        sxy += dx * dy;
        sxx += dx * dx;
        syy += dy * dy;
    }
    (sxx > 0.0 && syy > 0.0).then(|| (sxy / (sxx * syy).sqrt()).clamp(-1.0, 1.0))
}

/// Spearman's ρ with ties (average ranks).
pub fn spearman(truth: &[f64], estimate: &[f64]) -> Option<f64> {
    if truth.len() != estimate.len() || !all_finite(truth) || !all_finite(estimate) {
        return None;
    }
    pearson(&average_ranks(truth), &average_ranks(estimate))
}

/// Kendall's τ-b (tie-corrected).
pub fn kendall_tau_b(truth: &[f64], estimate: &[f64]) -> Option<f64> {
    let n = truth.len();
    if estimate.len() != n || n < 2 || !all_finite(truth) || !all_finite(estimate) {
        return None;
    }
    let (net, ties_x, ties_y) = super::kendall::pair_counts(truth, estimate);
    let n0 = (n * (n - 1) / 2) as i64;
    let denom = ((n0 - ties_x) as f64) * ((n0 - ties_y) as f64);
    (denom > 0.0).then(|| (net as f64 / denom.sqrt()).clamp(-1.0, 1.0))
}

/// Indices of the `k` largest values among `candidates`, ties to the lower index.
fn top_k(values: &[f64], candidates: impl Iterator<Item = usize>, k: usize) -> Vec<usize> {
    let mut idx: Vec<usize> = candidates.collect();
    idx.sort_by(|&a, &b| values[b].total_cmp(&values[a]).then(a.cmp(&b)));
    idx.truncate(k);
    idx
}

/// `|top-k(estimate) ∩ top-k(truth)| / k`.
pub fn top_k_precision(truth: &[f64], estimate: &[f64], k: usize) -> Option<f64> {
    let n = truth.len();
    if estimate.len() != n || k == 0 || k > n || !all_finite(truth) || !all_finite(estimate) {
        return None;
    }
    let t = top_k(truth, 0..n, k);
    let e = top_k(estimate, 0..n, k);
    Some(e.iter().filter(|i| t.contains(i)).count() as f64 / k as f64)
}

/// Mean squared error, `None` for empty or mismatched input.
pub fn mse(truth: &[f64], estimate: &[f64]) -> Option<f64> {
    if truth.is_empty() || truth.len() != estimate.len() {
        return None;
    }
    let s: f64 = truth
        .iter()
        .zip(estimate)
        .map(|(t, e)| (e - t) * (e - t))
        .sum();
    let m = s / truth.len() as f64;
    m.is_finite().then_some(m)
}

/// All ranking figures of one estimate vector.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RankingReport {
    /// Over known nodes.
    pub spearman: Option<f64>,
    /// Over known nodes.
    pub kendall_tau_b: Option<f64>,
    /// Truth's top-k over all nodes vs the estimate's top-k among known nodes.
    pub top_k_precision: Option<f64>,
    pub k: usize,
    /// Over known nodes.
    pub mse: Option<f64>,
    pub known: usize,
    /// Nodes with an Unknown estimate: if > 0 the figures are censored.
    pub unknown: usize,
}

/// Ranking figures of `estimate` against `truth` (same length), with the Unknown policy of
/// the module doc.
pub fn rank_estimates(truth: &[f64], estimate: &[Estimate], k: usize) -> RankingReport {
    let (mut t_known, mut e_known) = (Vec::new(), Vec::new());
    let mut means = vec![f64::NEG_INFINITY; estimate.len()];
    for (i, (t, e)) in truth.iter().zip(estimate).enumerate() {
        if let Some(m) = e.mean() {
            t_known.push(*t);
            e_known.push(m);
            means[i] = m;
        }
    }
    let known = t_known.len();
    let same_len = truth.len() == estimate.len();
    let top = if same_len && k > 0 && k <= truth.len() && all_finite(truth) && all_finite(&e_known)
    {
        let n = truth.len();
        let t = top_k(truth, 0..n, k);
        let e = top_k(&means, (0..n).filter(|&i| estimate[i].is_known()), k);
        Some(e.iter().filter(|i| t.contains(i)).count() as f64 / k as f64)
    } else {
        None
    };
    let ok = |v: Option<f64>| if same_len { v } else { None };
    RankingReport {
        spearman: ok(spearman(&t_known, &e_known)),
        kendall_tau_b: ok(kendall_tau_b(&t_known, &e_known)),
        top_k_precision: top,
        k,
        mse: ok(mse(&t_known, &e_known)),
        known,
        unknown: estimate.len() - known,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // Hand-computed (scipy conventions): x ranks [1, 3.5, 3.5, 6, 5, 2], y ranks
    // [2, 5, 3.5, 3.5, 6, 1]; centred Σdxdy = 11.25, Σdx² = Σdy² = 17 → ρ = 11.25 / 17.
    // Pairs: 10 concordant, 3 discordant, one tie in each → τ_b = 7 / sqrt(14·14) = 0.5.
    const X: [f64; 6] = [0.1, 0.4, 0.4, 0.8, 0.6, 0.2];
    const Y: [f64; 6] = [0.2, 0.5, 0.3, 0.3, 0.9, 0.1];

    #[test]
    fn average_ranks_with_ties() {
        assert_eq!(average_ranks(&X), vec![1.0, 3.5, 3.5, 6.0, 5.0, 2.0]);
        assert_eq!(average_ranks(&[2.0, 2.0, 2.0]), vec![2.0, 2.0, 2.0]);
    }

    #[test]
    fn spearman_and_kendall_hand_values() {
        assert!((spearman(&X, &Y).unwrap() - 11.25 / 17.0).abs() < 1e-15);
        assert!((kendall_tau_b(&X, &Y).unwrap() - 0.5).abs() < 1e-15);
        // Perfect and reversed orders; a monotone transform changes nothing.
        let z: Vec<f64> = X.iter().map(|v| v.exp()).collect();
        assert_eq!(spearman(&X, &z), Some(1.0));
        assert_eq!(kendall_tau_b(&X, &z), Some(1.0));
        let r: Vec<f64> = X.iter().map(|v| -v).collect();
        assert_eq!(kendall_tau_b(&X, &r), Some(-1.0));
        assert!((spearman(&X, &r).unwrap() + 1.0).abs() < 1e-15);
        // Undefined cases.
        assert_eq!(spearman(&X, &[1.0; 6]), None);
        assert_eq!(kendall_tau_b(&[1.0], &[1.0]), None);
        assert_eq!(spearman(&X, &Y[..5]), None);
    }

    #[test]
    fn kendall_b_tie_correction() {
        // x = [1,1,2,3], y = [1,2,2,3]: pairs (0,1) tie x, (1,2) tie y; n_c = 4, n_d = 0,
        // τ_b = 4 / sqrt(5·5) = 0.8.
        let t = kendall_tau_b(&[1.0, 1.0, 2.0, 3.0], &[1.0, 2.0, 2.0, 3.0]).unwrap();
        assert!((t - 0.8).abs() < 1e-15);
    }

    #[test]
    fn top_k_and_mse() {
        // Truth top-2: nodes 3 (0.8), 4 (0.6). Estimate top-2: 4 (0.9), 1 (0.5).
        assert_eq!(top_k_precision(&X, &Y, 2), Some(0.5));
        // Ties broken by lower id: truth top-1 of [1, 1, 0] is node 0.
        assert_eq!(
            top_k_precision(&[1.0, 1.0, 0.0], &[0.0, 1.0, 0.0], 1),
            Some(0.0)
        );
        assert_eq!(top_k_precision(&X, &Y, 0), None);
        assert_eq!(top_k_precision(&X, &Y, 7), None);
        assert_eq!(mse(&[0.0, 1.0], &[1.0, 1.0]), Some(0.5));
    }

    #[test]
    fn unknown_policy() {
        let truth = [0.9, 0.1, 0.5, 0.3];
        let est = [
            Estimate::Unknown,
            Estimate::Known {
                mean: 0.2,
                var: 1.0,
            },
            Estimate::Known {
                mean: 0.4,
                var: 1.0,
            },
            Estimate::Known {
                mean: 0.3,
                var: 1.0,
            },
        ];
        let r = rank_estimates(&truth, &est, 2);
        assert_eq!((r.known, r.unknown), (3, 1));
        // Over nodes 1..4 the order agrees perfectly.
        assert_eq!(r.spearman, Some(1.0));
        assert_eq!(r.kendall_tau_b, Some(1.0));
        // Truth top-2 = {0, 2}; estimate top-2 among known = {2, 3}: one hit.
        assert_eq!(r.top_k_precision, Some(0.5));
        assert!((r.mse.unwrap() - (0.01 + 0.01 + 0.0) / 3.0).abs() < 1e-15);
        let none = rank_estimates(&truth, &[Estimate::Unknown; 4], 1);
        assert_eq!(
            (none.spearman, none.mse, none.top_k_precision),
            (None, None, Some(0.0))
        );
    }
}
