//! The field's local gradient at every node, the linearisation point of the joint model's
//! reading factors (docs/model.md §18).
//!
//! From GBP's current means: the least-squares plane through the node and its known
//! neighbours, `min_g Σ_j w_j (μ_j − μ_i − g · d_j)²` with `d_j` the neighbour's offset in
//! the map frame and `w_j = 1 / |d_j|²` (every edge's slope counts alike, whatever its
//! length). Along a corridor only one direction is seen; a small ridge keeps the normal
//! equations solvable and sets the unseen component to (almost) 0, which is what the data
//! say about it. Unlike pose-aware's `|∇f|²` this keeps the direction: a reading informs the
//! offset's component along the gradient and nothing across it.

use crate::estimate::gbp::GbpState;
use crate::estimate::value::Estimate;
use crate::map::PatrolGraph;

/// The ridge on the normal equations, relative to their trace.
const RIDGE: f64 = 1e-9;

/// `∇f_i` per node (0 where the node or every neighbour is unknown), into `out`.
pub fn gradients_into(graph: &PatrolGraph, gbp: &GbpState, out: &mut [[f64; 2]]) {
    for (i, o) in out.iter_mut().enumerate().take(gbp.node_count()) {
        *o = [0.0; 2];
        let Estimate::Known { mean: mi, .. } = gbp.estimate(i) else {
            continue;
        };
        let (xi, yi) = (graph.node(i).x, graph.node(i).y);
        // Normal equations M g = b.
        let (mut mxx, mut mxy, mut myy, mut bx, mut by) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for nb in graph.neighbours(i) {
            let Estimate::Known { mean: mj, .. } = gbp.estimate(nb.node) else {
                continue;
            };
            let (dx, dy) = (graph.node(nb.node).x - xi, graph.node(nb.node).y - yi);
            let d2 = dx * dx + dy * dy;
            if d2.is_nan() || d2 <= 0.0 {
                continue;
            }
            let w = 1.0 / d2;
            mxx += w * dx * dx;
            mxy += w * dx * dy;
            myy += w * dy * dy;
            bx += w * dx * (mj - mi);
            by += w * dy * (mj - mi);
        }
        let ridge = RIDGE * (mxx + myy);
        let (axx, ayy) = (mxx + ridge, myy + ridge);
        let det = axx * ayy - mxy * mxy;
        if det.is_nan() || det <= 0.0 {
            continue;
        }
        let g = [(ayy * bx - mxy * by) / det, (axx * by - mxy * bx) / det];
        if g[0].is_finite() && g[1].is_finite() {
            *o = g;
        }
    }
}
