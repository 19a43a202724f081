//! The model a robot's patch solves (docs/model.md §16): the learned κ and noise scales of
//! the current epoch ([`super::epoch`]) and the robust weights of the rows at owned nodes
//! ([`super::reweight`]), put into the [`LocalGraph`] when an epoch switches, when rows
//! change, and again after a view change rebuilt the patch (so a takeover under a learned
//! model still solves that model, with its weights). A child of `peer`, so it sees the
//! state's fields.

use super::*;
use crate::estimate::distributed::reweight::reweight_var;

impl DistributedGbp {
    /// The learned model's epoch state (`None` for a fixed model).
    pub fn learner(&self) -> Option<&Learner> {
        self.learn.as_deref()
    }

    /// The learned model of a new epoch into the patch: every edge's precision at the new κ
    /// and every robot's rows at its noise scale; the messages stay (a warm start).
    pub(super) fn apply_model(&mut self) {
        let Some(l) = &self.learn else {
            return;
        };
        self.local.set_weights(&l.weights());
        self.local.row_factor = l.scales().iter().map(|s| 1.0 / s).collect();
        self.local.weighted = true;
        self.local.recompute_beliefs();
        if let Some(rw) = self.robust {
            reweight_all(&mut self.local, rw.kernel, l.scales());
        }
        self.all_changed = true;
    }

    /// The robust kernel re-weighs the rows at owned variable `var` (their data changed).
    pub(super) fn reweight(&mut self, var: usize) {
        if let Some(rw) = self.robust {
            let scales = self.learn.as_ref().map_or(&[][..], |l| l.scales());
            reweight_var(&mut self.local, rw.kernel, scales, var);
        }
    }

    /// Node `node`'s unary factor `(P, S)` under this robot's model: at an owned node every
    /// robot's row at its noise scale and robust weight (what the patch's belief adds), else
    /// this robot's own row at its noise scale. The exact solve of these is GBP's oracle.
    pub fn model_unary(&self, node: NodeId) -> (f64, f64) {
        match self.local.var_of[node] {
            u32::MAX => {
                let r = self.own[node];
                if self.local.weighted {
                    let f = self.local.factor_of(self.me);
                    (f * r.prec, f * r.sum)
                } else {
                    (r.prec, r.sum)
                }
            }
            v => {
                let u = self.local.unary_of(v as usize);
                (u[1], u[0])
            }
        }
    }

    /// The robust weight of `robot`'s row at owned node `node` (`None`: not owned, or no row).
    pub fn row_weight(&self, node: NodeId, robot: u16) -> Option<f64> {
        let v = self
            .local
            .vars
            .get(*self.local.var_of.get(node)? as usize)?;
        let k = v.rows.binary_search_by_key(&robot, |r| r.robot).ok()?;
        v.weights.get(k).copied()
    }

    /// Whether rows enter as measured (a fixed model without a kernel).
    pub fn is_plain(&self) -> bool {
        !self.local.weighted
    }

    /// After a view change rebuilt the patch at the configured κ and plain rows: the current
    /// epoch's model (once an epoch has switched) and the robust weights again, so the patch
    /// is the same model every robot solves.
    pub(super) fn reapply_model(&mut self) {
        if self.learn.as_ref().is_some_and(|l| l.epoch() > 0) {
            self.apply_model();
            return;
        }
        self.local.weighted = self.robust.is_some();
        if let Some(rw) = self.robust {
            reweight_all(&mut self.local, rw.kernel, &[]);
        }
    }
}
