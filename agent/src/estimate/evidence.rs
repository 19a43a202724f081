//! Type-II maximum likelihood of the smoothness scale κ (docs/model.md §13): the κ under which the
//! data a replica holds are most probable once the field itself is integrated out.
//!
//! Model: an intrinsic GMRF prior with precision `κ L_b` (`L_b` the Laplacian with the edge
//! model's base weights, `1/d` or `1`), unary factors `(P_i, S_i)`. Per connected component
//! `c` with at least one measured node (`m_c` nodes), up to terms free of κ,
//!
//! `log p(z | κ) = Σ_c [ (m_c − 1)/2 · ln κ − ½ ln det A_c + ½ S_cᵀ A_c⁻¹ S_c ]`,
//! `A_c = κ L_b,c + diag(P_c)`.
//!
//! Unvisited nodes inside a measured component are integrated out with the rest (they are in
//! `A_c`); a component without data carries no information about κ and is left out. The noise
//! terms (`Σ p z²`, `ln σ`) do not depend on κ once the precisions are fixed, so they are
//! dropped: this is the profile the caller maximises, not an absolute evidence.
//!
//! The maximum is found by golden-section search over `ln κ` inside a bracket the caller
//! chooses (the clamp that keeps a handful of readings from sending κ to 0 or ∞); the search is
//! a fixed sequence of evaluations, so equal data give bit-identical κ on every robot. Each
//! evaluation is a banded LDLᵀ per component ([`super::component_system`]), O(m b²); callers
//! still re-estimate at a bounded rate (a search is a dozen or more evaluations).

use super::band_order::BandOrder;
use super::component_system::ComponentSystem;
use super::model::{EdgePrecision, GbpParams};
use crate::map::PatrolGraph;

/// The result of a κ search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KappaFit {
    pub kappa: f64,
    /// The profile log evidence at `kappa` (up to a constant).
    pub log_evidence: f64,
    /// Evaluations of the evidence the search spent.
    pub evaluations: u32,
    /// Whether the maximum lies on the bracket's edge (the data want a κ outside it).
    pub at_bracket_edge: bool,
}

/// The components of `graph` holding at least one measured node, as node lists (node order),
/// and the edges inside them as `(local a, local b, base weight)`.
struct Systems {
    members: Vec<Vec<usize>>,
    edges: Vec<Vec<(usize, usize, f64)>>,
    /// Each component's RCM order: the pattern is the same at every κ.
    orders: Vec<BandOrder>,
}

fn systems(graph: &PatrolGraph, model: EdgePrecision, unaries: &[(f64, f64)]) -> Option<Systems> {
    let label = graph.components();
    let count = label.iter().copied().max().map_or(0, |m| m + 1);
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); count];
    let mut local = vec![0usize; label.len()];
    for (i, &c) in label.iter().enumerate() {
        local[i] = members[c].len();
        members[c].push(i);
    }
    let mut edges: Vec<Vec<(usize, usize, f64)>> = vec![Vec::new(); count];
    for e in graph.edges() {
        if e.a == e.b {
            continue;
        }
        let base = match model {
            EdgePrecision::Constant => 1.0,
            EdgePrecision::InverseDistance => 1.0 / e.length_m,
        };
        if !(base.is_finite() && base > 0.0) {
            return None;
        }
        edges[label[e.a]].push((local[e.a], local[e.b], base));
    }
    let measured: Vec<bool> = members
        .iter()
        .map(|m| m.iter().any(|&i| unaries.get(i).is_some_and(|u| u.0 > 0.0)))
        .collect();
    fn keep<T>(v: Vec<T>, measured: &[bool]) -> Vec<T> {
        v.into_iter()
            .zip(measured)
            .filter(|(_, m)| **m)
            .map(|(x, _)| x)
            .collect()
    }
    let members = keep(members, &measured);
    let edges = keep(edges, &measured);
    let orders = members
        .iter()
        .zip(&edges)
        .map(|(m, e)| ComponentSystem::order(m.len(), e))
        .collect();
    Some(Systems {
        members,
        edges,
        orders,
    })
}

/// The profile log evidence at `kappa`, or `None` if a system is not positive definite.
fn log_evidence(sys: &Systems, unaries: &[(f64, f64)], kappa: f64) -> Option<f64> {
    let mut total = 0.0;
    for ((nodes, edges), order) in sys.members.iter().zip(&sys.edges).zip(&sys.orders) {
        let m = nodes.len();
        let mut precision = Vec::with_capacity(m);
        let mut rhs = Vec::with_capacity(m);
        for &i in nodes {
            let (p, s) = unaries.get(i).copied().unwrap_or((0.0, 0.0));
            precision.push(p);
            rhs.push(s);
        }
        let weighted: Vec<(usize, usize, f64)> =
            edges.iter().map(|&(p, q, b)| (p, q, kappa * b)).collect();
        let sys = ComponentSystem::factor_in(order.clone(), &precision, &weighted)?;
        let log_det = sys.log_det();
        let mu = sys.solve(&rhs);
        let quad: f64 = rhs.iter().zip(&mu).map(|(s, x)| s * x).sum();
        total += 0.5 * (m as f64 - 1.0) * kappa.ln() - 0.5 * log_det + 0.5 * quad;
    }
    total.is_finite().then_some(total)
}

/// The profile log evidence of κ for unary factors `unaries[i] = (P_i, S_i)` (the edge model
/// of `params`; its κ is ignored). `None` without a measured node or for a bad κ.
pub fn kappa_log_evidence(
    graph: &PatrolGraph,
    params: &GbpParams,
    unaries: &[(f64, f64)],
    kappa: f64,
) -> Option<f64> {
    if !(kappa.is_finite() && kappa > 0.0) {
        return None;
    }
    let sys = systems(graph, params.edge_precision, unaries)?;
    if sys.members.is_empty() {
        return None;
    }
    log_evidence(&sys, unaries, kappa)
}

/// Relative width in `ln κ` at which the search stops (1 %).
const LN_TOLERANCE: f64 = 0.01;

/// The κ in `[lo, hi]` that maximises the profile evidence, by golden-section search on
/// `ln κ`. `None` when nothing is measured, the bracket is not `0 < lo < hi < ∞`, or an
/// evaluation fails.
pub fn ml_kappa(
    graph: &PatrolGraph,
    params: &GbpParams,
    unaries: &[(f64, f64)],
    lo: f64,
    hi: f64,
) -> Option<KappaFit> {
    if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi > lo) {
        return None;
    }
    let sys = systems(graph, params.edge_precision, unaries)?;
    if sys.members.is_empty() {
        return None;
    }
    let f = |t: f64| log_evidence(&sys, unaries, t.exp());
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut a, mut b) = (lo.ln(), hi.ln());
    let mut c = b - g * (b - a);
    let mut d = a + g * (b - a);
    let (mut fc, mut fd) = (f(c)?, f(d)?);
    let mut evaluations = 2u32;
    while b - a > LN_TOLERANCE {
        if fc >= fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = f(c)?;
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = f(d)?;
        }
        evaluations += 1;
    }
    let (t, best) = if fc >= fd { (c, fc) } else { (d, fd) };
    let edge = (t - lo.ln()) < 2.0 * LN_TOLERANCE || (hi.ln() - t) < 2.0 * LN_TOLERANCE;
    Some(KappaFit {
        kappa: t.exp(),
        log_evidence: best,
        evaluations,
        at_bracket_edge: edge,
    })
}
