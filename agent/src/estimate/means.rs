//! Baseline estimators that combine the robots' own per-node estimates without any spatial
//! model: the comparison points for GBP.
//!
//! Robot `r`'s own estimate at node `i` is the precision-weighted mean of its data there,
//! `x̂_ri = S_ri / P_ri` (the arithmetic mean under a constant precision model), with variance
//! `1 / P_ri`. Only robots with data at the node (`count > 0`) take part; a node no robot has
//! visited is [`Estimate::Unknown`]. Nothing is interpolated to unvisited nodes.
//!
//! The reported variance is that of the combination, treating robots' estimates as
//! independent with variances `1 / P_ri`: `Σ_r a_r² / P_ri` for weights `a_r` summing to 1.

use super::sparse_stats::SparseStats;
use super::stats_table::StatsTable;
use super::value::Estimate;

/// Combines the robots' own estimates at `node` with weights chosen by `weight(count)`.
fn combine_at(table: &StatsTable, node: usize, weight: impl Fn(u32) -> f64) -> Estimate {
    combine(
        (0..table.robots()).map(|r| {
            let e = table.entry(r, node);
            (e.count, e.prec_sum, e.weighted_sum)
        }),
        weight,
    )
}

/// Combines the robots' `(count, P, S)` at one node, in the order given, with weights chosen
/// by `weight(count)`; rows without data (`count = 0` or `P ≤ 0`) take no part.
fn combine(rows: impl Iterator<Item = (u32, f64, f64)>, weight: impl Fn(u32) -> f64) -> Estimate {
    let (mut wsum, mut acc, mut var_acc) = (0.0, 0.0, 0.0);
    for (count, prec_sum, weighted_sum) in rows {
        // `Entry::mean`, on the row's parts.
        if count > 0 && prec_sum > 0.0 {
            let m = weighted_sum / prec_sum;
            let w = weight(count);
            wsum += w;
            acc += w * m;
            var_acc += w * w / prec_sum;
        }
    }
    if wsum > 0.0 {
        let (mean, var) = (acc / wsum, var_acc / (wsum * wsum));
        // Peer entries are only checked to be finite: sums near f64::MAX or precisions near 0
        // overflow here. As in `Estimate::from_information`, a non-finite result is Unknown.
        if mean.is_finite() && var.is_finite() {
            return Estimate::Known { mean, var };
        }
    }
    Estimate::Unknown
}

/// The held entries' `(count, P, S)`, by robot id.
fn held_rows(stats: &SparseStats, node: usize) -> impl Iterator<Item = (u32, f64, f64)> + '_ {
    stats
        .at(node)
        .iter()
        .map(|e| (e.count, e.prec_sum, e.weighted_sum))
}

/// [`simple_mean_at`] over the entries a robot in fusion mode `gbp` holds (the same figure the
/// dense table gives: empty entries take no part in either).
pub fn simple_mean_held(stats: &SparseStats, node: usize) -> Estimate {
    combine(held_rows(stats, node), |_| 1.0)
}

/// [`visit_weighted_mean_at`] over the entries a robot in fusion mode `gbp` holds.
pub fn visit_weighted_mean_held(stats: &SparseStats, node: usize) -> Estimate {
    combine(held_rows(stats, node), f64::from)
}

/// The simple mean of robots' `(count, P, S)` at one node, by robot id (what the node's owner
/// in fusion mode `gbp` computes from the factors it holds and carries with its belief).
pub fn simple_mean_rows(rows: impl Iterator<Item = (u32, f64, f64)>) -> Estimate {
    combine(rows, |_| 1.0)
}

/// The visit-weighted mean of robots' `(count, P, S)` at one node, by robot id.
pub fn visit_weighted_mean_rows(rows: impl Iterator<Item = (u32, f64, f64)>) -> Estimate {
    combine(rows, f64::from)
}

/// Combines, at every node, the robots' own estimates with weights chosen by `weight(count)`.
fn combine_into(table: &StatsTable, out: &mut [Estimate], weight: impl Fn(u32) -> f64 + Copy) {
    for (i, o) in out.iter_mut().enumerate().take(table.nodes()) {
        *o = combine_at(table, i, weight);
    }
}

/// The simple mean at one node (an agent refreshes only the node whose data changed).
pub fn simple_mean_at(table: &StatsTable, node: usize) -> Estimate {
    combine_at(table, node, |_| 1.0)
}

/// The visit-weighted mean at one node.
pub fn visit_weighted_mean_at(table: &StatsTable, node: usize) -> Estimate {
    combine_at(table, node, f64::from)
}

/// Simple mean: every robot with data at the node counts once, whatever its number of visits.
pub fn simple_means_into(table: &StatsTable, out: &mut [Estimate]) {
    combine_into(table, out, |_| 1.0);
}

/// See [`simple_means_into`].
pub fn simple_means(table: &StatsTable) -> Vec<Estimate> {
    let mut v = vec![Estimate::Unknown; table.nodes()];
    simple_means_into(table, &mut v);
    v
}

/// Visit-weighted mean (the paper's Eq. 1): robots' estimates weighted by their visit counts,
/// `x̂_i = Σ_r c_ri x̂_ri / Σ_r c_ri`. Under a constant precision model this is the pooled mean
/// of all measurements at the node.
pub fn visit_weighted_means_into(table: &StatsTable, out: &mut [Estimate]) {
    combine_into(table, out, f64::from);
}

/// See [`visit_weighted_means_into`].
pub fn visit_weighted_means(table: &StatsTable) -> Vec<Estimate> {
    let mut v = vec![Estimate::Unknown; table.nodes()];
    visit_weighted_means_into(table, &mut v);
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_values() {
        let mut t = StatsTable::new(2, 3);
        // Robot 0: node 0 twice (0.2, 0.4), robot 1: node 0 once (0.9); node 1 only robot 1.
        t.record_own(0, 0, 0.2, 1.0).unwrap();
        t.record_own(0, 0, 0.4, 1.0).unwrap();
        t.record_own(1, 0, 0.9, 1.0).unwrap();
        t.record_own(1, 1, 0.5, 4.0).unwrap();
        let s = simple_means(&t);
        let v = visit_weighted_means(&t);
        let (m0, var0) = (s[0].mean().unwrap(), s[0].var().unwrap());
        assert!((m0 - 0.6).abs() < 1e-12); // (0.3 + 0.9) / 2
        assert!((var0 - (0.5 + 1.0) / 4.0).abs() < 1e-12);
        let (m0w, var0w) = (v[0].mean().unwrap(), v[0].var().unwrap());
        assert!((m0w - 0.5).abs() < 1e-12); // (2·0.3 + 0.9) / 3
        assert!((var0w - (4.0 * 0.5 + 1.0) / 9.0).abs() < 1e-12);
        assert_eq!(
            s[1],
            Estimate::Known {
                mean: 0.5,
                var: 0.25
            }
        );
        assert_eq!(v[1], s[1]);
        assert_eq!(s[2], Estimate::Unknown);
        assert_eq!(v[2], Estimate::Unknown);
    }
}
