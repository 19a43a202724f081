//! Exact posterior of the patrol-graph model by a direct solve (gbp.md §3): the test oracle
//! for GBP and an estimator in its own right on small graphs.
//!
//! `(L_w + diag P) x = S` is solved per connected component. Components of up to
//! [`DENSE_MAX_NODES`] nodes (every shipped map) use a dense Cholesky factorisation
//! (nalgebra), exact marginal variances being the diagonal of the inverse: O(m³). Larger
//! ones (generated grids of 10⁴ nodes) use a banded Cholesky in reverse Cuthill–McKee order
//! and the band of the inverse by Takahashi's recurrence ([`super::exact_banded`]):
//! O(m·b²) time and O(m·b) memory for bandwidth b (about √m on a square grid). A component
//! without any measured node has a singular system (the Laplacian's null space is its
//! indicator vector): every node in it is [`Estimate::Unknown`].

use nalgebra::{DMatrix, DVector};

use super::exact_banded::banded_solve;
use super::model::{GbpParams, ModelError, check_unary};
use super::value::Estimate;
use crate::map::PatrolGraph;

/// Components up to this many nodes are solved dense (the bits of every shipped map's solve
/// stay what they were); larger ones banded.
pub const DENSE_MAX_NODES: usize = 1500;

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
    let mut out = vec![Estimate::Unknown; n];
    for (c, nodes) in members.iter().enumerate() {
        if !nodes.iter().any(|&i| unaries[i].0 > 0.0) {
            continue;
        }
        let m = nodes.len();
        if m > DENSE_MAX_NODES {
            let mut diag: Vec<f64> = nodes.iter().map(|&i| unaries[i].0).collect();
            let mut rhs: Vec<f64> = nodes.iter().map(|&i| unaries[i].1).collect();
            let mut off = Vec::new();
            for (e, edge) in graph.edges().iter().enumerate() {
                if edge.a == edge.b || label[edge.a] != c {
                    continue;
                }
                let (p, q, w) = (local[edge.a], local[edge.b], weights[e]);
                diag[p] += w;
                diag[q] += w;
                off.push((p, q, w));
            }
            let solved = banded_solve(&diag, &off, &mut rhs)
                .ok_or(ModelError::NotPositiveDefinite { component: c })?;
            for (k, &i) in nodes.iter().enumerate() {
                out[i] = known(solved[k], c)?;
            }
            continue;
        }
        let mut a = DMatrix::<f64>::zeros(m, m);
        let mut rhs = DVector::<f64>::zeros(m);
        for (k, &i) in nodes.iter().enumerate() {
            a[(k, k)] += unaries[i].0;
            rhs[k] = unaries[i].1;
        }
        for (e, edge) in graph.edges().iter().enumerate() {
            if edge.a == edge.b || label[edge.a] != c {
                continue;
            }
            let (p, q, w) = (local[edge.a], local[edge.b], weights[e]);
            a[(p, p)] += w;
            a[(q, q)] += w;
            a[(p, q)] -= w;
            a[(q, p)] -= w;
        }
        let chol = a
            .cholesky()
            .ok_or(ModelError::NotPositiveDefinite { component: c })?;
        let x = chol.solve(&rhs);
        let inv = chol.inverse();
        for (k, &i) in nodes.iter().enumerate() {
            out[i] = known((x[k], inv[(k, k)]), c)?;
        }
    }
    Ok(out)
}

/// A solved `(mean, variance)` of component `c` as an estimate (finite, variance > 0).
fn known((mean, var): (f64, f64), c: usize) -> Result<Estimate, ModelError> {
    if mean.is_finite() && var.is_finite() && var > 0.0 {
        Ok(Estimate::Known { mean, var })
    } else {
        Err(ModelError::NotPositiveDefinite { component: c })
    }
}
