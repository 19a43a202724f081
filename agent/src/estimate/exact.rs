//! Exact posterior of the patrol-graph model by a direct solve (docs/model.md §3): the test oracle
//! for GBP and an estimator in its own right on small graphs.
//!
//! `(L_w + diag P) x = S` is solved per connected component by a banded LDLᵀ in RCM order
//! ([`super::component_system`]); exact marginal variances are the diagonal of the inverse
//! (Takahashi). A component without any measured node has a singular system (the Laplacian's
//! null space is its indicator vector): every node in it is [`Estimate::Unknown`]. Cost is
//! O(m b²) per component of m nodes and RCM bandwidth b: microseconds on the shipped maps, a
//! fraction of a second on a 100 × 100 grid (b ≈ 100).

use super::component_system::ComponentSystem;
use super::model::{GbpParams, ModelError, check_unary};
use super::value::Estimate;
use crate::map::PatrolGraph;

/// Exact means and variances for unary factors `unaries[i] = (P_i, S_i)`.
pub fn exact_solve(
    graph: &PatrolGraph,
    params: &GbpParams,
    unaries: &[(f64, f64)],
) -> Result<Vec<Estimate>, ModelError> {
    let n = graph.node_count();
    if unaries.len() != n {
        return Err(ModelError::UnaryLength {
            expected: n,
            got: unaries.len(),
        });
    }
    for (i, &(p, s)) in unaries.iter().enumerate() {
        check_unary(i, p, s)?;
    }
    let weights = params.edge_weights(graph)?;
    let label = graph.components();
    let components = label.iter().copied().max().map_or(0, |m| m + 1);
    // Members of each component in node order, and each node's index inside its component.
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); components];
    let mut local = vec![0usize; n];
    for (i, &c) in label.iter().enumerate() {
        local[i] = members[c].len();
        members[c].push(i);
    }
    let mut edges: Vec<Vec<(usize, usize, f64)>> = vec![Vec::new(); components];
    for (e, edge) in graph.edges().iter().enumerate() {
        if edge.a != edge.b {
            edges[label[edge.a]].push((local[edge.a], local[edge.b], weights[e]));
        }
    }
    let mut out = vec![Estimate::Unknown; n];
    for (c, (nodes, edges)) in members.iter().zip(&edges).enumerate() {
        if !nodes.iter().any(|&i| unaries[i].0 > 0.0) {
            continue;
        }
        let precision: Vec<f64> = nodes.iter().map(|&i| unaries[i].0).collect();
        let rhs: Vec<f64> = nodes.iter().map(|&i| unaries[i].1).collect();
        let sys = ComponentSystem::factor(nodes.len(), &precision, edges)
            .ok_or(ModelError::NotPositiveDefinite { component: c })?;
        let x = sys.solve(&rhs);
        let var = sys.inverse_diagonal();
        for (k, &i) in nodes.iter().enumerate() {
            let (mean, var) = (x[k], var[k]);
            out[i] = if mean.is_finite() && var.is_finite() && var > 0.0 {
                Estimate::Known { mean, var }
            } else {
                return Err(ModelError::NotPositiveDefinite { component: c });
            };
        }
    }
    Ok(out)
}
