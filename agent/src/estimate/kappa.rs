//! Calibrating the smoothness scale κ from the data: the variogram (method-of-moments)
//! estimate of docs/model.md §8, calibration 1.
//!
//! Under the model, for an edge whose two ends are both visited,
//! `E[(z̄_i − z̄_j)²] = d_ij / κ + 1/P_i + 1/P_j`, where `z̄_i = S_i / P_i` and `1/P_i` is the
//! variance of `z̄_i` (this assumes `p = 1/σ²` is the true noise precision; under a constant
//! precision model the noise correction is wrong and the estimate biased). Hence
//!
//! `κ̂ = 1 / mean over such edges of [((z̄_i − z̄_j)² − 1/P_i − 1/P_j) / d_ij]`.
//!
//! Parallel edges each count once; self-loops and edges without a positive finite length are
//! skipped. The estimate assumes the inverse-distance edge model (`w = κ / d`).

use crate::map::PatrolGraph;

/// A variogram estimate of κ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KappaEstimate {
    pub kappa: f64,
    /// Edges with both ends visited that entered the mean.
    pub edges_used: usize,
}

/// κ̂ from per-node totals `unaries[i] = (P_i, S_i)`, or `None` when it cannot be estimated:
/// no usable edge, or a mean noise-corrected increment `≤ 0` (the data vary no more than the
/// noise explains, i.e. κ̂ would be infinite or negative). Extra `unaries` entries are ignored;
/// nodes without an entry count as unvisited.
pub fn variogram_kappa(graph: &PatrolGraph, unaries: &[(f64, f64)]) -> Option<KappaEstimate> {
    let zbar = |i: usize| -> Option<(f64, f64)> {
        let &(p, s) = unaries.get(i)?;
        (p > 0.0 && p.is_finite() && s.is_finite()).then(|| (s / p, p))
    };
    let (mut acc, mut used) = (0.0, 0usize);
    for e in graph.edges() {
        let d = e.length_m;
        if e.a == e.b || !(d.is_finite() && d > 0.0) {
            continue;
        }
        let (Some((za, pa)), Some((zb, pb))) = (zbar(e.a), zbar(e.b)) else {
            continue;
        };
        acc += ((za - zb).powi(2) - 1.0 / pa - 1.0 / pb) / d;
        used += 1;
    }
    if used == 0 {
        return None;
    }
    let mean = acc / used as f64;
    let kappa = 1.0 / mean;
    (mean > 0.0 && kappa.is_finite()).then_some(KappaEstimate {
        kappa,
        edges_used: used,
    })
}
