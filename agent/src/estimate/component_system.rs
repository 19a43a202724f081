//! One connected component's model system `A = Σ_e w_e (1_a − 1_b)(1_a − 1_b)ᵀ + diag P`
//! (docs/model.md §3), numbered in RCM order and factored banded: what the exact solve and the κ
//! evidence share.

use super::band_order::{BandOrder, rcm};
use super::banded::{BandLdl, BandMatrix};

/// A factored component system of `m` nodes (local indices `0..m`).
pub struct ComponentSystem {
    order: BandOrder,
    ldl: BandLdl,
}

impl ComponentSystem {
    /// Factors the system of `m` nodes with unary precisions `precision[k]` and edges
    /// `(a, b, w)` in local indices; `None` if it is not positive definite.
    pub fn factor(
        m: usize,
        precision: &[f64],
        edges: &[(usize, usize, f64)],
    ) -> Option<ComponentSystem> {
        Self::factor_in(Self::order(m, edges), precision, edges)
    }

    /// The RCM order of a component's edges: compute it once when the same pattern is
    /// factored many times (the κ search).
    pub fn order(m: usize, edges: &[(usize, usize, f64)]) -> BandOrder {
        let pairs: Vec<(usize, usize)> = edges.iter().map(|&(a, b, _)| (a, b)).collect();
        rcm(m, &pairs)
    }

    /// [`Self::factor`] in a given order (of the same `m` nodes and edge pattern).
    pub fn factor_in(
        order: BandOrder,
        precision: &[f64],
        edges: &[(usize, usize, f64)],
    ) -> Option<ComponentSystem> {
        let m = order.order.len();
        let pos = &order.position;
        let mut a = BandMatrix::zeros(m, order.bandwidth);
        for (k, &p) in precision.iter().enumerate().take(m) {
            a.add(pos[k], pos[k], p);
        }
        for &(i, j, w) in edges {
            if i == j {
                continue;
            }
            let (p, q) = (pos[i], pos[j]);
            a.add(p, p, w);
            a.add(q, q, w);
            a.add(p, q, -w);
        }
        let ldl = a.factor()?;
        Some(ComponentSystem { order, ldl })
    }

    /// x with A x = rhs, both in local node order.
    pub fn solve(&self, rhs: &[f64]) -> Vec<f64> {
        let permuted: Vec<f64> = self.order.order.iter().map(|&k| rhs[k]).collect();
        let x = self.ldl.solve(&permuted);
        self.order.position.iter().map(|&p| x[p]).collect()
    }

    /// The diagonal of A⁻¹ in local node order.
    pub fn inverse_diagonal(&self) -> Vec<f64> {
        let z = self.ldl.inverse_diagonal();
        self.order.position.iter().map(|&p| z[p]).collect()
    }

    pub fn log_det(&self) -> f64 {
        self.ldl.log_det()
    }

    pub fn bandwidth(&self) -> usize {
        self.order.bandwidth
    }
}
