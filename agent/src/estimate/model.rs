//! The scalar patrol-graph model shared by GBP and the exact solver (docs/model.md §1–§3, §8):
//! its parameters, the edge (smoothness) precisions, and the checks on its inputs.
//!
//! Energy: `E(x) = Σ_i (P_i/2)(x_i - S_i/P_i)² + Σ_edges (w_ij/2)(x_i - x_j)²`, with the unary
//! statistics `(P_i, S_i)` supplied by the caller and `w_ij = κ / d_ij` (`d` = edge length in
//! metres). κ carries units of m·severity⁻², so the model is *not* unit-invariant: only the
//! pair (d → c·d, κ → c·κ) leaves it unchanged. κ = 1 reproduces the paper (a very weak prior).
//! Parallel edges are separate factors (their precisions add); a self-loop contributes nothing
//! (`x_i - x_i = 0`) and is skipped.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::map::{Edge, EdgeId, NodeId, PatrolGraph};

/// How an edge's smoothness precision depends on its length.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum EdgePrecision {
    /// `w = κ / d` (default, the paper): a Brownian prior, `Var(x_i - x_j) = d / κ`.
    #[default]
    InverseDistance,
    /// `w = κ` for every edge, whatever its length.
    Constant,
}

/// Parameters of the model and of GBP's update rule.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GbpParams {
    /// Smoothness scale κ (`smoothness_kappa`), > 0. Default 1.0 (the paper).
    pub kappa: f64,
    /// Damping α in [0, 1): weight on the OLD message, applied to both η and Λ (default
    /// [`super::settings::DEFAULT_DAMPING`]).
    pub damping: f64,
    pub edge_precision: EdgePrecision,
}

impl Default for GbpParams {
    fn default() -> Self {
        GbpParams {
            kappa: 1.0,
            damping: super::settings::DEFAULT_DAMPING,
            edge_precision: EdgePrecision::InverseDistance,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Error)]
pub enum ModelError {
    #[error("kappa must be finite and > 0, got {0}")]
    BadKappa(f64),
    #[error("damping must be in [0, 1), got {0}")]
    BadDamping(f64),
    #[error(
        "edge {edge} has length {length} m; inverse-distance precision needs a finite length > 0"
    )]
    BadEdgeLength { edge: EdgeId, length: f64 },
    #[error(
        "unary factor at node {node} is invalid: P = {prec}, S = {sum} (need finite, P >= 0, S = 0 when P = 0)"
    )]
    BadUnary { node: NodeId, prec: f64, sum: f64 },
    #[error("expected {expected} unary factors, got {got}")]
    UnaryLength { expected: usize, got: usize },
    #[error("node {node} out of range ({nodes} nodes)")]
    NodeOutOfRange { node: NodeId, nodes: usize },
    #[error("system of component {component} is not numerically positive definite")]
    NotPositiveDefinite { component: usize },
}

impl GbpParams {
    pub fn validate(&self) -> Result<(), ModelError> {
        if !(self.kappa.is_finite() && self.kappa > 0.0) {
            return Err(ModelError::BadKappa(self.kappa));
        }
        if !(self.damping.is_finite() && (0.0..1.0).contains(&self.damping)) {
            return Err(ModelError::BadDamping(self.damping));
        }
        Ok(())
    }

    /// Smoothness precision `w` of one edge.
    pub fn edge_weight(&self, id: EdgeId, edge: &Edge) -> Result<f64, ModelError> {
        let w = match self.edge_precision {
            EdgePrecision::Constant => self.kappa,
            EdgePrecision::InverseDistance => {
                let d = edge.length_m;
                if !(d.is_finite() && d > 0.0) {
                    return Err(ModelError::BadEdgeLength {
                        edge: id,
                        length: d,
                    });
                }
                self.kappa / d
            }
        };
        if w.is_finite() && w > 0.0 {
            Ok(w)
        } else {
            Err(ModelError::BadEdgeLength {
                edge: id,
                length: edge.length_m,
            })
        }
    }

    /// `w` of every edge, by edge id (self-loops get their weight too; callers skip them).
    pub fn edge_weights(&self, graph: &PatrolGraph) -> Result<Vec<f64>, ModelError> {
        self.validate()?;
        graph
            .edges()
            .iter()
            .enumerate()
            .map(|(id, e)| self.edge_weight(id, e))
            .collect()
    }
}

/// Checks one unary factor `(P, S)`.
pub(crate) fn check_unary(node: NodeId, prec: f64, sum: f64) -> Result<(), ModelError> {
    let ok = prec.is_finite() && sum.is_finite() && prec >= 0.0 && (prec > 0.0 || sum == 0.0);
    if ok {
        Ok(())
    } else {
        Err(ModelError::BadUnary { node, prec, sum })
    }
}
