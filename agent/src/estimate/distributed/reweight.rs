//! Robust kernels in fusion mode `gbp` (docs/model.md): the owner of a node holds every
//! robot's row there and the messages flowing in, which is all the replica's rule needs
//! ([`crate::estimate::robust::reweight_rows`]: each row against its cavity). So the owner
//! re-weighs the rows at a node when they change, and all its rows when its held readings
//! have grown like the replica's refit rule or the learned model moved to a new epoch.
//! Between those moments the weights are fixed, so once the data stop the fixed point is
//! the exact solve of the model with the weights the owners hold.
//!
//! Not the replica's: robot reliabilities (the mean of a robot's row weights over every node,
//! a sum over owners no record carries yet) stay 1, so a robot is discounted only at the
//! nodes where its rows disagree.

use super::local::LocalGraph;
use crate::estimate::model_fit::{REFIT_GROWTH, REFIT_MIN_NEW};
use crate::estimate::robust::{RobustKernel, RowTerms, reweight_rows};

/// An owner's robust kernel and when it next re-weighs every row.
#[derive(Debug, Clone, Copy)]
pub(super) struct Reweighting {
    pub kernel: RobustKernel,
    next_at: u64,
}

impl Reweighting {
    pub fn new(kernel: RobustKernel) -> Reweighting {
        Reweighting {
            kernel,
            next_at: REFIT_MIN_NEW,
        }
    }

    /// Whether the held readings `held` call for re-weighing every row (then the next
    /// threshold is set).
    pub fn due(&mut self, held: u64) -> bool {
        if held < self.next_at {
            return false;
        }
        let grown = (held as f64 * (1.0 + REFIT_GROWTH)).ceil() as u64;
        self.next_at = grown.max(held + REFIT_MIN_NEW);
        true
    }
}

/// Re-weighs the rows at owned variable `var` against their cavities; `scales` is every
/// robot's noise scale `s²_r` (empty: all 1).
pub(super) fn reweight_var(
    local: &mut LocalGraph,
    kernel: RobustKernel,
    scales: &[f64],
    var: usize,
) {
    let inflow = local.inflow(var);
    let v = &local.vars[var];
    let rows: Vec<RowTerms> = v
        .rows
        .iter()
        .map(|r| RowTerms {
            mean: (r.count > 0 && r.prec > 0.0).then(|| r.sum / r.prec),
            rel: 1.0,
            pose: 1.0,
            scale: scales.get(usize::from(r.robot)).copied().unwrap_or(1.0),
            sum: r.sum,
            prec: r.prec,
        })
        .collect();
    let mut weights = v.weights.clone();
    reweight_rows(kernel, (inflow[0], inflow[1]), &rows, &mut weights);
    local.vars[var].weights = weights;
    local.recompute_belief(var);
}

/// Every owned variable's rows, then every belief.
pub(super) fn reweight_all(local: &mut LocalGraph, kernel: RobustKernel, scales: &[f64]) {
    for var in 0..local.vars.len() {
        reweight_var(local, kernel, scales, var);
    }
}
