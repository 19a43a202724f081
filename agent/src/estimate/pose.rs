//! Pose-aware attribution (docs/model.md §15): a robot attributes each reading to the node it
//! believes it is at, but it may stand up to a pose error away. Where the field is flat that
//! costs nothing; where it is steep the reading is of a different value than the node's.
//!
//! The model: the reading is `z = f(p_i − e) + ε ≈ f_i − ∇f_i · e + ε` with `e ~ N(0, v I)`
//! (the localiser's per-axis variance, [`super::Reading::pose_var`]), so its variance is
//! `σ² + v |∇f_i|²`. The gradient is not known; each replica estimates it from its own
//! beliefs: along every edge `(i, j)` the slope `(μ_j − μ_i) / ℓ_ij`, and
//! `|∇f_i|² ≈ 2 · mean_j slope²` (for edge directions spread evenly around the node the mean
//! squared directional derivative is half the squared gradient; along a corridor, where only
//! one direction is seen, the factor 2 assumes the unseen one is as steep).
//!
//! We chose inflation over soft attribution (spreading a reading over the candidate nodes
//! within reach): a robot that drives to a node by its own pose estimate stops where it
//! *believes* the node is, so the reading is of a point near that node, not of another node;
//! and inflation keeps every reading a single unary factor, so the exact solve stays the
//! oracle of the model GBP runs. The gradient is re-estimated at the model's refits only, so
//! the model is a function of the replica and its history like every other learned part.
//!
//! A row of `c` readings with precisions summing to `P` and pose variances summing to `V`
//! gets the factor `1 / (1 + |∇f_i|² · (V / c) · (P / c) / s²)` on its precision `P / s²`:
//! each reading's variance `s²/p̄ + |∇f_i|² v̄`. Errors of repeat readings are taken as
//! independent (the simulated pose error decorrelates within tens of steps, a revisit takes
//! hundreds), so a robot that revisits a steep node still gains from averaging.

use serde::{Deserialize, Serialize};

use super::gbp::GbpState;
use super::stats_table::Entry;
use super::value::Estimate;
use crate::map::PatrolGraph;

/// `attribution`: how a reading's pose uncertainty enters the model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Attribution {
    /// The reading is the node's, whatever the pose variance (the paper's).
    Naive,
    /// The reading's variance grows by the pose variance times the field's squared gradient.
    #[default]
    PoseAware,
    /// Every reading's pose offset is a variable of the model, tied along its robot's
    /// trajectory (docs/model.md §18, [`super::joint_pose`]).
    Joint,
}

impl Attribution {
    pub fn as_str(self) -> &'static str {
        match self {
            Attribution::Naive => "naive",
            Attribution::PoseAware => "pose-aware",
            Attribution::Joint => "joint",
        }
    }
}

impl std::str::FromStr for Attribution {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "naive" => Ok(Attribution::Naive),
            "pose-aware" => Ok(Attribution::PoseAware),
            "joint" => Ok(Attribution::Joint),
            _ => Err(format!("expected naive, pose-aware or joint, got `{s}`")),
        }
    }
}

/// `|∇f_i|²` per node from GBP's current means (0 where the node or all its neighbours are
/// unknown), into `out`.
pub fn gradient_sq_into(graph: &PatrolGraph, gbp: &GbpState, out: &mut [f64]) {
    for (i, o) in out.iter_mut().enumerate().take(gbp.node_count()) {
        *o = 0.0;
        let Estimate::Known { mean: mi, .. } = gbp.estimate(i) else {
            continue;
        };
        let (mut sum, mut k) = (0.0, 0u32);
        for nb in graph.neighbours(i) {
            let len = graph.edge(nb.edge).length_m;
            if let (Estimate::Known { mean: mj, .. }, true) = (gbp.estimate(nb.node), len > 0.0) {
                let slope = (mj - mi) / len;
                sum += slope * slope;
                k += 1;
            }
        }
        if k > 0 {
            let g2 = 2.0 * sum / f64::from(k);
            *o = if g2.is_finite() { g2 } else { 0.0 };
        }
    }
}

/// The factor on row `e`'s precision at a node of squared gradient `grad_sq`, under noise
/// scale `noise_scale` (1 without pose variance).
pub fn pose_factor(e: &Entry, grad_sq: f64, noise_scale: f64) -> f64 {
    if e.count == 0 || e.pose_var_sum <= 0.0 || grad_sq <= 0.0 {
        return 1.0;
    }
    let c = f64::from(e.count);
    let extra = grad_sq * (e.pose_var_sum / c) * (e.prec_sum / c) / noise_scale;
    if extra.is_finite() {
        1.0 / (1.0 + extra)
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimate::model::GbpParams;
    use crate::map::patrol_graph::test_graphs::chain;

    #[test]
    fn a_linear_field_has_its_slope_squared_twice() {
        // Every node measured exactly on a field of slope 0.1 per metre (nodes 1 m apart):
        // GBP's means are the field, and the estimate is 2 · 0.1² (one direction seen, the
        // other assumed alike).
        let g = chain(5);
        let mut gbp = GbpState::new(&g, GbpParams::default()).unwrap();
        for i in 0..5 {
            let value = 0.1 * i as f64;
            gbp.set_unary(i, 1e9, 1e9 * value).unwrap();
        }
        gbp.run_until_converged(1e-12, 10_000);
        let mut g2 = vec![0.0; 5];
        gradient_sq_into(&g, &gbp, &mut g2);
        for v in g2 {
            assert!((v - 0.02).abs() < 1e-6, "{v}");
        }
    }

    #[test]
    fn unknown_nodes_and_exact_poses_inflate_nothing() {
        let g = chain(3);
        let gbp = GbpState::new(&g, GbpParams::default()).unwrap();
        let mut g2 = vec![9.0; 3];
        gradient_sq_into(&g, &gbp, &mut g2);
        assert_eq!(g2, vec![0.0; 3]);
        let exact = Entry {
            count: 2,
            prec_sum: 2.0,
            weighted_sum: 1.0,
            sq_sum: 0.5,
            pose_var_sum: 0.0,
            stamp: 2,
        };
        assert_eq!(pose_factor(&exact, 5.0, 1.0), 1.0);
    }

    #[test]
    fn the_factor_is_the_ratio_of_variances() {
        // Two readings at precision 100 (σ² = 0.01), pose variance 0.25 m² each, gradient²
        // 0.04: each reading's variance 0.01 + 0.01 = 0.02, half the precision.
        let e = Entry {
            count: 2,
            prec_sum: 200.0,
            weighted_sum: 100.0,
            sq_sum: 50.0,
            pose_var_sum: 0.5,
            stamp: 2,
        };
        assert!((pose_factor(&e, 0.04, 1.0) - 0.5).abs() < 1e-12);
        assert_eq!(
            "pose-aware".parse::<Attribution>(),
            Ok(Attribution::PoseAware)
        );
        assert_eq!("joint".parse::<Attribution>(), Ok(Attribution::Joint));
        assert_eq!(Attribution::Joint.as_str(), "joint");
        assert!("soft".parse::<Attribution>().is_err());
    }
}
